//! Default parameter values from the paper.

/// Dry interparticle friction used by the model and the DEM (Section 6): higher than measured so
/// that the bulk μ_c, φ_c match the experiments; it stands for the uncoated d = 3 mm beads.
pub const MODEL_MU_DRY: f64 = 0.5;
/// Asymptotic lubricated friction used by the model and the DEM (Section 6).
pub const MODEL_MU_LUB_INF: f64 = 0.05;
/// Measured dry glass–glass friction (Section 4.1, four-ball tribometer).
pub const MEASURED_MU_DRY: f64 = 0.11;
/// Measured asymptotic lubricated friction, eq. (4).
pub const MEASURED_MU_LUB_INF: f64 = 0.02;
/// Length scale B of eq. (4), m (287 nm).
pub const B_M: f64 = 287e-9;
/// Viscosity of the non-reticulated PDMS, Pa s (Section 5).
pub const ETA_PA_S: f64 = 0.750;
/// Intrinsic density of the glass grains, kg m⁻³.
pub const RHO_GRAIN: f64 = 2500.0;
/// Density of the PDMS coating, kg m⁻³.
pub const RHO_POLYMER: f64 = 970.0;
/// Inner radius of the annular shear cell, m (Section 3).
pub const RHEOMETER_R_IN: f64 = 0.044;
/// Outer radius of the annular shear cell, m (Section 3).
pub const RHEOMETER_R_OUT: f64 = 0.090;
/// Default width of the lubrication transition ΔL used in Figs. 5, 6 and 8.
pub const DELTA_L: f64 = 0.9;
/// eq. (S2) amplitude α.
pub const DIST_ALPHA: f64 = 0.55;
/// eq. (S2) exponent β.
pub const DIST_BETA: f64 = 2.65;
/// eq. (S3): 𝓕(I) = 0.042 √I, coefficient.
pub const DIST_F_COEFF: f64 = 0.042;
/// eq. (S3): 𝓕(I) = 0.042 √I, exponent.
pub const DIST_F_EXPONENT: f64 = 0.5;
