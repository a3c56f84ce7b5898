//! CANDIDATE models: the base mean-field model (eqs. 2–3, 8–12, built on `sweep-physics`) with
//! free calibration parameters, and the mechanism library, each a one-parameter extension that
//! reduces to the base model when its parameter is zero.
//!
//! This module is what the diagnosis fits. The synthetic truth in [`crate::truth`] shares no
//! code with it.

use sweep_physics::defaults::{ETA_PA_S, MODEL_MU_DRY, MODEL_MU_LUB_INF, RHO_GRAIN};
use sweep_physics::{
    mean_lubrication_ratio, mu_of_i, p_star, phi_of_i, Closure, ClosureParams, ContactDistribution,
    ExtendedMeanField, FrictionLaw, MeanField,
};

use crate::error::{DiagnoseError, Result};
use crate::lm::ParamSpec;
use crate::recordings::RheoPoint;
use crate::stats::gauss_hermite_normal;

/// K² of the default closure's sigmoid g(μ_p) = μ_p²/(μ_p² + K²) (normalised to g(μ_dry) = 1),
/// the shape of `Closure::paper_default`; only its end values are calibrated here.
pub const CLOSURE_K2: f64 = 0.019022;

/// Reference F_c scale: the cohesive force of a coated d = 1 mm grain pair is F_c∞ (d/1 mm)
/// (1 − e^{−b̃}) (adhesion saturating with b like μ_lub, Section 2; ∝ d as for a contact of
/// radius d/2).
pub const COHESION_D_REF: f64 = 1e-3;
/// Packing loosening per unit cohesion number: φ → φ (1 − K_φ C).
pub const COHESION_K_PHI: f64 = 0.5;
/// Reference pressure of the stiffness parameter a = (P_ref/E)^{2/3} (Pa).
pub const STIFFNESS_P_REF: f64 = 1e3;
/// Overlap δ/d = C_δ (P/E)^{2/3}; φ gains 3δ/d, μ loses C_μ δ/d (first order).
pub const STIFFNESS_C_DELTA: f64 = 1.0;
pub const STIFFNESS_C_MU: f64 = 1.0;

/// Names of the base parameters, in θ order.
pub const BASE_NAMES: [&str; 9] = [
    "log10_L_star_inf",
    "log10_B_nm",
    "mu_c_frictionless",
    "mu_c_dry",
    "mu_d_minus_mu_c",
    "ln_I0",
    "phi_c_frictionless",
    "phi_c_dry",
    "phi_m_minus_phi_c",
];

/// Which base model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseKind {
    /// eqs. (8)–(12): μ_p at the mean lubrication number.
    MeanField,
    /// Appendix A, eqs. (S1)–(S3): μ_p averaged over the distribution of contact 𝓛.
    MeanFieldExt,
    /// The flow curves of an atlas directory, interpolated ([`crate::atlas_base`]).
    Atlas,
}

impl BaseKind {
    pub fn name(self) -> &'static str {
        match self {
            BaseKind::MeanField => "meanfield",
            BaseKind::MeanFieldExt => "meanfield_ext",
            BaseKind::Atlas => "atlas",
        }
    }
}

/// The mechanism library for flow curves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Mechanism {
    ContactDistribution,
    Cohesion,
    CoatingHeterogeneity,
    WallSlip,
    ParticleStiffness,
}

/// How a mechanism's fitted (internal) parameter is reported.
#[derive(Clone, Debug)]
pub struct MechInfo {
    pub name: &'static str,
    /// Internal parameter (linear in the effect at small strength).
    pub spec: ParamSpec,
    /// Reported parameter name and unit.
    pub reported: &'static str,
    pub unit: &'static str,
    /// Physically plausible range of the REPORTED parameter.
    pub plausible: (f64, f64),
    /// One-line physics.
    pub physics: &'static str,
    /// What data would reveal it when it is not seen.
    pub reveal: &'static str,
}

impl Mechanism {
    pub const ALL: [Mechanism; 5] = [
        Mechanism::ContactDistribution,
        Mechanism::Cohesion,
        Mechanism::CoatingHeterogeneity,
        Mechanism::WallSlip,
        Mechanism::ParticleStiffness,
    ];

    pub fn name(self) -> &'static str {
        self.info().name
    }

    pub fn from_name(s: &str) -> Option<Mechanism> {
        Mechanism::ALL.into_iter().find(|m| m.name() == s)
    }

    pub fn info(self) -> MechInfo {
        let spec = |name: &str, hi: f64, scale: f64| ParamSpec {
            name: name.into(),
            lo: 0.0,
            hi,
            scale,
        };
        match self {
            Mechanism::ContactDistribution => MechInfo {
                name: "contact_distribution",
                spec: spec("sigma_L_squared", 9.0, 0.3),
                reported: "sigma_L",
                unit: "ln units",
                plausible: (0.0, 2.5),
                physics: "contact lubrication numbers spread lognormally about the mean-field value (Appendix A): mu_p averaged over ln L ~ N(ln L_bar, sigma_L^2)",
                reveal: "flow curves that cross the lubrication transition (P near P*, I spanning L/L* ~ 0.1-10) at several pressures",
            },
            Mechanism::Cohesion => MechInfo {
                name: "cohesion",
                spec: spec("F_c_inf_mN", 50.0, 0.05),
                reported: "F_c_inf",
                unit: "mN (at d = 1 mm, b >> B)",
                plausible: (0.0, 5.0),
                physics: "adhesive force F_c = F_c_inf (d/1 mm)(1 - exp(-b/B)); cohesion number C = F_c/(P d^2) adds mu C to mu and lowers phi by K_phi phi C",
                reveal: "thick coatings on small grains at low pressure (C = F_c/(P d^2) >~ 0.05)",
            },
            Mechanism::CoatingHeterogeneity => MechInfo {
                name: "coating_heterogeneity",
                spec: spec("sigma_b_squared", 6.25, 0.2),
                reported: "sigma_b",
                unit: "ln units",
                plausible: (0.0, 2.0),
                physics: "coating thickness varies over grains, lognormal with mean b and log-width sigma_b; mu_p averaged over grains (each grain's b sets both L and mu_lub)",
                reveal: "coated samples in the fully lubricated regime (low P, high I) at several b, where the plateau mu_lub(b) is raised by thin-coated grains",
            },
            Mechanism::WallSlip => MechInfo {
                name: "wall_slip",
                spec: spec("s_wall", 20.0, 0.3),
                reported: "s_wall",
                unit: "grain diameters (both walls)",
                plausible: (0.0, 6.0),
                physics: "slip at the rough plates: effective I = I_nominal/(1 + s d/h)",
                reveal: "layers of different relative thickness h/d (e.g. 6d and 20d) for the same material",
            },
            Mechanism::ParticleStiffness => MechInfo {
                name: "particle_stiffness",
                spec: spec("a_stiff", 0.05, 1e-3),
                reported: "E",
                unit: "Pa (effective contact modulus)",
                plausible: (1e5, f64::INFINITY),
                physics: "soft contacts: overlap delta/d = (P/E)^(2/3) raises phi by 3 delta/d and lowers mu by delta/d; fitted a = (1 kPa/E)^(2/3)",
                reveal: "uncoated grains over a wide pressure range (P/E varying by >10x)",
            },
        }
    }

    /// Internal parameter → reported parameter.
    pub fn to_reported(self, x: f64) -> f64 {
        match self {
            Mechanism::ContactDistribution | Mechanism::CoatingHeterogeneity => x.max(0.0).sqrt(),
            Mechanism::ParticleStiffness => {
                if x <= 0.0 {
                    f64::INFINITY
                } else {
                    STIFFNESS_P_REF * x.powf(-1.5)
                }
            }
            _ => x,
        }
    }

    /// Reported parameter → internal parameter.
    pub fn from_reported(self, y: f64) -> f64 {
        match self {
            Mechanism::ContactDistribution | Mechanism::CoatingHeterogeneity => y * y,
            Mechanism::ParticleStiffness => (STIFFNESS_P_REF / y).powf(2.0 / 3.0),
            _ => y,
        }
    }

    /// Whether this mechanism can be fitted to these recordings.
    pub fn applicable(self, pts: &[RheoPoint], base: BaseKind) -> std::result::Result<(), String> {
        match self {
            Mechanism::WallSlip => {
                let hd: Vec<f64> = pts.iter().filter_map(|p| p.h.map(|h| h / p.d)).collect();
                if hd.len() < pts.len() {
                    return Err("needs the layer thickness h_mm for every row".into());
                }
                let (lo, hi) = hd
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
                if hi / lo < 1.3 {
                    return Err(format!(
                        "h/d spans only {lo:.1}-{hi:.1}: a uniform slip is absorbed by I0 and L*"
                    ));
                }
                Ok(())
            }
            Mechanism::ContactDistribution if base == BaseKind::MeanFieldExt => {
                Err("already part of the meanfield_ext base model".into())
            }
            // The atlas tabulates μ, φ, not μ_p and the closure μ_p → μ(I), so a spread of μ_p
            // over contacts or grains cannot be re-averaged; an atlas of meanfield_ext or DEM
            // curves already contains its model's spread.
            Mechanism::ContactDistribution | Mechanism::CoatingHeterogeneity
                if base == BaseKind::Atlas =>
            {
                Err("needs mu_p and the closure, which an atlas base does not expose".into())
            }
            _ => Ok(()),
        }
    }
}

/// The candidate family for flow curves.
#[derive(Clone, Debug)]
pub struct RheoFamily {
    pub kind: BaseKind,
    /// Width of the contact lubrication transition ΔL (from tribology; fixed, default 0.9).
    pub delta_l: f64,
    law: FrictionLaw,
    ext: Option<ExtendedMeanField>,
    /// The table of an atlas base ([`BaseKind::Atlas`]).
    pub atlas: Option<std::sync::Arc<crate::atlas_base::AtlasTable>>,
    /// A given closure (e.g. DEM-calibrated): the base then has 2 parameters (log10 𝓛*∞,
    /// log10 B) instead of 9.
    pub fixed_closure: Option<Closure>,
    gh_z: Vec<f64>,
    gh_w: Vec<f64>,
}

/// Decoded base parameters.
#[derive(Clone, Copy, Debug)]
pub struct BaseParams {
    pub l_star_inf: f64,
    /// B of eq. (4) (m).
    pub b_scale: f64,
    pub closure_zero: ClosureParams,
    pub closure_dry: ClosureParams,
}

impl BaseParams {
    pub fn decode(theta: &[f64]) -> BaseParams {
        let dmu = theta[4];
        let i0 = theta[5].exp();
        let dphi = theta[8];
        BaseParams {
            l_star_inf: 10f64.powf(theta[0]),
            b_scale: 10f64.powf(theta[1]) * 1e-9,
            closure_zero: ClosureParams {
                mu_c: theta[2],
                mu_d: theta[2] + dmu,
                i0,
                phi_c: theta[6],
                phi_m: theta[6] + dphi,
            },
            closure_dry: ClosureParams {
                mu_c: theta[3],
                mu_d: theta[3] + dmu,
                i0,
                phi_c: theta[7],
                phi_m: theta[7] + dphi,
            },
        }
    }
}

/// Bounds of the base parameters.
pub fn base_specs() -> Vec<ParamSpec> {
    let s = |name: &str, lo: f64, hi: f64, scale: f64| ParamSpec {
        name: name.into(),
        lo,
        hi,
        scale,
    };
    vec![
        s(BASE_NAMES[0], -14.0, 0.0, 1.0),
        s(BASE_NAMES[1], 0.5, 4.0, 1.0),
        s(BASE_NAMES[2], 0.0, 0.6, 0.1),
        s(BASE_NAMES[3], 0.05, 0.8, 0.1),
        s(BASE_NAMES[4], 0.0, 1.5, 0.1),
        s(BASE_NAMES[5], -6.0, 2.0, 1.0),
        s(BASE_NAMES[6], 0.4, 0.75, 0.1),
        s(BASE_NAMES[7], 0.4, 0.75, 0.1),
        s(BASE_NAMES[8], -0.6, 0.2, 0.1),
    ]
}

/// Model output at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    pub mu: f64,
    pub phi: f64,
    pub mu_p: f64,
    /// P/P* (infinite for b = 0).
    pub p_over_pstar: f64,
}

impl RheoFamily {
    pub fn new(kind: BaseKind, delta_l: f64) -> Result<RheoFamily> {
        let law = FrictionLaw::new(MODEL_MU_DRY, MODEL_MU_LUB_INF, delta_l)?;
        let ext = match kind {
            BaseKind::MeanField => None,
            BaseKind::Atlas => {
                return Err(DiagnoseError::InvalidParameter {
                    name: "kind".into(),
                    value: "atlas".into(),
                    reason: "an atlas base is built with RheoFamily::with_atlas".into(),
                })
            }
            BaseKind::MeanFieldExt => Some(ExtendedMeanField::new(
                MeanField::new(law, Closure::paper_default()),
                ContactDistribution::default(),
            )?),
        };
        // 24 nodes: exact for polynomials of degree 47 in z, ample for tanh over ±3σ.
        let (gh_z, gh_w) = gauss_hermite_normal(24);
        Ok(RheoFamily {
            kind,
            delta_l,
            law,
            ext,
            atlas: None,
            fixed_closure: None,
            gh_z,
            gh_w,
        })
    }

    /// A family whose base model is an atlas's interpolated flow curves (2 calibration
    /// parameters: log10 𝓛*∞, log10 B). Its ΔL is the table's.
    pub fn with_atlas(table: crate::atlas_base::AtlasTable) -> Result<RheoFamily> {
        let mut f = RheoFamily::new(BaseKind::MeanField, table.delta_l)?;
        f.kind = BaseKind::Atlas;
        f.atlas = Some(std::sync::Arc::new(table));
        Ok(f)
    }

    /// A mean-field family with a given closure (2 calibration parameters: log10 𝓛*∞, log10 B).
    pub fn with_closure(kind: BaseKind, delta_l: f64, closure: Closure) -> Result<RheoFamily> {
        let mut f = RheoFamily::new(kind, delta_l)?;
        f.fixed_closure = Some(closure);
        Ok(f)
    }

    /// Base parameters and closure for θ (9 parameters, or 2 with a fixed closure).
    fn decode(&self, theta: &[f64]) -> Result<(BaseParams, Closure)> {
        match &self.fixed_closure {
            Some(c) => {
                // The closure end values of BaseParams are unused with a fixed closure.
                let ends = c.at(0.0);
                let bp = BaseParams {
                    l_star_inf: 10f64.powf(theta[0]),
                    b_scale: 10f64.powf(theta[1]) * 1e-9,
                    closure_zero: ends,
                    closure_dry: ends,
                };
                Ok((bp, c.clone()))
            }
            None => {
                let bp = BaseParams::decode(theta);
                let c = self.closure(&bp)?;
                Ok((bp, c))
            }
        }
    }

    /// Number of base parameters in θ (the mechanism's parameter follows them).
    pub fn n_base(&self) -> usize {
        if self.atlas.is_some() || self.fixed_closure.is_some() {
            crate::atlas_base::ATLAS_BASE_NAMES.len()
        } else {
            BASE_NAMES.len()
        }
    }

    /// μ, φ of the atlas base at one recorded condition, θ = (log10 𝓛*∞, log10 B/nm[, x]).
    fn predict_atlas(
        &self,
        table: &crate::atlas_base::AtlasTable,
        theta: &[f64],
        mech: Option<(Mechanism, f64)>,
        pt: &RheoPoint,
    ) -> Result<Prediction> {
        let i_eff = bulk_inertial_number(mech, pt);
        let (pp, b_tilde) = table.state(theta, pt)?;
        let (mu, phi) = table.eval(pp, b_tilde, i_eff);
        let (mu, phi) = post_mechanism(mech, pt, b_tilde, mu, phi);
        Ok(Prediction {
            mu,
            phi,
            mu_p: f64::NAN,
            p_over_pstar: if pt.b > 0.0 { pp } else { f64::INFINITY },
        })
    }

    /// Closure of the default's sigmoid form through the calibrated end values.
    pub fn closure(&self, bp: &BaseParams) -> Result<Closure> {
        Closure::sigmoid(
            bp.closure_zero,
            bp.closure_dry,
            MODEL_MU_DRY,
            CLOSURE_K2.sqrt(),
        )
        .map_err(DiagnoseError::from)
    }

    /// μ, φ at one recorded condition for base parameters `theta[..9]` and, if `mech` is given,
    /// its internal parameter `x`.
    pub fn predict(
        &self,
        closure: &Closure,
        bp: &BaseParams,
        mech: Option<(Mechanism, f64)>,
        pt: &RheoPoint,
    ) -> Result<Prediction> {
        let i_eff = bulk_inertial_number(mech, pt);
        let b_tilde = pt.b / bp.b_scale;
        let (mu_p, p_over_pstar) = if pt.b <= 0.0 {
            // Uncoated: μ_lub(0) = μ_dry, so μ_p = μ_dry whatever 𝓛 (eq. 8).
            (self.law.mu_dry, f64::INFINITY)
        } else {
            let ps = p_star(ETA_PA_S, pt.b, RHO_GRAIN, pt.d, bp.l_star_inf)?;
            let pp = pt.p / ps;
            let l = mean_lubrication_ratio(i_eff, pp);
            let mu_p = match (self.kind, mech) {
                (BaseKind::MeanFieldExt, _) => {
                    let ext = self.ext.as_ref().ok_or_else(|| DiagnoseError::Fit {
                        model: "meanfield_ext".into(),
                        reason: "extended model not initialised".into(),
                    })?;
                    match mech {
                        Some((Mechanism::CoatingHeterogeneity, v)) if v > 0.0 => {
                            let sig = v.sqrt();
                            let mut acc = 0.0;
                            for (z, w) in self.gh_z.iter().zip(&self.gh_w) {
                                let x = (sig * z - 0.5 * v).exp();
                                // P* ∝ b², so P/P* ∝ 1/x² for a grain of coating x b.
                                acc += w * ext.mu_p_bar(i_eff, pp / (x * x), b_tilde * x)?.mu_p_bar;
                            }
                            acc
                        }
                        _ => ext.mu_p_bar(i_eff, pp, b_tilde)?.mu_p_bar,
                    }
                }
                (BaseKind::MeanField, Some((Mechanism::ContactDistribution, v))) if v > 0.0 => {
                    let sig = v.sqrt();
                    self.gh_z
                        .iter()
                        .zip(&self.gh_w)
                        .map(|(z, w)| w * self.law.mu_p(l * (sig * z).exp(), b_tilde))
                        .sum()
                }
                (BaseKind::MeanField, Some((Mechanism::CoatingHeterogeneity, v))) if v > 0.0 => {
                    let sig = v.sqrt();
                    self.gh_z
                        .iter()
                        .zip(&self.gh_w)
                        .map(|(z, w)| {
                            // Mean-preserving lognormal b: 𝓛 ∝ b (eq. 5) and b̃ ∝ b.
                            let x = (sig * z - 0.5 * v).exp();
                            w * self.law.mu_p(l * x, b_tilde * x)
                        })
                        .sum()
                }
                _ => self.law.mu_p(l, b_tilde),
            };
            (mu_p, pp)
        };
        let cp = closure.at(mu_p);
        let (mu, phi) =
            post_mechanism(mech, pt, b_tilde, mu_of_i(i_eff, &cp), phi_of_i(i_eff, &cp));
        Ok(Prediction {
            mu,
            phi,
            mu_p,
            p_over_pstar,
        })
    }

    /// Error-normalised residuals (μ then φ per point) for the points `idx`.
    pub fn residuals(
        &self,
        theta: &[f64],
        mech: Option<Mechanism>,
        pts: &[RheoPoint],
        idx: &[usize],
    ) -> Result<Vec<f64>> {
        if let Some(t) = &self.atlas {
            let m = mech.map(|m| (m, theta[self.n_base()]));
            let mut r = Vec::with_capacity(2 * idx.len());
            for &k in idx {
                let pt = &pts[k];
                let pr = self.predict_atlas(t, theta, m, pt)?;
                r.push((pt.mu - pr.mu) / pt.mu_err);
                r.push((pt.phi - pr.phi) / pt.phi_err);
            }
            return Ok(r);
        }
        let (bp, closure) = self.decode(theta)?;
        let m = mech.map(|m| (m, theta[self.n_base()]));
        let mut r = Vec::with_capacity(2 * idx.len());
        for &k in idx {
            let pt = &pts[k];
            let pr = self.predict(&closure, &bp, m, pt)?;
            r.push((pt.mu - pr.mu) / pt.mu_err);
            r.push((pt.phi - pr.phi) / pt.phi_err);
        }
        Ok(r)
    }

    /// Predictions for all points.
    pub fn predict_all(
        &self,
        theta: &[f64],
        mech: Option<Mechanism>,
        pts: &[RheoPoint],
    ) -> Result<Vec<Prediction>> {
        if let Some(t) = &self.atlas {
            let m = mech.map(|m| (m, theta[self.n_base()]));
            return pts
                .iter()
                .map(|pt| self.predict_atlas(t, theta, m, pt))
                .collect();
        }
        let (bp, closure) = self.decode(theta)?;
        let m = mech.map(|m| (m, theta[self.n_base()]));
        pts.iter()
            .map(|pt| self.predict(&closure, &bp, m, pt))
            .collect()
    }
}

/// The I the bulk sees: the recorded I, or, when wall slip is the mechanism under test,
/// I/(1 + s d/h) with s the slip length in grain diameters summed over both walls.
fn bulk_inertial_number(mech: Option<(Mechanism, f64)>, pt: &RheoPoint) -> f64 {
    match mech {
        Some((Mechanism::WallSlip, s)) => {
            let h = pt.h.unwrap_or(f64::INFINITY);
            pt.i / (1.0 + s * pt.d / h)
        }
        _ => pt.i,
    }
}

/// The mechanisms that act after the base model: cohesion (μ → μ(1 + C), φ → φ(1 − K_φ C)) and
/// soft contacts (δ/d = a (P/P_ref)^{2/3}: φ → φ(1 + 3δ/d), μ → μ(1 − δ/d)).
fn post_mechanism(
    mech: Option<(Mechanism, f64)>,
    pt: &RheoPoint,
    b_tilde: f64,
    mut mu: f64,
    mut phi: f64,
) -> (f64, f64) {
    match mech {
        Some((Mechanism::Cohesion, fc_mn)) => {
            let fc = fc_mn * 1e-3 * (pt.d / COHESION_D_REF) * (1.0 - (-b_tilde).exp());
            let c = fc / (pt.p * pt.d * pt.d);
            mu += mu * c;
            phi -= COHESION_K_PHI * phi * c;
        }
        Some((Mechanism::ParticleStiffness, a)) => {
            let k_inv = STIFFNESS_C_DELTA * a * (pt.p / STIFFNESS_P_REF).powf(2.0 / 3.0);
            phi += 3.0 * phi * k_inv;
            mu -= STIFFNESS_C_MU * mu * k_inv;
        }
        _ => {}
    }
    (mu, phi)
}
