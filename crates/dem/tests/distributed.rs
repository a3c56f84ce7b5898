//! The engine spread over ranks (issue 7, item 4) — here ranks are threads of one process joined
//! by `ThreadExchange`; `sweep-mpi` runs the same code over MPI. The same decomposition over
//! ranks and over threads must give the same trajectory bit for bit, with the tangential history
//! migrating with its grains.
use std::sync::Arc;

use sweep_dem::shear::sheared_small_cell;

use sweep_dem::exchange::{Exchange, ThreadExchange};
use sweep_dem::*;

/// Builds the engine on two in-process ranks (threads joined by `ThreadExchange`), runs `body`
/// on each with what `Engine::new_distributed` returned, and collects the results by rank.
fn on_two_ranks<T: Send>(
    cfg: &EngineConfig,
    ps: &[Particle],
    rigid: RigidBody,
    body: impl Fn(Result<Engine<ConstantFriction>, DemError>) -> T + Sync,
) -> Vec<T> {
    std::thread::scope(|s| {
        let handles: Vec<_> = ThreadExchange::group(2)
            .into_iter()
            .map(|ep| {
                let (cfg, ps, body) = (cfg.clone(), ps.to_vec(), &body);
                s.spawn(move || {
                    let x: Arc<dyn Exchange> = Arc::new(ep);
                    body(Engine::new_distributed(
                        cfg,
                        ConstantFriction(0.5),
                        ps,
                        Some(rigid),
                        x,
                    ))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

type Outcome = (u64, Vec<Particle>, [f64; 3], f64, usize, u64);

/// Steps, then reads everything a driver reads (all collective in the distributed engine).
fn drive(eng: &mut Engine<ConstantFriction>) -> Outcome {
    eng.set_reference_shear(40.0, 0.0).unwrap();
    for _ in 0..6 {
        eng.run(400).unwrap();
    }
    let mut contacts = 0;
    eng.for_each_contact(|_| contacts += 1);
    (
        eng.rebuild_count(),
        eng.particles(),
        eng.rigid_contact_force(),
        eng.kinetic_energy(),
        contacts,
        eng.step_count(),
    )
}

#[test]
fn two_ranks_give_the_trajectory_of_two_threads_bit_for_bit() {
    let (cfg, ps, rigid) = sheared_small_cell();
    let threaded = {
        let mut eng = Engine::new(
            EngineConfig {
                threads: 2,
                ..cfg.clone()
            },
            ConstantFriction(0.5),
            ps.clone(),
            Some(rigid),
        )
        .unwrap();
        assert_eq!(eng.n_domains(), 2);
        drive(&mut eng)
    };
    assert!(
        threaded.0 > 3,
        "too few rebuilds ({}) to migrate",
        threaded.0
    );
    let ranks: Vec<Outcome> = on_two_ranks(&cfg, &ps, rigid, |built| {
        let mut eng = built.unwrap();
        assert_eq!(eng.n_domains(), 2);
        let sizes = eng.domain_sizes();
        assert_eq!(sizes.len(), 2);
        assert_eq!(sizes.iter().sum::<usize>(), eng.n_particles());
        drive(&mut eng)
    });
    for (rank, got) in ranks.iter().enumerate() {
        assert_eq!(got.0, threaded.0, "rebuilds on rank {rank}");
        assert_eq!(got.5, threaded.5);
        assert_eq!(got.4, threaded.4, "contacts seen on rank {rank}");
        assert_eq!(got.3.to_bits(), threaded.3.to_bits(), "kinetic energy");
        for ax in 0..3 {
            assert_eq!(got.2[ax].to_bits(), threaded.2[ax].to_bits(), "wall force");
        }
        assert_eq!(got.1.len(), threaded.1.len());
        for (a, b) in got.1.iter().zip(&threaded.1) {
            for ax in 0..3 {
                assert_eq!(a.pos[ax].to_bits(), b.pos[ax].to_bits(), "grain {}", a.id);
                assert_eq!(a.vel[ax].to_bits(), b.vel[ax].to_bits());
                assert_eq!(a.omega[ax].to_bits(), b.omega[ax].to_bits());
            }
        }
    }
}

#[test]
fn a_failing_rank_stops_every_rank_with_its_error() {
    let (cfg, mut ps, rigid) = sheared_small_cell();
    // Two grains pushed deep into each other well inside slab 0 (x in 0..4.5 mm): a runaway
    // overlap on rank 0 only.
    let j = ps
        .iter()
        .position(|p| p.kind == Kind::Mobile && p.pos[0] > 1.5e-3 && p.pos[0] < 3e-3)
        .unwrap();
    let i = ps
        .iter()
        .position(|p| p.kind == Kind::Mobile && p.id != ps[j].id)
        .unwrap();
    let p = ps[j].pos;
    ps[i].pos = [p[0] + 0.3 * ps[j].radius, p[1], p[2]];
    let errors: Vec<DemError> = on_two_ranks(&cfg, &ps, rigid, |built| match built {
        Ok(mut eng) => eng.run(10).unwrap_err(),
        Err(e) => e,
    });
    let local = errors
        .iter()
        .filter(|e| matches!(e, DemError::RunawayOverlap { .. }))
        .count();
    let remote = errors
        .iter()
        .filter(|e| matches!(e, DemError::OnOtherRank { message, .. } if message.contains("runaway overlap")))
        .count();
    assert_eq!((local, remote), (1, 1), "{errors:?}");
}
