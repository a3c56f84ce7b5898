//! Recordings in: formats, validation errors naming row and column, skipping, Parquet, raw logs,
//! and the error estimate when mu_err/phi_err are absent.

use std::io::Write;

use sweep_diagnose::recordings::{self, Recordings};
use sweep_diagnose::truth::{synth_rheology, Campaign, Hidden, TruthMaterial};
use sweep_diagnose::DiagnoseError;

fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::File::create(&p)
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    p
}

fn curve_rows(n: usize) -> String {
    let mut s = String::from("P_Pa,I,mu,phi,b_nm,d_mm,mu_err,phi_err\n");
    for k in 0..n {
        let i = 0.001 * 1.5f64.powi(k as i32);
        s += &format!(
            "1000,{i},{},{},0,3,0.01,0.002\n",
            0.39 + 0.3 * i / (i + 0.35),
            0.58 - 0.11 * i
        );
    }
    s
}

#[test]
fn bad_cell_names_row_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let mut lines: Vec<String> = curve_rows(14).lines().map(String::from).collect();
    let cells: Vec<&str> = lines[3].split(',').collect();
    lines[3] = format!("{},abc,{}", cells[0], cells[2..].join(",")); // data row 3, column I
    let p = write(dir.path(), "bad.csv", &(lines.join("\n") + "\n"));
    match recordings::read(&p, false) {
        Err(DiagnoseError::BadCell {
            row, column, value, ..
        }) => {
            assert_eq!(row, 3);
            assert_eq!(column, "I");
            assert_eq!(value, "abc");
        }
        other => panic!("expected BadCell, got {other:?}"),
    }
    // Physical range: phi must lie in (0, 1).
    let mut lines: Vec<String> = curve_rows(14).lines().map(String::from).collect();
    let cells: Vec<&str> = lines[2].split(',').collect();
    lines[2] = format!(
        "{},{},{},1.2,{}",
        cells[0],
        cells[1],
        cells[2],
        cells[4..].join(",")
    );
    let p = write(dir.path(), "phi.csv", &(lines.join("\n") + "\n"));
    let err = recordings::read(&p, false).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("row 2") && msg.contains("`phi`"), "{msg}");
}

#[test]
fn skip_bad_rows_reports_which() {
    let dir = tempfile::tempdir().unwrap();
    let mut lines: Vec<String> = curve_rows(14).lines().map(String::from).collect();
    lines[5] = lines[5].replace(",0,3,", ",-5,3,"); // negative b on data row 5
    let cells: Vec<&str> = lines[9].split(',').collect();
    lines[9] = format!("inf_oops,{}", cells[1..].join(",")); // row 9, column P_Pa
    let p = write(dir.path(), "skip.csv", &(lines.join("\n") + "\n"));
    assert!(recordings::read(&p, false).is_err());
    let Recordings::Rheology(r) = recordings::read(&p, true).unwrap() else {
        panic!("kind")
    };
    assert_eq!(r.points.len(), 12);
    let rows: Vec<usize> = r.skipped.iter().map(|s| s.row).collect();
    assert_eq!(rows, vec![5, 9]);
    assert_eq!(r.skipped[0].column, "b_nm");
}

#[test]
fn missing_column_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "m.csv",
        "P_Pa,I,mu,b_nm,d_mm\n1000,0.1,0.4,0,3\n",
    );
    let msg = recordings::read(&p, false).unwrap_err().to_string();
    assert!(msg.contains("phi"), "{msg}");
}

#[test]
fn parquet_round_trip_and_error_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let pts = synth_rheology(
        Hidden::None,
        &TruthMaterial::default(),
        &Campaign::default(),
        3,
    );
    let pq = dir.path().join("r.parquet");
    recordings::write_rheo(&pq, &pts, true).unwrap();
    let Recordings::Rheology(back) = recordings::read(&pq, false).unwrap() else {
        panic!("kind")
    };
    assert_eq!(back.points.len(), pts.len());
    for (a, b) in pts.iter().zip(&back.points) {
        assert_eq!(a.mu, b.mu);
        assert_eq!(a.i, b.i);
        assert!((a.b - b.b).abs() < 1e-18 && (a.d - b.d).abs() < 1e-15);
        assert_eq!(b.mu_err, 0.01);
    }
    assert_eq!(back.errors.source, "given");
    // Without the error columns the pooled scatter about smooth per-curve fits must recover
    // the true noise (0.01, 0.002) within 25 % (measured: +19 % for mu, whose sharp lubrication
    // transitions the smoothers do not follow fully; the bias is upward only).
    let csv = dir.path().join("r.csv");
    recordings::write_rheo(&csv, &pts, false).unwrap();
    let Recordings::Rheology(est) = recordings::read(&csv, false).unwrap() else {
        panic!("kind")
    };
    assert_eq!(est.errors.source, "estimated");
    let smu = est.errors.sigma_mu.unwrap();
    let sphi = est.errors.sigma_phi.unwrap();
    eprintln!("estimated sigma_mu {smu} sigma_phi {sphi}");
    assert!((0.0095..0.0125).contains(&smu), "sigma_mu {smu}");
    assert!((0.0019..0.0025).contains(&sphi), "sigma_phi {sphi}");
}

#[test]
fn raw_rheometer_log_is_converted() {
    // Γ = 0.5 N m on the paper's cell: τ = Γ/(π r̄ (R_out² − R_in²)), μ = τ/P, γ̇ = ω r̄/h,
    // φ = (m_g/ρ_g)/(π (R_out² − R_in²) h).
    let dir = tempfile::tempdir().unwrap();
    let mut s = String::from("torque_Nm,omega_rad_s,gap_mm,P_Pa,grain_mass_kg,b_nm,d_mm\n");
    for k in 0..12 {
        s += &format!(
            "{},{},20,2000,0.5,0,3\n",
            0.5 + 0.01 * k as f64,
            0.1 * (k + 1) as f64
        );
    }
    let p = write(dir.path(), "raw.csv", &s);
    let Recordings::Rheology(r) = recordings::read(&p, false).unwrap() else {
        panic!("kind")
    };
    let (ri, ro) = (0.044f64, 0.090f64);
    let rbar = 0.5 * (ri + ro);
    let area = std::f64::consts::PI * (ro * ro - ri * ri);
    let tau = 0.5 / (std::f64::consts::PI * rbar * (ro * ro - ri * ri));
    assert!((r.points[0].mu - tau / 2000.0).abs() < 1e-12);
    let phi = 0.5 / 2500.0 / (area * 0.02);
    assert!((r.points[0].phi - phi).abs() < 1e-12);
    let i = 0.1 * rbar / 0.02 * 3e-3 / (2000.0f64 / 2500.0).sqrt();
    assert!((r.points[0].i - i).abs() < 1e-12);
    assert_eq!(r.format, "rheometer_raw");
    assert_eq!(r.points[0].h, Some(0.02));
}

#[test]
fn raw_four_ball_log_is_converted() {
    // μ_p = F_t/F_n = 3𝒯/(N d); V = Ω d/2.
    let dir = tempfile::tempdir().unwrap();
    let mut s = String::from("load_N,omega_rad_s,torque_Nm,b_nm,d_mm,torque_err_Nm\n");
    for k in 0..10 {
        s += &format!(
            "{},0.5,{},100,7,1e-6\n",
            0.1 * (k + 1) as f64,
            2e-5 * (k + 1) as f64
        );
    }
    let p = write(dir.path(), "fb.csv", &s);
    let Recordings::Tribology(t) = recordings::read(&p, false).unwrap() else {
        panic!("kind")
    };
    let mu = 3.0 * 2e-5 / (0.1 * 7e-3);
    assert!(
        (t.points[0].mu_p - mu).abs() < 1e-12,
        "{}",
        t.points[0].mu_p
    );
    assert!((t.points[0].v - 0.5 * 7e-3 / 2.0).abs() < 1e-15);
    assert!((t.points[0].mu_p_err - 1e-6 * mu / 2e-5).abs() < 1e-12);
}
