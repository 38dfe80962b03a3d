//! Analysis of snapshots: summaries now; profiles and analytic solutions as the physics lands.

pub mod info;
pub mod riemann;
pub mod sedov;
