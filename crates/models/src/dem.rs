//! The DEM plane-shear cell (Section 7, `sweep_dem::shear`) as a sweep model.
//!
//! Points that share the packing inputs (pressure, diameter, cell, height, polydispersity,
//! seed) reuse one compacted packing: an in-memory cache keyed by blake3 of those inputs'
//! bits, so an I-sweep compacts once. Compaction does not depend on the point's friction
//! (`sweep_dem::shear::COMPACTION_MU_P`), so coated and constant-friction points share it too.

use crate::{DemExtra, ModelError, PointResult, Status};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;
use sweep_dem::shear::{compact, shear, Cohesion, FrictionModel, Packing, ShearConfig};
use sweep_grid::{DemFriction, DemSettings, Grid, Point};
use sweep_physics::FrictionLaw;

type Slot = Arc<OnceLock<Result<Arc<Packing>, String>>>;

/// The prepared DEM model of a grid.
pub(crate) struct DemModel {
    settings: DemSettings,
    mu_dry: f64,
    mu_lub_inf: f64,
    cache: Mutex<HashMap<[u8; 32], Slot>>,
}

/// The content address of a packing: blake3 over the bits of its inputs.
fn packing_key(c: &ShearConfig) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(b"sweep-packing\0");
    for x in [c.pressure_pa, c.diameter_m, c.cell_x_d, c.cell_y_d, c.height_d, c.polydispersity] {
        h.update(&x.to_bits().to_le_bytes());
    }
    h.update(&c.seed.to_le_bytes());
    *h.finalize().as_bytes()
}

impl DemModel {
    pub(crate) fn new(grid: &Grid) -> Result<DemModel, ModelError> {
        let settings = grid.dem.clone().unwrap_or_default();
        Ok(DemModel {
            settings,
            mu_dry: grid.physics.mu_dry,
            mu_lub_inf: grid.physics.mu_lub_inf,
            cache: Mutex::new(HashMap::new()),
        })
    }

    fn config(&self, p: &Point) -> Result<ShearConfig, String> {
        let d = &self.settings;
        let friction = match d.friction {
            DemFriction::Constant(x) => FrictionModel::Constant(x),
            DemFriction::Coated => FrictionModel::Coated {
                law: FrictionLaw::new(self.mu_dry, self.mu_lub_inf, p.delta_l).map_err(|e| e.to_string())?,
                p_over_pstar: p.p_over_pstar,
                b_tilde: p.b_tilde,
            },
        };
        Ok(ShearConfig {
            pressure_pa: d.pressure_pa,
            diameter_m: d.diameter_m,
            cell_x_d: d.cell_x_d,
            cell_y_d: d.cell_y_d,
            height_d: d.height_d,
            polydispersity: d.polydispersity,
            inertial_number: p.i,
            min_strain: d.min_strain,
            strain_budget: d.strain_budget,
            window_strain: d.window_strain,
            seed: d.seed,
            threads: d.threads.max(1),
            friction,
            cohesion: (d.cohesion > 0.0).then_some(Cohesion {
                pull_off_n: d.cohesion,
            }),
            ..ShearConfig::default()
        })
    }

    /// The packing for `cfg`, compacting it once per key (concurrent callers wait for it).
    pub(crate) fn packing(&self, cfg: &ShearConfig) -> Result<Arc<Packing>, String> {
        let slot: Slot = {
            let mut m = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            m.entry(packing_key(cfg)).or_default().clone()
        };
        slot.get_or_init(|| compact(cfg).map(Arc::new).map_err(|e| format!("compaction: {e}")))
            .clone()
    }

    /// Number of packings compacted so far.
    pub(crate) fn packings(&self) -> usize {
        self.cache.lock().map(|m| m.len()).unwrap_or(0)
    }

    pub(crate) fn evaluate(&self, p: &Point) -> PointResult {
        let t0 = Instant::now();
        let cfg = match self.config(p) {
            Ok(c) => c,
            Err(e) => return PointResult::failed(e, t0.elapsed().as_secs_f64()),
        };
        let packing = match self.packing(&cfg) {
            Ok(k) => k,
            Err(e) => return PointResult::failed(e, t0.elapsed().as_secs_f64()),
        };
        match shear(&cfg, &packing) {
            Err(e) => PointResult::failed(format!("shear: {e}"), t0.elapsed().as_secs_f64()),
            Ok(m) => PointResult {
                // A point that did not reach a steady state keeps its numbers but says so.
                status: if m.steady { Status::Ok } else { Status::NotSteady },
                mu: Some(m.mu),
                phi: Some(m.phi),
                mu_p_eff: Some(m.mu_p_mean),
                error: (!m.steady).then(|| {
                    format!("not steady within the strain budget of {}", cfg.strain_budget)
                }),
                wall_time_s: t0.elapsed().as_secs_f64(),
                dem: Some(DemExtra {
                    mu_stderr: m.mu_stderr,
                    phi_stderr: m.phi_stderr,
                    i_measured: m.i_measured,
                    strain: m.strain,
                    steps: m.steps as i64,
                    n_particles: m.n_particles as i64,
                    steady: m.steady,
                    pressure_pa: cfg.pressure_pa,
                    diameter_m: cfg.diameter_m,
                    contact_fit: m.contact_fit.map(|f| (f.alpha, f.beta, f.peak)),
                }),
            },
        }
    }
}
