# Paper Fig. 8(e)-(f): extended mean-field at P/P* = 1e-5, b/B = 5, Delta L varied.
# Run: sweep submit sweeps/fig8-width.yaml && sweep atlas results/fig8
name: fig8-width
description: "Paper Fig. 8(e)-(f): extended mean-field at P/P* = 1e-5, b/B = 5, Delta L varied."
models: [meanfield_ext]
grid:
  P_over_Pstar: [1.0e-5]
  b_tilde: [5.0]
  delta_L: [0.3, 0.6, 0.9, 1.5]   # width of the transition, eq. (8)
  I: {logspace: [-4, 0, 81]}   # inertial number, 81 log-spaced values
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}   # the paper's model values (Section 6)
output: results/fig8
