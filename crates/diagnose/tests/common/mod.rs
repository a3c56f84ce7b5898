//! What several diagnosis tests build from the synthetic truth.

use sweep_diagnose::models::CLOSURE_K2;
use sweep_diagnose::truth::TruthMaterial;
use sweep_physics::{Closure, ClosureParams};

/// The truth material's closure in the candidate models' form: the sigmoid in μ_p between its
/// lubricated (`zero`) and dry end values, μ_dry = 0.5.
pub fn truth_closure(m: &TruthMaterial) -> Closure {
    let cp = |a: [f64; 5]| ClosureParams {
        mu_c: a[0],
        mu_d: a[1],
        i0: a[2],
        phi_c: a[3],
        phi_m: a[4],
    };
    Closure::sigmoid(cp(m.zero), cp(m.dry), 0.5, CLOSURE_K2.sqrt()).unwrap()
}
