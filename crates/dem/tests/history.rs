//! Rolling without slipping, tangential history across rebuilds and migration, robustness
//! (issue 5, items 4, 7 and 8).
mod common;
use common::*;
use sweep_dem::*;

/// A square lattice of frozen grains of diameter `db` in the plane z = 0, and one mobile sphere
/// of diameter D resting on it at (x0, y0) with velocity (v0, 0, 0).
fn bed_and_sphere(lx: f64, ly: f64, db: f64, x0: f64, v0: f64) -> Vec<Particle> {
    let nx = (lx / db).round() as usize;
    let ny = (ly / db).round() as usize;
    let (sx, sy) = (lx / nx as f64, ly / ny as f64);
    let mut ps = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            let p = [(i as f64 + 0.5) * sx, (j as f64 + 0.5) * sy, 0.0];
            ps.push(grain(ps.len() as u32, 0.5 * db, p, [0.0; 3], Kind::Frozen));
        }
    }
    // Sphere above a hollow, touching the four grains around it with zero overlap.
    let h = ((0.5 * D + 0.5 * db).powi(2) - 0.5 * (sx * sx)).sqrt();
    let y0 = (ny / 2) as f64 * sy;
    let x0 = (x0 / sx).round() * sx;
    ps.push(grain(
        ps.len() as u32,
        0.5 * D,
        [x0, y0, h],
        [v0, 0.0, 0.0],
        Kind::Mobile,
    ));
    ps
}

fn cfg(lx: f64, ly: f64, threads: usize, g: f64) -> EngineConfig {
    EngineConfig {
        box_x: lx,
        box_y: ly,
        dt: 2e-6,
        threads,
        gravity: [0.0, 0.0, -g],
        ..EngineConfig::default()
    }
}

#[test]
fn sliding_sphere_ends_rolling_at_five_sevenths() {
    // Fine bed (D/20) and strong gravity (100 m/s², v0 = 0.05 m/s) so that the corrugation of the
    // bed never lifts the sphere off; μ_p = 0.1 so the slip phase lasts ~1.4 ms (~700 steps). The speed is
    // read when slipping ends (|v − ωR| < 0.5% v0): afterwards the bumps of the bed slowly brake
    // the rolling sphere through the normal damping.
    let (lx, ly) = (4.0 * D, 3.5 * D);
    let v0 = 0.05;
    let ps = bed_and_sphere(lx, ly, 0.05 * D, 2.0 * D, v0);
    let id = (ps.len() - 1) as u32;
    // e = 0.9: with e = 0.2 the normal damping on the bed's corrugation brakes the sphere by
    // ~6% during the slip (measured: v/v0 = 0.674); the 5/7 law is about friction alone.
    let mut c = cfg(lx, ly, 1, 100.0);
    c.material.restitution = 0.9;
    let mut eng = Engine::new(c, ConstantFriction(0.1), ps, None).unwrap();
    let mut at_roll = None;
    for _ in 0..3000 {
        eng.step().unwrap();
        let p = &eng.particles()[id as usize];
        let slip = p.vel[0] - p.omega[1] * p.radius;
        if slip.abs() < 0.005 * v0 {
            at_roll = Some((eng.step_count(), p.vel[0]));
            break;
        }
    }
    let (n_roll, v_roll) = at_roll.expect("never reached rolling");
    let ratio = v_roll / v0;
    // Theory: t_slip = (2/7) v0 / (μ g) = 1.43 ms = 714 steps.
    assert!((650..780).contains(&n_roll), "slip ended at step {n_roll}");
    // Tolerance 2%: contacts sit ~4° off the vertical on the lattice, the lever arm is R − δ/2
    // and the corrugation brakes the sphere slightly during the slip.
    assert!(
        (ratio - 5.0 / 7.0).abs() < 0.02 * 5.0 / 7.0,
        "v/v0 = {ratio}, expected 5/7"
    );
}

fn sticking_run(
    threads: usize,
    rebuild_every_step: bool,
    steps: u64,
    x0: f64,
) -> (Engine<ConstantFriction>, u32) {
    let (lx, ly) = (8.0 * D, 4.0 * D);
    // Slow roll on a coarse bed: contacts stick, springs load.
    let ps = bed_and_sphere(lx, ly, 0.1 * D, x0, 0.1);
    let id = (ps.len() - 1) as u32;
    let mut eng =
        Engine::new(cfg(lx, ly, threads, 200.0), ConstantFriction(0.8), ps, None).unwrap();
    for _ in 0..steps {
        if rebuild_every_step {
            eng.request_rebuild();
        }
        eng.step().unwrap();
    }
    (eng, id)
}

fn springs(eng: &Engine<ConstantFriction>, id: u32) -> Vec<(u32, [f64; 3])> {
    let mut v = Vec::new();
    eng.for_each_contact(|c| {
        if c.id_a == id || c.id_b == id {
            let other = if c.id_a == id { c.id_b } else { c.id_a };
            v.push((other, eng.pair_spring(c.id_a, c.id_b).unwrap()));
        }
    });
    v.sort_by_key(|e| e.0);
    v
}

#[test]
fn spring_survives_forced_rebuilds() {
    let (a, id) = sticking_run(1, false, 400, 2.0 * D);
    let (b, _) = sticking_run(1, true, 400, 2.0 * D);
    assert!(b.rebuild_count() > 400 && a.rebuild_count() < 50);
    let sa = springs(&a, id);
    let sb = springs(&b, id);
    assert!(!sa.is_empty());
    assert!(
        sa.iter().any(|(_, xi)| xi.iter().any(|x| x.abs() > 1e-9)),
        "springs not loaded: {sa:?}"
    );
    // Bitwise: the id-keyed history is restored exactly after every rebuild and spatial sort.
    assert_eq!(sa, sb);
    assert_eq!(a.particles()[id as usize], b.particles()[id as usize]);
}

#[test]
fn spring_survives_migration_between_subdomains() {
    // Two slabs of 4D; the sphere starts at x = 3.8D and rolls across x = 4D.
    let steps = 3000;
    let (one, id) = sticking_run(1, false, steps, 3.8 * D);
    let (two, _) = sticking_run(2, false, steps, 3.8 * D);
    assert_eq!(two.n_domains(), 2);
    let x_end = one.particles()[id as usize].pos[0];
    assert!(
        x_end > 4.1 * D,
        "sphere did not cross the slab face: x = {x_end}"
    );
    assert_eq!(two.owner_domain(id), Some(1));
    let s1 = springs(&one, id);
    assert!(s1.iter().any(|(_, xi)| xi.iter().any(|x| x.abs() > 1e-9)));
    assert_eq!(s1, springs(&two, id));
    assert_eq!(one.particles(), two.particles());
}

#[test]
fn time_step_above_limit_is_refused() {
    let ps = vec![grain(
        0,
        0.5 * D,
        [2.0 * D, 2.0 * D, 0.0],
        [0.0; 3],
        Kind::Mobile,
    )];
    let rayleigh = Material::default().rayleigh_time(0.5 * D, RHO);
    let c = EngineConfig {
        box_x: 8.0 * D,
        box_y: 8.0 * D,
        dt: 0.21 * rayleigh,
        ..EngineConfig::default()
    };
    match Engine::new(c.clone(), ConstantFriction(0.5), ps.clone(), None) {
        Err(DemError::TimeStepTooLarge { limit, .. }) => {
            assert!((limit - MAX_DT_OVER_RAYLEIGH * rayleigh).abs() < 1e-15)
        }
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("accepted dt = 0.21 t_R"),
    }
    let ok = EngineConfig {
        dt: 0.19 * rayleigh,
        ..c
    };
    assert!(Engine::new(ok, ConstantFriction(0.5), ps, None).is_ok());
}

#[test]
fn runaway_overlap_names_particles_and_step() {
    // 30 m/s head-on: the overlap passes 5% of a diameter within a few steps.
    let ps = vec![
        grain(
            0,
            0.5 * D,
            [3.0 * D, 4.0 * D, 0.0],
            [15.0, 0.0, 0.0],
            Kind::Mobile,
        ),
        grain(
            1,
            0.5 * D,
            [4.05 * D, 4.0 * D, 0.0],
            [-15.0, 0.0, 0.0],
            Kind::Mobile,
        ),
    ];
    let c = EngineConfig {
        box_x: 8.0 * D,
        box_y: 8.0 * D,
        ..EngineConfig::default()
    };
    let mut eng = Engine::new(c, ConstantFriction(0.5), ps, None).unwrap();
    let err = eng.run(100).unwrap_err();
    match err {
        DemError::RunawayOverlap {
            particle,
            partner,
            step,
            overlap_over_d,
            ..
        } => {
            assert_eq!((particle, partner), (0, 1));
            assert!(step > 0 && step < 10, "step {step}");
            assert!(overlap_over_d > 0.05);
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn nan_stops_the_run_with_particle_and_step() {
    let ps = vec![
        grain(0, 0.5 * D, [3.0 * D, 4.0 * D, 0.0], [0.0; 3], Kind::Mobile),
        grain(1, 0.5 * D, [5.0 * D, 4.0 * D, 0.0], [0.0; 3], Kind::Mobile),
    ];
    let c = EngineConfig {
        box_x: 8.0 * D,
        box_y: 8.0 * D,
        ..EngineConfig::default()
    };
    let mut eng = Engine::new(c, ConstantFriction(0.5), ps, None).unwrap();
    eng.run(5).unwrap();
    eng.for_each_mobile_mut(|id, _, v, _| {
        if id == 1 {
            v[2] = f64::NAN;
        }
    });
    match eng.step().unwrap_err() {
        DemError::NonFinite { particle, step, .. } => assert_eq!((particle, step), (1, 6)),
        e => panic!("wrong error {e}"),
    }
}
