//! End-to-end tests of `sweep atlas` on part files written from the documented schema.

use std::fs;
use std::path::{Path, PathBuf};

use arrow::array::{Array, BooleanArray, Float64Array, Int64Array, StringArray};
use sweep_atlas::fixture::{self, PartRow};
use sweep_atlas::{build, read_atlas, AtlasError, AtlasOptions, ATLAS_FILE};
use sweep_physics::{Closure, FrictionLaw, MeanField};

fn meanfield(delta_l: f64) -> MeanField {
    MeanField::new(
        FrictionLaw::new(0.5, 0.05, delta_l).unwrap(),
        Closure::paper_default(),
    )
}

fn log_i(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 10f64.powf(-3.0 + 3.0 * k as f64 / (n - 1) as f64))
        .collect()
}

/// A mean-field curve computed with sweep-physics, as the orchestration would store it.
fn mf_rows(sweep: &str, p: f64, b: f64, dl: f64, n: usize) -> Vec<PartRow> {
    let m = meanfield(dl);
    log_i(n)
        .into_iter()
        .map(|i| {
            let fp = m.eval(i, p, b).unwrap();
            let mut r = PartRow::ok(sweep, "meanfield", p, b, dl, i, fp.mu, fp.phi);
            r.mu_p_eff = Some(fp.mu_p_eff);
            r.delta_l = dl;
            r.point_id = r.content_id();
            r
        })
        .collect()
}

fn opts(dir: &Path, out: Option<PathBuf>) -> AtlasOptions {
    AtlasOptions {
        results_dir: dir.to_path_buf(),
        out_dir: out,
        figures: false,
        incremental: true,
    }
}

/// Two sweeps sharing a results directory: the pressure family at b̃ = 5 and a coating family at
/// P/P* = 1e-5; the curve (1e-5, 5, 0.9) is in both (duplicate point ids).
fn populate(dir: &Path) {
    let mut pressure = Vec::new();
    for p in [1e-7, 1e-5, 1e-3] {
        pressure.extend(mf_rows("fig5-pressure", p, 5.0, 0.9, 13));
    }
    fixture::write_part(
        &dir.join("fig5-pressure/part-00000.parquet"),
        &pressure[..20],
        &fixture::meta("fig5-pressure"),
    )
    .unwrap();
    fixture::write_part(
        &dir.join("fig5-pressure/part-00001.parquet"),
        &pressure[20..],
        &fixture::meta("fig5-pressure"),
    )
    .unwrap();
    let mut coating = Vec::new();
    for b in [1.0, 5.0] {
        coating.extend(mf_rows("fig5-coating", 1e-5, b, 0.9, 13));
    }
    // A failed attempt of a point that also has a result elsewhere must lose to the result.
    let mut failed = coating[13].clone();
    failed.status = "failed".into();
    failed.mu = None;
    failed.phi = None;
    failed.mu_p_eff = None;
    failed.error = Some("worker lost".into());
    coating.push(failed);
    fixture::write_part(
        &dir.join("fig5-thickness/part-00000.parquet"),
        &coating,
        &fixture::meta("fig5-coating"),
    )
    .unwrap();
    // Things discovery must ignore.
    fs::write(dir.join("README.txt"), "not a part file").unwrap();
    fs::create_dir_all(dir.join(".staging")).unwrap();
    fs::write(dir.join(".staging/tmp-1.parquet"), b"half a file").unwrap();
    fs::create_dir_all(dir.join("_tmp")).unwrap();
    fs::write(dir.join("_tmp/x.parquet"), b"junk").unwrap();
}

fn f64col<'a>(b: &'a arrow::array::RecordBatch, name: &str) -> &'a Float64Array {
    b.column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref()
        .unwrap()
}
fn strcol<'a>(b: &'a arrow::array::RecordBatch, name: &str) -> &'a StringArray {
    b.column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref()
        .unwrap()
}

#[test]
fn assembles_dedups_sorts_and_matches_physics() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    populate(dir);
    let rep = build(&opts(dir, None)).unwrap();
    assert_eq!(
        rep.files, 3,
        "the README, the staging and _tmp files are not part files"
    );
    // 3 × 13 pressure rows + 2 × 13 coating rows + 1 failed; (1e-5, 5) is in both sweeps.
    assert_eq!(rep.rows_in, 39 + 26 + 1);
    assert_eq!(rep.duplicates, 13 + 1);
    assert_eq!(rep.rows, 52);
    assert_eq!(rep.curves, 4);
    assert_eq!(rep.out_dir, dir.join("atlas"));

    let (b, kv) = read_atlas(&dir.join("atlas").join(ATLAS_FILE)).unwrap();
    assert_eq!(
        kv.get("sweep.schema_version").map(String::as_str),
        Some("1")
    );
    let grids: serde_json::Value = serde_json::from_str(&kv["sweep.grids"]).unwrap();
    assert_eq!(grids.as_array().unwrap().len(), 2);
    assert_eq!(b.num_rows(), 52);
    // Sorted by (model, P, b, dL, I).
    let (p, bt, i) = (
        f64col(&b, "P_over_Pstar"),
        f64col(&b, "b_tilde"),
        f64col(&b, "I"),
    );
    for r in 1..b.num_rows() {
        let prev = (p.value(r - 1), bt.value(r - 1), i.value(r - 1));
        let cur = (p.value(r), bt.value(r), i.value(r));
        assert!(prev < cur, "row {r} out of order: {prev:?} then {cur:?}");
    }
    // The failed duplicate lost: every row is ok.
    assert!(strcol(&b, "status").iter().all(|s| s == Some("ok")));
    // μ at a known point equals what sweep-physics gives.
    let m = meanfield(0.9);
    let mu = f64col(&b, "mu");
    for r in 0..b.num_rows() {
        let fp = m.eval(i.value(r), p.value(r), bt.value(r)).unwrap();
        assert!((mu.value(r) - fp.mu).abs() <= 1e-12, "row {r}");
    }
    // Derived columns agree with a direct analysis of each curve.
    let curve = strcol(&b, "curve_id");
    let npts: &Int64Array = b
        .column_by_name("curve_points")
        .unwrap()
        .as_any()
        .downcast_ref()
        .unwrap();
    assert!(npts.values().iter().all(|&n| n == 13));
    let distinct: std::collections::BTreeSet<&str> = curve.iter().flatten().collect();
    assert_eq!(distinct.len(), 4);
    let qs_i = f64col(&b, "I_quasistatic");
    let qs_mu = f64col(&b, "mu_quasistatic");
    let mono: &BooleanArray = b
        .column_by_name("mu_monotone")
        .unwrap()
        .as_any()
        .downcast_ref()
        .unwrap();
    let wmin = f64col(&b, "weakening_I_min");
    for r in 0..b.num_rows() {
        assert_eq!(qs_i.value(r), 1e-3);
        let fp = m.eval(1e-3, p.value(r), bt.value(r)).unwrap();
        assert!((qs_mu.value(r) - fp.mu).abs() <= 1e-12);
        // Sampled slopes recomputed here.
        let s = m.eval(1e-3, p.value(r), bt.value(r)).unwrap();
        let _ = s;
        let curve_mu: Vec<f64> = log_i(13)
            .iter()
            .map(|&ii| m.eval(ii, p.value(r), bt.value(r)).unwrap().mu)
            .collect();
        let dec = curve_mu.windows(2).any(|w| w[1] - w[0] < -1e-12);
        let inc = curve_mu.windows(2).any(|w| w[1] - w[0] > 1e-12);
        assert_eq!(mono.value(r), !(dec && inc), "row {r}");
        assert_eq!(wmin.is_valid(r), dec, "row {r}");
    }
    // At P/P* = 1e-5, b̃ = 5, ΔL = 0.9 the mean-field μ(I) is non-monotone (Fig. 5a).
    let row = (0..b.num_rows())
        .find(|&r| p.value(r) == 1e-5 && bt.value(r) == 5.0)
        .unwrap();
    assert!(!mono.value(row), "the paper's velocity-weakening branch");
}

#[test]
fn byte_identical_rebuilds() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("results");
    populate(&dir);
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    build(&opts(&dir, Some(a.clone()))).unwrap();
    let mut o = opts(&dir, Some(b.clone()));
    o.incremental = false;
    build(&o).unwrap();
    let ba = fs::read(a.join(ATLAS_FILE)).unwrap();
    assert_eq!(ba, fs::read(b.join(ATLAS_FILE)).unwrap());
    assert_eq!(
        fs::read(a.join("manifest.json")).unwrap(),
        fs::read(b.join("manifest.json")).unwrap()
    );
    // Rebuilding in place (all files reused) changes nothing.
    let rep = build(&opts(&dir, Some(a.clone()))).unwrap();
    assert_eq!(
        (rep.files_read, rep.files_reused),
        (1, 2),
        "the file with a lost duplicate is re-read ({:?})",
        rep.full_rebuild_reason
    );
    assert_eq!(ba, fs::read(a.join(ATLAS_FILE)).unwrap());
    // No staging directory left behind.
    let leftovers: Vec<_> = fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains("staging"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn incremental_equals_full() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("results");
    populate(&dir);
    let inc = tmp.path().join("inc");
    build(&opts(&dir, Some(inc.clone()))).unwrap();
    // Add a sweep, replace a part file with different content, remove another.
    fixture::write_part(
        &dir.join("fig5-width/part-00000.parquet"),
        &mf_rows("fig5-width", 1e-5, 5.0, 0.3, 9),
        &fixture::meta("fig5-width"),
    )
    .unwrap();
    fixture::write_part(
        &dir.join("fig5-width/part-00001.parquet"),
        &mf_rows("fig5-width", 1e-5, 5.0, 1.5, 9),
        &fixture::meta("fig5-width"),
    )
    .unwrap();
    let replaced = mf_rows("fig5-pressure", 1e-6, 5.0, 0.9, 13);
    fixture::write_part(
        &dir.join("fig5-pressure/part-00001.parquet"),
        &replaced,
        &fixture::meta("fig5-pressure"),
    )
    .unwrap();
    fs::remove_file(dir.join("fig5-thickness/part-00000.parquet")).unwrap();
    let rep = build(&opts(&dir, Some(inc.clone()))).unwrap();
    assert_eq!(rep.files, 4);
    assert_eq!(
        rep.files_reused, 1,
        "only fig5-pressure/part-00000 is unchanged"
    );
    assert_eq!(rep.files_read, 3);
    let full = tmp.path().join("full");
    let mut o = opts(&dir, Some(full.clone()));
    o.incremental = false;
    let rep_full = build(&o).unwrap();
    assert_eq!(rep_full.files_read, 4);
    assert_eq!(rep.rows, rep_full.rows);
    assert_eq!(
        fs::read(inc.join(ATLAS_FILE)).unwrap(),
        fs::read(full.join(ATLAS_FILE)).unwrap()
    );
    assert_eq!(
        fs::read(inc.join("manifest.json")).unwrap(),
        fs::read(full.join("manifest.json")).unwrap()
    );
    // 20 (part-00000) + 13 (replaced) + 18 (width) rows.
    assert_eq!(rep.rows, 20 + 13 + 18);
}

#[test]
fn a_tampered_previous_atlas_forces_a_full_rebuild() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("results");
    populate(&dir);
    let out = tmp.path().join("atlas");
    build(&opts(&dir, Some(out.clone()))).unwrap();
    let good = fs::read(out.join(ATLAS_FILE)).unwrap();
    fs::write(out.join(ATLAS_FILE), b"garbage").unwrap();
    let rep = build(&opts(&dir, Some(out.clone()))).unwrap();
    assert_eq!(rep.files_reused, 0);
    assert!(rep.full_rebuild_reason.unwrap().contains("does not match"));
    assert_eq!(fs::read(out.join(ATLAS_FILE)).unwrap(), good);
}

/// Run a build that must fail; check the error names `file` and the old atlas is intact.
fn assert_refused(dir: &Path, out: &Path, file: &Path, check: impl Fn(&AtlasError) -> bool) {
    let before = fs::read(out.join(ATLAS_FILE)).unwrap();
    let before_manifest = fs::read(out.join("manifest.json")).unwrap();
    let err = build(&opts(dir, Some(out.to_path_buf()))).unwrap_err();
    let msg = err.to_string();
    assert!(check(&err), "unexpected error: {err:?}");
    assert!(
        msg.contains(&file.display().to_string()),
        "error must name {}: {msg}",
        file.display()
    );
    assert_eq!(
        fs::read(out.join(ATLAS_FILE)).unwrap(),
        before,
        "atlas left intact"
    );
    assert_eq!(
        fs::read(out.join("manifest.json")).unwrap(),
        before_manifest
    );
    let parent = out.parent().unwrap();
    assert!(
        fs::read_dir(parent)
            .unwrap()
            .flatten()
            .all(|e| !e.file_name().to_string_lossy().contains("staging")),
        "no staging left"
    );
}

fn fresh_atlas() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("results");
    populate(&dir);
    let out = tmp.path().join("atlas");
    build(&opts(&dir, Some(out.clone()))).unwrap();
    (tmp, dir, out)
}

#[test]
fn corrupt_part_file_is_refused() {
    let (_t, dir, out) = fresh_atlas();
    let bad = dir.join("fig5-width/part-00000.parquet");
    fs::create_dir_all(bad.parent().unwrap()).unwrap();
    fs::write(&bad, b"PAR1 this is not a parquet file at all PAR1").unwrap();
    assert_refused(&dir, &out, &bad, |e| {
        matches!(e, AtlasError::Parquet { .. })
    });
}

#[test]
fn truncated_part_file_is_refused() {
    let (_t, dir, out) = fresh_atlas();
    let rows = mf_rows("fig5-width", 1e-5, 5.0, 0.3, 9);
    let bytes = fixture::encode(&rows, &fixture::meta("fig5-width"), None).unwrap();
    for cut in [bytes.len() / 2, bytes.len() - 3, 7] {
        let bad = dir.join("fig5-width/part-00000.parquet");
        fs::create_dir_all(bad.parent().unwrap()).unwrap();
        fs::write(&bad, &bytes[..cut]).unwrap();
        assert_refused(&dir, &out, &bad, |e| {
            matches!(e, AtlasError::Parquet { .. })
        });
    }
    // A byte flipped inside the footer of a changed file (same size, new mtime).
    let victim = dir.join("fig5-thickness/part-00000.parquet");
    let mut b = fs::read(&victim).unwrap();
    let n = b.len();
    b[n - 20] ^= 0xff;
    b[n - 30] ^= 0xff;
    std::thread::sleep(std::time::Duration::from_millis(20));
    fs::write(&victim, &b).unwrap();
    let err = build(&opts(&dir, Some(out.clone())));
    // Flipped bytes may still decode; if they do not, the error must name the file.
    if let Err(e) = err {
        assert!(e.to_string().contains(&victim.display().to_string()), "{e}");
    }
}

#[test]
fn other_schema_version_is_refused() {
    let (_t, dir, out) = fresh_atlas();
    let bad = dir.join("v2/part-00000.parquet");
    fs::create_dir_all(bad.parent().unwrap()).unwrap();
    let rows = mf_rows("v2", 1e-5, 5.0, 0.3, 5);
    fs::write(
        &bad,
        fixture::encode(&rows, &fixture::meta("v2"), Some("2")).unwrap(),
    )
    .unwrap();
    assert_refused(
        &dir,
        &out,
        &bad,
        |e| matches!(e, AtlasError::UnsupportedSchemaVersion { found, .. } if found == "2"),
    );
}

#[test]
fn schema_violations_are_refused_with_the_column() {
    let (_t, dir, out) = fresh_atlas();
    let bad = dir.join("bad/part-00000.parquet");
    fs::create_dir_all(bad.parent().unwrap()).unwrap();
    let mut rows = mf_rows("bad", 1e-5, 5.0, 0.3, 5);
    rows[3].model = "lammps".into();
    fixture::write_part(&bad, &rows, &fixture::meta("bad")).unwrap();
    assert_refused(&dir, &out, &bad, |e| {
        matches!(
            e,
            AtlasError::BadValue {
                row: 3,
                column: "model",
                ..
            }
        )
    });
    let mut rows = mf_rows("bad", 1e-5, 5.0, 0.3, 5);
    rows[1].point_id = "XYZ".into();
    fixture::write_part(&bad, &rows, &fixture::meta("bad")).unwrap();
    assert_refused(&dir, &out, &bad, |e| {
        matches!(
            e,
            AtlasError::BadValue {
                row: 1,
                column: "point_id",
                ..
            }
        )
    });
    let mut rows = mf_rows("bad", 1e-5, 5.0, 0.3, 5);
    rows[2].i = f64::NAN;
    fixture::write_part(&bad, &rows, &fixture::meta("bad")).unwrap();
    assert_refused(&dir, &out, &bad, |e| {
        matches!(
            e,
            AtlasError::BadValue {
                row: 2,
                column: "I",
                ..
            }
        )
    });
    // A file without the sweep metadata (e.g. written by hand with pyarrow).
    let b = fixture::batch(&mf_rows("bad", 1e-5, 5.0, 0.3, 5)).unwrap();
    let mut buf = Vec::new();
    let mut w = parquet::arrow::ArrowWriter::try_new(&mut buf, b.schema(), None).unwrap();
    w.write(&b).unwrap();
    w.close().unwrap();
    fs::write(&bad, &buf).unwrap();
    assert_refused(&dir, &out, &bad, |e| {
        matches!(e, AtlasError::MissingSchemaVersion { .. })
    });
    // A column of the wrong type / a missing column.
    let schema = std::sync::Arc::new(arrow::datatypes::Schema::new(vec![
        arrow::datatypes::Field::new("point_id", arrow::datatypes::DataType::Int64, false),
    ]));
    let b = arrow::array::RecordBatch::try_new(
        schema.clone(),
        vec![std::sync::Arc::new(Int64Array::from(vec![1i64]))],
    )
    .unwrap();
    let props = parquet::file::properties::WriterProperties::builder()
        .set_key_value_metadata(Some(vec![parquet::file::metadata::KeyValue::new(
            "sweep.schema_version".into(),
            "1".to_string(),
        )]))
        .build();
    let mut buf = Vec::new();
    let mut w = parquet::arrow::ArrowWriter::try_new(&mut buf, schema, Some(props)).unwrap();
    w.write(&b).unwrap();
    w.close().unwrap();
    fs::write(&bad, &buf).unwrap();
    assert_refused(&dir, &out, &bad, |e| {
        matches!(
            e,
            AtlasError::ColumnType {
                column: "point_id",
                ..
            }
        )
    });
}

#[test]
fn empty_or_missing_directory_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    fs::create_dir_all(empty.join("sub")).unwrap();
    fs::write(empty.join("sub/notes.txt"), "x").unwrap();
    let err = build(&opts(&empty, None)).unwrap_err();
    assert!(matches!(err, AtlasError::NoPartFiles { .. }), "{err:?}");
    assert!(err.to_string().contains(&empty.display().to_string()));
    assert!(!empty.join("atlas").exists(), "nothing written");
    let missing = tmp.path().join("missing");
    let err = build(&opts(&missing, None)).unwrap_err();
    assert!(matches!(err, AtlasError::NotADirectory { .. }), "{err:?}");
    assert!(err.to_string().contains(&missing.display().to_string()));
}

#[test]
fn atlas_under_the_results_dir_is_not_read_back() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    populate(dir);
    build(&opts(dir, None)).unwrap();
    // A second atlas elsewhere under DIR is not an input either.
    build(&opts(dir, Some(dir.join("other-atlas")))).unwrap();
    let rep = build(&opts(dir, None)).unwrap();
    assert_eq!(rep.files, 3);
    let rep = build(&opts(dir, Some(dir.join("other-atlas")))).unwrap();
    assert_eq!(rep.files, 3);
    assert_eq!(
        fs::read(dir.join("atlas").join(ATLAS_FILE)).unwrap(),
        fs::read(dir.join("other-atlas").join(ATLAS_FILE)).unwrap()
    );
}

#[test]
fn figures_and_index_are_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("results");
    // Small curves keep the debug-build drawing fast.
    let mut rows = Vec::new();
    for p in [1e-7, 1e-5] {
        rows.extend(mf_rows("fig5-pressure", p, 5.0, 0.9, 7));
    }
    fixture::write_part(
        &dir.join("p.parquet"),
        &rows,
        &fixture::meta("fig5-pressure"),
    )
    .unwrap();
    // DEM points with error bars.
    let mut dem = Vec::new();
    for (k, i) in [0.01, 0.03, 0.1].into_iter().enumerate() {
        for b in [1.0, 3.5] {
            let mut r = PartRow::ok(
                "fig6-coating",
                "dem",
                1e-5,
                b,
                0.9,
                i,
                0.3 + 0.02 * k as f64,
                0.6,
            );
            r.mu_stderr = Some(0.01);
            r.phi_stderr = Some(0.002);
            r.steady = Some(true);
            r.point_id = r.content_id();
            dem.push(r);
        }
    }
    fixture::write_part(&dir.join("d.parquet"), &dem, &fixture::meta("fig6-coating")).unwrap();
    let mut o = opts(&dir, None);
    o.figures = true;
    let rep = build(&o).unwrap();
    let fig = dir.join("atlas/figures");
    let pngs: Vec<_> = rep.figures.iter().filter(|f| f.ends_with(".png")).collect();
    assert_eq!(pngs.len(), 2, "{:?}", rep.figures);
    for f in &rep.figures {
        let p = dir.join("atlas").join(f);
        assert!(fs::metadata(&p).unwrap().len() > 1000, "{f}");
    }
    assert!(fig.join("meanfield_vary-P_b5_dL0.9.png").exists());
    assert!(fig.join("dem_vary-b_P1e-5_dL0.9.svg").exists());
    let png = fs::read(fig.join("meanfield_vary-P_b5_dL0.9.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let html = fs::read_to_string(dir.join("atlas/index.html")).unwrap();
    assert!(html.contains("figures/meanfield_vary-P_b5_dL0.9.png"));
    assert!(html.contains("fig6-coating"));
    let svg = fs::read_to_string(fig.join("dem_vary-b_P1e-5_dL0.9.svg")).unwrap();
    assert!(
        svg.contains("b/B = 3.5"),
        "legend names the parameter values"
    );
}
