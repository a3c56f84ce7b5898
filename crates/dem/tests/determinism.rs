//! Bitwise-identical trajectories for 1, 2 and 3 threads (issue 5, item 6).
use sweep_dem::shear::*;
use sweep_dem::*;

#[test]
fn shear_cell_is_bitwise_identical_for_1_2_3_threads() {
    // 9d × 5d cell: three slabs of 3d (the narrowest the halo of 2.2d + skin allows).
    let base = ShearConfig {
        cell_x_d: 9.0,
        cell_y_d: 5.0,
        height_d: 3.0,
        min_strain: 0.0,
        window_strain: 0.1,
        strain_budget: 0.2,
        friction: FrictionModel::Constant(0.5),
        ..ShearConfig::default()
    };
    let pack = compact(&base).unwrap();
    let mut results = Vec::new();
    for threads in [1, 2, 3] {
        let c = ShearConfig {
            threads,
            ..base.clone()
        };
        // The packing itself must not depend on the thread count either.
        assert_eq!(
            compact(&c).unwrap(),
            pack,
            "compaction differs with {threads} threads"
        );
        let m = shear(&c, &pack).unwrap();
        results.push(m);
    }
    assert!(results[0].steps > 1000);
    for m in &results[1..] {
        assert_eq!(m.mu.to_bits(), results[0].mu.to_bits());
        assert_eq!(m.phi.to_bits(), results[0].phi.to_bits());
        assert!(m == &results[0], "{m:?} vs {:?}", results[0]);
    }
}

#[test]
fn engine_positions_bitwise_identical_across_threads() {
    // Direct engine check: all positions and velocities after N steps, compared bit for bit.
    let (cfg0, ps, rigid) = sheared_small_cell();
    let run = |threads: usize| {
        let cfg = EngineConfig {
            threads,
            ..cfg0.clone()
        };
        let ps = ps.clone();
        let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps, Some(rigid)).unwrap();
        eng.run(3000).unwrap();
        (eng.n_domains(), eng.rebuild_count(), eng.particles())
    };
    let (n1, r1, p1) = run(1);
    assert_eq!(n1, 1);
    assert!(r1 > 3, "too few rebuilds ({r1}) to exercise migration");
    for t in [2, 3] {
        let (n, r, p) = run(t);
        assert_eq!(n, t);
        assert_eq!(r, r1);
        assert_same_bits(&p1, &p, t);
    }
}

/// Positions, velocities and angular velocities of two runs, bit for bit.
fn assert_same_bits(reference: &[Particle], other: &[Particle], threads: usize) {
    assert_eq!(reference.len(), other.len());
    for (a, b) in reference.iter().zip(other) {
        for ax in 0..3 {
            assert_eq!(
                a.pos[ax].to_bits(),
                b.pos[ax].to_bits(),
                "particle {} axis {ax}, {threads} threads",
                a.id
            );
            assert_eq!(a.vel[ax].to_bits(), b.vel[ax].to_bits());
            assert_eq!(a.omega[ax].to_bits(), b.omega[ax].to_bits());
        }
    }
}

#[test]
fn uneven_and_moving_slabs_do_not_change_a_bit() {
    // The slab boundaries follow the threads' pace (engine/slabs.rs); here they are forced
    // far from even, twice, mid-run (the cell is 9d wide, a slab at least 2.4d), and held
    // there: the trajectory must stay the 1-slab one to the bit.
    let (cfg0, ps, rigid) = sheared_small_cell();
    let run = |threads: usize, moves: &[&[f64]]| {
        let cfg = EngineConfig {
            threads,
            ..cfg0.clone()
        };
        let lx = cfg.box_x;
        let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps.clone(), Some(rigid)).unwrap();
        eng.run(500).unwrap();
        // Held, so that they are where they were set whatever the load of the machine (the
        // pace balancing would move them back towards even).
        eng.set_slab_balancing(false);
        for fractions in moves {
            let bounds: Vec<f64> = fractions
                .iter()
                .map(|f| if *f == 1.0 { lx } else { f * lx })
                .collect();
            eng.set_slab_bounds(&bounds).unwrap();
            eng.run(1000).unwrap();
        }
        (eng.slab_bounds(), eng.particles())
    };
    let (_, p1) = run(1, &[&[0.0, 1.0], &[0.0, 1.0]]);
    let (b2, p2) = run(2, &[&[0.0, 0.3, 1.0], &[0.0, 0.7, 1.0]]);
    let (b3, p3) = run(3, &[&[0.0, 0.46, 0.73, 1.0], &[0.0, 0.27, 0.54, 1.0]]);
    // Not vacuous: the last boundaries set are the ones in place.
    assert!((b2[1] - 0.7 * b2[2]).abs() < 1e-12 * b2[2], "{b2:?}");
    assert!((b3[1] - 0.27 * b3[3]).abs() < 1e-12 * b3[3], "{b3:?}");
    assert_same_bits(&p1, &p2, 2);
    assert_same_bits(&p1, &p3, 3);
}

#[test]
fn slab_bounds_that_break_the_decomposition_are_refused() {
    let (cfg0, ps, rigid) = sheared_small_cell();
    let cfg = EngineConfig {
        threads: 2,
        ..cfg0.clone()
    };
    let lx = cfg.box_x;
    let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps, Some(rigid)).unwrap();
    let before = eng.slab_bounds();
    for (bad, says) in [
        (vec![0.0, lx], "need 3 boundaries"),
        (vec![0.0, 0.02 * lx, lx], "below the minimum"),
        (vec![0.1 * lx, 0.5 * lx, lx], "from 0 to the box length"),
        (vec![0.0, f64::NAN, lx], "from 0 to the box length"),
    ] {
        let e = eng.set_slab_bounds(&bad).unwrap_err().to_string();
        assert!(e.contains(says) && e.contains("slab_bounds"), "{e}");
    }
    assert_eq!(eng.slab_bounds(), before);
}

#[test]
fn runs_cut_into_batches_do_not_change_a_bit() {
    // Within a run, each step's `finish` already takes the next step's first half kick and
    // drift of the mobile grains (one pass over them instead of two); the last step of a run
    // leaves them for the next run. Cutting the same steps into other runs must not change a
    // bit, with body forces (gravity, drag) and a reference shear flow in the rebuild test.
    let (cfg0, ps, rigid) = sheared_small_cell();
    let run = |threads: usize, batches: &[u64]| {
        let cfg = EngineConfig {
            threads,
            gravity: [0.0, 0.0, -9.81],
            drag: 50.0,
            ..cfg0.clone()
        };
        let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps.clone(), Some(rigid)).unwrap();
        eng.set_reference_shear(40.0, 1.5e-3).unwrap();
        for &n in batches {
            if n == 1 {
                eng.step().unwrap();
            } else {
                eng.run(n).unwrap();
            }
        }
        (eng.rebuild_count(), eng.particles())
    };
    let (r1, p1) = run(1, &[800]);
    assert!(r1 > 3, "too few rebuilds ({r1})");
    for (threads, batches) in [
        (1, &[1, 1, 1, 97, 300, 1, 399][..]),
        (2, &[250, 1, 549][..]),
        (2, &[800][..]),
    ] {
        let (r, p) = run(threads, batches);
        assert_eq!(r, r1, "{threads} threads, batches {batches:?}");
        assert_same_bits(&p1, &p, threads);
    }
}
