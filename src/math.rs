//! Scalar and vector types shared by every module.
//!
//! `Real` is the floating-point type of every physical quantity; `Vec3` a 3-vector and
//! `SymTensor3` a 3x3 matrix used for symmetric tensors (quadrupoles, and later the ASPH
//! smoothing tensor H).

/// Floating-point type of all physical quantities.
pub type Real = f64;
/// A 3-vector of `Real`.
pub type Vec3 = nalgebra::Vector3<Real>;
/// A 3x3 matrix of `Real`, used for symmetric tensors.
pub type SymTensor3 = nalgebra::Matrix3<Real>;

/// Smallest number of particles a parallel task handles: below it loops run on one thread,
/// which avoids waking the pool for tiny problems.
pub const PAR_MIN_LEN: usize = 1024;

/// `x` wrapped into the periodic interval [0, l). A drift moves a particle by much less than a
/// period, so one add or subtract usually does it; the remainder serves larger moves. The
/// result equals `rem_euclid`, except that a remainder rounded up to l gives 0.
#[inline]
pub fn wrap_periodic(x: f64, l: f64) -> f64 {
    let y = if x < 0.0 {
        x + l
    } else if x >= l {
        x - l
    } else {
        return x;
    };
    if (0.0..l).contains(&y) {
        return y;
    }
    let z = x.rem_euclid(l);
    if z >= l {
        0.0
    } else {
        z
    }
}

/// int_a^b f by the composite Simpson rule on `n` intervals (n even); 0 when b <= a.
pub fn simpson(f: impl Fn(Real) -> Real, a: Real, b: Real, n: usize) -> Real {
    if b <= a {
        return 0.0;
    }
    let h = (b - a) / n as Real;
    let mut sum = f(a) + f(b);
    for k in 1..n {
        sum += f(a + k as Real * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    sum * h / 3.0
}

/// Sum of `f(i)` for `i in 0..n` in index order: the same answer for any thread count.
pub fn ordered_sum(n: usize, f: impl Fn(usize) -> Real) -> Real {
    let mut s = 0.0;
    for i in 0..n {
        s += f(i);
    }
    s
}

/// Chunk length of `det_sums`: fixed, so the summation order never depends on the threads.
const DET_CHUNK: usize = 4096;

/// Parallel sums of `K` quantities `f(i)` over `0..n`, in an order fixed by `n` alone: each
/// chunk of `DET_CHUNK` is summed in index order and the chunk sums in chunk order.
pub fn det_sums<const K: usize>(n: usize, f: impl Fn(usize) -> [Real; K] + Sync) -> [Real; K] {
    use rayon::prelude::*;
    let chunks: Vec<[Real; K]> = (0..n.div_ceil(DET_CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut s = [0.0; K];
            for i in c * DET_CHUNK..((c + 1) * DET_CHUNK).min(n) {
                let v = f(i);
                for k in 0..K {
                    s[k] += v[k];
                }
            }
            s
        })
        .collect();
    let mut total = [0.0; K];
    for s in chunks {
        for k in 0..K {
            total[k] += s[k];
        }
    }
    total
}

/// Cube root of a positive normal number to within 1e-15 relative, about twice as fast as
/// `f64::cbrt` (which rounds correctly): a first guess from the exponent bits (dividing the
/// biased exponent by three, as in Kahan's method) refined by three Halley steps
/// y <- y (y^3 + 2x) / (2 y^3 + x), each of which triples the number of correct digits.
/// Zero, subnormals, negatives and non-finite values go to `f64::cbrt`.
#[inline]
pub fn cube_root(x: f64) -> f64 {
    if !(x.is_normal() && x > 0.0) {
        return x.cbrt();
    }
    // 715094163 = (1023 - 1023 / 3 - 0.0330...) 2^20: the biased exponent's share of the
    // high word, with the offset that minimises the guess's largest error (about 3%)
    let mut y = f64::from_bits(x.to_bits() / 3 + (715_094_163u64 << 32));
    for _ in 0..3 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    y
}

/// x in [lo, hi] with f(x) = target for an increasing f, by bisection; None when f(hi) <
/// target.
pub fn bisect_increasing(f: impl Fn(f64) -> f64, target: f64, mut lo: f64, mut hi: f64) -> Option<f64> {
    if f(hi) < target {
        return None;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `cube_root` against the correctly rounded `cbrt` from the smallest to the largest
    /// normal numbers, and the special values.
    #[test]
    fn cube_root_matches_cbrt() {
        let mut worst: f64 = 0.0;
        for k in 0..200_000 {
            let e = -1020.0 + 2040.0 * ((k as f64 + 0.5) * 0.618_033_988_749).fract();
            let x = 2f64.powf(e) * (1.0 + ((k as f64) * 0.754_877_666).fract());
            worst = worst.max((cube_root(x) / x.cbrt() - 1.0).abs());
        }
        assert!(worst < 1e-15, "largest relative error {worst:e}");
        for x in [0.0, -8.0, f64::MIN_POSITIVE / 4.0, f64::INFINITY] {
            assert_eq!(cube_root(x), x.cbrt());
        }
        assert!(cube_root(f64::NAN).is_nan());
        assert!((cube_root(27.0) - 3.0).abs() <= 4.0 * f64::EPSILON);
    }

    /// `wrap_periodic` equals `rem_euclid` (with l mapped to 0) for moves within and far
    /// beyond one period, and always lands in [0, l).
    #[test]
    fn wrap_periodic_matches_rem_euclid() {
        let l = 0.7;
        let mut checked = 0;
        for k in -4000..=4000 {
            for x in [k as f64 * 1.3e-3, k as f64 * 7.1e-4 + 1e-17, -1e-18, l, l - 1e-17, 1e3 * k as f64] {
                let exact = x.rem_euclid(l);
                let exact = if exact >= l { 0.0 } else { exact };
                let w = wrap_periodic(x, l);
                assert!((0.0..l).contains(&w), "x = {x}: {w}");
                assert_eq!(w, exact, "x = {x}");
                checked += 1;
            }
        }
        assert_eq!(checked, 6 * 8001);
    }
}
