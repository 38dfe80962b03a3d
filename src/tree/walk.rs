//! The gravity walk: monopole plus quadrupole node interactions, softened particle-particle
//! interactions in opened leaves, and the opening criteria of GADGET-2 (Springel 2005,
//! MNRAS 364, 1105): the relative criterion of eq. 18, G M l^2 / r^4 > alpha |a_old|, the
//! geometric (Barnes & Hut 1986) criterion l / r > theta, and in both cases a node is opened
//! when the target lies inside its box widened by 20% per side (GADGET-2 sec. 3.1) or within
//! the softening support of the target or of any particle in the node, so node interactions
//! are always Newtonian.

use super::essential::Essential;
use super::inherited::{GroupInputs, Inherited};
use super::local::LocalExpansion;
use super::{Node, Tree};
use crate::kernel::softening::{dpot_dh, force_kernel, pot_kernel};
use crate::math::Vec3;
use multiversion::multiversion;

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
    /// Node (multipole) interactions summed at the target.
    pub nodes: u32,
    /// Far nodes that reached the target through its group's local expansion
    /// (`tree::local`).
    pub far_nodes: u32,
    /// Particle-particle interactions.
    pub particles: u32,
    /// With mean softening (`Tree::mean_softening`): sum_j m_j d pot_kernel(r_ij, h_i) / d h_i
    /// over the particle-particle interactions (times G in results), the h-derivative of the
    /// target's own kernel potential that adaptive softening needs; 0 otherwise. Multipole
    /// nodes lie beyond h_i and contribute nothing.
    pub dpot_dh: f64,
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
            // the group test of a box shrunk to the point x
            if accept_for_box(node, x, x, h_i, theta2, crit, self.mean_softening) {
                let d = x - node.com;
                let (a, p) = multipole(node, d);
                out.acc += a;
                out.pot += p;
                out.nodes += 1;
                i += node.skip as usize;
            } else if node.leaf {
                let range = node.start as usize..(node.start + node.count) as usize;
                self.add_particles_scalar(range, x, self_slot, h_i, &mut out);
                i += 1;
            } else {
                i += 1;
            }
        }
        out.acc *= g;
        out.pot *= g;
        out.dpot_dh *= g;
        out
    }

    /// Softened particle-particle sum over tree slots `range` at `x`, skipping slot `skip`:
    /// the scalar, one-pair-at-a-time twin of `pp_sum` (same kernels as
    /// `kernel::softening`), used by the per-particle walk `gravity_at` (whose leaf ranges
    /// are too short for lanes to pay for copying them) and as the twin in tests.
    #[inline]
    pub(crate) fn add_particles_scalar(
        &self,
        range: std::ops::Range<usize>,
        x: Vec3,
        skip: usize,
        h_i: f64,
        out: &mut GravityAt,
    ) {
        for k in range {
            if k == skip {
                continue;
            }
            let d = x - self.pos[k];
            let dist = d.norm();
            let (g, phi, dphi) = pair_kernels(self.mean_softening, dist, h_i, self.h_soft[k]);
            out.acc -= d * (self.mass[k] * g);
            out.pot += self.mass[k] * phi;
            out.dpot_dh += self.mass[k] * dphi;
            out.particles += 1;
        }
    }
}

/// Force kernel, potential kernel and d pot_kernel(r, h_i) / d h_i of one pair at distance `r`
/// with supports `h_i` (target) and `h_j`: with `mean`, the means of the kernels at the two
/// supports (Price & Monaghan 2007); otherwise the kernels at the larger support and no
/// derivative. The one-pair-at-a-time form the lane kernels are tested against.
#[inline]
pub fn pair_kernels(mean: bool, r: f64, h_i: f64, h_j: f64) -> (f64, f64, f64) {
    if mean {
        let (g_i, phi_i) = (force_kernel(r, h_i), pot_kernel(r, h_i));
        let (g_j, phi_j) = (force_kernel(r, h_j), pot_kernel(r, h_j));
        (0.5 * (g_i + g_j), 0.5 * (phi_i + phi_j), dpot_dh(phi_i, g_i, r, h_i))
    } else {
        let h = h_i.max(h_j);
        (force_kernel(r, h), pot_kernel(r, h), 0.0)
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
mod lanes {
    use super::*;

    /// The grouped walk's lane kernels against the scalar pair-by-pair twin on a tree of a
    /// dense, strongly softened particle set (softenings of 1 to 9 times the mean spacing), each
    /// target with its own slot in the group's range.
    #[test]
    fn evaluate_matches_scalar_twin() {
        let n = 3000;
        let mut s = 12345u64;
        let mut uni = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pos: Vec<Vec3> = (0..n).map(|_| Vec3::new(uni(), uni(), 0.2 * uni())).collect();
        let mass: Vec<f64> = (0..n).map(|_| (0.5 + uni()) / n as f64).collect();
        let h: Vec<f64> = (0..n).map(|_| 0.01 + 0.08 * uni()).collect();
        let mut tree = Tree::build(&pos, &mass, &h, &[], 12);
        for mean in [false, true] {
            tree.mean_softening = mean;
            let (acc, pot, dpot, pairs) = worst_lane_differences(&tree);
            println!(
                "mean {mean}: {pairs} pairs; max relative difference acc {acc:.3e}, pot {pot:.3e}, dpot/dh {dpot:.3e}"
            );
            assert!(
                acc < 1e-13 && pot < 1e-13 && dpot < 1e-14,
                "mean {mean}: acc {acc:.3e}, pot {pot:.3e}, dpot {dpot:.3e}"
            );
        }
    }

    /// Largest relative differences (acceleration, potential; d pot / d h relative to M / h^2) between the lane and
    /// scalar sums over every group of `tree`, and the number of pairs.
    fn worst_lane_differences(tree: &Tree) -> (f64, f64, f64, u64) {
        let mut list = InteractionList::default();
        let (mut worst_acc, mut worst_pot, mut worst_dpot, mut pairs) = (0.0f64, 0.0f64, 0.0f64, 0u64);
        let mut with_dpot = 0usize;
        for gr in tree.groups(24) {
            let node = tree.nodes[gr.node as usize];
            let slots: Vec<u32> = (node.start..node.start + node.count).collect();
            let hs: Vec<f64> = slots.iter().map(|&k| tree.h_soft[k as usize]).collect();
            let ao = vec![1.0; slots.len()];
            let grouped = tree.gravity_group(
                gr.node,
                &slots,
                &hs,
                &ao,
                Opening::Relative { alpha: 0.001, theta_max: 0.7 },
                1.0,
                &mut list,
            );
            for ((&k, &hi), r) in slots.iter().zip(&hs).zip(&grouped) {
                let fast = tree.evaluate(&list, k, hi);
                let slow = tree.evaluate_scalar(&list, k, hi);
                assert_eq!(fast, *r);
                assert_eq!((fast.nodes, fast.particles), (slow.nodes, slow.particles));
                pairs += fast.particles as u64;
                worst_acc = worst_acc.max((fast.acc - slow.acc).norm() / slow.acc.norm());
                worst_pot = worst_pot.max((fast.pot - slow.pot).abs() / slow.pot.abs());
                // each pair's -(phi + r^2 g) / h cancels towards u = 1, so the difference is
                // measured against the natural scale M / h_i^2 (M the total mass)
                worst_dpot = worst_dpot.max((fast.dpot_dh - slow.dpot_dh).abs() * hi * hi / tree.nodes[0].mass);
                with_dpot += usize::from(slow.dpot_dh.abs() > 1e-8);
            }
        }
        assert_eq!(with_dpot > tree.len() / 2, tree.mean_softening, "{with_dpot} targets with d pot / d h");
        (worst_acc, worst_pot, worst_dpot, pairs)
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

    /// Every particle's grouped-walk result (groups of at most `max_size` from `tree.groups`),
    /// as (particle index, result), with `a_old(i)` the previous |a| of particle i.
    fn walk_groups(
        tree: &Tree,
        max_size: usize,
        opening: Opening,
        a_old: impl Fn(usize) -> f64,
    ) -> Vec<(usize, GravityAt)> {
        let mut list = InteractionList::default();
        let mut out = Vec::with_capacity(tree.len());
        for gr in tree.groups(max_size) {
            let node = tree.nodes[gr.node as usize];
            let slots: Vec<u32> = (node.start..node.start + node.count).collect();
            let hs: Vec<f64> = slots.iter().map(|&k| tree.h_soft[k as usize]).collect();
            let ao: Vec<f64> = slots.iter().map(|&k| a_old(tree.order[k as usize] as usize)).collect();
            let got = tree.gravity_group(gr.node, &slots, &hs, &ao, opening, 1.0, &mut list);
            out.extend(slots.iter().map(|&k| tree.order[k as usize] as usize).zip(got));
        }
        out
    }

    /// The descent to the groups holding a few slots finds what filtering every group finds.
    #[test]
    fn groups_holding_matches_a_scan_of_every_group() {
        let n = 5000;
        let pos = hernquist_positions(n);
        let tree = Tree::build(&pos, &vec![1.0; n], &vec![0.01; n], &[], 8);
        for stride in [1usize, 7, 97, 1301, 4999] {
            let slots: Vec<u32> = (0..n as u32).step_by(stride).collect();
            let scan: Vec<(u32, Vec<u32>)> = tree
                .groups(32)
                .iter()
                .map(|g| {
                    let nd = &tree.nodes[g.node as usize];
                    (g.node, slots.iter().copied().filter(|&k| k >= nd.start && k < nd.start + nd.count).collect())
                })
                .filter(|(_, v): &(u32, Vec<u32>)| !v.is_empty())
                .collect();
            let found: Vec<(u32, Vec<u32>)> =
                tree.groups_holding(32, &slots).into_iter().map(|(g, v)| (g, v.to_vec())).collect();
            assert_eq!(found, scan, "stride {stride}");
        }
    }

    /// With mean softening and supports spread over two decades, the grouped walk's
    /// accelerations, potentials and d pot / d h agree with direct summation under the same
    /// softening.
    #[test]
    fn mean_softening_tree_matches_direct() {
        let n = 4000;
        let pos = hernquist_positions(n);
        let mass = vec![1.0 / n as f64; n];
        // supports from 0.01 to 1 scale radius, growing outwards like kernel supports
        let h: Vec<f64> = pos
            .iter()
            .enumerate()
            .map(|(k, x)| (0.01 + 0.3 * x.norm()).min(1.0) * (1.0 + 0.1 * (k % 3) as f64))
            .collect();
        let mut tree = Tree::build(&pos, &mass, &h, &[], 8);
        tree.mean_softening = true;
        let opening = Opening::Relative { alpha: 0.001, theta_max: 0.7 };
        let (mut acc_err, mut dpot_err, mut pot_err) = (Vec::new(), 0.0f64, 0.0f64);
        for (i, r) in walk_groups(&tree, 32, opening, |i| direct_acc_pot(&pos, &mass, &h, 1.0, i).0.norm()) {
            let exact = crate::physics::gravity::direct_gravity(&pos, &mass, &h, 1.0, i, true);
            acc_err.push((r.acc - exact.acc).norm() / exact.acc.norm());
            pot_err = pot_err.max((r.pot - exact.pot).abs() / exact.pot.abs());
            dpot_err = dpot_err.max((r.dpot_dh - exact.dpot_dh).abs() * h[i] * h[i]);
        }
        acc_err.sort_by(f64::total_cmp);
        let p99 = acc_err[(0.99 * n as f64) as usize];
        println!("mean softening, tree against direct: p99 acc {p99:.2e}, max pot {pot_err:.2e}, max dpot/dh (x h^2) {dpot_err:.2e}");
        assert!(p99 < 2e-3 && pot_err < 1e-3, "p99 {p99:.3e}, pot {pot_err:.3e}");
        assert!(dpot_err < 1e-13, "d pot / d h comes from exact particle pairs only: {dpot_err:.3e}");
    }

    /// A Hernquist sphere of `n` equal masses softened at 0.01 and its tree (leaves of 16):
    /// positions, masses, softening supports, tree.
    fn hernquist_tree(n: usize) -> (Vec<Vec3>, Vec<f64>, Vec<f64>, Tree) {
        let pos = hernquist_positions(n);
        let mass = vec![1.0 / n as f64; n];
        let h = vec![2.8 * 0.01; n];
        let tree = Tree::build(&pos, &mass, &h, &[], 16);
        (pos, mass, h, tree)
    }

    /// The grouped walk with far nodes through local expansions (`tree::local`) against the
    /// same walk summing every accepted node at every target (its exact twin) and against
    /// direct summation, on a Hernquist sphere, for both opening criteria: the expansions
    /// take over a sixth or more of the node interactions, move no force by more than
    /// 5 (r_g / R)^3 ~ 3e-3 of its size at 12 group radii, and leave the p99 error against
    /// direct summation within 10% of the twin's.
    #[test]
    fn far_field_expansions_keep_the_walk_accuracy() {
        let n = 20_000;
        let (pos, mass, h, mut tree) = hernquist_tree(n);
        let exact: Vec<Vec3> = (0..n).step_by(17).map(|i| direct_acc_pot(&pos, &mass, &h, 1.0, i).0).collect();
        let a_old: Vec<f64> = (0..n).map(|i| direct_acc_pot(&pos, &mass, &h, 1.0, i).0.norm()).collect();
        let walk = |tree: &Tree, opening: Opening| -> (Vec<Vec3>, u64, u64) {
            let mut acc = vec![Vec3::zeros(); n];
            let (mut near, mut far) = (0u64, 0u64);
            for (i, r) in walk_groups(tree, 64, opening, |i| a_old[i]) {
                acc[i] = r.acc;
                near += r.nodes as u64;
                far += r.far_nodes as u64;
            }
            (acc, near, far)
        };
        let p99 = |acc: &[Vec3]| {
            let mut e: Vec<f64> = (0..n).step_by(17).zip(&exact).map(|(i, x)| (acc[i] - x).norm() / x.norm()).collect();
            e.sort_by(f64::total_cmp);
            e[(0.99 * e.len() as f64) as usize]
        };
        for opening in [Opening::Geometric { theta: 0.5 }, Opening::Relative { alpha: 0.005, theta_max: 1.0 }] {
            tree.far_field = None;
            let (twin, nodes_twin, _) = walk(&tree, opening);
            tree.far_field = super::super::local::FarField::of_radii(12.0);
            let (fast, near, far) = walk(&tree, opening);
            assert_eq!(near + far, nodes_twin, "{opening:?}: the same nodes are accepted");
            let (far, nodes_twin) = (far as f64 / n as f64, nodes_twin as f64 / n as f64);
            assert!(far > 0.15 * nodes_twin, "{opening:?}: {far:.1} of {nodes_twin:.1} nodes by expansion");
            let moved = (0..n).map(|i| (fast[i] - twin[i]).norm() / twin[i].norm()).fold(0.0, f64::max);
            let (e_fast, e_twin) = (p99(&fast), p99(&twin));
            println!("{opening:?}: {far:.1} of {nodes_twin:.1} nodes by expansion, largest change {moved:.2e}, p99 against direct {e_fast:.3e} (without: {e_twin:.3e})");
            assert!(moved < 3e-3, "{opening:?}: largest relative change {moved:.3e}");
            assert!(e_fast < 1.1 * e_twin, "{opening:?}: p99 {e_fast:.3e} against {e_twin:.3e}");
        }
    }

    /// A group with fewer active targets than `local::MIN_TARGETS` sums every node directly,
    /// bit for bit as without expansions; from that count on the same group's far nodes go
    /// through the expansion.
    #[test]
    fn far_field_waits_for_enough_targets() {
        let (_, _, _, mut tree) = hernquist_tree(20_000);
        let opening = Opening::Geometric { theta: 0.5 };
        let mut list = InteractionList::default();
        let few = super::super::local::MIN_TARGETS;
        let groups = tree.groups(64);
        let gr = groups[groups.len() / 2];
        let node = tree.nodes[gr.node as usize];
        let all: Vec<u32> = (node.start..node.start + node.count).collect();
        assert!(all.len() > few, "group of {} members", all.len());
        let mut run = |tree: &Tree, k: usize| {
            let hs: Vec<f64> = all[..k].iter().map(|&s| tree.h_soft[s as usize]).collect();
            tree.gravity_group(gr.node, &all[..k], &hs, &vec![0.0; k], opening, 1.0, &mut list)
        };
        tree.far_field = None;
        let twin = run(&tree, few - 1);
        tree.far_field = super::super::local::FarField::of_radii(12.0);
        let fast = run(&tree, few - 1);
        for (a, b) in fast.iter().zip(&twin) {
            assert_eq!((a.acc, a.pot, a.far_nodes), (b.acc, b.pot, 0));
        }
        let enough = run(&tree, few);
        assert!(enough[0].far_nodes > 0, "{} targets: no node by expansion", few);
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
    /// Accepted nodes summed at every target.
    nodes: NodeLanes,
    /// Accepted nodes that go to the group's local expansion (`tree::local`).
    far: NodeLanes,
    /// Leaf ranges of tree slots, in walk order; their particles are `pp`, concatenated.
    ranges: Vec<(u32, u32)>,
    /// Particles of the leaf ranges, then those of imported essential trees (which have no
    /// slot in this tree, so `ranges` covers only the first part).
    pp: ParticleLanes,
    /// Terminal nodes of imported essential trees that this group's criterion would have
    /// opened (summed as multipoles anyway); 0 when the exporting rank's domain criterion is
    /// conservative, as it is built to be.
    pub forced_terminals: u64,
}

impl InteractionList {
    fn clear(&mut self) {
        self.nodes.clear();
        self.far.clear();
        self.ranges.clear();
        self.pp.clear();
    }

    /// Append particles of an imported essential tree (after every local range).
    pub(crate) fn push_foreign(&mut self, pos: &[Vec3], mass: &[f64], h_soft: &[f64]) {
        self.pp.extend(pos, mass, h_soft);
    }

    fn push_range(&mut self, tree: &Tree, n: &Node) {
        self.ranges.push((n.start, n.start + n.count));
        self.pp.push_range(tree, n.start as usize, (n.start + n.count) as usize);
    }

    /// Index in `pp` of tree slot `slot`, or `usize::MAX` if no range holds it.
    fn pp_index(&self, slot: u32) -> usize {
        let mut offset = 0usize;
        for &(a, b) in &self.ranges {
            if (a..b).contains(&slot) {
                return offset + (slot - a) as usize;
            }
            offset += (b - a) as usize;
        }
        usize::MAX
    }

    fn push_node(&mut self, n: &Node) {
        self.nodes.push(n);
    }
}

/// The multipoles of a list of nodes in lanes (struct of arrays): masses, centres of mass and
/// traceless quadrupoles (xx, yy, zz, xy, xz, yz).
#[derive(Debug, Clone, Default)]
pub struct NodeLanes {
    pub mass: Vec<f64>,
    pub com: [Vec<f64>; 3],
    pub quad: [Vec<f64>; 6],
}

impl NodeLanes {
    pub(crate) fn clear(&mut self) {
        self.mass.clear();
        self.com.iter_mut().for_each(Vec::clear);
        self.quad.iter_mut().for_each(Vec::clear);
    }

    pub fn push(&mut self, n: &Node) {
        self.mass.push(n.mass);
        for k in 0..3 {
            self.com[k].push(n.com[k]);
        }
        for k in 0..6 {
            self.quad[k].push(n.quad[k]);
        }
    }

    pub fn len(&self) -> usize {
        self.mass.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// The three coordinate arrays and the six quadrupole arrays, as the lane kernels take them.
    pub fn columns(&self) -> ([&[f64]; 3], [&[f64]; 6]) {
        let [cx, cy, cz] = &self.com;
        let [a, b, c, d, e, f] = &self.quad;
        ([cx, cy, cz], [a, b, c, d, e, f])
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

    /// The groups of `groups(max_size)` that hold any of the tree slots `slots` (increasing),
    /// each with its share of them, in depth-first order. Only the paths to those slots are
    /// visited, so the cost follows the number of slots rather than the size of the tree.
    pub fn groups_holding<'a>(&self, max_size: usize, slots: &'a [u32]) -> Vec<(u32, &'a [u32])> {
        let mut out = Vec::new();
        self.descend_to(
            slots,
            |n| n.leaf || n.count as usize <= max_size,
            |i, share| {
                if let Some(share) = share {
                    out.push((i as u32, share));
                }
            },
        );
        out
    }

    /// Visit, depth first, every node on the paths from the root to the tree slots `slots`
    /// (increasing), descending no further than the nodes where `stop` holds (leaves always
    /// stop): `visit(i, None)` for a node passed through, `visit(i, Some(share))` for a stop
    /// node with its share of the slots. Subtrees without slots are skipped, so the cost
    /// follows the number of slots rather than the size of the tree.
    pub fn descend_to<'a>(
        &self,
        slots: &'a [u32],
        stop: impl Fn(&super::Node) -> bool,
        mut visit: impl FnMut(usize, Option<&'a [u32]>),
    ) {
        let mut rest = slots;
        let mut i = 0;
        while i < self.nodes.len() && !rest.is_empty() {
            let n = &self.nodes[i];
            let end = n.start + n.count;
            if rest[0] >= end {
                i += n.skip as usize; // nothing in this subtree
                continue;
            }
            if n.leaf || stop(n) {
                let take = rest.partition_point(|&k| k < end);
                visit(i, Some(&rest[..take]));
                rest = &rest[take..];
                i += n.skip as usize;
            } else {
                visit(i, None);
                i += 1;
            }
        }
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
        let inputs = GroupInputs { h: h.to_vec(), a_old: a_old.to_vec(), opening };
        self.gravity_group_with(&[], &Inherited::root(), group, targets, &inputs, g, list)
    }

    /// `gravity_group` for the group's `inputs`, with the particles of other ranks too, through
    /// the essential trees they exported for this rank's targets (`tree::essential`; each is
    /// walked after this tree, with the same criterion, into the same interaction list), and
    /// continuing a walk shared down the tree (`tree::inherited`): the nodes `inherited`
    /// accepted for an ancestor are filed for this group without a test, its deferred nodes'
    /// subtrees are walked, and its local expansion, moved to the group's centre, joins the
    /// group's own. From `Inherited::root()` this is the group's walk of the whole tree.
    #[allow(clippy::too_many_arguments)]
    pub fn gravity_group_with(
        &self,
        imports: &[Essential],
        inherited: &Inherited,
        group: u32,
        targets: &[u32],
        inputs: &GroupInputs,
        g: f64,
        list: &mut InteractionList,
    ) -> Vec<GravityAt> {
        let gn = &self.nodes[group as usize];
        let (glo, ghi) = self.slot_bounds(gn);
        let (h_max, theta2, crit) = inputs.criterion(g);
        list.clear();
        let (centre, r_group) = ((glo + ghi) * 0.5, 0.5 * (ghi - glo).norm());
        let walk = GroupWalk {
            glo,
            ghi,
            h_max,
            theta2,
            crit,
            mean_softening: self.mean_softening,
            centre,
            r_group,
            far_field: self.far_field.and_then(|f| f.for_targets(targets.len())),
        };
        for &s in &inherited.accepted {
            walk.file(&self.nodes[s as usize], list);
        }
        for &s in &inherited.deferred {
            self.walk_subtree(s as usize, group as usize, &walk, list);
        }
        for e in imports {
            e.collect(&walk, list);
        }
        let mut far = LocalExpansion::of_nodes(centre, &list.far);
        if inherited.far.nodes > 0 {
            far.absorb(&inherited.far.shifted_to(centre));
        }
        targets
            .iter()
            .zip(&inputs.h)
            .map(|(&slot, &hi)| {
                let mut r = self.evaluate(list, slot, hi);
                let (a_far, p_far) = far.at(self.pos[slot as usize]);
                r.acc += a_far;
                r.pot += p_far;
                r.far_nodes = far.nodes;
                r.acc *= g;
                r.pot *= g;
                r.dpot_dh *= g;
                r
            })
            .collect()
    }

    /// The group walk over the subtree of node `top`: accepted nodes filed, opened leaves'
    /// particles listed, the group's own node's particles listed directly.
    fn walk_subtree(&self, top: usize, group: usize, walk: &GroupWalk, list: &mut InteractionList) {
        let end = top + self.nodes[top].skip as usize;
        let mut i = top;
        while i < end {
            let node = &self.nodes[i];
            if i == group {
                // the group itself: its own particles directly
                list.push_range(self, node);
                i += node.skip as usize;
                continue;
            }
            if walk.accepts(node) {
                walk.file(node, list);
                i += node.skip as usize;
            } else if node.leaf {
                list.push_range(self, node);
                i += 1;
            } else {
                i += 1;
            }
        }
    }

    pub(crate) fn slot_bounds(&self, n: &Node) -> (Vec3, Vec3) {
        let r = n.start as usize..(n.start + n.count) as usize;
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for x in &self.pos[r] {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        (lo, hi)
    }

    /// Sum an interaction list at tree slot `slot` (G = 1): the multipoles four nodes at a time
    /// (`multipole_sum`), then the leaves' particles in lanes (`pp_sum`), each a kernel
    /// dispatched at run time to the best instruction set of the CPU. Lanes are added in a
    /// fixed order and no instruction set changes the arithmetic, so the result depends
    /// neither on threads nor on the machine.
    fn evaluate(&self, list: &InteractionList, slot: u32, h_i: f64) -> GravityAt {
        let x = self.pos[slot as usize];
        let (c, q) = list.nodes.columns();
        let [ax, ay, az, pot] = multipole_sum([x.x, x.y, x.z], &list.nodes.mass, c, q);
        let skip = list.pp_index(slot);
        let (pacc, ppot, dpot_dh) = if self.mean_softening {
            pp_sum_mean(x, h_i, &list.pp, skip)
        } else {
            let (a, p) = pp_sum(x, h_i, &list.pp, skip);
            (a, p, 0.0)
        };
        GravityAt {
            acc: Vec3::new(ax, ay, az) + pacc,
            pot: pot + ppot,
            nodes: list.nodes.len() as u32,
            particles: (list.pp.len() - usize::from(skip != usize::MAX)) as u32,
            far_nodes: 0,
            dpot_dh,
        }
    }

    /// `evaluate` with the particle-particle part summed by the scalar twin
    /// (`add_particles_scalar`), one pair at a time in slot order.
    #[cfg(test)]
    fn evaluate_scalar(&self, list: &InteractionList, slot: u32, h_i: f64) -> GravityAt {
        let x = self.pos[slot as usize];
        let (c, q) = list.nodes.columns();
        let [ax, ay, az, pot] = multipole_sum([x.x, x.y, x.z], &list.nodes.mass, c, q);
        let mut out =
            GravityAt { acc: Vec3::new(ax, ay, az), pot, nodes: list.nodes.len() as u32, ..GravityAt::default() };
        for &(a, b) in &list.ranges {
            self.add_particles_scalar(a as usize..b as usize, x, slot as usize, h_i, &mut out);
        }
        out
    }
}

/// Squared smallest distance between the cube of `node` and the box [lo, hi].
#[inline]
pub(crate) fn box_gap2(node: &Node, lo: Vec3, hi: Vec3) -> f64 {
    let half = 0.5 * node.side;
    let below = (lo - node.centre).add_scalar(-half).sup(&Vec3::zeros());
    let above = (node.centre - hi).add_scalar(-half).sup(&Vec3::zeros());
    (below + above).norm_squared()
}

/// (theta^2, alpha |a_old|_min / G) of a group walk whose smallest previous acceleration is
/// `a_min`: the relative criterion once every target has one, else (the first force
/// computation) the geometric one with theta at most 0.5.
pub(crate) fn group_criterion(opening: Opening, a_min: f64, g: f64) -> (f64, f64) {
    match opening {
        Opening::Geometric { theta } => (theta * theta, 0.0),
        Opening::Relative { alpha, theta_max } if a_min > 0.0 && a_min.is_finite() => {
            (theta_max * theta_max, alpha * a_min / g)
        }
        Opening::Relative { theta_max, .. } => ((theta_max * theta_max).min(0.25), 0.0),
    }
}

/// Accept `node` for every point of the box [glo, ghi] (targets of softening support up to
/// `h_max`; `theta2` and `crit` as from `group_criterion`).
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn accept_for_box(
    node: &Node,
    glo: Vec3,
    ghi: Vec3,
    h_max: f64,
    theta2: f64,
    crit: f64,
    mean_softening: bool,
) -> bool {
    if node.leaf && node.count <= 1 {
        return false;
    }
    // nearest point of the group box to the node's centre of mass
    let near = node.com.sup(&glo).inf(&ghi);
    let r2 = (node.com - near).norm_squared();
    let h = h_max.max(node.h_soft_max);
    if r2 < h * h || (mean_softening && box_gap2(node, glo, ghi) < h * h) {
        // with mean softening no pair inside a support may be left to a multipole, as its
        // d pot / d h would be lost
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

/// One group's walk: its box, criterion and far-field choice, shared by the walk of this
/// rank's tree and of the essential trees imported from other ranks.
pub struct GroupWalk {
    pub glo: Vec3,
    pub ghi: Vec3,
    pub h_max: f64,
    pub theta2: f64,
    pub crit: f64,
    pub mean_softening: bool,
    centre: Vec3,
    r_group: f64,
    far_field: Option<super::local::FarField>,
}

impl GroupWalk {
    /// The criterion of `accept_for_box` for this group.
    #[inline]
    pub fn accepts(&self, node: &Node) -> bool {
        accept_for_box(node, self.glo, self.ghi, self.h_max, self.theta2, self.crit, self.mean_softening)
    }

    /// File an accepted node: to the group's local expansion when far enough, else to the
    /// multipoles summed at every target.
    #[inline]
    pub fn file(&self, node: &Node, list: &mut InteractionList) {
        let r = (node.com - self.centre).norm();
        if self.far_field.is_some_and(|f| f.takes(r, node.side, self.r_group)) {
            list.far.push(node);
        } else {
            list.push_node(node);
        }
    }
}

/// Particles to be summed pair by pair, as structure of arrays (positions, masses, softening
/// supports), copied from the tree's leaf ranges once per interaction list.
#[derive(Debug, Default, Clone)]
pub struct ParticleLanes {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub mass: Vec<f64>,
    pub h_soft: Vec<f64>,
}

impl ParticleLanes {
    pub fn clear(&mut self) {
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.mass, &mut self.h_soft] {
            v.clear();
        }
    }

    pub fn len(&self) -> usize {
        self.mass.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// Append one particle.
    pub fn push(&mut self, pos: Vec3, mass: f64, h_soft: f64) {
        self.x.push(pos.x);
        self.y.push(pos.y);
        self.z.push(pos.z);
        self.mass.push(mass);
        self.h_soft.push(h_soft);
    }

    /// Append the particles of tree slots `a..b`.
    fn push_range(&mut self, tree: &Tree, a: usize, b: usize) {
        self.extend(&tree.pos[a..b], &tree.mass[a..b], &tree.h_soft[a..b]);
    }

    /// Append particles given by position, mass and softening support.
    fn extend(&mut self, pos: &[Vec3], mass: &[f64], h_soft: &[f64]) {
        for p in pos {
            self.x.push(p.x);
            self.y.push(p.y);
            self.z.push(p.z);
        }
        self.mass.extend_from_slice(mass);
        self.h_soft.extend_from_slice(h_soft);
    }
}

/// Lanes of the particle-particle kernel: two AVX2 registers, four SSE2 registers. Fixed, so the summation order is the same on every machine.
const PP_LANES: usize = 8;

/// Softened acceleration and potential at `x` (softening support `h_i`) of the particles `p`
/// except index `skip` (`usize::MAX`: none), G = 1: sum of -m_j (x - x_j) g(r, h) and
/// m_j phi(r, h) with h = max(h_i, h_soft_j) and the spline kernels of `kernel::softening`.
/// Branch-free over `PP_LANES` lanes (Newtonian and both spline pieces computed, selected by
/// masks; the skipped index and the padding of the last chunk masked out), dispatched at run
/// time to AVX2 (+FMA) where the CPU has it, else the baseline x86-64 (SSE2) build. Agrees with `pp_sum_scalar` to rounding
/// (the kernels are evaluated with 1/r and 1/h instead of one division per term, and the
/// sum runs in lanes).
pub fn pp_sum(x: Vec3, h_i: f64, p: &ParticleLanes, skip: usize) -> (Vec3, f64) {
    let [ax, ay, az, pot] = pp_sum_lanes([x.x, x.y, x.z], h_i, [&p.x, &p.y, &p.z], &p.mass, &p.h_soft, skip);
    (Vec3::new(ax, ay, az), pot)
}

/// `pp_sum` with every pair softened by the mean of the kernels at the two supports (Price &
/// Monaghan 2007), also returning sum_j m_j d pot_kernel(r, h_i) / d h_i; the same lanes and
/// dispatch. Agrees with `pp_sum_mean_scalar` to rounding.
pub fn pp_sum_mean(x: Vec3, h_i: f64, p: &ParticleLanes, skip: usize) -> (Vec3, f64, f64) {
    let [ax, ay, az, pot, dpot] = pp_sum_mean_lanes([x.x, x.y, x.z], h_i, [&p.x, &p.y, &p.z], &p.mass, &p.h_soft, skip);
    (Vec3::new(ax, ay, az), pot, dpot)
}

/// The scalar twin of `pp_sum_mean`: one pair at a time with `pair_kernels`.
pub fn pp_sum_mean_scalar(x: Vec3, h_i: f64, p: &ParticleLanes, skip: usize) -> (Vec3, f64, f64) {
    let (mut acc, mut pot, mut dpot) = (Vec3::zeros(), 0.0, 0.0);
    for k in (0..p.len()).filter(|&k| k != skip) {
        let d = x - Vec3::new(p.x[k], p.y[k], p.z[k]);
        let (g, phi, dphi) = pair_kernels(true, d.norm(), h_i, p.h_soft[k]);
        acc -= d * (p.mass[k] * g);
        pot += p.mass[k] * phi;
        dpot += p.mass[k] * dphi;
    }
    (acc, pot, dpot)
}

/// The scalar twin of `pp_sum`: one pair at a time with `force_kernel` and `pot_kernel`.
pub fn pp_sum_scalar(x: Vec3, h_i: f64, p: &ParticleLanes, skip: usize) -> (Vec3, f64) {
    let (mut acc, mut pot) = (Vec3::zeros(), 0.0);
    for k in 0..p.len() {
        if k == skip {
            continue;
        }
        let d = x - Vec3::new(p.x[k], p.y[k], p.z[k]);
        let dist = d.norm();
        let h = h_i.max(p.h_soft[k]);
        acc -= d * (p.mass[k] * force_kernel(dist, h));
        pot += p.mass[k] * pot_kernel(dist, h);
    }
    (acc, pot)
}

/// Fixed-order sum of lanes: pairs, then pairs of pairs.
#[inline(always)]
pub(crate) fn lane_sum<const L: usize>(v: &[f64; L]) -> f64 {
    let mut w = *v;
    let mut n = L;
    while n > 1 {
        n /= 2;
        for l in 0..n {
            w[l] = w[2 * l] + w[2 * l + 1];
        }
    }
    w[0]
}

/// The body of the lane sums: `$chunk(p, m, hs, base)` over the particle list in chunks of
/// `PP_LANES`, the last one padded (padding lanes are masked by their index >= n; their values
/// are only required to be finite). A macro rather than a function taking a closure, so that
/// the chunk kernel is compiled inside each instruction-set version of the caller.
macro_rules! for_each_chunk {
    ($x:expr, $pos:expr, $mass:expr, $h_soft:expr, |$p:ident, $m:ident, $hs:ident, $c:ident| $body:expr) => {{
        const L: usize = PP_LANES;
        let n = $mass.len();
        let [px, py, pz] = $pos;
        let (px, py, pz, h_soft) = (&px[..n], &py[..n], &pz[..n], &$h_soft[..n]);
        let full = n - n % L;
        let lane = |v: &[f64], c: usize| -> [f64; L] { v[c..c + L].try_into().unwrap() };
        for $c in (0..full).step_by(L) {
            let ($p, $m, $hs) = ([lane(px, $c), lane(py, $c), lane(pz, $c)], lane($mass, $c), lane(h_soft, $c));
            $body;
        }
        if full < n {
            let pad = |v: &[f64], fill: f64| -> [f64; L] {
                let mut a = [fill; L];
                a[..n - full].copy_from_slice(&v[full..]);
                a
            };
            let $c = full;
            let ($p, $m, $hs) =
                ([pad(px, $x[0] + 1.0), pad(py, $x[1]), pad(pz, $x[2])], pad($mass, 0.0), pad(h_soft, 1.0));
            $body;
        }
    }};
}

#[multiversion(targets("x86_64+avx2+fma"))]
fn pp_sum_lanes(x: [f64; 3], h_i: f64, pos: [&[f64]; 3], mass: &[f64], h_soft: &[f64], skip: usize) -> [f64; 4] {
    let n = mass.len();
    let mut acc = [[0.0f64; PP_LANES]; 5];
    for_each_chunk!(x, pos, mass, h_soft, |p, m, hs, c| pp_chunk::<PP_LANES, false>(
        x, h_i, p, m, hs, c, skip, n, &mut acc
    ));
    let [ax, ay, az, pot, _] = acc.map(|a| lane_sum(&a));
    [ax, ay, az, pot]
}

#[multiversion(targets("x86_64+avx2+fma"))]
fn pp_sum_mean_lanes(x: [f64; 3], h_i: f64, pos: [&[f64]; 3], mass: &[f64], h_soft: &[f64], skip: usize) -> [f64; 5] {
    let n = mass.len();
    let mut acc = [[0.0f64; PP_LANES]; 5];
    for_each_chunk!(x, pos, mass, h_soft, |p, m, hs, c| pp_chunk::<PP_LANES, true>(
        x, h_i, p, m, hs, c, skip, n, &mut acc
    ));
    acc.map(|a| lane_sum(&a))
}

/// Force and potential kernels (g, phi) of one lane at distance `r` (`r_inv` = 1/r) and
/// support `h`: the Newtonian and both spline pieces of Springel (2005) eq. 4 and its force
/// (see `kernel::softening`), selected by the masks r >= h and u < 1/2.
#[inline(always)]
fn spline_lane(r: f64, r_inv: f64, h: f64) -> (f64, f64) {
    const C15: f64 = 1.0 / 15.0;
    let h_inv = 1.0 / h;
    let u = r * h_inv;
    let u2 = u * u;
    let u_inv = h * r_inv;
    let u3_inv = u_inv * u_inv * u_inv;
    let h3_inv = h_inv * h_inv * h_inv;
    // force: 32/3 - 192/5 u^2 + 32 u^3; 64/3 - 48 u + 192/5 u^2 - 32/3 u^3 - 1/(15 u^3); 1/r^3
    let g_near = h3_inv * (32.0 / 3.0 + u2 * (-192.0 / 5.0 + 32.0 * u));
    let g_far = h3_inv * (64.0 / 3.0 + u * (-48.0 + u * (192.0 / 5.0 - u * (32.0 / 3.0))) - C15 * u3_inv);
    let g_newton = r_inv * r_inv * r_inv;
    // potential: 16/3 u^2 - 48/5 u^4 + 32/5 u^5 - 14/5; 1/(15u) + 32/3 u^2 - 16 u^3 + 48/5 u^4
    // - 32/15 u^5 - 16/5 (times 1/h); -1/r
    let w_near = u2 * (16.0 / 3.0 + u2 * (-48.0 / 5.0 + u * (32.0 / 5.0))) - 14.0 / 5.0;
    let w_far = C15 * u_inv + u2 * (32.0 / 3.0 + u * (-16.0 + u * (48.0 / 5.0 - u * (32.0 / 15.0)))) - 16.0 / 5.0;
    let newton = r >= h;
    let near = u < 0.5;
    let g = if newton {
        g_newton
    } else if near {
        g_near
    } else {
        g_far
    };
    let phi = if newton { -r_inv } else { h_inv * if near { w_near } else { w_far } };
    (g, phi)
}

/// One chunk of the particle-particle lane sums, written over plain arrays for the
/// vectoriser. Without `MEAN` every lane is softened with the larger of the two supports; with
/// it, with the mean of the kernels at the two supports (Price & Monaghan 2007), and
/// m_j d pot_kernel(r, h_i) / d h_i (`kernel::softening::dpot_dh`) goes to `acc[4]`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pp_chunk<const L: usize, const MEAN: bool>(
    x: [f64; 3],
    h_i: f64,
    p: [[f64; L]; 3],
    m: [f64; L],
    hs: [f64; L],
    base: usize,
    skip: usize,
    n: usize,
    acc: &mut [[f64; L]; 5],
) {
    if !MEAN {
        let (d, r) = separations(x, &p);
        if newtonian(&r, h_i, &hs) {
            // every pair beyond its softening: the Newtonian lanes of `spline_lane` alone, the
            // same operations and so the same bits, without the spline polynomials
            for l in 0..L {
                let r_inv = 1.0 / r[l];
                let j = base + l;
                let mk = if j != skip && j < n { m[l] } else { 0.0 };
                let mg = mk * (r_inv * r_inv * r_inv);
                acc[0][l] -= d[0][l] * mg;
                acc[1][l] -= d[1][l] * mg;
                acc[2][l] -= d[2][l] * mg;
                acc[3][l] += mk * -r_inv;
            }
            return;
        }
    }
    for l in 0..L {
        let dx = x[0] - p[0][l];
        let dy = x[1] - p[1][l];
        let dz = x[2] - p[2][l];
        let r2 = dx * dx + dy * dy + dz * dz;
        let r = r2.sqrt();
        let r_inv = 1.0 / r;
        let j = base + l;
        let mk = if j != skip && j < n { m[l] } else { 0.0 };
        let (g, phi) = if MEAN {
            let (g_i, phi_i) = spline_lane(r, r_inv, h_i);
            let (g_j, phi_j) = spline_lane(r, r_inv, hs[l]);
            acc[4][l] += mk * (-(phi_i + r2 * g_i) / h_i);
            (0.5 * (g_i + g_j), 0.5 * (phi_i + phi_j))
        } else {
            spline_lane(r, r_inv, if hs[l] > h_i { hs[l] } else { h_i })
        };
        let mg = mk * g;
        acc[0][l] -= dx * mg;
        acc[1][l] -= dy * mg;
        acc[2][l] -= dz * mg;
        acc[3][l] += mk * phi;
    }
}

/// Separations x - p and distances of a chunk's lanes, in the operations `pp_chunk` uses.
#[inline(always)]
fn separations<const L: usize>(x: [f64; 3], p: &[[f64; L]; 3]) -> ([[f64; L]; 3], [f64; L]) {
    let mut d = [[0.0; L]; 3];
    let mut r = [0.0; L];
    for l in 0..L {
        for k in 0..3 {
            d[k][l] = x[k] - p[k][l];
        }
        r[l] = (d[0][l] * d[0][l] + d[1][l] * d[1][l] + d[2][l] * d[2][l]).sqrt();
    }
    (d, r)
}

/// True when every lane lies at or beyond the larger of the two softening supports (the test
/// `spline_lane` makes on each lane), so that every pair of the chunk is Newtonian.
#[inline(always)]
fn newtonian<const L: usize>(r: &[f64; L], h_i: f64, hs: &[f64; L]) -> bool {
    let mut soft = 0u32;
    for l in 0..L {
        let h = if hs[l] > h_i { hs[l] } else { h_i };
        soft |= u32::from(r[l] < h);
    }
    soft == 0
}

/// One node's monopole + quadrupole contribution (G = 1) at separation `d` = x - c from its
/// centre of mass, mass `m`, quadrupole `q` (xx, yy, zz, xy, xz, yz): [a_x, a_y, a_z, phi], the
/// operations of `multipole` in the order the lanes and the remainder both use.
#[inline(always)]
fn multipole_term(d: [f64; 3], m: f64, q: [f64; 6]) -> [f64; 4] {
    let [dx, dy, dz] = d;
    let [qxx, qyy, qzz, qxy, qxz, qyz] = q;
    let r2 = dx * dx + dy * dy + dz * dz;
    let r_inv = 1.0 / r2.sqrt();
    let r2_inv = r_inv * r_inv;
    let r3_inv = r_inv * r2_inv;
    let r5_inv = r3_inv * r2_inv;
    let qdx = qxx * dx + qxy * dy + qxz * dz;
    let qdy = qxy * dx + qyy * dy + qyz * dz;
    let qdz = qxz * dx + qyz * dy + qzz * dz;
    let dqd = dx * qdx + dy * qdy + dz * qdz;
    let radial = -(m * r3_inv) - 2.5 * dqd * r5_inv * r2_inv;
    [
        dx * radial + qdx * r5_inv,
        dy * radial + qdy * r5_inv,
        dz * radial + qdz * r5_inv,
        -(m * r_inv) - 0.5 * dqd * r5_inv,
    ]
}

/// Monopole + quadrupole sum (G = 1) of the nodes with masses `m`, centres of mass `c` and
/// quadrupoles `q` (xx, yy, zz, xy, xz, yz) at `x`, four nodes at a time (the operations of
/// `multipole`, reordered for lanes; lanes added in a fixed order), then the remainder one by
/// one. Dispatched at run time like `pp_sum_lanes`. Returns [a_x, a_y, a_z, phi].
#[multiversion(targets("x86_64+avx2+fma"))]
fn multipole_sum(x: [f64; 3], m: &[f64], c: [&[f64]; 3], q: [&[f64]; 6]) -> [f64; 4] {
    const L: usize = 4;
    let n = m.len();
    let [cx, cy, cz] = c.map(|v| &v[..n]);
    let [qxx, qyy, qzz, qxy, qxz, qyz] = q.map(|v| &v[..n]);
    let full = n - n % L;
    let lane = |v: &[f64], k: usize| -> [f64; L] { v[k..k + L].try_into().unwrap() };
    let (mut vx, mut vy, mut vz, mut vp) = ([0.0f64; L], [0.0f64; L], [0.0f64; L], [0.0f64; L]);
    for k in (0..full).step_by(L) {
        let (ccx, ccy, ccz, mm) = (lane(cx, k), lane(cy, k), lane(cz, k), lane(m, k));
        let (a, b, cc) = (lane(qxx, k), lane(qyy, k), lane(qzz, k));
        let (d, e, f) = (lane(qxy, k), lane(qxz, k), lane(qyz, k));
        for l in 0..L {
            let dist = [x[0] - ccx[l], x[1] - ccy[l], x[2] - ccz[l]];
            let t = multipole_term(dist, mm[l], [a[l], b[l], cc[l], d[l], e[l], f[l]]);
            vx[l] += t[0];
            vy[l] += t[1];
            vz[l] += t[2];
            vp[l] += t[3];
        }
    }
    let (mut ax, mut ay, mut az, mut pot) = (lane_sum(&vx), lane_sum(&vy), lane_sum(&vz), lane_sum(&vp));
    for j in full..n {
        let dist = [x[0] - cx[j], x[1] - cy[j], x[2] - cz[j]];
        let t = multipole_term(dist, m[j], [qxx[j], qyy[j], qzz[j], qxy[j], qxz[j], qyz[j]]);
        ax += t[0];
        ay += t[1];
        az += t[2];
        pot += t[3];
    }
    [ax, ay, az, pot]
}
