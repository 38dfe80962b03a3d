//! Ghost gas: the gas particles of one rank's tree that another rank's SPH targets need as
//! neighbours, the first half of SPH across MPI ranks (issue 19, point 4; the exchange and
//! the loops over local and ghost gas follow).
//!
//! A rank describes where its active gas is (`GasDomain`: one box per cover node of its tree
//! that holds targets, the bounding box of those targets with the largest search radius among
//! them), and every other rank finds its gas particles that lie within a box's radius of the
//! box (the gather neighbours of the density loop) or, for the force loop, whose own kernel
//! radius reaches it (the scatter neighbours, from the tree's kernel-radius bounds). Every
//! neighbour any target inside the box can have is among them, since each target lies in its
//! box and searches no farther than the box's radius: `gather_box` finds what a ball of up to
//! that radius around any point of the box finds.

use super::groups::{GroupBox, GroupCandidates};
use super::Tree;
use crate::math::Vec3;

/// One box of a rank's active gas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasBox {
    /// Lower corner of the targets' positions.
    pub lo: Vec3,
    /// Upper corner.
    pub hi: Vec3,
    /// Largest search radius of the targets [internal length].
    pub reach: f64,
}

/// f64 values per `GasBox` in `GasDomain::to_f64s`.
pub const GAS_BOX_WIDTH: usize = 7;

/// Where one rank's active gas is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GasDomain {
    pub boxes: Vec<GasBox>,
}

impl GasDomain {
    /// The domain of the targets at the tree slots `slots` (increasing) of `tree`: one box per
    /// cover node (the largest nodes with at most `cover` particles) that holds targets, with
    /// `reach(slot)` the search radius of the target at a slot.
    pub fn of_slots(tree: &Tree, cover: usize, slots: &[u32], reach: impl Fn(u32) -> f64) -> Self {
        let mut boxes = Vec::new();
        tree.descend_to(
            slots,
            |n| n.count as usize <= cover,
            |_, share| {
                let Some(share) = share else { return };
                let first = tree.pos[share[0] as usize];
                let mut b = GasBox { lo: first, hi: first, reach: 0.0 };
                for &k in share {
                    let x = tree.pos[k as usize];
                    (b.lo, b.hi, b.reach) = (b.lo.inf(&x), b.hi.sup(&x), b.reach.max(reach(k)));
                }
                boxes.push(b);
            },
        );
        GasDomain { boxes }
    }

    /// The domain as `GAS_BOX_WIDTH` numbers per box (for an all-gather).
    pub fn to_f64s(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(GAS_BOX_WIDTH * self.boxes.len());
        for b in &self.boxes {
            v.extend_from_slice(b.lo.as_slice());
            v.extend_from_slice(b.hi.as_slice());
            v.push(b.reach);
        }
        v
    }

    /// Inverse of `to_f64s`; None for a buffer that is not a whole number of boxes.
    pub fn from_f64s(v: &[f64]) -> Option<Self> {
        if v.len() % GAS_BOX_WIDTH != 0 {
            return None;
        }
        let boxes = v
            .chunks_exact(GAS_BOX_WIDTH)
            .map(|c| GasBox { lo: Vec3::new(c[0], c[1], c[2]), hi: Vec3::new(c[3], c[4], c[5]), reach: c[6] })
            .collect();
        Some(GasDomain { boxes })
    }
}

impl Tree {
    /// The gas particles (indices below `n_gas`) of this tree that the targets of `domain`
    /// may have as neighbours, in increasing index: those closer to a box than its radius,
    /// and with `scatter` also those closer to it than their own kernel radius (the tree's
    /// gas kernel radii, which must be current: `update_h_gas`); nearest images when
    /// `period` is given.
    pub fn ghosts_for(&self, domain: &GasDomain, scatter: bool, n_gas: usize, period: Option<Vec3>) -> Vec<u32> {
        use rayon::prelude::*;
        let mut found: Vec<u32> = domain
            .boxes
            .par_iter()
            .map_init(GroupCandidates::default, |c, b| {
                self.gather_box(&GroupBox::spanning(b.lo, b.hi), b.reach, scatter, n_gas, period, c);
                c.indices().to_vec()
            })
            .flatten_iter()
            .collect();
        found.par_sort_unstable();
        found.dedup();
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::reorder::bounding_cube;
    use crate::tree::neighbours::separation;
    use crate::tree::test_points::{along_the_curve, quasi_random_cube};

    /// Gas with radii from 0.01 to 0.08 in a unit cube, split along the Peano-Hilbert curve
    /// into two ranks, each with its tree in the cube of all: for every third particle of
    /// rank 0 as a target, every particle of rank 1 within the target's radius (gather), or
    /// within the larger of the two radii (gather and scatter), is among the ghosts rank 1
    /// finds for rank 0's domain, isolated and periodic; and the ghosts are a minority of rank
    /// 1's gas (measured with cover nodes of at most 16 particles, the leaf size: 543 ghosts
    /// for the 257 needed, 1,384 for 817 periodic with scatter; each box searches with its
    /// largest radius, and these radii span a factor of eight; cover nodes of 64 give 1,300
    /// and 2,638).
    #[test]
    fn ghosts_hold_every_neighbour_on_the_other_rank() {
        let n = 20_000;
        let pos = quasi_random_cube(n);
        let radius: Vec<f64> = (0..n).map(|k| 0.01 + 0.07 * ((k as f64 + 0.5) * 0.311_5).fract().powi(3)).collect();
        let (lo, side) = bounding_cube(&pos);
        let by_key = along_the_curve(&pos);
        let halves = [&by_key[..n / 2], &by_key[n / 2..]];
        let tree_of = |idx: &[usize]| {
            let p: Vec<Vec3> = idx.iter().map(|&i| pos[i]).collect();
            let h: Vec<f64> = idx.iter().map(|&i| radius[i]).collect();
            Tree::build_in_cube(&p, &vec![1.0; idx.len()], &vec![0.0; idx.len()], &h, 16, true, (lo, side))
        };
        let (mine, other) = (tree_of(halves[0]), tree_of(halves[1]));
        let targets: Vec<usize> = (0..n / 2).step_by(3).collect(); // local indices of rank 0
        let mut slots: Vec<u32> = targets.iter().map(|&i| mine.slot[i]).collect();
        slots.sort_unstable();
        let local_radius = |slot: u32| radius[halves[0][mine.order[slot as usize] as usize]];
        let domain = GasDomain::of_slots(&mine, 16, &slots, local_radius);
        assert_eq!(GasDomain::from_f64s(&domain.to_f64s()).as_ref(), Some(&domain));
        for period in [None, Some(Vec3::repeat(1.0))] {
            for scatter in [false, true] {
                let ghosts = other.ghosts_for(&domain, scatter, n / 2, period);
                let mut needed = Vec::new();
                for &i in &targets {
                    let (xi, hi) = (pos[halves[0][i]], radius[halves[0][i]]);
                    for (j, &g) in halves[1].iter().enumerate() {
                        let reach = if scatter { hi.max(radius[g]) } else { hi };
                        if separation(xi, pos[g], period).norm() < reach {
                            needed.push(j as u32);
                        }
                    }
                }
                needed.sort_unstable();
                needed.dedup();
                let missing: Vec<&u32> = needed.iter().filter(|j| ghosts.binary_search(j).is_err()).collect();
                assert!(
                    missing.is_empty(),
                    "{period:?} scatter {scatter}: {} of {} missing",
                    missing.len(),
                    needed.len()
                );
                assert!(
                    !needed.is_empty() && ghosts.len() < n / 4,
                    "{} ghosts for {} needed",
                    ghosts.len(),
                    needed.len()
                );
            }
        }
    }
}
