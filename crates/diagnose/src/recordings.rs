//! Recordings in: measured flow curves (annular rheometer) and four-ball friction data, from CSV
//! or Parquet, either already reduced (`P_Pa, I, mu, phi, b_nm, d_mm`) or as raw instrument logs
//! converted with the paper's formulas (`sweep_physics::instruments`). See `docs/diagnose.md`.
//!
//! Every cell is validated; a bad cell is an error naming the file, the 1-based data row and the
//! column. With `skip_bad_rows` the row is skipped instead and listed in [`Skipped`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use crate::error::{io_err, DiagnoseError, Result};

/// One point of a flow curve, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct RheoPoint {
    /// Imposed pressure P (Pa).
    pub p: f64,
    /// Inertial number I (dimensionless).
    pub i: f64,
    /// Bulk friction μ = τ/P.
    pub mu: f64,
    /// Solid volume fraction φ.
    pub phi: f64,
    /// Mean coating thickness b (m).
    pub b: f64,
    /// Grain diameter d (m).
    pub d: f64,
    /// 1σ error of μ (given or estimated).
    pub mu_err: f64,
    /// 1σ error of φ (given or estimated).
    pub phi_err: f64,
    /// Layer thickness h (m), if recorded.
    pub h: Option<f64>,
    /// Sample label.
    pub sample: Option<String>,
    /// 1-based data row in the source file.
    pub row: usize,
}

/// One four-ball measurement, in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct TriboPoint {
    /// Contact normal force F_n (N).
    pub f_n: f64,
    /// Sliding velocity V (m/s).
    pub v: f64,
    /// Coating thickness b (m).
    pub b: f64,
    /// Grain diameter d (m).
    pub d: f64,
    /// Interparticle friction μ_p.
    pub mu_p: f64,
    /// 1σ error of μ_p.
    pub mu_p_err: f64,
    pub sample: Option<String>,
    pub row: usize,
}

/// A row skipped under `--skip-bad-rows`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Skipped {
    pub row: usize,
    pub column: String,
    pub reason: String,
}

/// How the 1σ errors were obtained.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ErrorEstimate {
    /// `"given"` (columns present for every row), `"estimated"` or `"mixed"`.
    pub source: String,
    /// Pooled σ estimated from the scatter about a smooth per-curve fit (if estimated).
    pub sigma_mu: Option<f64>,
    pub sigma_phi: Option<f64>,
    /// Residual degrees of freedom behind the estimate.
    pub dof: usize,
    /// The method, in words.
    pub method: String,
}

impl ErrorEstimate {
    /// Degrees of freedom of the estimate when some errors were estimated from the data's own
    /// scatter; `None` when every error was given.
    pub fn estimated_dof(&self) -> Option<usize> {
        (self.source != "given").then_some(self.dof)
    }
}

/// Flow-curve recordings.
#[derive(Clone, Debug)]
pub struct RheoRecordings {
    pub path: PathBuf,
    pub points: Vec<RheoPoint>,
    pub skipped: Vec<Skipped>,
    pub errors: ErrorEstimate,
    /// `"reduced"` or `"rheometer_raw"`.
    pub format: String,
}

/// Four-ball recordings.
#[derive(Clone, Debug)]
pub struct TriboRecordings {
    pub path: PathBuf,
    pub points: Vec<TriboPoint>,
    pub skipped: Vec<Skipped>,
    pub errors: ErrorEstimate,
    /// `"reduced"` or `"fourball_raw"`.
    pub format: String,
}

/// Either kind.
#[derive(Clone, Debug)]
pub enum Recordings {
    Rheology(RheoRecordings),
    Tribology(TriboRecordings),
}

/// A table of text cells (CSV cells as written; Parquet cells formatted with `{}`, which
/// round-trips f64 exactly; nulls as empty strings).
struct Table {
    columns: Vec<String>,
    rows: Vec<Vec<String>>,
}

fn read_csv(path: &Path) -> Result<Table> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .map_err(|e| csv_err(path, e))?;
    let columns = rdr
        .headers()
        .map_err(|e| csv_err(path, e))?
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_err(path, e))?;
        rows.push(rec.iter().map(|s| s.to_string()).collect());
    }
    Ok(Table { columns, rows })
}

fn csv_err(path: &Path, e: csv::Error) -> DiagnoseError {
    if let csv::ErrorKind::Io(_) = e.kind() {
        if let csv::ErrorKind::Io(ioe) = e.into_kind() {
            return DiagnoseError::Io {
                path: path.to_path_buf(),
                source: ioe,
            };
        }
        unreachable!()
    }
    DiagnoseError::Csv {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn pq_err(path: &Path, e: impl std::fmt::Display) -> DiagnoseError {
    DiagnoseError::Parquet {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn read_parquet(path: &Path) -> Result<Table> {
    use arrow::array::{
        Array, Float32Array, Float64Array, Int32Array, Int64Array, LargeStringArray, StringArray,
    };
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| pq_err(path, e))?
        .build()
        .map_err(|e| pq_err(path, e))?;
    let mut columns: Vec<String> = Vec::new();
    let mut rows: Vec<Vec<String>> = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| pq_err(path, e))?;
        if columns.is_empty() {
            columns = batch
                .schema()
                .fields()
                .iter()
                .map(|f| f.name().clone())
                .collect();
        }
        let n = batch.num_rows();
        let base = rows.len();
        rows.extend((0..n).map(|_| Vec::with_capacity(columns.len())));
        for (ci, col) in batch.columns().iter().enumerate() {
            let any = col.as_any();
            for r in 0..n {
                let cell = if col.is_null(r) {
                    String::new()
                } else if let Some(a) = any.downcast_ref::<Float64Array>() {
                    format!("{}", a.value(r))
                } else if let Some(a) = any.downcast_ref::<Float32Array>() {
                    format!("{}", a.value(r))
                } else if let Some(a) = any.downcast_ref::<Int64Array>() {
                    format!("{}", a.value(r))
                } else if let Some(a) = any.downcast_ref::<Int32Array>() {
                    format!("{}", a.value(r))
                } else if let Some(a) = any.downcast_ref::<StringArray>() {
                    a.value(r).to_string()
                } else if let Some(a) = any.downcast_ref::<LargeStringArray>() {
                    a.value(r).to_string()
                } else {
                    return Err(pq_err(
                        path,
                        format!(
                            "column `{}` has unsupported type {}",
                            columns[ci],
                            col.data_type()
                        ),
                    ));
                };
                rows[base + r].push(cell);
            }
        }
    }
    Ok(Table { columns, rows })
}

fn read_table(path: &Path) -> Result<Table> {
    let is_pq = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("parquet") || e.eq_ignore_ascii_case("pq"));
    if is_pq {
        read_parquet(path)
    } else {
        read_csv(path)
    }
}

/// Physical range check of one numeric column.
#[derive(Clone, Copy)]
enum Range {
    Positive,
    NonNegative,
    /// Strictly inside (0, 1).
    Fraction,
}

struct RowReader<'a> {
    path: &'a Path,
    idx: BTreeMap<&'a str, usize>,
}

impl<'a> RowReader<'a> {
    fn new(path: &'a Path, table: &'a Table, required: &[&str]) -> Result<Self> {
        let idx: BTreeMap<&str, usize> = table
            .columns
            .iter()
            .enumerate()
            .map(|(i, c)| (c.as_str(), i))
            .collect();
        for c in required {
            if !idx.contains_key(c) {
                return Err(DiagnoseError::MissingColumn {
                    path: path.to_path_buf(),
                    column: c.to_string(),
                    have: table.columns.join(", "),
                });
            }
        }
        Ok(RowReader { path, idx })
    }

    fn bad(&self, row: usize, column: &str, value: &str, reason: &str) -> DiagnoseError {
        DiagnoseError::BadCell {
            path: self.path.to_path_buf(),
            row,
            column: column.to_string(),
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }

    /// A required number.
    fn num(&self, cells: &[String], row: usize, col: &str, range: Range) -> Result<f64> {
        let raw = cells.get(self.idx[col]).map(|s| s.as_str()).unwrap_or("");
        if raw.is_empty() {
            return Err(self.bad(row, col, raw, "empty cell"));
        }
        let v: f64 = raw
            .parse()
            .map_err(|_| self.bad(row, col, raw, "not a number"))?;
        if !v.is_finite() {
            return Err(self.bad(row, col, raw, "not finite"));
        }
        let ok = match range {
            Range::Positive => v > 0.0,
            Range::NonNegative => v >= 0.0,
            Range::Fraction => v > 0.0 && v < 1.0,
        };
        if !ok {
            let why = match range {
                Range::Positive => "must be > 0",
                Range::NonNegative => "must be >= 0",
                Range::Fraction => "must lie in (0, 1)",
            };
            return Err(self.bad(row, col, raw, why));
        }
        Ok(v)
    }

    /// An optional number: absent column or empty cell gives None.
    fn opt(&self, cells: &[String], row: usize, col: &str, range: Range) -> Result<Option<f64>> {
        match self.idx.get(col) {
            None => Ok(None),
            Some(&i) if cells.get(i).is_none_or(|s| s.is_empty()) => Ok(None),
            Some(_) => self.num(cells, row, col, range).map(Some),
        }
    }

    fn text(&self, cells: &[String], col: &str) -> Option<String> {
        self.idx
            .get(col)
            .and_then(|&i| cells.get(i))
            .filter(|s| !s.is_empty())
            .cloned()
    }
}

/// Runs `parse` over all rows; a failing row is an error, or skipped when `skip_bad_rows`.
fn parse_rows<T>(
    table: &Table,
    skip_bad_rows: bool,
    mut parse: impl FnMut(&[String], usize) -> Result<T>,
) -> Result<(Vec<T>, Vec<Skipped>)> {
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for (k, cells) in table.rows.iter().enumerate() {
        let row = k + 1;
        match parse(cells, row) {
            Ok(v) => out.push(v),
            Err(DiagnoseError::BadCell {
                column,
                value,
                reason,
                ..
            }) if skip_bad_rows => skipped.push(Skipped {
                row,
                column,
                reason: format!("{reason} (value `{value}`)"),
            }),
            Err(e) => return Err(e),
        }
    }
    Ok((out, skipped))
}

/// Reads recordings of any supported kind, detected from the header:
/// reduced flow curves (`P_Pa, I, mu, phi, b_nm, d_mm`), raw rheometer logs
/// (`torque_Nm, omega_rad_s, gap_mm, P_Pa, grain_mass_kg, b_nm, d_mm`), reduced four-ball data
/// (`F_n_N, V_m_s, mu_p, b_nm, d_mm`) or raw four-ball logs (`load_N, omega_rad_s, torque_Nm,
/// b_nm, d_mm`).
pub fn read(path: &Path, skip_bad_rows: bool) -> Result<Recordings> {
    let table = read_table(path)?;
    let has = |c: &str| table.columns.iter().any(|x| x == c);
    if has("mu") && has("I") {
        read_rheo_reduced(path, &table, skip_bad_rows).map(Recordings::Rheology)
    } else if has("torque_Nm") && has("gap_mm") {
        read_rheo_raw(path, &table, skip_bad_rows).map(Recordings::Rheology)
    } else if has("mu_p") {
        read_tribo_reduced(path, &table, skip_bad_rows).map(Recordings::Tribology)
    } else if has("load_N") && has("torque_Nm") {
        read_tribo_raw(path, &table, skip_bad_rows).map(Recordings::Tribology)
    } else {
        Err(DiagnoseError::MissingColumn {
            path: path.to_path_buf(),
            column: "P_Pa, I, mu, phi, b_nm, d_mm (flow curves) or F_n_N, V_m_s, mu_p, b_nm, d_mm (four-ball)".into(),
            have: table.columns.join(", "),
        })
    }
}

const RHEO_REQUIRED: [&str; 6] = ["P_Pa", "I", "mu", "phi", "b_nm", "d_mm"];

fn read_rheo_reduced(path: &Path, table: &Table, skip: bool) -> Result<RheoRecordings> {
    let rr = RowReader::new(path, table, &RHEO_REQUIRED)?;
    let (points, skipped) = parse_rows(table, skip, |c, row| {
        Ok(RheoPoint {
            p: rr.num(c, row, "P_Pa", Range::Positive)?,
            i: rr.num(c, row, "I", Range::Positive)?,
            mu: rr.num(c, row, "mu", Range::Positive)?,
            phi: rr.num(c, row, "phi", Range::Fraction)?,
            b: rr.num(c, row, "b_nm", Range::NonNegative)? * 1e-9,
            d: rr.num(c, row, "d_mm", Range::Positive)? * 1e-3,
            mu_err: rr
                .opt(c, row, "mu_err", Range::Positive)?
                .unwrap_or(f64::NAN),
            phi_err: rr
                .opt(c, row, "phi_err", Range::Positive)?
                .unwrap_or(f64::NAN),
            h: rr.opt(c, row, "h_mm", Range::Positive)?.map(|h| h * 1e-3),
            sample: rr.text(c, "sample"),
            row,
        })
    })?;
    finish_rheo(path, points, skipped, "reduced")
}

fn read_rheo_raw(path: &Path, table: &Table, skip: bool) -> Result<RheoRecordings> {
    use sweep_physics::instruments as ins;
    let req = [
        "torque_Nm",
        "omega_rad_s",
        "gap_mm",
        "P_Pa",
        "grain_mass_kg",
        "b_nm",
        "d_mm",
    ];
    let rr = RowReader::new(path, table, &req)?;
    let (points, skipped) = parse_rows(table, skip, |c, row| {
        let torque = rr.num(c, row, "torque_Nm", Range::Positive)?;
        let omega = rr.num(c, row, "omega_rad_s", Range::Positive)?;
        let h = rr.num(c, row, "gap_mm", Range::Positive)? * 1e-3;
        let p = rr.num(c, row, "P_Pa", Range::Positive)?;
        let m_g = rr.num(c, row, "grain_mass_kg", Range::Positive)?;
        let b = rr.num(c, row, "b_nm", Range::NonNegative)? * 1e-9;
        let d = rr.num(c, row, "d_mm", Range::Positive)? * 1e-3;
        let m = ins::AnnularRheometer::default()
            .convert(
                torque,
                omega,
                h,
                m_g,
                p,
                d,
                sweep_physics::defaults::RHO_GRAIN,
            )
            .map_err(|e| rr.bad(row, "torque_Nm", &torque.to_string(), &e.to_string()))?;
        if !(m.phi > 0.0 && m.phi < 1.0) {
            return Err(rr.bad(
                row,
                "grain_mass_kg",
                &m_g.to_string(),
                &format!("gives phi = {} outside (0, 1)", m.phi),
            ));
        }
        // Errors of the raw signals propagate linearly: σ_μ = σ_Γ μ/Γ; σ_φ = σ_h φ/h.
        let mu_err = rr
            .opt(c, row, "torque_err_Nm", Range::Positive)?
            .map_or(f64::NAN, |s| s * m.mu / torque);
        let phi_err = rr
            .opt(c, row, "gap_err_mm", Range::Positive)?
            .map_or(f64::NAN, |s| s * 1e-3 * m.phi / h);
        Ok(RheoPoint {
            p,
            i: m.i,
            mu: m.mu,
            phi: m.phi,
            b,
            d,
            mu_err,
            phi_err,
            h: Some(h),
            sample: rr.text(c, "sample"),
            row,
        })
    })?;
    finish_rheo(path, points, skipped, "rheometer_raw")
}

fn finish_rheo(
    path: &Path,
    mut points: Vec<RheoPoint>,
    skipped: Vec<Skipped>,
    format: &str,
) -> Result<RheoRecordings> {
    if points.len() < 12 {
        return Err(DiagnoseError::Insufficient(format!(
            "{}: {} usable rows; at least 12 are needed to calibrate the base model",
            path.display(),
            points.len()
        )));
    }
    let errors = estimate_rheo_errors(&mut points)?;
    Ok(RheoRecordings {
        path: path.to_path_buf(),
        points,
        skipped,
        errors,
        format: format.into(),
    })
}

fn read_tribo_reduced(path: &Path, table: &Table, skip: bool) -> Result<TriboRecordings> {
    let rr = RowReader::new(path, table, &["F_n_N", "V_m_s", "mu_p", "b_nm", "d_mm"])?;
    let (points, skipped) = parse_rows(table, skip, |c, row| {
        Ok(TriboPoint {
            f_n: rr.num(c, row, "F_n_N", Range::Positive)?,
            v: rr.num(c, row, "V_m_s", Range::Positive)?,
            b: rr.num(c, row, "b_nm", Range::NonNegative)? * 1e-9,
            d: rr.num(c, row, "d_mm", Range::Positive)? * 1e-3,
            mu_p: rr.num(c, row, "mu_p", Range::Positive)?,
            mu_p_err: rr
                .opt(c, row, "mu_p_err", Range::Positive)?
                .unwrap_or(f64::NAN),
            sample: rr.text(c, "sample"),
            row,
        })
    })?;
    finish_tribo(path, points, skipped, "reduced")
}

fn read_tribo_raw(path: &Path, table: &Table, skip: bool) -> Result<TriboRecordings> {
    use sweep_physics::instruments as ins;
    let rr = RowReader::new(
        path,
        table,
        &["load_N", "omega_rad_s", "torque_Nm", "b_nm", "d_mm"],
    )?;
    let (points, skipped) = parse_rows(table, skip, |c, row| {
        let load = rr.num(c, row, "load_N", Range::Positive)?;
        let omega = rr.num(c, row, "omega_rad_s", Range::Positive)?;
        let torque = rr.num(c, row, "torque_Nm", Range::Positive)?;
        let b = rr.num(c, row, "b_nm", Range::NonNegative)? * 1e-9;
        let d = rr.num(c, row, "d_mm", Range::Positive)? * 1e-3;
        let m = ins::four_ball(torque, load, omega, d)
            .map_err(|e| rr.bad(row, "load_N", &load.to_string(), &e.to_string()))?;
        let mu_p_err = rr
            .opt(c, row, "torque_err_Nm", Range::Positive)?
            .map_or(f64::NAN, |s| s * m.mu_p / torque);
        Ok(TriboPoint {
            f_n: m.f_n,
            v: m.v,
            b,
            d,
            mu_p: m.mu_p,
            mu_p_err,
            sample: rr.text(c, "sample"),
            row,
        })
    })?;
    finish_tribo(path, points, skipped, "fourball_raw")
}

fn finish_tribo(
    path: &Path,
    mut points: Vec<TriboPoint>,
    skipped: Vec<Skipped>,
    format: &str,
) -> Result<TriboRecordings> {
    if points.len() < 8 {
        return Err(DiagnoseError::Insufficient(format!(
            "{}: {} usable rows; at least 8 are needed",
            path.display(),
            points.len()
        )));
    }
    let errors = estimate_tribo_errors(&mut points)?;
    Ok(TriboRecordings {
        path: path.to_path_buf(),
        points,
        skipped,
        errors,
        format: format.into(),
    })
}

/// Key of a flow curve: the (P, b, d, sample) it was measured at. Floats by their bits: the
/// values come from the same file, so equal conditions have identical bits.
pub fn curve_key(p: &RheoPoint) -> (u64, u64, u64, String) {
    (
        p.p.to_bits(),
        p.b.to_bits(),
        p.d.to_bits(),
        p.sample.clone().unwrap_or_default(),
    )
}

/// Residual sum of squares and dof of a least-squares polynomial of degree `deg` in x.
fn poly_rss(x: &[f64], y: &[f64], deg: usize) -> Option<(f64, usize)> {
    let n = x.len();
    let m = deg + 1;
    if n <= m {
        return None;
    }
    // Centre and scale x for conditioning.
    let mx = x.iter().sum::<f64>() / n as f64;
    let sx = (x.iter().map(|v| (v - mx).powi(2)).sum::<f64>() / n as f64)
        .sqrt()
        .max(1e-12);
    let xs: Vec<f64> = x.iter().map(|v| (v - mx) / sx).collect();
    let mut a = vec![vec![0.0; m]; m];
    let mut b = vec![0.0; m];
    for (xv, yv) in xs.iter().zip(y) {
        let pw: Vec<f64> = (0..m).map(|k| xv.powi(k as i32)).collect();
        for i in 0..m {
            b[i] += pw[i] * yv;
            for j in 0..m {
                a[i][j] += pw[i] * pw[j];
            }
        }
    }
    let c = crate::lm::cholesky_solve(&a, &b)?;
    let rss = xs
        .iter()
        .zip(y)
        .map(|(xv, yv)| {
            let f: f64 = (0..m).map(|k| c[k] * xv.powi(k as i32)).sum();
            (yv - f).powi(2)
        })
        .sum();
    Some((rss, n - m))
}

/// Pooled scatter about per-group smooth fits: each group (curve) is fitted by a polynomial in
/// ln x of degree min(4, n − 3) (≥ 2 residual dof per curve, flexible enough to follow a
/// lubrication transition or a shear-weakening dip); σ² = ΣRSS/Σdof.
fn pooled_poly(groups: &[(Vec<f64>, Vec<f64>)]) -> Option<(f64, usize)> {
    let (mut rss, mut dof) = (0.0, 0usize);
    for (x, y) in groups {
        if x.len() < 5 {
            continue;
        }
        let deg = (x.len() - 3).min(4);
        if let Some((r, d)) = poly_rss(x, y, deg) {
            rss += r;
            dof += d;
        }
    }
    (dof >= 3).then(|| ((rss / dof as f64).sqrt(), dof))
}

/// Pooled scatter of each interior point about the straight line through its two neighbours
/// (in ln x): e = y_k − (w₁ y_{k−1} + w₂ y_{k+1}) has variance σ² (1 + w₁² + w₂²) for white
/// noise; curvature only adds to it.
fn pooled_neighbours(groups: &[(Vec<f64>, Vec<f64>)]) -> Option<(f64, usize)> {
    let (mut s, mut n) = (0.0, 0usize);
    for (x, y) in groups {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|a, b| x[*a].total_cmp(&x[*b]));
        for w in idx.windows(3) {
            let (x0, x1, x2) = (x[w[0]], x[w[1]], x[w[2]]);
            if x2 <= x0 {
                continue;
            }
            let w2 = (x1 - x0) / (x2 - x0);
            let w1 = 1.0 - w2;
            let e = y[w[1]] - (w1 * y[w[0]] + w2 * y[w[2]]);
            s += e * e / (1.0 + w1 * w1 + w2 * w2);
            n += 1;
        }
    }
    (n >= 3).then(|| ((s / n as f64).sqrt(), n))
}

/// Both estimators are biased upward only (by curvature the smoother misses), so the smaller
/// is taken.
fn pooled_sigma(groups: &[(Vec<f64>, Vec<f64>)]) -> Option<(f64, usize)> {
    match (pooled_poly(groups), pooled_neighbours(groups)) {
        (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
        (a, b) => a.or(b),
    }
}

fn estimate_rheo_errors(points: &mut [RheoPoint]) -> Result<ErrorEstimate> {
    let missing_mu = points.iter().filter(|p| p.mu_err.is_nan()).count();
    let missing_phi = points.iter().filter(|p| p.phi_err.is_nan()).count();
    if missing_mu == 0 && missing_phi == 0 {
        return Ok(ErrorEstimate {
            source: "given".into(),
            sigma_mu: None,
            sigma_phi: None,
            dof: 0,
            method: "mu_err and phi_err columns".into(),
        });
    }
    let mut curves: BTreeMap<(u64, u64, u64, String), Vec<usize>> = BTreeMap::new();
    for (k, p) in points.iter().enumerate() {
        curves.entry(curve_key(p)).or_default().push(k);
    }
    let groups = |f: &dyn Fn(&RheoPoint) -> f64| -> Vec<(Vec<f64>, Vec<f64>)> {
        curves
            .values()
            .map(|ix| {
                (
                    ix.iter().map(|&k| points[k].i.ln()).collect(),
                    ix.iter().map(|&k| f(&points[k])).collect(),
                )
            })
            .collect()
    };
    let smu = pooled_sigma(&groups(&|p| p.mu));
    let sphi = pooled_sigma(&groups(&|p| p.phi));
    let (Some((smu, dof)), Some((sphi, _))) = (smu, sphi) else {
        return Err(DiagnoseError::Insufficient(
            "mu_err/phi_err absent and too few points per curve (need ≥ 4) to estimate the scatter"
                .into(),
        ));
    };
    // Floors: instrument resolution, so a perfectly smooth curve does not give σ = 0.
    let smu = smu.max(1e-4);
    let sphi = sphi.max(1e-5);
    for p in points.iter_mut() {
        if p.mu_err.is_nan() {
            p.mu_err = smu;
        }
        if p.phi_err.is_nan() {
            p.phi_err = sphi;
        }
    }
    Ok(ErrorEstimate {
        source: if missing_mu == points.len() && missing_phi == points.len() {
            "estimated".into()
        } else {
            "mixed".into()
        },
        sigma_mu: Some(smu),
        sigma_phi: Some(sphi),
        dof,
        method: "pooled scatter per curve in ln I: the smaller of (polynomial of degree min(4, n-3), RSS/dof) and (deviation from the line through neighbouring points)".into(),
    })
}

fn estimate_tribo_errors(points: &mut [TriboPoint]) -> Result<ErrorEstimate> {
    let missing = points.iter().filter(|p| p.mu_p_err.is_nan()).count();
    if missing == 0 {
        return Ok(ErrorEstimate {
            source: "given".into(),
            sigma_mu: None,
            sigma_phi: None,
            dof: 0,
            method: "mu_p_err column".into(),
        });
    }
    // Group by (b, d) and fit μ_p against ln(V/F_n), which is what eq. (8) depends on.
    let mut groups: BTreeMap<(u64, u64), (Vec<f64>, Vec<f64>)> = BTreeMap::new();
    for p in points.iter() {
        let g = groups.entry((p.b.to_bits(), p.d.to_bits())).or_default();
        g.0.push((p.v / p.f_n).ln());
        g.1.push(p.mu_p);
    }
    let g: Vec<_> = groups.into_values().collect();
    let Some((s, dof)) = pooled_sigma(&g) else {
        return Err(DiagnoseError::Insufficient(
            "mu_p_err absent and too few points per (b, d) group (need ≥ 4) to estimate the scatter".into(),
        ));
    };
    let s = s.max(1e-4);
    for p in points.iter_mut() {
        if p.mu_p_err.is_nan() {
            p.mu_p_err = s;
        }
    }
    Ok(ErrorEstimate {
        source: if missing == points.len() { "estimated".into() } else { "mixed".into() },
        sigma_mu: Some(s),
        sigma_phi: None,
        dof,
        method: "pooled scatter per (b, d) group in ln(V/F_n): the smaller of (polynomial of degree min(4, n-3), RSS/dof) and (deviation from the line through neighbouring points)".into(),
    })
}

fn is_parquet(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// Writes a table of named f64 columns plus an optional `sample` text column, as CSV or (by
/// extension `.parquet`) Parquet with zstd compression.
pub fn write_table(
    path: &Path,
    names: &[&str],
    cols: &[Vec<f64>],
    sample: Option<&[String]>,
) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let n = cols.first().map_or(0, |c| c.len());
    if is_parquet(path) {
        use arrow::array::{ArrayRef, Float64Array, StringArray};
        use arrow::datatypes::{DataType, Field, Schema};
        let mut fields: Vec<Field> = names
            .iter()
            .map(|n| Field::new(*n, DataType::Float64, false))
            .collect();
        let mut arrays: Vec<ArrayRef> = cols
            .iter()
            .map(|c| Arc::new(Float64Array::from(c.clone())) as ArrayRef)
            .collect();
        if let Some(s) = sample {
            fields.push(Field::new("sample", DataType::Utf8, false));
            arrays.push(Arc::new(StringArray::from(s.to_vec())));
        }
        let schema = Arc::new(Schema::new(fields));
        let batch = arrow::record_batch::RecordBatch::try_new(schema.clone(), arrays)
            .map_err(|e| pq_err(path, e))?;
        let file = std::fs::File::create(path).map_err(io_err(path))?;
        let props = parquet::file::properties::WriterProperties::builder()
            .set_compression(parquet::basic::Compression::ZSTD(
                parquet::basic::ZstdLevel::try_new(3).map_err(|e| pq_err(path, e))?,
            ))
            .build();
        let mut w = parquet::arrow::ArrowWriter::try_new(file, schema, Some(props))
            .map_err(|e| pq_err(path, e))?;
        w.write(&batch).map_err(|e| pq_err(path, e))?;
        w.close().map_err(|e| pq_err(path, e))?;
        return Ok(());
    }
    let mut w = csv::Writer::from_path(path).map_err(|e| csv_err(path, e))?;
    let mut header: Vec<&str> = names.to_vec();
    if sample.is_some() {
        header.push("sample");
    }
    w.write_record(&header).map_err(|e| csv_err(path, e))?;
    for r in 0..n {
        let mut rec: Vec<String> = cols.iter().map(|c| format!("{}", c[r])).collect();
        if let Some(s) = sample {
            rec.push(s[r].clone());
        }
        w.write_record(&rec).map_err(|e| csv_err(path, e))?;
    }
    w.flush().map_err(io_err(path))?;
    Ok(())
}

/// Writes flow-curve points in the reduced format (units: Pa, nm, mm).
pub fn write_rheo(path: &Path, pts: &[RheoPoint], with_errors: bool) -> Result<()> {
    let mut names = vec!["P_Pa", "I", "mu", "phi", "b_nm", "d_mm"];
    let mut cols: Vec<Vec<f64>> = vec![
        pts.iter().map(|p| p.p).collect(),
        pts.iter().map(|p| p.i).collect(),
        pts.iter().map(|p| p.mu).collect(),
        pts.iter().map(|p| p.phi).collect(),
        pts.iter().map(|p| round_sig(p.b * 1e9)).collect(),
        pts.iter().map(|p| round_sig(p.d * 1e3)).collect(),
    ];
    if with_errors {
        names.extend(["mu_err", "phi_err"]);
        cols.push(pts.iter().map(|p| p.mu_err).collect());
        cols.push(pts.iter().map(|p| p.phi_err).collect());
    }
    if pts.iter().all(|p| p.h.is_some()) {
        names.push("h_mm");
        cols.push(
            pts.iter()
                .map(|p| round_sig(p.h.unwrap_or(0.0) * 1e3))
                .collect(),
        );
    }
    let sample: Vec<String> = pts
        .iter()
        .map(|p| p.sample.clone().unwrap_or_default())
        .collect();
    write_table(path, &names, &cols, Some(&sample))
}

/// Writes four-ball points in the reduced format.
pub fn write_tribo(path: &Path, pts: &[TriboPoint], with_errors: bool) -> Result<()> {
    let mut names = vec!["F_n_N", "V_m_s", "mu_p", "b_nm", "d_mm"];
    let mut cols: Vec<Vec<f64>> = vec![
        pts.iter().map(|p| p.f_n).collect(),
        pts.iter().map(|p| p.v).collect(),
        pts.iter().map(|p| p.mu_p).collect(),
        pts.iter().map(|p| round_sig(p.b * 1e9)).collect(),
        pts.iter().map(|p| round_sig(p.d * 1e3)).collect(),
    ];
    if with_errors {
        names.push("mu_p_err");
        cols.push(pts.iter().map(|p| p.mu_p_err).collect());
    }
    let sample: Vec<String> = pts
        .iter()
        .map(|p| p.sample.clone().unwrap_or_default())
        .collect();
    write_table(path, &names, &cols, Some(&sample))
}

/// Rounds unit conversions (1e9 · 1e-9 …) back to 12 significant digits so files show `150`.
fn round_sig(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let e = v.abs().log10().floor() as i32;
    let f = 10f64.powi(11 - e);
    (v * f).round() / f
}
