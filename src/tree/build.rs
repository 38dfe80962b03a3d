//! Building the octree from Peano-Hilbert keys, in parallel below the top levels.

use super::{Node, Tree};
use crate::math::Vec3;
use crate::particles::reorder::{bounding_cube, keys_in_cube, BITS};
use rayon::prelude::*;

/// Subtrees with more particles than this are built with their children in parallel.
const PAR_SUBTREE: usize = 8192;

/// 3-bit key digit of `key` at tree level `level` (level 0 = the children of the root).
#[inline]
fn digit(key: u64, level: u32) -> u64 {
    (key >> (3 * (BITS - 1 - level))) & 7
}

impl Tree {
    /// Build the tree over `pos` with masses `mass`, softening supports `h_soft`, gas kernel
    /// radii `h_gas` (for particles `0..h_gas.len()`; may be empty), and at most `leaf_size`
    /// particles per leaf (more only where 21 levels run out).
    pub fn build(pos: &[Vec3], mass: &[f64], h_soft: &[f64], h_gas: &[f64], leaf_size: usize) -> Tree {
        Self::build_in_cube(pos, mass, h_soft, h_gas, leaf_size, false, bounding_cube(pos))
    }

    /// `build` on the cells of the cube (lower corner, side) `cube`, which must hold every
    /// position, with only the neighbour search's node data when `geometry_only` (see the
    /// field): on MPI ranks the cube of all ranks' particles, so that every cell a rank holds
    /// whole is the node a tree of all particles would have (`parallel::domain`).
    #[allow(clippy::too_many_arguments)]
    pub fn build_in_cube(
        pos: &[Vec3],
        mass: &[f64],
        h_soft: &[f64],
        h_gas: &[f64],
        leaf_size: usize,
        geometry_only: bool,
        (lo, side): (Vec3, f64),
    ) -> Tree {
        let n = pos.len();
        let keys = keys_in_cube(pos, lo, side);
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.par_sort_unstable_by_key(|&i| (keys[i as usize], i));
        let sorted_keys: Vec<u64> = order.iter().map(|&i| keys[i as usize]).collect();
        drop(keys);
        let leaf_size = leaf_size.max(1);
        let nodes = if n == 0 { vec![] } else { build_subtree(&sorted_keys, 0, n, 0, leaf_size) };
        let mut tree = Tree { nodes, order, leaf_size, geometry_only, ..Tree::default() };
        tree.set_slots();
        tree.refresh(pos, mass, h_soft, h_gas);
        tree
    }
}

/// Nodes of the subtree holding sorted keys `start..end` at `level`, depth first, with
/// `start`/`count`/`skip`/`leaf` set (moments come from `refresh`).
fn build_subtree(keys: &[u64], start: usize, end: usize, level: u32, leaf_size: usize) -> Vec<Node> {
    let count = end - start;
    let node = Node { start: start as u32, count: count as u32, skip: 1, leaf: true, ..Node::default() };
    if count <= leaf_size || level >= BITS {
        return vec![node];
    }
    let ranges = child_ranges(keys, start, end, level);
    if ranges.len() == 1 {
        // all particles share this cell's child: descend without making a one-child node
        return build_subtree(keys, start, end, level + 1, leaf_size);
    }
    let children: Vec<Vec<Node>> = if count > PAR_SUBTREE {
        ranges.par_iter().map(|&(a, b)| build_subtree(keys, a, b, level + 1, leaf_size)).collect()
    } else {
        ranges.iter().map(|&(a, b)| build_subtree(keys, a, b, level + 1, leaf_size)).collect()
    };
    let total: usize = 1 + children.iter().map(|c| c.len()).sum::<usize>();
    let mut out = Vec::with_capacity(total);
    out.push(Node { skip: total as u32, leaf: false, ..node });
    for c in children {
        out.extend(c);
    }
    out
}

/// Ranges of equal key digit at `level` within sorted keys `start..end`.
fn child_ranges(keys: &[u64], start: usize, end: usize, level: u32) -> Vec<(usize, usize)> {
    let mut out = Vec::with_capacity(8);
    let mut a = start;
    while a < end {
        let d = digit(keys[a], level);
        // keys are sorted, so the run of digit d ends at the first larger digit
        let len = keys[a..end].partition_point(|&k| digit(k, level) <= d);
        out.push((a, a + len));
        a += len;
    }
    out
}
