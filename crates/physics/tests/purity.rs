//! Invariant 1 of ARCHITECTURE.md: `sweep-physics` and `sweep-dem` stay pure. This test fails if
//! their Cargo.toml gains a (non-dev) dependency outside an allowlist, or if their `src/` uses
//! file, network or async I/O or the Arrow/Parquet/gRPC crates.

use std::path::{Path, PathBuf};

const PHYSICS_ALLOWED: &[&str] = &["thiserror"];
// libc: the team's thread affinity only (`crates/dem/src/team.rs`, "Affinity").
const DEM_ALLOWED: &[&str] = &["thiserror", "rayon", "sweep-physics", "libc"];

/// Path-like tokens that are forbidden in pure sources (after stripping comments).
const FORBIDDEN_PATHS: &[&str] = &[
    "std::fs",
    "std::net",
    "std::io::Write",
    "io::Write",
    "std::process",
    "std::os::unix::net",
];
/// Identifiers that are forbidden anywhere in pure sources (after stripping comments).
const FORBIDDEN_IDENTS: &[&str] = &[
    "File",
    "OpenOptions",
    "TcpStream",
    "TcpListener",
    "UdpSocket",
    "tokio",
    "tonic",
    "arrow",
    "parquet",
    "prost",
    "async_std",
];

/// The non-dev dependency names of a Cargo manifest: keys in `[dependencies]`,
/// `[build-dependencies]`, `[target.*.dependencies]` (and their `[... .name]` sub-tables).
fn dependencies(manifest: &str) -> Vec<String> {
    let mut deps = Vec::new();
    let mut in_deps = false;
    for raw in manifest.lines() {
        let line = raw.split('#').next().unwrap().trim();
        if line.starts_with('[') {
            let header = line.trim_matches(|c| c == '[' || c == ']').trim();
            let parts: Vec<&str> = header.split('.').collect();
            let dep_table = |s: &str| s == "dependencies" || s == "build-dependencies";
            in_deps = false;
            if let Some(k) = parts.iter().position(|p| dep_table(p)) {
                if k == parts.len() - 1 {
                    in_deps = true;
                } else {
                    // `[dependencies.foo]`
                    deps.push(parts[k + 1].trim_matches('"').to_string());
                }
            }
            continue;
        }
        if in_deps && !line.is_empty() {
            if let Some(key) = line.split(['=', '.']).next() {
                let key = key.trim().trim_matches('"');
                if !key.is_empty() {
                    deps.push(key.to_string());
                }
            }
        }
    }
    deps.sort();
    deps.dedup();
    deps
}

/// Removes `//` comments (including doc comments), `/* */` blocks and the contents of string
/// literals (a word in a message is not a use).
fn strip_comments(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let b: Vec<char> = src.chars().collect();
    let (mut i, mut in_str, mut block) = (0, false, 0usize);
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if block > 0 {
            if c == '*' && next == Some('/') {
                block -= 1;
                i += 2;
            } else if c == '/' && next == Some('*') {
                block += 1;
                i += 2;
            } else {
                i += 1;
            }
            continue;
        }
        if in_str {
            if c == '\\' {
                i += 2;
                continue;
            }
            if c == '"' {
                in_str = false;
                out.push(c);
            }
            i += 1;
            continue;
        }
        // The char literal '"' does not open a string.
        if c == '\'' && next == Some('"') && b.get(i + 2) == Some(&'\'') {
            i += 3;
            continue;
        }
        match (c, next) {
            ('/', Some('/')) => {
                while i < b.len() && b[i] != '\n' {
                    i += 1;
                }
            }
            ('/', Some('*')) => {
                block = 1;
                i += 2;
            }
            ('"', _) => {
                in_str = true;
                out.push(c);
                i += 1;
            }
            _ => {
                out.push(c);
                i += 1;
            }
        }
    }
    out
}

/// The violations in one source text.
fn violations(src: &str) -> Vec<String> {
    let code = strip_comments(src);
    // Normalise `std :: fs` and grouped imports `use std::{fs, io::Write}` into flat paths.
    let compact: String = code.chars().filter(|c| !c.is_whitespace()).collect();
    let mut found = Vec::new();
    for p in FORBIDDEN_PATHS {
        if compact.contains(p) {
            found.push(format!("uses `{p}`"));
        }
    }
    for (start, _) in compact.match_indices("std::{") {
        let group: String = compact[start + 6..]
            .chars()
            .take_while(|&c| c != ';')
            .collect();
        for word in ["fs", "net", "Write", "process"] {
            if group
                .split(|c: char| !c.is_alphanumeric() && c != '_')
                .any(|w| w == word)
            {
                found.push(format!("imports `{word}` from std"));
            }
        }
    }
    for ident in code.split(|c: char| !c.is_alphanumeric() && c != '_') {
        if FORBIDDEN_IDENTS.contains(&ident) {
            found.push(format!("uses `{ident}`"));
        }
    }
    found.sort();
    found.dedup();
    found
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn check_crate(dir: &Path, allowed: &[&str]) -> Vec<String> {
    let mut problems = Vec::new();
    let manifest = std::fs::read_to_string(dir.join("Cargo.toml"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join("Cargo.toml").display()));
    for d in dependencies(&manifest) {
        if !allowed.contains(&d.as_str()) {
            problems.push(format!(
                "{}: dependency `{d}` is not in the purity allowlist {allowed:?}",
                dir.join("Cargo.toml").display()
            ));
        }
    }
    let mut files = Vec::new();
    rust_files(&dir.join("src"), &mut files);
    assert!(
        !files.is_empty(),
        "no sources under {}",
        dir.join("src").display()
    );
    for f in files {
        let src = std::fs::read_to_string(&f).unwrap();
        for v in violations(&src) {
            problems.push(format!("{}: {v}", f.display()));
        }
    }
    problems
}

#[test]
fn physics_and_dem_are_pure() {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut problems = check_crate(here, PHYSICS_ALLOWED);
    problems.extend(check_crate(&here.join("../dem"), DEM_ALLOWED));
    assert!(
        problems.is_empty(),
        "purity violations:\n{}",
        problems.join("\n")
    );
}

// The checker itself must catch what it claims to catch.

#[test]
fn checker_reads_manifests() {
    let m = r#"
[package]
name = "x"
[dependencies]
thiserror.workspace = true
rayon = { workspace = true }
"tokio" = "1"
[dependencies.parquet]
version = "60"
[target.'cfg(unix)'.dependencies]
libc = "0.2"
[build-dependencies]
prost-build = "0.14"
[dev-dependencies]
proptest = "1"
"#;
    assert_eq!(
        dependencies(m),
        vec![
            "libc",
            "parquet",
            "prost-build",
            "rayon",
            "thiserror",
            "tokio"
        ]
    );
}

#[test]
fn checker_flags_io_in_sources() {
    for bad in [
        "use std::fs;",
        "fn f() { let _ = std::fs::read(\"x\"); }",
        "use std::{collections::HashMap, fs};",
        "use std::{io::{self, Write}};",
        "use std::io::Write;",
        "fn f(f: File) {}",
        "use tokio::runtime;",
        "use std :: net :: TcpStream;",
        "use arrow::array::Float64Array;",
        "extern crate parquet;",
    ] {
        assert!(!violations(bad).is_empty(), "not flagged: {bad}");
    }
    for ok in [
        "// std::fs is not used here\nfn f() {}",
        "/// Reads no File.\nfn f() {}",
        "/* tokio */ fn f() {}",
        "fn profile() -> f64 { 1.0 }",
        "use std::f64::consts::PI;",
        "let s = \"arrow\";",
    ] {
        assert!(
            violations(ok).is_empty(),
            "falsely flagged: {ok}: {:?}",
            violations(ok)
        );
    }
}
