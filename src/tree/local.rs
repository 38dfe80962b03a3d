//! Far-field local expansions for the grouped gravity walk.
//!
//! A node that lies far from a group of targets, compared with the group's size, is not summed
//! at every target: its field is expanded once in a Taylor series about the group's centre x0,
//! Phi(x0 + d) = Phi0 + g_a d_a + (1/2) T_ab d_a d_b + (1/6) D_abc d_a d_b d_c, and every target
//! evaluates the accumulated series at its own offset d (the local expansion of the fast
//! multipole method, Greengard & Rokhlin 1987; in Cartesian form as in Dehnen 2000, ApJ 536,
//! L39, eq. 3). The node enters with its monopole through third order and its quadrupole
//! through second order; with R the distance from the node's centre of mass to x0 and r_g
//! the group's radius, the omitted terms are of relative order (r_g / R)^3 of the node's own
//! field, which `FarField` keeps small by accepting only nodes with R >= k r_g.
//!
//! Derivatives of phi = -m / R with R = x0 - c (the node's centre of mass c):
//!   d_a phi = m R_a / R^3,
//!   d_ab phi = m (delta_ab / R^3 - 3 R_a R_b / R^5),
//!   d_abc phi = m (15 R_a R_b R_c / R^7 - 3 (delta_ab R_c + delta_ac R_b + delta_bc R_a) / R^5);
//! of the quadrupole term phi_Q = -(R.Q.R) / (2 R^5) with q = Q.R, s = R.Q.R:
//!   d_a phi_Q = -q_a / R^5 + (5/2) s R_a / R^7,
//!   d_ab phi_Q = -Q_ab / R^5 + 5 (q_a R_b + q_b R_a) / R^7 + (5/2) s delta_ab / R^7
//!                - (35/2) s R_a R_b / R^9.

use super::walk::{lane_sum, NodeLanes};
use crate::math::Vec3;
use crate::simd::{F64x4, Real};
use multiversion::multiversion;

/// Indices (a, b) of the six independent entries of a symmetric 3x3 tensor, in the order
/// xx, yy, zz, xy, xz, yz.
const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

/// Indices (a, b, c), a <= b <= c, of the ten independent entries of a symmetric rank-3
/// tensor.
const TRIPLES: [(usize, usize, usize); 10] =
    [(0, 0, 0), (0, 0, 1), (0, 0, 2), (0, 1, 1), (0, 1, 2), (0, 2, 2), (1, 1, 1), (1, 1, 2), (1, 2, 2), (2, 2, 2)];

/// Fewest targets for which a group builds a local expansion: adding a node to the expansion
/// costs about as much as four multipole evaluations at a target (8.7 against 2.4 ns per node
/// in lanes of four, AMD EPYC Zen 3), so groups with fewer active targets sum every node
/// directly.
pub const MIN_TARGETS: usize = 4;

/// Which accepted nodes go to the group's local expansion: those whose centre of mass lies at
/// least `radii` group radii from the group's centre and whose side is at most half that
/// distance (so the quadrupole's omitted terms stay below those of the monopole), in groups
/// with at least `MIN_TARGETS` targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarField {
    pub radii: f64,
}

impl FarField {
    /// The rule for `radii` group radii (`gravity.far_field_radii`); None for 0 (off).
    pub fn of_radii(radii: f64) -> Option<Self> {
        (radii > 0.0).then_some(Self { radii })
    }

    /// The rule for a group of `targets` targets: None when it has too few to gain.
    pub fn for_targets(self, targets: usize) -> Option<Self> {
        (targets >= MIN_TARGETS).then_some(self)
    }

    /// True when a node of side `side` at distance `r` from the centre of a group of radius
    /// `r_group` goes to the expansion.
    #[inline]
    pub fn takes(&self, r: f64, side: f64, r_group: f64) -> bool {
        r >= self.radii * r_group && 2.0 * side <= r
    }
}

/// The accumulated Taylor coefficients of the far nodes' potential about `centre` (G = 1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalExpansion {
    pub centre: Vec3,
    phi: f64,
    grad: [f64; 3],
    /// Second derivatives, entries in the order of `PAIRS`.
    hess: [f64; 6],
    /// Third derivatives, entries in the order of `TRIPLES`.
    third: [f64; 10],
    /// Number of nodes added.
    pub nodes: u32,
}

impl LocalExpansion {
    /// An empty expansion about `centre`.
    pub fn about(centre: Vec3) -> Self {
        Self { centre, ..Self::default() }
    }

    /// Add a node of mass `m`, centre of mass `com` and traceless quadrupole `q` (xx, yy, zz,
    /// xy, xz, yz; sum m (3 x x^T - r^2 I)): the scalar twin of `of_nodes`.
    pub fn add(&mut self, m: f64, com: Vec3, q: [f64; 6]) {
        let t = expansion_term((self.centre - com).into(), m, q);
        self.accumulate(&t);
        self.nodes += 1;
    }

    /// The expansion about `centre` of the nodes of `list`, four nodes at a time
    /// (`expansion_sum`): the sum of `add` over them, with the lanes added in a fixed order.
    pub fn of_nodes(centre: Vec3, list: &NodeLanes) -> Self {
        let mut e = Self::about(centre);
        if !list.is_empty() {
            let (c, q) = list.columns();
            e.accumulate(&expansion_sum(centre.into(), &list.mass, c, q));
            e.nodes = list.len() as u32;
        }
        e
    }

    /// Add the coefficients `t` (the order of `expansion_term`).
    fn accumulate(&mut self, t: &[f64; COEFFICIENTS]) {
        self.phi += t[0];
        for a in 0..3 {
            self.grad[a] += t[1 + a];
        }
        for k in 0..6 {
            self.hess[k] += t[4 + k];
        }
        for k in 0..10 {
            self.third[k] += t[10 + k];
        }
    }

    /// Add the coefficients of `other`, an expansion about the same centre.
    pub fn absorb(&mut self, other: &LocalExpansion) {
        debug_assert_eq!(self.centre, other.centre);
        self.phi += other.phi;
        for a in 0..3 {
            self.grad[a] += other.grad[a];
        }
        for k in 0..6 {
            self.hess[k] += other.hess[k];
        }
        for k in 0..10 {
            self.third[k] += other.third[k];
        }
        self.nodes += other.nodes;
    }

    /// The same cubic polynomial re-expanded about `centre` (the L2L translation of the fast
    /// multipole method; Dehnen 2000, ApJ 536, L39, eq. 3 with the expansion point moved): with
    /// s = centre - self.centre, phi' = Phi(s), g' = g + T s + D(s, s) / 2, T'_ab = T_ab +
    /// D_abc s_c, D' = D. A cubic's Taylor series of third order is the cubic itself, so the
    /// shifted expansion gives the same field everywhere, to rounding.
    pub fn shifted_to(&self, centre: Vec3) -> LocalExpansion {
        if self.nodes == 0 {
            return Self::about(centre);
        }
        let s = centre - self.centre;
        let (acc, phi) = self.at(centre);
        let mut hess = self.hess;
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            hess[k] += (0..3).map(|c| self.third[triple_index(a, b, c)] * s[c]).sum::<f64>();
        }
        LocalExpansion { centre, phi, grad: [-acc.x, -acc.y, -acc.z], hess, third: self.third, nodes: self.nodes }
    }

    /// Acceleration and potential (G = 1) of the added nodes at `x`.
    pub fn at(&self, x: Vec3) -> (Vec3, f64) {
        if self.nodes == 0 {
            return (Vec3::zeros(), 0.0);
        }
        let d = x - self.centre;
        // T d and D(d, d), each entry collected from the independent components
        let mut t_d = [0.0f64; 3];
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            t_d[a] += self.hess[k] * d[b];
            if a != b {
                t_d[b] += self.hess[k] * d[a];
            }
        }
        // D(d, d)_i = sum_jk D_ijk d_j d_k, each independent entry (a, b, c) standing for its
        // distinct orderings (i; j, k)
        let mut d_dd = [0.0f64; 3];
        for (v, &(a, b, c)) in self.third.iter().zip(&TRIPLES) {
            d_dd[a] += v * if b == c { d[b] * d[c] } else { 2.0 * d[b] * d[c] };
            if b != a {
                d_dd[b] += v * if a == c { d[a] * d[c] } else { 2.0 * d[a] * d[c] };
            }
            if c != a && c != b {
                d_dd[c] += v * if a == b { d[a] * d[b] } else { 2.0 * d[a] * d[b] };
            }
        }
        let acc = Vec3::new(
            -(self.grad[0] + t_d[0] + 0.5 * d_dd[0]),
            -(self.grad[1] + t_d[1] + 0.5 * d_dd[1]),
            -(self.grad[2] + t_d[2] + 0.5 * d_dd[2]),
        );
        let g_d = self.grad[0] * d.x + self.grad[1] * d.y + self.grad[2] * d.z;
        let d_t_d = t_d[0] * d.x + t_d[1] * d.y + t_d[2] * d.z;
        let d_ddd = d_dd[0] * d.x + d_dd[1] * d.y + d_dd[2] * d.z;
        (acc, self.phi + g_d + 0.5 * d_t_d + d_ddd / 6.0)
    }
}

/// Index in `TRIPLES` of the entry (a, b, c) in any order.
fn triple_index(a: usize, b: usize, c: usize) -> usize {
    let mut t = [a, b, c];
    t.sort_unstable();
    TRIPLES.iter().position(|&e| e == (t[0], t[1], t[2])).unwrap_or(0)
}

/// Number of Taylor coefficients: the potential, 3 first, 6 second and 10 third derivatives.
const COEFFICIENTS: usize = 20;

/// The Taylor coefficients about a point at offset `r` = x0 - com from a node of mass `m`
/// and quadrupole `q` (the derivatives of the module's header): [phi, grad (3), hess (6, in
/// the order of `PAIRS`), third (10, in the order of `TRIPLES`)]. Written over `Real` so that
/// the scalar twin (`add`) and the lanes (`expansion_sum`) run the same arithmetic.
#[inline(always)]
fn expansion_term<T: Real>(r: [T; 3], m: T, q: [T; 6]) -> [T; COEFFICIENTS] {
    let c = T::splat;
    let r_inv = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).rsqrt();
    let r2_inv = r_inv * r_inv;
    let r3_inv = r_inv * r2_inv;
    let r5_inv = r3_inv * r2_inv;
    let r7_inv = r5_inv * r2_inv;
    let r9_inv = r7_inv * r2_inv;
    let qm = [[q[0], q[3], q[4]], [q[3], q[1], q[5]], [q[4], q[5], q[2]]];
    let qr = [
        qm[0][0] * r[0] + qm[0][1] * r[1] + qm[0][2] * r[2],
        qm[1][0] * r[0] + qm[1][1] * r[1] + qm[1][2] * r[2],
        qm[2][0] * r[0] + qm[2][1] * r[1] + qm[2][2] * r[2],
    ];
    let s = r[0] * qr[0] + r[1] * qr[1] + r[2] * qr[2];
    let (m3, m5, m7) = (m * r3_inv, m * r5_inv, m * r7_inv);
    let (s7, s9) = (s * r7_inv, s * r9_inv);
    let mut t = [c(0.0); COEFFICIENTS];
    t[0] = -(m * r_inv) - c(0.5) * s * r5_inv;
    for a in 0..3 {
        t[1 + a] = m3 * r[a] - qr[a] * r5_inv + c(2.5) * s7 * r[a];
    }
    for (k, &(a, b)) in PAIRS.iter().enumerate() {
        let mut v = -(c(3.0) * m5 + c(17.5) * s9) * r[a] * r[b] - qm[a][b] * r5_inv
            + c(5.0) * (qr[a] * r[b] + qr[b] * r[a]) * r7_inv;
        if a == b {
            v = v + m3 + c(2.5) * s7;
        }
        t[4 + k] = v;
    }
    for (k, &(a, b, cc)) in TRIPLES.iter().enumerate() {
        let mut v = c(15.0) * m7 * r[a] * r[b] * r[cc];
        let three_m5 = c(3.0) * m5;
        if a == b {
            v = v - three_m5 * r[cc];
        }
        if a == cc {
            v = v - three_m5 * r[b];
        }
        if b == cc {
            v = v - three_m5 * r[a];
        }
        t[10 + k] = v;
    }
    t
}

/// The summed Taylor coefficients about `x0` of the nodes with masses `m`, centres of mass
/// `c` and quadrupoles `q`, four nodes at a time in lanes (added in a fixed order), then the
/// remainder one by one; dispatched at run time like the walk's multipole sums.
#[multiversion(targets("x86_64+avx2+fma"))]
fn expansion_sum(x0: [f64; 3], m: &[f64], c: [&[f64]; 3], q: [&[f64]; 6]) -> [f64; COEFFICIENTS] {
    const L: usize = 4;
    let n = m.len();
    let full = n - n % L;
    // (no std array helpers in here: they would not be inlined into the AVX2 copy)
    let lane = |v: &[f64], k: usize| F64x4([v[k], v[k + 1], v[k + 2], v[k + 3]]);
    let mut acc = [F64x4::default(); COEFFICIENTS];
    for k in (0..full).step_by(L) {
        let r = [
            F64x4::splat(x0[0]) - lane(c[0], k),
            F64x4::splat(x0[1]) - lane(c[1], k),
            F64x4::splat(x0[2]) - lane(c[2], k),
        ];
        let qk = [lane(q[0], k), lane(q[1], k), lane(q[2], k), lane(q[3], k), lane(q[4], k), lane(q[5], k)];
        let t = expansion_term(r, lane(m, k), qk);
        for i in 0..COEFFICIENTS {
            acc[i] = acc[i] + t[i];
        }
    }
    let mut out = [0.0f64; COEFFICIENTS];
    for i in 0..COEFFICIENTS {
        out[i] = lane_sum(&acc[i].0);
    }
    for j in full..n {
        let r = [x0[0] - c[0][j], x0[1] - c[1][j], x0[2] - c[2][j]];
        let t = expansion_term(r, m[j], [q[0][j], q[1][j], q[2][j], q[3][j], q[4][j], q[5][j]]);
        for i in 0..COEFFICIENTS {
            out[i] += t[i];
        }
    }
    out
}

/// The distinct orderings of the index triple (a, b, c), a <= b <= c (the test of the weights).
#[cfg(test)]
fn orderings(a: usize, b: usize, c: usize) -> Vec<(usize, usize, usize)> {
    let mut out = vec![(a, b, c), (a, c, b), (b, a, c), (b, c, a), (c, a, b), (c, b, a)];
    out.sort_unstable();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::walk::multipole;
    use crate::tree::Node;

    /// The expansion of one node agrees with the direct multipole at offsets d from the centre
    /// to the order it keeps: the error falls as (d / R)^3 and is below 5 (d / R)^3 of the
    /// field; the orderings of `TRIPLES` cover the 27 entries.
    #[test]
    fn expansion_matches_the_multipole_to_third_order() {
        // the independent entries' orderings cover the 27 entries of the tensor once each
        let mut all: Vec<_> = TRIPLES.iter().flat_map(|&(a, b, c)| orderings(a, b, c)).collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), 27);
        let node = Node {
            mass: 2.5,
            com: Vec3::new(0.3, -0.2, 0.1),
            quad: [0.4, -0.1, -0.3, 0.15, -0.05, 0.2],
            ..Node::default()
        };
        let centre = Vec3::new(9.0, 5.0, -4.0);
        let mut e = LocalExpansion::about(centre);
        e.add(node.mass, node.com, node.quad);
        let big_r = (centre - node.com).norm();
        let mut last = f64::INFINITY;
        for scale in [0.2, 0.1, 0.05, 0.025] {
            let mut worst = 0.0f64;
            for k in 0..20 {
                let f = |s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
                let dir = Vec3::new(f(0.618), f(0.755), f(0.57)).normalize();
                let x = centre + dir * (scale * big_r);
                let (a_exact, p_exact) = multipole(&node, x - node.com);
                let (a, p) = e.at(x);
                let rel = (a - a_exact).norm() / a_exact.norm();
                worst = worst.max(rel);
                assert!((p - p_exact).abs() < 3.0 * scale.powi(4) * p_exact.abs(), "potential at {scale}");
            }
            eprintln!("scale {scale}: {worst:.3e}");
            assert!(worst < 5.0 * scale.powi(3), "scale {scale}: relative force error {worst:.3e}");
            // third order: halving the offset cuts the error about eightfold
            assert!(worst < last / 5.0, "scale {scale}: {worst:.3e} after {last:.3e}");
            last = worst;
        }
    }

    /// The lanes of `of_nodes` against the scalar twin `add`, node by node, for lists of 0 to
    /// 9 nodes (full lanes and remainders): the same coefficients to round-off.
    #[test]
    fn lanes_match_the_scalar_twin() {
        let centre = Vec3::new(4.0, -3.0, 2.5);
        let node = |k: usize| {
            let f = |s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
            Node {
                mass: 1.0 + f(0.31),
                com: Vec3::new(f(0.618), f(0.755), f(0.57)),
                quad: [f(0.11), f(0.23), -f(0.11) - f(0.23), f(0.37), f(0.41), f(0.53)],
                ..Node::default()
            }
        };
        for n in 0..10 {
            let mut list = NodeLanes::default();
            let mut twin = LocalExpansion::about(centre);
            for k in 0..n {
                list.push(&node(k));
                twin.add(node(k).mass, node(k).com, node(k).quad);
            }
            let fast = LocalExpansion::of_nodes(centre, &list);
            assert_eq!(fast.nodes, twin.nodes);
            for x in [centre, centre + Vec3::new(0.2, -0.1, 0.3)] {
                let ((a, p), (b, q)) = (fast.at(x), twin.at(x));
                assert!((a - b).norm() <= 1e-14 * b.norm().max(1e-300) && (p - q).abs() <= 1e-14 * q.abs());
            }
        }
    }

    /// A translated expansion (`shifted_to`) is the same cubic: at points around the new
    /// centre it gives the original expansion's field to round-off, and `absorb` adds two
    /// expansions about one centre as the sum of their nodes.
    #[test]
    fn a_shifted_expansion_is_the_same_polynomial() {
        let node = |k: usize| {
            let f = |s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
            (
                1.0 + f(0.31),
                Vec3::new(10.0 + f(0.618), f(0.755), -8.0 + f(0.57)),
                [f(0.11), f(0.23), -f(0.11) - f(0.23), f(0.37), f(0.41), f(0.53)],
            )
        };
        let (c1, c2) = (Vec3::new(0.3, -0.2, 0.1), Vec3::new(-0.4, 0.5, 0.25));
        let mut e1 = LocalExpansion::about(c1);
        let (mut first, mut second) = (LocalExpansion::about(c2), LocalExpansion::about(c2));
        for k in 0..7 {
            let (m, c, q) = node(k);
            e1.add(m, c, q);
            if k < 3 {
                first.add(m, c, q)
            } else {
                second.add(m, c, q)
            }
        }
        let moved = e1.shifted_to(c2);
        assert_eq!((moved.centre, moved.nodes), (c2, 7));
        for k in 0..10 {
            let f = |s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
            let x = c2 + Vec3::new(f(0.618), f(0.755), f(0.57)) * 0.8;
            let ((a, p), (b, q)) = (moved.at(x), e1.at(x));
            assert!((a - b).norm() <= 1e-13 * b.norm() && (p - q).abs() <= 1e-13 * q.abs(), "{a} {b}");
        }
        first.absorb(&second);
        let mut all = LocalExpansion::about(c2);
        for k in 0..7 {
            let (m, c, q) = node(k);
            all.add(m, c, q);
        }
        let x = c2 + Vec3::new(0.1, 0.2, -0.3);
        let ((a, p), (b, q)) = (first.at(x), all.at(x));
        assert!((a - b).norm() <= 1e-14 * b.norm() && (p - q).abs() <= 1e-14 * q.abs() && first.nodes == 7);
    }
}
