//! `sweep atlas`: discovery → (incremental) reading → assembly → atomic publication.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{BooleanArray, RecordBatch, StringArray};
use arrow::compute::{concat_batches, filter_record_batch};
use bytes::Bytes;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

use crate::assemble::{assemble, distinct_grids};
use crate::error::AtlasError;
use crate::read::{discover, read_part, PartFile, PartMeta, MANIFEST_FILE, MANIFEST_FORMAT};
use crate::schema::{atlas_schema, rows_schema, ATLAS_VERSION, KEY_SCHEMA_VERSION, SCHEMA_VERSION};

/// File name of the atlas table inside the atlas directory.
pub const ATLAS_FILE: &str = "atlas.parquet";
/// Sub-directory of the atlas directory holding the figures.
pub const FIGURES_DIR: &str = "figures";
/// Key-value metadata key on the atlas: the atlas layout version.
pub const KEY_ATLAS_VERSION: &str = "sweep.atlas_version";
/// Key-value metadata key on the atlas: JSON array of the distinct grids (name, code version,
/// grid text) of the inputs, sorted.
pub const KEY_GRIDS: &str = "sweep.grids";
/// Rows per Parquet row group of the atlas (fixed, part of the byte-identical output).
pub const ROW_GROUP_ROWS: usize = 131_072;
/// zstd level of the atlas (fixed, part of the byte-identical output).
pub const ZSTD_LEVEL: i32 = 3;

/// What `sweep atlas` should do.
#[derive(Clone, Debug)]
pub struct AtlasOptions {
    /// The results directory (searched recursively).
    pub results_dir: PathBuf,
    /// The atlas directory; `None` = `results_dir/atlas`.
    pub out_dir: Option<PathBuf>,
    /// Draw the figures and `index.html`.
    pub figures: bool,
    /// Reuse the previous atlas for unchanged part files (the result is identical either way).
    pub incremental: bool,
}

/// What a build did.
#[derive(Clone, Debug)]
pub struct BuildReport {
    pub out_dir: PathBuf,
    pub atlas_path: PathBuf,
    /// Part files found.
    pub files: usize,
    /// Part files decoded in this run.
    pub files_read: usize,
    /// Part files whose rows came from the previous atlas.
    pub files_reused: usize,
    /// Rows in all part files, duplicates included.
    pub rows_in: usize,
    /// Rows in the atlas.
    pub rows: usize,
    pub duplicates: usize,
    pub curves: usize,
    /// Figure files written (relative to the atlas directory).
    pub figures: Vec<String>,
    /// Why the previous atlas was not reused, when it was not (absent, changed, other version).
    pub full_rebuild_reason: Option<String>,
    /// Wall time of each phase, seconds: read, assemble, encode, figures, publish.
    pub phase_seconds: Vec<(&'static str, f64)>,
}

/// One input file in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// Relative path, `/`-separated.
    pub path: String,
    pub size: u64,
    pub mtime_ns: u64,
    /// BLAKE3 of the file's bytes.
    pub blake3: String,
    /// Rows in the file.
    pub rows: usize,
    /// Rows of the file kept in the atlas (less than `rows` when some were duplicates).
    pub kept: usize,
    #[serde(flatten)]
    pub meta: PartMeta,
}

/// `manifest.json`: what the atlas was built from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub atlas_version: String,
    pub schema_version: String,
    pub atlas_file: String,
    /// BLAKE3 of `atlas.parquet`: a manifest that does not match its atlas is ignored.
    pub atlas_blake3: String,
    pub atlas_rows: usize,
    pub files: Vec<ManifestEntry>,
}

/// The default atlas directory for a results directory.
pub fn default_out_dir(results_dir: &Path) -> PathBuf {
    results_dir.join("atlas")
}

/// Build (or incrementally rebuild) the atlas. Nothing is published unless every input is valid
/// and every output was staged; an existing atlas is then replaced file by file with renames.
pub fn build(opts: &AtlasOptions) -> Result<BuildReport, AtlasError> {
    let results_dir = opts.results_dir.clone();
    let out_dir = opts
        .out_dir
        .clone()
        .unwrap_or_else(|| default_out_dir(&results_dir));
    if let (Ok(a), Ok(b)) = (fs::canonicalize(&results_dir), fs::canonicalize(&out_dir)) {
        if a == b {
            return Err(AtlasError::BadOutput {
                path: out_dir,
                reason: "the atlas directory cannot be the results directory itself".into(),
            });
        }
    }
    let mut clock = std::time::Instant::now();
    let mut phases: Vec<(&'static str, f64)> = Vec::new();
    let mut lap = |name: &'static str, phases: &mut Vec<(&'static str, f64)>| {
        phases.push((name, clock.elapsed().as_secs_f64()));
        clock = std::time::Instant::now();
    };
    let parts = discover(&results_dir, Some(&out_dir))?;
    if parts.is_empty() {
        return Err(AtlasError::NoPartFiles { dir: results_dir });
    }

    // Previous state.
    let (previous, mut full_rebuild_reason) = if opts.incremental {
        match load_previous(&out_dir) {
            Ok(p) => (Some(p), None),
            Err(reason) => (None, Some(reason)),
        }
    } else {
        (None, Some("incremental rebuild disabled".to_string()))
    };
    let prev_entries: BTreeMap<&str, &ManifestEntry> = previous
        .as_ref()
        .map(|(m, _)| m.files.iter().map(|e| (e.path.as_str(), e)).collect())
        .unwrap_or_default();

    let mut reused: BTreeSet<String> = BTreeSet::new();
    let mut entries: Vec<ManifestEntry> = Vec::with_capacity(parts.len());
    let mut fresh: Vec<RecordBatch> = Vec::new();
    for part in &parts {
        if let Some(e) = prev_entries.get(part.rel.as_str()) {
            if unchanged(e, part) {
                reused.insert(part.rel.clone());
                entries.push((*e).clone());
                continue;
            }
        }
        let data = read_part(&part.path, &part.rel)?;
        entries.push(ManifestEntry {
            path: part.rel.clone(),
            size: part.size,
            mtime_ns: part.mtime_ns,
            blake3: data.blake3,
            rows: data.batch.num_rows(),
            kept: 0,
            meta: data.meta,
        });
        fresh.push(data.batch);
    }
    let files_read = fresh.len();
    let mut batches = Vec::with_capacity(fresh.len() + 1);
    if let Some((_, prev_rows)) = &previous {
        if !reused.is_empty() {
            batches.push(select_sources(prev_rows, &reused)?);
        }
    }
    if previous.is_some() && reused.is_empty() && full_rebuild_reason.is_none() {
        full_rebuild_reason = Some("no part file unchanged since the previous atlas".into());
    }
    batches.extend(fresh);
    let rows = concat_batches(&rows_schema(), &batches)
        .map_err(|e| AtlasError::arrow("concatenate rows", e))?;
    let rows_in = rows.num_rows();
    lap("read", &mut phases);
    let assembled = assemble(&rows)?;
    lap("assemble", &mut phases);
    for e in &mut entries {
        e.kept = assembled.kept_per_file.get(&e.path).copied().unwrap_or(0);
    }
    let grids = distinct_grids(entries.iter().map(|e| &e.meta));
    let atlas_bytes = write_atlas(&assembled.batch, &grids)?;
    let manifest = Manifest {
        format: MANIFEST_FORMAT.into(),
        atlas_version: ATLAS_VERSION.into(),
        schema_version: SCHEMA_VERSION.into(),
        atlas_file: ATLAS_FILE.into(),
        atlas_blake3: blake3::hash(&atlas_bytes).to_hex().to_string(),
        atlas_rows: assembled.batch.num_rows(),
        files: entries,
    };
    let mut manifest_text =
        serde_json::to_string_pretty(&manifest).map_err(|e| AtlasError::arrow("manifest", e))?;
    manifest_text.push('\n');
    lap("encode", &mut phases);

    let staging = Staging::new(&out_dir)?;
    let mut order: Vec<String> = Vec::new();
    let mut figures = Vec::new();
    if opts.figures {
        let fig_dir = staging.path().join(FIGURES_DIR);
        fs::create_dir_all(&fig_dir)
            .map_err(|e| AtlasError::io(&fig_dir, "create directory", e))?;
        let drawn = crate::figures::render_all(&assembled, &fig_dir)?;
        for f in &drawn {
            order.push(format!("{FIGURES_DIR}/{}", f.png_name()));
            order.push(format!("{FIGURES_DIR}/{}", f.svg_name()));
        }
        let html = crate::html::index_html(&assembled, &grids, &manifest, &drawn);
        staging.write("index.html", html.as_bytes())?;
        order.push("index.html".into());
        figures = order.clone();
    }
    lap("figures", &mut phases);
    staging.write(ATLAS_FILE, &atlas_bytes)?;
    staging.write(MANIFEST_FILE, manifest_text.as_bytes())?;
    order.push(ATLAS_FILE.into());
    order.push(MANIFEST_FILE.into());
    staging.commit(&order, opts.figures)?;
    lap("publish", &mut phases);

    Ok(BuildReport {
        atlas_path: out_dir.join(ATLAS_FILE),
        out_dir,
        files: parts.len(),
        files_read,
        files_reused: reused.len(),
        rows_in,
        rows: assembled.batch.num_rows(),
        duplicates: assembled.duplicates,
        curves: assembled.curves.len(),
        figures,
        full_rebuild_reason,
        phase_seconds: phases,
    })
}

/// A part file is taken from the previous atlas when its size and modification time are those
/// recorded and all its rows were kept (rows dropped as duplicates are not in the atlas, so such a
/// file is read again).
fn unchanged(e: &ManifestEntry, part: &PartFile) -> bool {
    e.size == part.size && e.mtime_ns == part.mtime_ns && e.kept == e.rows && !e.blake3.is_empty()
}

fn select_sources(rows: &RecordBatch, keep: &BTreeSet<String>) -> Result<RecordBatch, AtlasError> {
    let src = rows
        .column_by_name("source_file")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| AtlasError::arrow("previous atlas", "source_file missing"))?;
    let mask: BooleanArray = src
        .iter()
        .map(|s| Some(s.is_some_and(|s| keep.contains(s))))
        .collect();
    filter_record_batch(rows, &mask).map_err(|e| AtlasError::arrow("previous atlas", e))
}

/// Read the previous manifest and atlas; any inconsistency is a reason for a full rebuild,
/// never an error.
fn load_previous(out_dir: &Path) -> Result<(Manifest, RecordBatch), String> {
    let mpath = out_dir.join(MANIFEST_FILE);
    let text = fs::read_to_string(&mpath).map_err(|e| format!("no previous manifest ({e})"))?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| format!("previous manifest unreadable ({e})"))?;
    if manifest.format != MANIFEST_FORMAT
        || manifest.atlas_version != ATLAS_VERSION
        || manifest.schema_version != SCHEMA_VERSION
    {
        return Err("previous atlas has another format or version".into());
    }
    let apath = out_dir.join(ATLAS_FILE);
    let bytes = fs::read(&apath).map_err(|e| format!("previous atlas unreadable ({e})"))?;
    if blake3::hash(&bytes).to_hex().as_str() != manifest.atlas_blake3 {
        return Err("previous atlas does not match its manifest".into());
    }
    let decoded = std::panic::catch_unwind(|| -> Result<RecordBatch, String> {
        let reader = ParquetRecordBatchReaderBuilder::try_new(Bytes::from(bytes))
            .and_then(|b| b.build())
            .map_err(|e| e.to_string())?;
        let batches: Vec<RecordBatch> = reader
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())?;
        let schema = atlas_schema();
        let all = concat_batches(&schema, &batches).map_err(|e| e.to_string())?;
        // Project onto the row columns (results + source_file), re-checking nullability.
        let n = rows_schema().fields().len();
        RecordBatch::try_new(rows_schema(), all.columns()[..n].to_vec()).map_err(|e| e.to_string())
    });
    match decoded {
        Ok(Ok(b)) if b.num_rows() == manifest.atlas_rows => Ok((manifest, b)),
        Ok(Ok(_)) => Err("previous atlas row count differs from its manifest".into()),
        Ok(Err(e)) => Err(format!("previous atlas unreadable ({e})")),
        Err(_) => Err("previous atlas unreadable (decoder panicked)".into()),
    }
}

/// Encode the atlas with fixed writer settings and metadata (no timestamps): the same table
/// gives the same bytes.
pub fn write_atlas(batch: &RecordBatch, grids: &[PartMeta]) -> Result<Vec<u8>, AtlasError> {
    let grids_json = serde_json::to_string(grids).map_err(|e| AtlasError::arrow("grids", e))?;
    let kv = vec![
        KeyValue::new(KEY_SCHEMA_VERSION.to_string(), SCHEMA_VERSION.to_string()),
        KeyValue::new(KEY_ATLAS_VERSION.to_string(), ATLAS_VERSION.to_string()),
        KeyValue::new(KEY_GRIDS.to_string(), grids_json),
    ];
    let zstd = ZstdLevel::try_new(ZSTD_LEVEL).map_err(|e| AtlasError::arrow("zstd level", e))?;
    // The same keys on the Arrow schema too: pyarrow and pandas show the schema's metadata
    // (embedded as ARROW:schema) rather than the file's key-value list.
    let schema_meta: std::collections::HashMap<String, String> = kv
        .iter()
        .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(zstd))
        .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
        .set_created_by(format!("sweep-atlas {ATLAS_VERSION}"))
        .set_key_value_metadata(Some(kv))
        .build();
    let schema: Arc<arrow::datatypes::Schema> =
        Arc::new(atlas_schema().as_ref().clone().with_metadata(schema_meta));
    let batch = RecordBatch::try_new(schema.clone(), batch.columns().to_vec())
        .map_err(|e| AtlasError::arrow("atlas writer", e))?;
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, schema, Some(props))
        .map_err(|e| AtlasError::arrow("atlas writer", e))?;
    w.write(&batch)
        .map_err(|e| AtlasError::arrow("atlas writer", e))?;
    w.close()
        .map_err(|e| AtlasError::arrow("atlas writer", e))?;
    Ok(buf)
}

/// A staging directory beside the atlas directory (same filesystem, outside the atlas tree):
/// outputs are written and fsynced there, then renamed into place. Dropped uncommitted, it
/// removes itself and the atlas directory is untouched.
struct Staging {
    dir: PathBuf,
    out_dir: PathBuf,
    committed: bool,
}

impl Staging {
    fn new(out_dir: &Path) -> Result<Staging, AtlasError> {
        let parent = match out_dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent).map_err(|e| AtlasError::io(&parent, "create directory", e))?;
        let name = out_dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "atlas".into());
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        // Hidden (leading dot), so that result discovery and dataset readers skip it.
        let dir = parent.join(format!(".{name}.staging-{}-{nanos}", std::process::id()));
        fs::create_dir(&dir).map_err(|e| AtlasError::io(&dir, "create staging directory", e))?;
        Ok(Staging {
            dir,
            out_dir: out_dir.to_path_buf(),
            committed: false,
        })
    }

    fn path(&self) -> &Path {
        &self.dir
    }

    fn write(&self, rel: &str, bytes: &[u8]) -> Result<(), AtlasError> {
        let p = self.dir.join(rel);
        let mut f = fs::File::create(&p).map_err(|e| AtlasError::io(&p, "create", e))?;
        f.write_all(bytes)
            .map_err(|e| AtlasError::io(&p, "write", e))?;
        Ok(())
    }

    /// fsync every staged file, rename them into the atlas directory in `order` (the manifest
    /// last, so that a crash mid-way leaves a manifest that does not match the atlas and the next
    /// run rebuilds in full), fsync the directories, and remove stale figures.
    fn commit(mut self, order: &[String], figures: bool) -> Result<(), AtlasError> {
        for rel in order {
            let p = self.dir.join(rel);
            let f = fs::File::open(&p).map_err(|e| AtlasError::io(&p, "open", e))?;
            f.sync_all().map_err(|e| AtlasError::io(&p, "fsync", e))?;
        }
        fs::create_dir_all(&self.out_dir)
            .map_err(|e| AtlasError::io(&self.out_dir, "create directory", e))?;
        let fig_out = self.out_dir.join(FIGURES_DIR);
        if figures {
            fs::create_dir_all(&fig_out)
                .map_err(|e| AtlasError::io(&fig_out, "create directory", e))?;
        }
        for rel in order {
            let from = self.dir.join(rel);
            let to = self.out_dir.join(rel);
            fs::rename(&from, &to).map_err(|e| AtlasError::io(&to, "rename into place", e))?;
        }
        if figures {
            let keep: BTreeSet<&str> = order
                .iter()
                .filter_map(|r| r.strip_prefix(&format!("{FIGURES_DIR}/")))
                .collect();
            if let Ok(rd) = fs::read_dir(&fig_out) {
                for e in rd.flatten() {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let is_fig = name.ends_with(".png") || name.ends_with(".svg");
                    if is_fig && !keep.contains(name.as_str()) {
                        let _ = fs::remove_file(e.path());
                    }
                }
            }
            sync_dir(&fig_out)?;
        }
        sync_dir(&self.out_dir)?;
        self.committed = true;
        let _ = fs::remove_dir_all(&self.dir);
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.dir);
        }
    }
}

fn sync_dir(dir: &Path) -> Result<(), AtlasError> {
    let f = fs::File::open(dir).map_err(|e| AtlasError::io(dir, "open directory", e))?;
    f.sync_all()
        .map_err(|e| AtlasError::io(dir, "fsync directory", e))
}

/// Read an atlas file back (for tests, `sweep diagnose` and users): the table and its key-value
/// metadata.
pub fn read_atlas(path: &Path) -> Result<(RecordBatch, BTreeMap<String, String>), AtlasError> {
    let bytes = fs::read(path).map_err(|e| AtlasError::io(path, "read", e))?;
    let perr = |e: &dyn std::fmt::Display| AtlasError::Parquet {
        file: path.to_path_buf(),
        reason: e.to_string(),
    };
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(Bytes::from(bytes)).map_err(|e| perr(&e))?;
    let mut kv = BTreeMap::new();
    if let Some(list) = builder.metadata().file_metadata().key_value_metadata() {
        for item in list {
            if let Some(v) = &item.value {
                kv.insert(item.key.clone(), v.clone());
            }
        }
    }
    let reader = builder.build().map_err(|e| perr(&e))?;
    let batches: Vec<RecordBatch> = reader.collect::<Result<_, _>>().map_err(|e| perr(&e))?;
    let batch = concat_batches(&atlas_schema(), &batches).map_err(|e| perr(&e))?;
    Ok((batch, kv))
}
