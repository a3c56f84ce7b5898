//! The plain-data messages of the domain decomposition.
//!
//! The box is cut into slabs along x; each slab (subdomain) owns the grains whose centre lies in
//! it and holds read-only copies (ghosts) of the grains of the other slabs, and periodic images
//! of its own, that lie within one halo width (2 R_max + skin) of its faces. Two exchanges exist:
//!
//! * at a neighbour rebuild, grains that left their slab move to their new owner as
//!   [`Migrant`]s carrying their tangential history ([`HistoryEntry`], keyed by partner id like
//!   LAMMPS's `fix neigh/history`), and every slab sends the static and dynamic data of its
//!   boundary grains as [`GhostRecord`]s;
//! * every step, only the dynamic state ([`GhostState`]) of the same grains' mobile ones, in
//!   the same order, is sent again (wall grains move with their wall, which every slab
//!   knows). It is sent at the end of the step before, with that step's wall forces, so that
//!   a step needs one meeting of the slabs, not two.
//!
//! All messages are `Copy`/`Vec` of plain structs with no pointers, so an MPI transport can send
//! them as they are. The threaded engine passes them between slabs through per-source mailboxes
//! read after a barrier (`engine.rs`, `team.rs`); migrants arrive in increasing source order, so
//! the arrival order does not depend on the number of threads.

/// Dynamic state of a ghost, sent every step (SI units). `repr(C)`: nine `f64` in this order,
/// which the engine's mailbox writes word by word (`engine/stream.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[repr(C)]
pub struct GhostState {
    /// Position (m), in the owner's frame (not shifted by the periodic image).
    pub pos: [f64; 3],
    /// Velocity (m s⁻¹).
    pub vel: [f64; 3],
    /// Angular velocity (rad s⁻¹).
    pub omega: [f64; 3],
}

/// A ghost as sent at a rebuild: static data, the binning coordinate and the current state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GhostRecord {
    /// Stable particle id.
    pub id: u32,
    /// [`crate::Kind`] as a byte.
    pub kind: u8,
    /// Radius (m).
    pub radius: f64,
    /// 1/mass (kg⁻¹), 0 for wall grains.
    pub inv_mass: f64,
    /// 1/moment of inertia (kg⁻¹ m⁻²), 0 for wall grains.
    pub inv_inertia: f64,
    /// x used to place the ghost in the receiver's cells (m): the position shifted by the
    /// periodic image the receiver sees.
    pub bin_x: f64,
    /// Index of the grain in its owner's list; for a periodic image of the receiver's own
    /// grain it identifies that grain.
    pub src_index: u32,
    /// State at the time of the rebuild.
    pub state: GhostState,
}

/// One entry of a grain's tangential history: the spring ξ (m) of its contact with `partner`,
/// stored in the canonical orientation of the pair (from the lower id to the higher id), so the
/// two mirrored entries of a contact are equal.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HistoryEntry {
    /// Id of the grain that holds the entry.
    pub owner: u32,
    /// Id of its contact partner.
    pub partner: u32,
    /// Tangential spring displacement (m).
    pub xi: [f64; 3],
}

/// A grain moving to another subdomain, with its full state and its contact history.
#[derive(Clone, Debug, PartialEq)]
pub struct Migrant {
    /// Stable particle id.
    pub id: u32,
    /// [`crate::Kind`] as a byte.
    pub kind: u8,
    /// Radius (m).
    pub radius: f64,
    /// 1/mass (kg⁻¹).
    pub inv_mass: f64,
    /// 1/moment of inertia (kg⁻¹ m⁻²).
    pub inv_inertia: f64,
    /// Position (m), wrapped into the periodic box.
    pub pos: [f64; 3],
    /// Velocity (m s⁻¹).
    pub vel: [f64; 3],
    /// Angular velocity (rad s⁻¹).
    pub omega: [f64; 3],
    /// The grain's history entries (owner = this grain).
    pub history: Vec<HistoryEntry>,
}

/// One subdomain's outgoing ghost messages to one destination.
#[derive(Clone, Debug, Default)]
pub struct SendList {
    /// Destination subdomain.
    pub dest: usize,
    /// Indices of the sent grains in the sender's owned list (fixed between rebuilds), the
    /// mobile grains first, then the wall grains.
    pub indices: Vec<u32>,
    /// Rebuild message, same order as `indices`.
    pub records: Vec<GhostRecord>,
    /// How many of `indices` (the first ones: the mobile grains) are sent again every step,
    /// as [`GhostState`]s; 0 for a slab's own periodic images, which no pair reads after the
    /// rebuild. Wall grains are not sent every step: a frozen grain does not move, and the
    /// receiver moves a rigid grain with the body, as its owner does.
    pub n_states: usize,
}
