//! The closure calibration (eqs. 2–3 fitted at one μ_p): recovery of known parameters from
//! synthetic points made with the closure functions plus Gaussian noise, honest standard errors
//! (Monte-Carlo coverage), and typed errors on data that cannot determine a parameter.

mod common;
use common::Normal;
use sweep_physics::closure_fit::{
    fit_closure, fit_mu_of_i, fit_phi_of_i, steady_points, ClosureFitConfig, DemFlowPoint,
};
use sweep_physics::{mu_of_i, phi_of_i, Closure, ClosureParams, PhysicsError};

/// Frictional spheres at μ_p = 0.5, close to the paper's anchor (eqs. 2–3).
const TRUTH: ClosureParams = ClosureParams {
    mu_c: 0.38,
    mu_d: 0.65,
    i0: 0.30,
    phi_c: 0.585,
    phi_m: 0.47,
};

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// Points on the truth at `is`, with noise of σ_μ, σ_φ (the quoted errors are the true σ).
fn synthetic(
    p: &ClosureParams,
    is: &[f64],
    s_mu: f64,
    s_phi: f64,
    rng: &mut Normal,
) -> Vec<DemFlowPoint> {
    is.iter()
        .map(|&i| DemFlowPoint {
            i,
            mu: mu_of_i(i, p) + s_mu * rng.next(),
            mu_stderr: s_mu,
            phi: phi_of_i(i, p) + s_phi * rng.next(),
            phi_stderr: s_phi,
            steady: true,
        })
        .collect()
}

#[test]
fn noise_free_points_give_the_parameters_back() {
    let is = log_grid(0.01, 1.0, 7);
    let pts = synthetic(&TRUTH, &is, 0.0, 0.0, &mut Normal(1));
    // Zero quoted errors fall back to the floors; the data are exact so χ² → 0.
    let f = fit_closure(0.5, &pts, &ClosureFitConfig::default()).unwrap();
    let got = f.params();
    assert!((got.mu_c - TRUTH.mu_c).abs() < 1e-7, "{got:?}");
    assert!((got.mu_d - TRUTH.mu_d).abs() < 1e-7, "{got:?}");
    assert!((got.i0 - TRUTH.i0).abs() < 1e-6, "{got:?}");
    assert!((got.phi_c - TRUTH.phi_c).abs() < 1e-12, "{got:?}");
    assert!((got.phi_m - TRUTH.phi_m).abs() < 1e-12, "{got:?}");
    assert!(f.mu.chi2 < 1e-10 && f.phi.chi2 < 1e-10);
    assert_eq!((f.mu.dof, f.phi.dof, f.n_points), (4, 5, 7));
    assert_eq!(f.i_range, (is[0], is[6]));
    // The row is a valid closure-table row and a two-row table reproduces it at its μ_p.
    let mut r2 = f.row();
    r2.mu_p = 1.0;
    let c = Closure::from_rows(vec![f.row(), r2]).unwrap();
    assert!((c.at(0.5).i0 - TRUTH.i0).abs() < 1e-6);
}

#[test]
fn noisy_points_recover_the_parameters_within_their_standard_errors() {
    // The calibration's own design: three I per decade pair, as `sweep calibrate` runs them.
    let is = [0.02, 0.05, 0.1, 0.2, 0.4, 0.8];
    let mut rng = Normal(42);
    let pts = synthetic(&TRUTH, &is, 0.004, 0.001, &mut rng);
    let f = fit_closure(0.5, &pts, &ClosureFitConfig::default()).unwrap();
    let checks = [
        ("mu_c", f.mu.mu_c, TRUTH.mu_c),
        ("mu_d", f.mu.mu_d, TRUTH.mu_d),
        ("I0", f.mu.i0, TRUTH.i0),
        ("phi_c", f.phi.phi_c, TRUTH.phi_c),
        ("phi_m", f.phi.phi_m, TRUTH.phi_m),
    ];
    for (name, e, truth) in checks {
        assert!(e.std_error > 0.0, "{name}: {e:?}");
        assert!(
            (e.value - truth).abs() < 4.0 * e.std_error,
            "{name}: {} ± {} vs truth {truth}",
            e.value,
            e.std_error
        );
    }
    // The errors are useful, not vacuous: μ_c to better than 0.01, I0 to 40%.
    assert!(f.mu.mu_c.std_error < 0.01, "{:?}", f.mu.mu_c);
    assert!(f.mu.i0.std_error < 0.4 * f.mu.i0.value, "{:?}", f.mu.i0);
}

#[test]
fn standard_errors_have_the_nominal_one_sigma_coverage() {
    // 400 noise realisations: the truth must lie within ±1 standard error in ~68% of the fits
    // (a little more, since errors are inflated when χ²/dof > 1), and the mean estimate must be
    // unbiased to well within the spread.
    let is = [0.02, 0.05, 0.1, 0.2, 0.4, 0.8];
    let mut rng = Normal(7);
    let cfg = ClosureFitConfig::default();
    let reps = 400;
    let mut inside = [0usize; 5];
    let mut mean_mu_c = 0.0;
    let mut mean_phi_c = 0.0;
    for _ in 0..reps {
        let pts = synthetic(&TRUTH, &is, 0.004, 0.001, &mut rng);
        let f = fit_closure(0.5, &pts, &cfg).unwrap();
        let es = [f.mu.mu_c, f.mu.mu_d, f.mu.ln_i0, f.phi.phi_c, f.phi.phi_m];
        let truth = [
            TRUTH.mu_c,
            TRUTH.mu_d,
            TRUTH.i0.ln(),
            TRUTH.phi_c,
            TRUTH.phi_m,
        ];
        for k in 0..5 {
            if (es[k].value - truth[k]).abs() <= es[k].std_error {
                inside[k] += 1;
            }
        }
        mean_mu_c += f.mu.mu_c.value / reps as f64;
        mean_phi_c += f.phi.phi_c.value / reps as f64;
    }
    for (k, name) in ["mu_c", "mu_d", "ln I0", "phi_c", "phi_m"]
        .iter()
        .enumerate()
    {
        let frac = inside[k] as f64 / reps as f64;
        assert!((0.60..=0.82).contains(&frac), "{name}: coverage {frac}");
    }
    assert!((mean_mu_c - TRUTH.mu_c).abs() < 1e-3, "{mean_mu_c}");
    assert!((mean_phi_c - TRUTH.phi_c).abs() < 2e-4, "{mean_phi_c}");
}

#[test]
fn scatter_beyond_the_quoted_errors_inflates_the_standard_errors() {
    // Noise 5× the quoted σ: χ²/dof ≈ 25, so the errors are scaled by ≈ 5.
    let is = log_grid(0.01, 1.0, 12);
    let mut rng = Normal(3);
    let mut pts = synthetic(&TRUTH, &is, 0.01, 0.0025, &mut rng);
    for p in &mut pts {
        p.mu_stderr = 0.002;
        p.phi_stderr = 0.0005;
    }
    let f = fit_closure(0.5, &pts, &ClosureFitConfig::default()).unwrap();
    assert!(
        f.mu.error_scale > 3.0 && f.mu.error_scale < 8.0,
        "{}",
        f.mu.error_scale
    );
    assert!(
        f.phi.error_scale > 3.0 && f.phi.error_scale < 8.0,
        "{}",
        f.phi.error_scale
    );
}

fn undetermined(r: Result<impl std::fmt::Debug, PhysicsError>) -> &'static str {
    match r {
        Err(PhysicsError::CalibrationUndetermined { parameter, .. }) => parameter,
        other => panic!("expected CalibrationUndetermined, got {other:?}"),
    }
}

#[test]
fn too_few_points_or_too_few_distinct_inertial_numbers_are_refused() {
    let cfg = ClosureFitConfig::default();
    let mut rng = Normal(5);
    let two = synthetic(&TRUTH, &[0.03, 0.3], 0.003, 0.001, &mut rng);
    assert_eq!(undetermined(fit_mu_of_i(&two, &cfg)), "mu(I)");
    // φ(I) has two parameters: two points do determine it.
    assert!(fit_phi_of_i(&two, &cfg).is_ok());
    let one = synthetic(&TRUTH, &[0.1], 0.003, 0.001, &mut rng);
    assert_eq!(undetermined(fit_phi_of_i(&one, &cfg)), "phi(I)");
    let repeated = synthetic(&TRUTH, &[0.03, 0.3, 0.3], 0.003, 0.001, &mut rng);
    assert_eq!(undetermined(fit_mu_of_i(&repeated, &cfg)), "mu(I)");
}

#[test]
fn a_narrow_inertial_number_range_cannot_fix_i0() {
    let cfg = ClosureFitConfig::default();
    let mut rng = Normal(6);
    let pts = synthetic(&TRUTH, &[0.1, 0.14, 0.2, 0.25], 0.003, 0.001, &mut rng);
    assert_eq!(undetermined(fit_closure(0.5, &pts, &cfg)), "I0");
}

#[test]
fn linear_or_flat_data_leave_i0_undetermined() {
    let cfg = ClosureFitConfig::default();
    // μ exactly linear in I (the I ≪ I0 limit): the best I0 is infinite.
    let linear: Vec<DemFlowPoint> = log_grid(0.01, 0.1, 5)
        .into_iter()
        .map(|i| DemFlowPoint {
            i,
            mu: 0.3 + 0.5 * i,
            mu_stderr: 0.002,
            phi: 0.6 - 0.1 * i,
            phi_stderr: 0.001,
            steady: true,
        })
        .collect();
    assert_eq!(undetermined(fit_mu_of_i(&linear, &cfg)), "I0");
    // μ independent of I: μ_d = μ_c and I0 is arbitrary.
    let flat: Vec<DemFlowPoint> = linear
        .iter()
        .map(|p| DemFlowPoint { mu: 0.4, ..*p })
        .collect();
    let got = undetermined(fit_mu_of_i(&flat, &cfg));
    assert!(got == "I0" || got == "mu(I)", "{got}");
    // With the noise far above the signal, I0 is not fixed within a factor e either.
    let mut rng = Normal(9);
    let noisy = synthetic(&TRUTH, &[0.01, 0.03, 0.1], 0.05, 0.001, &mut rng);
    assert_eq!(undetermined(fit_mu_of_i(&noisy, &cfg)), "I0");
}

#[test]
fn mu_decreasing_with_i_is_refused_as_a_table_row() {
    let weakening = ClosureParams {
        mu_c: 0.40,
        mu_d: 0.20,
        i0: 0.1,
        phi_c: 0.6,
        phi_m: 0.5,
    };
    let pts = synthetic(
        &weakening,
        &log_grid(0.01, 1.0, 6),
        0.001,
        0.001,
        &mut Normal(11),
    );
    let cfg = ClosureFitConfig::default();
    // The μ(I) fit itself is fine (eq. 2 allows μ_d < μ_c) ...
    let m = fit_mu_of_i(&pts, &cfg).unwrap();
    assert!(
        (m.mu_d.value - 0.20).abs() < 5.0 * m.mu_d.std_error,
        "{m:?}"
    );
    // ... but the closure table requires μ_d ≥ μ_c.
    assert_eq!(undetermined(fit_closure(0.5, &pts, &cfg)), "mu_d");
}

#[test]
fn non_steady_and_invalid_points_are_named() {
    let cfg = ClosureFitConfig::default();
    let mut pts = synthetic(
        &TRUTH,
        &log_grid(0.02, 0.5, 5),
        0.003,
        0.001,
        &mut Normal(2),
    );
    pts[3].steady = false;
    match fit_closure(0.5, &pts, &cfg) {
        Err(PhysicsError::CalibrationPoint { index, field, .. }) => {
            assert_eq!((index, field), (3, "steady"))
        }
        other => panic!("{other:?}"),
    }
    let (kept, skipped) = steady_points(&pts);
    assert_eq!((kept.len(), skipped), (4, vec![3]));
    assert!(fit_closure(0.5, &kept, &cfg).is_ok());

    let mut bad = kept.clone();
    bad[1].mu = f64::NAN;
    match fit_mu_of_i(&bad, &cfg) {
        Err(PhysicsError::CalibrationPoint { index, field, .. }) => {
            assert_eq!((index, field), (1, "mu"))
        }
        other => panic!("{other:?}"),
    }
    let mut bad = kept.clone();
    bad[2].i = -0.1;
    assert!(matches!(
        fit_phi_of_i(&bad, &cfg),
        Err(PhysicsError::CalibrationPoint {
            index: 2,
            field: "i",
            ..
        })
    ));
    let mut bad = kept;
    bad[0].phi = 1.2;
    assert!(matches!(
        fit_phi_of_i(&bad, &cfg),
        Err(PhysicsError::CalibrationPoint {
            index: 0,
            field: "phi",
            ..
        })
    ));
    assert!(matches!(
        fit_closure(-0.1, &pts[..3], &cfg),
        Err(PhysicsError::InvalidParameter { name: "mu_p", .. })
    ));
}

#[test]
fn holding_i0_fits_mu_c_and_mu_d_where_the_free_fit_cannot() {
    // I ≤ 0.3 with 1.5% errors: the free fit cannot fix I0 within a factor e ...
    let is = [0.03, 0.1, 0.2, 0.3];
    let mut rng = Normal(21);
    let pts = synthetic(&TRUTH, &is, 0.006, 0.001, &mut rng);
    let free = ClosureFitConfig::default();
    assert_eq!(undetermined(fit_mu_of_i(&pts, &free)), "I0");
    // ... but with I0 held at its true value μ_c and μ_d come back within their errors.
    let held = ClosureFitConfig {
        fixed_i0: Some(TRUTH.i0),
        ..free
    };
    let f = fit_closure(0.5, &pts, &held).unwrap();
    assert!(f.mu.i0_fixed && f.mu.i0.value == TRUTH.i0 && f.mu.i0.std_error == 0.0);
    assert_eq!(f.mu.dof, 2);
    for (e, truth) in [(f.mu.mu_c, TRUTH.mu_c), (f.mu.mu_d, TRUTH.mu_d)] {
        assert!(
            e.std_error > 0.0 && (e.value - truth).abs() < 4.0 * e.std_error,
            "{e:?}"
        );
    }
    // Noise-free data with I0 held at the truth are fitted exactly.
    let exact = synthetic(&TRUTH, &is, 0.0, 0.0, &mut rng);
    let m = fit_mu_of_i(&exact, &held).unwrap();
    assert!((m.mu_c.value - TRUTH.mu_c).abs() < 1e-12 && (m.mu_d.value - TRUTH.mu_d).abs() < 1e-12);
    // Two points suffice with I0 held; one does not; a non-positive I0 is refused.
    assert!(fit_mu_of_i(&pts[..2], &held).is_ok());
    assert_eq!(undetermined(fit_mu_of_i(&pts[..1], &held)), "mu(I)");
    let bad = ClosureFitConfig {
        fixed_i0: Some(0.0),
        ..free
    };
    assert!(matches!(
        fit_mu_of_i(&pts, &bad),
        Err(PhysicsError::InvalidParameter {
            name: "fixed_i0",
            ..
        })
    ));
}
