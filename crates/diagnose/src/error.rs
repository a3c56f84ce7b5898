//! The crate's single error type.

use std::path::PathBuf;

/// Every failure of `sweep-diagnose`. Bad input names the file, row (1-based data row, the
/// header being row 0) and column.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The CSV layer failed (malformed quoting, unequal field counts, ...).
    #[error("{path}: CSV error: {message}")]
    Csv { path: PathBuf, message: String },
    /// The Parquet/Arrow layer failed.
    #[error("{path}: Parquet error: {message}")]
    Parquet { path: PathBuf, message: String },
    /// A required column is missing from the header.
    #[error("{path}: missing required column `{column}` (have: {have})")]
    MissingColumn {
        path: PathBuf,
        column: String,
        have: String,
    },
    /// One cell is unusable: not a number, not finite, or outside its physical range.
    #[error("{path}: row {row}, column `{column}`: {reason} (value `{value}`)")]
    BadCell {
        path: PathBuf,
        row: usize,
        column: String,
        value: String,
        reason: String,
    },
    /// An atlas directory cannot serve as the base model (missing columns, not a full grid,
    /// recordings outside its range).
    #[error("atlas {path}: {reason}")]
    Atlas { path: PathBuf, reason: String },
    /// The recordings cannot support the requested analysis.
    #[error("recordings unusable: {0}")]
    Insufficient(String),
    /// A parameter given by the caller is out of range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        name: String,
        value: String,
        reason: String,
    },
    /// The least-squares fit failed (singular normal matrix, non-finite residuals).
    #[error("fit of `{model}` failed: {reason}")]
    Fit { model: String, reason: String },
    /// An error from the physics core.
    #[error("physics: {0}")]
    Physics(#[from] sweep_physics::PhysicsError),
    /// Drawing a figure failed.
    #[error("figure {path}: {message}")]
    Plot { path: PathBuf, message: String },
    /// JSON serialisation failed.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Short alias used across the crate.
pub type Result<T> = std::result::Result<T, DiagnoseError>;

/// Builds an [`DiagnoseError::Io`] for `path`.
pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> DiagnoseError + '_ {
    move |source| DiagnoseError::Io {
        path: path.to_path_buf(),
        source,
    }
}
