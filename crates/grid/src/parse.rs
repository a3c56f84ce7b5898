//! grid.yaml → [`Grid`], with spans for every error.

use crate::{
    Axes, ClosureRef, DemFriction, DemSettings, Grid, GridError, Location, Model, PhysicsSettings,
};
use saphyr::{LoadableYamlNode, MarkedYaml, Scalar, YamlData};
use std::path::{Path, PathBuf};

const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "models",
    "grid",
    "physics",
    "dem",
    "output",
];
const AXIS_KEYS: &[&str] = &["P_over_Pstar", "b_tilde", "delta_L", "I"];
const PHYSICS_KEYS: &[&str] = &[
    "mu_dry",
    "mu_lub_inf",
    "alpha",
    "beta",
    "f_coeff",
    "f_exponent",
    "closure_table",
];
const DEM_KEYS: &[&str] = &[
    "pressure_Pa",
    "diameter_m",
    "cell_x_d",
    "cell_y_d",
    "height_d",
    "polydispersity",
    "min_strain",
    "strain_budget",
    "window_strain",
    "seed",
    "threads",
    "friction",
    "cohesion",
];

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn loc(&self, node: &MarkedYaml) -> Location {
        Location {
            file: self.file.to_string(),
            line: node.span.start.line(),
            col: node.span.start.col() + 1,
        }
    }
}

fn kind(node: &MarkedYaml) -> String {
    match &node.data {
        YamlData::Value(Scalar::Null) => "null".into(),
        YamlData::Value(Scalar::Boolean(b)) => format!("boolean {b}"),
        YamlData::Value(Scalar::Integer(i)) => format!("integer {i}"),
        YamlData::Value(Scalar::FloatingPoint(x)) => format!("number {}", x.into_inner()),
        YamlData::Value(Scalar::String(s)) => format!("string \"{s}\""),
        YamlData::Representation(s, _, _) => format!("\"{s}\""),
        YamlData::Sequence(_) => "a list".into(),
        YamlData::Mapping(_) => "a mapping".into(),
        YamlData::Tagged(..) => "a tagged value".into(),
        YamlData::Alias(_) => "an alias".into(),
        YamlData::BadValue => "an invalid value".into(),
    }
}

fn wrong(ctx: &Ctx, node: &MarkedYaml, key: &str, expected: &str) -> GridError {
    GridError::WrongType {
        loc: ctx.loc(node),
        key: key.to_string(),
        expected: expected.to_string(),
        found: kind(node),
    }
}

/// A mapping's entries with string keys, unknown keys refused.
fn entries<'n, 'i>(
    ctx: &Ctx,
    node: &'n MarkedYaml<'i>,
    path: &str,
    section: &str,
    allowed: &[&str],
) -> Result<Vec<(String, &'n MarkedYaml<'i>)>, GridError> {
    let YamlData::Mapping(map) = &node.data else {
        return Err(wrong(ctx, node, path, "a mapping"));
    };
    let mut out = Vec::with_capacity(map.len());
    for (k, v) in map.iter() {
        let key = match &k.data {
            YamlData::Value(Scalar::String(s)) => s.to_string(),
            _ => return Err(wrong(ctx, k, path, "a string key")),
        };
        if !allowed.contains(&key.as_str()) {
            return Err(GridError::UnknownKey {
                loc: ctx.loc(k),
                key,
                section: section.to_string(),
                expected: allowed.join(", "),
            });
        }
        out.push((key, v));
    }
    Ok(out)
}

fn get<'n, 'i>(entries: &[(String, &'n MarkedYaml<'i>)], key: &str) -> Option<&'n MarkedYaml<'i>> {
    entries.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
}

fn number(ctx: &Ctx, node: &MarkedYaml, key: &str) -> Result<f64, GridError> {
    let x = match &node.data {
        YamlData::Value(Scalar::Integer(i)) => *i as f64,
        YamlData::Value(Scalar::FloatingPoint(x)) => x.into_inner(),
        _ => return Err(wrong(ctx, node, key, "a number")),
    };
    if !x.is_finite() {
        return Err(GridError::NotFinite {
            loc: ctx.loc(node),
            key: key.to_string(),
            value: format!("{x}"),
        });
    }
    // −0.0 and 0.0 are the same physical value; they must give the same id.
    Ok(if x == 0.0 { 0.0 } else { x })
}

fn string(ctx: &Ctx, node: &MarkedYaml, key: &str) -> Result<String, GridError> {
    match &node.data {
        YamlData::Value(Scalar::String(s)) => Ok(s.to_string()),
        _ => Err(wrong(ctx, node, key, "a string")),
    }
}

fn integer(ctx: &Ctx, node: &MarkedYaml, key: &str) -> Result<i64, GridError> {
    match &node.data {
        YamlData::Value(Scalar::Integer(i)) => Ok(*i),
        _ => Err(wrong(ctx, node, key, "an integer")),
    }
}

fn range_err(ctx: &Ctx, node: &MarkedYaml, key: &str, x: f64, reason: &str) -> GridError {
    GridError::OutOfRange {
        loc: ctx.loc(node),
        key: key.to_string(),
        value: format!("{x}"),
        reason: reason.to_string(),
    }
}

/// The physical range of each axis.
fn axis_check(name: &str, x: f64) -> Option<&'static str> {
    match name {
        "P_over_Pstar" if x <= 0.0 => Some("P/P* must be > 0"),
        "b_tilde" if x < 0.0 => Some("b_tilde must be >= 0"),
        "delta_L" if x <= 0.0 => Some("delta_L must be > 0"),
        "I" if x <= 0.0 => Some("the inertial number I must be > 0"),
        _ => None,
    }
}

fn axis(ctx: &Ctx, node: &MarkedYaml, name: &str) -> Result<Vec<f64>, GridError> {
    let key = format!("grid.{name}");
    let mut values: Vec<(f64, &MarkedYaml)> = Vec::new();
    match &node.data {
        YamlData::Sequence(seq) => {
            if seq.is_empty() {
                return Err(GridError::Empty {
                    loc: ctx.loc(node),
                    key,
                });
            }
            for v in seq {
                values.push((number(ctx, v, &key)?, v));
            }
        }
        YamlData::Value(Scalar::Integer(_)) | YamlData::Value(Scalar::FloatingPoint(_)) => {
            values.push((number(ctx, node, &key)?, node));
        }
        YamlData::Mapping(map) => {
            if map.len() != 1 {
                return Err(wrong(
                    ctx,
                    node,
                    &key,
                    "a list, {linspace: [a, b, n]} or {logspace: [a, b, n]}",
                ));
            }
            let es = entries(ctx, node, &key, &key, &["linspace", "logspace"])?;
            let (kind, spec) = &es[0];
            let skey = format!("{key}.{kind}");
            let YamlData::Sequence(abn) = &spec.data else {
                return Err(wrong(ctx, spec, &skey, "a list [a, b, n]"));
            };
            if abn.len() != 3 {
                return Err(wrong(ctx, spec, &skey, "a list of three items [a, b, n]"));
            }
            let a = number(ctx, &abn[0], &skey)?;
            let b = number(ctx, &abn[1], &skey)?;
            let n = match &abn[2].data {
                YamlData::Value(Scalar::Integer(n)) if *n >= 1 => *n as u64,
                YamlData::Value(Scalar::Integer(n)) => {
                    return Err(GridError::BadCount {
                        loc: ctx.loc(&abn[2]),
                        key: skey,
                        n: n.to_string(),
                    })
                }
                _ => {
                    return Err(GridError::BadCount {
                        loc: ctx.loc(&abn[2]),
                        key: skey,
                        n: kind_short(&abn[2]),
                    })
                }
            };
            if n > 1 && a == b {
                return Err(range_err(
                    ctx,
                    spec,
                    &skey,
                    a,
                    "a == b with n > 1 repeats one value",
                ));
            }
            if *kind == "logspace" && (a.abs() > 300.0 || b.abs() > 300.0) {
                return Err(range_err(
                    ctx,
                    spec,
                    &skey,
                    if a.abs() > 300.0 { a } else { b },
                    "logspace exponents must lie within [-300, 300]",
                ));
            }
            if n > 100_000_000 {
                return Err(GridError::BadCount {
                    loc: ctx.loc(&abn[2]),
                    key: skey,
                    n: format!("{n} (more than 10^8 values on one axis)"),
                });
            }
            for k in 0..n {
                // Endpoints exact: t = k/(n-1), x = a + (b-a) t, with x = b at k = n-1.
                let e = if n == 1 {
                    a
                } else if k == n - 1 {
                    b
                } else {
                    a + (b - a) * (k as f64) / ((n - 1) as f64)
                };
                let x = if *kind == "logspace" { pow10(e) } else { e };
                let x = if x == 0.0 { 0.0 } else { x };
                values.push((x, spec));
            }
        }
        _ => {
            return Err(wrong(
                ctx,
                node,
                &key,
                "a list, {linspace: [a, b, n]} or {logspace: [a, b, n]}",
            ))
        }
    }
    let mut out = Vec::with_capacity(values.len());
    let mut seen = std::collections::HashSet::with_capacity(values.len());
    for (x, n) in values {
        if let Some(reason) = axis_check(name, x) {
            return Err(range_err(ctx, n, &key, x, reason));
        }
        if !seen.insert(x.to_bits()) {
            return Err(GridError::DuplicateValue {
                loc: ctx.loc(n),
                key,
                value: x,
            });
        }
        out.push(x);
    }
    Ok(out)
}

/// 10^e, exact (the nearest double to the decimal literal `1eN`) for integer exponents, so
/// that `{logspace: [-3, 0, 4]}` gives exactly 0.001, 0.01, 0.1, 1 and ids do not depend on the
/// platform's `pow`.
fn pow10(e: f64) -> f64 {
    if e.fract() == 0.0 {
        if let Ok(x) = format!("1e{}", e as i64).parse::<f64>() {
            return x;
        }
    }
    10f64.powf(e)
}

fn kind_short(node: &MarkedYaml) -> String {
    match &node.data {
        YamlData::Value(Scalar::FloatingPoint(x)) => format!("{}", x.into_inner()),
        _ => kind(node),
    }
}

fn physics(
    ctx: &Ctx,
    node: &MarkedYaml,
    closure: &ClosureSource,
) -> Result<PhysicsSettings, GridError> {
    let es = entries(ctx, node, "physics", "physics", PHYSICS_KEYS)?;
    let mut ph = PhysicsSettings::default();
    let mut mu_lub_node = None;
    for (k, v) in &es {
        let key = format!("physics.{k}");
        match k.as_str() {
            "closure_table" => {
                let rel = string(ctx, v, &key)?;
                ph.closure_table = Some(match closure {
                    ClosureSource::Dir(base_dir) => {
                        let path: PathBuf = base_dir.join(&rel);
                        let bytes = std::fs::read(&path).map_err(|source| GridError::Io {
                            file: format!("{} ({}: `{key}`)", path.display(), ctx.loc(v)),
                            source,
                        })?;
                        ClosureRef {
                            path,
                            digest: *blake3::hash(&bytes).as_bytes(),
                        }
                    }
                    ClosureSource::Known(Some(c)) => c.clone(),
                    ClosureSource::Known(None) => {
                        return Err(GridError::MissingKey {
                            loc: ctx.loc(v),
                            key: format!("{key} (its digest was not supplied with the grid)"),
                        })
                    }
                });
            }
            _ => {
                let x = number(ctx, v, &key)?;
                let bad = |reason: &str| Err(range_err(ctx, v, &key, x, reason));
                match k.as_str() {
                    "mu_dry" => {
                        if x <= 0.0 {
                            return bad("mu_dry must be > 0");
                        }
                        ph.mu_dry = x;
                    }
                    "mu_lub_inf" => {
                        if x < 0.0 {
                            return bad("mu_lub_inf must be >= 0");
                        }
                        ph.mu_lub_inf = x;
                        mu_lub_node = Some(*v);
                    }
                    "alpha" => {
                        if x <= 0.0 {
                            return bad("alpha of eq. (S2) must be > 0");
                        }
                        ph.alpha = x;
                    }
                    "beta" => {
                        if x <= 0.0 {
                            return bad("beta of eq. (S2) must be > 0");
                        }
                        ph.beta = x;
                    }
                    "f_coeff" => {
                        if x <= 0.0 {
                            return bad("f_coeff of eq. (S3) must be > 0");
                        }
                        ph.f_coeff = x;
                    }
                    _ => ph.f_exponent = x, // "f_exponent": any finite value
                }
            }
        }
    }
    if ph.mu_lub_inf >= ph.mu_dry {
        let n = mu_lub_node.unwrap_or(node);
        return Err(range_err(
            ctx,
            n,
            "physics.mu_lub_inf",
            ph.mu_lub_inf,
            &format!(
                "must be < mu_dry = {} (0 <= mu_lub_inf < mu_dry)",
                ph.mu_dry
            ),
        ));
    }
    Ok(ph)
}

fn dem(ctx: &Ctx, node: &MarkedYaml) -> Result<DemSettings, GridError> {
    // `dem: {}` and `dem:` (null) both mean all defaults.
    if matches!(node.data, YamlData::Value(Scalar::Null)) {
        return Ok(DemSettings::default());
    }
    let es = entries(ctx, node, "dem", "dem", DEM_KEYS)?;
    let mut d = DemSettings::default();
    for (k, v) in &es {
        let key = format!("dem.{k}");
        match k.as_str() {
            "seed" => {
                let s = integer(ctx, v, &key)?;
                if s < 0 {
                    return Err(range_err(ctx, v, &key, s as f64, "seed must be >= 0"));
                }
                d.seed = s as u64;
            }
            "threads" => {
                let t = integer(ctx, v, &key)?;
                if !(1..=4096).contains(&t) {
                    return Err(range_err(
                        ctx,
                        v,
                        &key,
                        t as f64,
                        "threads must be in 1..=4096",
                    ));
                }
                d.threads = t as usize;
            }
            "friction" => {
                d.friction = match &v.data {
                    YamlData::Value(Scalar::String(s)) if s == "coated" => DemFriction::Coated,
                    YamlData::Mapping(_) => {
                        let fe = entries(ctx, v, &key, &key, &["constant"])?;
                        let Some(c) = get(&fe, "constant") else {
                            return Err(GridError::MissingKey {
                                loc: ctx.loc(v),
                                key: format!("{key}.constant"),
                            });
                        };
                        let ckey = format!("{key}.constant");
                        let x = number(ctx, c, &ckey)?;
                        if x < 0.0 {
                            return Err(range_err(
                                ctx,
                                c,
                                &ckey,
                                x,
                                "a friction coefficient must be >= 0",
                            ));
                        }
                        DemFriction::Constant(x)
                    }
                    _ => return Err(wrong(ctx, v, &key, "`coated` or {constant: mu_p}")),
                };
            }
            _ => {
                let x = number(ctx, v, &key)?;
                let bad = |reason: &str| Err(range_err(ctx, v, &key, x, reason));
                match k.as_str() {
                    "pressure_Pa" if x <= 0.0 => return bad("pressure must be > 0 Pa"),
                    "pressure_Pa" => d.pressure_pa = x,
                    "diameter_m" if x <= 0.0 => return bad("diameter must be > 0 m"),
                    "diameter_m" => d.diameter_m = x,
                    "cell_x_d" | "cell_y_d" if x < 4.0 => {
                        return bad("a periodic cell must be at least 4 diameters wide")
                    }
                    "cell_x_d" => d.cell_x_d = x,
                    "cell_y_d" => d.cell_y_d = x,
                    "height_d" if x < 2.0 => {
                        return bad("the layer must be at least 2 diameters thick")
                    }
                    "height_d" => d.height_d = x,
                    "polydispersity" if !(0.0..0.5).contains(&x) => {
                        return bad("polydispersity must be in [0, 0.5)")
                    }
                    "polydispersity" => d.polydispersity = x,
                    "min_strain" if x < 0.0 => return bad("min_strain must be >= 0"),
                    "min_strain" => d.min_strain = x,
                    "strain_budget" if x <= 0.0 => return bad("strain_budget must be > 0"),
                    "strain_budget" => d.strain_budget = x,
                    "window_strain" if x <= 0.0 => return bad("window_strain must be > 0"),
                    "window_strain" => d.window_strain = x,
                    "cohesion" if x < 0.0 => return bad("cohesion must be >= 0"),
                    _ => d.cohesion = x,
                }
            }
        }
    }
    if d.strain_budget < d.min_strain + d.window_strain {
        let n = get(&es, "strain_budget").unwrap_or(node);
        return Err(range_err(
            ctx,
            n,
            "dem.strain_budget",
            d.strain_budget,
            &format!(
                "must be >= min_strain + window_strain = {}",
                d.min_strain + d.window_strain
            ),
        ));
    }
    Ok(d)
}

/// How `physics.closure_table` is resolved.
pub(crate) enum ClosureSource<'a> {
    /// Read the file relative to this directory and hash it.
    Dir(&'a Path),
    /// Use a reference computed elsewhere (a worker gets it from the coordinator).
    Known(Option<ClosureRef>),
}

pub(crate) fn parse(text: &str, file: &str, closure: ClosureSource) -> Result<Grid, GridError> {
    let ctx = Ctx { file };
    let docs = MarkedYaml::load_from_str(text).map_err(|e| GridError::Syntax {
        loc: Location {
            file: file.to_string(),
            line: e.marker().line(),
            col: e.marker().col() + 1,
        },
        message: e.info().to_string(),
    })?;
    let top_loc = Location {
        file: file.to_string(),
        line: 1,
        col: 1,
    };
    let root = match docs.as_slice() {
        [] => {
            return Err(GridError::MissingKey {
                loc: top_loc,
                key: "name".into(),
            })
        }
        [one] => one,
        [_, second, ..] => {
            return Err(GridError::Syntax {
                loc: ctx.loc(second),
                message: "more than one YAML document; a grid file holds one".into(),
            })
        }
    };
    let es = entries(&ctx, root, "(top level)", "the top level", TOP_KEYS)?;
    let need = |key: &str| {
        get(&es, key).ok_or_else(|| GridError::MissingKey {
            loc: ctx.loc(root),
            key: key.to_string(),
        })
    };

    let name_node = need("name")?;
    let name = string(&ctx, name_node, "name")?;
    if name.trim().is_empty() {
        return Err(GridError::Empty {
            loc: ctx.loc(name_node),
            key: "name".into(),
        });
    }
    if let Some(d) = get(&es, "description") {
        string(&ctx, d, "description")?;
    }

    let models_node = need("models")?;
    let mut models = Vec::new();
    let model_items: Vec<&MarkedYaml> = match &models_node.data {
        YamlData::Sequence(s) => s.iter().collect(),
        YamlData::Value(Scalar::String(_)) => vec![models_node],
        _ => return Err(wrong(&ctx, models_node, "models", "a list of model names")),
    };
    if model_items.is_empty() {
        return Err(GridError::Empty {
            loc: ctx.loc(models_node),
            key: "models".into(),
        });
    }
    for m in model_items {
        let s = string(&ctx, m, "models")?;
        let model = Model::from_name(&s).ok_or_else(|| GridError::UnknownModel {
            loc: ctx.loc(m),
            name: s.clone(),
        })?;
        if models.contains(&model) {
            return Err(GridError::WrongType {
                loc: ctx.loc(m),
                key: "models".into(),
                expected: "each model at most once".into(),
                found: format!("`{s}` twice"),
            });
        }
        models.push(model);
    }

    let grid_node = need("grid")?;
    let ges = entries(&ctx, grid_node, "grid", "grid", AXIS_KEYS)?;
    let axis_of = |name: &str| -> Result<Vec<f64>, GridError> {
        let n = get(&ges, name).ok_or_else(|| GridError::MissingKey {
            loc: ctx.loc(grid_node),
            key: format!("grid.{name}"),
        })?;
        axis(&ctx, n, name)
    };
    let axes = Axes {
        p_over_pstar: axis_of("P_over_Pstar")?,
        b_tilde: axis_of("b_tilde")?,
        delta_l: axis_of("delta_L")?,
        i: axis_of("I")?,
    };

    let physics = match get(&es, "physics") {
        Some(n) if matches!(n.data, YamlData::Value(Scalar::Null)) => PhysicsSettings::default(),
        Some(n) => physics(&ctx, n, &closure)?,
        None => PhysicsSettings::default(),
    };

    // The `dem` section is read (and validated) only when a DEM model is requested.
    let dem = if models.contains(&Model::Dem) {
        Some(match get(&es, "dem") {
            Some(n) => dem(&ctx, n)?,
            None => DemSettings::default(),
        })
    } else {
        None
    };

    let output = match get(&es, "output") {
        Some(n) => {
            let s = string(&ctx, n, "output")?;
            if s.trim().is_empty() {
                return Err(GridError::Empty {
                    loc: ctx.loc(n),
                    key: "output".into(),
                });
            }
            Some(PathBuf::from(s))
        }
        None => None,
    };

    Ok(Grid {
        name,
        models,
        axes,
        physics,
        dem,
        output,
        file: file.to_string(),
        text: text.to_string(),
    })
}
