//! The grouped gravity walk shared down the tree.
//!
//! Walking every group from the root repeats, for each of the groups under a cell, the tests
//! of the nodes that every one of them accepts or opens (on a 1e6-particle Hernquist sphere the
//! node tests took a third of the walk). Here the walk descends from the root along the paths
//! to the groups, and each cell T on the way sorts the nodes it is handed into three kinds:
//! - *accepted*: the opening criterion (`walk::accept_for_box`) holds for T's cube with the
//!   strictest parameters of T's groups (smallest theta^2 and alpha |a_old|, largest softening).
//!   The criterion only loosens for a smaller box inside T with less strict parameters, so
//!   every group below accepts the node too, and it is handed down untested;
//! - *opened*: no box inside T can accept the node, whatever its groups' parameters (even the
//!   farthest point of T's cube fails the geometric limit, the relative criterion or the
//!   softening), so every group below would open it: its children are sorted in its place;
//! - *deferred*: neither; handed down to be sorted again by the cells below.
//!
//! A group then files the accepted nodes by its own far-field rule, walks the deferred nodes'
//! subtrees with its own criterion (`Tree::gravity_group_with`), and so sees exactly the
//! nodes and particles its walk from the root would have seen. Accepted nodes far enough from
//! a cell with enough targets (`local::FarField`, with T's cube) go into the cell's local
//! expansion, which is moved down to each child's centre (`LocalExpansion::shifted_to`) and
//! so reaches every group below: the cell-to-cell (M2L, L2L) sharing of the fast multipole
//! method (Greengard & Rokhlin 1987; Dehnen 2000, ApJ 536, L39).

use super::essential::Essential;
use super::local::LocalExpansion;
use super::walk::{accept_for_box, group_criterion, GravityAt, InteractionList, NodeLanes, Opening};
use super::{Node, Tree};
use crate::math::Vec3;
use rayon::prelude::*;

/// What a cell of the shared walk hands to the cells and groups below it.
#[derive(Debug, Clone, Default)]
pub struct Inherited {
    /// Nodes accepted for an ancestor cell and not in its local expansion.
    pub(crate) accepted: Vec<u32>,
    /// Nodes neither accepted nor opened for every point of the cell: to be tested below.
    pub(crate) deferred: Vec<u32>,
    /// The far nodes' local expansion of the ancestors, about the cell's centre.
    pub(crate) far: LocalExpansion,
}

impl Inherited {
    /// The start of a walk from the root: nothing accepted, the root deferred.
    pub fn root() -> Self {
        Self { accepted: Vec::new(), deferred: vec![0], far: LocalExpansion::default() }
    }
}

/// One group's inputs to `Tree::gravity_groups`: its targets' softening supports and previous
/// accelerations (in the order of its target slots) and its opening criterion.
#[derive(Debug, Clone)]
pub struct GroupInputs {
    pub h: Vec<f64>,
    pub a_old: Vec<f64>,
    pub opening: Opening,
}

impl GroupInputs {
    /// The inputs of a group whose target slots are `slots`: `target(slot)` gives a target's
    /// softening support and |a_old|, `opening(a_min)` the criterion for the smallest |a_old|.
    pub fn of(slots: &[u32], target: impl Fn(u32) -> (f64, f64), opening: impl Fn(f64) -> Opening) -> Self {
        let (h, a_old): (Vec<f64>, Vec<f64>) = slots.iter().map(|&k| target(k)).unzip();
        let opening = opening(a_old.iter().cloned().fold(f64::INFINITY, f64::min));
        Self { h, a_old, opening }
    }

    /// The group's largest softening support and its (theta^2, alpha |a_old|_min / G) from
    /// `walk::group_criterion`.
    pub fn criterion(&self, g: f64) -> (f64, f64, f64) {
        let h_max = self.h.iter().cloned().fold(0.0, f64::max);
        let a_min = self.a_old.iter().cloned().fold(f64::INFINITY, f64::min);
        let (theta2, crit) = group_criterion(self.opening, a_min, g);
        (h_max, theta2, crit)
    }
}

/// One group's results (in the order of its target slots) and the imported terminal nodes its
/// criterion would have opened (`InteractionList::forced_terminals`).
#[derive(Debug, Clone)]
pub struct GroupOutput {
    pub results: Vec<GravityAt>,
    pub forced_terminals: u64,
}

/// Groups at least this many under a cell walk their children in parallel.
const PARALLEL_GROUPS: usize = 32;

thread_local! {
    /// Each worker thread's buffers, taken by a parallel task and put back when it ends, so
    /// that they keep their capacity from task to task.
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

/// The spread of the opening parameters of the groups under a cell: the strictest set decides
/// what the cell accepts, the loosest what it may open.
#[derive(Debug, Clone, Copy)]
struct Reach {
    /// Largest softening support of the targets.
    h_max: f64,
    theta2_min: f64,
    theta2_max: f64,
    /// Smallest alpha |a_old|_min / G of the groups under the relative criterion (infinite if
    /// none is).
    crit_min: f64,
    /// Largest of them, infinite if any group has no mass condition (the geometric one).
    crit_max: f64,
    targets: usize,
}

impl Reach {
    fn of_group(inputs: &GroupInputs, g: f64) -> Self {
        let (h_max, theta2, crit) = inputs.criterion(g);
        let crit = if crit > 0.0 { crit } else { f64::INFINITY };
        Self { h_max, theta2_min: theta2, theta2_max: theta2, crit_min: crit, crit_max: crit, targets: inputs.h.len() }
    }

    fn join(self, o: Self) -> Self {
        Self {
            h_max: self.h_max.max(o.h_max),
            theta2_min: self.theta2_min.min(o.theta2_min),
            theta2_max: self.theta2_max.max(o.theta2_max),
            crit_min: self.crit_min.min(o.crit_min),
            crit_max: self.crit_max.max(o.crit_max),
            targets: self.targets + o.targets,
        }
    }

    /// True when every group under the cell [lo, hi] accepts `node`.
    fn accepted_by_all(&self, node: &Node, lo: Vec3, hi: Vec3, mean_softening: bool) -> bool {
        let crit = if self.crit_min.is_finite() { self.crit_min } else { 0.0 };
        accept_for_box(node, lo, hi, self.h_max, self.theta2_min, crit, mean_softening)
    }

    /// True when no group under the cell [lo, hi] can accept `node`: even the farthest point
    /// of the cell, the largest distance any group inside can have from the node's centre of
    /// mass, fails the softening test, the geometric limit or the relative criterion.
    fn refused_by_all(&self, node: &Node, lo: Vec3, hi: Vec3) -> bool {
        let far = (node.com - lo).abs().sup(&(hi - node.com).abs());
        let r2 = far.norm_squared();
        let s2 = node.side * node.side;
        r2 < node.h_soft_max * node.h_soft_max
            || s2 >= self.theta2_max * r2
            || (self.crit_max.is_finite() && node.mass * s2 > self.crit_max * r2 * r2)
    }
}

impl Tree {
    /// Gravity at the targets of the groups `work` (group node, its targets' tree slots; in
    /// depth-first order as `groups_holding` gives them), with the essential trees `imports`
    /// of other ranks, by one walk shared down the tree (module docs). Results per group in
    /// the order of `work`; each group sees the nodes and particles of its own walk from the
    /// root (`gravity_group_with`), with the far ones of the cells above it through their
    /// local expansions.
    pub fn gravity_groups(
        &self,
        imports: &[Essential],
        work: &[(u32, &[u32])],
        inputs: &[GroupInputs],
        g: f64,
    ) -> Vec<GroupOutput> {
        if work.is_empty() {
            return Vec::new();
        }
        let reach: Vec<Reach> = inputs.iter().map(|i| Reach::of_group(i, g)).collect();
        let shared = Shared { tree: self, imports, g };
        let mut out = Vec::with_capacity(work.len());
        shared.visit(0, &Inherited::root(), work, inputs, &reach, &mut Scratch::default(), &mut out);
        out
    }

    /// Sort the nodes `parent` hands to cell `t` (module docs) for the cell with the groups'
    /// parameters `reach`.
    fn inherit(&self, t: usize, parent: &Inherited, reach: &Reach, scratch: &mut Scratch) -> Inherited {
        let cell = &self.nodes[t];
        let half = 0.5 * cell.side;
        let (lo, hi) = (cell.centre.add_scalar(-half), cell.centre.add_scalar(half));
        let rule = self.far_field.and_then(|f| f.for_targets(reach.targets));
        let r_cell = half * 3f64.sqrt();
        let Scratch { stack, far, .. } = scratch;
        far.clear();
        let mut out = Inherited {
            accepted: Vec::with_capacity(parent.accepted.len() + 64),
            deferred: Vec::with_capacity(2 * parent.deferred.len() + 16),
            far: LocalExpansion::default(),
        };
        let mut file = |s: u32, out: &mut Inherited| {
            let n = &self.nodes[s as usize];
            if rule.is_some_and(|f| f.takes((n.com - cell.centre).norm(), n.side, r_cell)) {
                far.push(n);
            } else {
                out.accepted.push(s);
            }
        };
        for &s in &parent.accepted {
            file(s, &mut out);
        }
        stack.clear();
        stack.extend(parent.deferred.iter().rev());
        while let Some(s) = stack.pop() {
            let i = s as usize;
            let node = &self.nodes[i];
            let holds_cell = i <= t && t < i + node.skip as usize;
            if i == t || (node.leaf && !holds_cell) {
                out.deferred.push(s);
            } else if holds_cell {
                self.push_children(i, stack);
            } else if reach.accepted_by_all(node, lo, hi, self.mean_softening) {
                file(s, &mut out);
            } else if reach.refused_by_all(node, lo, hi) {
                self.push_children(i, stack);
            } else {
                out.deferred.push(s);
            }
        }
        out.far = parent.far.shifted_to(cell.centre);
        out.far.absorb(&LocalExpansion::of_nodes(cell.centre, far));
        out
    }

    /// Push the children of node `i` so that they pop in tree order.
    fn push_children(&self, i: usize, stack: &mut Vec<u32>) {
        let start = stack.len();
        let end = i + self.nodes[i].skip as usize;
        let mut c = i + 1;
        while c < end {
            stack.push(c as u32);
            c += self.nodes[c].skip as usize;
        }
        stack[start..].reverse();
    }

    /// The children of cell `t` that hold groups of `work`, each with its range of `work`.
    fn child_ranges(&self, t: usize, work: &[(u32, &[u32])]) -> Vec<(usize, std::ops::Range<usize>)> {
        let mut out = Vec::new();
        let (end, mut c, mut k) = (t + self.nodes[t].skip as usize, t + 1, 0);
        while c < end && k < work.len() {
            let c_end = c + self.nodes[c].skip as usize;
            let take = work[k..].partition_point(|w| (w.0 as usize) < c_end);
            if take > 0 {
                out.push((c, k..k + take));
                k += take;
            }
            c = c_end;
        }
        out
    }
}

/// Buffers reused by the cells and groups one thread visits.
#[derive(Debug, Default)]
struct Scratch {
    list: InteractionList,
    stack: Vec<u32>,
    far: NodeLanes,
}

/// What every cell of one shared walk reads.
struct Shared<'a> {
    tree: &'a Tree,
    imports: &'a [Essential],
    g: f64,
}

impl Shared<'_> {
    /// The groups of `work` under cell `t`, walked from what `parent` hands down, appended
    /// to `out`.
    #[allow(clippy::too_many_arguments)]
    fn visit(
        &self,
        t: usize,
        parent: &Inherited,
        work: &[(u32, &[u32])],
        inputs: &[GroupInputs],
        reach: &[Reach],
        scratch: &mut Scratch,
        out: &mut Vec<GroupOutput>,
    ) {
        let tree = self.tree;
        if work.len() == 1 && work[0].0 as usize == t {
            let inp = &inputs[0];
            let list = &mut scratch.list;
            list.forced_terminals = 0;
            let results = tree.gravity_group_with(self.imports, parent, t as u32, work[0].1, inp, self.g, list);
            out.push(GroupOutput { results, forced_terminals: list.forced_terminals });
            return;
        }
        let joined = reach.iter().skip(1).fold(reach[0], |a, &b| a.join(b));
        let here = tree.inherit(t, parent, &joined, scratch);
        let children = tree.child_ranges(t, work);
        let one = |(c, r): &(usize, std::ops::Range<usize>), scratch: &mut Scratch, out: &mut Vec<GroupOutput>| {
            self.visit(*c, &here, &work[r.clone()], &inputs[r.clone()], &reach[r.clone()], scratch, out)
        };
        if work.len() >= PARALLEL_GROUPS && children.len() > 1 {
            let parts: Vec<Vec<GroupOutput>> = children
                .par_iter()
                .map(|c| {
                    // a task nested in this one on the same thread finds the slot empty and
                    // starts with fresh buffers
                    let mut s = SCRATCH.with(|cell| cell.take());
                    let mut part = Vec::with_capacity(c.1.len());
                    one(c, &mut s, &mut part);
                    SCRATCH.with(|cell| cell.replace(s));
                    part
                })
                .collect();
            out.extend(parts.into_iter().flatten());
        } else {
            for c in &children {
                one(c, scratch, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::local::FarField;

    fn sphere(n: usize) -> (Vec<Vec3>, Vec<f64>, Vec<f64>) {
        let pos = crate::bench::hernquist_positions(n, 5).unwrap();
        (pos, vec![1.0 / n as f64; n], vec![2.8 * 0.01; n])
    }

    /// Inputs of the groups of `tree` for targets `slots` (all or some of the particles).
    fn inputs_of(tree: &Tree, work: &[(u32, &[u32])], h: &[f64], a_old: &[f64], opening: Opening) -> Vec<GroupInputs> {
        let of = |k: u32| {
            let i = tree.order[k as usize] as usize;
            (h[i], a_old[i])
        };
        work.iter().map(|&(_, slots)| GroupInputs::of(slots, of, |_| opening)).collect()
    }

    /// The shared walk against its slow twin, every group walked from the root
    /// (`gravity_group_with`): without far-field expansions both see the same nodes and
    /// particles at every target (counts equal) and give the same forces to round-off (the
    /// nodes are summed in another order); with them, the same nodes in all and the forces
    /// within the expansions' truncation. Checked for the geometric first walk and the
    /// relative one, for all targets and for a sparse subset of them.
    #[test]
    fn the_shared_walk_sees_what_each_group_walk_sees() {
        let n = 30_000;
        let (pos, mass, h) = sphere(n);
        let mut tree = Tree::build(&pos, &mass, &h, &[], 16);
        let geometric = Opening::Geometric { theta: 0.5 };
        let all: Vec<u32> = (0..n as u32).collect();
        let zeros = vec![0.0; n];
        // previous accelerations from a first walk
        let work = tree.groups_holding(64, &all);
        let first = tree.gravity_groups(&[], &work, &inputs_of(&tree, &work, &h, &zeros, geometric), 1.0);
        let mut a_old = vec![0.0; n];
        for (&(_, slots), out) in work.iter().zip(&first) {
            for (&k, r) in slots.iter().zip(&out.results) {
                a_old[tree.order[k as usize] as usize] = r.acc.norm();
            }
        }
        let relative = Opening::Relative { alpha: 0.005, theta_max: 1.0 };
        let sparse: Vec<u32> = (0..n as u32).filter(|k| k % 37 == 0 || (k / 500) % 9 == 0).collect();
        for far_field in [None, FarField::of_radii(12.0), FarField::of_radii(4.0)] {
            tree.far_field = far_field;
            for (opening, ao) in [(geometric, &zeros), (relative, &a_old)] {
                for targets in [&all, &sparse] {
                    let work = tree.groups_holding(64, targets);
                    let inputs = inputs_of(&tree, &work, &h, ao, opening);
                    let shared = tree.gravity_groups(&[], &work, &inputs, 1.0);
                    let mut list = InteractionList::default();
                    let (mut worst, mut shared_far, mut twin_far) = (0.0f64, 0u64, 0u64);
                    for ((&(node, slots), inp), out) in work.iter().zip(&inputs).zip(&shared) {
                        let twin = tree.gravity_group_with(&[], &Inherited::root(), node, slots, inp, 1.0, &mut list);
                        for (a, b) in out.results.iter().zip(&twin) {
                            assert_eq!(a.particles, b.particles);
                            assert_eq!(a.nodes + a.far_nodes, b.nodes + b.far_nodes);
                            if far_field.is_none() {
                                assert_eq!(a.nodes, b.nodes);
                            }
                            worst = worst.max((a.acc - b.acc).norm() / b.acc.norm());
                            shared_far += a.far_nodes as u64;
                            twin_far += b.far_nodes as u64;
                        }
                    }
                    eprintln!(
                        "{far_field:?} {opening:?} {} targets: worst relative difference {worst:.2e}, far nodes {shared_far} shared against {twin_far}",
                        targets.len()
                    );
                    // the expansions' truncation, (group radius / distance)^3 per node: 3.3e-6 was
                    // measured at 12 radii, 5.7e-4 at 4
                    let bound = match far_field.map(|f| f.radii) {
                        None => 1e-12,
                        Some(r) if r >= 12.0 => 1e-5,
                        Some(_) => 2e-3,
                    };
                    assert!(worst < bound, "{worst:.3e}");
                }
            }
        }
    }
}
