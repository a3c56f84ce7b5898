//! The out-of-family generator (crate::outfamily): deterministic in the seed, the documented
//! campaign sizes, nulls equal to every mechanism at strength 0, the size law of 𝓛*∞, the
//! quadratures of eq. (S2), the Student-t and the thickness spreads, wall slip, and mechanisms
//! whose effect is detectable but not absurd. No diagnosis is run here.

use sweep_diagnose::outfamily::{
    campaign, campaign_at, noise_free, s2_mass, s2_tail_bound, student_t_mass, BaseMaterial,
    Campaign, Design, OofMechanism, SlipLaw, ThicknessSpread, WallSlip, EFFECT_WINDOW, MAX_DRAWS,
};
use sweep_diagnose::rng::Rng;

fn same_points(a: &Campaign, b: &Campaign) -> bool {
    a.points.len() == b.points.len()
        && a.points.iter().zip(&b.points).all(|(p, q)| {
            p.mu.to_bits() == q.mu.to_bits()
                && p.phi.to_bits() == q.phi.to_bits()
                && p.i.to_bits() == q.i.to_bits()
                && p.sample == q.sample
                && p.h == q.h
        })
}

#[test]
fn deterministic_in_the_seed() {
    for design in Design::presets() {
        for mech in OofMechanism::ALL {
            let a = campaign(mech, &design, 11);
            let b = campaign(mech, &design, 11);
            let c = campaign(mech, &design, 12);
            assert!(same_points(&a, &b), "{} {}", design.name, mech.name());
            assert_eq!(a.truth, b.truth);
            assert!(!same_points(&a, &c), "{} {}", design.name, mech.name());
        }
    }
}

#[test]
fn names_match_the_diagnosis_library() {
    let names: Vec<&str> = OofMechanism::ALL.iter().map(|m| m.name()).collect();
    assert_eq!(
        names,
        [
            "none",
            "contact_distribution",
            "cohesion",
            "coating_heterogeneity",
            "wall_slip",
            "particle_stiffness"
        ]
    );
    for m in OofMechanism::ALL {
        assert_eq!(OofMechanism::from_name(m.name()), Some(m));
    }
}

#[test]
fn design_sizes() {
    for seed in 0..5 {
        let small = campaign(OofMechanism::None, &Design::small(), seed);
        assert_eq!(small.points.len(), 2 * 3 * 3 * 8);
        let paper = campaign(OofMechanism::None, &Design::paper_like(), seed);
        let n = paper.points.len();
        assert!(
            (2 * 4 * 4 * 9..=2 * 4 * 4 * 11).contains(&n),
            "paper_like {n}"
        );
        let lab = campaign(OofMechanism::None, &Design::lab_like(), seed);
        let n = lab.points.len();
        assert!(
            (3 * 4 * 4 * 9..=3 * 4 * 4 * 11).contains(&n),
            "lab_like {n}"
        );
        assert!(!lab.with_errors);
        assert!(lab.points.iter().all(|p| p.mu_err.is_nan()));
        assert_eq!(paper.with_errors, seed.is_multiple_of(2));
        for c in [&small, &paper, &lab] {
            for (k, p) in c.points.iter().enumerate() {
                assert_eq!(p.row, k + 1);
                assert!(p.h.is_some() && p.sample.is_some());
            }
            // Uncoated plus n_coated coatings per size, h/d in rotation over {6, 10, 16}.
            let mut hd: Vec<i64> = c
                .points
                .iter()
                .map(|p| (p.h.unwrap() / p.d).round() as i64)
                .collect();
            hd.sort();
            hd.dedup();
            assert_eq!(hd, [6, 10, 16]);
        }
    }
}

#[test]
fn nulls_are_every_mechanism_at_strength_zero() {
    for design in [Design::small(), Design::lab_like()] {
        for seed in [3, 4] {
            let null = campaign(OofMechanism::None, &design, seed);
            for mech in OofMechanism::ALL {
                let zero = campaign_at(mech, &design, seed, 0.0);
                for (p, q) in null.points.iter().zip(&zero.points) {
                    assert!((p.mu - q.mu).abs() < 1e-12, "{} mu", mech.name());
                    assert!((p.phi - q.phi).abs() < 1e-12, "{} phi", mech.name());
                }
                // ... and a small strength is a small effect (continuity at 0).
                let weak = campaign_at(mech, &design, seed, 1e-3);
                assert!(weak
                    .points
                    .iter()
                    .all(|p| p.mu.is_finite() && p.phi.is_finite()));
                let dev = null
                    .points
                    .iter()
                    .zip(&weak.points)
                    .map(|(p, q)| (p.mu - q.mu).abs().max((p.phi - q.phi).abs()))
                    .fold(0.0, f64::max);
                assert!(dev < 2e-3, "{} at 1e-3: {dev}", mech.name());
            }
        }
    }
}

#[test]
fn l_star_inf_grows_as_grains_shrink() {
    let mut rng = Rng::new(5);
    for _ in 0..50 {
        let m = BaseMaterial::draw(&mut rng);
        assert!((1.5..=3.0).contains(&m.k));
        assert!((5e-8..=1e-6).contains(&m.l0));
        assert!(m.l_star_inf(0.5e-3) > m.l_star_inf(0.8e-3));
        assert!(m.l_star_inf(0.8e-3) > m.l_star_inf(3e-3));
        // At least ×(3/0.8)^1.5 ≈ 7 between 0.8 and 3 mm.
        assert!(m.l_star_inf(0.8e-3) / m.l_star_inf(3e-3) > 7.0);
        // ΔL drifts by at most 10 % per e-fold of d.
        let r = m.delta_l(3e-3) / m.delta_l(1e-3);
        assert!((r - 1.0).abs() <= 0.1 * 3f64.ln() + 1e-12, "{r}");
    }
}

#[test]
fn friction_law_limits() {
    let m = BaseMaterial::draw(&mut Rng::new(9));
    let (b, d) = (100e-9, 1e-3);
    // Low 𝓛: dry; high 𝓛: the plateau of eq. (4); uncoated: dry whatever 𝓛.
    assert!((m.mu_p_ln(-60.0, b, d) - 0.5).abs() < 1e-9);
    assert!((m.mu_p_ln(20.0, b, d) - m.mu_lub(b)).abs() < 1e-9);
    assert_eq!(m.mu_p_ln(0.0, 0.0, d), 0.5);
    // eq. (7): μ_p at 𝓛 = 𝓛*(b̃) is the midpoint of dry and plateau.
    let lub = m.mu_lub(b);
    let arg: f64 = (0.05 - lub) / 0.45;
    let ln_star = m.l_star_inf(d).ln() + m.delta_l(d) * arg.atanh();
    assert!((m.mu_p_ln(ln_star, b, d) - 0.5 * (0.5 + lub)).abs() < 1e-12);
}

#[test]
fn s2_quadrature_normalisation() {
    use std::f64::consts::PI;
    for beta in [2.3, 2.65, 3.2] {
        let exact = (PI / beta) / (2.0 * PI / beta).sin();
        let q = s2_mass(beta);
        assert!(
            (q - exact).abs() / exact < 5e-5,
            "beta {beta}: {q} vs {exact}"
        );
        assert!(s2_tail_bound(beta) < 1e-4, "beta {beta}");
    }
    assert!((s2_mass(2.65) - 1.70).abs() < 0.005);
    for nu in [3, 4, 5] {
        let m = student_t_mass(nu);
        assert!((m - 1.0).abs() < 1e-6, "nu {nu}: {m}");
    }
}

#[test]
fn thickness_spreads_keep_the_mean() {
    for s in [
        ThicknessSpread::Gamma { cv: 0.6 },
        ThicknessSpread::Gamma { cv: 1.2 },
        ThicknessSpread::Bimodal {
            f_thin: 0.2,
            r_thin: 0.0,
        },
        ThicknessSpread::Bimodal {
            f_thin: 0.5,
            r_thin: 0.1,
        },
    ] {
        for strength in [1.0, 0.5, 1e-3] {
            let nodes = s.nodes(strength);
            let w: f64 = nodes.iter().map(|(_, w)| w).sum();
            let mean: f64 = nodes.iter().map(|(x, w)| x * w).sum();
            let var: f64 = nodes.iter().map(|(x, w)| w * (x - mean).powi(2)).sum();
            assert!((w - 1.0).abs() < 1e-12, "{s:?}");
            assert!((mean - 1.0).abs() < 1e-6, "{s:?} mean {mean}");
            if strength == 1.0 {
                assert!(
                    (var.sqrt() - s.cv()).abs() < 1e-3,
                    "{s:?} cv {}",
                    var.sqrt()
                );
            }
        }
    }
}

#[test]
fn wall_slip_lowers_the_bulk_i_more_in_thin_layers() {
    for law in [
        SlipLaw::Power { n: 0.4 },
        SlipLaw::Threshold { i_th: 0.02, m: 2.0 },
    ] {
        let w = WallSlip { s_w: 0.5, law };
        for i_nom in [0.005, 0.05, 0.3] {
            let thin = w.bulk_inertial_number(i_nom, 6.0, 1.0);
            let mid = w.bulk_inertial_number(i_nom, 10.0, 1.0);
            let thick = w.bulk_inertial_number(i_nom, 16.0, 1.0);
            assert!(
                thin < mid && mid < thick && thick < i_nom,
                "{law:?} {i_nom}"
            );
            // The solution satisfies I_nom = I (1 + 2 s (d/h) g(I)).
            let back = thin * (1.0 + 2.0 * 0.5 / 6.0 * w.rate_factor(thin));
            assert!((back - i_nom).abs() < 1e-10 * i_nom);
        }
        assert_eq!(w.bulk_inertial_number(0.1, 6.0, 0.0), 0.1);
    }
    // The drawn slip drops I by the recorded fraction at the thinnest layer and the top I.
    let design = Design::paper_like();
    for seed in 0..6 {
        let c = campaign(OofMechanism::WallSlip, &design, seed);
        let t = &c.truth;
        let law = if t["slip_law"] == 0.0 {
            SlipLaw::Power { n: t["n_slip"] }
        } else {
            SlipLaw::Threshold {
                i_th: t["I_th"],
                m: t["m_slip"],
            }
        };
        let w = WallSlip { s_w: t["s_w"], law };
        let drop = t["drop_at_top"];
        assert!((0.15..=0.4).contains(&drop));
        let i_top = design.i_range.1 / (1.0 - drop);
        let bulk = w.bulk_inertial_number(i_top, 6.0, 1.0);
        assert!((bulk - design.i_range.1).abs() < 1e-9, "seed {seed}");
    }
}

/// Largest noise-normalised change (|Δμ|/σ_μ, |Δφ|/σ_φ) that the mechanism makes anywhere in
/// the campaign, and the ranges of the noise-free μ, φ.
fn effect(mech: OofMechanism, design: &Design, seed: u64) -> (f64, (f64, f64), (f64, f64)) {
    let base = noise_free(mech, design, seed, 0.0);
    let with = noise_free(mech, design, seed, 1.0);
    let mut big: f64 = 0.0;
    let (mut mu_r, mut phi_r) = ((f64::MAX, f64::MIN), (f64::MAX, f64::MIN));
    for (p, q) in base.points.iter().zip(&with.points) {
        assert!(
            q.mu.is_finite() && q.phi.is_finite(),
            "{} seed {seed}",
            mech.name()
        );
        big = big
            .max((q.mu - p.mu).abs() / design.sigma_mu)
            .max((q.phi - p.phi).abs() / design.sigma_phi);
        for (r, v) in [(&mut mu_r, q.mu), (&mut phi_r, q.phi)] {
            r.0 = r.0.min(v);
            r.1 = r.1.max(v);
        }
    }
    (big, mu_r, phi_r)
}

#[test]
fn effects_are_detectable_and_not_absurd() {
    let (lo, hi) = EFFECT_WINDOW;
    for design in Design::presets() {
        for mech in OofMechanism::ALL {
            let (mut sizes, mut draws) = (Vec::new(), Vec::new());
            for seed in 0..10 {
                let what = format!("{} {} seed {seed}", design.name, mech.name());
                let c = noise_free(mech, &design, seed, 1.0);
                for p in &c.points {
                    assert!((0.05..=1.0).contains(&p.mu), "{what}: mu {}", p.mu);
                    assert!((0.4..=0.7).contains(&p.phi), "{what}: phi {}", p.phi);
                }
                if mech == OofMechanism::None {
                    continue;
                }
                let big = c.truth["effect_sigma"];
                if seed < 2 {
                    // The recorded effect is what the points show.
                    let (mine, _, _) = effect(mech, &design, seed);
                    assert!((mine - big).abs() < 1e-9 * big, "{what}: {mine} vs {big}");
                }
                let n = c.truth["draws"] as usize;
                // Only when no draw reached the window may the effect lie outside it.
                if n < MAX_DRAWS {
                    assert!(
                        (lo..=hi).contains(&big),
                        "{what}: largest effect {big:.2} sigma"
                    );
                }
                sizes.push(big);
                draws.push(n);
            }
            if mech == OofMechanism::None {
                continue;
            }
            sizes.sort_by(f64::total_cmp);
            let in_window = sizes.iter().filter(|s| (lo..=hi).contains(*s)).count();
            // The documented ranges reach the window in most campaigns.
            assert!(in_window >= 8, "{} {}: {sizes:?}", design.name, mech.name());
            println!(
                "{:10} {:22} effect/sigma min {:.1} median {:.1} max {:.1}; draws mean {:.1} max {}",
                design.name,
                mech.name(),
                sizes[0],
                sizes[sizes.len() / 2],
                sizes[sizes.len() - 1],
                draws.iter().sum::<usize>() as f64 / draws.len() as f64,
                draws.iter().max().unwrap()
            );
        }
    }
}

#[test]
fn truth_records_the_reported_parameters() {
    let design = Design::small();
    for seed in 0..4 {
        let c = campaign(OofMechanism::Cohesion, &design, seed);
        let (key, f_c) = c.reported_truth().unwrap();
        assert_eq!(key, "F_c_mN");
        assert!(f_c > 0.0 && f_c < 1.0, "F_c {f_c} mN");
        let c_max = c.truth["C_max"];
        assert!((0.06..=0.3).contains(&c_max));
        let s = campaign(OofMechanism::ParticleStiffness, &design, seed);
        let (key, e) = s.reported_truth().unwrap();
        assert_eq!(key, "E_Pa");
        assert!(s.truth["P_over_E_max"] <= 4e-4 + 1e-12 && e > 5e6);
        assert!(campaign(OofMechanism::WallSlip, &design, seed)
            .reported_truth()
            .is_none());
        for key in ["L0", "k", "delta_L0", "B_nm", "closure_m0", "I0_dry"] {
            assert!(c.truth.contains_key(key), "{key}");
        }
    }
}
