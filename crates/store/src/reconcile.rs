//! Reconciliation: which points of a grid already have a result in an output directory.
//!
//! This is the one rule shared by the coordinator (`sweep-rpc`) and `sweep mpi`: the results
//! on disk are the truth, and a point is done exactly when some row holds the id this grid
//! gives the point at that row's model and coordinates (same model, coordinates and
//! settings). Unreadable part files are reported and their points treated as missing, so they
//! are computed again.

use crate::StoreError;
use std::collections::HashMap;
use std::path::Path;
use sweep_grid::{Grid, Model};

/// A fixed-size bit set over grid indices (1.25 MB for 10⁷ points).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointSet {
    words: Vec<u64>,
    len: u64,
}

impl PointSet {
    /// An empty set over indices `0..n`.
    pub fn new(n: u64) -> PointSet {
        PointSet {
            words: vec![0; n.div_ceil(64) as usize],
            len: n,
        }
    }

    /// The number of indices it covers (not the number set).
    pub fn capacity(&self) -> u64 {
        self.len
    }

    /// Whether `i` is set (false beyond the capacity).
    pub fn get(&self, i: u64) -> bool {
        i < self.len && self.words[(i / 64) as usize] >> (i % 64) & 1 == 1
    }

    /// Sets `i`; true if it was not set before (false, and nothing set, beyond the capacity).
    pub fn set(&mut self, i: u64) -> bool {
        if i >= self.len {
            return false;
        }
        let w = &mut self.words[(i / 64) as usize];
        let m = 1u64 << (i % 64);
        let fresh = *w & m == 0;
        *w |= m;
        fresh
    }

    /// Clears `i` (nothing beyond the capacity).
    pub fn clear(&mut self, i: u64) {
        if i < self.len {
            self.words[(i / 64) as usize] &= !(1u64 << (i % 64));
        }
    }
}

/// What [`reconcile`] found.
#[derive(Clone, Debug)]
pub struct Reconciled {
    /// Grid indices that already have a result.
    pub done: PointSet,
    /// How many are set in `done`.
    pub count: u64,
    /// One line per part file that could not be read (its points count as missing).
    pub warnings: Vec<String>,
}

/// Grid coordinates → grid index. Matching is by the bits of each coordinate, since point ids
/// hash bits too.
struct AxisIndex {
    models: HashMap<Model, u64>,
    axes: [HashMap<u64, u64>; 4],
    lens: [u64; 4],
}

impl AxisIndex {
    fn new(g: &Grid) -> AxisIndex {
        let m = |v: &[f64]| -> HashMap<u64, u64> {
            v.iter()
                .enumerate()
                .map(|(k, x)| (x.to_bits(), k as u64))
                .collect()
        };
        let a = &g.axes;
        AxisIndex {
            models: g
                .models
                .iter()
                .enumerate()
                .map(|(k, m)| (*m, k as u64))
                .collect(),
            axes: [m(&a.p_over_pstar), m(&a.b_tilde), m(&a.delta_l), m(&a.i)],
            lens: [
                a.p_over_pstar.len() as u64,
                a.b_tilde.len() as u64,
                a.delta_l.len() as u64,
                a.i.len() as u64,
            ],
        }
    }

    fn index(&self, model: Model, c: [f64; 4]) -> Option<u64> {
        let mut idx = *self.models.get(&model)?;
        for ((axis, len), x) in self.axes.iter().zip(self.lens).zip(c) {
            idx = idx * len + *axis.get(&x.to_bits())?;
        }
        Some(idx)
    }
}

/// Which points of `grid` already have a row under `out_dir`. A row counts only when its id is
/// the id this grid gives that point; rows of other grids sharing the directory are ignored.
/// A part file that cannot be read is named in [`Reconciled::warnings`] and its points are
/// treated as missing. A missing directory means nothing is done.
///
/// # Errors
/// Only when the directory itself cannot be listed ([`StoreError::Io`]); callers decide
/// whether that is fatal (`sweep mpi`) or a warning (the coordinator).
pub fn reconcile(grid: &Grid, out_dir: &Path) -> Result<Reconciled, StoreError> {
    let mut done = PointSet::new(grid.len());
    let mut count = 0u64;
    let mut warnings = Vec::new();
    let files = crate::list_parts(out_dir)?;
    if files.is_empty() {
        return Ok(Reconciled {
            done,
            count,
            warnings,
        });
    }
    let ax = AxisIndex::new(grid);
    for f in files {
        let k = match crate::read_keys(&f) {
            Ok(k) => k,
            Err(e) => {
                warnings.push(format!("{e}; its points are treated as missing"));
                continue;
            }
        };
        for r in 0..k.point_id.len() {
            let c = [k.p_over_pstar[r], k.b_tilde[r], k.delta_l[r], k.i[r]];
            let Some(idx) = ax.index(k.model[r], c) else {
                continue;
            };
            let Some(p) = grid.point(idx) else { continue };
            if grid.point_id(&p).0 == k.point_id[r] && done.set(idx) {
                count += 1;
            }
        }
    }
    Ok(Reconciled {
        done,
        count,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{write_part, PartMeta, RowBuffer};
    use sweep_models::{PointResult, Status};

    /// 2 models × 3 b̃ × 2 I = 12 points.
    const GRID: &str = "name: r\nmodels: [meanfield, meanfield_ext]\ngrid:\n  P_over_Pstar: [1e-5]\n  b_tilde: [1, 2, 3.5]\n  delta_L: [0.9]\n  I: [0.01, 0.1]\n";

    fn ok() -> PointResult {
        PointResult {
            status: Status::Ok,
            mu: Some(0.4),
            phi: Some(0.6),
            mu_p_eff: Some(0.3),
            error: None,
            wall_time_s: 1e-6,
            dem: None,
        }
    }

    #[test]
    fn a_point_is_done_exactly_when_a_row_holds_its_id() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("results");
        let g = Grid::parse(GRID, "r.yaml", Path::new(".")).unwrap();
        assert_eq!(g.len(), 12);
        let meta = PartMeta {
            grid_name: "r".into(),
            grid_yaml: GRID.into(),
            code_version: "test".into(),
        };
        let pt = |i| g.point(i).unwrap();
        // Part 1: points 1 and 7; point 4's coordinates under point 5's id (not counted).
        let mut buf = RowBuffer::default();
        for i in [1, 7] {
            buf.push(&g.point_id(&pt(i)), "s", &pt(i), 0.5, 0.05, &ok());
        }
        buf.push(&g.point_id(&pt(5)), "s", &pt(4), 0.5, 0.05, &ok());
        write_part(&out, &meta, buf).unwrap();
        // Part 2: point 7 again (counted once) and point 11.
        let mut buf = RowBuffer::default();
        for i in [7, 11] {
            buf.push(&g.point_id(&pt(i)), "s", &pt(i), 0.5, 0.05, &ok());
        }
        write_part(&out, &meta, buf).unwrap();
        // A corrupt part: a warning naming it, no points.
        let bad = out.join("part-bad.parquet");
        std::fs::write(&bad, b"not parquet").unwrap();

        let r = reconcile(&g, &out).unwrap();
        let done: Vec<u64> = (0..g.len()).filter(|&i| r.done.get(i)).collect();
        assert_eq!(done, vec![1, 7, 11]);
        assert_eq!(r.count, 3);
        assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
        assert!(
            r.warnings[0].contains(&bad.display().to_string())
                && r.warnings[0].ends_with("its points are treated as missing"),
            "{:?}",
            r.warnings
        );

        // A missing directory: nothing done, no warning.
        let r = reconcile(&g, &dir.path().join("none")).unwrap();
        assert_eq!((r.count, r.warnings.len()), (0, 0));
        // A path that is a file cannot be listed: an error naming it.
        let e = reconcile(&g, &bad).unwrap_err();
        assert!(e.to_string().contains("part-bad.parquet"), "{e}");
    }

    #[test]
    fn point_set_counts_fresh_bits_and_ignores_out_of_range() {
        let mut s = PointSet::new(130);
        assert!(s.set(0));
        assert!(s.set(129));
        assert!(!s.set(129), "second set of the same index is not fresh");
        assert!(!s.set(130), "beyond the capacity nothing is set");
        assert!(s.get(0) && s.get(129) && !s.get(64) && !s.get(130));
        s.clear(129);
        assert!(!s.get(129));
        assert_eq!(s.capacity(), 130);
    }
}
