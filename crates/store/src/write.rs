//! The results schema and the atomic part-file writer.

use crate::{io, meta_keys, StoreError};
use arrow::array::{
    ArrayRef, BooleanBuilder, Float64Builder, Int64Builder, RecordBatch, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use sweep_grid::{Point, PointId, SCHEMA_VERSION};
use sweep_models::{PointResult, Status};

/// The results schema, columns in the documented order (`docs/schema.md`).
pub fn schema() -> SchemaRef {
    static S: OnceLock<SchemaRef> = OnceLock::new();
    S.get_or_init(|| {
        let f = |n: &str, t: DataType, nullable: bool| Field::new(n, t, nullable);
        use DataType::{Boolean, Float64, Int64, Utf8};
        Arc::new(Schema::new(vec![
            f("point_id", Utf8, false),
            f("sweep", Utf8, false),
            f("model", Utf8, false),
            f("P_over_Pstar", Float64, false),
            f("b_tilde", Float64, false),
            f("delta_L", Float64, false),
            f("I", Float64, false),
            f("mu_dry", Float64, false),
            f("mu_lub_inf", Float64, false),
            f("mu", Float64, true),
            f("phi", Float64, true),
            f("mu_p_eff", Float64, true),
            f("status", Utf8, false),
            f("error", Utf8, true),
            f("wall_time_s", Float64, false),
            f("mu_stderr", Float64, true),
            f("phi_stderr", Float64, true),
            f("I_measured", Float64, true),
            f("strain", Float64, true),
            f("steps", Int64, true),
            f("n_particles", Int64, true),
            f("steady", Boolean, true),
            f("pressure_Pa", Float64, true),
            f("diameter_m", Float64, true),
            f("contact_alpha", Float64, true),
            f("contact_beta", Float64, true),
            f("contact_peak", Float64, true),
        ]))
    })
    .clone()
}

/// What goes in every part file's key-value metadata.
#[derive(Clone, Debug)]
pub struct PartMeta {
    /// Grid `name` (also the `sweep` column).
    pub grid_name: String,
    /// Grid file text.
    pub grid_yaml: String,
    /// Code version of the writer.
    pub code_version: String,
}

/// Rows buffered column by column before a part file is written.
pub struct RowBuffer {
    ids: Vec<[u8; 16]>,
    point_id: StringBuilder,
    sweep: StringBuilder,
    model: StringBuilder,
    coords: [Float64Builder; 6],
    mu: Float64Builder,
    phi: Float64Builder,
    mu_p_eff: Float64Builder,
    status: StringBuilder,
    error: StringBuilder,
    wall: Float64Builder,
    dem_f: [Float64Builder; 4],
    steps: Int64Builder,
    n_particles: Int64Builder,
    steady: BooleanBuilder,
    dem_g: [Float64Builder; 5],
}

impl Default for RowBuffer {
    fn default() -> Self {
        Self::with_capacity(0)
    }
}

impl RowBuffer {
    /// An empty buffer with room for `n` rows.
    pub fn with_capacity(n: usize) -> RowBuffer {
        let fb = || Float64Builder::with_capacity(n);
        RowBuffer {
            ids: Vec::with_capacity(n),
            point_id: StringBuilder::with_capacity(n, n * 32),
            sweep: StringBuilder::with_capacity(n, n * 8),
            model: StringBuilder::with_capacity(n, n * 9),
            coords: std::array::from_fn(|_| fb()),
            mu: fb(),
            phi: fb(),
            mu_p_eff: fb(),
            status: StringBuilder::with_capacity(n, n * 2),
            error: StringBuilder::new(),
            wall: fb(),
            dem_f: std::array::from_fn(|_| Float64Builder::new()),
            steps: Int64Builder::new(),
            n_particles: Int64Builder::new(),
            steady: BooleanBuilder::new(),
            dem_g: std::array::from_fn(|_| Float64Builder::new()),
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Appends one row.
    pub fn push(
        &mut self,
        id: &PointId,
        sweep: &str,
        p: &Point,
        mu_dry: f64,
        mu_lub_inf: f64,
        r: &PointResult,
    ) {
        self.ids.push(id.0);
        let mut hex = [0u8; 32];
        // Infallible: the buffer is exactly twice the id's length.
        let _ = hex::encode_to_slice(id.0, &mut hex);
        self.point_id
            .append_value(std::str::from_utf8(&hex).unwrap_or_default());
        self.sweep.append_value(sweep);
        self.model.append_value(p.model.name());
        for (b, x) in self.coords.iter_mut().zip([
            p.p_over_pstar,
            p.b_tilde,
            p.delta_l,
            p.i,
            mu_dry,
            mu_lub_inf,
        ]) {
            b.append_value(x);
        }
        let keep = r.status != Status::Failed;
        let opt = |x: Option<f64>| if keep { x } else { None };
        self.mu.append_option(opt(r.mu));
        self.phi.append_option(opt(r.phi));
        self.mu_p_eff.append_option(opt(r.mu_p_eff));
        self.status.append_value(r.status.as_str());
        self.error.append_option(r.error.as_deref());
        self.wall.append_value(r.wall_time_s);
        match &r.dem {
            Some(d) => {
                for (b, x) in
                    self.dem_f
                        .iter_mut()
                        .zip([d.mu_stderr, d.phi_stderr, d.i_measured, d.strain])
                {
                    b.append_option(x.is_finite().then_some(x));
                }
                self.steps.append_value(d.steps);
                self.n_particles.append_value(d.n_particles);
                self.steady.append_value(d.steady);
                let (a, be, pk) = match d.contact_fit {
                    Some((a, b, p)) => (Some(a), Some(b), Some(p)),
                    None => (None, None, None),
                };
                for (b, x) in
                    self.dem_g
                        .iter_mut()
                        .zip([Some(d.pressure_pa), Some(d.diameter_m), a, be, pk])
                {
                    b.append_option(x);
                }
            }
            None => {
                self.dem_f.iter_mut().for_each(|b| b.append_null());
                self.steps.append_null();
                self.n_particles.append_null();
                self.steady.append_null();
                self.dem_g.iter_mut().for_each(|b| b.append_null());
            }
        }
    }

    fn finish(mut self) -> (Vec<[u8; 16]>, Result<RecordBatch, arrow::error::ArrowError>) {
        let mut cols: Vec<ArrayRef> = vec![
            Arc::new(self.point_id.finish()),
            Arc::new(self.sweep.finish()),
            Arc::new(self.model.finish()),
        ];
        for b in self.coords.iter_mut() {
            cols.push(Arc::new(b.finish()));
        }
        cols.push(Arc::new(self.mu.finish()));
        cols.push(Arc::new(self.phi.finish()));
        cols.push(Arc::new(self.mu_p_eff.finish()));
        cols.push(Arc::new(self.status.finish()));
        cols.push(Arc::new(self.error.finish()));
        cols.push(Arc::new(self.wall.finish()));
        for b in self.dem_f.iter_mut() {
            cols.push(Arc::new(b.finish()));
        }
        cols.push(Arc::new(self.steps.finish()));
        cols.push(Arc::new(self.n_particles.finish()));
        cols.push(Arc::new(self.steady.finish()));
        for b in self.dem_g.iter_mut() {
            cols.push(Arc::new(b.finish()));
        }
        (self.ids, RecordBatch::try_new(schema(), cols))
    }
}

/// The staging directory of a dataset directory: a hidden sibling, `<parent>/.<name>.staging`,
/// on the same filesystem but outside the dataset tree.
pub fn staging_dir(out_dir: &Path) -> PathBuf {
    let name = out_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "results".to_string());
    let parent = out_dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or_else(|| Path::new("."));
    parent.join(format!(".{name}.staging"))
}

/// Writes `rows` as one part file under `out_dir`, atomically, and returns its path.
///
/// The file name is `part-<h>.parquet` with `h` the first 16 bytes of blake3 over the rows'
/// point ids, so writing the same set of points again replaces the file rather than adding a
/// duplicate. Steps: write `<staging>/part-<h>.parquet.tmp`, fsync it, rename it to
/// `<out_dir>/part-<h>.parquet`, fsync `out_dir`.
pub fn write_part(out_dir: &Path, meta: &PartMeta, rows: RowBuffer) -> Result<PathBuf, StoreError> {
    std::fs::create_dir_all(out_dir).map_err(io(out_dir, "creating the results directory"))?;
    let staging = staging_dir(out_dir);
    std::fs::create_dir_all(&staging).map_err(io(&staging, "creating the staging directory"))?;
    let (ids, batch) = rows.finish();
    let mut h = blake3::Hasher::new();
    for id in &ids {
        h.update(id);
    }
    let name = format!("part-{}.parquet", &h.finalize().to_hex()[..32]);
    let tmp = staging.join(format!("{name}.tmp"));
    let dest = out_dir.join(&name);
    let werr = |message: String| StoreError::Write {
        path: tmp.clone(),
        message,
    };
    let batch = batch.map_err(|e| werr(e.to_string()))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).map_err(|e| werr(e.to_string()))?,
        ))
        .set_max_row_group_row_count(Some(1 << 20))
        .set_key_value_metadata(Some(vec![
            KeyValue::new(meta_keys::SCHEMA_VERSION.into(), SCHEMA_VERSION.to_string()),
            KeyValue::new(meta_keys::CODE_VERSION.into(), meta.code_version.clone()),
            KeyValue::new(meta_keys::GRID_NAME.into(), meta.grid_name.clone()),
            KeyValue::new(meta_keys::GRID_YAML.into(), meta.grid_yaml.clone()),
        ]))
        .build();
    let file = File::create(&tmp).map_err(io(&tmp, "creating a staged part file"))?;
    let mut w =
        ArrowWriter::try_new(file, schema(), Some(props)).map_err(|e| werr(e.to_string()))?;
    w.write(&batch).map_err(|e| werr(e.to_string()))?;
    w.finish().map_err(|e| werr(e.to_string()))?;
    let file = w.inner_mut();
    file.flush().map_err(io(&tmp, "flushing"))?;
    file.sync_all().map_err(io(&tmp, "fsync"))?;
    drop(w);
    std::fs::rename(&tmp, &dest).map_err(io(&dest, "renaming the staged part into place"))?;
    File::open(out_dir)
        .and_then(|d| d.sync_all())
        .map_err(io(out_dir, "fsync of the results directory"))?;
    Ok(dest)
}
