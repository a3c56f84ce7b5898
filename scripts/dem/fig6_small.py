"""Post-processing of the reduced Fig. 6 runs (docs/dem.md, "Coated law: Fig. 6 trends, DEM vs
mean-field, contact statistics"); run by scripts/dem/fig6-small.sh.

    python scripts/dem/fig6_small.py RESULTS_DIR CONTACTS_JSONL SWEEP_BIN [EXTRA_JSONL]

Writes
  docs/dem/fig6-small.csv                 one row per point (DEM, meanfield, meanfield_ext)
  docs/figures/fig6-dem-vs-meanfield.png  DEM markers (±1 s.e.) over dense mean-field curves
  docs/figures/fig6-dem-contact-stats.png the distribution of x = V d² √(ρ_g P)/F_n (eq. S2)
and prints the tables quoted in docs/dem.md.
Needs pyarrow, pandas, matplotlib (tests/python/requirements.txt).
"""
import glob
import json
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

results, contacts_path, sweep = sys.argv[1], sys.argv[2], sys.argv[3]
# Optional: JSONL of extra `sweep dem-point` runs ({"command", "result"}): other seeds, other I.
extra_path = sys.argv[4] if len(sys.argv) > 4 else None

# ---- per-point table -------------------------------------------------------------------------
parts = sorted(glob.glob(results + "/*.parquet"))
df = pa.concat_tables([pq.read_table(f) for f in parts]).to_pandas()
df = df.drop_duplicates("point_id")
cols = [
    "model", "P_over_Pstar", "b_tilde", "delta_L", "I", "status", "mu", "mu_stderr", "phi",
    "phi_stderr", "mu_p_eff", "I_measured", "strain", "steady", "wall_time_s", "contact_alpha",
    "contact_beta", "contact_peak", "point_id",
]
df = df[cols].sort_values(["model", "P_over_Pstar", "b_tilde", "I"]).reset_index(drop=True)
df.to_csv("docs/dem/fig6-small.csv", index=False, float_format="%.6g")

pd.set_option("display.width", 250)
dem = df[df.model == "dem"]
mf = df[df.model == "meanfield"].set_index(["P_over_Pstar", "b_tilde", "I"])
mfe = df[df.model == "meanfield_ext"].set_index(["P_over_Pstar", "b_tilde", "I"])
print("| P/P* | b̃ | I | I meas. | DEM μ ± s.e. | DEM φ ± s.e. | DEM ⟨μ_p⟩ | mean-field μ, φ, μ̄_p | ext. μ, φ, μ̄_p | status |")
print("|---|---|---|---|---|---|---|---|---|---|")
for _, r in dem.iterrows():
    k = (r.P_over_Pstar, r.b_tilde, r.I)
    m, e = mf.loc[k], mfe.loc[k]
    print(
        f"| {r.P_over_Pstar:g} | {r.b_tilde:g} | {r.I:g} | {r.I_measured:.3f} | "
        f"{r.mu:.3f} ± {r.mu_stderr:.3f} | {r.phi:.4f} ± {r.phi_stderr:.4f} | {r.mu_p_eff:.3f} | "
        f"{m.mu:.3f}, {m.phi:.3f}, {m.mu_p_eff:.3f} | {e.mu:.3f}, {e.phi:.3f}, {e.mu_p_eff:.3f} | "
        f"{r.status}{'' if r.steady else ' (not steady)'} |"
    )
print(f"DEM wall time (s, niced, shared machine): {dem.wall_time_s.sum():.0f}")

# ---- contact statistics ----------------------------------------------------------------------
centres = None
runs = []
for line in open(contacts_path):
    o = json.loads(line)
    if "bin_centres" in o:
        centres = np.array(o["bin_centres"])
    elif "stats" in o:
        for st in o["stats"]:
            st.setdefault("product", False)
        runs.append(o)
    else:
        print("failed contact-statistics run:", o)
edges_lo = centres / 10 ** 0.05
edges_hi = centres * 10 ** 0.05


def stat(o, speed, force="Elastic", product=False):
    for st in o["stats"]:
        if st["speed"] == speed and st["force"] == force and st["product"] == product:
            return st
    return None


def mode(st):
    c = np.array(st["counts"], dtype=float)[1:-1]
    return centres[np.argmax(c)]


print("\n| μ_p | I (meas.) | seed | μ ± s.e. | φ ± s.e. | contacts sampled |")
print("|---|---|---|---|---|---|")
for o in sorted(runs, key=lambda o: (-o["mu_p"], o["I"])):
    n = sum(stat(o, "Sliding")["counts"])
    print(f"| {o['mu_p']} | {o['I']} ({o['i_measured']:.3f}) | {o.get('seed', 1)} | {o['mu']:.3f} ± {o['mu_stderr']:.3f} | "
          f"{o['phi']:.4f} ± {o['phi_stderr']:.4f} | {n} |")

print("\nS2 fit per definition: α, β, 𝓕 and 𝓕/√I_meas (paper: 0.55, 2.65, 0.042); mode = bin of the largest count (per unit ln x)")
labels = [("Sliding", "Elastic", False), ("Sliding", "Total", False), ("Sliding", "Elastic", True),
          ("ContactPoint", "Elastic", False), ("ContactPoint", "Elastic", True),
          ("CentresTangential", "Elastic", False), ("CentresTangential", "Elastic", True),
          ("Centres", "Elastic", False)]
head = "| V | F_n | distribution | " + " | ".join(
    f"μ_p {o['mu_p']}, I {o['i_measured']:.3f}" for o in sorted(runs, key=lambda o: (-o["mu_p"], o["I"]))) + " |"
print(head)
print("|---" * (3 + len(runs)) + "|")
for sp, fo, pr in labels:
    cells = []
    for o in sorted(runs, key=lambda o: (-o["mu_p"], o["I"])):
        st = stat(o, sp, fo, pr)
        if st is None or not st["fit"]:
            cells.append("–")
            continue
        a, b, f = st["fit"]
        cells.append(f"{a:.2f}, {b:.2f}, {f:.1e} (**{f / np.sqrt(o['i_measured']):.4f}**); mode {mode(st):.1e}")
    print(f"| {sp} | {fo} | {'V, F_n independent' if pr else 'joint'} | " + " | ".join(cells) + " |")


def s2(x, a, b, xm):
    u = x / xm
    return a / xm * u / (1 + u ** b)


fig, axes = plt.subplots(2, 2, figsize=(12, 9))
colours = {0.03: "tab:blue", 0.1: "tab:green", 0.3: "tab:red"}
panels = [("Sliding", False, "V = sliding speed |v_t| (eq. 13, the engine's), joint"),
          ("Sliding", True, "V = sliding speed, rebuilt from the V and F_n marginals"),
          ("ContactPoint", False, "V = |v_c| contact-point velocity (normal + tangential), joint"),
          ("CentresTangential", False, "V = tangential centre velocity (no rotation), joint")]
for ax, (speed, product, title) in zip(axes.flat, panels):
    for o in runs:
        st = stat(o, speed, "Elastic", product)
        if st is None:
            continue
        c = np.array(st["counts"], dtype=float)
        dens = c[1:-1] / (c.sum() * (edges_hi - edges_lo))
        ok = c[1:-1] > 0
        ls = "-" if o["mu_p"] == 0.5 else ":"
        col = colours.get(o["I"], "k")
        ax.loglog(centres[ok], dens[ok] * centres[ok], ls, color=col, lw=1.5 if o["mu_p"] == 0.5 else 1,
                  label=f"μ_p = {o['mu_p']}, I = {o['i_measured']:.3f}")
        if st["fit"] and o["mu_p"] == 0.5:
            a, b, f = st["fit"]
            ax.loglog(centres, s2(centres, a, b, f) * centres, "--", color=col, lw=0.8)
        if o["mu_p"] == 0.5:
            # The paper's S2 (α 0.55, β 2.65, 𝓕 = 0.042 √I) at the measured I.
            fp = 0.042 * np.sqrt(o["i_measured"])
            ax.loglog(centres, s2(centres, 0.55, 2.65, fp) * centres, "-.", color=col, lw=0.8, alpha=0.7)
    ax.set_xlim(1e-6, 10)
    ax.set_ylim(1e-4, 2)
    ax.set_xlabel("x = V d² √(ρ_g P) / F_n   (F_n elastic)")
    ax.set_ylabel("x · P(x)  (per unit ln x)")
    ax.set_title(title, fontsize=9)
axes[0, 0].legend(fontsize=7, loc="lower left")
fig.suptitle("Contact statistics, eq. (S2): DEM histograms (solid μ_p = 0.5, dotted μ_p = 0.05), their S2 fits "
             "(dashed), the paper's S2 with F(I) = 0.042 √I (dash-dot)", fontsize=9)
fig.tight_layout()
fig.savefig("docs/figures/fig6-dem-contact-stats.png", dpi=100)

# ---- DEM over dense mean-field curves --------------------------------------------------------
def flow_curve(model, pp, b):
    out = subprocess.run(
        [sweep, "flow-curve", "--model", model, "--p-over-pstar", repr(float(pp)), "--b-tilde", repr(float(b)),
         "--delta-l", "0.9", "--i-min", "0.005", "--i-max", "1", "--n", "47"],
        check=True, capture_output=True, text=True).stdout
    rows = [list(map(float, l.split(","))) for l in out.strip().splitlines()[1:]]
    return np.array(rows)


consts = {o["mu_p"]: [] for o in runs}
for o in runs:
    consts[o["mu_p"]].append((o["i_measured"], o["mu"], o["mu_stderr"], o["phi"], o["phi_stderr"]))

extra = []
if extra_path:
    for line in open(extra_path):
        r = json.loads(line)["result"]
        extra.append(r)
    print("\n| extra DEM point | I (meas.) | seed | μ ± s.e. | φ ± s.e. | ⟨μ_p⟩ | steady at strain |")
    print("|---|---|---|---|---|---|---|")
    for r in extra:
        print(f"| P/P* = {r['p_over_pstar']:g}, b̃ = {r['b_tilde']:g} | {r['inertial_number']} ({r['i_measured']:.3f}) | "
              f"{r['seed']} | {r['mu']:.3f} ± {r['mu_stderr']:.3f} | {r['phi']:.4f} ± {r['phi_stderr']:.4f} | "
              f"{r['mu_p_mean']:.3f} | {'yes' if r['steady'] else 'no'}, {r['strain']:.2f} |")

families = [
    ("P/P*", [(pp, 3.5) for pp in sorted(dem.P_over_Pstar.unique())], lambda pp, b: f"P/P* = {pp:g}"),
    ("b̃", [(1e-5, b) for b in sorted(dem[dem.P_over_Pstar == 1e-5].b_tilde.unique())], lambda pp, b: f"b̃ = {b:g}"),
]
fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
for row, (name, curves, lab) in enumerate(families):
    cmap = plt.get_cmap("viridis")
    for k, (pp, b) in enumerate(curves):
        col = cmap(k / max(1, len(curves) - 1) * 0.9)
        for model, ls in [("meanfield", "-"), ("meanfield_ext", "--")]:
            fc = flow_curve(model, pp, b)
            axes[row, 0].semilogx(fc[:, 0], fc[:, 1], ls, color=col, lw=1)
            axes[row, 1].semilogx(fc[:, 0], fc[:, 2], ls, color=col, lw=1)
        d = dem[(dem.P_over_Pstar == pp) & (dem.b_tilde == b)].sort_values("I")
        # DEM at its measured I (the profile's), ±1 s.e.
        axes[row, 0].errorbar(d.I_measured, d.mu, yerr=d.mu_stderr, fmt="o", color=col, ms=6,
                              capsize=3, label=lab(pp, b))
        axes[row, 1].errorbar(d.I_measured, d.phi, yerr=d.phi_stderr, fmt="o", color=col, ms=6, capsize=3)
        # Extra runs at the same coordinates: other seeds (open markers), other I.
        for r in extra:
            if r["p_over_pstar"] == pp and r["b_tilde"] == b:
                mk = "D" if r["seed"] != 1 else "o"
                axes[row, 0].errorbar([r["i_measured"]], [r["mu"]], yerr=[r["mu_stderr"]], fmt=mk, color=col,
                                      mfc="none", ms=7, capsize=3)
                axes[row, 1].errorbar([r["i_measured"]], [r["phi"]], yerr=[r["phi_stderr"]], fmt=mk, color=col,
                                      mfc="none", ms=7, capsize=3)
    for mu_p, col in [(0.5, "red"), (0.05, "blue")]:
        if consts.get(mu_p):
            c = np.array(sorted(consts[mu_p]))
            axes[row, 0].errorbar(c[:, 0], c[:, 1], yerr=c[:, 2], fmt="s", color=col, mfc="none", capsize=3,
                                  label=f"DEM μ_p = {mu_p}")
            axes[row, 1].errorbar(c[:, 0], c[:, 3], yerr=c[:, 4], fmt="s", color=col, mfc="none", capsize=3)
    axes[row, 0].set_ylabel("μ")
    axes[row, 1].set_ylabel("φ")
    axes[row, 0].legend(fontsize=8)
    axes[row, 0].set_title(f"μ(I), {name} varied (ΔL = 0.9)", fontsize=10)
    axes[row, 1].set_title(f"φ(I), {name} varied", fontsize=10)
for ax in axes.flat:
    ax.set_xlabel("I")
    ax.set_xlim(0.005, 1)
fig.suptitle("Reduced Fig. 6: DEM coated law (filled circles at the measured I, ±1 s.e.; open diamonds: seed 2; "
             "open circles: extra I), DEM constant μ_p (squares)\nvs mean-field eqs. 11–12 (solid) and Appendix A "
             "(dashed), paper closures and F(I)", fontsize=9)
fig.tight_layout()
fig.savefig("docs/figures/fig6-dem-vs-meanfield.png", dpi=110)
