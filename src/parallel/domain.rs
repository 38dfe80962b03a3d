//! Domain decomposition along the Peano-Hilbert curve (GADGET-2, Springel 2005, sec. 4.1):
//! every rank owns one segment of the curve's keys in a cube common to all ranks, the segments
//! chosen so that each holds an equal share of the particles' work weights.
//!
//! The splitting keys are found by bisection over the key range, all splits at once, each
//! round one reduction of the weights below the candidate keys (`find_splits`): no rank ever
//! holds more than its own keys, and the answer is the same on every rank and every run,
//! since the weights are summed as integers (quantised to 2^-24 of the largest weight).

use super::comm::Comm;
use crate::math::Vec3;
use crate::particles::reorder::{bounding_cube, BITS};

/// One past the largest Peano-Hilbert key.
pub const KEY_END: u64 = 1 << (3 * BITS);

/// Quantisation of the weights: the largest becomes this many units.
const WEIGHT_UNITS: f64 = 16_777_216.0;

/// The decomposition: the common key cube and the key segment of each rank.
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    /// Lower corner of the cube the keys are computed in.
    pub lo: Vec3,
    /// Its side.
    pub side: f64,
    /// Rank r owns keys `splits[r]..splits[r + 1]`; `splits[0]` = 0, the last is `KEY_END`.
    pub splits: Vec<u64>,
}

impl Decomposition {
    /// The rank that owns `key`.
    pub fn rank_of(&self, key: u64) -> usize {
        self.splits.partition_point(|&s| s <= key).saturating_sub(1).min(self.splits.len() - 2)
    }
}

/// The corners of the box around every rank's positions (None when no rank has any).
pub fn global_bounds(comm: &Comm, pos: &[Vec3]) -> Option<(Vec3, Vec3)> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pos {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    comm.min_f64(&mut lo);
    comm.max_f64(&mut hi);
    (lo[0] <= hi[0]).then(|| (Vec3::from(lo), Vec3::from(hi)))
}

/// The cube (lower corner, side) around every rank's positions.
pub fn global_cube(comm: &Comm, pos: &[Vec3]) -> (Vec3, f64) {
    match global_bounds(comm, pos) {
        Some((lo, hi)) => bounding_cube(&[lo, hi]),
        None => (Vec3::zeros(), 1.0),
    }
}

/// The decomposition of particles with keys `keys` (in the cube `lo`, `side`) and work
/// weights `weights` (same length, non-negative) over the ranks of `comm`.
pub fn decompose(comm: &Comm, lo: Vec3, side: f64, keys: &[u64], weights: &[f64]) -> Decomposition {
    let mut w_max = [weights.iter().cloned().fold(0.0, f64::max)];
    comm.max_f64(&mut w_max);
    let mut sorted: Vec<(u64, u64)> = keys.iter().zip(weights).map(|(&k, &w)| (k, quantise(w, w_max[0]))).collect();
    sorted.sort_unstable();
    let sorted_keys: Vec<u64> = sorted.iter().map(|s| s.0).collect();
    let mut prefix = Vec::with_capacity(sorted.len() + 1);
    prefix.push(0u64);
    for s in &sorted {
        prefix.push(prefix.last().copied().unwrap_or(0) + s.1);
    }
    let mut total = [prefix.last().copied().unwrap_or(0)];
    comm.sum_u64(&mut total);
    let below = |cand: &[u64]| {
        let mut w: Vec<u64> = cand.iter().map(|&c| prefix[sorted_keys.partition_point(|&k| k < c)]).collect();
        comm.sum_u64(&mut w);
        w
    };
    Decomposition { lo, side, splits: find_splits(comm.size(), total[0], below) }
}

/// A weight in integer units of `w_max` / 2^24 (at least 1, so that every particle counts).
fn quantise(w: f64, w_max: f64) -> u64 {
    if w_max > 0.0 && w > 0.0 {
        ((w / w_max * WEIGHT_UNITS).round() as u64).max(1)
    } else {
        1
    }
}

/// Splitting keys for `ranks` segments of equal weight: `splits[s]` is the smallest key k
/// with at least total * s / ranks of the weight below it, where `below(candidates)` gives
/// the total weight (over all ranks) of the keys below each candidate. 64 rounds at most.
pub fn find_splits(ranks: usize, total: u64, mut below: impl FnMut(&[u64]) -> Vec<u64>) -> Vec<u64> {
    let inner = ranks.saturating_sub(1);
    let target: Vec<u64> = (1..=inner).map(|s| ((total as u128 * s as u128).div_ceil(ranks as u128)) as u64).collect();
    let (mut lo, mut hi) = (vec![0u64; inner], vec![KEY_END; inner]);
    while lo.iter().zip(&hi).any(|(a, b)| a < b) {
        let mid: Vec<u64> = lo.iter().zip(&hi).map(|(&a, &b)| a + (b - a) / 2).collect();
        let w = below(&mid);
        for s in 0..inner {
            if lo[s] < hi[s] {
                if w[s] >= target[s] {
                    hi[s] = mid[s];
                } else {
                    lo[s] = mid[s] + 1;
                }
            }
        }
    }
    let mut splits = Vec::with_capacity(ranks + 1);
    splits.push(0);
    splits.extend(lo);
    splits.push(KEY_END);
    splits
}

/// Send each local row to its rank: `dest[i]` is the rank of local item i and `row(i, buf)`
/// appends its `width` values. Returns the rows this rank receives, concatenated in rank
/// order and, within a rank, in that rank's order (deterministic).
pub fn exchange_rows(comm: &Comm, dest: &[usize], width: usize, row: impl Fn(usize, &mut Vec<f64>)) -> Vec<f64> {
    // the rows grouped by destination in one buffer, each written at its place
    let mut counts = vec![0usize; comm.size()];
    dest.iter().for_each(|&r| counts[r] += width);
    let mut at: Vec<usize> = counts
        .iter()
        .scan(0, |acc, &c| {
            let start = *acc;
            *acc += c;
            Some(start)
        })
        .collect();
    let mut send = vec![0.0; dest.len() * width];
    let mut one = Vec::with_capacity(width);
    for (i, &r) in dest.iter().enumerate() {
        one.clear();
        row(i, &mut one);
        debug_assert_eq!(one.len(), width, "row width");
        send[at[r]..at[r] + width].copy_from_slice(&one);
        at[r] += width;
    }
    comm.all_to_all_flat(send, &counts).0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Simulated ranks' (key, weight) lists from a fixed pseudo-random sequence, with runs of
    /// repeated keys.
    fn simulated(ranks: usize, per_rank: usize) -> Vec<Vec<(u64, u64)>> {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        (0..ranks)
            .map(|_| {
                (0..per_rank)
                    .map(|i| {
                        let k = if i % 7 == 0 { 12_345 } else { next() % KEY_END };
                        (k, 1 + next() % 1000)
                    })
                    .collect()
            })
            .collect()
    }

    /// The slow twin: every key of every rank in one sorted list, and for each share the
    /// smallest candidate (0 or a key + 1) with enough weight below it.
    fn brute_splits(all: &[(u64, u64)], ranks: usize) -> Vec<u64> {
        let mut v = all.to_vec();
        v.sort_unstable();
        let total: u64 = v.iter().map(|x| x.1).sum();
        let below = |c: u64| v.iter().filter(|x| x.0 < c).map(|x| x.1).sum::<u64>();
        let mut cands: Vec<u64> = std::iter::once(0).chain(v.iter().map(|x| x.0 + 1)).collect();
        cands.dedup();
        let mut out = vec![0];
        for s in 1..ranks {
            let target = (total as u128 * s as u128).div_ceil(ranks as u128) as u64;
            out.push(cands.iter().copied().find(|&c| below(c) >= target).unwrap_or(KEY_END));
        }
        out.push(KEY_END);
        out
    }

    #[test]
    fn splits_equal_the_sorted_quantiles_of_all_keys() {
        for ranks in [1, 2, 3, 5, 8] {
            let data = simulated(ranks, 700);
            let total: u64 = data.iter().flatten().map(|x| x.1).sum();
            let below = |cand: &[u64]| -> Vec<u64> {
                cand.iter().map(|&c| data.iter().flatten().filter(|x| x.0 < c).map(|x| x.1).sum()).collect()
            };
            let splits = find_splits(ranks, total, below);
            let all: Vec<(u64, u64)> = data.iter().flatten().copied().collect();
            assert_eq!(splits, brute_splits(&all, ranks), "{ranks} ranks");
            // every share within the largest single weight run of the ideal
            let share =
                |r: usize| all.iter().filter(|x| x.0 >= splits[r] && x.0 < splits[r + 1]).map(|x| x.1).sum::<u64>();
            let ideal = total as f64 / ranks as f64;
            let run_12345: u64 = all.iter().filter(|x| x.0 == 12_345).map(|x| x.1).sum();
            for r in 0..ranks {
                assert!((share(r) as f64 - ideal).abs() <= (run_12345 + 1000) as f64, "rank {r}");
            }
        }
    }

    #[test]
    fn one_rank_owns_every_key() {
        let d = Decomposition { lo: Vec3::zeros(), side: 1.0, splits: vec![0, KEY_END] };
        assert_eq!(d.rank_of(0), 0);
        assert_eq!(d.rank_of(KEY_END - 1), 0);
        let d = Decomposition { lo: Vec3::zeros(), side: 1.0, splits: vec![0, 100, 100, KEY_END] };
        assert_eq!((d.rank_of(99), d.rank_of(100), d.rank_of(KEY_END - 1)), (0, 2, 2));
    }

    #[test]
    fn serial_decomposition_is_the_whole_curve_and_exchange_keeps_rows() {
        let comm = Comm::Serial;
        let keys = [5u64, 1, 9];
        let d = decompose(&comm, Vec3::zeros(), 1.0, &keys, &[1.0, 2.0, 3.0]);
        assert_eq!(d.splits, vec![0, KEY_END]);
        let rows = exchange_rows(&comm, &[0, 0, 0], 2, |i, b| b.extend_from_slice(&[i as f64, keys[i] as f64]));
        assert_eq!(rows, vec![0.0, 5.0, 1.0, 1.0, 2.0, 9.0]);
    }
}
