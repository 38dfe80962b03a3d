//! SPH smoothing kernels with compact support radius h (the kernel is zero for r >= h).
//!
//! A kernel is a dimensionless shape w(q), q = r / h in [0, 1], normalised in three dimensions
//! so that W(r, h) = w(q) / h^3 integrates to one. Loops are generic over `Kernel`, so each
//! kernel compiles to straight-line code. (The ASPH module will evaluate the same shapes at
//! q = |H^-1 r|.)

pub mod cubic_spline;
pub mod softening;
pub mod tensor;
pub mod wendland;

pub use cubic_spline::CubicSpline;
pub use wendland::{WendlandC2, WendlandC4};

/// Call `$body` with `$k` a type alias of the configured kernel.
macro_rules! with_kernel {
    ($kind:expr, $k:ident => $body:expr) => {
        match $kind {
            $crate::config::KernelKind::CubicSpline => {
                type $k = $crate::kernel::CubicSpline;
                $body
            }
            $crate::config::KernelKind::WendlandC2 => {
                type $k = $crate::kernel::WendlandC2;
                $body
            }
            $crate::config::KernelKind::WendlandC4 => {
                type $k = $crate::kernel::WendlandC4;
                $body
            }
        }
    };
}
pub(crate) use with_kernel;

/// A normalised 3D smoothing kernel of compact support.
pub trait Kernel: Copy + Send + Sync + 'static {
    /// Name used in configs and logs.
    const NAME: &'static str;
    /// Recommended neighbour number inside the support (Dehnen & Aly 2012, sec. 4).
    const DEFAULT_NEIGHBOURS: f64;

    /// Dimensionless shape w(q) for q in [0, 1] (0 beyond).
    fn w(q: f64) -> f64;
    /// dw/dq.
    fn dw_dq(q: f64) -> f64;

    /// W(r, h) = w(r/h) / h^3.
    #[inline]
    fn value(r: f64, h: f64) -> f64 {
        let h_inv = 1.0 / h;
        Self::w(r * h_inv) * h_inv * h_inv * h_inv
    }

    /// dW/dr at (r, h) = w'(q) / h^4; the gradient is this times the unit vector r / |r|.
    #[inline]
    fn dw_dr(r: f64, h: f64) -> f64 {
        let h_inv = 1.0 / h;
        let h2 = h_inv * h_inv;
        Self::dw_dq(r * h_inv) * h2 * h2
    }

    /// (W, dW/dh) at (r, h) with w(q) evaluated once (the density loop needs both).
    #[inline]
    fn value_and_dw_dh(r: f64, h: f64) -> (f64, f64) {
        let h_inv = 1.0 / h;
        let q = r * h_inv;
        let h3 = h_inv * h_inv * h_inv;
        let w = Self::w(q);
        (w * h3, -(3.0 * w + q * Self::dw_dq(q)) * h3 * h_inv)
    }

    /// dW/dh at fixed r = -(3 w(q) + q w'(q)) / h^4 (for the grad-h terms).
    #[inline]
    fn dw_dh(r: f64, h: f64) -> f64 {
        let h_inv = 1.0 / h;
        let q = r * h_inv;
        let h2 = h_inv * h_inv;
        -(3.0 * Self::w(q) + q * Self::dw_dq(q)) * h2 * h2
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// 4 pi int_0^h r^2 W dr by composite Simpson with many points.
    fn volume_integral<K: Kernel>(h: f64) -> f64 {
        crate::math::simpson(|r| 4.0 * std::f64::consts::PI * r * r * K::value(r, h), 0.0, h, 20_000)
    }

    pub fn check_kernel<K: Kernel>() {
        for h in [0.3, 1.0, 7.5] {
            let integral = volume_integral::<K>(h);
            assert!((integral - 1.0).abs() < 1e-10, "{}: integral of W = {integral}", K::NAME);
            for k in 1..100 {
                let r = h * k as f64 / 100.0;
                let d = 1e-6 * h;
                let fd = (K::value(r + d, h) - K::value(r - d, h)) / (2.0 * d);
                let an = K::dw_dr(r, h);
                assert!(
                    (fd - an).abs() < 1e-6 * K::value(0.0, h) / h,
                    "{}: dW/dr at q = {}: {an} vs {fd}",
                    K::NAME,
                    r / h
                );
                let fdh = (K::value(r, h + d) - K::value(r, h - d)) / (2.0 * d);
                let anh = K::dw_dh(r, h);
                assert!((fdh - anh).abs() < 1e-6 * K::value(0.0, h) / h, "{}: dW/dh at q = {}", K::NAME, r / h);
                let (w, dwh) = K::value_and_dw_dh(r, h);
                assert!(
                    (w - K::value(r, h)).abs() < 1e-14 * K::value(0.0, h)
                        && (dwh - anh).abs() < 1e-13 * anh.abs().max(1.0)
                );
            }
            assert_eq!(K::value(h, h), 0.0);
            assert_eq!(K::value(1.5 * h, h), 0.0);
            assert!(K::value(0.0, h) > 0.0 && K::dw_dr(0.0, h) <= 0.0);
        }
        // monotonically decreasing shape
        let mut last = f64::INFINITY;
        for k in 0..=1000 {
            let w = K::w(k as f64 / 1000.0);
            assert!(w <= last + 1e-15 && w >= 0.0);
            last = w;
        }
    }
}
