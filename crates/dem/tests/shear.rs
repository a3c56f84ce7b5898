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
    // Contact statistics (Appendix A): one histogram per definition, all over the same
    // contacts; per contact |v_c| = √(v_n² + v_t²) ≥ |v_t|, so the contact-point speed's
    // distribution lies to the right of the sliding speed's at every bin.
    assert_eq!(m_hi.contact_stats.len(), 2 * CONTACT_DEFINITIONS.len());
    let total = |c: &ContactStatistic| c.counts.iter().sum::<u64>();
    let n = total(&m_hi.contact_stats[0]);
    assert!(n > 1000, "{n} contacts sampled");
    for c in &m_hi.contact_stats {
        if c.marginal_product {
            // Rebuilt from the marginals: the same number of contacts up to rounding per bin.
            assert!(
                total(c).abs_diff(n) <= c.counts.len() as u64,
                "{}",
                total(c)
            );
        } else {
            assert_eq!(total(c), n);
        }
    }
    let by = |speed, force| {
        m_hi.contact_stats
            .iter()
            .find(|c| c.definition == ContactDefinition { speed, force } && !c.marginal_product)
            .unwrap()
    };
    let (sl, cp) = (
        by(ContactSpeed::Sliding, ContactNormalForce::Elastic),
        by(ContactSpeed::ContactPoint, ContactNormalForce::Elastic),
    );
    let (mut cum_sl, mut cum_cp) = (0, 0);
    for (a, b) in sl.counts.iter().zip(&cp.counts) {
        cum_sl += a;
        cum_cp += b;
        assert!(cum_cp <= cum_sl);
    }
    let primary = by(
        PRIMARY_CONTACT_DEFINITION.speed,
        PRIMARY_CONTACT_DEFINITION.force,
    );
    assert_eq!(m_hi.contact_fit, primary.fit);
    // I controlled on the measured gap: part of the velocity jump sits at the walls, so the bulk
    // profile is steeper than U/h (1.16–1.27 × in the 6d cell; 1.2–1.36 × in this 4d layer,
    // depending on the trajectory), never shallower.
    assert!(
        m_hi.i_measured > 0.1 && m_hi.i_measured < 0.14,
        "I = {}",
        m_hi.i_measured
    );
}
