//! Flow-curve figures in the manner of the paper's Figs. 5, 6 and 8: for each family of curves
//! (P/P* varied at fixed b̃ and ΔL; b̃ varied; ΔL varied) a μ(I) and a φ(I) panel on a log I axis,
//! a legend with the parameter values, the constant-friction reference curves μ_p = μ_dry and
//! μ_p = μ_lub∞ dashed (computed with `sweep-physics`), DEM points with error bars.
//!
//! Text is drawn with the vendored DejaVu Sans (`assets/`, Bitstream Vera licence) through
//! `ab_glyph`: no system font is needed at run time.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use sweep_physics::{Closure, FrictionLaw, MeanField};

use crate::assemble::{Assembled, Curve};
use crate::error::AtlasError;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Register the vendored DejaVu Sans as plotters' `sans-serif` (idempotent). Called by
/// [`render_all`]; other crates drawing with plotters' `ab_glyph` backend may call it too.
pub fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in and known to parse; a failure would only leave text undrawn.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, FONT);
        let _ = plotters::style::register_font("sans-serif", FontStyle::Italic, FONT);
    });
}

/// The parameter varied along a family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Axis {
    /// P/P*.
    Pressure,
    /// b̃ = b/B.
    Coating,
    /// ΔL.
    Width,
}

impl Axis {
    fn value(self, c: &Curve) -> f64 {
        match self {
            Axis::Pressure => c.key.p_over_pstar,
            Axis::Coating => c.key.b_tilde,
            Axis::Width => c.key.delta_l,
        }
    }

    fn fixed(self, c: &Curve) -> (f64, f64) {
        match self {
            Axis::Pressure => (c.key.b_tilde, c.key.delta_l),
            Axis::Coating => (c.key.p_over_pstar, c.key.delta_l),
            Axis::Width => (c.key.p_over_pstar, c.key.b_tilde),
        }
    }

    /// Legend label of one curve, e.g. `P/P* = 10⁻⁵`.
    pub fn label(self, v: f64) -> String {
        match self {
            Axis::Pressure => format!("P/P* = {}", fmt_num(v)),
            Axis::Coating => format!("b/B = {}", fmt_num(v)),
            Axis::Width => format!("ΔL = {}", fmt_num(v)),
        }
    }

    fn slug(self) -> &'static str {
        match self {
            Axis::Pressure => "P",
            Axis::Coating => "b",
            Axis::Width => "dL",
        }
    }

    /// Human description of what is varied.
    pub fn describe(self) -> &'static str {
        match self {
            Axis::Pressure => "P/P* varied",
            Axis::Coating => "b/B varied",
            Axis::Width => "ΔL varied",
        }
    }

    fn fixed_text(self, f: (f64, f64)) -> String {
        match self {
            Axis::Pressure => format!("b/B = {}, ΔL = {}", fmt_num(f.0), fmt_num(f.1)),
            Axis::Coating => format!("P/P* = {}, ΔL = {}", fmt_num(f.0), fmt_num(f.1)),
            Axis::Width => format!("P/P* = {}, b/B = {}", fmt_num(f.0), fmt_num(f.1)),
        }
    }

    fn fixed_slug(self, f: (f64, f64)) -> String {
        match self {
            Axis::Pressure => format!("b{}_dL{}", f.0, f.1),
            Axis::Coating => format!("P{:e}_dL{}", f.0, f.1),
            Axis::Width => format!("P{:e}_b{}", f.0, f.1),
        }
    }
}

/// A figure that was drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File stem: `<stem>.png` and `<stem>.svg` under `figures/`.
    pub stem: String,
    pub model: String,
    pub axis: Axis,
    /// Title line (model, what varies, what is fixed).
    pub title: String,
    /// Ids of the curves drawn.
    pub curve_ids: Vec<String>,
    /// Grid names the curves came from.
    pub sweeps: Vec<String>,
}

impl Figure {
    /// The PNG file name.
    pub fn png_name(&self) -> String {
        format!("{}.png", self.stem)
    }
    /// The SVG file name.
    pub fn svg_name(&self) -> String {
        format!("{}.svg", self.stem)
    }
}

/// A family of curves to draw together.
#[derive(Clone, Debug)]
pub struct Family<'a> {
    pub model: String,
    pub axis: Axis,
    pub fixed: (f64, f64),
    pub mu_dry: f64,
    pub mu_lub_inf: f64,
    /// Sorted by the varied parameter.
    pub curves: Vec<&'a Curve>,
}

/// All families in the atlas: per model and physics setting, the curves that share two of the
/// three parameters, when at least two values of the third are present. Deterministic order.
pub fn families(curves: &[Curve]) -> Vec<Family<'_>> {
    type GroupKey = (String, u64, u64, Axis, u64, u64);
    let mut groups: BTreeMap<GroupKey, Vec<&Curve>> = BTreeMap::new();
    for c in curves.iter().filter(|c| !c.summary.samples.is_empty()) {
        for axis in [Axis::Pressure, Axis::Coating, Axis::Width] {
            let f = axis.fixed(c);
            let key = (
                c.key.model.clone(),
                c.key.mu_dry.to_bits(),
                c.key.mu_lub_inf.to_bits(),
                axis,
                f.0.to_bits(),
                f.1.to_bits(),
            );
            groups.entry(key).or_default().push(c);
        }
    }
    let mut out = Vec::new();
    for ((model, mud, mul, axis, _, _), mut cs) in groups {
        cs.sort_by(|a, b| axis.value(a).total_cmp(&axis.value(b)));
        cs.dedup_by(|a, b| axis.value(a).to_bits() == axis.value(b).to_bits());
        if cs.len() < 2 {
            continue;
        }
        let fixed = axis.fixed(cs[0]);
        out.push(Family {
            model,
            axis,
            fixed,
            mu_dry: f64::from_bits(mud),
            mu_lub_inf: f64::from_bits(mul),
            curves: cs,
        });
    }
    // Sort figures by (model, axis, fixed values) numerically for a readable index.
    out.sort_by(|a, b| {
        a.model
            .cmp(&b.model)
            .then(a.axis.cmp(&b.axis))
            .then(a.fixed.0.total_cmp(&b.fixed.0))
            .then(a.fixed.1.total_cmp(&b.fixed.1))
            .then(a.mu_dry.total_cmp(&b.mu_dry))
            .then(a.mu_lub_inf.total_cmp(&b.mu_lub_inf))
    });
    out
}

/// Superscript digits for exponents.
fn superscript(n: i32) -> String {
    let digits = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if n < 0 {
        s.push('⁻');
    }
    for ch in n.unsigned_abs().to_string().chars() {
        s.push(digits[ch.to_digit(10).unwrap_or(0) as usize]);
    }
    s
}

/// A number as a legend shows it: plain for 10⁻² ≤ |v| < 10⁴, else `m×10ⁿ` (`10ⁿ` if m = 1).
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-2..1e4).contains(&a) {
        return format!("{}", (v * 1e9).round() / 1e9);
    }
    let e = a.log10().floor() as i32;
    let m = v / 10f64.powi(e);
    let m_r = (m * 100.0).round() / 100.0;
    if (m_r - 1.0).abs() < 1e-9 {
        format!("10{}", superscript(e))
    } else {
        format!("{m_r}×10{}", superscript(e))
    }
}

/// Tick label on a log axis: `10ⁿ` for powers of ten, the number otherwise.
fn fmt_log_tick(v: f64) -> String {
    let l = v.log10();
    if (l - l.round()).abs() < 1e-9 {
        format!("10{}", superscript(l.round() as i32))
    } else {
        fmt_num(v)
    }
}

/// A tick as a plain decimal (shortest representation of the value rounded to 12 digits).
fn fmt_plain(v: f64) -> String {
    let r: f64 = format!("{v:.12e}").parse().unwrap_or(v);
    format!("{r}")
}

/// Ticks of a log axis over [lo, hi]: labelled (bold) ticks at the powers of ten, plus 2× and 5×
/// when fewer than three decades fall inside; light grid lines at 1…9 × 10ⁿ.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (n0, n1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let inside = |v: f64| v >= lo * (1.0 - 1e-12) && v <= hi * (1.0 + 1e-12);
    let mut light = Vec::new();
    let mut decades = Vec::new();
    let mut extra = Vec::new();
    for n in n0..=n1 {
        let d = 10f64.powi(n);
        for k in 1..10 {
            let v = k as f64 * d;
            if inside(v) {
                light.push(v);
                match k {
                    1 => decades.push(v),
                    2 | 5 => extra.push(v),
                    _ => {}
                }
            }
        }
    }
    let mut bold = decades.clone();
    if decades.len() < 3 {
        bold.extend(extra);
        bold.sort_by(f64::total_cmp);
    }
    (bold, light)
}

/// Viridis (matplotlib's perceptually uniform map), sampled on [0, 0.9] so the last colour is
/// still readable on white.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
    ];
    let t = (t.clamp(0.0, 1.0)) * 0.9 * (STOPS.len() - 1) as f64;
    let k = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let lerp = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// Colour of the dashed μ_p = μ_dry reference (the paper's red).
const REF_DRY: RGBColor = RGBColor(200, 40, 40);
/// Colour of the dashed μ_p = μ_lub∞ reference (the paper's blue).
const REF_LUB: RGBColor = RGBColor(30, 100, 200);

/// One series of a panel.
struct Series {
    label: String,
    color: RGBColor,
    /// (I, value, standard error)
    points: Vec<(f64, f64, Option<f64>)>,
    dashed: bool,
    markers: bool,
}

/// Reference curves μ_p = μ_dry and μ_p = μ_lub∞ on a log grid of I: (μ series, φ series).
fn references(
    fam: &Family<'_>,
    i_lo: f64,
    i_hi: f64,
) -> Result<(Vec<Series>, Vec<Series>), AtlasError> {
    let curve = format!(
        "{} (μ_dry = {}, μ_lub∞ = {})",
        fam.model, fam.mu_dry, fam.mu_lub_inf
    );
    let perr = |e: sweep_physics::PhysicsError| AtlasError::Physics {
        curve: curve.clone(),
        reason: e.to_string(),
    };
    // ΔL does not enter a constant-friction curve; any valid width builds the law.
    let law = FrictionLaw::new(fam.mu_dry, fam.mu_lub_inf, 0.9).map_err(perr)?;
    let model = MeanField::new(law, Closure::paper_default());
    let n = 121;
    let (l0, l1) = (i_lo.log10(), i_hi.log10());
    let mut mu_out = Vec::new();
    let mut phi_out = Vec::new();
    for (mu_p, name, color) in [
        (fam.mu_dry, "μ_dry", REF_DRY),
        (fam.mu_lub_inf, "μ_lub∞", REF_LUB),
    ] {
        let mut mus = Vec::with_capacity(n);
        let mut phis = Vec::with_capacity(n);
        for k in 0..n {
            let i = 10f64.powf(l0 + (l1 - l0) * k as f64 / (n - 1) as f64);
            let p = model.eval_constant_mu_p(i, mu_p).map_err(perr)?;
            mus.push((i, p.mu, None));
            phis.push((i, p.phi, None));
        }
        let label = format!("μₚ = {name} = {}", fmt_num(mu_p));
        mu_out.push(Series {
            label: label.clone(),
            color,
            points: mus,
            dashed: true,
            markers: false,
        });
        phi_out.push(Series {
            label,
            color,
            points: phis,
            dashed: true,
            markers: false,
        });
    }
    Ok((mu_out, phi_out))
}

fn data_series(fam: &Family<'_>) -> (Vec<Series>, Vec<Series>) {
    let n = fam.curves.len();
    let dem = fam.model == "dem";
    let mut mu = Vec::new();
    let mut phi = Vec::new();
    for (k, c) in fam.curves.iter().enumerate() {
        let t = if n > 1 {
            k as f64 / (n - 1) as f64
        } else {
            0.0
        };
        let color = viridis(t);
        let s = &c.summary.samples;
        let markers = dem || s.len() <= 8;
        let label = fam.axis.label(fam.axis.value(c));
        mu.push(Series {
            label: label.clone(),
            color,
            points: s.iter().map(|p| (p.i, p.mu, p.mu_se)).collect(),
            dashed: false,
            markers,
        });
        phi.push(Series {
            label,
            color,
            points: s.iter().map(|p| (p.i, p.phi, p.phi_se)).collect(),
            dashed: false,
            markers,
        });
    }
    (mu, phi)
}

fn bounds(series: &[&Series], pad_error: bool) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for &(_, v, se) in &s.points {
            let e = if pad_error { se.unwrap_or(0.0) } else { 0.0 };
            lo = lo.min(v - e);
            hi = hi.max(v + e);
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1e-3);
    (lo - 0.06 * span, hi + 0.06 * span)
}

type DrawResult = Result<(), String>;

#[allow(clippy::too_many_arguments)]
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    tag: &str,
    y_desc: &str,
    data: &[Series],
    refs: &[Series],
    x_range: (f64, f64),
    scale: f64,
) -> DrawResult {
    let all: Vec<&Series> = data.iter().chain(refs.iter()).collect();
    let (bold, light) = log_ticks(x_range.0, x_range.1);
    // Narrow ranges carry 2× and 5× ticks: label them all as decimals, not a mix of notations.
    let plain_ticks = bold.len() > 3 && x_range.0 >= 1e-4 && x_range.1 < 1e4;
    let (y0, y1) = bounds(&all, true);
    let px = |v: f64| (v * scale).round() as i32;
    let mut chart = ChartBuilder::on(area)
        .margin_top(px(34.0))
        .margin_right(px(18.0))
        .margin_left(px(6.0))
        .margin_bottom(px(2.0))
        .x_label_area_size(px(64.0))
        .y_label_area_size(px(70.0))
        .build_cartesian_2d(
            (x_range.0..x_range.1)
                .log_scale()
                .with_key_points(bold)
                .with_light_points(light),
            y0..y1,
        )
        .map_err(|e| e.to_string())?;
    let label_font = ("sans-serif", px(17.0)).into_font();
    let desc_font = ("sans-serif", px(21.0)).into_font();
    chart
        .configure_mesh()
        .x_desc("I")
        .y_desc(y_desc)
        .x_label_formatter(&|v| {
            if plain_ticks {
                fmt_plain(*v)
            } else {
                fmt_log_tick(*v)
            }
        })
        .y_label_formatter(&|v| format!("{v:.2}"))
        .y_labels(7)
        .label_style(label_font)
        .axis_desc_style(desc_font)
        .light_line_style(RGBColor(242, 242, 242))
        .bold_line_style(RGBColor(215, 215, 215))
        .axis_style(RGBColor(60, 60, 60).stroke_width(1))
        .draw()
        .map_err(|e| e.to_string())?;

    let lw = px(2.4).max(1) as u32;
    for s in refs {
        chart
            .draw_series(DashedLineSeries::new(
                s.points.iter().map(|p| (p.0, p.1)),
                px(9.0),
                px(6.0),
                s.color.stroke_width(lw),
            ))
            .map_err(|e| e.to_string())?;
    }
    for s in data {
        let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1)).collect();
        let line_w = if s.markers { (lw / 2).max(1) } else { lw };
        chart
            .draw_series(LineSeries::new(pts.clone(), s.color.stroke_width(line_w)))
            .map_err(|e| e.to_string())?;
        let bars: Vec<(f64, f64, f64)> = s
            .points
            .iter()
            .filter_map(|p| p.2.filter(|e| *e > 0.0).map(|e| (p.0, p.1 - e, p.1 + e)))
            .collect();
        if !bars.is_empty() {
            chart
                .draw_series(bars.iter().map(|&(x, lo, hi)| {
                    ErrorBar::new_vertical(
                        x,
                        lo,
                        (lo + hi) / 2.0,
                        hi,
                        s.color.stroke_width(lw.max(2) / 2 + 1),
                        px(9.0) as u32,
                    )
                }))
                .map_err(|e| e.to_string())?;
        }
        if s.markers {
            chart
                .draw_series(
                    pts.iter()
                        .map(|&p| Circle::new(p, px(4.5), s.color.filled())),
                )
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(
                    pts.iter()
                        .map(|&p| Circle::new(p, px(4.5), WHITE.stroke_width(1))),
                )
                .map_err(|e| e.to_string())?;
        }
    }
    // Panel tag, as in the paper: (a), (b).
    area.draw_text(
        tag,
        &("sans-serif", px(22.0)).into_font().color(&BLACK),
        (px(78.0), px(8.0)),
    )
    .map_err(|e| e.to_string())?;
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    heading: &str,
    data: &[Series],
    refs: &[Series],
    scale: f64,
) -> DrawResult {
    let px = |v: f64| (v * scale).round() as i32;
    let font = ("sans-serif", px(16.0)).into_font().color(&BLACK);
    let head = ("sans-serif", px(17.0))
        .into_font()
        .color(&RGBColor(60, 60, 60));
    let mut y = px(50.0);
    area.draw_text(heading, &head, (px(8.0), y))
        .map_err(|e| e.to_string())?;
    y += px(30.0);
    let row = px(25.0);
    let x0 = px(10.0);
    let x1 = px(46.0);
    // At most LEGEND_MAX curves are named (evenly spaced, both ends kept); the colour order
    // tells the rest.
    let shown: Vec<&Series> = if data.len() > LEGEND_MAX {
        let n = data.len() - 1;
        let mut idx: Vec<usize> = (0..LEGEND_MAX)
            .map(|k| (k * n + (LEGEND_MAX - 1) / 2) / (LEGEND_MAX - 1))
            .collect();
        idx.dedup();
        idx.into_iter().map(|k| &data[k]).collect()
    } else {
        data.iter().collect()
    };
    let last_data = shown.last().copied();
    let mut omitted = data.len() - shown.len();
    for s in shown.into_iter().chain(refs.iter()) {
        let yc = y + px(8.0);
        let lw = px(2.4).max(1) as u32;
        if s.dashed {
            for k in 0..3 {
                let a = x0 + k * px(13.0);
                area.draw(&PathElement::new(
                    vec![(a, yc), ((a + px(8.0)).min(x1), yc)],
                    s.color.stroke_width(lw),
                ))
                .map_err(|e| e.to_string())?;
            }
        } else {
            area.draw(&PathElement::new(
                vec![(x0, yc), (x1, yc)],
                s.color.stroke_width(lw),
            ))
            .map_err(|e| e.to_string())?;
            if s.markers {
                area.draw(&Circle::new(((x0 + x1) / 2, yc), px(4.5), s.color.filled()))
                    .map_err(|e| e.to_string())?;
            }
        }
        area.draw_text(&s.label, &font, (x1 + px(10.0), y))
            .map_err(|e| e.to_string())?;
        y += row;
        if last_data.is_some_and(|l| std::ptr::eq(s, l)) && omitted > 0 {
            let note = format!("({omitted} more curves not named)");
            area.draw_text(&note, &head, (x0, y))
                .map_err(|e| e.to_string())?;
            y += row;
            omitted = 0;
        }
        if last_data.is_some_and(|l| std::ptr::eq(s, l)) && !refs.is_empty() {
            y += px(10.0);
        }
    }
    Ok(())
}

fn draw_family<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fam: &Family<'_>,
    title: &str,
    scale: f64,
) -> DrawResult {
    let px = |v: f64| (v * scale).round() as i32;
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (w, _) = root.dim_in_pixel();
    let (top, body) = root.split_vertically(px(44.0));
    top.draw_text(
        title,
        &("sans-serif", px(21.0)).into_font().color(&BLACK),
        (px(16.0), px(12.0)),
    )
    .map_err(|e| e.to_string())?;
    let legend_w = px(250.0) as u32;
    let (plots, legend) = body.split_horizontally(w.saturating_sub(legend_w));
    let panels = plots.split_evenly((1, 2));
    let (i_lo, i_hi) = fam
        .curves
        .iter()
        .flat_map(|c| c.summary.samples.iter().map(|s| s.i))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), i| {
            (a.min(i), b.max(i))
        });
    let x_range = (i_lo / 10f64.powf(0.08), i_hi * 10f64.powf(0.08));
    let (mu_data, phi_data) = data_series(fam);
    let (mu_ref, phi_ref) = references(fam, x_range.0, x_range.1).map_err(|e| e.to_string())?;
    draw_panel(&panels[0], "(a)", "μ", &mu_data, &mu_ref, x_range, scale)?;
    draw_panel(&panels[1], "(b)", "φ", &phi_data, &phi_ref, x_range, scale)?;
    let heading = match fam.model.as_str() {
        "dem" => "DEM (coated)",
        "meanfield_ext" => "extended mean field",
        _ => "mean field",
    };
    draw_legend(&legend, heading, &mu_data, &mu_ref, scale)?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Curves named in a legend at most (more fit neither the legend nor the eye).
pub const LEGEND_MAX: usize = 14;
/// Families drawn at most; `index.html` says how many more there are.
pub const MAX_FIGURES: usize = 150;

/// Size of a figure in pixels (PNG) and user units (SVG).
pub const FIGURE_SIZE: (u32, u32) = (1500, 580);

fn model_title(model: &str) -> &str {
    match model {
        "meanfield" => "Mean-field model",
        "meanfield_ext" => "Extended mean-field model",
        "dem" => "DEM",
        other => other,
    }
}

/// Draw every family of the atlas into `dir` as PNG and SVG. Returns the figures in order.
pub fn render_all(atlas: &Assembled, dir: &Path) -> Result<Vec<Figure>, AtlasError> {
    register_font();
    let fams = families(&atlas.curves);
    // Physics settings differ within a model only in unusual atlases: then name them.
    let mut physics_per_model: HashMap<&str, Vec<(u64, u64)>> = HashMap::new();
    for f in &fams {
        let v = physics_per_model.entry(f.model.as_str()).or_default();
        let k = (f.mu_dry.to_bits(), f.mu_lub_inf.to_bits());
        if !v.contains(&k) {
            v.push(k);
        }
    }
    let mut out = Vec::new();
    for fam in fams.iter().take(MAX_FIGURES) {
        let several = physics_per_model
            .get(fam.model.as_str())
            .map_or(0, |v| v.len())
            > 1;
        let mut stem = format!(
            "{}_vary-{}_{}",
            fam.model,
            fam.axis.slug(),
            fam.axis.fixed_slug(fam.fixed)
        );
        let mut title = format!(
            "{}: {} ({})",
            model_title(&fam.model),
            fam.axis.describe(),
            fam.axis.fixed_text(fam.fixed)
        );
        if several {
            stem.push_str(&format!("_mud{}_mul{}", fam.mu_dry, fam.mu_lub_inf));
            title.push_str(&format!(
                ", μ_dry = {}, μ_lub∞ = {}",
                fam.mu_dry, fam.mu_lub_inf
            ));
        }
        let stem: String = stem
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let png = dir.join(format!("{stem}.png"));
        let svg = dir.join(format!("{stem}.svg"));
        let plot_err = |file: &Path, reason: String| AtlasError::Plot {
            file: file.to_path_buf(),
            reason,
        };
        {
            let root = BitMapBackend::new(&png, FIGURE_SIZE).into_drawing_area();
            draw_family(root, fam, &title, 1.0).map_err(|r| plot_err(&png, r))?;
        }
        {
            let root = SVGBackend::new(&svg, FIGURE_SIZE).into_drawing_area();
            draw_family(root, fam, &title, 1.0).map_err(|r| plot_err(&svg, r))?;
        }
        let mut sweeps: Vec<String> = fam
            .curves
            .iter()
            .flat_map(|c| c.sweeps.iter().cloned())
            .collect();
        sweeps.sort();
        sweeps.dedup();
        out.push(Figure {
            stem,
            model: fam.model.clone(),
            axis: fam.axis,
            title,
            curve_ids: fam.curves.iter().map(|c| c.id.clone()).collect(),
            sweeps,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_formatted_like_the_paper() {
        assert_eq!(fmt_num(1e-5), "10⁻⁵");
        assert_eq!(fmt_num(1e-7), "10⁻⁷");
        assert_eq!(fmt_num(3.2e-5), "3.2×10⁻⁵");
        assert_eq!(fmt_num(0.9), "0.9");
        assert_eq!(fmt_num(5.0), "5");
        assert_eq!(fmt_num(1e5), "10⁵");
        assert_eq!(fmt_log_tick(1e-3), "10⁻³");
        assert_eq!(fmt_log_tick(2e-3), "2×10⁻³");
        assert_eq!(fmt_log_tick(0.05), "0.05");
        assert_eq!(fmt_plain(5.0 * 1e-3), "0.005");
        assert_eq!(fmt_plain(3.0 * 0.1), "0.3");
        let (bold, light) = log_ticks(0.0025, 0.35);
        assert_eq!(bold.len(), 6, "{bold:?}"); // 0.005 0.01 0.02 0.05 0.1 0.2
        assert_eq!(light.len(), 7 + 9 + 3); // 3e-3..9e-3, 1e-2..9e-2, 0.1 0.2 0.3
        let (bold, _) = log_ticks(1e-4, 1.0);
        assert_eq!(bold.len(), 5);
    }
}
