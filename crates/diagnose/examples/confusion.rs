//! Full identification matrix (docs/diagnose-confusion.md): every mechanism × strengths × seeds
//! plus nulls, rheology and tribology. Run: `scripts/diagnose/confusion.sh`.
//!
//! Arguments: `[seeds] [out.md] [out.json]` (defaults 20, stdout only).

use sweep_diagnose::truth::{Hidden, TriboHidden};
use sweep_diagnose::validation::{markdown, rheology_trial, summarise, tribology_trial, Trial};

const RHEO: [&str; 5] = [
    "contact_distribution",
    "cohesion",
    "coating_heterogeneity",
    "wall_slip",
    "particle_stiffness",
];
const TRIBO: [&str; 2] = ["stribeck_rise", "load_dependence"];

fn run_parallel(jobs: Vec<(String, f64, u64, bool)>) -> Vec<Trial> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some((name, x, seed, tribo)) = jobs.get(k) else {
                    break;
                };
                let r = if *tribo {
                    tribology_trial(name, *x, *seed, true)
                } else {
                    rheology_trial(name, *x, *seed, true)
                };
                match r {
                    Ok(t) => out.lock().unwrap().push((k, t)),
                    Err(e) => eprintln!("{name} x={x} seed={seed}: {e}"),
                }
            });
        }
    });
    let mut v = out.into_inner().unwrap();
    v.sort_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, t)| t).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let t0 = std::time::Instant::now();
    let mut report = String::new();
    let mut all_json = serde_json::Map::new();
    for (label, tribo, names, factors) in [
        (
            "rheology, documented strengths",
            false,
            &RHEO[..],
            &[1.0][..],
        ),
        (
            "rheology, 1.5x documented strengths",
            false,
            &RHEO[..],
            &[1.5][..],
        ),
        (
            "rheology, 0.5x documented strengths (below the documented detection level)",
            false,
            &RHEO[..],
            &[0.5][..],
        ),
        (
            "tribology, documented strengths",
            true,
            &TRIBO[..],
            &[1.0][..],
        ),
    ] {
        let mut jobs = Vec::new();
        for name in names {
            let x0 = if tribo {
                TriboHidden::documented_strength(name)
            } else {
                Hidden::documented_strength(name)
            }
            .unwrap_or(0.0);
            for f in factors {
                for s in 0..seeds {
                    jobs.push((name.to_string(), x0 * f, 1000 + s, tribo));
                }
            }
        }
        // Nulls: as many as all mechanism trials of one strength.
        for s in 0..seeds * names.len() as u64 {
            jobs.push(("none".to_string(), 0.0, 5000 + s, tribo));
        }
        let trials = run_parallel(jobs);
        let sum = summarise(&trials);
        let mut cols: Vec<&str> = names.to_vec();
        cols.extend(["none", "unexplained"]);
        report += &format!("### {label}\n\n");
        report += &markdown(&sum, &cols);
        report += "\n";
        all_json.insert(
            label.to_string(),
            serde_json::json!({"summary": sum, "trials": trials}),
        );
        eprintln!("{label}: done after {:.0} s", t0.elapsed().as_secs_f64());
    }
    println!("{report}");
    if let Some(p) = args.get(2) {
        std::fs::write(p, &report).expect("write markdown");
    }
    if let Some(p) = args.get(3) {
        std::fs::write(p, serde_json::to_string_pretty(&all_json).expect("json"))
            .expect("write json");
    }
}
