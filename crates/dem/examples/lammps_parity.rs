//! Our side of the LAMMPS damping parity check (docs/dem/lammps-damping.md).
//!
//! LAMMPS 29 Sep 2021 `damping tsuji` turns the number given after `hertz/material E` into the
//! prefactor α(e_in) of η_n = α √(m* (4/3) E* a) through the Tsuji polynomial, the same δ^{1/4}
//! form as our η_n = c √(m* k_n). This example
//! 1. prints α(0.2) (what scripts/lammps used) and the restitution it realises by our
//!    dimensionless integration (`restitution_for_damping`);
//! 2. solves α(e_in) = c(e = 0.2) = `calibrate_damping(0.2)` for e_in (the `damp_coeff` that
//!    makes LAMMPS use our damping);
//! 3. for both prefactors, collides two d = 1 mm grains head-on with our engine (ρ = 2500,
//!    E = 10⁷ Pa, ν = 0.3) at 0.1 and 1 m/s and dt = 2 µs and 0.1 µs and prints the realised
//!    restitution and contact time, measured as in scripts/lammps/in.collision (free flights
//!    before and after the contact: t_c = T − g_end/v_out − g₀/v), next to the dimensionless
//!    prediction (RK4) and the undamped Hertz time 2.9432 δ_max/v.
//!
//! Run: `cargo run --release -p sweep-dem --example lammps_parity`
use sweep_dem::{
    calibrate_damping, hertz_contact_time, restitution_for_damping, ConstantFriction, DemError,
    Engine, EngineConfig, Kind, Material, Particle,
};

const D: f64 = 1e-3; // grain diameter (m)
const RHO: f64 = 2500.0; // grain density (kg m⁻³)

/// LAMMPS 29 Sep 2021 `pair granular` `damping tsuji`: the prefactor α as a function of the
/// coefficient given in `pair_coeff` (pair_granular.cpp, coeff()).
fn tsuji_alpha(cor: f64) -> f64 {
    1.2728 - 4.2783 * cor + 11.087 * cor.powi(2) - 22.348 * cor.powi(3) + 27.467 * cor.powi(4)
        - 18.022 * cor.powi(5)
        + 4.8218 * cor.powi(6)
}

/// The root of α(e_in) = alpha on [lo, hi] by bisection (α is monotone on the brackets used);
/// `None` when α − alpha does not change sign on the bracket.
fn tsuji_inverse(alpha: f64, mut lo: f64, mut hi: f64) -> Option<f64> {
    let f = |x: f64| tsuji_alpha(x) - alpha;
    if f(lo) * f(hi) >= 0.0 {
        return None;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) * f(lo) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Dimensionless damped Hertz collision (`sweep_dem::contact::dimensionless_collision`):
/// (restitution, contact time, largest overlap) in units of t₀ = (m*/K)^{2/5} v^{−1/5} and
/// δ₀ = (m* v²/K)^{2/5}.
fn dimensionless_collision(c: f64) -> (f64, f64, f64) {
    let o = sweep_dem::contact::dimensionless_collision(c);
    (o.restitution, o.contact_time, o.max_overlap)
}

/// Collision with our engine (approach speed `v` along x, relative tangential speed `vt` along
/// y, time step `dt`), set up and measured like scripts/lammps/in.collision: returns the
/// restitution v_out/v, the contact time (s; meaningful for vt = 0 only) and grain 0's final
/// (vx, vy, ω_z) (grain 1 has the opposite ones).
fn engine_collision(
    restitution: f64,
    v: f64,
    vt: f64,
    dt: f64,
    t_hertz: f64,
    d_max_hertz: f64,
) -> Result<(f64, f64, [f64; 3]), DemError> {
    let r = 0.5 * D;
    let mass = RHO * std::f64::consts::PI / 6.0 * D.powi(3);
    // Initial gap 0.02 δ_max, 4 undamped contact times of run: the same as in.collision.
    let g0 = 0.02 * d_max_hertz;
    let grain = |id: u32, x: f64, vx: f64, vy: f64| Particle {
        id,
        radius: r,
        mass,
        pos: [x, 5.0 * D, 5.0 * D],
        vel: [vx, vy, 0.0],
        omega: [0.0; 3],
        kind: Kind::Mobile,
    };
    let x0 = 5.0 * D;
    let ps = vec![
        grain(0, x0 - 0.5 * (D + g0), 0.5 * v, -0.5 * vt),
        grain(1, x0 + 0.5 * (D + g0), -0.5 * v, 0.5 * vt),
    ];
    let cfg = EngineConfig {
        box_x: 10.0 * D,
        box_y: 10.0 * D,
        dt,
        material: Material {
            restitution,
            ..Material::default()
        },
        ..EngineConfig::default()
    };
    let mut eng = Engine::new(cfg, ConstantFriction(0.5), ps, None)?;
    let n = ((g0 / v + 4.0 * t_hertz) / dt).ceil() as u64;
    eng.run(n)?;
    let ps = eng.particles();
    let v_out = ps[1].vel[0] - ps[0].vel[0];
    let gap = ps[1].pos[0] - ps[0].pos[0] - D;
    let t_c = n as f64 * dt - gap / v_out - g0 / v;
    Ok((v_out / v, t_c, [ps[0].vel[0], ps[0].vel[1], ps[0].omega[2]]))
}

fn main() -> Result<(), DemError> {
    let c_ours = calibrate_damping(0.2);
    let a_old = tsuji_alpha(0.2);
    let root_neg = tsuji_inverse(c_ours, -0.5, 0.0).unwrap_or(f64::NAN);
    let root_pos = tsuji_inverse(c_ours, 1.2, 2.0).unwrap_or(f64::NAN);
    println!("our calibrated prefactor for e = 0.2: c = {c_ours:.6}");
    println!(
        "LAMMPS tsuji 0.2: alpha = {a_old:.6} ({:.3} x ours), realises e = {:.5}",
        a_old / c_ours,
        restitution_for_damping(a_old)
    );
    println!(
        "tsuji coefficient giving alpha = c: {root_neg:.6} (alpha = {:.7}) or {root_pos:.6} (alpha = {:.7})",
        tsuji_alpha(root_neg),
        tsuji_alpha(root_pos)
    );
    println!(
        "tsuji {:.6} as written (6 digits): alpha = {:.7}",
        (root_neg * 1e6).round() / 1e6,
        tsuji_alpha((root_neg * 1e6).round() / 1e6)
    );

    let m_star = 0.5 * RHO * std::f64::consts::PI / 6.0 * D.powi(3);
    let r_star = 0.25 * D;
    let e_star = Material::default().e_star();
    let k = 4.0 / 3.0 * e_star * r_star.sqrt();
    println!();
    println!("prefactor  e_ode    t_c/t_hertz_ode  v_in  dt       e_engine  t_c_engine (s)  t_c_ode (s)  t_hertz (s)");
    for (label, c) in [("tsuji 0.2", a_old), ("matched", c_ours)] {
        let e = restitution_for_damping(c);
        let (e_ode, tau_c, _) = dimensionless_collision(c);
        let (_, tau_hertz, _) = dimensionless_collision(0.0);
        for v in [0.1f64, 1.0] {
            let t0 = (m_star / k).powf(0.4) * v.powf(-0.2);
            let t_hertz = hertz_contact_time(m_star, r_star, e_star, v);
            let d_max = (5.0 * m_star * v * v / (4.0 * k)).powf(0.4);
            for dt in [2e-6, 1e-7] {
                let (e_eng, t_eng, _) = engine_collision(e, v, 0.0, dt, t_hertz, d_max)?;
                println!(
                    "{label:<10} {e_ode:.5}  {:<15.5} {v:<5} {dt:<8.1e} {e_eng:.5}   {t_eng:.5e}     {:.5e}  {t_hertz:.5e}",
                    tau_c / tau_hertz,
                    tau_c * t0
                );
            }
        }
    }
    // Oblique collisions (v_n = 1 m/s, v_t = 0.5 and 2 m/s, μ_p = 0.5): grain 0's final state,
    // to compare with the "oblique:" lines of in.collision -var vt ...
    println!();
    println!("oblique, v_n = 1 m/s: grain 0 (LAMMPS atom 1) final state (grain 1: the opposite)");
    let v = 1.0f64;
    let t_hertz = hertz_contact_time(m_star, r_star, e_star, v);
    let d_max = (5.0 * m_star * v * v / (4.0 * k)).powf(0.4);
    for (label, c) in [("matched", c_ours), ("tsuji 0.2", a_old)] {
        let e = restitution_for_damping(c);
        for vt in [0.5, 2.0] {
            for dt in [2e-6, 1e-7] {
                let (_, _, s0) = engine_collision(e, v, vt, dt, t_hertz, d_max)?;
                println!(
                    "oblique: {label:<10} v_t {vt} dt {dt:.0e} vx1 {:.6e} vy1 {:.6e} wz1 {:.6e}",
                    s0[0], s0[1], s0[2]
                );
            }
        }
    }
    Ok(())
}
