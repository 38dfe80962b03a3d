//! Physics modules, one file per swappable module, each an `impl Stage`.

pub mod density;
pub mod external;
pub mod gravity;
pub mod softening;
