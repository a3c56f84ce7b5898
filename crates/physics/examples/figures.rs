//! Prints the data of the paper's Fig. 5 (basic mean-field) and Fig. 8 (extended) panels as CSV
//! on stdout: `cargo run -p sweep-physics --release --example figures > figures.csv`.
//! Columns: model, panel, p_over_pstar, b_tilde, delta_l, I, mu, phi, mu_p_eff. Panels:
//! `a` varies P/P* (b̃ = 5, ΔL = 0.9), `c` varies b̃ (P/P* = 1e-5, ΔL = 0.9), `e` varies ΔL
//! (P/P* = 1e-5, b̃ = 5); `ref` are the constant-μ_p curves μ_p = 0.5 and 0.05.

use sweep_physics::*;

fn main() -> Result<(), PhysicsError> {
    let is: Vec<f64> = (0..61)
        .map(|k| 10f64.powf(-3.0 + 3.0 * k as f64 / 60.0))
        .collect();
    let mut cases: Vec<(&str, f64, f64, f64)> = Vec::new();
    for p in [1e-7, 1e-5, 1e-3, 1e-1, 1e1] {
        cases.push(("a", p, 5.0, 0.9));
    }
    for b in [1.0, 2.0, 3.5, 5.0] {
        cases.push(("c", 1e-5, b, 0.9));
    }
    for dl in [0.3, 0.9, 2.0] {
        cases.push(("e", 1e-5, 5.0, dl));
    }
    println!("model,panel,p_over_pstar,b_tilde,delta_l,I,mu,phi,mu_p_eff");
    for (panel, p, b, dl) in cases {
        let base = MeanField::new(FrictionLaw::model(dl)?, Closure::paper_default());
        let ext = ExtendedMeanField::new(base.clone(), ContactDistribution::default())?;
        for &i in &is {
            let x = base.eval(i, p, b)?;
            println!(
                "meanfield,{panel},{p},{b},{dl},{i},{},{},{}",
                x.mu, x.phi, x.mu_p_eff
            );
            let y = ext.eval(i, p, b)?;
            println!(
                "meanfield_ext,{panel},{p},{b},{dl},{i},{},{},{}",
                y.mu, y.phi, y.mu_p_eff
            );
        }
    }
    let base = MeanField::new(FrictionLaw::model(0.9)?, Closure::paper_default());
    for mu_p in [0.5, 0.05] {
        for &i in &is {
            let x = base.eval_constant_mu_p(i, mu_p)?;
            println!(
                "constant_mu_p_{mu_p},ref,,,,{i},{},{},{}",
                x.mu, x.phi, x.mu_p_eff
            );
        }
    }
    Ok(())
}
