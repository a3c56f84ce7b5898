//! Expansion snapshots, stable ids and the named error of each kind of bad input.

use std::path::Path;
use sweep_grid::{Grid, GridError, Model, PointId};

fn parse(text: &str) -> Result<Grid, GridError> {
    Grid::parse(text, "t.yaml", Path::new("."))
}

const BASE: &str = "name: t
models: [meanfield, meanfield_ext]
grid:
  P_over_Pstar: {logspace: [-7, -3, 5]}
  b_tilde: [1.0, 3.5, 5.0]
  delta_L: [0.5, 0.9, 1.5]
  I: {logspace: [-4, 0, 41]}
output: results/t
";

#[test]
fn expansion_counts_order_and_endpoints() {
    let g = parse(BASE).unwrap();
    assert_eq!(g.len(), 2 * 5 * 3 * 3 * 41);
    assert_eq!(g.points_per_model(), 1845);
    assert_eq!(g.axes.p_over_pstar, vec![1e-7, 1e-6, 1e-5, 1e-4, 1e-3]);
    assert_eq!(g.axes.i[0], 1e-4);
    assert_eq!(g.axes.i[40], 1.0);
    assert_eq!(
        g.axes.i[10], 1e-3,
        "integer exponents give the exact decimal"
    );
    let first = g.point(0).unwrap();
    assert_eq!(
        (
            first.model,
            first.p_over_pstar,
            first.b_tilde,
            first.delta_l,
            first.i
        ),
        (Model::MeanField, 1e-7, 1.0, 0.5, 1e-4)
    );
    // I is innermost: index 1 moves along I only.
    let second = g.point(1).unwrap();
    assert_eq!((second.p_over_pstar, second.i), (1e-7, g.axes.i[1]));
    // Index 41 is the next delta_L.
    assert_eq!(g.point(41).unwrap().delta_l, 0.9);
    let last = g.point(g.len() - 1).unwrap();
    assert_eq!(
        (
            last.model,
            last.p_over_pstar,
            last.b_tilde,
            last.delta_l,
            last.i
        ),
        (Model::MeanFieldExt, 1e-3, 5.0, 1.5, 1.0)
    );
    assert!(g.point(g.len()).is_none());
    assert_eq!(g.iter().count() as u64, g.len());
    // find() inverts point().
    for k in [0, 1, 41, 1844, 1845, 3000, g.len() - 1] {
        let p = g.point(k).unwrap();
        assert_eq!(
            g.find(p.model, p.p_over_pstar, p.b_tilde, p.delta_l, p.i)
                .unwrap()
                .index,
            k
        );
    }
}

#[test]
fn linspace_endpoints_and_scalars() {
    let g = parse(
        "name: t\nmodels: meanfield\ngrid:\n  P_over_Pstar: 1e-5\n  b_tilde: {linspace: [0, 1, 5]}\n  delta_L: {linspace: [0.9, 0.9, 1]}\n  I: [0.1]\n",
    )
    .unwrap();
    assert_eq!(g.axes.b_tilde, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
    assert_eq!(g.axes.delta_l, vec![0.9]);
    assert_eq!(g.axes.p_over_pstar, vec![1e-5]);
    assert_eq!(g.len(), 5);
}

#[test]
fn ids_are_stable_distinct_and_content_addressed() {
    let g = parse(BASE).unwrap();
    let p0 = g.point(0).unwrap();
    // Snapshot: this id is part of the on-disk contract (schema version 1). If it changes,
    // every stored result is orphaned; bump SCHEMA_VERSION deliberately instead.
    let id0 = g.point_id(&p0).to_hex();
    assert_eq!(id0.len(), 32);
    assert_eq!(id0, SNAPSHOT_ID0, "point id of the first point changed");
    let mut ids: Vec<PointId> = g.iter().map(|p| g.point_id(&p)).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len() as u64, g.len(), "ids are distinct");

    // Renaming the sweep, reordering axes values and models, or adding points never changes an id.
    let other = parse(
        "name: renamed\nmodels: [meanfield_ext, meanfield]\ngrid:\n  P_over_Pstar: [1e-3, 1e-7]\n  b_tilde: [5.0, 1.0]\n  delta_L: [0.5]\n  I: [1.0, 1e-4, 0.5]\n",
    )
    .unwrap();
    let q = other.find(Model::MeanField, 1e-7, 1.0, 0.5, 1e-4).unwrap();
    assert_eq!(other.point_id(&q).to_hex(), id0);

    // Physics settings do change it; settings a model does not read do not.
    let mu = parse(&BASE.replace("output:", "physics: {mu_dry: 0.6}\noutput:")).unwrap();
    assert_ne!(mu.point_id(&mu.point(0).unwrap()).to_hex(), id0);
    let alpha = parse(&BASE.replace("output:", "physics: {alpha: 0.6}\noutput:")).unwrap();
    assert_eq!(
        alpha.point_id(&alpha.point(0).unwrap()).to_hex(),
        id0,
        "meanfield ignores alpha"
    );
    let ext = g.point(1845).unwrap();
    let ext_alpha = alpha.point(1845).unwrap();
    assert_ne!(
        g.point_id(&ext),
        alpha.point_id(&ext_alpha),
        "meanfield_ext reads alpha"
    );

    // The id round-trips through hex, and the canonical fields name it.
    assert_eq!(PointId::from_hex(&id0).unwrap(), g.point_id(&p0));
    let c = g.canonical(&p0);
    assert_eq!(c.point_id, id0);
    assert_eq!(c.model, "meanfield");
    assert_eq!((c.mu_dry, c.mu_lub_inf), (0.5, 0.05));
    assert!(c.contact_distribution.is_none() && c.dem.is_none());
    assert!(PointId::from_hex("xyz").is_err());
}

const SNAPSHOT_ID0: &str = include_str!("snapshot_id0.txt");

#[test]
fn dem_ids_ignore_threads_but_not_seed() {
    let t = |extra: &str| {
        let g = parse(&format!(
            "name: d\nmodels: [dem]\ngrid:\n  P_over_Pstar: [1e-5]\n  b_tilde: [3.5]\n  delta_L: [0.9]\n  I: [0.01]\ndem: {{{extra}}}\n"
        ))
        .unwrap();
        g.point_id(&g.point(0).unwrap())
    };
    assert_eq!(t("threads: 1"), t("threads: 2"));
    assert_ne!(t("seed: 1"), t("seed: 2"));
    assert_ne!(t("friction: coated"), t("friction: {constant: 0.5}"));
    assert_eq!(
        t(""),
        t("seed: 1, threads: 1, pressure_Pa: 1000"),
        "defaults are explicit values"
    );
}

#[test]
fn minus_zero_is_zero() {
    let a = parse(&BASE.replace("[1.0, 3.5, 5.0]", "[-0.0]")).unwrap();
    let b = parse(&BASE.replace("[1.0, 3.5, 5.0]", "[0.0]")).unwrap();
    assert_eq!(
        a.point_id(&a.point(0).unwrap()),
        b.point_id(&b.point(0).unwrap())
    );
}

/// Each kind of bad input: (text, substring the message must contain).
#[test]
fn bad_input_names_file_line_column_and_key() {
    let cases: &[(&str, &str)] = &[
        // unknown keys, at each level
        (
            "name: t\nmodel: [meanfield]\n",
            "t.yaml:2:1: unknown key `model` in the top level",
        ),
        (
            &BASE.replace("b_tilde:", "b_tild:"),
            "t.yaml:5:3: unknown key `b_tild` in grid",
        ),
        (
            &BASE.replace("output:", "physics: {mu_dri: 0.5}\noutput:"),
            "t.yaml:8:11: unknown key `mu_dri` in physics",
        ),
        (
            &BASE.replace("{logspace: [-7, -3, 5]}", "{logspaec: [-7, -3, 5]}"),
            "t.yaml:4:18: unknown key `logspaec` in grid.P_over_Pstar",
        ),
        // missing keys
        (
            &BASE.replace("  delta_L: [0.5, 0.9, 1.5]\n", ""),
            "t.yaml:4:3: missing key `grid.delta_L`",
        ),
        ("models: [meanfield]\n", "t.yaml:1:1: missing key `name`"),
        // wrong types
        (
            &BASE.replace("[1.0, 3.5, 5.0]", "[1.0, thick, 5.0]"),
            "t.yaml:5:18: `grid.b_tilde`: expected a number, found string \"thick\"",
        ),
        (
            &BASE.replace("name: t", "name: [t]"),
            "t.yaml:1:7: `name`: expected a string",
        ),
        (
            &BASE.replace("{logspace: [-4, 0, 41]}", "{logspace: [-4, 0]}"),
            "`grid.I.logspace`: expected a list of three items",
        ),
        // empty axes, bad counts
        (
            &BASE.replace("[1.0, 3.5, 5.0]", "[]"),
            "t.yaml:5:12: `grid.b_tilde`: empty",
        ),
        (
            &BASE.replace("[meanfield, meanfield_ext]", "[]"),
            "t.yaml:2:9: `models`: empty",
        ),
        (
            &BASE.replace("[-4, 0, 41]", "[-4, 0, 0]"),
            "t.yaml:7:25: `grid.I.logspace`: n = 0 must be an integer >= 1",
        ),
        (
            &BASE.replace("[-4, 0, 41]", "[-4, 0, 2.5]"),
            "`grid.I.logspace`: n = 2.5 must be an integer >= 1",
        ),
        // NaN and infinities
        (
            &BASE.replace("[0.5, 0.9, 1.5]", "[0.5, .nan]"),
            "t.yaml:6:18: `grid.delta_L` = NaN: not a finite number",
        ),
        (
            &BASE.replace("[1.0, 3.5, 5.0]", "[.inf]"),
            "t.yaml:5:13: `grid.b_tilde` = inf: not a finite number",
        ),
        (
            &BASE.replace("output:", "physics: {mu_dry: -.inf}\noutput:"),
            "`physics.mu_dry` = -inf: not a finite number",
        ),
        // physical ranges
        (
            &BASE.replace("{logspace: [-7, -3, 5]}", "[0.0]"),
            "t.yaml:4:18: `grid.P_over_Pstar` = 0: P/P* must be > 0",
        ),
        (
            &BASE.replace("[1.0, 3.5, 5.0]", "[1.0, -2]"),
            "t.yaml:5:18: `grid.b_tilde` = -2: b_tilde must be >= 0",
        ),
        (
            &BASE.replace("[0.5, 0.9, 1.5]", "[0]"),
            "`grid.delta_L` = 0: delta_L must be > 0",
        ),
        (
            &BASE.replace("{logspace: [-4, 0, 41]}", "{linspace: [-1, 1, 3]}"),
            "`grid.I` = -1: the inertial number I must be > 0",
        ),
        (
            &BASE.replace(
                "output:",
                "physics: {mu_dry: 0.5, mu_lub_inf: 0.5}\noutput:",
            ),
            "t.yaml:8:36: `physics.mu_lub_inf` = 0.5: must be < mu_dry = 0.5",
        ),
        (
            &BASE.replace("output:", "physics: {mu_lub_inf: -0.1}\noutput:"),
            "`physics.mu_lub_inf` = -0.1: mu_lub_inf must be >= 0",
        ),
        (
            &BASE.replace("[1.0, 3.5, 5.0]", "[1.0, 1.0]"),
            "t.yaml:5:18: `grid.b_tilde`: value 1 appears twice",
        ),
        // model names
        (
            &BASE.replace("meanfield_ext]", "meanfeld_ext]"),
            "t.yaml:2:21: `models`: unknown model `meanfeld_ext`",
        ),
        // DEM section (read only when models has dem)
        (
            &BASE
                .replace("[meanfield, meanfield_ext]", "[dem]")
                .replace("output:", "dem: {friction: waxed}\noutput:"),
            "t.yaml:8:17: `dem.friction`: expected `coated` or {constant: mu_p}",
        ),
        (
            &BASE
                .replace("[meanfield, meanfield_ext]", "[dem]")
                .replace("output:", "dem: {seed: 1.5}\noutput:"),
            "`dem.seed`: expected an integer",
        ),
        (
            &BASE
                .replace("[meanfield, meanfield_ext]", "[dem]")
                .replace("output:", "dem: {pressure_Pa: -5}\noutput:"),
            "`dem.pressure_Pa` = -5: pressure must be > 0 Pa",
        ),
        (
            &BASE
                .replace("[meanfield, meanfield_ext]", "[dem]")
                .replace("output:", "dem: {strain: 5}\noutput:"),
            "unknown key `strain` in dem",
        ),
        // syntax
        ("name: t\ngrid: [\n", "t.yaml:3:1: YAML syntax error"),
        (
            "name: t\nname: u\n",
            "t.yaml:2:1: YAML syntax error: duplicated key",
        ),
    ];
    let mut bad = Vec::new();
    for (text, want) in cases {
        match parse(text) {
            Ok(_) => bad.push(format!("accepted, want: {want}")),
            Err(e) if !e.to_string().contains(want) => {
                bad.push(format!("  got: {e}\n want: {want}"))
            }
            Err(_) => {}
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // dem keys are ignored (not even validated) without the dem model.
    parse(&BASE.replace("output:", "dem: {whatever: 1}\noutput:")).unwrap();
}

#[test]
fn point_limit() {
    let g = parse(BASE).unwrap();
    g.check_limit(3690).unwrap();
    let e = g.check_limit(3689).unwrap_err().to_string();
    assert_eq!(
        e,
        "t.yaml: the grid expands to 3690 points, more than the limit of 3689; raise it with --max-points"
    );
}

#[test]
fn closure_table_digest_enters_the_id() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("c.csv"), "mu_p,mu_c\n0.1,0.2\n").unwrap();
    let text = BASE.replace("output:", "physics: {closure_table: c.csv}\noutput:");
    let a = Grid::parse(&text, "t.yaml", dir.path()).unwrap();
    std::fs::write(dir.path().join("c.csv"), "mu_p,mu_c\n0.1,0.3\n").unwrap();
    let b = Grid::parse(&text, "t.yaml", dir.path()).unwrap();
    let id = |g: &Grid| g.point_id(&g.point(0).unwrap());
    assert_ne!(id(&a), id(&b));
    assert_ne!(id(&a), id(&parse(BASE).unwrap()));
    let e = Grid::parse(&text.replace("c.csv", "missing.csv"), "t.yaml", dir.path()).unwrap_err();
    assert!(
        e.to_string()
            .contains("missing.csv (t.yaml:8:26: `physics.closure_table`): cannot read"),
        "{e}"
    );
    // A worker gets the reference from the coordinator instead of reading the file.
    let r = Grid::parse_resolved(&text, "t.yaml", a.physics.closure_table.clone()).unwrap();
    assert_eq!(id(&r), id(&a));
}

/// Every grid shipped in sweeps/ parses (sweeps/README.md documents the format).
#[test]
fn every_shipped_sweep_parses() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "yaml" || x == "yml") {
            let g = Grid::from_file(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(!g.is_empty(), "{}", p.display());
            n += 1;
        }
    }
    assert!(n >= 1, "no grids found in {}", dir.display());
    let q = Grid::from_file(&dir.join("quickstart.yaml")).unwrap();
    assert_eq!(q.len(), 3690);
    assert_eq!(q.models, vec![Model::MeanField, Model::MeanFieldExt]);
}
