//! The particle-scale tribology: coating thickness (eq. 1), lubrication number (eq. 5), μ_lub(b̃)
//! (eq. 4), 𝓛* (eq. 7), the friction law (eqs. 6 and 8), P* (eq. 10), and the mean and
//! per-contact lubrication ratios (eqs. 9 and 13).

use crate::check::{finite, invalid, non_negative, positive};
use crate::PhysicsError;

/// eq. (1): mean coating thickness b (m) from the masses of polymer `m_polymer` and grains
/// `m_grains` (kg, any common unit), the grain diameter `d_m` (m) and the densities (kg m⁻³),
/// assuming the polymer spreads uniformly over monodisperse spheres:
/// b = d/2 [(1 + m_p ρ_g/(m_g ρ_p))^{1/3} − 1].
///
/// Computed as `d/2 · expm1(ln1p(x)/3)` so that very thin coatings keep full precision.
pub fn coating_thickness(
    d_m: f64,
    m_polymer: f64,
    m_grains: f64,
    rho_g: f64,
    rho_p: f64,
) -> Result<f64, PhysicsError> {
    positive("d_m", d_m)?;
    non_negative("m_polymer", m_polymer)?;
    positive("m_grains", m_grains)?;
    positive("rho_g", rho_g)?;
    positive("rho_p", rho_p)?;
    let x = m_polymer * rho_g / (m_grains * rho_p);
    let b = 0.5 * d_m * (x.ln_1p() / 3.0).exp_m1();
    finite("coating_thickness", b)
}

/// eq. (5): lubrication number 𝓛 = η V b / F_n (dimensionless) from the viscosity `eta` (Pa s),
/// the sliding speed `v` (m s⁻¹, ≥ 0), the coating thickness `b` (m, ≥ 0) and the normal force
/// `f_n` (N, > 0).
pub fn lubrication_number(eta: f64, v: f64, b: f64, f_n: f64) -> Result<f64, PhysicsError> {
    positive("eta", eta)?;
    non_negative("v", v)?;
    non_negative("b", b)?;
    positive("f_n", f_n)?;
    finite("lubrication_number", eta * v * b / f_n)
}

/// eq. (10): the pressure scale P* = (η b)² / (ρ_g d⁴ 𝓛*∞²) (Pa) that controls the bulk
/// lubrication transition. `b = 0` (uncoated) gives P* = 0: P/P* is then infinite and the
/// material is always dry.
pub fn p_star(eta: f64, b: f64, rho_g: f64, d: f64, l_star_inf: f64) -> Result<f64, PhysicsError> {
    positive("eta", eta)?;
    non_negative("b", b)?;
    positive("rho_g", rho_g)?;
    positive("d", d)?;
    positive("l_star_inf", l_star_inf)?;
    let eb = eta * b;
    let d2 = d * d;
    finite(
        "p_star",
        eb * eb / (rho_g * d2 * d2 * l_star_inf * l_star_inf),
    )
}

/// eq. (9): 𝓛̄/𝓛*∞ = I √(P*/P) from the inertial number `i` and `p_over_pstar` = P/P*.
/// Hot path, not validated: use [`mean_lubrication_ratio_checked`] for untrusted input.
#[inline]
pub fn mean_lubrication_ratio(i: f64, p_over_pstar: f64) -> f64 {
    i / p_over_pstar.sqrt()
}

/// eq. (9), validated: `i` > 0 and `p_over_pstar` > 0, both finite.
pub fn mean_lubrication_ratio_checked(i: f64, p_over_pstar: f64) -> Result<f64, PhysicsError> {
    positive("i", i)?;
    positive("p_over_pstar", p_over_pstar)?;
    finite(
        "mean_lubrication_ratio",
        mean_lubrication_ratio(i, p_over_pstar),
    )
}

/// eq. (13): per-contact 𝓛ᵢ/𝓛*∞ = Vᵢ d² √(ρ_g P*) / F_nᵢ from the sliding speed `v` (m s⁻¹),
/// normal force `f_n` (N), grain diameter `d` (m), grain density `rho_g` (kg m⁻³) and P* (Pa).
/// Hot path for the DEM, not validated. A contact with `f_n <= 0` (touching, unloaded) gets
/// +∞, i.e. fully lubricated, which [`FrictionLaw::mu_p`] maps to μ_lub(b̃) without NaN; the
/// Coulomb cap μ F_n is zero there anyway.
#[inline]
pub fn contact_lubrication_ratio(v: f64, f_n: f64, d: f64, rho_g: f64, p_star: f64) -> f64 {
    if f_n > 0.0 {
        v.abs() * d * d * (rho_g * p_star).sqrt() / f_n
    } else {
        f64::INFINITY
    }
}

/// The coated-grain friction law of eqs. (4), (7) and (8): μ_p as a function of 𝓛/𝓛*∞ and
/// b̃ = b/B, with dry friction `mu_dry`, thick-coating asymptote `mu_lub_inf` and transition
/// width `delta_l` (in units of the natural log of 𝓛).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionLaw {
    /// Dry (uncoated) friction μ_dry; the low-𝓛 limit.
    pub mu_dry: f64,
    /// Lubricated friction for an infinitely thick coating μ_lub∞, eq. (4).
    pub mu_lub_inf: f64,
    /// Width ΔL of the transition in ln 𝓛, eq. (6).
    pub delta_l: f64,
}

impl FrictionLaw {
    /// Validated constructor: `0 <= mu_lub_inf < mu_dry`, `delta_l > 0`, all finite.
    pub fn new(mu_dry: f64, mu_lub_inf: f64, delta_l: f64) -> Result<Self, PhysicsError> {
        let law = FrictionLaw {
            mu_dry,
            mu_lub_inf,
            delta_l,
        };
        law.validate()?;
        Ok(law)
    }

    /// The paper's model law (Section 6): μ_dry = 0.5, μ_lub∞ = 0.05, with the given ΔL.
    pub fn model(delta_l: f64) -> Result<Self, PhysicsError> {
        Self::new(
            crate::defaults::MODEL_MU_DRY,
            crate::defaults::MODEL_MU_LUB_INF,
            delta_l,
        )
    }

    /// Checks the invariants of [`FrictionLaw::new`] (the fields are public, so a law built as a
    /// struct literal is re-checked by every validated entry point).
    pub fn validate(&self) -> Result<(), PhysicsError> {
        finite("mu_dry", self.mu_dry)?;
        non_negative("mu_lub_inf", self.mu_lub_inf)?;
        if self.mu_lub_inf >= self.mu_dry {
            return Err(invalid(
                "mu_lub_inf",
                self.mu_lub_inf,
                &format!("must be < mu_dry = {}", self.mu_dry),
            ));
        }
        positive("delta_l", self.delta_l)?;
        Ok(())
    }

    /// eq. (4): μ_lub(b̃) = (μ_dry − μ_lub∞) e^{−b̃} + μ_lub∞, the high-𝓛 plateau. μ_lub(0) = μ_dry.
    /// Negative or NaN b̃ is treated as 0 (never NaN, never above μ_dry).
    #[inline]
    pub fn mu_lub(&self, b_tilde: f64) -> f64 {
        (self.mu_dry - self.mu_lub_inf) * (-b_tilde).exp().min(1.0) + self.mu_lub_inf
    }

    /// eq. (7): 𝓛*/𝓛*∞ = exp{ΔL artanh[(μ_lub∞ − μ_lub(b̃))/(μ_dry − μ_lub∞)]}
    /// = exp{−ΔL artanh(e^{−b̃})}. It tends to 0 as b̃ → 0 (where the law is constant anyway) and
    /// to 1 as b̃ → ∞. Negative or NaN b̃ is treated as 0.
    #[inline]
    pub fn l_star_ratio(&self, b_tilde: f64) -> f64 {
        let r = (-b_tilde).exp().min(1.0);
        (-self.delta_l * r.atanh()).exp()
    }

    /// eq. (6) written with 𝓛/𝓛* (not 𝓛/𝓛*∞): the tanh interpolation between μ_dry and
    /// μ_lub(b̃). Kept as a separate function so the tests can check eq. (8) = eq. (6) ∘ eq. (7).
    pub fn mu_p_eq6(&self, l_over_l_star: f64, b_tilde: f64) -> f64 {
        let mu_lub = self.mu_lub(b_tilde);
        let t = (l_over_l_star.ln() / self.delta_l).tanh();
        0.5 * (self.mu_dry + mu_lub) - 0.5 * (self.mu_dry - mu_lub) * t
    }

    /// eq. (8): μ_p(𝓛/𝓛*∞, b̃). Hot path (DEM contacts, mean-field sweeps): no validation.
    ///
    /// With r = e^{−b̃}, Δ = μ_dry − μ_lub∞ and s = (𝓛/𝓛*∞)^{2/ΔL}, eq. (8) is algebraically
    /// μ_p = μ_lub(b̃) + Δ (1 − r)² / (s (1 + r) + 1 − r)
    /// (use tanh x = (s − 1)/(s + 1) with s = e^{2x}). This form has no cancellation, costs one
    /// power ([`crate::pow::powf_lanes`], the same bits on every platform) and one `exp`, and
    /// is exact at both ends: `l_ratio = 0` gives μ_dry, `+∞` gives
    /// μ_lub(b̃). Negative or NaN `l_ratio` is treated as 0 and negative or NaN b̃ as 0 (dry), so the
    /// result is never NaN.
    #[inline]
    pub fn mu_p(&self, l_ratio: f64, b_tilde: f64) -> f64 {
        // r = e^{-b̃} in [0, 1]; `min` also maps NaN to 1 (dry).
        let r = (-b_tilde).exp().min(1.0);
        let one_m_r = 1.0 - r;
        if one_m_r <= 0.0 {
            return self.mu_dry;
        }
        let span = self.mu_dry - self.mu_lub_inf;
        let l = if l_ratio > 0.0 { l_ratio } else { 0.0 };
        let s = crate::pow::powf_lanes([l], 2.0 / self.delta_l)[0];
        self.mu_lub_inf + span * r + span * one_m_r * one_m_r / (s * (1.0 + r) + one_m_r)
    }

    /// eq. (8) at ln(𝓛/𝓛*∞) instead of 𝓛/𝓛*∞: the same algebra with s = e^{2 ln(𝓛/𝓛*∞)/ΔL},
    /// one `exp` in place of the platform-independent power of [`FrictionLaw::mu_p`]. For
    /// averages over spreads of ln 𝓛 (quadrature nodes in ln 𝓛), where it is the hot path; it
    /// agrees with `mu_p` to rounding but not bitwise, so the DEM keeps `mu_p`.
    #[inline]
    pub fn mu_p_ln(&self, ln_l_ratio: f64, b_tilde: f64) -> f64 {
        let r = (-b_tilde).exp().min(1.0);
        let one_m_r = 1.0 - r;
        if one_m_r <= 0.0 {
            return self.mu_dry;
        }
        let span = self.mu_dry - self.mu_lub_inf;
        // ln 𝓛 = −∞ (𝓛 = 0) gives s = 0, μ_dry; NaN is treated as 𝓛 = 0.
        let x = 2.0 * ln_l_ratio / self.delta_l;
        let s = if x.is_nan() { 0.0 } else { x.min(700.0).exp() };
        self.mu_lub_inf + span * r + span * one_m_r * one_m_r / (s * (1.0 + r) + one_m_r)
    }

    /// eq. (8), validated: the law itself, `l_ratio` ≥ 0 and b̃ ≥ 0, all finite.
    pub fn mu_p_checked(&self, l_ratio: f64, b_tilde: f64) -> Result<f64, PhysicsError> {
        self.validate()?;
        non_negative("l_ratio", l_ratio)?;
        non_negative("b_tilde", b_tilde)?;
        Ok(self.mu_p(l_ratio, b_tilde))
    }
}
