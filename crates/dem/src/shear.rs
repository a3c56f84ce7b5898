//! The pressure-imposed plane-shear rheometer of the paper's Section 7.
//!
//! A layer of grains between two rough walls, periodic in x and y. The bottom wall is frozen;
//! the top wall is a rigid body (mass = the sum of its grains' masses) moving at U along x and
//! free along z under the imposed pressure P. Each wall is a square lattice of grains of the
//! mean diameter (a close layer that no grain can slip through) under a rough layer of
//! randomly placed polydisperse grains. See `docs/dem.md` for every choice made here.
//!
//! * [`compact`] builds and compresses a random packing under P (depends only on the pressure,
//!   the diameter, the cell, the polydispersity and the seed).
//! * [`shear`] shears a copy of it at the speed giving the requested inertial number and
//!   measures μ, φ, the velocity profile, the mean μ_p and the contact statistics of Appendix A.

use std::sync::Arc;

use crate::contact::{CoatedFriction, ConstantFriction, ContactFriction, ContactLaw, Material};
use crate::engine::{Engine, EngineConfig, Kind, Particle, RigidBody};
use crate::error::{in_range, non_negative, positive, DemError};
use crate::exchange::Exchange;
use crate::rng::SplitMix64;

/// Default [`ShearConfig::ramp_strain`].
pub const SHEAR_RAMP_STRAIN: f64 = 0.1;

/// The friction law of the contacts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrictionModel {
    /// A constant μ_p.
    Constant(f64),
    /// The coated-grain law, eq. (8) at each contact's eq. (13), with P* = P / (P/P*).
    Coated {
        /// μ_dry, μ_lub∞, ΔL.
        law: sweep_physics::FrictionLaw,
        /// P/P* of the point.
        p_over_pstar: f64,
        /// b̃ = b/B.
        b_tilde: f64,
    },
}

/// Optional adhesion between grains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cohesion {
    /// Pull-off force F_c (N): a constant attraction between touching grains.
    pub pull_off_n: f64,
}

/// Settings of one shear point (SI units; lengths of the cell in mean diameters d).
#[derive(Clone, Debug, PartialEq)]
pub struct ShearConfig {
    /// Imposed pressure P (Pa).
    pub pressure_pa: f64,
    /// Mean grain diameter d (m).
    pub diameter_m: f64,
    /// Cell length along x, in d.
    pub cell_x_d: f64,
    /// Cell length along y, in d.
    pub cell_y_d: f64,
    /// Thickness of the flowing layer at rest, in d (sets the number of flowing grains).
    pub height_d: f64,
    /// Half-width of the uniform diameter distribution: d_i ∈ [d(1−p), d(1+p)].
    pub polydispersity: f64,
    /// Requested inertial number I = γ̇ d / √(P/ρ_g).
    pub inertial_number: f64,
    /// Strain before any steady-state test.
    pub min_strain: f64,
    /// Largest strain of the shear stage; a point not steady by then reports `steady = false`.
    pub strain_budget: f64,
    /// Averaging window (strain) of the measurements and of the steady-state test.
    pub window_strain: f64,
    /// Seed of the packing.
    pub seed: u64,
    /// Worker threads of the engine.
    pub threads: usize,
    /// μ_p of the contacts during shear.
    pub friction: FrictionModel,
    /// Optional adhesion.
    pub cohesion: Option<Cohesion>,
    /// Grain density ρ_g (kg m⁻³).
    pub density: f64,
    /// Grain material (E, ν, e).
    pub material: Material,
    /// Time step as a fraction of the Rayleigh time of the smallest grain (0.05: 1.95 µs for
    /// d = 1 mm, p = 0.1).
    pub dt_over_rayleigh: f64,
    /// Verlet skin, in d.
    pub skin_d: f64,
    /// Strain over which the shear speed ramps up from a quarter of its target (0.1; 0 starts
    /// at full speed). Part of the transient that `min_strain` discards.
    pub ramp_strain: f64,
    /// Largest overlap tolerated during shear, as a fraction of the smaller diameter (0.05).
    /// Above I ≈ 0.3 the impacts of these soft grains (E = 10⁷ Pa, U up to ~1.5 m s⁻¹) reach
    /// 5% of d; a larger limit lets such points run, with Hertz used beyond its small-strain range.
    pub max_overlap: f64,
}

impl Default for ShearConfig {
    fn default() -> Self {
        ShearConfig {
            pressure_pa: 1000.0,
            diameter_m: 1e-3,
            cell_x_d: 20.0,
            cell_y_d: 20.0,
            height_d: 6.0,
            polydispersity: 0.1,
            inertial_number: 0.1,
            min_strain: 2.0,
            strain_budget: 10.0,
            window_strain: 2.0,
            seed: 1,
            threads: 1,
            friction: FrictionModel::Constant(0.5),
            cohesion: None,
            density: 2500.0,
            material: Material::default(),
            dt_over_rayleigh: 0.05,
            skin_d: 0.1,
            ramp_strain: SHEAR_RAMP_STRAIN,
            max_overlap: 0.05,
        }
    }
}

impl ShearConfig {
    /// The same cell with the time step set to `dt_s` (s), expressed as the fraction of the
    /// smallest grain's Rayleigh time that `dt_over_rayleigh` holds (and is validated as).
    /// The benchmark uses it to take the peer's time step (2 µs, `scripts/lammps/in.shear_bench`),
    /// so that both codes take the same number of steps per unit strain.
    pub fn with_time_step(mut self, dt_s: f64) -> Self {
        let r_min = 0.5 * self.diameter_m * (1.0 - self.polydispersity);
        self.dt_over_rayleigh = dt_s / self.material.rayleigh_time(r_min, self.density);
        self
    }
}

/// Constant μ_p used while compacting (the packing must not depend on the point's friction;
/// 0.3 lies between the two branches studied, μ_p = 0.05 and 0.5).
pub const COMPACTION_MU_P: f64 = 0.3;

/// A compacted packing: the state after compaction under P, with its provenance.
#[derive(Clone, Debug, PartialEq)]
pub struct Packing {
    /// All grains, ordered by id: bottom lattice, bottom rough layer, flowing grains, top rough
    /// layer, top lattice.
    pub particles: Vec<Particle>,
    /// Number of flowing grains.
    pub n_flowing: usize,
    /// Ids of the bottom rough layer.
    pub bottom_rough: std::ops::Range<u32>,
    /// Ids of the top rough layer.
    pub top_rough: std::ops::Range<u32>,
    /// Ids of the flowing grains.
    pub flowing: std::ops::Range<u32>,
    /// Mass of the top wall (kg).
    pub wall_mass: f64,
    /// Box lengths (m).
    pub box_xy: [f64; 2],
    /// Gap h between the mean centres of the two rough layers (m).
    pub gap_m: f64,
    /// Volume fraction of the central slab after compaction.
    pub phi: f64,
    /// Time step used (s).
    pub dt: f64,
    /// Steps of the compaction.
    pub steps: u64,
    /// (pressure, diameter, cell x, cell y, height, polydispersity, seed) it was built for.
    pub key: ([f64; 6], u64),
}

/// Result of the fit of eq. (S2) to the distribution of V d² √(ρ_g P)/F_n over contacts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactFit {
    /// α of eq. (S2).
    pub alpha: f64,
    /// β of eq. (S2).
    pub beta: f64,
    /// Scale 𝓛_max of eq. (S2) in units of V d² √(ρ_g P)/F_n, i.e. 𝓕(I) of eq. (S3)
    /// (the mode of the density itself is (β−1)^{−1/β} times this).
    pub peak: f64,
}

/// The velocity Vᵢ of a contact entering x = Vᵢ d² √(ρ_g P)/F_nᵢ (Appendix A, eq. S2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ContactSpeed {
    /// |v_t|: slip speed of the two contact points in the tangent plane, rotation included —
    /// the sliding velocity Vᵢ of eq. (13) that the engine feeds to μ_p.
    Sliding,
    /// |v_c| = √(v_n² + |v_t|²): the full relative velocity of the contact points (normal and
    /// tangential, rotation included).
    ContactPoint,
    /// |v_a − v_b|: relative velocity of the two centres, rotation ignored.
    Centres,
    /// |v_a − v_b − v_n n|: tangential part of the centres' relative velocity, rotation
    /// ignored (what `compute pair/local` reports as v_t for LAMMPS's `gran/*/history` styles).
    CentresTangential,
}

/// Every speed sampled, in the order of [`CONTACT_DEFINITIONS`].
pub const CONTACT_SPEEDS: [ContactSpeed; 4] = [
    ContactSpeed::Sliding,
    ContactSpeed::ContactPoint,
    ContactSpeed::Centres,
    ContactSpeed::CentresTangential,
];

/// Every normal force sampled, in the order of [`CONTACT_DEFINITIONS`].
pub const CONTACT_FORCES: [ContactNormalForce; 2] =
    [ContactNormalForce::Elastic, ContactNormalForce::Total];

/// The normal force F_nᵢ of a contact entering the statistic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ContactNormalForce {
    /// Hertz elastic force (4/3) E* √R* δ^{3/2} — the F_n the engine feeds to μ_p.
    Elastic,
    /// Elastic plus viscous damping, floored at 0 (the force that caps the tangential force,
    /// LAMMPS's `Fncrit`). A separating contact with no compressive force has x = ∞ (overflow).
    Total,
}

/// One definition of the per-contact statistic x = V d² √(ρ_g P)/F_n.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ContactDefinition {
    /// Which velocity.
    pub speed: ContactSpeed,
    /// Which normal force.
    pub force: ContactNormalForce,
}

/// Every definition sampled (each speed of [`CONTACT_SPEEDS`] with each force of
/// [`CONTACT_FORCES`]); [`ShearMeasurement::contact_stats`] follows this order, twice.
pub const CONTACT_DEFINITIONS: [ContactDefinition; 8] = [
    ContactDefinition {
        speed: ContactSpeed::Sliding,
        force: ContactNormalForce::Elastic,
    },
    ContactDefinition {
        speed: ContactSpeed::Sliding,
        force: ContactNormalForce::Total,
    },
    ContactDefinition {
        speed: ContactSpeed::ContactPoint,
        force: ContactNormalForce::Elastic,
    },
    ContactDefinition {
        speed: ContactSpeed::ContactPoint,
        force: ContactNormalForce::Total,
    },
    ContactDefinition {
        speed: ContactSpeed::Centres,
        force: ContactNormalForce::Elastic,
    },
    ContactDefinition {
        speed: ContactSpeed::Centres,
        force: ContactNormalForce::Total,
    },
    ContactDefinition {
        speed: ContactSpeed::CentresTangential,
        force: ContactNormalForce::Elastic,
    },
    ContactDefinition {
        speed: ContactSpeed::CentresTangential,
        force: ContactNormalForce::Total,
    },
];

/// The definition reported as [`ShearMeasurement::contact_fit`]: the sliding speed and the
/// elastic normal force, i.e. exactly the Vᵢ and F_nᵢ of eq. (13) at which the engine
/// evaluates μ_p, so that the distribution is that of the 𝓛ᵢ entering eq. (S1).
pub const PRIMARY_CONTACT_DEFINITION: ContactDefinition = CONTACT_DEFINITIONS[0];

/// The histogram of x = v/f that independent v and f with the given histograms would give
/// (v = V/√(P/ρ_g), f = F_n/(P d²), both binned with [`contact_bin`]), scaled to the number of
/// v samples: the distribution of 𝓛 "reconstructed from the distribution of contact sliding
/// velocity and normal forces" (paper, Fig. 7) if V and F_n are taken as uncorrelated.
/// The difference of two bin centres falls on a bin edge of x; its weight is split evenly
/// between the two bins that share that edge.
pub fn marginal_product(speed: &[u64], force: &[u64]) -> Vec<u64> {
    let mut out = vec![0.0f64; CONTACT_HIST_LEN];
    let nf: u64 = force.iter().sum();
    if nf == 0 || speed.len() != CONTACT_HIST_LEN || force.len() != CONTACT_HIST_LEN {
        return vec![0; CONTACT_HIST_LEN];
    }
    let over = CONTACT_HIST_LEN - 1;
    for (i, &hv) in speed.iter().enumerate() {
        if hv == 0 {
            continue;
        }
        for (j, &hf) in force.iter().enumerate() {
            if hf == 0 {
                continue;
            }
            let w = hv as f64 * hf as f64 / nf as f64;
            // Under/overflow of v or f: x = v/f under/overflows (v overflow or f underflow →
            // x overflow; v underflow or f overflow → x underflow; v over with f over: over).
            if i == over || j == 0 {
                out[over] += w;
            } else if i == 0 || j == over {
                out[0] += w;
            } else {
                // log10 x = (i − j)/10: the lower edge of x bin i − j + 91.
                let k = i as i64 - j as i64 + 91;
                for kk in [k - 1, k] {
                    let kk = kk.clamp(0, over as i64) as usize;
                    out[kk] += 0.5 * w;
                }
            }
        }
    }
    out.into_iter().map(|c| c.round() as u64).collect()
}

/// Number of bins of the contact histograms: bin 0 is the underflow (x < 10⁻⁹, including
/// x = 0), bins 1..=120 are log-spaced, 10 per decade from 10⁻⁹ to 10³, the last one is the
/// overflow (x ≥ 10³, including x = ∞).
pub const CONTACT_HIST_LEN: usize = HIST_BINS + 2;

/// Edges [lo, hi) of the log-spaced bin `k` (1..=120) of the contact histograms.
pub fn contact_bin_edges(k: usize) -> (f64, f64) {
    let lo = 10f64.powf(HIST_DECADES_LO as f64 + (k - 1) as f64 / HIST_BINS_PER_DECADE as f64);
    (lo, lo * 10f64.powf(1.0 / HIST_BINS_PER_DECADE as f64))
}

/// The histogram bin of x (see [`CONTACT_HIST_LEN`]).
pub fn contact_bin(x: f64) -> usize {
    if x.is_nan() || x <= 0.0 {
        return 0;
    }
    if x.is_infinite() {
        return HIST_BINS + 1;
    }
    let lb = (x.log10() - HIST_DECADES_LO as f64) * HIST_BINS_PER_DECADE as f64;
    if lb < 0.0 {
        0
    } else {
        ((lb as usize) + 1).min(HIST_BINS + 1)
    }
}

/// The distribution over flowing–flowing contacts of one definition of x, summed over the
/// averaging window, and its fit to eq. (S2).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactStatistic {
    /// What x is.
    pub definition: ContactDefinition,
    /// `false`: the distribution over contacts of x itself; `true`: the one rebuilt from the
    /// separate distributions of V and F_n as if they were independent ([`marginal_product`]).
    pub marginal_product: bool,
    /// Counts per bin ([`contact_bin`], [`contact_bin_edges`]); length [`CONTACT_HIST_LEN`].
    pub counts: Vec<u64>,
    /// Fit of eq. (S2), when enough contacts were sampled.
    pub fit: Option<ContactFit>,
}

/// Velocities and forces of one contact, recomputed from the two grains' states with the
/// engine's conventions (normal n from b to a; lever arms r − δ/2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactKinematics {
    /// Overlap δ (m).
    pub overlap: f64,
    /// v_n = (v_a − v_b)·n (m s⁻¹, < 0 on approach).
    pub normal_speed: f64,
    /// |v_t| (m s⁻¹): tangential slip speed of the contact points.
    pub sliding_speed: f64,
    /// |v_c| (m s⁻¹): full relative velocity of the contact points.
    pub contact_point_speed: f64,
    /// |v_a − v_b| (m s⁻¹).
    pub centre_speed: f64,
    /// |v_a − v_b − v_n n| (m s⁻¹).
    pub centre_tangential_speed: f64,
    /// Hertz elastic normal force (N).
    pub elastic_force: f64,
    /// Elastic plus damping normal force, floored at 0 (N).
    pub total_force: f64,
}

impl ContactKinematics {
    /// x = V d² √(ρ_g P)/F_n of a definition; `x_scale` = d² √(ρ_g P). ∞ when F_n = 0.
    pub fn statistic(&self, def: ContactDefinition, x_scale: f64) -> f64 {
        let f = self.force(def.force);
        if f > 0.0 {
            self.speed(def.speed) * x_scale / f
        } else {
            f64::INFINITY
        }
    }

    /// The speed V of a definition (m s⁻¹).
    pub fn speed(&self, speed: ContactSpeed) -> f64 {
        match speed {
            ContactSpeed::Sliding => self.sliding_speed,
            ContactSpeed::ContactPoint => self.contact_point_speed,
            ContactSpeed::Centres => self.centre_speed,
            ContactSpeed::CentresTangential => self.centre_tangential_speed,
        }
    }

    /// The normal force F_n of a definition (N).
    pub fn force(&self, force: ContactNormalForce) -> f64 {
        match force {
            ContactNormalForce::Elastic => self.elastic_force,
            ContactNormalForce::Total => self.total_force,
        }
    }
}

/// Recomputes a contact's kinematics from the two grains (periodic along x and y with box
/// lengths `box_xy`, m). `None` if they do not overlap. Same formulas as the engine's force
/// loop: v_t = v_r − v_n n − (l_a ω_a + l_b ω_b) × n, F_n = (4/3) E* √(R* δ) δ and
/// F_n,tot = max(F_n − c √(m* k_n) v_n, 0).
pub fn contact_kinematics(
    a: &Particle,
    b: &Particle,
    box_xy: [f64; 2],
    law: &ContactLaw,
) -> Option<ContactKinematics> {
    let mut dx = [
        a.pos[0] - b.pos[0],
        a.pos[1] - b.pos[1],
        a.pos[2] - b.pos[2],
    ];
    for (k, l) in box_xy.iter().enumerate() {
        dx[k] -= l * (dx[k] / l).round();
    }
    let r = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
    let delta = a.radius + b.radius - r;
    if delta.is_nan() || delta <= 0.0 || r == 0.0 {
        return None;
    }
    let n = [dx[0] / r, dx[1] / r, dx[2] / r];
    let vr = [
        a.vel[0] - b.vel[0],
        a.vel[1] - b.vel[1],
        a.vel[2] - b.vel[2],
    ];
    let vn = vr[0] * n[0] + vr[1] * n[1] + vr[2] * n[2];
    let (la, lb) = (a.radius - 0.5 * delta, b.radius - 0.5 * delta);
    let w = [
        la * a.omega[0] + lb * b.omega[0],
        la * a.omega[1] + lb * b.omega[1],
        la * a.omega[2] + lb * b.omega[2],
    ];
    let wxn = [
        w[1] * n[2] - w[2] * n[1],
        w[2] * n[0] - w[0] * n[2],
        w[0] * n[1] - w[1] * n[0],
    ];
    let vt = [
        vr[0] - vn * n[0] - wxn[0],
        vr[1] - vn * n[1] - wxn[1],
        vr[2] - vn * n[2] - wxn[2],
    ];
    let vt2 = vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2];
    let vr2 = vr[0] * vr[0] + vr[1] * vr[1] + vr[2] * vr[2];
    let r_star = a.radius * b.radius / (a.radius + b.radius);
    let kn = 4.0 / 3.0 * law.e_star * (r_star * delta).sqrt();
    let f_ne = kn * delta;
    let inv_m = |m: f64| if m.is_finite() { 1.0 / m } else { 0.0 };
    let m_star = 1.0 / (inv_m(a.mass) + inv_m(b.mass));
    let eta = law.damping * (m_star * kn).sqrt();
    Some(ContactKinematics {
        overlap: delta,
        normal_speed: vn,
        sliding_speed: vt2.sqrt(),
        contact_point_speed: (vn * vn + vt2).sqrt(),
        centre_speed: vr2.sqrt(),
        centre_tangential_speed: (vr2 - vn * vn).max(0.0).sqrt(),
        elastic_force: f_ne,
        total_force: (f_ne - eta * vn).max(0.0),
    })
}

/// What a shear point measured.
#[derive(Clone, Debug, PartialEq)]
pub struct ShearMeasurement {
    /// μ = τ/P from the wall forces, averaged over the window.
    pub mu: f64,
    /// Standard error of μ by block averaging.
    pub mu_stderr: f64,
    /// Volume fraction in the central slab (2d from each rough-layer plane; a third of the gap
    /// in thinner layers).
    pub phi: f64,
    /// Standard error of φ.
    pub phi_stderr: f64,
    /// I from the slope of the measured velocity profile.
    pub i_measured: f64,
    /// R² of the linear fit of the velocity profile (away from the walls).
    pub profile_r2: f64,
    /// Mean μ_p over flowing–flowing contacts.
    pub mu_p_mean: f64,
    /// Total strain ∫ U/h dt of the shear stage.
    pub strain: f64,
    /// Steps of the shear stage.
    pub steps: u64,
    /// All grains including walls.
    pub n_particles: usize,
    /// Flowing grains.
    pub n_flowing: usize,
    /// Whether the steady-state test passed within the strain budget.
    pub steady: bool,
    /// The fit of eq. (S2) for [`PRIMARY_CONTACT_DEFINITION`], when enough contacts were
    /// sampled.
    pub contact_fit: Option<ContactFit>,
    /// The contact statistic for every definition of [`CONTACT_DEFINITIONS`] (same order),
    /// then the same definitions rebuilt from the marginals of V and F_n.
    pub contact_stats: Vec<ContactStatistic>,
    /// Time step (s).
    pub dt: f64,
    /// Mean gap h over the window (m).
    pub gap_m: f64,
    /// Wall-clock-independent cost measure: flowing-grain steps done.
    pub flowing_particle_steps: u64,
}

fn validate(cfg: &ShearConfig) -> Result<(), DemError> {
    positive("pressure_pa", cfg.pressure_pa)?;
    positive("diameter_m", cfg.diameter_m)?;
    in_range("cell_x_d", cfg.cell_x_d, 4.0, 1e4)?;
    in_range("cell_y_d", cfg.cell_y_d, 4.0, 1e4)?;
    in_range("height_d", cfg.height_d, 2.0, 1e4)?;
    in_range("polydispersity", cfg.polydispersity, 0.0, 0.5)?;
    positive("density", cfg.density)?;
    in_range(
        "dt_over_rayleigh",
        cfg.dt_over_rayleigh,
        1e-4,
        crate::contact::MAX_DT_OVER_RAYLEIGH,
    )?;
    in_range("skin_d", cfg.skin_d, 0.01, 1.0)?;
    cfg.material.validate()?;
    if cfg.threads == 0 {
        return Err(DemError::InvalidParameter {
            name: "threads",
            value: 0.0,
            reason: "must be >= 1".into(),
        });
    }
    Ok(())
}

fn validate_shear(cfg: &ShearConfig) -> Result<(), DemError> {
    validate(cfg)?;
    in_range("inertial_number", cfg.inertial_number, 1e-5, 2.0)?;
    non_negative("min_strain", cfg.min_strain)?;
    non_negative("ramp_strain", cfg.ramp_strain)?;
    in_range("max_overlap", cfg.max_overlap, 1e-3, 0.25)?;
    positive("window_strain", cfg.window_strain)?;
    positive("strain_budget", cfg.strain_budget)?;
    if cfg.strain_budget < cfg.min_strain + cfg.window_strain {
        return Err(DemError::InvalidParameter {
            name: "strain_budget",
            value: cfg.strain_budget,
            reason: format!(
                "must be >= min_strain + window_strain = {}",
                cfg.min_strain + cfg.window_strain
            ),
        });
    }
    match cfg.friction {
        FrictionModel::Constant(m) => {
            non_negative("friction.constant", m)?;
        }
        FrictionModel::Coated {
            law,
            p_over_pstar,
            b_tilde,
        } => {
            law.validate()?;
            positive("p_over_pstar", p_over_pstar)?;
            non_negative("b_tilde", b_tilde)?;
        }
    }
    if let Some(c) = cfg.cohesion {
        positive("cohesion.pull_off_n", c.pull_off_n)?;
    }
    Ok(())
}

fn packing_key(cfg: &ShearConfig) -> ([f64; 6], u64) {
    (
        [
            cfg.pressure_pa,
            cfg.diameter_m,
            cfg.cell_x_d,
            cfg.cell_y_d,
            cfg.height_d,
            cfg.polydispersity,
        ],
        cfg.seed,
    )
}

fn time_step(cfg: &ShearConfig) -> f64 {
    let r_min = 0.5 * cfg.diameter_m * (1.0 - cfg.polydispersity);
    cfg.dt_over_rayleigh * cfg.material.rayleigh_time(r_min, cfg.density)
}

fn sphere_mass(r: f64, rho: f64) -> f64 {
    rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

/// Periodic-in-xy hash grid for random sequential addition.
struct Rsa {
    lx: f64,
    ly: f64,
    cs: f64,
    nx: usize,
    ny: usize,
    z0: f64,
    nz: usize,
    cells: Vec<Vec<usize>>,
    spheres: Vec<([f64; 3], f64)>,
}

impl Rsa {
    fn new(lx: f64, ly: f64, z0: f64, z1: f64, cs: f64) -> Self {
        let nx = ((lx / cs).floor() as usize).max(1);
        let ny = ((ly / cs).floor() as usize).max(1);
        let nz = (((z1 - z0) / cs).ceil() as usize).max(1) + 2;
        Rsa {
            lx,
            ly,
            cs,
            nx,
            ny,
            z0,
            nz,
            cells: vec![Vec::new(); nx * ny * nz],
            spheres: Vec::new(),
        }
    }
    fn cell(&self, p: [f64; 3]) -> (usize, usize, usize) {
        let ix = ((p[0] / self.lx * self.nx as f64).floor() as isize).rem_euclid(self.nx as isize)
            as usize;
        let iy = ((p[1] / self.ly * self.ny as f64).floor() as isize).rem_euclid(self.ny as isize)
            as usize;
        let iz = (((p[2] - self.z0) / self.cs).floor() as isize + 1).clamp(0, self.nz as isize - 1)
            as usize;
        (ix, iy, iz)
    }
    fn fits(&self, p: [f64; 3], r: f64) -> bool {
        let (ix, iy, iz) = self.cell(p);
        for dx in -1isize..=1 {
            for dy in -1isize..=1 {
                for dz in -1isize..=1 {
                    let jz = iz as isize + dz;
                    if jz < 0 || jz >= self.nz as isize {
                        continue;
                    }
                    let jx = (ix as isize + dx).rem_euclid(self.nx as isize) as usize;
                    let jy = (iy as isize + dy).rem_euclid(self.ny as isize) as usize;
                    for &k in &self.cells[(jx * self.ny + jy) * self.nz + jz as usize] {
                        let (q, rq) = self.spheres[k];
                        let mut d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                        d[0] -= self.lx * (d[0] / self.lx).round();
                        d[1] -= self.ly * (d[1] / self.ly).round();
                        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < (r + rq) * (r + rq) {
                            return false;
                        }
                    }
                }
            }
        }
        true
    }
    fn add(&mut self, p: [f64; 3], r: f64) {
        let (ix, iy, iz) = self.cell(p);
        self.cells[(ix * self.ny + iy) * self.nz + iz].push(self.spheres.len());
        self.spheres.push((p, r));
    }
}

/// Builds the walls and a loose random packing, then compresses it under P (constant μ_p =
/// [`COMPACTION_MU_P`], top-wall speed capped at 0.5 √(P/ρ_g)) until the wall is at rest, the
/// wall force balances P A within 1% and the grains' kinetic energy is negligible.
pub fn compact(cfg: &ShearConfig) -> Result<Packing, DemError> {
    compact_on(cfg, None)
}

/// [`compact`] with the engine spread over the ranks of `exchange` (every rank calls it with the
/// same arguments and gets the same packing; see [`Engine::new_distributed`]).
pub fn compact_on(
    cfg: &ShearConfig,
    exchange: Option<Arc<dyn Exchange>>,
) -> Result<Packing, DemError> {
    validate(cfg)?;
    let d = cfg.diameter_m;
    let p = cfg.polydispersity;
    let rho = cfg.density;
    let (lx, ly) = (cfg.cell_x_d * d, cfg.cell_y_d * d);
    let area = lx * ly;
    let mut rng = SplitMix64::new(cfg.seed);
    let mut parts: Vec<Particle> = Vec::new();
    let mut push = |parts: &mut Vec<Particle>, r: f64, pos: [f64; 3], kind: Kind| {
        let id = parts.len() as u32;
        parts.push(Particle {
            id,
            radius: r,
            mass: sphere_mass(r, rho),
            pos,
            vel: [0.0; 3],
            omega: [0.0; 3],
            kind,
        });
        id
    };
    let nlx = cfg.cell_x_d.round().max(1.0) as usize;
    let nly = cfg.cell_y_d.round().max(1.0) as usize;
    let lattice =
        |parts: &mut Vec<Particle>,
         z: f64,
         kind: Kind,
         push: &mut dyn FnMut(&mut Vec<Particle>, f64, [f64; 3], Kind) -> u32| {
            for i in 0..nlx {
                for j in 0..nly {
                    let pos = [
                        (i as f64 + 0.5) * lx / nlx as f64,
                        (j as f64 + 0.5) * ly / nly as f64,
                        z,
                    ];
                    push(parts, 0.5 * d, pos, kind);
                }
            }
        };
    // Bottom wall: lattice at z = 0, rough layer with centres in [0.6, 0.9] d.
    lattice(&mut parts, 0.0, Kind::Frozen, &mut push);
    let draw_r = |rng: &mut SplitMix64| 0.5 * d * (1.0 + p * (2.0 * rng.uniform() - 1.0));
    let rough_layer = |rng: &mut SplitMix64, z_lo: f64, z_hi: f64| -> Vec<([f64; 3], f64)> {
        let mut rsa = Rsa::new(lx, ly, z_lo - d, z_hi + d, 1.2 * d);
        let attempts = (40.0 * area / (d * d)) as usize;
        for _ in 0..attempts {
            let r = draw_r(rng);
            let pos = [
                rng.range(0.0, lx),
                rng.range(0.0, ly),
                rng.range(z_lo, z_hi),
            ];
            if rsa.fits(pos, r) {
                rsa.add(pos, r);
            }
        }
        rsa.spheres
    };
    let bottom = rough_layer(&mut rng, 0.6 * d, 0.9 * d);
    let b0 = parts.len() as u32;
    for &(pos, r) in &bottom {
        push(&mut parts, r, pos, Kind::Frozen);
    }
    let bottom_rough = b0..parts.len() as u32;
    // Flowing grains: N = 0.62 A h / ⟨V⟩ (about h thick once compacted), placed by RSA at
    // φ ≈ 0.33 above the bottom rough layer.
    let mean_s3 = if p > 0.0 {
        ((1.0 + p).powi(4) - (1.0 - p).powi(4)) / (8.0 * p)
    } else {
        1.0
    };
    let v_mean = std::f64::consts::PI / 6.0 * d * d * d * mean_s3;
    let n_flow = (0.62 * area * cfg.height_d * d / v_mean).round() as usize;
    let z_lo = 0.9 * d + 0.05 * d;
    let h0 = n_flow as f64 * v_mean / (0.33 * area);
    let z_hi = z_lo + h0;
    let mut rsa = Rsa::new(lx, ly, 0.0, z_hi + 2.0 * d, 1.2 * d);
    for &(pos, r) in &bottom {
        rsa.add(pos, r);
    }
    let f0 = parts.len() as u32;
    let mut tries = 0usize;
    while (parts.len() as u32 - f0) < n_flow as u32 {
        tries += 1;
        if tries > 1000 * n_flow + 100_000 {
            return Err(DemError::InvalidSetup(format!(
                "could not place {n_flow} grains at random (placed {})",
                parts.len() as u32 - f0
            )));
        }
        let r = draw_r(&mut rng);
        let pos = [
            rng.range(0.0, lx),
            rng.range(0.0, ly),
            rng.range(z_lo, z_hi),
        ];
        if rsa.fits(pos, r) {
            rsa.add(pos, r);
            push(&mut parts, r, pos, Kind::Mobile);
        }
    }
    let flowing = f0..parts.len() as u32;
    // Top wall, mirrored: rough centres in [z_t, z_t + 0.3 d], lattice at z_t + 0.9 d.
    let z_t = z_hi + d * (1.0 + p) + 0.05 * d;
    let top = rough_layer(&mut rng, z_t, z_t + 0.3 * d);
    let t0 = parts.len() as u32;
    for &(pos, r) in &top {
        push(&mut parts, r, pos, Kind::Rigid);
    }
    let top_rough = t0..parts.len() as u32;
    lattice(&mut parts, z_t + 0.9 * d, Kind::Rigid, &mut push);
    let wall_mass: f64 = parts
        .iter()
        .filter(|q| q.kind == Kind::Rigid)
        .map(|q| q.mass)
        .sum();
    let masses: Vec<f64> = parts.iter().map(|q| q.mass).collect();

    let dt = time_step(cfg);
    let v_p = (cfg.pressure_pa / rho).sqrt();
    let ecfg = EngineConfig {
        box_x: lx,
        box_y: ly,
        dt,
        skin: cfg.skin_d * d,
        material: cfg.material,
        pull_off: None,
        threads: cfg.threads,
        gravity: [0.0; 3],
        max_overlap: 0.05,
        // Drag time 2 d/√(P/ρ_g) (~3 ms): ~25 collision times, so the compaction stays
        // quasi-static, short enough to bring rattlers to rest quickly.
        drag: v_p / (2.0 * d),
    };
    let rigid = RigidBody {
        mass: wall_mass,
        velocity: [0.0; 3],
        free: [false, false, true],
        external_force: [0.0, 0.0, -cfg.pressure_pa * area],
        max_speed: Some(0.5 * v_p),
    };
    let mut eng = make_engine(
        ecfg,
        ConstantFriction(COMPACTION_MU_P),
        parts,
        rigid,
        exchange,
    )?;
    // Convergence: checked every 1000 steps after the wall has travelled to the packing.
    let m_mean = sphere_mass(0.5 * d, rho) * mean_s3;
    let ke_tol = 1e-4 * 0.5 * m_mean * v_p * v_p * n_flow as f64;
    let max_steps = (400.0 * d / v_p / dt) as u64 + 100_000;
    let mut settled_checks = 0;
    loop {
        eng.run(1000)?;
        let vz = eng.rigid().map(|r| r.velocity[2]).unwrap_or(0.0);
        let fz = eng.rigid_contact_force()[2];
        let ke = eng.kinetic_energy();
        let ok = vz.abs() < 1e-3 * v_p
            && (fz - cfg.pressure_pa * area).abs() < 0.01 * cfg.pressure_pa * area
            && ke < ke_tol;
        settled_checks = if ok { settled_checks + 1 } else { 0 };
        if settled_checks >= 3 {
            break;
        }
        if eng.step_count() > max_steps {
            return Err(DemError::InvalidSetup(format!(
                "compaction did not settle within {max_steps} steps (wall v_z = {vz:e} m/s, F_z/PA = {}, KE = {ke:e} J)",
                fz / (cfg.pressure_pa * area)
            )));
        }
    }
    let steps = eng.step_count();
    let mut particles = eng.particles();
    for q in particles.iter_mut() {
        q.mass = masses[q.id as usize];
        if q.kind == Kind::Rigid {
            q.vel = [0.0; 3];
        }
    }
    let (zb, zt) = rough_planes(&particles, &bottom_rough, &top_rough);
    let m = slab_margin(zt - zb, d);
    let phi = slab_phi(&particles, &flowing, zb + m, zt - m, area);
    Ok(Packing {
        particles,
        n_flowing: n_flow,
        bottom_rough,
        top_rough,
        flowing,
        wall_mass,
        box_xy: [lx, ly],
        gap_m: zt - zb,
        phi,
        dt,
        steps,
        key: packing_key(cfg),
    })
}

/// Distance from each rough-layer plane excluded from the φ slab: 2 d, or a third of the gap
/// in layers thinner than 6 d.
fn slab_margin(gap: f64, d: f64) -> f64 {
    (2.0 * d).min(gap / 3.0)
}

fn rough_planes(
    ps: &[Particle],
    bottom: &std::ops::Range<u32>,
    top: &std::ops::Range<u32>,
) -> (f64, f64) {
    let mean = |r: &std::ops::Range<u32>| {
        let s: f64 = r.clone().map(|i| ps[i as usize].pos[2]).sum();
        s / (r.end - r.start).max(1) as f64
    };
    (mean(bottom), mean(top))
}

/// Volume fraction of the flowing grains in the slab z ∈ [z0, z1] (sphere–slab intersection
/// volumes, summed in id order).
fn slab_phi(ps: &[Particle], flowing: &std::ops::Range<u32>, z0: f64, z1: f64, area: f64) -> f64 {
    if z1 <= z0 {
        return f64::NAN;
    }
    let mut v = 0.0;
    for i in flowing.clone() {
        let q = &ps[i as usize];
        v += sphere_slab_volume(q.pos[2], q.radius, z0, z1);
    }
    v / (area * (z1 - z0))
}

fn slab_pos_phi(
    pos: &[[f64; 3]],
    rad: &[f64],
    flowing: &std::ops::Range<u32>,
    z0: f64,
    z1: f64,
    area: f64,
) -> f64 {
    let mut v = 0.0;
    for i in flowing.clone() {
        v += sphere_slab_volume(pos[i as usize][2], rad[i as usize], z0, z1);
    }
    v / (area * (z1 - z0))
}

/// Volume of the part of a sphere (centre height z, radius r) between the planes z0 < z1.
fn sphere_slab_volume(z: f64, r: f64, z0: f64, z1: f64) -> f64 {
    // V(h) = π h² (3r − h)/3 is the cap of height h below a plane at z − r + h.
    let below = |zp: f64| -> f64 {
        let h = (zp - (z - r)).clamp(0.0, 2.0 * r);
        std::f64::consts::PI * h * h * (3.0 * r - h) / 3.0
    };
    below(z1) - below(z0)
}

/// Block-averaging mean and standard error with `nb` blocks.
fn block_stats(x: &[f64], nb: usize) -> (f64, f64) {
    let n = x.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let nb = nb.min(n).max(1);
    if nb < 2 {
        return (mean, f64::INFINITY);
    }
    let bs = n / nb;
    let means: Vec<f64> = (0..nb)
        .map(|b| x[b * bs..(b + 1) * bs].iter().sum::<f64>() / bs as f64)
        .collect();
    let mb = means.iter().sum::<f64>() / nb as f64;
    let var = means.iter().map(|m| (m - mb) * (m - mb)).sum::<f64>() / (nb - 1) as f64;
    (mean, (var / nb as f64).sqrt())
}

/// Steady-state test on a window: the means of its two halves agree within twice their
/// combined block-averaging standard error (floor `tol`).
fn halves_agree(x: &[f64], tol: f64) -> bool {
    let n = x.len();
    if n < 20 {
        return false;
    }
    let (a, b) = x.split_at(n / 2);
    let (ma, sa) = block_stats(a, 5);
    let (mb, sb) = block_stats(b, 5);
    (ma - mb).abs() <= 2.0 * (sa * sa + sb * sb).sqrt() + tol
}

const HIST_DECADES_LO: i32 = -9;
const HIST_BINS_PER_DECADE: usize = 10;
const HIST_BINS: usize = 12 * HIST_BINS_PER_DECADE;
const PROFILE_BINS: usize = 12;
/// Fixed-point scale of the μ_p sums (integer sums do not depend on the visit order).
const MU_FIXED: f64 = (1u64 << 32) as f64;

/// Histograms of one sample: x for each entry of [`CONTACT_DEFINITIONS`], V/√(P/ρ_g) for each
/// of [`CONTACT_SPEEDS`], F_n/(P d²) for each of [`CONTACT_FORCES`].
#[derive(Clone)]
struct ContactHists {
    joint: [[u64; CONTACT_HIST_LEN]; CONTACT_DEFINITIONS.len()],
    speed: [[u64; CONTACT_HIST_LEN]; CONTACT_SPEEDS.len()],
    force: [[u64; CONTACT_HIST_LEN]; CONTACT_FORCES.len()],
}

impl ContactHists {
    fn new() -> Self {
        ContactHists {
            joint: [[0; CONTACT_HIST_LEN]; CONTACT_DEFINITIONS.len()],
            speed: [[0; CONTACT_HIST_LEN]; CONTACT_SPEEDS.len()],
            force: [[0; CONTACT_HIST_LEN]; CONTACT_FORCES.len()],
        }
    }

    fn add(&mut self, other: &ContactHists) {
        let rows = self
            .joint
            .iter_mut()
            .chain(self.speed.iter_mut())
            .chain(self.force.iter_mut());
        let others = other
            .joint
            .iter()
            .chain(other.speed.iter())
            .chain(other.force.iter());
        for (acc, h) in rows.zip(others) {
            for (a, c) in acc.iter_mut().zip(h) {
                *a += c;
            }
        }
    }
}

/// One sample of the shear stage.
#[derive(Clone)]
struct Sample {
    strain: f64,
    mu: f64,
    phi: f64,
    gap: f64,
    u_over_h: f64,
    profile: [f64; PROFILE_BINS],
    profile_n: [u32; PROFILE_BINS],
    /// One histogram per entry of [`CONTACT_DEFINITIONS`].
    hist: Option<Box<ContactHists>>,
    mu_p_sum: u128,
    mu_p_n: u64,
}

/// Shears a copy of `packing` at the requested inertial number until a steady state is found
/// or the strain budget is spent.
///
/// I is controlled by U = γ̇ h with γ̇ = I √(P/ρ_g)/d and h the measured gap between the
/// mean centres of the rough layers, updated at every sample (every 0.02 strain); the reported
/// I is measured from the velocity profile.
pub fn shear(cfg: &ShearConfig, packing: &Packing) -> Result<ShearMeasurement, DemError> {
    shear_on(cfg, packing, None)
}

/// [`shear`] with the engine spread over the ranks of `exchange` (every rank calls it with the
/// same arguments and gets the same measurement; the same decomposition as `exchange.size()`
/// threads, so the same numbers bit for bit).
pub fn shear_on(
    cfg: &ShearConfig,
    packing: &Packing,
    exchange: Option<Arc<dyn Exchange>>,
) -> Result<ShearMeasurement, DemError> {
    validate_shear(cfg)?;
    if packing.key != packing_key(cfg) {
        return Err(DemError::InvalidSetup(format!(
            "packing was compacted for (P, d, cell x, cell y, height, polydispersity; seed) = {:?}, not {:?}",
            packing.key,
            packing_key(cfg)
        )));
    }
    let p_star = |pp: f64| cfg.pressure_pa / pp;
    match cfg.friction {
        FrictionModel::Constant(m) => run_shear(cfg, packing, ConstantFriction::new(m)?, exchange),
        FrictionModel::Coated {
            law,
            p_over_pstar,
            b_tilde,
        } => {
            let f = CoatedFriction::new(
                law,
                b_tilde,
                cfg.diameter_m,
                cfg.density,
                p_star(p_over_pstar),
            )?;
            run_shear(cfg, packing, f, exchange)
        }
    }
}

/// The engine, local or spread over ranks.
fn make_engine<F: ContactFriction>(
    cfg: EngineConfig,
    friction: F,
    parts: Vec<Particle>,
    rigid: RigidBody,
    exchange: Option<Arc<dyn Exchange>>,
) -> Result<Engine<F>, DemError> {
    match exchange {
        Some(x) => Engine::new_distributed(cfg, friction, parts, Some(rigid), x),
        None => Engine::new(cfg, friction, parts, Some(rigid)),
    }
}

fn run_shear<F: ContactFriction>(
    cfg: &ShearConfig,
    packing: &Packing,
    friction: F,
    exchange: Option<Arc<dyn Exchange>>,
) -> Result<ShearMeasurement, DemError> {
    let d = cfg.diameter_m;
    let rho = cfg.density;
    let pres = cfg.pressure_pa;
    let [lx, ly] = packing.box_xy;
    let area = lx * ly;
    let v_p = (pres / rho).sqrt();
    let gamma_dot = cfg.inertial_number * v_p / d;
    let dt = packing.dt;
    let (zb0, zt0) = rough_planes(
        &packing.particles,
        &packing.bottom_rough,
        &packing.top_rough,
    );
    let mut h = zt0 - zb0;
    // The shear starts at a quarter of its speed and reaches it linearly by `ramp_strain`: an
    // instantaneous start at I = 0.3 drives the top wall's grains into the packing at ~1 m/s,
    // overlaps of 5% of d (runaway) in some packings.
    let ramp_strain = cfg.ramp_strain;
    let ramp = |strain: f64| {
        if strain >= ramp_strain {
            1.0
        } else {
            0.25 + 0.75 * strain / ramp_strain
        }
    };
    let mut u = gamma_dot * h * ramp(0.0);
    let mut parts = packing.particles.clone();
    for q in parts.iter_mut() {
        match q.kind {
            Kind::Mobile => {
                q.vel = [u * ((q.pos[2] - zb0) / h).clamp(0.0, 1.0), 0.0, 0.0];
                q.omega = [0.0, -0.5 * u / h, 0.0];
            }
            Kind::Rigid => q.vel = [u, 0.0, 0.0],
            Kind::Frozen => {}
        }
    }
    let ecfg = EngineConfig {
        box_x: lx,
        box_y: ly,
        dt,
        skin: cfg.skin_d * d,
        material: cfg.material,
        pull_off: cfg.cohesion.map(|c| c.pull_off_n),
        threads: cfg.threads,
        gravity: [0.0; 3],
        max_overlap: cfg.max_overlap,
        drag: 0.0,
    };
    let rigid = RigidBody {
        mass: packing.wall_mass,
        velocity: [u, 0.0, 0.0],
        free: [false, false, true],
        external_force: [0.0, 0.0, -pres * area],
        max_speed: None,
    };
    let mut eng = make_engine(ecfg, friction, parts, rigid, exchange)?;
    // The rebuild test follows the imposed shear flow (rigorous for any reference, see
    // `Engine::set_reference_shear`): the top wall's speed U alone would trigger a rebuild every
    // skin/(2U dt) ≈ 50 steps.
    eng.set_reference_shear(u / h, zb0)?;
    let rad: Vec<f64> = packing.particles.iter().map(|q| q.radius).collect();
    let sample_strain = 0.02;
    let steps_per_sample = ((sample_strain / (gamma_dot * dt)).round() as u64).max(1);
    let mut pos = Vec::new();
    let mut vel = Vec::new();
    let mut samples: Vec<Sample> = Vec::new();
    let mut strain = 0.0;
    let mut steady = false;
    let mut next_check = cfg.min_strain + cfg.window_strain;
    // x = V d² √(ρ_g P)/F_n = (V/√(P/ρ_g)) / (F_n/(P d²)).
    let x_scale = d * d * (rho * pres).sqrt();
    let f_scale = pres * d * d;
    let mut n_sample = 0u64;
    let top_ids = packing.top_rough.clone();
    let bot_ids = packing.bottom_rough.clone();
    while strain < cfg.strain_budget {
        eng.run(steps_per_sample)?;
        strain += steps_per_sample as f64 * (u / h * dt);
        // μ = τ/P from the wall forces summed over every step of the sample.
        let (rigid_sum, frozen_sum, n_steps) = eng.take_wall_force_sums();
        let mu_sample = (frozen_sum[0] - rigid_sum[0]) / (2.0 * pres * area * n_steps as f64);
        n_sample += 1;
        eng.snapshot(&mut pos, &mut vel);
        let mean_z = |r: &std::ops::Range<u32>| {
            r.clone().map(|i| pos[i as usize][2]).sum::<f64>() / (r.end - r.start) as f64
        };
        let (zb, zt) = (mean_z(&bot_ids), mean_z(&top_ids));
        let gap = zt - zb;
        let phi = slab_pos_phi(
            &pos,
            &rad,
            &packing.flowing,
            zb + 2.0 * d,
            zt - 2.0 * d,
            area,
        );
        let mut profile = [0.0; PROFILE_BINS];
        let mut profile_n = [0u32; PROFILE_BINS];
        for i in packing.flowing.clone() {
            let s = (pos[i as usize][2] - zb) / gap;
            if (0.0..1.0).contains(&s) {
                let b = ((s * PROFILE_BINS as f64) as usize).min(PROFILE_BINS - 1);
                profile[b] += vel[i as usize][0] / u;
                profile_n[b] += 1;
            }
        }
        let mut hist = None;
        let (mut mu_p_sum, mut mu_p_n) = (0u128, 0u64);
        if n_sample.is_multiple_of(5) {
            // Every 0.1 strain: the grains' full states (ω is needed for the contact-point
            // velocities), indexed by id.
            let ps = eng.particles();
            let law = *eng.contact_law();
            let mut contacts = Vec::new();
            eng.for_each_contact(|c| {
                if c.kinds == [Kind::Mobile, Kind::Mobile] {
                    contacts.push(*c);
                }
            });
            // Shared by the engine's threads (the logarithms of the bins are ~1% of a run):
            // counts and fixed-point sums do not depend on the order of the contacts.
            let parts = eng.on_team(|k, n| {
                let chunk = contacts.len().div_ceil(n);
                let part = contacts.chunks(chunk.max(1)).nth(k).unwrap_or(&[]);
                let mut hb = Box::new(ContactHists::new());
                let (mut sum, mut count) = (0u128, 0u64);
                for c in part {
                    sum += (c.mu_p * MU_FIXED).round() as u128;
                    count += 1;
                    let (Some(a), Some(b)) = (ps.get(c.id_a as usize), ps.get(c.id_b as usize))
                    else {
                        continue;
                    };
                    // Positions after a step are those of its force evaluation, so every pair
                    // the engine reports as touching overlaps here too; the velocities are the
                    // end-of-step ones (the engine's μ_p saw the half-step ones).
                    let Some(kin) = contact_kinematics(a, b, packing.box_xy, &law) else {
                        continue;
                    };
                    for (h, def) in hb.joint.iter_mut().zip(CONTACT_DEFINITIONS) {
                        h[contact_bin(kin.statistic(def, x_scale))] += 1;
                    }
                    for (h, sp) in hb.speed.iter_mut().zip(CONTACT_SPEEDS) {
                        h[contact_bin(kin.speed(sp) / v_p)] += 1;
                    }
                    for (h, f) in hb.force.iter_mut().zip(CONTACT_FORCES) {
                        h[contact_bin(kin.force(f) / f_scale)] += 1;
                    }
                }
                (hb, sum, count)
            });
            let mut hb = Box::new(ContactHists::new());
            for (part, sum, count) in parts {
                hb.add(&part);
                mu_p_sum += sum;
                mu_p_n += count;
            }
            hist = Some(hb);
        }
        samples.push(Sample {
            strain,
            mu: mu_sample,
            phi,
            gap,
            u_over_h: u / gap,
            profile,
            profile_n,
            hist,
            mu_p_sum,
            mu_p_n,
        });
        // Keep γ̇ = U/h at its target on the measured gap.
        h = gap;
        u = gamma_dot * h * ramp(strain);
        if let Some(rb) = eng.rigid_mut() {
            rb.velocity[0] = u;
        }
        eng.set_reference_shear(u / h, zb)?;
        if strain >= next_check {
            next_check += 0.5;
            let w = window(&samples, strain - cfg.window_strain);
            if is_steady(w, d, 0.01 * gamma_dot) {
                steady = true;
                break;
            }
        }
    }
    let w = window(&samples, strain - cfg.window_strain);
    let mus: Vec<f64> = w.iter().map(|s| s.mu).collect();
    let phis: Vec<f64> = w.iter().map(|s| s.phi).collect();
    let (mu, mu_stderr) = block_stats(&mus, 10);
    let (phi, phi_stderr) = block_stats(&phis, 10);
    let (bulk_rate, r2) = profile_fit(w, d);
    let gap_mean = w.iter().map(|s| s.gap).sum::<f64>() / w.len().max(1) as f64;
    let i_measured = bulk_rate * d / v_p;
    let (mut mp_sum, mut mp_n) = (0u128, 0u64);
    let mut hist = ContactHists::new();
    for s in w.iter() {
        mp_sum += s.mu_p_sum;
        mp_n += s.mu_p_n;
        if let Some(hb) = &s.hist {
            hist.add(hb);
        }
    }
    let mu_p_mean = if mp_n > 0 {
        mp_sum as f64 / MU_FIXED / mp_n as f64
    } else {
        f64::NAN
    };
    // Every definition's joint distribution, then its marginal product.
    let mut contact_stats: Vec<ContactStatistic> = CONTACT_DEFINITIONS
        .iter()
        .zip(hist.joint.iter())
        .map(|(&definition, h)| ContactStatistic {
            definition,
            marginal_product: false,
            counts: h.to_vec(),
            fit: None,
        })
        .collect();
    for (k, &definition) in CONTACT_DEFINITIONS.iter().enumerate() {
        let (is, jf) = (k / CONTACT_FORCES.len(), k % CONTACT_FORCES.len());
        contact_stats.push(ContactStatistic {
            definition,
            marginal_product: true,
            counts: marginal_product(&hist.speed[is], &hist.force[jf]),
            fit: None,
        });
    }
    // The 16 fits of eq. (S2) (~0.3 ms each, 1% of a 2-thread bench) shared by the engine's
    // threads; each is a function of its counts alone, so who fits it changes no bit.
    let fits = eng.on_team(|k, n| {
        contact_stats
            .iter()
            .enumerate()
            .skip(k)
            .step_by(n)
            .map(|(i, c)| (i, c.counts.as_slice().try_into().ok().and_then(fit_s2)))
            .collect::<Vec<_>>()
    });
    for (i, fit) in fits.into_iter().flatten() {
        contact_stats[i].fit = fit;
    }
    let contact_fit = contact_stats
        .iter()
        .find(|c| c.definition == PRIMARY_CONTACT_DEFINITION && !c.marginal_product)
        .and_then(|c| c.fit);
    let steps = eng.step_count();
    Ok(ShearMeasurement {
        mu,
        mu_stderr,
        phi,
        phi_stderr,
        i_measured,
        profile_r2: r2,
        mu_p_mean,
        strain,
        steps,
        n_particles: packing.particles.len(),
        n_flowing: packing.n_flowing,
        steady,
        contact_fit,
        contact_stats,
        dt,
        gap_m: gap_mean,
        flowing_particle_steps: steps * packing.n_flowing as u64,
    })
}

/// Linearity the window's mean velocity profile needs for a steady state (R² of its linear fit
/// away from the walls, [`ShearMeasurement::profile_r2`]); also applied to recorded runs by
/// `sweep calibrate`, whose older lines predate the test.
pub const MIN_PROFILE_R2: f64 = 0.98;

/// The steady-state test on a window of samples: the two halves agree on μ, on φ (floor 10⁻⁴)
/// and on the bulk shear rate (floor `rate_tol`, s⁻¹), and the mean velocity profile is linear.
/// Why the profile: μ and φ settle long before a thick layer's velocity profile does (momentum
/// diffuses in from the walls over a strain ~ I φ (h/d)² / (π² μ'(I)), several units above
/// I ≈ 0.3, `docs/dem/thick-cell.md`); such transient windows have curved profiles, R² < 0.98,
/// where steady ones have R² > 0.985 (6d cell: > 0.995).
fn is_steady(w: &[Sample], d: f64, rate_tol: f64) -> bool {
    let mus: Vec<f64> = w.iter().map(|s| s.mu).collect();
    let phis: Vec<f64> = w.iter().map(|s| s.phi).collect();
    let rates: Vec<f64> = w
        .iter()
        .map(|smp| profile_fit(std::slice::from_ref(smp), d).0)
        .collect();
    halves_agree(&mus, 0.0)
        && halves_agree(&phis, 1e-4)
        && halves_agree(&rates, rate_tol)
        && profile_fit(w, d).1 >= MIN_PROFILE_R2
}

/// Bulk shear rate (s⁻¹) and R² of the mean velocity profile of `w`: the profile, normalised
/// by the top wall's speed U, is fitted linearly away from the walls (bins whose centre is more
/// than 1 d from a rough-layer plane), and its slope times U/h is the rate.
fn profile_fit(w: &[Sample], d: f64) -> (f64, f64) {
    let gap_mean = w.iter().map(|s| s.gap).sum::<f64>() / w.len().max(1) as f64;
    let uh_mean = w.iter().map(|s| s.u_over_h).sum::<f64>() / w.len().max(1) as f64;
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for b in 0..PROFILE_BINS {
        let s = (b as f64 + 0.5) / PROFILE_BINS as f64;
        let (sum, n): (f64, u32) = w.iter().fold((0.0, 0), |(a, n), smp| {
            (a + smp.profile[b], n + smp.profile_n[b])
        });
        if n > 0 && s * gap_mean > d && (1.0 - s) * gap_mean > d {
            xs.push(s);
            ys.push(sum / n as f64);
        }
    }
    let (slope, r2) = linear_fit(&xs, &ys);
    (slope * uh_mean, r2)
}

fn window(samples: &[Sample], from_strain: f64) -> &[Sample] {
    let k = samples.partition_point(|s| s.strain < from_strain);
    &samples[k..]
}

/// Least-squares line y = a + b x: returns (b, R²).
fn linear_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    if x.len() < 3 {
        return (f64::NAN, f64::NAN);
    }
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let syy: f64 = y.iter().map(|b| (b - my) * (b - my)).sum();
    let b = sxy / sxx;
    let r2 = if syy > 0.0 {
        sxy * sxy / (sxx * syy)
    } else {
        1.0
    };
    (b, r2)
}

/// The density of eq. (S2): α/x_m · (x/x_m) / (1 + (x/x_m)^β).
pub fn s2_density(x: f64, alpha: f64, beta: f64, x_max: f64) -> f64 {
    let u = x / x_max;
    alpha / x_max * u / (1.0 + u.powf(beta))
}

/// Fits eq. (S2) to a log-binned histogram (bin 0 = underflow, last = overflow) by least
/// squares on ln(density) over bins with at least 20 counts (Nelder–Mead on ln α, ln β, ln x_m).
fn fit_s2(hist: &[u64; HIST_BINS + 2]) -> Option<ContactFit> {
    let total: u64 = hist.iter().sum();
    if total < 1000 {
        return None;
    }
    let mut pts = Vec::new();
    for k in 1..=HIST_BINS {
        if hist[k] < 20 {
            continue;
        }
        let lo = 10f64.powf(HIST_DECADES_LO as f64 + (k - 1) as f64 / HIST_BINS_PER_DECADE as f64);
        let hi = lo * 10f64.powf(1.0 / HIST_BINS_PER_DECADE as f64);
        let dens = hist[k] as f64 / (total as f64 * (hi - lo));
        pts.push(((lo * hi).sqrt(), dens.ln()));
    }
    if pts.len() < 5 {
        return None;
    }
    // Start: x_m at the maximum of x·P(x) (the log-binned count).
    let (xm0, _) =
        pts.iter()
            .map(|&(x, ld)| (x, ld + x.ln()))
            .fold(
                (1.0, f64::NEG_INFINITY),
                |a, b| if b.1 > a.1 { b } else { a },
            );
    let cost = |q: &[f64; 3]| -> f64 {
        let (a, b, xm) = (q[0].exp(), q[1].exp(), q[2].exp());
        if !(1.0..=10.0).contains(&b) {
            return 1e30;
        }
        pts.iter()
            .map(|&(x, ld)| (s2_density(x, a, b, xm).ln() - ld).powi(2))
            .sum()
    };
    let q = nelder_mead(cost, [0.55f64.ln(), 2.65f64.ln(), xm0.ln()], 0.3, 2000);
    let fit = ContactFit {
        alpha: q[0].exp(),
        beta: q[1].exp(),
        peak: q[2].exp(),
    };
    if fit.alpha.is_finite() && fit.beta.is_finite() && fit.peak.is_finite() {
        Some(fit)
    } else {
        None
    }
}

fn nelder_mead(f: impl Fn(&[f64; 3]) -> f64, x0: [f64; 3], step: f64, iters: usize) -> [f64; 3] {
    let mut simplex: Vec<([f64; 3], f64)> = vec![(x0, f(&x0))];
    for i in 0..3 {
        let mut x = x0;
        x[i] += step;
        simplex.push((x, f(&x)));
    }
    for _ in 0..iters {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        if (simplex[3].1 - simplex[0].1).abs() < 1e-12 * (1.0 + simplex[0].1.abs()) {
            break;
        }
        let mut c = [0.0; 3];
        for s in &simplex[..3] {
            for k in 0..3 {
                c[k] += s.0[k] / 3.0;
            }
        }
        let lerp = |t: f64| -> [f64; 3] {
            let w = simplex[3].0;
            [
                c[0] + t * (w[0] - c[0]),
                c[1] + t * (w[1] - c[1]),
                c[2] + t * (w[2] - c[2]),
            ]
        };
        let xr = lerp(-1.0);
        let fr = f(&xr);
        if fr < simplex[0].1 {
            let xe = lerp(-2.0);
            let fe = f(&xe);
            simplex[3] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[2].1 {
            simplex[3] = (xr, fr);
        } else {
            let xc = lerp(0.5);
            let fc = f(&xc);
            if fc < simplex[3].1 {
                simplex[3] = (xc, fc);
            } else {
                let best = simplex[0].0;
                for s in simplex.iter_mut().skip(1) {
                    for k in 0..3 {
                        s.0[k] = best[k] + 0.5 * (s.0[k] - best[k]);
                    }
                    s.1 = f(&s.0);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex[0].0
}

/// A compacted 9d × 5d × 3d shear cell (three slabs of 3d fit) with a shear-like velocity field
/// on the flowing grains, so that grains migrate between slabs with their springs, and its top
/// plate moving at 0.2 m/s under 1 kPa; `threads` of the config is left at 1. A fixture shared
/// by the engine's unit tests and the integration tests (`tests/`), not part of the API.
#[doc(hidden)]
pub fn sheared_small_cell() -> (EngineConfig, Vec<Particle>, RigidBody) {
    let base = ShearConfig {
        cell_x_d: 9.0,
        cell_y_d: 5.0,
        height_d: 3.0,
        ..ShearConfig::default()
    };
    let pack = compact(&base).expect("the fixture cell compacts");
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A window of `n` samples of a 6d layer sheared at `rate` (s⁻¹, top wall at U = rate h):
    /// μ and φ with small noise, the velocity profile v/U = s + `bend` s(1 − s) (a bulk lagging
    /// the walls when `bend` < 0) plus noise, its bulk rate scaled by `drift` over the window.
    fn synthetic_window(n: usize, bend: f64, drift: f64) -> Vec<Sample> {
        let (h, rate) = (6e-3, 60.0);
        let mut rng = crate::rng::SplitMix64::new(11);
        (0..n)
            .map(|k| {
                let t = k as f64 / n as f64;
                let mut profile = [0.0; PROFILE_BINS];
                let mut profile_n = [0u32; PROFILE_BINS];
                for b in 0..PROFILE_BINS {
                    let s = (b as f64 + 0.5) / PROFILE_BINS as f64;
                    let grains = 20;
                    let mean = 0.5 + (1.0 + drift * t) * (s - 0.5) + bend * s * (1.0 - s);
                    profile[b] = (0..grains)
                        .map(|_| mean + rng.range(-0.05, 0.05))
                        .sum::<f64>();
                    profile_n[b] = grains;
                }
                Sample {
                    strain: 0.02 * k as f64,
                    mu: 0.4 + rng.range(-0.02, 0.02),
                    phi: 0.58 + rng.range(-1e-3, 1e-3),
                    gap: h,
                    u_over_h: rate,
                    profile,
                    profile_n,
                    hist: None,
                    mu_p_sum: 0,
                    mu_p_n: 0,
                }
            })
            .collect()
    }

    /// A stationary linear profile is steady; a bulk still lagging the walls (curved profile)
    /// or still speeding up (its rate drifting by 10% over the window) is not, though μ and φ
    /// are stationary in all three.
    #[test]
    fn steady_state_needs_a_linear_settled_velocity_profile() {
        let (d, tol) = (1e-3, 0.01 * 60.0);
        assert!(is_steady(&synthetic_window(80, 0.0, 0.0), d, tol));
        assert!(!is_steady(&synthetic_window(80, -1.0, 0.0), d, tol));
        assert!(profile_fit(&synthetic_window(80, -1.0, 0.0), d).1 < MIN_PROFILE_R2);
        // The drifting window is linear: the bulk-rate test is what catches it.
        assert!(profile_fit(&synthetic_window(80, 0.0, 0.1), d).1 >= MIN_PROFILE_R2);
        assert!(!is_steady(&synthetic_window(80, 0.0, 0.1), d, tol));
        let (rate, r2) = profile_fit(&synthetic_window(80, 0.0, 0.0), d);
        assert!(
            (rate / 60.0 - 1.0).abs() < 0.02 && r2 > 0.995,
            "{rate} {r2}"
        );
    }

    #[test]
    fn slab_volume_of_a_whole_sphere() {
        let v = sphere_slab_volume(0.0, 1.0, -2.0, 2.0);
        assert!((v - 4.0 / 3.0 * std::f64::consts::PI).abs() < 1e-12);
        let half = sphere_slab_volume(0.0, 1.0, 0.0, 5.0);
        assert!((half - 2.0 / 3.0 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn s2_fit_recovers_parameters() {
        // Synthetic histogram drawn from eq. (S2) itself (expected counts, no noise).
        let (a, b, xm) = (0.55, 2.65, 0.0133);
        let total = 1e7;
        let mut hist = [0u64; HIST_BINS + 2];
        for k in 1..=HIST_BINS {
            let lo =
                10f64.powf(HIST_DECADES_LO as f64 + (k - 1) as f64 / HIST_BINS_PER_DECADE as f64);
            let hi = lo * 10f64.powf(1.0 / HIST_BINS_PER_DECADE as f64);
            let x = (lo * hi).sqrt();
            hist[k] = (total * s2_density(x, a, b, xm) * (hi - lo)).round() as u64;
        }
        let used: u64 = hist.iter().sum();
        hist[0] += (total as u64).saturating_sub(used);
        let fit = fit_s2(&hist).unwrap();
        assert!((fit.alpha - a).abs() < 0.02 * a, "{fit:?}");
        assert!((fit.beta - b).abs() < 0.02 * b, "{fit:?}");
        assert!((fit.peak - xm).abs() < 0.02 * xm, "{fit:?}");
    }

    fn grain(id: u32, pos: [f64; 3], vel: [f64; 3], omega: [f64; 3]) -> Particle {
        let radius = 0.5e-3;
        Particle {
            id,
            radius,
            mass: sphere_mass(radius, 2500.0),
            pos,
            vel,
            omega,
            kind: Kind::Mobile,
        }
    }

    fn law() -> ContactLaw {
        ContactLaw::new(&Material::default(), None).unwrap()
    }

    #[test]
    fn contact_speeds_of_rolling_and_sliding() {
        let (r, delta) = (0.5e-3, 2e-6);
        let law = law();
        let l = r - 0.5 * delta;
        // a on top of b, a moving at U along x and rolling on b without slipping: the contact
        // points move together (ω_y = U/l), the centres do not.
        let u = 0.01;
        let a = grain(
            0,
            [1e-3, 1e-3, 2.0 * r - delta],
            [u, 0.0, 0.0],
            [0.0, u / l, 0.0],
        );
        let b = grain(1, [1e-3, 1e-3, 0.0], [0.0; 3], [0.0; 3]);
        let k = contact_kinematics(&a, &b, [5e-3, 5e-3], &law).unwrap();
        assert!((k.overlap - delta).abs() < 1e-15);
        assert!(k.sliding_speed < 1e-15, "{k:?}");
        assert!(k.contact_point_speed < 1e-15, "{k:?}");
        assert!((k.centre_speed - u).abs() < 1e-15, "{k:?}");
        // Without rotation and approaching at w: slip u, contact-point speed √(u² + w²), and
        // the damping adds c √(m* k_n) w to the elastic force.
        let w = 0.003;
        let a = Particle {
            vel: [u, 0.0, -w],
            omega: [0.0; 3],
            ..a
        };
        let k = contact_kinematics(&a, &b, [5e-3, 5e-3], &law).unwrap();
        let kn = 4.0 / 3.0 * law.e_star * (0.5 * r * delta).sqrt();
        let m_star = 0.5 * a.mass;
        assert!((k.normal_speed + w).abs() < 1e-15);
        assert!((k.sliding_speed - u).abs() < 1e-12 * u);
        assert!((k.contact_point_speed - u.hypot(w)).abs() < 1e-12 * u);
        assert!((k.centre_speed - u.hypot(w)).abs() < 1e-12 * u);
        assert!((k.centre_tangential_speed - u).abs() < 1e-12 * u);
        assert!((k.elastic_force - kn * delta).abs() < 1e-12 * kn * delta);
        let total = kn * delta + law.damping * (m_star * kn).sqrt() * w;
        assert!((k.total_force - total).abs() < 1e-12 * total, "{k:?}");
        // x = V d² √(ρ_g P)/F_n (Appendix A): at P = 1000 Pa, d = 1 mm, ρ_g = 2500.
        let x_scale = 1e-6 * (2500.0f64 * 1000.0).sqrt();
        let def = |speed, force| ContactDefinition { speed, force };
        let x = k.statistic(
            def(ContactSpeed::Sliding, ContactNormalForce::Elastic),
            x_scale,
        );
        assert!((x - u * x_scale / (kn * delta)).abs() < 1e-12 * x);
        let xc = k.statistic(
            def(ContactSpeed::ContactPoint, ContactNormalForce::Total),
            x_scale,
        );
        assert!((xc - u.hypot(w) * x_scale / total).abs() < 1e-12 * xc);
        // Separating fast enough, the damped force vanishes: x = ∞, counted as overflow.
        let a = Particle {
            vel: [u, 0.0, 10.0],
            ..a
        };
        let k = contact_kinematics(&a, &b, [5e-3, 5e-3], &law).unwrap();
        assert_eq!(k.total_force, 0.0);
        let x = k.statistic(def(ContactSpeed::Centres, ContactNormalForce::Total), 1.0);
        assert_eq!(contact_bin(x), CONTACT_HIST_LEN - 1);
        // Apart: no contact.
        let far = Particle {
            pos: [1e-3, 1e-3, 2.0 * r + 1e-9],
            ..a
        };
        assert!(contact_kinematics(&far, &b, [5e-3, 5e-3], &law).is_none());
    }

    #[test]
    fn contact_statistic_is_the_lubrication_number_of_eq_13() {
        // Two grains overlapping across the periodic x boundary, with arbitrary velocities and
        // spins: the recomputed sliding speed and elastic force are the engine's, and the
        // primary statistic x times √(P*/P) is the 𝓛ᵢ/𝓛*∞ of eq. (13) at which the engine
        // evaluated the coated law (so 𝓛_max/𝓛*∞ = √(P*/P) 𝓕(I) of eq. S3 reads 𝓕 off x).
        let (lx, ly) = (5e-3, 4e-3);
        let a = grain(
            0,
            [0.3e-3, 2.0e-3, 1.0e-3],
            [0.02, -0.01, 0.004],
            [3.0, -7.0, 11.0],
        );
        let b = grain(
            1,
            [lx - 0.69e-3, 2.1e-3, 1.05e-3],
            [-0.01, 0.005, -0.002],
            [-5.0, 2.0, 4.0],
        );
        let (p, p_over_pstar, b_tilde) = (1000.0, 1e-3, 3.5);
        let law = sweep_physics::FrictionLaw {
            mu_dry: 0.5,
            mu_lub_inf: 0.05,
            delta_l: 0.9,
        };
        let friction = CoatedFriction::new(law, b_tilde, 1e-3, 2500.0, p / p_over_pstar).unwrap();
        let cfg = EngineConfig {
            box_x: lx,
            box_y: ly,
            dt: 1e-7,
            ..EngineConfig::default()
        };
        let eng = Engine::new(cfg, friction, vec![a, b], None).unwrap();
        let mut seen = Vec::new();
        eng.for_each_contact(|c| seen.push(*c));
        assert_eq!(seen.len(), 1);
        let c = seen[0];
        let ps = eng.particles();
        let k = contact_kinematics(&ps[0], &ps[1], [lx, ly], eng.contact_law()).unwrap();
        assert!(
            (k.overlap - c.overlap).abs() < 1e-12 * c.overlap,
            "{k:?} {c:?}"
        );
        assert!(
            (k.sliding_speed - c.sliding_speed).abs() < 1e-9 * c.sliding_speed,
            "{k:?} {c:?}"
        );
        assert!(
            (k.elastic_force - c.normal_force).abs() < 1e-9 * c.normal_force,
            "{k:?} {c:?}"
        );
        let x_scale = 1e-6 * (2500.0 * p).sqrt();
        let x = k.statistic(PRIMARY_CONTACT_DEFINITION, x_scale);
        let l_ratio = x / p_over_pstar.sqrt();
        let mu = law.mu_p(l_ratio, b_tilde);
        assert!((mu - c.mu_p).abs() < 1e-9, "{mu} vs {}", c.mu_p);
        // The transition is resolved here: μ_p strictly between its plateaus.
        assert!(c.mu_p > 0.06 && c.mu_p < 0.49, "mu_p = {}", c.mu_p);
    }

    #[test]
    fn marginal_product_is_the_distribution_of_independent_ratios() {
        // v log-uniform on [1e-4, 1e-1], f log-uniform on [0.3, 3], drawn independently: the
        // directly binned x = v/f and the product of the two binned marginals agree.
        let mut rng = crate::rng::SplitMix64::new(7);
        let (mut hv, mut hf, mut hx) = (
            vec![0u64; CONTACT_HIST_LEN],
            vec![0u64; CONTACT_HIST_LEN],
            vec![0u64; CONTACT_HIST_LEN],
        );
        let n = 200_000;
        for _ in 0..n {
            let v = 10f64.powf(rng.range(-4.0, -1.0));
            let f = 10f64.powf(rng.range(-0.52, 0.48));
            hv[contact_bin(v)] += 1;
            hf[contact_bin(f)] += 1;
            hx[contact_bin(v / f)] += 1;
        }
        let hp = marginal_product(&hv, &hf);
        let tot: u64 = hp.iter().sum();
        assert!(tot.abs_diff(n) <= CONTACT_HIST_LEN as u64, "{tot}");
        let (mut cx, mut cp, mut worst) = (0.0, 0.0, 0.0f64);
        for (a, b) in hx.iter().zip(&hp) {
            cx += *a as f64 / n as f64;
            cp += *b as f64 / tot as f64;
            worst = worst.max((cx - cp).abs());
        }
        // Binning (0.1 decade) and sampling noise only.
        assert!(worst < 0.02, "largest CDF difference {worst}");
        // A point mass: v in bin 31, f in bin 95 → x = 10^{(31 − 95)/10} on the edge between
        // bins 26 and 27, half in each.
        let (mut v1, mut f1) = (vec![0u64; CONTACT_HIST_LEN], vec![0u64; CONTACT_HIST_LEN]);
        v1[31] = 100;
        f1[95] = 7;
        let p1 = marginal_product(&v1, &f1);
        assert_eq!((p1[26], p1[27]), (50, 50));
        assert_eq!(p1.iter().sum::<u64>(), 100);
        let (lo, _) = contact_bin_edges(27);
        assert!((lo.log10() - (31.0 - 95.0) / 10.0).abs() < 1e-12);
    }

    #[test]
    fn contact_bins_cover_their_edges() {
        for k in 1..=HIST_BINS {
            let (lo, hi) = contact_bin_edges(k);
            assert_eq!(contact_bin((lo * hi).sqrt()), k);
            assert!((hi / lo - 10f64.powf(0.1)).abs() < 1e-12);
        }
        assert_eq!(contact_bin(0.0), 0);
        assert_eq!(contact_bin(1e-10), 0);
        assert_eq!(contact_bin(f64::NAN), 0);
        assert_eq!(contact_bin(1e4), CONTACT_HIST_LEN - 1);
        assert_eq!(contact_bin(f64::INFINITY), CONTACT_HIST_LEN - 1);
    }

    #[test]
    fn block_stats_of_constant_series() {
        let (m, s) = block_stats(&[2.0; 100], 10);
        assert_eq!((m, s), (2.0, 0.0));
        assert!(halves_agree(&[1.0; 40], 0.0));
        let ramp: Vec<f64> = (0..40).map(|i| i as f64).collect();
        assert!(!halves_agree(&ramp, 0.0));
    }
}
