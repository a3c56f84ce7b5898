//! Hertz-Mindlin DEM engine with tangential history, domain decomposition and plane shear (pure library).
