//! The gravity walk: monopole plus quadrupole node interactions, softened particle-particle
//! interactions in opened leaves, and the opening criteria of GADGET-2 (Springel 2005,
//! MNRAS 364, 1105): the relative criterion of eq. 18, G M l^2 / r^4 > alpha |a_old|, the
//! geometric (Barnes & Hut 1986) criterion l / r > theta, and in both cases a node is opened
//! when the target lies inside its box widened by 20% per side (GADGET-2 sec. 3.1) or within
//! the softening support of the target or of any particle in the node, so node interactions
//! are always Newtonian.

use super::{Node, Tree};
use crate::math::Vec3;
use crate::physics::softening::{force_kernel, pot_kernel};

/// When a node is accepted as a whole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Opening {
    /// Accept when side / r < theta.
    Geometric { theta: f64 },
    /// Accept when G M side^2 / r^4 <= alpha |a_old| (needs the previous acceleration) and
    /// side / r < theta_max (a geometric limit that keeps large, nearby nodes from being
    /// accepted by particles with large |a_old|, which is what spoils momentum conservation).
    Relative { alpha: f64, theta_max: f64 },
}

/// Acceleration, potential and interaction counts at one target.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GravityAt {
    pub acc: Vec3,
    pub pot: f64,
    /// Node (multipole) interactions.
    pub nodes: u32,
    /// Particle-particle interactions.
    pub particles: u32,
}

/// Monopole + quadrupole field of `n` at separation `d` = target - centre of mass (G = 1):
/// Phi = -M/r - (d.Q.d) / (2 r^5); a = -M d / r^3 + Q.d / r^5 - 5/2 (d.Q.d) d / r^7.
#[inline]
pub fn multipole(n: &Node, d: Vec3) -> (Vec3, f64) {
    let r2 = d.norm_squared();
    let r_inv = r2.sqrt().recip();
    let r2_inv = r_inv * r_inv;
    let r3_inv = r_inv * r2_inv;
    let r5_inv = r3_inv * r2_inv;
    let q = &n.quad;
    let qd = Vec3::new(
        q[0] * d.x + q[3] * d.y + q[4] * d.z,
        q[3] * d.x + q[1] * d.y + q[5] * d.z,
        q[4] * d.x + q[5] * d.y + q[2] * d.z,
    );
    let dqd = d.dot(&qd);
    let acc = d * (-n.mass * r3_inv - 2.5 * dqd * r5_inv * r2_inv) + qd * r5_inv;
    let pot = -n.mass * r_inv - 0.5 * dqd * r5_inv;
    (acc, pot)
}

impl Tree {
    /// Gravity at position `x` of particle `self_idx` (skipped) with softening support `h_i`,
    /// previous acceleration magnitude `a_old`, gravitational constant `g`.
    pub fn gravity_at(&self, x: Vec3, self_idx: u32, h_i: f64, a_old: f64, opening: Opening, g: f64) -> GravityAt {
        let mut out = GravityAt::default();
        let self_slot = self.slot.get(self_idx as usize).map_or(usize::MAX, |&k| k as usize);
        let mut i = 0usize;
        let n_nodes = self.nodes.len();
        // relative criterion in the form M side^2 > (alpha |a_old| / G) r^4
        let (theta2, crit) = match opening {
            Opening::Geometric { theta } => (theta * theta, 0.0),
            Opening::Relative { alpha, theta_max } => (theta_max * theta_max, alpha * a_old / g),
        };
        while i < n_nodes {
            let node = &self.nodes[i];
            let d = x - node.com;
            let r2 = d.norm_squared();
            let accept = self.accept(node, x, r2, h_i, theta2, crit);
            if accept {
                let (a, p) = multipole(node, d);
                out.acc += a;
                out.pot += p;
                out.nodes += 1;
                i += node.skip as usize;
            } else if node.leaf {
                let range = node.start as usize..(node.start + node.count) as usize;
                self.add_particles(range, x, self_slot, h_i, &mut out);
                i += 1;
            } else {
                i += 1;
            }
        }
        out.acc *= g;
        out.pot *= g;
        out
    }

    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn accept(&self, node: &Node, x: Vec3, r2: f64, h_i: f64, theta2: f64, crit: f64) -> bool {
        if node.leaf && node.count <= 1 {
            return false; // a single particle is cheaper and exact as a particle
        }
        let h = h_i.max(node.h_soft_max);
        if r2 < h * h {
            return false;
        }
        let lim = 0.6 * node.side;
        let c = x - node.centre;
        if c.x.abs() < lim && c.y.abs() < lim && c.z.abs() < lim {
            return false;
        }
        let s2 = node.side * node.side;
        s2 < theta2 * r2 && (crit == 0.0 || node.mass * s2 <= crit * r2 * r2)
    }

    /// Softened particle-particle sum over tree slots `range` at `x`, skipping slot `skip`.
    #[inline]
    fn add_particles(&self, range: std::ops::Range<usize>, x: Vec3, skip: usize, h_i: f64, out: &mut GravityAt) {
        for k in range {
            if k == skip {
                continue;
            }
            let d = x - self.pos[k];
            let dist = d.norm();
            let h = h_i.max(self.h_soft[k]);
            out.acc -= d * (self.mass[k] * force_kernel(dist, h));
            out.pot += self.mass[k] * pot_kernel(dist, h);
            out.particles += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The multipole field of a node equals minus the gradient of its potential.
    #[test]
    fn multipole_acceleration_is_minus_grad_phi() {
        let n = Node { mass: 2.0, quad: [0.3, -0.1, -0.2, 0.05, -0.07, 0.11], ..Node::default() };
        let x = Vec3::new(1.3, -0.7, 2.1);
        let (a, _) = multipole(&n, x);
        let h = 1e-6;
        for k in 0..3 {
            let mut e = Vec3::zeros();
            e[k] = h;
            let g = (multipole(&n, x + e).1 - multipole(&n, x - e).1) / (2.0 * h);
            assert!((a[k] + g).abs() < 1e-8, "component {k}: {} vs {}", a[k], -g);
        }
    }

    /// Far from a cluster of particles the quadrupole expansion beats the monopole by the
    /// expected order: error ~ (size/r)^3 instead of (size/r)^2.
    #[test]
    fn quadrupole_improves_far_field() {
        let pos: Vec<Vec3> = (0..20)
            .map(|k| Vec3::new((k as f64 * 0.37).sin(), (k as f64 * 0.91).cos(), (k as f64 * 0.13).sin()) * 0.5)
            .collect();
        let mass: Vec<f64> = (0..20).map(|k| 1.0 + 0.1 * k as f64).collect();
        let h = vec![1e-3; 20];
        let tree = Tree::build(&pos, &mass, &h, &[], 32);
        let root = tree.nodes[0];
        let x = Vec3::new(6.0, 2.0, -3.0);
        let exact: Vec3 = pos.iter().zip(&mass).map(|(p, m)| -(x - p) * (m / (x - p).norm().powi(3))).sum();
        let (quad, _) = multipole(&root, x - root.com);
        let mono = -(x - root.com) * (root.mass / (x - root.com).norm().powi(3));
        let (eq, em) = ((quad - exact).norm() / exact.norm(), (mono - exact).norm() / exact.norm());
        assert!(eq < 0.05 * em, "quadrupole error {eq:.2e}, monopole {em:.2e}");
    }
}

#[cfg(test)]
mod accuracy {
    use super::*;
    use crate::physics::gravity::direct_acc_pot;

    /// A Hernquist sphere's positions (r = a sqrt(m) / (1 - sqrt(m)), Hernquist 1990 eq. 3),
    /// from a fixed low-discrepancy sequence.
    fn hernquist_positions(n: usize) -> Vec<Vec3> {
        (0..n)
            .map(|k| {
                let f = |s: f64| ((k as f64 + 0.5) * s).fract();
                let m = 0.98 * f(0.618_033_988_749_895);
                let r = m.sqrt() / (1.0 - m.sqrt());
                let cos_t = 2.0 * f(0.754_877_666_246_693) - 1.0;
                let phi = 2.0 * std::f64::consts::PI * f(0.569_840_290_998_053);
                let s = (1.0 - cos_t * cos_t).sqrt();
                Vec3::new(s * phi.cos(), s * phi.sin(), cos_t) * r
            })
            .collect()
    }

    /// Tree forces agree with direct summation, better for tighter opening.
    #[test]
    fn tree_matches_direct_and_converges() {
        let n = 4000;
        let pos = hernquist_positions(n);
        let mass = vec![1.0 / n as f64; n];
        let h = vec![2.8 * 0.01; n];
        let tree = Tree::build(&pos, &mass, &h, &[], 8);
        let exact: Vec<(Vec3, f64)> = (0..n).map(|i| direct_acc_pot(&pos, &mass, &h, 1.0, i)).collect();
        let p99 = |opening: &dyn Fn(usize) -> Opening| {
            let mut e: Vec<f64> = (0..n)
                .map(|i| {
                    let r = tree.gravity_at(pos[i], i as u32, h[i], exact[i].0.norm(), opening(i), 1.0);
                    (r.acc - exact[i].0).norm() / exact[i].0.norm()
                })
                .collect();
            e.sort_by(f64::total_cmp);
            e[(0.99 * n as f64) as usize]
        };
        let geo: Vec<f64> = [0.8, 0.5, 0.3].iter().map(|&t| p99(&|_| Opening::Geometric { theta: t })).collect();
        let rel: Vec<f64> =
            [0.01, 0.001, 0.0001].iter().map(|&a| p99(&|_| Opening::Relative { alpha: a, theta_max: 10.0 })).collect();
        println!("p99 error geometric {geo:?}, relative {rel:?}");
        assert!(geo[0] > geo[1] && geo[1] > geo[2] && geo[2] < 1e-3);
        assert!(rel[0] > rel[1] && rel[1] > rel[2] && rel[2] < 2e-4);
    }
}

/// Interaction list of one group of targets: accepted nodes (as multipoles, SoA) and ranges of
/// tree slots to sum particle by particle.
#[derive(Debug, Default, Clone)]
pub struct InteractionList {
    mass: Vec<f64>,
    com: [Vec<f64>; 3],
    quad: [Vec<f64>; 6],
    ranges: Vec<(u32, u32)>,
}

impl InteractionList {
    fn clear(&mut self) {
        self.mass.clear();
        self.com.iter_mut().for_each(Vec::clear);
        self.quad.iter_mut().for_each(Vec::clear);
        self.ranges.clear();
    }

    fn push_node(&mut self, n: &Node) {
        self.mass.push(n.mass);
        for k in 0..3 {
            self.com[k].push(n.com[k]);
        }
        for k in 0..6 {
            self.quad[k].push(n.quad[k]);
        }
    }
}

/// A group of targets walked together: the tree node holding them and their bounding box.
#[derive(Debug, Clone, Copy)]
pub struct Group {
    /// Tree node whose particles form the group.
    pub node: u32,
}

impl Tree {
    /// Groups for the grouped walk: the largest nodes with at most `max_size` particles.
    pub fn groups(&self, max_size: usize) -> Vec<Group> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.nodes.len() {
            let n = &self.nodes[i];
            if n.leaf || n.count as usize <= max_size {
                out.push(Group { node: i as u32 });
                i += n.skip as usize;
            } else {
                i += 1;
            }
        }
        out
    }

    /// Gravity at the tree slots `targets` (all inside group node `group`), with one shared
    /// interaction list: a node is accepted only if the criterion holds for every point of the
    /// group's box (distance from the node's centre of mass to the nearest point of the box, the
    /// smallest a_old of the targets, the largest softening). `a_old[k]` and `h[k]` are indexed
    /// by position in `targets`. Results in the order of `targets`.
    #[allow(clippy::too_many_arguments)]
    pub fn gravity_group(
        &self,
        group: u32,
        targets: &[u32],
        h: &[f64],
        a_old: &[f64],
        opening: Opening,
        g: f64,
        list: &mut InteractionList,
    ) -> Vec<GravityAt> {
        let gn = &self.nodes[group as usize];
        let (glo, ghi) = self.slot_bounds(gn);
        let h_max = h.iter().cloned().fold(0.0, f64::max);
        let a_min = a_old.iter().cloned().fold(f64::INFINITY, f64::min);
        let (theta2, crit) = match opening {
            Opening::Geometric { theta } => (theta * theta, 0.0),
            Opening::Relative { alpha, theta_max } if a_min > 0.0 && a_min.is_finite() => {
                (theta_max * theta_max, alpha * a_min / g)
            }
            // no a_old yet: the geometric criterion of the first force computation
            Opening::Relative { theta_max, .. } => ((theta_max * theta_max).min(0.25), 0.0),
        };
        list.clear();
        let mut i = 0usize;
        while i < self.nodes.len() {
            let node = &self.nodes[i];
            if i == group as usize {
                // the group itself: its own particles directly
                list.ranges.push((node.start, node.start + node.count));
                i += node.skip as usize;
                continue;
            }
            if self.accept_for_box(node, glo, ghi, h_max, theta2, crit) {
                list.push_node(node);
                i += node.skip as usize;
            } else if node.leaf {
                list.ranges.push((node.start, node.start + node.count));
                i += 1;
            } else {
                i += 1;
            }
        }
        targets
            .iter()
            .zip(h)
            .map(|(&slot, &hi)| {
                let mut r = self.evaluate(list, slot, hi);
                r.acc *= g;
                r.pot *= g;
                r
            })
            .collect()
    }

    fn slot_bounds(&self, n: &Node) -> (Vec3, Vec3) {
        let r = n.start as usize..(n.start + n.count) as usize;
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for x in &self.pos[r] {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        (lo, hi)
    }

    #[inline]
    fn accept_for_box(&self, node: &Node, glo: Vec3, ghi: Vec3, h_max: f64, theta2: f64, crit: f64) -> bool {
        if node.leaf && node.count <= 1 {
            return false;
        }
        // nearest point of the group box to the node's centre of mass
        let near = node.com.sup(&glo).inf(&ghi);
        let r2 = (node.com - near).norm_squared();
        let h = h_max.max(node.h_soft_max);
        if r2 < h * h {
            return false;
        }
        // the group box must not reach into the node's box widened by 20% per side
        let lim = 0.6 * node.side;
        let (nlo, nhi) = (node.centre - Vec3::repeat(lim), node.centre + Vec3::repeat(lim));
        let overlap = (0..3).all(|k| ghi[k] > nlo[k] && glo[k] < nhi[k]);
        if overlap {
            return false;
        }
        let s2 = node.side * node.side;
        s2 < theta2 * r2 && (crit == 0.0 || node.mass * s2 <= crit * r2 * r2)
    }

    /// Sum an interaction list at tree slot `slot` (G = 1). The multipole part runs four nodes
    /// at a time in SIMD lanes (`wide::f64x4`); the lanes are added in a fixed order, so the
    /// result does not depend on threads.
    fn evaluate(&self, list: &InteractionList, slot: u32, h_i: f64) -> GravityAt {
        use wide::f64x4;
        let x = self.pos[slot as usize];
        let mut out = GravityAt { nodes: list.mass.len() as u32, ..GravityAt::default() };
        let [cx, cy, cz] = &list.com;
        let [qxx, qyy, qzz, qxy, qxz, qyz] = &list.quad;
        let m = &list.mass;
        let n = m.len();
        let full = n - n % 4;
        let load = |v: &[f64], c: usize| f64x4::from([v[c], v[c + 1], v[c + 2], v[c + 3]]);
        let (px, py, pz) = (f64x4::splat(x.x), f64x4::splat(x.y), f64x4::splat(x.z));
        let (mut vx, mut vy, mut vz, mut vp) = (f64x4::ZERO, f64x4::ZERO, f64x4::ZERO, f64x4::ZERO);
        let (half, two_half) = (f64x4::splat(0.5), f64x4::splat(2.5));
        for c in (0..full).step_by(4) {
            let (dx, dy, dz) = (px - load(cx, c), py - load(cy, c), pz - load(cz, c));
            let r2 = dx * dx + dy * dy + dz * dz;
            let r_inv = f64x4::ONE / r2.sqrt();
            let r2_inv = r_inv * r_inv;
            let r3_inv = r_inv * r2_inv;
            let r5_inv = r3_inv * r2_inv;
            let (a, b, cc) = (load(qxx, c), load(qyy, c), load(qzz, c));
            let (d, e, f) = (load(qxy, c), load(qxz, c), load(qyz, c));
            let qdx = a * dx + d * dy + e * dz;
            let qdy = d * dx + b * dy + f * dz;
            let qdz = e * dx + f * dy + cc * dz;
            let dqd = dx * qdx + dy * qdy + dz * qdz;
            let mj = load(m, c);
            let radial = -(mj * r3_inv) - two_half * dqd * r5_inv * r2_inv;
            vx += dx * radial + qdx * r5_inv;
            vy += dy * radial + qdy * r5_inv;
            vz += dz * radial + qdz * r5_inv;
            vp += -(mj * r_inv) - half * dqd * r5_inv;
        }
        let sum = |v: f64x4| {
            let a = v.to_array();
            (a[0] + a[1]) + (a[2] + a[3])
        };
        let (mut ax, mut ay, mut az, mut pot) = (sum(vx), sum(vy), sum(vz), sum(vp));
        for j in full..n {
            let (dx, dy, dz) = (x.x - cx[j], x.y - cy[j], x.z - cz[j]);
            let r2 = dx * dx + dy * dy + dz * dz;
            let r_inv = 1.0 / r2.sqrt();
            let r2_inv = r_inv * r_inv;
            let r3_inv = r_inv * r2_inv;
            let r5_inv = r3_inv * r2_inv;
            let qdx = qxx[j] * dx + qxy[j] * dy + qxz[j] * dz;
            let qdy = qxy[j] * dx + qyy[j] * dy + qyz[j] * dz;
            let qdz = qxz[j] * dx + qyz[j] * dy + qzz[j] * dz;
            let dqd = dx * qdx + dy * qdy + dz * qdz;
            let radial = -m[j] * r3_inv - 2.5 * dqd * r5_inv * r2_inv;
            ax += dx * radial + qdx * r5_inv;
            ay += dy * radial + qdy * r5_inv;
            az += dz * radial + qdz * r5_inv;
            pot += -m[j] * r_inv - 0.5 * dqd * r5_inv;
        }
        out.acc = Vec3::new(ax, ay, az);
        out.pot = pot;
        for &(a, b) in &list.ranges {
            self.add_particles(a as usize..b as usize, x, slot as usize, h_i, &mut out);
        }
        out
    }
}
