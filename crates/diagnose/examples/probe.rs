//! Quick probe: one synthetic data set per mechanism, diagnosed; prints the candidates table.
use sweep_diagnose::models::BaseKind;
use sweep_diagnose::rheo::diagnose_rheology;
use sweep_diagnose::truth::{synth_rheology, Campaign, Hidden, TruthMaterial};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let names: Vec<&str> = if args.len() > 1 {
        args[1].split(',').collect()
    } else {
        vec![
            "none",
            "contact_distribution",
            "cohesion",
            "coating_heterogeneity",
            "wall_slip",
            "particle_stiffness",
        ]
    };
    let scale: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    // ΔL given (as from tribology) or, with "fit", fitted.
    let delta_l: Option<f64> = match args.get(4).map(String::as_str) {
        Some("fit") => None,
        Some(v) => v.parse().ok(),
        None => Some(0.9),
    };
    for name in names {
        let x = Hidden::documented_strength(name).unwrap_or(0.0) * scale;
        let h = Hidden::from_name(name, x).unwrap();
        let pts = synth_rheology(h, &TruthMaterial::default(), &Campaign::default(), seed);
        let t0 = std::time::Instant::now();
        let (_, d) = diagnose_rheology(pts, BaseKind::MeanField, delta_l, false).unwrap();
        println!(
            "== truth {name} x={x} -> {} ({:.2}s) chi2/dof {:.3}->{:.3} cv {:.3}->{:.3}",
            d.mechanism,
            t0.elapsed().as_secs_f64(),
            d.chi2_dof_before,
            d.chi2_dof_after,
            d.heldout_rmse_before,
            d.heldout_rmse_after
        );
        println!(
            "   base {:?}",
            d.theta_before
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>()
        );
        for c in &d.candidates {
            println!(
                "   {:24} val {:10.4} ci [{:.4}, {:.4}] dchi2 {:8.2} (scaled {:8.2}) explained {:.2} dcv {:+.4}+-{:.4} p {:.2e} {}",
                c.name, c.value, c.ci95[0], c.ci95[1], c.delta_chi2, c.delta_chi2_scaled,
                c.gate.explained, c.delta_cv_mse, c.delta_cv_se, c.p_value, c.verdict
            );
        }
        println!("   {}", d.statement);
    }
}
