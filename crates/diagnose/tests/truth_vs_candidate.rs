//! The truth (crate::truth, own formulas, Monte-Carlo spreads) and the candidate models
//! (crate::models, sweep-physics, quadrature) are independent implementations of the same
//! physics: with the same parameters they must agree to within the truth's sampling error
//! (the candidates are first-order forms, so for cohesion and stiffness the agreement is to
//! O(C²) and O((P/E)^{4/3})).

use sweep_diagnose::models::{BaseKind, Mechanism, RheoFamily, CLOSURE_K2};
use sweep_diagnose::recordings::RheoPoint;
use sweep_diagnose::rng::Rng;
use sweep_diagnose::truth::{truth_point, Hidden, TruthMaterial};

/// θ of the candidate family for the truth's material: the grid's two coated sizes share the
/// truth's 𝓛*∞, ΔL is fixed at the truth's, the closure is the truth's sigmoid, and the batches
/// have no offsets (τ = 0).
fn theta_of(m: &TruthMaterial) -> Vec<f64> {
    let (z, d) = (m.zero, m.dry);
    vec![
        m.l_star_inf.log10(),
        m.l_star_inf.log10(),
        (m.b_scale * 1e9).log10(),
        z[0],
        d[0],
        z[1] - z[0],
        d[1] - d[0],
        z[2].ln(),
        d[2].ln(),
        z[3],
        d[3],
        z[4] - z[3],
        d[4] - d[3],
        0.5 * CLOSURE_K2.log10(),
        0.0,
        0.0,
    ]
}

fn point(p: f64, i: f64, b_nm: f64, d_mm: f64, h_over_d: f64) -> RheoPoint {
    RheoPoint {
        p,
        i,
        mu: 0.0,
        phi: 0.0,
        b: b_nm * 1e-9,
        d: d_mm * 1e-3,
        mu_err: 1.0,
        phi_err: 1.0,
        h: Some(h_over_d * d_mm * 1e-3),
        sample: None,
        row: 0,
    }
}

fn grid() -> Vec<RheoPoint> {
    let mut v = Vec::new();
    for p in [1000.0, 4000.0] {
        for b in [0.0, 50.0, 150.0] {
            for d in [0.8, 3.0] {
                for i in [1e-3, 1e-2, 0.1, 0.3] {
                    v.push(point(p, i, b, d, 10.0));
                }
            }
        }
    }
    v
}

/// Largest |truth − candidate| over the grid; `mech` carries the candidate's internal
/// parameters (strength first).
fn max_diff(hidden: Hidden, mech: Option<(Mechanism, &[f64])>) -> (f64, f64) {
    let m = TruthMaterial::default();
    let pts = grid();
    let fam = RheoFamily::new(BaseKind::MeanField, Some(m.delta_l), &pts).unwrap();
    let mut theta = theta_of(&m);
    assert_eq!(theta.len(), fam.n_base());
    if let Some((_, x)) = mech {
        theta.extend_from_slice(x);
    }
    let pred = fam.predict_all(&theta, mech.map(|m| m.0), &pts).unwrap();
    let mut rng = Rng::new(5);
    let (mut dmu, mut dphi) = (0.0f64, 0.0f64);
    for (pt, c) in pts.iter().zip(&pred) {
        let (mu_t, phi_t) =
            truth_point(pt.p, pt.i, pt.b, pt.d, pt.h.unwrap(), hidden, &m, &mut rng);
        dmu = dmu.max((mu_t - c.mu).abs());
        dphi = dphi.max((phi_t - c.phi).abs());
    }
    (dmu, dphi)
}

#[test]
fn base_physics_agrees() {
    let (dmu, dphi) = max_diff(Hidden::None, None);
    assert!(dmu < 1e-12 && dphi < 1e-12, "{dmu} {dphi}");
}

#[test]
fn spreads_agree_within_sampling_error() {
    let (dmu, dphi) = max_diff(
        Hidden::ContactDistribution { sigma: 1.2 },
        Some((Mechanism::ContactDistribution, &[1.44, 0.0])),
    );
    assert!(dmu < 1e-3 && dphi < 3e-4, "contact {dmu} {dphi}");
    let (dmu, dphi) = max_diff(
        Hidden::CoatingHeterogeneity { sigma_b: 0.8 },
        Some((Mechanism::CoatingHeterogeneity, &[0.64])),
    );
    assert!(dmu < 1e-3 && dphi < 3e-4, "coating {dmu} {dphi}");
    // And the spreads matter: without the mechanism the difference is far larger.
    let (dmu0, _) = max_diff(Hidden::ContactDistribution { sigma: 1.2 }, None);
    assert!(dmu0 > 0.02, "{dmu0}");
}

#[test]
fn first_order_mechanisms_agree() {
    let (dmu, dphi) = max_diff(
        Hidden::WallSlip { s: 2.0 },
        Some((Mechanism::WallSlip, &[2.0, 0.0])),
    );
    assert!(dmu < 1e-12 && dphi < 1e-12, "slip {dmu} {dphi}");
    // Cohesion 0.03 mN: C ≤ 0.04, the linear and resummed forms differ by ≤ K_φ² C² φ ~ 3e-4
    // (the truth's K_φ = 0.5, all of the force from the coating: w = 0).
    let (dmu, dphi) = max_diff(
        Hidden::Cohesion { f_c_inf_mn: 0.03 },
        Some((Mechanism::Cohesion, &[0.03, 0.5, 0.0])),
    );
    assert!(dmu < 1e-12 && dphi < 5e-4, "cohesion {dmu} {dphi}");
    // E = 20 MPa: (P/E)^{2/3} ≤ 0.0034 at 4 kPa; second-order terms ≤ 1e-4.
    let a = Mechanism::ParticleStiffness.from_reported(2e7);
    let (dmu, dphi) = max_diff(
        Hidden::ParticleStiffness {
            compliance_per_mpa: 0.05,
        },
        Some((Mechanism::ParticleStiffness, &[a, 1.0])),
    );
    assert!(dmu < 1e-4 && dphi < 1e-4, "stiffness {dmu} {dphi}");
}
