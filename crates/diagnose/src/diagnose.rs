//! The diagnosis loop, generic over a [`Problem`] (flow curves or four-ball data): calibrate the
//! base model, fit every candidate mechanism, rank by AICc and leave-one-level-out
//! cross-validation, accept at most one, and give its parameter with a 95 % interval.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::{DiagnoseError, Result};
use crate::lm::{self, FitResult, LmOptions, ParamSpec};
use crate::locate::MismatchRow;
use crate::stats::{chi2_sf, chibar2_pvalue};

/// Family-wise false-positive level of the acceptance test, split over the candidates
/// (Bonferroni): a null data set passes any one candidate's likelihood-ratio test with
/// probability ≤ `FAMILY_ALPHA / n_candidates`.
pub const FAMILY_ALPHA: f64 = 0.01;

/// One candidate mechanism as seen by the loop.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub name: String,
    /// Internal (fitted) parameter; its null value is 0.
    pub spec: ParamSpec,
    /// Whether the null value 0 lies on the boundary (one-sided: χ̄² mixture) or inside
    /// (two-sided: χ²₁).
    pub one_sided: bool,
    /// Name and unit of the reported parameter, and its plausible range.
    pub reported: String,
    pub unit: String,
    pub plausible: (f64, f64),
    pub physics: String,
    pub reveal: String,
    /// Starting values of the internal parameter for the multi-start fit.
    pub starts: Vec<f64>,
    /// Internal → reported transform.
    pub to_reported: fn(f64) -> f64,
    /// None when the mechanism can be fitted; otherwise why not.
    pub not_applicable: Option<String>,
}

/// A calibration problem: data, base model and mechanism library.
pub trait Problem: Sync {
    /// `"rheology"` or `"tribology"`.
    fn kind(&self) -> &'static str;
    fn model_label(&self) -> String;
    fn n_points(&self) -> usize;
    /// Residuals per point (2 for μ, φ; 1 for μ_p).
    fn observables(&self) -> &'static [&'static str];
    fn base_specs(&self) -> Vec<ParamSpec>;
    /// Starting points of the base fit (multi-start over the nonlinear parameters).
    fn base_starts(&self, idx: &[usize]) -> Vec<Vec<f64>>;
    fn candidates(&self) -> Vec<Candidate>;
    /// Error-normalised residuals of the points `idx` (observables in order per point); `mech`
    /// indexes [`Problem::candidates`], its parameter is `theta[base_len]`.
    fn residuals(&self, theta: &[f64], mech: Option<usize>, idx: &[usize]) -> Result<Vec<f64>>;
    /// Cross-validation folds: (label, held-out point indices).
    fn folds(&self) -> Vec<(String, Vec<usize>)>;
}

/// A fitted parameter.
#[derive(Clone, Debug, Serialize)]
pub struct ParamValue {
    pub value: f64,
    pub stderr: f64,
}

/// One candidate's scores.
#[derive(Clone, Debug, Serialize)]
pub struct CandidateScore {
    pub name: String,
    pub parameter: String,
    pub unit: String,
    /// Reported value and Wald 95 % interval (transformed from the internal parameter).
    pub value: f64,
    pub ci95: [f64; 2],
    pub chi2: f64,
    pub delta_chi2: f64,
    pub delta_aicc: f64,
    /// Held-out normalised RMSE minus the base model's (negative = better).
    pub delta_cv: f64,
    pub heldout_rmse: f64,
    pub p_value: f64,
    pub plausible: bool,
    pub accepted: bool,
    /// Why accepted or rejected, in words.
    pub verdict: String,
    #[serde(skip)]
    pub theta: Vec<f64>,
}

/// The result of the loop (the JSON report; schema in `docs/diagnose.md`).
#[derive(Clone, Debug, Serialize)]
pub struct Diagnosis {
    pub kind: String,
    pub model: String,
    pub n_points: usize,
    pub n_residuals: usize,
    /// `"none"` or the accepted mechanism.
    pub mechanism: String,
    /// The accepted mechanism's parameter: {name: {value, ci95, unit, stderr_internal}}; empty for none.
    pub parameters: BTreeMap<String, serde_json::Value>,
    /// Base-model parameters (before) and, if a mechanism was accepted, after.
    pub base_parameters: BTreeMap<String, ParamValue>,
    pub improved_parameters: BTreeMap<String, ParamValue>,
    pub mismatch: Vec<MismatchRow>,
    pub mismatch_after: Vec<MismatchRow>,
    pub chi2_before: f64,
    pub chi2_after: f64,
    pub dof_before: usize,
    pub dof_after: usize,
    pub chi2_dof_before: f64,
    pub chi2_dof_after: f64,
    /// Leave-one-level-out RMS of the held-out error-normalised residuals.
    pub heldout_rmse_before: f64,
    pub heldout_rmse_after: f64,
    pub candidates: Vec<CandidateScore>,
    pub not_applicable: Vec<BTreeMap<String, String>>,
    pub folds: Vec<String>,
    pub alpha_per_candidate: f64,
    /// Plain-language conclusion.
    pub statement: String,
    #[serde(skip)]
    pub theta_before: Vec<f64>,
    #[serde(skip)]
    pub theta_after: Vec<f64>,
    /// Index into `Problem::candidates` of the accepted mechanism.
    #[serde(skip)]
    pub accepted_index: Option<usize>,
}

/// AICc for χ² = −2 ln L + const, `k` parameters, `n` residuals.
pub fn aicc(chi2: f64, k: usize, n: usize) -> f64 {
    let (k, n) = (k as f64, n as f64);
    chi2 + 2.0 * k
        + if n - k - 1.0 > 0.0 {
            2.0 * k * (k + 1.0) / (n - k - 1.0)
        } else {
            f64::INFINITY
        }
}

fn opts(max_iter: usize) -> LmOptions {
    LmOptions {
        max_iter,
        ftol: 1e-10,
    }
}

/// Fits the base model on `idx` from several starts (or one warm start).
pub fn fit_base(pb: &dyn Problem, idx: &[usize], warm: Option<&[f64]>) -> Result<FitResult> {
    let specs = pb.base_specs();
    let f = |t: &[f64]| pb.residuals(t, None, idx);
    if let Some(w) = warm {
        return lm::fit("base", f, w, &specs, opts(100));
    }
    // Screen the starts by χ², refine the three best briefly, then converge the best.
    let mut scored: Vec<(f64, Vec<f64>)> = pb
        .base_starts(idx)
        .into_iter()
        .filter_map(|s| {
            let r = pb.residuals(&s, None, idx).ok()?;
            let c: f64 = r.iter().map(|v| v * v).sum();
            c.is_finite().then_some((c, s))
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best: Option<FitResult> = None;
    for (_, s) in scored.into_iter().take(4) {
        if let Ok(fr) = lm::fit("base", f, &s, &specs, opts(25)) {
            if best.as_ref().is_none_or(|b| fr.chi2 < b.chi2) {
                best = Some(fr);
            }
        }
    }
    let best = best.ok_or_else(|| DiagnoseError::Fit {
        model: "base".into(),
        reason: "no starting point gave finite residuals".into(),
    })?;
    lm::fit("base", f, &best.theta, &specs, opts(300))
}

/// Fits base + candidate `m` on `idx`, from the base optimum and several starts of the extra
/// parameter (or one warm start).
pub fn fit_mech(
    pb: &dyn Problem,
    m: usize,
    cand: &Candidate,
    base_theta: &[f64],
    idx: &[usize],
    warm: Option<&[f64]>,
) -> Result<FitResult> {
    let mut specs = pb.base_specs();
    specs.push(cand.spec.clone());
    let f = |t: &[f64]| pb.residuals(t, Some(m), idx);
    if let Some(w) = warm {
        return lm::fit(&cand.name, f, w, &specs, opts(100));
    }
    let mut best: Option<FitResult> = None;
    for &x0 in &cand.starts {
        let mut t0 = base_theta.to_vec();
        t0.push(x0);
        if let Ok(fr) = lm::fit(&cand.name, f, &t0, &specs, opts(150)) {
            if best.as_ref().is_none_or(|b| fr.chi2 < b.chi2) {
                best = Some(fr);
            }
        }
    }
    best.ok_or_else(|| DiagnoseError::Fit {
        model: cand.name.clone(),
        reason: "no start converged".into(),
    })
}

/// Held-out residuals over all folds for the base model (`mech` None) or a candidate.
fn cross_validate(
    pb: &dyn Problem,
    folds: &[(String, Vec<usize>)],
    mech: Option<(usize, &Candidate)>,
    full_theta: &[f64],
) -> Result<f64> {
    let n = pb.n_points();
    let mut ss = 0.0;
    let mut cnt = 0usize;
    for (_, held) in folds {
        let mut is_held = vec![false; n];
        for &k in held {
            is_held[k] = true;
        }
        let train: Vec<usize> = (0..n).filter(|k| !is_held[*k]).collect();
        let fr = match mech {
            None => fit_base(pb, &train, Some(full_theta))?,
            Some((m, c)) => fit_mech(
                pb,
                m,
                c,
                &full_theta[..full_theta.len() - 1],
                &train,
                Some(full_theta),
            )?,
        };
        let r = pb.residuals(&fr.theta, mech.map(|(m, _)| m), held)?;
        ss += r.iter().map(|v| v * v).sum::<f64>();
        cnt += r.len();
    }
    Ok(if cnt > 0 {
        (ss / cnt as f64).sqrt()
    } else {
        f64::NAN
    })
}

fn params_map(names: &[ParamSpec], fr: &FitResult) -> BTreeMap<String, ParamValue> {
    names
        .iter()
        .enumerate()
        .map(|(k, s)| {
            (
                s.name.clone(),
                ParamValue {
                    value: fr.theta[k],
                    stderr: fr.stderr(k),
                },
            )
        })
        .collect()
}

/// Reported value and 95 % interval from the internal estimate and its standard error.
fn reported_interval(c: &Candidate, x: f64, se: f64) -> (f64, [f64; 2]) {
    let lo = (x - 1.959_964 * se).max(c.spec.lo);
    let hi = (x + 1.959_964 * se).min(c.spec.hi);
    let (a, b) = ((c.to_reported)(lo), (c.to_reported)(hi));
    ((c.to_reported)(x), [a.min(b), a.max(b)])
}

/// Profile-likelihood 95 % interval of the internal parameter of candidate `m`: the set where
/// χ²(x) − χ²_min ≤ 3.84 with all base parameters refitted at each x.
pub fn profile_interval(
    pb: &dyn Problem,
    m: usize,
    c: &Candidate,
    fr: &FitResult,
) -> Result<[f64; 2]> {
    let p = fr.theta.len() - 1;
    let all: Vec<usize> = (0..pb.n_points()).collect();
    let specs = pb.base_specs();
    let chi_at = |x: f64, warm: &[f64]| -> Result<(f64, Vec<f64>)> {
        let f = |t: &[f64]| {
            let mut tt = t.to_vec();
            tt.push(x);
            pb.residuals(&tt, Some(m), &all)
        };
        let r = lm::fit(&c.name, f, warm, &specs, opts(60))?;
        Ok((r.chi2, r.theta))
    };
    let x_hat = fr.theta[p];
    let target = fr.chi2 + crate::stats::CHI2_1_95;
    let se = fr.stderr(p).max(1e-6 * c.spec.scale);
    let mut out = [c.spec.lo, c.spec.hi];
    for (side, dir) in [(0usize, -1.0f64), (1, 1.0)] {
        let bound = if dir < 0.0 { c.spec.lo } else { c.spec.hi };
        let mut inner = x_hat;
        let mut warm = fr.theta[..p].to_vec();
        let mut step = 2.0 * se;
        let mut outer = None;
        for _ in 0..8 {
            let x = (inner + dir * step).clamp(c.spec.lo, c.spec.hi);
            let (chi, th) = chi_at(x, &warm)?;
            if chi > target {
                outer = Some(x);
                break;
            }
            inner = x;
            warm = th;
            if x == bound {
                break;
            }
            step *= 2.0;
        }
        let Some(mut o) = outer else {
            out[side] = bound;
            continue;
        };
        for _ in 0..7 {
            let mid = 0.5 * (inner + o);
            let (chi, th) = chi_at(mid, &warm)?;
            if chi > target {
                o = mid;
            } else {
                inner = mid;
                warm = th;
            }
        }
        out[side] = 0.5 * (inner + o);
    }
    Ok(out)
}

/// Turns the residuals of a fit (θ, accepted candidate) into mismatch rows.
pub type Locator<'a> = &'a dyn Fn(&[f64], Option<usize>, &[f64]) -> Result<Vec<MismatchRow>>;

/// Runs the whole loop. `locate` turns residuals of a fit into mismatch rows.
pub fn run(pb: &dyn Problem, locate: Locator<'_>, profile: bool) -> Result<Diagnosis> {
    let n = pb.n_points();
    let all: Vec<usize> = (0..n).collect();
    let nres = n * pb.observables().len();
    let base_specs = pb.base_specs();
    let kb = base_specs.len();
    let base = fit_base(pb, &all, None)?;
    let folds = pb.folds();
    let cv_base = cross_validate(pb, &folds, None, &base.theta)?;
    let cands = pb.candidates();
    let usable: Vec<usize> = (0..cands.len())
        .filter(|k| cands[*k].not_applicable.is_none())
        .collect();
    let alpha = FAMILY_ALPHA / usable.len().max(1) as f64;
    let aicc_base = aicc(base.chi2, kb, nres);
    let mut scores = Vec::new();
    let mut fits = Vec::new();
    for &m in &usable {
        let c = &cands[m];
        let fr = fit_mech(pb, m, c, &base.theta, &all, None)?;
        let dchi = (base.chi2 - fr.chi2).max(0.0);
        let p_value = if c.one_sided {
            chibar2_pvalue(dchi)
        } else {
            chi2_sf(dchi, 1.0)
        };
        let cv = cross_validate(pb, &folds, Some((m, c)), &fr.theta)?;
        let x = fr.theta[kb];
        let (value, ci95) = reported_interval(c, x, fr.stderr(kb));
        let plausible = value >= c.plausible.0 && value <= c.plausible.1 && x < c.spec.hi * 0.999;
        scores.push(CandidateScore {
            name: c.name.clone(),
            parameter: c.reported.clone(),
            unit: c.unit.clone(),
            value,
            ci95,
            chi2: fr.chi2,
            delta_chi2: dchi,
            delta_aicc: aicc(fr.chi2, kb + 1, nres) - aicc_base,
            delta_cv: cv - cv_base,
            heldout_rmse: cv,
            p_value,
            plausible,
            accepted: false,
            verdict: String::new(),
            theta: fr.theta.clone(),
        });
        fits.push((m, fr));
    }
    // Acceptance: all three tests; among the passing ones the lowest AICc wins.
    let mut best: Option<usize> = None;
    for (k, s) in scores.iter_mut().enumerate() {
        let mut why = Vec::new();
        if s.p_value >= alpha {
            why.push(format!("LRT p = {:.3e} >= {:.3e}", s.p_value, alpha));
        }
        if s.delta_cv >= 0.0 {
            why.push(format!(
                "held-out error not improved (delta_cv = {:+.3})",
                s.delta_cv
            ));
        }
        if !s.plausible {
            why.push(format!(
                "{} = {:.4} outside the plausible range",
                s.parameter, s.value
            ));
        }
        if why.is_empty() {
            s.verdict = "passes all tests".into();
            if best.is_none_or(|b: usize| s.delta_aicc < fits_aicc(&fits, b, kb, nres, &base)) {
                best = Some(k);
            }
        } else {
            s.verdict = format!("rejected: {}", why.join("; "));
        }
    }
    let n_passing = scores
        .iter()
        .filter(|s| s.verdict == "passes all tests")
        .count();
    let mismatch = locate(&base.theta, None, &base.residuals)?;
    let not_applicable = cands
        .iter()
        .filter_map(|c| {
            c.not_applicable.as_ref().map(|why| {
                BTreeMap::from([
                    ("name".to_string(), c.name.clone()),
                    ("reason".to_string(), why.clone()),
                ])
            })
        })
        .collect();
    let dof_before = nres.saturating_sub(kb);
    let mut d = Diagnosis {
        kind: pb.kind().into(),
        model: pb.model_label(),
        n_points: n,
        n_residuals: nres,
        mechanism: "none".into(),
        parameters: BTreeMap::new(),
        base_parameters: params_map(&base_specs, &base),
        improved_parameters: BTreeMap::new(),
        mismatch: mismatch.clone(),
        mismatch_after: mismatch,
        chi2_before: base.chi2,
        chi2_after: base.chi2,
        dof_before,
        dof_after: dof_before,
        chi2_dof_before: base.chi2 / dof_before.max(1) as f64,
        chi2_dof_after: base.chi2 / dof_before.max(1) as f64,
        heldout_rmse_before: cv_base,
        heldout_rmse_after: cv_base,
        candidates: Vec::new(),
        not_applicable,
        folds: folds.iter().map(|f| f.0.clone()).collect(),
        alpha_per_candidate: alpha,
        statement: String::new(),
        theta_before: base.theta.clone(),
        theta_after: base.theta.clone(),
        accepted_index: None,
    };
    if let Some(k) = best {
        let (m, fr) = &fits[k];
        let c = &cands[*m];
        scores[k].accepted = true;
        let x = fr.theta[kb];
        let (value, wald) = reported_interval(c, x, fr.stderr(kb));
        let mut ci = wald;
        let mut method = "wald";
        if profile {
            let pi = profile_interval(pb, *m, c, fr)?;
            let (a, b) = ((c.to_reported)(pi[0]), (c.to_reported)(pi[1]));
            ci = [a.min(b), a.max(b)];
            method = "profile_likelihood";
        }
        scores[k].ci95 = ci;
        let mut specs = base_specs.clone();
        specs.push(c.spec.clone());
        d.mechanism = c.name.clone();
        d.parameters.insert(
            c.reported.clone(),
            serde_json::json!({
                "value": value,
                "ci95": ci,
                "ci95_wald": wald,
                "interval_method": method,
                "unit": c.unit,
                "internal_name": c.spec.name,
                "internal_value": x,
                "internal_stderr": fr.stderr(kb),
            }),
        );
        d.improved_parameters = params_map(&specs, fr);
        d.chi2_after = fr.chi2;
        d.dof_after = nres.saturating_sub(kb + 1);
        d.chi2_dof_after = fr.chi2 / d.dof_after.max(1) as f64;
        d.heldout_rmse_after = scores[k].heldout_rmse;
        d.mismatch_after = locate(&fr.theta, Some(*m), &fr.residuals)?;
        d.theta_after = fr.theta.clone();
        d.accepted_index = Some(*m);
        d.statement = format!(
            "{} accepted: {} = {:.4} {} (95% CI {:.4} to {:.4}); chi2/dof {:.3} -> {:.3}; held-out RMSE {:.3} -> {:.3}{}. Physics: {}.",
            c.name,
            c.reported,
            value,
            c.unit,
            ci[0],
            ci[1],
            d.chi2_dof_before,
            d.chi2_dof_after,
            d.heldout_rmse_before,
            d.heldout_rmse_after,
            if n_passing > 1 {
                format!(" ({} candidates passed; chosen by lowest AICc)", n_passing)
            } else {
                String::new()
            },
            c.physics
        );
    } else {
        let reveal: Vec<String> = usable
            .iter()
            .map(|&m| format!("{}: {}", cands[m].name, cands[m].reveal))
            .collect();
        let misfit = chi2_sf(d.chi2_before, d.dof_before as f64) < 0.01;
        let quality = if misfit {
            format!(
                "the base model misfits beyond the noise (chi2/dof {:.3}; see the mismatch table) but no mechanism of the library explains it",
                d.chi2_dof_before
            )
        } else {
            format!(
                "the base model is adequate within the noise (chi2/dof {:.3})",
                d.chi2_dof_before
            )
        };
        d.statement = format!(
            "none: no mechanism passes the likelihood-ratio test (alpha {:.3e} each), improves the held-out error and is physically plausible; {}. An effect outside the sampled range would show in: {}.",
            alpha,
            quality,
            reveal.join("; ")
        );
    }
    d.candidates = scores;
    Ok(d)
}

fn fits_aicc(
    fits: &[(usize, FitResult)],
    k: usize,
    kb: usize,
    nres: usize,
    base: &FitResult,
) -> f64 {
    aicc(fits[k].1.chi2, kb + 1, nres) - aicc(base.chi2, kb, nres)
}
