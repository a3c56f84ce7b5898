"""Reference for the oblique collisions of in.collision (docs/dem/lammps-damping.md), pure Python.

The two-grain collision of in.collision -var vt ... re-implemented with the contact law of LAMMPS
29 Sep 2021 pair granular (hertz/material, damping tsuji, tangential mindlin NULL 1.0 0.5,
limit_damping; history rotated into the tangent plane keeping its length, Coulomb cap on
mu |F_n + F_d| with the spring reset) and the velocity-Verlet of fix nve/sphere (I = 0.4 m R^2).
The only switch is the lever of the spin term in the relative tangential velocity,
v_t = v_t,centres - (L_i w_i + L_j w_j) x n: L = R in LAMMPS (torques use R - delta/2) and
L = R - delta/2 in sweep_dem (velocity and torque). Prints grain 1's (LAMMPS atom 1) final
vx, vy, omega_z; with L = R it reproduces LAMMPS, with L = R - delta/2 our engine.
Usage: python3 scripts/lammps/oblique_reference.py   (a few seconds)"""
import math, sys
D, RHO, E, NU, MU = 1e-3, 2500.0, 1e7, 0.3, 0.5
R = D / 2
M = RHO * math.pi / 6 * D ** 3
I = 0.4 * M * R * R
ES = E / (2 * (1 - NU ** 2))
GS = E / (4 * (2 - NU) * (1 + NU))
MS = M / 2
RS = R / 2

def tsuji(c):
    return 1.2728 - 4.2783*c + 11.087*c**2 - 22.348*c**3 + 27.467*c**4 - 18.022*c**5 + 4.8218*c**6

def sub(a, b): return [a[0]-b[0], a[1]-b[1], a[2]-b[2]]
def dot(a, b): return a[0]*b[0]+a[1]*b[1]+a[2]*b[2]
def cross(a, b): return [a[1]*b[2]-a[2]*b[1], a[2]*b[0]-a[0]*b[2], a[0]*b[1]-a[1]*b[0]]
def sc(s, a): return [s*a[0], s*a[1], s*a[2]]

def run(alpha, v, vt, dt, lever):
    K = 4/3*ES*math.sqrt(RS)
    dmax = (5*MS*v*v/(4*K))**0.4
    g0 = 0.02*dmax
    tcH = 2.9432*dmax/v
    n = math.ceil((g0/v + 4*tcH)/dt)
    x = [[-0.5*D-0.5*g0, 0, 0], [0.5*D+0.5*g0, 0, 0]]
    vel = [[0.5*v, -0.5*vt, 0], [-0.5*v, 0.5*vt, 0]]
    w = [[0, 0, 0], [0, 0, 0]]
    hist = [0, 0, 0]
    def forces():
        nonlocal hist
        # i = grain 0, j = grain 1 (LAMMPS: del = x_i - x_j, n from j to i)
        d = sub(x[0], x[1]); r = math.sqrt(dot(d, d))
        if r >= D:
            hist = [0, 0, 0]
            return [0, 0, 0], [0, 0, 0], [0, 0, 0]
        nv = sc(1/r, d); delta = D - r
        a = math.sqrt(RS*delta); knfac = 4/3*ES*a
        vr = sub(vel[0], vel[1]); vnnr = dot(vr, nv)
        fne = knfac*delta; eta = alpha*math.sqrt(MS*knfac)
        fnt = max(0.0, fne - eta*vnnr)
        vt_ = sub(vr, sc(vnnr, nv))
        L = R if lever == "R" else R - 0.5*delta
        wr = [L*w[0][k] + L*w[1][k] for k in range(3)]
        vtr = sub(vt_, cross(wr, nv))
        kt = 8*GS*a
        rsht = dot(hist, nv)
        if abs(rsht)*kt > 1e-10*MU*fnt:
            sh = math.sqrt(dot(hist, hist)); hist = sub(hist, sc(rsht, nv))
            pm = math.sqrt(dot(hist, hist)); hist = sc(sh/pm if pm > 0 else 0, hist)
        hist = [hist[k] + vtr[k]*dt for k in range(3)]
        fs = [-kt*hist[k] - eta*vtr[k] for k in range(3)]
        fsm = math.sqrt(dot(fs, fs)); crit = MU*fnt
        if fsm > crit:
            hist = [-1/kt*(crit*fs[k]/fsm + eta*vtr[k]) for k in range(3)]
            fs = sc(crit/fsm, fs)
        f = [nv[k]*fnt + fs[k] for k in range(3)]
        tor = cross(nv, fs)
        ti = sc(-(R-0.5*delta), tor); tj = sc(-(R-0.5*delta), tor)
        return f, ti, tj
    f, ti, tj = forces()
    for _ in range(n):
        for g, (ff, tt) in enumerate([(f, ti), (sc(-1, f), tj)]):
            vel[g] = [vel[g][k] + 0.5*dt*ff[k]/M for k in range(3)]
            w[g] = [w[g][k] + 0.5*dt*tt[k]/I for k in range(3)]
            x[g] = [x[g][k] + dt*vel[g][k] for k in range(3)]
        f, ti, tj = forces()
        for g, (ff, tt) in enumerate([(f, ti), (sc(-1, f), tj)]):
            vel[g] = [vel[g][k] + 0.5*dt*ff[k]/M for k in range(3)]
            w[g] = [w[g][k] + 0.5*dt*tt[k]/I for k in range(3)]
    return vel[0][0], vel[0][1], w[0][2]

for dc in [-0.070025, 0.2]:
    for vt in [0.5, 2.0]:
        for dt in [2e-6, 1e-7]:
            for lever in ["R", "R-delta/2"]:
                r = run(tsuji(dc), 1.0, vt, dt, lever)
                print(f"python: damp_coeff {dc} v_t {vt} dt {dt:.0e} lever {lever:9s} vx1 {r[0]:.6e} vy1 {r[1]:.6e} wz1 {r[2]:.6e}", flush=True)
