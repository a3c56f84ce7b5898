//! Bounded Levenberg–Marquardt for weighted least squares.
//!
//! The caller supplies error-normalised residuals r_i(θ) = (y_i − f_i(θ))/σ_i, so χ² = Σ r_i².
//! Bounds are handled by projection: a trial step is clipped into [lo, hi]; a parameter pinned at
//! a bound whose gradient pushes outward is frozen for that step (active set), so a mechanism
//! whose best value is zero converges onto the bound instead of oscillating. The Jacobian is by
//! forward differences. The covariance is (JᵀJ)⁻¹ over the free (not pinned) parameters.

use crate::error::{DiagnoseError, Result};

/// One fitted parameter's definition.
#[derive(Clone, Debug)]
pub struct ParamSpec {
    pub name: String,
    pub lo: f64,
    pub hi: f64,
    /// Typical magnitude, sets the finite-difference step (step = 1e-6 · scale).
    pub scale: f64,
}

/// What a fit returns.
#[derive(Clone, Debug)]
pub struct FitResult {
    pub theta: Vec<f64>,
    pub chi2: f64,
    /// Covariance of the parameters (rows/columns of pinned parameters are zero).
    pub cov: Vec<Vec<f64>>,
    pub iterations: usize,
    /// Parameters sitting on a bound at the optimum.
    pub at_bound: Vec<bool>,
    pub residuals: Vec<f64>,
}

impl FitResult {
    /// 1σ standard error of parameter `k` (0 for pinned parameters).
    pub fn stderr(&self, k: usize) -> f64 {
        self.cov[k][k].max(0.0).sqrt()
    }
}

/// Options for [`fit`].
#[derive(Clone, Copy, Debug)]
pub struct LmOptions {
    pub max_iter: usize,
    /// Stop when the relative χ² decrease of an accepted step falls below this.
    pub ftol: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iter: 200,
            ftol: 1e-9,
        }
    }
}

fn chi2_of(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The Cholesky solver is shared with the tribology fit of `sweep-physics`.
pub use sweep_physics::linalg::cholesky_solve;

/// Inverse of an SPD matrix (column by column through [`cholesky_solve`]).
pub fn spd_inverse(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut inv = vec![vec![0.0; n]; n];
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        let col = cholesky_solve(a, &e)?;
        for i in 0..n {
            inv[i][j] = col[i];
        }
    }
    Some(inv)
}

fn jacobian<F>(f: &mut F, theta: &[f64], r0: &[f64], specs: &[ParamSpec]) -> Result<Vec<Vec<f64>>>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>>,
{
    // j[k][i] = ∂r_i/∂θ_k (stored by parameter for cache-friendly normal equations).
    let mut jac = Vec::with_capacity(theta.len());
    let mut t = theta.to_vec();
    for k in 0..theta.len() {
        let mut h = 1e-6 * specs[k].scale.max(theta[k].abs());
        // Step inward when at the upper bound so the probe stays feasible.
        if t[k] + h > specs[k].hi {
            h = -h;
        }
        t[k] = theta[k] + h;
        let r1 = f(&t)?;
        t[k] = theta[k];
        jac.push(r1.iter().zip(r0).map(|(a, b)| (a - b) / h).collect());
    }
    Ok(jac)
}

/// Fits `theta0` (clipped into bounds) by bounded Levenberg–Marquardt.
pub fn fit<F>(
    model: &str,
    mut f: F,
    theta0: &[f64],
    specs: &[ParamSpec],
    opts: LmOptions,
) -> Result<FitResult>
where
    F: FnMut(&[f64]) -> Result<Vec<f64>>,
{
    let p = theta0.len();
    let clip = |t: &mut [f64]| {
        for k in 0..p {
            t[k] = t[k].clamp(specs[k].lo, specs[k].hi);
        }
    };
    let mut theta = theta0.to_vec();
    clip(&mut theta);
    let mut r = f(&theta)?;
    if r.iter().any(|v| !v.is_finite()) {
        return Err(DiagnoseError::Fit {
            model: model.into(),
            reason: "non-finite residual at the starting point".into(),
        });
    }
    let mut chi2 = chi2_of(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut jac = jacobian(&mut f, &theta, &r, specs)?;
    let mut pinned = vec![false; p];
    while iterations < opts.max_iter {
        iterations += 1;
        // Normal equations A = JᵀJ, g = −Jᵀr (descent direction for χ²).
        let mut a = vec![vec![0.0; p]; p];
        let mut g = vec![0.0; p];
        for i in 0..p {
            g[i] = -jac[i].iter().zip(&r).map(|(j, r)| j * r).sum::<f64>();
            for k in 0..=i {
                let v: f64 = jac[i].iter().zip(&jac[k]).map(|(a, b)| a * b).sum();
                a[i][k] = v;
                a[k][i] = v;
            }
        }
        // Active set: pin parameters at a bound whose descent direction points outward.
        for k in 0..p {
            let at_lo = theta[k] <= specs[k].lo && g[k] < 0.0;
            let at_hi = theta[k] >= specs[k].hi && g[k] > 0.0;
            pinned[k] = at_lo || at_hi;
        }
        let free: Vec<usize> = (0..p).filter(|k| !pinned[*k]).collect();
        if free.is_empty() {
            break;
        }
        let mut improved = false;
        for _ in 0..30 {
            let m = free.len();
            let mut am = vec![vec![0.0; m]; m];
            let mut gm = vec![0.0; m];
            for (ii, &i) in free.iter().enumerate() {
                gm[ii] = g[i];
                for (kk, &k) in free.iter().enumerate() {
                    am[ii][kk] = a[i][k];
                }
                // Marquardt scaling with a floor so zero-curvature directions stay solvable.
                am[ii][ii] += lambda * a[i][i].max(1e-12);
            }
            let step = match cholesky_solve(&am, &gm) {
                Some(s) => s,
                None => {
                    lambda *= 10.0;
                    continue;
                }
            };
            let mut trial = theta.clone();
            for (ii, &i) in free.iter().enumerate() {
                trial[i] += step[ii];
            }
            clip(&mut trial);
            // A trial the model refuses (e.g. a closure with φ_m ≤ 0 inside the box) is a
            // rejected step, not the end of the fit.
            let Ok(rt) = f(&trial) else {
                lambda *= 10.0;
                if lambda > 1e12 {
                    break;
                }
                continue;
            };
            let ct = chi2_of(&rt);
            if ct.is_finite() && ct < chi2 {
                let rel = (chi2 - ct) / chi2.max(1e-300);
                theta = trial;
                r = rt;
                chi2 = ct;
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if rel < opts.ftol {
                    iterations = opts.max_iter;
                }
                break;
            }
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
        if !improved {
            break;
        }
        jac = jacobian(&mut f, &theta, &r, specs)?;
    }
    // Covariance over the parameters not on a bound.
    let at_bound: Vec<bool> = (0..p)
        .map(|k| {
            let tol = 1e-9 * specs[k].scale;
            theta[k] <= specs[k].lo + tol || theta[k] >= specs[k].hi - tol
        })
        .collect();
    let free: Vec<usize> = (0..p).filter(|k| !at_bound[*k]).collect();
    let m = free.len();
    let mut am = vec![vec![0.0; m]; m];
    for (ii, &i) in free.iter().enumerate() {
        for (kk, &k) in free.iter().enumerate() {
            am[ii][kk] = jac[i].iter().zip(&jac[k]).map(|(a, b)| a * b).sum();
        }
    }
    let mut cov = vec![vec![0.0; p]; p];
    if let Some(inv) = spd_inverse(&am) {
        for (ii, &i) in free.iter().enumerate() {
            for (kk, &k) in free.iter().enumerate() {
                cov[i][k] = inv[ii][kk];
            }
        }
    } else {
        for k in free {
            cov[k][k] = f64::INFINITY;
        }
    }
    Ok(FitResult {
        theta,
        chi2,
        cov,
        iterations,
        at_bound,
        residuals: r,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, lo: f64, hi: f64) -> ParamSpec {
        ParamSpec {
            name: name.into(),
            lo,
            hi,
            scale: 1.0,
        }
    }

    #[test]
    fn recovers_exponential_and_its_error() {
        // y = a e^{-k x}, σ = 0.01; exact data → exact parameters, and the covariance
        // must equal the analytic (JᵀJ)⁻¹.
        let xs: Vec<f64> = (0..30).map(|i| i as f64 * 0.1).collect();
        let (a, k) = (2.0, 0.7);
        let ys: Vec<f64> = xs.iter().map(|x| a * (-k * x).exp()).collect();
        let res = |t: &[f64]| -> Result<Vec<f64>> {
            Ok(xs
                .iter()
                .zip(&ys)
                .map(|(x, y)| (y - t[0] * (-t[1] * x).exp()) / 0.01)
                .collect())
        };
        let specs = [spec("a", 0.0, 10.0), spec("k", 0.0, 5.0)];
        let fr = fit("exp", res, &[1.0, 0.2], &specs, LmOptions::default()).unwrap();
        assert!((fr.theta[0] - a).abs() < 1e-6, "{:?}", fr.theta);
        assert!((fr.theta[1] - k).abs() < 1e-6);
        let mut ja = 0.0;
        let mut jk = 0.0;
        let mut jak = 0.0;
        for x in &xs {
            let da = (-k * x).exp() / 0.01;
            let dk = -a * x * (-k * x).exp() / 0.01;
            ja += da * da;
            jk += dk * dk;
            jak += da * dk;
        }
        let det = ja * jk - jak * jak;
        assert!((fr.cov[0][0] - jk / det).abs() / (jk / det) < 1e-3);
        assert!((fr.cov[1][1] - ja / det).abs() / (ja / det) < 1e-3);
    }

    #[test]
    fn a_refused_trial_is_a_rejected_step() {
        // The model refuses t > 1.5 inside the box [0, 10]; r = atan(t − 1) from t = 0 has its
        // Gauss–Newton step to t ≈ 1.57, in the refused region; the optimum t = 1 is found.
        let res = |t: &[f64]| -> Result<Vec<f64>> {
            if t[0] > 1.5 {
                return Err(DiagnoseError::Insufficient("refused".into()));
            }
            Ok(vec![(t[0] - 1.0).atan()])
        };
        let specs = [spec("t", 0.0, 10.0)];
        let fr = fit("refuse", res, &[0.0], &specs, LmOptions::default()).unwrap();
        assert!((fr.theta[0] - 1.0).abs() < 1e-6, "{:?}", fr.theta);
    }

    #[test]
    fn converges_onto_lower_bound() {
        // Best unconstrained value is −1, the bound is 0: the fit must stop at 0, flag it.
        let res = |t: &[f64]| -> Result<Vec<f64>> { Ok(vec![t[0] + 1.0, 2.0 * (t[1] - 3.0)]) };
        let specs = [spec("s", 0.0, 10.0), spec("b", -10.0, 10.0)];
        let fr = fit("bound", res, &[2.0, 0.0], &specs, LmOptions::default()).unwrap();
        assert_eq!(fr.theta[0], 0.0);
        assert!(fr.at_bound[0] && !fr.at_bound[1]);
        assert!((fr.theta[1] - 3.0).abs() < 1e-6);
        assert!((fr.chi2 - 1.0).abs() < 1e-9);
    }
}
