//! Exact, order-free sums of the wall grains' contact forces.
//!
//! Each slab sums the forces on the wall grains it owns, and the slabs' partial sums are then
//! added together. With floating-point partial sums the total would depend on where the slab
//! boundaries fall (floating-point addition is not associative), and the boundaries follow
//! the machine's timing (`slabs.rs`). So every force component is cut, exactly, into two
//! integers on fixed grids, f = h 2⁻²⁰ + l 2⁻⁶⁴ + r with |r| ≤ 2⁻⁶⁵ N, and the integers are
//! summed: integer addition is associative, so any grouping of the grains gives the same
//! bits, at a few vector additions per force (a conversion to i128 would be a library call
//! per component).
//!
//! Resolution 2⁻⁶⁴ N ≈ 5.4·10⁻²⁰ N per grain (the shear cell's wall grains carry ~10⁻³ N,
//! whose f64 spacing is 2·10⁻¹⁹ N); range |f| < 2³¹ N per grain, and up to 2¹⁹ wall grains
//! per slab before the fine sums could overflow (they wrap, never trap).

/// 2²⁰: the coarse grid is 2⁻²⁰ N.
const COARSE: f64 = (1u64 << 20) as f64;
/// 2⁴⁴: the fine grid divides the coarse one into 2⁴⁴ steps of 2⁻⁶⁴ N.
const FINE: f64 = (1u64 << 44) as f64;
/// 1.5·2⁵²: x + MAGIC holds round(x) in its low mantissa bits for |x| < 2⁵¹.
const MAGIC: f64 = 6755399441055744.0;
/// 2⁻⁶⁴: the fine grid's step (N).
const FINE_STEP: f64 = 1.0 / ((1u64 << 32) as f64 * (1u64 << 32) as f64);

/// The sum of some 3-vectors (N), exactly on the 2⁻⁶⁴ N grid: `add` order and grouping do
/// not change a bit of [`WallSum::total`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct WallSum {
    coarse: [i64; 3],
    fine: [i64; 3],
}

impl WallSum {
    /// Adds one force.
    #[inline(always)]
    pub(super) fn add(&mut self, f: [f64; 3]) {
        // Rounding to an integer by adding 1.5·2⁵², which leaves round(x) in the low bits of
        // the mantissa (for |x| < 2⁵¹): plain additions and subtractions, where converting
        // each component with `as i64` made the 1-thread `finish` of the shear cell (1,339
        // wall grains) ~3 µs a step slower. Both parts are exact: scaling by a power of two, adding and removing the
        // magic number (round(x) is a float), and x − round(x). A NaN gives garbage integers,
        // never a trap; a non-finite force is reported by the grain it acts on.
        let magic_bits = MAGIC.to_bits() as i64;
        let mut coarse = [0i64; 4];
        let mut fine = [0i64; 4];
        let x: [f64; 4] = [f[0] * COARSE, f[1] * COARSE, f[2] * COARSE, 0.0];
        for ax in 0..4 {
            let shifted = x[ax] + MAGIC;
            coarse[ax] = (shifted.to_bits() as i64).wrapping_sub(magic_bits);
            let rest = (x[ax] - (shifted - MAGIC)) * FINE;
            fine[ax] = ((rest + MAGIC).to_bits() as i64).wrapping_sub(magic_bits);
        }
        for ax in 0..3 {
            self.coarse[ax] = self.coarse[ax].wrapping_add(coarse[ax]);
            self.fine[ax] = self.fine[ax].wrapping_add(fine[ax]);
        }
    }

    /// Adds another partial sum.
    pub(super) fn merge(&mut self, o: &WallSum) {
        for ax in 0..3 {
            self.coarse[ax] = self.coarse[ax].wrapping_add(o.coarse[ax]);
            self.fine[ax] = self.fine[ax].wrapping_add(o.fine[ax]);
        }
    }

    /// The sum (N), rounded once to the nearest f64.
    pub(super) fn total(&self) -> [f64; 3] {
        std::array::from_fn(|ax| {
            let units = ((self.coarse[ax] as i128) << 44) + self.fine[ax] as i128;
            units as f64 * FINE_STEP
        })
    }

    /// The six integers as bits, for a message or an atomic slot.
    pub(super) fn to_words(self) -> [u64; 6] {
        let c = self.coarse.map(|v| v as u64);
        let f = self.fine.map(|v| v as u64);
        [c[0], c[1], c[2], f[0], f[1], f[2]]
    }

    pub(super) fn from_words(w: [u64; 6]) -> WallSum {
        WallSum {
            coarse: [w[0] as i64, w[1] as i64, w[2] as i64],
            fine: [w[3] as i64, w[4] as i64, w[5] as i64],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn forces(n: usize, scale: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut r = SplitMix64::new(seed);
        (0..n)
            .map(|_| std::array::from_fn(|_| r.range(-scale, scale)))
            .collect()
    }

    fn sum_of(f: &[[f64; 3]]) -> WallSum {
        let mut s = WallSum::default();
        f.iter().for_each(|&v| s.add(v));
        s
    }

    /// A compensated (Neumaier) sum, accurate to about one ulp of the total: the reference.
    fn compensated(x: impl Iterator<Item = f64>) -> f64 {
        let (mut s, mut c) = (0.0f64, 0.0f64);
        for x in x {
            let t = s + x;
            c += if s.abs() >= x.abs() {
                (s - t) + x
            } else {
                (x - t) + s
            };
            s = t;
        }
        s + c
    }

    #[test]
    fn any_order_and_grouping_give_the_same_bits() {
        let f = forces(3000, 2e-3, 7);
        let whole = sum_of(&f).total().map(f64::to_bits);
        let rev: Vec<_> = f.iter().rev().copied().collect();
        assert_eq!(sum_of(&rev).total().map(f64::to_bits), whole);
        // Three uneven groups, merged in another order.
        let mut parts = [WallSum::default(); 3];
        for (i, &v) in f.iter().enumerate() {
            parts[(i * 7 + i / 13) % 3].add(v);
        }
        let mut grouped = parts[2];
        grouped.merge(&parts[0]);
        grouped.merge(&parts[1]);
        assert_eq!(grouped.total().map(f64::to_bits), whole);
        // Floats added in the other order differ in the last bits: why slabs do not add floats.
        let fsum = |f: &[[f64; 3]]| {
            f.iter()
                .fold([0.0; 3], |s, v| [s[0] + v[0], s[1] + v[1], s[2] + v[2]])
        };
        assert_ne!(fsum(&f), fsum(&rev));
    }

    #[test]
    fn the_sum_is_exact_to_the_grid() {
        // Each term loses less than one grid step (2⁻⁶⁴ N), and the total is rounded once.
        for (scale, seed) in [(2e-3, 1), (50.0, 2), (3e-9, 3)] {
            let f = forces(2000, scale, seed);
            let got = sum_of(&f).total();
            for ax in 0..3 {
                let exact = compensated(f.iter().map(|v| v[ax]));
                let tol = 2000.0 * FINE_STEP + 2.0 * exact.abs() * f64::EPSILON;
                assert!(
                    (got[ax] - exact).abs() <= tol,
                    "scale {scale}: {} against {exact}",
                    got[ax]
                );
            }
        }
        let mut s = WallSum::default();
        s.add([-1.5e-3, 2.25, -7e-12]);
        s.add([1.5e-3, 0.5, 0.0]);
        assert_eq!(WallSum::from_words(s.to_words()), s);
        assert_eq!(s.total()[0], 0.0);
        assert_eq!(s.total()[1], 2.75);
        assert!((s.total()[2] + 7e-12).abs() < FINE_STEP);
    }
}
