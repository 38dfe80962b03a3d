//! Neighbour search on the shared tree, for SPH: all particles within a radius of a point
//! (gather), or within the larger of that radius and each particle's own kernel radius
//! (gather-scatter, pruned with the nodes' largest gas kernel radius). Periodic boxes use the
//! nearest image. `brute_force_ball` is the exact twin the tests compare with.

use super::Tree;
use crate::kernel::tensor::principal_lengths;
use crate::math::{SymTensor3, Vec3};

/// Nearest-image separation a - b in a periodic box of sides `period` (None: no wrapping), for
/// points inside the box (so that one shift by a side suffices).
#[inline]
pub fn separation(a: Vec3, b: Vec3, period: Option<Vec3>) -> Vec3 {
    let mut d = a - b;
    if let Some(l) = period {
        for k in 0..3 {
            let half = 0.5 * l[k];
            if d[k] > half {
                d[k] -= l[k];
            } else if d[k] < -half {
                d[k] += l[k];
            }
        }
    }
    d
}

impl Tree {
    /// Squared smallest distance from `x` to the bounding box of node `n` (0 inside), nearest
    /// image if periodic.
    #[inline]
    fn distance2_to_node(n: &super::SearchNode, x: Vec3, period: Option<Vec3>) -> f64 {
        let d = separation(x, Vec3::from(n.centre), period);
        let mut s = 0.0;
        for k in 0..3 {
            let o = (d[k].abs() - n.half[k]).max(0.0);
            s += o * o;
        }
        s
    }

    /// Particles j < `n_keep` (as particle indices, pushed to `out` after clearing it, in tree
    /// order) with |x - x_j| < radius, or < max(radius, h_j) when `scatter` gives the kernel
    /// radii h_j of particles 0..n_keep.
    pub fn ball(
        &self,
        x: Vec3,
        radius: f64,
        scatter: Option<&[f64]>,
        n_keep: usize,
        period: Option<Vec3>,
        out: &mut Vec<u32>,
    ) {
        out.clear();
        self.visit_ball(x, radius, scatter, n_keep, period, |j, _| out.push(j));
    }

    /// `ball` that calls `found(j, r^2)` for every neighbour j at squared distance r^2.
    pub fn visit_ball(
        &self,
        x: Vec3,
        radius: f64,
        scatter: Option<&[f64]>,
        n_keep: usize,
        period: Option<Vec3>,
        mut found: impl FnMut(u32, f64),
    ) {
        let r2 = radius * radius;
        let mut i = 0;
        let nodes = &self.search;
        while i < nodes.len() {
            let n = &nodes[i];
            let reach = if scatter.is_some() { radius.max(n.h_gas_max) } else { radius };
            if Self::distance2_to_node(n, x, period) >= reach * reach {
                i += n.skip as usize;
                continue;
            }
            if n.leaf == 0 {
                i += 1;
                continue;
            }
            for k in n.start as usize..(n.start + n.count) as usize {
                let j = self.order[k];
                if j as usize >= n_keep {
                    continue;
                }
                let d2 = separation(x, self.pos[k], period).norm_squared();
                let lim2 = match scatter {
                    Some(h) => r2.max(h[j as usize] * h[j as usize]),
                    None => r2,
                };
                if d2 < lim2 {
                    found(j, d2);
                }
            }
            i += 1;
        }
    }
}

impl Tree {
    /// `found(j, eta)` for every particle j < `n_keep` inside the ellipsoid |eta| < 1, eta =
    /// H (x - x_j) (nearest image if periodic), from the ball of H's largest principal length.
    pub fn visit_ellipsoid(
        &self,
        x: Vec3,
        h: &SymTensor3,
        n_keep: usize,
        period: Option<Vec3>,
        mut found: impl FnMut(u32, Vec3),
    ) {
        let reach = principal_lengths(h)[2];
        let nodes = &self.search;
        let mut i = 0;
        while i < nodes.len() {
            let n = &nodes[i];
            if Self::distance2_to_node(n, x, period) >= reach * reach {
                i += n.skip as usize;
                continue;
            }
            if n.leaf != 0 {
                for k in n.start as usize..(n.start + n.count) as usize {
                    let j = self.order[k];
                    if (j as usize) < n_keep {
                        let eta = h * separation(x, self.pos[k], period);
                        if eta.norm_squared() < 1.0 {
                            found(j, eta);
                        }
                    }
                }
            }
            i += 1;
        }
    }
}

/// The exact twin of `Tree::visit_ellipsoid`: test every particle (indices increasing).
pub fn brute_force_ellipsoid(pos: &[Vec3], x: Vec3, h: &SymTensor3, n_keep: usize, period: Option<Vec3>) -> Vec<u32> {
    (0..n_keep.min(pos.len()) as u32).filter(|&j| (h * separation(x, pos[j as usize], period)).norm() < 1.0).collect()
}

/// The exact twin of `Tree::ball`: test every particle (indices increasing).
pub fn brute_force_ball(
    pos: &[Vec3],
    x: Vec3,
    radius: f64,
    scatter: Option<&[f64]>,
    n_keep: usize,
    period: Option<Vec3>,
) -> Vec<u32> {
    (0..n_keep.min(pos.len()) as u32)
        .filter(|&j| {
            let r = separation(x, pos[j as usize], period).norm();
            r < scatter.map_or(radius, |h| radius.max(h[j as usize]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize) -> Vec<Vec3> {
        (0..n)
            .map(|k| {
                let f = |s: f64| ((k as f64 + 0.5) * s).fract();
                // clustered: denser towards the middle
                Vec3::new(f(0.618_033_988_7), f(0.754_877_666_2), f(0.569_840_291))
                    .map(|c| 0.5 + (c - 0.5).powi(3) * 4.0)
            })
            .collect()
    }

    /// Every neighbour list equals the brute-force one, isolated and periodic, gather and
    /// gather-scatter, with a filter.
    #[test]
    fn neighbour_lists_match_brute_force() {
        let pos = cloud(3000);
        let n_gas = 2000;
        let h_gas: Vec<f64> = (0..n_gas).map(|k| 0.02 + 0.05 * ((k * 7919) % 97) as f64 / 97.0).collect();
        let mass = vec![1.0; pos.len()];
        let hs = vec![0.01; pos.len()];
        let tree = Tree::build(&pos, &mass, &hs, &h_gas, 8);
        let mut out = Vec::new();
        let mut total = 0;
        for period in [None, Some(Vec3::repeat(1.0)), Some(Vec3::new(1.0, 1.3, 1.7))] {
            for (i, x) in pos.iter().enumerate().step_by(7) {
                let radius = 0.03 + 0.04 * (i % 5) as f64;
                for scatter in [None, Some(&h_gas[..])] {
                    tree.ball(*x, radius, scatter, n_gas, period, &mut out);
                    out.sort_unstable();
                    let exact = brute_force_ball(&pos, *x, radius, scatter, n_gas, period);
                    assert_eq!(out, exact, "particle {i}, radius {radius}, period {period:?}");
                    total += exact.len();
                }
            }
        }
        assert!(total > 10_000, "the test should find many neighbours, found {total}");
    }

    /// Every ellipsoidal neighbour list equals the brute-force one, for tensors from spheres to
    /// needles and pancakes of aspect 10 in several orientations, isolated and periodic.
    #[test]
    fn ellipsoid_lists_match_brute_force() {
        let pos = cloud(3000);
        let n_gas = 2000;
        let zeros = vec![0.0; pos.len()];
        let tree = Tree::build(&pos, &vec![1.0; pos.len()], &vec![0.01; pos.len()], &zeros, 8);
        let mut total = 0;
        for period in [None, Some(Vec3::repeat(1.0)), Some(Vec3::new(1.0, 1.3, 1.7))] {
            for (i, x) in pos.iter().enumerate().step_by(11) {
                let lengths = match i % 3 {
                    0 => Vec3::new(0.05, 0.05, 0.05),
                    1 => Vec3::new(0.02, 0.02, 0.2),
                    _ => Vec3::new(0.01, 0.1, 0.1),
                };
                let axis = Vec3::new(1.0, (i % 7) as f64, (i % 5) as f64 - 2.0).normalize();
                let rot = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 0.1 * i as f64);
                let r = rot.matrix();
                let h = r * SymTensor3::from_diagonal(&lengths.map(|l| 1.0 / l)) * r.transpose();
                let mut found = Vec::new();
                tree.visit_ellipsoid(*x, &h, n_gas, period, |j, eta| {
                    assert!(eta.norm() < 1.0);
                    found.push(j);
                });
                found.sort_unstable();
                let exact = brute_force_ellipsoid(&pos, *x, &h, n_gas, period);
                assert_eq!(found, exact, "particle {i}, period {period:?}");
                total += exact.len();
            }
        }
        assert!(total > 5_000, "the test should find many neighbours, found {total}");
    }
}
