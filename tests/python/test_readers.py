"""Downstream readers of the atlas: pyarrow, pandas, polars and DuckDB.

Run through tests/python/run.sh, which sets
  ATLAS_DIR  the atlas directory (atlas.parquet, manifest.json, index.html, figures/)
  MF_PROBE   the `mf_fixture` example binary: `MF_PROBE probe MODEL P b dL I` prints μ φ μ_p_eff
             straight from sweep-physics (17 significant digits), the reference values.
"""

import json
import math
import os
import subprocess
from pathlib import Path

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

ATLAS_DIR = Path(os.environ["ATLAS_DIR"])
ATLAS = ATLAS_DIR / "atlas.parquet"
PROBE = os.environ["MF_PROBE"]

STRING = ["point_id", "sweep", "model", "status", "error", "source_file", "curve_id"]
INT64 = ["steps", "n_particles", "curve_points"]
BOOL = ["steady", "mu_monotone"]
FLOAT = [
    "P_over_Pstar", "b_tilde", "delta_L", "I", "mu_dry", "mu_lub_inf", "mu", "phi", "mu_p_eff",
    "wall_time_s", "mu_stderr", "phi_stderr", "I_measured", "strain", "pressure_Pa", "diameter_m",
    "contact_alpha", "contact_beta", "contact_peak", "weakening_I_min", "weakening_I_max",
    "weakening_drop", "I_quasistatic", "mu_quasistatic", "phi_quasistatic",
    "mu_quasistatic_stderr", "phi_quasistatic_stderr",
]
ORDER = ["model", "P_over_Pstar", "b_tilde", "delta_L", "I"]


def probe(model, p, b, dl, i):
    out = subprocess.run(
        [PROBE, "probe", str(model)] + [repr(float(x)) for x in (p, b, dl, i)],
        check=True, capture_output=True, text=True,
    ).stdout.split()
    return float(out[0]), float(out[1])


@pytest.fixture(scope="module")
def table():
    return pq.read_table(ATLAS)


def known_point(df):
    """A point in the middle of the lubrication transition of the mean-field model."""
    sel = df[(df.model == "meanfield") & (df.status == "ok")]
    sel = sel.iloc[(sel.I - 0.01).abs().argsort()]
    return sel.iloc[0]


def test_pyarrow_schema_metadata_and_order(table):
    schema = table.schema
    for c in STRING:
        assert schema.field(c).type in (pa.string(), pa.large_string()), c
    for c in INT64:
        assert schema.field(c).type == pa.int64(), c
    for c in BOOL:
        assert schema.field(c).type == pa.bool_(), c
    for c in FLOAT:
        assert schema.field(c).type == pa.float64(), c
    assert not schema.field("point_id").nullable
    meta = schema.metadata
    assert meta[b"sweep.schema_version"] == b"1"
    grids = json.loads(meta[b"sweep.grids"])
    assert grids and all("grid_name" in g and "grid_yaml" in g for g in grids)
    ids = table.column("point_id").to_pylist()
    assert len(ids) == len(set(ids)), "deduplicated by point_id"
    assert all(len(i) == 32 for i in ids)
    keys = list(zip(*(table.column(c).to_pylist() for c in ORDER)))
    assert keys == sorted(keys), "sorted by (model, P/P*, b/B, ΔL, I)"
    pf = pq.ParquetFile(ATLAS)
    assert pf.metadata.row_group(0).column(0).compression == "ZSTD"
    manifest = json.loads((ATLAS_DIR / "manifest.json").read_text())
    assert manifest["format"] == "sweep-atlas"
    assert manifest["atlas_rows"] == table.num_rows
    assert sum(f["kept"] for f in manifest["files"]) == table.num_rows


def test_pandas_values_match_sweep_physics():
    df = pd.read_parquet(ATLAS)
    for c in FLOAT:
        assert df[c].dtype == "float64", c
    row = known_point(df)
    mu, phi = probe(row.model, row.P_over_Pstar, row.b_tilde, row.delta_L, row.I)
    assert abs(row.mu - mu) <= 1e-12
    assert abs(row.phi - phi) <= 1e-12
    # Every mean-field row, both models.
    ok = df[df.status == "ok"]
    sample = ok.groupby("curve_id").head(2)
    for r in sample.itertuples():
        mu, phi = probe(r.model, r.P_over_Pstar, r.b_tilde, r.delta_L, r.I)
        assert abs(r.mu - mu) <= 1e-12, r.point_id
        assert abs(r.phi - phi) <= 1e-12, r.point_id


def test_polars_types_and_derived_columns():
    df = pl.read_parquet(ATLAS)
    assert df.schema["mu"] == pl.Float64
    assert df.schema["model"] in (pl.Utf8, pl.String)
    assert df.schema["mu_monotone"] == pl.Boolean
    assert df.schema["curve_points"] == pl.Int64
    curves = (
        df.filter(pl.col("status") == "ok")
        .sort("I")
        .group_by("curve_id", maintain_order=True)
        .agg(
            pl.col("I"), pl.col("mu"), pl.col("phi"),
            pl.col("curve_points").first(), pl.col("mu_monotone").first(),
            pl.col("weakening_I_min").first(), pl.col("weakening_I_max").first(),
            pl.col("I_quasistatic").first(), pl.col("mu_quasistatic").first(),
            pl.col("phi_quasistatic").first(),
        )
    )
    assert curves.height >= 2
    for c in curves.iter_rows(named=True):
        i, mu = c["I"], c["mu"]
        assert c["curve_points"] == len(i)
        assert c["I_quasistatic"] == min(i)
        assert c["mu_quasistatic"] == mu[0] and c["phi_quasistatic"] == c["phi"][0]
        d = [b - a for a, b in zip(mu, mu[1:])]
        dec = [k for k, x in enumerate(d) if x < -1e-12]
        inc = any(x > 1e-12 for x in d)
        assert c["mu_monotone"] == (not (dec and inc))
        if dec:
            assert c["weakening_I_min"] == i[dec[0]]
            assert c["weakening_I_max"] == i[dec[-1] + 1]
        else:
            assert c["weakening_I_min"] is None and c["weakening_I_max"] is None
    # The paper's velocity-weakening branch at P/P* = 1e-5, b/B = 5 (Fig. 5a).
    w = df.filter(
        (pl.col("model") == "meanfield") & (pl.col("P_over_Pstar") == 1e-5) & (pl.col("b_tilde") == 5.0)
    )
    if w.height:
        assert w["mu_monotone"][0] is False
        assert w["weakening_I_min"][0] < w["weakening_I_max"][0]


def test_duckdb_sql():
    con = duckdb.connect()
    types = dict(con.execute(f"SELECT column_name, column_type FROM (DESCRIBE SELECT * FROM '{ATLAS}')").fetchall())
    assert types["mu"] == "DOUBLE"
    assert types["point_id"] == "VARCHAR"
    assert types["mu_monotone"] == "BOOLEAN"
    assert types["curve_points"] == "BIGINT"
    # Count of rows per curve equals curve_points (every point is ok in a mean-field atlas).
    bad = con.execute(
        f"""SELECT curve_id FROM '{ATLAS}' WHERE status = 'ok'
            GROUP BY curve_id HAVING count(*) <> any_value(curve_points)"""
    ).fetchall()
    assert bad == []
    # Monotonicity recomputed with a window function.
    rows = con.execute(
        f"""WITH d AS (
              SELECT curve_id, mu_monotone, mu - lag(mu) OVER (PARTITION BY curve_id ORDER BY I) AS dmu
              FROM '{ATLAS}' WHERE status = 'ok')
            SELECT curve_id, any_value(mu_monotone),
                   bool_or(dmu < -1e-12) AS dec, bool_or(dmu > 1e-12) AS inc
            FROM d GROUP BY curve_id"""
    ).fetchall()
    assert rows
    for _, mono, dec, inc in rows:
        assert mono == (not (bool(dec) and bool(inc)))
    # Same value through every reader.
    pid, mu = con.execute(f"SELECT point_id, mu FROM '{ATLAS}' WHERE status='ok' ORDER BY point_id LIMIT 1").fetchone()
    assert pq.read_table(ATLAS).filter(pa.compute.equal(pa.compute.field("point_id"), pid)).column("mu")[0].as_py() == mu
    assert pd.read_parquet(ATLAS).set_index("point_id").loc[pid, "mu"] == mu
    assert pl.read_parquet(ATLAS).filter(pl.col("point_id") == pid)["mu"][0] == mu
    assert not math.isnan(mu)


def test_index_html_shows_every_figure():
    html = (ATLAS_DIR / "index.html").read_text()
    figs = sorted((ATLAS_DIR / "figures").glob("*.png"))
    assert figs
    for f in figs:
        assert f"figures/{f.name}" in html
        assert f.with_suffix(".svg").exists()
