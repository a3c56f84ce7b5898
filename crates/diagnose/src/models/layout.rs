//! The base model's free parameters and where they sit in θ.
//!
//! The paper's base (Sections 5–6) has, per grain size, a transition lubrication number 𝓛*∞
//! (Fig. 4c: it grows steeply as d shrinks, so one value cannot serve several sizes) and a
//! transition width ΔL (Fig. 4d: roughly constant in d, fitted once unless tribology gives it).
//! The bulk coating scale B of b̃ = b/B (eq. 4) is one value for the material. The closure
//! μ_p → (μ_c, μ_d, I0, φ_c, φ_m) is either calibrated (its end values) or given.
//!
//! θ layout: `[log10 𝓛*∞ per coated size | (a, k) of a power law in d] [log10 B/nm] [ΔL]
//! [closure] [τ_μ, τ_φ]`, where ΔL is present only when free, the closure block only when
//! calibrated, and the batch variances τ ([`super::batch`]) only with three batches or more.

use crate::lm::ParamSpec;
use crate::recordings::RheoPoint;

/// More coated grain sizes than this are described by a power law 𝓛*∞ = 10^a (d/1 mm)^k
/// instead of one free value each (the law Fig. 4c suggests; two parameters whatever the count).
pub const MAX_SIZE_LEVELS: usize = 4;

/// Names of the calibrated closure's parameters, in θ order (after the block of 𝓛*∞, B, ΔL):
/// the five constitutive parameters of eqs. (2)–(3) at μ_p = 0 and at μ_dry, and the scale K of
/// the sigmoid between them. The DEM literature (physics notes) and the paper's own fits give
/// no common I0 or μ_d − μ_c at both ends, and no one shape in μ_p, so none is imposed.
pub const CLOSURE_NAMES: [&str; 11] = [
    "mu_c_frictionless",
    "mu_c_dry",
    "mu_d_minus_mu_c_frictionless",
    "mu_d_minus_mu_c_dry",
    "ln_I0_frictionless",
    "ln_I0_dry",
    "phi_c_frictionless",
    "phi_c_dry",
    "phi_m_minus_phi_c_frictionless",
    "phi_m_minus_phi_c_dry",
    "log10_K_closure",
];

/// Batches needed before their variance τ is estimated.
pub const MIN_BATCHES: usize = 3;

/// How 𝓛*∞ depends on grain size.
#[derive(Clone, Debug, PartialEq)]
pub enum SizeModel {
    /// One log10 𝓛*∞ per coated grain size (m), sorted ascending.
    Levels(Vec<f64>),
    /// log10 𝓛*∞ = a + k log10(d / 1 mm).
    PowerLaw,
}

/// Which parameters are free, and their indices in θ.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub sizes: SizeModel,
    /// ΔL fixed at this value, or `None` when it is fitted.
    pub delta_l_fixed: Option<f64>,
    /// Whether the closure's end values and shape are calibrated (false: a given closure or an
    /// atlas supplies μ, φ).
    pub closure_free: bool,
    /// Whether batch-to-batch offsets are a random effect with fitted variances τ_μ, τ_φ.
    pub random_effects: bool,
}

impl Layout {
    /// The layout for recordings `pts`: one 𝓛*∞ per grain size that has coated grains (uncoated
    /// grains have μ_p = μ_dry whatever 𝓛, so they carry no information on it).
    pub fn for_points(pts: &[RheoPoint], delta_l_fixed: Option<f64>, closure_free: bool) -> Layout {
        let mut sizes: Vec<f64> = pts.iter().filter(|p| p.b > 0.0).map(|p| p.d).collect();
        sizes.sort_by(|a, b| a.total_cmp(b));
        sizes.dedup();
        let sizes = if sizes.len() > MAX_SIZE_LEVELS {
            SizeModel::PowerLaw
        } else {
            SizeModel::Levels(if sizes.is_empty() { vec![1e-3] } else { sizes })
        };
        Layout {
            sizes,
            delta_l_fixed,
            closure_free,
            random_effects: super::batch::batches(pts).1 >= MIN_BATCHES,
        }
    }

    /// Number of parameters describing 𝓛*∞.
    pub fn n_size(&self) -> usize {
        match &self.sizes {
            SizeModel::Levels(v) => v.len(),
            SizeModel::PowerLaw => 2,
        }
    }

    /// Index of log10 B/nm.
    pub fn i_b(&self) -> usize {
        self.n_size()
    }

    /// Index of ΔL when free.
    pub fn i_delta_l(&self) -> Option<usize> {
        self.delta_l_fixed.is_none().then(|| self.i_b() + 1)
    }

    /// Index of the first closure parameter.
    pub fn i_closure(&self) -> usize {
        self.i_b() + 1 + usize::from(self.delta_l_fixed.is_none())
    }

    /// Index of τ_μ (τ_φ follows) when batches are a random effect.
    pub fn i_tau(&self) -> Option<usize> {
        let c = if self.closure_free {
            CLOSURE_NAMES.len()
        } else {
            0
        };
        self.random_effects.then(|| self.i_closure() + c)
    }

    /// Number of base parameters.
    pub fn n_base(&self) -> usize {
        let c = if self.closure_free {
            CLOSURE_NAMES.len()
        } else {
            0
        };
        self.i_closure() + c + if self.random_effects { 2 } else { 0 }
    }

    /// 𝓛*∞ at grain size `d` (m).
    pub fn l_star_inf(&self, theta: &[f64], d: f64) -> f64 {
        match &self.sizes {
            SizeModel::Levels(v) => {
                // Uncoated-only sizes never ask (μ_p = μ_dry); a size outside the levels takes
                // the nearest level's value.
                let k = v
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (a.1 - d).abs().total_cmp(&(b.1 - d).abs()))
                    .map_or(0, |(k, _)| k);
                10f64.powf(theta[k])
            }
            SizeModel::PowerLaw => 10f64.powf(theta[0] + theta[1] * (d / 1e-3).log10()),
        }
    }

    /// B of eq. (4) (m).
    pub fn b_scale(&self, theta: &[f64]) -> f64 {
        10f64.powf(theta[self.i_b()]) * 1e-9
    }

    /// ΔL (fixed or fitted).
    pub fn delta_l(&self, theta: &[f64]) -> f64 {
        match self.delta_l_fixed {
            Some(v) => v,
            None => theta[self.i_b() + 1],
        }
    }

    /// Bounds and names of the base parameters.
    pub fn specs(&self) -> Vec<ParamSpec> {
        let s = |name: String, lo: f64, hi: f64, scale: f64| ParamSpec {
            name,
            lo,
            hi,
            scale,
        };
        let mut v = match &self.sizes {
            SizeModel::Levels(sz) if sz.len() == 1 => {
                vec![s("log10_L_star_inf".into(), -14.0, 0.0, 1.0)]
            }
            SizeModel::Levels(sz) => sz
                .iter()
                .map(|d| s(format!("log10_L_star_inf_d{}mm", d * 1e3), -14.0, 0.0, 1.0))
                .collect(),
            SizeModel::PowerLaw => vec![
                s("log10_L_star_inf_at_1mm".into(), -14.0, 0.0, 1.0),
                s("dlog10_L_star_inf_dlog10_d".into(), -8.0, 4.0, 1.0),
            ],
        };
        v.push(s("log10_B_nm".into(), 0.5, 4.0, 1.0));
        if self.delta_l_fixed.is_none() {
            v.push(s("delta_L".into(), 0.15, 4.0, 0.1));
        }
        if self.closure_free {
            let b = [
                (0.0, 0.6, 0.1),
                (0.05, 0.8, 0.1),
                (0.0, 1.5, 0.1),
                (0.0, 1.5, 0.1),
                (-6.0, 2.0, 1.0),
                (-6.0, 2.0, 1.0),
                (0.4, 0.75, 0.1),
                (0.4, 0.75, 0.1),
                (-0.6, 0.2, 0.1),
                (-0.6, 0.2, 0.1),
                (-2.5, 0.5, 0.1),
            ];
            for (name, (lo, hi, sc)) in CLOSURE_NAMES.iter().zip(b) {
                v.push(s((*name).into(), lo, hi, sc));
            }
        }
        if self.random_effects {
            v.push(s("tau_batch_mu".into(), 0.0, 6.0, 0.1));
            v.push(s("tau_batch_phi".into(), 0.0, 6.0, 0.1));
        }
        v
    }

    /// Copies (log10 𝓛*∞, log10 B) of a size-level fit into every size parameter: a start for
    /// the full layout from a one-𝓛*∞ guess.
    pub fn start(&self, log10_l: f64, log10_b: f64, delta_l: f64, closure: &[f64]) -> Vec<f64> {
        let mut t = match &self.sizes {
            SizeModel::Levels(v) => vec![log10_l; v.len()],
            SizeModel::PowerLaw => vec![log10_l, 0.0],
        };
        t.push(log10_b);
        if self.delta_l_fixed.is_none() {
            t.push(delta_l);
        }
        if self.closure_free {
            t.extend_from_slice(closure);
        }
        if self.random_effects {
            // Not 0: there the gradient in τ vanishes (a stationary point), see batch.rs.
            t.extend([0.5, 0.5]);
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(d_mm: f64, b_nm: f64) -> RheoPoint {
        RheoPoint {
            p: 1e3,
            i: 0.01,
            mu: 0.3,
            phi: 0.6,
            b: b_nm * 1e-9,
            d: d_mm * 1e-3,
            mu_err: 0.01,
            phi_err: 0.002,
            h: None,
            sample: None,
            row: 1,
        }
    }

    #[test]
    fn one_l_star_per_coated_size_and_the_indices_follow() {
        let pts = [pt(0.8, 0.0), pt(0.8, 50.0), pt(3.0, 50.0), pt(7.0, 0.0)];
        let l = Layout::for_points(&pts, None, true);
        assert_eq!(l.sizes, SizeModel::Levels(vec![0.8e-3, 3e-3]));
        assert_eq!((l.i_b(), l.i_delta_l(), l.i_closure()), (2, Some(3), 4));
        // Four batches (d, b): their variances follow the closure.
        assert_eq!(l.i_tau(), Some(15));
        assert_eq!(l.n_base(), 17);
        assert_eq!(l.specs().len(), l.n_base());
        let theta = l.start(-7.0, 1.8, 0.9, &[0.0; 11]);
        assert_eq!(theta.len(), l.n_base());
        let mut t = theta.clone();
        t[1] = -5.0;
        assert!((l.l_star_inf(&t, 3e-3) - 1e-5).abs() < 1e-18);
        assert!((l.l_star_inf(&t, 0.8e-3) - 1e-7).abs() < 1e-20);
        assert!((l.b_scale(&t) - 10f64.powf(1.8) * 1e-9).abs() < 1e-15);
        assert_eq!(l.delta_l(&t), 0.9);
        let fixed = Layout::for_points(&pts[..2], Some(0.7), false);
        assert_eq!(fixed.n_base(), 2);
        assert_eq!(fixed.delta_l(&[0.0, 2.0]), 0.7);
    }

    #[test]
    fn many_sizes_take_the_power_law() {
        let pts: Vec<RheoPoint> = [0.5, 0.8, 1.0, 2.0, 3.0].map(|d| pt(d, 50.0)).to_vec();
        let l = Layout::for_points(&pts, Some(0.9), false);
        assert_eq!(l.sizes, SizeModel::PowerLaw);
        // log10 𝓛*∞ = −7 − 2 log10(d/1 mm): 100× larger at 0.1 mm than at 1 mm.
        let t = [-7.0, -2.0, 1.8];
        let ratio = l.l_star_inf(&t, 0.1e-3) / l.l_star_inf(&t, 1e-3);
        assert!((ratio - 100.0).abs() < 1e-9, "{ratio}");
    }
}
