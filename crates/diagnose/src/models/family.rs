//! The candidate family for flow curves: the base model (eqs. 2–3, 8–12, or Appendix A for
//! `meanfield_ext`, or an atlas's interpolated curves) with the free parameters of
//! [`Layout`], plus at most one mechanism of the library, evaluated at recorded conditions.

use sweep_physics::defaults::{ETA_PA_S, MODEL_MU_DRY, MODEL_MU_LUB_INF, RHO_GRAIN};
use sweep_physics::{
    mean_lubrication_ratio, mu_of_i, p_star, phi_of_i, Closure, ClosureParams, ContactDistribution,
    ExtendedMeanField, FrictionLaw, MeanField,
};

use super::layout::Layout;
use super::mechanism::{bulk_inertial_number, post_mechanism, Mechanism, RATE_I_REF};
use super::BaseKind;
use crate::error::{DiagnoseError, Result};
use crate::recordings::RheoPoint;
use crate::stats::gauss_hermite_normal;

/// Model output at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    pub mu: f64,
    pub phi: f64,
    pub mu_p: f64,
    /// P/P* (infinite for b = 0).
    pub p_over_pstar: f64,
}

/// The base model at one θ: friction law (with its ΔL), closure, B and, for `meanfield_ext`,
/// the averaged friction of Appendix A.
struct Decoded<'a> {
    law: FrictionLaw,
    closure: Closure,
    b_scale: f64,
    ext: Option<std::borrow::Cow<'a, ExtendedMeanField>>,
}

/// log10 K of the default closure's sigmoid (`Closure::paper_default`, K² = 0.019022): the start
/// of the calibrated shape.
pub const CLOSURE_LOG10_K_DEFAULT: f64 = -0.860_4;

/// Appendix A's averaged friction (eqs. S1–S3) for a friction law; the closure is not used.
fn extended(law: FrictionLaw) -> Result<ExtendedMeanField> {
    Ok(ExtendedMeanField::new(
        MeanField::new(law, Closure::paper_default()),
        ContactDistribution::default(),
    )?)
}

/// The candidate family for flow curves.
#[derive(Clone, Debug)]
pub struct RheoFamily {
    pub kind: BaseKind,
    pub layout: Layout,
    /// Appendix A's averaged friction when ΔL is fixed (`meanfield_ext` only).
    ext_fixed: Option<ExtendedMeanField>,
    /// Batch of every recorded point, and their count ([`super::batch`]).
    batch: Vec<usize>,
    n_batches: usize,
    /// The table of an atlas base ([`BaseKind::Atlas`]).
    pub atlas: Option<std::sync::Arc<crate::atlas_base::AtlasTable>>,
    /// A given closure (e.g. DEM-calibrated) instead of a calibrated one.
    pub fixed_closure: Option<Closure>,
    gh_z: Vec<f64>,
    gh_w: Vec<f64>,
}

impl RheoFamily {
    /// The mean-field family for recordings `pts`; `delta_l` fixes ΔL (from tribology), `None`
    /// fits it.
    pub fn new(kind: BaseKind, delta_l: Option<f64>, pts: &[RheoPoint]) -> Result<RheoFamily> {
        if kind == BaseKind::Atlas {
            return Err(DiagnoseError::InvalidParameter {
                name: "kind".into(),
                value: "atlas".into(),
                reason: "an atlas base is built with RheoFamily::with_atlas".into(),
            });
        }
        if let Some(dl) = delta_l {
            FrictionLaw::new(MODEL_MU_DRY, MODEL_MU_LUB_INF, dl)?;
        }
        // 24 nodes: exact for polynomials of degree 47 in z, ample for tanh over ±3σ.
        let (gh_z, gh_w) = gauss_hermite_normal(24);
        let ext_fixed = match (kind, delta_l) {
            (BaseKind::MeanFieldExt, Some(dl)) => Some(extended(FrictionLaw::new(
                MODEL_MU_DRY,
                MODEL_MU_LUB_INF,
                dl,
            )?)?),
            _ => None,
        };
        let (batch, n_batches) = super::batch::batches(pts);
        Ok(RheoFamily {
            kind,
            layout: Layout::for_points(pts, delta_l, true),
            ext_fixed,
            batch,
            n_batches,
            atlas: None,
            fixed_closure: None,
            gh_z,
            gh_w,
        })
    }

    /// A family whose base model is an atlas's interpolated flow curves: one 𝓛*∞ and B inside
    /// the atlas's calibration box, the table's ΔL.
    pub fn with_atlas(table: crate::atlas_base::AtlasTable) -> Result<RheoFamily> {
        let mut f = RheoFamily::new(BaseKind::MeanField, Some(table.delta_l), &[])?;
        f.kind = BaseKind::Atlas;
        f.layout.closure_free = false;
        f.atlas = Some(std::sync::Arc::new(table));
        Ok(f)
    }

    /// A mean-field family with a given closure: free 𝓛*∞ per size, B, and ΔL unless fixed.
    pub fn with_closure(
        kind: BaseKind,
        delta_l: Option<f64>,
        closure: Closure,
        pts: &[RheoPoint],
    ) -> Result<RheoFamily> {
        let mut f = RheoFamily::new(kind, delta_l, pts)?;
        f.layout.closure_free = false;
        f.fixed_closure = Some(closure);
        Ok(f)
    }

    /// Number of base parameters in θ (the mechanism's parameters follow them).
    pub fn n_base(&self) -> usize {
        self.layout.n_base()
    }

    /// The calibrated closure: the default's sigmoid form through the fitted end values.
    fn calibrated_closure(&self, theta: &[f64]) -> Result<Closure> {
        let c = &theta[self.layout.i_closure()..];
        // End j = 0 (μ_p = 0) or 1 (μ_dry), in the order of CLOSURE_NAMES.
        let end = |j: usize| ClosureParams {
            mu_c: c[j],
            mu_d: c[j] + c[2 + j],
            i0: c[4 + j].exp(),
            phi_c: c[6 + j],
            phi_m: c[6 + j] + c[8 + j],
        };
        Closure::sigmoid(end(0), end(1), MODEL_MU_DRY, 10f64.powf(c[10]))
            .map_err(DiagnoseError::from)
    }

    fn decode(&self, theta: &[f64]) -> Result<Decoded<'_>> {
        let law = FrictionLaw::new(MODEL_MU_DRY, MODEL_MU_LUB_INF, self.layout.delta_l(theta))?;
        let closure = match &self.fixed_closure {
            Some(c) => c.clone(),
            None => self.calibrated_closure(theta)?,
        };
        // The averaging plan depends on ΔL: built once when ΔL is fixed, for each θ when fitted.
        let ext = match (&self.ext_fixed, self.kind) {
            (Some(e), _) => Some(std::borrow::Cow::Borrowed(e)),
            (None, BaseKind::MeanFieldExt) => Some(std::borrow::Cow::Owned(extended(law)?)),
            _ => None,
        };
        Ok(Decoded {
            law,
            closure,
            b_scale: self.layout.b_scale(theta),
            ext,
        })
    }

    /// μ, φ of the atlas base at one recorded condition.
    fn predict_atlas(
        &self,
        table: &crate::atlas_base::AtlasTable,
        theta: &[f64],
        mech: Option<(Mechanism, &[f64])>,
        pt: &RheoPoint,
    ) -> Result<Prediction> {
        let i_eff = bulk_inertial_number(mech, pt);
        let (pp, b_tilde) = table.state(theta, pt)?;
        let (mu, phi) = table.eval(pp, b_tilde, i_eff);
        let (mu, phi) = post_mechanism(mech, pt, b_tilde, mu, phi);
        Ok(Prediction {
            mu,
            phi,
            mu_p: f64::NAN,
            p_over_pstar: if pt.b > 0.0 { pp } else { f64::INFINITY },
        })
    }

    /// Gauss–Hermite average of `f(z)` over a standard normal z.
    fn gh(&self, f: impl Fn(f64) -> Result<f64>) -> Result<f64> {
        let mut acc = 0.0;
        for (z, w) in self.gh_z.iter().zip(&self.gh_w) {
            acc += w * f(*z)?;
        }
        Ok(acc)
    }

    /// μ_p at one coated condition: the base's (mean 𝓛, or Appendix A's average) or averaged
    /// over a mechanism's spread of contacts or grains.
    fn mu_p(
        &self,
        dec: &Decoded,
        mech: Option<(Mechanism, &[f64])>,
        i_eff: f64,
        pp: f64,
        b_tilde: f64,
    ) -> Result<f64> {
        let l = mean_lubrication_ratio(i_eff, pp);
        if let Some(ext) = &dec.ext {
            return match mech {
                Some((Mechanism::CoatingHeterogeneity, x)) if x[0] > 0.0 => {
                    let sig = x[0].sqrt();
                    self.gh(|z| {
                        // Mean-preserving lognormal b; P* ∝ b², so P/P* ∝ 1/x² for a grain
                        // of coating x b.
                        let x = (sig * z - 0.5 * sig * sig).exp();
                        Ok(ext.mu_p_bar(i_eff, pp / (x * x), b_tilde * x)?.mu_p_bar)
                    })
                }
                _ => Ok(ext.mu_p_bar(i_eff, pp, b_tilde)?.mu_p_bar),
            };
        }
        match mech {
            Some((Mechanism::ContactDistribution, x)) if x[0] > 0.0 || x[1] != 0.0 => {
                // Typical contact 𝓛 = 𝓛̄ (I/I_ref)^{q−1}, spread lognormally about it.
                let ln_typ = l.ln() + x[1] * (i_eff / RATE_I_REF).ln();
                let sig = x[0].max(0.0).sqrt();
                self.gh(|z| Ok(dec.law.mu_p_ln(ln_typ + sig * z, b_tilde)))
            }
            Some((Mechanism::CoatingHeterogeneity, x)) if x[0] > 0.0 => {
                let sig = x[0].sqrt();
                let ln_l = l.ln();
                // Mean-preserving lognormal b: 𝓛 ∝ b (eq. 5) and b̃ ∝ b.
                self.gh(|z| {
                    let ln_x = sig * z - 0.5 * sig * sig;
                    Ok(dec.law.mu_p_ln(ln_l + ln_x, b_tilde * ln_x.exp()))
                })
            }
            _ => Ok(dec.law.mu_p(l, b_tilde)),
        }
    }

    fn predict(
        &self,
        dec: &Decoded,
        theta: &[f64],
        mech: Option<(Mechanism, &[f64])>,
        pt: &RheoPoint,
    ) -> Result<Prediction> {
        let i_eff = bulk_inertial_number(mech, pt);
        let b_tilde = pt.b / dec.b_scale;
        let (mu_p, p_over_pstar) = if pt.b <= 0.0 {
            // Uncoated: μ_lub(0) = μ_dry, so μ_p = μ_dry whatever 𝓛 (eq. 8).
            (dec.law.mu_dry, f64::INFINITY)
        } else {
            let l_star = self.layout.l_star_inf(theta, pt.d);
            let pp = pt.p / p_star(ETA_PA_S, pt.b, RHO_GRAIN, pt.d, l_star)?;
            (self.mu_p(dec, mech, i_eff, pp, b_tilde)?, pp)
        };
        let cp = dec.closure.at(mu_p);
        let (mu, phi) =
            post_mechanism(mech, pt, b_tilde, mu_of_i(i_eff, &cp), phi_of_i(i_eff, &cp));
        Ok(Prediction {
            mu,
            phi,
            mu_p,
            p_over_pstar,
        })
    }

    /// Predictions at the points `idx` of `pts` for θ (base, then the mechanism's parameters).
    fn predict_idx(
        &self,
        theta: &[f64],
        mech: Option<Mechanism>,
        pts: &[RheoPoint],
        idx: &mut dyn Iterator<Item = usize>,
    ) -> Result<Vec<Prediction>> {
        let nb = self.n_base();
        let m = mech.map(|m| (m, &theta[nb..]));
        if let Some(t) = &self.atlas {
            return idx
                .map(|k| self.predict_atlas(t, theta, m, &pts[k]))
                .collect();
        }
        let dec = self.decode(theta)?;
        idx.map(|k| self.predict(&dec, theta, m, &pts[k])).collect()
    }

    /// Error-normalised residuals (μ then φ per point) for the points `idx`.
    pub fn residuals(
        &self,
        theta: &[f64],
        mech: Option<Mechanism>,
        pts: &[RheoPoint],
        idx: &[usize],
    ) -> Result<Vec<f64>> {
        let pr = self.predict_idx(theta, mech, pts, &mut idx.iter().copied())?;
        let mut r = Vec::with_capacity(2 * idx.len());
        for (&k, q) in idx.iter().zip(&pr) {
            let pt = &pts[k];
            r.push((pt.mu - q.mu) / pt.mu_err);
            r.push((pt.phi - q.phi) / pt.phi_err);
        }
        if let Some(it) = self.layout.i_tau() {
            // Batch offsets: whitened residuals first (2 per point, what the structure tests
            // read), then the determinant terms.
            let tau = &theta[it..it + 2];
            let pseudo = super::batch::whiten(&mut r, idx, &self.batch, self.n_batches, tau);
            r.extend(pseudo);
        }
        Ok(r)
    }

    /// Predictions for all points.
    pub fn predict_all(
        &self,
        theta: &[f64],
        mech: Option<Mechanism>,
        pts: &[RheoPoint],
    ) -> Result<Vec<Prediction>> {
        self.predict_idx(theta, mech, pts, &mut (0..pts.len()))
    }
}
