//! The one place where `sweep-mpi` touches the grid, the models and the store.
//!
//! Rank 0 parses the grid, reconciles it with the part files already in the results directory
//! (a point is done exactly when a row holds the id this grid gives it, as on the gRPC path),
//! and publishes outcomes with `sweep_store::write_part` — same columns, ids and part-file
//! naming as the coordinator. Workers rebuild the grid from rank 0's text (so every rank sees
//! the same grid even if the file changes during the job) and evaluate with
//! `sweep_models::Evaluator`, so for deterministic models the values are bit-identical to the
//! gRPC path's.

use std::path::{Path, PathBuf};

use sweep_grid::{Grid, Model, DEFAULT_MAX_POINTS};
use sweep_models::{DemExtra, Evaluator, PointResult, Status};
use sweep_store::{PartMeta, RowBuffer};

use crate::schedule::{Job, Sink};
use crate::wire::{put_f64, put_i64, put_opt, put_str, Reader, Wire};
use crate::{Backend, Config, Error, Opened};

/// Code version written in every part file (the workspace version, as the coordinator writes).
const CODE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The grid/models/store backend of `sweep mpi`.
pub struct GridBackend;

/// A grid and the models it needs.
pub struct GridJob {
    grid: Grid,
    evaluator: Evaluator,
}

fn grid_err(path: &str, e: impl std::fmt::Display) -> Error {
    Error::Grid {
        path: PathBuf::from(path),
        detail: e.to_string(),
    }
}

impl GridJob {
    fn build(grid: Grid) -> Result<GridJob, Error> {
        let closure_rows = match &grid.physics.closure_table {
            Some(c) => Some(
                sweep_store::load_closure_table(&c.path).map_err(|e| grid_err(&grid.file, e))?,
            ),
            None => None,
        };
        let evaluator = Evaluator::new(&grid, closure_rows).map_err(|e| grid_err(&grid.file, e))?;
        Ok(GridJob { grid, evaluator })
    }
}

impl Job for GridJob {
    type Outcome = PointResult;

    fn label(&self, index: u64) -> String {
        match self.grid.point(index) {
            Some(p) => self.grid.point_id(&p).to_hex(),
            None => format!("<index {index} outside the grid>"),
        }
    }

    fn heavy(&self, index: u64) -> bool {
        self.grid
            .point(index)
            .is_some_and(|p| p.model == Model::Dem)
    }

    fn evaluate(&self, index: u64) -> Result<PointResult, Error> {
        let p = self.grid.point(index).ok_or_else(|| Error::Evaluate {
            point: format!("grid index {index}"),
            detail: format!("outside the grid of {} points", self.grid.len()),
        })?;
        Ok(self.evaluator.evaluate(&p))
    }
}

/// Setup message: the grid's label, the directory relative paths resolve against, its text.
fn encode_setup(file: &str, base: &Path, text: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(text.len() + 64);
    put_str(&mut out, file);
    put_str(&mut out, &base.to_string_lossy());
    put_str(&mut out, text);
    out
}

impl Backend for GridBackend {
    type Job = GridJob;
    type Sink = PartSink;

    fn open(config: &Config) -> Result<Opened<GridJob, PartSink>, Error> {
        let path = &config.grid;
        let grid = Grid::from_file(path).map_err(|e| Error::Grid {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        grid.check_limit(config.max_points.unwrap_or(DEFAULT_MAX_POINTS))
            .map_err(|e| Error::Grid {
                path: path.clone(),
                detail: e.to_string(),
            })?;
        let out = match (&config.out, &grid.output) {
            (Some(o), _) => o.clone(),
            (None, Some(o)) => o.clone(),
            (None, None) => {
                return Err(Error::Grid {
                    path: path.clone(),
                    detail: format!(
                        "{}: no `output:` in the grid and no --out given",
                        path.display()
                    ),
                })
            }
        };
        let base = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        let base = std::path::absolute(&base).unwrap_or(base);
        let setup = encode_setup(&grid.file, &base, &grid.text);
        let job = GridJob::build(grid)?;
        let sweep_store::Reconciled {
            done,
            count: already,
            warnings,
        } = reconcile(&job.grid, &out)?;
        for w in warnings {
            eprintln!("sweep mpi: warning: {w}");
        }
        let total = job.grid.len();
        let remaining = total - already;
        let pending = Box::new((0..total).filter(move |&i| !done.get(i)));
        let sink = PartSink::new(&job.grid, out.clone());
        Ok(Opened {
            setup,
            job,
            pending,
            remaining,
            total,
            sink,
            out,
        })
    }

    fn from_setup(setup: &[u8]) -> Result<GridJob, Error> {
        let mut r = Reader::new(setup, "setup");
        let file = r.string("grid file")?;
        let base = PathBuf::from(r.string("base dir")?);
        let text = r.string("grid text")?;
        r.finish()?;
        let grid = Grid::parse(&text, &file, &base).map_err(|e| grid_err(&file, e))?;
        GridJob::build(grid)
    }
}

/// Which points of `grid` already have a row under `out`: the rule is
/// [`sweep_store::reconcile`], shared with the coordinator (a row counts only when its id is the
/// id this grid gives the point at its coordinates; unreadable part files are reported and
/// their points computed again). A directory that cannot be listed is an error here.
pub fn reconcile(grid: &Grid, out: &Path) -> Result<sweep_store::Reconciled, Error> {
    sweep_store::reconcile(grid, out).map_err(|e| Error::Store {
        path: out.to_path_buf(),
        detail: e.to_string(),
    })
}

/// Rank 0's writer: buffers rows and publishes each flush as one atomic part file.
pub struct PartSink {
    grid: Grid,
    meta: PartMeta,
    out: PathBuf,
    rows: RowBuffer,
    /// Part files published so far.
    pub parts: Vec<PathBuf>,
}

impl PartSink {
    fn new(grid: &Grid, out: PathBuf) -> PartSink {
        PartSink {
            grid: grid.clone(),
            meta: PartMeta {
                grid_name: grid.name.clone(),
                grid_yaml: grid.text.clone(),
                code_version: CODE_VERSION.to_string(),
            },
            out,
            rows: RowBuffer::default(),
            parts: Vec::new(),
        }
    }
}

impl Sink<PointResult> for PartSink {
    fn push(&mut self, index: u64, r: PointResult) -> Result<(), Error> {
        let p = self.grid.point(index).ok_or_else(|| Error::Protocol {
            rank: 0,
            detail: format!("result for grid index {index}, outside the grid"),
        })?;
        let id = self.grid.point_id(&p);
        let ph = &self.grid.physics;
        self.rows
            .push(&id, &self.grid.name, &p, ph.mu_dry, ph.mu_lub_inf, &r);
        Ok(())
    }

    fn buffered(&self) -> usize {
        self.rows.len()
    }

    fn flush(&mut self) -> Result<(), Error> {
        if self.rows.is_empty() {
            return Ok(());
        }
        let rows = std::mem::take(&mut self.rows);
        let path =
            sweep_store::write_part(&self.out, &self.meta, rows).map_err(|e| Error::Store {
                path: self.out.clone(),
                detail: e.to_string(),
            })?;
        self.parts.push(path);
        Ok(())
    }
}

fn status_code(s: Status) -> u8 {
    match s {
        Status::Ok => 0,
        Status::NotSteady => 1,
        Status::Failed => 2,
    }
}

impl Wire for PointResult {
    fn encode(&self, out: &mut Vec<u8>) {
        out.push(status_code(self.status));
        let f = |o: &mut Vec<u8>, v: &f64| put_f64(o, *v);
        put_opt(out, self.mu.as_ref(), f);
        put_opt(out, self.phi.as_ref(), f);
        put_opt(out, self.mu_p_eff.as_ref(), f);
        put_opt(out, self.error.as_ref(), |o, s: &String| put_str(o, s));
        put_f64(out, self.wall_time_s);
        put_opt(out, self.dem.as_ref(), |o, d: &DemExtra| {
            for v in [d.mu_stderr, d.phi_stderr, d.i_measured, d.strain] {
                put_f64(o, v);
            }
            put_i64(o, d.steps);
            put_i64(o, d.n_particles);
            o.push(u8::from(d.steady));
            put_f64(o, d.pressure_pa);
            put_f64(o, d.diameter_m);
            put_opt(
                o,
                d.contact_fit.as_ref(),
                |o, (a, b, c): &(f64, f64, f64)| {
                    put_f64(o, *a);
                    put_f64(o, *b);
                    put_f64(o, *c);
                },
            );
        });
    }

    fn decode(r: &mut Reader<'_>) -> Result<Self, Error> {
        let status = match r.u8("status")? {
            0 => Status::Ok,
            1 => Status::NotSteady,
            2 => Status::Failed,
            b => {
                return Err(Error::Wire {
                    message: "results",
                    detail: format!("status code {b}"),
                });
            }
        };
        let mu = r.opt("mu", |r| r.f64("mu"))?;
        let phi = r.opt("phi", |r| r.f64("phi"))?;
        let mu_p_eff = r.opt("mu_p_eff", |r| r.f64("mu_p_eff"))?;
        let error = r.opt("error", |r| r.string("error"))?;
        let wall_time_s = r.f64("wall_time_s")?;
        let dem = r.opt("dem", |r| {
            Ok(DemExtra {
                mu_stderr: r.f64("mu_stderr")?,
                phi_stderr: r.f64("phi_stderr")?,
                i_measured: r.f64("I_measured")?,
                strain: r.f64("strain")?,
                steps: r.i64("steps")?,
                n_particles: r.i64("n_particles")?,
                steady: r.u8("steady")? != 0,
                pressure_pa: r.f64("pressure_Pa")?,
                diameter_m: r.f64("diameter_m")?,
                contact_fit: r.opt("contact_fit", |r| {
                    Ok((r.f64("alpha")?, r.f64("beta")?, r.f64("peak")?))
                })?,
            })
        })?;
        Ok(PointResult {
            status,
            mu,
            phi,
            mu_p_eff,
            error,
            wall_time_s,
            dem,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schedule::{manage, work, Settings};
    use crate::transport::LocalTransport;

    const GRID: &str = "name: mpi-test\nmodels: [meanfield, meanfield_ext]\ngrid:\n  P_over_Pstar: {logspace: [-6, -3, 3]}\n  b_tilde: [5.0]\n  delta_L: [0.9]\n  I: {logspace: [-3, 0, 7]}\n";

    #[test]
    fn point_results_round_trip_bit_exactly() {
        let cases = [
            PointResult {
                status: Status::Ok,
                mu: Some(0.1 + 0.2),
                phi: Some(0.58),
                mu_p_eff: Some(1e-300),
                error: None,
                wall_time_s: 1.5e-6,
                dem: None,
            },
            PointResult::failed("non-finite result", 0.25),
            PointResult {
                status: Status::NotSteady,
                mu: Some(0.37),
                phi: Some(0.59),
                mu_p_eff: None,
                error: Some("not steady after strain 20".into()),
                wall_time_s: 88.0,
                dem: Some(DemExtra {
                    mu_stderr: 0.01,
                    phi_stderr: f64::NAN,
                    i_measured: 0.098,
                    strain: 20.0,
                    steps: 1 << 40,
                    n_particles: 2816,
                    steady: false,
                    pressure_pa: 1000.0,
                    diameter_m: 1e-3,
                    contact_fit: Some((0.55, 2.65, 0.0133)),
                }),
            },
        ];
        for c in cases {
            let mut b = Vec::new();
            c.encode(&mut b);
            let mut r = Reader::new(&b, "results");
            let d = PointResult::decode(&mut r).unwrap();
            r.finish().unwrap();
            // Compare by encoding again: NaN != NaN, but its bits survive.
            let mut b2 = Vec::new();
            d.encode(&mut b2);
            assert_eq!(b, b2);
            assert_eq!(d.status, c.status);
            assert_eq!(d.mu.map(f64::to_bits), c.mu.map(f64::to_bits));
        }
    }

    /// Rank 0 and two workers over channels write the grid, then a second run finds it all
    /// done; removing one part file makes exactly its points pending again.
    #[test]
    fn writes_every_point_once_with_grid_ids_and_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let grid_path = dir.path().join("g.yaml");
        std::fs::write(&grid_path, GRID).unwrap();
        let out = dir.path().join("results");
        let config = Config {
            grid: grid_path.clone(),
            out: Some(out.clone()),
            max_points: None,
            settings: Settings {
                max_batch: 4,
                flush_rows: 10,
                flush_interval: std::time::Duration::from_secs(3600),
                ..Settings::default()
            },
        };
        let run = |config: &Config| {
            let mut ts = LocalTransport::group(3).into_iter();
            let t0 = ts.next().unwrap();
            let hs: Vec<_> = ts
                .map(|t| {
                    std::thread::spawn(move || {
                        let setup = crate::schedule::recv_setup(&t).unwrap();
                        let job = GridBackend::from_setup(&setup).unwrap();
                        work(&t, &job).unwrap()
                    })
                })
                .collect();
            let o = GridBackend::open(config).unwrap();
            crate::schedule::send_setup(&t0, Ok(&o.setup)).unwrap();
            let mut sink = o.sink;
            let stats = manage(
                &t0,
                &o.job,
                o.pending,
                o.remaining,
                &mut sink,
                &config.settings,
            )
            .unwrap();
            let w: u64 = hs.into_iter().map(|h| h.join().unwrap()).sum();
            assert_eq!(w, stats.computed);
            (o.total, o.total - o.remaining, stats.computed, sink.parts)
        };
        let (total, already, computed, parts) = run(&config);
        assert_eq!(total, 42);
        assert_eq!(already, 0);
        assert_eq!(computed, 42);
        assert!(
            parts.len() >= 4,
            "flush_rows = 10 gives several parts: {}",
            parts.len()
        );

        // Every row: the id the grid gives its coordinates, each id once, values as the
        // evaluator gives them.
        let grid = Grid::from_file(&grid_path).unwrap();
        let ev = Evaluator::new(&grid, None).unwrap();
        let mut seen = std::collections::HashSet::new();
        for f in sweep_store::list_parts(&out).unwrap() {
            let (meta, rows) = sweep_store::read_rows(&f).unwrap();
            assert_eq!(meta.grid_name, "mpi-test");
            assert_eq!(meta.grid_yaml, GRID);
            for row in rows {
                let p = grid
                    .find(
                        row.model,
                        row.coords[0],
                        row.coords[1],
                        row.coords[2],
                        row.coords[3],
                    )
                    .unwrap();
                assert_eq!(row.point_id, grid.point_id(&p).to_hex());
                assert!(seen.insert(row.point_id.clone()), "{} twice", row.point_id);
                let r = ev.evaluate(&p);
                assert_eq!(row.mu.map(f64::to_bits), r.mu.map(f64::to_bits));
                assert_eq!(row.phi.map(f64::to_bits), r.phi.map(f64::to_bits));
                assert_eq!(row.status, r.status.as_str());
            }
        }
        assert_eq!(seen.len(), 42);

        let (_, already, computed, parts2) = run(&config);
        assert_eq!((already, computed), (42, 0));
        assert!(parts2.is_empty());

        let n_removed = sweep_store::read_rows(&parts[1]).unwrap().1.len() as u64;
        std::fs::remove_file(&parts[1]).unwrap();
        let (_, already, computed, _) = run(&config);
        assert_eq!(already, 42 - n_removed);
        assert_eq!(computed, n_removed);
    }

    #[test]
    fn a_bad_grid_is_refused_with_its_location() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.yaml");
        std::fs::write(&p, "name: x\nmodels: [meanfield]\ngrid:\n  P_over_Pstar: [1]\n  b_tilde: [5]\n  delta_L: [0.9]\n  I: [0.1]\n  bogus: 1\n").unwrap();
        let config = Config {
            grid: p,
            out: Some(dir.path().join("o")),
            max_points: None,
            settings: Settings::default(),
        };
        let e = GridBackend::open(&config)
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains("bogus") && e.contains(":8:"), "{e}");
    }
}
