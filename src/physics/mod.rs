//! Physics modules, one file per swappable module, each an `impl Stage`.

pub mod adaptive_softening;
pub mod cooling;
pub mod density;
pub mod eos;
pub mod external;
pub mod gas_prediction;
pub mod gravity;
pub mod hydro_force;
pub mod jeans;
pub mod sph;
pub mod sph_ranks;
