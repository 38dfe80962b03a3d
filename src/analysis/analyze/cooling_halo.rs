//! `galforge analyze cooling-halo`: a rotating gas halo cooling inside a fixed isothermal
//! potential (`galforge ic cooling-halo`, `external.kind = "isothermal"`) settles into a
//! rotating disk. Per snapshot, about the centre of the potential (`external.centre` from
//! /Parameters, the origin of the simulation frame when absent; positions are read with
//! Header/Shift removed) and its z axis:
//!
//! - the gas mass M and the cold fraction M(T < t_cold) / M, from PartType0/Temperature;
//! - the specific angular momentum j_z = L_z / M = sum m (x v_y - y v_x) / sum m of the cold
//!   gas and of all gas (velocities in the frame of the fixed potential);
//! - the cold gas's mass-weighted median cylindrical radius R = (x^2 + y^2)^(1/2) (for equal
//!   masses the ordinary median: the mean of the two middle radii for an even count) and its
//!   rms height (sum m z^2 / sum m)^(1/2), the disk thickness.
//!
//! A disk forms as the cold fraction grows at roughly constant j_z of the cold gas, a cold
//! median radius of order lambda r_vir (Mo, Mao & White 1998, MNRAS 295, 319) and an rms
//! height well below it.

use super::GasData;
use crate::analysis::plot::{Figure, Panel, Series, BLACK, BLUE, RED};
use crate::error::{Result, SimError};
use crate::io::ics::open_hdf5;
use crate::math::Vec3;
use serde::Serialize;
use std::path::Path;

/// Default temperature below which gas counts as cold [K].
pub const DEFAULT_T_COLD: f64 = 1e5;

/// The figures of one snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct HaloRow {
    /// Snapshot analysed (empty when called on arrays from Rust).
    pub file: String,
    pub time: f64,
    /// Centre about which radii and angular momenta are taken.
    pub centre: [f64; 3],
    pub n_gas: usize,
    pub n_cold: usize,
    pub gas_mass: f64,
    pub cold_mass: f64,
    /// cold_mass / gas_mass.
    pub cold_fraction: f64,
    /// L_z / M of all gas.
    pub j_z_all: f64,
    /// L_z / M of the cold gas (null without cold gas, as the cold-gas figures below).
    pub j_z_cold: Option<f64>,
    /// Mass-weighted median cylindrical radius of the cold gas.
    pub cold_median_radius: Option<f64>,
    /// rms z of the cold gas, (sum m z^2 / sum m)^(1/2).
    pub cold_rms_z: Option<f64>,
}

/// All snapshots, sorted by time.
#[derive(Debug, Clone, Serialize)]
pub struct HaloResult {
    /// Cold-gas threshold [K].
    pub t_cold: f64,
    pub rows: Vec<HaloRow>,
    pub note: String,
}

/// Mass-weighted median of (value, mass) pairs: the smallest value at which the cumulative mass
/// reaches half the total, or the mean of it and the next value when it reaches exactly half.
pub fn weighted_median(mut v: Vec<(f64, f64)>) -> Option<f64> {
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|p| p.1).sum();
    if v.is_empty() || !(total > 0.0) {
        return None;
    }
    let (half, tol) = (0.5 * total, 1e-12 * total);
    let mut cum = 0.0;
    for k in 0..v.len() {
        cum += v[k].1;
        if cum >= half - tol {
            if (cum - half).abs() <= tol && k + 1 < v.len() {
                return Some(0.5 * (v[k].0 + v[k + 1].0));
            }
            return Some(v[k].0);
        }
    }
    v.last().map(|p| p.0)
}

/// The figures of one snapshot's gas with temperatures `temperature` [K], about `centre`.
pub fn halo_row(gas: &GasData, temperature: &[f64], centre: Vec3, time: f64, t_cold: f64) -> Result<HaloRow> {
    gas.check()?;
    let n = gas.len();
    if temperature.len() != n {
        return Err(SimError::Usage(format!(
            "/PartType0/Temperature has {} entries for {n} gas particles",
            temperature.len()
        )));
    }
    if let Some(k) = temperature.iter().position(|t| !t.is_finite()) {
        return Err(SimError::Usage(format!("/PartType0/Temperature[{k}] = {}: must be finite", temperature[k])));
    }
    let (mut m_all, mut l_all, mut m_cold, mut l_cold, mut z2_cold) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut radii = Vec::new();
    for (i, &t) in temperature.iter().enumerate() {
        let d = gas.pos[i] - centre;
        let (m, v) = (gas.mass[i], gas.vel[i]);
        let l = m * (d.x * v.y - d.y * v.x);
        m_all += m;
        l_all += l;
        if t < t_cold {
            m_cold += m;
            l_cold += l;
            z2_cold += m * d.z * d.z;
            radii.push((d.x.hypot(d.y), m));
        }
    }
    let cold = !radii.is_empty();
    Ok(HaloRow {
        file: String::new(),
        time,
        centre: [centre.x, centre.y, centre.z],
        n_gas: n,
        n_cold: radii.len(),
        gas_mass: m_all,
        cold_mass: m_cold,
        cold_fraction: m_cold / m_all,
        j_z_all: l_all / m_all,
        j_z_cold: cold.then(|| l_cold / m_cold),
        cold_median_radius: weighted_median(radii),
        cold_rms_z: cold.then(|| (z2_cold / m_cold).sqrt()),
    })
}

/// PartType0/Temperature of a snapshot with `n` gas particles (one line naming the file and
/// the field when it is missing or malformed).
pub fn read_temperature(path: &Path, n: usize) -> Result<Vec<f64>> {
    let file = open_hdf5(path)?;
    let ds = file.dataset("PartType0/Temperature").map_err(|_| {
        SimError::input(path, "/PartType0/Temperature: dataset missing (snapshots of runs with cooling carry it)")
    })?;
    if ds.shape() != [n] {
        return Err(SimError::input(
            path,
            format!("/PartType0/Temperature: expected shape ({n},), found {:?}", ds.shape()),
        ));
    }
    let t: Vec<f64> = ds
        .read_raw()
        .map_err(|e| SimError::input(path, format!("/PartType0/Temperature: cannot read as floating point: {e}")))?;
    if let Some(k) = t.iter().position(|v| !v.is_finite()) {
        return Err(SimError::input(path, format!("/PartType0/Temperature[{k}] = {}: must be finite", t[k])));
    }
    Ok(t)
}

/// `external.centre` from /Parameters (galforge writes `external:centre` as a TOML array
/// string); the origin when it is absent.
pub fn read_centre(path: &Path) -> Result<Vec3> {
    let file = open_hdf5(path)?;
    let Ok(g) = file.group("Parameters") else { return Ok(Vec3::zeros()) };
    let Ok(s) = crate::io::h5::read_attr_str(&g, "external:centre") else { return Ok(Vec3::zeros()) };
    let bad = || SimError::input(path, format!("Parameters/external:centre = `{s}`: expected three numbers"));
    let table: toml::Table = format!("c = {s}").parse().map_err(|_| bad())?;
    let v: Vec<f64> = table
        .get("c")
        .and_then(|c| c.as_array())
        .ok_or_else(bad)?
        .iter()
        .map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
        .collect::<Option<_>>()
        .ok_or_else(bad)?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(x, y, z)),
        _ => Err(bad()),
    }
}

/// Sort the rows by time.
pub fn analyze_halo(mut rows: Vec<HaloRow>, t_cold: f64) -> HaloResult {
    rows.sort_by(|a, b| a.time.total_cmp(&b.time));
    let note = format!(
        "cold: T < {t_cold:e} K; j_z = L_z / M about the potential centre and its z axis; R_med: mass-weighted median \
         cylindrical radius of the cold gas; z_rms: (sum m z^2 / sum m)^(1/2) of the cold gas"
    );
    HaloResult { t_cold, rows, note }
}

impl HaloResult {
    /// Text table, one row per snapshot.
    pub fn text(&self) -> String {
        let mut s = format!(
            "cooling-halo  t_cold = {:e} K\n  time         M_gas        f_cold    j_z(all)     j_z(cold)    \
             R_med(cold)  z_rms(cold)  n_cold   file\n",
            self.t_cold
        );
        let o = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{v:.5e}"));
        for r in &self.rows {
            s += &format!(
                "  {:<12.5} {:<12.5e} {:<9.5} {:<12.5e} {:<12} {:<12} {:<12} {:<8} {}\n",
                r.time,
                r.gas_mass,
                r.cold_fraction,
                r.j_z_all,
                o(r.j_z_cold),
                o(r.cold_median_radius),
                o(r.cold_rms_z),
                r.n_cold,
                r.file
            );
        }
        s += &format!("  {}\n", self.note);
        s
    }
}

/// Cold fraction against time, and j_z of the cold gas and of all gas against time.
pub fn figure(r: &HaloResult) -> Figure {
    let t: Vec<f64> = r.rows.iter().map(|x| x.time).collect();
    let f: Vec<f64> = r.rows.iter().map(|x| x.cold_fraction).collect();
    let jc: Vec<f64> = r.rows.iter().map(|x| x.j_z_cold.unwrap_or(f64::NAN)).collect();
    let ja: Vec<f64> = r.rows.iter().map(|x| x.j_z_all).collect();
    let mut top = Panel::new(&format!("COLD GAS (T < {:.1e} K)", r.t_cold), "t", "COLD FRACTION")
        .with(Series::line(t.clone(), f.clone(), BLUE, 2, ""))
        .with(Series::points(t.clone(), f, BLACK, 5, "snapshots"));
    top.y_range = Some((-0.02, 1.02));
    let bottom = Panel::new("SPECIFIC ANGULAR MOMENTUM", "t", "J_Z = L_Z / M")
        .with(Series::line(t.clone(), jc.clone(), BLUE, 2, "cold gas"))
        .with(Series::points(t.clone(), jc, BLUE, 5, ""))
        .with(Series::line(t.clone(), ja.clone(), RED, 2, "all gas"))
        .with(Series::points(t, ja, RED, 5, ""));
    Figure::new(900, 1000, 1, vec![top, bottom])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A ring of 8 cold particles of mass 2 at R = 3, z = +-0.5 alternating, rotating at
    /// v_phi = 5 (j_z = 15) plus 4 hot particles of mass 1 at R = 1 counter-rotating at
    /// v_phi = 2 (j_z = -2), all about a displaced centre: every figure is exact.
    #[test]
    fn ring_of_cold_gas() {
        let c = Vec3::new(10.0, -4.0, 2.5);
        let mut gas = GasData::default();
        let mut temp = Vec::new();
        let mut add = |r: f64, z: f64, phi: f64, v_phi: f64, m: f64, t: f64| {
            let (s, co) = phi.sin_cos();
            gas.pos.push(c + Vec3::new(r * co, r * s, z));
            gas.vel.push(Vec3::new(-v_phi * s, v_phi * co, 7.0));
            gas.mass.push(m);
            gas.rho.push(1.0);
            gas.u.push(1.0);
            gas.h.push(0.1);
            temp.push(t);
        };
        for k in 0..8 {
            let z = if k % 2 == 0 { 0.5 } else { -0.5 };
            add(3.0, z, 2.0 * PI * k as f64 / 8.0, 5.0, 2.0, 1e4);
        }
        for k in 0..4 {
            add(1.0, 3.0, 2.0 * PI * k as f64 / 4.0 + 0.3, -2.0, 1.0, 1e6);
        }
        let r = halo_row(&gas, &temp, c, 1.5, DEFAULT_T_COLD).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
        assert_eq!((r.n_gas, r.n_cold), (12, 8));
        assert!(close(r.gas_mass, 20.0) && close(r.cold_mass, 16.0) && close(r.cold_fraction, 0.8), "{r:?}");
        assert!(close(r.j_z_cold.unwrap(), 15.0), "{r:?}");
        assert!(close(r.j_z_all, (16.0 * 15.0 - 4.0 * 2.0) / 20.0), "{r:?}");
        assert!(close(r.cold_median_radius.unwrap(), 3.0) && close(r.cold_rms_z.unwrap(), 0.5), "{r:?}");
        assert_eq!(r.centre, [10.0, -4.0, 2.5]);
        // nothing cold below 1e3 K: cold figures are null, j of all gas unchanged
        let none = halo_row(&gas, &temp, c, 1.5, 1e3).unwrap();
        assert_eq!((none.n_cold, none.cold_fraction), (0, 0.0));
        assert!(none.j_z_cold.is_none() && none.cold_median_radius.is_none() && none.cold_rms_z.is_none());
        assert!(close(none.j_z_all, r.j_z_all));
        assert!(halo_row(&gas, &temp[1..], c, 1.5, 1e5).is_err());
        let res = analyze_halo(vec![r, none], 1e5);
        assert!(res.text().contains("n/a"));
        assert_eq!(figure(&res).panels.len(), 2);
    }

    /// The median of equal masses is the ordinary median; heavier particles pull it.
    #[test]
    fn medians() {
        assert_eq!(weighted_median(vec![(4.0, 1.0), (1.0, 1.0), (3.0, 1.0), (2.0, 1.0)]), Some(2.5));
        assert_eq!(weighted_median(vec![(5.0, 1.0), (1.0, 1.0), (3.0, 1.0)]), Some(3.0));
        assert_eq!(weighted_median(vec![(1.0, 1.0), (2.0, 1.0), (9.0, 5.0)]), Some(9.0));
        assert_eq!(weighted_median(vec![]), None);
    }
}
