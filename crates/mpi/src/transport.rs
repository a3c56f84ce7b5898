//! The transport seam: the manager/worker protocol sees only [`Transport`], so the scheduling
//! logic is tested in-process over channels ([`LocalTransport`]) and runs over MPI in production
//! ([`MpiTransport`]).

use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::Error;

/// What a message is. Values are MPI tags.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(i32)]
pub enum Tag {
    /// Rank 0 → worker: the job description (grid text and settings), or a refusal.
    Setup = 1,
    /// Rank 0 → worker: a batch of grid indices to evaluate; an empty batch means stop.
    Work = 2,
    /// Worker → rank 0: outcomes of the last batch (empty on the first message: "ready").
    Results = 3,
}

impl Tag {
    fn from_i32(t: i32) -> Option<Tag> {
        match t {
            1 => Some(Tag::Setup),
            2 => Some(Tag::Work),
            3 => Some(Tag::Results),
            _ => None,
        }
    }
}

/// One received message.
#[derive(Debug)]
pub struct Envelope {
    /// Sending rank.
    pub from: u32,
    /// Its kind.
    pub tag: Tag,
    /// Its payload.
    pub bytes: Vec<u8>,
}

/// Point-to-point messaging between ranks.
pub trait Transport {
    /// This process's rank.
    fn rank(&self) -> u32;
    /// Number of ranks.
    fn size(&self) -> u32;
    /// Send `bytes` to rank `to`.
    fn send(&self, to: u32, tag: Tag, bytes: &[u8]) -> Result<(), Error>;
    /// A waiting message from any rank, or `None` at once if there is none.
    fn try_recv(&self) -> Result<Option<Envelope>, Error>;

    /// Wait for a message, polling with a short sleep.
    ///
    /// Why poll: OpenMPI's blocking receive spins a core at 100 %. Rank 0 waits most of the time
    /// and the machines this runs on often have as many ranks as cores, so it sleeps between
    /// probes instead (50 µs growing to 2 ms: a worker's request is answered within ~2 ms, which
    /// is nothing next to a batch of evaluations).
    fn recv(&self) -> Result<Envelope, Error> {
        let mut nap = Duration::from_micros(50);
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(m);
            }
            std::thread::sleep(nap);
            nap = (nap * 2).min(Duration::from_millis(2));
        }
    }

    /// Like [`Transport::recv`] but gives up after `timeout` (used by the tests).
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Envelope>, Error> {
        let start = Instant::now();
        let mut nap = Duration::from_micros(50);
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(Some(m));
            }
            if start.elapsed() >= timeout {
                return Ok(None);
            }
            std::thread::sleep(nap);
            nap = (nap * 2).min(Duration::from_millis(2));
        }
    }
}

/// In-process transport over channels: one per simulated rank, each on its own thread.
pub struct LocalTransport {
    rank: u32,
    senders: Vec<mpsc::Sender<Envelope>>,
    inbox: mpsc::Receiver<Envelope>,
}

impl LocalTransport {
    /// A fully connected set of `n` ranks.
    pub fn group(n: u32) -> Vec<LocalTransport> {
        let (senders, receivers): (Vec<_>, Vec<_>) = (0..n).map(|_| mpsc::channel()).unzip();
        receivers
            .into_iter()
            .enumerate()
            .map(|(rank, inbox)| LocalTransport {
                rank: rank as u32,
                senders: senders.clone(),
                inbox,
            })
            .collect()
    }
}

impl Transport for LocalTransport {
    fn rank(&self) -> u32 {
        self.rank
    }
    fn size(&self) -> u32 {
        self.senders.len() as u32
    }
    fn send(&self, to: u32, tag: Tag, bytes: &[u8]) -> Result<(), Error> {
        let s = self.senders.get(to as usize).ok_or(Error::Protocol {
            rank: self.rank,
            detail: format!("send to rank {to} of {}", self.senders.len()),
        })?;
        s.send(Envelope {
            from: self.rank,
            tag,
            bytes: bytes.to_vec(),
        })
        .map_err(|_| Error::Protocol {
            rank: self.rank,
            detail: format!("rank {to} has exited"),
        })
    }
    fn try_recv(&self) -> Result<Option<Envelope>, Error> {
        match self.inbox.try_recv() {
            Ok(m) => Ok(Some(m)),
            Err(mpsc::TryRecvError::Empty) => Ok(None),
            // Every sender gone: nothing will ever arrive; report rather than spin forever.
            Err(mpsc::TryRecvError::Disconnected) => Err(Error::Protocol {
                rank: self.rank,
                detail: "all peers have exited".into(),
            }),
        }
    }
}

/// MPI transport over `MPI_COMM_WORLD`.
pub struct MpiTransport {
    world: mpi::topology::SimpleCommunicator,
}

impl MpiTransport {
    /// Wrap the world communicator of an initialised universe.
    pub fn new(universe: &mpi::environment::Universe) -> Self {
        Self {
            world: universe.world(),
        }
    }
}

impl Transport for MpiTransport {
    fn rank(&self) -> u32 {
        use mpi::topology::Communicator;
        self.world.rank() as u32
    }
    fn size(&self) -> u32 {
        use mpi::topology::Communicator;
        self.world.size() as u32
    }
    fn send(&self, to: u32, tag: Tag, bytes: &[u8]) -> Result<(), Error> {
        use mpi::point_to_point::Destination;
        use mpi::topology::Communicator;
        // MPI_Send; the protocol is strictly request/response per worker, so a blocking
        // (possibly rendezvous) send never waits on a peer that is itself sending to us.
        self.world
            .process_at_rank(to as i32)
            .send_with_tag(bytes, tag as i32);
        Ok(())
    }
    fn try_recv(&self) -> Result<Option<Envelope>, Error> {
        use mpi::point_to_point::{MatchedReceiveVec, Source};
        use mpi::topology::Communicator;
        // A matched probe, so the message probed is the one received.
        let Some(probed) = self.world.any_process().immediate_matched_probe() else {
            return Ok(None);
        };
        let (bytes, status) = probed.matched_receive_vec::<u8>();
        let tag = Tag::from_i32(status.tag()).ok_or(Error::Protocol {
            rank: self.rank(),
            detail: format!(
                "unknown MPI tag {} from rank {}",
                status.tag(),
                status.source_rank()
            ),
        })?;
        Ok(Some(Envelope {
            from: status.source_rank() as u32,
            tag,
            bytes,
        }))
    }
}
