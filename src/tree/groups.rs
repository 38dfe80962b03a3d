//! Shared neighbour walks: target particles that lie close together along the tree's
//! Peano-Hilbert order form a group, the tree is walked once for the group's bounding box, and
//! each member then filters the group's candidates by its own radius. A walk per particle
//! visits nearly the same nodes as its neighbours' walks; sharing it replaces N walks by
//! N / (group size) walks and turns the per-member search into a scan of one contiguous list.
//! `brute_force_ball` is the exact twin the tests compare every member's list with.

use super::neighbours::separation;
use super::{SearchNode, Tree};
use crate::math::Vec3;
use rayon::prelude::*;

/// Most members of one group.
pub const GROUP_MAX_MEMBERS: usize = 32;

/// Largest side of a group's box in units of its first member's search radius: a larger group
/// shares its walk among more members but gives each more candidates to scan.
pub const GROUP_EXTENT: f64 = 1.0;

/// Targets split into compact groups, each a range of `order`.
#[derive(Debug, Clone, Default)]
pub struct Groups {
    /// Positions in the caller's target list, sorted by tree slot.
    pub order: Vec<u32>,
    /// Group g is `order[bounds[g]..bounds[g + 1]]`.
    pub bounds: Vec<u32>,
    /// The particle index of each entry of `order`.
    particle: Vec<u32>,
    /// Each group's bounding box.
    boxes: Vec<GroupBox>,
}

impl Groups {
    /// Group `targets` (particle indices in `tree`): taken in tree order, a group keeps adding
    /// members while it has fewer than `GROUP_MAX_MEMBERS` and its bounding box's largest side
    /// stays below `max_extent(i)` of its first member i.
    pub fn new(tree: &Tree, pos: &[Vec3], targets: &[usize], max_extent: impl Fn(usize) -> f64) -> Self {
        let mut order: Vec<u32> = (0..targets.len() as u32).collect();
        let slot = |k: &u32| tree.slot.get(targets[*k as usize]).copied().unwrap_or(u32::MAX);
        order.par_sort_unstable_by_key(slot);
        let particle: Vec<u32> = order.iter().map(|&k| targets[k as usize] as u32).collect();
        let (mut bounds, mut boxes) = (vec![0u32], Vec::new());
        let (mut lo, mut hi, mut limit) = (Vec3::zeros(), Vec3::zeros(), 0.0);
        for (n, &i) in particle.iter().enumerate() {
            let x = pos[i as usize];
            let start = *bounds.last().unwrap_or(&0) as usize;
            if n > start {
                let (l, h) = (lo.inf(&x), hi.sup(&x));
                if n - start < GROUP_MAX_MEMBERS && (h - l).max() <= limit {
                    (lo, hi) = (l, h);
                    continue;
                }
                bounds.push(n as u32);
                boxes.push(GroupBox::spanning(lo, hi));
            }
            (lo, hi, limit) = (x, x, max_extent(i as usize));
        }
        if order.len() as u32 > *bounds.last().unwrap_or(&0) {
            bounds.push(order.len() as u32);
            boxes.push(GroupBox::spanning(lo, hi));
        }
        Self { order, bounds, particle, boxes }
    }

    /// Number of groups.
    pub fn len(&self) -> usize {
        self.bounds.len().saturating_sub(1)
    }

    /// True when there are no groups.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Positions in the target list of group g's members.
    pub fn members(&self, g: usize) -> &[u32] {
        &self.order[self.bounds[g] as usize..self.bounds[g + 1] as usize]
    }

    /// Particle indices of group g's members, in the order of `members`.
    pub fn particles(&self, g: usize) -> impl Iterator<Item = usize> + '_ {
        self.particle[self.bounds[g] as usize..self.bounds[g + 1] as usize].iter().map(|&i| i as usize)
    }

    /// The bounding box of group g's members.
    pub fn bounding_box(&self, g: usize) -> &GroupBox {
        &self.boxes[g]
    }

    /// The largest `radius(i)` over group g's members i.
    pub fn largest(&self, g: usize, radius: impl Fn(usize) -> f64) -> f64 {
        self.particles(g).map(radius).fold(0.0, f64::max)
    }

    /// Run `f(state, g, out)` for every group g in parallel, where `out` is g's slice of the
    /// per-member results in member order and `state` comes from `init` (one per task).
    /// Returns the per-member results in the order of the target list, and `f`'s value for
    /// each group in group order. Each group writes its members' entries of the one results
    /// vector itself, so no serial pass fills or permutes it.
    pub fn map<T, S, R, E>(
        &self,
        init: impl Fn() -> S + Sync + Send,
        f: impl Fn(&mut S, usize, &mut [T]) -> Result<R, E> + Sync + Send,
    ) -> Result<(Vec<T>, Vec<R>), E>
    where
        T: Copy + Default + Send,
        R: Send,
        E: Send,
    {
        let n = self.order.len();
        let mut results: Vec<T> = Vec::with_capacity(n);
        let slots = DisjointSlots { ptr: results.as_mut_ptr(), len: n };
        let per_group = (0..self.len())
            .into_par_iter()
            .map_init(
                || (init(), Vec::new()),
                |(st, buf), g| {
                    let members = self.members(g);
                    buf.clear();
                    buf.resize(members.len(), T::default());
                    let r = f(st, g, buf)?;
                    for (&k, &v) in members.iter().zip(buf.iter()) {
                        slots.write(k as usize, v);
                    }
                    Ok(r)
                },
            )
            .collect::<Result<Vec<R>, E>>()?;
        // SAFETY: `order` is a permutation of 0..n (`Groups::new` sorts 0..n) and the groups
        // partition it, so the loop above wrote every one of the n entries exactly once
        unsafe { results.set_len(n) };
        Ok((results, per_group))
    }
}

/// Write access to distinct entries of one vector's spare capacity from many tasks: the
/// entries of a permutation, each written by the one task that owns it.
struct DisjointSlots<T> {
    ptr: *mut T,
    len: usize,
}

// SAFETY: tasks write distinct entries (the caller's invariant), and T: Send
unsafe impl<T: Send> Sync for DisjointSlots<T> {}

impl<T> DisjointSlots<T> {
    /// Write entry k (< len), which no other task writes.
    #[inline]
    fn write(&self, k: usize, v: T) {
        assert!(k < self.len, "slot {k} beyond {}", self.len);
        // SAFETY: k is in bounds of the allocation (checked above) and written by one task only
        unsafe { self.ptr.add(k).write(v) }
    }
}

/// The axis-aligned box around a group's members, in the coordinates of the particles.
#[derive(Debug, Clone, Copy)]
pub struct GroupBox {
    pub centre: Vec3,
    pub half: Vec3,
}

impl GroupBox {
    /// The box with corners `lo` and `hi`.
    pub(crate) fn spanning(lo: Vec3, hi: Vec3) -> Self {
        Self { centre: (lo + hi) * 0.5, half: (hi - lo) * 0.5 }
    }

    /// Squared distance from the box to a box of centre `c` and half sides `h` (0 when they
    /// overlap), nearest image if periodic.
    #[inline]
    fn distance2_to_box(&self, c: Vec3, h: [f64; 3], period: Option<Vec3>) -> f64 {
        let d = separation(c, self.centre, period);
        let mut s = 0.0;
        for k in 0..3 {
            let o = (d[k].abs() - self.half[k] - h[k]).max(0.0);
            s += o * o;
        }
        s
    }

    #[inline]
    fn distance2_to_node(&self, n: &SearchNode, period: Option<Vec3>) -> f64 {
        self.distance2_to_box(Vec3::from(n.centre), n.half, period)
    }
}

/// The particles a group may need, in tree order, as structure-of-arrays for vectorised scans:
/// indices, positions relative to the group's centre (nearest image when periodic), and for a
/// gather-scatter walk the squared kernel radii. The arrays only grow; the first `len` entries
/// are the candidates, so that a walk writes each leaf's particles without resizing.
#[derive(Debug, Clone, Default)]
pub struct GroupCandidates {
    idx: Vec<u32>,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    /// Squared kernel radii h_j^2 (not written for a gather-only walk).
    h2: Vec<f64>,
    /// Number of candidates.
    len: usize,
    /// The group's centre.
    centre: Vec3,
    /// Period when differences of relative positions may need wrapping again (the group's box
    /// plus its reach spans a quarter of the box or more).
    wrap: Option<Vec3>,
    /// The period, for members' own positions.
    period: Option<Vec3>,
    /// True when the walk keeps h_j^2 (gather-scatter).
    keeps_h2: bool,
}

/// Number of candidates whose distances one pass of `GroupCandidates::within` computes before
/// it picks the close ones.
const SCAN_CHUNK: usize = 64;

impl GroupCandidates {
    /// Particle indices of the candidates.
    #[inline]
    pub fn indices(&self) -> &[u32] {
        &self.idx[..self.len]
    }

    /// Particle index of candidate m.
    #[inline]
    pub fn index(&self, m: usize) -> u32 {
        self.idx[m]
    }

    /// Squared kernel radius of candidate m (gather-scatter walks only).
    #[inline]
    pub fn h2(&self, m: usize) -> f64 {
        self.h2[m]
    }

    /// Position of a point relative to the group's centre, as the candidates' are.
    #[inline]
    pub fn relative(&self, x: Vec3) -> Vec3 {
        separation(x, self.centre, self.period)
    }

    /// Call `found(m, d, r^2)` for every candidate m with r^2 = |d|^2 below `limit2(m)`,
    /// d = x - x_m the separation from the point at `rel` (relative to the centre, from
    /// `relative`). Distances are computed a chunk at a time in a loop the compiler vectorises.
    #[inline]
    pub fn within(&self, rel: Vec3, limit2: impl Fn(usize) -> f64, mut found: impl FnMut(usize, Vec3, f64)) {
        let n = self.len;
        let mut r2 = [0.0f64; SCAN_CHUNK];
        let mut start = 0;
        while start < n {
            let end = (start + SCAN_CHUNK).min(n);
            let (xs, ys, zs) = (&self.x[start..end], &self.y[start..end], &self.z[start..end]);
            let out = &mut r2[..end - start];
            if self.wrap.is_none() {
                for (((o, &x), &y), &z) in out.iter_mut().zip(xs).zip(ys).zip(zs) {
                    let (dx, dy, dz) = (rel.x - x, rel.y - y, rel.z - z);
                    *o = dx * dx + dy * dy + dz * dz;
                }
            } else {
                for (k, o) in out.iter_mut().enumerate() {
                    *o = self.difference(rel, start + k).norm_squared();
                }
            }
            // the close ones' offsets, compacted without a branch on the comparison (about a
            // quarter of the candidates pass, in no predictable pattern)
            let mut hits = [0u8; SCAN_CHUNK];
            let mut n_hits = 0;
            for (k, &d2) in out.iter().enumerate() {
                hits[n_hits] = k as u8;
                n_hits += usize::from(d2 < limit2(start + k));
            }
            for &k in &hits[..n_hits] {
                let m = start + k as usize;
                found(m, self.difference(rel, m), out[k as usize]);
            }
            start = end;
        }
    }

    /// Append the candidates `test(slot)` = (index, relative position, h^2, keep) of one
    /// leaf's `count` particles that it keeps. Every one is written and the length advances
    /// only past the kept ones, so the test's outcome costs no branch.
    #[inline]
    fn keep_from_leaf(&mut self, count: usize, test: impl Fn(usize) -> (u32, Vec3, f64, bool)) {
        let mut n = self.len;
        let scatter = self.keeps_h2;
        if self.idx.len() < n + count {
            let grown = (n + count).max(2 * self.idx.len());
            self.idx.resize(grown, 0);
            for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.h2] {
                v.resize(grown, 0.0);
            }
        }
        let (idx, x, y, z) = (&mut self.idx[n..], &mut self.x[n..], &mut self.y[n..], &mut self.z[n..]);
        let h2 = &mut self.h2[n..];
        let mut kept = 0;
        for slot in 0..count {
            // every particle is written at the next free entry; a rejected one is overwritten
            let (j, rel, h2_j, keep) = test(slot);
            idx[kept] = j;
            x[kept] = rel.x;
            y[kept] = rel.y;
            z[kept] = rel.z;
            if scatter {
                h2[kept] = h2_j;
            }
            kept += usize::from(keep);
        }
        n += kept;
        self.len = n;
    }

    /// rel - x_m, wrapped to the nearest image when the group is large for its box.
    #[inline]
    fn difference(&self, rel: Vec3, m: usize) -> Vec3 {
        let d = Vec3::new(rel.x - self.x[m], rel.y - self.y[m], rel.z - self.z[m]);
        match self.wrap {
            Some(l) => separation(d, Vec3::zeros(), Some(l)),
            None => d,
        }
    }
}

impl Tree {
    /// Every particle j < `n_keep` that lies closer than `radius` to the box `b`, or closer
    /// than max(`radius`, h_j) with the tree's gas kernel radii h_j when `scatter` (which must
    /// be current: `update_h_gas`): every particle that `ball` finds for any point of the box
    /// with a radius up to `radius` (stored in `out`, which is cleared first).
    pub fn gather_box(
        &self,
        b: &GroupBox,
        radius: f64,
        scatter: bool,
        n_keep: usize,
        period: Option<Vec3>,
        out: &mut GroupCandidates,
    ) {
        out.len = 0;
        out.centre = b.centre;
        out.period = period;
        out.keeps_h2 = scatter;
        let h_reach = if scatter { self.search.first().map_or(0.0, |n| n.h_gas_max) } else { 0.0 };
        let span = 2.0 * b.half.max() + radius.max(h_reach);
        out.wrap = period.filter(|l| 4.0 * span >= l.min());
        let r2 = radius * radius;
        let mut i = 0;
        let nodes = &self.search;
        while i < nodes.len() {
            let n = &nodes[i];
            let reach = if scatter { radius.max(n.h_gas_max) } else { radius };
            if b.distance2_to_node(n, period) >= reach * reach {
                i += n.skip as usize;
                continue;
            }
            if n.leaf == 0 {
                i += 1;
                continue;
            }
            let origin = self.image_origin(n, b.centre, period);
            out.keep_from_leaf(n.count as usize, |slot| {
                let k = n.start as usize + slot;
                let j = self.order[k];
                let rel = match origin {
                    Some(o) => self.pos[k] - o,
                    None => separation(self.pos[k], b.centre, period),
                };
                let h2 = if scatter { self.h_gas[k] * self.h_gas[k] } else { 0.0 };
                let mut d2 = 0.0;
                for a in 0..3 {
                    let o = (rel[a].abs() - b.half[a]).max(0.0);
                    d2 += o * o;
                }
                (j, rel, h2, (j as usize) < n_keep && d2 < r2.max(h2))
            });
            i += 1;
        }
    }

    /// The point that every particle of node `n` is measured from to get its nearest-image
    /// position relative to `centre`, when one periodic shift serves them all (the node's box
    /// lies within half a period of `centre` on every axis); None when each particle needs
    /// its own.
    #[inline]
    fn image_origin(&self, n: &SearchNode, centre: Vec3, period: Option<Vec3>) -> Option<Vec3> {
        let Some(l) = period else { return Some(centre) };
        let c = Vec3::from(n.centre);
        let d = separation(c, centre, period);
        let fits = (0..3).all(|a| d[a].abs() + n.half[a] < 0.5 * l[a]);
        // x - origin = (x - c) + d: the node's own offset plus its centre's nearest image
        fits.then(|| c - d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::neighbours::brute_force_ball;

    /// Every member's filtered list from its group's candidates equals the brute-force ball,
    /// gather and gather-scatter, isolated and periodic; the groups cover every target once.
    #[test]
    fn group_candidates_hold_every_members_neighbours() {
        let n = 4000;
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract();
        let pos: Vec<Vec3> = crate::tree::test_points::quasi_random_cube(n)
            .into_iter()
            .map(|c| c.map(|x| 0.5 + (x - 0.5).powi(3) * 3.5))
            .collect();
        let n_gas = 3000;
        let targets: Vec<usize> = (0..n_gas).filter(|k| k % 3 != 1).collect();
        let mut c = GroupCandidates::default();
        let mut checked = 0;
        let mut seen = vec![0; targets.len()];
        // the large radii make the groups span a quarter of the box: their relative positions
        // must be wrapped again
        for scale in [1.0, 3.0] {
            let h: Vec<f64> = (0..n_gas).map(|k| scale * (0.03 + 0.04 * f(k, 0.31))).collect();
            let tree = Tree::build(&pos, &vec![1.0; n], &vec![0.0; n], &h, 16);
            let groups = Groups::new(&tree, &pos, &targets, |i| 2.0 * h[i]);
            for period in [None, Some(Vec3::repeat(1.0))] {
                for g in 0..groups.len() {
                    let members = groups.members(g);
                    let reach = groups.largest(g, |i| h[i]);
                    for scatter in [None, Some(&h[..])] {
                        tree.gather_box(groups.bounding_box(g), reach, scatter.is_some(), n_gas, period, &mut c);
                        for (&k, i) in members.iter().zip(groups.particles(g)) {
                            assert_eq!(i, targets[k as usize]);
                            let b = groups.bounding_box(g);
                            let inside = (0..3).all(|a| (pos[i][a] - b.centre[a]).abs() <= b.half[a] + 1e-12);
                            assert!(inside, "member {i} outside its group's box");
                            let mut mine = Vec::new();
                            let h2 = h[i] * h[i];
                            let limit2 = |m: usize| if scatter.is_some() { h2.max(c.h2(m)) } else { h2 };
                            c.within(c.relative(pos[i]), limit2, |m, d, r2| {
                                let exact = separation(pos[i], pos[c.index(m) as usize], period);
                                assert!((d - exact).norm() < 1e-12 && (d.norm_squared() - r2).abs() < 1e-12);
                                mine.push(c.index(m));
                            });
                            mine.sort_unstable();
                            let exact = brute_force_ball(&pos, pos[i], h[i], scatter, n_gas, period);
                            assert_eq!(mine, exact, "target {i}, scale {scale}, period {period:?}");
                            checked += mine.len();
                        }
                    }
                    if period.is_none() && scale == 1.0 {
                        members.iter().for_each(|&k| seen[k as usize] += 1);
                    }
                }
            }
        }
        let h: Vec<f64> = (0..n_gas).map(|k| 0.03 + 0.04 * f(k, 0.31)).collect();
        let tree = Tree::build(&pos, &vec![1.0; n], &vec![0.0; n], &h, 16);
        let groups = Groups::new(&tree, &pos, &targets, |i| 2.0 * h[i]);
        assert!(seen.iter().all(|&s| s == 1), "every target in exactly one group");
        // `map` hands each group its members' slots and returns them in target order
        let (back, sizes) = groups
            .map(
                || (),
                |_, g, out: &mut [usize]| {
                    for (o, &k) in out.iter_mut().zip(groups.members(g)) {
                        *o = targets[k as usize];
                    }
                    Ok::<_, ()>(out.len())
                },
            )
            .unwrap();
        assert_eq!(back, targets);
        assert_eq!(sizes.iter().sum::<usize>(), targets.len());
        assert!(groups.len() * 4 < targets.len(), "groups should have several members: {}", groups.len());
        assert!(checked > 100_000, "found {checked}");
    }
}
