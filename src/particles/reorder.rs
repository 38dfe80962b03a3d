//! Space-filling-curve order: Peano-Hilbert keys and the permutation that sorts particles
//! along the curve, gas and dark matter separately so that gas stays first.
//!
//! The key construction is the transpose algorithm of Skilling (2004, "Programming the
//! Hilbert curve", AIP Conf. Proc. 707, 381): coordinates are quantised to `BITS` bits, the
//! axes are turned into the "transposed" Hilbert index by a sequence of exchanges and
//! inversions followed by a Gray code, and the bits are interleaved into one integer.

use crate::math::Vec3;
use rayon::prelude::*;
use std::ops::Range;

/// Bits per dimension of the quantised coordinates (3 * 21 = 63-bit keys).
pub const BITS: u32 = 21;

/// Hilbert index of integer cell coordinates `x` (each below 2^BITS): Skilling (2004),
/// "Programming the Hilbert curve", AxestoTranspose, then the bits of the transposed index
/// interleaved. Written without data-dependent branches (a mask selects each bit's update):
/// the tree build computes one key per particle, and the branches were mispredicted half the
/// time. `tests::hilbert_key_branchy` is the direct transcription it is compared with.
pub fn hilbert_key(mut x: [u32; 3]) -> u64 {
    let m: u32 = 1 << (BITS - 1);
    // inverse undo of the excess work
    let mut q = m;
    while q > 1 {
        let p = q - 1;
        for i in 0..3 {
            let set = 0u32.wrapping_sub(((x[i] & q) != 0) as u32);
            let t = (x[0] ^ x[i]) & p & !set;
            x[0] ^= (p & set) | t;
            x[i] ^= t;
        }
        q >>= 1;
    }
    // Gray encode
    x[1] ^= x[0];
    x[2] ^= x[1];
    let mut t = 0;
    let mut q = m;
    while q > 1 {
        t ^= (q - 1) & 0u32.wrapping_sub(((x[2] & q) != 0) as u32);
        q >>= 1;
    }
    (spread_bits(x[0] ^ t) << 2) | (spread_bits(x[1] ^ t) << 1) | spread_bits(x[2] ^ t)
}

/// The low 21 bits of `v` moved to every third bit (bit b to bit 3 b).
fn spread_bits(v: u32) -> u64 {
    let mut x = (v as u64) & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// Bounding cube (lower corner, side) of a set of positions, padded slightly.
pub fn bounding_cube(pos: &[Vec3]) -> (Vec3, f64) {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for p in pos {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    if pos.is_empty() {
        return (Vec3::zeros(), 1.0);
    }
    let side = (hi - lo).max();
    let side = if side > 0.0 { side * (1.0 + 1e-9) } else { 1.0 };
    (lo, side)
}

/// Hilbert keys of positions inside the cube (`lo`, `side`).
pub fn keys_in_cube(pos: &[Vec3], lo: Vec3, side: f64) -> Vec<u64> {
    let cells = (1u64 << BITS) as f64;
    let max = (1u32 << BITS) - 1;
    pos.par_iter()
        .map(|p| {
            let q = |k: usize| (((p[k] - lo[k]) / side * cells) as i64).clamp(0, max as i64) as u32;
            hilbert_key([q(0), q(1), q(2)])
        })
        .collect()
}

/// Permutation sorting each particle type's block along the Hilbert curve: new index k holds
/// old particle `perm[k]`. Ties keep their old order, so the result is deterministic.
pub fn hilbert_permutation(pos: &[Vec3], blocks: &[Range<usize>]) -> Vec<usize> {
    let (lo, side) = bounding_cube(pos);
    let keys = keys_in_cube(pos, lo, side);
    let mut perm: Vec<usize> = (0..pos.len()).collect();
    for b in blocks {
        perm[b.clone()].par_sort_by_key(|&i| (keys[i], i));
    }
    perm
}

/// True when `perm` is a permutation that maps each of the `blocks` (which must cover the
/// indices) onto itself.
pub fn is_type_preserving(perm: &[usize], blocks: &[Range<usize>]) -> bool {
    let mut seen = vec![false; perm.len()];
    for b in blocks {
        for k in b.clone() {
            let p = perm[k];
            if p >= perm.len() || seen[p] || !b.contains(&p) {
                return false;
            }
            seen[p] = true;
        }
    }
    seen.iter().all(|&s| s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Consecutive Hilbert keys are face neighbours: walk an 8^3 grid in key order.
    /// Skilling's algorithm as written, with branches, and bitwise interleaving.
    fn hilbert_key_branchy(mut x: [u32; 3]) -> u64 {
        let m: u32 = 1 << (BITS - 1);
        let mut q = m;
        while q > 1 {
            let p = q - 1;
            for i in 0..3 {
                if x[i] & q != 0 {
                    x[0] ^= p;
                } else {
                    let t = (x[0] ^ x[i]) & p;
                    x[0] ^= t;
                    x[i] ^= t;
                }
            }
            q >>= 1;
        }
        for i in 1..3 {
            x[i] ^= x[i - 1];
        }
        let mut t = 0;
        let mut q = m;
        while q > 1 {
            if x[2] & q != 0 {
                t ^= q - 1;
            }
            q >>= 1;
        }
        for xi in &mut x {
            *xi ^= t;
        }
        let mut key = 0u64;
        for b in (0..BITS).rev() {
            for xi in x {
                key = (key << 1) | ((xi >> b) & 1) as u64;
            }
        }
        key
    }

    #[test]
    fn branch_free_key_equals_the_direct_transcription() {
        let max = (1u32 << BITS) - 1;
        for k in 0..200_000u64 {
            let f = |s: u64| ((k.wrapping_mul(s) >> 7) as u32) & max;
            let x = [f(0x9E37_79B9_7F4A_7C15), f(0xC2B2_AE3D_27D4_EB4F), f(0x1656_67B1_9E37_79F9)];
            assert_eq!(hilbert_key(x), hilbert_key_branchy(x), "{x:?}");
        }
        for x in [[0, 0, 0], [max, max, max], [max, 0, 1], [1, 2, 3]] {
            assert_eq!(hilbert_key(x), hilbert_key_branchy(x), "{x:?}");
        }
    }

    #[test]
    fn consecutive_keys_are_neighbours() {
        let n = 8u32;
        let shift = BITS - 3;
        let mut cells: Vec<(u64, [u32; 3])> = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let key = hilbert_key([i << shift, j << shift, k << shift]);
                    cells.push((key, [i, j, k]));
                }
            }
        }
        cells.sort();
        // all keys distinct
        for w in cells.windows(2) {
            assert!(w[0].0 < w[1].0);
            let d: i64 = (0..3).map(|a| (w[0].1[a] as i64 - w[1].1[a] as i64).abs()).sum();
            assert_eq!(d, 1, "cells {:?} and {:?} not adjacent", w[0].1, w[1].1);
        }
    }

    #[test]
    fn permutation_keeps_each_type_in_its_block() {
        let pos: Vec<Vec3> =
            (0..100).map(|i| Vec3::new((i * 37 % 101) as f64, (i * 11 % 13) as f64, i as f64)).collect();
        let blocks = [0..30, 30..70, 70..70, 70..100];
        let perm = hilbert_permutation(&pos, &blocks);
        assert!(is_type_preserving(&perm, &blocks));
        assert!(perm[..30].iter().any(|&k| k != perm[0]) && perm != (0..100).collect::<Vec<_>>());
        // a swap across blocks is refused
        let mut bad = perm.clone();
        bad.swap(29, 30);
        assert!(!is_type_preserving(&bad, &blocks));
    }
}
