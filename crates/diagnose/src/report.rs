//! Reports: the text summary, `DIR/index.html` and its SVG figures (plotters).

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use crate::diagnose::Diagnosis;
use crate::error::{io_err, DiagnoseError, Result};
use crate::recordings::{ErrorEstimate, Skipped};

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Style {
    Points,
    Line,
    Dashed,
}

/// One series of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub color: usize,
    pub style: Style,
    pub xy: Vec<(f64, f64)>,
}

/// One panel of a figure grid.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub series: Vec<Series>,
}

/// A figure: a grid of panels written to an SVG file.
#[derive(Clone, Debug)]
pub struct Figure {
    pub file: String,
    pub caption: String,
    pub columns: usize,
    pub panels: Vec<Panel>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn plot_err(path: &Path, e: impl std::fmt::Display) -> DiagnoseError {
    DiagnoseError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn range(vals: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    if log {
        let (a, b) = (lo.log10(), hi.log10());
        let pad = ((b - a) * 0.05).max(0.05);
        (10f64.powf(a - pad), 10f64.powf(b + pad))
    } else {
        let pad = ((hi - lo) * 0.06).max(1e-6 * hi.abs().max(1e-9));
        (lo - pad, hi + pad)
    }
}

/// Draws `fig` into `dir/fig.file`.
pub fn draw(dir: &Path, fig: &Figure) -> Result<()> {
    let path = dir.join(&fig.file);
    let cols = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(cols).max(1);
    let (w, h) = (360 * cols as u32, 300 * rows as u32);
    sweep_atlas::figures::register_font();
    let root = SVGBackend::new(&path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(&path, e))?;
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in fig.panels.iter().zip(areas.iter()) {
        let xs = panel.series.iter().flat_map(|s| s.xy.iter().map(|p| p.0));
        let ys = panel.series.iter().flat_map(|s| s.xy.iter().map(|p| p.1));
        let (x0, x1) = range(xs, panel.log_x);
        let (y0, y1) = range(ys, false);
        let mut b = ChartBuilder::on(area);
        b.caption(&panel.title, ("sans-serif", 13))
            .margin(6)
            .x_label_area_size(28)
            .y_label_area_size(44);
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(panel.x_label.as_str())
                    .y_desc(panel.y_label.as_str())
                    .label_style(("sans-serif", 10))
                    .x_labels(5)
                    .y_labels(5)
                    .draw()
                    .map_err(|e| plot_err(&path, e))?;
                for s in &panel.series {
                    let c = PALETTE[s.color % PALETTE.len()];
                    let pts: Vec<(f64, f64)> =
                        s.xy.iter()
                            .copied()
                            .filter(|p| {
                                p.0.is_finite() && p.1.is_finite() && (!panel.log_x || p.0 > 0.0)
                            })
                            .collect();
                    match s.style {
                        Style::Points => {
                            chart
                                .draw_series(pts.iter().map(|p| Circle::new(*p, 2, c.filled())))
                                .map_err(|e| plot_err(&path, e))?
                                .label(s.label.as_str())
                                .legend(move |(x, y)| Circle::new((x + 6, y), 3, c.filled()));
                        }
                        Style::Line => {
                            chart
                                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                                .map_err(|e| plot_err(&path, e))?;
                        }
                        Style::Dashed => {
                            chart
                                .draw_series(DashedLineSeries::new(pts, 4, 3, c.stroke_width(1)))
                                .map_err(|e| plot_err(&path, e))?;
                        }
                    }
                }
                if panel
                    .series
                    .iter()
                    .any(|s| s.style == Style::Points && !s.label.is_empty())
                {
                    chart
                        .configure_series_labels()
                        .label_font(("sans-serif", 9))
                        .background_style(WHITE.mix(0.7))
                        .border_style(BLACK.mix(0.3))
                        .draw()
                        .map_err(|e| plot_err(&path, e))?;
                }
            }};
        }
        if panel.log_x {
            body!(b
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(|e| plot_err(&path, e))?);
        } else {
            body!(b
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| plot_err(&path, e))?);
        }
    }
    root.present().map_err(|e| plot_err(&path, e))?;
    Ok(())
}

fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v != 0.0 && (v.abs() >= 1e4 || v.abs() < 1e-3) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// The plain-text summary printed on stdout.
pub fn summary_text(d: &Diagnosis, errors: &ErrorEstimate, skipped: &[Skipped]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "sweep diagnose: {} recordings, {} points, model {}",
        d.kind, d.n_points, d.model
    );
    match (errors.sigma_mu, errors.sigma_phi) {
        (Some(a), Some(b)) => {
            let _ = writeln!(
                s,
                "errors {}: sigma_mu = {} sigma_phi = {} ({}, {} dof)",
                errors.source,
                num(a),
                num(b),
                errors.method,
                errors.dof
            );
        }
        (Some(a), None) => {
            let _ = writeln!(
                s,
                "errors {}: sigma = {} ({}, {} dof)",
                errors.source,
                num(a),
                errors.method,
                errors.dof
            );
        }
        _ => {
            let _ = writeln!(s, "errors: {}", errors.method);
        }
    }
    if !skipped.is_empty() {
        let rows: Vec<String> = skipped
            .iter()
            .map(|k| format!("{} ({}: {})", k.row, k.column, k.reason))
            .collect();
        let _ = writeln!(s, "skipped {} bad rows: {}", skipped.len(), rows.join("; "));
    }
    let _ = writeln!(
        s,
        "base fit: chi2/dof = {:.3} (chi2 {:.1}, dof {}, goodness-of-fit p {:.2e}{}), held-out RMSE {:.3}",
        d.chi2_dof_before,
        d.chi2_before,
        d.dof_before,
        d.gof_p_value,
        if d.base_inadequate { ", inadequate" } else { "" },
        d.heldout_rmse_before
    );
    for (k, v) in &d.base_parameters {
        let _ = writeln!(s, "  {k:28} {} +- {}", num(v.value), num(v.stderr));
    }
    let sig: Vec<&crate::locate::MismatchRow> =
        d.mismatch.iter().filter(|r| r.significant).collect();
    let _ = writeln!(
        s,
        "mismatch: {} of {} structure tests significant",
        sig.len(),
        d.mismatch.len()
    );
    for r in sig.iter().take(12) {
        let _ = writeln!(
            s,
            "  {:18} {:5} {:12} stat {:>9} p {:.2e}  {}",
            r.variable,
            r.observable,
            r.test,
            num(r.statistic),
            r.p_value,
            r.where_
        );
    }
    let _ = writeln!(
        s,
        "candidates (alpha per candidate {:.2e}):",
        d.alpha_per_candidate
    );
    let _ = writeln!(
        s,
        "  {:24} {:>12} {:>10} {:>19} {:>10} {:>9}  verdict",
        "name", "value", "dAICc", "dMSE(CV) +- se", "p(scaled)", "explained"
    );
    for c in &d.candidates {
        let _ = writeln!(
            s,
            "  {:24} {:>12} {:>10.2} {:>+10.4} +- {:<6.4} {:>10.2e} {:>8.0}%  {}",
            c.name,
            num(c.value),
            c.delta_aicc,
            c.delta_cv_mse,
            c.delta_cv_se,
            c.p_value,
            100.0 * c.gate.explained,
            c.verdict
        );
    }
    for na in &d.not_applicable {
        let _ = writeln!(
            s,
            "  {:24} not applicable: {}",
            na.get("name").map_or("", |v| v),
            na.get("reason").map_or("", |v| v)
        );
    }
    let _ = writeln!(s, "mechanism: {}", d.mechanism);
    let _ = writeln!(s, "{}", d.statement);
    s
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Writes `dir/index.html` and the figures.
pub fn write_html(
    dir: &Path,
    d: &Diagnosis,
    errors: &ErrorEstimate,
    skipped: &[Skipped],
    figures: &[Figure],
    source: &str,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    for f in figures {
        draw(dir, f)?;
    }
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>sweep diagnose</title><style>body{{font-family:sans-serif;max-width:1200px;margin:auto}}table{{border-collapse:collapse;font-size:13px}}td,th{{border:1px solid #ccc;padding:2px 6px}}tr.sig{{background:#fdd}}tr.acc{{background:#dfd}}</style></head><body>"
    );
    let _ = write!(
        h,
        "<h1>Diagnosis: {}</h1><p><b>{}</b></p>",
        esc(&d.mechanism),
        esc(&d.statement)
    );
    let _ = write!(
        h,
        "<p>Recordings: <code>{}</code> ({} points, {} residuals); model {}.</p>",
        esc(source),
        d.n_points,
        d.n_residuals,
        esc(&d.model)
    );
    let _ = write!(
        h,
        "<p>Errors ({}): {}",
        esc(&errors.source),
        esc(&errors.method)
    );
    if let Some(a) = errors.sigma_mu {
        let _ = write!(h, "; estimated sigma_mu = {}", num(a));
    }
    if let Some(b) = errors.sigma_phi {
        let _ = write!(h, ", sigma_phi = {}", num(b));
    }
    let _ = write!(h, ".</p>");
    if !skipped.is_empty() {
        let _ = write!(h, "<p>Skipped {} bad rows:</p><ul>", skipped.len());
        for k in skipped {
            let _ = write!(
                h,
                "<li>row {} column {}: {}</li>",
                k.row,
                esc(&k.column),
                esc(&k.reason)
            );
        }
        let _ = write!(h, "</ul>");
    }
    let _ = write!(
        h,
        "<h2>Fit quality</h2><table><tr><th></th><th>chi2/dof</th><th>held-out RMSE (sigma units)</th></tr><tr><td>base</td><td>{:.3}</td><td>{:.3}</td></tr><tr><td>improved ({})</td><td>{:.3}</td><td>{:.3}</td></tr></table><p>Cross-validation folds: {}</p>",
        d.chi2_dof_before,
        d.heldout_rmse_before,
        esc(&d.mechanism),
        d.chi2_dof_after,
        d.heldout_rmse_after,
        esc(&d.folds.join(", "))
    );
    if let Some(u) = &d.unexplained {
        let _ = write!(
            h,
            "<h2>Unexplained mismatch</h2><p>The base model misfits (goodness-of-fit p = {:.2e}) and no candidate explains it. Best candidate: {} ({:.0}% of the excess chi2; {}).</p><ul>",
            d.gof_p_value,
            esc(&u.best_candidate),
            100.0 * u.best_fraction_explained,
            esc(&u.best_verdict)
        );
        for l in &u.located {
            let _ = write!(h, "<li>{}</li>", esc(l));
        }
        let _ = write!(h, "</ul>");
    }
    let _ = write!(h, "<h2>Candidates</h2><table><tr><th>name</th><th>parameter</th><th>value</th><th>95% CI</th><th>delta chi2 (scaled)</th><th>delta AICc</th><th>delta MSE (CV) &plusmn; se</th><th>p (scaled LRT)</th><th>excess chi2 explained</th><th>verdict</th></tr>");
    for c in &d.candidates {
        let _ = write!(
            h,
            "<tr class=\"{}\"><td>{}</td><td>{} [{}]</td><td>{}</td><td>{} to {}</td><td>{:.2} ({:.2})</td><td>{:.2}</td><td>{:+.4} &plusmn; {:.4}</td><td>{:.2e}</td><td>{:.0}%</td><td>{}</td></tr>",
            if c.accepted { "acc" } else { "" },
            esc(&c.name),
            esc(&c.parameter),
            esc(&c.unit),
            num(c.value),
            num(c.ci95[0]),
            num(c.ci95[1]),
            c.delta_chi2,
            c.delta_chi2_scaled,
            c.delta_aicc,
            c.delta_cv_mse,
            c.delta_cv_se,
            c.p_value,
            100.0 * c.gate.explained,
            esc(&c.verdict)
        );
    }
    let _ = write!(h, "</table>");
    for na in &d.not_applicable {
        let _ = write!(
            h,
            "<p>{} not applicable: {}</p>",
            esc(na.get("name").map_or("", |v| v)),
            esc(na.get("reason").map_or("", |v| v))
        );
    }
    for (title, rows) in [
        ("Where the base model fails", &d.mismatch),
        (
            "Residual structure after the improvement",
            &d.mismatch_after,
        ),
    ] {
        let _ = write!(h, "<h2>{title}</h2><table><tr><th>variable</th><th>observable</th><th>test</th><th>statistic</th><th>p</th><th>worst bin</th></tr>");
        let mut sorted: Vec<_> = rows.iter().collect();
        sorted.sort_by(|a, b| a.p_value.total_cmp(&b.p_value));
        for r in sorted {
            let _ = write!(
                h,
                "<tr class=\"{}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2e}</td><td>{}</td></tr>",
                if r.significant { "sig" } else { "" },
                esc(&r.variable),
                esc(&r.observable),
                esc(&r.test),
                num(r.statistic),
                r.p_value,
                esc(&r.where_)
            );
        }
        let _ = write!(h, "</table>");
    }
    let _ = write!(
        h,
        "<h2>Parameters</h2><table><tr><th>name</th><th>base</th><th>improved</th></tr>"
    );
    for (k, v) in &d.base_parameters {
        let after = d.improved_parameters.get(k).map_or(String::from("-"), |a| {
            format!("{} &plusmn; {}", num(a.value), num(a.stderr))
        });
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{} &plusmn; {}</td><td>{}</td></tr>",
            esc(k),
            num(v.value),
            num(v.stderr),
            after
        );
    }
    let _ = write!(h, "</table><h2>Figures</h2>");
    for f in figures {
        let _ = write!(
            h,
            "<figure><img src=\"{}\" style=\"max-width:100%\"><figcaption>{}</figcaption></figure>",
            esc(&f.file),
            esc(&f.caption)
        );
    }
    let _ = writeln!(h, "</body></html>");
    let p = dir.join("index.html");
    std::fs::write(&p, h).map_err(io_err(&p))
}
