//! The crate's one error type.

/// Every failure of `sweep-physics`: bad input names the parameter (or table row and column, or
/// sample index and field) and the offending value. No function of this crate returns NaN in place
/// of an error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicsError {
    /// A scalar parameter is non-physical (negative thickness, ΔL ≤ 0, μ_lub∞ ≥ μ_dry, I ≤ 0,
    /// P/P* ≤ 0, NaN or infinite, ...).
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name as it appears in the API (e.g. `delta_l`, `p_over_pstar`).
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Why it was rejected.
        reason: String,
    },
    /// A closure table row is invalid. `row` is the 0-based index into the rows passed to
    /// [`crate::Closure::from_rows`]; `column` is one of `mu_p, mu_c, mu_d, I0, phi_c, phi_m`.
    #[error("closure table row {row}, column `{column}` = {value}: {reason}")]
    ClosureTable {
        /// 0-based index of the row.
        row: usize,
        /// Column name as in the table file.
        column: &'static str,
        /// The rejected value.
        value: f64,
        /// Why it was rejected.
        reason: String,
    },
    /// A tribology sample is invalid. `index` is the 0-based index into the samples passed.
    #[error("tribology sample {index}, field `{field}` = {value}: {reason}")]
    InvalidSample {
        /// 0-based index of the sample.
        index: usize,
        /// Field name (`f_n`, `v`, `b`, `mu_p`).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Why it was rejected.
        reason: String,
    },
    /// The fit could not be carried out (too few samples, singular normal equations, ...).
    #[error("tribology fit failed: {reason}")]
    Fit {
        /// What went wrong.
        reason: String,
    },
    /// A DEM point given to the closure calibration ([`crate::closure_fit`]) is invalid or not
    /// steady. `index` is the 0-based index into the points passed.
    #[error("calibration point {index}, field `{field}` = {value}: {reason}")]
    CalibrationPoint {
        /// 0-based index of the point.
        index: usize,
        /// Field name (`i`, `mu`, `mu_stderr`, `phi`, `phi_stderr`, `steady`).
        field: &'static str,
        /// The rejected value (1 or 0 for `steady`).
        value: f64,
        /// Why it was rejected.
        reason: String,
    },
    /// The calibration data cannot determine a closure parameter (too few points, an inertial
    /// number range too narrow, singular normal equations, a fit running to a bound).
    #[error("calibration cannot determine `{parameter}`: {reason}")]
    CalibrationUndetermined {
        /// The closure parameter (`mu_c`, `mu_d`, `I0`, `phi_c`, `phi_m`) or law (`mu(I)`,
        /// `phi(I)`) concerned.
        parameter: &'static str,
        /// Why.
        reason: String,
    },
}
