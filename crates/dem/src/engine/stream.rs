//! Writing the per-step ghost states into a mailbox that the other core reads.
//!
//! A mailbox line that the receiving core read at the step before last is still in its cache;
//! an ordinary store to it must first take the line back (a read-for-ownership that waits for
//! the other core to invalidate its copy). On the AMD EPYC (Zen 2) vCPUs of this machine that
//! costs ~25 ns per 64-byte line and does not overlap well: packing one slab's 240 ghosts
//! (17 KB) took 6–7 µs a step with ordinary stores, 8.8 µs inside the engine, against ~1 µs
//! with non-temporal stores, which write whole lines to memory without reading them; the
//! receiver then reads 2.9 instead of 2.3 µs (`scripts/dem/handoff.c`, mode `nt`). So
//! x86_64 packs with `movnti` and fences before the mailbox is published; other
//! architectures use ordinary stores.

use crate::halo::GhostState;

/// The 8-byte words of a [`GhostState`] (`#[repr(C)]`: position, velocity, angular velocity).
const WORDS: usize = std::mem::size_of::<GhostState>() / 8;
const _: () = assert!(std::mem::size_of::<GhostState>() == 9 * 8);

/// Replaces the contents of `out` with `states`, written with non-temporal stores on x86_64.
/// The caller must call [`publish`] before another thread may read `out`.
pub(super) fn fill_streaming<I>(out: &mut Vec<GhostState>, states: I)
where
    I: ExactSizeIterator<Item = GhostState>,
{
    out.clear();
    #[cfg(target_arch = "x86_64")]
    {
        let n = states.len();
        out.reserve(n);
        let dst = out.as_mut_ptr().cast::<i64>();
        let mut written = 0;
        for st in states.take(n) {
            let words: [f64; WORDS] = [
                st.pos[0],
                st.pos[1],
                st.pos[2],
                st.vel[0],
                st.vel[1],
                st.vel[2],
                st.omega[0],
                st.omega[1],
                st.omega[2],
            ];
            for (k, w) in words.into_iter().enumerate() {
                // SAFETY: `reserve(n)` made room for n states; `written < n` (the iterator is
                // cut at n), so the word lies inside the allocation. GhostState is `repr(C)`,
                // nine f64 with no padding, 8-byte aligned like i64, so these words are its
                // fields in order. movnti (SSE2) is part of the x86_64 baseline.
                unsafe {
                    std::arch::x86_64::_mm_stream_si64(
                        dst.add(written * WORDS + k),
                        w.to_bits() as i64,
                    )
                };
            }
            written += 1;
        }
        // SAFETY: the first `written` states were initialised above, all nine words each.
        unsafe { out.set_len(written) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    out.extend(states);
}

/// Orders the non-temporal stores of [`fill_streaming`] before the stores that follow (the
/// mailbox's release): they are weakly ordered, and a release store does not order them.
pub(super) fn publish() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: sfence has no operands and is part of the x86_64 baseline (SSE).
    unsafe {
        std::arch::x86_64::_mm_sfence()
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(k: usize) -> GhostState {
        let f = |j: usize| (k * 9 + j) as f64 * 0.5 - 3.0;
        GhostState {
            pos: [f(0), f(1), f(2)],
            vel: [f(3), f(4), f(5)],
            omega: [f(6), f(7), -f(8)],
        }
    }

    #[test]
    fn streamed_states_are_the_states_bit_for_bit() {
        let mut out = vec![state(99); 3];
        let want: Vec<GhostState> = (0..37).map(state).collect();
        fill_streaming(&mut out, want.iter().copied());
        publish();
        assert_eq!(out.len(), 37);
        for (a, b) in out.iter().zip(&want) {
            let bits = |s: &GhostState| {
                [s.pos, s.vel, s.omega]
                    .concat()
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(a), bits(b));
        }
        // Shorter contents replace longer ones.
        fill_streaming(&mut out, want[..5].iter().copied());
        assert_eq!(out, want[..5]);
    }
}
