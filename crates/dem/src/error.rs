//! The crate's one error type.

/// Every failure of `sweep-dem`. Bad input names the parameter and its value; a broken run names
/// the particle (its stable id) and the step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemError {
    /// A scalar parameter is non-physical (negative radius, e outside (0, 1], NaN, ...).
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name as it appears in the API.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Why it was rejected.
        reason: String,
    },
    /// The time step exceeds the allowed fraction of the Rayleigh time of the smallest mobile
    /// grain (see [`crate::contact::MAX_DT_OVER_RAYLEIGH`]).
    #[error(
        "time step {dt:e} s exceeds {max_fraction} x the Rayleigh time {rayleigh:e} s (limit {limit:e} s)"
    )]
    TimeStepTooLarge {
        /// The requested time step (s).
        dt: f64,
        /// The largest accepted time step (s).
        limit: f64,
        /// The Rayleigh time of the smallest mobile grain (s).
        rayleigh: f64,
        /// The allowed fraction of the Rayleigh time.
        max_fraction: f64,
    },
    /// The particle set or geometry cannot be simulated as asked (box too small for the
    /// decomposition, duplicate ids, a grain outside the box, ...).
    #[error("invalid setup: {0}")]
    InvalidSetup(String),
    /// A distributed run stopped because another rank's slab failed (its error, as text).
    #[error("rank {rank} stopped the run: {message}")]
    OnOtherRank {
        /// The rank whose slab failed first (lowest rank among the failing ones).
        rank: usize,
        /// Its error message.
        message: String,
    },
    /// A position, velocity or force became NaN or infinite.
    #[error("non-finite {field} of particle {particle} at step {step}")]
    NonFinite {
        /// Stable id of the particle.
        particle: u32,
        /// Step at which it was detected.
        step: u64,
        /// Which quantity (`position`, `velocity`, `angular velocity`).
        field: &'static str,
    },
    /// Two grains overlap by more than the allowed fraction of the smaller diameter: the time
    /// step is too large for the impact speeds, or the pressure too high for the stiffness.
    #[error(
        "runaway overlap between particles {particle} and {partner} at step {step}: {overlap_over_d:.4} of a diameter (limit {limit})"
    )]
    RunawayOverlap {
        /// Stable id of the lower-id grain of the pair.
        particle: u32,
        /// Stable id of its partner.
        partner: u32,
        /// Step at which it was detected.
        step: u64,
        /// Overlap divided by the smaller diameter.
        overlap_over_d: f64,
        /// The limit that was exceeded.
        limit: f64,
    },
    /// The friction law was rejected by `sweep-physics`.
    #[error(transparent)]
    Physics(#[from] sweep_physics::PhysicsError),
}

/// Validation helpers shared by the modules.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, DemError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DemError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0".into(),
        })
    }
}

pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, DemError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(DemError::InvalidParameter {
            name,
            value,
            reason: "must be finite and >= 0".into(),
        })
    }
}

pub(crate) fn in_range(name: &'static str, value: f64, lo: f64, hi: f64) -> Result<f64, DemError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(DemError::InvalidParameter {
            name,
            value,
            reason: format!("must be in [{lo}, {hi}]"),
        })
    }
}
