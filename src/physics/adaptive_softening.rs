//! Adaptive gravitational softening of the gas, with the correction force that keeps energy
//! conserved (Price & Monaghan 2007, MNRAS 374, 1347, sec. 2; the equations below are derived
//! here from their Lagrangian with this code's conventions).
//!
//! Each gas particle's spline softening support is its SPH kernel support h_i (for the cubic
//! spline kernel the softened potential is exactly that of the kernel's mass distribution), and
//! a pair is softened with the mean of the two kernel potentials, phi_ij = [phi(r, h_i) +
//! phi(r, h_j)] / 2 (`tree::walk::pair_kernels`). The potential energy
//! V = (G/2) sum_i sum_j m_i m_j phi(r_ij, h_i) then depends on the positions also through the
//! h_i, which the density constraint (4 pi / 3) h_i^3 rho_i = M_sph ties to them:
//! d h_i / d rho_i = -h_i / (3 rho_i), and d rho_i / d r_k = f_i sum_j m_j grad_i W_ij(h_i)
//! (delta_ik - delta_jk) with the grad-h factor f_i of SH02 eq. 8. Differentiating V gives, on
//! top of the pairwise softened force, the correction
//!
//!   a_i = -(1/2) sum_j m_j [zeta_i f_i grad_i W_ij(h_i) + zeta_j f_j grad_i W_ij(h_j)],
//!   zeta_i = G (d h_i / d rho_i) sum_{j != i} m_j d phi(r_ij, h_i) / d h_i,
//!
//! a sum over gas pairs inside max(h_i, h_j) like the SPH pressure force, but attractive
//! (zeta < 0). The sum in zeta runs over every particle type inside h_i; the gravity walk
//! returns it (`GravityAt::dpot_dh`), since every such particle is a particle-particle
//! interaction there. The h_i are those of each particle's last density solve
//! (`Gas::soft_h`), so both members of a pair use the same values.
//!
//! With ASPH kernels (H_i = shape_i / h_i, det shape_i = 1) the density constraint is the
//! same, so zeta_i is unchanged, and the softening stays the spline of support h_i, the
//! sphere of the kernel ellipsoid's volume; only d rho_i / d r_k changes, to the tensor
//! gradient grad_i W_ij(H_i) = dW/ds(s_i, h_i) shape_i^2 r_ij / s_i at the stretched distance
//! s_i = |shape_i r_ij|, over the pairs with s_i < h_i or s_j < h_j.

use crate::kernel::tensor::Shapes;
use crate::kernel::Kernel;
use crate::math::Vec3;
use crate::tree::Tree;
use rayon::prelude::*;

/// zeta_i from the walk's G sum_j m_j d phi(r_ij, h_i) / d h_i (`dpot_dh`), the particle's
/// kernel support `h` and density `rho`: d h / d rho = -h / (3 rho) under the fixed-mass
/// constraint (Springel & Hernquist 2002, eq. 6).
#[inline]
pub fn zeta_of(dpot_dh: f64, h: f64, rho: f64) -> f64 {
    -h / (3.0 * rho) * dpot_dh
}

/// What the correction reads of the gas (indices 0..n_gas of the particle arrays).
#[derive(Clone, Copy)]
pub struct SofteningGas<'a> {
    pub pos: &'a [Vec3],
    pub mass: &'a [f64],
    /// Softening (= kernel) supports h_i.
    pub h: &'a [f64],
    /// zeta_i (`zeta_of`).
    pub zeta: &'a [f64],
    /// Grad-h factors f_i.
    pub f_gradh: &'a [f64],
    /// ASPH kernel shapes of the last density solve (None: isotropic kernels).
    pub shapes: Option<Shapes<'a>>,
}

impl SofteningGas<'_> {
    /// The correction of gas particle i from gas particle j at separation d = x_i - x_j.
    #[inline]
    fn pair<K: Kernel>(&self, i: usize, j: usize, d: Vec3) -> Vec3 {
        let (hi, hj) = (self.h[i], self.h[j]);
        let Some(shapes) = self.shapes else {
            let r = d.norm();
            let ci = if r < hi { self.zeta[i] * self.f_gradh[i] * K::dw_dr(r, hi) } else { 0.0 };
            let cj = if r < hj { self.zeta[j] * self.f_gradh[j] * K::dw_dr(r, hj) } else { 0.0 };
            return d * (-0.5 * self.mass[j] * (ci + cj) / r);
        };
        // each kernel's tensor gradient at its own stretched distance
        let gradient = |k: usize, h: f64| {
            let shape = shapes.of(k);
            let s = shape.stretched_distance(&d);
            if s < h && s > 0.0 {
                shape.gradient_direction(&d, s) * (self.zeta[k] * self.f_gradh[k] * K::dw_dr(s, h))
            } else {
                Vec3::zeros()
            }
        };
        (gradient(i, hi) + gradient(j, hj)) * (-0.5 * self.mass[j])
    }

    /// The radius of the ball that holds gas particle i's kernel.
    #[inline]
    fn reach(&self, i: usize) -> f64 {
        crate::kernel::tensor::kernel_reach(self.shapes.as_ref(), i, self.h[i])
    }
}

/// Targets sharing one candidate search in `corrections`.
const GROUP: usize = 32;

/// The correction accelerations of the gas particles `targets` (increasing indices; Price &
/// Monaghan 2007, see the module notes), in their order. Targets that share a tree node of at
/// most `GROUP` particles share one search for candidates (`Tree::softening_candidates`), whose
/// softening supports (`Tree::h_soft`) must be the gas's `h` for gas slots. Each target writes
/// only its own result.
pub fn corrections<K: Kernel>(gas: &SofteningGas, tree: &Tree, targets: &[usize]) -> Vec<Vec3> {
    let n_gas = gas.h.len();
    let mut slots: Vec<u32> = targets.iter().map(|&i| tree.slot[i]).collect();
    slots.sort_unstable();
    let work = tree.groups_holding(GROUP, &slots);
    let found: Vec<Vec<(usize, Vec3)>> = work
        .par_iter()
        .map_init(Vec::new, |cand: &mut Vec<u32>, &(_, share)| {
            let members: Vec<usize> = share.iter().map(|&k| tree.order[k as usize] as usize).collect();
            let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
            for &i in &members {
                lo = lo.inf(&gas.pos[i]);
                hi = hi.sup(&gas.pos[i]);
            }
            let reach = members.iter().map(|&i| gas.reach(i)).fold(0.0, f64::max);
            tree.softening_candidates(lo, hi, reach, gas.shapes.is_some(), n_gas, cand);
            members
                .into_iter()
                .map(|i| {
                    let mut a = Vec3::zeros();
                    for &k in cand.iter() {
                        let j = tree.order[k as usize] as usize;
                        let d = gas.pos[i] - tree.pos[k as usize];
                        let lim = gas.reach(i).max(gas.reach(j));
                        if j != i && d.norm_squared() < lim * lim {
                            a += gas.pair::<K>(i, j, d);
                        }
                    }
                    (i, a)
                })
                .collect()
        })
        .collect();
    let mut out = vec![Vec3::zeros(); targets.len()];
    for (i, a) in found.into_iter().flatten() {
        out[targets.partition_point(|&k| k < i)] = a;
    }
    out
}

/// The exact twin of `corrections`: every gas pair, in index order.
pub fn corrections_brute_force<K: Kernel>(gas: &SofteningGas, targets: &[usize]) -> Vec<Vec3> {
    let n_gas = gas.h.len();
    targets
        .iter()
        .map(|&i| {
            (0..n_gas)
                .filter(|&j| j != i)
                .map(|j| gas.pair::<K>(i, j, gas.pos[i] - gas.pos[j]))
                .fold(Vec3::zeros(), |a, b| a + b)
        })
        .collect()
}

impl Tree {
    /// Tree slots of the particles j < `n_keep` that may lie within max(reach, h_soft_j) of
    /// some point of the box [lo, hi] (max(reach, h_soft_j, kernel radius of j) with
    /// `kernel_radii`, for ASPH kernels that reach past their softening), written to `out`
    /// (cleared first): every leaf whose cube comes that close, pruned by the nodes' largest
    /// supports (isolated boxes only, as gravity is).
    pub fn softening_candidates(
        &self,
        lo: Vec3,
        hi: Vec3,
        reach: f64,
        kernel_radii: bool,
        n_keep: usize,
        out: &mut Vec<u32>,
    ) {
        out.clear();
        let mut i = 0;
        while i < self.nodes.len() {
            let n = &self.nodes[i];
            let lim = reach.max(n.h_soft_max).max(if kernel_radii { n.h_gas_max } else { 0.0 });
            if crate::tree::walk::box_gap2(n, lo, hi) >= lim * lim {
                i += n.skip as usize;
                continue;
            }
            if n.leaf {
                let slots = n.start..n.start + n.count;
                out.extend(slots.filter(|&k| (self.order[k as usize] as usize) < n_keep));
            }
            i += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::CubicSpline;
    use crate::physics::density::DensityParams;
    use crate::physics::gravity::direct_gravity;

    /// A clumpy gas cloud of `n` particles with unequal masses, and 40 collisionless particles
    /// of their own mass and softening among them.
    fn cloud(n: usize) -> (Vec<Vec3>, Vec<f64>) {
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
        let pos: Vec<Vec3> = (0..n + 40)
            .map(|k| {
                let x = Vec3::new(f(k, 0.618_034), f(k, 0.754_878), f(k, 0.569_840));
                x * (0.3 + x.norm()) // centrally concentrated
            })
            .collect();
        let mass: Vec<f64> = (0..n + 40).map(|k| (1.0 + 0.3 * f(k, 0.33)) / n as f64).collect();
        (pos, mass)
    }

    const NGB: f64 = 40.0;

    /// Total potential energy with adaptive gas softening: the gas's kernel supports from an
    /// exact density solve at these positions (with the ASPH `shapes`, if any), the
    /// collisionless particles' fixed supports.
    fn energy_and_supports(
        pos: &[Vec3],
        mass: &[f64],
        n_gas: usize,
        h_dm: f64,
        shapes: Option<Shapes>,
    ) -> (f64, Vec<f64>, Vec<f64>, Vec<f64>) {
        use crate::physics::density::{density_of, DensityInput, Velocities};
        let params = DensityParams { neighbours: NGB, tolerance: 1e-12, max_iterations: 200, period: None };
        let n = pos.len();
        let guess = vec![0.1; n_gas];
        let tree = Tree::build(pos, mass, &vec![h_dm; n], &guess, 12);
        let targets: Vec<usize> = (0..n_gas).collect();
        let still = vec![Vec3::zeros(); n];
        let input = DensityInput {
            pos,
            vel: Velocities::All(&still),
            mass,
            n_gas,
            h_guess: &guess,
            div_prev: None,
            shapes,
            previous_shapes: None,
            ideal_shapes: false,
            mean_mass: None,
        };
        let d = density_of::<CubicSpline>(&input, &tree, &targets, &params).unwrap();
        let mut h: Vec<f64> = d.iter().map(|x| x.h).collect();
        let rho: Vec<f64> = d.iter().map(|x| x.rho).collect();
        let f: Vec<f64> = d.iter().map(|x| x.f_gradh).collect();
        h.extend(std::iter::repeat_n(h_dm, pos.len() - n_gas));
        let v = 0.5 * (0..pos.len()).map(|i| mass[i] * direct_gravity(pos, mass, &h, 1.0, i, true).pot).sum::<f64>();
        (v, h, rho, f)
    }

    /// The pairwise softened force plus the correction is minus the gradient of the potential
    /// energy with every h re-solved from the density constraint (finite differences of V at
    /// displaced positions), for gas particles; without the correction it is not.
    #[test]
    fn adaptive_forces_are_minus_the_gradient_of_the_energy() {
        let n_gas = 300;
        let (comps, long, short) = crate::kernel::tensor::random_shapes(n_gas);
        let [c0, c1, c2, c3, c4, c5] = &comps;
        let shapes = Shapes { c: [c0, c1, c2, c3, c4, c5], long: &long, short: &short };
        minus_the_gradient_of_the_energy(None);
        // ASPH (issue 16): the same with random kernel shapes of aspect up to about 6
        minus_the_gradient_of_the_energy(Some(shapes));
    }

    fn minus_the_gradient_of_the_energy(shapes: Option<Shapes>) {
        let n_gas = 300;
        let (pos, mass) = cloud(n_gas);
        let h_dm = 0.08;
        let (_, h, rho, f) = energy_and_supports(&pos, &mass, n_gas, h_dm, shapes);
        let walk: Vec<_> = (0..pos.len()).map(|i| direct_gravity(&pos, &mass, &h, 1.0, i, true)).collect();
        let zeta: Vec<f64> = (0..n_gas).map(|i| zeta_of(walk[i].dpot_dh, h[i], rho[i])).collect();
        let gas =
            SofteningGas { pos: &pos[..n_gas], mass: &mass[..n_gas], h: &h[..n_gas], zeta: &zeta, f_gradh: &f, shapes };
        let targets: Vec<usize> = (0..n_gas).step_by(23).collect();
        let corr = corrections_brute_force::<CubicSpline>(&gas, &targets);
        let (mut worst_with, mut worst_without) = (0.0f64, 0.0f64);
        for (&k, c) in targets.iter().zip(&corr) {
            for axis in 0..3 {
                let dx = 1e-5;
                let shifted = |s: f64| {
                    let mut p = pos.clone();
                    p[k][axis] += s;
                    energy_and_supports(&p, &mass, n_gas, h_dm, shapes).0
                };
                let grad = (shifted(dx) - shifted(-dx)) / (2.0 * dx);
                let force = -grad / mass[k];
                let scale = walk[k].acc.norm();
                worst_with = worst_with.max((walk[k].acc[axis] + c[axis] - force).abs() / scale);
                worst_without = worst_without.max((walk[k].acc[axis] - force).abs() / scale);
            }
        }
        let asph = shapes.is_some();
        println!(
            "ASPH {asph}: relative error of -dV/dx: {worst_with:.2e} with the correction, {worst_without:.2e} without"
        );
        assert!(worst_with < 1e-5, "with the correction: {worst_with:.3e}");
        assert!(worst_without > 100.0 * worst_with, "the correction must matter here: {worst_without:.3e}");
    }

    /// The tree's pair search finds what the all-pairs sum finds, isotropic and with ASPH
    /// shapes (whose kernels reach h long, beyond their softening supports h).
    #[test]
    fn tree_corrections_match_the_all_pairs_twin() {
        let n_gas = 2000;
        let (pos, mass) = cloud(n_gas);
        let (comps, long, short) = crate::kernel::tensor::random_shapes(n_gas);
        let [c0, c1, c2, c3, c4, c5] = &comps;
        for shapes in [None, Some(Shapes { c: [c0, c1, c2, c3, c4, c5], long: &long, short: &short })] {
            let (_, h, rho, f) = energy_and_supports(&pos, &mass, n_gas, 0.08, shapes);
            let zeta: Vec<f64> = (0..n_gas).map(|i| -(0.5 + 0.001 * i as f64) * h[i] / rho[i]).collect();
            let gas = SofteningGas {
                pos: &pos[..n_gas],
                mass: &mass[..n_gas],
                h: &h[..n_gas],
                zeta: &zeta,
                f_gradh: &f,
                shapes,
            };
            // the tree's gas kernel radii: h long with shapes
            let reach: Vec<f64> = (0..n_gas).map(|i| h[i] * shapes.map_or(1.0, |s| s.long[i])).collect();
            let tree = Tree::build(&pos, &mass, &h, &reach, 12);
            let targets: Vec<usize> = (0..n_gas).step_by(3).collect();
            let fast = corrections::<CubicSpline>(&gas, &tree, &targets);
            let slow = corrections_brute_force::<CubicSpline>(&gas, &targets);
            let worst = fast.iter().zip(&slow).map(|(a, b)| (a - b).norm() / b.norm()).fold(0.0, f64::max);
            println!("ASPH {}: tree against all pairs: {worst:.2e}", shapes.is_some());
            assert!(worst < 1e-12, "{worst:.3e}");
        }
    }
}
