//! grid.yaml parsing, lazy expansion and content-addressed point ids.
//!
//! A [`Grid`] is parsed from YAML with every error naming the file, line, column and key
//! ([`GridError`]). Its points are never materialised: [`Grid::point`] turns an index into a
//! [`Point`] by mixed-radix arithmetic, so a 10⁷-point grid costs a few axis vectors of memory.
//! [`Grid::point_id`] is the content address of a point (see [`id`]); [`Grid::canonical`] gives
//! back the fields it was built from (`sweep explain`).
//!
//! The format is documented in `docs/grid.md` and `sweeps/README.md`.

mod error;
pub mod id;
mod parse;

pub use error::{GridError, Location};
pub use id::{Canonical, PointId};

use std::path::{Path, PathBuf};

/// Version of the results schema and of the id's canonical byte string. Changing either
/// changes every id, so it is bumped together with `docs/schema.md`.
pub const SCHEMA_VERSION: u32 = 1;

/// Default limit on the number of points of one grid (`--max-points` raises it).
pub const DEFAULT_MAX_POINTS: u64 = 10_000_000;

/// The model a point is evaluated with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Model {
    /// Mean-field model, eqs. (8)–(12).
    MeanField,
    /// Extended mean-field model with the contact distribution of Appendix A, eqs. (S1)–(S3).
    MeanFieldExt,
    /// DEM plane-shear cell (Section 7).
    Dem,
}

impl Model {
    /// The name used in grid files and in the `model` column.
    pub fn name(self) -> &'static str {
        match self {
            Model::MeanField => "meanfield",
            Model::MeanFieldExt => "meanfield_ext",
            Model::Dem => "dem",
        }
    }

    /// Parses a model name as written in grid files.
    pub fn from_name(s: &str) -> Option<Model> {
        match s {
            "meanfield" => Some(Model::MeanField),
            "meanfield_ext" => Some(Model::MeanFieldExt),
            "dem" => Some(Model::Dem),
            _ => None,
        }
    }
}

impl std::fmt::Display for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The four axes of the paper's parameter space, each a sorted-as-written list of values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axes {
    /// P/P*, dimensionless pressure (eq. 10), > 0.
    pub p_over_pstar: Vec<f64>,
    /// b̃ = b/B, dimensionless coating thickness (eq. 4), ≥ 0.
    pub b_tilde: Vec<f64>,
    /// ΔL, width of the lubrication transition in log 𝓛 (eq. 8), > 0.
    pub delta_l: Vec<f64>,
    /// I, requested inertial number (eq. 2), > 0.
    pub i: Vec<f64>,
}

/// Closure table referenced by `physics.closure_table`: its path and the blake3 digest of its
/// bytes (the digest, not the path, enters point ids).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClosureRef {
    /// Path resolved against the grid file's directory.
    pub path: PathBuf,
    /// blake3 of the file's bytes.
    pub digest: [u8; 32],
}

/// `physics:` settings. Defaults are the paper's model values (Section 6 and Appendix A).
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsSettings {
    /// μ_dry of eq. (4) (model value 0.5).
    pub mu_dry: f64,
    /// μ_lub∞ of eq. (4) (model value 0.05), 0 ≤ μ_lub∞ < μ_dry.
    pub mu_lub_inf: f64,
    /// α of eq. (S2) (0.55).
    pub alpha: f64,
    /// β of eq. (S2) (2.65).
    pub beta: f64,
    /// Coefficient of 𝓕(I) = f_coeff · I^f_exponent, eq. (S3) (0.042).
    pub f_coeff: f64,
    /// Exponent of 𝓕(I) (0.5).
    pub f_exponent: f64,
    /// Closure table (μ_c, μ_d, I0, φ_c, φ_m against μ_p); `None` is the paper's default closure.
    pub closure_table: Option<ClosureRef>,
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        // These mirror sweep_physics::defaults and ContactDistribution::default(); a test in
        // sweep-models checks they agree (the grid crate does not depend on physics).
        PhysicsSettings {
            mu_dry: 0.5,
            mu_lub_inf: 0.05,
            alpha: 0.55,
            beta: 2.65,
            f_coeff: 0.042,
            f_exponent: 0.5,
            closure_table: None,
        }
    }
}

/// Interparticle friction used by the DEM.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DemFriction {
    /// The coated-grain law, eq. (8) at each contact's eq. (13), with the point's P/P*, b̃, ΔL.
    Coated,
    /// A constant μ_p (reference curves).
    Constant(f64),
}

/// `dem:` settings, read only when `models` has `dem`.
#[derive(Clone, Debug, PartialEq)]
pub struct DemSettings {
    /// Imposed pressure P (Pa).
    pub pressure_pa: f64,
    /// Mean grain diameter d (m).
    pub diameter_m: f64,
    /// Cell length along x in diameters.
    pub cell_x_d: f64,
    /// Cell length along y in diameters.
    pub cell_y_d: f64,
    /// Layer thickness at rest in diameters.
    pub height_d: f64,
    /// Relative half-width of the uniform diameter distribution (0 = monodisperse).
    pub polydispersity: f64,
    /// Strain before steady state may be declared.
    pub min_strain: f64,
    /// Strain after which a point that is not steady gives up (`not_steady`).
    pub strain_budget: f64,
    /// Averaging window (strain) of the measurements and of the steady-state test.
    pub window_strain: f64,
    /// Seed of the packing.
    pub seed: u64,
    /// Threads of one DEM point (not part of the id: the DEM is bitwise deterministic in threads).
    pub threads: usize,
    /// Interparticle friction.
    pub friction: DemFriction,
    /// Cohesion: pull-off force F_c between touching grains (N); 0 = none.
    pub cohesion: f64,
}

impl Default for DemSettings {
    fn default() -> Self {
        DemSettings {
            pressure_pa: 1000.0,
            diameter_m: 1e-3,
            cell_x_d: 20.0,
            cell_y_d: 20.0,
            height_d: 6.0,
            polydispersity: 0.1,
            min_strain: 2.0,
            strain_budget: 10.0,
            window_strain: 2.0,
            seed: 1,
            threads: 1,
            friction: DemFriction::Coated,
            cohesion: 0.0,
        }
    }
}

/// A parsed, validated grid.
#[derive(Clone, Debug)]
pub struct Grid {
    /// `name`: the sweep's name (the `sweep` column).
    pub name: String,
    /// `models`, in the order written (duplicates refused).
    pub models: Vec<Model>,
    /// `grid`: the four axes.
    pub axes: Axes,
    /// `physics`.
    pub physics: PhysicsSettings,
    /// `dem` (present only when `models` has `dem`).
    pub dem: Option<DemSettings>,
    /// `output`, as written (relative paths are relative to the working directory).
    pub output: Option<PathBuf>,
    /// The grid file's label (path as given) for messages.
    pub file: String,
    /// The grid file's text (stored in every Parquet file's metadata).
    pub text: String,
}

/// One point of a grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Position in the grid's expansion order.
    pub index: u64,
    /// Model.
    pub model: Model,
    /// P/P*.
    pub p_over_pstar: f64,
    /// b̃.
    pub b_tilde: f64,
    /// ΔL.
    pub delta_l: f64,
    /// I.
    pub i: f64,
}

impl Grid {
    /// Reads and validates a grid file. A closure table path is resolved against the file's
    /// directory.
    pub fn from_file(path: &Path) -> Result<Grid, GridError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| GridError::Io {
            file: file.clone(),
            source,
        })?;
        let base = path.parent().unwrap_or_else(|| Path::new("."));
        Grid::parse(&text, &file, base)
    }

    /// Parses and validates grid text. `file` labels errors; `base_dir` resolves relative
    /// closure-table paths.
    pub fn parse(text: &str, file: &str, base_dir: &Path) -> Result<Grid, GridError> {
        parse::parse(text, file, parse::ClosureSource::Dir(base_dir))
    }

    /// Parses grid text whose closure table (if any) was already resolved elsewhere: a worker
    /// gets the grid text and the table's [`ClosureRef`] from the coordinator and need not see
    /// the file.
    pub fn parse_resolved(
        text: &str,
        file: &str,
        closure: Option<ClosureRef>,
    ) -> Result<Grid, GridError> {
        parse::parse(text, file, parse::ClosureSource::Known(closure))
    }

    /// Number of points per model.
    pub fn points_per_model(&self) -> u64 {
        let a = &self.axes;
        [
            a.p_over_pstar.len(),
            a.b_tilde.len(),
            a.delta_l.len(),
            a.i.len(),
        ]
        .iter()
        .fold(1u64, |acc, &n| acc.saturating_mul(n as u64))
    }

    /// Number of points (saturating at `u64::MAX`).
    pub fn len(&self) -> u64 {
        self.points_per_model()
            .saturating_mul(self.models.len() as u64)
    }

    /// Whether the grid has no points (never true for a validated grid).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Refuses grids larger than `limit` points.
    pub fn check_limit(&self, limit: u64) -> Result<(), GridError> {
        let count = self.len();
        if count > limit {
            return Err(GridError::TooManyPoints {
                file: self.file.clone(),
                count,
                limit,
            });
        }
        Ok(())
    }

    /// The point at `index` in the fixed expansion order: models as written (outermost), then
    /// P/P*, b̃, ΔL and I (innermost, so one flow curve μ(I) is contiguous).
    pub fn point(&self, index: u64) -> Option<Point> {
        if index >= self.len() {
            return None;
        }
        let a = &self.axes;
        let mut r = index;
        let ni = a.i.len() as u64;
        let nd = a.delta_l.len() as u64;
        let nb = a.b_tilde.len() as u64;
        let np = a.p_over_pstar.len() as u64;
        let ii = (r % ni) as usize;
        r /= ni;
        let id = (r % nd) as usize;
        r /= nd;
        let ib = (r % nb) as usize;
        r /= nb;
        let ip = (r % np) as usize;
        r /= np;
        Some(Point {
            index,
            model: self.models[r as usize],
            p_over_pstar: a.p_over_pstar[ip],
            b_tilde: a.b_tilde[ib],
            delta_l: a.delta_l[id],
            i: a.i[ii],
        })
    }

    /// All points in order, lazily.
    pub fn iter(&self) -> impl Iterator<Item = Point> + '_ {
        (0..self.len()).map_while(move |k| self.point(k))
    }

    /// The content address of a point (see [`id`]).
    pub fn point_id(&self, p: &Point) -> PointId {
        id::point_id(self, p)
    }

    /// The fields a point's id is built from.
    pub fn canonical(&self, p: &Point) -> Canonical {
        id::canonical(self, p)
    }

    /// Finds the point with the given coordinates (used by `explain` to rebuild a row's point).
    pub fn find(&self, model: Model, p: f64, b: f64, dl: f64, i: f64) -> Option<Point> {
        let a = &self.axes;
        let pos = |v: &Vec<f64>, x: f64| v.iter().position(|y| y.to_bits() == x.to_bits());
        let im = self.models.iter().position(|m| *m == model)? as u64;
        let ip = pos(&a.p_over_pstar, p)? as u64;
        let ib = pos(&a.b_tilde, b)? as u64;
        let id = pos(&a.delta_l, dl)? as u64;
        let ii = pos(&a.i, i)? as u64;
        let idx = (((im * a.p_over_pstar.len() as u64 + ip) * a.b_tilde.len() as u64 + ib)
            * a.delta_l.len() as u64
            + id)
            * a.i.len() as u64
            + ii;
        self.point(idx)
    }
}
