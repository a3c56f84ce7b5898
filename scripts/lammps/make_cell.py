#!/usr/bin/env python3
"""Writes the LAMMPS data file of the plane-shear benchmark cell (pure Python, no numpy).

Same construction as crates/dem/src/shear.rs::compact (its own random stream, so a
statistically equivalent cell, not the same grains): 20d x 20d periodic cell, d = 1 mm with a
uniform +-10% spread; each wall = a square lattice of d grains plus a rough layer of random
non-overlapping grains (bottom: centres in [0.6, 0.9] d; top mirrored); flowing grains placed by
random sequential addition at phi ~ 0.3 between them.

Usage: make_cell.py OUT.data [seed] [n_flow]
Atom types: 1 flowing, 2 bottom wall, 3 top wall.
"""
import math
import random
import sys

out = sys.argv[1]
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
rng = random.Random(seed)
d, p, rho = 1e-3, 0.1, 2500.0
nx = ny = 20
lx, ly = nx * d, ny * d
area = lx * ly
mean_s3 = ((1 + p) ** 4 - (1 - p) ** 4) / (8 * p)
v_mean = math.pi / 6 * d ** 3 * mean_s3
n_flow = int(sys.argv[3]) if len(sys.argv) > 3 else round(0.62 * area * 6 * d / v_mean)
cs = 1.2 * d


class Grid:
    def __init__(self):
        self.cells = {}
        self.items = []

    def key(self, x, y, z):
        return (int(x / cs) % int(lx / cs), int(y / cs) % int(ly / cs), math.floor(z / cs))

    def fits(self, x, y, z, r):
        kx, ky, kz = self.key(x, y, z)
        nxc, nyc = int(lx / cs), int(ly / cs)
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                for c in (-1, 0, 1):
                    for k in self.cells.get(((kx + a) % nxc, (ky + b) % nyc, kz + c), ()):
                        qx, qy, qz, qr = self.items[k]
                        dx = x - qx
                        dy = y - qy
                        dx -= lx * round(dx / lx)
                        dy -= ly * round(dy / ly)
                        if dx * dx + dy * dy + (z - qz) ** 2 < (r + qr) ** 2:
                            return False
        return True

    def add(self, x, y, z, r):
        self.cells.setdefault(self.key(x, y, z), []).append(len(self.items))
        self.items.append((x, y, z, r))


def draw_r():
    return 0.5 * d * (1 + p * (2 * rng.random() - 1))


atoms = []  # (type, diameter, x, y, z)


def lattice(z, t):
    for i in range(nx):
        for j in range(ny):
            atoms.append((t, d, (i + 0.5) * d, (j + 0.5) * d, z))


def rough(z_lo, z_hi, t, grid=None):
    g = Grid()
    for _ in range(int(40 * area / d ** 2)):
        r = draw_r()
        x, y, z = rng.uniform(0, lx), rng.uniform(0, ly), rng.uniform(z_lo, z_hi)
        if g.fits(x, y, z, r):
            g.add(x, y, z, r)
            atoms.append((t, 2 * r, x, y, z))
            if grid is not None:
                grid.add(x, y, z, r)


lattice(0.0, 2)
flow_grid = Grid()
rough(0.6 * d, 0.9 * d, 2, flow_grid)
z_lo = 0.95 * d
z_hi = z_lo + n_flow * v_mean / (0.3 * area)
placed = 0
while placed < n_flow:
    r = draw_r()
    x, y, z = rng.uniform(0, lx), rng.uniform(0, ly), rng.uniform(z_lo, z_hi)
    if flow_grid.fits(x, y, z, r):
        flow_grid.add(x, y, z, r)
        atoms.append((1, 2 * r, x, y, z))
        placed += 1
z_t = z_hi + d * (1 + p) + 0.05 * d
rough(z_t, z_t + 0.3 * d, 3)
lattice(z_t + 0.9 * d, 3)

with open(out, "w") as f:
    f.write(f"plane-shear benchmark cell, seed {seed}, {n_flow} flowing grains\n\n")
    f.write(f"{len(atoms)} atoms\n3 atom types\n\n")
    f.write(f"0 {lx} xlo xhi\n0 {ly} ylo yhi\n{-2 * d} {z_t + 4 * d} zlo zhi\n\nAtoms # sphere\n\n")
    for k, (t, dia, x, y, z) in enumerate(atoms, 1):
        f.write(f"{k} {t} {dia:.9e} {rho} {x:.9e} {y:.9e} {z:.9e}\n")
print(f"wrote {out}: {len(atoms)} atoms, {n_flow} flowing, top lattice at z = {z_t + 0.9 * d:.6f} m")
