//! TRUTH models for synthetic recordings (`sweep synth`): the base physics and one hidden
//! mechanism, written independently of the candidate models.
//!
//! This module imports neither [`crate::models`] nor anything from `sweep-physics`: every formula
//! is re-derived here in a different parametrisation, so that identifying the hidden mechanism
//! tests the diagnosis, not a copy of itself:
//! - the friction law is eq. (6) with the transition point 𝓛* of eq. (7) (the candidate uses the
//!   substituted eq. 8), fed with the dimensional lubrication number 𝓛 = η V b/F_n (eq. 5) built
//!   from V = γ̇ d and F_n = P d² (not through P* and eq. 9);
//! - the closure sigmoid is rewritten from its definition;
//! - spreads (contacts, coatings) are sampled by stratified Monte Carlo (the candidate uses
//!   Gauss–Hermite quadrature); cohesion is a force balance on the contact network (the candidate
//!   a linear term in C); wall slip is a slip velocity at each plate (the candidate an effective
//!   I); soft contacts are an overlap that swells the grains (the candidate a linear term).

use crate::recordings::{RheoPoint, TriboPoint};
use crate::rng::Rng;

/// Viscosity of the PDMS (Pa s), Section 5.
const ETA: f64 = 0.75;
/// Grain density (kg m⁻³), Section 2.
const RHO: f64 = 2500.0;
/// Model dry and asymptotic lubricated friction (Section 6).
const MU_DRY: f64 = 0.5;
const MU_LUB_INF: f64 = 0.05;
/// The default closure's sigmoid scale K² (see `docs/physics.md`).
const K2: f64 = 0.019022;
/// Contacts (or grains) sampled per point.
const N_SAMPLES: usize = 256;

/// The hidden mechanism and its strength, in the truth's own parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hidden {
    None,
    /// Log-width σ of the lognormal spread of contact lubrication numbers.
    ContactDistribution {
        sigma: f64,
    },
    /// Cohesive force of a d = 1 mm pair with b ≫ B, in mN.
    Cohesion {
        f_c_inf_mn: f64,
    },
    /// Log-width of the lognormal spread of coating thickness over grains (mean kept).
    CoatingHeterogeneity {
        sigma_b: f64,
    },
    /// Total slip length at the two plates, in grain diameters.
    WallSlip {
        s: f64,
    },
    /// Contact compliance 1/E in MPa⁻¹.
    ParticleStiffness {
        compliance_per_mpa: f64,
    },
}

impl Hidden {
    /// Builds from a mechanism name and a strength X (the parameter above).
    pub fn from_name(name: &str, x: f64) -> Option<Hidden> {
        Some(match name {
            "none" => Hidden::None,
            "contact_distribution" => Hidden::ContactDistribution { sigma: x },
            "cohesion" => Hidden::Cohesion { f_c_inf_mn: x },
            "coating_heterogeneity" => Hidden::CoatingHeterogeneity { sigma_b: x },
            "wall_slip" => Hidden::WallSlip { s: x },
            "particle_stiffness" => Hidden::ParticleStiffness {
                compliance_per_mpa: x,
            },
            _ => return None,
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            Hidden::None => "none",
            Hidden::ContactDistribution { .. } => "contact_distribution",
            Hidden::Cohesion { .. } => "cohesion",
            Hidden::CoatingHeterogeneity { .. } => "coating_heterogeneity",
            Hidden::WallSlip { .. } => "wall_slip",
            Hidden::ParticleStiffness { .. } => "particle_stiffness",
        }
    }

    /// The true value of the parameter the diagnosis REPORTS for this mechanism (σ_L, F_c∞ in
    /// mN, σ_b, s, E in Pa): what the 95 % interval should cover.
    pub fn reported_value(&self) -> Option<f64> {
        match *self {
            Hidden::None => None,
            Hidden::ContactDistribution { sigma } => Some(sigma),
            Hidden::Cohesion { f_c_inf_mn } => Some(f_c_inf_mn),
            Hidden::CoatingHeterogeneity { sigma_b } => Some(sigma_b),
            Hidden::WallSlip { s } => Some(s),
            Hidden::ParticleStiffness { compliance_per_mpa } => Some(1e6 / compliance_per_mpa),
        }
    }

    /// Strengths documented in `docs/diagnose.md` (identification targets hold at these).
    pub fn documented_strength(name: &str) -> Option<f64> {
        Some(match name {
            "contact_distribution" => 1.0,
            "cohesion" => 0.03,
            "coating_heterogeneity" => 1.0,
            "wall_slip" => 2.0,
            "particle_stiffness" => 0.05,
            _ => return None,
        })
    }
}

/// The true base material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthMaterial {
    /// 𝓛*∞ of eq. (7).
    pub l_star_inf: f64,
    /// Width ΔL of the transition.
    pub delta_l: f64,
    /// Bulk coating scale B (m): smaller than the tribological 287 nm, as the bulk data of
    /// Section 6 suggest.
    pub b_scale: f64,
    /// Closure end values at μ_p = 0 and μ_p = μ_dry: (μ_c, μ_d, I0, φ_c, φ_m).
    pub zero: [f64; 5],
    pub dry: [f64; 5],
}

impl Default for TruthMaterial {
    fn default() -> Self {
        TruthMaterial {
            l_star_inf: 2e-7,
            delta_l: 0.9,
            b_scale: 60e-9,
            zero: [0.15, 0.46, 0.35, 0.640, 0.526],
            dry: [0.39, 0.70, 0.35, 0.579, 0.465],
        }
    }
}

/// eq. (4) in the truth's own words: the lubricated plateau.
fn plateau(b_tilde: f64) -> f64 {
    MU_LUB_INF + (MU_DRY - MU_LUB_INF) / b_tilde.exp()
}

/// eq. (6) with 𝓛* from eq. (7): μ_p at lubrication number `l` for coating ratio b̃.
fn friction(l: f64, b_tilde: f64, m: &TruthMaterial) -> f64 {
    let lub = plateau(b_tilde);
    if l <= 0.0 {
        return MU_DRY;
    }
    // eq. (7): artanh argument in (−1, 0]; at b̃ = 0 the plateau equals μ_dry and μ_p = μ_dry.
    let arg = ((MU_LUB_INF - lub) / (MU_DRY - MU_LUB_INF)).max(-1.0 + 1e-15);
    let l_star = m.l_star_inf * (m.delta_l * 0.5 * ((1.0 + arg) / (1.0 - arg)).ln()).exp();
    let t = ((l / l_star).ln() / m.delta_l).tanh();
    0.5 * (MU_DRY + lub) - 0.5 * (MU_DRY - lub) * t
}

/// The closure sigmoid at μ_p: each of the five parameters interpolates between `zero` and `dry`.
fn closure_at(mu_p: f64, m: &TruthMaterial) -> [f64; 5] {
    let a2 = MU_DRY * MU_DRY;
    let x2 = mu_p.max(0.0).powi(2);
    let weight = (x2 * (a2 + K2)) / (a2 * (x2 + K2));
    std::array::from_fn(|k| m.zero[k] * (1.0 - weight) + m.dry[k] * weight)
}

/// eqs. (2)–(3).
fn flow(i: f64, c: &[f64; 5]) -> (f64, f64) {
    let mu = c[0] + (c[1] - c[0]) / (1.0 + c[2] / i);
    let phi = c[3] + (c[4] - c[3]) * i;
    (mu, phi)
}

/// Stratified standard-normal samples: one per stratum of probability 1/N (low Monte-Carlo error).
fn stratified_normals(rng: &mut Rng, n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| crate::stats::normal_quantile((j as f64 + rng.uniform()) / n as f64))
        .collect()
}

#[allow(clippy::too_many_arguments)]
/// The noise-free truth at one condition: P (Pa), nominal I, b (m), d (m), h (m).
pub fn truth_point(
    p: f64,
    i_nom: f64,
    b: f64,
    d: f64,
    h: f64,
    hidden: Hidden,
    m: &TruthMaterial,
    rng: &mut Rng,
) -> (f64, f64) {
    // Nominal shear rate from the plate speed U = γ̇_nom h.
    let gdot_nom = i_nom * (p / RHO).sqrt() / d;
    let u_plate = gdot_nom * h;
    // Wall slip: each plate slips by u_s = (s/2) d γ̇; U = γ̇ h + 2 u_s.
    let gdot = match hidden {
        Hidden::WallSlip { s } => u_plate / (h + s * d),
        _ => gdot_nom,
    };
    let i_true = gdot * d / (p / RHO).sqrt();
    // Mean contact: sliding speed V = γ̇ d, normal force F_n = P d² (Section 6).
    let v = gdot * d;
    let f_n = p * d * d;
    let lub_number = |bb: f64| ETA * v * bb / f_n; // eq. (5)
    let b_tilde = b / m.b_scale;
    let mu_p = match hidden {
        Hidden::ContactDistribution { sigma } if b > 0.0 => {
            let z = stratified_normals(rng, N_SAMPLES);
            let l = lub_number(b);
            z.iter()
                .map(|z| friction(l * (sigma * z).exp(), b_tilde, m))
                .sum::<f64>()
                / N_SAMPLES as f64
        }
        Hidden::CoatingHeterogeneity { sigma_b } if b > 0.0 => {
            let z = stratified_normals(rng, N_SAMPLES);
            z.iter()
                .map(|z| {
                    let bj = b * (sigma_b * z - 0.5 * sigma_b * sigma_b).exp();
                    friction(lub_number(bj), bj / m.b_scale, m)
                })
                .sum::<f64>()
                / N_SAMPLES as f64
        }
        _ if b > 0.0 => friction(lub_number(b), b_tilde, m),
        _ => MU_DRY,
    };
    let c = closure_at(mu_p, m);
    let (mu, phi) = flow(i_true, &c);
    match hidden {
        Hidden::Cohesion { f_c_inf_mn } => {
            // Force balance: each contact is pressed by P d² plus the adhesion F_c, and the
            // network's shear resistance is μ times the total contact load.
            let f_c = f_c_inf_mn * 1e-3 * (d / 1e-3) * (1.0 - (-b_tilde).exp());
            let load = f_n + f_c;
            let tau = mu * load / (d * d);
            // Cohesive packings are looser: φ = φ_b/(1 + K_φ F_c/(P d²)), K_φ = 0.5.
            (tau / p, phi / (1.0 + 0.5 * f_c / f_n))
        }
        Hidden::ParticleStiffness { compliance_per_mpa } => {
            let e = 1e6 / compliance_per_mpa;
            let overlap = (p / e).powf(2.0 / 3.0);
            // Grains of diameter d pack at centre distances d − δ: φ scales as (d/(d − δ))³.
            (mu / (1.0 + overlap), phi / (1.0 - overlap).powi(3))
        }
        _ => (mu, phi),
    }
}

/// Sampling of a synthetic rheology campaign, like the paper's Section 3.
#[derive(Clone, Debug)]
pub struct Campaign {
    pub pressures: Vec<f64>,
    pub coatings_nm: Vec<f64>,
    pub sizes_mm: Vec<f64>,
    /// h/d of the layers, assigned to curves in rotation.
    pub h_over_d: Vec<f64>,
    /// Number of I values per curve drawn uniformly from this range.
    pub n_i: (usize, usize),
    /// I range (log-spaced with jitter).
    pub i_range: (f64, f64),
    /// 1σ noise of μ and φ.
    pub sigma_mu: f64,
    pub sigma_phi: f64,
}

impl Default for Campaign {
    fn default() -> Self {
        Campaign {
            pressures: vec![1000.0, 2000.0, 4000.0],
            coatings_nm: vec![0.0, 50.0, 100.0, 150.0],
            sizes_mm: vec![0.8, 3.0],
            h_over_d: vec![6.0, 10.0, 16.0],
            n_i: (5, 15),
            i_range: (1e-3, 0.3),
            sigma_mu: 0.01,
            sigma_phi: 0.002,
        }
    }
}

/// Writes a synthetic campaign: noisy points with their true σ in `mu_err`, `phi_err`.
pub fn synth_rheology(
    hidden: Hidden,
    m: &TruthMaterial,
    c: &Campaign,
    seed: u64,
) -> Vec<RheoPoint> {
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    let mut curve = 0usize;
    for &d_mm in &c.sizes_mm {
        for &b_nm in &c.coatings_nm {
            for &p in &c.pressures {
                let d = d_mm * 1e-3;
                let b = b_nm * 1e-9;
                let h = c.h_over_d[(curve + (b_nm as usize / 50)) % c.h_over_d.len()] * d;
                curve += 1;
                let span = c.n_i.1 - c.n_i.0 + 1;
                let n = c.n_i.0 + (rng.next_u64() % span as u64) as usize;
                let (lo, hi) = (c.i_range.0.ln(), c.i_range.1.ln());
                for k in 0..n {
                    let frac = (k as f64 + 0.5 + 0.3 * (rng.uniform() - 0.5)) / n as f64;
                    let i = (lo + (hi - lo) * frac).exp();
                    let (mu, phi) = truth_point(p, i, b, d, h, hidden, m, &mut rng);
                    out.push(RheoPoint {
                        p,
                        i,
                        mu: mu + c.sigma_mu * rng.normal(),
                        phi: phi + c.sigma_phi * rng.normal(),
                        b,
                        d,
                        mu_err: c.sigma_mu,
                        phi_err: c.sigma_phi,
                        h: Some(h),
                        sample: Some(format!("d{d_mm}_b{b_nm}_P{p}")),
                        row: out.len() + 1,
                    });
                }
            }
        }
    }
    out
}

// ---------------------------------------------------------------- tribology truth

/// Hidden four-ball mechanisms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TriboHidden {
    None,
    /// Hydrodynamic (Stribeck) rise: μ gains k √(𝓛/𝓛*∞).
    StribeckRise {
        k: f64,
    },
    /// μ_p multiplied by (F_n / 0.1 N)^n.
    LoadDependence {
        n: f64,
    },
}

impl TriboHidden {
    pub fn from_name(name: &str, x: f64) -> Option<TriboHidden> {
        Some(match name {
            "none" => TriboHidden::None,
            "stribeck_rise" => TriboHidden::StribeckRise { k: x },
            "load_dependence" => TriboHidden::LoadDependence { n: x },
            _ => return None,
        })
    }
    pub fn name(&self) -> &'static str {
        match self {
            TriboHidden::None => "none",
            TriboHidden::StribeckRise { .. } => "stribeck_rise",
            TriboHidden::LoadDependence { .. } => "load_dependence",
        }
    }
    pub fn reported_value(&self) -> Option<f64> {
        match *self {
            TriboHidden::None => None,
            TriboHidden::StribeckRise { k } => Some(k),
            TriboHidden::LoadDependence { n } => Some(n),
        }
    }
    pub fn documented_strength(name: &str) -> Option<f64> {
        Some(match name {
            "stribeck_rise" => 0.008,
            "load_dependence" => 0.03,
            _ => return None,
        })
    }
}

/// The true four-ball material: measured values of Section 4 (μ_dry 0.11, μ_lub∞ 0.02, B 287 nm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriboMaterial {
    pub mu_dry: f64,
    pub mu_lub_inf: f64,
    pub b_scale: f64,
    /// 𝓛*∞ per grain size: (d in m, 𝓛*∞).
    pub l_star_inf: f64,
    pub delta_l: f64,
}

impl Default for TriboMaterial {
    fn default() -> Self {
        TriboMaterial {
            mu_dry: 0.11,
            mu_lub_inf: 0.02,
            b_scale: 287e-9,
            l_star_inf: 3e-9,
            delta_l: 0.9,
        }
    }
}

fn tribo_friction(l: f64, b: f64, m: &TriboMaterial) -> f64 {
    let lub = m.mu_lub_inf + (m.mu_dry - m.mu_lub_inf) / (b / m.b_scale).exp();
    let arg = ((m.mu_lub_inf - lub) / (m.mu_dry - m.mu_lub_inf)).max(-1.0 + 1e-15);
    let l_star = m.l_star_inf * (m.delta_l * 0.5 * ((1.0 + arg) / (1.0 - arg)).ln()).exp();
    0.5 * (m.mu_dry + lub) - 0.5 * (m.mu_dry - lub) * ((l / l_star).ln() / m.delta_l).tanh()
}

/// Noise-free four-ball friction at (F_n, V, b).
pub fn tribo_truth(f_n: f64, v: f64, b: f64, hidden: TriboHidden, m: &TriboMaterial) -> f64 {
    let l = ETA * v * b / f_n; // eq. (5)
    let base = if b > 0.0 {
        tribo_friction(l, b, m)
    } else {
        m.mu_dry
    };
    match hidden {
        TriboHidden::None => base,
        // A viscous film adds a shear force growing like the square root of the Hersey number.
        TriboHidden::StribeckRise { k } => base + k * (l / m.l_star_inf).sqrt(),
        TriboHidden::LoadDependence { n } => base * (f_n / 0.1).powf(n),
    }
}

/// A synthetic four-ball campaign (Section 4.1): d = 3 and 7 mm, b = 0–600 nm, load sweeps at
/// V = 1 mm/s and a velocity sweep at F_n = 0.1 N, μ_p noise 0.004.
pub fn synth_tribology(hidden: TriboHidden, m: &TriboMaterial, seed: u64) -> Vec<TriboPoint> {
    let mut rng = Rng::new(seed);
    let sigma = 0.004;
    let mut out = Vec::new();
    for d_mm in [3.0, 7.0] {
        for b_nm in [0.0, 100.0, 300.0, 600.0] {
            let mut conds: Vec<(f64, f64)> = (0..8)
                .map(|k| (0.01 * 10f64.powf(2.0 * k as f64 / 7.0), 1e-3))
                .collect();
            conds.extend((0..6).map(|k| (0.1, 1e-4 * 10f64.powf(2.0 * k as f64 / 5.0))));
            for (f_n, v) in conds {
                let f_n = f_n * (1.0 + 0.05 * (rng.uniform() - 0.5));
                let mu = tribo_truth(f_n, v, b_nm * 1e-9, hidden, m);
                out.push(TriboPoint {
                    f_n,
                    v,
                    b: b_nm * 1e-9,
                    d: d_mm * 1e-3,
                    mu_p: mu + sigma * rng.normal(),
                    mu_p_err: sigma,
                    sample: Some(format!("d{d_mm}_b{b_nm}")),
                    row: out.len() + 1,
                });
            }
        }
    }
    out
}
