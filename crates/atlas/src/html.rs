//! `index.html`: every figure with the sweeps' metadata and a table of the flow curves.

use std::fmt::Write as _;

use crate::assemble::Assembled;
use crate::build::Manifest;
use crate::figures::{fmt_num, Figure};
use crate::read::PartMeta;

fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

fn opt_num(v: Option<f64>) -> String {
    v.map(|v| {
        if (1e-2..1e4).contains(&v.abs()) {
            format!("{v:.4}")
        } else {
            fmt_num(v)
        }
    })
    .unwrap_or_else(|| "—".into())
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Helvetica,Arial,sans-serif;margin:2em auto;max-width:1560px;color:#222;padding:0 1em}\
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ddd;padding-bottom:.2em}\
figure{margin:1.5em 0}figure img{width:100%;max-width:1500px;border:1px solid #eee}figcaption{font-size:.95em;color:#444}\
table{border-collapse:collapse;font-size:.85em}td,th{border:1px solid #ddd;padding:.25em .5em;text-align:right}\
th{background:#f5f5f5}td.l,th.l{text-align:left}pre{background:#f7f7f7;padding:.8em;overflow:auto;font-size:.85em}\
.meta{color:#555}";

/// The page. Deterministic: built only from the atlas, its manifest and the figures.
pub fn index_html(
    atlas: &Assembled,
    grids: &[PartMeta],
    manifest: &Manifest,
    figures: &[Figure],
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>sweep atlas</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
    );
    let _ = writeln!(h, "<h1>Flow-curve atlas</h1>");
    let _ = writeln!(
        h,
        "<p class=\"meta\">{} points in {} flow curves from {} part files ({} duplicate rows dropped); \
         results schema version {}, atlas version {}. Table: <a href=\"atlas.parquet\">atlas.parquet</a>, \
         inputs: <a href=\"manifest.json\">manifest.json</a>.</p>",
        atlas.batch.num_rows(),
        atlas.curves.len(),
        manifest.files.len(),
        atlas.duplicates,
        esc(&manifest.schema_version),
        esc(&manifest.atlas_version)
    );
    let _ = writeln!(
        h,
        "<p class=\"meta\">Solid lines (or markers with ±1 standard error for the DEM): the model at each parameter value. \
         Dashed: constant interparticle friction μ<sub>p</sub> = μ<sub>dry</sub> (red) and μ<sub>p</sub> = μ<sub>lub∞</sub> (blue), \
         eqs. (2)–(3) with the default closure of <code>sweep-physics</code>.</p>"
    );

    let _ = writeln!(h, "<h2>Sweeps</h2>");
    for g in grids {
        let name = if g.grid_name.is_empty() {
            "(unnamed)"
        } else {
            &g.grid_name
        };
        let _ = writeln!(
            h,
            "<details><summary><b>{}</b> — code version {}</summary><pre>{}</pre></details>",
            esc(name),
            esc(if g.code_version.is_empty() {
                "unknown"
            } else {
                &g.code_version
            }),
            esc(&g.grid_yaml)
        );
    }

    let _ = writeln!(h, "<h2>Figures</h2>");
    if figures.is_empty() {
        let _ = writeln!(h, "<p>No family of curves (two or more values of one parameter with the other two fixed).</p>");
    }
    let families = crate::figures::families(&atlas.curves).len();
    if families > figures.len() {
        let _ = writeln!(
            h,
            "<p>{} families in the atlas; the first {} are drawn (the limit is a constant of \
             <code>sweep-atlas</code>; split the results directory to see the others).</p>",
            families,
            figures.len()
        );
    }
    for f in figures {
        let _ = writeln!(
            h,
            "<figure id=\"{stem}\"><img src=\"figures/{png}\" alt=\"{alt}\">\n<figcaption>{alt}. Sweeps: {sw}. \
             Files: <a href=\"figures/{png}\">PNG</a>, <a href=\"figures/{svg}\">SVG</a>.</figcaption></figure>",
            stem = esc(&f.stem),
            png = esc(&f.png_name()),
            svg = esc(&f.svg_name()),
            alt = esc(&f.title),
            sw = esc(&f.sweeps.join(", "))
        );
    }

    let _ = writeln!(h, "<h2>Flow curves</h2>");
    let _ = writeln!(
        h,
        "<table><tr><th class=\"l\">curve_id</th><th class=\"l\">model</th><th>P/P*</th><th>b/B</th><th>ΔL</th>\
         <th>μ<sub>dry</sub></th><th>μ<sub>lub∞</sub></th><th>points</th><th>monotone</th><th>weakening I range</th>\
         <th>Δμ</th><th>I<sub>qs</sub></th><th>μ<sub>qs</sub></th><th>φ<sub>qs</sub></th><th class=\"l\">sweeps</th></tr>"
    );
    for c in &atlas.curves {
        let s = &c.summary;
        let w = s
            .weakening
            .map(|w| format!("{} – {}", fmt_num(w.i_min), fmt_num(w.i_max)))
            .unwrap_or_else(|| "—".into());
        let _ = writeln!(
            h,
            "<tr><td class=\"l\"><code>{}</code></td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            esc(&c.id),
            esc(&c.key.model),
            fmt_num(c.key.p_over_pstar),
            fmt_num(c.key.b_tilde),
            fmt_num(c.key.delta_l),
            fmt_num(c.key.mu_dry),
            fmt_num(c.key.mu_lub_inf),
            s.samples.len(),
            s.monotone.map(|m| if m { "yes" } else { "no" }).unwrap_or("—"),
            w,
            opt_num(s.weakening.map(|w| w.drop)),
            opt_num(s.quasistatic.map(|q| q.i)),
            opt_num(s.quasistatic.map(|q| q.mu)),
            opt_num(s.quasistatic.map(|q| q.phi)),
            esc(&c.sweeps.iter().cloned().collect::<Vec<_>>().join(", "))
        );
    }
    let _ = writeln!(h, "</table>\n</body>\n</html>");
    h
}
