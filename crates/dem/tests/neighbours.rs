//! The Verlet lists never miss a contact, with the classic rebuild test and with the shear-flow
//! reference of `Engine::set_reference_shear` (issue 5, item 3).
use sweep_dem::shear::*;
use sweep_dem::*;

/// Runs a sheared dense packing step by step and, at every step, compares the contacts the
/// engine's lists see with a brute-force search over all pairs. Returns the rebuild count.
fn missed_contacts(ref_rate_factor: f64) -> (usize, u64, usize) {
    let base = ShearConfig {
        cell_x_d: 7.0,
        cell_y_d: 7.0,
        height_d: 3.0,
        ..ShearConfig::default()
    };
    let pack = compact(&base).unwrap();
    let d = 1e-3;
    let [lx, ly] = pack.box_xy;
    let zb = pack.particles[pack.bottom_rough.start as usize..pack.bottom_rough.end as usize]
        .iter()
        .map(|p| p.pos[2])
        .sum::<f64>()
        / pack.bottom_rough.len() as f64;
    // A fast shear under the packing's 1 kPa, γ̇ = 200 s⁻¹ (I ≈ 0.3), so that the lists are
    // rebuilt often.
    let gamma_dot = 200.0;
    let h = pack.gap_m;
    let mut ps = pack.particles.clone();
    for p in ps.iter_mut() {
        match p.kind {
            Kind::Mobile => p.vel = [gamma_dot * (p.pos[2] - zb).clamp(0.0, h), 0.0, 0.0],
            Kind::Rigid => p.vel = [gamma_dot * h, 0.0, 0.0],
            Kind::Frozen => {}
        }
    }
    let rigid = RigidBody {
        mass: pack.wall_mass,
        velocity: [gamma_dot * h, 0.0, 0.0],
        free: [false, false, true],
        external_force: [0.0, 0.0, -1000.0 * lx * ly],
        max_speed: None,
    };
    let cfg = EngineConfig {
        box_x: lx,
        box_y: ly,
        dt: pack.dt,
        skin: 0.1 * d,
        threads: 2,
        ..EngineConfig::default()
    };
    let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps, Some(rigid)).unwrap();
    eng.set_reference_shear(ref_rate_factor * gamma_dot, zb)
        .unwrap();
    let radius: Vec<f64> = {
        let mut r = vec![0.0; pack.particles.len()];
        for p in &pack.particles {
            r[p.id as usize] = p.radius;
        }
        r
    };
    let kind: Vec<Kind> = {
        let mut k = vec![Kind::Mobile; pack.particles.len()];
        for p in &pack.particles {
            k[p.id as usize] = p.kind;
        }
        k
    };
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    let mut missed = 0;
    let mut seen_total = 0;
    for _ in 0..1500 {
        eng.step().unwrap();
        eng.snapshot(&mut pos, &mut vel);
        let mut listed = 0usize;
        eng.for_each_contact(|_| listed += 1);
        let mut brute = 0usize;
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                if kind[i] != Kind::Mobile && kind[j] != Kind::Mobile {
                    continue; // wall–wall pairs are never listed
                }
                let mut dx = [0.0; 3];
                for ax in 0..3 {
                    dx[ax] = pos[i][ax] - pos[j][ax];
                }
                dx[0] -= lx * (dx[0] / lx).round();
                dx[1] -= ly * (dx[1] / ly).round();
                let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                let rs = radius[i] + radius[j];
                if r2 < rs * rs {
                    brute += 1;
                }
            }
        }
        missed += brute.saturating_sub(listed);
        seen_total += brute;
    }
    (missed, eng.rebuild_count(), seen_total)
}

#[test]
fn no_contact_is_missed_whatever_the_reference_flow() {
    let (missed_classic, rebuilds_classic, seen) = missed_contacts(0.0);
    assert!(seen > 100_000, "too few contacts to test: {seen}");
    assert_eq!(missed_classic, 0);
    let (missed_matched, rebuilds_matched, _) = missed_contacts(1.0);
    assert_eq!(missed_matched, 0);
    // A wrong reference must stay correct (only less efficient).
    let (missed_reversed, rebuilds_reversed, _) = missed_contacts(-1.0);
    assert_eq!(missed_reversed, 0);
    eprintln!(
        "rebuilds: classic {rebuilds_classic}, matched {rebuilds_matched}, reversed {rebuilds_reversed}"
    );
    // Efficiency: a matched reference rebuilds less than the classic test, a reversed one more
    // (here 35 < 51 < 106 in a 3d-thick layer started from rest, where the transient's
    // fluctuations dominate; ~90 → ~200 steps between rebuilds in the steady benchmark cell).
    assert!(
        rebuilds_matched < rebuilds_classic && rebuilds_classic < rebuilds_reversed,
        "rebuilds: matched {rebuilds_matched}, classic {rebuilds_classic}, reversed {rebuilds_reversed}"
    );
}
