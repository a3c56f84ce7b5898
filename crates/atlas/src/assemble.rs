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

/// IEEE-754 bits mapped so that unsigned order equals `f64::total_cmp` order.
fn ord_bits(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | (1 << 63)
    }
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
    // One pass with a hash map: the kept row of each id is the least by (status rank,
    // source_file, row); the order of `winners` does not matter, it is sorted below.
    let better = |x: usize, y: usize| {
        (status_rank(status.value(x)), source.value(x), x)
            < (status_rank(status.value(y)), source.value(y), y)
    };
    let mut best: HashMap<&str, u32> = HashMap::with_capacity(n);
    for r in 0..n {
        match best.entry(pid.value(r)) {
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(r as u32);
            }
            std::collections::hash_map::Entry::Occupied(mut e) => {
                if better(r, *e.get() as usize) {
                    e.insert(r as u32);
                }
            }
        }
    }
    let winners: Vec<u32> = best.into_values().collect();
    let duplicates = n - winners.len();
    let mut kept_per_file: BTreeMap<String, usize> = BTreeMap::new();
    for &r in &winners {
        *kept_per_file
            .entry(source.value(r as usize).to_string())
            .or_default() += 1;
    }

    // Order: precomputed integer keys (model rank, then the six coordinates as order-preserving
    // bits), so the sort compares arrays instead of strings and floats.
    let mut names: Vec<&str> = winners.iter().map(|&r| model.value(r as usize)).collect();
    names.sort_unstable();
    names.dedup();
    let rank = |s: &str| names.binary_search(&s).unwrap_or(0) as u64;
    let mut keyed: Vec<([u64; 7], u32)> = winners
        .iter()
        .map(|&r| {
            let x = r as usize;
            (
                [
                    rank(model.value(x)),
                    ord_bits(p.value(x)),
                    ord_bits(b.value(x)),
                    ord_bits(dl.value(x)),
                    ord_bits(i.value(x)),
                    ord_bits(mud.value(x)),
                    ord_bits(mul.value(x)),
                ],
                r,
            )
        })
        .collect();
    keyed.sort_unstable_by(|x, y| {
        x.0.cmp(&y.0)
            .then_with(|| pid.value(x.1 as usize).cmp(pid.value(y.1 as usize)))
    });
    let winners: Vec<u32> = keyed.into_iter().map(|(_, r)| r).collect();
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
    let mut index: HashMap<(&str, [u64; 5]), usize> = HashMap::new();
    let mut keys: Vec<CurveKey> = Vec::new();
    let mut samples: Vec<Vec<Sample>> = Vec::new();
    let mut sweeps: Vec<BTreeSet<String>> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    let mut row_curve: Vec<usize> = Vec::with_capacity(m);
    let mut last: Option<((&str, [u64; 5]), usize)> = None;
    for r in 0..m {
        let bits = (
            model.value(r),
            [
                p.value(r).to_bits(),
                b.value(r).to_bits(),
                dl.value(r).to_bits(),
                mud.value(r).to_bits(),
                mul.value(r).to_bits(),
            ],
        );
        // Rows of a curve are mostly contiguous in this order: skip the hash lookup then.
        let c = match last {
            Some((k, c)) if k == bits => c,
            _ => *index.entry(bits).or_insert_with(|| {
                keys.push(CurveKey {
                    model: bits.0.to_string(),
                    p_over_pstar: p.value(r),
                    b_tilde: b.value(r),
                    delta_l: dl.value(r),
                    mu_dry: mud.value(r),
                    mu_lub_inf: mul.value(r),
                });
                samples.push(Vec::new());
                sweeps.push(BTreeSet::new());
                counts.push(0);
                keys.len() - 1
            }),
        };
        last = Some((bits, c));
        row_curve.push(c);
        counts[c] += 1;
        let sw = sweep.value(r);
        if !sweeps[c].contains(sw) {
            sweeps[c].insert(sw.to_string());
        }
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

#[cfg(test)]
mod tests {
    use super::ord_bits;

    /// The integer sort key orders floats exactly as `f64::total_cmp` does.
    #[test]
    fn ord_bits_matches_total_cmp() {
        let v = [
            -1e300, -2.5, -1e-300, -0.0, 0.0, 1e-310, 1e-7, 0.9, 1.0, 3.5, 1e300,
        ];
        for a in v {
            for b in v {
                assert_eq!(ord_bits(a).cmp(&ord_bits(b)), a.total_cmp(&b), "{a} vs {b}");
            }
        }
    }
}
