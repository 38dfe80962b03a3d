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

    /// Branch-free: 1 - 6 q^2 + 6 q^3 = 2 (1 - q)^3 - 8 (1/2 - q)^3 on [0, 1/2], so
    /// w = 8 / pi [2 max(1 - q, 0)^3 - 8 max(1/2 - q, 0)^3] on every piece; the pair loops
    /// meet q below and above 1/2 in no predictable order.
    #[inline]
    fn w(q: f64) -> f64 {
        let (t, s) = ((1.0 - q).max(0.0), (0.5 - q).max(0.0));
        NORM * (2.0 * t * t * t - 8.0 * s * s * s)
    }

    /// dw/dq = 8 / pi [-6 max(1 - q, 0)^2 + 24 max(1/2 - q, 0)^2].
    #[inline]
    fn dw_dq(q: f64) -> f64 {
        let (t, s) = ((1.0 - q).max(0.0), (0.5 - q).max(0.0));
        NORM * (24.0 * s * s - 6.0 * t * t)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn normalised_with_exact_gradients() {
        crate::kernel::tests::check_kernel::<super::CubicSpline>();
    }

    /// The branch-free form equals the piecewise one of the module header (its slow twin).
    #[test]
    fn branch_free_form_equals_the_piecewise_one() {
        use super::{CubicSpline, Kernel, NORM};
        for k in 0..=1200 {
            let q = k as f64 / 1000.0;
            let (w, dw) = if q <= 0.5 {
                (1.0 - 6.0 * q * q + 6.0 * q * q * q, -12.0 * q + 18.0 * q * q)
            } else if q < 1.0 {
                (2.0 * (1.0 - q).powi(3), -6.0 * (1.0 - q).powi(2))
            } else {
                (0.0, 0.0)
            };
            assert!((CubicSpline::w(q) - NORM * w).abs() < 1e-14, "w({q})");
            assert!((CubicSpline::dw_dq(q) - NORM * dw).abs() < 1e-13, "dw/dq({q})");
        }
    }
}
