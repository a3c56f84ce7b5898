//! The Levenberg–Marquardt fit of eq. (8) recovers known parameters from synthetic noisy
//! four-ball data, with standard errors that match the scatter over replicates.

use sweep_physics::tribofit::*;
use sweep_physics::{FrictionLaw, PhysicsError};

mod common;
use common::Normal;

const ETA: f64 = 0.75;

/// 4 coatings × 8 loads × 5 speeds = 160 samples of eq. (8) with Gaussian noise σ.
fn synthetic(
    law: &FrictionLaw,
    l_star: f64,
    b_scale: f64,
    sigma: f64,
    seed: u64,
) -> Vec<TriboSample> {
    let mut rng = Normal(seed);
    let mut out = Vec::new();
    for &b in &[100e-9, 200e-9, 400e-9, 800e-9] {
        for kf in 0..8 {
            let f_n = 10f64.powf(-2.0 + 2.0 * kf as f64 / 7.0);
            for kv in 0..5 {
                let v = 10f64.powf(-5.0 + 3.0 * kv as f64 / 4.0);
                let l = ETA * v * b / f_n;
                let mu = law.mu_p(l / l_star, b / b_scale) + sigma * rng.next();
                out.push(TriboSample {
                    f_n,
                    v,
                    b,
                    mu_p: mu.max(0.0),
                });
            }
        }
    }
    out
}

fn truth() -> (FrictionLaw, f64, f64) {
    (FrictionLaw::new(0.11, 0.02, 0.9).unwrap(), 1e-9, 287e-9)
}

#[test]
fn recovers_l_star_and_delta_l_with_fixed_mu() {
    let (law, ls, bs) = truth();
    let data = synthetic(&law, ls, bs, 0.002, 7);
    let fit = fit_tribology(&data, &TriboFitConfig::default()).unwrap();
    let z_l = (fit.ln_l_star_inf.value - ls.ln()) / fit.ln_l_star_inf.std_error;
    let z_d = (fit.delta_l.value - 0.9) / fit.delta_l.std_error;
    assert!(z_l.abs() < 4.0 && z_d.abs() < 4.0, "{fit:?}");
    assert!(
        fit.ln_l_star_inf.std_error < 0.1 && fit.delta_l.std_error < 0.05,
        "{fit:?}"
    );
    assert!((fit.l_star_inf.value / ls - 1.0).abs() < 0.3);
    assert!(
        (fit.rms_residual - 0.002).abs() < 0.0005,
        "rms {}",
        fit.rms_residual
    );
    assert_eq!((fit.n_samples, fit.n_free), (160, 2));
    assert_eq!(
        fit.mu_dry,
        Estimate {
            value: 0.11,
            std_error: 0.0
        }
    );
    // Starting far away (given initial guess, 3 decades off) converges to the same optimum.
    let cfg = TriboFitConfig {
        l_star_inf_initial: Some(1e-6),
        delta_l_initial: 2.5,
        ..Default::default()
    };
    let fit2 = fit_tribology(&data, &cfg).unwrap();
    assert!(
        (fit2.ln_l_star_inf.value - fit.ln_l_star_inf.value).abs() < 1e-5,
        "{fit2:?}"
    );
}

#[test]
fn recovers_all_parameters_when_free() {
    let (law, ls, bs) = truth();
    let data = synthetic(&law, ls, bs, 0.002, 11);
    let cfg = TriboFitConfig {
        mu_dry: FitParam::Free(0.15),
        mu_lub_inf: FitParam::Free(0.04),
        b_scale: FitParam::Free(150e-9),
        ..Default::default()
    };
    let fit = fit_tribology(&data, &cfg).unwrap();
    assert_eq!(fit.n_free, 5);
    for (est, want, name) in [
        (fit.mu_dry, 0.11, "mu_dry"),
        (fit.mu_lub_inf, 0.02, "mu_lub_inf"),
        (fit.b_scale, 287e-9, "B"),
        (fit.delta_l, 0.9, "delta_l"),
        (fit.ln_l_star_inf, ls.ln(), "ln L*"),
    ] {
        assert!(est.std_error > 0.0, "{name}");
        let z = (est.value - want) / est.std_error;
        assert!(
            z.abs() < 4.0,
            "{name}: {} ± {} vs {want}",
            est.value,
            est.std_error
        );
    }
    assert!(
        (fit.b_scale.value / 287e-9 - 1.0).abs() < 0.2,
        "{:?}",
        fit.b_scale
    );
}

#[test]
fn standard_errors_match_replicate_scatter() {
    let (law, ls, bs) = truth();
    let reps = 40;
    let mut est = Vec::new();
    let mut se = Vec::new();
    for seed in 0..reps {
        let fit = fit_tribology(
            &synthetic(&law, ls, bs, 0.003, 1000 + seed),
            &TriboFitConfig::default(),
        )
        .unwrap();
        est.push(fit.ln_l_star_inf.value);
        se.push(fit.ln_l_star_inf.std_error);
    }
    let mean = est.iter().sum::<f64>() / reps as f64;
    let sd = (est.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (reps - 1) as f64).sqrt();
    let mean_se = se.iter().sum::<f64>() / reps as f64;
    assert!(
        sd / mean_se > 0.6 && sd / mean_se < 1.5,
        "scatter {sd} vs reported {mean_se}"
    );
    assert!(
        (mean - ls.ln()).abs() < 3.0 * mean_se / (reps as f64).sqrt() + 0.01,
        "bias {}",
        mean - ls.ln()
    );
}

#[test]
fn fit_errors_are_typed_and_named() {
    let (law, ls, bs) = truth();
    let mut data = synthetic(&law, ls, bs, 0.002, 3);
    data[17].f_n = -1.0;
    match fit_tribology(&data, &TriboFitConfig::default()) {
        Err(PhysicsError::InvalidSample {
            index: 17,
            field: "f_n",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    data[17].f_n = 0.1;
    data[3].mu_p = f64::NAN;
    assert!(matches!(
        fit_tribology(&data, &TriboFitConfig::default()),
        Err(PhysicsError::InvalidSample {
            index: 3,
            field: "mu_p",
            ..
        })
    ));
    let few = synthetic(&law, ls, bs, 0.002, 3)[..2].to_vec();
    assert!(matches!(
        fit_tribology(&few, &TriboFitConfig::default()),
        Err(PhysicsError::Fit { .. })
    ));
    // Uncoated only: 𝓛 = 0 everywhere, 𝓛*∞ is not identifiable.
    let uncoated: Vec<TriboSample> = (0..10)
        .map(|k| TriboSample {
            f_n: 0.1 + k as f64,
            v: 1e-3,
            b: 0.0,
            mu_p: 0.11,
        })
        .collect();
    let err = fit_tribology(&uncoated, &TriboFitConfig::default()).unwrap_err();
    assert!(matches!(err, PhysicsError::Fit { .. }), "{err:?}");
    let cfg = TriboFitConfig {
        mu_dry: FitParam::Fixed(0.01),
        ..Default::default()
    };
    assert!(matches!(
        fit_tribology(&data, &cfg),
        Err(PhysicsError::InvalidParameter {
            name: "mu_lub_inf",
            ..
        })
    ));
}
