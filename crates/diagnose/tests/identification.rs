//! The proof on concealed data, reduced for CI: every mechanism at its documented strength ×
//! 2 seeds, plus 4 null data sets, diagnosed blind; the targets of issue 8 are asserted on this
//! matrix (≥ 95 % identification, ≤ 5 % false positives, ≥ 90 % coverage). The full matrix is
//! `scripts/diagnose/confusion.sh` (docs/diagnose-confusion.md). Tribology likewise.

use sweep_diagnose::truth::{Hidden, TriboHidden};
use sweep_diagnose::validation::{markdown, rheology_trial, summarise, tribology_trial, Trial};

fn run(jobs: Vec<(&'static str, f64, u64)>, tribo: bool) -> Vec<Trial> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(&(name, x, seed)) = jobs.get(k) else {
                    break;
                };
                let t = if tribo {
                    tribology_trial(name, x, seed, true)
                } else {
                    rheology_trial(name, x, seed, true)
                };
                out.lock()
                    .unwrap()
                    .push((k, t.unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"))));
            });
        }
    });
    let mut v = out.into_inner().unwrap();
    v.sort_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, t)| t).collect()
}

#[test]
fn rheology_reduced_matrix_meets_targets() {
    let names = [
        "contact_distribution",
        "cohesion",
        "coating_heterogeneity",
        "wall_slip",
        "particle_stiffness",
    ];
    let mut jobs = Vec::new();
    for name in names {
        for seed in [11, 12] {
            jobs.push((name, Hidden::documented_strength(name).unwrap(), seed));
        }
    }
    for seed in [21, 22, 23, 24] {
        jobs.push(("none", 0.0, seed));
    }
    let trials = run(jobs, false);
    let s = summarise(&trials);
    let mut cols = names.to_vec();
    cols.extend(["none", "unexplained"]);
    eprintln!("{}", markdown(&s, &cols));
    for t in &trials {
        eprintln!(
            "{} seed {} -> {} ci {:?} true {:?}",
            t.truth, t.seed, t.identified, t.ci95, t.true_value
        );
    }
    assert_eq!(s.n_mechanism_trials, 10);
    assert_eq!(s.n_null_trials, 4);
    assert!(
        s.identification_rate >= 0.95,
        "identification {}",
        s.identification_rate
    );
    assert!(
        s.false_positive_rate <= 0.05,
        "false positives {}",
        s.false_positive_rate
    );
    assert!(s.coverage >= 0.9, "coverage {}", s.coverage);
}

#[test]
fn tribology_identifies_stribeck_and_load_dependence() {
    let mut jobs = Vec::new();
    for name in ["stribeck_rise", "load_dependence"] {
        for seed in [31, 32] {
            jobs.push((name, TriboHidden::documented_strength(name).unwrap(), seed));
        }
    }
    jobs.push(("none", 0.0, 41));
    jobs.push(("none", 0.0, 42));
    let trials = run(jobs, true);
    for t in &trials {
        eprintln!(
            "{} seed {} -> {} ci {:?} true {:?}",
            t.truth, t.seed, t.identified, t.ci95, t.true_value
        );
        assert_eq!(t.identified, t.truth, "seed {}", t.seed);
    }
}
