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
