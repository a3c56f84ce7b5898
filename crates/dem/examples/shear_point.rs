//! One constant-μ_p shear point of the default cell without the CLI (used when the `sweep`
//! binary is not built): `cargo run -p sweep-dem --example shear_point -- MU_P I BUDGET THREADS`.
use sweep_dem::shear::{compact, shear, FrictionModel, ShearConfig};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let (mu_p, i, budget, threads) = (a[0], a[1], a[2], a.get(3).copied().unwrap_or(1.0) as usize);
    let cfg = ShearConfig {
        friction: FrictionModel::Constant(mu_p),
        inertial_number: i,
        strain_budget: budget,
        threads,
        ..ShearConfig::default()
    };
    match compact(&cfg).and_then(|p| shear(&cfg, &p)) {
        Ok(m) => println!(
            "{{\"mu_p\":{mu_p},\"inertial_number\":{i},\"mu\":{},\"mu_stderr\":{},\"phi\":{},\"phi_stderr\":{},\"i_measured\":{},\"profile_r2\":{},\"mu_p_mean\":{},\"strain\":{},\"steps\":{},\"n_flowing\":{},\"steady\":{},\"contact_fit\":{:?}}}",
            m.mu, m.mu_stderr, m.phi, m.phi_stderr, m.i_measured, m.profile_r2, m.mu_p_mean, m.strain, m.steps, m.n_flowing, m.steady,
            m.contact_fit.map(|f| [f.alpha, f.beta, f.peak])
        ),
        Err(e) => println!("{{\"mu_p\":{mu_p},\"inertial_number\":{i},\"error\":\"{e}\"}}"),
    }
}
