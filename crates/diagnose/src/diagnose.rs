//! The diagnosis loop, generic over a [`Problem`] (flow curves or four-ball data): calibrate the
//! base model, locate its mismatch, fit every candidate mechanism, test each (scaled
//! likelihood ratio, cross-validation with its error, plausibility, the goodness-of-fit gate of
//! [`crate::verdict`]), and answer with one mechanism and its 95 % interval, `none` (the base
//! is adequate) or `unexplained` (it is not, and no candidate explains why).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::{DiagnoseError, Result};
use crate::lm::{self, FitResult, LmOptions, ParamSpec};
use crate::locate::MismatchRow;
use crate::verdict::{
    cv_difference, gate, gof_pvalue, lrt_pvalue, overdispersion, FoldErrors, Gate, GateInput,
    CV_SE_MULTIPLE, GOF_ALPHA,
};

/// Family-wise false-positive level of the acceptance test, split over the candidates
/// (Bonferroni): a null data set passes any one candidate's likelihood-ratio test with
/// probability ≤ `FAMILY_ALPHA / n_candidates`.
pub const FAMILY_ALPHA: f64 = 0.01;

/// One candidate mechanism as seen by the loop.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub name: String,
    /// Internal (fitted) parameters: the strength first (null value 0), then shape parameters.
    pub specs: Vec<ParamSpec>,
    /// Whether the strength's null value 0 lies on the boundary (one-sided: χ̄² mixture) or
    /// inside (two-sided).
    pub one_sided: bool,
    /// Name and unit of the reported strength, and its plausible range.
    pub reported: String,
    pub unit: String,
    pub plausible: (f64, f64),
    pub physics: String,
    pub reveal: String,
    /// Starting values of the internal parameters for the multi-start fit.
    pub starts: Vec<Vec<f64>>,
    /// Internal → reported strength.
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
    /// indexes [`Problem::candidates`], its parameters follow the base's in `theta`.
    fn residuals(&self, theta: &[f64], mech: Option<usize>, idx: &[usize]) -> Result<Vec<f64>>;
    /// Cross-validation folds: (label, held-out point indices).
    fn folds(&self) -> Vec<(String, Vec<usize>)>;
    /// Degrees of freedom of the error estimate when the errors were estimated from the data's
    /// own scatter; `None` when they were given.
    fn error_dof(&self) -> Option<usize> {
        None
    }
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
    /// Reported strength and Wald 95 % interval (transformed from the internal parameter).
    pub value: f64,
    pub ci95: [f64; 2],
    /// The shape parameters (internal names) with their standard errors.
    pub shape: BTreeMap<String, ParamValue>,
    pub chi2: f64,
    pub delta_chi2: f64,
    /// Δχ² divided by the candidate's own overdispersion max(1, χ²/dof).
    pub delta_chi2_scaled: f64,
    pub delta_aicc: f64,
    /// Held-out normalised RMSE minus the base model's (negative = better).
    pub delta_cv: f64,
    /// Held-out mean-square difference (candidate − base) and its fold-to-fold standard error.
    pub delta_cv_mse: f64,
    pub delta_cv_se: f64,
    pub heldout_rmse: f64,
    pub p_value: f64,
    pub plausible: bool,
    /// The goodness-of-fit gate: excess χ² explained and structure left.
    pub gate: Gate,
    pub accepted: bool,
    /// Why accepted or rejected, in words.
    pub verdict: String,
    #[serde(skip)]
    pub theta: Vec<f64>,
}

/// Where the base model fails when no candidate explains it.
#[derive(Clone, Debug, Serialize)]
pub struct Unexplained {
    /// The flagged structure tests, with where the mismatch is largest.
    pub located: Vec<String>,
    /// The candidate that explains most of the excess χ², and how much.
    pub best_candidate: String,
    pub best_fraction_explained: f64,
    /// Why the best candidate was not accepted.
    pub best_verdict: String,
}

/// The result of the loop (the JSON report; schema in `docs/diagnose.md`).
#[derive(Clone, Debug, Serialize)]
pub struct Diagnosis {
    pub kind: String,
    pub model: String,
    pub n_points: usize,
    pub n_residuals: usize,
    /// The accepted mechanism, `"none"` (the base model is adequate) or `"unexplained"` (it is
    /// not, and no candidate explains the mismatch).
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
    /// p-value of the base model's goodness of fit (χ², or F when the errors were estimated).
    pub gof_p_value: f64,
    /// Whether the base model misfits (χ² or located structure) beyond the noise.
    pub base_inadequate: bool,
    pub unexplained: Option<Unexplained>,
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
        ftol: 1e-8,
    }
}

/// Fits the base model on `idx` from several starts (or one warm start).
pub fn fit_base(pb: &dyn Problem, idx: &[usize], warm: Option<&[f64]>) -> Result<FitResult> {
    let specs = pb.base_specs();
    let f = |t: &[f64]| pb.residuals(t, None, idx);
    if let Some(w) = warm {
        return lm::fit("base", f, w, &specs, opts(100));
    }
    // Screen the starts by χ², refine the four best briefly, then converge the best.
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
        reason: "no starting point converged (or gave finite residuals)".into(),
    })?;
    lm::fit("base", f, &best.theta, &specs, opts(300))
}

/// Fits base + candidate `m` on `idx`, from the base optimum and several starts of the
/// mechanism's parameters (or one warm start).
pub fn fit_mech(
    pb: &dyn Problem,
    m: usize,
    cand: &Candidate,
    base_theta: &[f64],
    idx: &[usize],
    warm: Option<&[f64]>,
) -> Result<FitResult> {
    let mut specs = pb.base_specs();
    specs.extend(cand.specs.iter().cloned());
    let f = |t: &[f64]| pb.residuals(t, Some(m), idx);
    if let Some(w) = warm {
        return lm::fit(&cand.name, f, w, &specs, opts(100));
    }
    let mut best: Option<FitResult> = None;
    for x0 in &cand.starts {
        let mut t0 = base_theta.to_vec();
        t0.extend_from_slice(x0);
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

/// Held-out squared errors per fold for the base model (`mech` None) or a candidate.
fn cross_validate(
    pb: &dyn Problem,
    folds: &[(String, Vec<usize>)],
    mech: Option<(usize, &Candidate)>,
    full_theta: &[f64],
) -> Result<FoldErrors> {
    let n = pb.n_points();
    let kb = pb.base_specs().len();
    let mut out = FoldErrors::default();
    for (_, held) in folds {
        let mut is_held = vec![false; n];
        for &k in held {
            is_held[k] = true;
        }
        let train: Vec<usize> = (0..n).filter(|k| !is_held[*k]).collect();
        let fr = match mech {
            None => fit_base(pb, &train, Some(full_theta))?,
            Some((m, c)) => fit_mech(pb, m, c, &full_theta[..kb], &train, Some(full_theta))?,
        };
        let r = pb.residuals(&fr.theta, mech.map(|(m, _)| m), held)?;
        // The data residuals only (a problem may append terms of its likelihood after them).
        let r = &r[..(held.len() * pb.observables().len()).min(r.len())];
        out.ss.push(r.iter().map(|v| v * v).sum::<f64>());
        out.n.push(r.len());
    }
    Ok(out)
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

/// χ² of the data residuals of a fit on all points: its first `nres` residuals. A problem may
/// append likelihood terms after them (the batch determinant of the flow curves), which count
/// in the fit's −2 ln L (`fr.chi2`) but not in the goodness of fit.
fn data_chi2(fr: &FitResult, nres: usize) -> f64 {
    fr.residuals[..nres.min(fr.residuals.len())]
        .iter()
        .map(|v| v * v)
        .sum()
}

/// Reported value and 95 % interval from the internal estimate and its standard error.
fn reported_interval(c: &Candidate, x: f64, se: f64) -> (f64, [f64; 2]) {
    let s = &c.specs[0];
    let lo = (x - 1.959_964 * se).max(s.lo);
    let hi = (x + 1.959_964 * se).min(s.hi);
    let (a, b) = ((c.to_reported)(lo), (c.to_reported)(hi));
    ((c.to_reported)(x), [a.min(b), a.max(b)])
}

/// Profile-likelihood 95 % interval of the strength of candidate `m`: the set where
/// χ²(x) − χ²_min ≤ 3.84 φ̂ (φ̂ the fit's overdispersion) with the base and shape parameters
/// refitted at each x.
pub fn profile_interval(
    pb: &dyn Problem,
    m: usize,
    c: &Candidate,
    fr: &FitResult,
) -> Result<[f64; 2]> {
    let all: Vec<usize> = (0..pb.n_points()).collect();
    let kb = pb.base_specs().len();
    let mut specs = pb.base_specs();
    specs.extend(c.specs[1..].iter().cloned());
    let s0 = &c.specs[0];
    // θ without the strength: base, then shape parameters.
    let drop = |t: &[f64]| [&t[..kb], &t[kb + 1..]].concat();
    let chi_at = |x: f64, warm: &[f64]| -> Result<(f64, Vec<f64>)> {
        let f = |t: &[f64]| {
            let mut tt = t[..kb].to_vec();
            tt.push(x);
            tt.extend_from_slice(&t[kb..]);
            pb.residuals(&tt, Some(m), &all)
        };
        let r = lm::fit(&c.name, f, warm, &specs, opts(60))?;
        Ok((r.chi2, r.theta))
    };
    let nres = pb.n_points() * pb.observables().len();
    let dof = nres.saturating_sub(fr.theta.len());
    let x_hat = fr.theta[kb];
    let target = fr.chi2 + crate::stats::CHI2_1_95 * overdispersion(data_chi2(fr, nres), dof);
    let se = fr.stderr(kb).max(1e-6 * s0.scale);
    let mut out = [s0.lo, s0.hi];
    for (side, dir) in [(0usize, -1.0f64), (1, 1.0)] {
        let bound = if dir < 0.0 { s0.lo } else { s0.hi };
        let mut inner = x_hat;
        let mut warm = drop(&fr.theta);
        let mut step = 2.0 * se;
        let mut outer = None;
        for _ in 0..8 {
            let x = (inner + dir * step).clamp(s0.lo, s0.hi);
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

/// The base fit and what the candidates are judged against.
struct Baseline {
    fit: FitResult,
    /// χ² of the data residuals (the fit's −2 ln L may hold more terms).
    chi2: f64,
    kb: usize,
    nres: usize,
    dof: usize,
    cv: FoldErrors,
    mismatch: Vec<MismatchRow>,
    inadequate: bool,
    gof_p: f64,
}

/// Fits candidate `m` and scores it against the baseline.
fn score(
    pb: &dyn Problem,
    locate: Locator<'_>,
    folds: &[(String, Vec<usize>)],
    base: &Baseline,
    m: usize,
    c: &Candidate,
) -> Result<(CandidateScore, FitResult)> {
    let kb = base.kb;
    let k = c.specs.len();
    let fr = fit_mech(
        pb,
        m,
        c,
        &base.fit.theta,
        &(0..pb.n_points()).collect::<Vec<_>>(),
        None,
    )?;
    let dchi = (base.fit.chi2 - fr.chi2).max(0.0);
    let dof = base.nres.saturating_sub(kb + k);
    let chi2_data = data_chi2(&fr, base.nres);
    let scaled = dchi / overdispersion(chi2_data, dof);
    let cv = cross_validate(pb, folds, Some((m, c)), &fr.theta)?;
    let (d_mse, d_se) = cv_difference(&cv, &base.cv);
    let x = fr.theta[kb];
    let (value, ci95) = reported_interval(c, x, fr.stderr(kb));
    let plausible = value >= c.plausible.0 && value <= c.plausible.1 && x < c.specs[0].hi * 0.999;
    let after = locate(&fr.theta, Some(m), &fr.residuals)?;
    // The share of the base's excess χ² removed: the drop of −2 ln L over the excess.
    let g = gate(&GateInput {
        base_inadequate: base.inadequate,
        chi2_base: base.chi2,
        dof_base: base.dof,
        chi2_cand: base.chi2 - dchi,
        gof_cand: gof_pvalue(chi2_data, dof, pb.error_dof()),
        before: &base.mismatch,
        after: &after,
    });
    let shape = c.specs[1..]
        .iter()
        .enumerate()
        .map(|(j, s)| {
            let v = ParamValue {
                value: fr.theta[kb + 1 + j],
                stderr: fr.stderr(kb + 1 + j),
            };
            (s.name.clone(), v)
        })
        .collect();
    let s = CandidateScore {
        name: c.name.clone(),
        parameter: c.reported.clone(),
        unit: c.unit.clone(),
        value,
        ci95,
        shape,
        chi2: chi2_data,
        delta_chi2: dchi,
        delta_chi2_scaled: scaled,
        delta_aicc: aicc(fr.chi2, kb + k, base.nres) - aicc(base.fit.chi2, kb, base.nres),
        delta_cv: cv.rmse() - base.cv.rmse(),
        delta_cv_mse: d_mse,
        delta_cv_se: d_se,
        heldout_rmse: cv.rmse(),
        p_value: lrt_pvalue(scaled, k, c.one_sided),
        plausible,
        gate: g,
        accepted: false,
        verdict: String::new(),
        theta: fr.theta.clone(),
    };
    Ok((s, fr))
}

/// Why a candidate fails, in words (empty: it passes every test).
fn rejections(s: &CandidateScore, alpha: f64) -> Vec<String> {
    let mut why = Vec::new();
    if s.p_value >= alpha {
        why.push(format!("scaled LRT p = {:.3e} >= {:.3e}", s.p_value, alpha));
    }
    // Worse beyond its scatter, or not measured (NaN), refuses.
    let predicts = s.delta_cv_mse <= CV_SE_MULTIPLE * s.delta_cv_se;
    if !predicts {
        why.push(format!(
            "held-out error worse beyond its scatter (delta_mse = {:+.3} +- {:.3})",
            s.delta_cv_mse, s.delta_cv_se
        ));
    }
    if !s.plausible {
        why.push(format!(
            "{} = {:.4} outside the plausible range",
            s.parameter, s.value
        ));
    }
    if !s.gate.passed {
        let mut g = format!(
            "explains {:.0}% of the excess chi2",
            100.0 * s.gate.explained
        );
        if !s.gate.structure_left.is_empty() {
            g += &format!(
                " and leaves the located mismatch ({})",
                s.gate.structure_left.join(", ")
            );
        }
        why.push(g);
    }
    why
}

/// Fits the base model, cross-validates it and locates its mismatch.
fn baseline(
    pb: &dyn Problem,
    locate: Locator<'_>,
    folds: &[(String, Vec<usize>)],
) -> Result<Baseline> {
    let n = pb.n_points();
    let all: Vec<usize> = (0..n).collect();
    let nres = n * pb.observables().len();
    let kb = pb.base_specs().len();
    let fit = fit_base(pb, &all, None)?;
    let cv = cross_validate(pb, folds, None, &fit.theta)?;
    let mismatch = locate(&fit.theta, None, &fit.residuals)?;
    let dof = nres.saturating_sub(kb);
    let chi2 = data_chi2(&fit, nres);
    let gof_p = gof_pvalue(chi2, dof, pb.error_dof());
    let inadequate = gof_p < GOF_ALPHA || mismatch.iter().any(|r| r.significant);
    Ok(Baseline {
        fit,
        chi2,
        kb,
        nres,
        dof,
        cv,
        mismatch,
        inadequate,
        gof_p,
    })
}

/// Runs the whole loop. `locate` turns residuals of a fit into mismatch rows.
pub fn run(pb: &dyn Problem, locate: Locator<'_>, profile: bool) -> Result<Diagnosis> {
    let folds = pb.folds();
    let base = baseline(pb, locate, &folds)?;
    let cands = pb.candidates();
    let usable: Vec<usize> = (0..cands.len())
        .filter(|k| cands[*k].not_applicable.is_none())
        .collect();
    let alpha = FAMILY_ALPHA / usable.len().max(1) as f64;
    let mut scores = Vec::new();
    let mut fits = Vec::new();
    for &m in &usable {
        let (s, fr) = score(pb, locate, &folds, &base, m, &cands[m])?;
        scores.push(s);
        fits.push((m, fr));
    }
    // Acceptance: every test; among the passing ones the lowest AICc wins.
    let mut best: Option<usize> = None;
    for (k, s) in scores.iter_mut().enumerate() {
        let why = rejections(s, alpha);
        if why.is_empty() {
            s.verdict = "passes all tests".into();
            if best.is_none_or(|b| s.delta_aicc < fits_aicc(&fits, b, &base)) {
                best = Some(k);
            }
        } else {
            s.verdict = format!("rejected: {}", why.join("; "));
        }
    }
    let mut d = empty_diagnosis(pb, &base, &cands, &folds, alpha);
    match best {
        Some(k) => accept(pb, locate, &mut d, &mut scores, &fits, &cands, k, profile)?,
        None => conclude_without(&mut d, &base, &scores, &cands, &usable),
    }
    d.candidates = scores;
    Ok(d)
}

fn fits_aicc(fits: &[(usize, FitResult)], k: usize, base: &Baseline) -> f64 {
    let kk = fits[k].1.theta.len();
    aicc(fits[k].1.chi2, kk, base.nres) - aicc(base.fit.chi2, base.kb, base.nres)
}

/// The diagnosis before any decision: the base model's figures.
fn empty_diagnosis(
    pb: &dyn Problem,
    base: &Baseline,
    cands: &[Candidate],
    folds: &[(String, Vec<usize>)],
    alpha: f64,
) -> Diagnosis {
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
    let chi2_dof = base.chi2 / base.dof.max(1) as f64;
    Diagnosis {
        kind: pb.kind().into(),
        model: pb.model_label(),
        n_points: pb.n_points(),
        n_residuals: base.nres,
        mechanism: "none".into(),
        parameters: BTreeMap::new(),
        base_parameters: params_map(&pb.base_specs(), &base.fit),
        improved_parameters: BTreeMap::new(),
        mismatch: base.mismatch.clone(),
        mismatch_after: base.mismatch.clone(),
        chi2_before: base.chi2,
        chi2_after: base.chi2,
        dof_before: base.dof,
        dof_after: base.dof,
        chi2_dof_before: chi2_dof,
        chi2_dof_after: chi2_dof,
        gof_p_value: base.gof_p,
        base_inadequate: base.inadequate,
        unexplained: None,
        heldout_rmse_before: base.cv.rmse(),
        heldout_rmse_after: base.cv.rmse(),
        candidates: Vec::new(),
        not_applicable,
        folds: folds.iter().map(|f| f.0.clone()).collect(),
        alpha_per_candidate: alpha,
        statement: String::new(),
        theta_before: base.fit.theta.clone(),
        theta_after: base.fit.theta.clone(),
        accepted_index: None,
    }
}

/// Records the accepted candidate `k` (interval, improved fit, mismatch after, statement).
#[allow(clippy::too_many_arguments)]
fn accept(
    pb: &dyn Problem,
    locate: Locator<'_>,
    d: &mut Diagnosis,
    scores: &mut [CandidateScore],
    fits: &[(usize, FitResult)],
    cands: &[Candidate],
    k: usize,
    profile: bool,
) -> Result<()> {
    let n_passing = scores
        .iter()
        .filter(|s| s.verdict == "passes all tests")
        .count();
    let (m, fr) = &fits[k];
    let c = &cands[*m];
    let kb = d.theta_before.len();
    scores[k].accepted = true;
    let x = fr.theta[kb];
    let (value, wald) = reported_interval(c, x, fr.stderr(kb));
    let (ci, method) = if profile {
        let pi = profile_interval(pb, *m, c, fr)?;
        let (a, b) = ((c.to_reported)(pi[0]), (c.to_reported)(pi[1]));
        ([a.min(b), a.max(b)], "profile_likelihood")
    } else {
        (wald, "wald")
    };
    scores[k].ci95 = ci;
    let mut specs = pb.base_specs();
    specs.extend(c.specs.iter().cloned());
    d.mechanism = c.name.clone();
    d.parameters.insert(
        c.reported.clone(),
        serde_json::json!({
            "value": value,
            "ci95": ci,
            "ci95_wald": wald,
            "interval_method": method,
            "unit": c.unit,
            "internal_name": c.specs[0].name,
            "internal_value": x,
            "internal_stderr": fr.stderr(kb),
        }),
    );
    d.improved_parameters = params_map(&specs, fr);
    d.chi2_after = data_chi2(fr, d.n_residuals);
    d.dof_after = d.n_residuals.saturating_sub(fr.theta.len());
    d.chi2_dof_after = fr.chi2 / d.dof_after.max(1) as f64;
    d.heldout_rmse_after = scores[k].heldout_rmse;
    d.mismatch_after = locate(&fr.theta, Some(*m), &fr.residuals)?;
    d.theta_after = fr.theta.clone();
    d.accepted_index = Some(*m);
    d.statement = format!(
        "{} accepted: {} = {:.4} {} (95% CI {:.4} to {:.4}); chi2/dof {:.3} -> {:.3}; held-out RMSE {:.3} -> {:.3}{}. Physics: {}.",
        c.name, c.reported, value, c.unit, ci[0], ci[1], d.chi2_dof_before, d.chi2_dof_after,
        d.heldout_rmse_before, d.heldout_rmse_after,
        if n_passing > 1 {
            format!(" ({n_passing} candidates passed; chosen by lowest AICc)")
        } else {
            String::new()
        },
        c.physics
    );
    Ok(())
}

/// No candidate passed: `unexplained` when the base misfits, `none` when it is adequate.
fn conclude_without(
    d: &mut Diagnosis,
    base: &Baseline,
    scores: &[CandidateScore],
    cands: &[Candidate],
    usable: &[usize],
) {
    let reveal: Vec<String> = usable
        .iter()
        .map(|&m| format!("{}: {}", cands[m].name, cands[m].reveal))
        .collect();
    if !base.inadequate {
        d.statement = format!(
            "none: the base model is adequate within the noise (chi2/dof {:.3}, goodness-of-fit p = {:.3}, no located structure) and no mechanism passes the tests. An effect outside the sampled range would show in: {}.",
            d.chi2_dof_before, base.gof_p, reveal.join("; ")
        );
        return;
    }
    let located: Vec<String> = base
        .mismatch
        .iter()
        .filter(|r| r.significant)
        .map(|r| {
            format!(
                "{} {} along {}: {}",
                r.observable, r.test, r.variable, r.where_
            )
        })
        .collect();
    let best = scores
        .iter()
        .filter(|s| s.gate.explained.is_finite())
        .max_by(|a, b| a.gate.explained.total_cmp(&b.gate.explained));
    let (name, frac, verdict) = best.map_or(("none".into(), 0.0, String::new()), |s| {
        (s.name.clone(), s.gate.explained, s.verdict.clone())
    });
    d.mechanism = "unexplained".into();
    d.statement = format!(
        "unexplained: the base model misfits beyond the noise (chi2/dof {:.3}, goodness-of-fit p = {:.2e}){} and no mechanism of the library explains it; the best candidate, {}, explains {:.0}% of the excess chi2 ({}).",
        d.chi2_dof_before,
        base.gof_p,
        if located.is_empty() {
            String::new()
        } else {
            format!("; located: {}", located.join("; "))
        },
        name,
        100.0 * frac,
        verdict
    );
    d.unexplained = Some(Unexplained {
        located,
        best_candidate: name,
        best_fraction_explained: frac,
        best_verdict: verdict,
    });
}
