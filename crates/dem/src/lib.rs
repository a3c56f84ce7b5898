//! Hertz–Mindlin DEM engine with tangential history, domain decomposition and the
//! pressure-imposed plane-shear cell (pure library: no I/O, no async; rayon threads only).
//!
//! * [`contact`]: the contact model (Hertz, restitution-calibrated damping, Mindlin spring with
//!   Coulomb cap, pluggable μ_p, optional adhesion).
//! * [`engine`]: spheres, velocity-Verlet, cell lists with a Verlet skin, slab decomposition
//!   with ghost exchange ([`halo`]), id-keyed tangential history, bitwise determinism for any
//!   thread count.
//! * [`shear`]: the plane-shear rheometer of the paper's Section 7 and its measurements.
//!
//! Units are SI throughout. See `docs/dem.md` for the model, the choices and the validation.

// Index loops over the three Cartesian axes and over histogram bins read better than iterator
// chains in this numerical code; the rayon phase closures take tuples of split borrows.
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

pub mod contact;
pub mod engine;
pub mod error;
pub mod exchange;
pub mod halo;
pub mod rng;
pub mod shear;
mod team;

pub use contact::{
    calibrate_damping, hertz_contact_time, lammps_damping, restitution_for_damping, CoatedFriction,
    ConstantFriction, ContactFriction, ContactLaw, Material, MAX_DT_OVER_RAYLEIGH,
};
pub use engine::{ContactView, Engine, EngineConfig, Kind, Particle, RigidBody};
pub use error::DemError;
