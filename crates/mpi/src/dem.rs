//! One DEM point across MPI ranks (issue 7, item 4): [`sweep_dem::exchange::Exchange`] over
//! `MPI_COMM_WORLD`, so that [`sweep_dem::Engine::new_distributed`] runs one slab per rank with
//! its halos, migrants (with their tangential history) and wall forces exchanged over MPI.

use std::sync::Arc;

use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::*;
use mpi::Count;
use sweep_dem::exchange::Exchange;

use crate::Error;

/// [`Exchange`] over an MPI communicator.
pub struct MpiExchange {
    world: SimpleCommunicator,
}

// SAFETY: MPI is initialised with `Threading::Funneled` and a distributed engine runs with a
// team of one thread, on the thread that built it (the main thread), so the communicator is
// only ever used from that thread; the `Send + Sync` bounds of `Exchange` exist for the
// threaded engine, which never holds an `MpiExchange`.
unsafe impl Send for MpiExchange {}
// SAFETY: see the `Send` impl above.
unsafe impl Sync for MpiExchange {}

fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect()
}

/// Cuts a receive buffer into the messages of each rank (the trailing padding byte is ignored).
fn split(buf: Vec<u8>, counts: &[Count]) -> Vec<Vec<u8>> {
    let mut out = Vec::with_capacity(counts.len());
    let mut at = 0usize;
    for &c in counts {
        out.push(buf[at..at + c as usize].to_vec());
        at += c as usize;
    }
    out
}

fn count(len: usize) -> Count {
    // A slab's message is at most a few MB; more than 2 GiB would be a broken run.
    Count::try_from(len).expect("DEM message between ranks larger than 2 GiB")
}

impl Exchange for MpiExchange {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn all_to_all(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        let n = self.size();
        assert_eq!(out.len(), n, "all_to_all needs one buffer per rank");
        let send_counts: Vec<Count> = out.iter().map(|b| count(b.len())).collect();
        let mut recv_counts = vec![0 as Count; n];
        self.world
            .all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        // One uncounted byte at the end of each buffer: two empty `Vec`s share one dangling
        // pointer, and OpenMPI refuses send == receive buffer (MPI_ERR_ARG).
        let mut send = out.concat();
        send.push(0);
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        let mut recv = vec![0u8; total + 1];
        {
            let sd = displacements(&send_counts);
            let rd = displacements(&recv_counts);
            let sp = Partition::new(&send[..], &send_counts[..], &sd[..]);
            let mut rp = PartitionMut::new(&mut recv[..], &recv_counts[..], &rd[..]);
            self.world.all_to_all_varcount_into(&sp, &mut rp);
        }
        split(recv, &recv_counts)
    }

    fn all_gather(&self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let n = self.size();
        let my_count = count(mine.len());
        let mut counts = vec![0 as Count; n];
        self.world.all_gather_into(&my_count, &mut counts[..]);
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        // See `all_to_all` for the extra byte.
        let mut recv = vec![0u8; total + 1];
        let mut mine = mine;
        mine.push(0);
        {
            let d = displacements(&counts);
            let mut rp = PartitionMut::new(&mut recv[..], &counts[..], &d[..]);
            self.world
                .all_gather_varcount_into(&mine[..mine.len() - 1], &mut rp);
        }
        split(recv, &counts)
    }
}

/// Runs `f(exchange, rank)` on every rank of `mpirun -n N sweep dem-point ...`: initialises
/// MPI, installs the hook that aborts the whole job on a panic (naming the rank), and finalises
/// after `f` returns. `f` must drop every engine it built before returning.
pub fn with_world<R>(f: impl FnOnce(Arc<dyn Exchange>, usize) -> R) -> Result<R, Error> {
    let (universe, _level) =
        mpi::initialize_with_threading(mpi::Threading::Funneled).ok_or(Error::Init)?;
    let world = universe.world();
    let rank = world.rank() as usize;
    crate::abort::install_panic_hook(rank as u32);
    let exchange: Arc<dyn Exchange> = Arc::new(MpiExchange { world });
    let r = f(exchange, rank);
    // Restore the default hook so a panic after MPI_Finalize does not call MPI.
    let _ = std::panic::take_hook();
    drop(universe);
    Ok(r)
}
