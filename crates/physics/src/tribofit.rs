//! Fit of 𝓛*∞ and ΔL in eq. (8) (optionally also μ_dry, μ_lub∞ and B of eq. 4) to four-ball
//! measurements (F_n, V, b, μ_p), by Levenberg–Marquardt least squares on
//! θ = (ln 𝓛*∞, ln ΔL, and those of μ_dry, μ_lub∞, ln B that are free) with standard errors from the covariance
//! s² (JᵀJ)⁻¹, s² = RSS/(n − p), carried to the natural parameters by the delta method.

// Dense linear algebra on ≤ 5×5 matrices reads better with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::check::{non_negative, positive};
use crate::friction::FrictionLaw;
use crate::linalg::{cholesky_solve, levenberg_marquardt, normal_equations};
use crate::PhysicsError;

/// One tribology measurement (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriboSample {
    /// Normal force per contact F_n (N, > 0).
    pub f_n: f64,
    /// Sliding velocity V (m s⁻¹, ≥ 0).
    pub v: f64,
    /// Coating thickness b (m, ≥ 0).
    pub b: f64,
    /// Measured friction μ_p = F_t/F_n (≥ 0).
    pub mu_p: f64,
}

/// A parameter that is either held fixed or fitted from an initial value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FitParam {
    /// Held at this value.
    Fixed(f64),
    /// Fitted, starting from this value.
    Free(f64),
}

impl FitParam {
    fn value(&self) -> f64 {
        match *self {
            FitParam::Fixed(v) | FitParam::Free(v) => v,
        }
    }
    fn is_free(&self) -> bool {
        matches!(self, FitParam::Free(_))
    }
}

/// What to fit and from where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriboFitConfig {
    /// PDMS viscosity η (Pa s) in eq. (5).
    pub eta: f64,
    /// μ_dry (default: fixed at the measured 0.11).
    pub mu_dry: FitParam,
    /// μ_lub∞ (default: fixed at the measured 0.02).
    pub mu_lub_inf: FitParam,
    /// B of eq. (4) in m (default: fixed at the measured 287 nm).
    pub b_scale: FitParam,
    /// Initial 𝓛*∞; `None` scans ln 𝓛*∞ over the data's range of 𝓛 first.
    pub l_star_inf_initial: Option<f64>,
    /// Initial ΔL.
    pub delta_l_initial: f64,
    /// Levenberg–Marquardt iteration cap.
    pub max_iterations: usize,
}

impl Default for TriboFitConfig {
    fn default() -> Self {
        use crate::defaults::*;
        TriboFitConfig {
            eta: ETA_PA_S,
            mu_dry: FitParam::Fixed(MEASURED_MU_DRY),
            mu_lub_inf: FitParam::Fixed(MEASURED_MU_LUB_INF),
            b_scale: FitParam::Fixed(B_M),
            l_star_inf_initial: None,
            delta_l_initial: 1.0,
            max_iterations: 200,
        }
    }
}

/// A fitted value with its standard error (0 for fixed parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Best-fit value.
    pub value: f64,
    /// One-sigma standard error.
    pub std_error: f64,
}

/// The fit result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriboFit {
    /// 𝓛*∞ (dimensionless).
    pub l_star_inf: Estimate,
    /// ln 𝓛*∞ (the fitted coordinate; its standard error is the relative error of 𝓛*∞).
    pub ln_l_star_inf: Estimate,
    /// ΔL.
    pub delta_l: Estimate,
    /// μ_dry.
    pub mu_dry: Estimate,
    /// μ_lub∞.
    pub mu_lub_inf: Estimate,
    /// B (m).
    pub b_scale: Estimate,
    /// The fitted friction law.
    pub law: FrictionLaw,
    /// Residual sum of squares.
    pub rss: f64,
    /// Root-mean-square residual √(RSS/n).
    pub rms_residual: f64,
    /// Number of samples n.
    pub n_samples: usize,
    /// Number of free parameters p.
    pub n_free: usize,
    /// Levenberg–Marquardt iterations used.
    pub iterations: usize,
}

struct Problem<'a> {
    /// Per-sample 𝓛 = η V b/F_n and b (m), μ_obs.
    l: Vec<f64>,
    b: Vec<f64>,
    mu: Vec<f64>,
    cfg: &'a TriboFitConfig,
}

#[derive(Clone, Copy)]
struct Full {
    ln_l: f64,
    ln_dl: f64,
    mu_dry: f64,
    mu_lub_inf: f64,
    ln_b: f64,
}

impl Problem<'_> {
    fn unpack(&self, theta: &[f64]) -> Full {
        let mut k = 2;
        let mut next = |p: &FitParam, tr: fn(f64) -> f64| {
            if p.is_free() {
                k += 1;
                theta[k - 1]
            } else {
                tr(p.value())
            }
        };
        let mu_dry = next(&self.cfg.mu_dry, |v| v);
        let mu_lub_inf = next(&self.cfg.mu_lub_inf, |v| v);
        let ln_b = next(&self.cfg.b_scale, f64::ln);
        Full {
            ln_l: theta[0],
            ln_dl: theta[1],
            mu_dry,
            mu_lub_inf,
            ln_b,
        }
    }

    fn admissible(f: &Full) -> bool {
        f.mu_lub_inf >= 0.0
            && f.mu_lub_inf < f.mu_dry
            && f.ln_dl.is_finite()
            && f.ln_dl.abs() < 20.0
            && f.ln_l.is_finite()
            && f.ln_b.is_finite()
    }

    /// Residuals model − observed, or `None` if θ is outside the admissible set.
    fn residuals(&self, theta: &[f64], out: &mut [f64]) -> Option<f64> {
        let f = self.unpack(theta);
        if !Self::admissible(&f) {
            return None;
        }
        let law = FrictionLaw {
            mu_dry: f.mu_dry,
            mu_lub_inf: f.mu_lub_inf,
            delta_l: f.ln_dl.exp(),
        };
        let inv_l = (-f.ln_l).exp();
        let inv_b = (-f.ln_b).exp();
        let mut rss = 0.0;
        for k in 0..self.l.len() {
            let r = law.mu_p(self.l[k] * inv_l, self.b[k] * inv_b) - self.mu[k];
            out[k] = r;
            rss += r * r;
        }
        rss.is_finite().then_some(rss)
    }

    fn jacobian(&self, theta: &[f64], jac: &mut [Vec<f64>]) -> bool {
        let n = self.l.len();
        let mut rp = vec![0.0; n];
        let mut rm = vec![0.0; n];
        let mut t = theta.to_vec();
        for j in 0..theta.len() {
            let h = 1e-6 * theta[j].abs().max(1e-2);
            t[j] = theta[j] + h;
            let ok_p = self.residuals(&t, &mut rp).is_some();
            t[j] = theta[j] - h;
            let ok_m = self.residuals(&t, &mut rm).is_some();
            t[j] = theta[j];
            let mut r0 = vec![0.0; n];
            match (ok_p, ok_m) {
                (true, true) => (0..n).for_each(|k| jac[j][k] = (rp[k] - rm[k]) / (2.0 * h)),
                (true, false) => {
                    if self.residuals(theta, &mut r0).is_none() {
                        return false;
                    }
                    (0..n).for_each(|k| jac[j][k] = (rp[k] - r0[k]) / h)
                }
                (false, true) => {
                    if self.residuals(theta, &mut r0).is_none() {
                        return false;
                    }
                    (0..n).for_each(|k| jac[j][k] = (r0[k] - rm[k]) / h)
                }
                (false, false) => return false,
            }
        }
        true
    }
}

const PARAM_NAMES: [&str; 5] = ["l_star_inf", "delta_l", "mu_dry", "mu_lub_inf", "b_scale"];

/// Fits eq. (8) to `samples`. Errors name the sample and field for bad data, or explain why the
/// fit failed (fewer samples than free parameters + 1, parameters not identifiable).
pub fn fit_tribology(
    samples: &[TriboSample],
    cfg: &TriboFitConfig,
) -> Result<TriboFit, PhysicsError> {
    positive("eta", cfg.eta)?;
    positive("delta_l_initial", cfg.delta_l_initial)?;
    positive("b_scale", cfg.b_scale.value())?;
    non_negative("mu_lub_inf", cfg.mu_lub_inf.value())?;
    if let Some(l0) = cfg.l_star_inf_initial {
        positive("l_star_inf_initial", l0)?;
    }
    FrictionLaw::new(
        cfg.mu_dry.value(),
        cfg.mu_lub_inf.value(),
        cfg.delta_l_initial,
    )?;
    let bad =
        |index: usize, field: &'static str, value: f64, reason: &str| PhysicsError::InvalidSample {
            index,
            field,
            value,
            reason: reason.into(),
        };
    let mut l = Vec::with_capacity(samples.len());
    for (k, s) in samples.iter().enumerate() {
        if !(s.f_n.is_finite() && s.f_n > 0.0) {
            return Err(bad(k, "f_n", s.f_n, "must be finite and > 0"));
        }
        if !(s.v.is_finite() && s.v >= 0.0) {
            return Err(bad(k, "v", s.v, "must be finite and >= 0"));
        }
        if !(s.b.is_finite() && s.b >= 0.0) {
            return Err(bad(k, "b", s.b, "must be finite and >= 0"));
        }
        if !(s.mu_p.is_finite() && s.mu_p >= 0.0) {
            return Err(bad(k, "mu_p", s.mu_p, "must be finite and >= 0"));
        }
        l.push(cfg.eta * s.v * s.b / s.f_n);
    }
    let n_free = 2 + [cfg.mu_dry, cfg.mu_lub_inf, cfg.b_scale]
        .iter()
        .filter(|p| p.is_free())
        .count();
    let n = samples.len();
    if n <= n_free {
        return Err(PhysicsError::Fit {
            reason: format!(
                "{n} samples for {n_free} free parameters: need at least {}",
                n_free + 1
            ),
        });
    }
    let prob = Problem {
        l,
        b: samples.iter().map(|s| s.b).collect(),
        mu: samples.iter().map(|s| s.mu_p).collect(),
        cfg,
    };
    let mut theta = vec![0.0, cfg.delta_l_initial.ln()];
    for p in [cfg.mu_dry, cfg.mu_lub_inf] {
        if p.is_free() {
            theta.push(p.value());
        }
    }
    if cfg.b_scale.is_free() {
        theta.push(cfg.b_scale.value().ln());
    }
    let mut res = vec![0.0; n];
    // Initial ln 𝓛*∞: given, or the best of a scan over the data's range of 𝓛 (±5 e-folds).
    theta[0] = match cfg.l_star_inf_initial {
        Some(l0) => l0.ln(),
        None => {
            let logs: Vec<f64> = prob
                .l
                .iter()
                .filter(|&&x| x > 0.0)
                .map(|x| x.ln())
                .collect();
            if logs.is_empty() {
                return Err(PhysicsError::Fit {
                    reason: "every sample has L = eta V b / F_n = 0 (v = 0 or b = 0): L*inf is not identifiable".into(),
                });
            }
            let lo = logs.iter().cloned().fold(f64::INFINITY, f64::min) - 5.0;
            let hi = logs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 5.0;
            let steps = ((hi - lo) / 0.25).ceil() as usize + 1;
            let mut best = (f64::INFINITY, lo);
            for k in 0..steps {
                theta[0] = lo + 0.25 * k as f64;
                if let Some(rss) = prob.residuals(&theta, &mut res) {
                    if rss < best.0 {
                        best = (rss, theta[0]);
                    }
                }
            }
            best.1
        }
    };
    if prob.residuals(&theta, &mut res).is_none() {
        return Err(PhysicsError::Fit {
            reason: "initial parameters are not admissible (need 0 <= mu_lub_inf < mu_dry)".into(),
        });
    }
    let p = theta.len();
    // A trial point is admissible when both its residuals and its Jacobian exist (the numerical
    // Jacobian steps must stay inside the admissible set).
    let eval = |th: &[f64], r: &mut [f64], jac: &mut [Vec<f64>]| {
        prob.residuals(th, r).is_some() && prob.jacobian(th, jac)
    };
    let out = levenberg_marquardt(theta, n, cfg.max_iterations, eval).ok_or_else(|| {
        PhysicsError::Fit {
            reason: "the starting point lies on the boundary of the admissible set".into(),
        }
    })?;
    let (theta, rss, jac, iterations) = (out.theta, out.chi2, out.jac, out.iterations);
    let rss_check = prob.residuals(&theta, &mut res);
    debug_assert!(rss_check.is_some());
    let (a, _) = normal_equations(&jac, &res);
    let s2 = rss / (n - p) as f64;
    let mut se = vec![0.0; p];
    for j in 0..p {
        let mut e = vec![0.0; p];
        e[j] = 1.0;
        let col = cholesky_solve(&a, &e).ok_or_else(|| PhysicsError::Fit {
            reason: format!(
                "the normal equations are singular: the data do not constrain `{}` (and/or others); fix some parameters",
                free_name(cfg, j)
            ),
        })?;
        se[j] = (s2 * col[j]).max(0.0).sqrt();
    }
    let f = prob.unpack(&theta);
    let mut k = 2;
    let mut est = |param: &FitParam, value: f64, log_coord: bool| {
        if param.is_free() {
            k += 1;
            let s = se[k - 1];
            Estimate {
                value,
                std_error: if log_coord { value * s } else { s },
            }
        } else {
            Estimate {
                value,
                std_error: 0.0,
            }
        }
    };
    let mu_dry = est(&cfg.mu_dry, f.mu_dry, false);
    let mu_lub_inf = est(&cfg.mu_lub_inf, f.mu_lub_inf, false);
    let b_scale = est(&cfg.b_scale, f.ln_b.exp(), true);
    let l_star = f.ln_l.exp();
    let delta_l = f.ln_dl.exp();
    Ok(TriboFit {
        l_star_inf: Estimate {
            value: l_star,
            std_error: l_star * se[0],
        },
        ln_l_star_inf: Estimate {
            value: f.ln_l,
            std_error: se[0],
        },
        delta_l: Estimate {
            value: delta_l,
            std_error: delta_l * se[1],
        },
        mu_dry,
        mu_lub_inf,
        b_scale,
        law: FrictionLaw {
            mu_dry: f.mu_dry,
            mu_lub_inf: f.mu_lub_inf,
            delta_l,
        },
        rss,
        rms_residual: (rss / n as f64).sqrt(),
        n_samples: n,
        n_free: p,
        iterations,
    })
}

fn free_name(cfg: &TriboFitConfig, j: usize) -> &'static str {
    if j < 2 {
        return PARAM_NAMES[j];
    }
    let free: Vec<&'static str> = [(cfg.mu_dry, 2), (cfg.mu_lub_inf, 3), (cfg.b_scale, 4)]
        .iter()
        .filter(|(p, _)| p.is_free())
        .map(|(_, k)| PARAM_NAMES[*k])
        .collect();
    free.get(j - 2).copied().unwrap_or("?")
}
