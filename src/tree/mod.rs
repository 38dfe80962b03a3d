//! One octree over all particles, shared by gravity and (with the SPH module) neighbour search.
//!
//! The tree keeps its own list of particle indices sorted along the Peano-Hilbert curve
//! (`order`), so leaves are contiguous ranges of that list whatever the order of the particle
//! arrays, and copies of positions, masses and softenings in that order for cache-friendly
//! leaf loops. Every cell of the Hilbert curve at every level is one contiguous key range, so a
//! node's children are the runs of equal 3-bit key digits at the next level.
//!
//! Nodes are stored depth first: a node's first child follows it and `skip` jumps over its
//! subtree, which gives a stackless walk. Each node carries mass, centre of mass, traceless
//! quadrupole, the bounding box of its particles, the largest softening support inside and, for
//! gas, the largest kernel radius inside. After a drift the tree can be *refreshed*: the same
//! nodes and membership, with moments and boxes recomputed from the new positions, which keeps
//! the multipoles exact (only the boxes get looser), or rebuilt from scratch.

pub mod build;
pub mod essential;
pub mod ghosts;
pub mod groups;
pub mod inherited;
pub mod local;
pub mod moments;
pub mod neighbours;
pub mod stage;
pub mod walk;

use crate::math::Vec3;

/// One tree node.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Node {
    /// Total mass [internal mass].
    pub mass: f64,
    /// Centre of mass.
    pub com: Vec3,
    /// Traceless quadrupole about the centre of mass, sum m (3 x x^T - r^2 I):
    /// (xx, yy, zz, xy, xz, yz).
    pub quad: [f64; 6],
    /// Centre of the bounding box of the node's particles.
    pub centre: Vec3,
    /// Side of the smallest cube centred on `centre` that holds the particles.
    pub side: f64,
    /// Largest gravitational softening support (2.8 epsilon) of the particles inside.
    pub h_soft_max: f64,
    /// Largest gas kernel radius inside (0 when no gas or no smoothing lengths yet).
    pub h_gas_max: f64,
    /// First entry of the node's particles in `Tree::order`.
    pub start: u32,
    /// Number of particles.
    pub count: u32,
    /// Number of nodes in this subtree including itself: the next node outside is `i + skip`.
    pub skip: u32,
    /// True when the node has no children.
    pub leaf: bool,
}

/// What the neighbour search reads of a node, packed apart from the multipoles so that a walk
/// touches a third of the memory: the per-axis bounding box of the node's particles (tighter
/// than the gravity walk's cube), the largest gas kernel radius, and the node's links.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SearchNode {
    /// Centre of the bounding box.
    pub centre: [f64; 3],
    /// Half extents of the bounding box along each axis.
    pub half: [f64; 3],
    /// Largest gas kernel radius inside.
    pub h_gas_max: f64,
    /// First entry in `Tree::order`.
    pub start: u32,
    /// Number of particles.
    pub count: u32,
    /// Subtree size (see `Node::skip`).
    pub skip: u32,
    /// 1 for a leaf.
    pub leaf: u32,
}

/// The octree and the particle data it holds in tree order.
#[derive(Debug, Clone, Default)]
pub struct Tree {
    /// Nodes, depth first; node 0 is the root.
    pub nodes: Vec<Node>,
    /// Particle indices in Peano-Hilbert order.
    pub order: Vec<u32>,
    /// Inverse of `order`: the tree slot of particle i.
    pub slot: Vec<u32>,
    /// Positions in tree order.
    pub pos: Vec<Vec3>,
    /// Masses in tree order.
    pub mass: Vec<f64>,
    /// Softening supports in tree order.
    pub h_soft: Vec<f64>,
    /// Gas kernel radii in tree order (0 for other particles), as of the last refresh or
    /// `update_h_gas`.
    pub h_gas: Vec<f64>,
    /// Largest number of particles in a leaf.
    pub leaf_size: usize,
    /// The nodes as the neighbour search reads them (same indices as `nodes`).
    pub search: Vec<SearchNode>,
    /// When true, a refresh recomputes only what the neighbour search reads (boxes and gas
    /// kernel radii), not masses, centres of mass, quadrupoles and softenings: set by the
    /// tree stage for runs without gravity.
    pub geometry_only: bool,
    /// When true, a particle pair is softened with the mean of the kernels at the two supports
    /// and the walk reports d pot / d h of the target (adaptive gas softening, Price & Monaghan
    /// 2007); otherwise with the larger support. Set by the tree stage.
    pub mean_softening: bool,
    /// Far nodes of the grouped gravity walk go through a local expansion about the group's
    /// centre (`tree::local`) when set; None sums every accepted node at every target. Set
    /// by the tree stage from `gravity.far_field_radii`.
    pub far_field: Option<local::FarField>,
    /// Per-node bounding boxes while a refresh aggregates them, kept so that a refresh reuses
    /// the allocation (a fresh one per step faulted in megabytes of pages).
    bounds: Vec<moments::Bounds>,
}

impl Tree {
    /// Follow a re-sort of the particle arrays (new index k holds old particle `perm[k]`):
    /// the tree's references are renumbered, its structure and data stay.
    pub fn remap(&mut self, perm: &[usize]) {
        if self.order.len() != perm.len() {
            self.order.clear(); // stale: the tree stage rebuilds it
            return;
        }
        let new_index = crate::particles::new_indices(perm);
        for o in &mut self.order {
            *o = new_index[*o as usize] as u32;
        }
        self.set_slots();
    }

    /// Recompute `slot` from `order`.
    pub fn set_slots(&mut self) {
        self.slot.resize(self.order.len(), 0);
        for (k, &i) in self.order.iter().enumerate() {
            self.slot[i as usize] = k as u32;
        }
    }

    /// Number of particles in the tree.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Bytes held by the tree (nodes and its copies of particle data).
    pub fn bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.search.capacity() * std::mem::size_of::<SearchNode>()
            + (self.order.capacity() + self.slot.capacity()) * 4
            + self.pos.capacity() * std::mem::size_of::<Vec3>()
            + (self.mass.capacity() + self.h_soft.capacity() + self.h_gas.capacity()) * 8
            + self.bounds.capacity() * std::mem::size_of::<moments::Bounds>()
    }
}

/// Point sets the tree's tests share.
#[cfg(test)]
pub(crate) mod test_points {
    use crate::math::Vec3;
    use crate::particles::reorder::{bounding_cube, keys_in_cube};

    /// `n` points of a low-discrepancy (additive recurrence) sequence filling the unit cube.
    pub fn quasi_random_cube(n: usize) -> Vec<Vec3> {
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract();
        (0..n).map(|k| Vec3::new(f(k, 0.618_033_988_7), f(k, 0.754_877_666_2), f(k, 0.569_840_291))).collect()
    }

    /// The indices of `pos` in the order of their Peano-Hilbert keys in the cube around them.
    pub fn along_the_curve(pos: &[Vec3]) -> Vec<usize> {
        let (lo, side) = bounding_cube(pos);
        let keys = keys_in_cube(pos, lo, side);
        let mut by_key: Vec<usize> = (0..pos.len()).collect();
        by_key.sort_by_key(|&i| keys[i]);
        by_key
    }
}
