//! Batch-to-batch variation as a random effect of the sample, not as physics.
//!
//! Grains are coated in batches (Section 2: 1 kg at a time), and a laboratory's batches differ:
//! every point of one batch (one grain size d and coating b) may sit above or below the model
//! by a common offset. Such offsets are modelled as a random effect per batch and observable,
//! δ ~ N(0, τ² σ²), τ in units of the point error σ (Kennedy & O'Hagan 2001; a variance
//! component, as in a linear mixed model). The residuals r of a batch of n points then have the
//! covariance I + τ² 11ᵀ, and −2 ln L = rᵀ(I + τ²11ᵀ)⁻¹r + ln(1 + nτ²). Both terms are written
//! as sums of squares so the least-squares fit estimates τ with the physics: the whitened
//! residuals r̃ = r − a r̄ 1 with a = 1 − 1/√(1 + nτ²) give Σ r̃² = rᵀV⁻¹r, and one
//! pseudo-residual √ln(1 + nτ²) per batch carries the determinant. At τ = 0 both reduce to the
//! ordinary χ².

use crate::recordings::RheoPoint;

/// Batch index of every point: one batch per (d, b).
pub fn batches(pts: &[RheoPoint]) -> (Vec<usize>, usize) {
    let mut keys: Vec<(u64, u64)> = pts.iter().map(|p| (p.d.to_bits(), p.b.to_bits())).collect();
    let mut levels = keys.clone();
    levels.sort_unstable();
    levels.dedup();
    let idx = keys
        .drain(..)
        .map(|k| levels.binary_search(&k).unwrap_or(0))
        .collect();
    (idx, levels.len())
}

/// Whitens `r` (n_obs residuals per point of `idx`, in order) in place for batch variances
/// `tau[o]` per observable, and returns the determinant pseudo-residuals (one per batch and
/// observable present in `idx`).
pub fn whiten(
    r: &mut [f64],
    idx: &[usize],
    batch: &[usize],
    n_batches: usize,
    tau: &[f64],
) -> Vec<f64> {
    let n_obs = tau.len();
    let mut pseudo = Vec::with_capacity(n_batches * n_obs);
    for (o, t) in tau.iter().enumerate() {
        let t2 = t * t;
        let mut sum = vec![0.0; n_batches];
        let mut cnt = vec![0usize; n_batches];
        for (j, &k) in idx.iter().enumerate() {
            sum[batch[k]] += r[j * n_obs + o];
            cnt[batch[k]] += 1;
        }
        let a: Vec<f64> = cnt
            .iter()
            .map(|&n| 1.0 - 1.0 / (1.0 + n as f64 * t2).sqrt())
            .collect();
        for (j, &k) in idx.iter().enumerate() {
            let g = batch[k];
            r[j * n_obs + o] -= a[g] * sum[g] / cnt[g] as f64;
        }
        pseudo.extend(
            cnt.iter()
                .filter(|n| **n > 0)
                .map(|&n| (1.0 + n as f64 * t2).ln().sqrt()),
        );
    }
    pseudo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whitened_chi2_is_the_gls_quadratic_form_plus_the_log_determinant() {
        // Two batches, one observable; the exact −2 ln L by the closed-form inverse.
        let r0 = [1.0, 2.0, 0.5, -1.0, 0.3];
        let batch = [0, 0, 0, 1, 1];
        let idx: Vec<usize> = (0..5).collect();
        let tau = 0.7;
        let mut r = r0.to_vec();
        let pseudo = whiten(&mut r, &idx, &batch, 2, &[tau]);
        let got: f64 = r.iter().chain(&pseudo).map(|v| v * v).sum();
        let mut want = 0.0;
        for g in 0..2 {
            let v: Vec<f64> = (0..5).filter(|k| batch[*k] == g).map(|k| r0[k]).collect();
            let n = v.len() as f64;
            let s: f64 = v.iter().sum();
            let ss: f64 = v.iter().map(|x| x * x).sum();
            want += ss - tau * tau / (1.0 + n * tau * tau) * s * s + (1.0 + n * tau * tau).ln();
        }
        assert!((got - want).abs() < 1e-12, "{got} {want}");
        // τ = 0: nothing changes and the determinant terms vanish.
        let mut r = r0.to_vec();
        let pseudo = whiten(&mut r, &idx, &batch, 2, &[0.0]);
        assert_eq!(r, r0.to_vec());
        assert!(pseudo.iter().all(|p| *p == 0.0));
    }
}
