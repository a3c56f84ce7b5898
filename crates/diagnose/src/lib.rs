//! Recordings in, model calibration, mismatch location, mechanism identification.
