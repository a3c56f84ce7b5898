//! Writes the example recordings under `data/recordings/` (run from the workspace root):
//! `cargo run -p sweep-diagnose --example samples`.
//! - `synth_<mechanism>_seed1.csv`: reduced flow curves, documented strength, seed 1;
//! - `synth_none_seed1_noerr.parquet`: a null campaign without error columns, as Parquet;
//! - `synth_cohesion_seed1_rheometer_raw.csv`: the cohesion campaign as a raw annular-rheometer
//!   log (torque, rotation rate, gap, pressure, grain mass), inverted from Section 3's formulas;
//! - `synth_<mechanism>_seed1_fourball.csv`: four-ball data.

use std::f64::consts::PI;

use sweep_diagnose::recordings::{write_rheo, write_table, write_tribo};
use sweep_diagnose::truth::{
    synth_rheology, synth_tribology, Campaign, Hidden, TriboHidden, TriboMaterial, TruthMaterial,
};

fn main() {
    let dir = std::path::Path::new("data/recordings");
    std::fs::create_dir_all(dir).expect("mkdir");
    let m = TruthMaterial::default();
    let c = Campaign::default();
    for name in [
        "none",
        "contact_distribution",
        "cohesion",
        "coating_heterogeneity",
        "wall_slip",
        "particle_stiffness",
    ] {
        let x = Hidden::documented_strength(name).unwrap_or(0.0);
        let pts = synth_rheology(Hidden::from_name(name, x).expect("name"), &m, &c, 1);
        write_rheo(&dir.join(format!("synth_{name}_seed1.csv")), &pts, true).expect("write");
    }
    let pts = synth_rheology(Hidden::None, &m, &c, 2);
    write_rheo(&dir.join("synth_none_seed2_noerr.parquet"), &pts, false).expect("write");
    // Raw rheometer log: Γ = μ P π r̄ (R_out² − R_in²), ω = γ̇ h/r̄, γ̇ = I √(P/ρ_g)/d; the grain
    // mass is fixed per run and the gap follows from φ: h = m_g/(ρ_g A φ).
    let pts = synth_rheology(
        Hidden::from_name("cohesion", 0.03).expect("name"),
        &m,
        &c,
        1,
    );
    let (ri, ro, rho) = (0.044f64, 0.090f64, 2500.0);
    let (rbar, area) = (0.5 * (ri + ro), PI * (ro * ro - ri * ri));
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 7];
    let mut sample = Vec::new();
    for p in &pts {
        let h_nom = p.h.expect("h");
        let m_g = 0.6 * rho * area * h_nom;
        let h = m_g / (rho * area * p.phi);
        let gdot = p.i * (p.p / rho).sqrt() / p.d;
        let row = [
            p.mu * p.p * PI * rbar * (ro * ro - ri * ri),
            gdot * h / rbar,
            h * 1e3,
            p.p,
            m_g,
            (p.b * 1e9).round(),
            p.d * 1e3,
        ];
        for (c, v) in cols.iter_mut().zip(row) {
            c.push(v);
        }
        sample.push(p.sample.clone().unwrap_or_default());
    }
    write_table(
        &dir.join("synth_cohesion_seed1_rheometer_raw.csv"),
        &[
            "torque_Nm",
            "omega_rad_s",
            "gap_mm",
            "P_Pa",
            "grain_mass_kg",
            "b_nm",
            "d_mm",
        ],
        &cols,
        Some(&sample),
    )
    .expect("write");
    for name in ["none", "stribeck_rise", "load_dependence"] {
        let x = TriboHidden::documented_strength(name).unwrap_or(0.0);
        let pts = synth_tribology(
            TriboHidden::from_name(name, x).expect("name"),
            &TriboMaterial::default(),
            1,
        );
        write_tribo(
            &dir.join(format!("synth_{name}_seed1_fourball.csv")),
            &pts,
            true,
        )
        .expect("write");
    }
    println!("wrote example recordings to {}", dir.display());
}
