//! Compare two results directories point by point (used by `tests/mpi/run.sh`):
//!
//! ```text
//! cargo run -p sweep-mpi --example compare_results -- DIR_A DIR_B
//! cargo run -p sweep-mpi --example compare_results -- --id-of INDEX GRID.yaml
//! cargo run -p sweep-mpi --example compare_results -- --statuses DIR
//! ```
//!
//! Exit 0 when both hold the same point ids, each exactly once, with bit-identical
//! `mu`, `phi`, `mu_p_eff`, `status`, `error`, coordinates and sweep name (the wall time
//! differs by nature and is not compared); otherwise print the first differences and exit 1.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;

use sweep_store::StoredRow;

fn load(dir: &Path) -> Result<BTreeMap<String, StoredRow>, String> {
    let parts = sweep_store::list_parts(dir).map_err(|e| e.to_string())?;
    if parts.is_empty() {
        return Err(format!("{}: no part files", dir.display()));
    }
    let mut m = BTreeMap::new();
    for p in parts {
        let (_, rows) = sweep_store::read_rows(&p).map_err(|e| e.to_string())?;
        for r in rows {
            let id = r.point_id.clone();
            if m.insert(id.clone(), r).is_some() {
                return Err(format!("{}: point {id} appears twice", dir.display()));
            }
        }
    }
    Ok(m)
}

fn key(r: &StoredRow) -> String {
    let b = |x: Option<f64>| {
        x.map(|v| format!("{:016x}", v.to_bits()))
            .unwrap_or_else(|| "null".into())
    };
    format!(
        "{} {} {:?} mu={} phi={} mu_p_eff={} status={} error={:?} mu_dry={:016x} mu_lub_inf={:016x}",
        r.sweep,
        r.model,
        r.coords.map(f64::to_bits),
        b(r.mu),
        b(r.phi),
        b(r.mu_p_eff),
        r.status,
        r.error,
        r.mu_dry.to_bits(),
        r.mu_lub_inf.to_bits()
    )
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() == 3 && args[0] == "--id-of" {
        let index: u64 = match args[1].parse() {
            Ok(i) => i,
            Err(_) => {
                eprintln!("--id-of takes a grid index, got {}", args[1]);
                return ExitCode::FAILURE;
            }
        };
        let grid = match sweep_grid::Grid::from_file(Path::new(&args[2])) {
            Ok(g) => g,
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        };
        return match grid.point(index) {
            Some(p) => {
                println!("{}", grid.point_id(&p));
                ExitCode::SUCCESS
            }
            None => {
                eprintln!("index {index} is outside the grid of {} points", grid.len());
                ExitCode::FAILURE
            }
        };
    }
    if args.len() == 2 && args[0] == "--statuses" {
        return match load(Path::new(&args[1])) {
            Ok(m) => {
                let mut counts = BTreeMap::new();
                let mut with_steps = 0;
                for r in m.values() {
                    *counts.entry(r.status.clone()).or_insert(0u64) += 1;
                    with_steps += u64::from(r.steps.is_some());
                }
                let s: Vec<String> = counts.iter().map(|(k, v)| format!("{k}={v}")).collect();
                println!("{} steps={with_steps}", s.join(" "));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("compare_results: {e}");
                ExitCode::FAILURE
            }
        };
    }
    if args.len() != 2 {
        eprintln!("usage: compare_results DIR_A DIR_B | --id-of INDEX GRID.yaml | --statuses DIR");
        return ExitCode::from(2);
    }
    let (a, b) = match (load(Path::new(&args[0])), load(Path::new(&args[1]))) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("compare_results: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut diffs = Vec::new();
    for (id, ra) in &a {
        match b.get(id) {
            None => diffs.push(format!("{id}: only in {}", args[0])),
            Some(rb) if key(ra) != key(rb) => {
                diffs.push(format!("{id}:\n  {}\n  {}", key(ra), key(rb)))
            }
            Some(_) => {}
        }
    }
    for id in b.keys().filter(|id| !a.contains_key(*id)) {
        diffs.push(format!("{id}: only in {}", args[1]));
    }
    if diffs.is_empty() {
        println!(
            "identical: {} points, same ids and bit-identical values",
            a.len()
        );
        ExitCode::SUCCESS
    } else {
        eprintln!("{} differences (first 10):", diffs.len());
        for d in diffs.iter().take(10) {
            eprintln!("{d}");
        }
        ExitCode::FAILURE
    }
}
