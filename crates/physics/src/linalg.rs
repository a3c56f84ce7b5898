//! Small dense linear algebra and one Levenberg–Marquardt shared by the least-squares fits (the
//! tribology fit, the closure calibration, and the calibrations of `sweep-diagnose`), so there
//! is one solver to test.

#[allow(clippy::needless_range_loop)] // index notation mirrors the textbook algorithm
/// Solves the symmetric positive-definite system `a x = b` by Cholesky; `None` if singular.
pub fn cholesky_solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    Some(x)
}

/// JᵀJ for the param-major Jacobian `jac[j][k]`, and Jᵀr.
pub fn normal_equations(jac: &[Vec<f64>], res: &[f64]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let p = jac.len();
    let mut a = vec![vec![0.0; p]; p];
    let mut g = vec![0.0; p];
    for i in 0..p {
        for j in 0..=i {
            let s: f64 = jac[i].iter().zip(&jac[j]).map(|(x, y)| x * y).sum();
            a[i][j] = s;
            a[j][i] = s;
        }
        g[i] = jac[i].iter().zip(res).map(|(x, y)| x * y).sum();
    }
    (a, g)
}

/// The end point of [`levenberg_marquardt`].
pub struct LmOutcome {
    /// The parameters at the end.
    pub theta: Vec<f64>,
    /// Σ r² there.
    pub chi2: f64,
    /// The Jacobian there (param-major).
    pub jac: Vec<Vec<f64>>,
    /// Iterations used.
    pub iterations: usize,
}

/// A small Levenberg–Marquardt (Marquardt's diagonal scaling) for `n` weighted residuals.
/// `eval(θ, r, J)` fills r_k and the param-major Jacobian `J[j][k]` and returns `false` when θ
/// is outside the admissible set. `None` when the start itself is not admissible.
pub fn levenberg_marquardt<F>(
    mut theta: Vec<f64>,
    n: usize,
    max_iterations: usize,
    eval: F,
) -> Option<LmOutcome>
where
    F: Fn(&[f64], &mut [f64], &mut [Vec<f64>]) -> bool,
{
    let p = theta.len();
    let mut res = vec![0.0; n];
    let mut jac = vec![vec![0.0; n]; p];
    if !eval(&theta, &mut res, &mut jac) {
        return None;
    }
    let mut chi2: f64 = res.iter().map(|r| r * r).sum();
    let mut trial_res = vec![0.0; n];
    let mut trial_jac = vec![vec![0.0; n]; p];
    let mut lambda = 1e-3;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let (a, g) = normal_equations(&jac, &res);
        let dmax = (0..p).map(|i| a[i][i]).fold(0.0, f64::max);
        let mut improved = false;
        let mut converged = false;
        for _ in 0..30 {
            let mut damped = a.clone();
            for i in 0..p {
                damped[i][i] += lambda * a[i][i].max(1e-12 * dmax).max(1e-300);
            }
            let neg_g: Vec<f64> = g.iter().map(|x| -x).collect();
            let Some(step) = cholesky_solve(&damped, &neg_g) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = theta.iter().zip(&step).map(|(t, s)| t + s).collect();
            if eval(&trial, &mut trial_res, &mut trial_jac) {
                let new_chi2: f64 = trial_res.iter().map(|r| r * r).sum();
                if new_chi2.is_finite() && new_chi2 <= chi2 {
                    let rel = (chi2 - new_chi2) / chi2.max(1e-300);
                    let small = step
                        .iter()
                        .zip(&theta)
                        .all(|(s, t)| s.abs() <= 1e-10 * (1.0 + t.abs()));
                    theta = trial;
                    std::mem::swap(&mut res, &mut trial_res);
                    std::mem::swap(&mut jac, &mut trial_jac);
                    chi2 = new_chi2;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = true;
                    converged = rel < 1e-14 || small;
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved || converged {
            break;
        }
    }
    Some(LmOutcome {
        theta,
        chi2,
        jac,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::{cholesky_solve, levenberg_marquardt};

    #[test]
    fn solves_a_known_spd_system_and_refuses_an_indefinite_one() {
        // [[4, 2], [2, 3]] x = [2, 1] has the solution x = [0.5, 0].
        let a = vec![vec![4.0, 2.0], vec![2.0, 3.0]];
        let x = cholesky_solve(&a, &[2.0, 1.0]).unwrap();
        assert!((x[0] - 0.5).abs() < 1e-15 && x[1].abs() < 1e-15, "{x:?}");
        let indefinite = vec![vec![1.0, 2.0], vec![2.0, 1.0]];
        assert!(cholesky_solve(&indefinite, &[1.0, 1.0]).is_none());
    }

    #[test]
    fn lm_solves_a_nonlinear_exponential_fit() {
        // y = 2 exp(-0.7 t) exactly: LM from (1, -0.1) must find (2, -0.7).
        let t: Vec<f64> = (0..8).map(|k| k as f64 * 0.5).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (-0.7 * t).exp()).collect();
        let out = levenberg_marquardt(vec![1.0, -0.1], t.len(), 200, |th, r, j| {
            for k in 0..t.len() {
                let e = (th[1] * t[k]).exp();
                r[k] = th[0] * e - y[k];
                j[0][k] = e;
                j[1][k] = th[0] * t[k] * e;
            }
            true
        })
        .unwrap();
        assert!((out.theta[0] - 2.0).abs() < 1e-8, "{:?}", out.theta);
        assert!((out.theta[1] + 0.7).abs() < 1e-8, "{:?}", out.theta);
        assert!(out.chi2 < 1e-15);
    }
}
