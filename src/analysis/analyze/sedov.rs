//! Sedov-Taylor blast in a periodic box, exploded at the box centre, against the similarity
//! solution of `analysis::sedov` (Sedov 1959; shock radius R = xi0 (E t^2 / rho0)^(1/5),
//! xi0 = 1.15167 for gamma = 5/3, Kamm & Timmes 2007). rho0 = total gas mass / box volume and
//! E = total kinetic + thermal energy of the snapshot (both conserved).

use super::{finite, mean, GasData};
use crate::analysis::plot::{Figure, Panel, Series, BLUE, GREY, RED};
use crate::analysis::sedov::Sedov;
use crate::error::{Result, SimError};
use crate::math::Vec3;
use serde::Serialize;

/// Definition of the L1 norm reported, also written into the output.
pub const L1_DEFINITION: &str =
    "mean over non-empty radial bins with centre r < 1.5 r_shock of |mean particle density in the bin - rho_exact(bin centre)|";
/// Definition of the measured shock radius.
pub const SHOCK_DEFINITION: &str = "centre of the radial bin with the highest mean density";
/// Definition of the measured shock front.
pub const FRONT_DEFINITION: &str = "outermost radius outside the peak bin where the mean particle density in bins of a tenth of the bin width falls through (peak + rho0) / 2, interpolated linearly between their centres";
/// Fine bins per radial bin for locating the front.
const FRONT_SUBBINS: usize = 10;

/// One radial bin (means over its particles) and the exact values at its centre.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RadialBin {
    pub r: f64,
    pub n: usize,
    pub rho: f64,
    pub rho_exact: f64,
    pub v_r: f64,
    pub v_r_exact: f64,
    pub p: f64,
    pub p_exact: f64,
}

/// Figures of merit of one Sedov snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct SedovResult {
    /// Snapshot analysed (empty when the analysis is called on arrays from Rust).
    pub file: String,
    pub time: f64,
    pub gamma: f64,
    pub rho0: f64,
    pub energy: f64,
    pub bin: f64,
    pub centre: [f64; 3],
    pub r_shock_exact: f64,
    pub shock_definition: String,
    pub r_shock_measured: Option<f64>,
    /// (measured - exact) / exact.
    pub r_shock_rel_dev: Option<f64>,
    /// The shock front at half height: a discontinuity smoothed over a few particle spacings
    /// is located to a fraction of a bin, where the peak bin is quantised to the bin width.
    pub front_definition: String,
    pub r_front: Option<f64>,
    /// (r_front - exact) / exact.
    pub r_front_rel_dev: Option<f64>,
    pub peak_density: Option<f64>,
    /// Strong-shock jump rho0 (gamma + 1) / (gamma - 1).
    pub peak_density_exact: f64,
    pub l1_definition: String,
    pub l1_rho: Option<f64>,
    pub n_bins_l1: usize,
    pub profile: Vec<RadialBin>,
}

/// Distance vectors from the box centre with periodic wrapping (nearest image).
pub(crate) fn offsets(gas: &GasData, box_size: [f64; 3], centre: [f64; 3]) -> Vec<Vec3> {
    gas.pos
        .iter()
        .map(|x| {
            let mut d = Vec3::zeros();
            for k in 0..3 {
                let l = box_size[k];
                let v = x[k] - centre[k];
                d[k] = v - l * (v / l).round();
            }
            d
        })
        .collect()
}

/// Analyse the blast in `gas` at `time` for a periodic box `box_size`, radial bins of width `bin`.
pub fn analyze_sedov(gas: &GasData, time: f64, box_size: [f64; 3], gamma: f64, bin: f64) -> Result<SedovResult> {
    gas.check()?;
    if !(time > 0.0) {
        return Err(SimError::Usage(format!("Header/Time = {time}: the Sedov analysis needs t > 0")));
    }
    if !(bin > 0.0) || box_size.iter().any(|l| !(*l > 0.0)) {
        return Err(SimError::Usage(format!("bin {bin} and box {box_size:?} must be positive")));
    }
    let n = gas.len();
    let volume = box_size[0] * box_size[1] * box_size[2];
    let rho0 = gas.mass.iter().sum::<f64>() / volume;
    let energy: f64 = (0..n).map(|i| gas.mass[i] * (0.5 * gas.vel[i].norm_squared() + gas.u[i])).sum();
    let centre = box_size.map(|l| 0.5 * l);
    let sedov = Sedov::new(gamma);
    let r_shock_exact = sedov.shock_radius(energy, time, rho0);
    let d = offsets(gas, box_size, centre);
    let r_max = 0.5 * box_size.iter().copied().fold(f64::INFINITY, f64::min);
    let nb = ((r_max / bin).floor() as usize).max(1);
    let mut acc = vec![[0.0; 4]; nb];
    for (i, di) in d.iter().enumerate() {
        let r = di.norm();
        let k = (r / bin) as usize;
        if k >= nb {
            continue;
        }
        let v_r = if r > 0.0 { gas.vel[i].dot(di) / r } else { 0.0 };
        let v = [1.0, gas.rho[i], v_r, gas.pressure(i, gamma)];
        for c in 0..4 {
            acc[k][c] += v[c];
        }
    }
    let profile: Vec<RadialBin> = acc
        .iter()
        .enumerate()
        .filter(|(_, a)| a[0] > 0.0)
        .map(|(k, a)| {
            let r = (k as f64 + 0.5) * bin;
            let (rho_e, v_e, p_e) = sedov.profile(r, energy, time, rho0);
            RadialBin {
                r,
                n: a[0] as usize,
                rho: a[1] / a[0],
                rho_exact: rho_e,
                v_r: a[2] / a[0],
                v_r_exact: v_e,
                p: a[3] / a[0],
                p_exact: p_e,
            }
        })
        .collect();
    let peak = profile.iter().max_by(|a, b| a.rho.total_cmp(&b.rho));
    let r_shock_measured = peak.map(|b| b.r);
    let radii: Vec<f64> = d.iter().map(|v| v.norm()).collect();
    let r_front = peak.and_then(|p| half_height_front(&radii, &gas.rho, bin, p.r + 0.5 * bin, (p.rho + rho0) / 2.0));
    let l1_bins: Vec<&RadialBin> = profile.iter().filter(|b| b.r < 1.5 * r_shock_exact).collect();
    Ok(SedovResult {
        file: String::new(),
        time,
        gamma,
        rho0,
        energy,
        bin,
        centre,
        r_shock_exact,
        shock_definition: SHOCK_DEFINITION.into(),
        r_shock_measured,
        r_shock_rel_dev: r_shock_measured.map(|r| (r - r_shock_exact) / r_shock_exact),
        front_definition: FRONT_DEFINITION.into(),
        r_front,
        r_front_rel_dev: r_front.map(|r| (r - r_shock_exact) / r_shock_exact),
        peak_density: peak.map(|b| b.rho),
        peak_density_exact: rho0 * (gamma + 1.0) / (gamma - 1.0),
        l1_definition: L1_DEFINITION.into(),
        l1_rho: finite(mean(l1_bins.iter().map(|b| (b.rho - b.rho_exact).abs()))),
        n_bins_l1: l1_bins.len(),
        profile,
    })
}

/// The first radius beyond `r_start - bin` (the inner edge of the peak bin) where the mean of
/// `rho` over particles in fine bins of width bin / FRONT_SUBBINS falls below `half`,
/// interpolated linearly between the centres of the last fine bin above and the first below.
fn half_height_front(radii: &[f64], rho: &[f64], bin: f64, r_start: f64, half: f64) -> Option<f64> {
    let fine = bin / FRONT_SUBBINS as f64;
    let r0 = r_start - bin;
    let nf = 4 * FRONT_SUBBINS;
    let mut acc = vec![(0usize, 0.0f64); nf];
    for (&r, &d) in radii.iter().zip(rho) {
        if r >= r0 {
            let k = ((r - r0) / fine) as usize;
            if k < nf {
                acc[k].0 += 1;
                acc[k].1 += d;
            }
        }
    }
    let means: Vec<(f64, f64)> = acc
        .iter()
        .enumerate()
        .filter(|(_, a)| a.0 > 0)
        .map(|(k, a)| (r0 + (k as f64 + 0.5) * fine, a.1 / a.0 as f64))
        .collect();
    // the last fine bin above half height that is followed by one below it
    let above = means.iter().rposition(|m| m.1 >= half)?;
    let (a, b) = (means[above], *means.get(above + 1)?);
    Some(a.0 + (b.0 - a.0) * (a.1 - half) / (a.1 - b.1))
}

impl SedovResult {
    /// Text table.
    pub fn text(&self) -> String {
        let o = super::opt;
        let mut s = format!("sedov  {}  t = {}  gamma = {}\n", self.file, self.time, self.gamma);
        s += &format!(
            "  rho0 = {:.6e}  E = {:.6e}  centre {:?}  bin {}\n",
            self.rho0, self.energy, self.centre, self.bin
        );
        s += &format!(
            "  shock radius  exact {:.6}  measured {} ({})  rel. dev. {}\n",
            self.r_shock_exact,
            o(self.r_shock_measured),
            self.shock_definition,
            o(self.r_shock_rel_dev)
        );
        s += &format!(
            "  shock front   measured {} ({})  rel. dev. {}\n",
            o(self.r_front),
            self.front_definition,
            o(self.r_front_rel_dev)
        );
        s += &format!(
            "  peak density  measured {}  strong-shock jump {:.6}\n",
            o(self.peak_density),
            self.peak_density_exact
        );
        s += &format!("  L1 density {} over {} bins: {}\n", o(self.l1_rho), self.n_bins_l1, self.l1_definition);
        s += "  r         n       rho        rho_exact  v_r        v_r_exact  P          P_exact\n";
        for b in &self.profile {
            s += &format!(
                "  {:<9.4} {:>7} {:<10.5} {:<10.5} {:<10.5} {:<10.5} {:<10.5} {:<10.5}\n",
                b.r, b.n, b.rho, b.rho_exact, b.v_r, b.v_r_exact, b.p, b.p_exact
            );
        }
        s
    }
}

/// Particle densities against r (grey), binned means (blue) and the exact profile (red).
pub fn figure(gas: &GasData, box_size: [f64; 3], r: &SedovResult) -> Figure {
    let d = offsets(gas, box_size, r.centre);
    let r_max = 0.5 * box_size.iter().copied().fold(f64::INFINITY, f64::min);
    let sedov = Sedov::new(r.gamma);
    let grid: Vec<f64> = (0..=2000).map(|k| r_max * k as f64 / 2000.0).collect();
    let exact = grid.iter().map(|&x| sedov.profile(x, r.energy, r.time, r.rho0).0).collect();
    let mut p = Panel::new(&format!("SEDOV T = {:.4}", r.time), "r", "DENSITY")
        .with(Series::points(d.iter().map(|v| v.norm()).collect(), gas.rho.clone(), GREY, 1, "particles"))
        .with(Series::line(grid, exact, RED, 2, "exact"))
        .with(Series::line(
            r.profile.iter().map(|b| b.r).collect(),
            r.profile.iter().map(|b| b.rho).collect(),
            BLUE,
            2,
            "binned",
        ));
    p.x_range = Some((0.0, r_max));
    Figure::new(900, 650, 1, vec![p])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64^3 grid in the unit box with masses, velocities and energies from the exact
    /// solution for energy `e_true` at t, densities from the solution for energy `e_rho`.
    fn synthetic(e_true: f64, e_rho: f64, t: f64) -> GasData {
        let g = 5.0 / 3.0;
        let s = Sedov::new(g);
        let n = 64;
        let dv = 1.0 / (n * n * n) as f64;
        let mut gas = GasData::default();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let x = Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) / n as f64;
                    let d = x - Vec3::repeat(0.5);
                    let r = d.norm();
                    let (rho, v, p) = s.profile(r, e_true, t, 1.0);
                    gas.pos.push(x);
                    gas.vel.push(if r > 0.0 { d * (v / r) } else { Vec3::zeros() });
                    gas.mass.push(rho * dv);
                    gas.rho.push(s.profile(r, e_rho, t, 1.0).0);
                    gas.u.push(if rho > 0.0 { p / ((g - 1.0) * rho) } else { 0.0 });
                    gas.h.push(0.03);
                }
            }
        }
        gas
    }

    /// Particles sampled from the exact solution (E = 1, t = 0.05, R = 0.3): rho0 and E are
    /// recovered to 2 %, the shock radius 1.15167 (E t^2/rho0)^(1/5) to 0.5 %, the binned
    /// peak lies within 2 bins of it, and the binned L1 is small; densities from a solution
    /// with 3x the energy (shock 25 % further out) raise the L1 more than fivefold.
    #[test]
    fn exact_profile_recovers_shock_and_shift_raises_l1() {
        let t = 0.05;
        let r = analyze_sedov(&synthetic(1.0, 1.0, t), t, [1.0; 3], 5.0 / 3.0, 0.02).unwrap();
        assert!((r.rho0 - 1.0).abs() < 0.02, "rho0 {}", r.rho0);
        assert!((r.energy - 1.0).abs() < 0.02, "E {}", r.energy);
        let exact = 1.151666 * (t * t).powf(0.2);
        assert!((r.r_shock_exact - exact).abs() < 0.005 * exact, "{} vs {exact}", r.r_shock_exact);
        let measured = r.r_shock_measured.unwrap();
        assert!((measured - exact).abs() <= 2.0 * r.bin, "peak at {measured}, shock at {exact}");
        // the front of the sampled discontinuity, to a fine bin (0.002 here, 0.7 %)
        let front = r.r_front.unwrap();
        println!("front {front:.5} against {exact:.5}");
        assert!((front - exact).abs() < 0.1 * r.bin, "front at {front}, shock at {exact}");
        assert!((r.peak_density_exact - 4.0 * r.rho0).abs() < 1e-12);
        let l1 = r.l1_rho.unwrap();
        assert!(l1 < 0.06, "L1 {l1}");
        let shifted = analyze_sedov(&synthetic(1.0, 3.0, t), t, [1.0; 3], 5.0 / 3.0, 0.02).unwrap();
        // densities of a blast with 3x the energy: their front is 3^(1/5) = 1.246 times further out
        let moved = shifted.r_front.unwrap() / (exact * 3f64.powf(0.2));
        assert!((moved - 1.0).abs() < 0.02, "shifted front off by {moved}");
        assert!(shifted.l1_rho.unwrap() > 5.0 * l1, "shifted L1 {} vs {l1}", shifted.l1_rho.unwrap());
        assert!(r.text().contains("L1 density"));
    }
}
