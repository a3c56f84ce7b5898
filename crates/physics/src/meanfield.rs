//! The mean-field model, eqs. (9), (8), (11)–(12), and the extended model of Appendix A,
//! eqs. (S1)–(S3).

use crate::check::{finite, invalid, non_negative, positive};
use crate::closure::{mu_of_i, phi_of_i, Closure};
use crate::friction::{mean_lubrication_ratio, FrictionLaw};
use crate::PhysicsError;

/// One point of a flow curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowPoint {
    /// Bulk friction μ = τ/P, eqs. (2), (11).
    pub mu: f64,
    /// Volume fraction φ, eqs. (3), (12).
    pub phi: f64,
    /// The effective interparticle friction that entered the closure: μ̄_p of eq. (8) evaluated
    /// at 𝓛̄ (basic model) or of eq. (S1) (extended model).
    pub mu_p_eff: f64,
}

/// The basic mean-field model: 𝓛̄/𝓛*∞ = I √(P*/P) (eq. 9), μ̄_p = μ_p(𝓛̄/𝓛*∞, b̃) (eq. 8), then
/// μ and φ from eqs. (2)–(3) with the closure at μ̄_p (eqs. 11–12).
///
/// As I → 0, 𝓛̄ → 0 so μ̄_p → μ_dry and μ → μ_c(μ_dry): the quasi-static limit is always the dry
/// one, whatever P/P*. I = 0 itself is rejected (eq. 9 needs I > 0).
#[derive(Clone, Debug)]
pub struct MeanField {
    /// The friction law, eq. (8).
    pub law: FrictionLaw,
    /// The closure μ_p ↦ (μ_c, μ_d, I0, φ_c, φ_m).
    pub closure: Closure,
}

fn check_state(i: f64, p_over_pstar: f64, b_tilde: f64) -> Result<(), PhysicsError> {
    positive("i", i)?;
    positive("p_over_pstar", p_over_pstar)?;
    non_negative("b_tilde", b_tilde)?;
    Ok(())
}

impl MeanField {
    /// A model from a law and a closure.
    pub fn new(law: FrictionLaw, closure: Closure) -> MeanField {
        MeanField { law, closure }
    }

    /// μ, φ at inertial number `i` for the given effective interparticle friction. Hot path,
    /// not validated.
    #[inline]
    pub fn point(&self, i: f64, mu_p: f64) -> FlowPoint {
        let p = self.closure.at(mu_p);
        FlowPoint {
            mu: mu_of_i(i, &p),
            phi: phi_of_i(i, &p),
            mu_p_eff: mu_p,
        }
    }

    /// eqs. (9), (8), (11)–(12) without validation (for loops over already-validated grids).
    #[inline]
    pub fn eval_unchecked(&self, i: f64, p_over_pstar: f64, b_tilde: f64) -> FlowPoint {
        let l = mean_lubrication_ratio(i, p_over_pstar);
        self.point(i, self.law.mu_p(l, b_tilde))
    }

    /// eqs. (9), (8), (11)–(12) at inertial number `i` > 0, `p_over_pstar` = P/P* > 0 and
    /// b̃ = b/B ≥ 0, all finite.
    #[inline]
    pub fn eval(&self, i: f64, p_over_pstar: f64, b_tilde: f64) -> Result<FlowPoint, PhysicsError> {
        check_state(i, p_over_pstar, b_tilde)?;
        self.law.validate()?;
        Ok(self.eval_unchecked(i, p_over_pstar, b_tilde))
    }

    /// The Coulombic reference curve with a constant interparticle friction `mu_p` ≥ 0 (the
    /// dashed μ_p = μ_dry and μ_p = μ_lub∞ curves of Figs. 5 and 8).
    pub fn eval_constant_mu_p(&self, i: f64, mu_p: f64) -> Result<FlowPoint, PhysicsError> {
        positive("i", i)?;
        non_negative("mu_p", mu_p)?;
        Ok(self.point(i, mu_p))
    }
}

/// The distribution of contact lubrication numbers of Appendix A, eq. (S2):
/// 𝒫(𝓛, I) = α/𝓛_max · u/(1 + u^β), u = 𝓛/𝓛_max, with eq. (S3):
/// 𝓛_max/𝓛*∞ = √(P*/P) 𝓕(I), 𝓕(I) = `f_coeff` · I^`f_exponent`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactDistribution {
    /// α of eq. (S2).
    pub alpha: f64,
    /// β of eq. (S2); must exceed 2 for 𝒫 to be integrable.
    pub beta: f64,
    /// Coefficient of 𝓕(I), eq. (S3).
    pub f_coeff: f64,
    /// Exponent of 𝓕(I), eq. (S3).
    pub f_exponent: f64,
}

impl Default for ContactDistribution {
    fn default() -> Self {
        ContactDistribution {
            alpha: crate::defaults::DIST_ALPHA,
            beta: crate::defaults::DIST_BETA,
            f_coeff: crate::defaults::DIST_F_COEFF,
            f_exponent: crate::defaults::DIST_F_EXPONENT,
        }
    }
}

impl ContactDistribution {
    /// Checks α > 0, β > 2, 𝓕 coefficient > 0, exponent finite.
    pub fn validate(&self) -> Result<(), PhysicsError> {
        positive("alpha", self.alpha)?;
        finite("beta", self.beta)?;
        if self.beta <= 2.0 {
            return Err(invalid(
                "beta",
                self.beta,
                "must be > 2 (otherwise eq. (S2) is not integrable)",
            ));
        }
        positive("f_coeff", self.f_coeff)?;
        finite("f_exponent", self.f_exponent)?;
        Ok(())
    }

    /// ∫₀^∞ 𝒫 d𝓛 = α (π/β)/sin(2π/β) (closed form; ≈ 0.9361 for the defaults). Not 1.
    pub fn mass(&self) -> f64 {
        let pb = std::f64::consts::PI / self.beta;
        self.alpha * pb / (2.0 * pb).sin()
    }

    /// 𝓛_max 𝒫 as a function of u = 𝓛/𝓛_max: α u/(1 + u^β) (the density per unit of u).
    pub fn density_u(&self, u: f64) -> f64 {
        self.alpha * u / (1.0 + u.powf(self.beta))
    }

    /// eq. (S3): 𝓛_max/𝓛*∞ = √(P*/P) 𝓕(I). Not validated.
    pub fn l_max_ratio(&self, i: f64, p_over_pstar: f64) -> f64 {
        self.f_coeff * i.powf(self.f_exponent) / p_over_pstar.sqrt()
    }
}

/// eq. (S1) evaluated: the contact-averaged friction and its error bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AveragedFriction {
    /// μ̄_p = ∫ μ_p 𝒫 d𝓛 / ∫ 𝒫 d𝓛 (normalised; see [`ExtendedMeanField`]).
    pub mu_p_bar: f64,
    /// Bound on |computed − exact| μ̄_p: the analytic truncation bound of this evaluation plus
    /// [`QUADRATURE_ERROR_BOUND`].
    pub error_bound: f64,
    /// Number of friction-law evaluations used.
    pub evaluations: usize,
}

/// Truncation tolerance: each of the two neglected tails of ∫ (μ_p − μ_lub) 𝒫 d𝓛 is bounded
/// analytically by `TAIL_TOLERANCE × ∫𝒫 d𝓛`, i.e. costs at most this much in μ̄_p.
pub const TAIL_TOLERANCE: f64 = 1e-11;
/// Bound on the Gauss–Legendre discretisation error of μ̄_p over the truncated range. Not proven:
/// the rule's predicted error is ~1e-15 (see `Plan::h`), and the tests check the total against
/// an independent trapezoid reference (accurate to < 1e-13) for ΔL in [0.05, 5], β in [2.2, 6],
/// ln(𝓛_max/𝓛*∞) in [−18, 9], b̃ in {0.3, 5}.
pub const QUADRATURE_ERROR_BOUND: f64 = 1e-11;

/// Gauss–Legendre nodes per panel.
const GL_NODES: usize = 10;
/// Panel width as a fraction of the half-width of the integrand's strip of analyticity.
const PANEL_FRACTION: f64 = 0.75;

/// Quadrature plan in w = ln(𝓛/𝓛_max): panel width and per-node factors that depend only on
/// (β, ΔL), so an evaluation needs three `exp` per panel and none per node.
#[derive(Clone, Debug, PartialEq)]
struct Plan {
    law: FrictionLaw,
    dist: ContactDistribution,
    /// Panel width H = 0.75 min(π/β, π ΔL/2). min(π/β, π ΔL/2) is the distance from the real axis
    /// to the nearest poles of 1/(1 + e^{βw}) and of the friction law in w, so each panel's
    /// Bernstein ellipse of parameter ρ ≈ 5.5 stays clear of them and the 10-point rule converges
    /// like ρ^{−20} ≈ 1e-15.
    h: f64,
    /// Per node: weight (scaled to the panel), e^{2x}, e^{βx}, e^{2x/ΔL}, x the offset in [0, H].
    w: [f64; GL_NODES],
    e2: [f64; GL_NODES],
    eb: [f64; GL_NODES],
    es: [f64; GL_NODES],
}

impl Plan {
    fn new(law: FrictionLaw, dist: ContactDistribution) -> Plan {
        let strip =
            (std::f64::consts::PI / dist.beta).min(std::f64::consts::FRAC_PI_2 * law.delta_l);
        let h = PANEL_FRACTION * strip;
        let (xs, ws) = gauss_legendre(GL_NODES);
        let mut p = Plan {
            law,
            dist,
            h,
            w: [0.0; GL_NODES],
            e2: [0.0; GL_NODES],
            eb: [0.0; GL_NODES],
            es: [0.0; GL_NODES],
        };
        for j in 0..GL_NODES {
            let x = 0.5 * h * (1.0 + xs[j]);
            p.w[j] = 0.5 * h * ws[j];
            p.e2[j] = (2.0 * x).exp();
            p.eb[j] = (dist.beta * x).exp();
            p.es[j] = (2.0 * x / law.delta_l).exp();
        }
        p
    }

    /// μ̄_p for ln(𝓛_max/𝓛*∞) = `ln_lam`, b̃ = `b_tilde` (both finite, b̃ ≥ 0).
    ///
    /// Write μ_p = μ_lub(b̃) + D with 0 ≤ D ≤ D_max = Δ(1 − r), D = Δ(1 − r)²/(s(1 + r) + 1 − r),
    /// s = (𝓛/𝓛*∞)^{2/ΔL} (see [`FrictionLaw::mu_p`]). Then, with N = ∫𝒫 d𝓛 in closed form,
    /// μ̄_p = μ_lub + (1/N) ∫ D(w) α e^{2w}/(1 + e^{βw}) dw over w = ln u ∈ ℝ. The D-integrand is
    /// bounded by D_max α e^{2w} below, and above by
    /// min(D_max α e^{(2−β)w}, C α λ^{−2/ΔL} e^{−(β−2+2/ΔL)w}) with C = Δ(1 − r)²/(1 + r),
    /// λ = 𝓛_max/𝓛*∞; the range [w_a, w_b] is chosen so that each tail is ≤ [`TAIL_TOLERANCE`].
    fn average(&self, ln_lam: f64, b_tilde: f64, normalise: bool) -> AveragedFriction {
        let law = &self.law;
        let dist = &self.dist;
        let mass = dist.mass();
        let norm = if normalise { mass } else { 1.0 };
        let r = (-b_tilde).exp().min(1.0);
        let one_m_r = 1.0 - r;
        let span = law.mu_dry - law.mu_lub_inf;
        let mu_lub = law.mu_lub_inf + span * r;
        if one_m_r <= 0.0 {
            // b̃ = 0: the law is the constant μ_dry.
            return AveragedFriction {
                mu_p_bar: law.mu_dry * mass / norm,
                error_bound: 0.0,
                evaluations: 0,
            };
        }
        let (alpha, beta) = (dist.alpha, dist.beta);
        let d_max = span * one_m_r;
        let c = span * one_m_r * one_m_r / (1.0 + r);
        let two_dl = 2.0 / law.delta_l;
        let k = beta - 2.0 + two_dl;
        // Tolerance on the raw integral, scaled by the mass so each tail costs ≤ TAIL_TOLERANCE in μ̄_p.
        let tol = TAIL_TOLERANCE * mass;
        // Lower tail: ∫_{-∞}^{w_a} D_max α e^{2w} dw = D_max α e^{2 w_a}/2.
        let w_a = 0.5 * (2.0 * tol / (d_max * alpha)).ln();
        let upper_tail = |w: f64| {
            let t1 = d_max * alpha * ((2.0 - beta) * w).exp() / (beta - 2.0);
            let t2 = c * alpha * (-two_dl * ln_lam - k * w).exp() / k;
            t1.min(t2)
        };
        let w_b1 = (d_max * alpha / ((beta - 2.0) * tol)).ln() / (beta - 2.0);
        let w_b2 = ((c * alpha / (k * tol)).ln() - two_dl * ln_lam) / k;
        let w_b = w_b1.min(w_b2);
        let lower_tail = d_max * alpha * (2.0 * w_a).exp() / 2.0;
        let mut sum = 0.0;
        let mut evaluations = 0;
        let tails = if w_b <= w_a {
            // All the mass above w_a is lubricated to within tol: the D-integral is the two tails.
            lower_tail + upper_tail(w_a)
        } else {
            let n_panels = ((w_b - w_a) / self.h).ceil() as usize;
            let w_end = w_a + n_panels as f64 * self.h;
            for p in 0..n_panels {
                let w0 = w_a + p as f64 * self.h;
                let e2 = (2.0 * w0).exp();
                let eb = (beta * w0).exp();
                // s at the panel start; may underflow to 0 (D = D_max) or overflow to ∞ (D = 0),
                // both correct limits.
                let es = (two_dl * (w0 + ln_lam)).exp();
                let mut panel = 0.0;
                for j in 0..GL_NODES {
                    let hw = e2 * self.e2[j] / (1.0 + eb * self.eb[j]);
                    let s = es * self.es[j];
                    let d = c * (1.0 + r) / (s * (1.0 + r) + one_m_r);
                    panel += self.w[j] * hw * d;
                }
                sum += panel;
            }
            evaluations = n_panels * GL_NODES;
            lower_tail + upper_tail(w_end)
        };
        let integral = alpha * sum;
        AveragedFriction {
            mu_p_bar: (mu_lub * mass + integral) / norm,
            error_bound: (tails + QUADRATURE_ERROR_BOUND * norm) / norm,
            evaluations,
        }
    }
}

/// Nodes and weights of the n-point Gauss–Legendre rule on [−1, 1] (Newton on P_n).
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let nf = n as f64;
    for k in 0..n {
        let mut z = (std::f64::consts::PI * (k as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for m in 2..=n {
                let mf = m as f64;
                let p2 = ((2.0 * mf - 1.0) * z * p1 - (mf - 1.0) * p0) / mf;
                p0 = p1;
                p1 = p2;
            }
            dp = nf * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[k] = z;
        w[k] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// The extended mean-field model of Appendix A: μ̄_p(I, b̃) from eq. (S1) with the distribution
/// eqs. (S2)–(S3), then μ and φ from eqs. (2)–(3) at μ̄_p.
///
/// **Normalisation.** With α = 0.55, β = 2.65, ∫𝒫 d𝓛 = 0.9361, not 1. We divide eq. (S1) by it:
/// μ̄_p = ∫ μ_p 𝒫 d𝓛 / ∫ 𝒫 d𝓛. Otherwise a constant law μ_p would give μ̄_p = 0.94 μ_p, and the
/// dry limit (P ≫ P*) would not reproduce the dry Coulombic curve the paper shows in Fig. 8.
/// Normalising makes a constant law map to itself. The raw integral is available as
/// [`ExtendedMeanField::mu_p_bar_unnormalised`].
///
/// **Accuracy.** The integral is computed in w = ln(𝓛/𝓛_max) on a truncated range with an analytic
/// bound on each tail (each ≤ [`TAIL_TOLERANCE`]), by composite 10-point Gauss–Legendre on panels
/// no wider than the analyticity strip; [`AveragedFriction::error_bound`] reports the total bound.
#[derive(Clone, Debug)]
pub struct ExtendedMeanField {
    /// The friction law and closure (shared with the basic model).
    pub base: MeanField,
    /// The contact distribution, eqs. (S2)–(S3).
    pub dist: ContactDistribution,
    plan: Plan,
}

impl ExtendedMeanField {
    /// Validates the law and the distribution and precomputes the quadrature plan.
    pub fn new(
        base: MeanField,
        dist: ContactDistribution,
    ) -> Result<ExtendedMeanField, PhysicsError> {
        base.law.validate()?;
        dist.validate()?;
        let plan = Plan::new(base.law, dist);
        Ok(ExtendedMeanField { base, dist, plan })
    }

    fn averaged(
        &self,
        i: f64,
        p_over_pstar: f64,
        b_tilde: f64,
        normalise: bool,
    ) -> Result<AveragedFriction, PhysicsError> {
        check_state(i, p_over_pstar, b_tilde)?;
        let ln_lam =
            self.dist.f_coeff.ln() + self.dist.f_exponent * i.ln() - 0.5 * p_over_pstar.ln();
        if self.plan.law == self.base.law && self.plan.dist == self.dist {
            Ok(self.plan.average(ln_lam, b_tilde, normalise))
        } else {
            // The public fields were changed after construction: re-validate, plan afresh.
            self.base.law.validate()?;
            self.dist.validate()?;
            Ok(Plan::new(self.base.law, self.dist).average(ln_lam, b_tilde, normalise))
        }
    }

    /// eq. (S1), normalised by ∫𝒫 d𝓛 (see the type's documentation), with its error bound.
    pub fn mu_p_bar(
        &self,
        i: f64,
        p_over_pstar: f64,
        b_tilde: f64,
    ) -> Result<AveragedFriction, PhysicsError> {
        self.averaged(i, p_over_pstar, b_tilde, true)
    }

    /// eq. (S1) literally, ∫ μ_p 𝒫 d𝓛 without dividing by ∫𝒫 d𝓛 ≈ 0.94 (for comparison only).
    pub fn mu_p_bar_unnormalised(
        &self,
        i: f64,
        p_over_pstar: f64,
        b_tilde: f64,
    ) -> Result<AveragedFriction, PhysicsError> {
        self.averaged(i, p_over_pstar, b_tilde, false)
    }

    /// μ, φ and μ̄_p at (I, P/P*, b̃): eqs. (S1)–(S3), then (2)–(3).
    pub fn eval(&self, i: f64, p_over_pstar: f64, b_tilde: f64) -> Result<FlowPoint, PhysicsError> {
        let avg = self.mu_p_bar(i, p_over_pstar, b_tilde)?;
        Ok(self.base.point(i, avg.mu_p_bar))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_is_exact_to_degree_19() {
        let (x, w) = gauss_legendre(GL_NODES);
        assert!((w.iter().sum::<f64>() - 2.0).abs() < 1e-14);
        for deg in 0..=19 {
            let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(deg)).sum();
            let exact = if deg % 2 == 1 {
                0.0
            } else {
                2.0 / (deg as f64 + 1.0)
            };
            assert!((q - exact).abs() < 1e-14, "degree {deg}: {q} vs {exact}");
        }
        // Degree 20 is not integrated exactly (the rule really has 10 nodes).
        let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(20)).sum();
        assert!((q - 2.0 / 21.0).abs() > 1e-6);
    }

    #[test]
    fn plan_panels_integrate_the_distribution_to_its_closed_form_mass() {
        // The same panels and per-node factors as `Plan::average`, with D ≡ 1, over a range whose
        // upper tail α e^{(2−β)w}/(β−2) is below 1e-13: ∫ α e^{2w}/(1+e^{βw}) dw = α (π/β)/sin(2π/β).
        for beta in [2.2, 2.65, 3.0, 4.0, 6.0] {
            for dl in [0.1, 0.9, 3.0] {
                let dist = ContactDistribution {
                    beta,
                    ..Default::default()
                };
                let plan = Plan::new(FrictionLaw::model(dl).unwrap(), dist);
                let w_a = -16.0;
                let w_b = (dist.alpha / ((beta - 2.0) * 1e-13)).ln() / (beta - 2.0);
                let n = ((w_b - w_a) / plan.h).ceil() as usize;
                let mut sum = 0.0;
                for p in 0..n {
                    let w0 = w_a + p as f64 * plan.h;
                    let (e2, eb) = ((2.0 * w0).exp(), (beta * w0).exp());
                    for j in 0..GL_NODES {
                        sum += plan.w[j] * e2 * plan.e2[j] / (1.0 + eb * plan.eb[j]);
                    }
                }
                let got = dist.alpha * sum;
                assert!(
                    (got - dist.mass()).abs() < 1e-12,
                    "beta {beta} dl {dl}: {got} vs {}",
                    dist.mass()
                );
            }
        }
    }
}
