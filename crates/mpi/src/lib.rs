//! Sweeps and DEM points over MPI ranks (behind the `mpi` feature of the `sweep` binary).
//!
//! `mpirun -n N sweep mpi GRID.yaml` runs a grid as manager/worker:
//!
//! * **Rank 0** reads the grid, reconciles it with the results already on disk (resume: a point
//!   is done exactly when a part file holds its id), sends the grid text to every worker, hands
//!   out batches of grid indices on request ([`schedule`]), and publishes the outcomes as Parquet
//!   part files through `sweep-store`, the same layout, ids and values as the gRPC path. It does
//!   not evaluate points while other ranks exist: it answers requests within ~2 ms and sleeps
//!   between them, so with `-n 2` one rank computes and rank 0 costs almost no CPU (on a 2-core
//!   machine use `-n 3 --oversubscribe` to compute on both cores). With `-n 1` rank 0 computes
//!   everything itself.
//! * **Workers** rebuild the grid from rank 0's text, evaluate each index with `sweep-models`
//!   and send the outcomes back.
//! * **Failure** on any rank (a panic, or an error of the machinery) prints the rank and the
//!   point and calls `MPI_Abort` ([`abort`]); published part files stay valid and a rerun
//!   resumes. A model that fails on a point is not a failure of the job: the point gets a
//!   `failed` row, as on the gRPC path.
//!
//! The transport-independent parts are [`wire`] (the byte codec) and [`schedule`] (the
//! protocol), tested in-process over [`transport::LocalTransport`]; everything that touches the
//! grid, the models and the store is in [`backend`].

pub mod abort;
pub mod backend;
pub mod dem;
pub mod schedule;
pub mod transport;
pub mod wire;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

pub use schedule::{Job, Settings, Sink, Stats};
pub use transport::{LocalTransport, MpiTransport, Tag, Transport};

/// Everything that can go wrong in `sweep-mpi`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// MPI could not be initialised (not started by `mpirun`/`srun`, or initialised twice).
    #[error("MPI could not be initialised (start the job with mpirun or srun --mpi=pmix)")]
    Init,
    /// A malformed message between ranks.
    #[error("malformed {message} message: {detail}")]
    Wire {
        /// Which message.
        message: &'static str,
        /// What was wrong.
        detail: String,
    },
    /// A message out of protocol.
    #[error("protocol error on rank {rank}: {detail}")]
    Protocol {
        /// The rank that noticed.
        rank: u32,
        /// What happened.
        detail: String,
    },
    /// Rank 0 could not start the job; its own error is printed by rank 0.
    #[error("rank 0 could not start the job (its error is printed by rank 0)")]
    Refused(
        /// Rank 0's reason.
        String,
    ),
    /// The grid file could not be read, parsed or expanded (`detail` names the file, line and
    /// column, as the grid crate reports them).
    #[error("{detail}")]
    Grid {
        /// The grid file.
        path: PathBuf,
        /// The grid crate's message (file, line, column, key).
        detail: String,
    },
    /// Reading or writing results failed (`detail` names the file, as the store reports it).
    #[error("{detail}")]
    Store {
        /// The results directory.
        path: PathBuf,
        /// The store crate's message.
        detail: String,
    },
    /// Evaluating a point failed in a way that is not a property of the point.
    #[error("evaluating {point}: {detail}")]
    Evaluate {
        /// Point id.
        point: String,
        /// What failed.
        detail: String,
    },
}

/// What `sweep mpi` was asked to do.
#[derive(Clone, Debug)]
pub struct Config {
    /// The grid file.
    pub grid: PathBuf,
    /// Output directory overriding the grid's `output`.
    pub out: Option<PathBuf>,
    /// Largest number of points the grid may expand to (the grid crate's default when `None`).
    pub max_points: Option<u64>,
    /// Batching and flushing.
    pub settings: Settings,
}

/// What one rank did.
#[derive(Clone, Debug)]
pub struct Report {
    /// This rank.
    pub rank: u32,
    /// Number of ranks.
    pub size: u32,
    /// Points in the grid (rank 0 only; 0 elsewhere).
    pub total: u64,
    /// Points already on disk when the job started (rank 0 only).
    pub already_done: u64,
    /// Points evaluated (rank 0: published; workers: evaluated by this rank).
    pub computed: u64,
    /// Whether rank 0 stopped early on SIGUSR1/SIGTERM (points are left; a rerun resumes).
    pub drained: bool,
    /// Where the results went (rank 0 only).
    pub out: Option<PathBuf>,
    /// Wall time of this rank.
    pub elapsed: Duration,
}

/// What rank 0 has after opening a job.
pub struct Opened<J: Job, S> {
    /// Sent to every worker, which rebuilds the job from it with [`Backend::from_setup`].
    pub setup: Vec<u8>,
    /// The job.
    pub job: J,
    /// Grid indices without a result on disk, in grid order.
    pub pending: Box<dyn Iterator<Item = u64>>,
    /// How many `pending` yields.
    pub remaining: u64,
    /// Points in the grid.
    pub total: u64,
    /// Where outcomes go.
    pub sink: S,
    /// The results directory.
    pub out: PathBuf,
}

/// The seam between the MPI machinery and what a point is.
pub trait Backend {
    /// The job both sides run.
    type Job: Job + Send + Sync + 'static;
    /// Rank 0's writer.
    type Sink: Sink<<Self::Job as Job>::Outcome>;
    /// Rank 0: read the grid and reconcile with the results on disk.
    fn open(config: &Config) -> Result<Opened<Self::Job, Self::Sink>, Error>;
    /// A worker: rebuild the job from rank 0's setup bytes.
    fn from_setup(setup: &[u8]) -> Result<Self::Job, Error>;
}

/// Run one rank of a job over any transport. Errors after the setup are fatal for the whole
/// job: they are printed with the rank and the point and the job is aborted by `fail`.
pub fn run_on<B: Backend, T: Transport>(
    t: &T,
    config: &Config,
    fail: &dyn Fn(u32, &Error) -> Error,
) -> Result<Report, Error> {
    let start = Instant::now();
    let rank = t.rank();
    let size = t.size();
    if rank == 0 {
        let opened = match B::open(config) {
            Ok(o) => o,
            Err(e) => {
                send_setup_or(t, Err(&e.to_string()), fail)?;
                return Err(e);
            }
        };
        send_setup_or(t, Ok(&opened.setup), fail)?;
        let job = Arc::new(opened.job);
        let labels = Arc::clone(&job);
        abort::set_labeler(move |i| labels.label(i));
        let mut sink = opened.sink;
        let stats = schedule::manage(
            t,
            job.as_ref(),
            opened.pending,
            opened.remaining,
            &mut sink,
            &config.settings,
        )
        .map_err(|e| fail(0, &e))?;
        Ok(Report {
            rank,
            size,
            total: opened.total,
            already_done: opened.total - opened.remaining,
            computed: stats.computed,
            drained: stats.drained,
            out: Some(opened.out),
            elapsed: start.elapsed(),
        })
    } else {
        let setup = schedule::recv_setup(t)?;
        let job = Arc::new(B::from_setup(&setup).map_err(|e| fail(rank, &e))?);
        let labels = Arc::clone(&job);
        abort::set_labeler(move |i| labels.label(i));
        let computed = schedule::work(t, job.as_ref()).map_err(|e| fail(rank, &e))?;
        Ok(Report {
            rank,
            size,
            total: 0,
            already_done: 0,
            computed,
            drained: false,
            out: None,
            elapsed: start.elapsed(),
        })
    }
}

fn send_setup_or<T: Transport>(
    t: &T,
    setup: Result<&[u8], &str>,
    fail: &dyn Fn(u32, &Error) -> Error,
) -> Result<(), Error> {
    schedule::send_setup(t, setup).map_err(|e| fail(0, &e))
}

/// Run this process's rank of `mpirun -n N sweep mpi`: initialise MPI, install the abort hook,
/// run [`run_on`] over `MPI_COMM_WORLD` with the grid/models/store backend, finalise.
pub fn run(config: &Config) -> Result<Report, Error> {
    // Funneled: only the main thread calls MPI; rayon threads inside a DEM point do not.
    let (universe, _level) =
        mpi::initialize_with_threading(mpi::Threading::Funneled).ok_or(Error::Init)?;
    let t = MpiTransport::new(&universe);
    abort::install_panic_hook(t.rank());
    abort::install_drain_handler();
    let config = Config {
        settings: Settings {
            stop: abort::drain_requested,
            ..config.settings.clone()
        },
        ..config.clone()
    };
    let report = run_on::<backend::GridBackend, _>(&t, &config, &|rank, e| abort::fail(rank, e));
    // Restore the default hook so a panic after MPI_Finalize does not call MPI.
    let _ = std::panic::take_hook();
    drop(universe);
    report
}
