//! `galforge analyze galaxy SNAPSHOT... [--plot DIR] [--json] [--t-cold K]`: disk-galaxy runs
//! (a live dark-matter halo, PartType1, and gas, PartType0, that cools into a rotating disk)
//! in galactic units (kpc, 1e10 Msun, km/s; G from [`crate::units::Units::galactic`]).
//!
//! Per snapshot, in the frame of the galaxy:
//! - the centre is the shrinking-sphere centre of the dark matter (of all particles when there
//!   is none; Power et al. 2003, MNRAS 338, 14, sec. 2.3), its velocity the mass-weighted mean
//!   velocity of all particles within `r_disk` of it, and the disk axis the direction of the
//!   total angular momentum of the cold gas within `r_disk` (the z axis when there is none);
//!   cylindrical R, phi, z are taken about that axis;
//! - cold gas: T < `t_cold` within `r_cold` of the centre (gas beyond, e.g. the outermost
//!   particles of a truncated halo whose hydrostatic temperature falls below `t_cold`, is hot
//!   gas for these sums), and hot gas mass; the disk = cold gas with R < `r_disk` and
//!   |z| < `z_disk`; the disk's exponential scale length from a least-squares fit of
//!   ln Sigma(R) ([`fit_scale_length`]), its rms and median |z| ([`scale_height`]);
//! - the specific angular momentum of the cold gas and of the same particles (by ParticleIDs) in
//!   the first snapshot given, whose ratio measures the angular-momentum loss of the gas that
//!   cooled (Kaufmann et al. 2007, MNRAS 375, 53, sec. 4; Navarro & Steinmetz 1997, ApJ 478, 13);
//! - v_rot / sigma of the disk ([`rotation_support`]);
//! - circular velocity sqrt(G M(<r) / r) of all mass, dark matter and gas on log-spaced radii,
//!   and spherical profiles of gas density, mass-weighted temperature and dark-matter density.
//!
//! With `--plot DIR`: kernel-weighted gas surface-density and temperature maps face-on and
//! edge-on ([`project_surface_density`]), the rotation curve and profiles, and quantities over
//! time when several snapshots are given. Everything below the reader works on plain arrays
//! ([`GalaxySnapshot`]) so it can be called from Rust without HDF5.

use super::cooling_halo::weighted_median;
use crate::analysis::clumps::{dense_clumps, Clumps};
use crate::analysis::plot::{ColorScale, Colormap, Figure, Map, Panel, Series, BLACK, BLUE, GREEN, ORANGE, RED};
use crate::error::{Result, SimError};
use crate::io::ics::{open_hdf5, read_particles};
use crate::kernel::{CubicSpline, Kernel};
use crate::math::Vec3;
use crate::units::{Units, K_BOLTZMANN_CGS, M_PROTON_CGS};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Default temperature below which gas is cold [K].
pub const DEFAULT_T_COLD: f64 = 3e4;
/// Default outer cylindrical radius of the disk region [kpc].
pub const DEFAULT_R_DISK: f64 = 30.0;
/// Default radius within which cold gas is counted [kpc].
pub const DEFAULT_R_COLD: f64 = 100.0;
/// Default half-thickness of the disk region [kpc].
pub const DEFAULT_Z_DISK: f64 = 5.0;
/// Default inner radius of the scale-length fit [kpc] (a few softening lengths of a typical run).
pub const DEFAULT_FIT_R_MIN: f64 = 1.0;
/// Mean molecular weight of fully ionised primordial gas (X = 0.76), used when a snapshot has no
/// Temperature field.
pub const MU_IONISED: f64 = 0.59;
/// Adiabatic index used with [`MU_IONISED`].
pub const GAMMA_MONATOMIC: f64 = 5.0 / 3.0;
/// Annuli in the scale-length fit.
pub const FIT_BINS: usize = 16;
/// Equal-count radial bins of the velocity dispersion.
pub const KINEMATIC_BINS: usize = 10;
/// Points of the rotation curve and bins of the radial profiles.
pub const PROFILE_POINTS: usize = 24;

/// Gas particles as plain arrays in the simulation frame (Header/Shift removed).
#[derive(Debug, Clone, Default)]
pub struct GalaxyGas {
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub mass: Vec<f64>,
    /// Kernel support radius; may be empty (then no maps can be drawn).
    pub h: Vec<f64>,
    /// Temperature [K].
    pub temperature: Vec<f64>,
    pub id: Vec<u64>,
}

/// Collisionless (dark-matter) particles as plain arrays.
#[derive(Debug, Clone, Default)]
pub struct DarkMatter {
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub mass: Vec<f64>,
}

/// One snapshot's particles and time.
#[derive(Debug, Clone, Default)]
pub struct GalaxySnapshot {
    /// Snapshot file (empty when built in Rust).
    pub file: String,
    pub time: f64,
    pub gas: GalaxyGas,
    pub dm: DarkMatter,
    /// Where the temperatures came from.
    pub temperature_source: String,
}

impl GalaxySnapshot {
    /// Check that there is gas and every array has one entry per particle (h may be empty).
    pub fn check(&self) -> Result<()> {
        let g = &self.gas;
        let n = g.pos.len();
        if n == 0 {
            return Err(SimError::Usage("no gas particles (/PartType0 is empty or missing)".into()));
        }
        let lens = [("Velocities", g.vel.len()), ("Masses", g.mass.len()), ("Temperature", g.temperature.len())];
        let lens = lens.into_iter().chain([("ParticleIDs", g.id.len())]);
        for (name, l) in lens {
            if l != n {
                return Err(SimError::Usage(format!("/PartType0/{name} has {l} entries for {n} gas particles")));
            }
        }
        if !g.h.is_empty() && g.h.len() != n {
            return Err(SimError::Usage(format!("/PartType0/SmoothingLength has {} entries for {n}", g.h.len())));
        }
        let d = &self.dm;
        if d.vel.len() != d.pos.len() || d.mass.len() != d.pos.len() {
            return Err(SimError::Usage("/PartType1: Coordinates, Velocities and Masses differ in length".into()));
        }
        if let Some(k) = g.temperature.iter().position(|t| !t.is_finite()) {
            return Err(SimError::Usage(format!("/PartType0/Temperature[{k}] = {}: must be finite", g.temperature[k])));
        }
        Ok(())
    }
}

/// Definitions of the disk and of cold gas.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct GalaxyOptions {
    /// Gas below this temperature is cold [K]...
    pub t_cold: f64,
    /// ... within this distance of the centre [kpc].
    pub r_cold: f64,
    /// The disk region is R < r_disk [kpc] (also the sphere of the centre velocity and axis).
    pub r_disk: f64,
    /// ... and |z| < z_disk [kpc].
    pub z_disk: f64,
    /// Inner radius of the scale-length fit [kpc].
    pub fit_r_min: f64,
    /// Gravitational constant [kpc (km/s)^2 / 1e10 Msun].
    pub g: f64,
}

impl Default for GalaxyOptions {
    fn default() -> Self {
        Self {
            t_cold: DEFAULT_T_COLD,
            r_cold: DEFAULT_R_COLD,
            r_disk: DEFAULT_R_DISK,
            z_disk: DEFAULT_Z_DISK,
            fit_r_min: DEFAULT_FIT_R_MIN,
            g: Units::galactic().g_internal,
        }
    }
}

/// Centre, velocity and orientation of the galaxy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiskFrame {
    pub centre: Vec3,
    pub velocity: Vec3,
    /// Unit vector of the disk axis (the frame's z).
    pub axis: Vec3,
    /// Unit vectors of the frame's x and y (in the disk plane).
    pub e_x: Vec3,
    pub e_y: Vec3,
    /// True when the axis is the cold gas's angular momentum, false when it is the z axis.
    pub axis_from_cold_gas: bool,
}

impl DiskFrame {
    /// A frame with the given centre, velocity and axis (normalised here).
    pub fn new(centre: Vec3, velocity: Vec3, axis: Vec3, axis_from_cold_gas: bool) -> Self {
        let axis = axis.normalize();
        let reference = if axis.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
        let e_x = (reference - axis * reference.dot(&axis)).normalize();
        let e_y = axis.cross(&e_x);
        Self { centre, velocity, axis, e_x, e_y, axis_from_cold_gas }
    }

    /// Position in the disk frame (x, y in the plane, z along the axis).
    pub fn position(&self, p: Vec3) -> Vec3 {
        let d = p - self.centre;
        Vec3::new(d.dot(&self.e_x), d.dot(&self.e_y), d.dot(&self.axis))
    }

    /// Velocity in the disk frame, relative to the centre's velocity.
    pub fn velocity_of(&self, v: Vec3) -> Vec3 {
        let d = v - self.velocity;
        Vec3::new(d.dot(&self.e_x), d.dot(&self.e_y), d.dot(&self.axis))
    }

    /// (R, v_R, v_phi, v_z, z) of a particle.
    pub fn cylindrical(&self, p: Vec3, v: Vec3) -> (f64, f64, f64, f64, f64) {
        let (x, u) = (self.position(p), self.velocity_of(v));
        let r = x.x.hypot(x.y);
        let (c, s) = if r > 0.0 { (x.x / r, x.y / r) } else { (1.0, 0.0) };
        (r, u.x * c + u.y * s, -u.x * s + u.y * c, u.z, x.z)
    }
}

/// Mass-weighted centre of mass of the particles `idx` (None when their mass is zero).
fn centre_of_mass(pos: &[Vec3], mass: &[f64], idx: &[usize]) -> Option<Vec3> {
    let (mut s, mut m) = (Vec3::zeros(), 0.0);
    for &i in idx {
        s += pos[i] * mass[i];
        m += mass[i];
    }
    (m > 0.0).then(|| s / m)
}

/// Shrinking-sphere centre (Power et al. 2003, MNRAS 338, 14, sec. 2.3): start from the centre
/// of mass of all particles and the radius holding all of them; repeatedly shrink the radius by
/// 2.5 % and recentre on the centre of mass of the particles inside, until fewer than
/// max(1 % of the particles, min(1000, 10 %)) remain. None without particles.
pub fn shrinking_sphere_centre(pos: &[Vec3], mass: &[f64]) -> Option<Vec3> {
    let n = pos.len().min(mass.len());
    let mut idx: Vec<usize> = (0..n).collect();
    let mut c = centre_of_mass(pos, mass, &idx)?;
    let n_stop = (n as f64 * 0.01).ceil().max((n as f64 * 0.1).ceil().min(1000.0)).max(1.0) as usize;
    let mut r = idx.iter().map(|&i| (pos[i] - c).norm()).fold(0.0, f64::max);
    while idx.len() > n_stop && r > 0.0 {
        r *= 0.975;
        let inside: Vec<usize> = idx.iter().copied().filter(|&i| (pos[i] - c).norm() < r).collect();
        if inside.len() < n_stop {
            break;
        }
        c = centre_of_mass(pos, mass, &inside).unwrap_or(c);
        idx = inside;
    }
    Some(c)
}

/// Total angular momentum sum m (r - c) x (v - v_c) and mass of the particles `select`s.
pub fn angular_momentum(
    pos: &[Vec3],
    vel: &[Vec3],
    mass: &[f64],
    centre: Vec3,
    velocity: Vec3,
    select: impl Fn(usize) -> bool,
) -> (Vec3, f64) {
    let (mut l, mut m) = (Vec3::zeros(), 0.0);
    for i in (0..pos.len()).filter(|&i| select(i)) {
        l += mass[i] * (pos[i] - centre).cross(&(vel[i] - velocity));
        m += mass[i];
    }
    (l, m)
}

/// The frame of [`DiskFrame`]: shrinking-sphere centre of the dark matter (of all particles
/// without dark matter); velocity = mass-weighted mean velocity of all particles within
/// `r_disk` of it (zero when none); axis = direction of the angular momentum of the cold gas
/// within `r_disk` (the z axis when there is none or it vanishes).
pub fn disk_frame(s: &GalaxySnapshot, o: &GalaxyOptions) -> DiskFrame {
    let (g, d) = (&s.gas, &s.dm);
    let centre = if d.pos.is_empty() {
        shrinking_sphere_centre(&g.pos, &g.mass)
    } else {
        shrinking_sphere_centre(&d.pos, &d.mass)
    }
    .unwrap_or_else(Vec3::zeros);
    let (mut p, mut m) = (Vec3::zeros(), 0.0);
    for (pos, vel, mass) in [(&g.pos, &g.vel, &g.mass), (&d.pos, &d.vel, &d.mass)] {
        for i in (0..pos.len()).filter(|&i| (pos[i] - centre).norm() < o.r_disk) {
            p += vel[i] * mass[i];
            m += mass[i];
        }
    }
    let velocity = if m > 0.0 { p / m } else { Vec3::zeros() };
    let cold = |i: usize| g.temperature[i] < o.t_cold && (g.pos[i] - centre).norm() < o.r_disk;
    let (l, _) = angular_momentum(&g.pos, &g.vel, &g.mass, centre, velocity, cold);
    if l.norm() > 0.0 && l.norm().is_finite() {
        DiskFrame::new(centre, velocity, l, true)
    } else {
        DiskFrame::new(centre, velocity, Vec3::z(), false)
    }
}

/// Least-squares exponential fit of a surface-density profile.
#[derive(Debug, Clone, Serialize)]
pub struct ScaleFit {
    /// Scale length R_d of Sigma = Sigma_0 exp(-R / R_d) [kpc].
    pub r_d: f64,
    /// Central surface density Sigma_0 of the fit [1e10 Msun / kpc^2].
    pub sigma_0: f64,
    /// Fitted radial range [kpc].
    pub r_min: f64,
    pub r_max: f64,
    /// Annuli with particles that entered the fit.
    pub bins: usize,
}

/// Smallest value at which the cumulative mass of (value, mass) pairs reaches `q` of the total.
pub fn weighted_quantile(mut v: Vec<(f64, f64)>, q: f64) -> Option<f64> {
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|p| p.1).sum();
    if v.is_empty() || !(total > 0.0) {
        return None;
    }
    let mut cum = 0.0;
    for (x, m) in &v {
        cum += m;
        if cum >= q * total * (1.0 - 1e-12) {
            return Some(*x);
        }
    }
    v.last().map(|p| p.0)
}

/// Exponential scale length of a face-on disk from cylindrical radii `r` and masses `m`:
/// Sigma_k = M_k / (pi (R_k+1^2 - R_k^2)) in [`FIT_BINS`] equal annuli between `r_min` and the
/// radius enclosing 90 % of the mass, then a least-squares fit of ln Sigma_k = ln Sigma_0 -
/// R_k / R_d at the annulus mid-radii, each annulus weighted by its particle count (the inverse
/// Poisson variance of ln Sigma). None when the range is empty or the profile does not fall.
pub fn fit_scale_length(r: &[f64], m: &[f64], r_min: f64) -> Option<ScaleFit> {
    let r_max = weighted_quantile(r.iter().copied().zip(m.iter().copied()).collect(), 0.9)?;
    if !(r_max > r_min * 1.5) {
        return None;
    }
    let width = (r_max - r_min) / FIT_BINS as f64;
    let (mut mass, mut count) = (vec![0.0; FIT_BINS], vec![0usize; FIT_BINS]);
    for (ri, mi) in r.iter().zip(m) {
        if *ri >= r_min && *ri < r_max {
            let k = (((ri - r_min) / width) as usize).min(FIT_BINS - 1);
            mass[k] += mi;
            count[k] += 1;
        }
    }
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy, mut bins) = (0.0, 0.0, 0.0, 0.0, 0.0, 0);
    for k in (0..FIT_BINS).filter(|&k| count[k] > 0) {
        let (a, b) = (r_min + k as f64 * width, r_min + (k + 1) as f64 * width);
        let sigma = mass[k] / (std::f64::consts::PI * (b * b - a * a));
        let (x, y, w) = (0.5 * (a + b), sigma.ln(), count[k] as f64);
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
        bins += 1;
    }
    let det = sw * sxx - sx * sx;
    if bins < 3 || !(det > 0.0) {
        return None;
    }
    let slope = (sw * sxy - sx * sy) / det;
    let intercept = (sy - slope * sx) / sw;
    (slope < 0.0).then(|| ScaleFit { r_d: -1.0 / slope, sigma_0: intercept.exp(), r_min, r_max, bins })
}

/// Mass-weighted rms |z| = (sum m z^2 / sum m)^(1/2) and median |z|.
pub fn scale_height(z: &[f64], m: &[f64]) -> Option<(f64, f64)> {
    let mt: f64 = m.iter().sum();
    if !(mt > 0.0) {
        return None;
    }
    let rms = (z.iter().zip(m).map(|(z, m)| m * z * z).sum::<f64>() / mt).sqrt();
    let med = weighted_median(z.iter().map(|z| z.abs()).zip(m.iter().copied()).collect())?;
    Some((rms, med))
}

/// Rotational support of a disk.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RotationSupport {
    /// Mass-weighted mean v_phi [km/s].
    pub v_rot: f64,
    /// One-dimensional velocity dispersion [km/s] (see [`rotation_support`]).
    pub sigma: f64,
    /// v_rot / sigma.
    pub v_over_sigma: f64,
}

/// v_rot / sigma of disk particles with cylindrical radius `r`, velocities (v_R, v_phi, v_z)
/// and masses `m`. v_rot = sum m v_phi / sum m. The particles are sorted by R into
/// [`KINEMATIC_BINS`] bins of equal count; in each, the mass-weighted variances of v_R, v_phi
/// and v_z about the bin's mass-weighted means are taken, so that neither the rise of the
/// rotation curve nor radial streaming counts as dispersion; sigma^2 is the mass-weighted mean
/// over bins of (var v_R + var v_phi + var v_z) / 3, i.e. the one-dimensional dispersion of an
/// isotropic velocity ellipsoid. None with fewer than 2 particles per bin.
pub fn rotation_support(r: &[f64], v: &[[f64; 3]], m: &[f64]) -> Option<RotationSupport> {
    let n = r.len();
    let bins = KINEMATIC_BINS.min(n / 2);
    if bins == 0 {
        return None;
    }
    let mt: f64 = m.iter().sum();
    let v_rot = v.iter().zip(m).map(|(v, m)| m * v[1]).sum::<f64>() / mt;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| r[a].total_cmp(&r[b]));
    let (mut var_sum, mut m_sum) = (0.0, 0.0);
    for b in 0..bins {
        let part = &order[b * n / bins..(b + 1) * n / bins];
        let mb: f64 = part.iter().map(|&i| m[i]).sum();
        let var: f64 = (0..3)
            .map(|c| {
                let mean = part.iter().map(|&i| m[i] * v[i][c]).sum::<f64>() / mb;
                part.iter().map(|&i| m[i] * (v[i][c] - mean).powi(2)).sum::<f64>() / mb
            })
            .sum();
        var_sum += mb * var / 3.0;
        m_sum += mb;
    }
    let sigma = (var_sum / m_sum).sqrt();
    (mt > 0.0 && sigma > 0.0).then_some(RotationSupport { v_rot, sigma, v_over_sigma: v_rot / sigma })
}

/// One point of the rotation curve.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RotationPoint {
    /// Spherical radius [kpc].
    pub r: f64,
    /// sqrt(G M(<r) / r) of all mass, of the dark matter and of the gas [km/s].
    pub v_total: f64,
    pub v_dm: f64,
    pub v_gas: f64,
}

/// One spherical shell of the radial profiles.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ProfileBin {
    pub r_lo: f64,
    pub r_hi: f64,
    /// Geometric mid-radius sqrt(r_lo r_hi) [kpc].
    pub r: f64,
    /// Gas density [1e10 Msun / kpc^3].
    pub rho_gas: f64,
    /// Mass-weighted gas temperature [K] (null for an empty shell).
    pub t_gas: Option<f64>,
    /// Dark-matter density [1e10 Msun / kpc^3].
    pub rho_dm: f64,
}

/// `n` radii log-spaced from `lo` to `hi` inclusive.
pub fn log_radii(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n).map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64)).collect()
}

/// Mass inside each radius of `radii` (sorted ascending) of particles at distances `d`.
fn enclosed(d: &[f64], m: &[f64], radii: &[f64]) -> Vec<f64> {
    let mut pairs: Vec<(f64, f64)> = d.iter().copied().zip(m.iter().copied()).collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut cum = Vec::with_capacity(pairs.len() + 1);
    cum.push(0.0);
    for p in &pairs {
        cum.push(cum.last().copied().unwrap_or(0.0) + p.1);
    }
    radii.iter().map(|r| cum[pairs.partition_point(|p| p.0 < *r)]).collect()
}

/// Circular velocities sqrt(G M(<r) / r) at `radii` about `centre`.
pub fn rotation_curve(s: &GalaxySnapshot, centre: Vec3, radii: &[f64], g: f64) -> Vec<RotationPoint> {
    let dist = |p: &[Vec3]| p.iter().map(|x| (x - centre).norm()).collect::<Vec<_>>();
    let m_gas = enclosed(&dist(&s.gas.pos), &s.gas.mass, radii);
    let m_dm = enclosed(&dist(&s.dm.pos), &s.dm.mass, radii);
    let v = |m: f64, r: f64| (g * m / r).sqrt();
    radii
        .iter()
        .enumerate()
        .map(|(k, &r)| RotationPoint {
            r,
            v_total: v(m_gas[k] + m_dm[k], r),
            v_dm: v(m_dm[k], r),
            v_gas: v(m_gas[k], r),
        })
        .collect()
}

/// Spherical shells between consecutive `edges` about `centre`.
pub fn radial_profiles(s: &GalaxySnapshot, centre: Vec3, edges: &[f64]) -> Vec<ProfileBin> {
    let nb = edges.len().saturating_sub(1);
    let shell = |r: f64| (edges.partition_point(|e| *e <= r)).checked_sub(1).filter(|k| *k < nb);
    let (mut mg, mut mt, mut md) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
    for (i, x) in s.gas.pos.iter().enumerate() {
        if let Some(k) = shell((x - centre).norm()) {
            mg[k] += s.gas.mass[i];
            mt[k] += s.gas.mass[i] * s.gas.temperature[i];
        }
    }
    for (x, m) in s.dm.pos.iter().zip(&s.dm.mass) {
        if let Some(k) = shell((x - centre).norm()) {
            md[k] += m;
        }
    }
    (0..nb)
        .map(|k| {
            let (a, b) = (edges[k], edges[k + 1]);
            let vol = 4.0 / 3.0 * std::f64::consts::PI * (b * b * b - a * a * a);
            ProfileBin {
                r_lo: a,
                r_hi: b,
                r: (a * b).sqrt(),
                rho_gas: mg[k] / vol,
                t_gas: (mg[k] > 0.0).then(|| mt[k] / mg[k]),
                rho_dm: md[k] / vol,
            }
        })
        .collect()
}

/// Positions, velocities and masses of the first snapshot's gas by ParticleID, in its own frame,
/// for the angular momentum the cold gas had then.
pub struct InitialGas {
    index: HashMap<u64, usize>,
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    mass: Vec<f64>,
    frame: DiskFrame,
    /// File of the first snapshot.
    pub file: String,
}

impl InitialGas {
    /// Index the gas of the first snapshot (analysed in `frame`).
    pub fn new(s: &GalaxySnapshot, frame: DiskFrame) -> Self {
        let index = s.gas.id.iter().enumerate().map(|(i, id)| (*id, i)).collect();
        Self {
            index,
            pos: s.gas.pos.clone(),
            vel: s.gas.vel.clone(),
            mass: s.gas.mass.clone(),
            frame,
            file: s.file.clone(),
        }
    }

    /// |sum m r x v| / sum m of the particles `ids` then (about that snapshot's centre and
    /// velocity), and how many of them were found.
    pub fn specific_j(&self, ids: impl Iterator<Item = u64>) -> (Option<f64>, usize) {
        let (mut l, mut m, mut n) = (Vec3::zeros(), 0.0, 0usize);
        for i in ids.filter_map(|id| self.index.get(&id).copied()) {
            l += self.mass[i] * (self.pos[i] - self.frame.centre).cross(&(self.vel[i] - self.frame.velocity));
            m += self.mass[i];
            n += 1;
        }
        ((m > 0.0).then(|| l.norm() / m), n)
    }
}

/// The figures of one snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct GalaxyRow {
    pub file: String,
    pub time: f64,
    pub centre: [f64; 3],
    pub centre_velocity: [f64; 3],
    /// Unit vector of the disk axis in the simulation frame.
    pub axis: [f64; 3],
    /// "cold gas angular momentum" or "z axis (no cold gas)".
    pub axis_source: String,
    pub n_gas: usize,
    pub n_dm: usize,
    pub n_cold: usize,
    pub gas_mass: f64,
    pub cold_mass: f64,
    pub hot_mass: f64,
    pub cold_fraction: f64,
    pub n_disk: usize,
    /// Cold gas with R < r_disk and |z| < z_disk [1e10 Msun].
    pub disk_mass: f64,
    pub scale_length: Option<ScaleFit>,
    /// Mass-weighted rms and median |z| of the disk gas [kpc].
    pub rms_z: Option<f64>,
    pub median_z: Option<f64>,
    /// |sum m r x v| / sum m of all cold gas [kpc km/s].
    pub j_cold: Option<f64>,
    /// The same of these particles in the first snapshot given.
    pub j_cold_initial: Option<f64>,
    /// j_cold / j_cold_initial (1 = no angular-momentum loss).
    pub j_ratio: Option<f64>,
    /// Cold particles found in the first snapshot by ParticleIDs.
    pub n_matched: usize,
    pub rotation: Option<RotationSupport>,
    /// Fragments of the cold gas: friends-of-friends groups of its densest particles
    /// (`clumps::dense_clumps`; none without smoothing lengths).
    pub clumps: Clumps,
    pub rotation_curve: Vec<RotationPoint>,
    pub profiles: Vec<ProfileBin>,
}

/// All snapshots, in the order given.
#[derive(Debug, Clone, Serialize)]
pub struct GalaxyResult {
    pub options: GalaxyOptions,
    /// Where the gas temperatures came from (per snapshot if they differ).
    pub temperature_source: String,
    pub rows: Vec<GalaxyRow>,
    pub note: String,
}

/// Analyse one snapshot; `initial` is the first snapshot's gas (None: this is the first).
pub fn analyze_snapshot(s: &GalaxySnapshot, o: &GalaxyOptions, initial: Option<&InitialGas>) -> Result<GalaxyRow> {
    s.check()?;
    let frame = disk_frame(s, o);
    let g = &s.gas;
    let is_cold = |i: usize| g.temperature[i] < o.t_cold && (g.pos[i] - frame.centre).norm() < o.r_cold;
    let cold: Vec<usize> = (0..g.pos.len()).filter(|&i| is_cold(i)).collect();
    let gas_mass: f64 = g.mass.iter().sum();
    // + 0.0: the sum of no terms is -0.0
    let cold_mass: f64 = cold.iter().map(|&i| g.mass[i]).sum::<f64>() + 0.0;
    let (mut r, mut z, mut m, mut v) = (vec![], vec![], vec![], vec![]);
    for &i in &cold {
        let (ri, vr, vphi, vz, zi) = frame.cylindrical(g.pos[i], g.vel[i]);
        if ri < o.r_disk && zi.abs() < o.z_disk {
            r.push(ri);
            z.push(zi);
            m.push(g.mass[i]);
            v.push([vr, vphi, vz]);
        }
    }
    let (l, mc) = angular_momentum(&g.pos, &g.vel, &g.mass, frame.centre, frame.velocity, is_cold);
    let j_cold = (mc > 0.0).then(|| l.norm() / mc);
    let own;
    let initial = match initial {
        Some(i) => i,
        None => {
            own = InitialGas::new(s, frame);
            &own
        }
    };
    let (j0, n_matched) = initial.specific_j(cold.iter().map(|&i| g.id[i]));
    let height = scale_height(&z, &m);
    let radii = log_radii(0.5, 2.0 * o.r_disk, PROFILE_POINTS);
    let edges = log_radii(0.5, 2.0 * o.r_disk, PROFILE_POINTS + 1);
    let v3 = |x: Vec3| [x.x, x.y, x.z];
    Ok(GalaxyRow {
        file: s.file.clone(),
        time: s.time,
        centre: v3(frame.centre),
        centre_velocity: v3(frame.velocity),
        axis: v3(frame.axis),
        axis_source: if frame.axis_from_cold_gas { "cold gas angular momentum" } else { "z axis (no cold gas)" }.into(),
        n_gas: g.pos.len(),
        n_dm: s.dm.pos.len(),
        n_cold: cold.len(),
        gas_mass,
        cold_mass,
        hot_mass: gas_mass - cold_mass,
        cold_fraction: cold_mass / gas_mass,
        n_disk: r.len(),
        disk_mass: m.iter().sum::<f64>() + 0.0,
        scale_length: fit_scale_length(&r, &m, o.fit_r_min),
        rms_z: height.map(|h| h.0),
        median_z: height.map(|h| h.1),
        j_cold,
        j_cold_initial: j0,
        j_ratio: j_cold.zip(j0).and_then(|(a, b)| (b > 0.0).then(|| a / b)),
        n_matched,
        rotation: rotation_support(&r, &v, &m),
        clumps: dense_clumps(&g.pos, &g.h, &g.mass, &cold),
        rotation_curve: rotation_curve(s, frame.centre, &radii, o.g),
        profiles: radial_profiles(s, frame.centre, &edges),
    })
}

fn note(o: &GalaxyOptions) -> String {
    format!(
        "centre: shrinking sphere of the dark matter (Power et al. 2003); cold gas: T < {:e} K within r = {} kpc; \
         axis: angular momentum of cold gas within r = {} kpc; disk: cold gas with R < {} kpc, |z| < {} kpc; R_d: least-squares fit of ln Sigma(R) in {} annuli \
         from R = {} kpc to the radius enclosing 90% of the disk mass; v/sigma: mean v_phi over the 1-D dispersion in {} \
         equal-count R bins; j_ratio: j of the cold gas over j of the same particles in the first snapshot (Kaufmann et al. \
         2007); units kpc, 1e10 Msun, km/s",
        o.t_cold, o.r_cold, o.r_disk, o.r_disk, o.z_disk, FIT_BINS, o.fit_r_min, KINEMATIC_BINS
    )
}

/// Analyse snapshots given as arrays; the first is the reference of the angular-momentum loss.
pub fn analyze_galaxy(snaps: &[GalaxySnapshot], o: &GalaxyOptions) -> Result<GalaxyResult> {
    let first = snaps.first().ok_or_else(|| SimError::Usage("analyze galaxy: no snapshot".into()))?;
    first.check()?;
    let initial = InitialGas::new(first, disk_frame(first, o));
    let rows = snaps.iter().map(|s| analyze_snapshot(s, o, Some(&initial))).collect::<Result<Vec<_>>>()?;
    Ok(GalaxyResult { options: *o, temperature_source: temperature_sources(snaps.iter()), rows, note: note(o) })
}

fn temperature_sources<'a>(snaps: impl Iterator<Item = &'a GalaxySnapshot>) -> String {
    let mut v: Vec<String> = Vec::new();
    for s in snaps {
        if !v.contains(&s.temperature_source) {
            v.push(s.temperature_source.clone());
        }
    }
    v.join("; ")
}

// ---------------------------------------------------------------------------------------------
// Reading snapshots

/// Temperature [K] of gas with specific energy `u` [(km/s)^2]: T = (gamma - 1) mu m_p u / k_B
/// with gamma = 5/3 and mu = 0.59 (fully ionised primordial gas).
pub fn temperature_from_u(u: f64, velocity_cm_s: f64) -> f64 {
    (GAMMA_MONATOMIC - 1.0) * MU_IONISED * M_PROTON_CGS * u * velocity_cm_s * velocity_cm_s / K_BOLTZMANN_CGS
}

/// Check that /Units (when present) is the galactic system, which the defaults and G assume.
fn check_units(file: &hdf5::File, path: &Path) -> Result<()> {
    let Ok(g) = file.group("Units") else { return Ok(()) };
    let gal = Units::galactic();
    for (name, want) in [
        ("UnitLength_in_cm", gal.length_cm),
        ("UnitMass_in_g", gal.mass_g),
        ("UnitVelocity_in_cm_per_s", gal.velocity_cm_s),
    ] {
        if let Ok(v) = g.attr(name).and_then(|a| a.read_scalar::<f64>()) {
            if !((v - want).abs() <= 1e-6 * want) {
                return Err(SimError::input(
                    path,
                    format!(
                        "Units/{name} = {v:e}: analyze galaxy needs galactic units (kpc, 1e10 Msun, km/s: {want:e})"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Read a snapshot: gas Coordinates (minus Header/Shift), Velocities, Masses, ParticleIDs,
/// SmoothingLength (optional) and Temperature, or T from InternalEnergy by
/// [`temperature_from_u`] when there is no Temperature field; dark matter from PartType1.
pub fn read_galaxy_snapshot(path: &Path) -> Result<GalaxySnapshot> {
    let loaded = read_particles(path)?;
    let p = loaded.particles;
    let n = p.n_gas;
    if n == 0 {
        return Err(SimError::input(path, "no gas particles (/PartType0 is empty or missing)"));
    }
    let file = open_hdf5(path)?;
    check_units(&file, path)?;
    let (temperature, source) = if file.dataset("PartType0/Temperature").is_ok() {
        (super::cooling_halo::read_temperature(path, n)?, "PartType0/Temperature".to_string())
    } else {
        if p.gas.u.len() != n || file.dataset("PartType0/InternalEnergy").is_err() {
            return Err(SimError::input(
                path,
                "/PartType0/Temperature and /PartType0/InternalEnergy: datasets missing",
            ));
        }
        let t = p.gas.u.iter().map(|u| temperature_from_u(*u, Units::galactic().velocity_cm_s)).collect();
        (t, "InternalEnergy with gamma = 5/3, mu = 0.59 (no Temperature field)".to_string())
    };
    // the reader keeps the gas's SmoothingLength when dark matter follows (Gas::extend)
    let h = p.gas.h;
    let mut all = p.all;
    let (dm_pos, dm_vel, dm_mass) = (all.pos.split_off(n), all.vel.split_off(n), all.mass.split_off(n));
    all.id.truncate(n);
    Ok(GalaxySnapshot {
        file: path.display().to_string(),
        time: loaded.header.time,
        gas: GalaxyGas { pos: all.pos, vel: all.vel, mass: all.mass, h, temperature, id: all.id },
        dm: DarkMatter { pos: dm_pos, vel: dm_vel, mass: dm_mass },
        temperature_source: source,
    })
}

/// Attach the file name to an error about a snapshot's contents.
fn in_file(path: &Path, e: SimError) -> SimError {
    match e {
        SimError::Usage(msg) => SimError::input(path, msg),
        other => other,
    }
}

/// Analyse snapshot files one at a time (only the first one's gas is kept for the angular
/// momentum reference); `each` sees every snapshot with its row (for figures).
pub fn analyze_galaxy_files(
    paths: &[PathBuf],
    o: &GalaxyOptions,
    mut each: impl FnMut(&GalaxySnapshot, &GalaxyRow) -> Result<()>,
) -> Result<GalaxyResult> {
    let mut initial: Option<InitialGas> = None;
    let (mut rows, mut sources) = (Vec::new(), Vec::<String>::new());
    for path in paths {
        let s = read_galaxy_snapshot(path)?;
        s.check().map_err(|e| in_file(path, e))?;
        let init = initial.get_or_insert_with(|| InitialGas::new(&s, disk_frame(&s, o)));
        let row = analyze_snapshot(&s, o, Some(init)).map_err(|e| in_file(path, e))?;
        each(&s, &row)?;
        if !sources.contains(&s.temperature_source) {
            sources.push(s.temperature_source.clone());
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(SimError::Usage("analyze galaxy: expected one or more snapshots, got none".into()));
    }
    Ok(GalaxyResult { options: *o, temperature_source: sources.join("; "), rows, note: note(o) })
}

/// Cold-gas figures of one snapshot, for studies over many runs (e.g. overcooling).
#[derive(Debug, Clone, Serialize)]
pub struct ColdGasPoint {
    pub file: String,
    pub time: f64,
    pub cold_mass: f64,
    pub cold_fraction: f64,
    /// Specific angular momentum of the cold gas [kpc km/s].
    pub j_cold: Option<f64>,
    /// j_cold over the same particles' j in the first file.
    pub j_ratio: Option<f64>,
}

/// Cold fraction and cold-gas angular momentum of each snapshot file (the first is the
/// reference of j_ratio), with default disk definitions and cold below `t_cold` [K].
pub fn cold_gas_history(paths: &[PathBuf], t_cold: f64) -> Result<Vec<ColdGasPoint>> {
    let o = GalaxyOptions { t_cold, ..Default::default() };
    let r = analyze_galaxy_files(paths, &o, |_, _| Ok(()))?;
    Ok(r.rows
        .into_iter()
        .map(|x| ColdGasPoint {
            file: x.file,
            time: x.time,
            cold_mass: x.cold_mass,
            cold_fraction: x.cold_fraction,
            j_cold: x.j_cold,
            j_ratio: x.j_ratio,
        })
        .collect())
}

// ---------------------------------------------------------------------------------------------
// Kernel-weighted projection

/// A regular grid of square pixels: `nx` x `ny` pixels of side `pixel`, lower-left corner
/// (x0, y0); pixel (i, j) is `values[j * nx + i]`, row 0 at the bottom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapGrid {
    pub x0: f64,
    pub y0: f64,
    pub nx: usize,
    pub ny: usize,
    pub pixel: f64,
}

impl MapGrid {
    /// A grid centred on the origin, `nx` x `ny` pixels of side `pixel`.
    pub fn centred(nx: usize, ny: usize, pixel: f64) -> Self {
        Self { x0: -0.5 * nx as f64 * pixel, y0: -0.5 * ny as f64 * pixel, nx, ny, pixel }
    }

    /// [x_min, x_max, y_min, y_max].
    pub fn extent(&self) -> [f64; 4] {
        [self.x0, self.x0 + self.nx as f64 * self.pixel, self.y0, self.y0 + self.ny as f64 * self.pixel]
    }
}

/// Points of the projected-kernel table on q = R / h in [0, 1].
const F_TABLE: usize = 1025;

/// z-integral of the 3D cubic spline through the kernel at projected q = R / h, in units of
/// h^-2: 2 int_0^sqrt(1-q^2) w(sqrt(q^2 + s^2)) ds, by composite Simpson's rule split at the
/// kink of w at 1/2 (`n` intervals per piece).
fn projected_w_direct(q: f64, n: usize) -> f64 {
    if q >= 1.0 {
        return 0.0;
    }
    let s_max = (1.0 - q * q).sqrt();
    let s_kink = if q < 0.5 { (0.25 - q * q).sqrt() } else { 0.0 };
    let f = |s: f64| CubicSpline::w((q * q + s * s).sqrt());
    2.0 * (crate::math::simpson(f, 0.0, s_kink, n) + crate::math::simpson(f, s_kink, s_max, n))
}

/// The projected cubic spline f(q) on [`F_TABLE`] points, computed once and normalised so that
/// 2 pi int_0^1 f(q) q dq = 1 (the 2D integral of F(R, h) = f(R / h) / h^2 is one).
fn projected_table() -> &'static [f64] {
    static TABLE: OnceLock<Vec<f64>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let dq = 1.0 / (F_TABLE - 1) as f64;
        let mut t: Vec<f64> = (0..F_TABLE).map(|k| projected_w_direct(k as f64 * dq, 200)).collect();
        // 2 pi int f q dq by Simpson on the table (odd number of points)
        let mut sum = 0.0;
        for (k, f) in t.iter().enumerate() {
            let w = if k == 0 || k == F_TABLE - 1 {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            sum += w * f * k as f64 * dq;
        }
        let norm = 2.0 * std::f64::consts::PI * sum * dq / 3.0;
        for f in &mut t {
            *f /= norm;
        }
        t
    })
}

/// Projected kernel f(q) (h^-2 units) by linear interpolation in the table; 0 for q >= 1.
pub fn projected_kernel(q: f64) -> f64 {
    if !(q < 1.0) {
        return 0.0;
    }
    let t = projected_table();
    let x = q.max(0.0) * (F_TABLE - 1) as f64;
    let k = (x as usize).min(F_TABLE - 2);
    let a = x - k as f64;
    t[k] * (1.0 - a) + t[k + 1] * a
}

/// Sub-samples per pixel side for a kernel of support `h` on pixels of side `dx`.
fn samples_per_side(h: f64, dx: f64) -> usize {
    let r = h / dx;
    if r >= 8.0 {
        1
    } else if r >= 4.0 {
        2
    } else if r >= 2.0 {
        4
    } else {
        8
    }
}

/// Pixel index ranges (possibly outside the grid) that the support of a particle at `x` with
/// support radius `h` touches.
fn footprint(x: [f64; 2], h: f64, g: &MapGrid) -> (std::ops::Range<i64>, std::ops::Range<i64>) {
    let dx = g.pixel;
    let i0 = ((x[0] - h - g.x0) / dx).floor() as i64;
    let i1 = ((x[0] + h - g.x0) / dx).floor() as i64 + 1;
    let j0 = ((x[1] - h - g.y0) / dx).floor() as i64;
    let j1 = ((x[1] + h - g.y0) / dx).floor() as i64 + 1;
    (i0..i1, j0..j1)
}

/// Integral of the projected kernel over pixel (i, j) in units of the pixel area (midpoint rule
/// on `q` x `q` sub-samples).
fn pixel_weight(x: [f64; 2], h_inv: f64, g: &MapGrid, i: i64, j: i64, q: usize) -> f64 {
    let sub = g.pixel / q as f64;
    let (px, py) = (g.x0 + i as f64 * g.pixel, g.y0 + j as f64 * g.pixel);
    let mut s = 0.0;
    for b in 0..q {
        let dy = py + (b as f64 + 0.5) * sub - x[1];
        for a in 0..q {
            let dx = px + (a as f64 + 0.5) * sub - x[0];
            s += projected_kernel((dx * dx + dy * dy).sqrt() * h_inv);
        }
    }
    s
}

/// Sum of the pixel weights over the whole footprint (inside the grid or not). A footprint that
/// leaves the grid and spans at least `samples_per_side`'s one-sample size (h >= 8 pixels) takes
/// the continuum value (h / dx)^2 (the projected kernel integrates to one), so that the halo's
/// large kernels reaching into the map cost only the pixels they cover; footprints inside the
/// grid are summed exactly, which keeps the mass of every particle inside the map exact.
fn footprint_total(x: [f64; 2], h: f64, g: &MapGrid) -> f64 {
    let (ir, jr) = footprint(x, h, g);
    let q = samples_per_side(h, g.pixel);
    let inside = ir.start >= 0 && ir.end <= g.nx as i64 && jr.start >= 0 && jr.end <= g.ny as i64;
    if q == 1 && !inside {
        return (h / g.pixel).powi(2);
    }
    jr.flat_map(|j| ir.clone().map(move |i| (i, j))).map(|(i, j)| pixel_weight(x, 1.0 / h, g, i, j, q)).sum()
}

/// Surface density (mass per unit area) on `grid` of particles at projected positions `pos`
/// with kernel support radii `h` and masses `mass`. Each particle is spread by its own
/// projected cubic spline F(R, h) = f(R / h) / h^2 (f from a table of the z-integral of the 3D
/// kernel): the kernel is integrated over every pixel its support touches (midpoint rule on
/// 1 to 8 sub-samples per pixel side, more for kernels spanning few pixels) and the pixel
/// weights renormalised to sum to one, so each particle deposits exactly its mass on the pixels
/// of its footprint; what falls outside the grid is lost. Particles with h below half a pixel
/// put all their mass in the pixel holding their centre. The mass on the map is therefore the
/// mass of the particles whose kernels lie inside it, to rounding. Rows are filled in parallel,
/// each from the particles whose footprint touches it (gather form, the same result for any
/// thread count).
pub fn project_surface_density(pos: &[[f64; 2]], h: &[f64], mass: &[f64], grid: &MapGrid) -> Vec<f64> {
    let (nx, ny, dx) = (grid.nx, grid.ny, grid.pixel);
    let e = grid.extent();
    // particles touching the grid, sorted by their lowest row
    let mut live: Vec<(i64, usize)> = (0..pos.len())
        .filter(|&k| {
            let (x, r) = (pos[k], h[k].max(0.5 * dx));
            x[0] + r > e[0] && x[0] - r < e[1] && x[1] + r > e[2] && x[1] - r < e[3] && mass[k] != 0.0
        })
        .map(|k| (((pos[k][1] - h[k].max(0.0) - grid.y0) / dx).floor() as i64, k))
        .collect();
    live.sort_unstable();
    let totals: Vec<f64> = live
        .par_iter()
        .map(|&(_, k)| if h[k] < 0.5 * dx { 1.0 } else { footprint_total(pos[k], h[k], grid) })
        .collect();
    let max_h = live.iter().map(|&(_, k)| h[k]).fold(0.0, f64::max);
    let reach = (max_h / dx).ceil() as i64 * 2 + 2;
    let mut out = vec![0.0; nx * ny];
    out.par_chunks_mut(nx).enumerate().for_each(|(j, row)| {
        let j = j as i64;
        let start = live.partition_point(|&(j0, _)| j0 < j - reach);
        for (n, &(j0, k)) in live.iter().enumerate().skip(start) {
            if j0 > j {
                break;
            }
            deposit_row(pos[k], h[k], mass[k] / (totals[n] * dx * dx), grid, j, row);
        }
    });
    out
}

/// Add particle (x, h)'s weights times `scale` (mass over footprint total and pixel area) on
/// row `j` to `row`.
fn deposit_row(x: [f64; 2], h: f64, scale: f64, g: &MapGrid, j: i64, row: &mut [f64]) {
    if !(scale.is_finite()) {
        return;
    }
    if h < 0.5 * g.pixel {
        let (i, jj) = (((x[0] - g.x0) / g.pixel).floor() as i64, ((x[1] - g.y0) / g.pixel).floor() as i64);
        if jj == j && i >= 0 && (i as usize) < g.nx {
            row[i as usize] += scale;
        }
        return;
    }
    let (ir, jr) = footprint(x, h, g);
    if !jr.contains(&j) {
        return;
    }
    let q = samples_per_side(h, g.pixel);
    for i in ir.start.max(0)..ir.end.min(g.nx as i64) {
        row[i as usize] += scale * pixel_weight(x, 1.0 / h, g, i, j, q);
    }
}

// ---------------------------------------------------------------------------------------------
// Figures

/// Pixels across the face-on maps.
const MAP_PIXELS: usize = 240;
/// Msun / pc^2 per 1e10 Msun / kpc^2.
const SIGMA_TO_MSUN_PC2: f64 = 1e4;

/// Face-on and edge-on gas surface-density and mass-weighted temperature maps of one snapshot
/// (square face-on maps of side 2 r_disk, edge-on maps half as high), or None without
/// smoothing lengths.
pub fn map_figure(s: &GalaxySnapshot, row: &GalaxyRow, o: &GalaxyOptions) -> Option<Figure> {
    let g = &s.gas;
    if g.h.len() != g.pos.len() {
        return None;
    }
    let c = Vec3::from(row.centre);
    let frame = DiskFrame::new(c, Vec3::from(row.centre_velocity), Vec3::from(row.axis), true);
    let local: Vec<Vec3> = g.pos.iter().map(|p| frame.position(*p)).collect();
    let px = 2.0 * o.r_disk / MAP_PIXELS as f64;
    let face = MapGrid::centred(MAP_PIXELS, MAP_PIXELS, px);
    let edge = MapGrid::centred(MAP_PIXELS, MAP_PIXELS / 2, px);
    let mt: Vec<f64> = g.mass.iter().zip(&g.temperature).map(|(m, t)| m * t).collect();
    let mut panels = Vec::new();
    type View = (&'static str, &'static str, MapGrid, fn(&Vec3) -> [f64; 2]);
    let views: [View; 2] = [("face-on", "y [kpc]", face, |x| [x.x, x.y]), ("edge-on", "z [kpc]", edge, |x| [x.x, x.z])];
    let mut temps = Vec::new();
    for (name, ylab, grid, proj) in views {
        let p2: Vec<[f64; 2]> = local.iter().map(proj).collect();
        let sigma = project_surface_density(&p2, &g.h, &g.mass, &grid);
        let sig_t = project_surface_density(&p2, &g.h, &mt, &grid);
        let t: Vec<f64> = sigma.iter().zip(&sig_t).map(|(s, st)| if *s > 0.0 { st / s } else { 0.0 }).collect();
        let msun: Vec<f64> = sigma.iter().map(|s| s * SIGMA_TO_MSUN_PC2).collect();
        let mut m = Map::new(grid.nx, grid.ny, msun, grid.extent(), ColorScale::Log, "log10 Sigma_gas [Msun/pc^2]");
        let hi = m.values.iter().copied().fold(0.0, f64::max);
        m.range = Some((hi * 1e-5, hi));
        panels.push(Panel::map(&format!("gas surface density, {name}, t = {:.3}", s.time), "x [kpc]", ylab, m));
        let mut tm = Map::new(grid.nx, grid.ny, t, grid.extent(), ColorScale::Log, "log10 T [K] (mass-weighted)");
        tm.colormap = Colormap::Copper;
        temps.push(Panel::map(&format!("gas temperature, {name}"), "x [kpc]", ylab, tm));
    }
    panels.extend(temps);
    Some(Figure::new(1400, 1100, 2, panels))
}

/// Rotation curve and radial profiles of one snapshot (log10 of densities and temperature).
pub fn profile_figure(row: &GalaxyRow) -> Figure {
    let r: Vec<f64> = row.rotation_curve.iter().map(|p| p.r).collect();
    let rc = Panel::new(&format!("rotation curve, t = {:.3}", row.time), "r [kpc]", "v_c = (G M(<r) / r)^1/2 [km/s]")
        .with(Series::line(r.clone(), row.rotation_curve.iter().map(|p| p.v_total).collect(), BLACK, 2, "total"))
        .with(Series::line(r.clone(), row.rotation_curve.iter().map(|p| p.v_dm).collect(), BLUE, 2, "dark matter"))
        .with(Series::line(r, row.rotation_curve.iter().map(|p| p.v_gas).collect(), RED, 2, "gas"));
    let lr: Vec<f64> = row.profiles.iter().map(|b| b.r.log10()).collect();
    let lg = |v: f64| if v > 0.0 { v.log10() } else { f64::NAN };
    let dens = Panel::new("density profiles", "log10 r [kpc]", "log10 rho [1e10 Msun/kpc^3]")
        .with(Series::line(lr.clone(), row.profiles.iter().map(|b| lg(b.rho_gas)).collect(), RED, 2, "gas"))
        .with(Series::line(lr.clone(), row.profiles.iter().map(|b| lg(b.rho_dm)).collect(), BLUE, 2, "dark matter"));
    let temp = Panel::new("gas temperature (mass-weighted)", "log10 r [kpc]", "log10 T [K]").with(Series::line(
        lr,
        row.profiles.iter().map(|b| b.t_gas.map_or(f64::NAN, lg)).collect(),
        ORANGE,
        2,
        "",
    ));
    Figure::new(1500, 500, 3, vec![rc, dens, temp])
}

/// Cold fraction, disk mass, j / j_initial, v_rot / sigma and R_d against time.
pub fn evolution_figure(r: &GalaxyResult) -> Figure {
    let t: Vec<f64> = r.rows.iter().map(|x| x.time).collect();
    let panel = |title: &str, ylab: &str, y: Vec<f64>, c| {
        Panel::new(title, "t [kpc/(km/s)]", ylab)
            .with(Series::line(t.clone(), y.clone(), c, 2, ""))
            .with(Series::points(t.clone(), y, c, 6, ""))
    };
    let o = |x: Option<f64>| x.unwrap_or(f64::NAN);
    Figure::new(
        1500,
        900,
        3,
        vec![
            panel("cold fraction", "M_cold / M_gas", r.rows.iter().map(|x| x.cold_fraction).collect(), BLUE),
            panel("disk mass", "M_disk [1e10 Msun]", r.rows.iter().map(|x| x.disk_mass).collect(), BLACK),
            panel(
                "angular momentum of cold gas",
                "j_cold / j_initial",
                r.rows.iter().map(|x| o(x.j_ratio)).collect(),
                RED,
            ),
            panel(
                "rotational support",
                "v_rot / sigma",
                r.rows.iter().map(|x| o(x.rotation.map(|v| v.v_over_sigma))).collect(),
                GREEN,
            ),
            panel(
                "disk scale length",
                "R_d [kpc]",
                r.rows.iter().map(|x| o(x.scale_length.as_ref().map(|f| f.r_d))).collect(),
                ORANGE,
            ),
        ],
    )
}

// ---------------------------------------------------------------------------------------------
// Text

impl GalaxyResult {
    /// Text tables: one summary row per snapshot, then each snapshot's rotation curve and profiles.
    pub fn text(&self) -> String {
        let o = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{v:.4e}"));
        let mut s = format!(
            "galaxy  t_cold = {:e} K  disk: R < {} kpc, |z| < {} kpc  temperatures: {}\n  time        f_cold     \
             M_cold       M_hot        M_disk       R_d          z_rms        z_med        j_cold       j/j_init     \
             v_rot/sigma  clumps  file\n",
            self.options.t_cold, self.options.r_disk, self.options.z_disk, self.temperature_source
        );
        for r in &self.rows {
            s += &format!(
                "  {:<11.4} {:<10.5} {:<12.5e} {:<12.5e} {:<12.5e} {:<12} {:<12} {:<12} {:<12} {:<12} {:<12} {:<7} {}\n",
                r.time,
                r.cold_fraction,
                r.cold_mass,
                r.hot_mass,
                r.disk_mass,
                o(r.scale_length.as_ref().map(|f| f.r_d)),
                o(r.rms_z),
                o(r.median_z),
                o(r.j_cold),
                o(r.j_ratio),
                o(r.rotation.map(|v| v.v_over_sigma)),
                r.clumps.count,
                r.file
            );
        }
        for r in &self.rows {
            let c = r.centre;
            s += &format!(
                "\n  {}  t = {}  centre ({:.4}, {:.4}, {:.4}) kpc  axis ({:.4}, {:.4}, {:.4}) from {}\n    r [kpc]     \
                 v_c total   v_c dm      v_c gas     | r_lo        r_hi        rho_gas      T_gas        rho_dm\n",
                r.file, r.time, c[0], c[1], c[2], r.axis[0], r.axis[1], r.axis[2], r.axis_source
            );
            for (p, b) in r.rotation_curve.iter().zip(&r.profiles) {
                s += &format!(
                    "    {:<11.4} {:<11.3} {:<11.3} {:<11.3} | {:<11.4} {:<11.4} {:<12.4e} {:<12} {:<12.4e}\n",
                    p.r,
                    p.v_total,
                    p.v_dm,
                    p.v_gas,
                    b.r_lo,
                    b.r_hi,
                    b.rho_gas,
                    o(b.t_gas),
                    b.rho_dm
                );
            }
        }
        s += &format!("  {}\n", self.note);
        s
    }
}

// ---------------------------------------------------------------------------------------------
// Command line

/// `galforge analyze galaxy`: analyse `paths`, writing figures into `plot_dir` if given
/// (`<stem>_maps.png`, `<stem>_profiles.png` per snapshot, `galaxy_evolution.png` for several).
/// Returns the result and the figure files written.
pub fn run_galaxy(
    paths: &[PathBuf],
    o: &GalaxyOptions,
    plot_dir: Option<&Path>,
) -> Result<(GalaxyResult, Vec<PathBuf>)> {
    if let Some(d) = plot_dir {
        std::fs::create_dir_all(d).map_err(|e| SimError::output(d, e))?;
    }
    let mut written = Vec::new();
    let r = analyze_galaxy_files(paths, o, |s, row| {
        let Some(dir) = plot_dir else { return Ok(()) };
        let stem = Path::new(&s.file).file_stem().map_or("snapshot".into(), |x| x.to_string_lossy().to_string());
        let fig = map_figure(s, row, o).ok_or_else(|| {
            SimError::input(&s.file, "/PartType0/SmoothingLength: dataset missing (needed for the maps of --plot)")
        })?;
        for (name, fig) in [(format!("{stem}_maps.png"), fig), (format!("{stem}_profiles.png"), profile_figure(row))] {
            let p = dir.join(name);
            fig.save_png(&p)?;
            written.push(p);
        }
        Ok(())
    })?;
    if let (Some(dir), true) = (plot_dir, r.rows.len() > 1) {
        let p = dir.join("galaxy_evolution.png");
        evolution_figure(&r).save_png(&p)?;
        written.push(p);
    }
    Ok((r, written))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f(q) integrates to one in 2D, matches the direct z-integral, and is the known central
    /// value of the projected M4 kernel within the table's interpolation error.
    #[test]
    fn projected_kernel_is_normalised() {
        let n = 20000;
        let dq = 1.0 / n as f64;
        let s: f64 = (0..n)
            .map(|k| (k as f64 + 0.5) * dq)
            .map(|q| 2.0 * std::f64::consts::PI * q * projected_kernel(q) * dq)
            .sum();
        assert!((s - 1.0).abs() < 1e-6, "2D integral {s}");
        for q in [0.0, 0.1, 0.37, 0.5, 0.77, 0.99] {
            let d = projected_w_direct(q, 2000);
            assert!((projected_kernel(q) - d).abs() < 1e-5 * projected_kernel(0.0), "q = {q}");
        }
        assert_eq!(projected_kernel(1.0), 0.0);
    }

    /// The slow twin: the same deposit by brute-force quadrature, 32 x 32 sub-samples per
    /// pixel of the kernel integrated directly along z at each sample (no table), with the
    /// same per-particle renormalisation over the footprint.
    fn project_slow(pos: &[[f64; 2]], h: &[f64], mass: &[f64], g: &MapGrid) -> Vec<f64> {
        let mut out = vec![0.0; g.nx * g.ny];
        let q = 32;
        for k in 0..pos.len() {
            let (x, hk) = (pos[k], h[k]);
            if hk < 0.5 * g.pixel {
                let (i, j) = (((x[0] - g.x0) / g.pixel).floor() as i64, ((x[1] - g.y0) / g.pixel).floor() as i64);
                if i >= 0 && j >= 0 && (i as usize) < g.nx && (j as usize) < g.ny {
                    out[j as usize * g.nx + i as usize] += mass[k] / (g.pixel * g.pixel);
                }
                continue;
            }
            let mut cells = Vec::new();
            let span = (hk / g.pixel).ceil() as i64 + 1;
            let (ic, jc) = (((x[0] - g.x0) / g.pixel).floor() as i64, ((x[1] - g.y0) / g.pixel).floor() as i64);
            for j in jc - span..=jc + span {
                for i in ic - span..=ic + span {
                    let mut s = 0.0;
                    for b in 0..q {
                        for a in 0..q {
                            let px = g.x0 + (i as f64 + (a as f64 + 0.5) / q as f64) * g.pixel - x[0];
                            let py = g.y0 + (j as f64 + (b as f64 + 0.5) / q as f64) * g.pixel - x[1];
                            s += projected_w_direct((px * px + py * py).sqrt() / hk, 16);
                        }
                    }
                    cells.push((i, j, s));
                }
            }
            let total: f64 = cells.iter().map(|c| c.2).sum();
            for (i, j, s) in cells {
                if i >= 0 && j >= 0 && (i as usize) < g.nx && (j as usize) < g.ny {
                    out[j as usize * g.nx + i as usize] += mass[k] * s / total / (g.pixel * g.pixel);
                }
            }
        }
        out
    }

    fn particles(n: usize, seed: u64, grid: &MapGrid, h_range: (f64, f64)) -> (Vec<[f64; 2]>, Vec<f64>, Vec<f64>) {
        let mut r = crate::ic::rng(seed).unwrap();
        let e = grid.extent();
        let (mut p, mut h, mut m) = (vec![], vec![], vec![]);
        for _ in 0..n {
            p.push([e[0] + r.uniform() * (e[1] - e[0]), e[2] + r.uniform() * (e[3] - e[2])]);
            h.push(h_range.0 + r.uniform() * (h_range.1 - h_range.0));
            m.push(0.5 + r.uniform());
        }
        (p, h, m)
    }

    /// Particles whose kernels lie inside the map (h from a tenth of a pixel to 6 pixels)
    /// deposit exactly their mass; the deposit equals the slow twin pixel by pixel, also for
    /// particles that cross the map edge.
    #[test]
    fn projection_conserves_mass_and_matches_its_slow_twin() {
        let g = MapGrid { x0: -2.0, y0: -1.0, nx: 40, ny: 24, pixel: 0.1 };
        let (mut p, h, m) = particles(400, 7, &g, (0.01, 0.6));
        // keep every kernel inside the map
        let e = g.extent();
        for (x, hk) in p.iter_mut().zip(&h) {
            let r = hk.max(0.05) + 1e-9;
            x[0] = x[0].clamp(e[0] + r, e[1] - r);
            x[1] = x[1].clamp(e[2] + r, e[3] - r);
        }
        let sigma = project_surface_density(&p, &h, &m, &g);
        let on_map: f64 = sigma.iter().sum::<f64>() * g.pixel * g.pixel;
        let total: f64 = m.iter().sum();
        let rel = (on_map - total).abs() / total;
        eprintln!("projection mass conservation: relative error {rel:.3e}");
        assert!(rel < 1e-6, "mass on map {on_map} vs {total}");
        // slow twin, with particles across the edges too
        let (p, h, m) = particles(25, 11, &g, (0.02, 0.5));
        let fast = project_surface_density(&p, &h, &m, &g);
        let slow = project_slow(&p, &h, &m, &g);
        let peak = slow.iter().copied().fold(0.0, f64::max);
        let worst = fast.iter().zip(&slow).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        eprintln!("projection vs slow twin: max |difference| / peak = {:.3e}", worst / peak);
        assert!(worst < 0.02 * peak, "max difference {worst} of peak {peak}");
        let (mf, ms) = (fast.iter().sum::<f64>(), slow.iter().sum::<f64>());
        assert!((mf - ms).abs() < 2e-3 * ms, "map mass {mf} vs twin {ms}");
    }

    /// The shrinking sphere finds the centre of a dense clump inside a uniform, offset cloud.
    #[test]
    fn shrinking_sphere_finds_the_densest_clump() {
        let mut r = crate::ic::rng(3).unwrap();
        let (mut pos, mut m) = (vec![], vec![]);
        let clump = Vec3::new(3.0, -2.0, 1.0);
        for k in 0..6000 {
            let u = crate::ic::random_unit_vector(&mut r);
            if k < 3000 {
                pos.push(clump + u * 0.5 * r.uniform().powi(2));
            } else {
                pos.push(Vec3::new(-5.0, 0.0, 0.0) + u * 20.0 * r.uniform().cbrt());
            }
            m.push(1.0);
        }
        let c = shrinking_sphere_centre(&pos, &m).unwrap();
        assert!((c - clump).norm() < 0.05, "{c}");
        assert!(shrinking_sphere_centre(&[], &[]).is_none());
    }

    /// The continuum normaliser that kernels of h >= 8 pixels crossing the map edge take is
    /// within 2e-4 of the exact footprint sum (so their deposited mass is that accurate).
    #[test]
    fn continuum_normaliser_matches_the_footprint_sum() {
        let g = MapGrid { x0: 0.0, y0: 0.0, nx: 1000, ny: 1000, pixel: 1.0 };
        let mut worst: f64 = 0.0;
        for (h, off) in [(8.0, 0.3), (9.7, 0.71), (15.2, 0.05), (40.0, 0.5)] {
            let x = [500.0 + off, 500.0 + 0.37 * off];
            let (ir, jr) = footprint(x, h, &g);
            let exact: f64 = jr
                .flat_map(|j| ir.clone().map(move |i| (i, j)))
                .map(|(i, j)| pixel_weight(x, 1.0 / h, &g, i, j, 1))
                .sum();
            worst = worst.max((exact / (h * h) - 1.0).abs());
        }
        assert!(worst < 2e-4, "{worst}");
    }
}
