#![allow(dead_code)]
//! Helpers shared by the integration tests.
use sweep_dem::{Kind, Particle};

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
