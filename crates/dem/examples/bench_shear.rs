//! The `sweep bench dem` cell without the CLI (same figures, same JSON keys), so the engine can
//! be timed with `cargo run --release -p sweep-dem --example bench_shear -- THREADS STRAIN
//! [SKIN_D] [coated]`; `coated` shears with the coated law of eq. (8) (P/P* = 10⁻³, b̃ = 3.5,
//! ΔL = 0.9, the point of `docs/dem.md`, "Performance") instead of μ_p = 0.5.
use std::time::Instant;
use sweep_dem::shear::{compact, shear, FrictionModel, ShearConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let strain: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let friction = if args.get(4).is_some_and(|a| a == "coated") {
        FrictionModel::Coated {
            law: sweep_physics::FrictionLaw::new(0.5, 0.05, 0.9).expect("valid law"),
            p_over_pstar: 1e-3,
            b_tilde: 3.5,
        }
    } else {
        FrictionModel::Constant(0.5)
    };
    let cfg = ShearConfig {
        friction,
        inertial_number: 0.1,
        min_strain: 0.0,
        window_strain: strain,
        strain_budget: strain,
        // Timed at full speed from the start, as the LAMMPS input does.
        ramp_strain: 0.0,
        threads,
        ..ShearConfig::default()
    }
    // The LAMMPS input's time step (`sweep bench dem` takes it too).
    .with_time_step(2e-6);
    let t0 = Instant::now();
    let packing = match compact(&cfg) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("compaction failed: {e}");
            std::process::exit(1);
        }
    };
    let tc = t0.elapsed().as_secs_f64();
    // Optional third argument: the Verlet skin of the shear stage, in d.
    let mut cfg = cfg;
    if let Some(skin) = args.get(3).and_then(|s| s.parse().ok()) {
        cfg.skin_d = skin;
    }
    let t1 = Instant::now();
    let m = match shear(&cfg, &packing) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("shear failed: {e}");
            std::process::exit(1);
        }
    };
    let t = t1.elapsed().as_secs_f64();
    println!(
        "{{\"bench\":\"dem\",\"threads\":{threads},\"strain\":{},\"seconds\":{t},\"seconds_per_strain\":{},\"flowing_particle_steps_per_s\":{},\"n_flowing\":{},\"n_particles\":{},\"dt_s\":{},\"steps\":{},\"compaction_s\":{tc},\"mu\":{},\"phi\":{}}}",
        m.strain,
        t / m.strain,
        m.flowing_particle_steps as f64 / t,
        m.n_flowing,
        m.n_particles,
        m.dt,
        m.steps,
        m.mu,
        m.phi
    );
}
