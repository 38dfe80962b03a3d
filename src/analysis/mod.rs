//! Analysis of snapshots: summaries now; profiles and analytic solutions as the physics lands.

pub mod analyze;
pub mod clumps;
pub mod info;
pub mod kh_linear;
pub mod plot;
pub mod riemann;
pub mod sedov;
