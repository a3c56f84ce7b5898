//! Validation of the contact model against theory (issue 5, item 7).
mod common;
use common::*;
use sweep_dem::*;

fn engine_cfg(e: f64, dt: f64) -> EngineConfig {
    EngineConfig {
        box_x: 10.0 * D,
        box_y: 10.0 * D,
        dt,
        material: Material {
            restitution: e,
            ..Material::default()
        },
        ..EngineConfig::default()
    }
}

#[test]
fn hertz_force_matches_theory() {
    let r = 0.5 * D;
    for &delta in &[1e-6, 5e-6, 2e-5] {
        let ps = vec![
            grain(0, r, [3.0 * D, 5.0 * D, 5.0 * D], [0.0; 3], Kind::Mobile),
            grain(
                1,
                r,
                [3.0 * D + 2.0 * r - delta, 5.0 * D, 5.0 * D],
                [0.0; 3],
                Kind::Mobile,
            ),
        ];
        let eng = Engine::new(engine_cfg(0.2, 2e-6), ConstantFriction(0.5), ps, None).unwrap();
        let e_star = Material::default().e_star();
        let theory = 4.0 / 3.0 * e_star * (0.5 * r).sqrt() * delta.powf(1.5);
        let (f0, _) = eng.force_torque(0).unwrap();
        let (f1, _) = eng.force_torque(1).unwrap();
        // Grain 0 is on the left: pushed towards −x.
        assert!(
            (f0[0] + theory).abs() < 1e-12 * theory,
            "{} vs {}",
            f0[0],
            -theory
        );
        assert_eq!(f1[0], -f0[0]);
        assert_eq!(f0[1], 0.0);
        assert_eq!(f0[2], 0.0);
    }
}

/// Head-on collision at 1 m/s: returns (restitution, contact time).
fn collide(e: f64, dt: f64, v: f64) -> (f64, f64) {
    let r = 0.5 * D;
    let ps = vec![
        grain(
            0,
            r,
            [3.0 * D, 5.0 * D, 5.0 * D],
            [0.5 * v, 0.0, 0.0],
            Kind::Mobile,
        ),
        grain(
            1,
            r,
            [4.2 * D, 5.0 * D, 5.0 * D],
            [-0.5 * v, 0.0, 0.0],
            Kind::Mobile,
        ),
    ];
    let mut eng = Engine::new(engine_cfg(e, dt), ConstantFriction(0.5), ps, None).unwrap();
    let (mut t_in, mut t_out) = (None, None);
    for _ in 0..200_000 {
        eng.step().unwrap();
        let mut touching = false;
        eng.for_each_contact(|_| touching = true);
        let t = eng.step_count() as f64 * dt;
        if touching && t_in.is_none() {
            t_in = Some(t);
        }
        if !touching && t_in.is_some() {
            t_out = Some(t);
            break;
        }
    }
    let ps = eng.particles();
    let e_meas = (ps[1].vel[0] - ps[0].vel[0]) / v;
    (e_meas, t_out.unwrap() - t_in.unwrap())
}

#[test]
fn restitution_realised_within_one_percent() {
    // At the production time step (2 µs, ~50 steps per collision at 1 m/s) and a finer one.
    for &e in &[0.2, 0.5, 0.9] {
        for &dt in &[2e-6, 5e-7] {
            let (em, _) = collide(e, dt, 1.0);
            assert!(
                (em - e).abs() < 0.01 * e,
                "e = {e}, dt = {dt}: realised {em}"
            );
        }
    }
    // The restitution does not depend on the impact speed (damping ∝ δ^{1/4}).
    let (em, _) = collide(0.5, 5e-7, 0.2);
    assert!((em - 0.5).abs() < 0.005, "slow impact: {em}");
}

#[test]
fn lammps_closed_form_is_off_for_hertz() {
    // The closed form under-damps: e = 0.5 target gives a larger realised e (the calibration
    // fixes it). Documents why the calibration exists; fails if the calibration were a no-op.
    let c_cal = calibrate_damping(0.5);
    let c_lmp = lammps_damping(0.5);
    assert!((restitution_for_damping(c_cal) - 0.5).abs() < 1e-5);
    assert!(
        (restitution_for_damping(c_lmp) - 0.5).abs() > 0.02,
        "{}",
        restitution_for_damping(c_lmp)
    );
}

#[test]
fn contact_time_matches_hertz() {
    let r = 0.5 * D;
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let theory = hertz_contact_time(0.5 * m, 0.5 * r, Material::default().e_star(), 1.0);
    let dt = 2e-7;
    let (em, tc) = collide(1.0, dt, 1.0);
    assert!((em - 1.0).abs() < 1e-3, "elastic: {em}");
    // Step granularity 2e-7 s on ~1e-4 s.
    assert!(
        (tc - theory).abs() < 0.01 * theory + 2.0 * dt,
        "t_c {tc} vs {theory}"
    );
}

#[test]
fn energy_conserved_elastic_frictionless() {
    // A 2-D gas of 40 grains in the periodic plane z = const: hundreds of collisions.
    let mut rng = sweep_dem::rng::SplitMix64::new(7);
    let mut ps = Vec::new();
    let l = 12.0 * D;
    'outer: while ps.len() < 40 {
        let r = rng.range(0.45, 0.55) * D;
        let p = [rng.range(0.0, l), rng.range(0.0, l), 5.0 * D];
        for q in &ps {
            let q: &Particle = q;
            let mut dx = p[0] - q.pos[0];
            let mut dy = p[1] - q.pos[1];
            dx -= l * (dx / l).round();
            dy -= l * (dy / l).round();
            if dx * dx + dy * dy < (r + q.radius + 0.1 * D).powi(2) {
                continue 'outer;
            }
        }
        let v = [rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), 0.0];
        ps.push(grain(ps.len() as u32, r, p, v, Kind::Mobile));
    }
    let cfg = EngineConfig {
        box_x: l,
        box_y: l,
        ..engine_cfg(1.0, 5e-7)
    };
    let mut eng = Engine::new(cfg, ConstantFriction(0.0), ps, None).unwrap();
    let e0 = eng.kinetic_energy() + eng.elastic_energy();
    let mut collisions = 0u64;
    let mut prev = std::collections::HashSet::new();
    for _ in 0..100 {
        eng.run(400).unwrap();
        let mut now = std::collections::HashSet::new();
        eng.for_each_contact(|c| {
            now.insert((c.id_a, c.id_b));
        });
        collisions += now.difference(&prev).count() as u64;
        prev = now;
    }
    let e1 = eng.kinetic_energy() + eng.elastic_energy();
    assert!(collisions >= 20, "only {collisions} collisions");
    eprintln!("collisions {collisions}, drift {}", (e1 - e0) / e0);
    assert!(
        ((e1 - e0) / e0).abs() < 1e-6,
        "relative drift {}",
        (e1 - e0) / e0
    );
}

/// A grain hanging under a frozen grain with adhesion: pulled away by a body force m·g, it stays
/// attached at the overlap where the Hertz force balances F_c − m g when F_c > m g, and comes
/// off when F_c < m g (issue 5, item 2: the optional adhesive force with pull-off F_c).
fn hang(pull_off: Option<f64>, g_up: f64) -> Option<(f64, f64)> {
    let r = 0.5 * D;
    let ps = vec![
        grain(0, r, [5.0 * D, 5.0 * D, 5.0 * D], [0.0; 3], Kind::Frozen),
        grain(
            1,
            r,
            [5.0 * D, 5.0 * D, 5.0 * D + 2.0 * r - 1e-7],
            [0.0; 3],
            Kind::Mobile,
        ),
    ];
    let cfg = EngineConfig {
        pull_off,
        gravity: [0.0, 0.0, g_up],
        ..engine_cfg(0.2, 2e-6)
    };
    let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps, None).unwrap();
    eng.run(20_000).unwrap();
    let mut contact = None;
    eng.for_each_contact(|c| contact = Some((c.overlap, c.normal_force)));
    contact
}

#[test]
fn adhesion_holds_below_the_pull_off_force_and_releases_above() {
    let r = 0.5 * D;
    let m = RHO * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let g_up = 100.0;
    let weight = m * g_up;
    // F_c = 2 m g: attached, Hertz force = F_c − m g at δ* = ((F_c − m g)/K)^{2/3}.
    let (delta, f_n) = hang(Some(2.0 * weight), g_up).expect("attached");
    let k = 4.0 / 3.0 * Material::default().e_star() * (0.5 * r).sqrt();
    let delta_star = (weight / k).powf(2.0 / 3.0);
    assert!(
        (f_n / weight - 1.0).abs() < 1e-3,
        "elastic force {f_n} vs F_c - m g = {weight}"
    );
    assert!(
        (delta / delta_star - 1.0).abs() < 1e-3,
        "{delta} vs {delta_star}"
    );
    // F_c = m g / 2, or no adhesion: the grain comes off.
    assert_eq!(hang(Some(0.5 * weight), g_up), None);
    assert_eq!(hang(None, g_up), None);
}

/// The DEM's coated law, with its constants precomputed per engine, returns bitwise the value of
/// eq. (8) in `sweep_physics` (so DEM and mean field evaluate the same law), never falls below
/// its declared lower bound μ_lub(b̃) (which lets the engine skip it for sticking contacts), and
/// spans μ_dry → μ_lub(b̃) over 𝓛.
#[test]
fn coated_friction_is_eq8_bit_for_bit_and_bounded_below() {
    use sweep_dem::contact::{CoatedFriction, ContactFriction};
    let law = sweep_physics::FrictionLaw::new(0.5, 0.05, 0.9).unwrap();
    let (d, rho, p_star): (f64, f64, f64) = (1e-3, 2500.0, 1e6);
    let scale = d * d * (rho * p_star).sqrt();
    for b_tilde in [0.0, 0.3, 1.0, 3.5, 10.0, 800.0] {
        let f = CoatedFriction::new(law, b_tilde, d, rho, p_star).unwrap();
        let floor = f.mu_p_min();
        for k in -40..=40 {
            let l_ratio = 10f64.powf(f64::from(k) / 5.0);
            // Sliding speed giving this 𝓛/𝓛*∞ at F_n = 1 mN.
            let (v, f_n) = (l_ratio * 1e-3 / scale, 1e-3);
            let got = f.mu_p(v, f_n);
            let want = law.mu_p(v * scale / f_n, b_tilde);
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "b = {b_tilde}, L = {l_ratio}"
            );
            assert!(got >= floor, "b = {b_tilde}: {got} below the bound {floor}");
        }
        assert_eq!(f.mu_p(0.0, 1e-3), 0.5, "no sliding: dry");
        let lub = law.mu_lub(b_tilde);
        assert!(
            (f.mu_p(1e6, 1e-9) - lub).abs() < 1e-9,
            "b = {b_tilde}: lubricated end"
        );
        assert!(
            (floor - lub).abs() < 1e-15,
            "the bound is mu_lub({b_tilde})"
        );
    }
}
