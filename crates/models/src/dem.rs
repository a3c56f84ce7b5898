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
    for x in [
        c.pressure_pa,
        c.diameter_m,
        c.cell_x_d,
        c.cell_y_d,
        c.height_d,
        c.polydispersity,
    ] {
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
                law: FrictionLaw::new(self.mu_dry, self.mu_lub_inf, p.delta_l)
                    .map_err(|e| e.to_string())?,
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
        slot.get_or_init(|| {
            compact(cfg)
                .map(Arc::new)
                .map_err(|e| format!("compaction: {e}"))
        })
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
                status: if m.steady {
                    Status::Ok
                } else {
                    Status::NotSteady
                },
                mu: Some(m.mu),
                phi: Some(m.phi),
                mu_p_eff: Some(m.mu_p_mean),
                error: (!m.steady).then(|| {
                    format!(
                        "not steady within the strain budget of {}",
                        cfg.strain_budget
                    )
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn model(dem: &str) -> (Grid, DemModel) {
        let g = Grid::parse(
            &format!("name: d\nmodels: [dem]\ngrid:\n  P_over_Pstar: [1e-5, 1e-4]\n  b_tilde: [3.5]\n  delta_L: [0.9]\n  I: [0.01, 0.1]\ndem: {{{dem}}}\n"),
            "d.yaml",
            Path::new("."),
        )
        .unwrap();
        let m = DemModel::new(&g).unwrap();
        (g, m)
    }

    #[test]
    fn points_sharing_pressure_and_seed_share_a_packing_key() {
        let (g, m) = model("seed: 3");
        let keys: Vec<_> = g
            .iter()
            .map(|p| packing_key(&m.config(&p).unwrap()))
            .collect();
        assert_eq!(keys.len(), 4);
        assert!(
            keys.iter().all(|k| *k == keys[0]),
            "I and P/P* do not enter the packing"
        );
        let (g2, m2) = model("seed: 4");
        let p = g2.point(0).unwrap();
        assert_ne!(packing_key(&m2.config(&p).unwrap()), keys[0]);
        let (g3, m3) = model("seed: 3, pressure_Pa: 2000");
        assert_ne!(
            packing_key(&m3.config(&g3.point(0).unwrap()).unwrap()),
            keys[0]
        );
        let (g4, m4) = model("seed: 3, friction: {constant: 0.5}");
        assert_eq!(
            packing_key(&m4.config(&g4.point(0).unwrap()).unwrap()),
            keys[0],
            "friction does not enter"
        );
    }

    #[test]
    fn config_maps_the_grid_settings() {
        let (g, m) = model("friction: coated, cohesion: 1e-6, threads: 2");
        let p = g.point(3).unwrap();
        let c = m.config(&p).unwrap();
        assert_eq!(c.inertial_number, 0.1);
        assert_eq!(c.threads, 2);
        assert_eq!(c.cohesion.map(|x| x.pull_off_n), Some(1e-6));
        match c.friction {
            FrictionModel::Coated {
                law,
                p_over_pstar,
                b_tilde,
            } => {
                assert_eq!((law.mu_dry, law.mu_lub_inf, law.delta_l), (0.5, 0.05, 0.9));
                assert_eq!((p_over_pstar, b_tilde), (1e-4, 3.5));
            }
            other => panic!("{other:?}"),
        }
    }
}
