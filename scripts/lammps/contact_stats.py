"""Contact statistic x = V d^2 sqrt(rho P)/F_n from the LAMMPS dumps of in.shear_stats (per
snapshot: the touching flowing pairs, pairs.dump, and the grains, atoms.dump), with the same
definitions, binning and eq. (S2) fit as sweep_dem::shear. Needs numpy.
    python scripts/lammps/contact_stats.py pairs.dump atoms.dump I"""
import sys
import numpy as np

E, NU, D, RHO, P = 1e7, 0.3, 1e-3, 2500.0, 1000.0
ESTAR = E / (2 * (1 - NU ** 2))


def frames(path):
    with open(path) as f:
        while True:
            line = f.readline()
            if not line:
                return
            step = int(f.readline())
            f.readline()
            n = int(f.readline())
            f.readline()
            box = [list(map(float, f.readline().split())) for _ in range(3)]
            f.readline()
            rows = np.array([list(map(float, f.readline().split())) for _ in range(n)]) if n else np.zeros((0, 3))
            yield step, box, rows


I = float(sys.argv[3])
xs = {k: [] for k in ["Sliding", "ContactPoint", "CentresTangential", "Centres"]}
xs_ind = {k: [] for k in xs}
prof_z, prof_vx = [], []
for (s1, box, pr), (s2, _, at) in zip(frames(sys.argv[1]), frames(sys.argv[2])):
    assert s1 == s2
    L = np.array([box[0][1] - box[0][0], box[1][1] - box[1][0]])
    prof_z.append(at[:, 4])
    prof_vx.append(at[:, 5])
    idx = {int(i): k for k, i in enumerate(at[:, 0])}
    a = np.array([idx[int(i)] for i in pr[:, 1]])
    b = np.array([idx[int(i)] for i in pr[:, 2]])
    ra, rb = at[a, 1], at[b, 1]
    dx = at[a, 2:5] - at[b, 2:5]
    dx[:, :2] -= L * np.round(dx[:, :2] / L)
    r = np.linalg.norm(dx, axis=1)
    delta = ra + rb - r
    ok = delta > 0
    n = dx / r[:, None]
    vr = at[a, 5:8] - at[b, 5:8]
    vn = np.sum(vr * n, axis=1)
    la, lb = ra - 0.5 * delta, rb - 0.5 * delta
    w = la[:, None] * at[a, 8:11] + lb[:, None] * at[b, 8:11]
    vt = vr - vn[:, None] * n - np.cross(w, n)
    rstar = ra * rb / (ra + rb)
    fn = 4.0 / 3.0 * ESTAR * np.sqrt(rstar * np.clip(delta, 0, None)) * np.clip(delta, 0, None)
    vt2 = np.sum(vt * vt, axis=1)
    vr2 = np.sum(vr * vr, axis=1)
    speeds = {"Sliding": np.sqrt(vt2), "ContactPoint": np.sqrt(vt2 + vn ** 2),
              "CentresTangential": np.sqrt(np.clip(vr2 - vn ** 2, 0, None)), "Centres": np.sqrt(vr2)}
    for k, v in speeds.items():
        xs[k].append((v * D * D * np.sqrt(RHO * P) / fn)[ok])
        xs_ind[k].append((v[ok], fn[ok]))

edges = 10 ** (-9 + np.arange(121) / 10)
centres = np.sqrt(edges[:-1] * edges[1:])


def s2(x, al, be, xm):
    u = x / xm
    return al / xm * u / (1 + u ** be)


def nelder_mead(f, x0, step=0.3, iters=2000):
    sim = [np.array(x0, float)] + [np.array(x0, float) + step * np.eye(3)[i] for i in range(3)]
    val = [f(p) for p in sim]
    for _ in range(iters):
        o = np.argsort(val)
        sim = [sim[i] for i in o]
        val = [val[i] for i in o]
        if abs(val[3] - val[0]) < 1e-12 * (1 + abs(val[0])):
            break
        c = sum(sim[:3]) / 3
        xr = c - (sim[3] - c)
        fr = f(xr)
        if fr < val[0]:
            xe = c - 2 * (sim[3] - c)
            fe = f(xe)
            sim[3], val[3] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < val[2]:
            sim[3], val[3] = xr, fr
        else:
            xc = c + 0.5 * (sim[3] - c)
            fc = f(xc)
            if fc < val[3]:
                sim[3], val[3] = xc, fc
            else:
                sim = [sim[0]] + [sim[0] + 0.5 * (p - sim[0]) for p in sim[1:]]
                val = [val[0]] + [f(p) for p in sim[1:]]
    return sim[int(np.argmin(val))]


rng = np.random.default_rng(1)
for k, lst in list(xs_ind.items()):
    v = np.concatenate([a for a, _ in lst])
    f = np.concatenate([b for _, b in lst])
    xs[k + " (V, F_n independent)"] = [v * D * D * np.sqrt(RHO * P) / rng.permutation(f)]
# I measured as in sweep_dem::shear: slope of <v_x>(z) of the flowing grains away from the
# layer's edges (1 d inside the extreme grain centres).
z, vx = np.concatenate(prof_z), np.concatenate(prof_vx)
inner = (z > z.min() + D) & (z < z.max() - D)
slope = np.polyfit(z[inner], vx[inner], 1)[0]
i_meas = slope * D / np.sqrt(P / RHO)
print(f"LAMMPS, mu_p = 0.5, I = {I} requested, {i_meas:.3f} from the velocity profile; snapshots: {len(xs['Sliding'])}")
I = i_meas
for k, lst in xs.items():
    x = np.concatenate(lst)
    h, _ = np.histogram(x, bins=edges)
    tot = len(x)
    keep = h >= 20
    dens = h / (tot * np.diff(edges))
    px, pl = centres[keep], np.log(dens[keep])
    xm0 = px[np.argmax(pl + np.log(px))]

    def cost(q):
        al, be, xm = np.exp(q)
        if not 1 <= be <= 10:
            return 1e30
        return float(np.sum((np.log(s2(px, al, be, xm)) - pl) ** 2))

    al, be, xm = np.exp(nelder_mead(cost, [np.log(0.55), np.log(2.65), np.log(xm0)]))
    print(f"{k:40s} contacts {tot:6d}  fit alpha {al:.2f} beta {be:.2f} F {xm:.2e} F/sqrt(I_meas) {xm / np.sqrt(I):.4f}  "
          f"mode {centres[np.argmax(h)]:.1e}  median {np.median(x):.1e}")

