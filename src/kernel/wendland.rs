//! Wendland (1995) C2 and C4 kernels in three dimensions, normalised as in Dehnen & Aly
//! (2012, MNRAS 425, 1068, table 1), with support radius h:
//!
//! C2: W = 21 / (2 pi h^3) (1 - q)^4 (1 + 4 q)
//! C4: W = 495 / (32 pi h^3) (1 - q)^6 (1 + 6 q + 35/3 q^2)
//!
//! Their derivatives follow by differentiation: C2 dw/dq = -(210/pi) q (1 - q)^3, C4
//! dw/dq = -(1155 / (4 pi)) q (1 - q)^5 (1 + 5 q). Unlike the cubic spline they are free of
//! the pairing instability at large neighbour numbers.

use super::Kernel;
use std::f64::consts::PI;

/// Wendland C2.
#[derive(Debug, Clone, Copy, Default)]
pub struct WendlandC2;

/// Wendland C4.
#[derive(Debug, Clone, Copy, Default)]
pub struct WendlandC4;

impl Kernel for WendlandC2 {
    const NAME: &'static str = "wendland-c2";
    const DEFAULT_NEIGHBOURS: f64 = 100.0;

    #[inline]
    fn w(q: f64) -> f64 {
        let t = (1.0 - q).max(0.0);
        let t2 = t * t;
        21.0 / (2.0 * PI) * t2 * t2 * (1.0 + 4.0 * q)
    }

    #[inline]
    fn dw_dq(q: f64) -> f64 {
        let t = (1.0 - q).max(0.0);
        -210.0 / PI * q * t * t * t
    }
}

impl Kernel for WendlandC4 {
    const NAME: &'static str = "wendland-c4";
    const DEFAULT_NEIGHBOURS: f64 = 200.0;

    #[inline]
    fn w(q: f64) -> f64 {
        let t = (1.0 - q).max(0.0);
        let t2 = t * t;
        495.0 / (32.0 * PI) * t2 * t2 * t2 * (1.0 + 6.0 * q + 35.0 / 3.0 * q * q)
    }

    #[inline]
    fn dw_dq(q: f64) -> f64 {
        let t = (1.0 - q).max(0.0);
        let t2 = t * t;
        -1155.0 / (4.0 * PI) * q * t2 * t2 * t * (1.0 + 5.0 * q)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn c2_normalised_with_exact_gradients() {
        crate::kernel::tests::check_kernel::<super::WendlandC2>();
    }

    #[test]
    fn c4_normalised_with_exact_gradients() {
        crate::kernel::tests::check_kernel::<super::WendlandC4>();
    }
}
