//! OUT-OF-FAMILY synthetic flow curves: recordings whose hidden physics is written in functional
//! forms that none of the candidate models of `sweep diagnose` has, so that naming the right
//! mechanism on them tests the diagnosis and not a shared formula.
//!
//! This module owns the whole generator: the base material written anew (the friction law
//! eq. (6) with the transition point 𝓛* of eq. (7), not the substituted eq. (8), fed with the
//! dimensional lubrication number 𝓛 = η V b/F_n of eq. (5); a transition number 𝓛*∞ that grows
//! as the grains shrink and a width ΔL that drifts with size, Fig. 4c–d; a closure
//! μ_p → (μ_c, μ_d, I0, φ_c, φ_m) of exponential- or tanh-saturation shape whose five
//! parameters all move, including I0; eqs. (2)–(3)), per-sample batch offsets, six hidden
//! mechanisms (`none` and five physical ones, each in a form other than its candidate's), the
//! campaign designs ([`Design`] presets) and the record of every drawn parameter
//! ([`Campaign::truth`]). It imports nothing from the candidate models, from [`crate::truth`] or
//! from `sweep-physics`. Units are SI unless a name says otherwise (`_nm`, `_mm`, `_mN`).
//!
//! Each campaign uses three independent random streams derived from its seed: the base material
//! and the sampled conditions, the mechanism's parameters, and the noise. A `none` campaign is
//! therefore the same recording as any mechanism's campaign at strength 0 with the same seed, and
//! a seed fixes the same base material for every design (drawn before the conditions). A
//! mechanism's parameters are drawn from the ranges documented on its type and redrawn (at most
//! [`MAX_DRAWS`] times) until its largest noise-normalised effect lies in [`EFFECT_WINDOW`]
//! with every noise-free point inside μ ∈ [0.05, 1], φ ∈ [0.4, 0.7].

use std::collections::BTreeMap;

use crate::recordings::RheoPoint;
use crate::rng::Rng;

/// Viscosity of the non-reticulated PDMS (Pa s), Section 5.
const ETA: f64 = 0.75;
/// Intrinsic density of the glass grains (kg m⁻³), Section 2.
const RHO: f64 = 2500.0;
/// Dry and asymptotic lubricated contact friction used by the bulk model (Section 6).
const MU_DRY: f64 = 0.5;
const MU_LUB_INF: f64 = 0.05;
/// Reference grain size of the size laws (m).
const D_REF: f64 = 1e-3;
/// Reference inertial number of the rate-dependent wall slip.
const I_SLIP: f64 = 0.01;

fn uniform_in(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

fn log_uniform_in(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    uniform_in(rng, lo.ln(), hi.ln()).exp()
}

fn coin(rng: &mut Rng) -> bool {
    rng.uniform() < 0.5
}

// ------------------------------------------------------------------------------ mechanisms

/// The hidden mechanism of a campaign; names are those of the diagnosis library.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum OofMechanism {
    None,
    ContactDistribution,
    Cohesion,
    CoatingHeterogeneity,
    WallSlip,
    ParticleStiffness,
}

impl OofMechanism {
    pub const ALL: [OofMechanism; 6] = [
        OofMechanism::None,
        OofMechanism::ContactDistribution,
        OofMechanism::Cohesion,
        OofMechanism::CoatingHeterogeneity,
        OofMechanism::WallSlip,
        OofMechanism::ParticleStiffness,
    ];

    pub fn name(self) -> &'static str {
        match self {
            OofMechanism::None => "none",
            OofMechanism::ContactDistribution => "contact_distribution",
            OofMechanism::Cohesion => "cohesion",
            OofMechanism::CoatingHeterogeneity => "coating_heterogeneity",
            OofMechanism::WallSlip => "wall_slip",
            OofMechanism::ParticleStiffness => "particle_stiffness",
        }
    }

    pub fn from_name(s: &str) -> Option<OofMechanism> {
        OofMechanism::ALL.into_iter().find(|m| m.name() == s)
    }
}

// ------------------------------------------------------------------------------ base material

/// Shape of the closure weight w(μ_p), rising from 0 at μ_p = 0 to 1 at μ_p = μ_dry. Both are
/// linear at small μ_p (the candidates' sigmoid μ_p²/(μ_p² + K²) is quadratic there).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Saturation {
    /// w = (1 − e^{−μ_p/m0}) / (1 − e^{−μ_dry/m0}).
    Exponential,
    /// w = tanh(μ_p/m0) / tanh(μ_dry/m0).
    Tanh,
}

/// The true closure: each of (μ_c, μ_d, I0, φ_c, φ_m) moves from its frictionless value to its
/// dry value with the weight w(μ_p); μ_d − μ_c, I0 and φ_m − φ_c differ between the two ends.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosureTruth {
    pub form: Saturation,
    /// Friction scale m0 of the saturation (dimensionless), drawn in [0.08, 0.25].
    pub m0: f64,
    /// (μ_c, μ_d, I0, φ_c, φ_m) at μ_p = 0 and at μ_p = μ_dry.
    pub zero: [f64; 5],
    pub dry: [f64; 5],
}

impl ClosureTruth {
    /// Ranges: μ_c 0.12–0.17 (frictionless, Section 3: ≈ 0.15) and 0.36–0.42 (dry), μ_d − μ_c
    /// 0.25–0.35 at each end, I0 0.27–0.33 → 0.35–0.42, φ_c 0.635–0.645 → 0.575–0.59,
    /// φ_m − φ_c from −0.2 to −0.1 at each end.
    fn draw(rng: &mut Rng) -> ClosureTruth {
        let form = if coin(rng) {
            Saturation::Exponential
        } else {
            Saturation::Tanh
        };
        let m0 = uniform_in(rng, 0.08, 0.25);
        let mut end = |mu_c: (f64, f64), i0: (f64, f64), phi_c: (f64, f64)| {
            let mu_c = uniform_in(rng, mu_c.0, mu_c.1);
            let mu_d = mu_c + uniform_in(rng, 0.25, 0.35);
            let i0 = uniform_in(rng, i0.0, i0.1);
            let phi_c = uniform_in(rng, phi_c.0, phi_c.1);
            let phi_m = phi_c - uniform_in(rng, 0.1, 0.2);
            [mu_c, mu_d, i0, phi_c, phi_m]
        };
        let zero = end((0.12, 0.17), (0.27, 0.33), (0.635, 0.645));
        let dry = end((0.36, 0.42), (0.35, 0.42), (0.575, 0.59));
        ClosureTruth {
            form,
            m0,
            zero,
            dry,
        }
    }

    /// The weight w(μ_p) ∈ [0, 1].
    pub fn weight(&self, mu_p: f64) -> f64 {
        let x = mu_p.clamp(0.0, MU_DRY) / self.m0;
        let x_dry = MU_DRY / self.m0;
        match self.form {
            // (1 − e^{−x})/(1 − e^{−x_dry}), written with expm1 for small x.
            Saturation::Exponential => (-x).exp_m1() / (-x_dry).exp_m1(),
            Saturation::Tanh => x.tanh() / x_dry.tanh(),
        }
    }

    /// (μ_c, μ_d, I0, φ_c, φ_m) at contact friction μ_p.
    pub fn at(&self, mu_p: f64) -> [f64; 5] {
        let w = self.weight(mu_p);
        std::array::from_fn(|k| self.zero[k] + (self.dry[k] - self.zero[k]) * w)
    }
}

/// The true base material of a campaign.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseMaterial {
    /// 𝓛*∞ at d = 1 mm (dimensionless, eq. 7), log-uniform in [5e-8, 1e-6].
    pub l0: f64,
    /// Size exponent k of 𝓛*∞(d) = L0 (d/1 mm)^(−k), uniform in [1.5, 3] (Fig. 4c: 𝓛*∞ grows
    /// strongly as d shrinks).
    pub k: f64,
    /// ΔL at d = 1 mm, uniform in [0.7, 1.2], and its size coupling u, uniform in [−1, 1]:
    /// ΔL(d) = ΔL0 (1 + 0.1 u ln(d/1 mm)) (Fig. 4d: nearly constant).
    pub delta_l0: f64,
    pub delta_l_u: f64,
    /// Bulk coating scale B of eq. (4) (m), uniform in [40, 90] nm.
    pub b_scale: f64,
    pub closure: ClosureTruth,
}

impl BaseMaterial {
    pub fn draw(rng: &mut Rng) -> BaseMaterial {
        let l0 = log_uniform_in(rng, 5e-8, 1e-6);
        let k = uniform_in(rng, 1.5, 3.0);
        let delta_l0 = uniform_in(rng, 0.7, 1.2);
        let delta_l_u = uniform_in(rng, -1.0, 1.0);
        let b_scale = uniform_in(rng, 40e-9, 90e-9);
        let closure = ClosureTruth::draw(rng);
        BaseMaterial {
            l0,
            k,
            delta_l0,
            delta_l_u,
            b_scale,
            closure,
        }
    }

    /// 𝓛*∞ for grains of diameter d (m).
    pub fn l_star_inf(&self, d: f64) -> f64 {
        self.l0 * (d / D_REF).powf(-self.k)
    }

    /// Width ΔL of the transition (in ln 𝓛) for grains of diameter d (m).
    pub fn delta_l(&self, d: f64) -> f64 {
        self.delta_l0 * (1.0 + 0.1 * self.delta_l_u * (d / D_REF).ln())
    }

    /// eq. (4): the lubricated plateau μ_lub(b̃), b̃ = b/B, for a coating b (m).
    pub fn mu_lub(&self, b: f64) -> f64 {
        MU_LUB_INF + (MU_DRY - MU_LUB_INF) * (-b / self.b_scale).exp()
    }

    /// eq. (6) with 𝓛* of eq. (7): contact friction at ln 𝓛 for coating b (m) and size d (m).
    /// Uncoated contacts (b = 0) have μ_lub = μ_dry and so μ_p = μ_dry whatever 𝓛.
    pub fn mu_p_ln(&self, ln_l: f64, b: f64, d: f64) -> f64 {
        if b <= 0.0 {
            return MU_DRY;
        }
        let lub = self.mu_lub(b);
        // eq. (7): 𝓛* = 𝓛*∞ exp{ΔL artanh[(μ_lub∞ − μ_lub)/(μ_dry − μ_lub∞)]}; the argument
        // lies in (−1, 0] and tends to −1 as b → 0, where the law is flat at μ_dry anyway.
        let arg = ((MU_LUB_INF - lub) / (MU_DRY - MU_LUB_INF)).max(-1.0 + 1e-15);
        let dl = self.delta_l(d);
        let ln_l_star = self.l_star_inf(d).ln() + dl * arg.atanh();
        let t = ((ln_l - ln_l_star) / dl).tanh();
        0.5 * (MU_DRY + lub) - 0.5 * (MU_DRY - lub) * t
    }

    /// eqs. (2)–(3): μ and φ at inertial number I for contact friction μ_p.
    pub fn flow(&self, i: f64, mu_p: f64) -> (f64, f64) {
        let [mu_c, mu_d, i0, phi_c, phi_m] = self.closure.at(mu_p);
        let mu = mu_c + (mu_d - mu_c) / (1.0 + i0 / i);
        let phi = phi_c + (phi_m - phi_c) * i;
        (mu, phi)
    }

    fn record(&self, t: &mut BTreeMap<String, f64>) {
        let mut put = |k: &str, v: f64| t.insert(k.to_string(), v);
        put("L0", self.l0);
        put("k", self.k);
        put("delta_L0", self.delta_l0);
        put("delta_L_u", self.delta_l_u);
        put("B_nm", self.b_scale * 1e9);
        put(
            "closure_form",
            match self.closure.form {
                Saturation::Exponential => 0.0,
                Saturation::Tanh => 1.0,
            },
        );
        put("closure_m0", self.closure.m0);
        let names = ["mu_c", "mu_d", "I0", "phi_c", "phi_m"];
        for (k, n) in names.iter().enumerate() {
            put(&format!("{n}_frictionless"), self.closure.zero[k]);
            put(&format!("{n}_dry"), self.closure.dry[k]);
        }
    }
}

/// eq. (5) at the mean contact of Section 6: ln 𝓛̄ with 𝓛̄ = η V b/F_n, V = γ̇ d (m s⁻¹),
/// F_n = P d² (N), γ̇ = I √(P/ρ)/d (s⁻¹); P in Pa, b and d in m.
pub fn mean_ln_lubrication(p: f64, i: f64, b: f64, d: f64) -> f64 {
    let gdot = i * (p / RHO).sqrt() / d;
    let v = gdot * d;
    let f_n = p * d * d;
    (ETA * v * b / f_n).ln()
}

// ------------------------------------------------------------------ contact distribution

/// Shape of the spread of contact lubrication numbers about their median.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpreadShape {
    /// The shape of eq. (S2): 𝒫(𝓛) ∝ u/(1 + u^β), u = 𝓛/𝓛_max, β in [2.3, 3.2] (paper 2.65).
    /// Its tail is a power law (the mean of 𝓛 diverges for β < 3).
    S2 { beta: f64 },
    /// ln 𝓛 = ln 𝓛_median + s t with t Student-t of ν ∈ {3, 4, 5} degrees of freedom and
    /// s in [0.7, 1.4] (ln units).
    LogStudentT { nu: u32, scale: f64 },
}

/// Spread of contact 𝓛 whose typical value grows as I^q rather than as I: the median contact
/// has 𝓛_med = 𝓛̄ e^ε (I/I_ref)^(q−1) (for eq. S2, 𝓛_max = 𝓛̄ c (I/I_ref)^(q−1) with
/// c = e^ε/u_med, eq. S3 in the mean field's variables), and μ̄_p = ∫ μ_p 𝒫 d𝓛/∫ 𝒫 d𝓛 (eq. S1).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactSpread {
    pub shape: SpreadShape,
    /// Power q of I in the typical contact 𝓛, uniform in [0.4, 0.7] (eq. S3: q = 1/2).
    pub q: f64,
    /// ε = ln(𝓛_med/𝓛̄) at I = I_ref, uniform in [−0.5, 0.5]: a moderate shift.
    pub ln_shift: f64,
    /// Reference I: the geometric centre of the design's I range.
    pub i_ref: f64,
}

/// Grid of eq. (S2) in y = ln u: [−12, 40] with step 0.05 (the integrand is analytic in a strip
/// of half-width ~1 about the real axis, so the trapezoid error is ~e^{−2π/0.05}). The weight outside it is at most
/// e^{−24}/2 below and e^{(2−β)·40}/(β − 2) ≤ 2e-5 above (β ≥ 2.3), relative to a mass ≥ 1.06:
/// since μ_p is bounded, the truncation moves μ̄_p by < 1e-5, far below the noise.
const S2_GRID: (f64, f64, f64) = (-12.0, 40.0, 0.05);
/// Grid of the Student-t in v with t = sinh v: [−6.5, 6.5] (|t| ≤ 332), step 0.02; the mass
/// beyond |t| = 332 is < 1e-7 for ν ≥ 3.
const T_GRID: (f64, f64, f64) = (-6.5, 6.5, 0.02);

/// Trapezoid nodes (x, weight) on [lo, hi] with step h.
fn trapezoid(grid: (f64, f64, f64)) -> Vec<(f64, f64)> {
    let (lo, hi, h) = grid;
    let n = ((hi - lo) / h).round() as usize;
    (0..=n)
        .map(|j| {
            let end = j == 0 || j == n;
            (lo + j as f64 * h, if end { 0.5 * h } else { h })
        })
        .collect()
}

/// (y = ln u, weight of ∫ u/(1 + u^β) du) on the S2 grid: du = u dy, so the weight is
/// u²/(1 + u^β) dy.
fn s2_raw(beta: f64) -> Vec<(f64, f64)> {
    trapezoid(S2_GRID)
        .into_iter()
        .map(|(y, h)| (y, h * (2.0 * y).exp() / (1.0 + (beta * y).exp())))
        .collect()
}

/// ∫0^∞ u/(1 + u^β) du by the quadrature the generator uses; exact value (π/β)/sin(2π/β)
/// for β > 2 (≈ 1.70 at β = 2.65).
pub fn s2_mass(beta: f64) -> f64 {
    s2_raw(beta).iter().map(|(_, w)| w).sum()
}

/// Upper bound on the fraction of the S2 mass outside the quadrature grid.
pub fn s2_tail_bound(beta: f64) -> f64 {
    let exact = (std::f64::consts::PI / beta) / (2.0 * std::f64::consts::PI / beta).sin();
    let below = (2.0 * S2_GRID.0).exp() / 2.0;
    let above = ((2.0 - beta) * S2_GRID.1).exp() / (beta - 2.0);
    (below + above) / exact
}

/// Normalising constant Γ((ν+1)/2)/(√(νπ) Γ(ν/2)) of the Student-t for ν = 3, 4, 5.
fn student_t_constant(nu: u32) -> f64 {
    use std::f64::consts::PI;
    match nu {
        3 => 2.0 / (PI * 3f64.sqrt()),
        4 => 3.0 / 8.0,
        _ => 8.0 / (3.0 * PI * 5f64.sqrt()),
    }
}

/// (t, probability weight) of the Student-t quadrature, with its exact constant.
fn student_t_raw(nu: u32) -> Vec<(f64, f64)> {
    let c = student_t_constant(nu);
    let expo = -0.5 * (nu as f64 + 1.0);
    trapezoid(T_GRID)
        .into_iter()
        .map(|(v, h)| {
            let t = v.sinh();
            (t, h * v.cosh() * c * (1.0 + t * t / nu as f64).powf(expo))
        })
        .collect()
}

/// Total probability of the Student-t quadrature (≈ 1).
pub fn student_t_mass(nu: u32) -> f64 {
    student_t_raw(nu).iter().map(|(_, w)| w).sum()
}

/// Median of weighted nodes (linear interpolation of the cumulative weight).
fn weighted_median(nodes: &[(f64, f64)]) -> f64 {
    let total: f64 = nodes.iter().map(|(_, w)| w).sum();
    let mut acc = 0.0;
    for pair in nodes.windows(2) {
        let next = acc + pair[1].1;
        if next >= 0.5 * total {
            let f = ((0.5 * total - acc) / pair[1].1).clamp(0.0, 1.0);
            return pair[0].0 + f * (pair[1].0 - pair[0].0);
        }
        acc = next;
    }
    nodes.last().map_or(0.0, |n| n.0)
}

impl ContactSpread {
    fn draw(rng: &mut Rng, i_ref: f64) -> ContactSpread {
        let shape = if coin(rng) {
            SpreadShape::S2 {
                beta: uniform_in(rng, 2.3, 3.2),
            }
        } else {
            SpreadShape::LogStudentT {
                nu: 3 + (rng.next_u64() % 3) as u32,
                scale: uniform_in(rng, 0.7, 1.4),
            }
        };
        ContactSpread {
            shape,
            q: uniform_in(rng, 0.4, 0.7),
            ln_shift: uniform_in(rng, -0.5, 0.5),
            i_ref,
        }
    }

    /// Nodes (z, w): z = ln 𝓛 − ln 𝓛_med of a contact, probability weights summing to 1.
    pub fn nodes(&self) -> Vec<(f64, f64)> {
        let raw = match self.shape {
            SpreadShape::S2 { beta } => s2_raw(beta),
            SpreadShape::LogStudentT { nu, scale } => student_t_raw(nu)
                .into_iter()
                .map(|(t, w)| (scale * t, w))
                .collect(),
        };
        let med = weighted_median(&raw);
        let total: f64 = raw.iter().map(|(_, w)| w).sum();
        raw.into_iter().map(|(y, w)| (y - med, w / total)).collect()
    }

    /// ln(𝓛_med/𝓛̄) at inertial number I: ε + (q − 1) ln(I/I_ref).
    pub fn centre(&self, i: f64) -> f64 {
        self.ln_shift + (self.q - 1.0) * (i / self.i_ref).ln()
    }

    fn record(&self, t: &mut BTreeMap<String, f64>) {
        let nodes = self.nodes();
        let m1: f64 = nodes.iter().map(|(z, w)| w * z).sum();
        let m2: f64 = nodes.iter().map(|(z, w)| w * (z - m1).powi(2)).sum();
        t.insert("q".into(), self.q);
        t.insert("ln_shift".into(), self.ln_shift);
        t.insert("I_ref".into(), self.i_ref);
        t.insert("sd_lnL".into(), m2.sqrt());
        match self.shape {
            SpreadShape::S2 { beta } => {
                let med = weighted_median(&s2_raw(beta));
                t.insert("spread_shape".into(), 0.0);
                t.insert("beta".into(), beta);
                t.insert("c".into(), (self.ln_shift - med).exp());
                t.insert("tail_mass_bound".into(), s2_tail_bound(beta));
            }
            SpreadShape::LogStudentT { nu, scale } => {
                t.insert("spread_shape".into(), 1.0);
                t.insert("nu".into(), nu as f64);
                t.insert("scale_ln".into(), scale);
                t.insert("tail_mass_bound".into(), (1.0 - student_t_mass(nu)).abs());
            }
        }
    }
}

// ------------------------------------------------------------------------------- cohesion

/// Rognon-like cohesion (EPL 74, 644, 2006): with the cohesion number C = F_c/(P d²), weak
/// cohesion loosens the packing while the friction barely moves, and stronger cohesion raises
/// the friction: μ = μ_b + a_μ C²/(C + C0), φ = φ_b − a_φ C/(1 + C/C1). The pull-off force is
/// F_c = [F_coat b/(b + B_c) + F_0] (d/1 mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Cohesion {
    /// Coating part of F_c at d = 1 mm and b ≫ B_c (N).
    pub f_coat: f64,
    /// Coating-independent part (van der Waals, capillary) at d = 1 mm (N): 0 in half of the
    /// campaigns, else 0.2–1 × F_coat.
    pub f_0: f64,
    /// Coating scale B_c of the adhesion (m), uniform in [50, 150] nm.
    pub b_c: f64,
    /// Friction coupling a_μ in [0.2, 1.0] and onset C0 in [0.02, 0.1].
    pub a_mu: f64,
    pub c0: f64,
    /// Packing coupling a_φ in [0.05, 0.3] and saturation C1 in [0.05, 0.3] (the candidate's
    /// linear φ (1 − ½ C) would be a_φ ≈ 0.3 without saturation).
    pub a_phi: f64,
    pub c1: f64,
}

impl Cohesion {
    /// F_coat is set so that C at the lowest pressure, smallest grains and thickest coating is
    /// C_max, uniform in [0.06, 0.3].
    fn draw(rng: &mut Rng, cond: &Conditions) -> (Cohesion, f64) {
        let c_max = uniform_in(rng, 0.06, 0.3);
        let share0 = if coin(rng) {
            0.0
        } else {
            uniform_in(rng, 0.2, 1.0)
        };
        let b_c = uniform_in(rng, 50e-9, 150e-9);
        let a_mu = uniform_in(rng, 0.2, 1.0);
        let c0 = uniform_in(rng, 0.02, 0.1);
        let a_phi = uniform_in(rng, 0.05, 0.3);
        let c1 = uniform_in(rng, 0.05, 0.3);
        let (d, p, b) = (cond.d_min, cond.p_min, cond.b_max);
        let f_coat = c_max * p * d * d / ((d / D_REF) * (b / (b + b_c) + share0));
        let coh = Cohesion {
            f_coat,
            f_0: share0 * f_coat,
            b_c,
            a_mu,
            c0,
            a_phi,
            c1,
        };
        (coh, c_max)
    }

    /// Pull-off force F_c (N) for coating b and size d (m).
    pub fn force(&self, b: f64, d: f64) -> f64 {
        (self.f_coat * b / (b + self.b_c) + self.f_0) * (d / D_REF)
    }

    /// μ, φ with cohesion number C.
    fn apply(&self, mu: f64, phi: f64, c: f64) -> (f64, f64) {
        let mu = mu + self.a_mu * c * c / (c + self.c0);
        let phi = phi - self.a_phi * c / (1.0 + c / self.c1);
        (mu, phi)
    }

    fn record(&self, c_max: f64, t: &mut BTreeMap<String, f64>) {
        t.insert("F_c_mN".into(), (self.f_coat + self.f_0) * 1e3);
        t.insert("F_c_coating_mN".into(), self.f_coat * 1e3);
        t.insert("F_c0_mN".into(), self.f_0 * 1e3);
        t.insert("B_c_nm".into(), self.b_c * 1e9);
        t.insert("a_mu".into(), self.a_mu);
        t.insert("C0".into(), self.c0);
        t.insert("a_phi".into(), self.a_phi);
        t.insert("C1".into(), self.c1);
        t.insert("C_max".into(), c_max);
    }
}

// ------------------------------------------------------------------ coating heterogeneity

/// Spread of the coating thickness over grains, mean b kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ThicknessSpread {
    /// Gamma distribution of b_j/b with mean 1 and coefficient of variation cv in [0.6, 1.2].
    Gamma { cv: f64 },
    /// A fraction f in [0.2, 0.5] of nearly uncoated grains (b_j = r b, r in [0, 0.1]), the
    /// rest thicker, b_j = b (1 − f r)/(1 − f).
    Bimodal { f_thin: f64, r_thin: f64 },
}

/// Nodes of the gamma distribution of x = b_j/b (shape k = 1/cv², mean 1) by the trapezoid in
/// y = ln x, where the density is ∝ exp(k (1 + y − e^y)) (1 at its mode y = 0, so no underflow
/// at large k); the grid spans 40/k + 8/√k below (left decay rate k) and ln(1 + 40/k) + 8/√k
/// above (double-exponential decay).
fn gamma_nodes(cv: f64) -> Vec<(f64, f64)> {
    if cv < 1e-9 {
        return vec![(1.0, 1.0)];
    }
    let k = 1.0 / (cv * cv);
    let lo = -(40.0 / k + 8.0 / k.sqrt());
    let hi = (1.0 + 40.0 / k).ln() + 8.0 / k.sqrt();
    let n = 800;
    let h = (hi - lo) / n as f64;
    let raw: Vec<(f64, f64)> = (0..=n)
        .map(|j| {
            let y = lo + j as f64 * h;
            let end = if j == 0 || j == n { 0.5 } else { 1.0 };
            (y.exp(), end * h * (k * (1.0 + y - y.exp())).exp())
        })
        .collect();
    let total: f64 = raw.iter().map(|(_, w)| w).sum();
    raw.into_iter().map(|(x, w)| (x, w / total)).collect()
}

impl ThicknessSpread {
    fn draw(rng: &mut Rng) -> ThicknessSpread {
        if coin(rng) {
            ThicknessSpread::Gamma {
                cv: uniform_in(rng, 0.6, 1.2),
            }
        } else {
            ThicknessSpread::Bimodal {
                f_thin: uniform_in(rng, 0.2, 0.5),
                r_thin: uniform_in(rng, 0.0, 0.1),
            }
        }
    }

    /// Nodes (x = b_j/b, weight) at a strength s (cv → s cv, f → s f), weights summing to 1.
    pub fn nodes(&self, strength: f64) -> Vec<(f64, f64)> {
        match *self {
            ThicknessSpread::Gamma { cv } => gamma_nodes(cv * strength),
            ThicknessSpread::Bimodal { f_thin, r_thin } => {
                let f = (f_thin * strength).clamp(0.0, 0.99);
                vec![(r_thin, f), ((1.0 - f * r_thin) / (1.0 - f), 1.0 - f)]
            }
        }
    }

    /// Coefficient of variation of the grain thickness.
    pub fn cv(&self) -> f64 {
        match *self {
            ThicknessSpread::Gamma { cv } => cv,
            // Var = f (1 − r)²/(1 − f) for the two-point mixture of mean 1.
            ThicknessSpread::Bimodal { f_thin, r_thin } => {
                (1.0 - r_thin) * (f_thin / (1.0 - f_thin)).sqrt()
            }
        }
    }

    fn record(&self, t: &mut BTreeMap<String, f64>) {
        let cv = self.cv();
        t.insert("cv".into(), cv);
        // Log-width of the lognormal with the same cv, for comparison with σ_b.
        t.insert("sigma_b_equiv".into(), (1.0 + cv * cv).ln().sqrt());
        match *self {
            ThicknessSpread::Gamma { .. } => {
                t.insert("thickness_shape".into(), 0.0);
            }
            ThicknessSpread::Bimodal { f_thin, r_thin } => {
                t.insert("thickness_shape".into(), 1.0);
                t.insert("f_thin".into(), f_thin);
                t.insert("r_thin".into(), r_thin);
            }
        }
    }
}

// ------------------------------------------------------------------------------ wall slip

/// How the slip at each plate depends on the bulk inertial number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SlipLaw {
    /// u_s = s_w d γ̇ (I/0.01)^n, n in [0.2, 0.6].
    Power { n: f64 },
    /// u_s = s_w d γ̇ / (1 + (I_th/I)^m): slip that appears above a rate threshold I_th in
    /// [0.01, 0.05], with sharpness m in [1.5, 3].
    Threshold { i_th: f64, m: f64 },
}

/// Slip at the two rough plates: U = γ̇ h + 2 u_s, so the bulk shears at γ̇ = (U − 2 u_s)/h.
#[derive(Clone, Debug, PartialEq)]
pub struct WallSlip {
    /// Slip coefficient s_w (grain diameters per plate at the reference rate).
    pub s_w: f64,
    pub law: SlipLaw,
}

impl WallSlip {
    /// s_w is set so that the bulk I at the thinnest layer is a fraction D (uniform in
    /// [0.15, 0.4]) below the nominal one at the top of the design's I range.
    fn draw(rng: &mut Rng, design: &Design) -> (WallSlip, f64) {
        let law = if coin(rng) {
            SlipLaw::Power {
                n: uniform_in(rng, 0.2, 0.6),
            }
        } else {
            SlipLaw::Threshold {
                i_th: log_uniform_in(rng, 0.01, 0.05),
                m: uniform_in(rng, 1.5, 3.0),
            }
        };
        let drop = uniform_in(rng, 0.15, 0.4);
        let hd_min = design
            .h_over_d
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let unit = WallSlip { s_w: 1.0, law };
        // I_nom/I = 1 + 2 s_w (d/h) g(I) = 1/(1 − D) at bulk I = I_hi.
        let g = unit.rate_factor(design.i_range.1);
        let s_w = 0.5 * hd_min * (drop / (1.0 - drop)) / g;
        (WallSlip { s_w, law }, drop)
    }

    /// g(I): slip per unit s_w and per unit d γ̇ at bulk inertial number I.
    pub fn rate_factor(&self, i: f64) -> f64 {
        match self.law {
            SlipLaw::Power { n } => (i / I_SLIP).powf(n),
            SlipLaw::Threshold { i_th, m } => 1.0 / (1.0 + (i_th / i).powf(m)),
        }
    }

    /// Bulk I from the nominal I_nom = U d/(h √(P/ρ)) for a layer of h/d grain diameters:
    /// dividing U = γ̇ h + 2 s d γ̇ g(I) by h √(P/ρ)/d gives I_nom = I (1 + 2 s (d/h) g(I)),
    /// increasing in I, solved by bisection in ln I. `strength` scales s_w.
    pub fn bulk_inertial_number(&self, i_nom: f64, h_over_d: f64, strength: f64) -> f64 {
        let a = 2.0 * self.s_w * strength / h_over_d;
        if a <= 0.0 {
            return i_nom;
        }
        let excess = |i: f64| i * (1.0 + a * self.rate_factor(i)) - i_nom;
        let (mut lo, mut hi) = ((i_nom * 1e-6).ln(), i_nom.ln());
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if excess(mid.exp()) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        (0.5 * (lo + hi)).exp()
    }

    fn record(&self, drop: f64, i_ref: f64, t: &mut BTreeMap<String, f64>) {
        t.insert("s_w".into(), self.s_w);
        t.insert("drop_at_top".into(), drop);
        // The total slip length (both plates, in d) of a constant-slip model at I_ref.
        t.insert(
            "s_wall_equiv_at_I_ref".into(),
            2.0 * self.s_w * self.rate_factor(i_ref),
        );
        match self.law {
            SlipLaw::Power { n } => {
                t.insert("slip_law".into(), 0.0);
                t.insert("n_slip".into(), n);
            }
            SlipLaw::Threshold { i_th, m } => {
                t.insert("slip_law".into(), 1.0);
                t.insert("I_th".into(), i_th);
                t.insert("m_slip".into(), m);
            }
        }
    }
}

// ----------------------------------------------------------------------- soft grains

/// Soft grains: φ = φ_b (1 + c_φ (P/E)^{2/3}) (Hertz overlap ∝ (P/E)^{2/3} densifies the
/// packing) and μ = μ_b (1 − c_μ (P/E)^{1/2}) (compliant contacts lower the friction with a
/// different power).
#[derive(Clone, Debug, PartialEq)]
pub struct SoftGrains {
    /// Young's modulus E (Pa), such that P_max/E is log-uniform in [1.5e-4, 4e-4].
    pub e: f64,
    /// c_φ uniform in [2, 4], c_μ uniform in [0.5, 1.5].
    pub c_phi: f64,
    pub c_mu: f64,
}

impl SoftGrains {
    fn draw(rng: &mut Rng, cond: &Conditions) -> SoftGrains {
        let ratio = log_uniform_in(rng, 1.5e-4, 4e-4);
        SoftGrains {
            e: cond.p_max / ratio,
            c_phi: uniform_in(rng, 2.0, 4.0),
            c_mu: uniform_in(rng, 0.5, 1.5),
        }
    }

    /// μ, φ at pressure P (Pa); `strength` scales the compliance 1/E.
    fn apply(&self, mu: f64, phi: f64, p: f64, strength: f64) -> (f64, f64) {
        let x = strength * p / self.e;
        (
            mu * (1.0 - self.c_mu * x.sqrt()),
            phi * (1.0 + self.c_phi * x.powf(2.0 / 3.0)),
        )
    }

    fn record(&self, p_max: f64, t: &mut BTreeMap<String, f64>) {
        t.insert("E_Pa".into(), self.e);
        t.insert("c_phi".into(), self.c_phi);
        t.insert("c_mu".into(), self.c_mu);
        t.insert("P_over_E_max".into(), p_max / self.e);
        // The modulus at which a φ swelling of 3 (P/E')^{2/3} equals c_φ (P/E)^{2/3}.
        t.insert("E_equiv_Pa".into(), self.e * (3.0 / self.c_phi).powf(1.5));
    }
}

/// The drawn hidden physics of one campaign.
#[derive(Clone, Debug, PartialEq)]
pub enum HiddenPhysics {
    None,
    ContactDistribution(ContactSpread),
    Cohesion(Cohesion),
    CoatingHeterogeneity(ThicknessSpread),
    WallSlip(WallSlip),
    ParticleStiffness(SoftGrains),
}

impl HiddenPhysics {
    /// Draws the mechanism's parameters and records them (with derived values) in `t`.
    fn draw(
        mech: OofMechanism,
        design: &Design,
        cond: &Conditions,
        rng: &mut Rng,
        t: &mut BTreeMap<String, f64>,
    ) -> HiddenPhysics {
        match mech {
            OofMechanism::None => HiddenPhysics::None,
            OofMechanism::ContactDistribution => {
                let s = ContactSpread::draw(rng, design.i_ref());
                s.record(t);
                HiddenPhysics::ContactDistribution(s)
            }
            OofMechanism::Cohesion => {
                let (c, c_max) = Cohesion::draw(rng, cond);
                c.record(c_max, t);
                HiddenPhysics::Cohesion(c)
            }
            OofMechanism::CoatingHeterogeneity => {
                let s = ThicknessSpread::draw(rng);
                s.record(t);
                HiddenPhysics::CoatingHeterogeneity(s)
            }
            OofMechanism::WallSlip => {
                let (w, drop) = WallSlip::draw(rng, design);
                w.record(drop, design.i_ref(), t);
                HiddenPhysics::WallSlip(w)
            }
            OofMechanism::ParticleStiffness => {
                let s = SoftGrains::draw(rng, cond);
                s.record(cond.p_max, t);
                HiddenPhysics::ParticleStiffness(s)
            }
        }
    }
}

/// Noise-free μ, φ of the base material with the hidden physics at a given strength (1 = as
/// drawn, 0 = the base alone). Spread nodes are computed once per campaign.
struct Evaluator<'a> {
    base: &'a BaseMaterial,
    hidden: &'a HiddenPhysics,
    strength: f64,
    nodes: Vec<(f64, f64)>,
}

impl<'a> Evaluator<'a> {
    fn new(base: &'a BaseMaterial, hidden: &'a HiddenPhysics, strength: f64) -> Evaluator<'a> {
        let nodes = match hidden {
            HiddenPhysics::ContactDistribution(s) => s.nodes(),
            HiddenPhysics::CoatingHeterogeneity(s) => s.nodes(strength),
            _ => Vec::new(),
        };
        Evaluator {
            base,
            hidden,
            strength,
            nodes,
        }
    }

    /// Contact friction at bulk I, pressure P (Pa), coating b and size d (m).
    fn mu_p(&self, p: f64, i: f64, b: f64, d: f64) -> f64 {
        if b <= 0.0 {
            return MU_DRY;
        }
        let ln_bar = mean_ln_lubrication(p, i, b, d);
        match self.hidden {
            // eq. (S1): each contact's ln 𝓛 sits at ln 𝓛̄ + s (centre + z).
            HiddenPhysics::ContactDistribution(sp) => {
                let c = sp.centre(i);
                self.nodes
                    .iter()
                    .map(|(z, w)| w * self.base.mu_p_ln(ln_bar + self.strength * (c + z), b, d))
                    .sum()
            }
            // Each grain's thickness x b sets its 𝓛 (∝ b, eq. 5) and its plateau (eq. 4).
            HiddenPhysics::CoatingHeterogeneity(_) => self
                .nodes
                .iter()
                .map(|(x, w)| w * self.base.mu_p_ln(ln_bar + x.ln(), x * b, d))
                .sum(),
            _ => self.base.mu_p_ln(ln_bar, b, d),
        }
    }

    /// μ, φ at nominal I, pressure P (Pa), coating b, size d and layer thickness h (m).
    fn point(&self, p: f64, i_nom: f64, b: f64, d: f64, h: f64) -> (f64, f64) {
        let i = match self.hidden {
            HiddenPhysics::WallSlip(w) => w.bulk_inertial_number(i_nom, h / d, self.strength),
            _ => i_nom,
        };
        let (mu, phi) = self.base.flow(i, self.mu_p(p, i, b, d));
        match self.hidden {
            HiddenPhysics::Cohesion(c) => {
                let number = self.strength * c.force(b, d) / (p * d * d);
                c.apply(mu, phi, number)
            }
            HiddenPhysics::ParticleStiffness(s) => s.apply(mu, phi, p, self.strength),
            _ => (mu, phi),
        }
    }
}

// ---------------------------------------------------------------------------- campaigns

/// Whether a campaign's recordings carry the `mu_err`, `phi_err` columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorColumns {
    Always,
    Never,
    /// On even seeds only.
    Alternate,
}

/// How a campaign is sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    pub name: String,
    /// Grain diameters (mm).
    pub sizes_mm: Vec<f64>,
    /// Coatings (nm) from which `n_coated` are drawn per campaign; uncoated grains are always
    /// added.
    pub coating_pool_nm: Vec<f64>,
    pub n_coated: usize,
    /// Pressures: `n_pressures` stratified log-uniformly over this range (Pa), rounded to 10 Pa.
    pub pressure_range: (f64, f64),
    pub n_pressures: usize,
    /// Points per curve, drawn uniformly in this inclusive range.
    pub n_i: (usize, usize),
    /// I range: log-spaced with jitter.
    pub i_range: (f64, f64),
    /// h/d of the layers, assigned to curves in rotation.
    pub h_over_d: Vec<f64>,
    /// 1σ noise of μ and φ.
    pub sigma_mu: f64,
    pub sigma_phi: f64,
    /// 1σ of the per-sample (d, b) systematic offsets of μ and φ.
    pub offset_mu: f64,
    pub offset_phi: f64,
    pub errors: ErrorColumns,
}

impl Design {
    /// Like the paper's Section 3: d = 0.8 and 3.0 mm, uncoated plus 3 of {35, 55, 101, 150}
    /// nm, 4 pressures in 1100–4100 Pa, 9–11 I per curve in [3e-3, 0.3], h/d ∈ {6, 10, 16},
    /// σ_μ = 0.008, σ_φ = 0.002, no batch offsets, error columns on alternate seeds.
    pub fn paper_like() -> Design {
        Design {
            name: "paper_like".into(),
            sizes_mm: vec![0.8, 3.0],
            coating_pool_nm: vec![35.0, 55.0, 101.0, 150.0],
            n_coated: 3,
            pressure_range: (1100.0, 4100.0),
            n_pressures: 4,
            n_i: (9, 11),
            i_range: (3e-3, 0.3),
            h_over_d: vec![6.0, 10.0, 16.0],
            sigma_mu: 0.008,
            sigma_phi: 0.002,
            offset_mu: 0.0,
            offset_phi: 0.0,
            errors: ErrorColumns::Alternate,
        }
    }

    /// Like a laboratory campaign: three sizes (0.5, 1.0, 3.0 mm), batch offsets
    /// (σ_off,μ = 0.006, σ_off,φ = 0.002 per (d, b) sample), no error columns.
    pub fn lab_like() -> Design {
        Design {
            name: "lab_like".into(),
            sizes_mm: vec![0.5, 1.0, 3.0],
            offset_mu: 0.006,
            offset_phi: 0.002,
            errors: ErrorColumns::Never,
            ..Design::paper_like()
        }
    }

    /// A small campaign: 2 sizes × (uncoated + 2 coatings) × 3 pressures × 8 I = 144 points.
    pub fn small() -> Design {
        Design {
            name: "small".into(),
            n_coated: 2,
            n_pressures: 3,
            n_i: (8, 8),
            ..Design::paper_like()
        }
    }

    pub fn presets() -> [Design; 3] {
        [Design::paper_like(), Design::lab_like(), Design::small()]
    }

    /// Geometric centre of the I range.
    pub fn i_ref(&self) -> f64 {
        (self.i_range.0 * self.i_range.1).sqrt()
    }
}

/// One flow curve's conditions: size, coating, layer thickness (m), pressure (Pa), nominal I.
#[derive(Clone, Debug)]
struct Curve {
    /// The (d, b) batch, e.g. `d0.8mm_b55nm`.
    label: String,
    d: f64,
    b: f64,
    h: f64,
    p: f64,
    i: Vec<f64>,
}

/// The sampled conditions of a campaign.
#[derive(Clone, Debug)]
struct Conditions {
    curves: Vec<Curve>,
    d_min: f64,
    p_min: f64,
    p_max: f64,
    b_max: f64,
}

/// `n` distinct values of `pool` in random order, returned sorted.
fn choose(pool: &[f64], n: usize, rng: &mut Rng) -> Vec<f64> {
    let mut v = pool.to_vec();
    for k in 0..n.min(v.len()) {
        let j = k + (rng.next_u64() % (v.len() - k) as u64) as usize;
        v.swap(k, j);
    }
    v.truncate(n);
    v.sort_by(f64::total_cmp);
    v
}

/// Samples coatings, pressures, layer thicknesses and the I of every curve.
fn draw_conditions(design: &Design, rng: &mut Rng) -> Conditions {
    let mut coatings = vec![0.0];
    coatings.extend(choose(&design.coating_pool_nm, design.n_coated, rng));
    let (pl, ph) = (design.pressure_range.0.ln(), design.pressure_range.1.ln());
    let n_p = design.n_pressures;
    let pressures: Vec<f64> = (0..n_p)
        .map(|k| {
            let frac = (k as f64 + rng.uniform()) / n_p as f64;
            ((pl + (ph - pl) * frac).exp() / 10.0).round() * 10.0
        })
        .collect();
    let (il, ih) = (design.i_range.0.ln(), design.i_range.1.ln());
    let mut curves = Vec::new();
    for &d_mm in &design.sizes_mm {
        for &b_nm in &coatings {
            for &p in &pressures {
                let hd = design.h_over_d[curves.len() % design.h_over_d.len()];
                let span = (design.n_i.1 - design.n_i.0 + 1) as u64;
                let n = design.n_i.0 + (rng.next_u64() % span) as usize;
                let i = (0..n)
                    .map(|k| {
                        let frac = (k as f64 + 0.5 + 0.6 * (rng.uniform() - 0.5)) / n as f64;
                        (il + (ih - il) * frac).exp()
                    })
                    .collect();
                let d = d_mm * 1e-3;
                curves.push(Curve {
                    label: format!("d{d_mm}mm_b{b_nm}nm"),
                    d,
                    b: b_nm * 1e-9,
                    h: hd * d,
                    p,
                    i,
                });
            }
        }
    }
    let lowest = |f: fn(&Curve) -> f64| curves.iter().map(f).fold(f64::INFINITY, f64::min);
    let highest = |f: fn(&Curve) -> f64| curves.iter().map(f).fold(0.0, f64::max);
    Conditions {
        d_min: lowest(|c| c.d),
        p_min: lowest(|c| c.p),
        p_max: highest(|c| c.p),
        b_max: highest(|c| c.b),
        curves,
    }
}

/// A synthetic campaign: the recordings and every drawn parameter.
#[derive(Clone, Debug)]
pub struct Campaign {
    pub mechanism: OofMechanism,
    pub design: String,
    pub seed: u64,
    /// Points with `h`, a (d, b) `sample` label and 1-based `row`; `mu_err`, `phi_err` are the
    /// true σ when `with_errors`, else NaN (to be estimated from the scatter).
    pub points: Vec<RheoPoint>,
    pub with_errors: bool,
    /// The drawn parameters: base material (`L0`, `k`, `delta_L0`, `B_nm`, closure), noise
    /// (`sigma_mu`, ...), `strength`, and the mechanism's own (e.g. `F_c_mN`, `E_Pa`).
    pub truth: BTreeMap<String, f64>,
}

impl Campaign {
    /// The true value of the parameter the diagnosis reports for this mechanism, where it is
    /// meant to be covered by the reported 95 % interval: F_c (mN, d = 1 mm, b ≫ B) for
    /// cohesion, E (Pa) for particle stiffness.
    pub fn reported_truth(&self) -> Option<(&'static str, f64)> {
        let key = match self.mechanism {
            OofMechanism::Cohesion => "F_c_mN",
            OofMechanism::ParticleStiffness => "E_Pa",
            _ => return None,
        };
        self.truth.get(key).map(|v| (key, *v))
    }
}

/// The campaign of `mech` on `design` with seed `seed`, mechanism at its drawn strength.
pub fn campaign(mech: OofMechanism, design: &Design, seed: u64) -> Campaign {
    build(mech, design, seed, 1.0, true)
}

/// As [`campaign`] with the mechanism's effect scaled by `strength` (0: the base alone, the
/// same recording as the `none` campaign of that seed).
pub fn campaign_at(mech: OofMechanism, design: &Design, seed: u64, strength: f64) -> Campaign {
    build(mech, design, seed, strength, true)
}

/// The same conditions without noise or batch offsets (the truth itself).
pub fn noise_free(mech: OofMechanism, design: &Design, seed: u64, strength: f64) -> Campaign {
    build(mech, design, seed, strength, false)
}

fn build(mech: OofMechanism, design: &Design, seed: u64, strength: f64, noisy: bool) -> Campaign {
    let mut master = Rng::new(seed);
    let mut base_rng = Rng::new(master.next_u64());
    let mut mech_rng = Rng::new(master.next_u64());
    let mut noise_rng = Rng::new(master.next_u64());
    let base = BaseMaterial::draw(&mut base_rng);
    let cond = draw_conditions(design, &mut base_rng);
    let mut truth = BTreeMap::new();
    base.record(&mut truth);
    let base_vals = truth_values(&cond, &Evaluator::new(&base, &HiddenPhysics::None, 0.0));
    let (hidden, mech_truth) =
        draw_detectable(mech, design, &cond, &base, &base_vals, &mut mech_rng);
    truth.extend(mech_truth);
    truth.insert("strength".into(), strength);
    truth.insert("sigma_mu".into(), design.sigma_mu);
    truth.insert("sigma_phi".into(), design.sigma_phi);
    truth.insert("offset_sigma_mu".into(), design.offset_mu);
    truth.insert("offset_sigma_phi".into(), design.offset_phi);
    let with_errors = match design.errors {
        ErrorColumns::Always => true,
        ErrorColumns::Never => false,
        ErrorColumns::Alternate => seed.is_multiple_of(2),
    };
    let vals = truth_values(&cond, &Evaluator::new(&base, &hidden, strength));
    let points = record_points(design, &cond, &vals, &mut noise_rng, noisy, with_errors);
    Campaign {
        mechanism: mech,
        design: design.name.clone(),
        seed,
        points,
        with_errors,
        truth,
    }
}

/// The largest noise-normalised effect max(|Δμ|/σ_μ, |Δφ|/σ_φ) that a mechanism is drawn to
/// make somewhere in the campaign: detectable, and not so strong that any candidate would do.
pub const EFFECT_WINDOW: (f64, f64) = (3.0, 12.0);
/// Draws of the mechanism's parameters tried before keeping the one closest to the window.
pub const MAX_DRAWS: usize = 50;
/// Physical bounds every noise-free point must respect.
const MU_BOUNDS: (f64, f64) = (0.05, 1.0);
const PHI_BOUNDS: (f64, f64) = (0.4, 0.7);

/// Noise-free μ, φ at every recorded condition, in point order.
fn truth_values(cond: &Conditions, eval: &Evaluator<'_>) -> Vec<(f64, f64)> {
    cond.curves
        .iter()
        .flat_map(|c| c.i.iter().map(|&i| eval.point(c.p, i, c.b, c.d, c.h)))
        .collect()
}

/// Largest noise-normalised difference, or infinity if a point leaves the physical bounds.
fn largest_effect(design: &Design, base: &[(f64, f64)], with: &[(f64, f64)]) -> f64 {
    let mut big: f64 = 0.0;
    for (b, w) in base.iter().zip(with) {
        let inside = (MU_BOUNDS.0..=MU_BOUNDS.1).contains(&w.0)
            && (PHI_BOUNDS.0..=PHI_BOUNDS.1).contains(&w.1);
        if !inside {
            return f64::INFINITY;
        }
        big = big
            .max((w.0 - b.0).abs() / design.sigma_mu)
            .max((w.1 - b.1).abs() / design.sigma_phi);
    }
    big
}

/// Draws the mechanism's parameters from their documented ranges, redrawing (at most
/// [`MAX_DRAWS`] times) until the largest effect lies in [`EFFECT_WINDOW`]; otherwise keeps the
/// draw closest to it. Records `effect_sigma` and `draws` with the parameters.
fn draw_detectable(
    mech: OofMechanism,
    design: &Design,
    cond: &Conditions,
    base: &BaseMaterial,
    base_vals: &[(f64, f64)],
    rng: &mut Rng,
) -> (HiddenPhysics, BTreeMap<String, f64>) {
    let mut best: Option<(f64, HiddenPhysics, BTreeMap<String, f64>)> = None;
    for draw in 1..=MAX_DRAWS {
        let mut t = BTreeMap::new();
        let hidden = HiddenPhysics::draw(mech, design, cond, rng, &mut t);
        if hidden == HiddenPhysics::None {
            return (hidden, t);
        }
        let vals = truth_values(cond, &Evaluator::new(base, &hidden, 1.0));
        let effect = largest_effect(design, base_vals, &vals);
        t.insert("effect_sigma".into(), effect);
        t.insert("draws".into(), draw as f64);
        let miss = (EFFECT_WINDOW.0 - effect)
            .max(effect - EFFECT_WINDOW.1)
            .max(0.0);
        if miss == 0.0 {
            return (hidden, t);
        }
        if best.as_ref().is_none_or(|b| miss < b.0) {
            best = Some((miss, hidden, t));
        }
    }
    let (_, hidden, mut t) = best.expect("at least one draw");
    t.insert("draws".into(), MAX_DRAWS as f64);
    (hidden, t)
}

/// Adds the per-sample offsets and the point noise to the noise-free values.
fn record_points(
    design: &Design,
    cond: &Conditions,
    vals: &[(f64, f64)],
    rng: &mut Rng,
    noisy: bool,
    with_errors: bool,
) -> Vec<RheoPoint> {
    let mut out = Vec::new();
    let mut sample = String::new();
    let mut offset = (0.0, 0.0);
    let gain = if noisy { 1.0 } else { 0.0 };
    let err = |s: f64| if with_errors { s } else { f64::NAN };
    let mut vals = vals.iter();
    for c in &cond.curves {
        // A new (d, b) batch: its own systematic offsets.
        if c.label != sample {
            sample.clone_from(&c.label);
            offset = (
                design.offset_mu * rng.normal(),
                design.offset_phi * rng.normal(),
            );
        }
        for &i in &c.i {
            let (mu, phi) = *vals.next().expect("one value per point");
            let (n_mu, n_phi) = (rng.normal(), rng.normal());
            out.push(RheoPoint {
                p: c.p,
                i,
                mu: mu + gain * (offset.0 + design.sigma_mu * n_mu),
                phi: phi + gain * (offset.1 + design.sigma_phi * n_phi),
                b: c.b,
                d: c.d,
                mu_err: err(design.sigma_mu),
                phi_err: err(design.sigma_phi),
                h: Some(c.h),
                sample: Some(c.label.clone()),
                row: out.len() + 1,
            });
        }
    }
    out
}
