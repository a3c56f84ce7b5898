//! The seam through which one engine spans several processes (MPI ranks).
//!
//! A distributed engine ([`crate::Engine::new_distributed`]) owns one slab per rank. At each of
//! the points where the threaded engine meets at a barrier, it calls a collective of
//! [`Exchange`] instead, which delivers to every rank the messages the other slabs posted for it
//! (ghost states, migrants with their history, ghost records, wall forces). The messages are the
//! same plain data, in the same order, as the threaded mailboxes, so the same decomposition
//! gives the same trajectory bit for bit over threads or over ranks.
//!
//! This crate stays free of MPI: `sweep-mpi` implements [`Exchange`] over a communicator;
//! [`ThreadExchange`] implements it between threads of one process (for tests).

use std::sync::{Arc, Barrier, Mutex};

/// Collective byte exchange among `size()` processes. Every method is collective: all ranks
/// call it, in the same order.
pub trait Exchange: Send + Sync {
    /// This process's rank, `0..size()`.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// `out[r]` goes to rank `r` (`out.len() == size()`); returns, by source rank, what every
    /// rank sent to this one (including this rank's `out[rank]`).
    fn all_to_all(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>>;
    /// Every rank's `mine`, by rank.
    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>>;
}

/// [`Exchange`] between the threads of one process: `ThreadExchange::group(n)` gives one
/// endpoint per thread. Used to test the distributed engine without MPI.
pub struct ThreadExchange {
    rank: usize,
    shared: Arc<Shared>,
}

struct Shared {
    size: usize,
    barrier: Barrier,
    /// slots[src][dest]
    slots: Mutex<Vec<Vec<Vec<u8>>>>,
}

impl ThreadExchange {
    /// `n` connected endpoints, rank 0 first.
    pub fn group(n: usize) -> Vec<ThreadExchange> {
        let n = n.max(1);
        let shared = Arc::new(Shared {
            size: n,
            barrier: Barrier::new(n),
            slots: Mutex::new(vec![vec![Vec::new(); n]; n]),
        });
        (0..n)
            .map(|rank| ThreadExchange {
                rank,
                shared: shared.clone(),
            })
            .collect()
    }
}

impl Exchange for ThreadExchange {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.shared.size
    }

    fn all_to_all(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        assert_eq!(
            out.len(),
            self.shared.size,
            "all_to_all needs one buffer per rank"
        );
        {
            let mut s = self.shared.slots.lock().unwrap_or_else(|e| e.into_inner());
            s[self.rank] = out;
        }
        self.shared.barrier.wait();
        let got = {
            let mut s = self.shared.slots.lock().unwrap_or_else(|e| e.into_inner());
            (0..self.shared.size)
                .map(|src| std::mem::take(&mut s[src][self.rank]))
                .collect()
        };
        // Nobody may post the next round before everyone has collected this one.
        self.shared.barrier.wait();
        got
    }

    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let n = self.shared.size;
        self.all_to_all(vec![mine; n])
    }
}

/// Little-endian encoding of the plain messages.
pub(crate) struct Writer(pub Vec<u8>);

impl Writer {
    pub(crate) fn new() -> Self {
        Writer(Vec::new())
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn v3(&mut self, v: [f64; 3]) {
        for x in v {
            self.f64(x);
        }
    }
    pub(crate) fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
    }
}

/// Reads what [`Writer`] wrote. The messages come from this same code on another rank, so a
/// short buffer is a bug in the sender, not bad input: it panics with the message kind.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Reader { buf, at: 0 }
    }
    pub(crate) fn done(&self) -> bool {
        self.at >= self.buf.len()
    }
    fn take(&mut self, n: usize) -> &'a [u8] {
        let s = self
            .buf
            .get(self.at..self.at + n)
            .expect("truncated engine message between ranks");
        self.at += n;
        s
    }
    pub(crate) fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
    pub(crate) fn u8(&mut self) -> u8 {
        self.take(1)[0]
    }
    pub(crate) fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    pub(crate) fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    pub(crate) fn v3(&mut self) -> [f64; 3] {
        [self.f64(), self.f64(), self.f64()]
    }
    pub(crate) fn bytes(&mut self) -> &'a [u8] {
        let n = self.u32() as usize;
        self.take(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_exchange_delivers_by_source_rank() {
        let eps = ThreadExchange::group(3);
        std::thread::scope(|s| {
            for ep in &eps {
                s.spawn(move || {
                    let r = ep.rank() as u8;
                    for round in 0..50u8 {
                        let out = (0..3u8).map(|d| vec![r, d, round]).collect();
                        let got = ep.all_to_all(out);
                        for (src, m) in got.iter().enumerate() {
                            assert_eq!(m, &vec![src as u8, r, round]);
                        }
                        let g = ep.all_gather(vec![r, round]);
                        for (src, m) in g.iter().enumerate() {
                            assert_eq!(m, &vec![src as u8, round]);
                        }
                    }
                });
            }
        });
    }

    #[test]
    fn writer_and_reader_round_trip() {
        let mut w = Writer::new();
        w.u32(7);
        w.u8(2);
        w.v3([1.5, -0.0, f64::MAX]);
        w.bytes(b"abc");
        let mut r = Reader::new(&w.0);
        assert_eq!(r.u32(), 7);
        assert_eq!(r.u8(), 2);
        let v = r.v3();
        assert_eq!(v[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(v[2], f64::MAX);
        assert_eq!(r.bytes(), b"abc");
        assert!(r.done());
    }
}
