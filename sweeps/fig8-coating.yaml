# Paper Fig. 8(c)-(d): extended mean-field at P/P* = 1e-5, Delta L = 0.9, b/B varied.
# Run: sweep submit sweeps/fig8-coating.yaml && sweep atlas results/fig8
name: fig8-coating
description: "Paper Fig. 8(c)-(d): extended mean-field at P/P* = 1e-5, Delta L = 0.9, b/B varied."
models: [meanfield_ext]
grid:
  P_over_Pstar: [1.0e-5]
  b_tilde: [0.5, 1.0, 2.0, 5.0, 10.0]   # b/B, eq. (4)
  delta_L: [0.9]
  I: {logspace: [-4, 0, 81]}   # inertial number, 81 log-spaced values
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}   # the paper's model values (Section 6)
output: results/fig8
