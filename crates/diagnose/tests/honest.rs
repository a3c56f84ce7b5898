//! The diagnosis on recordings it did not write (`outfamily.rs`): batch-to-batch offsets of a
//! laboratory are a random effect of the sample, not physics (a null with offsets answers
//! `none`), and a misfit that no candidate of the library explains answers `unexplained`, with
//! where it is, instead of a mechanism.

use sweep_diagnose::models::BaseKind;
use sweep_diagnose::outfamily::{campaign, Design, OofMechanism};
use sweep_diagnose::rheo::RheoProblem;

/// The small design with the laboratory's batch offsets and given errors.
fn design() -> Design {
    let lab = Design::lab_like();
    Design {
        offset_mu: lab.offset_mu,
        offset_phi: lab.offset_phi,
        ..Design::small()
    }
}

#[test]
fn batch_offsets_are_a_random_effect_not_a_mechanism() {
    let c = campaign(OofMechanism::None, &design(), 7003);
    let mut pts = c.points.clone();
    for p in &mut pts {
        p.mu_err = 0.008;
        p.phi_err = 0.002;
    }
    let d = RheoProblem::new(BaseKind::MeanField, None, pts)
        .unwrap()
        .run(false)
        .unwrap();
    assert_eq!(d.mechanism, "none", "{}", d.statement);
    // The offsets (σ 0.006 in μ against a point error of 0.008) are found, not absorbed as noise.
    let tau = d.base_parameters["tau_batch_mu"].value;
    assert!(tau > 0.2, "tau_batch_mu = {tau}");
    assert!(d.chi2_dof_before < 1.3, "{}", d.chi2_dof_before);
}

#[test]
fn a_misfit_outside_the_library_is_unexplained_and_located() {
    let c = campaign(OofMechanism::None, &Design::small(), 7004);
    let mut pts = c.points.clone();
    // Rate hardening of the coated grains' friction above I = 0.05, a step that no candidate
    // holds: + 0.05 in μ (six times the noise).
    for p in &mut pts {
        p.mu_err = 0.008;
        p.phi_err = 0.002;
        if p.b > 0.0 && p.i > 0.05 {
            p.mu += 0.05;
        }
    }
    let d = RheoProblem::new(BaseKind::MeanField, None, pts)
        .unwrap()
        .run(false)
        .unwrap();
    assert_eq!(d.mechanism, "unexplained", "{}", d.statement);
    let u = d.unexplained.as_ref().unwrap();
    assert!(!u.located.is_empty(), "{}", d.statement);
    assert!(u.best_fraction_explained < 0.8, "{}", d.statement);
    assert!(d.base_inadequate);
}
