//! CANDIDATE models: the base mean-field model (eqs. 2–3, 8–12, built on `sweep-physics`) with
//! its free calibration parameters ([`layout`]), and the mechanism library ([`mechanism`]), each
//! an extension that reduces to the base model when its strength is zero; [`family`] evaluates
//! them at recorded conditions.
//!
//! This is what the diagnosis fits. The synthetic truths in [`crate::truth`] and
//! [`crate::outfamily`] share no code with it.

pub mod batch;
pub mod family;
pub mod layout;
pub mod mechanism;

pub use family::{Prediction, RheoFamily, CLOSURE_LOG10_K_DEFAULT};
pub use layout::{Layout, SizeModel, CLOSURE_NAMES, MAX_SIZE_LEVELS};
pub use mechanism::{
    MechInfo, Mechanism, COHESION_D_REF, RATE_I_REF, STIFFNESS_C_DELTA, STIFFNESS_P_REF,
};

/// K² of the default closure's sigmoid g(μ_p) = μ_p²/(μ_p² + K²) (normalised to g(μ_dry) = 1),
/// the shape of `Closure::paper_default`.
pub const CLOSURE_K2: f64 = 0.019022;

/// Which base model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseKind {
    /// eqs. (8)–(12): μ_p at the mean lubrication number.
    MeanField,
    /// Appendix A, eqs. (S1)–(S3): μ_p averaged over the distribution of contact 𝓛.
    MeanFieldExt,
    /// The flow curves of an atlas directory, interpolated ([`crate::atlas_base`]).
    Atlas,
}

impl BaseKind {
    pub fn name(self) -> &'static str {
        match self {
            BaseKind::MeanField => "meanfield",
            BaseKind::MeanFieldExt => "meanfield_ext",
            BaseKind::Atlas => "atlas",
        }
    }
}
