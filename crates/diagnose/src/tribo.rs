//! The same loop for four-ball recordings against the friction law eq. (8) (Section 5):
//! base parameters 𝓛*∞ per grain size (the paper finds it depends on d, Fig. 4c), ΔL, μ_dry and
//! μ_lub∞ (as μ_dry times a fraction, so μ_lub∞ < μ_dry always holds); B fixed (287 nm, Fig. 3d).
//! Mechanisms: `stribeck_rise` (a hydrodynamic rise k √(𝓛/𝓛*∞) at high 𝓛, which eq. 8 lacks,
//! Section 5) and `load_dependence` (μ_p (1 + n ln(F_n/0.1 N)), a load dependence beyond 𝓛).

use sweep_physics::defaults::{B_M, ETA_PA_S};
use sweep_physics::{lubrication_number, FrictionLaw};

use crate::diagnose::{Candidate, Diagnosis, Problem};
use crate::error::Result;
use crate::lm::ParamSpec;
use crate::locate::{mismatch_table, MismatchRow, Variable};
use crate::recordings::TriboPoint;

/// Reference load of `load_dependence` (N).
pub const LOAD_REF_N: f64 = 0.1;

/// Four-ball data against eq. (8).
pub struct TriboProblem {
    pub points: Vec<TriboPoint>,
    /// Distinct grain sizes (m); one 𝓛*∞ each.
    pub sizes: Vec<f64>,
    pub b_scale: f64,
    size_index: Vec<usize>,
}

const MECHS: [&str; 2] = ["stribeck_rise", "load_dependence"];

impl TriboProblem {
    pub fn new(points: Vec<TriboPoint>) -> TriboProblem {
        let mut sizes: Vec<f64> = points.iter().map(|p| p.d).collect();
        sizes.sort_by(|a, b| a.total_cmp(b));
        sizes.dedup();
        let size_index = points
            .iter()
            .map(|p| sizes.iter().position(|d| *d == p.d).unwrap_or(0))
            .collect();
        TriboProblem {
            points,
            sizes,
            b_scale: B_M,
            size_index,
        }
    }

    fn nb(&self) -> usize {
        self.sizes.len() + 3
    }

    /// μ_p predicted at point k; also returns 𝓛/𝓛*∞.
    pub fn predict(&self, theta: &[f64], mech: Option<usize>, k: usize) -> Result<(f64, f64)> {
        let ns = self.sizes.len();
        let pt = &self.points[k];
        let l_inf = 10f64.powf(theta[self.size_index[k]]);
        let delta_l = theta[ns];
        let mu_dry = theta[ns + 1];
        let law = FrictionLaw::new(mu_dry, mu_dry * theta[ns + 2], delta_l)?;
        let l_ratio = if pt.b > 0.0 {
            lubrication_number(ETA_PA_S, pt.v, pt.b, pt.f_n)? / l_inf
        } else {
            0.0
        };
        let mut mu = law.mu_p(l_ratio, pt.b / self.b_scale);
        match mech {
            Some(0) => mu += theta[self.nb()] * l_ratio.sqrt(),
            Some(1) => mu *= 1.0 + theta[self.nb()] * (pt.f_n / LOAD_REF_N).ln(),
            _ => {}
        }
        Ok((mu, l_ratio))
    }

    pub fn locate(
        &self,
        theta: &[f64],
        mech: Option<usize>,
        residuals: &[f64],
    ) -> Result<Vec<MismatchRow>> {
        let lr: Vec<f64> = (0..self.points.len())
            .map(|k| {
                self.predict(theta, mech, k)
                    .map(|(_, l)| if l > 0.0 { l } else { f64::NAN })
            })
            .collect::<Result<_>>()?;
        let col = |f: &dyn Fn(&TriboPoint) -> f64| self.points.iter().map(f).collect::<Vec<f64>>();
        let vars = vec![
            Variable {
                name: "F_n_N".into(),
                values: col(&|p| p.f_n),
                log: true,
            },
            Variable {
                name: "V_m_s".into(),
                values: col(&|p| p.v),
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
                name: "L_over_Lstar_inf".into(),
                values: lr,
                log: true,
            },
        ];
        let tiebreak = col(&|p| p.f_n);
        Ok(mismatch_table(
            &vars,
            self.observables(),
            residuals,
            &tiebreak,
        ))
    }
}

impl Problem for TriboProblem {
    fn kind(&self) -> &'static str {
        "tribology"
    }
    fn model_label(&self) -> String {
        "eq. (8) friction law (B = 287 nm fixed)".into()
    }
    fn n_points(&self) -> usize {
        self.points.len()
    }
    fn observables(&self) -> &'static [&'static str] {
        &["mu_p"]
    }
    fn base_specs(&self) -> Vec<ParamSpec> {
        let s = |name: String, lo: f64, hi: f64, scale: f64| ParamSpec {
            name,
            lo,
            hi,
            scale,
        };
        let mut v: Vec<ParamSpec> = self
            .sizes
            .iter()
            .map(|d| s(format!("log10_L_star_inf_d{}mm", d * 1e3), -16.0, -2.0, 1.0))
            .collect();
        v.push(s("delta_L".into(), 0.05, 6.0, 0.3));
        v.push(s("mu_dry".into(), 0.01, 2.0, 0.1));
        v.push(s("mu_lub_inf_over_mu_dry".into(), 0.0, 0.95, 0.1));
        v
    }
    fn base_starts(&self, idx: &[usize]) -> Vec<Vec<f64>> {
        let mu_max = idx
            .iter()
            .map(|k| self.points[*k].mu_p)
            .fold(0.0, f64::max)
            .clamp(0.02, 1.9);
        let mut out = Vec::new();
        for kl in 0..15 {
            for dl in [0.5, 1.0, 2.0] {
                let mut t = vec![-12.0 + 0.5 * kl as f64; self.sizes.len()];
                t.extend([dl, mu_max, 0.2]);
                out.push(t);
            }
        }
        out
    }
    fn candidates(&self) -> Vec<Candidate> {
        vec![
            Candidate {
                name: MECHS[0].into(),
                specs: vec![ParamSpec { name: "k_stribeck".into(), lo: 0.0, hi: 1.0, scale: 0.003 }],
                one_sided: true,
                reported: "k_stribeck".into(),
                unit: "(mu per sqrt(L/L*_inf))".into(),
                plausible: (0.0, 0.1),
                physics: "hydrodynamic (Stribeck) rise of friction at high lubrication number: mu_p + k sqrt(L/L*_inf)".into(),
                reveal: "thick coatings at high sliding speed and low load (L/L*_inf >~ 10)".into(),
                starts: vec![vec![0.0003], vec![0.003], vec![0.03]],
                to_reported: |x| x,
                not_applicable: None,
            },
            Candidate {
                name: MECHS[1].into(),
                specs: vec![ParamSpec { name: "n_load".into(), lo: -0.5, hi: 0.5, scale: 0.05 }],
                one_sided: false,
                reported: "n_load".into(),
                unit: "(d ln mu_p / d ln F_n)".into(),
                plausible: (-0.3, 0.3),
                physics: "friction depends on the load beyond L (e.g. Hertzian contact area): mu_p (1 + n ln(F_n/0.1 N))".into(),
                reveal: "uncoated grains over a decade or more of normal load".into(),
                starts: vec![vec![-0.05], vec![0.0], vec![0.05]],
                to_reported: |x| x,
                not_applicable: None,
            },
        ]
    }
    fn residuals(&self, theta: &[f64], mech: Option<usize>, idx: &[usize]) -> Result<Vec<f64>> {
        idx.iter()
            .map(|&k| {
                let (mu, _) = self.predict(theta, mech, k)?;
                Ok((self.points[k].mu_p - mu) / self.points[k].mu_p_err)
            })
            .collect()
    }
    fn folds(&self) -> Vec<(String, Vec<usize>)> {
        let mut levels: Vec<f64> = self.points.iter().map(|p| p.b).collect();
        levels.sort_by(|a, b| a.total_cmp(b));
        levels.dedup();
        let mut folds: Vec<(String, Vec<usize>)> = levels
            .iter()
            .map(|l| {
                (
                    format!("b_nm = {}", l * 1e9),
                    (0..self.points.len())
                        .filter(|k| self.points[*k].b == *l)
                        .collect(),
                )
            })
            .collect();
        if self.sizes.len() >= 3 {
            for d in &self.sizes {
                folds.push((
                    format!("d_mm = {}", d * 1e3),
                    (0..self.points.len())
                        .filter(|k| self.points[*k].d == *d)
                        .collect(),
                ));
            }
        }
        folds
    }
}

/// Runs the loop on four-ball data.
pub fn diagnose_tribology(
    points: Vec<TriboPoint>,
    profile: bool,
) -> Result<(TriboProblem, Diagnosis)> {
    let pb = TriboProblem::new(points);
    let d = crate::diagnose::run(&pb, &|t, m, r| pb.locate(t, m, r), profile)?;
    Ok((pb, d))
}

impl TriboProblem {
    /// Residual map and data-with-fits figures.
    pub fn figures(&self, d: &Diagnosis) -> Result<Vec<crate::report::Figure>> {
        use crate::report::{Figure, Panel, Series, Style};
        let all: Vec<usize> = (0..self.points.len()).collect();
        let r = self.residuals(&d.theta_before, None, &all)?;
        let x: Vec<f64> = self.points.iter().map(|p| p.v / p.f_n).collect();
        let panels_res = vec![
            Panel {
                title: "mu_p residual vs F_n".into(),
                x_label: "F_n (N)".into(),
                y_label: "(mu_p - model)/sigma".into(),
                log_x: true,
                series: vec![Series {
                    label: String::new(),
                    color: 0,
                    style: Style::Points,
                    xy: self
                        .points
                        .iter()
                        .zip(&r)
                        .map(|(p, r)| (p.f_n, *r))
                        .collect(),
                }],
            },
            Panel {
                title: "mu_p residual vs V/F_n".into(),
                x_label: "V/F_n (m/s/N)".into(),
                y_label: "(mu_p - model)/sigma".into(),
                log_x: true,
                series: vec![Series {
                    label: String::new(),
                    color: 1,
                    style: Style::Points,
                    xy: x.iter().zip(&r).map(|(a, b)| (*a, *b)).collect(),
                }],
            },
        ];
        let mut groups: Vec<(f64, f64)> = self.points.iter().map(|p| (p.d, p.b)).collect();
        groups.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        groups.dedup();
        let mut panels = Vec::new();
        for &(dd, bb) in &groups {
            let idx: Vec<usize> = (0..self.points.len())
                .filter(|k| self.points[*k].d == dd && self.points[*k].b == bb)
                .collect();
            let mut order = idx.clone();
            order.sort_by(|a, b| x[*a].total_cmp(&x[*b]));
            let mut series = vec![Series {
                label: "data".into(),
                color: 0,
                style: Style::Points,
                xy: idx.iter().map(|k| (x[*k], self.points[*k].mu_p)).collect(),
            }];
            for (theta, mech, style, color) in [
                (&d.theta_before, None, Style::Dashed, 3),
                (&d.theta_after, d.accepted_index, Style::Line, 2),
            ] {
                if style == Style::Line && mech.is_none() {
                    continue;
                }
                let xy = order
                    .iter()
                    .map(|k| self.predict(theta, mech, *k).map(|(m, _)| (x[*k], m)))
                    .collect::<Result<Vec<_>>>()?;
                series.push(Series {
                    label: String::new(),
                    color,
                    style,
                    xy,
                });
            }
            panels.push(Panel {
                title: format!("d = {} mm, b = {} nm", dd * 1e3, (bb * 1e9).round()),
                x_label: "V/F_n".into(),
                y_label: "mu_p".into(),
                log_x: true,
                series,
            });
        }
        Ok(vec![
            Figure { file: "residual_map.svg".into(), caption: "Error-normalised residuals of the base fit.".into(), columns: 2, panels: panels_res },
            Figure { file: "fit_mu_p.svg".into(), caption: "mu_p against V/F_n: data, eq. (8) fit (dashed) and improved fit (solid, if a mechanism was accepted).".into(), columns: 4, panels },
        ])
    }
}
