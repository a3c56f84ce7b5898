//! Section 3 (annular rheometer) and Section 4.1 (four-ball tribometer) conversions at
//! hand-computed points (evaluated independently with Python).

use sweep_physics::instruments::*;
use sweep_physics::PhysicsError;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

#[test]
fn rheometer_geometry_and_conversions() {
    let cell = AnnularRheometer::default();
    assert_eq!((cell.r_in, cell.r_out), (0.044, 0.090));
    assert!(close(cell.mean_radius(), 0.067));
    // π (0.09² − 0.044²) = π × 0.006164.
    assert!(close(cell.area(), std::f64::consts::PI * 0.006164));
    // τ = Γ/(π r̄ (R_out² − R_in²)): Γ = 1 N m → 770.7485... Pa.
    let tau = cell.shear_stress(1.0).unwrap();
    assert!(
        close(tau, 1.0 / (std::f64::consts::PI * 0.067 * 0.006164)),
        "{tau}"
    );
    assert!((tau - 770.7485112976422).abs() < 1e-9, "{tau}");
    // γ̇ = ω r̄/h: ω = 1 rad/s, h = 2 cm → 3.35 s⁻¹.
    assert!(close(cell.shear_rate(1.0, 0.02).unwrap(), 3.35));
    // φ = (m_g/ρ_g)/(π(R_out²−R_in²) h): 0.3 kg in a 1 cm gap → 0.61968...
    let phi = cell.volume_fraction(0.3, 2500.0, 0.01).unwrap();
    assert!((phi - 0.619681).abs() < 1e-6, "{phi}");
    // I = γ̇ d/√(P/ρ_g): γ̇ = 10 s⁻¹, d = 3 mm, P = 2500 Pa → 0.03.
    assert!(close(
        inertial_number(10.0, 3e-3, 2500.0, 2500.0).unwrap(),
        0.03
    ));
    let r = cell
        .convert(1.0, 1.0, 0.02, 0.3, 1000.0, 3e-3, 2500.0)
        .unwrap();
    assert!(close(r.mu, tau / 1000.0));
    assert!(close(r.i, 3.35 * 3e-3 / (1000.0f64 / 2500.0).sqrt()));
    assert!(close(r.phi, phi / 2.0));
}

#[test]
fn four_ball_conversions() {
    // F_t = 4𝒯 cos(π/6)/(3d), F_n = N/(3 cos(π/6)), μ_p = 3𝒯/(N d), V = Ω d/2.
    let c = (std::f64::consts::PI / 6.0).cos();
    let (t, n, om, d) = (1e-4, 0.5, 2.0, 3e-3);
    let p = four_ball(t, n, om, d).unwrap();
    assert!(close(p.f_t, 4.0 * t * c / (3.0 * d)));
    assert!(close(p.f_n, n / (3.0 * c)));
    assert!(close(p.mu_p, 3.0 * t / (n * d)));
    assert!(close(p.mu_p, 0.2));
    assert!(close(p.v, 3e-3));
    assert!(close(
        four_ball_tangential_force(1e-4, 3e-3).unwrap(),
        0.03849001794597505
    ));
    assert!(close(
        four_ball_normal_force(0.5).unwrap(),
        0.19245008972987526
    ));
}

#[test]
fn instrument_errors_name_the_parameter() {
    let cell = AnnularRheometer::default();
    let name = |e: PhysicsError| match e {
        PhysicsError::InvalidParameter { name, .. } => name,
        other => panic!("{other:?}"),
    };
    assert_eq!(name(cell.shear_rate(1.0, 0.0).unwrap_err()), "gap");
    assert_eq!(name(cell.shear_stress(f64::NAN).unwrap_err()), "torque");
    assert_eq!(
        name(cell.volume_fraction(-1.0, 2500.0, 0.01).unwrap_err()),
        "grain_mass"
    );
    assert_eq!(
        name(AnnularRheometer::new(0.09, 0.044).unwrap_err()),
        "r_out"
    );
    assert_eq!(
        name(inertial_number(1.0, 1e-3, 0.0, 2500.0).unwrap_err()),
        "pressure"
    );
    assert_eq!(
        name(four_ball(1e-4, 0.0, 1.0, 3e-3).unwrap_err()),
        "normal_load"
    );
    assert_eq!(name(four_ball(1e-4, 1.0, 1.0, -3e-3).unwrap_err()), "d");
}
