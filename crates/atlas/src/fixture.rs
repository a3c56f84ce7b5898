//! Writing part files in the results schema version 1 — for tests, examples and fixtures of
//! downstream readers. The production writer is `sweep-store`; this one is written from the
//! documented schema alone, so the atlas's tests exercise the contract, not a shared code path.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use crate::error::AtlasError;
use crate::read::PartMeta;
use crate::schema::{
    result_columns, ColType, KEY_CODE_VERSION, KEY_GRID_NAME, KEY_GRID_YAML, KEY_SCHEMA_VERSION,
    SCHEMA_VERSION,
};

/// One result row, every column of the schema.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct PartRow {
    pub point_id: String,
    pub sweep: String,
    pub model: String,
    pub p_over_pstar: f64,
    pub b_tilde: f64,
    pub delta_l: f64,
    pub i: f64,
    pub mu_dry: f64,
    pub mu_lub_inf: f64,
    pub mu: Option<f64>,
    pub phi: Option<f64>,
    pub mu_p_eff: Option<f64>,
    pub status: String,
    pub error: Option<String>,
    pub wall_time_s: f64,
    pub mu_stderr: Option<f64>,
    pub phi_stderr: Option<f64>,
    pub i_measured: Option<f64>,
    pub strain: Option<f64>,
    pub steps: Option<i64>,
    pub n_particles: Option<i64>,
    pub steady: Option<bool>,
    pub pressure_pa: Option<f64>,
    pub diameter_m: Option<f64>,
    pub contact_alpha: Option<f64>,
    pub contact_beta: Option<f64>,
    pub contact_peak: Option<f64>,
}

impl PartRow {
    /// A mean-field-like `ok` row; `point_id` is a content hash of the model and parameters
    /// (not the grid crate's id, which fixtures do not need to reproduce).
    #[allow(clippy::too_many_arguments)]
    pub fn ok(
        sweep: &str,
        model: &str,
        p_over_pstar: f64,
        b_tilde: f64,
        delta_l: f64,
        i: f64,
        mu: f64,
        phi: f64,
    ) -> PartRow {
        let mut r = PartRow {
            sweep: sweep.into(),
            model: model.into(),
            p_over_pstar,
            b_tilde,
            delta_l,
            i,
            mu_dry: 0.5,
            mu_lub_inf: 0.05,
            mu: Some(mu),
            phi: Some(phi),
            mu_p_eff: Some(0.3),
            status: "ok".into(),
            wall_time_s: 1e-6,
            ..PartRow::default()
        };
        r.point_id = r.content_id();
        r
    }

    /// 32 hex characters of BLAKE3 over the model and the six parameters' bits.
    pub fn content_id(&self) -> String {
        let mut h = blake3::Hasher::new();
        h.update(b"fixture\0");
        h.update(self.model.as_bytes());
        for v in [
            self.p_over_pstar,
            self.b_tilde,
            self.delta_l,
            self.i,
            self.mu_dry,
            self.mu_lub_inf,
        ] {
            h.update(&v.to_bits().to_le_bytes());
        }
        h.finalize().to_hex()[..32].to_string()
    }
}

/// Metadata for fixtures: grid `name`, code version `fixture`, and a one-line grid text.
pub fn meta(grid_name: &str) -> PartMeta {
    PartMeta {
        grid_name: grid_name.into(),
        code_version: "fixture".into(),
        grid_yaml: format!("name: {grid_name}\n"),
    }
}

/// The Arrow schema of part files (no key-value metadata).
pub fn part_schema() -> Arc<Schema> {
    Arc::new(Schema::new(
        result_columns()
            .iter()
            .map(|c| Field::new(c.name, c.ty.data_type(), c.nullable))
            .collect::<Vec<_>>(),
    ))
}

/// The rows as an Arrow batch in the part-file schema.
pub fn batch(rows: &[PartRow]) -> Result<RecordBatch, AtlasError> {
    let s = |f: fn(&PartRow) -> &str| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let os = |f: fn(&PartRow) -> Option<&str>| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let d = |f: fn(&PartRow) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let od = |f: fn(&PartRow) -> Option<f64>| -> ArrayRef {
        Arc::new(Float64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let oi = |f: fn(&PartRow) -> Option<i64>| -> ArrayRef {
        Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let cols: Vec<ArrayRef> = vec![
        s(|r| &r.point_id),
        s(|r| &r.sweep),
        s(|r| &r.model),
        d(|r| r.p_over_pstar),
        d(|r| r.b_tilde),
        d(|r| r.delta_l),
        d(|r| r.i),
        d(|r| r.mu_dry),
        d(|r| r.mu_lub_inf),
        od(|r| r.mu),
        od(|r| r.phi),
        od(|r| r.mu_p_eff),
        s(|r| &r.status),
        os(|r| r.error.as_deref()),
        d(|r| r.wall_time_s),
        od(|r| r.mu_stderr),
        od(|r| r.phi_stderr),
        od(|r| r.i_measured),
        od(|r| r.strain),
        oi(|r| r.steps),
        oi(|r| r.n_particles),
        Arc::new(BooleanArray::from(
            rows.iter().map(|r| r.steady).collect::<Vec<_>>(),
        )),
        od(|r| r.pressure_pa),
        od(|r| r.diameter_m),
        od(|r| r.contact_alpha),
        od(|r| r.contact_beta),
        od(|r| r.contact_peak),
    ];
    debug_assert_eq!(cols.len(), result_columns().len());
    debug_assert!(result_columns()
        .iter()
        .zip(&cols)
        .all(|(c, a)| c.ty != ColType::Str || a.data_type() == &c.ty.data_type()));
    RecordBatch::try_new(part_schema(), cols).map_err(|e| AtlasError::arrow("fixture batch", e))
}

/// Encode rows as a part file with the given metadata; `schema_version` overrides the version
/// key (`None` = the supported one) so that tests can write other versions.
pub fn encode(
    rows: &[PartRow],
    meta: &PartMeta,
    schema_version: Option<&str>,
) -> Result<Vec<u8>, AtlasError> {
    let kv = vec![
        KeyValue::new(
            KEY_SCHEMA_VERSION.into(),
            schema_version.unwrap_or(SCHEMA_VERSION).to_string(),
        ),
        KeyValue::new(KEY_CODE_VERSION.into(), meta.code_version.clone()),
        KeyValue::new(KEY_GRID_NAME.into(), meta.grid_name.clone()),
        KeyValue::new(KEY_GRID_YAML.into(), meta.grid_yaml.clone()),
    ];
    let zstd = ZstdLevel::try_new(3).map_err(|e| AtlasError::arrow("zstd", e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(zstd))
        .set_key_value_metadata(Some(kv))
        .build();
    let mut buf = Vec::new();
    let b = batch(rows)?;
    let mut w = ArrowWriter::try_new(&mut buf, part_schema(), Some(props))
        .map_err(|e| AtlasError::arrow("fixture writer", e))?;
    w.write(&b)
        .map_err(|e| AtlasError::arrow("fixture writer", e))?;
    w.close()
        .map_err(|e| AtlasError::arrow("fixture writer", e))?;
    Ok(buf)
}

/// Write a part file (creating parent directories).
pub fn write_part(path: &Path, rows: &[PartRow], meta: &PartMeta) -> Result<(), AtlasError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| AtlasError::io(dir, "create directory", e))?;
    }
    let bytes = encode(rows, meta, None)?;
    std::fs::write(path, bytes).map_err(|e| AtlasError::io(path, "write", e))
}
