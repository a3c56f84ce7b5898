//! The manager/worker protocol, independent of MPI and of what a point is.
//!
//! Rank 0 (the manager) hands out batches of grid indices on request, collects the outcomes and
//! gives them to a [`Sink`] (which publishes part files). Workers ask for work by sending their
//! previous batch's outcomes (an empty message the first time) and stop on an empty batch. The
//! exchange is strictly request/response per worker, so at most one message is in flight in each
//! direction and blocking sends cannot deadlock.
//!
//! Batches follow guided self-scheduling: ⌈remaining / (2 × workers)⌉ points, capped at
//! `max_batch`, so the start is cheap in messages and the end is balanced; a point the job calls
//! heavy (a DEM point: minutes) always travels alone, so one slow point never holds fast ones
//! hostage.

use std::collections::HashMap;
use std::iter::Peekable;
use std::time::{Duration, Instant};

use crate::abort;
use crate::transport::{Tag, Transport};
use crate::wire::{put_u64, Reader, Wire};
use crate::Error;

/// The work: what a grid index means, for the manager and the workers alike.
pub trait Job {
    /// The result of evaluating one point, sent back to rank 0.
    type Outcome: Wire;
    /// A label for the point at `index` (its point id), used in failure messages.
    fn label(&self, index: u64) -> String;
    /// Whether the point is slow enough to be sent alone.
    fn heavy(&self, index: u64) -> bool;
    /// Evaluate one point. A model that fails on the point returns an outcome that says so;
    /// `Err` is for failures of the machinery and aborts the whole job.
    fn evaluate(&self, index: u64) -> Result<Self::Outcome, Error>;
}

/// Where rank 0 puts outcomes.
pub trait Sink<O> {
    /// Accept the outcome of the point at `index`.
    fn push(&mut self, index: u64, outcome: O) -> Result<(), Error>;
    /// Outcomes accepted but not yet published.
    fn buffered(&self) -> usize;
    /// Publish what is buffered (one atomic part file).
    fn flush(&mut self) -> Result<(), Error>;
}

/// How the manager batches and flushes.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Largest batch of points sent to a worker at once.
    pub max_batch: usize,
    /// Publish a part file once this many outcomes are buffered.
    pub flush_rows: usize,
    /// … or once this much time has passed since the last publication (bounds what a crash
    /// loses to this many seconds of work).
    pub flush_interval: Duration,
    /// Polled before each new batch: when it returns true no more work is handed out (drain
    /// on SIGUSR1/SIGTERM); the batches out are still collected and published.
    pub stop: fn() -> bool,
}

fn never() -> bool {
    false
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_batch: 4096,
            flush_rows: 200_000,
            flush_interval: Duration::from_secs(30),
            stop: never,
        }
    }
}

/// What the manager did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Outcomes received and published.
    pub computed: u64,
    /// Batches sent.
    pub batches: u64,
    /// Worker ranks that took part.
    pub workers: u32,
    /// Whether the run stopped early on a drain request.
    pub drained: bool,
}

/// Evaluate one point with the fault-injection hook and the "current point" record that the
/// panic hook reports.
fn evaluate_tracked<J: Job>(job: &J, index: u64) -> Result<J::Outcome, Error> {
    abort::set_current(Some(index));
    if abort::injected_failure_at() == Some(index) {
        panic!("injected failure (SWEEP_MPI_FAIL_AT_POINT={index})");
    }
    let out = job.evaluate(index);
    abort::set_current(None);
    out
}

/// Take the next batch from `pending`.
fn next_batch<J: Job, I: Iterator<Item = u64>>(
    job: &J,
    pending: &mut Peekable<I>,
    remaining: u64,
    workers: u32,
    max_batch: usize,
) -> Vec<u64> {
    let guided = remaining.div_ceil(2 * workers.max(1) as u64).max(1);
    let size = (guided.min(max_batch.max(1) as u64)) as usize;
    let mut batch = Vec::with_capacity(size.min(65_536));
    while batch.len() < size {
        let Some(&i) = pending.peek() else { break };
        if job.heavy(i) {
            if batch.is_empty() {
                pending.next();
                batch.push(i);
            }
            break;
        }
        pending.next();
        batch.push(i);
    }
    batch
}

fn encode_indices(batch: &[u64]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + 8 * batch.len());
    put_u64(&mut out, batch.len() as u64);
    for &i in batch {
        put_u64(&mut out, i);
    }
    out
}

fn decode_indices(bytes: &[u8]) -> Result<Vec<u64>, Error> {
    let mut r = Reader::new(bytes, "work batch");
    let n = r.len("count")?;
    let v = (0..n)
        .map(|_| r.u64("index"))
        .collect::<Result<Vec<_>, _>>()?;
    r.finish()?;
    Ok(v)
}

/// Flush when the buffer or the clock says so.
fn maybe_flush<O, S: Sink<O>>(
    sink: &mut S,
    settings: &Settings,
    last: &mut Instant,
) -> Result<(), Error> {
    let n = sink.buffered();
    if n > 0 && (n >= settings.flush_rows || last.elapsed() >= settings.flush_interval) {
        sink.flush()?;
        *last = Instant::now();
    }
    Ok(())
}

/// Rank 0: hand out `pending` (the `remaining` grid indices not yet on disk), collect outcomes
/// into `sink`, stop every worker, publish the rest. With one rank it evaluates everything
/// itself.
pub fn manage<T, J, S, I>(
    t: &T,
    job: &J,
    pending: I,
    mut remaining: u64,
    sink: &mut S,
    settings: &Settings,
) -> Result<Stats, Error>
where
    T: Transport,
    J: Job,
    S: Sink<J::Outcome>,
    I: Iterator<Item = u64>,
{
    let mut pending = pending.peekable();
    let mut stats = Stats::default();
    let mut last_flush = Instant::now();
    let workers = t.size().saturating_sub(1);
    stats.workers = workers;

    if workers == 0 {
        while remaining > 0 {
            if (settings.stop)() {
                stats.drained = true;
                break;
            }
            let batch = next_batch(job, &mut pending, remaining, 1, settings.max_batch);
            if batch.is_empty() {
                break;
            }
            remaining -= batch.len() as u64;
            stats.batches += 1;
            for i in batch {
                let o = evaluate_tracked(job, i)?;
                sink.push(i, o)?;
                stats.computed += 1;
            }
            maybe_flush(sink, settings, &mut last_flush)?;
        }
        sink.flush()?;
        return Ok(stats);
    }

    // What each worker holds, to check that what comes back is what was sent.
    let mut outstanding: HashMap<u32, Vec<u64>> = HashMap::new();
    let mut active = workers;
    while active > 0 {
        let env = t.recv()?;
        if env.tag != Tag::Results || env.from == 0 || env.from >= t.size() {
            return Err(Error::Protocol {
                rank: 0,
                detail: format!("unexpected {:?} message from rank {}", env.tag, env.from),
            });
        }
        let sent = outstanding.remove(&env.from).unwrap_or_default();
        let mut r = Reader::new(&env.bytes, "results");
        let n = r.len("count")?;
        if n != sent.len() {
            return Err(Error::Protocol {
                rank: 0,
                detail: format!(
                    "rank {} returned {n} outcomes for a batch of {}",
                    env.from,
                    sent.len()
                ),
            });
        }
        for &expected in &sent {
            let i = r.u64("index")?;
            if i != expected {
                return Err(Error::Protocol {
                    rank: 0,
                    detail: format!("rank {} returned index {i}, expected {expected}", env.from),
                });
            }
            let o = J::Outcome::decode(&mut r)?;
            sink.push(i, o)?;
            stats.computed += 1;
        }
        r.finish()?;

        let batch = if remaining > 0 && (settings.stop)() {
            stats.drained = true;
            Vec::new()
        } else {
            next_batch(job, &mut pending, remaining, workers, settings.max_batch)
        };
        remaining = remaining.saturating_sub(batch.len() as u64);
        t.send(env.from, Tag::Work, &encode_indices(&batch))?;
        if batch.is_empty() {
            active -= 1;
        } else {
            stats.batches += 1;
            outstanding.insert(env.from, batch);
        }
        maybe_flush(sink, settings, &mut last_flush)?;
    }
    sink.flush()?;
    Ok(stats)
}

/// A worker rank: ask for work, evaluate, return outcomes, until told to stop. Returns the
/// number of points evaluated.
pub fn work<T: Transport, J: Job>(t: &T, job: &J) -> Result<u64, Error> {
    let mut done = 0u64;
    let mut reply = Vec::new();
    put_u64(&mut reply, 0);
    loop {
        t.send(0, Tag::Results, &reply)?;
        let env = t.recv()?;
        if env.from != 0 || env.tag != Tag::Work {
            return Err(Error::Protocol {
                rank: t.rank(),
                detail: format!("unexpected {:?} message from rank {}", env.tag, env.from),
            });
        }
        let batch = decode_indices(&env.bytes)?;
        if batch.is_empty() {
            return Ok(done);
        }
        reply.clear();
        put_u64(&mut reply, batch.len() as u64);
        for i in batch {
            let o = evaluate_tracked(job, i)?;
            put_u64(&mut reply, i);
            o.encode(&mut reply);
            done += 1;
        }
    }
}

/// Rank 0 → every worker: the job description, or a refusal with its reason (bad grid), so
/// that workers exit cleanly instead of waiting forever.
pub fn send_setup<T: Transport>(t: &T, setup: Result<&[u8], &str>) -> Result<(), Error> {
    let mut msg = Vec::new();
    match setup {
        Ok(b) => {
            msg.push(1);
            msg.extend_from_slice(b);
        }
        Err(reason) => {
            msg.push(0);
            msg.extend_from_slice(reason.as_bytes());
        }
    }
    for r in 1..t.size() {
        t.send(r, Tag::Setup, &msg)?;
    }
    Ok(())
}

/// A worker's side of [`send_setup`].
pub fn recv_setup<T: Transport>(t: &T) -> Result<Vec<u8>, Error> {
    let env = t.recv()?;
    if env.from != 0 || env.tag != Tag::Setup || env.bytes.is_empty() {
        return Err(Error::Protocol {
            rank: t.rank(),
            detail: format!(
                "expected the setup from rank 0, got {:?} from rank {}",
                env.tag, env.from
            ),
        });
    }
    match env.bytes[0] {
        1 => Ok(env.bytes[1..].to_vec()),
        _ => Err(Error::Refused(
            String::from_utf8_lossy(&env.bytes[1..]).into_owned(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::LocalTransport;
    use crate::wire::put_f64;
    use std::collections::BTreeMap;

    /// A deterministic fake model: outcome = f(index); every 5th point is heavy.
    struct Square;
    #[derive(Debug, PartialEq)]
    struct Val(f64);
    impl Wire for Val {
        fn encode(&self, out: &mut Vec<u8>) {
            put_f64(out, self.0);
        }
        fn decode(r: &mut Reader<'_>) -> Result<Self, Error> {
            Ok(Val(r.f64("v")?))
        }
    }
    impl Job for Square {
        type Outcome = Val;
        fn label(&self, index: u64) -> String {
            format!("p{index}")
        }
        fn heavy(&self, index: u64) -> bool {
            index.is_multiple_of(5)
        }
        fn evaluate(&self, index: u64) -> Result<Val, Error> {
            Ok(Val((index as f64).sqrt() * 1.5))
        }
    }

    #[derive(Default)]
    struct Collect {
        buf: Vec<(u64, f64)>,
        parts: Vec<Vec<(u64, f64)>>,
    }
    impl Sink<Val> for Collect {
        fn push(&mut self, index: u64, o: Val) -> Result<(), Error> {
            self.buf.push((index, o.0));
            Ok(())
        }
        fn buffered(&self) -> usize {
            self.buf.len()
        }
        fn flush(&mut self) -> Result<(), Error> {
            if !self.buf.is_empty() {
                self.parts.push(std::mem::take(&mut self.buf));
            }
            Ok(())
        }
    }

    fn run(ranks: u32, total: u64, done: &[u64], settings: Settings) -> (Stats, Collect, Vec<u64>) {
        let mut ts = LocalTransport::group(ranks).into_iter();
        let t0 = ts.next().unwrap();
        let handles: Vec<_> = ts
            .map(|t| std::thread::spawn(move || work(&t, &Square).unwrap()))
            .collect();
        let pending: Vec<u64> = (0..total).filter(|i| !done.contains(i)).collect();
        let mut sink = Collect::default();
        let stats = manage(
            &t0,
            &Square,
            pending.iter().copied(),
            pending.len() as u64,
            &mut sink,
            &settings,
        )
        .unwrap();
        let per_worker = handles.into_iter().map(|h| h.join().unwrap()).collect();
        (stats, sink, per_worker)
    }

    #[test]
    fn every_pending_point_exactly_once_with_its_value() {
        for ranks in [1u32, 2, 3, 5] {
            let done = [3u64, 4, 17];
            let settings = Settings {
                max_batch: 7,
                flush_rows: 10,
                flush_interval: Duration::from_secs(3600),
                ..Settings::default()
            };
            let (stats, sink, per_worker) = run(ranks, 103, &done, settings);
            assert!(sink.buf.is_empty(), "everything published");
            let mut seen = BTreeMap::new();
            for part in &sink.parts {
                for &(i, v) in part {
                    assert!(
                        seen.insert(i, v).is_none(),
                        "index {i} twice with {ranks} ranks"
                    );
                }
            }
            assert_eq!(seen.len(), 100);
            assert_eq!(stats.computed, 100);
            for d in done {
                assert!(!seen.contains_key(&d), "done point {d} recomputed");
            }
            for (i, v) in seen {
                assert_eq!(v, (i as f64).sqrt() * 1.5);
            }
            if ranks > 1 {
                assert_eq!(per_worker.iter().sum::<u64>(), 100);
                assert_eq!(stats.workers, ranks - 1);
            }
            // Flushes are bounded by flush_rows plus one batch.
            assert!(
                sink.parts.iter().all(|p| p.len() < 10 + 7),
                "{:?}",
                sink.parts.iter().map(Vec::len).collect::<Vec<_>>()
            );
        }
    }

    static STOP_AFTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    fn stop_after_three_polls() -> bool {
        STOP_AFTER.fetch_add(1, std::sync::atomic::Ordering::SeqCst) >= 3
    }

    #[test]
    fn a_drain_hands_out_nothing_new_but_publishes_what_was_out() {
        let settings = Settings {
            max_batch: 2,
            flush_rows: 1000,
            stop: stop_after_three_polls,
            ..Settings::default()
        };
        let (stats, sink, per_worker) = run(3, 50, &[], settings);
        assert!(stats.drained);
        let published: usize = sink.parts.iter().map(Vec::len).sum();
        assert_eq!(published as u64, stats.computed);
        assert_eq!(
            per_worker.iter().sum::<u64>(),
            stats.computed,
            "every evaluated point was published"
        );
        // Three polls passed (the first two requests and one more), each handing out ≤ 2 points.
        assert!(
            stats.computed > 0 && stats.computed <= 6,
            "{}",
            stats.computed
        );
    }

    #[test]
    fn nothing_pending_stops_workers_and_writes_nothing() {
        let (stats, sink, per_worker) = run(3, 0, &[], Settings::default());
        assert_eq!(stats.computed, 0);
        assert!(sink.parts.is_empty());
        assert_eq!(per_worker, vec![0, 0]);
    }

    #[test]
    fn guided_batches_shrink_and_heavy_points_travel_alone() {
        let pending: Vec<u64> = (1..=40).collect();
        let mut it = pending.iter().copied().peekable();
        let mut remaining = 40u64;
        let mut sizes = Vec::new();
        loop {
            let b = next_batch(&Square, &mut it, remaining, 2, 100);
            if b.is_empty() {
                break;
            }
            if b.iter().any(|&i| i.is_multiple_of(5)) {
                assert_eq!(b.len(), 1, "heavy point {b:?} shares a batch");
            }
            remaining -= b.len() as u64;
            sizes.push(b.len());
        }
        assert_eq!(sizes.iter().sum::<usize>(), 40);
        // First batch: ⌈40 / 4⌉ = 10 capped by the heavy point 5 → indices 1..=4.
        assert_eq!(sizes[0], 4);
        assert_eq!(sizes[1], 1);
    }

    #[test]
    fn refused_setup_reaches_every_worker() {
        let mut ts = LocalTransport::group(3).into_iter();
        let t0 = ts.next().unwrap();
        let hs: Vec<_> = ts
            .map(|t| std::thread::spawn(move || recv_setup(&t)))
            .collect();
        send_setup(&t0, Err("grid.yaml:3:5: unknown key `foo`")).unwrap();
        for h in hs {
            match h.join().unwrap() {
                Err(Error::Refused(reason)) => {
                    assert!(reason.contains("unknown key `foo`"), "{reason}")
                }
                other => panic!("expected a refusal, got {other:?}"),
            }
        }
    }

    #[test]
    fn a_worker_returning_the_wrong_batch_is_a_protocol_error() {
        let mut ts = LocalTransport::group(2).into_iter();
        let t0 = ts.next().unwrap();
        let t1 = ts.next().unwrap();
        let h = std::thread::spawn(move || {
            let mut hello = Vec::new();
            put_u64(&mut hello, 0);
            t1.send(0, Tag::Results, &hello).unwrap();
            let _ = t1.recv().unwrap();
            // Claim one outcome for index 999, which was never sent.
            let mut bad = Vec::new();
            put_u64(&mut bad, 1);
            put_u64(&mut bad, 999);
            put_f64(&mut bad, 1.0);
            t1.send(0, Tag::Results, &bad).unwrap();
        });
        let mut sink = Collect::default();
        let settings = Settings {
            max_batch: 1,
            ..Settings::default()
        };
        let err = manage(&t0, &Square, [1u64, 2].into_iter(), 2, &mut sink, &settings).unwrap_err();
        h.join().unwrap();
        let s = err.to_string();
        assert!(s.contains("rank 1") && s.contains("999"), "{s}");
    }
}
