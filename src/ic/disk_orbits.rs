//! Stationary radial phases for the stars of a disk: each star keeps the planar integrals of
//! motion its Gaussian draw gave it (energy E = v_R^2 / 2 + Phi_eff(R) and angular momentum
//! L = R v_phi, with Phi_eff = Phi(R, 0) + L^2 / (2 R^2) the effective potential of the
//! midplane) and is put at a point of its radial orbit drawn uniformly in time, i.e. with
//! probability dt = dR / |v_R| between pericentre and apocentre.
//!
//! Why: a distribution that depends on the phase-space coordinates only through integrals of
//! motion is stationary (Jeans' theorem; Binney & Tremaine 2008, section 4.2). Local Gaussian
//! velocity draws (the Jeans-equation moments of SDH05 / MakeNewDisk) are not: where the disk
//! is warm, stars on eccentric orbits from the hot inner disk are missing from the outer
//! annuli at t = 0 and arrive there within one epicycle, so sigma_phi^2 of an annulus at 2 R_d
//! jumps by half and its rms height by 8% in 50 Myr (measured, a galaxy in a fixed halo). That
//! is phase mixing, which this does before the run instead of during it. The vertical motion
//! is not touched here: the caller draws v_z at the star's new radius.
//!
//! The time along the orbit is the quadrature of dt = A sin(theta) dtheta / |v_R| with R =
//! R_m - A cos(theta) (R_m, A the mean and half-range of peri- and apocentre), whose integrand
//! stays finite at the turning points.

use crate::ic::disk_potential::bilinear;

/// Nodes of the midplane potential table (log-spaced).
const TABLE_NODES: usize = 4000;
/// Quadrature points in theta over half a radial period.
const THETA_POINTS: usize = 256;

/// The midplane potential Phi(R, 0) tabulated on log-spaced radii, linear in between.
pub struct MidplanePotential {
    ln_r: Vec<f64>,
    phi: Vec<f64>,
}

/// A star's position on its radial orbit: radius, radial and azimuthal velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarState {
    pub r: f64,
    pub v_r: f64,
    pub v_phi: f64,
}

impl MidplanePotential {
    /// Table of `phi(R)` over [r_min, r_max].
    pub fn new(phi: impl Fn(f64) -> f64, r_min: f64, r_max: f64) -> Self {
        let (lo, hi) = (r_min.ln(), r_max.ln());
        let ln_r: Vec<f64> = (0..TABLE_NODES).map(|i| lo + (hi - lo) * i as f64 / (TABLE_NODES - 1) as f64).collect();
        let phi = ln_r.iter().map(|&x| phi(x.exp())).collect();
        Self { ln_r, phi }
    }

    fn r_min(&self) -> f64 {
        self.ln_r[0].exp()
    }

    fn r_max(&self) -> f64 {
        self.ln_r[TABLE_NODES - 1].exp()
    }

    /// Phi(R, 0), linear in ln R between nodes; the innermost value inside the table.
    pub fn at(&self, r: f64) -> f64 {
        let x = r.max(self.r_min()).ln();
        let i = self.ln_r.partition_point(|&v| v <= x).clamp(1, TABLE_NODES - 1);
        let w = ((x - self.ln_r[i - 1]) / (self.ln_r[i] - self.ln_r[i - 1])).min(1.0);
        self.phi[i - 1] + w * (self.phi[i] - self.phi[i - 1])
    }

    /// Effective potential Phi(R) + L^2 / (2 R^2).
    fn effective(&self, r: f64, l: f64) -> f64 {
        self.at(r) + 0.5 * l * l / (r * r)
    }

    /// Pericentre and apocentre of the orbit of energy `e` and angular momentum `l` through
    /// `r` (where Phi_eff(r) <= e), by bisection; None when the apocentre lies beyond the table
    /// (an orbit that leaves the disk is left as it is).
    pub fn turning_points(&self, e: f64, l: f64, r: f64) -> Option<(f64, f64)> {
        let free = |x: f64| e - self.effective(x, l);
        let bisect = |mut inside: f64, mut outside: f64| {
            for _ in 0..80 {
                let mid = 0.5 * (inside + outside);
                if free(mid) >= 0.0 {
                    inside = mid;
                } else {
                    outside = mid;
                }
            }
            0.5 * (inside + outside)
        };
        let peri = if free(self.r_min()) >= 0.0 { self.r_min() } else { bisect(r, self.r_min()) };
        let mut out = r;
        while free(out) >= 0.0 {
            out *= 1.5;
            if out > self.r_max() {
                return None;
            }
        }
        Some((peri, bisect(r, out)))
    }

    /// The star at `s` moved to the point of its own radial orbit where the fraction `u` in
    /// [0, 1) of half a radial period has elapsed since pericentre, moving outwards when
    /// `outward` (else inwards); E and L are kept. Unchanged when the orbit leaves the table.
    pub fn phase(&self, s: PlanarState, u: f64, outward: bool) -> PlanarState {
        let l = s.r * s.v_phi;
        let e = 0.5 * s.v_r * s.v_r + self.effective(s.r, l);
        let Some((peri, apo)) = self.turning_points(e, l, s.r) else {
            return s;
        };
        let r = time_uniform_point(peri, apo, u, |x| e - self.effective(x, l));
        let v_r = (2.0 * (e - self.effective(r, l))).max(0.0).sqrt();
        PlanarState { r, v_r: if outward { v_r } else { -v_r }, v_phi: l / r }
    }

    /// Radius of the circular orbit of angular momentum |l|: R with R^3 dPhi/dR = l^2 (the
    /// guiding radius), by bisection on the table.
    pub fn guiding_radius(&self, l: f64) -> f64 {
        let lc2 = |r: f64| {
            let h = 1e-4 * r;
            r * r * r * (self.at(r + h) - self.at(r - h)) / (2.0 * h)
        };
        let (mut lo, mut hi) = (self.r_min(), self.r_max());
        if lc2(lo) >= l * l {
            return lo;
        }
        for _ in 0..80 {
            let mid = (lo * hi).sqrt();
            if lc2(mid) < l * l {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (lo * hi).sqrt()
    }
}

/// The point of a one-dimensional oscillation between the turning points `lo` and `hi` at
/// the fraction `u` of the time from `lo` to `hi`, where `free(x)` = E - V(x) is the kinetic
/// energy per unit mass: dt = dx / sqrt(2 free) integrated in x = m - a cos(theta) (midpoint
/// rule over `THETA_POINTS`), inverted linearly.
fn time_uniform_point(lo: f64, hi: f64, u: f64, free: impl Fn(f64) -> f64) -> f64 {
    let (mid, half) = (0.5 * (hi + lo), 0.5 * (hi - lo));
    let point = |theta: f64| mid - half * theta.cos();
    let d_theta = std::f64::consts::PI / THETA_POINTS as f64;
    let mut time = Vec::with_capacity(THETA_POINTS + 1);
    time.push(0.0);
    for k in 0..THETA_POINTS {
        let theta = (k as f64 + 0.5) * d_theta;
        let speed = (2.0 * free(point(theta))).max(0.0).sqrt();
        let dt = if speed > 0.0 { half * theta.sin() / speed * d_theta } else { 0.0 };
        time.push(time[k] + dt);
    }
    let target = u * time[THETA_POINTS];
    let k = time.partition_point(|&t| t <= target).clamp(1, THETA_POINTS);
    let w = (target - time[k - 1]) / (time[k] - time[k - 1]).max(f64::MIN_POSITIVE);
    point((k as f64 - 1.0 + w) * d_theta)
}

/// Vertical oscillations in an axisymmetric potential, for moving a star radially at fixed
/// vertical action J_z = (1 / pi) int sqrt(2 [E_z - Phi_z(R, z)]) dz over -z_max..z_max
/// (adiabatic invariance while the star's radius changes slowly against its vertical period;
/// Binney & Tremaine 2008, section 3.6): Phi_z(R, z) = Phi(R, z) - Phi(R, 0) and J_z(R,
/// z_max) tabulated on (R, z_max) nodes, bilinear in between.
pub struct VerticalOrbits {
    r: Vec<f64>,
    z: Vec<f64>,
    /// Phi_z(R_i, z_j), row-major in R.
    phi: Vec<f64>,
    /// J_z(R_i, z_max = z_j).
    action: Vec<f64>,
}

impl VerticalOrbits {
    /// Tables of `phi_z(R, z)` (zero in the plane, rising with |z|) on the nodes `r` and `z`
    /// (increasing, z[0] = 0).
    pub fn new(phi_z: impl Fn(f64, f64) -> f64, r: Vec<f64>, z: Vec<f64>) -> Self {
        let nz = z.len();
        let mut phi = Vec::with_capacity(r.len() * nz);
        let mut action = Vec::with_capacity(r.len() * nz);
        for &rr in &r {
            let row: Vec<f64> = z.iter().map(|&zz| phi_z(rr, zz)).collect();
            for (j, &z_max) in z.iter().enumerate() {
                action.push(vertical_action(z_max, |x| row[j] - phi_z(rr, x)));
            }
            phi.extend(row);
        }
        Self { r, z, phi, action }
    }

    /// `v` on the nodes at (R, z), bilinear; points outside the tables are clamped onto them.
    fn bilinear(&self, v: &[f64], r: f64, z: f64) -> f64 {
        let clamp = |x: f64, nodes: &[f64]| x.clamp(nodes[0], nodes[nodes.len() - 1]);
        bilinear(&self.r, &self.z, v, clamp(r, &self.r), clamp(z, &self.z)).unwrap_or(0.0)
    }

    /// Phi_z(R, |z|).
    pub fn potential(&self, r: f64, z: f64) -> f64 {
        self.bilinear(&self.phi, r, z.abs())
    }

    /// J_z of the orbit at R whose turning point is `z_max`.
    pub fn action(&self, r: f64, z_max: f64) -> f64 {
        self.bilinear(&self.action, r, z_max)
    }

    /// The largest z node: orbits reaching beyond are left alone.
    pub fn z_top(&self) -> f64 {
        self.z[self.z.len() - 1]
    }

    /// Turning point at R of the orbit of vertical energy `e` (bisection on Phi_z).
    fn turning_point(&self, r: f64, e: f64) -> Option<f64> {
        crate::math::bisect_increasing(|z| self.potential(r, z), e, 0.0, self.z_top())
    }

    /// Turning point at R of the orbit of action `j` (bisection on J_z).
    fn turning_point_of_action(&self, r: f64, j: f64) -> Option<f64> {
        crate::math::bisect_increasing(|z| self.action(r, z), j, 0.0, self.z_top())
    }

    /// The vertical state (z, v_z) at `r_from` carried to `r_to` at fixed J_z, at the
    /// fraction `u` of its half period from -z_max (moving up when `upward`). None when the
    /// orbit reaches beyond the table.
    pub fn transport(&self, r_from: f64, z: f64, v_z: f64, r_to: f64, u: f64, upward: bool) -> Option<(f64, f64)> {
        let e = 0.5 * v_z * v_z + self.potential(r_from, z);
        let j = self.action(r_from, self.turning_point(r_from, e)?);
        let z_max = self.turning_point_of_action(r_to, j)?;
        let e_to = self.potential(r_to, z_max);
        let z_new = time_uniform_point(-z_max, z_max, u, |x| e_to - self.potential(r_to, x));
        let speed = (2.0 * (e_to - self.potential(r_to, z_new))).max(0.0).sqrt();
        Some((z_new, if upward { speed } else { -speed }))
    }
}

/// J = (1 / pi) int_{-z_max}^{z_max} sqrt(2 free(z)) dz of a symmetric oscillation, with z =
/// -z_max cos(theta) (midpoint rule).
fn vertical_action(z_max: f64, free: impl Fn(f64) -> f64) -> f64 {
    let d_theta = std::f64::consts::PI / THETA_POINTS as f64;
    let mut s = 0.0;
    for k in 0..THETA_POINTS {
        let theta = (k as f64 + 0.5) * d_theta;
        s += (2.0 * free(z_max * theta.cos())).max(0.0).sqrt() * z_max * theta.sin() * d_theta;
    }
    s / std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The potential of the test: a cored logarithmic halo (Binney & Tremaine 2008, eq. 2.71
    /// in the plane), v_0 = 1, core 0.5.
    fn log_potential(r: f64) -> f64 {
        0.5 * (0.25 + r * r).ln()
    }

    fn log_force(r: f64) -> f64 {
        -r / (0.25 + r * r)
    }

    /// An eccentric orbit (v_phi half of circular): the radii the phase sampling gives are
    /// distributed as the radii a leapfrog integration of the same orbit visits at equal time
    /// steps (the exact twin), histogram bins within 1.5% of the mass; E and L are kept.
    #[test]
    fn phases_are_distributed_as_time_along_the_orbit() {
        let pot = MidplanePotential::new(log_potential, 1e-4, 1e3);
        let start = PlanarState { r: 2.0, v_r: 0.3, v_phi: 0.5 };
        let l = start.r * start.v_phi;
        let energy = |s: &PlanarState| 0.5 * (s.v_r * s.v_r + s.v_phi * s.v_phi) + log_potential(s.r);
        let e_planar = 0.5 * start.v_r * start.v_r + pot.effective(start.r, l);
        let (peri, apo) = pot.turning_points(e_planar, l, start.r).unwrap();
        assert!(peri < 1.0 && apo > 2.0, "an eccentric orbit: {peri}..{apo}");
        let bins = 20;
        let bin = |r: f64| (((r - peri) / (apo - peri) * bins as f64).max(0.0) as usize).min(bins - 1);
        let mut sampled = vec![0.0; bins];
        let n = 200_000;
        for k in 0..n {
            let s = pot.phase(start, (k as f64 + 0.5) / n as f64, k % 2 == 0);
            assert!((energy(&s) - energy(&start)).abs() < 1e-6, "energy kept");
            assert!((s.r * s.v_phi - l).abs() < 1e-12, "angular momentum kept");
            sampled[bin(s.r)] += 1.0 / n as f64;
        }
        // leapfrog of the radial equation R'' = -dPhi/dR + L^2 / R^3 over many radial periods
        let accel = |r: f64| log_force(r) + l * l / (r * r * r);
        let (mut r, mut v, dt) = (start.r, start.v_r, 1e-3);
        let mut visited = vec![0.0; bins];
        let steps = 2_000_000;
        for _ in 0..steps {
            v += 0.5 * dt * accel(r);
            r += dt * v;
            v += 0.5 * dt * accel(r);
            visited[bin(r)] += 1.0 / steps as f64;
        }
        for b in 0..bins {
            let tol = 0.015 * visited[b].max(0.02);
            assert!((sampled[b] - visited[b]).abs() < tol, "bin {b}: {} vs {}", sampled[b], visited[b]);
        }
    }

    /// A circular orbit stays where it is; an orbit that leaves the table is left alone.
    #[test]
    fn circular_and_escaping_orbits() {
        let pot = MidplanePotential::new(log_potential, 1e-4, 1e2);
        let v_c = (2.0 * -log_force(2.0)).sqrt();
        let circ = PlanarState { r: 2.0, v_r: 0.0, v_phi: v_c };
        let s = pot.phase(circ, 0.37, true);
        assert!((s.r - 2.0).abs() < 1e-3, "circular orbit moved to {}", s.r);
        let fast = PlanarState { r: 2.0, v_r: 10.0, v_phi: 0.0 };
        assert_eq!(pot.phase(fast, 0.5, true), fast);
    }

    /// Vertical orbits of the isothermal sheet Phi_z = 2 s^2(R) ln cosh(z / z_0) on the
    /// tables' nodes, for the transport tests: s(R) = 1 / R.
    fn sheet() -> (VerticalOrbits, impl Fn(f64, f64) -> f64) {
        let phi = |r: f64, z: f64| 2.0 / (r * r) * (z / 0.3).cosh().ln();
        let rs: Vec<f64> = (0..200).map(|i| 0.5 + 4.0 * i as f64 / 199.0).collect();
        let zs: Vec<f64> = std::iter::once(0.0).chain((0..300).map(|i| 1e-3 * 1.03f64.powi(i))).collect();
        (VerticalOrbits::new(phi, rs, zs), phi)
    }

    /// In a harmonic layer Phi_z = nu(R)^2 z^2 / 2 the action is E / nu: a star carried from
    /// nu = 2 to nu = 4 ends with twice the vertical energy, and its amplitude sqrt(2 E) / nu.
    #[test]
    fn harmonic_transport_keeps_e_over_nu() {
        let nu = |r: f64| 1.0 + r;
        let rs: Vec<f64> = (0..50).map(|i| 0.5 + 3.0 * i as f64 / 49.0).collect();
        let zs: Vec<f64> = (0..2000).map(|i| 2.0 * i as f64 / 1999.0).collect();
        let v = VerticalOrbits::new(|r, z| 0.5 * nu(r).powi(2) * z * z, rs, zs);
        let (z, v_z) = (0.5, 0.3);
        let e = 0.5 * v_z * v_z + 0.5 * 4.0 * z * z;
        let want = e / 2.0 * 4.0;
        for u in [0.1, 0.5, 0.9] {
            let (z2, v2) = v.transport(1.0, z, v_z, 3.0, u, u > 0.4).unwrap();
            let e2 = 0.5 * v2 * v2 + 0.5 * 16.0 * z2 * z2;
            assert!((e2 / want - 1.0).abs() < 2e-3, "E after transport {e2}, want {want}");
            assert!(z2.abs() <= (2.0 * want).sqrt() / 4.0 * 1.001);
        }
    }

    /// The exact twin of `transport`: a leapfrog of z'' = -dPhi_z/dz while R changes slowly
    /// (over 200 vertical periods) from 1 to 2 in the isothermal sheet ends with the vertical
    /// energy the table's fixed-J_z transport gives, within 1%, from low and high orbits.
    #[test]
    fn transport_matches_a_slow_leapfrog() {
        let (v, phi) = sheet();
        for (z, v_z) in [(0.1, 0.5), (0.2, 2.0), (0.9, 0.0)] {
            let e0 = 0.5 * v_z * v_z + phi(1.0, z);
            let (z_end, vz_end) = v.transport(1.0, z, v_z, 2.0, 0.3, true).unwrap();
            let e_table = 0.5 * vz_end * vz_end + phi(2.0, z_end);
            let (r_of, t_end, dt) = (|t: f64, t_end: f64| 1.0 + t / t_end, 400.0, 2e-4);
            let force = |r: f64, z: f64| -2.0 / (r * r) * (z / 0.3).tanh() / 0.3;
            let (mut zz, mut vv, mut t) = (z, v_z, 0.0);
            while t < t_end {
                vv += 0.5 * dt * force(r_of(t, t_end), zz);
                zz += dt * vv;
                t += dt;
                vv += 0.5 * dt * force(r_of(t, t_end), zz);
            }
            let e_leapfrog = 0.5 * vv * vv + phi(2.0, zz);
            println!("start ({z}, {v_z}) E {e0:.4}: table {e_table:.5}, leapfrog {e_leapfrog:.5}");
            assert!((e_table / e_leapfrog - 1.0).abs() < 0.01, "table {e_table} vs leapfrog {e_leapfrog}");
        }
    }
}
