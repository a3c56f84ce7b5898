//! eqs. (1), (4)–(10), (13): hand-computed points (independently evaluated with Python's
//! `math`), limits, the eq. (6)/(7)/(8) consistency, typed errors, and property tests.

use proptest::prelude::*;
use sweep_physics::*;

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300)
}

fn law() -> FrictionLaw {
    FrictionLaw::new(0.5, 0.05, 0.9).unwrap()
}

/// The literal eq. (8) as printed (tanh form), used to check the rational rewrite in `mu_p`.
fn eq8_literal(l: f64, b: f64, law: &FrictionLaw) -> f64 {
    let ml = law.mu_lub(b);
    let q = (ml - law.mu_lub_inf) / (law.mu_dry - law.mu_lub_inf);
    let t = (l.ln() / law.delta_l).tanh();
    0.5 * (law.mu_dry + ml) - 0.5 * (law.mu_dry - ml) * (t + q) / (1.0 + t * q)
}

#[test]
fn eq1_coating_thickness_hand_value() {
    // d = 3 mm, 1 g of PDMS on 1 kg of glass: b = 1.2875542802420758 µm.
    let b = coating_thickness(3e-3, 1e-3, 1.0, 2500.0, 970.0).unwrap();
    assert!(close(b, 1.2875542802420758e-06, 1e-12), "b = {b}");
    // No polymer, no coating; tiny ratios keep full precision (first order: b ≈ d x/6).
    assert_eq!(
        coating_thickness(3e-3, 0.0, 1.0, 2500.0, 970.0).unwrap(),
        0.0
    );
    let x = 1e-12 * 2500.0 / 970.0;
    let b = coating_thickness(3e-3, 1e-12, 1.0, 2500.0, 970.0).unwrap();
    assert!(close(b, 3e-3 * x / 6.0, 1e-9), "b = {b}");
}

#[test]
fn eq1_rejects_non_physical_input_by_name() {
    for (args, name) in [
        ((-3e-3, 1e-3, 1.0), "d_m"),
        ((3e-3, -1e-3, 1.0), "m_polymer"),
        ((3e-3, 1e-3, 0.0), "m_grains"),
        ((f64::NAN, 1e-3, 1.0), "d_m"),
        ((3e-3, f64::INFINITY, 1.0), "m_polymer"),
    ] {
        match coating_thickness(args.0, args.1, args.2, 2500.0, 970.0) {
            Err(PhysicsError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{args:?}: expected an error naming {name}, got {other:?}"),
        }
    }
}

#[test]
fn eq5_eq10_eq9_eq13_hand_values() {
    // 𝓛 = 0.75 × 1 mm/s × 100 nm / 0.1 N.
    let l = lubrication_number(0.75, 1e-3, 100e-9, 0.1).unwrap();
    assert!(close(l, 7.5e-10, 1e-14));
    // P* = (0.75 × 1e-7)² / (2500 × (3 mm)⁴ × (1e-9)²).
    let ps = p_star(0.75, 100e-9, 2500.0, 3e-3, 1e-9).unwrap();
    assert!(close(ps, 27777777777.777775, 1e-12), "P* = {ps}");
    assert_eq!(p_star(0.75, 0.0, 2500.0, 3e-3, 1e-9).unwrap(), 0.0);
    // eq. (9): I √(P*/P).
    assert!(close(mean_lubrication_ratio(0.01, 1e-4), 1.0, 1e-15));
    assert!(close(mean_lubrication_ratio(0.3, 4.0), 0.15, 1e-15));
    // eq. (13) with V = γ̇ d, F_n = P d² reduces to eq. (9): 𝓛/𝓛*∞ = I √(P*/P).
    let (d, rho, p, i): (f64, f64, f64, f64) = (3e-3, 2500.0, 1000.0, 0.02);
    let gd = i * (p / rho).sqrt() / d;
    let r13 = contact_lubrication_ratio(gd * d, p * d * d, d, rho, ps);
    assert!(
        close(r13, mean_lubrication_ratio(i, p / ps), 1e-12),
        "{r13}"
    );
    // eq. (5)/(10)/(13) chain: 𝓛/𝓛*∞ from first principles equals eq. (13).
    let (v, f_n, b, lsi) = (2e-3, 0.05, 200e-9, 3e-9);
    let ps = p_star(0.75, b, rho, d, lsi).unwrap();
    let direct = lubrication_number(0.75, v, b, f_n).unwrap() / lsi;
    assert!(close(
        contact_lubrication_ratio(v, f_n, d, rho, ps),
        direct,
        1e-12
    ));
    // Unloaded contacts are fully lubricated, never NaN.
    assert_eq!(
        contact_lubrication_ratio(1e-3, 0.0, d, rho, ps),
        f64::INFINITY
    );
    assert_eq!(law().mu_p(f64::INFINITY, 5.0), law().mu_lub(5.0));
}

#[test]
fn eq4_mu_lub() {
    let l = law();
    assert_eq!(l.mu_lub(0.0), 0.5);
    assert!(close(l.mu_lub(1.5), 0.15040857206679342, 1e-14));
    assert!(close(l.mu_lub(60.0), 0.05, 1e-14));
}

#[test]
fn eq8_hand_values_and_literal_form() {
    let l = law();
    assert!(close(l.mu_p(2.0, 1.5), 0.1922934098515572, 1e-13));
    assert!(close(l.mu_p(0.01, 1.5), 0.4999802204607005, 1e-13));
    assert!(close(l.mu_p(1.0, 5.0), 0.2750102149841966, 1e-13));
    for &b in &[0.1, 0.5, 1.0, 3.5, 5.0, 10.0] {
        for k in -40..=40 {
            let x = 10f64.powf(k as f64 / 8.0);
            let (a, e) = (l.mu_p(x, b), eq8_literal(x, b, &l));
            assert!((a - e).abs() < 1e-12, "b = {b}, l = {x}: {a} vs {e}");
        }
    }
}

#[test]
fn eq8_limits() {
    let l = law();
    for &b in &[0.0, 0.3, 1.0, 5.0, 40.0] {
        assert_eq!(l.mu_p(0.0, b), 0.5, "l = 0 is dry");
        assert!((l.mu_p(1e-12, b) - 0.5).abs() < 1e-9);
        assert!((l.mu_p(1e12, b) - l.mu_lub(b)).abs() < 1e-9);
    }
    // b̃ = 0: μ_lub(0) = μ_dry and the law is constant.
    for &x in &[1e-9, 1.0, 1e9] {
        assert_eq!(l.mu_p(x, 0.0), 0.5);
    }
    // At 𝓛 = 𝓛*∞ with b̃ → ∞ the law is at its midpoint (tanh 0 = 0).
    assert!((l.mu_p(1.0, 50.0) - 0.275).abs() < 1e-12);
}

#[test]
fn eq7_is_consistent_with_eq6_and_eq8() {
    let l = law();
    assert!(close(l.l_star_ratio(1.5), 0.8152560187716661, 1e-13));
    assert!(l.l_star_ratio(60.0) > 1.0 - 1e-12);
    assert_eq!(l.l_star_ratio(0.0), 0.0);
    for &dl in &[0.3, 0.9, 2.0] {
        let law = FrictionLaw::new(0.5, 0.05, dl).unwrap();
        for &b in &[0.2, 1.0, 3.5, 5.0] {
            let ls = law.l_star_ratio(b);
            for k in -30..=30 {
                let x = 10f64.powf(k as f64 / 6.0);
                let via6 = law.mu_p_eq6(x / ls, b);
                assert!((via6 - law.mu_p(x, b)).abs() < 1e-12, "dl {dl} b {b} x {x}");
            }
            // eq. (7)'s defining property: at 𝓛 = 𝓛*(b̃) the finite-coating law equals the
            // infinite-coating master curve.
            let master = law.mu_p(ls, 1e3);
            assert!((law.mu_p(ls, b) - master).abs() < 1e-12, "dl {dl} b {b}");
        }
    }
}

#[test]
fn friction_law_validation_names_parameters() {
    let cases = [
        (FrictionLaw::new(0.5, 0.05, 0.0), "delta_l"),
        (FrictionLaw::new(0.5, 0.05, -1.0), "delta_l"),
        (FrictionLaw::new(0.5, 0.5, 0.9), "mu_lub_inf"),
        (FrictionLaw::new(0.5, 0.6, 0.9), "mu_lub_inf"),
        (FrictionLaw::new(0.5, -0.01, 0.9), "mu_lub_inf"),
        (FrictionLaw::new(f64::NAN, 0.05, 0.9), "mu_dry"),
        (FrictionLaw::new(0.5, 0.05, f64::INFINITY), "delta_l"),
    ];
    for (r, name) in cases {
        match r {
            Err(PhysicsError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("expected error naming {name}, got {other:?}"),
        }
    }
    let l = law();
    for (x, b, name) in [
        (-1.0, 1.0, "l_ratio"),
        (f64::NAN, 1.0, "l_ratio"),
        (1.0, -0.5, "b_tilde"),
        (1.0, f64::INFINITY, "b_tilde"),
    ] {
        match l.mu_p_checked(x, b) {
            Err(PhysicsError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("expected error naming {name}, got {other:?}"),
        }
    }
    let msg = FrictionLaw::new(0.5, 0.7, 0.9).unwrap_err().to_string();
    assert!(msg.contains("mu_lub_inf") && msg.contains("0.7"), "{msg}");
    // The hot path never returns NaN, even for garbage.
    for b in [f64::NAN, -3.0] {
        assert_eq!(l.mu_lub(b), 0.5);
        assert_eq!(l.l_star_ratio(b), 0.0);
    }
    for (x, b) in [
        (f64::NAN, 1.0),
        (-3.0, 1.0),
        (1.0, f64::NAN),
        (1.0, -2.0),
        (f64::INFINITY, 0.0),
    ] {
        assert!(l.mu_p(x, b).is_finite(), "{x} {b}");
    }
}

proptest! {
    #[test]
    fn prop_bounded(mu_dry in 0.01f64..2.0, frac in 0.0f64..0.999, dl in 0.01f64..10.0,
                    log_l in -300.0f64..300.0, b in 0.0f64..100.0) {
        let law = FrictionLaw::new(mu_dry, frac * mu_dry, dl).unwrap();
        let x = 10f64.powf(log_l);
        let m = law.mu_p(x, b);
        prop_assert!(m.is_finite());
        let lo = law.mu_lub(b);
        prop_assert!(m >= lo - 1e-12 * mu_dry && m <= mu_dry + 1e-12 * mu_dry, "{} not in [{}, {}]", m, lo, mu_dry);
    }

    #[test]
    fn prop_monotone_in_l(mu_dry in 0.01f64..2.0, frac in 0.0f64..0.999, dl in 0.01f64..10.0,
                          log_l in -30.0f64..30.0, dlog in 0.0f64..5.0, b in 0.0f64..50.0) {
        let law = FrictionLaw::new(mu_dry, frac * mu_dry, dl).unwrap();
        let a = law.mu_p(10f64.powf(log_l), b);
        let c = law.mu_p(10f64.powf(log_l + dlog), b);
        prop_assert!(c <= a + 1e-15 * mu_dry, "mu_p({}) = {} < mu_p({}) = {}", log_l, a, log_l + dlog, c);
    }

    #[test]
    fn prop_checked_never_nan(x in 0.0f64..1e300, b in 0.0f64..1e6, dl in 1e-6f64..1e6) {
        let law = FrictionLaw::new(0.5, 0.05, dl).unwrap();
        let m = law.mu_p_checked(x, b).unwrap();
        prop_assert!(m.is_finite() && (0.05..=0.5).contains(&m));
    }
}

#[test]
fn eq8_is_not_monotone_in_b_tilde_below_the_transition() {
    // A property of eq. (8) itself, documented in docs/physics.md: at fixed 𝓛/𝓛*∞ < 1 and thick
    // coatings, dμ_p/dr = Δ s (s − 1)/(s + 1)² < 0 at r = e^{−b̃} → 0, so μ_p rises with b̃ past a
    // minimum. The plateau μ_lub(b̃) and the high-𝓛 side do decrease with b̃.
    let l = law();
    let (x, b): (f64, f64) = (10f64.powf(-1.44), 11.0);
    let rise = l.mu_p(x, b + 0.7) - l.mu_p(x, b);
    let r = (-b).exp();
    let s = x.powf(2.0 / 0.9);
    let slope = 0.45 * s * (s - 1.0) / ((s + 1.0) * (s + 1.0));
    let predicted = slope * ((-(b + 0.7)).exp() - r);
    assert!(
        rise > 0.0 && (rise - predicted).abs() < 0.01 * predicted.abs(),
        "{rise} vs {predicted}"
    );
    assert!(l.mu_p(10.0, 3.0) < l.mu_p(10.0, 2.0));
    assert!(l.mu_p(0.5, 1.0) < l.mu_p(0.5, 0.5));
    // At 𝓛/𝓛*∞ = 0.5 the minimum over b̃ is near b̃ = 1 and the rise to b̃ → ∞ is 0.0107.
    let rise = l.mu_p(0.5, 40.0) - l.mu_p(0.5, 1.0);
    assert!((0.0100..0.0115).contains(&rise), "{rise}");
}

#[test]
fn eq8_in_ln_l_agrees_with_eq8_and_its_limits() {
    let law = law();
    for b in [0.0, 0.3, 1.0, 3.5, 8.0] {
        for k in -40..=40 {
            let l = 10f64.powf(0.2 * k as f64);
            let (a, e) = (law.mu_p_ln(l.ln(), b), law.mu_p(l, b));
            assert!(close(a, e, 1e-12), "b {b} L {l}: {a} vs {e}");
        }
        // 𝓛 → 0 is dry; 𝓛 → ∞ the plateau μ_lub(b̃), eq. (4); no NaN.
        assert_eq!(law.mu_p_ln(f64::NEG_INFINITY, b), law.mu_dry);
        assert!(close(law.mu_p_ln(1e6, b), law.mu_lub(b), 1e-12));
        assert_eq!(law.mu_p_ln(f64::NAN, b), law.mu_dry);
    }
}
