//! Recordings in, model calibration, mismatch location, mechanism identification.
//!
//! The loop (`docs/diagnose.md`): read recordings ([`recordings`]), calibrate the base model by
//! weighted least squares ([`lm`], [`models`]), locate structure in the error-normalised residuals
//! ([`locate`]), fit every mechanism of the library, rank them by AICc and by leave-one-level-out
//! cross-validation, accept one only if it passes all tests ([`diagnose`]), and report
//! ([`report`]). [`truth`] writes synthetic recordings with one hidden mechanism, from models
//! that share no code with [`models`]; [`tribo`] is the same loop for four-ball data.

pub mod atlas_base;
pub mod dem;
pub mod diagnose;
pub mod error;
pub mod lm;
pub mod locate;
pub mod models;
pub mod outfamily;
pub mod recordings;
pub mod report;
pub mod rheo;
pub mod rng;
pub mod stats;
pub mod tribo;
pub mod truth;
pub mod validation;
pub mod verdict;

pub use error::{DiagnoseError, Result};
