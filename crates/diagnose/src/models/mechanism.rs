//! The mechanism library for flow curves: what each candidate adds to the base model, its
//! parameters (the strength first, null value 0, then shape parameters), their physical ranges,
//! and whether the recordings can constrain it.
//!
//! Each form follows the physics rather than a generator: cohesion with independent responses of
//! μ and φ (Rognon et al., EPL 74, 644, 2006: weak cohesion loosens the packing, stronger
//! cohesion raises the friction) and a part that does not need a coating (van der Waals,
//! capillary); a spread of contact 𝓛 whose typical value may grow with a power of I other than
//! 1 (Appendix A finds 𝓛_max ∝ √I, eq. S3); a wall slip that may depend on the rate. Every
//! candidate reduces to the base model when its strength is zero.

use crate::lm::ParamSpec;
use crate::models::BaseKind;
use crate::recordings::RheoPoint;

/// Grain size at which the cohesive force is quoted (m): F_c = F_c∞ (d/1 mm) s(b).
pub const COHESION_D_REF: f64 = 1e-3;
/// Reference pressure of the stiffness parameter a = (P_ref/E)^{2/3} (Pa).
pub const STIFFNESS_P_REF: f64 = 1e3;
/// Overlap δ/d = C_δ (P/E)^{2/3}; φ gains 3δ/d (first order), μ loses k_μ δ/d (fitted).
pub const STIFFNESS_C_DELTA: f64 = 1.0;
/// Inertial number about which the rate exponents of the slip and the spread pivot.
pub const RATE_I_REF: f64 = 0.02;

/// The mechanism library for flow curves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Mechanism {
    ContactDistribution,
    Cohesion,
    CoatingHeterogeneity,
    WallSlip,
    ParticleStiffness,
}

/// How a mechanism is described and reported.
#[derive(Clone, Debug)]
pub struct MechInfo {
    pub name: &'static str,
    /// Reported strength: name and unit.
    pub reported: &'static str,
    pub unit: &'static str,
    /// Physically plausible range of the REPORTED strength.
    pub plausible: (f64, f64),
    /// One-line physics.
    pub physics: &'static str,
    /// What data would reveal it when it is not seen.
    pub reveal: &'static str,
}

fn spec(name: &str, lo: f64, hi: f64, scale: f64) -> ParamSpec {
    ParamSpec {
        name: name.into(),
        lo,
        hi,
        scale,
    }
}

/// Whether the recordings hold both coated and uncoated grains (then the part of the cohesion
/// that needs no coating is separable from the part that grows with b).
fn mixed_coatings(pts: &[RheoPoint]) -> bool {
    pts.iter().any(|p| p.b > 0.0) && pts.iter().any(|p| p.b <= 0.0)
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
        match self {
            Mechanism::ContactDistribution => MechInfo {
                name: "contact_distribution",
                reported: "sigma_L",
                unit: "ln units",
                plausible: (0.0, 3.0),
                physics: "contact lubrication numbers spread about their typical value (Appendix A): mu_p averaged over ln L ~ N(ln L_typ, sigma_L^2), with L_typ = L_bar (I/0.02)^(q-1) (eq. S3 has q = 1/2)",
                reveal: "flow curves that cross the lubrication transition (P near P*, I spanning L/L* ~ 0.1-10) at several pressures",
            },
            Mechanism::Cohesion => MechInfo {
                name: "cohesion",
                reported: "F_c_inf",
                unit: "mN (at d = 1 mm, b >> B)",
                plausible: (0.0, 10.0),
                physics: "adhesive force F_c = F_c_inf (d/1 mm)(1 - (1 - w) exp(-b/B)), w the part that needs no coating; cohesion number C = F_c/(P d^2) raises mu by mu C and lowers phi by k_phi phi C (independent responses)",
                reveal: "small grains at low pressure (C = F_c/(P d^2) >~ 0.05), coated and uncoated",
            },
            Mechanism::CoatingHeterogeneity => MechInfo {
                name: "coating_heterogeneity",
                reported: "sigma_b",
                unit: "ln units",
                plausible: (0.0, 2.0),
                physics: "coating thickness varies over grains, lognormal with mean b and log-width sigma_b; mu_p averaged over grains (each grain's b sets both L and mu_lub)",
                reveal: "coated samples in the fully lubricated regime (low P, high I) at several b, where the plateau mu_lub(b) is raised by thin-coated grains",
            },
            Mechanism::WallSlip => MechInfo {
                name: "wall_slip",
                reported: "s_wall",
                unit: "grain diameters (both walls, at I = 0.02)",
                plausible: (0.0, 8.0),
                physics: "slip at the rough plates: effective I = I_nominal/(1 + s (d/h)(I/0.02)^n), a slip length that may grow or shrink with the rate",
                reveal: "layers of different relative thickness h/d (e.g. 6d and 20d) for the same material",
            },
            Mechanism::ParticleStiffness => MechInfo {
                name: "particle_stiffness",
                reported: "E",
                unit: "Pa (effective contact modulus)",
                plausible: (1e5, f64::INFINITY),
                physics: "soft contacts: overlap delta/d = (P/E)^(2/3) raises phi by 3 delta/d (geometry) and lowers mu by k_mu delta/d (contact mechanics, its own coefficient); fitted a = (1 kPa/E)^(2/3)",
                reveal: "uncoated grains over a wide pressure range (P/E varying by >10x)",
            },
        }
    }

    /// The internal parameters for recordings `pts`: the strength (null 0) first.
    pub fn params(self, pts: &[RheoPoint]) -> Vec<ParamSpec> {
        match self {
            Mechanism::ContactDistribution => vec![
                spec("sigma_L_squared", 0.0, 9.0, 0.3),
                spec("q_minus_1", -0.8, 0.6, 0.1),
            ],
            Mechanism::Cohesion => {
                let mut v = vec![
                    spec("F_c_inf_mN", 0.0, 50.0, 0.05),
                    spec("k_phi", 0.0, 6.0, 0.1),
                ];
                if mixed_coatings(pts) {
                    v.push(spec("w_uncoated", 0.0, 1.0, 0.1));
                }
                v
            }
            Mechanism::CoatingHeterogeneity => vec![spec("sigma_b_squared", 0.0, 6.25, 0.2)],
            Mechanism::WallSlip => vec![
                spec("s_wall", 0.0, 20.0, 0.3),
                spec("n_rate", -0.5, 1.5, 0.1),
            ],
            Mechanism::ParticleStiffness => vec![
                spec("a_stiff", 0.0, 0.05, 1e-3),
                spec("k_mu", 0.0, 5.0, 0.1),
            ],
        }
    }

    /// Starting values of the internal parameters for the multi-start fit.
    pub fn starts(self, pts: &[RheoPoint]) -> Vec<Vec<f64>> {
        let w = mixed_coatings(pts);
        match self {
            Mechanism::ContactDistribution => {
                vec![
                    vec![0.3, 0.0],
                    vec![1.5, 0.0],
                    vec![1.5, -0.5],
                    vec![4.0, -0.5],
                ]
            }
            Mechanism::Cohesion => [[0.05, 0.5], [0.5, 0.5], [0.5, 2.0], [3.0, 1.0]]
                .iter()
                .map(|s| {
                    let mut v = s.to_vec();
                    if w {
                        v.push(0.5);
                    }
                    v
                })
                .collect(),
            Mechanism::CoatingHeterogeneity => vec![vec![0.02], vec![0.2], vec![1.0]],
            Mechanism::WallSlip => vec![
                vec![0.3, 0.0],
                vec![1.5, 0.0],
                vec![1.5, 0.5],
                vec![5.0, 0.3],
            ],
            Mechanism::ParticleStiffness => vec![vec![1e-4, 1.0], vec![1e-3, 1.0], vec![5e-3, 1.0]],
        }
    }

    /// Internal strength → reported strength.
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

    /// Reported strength → internal strength.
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
            Mechanism::ContactDistribution | Mechanism::CoatingHeterogeneity
                if pts.iter().all(|p| p.b <= 0.0) =>
            {
                Err("acts on mu_p through L, which uncoated grains do not feel".into())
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

/// The I the bulk sees: the recorded I, or, when wall slip is the mechanism under test,
/// I/(1 + s (d/h)(I/I_ref)^n) with s the slip length in grain diameters summed over both walls.
pub fn bulk_inertial_number(mech: Option<(Mechanism, &[f64])>, pt: &RheoPoint) -> f64 {
    match mech {
        Some((Mechanism::WallSlip, x)) => {
            let h = pt.h.unwrap_or(f64::INFINITY);
            pt.i / (1.0 + x[0] * pt.d / h * (pt.i / RATE_I_REF).powf(x[1]))
        }
        _ => pt.i,
    }
}

/// The mechanisms that act after the base model: cohesion (μ → μ(1 + C), φ → φ(1 − k_φ C)) and
/// soft contacts (δ/d = a (P/P_ref)^{2/3}: φ → φ(1 + 3δ/d), μ → μ(1 − k_μ δ/d)).
pub fn post_mechanism(
    mech: Option<(Mechanism, &[f64])>,
    pt: &RheoPoint,
    b_tilde: f64,
    mut mu: f64,
    mut phi: f64,
) -> (f64, f64) {
    match mech {
        Some((Mechanism::Cohesion, x)) => {
            // s(b): 1 for all-uncoated recordings (w is then not a parameter, the whole force
            // needs no coating), 1 − e^{−b̃} for all-coated ones, 1 − (1 − w) e^{−b̃} for both.
            let coated = 1.0 - (-b_tilde).exp();
            let s = match x.get(2) {
                Some(w) => w + (1.0 - w) * coated,
                None if pt.b <= 0.0 => 1.0,
                None => coated,
            };
            let fc = x[0] * 1e-3 * (pt.d / COHESION_D_REF) * s;
            let c = fc / (pt.p * pt.d * pt.d);
            mu += mu * c;
            phi -= x[1] * phi * c;
        }
        Some((Mechanism::ParticleStiffness, x)) => {
            let k_inv = STIFFNESS_C_DELTA * x[0] * (pt.p / STIFFNESS_P_REF).powf(2.0 / 3.0);
            phi += 3.0 * phi * k_inv;
            mu -= x[1] * mu * k_inv;
        }
        _ => {}
    }
    (mu, phi)
}
