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
//!
//! Artificial viscosity in the signal-velocity form of Monaghan (1997) as in the lecture notes:
//! Pi_ij = -(alpha / 2) (c_i + c_j - 3 w_ij) w_ij / rho_ij for approaching pairs
//! (w_ij = v_ij . r_ij / |r_ij| < 0, rho_ij = (rho_i + rho_j) / 2), with alpha the mean of the
//! pair's alphas, each times its Balsara (1995) factor F = |div v| / (|div v| + |curl v| +
//! 1e-4 c / h); the viscous acceleration -sum_j m_j Pi_ij grad_i Wbar_ij with
//! Wbar = [W(h_i) + W(h_j)] / 2 and the heating du_i/dt = 1/2 sum_j m_j Pi_ij v_ij . grad_i
//! Wbar_ij, which together conserve energy.
//! (Groundwork for the SPH issue: conduction and the two other formulations join it there,
//! and a pipeline stage drives it.)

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
    /// Sound speed.
    pub sound_speed: &'a [f64],
    /// Viscosity coefficient alpha times the Balsara factor of each particle.
    pub visc_alpha: &'a [f64],
    pub period: Option<f64>,
}

/// Balsara (1995) shear limiter F = |div v| / (|div v| + |curl v| + 1e-4 c / h).
pub fn balsara(div_v: f64, curl_v: Vec3, c: f64, h: f64) -> f64 {
    div_v.abs() / (div_v.abs() + curl_v.norm() + 1e-4 * c / h)
}

/// Rates of one particle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HydroRates {
    /// Acceleration (pressure and viscosity).
    pub acc: Vec3,
    /// d rho / dt from the grad-h continuity equation.
    pub drho_dt: f64,
    /// Viscous heating du/dt (>= 0).
    pub du_visc: f64,
    /// Largest signal velocity with a neighbour, max_j (c_i + c_j - 3 min(w_ij, 0)).
    pub v_sig: f64,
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
    let mut out = HydroRates { v_sig: 2.0 * s.sound_speed[i], ..HydroRates::default() };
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
        let v_ij = s.vel[i] - s.vel[j];
        out.drho_dt += s.mass[j] * v_ij.dot(&grad_i);
        let w = v_ij.dot(&e);
        let v_sig = s.sound_speed[i] + s.sound_speed[j] - 3.0 * w.min(0.0);
        out.v_sig = out.v_sig.max(v_sig);
        if w < 0.0 {
            let alpha = 0.5 * (s.visc_alpha[i] + s.visc_alpha[j]);
            let pi_ij = -0.5 * alpha * v_sig * w / (0.5 * (s.rho[i] + s.rho[j]));
            let grad_bar = (grad_i + grad_j) * 0.5;
            out.acc -= grad_bar * (s.mass[j] * pi_ij);
            out.du_visc += 0.5 * s.mass[j] * pi_ij * v_ij.dot(&grad_bar);
        }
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
    fn check_conservation<K: Kernel>(neighbours: f64, alpha: f64) {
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
        let c: Vec<f64> = (0..n).map(|i| (gamma * pressure[i] / rho[i]).sqrt()).collect();
        let visc: Vec<f64> = (0..n).map(|i| alpha * balsara(d[i].div_v, d[i].curl_v, c[i], h[i])).collect();
        let s = GasState {
            pos: &pos,
            vel: &vel,
            mass: &mass,
            rho: &rho,
            h: &h,
            pressure: &pressure,
            f_gradh: &f,
            sound_speed: &c,
            visc_alpha: &visc,
            period: None,
        };
        let rates = entropy_conservative_rates::<K>(&s, &tree, &all);
        let p_total: Vec3 = (0..n).map(|i| rates[i].acc * mass[i]).sum();
        let p_scale: f64 = (0..n).map(|i| rates[i].acc.norm() * mass[i]).sum();
        assert!(p_total.norm() < 1e-12 * p_scale, "{}: momentum rate {:.3e} of {p_scale:.3e}", K::NAME, p_total.norm());
        let dk: f64 = (0..n).map(|i| mass[i] * vel[i].dot(&rates[i].acc)).sum();
        let du: f64 =
            (0..n).map(|i| mass[i] * (pressure[i] / (rho[i] * rho[i]) * rates[i].drho_dt + rates[i].du_visc)).sum();
        assert!(rates.iter().all(|r| r.du_visc >= 0.0 && r.v_sig > 0.0), "viscosity only heats");
        if alpha > 0.0 {
            assert!(rates.iter().any(|r| r.du_visc > 0.0), "the random velocities must trigger viscosity");
        }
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
        check_conservation::<CubicSpline>(64.0, 0.0);
        check_conservation::<CubicSpline>(64.0, 1.0);
    }

    #[test]
    fn wendland_conserves_momentum_and_energy() {
        check_conservation::<WendlandC2>(100.0, 0.0);
        check_conservation::<WendlandC2>(100.0, 1.0);
    }
}
