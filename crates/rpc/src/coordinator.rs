//! The coordinator: sweeps, leases, results, Parquet part files.

use crate::auth::{check_listen, ServerAuth, ServerTls};
use crate::pb::{self, sweep_server::SweepServer};
use crate::state::{decode_results, Bits, LeaseState, State, SweepState, WorkerInfo};
use crate::{RpcError, MAX_MESSAGE_BYTES};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use sweep_grid::{Grid, DEFAULT_MAX_POINTS};
use sweep_models::{Evaluator, PointResult};
use sweep_store::{PartMeta, RowBuffer};
use tonic::{Request, Response, Status};

/// Coordinator settings.
#[derive(Clone, Debug)]
pub struct CoordinatorConfig {
    /// A lease not renewed within this is expired and its points re-queued.
    pub lease_ttl: Duration,
    /// Write a part file when this many rows are buffered.
    pub flush_rows: usize,
    /// ... or when the oldest buffered row is this old.
    pub flush_interval: Duration,
    /// Attempts per point that count against its budget (default for submissions).
    pub max_attempts: u32,
    /// Largest lease in points.
    pub max_lease_points: u32,
    /// Shared token (required for non-loopback listen addresses).
    pub token: Option<String>,
    /// TLS certificate and key.
    pub tls: Option<ServerTls>,
    /// Written into every part file.
    pub code_version: String,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        CoordinatorConfig {
            lease_ttl: Duration::from_secs(30),
            flush_rows: 100_000,
            flush_interval: Duration::from_secs(2),
            max_attempts: 3,
            max_lease_points: 16_384,
            token: None,
            tls: None,
            code_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

impl CoordinatorConfig {
    /// Applies `SWEEP_LEASE_TTL_MS` and `SWEEP_FLUSH_ROWS` / `SWEEP_FLUSH_MS` from the
    /// environment (used by tests and benchmarks to shorten or tune them).
    pub fn with_env_overrides(mut self) -> Self {
        let num = |k: &str| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.trim().parse::<u64>().ok())
        };
        if let Some(ms) = num("SWEEP_LEASE_TTL_MS") {
            self.lease_ttl = Duration::from_millis(ms.max(1));
        }
        if let Some(n) = num("SWEEP_FLUSH_ROWS") {
            self.flush_rows = n.max(1) as usize;
        }
        if let Some(ms) = num("SWEEP_FLUSH_MS") {
            self.flush_interval = Duration::from_millis(ms);
        }
        self
    }
}

struct Inner {
    cfg: CoordinatorConfig,
    state: Mutex<State>,
}

/// A coordinator (cheap to clone; all clones share the state).
#[derive(Clone)]
pub struct Coordinator {
    inner: Arc<Inner>,
}

/// How many points of `grid` already have a row under `out_dir`, and warnings about files
/// that could not be read (rows count only when their id is this grid's id for that point).
pub fn count_done(grid: &Grid, out_dir: &Path) -> (u64, Vec<String>) {
    let (_, n, w) = reconcile(grid, out_dir);
    (n, w)
}

/// Which points of `grid` already have a row under `out_dir` (the rule is
/// [`sweep_store::reconcile`], shared with `sweep mpi`). Unreadable files are reported and
/// treated as missing; an unlistable directory is a warning and means nothing is done.
pub(crate) fn reconcile(grid: &Grid, out_dir: &Path) -> (Bits, u64, Vec<String>) {
    match sweep_store::reconcile(grid, out_dir) {
        Ok(r) => {
            for w in &r.warnings {
                tracing::warn!("{w}");
            }
            (r.done, r.count, r.warnings)
        }
        Err(e) => (
            Bits::new(grid.len()),
            0,
            vec![format!("{e}; no existing results used")],
        ),
    }
}

fn status_err(e: impl std::fmt::Display) -> Status {
    Status::invalid_argument(e.to_string())
}

impl Coordinator {
    /// A coordinator with no sweeps.
    pub fn new(cfg: CoordinatorConfig) -> Coordinator {
        Coordinator {
            inner: Arc::new(Inner {
                cfg,
                state: Mutex::new(State::new()),
            }),
        }
    }

    /// Its configuration.
    pub fn config(&self) -> &CoordinatorConfig {
        &self.inner.cfg
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock leaves consistent-enough state (every update is a
        // few field writes); keep serving rather than poisoning every later call.
        self.inner.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Adds a sweep (or returns the existing one with the same grid text and output).
    pub async fn submit(
        &self,
        req: pb::SubmitSweepRequest,
    ) -> Result<pb::SubmitSweepResponse, RpcError> {
        let base = if req.base_dir.is_empty() {
            PathBuf::from(".")
        } else {
            PathBuf::from(&req.base_dir)
        };
        let file = if req.grid_file.is_empty() {
            "<submitted grid>".to_string()
        } else {
            req.grid_file.clone()
        };
        let grid = Grid::parse(&req.grid_yaml, &file, &base)?;
        let limit = if req.max_points == 0 {
            DEFAULT_MAX_POINTS
        } else {
            req.max_points
        };
        grid.check_limit(limit)?;
        let out_dir = if !req.out_dir.is_empty() {
            PathBuf::from(&req.out_dir)
        } else if let Some(o) = &grid.output {
            o.clone()
        } else {
            return Err(RpcError::Protocol(format!(
                "{file}: no `output:` in the grid and no --out given"
            )));
        };
        let closure_rows = match &grid.physics.closure_table {
            Some(c) => Some(sweep_store::load_closure_table(&c.path)?),
            None => None,
        };
        // Refuse before anything runs if a model cannot be built (bad physics, DEM missing).
        Evaluator::new(&grid, closure_rows.clone())?;
        let abs_out = std::path::absolute(&out_dir).unwrap_or_else(|_| out_dir.clone());
        let mut h = blake3::Hasher::new();
        h.update(req.grid_yaml.as_bytes());
        h.update(&[0]);
        h.update(abs_out.to_string_lossy().as_bytes());
        let id = h.finalize().to_hex()[..16].to_string();
        {
            let st = self.lock();
            if let Some(s) = st.sweeps.iter().find(|s| s.id == id) {
                return Ok(pb::SubmitSweepResponse {
                    sweep_id: id,
                    name: s.grid.name.clone(),
                    total: s.total,
                    already_done: s.already_done,
                    out_dir: s.out_dir.display().to_string(),
                    warnings: vec!["this sweep was already submitted; attached to it".into()],
                });
            }
        }
        let grid = Arc::new(grid);
        let (done, already, warnings) = {
            let g = grid.clone();
            let o = out_dir.clone();
            tokio::task::spawn_blocking(move || reconcile(&g, &o))
                .await
                .map_err(|e| RpcError::Protocol(format!("reconciliation task failed: {e}")))?
        };
        tracing::info!(sweep = %id, name = %grid.name, total = grid.len(), already_done = already, "sweep added");
        let meta = PartMeta {
            grid_name: grid.name.clone(),
            grid_yaml: grid.text.clone(),
            code_version: self.inner.cfg.code_version.clone(),
        };
        let max_attempts = if req.max_attempts == 0 {
            self.inner.cfg.max_attempts
        } else {
            req.max_attempts
        };
        let resp = pb::SubmitSweepResponse {
            sweep_id: id.clone(),
            name: grid.name.clone(),
            total: grid.len(),
            already_done: already,
            out_dir: out_dir.display().to_string(),
            warnings,
        };
        let s = SweepState::new(
            id.clone(),
            grid,
            closure_rows,
            out_dir,
            meta,
            max_attempts,
            done,
            already,
        );
        let mut st = self.lock();
        if !st.sweeps.iter().any(|x| x.id == id) {
            st.sweeps.push(s);
        }
        Ok(resp)
    }

    /// The status of one sweep (or all when `sweep_id` is empty).
    pub fn status(&self, sweep_id: &str) -> pb::StatusResponse {
        let st = self.lock();
        let now = Instant::now();
        let sweeps = st
            .sweeps
            .iter()
            .enumerate()
            .filter(|(_, s)| sweep_id.is_empty() || s.id == sweep_id)
            .map(|(k, s)| {
                let (pts, n) = st.in_flight(k);
                s.status(pts, n)
            })
            .collect();
        let workers = st
            .workers
            .iter()
            .map(|(id, w)| pb::WorkerStatus {
                worker_id: id.clone(),
                hostname: w.hostname.clone(),
                slots: w.slots,
                last_seen_ms_ago: now.duration_since(w.last_seen).as_millis() as u64,
                completed: w.completed,
                leases: st.leases.values().filter(|l| &l.worker == id).count() as u32,
            })
            .collect();
        pb::StatusResponse { sweeps, workers }
    }

    /// Starts writing the buffered rows of sweep `k` if the buffer is full, old or `force`.
    fn maybe_flush(&self, st: &mut State, k: usize, force: bool) {
        let cfg = &self.inner.cfg;
        let s = &mut st.sweeps[k];
        if s.buffer.is_empty() {
            return;
        }
        let old = s
            .buffer_since
            .is_some_and(|t| t.elapsed() >= cfg.flush_interval);
        // The last results of a sweep are written at once rather than after the interval.
        let complete = s.done_count + s.exhausted_count == s.total;
        if !(force || old || complete || s.buffer.len() >= cfg.flush_rows) {
            return;
        }
        let rows = std::mem::take(&mut s.buffer);
        s.buffer_since = None;
        s.flushing += rows.len() as u64;
        let grid = s.grid.clone();
        let meta = s.meta.clone();
        let out = s.out_dir.clone();
        let id = s.id.clone();
        let this = self.clone();
        tokio::task::spawn_blocking(move || {
            let res = write_rows(&grid, &meta, &out, &rows);
            let mut st = this.lock();
            if let Some(s) = st.sweeps.iter_mut().find(|s| s.id == id) {
                s.flushing -= rows.len() as u64;
                match res {
                    Ok(path) => {
                        s.flushed_count += rows.len() as u64;
                        tracing::debug!(file = %path.display(), rows = rows.len(), "part written");
                    }
                    Err(e) => {
                        tracing::error!("{e}; {} points will be computed again", rows.len());
                        s.unflush(&rows, e.to_string());
                    }
                }
            }
        });
    }

    /// Writes every buffered row and waits for all writes (at most `deadline`).
    pub async fn flush_all(&self, deadline: Duration) {
        {
            let mut st = self.lock();
            for k in 0..st.sweeps.len() {
                self.maybe_flush(&mut st, k, true);
            }
        }
        let t0 = Instant::now();
        loop {
            let busy = self
                .lock()
                .sweeps
                .iter()
                .any(|s| s.flushing > 0 || !s.buffer.is_empty());
            if !busy || t0.elapsed() > deadline {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// Expires leases and writes old buffers (called periodically by [`serve`]).
    pub fn tick(&self) {
        let mut st = self.lock();
        st.expire(Instant::now());
        for k in 0..st.sweeps.len() {
            self.maybe_flush(&mut st, k, false);
        }
    }

    fn register(&self, r: pb::RegisterWorkerRequest) -> pb::RegisterWorkerResponse {
        let mut st = self.lock();
        let id = format!("w{}-{}", st.next_worker, std::process::id());
        st.next_worker += 1;
        st.workers.insert(
            id.clone(),
            WorkerInfo {
                hostname: r.hostname.clone(),
                slots: r.slots,
                last_seen: Instant::now(),
                completed: 0,
            },
        );
        tracing::info!(worker = %id, host = %r.hostname, slots = r.slots, "worker registered");
        let ttl = self.inner.cfg.lease_ttl;
        pb::RegisterWorkerResponse {
            worker_id: id,
            lease_ttl_ms: ttl.as_millis() as u64,
            heartbeat_ms: (ttl.as_millis() as u64 / 3).max(1),
        }
    }

    fn lease(&self, r: pb::LeaseRequest) -> pb::LeaseResponse {
        let cfg = &self.inner.cfg;
        let mut st = self.lock();
        let now = Instant::now();
        let idle = |shutdown: bool, unknown: bool| pb::LeaseResponse {
            retry_after_ms: 100,
            shutdown,
            unknown_worker: unknown,
            ..Default::default()
        };
        if st.shutting_down {
            return idle(true, false);
        }
        match st.workers.get_mut(&r.worker_id) {
            Some(w) => w.last_seen = now,
            None => return idle(false, true),
        }
        st.expire(now);
        let n = st.sweeps.len();
        for j in 0..n {
            let k = (st.rr + j) % n;
            let s = &mut st.sweeps[k];
            if !s.has_work() {
                continue;
            }
            // Back-pressure: while more than a few part files' worth of rows wait to be
            // written, lease nothing, so memory stays bounded when the disk is slower than
            // the workers.
            if s.flushing + s.buffer.len() as u64 > 3 * cfg.flush_rows as u64 {
                continue;
            }
            let cap = r.max_points.clamp(1, cfg.max_lease_points) as u64;
            let ranges = s.take(cap, r.slots.max(1) as u64);
            if ranges.is_empty() {
                continue;
            }
            let sweep_id = s.id.clone();
            let outstanding: u64 = ranges.iter().map(|r| r.1).sum();
            st.rr = (k + 1) % n;
            let lease_id = format!("L{}", st.next_lease);
            st.next_lease += 1;
            st.leases.insert(
                lease_id.clone(),
                LeaseState {
                    worker: r.worker_id.clone(),
                    sweep: k,
                    ranges: ranges.clone(),
                    outstanding,
                    deadline: now + cfg.lease_ttl,
                },
            );
            return pb::LeaseResponse {
                lease_id,
                sweep_id,
                ranges: ranges
                    .into_iter()
                    .map(|(start, count)| pb::IndexRange { start, count })
                    .collect(),
                ttl_ms: cfg.lease_ttl.as_millis() as u64,
                ..Default::default()
            };
        }
        idle(false, false)
    }

    fn heartbeat(&self, r: pb::HeartbeatRequest) -> pb::HeartbeatResponse {
        let mut st = self.lock();
        let now = Instant::now();
        let unknown_worker = match st.workers.get_mut(&r.worker_id) {
            Some(w) => {
                w.last_seen = now;
                false
            }
            None => true,
        };
        let ttl = self.inner.cfg.lease_ttl;
        let mut unknown = Vec::new();
        for l in r.lease_ids {
            match st.leases.get_mut(&l) {
                Some(ls) if ls.worker == r.worker_id => ls.deadline = now + ttl,
                _ => unknown.push(l),
            }
        }
        pb::HeartbeatResponse {
            unknown_leases: unknown,
            unknown_worker,
        }
    }

    fn complete(&self, r: pb::CompleteRequest) -> Result<pb::CompleteResponse, Status> {
        let rows = match &r.results {
            Some(b) => decode_results(b).map_err(Status::invalid_argument)?,
            None => Vec::new(),
        };
        let mut st = self.lock();
        let now = Instant::now();
        let k = st
            .sweeps
            .iter()
            .position(|s| s.id == r.sweep_id)
            .ok_or_else(|| Status::not_found(format!("no sweep {}", r.sweep_id)))?;
        let n = rows.len() as u64;
        let (mut accepted, mut dup) = (0u64, 0u64);
        {
            let s = &mut st.sweeps[k];
            for (i, res) in rows {
                if s.accept(i, res, now) {
                    accepted += 1;
                } else {
                    dup += 1;
                }
            }
            let c = s.done_count;
            s.rate.record(now, c);
        }
        if let Some(w) = st.workers.get_mut(&r.worker_id) {
            w.completed += accepted;
            w.last_seen = now;
        }
        let finished_lease = match st.leases.get_mut(&r.lease_id) {
            Some(l) if l.worker == r.worker_id => {
                l.outstanding = l.outstanding.saturating_sub(n);
                l.outstanding == 0
            }
            _ => false,
        };
        if finished_lease {
            st.leases.remove(&r.lease_id);
        }
        if dup > 0 {
            tracing::debug!(lease = %r.lease_id, duplicates = dup, "late or duplicate results dropped");
        }
        self.maybe_flush(&mut st, k, false);
        Ok(pb::CompleteResponse {
            accepted,
            duplicates: dup,
        })
    }

    fn fail(&self, r: pb::FailRequest) -> Result<pb::FailResponse, Status> {
        let mut st = self.lock();
        let k = st
            .sweeps
            .iter()
            .position(|s| s.id == r.sweep_id)
            .ok_or_else(|| Status::not_found(format!("no sweep {}", r.sweep_id)))?;
        let (mut requeued, mut exhausted) = (0u64, 0u64);
        {
            let s = &mut st.sweeps[k];
            for &i in &r.index {
                if r.counts_against_budget {
                    if s.fail_point(i, &r.reason) {
                        requeued += 1;
                    } else if i < s.total && s.exhausted.get(i) {
                        exhausted += 1;
                    }
                } else if i < s.total && !s.done.get(i) {
                    s.pending.push_back((i, 1));
                    requeued += 1;
                }
            }
        }
        tracing::info!(worker = %r.worker_id, points = r.index.len(), counts = r.counts_against_budget, reason = %r.reason, "points failed");
        let done = match st.leases.get_mut(&r.lease_id) {
            Some(l) if l.worker == r.worker_id => {
                l.outstanding = l.outstanding.saturating_sub(r.index.len() as u64);
                l.outstanding == 0
            }
            _ => false,
        };
        if done {
            st.leases.remove(&r.lease_id);
        }
        Ok(pb::FailResponse {
            requeued,
            exhausted,
        })
    }

    fn get_sweep(&self, r: pb::GetSweepRequest) -> Result<pb::GetSweepResponse, Status> {
        let st = self.lock();
        let s = st
            .sweeps
            .iter()
            .find(|s| s.id == r.sweep_id)
            .ok_or_else(|| Status::not_found(format!("no sweep {}", r.sweep_id)))?;
        let (digest, path) = match &s.grid.physics.closure_table {
            Some(c) => (c.digest.to_vec(), c.path.display().to_string()),
            None => (Vec::new(), String::new()),
        };
        Ok(pb::GetSweepResponse {
            grid_yaml: s.grid.text.clone(),
            grid_file: s.grid.file.clone(),
            closure_digest: digest,
            closure_path: path,
            closure_rows: s
                .closure_rows
                .iter()
                .flatten()
                .map(|c| pb::ClosureRow {
                    mu_p: c.mu_p,
                    mu_c: c.mu_c,
                    mu_d: c.mu_d,
                    i0: c.i0,
                    phi_c: c.phi_c,
                    phi_m: c.phi_m,
                })
                .collect(),
        })
    }

    /// Marks the coordinator as draining: leases return `shutdown` so workers exit.
    pub fn begin_shutdown(&self) {
        self.lock().shutting_down = true;
    }
}

fn write_rows(
    grid: &Grid,
    meta: &PartMeta,
    out: &Path,
    rows: &[(u64, PointResult)],
) -> Result<PathBuf, sweep_store::StoreError> {
    let mut buf = RowBuffer::with_capacity(rows.len());
    let (md, ml) = (grid.physics.mu_dry, grid.physics.mu_lub_inf);
    for (i, r) in rows {
        if let Some(p) = grid.point(*i) {
            buf.push(&grid.point_id(&p), &grid.name, &p, md, ml, r);
        }
    }
    sweep_store::write_part(out, meta, buf)
}

#[tonic::async_trait]
impl pb::sweep_server::Sweep for Coordinator {
    async fn register_worker(
        &self,
        req: Request<pb::RegisterWorkerRequest>,
    ) -> Result<Response<pb::RegisterWorkerResponse>, Status> {
        Ok(Response::new(self.register(req.into_inner())))
    }

    async fn submit_sweep(
        &self,
        req: Request<pb::SubmitSweepRequest>,
    ) -> Result<Response<pb::SubmitSweepResponse>, Status> {
        self.submit(req.into_inner())
            .await
            .map(Response::new)
            .map_err(status_err)
    }

    async fn get_sweep(
        &self,
        req: Request<pb::GetSweepRequest>,
    ) -> Result<Response<pb::GetSweepResponse>, Status> {
        Coordinator::get_sweep(self, req.into_inner()).map(Response::new)
    }

    async fn lease(
        &self,
        req: Request<pb::LeaseRequest>,
    ) -> Result<Response<pb::LeaseResponse>, Status> {
        Ok(Response::new(Coordinator::lease(self, req.into_inner())))
    }

    async fn heartbeat(
        &self,
        req: Request<pb::HeartbeatRequest>,
    ) -> Result<Response<pb::HeartbeatResponse>, Status> {
        Ok(Response::new(Coordinator::heartbeat(
            self,
            req.into_inner(),
        )))
    }

    async fn complete(
        &self,
        req: Request<pb::CompleteRequest>,
    ) -> Result<Response<pb::CompleteResponse>, Status> {
        Coordinator::complete(self, req.into_inner()).map(Response::new)
    }

    async fn fail(
        &self,
        req: Request<pb::FailRequest>,
    ) -> Result<Response<pb::FailResponse>, Status> {
        Coordinator::fail(self, req.into_inner()).map(Response::new)
    }

    async fn status(
        &self,
        req: Request<pb::StatusRequest>,
    ) -> Result<Response<pb::StatusResponse>, Status> {
        Ok(Response::new(Coordinator::status(
            self,
            &req.into_inner().sweep_id,
        )))
    }
}

/// A coordinator serving on a socket.
pub struct Running {
    /// The bound address (useful with port 0).
    pub addr: SocketAddr,
    /// The coordinator.
    pub coordinator: Coordinator,
    stop: tokio::sync::oneshot::Sender<()>,
    server: tokio::task::JoinHandle<Result<(), tonic::transport::Error>>,
    ticker: tokio::task::JoinHandle<()>,
}

impl Running {
    /// The `http(s)://` URL of this coordinator.
    pub fn url(&self) -> String {
        let scheme = if self.coordinator.inner.cfg.tls.is_some() {
            "https"
        } else {
            "http"
        };
        format!("{scheme}://{}", self.addr)
    }

    /// Drains: workers are told to stop, buffers are written, the server stops (each step
    /// bounded, so open connections cannot hang the shutdown).
    pub async fn shutdown(self) {
        self.coordinator.begin_shutdown();
        self.coordinator.flush_all(Duration::from_secs(60)).await;
        let _ = self.stop.send(());
        self.ticker.abort();
        let _ = tokio::time::timeout(Duration::from_secs(3), self.server).await;
    }
}

/// Binds `addr` and serves `coordinator` (token required unless loopback).
pub async fn serve(coordinator: Coordinator, addr: SocketAddr) -> Result<Running, RpcError> {
    let cfg = coordinator.inner.cfg.clone();
    check_listen(&addr, cfg.token.as_deref())?;
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|source| RpcError::Listen {
            addr: addr.to_string(),
            source,
        })?;
    let addr = listener.local_addr().map_err(|source| RpcError::Listen {
        addr: addr.to_string(),
        source,
    })?;
    let inner = SweepServer::new(coordinator.clone())
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let svc = tonic::service::interceptor::InterceptedService::new(
        inner,
        ServerAuth::new(cfg.token.clone()),
    );
    let mut builder = tonic::transport::Server::builder()
        .tcp_nodelay(true)
        .http2_keepalive_interval(Some(Duration::from_secs(10)))
        .http2_keepalive_timeout(Some(Duration::from_secs(20)));
    if let Some(tls) = &cfg.tls {
        builder = builder.tls_config(tls.config()?)?;
    }
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let incoming = tokio_stream::wrappers::TcpListenerStream::new(listener);
    let server = tokio::spawn(builder.add_service(svc).serve_with_incoming_shutdown(
        incoming,
        async {
            let _ = stopped.await;
        },
    ));
    let tick_every =
        (cfg.lease_ttl / 4).clamp(Duration::from_millis(10), Duration::from_millis(250));
    let c2 = coordinator.clone();
    let ticker = tokio::spawn(async move {
        let mut iv = tokio::time::interval(tick_every);
        loop {
            iv.tick().await;
            c2.tick();
        }
    });
    tracing::info!(%addr, auth = cfg.token.is_some(), tls = cfg.tls.is_some(), "coordinator listening");
    Ok(Running {
        addr,
        coordinator,
        stop,
        server,
        ticker,
    })
}
