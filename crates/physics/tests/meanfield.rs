//! The mean-field model (eqs. 9, 8, 11–12): Fig. 5 trends; the extended model (S1–S3): accuracy
//! of the integral against an independent reference and the closed form, normalisation, and the
//! smoother transition of Fig. 8.

use sweep_physics::*;

fn model(delta_l: f64) -> MeanField {
    MeanField::new(
        FrictionLaw::model(delta_l).unwrap(),
        Closure::paper_default(),
    )
}

fn ext(delta_l: f64) -> ExtendedMeanField {
    ExtendedMeanField::new(model(delta_l), ContactDistribution::default()).unwrap()
}

/// 31 log-spaced I in [1e-3, 1], as in Fig. 5.
fn i_grid(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 10f64.powf(-3.0 + 3.0 * k as f64 / (n - 1) as f64))
        .collect()
}

#[test]
fn hand_computed_point() {
    // I = 0.01, P/P* = 1e-4 → 𝓛̄/𝓛*∞ = 1; b̃ = 50 → μ_p = 0.275 (midpoint); closure by hand:
    // g = μ²/(μ²+K²)·(0.25+K²)/0.25 with K² = 0.000546875/0.02875.
    let m = model(0.9);
    let p = m.eval(0.01, 1e-4, 50.0).unwrap();
    assert!((p.mu_p_eff - 0.275).abs() < 1e-12);
    let k2 = 0.000546875 / 0.02875;
    let g = 0.275f64.powi(2) / (0.275f64.powi(2) + k2) * (0.25 + k2) / 0.25;
    let mu_c = 0.15 + 0.24 * g;
    let mu_d = 0.55 + 0.15 * g;
    let phi_c = 0.64 - 0.061 * g;
    let phi_m = 0.526 - 0.061 * g;
    assert!((p.mu - (mu_c + (mu_d - mu_c) * 0.01 / 0.36)).abs() < 1e-12);
    assert!((p.phi - (phi_c + (phi_m - phi_c) * 0.01)).abs() < 1e-12);
}

#[test]
fn fig5_high_pressure_is_the_dry_curve_low_pressure_the_lubricated_one() {
    let m = model(0.9);
    for i in i_grid(31) {
        let dry = m.eval_constant_mu_p(i, 0.5).unwrap();
        let hi = m.eval(i, 1e8, 5.0).unwrap();
        assert!(
            (hi.mu - dry.mu).abs() < 1e-6 && (hi.phi - dry.phi).abs() < 1e-6,
            "I = {i}"
        );
        let lub = m.eval_constant_mu_p(i, m.law.mu_lub(5.0)).unwrap();
        let lo = m.eval(i, 1e-14, 5.0).unwrap();
        assert!(
            (lo.mu - lub.mu).abs() < 1e-6 && (lo.phi - lub.phi).abs() < 1e-6,
            "I = {i}"
        );
        // and μ_lub(5) = 0.053 is close to the μ_p = μ_lub∞ reference curve.
        let inf = m.eval_constant_mu_p(i, 0.05).unwrap();
        assert!((lo.mu - inf.mu).abs() < 0.01);
        // Every curve lies between the two references.
        for p in [1e-7, 1e-5, 1e-3, 1e-1, 10.0] {
            let x = m.eval(i, p, 5.0).unwrap();
            assert!(
                x.mu <= dry.mu + 1e-12 && x.mu >= lub.mu - 1e-12,
                "I {i} P/P* {p}"
            );
            assert!(
                x.phi >= dry.phi - 1e-12 && x.phi <= lub.phi + 1e-12,
                "I {i} P/P* {p}"
            );
        }
    }
    // The I → 0 limit is dry whatever the pressure.
    let q = m.eval(1e-12, 1e-5, 5.0).unwrap();
    assert!((q.mu - 0.39).abs() < 1e-3 && (q.mu_p_eff - 0.5).abs() < 1e-3);
}

/// Largest drop of μ along increasing I: max over I1 < I2 of μ(I1) − μ(I2) (0 if monotone).
fn max_drop(mus: &[f64]) -> f64 {
    let mut peak = f64::NEG_INFINITY;
    let mut drop: f64 = 0.0;
    for &m in mus {
        peak = peak.max(m);
        drop = drop.max(peak - m);
    }
    drop
}

#[test]
fn fig5_intermediate_pressure_has_a_velocity_weakening_branch() {
    let m = model(0.9);
    let is = i_grid(61);
    let mus: Vec<f64> = is
        .iter()
        .map(|&i| m.eval(i, 1e-5, 5.0).unwrap().mu)
        .collect();
    let phis: Vec<f64> = is
        .iter()
        .map(|&i| m.eval(i, 1e-5, 5.0).unwrap().phi)
        .collect();
    // μ decreases with I over a branch, then rises again towards the inertial regime.
    let kmin = (0..mus.len())
        .min_by(|&a, &b| mus[a].total_cmp(&mus[b]))
        .unwrap();
    assert!(kmin > 0 && kmin < mus.len() - 1, "minimum inside the range");
    assert!(
        mus[0] - mus[kmin] > 0.1,
        "weakening by {}",
        mus[0] - mus[kmin]
    );
    assert!(mus[mus.len() - 1] > mus[kmin] + 0.1);
    // φ increases with I on the weakening branch (shear-densifying), then decreases.
    assert!(phis[kmin] > phis[0] + 0.01);
    assert!(max_drop(&mus) > 0.15);
    // At P ≫ P* there is no such branch.
    let dry: Vec<f64> = is
        .iter()
        .map(|&i| m.eval(i, 1e3, 5.0).unwrap().mu)
        .collect();
    assert!(max_drop(&dry) < 1e-9);
}

#[test]
fn fig5_larger_coating_lowers_mu_and_raises_phi() {
    let m = model(0.9);
    let bs = [1.0, 2.0, 3.5, 5.0];
    for i in i_grid(31).into_iter().filter(|&i| i >= 1e-2) {
        for w in bs.windows(2) {
            let (a, b) = (
                m.eval(i, 1e-5, w[0]).unwrap(),
                m.eval(i, 1e-5, w[1]).unwrap(),
            );
            assert!(
                b.mu < a.mu && b.phi > a.phi,
                "I {i}: b̃ {} -> {}",
                w[0],
                w[1]
            );
        }
    }
    // The lubricated plateau (P ≪ P*) is ordered at every I.
    for i in i_grid(31) {
        let (a, b) = (
            m.eval(i, 1e-14, 1.0).unwrap(),
            m.eval(i, 1e-14, 5.0).unwrap(),
        );
        assert!(b.mu < a.mu - 0.05 && b.phi > a.phi + 0.01, "I {i}");
    }
}

#[test]
fn fig5_smaller_delta_l_is_more_non_monotonic() {
    let is = i_grid(121);
    let drops: Vec<f64> = [0.3, 0.9, 2.0]
        .iter()
        .map(|&dl| {
            let m = model(dl);
            max_drop(
                &is.iter()
                    .map(|&i| m.eval(i, 1e-5, 5.0).unwrap().mu)
                    .collect::<Vec<_>>(),
            )
        })
        .collect();
    eprintln!("largest drop of mu(I) for dL = 0.3, 0.9, 2: {drops:?}");
    assert!(
        drops[0] > drops[1] + 0.01 && drops[1] > drops[2] + 0.03,
        "{drops:?}"
    );
}

#[test]
fn meanfield_rejects_non_physical_state() {
    let m = model(0.9);
    for (i, p, b, name) in [
        (0.0, 1.0, 1.0, "i"),
        (-1e-3, 1.0, 1.0, "i"),
        (f64::NAN, 1.0, 1.0, "i"),
        (0.1, 0.0, 1.0, "p_over_pstar"),
        (0.1, -1.0, 1.0, "p_over_pstar"),
        (0.1, f64::INFINITY, 1.0, "p_over_pstar"),
        (0.1, 1.0, -1.0, "b_tilde"),
    ] {
        for r in [m.eval(i, p, b), ext(0.9).eval(i, p, b)] {
            match r {
                Err(PhysicsError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("expected {name}, got {other:?}"),
            }
        }
    }
    let mut bad = model(0.9);
    bad.law.delta_l = -1.0;
    assert!(matches!(
        bad.eval(0.1, 1.0, 1.0),
        Err(PhysicsError::InvalidParameter {
            name: "delta_l",
            ..
        })
    ));
    assert!(matches!(
        ExtendedMeanField::new(
            model(0.9),
            ContactDistribution {
                beta: 2.0,
                ..Default::default()
            }
        ),
        Err(PhysicsError::InvalidParameter { name: "beta", .. })
    ));
    assert!(matches!(
        m.eval_constant_mu_p(0.1, -0.2),
        Err(PhysicsError::InvalidParameter { name: "mu_p", .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Extended model.

/// Independent reference for eq. (S1): trapezoid rule in w = ln(𝓛/𝓛_max) on [−60, 80] with step
/// 0.004 on the full integrand μ_p(λ e^w) α e^{2w}/(1 + e^{βw}), plus the exact upper tail of the
/// μ_lub part by its series, divided by the closed-form mass. Exponentially accurate for analytic
/// integrands (error ~ exp(−2π·strip/h) < 1e-40 here).
fn reference(law: &FrictionLaw, dist: &ContactDistribution, ln_lam: f64, b: f64) -> f64 {
    let (a, beta) = (dist.alpha, dist.beta);
    let (w0, w1, h) = (-60.0, 80.0, 0.004);
    let n = ((w1 - w0) / h) as usize;
    let f =
        |w: f64| law.mu_p((ln_lam + w).exp(), b) * a * (2.0 * w).exp() / (1.0 + (beta * w).exp());
    let mut s = 0.5 * (f(w0) + f(w1));
    for k in 1..n {
        s += f(w0 + k as f64 * h);
    }
    s *= h;
    // ∫_{w1}^∞ α e^{2w}/(1+e^{βw}) dw = α Σ_k (−1)^k e^{(2−β(k+1)) w1}/(β(k+1) − 2).
    let mut tail = 0.0;
    for k in 0..50 {
        let kk = (k + 1) as f64;
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        tail += sign * ((2.0 - beta * kk) * w1).exp() / (beta * kk - 2.0);
    }
    (s + law.mu_lub(b) * a * tail) / dist.mass()
}

#[test]
fn distribution_mass_closed_form() {
    // ∫₀^∞ u/(1+u^β) du = (π/β)/sin(2π/β); α = 0.55, β = 2.65 → 0.93608...
    let d = ContactDistribution::default();
    assert!((d.mass() - 0.9360816892765341).abs() < 1e-13);
    // Against an independent trapezoid quadrature of the density, for several β.
    for beta in [2.2, 2.65, 4.0, 6.0] {
        let d = ContactDistribution {
            beta,
            ..Default::default()
        };
        let h = 0.002;
        let mut s = 0.0;
        let mut w = -60.0;
        while w < 400.0 / beta {
            let u: f64 = f64::exp(w);
            s += d.density_u(u) * u * h;
            w += h;
        }
        let tail_bound = d.alpha * ((2.0 - beta) * w).exp() / (beta - 2.0);
        assert!(
            (s - d.mass()).abs() < 1e-9 + tail_bound,
            "beta {beta}: {s} vs {}",
            d.mass()
        );
    }
    // Peak of u/(1+u^β) at u = (β−1)^(−1/β) ≈ 0.827, not at 1.
    let d = ContactDistribution::default();
    let u_peak = (d.beta - 1.0).powf(-1.0 / d.beta);
    assert!(
        d.density_u(u_peak) > d.density_u(u_peak * 1.001)
            && d.density_u(u_peak) > d.density_u(u_peak / 1.001)
    );
    assert!((u_peak - 0.8276).abs() < 1e-3);
}

#[test]
fn extended_integral_matches_reference_within_its_stated_bound() {
    let mut worst: f64 = 0.0;
    for beta in [2.2, 2.65, 4.0, 6.0] {
        for dl in [0.05, 0.1, 0.3, 0.5, 0.9, 2.0, 5.0] {
            let law = FrictionLaw::model(dl).unwrap();
            let dist = ContactDistribution {
                beta,
                ..Default::default()
            };
            let e = ExtendedMeanField::new(MeanField::new(law, Closure::paper_default()), dist)
                .unwrap();
            for ln_lam in [-18.0, -9.0, -4.0, -2.5, -1.0, -0.3, 0.0, 0.7, 2.0, 5.0, 9.0] {
                for b in [0.3, 5.0] {
                    // Choose I = 0.01 and P/P* so that ln(𝓛_max/𝓛*∞) = ln_lam.
                    let i: f64 = 0.01;
                    let ln_p = 2.0 * (dist.f_coeff.ln() + 0.5 * i.ln() - ln_lam);
                    let got = e.mu_p_bar(i, ln_p.exp(), b).unwrap();
                    let want = reference(&law, &dist, ln_lam, b);
                    let err = (got.mu_p_bar - want).abs();
                    worst = worst.max(err);
                    assert!(got.error_bound <= 3.1e-11, "bound {}", got.error_bound);
                    assert!(err <= got.error_bound, "beta {beta} dl {dl} lnλ {ln_lam} b {b}: {} vs {want}, err {err:e} > bound {:e}", got.mu_p_bar, got.error_bound);
                }
            }
        }
    }
    eprintln!("worst |extended − reference| = {worst:e}");
}

#[test]
fn extended_normalisation_maps_constant_law_to_itself() {
    // b̃ = 0: the law is the constant μ_dry; normalised → μ_dry, raw → 0.936 μ_dry.
    let e = ext(0.9);
    let n = e.mu_p_bar(0.1, 1e-5, 0.0).unwrap();
    assert_eq!(n.mu_p_bar, 0.5);
    let raw = e.mu_p_bar_unnormalised(0.1, 1e-5, 0.0).unwrap();
    assert!((raw.mu_p_bar - 0.5 * 0.9360816892765341).abs() < 1e-12);
    // A law that is constant only numerically (all contacts far below the transition): the
    // quadrature of 𝒫 itself must then reproduce the closed-form mass, i.e. μ̄_p = μ_dry.
    let deep = e.mu_p_bar(1e-3, 1e40, 5.0).unwrap();
    assert!(deep.evaluations > 0);
    assert!((deep.mu_p_bar - 0.5).abs() <= deep.error_bound, "{deep:?}");
    // All contacts far above: μ̄_p = μ_lub(b̃).
    let high = e.mu_p_bar(1.0, 1e-40, 5.0).unwrap();
    assert!(
        (high.mu_p_bar - e.base.law.mu_lub(5.0)).abs() <= high.error_bound,
        "{high:?}"
    );
    // Bounded between μ_lub and μ_dry everywhere.
    for p in [1e-9, 1e-5, 1e-1, 1e3] {
        for i in i_grid(7) {
            let m = e.mu_p_bar(i, p, 3.5).unwrap().mu_p_bar;
            assert!(m <= 0.5 + 1e-12 && m >= e.base.law.mu_lub(3.5) - 1e-12);
        }
    }
}

#[test]
fn extended_mutated_fields_are_honoured() {
    let mut e = ext(0.9);
    let before = e.eval(0.05, 1e-5, 5.0).unwrap();
    e.base.law.delta_l = 0.3;
    let after = e.eval(0.05, 1e-5, 5.0).unwrap();
    let fresh = ext(0.3).eval(0.05, 1e-5, 5.0).unwrap();
    assert_ne!(before, after);
    assert_eq!(after, fresh);
}

/// Largest |dμ/d ln I| by centred differences on a fine grid.
fn max_slope(f: impl Fn(f64) -> f64) -> f64 {
    let is = i_grid(301);
    let h = (is[1] / is[0]).ln();
    is.windows(3)
        .map(|w| ((f(w[2]) - f(w[0])) / (2.0 * h)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn extended_transition_is_smoother_than_basic() {
    // Fig. 8 against Fig. 5: same (P/P*, b̃, ΔL), the distribution of 𝓛 smooths the transition.
    for (p, dl) in [(1e-5, 0.9), (1e-5, 0.3), (1e-3, 0.9)] {
        let (m, e) = (model(dl), ext(dl));
        let sb = max_slope(|i| m.eval(i, p, 5.0).unwrap().mu);
        let se = max_slope(|i| e.eval(i, p, 5.0).unwrap().mu);
        eprintln!("P/P* {p} ΔL {dl}: max |dμ/d ln I| basic {sb:.4}, extended {se:.4}");
        assert!(se < 0.8 * sb, "P/P* {p} ΔL {dl}: basic {sb}, extended {se}");
    }
    // The extended model keeps the same limits.
    let e = ext(0.9);
    let m = model(0.9);
    for i in i_grid(7) {
        let dry = m.eval_constant_mu_p(i, 0.5).unwrap().mu;
        assert!(
            (e.eval(i, 1e12, 5.0).unwrap().mu - dry).abs() < 1e-4,
            "I {i}"
        );
        let lub = m.eval_constant_mu_p(i, m.law.mu_lub(5.0)).unwrap().mu;
        assert!(
            (e.eval(i, 1e-16, 5.0).unwrap().mu - lub).abs() < 1e-4,
            "I {i}"
        );
    }
}
