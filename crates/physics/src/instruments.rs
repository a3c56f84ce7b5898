//! Instrument conversions: the annular pressure-imposed rheometer of Section 3 and the four-ball
//! tribometer of Section 4.1. SI units throughout.

use crate::check::{finite, non_negative, positive};
use crate::PhysicsError;

/// The annular shear cell of Section 3 (radii in m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnularRheometer {
    /// Inner radius R_in (m), 4.4 cm in the paper.
    pub r_in: f64,
    /// Outer radius R_out (m), 9.0 cm in the paper.
    pub r_out: f64,
}

impl Default for AnnularRheometer {
    fn default() -> Self {
        AnnularRheometer {
            r_in: crate::defaults::RHEOMETER_R_IN,
            r_out: crate::defaults::RHEOMETER_R_OUT,
        }
    }
}

/// One steady-state rheometer reading converted to the rheology.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RheometerPoint {
    /// Shear stress τ (Pa).
    pub tau: f64,
    /// Shear rate γ̇ (s⁻¹).
    pub shear_rate: f64,
    /// Bulk friction μ = τ/P.
    pub mu: f64,
    /// Volume fraction φ.
    pub phi: f64,
    /// Inertial number I = γ̇ d/√(P/ρ_g).
    pub i: f64,
}

impl AnnularRheometer {
    /// A cell with the given radii, 0 < `r_in` < `r_out`.
    pub fn new(r_in: f64, r_out: f64) -> Result<Self, PhysicsError> {
        let cell = AnnularRheometer { r_in, r_out };
        cell.validate()?;
        Ok(cell)
    }

    fn validate(&self) -> Result<(), PhysicsError> {
        positive("r_in", self.r_in)?;
        positive("r_out", self.r_out)?;
        if self.r_out <= self.r_in {
            return Err(crate::check::invalid("r_out", self.r_out, "must be > r_in"));
        }
        Ok(())
    }

    /// Mean radial position r̄ = (R_out + R_in)/2 (m).
    pub fn mean_radius(&self) -> f64 {
        0.5 * (self.r_out + self.r_in)
    }

    /// Annulus area π(R_out² − R_in²) (m²).
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * (self.r_out * self.r_out - self.r_in * self.r_in)
    }

    /// τ = Γ/(π r̄ (R_out² − R_in²)) (Pa) from the torque Γ (N m, ≥ 0).
    pub fn shear_stress(&self, torque: f64) -> Result<f64, PhysicsError> {
        self.validate()?;
        non_negative("torque", torque)?;
        Ok(torque / (self.mean_radius() * self.area()))
    }

    /// γ̇ = ω r̄/h (s⁻¹) from the angular velocity ω (rad s⁻¹, ≥ 0) and the gap h (m, > 0).
    pub fn shear_rate(&self, omega: f64, gap: f64) -> Result<f64, PhysicsError> {
        self.validate()?;
        non_negative("omega", omega)?;
        positive("gap", gap)?;
        Ok(omega * self.mean_radius() / gap)
    }

    /// φ = (m_g/ρ_g)/(π(R_out² − R_in²) h) from the grain mass m_g (kg), the grain density
    /// ρ_g (kg m⁻³) and the gap h (m).
    pub fn volume_fraction(
        &self,
        grain_mass: f64,
        rho_g: f64,
        gap: f64,
    ) -> Result<f64, PhysicsError> {
        self.validate()?;
        positive("grain_mass", grain_mass)?;
        positive("rho_g", rho_g)?;
        positive("gap", gap)?;
        Ok(grain_mass / rho_g / (self.area() * gap))
    }

    /// All of Section 3 at once: torque Γ (N m), angular velocity ω (rad s⁻¹), gap h (m), grain
    /// mass m_g (kg), imposed pressure P (Pa), grain diameter d (m), grain density ρ_g (kg m⁻³).
    #[allow(clippy::too_many_arguments)]
    pub fn convert(
        &self,
        torque: f64,
        omega: f64,
        gap: f64,
        grain_mass: f64,
        pressure: f64,
        d: f64,
        rho_g: f64,
    ) -> Result<RheometerPoint, PhysicsError> {
        let tau = self.shear_stress(torque)?;
        let shear_rate = self.shear_rate(omega, gap)?;
        let phi = self.volume_fraction(grain_mass, rho_g, gap)?;
        positive("pressure", pressure)?;
        let i = inertial_number(shear_rate, d, pressure, rho_g)?;
        Ok(RheometerPoint {
            tau,
            shear_rate,
            mu: tau / pressure,
            phi,
            i,
        })
    }
}

/// I = γ̇ d/√(P/ρ_g) from the shear rate (s⁻¹), grain diameter (m), pressure (Pa) and grain
/// density (kg m⁻³).
pub fn inertial_number(
    shear_rate: f64,
    d: f64,
    pressure: f64,
    rho_g: f64,
) -> Result<f64, PhysicsError> {
    non_negative("shear_rate", shear_rate)?;
    positive("d", d)?;
    positive("pressure", pressure)?;
    positive("rho_g", rho_g)?;
    finite(
        "inertial_number",
        shear_rate * d / (pressure / rho_g).sqrt(),
    )
}

/// One four-ball reading converted to contact quantities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FourBallPoint {
    /// Tangential force per contact F_t = 4𝒯 cos(π/6)/(3d) (N).
    pub f_t: f64,
    /// Normal force per contact F_n = N/(3 cos(π/6)) (N).
    pub f_n: f64,
    /// μ_p = F_t/F_n.
    pub mu_p: f64,
    /// Sliding velocity V = Ω d/2 (m s⁻¹).
    pub v: f64,
}

/// Section 4.1: tangential force per contact F_t = 4𝒯 cos(π/6)/(3d) (N) from the torque 𝒯 (N m)
/// and the ball diameter d (m).
pub fn four_ball_tangential_force(torque: f64, d: f64) -> Result<f64, PhysicsError> {
    non_negative("torque", torque)?;
    positive("d", d)?;
    Ok(4.0 * torque * (std::f64::consts::PI / 6.0).cos() / (3.0 * d))
}

/// Section 4.1: normal force per contact F_n = N/(3 cos(π/6)) (N) from the normal load N (N).
pub fn four_ball_normal_force(normal_load: f64) -> Result<f64, PhysicsError> {
    positive("normal_load", normal_load)?;
    Ok(normal_load / (3.0 * (std::f64::consts::PI / 6.0).cos()))
}

/// Section 4.1: sliding velocity V = Ω d/2 (m s⁻¹) from the rotation rate Ω (rad s⁻¹).
pub fn four_ball_sliding_velocity(omega: f64, d: f64) -> Result<f64, PhysicsError> {
    non_negative("omega", omega)?;
    positive("d", d)?;
    Ok(omega * d / 2.0)
}

/// Section 4.1 in one call: torque 𝒯 (N m), normal load N (N), rotation rate Ω (rad s⁻¹),
/// ball diameter d (m). μ_p = F_t/F_n = 4𝒯 cos²(π/6)/(N d) = 3𝒯/(N d).
pub fn four_ball(
    torque: f64,
    normal_load: f64,
    omega: f64,
    d: f64,
) -> Result<FourBallPoint, PhysicsError> {
    let f_t = four_ball_tangential_force(torque, d)?;
    let f_n = four_ball_normal_force(normal_load)?;
    let v = four_ball_sliding_velocity(omega, d)?;
    Ok(FourBallPoint {
        f_t,
        f_n,
        mu_p: f_t / f_n,
        v,
    })
}
