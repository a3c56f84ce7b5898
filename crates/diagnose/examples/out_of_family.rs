//! Out-of-family identification (docs/diagnose/out-of-family.md): campaigns whose hidden physics
//! is written in forms that none of the candidate models has (`sweep_diagnose::outfamily`), for
//! every design preset × mechanism × seed, written to CSV and read back as a user's file is,
//! then diagnosed against the mean-field base with ΔL fitted. Tallies the answers into a
//! confusion matrix per design and overall. Run: `scripts/diagnose/out_of_family.sh`.
//!
//! Arguments: `[seeds] [out.md] [out.json]` (default 6 seeds per design and mechanism, stdout
//! only).

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use serde::Serialize;
use sweep_diagnose::models::BaseKind;
use sweep_diagnose::outfamily::{campaign, Design, OofMechanism};
use sweep_diagnose::recordings::{self, Recordings};

/// First seed of the campaigns (seeds are `SEED0 .. SEED0 + n`).
const SEED0: u64 = 7000;

/// One diagnosed campaign.
#[derive(Clone, Debug, Serialize)]
struct Outcome {
    design: String,
    truth: String,
    seed: u64,
    /// The diagnosis' answer: a mechanism, `none`, `unexplained`, or `error`.
    answer: String,
    error: Option<String>,
    with_errors: bool,
    n_points: usize,
    chi2_dof_before: f64,
    chi2_dof_after: f64,
    /// The accepted candidate's reported value and 95 % interval.
    value: Option<f64>,
    ci95: Option<[f64; 2]>,
    /// True value of the reported parameter (F_c in mN, E in Pa) where the right mechanism was
    /// named, and whether the interval covers it.
    true_value: Option<f64>,
    covered: Option<bool>,
    /// Largest noise-normalised effect of the hidden mechanism in the campaign.
    effect_sigma: Option<f64>,
    seconds: f64,
    truth_parameters: BTreeMap<String, f64>,
}

fn failed(design: &str, mech: OofMechanism, seed: u64, why: String, t0: Instant) -> Outcome {
    Outcome {
        design: design.into(),
        truth: mech.name().into(),
        seed,
        answer: "error".into(),
        error: Some(why),
        with_errors: false,
        n_points: 0,
        chi2_dof_before: f64::NAN,
        chi2_dof_after: f64::NAN,
        value: None,
        ci95: None,
        true_value: None,
        covered: None,
        effect_sigma: None,
        seconds: t0.elapsed().as_secs_f64(),
        truth_parameters: BTreeMap::new(),
    }
}

/// Builds, writes, reads back and diagnoses one campaign.
fn run_one(design: &Design, mech: OofMechanism, seed: u64) -> Outcome {
    let t0 = Instant::now();
    let c = campaign(mech, design, seed);
    let attempt = || -> Result<sweep_diagnose::diagnose::Diagnosis, String> {
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let path = dir.path().join("campaign.csv");
        recordings::write_rheo(&path, &c.points, c.with_errors).map_err(|e| e.to_string())?;
        let Recordings::Rheology(rec) =
            recordings::read(&path, false).map_err(|e| e.to_string())?
        else {
            return Err("read back as four-ball data".into());
        };
        // As `sweep diagnose --recordings FILE` runs it: ΔL fitted, estimated errors declared.
        sweep_diagnose::rheo::RheoProblem::new(BaseKind::MeanField, None, rec.points)
            .map(|pb| pb.with_error_dof(rec.errors.estimated_dof()))
            .and_then(|pb| pb.run(true))
            .map_err(|e| e.to_string())
    };
    let d = match catch_unwind(AssertUnwindSafe(attempt)) {
        Ok(Ok(d)) => d,
        Ok(Err(e)) => return failed(&design.name, mech, seed, e, t0),
        Err(_) => return failed(&design.name, mech, seed, "panicked".into(), t0),
    };
    let accepted = d.candidates.iter().find(|k| k.accepted);
    let right = d.mechanism == mech.name();
    let true_value = c.reported_truth().map(|(_, v)| v).filter(|_| right);
    let ci95 = accepted.map(|k| k.ci95);
    let covered = match (true_value, ci95) {
        (Some(v), Some(ci)) => Some(v >= ci[0] && v <= ci[1]),
        _ => None,
    };
    Outcome {
        design: design.name.clone(),
        truth: mech.name().into(),
        seed,
        answer: d.mechanism.clone(),
        error: None,
        with_errors: c.with_errors,
        n_points: c.points.len(),
        chi2_dof_before: d.chi2_dof_before,
        chi2_dof_after: d.chi2_dof_after,
        value: accepted.map(|k| k.value),
        ci95,
        true_value,
        covered,
        effect_sigma: c.truth.get("effect_sigma").copied(),
        seconds: t0.elapsed().as_secs_f64(),
        truth_parameters: c.truth,
    }
}

/// Runs the jobs over all available threads, results in job order.
fn run_parallel(jobs: &[(Design, OofMechanism, u64)]) -> Vec<Outcome> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let next = AtomicUsize::new(0);
    let out = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some((design, mech, seed)) = jobs.get(k) else {
                    break;
                };
                let o = run_one(design, *mech, *seed);
                eprintln!(
                    "{} {} seed {}: {} ({:.1} s)",
                    o.design, o.truth, o.seed, o.answer, o.seconds
                );
                out.lock().unwrap().push((k, o));
            });
        }
    });
    let mut v = out.into_inner().unwrap();
    v.sort_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, o)| o).collect()
}

/// Aggregate figures of a set of outcomes.
#[derive(Clone, Debug, Serialize)]
struct Summary {
    /// `confusion[truth][answer]` = count.
    confusion: BTreeMap<String, BTreeMap<String, usize>>,
    n_campaigns: usize,
    n_mechanism: usize,
    n_null: usize,
    named_right: usize,
    nulls_none: usize,
    nulls_named: usize,
    unexplained: usize,
    errors: usize,
    /// Median χ²/dof before and after where the right mechanism was named.
    median_chi2_dof_before_named: f64,
    median_chi2_dof_after_named: f64,
    /// Median χ²/dof of the base where the answer was `none` or `unexplained`.
    median_chi2_dof_unnamed: f64,
    /// (covered, named right) for cohesion's F_c and stiffness' E.
    coverage_f_c: (usize, usize),
    coverage_e: (usize, usize),
    mean_seconds: f64,
    max_seconds: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn summarise(outs: &[&Outcome]) -> Summary {
    let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for o in outs {
        *confusion
            .entry(o.truth.clone())
            .or_default()
            .entry(o.answer.clone())
            .or_default() += 1;
    }
    let count = |f: &dyn Fn(&Outcome) -> bool| outs.iter().filter(|o| f(o)).count();
    let is_mech = |a: &str| !matches!(a, "none" | "unexplained" | "error");
    let right: Vec<&&Outcome> = outs
        .iter()
        .filter(|o| o.truth != "none" && o.answer == o.truth)
        .collect();
    let coverage = |truth: &str| {
        let named: Vec<&&&Outcome> = right.iter().filter(|o| o.truth == truth).collect();
        let covered = named.iter().filter(|o| o.covered == Some(true)).count();
        (covered, named.len())
    };
    let secs: Vec<f64> = outs.iter().map(|o| o.seconds).collect();
    Summary {
        confusion,
        n_campaigns: outs.len(),
        n_mechanism: count(&|o| o.truth != "none"),
        n_null: count(&|o| o.truth == "none"),
        named_right: right.len(),
        nulls_none: count(&|o| o.truth == "none" && o.answer == "none"),
        nulls_named: count(&|o| o.truth == "none" && is_mech(&o.answer)),
        unexplained: count(&|o| o.answer == "unexplained"),
        errors: count(&|o| o.answer == "error"),
        median_chi2_dof_before_named: median(right.iter().map(|o| o.chi2_dof_before).collect()),
        median_chi2_dof_after_named: median(right.iter().map(|o| o.chi2_dof_after).collect()),
        median_chi2_dof_unnamed: median(
            outs.iter()
                .filter(|o| matches!(o.answer.as_str(), "none" | "unexplained"))
                .map(|o| o.chi2_dof_before)
                .collect(),
        ),
        coverage_f_c: coverage("cohesion"),
        coverage_e: coverage("particle_stiffness"),
        mean_seconds: secs.iter().sum::<f64>() / secs.len().max(1) as f64,
        max_seconds: secs.iter().copied().fold(0.0, f64::max),
    }
}

/// A median for the text: two decimals, or a dash when there was nothing to take it over.
fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2}")
    } else {
        "–".into()
    }
}

fn frac(a: usize, b: usize) -> String {
    if b == 0 {
        "–".into()
    } else {
        format!("{a}/{b} ({:.0} %)", 100.0 * a as f64 / b as f64)
    }
}

/// Markdown table and rates of one summary.
fn markdown(s: &Summary) -> String {
    let mut cols: Vec<String> = ["none", "unexplained"].map(String::from).to_vec();
    cols.extend(OofMechanism::ALL[1..].iter().map(|m| m.name().to_string()));
    for row in s.confusion.values() {
        for answer in row.keys() {
            if !cols.contains(answer) {
                cols.push(answer.clone());
            }
        }
    }
    let mut out = format!("| truth \\ answer | {} |\n|---|", cols.join(" | "));
    out += &"---|".repeat(cols.len());
    out += "\n";
    for m in OofMechanism::ALL {
        let Some(row) = s.confusion.get(m.name()) else {
            continue;
        };
        out += &format!("| {} |", m.name());
        for c in &cols {
            out += &format!(" {} |", row.get(c).copied().unwrap_or(0));
        }
        out += "\n";
    }
    out += &format!(
        "\n- named right: {}\n- nulls answered `none`: {} (a mechanism named on a null: {})\n\
         - `unexplained`: {} of all campaigns; errors: {}\n\
         - χ²/dof where the right mechanism was named: median {} before, {} after; \
         base χ²/dof where none was named: median {}\n\
         - coverage of the true F_c (cohesion named): {}; of the true E (stiffness named): {}\n\
         - time per campaign: mean {:.1} s, max {:.1} s\n",
        frac(s.named_right, s.n_mechanism),
        frac(s.nulls_none, s.n_null),
        frac(s.nulls_named, s.n_null),
        frac(s.unexplained, s.n_campaigns),
        s.errors,
        num(s.median_chi2_dof_before_named),
        num(s.median_chi2_dof_after_named),
        num(s.median_chi2_dof_unnamed),
        frac(s.coverage_f_c.0, s.coverage_f_c.1),
        frac(s.coverage_e.0, s.coverage_e.1),
        s.mean_seconds,
        s.max_seconds,
    );
    out
}

/// `write DESIGN MECHANISM SEED FILE`: one campaign as a recordings CSV, to diagnose it with
/// `sweep diagnose --recordings FILE` as a user would.
fn write_one(args: &[String]) {
    let [design, mech, seed, file] = args else {
        eprintln!("usage: out_of_family write DESIGN MECHANISM SEED FILE");
        std::process::exit(2);
    };
    let Some(design) = Design::presets().into_iter().find(|d| d.name == *design) else {
        eprintln!("unknown design {design}");
        std::process::exit(2);
    };
    let Some(mech) = OofMechanism::from_name(mech) else {
        eprintln!("unknown mechanism {mech}");
        std::process::exit(2);
    };
    let Ok(seed) = seed.parse() else {
        eprintln!("seed {seed}: not an integer");
        std::process::exit(2);
    };
    let c = campaign(mech, &design, seed);
    if let Err(e) = recordings::write_rheo(std::path::Path::new(file), &c.points, c.with_errors) {
        eprintln!("{e}");
        std::process::exit(1);
    }
    println!("{}", serde_json::to_string(&c.truth).unwrap_or_default());
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("write") {
        return write_one(&args[2..]);
    }
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(6);
    let t0 = Instant::now();
    let mut jobs = Vec::new();
    for design in Design::presets() {
        for mech in OofMechanism::ALL {
            for s in 0..seeds {
                jobs.push((design.clone(), mech, SEED0 + s));
            }
        }
    }
    let outcomes = run_parallel(&jobs);
    let mut report = format!(
        "{seeds} seeds (from {SEED0}) per design and mechanism; base `meanfield` with ΔL fitted; \
         profile-likelihood intervals; {} campaigns in {:.0} s.\n\n",
        outcomes.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut json = serde_json::Map::new();
    for design in Design::presets() {
        let mine: Vec<&Outcome> = outcomes
            .iter()
            .filter(|o| o.design == design.name)
            .collect();
        let s = summarise(&mine);
        report += &format!("### Design `{}`\n\n{}\n", design.name, markdown(&s));
        json.insert(
            design.name.clone(),
            serde_json::json!({"summary": s, "campaigns": mine}),
        );
    }
    let all: Vec<&Outcome> = outcomes.iter().collect();
    let s = summarise(&all);
    report += &format!("### All designs\n\n{}", markdown(&s));
    json.insert("overall".into(), serde_json::json!({ "summary": s }));
    println!("{report}");
    if let Some(p) = args.get(2) {
        std::fs::write(p, &report).expect("write markdown");
    }
    if let Some(p) = args.get(3) {
        let text = serde_json::to_string_pretty(&json).expect("json");
        std::fs::write(p, text).expect("write json");
    }
}
