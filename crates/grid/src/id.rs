//! Content-addressed point ids.
//!
//! The id is the first 16 bytes (32 hex characters) of blake3 over a canonical byte string:
//!
//! 1. the domain tag `b"sweep-point\0"` and [`crate::SCHEMA_VERSION`] as u32 LE;
//! 2. the model name, then a 0 byte;
//! 3. P/P*, b̃, ΔL, I as `f64::to_bits()` little-endian (−0.0 is normalised to 0.0 when parsing);
//! 4. μ_dry, μ_lub∞; then the closure: byte 0 for the paper's default, or byte 1 and the
//!    32-byte blake3 digest of the closure table file;
//! 5. `meanfield_ext` only: α, β, f_coeff, f_exponent;
//! 6. `dem` only: pressure_Pa, diameter_m, cell_x_d, cell_y_d, height_d, polydispersity,
//!    min_strain, strain_budget, window_strain (f64 bits), seed (u64 LE), friction (byte 0 = coated, or byte 1
//!    and μ_p bits), cohesion (f64 bits). `threads` is excluded: the DEM is bitwise
//!    deterministic in the number of threads.
//!
//! Only the settings a model reads enter its ids, so changing α does not recompute
//! `meanfield` points. The grid's name, its axis order and the other axes' values never enter.

use crate::{DemFriction, Grid, GridError, Model, Point, SCHEMA_VERSION};
use serde::Serialize;

/// A 128-bit point id.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PointId(pub [u8; 16]);

impl PointId {
    /// Lowercase hex, 32 characters.
    pub fn to_hex(&self) -> String {
        hex::encode(self.0)
    }

    /// Parses 32 hex characters (either case).
    pub fn from_hex(s: &str) -> Result<PointId, GridError> {
        let mut out = [0u8; 16];
        if s.len() != 32 {
            return Err(GridError::BadPointId(s.to_string()));
        }
        hex::decode_to_slice(s, &mut out).map_err(|_| GridError::BadPointId(s.to_string()))?;
        Ok(PointId(out))
    }
}

impl std::fmt::Display for PointId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.to_hex())
    }
}

impl std::fmt::Debug for PointId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PointId({})", self.to_hex())
    }
}

impl std::str::FromStr for PointId {
    type Err = GridError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PointId::from_hex(s)
    }
}

/// The fields of the canonical byte string, in order (what `sweep explain` prints).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Canonical {
    /// The id these fields hash to.
    pub point_id: String,
    /// Schema version.
    pub schema_version: u32,
    /// Model name.
    pub model: &'static str,
    /// P/P*.
    #[serde(rename = "P_over_Pstar")]
    pub p_over_pstar: f64,
    /// b̃.
    pub b_tilde: f64,
    /// ΔL.
    #[serde(rename = "delta_L")]
    pub delta_l: f64,
    /// I.
    #[serde(rename = "I")]
    pub i: f64,
    /// μ_dry.
    pub mu_dry: f64,
    /// μ_lub∞.
    pub mu_lub_inf: f64,
    /// `"paper_default"` or the closure table's blake3 digest (hex).
    pub closure: String,
    /// Extended model parameters (meanfield_ext only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_distribution: Option<CanonicalExt>,
    /// DEM settings (dem only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dem: Option<CanonicalDem>,
}

/// The extended model's hashed fields.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CanonicalExt {
    /// α of eq. (S2).
    pub alpha: f64,
    /// β of eq. (S2).
    pub beta: f64,
    /// 𝓕(I) coefficient, eq. (S3).
    pub f_coeff: f64,
    /// 𝓕(I) exponent, eq. (S3).
    pub f_exponent: f64,
}

/// The DEM's hashed fields.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CanonicalDem {
    /// P (Pa).
    #[serde(rename = "pressure_Pa")]
    pub pressure_pa: f64,
    /// d (m).
    pub diameter_m: f64,
    /// Cell x (d).
    pub cell_x_d: f64,
    /// Cell y (d).
    pub cell_y_d: f64,
    /// Height at rest (d).
    pub height_d: f64,
    /// Polydispersity.
    pub polydispersity: f64,
    /// Minimum strain.
    pub min_strain: f64,
    /// Strain budget.
    pub strain_budget: f64,
    /// Averaging window (strain).
    pub window_strain: f64,
    /// Packing seed.
    pub seed: u64,
    /// `"coated"` or `"constant:<mu_p>"`.
    pub friction: String,
    /// Cohesion.
    pub cohesion: f64,
}

/// Builds the canonical fields of a point.
pub fn canonical(grid: &Grid, p: &Point) -> Canonical {
    let ph = &grid.physics;
    let closure = match &ph.closure_table {
        None => "paper_default".to_string(),
        Some(c) => hex::encode(c.digest),
    };
    let contact_distribution = (p.model == Model::MeanFieldExt).then_some(CanonicalExt {
        alpha: ph.alpha,
        beta: ph.beta,
        f_coeff: ph.f_coeff,
        f_exponent: ph.f_exponent,
    });
    let dem = if p.model == Model::Dem {
        grid.dem.as_ref().map(|d| CanonicalDem {
            pressure_pa: d.pressure_pa,
            diameter_m: d.diameter_m,
            cell_x_d: d.cell_x_d,
            cell_y_d: d.cell_y_d,
            height_d: d.height_d,
            polydispersity: d.polydispersity,
            min_strain: d.min_strain,
            strain_budget: d.strain_budget,
            window_strain: d.window_strain,
            seed: d.seed,
            friction: match d.friction {
                DemFriction::Coated => "coated".to_string(),
                DemFriction::Constant(x) => format!("constant:{x}"),
            },
            cohesion: d.cohesion,
        })
    } else {
        None
    };
    Canonical {
        point_id: point_id(grid, p).to_hex(),
        schema_version: SCHEMA_VERSION,
        model: p.model.name(),
        p_over_pstar: p.p_over_pstar,
        b_tilde: p.b_tilde,
        delta_l: p.delta_l,
        i: p.i,
        mu_dry: ph.mu_dry,
        mu_lub_inf: ph.mu_lub_inf,
        closure,
        contact_distribution,
        dem,
    }
}

/// The canonical byte string of a point (module docs give the layout).
pub fn canonical_bytes(grid: &Grid, p: &Point) -> Vec<u8> {
    let mut b = Vec::with_capacity(160);
    let f = |b: &mut Vec<u8>, x: f64| b.extend_from_slice(&x.to_bits().to_le_bytes());
    b.extend_from_slice(b"sweep-point\0");
    b.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
    b.extend_from_slice(p.model.name().as_bytes());
    b.push(0);
    for x in [p.p_over_pstar, p.b_tilde, p.delta_l, p.i] {
        f(&mut b, x);
    }
    let ph = &grid.physics;
    f(&mut b, ph.mu_dry);
    f(&mut b, ph.mu_lub_inf);
    match &ph.closure_table {
        None => b.push(0),
        Some(c) => {
            b.push(1);
            b.extend_from_slice(&c.digest);
        }
    }
    if p.model == Model::MeanFieldExt {
        for x in [ph.alpha, ph.beta, ph.f_coeff, ph.f_exponent] {
            f(&mut b, x);
        }
    }
    if p.model == Model::Dem {
        if let Some(d) = &grid.dem {
            for x in [
                d.pressure_pa,
                d.diameter_m,
                d.cell_x_d,
                d.cell_y_d,
                d.height_d,
                d.polydispersity,
                d.min_strain,
                d.strain_budget,
                d.window_strain,
            ] {
                f(&mut b, x);
            }
            b.extend_from_slice(&d.seed.to_le_bytes());
            match d.friction {
                DemFriction::Coated => b.push(0),
                DemFriction::Constant(x) => {
                    b.push(1);
                    f(&mut b, x);
                }
            }
            f(&mut b, d.cohesion);
        }
    }
    b
}

/// The id of a point.
pub fn point_id(grid: &Grid, p: &Point) -> PointId {
    let h = blake3::hash(&canonical_bytes(grid, p));
    let mut out = [0u8; 16];
    out.copy_from_slice(&h.as_bytes()[..16]);
    PointId(out)
}
