//! A base model read from an atlas directory (`sweep atlas`, `docs/atlas.md`): the atlas's flow
//! curves μ, φ (P/P*, b̃, ΔL, I), interpolated.
//!
//! **Interpolation.** The usable rows (`status = ok`, non-null μ and φ; repeats of a node
//! averaged) of one `model` must form a full tensor grid over the levels of (P/P*, b̃, I) at
//! the ΔL level(s) used (the chosen level, or the two bracketing it).
//! μ and φ are multilinear in (ln P/P*, b̃, ΔL, ln I) on that grid: ln for the two axes the
//! paper samples log-spaced and along which the curves are smooth in the log (eq. 9 is a power
//! law in both), linear in b̃ (which enters through e^{−b̃}, eqs. 4 and 7, and may be 0) and ΔL.
//! An axis with a single level (typically ΔL) is used as is. The calibration is confined to the
//! parameter box where every recording maps inside the grid (see [`AtlasTable::calibration_box`]);
//! only a mechanism that shifts the effective I (`wall_slip`) can leave it, and is then
//! extrapolated linearly from the edge cell.
//!
//! **Calibration.** The atlas's model fixes the friction law and the closure, so only the map from
//! physical to dimensionless variables is free: log10 𝓛*∞ (P/P* = P ρ_g d⁴ 𝓛*∞²/(η b)², eq. 10)
//! and log10 B (b̃ = b/B, eq. 4): 2 free parameters instead of the mean-field's 9.

use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type};
use sweep_physics::defaults::{ETA_PA_S, RHO_GRAIN};

use crate::error::{DiagnoseError, Result};
use crate::lm::ParamSpec;
use crate::recordings::RheoPoint;

/// The atlas file inside an atlas directory.
pub const ATLAS_FILE: &str = "atlas.parquet";

/// Names of the atlas base's calibration parameters, in θ order.
pub const ATLAS_BASE_NAMES: [&str; 2] = ["log10_L_star_inf", "log10_B_nm"];

/// μ, φ on a full grid over (ln P/P*, b̃, ΔL, ln I).
#[derive(Clone, Debug)]
pub struct AtlasTable {
    pub path: PathBuf,
    pub model: String,
    pub mu_dry: f64,
    pub mu_lub_inf: f64,
    /// Levels of P/P*, b̃, ΔL, I (increasing, natural units).
    pub levels: [Vec<f64>; 4],
    /// ΔL used by the diagnosis (one of the levels or inside their range).
    pub delta_l: f64,
    /// μ and φ at the nodes, index ((i_pp · n_b + i_b) · n_dl + i_dl) · n_i + i_i.
    mu: Vec<f64>,
    phi: Vec<f64>,
}

fn atlas_err(path: &Path, reason: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Atlas {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn f64_column(path: &Path, batch: &RecordBatch, name: &str) -> Result<Vec<Option<f64>>> {
    let col = batch.column_by_name(name).ok_or_else(|| {
        atlas_err(
            path,
            format!(
                "no `{name}` column (an atlas from `sweep atlas` has the results columns P_over_Pstar, b_tilde, delta_L, I, mu, phi, status, ...)"
            ),
        )
    })?;
    let c = arrow::compute::cast(col, &DataType::Float64)
        .map_err(|e| atlas_err(path, format!("column `{name}` is not numeric: {e}")))?;
    let a = c.as_primitive::<Float64Type>();
    Ok((0..a.len())
        .map(|k| if a.is_null(k) { None } else { Some(a.value(k)) })
        .collect())
}

fn str_column(path: &Path, batch: &RecordBatch, name: &str) -> Result<Vec<Option<String>>> {
    let col = batch
        .column_by_name(name)
        .ok_or_else(|| atlas_err(path, format!("no `{name}` column")))?;
    let c = arrow::compute::cast(col, &DataType::Utf8)
        .map_err(|e| atlas_err(path, format!("column `{name}` is not text: {e}")))?;
    let a = c.as_string::<i32>();
    Ok((0..a.len())
        .map(|k| {
            if a.is_null(k) {
                None
            } else {
                Some(a.value(k).to_string())
            }
        })
        .collect())
}

fn levels_of(v: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut l: Vec<f64> = v.collect();
    l.sort_by(f64::total_cmp);
    l.dedup();
    l
}

/// Bracketing cell and weight of `x` on increasing `levels` (transformed by `tf`); outside the
/// range the edge cell is extrapolated linearly.
fn bracket(levels: &[f64], x: f64, tf: fn(f64) -> f64) -> (usize, f64) {
    if levels.len() == 1 {
        return (0, 0.0);
    }
    let k = match levels.partition_point(|&l| l <= x) {
        0 => 0,
        n if n >= levels.len() => levels.len() - 2,
        n => n - 1,
    };
    let (a, b) = (tf(levels[k]), tf(levels[k + 1]));
    (k, (tf(x) - a) / (b - a))
}

fn ident(x: f64) -> f64 {
    x
}

fn ln(x: f64) -> f64 {
    x.ln()
}

impl AtlasTable {
    /// Reads `DIR/atlas.parquet`. `model` selects one model when the atlas holds several;
    /// `delta_l` selects ΔL (default: the atlas's only level).
    pub fn load(dir: &Path, model: Option<&str>, delta_l: Option<f64>) -> Result<AtlasTable> {
        let path = dir.join(ATLAS_FILE);
        if !path.is_file() {
            return Err(atlas_err(
                &path,
                "not found: --model expects an atlas directory made by `sweep atlas`",
            ));
        }
        let file = std::fs::File::open(&path).map_err(crate::error::io_err(&path))?;
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .and_then(|b| b.build())
            .map_err(|e| atlas_err(&path, format!("not a readable Parquet file: {e}")))?;
        let mut batches = Vec::new();
        for b in reader {
            batches.push(b.map_err(|e| atlas_err(&path, format!("reading: {e}")))?);
        }
        let schema = batches
            .first()
            .map(|b| b.schema())
            .ok_or_else(|| atlas_err(&path, "the atlas has no rows"))?;
        let batch = arrow::compute::concat_batches(&schema, &batches)
            .map_err(|e| atlas_err(&path, e.to_string()))?;
        // μ and φ first: an atlas without them cannot be a base model, whatever else it has.
        let mu = f64_column(&path, &batch, "mu")?;
        let phi = f64_column(&path, &batch, "phi")?;
        let pp = f64_column(&path, &batch, "P_over_Pstar")?;
        let bt = f64_column(&path, &batch, "b_tilde")?;
        let dl = f64_column(&path, &batch, "delta_L")?;
        let ii = f64_column(&path, &batch, "I")?;
        let mu_dry = f64_column(&path, &batch, "mu_dry")?;
        let mu_lub = f64_column(&path, &batch, "mu_lub_inf")?;
        let models = str_column(&path, &batch, "model")?;
        let status = str_column(&path, &batch, "status")?;
        let usable: Vec<usize> = (0..batch.num_rows())
            .filter(|&k| {
                status[k].as_deref() == Some("ok")
                    && mu[k].is_some_and(f64::is_finite)
                    && phi[k].is_some_and(f64::is_finite)
                    && [pp[k], bt[k], dl[k], ii[k]]
                        .iter()
                        .all(|v| v.is_some_and(f64::is_finite))
                    && models[k].is_some()
            })
            .collect();
        let mut names: Vec<String> = usable.iter().filter_map(|&k| models[k].clone()).collect();
        names.sort();
        names.dedup();
        let model = match (model, names.as_slice()) {
            (_, []) => {
                return Err(atlas_err(
                    &path,
                    "no usable row (status ok with mu and phi)",
                ))
            }
            (Some(m), _) if names.iter().any(|n| n == m) => m.to_string(),
            (Some(m), _) => {
                return Err(atlas_err(
                    &path,
                    format!("no usable row of model `{m}` (has: {})", names.join(", ")),
                ))
            }
            (None, [one]) => one.clone(),
            (None, _) => {
                return Err(atlas_err(
                    &path,
                    format!(
                        "holds several models ({}): choose one with --atlas-model",
                        names.join(", ")
                    ),
                ))
            }
        };
        let rows: Vec<usize> = usable
            .into_iter()
            .filter(|&k| models[k].as_deref() == Some(model.as_str()))
            .collect();
        let (md, ml) = (
            levels_of(rows.iter().map(|&k| mu_dry[k].unwrap_or(f64::NAN))),
            levels_of(rows.iter().map(|&k| mu_lub[k].unwrap_or(f64::NAN))),
        );
        if md.len() != 1 || ml.len() != 1 || !md[0].is_finite() || !ml[0].is_finite() {
            return Err(atlas_err(
                &path,
                format!(
                    "model `{model}` has several physics settings (mu_dry {md:?}, mu_lub_inf {ml:?}): one flow-curve family is needed"
                ),
            ));
        }
        let get = |col: &[Option<f64>], k: usize| col[k].unwrap_or(f64::NAN);
        // ΔL first: only the ΔL slices the interpolation uses (the level itself, or the two
        // bracketing it) must be full grids, so an atlas of families (Figs. 5, 6, 8: P/P*
        // varied at one ΔL, ΔL varied at one P/P*) still serves at a ΔL where it is complete.
        let all_dl = levels_of(rows.iter().map(|&k| get(&dl, k)));
        let dls = &all_dl;
        let delta_l = match delta_l {
            None if dls.len() == 1 => dls[0],
            None => {
                return Err(atlas_err(
                    &path,
                    format!(
                        "model `{model}` has delta_L levels {dls:?}: choose one with --delta-l"
                    ),
                ))
            }
            Some(x) if x >= dls[0] && x <= dls[dls.len() - 1] => x,
            Some(x) => {
                return Err(atlas_err(
                    &path,
                    format!("--delta-l {x} is outside the atlas's delta_L levels {dls:?}"),
                ))
            }
        };
        let used: Vec<f64> = match dls.iter().position(|&v| v == delta_l) {
            Some(k) => vec![dls[k]],
            None => {
                let k = dls.partition_point(|&v| v < delta_l);
                vec![dls[k - 1], dls[k]]
            }
        };
        let rows: Vec<usize> = rows
            .into_iter()
            .filter(|&k| used.contains(&get(&dl, k)))
            .collect();
        let levels = [
            levels_of(rows.iter().map(|&k| get(&pp, k))),
            levels_of(rows.iter().map(|&k| get(&bt, k))),
            levels_of(rows.iter().map(|&k| get(&dl, k))),
            levels_of(rows.iter().map(|&k| get(&ii, k))),
        ];
        for (a, name) in [(0usize, "P_over_Pstar"), (1, "b_tilde"), (3, "I")] {
            if levels[a].len() < 2 {
                return Err(atlas_err(
                    &path,
                    format!("model `{model}`: `{name}` has a single level; at least 2 are needed to interpolate"),
                ));
            }
        }
        if levels[0][0] <= 0.0 || levels[3][0] <= 0.0 || levels[1][0] < 0.0 {
            return Err(atlas_err(
                &path,
                "P_over_Pstar and I must be > 0 and b_tilde >= 0",
            ));
        }
        let n: Vec<usize> = levels.iter().map(Vec::len).collect();
        let total = n.iter().product::<usize>();
        let mut sum = vec![(0.0, 0.0, 0usize); total];
        let pos = |l: &[f64], x: f64| l.partition_point(|&v| v < x);
        for &k in &rows {
            let ix = [
                pos(&levels[0], get(&pp, k)),
                pos(&levels[1], get(&bt, k)),
                pos(&levels[2], get(&dl, k)),
                pos(&levels[3], get(&ii, k)),
            ];
            let flat = ((ix[0] * n[1] + ix[1]) * n[2] + ix[2]) * n[3] + ix[3];
            let s = &mut sum[flat];
            s.0 += get(&mu, k);
            s.1 += get(&phi, k);
            s.2 += 1;
        }
        let present = sum.iter().filter(|s| s.2 > 0).count();
        if present < total {
            let miss = sum.iter().position(|s| s.2 == 0).unwrap_or(0);
            let (mut r, mut ix) = (miss, [0usize; 4]);
            for a in (0..4).rev() {
                ix[a] = r % n[a];
                r /= n[a];
            }
            return Err(atlas_err(
                &path,
                format!(
                    "model `{model}` is not a full grid over (P/P*, b_tilde, delta_L, I) at delta_L = {used:?} ({}x{}x{}x{} levels, {present} of {total} nodes usable); e.g. no usable row at P/P* = {}, b_tilde = {}, delta_L = {}, I = {}",
                    n[0], n[1], n[2], n[3],
                    levels[0][ix[0]], levels[1][ix[1]], levels[2][ix[2]], levels[3][ix[3]]
                ),
            ));
        }
        Ok(AtlasTable {
            path,
            model,
            mu_dry: md[0],
            mu_lub_inf: ml[0],
            delta_l,
            mu: sum.iter().map(|s| s.0 / s.2 as f64).collect(),
            phi: sum.iter().map(|s| s.1 / s.2 as f64).collect(),
            levels,
        })
    }

    /// Multilinear μ, φ at (P/P*, b̃, I) and the table's ΔL.
    pub fn eval(&self, p_over_pstar: f64, b_tilde: f64, i: f64) -> (f64, f64) {
        let l = &self.levels;
        let n: Vec<usize> = l.iter().map(Vec::len).collect();
        let cells = [
            bracket(&l[0], p_over_pstar, ln),
            bracket(&l[1], b_tilde, ident),
            bracket(&l[2], self.delta_l, ident),
            bracket(&l[3], i, ln),
        ];
        let (mut mu, mut phi) = (0.0, 0.0);
        for corner in 0..16usize {
            let mut w = 1.0;
            let mut ix = [0usize; 4];
            for a in 0..4 {
                let up = (corner >> a) & 1;
                if n[a] == 1 {
                    if up == 1 {
                        w = 0.0;
                    }
                    continue;
                }
                let (k, t) = cells[a];
                ix[a] = k + up;
                w *= if up == 1 { t } else { 1.0 - t };
            }
            if w == 0.0 {
                continue;
            }
            let flat = ((ix[0] * n[1] + ix[1]) * n[2] + ix[2]) * n[3] + ix[3];
            mu += w * self.mu[flat];
            phi += w * self.phi[flat];
        }
        (mu, phi)
    }

    /// The box of (log10 𝓛*∞, log10 B/nm) inside which every recording maps inside the grid, or
    /// an error saying which recordings fall outside the atlas's range and why.
    pub fn calibration_box(&self, pts: &[RheoPoint]) -> Result<[ParamSpec; 2]> {
        let l = &self.levels;
        let (i_lo, i_hi) = (l[3][0], l[3][l[3].len() - 1]);
        for p in pts {
            if p.i < i_lo || p.i > i_hi {
                return Err(atlas_err(
                    &self.path,
                    format!(
                        "recordings row {}: I = {} is outside the atlas's range [{i_lo}, {i_hi}]",
                        p.row, p.i
                    ),
                ));
            }
        }
        let (bt_lo, bt_hi) = (l[1][0], l[1][l[1].len() - 1]);
        if let Some(p) = pts.iter().find(|p| p.b <= 0.0) {
            if bt_lo > 0.0 {
                return Err(atlas_err(
                    &self.path,
                    format!(
                        "recordings row {}: uncoated (b = 0) but the atlas's b_tilde starts at {bt_lo} (add b_tilde = 0 to the grid)",
                        p.row
                    ),
                ));
            }
        }
        let coated: Vec<&RheoPoint> = pts.iter().filter(|p| p.b > 0.0).collect();
        if coated.is_empty() {
            return Err(DiagnoseError::Insufficient(
                "no coated recordings (b > 0): nothing to calibrate against an atlas".into(),
            ));
        }
        // P/P* = q 𝓛*∞² with q = P ρ_g d⁴/(η b)² (eq. 10): one shift of ln P/P* for all rows.
        let lq: Vec<f64> = coated
            .iter()
            .map(|p| {
                let eb = ETA_PA_S * p.b;
                (p.p * RHO_GRAIN * p.d.powi(4) / (eb * eb)).log10()
            })
            .collect();
        let (q_lo, q_hi) = lq
            .iter()
            .fold((f64::MAX, f64::MIN), |a, v| (a.0.min(*v), a.1.max(*v)));
        let (pp_lo, pp_hi) = (l[0][0].log10(), l[0][l[0].len() - 1].log10());
        let (ls_lo, ls_hi) = ((pp_lo - q_lo) / 2.0, (pp_hi - q_hi) / 2.0);
        if ls_lo > ls_hi {
            return Err(atlas_err(
                &self.path,
                format!(
                    "the recordings span P/P* over a factor {:.3e} (P d^4/b^2 varies that much) but the atlas only over {:.3e} ([{}, {}]): no L*_inf maps them all inside",
                    10f64.powf(q_hi - q_lo),
                    10f64.powf(pp_hi - pp_lo),
                    l[0][0],
                    l[0][l[0].len() - 1]
                ),
            ));
        }
        let (b_lo, b_hi) = coated
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.b), a.1.max(p.b)));
        // b̃ = b/B ∈ [bt_lo, bt_hi] for every coated row (between b̃ = 0 and the first level the
        // grid interpolates towards the dry law; above 10⁶ nm, B would make every coating nil).
        let lb_lo = (b_hi * 1e9 / bt_hi).log10();
        let lb_hi = if bt_lo > 0.0 {
            (b_lo * 1e9 / bt_lo).log10()
        } else {
            6.0f64.max(lb_lo)
        };
        if lb_lo > lb_hi || bt_hi <= 0.0 {
            return Err(atlas_err(
                &self.path,
                format!(
                    "the recordings' coatings span b = {:.4}-{:.4} nm (a factor {:.3}) but the atlas's b_tilde only {bt_lo}-{bt_hi}: no B maps them all inside",
                    b_lo * 1e9,
                    b_hi * 1e9,
                    b_hi / b_lo
                ),
            ));
        }
        // A hair inside the box so that rounding never leaves the grid.
        let eps = 1e-9;
        Ok([
            ParamSpec {
                name: ATLAS_BASE_NAMES[0].into(),
                lo: ls_lo + eps,
                hi: (ls_hi - eps).max(ls_lo + eps),
                scale: 1.0,
            },
            ParamSpec {
                name: ATLAS_BASE_NAMES[1].into(),
                lo: lb_lo + eps,
                hi: (lb_hi - eps).max(lb_lo + eps),
                scale: 1.0,
            },
        ])
    }

    /// (P/P*, b̃) of a recording for calibration θ = (log10 𝓛*∞, log10 B/nm); uncoated rows
    /// map to b̃ = 0 at the grid's largest P/P* (at b̃ = 0 the law is dry whatever P/P*).
    pub fn state(&self, theta: &[f64], pt: &RheoPoint) -> Result<(f64, f64)> {
        if pt.b <= 0.0 {
            return Ok((self.levels[0][self.levels[0].len() - 1], 0.0));
        }
        let l_star = 10f64.powf(theta[0]);
        let b_scale = 10f64.powf(theta[1]) * 1e-9;
        let ps = sweep_physics::p_star(ETA_PA_S, pt.b, RHO_GRAIN, pt.d, l_star)?;
        Ok((pt.p / ps, pt.b / b_scale))
    }
}

#[cfg(test)]
mod tests {
    use super::bracket;

    #[test]
    fn bracket_interpolates_and_extrapolates_the_edge_cell() {
        let l = [1.0, 2.0, 4.0];
        assert_eq!(bracket(&l, 3.0, super::ident), (1, 0.5));
        assert_eq!(bracket(&l, 4.0, super::ident), (1, 1.0));
        assert_eq!(bracket(&l, 0.0, super::ident), (0, -1.0));
        let (k, t) = bracket(&l, 2.0f64.sqrt(), super::ln);
        assert_eq!(k, 0);
        assert!((t - 0.5).abs() < 1e-12);
        assert_eq!(bracket(&[0.9], 0.7, super::ident), (0, 0.0));
    }
}
