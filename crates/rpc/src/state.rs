//! The coordinator's state machine, synchronous and free of I/O so that every rule (leases,
//! expiry, first-result-wins, retry budgets) is plain code under one mutex.
//!
//! Memory per sweep is O(total/8) bytes for the result bitmap plus the re-queued ranges and
//! the buffered rows: no per-point structure is held for the grid.

use crate::pb;
use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use sweep_grid::{Grid, Model};
use sweep_models::{DemExtra, PointResult, Status};
use sweep_physics::ClosureRow;
use sweep_store::PartMeta;

/// A fixed-size bitmap over grid indices (shared with `sweep-store`'s reconciliation).
pub(crate) type Bits = sweep_store::PointSet;

/// A recorded failure (for `status` and the submit summary).
#[derive(Clone, Debug)]
pub(crate) struct Failure {
    pub index: u64,
    pub reason: String,
    pub attempts: u32,
    pub recorded: bool,
}

/// Keep at most this many failure records per sweep (counts are exact; details are samples).
const MAX_FAILURE_RECORDS: usize = 200;

pub(crate) struct SweepState {
    pub id: String,
    pub grid: Arc<Grid>,
    pub closure_rows: Option<Vec<ClosureRow>>,
    pub out_dir: PathBuf,
    pub meta: PartMeta,
    pub total: u64,
    /// A result exists (on disk, buffered or being written).
    pub done: Bits,
    /// Ran out of attempts in this run.
    pub exhausted: Bits,
    pub done_count: u64,
    pub already_done: u64,
    pub flushed_count: u64,
    pub exhausted_count: u64,
    pub failed_rows: u64,
    pub not_steady: u64,
    pub cursor: u64,
    pub pending: VecDeque<(u64, u64)>,
    pub attempts: HashMap<u64, u32>,
    pub max_attempts: u32,
    pub failures: Vec<Failure>,
    pub buffer: Vec<(u64, PointResult)>,
    pub buffer_since: Option<Instant>,
    pub flushing: u64,
    pub lost_leases: u64,
    pub has_dem: bool,
    pub rate: RateMeter,
    pub write_error: Option<String>,
}

/// Points per second over a sliding window of a few seconds.
pub(crate) struct RateMeter {
    samples: VecDeque<(Instant, u64)>,
}

impl RateMeter {
    fn new() -> RateMeter {
        RateMeter {
            samples: VecDeque::new(),
        }
    }
    pub(crate) fn record(&mut self, now: Instant, count: u64) {
        self.samples.push_back((now, count));
        while self.samples.len() > 2
            && now.duration_since(self.samples[0].0) > Duration::from_secs(5)
        {
            self.samples.pop_front();
        }
    }
    pub(crate) fn rate(&self) -> f64 {
        match (self.samples.front(), self.samples.back()) {
            (Some(a), Some(b)) if b.0 > a.0 => {
                (b.1 - a.1) as f64 / b.0.duration_since(a.0).as_secs_f64()
            }
            _ => 0.0,
        }
    }
}

impl SweepState {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        id: String,
        grid: Arc<Grid>,
        closure_rows: Option<Vec<ClosureRow>>,
        out_dir: PathBuf,
        meta: PartMeta,
        max_attempts: u32,
        done: Bits,
        already_done: u64,
    ) -> SweepState {
        let total = grid.len();
        let has_dem = grid.models.contains(&Model::Dem);
        SweepState {
            id,
            grid,
            closure_rows,
            out_dir,
            meta,
            total,
            done,
            exhausted: Bits::new(total),
            done_count: already_done,
            already_done,
            flushed_count: already_done,
            exhausted_count: 0,
            failed_rows: 0,
            not_steady: 0,
            cursor: 0,
            pending: VecDeque::new(),
            attempts: HashMap::new(),
            max_attempts: max_attempts.max(1),
            failures: Vec::new(),
            buffer: Vec::new(),
            buffer_since: None,
            flushing: 0,
            lost_leases: 0,
            has_dem,
            rate: RateMeter::new(),
            write_error: None,
        }
    }

    fn available(&self, i: u64) -> bool {
        !self.done.get(i) && !self.exhausted.get(i)
    }

    /// Whether there may be points to lease.
    pub(crate) fn has_work(&self) -> bool {
        !self.pending.is_empty() || self.cursor < self.total
    }

    /// Whether point `i` is a DEM point (models are the outermost axis).
    fn is_dem(&self, i: u64) -> bool {
        self.has_dem && {
            let per_model = self.grid.points_per_model().max(1);
            self.grid.models.get((i / per_model) as usize) == Some(&Model::Dem)
        }
    }

    /// Takes up to `max` leasable points, at most `dem_max` of them DEM points, as coalesced
    /// ranges (DEM points take seconds to hours each, so they are leased one per slot).
    pub(crate) fn take(&mut self, max: u64, dem_max: u64) -> Vec<(u64, u64)> {
        let mut out: Vec<(u64, u64)> = Vec::new();
        let (mut n, mut dem) = (0u64, 0u64);
        let push = |out: &mut Vec<(u64, u64)>, i: u64| match out.last_mut() {
            Some((s, c)) if *s + *c == i => *c += 1,
            _ => out.push((i, 1)),
        };
        let mut full = false;
        while n < max && !full {
            let Some((s, c)) = self.pending.pop_front() else {
                break;
            };
            let mut k = 0;
            while k < c && n < max {
                let i = s + k;
                if self.available(i) {
                    if self.is_dem(i) {
                        if dem >= dem_max {
                            full = true;
                            break;
                        }
                        dem += 1;
                    }
                    push(&mut out, i);
                    n += 1;
                }
                k += 1;
            }
            if k < c {
                self.pending.push_front((s + k, c - k));
            }
        }
        while n < max && !full && self.cursor < self.total {
            let i = self.cursor;
            if self.available(i) {
                if self.is_dem(i) {
                    if dem >= dem_max {
                        break;
                    }
                    dem += 1;
                }
                push(&mut out, i);
                n += 1;
            }
            self.cursor += 1;
        }
        out
    }

    pub(crate) fn requeue(&mut self, ranges: &[(u64, u64)]) {
        for &(s, c) in ranges {
            self.pending.push_back((s, c));
        }
    }

    fn record_failure(&mut self, f: Failure) {
        if self.failures.len() < MAX_FAILURE_RECORDS {
            self.failures.push(f);
        }
    }

    /// Accepts one result; returns false for a late or duplicate one (dropped).
    pub(crate) fn accept(&mut self, index: u64, r: PointResult, now: Instant) -> bool {
        if index >= self.total || !self.done.set(index) {
            return false;
        }
        if self.exhausted.get(index) {
            // A late success after the budget ran out still counts: it is a result.
            self.exhausted.clear(index);
            self.exhausted_count -= 1;
            self.failures.retain(|f| f.index != index || f.recorded);
        }
        self.done_count += 1;
        match r.status {
            Status::Failed => {
                self.failed_rows += 1;
                self.record_failure(Failure {
                    index,
                    reason: r.error.clone().unwrap_or_default(),
                    attempts: self.attempts.get(&index).copied().unwrap_or(0) + 1,
                    recorded: true,
                });
            }
            Status::NotSteady => self.not_steady += 1,
            Status::Ok => {}
        }
        self.attempts.remove(&index);
        if self.buffer.is_empty() {
            self.buffer_since = Some(now);
        }
        self.buffer.push((index, r));
        true
    }

    /// A point failed in a way that counts against its budget. Returns true if re-queued.
    pub(crate) fn fail_point(&mut self, index: u64, reason: &str) -> bool {
        if index >= self.total || self.done.get(index) || self.exhausted.get(index) {
            return false;
        }
        let a = self.attempts.entry(index).or_insert(0);
        *a += 1;
        let attempts = *a;
        if attempts >= self.max_attempts {
            self.exhausted.set(index);
            self.exhausted_count += 1;
            self.attempts.remove(&index);
            self.record_failure(Failure {
                index,
                reason: reason.to_string(),
                attempts,
                recorded: false,
            });
            false
        } else {
            self.pending.push_back((index, 1));
            true
        }
    }

    /// Rows written by a flush that failed are forgotten so they are computed again.
    pub(crate) fn unflush(&mut self, rows: &[(u64, PointResult)], error: String) {
        for (i, r) in rows {
            self.done.clear(*i);
            self.done_count -= 1;
            match r.status {
                Status::Failed => self.failed_rows -= 1,
                Status::NotSteady => self.not_steady -= 1,
                Status::Ok => {}
            }
            self.pending.push_back((*i, 1));
        }
        self.write_error = Some(error);
    }

    pub(crate) fn finished(&self) -> bool {
        self.done_count + self.exhausted_count == self.total
            && self.buffer.is_empty()
            && self.flushing == 0
    }

    pub(crate) fn status(&self, in_flight: u64, leases: u64) -> pb::SweepStatus {
        pb::SweepStatus {
            sweep_id: self.id.clone(),
            name: self.grid.name.clone(),
            out_dir: self.out_dir.display().to_string(),
            total: self.total,
            done: self.done_count,
            flushed: self.flushed_count,
            in_flight,
            leases,
            failed: self.failed_rows + self.exhausted_count,
            exhausted: self.exhausted_count,
            not_steady: self.not_steady,
            finished: self.finished(),
            rate: self.rate.rate(),
            lost_leases: self.lost_leases,
            failures: self
                .failures
                .iter()
                .map(|f| pb::PointFailure {
                    index: f.index,
                    point_id: self
                        .grid
                        .point(f.index)
                        .map(|p| self.grid.point_id(&p).to_hex())
                        .unwrap_or_default(),
                    reason: f.reason.clone(),
                    attempts: f.attempts,
                    recorded: f.recorded,
                })
                .collect(),
            already_done: self.already_done,
            write_error: self.write_error.clone().unwrap_or_default(),
        }
    }
}

pub(crate) struct LeaseState {
    pub worker: String,
    pub sweep: usize,
    pub ranges: Vec<(u64, u64)>,
    pub outstanding: u64,
    pub deadline: Instant,
}

pub(crate) struct WorkerInfo {
    pub hostname: String,
    pub slots: u32,
    pub last_seen: Instant,
    pub completed: u64,
}

/// Everything the coordinator knows, under one mutex.
pub(crate) struct State {
    pub sweeps: Vec<SweepState>,
    pub leases: HashMap<String, LeaseState>,
    pub workers: HashMap<String, WorkerInfo>,
    pub next_lease: u64,
    pub next_worker: u64,
    pub rr: usize,
    pub shutting_down: bool,
}

impl State {
    pub(crate) fn new() -> State {
        State {
            sweeps: Vec::new(),
            leases: HashMap::new(),
            workers: HashMap::new(),
            next_lease: 1,
            next_worker: 1,
            rr: 0,
            shutting_down: false,
        }
    }

    /// Returns the points of expired leases to their queues ("worker lost": no retry cost).
    pub(crate) fn expire(&mut self, now: Instant) -> usize {
        let expired: Vec<String> = self
            .leases
            .iter()
            .filter(|(_, l)| l.deadline <= now)
            .map(|(k, _)| k.clone())
            .collect();
        for k in &expired {
            if let Some(l) = self.leases.remove(k) {
                tracing::info!(lease = %k, worker = %l.worker, points = l.outstanding, "lease expired; points re-queued");
                let s = &mut self.sweeps[l.sweep];
                s.lost_leases += 1;
                s.requeue(&l.ranges);
            }
        }
        expired.len()
    }

    pub(crate) fn in_flight(&self, sweep: usize) -> (u64, u64) {
        self.leases
            .values()
            .filter(|l| l.sweep == sweep)
            .fold((0, 0), |(p, n), l| (p + l.outstanding, n + 1))
    }
}

/// Decodes column-wise results.
pub(crate) fn decode_results(b: &pb::ResultBatch) -> Result<Vec<(u64, PointResult)>, String> {
    let n = b.index.len();
    if b.status.len() != n
        || b.mu.len() != n
        || b.phi.len() != n
        || b.mu_p_eff.len() != n
        || b.wall_time_s.len() != n
        || !(b.error.is_empty() || b.error.len() == n)
        || !(b.dem.is_empty() || b.dem.len() == n)
    {
        return Err("result batch columns have different lengths".into());
    }
    let opt = |x: f64| (!x.is_nan()).then_some(x);
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let status = match b.status[k] {
            0 => Status::Ok,
            1 => Status::NotSteady,
            2 => Status::Failed,
            s => return Err(format!("unknown status code {s}")),
        };
        let error = b.error.get(k).filter(|e| !e.is_empty()).cloned();
        let dem = b.dem.get(k).filter(|d| d.present).map(|d| DemExtra {
            mu_stderr: d.mu_stderr,
            phi_stderr: d.phi_stderr,
            i_measured: d.i_measured,
            strain: d.strain,
            steps: d.steps,
            n_particles: d.n_particles,
            steady: d.steady,
            pressure_pa: d.pressure_pa,
            diameter_m: d.diameter_m,
            contact_fit: d.has_contact_fit.then_some((
                d.contact_alpha,
                d.contact_beta,
                d.contact_peak,
            )),
        });
        out.push((
            b.index[k],
            PointResult {
                status,
                mu: opt(b.mu[k]),
                phi: opt(b.phi[k]),
                mu_p_eff: opt(b.mu_p_eff[k]),
                error,
                wall_time_s: b.wall_time_s[k],
                dem,
            },
        ));
    }
    Ok(out)
}

/// Encodes results column-wise.
pub(crate) fn encode_results(rows: &[(u64, PointResult)]) -> pb::ResultBatch {
    let n = rows.len();
    let mut b = pb::ResultBatch {
        index: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        mu: Vec::with_capacity(n),
        phi: Vec::with_capacity(n),
        mu_p_eff: Vec::with_capacity(n),
        wall_time_s: Vec::with_capacity(n),
        error: Vec::new(),
        dem: Vec::new(),
    };
    let any_err = rows.iter().any(|(_, r)| r.error.is_some());
    let any_dem = rows.iter().any(|(_, r)| r.dem.is_some());
    for (i, r) in rows {
        b.index.push(*i);
        b.status.push(match r.status {
            Status::Ok => 0,
            Status::NotSteady => 1,
            Status::Failed => 2,
        });
        b.mu.push(r.mu.unwrap_or(f64::NAN));
        b.phi.push(r.phi.unwrap_or(f64::NAN));
        b.mu_p_eff.push(r.mu_p_eff.unwrap_or(f64::NAN));
        b.wall_time_s.push(r.wall_time_s);
        if any_err {
            b.error.push(r.error.clone().unwrap_or_default());
        }
        if any_dem {
            b.dem.push(match &r.dem {
                Some(d) => pb::DemResult {
                    mu_stderr: d.mu_stderr,
                    phi_stderr: d.phi_stderr,
                    i_measured: d.i_measured,
                    strain: d.strain,
                    steps: d.steps,
                    n_particles: d.n_particles,
                    steady: d.steady,
                    pressure_pa: d.pressure_pa,
                    diameter_m: d.diameter_m,
                    has_contact_fit: d.contact_fit.is_some(),
                    contact_alpha: d.contact_fit.map_or(f64::NAN, |c| c.0),
                    contact_beta: d.contact_fit.map_or(f64::NAN, |c| c.1),
                    contact_peak: d.contact_fit.map_or(f64::NAN, |c| c.2),
                    present: true,
                },
                None => pb::DemResult::default(),
            });
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(models: &str, max_attempts: u32) -> SweepState {
        let g = Grid::parse(
            &format!("name: s\nmodels: [{models}]\ngrid:\n  P_over_Pstar: [1e-5]\n  b_tilde: [1]\n  delta_L: [0.9]\n  I: [0.01, 0.02, 0.03, 0.04, 0.05]\n"),
            "s.yaml",
            std::path::Path::new("."),
        )
        .unwrap();
        let total = g.len();
        let meta = PartMeta {
            grid_name: "s".into(),
            grid_yaml: String::new(),
            code_version: String::new(),
        };
        SweepState::new(
            "id".into(),
            Arc::new(g),
            None,
            "out".into(),
            meta,
            max_attempts,
            Bits::new(total),
            0,
        )
    }

    fn ok() -> PointResult {
        PointResult {
            status: Status::Ok,
            mu: Some(0.3),
            phi: Some(0.6),
            mu_p_eff: Some(0.4),
            error: None,
            wall_time_s: 0.0,
            dem: None,
        }
    }

    #[test]
    fn take_skips_done_points_and_coalesces() {
        let mut s = sweep("meanfield", 3);
        s.done.set(2);
        assert_eq!(s.take(3, 1), vec![(0, 2), (3, 1)]);
        assert_eq!(s.take(10, 1), vec![(4, 1)]);
        assert!(s.take(10, 1).is_empty());
        s.requeue(&[(0, 2)]);
        assert_eq!(s.take(1, 1), vec![(0, 1)]);
        assert_eq!(s.take(5, 1), vec![(1, 1)]);
    }

    #[test]
    fn first_result_wins_and_counts_are_exact() {
        let mut s = sweep("meanfield", 3);
        let now = Instant::now();
        assert!(s.accept(1, ok(), now));
        assert!(!s.accept(1, ok(), now), "duplicate dropped");
        assert!(!s.accept(99, ok(), now), "out of range dropped");
        assert_eq!((s.done_count, s.buffer.len()), (1, 1));
        assert!(!s.finished());
        for i in [0, 2, 3, 4] {
            assert!(s.accept(i, PointResult::failed("refused", 0.0), now));
        }
        assert_eq!((s.done_count, s.failed_rows), (5, 4));
        assert!(!s.finished(), "buffered rows are not written yet");
        s.buffer.clear();
        assert!(s.finished());
    }

    #[test]
    fn retry_budget_counts_point_failures_only() {
        let mut s = sweep("meanfield", 2);
        let _ = s.take(5, 1);
        assert!(s.fail_point(3, "panic"), "first failure re-queued");
        assert_eq!(s.take(5, 1), vec![(3, 1)]);
        assert!(
            !s.fail_point(3, "panic"),
            "second failure exhausts a budget of 2"
        );
        assert_eq!((s.exhausted_count, s.failures.len()), (1, 1));
        assert!(
            s.take(5, 1).is_empty(),
            "exhausted points are not leased again"
        );
        // A late success still counts as the result.
        assert!(s.accept(3, ok(), Instant::now()));
        assert_eq!(s.exhausted_count, 0);
        assert!(s.failures.is_empty());
    }

    #[test]
    fn dem_points_are_leased_one_per_slot() {
        let mut s = sweep("meanfield, dem", 3);
        // 5 mean-field points then 5 DEM points.
        assert_eq!(s.take(100, 2), vec![(0, 7)]);
        assert_eq!(s.take(100, 2), vec![(7, 2)]);
        assert_eq!(s.take(100, 2), vec![(9, 1)]);
    }

    #[test]
    fn expired_leases_return_their_points_without_cost() {
        let mut st = State::new();
        st.sweeps.push(sweep("meanfield", 1));
        let r = st.sweeps[0].take(5, 1);
        let now = Instant::now();
        st.leases.insert(
            "L1".into(),
            LeaseState {
                worker: "w".into(),
                sweep: 0,
                ranges: r,
                outstanding: 5,
                deadline: now,
            },
        );
        assert_eq!(st.expire(now + Duration::from_millis(1)), 1);
        assert!(st.leases.is_empty());
        let s = &mut st.sweeps[0];
        assert_eq!((s.lost_leases, s.exhausted_count), (1, 0));
        assert!(s.attempts.is_empty(), "worker lost is not point failed");
        assert_eq!(s.take(10, 1), vec![(0, 5)]);
    }

    #[test]
    fn results_round_trip_column_wise() {
        let mut dem = ok();
        dem.status = Status::NotSteady;
        dem.error = Some("not steady".into());
        dem.dem = Some(DemExtra {
            mu_stderr: 0.01,
            phi_stderr: 0.02,
            i_measured: 0.1,
            strain: 5.0,
            steps: 7,
            n_particles: 9,
            steady: false,
            pressure_pa: 1e3,
            diameter_m: 1e-3,
            contact_fit: Some((0.5, 2.6, 0.01)),
        });
        let rows = vec![(4, ok()), (5, PointResult::failed("x", 0.5)), (6, dem)];
        let back = decode_results(&encode_results(&rows)).unwrap();
        assert_eq!(back, rows);
    }
}
