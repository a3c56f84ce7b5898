//! The DEM engine: spheres, velocity-Verlet, cell lists with a Verlet skin, slab domain
//! decomposition over rayon threads, tangential history keyed by particle ids.
//!
//! # Determinism
//! Every pair force is computed in the canonical orientation of the pair (from the lower id to
//! the higher id) with the minimum-image separation of the stored positions, so the subdomain
//! that computes it, and whether the partner is owned, a ghost or a periodic image, do not change
//! a bit. Each slab keeps its pair list sorted by (apart at the last rebuild, lower id, higher
//! id) and scatters every pair force into its owned grains in that order, so each grain adds
//! its terms in an order fixed by the ids and by the positions at the rebuild (the partners it
//! touched then, by increasing id, then the others) — the same sequence of floating-point
//! additions in any decomposition, since every slab sees bitwise the same positions. The wall
//! forces are summed exactly on a fixed-point grid (`engine/wall_sum.rs`), so the slabs'
//! partial sums add up to the same bits wherever the boundaries are. Rebuilds are triggered by a global maximum, which does not depend on the order of
//! evaluation. Trajectories are therefore bitwise identical for any number of threads (tested in
//! `tests/determinism.rs`).
//!
//! # Threads
//! One `run` is one parallel region: a team of threads (thread t owns slabs t, t + team, …)
//! steps in lockstep, meeting at spinning barriers (`team.rs`). A step meets once, at its end:
//! (rebuild: migrate → barrier → sort, select ghosts → barrier → lists) unpack the ghost
//! states, forces, second half kick and, unless the step is the run's last, the mobile grains'
//! first half kick and drift of the next step (`FinishStep::drift_next`), whose ghost states
//! and displacement maximum are packed then → barrier → every thread adds up the slabs' exact
//! wall-force sums, kicks its copy of the rigid body, drifts its rigid grains and bounds their
//! displacement from the body's (`StepState::rigid_disp2`), which decides the next rebuild
//! without a second meeting. (A run's first step drifts every grain and meets once more
//! before its forces.) The quantities written before a barrier and read after it are kept by
//! the parity of their step, so that a member already packing the next step never overwrites
//! what a slower one is still reading. Per step there is one barrier and no allocation; every
//! member advances an identical copy of the shared state (`StepState`). At each rebuild the
//! slab boundaries move towards equal working times of the members (`engine/slabs.rs`): the
//! decomposition follows the machine's timing, which is harmless because nothing above
//! depends on it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use crate::contact::{ContactFriction, ContactLaw, Material, MAX_DT_OVER_RAYLEIGH};
use crate::error::{positive, DemError};
use crate::exchange::{Exchange, Reader, Writer};
use crate::halo::{GhostRecord, GhostState, HistoryEntry, Migrant, SendList};
use crate::team::SpinBarrier;

mod kernel;
mod lanes;
mod slabs;
mod stream;
mod wall_sum;
use kernel::{PairLanes, TouchFlags};
use slabs::{Pace, Slabs};
use wall_sum::WallSum;

const NONE: u32 = u32::MAX;

/// What a grain does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Integrated by velocity-Verlet (translation and rotation).
    Mobile,
    /// A wall grain that never moves.
    Frozen,
    /// A wall grain of the engine's rigid body: all rigid grains share its velocity.
    Rigid,
}

impl Kind {
    fn to_u8(self) -> u8 {
        match self {
            Kind::Mobile => 0,
            Kind::Frozen => 1,
            Kind::Rigid => 2,
        }
    }
    fn from_u8(k: u8) -> Kind {
        match k {
            0 => Kind::Mobile,
            1 => Kind::Frozen,
            _ => Kind::Rigid,
        }
    }
}

/// A sphere (SI units). Ids must be `0..n` in some order (they index the id-ordered outputs).
#[derive(Clone, Debug, PartialEq)]
pub struct Particle {
    /// Stable id, kept through reordering and migration.
    pub id: u32,
    /// Radius (m).
    pub radius: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Centre (m). x and y are periodic.
    pub pos: [f64; 3],
    /// Velocity (m s⁻¹).
    pub vel: [f64; 3],
    /// Angular velocity (rad s⁻¹).
    pub omega: [f64; 3],
    /// Mobile, frozen wall grain or rigid-wall grain.
    pub kind: Kind,
}

/// The rigid body made of all [`Kind::Rigid`] grains (the top plate of the shear cell): it
/// translates without rotating; along its `free` axes it obeys M dV/dt = F_contacts + F_ext,
/// along the others its velocity is prescribed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    /// Mass M (kg).
    pub mass: f64,
    /// Velocity (m s⁻¹); prescribed along the non-free axes.
    pub velocity: [f64; 3],
    /// Which axes follow the force balance.
    pub free: [bool; 3],
    /// External force on the body (N), e.g. (0, 0, −P A).
    pub external_force: [f64; 3],
    /// Optional cap on |V| along the free axes (m s⁻¹), used during compaction.
    pub max_speed: Option<f64>,
}

/// Engine settings (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct EngineConfig {
    /// Periodic box length along x (m).
    pub box_x: f64,
    /// Periodic box length along y (m).
    pub box_y: f64,
    /// Time step (s); at most [`MAX_DT_OVER_RAYLEIGH`] times the Rayleigh time.
    pub dt: f64,
    /// Verlet skin (m): pairs closer than Rᵢ+Rⱼ+skin are listed; rebuild when a grain moved
    /// more than skin/2.
    pub skin: f64,
    /// Grain material.
    pub material: Material,
    /// Optional adhesive pull-off force F_c (N); `None` = no adhesion.
    pub pull_off: Option<f64>,
    /// Worker threads; the box is cut into this many slabs when they are wide enough.
    pub threads: usize,
    /// Body acceleration on mobile grains (m s⁻²).
    pub gravity: [f64; 3],
    /// Largest overlap tolerated, as a fraction of the smaller diameter (0.05).
    pub max_overlap: f64,
    /// Background viscous drag rate (s⁻¹) on mobile grains, F = −m · drag · v and
    /// T = −I · drag · ω: 0 except while compacting, where it removes the energy of rattlers.
    pub drag: f64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            box_x: 0.02,
            box_y: 0.02,
            dt: 2e-6,
            skin: 1e-4,
            material: Material::default(),
            pull_off: None,
            threads: 1,
            gravity: [0.0; 3],
            max_overlap: 0.05,
            drag: 0.0,
        }
    }
}

/// Per-contact quantities kept for the measurements.
#[derive(Clone, Copy, Debug, Default)]
struct PairAux {
    mu_p: f64,
    sliding_speed: f64,
    normal_force: f64,
    overlap: f64,
}

/// One contact as seen by [`Engine::for_each_contact`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactView {
    /// Lower id of the pair.
    pub id_a: u32,
    /// Higher id.
    pub id_b: u32,
    /// Kinds of the two grains.
    pub kinds: [Kind; 2],
    /// μ_p used at the last step.
    pub mu_p: f64,
    /// Sliding speed |v_t| (m s⁻¹).
    pub sliding_speed: f64,
    /// Elastic normal force F_n (N).
    pub normal_force: f64,
    /// Overlap δ (m).
    pub overlap: f64,
}

/// A grain's contact force (N) and torque (N m) side by side in one cache line, so that the
/// force loop adds a pair's six terms with two vector additions instead of six scalar ones.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct ForceTorque([f64; 8]);

impl ForceTorque {
    fn new(f: [f64; 3], t: [f64; 3]) -> Self {
        ForceTorque([f[0], f[1], f[2], t[0], t[1], t[2], 0.0, 0.0])
    }
    #[inline(always)]
    fn force(&self) -> [f64; 3] {
        [self.0[0], self.0[1], self.0[2]]
    }
    #[inline(always)]
    fn torque(&self) -> [f64; 3] {
        [self.0[3], self.0[4], self.0[5]]
    }
}

/// One slab: owned grains first (`0..n_owned`), then ghosts.
#[derive(Default)]
struct Domain {
    x0: f64,
    x1: f64,
    n_owned: usize,
    id: Vec<u32>,
    kind: Vec<Kind>,
    rad: Vec<f64>,
    inv_m: Vec<f64>,
    inv_i: Vec<f64>,
    pos: Vec<[f64; 3]>,
    vel: Vec<[f64; 3]>,
    omg: Vec<[f64; 3]>,
    bin_x: Vec<f64>,
    // owned only
    ft: Vec<ForceTorque>,
    pos0: Vec<[f64; 3]>,
    // lowest and highest z of the owned frozen grains at the last rebuild (None: not known,
    // after the grains changed since), see `drift`
    frozen_z: Option<[f64; 2]>,
    // lowest and highest z of the owned rigid grains at the last rebuild (+∞, −∞ if none)
    rigid_z: [f64; 2],
    // owned grains 0..n_mobile are the mobile ones (see `mobile_run`)
    n_mobile: usize,
    // the rebuilds before the next spatial sort (0: at the next rebuild; see `spatial_sort`)
    rebuilds_to_sort: u32,
    // ghosts only (index g - n_owned): owned index of which this ghost is a periodic image
    image_of: Vec<u32>,
    // local indices of the ghosts of rigid-wall grains (moved by `unpack`, not sent)
    rigid_ghosts: Vec<u32>,
    // per foreign list received at the rebuild: (source slab, local index of its first ghost,
    // its number of mobile grains, listed first)
    ghosts_from: Vec<(u32, u32, u32)>,
    // per source slab, the positions in its list of the mobile ghosts the pairs read (see
    // `choose_wanted`; published in the outbox for the sources)
    wants: Vec<Vec<u32>>,
    // pair list, aligned arrays
    pair_ab: Vec<[u32; 2]>,
    pair_xi: PairLanes<3>,
    pair_touch: TouchFlags,
    pair_aux: Vec<PairAux>,
    // owned index receiving each side's force (NONE for a foreign ghost)
    pair_tgt: Vec<[u32; 2]>,
    // per-pair constants: Rᵢ + Rⱼ, R* = RᵢRⱼ/(Rᵢ+Rⱼ), m* = 1/(1/mᵢ + 1/mⱼ), Rᵢ, Rⱼ (the
    // radii here save the force loop two scattered loads per pair)
    pair_geo: PairLanes<5>,
    // per chunk of four pairs (pairs 4c .. 4c + 3): the smallest gap |r| − (Rᵢ + Rⱼ) (m) of
    // its pairs at the rebuild, −∞ if one of them touched then (see `build_pairs_with`)
    chunk_gap: Vec<f64>,
    // chunks the force loop passed over so far (a measure, and the test's evidence)
    chunks_passed_over: u64,
    // rebuild scratch
    hist: Vec<HistoryEntry>,
    // where each owner id's run of `hist` starts (index id), and one past the last owner
    hist_start: Vec<u32>,
    hist_sorted: Vec<HistoryEntry>,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cell_of: Vec<u32>,
    cell_pos: Vec<[f64; 4]>,
    cell_rank: Vec<f64>,
    perm: Vec<u32>,
    // candidates of a rebuild (local indices, spring) and their sort keys, (lower id, higher
    // id) with the candidate's index, one list for the pairs touching now and one for the others
    pair_found: Vec<([u32; 2], [f64; 3])>,
    pair_keys: [Vec<(u64, u32)>; 2],
    // the gap at the rebuild of each candidate (index as `pair_found`; −∞ if touching), and
    // the apart keys regrouped by gap (first the scratch of the key sorts)
    found_gap: Vec<f64>,
    apart_by_gap: Vec<(u64, u32)>,
    err: Option<DemError>,
}

/// Geometry shared by the phases.
#[derive(Clone, Copy)]
struct Geom {
    lx: f64,
    ly: f64,
    halo: f64,
    skin: f64,
    n_dom: usize,
}

impl Geom {
    /// The rebuild test on the largest squared displacement `m2` (see
    /// [`Engine::set_reference_shear`]).
    ///
    /// A pair not listed was at D ≥ Rₐ + R_b + skin at the rebuild; now (see `approach_bound`)
    /// it is at least D √(1 − |Γ|) − 2m apart, which grows with D, so it cannot touch while
    /// 2m + (Rₐ + R_b + skin)(1 − √(1 − |Γ|)) ≤ skin; the worst pair has Rₐ + R_b = 2R_max.
    fn must_rebuild(&self, m2: f64, ref_strain: f64) -> bool {
        let skin = self.skin;
        if ref_strain == 0.0 {
            return m2 > (0.5 * skin).powi(2);
        }
        2.0 * m2.sqrt() + self.halo * shear_closing(ref_strain) > skin
    }

    /// How much closer two grains of a listed pair can be now than at the last rebuild (m),
    /// given the largest squared displacement `m2` relative to the reference shear flow and
    /// that flow's strain Γ since the rebuild. With pᵢ = qᵢ + Γ (qᵢ,z − z0) x̂ + uᵢ, |uᵢ| ≤ m
    /// and Δ = qₐ − q_b, D = |Δ|: |Δ + Γ Δz x̂|² = D² + 2Γ Δx Δz + Γ² Δz² ≥ D² (1 − |Γ|)
    /// (as 2|Δx Δz| ≤ D²), so |pₐ − p_b| ≥ D √(1 − |Γ|) − 2m, closer by at most
    /// 2m + D (1 − √(1 − |Γ|)); a listed pair has D < Rₐ + R_b + skin ≤ halo. The same on
    /// every member (global `m2`); it only decides which pairs are known to be apart, never a
    /// result.
    fn approach_bound(&self, m2: f64, ref_strain: f64) -> f64 {
        2.0 * m2.sqrt() + self.halo * shear_closing(ref_strain)
    }

    #[inline(always)]
    fn min_image(&self, mut d: [f64; 3]) -> [f64; 3] {
        if d[0] > 0.5 * self.lx {
            d[0] -= self.lx;
        } else if d[0] < -0.5 * self.lx {
            d[0] += self.lx;
        }
        if d[1] > 0.5 * self.ly {
            d[1] -= self.ly;
        } else if d[1] < -0.5 * self.ly {
            d[1] += self.ly;
        }
        d
    }
}

/// The DEM engine, generic over the friction law (monomorphised: no dynamic dispatch per
/// contact).
pub struct Engine<F: ContactFriction> {
    cfg: EngineConfig,
    law: ContactLaw,
    friction: F,
    geom: Geom,
    domains: Vec<Domain>,
    /// Per source slab: its send lists (ghost records at a rebuild, ghost states every step).
    outboxes: Vec<Outbox>,
    /// Per source slab, per destination slab: the grains that changed owner at a rebuild.
    migrants: Vec<Mutex<Vec<Vec<Migrant>>>>,
    /// Per slab, by the parity of the step: largest squared (non-affine) displacement of its
    /// mobile and frozen grains since the last rebuild, as f64 bits (the rigid grains' is
    /// bounded from the body's motion, `StepState::rigid_disp2`).
    max_disp: Vec<[AtomicU64; 2]>,
    /// Per slab, by the parity of the step: its member's working time since the last
    /// rebalance (ns, f64 bits).
    busy: Vec<[AtomicU64; 2]>,
    /// Per slab, by the parity of the step: the exact sums of the contact forces on its rigid
    /// and on its frozen wall grains (`wall_sum.rs`), added up by every member.
    wall_partials: Vec<[WallSlot; 2]>,
    /// Per slab: the lowest and highest height of its rigid grains at the last rebuild (f64
    /// bits), for the rigid grains' displacement bound.
    rigid_heights: Vec<[AtomicU64; 2]>,
    any_error: AtomicBool,
    pool: Option<rayon::ThreadPool>,
    /// Threads that step the slabs: thread t owns slabs t, t + team, …
    team: usize,
    /// Global index of each slab held here (all of them, or this rank's one when distributed).
    dom_index: Vec<usize>,
    /// Set when the slabs are spread over processes (one per rank).
    exchange: Option<Arc<dyn Exchange>>,
    /// (rank, message) of the first failing rank of a distributed run.
    remote_error: Mutex<Option<(usize, String)>>,
    state: StepState,
    n_particles: usize,
}

/// The part of the engine's state that every thread of the team advances identically (each
/// holds a copy during a run; they agree bit for bit because they see the same inputs).
#[derive(Clone, Debug)]
struct StepState {
    rigid: Option<RigidBody>,
    rigid_force: [f64; 3],
    frozen_force: [f64; 3],
    /// Sums of the two wall forces over the steps since the last `take_wall_force_sums`.
    rigid_force_sum: [f64; 3],
    frozen_force_sum: [f64; 3],
    sum_steps: u64,
    step: u64,
    rebuilds: u64,
    force_rebuild: bool,
    /// Reference shear flow for the rebuild test: rate γ̇ (s⁻¹) of v_ref = γ̇ (z − z0) x̂.
    ref_rate: f64,
    ref_z0: f64,
    /// ∫ γ̇ dt since the last rebuild.
    ref_strain: f64,
    /// Steps since the last rebuild.
    ref_steps: u64,
    /// The rigid body's displacement since the last rebuild (m): the sum of its drifts
    /// dt v, and the sum of their absolute values (|x| + |y| + |z|), for the rounding bound.
    rigid_shift: [f64; 3],
    rigid_travel: f64,
    /// The lowest and highest height of all rigid grains at the last rebuild (m; +∞, −∞ when
    /// there are none).
    rigid_z: [f64; 2],
    /// The most two grains of a listed pair can have approached each other since the last
    /// rebuild (m), a running maximum of `approach_bound` (see `forces`).
    approach_bound: f64,
    /// Whether the force loop passes over the chunks known to be apart (always, except in
    /// the test that checks it changes no bit).
    pass_over_apart: bool,
    /// The slab boundaries, moved at rebuilds to follow the members' pace (`slabs.rs`)
    /// unless `hold_bounds`.
    slabs: Slabs,
    /// Whether the boundaries stay where they are (`Engine::set_slab_balancing`).
    hold_bounds: bool,
}

/// What one run of the team does.
#[derive(Clone, Copy, PartialEq)]
enum Phase {
    /// Construction: build the lists and the initial forces, no motion.
    Init,
    /// `n` velocity-Verlet steps.
    Steps(u64),
}

impl<F: ContactFriction> Engine<F> {
    /// Builds the engine, validates the parameters and the time step, distributes the grains to
    /// the slabs, builds the neighbour lists and computes the initial forces.
    pub fn new(
        cfg: EngineConfig,
        friction: F,
        particles: Vec<Particle>,
        rigid: Option<RigidBody>,
    ) -> Result<Self, DemError> {
        Self::build(cfg, friction, particles, rigid, None)
    }

    /// The same engine spread over the ranks of `exchange`: one slab per rank (the
    /// decomposition of `exchange.size()` threads), one thread per rank (`cfg.threads` is not
    /// used). Every rank passes the same arguments (all the grains); each keeps the grains of its
    /// slab. Every method is then collective: all ranks call the same methods in the same order
    /// (the driver runs SPMD), and the accessors (`particles`, `snapshot`, `for_each_contact`,
    /// energies, forces) return the global answer on every rank.
    pub fn new_distributed(
        cfg: EngineConfig,
        friction: F,
        particles: Vec<Particle>,
        rigid: Option<RigidBody>,
        exchange: Arc<dyn Exchange>,
    ) -> Result<Self, DemError> {
        Self::build(cfg, friction, particles, rigid, Some(exchange))
    }

    fn build(
        cfg: EngineConfig,
        friction: F,
        particles: Vec<Particle>,
        rigid: Option<RigidBody>,
        exchange: Option<Arc<dyn Exchange>>,
    ) -> Result<Self, DemError> {
        positive("box_x", cfg.box_x)?;
        positive("box_y", cfg.box_y)?;
        positive("dt", cfg.dt)?;
        positive("skin", cfg.skin)?;
        positive("max_overlap", cfg.max_overlap)?;
        crate::error::non_negative("drag", cfg.drag)?;
        if cfg.threads == 0 {
            return Err(DemError::InvalidParameter {
                name: "threads",
                value: 0.0,
                reason: "must be >= 1".into(),
            });
        }
        for g in cfg.gravity {
            if !g.is_finite() {
                return Err(DemError::InvalidParameter {
                    name: "gravity",
                    value: g,
                    reason: "must be finite".into(),
                });
            }
        }
        let law = ContactLaw::new(&cfg.material, cfg.pull_off)?;
        let n = particles.len();
        if n == 0 {
            return Err(DemError::InvalidSetup("no particles".into()));
        }
        let mut seen = vec![false; n];
        let mut r_max: f64 = 0.0;
        let mut rayleigh = f64::INFINITY;
        for p in &particles {
            let idx = p.id as usize;
            if idx >= n || seen[idx] {
                return Err(DemError::InvalidSetup(format!(
                    "particle ids must be a permutation of 0..{n}; got {} (duplicate or out of range)",
                    p.id
                )));
            }
            seen[idx] = true;
            positive("radius", p.radius)?;
            positive("mass", p.mass)?;
            for v in p.pos.iter().chain(&p.vel).chain(&p.omega) {
                if !v.is_finite() {
                    return Err(DemError::NonFinite {
                        particle: p.id,
                        step: 0,
                        field: "initial state",
                    });
                }
            }
            r_max = r_max.max(p.radius);
            match p.kind {
                Kind::Mobile => {
                    let rho = p.mass / (4.0 / 3.0 * std::f64::consts::PI * p.radius.powi(3));
                    rayleigh = rayleigh.min(cfg.material.rayleigh_time(p.radius, rho));
                }
                Kind::Rigid | Kind::Frozen => {}
            }
        }
        if rayleigh.is_finite() && cfg.dt > MAX_DT_OVER_RAYLEIGH * rayleigh {
            return Err(DemError::TimeStepTooLarge {
                dt: cfg.dt,
                limit: MAX_DT_OVER_RAYLEIGH * rayleigh,
                rayleigh,
                max_fraction: MAX_DT_OVER_RAYLEIGH,
            });
        }
        if let Some(rb) = &rigid {
            positive("rigid.mass", rb.mass)?;
            for v in rb.velocity.iter().chain(&rb.external_force) {
                if !v.is_finite() {
                    return Err(DemError::InvalidParameter {
                        name: "rigid",
                        value: *v,
                        reason: "velocity and force must be finite".into(),
                    });
                }
            }
        }
        let halo = 2.0 * r_max + cfg.skin;
        if cfg.box_y < 3.0 * halo || cfg.box_x < 3.0 * halo {
            return Err(DemError::InvalidSetup(format!(
                "box {} x {} m is smaller than 3 neighbour cells of {} m",
                cfg.box_x, cfg.box_y, halo
            )));
        }
        // Slabs must be wider than two halos so a grain is a ghost of one face at most.
        let max_dom = ((cfg.box_x / (2.0 * halo)).floor() as usize).max(1);
        let n_dom = match &exchange {
            Some(x) => {
                if x.size() > max_dom {
                    return Err(DemError::InvalidSetup(format!(
                        "{} ranks need slabs of {} m, narrower than two neighbour cells of {} m: use at most {max_dom} ranks for this box",
                        x.size(),
                        cfg.box_x / x.size() as f64,
                        halo
                    )));
                }
                x.size()
            }
            None => cfg.threads.min(max_dom).max(1),
        };
        let geom = Geom {
            lx: cfg.box_x,
            ly: cfg.box_y,
            halo,
            skin: cfg.skin,
            n_dom,
        };
        let slabs = Slabs::even(cfg.box_x, n_dom, 2.0 * halo);
        let team = if exchange.is_some() {
            1
        } else {
            cfg.threads.min(n_dom).max(1)
        };
        let pool = if team > 1 {
            // Member k runs on the pool's thread k (`advance`): pinned to the k-th allowed CPU
            // when the team has them to itself (`team.rs`, "Affinity").
            let cpus = crate::team::pinning_plan(&crate::team::allowed_cpus(), team);
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(team)
                    .start_handler(move |k| {
                        if let Some(&cpu) = cpus.as_ref().and_then(|c| c.get(k)) {
                            crate::team::pin_current_thread(cpu);
                        }
                    })
                    .build()
                    .map_err(|e| DemError::InvalidSetup(format!("thread pool: {e}")))?,
            )
        } else {
            None
        };
        let mut domains: Vec<Domain> = (0..n_dom)
            .map(|k| {
                let (x0, x1) = slabs.range(k);
                Domain {
                    x0,
                    x1,
                    ..Default::default()
                }
            })
            .collect();
        for p in particles {
            let mut pos = p.pos;
            pos[0] = wrap(pos[0], geom.lx);
            pos[1] = wrap(pos[1], geom.ly);
            let d = &mut domains[slabs.owner_of(pos[0])];
            let (inv_m, inv_i) = match p.kind {
                Kind::Mobile => (1.0 / p.mass, 1.0 / (0.4 * p.mass * p.radius * p.radius)),
                _ => (0.0, 0.0),
            };
            d.push_owned(p.id, p.kind, p.radius, inv_m, inv_i, pos, p.vel, p.omega);
        }
        let dom_index: Vec<usize> = match &exchange {
            Some(x) => {
                let me = x.rank();
                domains = vec![std::mem::take(&mut domains[me])];
                vec![me]
            }
            None => (0..n_dom).collect(),
        };
        let mut eng = Engine {
            cfg,
            law,
            friction,
            geom,
            outboxes: (0..n_dom).map(|_| Outbox::default()).collect(),
            migrants: (0..n_dom)
                .map(|_| Mutex::new(vec![Vec::new(); n_dom]))
                .collect(),
            max_disp: (0..n_dom).map(|_| Default::default()).collect(),
            busy: (0..n_dom).map(|_| Default::default()).collect(),
            wall_partials: (0..n_dom).map(|_| Default::default()).collect(),
            rigid_heights: (0..n_dom).map(|_| Default::default()).collect(),
            any_error: AtomicBool::new(false),
            domains,
            pool,
            team,
            dom_index,
            exchange,
            remote_error: Mutex::new(None),
            state: StepState::new(rigid, slabs),
            n_particles: n,
        };
        eng.advance(Phase::Init)?;
        Ok(eng)
    }

    /// Advances one time step. On error the engine state is not meaningful any more.
    pub fn step(&mut self) -> Result<(), DemError> {
        self.advance(Phase::Steps(1))
    }

    /// Runs `n` steps (one parallel region for all of them).
    pub fn run(&mut self, n: u64) -> Result<(), DemError> {
        if n == 0 {
            return Ok(());
        }
        self.advance(Phase::Steps(n))
    }

    /// Sets the reference shear flow v_ref = `rate` (z − `z0`) x̂ (s⁻¹, m) of the rebuild test:
    /// lists are rebuilt when 2m + halo (1 − √(1 − |Γ|)) exceeds the skin, with m the largest
    /// displacement relative to the reference flow since the last rebuild, Γ = ∫ rate dt and
    /// halo = 2R_max + skin. This bound holds for any reference (a pair can only close by its
    /// non-affine motion and by the affine shear, which shortens a distance D by at most
    /// D (1 − √(1 − |Γ|)) ≈ D |Γ|/2), so correctness never depends on it; in a sheared layer
    /// it removes the wall speed from the test. `rate = 0` (the default) is the classic test
    /// m > skin/2.
    pub fn set_reference_shear(&mut self, rate: f64, z0: f64) -> Result<(), DemError> {
        for (name, v) in [("reference shear rate", rate), ("reference z0", z0)] {
            if !v.is_finite() {
                return Err(DemError::InvalidParameter {
                    name: "reference_shear",
                    value: v,
                    reason: format!("{name} must be finite"),
                });
            }
        }
        self.state.ref_rate = rate;
        self.state.ref_z0 = z0;
        Ok(())
    }

    /// Sums of the contact forces on the rigid and on the frozen grains over the steps since the
    /// last call (N), and the number of those steps.
    pub fn take_wall_force_sums(&mut self) -> ([f64; 3], [f64; 3], u64) {
        let st = &mut self.state;
        let out = (st.rigid_force_sum, st.frozen_force_sum, st.sum_steps);
        st.rigid_force_sum = [0.0; 3];
        st.frozen_force_sum = [0.0; 3];
        st.sum_steps = 0;
        out
    }

    /// Runs the team: one thread per group of slabs, the phases separated by spinning barriers.
    fn advance(&mut self, phase: Phase) -> Result<(), DemError> {
        self.any_error.store(false, Ordering::Relaxed);
        let team = self.team;
        let barrier = SpinBarrier::new(team);
        let mut groups: Vec<Vec<(usize, &mut Domain)>> = (0..team).map(|_| Vec::new()).collect();
        for (d, &k) in self.domains.iter_mut().zip(&self.dom_index) {
            groups[k % team].push((k, d));
        }
        let groups: Vec<Mutex<Vec<(usize, &mut Domain)>>> =
            groups.into_iter().map(Mutex::new).collect();
        let ctx = TeamCtx {
            cfg: &self.cfg,
            law: self.law,
            friction: &self.friction,
            geom: self.geom,
            outboxes: &self.outboxes,
            migrants: &self.migrants,
            max_disp: &self.max_disp,
            busy: &self.busy,
            wall_partials: &self.wall_partials,
            rigid_heights: &self.rigid_heights,
            any_error: &self.any_error,
            barrier: &barrier,
            exchange: self.exchange.as_deref(),
            remote_error: &self.remote_error,
        };
        let start = &self.state;
        let run_member = |t: usize| -> Option<StepState> {
            let mut mine = groups[t].lock().unwrap_or_else(|e| e.into_inner());
            let mut st = start.clone();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                ctx.member(&mut mine, &mut st, phase)
            }));
            match r {
                Ok(()) => Some(st),
                Err(payload) => {
                    barrier.abort();
                    std::panic::resume_unwind(payload)
                }
            }
        };
        let finished = match &self.pool {
            Some(p) => p.broadcast(|c| run_member(c.index())).swap_remove(0),
            None => run_member(0),
        };
        if let Some(st) = finished {
            self.state = st;
        }
        // Errors: report the one with the smallest particle id (deterministic).
        let mut err: Option<DemError> = None;
        for d in self.domains.iter_mut() {
            if let Some(e) = d.err.take() {
                let better = match (&err, &e) {
                    (None, _) => true,
                    (Some(a), b) => err_particle(b) < err_particle(a),
                };
                if better {
                    err = Some(e);
                }
            }
        }
        let remote = lock(&self.remote_error).take();
        match (err, remote) {
            // Every rank reports the failure of the lowest failing rank.
            (_, Some((rank, message)))
                if self.exchange.as_ref().is_some_and(|x| rank < x.rank()) =>
            {
                Err(DemError::OnOtherRank { rank, message })
            }
            (Some(e), _) => Err(e),
            (None, Some((rank, message))) => Err(DemError::OnOtherRank { rank, message }),
            (None, None) => Ok(()),
        }
    }

    /// The slab boundaries along x (m): slab k owns [bₖ, bₖ₊₁). They move at rebuilds to
    /// follow the pace of the team's members (`slabs.rs`); no result depends on them.
    pub fn slab_bounds(&self) -> Vec<f64> {
        self.state.slabs.bounds().to_vec()
    }

    /// Moves the slab boundaries to `bounds` (m; 0 = b₀ < … < bₙ = box length, one more than
    /// [`Engine::n_domains`], no slab narrower than two neighbour cells or a quarter of the
    /// even width); the grains change owner at the next step, which rebuilds the lists. No
    /// result depends on the boundaries (the tests use this to prove it); in a distributed run
    /// every rank must pass the same ones.
    pub fn set_slab_bounds(&mut self, bounds: &[f64]) -> Result<(), DemError> {
        self.state
            .slabs
            .set(bounds)
            .map_err(|(value, reason)| DemError::InvalidParameter {
                name: "slab_bounds",
                value,
                reason,
            })?;
        self.state.force_rebuild = true;
        Ok(())
    }

    /// Whether the slab boundaries follow the members' pace (on by default). Off, they stay
    /// where they are, or where [`Engine::set_slab_bounds`] puts them: a fixed decomposition,
    /// for tests and for timing one. No result depends on it; in a distributed run every rank
    /// must pass the same value.
    pub fn set_slab_balancing(&mut self, on: bool) {
        self.state.hold_bounds = !on;
    }

    /// Forces a neighbour rebuild (with migration and spatial sort) at the next step.
    pub fn request_rebuild(&mut self) {
        self.state.force_rebuild = true;
    }

    /// Number of neighbour rebuilds so far (the initial build counts as one).
    pub fn rebuild_count(&self) -> u64 {
        self.state.rebuilds
    }

    /// Runs `f` on every slab: the ones held here, or, in a distributed engine, copies of
    /// every rank's slab gathered from all ranks (collective; costs one all-gather of the owned
    /// grains and the pair lists, so the accessors built on it are for measurements, not for
    /// every step).
    fn with_view<R>(&self, f: impl FnOnce(&[Domain]) -> R) -> R {
        let Some(x) = &self.exchange else {
            return f(&self.domains);
        };
        let mut w = Writer::new();
        self.domains[0].encode_view(&mut w);
        let all: Vec<Domain> = x
            .all_gather(w.0)
            .iter()
            .map(|m| Domain::decode_view(&mut Reader::new(m)))
            .collect();
        f(&all)
    }

    /// Runs `f(k, n)` for k = 0..n on the engine's own threads (n = its team size; inline when
    /// it has one) and returns the results by k: for measurements between runs, which would
    /// otherwise leave the team's other threads idle. Callers must combine the parts in an
    /// order-independent way (counts, fixed-point sums) or by k to stay deterministic.
    pub fn on_team<R: Send>(&self, f: impl Fn(usize, usize) -> R + Sync) -> Vec<R> {
        match &self.pool {
            Some(p) => p.broadcast(|c| f(c.index(), c.num_threads())),
            None => vec![f(0, 1)],
        }
    }

    /// Number of subdomains (slabs) actually used.
    pub fn n_domains(&self) -> usize {
        self.geom.n_dom
    }

    /// Number of grains owned by each subdomain.
    pub fn domain_sizes(&self) -> Vec<usize> {
        self.with_view(|ds| ds.iter().map(|d| d.n_owned).collect())
    }

    /// Index of the subdomain owning grain `id`.
    pub fn owner_domain(&self, id: u32) -> Option<usize> {
        self.with_view(|ds| ds.iter().position(|d| d.id[..d.n_owned].contains(&id)))
    }

    /// Steps done.
    pub fn step_count(&self) -> u64 {
        self.state.step
    }

    /// Time step (s).
    pub fn dt(&self) -> f64 {
        self.cfg.dt
    }

    /// Configuration.
    pub fn config(&self) -> &EngineConfig {
        &self.cfg
    }

    /// The derived contact constants (E*, G*, calibrated damping).
    pub fn contact_law(&self) -> &ContactLaw {
        &self.law
    }

    /// The rigid body, if any.
    pub fn rigid(&self) -> Option<&RigidBody> {
        self.state.rigid.as_ref()
    }

    /// The rigid body, to change its prescribed velocity or external force between steps.
    pub fn rigid_mut(&mut self) -> Option<&mut RigidBody> {
        self.state.rigid.as_mut()
    }

    /// Total contact force on the rigid grains at the last step (N), summed exactly (`wall_sum.rs`).
    pub fn rigid_contact_force(&self) -> [f64; 3] {
        self.state.rigid_force
    }

    /// Total contact force on the frozen grains at the last step (N), summed exactly (`wall_sum.rs`).
    pub fn frozen_contact_force(&self) -> [f64; 3] {
        self.state.frozen_force
    }

    /// Number of grains.
    pub fn n_particles(&self) -> usize {
        self.n_particles
    }

    /// All grains, ordered by id, with positions wrapped into the box at the last rebuild.
    pub fn particles(&self) -> Vec<Particle> {
        self.with_view(|ds| {
            let mut out: Vec<Option<Particle>> = vec![None; self.n_particles];
            for d in ds {
                for i in 0..d.n_owned {
                    let mass = if d.inv_m[i] > 0.0 {
                        1.0 / d.inv_m[i]
                    } else {
                        f64::INFINITY
                    };
                    out[d.id[i] as usize] = Some(Particle {
                        id: d.id[i],
                        radius: d.rad[i],
                        mass,
                        pos: d.pos[i],
                        vel: d.vel[i],
                        omega: d.omg[i],
                        kind: d.kind[i],
                    });
                }
            }
            out.into_iter().flatten().collect()
        })
    }

    /// Fills id-indexed position and velocity arrays (resized to the number of grains).
    pub fn snapshot(&self, pos: &mut Vec<[f64; 3]>, vel: &mut Vec<[f64; 3]>) {
        self.with_view(|ds| {
            pos.resize(self.n_particles, [0.0; 3]);
            vel.resize(self.n_particles, [0.0; 3]);
            for d in ds {
                for i in 0..d.n_owned {
                    pos[d.id[i] as usize] = d.pos[i];
                    vel[d.id[i] as usize] = d.vel[i];
                }
            }
        })
    }

    /// Force (N) and torque (N m) on grain `id` at the last step.
    pub fn force_torque(&self, id: u32) -> Option<([f64; 3], [f64; 3])> {
        self.with_view(|ds| {
            for d in ds {
                if let Some(i) = d.id[..d.n_owned].iter().position(|&x| x == id) {
                    return Some((d.ft[i].force(), d.ft[i].torque()));
                }
            }
            None
        })
    }

    /// Tangential spring ξ (m) of the pair (`a`, `b`) in canonical orientation (from the lower
    /// to the higher id), as held by the subdomain owning the lower-id grain; `None` when the
    /// pair is not in that subdomain's list.
    pub fn pair_spring(&self, a: u32, b: u32) -> Option<[f64; 3]> {
        self.with_view(|ds| {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            for d in ds {
                if !d.id[..d.n_owned].contains(&lo) {
                    continue;
                }
                for (p, ab) in d.pair_ab.iter().enumerate() {
                    if d.id[ab[0] as usize] == lo && d.id[ab[1] as usize] == hi {
                        return Some(d.pair_xi.get(p));
                    }
                }
            }
            None
        })
    }

    /// Visits every touching pair of the last step once (in the subdomain owning its lower-id
    /// grain; per-contact values are recorded on the last step of each `run`). The visit
    /// order depends on the decomposition: accumulate order-independent quantities (counts,
    /// integer histograms, fixed-point sums) to keep measurements deterministic.
    pub fn for_each_contact(&self, mut f: impl FnMut(&ContactView)) {
        self.with_view(|ds| {
            for d in ds {
                for (p, ab) in d.pair_ab.iter().enumerate() {
                    if !d.pair_touch.get(p) {
                        continue;
                    }
                    let a = ab[0] as usize;
                    let owned_a = a < d.n_owned || d.image_of[a - d.n_owned] != NONE;
                    if !owned_a {
                        continue;
                    }
                    let aux = d.pair_aux[p];
                    f(&ContactView {
                        id_a: d.id[a],
                        id_b: d.id[ab[1] as usize],
                        kinds: [d.kind[a], d.kind[ab[1] as usize]],
                        mu_p: aux.mu_p,
                        sliding_speed: aux.sliding_speed,
                        normal_force: aux.normal_force,
                        overlap: aux.overlap,
                    });
                }
            }
        })
    }

    /// Applies `f(id, pos, vel, omega)` to every mobile grain (e.g. to impose an initial
    /// velocity profile). Changing positions by more than skin/2 requires
    /// [`Engine::request_rebuild`]. Ghost copies are refreshed at the next step.
    pub fn for_each_mobile_mut(
        &mut self,
        mut f: impl FnMut(u32, &[f64; 3], &mut [f64; 3], &mut [f64; 3]),
    ) {
        for d in self.domains.iter_mut() {
            for i in 0..d.n_owned {
                if d.kind[i] == Kind::Mobile {
                    let p = d.pos[i];
                    let (v, w) = (&mut d.vel[i], &mut d.omg[i]);
                    f(d.id[i], &p, v, w);
                }
            }
        }
    }

    /// Translational plus rotational kinetic energy of the mobile grains (J), summed in id order.
    pub fn kinetic_energy(&self) -> f64 {
        self.with_view(|ds| {
            let mut e = vec![0.0; self.n_particles];
            for d in ds {
                for i in 0..d.n_owned {
                    if d.kind[i] == Kind::Mobile {
                        let v = d.vel[i];
                        let w = d.omg[i];
                        e[d.id[i] as usize] =
                            0.5 * (dot(v, v) / d.inv_m[i] + dot(w, w) / d.inv_i[i]);
                    }
                }
            }
            e.iter().sum()
        })
    }

    /// Elastic Hertz energy stored in the contacts (J): Σ (8/15) E* √R* δ^{5/2}.
    pub fn elastic_energy(&self) -> f64 {
        self.with_view(|ds| {
            let mut s = 0.0;
            let e_star = self.law.e_star;
            for d in ds {
                for (p, ab) in d.pair_ab.iter().enumerate() {
                    let a = ab[0] as usize;
                    let owned_a = a < d.n_owned || d.image_of[a - d.n_owned] != NONE;
                    if !d.pair_touch.get(p) || !owned_a {
                        continue;
                    }
                    let (ra, rb) = (d.rad[a], d.rad[ab[1] as usize]);
                    let r_star = ra * rb / (ra + rb);
                    s += 8.0 / 15.0 * e_star * r_star.sqrt() * d.pair_aux[p].overlap.powf(2.5);
                }
            }
            s
        })
    }
}

/// What every member of the team shares during a run.
struct TeamCtx<'a, F: ContactFriction> {
    cfg: &'a EngineConfig,
    law: ContactLaw,
    friction: &'a F,
    geom: Geom,
    outboxes: &'a [Outbox],
    migrants: &'a [Mutex<Vec<Vec<Migrant>>>],
    max_disp: &'a [[AtomicU64; 2]],
    busy: &'a [[AtomicU64; 2]],
    wall_partials: &'a [[WallSlot; 2]],
    rigid_heights: &'a [[AtomicU64; 2]],
    any_error: &'a AtomicBool,
    barrier: &'a SpinBarrier,
    exchange: Option<&'a dyn Exchange>,
    remote_error: &'a Mutex<Option<(usize, String)>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A poisoned lock means a member panicked; the panic is re-raised by `advance`.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// One slab's send lists: written by its member before a barrier, read by every member after
/// it. A read-write lock, not a mutex: all members unpack right after the same barrier, and
/// with a mutex they queued on the same outboxes in the same order — the loser slept in the
/// kernel (tens of µs under a hypervisor), arrived last at the next barrier and so lost again,
/// a 15% imbalance of a 2-thread step that lasted whole runs (`docs/dem.md`, "Performance").
/// Each lock in its own cache lines, so that taking one does not evict its neighbour's.
///
/// The per-step states are kept apart from the lists, by the parity of the step they belong
/// to: a member packs the next step's states at the end of a step, while a slower member may
/// still be reading this step's (each is read after the barrier that ends the step before it,
/// and overwritten only after the barrier that ends the step after it).
#[derive(Default)]
struct Outbox {
    /// The send lists, rewritten at rebuilds.
    lists: Padded<RwLock<Vec<SendList>>>,
    /// Per list, the states of its mobile grains that are sent, for the steps of parity 0 and
    /// 1: all of them (the first `n_states` of its grains) for the step after a rebuild, else
    /// only those its destination wants.
    states: [Padded<RwLock<Vec<Vec<GhostState>>>>; 2],
    /// Written by this slab as a receiver, at each rebuild (indexed by source slab): the
    /// positions, in the source's list for this slab, of the mobile ghosts that this slab's
    /// pairs read, increasing. The others (about 40% on the shear cell: ghosts within a halo
    /// of the face along x, but farther than a cut-off from every grain of this slab) are not
    /// sent every step.
    wants: Padded<RwLock<Vec<Vec<u32>>>>,
}

/// A value in cache lines of its own.
#[derive(Default)]
#[repr(align(128))]
struct Padded<T>(T);

/// One slab's wall-force partial sums ([rigid, frozen] as 2 × 6 integer words): written by its
/// member after the forces, read by every member after the barrier. Own cache lines, as
/// [`Outbox`].
#[derive(Default)]
#[repr(align(128))]
struct WallSlot([AtomicU64; 12]);

impl WallSlot {
    fn store(&self, sums: [WallSum; 2]) {
        let [rigid, frozen] = sums.map(WallSum::to_words);
        self.set_words(std::array::from_fn(|k| {
            if k < 6 {
                rigid[k]
            } else {
                frozen[k - 6]
            }
        }));
    }
    fn set_words(&self, words: [u64; 12]) {
        for (slot, w) in self.0.iter().zip(words) {
            slot.store(w, Ordering::Relaxed);
        }
    }
    fn words(&self) -> [u64; 12] {
        std::array::from_fn(|k| self.0[k].load(Ordering::Relaxed))
    }
    fn load(&self) -> [WallSum; 2] {
        let w = self.words();
        [0, 6].map(|o| WallSum::from_words(std::array::from_fn(|k| w[o + k])))
    }
}

impl Outbox {
    fn read(&self) -> std::sync::RwLockReadGuard<'_, Vec<SendList>> {
        read_lock(&self.lists.0)
    }
    fn write(&self) -> std::sync::RwLockWriteGuard<'_, Vec<SendList>> {
        write_lock(&self.lists.0)
    }
    fn read_states(&self, parity: usize) -> std::sync::RwLockReadGuard<'_, Vec<Vec<GhostState>>> {
        read_lock(&self.states[parity].0)
    }
    fn write_states(&self, parity: usize) -> std::sync::RwLockWriteGuard<'_, Vec<Vec<GhostState>>> {
        write_lock(&self.states[parity].0)
    }
    fn read_wants(&self) -> std::sync::RwLockReadGuard<'_, Vec<Vec<u32>>> {
        read_lock(&self.wants.0)
    }
    fn write_wants(&self) -> std::sync::RwLockWriteGuard<'_, Vec<Vec<u32>>> {
        write_lock(&self.wants.0)
    }
}

fn read_lock<T>(l: &RwLock<T>) -> std::sync::RwLockReadGuard<'_, T> {
    // Poisoned: a member panicked; the panic is re-raised by `advance`.
    l.read().unwrap_or_else(|e| e.into_inner())
}

fn write_lock<T>(l: &RwLock<T>) -> std::sync::RwLockWriteGuard<'_, T> {
    l.write().unwrap_or_else(|e| e.into_inner())
}

/// The slot of the quantities that belong to `step`: the step's parity (see [`Outbox`]).
fn parity(step: u64) -> usize {
    (step % 2) as usize
}

impl<F: ContactFriction> TeamCtx<'_, F> {
    /// One member's part of a run: its slabs through every phase, in lockstep with the others.
    /// Returns early (with the barrier aborted or an error flagged) when the run must stop.
    ///
    /// A step meets the other members once, at its end (`sync_step`): by then each slab has
    /// computed its forces, kicked its mobile grains and, unless the run ends, drifted them for
    /// the next step and packed their ghost states and displacement maximum. After the meeting
    /// every member adds up the wall forces, kicks its copy of the rigid body, drifts its rigid
    /// grains, bounds their displacement from the body's (`StepState::rigid_disp2`) and so
    /// knows, like every other member, whether the next step rebuilds. Only the run's first
    /// step meets once more, after the drift of all the grains (`sync_states`).
    fn member(&self, mine: &mut [(usize, &mut Domain)], st: &mut StepState, phase: Phase) {
        let dt = self.cfg.dt;
        // Each member steps exactly one slab (threads: team = slabs; ranks: one slab each),
        // so a member's pace is its slab's.
        debug_assert_eq!(mine.len(), 1);
        let mut pace = Pace::start();
        let n_steps = match phase {
            Phase::Init => {
                if !self.rebuild(mine, st, &mut pace) {
                    return;
                }
                self.forces(mine, st, &pace, false, false, true, None);
                if self.sync_step(mine, st, &mut pace, false)
                    && !self.any_error.load(Ordering::Acquire)
                {
                    self.wall_sums(st);
                }
                return;
            }
            Phase::Steps(n) => n,
        };
        let rv = open_step(st, dt);
        let par = parity(st.step);
        for (k, d) in mine.iter_mut() {
            let m = d.drift(dt, rv, st.ref_strain, st.ref_z0);
            d.pack(*k, self.outboxes, par, st.states_full());
            self.max_disp[*k][par].store(m.to_bits(), Ordering::Relaxed);
            self.busy[*k][par].store(pace.busy_ns().to_bits(), Ordering::Relaxed);
        }
        if !self.sync_states(mine, st, &mut pace) {
            return;
        }
        for s in 0..n_steps {
            let par = parity(st.step);
            let m2 = self
                .max_disp
                .iter()
                .map(|b| f64::from_bits(b[par].load(Ordering::Relaxed)))
                .fold(st.rigid_disp2(&self.geom), f64::max);
            let rebuild = st.force_rebuild || self.geom.must_rebuild(m2, st.ref_strain);
            if !rebuild {
                // A running maximum: a pair passed over now has not touched since the rebuild
                // (its flag and spring are still the rebuild's), which a bound that fell back
                // could not promise.
                st.approach_bound = st
                    .approach_bound
                    .max(self.geom.approach_bound(m2, st.ref_strain));
            }
            if rebuild {
                st.force_rebuild = false;
                if !self.rebuild(mine, st, &mut pace) {
                    return;
                }
            }
            // Per-contact measurements are kept for the last step of the run only; the steps
            // before it drift their mobile grains for the next step in `finish`.
            let last = s + 1 == n_steps;
            let drift_next = (!last).then_some((st.ref_strain + st.ref_rate * dt, st.ref_z0));
            self.forces(mine, st, &pace, !rebuild, true, last, drift_next);
            if !self.sync_step(mine, st, &mut pace, !last) || self.any_error.load(Ordering::Acquire)
            {
                return;
            }
            self.wall_sums(st);
            half_kick(&mut st.rigid, st.rigid_force, dt);
            let s = &mut st.rigid_force_sum;
            *s = [
                s[0] + st.rigid_force[0],
                s[1] + st.rigid_force[1],
                s[2] + st.rigid_force[2],
            ];
            let s = &mut st.frozen_force_sum;
            *s = [
                s[0] + st.frozen_force[0],
                s[1] + st.frozen_force[1],
                s[2] + st.frozen_force[2],
            ];
            st.sum_steps += 1;
            if !last {
                let rv = open_step(st, dt);
                for (_, d) in mine.iter_mut() {
                    d.drift_walls(dt, rv);
                }
            }
        }
    }

    /// Neighbour rebuild: saves the history per grain, wraps positions, migrates grains between
    /// slabs with their history, sorts each slab spatially, exchanges ghosts and rebuilds the
    /// pair lists, restoring each pair's spring from the id-keyed history. Returns `false` when
    /// the team was aborted.
    fn rebuild(
        &self,
        mine: &mut [(usize, &mut Domain)],
        st: &mut StepState,
        pace: &mut Pace,
    ) -> bool {
        st.rebuilds += 1;
        st.ref_strain = 0.0;
        st.ref_steps = 0;
        st.rigid_shift = [0.0; 3];
        st.rigid_travel = 0.0;
        st.approach_bound = 0.0;
        // Every member reads the same busy times (published before the meeting that led
        // here), so every member moves the boundaries the same way.
        let par = parity(st.step);
        let busy: Vec<f64> = self
            .busy
            .iter()
            .map(|b| f64::from_bits(b[par].load(Ordering::Relaxed)))
            .collect();
        if !st.hold_bounds {
            st.slabs.rebalance(&busy);
        }
        pace.restart();
        let geom = &self.geom;
        for (k, d) in mine.iter_mut() {
            (d.x0, d.x1) = st.slabs.range(*k);
            d.save_history();
            let mut out = lock(&self.migrants[*k]);
            d.emigrate(*k, geom, &st.slabs, &mut out);
        }
        if !self.sync_migrants(mine, pace) {
            return false;
        }
        for (k, d) in mine.iter_mut() {
            // Sources in slab order: the arrival order does not depend on the team size.
            for src in self.migrants {
                let inc = std::mem::take(&mut lock(src)[*k]);
                d.immigrate(inc);
            }
            d.sort_history();
            d.spatial_sort(geom);
            d.select_ghosts(*k, geom, &st.slabs, &self.outboxes[*k]);
            for (slot, z) in self.rigid_heights[*k].iter().zip(d.rigid_z) {
                slot.store(z.to_bits(), Ordering::Relaxed);
            }
        }
        if !self.sync_ghosts(mine, pace) {
            return false;
        }
        st.rigid_z =
            self.rigid_heights
                .iter()
                .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], slot| {
                    let [a, b] = [0, 1].map(|e| f64::from_bits(slot[e].load(Ordering::Relaxed)));
                    [lo.min(a), hi.max(b)]
                });
        for (k, d) in mine.iter_mut() {
            d.receive_ghosts(*k, self.outboxes);
            d.build_pairs(geom);
            d.choose_wanted(self.outboxes.len());
            self.outboxes[*k].write_wants().clone_from(&d.wants);
        }
        true
    }

    /// Ghost states (unless the rebuild just sent them), pair forces, body forces and the
    /// second half kick; publishes the wall grains' forces by id and, when the run goes on,
    /// the next step's ghost states and displacement maximum (see `member`).
    #[allow(clippy::too_many_arguments)]
    fn forces(
        &self,
        mine: &mut [(usize, &mut Domain)],
        st: &StepState,
        pace: &Pace,
        unpack: bool,
        kick: bool,
        record: bool,
        drift_next: Option<(f64, f64)>,
    ) {
        let rv = st.rigid.map(|r| r.velocity).unwrap_or([0.0; 3]);
        let c = self.cfg;
        let par = parity(st.step);
        for (k, d) in mine.iter_mut() {
            if unpack {
                d.unpack(*k, self.outboxes, par, st.states_full(), c.dt, rv);
            }
            d.pair_forces(
                &self.law,
                self.friction,
                &self.geom,
                c.dt,
                c.max_overlap,
                st.step,
                record,
                if st.pass_over_apart {
                    st.approach_bound
                } else {
                    f64::INFINITY
                },
            );
            let (walls, m_mobile) = d.finish(FinishStep {
                gravity: c.gravity,
                drag: c.drag,
                dt: c.dt,
                kick,
                step: st.step,
                rigid_v: rv,
                drift_next,
            });
            self.wall_partials[*k][par].store(walls);
            if let Some((ref_strain, z0)) = drift_next {
                let next = 1 - par;
                let m = max_plain(m_mobile, d.frozen_disp2(ref_strain, z0));
                // Right after a rebuild the receivers' new wants are not known yet.
                d.pack(*k, self.outboxes, next, st.ref_steps == 0);
                self.max_disp[*k][next].store(m.to_bits(), Ordering::Relaxed);
                self.busy[*k][next].store(pace.busy_ns().to_bits(), Ordering::Relaxed);
            }
            if d.err.is_some() {
                self.any_error.store(true, Ordering::Release);
            }
        }
    }

    /// After the drift of a run's first step: the ghost states and the displacement maxima of
    /// every slab are visible to every member (a barrier; across ranks, an all-to-all).
    fn sync_states(&self, mine: &[(usize, &mut Domain)], st: &StepState, pace: &mut Pace) -> bool {
        let Some(x) = self.exchange else {
            return pace.waiting(|| self.barrier.wait());
        };
        let me = mine[0].0;
        let par = parity(st.step);
        let max_disp = f64::from_bits(self.max_disp[me][par].load(Ordering::Relaxed));
        let busy = f64::from_bits(self.busy[me][par].load(Ordering::Relaxed));
        let states = self.outboxes[me].read_states(par);
        let out = self.per_destination(x, me, |w, _, sl| match sl {
            None => {
                w.f64(max_disp);
                w.f64(busy);
            }
            Some((_, li)) => write_states(w, &states[li]),
        });
        drop(states);
        for (src, m) in pace.waiting(|| x.all_to_all(out)).iter().enumerate() {
            if src == me {
                continue;
            }
            let mut rd = Reader::new(m);
            self.max_disp[src][par].store(rd.f64().to_bits(), Ordering::Relaxed);
            self.busy[src][par].store(rd.f64().to_bits(), Ordering::Relaxed);
            self.receive_states(src, par, &mut rd);
        }
        true
    }

    /// Reads the states that `src` sent this rank into its outbox copy here, which holds only
    /// the lists for this rank (`sync_ghosts`).
    fn receive_states(&self, src: usize, par: usize, rd: &mut Reader) {
        let ob = &self.outboxes[src];
        let n_lists = ob.read().len();
        let mut states = ob.write_states(par);
        states.resize_with(n_lists, Vec::new);
        for list in states.iter_mut() {
            let n = rd.u32() as usize;
            list.clear();
            list.extend((0..n).map(|_| read_state(rd)));
        }
    }

    /// One message per destination rank from this rank's outbox: `f(w, r, list)` is called
    /// once with `None` (the message header) and then with every send list for that
    /// destination `r`, with its index in the outbox.
    fn per_destination(
        &self,
        x: &dyn Exchange,
        me: usize,
        f: impl Fn(&mut Writer, usize, Option<(&SendList, usize)>),
    ) -> Vec<Vec<u8>> {
        let ob = self.outboxes[me].read();
        (0..x.size())
            .map(|r| {
                let mut w = Writer::new();
                f(&mut w, r, None);
                for (li, sl) in ob.iter().enumerate().filter(|(_, s)| s.dest == r) {
                    f(&mut w, r, Some((sl, li)));
                }
                w.0
            })
            .collect()
    }

    /// After emigration: every slab's migrants reach their new owner.
    fn sync_migrants(&self, mine: &[(usize, &mut Domain)], pace: &mut Pace) -> bool {
        let Some(x) = self.exchange else {
            return pace.waiting(|| self.barrier.wait());
        };
        let me = mine[0].0;
        let out: Vec<Vec<u8>> = {
            let mut mig = lock(&self.migrants[me]);
            mig.iter_mut()
                .map(|list| {
                    let mut w = Writer::new();
                    for m in list.drain(..) {
                        write_migrant(&mut w, &m);
                    }
                    w.0
                })
                .collect()
        };
        for (src, m) in pace.waiting(|| x.all_to_all(out)).iter().enumerate() {
            let mut rd = Reader::new(m);
            let mut list = Vec::new();
            while !rd.done() {
                list.push(read_migrant(&mut rd));
            }
            lock(&self.migrants[src])[me] = list;
        }
        true
    }

    /// After ghost selection: every slab's ghost records, and the heights of its rigid
    /// grains, reach the slabs that need them.
    fn sync_ghosts(&self, mine: &[(usize, &mut Domain)], pace: &mut Pace) -> bool {
        let Some(x) = self.exchange else {
            return pace.waiting(|| self.barrier.wait());
        };
        let me = mine[0].0;
        let heights = self.rigid_heights[me]
            .each_ref()
            .map(|z| z.load(Ordering::Relaxed));
        let out = self.per_destination(x, me, |w, _, sl| match sl {
            None => heights.iter().for_each(|&z| w.u64(z)),
            Some((sl, _)) => sl.records.iter().for_each(|rec| write_record(w, rec)),
        });
        for (src, m) in pace.waiting(|| x.all_to_all(out)).iter().enumerate() {
            if src == me {
                continue;
            }
            let mut rd = Reader::new(m);
            for slot in &self.rigid_heights[src] {
                slot.store(rd.u64(), Ordering::Relaxed);
            }
            let mut sl = SendList {
                dest: me,
                ..SendList::default()
            };
            while !rd.done() {
                let rec = read_record(&mut rd);
                // Per-step states for the mobile grains only, listed first (`select_ghosts`).
                if rec.kind == Kind::Mobile.to_u8() {
                    sl.n_states += 1;
                }
                sl.records.push(rec);
            }
            *self.outboxes[src].write() = vec![sl];
        }
        true
    }

    /// At the end of a step: every member sees every slab's wall-grain forces and whether any
    /// slab failed, and, when `next` (the run goes on), the next step's ghost states and
    /// displacement maxima (a barrier; across ranks, one all-to-all).
    fn sync_step(
        &self,
        mine: &[(usize, &mut Domain)],
        st: &StepState,
        pace: &mut Pace,
        next: bool,
    ) -> bool {
        let Some(x) = self.exchange else {
            return pace.waiting(|| self.barrier.wait());
        };
        let (me, d) = (mine[0].0, &mine[0].1);
        let (par, nx) = (parity(st.step), 1 - parity(st.step));
        let error = d.err.as_ref().map(|e| e.to_string());
        let words = self.wall_partials[me][par].words();
        let max_disp = f64::from_bits(self.max_disp[me][nx].load(Ordering::Relaxed));
        let busy = f64::from_bits(self.busy[me][nx].load(Ordering::Relaxed));
        let states = self.outboxes[me].read_states(nx);
        // After a rebuild this slab's wants go to the slabs it wants from (see `Outbox`).
        let rebuilt = st.ref_steps == 0;
        let wants = self.outboxes[me].read_wants();
        let out = self.per_destination(x, me, |w, r, sl| match sl {
            None => {
                match &error {
                    Some(e) => {
                        w.u8(1);
                        w.bytes(e.as_bytes());
                    }
                    None => w.u8(0),
                }
                words.iter().for_each(|&word| w.u64(word));
                if rebuilt {
                    let list = wants.get(r).map_or(&[][..], |l| &l[..]);
                    w.u32(list.len() as u32);
                    list.iter().for_each(|&p| w.u32(p));
                }
                if next {
                    w.f64(max_disp);
                    w.f64(busy);
                }
            }
            Some((_, li)) if next => write_states(w, &states[li]),
            Some(_) => {}
        });
        drop(wants);
        drop(states);
        for (src, m) in pace.waiting(|| x.all_to_all(out)).iter().enumerate() {
            let mut rd = Reader::new(m);
            if rd.u8() == 1 {
                let msg = String::from_utf8_lossy(rd.bytes()).into_owned();
                self.any_error.store(true, Ordering::Release);
                let mut re = lock(self.remote_error);
                if src != me && re.as_ref().is_none_or(|(r, _)| src < *r) {
                    *re = Some((src, msg));
                }
            }
            let words: [u64; 12] = std::array::from_fn(|_| rd.u64());
            if src == me {
                continue;
            }
            self.wall_partials[src][par].set_words(words);
            if rebuilt {
                let n = rd.u32() as usize;
                let list: Vec<u32> = (0..n).map(|_| rd.u32()).collect();
                let mut wants = self.outboxes[src].write_wants();
                wants.resize_with(x.size(), Vec::new);
                wants[me] = list;
            }
            if next {
                self.max_disp[src][nx].store(rd.f64().to_bits(), Ordering::Relaxed);
                self.busy[src][nx].store(rd.f64().to_bits(), Ordering::Relaxed);
                self.receive_states(src, nx, &mut rd);
            }
        }
        true
    }

    /// Total contact forces on the rigid and on the frozen grains of the step: the slabs'
    /// exact partial sums added up, which gives the same bits wherever the slab boundaries
    /// are.
    fn wall_sums(&self, st: &mut StepState) {
        let par = parity(st.step);
        let mut total = [WallSum::default(); 2];
        for slot in self.wall_partials {
            let part = slot[par].load();
            total[0].merge(&part[0]);
            total[1].merge(&part[1]);
        }
        st.rigid_force = total[0].total();
        st.frozen_force = total[1].total();
    }
}

/// Opens a step: the rigid body's first half kick (with the force of the step before; returns
/// its velocity) and the step's clocks, the body's displacement since the rebuild among them.
fn open_step(st: &mut StepState, dt: f64) -> [f64; 3] {
    let rv = half_kick(&mut st.rigid, st.rigid_force, dt);
    st.advance_clocks(rv, dt);
    rv
}

impl StepState {
    /// The state before the first step: at rest, no rebuild yet, the reference shear off.
    fn new(rigid: Option<RigidBody>, slabs: Slabs) -> Self {
        StepState {
            rigid,
            rigid_force: [0.0; 3],
            frozen_force: [0.0; 3],
            rigid_force_sum: [0.0; 3],
            frozen_force_sum: [0.0; 3],
            sum_steps: 0,
            step: 0,
            rebuilds: 0,
            force_rebuild: false,
            ref_rate: 0.0,
            ref_z0: 0.0,
            ref_strain: 0.0,
            ref_steps: 0,
            rigid_shift: [0.0; 3],
            rigid_travel: 0.0,
            rigid_z: [f64::INFINITY, f64::NEG_INFINITY],
            approach_bound: 0.0,
            pass_over_apart: true,
            slabs,
            hold_bounds: false,
        }
    }

    /// Advances the step's clocks: the step count, the reference shear's strain, the steps
    /// since the rebuild, and the rigid body's displacement since the rebuild by dt v with its
    /// velocity `rigid_v` (m s⁻¹) for this step, which `rigid_disp2` bounds from.
    fn advance_clocks(&mut self, rigid_v: [f64; 3], dt: f64) {
        self.step += 1;
        self.ref_strain += self.ref_rate * dt;
        self.ref_steps += 1;
        for (ax, &v) in rigid_v.iter().enumerate() {
            // The same product as each rigid grain's drift (`rigid_drift`).
            let a = dt * v;
            self.rigid_shift[ax] += a;
            self.rigid_travel += a.abs();
        }
    }

    /// Whether the ghost states of this step hold every mobile grain of the lists or only the
    /// wanted ones (see [`Outbox`]): all of them for the first step after a rebuild, since
    /// they are packed at the end of the rebuild's step (or at the start of a run), before
    /// the receivers' new wants could be read. The sender packs for the next step with
    /// `ref_steps == 0` and the receiver unpacks with `ref_steps == 1`: the same step.
    fn states_full(&self) -> bool {
        self.ref_steps == 1
    }

    /// A bound on the largest squared displacement of the rigid grains since the last rebuild,
    /// relative to the reference shear flow (as `displacement2`), computed alike by every
    /// member from what every member knows: no slab has to publish its rigid grains' maximum
    /// before the next step's rebuild test, so the step needs one meeting, not two.
    ///
    /// Every rigid grain moved by the same drifts dt v as the body, so its displacement is the
    /// body's `rigid_shift` D up to the rounding of its own sums: each of its k drifts since
    /// the rebuild rounds a coordinate, of magnitude at most Q + travel, by at most half an
    /// ulp, and so does the sum D, whence a distance within
    /// ε = √3 (k + 1) 2⁻⁵² (Q + 2 travel) of D − Γ (z − z0) x̂ for a grain at height z at the
    /// rebuild (Q bounds the coordinates then: x in [0, lx), y in [0, ly), z in the rigid
    /// grains' range). That distance is convex in z, largest at the lowest or the highest rigid
    /// grain.
    fn rigid_disp2(&self, geom: &Geom) -> f64 {
        let [lo, hi] = self.rigid_z;
        if lo > hi {
            return 0.0;
        }
        let d = self.rigid_shift;
        let q = geom.lx.max(geom.ly).max(lo.abs()).max(hi.abs());
        let eps = 3f64.sqrt()
            * (self.ref_steps + 1) as f64
            * f64::EPSILON
            * (q + 2.0 * self.rigid_travel);
        [lo, hi]
            .map(|z| {
                let dx = d[0] - self.ref_strain * (z - self.ref_z0);
                let r = (dx * dx + d[1] * d[1] + d[2] * d[2]).sqrt() + eps;
                r * r
            })
            .into_iter()
            .fold(0.0, f64::max)
    }
}

/// Half kick of the rigid body along its free axes; returns its velocity.
fn half_kick(rigid: &mut Option<RigidBody>, force: [f64; 3], dt: f64) -> [f64; 3] {
    match rigid.as_mut() {
        Some(rb) => {
            for ax in 0..3 {
                if rb.free[ax] {
                    rb.velocity[ax] += 0.5 * dt * (force[ax] + rb.external_force[ax]) / rb.mass;
                }
            }
            clamp_speed(rb);
            rb.velocity
        }
        None => [0.0; 3],
    }
}

fn write_state(w: &mut Writer, st: &GhostState) {
    w.v3(st.pos);
    w.v3(st.vel);
    w.v3(st.omega);
}

fn read_state(r: &mut Reader) -> GhostState {
    GhostState {
        pos: r.v3(),
        vel: r.v3(),
        omega: r.v3(),
    }
}

/// A list's states, prefixed by their number.
fn write_states(w: &mut Writer, states: &[GhostState]) {
    w.u32(states.len() as u32);
    for st in states {
        write_state(w, st);
    }
}

fn write_record(w: &mut Writer, g: &GhostRecord) {
    w.u32(g.id);
    w.u8(g.kind);
    w.f64(g.radius);
    w.f64(g.inv_mass);
    w.f64(g.inv_inertia);
    w.f64(g.bin_x);
    w.u32(g.src_index);
    write_state(w, &g.state);
}

fn read_record(r: &mut Reader) -> GhostRecord {
    GhostRecord {
        id: r.u32(),
        kind: r.u8(),
        radius: r.f64(),
        inv_mass: r.f64(),
        inv_inertia: r.f64(),
        bin_x: r.f64(),
        src_index: r.u32(),
        state: read_state(r),
    }
}

fn write_migrant(w: &mut Writer, m: &Migrant) {
    w.u32(m.id);
    w.u8(m.kind);
    w.f64(m.radius);
    w.f64(m.inv_mass);
    w.f64(m.inv_inertia);
    w.v3(m.pos);
    w.v3(m.vel);
    w.v3(m.omega);
    w.u32(m.history.len() as u32);
    for h in &m.history {
        w.u32(h.owner);
        w.u32(h.partner);
        w.v3(h.xi);
    }
}

fn read_migrant(r: &mut Reader) -> Migrant {
    let mut m = Migrant {
        id: r.u32(),
        kind: r.u8(),
        radius: r.f64(),
        inv_mass: r.f64(),
        inv_inertia: r.f64(),
        pos: r.v3(),
        vel: r.v3(),
        omega: r.v3(),
        history: Vec::new(),
    };
    let n = r.u32();
    for _ in 0..n {
        m.history.push(HistoryEntry {
            owner: r.u32(),
            partner: r.u32(),
            xi: r.v3(),
        });
    }
    m
}

fn clamp_speed(rb: &mut RigidBody) {
    if let Some(vmax) = rb.max_speed {
        for ax in 0..3 {
            if rb.free[ax] {
                rb.velocity[ax] = rb.velocity[ax].clamp(-vmax, vmax);
            }
        }
    }
}

fn err_particle(e: &DemError) -> u32 {
    match e {
        DemError::NonFinite { particle, .. } | DemError::RunawayOverlap { particle, .. } => {
            *particle
        }
        _ => u32::MAX,
    }
}

#[inline(always)]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn wrap(x: f64, l: f64) -> f64 {
    let mut y = x;
    if y >= l {
        y -= l;
    }
    if y < 0.0 {
        y += l;
    }
    if !(0.0..l).contains(&y) {
        y = y.rem_euclid(l);
        if y >= l {
            y = 0.0;
        }
    }
    y
}

impl Domain {
    #[allow(clippy::too_many_arguments)]
    fn push_owned(
        &mut self,
        id: u32,
        kind: Kind,
        rad: f64,
        inv_m: f64,
        inv_i: f64,
        pos: [f64; 3],
        vel: [f64; 3],
        omg: [f64; 3],
    ) {
        // Called only when there are no ghosts (construction, immigration after truncation).
        debug_assert_eq!(self.id.len(), self.n_owned);
        self.id.push(id);
        self.kind.push(kind);
        self.rad.push(rad);
        self.inv_m.push(inv_m);
        self.inv_i.push(inv_i);
        self.pos.push(pos);
        self.vel.push(vel);
        self.omg.push(omg);
        self.bin_x.push(pos[0]);
        self.ft.push(ForceTorque::default());
        self.pos0.push(pos);
        self.frozen_z = None;
        // The mobile run grows while only mobile grains came (a later mobile grain breaks it
        // until `immigrate` or the next full `spatial_sort` restores it; `mobile_run` checks).
        if kind == Kind::Mobile && self.n_mobile == self.n_owned {
            self.n_mobile += 1;
        }
        self.n_owned += 1;
    }

    fn truncate_to_owned(&mut self) {
        let n = self.n_owned;
        self.id.truncate(n);
        self.kind.truncate(n);
        self.rad.truncate(n);
        self.inv_m.truncate(n);
        self.inv_i.truncate(n);
        self.pos.truncate(n);
        self.vel.truncate(n);
        self.omg.truncate(n);
        self.bin_x.truncate(n);
        self.image_of.clear();
        self.rigid_ghosts.clear();
        self.ghosts_from.clear();
    }

    /// First half kick and drift of the owned grains, at the start of a run (later steps
    /// drift their mobile grains in `finish` and their wall grains in `drift_walls`); returns
    /// the largest squared displacement of the mobile and frozen grains since the last rebuild
    /// relative to the reference shear flow, whose displacement is `ref_strain` (z − `z0`) x̂
    /// (zero by default). The rigid grains' is bounded from the body's motion
    /// (`StepState::rigid_disp2`).
    fn drift(&mut self, dt: f64, rigid_v: [f64; 3], ref_strain: f64, z0: f64) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            return unsafe { self.drift_avx2(dt, rigid_v, ref_strain, z0) };
        }
        self.drift_body(dt, rigid_v, ref_strain, z0)
    }

    /// `drift` compiled for AVX2 (three-operand instructions, wider registers): the same
    /// operations, so the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn drift_avx2(&mut self, dt: f64, rigid_v: [f64; 3], ref_strain: f64, z0: f64) -> f64 {
        self.drift_body(dt, rigid_v, ref_strain, z0)
    }

    #[inline(always)]
    fn drift_body(&mut self, dt: f64, rigid_v: [f64; 3], ref_strain: f64, z0: f64) -> f64 {
        // The owned arrays as slices of one length, taken once: indexing them needs no bounds
        // check, and their buffers are not re-read from `self` after every store.
        let n = self.n_owned;
        let n_mobile = self.mobile_run();
        let (inv_m, inv_i) = (&self.inv_m[..n], &self.inv_i[..n]);
        let (ft, pos0) = (&mut self.ft[..n], &self.pos0[..n]);
        let (pos, vel, omg) = (&mut self.pos[..n], &mut self.vel[..n], &mut self.omg[..n]);
        let mut m = 0.0f64;
        for i in 0..n_mobile {
            // The sums of the last step are read here for the last time: zeroed now, while
            // their line is in L1, they are ready for this step's pair loop (which adds into
            // them and does not clear them; a separate pass cost 2% of the step).
            let (f, t) = (ft[i].force(), ft[i].torque());
            ft[i] = ForceTorque::default();
            let (v, w, p) = kick_and_drift(dt, f, t, inv_m[i], inv_i[i], vel[i], omg[i], pos[i]);
            vel[i] = v;
            omg[i] = w;
            pos[i] = p;
            m = max_plain(m, displacement2(p, pos0[i], ref_strain, z0));
        }
        self.drift_walls(dt, rigid_v);
        max_plain(m, self.frozen_disp2(ref_strain, z0))
    }

    /// The wall grains' share of a step's drift: the rigid grains move with the body's
    /// velocity `rigid_v`, and every wall grain's force sum is zeroed for the pair loop.
    fn drift_walls(&mut self, dt: f64, rigid_v: [f64; 3]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            return unsafe { self.drift_walls_avx2(dt, rigid_v) };
        }
        self.drift_walls_body(dt, rigid_v)
    }

    /// `drift_walls` compiled for AVX2, as `drift_avx2`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn drift_walls_avx2(&mut self, dt: f64, rigid_v: [f64; 3]) {
        self.drift_walls_body(dt, rigid_v)
    }

    #[inline(always)]
    fn drift_walls_body(&mut self, dt: f64, rigid_v: [f64; 3]) {
        let n = self.n_owned;
        let n_mobile = self.mobile_run();
        let kind = &self.kind[n_mobile..n];
        let ft = &mut self.ft[n_mobile..n];
        let (pos, vel) = (&mut self.pos[n_mobile..n], &mut self.vel[n_mobile..n]);
        for i in 0..kind.len() {
            ft[i] = ForceTorque::default();
            match kind[i] {
                Kind::Rigid => {
                    vel[i] = rigid_v;
                    pos[i] = rigid_drift(pos[i], rigid_v, dt);
                }
                Kind::Frozen => {}
                Kind::Mobile => unreachable!("mobile grains come first (`mobile_run`)"),
            }
        }
    }

    /// The largest squared displacement of the frozen grains relative to the reference shear
    /// flow: they have not moved since the rebuild, so it is d = −Γ (z₀ − z0) x̂, largest at
    /// the lowest or the highest of them (found once per rebuild, `take_reference_positions`).
    fn frozen_disp2(&self, ref_strain: f64, z0: f64) -> f64 {
        if ref_strain == 0.0 {
            return 0.0;
        }
        let n = self.n_owned;
        let at_rest = |z: f64| {
            // The same operations as `displacement2` for a grain at rest at height z: its
            // d = (0 − Γ(z − z0), 0, 0), and |Γ (z − z0)| grows with |z − z0| (rounding is
            // monotone), so the extreme heights give the grains' maximum to the bit.
            let dx = 0.0 - ref_strain * (z - z0);
            dot([dx, 0.0, 0.0], [dx, 0.0, 0.0])
        };
        match self.frozen_z {
            Some(zs) => zs
                .into_iter()
                .filter(|z| z.is_finite())
                .fold(0.0, |m, z| max_plain(m, at_rest(z))),
            // Not known (the grains changed since the last rebuild): every frozen grain.
            None => (self.mobile_run()..n)
                .filter(|&i| self.kind[i] == Kind::Frozen)
                .fold(0.0, |m, i| {
                    max_plain(m, displacement2(self.pos[i], self.pos0[i], ref_strain, z0))
                }),
        }
    }

    /// Packs the per-step ghost states of slab `me` for the step of parity `par`: per list,
    /// every mobile grain when `full`, else those its destination wants (see [`Outbox`]).
    fn pack(&self, me: usize, outboxes: &[Outbox], par: usize, full: bool) {
        let ob = &outboxes[me];
        let lists = ob.read();
        let mut states = ob.write_states(par);
        states.resize_with(lists.len(), Vec::new);
        let state = |i: u32| {
            let i = i as usize;
            GhostState {
                pos: self.pos[i],
                vel: self.vel[i],
                omega: self.omg[i],
            }
        };
        for (sl, out) in lists.iter().zip(states.iter_mut()) {
            out.clear();
            if sl.n_states == 0 {
                continue;
            }
            let mobile = &sl.indices[..sl.n_states];
            if full {
                stream::fill_streaming(out, mobile.iter().map(|&i| state(i)));
            } else {
                let wants = outboxes[sl.dest].read_wants();
                let wanted = wants.get(me).map_or(&[][..], |w| &w[..]);
                stream::fill_streaming(out, wanted.iter().map(|&k| state(mobile[k as usize])));
            }
        }
        // Before the guards release the mailbox.
        stream::publish();
    }

    /// Copies the per-step ghost states of the mobile ghosts from the senders (in source
    /// order; the states of the step's parity `par`, `full` or the wanted ones) and moves the
    /// rigid ghosts with the body. Each list holds its mobile grains first; its wall grains are
    /// not sent: a frozen ghost keeps its rebuild state, and a rigid ghost takes the owner's
    /// drift (`drift_walls`) with the same body velocity `rigid_v` ([`rigid_drift`]: the same
    /// operations on the same bits, so the same position), at a third less copying per step (a
    /// third of the shear cell's grains are wall grains). This slab's own periodic images are
    /// not read after the rebuild (`build_pairs_with`): their lists send nothing; nor are the
    /// ghosts that no pair reads (`choose_wanted`).
    fn unpack(
        &mut self,
        me: usize,
        outboxes: &[Outbox],
        par: usize,
        full: bool,
        dt: f64,
        rigid_v: [f64; 3],
    ) {
        let mut g = self.n_owned;
        for (src, ob) in outboxes.iter().enumerate() {
            let lists = ob.read();
            if lists.iter().all(|sl| sl.dest != me || sl.n_states == 0) {
                g += lists
                    .iter()
                    .filter(|sl| sl.dest == me)
                    .map(|sl| sl.records.len())
                    .sum::<usize>();
                continue;
            }
            let states = ob.read_states(par);
            for (sl, sent) in lists.iter().zip(states.iter()) {
                if sl.dest != me {
                    continue;
                }
                let (pos, vel, omg) = (&mut self.pos, &mut self.vel, &mut self.omg);
                let mut set = |g: usize, st: &GhostState| {
                    pos[g] = st.pos;
                    vel[g] = st.vel;
                    omg[g] = st.omega;
                };
                if full {
                    debug_assert_eq!(sent.len(), sl.n_states);
                    for (k, st) in sent.iter().enumerate() {
                        set(g + k, st);
                    }
                } else {
                    let wanted = &self.wants[src];
                    debug_assert_eq!(sent.len(), wanted.len());
                    for (&k, st) in wanted.iter().zip(sent) {
                        set(g + k as usize, st);
                    }
                }
                g += sl.records.len();
            }
        }
        debug_assert_eq!(g, self.id.len());
        for &g in &self.rigid_ghosts {
            let g = g as usize;
            self.vel[g] = rigid_v;
            self.pos[g] = rigid_drift(self.pos[g], rigid_v, dt);
        }
    }

    /// After `build_pairs`: per source slab, the positions in its list of the mobile ghosts
    /// that a pair of this slab reads (pairs name owned grains, never their periodic images,
    /// so every ghost in a pair is a foreign one). The other ghosts keep their rebuild state
    /// until the next rebuild, and no pair reads it.
    fn choose_wanted(&mut self, n_dom: usize) {
        let n = self.n_owned;
        let mut read = vec![false; self.id.len() - n];
        for &[a, b] in &self.pair_ab {
            for l in [a as usize, b as usize] {
                if l >= n {
                    read[l - n] = true;
                }
            }
        }
        self.wants.resize_with(n_dom, Vec::new);
        for w in self.wants.iter_mut() {
            w.clear();
        }
        for &(src, first, n_states) in &self.ghosts_from {
            let first = first as usize - n;
            self.wants[src as usize].extend((0..n_states).filter(|&k| read[first + k as usize]));
        }
    }

    /// What the accessors read of a slab (owned grains, ghosts, pair lists), for
    /// [`Engine::with_view`].
    fn encode_view(&self, w: &mut Writer) {
        let nl = self.id.len();
        w.u32(self.n_owned as u32);
        w.u32(nl as u32);
        for i in 0..nl {
            w.u32(self.id[i]);
            w.u8(self.kind[i].to_u8());
            w.f64(self.rad[i]);
            w.f64(self.inv_m[i]);
            w.f64(self.inv_i[i]);
            w.v3(self.pos[i]);
            w.v3(self.vel[i]);
            w.v3(self.omg[i]);
            if i < self.n_owned {
                w.v3(self.ft[i].force());
                w.v3(self.ft[i].torque());
            } else {
                w.u32(self.image_of[i - self.n_owned]);
            }
        }
        w.u32(self.pair_ab.len() as u32);
        for p in 0..self.pair_ab.len() {
            w.u32(self.pair_ab[p][0]);
            w.u32(self.pair_ab[p][1]);
            w.v3(self.pair_xi.get(p));
            w.u8(u8::from(self.pair_touch.get(p)));
            let a = self.pair_aux[p];
            w.f64(a.mu_p);
            w.f64(a.sliding_speed);
            w.f64(a.normal_force);
            w.f64(a.overlap);
        }
    }

    fn decode_view(r: &mut Reader) -> Domain {
        let mut d = Domain {
            n_owned: r.u32() as usize,
            ..Domain::default()
        };
        let nl = r.u32() as usize;
        for i in 0..nl {
            d.id.push(r.u32());
            d.kind.push(Kind::from_u8(r.u8()));
            d.rad.push(r.f64());
            d.inv_m.push(r.f64());
            d.inv_i.push(r.f64());
            d.pos.push(r.v3());
            d.vel.push(r.v3());
            d.omg.push(r.v3());
            if i < d.n_owned {
                let f = r.v3();
                d.ft.push(ForceTorque::new(f, r.v3()));
            } else {
                d.image_of.push(r.u32());
            }
        }
        let np = r.u32() as usize;
        d.pair_xi.resize(np);
        for p in 0..np {
            d.pair_ab.push([r.u32(), r.u32()]);
            d.pair_xi.set(p, r.v3());
            d.pair_touch.push(r.u8() == 1);
            d.pair_aux.push(PairAux {
                mu_p: r.f64(),
                sliding_speed: r.f64(),
                normal_force: r.f64(),
                overlap: r.f64(),
            });
        }
        d
    }

    #[inline(always)]
    fn owned_index(&self, local: usize) -> Option<usize> {
        if local < self.n_owned {
            Some(local)
        } else {
            let o = self.image_of[local - self.n_owned];
            if o == NONE {
                None
            } else {
                Some(o as usize)
            }
        }
    }

    /// Per-grain history lists (LAMMPS `fix neigh/history`): for every touching pair, an entry
    /// under each endpoint this slab owns, sorted by (owner, partner).
    fn save_history(&mut self) {
        self.hist.clear();
        for (p, ab) in self.pair_ab.iter().enumerate() {
            if !self.pair_touch.get(p) {
                continue;
            }
            let (a, b) = (ab[0] as usize, ab[1] as usize);
            let xi = self.pair_xi.get(p);
            if self.owned_index(a).is_some() {
                self.hist.push(HistoryEntry {
                    owner: self.id[a],
                    partner: self.id[b],
                    xi,
                });
            }
            if self.owned_index(b).is_some() {
                self.hist.push(HistoryEntry {
                    owner: self.id[b],
                    partner: self.id[a],
                    xi,
                });
            }
        }
        // In (owner, partner) order: a stable counting sort by owner (the entries of an owner
        // are a handful, a general sort of the ~2 per touching pair was 90% of this function),
        // then each owner's run by partner. Of two entries for one (owner, partner) — a pair
        // listed twice, through a periodic image — the first in list order is kept.
        let n_ids = self
            .hist
            .iter()
            .map(|h| h.owner as usize + 1)
            .max()
            .unwrap_or(0);
        let sorted = &mut self.hist_sorted;
        let ends = counting_sort(&self.hist, sorted, n_ids, |h| h.owner as usize);
        let mut lo = 0;
        for &hi in &ends {
            // Stable; the runs are short (the standard sort takes insertion sort for them).
            sorted[lo..hi as usize].sort_by_key(|h| h.partner);
            lo = hi as usize;
        }
        std::mem::swap(&mut self.hist, sorted);
        self.hist.dedup_by_key(|h| (h.owner, h.partner));
    }

    /// Wraps owned positions into the box and sends the grains that left the slab, with their
    /// history entries, to their new owner.
    fn emigrate(&mut self, me: usize, geom: &Geom, slabs: &Slabs, out: &mut [Vec<Migrant>]) {
        self.truncate_to_owned();
        let mut i = 0;
        while i < self.n_owned {
            let p = &mut self.pos[i];
            p[0] = wrap(p[0], geom.lx);
            p[1] = wrap(p[1], geom.ly);
            let dest = slabs.owner_of(p[0]);
            if dest == me {
                i += 1;
                continue;
            }
            let id = self.id[i];
            let lo = self.hist.partition_point(|h| h.owner < id);
            let hi = self.hist.partition_point(|h| h.owner <= id);
            out[dest].push(Migrant {
                id,
                kind: self.kind[i].to_u8(),
                radius: self.rad[i],
                inv_mass: self.inv_m[i],
                inv_inertia: self.inv_i[i],
                pos: self.pos[i],
                vel: self.vel[i],
                omega: self.omg[i],
                history: self.hist[lo..hi].to_vec(),
            });
            // The mobile grains stay first (`mobile_run`): a mobile grain's place is taken by
            // the last mobile grain, whose place is taken by the last owned grain; a wall
            // grain's by the last owned grain. (The spatial order is restored by the next
            // full `spatial_sort`.)
            let last = self.n_owned - 1;
            if i < self.n_mobile {
                let last_mobile = self.n_mobile - 1;
                self.swap_owned(i, last_mobile);
                self.swap_owned(last_mobile, last);
                self.n_mobile -= 1;
            } else {
                self.swap_owned(i, last);
            }
            // The leaving grain is now the last owned one: drop it from every owned array
            // (`ft` and `pos0` hold owned grains only).
            self.n_owned -= 1;
            self.truncate_to_owned();
            self.ft.truncate(self.n_owned);
            self.pos0.truncate(self.n_owned);
            self.frozen_z = None;
        }
    }

    fn immigrate(&mut self, inc: Vec<Migrant>) {
        let first_new = self.n_owned;
        for m in inc {
            self.push_owned(
                m.id,
                Kind::from_u8(m.kind),
                m.radius,
                m.inv_mass,
                m.inv_inertia,
                m.pos,
                m.vel,
                m.omega,
            );
            self.hist.extend_from_slice(&m.history);
        }
        // The mobile immigrants join the mobile run: each takes the place of its first wall
        // grain, which moves to the immigrant's (a few swaps, where sorting the slab by kind
        // permuted every array: 30 µs of a rebuild on two slabs).
        for j in first_new..self.n_owned {
            if self.kind[j] == Kind::Mobile && j >= self.n_mobile {
                self.swap_owned(j, self.n_mobile);
                self.n_mobile += 1;
            }
        }
    }

    /// Swaps owned grains `a` and `b` in every owned array.
    fn swap_owned(&mut self, a: usize, b: usize) {
        if a == b {
            return;
        }
        self.id.swap(a, b);
        self.kind.swap(a, b);
        self.rad.swap(a, b);
        self.inv_m.swap(a, b);
        self.inv_i.swap(a, b);
        self.pos.swap(a, b);
        self.vel.swap(a, b);
        self.omg.swap(a, b);
        self.bin_x.swap(a, b);
        self.ft.swap(a, b);
        self.pos0.swap(a, b);
    }

    /// Restores the (owner, partner) order of the history after immigration. The entries
    /// saved here are in order already (`save_history`) and the immigrants' are appended after
    /// them: the standard stable sort finds that long sorted run, sorts the short tail and
    /// merges the two in linear time (an unstable sort of the whole was 5–9% of a rebuild on
    /// two slabs). Each immigrant brings the entries of its own id, which no saved entry has,
    /// so every key is unique and stability changes nothing.
    fn sort_history(&mut self) {
        self.hist.sort_by_key(|h| (h.owner, h.partner));
        self.hist.dedup_by_key(|h| (h.owner, h.partner));
    }

    /// Cell grid of the slab including its halo: cell size ≥ halo width, periodic in y.
    fn grid(&self, geom: &Geom) -> (usize, usize, usize, f64, f64, f64) {
        let xlo = self.x0 - geom.halo;
        let xlen = self.x1 - self.x0 + 2.0 * geom.halo;
        let nx = ((xlen / geom.halo).floor() as usize).max(1);
        let ny = ((geom.ly / geom.halo).floor() as usize).max(3);
        let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &self.pos {
            zmin = zmin.min(p[2]);
            zmax = zmax.max(p[2]);
        }
        if !zmin.is_finite() {
            zmin = 0.0;
            zmax = 0.0;
        }
        let nz = (((zmax - zmin) / geom.halo).floor() as usize + 1).clamp(1, 1 << 16);
        let _ = xlo;
        (nx, ny, nz, xlen / nx as f64, geom.ly / ny as f64, zmin)
    }

    #[inline(always)]
    fn cell_coords(
        &self,
        i: usize,
        geom: &Geom,
        g: &(usize, usize, usize, f64, f64, f64),
    ) -> (usize, usize, usize) {
        let (nx, ny, nz, cx, cy, zmin) = *g;
        let xlo = self.x0 - geom.halo;
        // `as isize` truncates towards zero where `floor` rounds down; they differ only below
        // 0, which the clamp maps to cell 0 either way (and `floor` is a libm call on the
        // baseline x86-64 target).
        let ix = (((self.bin_x[i] - xlo) / cx) as isize).clamp(0, nx as isize - 1) as usize;
        let iy = (((self.pos[i][1]).rem_euclid(geom.ly) / cy) as isize).clamp(0, ny as isize - 1)
            as usize;
        let iz =
            (((self.pos[i][2] - zmin) / geom.halo) as isize).clamp(0, nz as isize - 1) as usize;
        (ix, iy, iz)
    }

    /// Reorders the owned grains by cell (memory locality for the pair loop), and takes the
    /// positions of this rebuild as the reference of the displacements.
    ///
    /// Between rebuilds a grain moves a small fraction of a cell, so the order stays good for
    /// several rebuilds: the grains are sorted by cell every `RESORT_EVERY` rebuilds (the
    /// first time at the first rebuild); in between, migration keeps the mobile grains first
    /// (which `mobile_run` needs) by a few swaps (`emigrate`, `immigrate`). No result depends
    /// on the order (see the module docs).
    fn spatial_sort(&mut self, geom: &Geom) {
        const RESORT_EVERY: u32 = 4;
        let n = self.n_owned;
        if self.rebuilds_to_sort > 0 {
            // Migration kept the mobile grains first (`emigrate`, `immigrate`).
            self.rebuilds_to_sort -= 1;
            self.take_reference_positions();
            return;
        }
        self.rebuilds_to_sort = RESORT_EVERY - 1;
        let g = self.grid(geom);
        let (_, ny, nz, ..) = g;
        // Mobile grains first, then the frozen, then the rigid ones, each group in cell order:
        // the per-grain loops (`drift`, `finish`) branch on the kind, and cell order alone
        // alternates frozen, mobile and rigid runs in every column of cells (two mispredicted
        // branches per column and loop; with the walls as one group, the bottom and top
        // walls still alternated per column). Nothing computed depends on this order (see the
        // module docs). Keys (kind and cell, id, current index): the ids are unique, so the
        // index never decides the order; it is carried along to give the permutation directly
        // (looking each id up again took 40% of this function).
        let mut keys: Vec<(u64, u32, u32)> = (0..n)
            .map(|i| {
                let (ix, iy, iz) = self.cell_coords(i, geom, &g);
                let cell = ((ix * ny + iy) * nz + iz) as u32;
                let kind = u64::from(self.kind[i].to_u8());
                ((kind << 32) | u64::from(cell), self.id[i], i as u32)
            })
            .collect();
        keys.sort_unstable();
        let mut perm = std::mem::take(&mut self.perm);
        perm.clear();
        perm.extend(keys.iter().map(|k| k.2));
        self.apply_permutation(perm);
        self.take_reference_positions();
    }

    /// Reorders the owned grains: grain k becomes the grain at `perm[k]`.
    fn apply_permutation(&mut self, perm: Vec<u32>) {
        let n = self.n_owned;
        debug_assert_eq!(perm.len(), n);
        permute(&mut self.id, &perm);
        permute(&mut self.kind, &perm);
        permute(&mut self.rad, &perm);
        permute(&mut self.inv_m, &perm);
        permute(&mut self.inv_i, &perm);
        permute(&mut self.pos, &perm);
        permute(&mut self.vel, &perm);
        permute(&mut self.omg, &perm);
        permute(&mut self.ft, &perm);
        self.perm = perm;
        self.n_mobile = self.kind[..n].partition_point(|&k| k == Kind::Mobile);
    }

    /// The positions now as the reference of the displacements (`pos0`, `frozen_z`) and of the
    /// cells (`bin_x`).
    fn take_reference_positions(&mut self) {
        let n = self.n_owned;
        let mut frozen_z = [f64::INFINITY, f64::NEG_INFINITY];
        let mut rigid_z = [f64::INFINITY, f64::NEG_INFINITY];
        for i in 0..n {
            self.bin_x[i] = self.pos[i][0];
            self.pos0[i] = self.pos[i];
            let z = self.pos[i][2];
            match self.kind[i] {
                Kind::Frozen => frozen_z = [frozen_z[0].min(z), frozen_z[1].max(z)],
                Kind::Rigid => rigid_z = [rigid_z[0].min(z), rigid_z[1].max(z)],
                Kind::Mobile => {}
            }
        }
        self.frozen_z = Some(frozen_z);
        self.rigid_z = rigid_z;
    }

    /// Chooses the grains other slabs (and this slab's periodic images) need, and packs their
    /// rebuild records.
    fn select_ghosts(&mut self, me: usize, geom: &Geom, slabs: &Slabs, outbox: &Outbox) {
        let mut ob = outbox.write();
        ob.resize_with(slabs.len(), SendList::default);
        for (dest, sl) in ob.iter_mut().enumerate() {
            sl.dest = dest;
            sl.indices.clear();
            sl.records.clear();
            sl.n_states = 0;
        }
        // Each list takes its grains in owned order, which `spatial_sort` makes mobile grains
        // first: only those are sent every step (`pack`, `unpack`). The order of the ghosts
        // does not matter to the forces: each slab's pair list is sorted by ids (`build_pairs`).
        for dest in 0..slabs.len() {
            let (x0, x1) = slabs.range(dest);
            let sl = &mut ob[dest];
            for i in 0..self.n_owned {
                let mobile = self.kind[i] == Kind::Mobile;
                let x = self.pos[i][0];
                for shift in [-geom.lx, 0.0, geom.lx] {
                    if dest == me && shift == 0.0 {
                        continue;
                    }
                    let xs = x + shift;
                    let in_halo =
                        (xs >= x0 - geom.halo && xs < x0) || (xs >= x1 && xs < x1 + geom.halo);
                    if in_halo {
                        sl.indices.push(i as u32);
                        let st = GhostState {
                            pos: self.pos[i],
                            vel: self.vel[i],
                            omega: self.omg[i],
                        };
                        sl.records.push(GhostRecord {
                            id: self.id[i],
                            kind: self.kind[i].to_u8(),
                            radius: self.rad[i],
                            inv_mass: self.inv_m[i],
                            inv_inertia: self.inv_i[i],
                            bin_x: xs,
                            src_index: i as u32,
                            state: st,
                        });
                        // Not this slab's own periodic images: no pair reads them after
                        // the rebuild (see `build_pairs_with`).
                        if mobile && dest != me {
                            debug_assert_eq!(
                                sl.n_states + 1,
                                sl.records.len(),
                                "mobile grains first"
                            );
                            sl.n_states += 1;
                        }
                    }
                }
            }
        }
        for par in 0..2 {
            let mut states = outbox.write_states(par);
            states.resize_with(ob.len(), Vec::new);
            for (out, sl) in states.iter_mut().zip(ob.iter()) {
                out.reserve(sl.n_states.saturating_sub(out.len()));
            }
        }
    }

    fn receive_ghosts(&mut self, me: usize, outboxes: &[Outbox]) {
        self.truncate_to_owned();
        for (src, ob) in outboxes.iter().enumerate() {
            let ob = ob.read();
            for sl in ob.iter().filter(|s| s.dest == me) {
                if src != me {
                    let first = self.id.len() as u32;
                    self.ghosts_from
                        .push((src as u32, first, sl.n_states as u32));
                }
                for r in &sl.records {
                    self.id.push(r.id);
                    self.kind.push(Kind::from_u8(r.kind));
                    self.rad.push(r.radius);
                    self.inv_m.push(r.inv_mass);
                    self.inv_i.push(r.inv_inertia);
                    self.pos.push(r.state.pos);
                    self.vel.push(r.state.vel);
                    self.omg.push(r.state.omega);
                    self.bin_x.push(r.bin_x);
                    self.image_of
                        .push(if src == me { r.src_index } else { NONE });
                    if r.kind == Kind::Rigid.to_u8() {
                        self.rigid_ghosts.push(self.id.len() as u32 - 1);
                    }
                }
            }
        }
    }

    /// Builds the pair list (owned × local within Rᵢ+Rⱼ+skin, each pair once per slab, wall–wall
    /// pairs omitted), restores springs from the history, and sorts the list by (apart now,
    /// lower id, higher id).
    fn build_pairs(&mut self, geom: &Geom) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            unsafe { self.build_pairs_avx2(geom) };
            return;
        }
        self.build_pairs_with::<lanes::V<4>>(geom);
    }

    /// `build_pairs` with the candidate test in AVX2 registers (`lanes::A4`, whose only other
    /// maker is the force loop's `run_avx2`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn build_pairs_avx2(&mut self, geom: &Geom) {
        self.build_pairs_with::<lanes::A4>(geom);
    }

    /// Which of the four candidates `k0 .. k0 + 4` (cell order) an owned searcher at `pi`
    /// with radius `ri` and id `idi` takes, as bits: the scalar search's two tests (rank above
    /// `idi`, centre distance below Rᵢ + Rⱼ + skin) with the same operations, four at a time.
    #[inline(always)]
    fn near4<L: lanes::Lanes<4>>(
        &self,
        k0: usize,
        pi: [f64; 3],
        ri: f64,
        idi: u32,
        geom: &Geom,
    ) -> u32 {
        use lanes::Mask;
        let rows: [[f64; 4]; 4] = std::array::from_fn(|l| self.cell_pos[k0 + l]);
        let [qx, qy, qz, qr] = L::transpose4(rows);
        let d = [
            lanes::min_image(L::splat(pi[0]) - qx, geom.lx, 0.5 * geom.lx),
            lanes::min_image(L::splat(pi[1]) - qy, geom.ly, 0.5 * geom.ly),
            L::splat(pi[2]) - qz,
        ];
        let rc = L::splat(ri) + qr + L::splat(geom.skin);
        let near = lanes::dot(d, d).lt(rc * rc);
        let ranks: [f64; 4] = std::array::from_fn(|l| self.cell_rank[k0 + l]);
        near.and(L::from_array(ranks).gt(L::splat(f64::from(idi))))
            .bits()
    }

    /// Whether a foreign mobile ghost at `pi` with radius `ri` takes candidate `k`: this slab's
    /// wall grains only, within Rᵢ + Rⱼ + skin.
    fn foreign_takes(&self, k: usize, pi: [f64; 3], ri: f64, geom: &Geom) -> bool {
        let Some(&j) = self.cell_items.get(k) else {
            return false;
        };
        let j = j as usize;
        let foreign_j = j >= self.n_owned && self.image_of[j - self.n_owned] == NONE;
        if foreign_j || self.kind[j] == Kind::Mobile {
            return false;
        }
        self.within_reach(k, pi, ri, geom)
    }

    /// Whether candidate `k` (cell order) lies within Rᵢ + Rⱼ + skin of a searcher at `pi`
    /// with radius `ri`: the scalar form of `near4`'s distance test.
    #[inline(always)]
    fn within_reach(&self, k: usize, pi: [f64; 3], ri: f64, geom: &Geom) -> bool {
        let q = self.cell_pos[k];
        let d = geom.min_image([pi[0] - q[0], pi[1] - q[1], pi[2] - q[2]]);
        let rc = ri + q[3] + geom.skin;
        dot(d, d) < rc * rc
    }

    #[inline(always)]
    fn build_pairs_with<L: lanes::Lanes<4>>(&mut self, geom: &Geom) {
        let nl = self.id.len();
        let g = self.grid(geom);
        let (nx, ny, nz, ..) = g;
        let ncell = nx * ny * nz;
        self.cell_of.clear();
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for i in 0..nl {
            let (ix, iy, iz) = self.cell_coords(i, geom, &g);
            let c = ((ix * ny + iy) * nz + iz) as u32;
            self.cell_of.push(c);
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cell_items.clear();
        self.cell_items.resize(nl, 0);
        {
            let mut fill: Vec<u32> = self.cell_start[..ncell].to_vec();
            for i in 0..nl {
                let c = self.cell_of[i] as usize;
                self.cell_items[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
        }
        // Cell-ordered copies of what the search reads, so that the candidates in a column of
        // three cells (z is the fastest cell index) are one contiguous run: position and
        // radius, and the rank that decides whether an owned mobile searcher i takes the pair:
        // wall grains and foreign ghosts always (+∞), this slab's mobile grains and images
        // when id_i < id_j (each mobile pair once; i's own images have id_j = id_i). Ranks are
        // doubles (ids below 2³² are exact), compared four at a time with the distances.
        self.cell_pos.clear();
        self.cell_rank.clear();
        // The cell layers (z) holding a grain that a foreign ghost may take: this slab's wall
        // grains and their images (`foreign_takes`).
        let mut wall_layer = vec![false; nz];
        for k in 0..nl {
            let j = self.cell_items[k] as usize;
            let p = self.pos[j];
            self.cell_pos.push([p[0], p[1], p[2], self.rad[j]]);
            let foreign = j >= self.n_owned && self.image_of[j - self.n_owned] == NONE;
            let rank = if foreign || self.kind[j] != Kind::Mobile {
                f64::INFINITY
            } else {
                f64::from(self.id[j])
            };
            if !foreign && self.kind[j] != Kind::Mobile {
                wall_layer[self.cell_of[j] as usize % nz] = true;
            }
            self.cell_rank.push(rank);
        }
        // Three rows past the end, so that the search can read candidates four at a time:
        // at infinity, and with rank −1, they are never taken.
        for _ in 0..3 {
            self.cell_pos.push([f64::INFINITY; 4]);
            self.cell_rank.push(-1.0);
        }
        // Run starts of the history by owner id (it is sorted by owner): one linear pass.
        let n_ids = self.hist.last().map_or(0, |h| h.owner as usize + 1);
        self.hist_start.clear();
        self.hist_start.resize(n_ids + 1, 0);
        for h in &self.hist {
            self.hist_start[h.owner as usize + 1] += 1;
        }
        for k in 0..n_ids {
            self.hist_start[k + 1] += self.hist_start[k];
        }
        self.pair_found.clear();
        self.found_gap.clear();
        self.pair_keys[0].clear();
        self.pair_keys[1].clear();
        // Searchers: owned mobile grains (against everything) and foreign mobile ghosts (against
        // this slab's wall grains only). Wall grains never search, so each pair is found once.
        for i in 0..nl {
            let owned_i = i < self.n_owned;
            let mobile_i = self.kind[i] == Kind::Mobile;
            if !mobile_i {
                continue;
            }
            if !owned_i && self.image_of[i - self.n_owned] != NONE {
                continue;
            }
            let c = self.cell_of[i] as usize;
            let (ix, iy, iz) = (c / (ny * nz), (c / nz) % ny, c % nz);
            let idi = self.id[i];
            let (pi, ri) = (self.pos[i], self.rad[i]);
            // An owned searcher's history entries are one run of the (owner, partner)-sorted
            // history, read from the table of run starts, then scanned per partner (a binary
            // search per pair missed the cache and was a quarter of the rebuild; one per
            // searcher was still a fifth of this function).
            let idu = idi as usize;
            let own_hist = if owned_i && idu + 1 < self.hist_start.len() {
                self.hist_start[idu] as usize..self.hist_start[idu + 1] as usize
            } else {
                0..0
            };
            let (mut z_lo, mut z_hi) = (iz.saturating_sub(1), (iz + 1).min(nz - 1));
            if !owned_i {
                // A foreign ghost takes wall grains only: the layers at either end of its
                // window that hold none are not scanned (most foreign ghosts are far from
                // both walls and scan nothing; ~5 ms of a 2-thread bench's 42 ms of search).
                while z_lo <= z_hi && !wall_layer[z_lo] {
                    z_lo += 1;
                }
                while z_hi > z_lo && !wall_layer[z_hi] {
                    z_hi -= 1;
                }
                if z_lo > z_hi {
                    continue;
                }
            }
            for dx in -1i32..=1 {
                let jx = ix as i32 + dx;
                if jx < 0 || jx >= nx as i32 {
                    continue;
                }
                for dy in -1i32..=1 {
                    let jy = (iy as i32 + dy).rem_euclid(ny as i32) as usize;
                    let column = (jx as usize * ny + jy) * nz;
                    let run = self.cell_start[column + z_lo] as usize
                        ..self.cell_start[column + z_hi + 1] as usize;
                    let mut k0 = run.start;
                    while k0 < run.end {
                        // The candidates k0 .. k0 + 4 this searcher takes, as bits.
                        let valid = if run.end - k0 >= 4 {
                            0b1111
                        } else {
                            (1u32 << (run.end - k0)) - 1
                        };
                        let takes = if owned_i {
                            self.near4::<L>(k0, pi, ri, idi, geom)
                        } else {
                            (0..4)
                                .filter(|&l| self.foreign_takes(k0 + l, pi, ri, geom))
                                .fold(0, |b, l| b | (1 << l))
                        } & valid;
                        debug_assert!(
                            !owned_i
                                || (0..4).filter(|&l| valid >> l & 1 != 0).all(|l| {
                                    let k = k0 + l;
                                    let scalar = self.cell_rank[k] > f64::from(idi)
                                        && self.within_reach(k, pi, ri, geom);
                                    scalar == (takes >> l & 1 != 0)
                                }),
                            "the four-lane candidate test differs from the scalar one"
                        );
                        let first = k0;
                        k0 += 4;
                        let mut bits = takes;
                        while bits != 0 {
                            let k = first + bits.trailing_zeros() as usize;
                            bits &= bits - 1;
                            let q = self.cell_pos[k];
                            let d = geom.min_image([pi[0] - q[0], pi[1] - q[1], pi[2] - q[2]]);
                            let rs = ri + q[3];
                            let r2 = dot(d, d);
                            let j = self.cell_items[k] as usize;
                            let idj = self.id[j];
                            let apart = r2 >= rs * rs;
                            let (a, b) = if idi < idj { (i, j) } else { (j, i) };
                            // Restore the spring from the history of the owned endpoint. A
                            // pair apart now gets none: the force loop zeroes the spring of a
                            // pair that does not touch before anything reads it.
                            let xi = if apart {
                                None
                            } else if owned_i {
                                self.hist[own_hist.clone()]
                                    .iter()
                                    .find(|h| h.partner == idj)
                                    .map(|h| h.xi)
                            } else {
                                self.hist
                                    .binary_search_by_key(&(idj, idi), |h| (h.owner, h.partner))
                                    .ok()
                                    .map(|k| self.hist[k].xi)
                            }
                            .unwrap_or([0.0; 3]);
                            let key = (u64::from(self.id[a]) << 32) | u64::from(self.id[b]);
                            self.pair_keys[usize::from(apart)]
                                .push((key, self.pair_found.len() as u32));
                            self.pair_found.push(([a as u32, b as u32], xi));
                            // The gap as the force loop computes it now: its operations on
                            // the same positions in the pair's canonical orientation, so the
                            // same bits in any decomposition.
                            self.found_gap.push(if apart {
                                let (pa, pb) = (self.pos[a], self.pos[b]);
                                let dc =
                                    geom.min_image([pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]]);
                                dot(dc, dc).sqrt() - rs
                            } else {
                                f64::NEG_INFINITY
                            });
                        }
                    }
                }
            }
        }
        // The pairs touching now first, then the others, each group in increasing (lower id,
        // higher id): each grain then receives its terms in an order fixed by the ids and the
        // positions at this rebuild, whatever the decomposition (see the module docs). Why the
        // two groups: contacts last many steps, so the force loop's touch test, a coin flip on
        // an id-ordered list, becomes predictable. (The keys are unique: each pair is found
        // once. Sorting 16-byte keys, not the candidates, moves a third of the bytes.) Two
        // stable counting sorts, by the higher id and then by the lower one, put them in key
        // order in linear time (a comparison sort was 7% of the rebuild).
        let n_ids = self.id.iter().max().map_or(0, |&m| m as usize + 1);
        for keys in self.pair_keys.iter_mut() {
            counting_sort(keys, &mut self.apart_by_gap, n_ids, |&(k, _)| {
                (k & u64::from(u32::MAX)) as usize
            });
            counting_sort(&self.apart_by_gap, keys, n_ids, |&(k, _)| {
                (k >> 32) as usize
            });
            debug_assert!(keys.is_sorted());
        }
        // The pairs apart regrouped by gap (GAP_GROUPS groups of skin / GAP_GROUPS each, by a
        // stable counting sort: in (group, lower id, higher id) order), so that a chunk of four
        // holds pairs of similar gaps and the force loop can pass over the chunks whose
        // smallest gap no approach since the rebuild can have closed (`kernel::run_chunks`).
        const GAP_GROUPS: usize = 16;
        let group = |gap: f64| ((gap / geom.skin * GAP_GROUPS as f64) as usize).min(GAP_GROUPS - 1);
        let found_gap = &self.found_gap;
        counting_sort(
            &self.pair_keys[1],
            &mut self.apart_by_gap,
            GAP_GROUPS,
            |&(_, c)| group(found_gap[c as usize]),
        );
        std::mem::swap(&mut self.pair_keys[1], &mut self.apart_by_gap);
        self.pair_ab.clear();
        self.pair_tgt.clear();
        self.pair_touch.clear();
        let np = self.pair_found.len();
        self.pair_xi.resize(np);
        self.pair_geo.resize(np);
        self.chunk_gap.clear();
        self.chunk_gap.resize(np / 4, f64::INFINITY);
        for (apart, keys) in self.pair_keys.iter().enumerate() {
            for &(_, c) in keys {
                let (ab, xi) = self.pair_found[c as usize];
                if let Some(g) = self.chunk_gap.get_mut(self.pair_ab.len() / 4) {
                    *g = g.min(self.found_gap[c as usize]);
                }
                self.pair_xi.set(self.pair_ab.len(), xi);
                // A periodic image of an owned grain is replaced by the grain itself: an image
                // holds the same position, velocity and spin bits (distances are taken with the
                // minimum image), so the force loop reads the same numbers, and the images need
                // no state after the rebuild (`pack`, `unpack` skip them: on one slab every
                // ghost is an image).
                let own = |l: u32| self.owned_index(l as usize).map_or(l, |o| o as u32);
                self.pair_ab.push([own(ab[0]), own(ab[1])]);
                // What the force loop will find at these positions; it relies on "not
                // touching ⇒ zero spring" to skip rewriting the pairs that stay apart.
                self.pair_touch.push(apart == 0);
            }
        }
        for k in 0..self.pair_ab.len() {
            let [a, b] = self.pair_ab[k];
            let t = |l: u32| self.owned_index(l as usize).map_or(NONE, |o| o as u32);
            let tgt = [t(a), t(b)];
            // No pair names a periodic image of an owned grain (their states are not kept).
            debug_assert!([a, b].iter().zip(tgt).all(|(&l, t)| t == NONE || t == l));
            self.pair_tgt.push(tgt);
            let (a, b) = (a as usize, b as usize);
            let (ra, rb) = (self.rad[a], self.rad[b]);
            let rs = ra + rb;
            let m_star = 1.0 / (self.inv_m[a] + self.inv_m[b]);
            self.pair_geo.set(k, [rs, ra * rb / rs, m_star, ra, rb]);
        }
        self.pair_aux.clear();
        self.pair_aux.resize(np, PairAux::default());
    }

    /// Adds the body forces to the owned grains' contact sums, then the second half kick.
    /// Returns the slab's wall-force sums [rigid, frozen] and, with `drift_next`, the largest
    /// squared displacement of the drifted mobile grains.
    fn finish(&mut self, s: FinishStep) -> ([WallSum; 2], f64) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            return unsafe { self.finish_avx2(s) };
        }
        self.finish_body(s)
    }

    /// `finish` compiled for AVX2, as `drift_avx2`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn finish_avx2(&mut self, s: FinishStep) -> ([WallSum; 2], f64) {
        self.finish_body(s)
    }

    #[inline(always)]
    fn finish_body(&mut self, s: FinishStep) -> ([WallSum; 2], f64) {
        let FinishStep {
            gravity: g,
            drag,
            dt,
            kick,
            step,
            rigid_v,
            drift_next,
        } = s;
        debug_assert!(kick || drift_next.is_none());
        // The shear cell has neither gravity nor drag: skip the division for the mass then, and
        // the sums stay the contact sums.
        let gravity = g != [0.0; 3];
        let body_forces = gravity || drag > 0.0;
        // Slices of one length, taken once (see `drift`).
        let n = self.n_owned;
        let n_mobile = self.mobile_run();
        let kind = &self.kind[..n];
        let (inv_m, inv_i) = (&self.inv_m[..n], &self.inv_i[..n]);
        let (ft, vel, omg) = (&mut self.ft[..n], &mut self.vel[..n], &mut self.omg[..n]);
        let (pos, pos0) = (&mut self.pos[..n], &self.pos0[..n]);
        let mut first_bad = None;
        let mut m = 0.0f64;
        for i in 0..n_mobile {
            let mut f = ft[i].force();
            let mut t = ft[i].torque();
            let im = inv_m[i];
            // The mass only under the test: a division computed for every grain and then
            // discarded (what the compiler made of a select) cost ~2% of a step.
            if body_forces {
                let m = 1.0 / im;
                if gravity {
                    f = [f[0] + m * g[0], f[1] + m * g[1], f[2] + m * g[2]];
                }
                if drag > 0.0 {
                    let v = vel[i];
                    let c = m * drag;
                    f = [f[0] - c * v[0], f[1] - c * v[1], f[2] - c * v[2]];
                    let w = omg[i];
                    let ci = drag / inv_i[i];
                    t = [t[0] - ci * w[0], t[1] - ci * w[1], t[2] - ci * w[2]];
                }
            }
            let (mut v, mut w) = (vel[i], omg[i]);
            if kick {
                let ii = inv_i[i];
                for ax in 0..3 {
                    v[ax] += 0.5 * dt * f[ax] * im;
                    w[ax] += 0.5 * dt * t[ax] * ii;
                }
            }
            // NaN and ±inf propagate through the sum: one test for six numbers. The position
            // needs none: it was finite, and moved by dt times a velocity that is tested here
            // in the same step.
            let s = (v[0] + v[1]) + (v[2] + w[0]) + (w[1] + w[2]);
            if !s.is_finite() && first_bad.is_none() {
                first_bad = Some(i);
            }
            if let Some((ref_strain, z0)) = drift_next {
                // The next step's `drift` of this grain, while its lines are in L1 (a second
                // pass over the grains cost ~2% of a step on one thread, ~5% on two).
                let p;
                (v, w, p) = kick_and_drift(dt, f, t, im, inv_i[i], v, w, pos[i]);
                pos[i] = p;
                m = max_plain(m, displacement2(p, pos0[i], ref_strain, z0));
                ft[i] = ForceTorque::default();
            } else if body_forces {
                ft[i] = ForceTorque::new(f, t);
            }
            vel[i] = v;
            omg[i] = w;
        }
        // Wall grains add their contact force to this slab's exact sums: [rigid, frozen].
        let mut walls = [WallSum::default(); 2];
        for i in n_mobile..n {
            let f = ft[i].force();
            match kind[i] {
                Kind::Rigid => {
                    vel[i] = rigid_v;
                    walls[0].add(f);
                }
                Kind::Frozen => walls[1].add(f),
                Kind::Mobile => unreachable!("mobile grains come first (`mobile_run`)"),
            }
        }
        if let (Some(i), None) = (first_bad, &self.err) {
            self.err = Some(DemError::NonFinite {
                particle: self.id[i],
                step,
                field: "position/velocity",
            });
        }
        (walls, m)
    }

    /// The number of owned grains that are mobile: they come first (`spatial_sort`, which
    /// every step follows, puts them there; checked in debug builds).
    #[inline(always)]
    fn mobile_run(&self) -> usize {
        let n_mobile = self.n_mobile;
        debug_assert!(self.kind[..self.n_owned]
            .iter()
            .enumerate()
            .all(|(i, &k)| (k == Kind::Mobile) == (i < n_mobile)));
        n_mobile
    }
}

/// What `Domain::finish` needs besides the grains.
#[derive(Clone, Copy)]
struct FinishStep {
    /// Gravity (m s⁻²).
    gravity: [f64; 3],
    /// Drag rate (s⁻¹), 0 for none.
    drag: f64,
    dt: f64,
    /// Whether to apply the second half kick (not at construction).
    kick: bool,
    /// The step, for error reports.
    step: u64,
    /// The rigid body's velocity (m s⁻¹), given to its grains.
    rigid_v: [f64; 3],
    /// When the run goes on: the next step's reference strain and height (see `drift`), with
    /// which the mobile grains take that step's first half kick and drift here. The same
    /// operations on the same numbers as `drift` would do them, so the same bits.
    drift_next: Option<(f64, f64)>,
}

/// A stable counting sort of `src` into `dst` by `key`, whose values are below `n_keys`:
/// linear, where the rebuild's general sorts were a large part of it. Returns the end of each
/// key's run in `dst`.
fn counting_sort<T: Copy + Default>(
    src: &[T],
    dst: &mut Vec<T>,
    n_keys: usize,
    key: impl Fn(&T) -> usize,
) -> Vec<u32> {
    let mut start = vec![0u32; n_keys + 1];
    for x in src {
        start[key(x) + 1] += 1;
    }
    for k in 0..n_keys {
        start[k + 1] += start[k];
    }
    dst.clear();
    dst.resize(src.len(), T::default());
    for x in src {
        let k = &mut start[key(x)];
        dst[*k as usize] = *x;
        *k += 1;
    }
    start.truncate(n_keys);
    start
}

/// A rigid-wall grain's drift over one step: its owner (`drift`) and every slab holding it as
/// a ghost (`unpack`) call this, so all copies of the grain move to the same bits.
#[inline(always)]
fn rigid_drift(p: [f64; 3], rigid_v: [f64; 3], dt: f64) -> [f64; 3] {
    std::array::from_fn(|ax| p[ax] + dt * rigid_v[ax])
}

/// A mobile grain's first half kick (force `f`, torque `t`) and drift: the new velocity,
/// angular velocity and position. Updated in registers and stored once by the callers: reading
/// back a vector that was just written lane by lane stalls store-to-load forwarding (~12% of
/// the step before this was so).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn kick_and_drift(
    dt: f64,
    f: [f64; 3],
    t: [f64; 3],
    inv_m: f64,
    inv_i: f64,
    mut v: [f64; 3],
    mut w: [f64; 3],
    mut p: [f64; 3],
) -> ([f64; 3], [f64; 3], [f64; 3]) {
    for ax in 0..3 {
        v[ax] += 0.5 * dt * f[ax] * inv_m;
        w[ax] += 0.5 * dt * t[ax] * inv_i;
        p[ax] += dt * v[ax];
    }
    (v, w, p)
}

/// 1 − √(1 − |Γ|): the largest fraction of a distance that an affine shear of strain Γ in the
/// xz plane removes (see `Geom::approach_bound`), written without the cancellation of the
/// difference; infinite from |Γ| = 1 (a rebuild is then due whatever the displacements).
fn shear_closing(strain: f64) -> f64 {
    let g = strain.abs();
    if g < 1.0 {
        g / (1.0 + (1.0 - g).sqrt())
    } else {
        f64::INFINITY
    }
}

/// The squared displacement of a grain at `p` from its position `q` at the last rebuild,
/// relative to the reference shear flow of strain `ref_strain` about height `z0`.
#[inline(always)]
fn displacement2(p: [f64; 3], q: [f64; 3], ref_strain: f64, z0: f64) -> f64 {
    let d = [
        p[0] - q[0] - ref_strain * (q[2] - z0),
        p[1] - q[1],
        p[2] - q[2],
    ];
    dot(d, d)
}

/// The larger of `m` and `x`: a plain comparison (one `maxsd`), not `f64::max`, whose NaN rules
/// put four instructions on the chain that links every grain to the previous one. A NaN `x` is
/// passed over, whatever the order of the grains.
#[inline(always)]
fn max_plain(m: f64, x: f64) -> f64 {
    if x > m {
        x
    } else {
        m
    }
}

fn permute<T: Copy>(v: &mut [T], perm: &[u32]) {
    let old: Vec<T> = perm.iter().map(|&k| v[k as usize]).collect();
    v[..old.len()].copy_from_slice(&old);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// The largest displacement of the frozen grains relative to the reference shear, taken
    /// from their lowest and highest heights, is the per-grain loop's maximum to the bit.
    /// Two grains of radius R sheared affinely in the xz plane, their centres at 45° (the
    /// orientation an affine shear closes fastest), each pushed towards the other by `push`:
    /// the distance at strain Γ.
    fn sheared_distance(d0: f64, strain: f64, push: f64) -> f64 {
        let h = d0 / 2f64.sqrt();
        // Δ = (h, 0, −h): the shear adds Γ Δz = −Γ h to Δx.
        let dx = h - strain * h;
        (dx * dx + h * h).sqrt() - 2.0 * push
    }

    #[test]
    fn the_rebuild_test_and_the_approach_bound_cover_the_worst_affine_approach() {
        let (r, skin) = (5e-4, 1e-4);
        let geom = Geom {
            lx: 1.0,
            ly: 1.0,
            halo: 2.0 * r + skin,
            skin,
            n_dom: 1,
        };
        // Tightness: where the test fires, the worst pair's gap in units of the skin is below
        // this. The bound drops Γ² Δz² ≥ 0, ~Γ²/4 of D, small at the strains of a shear cell's
        // rebuild (Γ ~ 0.01, `push` ~ 0.45 skin) and ~8% of the skin at Γ ~ 0.17 (no push); the
        // bound before, |Γ| (2R + 2m), fired at a gap of 46% of the skin without a push.
        for (push, tight) in [(0.0, 0.1), (0.3 * skin, 0.05), (0.45 * skin, 0.005)] {
            // `push` is each grain's displacement: m = push, m² = push².
            let m2 = push * push;
            let mut first_rebuild = None;
            for k in 0..=20_000 {
                let strain = 0.3 * f64::from(k) / 20_000.0;
                // A pair not listed (at the halo): the test must fire before it touches.
                let unlisted = sheared_distance(geom.halo, strain, push);
                let due = geom.must_rebuild(m2, strain);
                assert!(
                    unlisted >= 2.0 * r || due,
                    "missed at Γ = {strain}, push {push}"
                );
                if due && first_rebuild.is_none() {
                    first_rebuild = Some(unlisted);
                }
                // Listed pairs at every gap below the skin: never closer than the bound says.
                for gap in [0.0, 0.25 * skin, 0.5 * skin, 0.99 * skin] {
                    let d0 = 2.0 * r + gap;
                    let closed = d0 - sheared_distance(d0, strain, push);
                    assert!(
                        closed <= geom.approach_bound(m2, strain) * (1.0 + 1e-12),
                        "gap {gap:e}, Γ = {strain}: closed {closed:e}"
                    );
                }
            }
            let at = first_rebuild.expect("the test never fired");
            let gap = (at - 2.0 * r) / skin;
            assert!(gap < tight, "push {push:e}: fired at a gap of {gap} skin");
        }
    }

    #[test]
    fn the_rigid_grains_displacement_bound_covers_every_grain_and_is_tight() {
        // A top wall of 300 rigid grains at heights 5.5–6.5 mm in a 20 mm box, moving along x
        // at ~0.4 m/s and breathing along z (pressure control) for 3000 steps of 2 µs, with a
        // reference shear that nearly follows it: the bound every member computes from the
        // body's motion must cover each grain's own rounded displacement, and stay within
        // the rounding of it. (Without its rounding allowance it fails at the first step.)
        let geom = Geom {
            lx: 0.02,
            ly: 0.02,
            halo: 2.3e-3,
            skin: 2.5e-4,
            n_dom: 1,
        };
        let mut rng = SplitMix64::new(11);
        let q: Vec<[f64; 3]> = (0..300)
            .map(|_| {
                [
                    rng.range(0.0, geom.lx),
                    rng.range(0.0, geom.ly),
                    rng.range(5.5e-3, 6.5e-3),
                ]
            })
            .collect();
        let z = q.iter().map(|p| p[2]);
        let mut st = StepState {
            ref_rate: 63.0,
            ref_z0: 0.4e-3,
            rigid_z: [
                z.clone().fold(f64::INFINITY, f64::min),
                z.fold(f64::NEG_INFINITY, f64::max),
            ],
            ..StepState::new(None, Slabs::even(geom.lx, 1, 2.0 * geom.halo))
        };
        let dt = 2e-6;
        let mut p = q.clone();
        let mut widest = 0.0f64;
        for k in 0..3000 {
            let v = [
                0.38 + 0.02 * (k as f64 * 0.01).sin(),
                0.0,
                1e-3 * (rng.uniform() - 0.5),
            ];
            st.advance_clocks(v, dt);
            let mut exact = 0.0f64;
            for (p, q) in p.iter_mut().zip(&q) {
                *p = rigid_drift(*p, v, dt);
                exact = exact.max(displacement2(*p, *q, st.ref_strain, st.ref_z0));
            }
            let bound = st.rigid_disp2(&geom);
            assert!(bound >= exact, "step {k}: bound {bound} < exact {exact}");
            widest = widest.max(bound.sqrt() - exact.sqrt());
        }
        // The displacement grew to ~0.1 mm; the bound is above it by the rounding allowance
        // only (ε ≈ 2·10⁻¹⁴ m here), never by a physical distance.
        assert!(
            widest > 0.0 && widest < 1e-13,
            "bound too loose by {widest} m"
        );
    }

    #[test]
    fn frozen_grains_displacement_from_their_extreme_heights_is_exact() {
        let mut rng = SplitMix64::new(3);
        let mut d = Domain::default();
        // Mobile grains first, as `spatial_sort` leaves them.
        for id in (0..200u32)
            .filter(|id| id % 3 == 0)
            .chain((0..200).filter(|id| id % 3 != 0))
        {
            // Mobile grains in the middle, frozen ones above and below: the frozen set the
            // maximum.
            let kind = if id % 3 == 0 {
                Kind::Mobile
            } else {
                Kind::Frozen
            };
            let z = if kind == Kind::Mobile {
                rng.range(2e-3, 3e-3)
            } else {
                rng.range(-1e-3, 6e-3)
            };
            let pos = [rng.range(0.0, 0.02), rng.range(0.0, 0.02), z];
            let vel = [rng.range(-0.1, 0.1), 0.0, 0.0];
            d.push_owned(id, kind, 5e-4, 1.0, 1.0, pos, vel, [0.0; 3]);
        }
        let (dt, z0) = (2e-6, 1.7e-3);
        let mut frozen_z = [f64::INFINITY, f64::NEG_INFINITY];
        for i in 0..d.n_owned {
            if d.kind[i] == Kind::Frozen {
                frozen_z = [frozen_z[0].min(d.pos[i][2]), frozen_z[1].max(d.pos[i][2])];
            }
        }
        for ref_strain in [0.0, 1e-4, -3e-3, 0.7] {
            let mut per_grain = Domain {
                frozen_z: None,
                ..d.clone_state()
            };
            let mut extremes = Domain {
                frozen_z: Some(frozen_z),
                ..d.clone_state()
            };
            let a = per_grain.drift(dt, [0.0; 3], ref_strain, z0);
            let b = extremes.drift(dt, [0.0; 3], ref_strain, z0);
            assert_eq!(a.to_bits(), b.to_bits(), "γ = {ref_strain}");
            // Not vacuous: without the frozen grains the maximum is smaller.
            let mut mobile_only = Domain {
                frozen_z: Some([f64::INFINITY, f64::NEG_INFINITY]),
                ..d.clone_state()
            };
            let c = mobile_only.drift(dt, [0.0; 3], ref_strain, z0);
            assert!(
                ref_strain == 0.0 || a > c,
                "γ = {ref_strain}: {a:e} vs {c:e}"
            );
        }
    }

    /// Passing over the chunks known to be apart (`approach_bound`, `chunk_gap`) changes no
    /// bit of a sheared cell's trajectory, on one slab and on two, with the reference shear
    /// flow that the bound's affine term covers; and it does pass over chunks.
    #[test]
    fn passing_over_apart_chunks_changes_no_bit() {
        let (cfg0, ps, rigid) = crate::shear::sheared_small_cell();
        let run = |threads: usize, pass_over: bool| {
            let cfg = EngineConfig {
                threads,
                ..cfg0.clone()
            };
            let ps = ps.clone();
            let friction = crate::contact::ConstantFriction(0.5);
            let mut eng = Engine::new(cfg, friction, ps, Some(rigid)).unwrap();
            eng.set_reference_shear(40.0, 0.0).unwrap();
            eng.state.pass_over_apart = pass_over;
            let count = |e: &Engine<_>| -> u64 {
                e.with_view(|d| d.iter().map(|d| d.chunks_passed_over).sum())
            };
            // (Construction computes the first forces with the default, passing over.)
            let before = count(&eng);
            eng.run(1500).unwrap();
            let passed = count(&eng) - before;
            let bits: Vec<u64> = eng
                .particles()
                .iter()
                .flat_map(|p| p.pos.into_iter().chain(p.vel).chain(p.omega))
                .map(f64::to_bits)
                .collect();
            (bits, passed, eng.rebuild_count())
        };
        for threads in [1, 2] {
            let (with, passed, rebuilds) = run(threads, true);
            let (without, none, _) = run(threads, false);
            assert!(
                rebuilds > 3 && passed > 1000,
                "{rebuilds} rebuilds, {passed} chunks"
            );
            assert_eq!(none, 0);
            assert!(
                with == without,
                "{threads} threads: the trajectories differ"
            );
        }
    }

    /// The neighbour search gives the same pair list with its candidates tested four at a
    /// time in portable lanes as in AVX2 registers (the debug assertion in `build_pairs_with`
    /// checks each against the scalar test on the path this CPU takes).
    #[test]
    fn pair_search_is_the_same_with_portable_and_avx2_lanes() {
        let mut rng = SplitMix64::new(5);
        let mut d = Domain::default();
        let l = 6e-3;
        for id in 0..150u32 {
            let kind = if id % 5 == 0 {
                Kind::Frozen
            } else {
                Kind::Mobile
            };
            let pos = [rng.range(0.0, l), rng.range(0.0, l), rng.range(0.0, 3e-3)];
            let r = rng.range(4.5e-4, 5.5e-4);
            d.push_owned(id, kind, r, 1.0, 1.0, pos, [0.0; 3], [0.0; 3]);
        }
        (d.x0, d.x1) = (0.0, l);
        let geom = Geom {
            lx: l,
            ly: l,
            halo: 1.2e-3,
            skin: 1e-4,
            n_dom: 1,
        };
        d.build_pairs_with::<lanes::V<4>>(&geom);
        let portable = (d.pair_ab.clone(), d.pair_touch.clone());
        let touching = (0..portable.0.len()).filter(|&p| portable.1.get(p)).count();
        assert!(portable.0.len() > 100 && touching > 10 && touching < portable.0.len());
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            unsafe { d.build_pairs_avx2(&geom) };
            assert_eq!((d.pair_ab.clone(), d.pair_touch.clone()), portable);
        }
    }

    impl Domain {
        /// The owned state a drift reads and writes.
        fn clone_state(&self) -> Domain {
            Domain {
                n_owned: self.n_owned,
                n_mobile: self.n_mobile,
                id: self.id.clone(),
                kind: self.kind.clone(),
                rad: self.rad.clone(),
                inv_m: self.inv_m.clone(),
                inv_i: self.inv_i.clone(),
                pos: self.pos.clone(),
                vel: self.vel.clone(),
                omg: self.omg.clone(),
                ft: self.ft.clone(),
                pos0: self.pos0.clone(),
                ..Domain::default()
            }
        }
    }
}
