//! The one error type of `sweep-atlas`. Every variant that comes from an input names the file.

use std::path::PathBuf;

/// Everything that can go wrong while assembling an atlas or drawing its figures.
///
/// Bad input is always reported before anything is published: an existing atlas is left intact.
#[derive(Debug, thiserror::Error)]
pub enum AtlasError {
    /// The results directory does not exist or is not a directory.
    #[error("results directory {dir}: {reason}")]
    NotADirectory { dir: PathBuf, reason: String },

    /// No `.parquet` part file was found under the results directory.
    #[error("no part files (*.parquet) under {dir}: nothing to assemble")]
    NoPartFiles { dir: PathBuf },

    /// Filesystem failure on a named path (read, stat, write, rename, fsync).
    #[error("{path}: {op}: {source}")]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },

    /// The Parquet reader or writer refused a file (corrupt, truncated, not Parquet).
    #[error("{file}: not a readable Parquet file (corrupt or truncated?): {reason}")]
    Parquet { file: PathBuf, reason: String },

    /// The `sweep.schema_version` key-value metadata is missing.
    #[error(
        "{file}: key-value metadata `sweep.schema_version` is missing (not a sweep part file?)"
    )]
    MissingSchemaVersion { file: PathBuf },

    /// The file was written with a schema version this atlas does not read.
    #[error(
        "{file}: schema version {found:?} is not supported (this atlas reads version {expected:?})"
    )]
    UnsupportedSchemaVersion {
        file: PathBuf,
        found: String,
        expected: &'static str,
    },

    /// A column required by the results schema is absent.
    #[error("{file}: column `{column}` is missing")]
    MissingColumn { file: PathBuf, column: &'static str },

    /// A column that the results schema does not define.
    #[error("{file}: unexpected column `{column}` (not in results schema version 1)")]
    UnexpectedColumn { file: PathBuf, column: String },

    /// A column has the wrong Arrow type.
    #[error("{file}: column `{column}` has type {found}, expected {expected}")]
    ColumnType {
        file: PathBuf,
        column: &'static str,
        found: String,
        expected: String,
    },

    /// A value breaks the schema: a null in a non-nullable column, an unknown model or status,
    /// a malformed point id, a non-finite coordinate.
    #[error("{file}: row {row}, column `{column}`: {reason}")]
    BadValue {
        file: PathBuf,
        row: usize,
        column: &'static str,
        reason: String,
    },

    /// An Arrow compute kernel failed (should not happen on validated input).
    #[error("{context}: arrow: {reason}")]
    Arrow { context: String, reason: String },

    /// Invalid physics settings for the reference curves.
    #[error("reference curves for {curve}: {reason}")]
    Physics { curve: String, reason: String },

    /// The plotting backend failed.
    #[error("figure {file}: {reason}")]
    Plot { file: PathBuf, reason: String },

    /// `--out` points inside a place it must not (for example a part file path).
    #[error("atlas output {path}: {reason}")]
    BadOutput { path: PathBuf, reason: String },
}

impl AtlasError {
    pub(crate) fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        AtlasError::Io {
            path: path.into(),
            op,
            source,
        }
    }

    pub(crate) fn arrow(context: impl Into<String>, e: impl std::fmt::Display) -> Self {
        AtlasError::Arrow {
            context: context.into(),
            reason: e.to_string(),
        }
    }
}
