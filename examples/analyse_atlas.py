#!/usr/bin/env python3
"""The usual analysis of a sweep atlas: pick a flow curve, plot mu(I), compare two coatings.

    sweep submit sweeps/fig5-coating.yaml && sweep atlas results/fig5
    python examples/analyse_atlas.py results/fig5/atlas/atlas.parquet --out coatings.png

Needs pandas + pyarrow (reading) and matplotlib (the plot): see tests/python/requirements.txt.
Every column is documented in docs/atlas.md; one row per point, the flow-curve columns
(curve_id, mu_monotone, weakening_I_min/max, mu_quasistatic, ...) repeated on each row.
"""

import argparse
import sys

import pandas as pd


def flow_curve(atlas, model, p_over_pstar, b_tilde, delta_l):
    """The rows of one flow curve, sorted by I (only points with a result)."""
    sel = atlas[
        (atlas.model == model)
        & (atlas.P_over_Pstar == p_over_pstar)
        & (atlas.b_tilde == b_tilde)
        & (atlas.delta_L == delta_l)
        & (atlas.status == "ok")
    ]
    return sel.sort_values("I")


def describe(curve):
    first = curve.iloc[0]
    if first.mu_monotone:
        shape = "monotone"
    else:
        shape = "non-monotone"
    text = (
        f"{first.model} P/P*={first.P_over_Pstar:g} b/B={first.b_tilde:g} dL={first.delta_L:g}: "
        f"{len(curve)} points, {shape}, quasi-static mu={first.mu_quasistatic:.4f} "
        f"phi={first.phi_quasistatic:.4f} (at I={first.I_quasistatic:g})"
    )
    if pd.notna(first.weakening_I_min):
        text += (
            f", velocity weakening for I in [{first.weakening_I_min:.3g}, {first.weakening_I_max:.3g}]"
            f" (mu drops by {first.weakening_drop:.3f})"
        )
    return text


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("atlas", help="path to atlas.parquet")
    ap.add_argument("--model", default=None, help="model to look at (default: the first in the atlas)")
    ap.add_argument("--out", default="coatings.png", help="figure to write")
    args = ap.parse_args()

    atlas = pd.read_parquet(args.atlas)
    print(f"{len(atlas)} points, {atlas.curve_id.nunique()} flow curves, models: {sorted(atlas.model.unique())}")
    model = args.model or sorted(atlas.model.unique())[0]
    per_model = atlas[atlas.model == model]

    # Pick the two most different coatings that share pressure and transition width.
    groups = per_model.groupby(["P_over_Pstar", "delta_L"]).b_tilde.unique()
    groups = groups[groups.apply(len) >= 2]
    if groups.empty:
        print("no two coatings share P/P* and ΔL in this atlas", file=sys.stderr)
        return 1
    (p, dl), coatings = next(iter(groups.items()))
    thin, thick = min(coatings), max(coatings)
    curves = {b: flow_curve(atlas, model, p, b, dl) for b in (thin, thick)}
    for b, c in curves.items():
        print(describe(c))

    # Compare: the thick coating lubricates more, so its mu is lower where both are sampled.
    merged = curves[thin][["I", "mu", "phi"]].merge(curves[thick][["I", "mu", "phi"]], on="I", suffixes=("_thin", "_thick"))
    gain = (merged.mu_thin - merged.mu_thick).max()
    at = merged.I[(merged.mu_thin - merged.mu_thick).idxmax()]
    print(f"largest friction reduction from b/B={thin:g} to b/B={thick:g}: {gain:.3f} at I={at:.3g}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_mu, ax_phi) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for b, c in curves.items():
        ax_mu.plot(c.I, c.mu, "-o", ms=3, label=f"b/B = {b:g}")
        ax_phi.plot(c.I, c.phi, "-o", ms=3, label=f"b/B = {b:g}")
        if c.mu_stderr.notna().any():
            ax_mu.errorbar(c.I, c.mu, yerr=c.mu_stderr, fmt="none", capsize=2)
        w = c.iloc[0]
        if pd.notna(w.weakening_I_min):
            ax_mu.axvspan(w.weakening_I_min, w.weakening_I_max, alpha=0.08)
    for ax, name in ((ax_mu, "μ"), (ax_phi, "φ")):
        ax.set_xscale("log")
        ax.set_xlabel("I")
        ax.set_ylabel(name)
        ax.legend(title=f"{model}, P/P* = {p:g}, ΔL = {dl:g}")
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
