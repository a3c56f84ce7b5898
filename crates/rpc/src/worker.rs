//! The worker loop: register, lease, evaluate, complete; heartbeats on their own task.

use crate::client::{connect, Client, ConnectOptions};
use crate::pb;
use crate::state::encode_results;
use crate::RpcError;
use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use sweep_grid::{ClosureRef, Grid, Point};
use sweep_models::{Evaluator, PointResult};
use sweep_physics::ClosureRow;
use tokio::sync::watch;

/// Worker settings.
#[derive(Clone, Debug)]
pub struct WorkerConfig {
    /// The coordinator.
    pub connect: ConnectOptions,
    /// Points evaluated in parallel (threads).
    pub slots: u32,
    /// Upper bound on points per slot per lease. The worker sizes leases to about
    /// `target_lease` of work from the time per point it measures, within this bound.
    pub max_points_per_slot: u32,
    /// Aim for leases of about this much compute.
    pub target_lease: Duration,
    /// Reported to the coordinator.
    pub hostname: String,
    /// Keep trying to reach the coordinator this long (at start, and when it goes away: a
    /// restarted coordinator on the same address is picked up again).
    pub connect_patience: Duration,
    /// Fault injection for tests and demonstrations: hold each evaluated lease this long
    /// (heartbeats continue) before completing it, as if its evaluation took that much longer
    /// (a stop during the hold hands the lease back; a drain waits for it). Zero in normal use.
    pub hold: Duration,
}

impl WorkerConfig {
    /// Defaults for a coordinator at `url`.
    pub fn new(url: String) -> WorkerConfig {
        WorkerConfig {
            connect: ConnectOptions {
                url,
                ..Default::default()
            },
            slots: 1,
            max_points_per_slot: 8192,
            target_lease: Duration::from_millis(200),
            hostname: std::env::var("HOSTNAME").unwrap_or_else(|_| "localhost".into()),
            connect_patience: Duration::from_secs(30),
            hold: Duration::ZERO,
        }
    }
}

/// What a worker did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WorkerStats {
    /// Points evaluated and sent.
    pub points: u64,
    /// Leases taken.
    pub leases: u64,
    /// Points that panicked (reported with `counts_against_budget`).
    pub panicked: u64,
}

struct Prepared {
    grid: Grid,
    eval: Evaluator,
}

async fn prepare(client: &mut Client, sweep_id: &str) -> Result<Arc<Prepared>, RpcError> {
    let r = client
        .get_sweep(pb::GetSweepRequest {
            sweep_id: sweep_id.to_string(),
        })
        .await?
        .into_inner();
    let closure = if r.closure_digest.is_empty() {
        None
    } else {
        let digest: [u8; 32] = r
            .closure_digest
            .as_slice()
            .try_into()
            .map_err(|_| RpcError::Protocol("closure digest is not 32 bytes".into()))?;
        Some(ClosureRef {
            path: r.closure_path.clone().into(),
            digest,
        })
    };
    let rows: Option<Vec<ClosureRow>> = closure.as_ref().map(|_| {
        r.closure_rows
            .iter()
            .map(|c| ClosureRow {
                mu_p: c.mu_p,
                mu_c: c.mu_c,
                mu_d: c.mu_d,
                i0: c.i0,
                phi_c: c.phi_c,
                phi_m: c.phi_m,
            })
            .collect()
    });
    let grid = Grid::parse_resolved(&r.grid_yaml, &r.grid_file, closure)?;
    let eval = Evaluator::new(&grid, rows)?;
    Ok(Arc::new(Prepared { grid, eval }))
}

/// Evaluates the points of a lease on `slots` threads. Returns results and the indices whose
/// evaluation panicked.
fn evaluate(
    prep: &Prepared,
    ranges: &[(u64, u64)],
    slots: usize,
) -> (Vec<(u64, PointResult)>, Vec<u64>) {
    let points: Vec<Point> = ranges
        .iter()
        .flat_map(|&(s, c)| s..s + c)
        .filter_map(|i| prep.grid.point(i))
        .collect();
    let chunk = points.len().div_ceil(slots.max(1)).max(1);
    let mut results = Vec::with_capacity(points.len());
    let mut panicked = Vec::new();
    std::thread::scope(|sc| {
        let handles: Vec<_> = points
            .chunks(chunk)
            .map(|ch| {
                sc.spawn(move || {
                    let mut out = Vec::with_capacity(ch.len());
                    let mut bad = Vec::new();
                    for p in ch {
                        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            prep.eval.evaluate(p)
                        })) {
                            Ok(r) => out.push((p.index, r)),
                            Err(_) => bad.push(p.index),
                        }
                    }
                    (out, bad)
                })
            })
            .collect();
        for h in handles {
            if let Ok((o, b)) = h.join() {
                results.extend(o);
                panicked.extend(b);
            }
        }
    });
    (results, panicked)
}

fn transient(s: &tonic::Status) -> bool {
    matches!(
        s.code(),
        tonic::Code::Unavailable
            | tonic::Code::Unknown
            | tonic::Code::Cancelled
            | tonic::Code::DeadlineExceeded
    )
}

/// Retries a call while the coordinator is unreachable, up to `patience`.
async fn retry<T, F, Fut>(patience: Duration, mut f: F) -> Result<T, tonic::Status>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<tonic::Response<T>, tonic::Status>>,
{
    let t0 = Instant::now();
    loop {
        match f().await {
            Ok(r) => return Ok(r.into_inner()),
            Err(e) if transient(&e) && t0.elapsed() < patience => {
                tracing::warn!("coordinator unreachable ({}); retrying", e.message());
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => return Err(e),
        }
    }
}

async fn register(
    client: &mut Client,
    cfg: &WorkerConfig,
) -> Result<pb::RegisterWorkerResponse, RpcError> {
    let req = pb::RegisterWorkerRequest {
        hostname: cfg.hostname.clone(),
        slots: cfg.slots,
        code_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    Ok(retry(cfg.connect_patience, || {
        let mut c = client.clone();
        let r = req.clone();
        async move { c.register_worker(r).await }
    })
    .await?)
}

/// Runs until the coordinator says it is shutting down or `stop` turns true. On `stop` the
/// points in hand are handed back with `counts_against_budget = false` (worker leaving).
pub async fn run_worker(
    cfg: WorkerConfig,
    stop: watch::Receiver<bool>,
) -> Result<WorkerStats, RpcError> {
    // A drain that never comes; the sender lives as long as the loop so `changed()` pends.
    let (_never, drain) = watch::channel(false);
    run_worker_draining(cfg, stop, drain).await
}

/// [`run_worker`] with a drain signal (SIGUSR1 before a walltime): once `drain` turns true the
/// worker takes no new lease, evaluates and completes the lease in hand, then returns. `stop`
/// still hands the points in hand back at once (the caller's bound on the drain); their
/// `Fail` then says "worker drained" and, like any worker leaving, does not count against the
/// points' retry budget.
pub async fn run_worker_draining(
    cfg: WorkerConfig,
    mut stop: watch::Receiver<bool>,
    mut drain: watch::Receiver<bool>,
) -> Result<WorkerStats, RpcError> {
    let t0 = Instant::now();
    let mut client = loop {
        match connect(&cfg.connect).await {
            Ok(c) => break c,
            // A misconfiguration (unreadable CA, scheme/CA mismatch) does not heal by waiting.
            Err(e @ RpcError::Security(_)) => return Err(e),
            Err(e)
                if t0.elapsed() < cfg.connect_patience && !*stop.borrow() && !*drain.borrow() =>
            {
                tracing::debug!("coordinator not reachable yet: {e}");
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => return Err(e),
        }
    };
    let reg = register(&mut client, &cfg).await?;
    let worker_id = Arc::new(Mutex::new(reg.worker_id.clone()));
    let held: Arc<Mutex<HashSet<String>>> = Arc::new(Mutex::new(HashSet::new()));

    // Heartbeats run on their own task so a long evaluation never delays them.
    let hb = {
        let mut c = client.clone();
        let held = held.clone();
        let wid = worker_id.clone();
        let period = Duration::from_millis(reg.heartbeat_ms.max(1));
        let mut stop = stop.clone();
        tokio::spawn(async move {
            let mut iv = tokio::time::interval(period);
            loop {
                tokio::select! {
                    _ = iv.tick() => {}
                    _ = stop.changed() => if *stop.borrow() { break },
                }
                let leases: Vec<String> = held
                    .lock()
                    .map(|h| h.iter().cloned().collect())
                    .unwrap_or_default();
                let worker_id = wid.lock().map(|w| w.clone()).unwrap_or_default();
                let _ = c
                    .heartbeat(pb::HeartbeatRequest {
                        worker_id,
                        lease_ids: leases,
                    })
                    .await;
            }
        })
    };

    let slots = cfg.slots.max(1);
    let mut per_slot: u32 = 64.min(cfg.max_points_per_slot).max(1);
    let mut prepared: HashMap<String, Arc<Prepared>> = HashMap::new();
    let mut stats = WorkerStats::default();
    let result = loop {
        if *stop.borrow() || *drain.borrow() {
            break Ok(());
        }
        let wid = worker_id.lock().map(|w| w.clone()).unwrap_or_default();
        let lreq = pb::LeaseRequest {
            worker_id: wid.clone(),
            max_points: per_slot.saturating_mul(slots),
            slots,
        };
        let lease = match retry(cfg.connect_patience, || {
            let mut c = client.clone();
            let r = lreq.clone();
            async move { c.lease(r).await }
        })
        .await
        {
            Ok(l) => l,
            Err(e) => break Err(RpcError::from(e)),
        };
        if lease.shutdown {
            break Ok(());
        }
        if lease.unknown_worker {
            match register(&mut client, &cfg).await {
                Ok(r) => {
                    if let Ok(mut w) = worker_id.lock() {
                        *w = r.worker_id;
                    }
                    continue;
                }
                Err(e) => break Err(e),
            }
        }
        if lease.lease_id.is_empty() {
            let wait = Duration::from_millis(lease.retry_after_ms.clamp(10, 5000));
            tokio::select! {
                _ = tokio::time::sleep(wait) => {}
                _ = stop.changed() => {}
                _ = drain.changed() => {}
            }
            continue;
        }
        stats.leases += 1;
        let prep = match prepared.get(&lease.sweep_id) {
            Some(p) => p.clone(),
            None => match prepare(&mut client, &lease.sweep_id).await {
                Ok(p) => {
                    prepared.insert(lease.sweep_id.clone(), p.clone());
                    p
                }
                Err(e) => break Err(e),
            },
        };
        let ranges: Vec<(u64, u64)> = lease.ranges.iter().map(|r| (r.start, r.count)).collect();
        let npoints: u64 = ranges.iter().map(|r| r.1).sum();
        if let Ok(mut h) = held.lock() {
            h.insert(lease.lease_id.clone());
        }
        let started = Instant::now();
        let job = {
            let prep = prep.clone();
            let ranges = ranges.clone();
            tokio::task::spawn_blocking(move || evaluate(&prep, &ranges, slots as usize))
        };
        let mut outcome = tokio::select! {
            r = job => Some(r),
            _ = stop.changed() => None,
        };
        let dt = started.elapsed();
        if matches!(outcome, Some(Ok(_))) && !cfg.hold.is_zero() {
            // The hold stands in for a longer evaluation: a stop during it hands the lease
            // back just as a stop during the evaluation does (a drain does not cut it short).
            tokio::select! {
                _ = tokio::time::sleep(cfg.hold) => {}
                _ = stop.changed() => outcome = None,
            }
        }
        let indices = || {
            ranges
                .iter()
                .flat_map(|&(s, c)| s..s + c)
                .collect::<Vec<u64>>()
        };
        match outcome {
            None | Some(Err(_)) => {
                // Stopping (or the evaluation thread died): hand the points back; this is
                // the worker going away, not the points failing.
                let reason = if *drain.borrow() {
                    "worker drained: drain timeout"
                } else {
                    "worker stopped"
                };
                let _ = client
                    .fail(pb::FailRequest {
                        worker_id: wid.clone(),
                        lease_id: lease.lease_id.clone(),
                        sweep_id: lease.sweep_id.clone(),
                        index: indices(),
                        reason: reason.into(),
                        counts_against_budget: false,
                    })
                    .await;
                if outcome.is_none() {
                    break Ok(());
                }
            }
            Some(Ok((results, panicked))) => {
                // Size the next lease to about `target_lease` of work per slot.
                let per_point = dt.as_secs_f64() * slots as f64 / npoints.max(1) as f64;
                let want = (cfg.target_lease.as_secs_f64() / per_point.max(1e-9)) as u64;
                per_slot = want.clamp(1, cfg.max_points_per_slot as u64) as u32;
                stats.points += results.len() as u64;
                if !results.is_empty() {
                    let req = pb::CompleteRequest {
                        worker_id: wid.clone(),
                        lease_id: lease.lease_id.clone(),
                        sweep_id: lease.sweep_id.clone(),
                        results: Some(encode_results(&results)),
                    };
                    // Sweep ids are content addresses, so a coordinator restarted with the same
                    // grid still accepts these (first result wins; duplicates are dropped).
                    match retry(cfg.connect_patience, || {
                        let mut c = client.clone();
                        let r = req.clone();
                        async move { c.complete(r).await }
                    })
                    .await
                    {
                        Ok(_) => {}
                        Err(e) if e.code() == tonic::Code::NotFound => {
                            tracing::warn!("results dropped: {}", e.message());
                        }
                        Err(e) => break Err(e.into()),
                    }
                }
                if !panicked.is_empty() {
                    stats.panicked += panicked.len() as u64;
                    let _ = client
                        .fail(pb::FailRequest {
                            worker_id: wid.clone(),
                            lease_id: lease.lease_id.clone(),
                            sweep_id: lease.sweep_id.clone(),
                            index: panicked,
                            reason: "the model panicked".into(),
                            counts_against_budget: true,
                        })
                        .await;
                }
            }
        }
        if let Ok(mut h) = held.lock() {
            h.remove(&lease.lease_id);
        }
    };
    hb.abort();
    result.map(|_| stats)
}
