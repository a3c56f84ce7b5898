//! Lane vectors for the pair loop (`kernel.rs`): `N` doubles computed side by side, and the
//! masks that select between them.
//!
//! Two implementations of one interface ([`Lanes`], [`Mask`]):
//! * [`V<N>`], portable arrays that the compiler vectorises as it can: the one-lane reference
//!   (`V<1>`, also the loop's tail) and the four-lane loop on CPUs without AVX2;
//! * [`A4`] (x86-64), four lanes in one 256-bit AVX2 register, with masks kept in vector
//!   registers. Written with the CPU's instructions because the portable form, compiled for
//!   AVX2, moved every comparison's result through scalar registers and the stack (a mask was
//!   four `i64`s to the compiler) and spilled around it.
//!
//! Why the bits do not depend on the implementation: every operation here is one IEEE
//! operation per lane (add, subtract, multiply, divide, square root: correctly rounded in
//! either form; no fused multiply-add), comparisons are ordered and false on NaN in both, and
//! selects move bits. `kernel::tests` check the two against each other bit for bit.

use std::array::from_fn;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// `N` doubles, each operation lane-wise.
pub(super) trait Lanes<const N: usize>:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    type Mask: Mask<N, Self>;
    fn splat(x: f64) -> Self;
    fn from_array(a: [f64; N]) -> Self;
    fn to_array(self) -> [f64; N];
    fn sqrt(self) -> Self;
    /// Lane-wise `self < o` (false where either is NaN).
    fn lt(self, o: Self) -> Self::Mask;
    /// Lane-wise `self > o` (false where either is NaN).
    fn gt(self, o: Self) -> Self::Mask;
    /// The 3-vectors `src[idx[l]]` as three lane vectors (x, y, z).
    #[inline(always)]
    fn gather3(src: &[[f64; 3]], idx: &[usize; N]) -> [Self; 3] {
        let rows: [[f64; 3]; N] = from_fn(|l| src[idx[l]]);
        from_fn(|c| Self::from_array(from_fn(|l| rows[l][c])))
    }
    /// `N` rows of four numbers as four lane vectors, lane `l` holding row `l`.
    #[inline(always)]
    fn transpose4(rows: [[f64; 4]; N]) -> [Self; 4] {
        from_fn(|c| Self::from_array(from_fn(|l| rows[l][c])))
    }
    /// Six lane vectors as `N` rows of six numbers, row `l` holding lane `l`: a pair's six
    /// force and torque terms, to be added into a grain's sums.
    #[inline(always)]
    fn rows6(c: [Self; 6]) -> [[f64; 6]; N] {
        let c = c.map(Self::to_array);
        from_fn(|l| from_fn(|k| c[k][l]))
    }
}

/// `N` lane conditions.
pub(super) trait Mask<const N: usize, L>: Copy {
    /// All lanes false.
    fn none() -> Self;
    fn any(self) -> bool;
    fn and(self, o: Self) -> Self;
    fn not(self) -> Self;
    /// Lane-wise `if self { a } else { b }`.
    fn select(self, a: L, b: L) -> L;
    /// Bit `l` set where lane `l` is true.
    fn bits(self) -> u32;
}

pub(super) type V3<L> = [L; 3];

#[inline(always)]
pub(super) fn select3<const N: usize, L: Lanes<N>>(m: L::Mask, a: V3<L>, b: V3<L>) -> V3<L> {
    [
        m.select(a[0], b[0]),
        m.select(a[1], b[1]),
        m.select(a[2], b[2]),
    ]
}

#[inline(always)]
pub(super) fn dot<const N: usize, L: Lanes<N>>(a: V3<L>, b: V3<L>) -> L {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub(super) fn cross<const N: usize, L: Lanes<N>>(a: V3<L>, b: V3<L>) -> V3<L> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
pub(super) fn scale<const N: usize, L: Lanes<N>>(a: V3<L>, s: L) -> V3<L> {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Minimum image along one periodic axis of length `len` (`half` = 0.5 len): the same two
/// tests, and the same results, as `Geom::min_image`.
#[inline(always)]
pub(super) fn min_image<const N: usize, L: Lanes<N>>(d: L, len: f64, half: f64) -> L {
    let above = d.gt(L::splat(half));
    let below = d.lt(L::splat(-half));
    above.select(d - L::splat(len), below.select(d + L::splat(len), d))
}

/// Portable lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct V<const N: usize>(pub(super) [f64; N]);

/// Portable masks: each lane all ones (true) or all zeros (false), the layout of a vector
/// comparison's result.
#[derive(Clone, Copy, Debug)]
pub(super) struct M<const N: usize>(pub(super) [i64; N]);

#[inline(always)]
fn lane_mask(b: bool) -> i64 {
    -i64::from(b)
}

macro_rules! lanewise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for V<N> {
            type Output = V<N>;
            #[inline(always)]
            fn $f(self, o: V<N>) -> V<N> {
                V(from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl<const N: usize> Neg for V<N> {
    type Output = V<N>;
    #[inline(always)]
    fn neg(self) -> V<N> {
        V(from_fn(|l| -self.0[l]))
    }
}

impl<const N: usize> Lanes<N> for V<N> {
    type Mask = M<N>;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        V([x; N])
    }
    #[inline(always)]
    fn from_array(a: [f64; N]) -> Self {
        V(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; N] {
        self.0
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        V(from_fn(|l| self.0[l].sqrt()))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> M<N> {
        M(from_fn(|l| lane_mask(self.0[l] < o.0[l])))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> M<N> {
        M(from_fn(|l| lane_mask(self.0[l] > o.0[l])))
    }
}

impl<const N: usize> Mask<N, V<N>> for M<N> {
    #[inline(always)]
    fn none() -> Self {
        M([0; N])
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.0.iter().fold(0, |a, &b| a | b) != 0
    }
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        M(from_fn(|l| self.0[l] & o.0[l]))
    }
    #[inline(always)]
    fn not(self) -> Self {
        M(from_fn(|l| !self.0[l]))
    }
    #[inline(always)]
    fn select(self, a: V<N>, b: V<N>) -> V<N> {
        V(from_fn(|l| if self.0[l] != 0 { a.0[l] } else { b.0[l] }))
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        (0..N).fold(0, |b, l| b | (u32::from(self.0[l] != 0) << l))
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use avx2::A4;

/// Four lanes in AVX2 registers.
///
/// Safety: every method executes AVX instructions, so a value of these types may only be
/// created on a CPU that has AVX2. They are private to the engine and created only inside
/// `kernel::run_avx2`, which is entered after `is_x86_feature_detected!("avx2")`. The methods
/// are `#[inline(always)]`, so they are compiled inside that function, with its features.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Lanes, Mask};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    #[derive(Clone, Copy, Debug)]
    pub(in crate::engine) struct A4(__m256d);

    #[derive(Clone, Copy, Debug)]
    pub(in crate::engine) struct A4Mask(__m256d);

    macro_rules! op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for A4 {
                type Output = A4;
                #[inline(always)]
                fn $f(self, o: A4) -> A4 {
                    // SAFETY: see the module docs (AVX2 is present wherever an A4 exists).
                    A4(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    op!(Add, add, _mm256_add_pd);
    op!(Sub, sub, _mm256_sub_pd);
    op!(Mul, mul, _mm256_mul_pd);
    op!(Div, div, _mm256_div_pd);

    impl Neg for A4 {
        type Output = A4;
        /// Flips the sign bit, as scalar negation does (NaN payloads included).
        #[inline(always)]
        fn neg(self) -> A4 {
            // SAFETY: see the module docs.
            A4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Lanes<4> for A4 {
        type Mask = A4Mask;
        #[inline(always)]
        fn splat(x: f64) -> Self {
            // SAFETY: see the module docs.
            A4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn from_array(a: [f64; 4]) -> Self {
            // SAFETY: see the module docs; `a` holds four doubles.
            A4(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            let mut a = [0.0; 4];
            // SAFETY: see the module docs; `a` has room for four doubles.
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: see the module docs.
            A4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> A4Mask {
            // SAFETY: see the module docs. Ordered, non-signalling: false on NaN, as `<`.
            A4Mask(unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> A4Mask {
            // SAFETY: as `lt`.
            A4Mask(unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) })
        }
        /// Each row's (x, y) as one 16-byte load and z as one 8-byte load, interleaved into
        /// lanes by unpacks; the indices are bounds-checked once each.
        #[inline(always)]
        fn gather3(src: &[[f64; 3]], idx: &[usize; 4]) -> [Self; 3] {
            let r = [&src[idx[0]], &src[idx[1]], &src[idx[2]], &src[idx[3]]];
            // SAFETY: see the module docs; each `r[l]` is a reference to three doubles.
            unsafe {
                let xy: [__m128d; 4] = std::array::from_fn(|l| _mm_loadu_pd(r[l].as_ptr()));
                let z01 = _mm_loadh_pd(_mm_load_sd(&r[0][2]), &r[1][2]);
                let z23 = _mm_loadh_pd(_mm_load_sd(&r[2][2]), &r[3][2]);
                let x01 = _mm_unpacklo_pd(xy[0], xy[1]);
                let x23 = _mm_unpacklo_pd(xy[2], xy[3]);
                let y01 = _mm_unpackhi_pd(xy[0], xy[1]);
                let y23 = _mm_unpackhi_pd(xy[2], xy[3]);
                [
                    A4(_mm256_set_m128d(x23, x01)),
                    A4(_mm256_set_m128d(y23, y01)),
                    A4(_mm256_set_m128d(z23, z01)),
                ]
            }
        }
        #[inline(always)]
        fn rows6(c: [Self; 6]) -> [[f64; 6]; 4] {
            rows6(c)
        }
        /// One 32-byte load per row, then the 4×4 transpose by unpacks and 128-bit permutes.
        #[inline(always)]
        fn transpose4(rows: [[f64; 4]; 4]) -> [Self; 4] {
            // SAFETY: see the module docs; each row holds four doubles.
            unsafe {
                let r: [__m256d; 4] = std::array::from_fn(|l| _mm256_loadu_pd(rows[l].as_ptr()));
                let t0 = _mm256_unpacklo_pd(r[0], r[1]);
                let t1 = _mm256_unpackhi_pd(r[0], r[1]);
                let t2 = _mm256_unpacklo_pd(r[2], r[3]);
                let t3 = _mm256_unpackhi_pd(r[2], r[3]);
                [
                    A4(_mm256_permute2f128_pd::<0x20>(t0, t2)),
                    A4(_mm256_permute2f128_pd::<0x20>(t1, t3)),
                    A4(_mm256_permute2f128_pd::<0x31>(t0, t2)),
                    A4(_mm256_permute2f128_pd::<0x31>(t1, t3)),
                ]
            }
        }
    }

    /// The 4×4 transpose of (c0, c1, c2, c3) by two unpacks and a 128-bit permute per row,
    /// and the 4×2 one of (c4, c5) by unpacks.
    #[inline(always)]
    pub(super) fn rows6(c: [A4; 6]) -> [[f64; 6]; 4] {
        let mut rows = [[0.0; 6]; 4];
        // SAFETY: see the module docs; every row has room for the four and two doubles
        // stored at offsets 0 and 4.
        unsafe {
            let t0 = _mm256_unpacklo_pd(c[0].0, c[1].0);
            let t1 = _mm256_unpackhi_pd(c[0].0, c[1].0);
            let t2 = _mm256_unpacklo_pd(c[2].0, c[3].0);
            let t3 = _mm256_unpackhi_pd(c[2].0, c[3].0);
            let u0 = _mm256_unpacklo_pd(c[4].0, c[5].0);
            let u1 = _mm256_unpackhi_pd(c[4].0, c[5].0);
            let head = [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
            ];
            let tail = [
                _mm256_castpd256_pd128(u0),
                _mm256_castpd256_pd128(u1),
                _mm256_extractf128_pd::<1>(u0),
                _mm256_extractf128_pd::<1>(u1),
            ];
            for l in 0..4 {
                _mm256_storeu_pd(rows[l].as_mut_ptr(), head[l]);
                _mm_storeu_pd(rows[l][4..].as_mut_ptr(), tail[l]);
            }
        }
        rows
    }

    impl Mask<4, A4> for A4Mask {
        #[inline(always)]
        fn none() -> Self {
            // SAFETY: see the module docs.
            A4Mask(unsafe { _mm256_setzero_pd() })
        }
        #[inline(always)]
        fn any(self) -> bool {
            self.bits() != 0
        }
        #[inline(always)]
        fn and(self, o: Self) -> Self {
            // SAFETY: see the module docs.
            A4Mask(unsafe { _mm256_and_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn not(self) -> Self {
            // SAFETY: see the module docs. All ones: every lane of x == x for x = 0.0.
            A4Mask(unsafe {
                let zero = _mm256_setzero_pd();
                _mm256_andnot_pd(self.0, _mm256_cmp_pd::<_CMP_EQ_OQ>(zero, zero))
            })
        }
        #[inline(always)]
        fn select(self, a: A4, b: A4) -> A4 {
            // SAFETY: see the module docs. Takes `a` where the mask lane's sign bit is set
            // (every true lane is all ones, every false lane all zeros).
            A4(unsafe { _mm256_blendv_pd(b.0, a.0, self.0) })
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            // SAFETY: see the module docs.
            unsafe { _mm256_movemask_pd(self.0) as u32 }
        }
    }
}
