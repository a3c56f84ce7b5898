//! The statistical tests used to locate mismatches and to accept a mechanism: normal, χ² and F
//! tails (the special functions from `statrs`), the 50:50 χ̄² mixture for a parameter on its
//! bound, the Wald–Wolfowitz runs test, Spearman's rank correlation, a binned-mean χ² test, and
//! the Gauss–Hermite rule of the spreads' quadratures.

use std::f64::consts::PI;

/// Standard normal upper tail P(Z > z) (statrs).
pub fn normal_sf(z: f64) -> f64 {
    0.5 * statrs::function::erf::erfc(z / std::f64::consts::SQRT_2)
}

/// Standard normal quantile Φ⁻¹(p) for p in (0, 1) (statrs).
pub fn normal_quantile(p: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    Normal::standard().inverse_cdf(p)
}

/// χ² upper tail P(X > x) with `k` degrees of freedom: the regularised upper incomplete gamma
/// Q(k/2, x/2) (statrs).
pub fn chi2_sf(x: f64, k: f64) -> f64 {
    if k <= 0.0 {
        return if x > 0.0 { 0.0 } else { 1.0 };
    }
    if x <= 0.0 {
        return 1.0;
    }
    statrs::function::gamma::gamma_ur(k / 2.0, x / 2.0)
}

/// p-value of a likelihood-ratio statistic `t` = Δχ² for ONE parameter whose null value lies
/// on the boundary of its range (Self & Liang 1987): the null distribution is the 50:50
/// mixture ½χ²₀ + ½χ²₁, so p = ½ P(χ²₁ > t) for t > 0 and 1 for t = 0.
pub fn chibar2_pvalue(t: f64) -> f64 {
    if t <= 1e-12 {
        1.0
    } else {
        0.5 * chi2_sf(t, 1.0)
    }
}

/// Upper tail P(F > x) of Fisher's F distribution with (d1, d2) degrees of freedom (statrs).
pub fn f_sf(x: f64, d1: f64, d2: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, FisherSnedecor};
    if x <= 0.0 {
        return 1.0;
    }
    FisherSnedecor::new(d1, d2).map_or(f64::NAN, |f| f.sf(x))
}

/// χ²₁ quantile used for profile-likelihood / Wald intervals at 95 %.
pub const CHI2_1_95: f64 = 3.841_458_820_694_124;

/// Result of one structure test.
#[derive(Clone, Debug, PartialEq)]
pub struct TestResult {
    /// The statistic (z for runs and Spearman, χ² for binned means).
    pub statistic: f64,
    /// Two-sided (runs, Spearman) or upper-tail (χ²) p-value.
    pub p_value: f64,
}

/// Wald–Wolfowitz runs test on the signs of `residuals` taken in the given order (already sorted
/// along the variable under test). Too FEW runs means residuals of one sign cluster along the
/// variable, the signature of a missing smooth term; the test is two-sided.
pub fn runs_test(residuals: &[f64]) -> TestResult {
    let signs: Vec<bool> = residuals
        .iter()
        .filter(|r| **r != 0.0)
        .map(|r| *r > 0.0)
        .collect();
    let n1 = signs.iter().filter(|s| **s).count() as f64;
    let n2 = signs.len() as f64 - n1;
    if n1 < 1.0 || n2 < 1.0 {
        return TestResult {
            statistic: 0.0,
            p_value: 1.0,
        };
    }
    let runs = 1.0 + signs.windows(2).filter(|w| w[0] != w[1]).count() as f64;
    let n = n1 + n2;
    let mean = 2.0 * n1 * n2 / n + 1.0;
    let var = 2.0 * n1 * n2 * (2.0 * n1 * n2 - n) / (n * n * (n - 1.0));
    if var <= 0.0 {
        return TestResult {
            statistic: 0.0,
            p_value: 1.0,
        };
    }
    let z = (runs - mean) / var.sqrt();
    TestResult {
        statistic: z,
        p_value: (2.0 * normal_sf(z.abs())).min(1.0),
    }
}

/// Average ranks (ties share the mean rank), 1-based.
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|a, b| x[*a].total_cmp(&x[*b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for k in &idx[i..=j] {
            r[*k] = rank;
        }
        i = j + 1;
    }
    r
}

/// Spearman rank correlation between `x` and `y`, with the two-sided p-value of
/// z = ρ √(n − 1) (normal approximation, fine for n ≳ 20).
pub fn spearman(x: &[f64], y: &[f64]) -> TestResult {
    let n = x.len().min(y.len());
    if n < 4 {
        return TestResult {
            statistic: 0.0,
            p_value: 1.0,
        };
    }
    let rx = ranks(&x[..n]);
    let ry = ranks(&y[..n]);
    let mx = rx.iter().sum::<f64>() / n as f64;
    let my = ry.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        sxy += (rx[i] - mx) * (ry[i] - my);
        sxx += (rx[i] - mx).powi(2);
        syy += (ry[i] - my).powi(2);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        return TestResult {
            statistic: 0.0,
            p_value: 1.0,
        };
    }
    let rho = sxy / (sxx * syy).sqrt();
    let z = rho * ((n - 1) as f64).sqrt();
    TestResult {
        statistic: rho,
        p_value: (2.0 * normal_sf(z.abs())).min(1.0),
    }
}

/// Binned-mean χ²: the normalised residuals are grouped by `bins` (bin index per point); under
/// the null each bin mean of n_k unit-variance residuals has variance 1/n_k, so
/// Σ n_k m_k² ~ χ²(K). Returns the test and the per-bin (index, n, mean).
pub fn binned_chi2(residuals: &[f64], bins: &[usize]) -> (TestResult, Vec<(usize, usize, f64)>) {
    let nb = bins.iter().copied().max().map_or(0, |m| m + 1);
    let mut sum = vec![0.0; nb];
    let mut cnt = vec![0usize; nb];
    for (r, b) in residuals.iter().zip(bins) {
        sum[*b] += r;
        cnt[*b] += 1;
    }
    let mut stat = 0.0;
    let mut k = 0.0;
    let mut per = Vec::new();
    for b in 0..nb {
        if cnt[b] > 0 {
            let m = sum[b] / cnt[b] as f64;
            stat += cnt[b] as f64 * m * m;
            k += 1.0;
            per.push((b, cnt[b], m));
        }
    }
    (
        TestResult {
            statistic: stat,
            p_value: chi2_sf(stat, k),
        },
        per,
    )
}

/// Gauss–Hermite nodes and weights for ∫ f(z) φ(z) dz with φ the STANDARD NORMAL density
/// (probabilists' form): returns (z_i, w_i) with Σ w_i = 1. Computed by Newton iteration on the
/// physicists' Hermite polynomials (Numerical Recipes `gauher`), then rescaled.
pub fn gauss_hermite_normal(n: usize) -> (Vec<f64>, Vec<f64>) {
    let pim4 = PI.powf(-0.25);
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let m = n.div_ceil(2);
    let mut z = 0.0f64;
    for i in 0..m {
        z = match i {
            0 => (2.0 * n as f64 + 1.0).sqrt() - 1.85575 * (2.0 * n as f64 + 1.0).powf(-1.0 / 6.0),
            1 => z - 1.14 * (n as f64).powf(0.426) / z,
            2 => 1.86 * z - 0.86 * x[0],
            3 => 1.91 * z - 0.91 * x[1],
            _ => 2.0 * z - x[i - 2],
        };
        let mut pp = 0.0;
        for _ in 0..100 {
            let mut p1 = pim4;
            let mut p2 = 0.0;
            for j in 0..n {
                let p3 = p2;
                p2 = p1;
                p1 = z * (2.0 / (j as f64 + 1.0)).sqrt() * p2
                    - ((j as f64) / (j as f64 + 1.0)).sqrt() * p3;
            }
            pp = (2.0 * n as f64).sqrt() * p2;
            let z1 = z;
            z = z1 - p1 / pp;
            if (z - z1).abs() <= 1e-14 {
                break;
            }
        }
        x[i] = z;
        x[n - 1 - i] = -z;
        w[i] = 2.0 / (pp * pp);
        w[n - 1 - i] = w[i];
    }
    // Physicists' ∫ e^{-x²} f(x) dx → probabilists' E[f(Z)] with z = √2 x, weights / √π.
    let zs = x.iter().map(|v| v * std::f64::consts::SQRT_2).collect();
    let ws = w.iter().map(|v| v / PI.sqrt()).collect();
    (zs, ws)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tails_match_tables() {
        assert!((normal_sf(1.959_963_985) - 0.025).abs() < 1e-6);
        assert!((chi2_sf(3.841_458_82, 1.0) - 0.05).abs() < 1e-6);
        assert!((chi2_sf(18.307_038, 10.0) - 0.05).abs() < 1e-6);
        assert!((chi2_sf(124.342, 100.0) - 0.05).abs() < 1e-4);
        assert!((chibar2_pvalue(2.705_543_5) - 0.05).abs() < 1e-6);
        assert_eq!(chibar2_pvalue(0.0), 1.0);
        // F tables: F_0.05(10, 20) = 2.3479, F_0.01(5, 100) = 3.2059.
        assert!((f_sf(2.347_9, 10.0, 20.0) - 0.05).abs() < 1e-4);
        assert!((f_sf(3.205_9, 5.0, 100.0) - 0.01).abs() < 1e-4);
        for p in [1e-4, 0.01, 0.3, 0.5, 0.9, 0.999] {
            let z = normal_quantile(p);
            assert!((1.0 - normal_sf(z) - p).abs() < 1e-7 * p.max(1e-3), "p {p}");
        }
    }

    #[test]
    fn gauss_hermite_moments() {
        let (z, w) = gauss_hermite_normal(20);
        let m0: f64 = w.iter().sum();
        let m2: f64 = z.iter().zip(&w).map(|(z, w)| w * z * z).sum();
        let m4: f64 = z.iter().zip(&w).map(|(z, w)| w * z.powi(4)).sum();
        // E[e^{σZ}] = e^{σ²/2}
        let e: f64 = z.iter().zip(&w).map(|(z, w)| w * (0.7 * z).exp()).sum();
        assert!((m0 - 1.0).abs() < 1e-12);
        assert!((m2 - 1.0).abs() < 1e-10);
        assert!((m4 - 3.0).abs() < 1e-9);
        assert!((e - (0.245f64).exp()).abs() < 1e-10);
    }

    #[test]
    fn runs_and_spearman_detect_structure() {
        // Alternating signs: many runs, no trend.
        let alt: Vec<f64> = (0..40)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let blocks: Vec<f64> = (0..40).map(|i| if i < 20 { 1.0 } else { -1.0 }).collect();
        assert!(runs_test(&blocks).p_value < 1e-6);
        assert!(runs_test(&blocks).statistic < 0.0);
        let x: Vec<f64> = (0..40).map(|i| i as f64).collect();
        let trend: Vec<f64> = x
            .iter()
            .map(|v| v * 0.1 + if *v as i64 % 2 == 0 { 0.3 } else { -0.3 })
            .collect();
        assert!(spearman(&x, &trend).statistic > 0.9);
        assert!(spearman(&x, &alt).p_value > 0.5);
        let (t, per) = binned_chi2(&[1.0, 1.0, -1.0, -1.0], &[0, 0, 1, 1]);
        assert!((t.statistic - 4.0).abs() < 1e-12);
        assert_eq!(per.len(), 2);
    }
}
