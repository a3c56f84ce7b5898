//! Evaluates one grid point with the model it names (mean-field, extended mean-field, DEM); pure.
//!
//! [`Evaluator::new`] builds the models a grid needs once (friction law, closure, contact
//! distribution); [`Evaluator::evaluate`] turns a [`Point`] into a [`PointResult`]. A model
//! error on a point (for instance a parameter the physics refuses) is a result with status
//! [`Status::Failed`] and the reason, not a panic: it is deterministic and is recorded.
//!
//! No I/O: closure tables come in as rows ([`ClosureRow`]), parsed by `sweep-store`.

mod dem;

use std::collections::HashMap;
use std::time::Instant;
use sweep_grid::{Grid, Model, Point};
use sweep_physics::{
    Closure, ClosureRow, ContactDistribution, ExtendedMeanField, FrictionLaw, MeanField,
};

/// The one error type of `sweep-models`.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The physics refused the grid's settings (before any point ran).
    #[error("invalid physics settings: {0}")]
    Physics(#[from] sweep_physics::PhysicsError),
    /// A model this build cannot evaluate (kept for builds without a DEM engine).
    #[error("model `{model}` is unavailable: {reason}")]
    Unavailable {
        /// The model.
        model: &'static str,
        /// Why.
        reason: String,
    },
    /// The grid names a closure table but no rows were given.
    #[error("the grid names closure table {0} but its rows were not loaded")]
    ClosureNotLoaded(String),
}

/// Outcome of one point (the `status` column).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    /// Converged result.
    Ok,
    /// DEM that did not reach a steady state within its strain budget (numbers kept, flagged).
    NotSteady,
    /// The model could not evaluate the point (`error` says why).
    Failed,
}

impl Status {
    /// The `status` column text.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::NotSteady => "not_steady",
            Status::Failed => "failed",
        }
    }

    /// Parses the `status` column text.
    pub fn from_str_opt(s: &str) -> Option<Status> {
        match s {
            "ok" => Some(Status::Ok),
            "not_steady" => Some(Status::NotSteady),
            "failed" => Some(Status::Failed),
            _ => None,
        }
    }
}

/// DEM-only measurements (columns that are null for the mean-field models).
#[derive(Clone, Debug, PartialEq)]
pub struct DemExtra {
    /// Standard error of μ (block averaging).
    pub mu_stderr: f64,
    /// Standard error of φ.
    pub phi_stderr: f64,
    /// I measured from the velocity profile.
    pub i_measured: f64,
    /// Strain sheared.
    pub strain: f64,
    /// Time steps.
    pub steps: i64,
    /// Number of particles.
    pub n_particles: i64,
    /// Whether a steady state was reached.
    pub steady: bool,
    /// Imposed pressure (Pa).
    pub pressure_pa: f64,
    /// Grain diameter (m).
    pub diameter_m: f64,
    /// Fit of eq. (S2) to the contact statistics: (α, β, peak).
    pub contact_fit: Option<(f64, f64, f64)>,
}

/// The result of one point.
#[derive(Clone, Debug, PartialEq)]
pub struct PointResult {
    /// Outcome.
    pub status: Status,
    /// Bulk friction μ (None when failed).
    pub mu: Option<f64>,
    /// Solid fraction φ.
    pub phi: Option<f64>,
    /// Effective interparticle friction μ_p.
    pub mu_p_eff: Option<f64>,
    /// Reason when not ok.
    pub error: Option<String>,
    /// Compute time of the point (s).
    pub wall_time_s: f64,
    /// DEM measurements.
    pub dem: Option<DemExtra>,
}

impl PointResult {
    /// A failed result with its reason.
    pub fn failed(reason: impl Into<String>, wall_time_s: f64) -> PointResult {
        PointResult {
            status: Status::Failed,
            mu: None,
            phi: None,
            mu_p_eff: None,
            error: Some(reason.into()),
            wall_time_s,
            dem: None,
        }
    }
}

/// Evaluates the points of one grid.
pub struct Evaluator {
    /// One prepared model pair per ΔL value of the grid (ΔL is a coordinate of the friction
    /// law, eq. 8, so each value gets its own law; building them once keeps the per-point path
    /// free of allocation).
    by_delta_l: HashMap<u64, (MeanField, Option<ExtendedMeanField>)>,
    dem: Option<dem::DemModel>,
}

impl Evaluator {
    /// Builds the models `grid` needs. `closure_rows` must be given when the grid names a
    /// closure table (`sweep_store::load_closure_table` reads it).
    pub fn new(
        grid: &Grid,
        closure_rows: Option<Vec<ClosureRow>>,
    ) -> Result<Evaluator, ModelError> {
        let ph = &grid.physics;
        let closure = match (&ph.closure_table, closure_rows) {
            (_, Some(rows)) => Closure::from_rows(rows)?,
            (Some(c), None) => {
                return Err(ModelError::ClosureNotLoaded(c.path.display().to_string()))
            }
            (None, None) => Closure::paper_default(),
        };
        let dist = ContactDistribution {
            alpha: ph.alpha,
            beta: ph.beta,
            f_coeff: ph.f_coeff,
            f_exponent: ph.f_exponent,
        };
        let mut by_delta_l = HashMap::with_capacity(grid.axes.delta_l.len());
        for &dl in &grid.axes.delta_l {
            let law = FrictionLaw::new(ph.mu_dry, ph.mu_lub_inf, dl)?;
            let meanfield = MeanField::new(law, closure.clone());
            let extended = if grid.models.contains(&Model::MeanFieldExt) {
                Some(ExtendedMeanField::new(meanfield.clone(), dist)?)
            } else {
                None
            };
            by_delta_l.insert(dl.to_bits(), (meanfield, extended));
        }
        let dem = if grid.models.contains(&Model::Dem) {
            Some(dem::DemModel::new(grid)?)
        } else {
            None
        };
        Ok(Evaluator { by_delta_l, dem })
    }

    /// Evaluates one point.
    pub fn evaluate(&self, p: &Point) -> PointResult {
        let t0 = Instant::now();
        let prepared = self.by_delta_l.get(&p.delta_l.to_bits());
        let flow = match (p.model, prepared) {
            (Model::MeanField, Some((mf, _))) => mf
                .eval(p.i, p.p_over_pstar, p.b_tilde)
                .map_err(|e| e.to_string()),
            (Model::MeanFieldExt, Some((_, Some(ext)))) => ext
                .eval(p.i, p.p_over_pstar, p.b_tilde)
                .map_err(|e| e.to_string()),
            (Model::MeanField | Model::MeanFieldExt, _) => Err(format!(
                "{} was not prepared for delta_L = {} (not on this grid's axis)",
                p.model, p.delta_l
            )),
            (Model::Dem, _) => {
                return match &self.dem {
                    Some(d) => d.evaluate(p),
                    None => PointResult::failed("dem was not prepared for this grid", 0.0),
                }
            }
        };
        let dt = t0.elapsed().as_secs_f64();
        match flow {
            Ok(f) if f.mu.is_finite() && f.phi.is_finite() && f.mu_p_eff.is_finite() => {
                PointResult {
                    status: Status::Ok,
                    mu: Some(f.mu),
                    phi: Some(f.phi),
                    mu_p_eff: Some(f.mu_p_eff),
                    error: None,
                    wall_time_s: dt,
                    dem: None,
                }
            }
            Ok(f) => PointResult::failed(
                format!(
                    "non-finite result mu={} phi={} mu_p_eff={}",
                    f.mu, f.phi, f.mu_p_eff
                ),
                dt,
            ),
            Err(e) => PointResult::failed(e, dt),
        }
    }

    /// DEM packings compacted so far (the content-addressed cache; 0 without DEM).
    pub fn dem_packings(&self) -> usize {
        self.dem.as_ref().map_or(0, |d| d.packings())
    }

    /// Evaluates a batch of points (in order).
    pub fn evaluate_batch(&self, points: &[Point]) -> Vec<PointResult> {
        points.iter().map(|p| self.evaluate(p)).collect()
    }
}
