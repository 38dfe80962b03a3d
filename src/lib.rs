//! # galforge
//!
//! A hybrid N-body/SPH code for isolated galaxy formation and for studies of how the SPH
//! formulation shapes the answer. Collisionless dark matter moves under self-gravity; gas is
//! evolved with SPH (three formulations) and cools radiatively (tabulated Lambda(u, rho)).
//!
//! ## One step
//! ```text
//!  snapshots due before the next sync point (drift + predicted velocities)
//!  drift all particles to the next sync point of the integer timeline; stages predict
//!    their quantities (gas density, h, A or u) for every particle
//!  active set = particles whose power-of-two step ends now (from per-bin lists, O(active));
//!    kicks, cooling and the limiter's bookkeeping touch only those
//!  forces: Pipeline stages in order (tree, density, hydro, gravity, external potential,
//!    cooling)
//!  second half-kick (active; v and the stages' variables, then radiative cooling over the
//!    half step) -> timestep votes -> new bins -> limiter (bin caps, wake-ups of inactive
//!    gas) -> first half-kick (active; hydro rate, then cooling)
//!  diagnostics row, log line, snapshots due now, Peano-Hilbert re-sort, checkpoint
//! ```
//!
//! ## Module map
//! - [`config`]: TOML configuration, strict, one declaration per key.
//! - [`units`]: internal units and cgs conversion.
//! - [`particles`]: struct-of-arrays storage, gas first; space-filling-curve reorder.
//! - [`pipeline`]: the `Stage` trait, step context, active set and per-bin lists, timers.
//! - [`stages`]: the registry that builds the pipeline a configuration asks for.
//! - [`tree`]: the octree (Peano-Hilbert build, refresh, multipoles, gravity walk), the
//!   neighbour search with walks shared by groups of nearby targets, and its stage.
//! - [`physics`]: stages (SPH density and forces, equation of state, gravity by tree or direct
//!   summation with spline softening, external potentials, radiative cooling with its tables
//!   and exact integration).
//! - [`kernel`]: SPH kernels (cubic spline, Wendland C2 and C4), softening kernels, and the
//!   ASPH smoothing tensor's kernel, shape, evolution and limits (used by the density and
//!   force loops with `hydro.smoothing = "asph"`).
//! - [`simd`]: run-time choice of AVX2 copies of the generic SPH neighbour loops.
//! - [`integrate`]: integer timeline, kicks and drifts, timestep bins.
//! - [`io`]: snapshot fields, HDF5 snapshots, initial-condition reading, checkpoints.
//! - [`ic`]: initial-condition generators (halos, the disk-galaxy halo of live dark matter and
//!   hydrostatic rotating gas, equilibrium disk galaxies with stars on stationary orbit phases,
//!   orbits, gas test problems, glass).
//! - [`analysis`]: snapshot summaries, analytic solutions (Riemann, Sedov-Taylor, KH linear
//!   theory), `galforge analyze` (test problems, cooling, galaxies) and PNG figures (plotters).
//! - [`study`]: studies made of many runs (`galforge study overcooling`).
//! - [`parallel`]: MPI ranks (`--features mpi`): the communicator, the Peano-Hilbert domain
//!   decomposition and particle exchange, gravity through imported essential trees.
//! - [`bench`]: `galforge bench gravity|hydro|steps`.
//! - [`simulation`]: the run loop. [`diagnostics`]: conserved quantities and the log.

// `!(x > 0.0)` is used on purpose: unlike `x <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod analysis;
pub mod bench;
pub mod cli;
pub mod config;
pub mod diagnostics;
pub mod error;
pub mod ic;
pub mod integrate;
pub mod io;
pub mod kernel;
pub mod math;
pub mod parallel;
pub mod particles;
pub mod physics;
pub mod pipeline;
pub mod simd;
pub mod simulation;
pub mod stages;
pub mod study;
pub mod tree;
pub mod units;
