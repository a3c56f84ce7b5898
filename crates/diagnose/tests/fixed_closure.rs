//! `sweep diagnose --closure FILE`: the mean-field with a given closure table (as
//! `sweep calibrate` writes from DEM runs): free are one 𝓛*∞ per grain size, B and the batch
//! variances. The table is the truth's closure
//! sampled at 11 values of μ_p (the diagnosis interpolates it by PCHIP), the recordings come from
//! the synthetic truth (`truth.rs`).

mod common;
use common::truth_closure;
use sweep_diagnose::models::BaseKind;
use sweep_diagnose::rheo::diagnose_rheology_closure;
use sweep_diagnose::truth::{synth_rheology, Campaign, Hidden, TruthMaterial};
use sweep_physics::{Closure, ClosureRow};

/// The truth's closure sampled at 11 values of μ_p, as rows of a closure table.
fn table_of(m: &TruthMaterial) -> Closure {
    let c = truth_closure(m);
    let rows = (0..=10)
        .map(|k| {
            let mu_p = 0.05 * k as f64;
            ClosureRow::new(mu_p, c.at(mu_p))
        })
        .collect();
    Closure::from_rows(rows).unwrap()
}

#[test]
fn fixed_closure_calibrates_two_parameters_and_finds_the_spread() {
    let m = TruthMaterial::default();
    let closure = table_of(&m);
    let c = Campaign::default();

    let pts = synth_rheology(Hidden::None, &m, &c, 7);
    let (_, d) = diagnose_rheology_closure(
        pts,
        BaseKind::MeanField,
        Some(0.9),
        closure.clone(),
        "t",
        false,
    )
    .unwrap();
    assert_eq!(d.mechanism, "none", "{}", d.statement);
    // Two grain sizes (0.8 and 3 mm), each with its 𝓛*∞, B, and the batch variances of μ
    // and φ (eight batches), which this truth does not have.
    assert_eq!(d.base_parameters.len(), 5);
    assert_eq!(d.dof_before, d.n_residuals - 5);
    for tau in ["tau_batch_mu", "tau_batch_phi"] {
        let t = &d.base_parameters[tau];
        assert!(t.value < 0.5, "{tau} = {} on data without offsets", t.value);
    }
    assert!(d.chi2_dof_before < 1.3, "{}", d.chi2_dof_before);
    let lb = &d.base_parameters["log10_B_nm"];
    for size in ["0.8", "3"] {
        let ls = &d.base_parameters[&format!("log10_L_star_inf_d{size}mm")];
        eprintln!(
            "null: chi2/dof {:.3}, log10 L*(d = {size} mm) {:.4} ± {:.4}, log10 B {:.4} ± {:.4}",
            d.chi2_dof_before, ls.value, ls.stderr, lb.value, lb.stderr
        );
        assert!((ls.value - m.l_star_inf.log10()).abs() < 4.0 * ls.stderr.max(0.01));
    }
    assert!((lb.value - (m.b_scale * 1e9).log10()).abs() < 4.0 * lb.stderr.max(0.005));

    let x = Hidden::documented_strength("contact_distribution").unwrap();
    let pts = synth_rheology(
        Hidden::from_name("contact_distribution", x).unwrap(),
        &m,
        &c,
        8,
    );
    let (_, d) =
        diagnose_rheology_closure(pts, BaseKind::MeanField, Some(0.9), closure, "t", true).unwrap();
    assert_eq!(d.mechanism, "contact_distribution", "{}", d.statement);
    let ci = d.parameters["sigma_L"]["ci95"].as_array().unwrap().clone();
    let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    eprintln!(
        "sigma_L {x}: [{lo:.3}, {hi:.3}], chi2/dof {:.3} -> {:.3}",
        d.chi2_dof_before, d.chi2_dof_after
    );
    assert!(lo <= x && x <= hi, "{x} not in [{lo}, {hi}]");
}
