//! The Gresho-Chan vortex (Gresho & Chan 1990, Int. J. Numer. Meth. Fluids 11, 621; the SPH and
//! moving-mesh form of Springel 2010, MNRAS 401, 791, section 8): a stationary vortex of
//! uniform density rho = 1 centred at (Lx/2, Ly/2) with
//!   v_phi = 5 r (r < 0.2), 2 - 5 r (0.2 <= r < 0.4), 0 (r >= 0.4),
//! held by the pressure that solves the radial balance dP/dr = rho v_phi^2 / r with P = 5 at
//! the centre:
//!   P = 5 + 12.5 r^2 (r < 0.2), 9 + 12.5 r^2 - 20 r + 4 ln(5 r) (0.2 <= r < 0.4),
//!   3 + 4 ln 2 (r >= 0.4).
//! (Equation numbers of those papers are not quoted here; the pressure is checked against the
//! balance equation in the tests.)

use super::{finite, mean, GasData};
use crate::analysis::plot::{Figure, Panel, Series, BLUE, GREY, RED};
use crate::error::{Result, SimError};
use serde::Serialize;

/// Particles and bins beyond this radius are left out of the L1 norms.
pub const R_L1: f64 = 0.5;

/// Exact azimuthal velocity at cylindrical radius r.
pub fn v_phi_exact(r: f64) -> f64 {
    if r < 0.2 {
        5.0 * r
    } else if r < 0.4 {
        2.0 - 5.0 * r
    } else {
        0.0
    }
}

/// Exact pressure at cylindrical radius r.
pub fn pressure_exact(r: f64) -> f64 {
    if r < 0.2 {
        5.0 + 12.5 * r * r
    } else if r < 0.4 {
        9.0 + 12.5 * r * r - 20.0 * r + 4.0 * (5.0 * r).ln()
    } else {
        3.0 + 4.0 * std::f64::consts::LN_2
    }
}

/// One radial bin.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct VortexBin {
    pub r: f64,
    pub n: usize,
    pub v_phi: f64,
    pub v_phi_exact: f64,
    pub p: f64,
    pub p_exact: f64,
}

/// Figures of merit of one Gresho snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct GreshoResult {
    /// Snapshot analysed (empty when the analysis is called on arrays from Rust).
    pub file: String,
    pub time: f64,
    pub gamma: f64,
    pub centre: [f64; 2],
    /// Mean over particles with r < 0.5 of |v_phi,i - v_exact(r_i)|.
    pub l1_v_phi: f64,
    /// Mean over non-empty bins with centre r < 0.5 of |binned v_phi - v_exact(bin centre)|.
    pub l1_v_phi_binned: f64,
    /// Mean over particles with r < 0.5 of |P_i - P_exact(r_i)|.
    pub l1_p: f64,
    pub n_l1: usize,
    pub bin: f64,
    pub profile: Vec<VortexBin>,
}

/// Cylindrical radius and azimuthal velocity of each particle about the box centre.
fn polar(gas: &GasData, box_size: [f64; 3]) -> (Vec<f64>, Vec<f64>) {
    let (cx, cy) = (0.5 * box_size[0], 0.5 * box_size[1]);
    let wrap = |v: f64, l: f64| v - l * (v / l).round();
    let mut r = Vec::with_capacity(gas.len());
    let mut vphi = Vec::with_capacity(gas.len());
    for (x, v) in gas.pos.iter().zip(&gas.vel) {
        let (dx, dy) = (wrap(x.x - cx, box_size[0]), wrap(x.y - cy, box_size[1]));
        let rr = dx.hypot(dy);
        r.push(rr);
        vphi.push(if rr > 0.0 { (dx * v.y - dy * v.x) / rr } else { 0.0 });
    }
    (r, vphi)
}

/// Analyse the vortex in `gas` for a periodic box `box_size` with radial bins of width `bin`.
pub fn analyze_gresho(gas: &GasData, time: f64, box_size: [f64; 3], gamma: f64, bin: f64) -> Result<GreshoResult> {
    gas.check()?;
    if !(bin > 0.0) || box_size[..2].iter().any(|l| !(*l > 0.0)) {
        return Err(SimError::Usage(format!("bin {bin} and box {box_size:?} must be positive")));
    }
    let (r, vphi) = polar(gas, box_size);
    let inner: Vec<usize> = (0..gas.len()).filter(|&i| r[i] < R_L1).collect();
    if inner.is_empty() {
        return Err(SimError::Usage(format!("no particles within r < {R_L1} of the box centre")));
    }
    let l1_v_phi = mean(inner.iter().map(|&i| (vphi[i] - v_phi_exact(r[i])).abs()));
    let l1_p = mean(inner.iter().map(|&i| (gas.pressure(i, gamma) - pressure_exact(r[i])).abs()));
    let r_max = 0.5 * box_size[0].min(box_size[1]);
    let nb = ((r_max / bin).floor() as usize).max(1);
    let mut acc = vec![[0.0; 3]; nb];
    for i in 0..gas.len() {
        let k = (r[i] / bin) as usize;
        if k < nb {
            acc[k][0] += 1.0;
            acc[k][1] += vphi[i];
            acc[k][2] += gas.pressure(i, gamma);
        }
    }
    let profile: Vec<VortexBin> = acc
        .iter()
        .enumerate()
        .filter(|(_, a)| a[0] > 0.0)
        .map(|(k, a)| {
            let rc = (k as f64 + 0.5) * bin;
            VortexBin {
                r: rc,
                n: a[0] as usize,
                v_phi: a[1] / a[0],
                v_phi_exact: v_phi_exact(rc),
                p: a[2] / a[0],
                p_exact: pressure_exact(rc),
            }
        })
        .collect();
    let l1_v_phi_binned = mean(profile.iter().filter(|b| b.r < R_L1).map(|b| (b.v_phi - b.v_phi_exact).abs()));
    Ok(GreshoResult {
        file: String::new(),
        time,
        gamma,
        centre: [0.5 * box_size[0], 0.5 * box_size[1]],
        l1_v_phi,
        l1_v_phi_binned: finite(l1_v_phi_binned).unwrap_or(0.0),
        l1_p,
        n_l1: inner.len(),
        bin,
        profile,
    })
}

impl GreshoResult {
    /// Text table.
    pub fn text(&self) -> String {
        let mut s =
            format!("gresho  {}  t = {}  gamma = {}  centre {:?}\n", self.file, self.time, self.gamma, self.centre);
        s += &format!(
            "  L1 v_phi (particles r < {R_L1}) {:.5e}  binned {:.5e}  L1 P {:.5e}  ({} particles)\n",
            self.l1_v_phi, self.l1_v_phi_binned, self.l1_p, self.n_l1
        );
        s += "  r         n       v_phi      v_exact    P          P_exact\n";
        for b in &self.profile {
            s += &format!(
                "  {:<9.4} {:>7} {:<10.5} {:<10.5} {:<10.5} {:<10.5}\n",
                b.r, b.n, b.v_phi, b.v_phi_exact, b.p, b.p_exact
            );
        }
        s
    }
}

/// v_phi and P against r: particles grey, bins blue, exact red.
pub fn figure(gas: &GasData, box_size: [f64; 3], res: &GreshoResult) -> Figure {
    let (r, vphi) = polar(gas, box_size);
    let r_max = 0.5 * box_size[0].min(box_size[1]);
    let grid: Vec<f64> = (0..=2000).map(|k| r_max * k as f64 / 2000.0).collect();
    let p: Vec<f64> = (0..gas.len()).map(|i| gas.pressure(i, res.gamma)).collect();
    let title = format!("GRESHO T = {:.3}", res.time);
    let bins_r: Vec<f64> = res.profile.iter().map(|b| b.r).collect();
    let mut a = Panel::new(&title, "r", "V_PHI")
        .with(Series::points(r.clone(), vphi, GREY, 1, "particles"))
        .with(Series::line(grid.clone(), grid.iter().map(|&x| v_phi_exact(x)).collect(), RED, 2, "exact"))
        .with(Series::line(bins_r.clone(), res.profile.iter().map(|b| b.v_phi).collect(), BLUE, 2, "binned"));
    let mut b = Panel::new(&title, "r", "PRESSURE")
        .with(Series::points(r, p, GREY, 1, "particles"))
        .with(Series::line(grid.clone(), grid.iter().map(|&x| pressure_exact(x)).collect(), RED, 2, "exact"))
        .with(Series::line(bins_r, res.profile.iter().map(|b| b.p).collect(), BLUE, 2, "binned"));
    a.x_range = Some((0.0, r_max));
    b.x_range = Some((0.0, r_max));
    Figure::new(1200, 500, 2, vec![a, b])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    /// A 200 x 200 x 1 lattice in the unit box on the exact vortex rotated by `dv` in v_phi.
    fn synthetic(dv: f64) -> GasData {
        let (n, g) = (200, 5.0 / 3.0);
        let mut gas = GasData::default();
        for i in 0..n {
            for j in 0..n {
                let x = Vec3::new((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64, 0.01);
                let (dx, dy) = (x.x - 0.5, x.y - 0.5);
                let r = dx.hypot(dy);
                let v = v_phi_exact(r) + dv;
                gas.pos.push(x);
                gas.vel.push(Vec3::new(-v * dy / r, v * dx / r, 0.0));
                gas.mass.push(1.0 / (n * n) as f64);
                gas.rho.push(1.0);
                gas.u.push(pressure_exact(r) / (g - 1.0));
                gas.h.push(0.01);
            }
        }
        gas
    }

    /// The pressure solves dP/dr = v_phi^2 / r (rho = 1) and is continuous at 0.2 and 0.4.
    #[test]
    fn pressure_balances_rotation() {
        for r in [0.05, 0.15, 0.25, 0.3, 0.39, 0.45] {
            let e = 1e-6;
            let dp = (pressure_exact(r + e) - pressure_exact(r - e)) / (2.0 * e);
            assert!((dp - v_phi_exact(r).powi(2) / r).abs() < 1e-6, "r = {r}: {dp}");
        }
        for r in [0.2, 0.4] {
            assert!((pressure_exact(r - 1e-12) - pressure_exact(r)).abs() < 1e-9);
        }
        assert!((pressure_exact(0.0) - 5.0).abs() < 1e-15);
    }

    /// The exact vortex gives L1 = 0 for v_phi and P; adding 0.05 to v_phi gives L1 = 0.05.
    #[test]
    fn exact_vortex_has_zero_l1_and_offset_is_measured() {
        let r = analyze_gresho(&synthetic(0.0), 0.0, [1.0, 1.0, 0.02], 5.0 / 3.0, 0.02).unwrap();
        assert!(r.l1_v_phi < 1e-12 && r.l1_p < 1e-12, "{} {}", r.l1_v_phi, r.l1_p);
        // binned means differ from the centre values only where the profile is curved or kinked
        assert!(r.l1_v_phi_binned < 5e-3, "{}", r.l1_v_phi_binned);
        assert!(r.n_l1 > 30_000);
        let s = analyze_gresho(&synthetic(0.05), 0.0, [1.0, 1.0, 0.02], 5.0 / 3.0, 0.02).unwrap();
        assert!((s.l1_v_phi - 0.05).abs() < 1e-9, "{}", s.l1_v_phi);
        assert!(s.text().contains("L1 v_phi"));
    }
}
