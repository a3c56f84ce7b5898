//! DEM runs → recordings: converts the JSON lines written by `scripts/diagnose/dem-recordings.sh`
//! (one `sweep dem-point` measurement per line, wrapped with its physical labels) into flow-curve
//! points that [`crate::recordings`] writes and the diagnosis reads.
//!
//! The DEM is dimensionless in the coated law: it runs at (I, P/P*, b̃, ΔL) and a cohesion number
//! C = F_c/(P d²), at P_dem = 1000 Pa and d = 1 mm. A recording row is labelled with a physical
//! (P, b, d) of a material (η, ρ_g, 𝓛*∞, B, F_c∞); the mapping is
//! b̃ = b/B, P/P* = P/P*(η, b, ρ_g, d, 𝓛*∞) (eq. 10), C = F_c∞ (d/1 mm)(1 − e^{−b̃})/(P d²), and the
//! DEM pull-off force is C P_dem d_dem². The rigid-grain DEM depends on P only through P/E
//! (10⁻⁴ here), so a row labelled P ≠ P_dem is the same dimensionless state. [`DemMapping`]
//! re-derives the dimensionless state of every line from its labels and refuses a line that does
//! not match (so the recordings cannot silently claim a material the runs did not simulate).
//!
//! Line format: `{"key", "set", "P_Pa", "b_nm", "d_mm", "pull_off_n", "cmd", "dem": {...}}` or,
//! for a failed run, `{..., "error": "..."}`. Recorded per point: `I` = the DEM's measured
//! `i_measured` (slope of the central velocity profile: the local inertial number the mean-field
//! describes; the nominal U/h is kept in the JSON), `mu`, `phi`, `mu_err` = `mu_stderr`,
//! `phi_err` = `phi_stderr` (block standard errors, 10 blocks), `h_mm` = the measured gap,
//! `sample` = `dem-<set>`.

use std::path::Path;

use serde_json::Value;
use sweep_physics::defaults::{ETA_PA_S, RHO_GRAIN};

use crate::error::{DiagnoseError, Result};
use crate::models::COHESION_D_REF;
use crate::recordings::RheoPoint;

/// The material a set of DEM runs stands for (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemMapping {
    /// Coating viscosity η (Pa s); the diagnosis uses the same value.
    pub eta: f64,
    /// Grain density ρ_g (kg m⁻³), the DEM's and the diagnosis's.
    pub rho_g: f64,
    /// 𝓛*∞ of eq. (7) for the coated (`friction = coated`) lines.
    pub l_star_inf: f64,
    /// B of eq. (4) (m).
    pub b_scale: f64,
    /// F_c∞ (N) of the cohesive lines: F_c = F_c∞ (d/1 mm)(1 − e^{−b/B}).
    pub fc_inf: f64,
    /// Relative tolerance of the check of the dimensionless state against the labels (the script
    /// writes ~6–11 significant digits).
    pub rel_tol: f64,
}

impl Default for DemMapping {
    /// The material of `scripts/diagnose/dem-recordings.sh`: 𝓛*∞ = 1.5·10⁻⁶ (P/P* = 10⁻³ at
    /// P = 1000 Pa, b = 100 nm, d = 1 mm), B = 100 nm, F_c∞ = 2 mN.
    fn default() -> Self {
        DemMapping {
            eta: ETA_PA_S,
            rho_g: RHO_GRAIN,
            l_star_inf: 1.5e-6,
            b_scale: 100e-9,
            fc_inf: 2e-3,
            rel_tol: 1e-4,
        }
    }
}

impl DemMapping {
    /// (P/P*, b̃) of a coated recording at (P, b, d), eqs. (4) and (10).
    pub fn coated_state(&self, p: f64, b: f64, d: f64) -> Result<(f64, f64)> {
        let ps = sweep_physics::p_star(self.eta, b, self.rho_g, d, self.l_star_inf)?;
        Ok((p / ps, b / self.b_scale))
    }

    /// Cohesion number C = F_c/(P d²) with F_c = F_c∞ (d/1 mm)(1 − e^{−b/B}).
    pub fn cohesion_number(&self, p: f64, b: f64, d: f64) -> f64 {
        let fc = self.fc_inf * (d / COHESION_D_REF) * (1.0 - (-b / self.b_scale).exp());
        fc / (p * d * d)
    }
}

/// A line that was not converted, and why (nothing is dropped silently).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DemSkipped {
    pub file: String,
    /// 1-based line number.
    pub line: usize,
    pub key: String,
    pub reason: String,
}

/// The converted points and what was left out.
#[derive(Clone, Debug)]
pub struct DemConversion {
    pub points: Vec<RheoPoint>,
    /// Failed DEM runs (lines with `error`).
    pub skipped: Vec<DemSkipped>,
    /// Keys of the points whose run did not pass the steady-state test within its strain
    /// budget (kept, with their block errors).
    pub unsteady: Vec<String>,
}

fn bad(path: &Path, line: usize, field: &str, value: &str, reason: &str) -> DiagnoseError {
    DiagnoseError::BadCell {
        path: path.to_path_buf(),
        row: line,
        column: field.into(),
        value: value.into(),
        reason: reason.into(),
    }
}

fn num(path: &Path, line: usize, v: &Value, field: &str, positive: bool) -> Result<f64> {
    let mut cur = v;
    for part in field.split('.') {
        cur = cur
            .get(part)
            .ok_or_else(|| bad(path, line, field, "", "missing field"))?;
    }
    let x = cur
        .as_f64()
        .ok_or_else(|| bad(path, line, field, &cur.to_string(), "not a number"))?;
    if !x.is_finite() || x < 0.0 || (positive && x == 0.0) {
        let want = if positive {
            "must be > 0"
        } else {
            "must be >= 0"
        };
        return Err(bad(path, line, field, &cur.to_string(), want));
    }
    Ok(x)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs())
}

/// Converts the JSON lines `text` (read from `path`, named in errors) into flow-curve points,
/// checking each line's dimensionless DEM state against its labels through `map`.
pub fn convert_dem_lines(path: &Path, text: &str, map: &DemMapping) -> Result<DemConversion> {
    let mut out = DemConversion {
        points: Vec::new(),
        skipped: Vec::new(),
        unsteady: Vec::new(),
    };
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let v: Value = serde_json::from_str(raw)
            .map_err(|e| bad(path, line, "(line)", "", &format!("not JSON: {e}")))?;
        let key = v
            .get("key")
            .and_then(Value::as_str)
            .ok_or_else(|| bad(path, line, "key", "", "missing or not a string"))?
            .to_string();
        if let Some(e) = v.get("error") {
            out.skipped.push(DemSkipped {
                file: path.display().to_string(),
                line,
                key,
                reason: format!("DEM run failed: {}", e.as_str().unwrap_or(&e.to_string())),
            });
            continue;
        }
        let set = v
            .get("set")
            .and_then(Value::as_str)
            .ok_or_else(|| bad(path, line, "set", "", "missing or not a string"))?;
        let p = num(path, line, &v, "P_Pa", true)?;
        let b = num(path, line, &v, "b_nm", false)? * 1e-9;
        let d = num(path, line, &v, "d_mm", true)? * 1e-3;
        let pull_off = match v.get("pull_off_n") {
            None | Some(Value::Null) => None,
            Some(_) => Some(num(path, line, &v, "pull_off_n", true)?),
        };
        let dem = v
            .get("dem")
            .ok_or_else(|| bad(path, line, "dem", "", "missing"))?;
        let friction = dem
            .get("friction")
            .and_then(Value::as_str)
            .ok_or_else(|| bad(path, line, "dem.friction", "", "missing or not a string"))?;
        let p_dem = num(path, line, &v, "dem.pressure_pa", true)?;
        // The DEM's own diameter is not in its JSON line; the runs use the default 1 mm.
        let d_dem = 1e-3;
        // The dimensionless state the labels claim must be the one simulated.
        if friction == "coated" {
            if b <= 0.0 {
                return Err(bad(path, line, "b_nm", "0", "a coated run needs b > 0"));
            }
            let (pp, bt) = map.coated_state(p, b, d)?;
            let pp_dem = num(path, line, &v, "dem.p_over_pstar", true)?;
            let bt_dem = num(path, line, &v, "dem.b_tilde", true)?;
            if !close(pp, pp_dem, map.rel_tol) || !close(bt, bt_dem, map.rel_tol) {
                return Err(bad(
                    path,
                    line,
                    "dem.p_over_pstar",
                    &format!("{pp_dem}, b_tilde {bt_dem}"),
                    &format!("the labels (P, b, d) map to P/P* = {pp:.6e}, b_tilde = {bt:.6}"),
                ));
            }
        } else if !friction.starts_with("constant:") {
            return Err(bad(
                path,
                line,
                "dem.friction",
                friction,
                "unknown friction",
            ));
        } else if friction != "constant:0.5" {
            // Constant friction stands for the coated law's dry limit (P >> P*: mu_p = mu_dry).
            return Err(bad(
                path,
                line,
                "dem.friction",
                friction,
                "a constant-friction run stands for the dry limit: must be constant:0.5 (mu_dry)",
            ));
        }
        let c_label = if b > 0.0 && pull_off.is_some() {
            map.cohesion_number(p, b, d)
        } else {
            0.0
        };
        let c_dem = pull_off.map_or(0.0, |f| f / (p_dem * d_dem * d_dem));
        if (c_label == 0.0) != (c_dem == 0.0)
            || (c_dem > 0.0 && !close(c_label, c_dem, map.rel_tol))
        {
            return Err(bad(
                path,
                line,
                "pull_off_n",
                &format!("{pull_off:?}"),
                &format!("the labels map to C = {c_label:.6}, the run has C = {c_dem:.6}"),
            ));
        }
        if dem.get("steady").and_then(Value::as_bool) == Some(false) {
            out.unsteady.push(key.clone());
        }
        out.points.push(RheoPoint {
            p,
            i: num(path, line, &v, "dem.i_measured", true)?,
            mu: num(path, line, &v, "dem.mu", true)?,
            phi: num(path, line, &v, "dem.phi", true)?,
            b,
            d,
            mu_err: num(path, line, &v, "dem.mu_stderr", true)?,
            phi_err: num(path, line, &v, "dem.phi_stderr", true)?,
            h: Some(num(path, line, &v, "dem.gap_m", true)?),
            sample: Some(format!("dem-{set}")),
            row: line,
        });
    }
    Ok(out)
}

/// Reads and converts JSON-lines files (in order; their points concatenated).
pub fn read_dem_runs(paths: &[&Path], map: &DemMapping) -> Result<DemConversion> {
    let mut all = DemConversion {
        points: Vec::new(),
        skipped: Vec::new(),
        unsteady: Vec::new(),
    };
    for path in paths {
        let text = std::fs::read_to_string(path).map_err(crate::error::io_err(path))?;
        let c = convert_dem_lines(path, &text, map)?;
        all.points.extend(c.points);
        all.skipped.extend(c.skipped);
        all.unsteady.extend(c.unsteady);
    }
    if all.points.is_empty() {
        return Err(DiagnoseError::Insufficient(
            "no converted DEM points in the given files".into(),
        ));
    }
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(key: &str, set: &str, p: f64, b_nm: f64, pull: Option<f64>, dem: &str) -> String {
        let pull = pull.map_or("null".to_string(), |f| format!("{f:e}"));
        format!(
            r#"{{"key":"{key}","set":"{set}","P_Pa":{p},"b_nm":{b_nm},"d_mm":1,"pull_off_n":{pull},"cmd":"x","dem":{dem}}}"#
        )
    }

    fn dem(friction: &str, pp: f64, bt: f64, steady: bool) -> String {
        format!(
            r#"{{"friction":"{friction}","p_over_pstar":{pp:e},"b_tilde":{bt},"pressure_pa":1000.0,"inertial_number":0.1,"i_measured":0.117,"mu":0.41,"mu_stderr":0.006,"phi":0.571,"phi_stderr":0.0009,"gap_m":0.0071,"steady":{steady}}}"#
        )
    }

    #[test]
    fn mapping_matches_the_script_numbers() {
        let m = DemMapping::default();
        // The script's coated states: P/P* = 1e-3 at (1000 Pa, 100 nm); 36x range over (P, b).
        let (pp, bt) = m.coated_state(1000.0, 100e-9, 1e-3).unwrap();
        assert!(
            (pp - 1e-3).abs() < 1e-12 && (bt - 1.0).abs() < 1e-12,
            "{pp} {bt}"
        );
        let (pp, bt) = m.coated_state(4000.0, 300e-9, 1e-3).unwrap();
        assert!((pp - 4.0 / 9.0 * 1e-3).abs() < 1e-12 && (bt - 3.0).abs() < 1e-12);
        // Cohesion: F_c = 2 mN (1 - e^{-0.7}) = 1.00683 mN at b = 70 nm; C at 4000 Pa = F_c/4 mN.
        let c = m.cohesion_number(4000.0, 70e-9, 1e-3);
        assert!((c - 0.251_707).abs() < 1e-6, "{c}");
    }

    #[test]
    fn converts_checks_and_lists_what_it_skips() {
        let p = Path::new("runs.jsonl");
        let m = DemMapping::default();
        let text = [
            line("u", "uncoated", 4000.0, 0.0, None, &dem("constant:0.5", 1e-3, 5.0, true)),
            line("c", "contact", 4000.0, 300.0, None, &dem("coated", 4.4444444444e-4, 3.0, false)),
            line("h", "cohesion", 4000.0, 70.0, Some(2.51707e-4), &dem("constant:0.5", 1e-3, 5.0, true)),
            r#"{"key":"f","set":"contact","P_Pa":1000,"b_nm":100,"d_mm":1,"pull_off_n":null,"cmd":"x","error":"shear: runaway overlap"}"#.to_string(),
        ]
        .join("\n");
        let c = convert_dem_lines(p, &text, &m).unwrap();
        assert_eq!(c.points.len(), 3);
        assert_eq!(c.unsteady, vec!["c".to_string()]);
        assert_eq!(c.skipped.len(), 1);
        assert_eq!((c.skipped[0].line, c.skipped[0].key.as_str()), (4, "f"));
        let q = &c.points[1];
        assert_eq!((q.p, q.i, q.mu, q.phi), (4000.0, 0.117, 0.41, 0.571));
        assert!((q.b - 300e-9).abs() < 1e-18 && (q.d - 1e-3).abs() < 1e-15);
        assert_eq!((q.mu_err, q.phi_err, q.h), (0.006, 0.0009, Some(0.0071)));
        assert_eq!(q.sample.as_deref(), Some("dem-contact"));

        // A coated run whose state does not match its labels is refused, naming line and field.
        let wrong = line(
            "c",
            "contact",
            1000.0,
            300.0,
            None,
            &dem("coated", 1e-3, 3.0, true),
        );
        let e = convert_dem_lines(p, &wrong, &m).unwrap_err().to_string();
        assert!(e.contains("row 1") && e.contains("dem.p_over_pstar"), "{e}");
        // A cohesive run whose pull-off force is not C P_dem d^2 of its labels is refused.
        let wrong = line(
            "h",
            "cohesion",
            1000.0,
            70.0,
            Some(2.51707e-4),
            &dem("constant:0.5", 1e-3, 5.0, true),
        );
        let e = convert_dem_lines(p, &wrong, &m).unwrap_err().to_string();
        assert!(e.contains("pull_off_n") && e.contains("C = 1.0068"), "{e}");
        // A missing measurement names the field.
        let broken = text
            .lines()
            .next()
            .unwrap()
            .replace("\"mu_stderr\":0.006,", "");
        let e = convert_dem_lines(p, &broken, &m).unwrap_err().to_string();
        assert!(e.contains("dem.mu_stderr") && e.contains("missing"), "{e}");
    }
}
