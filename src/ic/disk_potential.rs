//! Potential of an axisymmetric density that is symmetric about the plane z = 0 (the stellar and
//! gas disks of `ic disk-galaxy`), by summing the potentials of circular rings.
//!
//! A ring of mass m and radius R' at height z' has the potential
//! Phi(R, z) = -(2 G m / pi) K(k) / sqrt((R + R')^2 + (z - z')^2), k^2 = 4 R R' / ((R + R')^2 + (z - z')^2),
//! with K the complete elliptic integral of the first kind (MacMillan 1930, The Theory of the
//! Potential, section 102). The density is cut into cells of a grid in (R, z) whose spacing grows
//! away from the axis and the plane, each cell a ring at its centre carrying the cell's mass
//! 2 pi R' rho(R', z') dR' dz' (and its mirror image below the plane). The potential is summed at
//! the grid's nodes, which lie half a cell from every ring, so the kernel's logarithmic
//! singularity is never hit; its gradient comes from finite differences on the nodes, and both
//! are interpolated bilinearly. Outside the grid the potential is the monopole -G M / r.
//!
//! K(m), m = k^2, is the polynomial approximation of Abramowitz & Stegun (1964, eq. 17.3.34,
//! |error| <= 2e-8), which a test checks against GSL's `gsl_sf_ellint_Kcomp`; another checks the
//! whole solver against the potential of a thin exponential disk (Freeman 1970, ApJ 160, 811).

use rayon::prelude::*;
use std::f64::consts::PI;

/// Complete elliptic integral of the first kind K(m) as a function of the complementary
/// parameter m1 = 1 - m = 1 - k^2 in (0, 1] (Abramowitz & Stegun 1964, eq. 17.3.34), which the
/// caller computes without cancellation near the logarithmic singularity at m1 = 0.
#[inline]
pub fn elliptic_k_of_complement(m1: f64) -> f64 {
    const A: [f64; 5] = [1.386_294_361_12, 0.096_663_442_59, 0.035_900_923_83, 0.037_425_637_13, 0.014_511_962_12];
    const B: [f64; 5] = [0.5, 0.124_985_935_97, 0.068_802_485_76, 0.033_283_553_46, 0.004_417_870_12];
    let m1 = m1.max(1e-300);
    let poly = |c: &[f64; 5]| c[0] + m1 * (c[1] + m1 * (c[2] + m1 * (c[3] + m1 * c[4])));
    poly(&A) - poly(&B) * m1.ln()
}

/// Potential at (R, z) of a ring of unit mass, radius `rr` and height `zz`, per G.
#[inline]
fn ring_potential(r: f64, z: f64, rr: f64, zz: f64) -> f64 {
    let dz2 = (z - zz) * (z - zz);
    let s2 = (r + rr) * (r + rr) + dz2;
    // 1 - k^2 = ((R - R')^2 + (z - z')^2) / s^2
    -2.0 / PI * elliptic_k_of_complement(((r - rr) * (r - rr) + dz2) / s2) / s2.sqrt()
}

/// Nodes x_k = scale (e^(k du) - 1), k = 0..n, from 0 to `max`: spacing `scale du` near 0,
/// growing geometrically beyond `scale`.
pub fn stretched_nodes(scale: f64, max: f64, n: usize) -> Vec<f64> {
    let du = (max / scale + 1.0).ln() / n as f64;
    (0..=n).map(|k| scale * ((k as f64 * du).exp() - 1.0)).collect()
}

/// The (R, z >= 0) grid of the solver.
#[derive(Debug, Clone)]
pub struct AxiGrid {
    /// Radii of the nodes, from 0.
    pub r: Vec<f64>,
    /// Heights of the nodes, from 0.
    pub z: Vec<f64>,
}

impl AxiGrid {
    /// `n_r` cells in R up to `r_max` (spacing `r_scale du` at the axis) and `n_z` in z up to
    /// `z_max` (spacing `z_scale dv` at the plane).
    pub fn new(r_scale: f64, r_max: f64, n_r: usize, z_scale: f64, z_max: f64, n_z: usize) -> Self {
        Self { r: stretched_nodes(r_scale, r_max, n_r), z: stretched_nodes(z_scale, z_max, n_z) }
    }
}

/// Cell of the increasing `nodes` that holds x and the fraction of the way across it; None
/// outside the nodes.
pub fn locate(nodes: &[f64], x: f64) -> Option<(usize, f64)> {
    let last = nodes.len() - 1;
    if !(x >= nodes[0] && x <= nodes[last]) {
        return None;
    }
    let k = nodes.partition_point(|&n| n <= x).clamp(1, last) - 1;
    Some((k, (x - nodes[k]) / (nodes[k + 1] - nodes[k])))
}

/// Bilinear interpolation at (x, y) of `values` given at the nodes `xs` x `ys` (entry
/// i * ys.len() + j); None outside.
pub fn bilinear(xs: &[f64], ys: &[f64], values: &[f64], x: f64, y: f64) -> Option<f64> {
    let (i, a) = locate(xs, x)?;
    let (j, b) = locate(ys, y)?;
    let ny = ys.len();
    let at = |di: usize, dj: usize| values[(i + di) * ny + j + dj];
    Some((1.0 - a) * ((1.0 - b) * at(0, 0) + b * at(0, 1)) + a * ((1.0 - b) * at(1, 0) + b * at(1, 1)))
}

/// The potential and its gradient of one density on an `AxiGrid`.
#[derive(Debug, Clone)]
pub struct AxiPotential {
    grid: AxiGrid,
    /// Phi at node (i, j) in entry i * n_z + j [internal velocity^2].
    phi: Vec<f64>,
    /// d Phi / d R and d Phi / d z at the nodes.
    dphi_dr: Vec<f64>,
    dphi_dz: Vec<f64>,
    /// Total mass of the cells (both sides of the plane) [internal mass].
    mass: f64,
    g: f64,
}

impl AxiPotential {
    /// Sum the rings of `density(R, z)` (z >= 0, mirrored below the plane) with gravitational
    /// constant `g`.
    pub fn solve(grid: AxiGrid, g: f64, density: &(dyn Fn(f64, f64) -> f64 + Sync)) -> Self {
        let rings = Self::rings(&grid, density);
        let mass = 2.0 * rings.iter().map(|r| r.2).sum::<f64>();
        let nz = grid.z.len();
        let phi: Vec<f64> = (0..grid.r.len() * nz)
            .into_par_iter()
            .map(|k| {
                let (r, z) = (grid.r[k / nz], grid.z[k % nz]);
                g * rings
                    .iter()
                    .map(|&(rr, zz, m)| m * (ring_potential(r, z, rr, zz) + ring_potential(r, z, rr, -zz)))
                    .sum::<f64>()
            })
            .collect();
        let (dphi_dr, dphi_dz) = gradients(&grid, &phi);
        Self { grid, phi, dphi_dr, dphi_dz, mass, g }
    }

    /// (R', z', mass) of every cell above the plane with mass.
    fn rings(grid: &AxiGrid, density: &(dyn Fn(f64, f64) -> f64 + Sync)) -> Vec<(f64, f64, f64)> {
        let mut out = Vec::new();
        for rw in grid.r.windows(2) {
            let rr = 0.5 * (rw[0] + rw[1]);
            for zw in grid.z.windows(2) {
                let zz = 0.5 * (zw[0] + zw[1]);
                let m = 2.0 * PI * rr * density(rr, zz) * (rw[1] - rw[0]) * (zw[1] - zw[0]);
                if m > 0.0 {
                    out.push((rr, zz, m));
                }
            }
        }
        out
    }

    /// Mass of the density on the grid [internal mass].
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Phi(R, z) [internal velocity^2].
    pub fn potential(&self, r: f64, z: f64) -> f64 {
        self.interpolate(&self.phi, r, z).unwrap_or_else(|| -self.g * self.mass / (r * r + z * z).sqrt())
    }

    /// (d Phi / d R, d Phi / d z) at (R, z), z of either sign.
    pub fn gradient(&self, r: f64, z: f64) -> (f64, f64) {
        let (dr, dz) = (self.interpolate(&self.dphi_dr, r, z), self.interpolate(&self.dphi_dz, r, z));
        match (dr, dz) {
            (Some(dr), Some(dz)) => (dr, dz * z.signum()),
            _ => {
                let r3 = (r * r + z * z).powf(1.5);
                (self.g * self.mass * r / r3, self.g * self.mass * z / r3)
            }
        }
    }

    /// Bilinear interpolation of node values `v` at (R, |z|); None outside the grid.
    fn interpolate(&self, v: &[f64], r: f64, z: f64) -> Option<f64> {
        bilinear(&self.grid.r, &self.grid.z, v, r, z.abs())
    }
}

/// d Phi / d R and d Phi / d z at the nodes: three-point differences for unequal spacing inside,
/// one-sided at the outer edges, and 0 on the axis (d/dR) and in the plane (d/dz) by symmetry.
fn gradients(grid: &AxiGrid, phi: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (nr, nz) = (grid.r.len(), grid.z.len());
    let at = |i: usize, j: usize| phi[i * nz + j];
    let derivative = |x: &[f64], f: &dyn Fn(usize) -> f64, k: usize| -> f64 {
        let n = x.len();
        if k == 0 {
            0.0
        } else if k == n - 1 {
            (f(k) - f(k - 1)) / (x[k] - x[k - 1])
        } else {
            let (h0, h1) = (x[k] - x[k - 1], x[k + 1] - x[k]);
            (f(k + 1) * h0 * h0 - f(k - 1) * h1 * h1 + f(k) * (h1 * h1 - h0 * h0)) / (h0 * h1 * (h0 + h1))
        }
    };
    let mut dr = vec![0.0; nr * nz];
    let mut dz = vec![0.0; nr * nz];
    for i in 0..nr {
        for j in 0..nz {
            dr[i * nz + j] = derivative(&grid.r, &|k| at(k, j), i);
            dz[i * nz + j] = derivative(&grid.z, &|k| at(i, k), j);
        }
    }
    (dr, dz)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The polynomial K agrees with GSL's to its stated accuracy for 1 - k^2 from 1 down to
    /// 1e-8 (below, 1 - k^2 itself loses digits when GSL is given k).
    #[test]
    fn elliptic_k_matches_gsl() {
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let m1 = 10f64.powf(-8.0 * k as f64 / 1999.0);
            let exact = rgsl::elliptic::legendre::complete::ellint_Kcomp((1.0 - m1).sqrt(), rgsl::Mode::PrecDouble);
            worst = worst.max((elliptic_k_of_complement(m1) - exact).abs() / exact);
        }
        assert!(worst < 2e-8, "worst relative error {worst:e}");
    }

    /// A thin exponential disk, Sigma = Sigma_0 exp(-R / R_d) (here a sech^2 layer of scale
    /// height 0.002 R_d): potential and circular speed in the plane within 1% of Freeman's
    /// Phi = -pi G Sigma_0 R [I0(y) K1(y) - I1(y) K0(y)] and
    /// v_c^2 = 4 pi G Sigma_0 R_d y^2 [I0(y) K0(y) - I1(y) K1(y)], y = R / (2 R_d)
    /// (Freeman 1970, eqs. 10 and 11; Binney & Tremaine 2008, section 2.6.1), from 0.1 to 8 R_d;
    /// and the monopole far away.
    #[test]
    fn thin_exponential_disk_matches_freeman() {
        let (rd, z0, g, sigma0) = (1.0, 0.002, 1.0, 1.0 / (2.0 * PI));
        let density = |r: f64, z: f64| sigma0 * (-r / rd).exp() / (2.0 * z0) / (z / z0).cosh().powi(2);
        let grid = AxiGrid::new(0.5 * rd, 60.0 * rd, 160, z0, 30.0 * rd, 90);
        let pot = AxiPotential::solve(grid, g, &density);
        let m_total = 2.0 * PI * sigma0 * rd * rd;
        assert!((pot.mass() / m_total - 1.0).abs() < 2e-3, "mass {} vs {m_total}", pot.mass());
        let (mut worst_phi, mut worst_vc): (f64, f64) = (0.0, 0.0);
        for k in 0..80 {
            let r = 0.1 * rd * (80.0f64).powf(k as f64 / 79.0);
            let y = r / (2.0 * rd);
            use rgsl::bessel::{I0, I1, K0, K1};
            let phi = -PI * g * sigma0 * r * (I0(y) * K1(y) - I1(y) * K0(y));
            let vc2 = 4.0 * PI * g * sigma0 * rd * y * y * (I0(y) * K0(y) - I1(y) * K1(y));
            worst_phi = worst_phi.max((pot.potential(r, 0.0) / phi - 1.0).abs());
            let vc2_grid = r * pot.gradient(r, 0.0).0;
            worst_vc = worst_vc.max(((vc2_grid / vc2).sqrt() - 1.0).abs());
        }
        println!("Freeman disk: worst |dPhi/Phi| {worst_phi:.2e}, worst |dv_c/v_c| {worst_vc:.2e}");
        assert!(worst_phi < 0.01 && worst_vc < 0.01, "phi {worst_phi:e}, v_c {worst_vc:e}");
        // far away: a point mass
        let far = pot.potential(100.0 * rd, 30.0 * rd);
        let mono = -g * pot.mass() / (100.0f64.powi(2) + 30.0f64.powi(2)).sqrt();
        assert!((far / mono - 1.0).abs() < 1e-3);
    }
}
