//! SPH momentum and thermal equations. This file holds the conservative entropy formulation of
//! Springel & Hernquist (2002, MNRAS 333, 649, eq. 7) with its grad-h factors:
//!
//! dv_i/dt = -sum_j m_j [ f_i P_i / rho_i^2 grad_i W_ij(h_i) + f_j P_j / rho_j^2 grad_i W_ij(h_j) ]
//!
//! with f_i = [1 + h_i / (3 rho_i) d rho_i / d h_i]^-1, and the matching continuity equation
//! d rho_i / dt = f_i sum_j m_j (v_i - v_j) . grad_i W_ij(h_i). In adiabatic flow the entropy
//! A_i is constant and the total energy sum m (v^2/2 + u) is conserved exactly by the
//! time-continuous equations (tested below). Each particle gathers the pairs within
//! max(h_i, h_j) and writes only its own rates, so the sums are thread-independent.
//! (Groundwork for the SPH issue: viscosity, conduction and the two other formulations join
//! it there, and a pipeline stage drives it.)

use crate::kernel::Kernel;
use crate::math::Vec3;
use crate::tree::neighbours::separation;
use crate::tree::Tree;
use rayon::prelude::*;

/// Per-particle inputs of the force computation (gas particles 0..n).
pub struct GasState<'a> {
    pub pos: &'a [Vec3],
    pub vel: &'a [Vec3],
    pub mass: &'a [f64],
    pub rho: &'a [f64],
    pub h: &'a [f64],
    pub pressure: &'a [f64],
    pub f_gradh: &'a [f64],
    pub period: Option<f64>,
}

/// Rates of one particle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HydroRates {
    /// Acceleration.
    pub acc: Vec3,
    /// d rho / dt from the grad-h continuity equation.
    pub drho_dt: f64,
}

/// Pressure-force accelerations and density rates of `targets` (SH02 eq. 7), with neighbours
/// from the tree over the gas particles (kernel radii in its `h_gas_max`).
pub fn entropy_conservative_rates<K: Kernel>(s: &GasState, tree: &Tree, targets: &[usize]) -> Vec<HydroRates> {
    let n_gas = s.h.len();
    targets
        .par_iter()
        .map_init(Vec::new, |ngb, &i| {
            let keep = |j: u32| (j as usize) < n_gas;
            let h_of = |j: u32| s.h[j as usize];
            tree.ball(s.pos[i], s.h[i], Some(&h_of), &keep, s.period, ngb);
            pair_sums::<K>(s, i, ngb)
        })
        .collect()
}

/// The sums over the pairs of particle i with the neighbours `ngb`.
pub fn pair_sums<K: Kernel>(s: &GasState, i: usize, ngb: &[u32]) -> HydroRates {
    let (hi, pi_term) = (s.h[i], s.f_gradh[i] * s.pressure[i] / (s.rho[i] * s.rho[i]));
    let mut out = HydroRates::default();
    for &j in ngb {
        let j = j as usize;
        if j == i {
            continue;
        }
        let d = separation(s.pos[i], s.pos[j], s.period);
        let r = d.norm();
        if r == 0.0 {
            continue;
        }
        let e = d / r;
        let grad_i = e * K::dw_dr(r, hi);
        let grad_j = e * K::dw_dr(r, s.h[j]);
        let pj_term = s.f_gradh[j] * s.pressure[j] / (s.rho[j] * s.rho[j]);
        out.acc -= (grad_i * pi_term + grad_j * pj_term) * s.mass[j];
        out.drho_dt += s.mass[j] * (s.vel[i] - s.vel[j]).dot(&grad_i);
    }
    out.drho_dt *= s.f_gradh[i];
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{CubicSpline, WendlandC2};
    use crate::physics::density::{solve_density, DensityParams};

    /// A lumpy gas cloud with random velocities and entropies.
    fn cloud(n: usize) -> (Vec<Vec3>, Vec<Vec3>, Vec<f64>, Vec<f64>) {
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract();
        let pos: Vec<Vec3> = (0..n)
            .map(|k| Vec3::new(f(k, 0.618), f(k, 0.7549), f(k, 0.5698)).map(|c| 0.5 + (c - 0.5) * (0.5 + c)))
            .collect();
        let vel: Vec<Vec3> = (0..n).map(|k| Vec3::new(f(k, 0.31) - 0.5, f(k, 0.47) - 0.5, f(k, 0.83) - 0.5)).collect();
        let mass: Vec<f64> = (0..n).map(|k| (1.0 + 0.5 * f(k, 0.91)) / n as f64).collect();
        let entropy: Vec<f64> = (0..n).map(|k| 0.5 + f(k, 0.13)).collect();
        (pos, vel, mass, entropy)
    }

    /// Total momentum rate vanishes to round-off, and the time-continuous total energy
    /// dK/dt + dU/dt, with dU/dt = sum m P / rho^2 d rho/dt, vanishes to round-off.
    fn check_conservation<K: Kernel>(neighbours: f64) {
        let n = 3000;
        let (pos, vel, mass, entropy) = cloud(n);
        let tree0 = Tree::build(&pos, &mass, &vec![0.0; n], &[], 16);
        let params = DensityParams { neighbours, tolerance: 1e-13, max_iterations: 200, period: None };
        let all: Vec<usize> = (0..n).collect();
        let d = solve_density::<K>(&pos, &vel, &mass, n, &vec![0.1; n], &tree0, &all, &params).unwrap();
        let rho: Vec<f64> = d.iter().map(|x| x.rho).collect();
        let h: Vec<f64> = d.iter().map(|x| x.h).collect();
        let f: Vec<f64> = d.iter().map(|x| x.f_gradh).collect();
        let gamma: f64 = 5.0 / 3.0;
        let pressure: Vec<f64> = (0..n).map(|i| entropy[i] * rho[i].powf(gamma)).collect();
        let tree = Tree::build(&pos, &mass, &vec![0.0; n], &h, 16);
        let s = GasState {
            pos: &pos,
            vel: &vel,
            mass: &mass,
            rho: &rho,
            h: &h,
            pressure: &pressure,
            f_gradh: &f,
            period: None,
        };
        let rates = entropy_conservative_rates::<K>(&s, &tree, &all);
        let p_total: Vec3 = (0..n).map(|i| rates[i].acc * mass[i]).sum();
        let p_scale: f64 = (0..n).map(|i| rates[i].acc.norm() * mass[i]).sum();
        assert!(p_total.norm() < 1e-12 * p_scale, "{}: momentum rate {:.3e} of {p_scale:.3e}", K::NAME, p_total.norm());
        let dk: f64 = (0..n).map(|i| mass[i] * vel[i].dot(&rates[i].acc)).sum();
        let du: f64 = (0..n).map(|i| mass[i] * pressure[i] / (rho[i] * rho[i]) * rates[i].drho_dt).sum();
        let scale: f64 = (0..n).map(|i| (mass[i] * vel[i].dot(&rates[i].acc)).abs()).sum();
        assert!((dk + du).abs() < 1e-10 * scale, "{}: dK/dt {dk:.6e} + dU/dt {du:.6e} != 0", K::NAME);
        // the density rate equals the centred finite-difference rate of the h-solved density
        let dt = 1e-4;
        let rho_at = |t: f64| {
            let moved: Vec<Vec3> = (0..n).map(|i| pos[i] + vel[i] * t).collect();
            let tree1 = Tree::build(&moved, &mass, &vec![0.0; n], &[], 16);
            solve_density::<K>(&moved, &vel, &mass, n, &h, &tree1, &all, &params).unwrap()
        };
        let (ahead, behind) = (rho_at(dt), rho_at(-dt));
        for i in (0..n).step_by(101) {
            let fd = (ahead[i].rho - behind[i].rho) / (2.0 * dt);
            assert!(
                (fd - rates[i].drho_dt).abs() < 1e-3 * rates[i].drho_dt.abs().max(1.0),
                "{}: d rho/dt {} vs {fd}",
                K::NAME,
                rates[i].drho_dt
            );
        }
    }

    #[test]
    fn cubic_spline_conserves_momentum_and_energy() {
        check_conservation::<CubicSpline>(64.0);
    }

    #[test]
    fn wendland_conserves_momentum_and_energy() {
        check_conservation::<WendlandC2>(100.0);
    }
}
