//! The decision rules of the diagnosis, kept apart from the fitting so that each can be read
//! and tested alone: the overdispersion-scaled likelihood-ratio test, the cross-validation
//! difference with its standard error, the goodness-of-fit gate, and the base model's adequacy.
//!
//! Why each exists: when no candidate holds the true physics, χ²/dof of every fit stays ≫ 1
//! and a raw Δχ² is too large by that factor (McCullagh & Nelder, quasi-likelihood), so any
//! candidate that bends the curves a little "passes"; a held-out error worse than the base's by
//! more than its fold-to-fold scatter marks an over-fit; and a mechanism that lowers χ² but leaves the
//! located mismatch in place has explained nothing. `unexplained` is then the honest answer.

use serde::Serialize;

use crate::locate::MismatchRow;
use crate::stats::{chi2_sf, f_sf};

/// Level below which the base model's χ² is taken as a misfit beyond the noise.
pub const GOF_ALPHA: f64 = 1e-3;
/// Fraction of the base model's excess χ² (χ² − dof) a mechanism must explain.
pub const GATE_EXPLAINED: f64 = 0.5;
/// Fraction of the excess that lets a candidate through with some flagged test left, when its
/// own fit passes the goodness-of-fit test (the test left flags the candidate's form, not a
/// missed mechanism: the residual structure is below the noise in χ²).
pub const GATE_EXPLAINED_ADEQUATE: f64 = 0.8;
/// A candidate whose held-out error is worse than the base's by more than this many standard
/// errors is refused. The fold-to-fold scatter is large (about ten folds, each an
/// extrapolation to a held-out level), so demanding a significant improvement would refuse real
/// mechanisms that the likelihood ratio finds at p < 10⁻⁷; the guard refuses what predicts worse.
pub const CV_SE_MULTIPLE: f64 = 1.0;

/// p-value of the scaled likelihood-ratio statistic `t` = Δχ²/φ̂ for `k` extra parameters of
/// which the first (the strength) has its null on the boundary when `one_sided` (Self & Liang
/// 1987: the mixture ½χ²_{k−1} + ½χ²_k; the shape parameters are then not identified under the
/// null, which this reference treats as if they were, a mild anti-conservatism the gate and the
/// cross-validation cover).
pub fn lrt_pvalue(t: f64, k: usize, one_sided: bool) -> f64 {
    if t <= 1e-12 {
        return 1.0;
    }
    let k = k as f64;
    if one_sided {
        0.5 * chi2_sf(t, k - 1.0) + 0.5 * chi2_sf(t, k)
    } else {
        chi2_sf(t, k)
    }
}

/// Overdispersion φ̂ = χ²/dof of a fit, floored at 1 (never sharpen a test).
pub fn overdispersion(chi2: f64, dof: usize) -> f64 {
    (chi2 / dof.max(1) as f64).max(1.0)
}

/// p-value of the base model's goodness of fit. With given errors χ² ~ χ²_dof; with errors
/// estimated from the data's own scatter on `error_dof` degrees of freedom, χ²/dof ~ F(dof,
/// error_dof) (the estimate's own uncertainty widens the reference).
pub fn gof_pvalue(chi2: f64, dof: usize, error_dof: Option<usize>) -> f64 {
    match error_dof {
        Some(e) if e > 0 => f_sf(chi2 / dof.max(1) as f64, dof as f64, e as f64),
        _ => chi2_sf(chi2, dof as f64),
    }
}

/// Held-out squared error of one model per cross-validation fold.
#[derive(Clone, Debug, Default)]
pub struct FoldErrors {
    /// Σ r² over each fold's held-out residuals.
    pub ss: Vec<f64>,
    /// Number of held-out residuals per fold.
    pub n: Vec<usize>,
}

impl FoldErrors {
    /// RMS of all held-out residuals.
    pub fn rmse(&self) -> f64 {
        let n: usize = self.n.iter().sum();
        if n == 0 {
            f64::NAN
        } else {
            (self.ss.iter().sum::<f64>() / n as f64).sqrt()
        }
    }
}

/// Difference of the held-out mean-square error (candidate − base; negative = better) and its
/// standard error from the fold-to-fold scatter of the paired differences.
pub fn cv_difference(cand: &FoldErrors, base: &FoldErrors) -> (f64, f64) {
    let n: usize = base.n.iter().sum();
    let f = base.ss.len();
    if n == 0 || f == 0 {
        return (0.0, f64::INFINITY);
    }
    // Each fold's contribution to the total difference of the mean square.
    let d: Vec<f64> = cand
        .ss
        .iter()
        .zip(&base.ss)
        .map(|(c, b)| (c - b) / n as f64)
        .collect();
    let total: f64 = d.iter().sum();
    if f < 2 {
        return (total, f64::INFINITY);
    }
    let mean = total / f as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (f - 1) as f64;
    (total, (f as f64 * var).sqrt())
}

/// What the goodness-of-fit gate found for one candidate.
#[derive(Clone, Debug, Serialize)]
pub struct Gate {
    /// Fraction of the base's excess χ² (χ² − dof) the candidate removes (NaN when the base
    /// has no excess).
    pub explained: f64,
    /// The base's flagged structure tests still flagged after the candidate (variable,
    /// observable, test).
    pub structure_left: Vec<String>,
    pub passed: bool,
}

/// The key of a mismatch row, to find the same test after a fit.
fn key(r: &MismatchRow) -> (String, String, String) {
    (r.variable.clone(), r.observable.clone(), r.test.clone())
}

/// The base fit and one candidate's fit, as the gate sees them.
pub struct GateInput<'a> {
    pub base_inadequate: bool,
    pub chi2_base: f64,
    pub dof_base: usize,
    pub chi2_cand: f64,
    /// Goodness-of-fit p-value of the candidate's own fit.
    pub gof_cand: f64,
    pub before: &'a [MismatchRow],
    pub after: &'a [MismatchRow],
}

/// The gate: when the base model is inadequate, a candidate must explain at least
/// [`GATE_EXPLAINED`] of its excess χ² and leave none of the flagged structure tests flagged,
/// or explain [`GATE_EXPLAINED_ADEQUATE`] of it with a fit that passes the goodness of fit.
pub fn gate(g: &GateInput<'_>) -> Gate {
    let GateInput {
        base_inadequate,
        chi2_base,
        dof_base,
        chi2_cand,
        gof_cand,
        before,
        after,
    } = *g;
    let excess = chi2_base - dof_base as f64;
    let explained = if excess > 0.0 {
        (chi2_base - chi2_cand) / excess
    } else {
        f64::NAN
    };
    let structure_left: Vec<String> = before
        .iter()
        .filter(|r| r.significant)
        .filter(|r| after.iter().any(|a| key(a) == key(r) && a.significant))
        .map(|r| format!("{} {} {}", r.observable, r.test, r.variable))
        .collect();
    let passed = !base_inadequate
        || (structure_left.is_empty() && explained >= GATE_EXPLAINED)
        || (explained >= GATE_EXPLAINED_ADEQUATE && gof_cand >= GOF_ALPHA);
    Gate {
        explained,
        structure_left,
        passed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(var: &str, sig: bool) -> MismatchRow {
        MismatchRow {
            variable: var.into(),
            observable: "mu".into(),
            test: "runs".into(),
            statistic: 0.0,
            p_value: if sig { 1e-9 } else { 0.5 },
            significant: sig,
            where_: String::new(),
        }
    }

    #[test]
    fn one_parameter_lrt_is_the_chi_bar_mixture() {
        // ½ P(χ²₁ > 3.84) = 0.025; a two-sided parameter gives 0.05.
        assert!((lrt_pvalue(3.841_458_8, 1, true) - 0.025).abs() < 1e-6);
        assert!((lrt_pvalue(3.841_458_8, 1, false) - 0.05).abs() < 1e-6);
        // Two parameters, one on its boundary: ½χ²₁ + ½χ²₂ at 5.99 = ½(0.0144) + ½(0.05).
        let p = lrt_pvalue(5.991_464_5, 2, true);
        assert!(
            (p - 0.5 * (chi2_sf(5.991_464_5, 1.0) + 0.05)).abs() < 1e-9,
            "{p}"
        );
        assert_eq!(lrt_pvalue(0.0, 2, true), 1.0);
    }

    #[test]
    fn estimated_errors_widen_the_goodness_of_fit_reference() {
        // χ²/dof = 1.3 on 600 dof: a misfit with known errors, not with errors estimated on 60.
        assert!(gof_pvalue(780.0, 600, None) < 1e-4);
        assert!(gof_pvalue(780.0, 600, Some(60)) > 0.05);
    }

    #[test]
    fn cv_difference_has_the_fold_scatter_as_its_error() {
        let base = FoldErrors {
            ss: vec![10.0, 10.0, 10.0, 10.0],
            n: vec![10; 4],
        };
        let same = FoldErrors {
            ss: vec![9.0, 9.0, 9.0, 9.0],
            n: vec![10; 4],
        };
        let (d, se) = cv_difference(&same, &base);
        assert!((d + 0.1).abs() < 1e-12 && se < 1e-12);
        let noisy = FoldErrors {
            ss: vec![2.0, 18.0, 2.0, 14.0],
            n: vec![10; 4],
        };
        let (d, se) = cv_difference(&noisy, &base);
        assert!((d + 0.1).abs() < 1e-12);
        assert!(se > 0.3, "{se}");
    }

    #[test]
    fn gate_needs_the_flagged_structure_gone_and_most_of_the_excess() {
        let before = [row("d_mm", true), row("P_Pa", false)];
        let fixed = [row("d_mm", false), row("P_Pa", false)];
        let left = [row("d_mm", true), row("P_Pa", false)];
        let input = |chi2_cand: f64, gof_cand: f64, after: &'static [MismatchRow]| GateInput {
            base_inadequate: true,
            chi2_base: 1000.0,
            dof_base: 100,
            chi2_cand,
            gof_cand,
            before: &[],
            after,
        };
        let leak = |v: [MismatchRow; 2]| -> &'static [MismatchRow] { Box::leak(Box::new(v)) };
        let (fixed, left) = (leak(fixed), leak(left));
        let before: &'static [MismatchRow] = leak(before);
        // χ² 1000 on 100 dof: excess 900.
        let g = |c, p, a| {
            gate(&GateInput {
                before,
                ..input(c, p, a)
            })
        };
        assert!(g(200.0, 1e-6, fixed).passed);
        let r = g(200.0, 1e-6, left);
        assert!(!r.passed && r.structure_left == ["mu runs d_mm"]);
        // Structure left, but 89 % of the excess explained by a fit that passes the χ² test.
        assert!(g(200.0, 0.2, left).passed);
        let r = g(900.0, 0.2, fixed);
        assert!(!r.passed && (r.explained - 1.0 / 9.0).abs() < 1e-12);
        // An adequate base: nothing to explain, the gate is open.
        let open = GateInput {
            base_inadequate: false,
            chi2_base: 100.0,
            dof_base: 100,
            chi2_cand: 90.0,
            gof_cand: 0.5,
            before: &[],
            after: &[],
        };
        assert!(gate(&open).passed);
    }
}
