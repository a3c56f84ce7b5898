//! The plane-shear cell on tiny systems (issue 6, items 1–3 and the fast cases of item 5).
use sweep_dem::shear::*;

fn tiny(mu_p: f64) -> ShearConfig {
    ShearConfig {
        cell_x_d: 8.0,
        cell_y_d: 6.0,
        height_d: 4.0,
        inertial_number: 0.1,
        min_strain: 1.0,
        window_strain: 2.0,
        strain_budget: 3.0,
        friction: FrictionModel::Constant(mu_p),
        ..ShearConfig::default()
    }
}

#[test]
fn compaction_depends_only_on_its_key() {
    let c = tiny(0.5);
    let a = compact(&c).unwrap();
    let b = compact(&ShearConfig {
        friction: FrictionModel::Constant(0.05),
        inertial_number: 0.01,
        ..c.clone()
    })
    .unwrap();
    assert_eq!(a, b);
    let other = compact(&ShearConfig { seed: 2, ..c }).unwrap();
    assert_ne!(a.particles, other.particles);
    // Compacted random packing of polydisperse spheres: φ between random loose and close.
    assert!(a.phi > 0.55 && a.phi < 0.66, "phi = {}", a.phi);
    assert!(a.gap_m > 4.0e-3 && a.gap_m < 6.5e-3, "gap = {}", a.gap_m);
    eprintln!(
        "n = {}, flowing = {}, phi = {}, gap = {}, steps = {}",
        a.particles.len(),
        a.n_flowing,
        a.phi,
        a.gap_m,
        a.steps
    );
}

#[test]
fn frictional_grains_are_stronger_and_looser() {
    let hi = tiny(0.5);
    let lo = tiny(0.05);
    let pack = compact(&hi).unwrap();
    let m_hi = shear(&hi, &pack).unwrap();
    let m_lo = shear(&lo, &pack).unwrap();
    eprintln!("{m_hi:?}\n{m_lo:?}");
    assert!(m_hi.mu > m_lo.mu + 0.05, "mu {} vs {}", m_hi.mu, m_lo.mu);
    assert!(
        m_hi.phi < m_lo.phi - 0.01,
        "phi {} vs {}",
        m_hi.phi,
        m_lo.phi
    );
    assert!((m_hi.mu_p_mean - 0.5).abs() < 1e-6);
    // I controlled on the measured gap: the profile gives I within 30% in a 4d layer.
    assert!(
        (m_hi.i_measured / 0.1 - 1.0).abs() < 0.3,
        "I = {}",
        m_hi.i_measured
    );
}
