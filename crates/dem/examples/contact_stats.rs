//! The contact statistics of Appendix A (eq. S2) for every definition of x = V d² √(ρ_g P)/F_n
//! in `sweep_dem::shear::CONTACT_DEFINITIONS`, on the default cell at constant μ_p:
//! `cargo run --release -p sweep-dem --example contact_stats -- MU_P MIN_STRAIN WINDOW BUDGET I...`
//! prints one JSON line per inertial number (fits and the raw histograms, bin edges in
//! `contact_bin_edges`; `"product": true` for the distributions rebuilt from the marginals of V
//! and F_n). One compaction is shared by all I; the packing seed is `$SEED` (default 1).
use sweep_dem::shear::{compact, contact_bin_edges, shear, FrictionModel, ShearConfig};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    if a.len() < 5 {
        eprintln!("usage: contact_stats MU_P MIN_STRAIN WINDOW BUDGET I...");
        std::process::exit(2);
    }
    let (mu_p, min_strain, window, budget) = (a[0], a[1], a[2], a[3]);
    let base = ShearConfig {
        friction: FrictionModel::Constant(mu_p),
        min_strain,
        window_strain: window,
        strain_budget: budget,
        threads: 1,
        seed: std::env::var("SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(1),
        ..ShearConfig::default()
    };
    let packing = match compact(&base) {
        Ok(p) => p,
        Err(e) => {
            println!("{{\"error\":\"{e}\"}}");
            std::process::exit(1);
        }
    };
    let centres: Vec<String> = (1..=120)
        .map(|k| {
            let (lo, hi) = contact_bin_edges(k);
            format!("{:e}", (lo * hi).sqrt())
        })
        .collect();
    println!("{{\"bin_centres\":[{}]}}", centres.join(","));
    for &i in &a[4..] {
        let cfg = ShearConfig {
            inertial_number: i,
            ..base.clone()
        };
        let t = std::time::Instant::now();
        match shear(&cfg, &packing) {
            Ok(m) => {
                let stats: Vec<String> = m
                    .contact_stats
                    .iter()
                    .map(|c| {
                        let fit = c
                            .fit
                            .map(|f| format!("[{},{},{}]", f.alpha, f.beta, f.peak))
                            .unwrap_or_else(|| "null".into());
                        let counts: Vec<String> = c.counts.iter().map(|n| n.to_string()).collect();
                        format!(
                            "{{\"speed\":\"{:?}\",\"force\":\"{:?}\",\"product\":{},\"fit\":{fit},\"counts\":[{}]}}",
                            c.definition.speed,
                            c.definition.force,
                            c.marginal_product,
                            counts.join(",")
                        )
                    })
                    .collect();
                println!(
                    "{{\"mu_p\":{mu_p},\"I\":{i},\"seed\":{},\"i_measured\":{},\"mu\":{},\"mu_stderr\":{},\"phi\":{},\"phi_stderr\":{},\"strain\":{},\"steady\":{},\"cpu_s\":{:.1},\"stats\":[{}]}}",
                    cfg.seed,
                    m.i_measured,
                    m.mu,
                    m.mu_stderr,
                    m.phi,
                    m.phi_stderr,
                    m.strain,
                    m.steady,
                    t.elapsed().as_secs_f64(),
                    stats.join(",")
                );
            }
            Err(e) => println!("{{\"mu_p\":{mu_p},\"I\":{i},\"error\":\"{e}\"}}"),
        }
    }
}
