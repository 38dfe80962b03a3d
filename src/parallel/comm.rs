//! The communicator the distributed code talks through.
//!
//! Without the `mpi` feature, or when the binary was not started by an MPI launcher, there is
//! one rank and every collective is the identity. With the feature and `mpirun`, the world
//! communicator of Open MPI (rsmpi), initialised at the threading level "serialized": the
//! driver of a command (which may run on a worker of its rayon pool) calls MPI, one call at a
//! time, and the parallel loops never do.

#[cfg(feature = "mpi")]
use mpi::traits::*;

/// Nanoseconds this process has spent inside MPI collectives (the waits for slower ranks
/// included).
static IN_MPI_NANOS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Seconds this process has spent inside MPI collectives so far: on several ranks the spread
/// of this over the ranks is the time the faster ones waited.
pub fn seconds_in_mpi() -> f64 {
    IN_MPI_NANOS.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
}

/// `call`, its wall time booked to `seconds_in_mpi`.
#[cfg(feature = "mpi")]
fn in_mpi<T>(call: impl FnOnce() -> T) -> T {
    let t0 = std::time::Instant::now();
    let out = call();
    IN_MPI_NANOS.fetch_add(t0.elapsed().as_nanos() as u64, std::sync::atomic::Ordering::Relaxed);
    out
}

/// The ranks of a run.
pub enum Comm {
    /// One rank, no MPI.
    Serial,
    /// The world communicator of an MPI launch.
    #[cfg(feature = "mpi")]
    Mpi(mpi::topology::SimpleCommunicator),
}

// SAFETY: MPI is initialised at MPI_THREAD_SERIALIZED (checked in `from_environment`), so any
// thread may call it as long as calls do not overlap; galforge calls the communicator only from
// the one thread that drives a command, never from inside a parallel loop.
#[cfg(feature = "mpi")]
unsafe impl Sync for Comm {}
#[cfg(feature = "mpi")]
unsafe impl Send for Comm {}

/// Keeps MPI initialised while it lives (MPI_Finalize when dropped).
pub struct MpiGuard {
    #[cfg(feature = "mpi")]
    _universe: Option<mpi::environment::Universe>,
}

/// True when the process was started by an MPI launcher (Open MPI, MPICH/Hydra, PMIx).
pub fn launched_by_mpirun() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"].iter().any(|v| std::env::var_os(v).is_some())
}

impl Comm {
    /// The communicator of this process: MPI's world when built with the `mpi` feature and
    /// started by `mpirun`, else one serial rank. An MPI launch of a binary built without the
    /// feature is an error, since every rank would run the whole problem on its own.
    pub fn from_environment() -> Result<(Comm, MpiGuard), String> {
        #[cfg(feature = "mpi")]
        if launched_by_mpirun() {
            let (universe, level) = mpi::initialize_with_threading(mpi::Threading::Serialized)
                .ok_or_else(|| "MPI could not be initialised".to_string())?;
            if level < mpi::Threading::Serialized {
                return Err(format!("this MPI library provides threading level {level:?}, galforge needs Serialized"));
            }
            let world = universe.world();
            return Ok((Comm::Mpi(world), MpiGuard { _universe: Some(universe) }));
        }
        #[cfg(not(feature = "mpi"))]
        if launched_by_mpirun() && std::env::var("OMPI_COMM_WORLD_SIZE").is_ok_and(|s| s != "1") {
            return Err("started by mpirun, but this galforge was built without MPI: \
                        build it with `cargo build --release --features mpi`"
                .to_string());
        }
        Ok((Comm::Serial, MpiGuard::none()))
    }

    /// This process's rank, 0-based.
    pub fn rank(&self) -> usize {
        match self {
            Comm::Serial => 0,
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => w.rank() as usize,
        }
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        match self {
            Comm::Serial => 1,
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => w.size() as usize,
        }
    }

    /// Element-wise sum over the ranks, in place.
    pub fn sum_f64(&self, x: &mut [f64]) {
        self.reduce_f64(x, Op::Sum);
    }

    /// Element-wise minimum over the ranks, in place.
    pub fn min_f64(&self, x: &mut [f64]) {
        self.reduce_f64(x, Op::Min);
    }

    /// Element-wise maximum over the ranks, in place.
    pub fn max_f64(&self, x: &mut [f64]) {
        self.reduce_f64(x, Op::Max);
    }

    /// Element-wise sum over the ranks of integer counts, in place.
    pub fn sum_u64(&self, x: &mut [u64]) {
        match self {
            Comm::Serial => {
                let _ = x;
            }
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => {
                let send = x.to_vec();
                in_mpi(|| w.all_reduce_into(&send[..], x, mpi::collective::SystemOperation::sum()));
            }
        }
    }

    fn reduce_f64(&self, x: &mut [f64], op: Op) {
        match self {
            Comm::Serial => {
                let _ = (x, op);
            }
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => {
                use mpi::collective::SystemOperation as S;
                let send = x.to_vec();
                let o = match op {
                    Op::Sum => S::sum(),
                    Op::Min => S::min(),
                    Op::Max => S::max(),
                };
                in_mpi(|| w.all_reduce_into(&send[..], x, o));
            }
        }
    }

    /// Every rank's `mine`, in rank order, on every rank (lengths may differ).
    pub fn all_gather_f64(&self, mine: &[f64]) -> Vec<Vec<f64>> {
        match self {
            Comm::Serial => vec![mine.to_vec()],
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => {
                let mut counts = vec![0 as mpi::Count; w.size() as usize];
                in_mpi(|| w.all_gather_into(&(mine.len() as mpi::Count), &mut counts[..]));
                let displs = displacements(&counts);
                let total = counts.iter().map(|&c| c as usize).sum();
                let mut buf = vec![0.0f64; total];
                {
                    let mut part = mpi::datatype::PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
                    in_mpi(|| w.all_gather_varcount_into(mine, &mut part));
                }
                split(buf, &counts)
            }
        }
    }

    /// Personalised exchange: `send[r]` goes to rank r; returns what each rank sent here, in
    /// rank order (`send.len()` must equal `size()`).
    pub fn all_to_all_f64(&self, send: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        assert_eq!(send.len(), self.size(), "one buffer per rank");
        let counts: Vec<usize> = send.iter().map(Vec::len).collect();
        let (buf, received) = self.all_to_all_flat(send.concat(), &counts);
        let mut out = Vec::with_capacity(received.len());
        let mut at = 0usize;
        for c in received {
            out.push(buf[at..at + c].to_vec());
            at += c;
        }
        out
    }

    /// Personalised exchange of one flat buffer: `send` holds the values for rank 0, then
    /// for rank 1, and so on, `counts[r]` of them for rank r; returns what every rank sent
    /// here, in rank order, as one buffer, and how many values each rank sent. The send buffer
    /// is consumed, so an exchange holds at most one copy of what it sends and one of what it
    /// receives.
    pub fn all_to_all_flat(&self, send: Vec<f64>, counts: &[usize]) -> (Vec<f64>, Vec<usize>) {
        assert_eq!(counts.len(), self.size(), "one count per rank");
        match self {
            Comm::Serial => (send, counts.to_vec()),
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => {
                let send_counts: Vec<mpi::Count> = counts.iter().map(|&c| c as mpi::Count).collect();
                let mut recv_counts = vec![0 as mpi::Count; counts.len()];
                in_mpi(|| w.all_to_all_into(&send_counts[..], &mut recv_counts[..]));
                let (sd, rd) = (displacements(&send_counts), displacements(&recv_counts));
                let total = recv_counts.iter().map(|&c| c as usize).sum();
                let mut buf = vec![0.0f64; total];
                {
                    let s = mpi::datatype::Partition::new(&send[..], &send_counts[..], &sd[..]);
                    let mut r = mpi::datatype::PartitionMut::new(&mut buf[..], &recv_counts[..], &rd[..]);
                    in_mpi(|| w.all_to_all_varcount_into(&s, &mut r));
                }
                (buf, recv_counts.iter().map(|&c| c as usize).collect())
            }
        }
    }

    /// End every rank now with exit code `code` (MPI_Abort): for a failure met by some ranks
    /// only, where the others would wait for them in the next collective.
    pub fn abort(&self, code: i32) -> ! {
        match self {
            Comm::Serial => std::process::exit(code),
            #[cfg(feature = "mpi")]
            Comm::Mpi(w) => w.abort(code),
        }
    }

    /// The first rank's `mine` among the ranks that have one (with that rank), on every rank:
    /// for an outcome that may differ between ranks (each reads its own files), so that every
    /// rank can end with the same error line. Collective.
    pub fn first_message(&self, mine: Option<&str>) -> Option<(usize, String)> {
        if !self.any(mine.is_some()) {
            return None;
        }
        let bytes: Vec<f64> = mine.map_or(Vec::new(), |m| m.bytes().map(f64::from).collect());
        let all = self.all_gather_f64(&bytes);
        let (rank, text) = all.iter().enumerate().find(|(_, b)| !b.is_empty())?;
        let bytes: Vec<u8> = text.iter().map(|&b| b as u8).collect();
        Some((rank, String::from_utf8_lossy(&bytes).into_owned()))
    }

    /// True on every rank when `flag` holds on any rank.
    pub fn any(&self, flag: bool) -> bool {
        let mut x = [f64::from(u8::from(flag))];
        self.max_f64(&mut x);
        x[0] > 0.0
    }
}

#[derive(Clone, Copy)]
enum Op {
    Sum,
    Min,
    Max,
}

#[cfg(feature = "mpi")]
fn displacements(counts: &[mpi::Count]) -> Vec<mpi::Count> {
    counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect()
}

#[cfg(feature = "mpi")]
fn split(buf: Vec<f64>, counts: &[mpi::Count]) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(counts.len());
    let mut at = 0usize;
    for &c in counts {
        out.push(buf[at..at + c as usize].to_vec());
        at += c as usize;
    }
    out
}

impl MpiGuard {
    /// End MPI (MPI_Finalize) now, where a run ends with `std::process::exit`.
    pub fn finalize(self) {
        #[cfg(feature = "mpi")]
        drop(self._universe);
    }

    fn none() -> Self {
        MpiGuard {
            #[cfg(feature = "mpi")]
            _universe: None,
        }
    }
}
