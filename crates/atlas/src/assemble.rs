//! Deduplication, ordering and derived columns: from result rows to the atlas table.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt32Array,
};
use arrow::compute::take_record_batch;

use crate::derive::{analyse, CurveSummary, Sample};
use crate::error::AtlasError;
use crate::read::PartMeta;
use crate::schema::atlas_schema;

/// The identity of a flow curve: model and every parameter except I.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveKey {
    pub model: String,
    pub p_over_pstar: f64,
    pub b_tilde: f64,
    pub delta_l: f64,
    pub mu_dry: f64,
    pub mu_lub_inf: f64,
}

impl CurveKey {
    fn bits(&self) -> (String, [u64; 5]) {
        (
            self.model.clone(),
            [
                self.p_over_pstar.to_bits(),
                self.b_tilde.to_bits(),
                self.delta_l.to_bits(),
                self.mu_dry.to_bits(),
                self.mu_lub_inf.to_bits(),
            ],
        )
    }

    /// Stable id of the curve: the first 16 hex digits of BLAKE3 over the model name and the five
    /// parameters' IEEE-754 bits (little endian). The same curve has the same id in every atlas.
    pub fn id(&self) -> String {
        let mut h = blake3::Hasher::new();
        h.update(b"sweep-atlas curve v1\0");
        h.update(self.model.as_bytes());
        h.update(b"\0");
        for b in self.bits().1 {
            h.update(&b.to_le_bytes());
        }
        h.finalize().to_hex()[..16].to_string()
    }
}

/// One flow curve of the atlas, with its derived quantities.
#[derive(Clone, Debug)]
pub struct Curve {
    pub id: String,
    pub key: CurveKey,
    pub summary: CurveSummary,
    /// Grid names (`sweep` column) the curve's rows came from.
    pub sweeps: BTreeSet<String>,
    /// Rows of the curve in the atlas (any status).
    pub rows: usize,
}

/// The assembled atlas, in memory.
#[derive(Clone, Debug)]
pub struct Assembled {
    /// The atlas table ([`atlas_schema`]), sorted.
    pub batch: RecordBatch,
    /// Flow curves in order of first appearance in the sorted table.
    pub curves: Vec<Curve>,
    /// Rows kept per source file (after deduplication).
    pub kept_per_file: BTreeMap<String, usize>,
    /// Rows dropped as duplicates of a kept point id.
    pub duplicates: usize,
}

fn col<'a, T: 'static>(batch: &'a RecordBatch, name: &str) -> Result<&'a T, AtlasError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| AtlasError::arrow("assemble", format!("column {name} missing or mistyped")))
}

fn opt(a: &Float64Array, i: usize) -> Option<f64> {
    (!a.is_null(i)).then(|| a.value(i))
}

/// Rank used to choose among rows sharing a point id: a result beats a failure (the first
/// successful attempt wins, as in the coordinator).
fn status_rank(s: &str) -> u8 {
    match s {
        "ok" => 0,
        "not_steady" => 1,
        _ => 2,
    }
}

/// Deduplicate by `point_id`, sort, and add the derived per-curve columns.
///
/// Among rows with the same point id the kept one is the first by (status ok < not_steady <
/// failed, `source_file`, row order within the file): independent of discovery order. The output
/// is sorted by (model, P_over_Pstar, b_tilde, delta_L, I, mu_dry, mu_lub_inf, point_id), a total
/// order since point ids are unique after deduplication.
pub fn assemble(rows: &RecordBatch) -> Result<Assembled, AtlasError> {
    let n = rows.num_rows();
    let pid = col::<StringArray>(rows, "point_id")?;
    let status = col::<StringArray>(rows, "status")?;
    let source = col::<StringArray>(rows, "source_file")?;
    let model = col::<StringArray>(rows, "model")?;
    let f = |name: &str| col::<Float64Array>(rows, name);
    let (p, b, dl, i, mud, mul) = (
        f("P_over_Pstar")?,
        f("b_tilde")?,
        f("delta_L")?,
        f("I")?,
        f("mu_dry")?,
        f("mu_lub_inf")?,
    );

    // Deduplicate.
    let mut idx: Vec<u32> = (0..n as u32).collect();
    idx.sort_by(|&x, &y| {
        let (x, y) = (x as usize, y as usize);
        pid.value(x)
            .cmp(pid.value(y))
            .then(status_rank(status.value(x)).cmp(&status_rank(status.value(y))))
            .then(source.value(x).cmp(source.value(y)))
            .then(x.cmp(&y))
    });
    let mut winners: Vec<u32> = Vec::with_capacity(n);
    for (k, &r) in idx.iter().enumerate() {
        if k == 0 || pid.value(r as usize) != pid.value(idx[k - 1] as usize) {
            winners.push(r);
        }
    }
    let duplicates = n - winners.len();
    let mut kept_per_file: BTreeMap<String, usize> = BTreeMap::new();
    for &r in &winners {
        *kept_per_file
            .entry(source.value(r as usize).to_string())
            .or_default() += 1;
    }

    // Order.
    winners.sort_by(|&x, &y| {
        let (x, y) = (x as usize, y as usize);
        model
            .value(x)
            .cmp(model.value(y))
            .then(p.value(x).total_cmp(&p.value(y)))
            .then(b.value(x).total_cmp(&b.value(y)))
            .then(dl.value(x).total_cmp(&dl.value(y)))
            .then(i.value(x).total_cmp(&i.value(y)))
            .then(mud.value(x).total_cmp(&mud.value(y)))
            .then(mul.value(x).total_cmp(&mul.value(y)))
            .then(pid.value(x).cmp(pid.value(y)))
    });
    let sorted = take_record_batch(rows, &UInt32Array::from(winners))
        .map_err(|e| AtlasError::arrow("sort rows", e))?;

    // Curves.
    let model = col::<StringArray>(&sorted, "model")?;
    let status = col::<StringArray>(&sorted, "status")?;
    let sweep = col::<StringArray>(&sorted, "sweep")?;
    let f = |name: &str| col::<Float64Array>(&sorted, name);
    let (p, b, dl, i, mud, mul) = (
        f("P_over_Pstar")?,
        f("b_tilde")?,
        f("delta_L")?,
        f("I")?,
        f("mu_dry")?,
        f("mu_lub_inf")?,
    );
    let (mu, phi, mu_se, phi_se) = (f("mu")?, f("phi")?, f("mu_stderr")?, f("phi_stderr")?);
    let m = sorted.num_rows();
    let mut index: HashMap<(String, [u64; 5]), usize> = HashMap::new();
    let mut keys: Vec<CurveKey> = Vec::new();
    let mut samples: Vec<Vec<Sample>> = Vec::new();
    let mut sweeps: Vec<BTreeSet<String>> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    let mut row_curve: Vec<usize> = Vec::with_capacity(m);
    for r in 0..m {
        let key = CurveKey {
            model: model.value(r).to_string(),
            p_over_pstar: p.value(r),
            b_tilde: b.value(r),
            delta_l: dl.value(r),
            mu_dry: mud.value(r),
            mu_lub_inf: mul.value(r),
        };
        let c = *index.entry(key.bits()).or_insert_with(|| {
            keys.push(key);
            samples.push(Vec::new());
            sweeps.push(BTreeSet::new());
            counts.push(0);
            keys.len() - 1
        });
        row_curve.push(c);
        counts[c] += 1;
        sweeps[c].insert(sweep.value(r).to_string());
        if status.value(r) == "ok" {
            if let (Some(mu), Some(phi)) = (opt(mu, r), opt(phi, r)) {
                samples[c].push(Sample {
                    i: i.value(r),
                    mu,
                    phi,
                    mu_se: opt(mu_se, r),
                    phi_se: opt(phi_se, r),
                });
            }
        }
    }
    let curves: Vec<Curve> = keys
        .into_iter()
        .zip(samples)
        .zip(sweeps)
        .zip(counts)
        .map(|(((key, s), sw), rows)| Curve {
            id: key.id(),
            key,
            summary: analyse(s),
            sweeps: sw,
            rows,
        })
        .collect();

    // Derived columns, repeated on every row of a curve.
    let per_row = |get: &dyn Fn(&Curve) -> Option<f64>| -> ArrayRef {
        Arc::new(Float64Array::from(
            row_curve
                .iter()
                .map(|&c| get(&curves[c]))
                .collect::<Vec<_>>(),
        ))
    };
    let mut columns: Vec<ArrayRef> = sorted.columns().to_vec();
    columns.push(Arc::new(StringArray::from(
        row_curve
            .iter()
            .map(|&c| curves[c].id.as_str())
            .collect::<Vec<_>>(),
    )));
    columns.push(Arc::new(Int64Array::from(
        row_curve
            .iter()
            .map(|&c| curves[c].summary.samples.len() as i64)
            .collect::<Vec<_>>(),
    )));
    columns.push(Arc::new(BooleanArray::from(
        row_curve
            .iter()
            .map(|&c| curves[c].summary.monotone)
            .collect::<Vec<_>>(),
    )));
    columns.push(per_row(&|c| c.summary.weakening.map(|w| w.i_min)));
    columns.push(per_row(&|c| c.summary.weakening.map(|w| w.i_max)));
    columns.push(per_row(&|c| c.summary.weakening.map(|w| w.drop)));
    columns.push(per_row(&|c| c.summary.quasistatic.map(|q| q.i)));
    columns.push(per_row(&|c| c.summary.quasistatic.map(|q| q.mu)));
    columns.push(per_row(&|c| c.summary.quasistatic.map(|q| q.phi)));
    columns.push(per_row(&|c| c.summary.quasistatic.and_then(|q| q.mu_se)));
    columns.push(per_row(&|c| c.summary.quasistatic.and_then(|q| q.phi_se)));
    let batch = RecordBatch::try_new(atlas_schema(), columns)
        .map_err(|e| AtlasError::arrow("derived columns", e))?;
    Ok(Assembled {
        batch,
        curves,
        kept_per_file,
        duplicates,
    })
}

/// Distinct grid metadata, sorted (for the atlas's key-value metadata and `index.html`).
pub fn distinct_grids<'a>(metas: impl IntoIterator<Item = &'a PartMeta>) -> Vec<PartMeta> {
    let set: BTreeSet<PartMeta> = metas.into_iter().cloned().collect();
    set.into_iter().collect()
}
