//! The pair-force loop: the contact law of `contact.rs` (Hertz normal force, damping from the
//! restitution coefficient, Mindlin spring with history and Coulomb cap, μ_p per contact) on
//! every listed pair, written once over `N` lanes.
//!
//! Why lanes: the loop is most of a step's time (`docs/dem.md`, "Performance"), and each
//! touching pair is a chain of square roots and divisions that scalar code issues one at a
//! time. The list is cut into chunks of four pairs computed side by side, written once over the
//! lane interface of `lanes.rs`: in AVX2 registers (`A4`) when the CPU has AVX2, checked at run
//! time, else in portable arrays (`V<4>`); the last `len % 4` pairs take the same code with one
//! lane (`V<1>`).
//!
//! Why the results do not depend on the chunking, to the bit: every lane performs the same
//! IEEE operations in the same order as the one-lane code (no fused multiply-add: Rust never
//! contracts `a * b + c`), branches become selects between values both computed the same
//! way, and the forces are scattered into the grains one pair at a time in list order after
//! each chunk, exactly as the scalar loop did. `tests` below check chunked = one-lane bit for
//! bit on contacts that exercise every branch.

use std::array::from_fn;

#[cfg(target_arch = "x86_64")]
use super::lanes::A4;
use super::lanes::{cross, dot, min_image, scale, select3, Lanes, Mask, V};
use super::{Domain, ForceTorque, Geom, PairAux, NONE};
use crate::contact::{ContactFriction, ContactLaw};
use crate::error::DemError;

/// K per-pair numbers stored four pairs to a block, one row per number (pairs 4b … 4b + 3 in
/// block b): a chunk of the force loop loads or stores each number of its four pairs as one
/// vector instead of gathering it lane by lane.
#[derive(Clone, Debug, Default)]
pub(super) struct PairLanes<const K: usize> {
    blocks: Vec<[[f64; 4]; K]>,
}

impl<const K: usize> PairLanes<K> {
    /// Room for `np` pairs, all zero.
    pub(super) fn resize(&mut self, np: usize) {
        self.blocks.clear();
        self.blocks.resize(np.div_ceil(4), [[0.0; 4]; K]);
    }
    #[inline(always)]
    pub(super) fn get(&self, p: usize) -> [f64; K] {
        let b = &self.blocks[p / 4];
        from_fn(|c| b[c][p % 4])
    }
    #[inline(always)]
    pub(super) fn set(&mut self, p: usize, v: [f64; K]) {
        let b = &mut self.blocks[p / 4];
        for c in 0..K {
            b[c][p % 4] = v[c];
        }
    }
    /// Pairs `p0 .. p0 + N` as K lane vectors (one block's rows when N = 4 and p0 is a
    /// multiple of 4, as in every chunk).
    #[inline(always)]
    fn load<const N: usize, L: Lanes<N>>(&self, p0: usize) -> [L; K] {
        if N == 4 && p0.is_multiple_of(4) {
            let b = &self.blocks[p0 / 4];
            // (`l % 4` is `l` here; it only lets the branch type-check for N ≠ 4.)
            from_fn(|c| L::from_array(from_fn(|l| b[c][l % 4])))
        } else {
            let rows: [[f64; K]; N] = from_fn(|l| self.get(p0 + l));
            from_fn(|c| L::from_array(from_fn(|l| rows[l][c])))
        }
    }
    #[inline(always)]
    fn store<const N: usize, L: Lanes<N>>(&mut self, p0: usize, v: [L; K]) {
        let rows: [[f64; N]; K] = v.map(L::to_array);
        if N == 4 && p0.is_multiple_of(4) {
            let b = &mut self.blocks[p0 / 4];
            // (`l % N` is `l` here; it only lets the branch type-check for N ≠ 4.)
            for c in 0..K {
                b[c] = from_fn(|l| rows[c][l % N]);
            }
        } else {
            for l in 0..N {
                self.set(p0 + l, from_fn(|c| rows[c][l]));
            }
        }
    }
}

/// One touch flag per pair, four pairs to a byte (bit l of byte b: pair 4b + l): a chunk of
/// the force loop reads or writes its four flags as one byte.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct TouchFlags {
    bytes: Vec<u8>,
    len: usize,
}

impl TouchFlags {
    pub(super) fn clear(&mut self) {
        self.bytes.clear();
        self.len = 0;
    }
    pub(super) fn push(&mut self, touching: bool) {
        if self.len.is_multiple_of(4) {
            self.bytes.push(0);
        }
        self.bytes[self.len / 4] |= u8::from(touching) << (self.len % 4);
        self.len += 1;
    }
    #[inline(always)]
    pub(super) fn get(&self, p: usize) -> bool {
        debug_assert!(p < self.len);
        self.bytes[p / 4] >> (p % 4) & 1 != 0
    }
    #[inline(always)]
    fn set(&mut self, p: usize, touching: bool) {
        let (b, bit) = (&mut self.bytes[p / 4], 1u8 << (p % 4));
        *b = if touching { *b | bit } else { *b & !bit };
    }
    /// The four flags of chunk `c` (pairs 4c .. 4c + 3) as bits.
    #[inline(always)]
    fn chunk(&self, c: usize) -> u32 {
        u32::from(self.bytes[c])
    }
    #[inline(always)]
    fn set_chunk(&mut self, c: usize, bits: u32) {
        self.bytes[c] = bits as u8;
    }
}

/// √(|ξ|²/|q|²), the factor that restores the spring's length after its projection q onto the
/// new tangent plane, given `xn2` = (ξ·n)² = |ξ|² − |q|². The plane turns by ~10⁻³ rad per
/// step, so ε = xn2/|q|² is ~10⁻⁶ and √(1 + ε) is its Taylor series to ε³ (truncation
/// < 5ε⁴/128 < 4·10⁻¹⁸ for ε < 10⁻⁴): one division instead of a division and a square root,
/// in a loop bound by those two (`docs/dem.md`, "Performance"). Larger turns take the exact
/// form; its square root is computed only when one of the `active` lanes needs it.
#[inline(always)]
fn spring_rescale<const N: usize, L: Lanes<N>>(xi_len2: L, q2: L, xn2: L, active: L::Mask) -> L {
    let eps = xn2 / q2;
    let small = eps.lt(L::splat(1e-4));
    let series =
        L::splat(1.0) + eps * (L::splat(0.5) + eps * (L::splat(-0.125) + eps * L::splat(0.0625)));
    if active.and(small.not()).any() {
        small.select(series, (xi_len2 / q2).sqrt())
    } else {
        series
    }
}

/// The constants of one call of the loop.
#[derive(Clone, Copy)]
struct Params {
    /// (4/3) E* (Pa): k_n = (4/3) E* a.
    e4: f64,
    /// 8 G* (Pa): k_t = 8 G* a.
    g8: f64,
    /// Damping prefactor c of η_n = c √(m* k_n).
    c_damp: f64,
    /// η_t / η_n.
    xt: f64,
    /// Pull-off force F_c (N).
    f_c: f64,
    /// `ContactFriction::mu_p_min` of the law.
    mu_min: f64,
    /// `ContactFriction::varies` of the law: when false μ_p = `mu_min` everywhere.
    mu_varies: bool,
    dt: f64,
    max_overlap: f64,
    lx: f64,
    ly: f64,
    step: u64,
    record: bool,
    /// Chunks whose smallest gap at the rebuild exceeds this (m) are apart and untouched since
    /// (see `run_chunks`).
    skip_gap: f64,
}

/// What the loop reads: the grains (owned and ghosts) and the pair list.
struct Grains<'a> {
    pos: &'a [[f64; 3]],
    vel: &'a [[f64; 3]],
    omg: &'a [[f64; 3]],
    id: &'a [u32],
    pair_ab: &'a [[u32; 2]],
    pair_geo: &'a PairLanes<5>,
    pair_tgt: &'a [[u32; 2]],
    /// Per chunk of four pairs, its smallest gap at the rebuild (`Domain::chunk_gap`); may be
    /// empty (no chunk passed over).
    chunk_gap: &'a [f64],
}

/// What the loop writes: the springs, the touch flags, the recorded contact quantities, the
/// owned grains' force and torque sums, the first error.
struct Sums<'a> {
    pair_xi: &'a mut PairLanes<3>,
    pair_touch: &'a mut TouchFlags,
    pair_aux: &'a mut [PairAux],
    ft: &'a mut [ForceTorque],
    err: &'a mut Option<DemError>,
}

/// Adds a pair's force and torque terms to a grain's sums: each of the six components gets one
/// addition, as six scalar additions would (written so that the compiler adds them as vectors).
#[inline(always)]
fn accumulate(sum: &mut ForceTorque, terms: [f64; 6]) {
    for c in 0..6 {
        sum.0[c] += terms[c];
    }
}

impl Domain {
    /// The contact law on every listed pair (see `contact.rs` and `docs/dem.md`).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn pair_forces<F: ContactFriction>(
        &mut self,
        law: &ContactLaw,
        friction: &F,
        geom: &Geom,
        dt: f64,
        max_overlap: f64,
        step: u64,
        record: bool,
        approach_bound: f64,
    ) {
        let k = Params {
            e4: 4.0 / 3.0 * law.e_star,
            g8: 8.0 * law.g_star,
            c_damp: law.damping,
            xt: law.tangential_damping_ratio,
            f_c: law.pull_off,
            mu_min: friction.mu_p_min(),
            mu_varies: friction.varies(),
            dt,
            max_overlap,
            lx: geom.lx,
            ly: geom.ly,
            step,
            record,
            // The margin covers the rounding of the gaps and of the bound (~10⁻¹⁶ relative of
            // ~10⁻³ m) by six orders of magnitude.
            skip_gap: approach_bound + 1e-9 * geom.skin,
        };
        // Forces are scattered straight into the owned grains' sums, pair by pair in the list's
        // order (see `build_pairs`), which fixes each grain's order of summation. The sums are
        // zero here: new grains start at zero, and `drift` zeroes each sum once it has used it.
        debug_assert!(self.ft[..self.n_owned]
            .iter()
            .all(|s| s.0.iter().all(|&c| c == 0.0)));
        let (grains, mut sums) = self.split_for_pairs();
        let passed_over = run(&k, friction, &grains, &mut sums);
        self.chunks_passed_over += passed_over;
    }

    fn split_for_pairs(&mut self) -> (Grains<'_>, Sums<'_>) {
        (
            Grains {
                pos: &self.pos,
                vel: &self.vel,
                omg: &self.omg,
                id: &self.id,
                pair_ab: &self.pair_ab,
                pair_geo: &self.pair_geo,
                pair_tgt: &self.pair_tgt,
                chunk_gap: &self.chunk_gap,
            },
            Sums {
                pair_xi: &mut self.pair_xi,
                pair_touch: &mut self.pair_touch,
                pair_aux: &mut self.pair_aux,
                ft: &mut self.ft,
                err: &mut self.err,
            },
        )
    }
}

/// Chunks of four lanes: in AVX2 registers when the CPU has AVX2, else portable (the same
/// operations either way, so the same bits).
/// Returns the number of chunks passed over.
fn run<F: ContactFriction>(k: &Params, friction: &F, g: &Grains, s: &mut Sums) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `run_avx2` only needs the AVX2 instructions, present on this CPU (checked
        // on the line above).
        return unsafe { run_avx2(k, friction, g, s) };
    }
    run_chunks::<4, V<4>, F>(k, friction, g, s)
}

/// The only place `A4` lane vectors are made (see `lanes.rs`, module `avx2`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_avx2<F: ContactFriction>(k: &Params, friction: &F, g: &Grains, s: &mut Sums) -> u64 {
    run_chunks::<4, A4, F>(k, friction, g, s)
}

/// Chunks of `N` pairs in lanes `L`, then the remaining pairs one at a time.
#[inline(always)]
fn run_chunks<const N: usize, L: Lanes<N>, F: ContactFriction>(
    k: &Params,
    friction: &F,
    g: &Grains,
    s: &mut Sums,
) -> u64 {
    let np = g.pair_ab.len();
    // One length for the three arrays the loop gathers from: each index is then checked
    // once, not once per array.
    let n = g.pos.len();
    let g = &Grains {
        vel: &g.vel[..n],
        omg: &g.omg[..n],
        ..*g
    };
    let mut p = 0;
    let mut passed_over = 0;
    while p + N <= np {
        // A chunk whose smallest gap at the rebuild exceeds the largest approach since has
        // not touched since: its flags are false and its springs zero (as the rebuild left
        // them), exactly what computing it would find and write. Passing over it changes no
        // bit.
        if N == 4 && g.chunk_gap.get(p / 4).is_some_and(|&gap| gap > k.skip_gap) {
            p += N;
            passed_over += 1;
            continue;
        }
        chunk::<N, L, F>(p, k, friction, g, s);
        p += N;
    }
    while p < np {
        chunk::<1, V<1>, F>(p, k, friction, g, s);
        p += 1;
    }
    passed_over
}

/// Pairs `p0 .. p0 + N`.
#[inline(always)]
fn chunk<const N: usize, L: Lanes<N>, F: ContactFriction>(
    p0: usize,
    k: &Params,
    friction: &F,
    g: &Grains,
    s: &mut Sums,
) {
    let ab: [[u32; 2]; N] = from_fn(|l| g.pair_ab[p0 + l]);
    let ia: [usize; N] = from_fn(|l| ab[l][0] as usize);
    let ib: [usize; N] = from_fn(|l| ab[l][1] as usize);
    let pa = L::gather3(g.pos, &ia);
    let pb = L::gather3(g.pos, &ib);
    let d = [
        min_image(pa[0] - pb[0], k.lx, 0.5 * k.lx),
        min_image(pa[1] - pb[1], k.ly, 0.5 * k.ly),
        pa[2] - pb[2],
    ];
    let r2 = dot(d, d);
    let [rs, r_star, m_star, ra, rb] = g.pair_geo.load::<N, L>(p0);
    let touch = r2.lt(rs * rs);
    let touch_bits = touch.bits();
    // Whole chunks read and write their four flags as one byte (`N` = 4 only ever runs on
    // chunks that start at a multiple of four).
    let whole = N == 4 && p0.is_multiple_of(4);
    if touch_bits == 0 {
        // A pair that did not touch at the last evaluation already has a zero spring (the
        // list is built with each pair's touch flag at the build's positions).
        let was = if whole {
            s.pair_touch.chunk(p0 / 4)
        } else {
            (0..N).fold(0, |b, l| b | (u32::from(s.pair_touch.get(p0 + l)) << l))
        };
        if was != 0 {
            for l in 0..N {
                if was >> l & 1 != 0 {
                    s.pair_touch.set(p0 + l, false);
                    s.pair_xi.set(p0 + l, [0.0; 3]);
                }
            }
        }
        return;
    }
    // Lanes that do not touch compute garbage (a negative overlap gives NaN) that is never
    // stored; the tests on lanes below are restricted to touching lanes.
    let r = r2.sqrt();
    let inv_r = L::splat(1.0) / r;
    let n = scale(d, inv_r);
    let delta = rs - r;
    let r_min = ra.lt(rb).select(ra, rb);
    let limit = L::splat(k.max_overlap * 2.0) * r_min;
    if s.err.is_none() && touch.and(delta.gt(limit)).any() {
        let (delta, limit, r_min) = (delta.to_array(), limit.to_array(), r_min.to_array());
        for l in 0..N {
            if touch_bits >> l & 1 != 0 && delta[l] > limit[l] && s.err.is_none() {
                *s.err = Some(DemError::RunawayOverlap {
                    particle: g.id[ia[l]],
                    partner: g.id[ib[l]],
                    step: k.step,
                    overlap_over_d: delta[l] / (2.0 * r_min[l]),
                    limit: k.max_overlap,
                });
            }
        }
    }
    let ac = (r_star * delta).sqrt();
    let kn = L::splat(k.e4) * ac;
    let f_ne = kn * delta;
    let va = L::gather3(g.vel, &ia);
    let vb = L::gather3(g.vel, &ib);
    let vr = [va[0] - vb[0], va[1] - vb[1], va[2] - vb[2]];
    // v_n < 0 on approach (n points from b to a).
    let vn = dot(vr, n);
    let eta = L::splat(k.c_damp) * (m_star * kn).sqrt();
    // Damped normal force, never attractive (LAMMPS `limit_damping`).
    let f_damped = f_ne - eta * vn;
    let zero = L::splat(0.0);
    let f_ntot = f_damped.gt(zero).select(f_damped, zero);
    let half_delta = L::splat(0.5) * delta;
    let la = ra - half_delta;
    let lb = rb - half_delta;
    let wa = L::gather3(g.omg, &ia);
    let wb = L::gather3(g.omg, &ib);
    let wsum = [
        la * wa[0] + lb * wb[0],
        la * wa[1] + lb * wb[1],
        la * wa[2] + lb * wb[2],
    ];
    let wxn = cross(wsum, n);
    let vt = [
        vr[0] - vn * n[0] - wxn[0],
        vr[1] - vn * n[1] - wxn[1],
        vr[2] - vn * n[2] - wxn[2],
    ];
    // Mindlin spring: rotate the stored displacement into the tangent plane, keep its length,
    // then add the tangential displacement of this step.
    let xi0 = s.pair_xi.load::<N, L>(p0);
    let xi_len2 = dot(xi0, xi0);
    let xn = dot(xi0, n);
    let q = [xi0[0] - xn * n[0], xi0[1] - xn * n[1], xi0[2] - xn * n[2]];
    let q2 = dot(q, q);
    let has_spring = touch.and(xi_len2.gt(zero));
    let turned = has_spring.and(q2.gt(zero));
    let mut xi = xi0;
    if turned.any() {
        let factor = spring_rescale(xi_len2, q2, xn * xn, turned);
        let q = select3::<N, L>(turned, scale(q, factor), q);
        xi = select3::<N, L>(has_spring, q, xi0);
    }
    let dt = L::splat(k.dt);
    xi = [xi[0] + vt[0] * dt, xi[1] + vt[1] * dt, xi[2] + vt[2] * dt];
    let kt = L::splat(k.g8) * ac;
    let eta_t = L::splat(k.xt) * eta;
    let mut ft = [
        -kt * xi[0] - eta_t * vt[0],
        -kt * xi[1] - eta_t * vt[1],
        -kt * xi[2] - eta_t * vt[2],
    ];
    let ft2 = dot(ft, ft);
    // μ_p is needed only when the spring force could exceed the smallest cap the law can give
    // (or to record it): below μ_p,min F_n the contact sticks whatever μ_p is, so the coated
    // law's power is skipped — the result is the same to the bit.
    let cap_min = L::splat(k.mu_min) * f_ntot;
    let need_mu = if k.record {
        touch
    } else if k.mu_varies {
        touch.and(ft2.gt(cap_min * cap_min))
    } else {
        L::Mask::none()
    };
    let mut mu = L::splat(k.mu_min);
    let mut vt_mag = zero;
    if need_mu.any() {
        // All lanes at once (garbage in the lanes that do not need it, selected away).
        let speed = dot(vt, vt).sqrt();
        let law = L::from_array(friction.mu_p_lanes(speed.to_array(), f_ne.to_array()));
        mu = need_mu.select(law, mu);
        vt_mag = need_mu.select(speed, vt_mag);
    }
    let cap = mu * f_ntot;
    let slides = touch.and(ft2.gt(cap * cap));
    if slides.any() {
        // Coulomb cap (ft2 > cap² ≥ 0 in these lanes); the spring is reset to the capped
        // force where k_t > 0.
        let capped = scale(ft, cap / ft2.sqrt());
        let ik = -(L::splat(1.0) / kt);
        let reset = [
            (capped[0] + eta_t * vt[0]) * ik,
            (capped[1] + eta_t * vt[1]) * ik,
            (capped[2] + eta_t * vt[2]) * ik,
        ];
        ft = select3::<N, L>(slides, capped, ft);
        xi = select3::<N, L>(slides.and(kt.gt(zero)), reset, xi);
    }
    let fn_all = f_ntot - L::splat(k.f_c);
    let f = [
        fn_all * n[0] + ft[0],
        fn_all * n[1] + ft[1],
        fn_all * n[2] + ft[2],
    ];
    let nxf = cross(n, ft);
    // Sums updated by adding negated terms: x − y is x + (−y) exactly in IEEE arithmetic.
    let ta = scale(nxf, la);
    let tb = scale(nxf, lb);
    let rows_a = L::rows6([f[0], f[1], f[2], -ta[0], -ta[1], -ta[2]]);
    let rows_b = L::rows6([-f[0], -f[1], -f[2], -tb[0], -tb[1], -tb[2]]);
    // The springs of the chunk's four pairs in one go: zero where a pair does not touch.
    s.pair_xi
        .store::<N, L>(p0, select3::<N, L>(touch, xi, [zero; 3]));
    if whole {
        s.pair_touch.set_chunk(p0 / 4, touch_bits);
    } else {
        for l in 0..N {
            s.pair_touch.set(p0 + l, touch_bits >> l & 1 != 0);
        }
    }
    for l in 0..N {
        let p = p0 + l;
        if touch_bits >> l & 1 == 0 {
            continue;
        }
        let [ta, tb] = g.pair_tgt[p];
        if ta != NONE {
            accumulate(&mut s.ft[ta as usize], rows_a[l]);
        }
        if tb != NONE {
            accumulate(&mut s.ft[tb as usize], rows_b[l]);
        }
        if k.record {
            s.pair_aux[p] = PairAux {
                mu_p: mu.to_array()[l],
                sliding_speed: vt_mag.to_array()[l],
                normal_force: f_ne.to_array()[l],
                overlap: delta.to_array()[l],
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::lanes::M;
    use super::*;
    use crate::contact::{CoatedFriction, ConstantFriction, Material};
    use crate::rng::SplitMix64;

    /// The series branch agrees with the exact √(|ξ|²/|q|²) to a few ulps over the angles a
    /// step turns a contact plane by (10⁻⁷ … 10⁻² rad), and the exact branch takes over above.
    #[test]
    fn spring_rescale_matches_the_exact_factor() {
        let xi = [3.0e-6, -1.0e-6, 2.0e-7];
        let xi_len2: f64 = xi.iter().map(|x| x * x).sum();
        let factor = |q2: f64, xn2: f64| {
            spring_rescale::<1, V<1>>(V([xi_len2]), V([q2]), V([xn2]), M([-1])).0[0]
        };
        let mut worst: f64 = 0.0;
        for k in 0..=60 {
            let angle = 1e-7 * 10f64.powf(f64::from(k) / 10.0);
            // Normal tilted by `angle` towards ξ: the projection drops (ξ·n)².
            let xn2 = xi_len2 * angle.sin().powi(2);
            let q2 = xi_len2 - xn2;
            let exact = (xi_len2 / q2).sqrt();
            worst = worst.max(((factor(q2, xn2) - exact) / exact).abs());
        }
        assert!(worst < 4.0 * f64::EPSILON, "worst relative error {worst:e}");
        // A 45° turn (a contact re-forming after a rebuild) takes the exact form.
        assert_eq!(factor(0.5 * xi_len2, 0.5 * xi_len2), 2f64.sqrt());
    }

    /// Grains and a pair list that exercise every branch of the law: apart and touching
    /// pairs, springs absent, turned a little or a lot, sticking and sliding, ghosts (no
    /// target), periodic images across x and y.
    struct Fixture {
        pos: Vec<[f64; 3]>,
        vel: Vec<[f64; 3]>,
        omg: Vec<[f64; 3]>,
        rad: Vec<f64>,
        id: Vec<u32>,
        pair_ab: Vec<[u32; 2]>,
        pair_geo: Vec<[f64; 5]>,
        pair_tgt: Vec<[u32; 2]>,
        pair_xi: Vec<[f64; 3]>,
        pair_touch: Vec<bool>,
        n_owned: usize,
        params: Params,
    }

    const LX: f64 = 4e-3;

    fn fixture(seed: u64, record: bool) -> Fixture {
        let mut rng = SplitMix64::new(seed);
        let n = 70;
        let n_owned = 60;
        let mut f = Fixture {
            pos: Vec::new(),
            vel: Vec::new(),
            omg: Vec::new(),
            rad: Vec::new(),
            id: (0..n as u32).collect(),
            pair_ab: Vec::new(),
            pair_geo: Vec::new(),
            pair_tgt: Vec::new(),
            pair_xi: Vec::new(),
            pair_touch: Vec::new(),
            n_owned,
            params: Params {
                e4: 4.0 / 3.0 * Material::default().e_star(),
                g8: 8.0 * Material::default().g_star(),
                c_damp: 1.635,
                xt: 1.0,
                f_c: 0.0,
                mu_min: 0.0,
                mu_varies: true,
                dt: 2e-6,
                max_overlap: 0.05,
                lx: LX,
                ly: LX,
                step: 7,
                record,
                skip_gap: 0.0,
            },
        };
        for _ in 0..n {
            f.pos
                .push([rng.range(0.0, LX), rng.range(0.0, LX), rng.range(0.0, 2e-3)]);
            f.vel.push([0.0; 3].map(|_| rng.range(-0.05, 0.05)));
            f.omg.push([0.0; 3].map(|_| rng.range(-60.0, 60.0)));
            f.rad.push(rng.range(0.45e-3, 0.55e-3));
        }
        for a in 0..n {
            for b in a + 1..n {
                let mut d = [0.0; 3];
                for ax in 0..3 {
                    d[ax] = f.pos[a][ax] - f.pos[b][ax];
                    if ax < 2 {
                        d[ax] -= LX * (d[ax] / LX).round();
                    }
                }
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let rs = f.rad[a] + f.rad[b];
                // Overlaps up to ~4% of d, within the 5% guard.
                if r > rs + 0.2e-3 || r < rs - 0.04e-3 {
                    continue;
                }
                let tgt = |i: usize| if i < n_owned { i as u32 } else { NONE };
                f.pair_ab.push([a as u32, b as u32]);
                let (ra, rb) = (f.rad[a], f.rad[b]);
                f.pair_geo
                    .push([rs, ra * rb / rs, 4e-7 * rng.range(0.9, 1.1), ra, rb]);
                f.pair_tgt.push([tgt(a), tgt(b)]);
                // No spring, a spring nearly in the tangent plane, or one at a large angle;
                // the largest ones exceed the Coulomb cap.
                let size = [0.0, 1e-7, 1e-6, 1e-5][rng.next_u64() as usize % 4];
                let mut xi = [0.0; 3].map(|_| rng.range(-size, size));
                if rng.uniform() < 0.5 {
                    let nrm = [d[0] / r, d[1] / r, d[2] / r];
                    let xn = xi[0] * nrm[0] + xi[1] * nrm[1] + xi[2] * nrm[2];
                    for ax in 0..3 {
                        xi[ax] -= (1.0 - 1e-3) * xn * nrm[ax];
                    }
                }
                // As the engine leaves them: a pair that did not touch at the last
                // evaluation has no spring; half of those apart now have just separated
                // (they touched then and keep their spring until this evaluation).
                let touched = r < rs || rng.uniform() < 0.5;
                f.pair_xi.push(if touched { xi } else { [0.0; 3] });
                f.pair_touch.push(touched);
            }
        }
        f
    }

    type Out = (Vec<[f64; 3]>, Vec<bool>, Vec<PairAux>, Vec<ForceTorque>);

    fn forces<F: ContactFriction>(
        f: &Fixture,
        friction: &F,
        body: impl Fn(&Params, &F, &Grains, &mut Sums) -> u64,
    ) -> Out {
        let np = f.pair_ab.len();
        let lanes = |v: &[[f64; 3]]| {
            let mut l = PairLanes::<3>::default();
            l.resize(v.len());
            for (p, &x) in v.iter().enumerate() {
                l.set(p, x);
            }
            l
        };
        let mut xi = lanes(&f.pair_xi);
        let mut geo = PairLanes::<5>::default();
        geo.resize(np);
        for (p, &g) in f.pair_geo.iter().enumerate() {
            geo.set(p, g);
        }
        let mut touch = TouchFlags::default();
        f.pair_touch.iter().for_each(|&t| touch.push(t));
        let mut aux = vec![PairAux::default(); np];
        let mut ft = vec![ForceTorque::default(); f.n_owned];
        let mut err = None;
        let grains = Grains {
            pos: &f.pos,
            vel: &f.vel,
            omg: &f.omg,
            id: &f.id,
            pair_ab: &f.pair_ab,
            pair_geo: &geo,
            pair_tgt: &f.pair_tgt,
            chunk_gap: &[],
        };
        let mut sums = Sums {
            pair_xi: &mut xi,
            pair_touch: &mut touch,
            pair_aux: &mut aux,
            ft: &mut ft,
            err: &mut err,
        };
        let params = Params {
            mu_min: friction.mu_p_min(),
            mu_varies: friction.varies(),
            ..f.params
        };
        body(&params, friction, &grains, &mut sums);
        assert!(err.is_none(), "{err:?}");
        let xi = (0..np).map(|p| xi.get(p)).collect();
        let touch = (0..np).map(|p| touch.get(p)).collect();
        (xi, touch, aux, ft)
    }

    fn bits(o: &Out) -> Vec<u64> {
        let mut v = Vec::new();
        let push3 = |v: &mut Vec<u64>, a: &[[f64; 3]]| {
            v.extend(a.iter().flatten().map(|x| x.to_bits()));
        };
        push3(&mut v, &o.0);
        v.extend(o.1.iter().map(|&t| u64::from(t)));
        v.extend(
            o.2.iter().flat_map(|a| {
                [a.mu_p, a.sliding_speed, a.normal_force, a.overlap].map(f64::to_bits)
            }),
        );
        v.extend(o.3.iter().flat_map(|s| s.0.map(f64::to_bits)));
        v
    }

    fn check_chunking<F: ContactFriction>(friction: &F, record: bool) {
        for seed in 1..=4 {
            let f = fixture(seed, record);
            let one = forces(&f, friction, run_chunks::<1, V<1>, F>);
            let four = forces(&f, friction, run_chunks::<4, V<4>, F>);
            let dispatched = forces(&f, friction, run::<F>);
            let np = f.pair_ab.len();
            let touching = one.1.iter().filter(|&&t| t).count();
            let sliding = (0..np)
                .filter(|&p| one.1[p] && one.0[p] != f.pair_xi[p])
                .count();
            assert!(np > 40 && touching > 10 && touching < np, "{np} {touching}");
            assert!(sliding > 0);
            assert!(bits(&one) == bits(&four), "seed {seed}: four lanes differ");
            assert!(
                bits(&one) == bits(&dispatched),
                "seed {seed}: AVX2 path differs"
            );
            // Not a vacuous comparison: the springs and forces moved.
            assert!(one.3.iter().any(|s| s.force() != [0.0; 3]));
        }
    }

    /// Chunks of four (portable and AVX2 builds) give the one-lane results bit for bit.
    #[test]
    fn chunked_pair_loop_is_the_one_lane_loop_bit_for_bit() {
        check_chunking(&ConstantFriction(0.5), false);
        check_chunking(&ConstantFriction(0.5), true);
        let law = sweep_physics::FrictionLaw::new(0.5, 0.05, 0.9).unwrap();
        let coated = CoatedFriction::new(law, 5.0, 1e-3, 2500.0, 1e6).unwrap();
        check_chunking(&coated, false);
        check_chunking(&coated, true);
    }
}
