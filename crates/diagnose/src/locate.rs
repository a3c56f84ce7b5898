//! Locate the mismatch: error-normalised residuals tested for structure along each variable
//! (runs test on the signs in the variable's order, Spearman rank correlation, binned-mean χ²).
//! Under an adequate model the residuals are independent unit normals in any order, so each test
//! has a known null distribution; a test is flagged when its p-value is below [`FAMILY_LEVEL`]
//! divided by the number of tests in the table (Bonferroni).

use serde::Serialize;

use crate::stats::{binned_chi2, runs_test, spearman};

/// Family-wise level of the structure tests. A flagged test makes the base model inadequate
/// (and a diagnosis `unexplained` unless a candidate removes it), so an adequate model must
/// pass the whole table with high probability: 1 % of nulls flagged, not 5 %.
pub const FAMILY_LEVEL: f64 = 0.01;

/// One row of the mismatch table.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MismatchRow {
    pub variable: String,
    pub observable: String,
    pub test: String,
    pub statistic: f64,
    pub p_value: f64,
    /// p below the Bonferroni threshold.
    pub significant: bool,
    /// The bin of the variable with the largest |mean residual| (in σ), e.g. `b_nm = 150: +1.8σ`.
    #[serde(rename = "where")]
    pub where_: String,
}

/// A variable along which residuals are tested: name, per-point value (NaN = excluded).
pub struct Variable {
    pub name: String,
    pub values: Vec<f64>,
    /// Use a log scale for binning labels.
    pub log: bool,
}

fn fmt(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// Bins (level per distinct value when ≤ 6 levels, else 5 quantile bins) and their labels.
fn bins_of(vals: &[f64]) -> (Vec<usize>, Vec<String>) {
    let mut distinct: Vec<f64> = vals.to_vec();
    distinct.sort_by(|a, b| a.total_cmp(b));
    distinct.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs().max(1e-300));
    if distinct.len() <= 6 {
        let idx = vals
            .iter()
            .map(|v| {
                distinct
                    .iter()
                    .position(|d| (v - d).abs() <= 1e-12 * d.abs().max(1e-300))
                    .unwrap_or(0)
            })
            .collect();
        let labels = distinct.iter().map(|d| format!("= {}", fmt(*d))).collect();
        return (idx, labels);
    }
    let mut order: Vec<usize> = (0..vals.len()).collect();
    order.sort_by(|a, b| vals[*a].total_cmp(&vals[*b]));
    let nb = 5;
    let mut idx = vec![0; vals.len()];
    let mut edges = vec![(f64::INFINITY, f64::NEG_INFINITY); nb];
    for (rank, &k) in order.iter().enumerate() {
        let b = rank * nb / vals.len();
        idx[k] = b;
        edges[b].0 = edges[b].0.min(vals[k]);
        edges[b].1 = edges[b].1.max(vals[k]);
    }
    let labels = edges
        .iter()
        .map(|(lo, hi)| format!("in [{}, {}]", fmt(*lo), fmt(*hi)))
        .collect();
    (idx, labels)
}

/// Runs the three tests for every (variable, observable). `residuals` holds `n_obs` values per
/// point in observable order; `tiebreak` orders points with equal variable values (e.g. I).
pub fn mismatch_table(
    vars: &[Variable],
    observables: &[&str],
    residuals: &[f64],
    tiebreak: &[f64],
) -> Vec<MismatchRow> {
    let n_obs = observables.len();
    let mut rows = Vec::new();
    for v in vars {
        let keep: Vec<usize> = (0..v.values.len())
            .filter(|k| v.values[*k].is_finite())
            .collect();
        if keep.len() < 8 {
            continue;
        }
        let vals: Vec<f64> = keep.iter().map(|k| v.values[*k]).collect();
        let mut distinct = vals.clone();
        distinct.sort_by(|a, b| a.total_cmp(b));
        distinct.dedup();
        if distinct.len() < 2 {
            continue;
        }
        let (bins, labels) = bins_of(&vals);
        let mut order: Vec<usize> = (0..keep.len()).collect();
        order.sort_by(|a, b| {
            vals[*a]
                .total_cmp(&vals[*b])
                .then(tiebreak[keep[*a]].total_cmp(&tiebreak[keep[*b]]))
        });
        for (o, obs) in observables.iter().enumerate() {
            let r: Vec<f64> = keep.iter().map(|k| residuals[k * n_obs + o]).collect();
            let sorted: Vec<f64> = order.iter().map(|k| r[*k]).collect();
            let (bt, per) = binned_chi2(&r, &bins);
            let worst = per
                .iter()
                .max_by(|a, b| {
                    (a.2.abs() * (a.1 as f64).sqrt()).total_cmp(&(b.2.abs() * (b.1 as f64).sqrt()))
                })
                .map(|(b, n, m)| {
                    format!(
                        "{} {}: mean {:+.2} sigma over {} points",
                        v.name, labels[*b], m, n
                    )
                })
                .unwrap_or_default();
            let rt = runs_test(&sorted);
            let st = spearman(&vals, &r);
            for (test, t) in [("runs", rt), ("spearman", st), ("binned_chi2", bt)] {
                rows.push(MismatchRow {
                    variable: v.name.clone(),
                    observable: obs.to_string(),
                    test: test.into(),
                    statistic: t.statistic,
                    p_value: t.p_value,
                    significant: false,
                    where_: worst.clone(),
                });
            }
        }
    }
    let threshold = FAMILY_LEVEL / rows.len().max(1) as f64;
    for r in &mut rows {
        r.significant = r.p_value < threshold;
    }
    rows
}
