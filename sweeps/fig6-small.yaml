# Reduced paper Fig. 6(a)-(b): DEM with the coated law at b/B = 3.5, Delta L = 0.9, P/P* varied,
# and the mean-field models (eqs. 11-12 and Appendix A) on the same points. ~10 CPU-minutes.
# Fig. 6(c)-(d) (b/B varied at P/P* = 1e-5) is sweeps/fig6-small-coating.yaml, same output.
# Run (docs/dem.md, "Coated law: Fig. 6 trends, DEM vs mean-field, contact statistics"):
#   nice -n 19 sweep submit sweeps/fig6-small.yaml --workers 1
#   nice -n 19 sweep submit sweeps/fig6-small-coating.yaml --workers 1
#   sweep atlas results/fig6-small
name: fig6-small-pressure
description: "Reduced Fig. 6(a)-(b): DEM (coated law) and mean-field at b/B = 3.5, Delta L = 0.9, P/P* = 1e-6 to 1e-3; I = 0.3, 0.1, 0.03; short strain budgets."
models: [dem, meanfield, meanfield_ext]
grid:
  P_over_Pstar: [1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3]   # explicit, so 1e-5 is bit-identical to the coating family
  b_tilde: [3.5]
  delta_L: [0.9]
  I: [0.3, 0.1, 0.03]    # cheapest DEM points first (cost per strain ~ 1/I)
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}   # the paper's model values (Section 6)
dem:                     # Section 7 set-up, engine defaults for E, nu, e
  pressure_Pa: 1000.0
  diameter_m: 1.0e-3     # d = 1 mm (Fig. 6)
  cell_x_d: 20.0
  cell_y_d: 20.0
  height_d: 6.0
  polydispersity: 0.1
  min_strain: 1.0        # short transient: a reduced budget, see docs/dem.md for its cost
  window_strain: 1.5
  strain_budget: 4.0     # points not steady by then are stored as not_steady
  seed: 1
  threads: 1
  friction: coated       # eq. (8) per contact with eq. (13)
output: results/fig6-small
