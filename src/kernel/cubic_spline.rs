//! The cubic B-spline kernel of Monaghan & Lattanzio (1985) in the form of the lecture notes
//! and GADGET-2 (Springel 2005, eq. 4): support radius h, 3D normalisation 8 / pi.
//!
//! W(r, h) = 8 / (pi h^3) * { 1 - 6 q^2 + 6 q^3        for 0 <= q <= 1/2
//!                          { 2 (1 - q)^3              for 1/2 < q <= 1
//!                          { 0                        for q > 1,       q = r / h.

use super::Kernel;
use std::f64::consts::PI;

/// Cubic spline with support h.
#[derive(Debug, Clone, Copy, Default)]
pub struct CubicSpline;

const NORM: f64 = 8.0 / PI;

impl Kernel for CubicSpline {
    const NAME: &'static str = "cubic-spline";
    /// GADGET-2's 64 neighbours inside h.
    const DEFAULT_NEIGHBOURS: f64 = 64.0;

    #[inline]
    fn w(q: f64) -> f64 {
        if q <= 0.5 {
            NORM * (1.0 - 6.0 * q * q + 6.0 * q * q * q)
        } else if q < 1.0 {
            let t = 1.0 - q;
            NORM * 2.0 * t * t * t
        } else {
            0.0
        }
    }

    #[inline]
    fn dw_dq(q: f64) -> f64 {
        if q <= 0.5 {
            NORM * (-12.0 * q + 18.0 * q * q)
        } else if q < 1.0 {
            let t = 1.0 - q;
            NORM * (-6.0 * t * t)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn normalised_with_exact_gradients() {
        crate::kernel::tests::check_kernel::<super::CubicSpline>();
    }
}
