//! Glass: a random periodic point set relaxed with the SPH machinery until the density is
//! nearly uniform and the points carry no lattice directions (White 1994's idea, here driven by
//! SPH pressure forces instead of reversed gravity).
//!
//! Each iteration computes SPH densities (grad-h, `hydro.neighbours` of the cubic spline) and
//! the pressure accelerations of an isothermal gas with c = 1 and P = rho, and moves every
//! point down its pressure gradient by dx = eta h^2 a (a damped, overrelaxed flow towards
//! uniform pressure), capped at `max_step` h.

use super::hydro::Tile;
use crate::error::Result;
use crate::kernel::CubicSpline;
use crate::math::Vec3;
use crate::physics::density::{solve_density, DensityParams};
use crate::physics::hydro_force::{hydro_rates, GasState, PressureForm, ViscosityForm};
use crate::tree::Tree;

/// Settings of the relaxation.
#[derive(Debug, Clone, Copy)]
pub struct GlassParams {
    /// Points per side (k^3 points in all).
    pub n_side: usize,
    /// Relaxation iterations.
    pub iterations: usize,
    /// Seed of the random start.
    pub seed: u64,
    /// Neighbour number of the cubic-spline density.
    pub neighbours: f64,
}

/// What the relaxation achieved: the relative density scatter before and after.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct GlassStats {
    pub scatter_initial: f64,
    pub scatter_final: f64,
    pub iterations: usize,
}

fn density_scatter(rho: &[f64]) -> f64 {
    let n = rho.len() as f64;
    let mean = rho.iter().sum::<f64>() / n;
    (rho.iter().map(|r| (r / mean - 1.0).powi(2)).sum::<f64>() / n).sqrt()
}

/// Relax k^3 random points in the periodic unit cube into a glass.
pub fn make_glass(params: &GlassParams) -> Result<(Tile, GlassStats)> {
    let k = params.n_side;
    let n = k * k * k;
    let mut rng = super::rng(params.seed)?;
    let mut pos: Vec<Vec3> = (0..n).map(|_| Vec3::new(rng.uniform(), rng.uniform(), rng.uniform())).collect();
    let mass = vec![1.0 / n as f64; n];
    let period = Some(Vec3::repeat(1.0));
    let dparams = DensityParams { neighbours: params.neighbours, tolerance: 1e-4, max_iterations: 200, period };
    let all: Vec<usize> = (0..n).collect();
    let zeros = vec![Vec3::zeros(); n];
    let mut h = vec![(3.0 * params.neighbours / (4.0 * std::f64::consts::PI * n as f64)).cbrt(); n];
    let (mut first, mut last) = (0.0, 0.0);
    for it in 0..=params.iterations {
        let tree = Tree::build(&pos, &mass, &vec![0.0; n], &h, 16);
        let d = solve_density::<CubicSpline>(&pos, &zeros, &mass, n, &h, &tree, &all, &dparams)?;
        let rho: Vec<f64> = d.iter().map(|x| x.rho).collect();
        h = d.iter().map(|x| x.h).collect();
        last = density_scatter(&rho);
        if it == 0 {
            first = last;
        }
        if it == params.iterations {
            break;
        }
        let f: Vec<f64> = d.iter().map(|x| x.f_gradh).collect();
        let ones = vec![1.0; n];
        let tree = Tree::build(&pos, &mass, &vec![0.0; n], &h, 16);
        let s = GasState {
            pos: &pos,
            vel: &zeros,
            mass: &mass,
            rho: &rho,
            h: &h,
            pressure: &rho,
            gas_pressure: &rho,
            f_gradh: &f,
            u: &ones,
            sound_speed: &ones,
            visc_alpha: &vec![0.0; n],
            time_bin: &[],
            active: &[],
            bin_dt: &[],
            conduction_alpha: 0.0,
            form: PressureForm::GradH,
            viscosity: ViscosityForm::SignalVelocity,
            period,
            shapes: None,
        };
        let rates = hydro_rates::<CubicSpline>(&s, &tree, &all);
        for i in 0..n {
            let mut dx = rates[i].acc * (0.1 * h[i] * h[i]);
            let cap = 0.05 * h[i];
            if dx.norm() > cap {
                dx *= cap / dx.norm();
            }
            pos[i] = (pos[i] + dx).map(|c| crate::math::wrap_periodic(c, 1.0));
        }
    }
    let stats = GlassStats { scatter_initial: first, scatter_final: last, iterations: params.iterations };
    Ok((Tile { points: pos }, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Relaxation lowers the density scatter of a random set several-fold.
    #[test]
    fn relaxation_makes_density_uniform() {
        let (tile, s) = make_glass(&GlassParams { n_side: 12, iterations: 40, seed: 3, neighbours: 64.0 }).unwrap();
        assert_eq!(tile.points.len(), 1728);
        println!("scatter {} -> {}", s.scatter_initial, s.scatter_final);
        assert!(s.scatter_initial > 0.1 && s.scatter_final < 0.25 * s.scatter_initial, "{s:?}");
        assert!(tile.points.iter().all(|x| (0..3).all(|k| (0.0..1.0).contains(&x[k]))));
    }
}
