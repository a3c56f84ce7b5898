//! The evaluator against the physics crate called directly, and the defaults contract.

use std::path::Path;
use sweep_grid::{Grid, Model, PhysicsSettings};
use sweep_models::{Evaluator, Status};
use sweep_physics::{Closure, ContactDistribution, ExtendedMeanField, FrictionLaw, MeanField};

fn grid(models: &str, physics: &str) -> Grid {
    Grid::parse(
        &format!(
            "name: m\nmodels: [{models}]\ngrid:\n  P_over_Pstar: {{logspace: [-7, -3, 3]}}\n  b_tilde: [0.0, 3.5]\n  delta_L: [0.5, 0.9]\n  I: {{logspace: [-4, 0, 9]}}\n{physics}"
        ),
        "m.yaml",
        Path::new("."),
    )
    .unwrap()
}

#[test]
fn grid_defaults_are_the_physics_defaults() {
    let d = PhysicsSettings::default();
    assert_eq!(d.mu_dry, sweep_physics::defaults::MODEL_MU_DRY);
    assert_eq!(d.mu_lub_inf, sweep_physics::defaults::MODEL_MU_LUB_INF);
    let c = ContactDistribution::default();
    assert_eq!(
        (d.alpha, d.beta, d.f_coeff, d.f_exponent),
        (c.alpha, c.beta, c.f_coeff, c.f_exponent)
    );
}

#[test]
fn meanfield_points_equal_the_physics_crate() {
    let g = grid(
        "meanfield, meanfield_ext",
        "physics: {mu_dry: 0.45, mu_lub_inf: 0.04}\n",
    );
    let ev = Evaluator::new(&g, None).unwrap();
    let mut n_ext = 0;
    for p in g.iter() {
        let r = ev.evaluate(&p);
        assert_eq!(r.status, Status::Ok, "{p:?}: {:?}", r.error);
        let law = FrictionLaw::new(0.45, 0.04, p.delta_l).unwrap();
        let mf = MeanField::new(law, Closure::paper_default());
        let want = match p.model {
            Model::MeanField => mf.eval(p.i, p.p_over_pstar, p.b_tilde).unwrap(),
            _ => {
                n_ext += 1;
                ExtendedMeanField::new(mf, ContactDistribution::default())
                    .unwrap()
                    .eval(p.i, p.p_over_pstar, p.b_tilde)
                    .unwrap()
            }
        };
        assert_eq!(r.mu, Some(want.mu), "{p:?}");
        assert_eq!(r.phi, Some(want.phi));
        assert_eq!(r.mu_p_eff, Some(want.mu_p_eff));
        assert!(r.wall_time_s >= 0.0 && r.dem.is_none() && r.error.is_none());
    }
    assert_eq!(n_ext, 108);
    // The batch path gives the same numbers.
    let pts: Vec<_> = g.iter().take(20).collect();
    let batch = ev.evaluate_batch(&pts);
    for (p, r) in pts.iter().zip(&batch) {
        assert_eq!(r.mu, ev.evaluate(p).mu);
    }
}

#[test]
fn a_named_closure_table_must_be_loaded() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("c.csv"), "mu_p,mu_c\n").unwrap();
    let text = "name: m\nmodels: [meanfield]\ngrid:\n  P_over_Pstar: [1e-5]\n  b_tilde: [1]\n  delta_L: [0.9]\n  I: [0.1]\nphysics: {closure_table: c.csv}\n";
    let g = Grid::parse(text, "m.yaml", dir.path()).unwrap();
    let e = Evaluator::new(&g, None).err().unwrap().to_string();
    assert!(e.contains("c.csv") && e.contains("not loaded"), "{e}");
}
