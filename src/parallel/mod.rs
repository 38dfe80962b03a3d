//! Distributed memory: MPI ranks, each holding the particles of one segment of the
//! Peano-Hilbert curve (the design of GADGET-2, Springel 2005, MNRAS 364, 1105, sec. 4).
//!
//! - [`comm`]: the communicator, one rank without MPI (`Comm::Serial`) or the ranks of
//!   `mpirun` with the `mpi` cargo feature; collectives over plain `f64`/`u64` buffers.
//! - [`domain`]: the decomposition: splitting keys of the Peano-Hilbert curve that give every
//!   rank an equal share of the work weights, found by bisection over the key range with one
//!   reduction per round (no rank ever holds all keys), and the exchange that moves each
//!   particle to its rank.
//! - [`particles`]: the first distribution of the initial conditions' particles.
//! - [`gravity`]: forces on a rank's targets from every rank's particles, through the
//!   essential trees that the other ranks export for this rank's domain (`tree::essential`).
//! - [`ghost_gas`]: the other ranks' gas that this rank's SPH targets read, as rows after its
//!   own gas (`tree::ghosts` finds them; `physics::sph_ranks` runs the loops over them).

pub mod comm;
pub mod domain;
pub mod ghost_gas;
pub mod gravity;
pub mod particles;

pub use comm::Comm;

static WORLD: std::sync::OnceLock<Comm> = std::sync::OnceLock::new();

/// The ranks of this process: what `set_world` was given, else one serial rank.
pub fn world() -> &'static Comm {
    WORLD.get_or_init(|| Comm::Serial)
}

/// Make `comm` the world of this process (once, before anything calls `world`); returns it
/// back if the world was already set.
pub fn set_world(comm: Comm) -> Result<(), Comm> {
    WORLD.set(comm)
}
