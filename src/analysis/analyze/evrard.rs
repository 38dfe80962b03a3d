//! The Evrard (1988, MNRAS 235, 911) collapse of an isolated, initially cold gas sphere with
//! M = R = G = 1: radial profiles of density, radial velocity and entropy P / rho^gamma about
//! the centre of mass in log-spaced bins, and the energy budget from diagnostics.csv beside
//! the snapshot. There is no analytic solution; the profiles are for comparison with reference
//! runs (e.g. a high-resolution 1D calculation).

use super::GasData;
use crate::analysis::plot::{Figure, Panel, Series, BLACK, BLUE, GREEN, GREY, ORANGE, RED};
use crate::error::{Result, SimError};
use crate::math::Vec3;
use serde::Serialize;
use std::path::Path;

/// What is (not) compared.
pub const NOTE: &str = "no analytic solution exists for the Evrard collapse; profiles and energies are reported for comparison with reference runs";

/// One log-spaced radial bin (means over its particles).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ShellBin {
    pub r_lo: f64,
    pub r_hi: f64,
    /// Mean particle radius.
    pub r: f64,
    pub n: usize,
    pub rho: f64,
    pub v_r: f64,
    /// P / rho^gamma.
    pub entropy: f64,
}

/// One row of diagnostics.csv.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnergyRow {
    pub time: f64,
    pub e_kin: f64,
    pub e_pot: f64,
    pub e_therm: f64,
    pub e_total: f64,
}

/// Energies at the snapshot time and the conservation over the file.
#[derive(Debug, Clone, Serialize)]
pub struct EnergySummary {
    pub file: String,
    /// The row nearest the snapshot time.
    pub row: EnergyRow,
    /// max over rows of |E(t) - E(0)| / |E(0)|.
    pub max_rel_change: f64,
    pub rows: usize,
}

/// Profiles and energies of one Evrard snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct EvrardResult {
    /// Snapshot analysed (empty when the analysis is called on arrays from Rust).
    pub file: String,
    pub time: f64,
    pub gamma: f64,
    pub note: String,
    /// Mass-weighted centre of the gas.
    pub centre_of_mass: [f64; 3],
    pub profile: Vec<ShellBin>,
    pub energy: Option<EnergySummary>,
}

/// Profiles in `n_bins` log-spaced bins between 1e-3 of the outermost radius (or the innermost
/// particle, if further out) and the outermost particle; empty bins are left out.
pub fn analyze_evrard(gas: &GasData, time: f64, gamma: f64, n_bins: usize) -> Result<EvrardResult> {
    gas.check()?;
    if n_bins == 0 {
        return Err(SimError::Usage("need at least one radial bin".into()));
    }
    let m_tot: f64 = gas.mass.iter().sum();
    let com = gas.pos.iter().zip(&gas.mass).fold(Vec3::zeros(), |a, (x, m)| a + x * *m) / m_tot;
    let d: Vec<Vec3> = gas.pos.iter().map(|x| x - com).collect();
    let r: Vec<f64> = d.iter().map(|v| v.norm()).collect();
    let r_out = r.iter().copied().fold(0.0, f64::max);
    if !(r_out > 0.0) {
        return Err(SimError::Usage("all particles sit at the centre of mass".into()));
    }
    let r_in = r.iter().copied().filter(|&x| x > 0.0).fold(f64::INFINITY, f64::min).max(1e-3 * r_out);
    let (l0, l1) = (r_in.ln(), (r_out * (1.0 + 1e-12)).ln());
    let width = (l1 - l0) / n_bins as f64;
    let mut acc = vec![[0.0; 5]; n_bins];
    for i in 0..gas.len() {
        if r[i] < r_in {
            continue;
        }
        let k = (((r[i].ln() - l0) / width) as usize).min(n_bins - 1);
        let v_r = gas.vel[i].dot(&d[i]) / r[i];
        let a = gas.pressure(i, gamma) / gas.rho[i].powf(gamma);
        for (c, v) in [1.0, r[i], gas.rho[i], v_r, a].into_iter().enumerate() {
            acc[k][c] += v;
        }
    }
    let profile = acc
        .iter()
        .enumerate()
        .filter(|(_, a)| a[0] > 0.0)
        .map(|(k, a)| ShellBin {
            r_lo: (l0 + k as f64 * width).exp(),
            r_hi: (l0 + (k + 1) as f64 * width).exp(),
            r: a[1] / a[0],
            n: a[0] as usize,
            rho: a[2] / a[0],
            v_r: a[3] / a[0],
            entropy: a[4] / a[0],
        })
        .collect();
    Ok(EvrardResult {
        file: String::new(),
        time,
        gamma,
        note: NOTE.into(),
        centre_of_mass: [com.x, com.y, com.z],
        profile,
        energy: None,
    })
}

/// Read time and energies from diagnostics.csv (columns found by the header names), keeping
/// the rows where every particle is synchronised.
pub fn read_diagnostics(path: &Path) -> Result<Vec<EnergyRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::input(path, format!("cannot read: {e}")))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| SimError::input(path, format!("header has no column `{name}`")))
    };
    let cols = [col("time")?, col("e_kin")?, col("e_pot")?, col("e_therm")?, col("e_total")?];
    // energies are exact sums only on rows where every particle is synchronised
    let synced = col("synchronized").ok();
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        if synced.is_some_and(|c| f.get(c).is_some_and(|s| s.trim() == "0")) {
            continue;
        }
        let mut v = [0.0; 5];
        for (k, &c) in cols.iter().enumerate() {
            v[k] = f.get(c).and_then(|s| s.trim().parse::<f64>().ok()).ok_or_else(|| {
                SimError::input(path, format!("line {}: column {} is missing or not a number", n + 2, header[c]))
            })?;
        }
        rows.push(EnergyRow { time: v[0], e_kin: v[1], e_pot: v[2], e_therm: v[3], e_total: v[4] });
    }
    if rows.is_empty() {
        return Err(SimError::input(path, "no data rows"));
    }
    Ok(rows)
}

/// The row nearest `time` and max |E(t) - E(0)| / |E(0)| over `rows` (None when empty).
pub fn energy_summary(rows: &[EnergyRow], time: f64, file: &str) -> Option<EnergySummary> {
    let first = rows.first()?;
    let row = *rows.iter().min_by(|a, b| (a.time - time).abs().total_cmp(&(b.time - time).abs()))?;
    let e0 = first.e_total.abs();
    let max_rel_change = rows.iter().map(|r| (r.e_total - first.e_total).abs() / e0).fold(0.0, f64::max);
    Some(EnergySummary { file: file.into(), row, max_rel_change, rows: rows.len() })
}

impl EvrardResult {
    /// Text table.
    pub fn text(&self) -> String {
        let mut s = format!("evrard  {}  t = {}  gamma = {}\n  {}\n", self.file, self.time, self.gamma, self.note);
        s += &format!("  centre of mass {:?}\n", self.centre_of_mass);
        match &self.energy {
            Some(e) => {
                s += &format!(
                    "  energies at t = {} ({}): kin {:.6e}  pot {:.6e}  therm {:.6e}  total {:.6e}\n",
                    e.row.time, e.file, e.row.e_kin, e.row.e_pot, e.row.e_therm, e.row.e_total
                );
                s += &format!("  max |E(t) - E(0)| / |E(0)| over {} rows: {:.4e}\n", e.rows, e.max_rel_change);
            }
            None => s += "  no diagnostics.csv beside the snapshot: energies not reported\n",
        }
        s += "  r_lo       r_hi       r          n       rho          v_r          P/rho^gamma\n";
        for b in &self.profile {
            s += &format!(
                "  {:<10.4e} {:<10.4e} {:<10.4e} {:>7} {:<12.5e} {:<12.5e} {:<12.5e}\n",
                b.r_lo, b.r_hi, b.r, b.n, b.rho, b.v_r, b.entropy
            );
        }
        s
    }
}

/// log10 density, radial velocity and log10 entropy against log10 r: particles in grey, the
/// binned profile as a line with its bins marked.
pub fn figure(gas: &GasData, r: &EvrardResult) -> Figure {
    let com = Vec3::from(r.centre_of_mass);
    let g = r.gamma;
    let d: Vec<Vec3> = gas.pos.iter().map(|x| x - com).collect();
    let sel: Vec<usize> = (0..gas.len()).filter(|&i| d[i].norm() > 0.0).collect();
    let pr: Vec<f64> = sel.iter().map(|&i| d[i].norm().log10()).collect();
    let lr: Vec<f64> = r.profile.iter().map(|b| b.r.log10()).collect();
    let title = format!("EVRARD T = {:.3}", r.time);
    let panel = |name: &str, particles: Vec<f64>, y: Vec<f64>, c| {
        Panel::new(&title, "LOG10 r", name)
            .with(Series::points(pr.clone(), particles, GREY, 1, "particles"))
            .with(Series::line(lr.clone(), y.clone(), c, 2, "binned"))
            .with(Series::points(lr.clone(), y, BLACK, 4, ""))
    };
    Figure::new(
        1500,
        500,
        3,
        vec![
            panel(
                "LOG10 DENSITY",
                sel.iter().map(|&i| gas.rho[i].log10()).collect(),
                r.profile.iter().map(|b| b.rho.log10()).collect(),
                BLUE,
            ),
            panel(
                "V_R",
                sel.iter().map(|&i| gas.vel[i].dot(&d[i]) / d[i].norm()).collect(),
                r.profile.iter().map(|b| b.v_r).collect(),
                RED,
            ),
            panel(
                "LOG10 P/RHO^GAMMA",
                sel.iter().map(|&i| (gas.pressure(i, g) / gas.rho[i].powf(g)).log10()).collect(),
                r.profile.iter().map(|b| b.entropy.log10()).collect(),
                GREEN,
            ),
        ],
    )
}

/// Kinetic, potential, thermal and total energy against time.
pub fn energy_figure(rows: &[EnergyRow]) -> Figure {
    let t: Vec<f64> = rows.iter().map(|r| r.time).collect();
    let col = |f: fn(&EnergyRow) -> f64| rows.iter().map(f).collect::<Vec<_>>();
    let p = Panel::new("EVRARD ENERGIES", "t", "ENERGY")
        .with(Series::line(t.clone(), col(|r| r.e_kin), RED, 2, "kinetic"))
        .with(Series::line(t.clone(), col(|r| r.e_pot), BLUE, 2, "potential"))
        .with(Series::line(t.clone(), col(|r| r.e_therm), ORANGE, 2, "thermal"))
        .with(Series::line(t, col(|r| r.e_total), GREY, 2, "total"));
    Figure::new(900, 600, 1, vec![p])
}

#[cfg(test)]
mod tests {
    use super::super::mean;
    use super::*;

    /// A shell-by-shell sphere with rho = 1 / (2 pi r) (Evrard's profile, M = R = 1), radial
    /// velocity -r and u = 0.05: the binned density matches 1 / (2 pi r) at the mean radius, the
    /// radial velocity is -r, the entropy (gamma - 1) u rho^(1 - gamma), and the centre of mass
    /// is found when the sphere is displaced.
    #[test]
    fn profiles_of_a_known_sphere() {
        let (g, u) = (5.0 / 3.0, 0.05);
        let mut gas = GasData::default();
        let offset = Vec3::new(3.0, -1.0, 2.0);
        let (nr, nphi, nth) = (200, 24, 12);
        for k in 0..nr {
            let r = (k as f64 + 0.5) / nr as f64;
            for a in 0..nphi {
                for b in 0..nth {
                    let phi = 2.0 * std::f64::consts::PI * (a as f64 + 0.5) / nphi as f64;
                    let ct = -1.0 + 2.0 * (b as f64 + 0.5) / nth as f64;
                    let st = (1.0 - ct * ct).sqrt();
                    let n = Vec3::new(st * phi.cos(), st * phi.sin(), ct);
                    let rho = 1.0 / (2.0 * std::f64::consts::PI * r);
                    gas.pos.push(offset + n * r);
                    gas.vel.push(-n * r);
                    gas.mass.push(1.0);
                    gas.rho.push(rho);
                    gas.u.push(u);
                    gas.h.push(0.05);
                }
            }
        }
        let res = analyze_evrard(&gas, 0.8, g, 20).unwrap();
        for (c, o) in res.centre_of_mass.iter().zip(offset.iter()) {
            assert!((c - o).abs() < 1e-9, "{:?}", res.centre_of_mass);
        }
        assert!(res.profile.len() > 10);
        for b in &res.profile {
            // every particle of a shell has the same r, so the bin means are exact
            let rho = mean(
                gas.rho
                    .iter()
                    .zip(&gas.pos)
                    .filter(|(_, x)| {
                        let r = (*x - offset).norm();
                        r >= b.r_lo && r < b.r_hi
                    })
                    .map(|(d, _)| *d),
            );
            assert!((b.rho - rho).abs() < 1e-9 * rho);
            assert!(b.r >= b.r_lo && b.r <= b.r_hi);
            assert!((b.v_r + b.r).abs() < 1e-9, "{b:?}");
            let a = (g - 1.0) * u * b.rho.powf(1.0 - g);
            assert!((b.entropy - a).abs() < 0.1 * a, "{b:?}");
            let analytic = 1.0 / (2.0 * std::f64::consts::PI * b.r);
            assert!((b.rho - analytic).abs() < 0.1 * analytic, "{b:?}");
        }
        assert!(res.text().contains("no analytic"));
    }

    /// diagnostics.csv: columns by name, nearest row, and the largest relative energy change.
    #[test]
    fn reads_diagnostics_and_energy_drift() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("diagnostics.csv");
        let mut s = String::from(crate::diagnostics::CSV_HEADER);
        s.push('\n');
        for (k, e) in [-0.7, -0.707, -0.693, -0.7].iter().enumerate() {
            s += &format!("{k},{},0.01,10,1,0.1,{},0.2,0,{e},0,0,0,0,0,0\n", 0.5 * k as f64, e - 0.3);
        }
        std::fs::write(&path, s).unwrap();
        let rows = read_diagnostics(&path).unwrap();
        assert_eq!(rows.len(), 4);
        let e = energy_summary(&rows, 0.6, "d").unwrap();
        assert_eq!(e.row.time, 0.5);
        assert!((e.row.e_pot - (-1.007)).abs() < 1e-12);
        assert!((e.max_rel_change - 0.01).abs() < 1e-12, "{}", e.max_rel_change);
        std::fs::write(&path, "step,time\n0,1\n").unwrap();
        assert!(matches!(read_diagnostics(&path), Err(SimError::Input { .. })));
    }
}
