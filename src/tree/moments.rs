//! Node moments: mass, centre of mass, traceless quadrupole, bounding box, largest softening
//! and gas kernel radius, recomputed bottom-up from the particles (a "refresh").

use super::{Node, SearchNode, Tree};
use crate::math::Vec3;
use rayon::prelude::*;

/// Traceless quadrupole contribution m (3 d d^T - |d|^2 I) as (xx, yy, zz, xy, xz, yz).
#[inline]
fn quad_of(m: f64, d: Vec3) -> [f64; 6] {
    let r2 = d.norm_squared();
    [
        m * (3.0 * d.x * d.x - r2),
        m * (3.0 * d.y * d.y - r2),
        m * (3.0 * d.z * d.z - r2),
        m * 3.0 * d.x * d.y,
        m * 3.0 * d.x * d.z,
        m * 3.0 * d.y * d.z,
    ]
}

#[inline]
fn add6(a: &mut [f64; 6], b: &[f64; 6]) {
    for k in 0..6 {
        a[k] += b[k];
    }
}

/// Per-node bounding boxes used while aggregating.
#[derive(Clone, Copy)]
struct Bounds {
    lo: Vec3,
    hi: Vec3,
}

/// out[k] = h_gas[order[k]] for gas, 0 for the others, reusing `out`'s allocation.
fn fill_h_gas(out: &mut Vec<f64>, order: &[u32], h_gas: &[f64]) {
    out.resize(order.len(), 0.0);
    out.par_iter_mut().zip(order.par_iter()).for_each(|(x, &i)| *x = h_gas.get(i as usize).copied().unwrap_or(0.0));
}

/// out[k] = src[order[k]], reusing `out`'s allocation.
fn gather_in_order<T: Copy + Send + Sync + Default>(out: &mut Vec<T>, order: &[u32], src: &[T]) {
    out.resize(order.len(), T::default());
    out.par_iter_mut().zip(order.par_iter()).for_each(|(x, &i)| *x = src[i as usize]);
}

impl Tree {
    /// Recompute the particle copies (from `pos`, `mass`, `h_soft` indexed by particle) and every
    /// node's moments, keeping the structure. `h_gas` holds gas kernel radii for particles
    /// `0..h_gas.len()` (empty when there are none).
    pub fn refresh(&mut self, pos: &[Vec3], mass: &[f64], h_soft: &[f64], h_gas: &[f64]) {
        let order = &self.order;
        // refill the tree-ordered copies in place (no fresh allocation, so no page faults)
        gather_in_order(&mut self.pos, order, pos);
        if self.geometry_only {
            self.mass.clear();
            self.h_soft.clear();
        } else {
            gather_in_order(&mut self.mass, order, mass);
            gather_in_order(&mut self.h_soft, order, h_soft);
        }
        let geometry_only = self.geometry_only;
        fill_h_gas(&mut self.h_gas, order, h_gas);
        // leaves in parallel
        let (tp, tm, th, tg) = (&self.pos, &self.mass, &self.h_soft, &self.h_gas);
        let mut bounds: Vec<Bounds> = self
            .nodes
            .par_iter_mut()
            .map(|node| {
                if !node.leaf {
                    return Bounds { lo: Vec3::zeros(), hi: Vec3::zeros() };
                }
                let r = node.start as usize..(node.start + node.count) as usize;
                let h_gas_max = tg[r.clone()].iter().copied().fold(0.0, f64::max);
                if geometry_only {
                    return leaf_box(node, &tp[r], h_gas_max);
                }
                leaf_moments(node, &tp[r.clone()], &tm[r.clone()], &th[r.clone()], h_gas_max)
            })
            .collect();
        // internal nodes bottom-up: children have larger indices than their parent
        for i in (0..self.nodes.len()).rev() {
            if self.nodes[i].leaf {
                continue;
            }
            bounds[i] = self.merge_children(i, &bounds);
        }
        self.search.clear();
        self.search.extend(self.nodes.iter().zip(&bounds).map(|(n, b)| {
            let (c, h) = ((b.lo + b.hi) * 0.5, (b.hi - b.lo) * 0.5);
            SearchNode {
                centre: [c.x, c.y, c.z],
                half: [h.x, h.y, h.z],
                h_gas_max: n.h_gas_max,
                start: n.start,
                count: n.count,
                skip: n.skip,
                leaf: n.leaf as u32,
            }
        }));
    }

    /// Recompute only the nodes' largest gas kernel radii from `h_gas` (indexed by particle),
    /// after the density stage changed the smoothing lengths.
    pub fn update_h_gas(&mut self, h_gas: &[f64]) {
        fill_h_gas(&mut self.h_gas, &self.order, h_gas);
        let tg = &self.h_gas;
        self.nodes.par_iter_mut().filter(|n| n.leaf).for_each(|n| {
            let r = n.start as usize..(n.start + n.count) as usize;
            n.h_gas_max = tg[r].iter().copied().fold(0.0, f64::max);
        });
        for i in (0..self.nodes.len()).rev() {
            if self.nodes[i].leaf {
                continue;
            }
            let end = i + self.nodes[i].skip as usize;
            let (mut hg, mut c) = (0.0f64, i + 1);
            while c < end {
                hg = hg.max(self.nodes[c].h_gas_max);
                c += self.nodes[c].skip as usize;
            }
            self.nodes[i].h_gas_max = hg;
        }
        for (s, n) in self.search.iter_mut().zip(&self.nodes) {
            s.h_gas_max = n.h_gas_max;
        }
    }

    fn merge_children(&mut self, i: usize, bounds: &[Bounds]) -> Bounds {
        let end = i + self.nodes[i].skip as usize;
        let (mut mass, mut mx) = (0.0, Vec3::zeros());
        let mut b = Bounds { lo: Vec3::repeat(f64::INFINITY), hi: Vec3::repeat(f64::NEG_INFINITY) };
        let (mut hs, mut hg) = (0.0f64, 0.0f64);
        let mut c = i + 1;
        while c < end {
            let ch = &self.nodes[c];
            mass += ch.mass;
            mx += ch.com * ch.mass;
            b.lo = b.lo.inf(&bounds[c].lo);
            b.hi = b.hi.sup(&bounds[c].hi);
            hs = hs.max(ch.h_soft_max);
            hg = hg.max(ch.h_gas_max);
            c += ch.skip as usize;
        }
        let com = if mass > 0.0 { mx / mass } else { (b.lo + b.hi) * 0.5 };
        let mut quad = [0.0; 6];
        if !self.geometry_only {
            let mut c = i + 1;
            while c < end {
                let ch = &self.nodes[c];
                add6(&mut quad, &ch.quad);
                add6(&mut quad, &quad_of(ch.mass, ch.com - com));
                c += ch.skip as usize;
            }
        }
        let n = &mut self.nodes[i];
        n.mass = mass;
        n.com = com;
        n.quad = quad;
        n.centre = (b.lo + b.hi) * 0.5;
        n.side = (b.hi - b.lo).max();
        n.h_soft_max = hs;
        n.h_gas_max = hg;
        b
    }
}

/// A leaf's bounding box and gas kernel radius alone (`Tree::geometry_only`).
fn leaf_box(node: &mut Node, pos: &[Vec3], h_gas: f64) -> Bounds {
    let mut b = Bounds { lo: Vec3::repeat(f64::INFINITY), hi: Vec3::repeat(f64::NEG_INFINITY) };
    for x in pos {
        b.lo = b.lo.inf(x);
        b.hi = b.hi.sup(x);
    }
    node.centre = (b.lo + b.hi) * 0.5;
    node.side = (b.hi - b.lo).max();
    node.h_gas_max = h_gas;
    b
}

fn leaf_moments(node: &mut Node, pos: &[Vec3], mass: &[f64], h_soft: &[f64], h_gas: f64) -> Bounds {
    let b = leaf_box(node, pos, h_gas);
    let (mut m, mut mx) = (0.0, Vec3::zeros());
    for (x, &mi) in pos.iter().zip(mass) {
        m += mi;
        mx += x * mi;
    }
    let com = if m > 0.0 { mx / m } else { node.centre };
    let mut quad = [0.0; 6];
    for (x, &mi) in pos.iter().zip(mass) {
        add6(&mut quad, &quad_of(mi, x - com));
    }
    node.mass = m;
    node.com = com;
    node.quad = quad;
    node.h_soft_max = h_soft.iter().cloned().fold(0.0, f64::max);
    b
}

#[cfg(test)]
mod tests {
    use crate::math::Vec3;
    use crate::tree::walk::Opening;
    use crate::tree::Tree;

    fn cloud(n: usize, shift: f64) -> Vec<Vec3> {
        (0..n)
            .map(|k| {
                let f = |s: f64| ((k as f64 + 0.5) * s).fract();
                Vec3::new(f(0.618), f(0.7549), f(0.5698)) + Vec3::new(f(0.31), f(0.47), f(0.83)) * shift
            })
            .collect()
    }

    /// After the particles move, a refreshed tree has exact moments and boxes for its (old)
    /// membership, and its forces agree with direct summation as well as a rebuilt tree's do.
    #[test]
    fn refreshed_tree_is_exact_and_accurate() {
        let n = 3000;
        let (p0, p1) = (cloud(n, 0.0), cloud(n, 0.05));
        let mass: Vec<f64> = (0..n).map(|k| 1.0 + (k % 7) as f64).collect();
        let h = vec![0.01; n];
        let mut tree = Tree::build(&p0, &mass, &h, &[], 16);
        tree.refresh(&p1, &mass, &h, &[]);
        for node in &tree.nodes {
            let r = node.start as usize..(node.start + node.count) as usize;
            let m: f64 = r.clone().map(|k| tree.mass[k]).sum();
            let com: Vec3 = r.clone().map(|k| tree.pos[k] * tree.mass[k]).sum::<Vec3>() / m;
            assert!((m - node.mass).abs() < 1e-12 * m && (com - node.com).norm() < 1e-12);
            for k in r {
                let d = (tree.pos[k] - node.centre).abs();
                assert!(d.max() <= 0.5 * node.side * (1.0 + 1e-12), "particle outside its node's box");
                assert_eq!(tree.pos[k], p1[tree.order[k] as usize]);
            }
        }
        let fresh = Tree::build(&p1, &mass, &h, &[], 16);
        // 90th percentile of the relative force error at theta = 0.4
        let err = |t: &Tree| {
            let mut e: Vec<f64> = (0..n)
                .step_by(7)
                .map(|i| {
                    let exact = crate::physics::gravity::direct_acc_pot(&p1, &mass, &h, 1.0, i).0;
                    let a = t.gravity_at(p1[i], i as u32, h[i], 0.0, Opening::Geometric { theta: 0.4 }, 1.0).acc;
                    (a - exact).norm() / exact.norm()
                })
                .collect();
            e.sort_by(f64::total_cmp);
            e[9 * e.len() / 10]
        };
        let (e_refresh, e_fresh) = (err(&tree), err(&fresh));
        println!("p90 force error: refreshed {e_refresh:.2e}, rebuilt {e_fresh:.2e}");
        assert!(e_refresh < 2e-3 && e_fresh < 2e-3, "refreshed {e_refresh:.2e}, rebuilt {e_fresh:.2e}");
        assert!(e_refresh < 2.0 * e_fresh, "a refresh may loosen the boxes but not spoil the forces");
    }
}
