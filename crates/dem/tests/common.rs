#![allow(dead_code)]
//! Helpers shared by the integration tests.
use sweep_dem::shear::{compact, ShearConfig};
use sweep_dem::{EngineConfig, Kind, Particle, RigidBody};

pub const D: f64 = 1e-3;
pub const RHO: f64 = 2500.0;

pub fn grain(id: u32, radius: f64, pos: [f64; 3], vel: [f64; 3], kind: Kind) -> Particle {
    Particle {
        id,
        radius,
        mass: RHO * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
        pos,
        vel,
        omega: [0.0; 3],
        kind,
    }
}

/// A compacted 9d × 5d × 3d shear cell (three slabs of 3d fit) with a shear-like velocity field
/// on the flowing grains, so that grains migrate between slabs with their springs, and its top
/// plate moving at 0.2 m/s under 1 kPa. `threads` of the config is left at 1.
pub fn sheared_small_cell() -> (EngineConfig, Vec<Particle>, RigidBody) {
    let base = ShearConfig {
        cell_x_d: 9.0,
        cell_y_d: 5.0,
        height_d: 3.0,
        ..ShearConfig::default()
    };
    let pack = compact(&base).unwrap();
    let cfg = EngineConfig {
        box_x: pack.box_xy[0],
        box_y: pack.box_xy[1],
        dt: pack.dt,
        ..EngineConfig::default()
    };
    let mut ps = pack.particles.clone();
    for p in ps.iter_mut().filter(|p| p.kind == Kind::Mobile) {
        p.vel = [0.2 * (p.pos[2] / 5e-3), 0.01 * (p.pos[0] * 1e3).sin(), 0.0];
    }
    let rigid = RigidBody {
        mass: pack.wall_mass,
        velocity: [0.2, 0.0, 0.0],
        free: [false, false, true],
        external_force: [0.0, 0.0, -1000.0 * pack.box_xy[0] * pack.box_xy[1]],
        max_speed: None,
    };
    (cfg, ps, rigid)
}
