//! Evaluates one grid point with the model it names (mean-field, extended mean-field, DEM); pure.
