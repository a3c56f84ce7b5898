//! Finding part files under a results directory and reading them against the results schema.

use std::collections::BTreeMap;
use std::fs;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::UNIX_EPOCH;

use arrow::array::{Array, ArrayRef, Float64Array, RecordBatch, StringArray};
use arrow::compute::cast;
use bytes::Bytes;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::error::AtlasError;
use crate::schema::{
    result_columns, rows_schema, ColType, KEY_CODE_VERSION, KEY_GRID_NAME, KEY_GRID_YAML,
    KEY_SCHEMA_VERSION, MODELS, SCHEMA_VERSION, STATUSES,
};

/// File name of the atlas manifest; a directory holding one that names our format is an atlas,
/// never a results directory, and is skipped by discovery.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Value of the manifest's `format` key.
pub const MANIFEST_FORMAT: &str = "sweep-atlas";

/// A part file found under the results directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartFile {
    /// Path relative to the results directory, `/`-separated (the `source_file` column).
    pub rel: String,
    /// Full path.
    pub path: PathBuf,
    /// Size in bytes.
    pub size: u64,
    /// Modification time, nanoseconds since the Unix epoch (0 if the filesystem has none).
    pub mtime_ns: u64,
}

/// The grid metadata a part file carries.
#[derive(
    Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct PartMeta {
    pub grid_name: String,
    pub code_version: String,
    pub grid_yaml: String,
}

/// A part file, read and validated.
#[derive(Clone, Debug)]
pub struct PartData {
    /// Rows in the in-memory layout ([`rows_schema`]): results columns + `source_file`.
    pub batch: RecordBatch,
    pub meta: PartMeta,
    /// BLAKE3 of the file's bytes, hex.
    pub blake3: String,
}

/// Whether a directory entry name is hidden or a staging area (`.x`, `_x`): skipped, like
/// pyarrow's dataset discovery does, so that writers' temporary directories are never read.
fn is_hidden(name: &str) -> bool {
    name.starts_with('.') || name.starts_with('_')
}

/// Whether `dir` holds an atlas (a manifest of our format): atlases are outputs, not inputs.
fn is_atlas_dir(dir: &Path) -> bool {
    let Ok(text) = fs::read_to_string(dir.join(MANIFEST_FILE)) else {
        return false;
    };
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| {
            v.get("format")
                .and_then(|f| f.as_str())
                .map(|f| f == MANIFEST_FORMAT)
        })
        .unwrap_or(false)
}

/// All part files under `root` (recursively), sorted by relative path.
///
/// Skips: non-`.parquet` files; hidden or staging entries (`.x`, `_x`); symbolic links to
/// directories; the directory `exclude` (the atlas being written) and any other atlas directory.
pub fn discover(root: &Path, exclude: Option<&Path>) -> Result<Vec<PartFile>, AtlasError> {
    let meta = fs::metadata(root).map_err(|e| AtlasError::NotADirectory {
        dir: root.to_path_buf(),
        reason: e.to_string(),
    })?;
    if !meta.is_dir() {
        return Err(AtlasError::NotADirectory {
            dir: root.to_path_buf(),
            reason: "not a directory".into(),
        });
    }
    let exclude = exclude.and_then(|p| fs::canonicalize(p).ok());
    let mut out = Vec::new();
    walk(root, "", exclude.as_deref(), &mut out)?;
    out.sort_by(|a, b| a.rel.cmp(&b.rel));
    Ok(out)
}

fn walk(
    dir: &Path,
    prefix: &str,
    exclude: Option<&Path>,
    out: &mut Vec<PartFile>,
) -> Result<(), AtlasError> {
    let rd = fs::read_dir(dir).map_err(|e| AtlasError::io(dir, "read directory", e))?;
    let mut entries = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| AtlasError::io(dir, "read directory", e))?;
        entries.push(entry);
    }
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let Some(name) = entry.file_name().to_str().map(str::to_owned) else {
            continue; // non-UTF-8 names cannot be part files of ours
        };
        if is_hidden(&name) {
            continue;
        }
        let path = entry.path();
        let ft = entry
            .file_type()
            .map_err(|e| AtlasError::io(&path, "stat", e))?;
        let rel = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}/{name}")
        };
        if ft.is_dir() {
            if let Some(ex) = exclude {
                if fs::canonicalize(&path).ok().as_deref() == Some(ex) {
                    continue;
                }
            }
            if is_atlas_dir(&path) {
                continue;
            }
            walk(&path, &rel, exclude, out)?;
        } else if name.ends_with(".parquet") {
            // Follows a symlink to a file; a dangling link is reported.
            let md = fs::metadata(&path).map_err(|e| AtlasError::io(&path, "stat", e))?;
            if !md.is_file() {
                continue;
            }
            let mtime_ns = md
                .modified()
                .ok()
                .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0);
            out.push(PartFile {
                rel,
                path,
                size: md.len(),
                mtime_ns,
            });
        }
    }
    Ok(())
}

/// Read one part file, validate it against the results schema version 1 and return its rows
/// (with `source_file` = `rel`).
pub fn read_part(path: &Path, rel: &str) -> Result<PartData, AtlasError> {
    let bytes = fs::read(path).map_err(|e| AtlasError::io(path, "read", e))?;
    let blake3 = blake3::hash(&bytes).to_hex().to_string();
    let bytes = Bytes::from(bytes);
    // The Parquet decoder is not guaranteed panic-free on hostile bytes; a corrupt file must be an
    // error naming the file, never a crash.
    let decoded = catch_unwind(AssertUnwindSafe(|| decode(bytes)));
    let (meta_kv, batches, file_schema) = match decoded {
        Ok(Ok(x)) => x,
        Ok(Err(reason)) => {
            return Err(AtlasError::Parquet {
                file: path.to_path_buf(),
                reason,
            })
        }
        Err(_) => {
            return Err(AtlasError::Parquet {
                file: path.to_path_buf(),
                reason: "the decoder panicked".into(),
            })
        }
    };
    let file = path.to_path_buf();
    let version = meta_kv
        .get(KEY_SCHEMA_VERSION)
        .ok_or_else(|| AtlasError::MissingSchemaVersion { file: file.clone() })?;
    if version != SCHEMA_VERSION {
        return Err(AtlasError::UnsupportedSchemaVersion {
            file,
            found: version.clone(),
            expected: SCHEMA_VERSION,
        });
    }
    let meta = PartMeta {
        grid_name: meta_kv.get(KEY_GRID_NAME).cloned().unwrap_or_default(),
        code_version: meta_kv.get(KEY_CODE_VERSION).cloned().unwrap_or_default(),
        grid_yaml: meta_kv.get(KEY_GRID_YAML).cloned().unwrap_or_default(),
    };

    // Column set and types.
    for f in file_schema.fields() {
        if !result_columns().iter().any(|c| c.name == f.name()) {
            return Err(AtlasError::UnexpectedColumn {
                file,
                column: f.name().clone(),
            });
        }
    }
    let mut indices = Vec::with_capacity(result_columns().len());
    for c in result_columns() {
        let Some((idx, f)) = file_schema.column_with_name(c.name) else {
            return Err(AtlasError::MissingColumn {
                file,
                column: c.name,
            });
        };
        if !c.ty.accepts(f.data_type()) {
            return Err(AtlasError::ColumnType {
                file,
                column: c.name,
                found: f.data_type().to_string(),
                expected: c.ty.data_type().to_string(),
            });
        }
        indices.push(idx);
    }

    let n_rows: usize = batches.iter().map(|b| b.num_rows()).sum();
    let mut columns: Vec<ArrayRef> = Vec::with_capacity(indices.len() + 1);
    for (c, &idx) in result_columns().iter().zip(&indices) {
        let parts: Vec<ArrayRef> = batches.iter().map(|b| b.column(idx).clone()).collect();
        let parts_ref: Vec<&dyn Array> = parts.iter().map(|a| a.as_ref()).collect();
        let mut arr: ArrayRef = if parts_ref.is_empty() {
            arrow::array::new_empty_array(&c.ty.data_type())
        } else {
            arrow::compute::concat(&parts_ref).map_err(|e| AtlasError::Parquet {
                file: file.clone(),
                reason: e.to_string(),
            })?
        };
        if arr.data_type() != &c.ty.data_type() {
            arr = cast(&arr, &c.ty.data_type()).map_err(|e| AtlasError::Parquet {
                file: file.clone(),
                reason: e.to_string(),
            })?;
        }
        if !c.nullable && arr.null_count() > 0 {
            let row = (0..arr.len()).find(|&i| arr.is_null(i)).unwrap_or(0);
            return Err(AtlasError::BadValue {
                file,
                row,
                column: c.name,
                reason: "null in a non-nullable column".into(),
            });
        }
        check_values(&file, c.name, c.ty, &arr)?;
        columns.push(arr);
    }
    columns.push(Arc::new(StringArray::from(vec![rel; n_rows])));
    let batch = RecordBatch::try_new(rows_schema(), columns)
        .map_err(|e| AtlasError::arrow(file.display().to_string(), e))?;
    Ok(PartData {
        batch,
        meta,
        blake3,
    })
}

type Decoded = (
    BTreeMap<String, String>,
    Vec<RecordBatch>,
    arrow::datatypes::SchemaRef,
);

fn decode(bytes: Bytes) -> Result<Decoded, String> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes).map_err(|e| e.to_string())?;
    let mut kv = BTreeMap::new();
    if let Some(list) = builder.metadata().file_metadata().key_value_metadata() {
        for item in list {
            if let Some(v) = &item.value {
                kv.insert(item.key.clone(), v.clone());
            }
        }
    }
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(|e| e.to_string())?;
    let mut batches = Vec::new();
    for b in reader {
        batches.push(b.map_err(|e| e.to_string())?);
    }
    Ok((kv, batches, schema))
}

/// Value checks beyond types: identifiers, enumerations and finite coordinates.
fn check_values(
    file: &Path,
    name: &'static str,
    ty: ColType,
    arr: &ArrayRef,
) -> Result<(), AtlasError> {
    let bad = |row: usize, reason: String| AtlasError::BadValue {
        file: file.to_path_buf(),
        row,
        column: name,
        reason,
    };
    match (name, ty) {
        ("point_id", _) => {
            let a = as_str(arr).ok_or_else(|| bad(0, "not Utf8".into()))?;
            for (row, v) in a.iter().enumerate() {
                let v = v.unwrap_or("");
                if v.len() != 32
                    || !v
                        .bytes()
                        .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
                {
                    return Err(bad(
                        row,
                        format!("point id {v:?} is not 32 lowercase hex characters"),
                    ));
                }
            }
        }
        ("model", _) | ("status", _) => {
            let allowed: &[&str] = if name == "model" { &MODELS } else { &STATUSES };
            let a = as_str(arr).ok_or_else(|| bad(0, "not Utf8".into()))?;
            for (row, v) in a.iter().enumerate() {
                let v = v.unwrap_or("");
                if !allowed.contains(&v) {
                    return Err(bad(row, format!("{v:?} is not one of {allowed:?}")));
                }
            }
        }
        ("P_over_Pstar" | "b_tilde" | "delta_L" | "I" | "mu_dry" | "mu_lub_inf", _) => {
            let a = arr
                .as_any()
                .downcast_ref::<Float64Array>()
                .ok_or_else(|| bad(0, "not Float64".into()))?;
            for (row, v) in a.values().iter().enumerate() {
                if !v.is_finite() {
                    return Err(bad(row, format!("{v} is not a finite number")));
                }
            }
        }
        _ => {}
    }
    Ok(())
}

fn as_str(arr: &ArrayRef) -> Option<&StringArray> {
    arr.as_any().downcast_ref::<StringArray>()
}
