//! The flow-curve [`Problem`]: recordings + candidate family + mechanism library.

use crate::atlas_base::AtlasTable;
use crate::diagnose::{Candidate, Diagnosis, Problem};
use crate::error::Result;
use crate::lm::ParamSpec;
use crate::locate::{mismatch_table, MismatchRow, Variable};
use crate::models::{
    BaseKind, Mechanism, RheoFamily, SizeModel, CLOSURE_LOG10_K_DEFAULT, COHESION_D_REF,
};
use crate::recordings::RheoPoint;

/// Flow curves against the mean-field family.
pub struct RheoProblem {
    pub family: RheoFamily,
    pub points: Vec<RheoPoint>,
    /// The library, in candidate order.
    pub mechanisms: Vec<Mechanism>,
    /// Calibration box of an atlas base (log10 𝓛*∞, log10 B/nm); `None` otherwise.
    atlas_specs: Option<Vec<ParamSpec>>,
    /// Where a fixed closure came from (for the model label).
    closure_label: Option<String>,
    /// Degrees of freedom of the errors when they were estimated from the data.
    error_dof: Option<usize>,
}

impl RheoProblem {
    /// Flow curves against the mean-field (or extended) model with a calibrated closure;
    /// `delta_l` fixes ΔL (from tribology), `None` fits it.
    pub fn new(
        kind: BaseKind,
        delta_l: Option<f64>,
        points: Vec<RheoPoint>,
    ) -> Result<RheoProblem> {
        Ok(RheoProblem {
            family: RheoFamily::new(kind, delta_l, &points)?,
            points,
            mechanisms: Mechanism::ALL.to_vec(),
            atlas_specs: None,
            closure_label: None,
            error_dof: None,
        })
    }

    /// Flow curves against the mean-field with a given closure (e.g. `sweep calibrate`'s
    /// DEM-calibrated table): free 𝓛*∞ per grain size, B, and ΔL unless fixed.
    pub fn with_closure(
        kind: BaseKind,
        delta_l: Option<f64>,
        closure: sweep_physics::Closure,
        label: &str,
        points: Vec<RheoPoint>,
    ) -> Result<RheoProblem> {
        Ok(RheoProblem {
            family: RheoFamily::with_closure(kind, delta_l, closure, &points)?,
            points,
            mechanisms: Mechanism::ALL.to_vec(),
            atlas_specs: None,
            closure_label: Some(label.to_string()),
            error_dof: None,
        })
    }

    /// Flow curves against an atlas base: refuses (naming the rows or the range) recordings
    /// that no calibration maps inside the atlas's grid.
    pub fn with_atlas(table: AtlasTable, points: Vec<RheoPoint>) -> Result<RheoProblem> {
        let specs = table.calibration_box(&points)?.to_vec();
        Ok(RheoProblem {
            family: RheoFamily::with_atlas(table)?,
            points,
            mechanisms: Mechanism::ALL.to_vec(),
            atlas_specs: Some(specs),
            closure_label: None,
            error_dof: None,
        })
    }

    /// Declares the errors estimated from the data on `dof` degrees of freedom (`None`: given).
    pub fn with_error_dof(mut self, dof: Option<usize>) -> RheoProblem {
        self.error_dof = dof;
        self
    }

    /// Runs the diagnosis loop on this problem.
    pub fn run(&self, profile: bool) -> Result<Diagnosis> {
        crate::diagnose::run(self, &|t, m, r| self.locate(t, m, r), profile)
    }

    /// The variables the residuals are tested along, given a fit `theta` (for P/P*).
    pub fn variables(&self, theta: &[f64], mech: Option<usize>) -> Result<Vec<Variable>> {
        let preds =
            self.family
                .predict_all(theta, mech.map(|m| self.mechanisms[m]), &self.points)?;
        let b_scale = self.family.layout.b_scale(theta);
        let pts = &self.points;
        let col = |f: &dyn Fn(&RheoPoint) -> f64| pts.iter().map(f).collect::<Vec<f64>>();
        let mut v = vec![
            Variable {
                name: "P_Pa".into(),
                values: col(&|p| p.p),
                log: false,
            },
            Variable {
                name: "I".into(),
                values: col(&|p| p.i),
                log: true,
            },
            Variable {
                name: "b_nm".into(),
                values: col(&|p| p.b * 1e9),
                log: false,
            },
            Variable {
                name: "d_mm".into(),
                values: col(&|p| p.d * 1e3),
                log: false,
            },
            Variable {
                name: "P_over_Pstar".into(),
                values: preds
                    .iter()
                    .map(|q| {
                        if q.p_over_pstar.is_finite() {
                            q.p_over_pstar
                        } else {
                            f64::NAN
                        }
                    })
                    .collect(),
                log: true,
            },
            Variable {
                name: "b_tilde".into(),
                values: col(&|p| p.b / b_scale),
                log: false,
            },
            Variable {
                // Cohesion number for a reference adhesion of 1 mN at d = 1 mm (only its ordering matters).
                name: "cohesion_number".into(),
                values: col(&|p| {
                    1e-3 * (p.d / COHESION_D_REF) * (1.0 - (-p.b / b_scale).exp())
                        / (p.p * p.d * p.d)
                }),
                log: true,
            },
        ];
        if pts.iter().all(|p| p.h.is_some()) {
            v.push(Variable {
                name: "h_over_d".into(),
                values: col(&|p| p.h.unwrap_or(0.0) / p.d),
                log: false,
            });
        }
        Ok(v)
    }

    pub fn locate(
        &self,
        theta: &[f64],
        mech: Option<usize>,
        residuals: &[f64],
    ) -> Result<Vec<MismatchRow>> {
        let vars = self.variables(theta, mech)?;
        let tiebreak: Vec<f64> = self.points.iter().map(|p| p.i).collect();
        Ok(mismatch_table(
            &vars,
            self.observables(),
            residuals,
            &tiebreak,
        ))
    }

    fn levels(&self, f: impl Fn(&RheoPoint) -> f64) -> Vec<f64> {
        let mut v: Vec<f64> = self.points.iter().map(f).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v.dedup();
        v
    }
}

impl Problem for RheoProblem {
    fn kind(&self) -> &'static str {
        "rheology"
    }

    fn model_label(&self) -> String {
        let l = &self.family.layout;
        let dl = match l.delta_l_fixed {
            Some(v) => format!("Delta_L = {v} fixed"),
            None => "Delta_L fitted".into(),
        };
        let sizes = match &l.sizes {
            SizeModel::Levels(v) if v.len() > 1 => {
                format!("one L*_inf per grain size ({} sizes)", v.len())
            }
            SizeModel::Levels(_) => "one L*_inf".into(),
            SizeModel::PowerLaw => "L*_inf = 10^a (d/1 mm)^k".into(),
        };
        if let Some(c) = &self.closure_label {
            return format!(
                "{} with the closure {c} ({dl}; free: {sizes}, log10 B)",
                self.family.kind.name()
            );
        }
        if let Some(t) = &self.family.atlas {
            return format!(
                "atlas {} (model {}, Delta_L = {}, mu_dry = {}, mu_lub_inf = {}; multilinear in ln P/P*, b_tilde, Delta_L, ln I)",
                t.path.display(),
                t.model,
                t.delta_l,
                t.mu_dry,
                t.mu_lub_inf
            );
        }
        format!(
            "{} ({dl}; {sizes}; closure end values and shape calibrated)",
            self.family.kind.name()
        )
    }

    fn n_points(&self) -> usize {
        self.points.len()
    }

    fn observables(&self) -> &'static [&'static str] {
        &["mu", "phi"]
    }

    fn base_specs(&self) -> Vec<ParamSpec> {
        match &self.atlas_specs {
            Some(s) => s.clone(),
            None => self.family.layout.specs(),
        }
    }

    fn base_starts(&self, idx: &[usize]) -> Vec<Vec<f64>> {
        if let Some(s) = &self.atlas_specs {
            // A 9 x 4 grid over the calibration box (its interior: the edges are refits' bounds).
            let at = |sp: &ParamSpec, k: usize, n: usize| {
                sp.lo + (sp.hi - sp.lo) * (k as f64 + 0.5) / n as f64
            };
            return (0..9)
                .flat_map(|kl| (0..4).map(move |kb| (kl, kb)))
                .map(|(kl, kb)| vec![at(&s[0], kl, 9), at(&s[1], kb, 4)])
                .collect();
        }
        let closure = self.closure_start(idx);
        let layout = &self.family.layout;
        let mut out = Vec::new();
        for lb in [1.3, 1.8, 2.2, 2.6] {
            let shared: Vec<Vec<f64>> = (0..17)
                .map(|kl| layout.start(-11.0 + 0.5 * kl as f64, lb, 0.9, &closure))
                .collect();
            if let Some(t) = self.per_size_start(&shared, idx) {
                out.push(t);
            }
            out.extend(shared);
        }
        out
    }

    fn candidates(&self) -> Vec<Candidate> {
        self.mechanisms
            .iter()
            .map(|&m| {
                let info = m.info();
                Candidate {
                    name: info.name.into(),
                    specs: m.params(&self.points),
                    one_sided: true,
                    reported: info.reported.into(),
                    unit: info.unit.into(),
                    plausible: info.plausible,
                    physics: info.physics.into(),
                    reveal: info.reveal.into(),
                    starts: m.starts(&self.points),
                    to_reported: match m {
                        Mechanism::ContactDistribution => {
                            |x| Mechanism::ContactDistribution.to_reported(x)
                        }
                        Mechanism::Cohesion => |x| Mechanism::Cohesion.to_reported(x),
                        Mechanism::CoatingHeterogeneity => {
                            |x| Mechanism::CoatingHeterogeneity.to_reported(x)
                        }
                        Mechanism::WallSlip => |x| Mechanism::WallSlip.to_reported(x),
                        Mechanism::ParticleStiffness => {
                            |x| Mechanism::ParticleStiffness.to_reported(x)
                        }
                    },
                    not_applicable: m.applicable(&self.points, self.family.kind).err(),
                }
            })
            .collect()
    }

    fn residuals(&self, theta: &[f64], mech: Option<usize>, idx: &[usize]) -> Result<Vec<f64>> {
        self.family
            .residuals(theta, mech.map(|m| self.mechanisms[m]), &self.points, idx)
    }

    fn folds(&self) -> Vec<(String, Vec<usize>)> {
        let mut folds = Vec::new();
        type Getter = fn(&RheoPoint) -> f64;
        // With one free 𝓛*∞ per grain size, a held-out size has no 𝓛*∞ of its own: its
        // prediction would test nothing the model claims, so sizes are held out only under
        // the power law in d.
        let sizes_free = matches!(self.family.layout.sizes, SizeModel::Levels(_));
        let vars: [(&str, Getter, f64, bool); 3] = [
            ("P_Pa", |p| p.p, 1.0, true),
            ("b_nm", |p| p.b, 1e9, true),
            (
                "d_mm",
                |p| p.d,
                1e3,
                !sizes_free || self.atlas_specs.is_some(),
            ),
        ];
        let mut vars = vars.to_vec();
        if self.points.iter().all(|p| p.h.is_some()) {
            // Layers of several relative thicknesses: what wall slip claims to extrapolate.
            let hd: Getter = |p| p.h.unwrap_or(0.0) / p.d;
            vars.push(("h_over_d", hd, 1.0, true));
        }
        for (name, get, unit, usable) in vars {
            let lv = self.levels(get);
            // A variable with two levels is not held out: one level alone cannot constrain the
            // dependence on it (e.g. the d⁴ of P*), so the held-out error would measure nothing.
            if lv.len() < 3 || !usable {
                continue;
            }
            for l in lv {
                let held: Vec<usize> = (0..self.points.len())
                    .filter(|k| get(&self.points[*k]) == l)
                    .collect();
                folds.push((format!("{name} = {}", l * unit), held));
            }
        }
        if folds.len() < 3 {
            // Too few levels: hold out whole curves instead.
            let mut keys: Vec<_> = self
                .points
                .iter()
                .map(crate::recordings::curve_key)
                .collect();
            keys.sort();
            keys.dedup();
            folds = keys
                .iter()
                .map(|key| {
                    let held = (0..self.points.len())
                        .filter(|k| crate::recordings::curve_key(&self.points[*k]) == *key)
                        .collect();
                    (format!("curve {}", key.3), held)
                })
                .collect();
        }
        folds
    }

    fn error_dof(&self) -> Option<usize> {
        self.error_dof
    }
}

impl RheoProblem {
    /// Starting closure parameters from the data's extremes (empty with a given closure).
    fn closure_start(&self, idx: &[usize]) -> Vec<f64> {
        if !self.family.layout.closure_free {
            return Vec::new();
        }
        let pts: Vec<&RheoPoint> = idx.iter().map(|k| &self.points[*k]).collect();
        let dry: Vec<&&RheoPoint> = pts.iter().filter(|p| p.b == 0.0).collect();
        let min_mu = |v: &[&&RheoPoint]| v.iter().map(|p| p.mu).fold(f64::INFINITY, f64::min);
        let max_phi = |v: &[&&RheoPoint]| v.iter().map(|p| p.phi).fold(f64::NEG_INFINITY, f64::max);
        let all: Vec<&&RheoPoint> = pts.iter().collect();
        let mu_dry = if dry.is_empty() {
            0.38
        } else {
            min_mu(&dry).clamp(0.06, 0.79)
        };
        let phi_dry = if dry.is_empty() {
            0.58
        } else {
            max_phi(&dry).clamp(0.41, 0.74)
        };
        let mu0 = (min_mu(&all) - 0.03).clamp(0.0, mu_dry);
        let phi0 = (max_phi(&all) + 0.01).clamp(phi_dry, 0.74);
        let ln_i0 = 0.3f64.ln();
        vec![
            mu0,
            mu_dry,
            0.3,
            0.3,
            ln_i0,
            ln_i0,
            phi0,
            phi_dry,
            -0.1,
            -0.1,
            CLOSURE_LOG10_K_DEFAULT,
        ]
    }

    /// A start whose 𝓛*∞ of each grain size is the best of the shared grid for that size's own
    /// points (𝓛*∞ spans decades between sizes, Fig. 4c, so one shared value starts far off).
    fn per_size_start(&self, shared: &[Vec<f64>], idx: &[usize]) -> Option<Vec<f64>> {
        let SizeModel::Levels(sizes) = &self.family.layout.sizes else {
            return None;
        };
        if sizes.len() < 2 {
            return None;
        }
        let mut best = shared[0].clone();
        for (j, d) in sizes.iter().enumerate() {
            let own: Vec<usize> = idx
                .iter()
                .copied()
                .filter(|k| self.points[*k].d == *d && self.points[*k].b > 0.0)
                .collect();
            let chi = |t: &[f64]| -> f64 {
                self.residuals(t, None, &own)
                    .map_or(f64::INFINITY, |r| r.iter().map(|v| v * v).sum())
            };
            let pick = shared
                .iter()
                .min_by(|a, b| chi(a).total_cmp(&chi(b)))
                .map(|t| t[j])?;
            best[j] = pick;
        }
        Some(best)
    }
}

/// Runs the whole loop on flow curves against the mean-field with a given closure.
pub fn diagnose_rheology_closure(
    points: Vec<RheoPoint>,
    kind: BaseKind,
    delta_l: Option<f64>,
    closure: sweep_physics::Closure,
    label: &str,
    profile: bool,
) -> Result<(RheoProblem, crate::diagnose::Diagnosis)> {
    let pb = RheoProblem::with_closure(kind, delta_l, closure, label, points)?;
    let d = pb.run(profile)?;
    Ok((pb, d))
}

/// Runs the whole loop on flow curves against an atlas base.
pub fn diagnose_rheology_atlas(
    points: Vec<RheoPoint>,
    table: AtlasTable,
    profile: bool,
) -> Result<(RheoProblem, crate::diagnose::Diagnosis)> {
    let pb = RheoProblem::with_atlas(table, points)?;
    let d = pb.run(profile)?;
    Ok((pb, d))
}

/// Runs the whole loop on flow curves with given errors; `delta_l` `None` fits ΔL.
pub fn diagnose_rheology(
    points: Vec<RheoPoint>,
    kind: BaseKind,
    delta_l: Option<f64>,
    profile: bool,
) -> Result<(RheoProblem, crate::diagnose::Diagnosis)> {
    let pb = RheoProblem::new(kind, delta_l, points)?;
    let d = pb.run(profile)?;
    Ok((pb, d))
}

impl RheoProblem {
    /// Residual map and data-with-fits figures.
    pub fn figures(&self, d: &crate::diagnose::Diagnosis) -> Result<Vec<crate::report::Figure>> {
        use crate::report::{Figure, Panel, Series, Style};
        let all: Vec<usize> = (0..self.points.len()).collect();
        let r = self.residuals(&d.theta_before, None, &all)?;
        let vars = self.variables(&d.theta_before, None)?;
        let mut panels = Vec::new();
        for (o, obs) in ["mu", "phi"].iter().enumerate() {
            for v in &vars {
                let xy = v
                    .values
                    .iter()
                    .enumerate()
                    .map(|(k, x)| (*x, r[2 * k + o]))
                    .collect();
                panels.push(Panel {
                    title: format!("{obs} residual vs {}", v.name),
                    x_label: v.name.clone(),
                    y_label: format!("({obs} - model)/sigma"),
                    log_x: v.log,
                    series: vec![Series {
                        label: String::new(),
                        color: o,
                        style: Style::Points,
                        xy,
                    }],
                });
            }
        }
        let mut figs = vec![Figure {
            file: "residual_map.svg".into(),
            caption: "Error-normalised residuals of the base fit along each variable (mu: blue, phi: orange). Structure (trends, runs) marks where the model fails.".into(),
            columns: 4,
            panels,
        }];
        // Data with the base (dashed) and improved (solid) fits, one panel per (d, b).
        let mut db: Vec<(f64, f64)> = self.points.iter().map(|p| (p.d, p.b)).collect();
        db.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        db.dedup();
        let mut pressures: Vec<f64> = self.points.iter().map(|p| p.p).collect();
        pressures.sort_by(|a, b| a.total_cmp(b));
        pressures.dedup();
        let mech_after = d.accepted_index.map(|m| self.mechanisms[m]);
        for (o, obs) in ["mu", "phi"].iter().enumerate() {
            let mut panels = Vec::new();
            for &(dd, bb) in &db {
                let mut series = Vec::new();
                for (pi, &p) in pressures.iter().enumerate() {
                    let pts: Vec<&RheoPoint> = self
                        .points
                        .iter()
                        .filter(|q| q.d == dd && q.b == bb && q.p == p)
                        .collect();
                    if pts.is_empty() {
                        continue;
                    }
                    series.push(Series {
                        label: format!("P = {p} Pa"),
                        color: pi,
                        style: Style::Points,
                        xy: pts
                            .iter()
                            .map(|q| (q.i, if o == 0 { q.mu } else { q.phi }))
                            .collect(),
                    });
                    let (lo, hi) = pts
                        .iter()
                        .fold((f64::MAX, f64::MIN), |a, q| (a.0.min(q.i), a.1.max(q.i)));
                    let grid: Vec<RheoPoint> = (0..40)
                        .map(|k| {
                            let mut g = pts[0].clone();
                            g.i = lo * (hi / lo).powf(k as f64 / 39.0);
                            g
                        })
                        .collect();
                    for (theta, mech, style) in [
                        (&d.theta_before, None, Style::Dashed),
                        (&d.theta_after, mech_after, Style::Line),
                    ] {
                        if style == Style::Line && mech.is_none() {
                            continue;
                        }
                        let pr = self.family.predict_all(theta, mech, &grid)?;
                        series.push(Series {
                            label: String::new(),
                            color: pi,
                            style,
                            xy: grid
                                .iter()
                                .zip(&pr)
                                .map(|(g, q)| (g.i, if o == 0 { q.mu } else { q.phi }))
                                .collect(),
                        });
                    }
                }
                panels.push(Panel {
                    title: format!("d = {} mm, b = {} nm", dd * 1e3, (bb * 1e9).round()),
                    x_label: "I".into(),
                    y_label: obs.to_string(),
                    log_x: true,
                    series,
                });
            }
            figs.push(Figure {
                file: format!("fit_{obs}.svg"),
                caption: format!("{obs}(I): data (points), base fit (dashed) and improved fit with the accepted mechanism (solid, if any)."),
                columns: 4,
                panels,
            });
        }
        Ok(figs)
    }
}
