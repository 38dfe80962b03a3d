//! Clumps of dense gas by friends-of-friends (Davis et al. 1985, ApJ 292, 371): two particles
//! are friends when closer than the linking length b, and a group is every particle reachable
//! through friends. Used to count the fragments of a cold gas disk (issue 15: artificial
//! fragmentation with and without the Jeans floor).
//!
//! Particles are hashed into cubic cells of side b, so that friends lie in the same or one of
//! the 26 neighbouring cells; a union-find forest with path halving joins them. The labels are
//! the smallest index of each group, so the result does not depend on the visiting order.

use crate::math::Vec3;
use std::collections::HashMap;

/// Group label of every point: the smallest index among the points linked to it through
/// chains of pairs closer than `b` (b > 0).
pub fn friends_of_friends(pos: &[Vec3], b: f64) -> Vec<usize> {
    let cell = |x: &Vec3| [(x.x / b).floor() as i64, (x.y / b).floor() as i64, (x.z / b).floor() as i64];
    let mut cells: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, x) in pos.iter().enumerate() {
        cells.entry(cell(x)).or_default().push(i);
    }
    let mut parent: Vec<usize> = (0..pos.len()).collect();
    let b2 = b * b;
    for (i, x) in pos.iter().enumerate() {
        let c = cell(x);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else { continue };
                    for &j in list.iter().filter(|&&j| j > i) {
                        if (pos[j] - x).norm_squared() < b2 {
                            union(&mut parent, i, j);
                        }
                    }
                }
            }
        }
    }
    (0..pos.len()).map(|i| root(&mut parent, i)).collect()
}

/// Root of `i`, halving the path on the way.
fn root(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Join the groups of `i` and `j` under the smaller root.
fn union(parent: &mut [usize], i: usize, j: usize) {
    let (a, b) = (root(parent, i), root(parent, j));
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    parent[hi] = lo;
}

/// Dense clumps of a gas sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Clumps {
    /// Groups with at least `CLUMP_MIN_MEMBERS` members.
    pub count: usize,
    /// Their total mass and the masses of the largest and the smallest [internal mass].
    pub mass: f64,
    pub largest: f64,
    pub smallest: f64,
    /// The linking length used [internal length].
    pub linking_length: f64,
}

/// Smallest group that counts as a clump: a kernel's worth of particles (32 of SPH's usual
/// 32-64 neighbours).
pub const CLUMP_MIN_MEMBERS: usize = 32;
/// Dense gas has a kernel support below this fraction of the sample's median (a density above
/// 1 / 0.7^3 = 2.9 times the median: a cold disk's h spans a factor of 2 between its 1% and
/// 50% points, so knots denser than its bulk).
pub const DENSE_H_FRACTION: f64 = 0.7;
/// Linking length over the median kernel support of the dense gas.
pub const LINK_PER_H: f64 = 0.5;

/// Clumps among the points `sel` of (`pos`, `h`, `mass`): friends-of-friends of the dense
/// ones (h below `DENSE_H_FRACTION` of the median h of `sel`) with b = `LINK_PER_H` times the
/// median h of the dense ones; groups of at least `CLUMP_MIN_MEMBERS`.
pub fn dense_clumps(pos: &[Vec3], h: &[f64], mass: &[f64], sel: &[usize]) -> Clumps {
    let none = Clumps { count: 0, mass: 0.0, largest: 0.0, smallest: 0.0, linking_length: 0.0 };
    if sel.is_empty() || h.len() != pos.len() {
        return none;
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let h_cut = DENSE_H_FRACTION * median(sel.iter().map(|&i| h[i]).collect());
    let dense: Vec<usize> = sel.iter().copied().filter(|&i| h[i] < h_cut).collect();
    if dense.len() < CLUMP_MIN_MEMBERS {
        return none;
    }
    let b = LINK_PER_H * median(dense.iter().map(|&i| h[i]).collect());
    let points: Vec<Vec3> = dense.iter().map(|&i| pos[i]).collect();
    let labels = friends_of_friends(&points, b);
    let mut groups: HashMap<usize, (usize, f64)> = HashMap::new();
    for (k, &l) in labels.iter().enumerate() {
        let e = groups.entry(l).or_default();
        e.0 += 1;
        e.1 += mass[dense[k]];
    }
    let clumps: Vec<f64> = groups.values().filter(|g| g.0 >= CLUMP_MIN_MEMBERS).map(|g| g.1).collect();
    Clumps {
        count: clumps.len(),
        mass: clumps.iter().sum::<f64>() + 0.0,
        largest: clumps.iter().copied().fold(0.0, f64::max),
        smallest: if clumps.is_empty() { 0.0 } else { clumps.iter().copied().fold(f64::INFINITY, f64::min) },
        linking_length: b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random (Poisson-like) points in the unit cube.
    fn points(n: usize, seed: f64) -> Vec<Vec3> {
        let f = |k: usize, s: f64| (((k as f64 + seed) * s).sin() * 43_758.545_3).fract().abs();
        (0..n).map(|k| Vec3::new(f(k, 12.9898), f(k, 78.233), f(k, 37.719))).collect()
    }

    /// The exact twin: labels from every pair, by repeated relaxation to the smallest label.
    fn brute_force(pos: &[Vec3], b: f64) -> Vec<usize> {
        let mut label: Vec<usize> = (0..pos.len()).collect();
        loop {
            let mut changed = false;
            for i in 0..pos.len() {
                for j in 0..pos.len() {
                    if (pos[i] - pos[j]).norm() < b && label[j] < label[i] {
                        label[i] = label[j];
                        changed = true;
                    }
                }
            }
            if !changed {
                return label;
            }
        }
    }

    #[test]
    fn grid_groups_equal_the_all_pairs_groups() {
        for (n, b) in [(600, 0.05), (600, 0.08), (1500, 0.05), (300, 0.12)] {
            let pos = points(n, 0.1);
            let fast = friends_of_friends(&pos, b);
            assert_eq!(fast, brute_force(&pos, b), "n {n}, b {b}");
            let groups = fast.iter().enumerate().filter(|(i, l)| i == *l).count();
            assert!(groups > 1 && groups < n, "n {n}, b {b}: {groups} groups, the test needs both");
        }
    }

    #[test]
    fn three_dense_blobs_in_a_sparse_sea_are_three_clumps() {
        let sea = points(2000, 0.3);
        let mut pos: Vec<Vec3> = sea.iter().map(|x| x * 10.0).collect();
        let mut h = vec![1.0; pos.len()];
        for (k, c) in [Vec3::new(2.0, 2.0, 2.0), Vec3::new(7.0, 3.0, 5.0), Vec3::new(4.0, 8.0, 6.0)].iter().enumerate()
        {
            for x in points(100, 0.05 * k as f64) {
                pos.push(c + (x - Vec3::repeat(0.5)) * 0.05);
                h.push(0.05);
            }
        }
        let mass = vec![1.0; pos.len()];
        let sel: Vec<usize> = (0..pos.len()).collect();
        let c = dense_clumps(&pos, &h, &mass, &sel);
        assert_eq!(c.count, 3);
        assert_eq!(c.mass, 300.0);
        assert_eq!(c.largest, 100.0);
    }
}
