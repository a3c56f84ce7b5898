//! Summariser: the atlas dataset with derived flow-curve columns, and its figures.
//!
//! `sweep atlas DIR [--out ATLAS_DIR]` reads every per-point part file under `DIR` (results
//! schema version 1, `docs/schema.md`), validates it, deduplicates by `point_id`, sorts by
//! (model, P/P*, b̃, ΔL, I), adds per-flow-curve columns ([`mod@derive`]) and publishes atomically:
//! `atlas.parquet` (zstd, byte-identical for the same inputs), `manifest.json` (inputs with size,
//! mtime and BLAKE3, used for incremental rebuilds), `figures/*.png|svg` and `index.html`.
//! The layout and the definitions are documented in `docs/atlas.md`.

pub mod assemble;
pub mod build;
pub mod derive;
pub mod error;
pub mod figures;
pub mod fixture;
pub mod html;
pub mod read;
pub mod schema;

pub use assemble::{assemble, Assembled, Curve, CurveKey};
pub use build::{
    build, default_out_dir, read_atlas, AtlasOptions, BuildReport, Manifest, ManifestEntry,
    ATLAS_FILE,
};
pub use derive::{analyse, CurveSummary, Sample, Weakening};
pub use error::AtlasError;
pub use read::{discover, read_part, PartFile, PartMeta};
