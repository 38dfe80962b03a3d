//! `galforge analyze disk-equilibrium FIRST LATER...`: how far an isolated disk galaxy made by
//! `ic disk-galaxy` has drifted from its initial state (issue 14, point 2). For the stellar disk
//! (PartType2), centred on its centre of mass and mean velocity, in six radial bins between 1
//! and 4 disk scale lengths:
//! - the surface density Sigma(R) and its Poisson noise 1 / sqrt(N_bin);
//! - the rms height z_rms (for a sech^2(z / z_0) layer z_rms = pi z_0 / (2 sqrt 3) = 0.907 z_0)
//!   and the scale height z_0 = median |z| / atanh(1/2) of a sech^2 layer, which a few particles
//!   on wide vertical excursions do not move;
//! - Toomre's Q = sigma_R kappa / (3.36 G Sigma) with sigma_R the rms radial velocity and kappa^2
//!   = (1 / R^3) d(R^2 v_c^2)/dR from v_c^2 = G M(<r) / r of all particles (the spherical
//!   estimate, biased low for a flattened mass but the same at every time, so that the ratio
//!   Q(t) / Q(0) measures the change);
//! - the m = 2 Fourier amplitude A_2 = |sum m e^(2 i phi)| / sum m of each bin and of the whole
//!   range (a bar or a two-armed spiral).
//!
//! Each later snapshot is compared with the first bin by bin; the result gives the largest
//! relative changes of Sigma, z_rms and Q and the largest A_2.

use crate::error::{Result, SimError};
use crate::io::ics::read_particles;
use crate::math::Vec3;
use crate::particles::TYPE_DISK;
use crate::units::Units;
use serde::Serialize;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// Number of radial bins between `R_MIN` and `R_MAX` scale lengths.
const BINS: usize = 6;
const R_MIN: f64 = 1.0;
const R_MAX: f64 = 4.0;

/// Profiles of one snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct DiskState {
    pub file: String,
    pub time: f64,
    /// Bin centres [kpc].
    pub r: Vec<f64>,
    /// Stellar particles per bin.
    pub n: Vec<usize>,
    /// Surface density [internal mass / kpc^2].
    pub sigma: Vec<f64>,
    /// rms height [kpc].
    pub z_rms: Vec<f64>,
    /// sech^2 scale height from the median |z| [kpc].
    pub z0_median: Vec<f64>,
    /// Toomre Q (spherical kappa estimate).
    pub q: Vec<f64>,
    /// m = 2 amplitude per bin and over 1..4 R_d.
    pub a2: Vec<f64>,
    pub a2_all: f64,
}

/// One later snapshot against the first.
#[derive(Debug, Clone, Serialize)]
pub struct DiskChange {
    pub time: f64,
    /// Largest |Sigma / Sigma_0 - 1|, and the largest Poisson noise of the ratio over the bins.
    pub sigma_change: f64,
    pub sigma_noise: f64,
    pub z_rms_change: f64,
    pub z0_median_change: f64,
    pub q_change: f64,
    pub a2_max: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct DiskEquilibriumResult {
    /// Disk scale length the bins are in units of [kpc].
    pub scale_length: f64,
    pub states: Vec<DiskState>,
    pub changes: Vec<DiskChange>,
}

impl DiskEquilibriumResult {
    /// Text table.
    pub fn text(&self) -> String {
        let mut s = format!(
            "disk equilibrium: stellar disk (PartType2) in {BINS} bins over {R_MIN}..{R_MAX} R_d, R_d = {} kpc\n",
            self.scale_length
        );
        for st in &self.states {
            s += &format!("  {} (t = {:.4}): A2 over the range {:.3}\n", st.file, st.time, st.a2_all);
            s += "     R [kpc]      N     Sigma        z_rms   z0(median)  Q      A2\n";
            for k in 0..st.r.len() {
                s += &format!(
                    "    {:8.3} {:7} {:11.4e} {:9.4} {:9.4} {:7.3} {:7.3}\n",
                    st.r[k], st.n[k], st.sigma[k], st.z_rms[k], st.z0_median[k], st.q[k], st.a2[k]
                );
            }
        }
        for c in &self.changes {
            s += &format!(
                "  t = {:.4}: max |dSigma/Sigma| {:.3} (Poisson noise up to {:.3}), max |dz_rms/z_rms| {:.3}, max |dz0/z0| {:.3} (median), max |dQ/Q| {:.3}, max A2 {:.3}\n",
                c.time, c.sigma_change, c.sigma_noise, c.z_rms_change, c.z0_median_change, c.q_change, c.a2_max
            );
        }
        s
    }
}

/// Profiles of every snapshot and the changes of the later ones against the first.
pub fn run_disk_equilibrium(snapshots: &[PathBuf], scale_length: f64) -> Result<DiskEquilibriumResult> {
    if !(scale_length > 0.0 && scale_length.is_finite()) {
        return Err(SimError::Usage(format!("--scale-length {scale_length}: must be positive [kpc]")));
    }
    let states = snapshots.iter().map(|p| disk_state(p, scale_length)).collect::<Result<Vec<_>>>()?;
    let first = &states[0];
    let changes = states[1..].iter().map(|s| change(first, s)).collect();
    Ok(DiskEquilibriumResult { scale_length, states, changes })
}

fn change(a: &DiskState, b: &DiskState) -> DiskChange {
    let rel = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(x, y)| (y / x - 1.0).abs()).fold(0.0, f64::max);
    let noise =
        a.n.iter().zip(&b.n).map(|(&p, &q)| (1.0 / p.max(1) as f64 + 1.0 / q.max(1) as f64).sqrt()).fold(0.0, f64::max);
    DiskChange {
        time: b.time,
        sigma_change: rel(&a.sigma, &b.sigma),
        sigma_noise: noise,
        z_rms_change: rel(&a.z_rms, &b.z_rms),
        z0_median_change: rel(&a.z0_median, &b.z0_median),
        q_change: rel(&a.q, &b.q),
        a2_max: b.a2.iter().copied().fold(b.a2_all, f64::max),
    }
}

/// The profiles of one snapshot.
fn disk_state(path: &Path, rd: f64) -> Result<DiskState> {
    let loaded = read_particles(path)?;
    let p = &loaded.particles;
    let disk = p.type_range(TYPE_DISK);
    if disk.len() < 10 * BINS {
        return Err(SimError::input(
            path,
            format!("/PartType2: {} disk particles; need at least {}", disk.len(), 10 * BINS),
        ));
    }
    let (m, x, v) = (&p.all.mass, &p.all.pos, &p.all.vel);
    let m_disk: f64 = disk.clone().map(|i| m[i]).sum();
    let centre = disk.clone().fold(Vec3::zeros(), |s, i| s + x[i] * m[i]) / m_disk;
    let v_mean = disk.clone().fold(Vec3::zeros(), |s, i| s + v[i] * m[i]) / m_disk;
    // v_c^2 = G M(<r) / r of all particles, for kappa
    let mut radii: Vec<(f64, f64)> = (0..p.len()).map(|i| ((x[i] - centre).norm(), m[i])).collect();
    radii.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut cum = Vec::with_capacity(radii.len());
    let mut s = 0.0;
    for &(r, mi) in &radii {
        s += mi;
        cum.push((r, s));
    }
    let g = Units::galactic().g_internal;
    let v_c2 = |r: f64| g * cum[cum.partition_point(|c| c.0 < r).min(cum.len() - 1)].1 / r;
    let kappa2 = |r: f64| {
        let h = 0.25 * rd;
        ((r + h).powi(2) * v_c2(r + h) - (r - h).powi(2) * v_c2(r - h)) / (2.0 * h) / r.powi(3)
    };
    let width = (R_MAX - R_MIN) * rd / BINS as f64;
    let mut acc = vec![(0usize, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0); BINS];
    let mut abs_z: Vec<Vec<f64>> = vec![Vec::new(); BINS];
    let (mut all_c, mut all_s, mut all_m) = (0.0, 0.0, 0.0);
    for i in disk {
        let d = x[i] - centre;
        let rr = (d.x * d.x + d.y * d.y).sqrt();
        let k = ((rr - R_MIN * rd) / width).floor();
        if !(k >= 0.0 && (k as usize) < BINS) {
            continue;
        }
        let w = v[i] - v_mean;
        let v_r = (d.x * w.x + d.y * w.y) / rr;
        let phi2 = 2.0 * d.y.atan2(d.x);
        abs_z[k as usize].push(d.z.abs());
        let b = &mut acc[k as usize];
        b.0 += 1;
        b.1 += m[i];
        b.2 += m[i] * d.z * d.z;
        b.3 += m[i] * v_r * v_r;
        b.4 += m[i] * v_r;
        b.5 += m[i] * phi2.cos();
        b.6 += m[i] * phi2.sin();
        (all_c, all_s, all_m) = (all_c + m[i] * phi2.cos(), all_s + m[i] * phi2.sin(), all_m + m[i]);
    }
    let mut st = DiskState {
        file: path.display().to_string(),
        time: loaded.header.time,
        r: vec![],
        n: vec![],
        sigma: vec![],
        z_rms: vec![],
        z0_median: vec![],
        q: vec![],
        a2: vec![],
        a2_all: (all_c * all_c + all_s * all_s).sqrt() / all_m.max(f64::MIN_POSITIVE),
    };
    for (k, b) in acc.iter().enumerate() {
        let (lo, hi) = ((R_MIN * rd) + k as f64 * width, (R_MIN * rd) + (k + 1) as f64 * width);
        let area = PI * (hi * hi - lo * lo);
        let mm = b.1.max(f64::MIN_POSITIVE);
        let sigma = b.1 / area;
        let sigma_r = (b.3 / mm - (b.4 / mm).powi(2)).max(0.0).sqrt();
        let rc = 0.5 * (lo + hi);
        st.r.push(rc);
        st.n.push(b.0);
        st.sigma.push(sigma);
        st.z_rms.push((b.2 / mm).sqrt());
        st.z0_median.push(median(&mut abs_z[k]) / 0.5f64.atanh());
        st.q.push(sigma_r * kappa2(rc).max(0.0).sqrt() / (3.36 * g * sigma.max(f64::MIN_POSITIVE)));
        st.a2.push((b.5 * b.5 + b.6 * b.6).sqrt() / mm);
    }
    Ok(st)
}

/// Median of `v` (reordered; 0 when empty).
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *m
}
