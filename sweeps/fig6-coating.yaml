# Paper Fig. 6(c)-(d): DEM at P/P* = 1e-5, Delta L = 0.9, b/B varied. Hours of CPU.
# Run: sweep submit sweeps/fig6-coating.yaml && sweep atlas results/fig6
name: fig6-coating
description: "Paper Fig. 6(c)-(d): DEM at P/P* = 1e-5, Delta L = 0.9, b/B varied. Hours of CPU."
models: [dem]
grid:
  P_over_Pstar: [1.0e-5]
  b_tilde: [0.5, 1.0, 2.0, 3.5, 10.0]   # b/B, eq. (4)
  delta_L: [0.9]
  I: [0.003, 0.01, 0.03, 0.1, 0.3]   # DEM is costly: a few inertial numbers
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}   # the paper's model values (Section 6)
dem:                     # Section 7: Hertz-Mindlin, E = 1e7 Pa, nu = 0.3, e = 0.2 (engine defaults)
  pressure_Pa: 1000.0    # confining pressure P on the top plate
  diameter_m: 1.0e-3     # d = 1 mm (Fig. 6)
  cell_x_d: 20.0         # (Lx, Ly) = (20d, 20d), periodic
  cell_y_d: 20.0
  height_d: 6.0          # h = 6d at rest
  polydispersity: 0.1    # +-10 % in diameter against crystallisation
  min_strain: 2.0        # transient discarded before averaging
  strain_budget: 20.0    # points not steady by then are stored as not_steady
  seed: 1
  threads: 2
  friction: coated       # eq. (8) per contact with eq. (13)
output: results/fig6
