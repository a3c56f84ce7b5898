//! Reading part files: metadata, the key columns for reconciliation, whole rows.

use crate::{io, meta_keys, StoreError};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use std::fs::File;
use std::path::{Path, PathBuf};
use sweep_grid::{Model, SCHEMA_VERSION};

/// The `.parquet` files directly under `dir`, sorted by name. A missing directory has none.
/// Hidden files and anything not ending in `.parquet` are ignored.
pub fn list_parts(dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(dir, "listing the results directory")(e)),
    };
    let mut out = Vec::new();
    for e in rd {
        let e = e.map_err(io(dir, "listing the results directory"))?;
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') || !name.ends_with(".parquet") {
            continue;
        }
        if e.file_type().map(|t| t.is_file()).unwrap_or(false) {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

/// A part file's key-value metadata and row count.
#[derive(Clone, Debug)]
pub struct FileMeta {
    /// `sweep.schema_version`.
    pub schema_version: String,
    /// `sweep.code_version`.
    pub code_version: String,
    /// `sweep.grid_name`.
    pub grid_name: String,
    /// `sweep.grid_yaml`.
    pub grid_yaml: String,
    /// Rows in the file.
    pub rows: u64,
}

fn corrupt(path: &Path, message: impl std::fmt::Display) -> StoreError {
    StoreError::Corrupt {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn open(path: &Path) -> Result<(ParquetRecordBatchReaderBuilder<File>, FileMeta), StoreError> {
    let f = File::open(path).map_err(io(path, "opening a results file"))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| corrupt(path, e))?;
    let md = b.metadata().file_metadata();
    let kv = |k: &str| {
        md.key_value_metadata()
            .and_then(|v| v.iter().find(|x| x.key == k))
            .and_then(|x| x.value.clone())
    };
    let meta = FileMeta {
        schema_version: kv(meta_keys::SCHEMA_VERSION)
            .ok_or_else(|| corrupt(path, format!("no `{}` metadata", meta_keys::SCHEMA_VERSION)))?,
        code_version: kv(meta_keys::CODE_VERSION).unwrap_or_default(),
        grid_name: kv(meta_keys::GRID_NAME).unwrap_or_default(),
        grid_yaml: kv(meta_keys::GRID_YAML).unwrap_or_default(),
        rows: md.num_rows().max(0) as u64,
    };
    if meta.schema_version != SCHEMA_VERSION.to_string() {
        return Err(StoreError::SchemaVersion {
            path: path.to_path_buf(),
            found: meta.schema_version,
            expected: SCHEMA_VERSION,
        });
    }
    Ok((b, meta))
}

/// Reads a part file's metadata (checks the schema version).
pub fn read_file_meta(path: &Path) -> Result<FileMeta, StoreError> {
    open(path).map(|(_, m)| m)
}

/// The columns that identify each row's point, for reconciliation.
#[derive(Clone, Debug, Default)]
pub struct KeyColumns {
    /// Point ids.
    pub point_id: Vec<[u8; 16]>,
    /// Models.
    pub model: Vec<Model>,
    /// P/P*.
    pub p_over_pstar: Vec<f64>,
    /// b̃.
    pub b_tilde: Vec<f64>,
    /// ΔL.
    pub delta_l: Vec<f64>,
    /// I.
    pub i: Vec<f64>,
}

const KEY_COLS: [&str; 6] = [
    "point_id",
    "model",
    "P_over_Pstar",
    "b_tilde",
    "delta_L",
    "I",
];

fn projected(
    path: &Path,
    b: ParquetRecordBatchReaderBuilder<File>,
    cols: &[&str],
) -> Result<Vec<RecordBatch>, StoreError> {
    let schema = b.schema().clone();
    let mut idx = Vec::with_capacity(cols.len());
    for c in cols {
        idx.push(
            schema
                .index_of(c)
                .map_err(|_| corrupt(path, format!("no column `{c}`")))?,
        );
    }
    let mask = ProjectionMask::roots(b.parquet_schema(), idx);
    let reader = b
        .with_projection(mask)
        .with_batch_size(65536)
        .build()
        .map_err(|e| corrupt(path, e))?;
    reader.map(|r| r.map_err(|e| corrupt(path, e))).collect()
}

fn f64_col<'a>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
) -> Result<&'a arrow::array::Float64Array, StoreError> {
    let c = batch
        .column_by_name(name)
        .ok_or_else(|| corrupt(path, format!("no column `{name}`")))?;
    if c.data_type() != &DataType::Float64 {
        return Err(corrupt(
            path,
            format!("column `{name}` is {}, not Float64", c.data_type()),
        ));
    }
    Ok(c.as_primitive::<Float64Type>())
}

fn str_col<'a>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
) -> Result<&'a arrow::array::StringArray, StoreError> {
    let c = batch
        .column_by_name(name)
        .ok_or_else(|| corrupt(path, format!("no column `{name}`")))?;
    c.as_string_opt::<i32>().ok_or_else(|| {
        corrupt(
            path,
            format!("column `{name}` is {}, not Utf8", c.data_type()),
        )
    })
}

fn parse_id(path: &Path, row: usize, s: &str) -> Result<[u8; 16], StoreError> {
    let mut id = [0u8; 16];
    if s.len() != 32 || hex::decode_to_slice(s, &mut id).is_err() {
        return Err(corrupt(
            path,
            format!("row {row}: `point_id` {s:?} is not 32 hex characters"),
        ));
    }
    Ok(id)
}

fn parse_model(path: &Path, row: usize, s: &str) -> Result<Model, StoreError> {
    Model::from_name(s).ok_or_else(|| corrupt(path, format!("row {row}: unknown model {s:?}")))
}

/// Reads only the point id, model and coordinate columns of a part file (fast: six columns).
/// Any problem names the file; callers treat a corrupt file as missing.
pub fn read_keys(path: &Path) -> Result<KeyColumns, StoreError> {
    let (b, meta) = open(path)?;
    let batches = projected(path, b, &KEY_COLS)?;
    let mut k = KeyColumns::default();
    let n = meta.rows as usize;
    k.point_id.reserve(n);
    let mut row = 0usize;
    for batch in &batches {
        let ids = str_col(path, batch, "point_id")?;
        let models = str_col(path, batch, "model")?;
        let cs = [
            f64_col(path, batch, "P_over_Pstar")?,
            f64_col(path, batch, "b_tilde")?,
            f64_col(path, batch, "delta_L")?,
            f64_col(path, batch, "I")?,
        ];
        if ids.null_count() > 0 || models.null_count() > 0 || cs.iter().any(|c| c.null_count() > 0)
        {
            return Err(corrupt(path, "null in a non-nullable key column"));
        }
        for j in 0..batch.num_rows() {
            k.point_id.push(parse_id(path, row + j, ids.value(j))?);
            k.model.push(parse_model(path, row + j, models.value(j))?);
        }
        k.p_over_pstar.extend(cs[0].values().iter().copied());
        k.b_tilde.extend(cs[1].values().iter().copied());
        k.delta_l.extend(cs[2].values().iter().copied());
        k.i.extend(cs[3].values().iter().copied());
        row += batch.num_rows();
    }
    Ok(k)
}

/// One stored row (the common columns and the DEM ones).
#[derive(Clone, Debug, PartialEq)]
pub struct StoredRow {
    /// Point id (hex).
    pub point_id: String,
    /// Sweep name.
    pub sweep: String,
    /// Model.
    pub model: Model,
    /// P/P*, b̃, ΔL, I.
    pub coords: [f64; 4],
    /// μ_dry, μ_lub∞.
    pub mu_dry: f64,
    /// μ_lub∞.
    pub mu_lub_inf: f64,
    /// μ.
    pub mu: Option<f64>,
    /// φ.
    pub phi: Option<f64>,
    /// μ_p,eff.
    pub mu_p_eff: Option<f64>,
    /// Status text.
    pub status: String,
    /// Error text.
    pub error: Option<String>,
    /// Wall time (s).
    pub wall_time_s: f64,
    /// DEM `steps` (null otherwise).
    pub steps: Option<i64>,
}

/// Reads every row of a part file (for `explain` and tests; not for the hot path).
pub fn read_rows(path: &Path) -> Result<(FileMeta, Vec<StoredRow>), StoreError> {
    let (b, meta) = open(path)?;
    let cols = [
        "point_id",
        "sweep",
        "model",
        "P_over_Pstar",
        "b_tilde",
        "delta_L",
        "I",
        "mu_dry",
        "mu_lub_inf",
        "mu",
        "phi",
        "mu_p_eff",
        "status",
        "error",
        "wall_time_s",
        "steps",
    ];
    let batches = projected(path, b, &cols)?;
    let mut out = Vec::with_capacity(meta.rows as usize);
    let mut row = 0usize;
    for batch in &batches {
        let ids = str_col(path, batch, "point_id")?;
        let sweep = str_col(path, batch, "sweep")?;
        let model = str_col(path, batch, "model")?;
        let status = str_col(path, batch, "status")?;
        let error = str_col(path, batch, "error")?;
        let f = |n| f64_col(path, batch, n);
        let (p, b_, dl, i) = (f("P_over_Pstar")?, f("b_tilde")?, f("delta_L")?, f("I")?);
        let (md, ml, mu, phi, mpe, wall) = (
            f("mu_dry")?,
            f("mu_lub_inf")?,
            f("mu")?,
            f("phi")?,
            f("mu_p_eff")?,
            f("wall_time_s")?,
        );
        let steps = batch
            .column_by_name("steps")
            .and_then(|c| c.as_primitive_opt::<Int64Type>())
            .ok_or_else(|| corrupt(path, "column `steps` is not Int64"))?;
        let opt = |a: &arrow::array::Float64Array, j: usize| (!a.is_null(j)).then(|| a.value(j));
        for j in 0..batch.num_rows() {
            parse_id(path, row + j, ids.value(j))?;
            out.push(StoredRow {
                point_id: ids.value(j).to_string(),
                sweep: sweep.value(j).to_string(),
                model: parse_model(path, row + j, model.value(j))?,
                coords: [p.value(j), b_.value(j), dl.value(j), i.value(j)],
                mu_dry: md.value(j),
                mu_lub_inf: ml.value(j),
                mu: opt(mu, j),
                phi: opt(phi, j),
                mu_p_eff: opt(mpe, j),
                status: status.value(j).to_string(),
                error: (!error.is_null(j)).then(|| error.value(j).to_string()),
                wall_time_s: wall.value(j),
                steps: (!steps.is_null(j)).then(|| steps.value(j)),
            });
        }
        row += batch.num_rows();
    }
    Ok((meta, out))
}
