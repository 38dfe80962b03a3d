//! Essential trees: the part of one rank's tree that another rank's force targets need.
//!
//! A rank describes where its targets are (`TargetDomain`: boxes covering its walk groups,
//! each with the largest softening support and smallest previous acceleration inside). Every
//! other rank walks its own tree against those boxes with the walk's acceptance test, in a form
//! that holds for every group inside a box: a node accepted for every box is sent as a
//! *terminal* multipole, a
//! node the domain opens is sent with its children, and an opened leaf with its particles. This
//! is the locally essential tree of Salmon & Warren (1994, J. Comput. Phys. 111, 136) in the
//! top-down form of Warren & Salmon (1993, Supercomputing '93), with GADGET-2's opening
//! criteria (Springel 2005, eq. 18).
//!
//! The acceptance test (`walk::accept_for_box`) can only become easier for a smaller box, a
//! smaller softening support and a larger previous acceleration, so a node accepted for every
//! box is accepted for each group inside one: the receiving walk (`Essential::collect`) opens
//! the same nodes a walk of one tree holding every particle would open, up to the nodes the
//! domain accepted wholesale, and it never needs a node it was not sent. A terminal node a
//! group would open is counted (`InteractionList::forced_terminals`); tests find none.

use super::walk::{accept_for_box, group_criterion, GroupWalk, InteractionList, Opening};
use super::{Node, Tree};
use crate::math::Vec3;

/// One box of a rank's force targets, as the other ranks' exports need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetBox {
    /// Lower corner of a box holding the group boxes of the targets it covers.
    pub lo: Vec3,
    /// Upper corner.
    pub hi: Vec3,
    /// Largest softening support of the targets.
    pub h_max: f64,
    /// Smallest positive |a_old| of the targets (infinite when none has one).
    pub a_min: f64,
    /// True when some target has no previous acceleration (its group uses the geometric
    /// fallback of `group_criterion`).
    pub any_without_a_old: bool,
}

/// Particles per box of a rank's target domain (`TargetDomain::of_slots`), at least.
pub const COVER_PARTICLES: usize = 256;

/// f64 values per `TargetBox` in `TargetDomain::to_f64s`.
pub const BOX_WIDTH: usize = 9;

impl TargetBox {
    /// The box of the particles of `node` of `tree`, for targets with (softening support,
    /// |a_old|) pairs `targets` (at least one).
    pub fn of(tree: &Tree, node: &Node, targets: impl Iterator<Item = (f64, f64)>) -> Self {
        let (lo, hi) = tree.slot_bounds(node);
        let mut b = TargetBox { lo, hi, h_max: 0.0, a_min: f64::INFINITY, any_without_a_old: false };
        for (h, a) in targets {
            b.h_max = b.h_max.max(h);
            if a > 0.0 && a.is_finite() {
                b.a_min = b.a_min.min(a);
            } else {
                b.any_without_a_old = true;
            }
        }
        b
    }

    /// The box holding `self` and `o`, with the extremes of both: a test it passes, each of
    /// them passes.
    pub fn union(&self, o: &TargetBox) -> TargetBox {
        TargetBox {
            lo: self.lo.inf(&o.lo),
            hi: self.hi.sup(&o.hi),
            h_max: self.h_max.max(o.h_max),
            a_min: self.a_min.min(o.a_min),
            any_without_a_old: self.any_without_a_old || o.any_without_a_old,
        }
    }

    /// (theta^2, crit) of a test that implies `group_criterion`'s for every group inside,
    /// where a group whose targets all have a previous acceleration walks with `with_a_old`
    /// and one with a target without it walks with `without`: the smallest theta^2 and the
    /// strictest mass condition of any group the box can hold.
    pub fn criterion(&self, with_a_old: Opening, without: Opening, g: f64) -> (f64, f64) {
        let (theta2, crit) = group_criterion(with_a_old, self.a_min, g);
        if self.any_without_a_old {
            let (theta2_first, _) = group_criterion(without, 0.0, g);
            (theta2.min(theta2_first), crit)
        } else {
            (theta2, crit)
        }
    }
}

/// Where one rank's force targets are: boxes that together hold every group box of its
/// targets, each with the extremes of its targets' softenings and previous accelerations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TargetDomain {
    pub boxes: Vec<TargetBox>,
}

impl TargetDomain {
    /// No targets.
    pub fn empty() -> Self {
        TargetDomain::default()
    }

    /// The domain of the targets at the tree slots `slots` (increasing) of `tree`: one box per
    /// cover node (the largest nodes with at most `cover` particles, which hold every walk
    /// group of at most `cover` particles) that holds targets, the bounding box of the node's
    /// particles, found along the paths to the targets (O(targets log N)). `target(slot)`
    /// gives a target's softening support and |a_old|.
    pub fn of_slots(tree: &Tree, cover: usize, slots: &[u32], target: impl Fn(u32) -> (f64, f64)) -> Self {
        let mut boxes = Vec::new();
        tree.descend_to(
            slots,
            |n| n.count as usize <= cover,
            |i, share| {
                if let Some(share) = share {
                    boxes.push(TargetBox::of(tree, &tree.nodes[i], share.iter().map(|&k| target(k))));
                }
            },
        );
        TargetDomain { boxes }
    }

    /// True when there are no targets.
    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// The domain in at most `most` boxes, each the union of a run of consecutive boxes (the
    /// top levels of the domain's box hierarchy: neighbours along the curve are neighbours in
    /// space). A node a tree accepts for every coarse box it accepts for every box inside,
    /// so an essential tree made for the coarse domain serves the domain: it opens more nodes,
    /// and the receiving walk files the same interactions.
    pub fn coarse(&self, most: usize) -> TargetDomain {
        let (n, most) = (self.boxes.len(), most.max(1));
        if n <= most {
            return self.clone();
        }
        let run = |k: usize| &self.boxes[n * k / most..n * (k + 1) / most];
        let boxes = (0..most).map(|k| run(k).iter().skip(1).fold(run(k)[0], |a, b| a.union(b))).collect();
        TargetDomain { boxes }
    }

    /// The boxes of this domain that coarse box `k` of `coarse(most)` holds.
    pub fn run_of_coarse(&self, most: usize, k: usize) -> &[TargetBox] {
        let (n, most) = (self.boxes.len(), most.max(1));
        if n <= most {
            return &self.boxes[k..k + 1];
        }
        &self.boxes[n * k / most..n * (k + 1) / most]
    }

    /// A coarse domain with each box k for which `runs` has an entry replaced by the boxes
    /// of that entry (the full domain's boxes inside it), in order.
    pub fn refined(&self, mut runs: impl FnMut(usize) -> Option<Vec<TargetBox>>) -> TargetDomain {
        let mut boxes = Vec::with_capacity(self.boxes.len());
        for (k, b) in self.boxes.iter().enumerate() {
            match runs(k) {
                Some(fine) => boxes.extend(fine),
                None => boxes.push(*b),
            }
        }
        TargetDomain { boxes }
    }

    /// The domain as `BOX_WIDTH` numbers per box (for an all-gather).
    pub fn to_f64s(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(BOX_WIDTH * self.boxes.len());
        for b in &self.boxes {
            v.extend_from_slice(b.lo.as_slice());
            v.extend_from_slice(b.hi.as_slice());
            v.extend_from_slice(&[b.h_max, b.a_min, f64::from(u8::from(b.any_without_a_old))]);
        }
        v
    }

    /// Inverse of `to_f64s`.
    pub fn from_f64s(v: &[f64]) -> Option<Self> {
        if v.len() % BOX_WIDTH != 0 {
            return None;
        }
        let boxes = v
            .chunks_exact(BOX_WIDTH)
            .map(|c| TargetBox {
                lo: Vec3::new(c[0], c[1], c[2]),
                hi: Vec3::new(c[3], c[4], c[5]),
                h_max: c[6],
                a_min: c[7],
                any_without_a_old: c[8] != 0.0,
            })
            .collect();
        Some(TargetDomain { boxes })
    }
}

/// The part of a tree exported for another rank's domain: nodes depth first (with `skip`
/// renumbered; `start`/`count` of a leaf index `pos`), a terminal flag per node, and the
/// particles of the opened leaves.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Essential {
    pub nodes: Vec<Node>,
    /// True for a node sent as a multipole only (its subtree stays with its rank).
    pub terminal: Vec<bool>,
    pub pos: Vec<Vec3>,
    pub mass: Vec<f64>,
    pub h_soft: Vec<f64>,
}

/// f64 values per node in `Essential::to_f64s`.
const NODE_WIDTH: usize = 21;
/// f64 values per particle.
const PARTICLE_WIDTH: usize = 5;

impl Tree {
    /// The essential tree of this tree for a rank whose targets are in `domain`, whose groups
    /// walk with `with_a_old` or, with a target that has no previous acceleration, `without`
    /// (see `TargetBox::criterion`), with gravitational constant `g`.
    pub fn essential_for(&self, domain: &TargetDomain, with_a_old: Opening, without: Opening, g: f64) -> Essential {
        self.essential_noting(domain, with_a_old, without, g, None)
    }

    /// `essential_for`, and when `rejecting` is given, the flag of every box of `domain` that
    /// rejects a leaf whose particles the tree sends: the boxes to refine (`TargetDomain::refined`).
    pub fn essential_noting(
        &self,
        domain: &TargetDomain,
        with_a_old: Opening,
        without: Opening,
        g: f64,
        mut rejecting: Option<&mut Vec<bool>>,
    ) -> Essential {
        let mut out = Essential::default();
        if domain.is_empty() || self.nodes.is_empty() {
            return out;
        }
        let boxes = BoxHierarchy::of(&domain.boxes, with_a_old, without, g);
        if let Some(r) = rejecting.as_deref_mut() {
            r.clear();
            r.resize(domain.boxes.len(), false);
        }
        let accepts = |n: &Node| boxes.accept_everywhere(n, self.mean_softening);
        // open ancestors: (index in out, end of their subtree in self.nodes)
        let mut open: Vec<(usize, usize)> = Vec::new();
        let mut i = 0usize;
        while i < self.nodes.len() {
            close_finished(&mut open, &mut out, i);
            let node = self.nodes[i];
            if accepts(&node) {
                out.push_node(Node { skip: 1, leaf: false, start: 0, ..node }, true);
                i += node.skip as usize;
            } else if node.leaf {
                // a leaf of one particle goes as that particle whatever the box: no box asks
                // for less
                if let Some(r) = rejecting.as_deref_mut().filter(|_| node.count > 1) {
                    boxes.note_rejecting(&node, self.mean_softening, r);
                }
                let (a, b) = (node.start as usize, (node.start + node.count) as usize);
                let start = out.pos.len() as u32;
                out.pos.extend_from_slice(&self.pos[a..b]);
                out.mass.extend_from_slice(&self.mass[a..b]);
                out.h_soft.extend_from_slice(&self.h_soft[a..b]);
                out.push_node(Node { skip: 1, start, ..node }, false);
                i += 1;
            } else {
                open.push((out.nodes.len(), i + node.skip as usize));
                out.push_node(Node { start: 0, ..node }, false);
                i += 1;
            }
        }
        close_finished(&mut open, &mut out, usize::MAX);
        out
    }
}

/// A domain's boxes in a binary hierarchy over their order (the Peano-Hilbert order of the
/// rank's tree, so that neighbours in the list are neighbours in space), depth first: each
/// node holds the union of its boxes with their extremes, for which the acceptance test is
/// stricter than for any box inside, so a node accepted there is accepted for all of them and
/// a far node costs one test instead of one per box.
struct BoxHierarchy {
    /// (union box, theta^2, crit, subtree size, leaf), depth first.
    nodes: Vec<(TargetBox, f64, f64, usize, bool)>,
}

impl BoxHierarchy {
    fn of(boxes: &[TargetBox], with_a_old: Opening, without: Opening, g: f64) -> Self {
        let mut h = BoxHierarchy { nodes: Vec::with_capacity(2 * boxes.len()) };
        if !boxes.is_empty() {
            h.add(boxes, with_a_old, without, g);
        }
        h
    }

    fn add(&mut self, boxes: &[TargetBox], with_a_old: Opening, without: Opening, g: f64) {
        let u = boxes.iter().skip(1).fold(boxes[0], |a, b| a.union(b));
        let (theta2, crit) = u.criterion(with_a_old, without, g);
        let k = self.nodes.len();
        self.nodes.push((u, theta2, crit, 1, boxes.len() == 1));
        if boxes.len() > 1 {
            let mid = boxes.len() / 2;
            self.add(&boxes[..mid], with_a_old, without, g);
            self.add(&boxes[mid..], with_a_old, without, g);
        }
        self.nodes[k].3 = self.nodes.len() - k;
    }

    /// Set `rejecting[k]` for every box k that does not accept `node` (the hierarchy's leaves
    /// are the boxes in order).
    fn note_rejecting(&self, node: &Node, mean_softening: bool, rejecting: &mut [bool]) {
        let (mut i, mut k) = (0, 0);
        while i < self.nodes.len() {
            let (b, theta2, crit, skip, leaf) = &self.nodes[i];
            if accept_for_box(node, b.lo, b.hi, b.h_max, *theta2, *crit, mean_softening) {
                k += skip.div_ceil(2); // a subtree of `skip` nodes holds (skip + 1) / 2 boxes
                i += skip;
            } else if *leaf {
                rejecting[k] = true;
                k += 1;
                i += 1;
            } else {
                i += 1;
            }
        }
    }

    /// True when `node` is accepted for every box.
    fn accept_everywhere(&self, node: &Node, mean_softening: bool) -> bool {
        let mut i = 0;
        while i < self.nodes.len() {
            let (b, theta2, crit, skip, leaf) = &self.nodes[i];
            if accept_for_box(node, b.lo, b.hi, b.h_max, *theta2, *crit, mean_softening) {
                i += skip;
            } else if *leaf {
                return false;
            } else {
                i += 1;
            }
        }
        true
    }
}

/// Set the `skip` of every open ancestor whose subtree in the source tree ends at or before
/// source node `i`.
fn close_finished(open: &mut Vec<(usize, usize)>, out: &mut Essential, i: usize) {
    while let Some(&(k, end)) = open.last() {
        if i < end {
            break;
        }
        out.nodes[k].skip = (out.nodes.len() - k) as u32;
        open.pop();
    }
}

impl Essential {
    fn push_node(&mut self, n: Node, terminal: bool) {
        self.nodes.push(n);
        self.terminal.push(terminal);
    }

    /// Number of nodes sent.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of particles sent.
    pub fn particle_count(&self) -> usize {
        self.pos.len()
    }

    /// Add what the group of `walk` needs from this essential tree to `list`: its accepted
    /// nodes (near or far, as for the local tree) and the particles of the leaves it opens.
    pub fn collect(&self, walk: &GroupWalk, list: &mut InteractionList) {
        let mut i = 0usize;
        while i < self.nodes.len() {
            let node = &self.nodes[i];
            let accept = walk.accepts(node);
            if accept || self.terminal[i] {
                if !accept {
                    list.forced_terminals += 1;
                }
                walk.file(node, list);
                i += node.skip as usize;
            } else if node.leaf {
                let r = node.start as usize..(node.start + node.count) as usize;
                list.push_foreign(&self.pos[r.clone()], &self.mass[r.clone()], &self.h_soft[r]);
                i += 1;
            } else {
                i += 1;
            }
        }
    }

    /// The essential tree as numbers, for a send: node and particle counts, then each node
    /// (`NODE_WIDTH` values, the terminal flag last) and each particle (position, mass,
    /// softening support). Integers are exact in f64 up to 2^53.
    pub fn to_f64s(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(2 + NODE_WIDTH * self.nodes.len() + PARTICLE_WIDTH * self.pos.len());
        v.push(self.nodes.len() as f64);
        v.push(self.pos.len() as f64);
        for (n, &t) in self.nodes.iter().zip(&self.terminal) {
            v.push(n.mass);
            v.extend_from_slice(n.com.as_slice());
            v.extend_from_slice(&n.quad);
            v.extend_from_slice(n.centre.as_slice());
            v.extend_from_slice(&[n.side, n.h_soft_max, n.h_gas_max]);
            v.extend_from_slice(&[f64::from(n.start), f64::from(n.count), f64::from(n.skip)]);
            v.push(f64::from(u8::from(n.leaf)));
            v.push(f64::from(u8::from(t)));
        }
        for ((p, &m), &h) in self.pos.iter().zip(&self.mass).zip(&self.h_soft) {
            v.extend_from_slice(&[p.x, p.y, p.z, m, h]);
        }
        v
    }

    /// Inverse of `to_f64s`; None when `v` is not such a buffer.
    pub fn from_f64s(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return Some(Essential::default());
        }
        let (n_nodes, n_part) = (*v.first()? as usize, *v.get(1)? as usize);
        if v.len() != 2 + NODE_WIDTH * n_nodes + PARTICLE_WIDTH * n_part {
            return None;
        }
        let mut out = Essential::default();
        for c in v[2..2 + NODE_WIDTH * n_nodes].chunks_exact(NODE_WIDTH) {
            let node = Node {
                mass: c[0],
                com: Vec3::new(c[1], c[2], c[3]),
                quad: [c[4], c[5], c[6], c[7], c[8], c[9]],
                centre: Vec3::new(c[10], c[11], c[12]),
                side: c[13],
                h_soft_max: c[14],
                h_gas_max: c[15],
                start: c[16] as u32,
                count: c[17] as u32,
                skip: c[18] as u32,
                leaf: c[19] != 0.0,
            };
            out.push_node(node, c[20] != 0.0);
        }
        for c in v[2 + NODE_WIDTH * n_nodes..].chunks_exact(PARTICLE_WIDTH) {
            out.pos.push(Vec3::new(c[0], c[1], c[2]));
            out.mass.push(c[3]);
            out.h_soft.push(c[4]);
        }
        let leaves_fit = out.nodes.iter().all(|n| !n.leaf || (n.start + n.count) as usize <= out.pos.len());
        let skips_fit =
            out.nodes.iter().enumerate().all(|(i, n)| n.skip >= 1 && i + n.skip as usize <= out.nodes.len());
        (leaves_fit && skips_fit).then_some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::reorder::bounding_cube;
    use crate::physics::gravity::direct_acc_pot;
    use crate::tree::inherited::{GroupInputs, Inherited};
    use crate::tree::test_points::{along_the_curve, quasi_random_cube};
    use crate::tree::walk::GravityAt;

    /// One simulated rank: its particles' global indices and its tree.
    struct Rank {
        idx: Vec<usize>,
        tree: Tree,
    }

    /// A rank's tree, built in the cube of all particles as the ranks build theirs.
    fn rank_of(idx: Vec<usize>, pos: &[Vec3], mass: &[f64], h: &[f64]) -> Rank {
        let p: Vec<Vec3> = idx.iter().map(|&i| pos[i]).collect();
        let m: Vec<f64> = idx.iter().map(|&i| mass[i]).collect();
        let s: Vec<f64> = idx.iter().map(|&i| h[i]).collect();
        Rank { tree: Tree::build_in_cube(&p, &m, &s, &[], 16, false, bounding_cube(pos)), idx }
    }

    /// Forces on every particle of `r` (by global index) from its tree and `imports`, and the
    /// forced terminal nodes; `domain` receives the rank's target domain when given.
    fn forces(
        r: &Rank,
        imports: &[Essential],
        h: &[f64],
        a_old: &[f64],
        opening: Opening,
    ) -> (Vec<(usize, GravityAt)>, u64) {
        let mut list = InteractionList::default();
        let mut out = Vec::new();
        for gr in r.tree.groups(64) {
            let n = r.tree.nodes[gr.node as usize];
            let slots: Vec<u32> = (n.start..n.start + n.count).collect();
            let glob: Vec<usize> = slots.iter().map(|&k| r.idx[r.tree.order[k as usize] as usize]).collect();
            let inputs = GroupInputs {
                h: glob.iter().map(|&i| h[i]).collect(),
                a_old: glob.iter().map(|&i| a_old[i]).collect(),
                opening,
            };
            let res = r.tree.gravity_group_with(imports, &Inherited::root(), gr.node, &slots, &inputs, 1.0, &mut list);
            out.extend(glob.into_iter().zip(res));
        }
        (out, list.forced_terminals)
    }

    fn domain_of(r: &Rank, h: &[f64], a_old: &[f64]) -> TargetDomain {
        let global = |k: u32| r.idx[r.tree.order[k as usize] as usize];
        let all: Vec<u32> = (0..r.tree.len() as u32).collect();
        TargetDomain::of_slots(&r.tree, COVER_PARTICLES, &all, |k| (h[global(k)], a_old[global(k)]))
    }

    fn median(mut e: Vec<f64>) -> f64 {
        e.sort_by(f64::total_cmp);
        e[e.len() / 2]
    }

    fn p99(mut e: Vec<f64>) -> f64 {
        e.sort_by(f64::total_cmp);
        e[(0.99 * (e.len() - 1) as f64).round() as usize]
    }

    /// A Hernquist sphere split at the median Peano-Hilbert key into two ranks: each rank's
    /// forces from its own tree plus the other's essential tree match direct summation as well
    /// as one tree over all particles does, with no terminal node forced, and the exports
    /// are a fraction of the other rank's particles.
    #[test]
    fn essential_trees_give_the_accuracy_of_one_tree() {
        let n = 20_000;
        let pos = crate::bench::hernquist_positions(n, 3).unwrap();
        let mass = vec![1.0 / n as f64; n];
        let h = vec![2.8 * 0.01; n];
        let by_key = along_the_curve(&pos);
        let ranks =
            [rank_of(by_key[..n / 2].to_vec(), &pos, &mass, &h), rank_of(by_key[n / 2..].to_vec(), &pos, &mass, &h)];
        let whole = rank_of((0..n).collect(), &pos, &mass, &h);
        let zeros = vec![0.0; n];
        let (first, _) = forces(&whole, &[], &h, &zeros, Opening::Geometric { theta: 0.5 });
        let mut a_old = vec![0.0; n];
        for (i, g) in &first {
            a_old[*i] = g.acc.norm();
        }
        let checked: Vec<usize> = (0..n).step_by(10).collect();
        let exact: Vec<Vec3> = checked.iter().map(|&i| direct_acc_pot(&pos, &mass, &h, 1.0, i).0).collect();
        let errors = |res: &[(usize, GravityAt)]| -> Vec<f64> {
            let mut acc = vec![Vec3::zeros(); n];
            for (i, g) in res {
                acc[*i] = g.acc;
            }
            checked.iter().zip(&exact).map(|(&i, a)| (acc[i] - a).norm() / a.norm()).collect()
        };
        for (opening, ao) in
            [(Opening::Geometric { theta: 0.5 }, &zeros), (Opening::Relative { alpha: 0.005, theta_max: 1.0 }, &a_old)]
        {
            let mut split = Vec::new();
            let mut isolated = Vec::new();
            for (me, other) in [(0, 1), (1, 0)] {
                let dom = domain_of(&ranks[me], &h, ao);
                let e = ranks[other].tree.essential_for(&dom, opening, opening, 1.0);
                assert_eq!(Essential::from_f64s(&e.to_f64s()).as_ref(), Some(&e));
                // near the curve's split through the cusp most leaves face the other rank at this N
                // (a third at 2e5 particles, a fifth with the relative criterion)
                assert!(e.particle_count() < n / 2 * 9 / 10, "{opening:?}: {} particles exported", e.particle_count());
                let (res, forced) = forces(&ranks[me], std::slice::from_ref(&e), &h, ao, opening);
                assert_eq!(forced, 0, "{opening:?}");
                split.extend(res);
                isolated.extend(forces(&ranks[me], &[], &h, ao, opening).0);
            }
            // in the cube of all particles the ranks' trees hold the one tree's cells, except the
            // cells the curve's split cuts (one per level), so the errors are nearly the same:
            // here p99 +0.7% and p50 +7% for the geometric walk; `bench gravity` at 1e6
            // particles finds the same p50 and p99 to three digits on two ranks as on one
            let (e_split, e_whole) = (errors(&split), errors(&forces(&whole, &[], &h, ao, opening).0));
            let (p_split, p_whole) = (p99(e_split.clone()), p99(e_whole.clone()));
            let (m_split, m_whole) = (median(e_split), median(e_whole));
            assert!(p_split < 1.1 * p_whole && p_split < 2e-3, "{opening:?}: p99 {p_split:.3e} against {p_whole:.3e}");
            assert!(m_split < 1.15 * m_whole, "{opening:?}: p50 {m_split:.3e} against {m_whole:.3e}");
            assert!(p99(errors(&isolated)) > 0.1, "without the imports the forces are wrong");
            // momentum: the split forces are as nearly symmetric as one tree's
            let net: Vec3 = split.iter().map(|(i, g)| g.acc * mass[*i]).sum();
            let scale: f64 = split.iter().map(|(i, g)| g.acc.norm() * mass[*i]).sum();
            assert!(net.norm() / scale < 2e-3, "{opening:?}: net force {:.2e}", net.norm() / scale);
        }
    }

    const GEO: Opening = Opening::Geometric { theta: 0.5 };

    /// `n` positions split along the Peano-Hilbert curve into `ranks` equal segments, each
    /// rank's tree built in the cube of all.
    fn split_along_the_curve(pos: &[Vec3], ranks: usize, h: &[f64]) -> Vec<Rank> {
        let n = pos.len();
        let mass = vec![1.0 / n as f64; n];
        let by_key = along_the_curve(pos);
        (0..ranks).map(|r| rank_of(by_key[n * r / ranks..n * (r + 1) / ranks].to_vec(), pos, &mass, h)).collect()
    }

    /// An essential tree made for a coarse domain (`TargetDomain::coarse`) opens more nodes
    /// than one made for the full domain, one made for the coarse domain refined where it
    /// rejects leaves lies between, and all three give the receiving walks the same forces,
    /// bit for bit, with both criteria.
    #[test]
    fn an_export_for_the_coarse_domain_gives_the_same_forces() {
        let n = 20_000;
        let pos = crate::bench::hernquist_positions(n, 3).unwrap();
        let h = vec![2.8 * 0.01; n];
        let ranks = split_along_the_curve(&pos, 2, &h);
        let a_old: Vec<f64> = pos.iter().map(|x| 1.0 / (x.norm() + 0.1).powi(2)).collect();
        for (opening, ao) in [(GEO, vec![0.0; n]), (Opening::Relative { alpha: 0.005, theta_max: 1.0 }, a_old)] {
            let dom = domain_of(&ranks[0], &h, &ao);
            let coarse = dom.coarse(8);
            assert_eq!(coarse.boxes.len(), 8);
            let fine = ranks[1].tree.essential_for(&dom, opening, opening, 1.0);
            let wide = ranks[1].tree.essential_for(&coarse, opening, opening, 1.0);
            assert!(wide.node_count() > fine.node_count() && wide.particle_count() >= fine.particle_count());
            let (a, fa) = forces(&ranks[0], std::slice::from_ref(&fine), &h, &ao, opening);
            let (b, fb) = forces(&ranks[0], std::slice::from_ref(&wide), &h, &ao, opening);
            // refined where a coarse box rejects a leaf: between the two, the same forces
            let mut rejecting = Vec::new();
            ranks[1].tree.essential_noting(&coarse, opening, opening, 1.0, Some(&mut rejecting));
            let refined = coarse.refined(|k| rejecting[k].then(|| dom.run_of_coarse(8, k).to_vec()));
            let mid = ranks[1].tree.essential_for(&refined, opening, opening, 1.0);
            assert!(mid.node_count() <= wide.node_count() && mid.node_count() >= fine.node_count());
            let (c, fc) = forces(&ranks[0], std::slice::from_ref(&mid), &h, &ao, opening);
            assert_eq!((fa, fb, fc), (0, 0, 0));
            for (((i, x), (j, y)), (k, z)) in a.iter().zip(&b).zip(&c) {
                assert!(i == j && j == k);
                assert!(x.acc == y.acc && x.pot == y.pot, "{opening:?}: particle {i}");
                assert!(x.acc == z.acc && x.pot == z.pot, "{opening:?}: particle {i}");
            }
        }
    }

    /// 16 ranks of a million particles in a cube, split along the curve: each rank's tree is
    /// made for every other rank's coarse domain (64 boxes) and refined where a coarse box
    /// rejects a leaf. A rank then holds the coarse domains of all plus the full boxes of the
    /// parts of other domains its leaves face: less than half the boxes that gathering every
    /// full domain gives it (measured: at most 1,545 against 4,159, 64 x 16 of them coarse).
    #[test]
    fn the_boxes_a_rank_receives_follow_the_domains_surfaces() {
        let n = 1_000_000;
        let pos = quasi_random_cube(n);
        let h = vec![2.8 * 0.001; n];
        let p = 16;
        let ranks = split_along_the_curve(&pos, p, &h);
        let zeros = vec![0.0; n];
        let domains: Vec<TargetDomain> = ranks.iter().map(|r| domain_of(r, &h, &zeros)).collect();
        let all: usize = domains.iter().map(|d| d.boxes.len()).sum();
        let (mut received, mut refined_pairs) = (vec![64 * p; p], 0);
        let mut rejecting = Vec::new();
        for (s, d) in domains.iter().enumerate() {
            let coarse = d.coarse(64);
            for (r, rank) in ranks.iter().enumerate().filter(|(r, _)| *r != s) {
                rank.tree.essential_noting(&coarse, GEO, GEO, 1.0, Some(&mut rejecting));
                let runs: usize =
                    rejecting.iter().enumerate().filter(|(_, &x)| x).map(|(k, _)| d.run_of_coarse(64, k).len()).sum();
                received[r] += runs;
                refined_pairs += usize::from(runs > 0);
            }
        }
        let most = *received.iter().max().unwrap();
        assert!(2 * most < all, "a rank holds {most} boxes against {all}");
        assert!(refined_pairs < p * (p - 1) * 2 / 3, "{refined_pairs} of {} pairs refined", p * (p - 1));
    }
}
