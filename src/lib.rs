//! # galforge
//!
//! A hybrid N-body/SPH code for isolated galaxy formation and for studies of how the SPH
//! formulation shapes the answer. Collisionless dark matter moves under self-gravity; gas will
//! be evolved with SPH and radiative cooling as later modules land.
//!
//! ## One step
//! ```text
//!  snapshots due before the next sync point (drift + predicted velocities)
//!  drift all particles to the next sync point of the integer timeline
//!  active set = particles whose power-of-two step ends now
//!  forces: Pipeline stages in order (gravity, external potential, ...)
//!  second half-kick (active) -> timestep votes -> new bins -> first half-kick (active)
//!  diagnostics row, log line, snapshots due now, Peano-Hilbert re-sort, checkpoint
//! ```
//!
//! ## Module map
//! - [`config`]: TOML configuration, strict, one declaration per key.
//! - [`units`]: internal units and cgs conversion.
//! - [`particles`]: struct-of-arrays storage, gas first; space-filling-curve reorder.
//! - [`pipeline`]: the `Stage` trait, step context, timers.
//! - [`tree`]: the octree (Peano-Hilbert build, refresh, multipoles, gravity walk) and its stage.
//! - [`physics`]: stages (gravity by tree or direct summation with spline softening, external potentials).
//! - [`integrate`]: integer timeline, kicks and drifts, timestep bins.
//! - [`io`]: snapshot fields, HDF5 snapshots, initial-condition reading, checkpoints.
//! - [`ic`]: initial-condition generators.
//! - [`analysis`]: snapshot summaries.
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
pub mod particles;
pub mod physics;
pub mod pipeline;
pub mod simulation;
pub mod tree;
pub mod units;
