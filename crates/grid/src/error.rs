//! The one error type of `sweep-grid`.

use std::fmt;

/// Where in a grid file something was found: `file:line:column` (both 1-based).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The grid file as the user named it.
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub col: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file, self.line, self.col)
    }
}

/// Everything that can go wrong reading, validating or expanding a grid.
///
/// Every variant about the file's content carries the [`Location`] and the dotted key path
/// (`grid.I`, `physics.mu_dry`, `dem.friction.constant`) so the message points at the text.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The grid file (or a file it references) could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not YAML.
    #[error("{loc}: YAML syntax error: {message}")]
    Syntax {
        /// Where the parser stopped.
        loc: Location,
        /// The parser's message.
        message: String,
    },
    /// A key the format does not define (often a typo).
    #[error("{loc}: unknown key `{key}` in {section} (expected one of: {expected})")]
    UnknownKey {
        /// Where.
        loc: Location,
        /// The unknown key.
        key: String,
        /// The mapping it was found in (`top level`, `grid`, `physics`, `dem`).
        section: String,
        /// The keys that are allowed there.
        expected: String,
    },
    /// A required key is absent.
    #[error("{loc}: missing key `{key}`")]
    MissingKey {
        /// Where the enclosing mapping starts.
        loc: Location,
        /// The dotted key path.
        key: String,
    },
    /// A key appears twice in one mapping.
    #[error("{loc}: duplicate key `{key}`")]
    DuplicateKey {
        /// Where the second occurrence is.
        loc: Location,
        /// The dotted key path.
        key: String,
    },
    /// A value of the wrong YAML type.
    #[error("{loc}: `{key}`: expected {expected}, found {found}")]
    WrongType {
        /// Where.
        loc: Location,
        /// The dotted key path.
        key: String,
        /// What the format wants.
        expected: String,
        /// What the file has.
        found: String,
    },
    /// An axis (or the model list) with no values.
    #[error("{loc}: `{key}`: empty (at least one value is needed)")]
    Empty {
        /// Where.
        loc: Location,
        /// The dotted key path.
        key: String,
    },
    /// A linspace/logspace count below one.
    #[error("{loc}: `{key}`: n = {n} must be an integer >= 1")]
    BadCount {
        /// Where.
        loc: Location,
        /// The dotted key path.
        key: String,
        /// The count given.
        n: String,
    },
    /// NaN or an infinity.
    #[error("{loc}: `{key}` = {value}: not a finite number")]
    NotFinite {
        /// Where.
        loc: Location,
        /// The dotted key path.
        key: String,
        /// The value as written.
        value: String,
    },
    /// A number outside its physical range.
    #[error("{loc}: `{key}` = {value}: {reason}")]
    OutOfRange {
        /// Where.
        loc: Location,
        /// The dotted key path.
        key: String,
        /// The value.
        value: String,
        /// Which range it violates.
        reason: String,
    },
    /// The same value twice on one axis (it would give two rows with one id).
    #[error("{loc}: `{key}`: value {value} appears twice on the axis")]
    DuplicateValue {
        /// Where.
        loc: Location,
        /// The dotted key path.
        key: String,
        /// The repeated value.
        value: f64,
    },
    /// A model name that is not one of `meanfield`, `meanfield_ext`, `dem`.
    #[error("{loc}: `models`: unknown model `{name}` (expected meanfield, meanfield_ext or dem)")]
    UnknownModel {
        /// Where.
        loc: Location,
        /// The name given.
        name: String,
    },
    /// The expansion is larger than the allowed number of points.
    #[error("{file}: the grid expands to {count} points, more than the limit of {limit}; raise it with --max-points")]
    TooManyPoints {
        /// The grid file.
        file: String,
        /// The number of points (saturating at u64::MAX).
        count: u64,
        /// The limit in force.
        limit: u64,
    },
    /// A string that is not a point id.
    #[error("`{0}` is not a point id (expected 32 lowercase hex characters)")]
    BadPointId(String),
}
