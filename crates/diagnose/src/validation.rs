//! The proof on concealed data: synthetic recordings with one hidden mechanism (from
//! [`crate::truth`]) diagnosed with the candidate library, tallied into a confusion matrix,
//! identification rate, false-positive rate on nulls and coverage of the true parameter.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::Result;
use crate::models::BaseKind;
use crate::truth::{
    synth_rheology, synth_tribology, Campaign, Hidden, TriboHidden, TriboMaterial, TruthMaterial,
};

/// One diagnosed synthetic data set.
#[derive(Clone, Debug, Serialize)]
pub struct Trial {
    pub truth: String,
    pub strength: f64,
    pub seed: u64,
    pub identified: String,
    /// True reported-parameter value and the 95 % interval (when the right mechanism was found).
    pub true_value: Option<f64>,
    pub ci95: Option<[f64; 2]>,
    pub covered: Option<bool>,
    pub chi2_dof_before: f64,
    pub chi2_dof_after: f64,
}

/// Rheology trial.
pub fn rheology_trial(name: &str, strength: f64, seed: u64, profile: bool) -> Result<Trial> {
    let hidden = Hidden::from_name(name, strength).ok_or_else(|| {
        crate::DiagnoseError::InvalidParameter {
            name: "mechanism".into(),
            value: name.into(),
            reason: "unknown".into(),
        }
    })?;
    let pts = synth_rheology(
        hidden,
        &TruthMaterial::default(),
        &Campaign::default(),
        seed,
    );
    let (_, d) = crate::rheo::diagnose_rheology(pts, BaseKind::MeanField, Some(0.9), profile)?;
    Ok(finish(name, strength, seed, hidden.reported_value(), &d))
}

/// Tribology trial.
pub fn tribology_trial(name: &str, strength: f64, seed: u64, profile: bool) -> Result<Trial> {
    let hidden = TriboHidden::from_name(name, strength).ok_or_else(|| {
        crate::DiagnoseError::InvalidParameter {
            name: "mechanism".into(),
            value: name.into(),
            reason: "unknown".into(),
        }
    })?;
    let pts = synth_tribology(hidden, &TriboMaterial::default(), seed);
    let (_, d) = crate::tribo::diagnose_tribology(pts, profile)?;
    Ok(finish(name, strength, seed, hidden.reported_value(), &d))
}

fn finish(
    name: &str,
    strength: f64,
    seed: u64,
    true_value: Option<f64>,
    d: &crate::diagnose::Diagnosis,
) -> Trial {
    let ci = d.candidates.iter().find(|c| c.accepted).map(|c| c.ci95);
    let covered = match (true_value, ci, d.mechanism == name) {
        (Some(v), Some(ci), true) => Some(v >= ci[0] && v <= ci[1]),
        _ => None,
    };
    Trial {
        truth: name.into(),
        strength,
        seed,
        identified: d.mechanism.clone(),
        true_value,
        ci95: if d.mechanism == name { ci } else { None },
        covered,
        chi2_dof_before: d.chi2_dof_before,
        chi2_dof_after: d.chi2_dof_after,
    }
}

/// Aggregate figures of a set of trials.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// `confusion[truth][identified]` = count.
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    pub n_mechanism_trials: usize,
    pub n_null_trials: usize,
    /// Fraction of hidden-mechanism trials identified correctly.
    pub identification_rate: f64,
    /// Fraction of null trials with any mechanism accepted.
    pub false_positive_rate: f64,
    /// Fraction of correctly identified trials whose 95 % interval covers the true value.
    pub coverage: f64,
    pub n_covered_trials: usize,
}

pub fn summarise(trials: &[Trial]) -> Summary {
    let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for t in trials {
        *confusion
            .entry(t.truth.clone())
            .or_default()
            .entry(t.identified.clone())
            .or_default() += 1;
    }
    let mech: Vec<&Trial> = trials.iter().filter(|t| t.truth != "none").collect();
    let nulls: Vec<&Trial> = trials.iter().filter(|t| t.truth == "none").collect();
    let correct = mech.iter().filter(|t| t.identified == t.truth).count();
    let fp = nulls.iter().filter(|t| t.identified != "none").count();
    let cov: Vec<bool> = trials.iter().filter_map(|t| t.covered).collect();
    let ratio = |a: usize, b: usize| {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    };
    Summary {
        confusion,
        n_mechanism_trials: mech.len(),
        n_null_trials: nulls.len(),
        identification_rate: ratio(correct, mech.len()),
        false_positive_rate: ratio(fp, nulls.len()),
        coverage: ratio(cov.iter().filter(|c| **c).count(), cov.len()),
        n_covered_trials: cov.len(),
    }
}

/// Markdown rendering of the confusion matrix and rates.
pub fn markdown(s: &Summary, columns: &[&str]) -> String {
    let mut out = String::new();
    out += "| truth \\ identified | ";
    out += &columns.join(" | ");
    out += " |\n|---|";
    out += &"---|".repeat(columns.len());
    out += "\n";
    for (truth, row) in &s.confusion {
        out += &format!("| {truth} |");
        for c in columns {
            out += &format!(" {} |", row.get(*c).copied().unwrap_or(0));
        }
        out += "\n";
    }
    out += &format!(
        "\nidentification rate {:.3} ({} trials), false-positive rate on nulls {:.3} ({} trials), coverage of the true parameter by the 95% interval {:.3} ({} trials)\n",
        s.identification_rate, s.n_mechanism_trials, s.false_positive_rate, s.n_null_trials, s.coverage, s.n_covered_trials
    );
    out
}
