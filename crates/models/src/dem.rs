//! The DEM as a sweep model.
//!
//! `sweep_dem::shear` (the plane-shear cell of Section 7) is being written in parallel; until it
//! exists in the `sweep-dem` crate this build refuses `models: [dem]` before anything runs with
//! [`ModelError::Unavailable`], rather than producing rows that look like results.

use crate::{ModelError, PointResult};
use sweep_grid::{Grid, Point};

/// The prepared DEM model of a grid.
pub(crate) struct DemModel {
    _private: (),
}

impl DemModel {
    pub(crate) fn new(_grid: &Grid) -> Result<DemModel, ModelError> {
        Err(ModelError::Unavailable {
            model: "dem",
            reason: "this build's sweep-dem has no plane-shear cell (sweep_dem::shear) yet".into(),
        })
    }

    pub(crate) fn evaluate(&self, _p: &Point) -> PointResult {
        PointResult::failed("dem unavailable in this build", 0.0)
    }
}
