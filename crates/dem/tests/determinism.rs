//! Bitwise-identical trajectories for 1, 2 and 3 threads (issue 5, item 6).
mod common;
use common::sheared_small_cell;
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
        for (a, b) in p1.iter().zip(&p) {
            for ax in 0..3 {
                assert_eq!(
                    a.pos[ax].to_bits(),
                    b.pos[ax].to_bits(),
                    "particle {} axis {ax}, {t} threads",
                    a.id
                );
                assert_eq!(a.vel[ax].to_bits(), b.vel[ax].to_bits());
                assert_eq!(a.omega[ax].to_bits(), b.omega[ax].to_bits());
            }
        }
    }
}
