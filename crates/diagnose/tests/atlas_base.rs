//! `sweep diagnose --model ATLAS_DIR`: the base model read from an atlas built in the test from a
//! mean-field grid (through the atlas's own writer and builder), diagnosed against recordings
//! from the synthetic truth (`truth.rs`, which shares no code with the candidates). The truth's
//! closure is put into the atlas's mean-field, so the atlas holds the truth's base physics and
//! only the 2 calibration parameters (𝓛*∞, B) are left free.

mod common;
use common::truth_closure;
use std::path::{Path, PathBuf};

use sweep_atlas::fixture::{meta, write_part, PartRow};
use sweep_atlas::{build, AtlasOptions};
use sweep_diagnose::atlas_base::AtlasTable;
use sweep_diagnose::recordings::RheoPoint;
use sweep_diagnose::rheo::diagnose_rheology_atlas;
use sweep_diagnose::truth::{synth_rheology, Campaign, Hidden, TruthMaterial};
use sweep_physics::{FrictionLaw, MeanField};

fn truth_meanfield(m: &TruthMaterial) -> MeanField {
    let closure = truth_closure(m);
    MeanField::new(FrictionLaw::model(m.delta_l).unwrap(), closure)
}

/// Mean-field rows on P/P* = 10^-7..1 (4 per decade), b̃ = 0..4 (step 0.25), ΔL = 0.9,
/// I = 10^-3.5..10^0.25 (4 per decade); `drop` leaves one node out.
fn rows(drop: bool) -> Vec<PartRow> {
    let mf = truth_meanfield(&TruthMaterial::default());
    let mut out = Vec::new();
    for kp in 0..=28 {
        let pp = 10f64.powf(-7.0 + kp as f64 / 4.0);
        for kb in 0..=16 {
            let bt = kb as f64 * 0.25;
            for ki in 0..=15 {
                let i = 10f64.powf(-3.5 + ki as f64 / 4.0);
                if drop && (kp, kb, ki) == (3, 4, 5) {
                    continue;
                }
                let f = mf.eval(i, pp, bt).unwrap();
                out.push(PartRow::ok("t", "meanfield", pp, bt, 0.9, i, f.mu, f.phi));
            }
        }
    }
    out
}

/// A partial family at ΔL = 0.5: P/P* varied at b̃ = 0.5 only (like the paper's Fig. 5e-f).
fn rows_other_delta_l() -> Vec<PartRow> {
    let mf = truth_meanfield(&TruthMaterial {
        delta_l: 0.5,
        ..TruthMaterial::default()
    });
    let mut out = Vec::new();
    for kp in 0..=28 {
        let pp = 10f64.powf(-7.0 + kp as f64 / 4.0);
        for ki in 0..=15 {
            let i = 10f64.powf(-3.5 + ki as f64 / 4.0);
            let f = mf.eval(i, pp, 0.5).unwrap();
            out.push(PartRow::ok("t", "meanfield", pp, 0.5, 0.5, i, f.mu, f.phi));
        }
    }
    out
}

fn make_atlas(root: &Path, drop: bool) -> PathBuf {
    make_atlas_with(root, drop, false)
}

fn make_atlas_with(root: &Path, drop: bool, other_dl: bool) -> PathBuf {
    let results = root.join("results");
    write_part(&results.join("part-a.parquet"), &rows(drop), &meta("t")).unwrap();
    if other_dl {
        write_part(
            &results.join("part-b.parquet"),
            &rows_other_delta_l(),
            &meta("t"),
        )
        .unwrap();
    }
    let out = root.join("atlas");
    build(&AtlasOptions {
        results_dir: results,
        out_dir: Some(out.clone()),
        figures: false,
        incremental: false,
    })
    .unwrap();
    out
}

fn base(d: &sweep_diagnose::diagnose::Diagnosis, name: &str) -> (f64, f64) {
    let p = &d.base_parameters[name];
    (p.value, p.stderr)
}

#[test]
fn atlas_base_calibrates_two_parameters_and_identifies_cohesion() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = make_atlas(tmp.path(), false);
    let table = AtlasTable::load(&dir, None, None).unwrap();
    assert_eq!(table.model, "meanfield");
    assert_eq!(table.delta_l, 0.9);
    // The interpolation reproduces the model between nodes (mid-cell in every axis) to well
    // below the recordings' noise (sigma_mu = 0.01, sigma_phi = 0.002).
    let mf = truth_meanfield(&TruthMaterial::default());
    let (pp, bt, i) = (10f64.powf(-3.375), 1.125, 10f64.powf(-1.625));
    let (mu, phi) = table.eval(pp, bt, i);
    let f = mf.eval(i, pp, bt).unwrap();
    assert!(
        (mu - f.mu).abs() < 2e-3 && (phi - f.phi).abs() < 5e-4,
        "{mu} {} {phi} {}",
        f.mu,
        f.phi
    );

    let m = TruthMaterial::default();
    let c = Campaign::default();
    // Null: nothing found, the material recovered, chi2/dof ~ 1 with 2 free parameters.
    let pts = synth_rheology(Hidden::None, &m, &c, 3);
    let (_, d) = diagnose_rheology_atlas(pts, table.clone(), false).unwrap();
    assert_eq!(d.mechanism, "none", "{}", d.statement);
    assert_eq!(d.base_parameters.len(), 2);
    assert_eq!(d.dof_before, d.n_residuals - 2);
    assert!(d.chi2_dof_before < 1.3, "{}", d.chi2_dof_before);
    let (ls, ls_err) = base(&d, "log10_L_star_inf");
    let (lb, lb_err) = base(&d, "log10_B_nm");
    eprintln!(
        "null: chi2/dof {:.3}, log10 L* {ls:.4} ± {ls_err:.4} (true {:.4}), log10 B {lb:.4} ± {lb_err:.4} (true {:.4})",
        d.chi2_dof_before,
        m.l_star_inf.log10(),
        (m.b_scale * 1e9).log10()
    );
    assert!(
        (ls - m.l_star_inf.log10()).abs() < 4.0 * ls_err.max(0.01),
        "{ls} ± {ls_err}"
    );
    assert!(
        (lb - (m.b_scale * 1e9).log10()).abs() < 4.0 * lb_err.max(0.005),
        "{lb} ± {lb_err}"
    );
    // The mechanisms that need mu_p and the closure are listed as not applicable.
    let na: Vec<&str> = d
        .not_applicable
        .iter()
        .filter_map(|r| r.get("name").map(String::as_str))
        .collect();
    assert!(
        na.contains(&"contact_distribution") && na.contains(&"coating_heterogeneity"),
        "{na:?}"
    );

    // Hidden cohesion at 3x the documented strength: found, its interval covers the truth.
    let x = 3.0 * Hidden::documented_strength("cohesion").unwrap();
    let pts = synth_rheology(Hidden::from_name("cohesion", x).unwrap(), &m, &c, 4);
    let (_, d) = diagnose_rheology_atlas(pts, table, true).unwrap();
    assert_eq!(d.mechanism, "cohesion", "{}", d.statement);
    let p = &d.parameters["F_c_inf"];
    let ci = p["ci95"].as_array().unwrap();
    let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    eprintln!(
        "cohesion {x} mN: found {} [{lo:.4}, {hi:.4}], chi2/dof {:.3} -> {:.3}, held-out {:.3} -> {:.3}",
        p["value"], d.chi2_dof_before, d.chi2_dof_after, d.heldout_rmse_before, d.heldout_rmse_after
    );
    assert!(lo <= x && x <= hi, "{x} not in [{lo}, {hi}]");
    assert!(d.chi2_dof_after < d.chi2_dof_before);
    assert!(d.heldout_rmse_after < d.heldout_rmse_before);
}

#[test]
fn atlas_base_refuses_what_it_cannot_represent() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = make_atlas(tmp.path(), false);
    let table = AtlasTable::load(&dir, None, None).unwrap();
    let pts = synth_rheology(
        Hidden::None,
        &TruthMaterial::default(),
        &Campaign::default(),
        5,
    );
    let err = |pts: Vec<RheoPoint>| {
        diagnose_rheology_atlas(pts, table.clone(), false)
            .err()
            .expect("must be refused")
            .to_string()
    };
    // I outside the atlas's range: the row is named.
    let mut bad = pts.clone();
    bad[7].i = 3.0;
    let e = err(bad);
    assert!(
        e.contains(&format!("row {}", pts[7].row)) && e.contains("I = 3"),
        "{e}"
    );
    // P d^4/b^2 spanning more than the atlas's P/P* range (10^7): no L*_inf maps it inside.
    let mut bad = pts.clone();
    let k = bad.iter().position(|p| p.b > 0.0).unwrap();
    bad[k].d = 0.03e-3;
    let e = err(bad);
    assert!(e.contains("no L*_inf maps them all inside"), "{e}");
    // ΔL outside the atlas's levels.
    let e = AtlasTable::load(&dir, None, Some(1.2))
        .unwrap_err()
        .to_string();
    assert!(e.contains("--delta-l 1.2 is outside"), "{e}");
    // A model the atlas does not hold.
    let e = AtlasTable::load(&dir, Some("dem"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no usable row of model `dem`"), "{e}");

    // An atlas with a node missing is not a full grid: refused, naming a missing node.
    let tmp2 = tempfile::tempdir().unwrap();
    let dir2 = make_atlas(tmp2.path(), true);
    let e = AtlasTable::load(&dir2, None, None).unwrap_err().to_string();
    assert!(
        e.contains("not a full grid") && e.contains("7887 of 7888"),
        "{e}"
    );

    // Two ΔL levels, the second only a family: usable at ΔL = 0.9 (only that slice must be a
    // full grid), refused between the levels and without --delta-l.
    let tmp4 = tempfile::tempdir().unwrap();
    let dir4 = make_atlas_with(tmp4.path(), false, true);
    let t = AtlasTable::load(&dir4, None, Some(0.9)).unwrap();
    assert_eq!(t.levels[2], vec![0.9]);
    assert_eq!(
        (t.levels[0].len(), t.levels[1].len(), t.levels[3].len()),
        (29, 17, 16)
    );
    let e = AtlasTable::load(&dir4, None, None).unwrap_err().to_string();
    assert!(e.contains("choose one with --delta-l"), "{e}");
    let e = AtlasTable::load(&dir4, None, Some(0.7))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not a full grid") && e.contains("delta_L = [0.5, 0.9]"),
        "{e}"
    );

    // A Parquet "atlas" without mu/phi columns.
    let tmp3 = tempfile::tempdir().unwrap();
    write_table_without_mu(&tmp3.path().join("atlas.parquet"));
    let e = AtlasTable::load(tmp3.path(), None, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no `mu` column"), "{e}");
    // Not an atlas directory at all.
    let e = AtlasTable::load(tmp3.path().join("nope").as_path(), None, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not found"), "{e}");
}

fn write_table_without_mu(path: &Path) {
    use std::sync::Arc;

    use arrow::array::{ArrayRef, Float64Array, RecordBatch};
    use arrow::datatypes::{DataType, Field, Schema};
    let names = ["P_over_Pstar", "b_tilde", "delta_L", "I", "phi"];
    let schema = Arc::new(Schema::new(
        names
            .iter()
            .map(|n| Field::new(*n, DataType::Float64, false))
            .collect::<Vec<_>>(),
    ));
    let cols: Vec<ArrayRef> = names
        .iter()
        .map(|_| Arc::new(Float64Array::from(vec![0.5, 1.0])) as ArrayRef)
        .collect();
    let batch = RecordBatch::try_new(schema.clone(), cols).unwrap();
    let file = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(file, schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}
