//! Part files: schema, round trip, atomic publication, metadata, corrupt files, closures.

use std::path::Path;
use sweep_grid::Grid;
use sweep_models::{DemExtra, PointResult, Status};
use sweep_store::{
    list_parts, load_closure_table, read_file_meta, read_keys, read_rows, schema, staging_dir,
    write_part, PartMeta, RowBuffer, StoreError,
};

const GRID: &str = "name: s\nmodels: [meanfield, dem]\ngrid:\n  P_over_Pstar: [1e-5]\n  b_tilde: [1, 2]\n  delta_L: [0.9]\n  I: [0.01, 0.1]\n";

fn meta() -> PartMeta {
    PartMeta {
        grid_name: "s".into(),
        grid_yaml: GRID.into(),
        code_version: "test".into(),
    }
}

fn ok(mu: f64) -> PointResult {
    PointResult {
        status: Status::Ok,
        mu: Some(mu),
        phi: Some(0.6),
        mu_p_eff: Some(0.3),
        error: None,
        wall_time_s: 1e-6,
        dem: None,
    }
}

#[test]
fn schema_has_the_contract_columns_in_order() {
    let names: Vec<String> = schema().fields().iter().map(|f| f.name().clone()).collect();
    let want = "point_id sweep model P_over_Pstar b_tilde delta_L I mu_dry mu_lub_inf mu phi mu_p_eff status error wall_time_s mu_stderr phi_stderr I_measured strain steps n_particles steady pressure_Pa diameter_m contact_alpha contact_beta contact_peak";
    assert_eq!(names.join(" "), want);
    let sc = schema();
    let nullable: Vec<&str> = sc
        .fields()
        .iter()
        .filter(|f| !f.is_nullable())
        .map(|f| f.name().as_str())
        .collect();
    assert_eq!(
        nullable.join(" "),
        "point_id sweep model P_over_Pstar b_tilde delta_L I mu_dry mu_lub_inf status wall_time_s"
    );
}

#[test]
fn round_trip_with_metadata_and_atomic_publication() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("data");
    let g = Grid::parse(GRID, "s.yaml", Path::new(".")).unwrap();
    let mut buf = RowBuffer::with_capacity(8);
    let pts: Vec<_> = g.iter().collect();
    for (k, p) in pts.iter().enumerate() {
        let mut r = ok(0.1 * k as f64);
        if k == 1 {
            r = PointResult::failed("bad point", 0.5);
            r.mu = Some(9.0); // a failed row never shows numbers
        }
        if p.model == sweep_grid::Model::Dem {
            r.status = if k == 5 {
                Status::NotSteady
            } else {
                Status::Ok
            };
            r.dem = Some(DemExtra {
                mu_stderr: 0.01,
                phi_stderr: 0.002,
                i_measured: p.i * 1.1,
                strain: 4.0,
                steps: 12345,
                n_particles: 3000,
                steady: k != 5,
                pressure_pa: 1000.0,
                diameter_m: 1e-3,
                contact_fit: (k == 4).then_some((0.55, 2.65, 0.004)),
            });
        }
        buf.push(&g.point_id(p), "s", p, 0.5, 0.05, &r);
    }
    assert_eq!(buf.len(), 8);
    let path = write_part(&out, &meta(), buf).unwrap();
    assert_eq!(path.parent().unwrap(), out);
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    assert!(name.starts_with("part-") && name.ends_with(".parquet") && name.len() == 5 + 32 + 8);
    // Staging is a hidden sibling, outside the dataset, and is left empty.
    let st = staging_dir(&out);
    assert_eq!(st, root.path().join(".data.staging"));
    assert_eq!(std::fs::read_dir(&st).unwrap().count(), 0);
    assert_eq!(list_parts(&out).unwrap(), vec![path.clone()]);

    let m = read_file_meta(&path).unwrap();
    assert_eq!(
        (
            m.schema_version.as_str(),
            m.grid_name.as_str(),
            m.code_version.as_str(),
            m.rows
        ),
        ("1", "s", "test", 8)
    );
    assert_eq!(m.grid_yaml, GRID);

    let k = read_keys(&path).unwrap();
    assert_eq!(k.point_id.len(), 8);
    for (j, p) in pts.iter().enumerate() {
        assert_eq!(k.point_id[j], g.point_id(p).0);
        assert_eq!(
            (k.model[j], k.b_tilde[j], k.i[j]),
            (p.model, p.b_tilde, p.i)
        );
    }
    let (_, rows) = read_rows(&path).unwrap();
    assert_eq!(rows[0].mu, Some(0.0));
    assert_eq!(rows[2].mu, Some(0.2));
    assert_eq!(
        (
            rows[1].status.as_str(),
            rows[1].mu,
            rows[1].error.as_deref()
        ),
        ("failed", None, Some("bad point"))
    );
    assert_eq!(rows[1].wall_time_s, 0.5);
    assert_eq!(rows[0].steps, None);
    assert_eq!(rows[4].steps, Some(12345));
    assert_eq!(rows[5].status, "not_steady");
    assert_eq!(rows[0].point_id, g.point_id(&pts[0]).to_hex());
}

#[test]
fn corrupt_and_foreign_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("part-bad.parquet");
    std::fs::write(&bad, b"not parquet at all").unwrap();
    let e = read_keys(&bad).unwrap_err();
    assert!(matches!(e, StoreError::Corrupt { .. }));
    assert!(
        e.to_string().starts_with(&format!(
            "{}: corrupt or unreadable results file",
            bad.display()
        )),
        "{e}"
    );
    // A truncated real file.
    let g = Grid::parse(GRID, "s.yaml", Path::new(".")).unwrap();
    let mut buf = RowBuffer::default();
    let p = g.point(0).unwrap();
    buf.push(&g.point_id(&p), "s", &p, 0.5, 0.05, &ok(0.3));
    let good = write_part(&dir.path().join("d"), &meta(), buf).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&good, &bytes[..bytes.len() / 2]).unwrap();
    assert!(read_keys(&good)
        .unwrap_err()
        .to_string()
        .contains("corrupt or unreadable"));
    // Hidden files and other extensions are not parts; a missing directory has none.
    std::fs::write(dir.path().join(".x.parquet"), b"").unwrap();
    std::fs::write(dir.path().join("x.parquet.tmp"), b"").unwrap();
    assert_eq!(list_parts(dir.path()).unwrap(), vec![bad]);
    assert!(list_parts(&dir.path().join("nope")).unwrap().is_empty());
}

#[test]
fn closure_tables_from_csv_and_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.csv");
    std::fs::write(
        &p,
        "# from DEM\nmu_p,mu_c,mu_d,I0,phi_c,phi_m,extra\n0.0,0.15,0.5,0.3,0.64,0.5,x\n0.1,0.25,0.7,0.3,0.61,0.48,y\n0.5,0.38,0.8,0.3,0.585,0.46,z\n",
    )
    .unwrap();
    let rows = load_closure_table(&p).unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(
        (rows[1].mu_p, rows[1].mu_c, rows[1].i0, rows[1].phi_m),
        (0.1, 0.25, 0.3, 0.48)
    );
    let bad = |text: &str, want: &str| {
        std::fs::write(&p, text).unwrap();
        let e = load_closure_table(&p).unwrap_err().to_string();
        assert!(e.contains(want), "{e} lacks {want}");
        assert!(e.starts_with(&p.display().to_string()), "{e}");
    };
    bad(
        "mu_p,mu_c,mu_d,I0,phi_c\n0,1,1,1,1\n",
        "header: missing column `phi_m`",
    );
    bad(
        "mu_p,mu_c,mu_d,I0,phi_c,phi_m\n0,0.1,0.5,0.3,0.6,0.5\n0.5,abc,0.5,0.3,0.6,0.5\n",
        "row 3, column mu_c: \"abc\" is not a number",
    );
    bad(
        "mu_p,mu_c,mu_d,I0,phi_c,phi_m\n0,0.1,0.5,0.3,NaN,0.5\n",
        "row 2, column phi_c: NaN is not finite",
    );
    bad("mu_p,mu_c,mu_d,I0,phi_c,phi_m\n", "table: no rows");
    let e = load_closure_table(&dir.path().join("missing.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.csv"), "{e}");
}
