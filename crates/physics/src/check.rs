//! Small validation helpers shared by the modules: each returns a typed error naming the
//! parameter, so no function propagates NaN.

use crate::PhysicsError;

pub(crate) fn invalid(name: &'static str, value: f64, reason: &str) -> PhysicsError {
    PhysicsError::InvalidParameter {
        name,
        value,
        reason: reason.to_string(),
    }
}

pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64, PhysicsError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(name, value, "must be a finite number"))
    }
}

pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, PhysicsError> {
    finite(name, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(invalid(name, value, "must be > 0"))
    }
}

pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, PhysicsError> {
    finite(name, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(invalid(name, value, "must be >= 0"))
    }
}
