//! Per-flow-curve derived quantities: monotonicity of μ(I), the velocity-weakening range
//! (dμ/dI < 0), and the quasi-static values (I → 0).
//!
//! Definitions (also in `docs/atlas.md`):
//! - Only points with `status = ok` and non-null μ and φ take part. Points sharing the same I
//!   (repeats) are averaged first, their standard errors combined as √(Σ se²)/n.
//! - Between neighbouring distinct inertial numbers I_k < I_{k+1}, the sampled slope is
//!   negative when μ_{k+1} − μ_k < −(ε + √(se_k² + se_{k+1}²)), positive when it exceeds
//!   +(ε + √(…)), flat otherwise; ε = [`SLOPE_TOLERANCE`] absorbs rounding, the standard errors
//!   (DEM only) keep statistical noise from counting as weakening.
//! - `mu_monotone`: no negative slope together with a positive one (null below two distinct I).
//! - `weakening_I_min`/`weakening_I_max`: from the left end of the first negative segment (the
//!   sampled local maximum of μ) to the right end of the last one (the sampled local minimum);
//!   null when no segment is negative. `weakening_drop` = μ(I_min) − μ(I_max).
//! - Quasi-static values: μ and φ **at the smallest sampled I** (`I_quasistatic` says which).
//!   No extrapolation with eqs. (2)–(3): in the coated model μ_p itself depends on I through
//!   eq. (9), so as I → 0 every curve returns to the dry μ_c(μ_dry), and an extrapolation would
//!   hide the lubricated plateau that the figures show at small I.

/// Absolute tolerance on μ differences below which a slope counts as flat (rounding only).
pub const SLOPE_TOLERANCE: f64 = 1e-12;

/// One usable sample of a flow curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Inertial number I (requested).
    pub i: f64,
    pub mu: f64,
    pub phi: f64,
    /// Standard error of μ (DEM), if known.
    pub mu_se: Option<f64>,
    /// Standard error of φ (DEM), if known.
    pub phi_se: Option<f64>,
}

/// The weakening branch of a curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weakening {
    pub i_min: f64,
    pub i_max: f64,
    /// μ(I_min) − μ(I_max) > 0.
    pub drop: f64,
}

/// Derived quantities of one flow curve.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveSummary {
    /// Usable samples after merging repeats, sorted by I.
    pub samples: Vec<Sample>,
    /// Whether μ(I) is monotone; `None` with fewer than two distinct I.
    pub monotone: Option<bool>,
    /// The velocity-weakening range; `None` if μ never decreases.
    pub weakening: Option<Weakening>,
    /// The sample at the smallest I (quasi-static values), if any.
    pub quasistatic: Option<Sample>,
}

fn combine_se(ses: &[Option<f64>]) -> Option<f64> {
    if ses.iter().any(|s| s.is_none()) {
        return None;
    }
    let n = ses.len() as f64;
    Some(
        ses.iter()
            .map(|s| s.unwrap_or(0.0).powi(2))
            .sum::<f64>()
            .sqrt()
            / n,
    )
}

/// Merge samples that share the same I (bitwise) by averaging; input in any order.
pub fn merge_repeats(mut samples: Vec<Sample>) -> Vec<Sample> {
    samples.sort_by(|a, b| a.i.total_cmp(&b.i));
    let mut out: Vec<Sample> = Vec::with_capacity(samples.len());
    let mut k = 0;
    while k < samples.len() {
        let mut j = k + 1;
        while j < samples.len() && samples[j].i.to_bits() == samples[k].i.to_bits() {
            j += 1;
        }
        let group = &samples[k..j];
        if group.len() == 1 {
            out.push(group[0]);
        } else {
            let n = group.len() as f64;
            out.push(Sample {
                i: group[0].i,
                mu: group.iter().map(|s| s.mu).sum::<f64>() / n,
                phi: group.iter().map(|s| s.phi).sum::<f64>() / n,
                mu_se: combine_se(&group.iter().map(|s| s.mu_se).collect::<Vec<_>>()),
                phi_se: combine_se(&group.iter().map(|s| s.phi_se).collect::<Vec<_>>()),
            });
        }
        k = j;
    }
    out
}

/// Analyse one flow curve from its usable samples (any order; repeats are merged).
pub fn analyse(samples: Vec<Sample>) -> CurveSummary {
    let s = merge_repeats(samples);
    let quasistatic = s.first().copied();
    if s.len() < 2 {
        return CurveSummary {
            samples: s,
            monotone: None,
            weakening: None,
            quasistatic,
        };
    }
    let mut first_dec: Option<usize> = None;
    let mut last_dec: Option<usize> = None;
    let mut any_inc = false;
    for k in 0..s.len() - 1 {
        let d = s[k + 1].mu - s[k].mu;
        let noise =
            (s[k].mu_se.unwrap_or(0.0).powi(2) + s[k + 1].mu_se.unwrap_or(0.0).powi(2)).sqrt();
        let thr = SLOPE_TOLERANCE + noise;
        if d < -thr {
            first_dec.get_or_insert(k);
            last_dec = Some(k);
        } else if d > thr {
            any_inc = true;
        }
    }
    let weakening = match (first_dec, last_dec) {
        (Some(a), Some(b)) => Some(Weakening {
            i_min: s[a].i,
            i_max: s[b + 1].i,
            drop: s[a].mu - s[b + 1].mu,
        }),
        _ => None,
    };
    let monotone = Some(!(weakening.is_some() && any_inc));
    CurveSummary {
        samples: s,
        monotone,
        weakening,
        quasistatic,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mf(i: f64, mu: f64) -> Sample {
        Sample {
            i,
            mu,
            phi: 0.6 - 0.1 * i,
            mu_se: None,
            phi_se: None,
        }
    }

    /// Eq. (2) with constant parameters is strictly increasing: monotone, no weakening, and the
    /// quasi-static values are those at the smallest I, whatever the input order.
    #[test]
    fn monotone_curve_from_eq2() {
        let (mu_c, mu_d, i0) = (0.39, 0.70, 0.35);
        let is: Vec<f64> = (0..31).map(|k| 10f64.powf(-3.0 + 0.1 * k as f64)).collect();
        let mut samples: Vec<Sample> = is
            .iter()
            .map(|&i| mf(i, mu_c + (mu_d - mu_c) / (1.0 + i0 / i)))
            .collect();
        samples.reverse();
        let c = analyse(samples);
        assert_eq!(c.monotone, Some(true));
        assert_eq!(c.weakening, None);
        let q = c.quasistatic.unwrap();
        assert_eq!(q.i, 10f64.powf(-3.0));
        assert!((q.mu - (mu_c + (mu_d - mu_c) / (1.0 + i0 / 1e-3))).abs() < 1e-15);
        assert!((q.phi - (0.6 - 1e-4)).abs() < 1e-15);
    }

    /// μ = (log10 I + 2)² − 0.3·(log10 I) sampled at log10 I = −3..0 in steps of 0.5: the minimum
    /// of the parabola is at log10 I = −1.85, so μ falls from the first sample (−3) to the
    /// sample at −2 and rises after: weakening range [1e-3, 1e-2].
    #[test]
    fn non_monotone_curve_known_range() {
        let logs = [-3.0, -2.5, -2.0, -1.5, -1.0, -0.5, 0.0];
        let samples: Vec<Sample> = logs
            .iter()
            .map(|&l: &f64| mf(10f64.powf(l), (l + 2.0).powi(2) - 0.3 * l))
            .collect();
        let c = analyse(samples);
        assert_eq!(c.monotone, Some(false));
        let w = c.weakening.unwrap();
        assert_eq!(w.i_min, 10f64.powf(-3.0));
        assert_eq!(w.i_max, 10f64.powf(-2.0));
        let mu = |l: f64| (l + 2.0).powi(2) - 0.3 * l;
        assert!((w.drop - (mu(-3.0) - mu(-2.0))).abs() < 1e-12);
    }

    /// A rise, a fall, a plateau, a second fall: the range spans both falls.
    #[test]
    fn two_weakening_branches_give_the_envelope() {
        let mus = [0.30, 0.40, 0.35, 0.35, 0.20, 0.25];
        let samples: Vec<Sample> = mus
            .iter()
            .enumerate()
            .map(|(k, &m)| mf(0.001 * 2f64.powi(k as i32), m))
            .collect();
        let c = analyse(samples);
        let w = c.weakening.unwrap();
        assert_eq!(w.i_min, 0.002);
        assert_eq!(w.i_max, 0.016);
        assert!((w.drop - 0.20).abs() < 1e-15);
        assert_eq!(c.monotone, Some(false));
    }

    /// A decrease smaller than the combined standard error is noise, not weakening; the same
    /// decrease without error bars is weakening.
    #[test]
    fn dem_error_bars_decide_significance() {
        let mk = |i: f64, mu: f64, se: Option<f64>| Sample {
            i,
            mu,
            phi: 0.6,
            mu_se: se,
            phi_se: se,
        };
        let noisy = vec![
            mk(0.01, 0.40, Some(0.01)),
            mk(0.02, 0.39, Some(0.01)),
            mk(0.04, 0.45, Some(0.01)),
        ];
        let c = analyse(noisy);
        assert_eq!(c.weakening, None);
        assert_eq!(c.monotone, Some(true));
        let exact = vec![
            mk(0.01, 0.40, None),
            mk(0.02, 0.39, None),
            mk(0.04, 0.45, None),
        ];
        let c = analyse(exact);
        assert_eq!(c.monotone, Some(false));
        assert_eq!(c.weakening.unwrap().i_max, 0.02);
    }

    /// A monotonically decreasing curve is monotone but has a weakening range over all of it.
    #[test]
    fn decreasing_curve_is_monotone_and_weakening() {
        let samples = vec![mf(0.001, 0.5), mf(0.01, 0.4), mf(0.1, 0.3)];
        let c = analyse(samples);
        assert_eq!(c.monotone, Some(true));
        let w = c.weakening.unwrap();
        assert_eq!((w.i_min, w.i_max), (0.001, 0.1));
    }

    /// Repeats at the same I are averaged with standard errors combined as √(Σse²)/n.
    #[test]
    fn repeats_are_averaged() {
        let mk = |mu: f64, se: f64| Sample {
            i: 0.1,
            mu,
            phi: 0.58,
            mu_se: Some(se),
            phi_se: Some(se),
        };
        let m = merge_repeats(vec![mk(0.3, 0.03), mk(0.5, 0.04)]);
        assert_eq!(m.len(), 1);
        assert!((m[0].mu - 0.4).abs() < 1e-15);
        assert!((m[0].mu_se.unwrap() - 0.025).abs() < 1e-15);
        let c = analyse(vec![mk(0.3, 0.03)]);
        assert_eq!(c.monotone, None);
        assert_eq!(c.quasistatic.unwrap().mu, 0.3);
    }
}
