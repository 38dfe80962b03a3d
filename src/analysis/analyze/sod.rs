//! Sod (1978) shock tube: a periodic tube along x with the interface at x0 = Lx / 2 (left
//! rho = 1, P = 1; right rho = 0.125, P = 0.1; v = 0) and a mirrored interface at x = 0 = Lx,
//! which is kept out of the analysis by using only the window |x - x0| < Lx / 4. The particles
//! are compared with the exact Riemann solution (Toro 2009, chapter 4; `riemann.rs`).

use super::{finite, mean, opt, GasData};
use crate::analysis::plot::{Figure, Panel, Series, GREY, RED};
use crate::analysis::riemann::{Primitive, Riemann};
use crate::error::{Result, SimError};
use serde::Serialize;

/// Left state of the Sod problem.
pub const SOD_LEFT: Primitive = Primitive { rho: 1.0, u: 0.0, p: 1.0 };
/// Right state of the Sod problem.
pub const SOD_RIGHT: Primitive = Primitive { rho: 0.125, u: 0.0, p: 0.1 };
/// Plateau windows are shrunk by this many mean smoothing lengths on each side.
pub const PLATEAU_MARGIN_H: f64 = 1.0;

/// A plateau value measured from the particles and its exact value.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Plateau {
    /// Mean over the particles inside the shrunk plateau (null when none are inside).
    pub measured: Option<f64>,
    pub exact: f64,
    /// (measured - exact) / exact.
    pub rel_dev: Option<f64>,
    /// Particles averaged.
    pub n: usize,
}

impl Plateau {
    fn new(values: &[f64], exact: f64) -> Self {
        let measured = finite(mean(values.iter().copied()));
        Plateau { measured, exact, rel_dev: measured.map(|m| (m - exact) / exact), n: values.len() }
    }
}

/// One bin of the x profile in the window (means over its particles).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SodBin {
    pub x: f64,
    pub n: usize,
    pub rho: f64,
    pub rho_exact: f64,
    pub vx: f64,
    pub vx_exact: f64,
    pub p: f64,
    pub p_exact: f64,
}

/// Figures of merit of one Sod snapshot.
#[derive(Debug, Clone, Serialize)]
pub struct SodResult {
    /// Snapshot analysed (empty when the analysis is called on arrays from Rust).
    pub file: String,
    pub time: f64,
    pub gamma: f64,
    /// Interface position Lx / 2.
    pub x0: f64,
    /// Analysis window [x0 - Lx/4, x0 + Lx/4].
    pub window: [f64; 2],
    pub n_window: usize,
    /// Mean smoothing length (kernel support) of the particles in the window.
    pub h_mean: f64,
    /// L1 norms: mean over window particles of |q_i - q_exact(x_i)|.
    pub l1_rho: f64,
    pub l1_vx: f64,
    pub l1_p: f64,
    /// p* and u*: means over both star plateaus (rarefaction tail to contact, contact to shock,
    /// each shrunk by PLATEAU_MARGIN_H h_mean per side).
    pub p_star: Plateau,
    pub u_star: Plateau,
    /// Densities left (tail to contact) and right (contact to shock) of the contact.
    pub rho_star_left: Plateau,
    pub rho_star_right: Plateau,
    /// Exact shock position x0 + S t.
    pub shock_exact: f64,
    /// Measured shock: coming in from the right through bins of width h_mean / 2, the first
    /// bin whose mean density exceeds (rho*_R + rho_R) / 2, interpolated linearly to that level
    /// between it and the bin to its right (null if the shock is not inside the window).
    pub shock_measured: Option<f64>,
    /// Mean smoothing length of the particles within 2 h_mean of the measured shock.
    pub h_shock: Option<f64>,
    /// (shock_measured - shock_exact) / h_shock.
    pub shock_offset_h: Option<f64>,
    pub profile: Vec<SodBin>,
}

/// The exact solution at x and time t (the initial step for t <= 0).
pub fn exact_at(r: &Riemann, x: f64, x0: f64, t: f64) -> Primitive {
    if t > 0.0 {
        r.sample((x - x0) / t)
    } else if x < x0 {
        r.left
    } else {
        r.right
    }
}

/// Analyse the Sod tube in `gas` at `time` for a periodic box of length `lx` along x.
pub fn analyze_sod(gas: &GasData, time: f64, lx: f64, gamma: f64) -> Result<SodResult> {
    gas.check()?;
    if !(lx > 0.0) {
        return Err(SimError::Usage(format!("box length {lx}: must be positive")));
    }
    let rs = Riemann::solve(SOD_LEFT, SOD_RIGHT, gamma)?;
    let x0 = 0.5 * lx;
    let window = [x0 - 0.25 * lx, x0 + 0.25 * lx];
    let mut idx: Vec<(f64, usize)> =
        (0..gas.len()).map(|i| (gas.pos[i].x.rem_euclid(lx), i)).filter(|(x, _)| (x - x0).abs() < 0.25 * lx).collect();
    if idx.is_empty() {
        return Err(SimError::Usage("no particles inside the analysis window |x - Lx/2| < Lx/4".into()));
    }
    idx.sort_by(|a, b| a.0.total_cmp(&b.0));
    let h_mean = mean(idx.iter().map(|&(_, i)| gas.h[i]));
    let pr = |i: usize| gas.pressure(i, gamma);
    let ex = |x: f64| exact_at(&rs, x, x0, time);
    let l1 = |f: &dyn Fn(f64, usize) -> f64| mean(idx.iter().map(|&(x, i)| f(x, i)));
    let l1_rho = l1(&|x, i| (gas.rho[i] - ex(x).rho).abs());
    let l1_vx = l1(&|x, i| (gas.vel[i].x - ex(x).u).abs());
    let l1_p = l1(&|x, i| (pr(i) - ex(x).p).abs());

    let (_, tail) = rs.left_wave_speeds();
    let shock_speed = rs.right_wave_speeds().1;
    let m = PLATEAU_MARGIN_H * h_mean;
    let contact = x0 + rs.u_star * time;
    let in_range =
        |lo: f64, hi: f64| -> Vec<usize> { idx.iter().filter(|(x, _)| *x > lo && *x < hi).map(|&(_, i)| i).collect() };
    let a = in_range(x0 + tail * time + m, contact - m);
    let b = in_range(contact + m, x0 + shock_speed * time - m);
    let both: Vec<usize> = a.iter().chain(&b).copied().collect();
    let vals = |set: &[usize], f: &dyn Fn(usize) -> f64| set.iter().map(|&i| f(i)).collect::<Vec<_>>();
    let p_star = Plateau::new(&vals(&both, &pr), rs.p_star);
    let u_star = Plateau::new(&vals(&both, &|i| gas.vel[i].x), rs.u_star);
    let rho_star_left = Plateau::new(&vals(&a, &|i| gas.rho[i]), rs.rho_star_left);
    let rho_star_right = Plateau::new(&vals(&b, &|i| gas.rho[i]), rs.rho_star_right);

    // shock position from bins of width h_mean / 2 in the right half of the window
    let shock_exact = x0 + shock_speed * time;
    let level = 0.5 * (rs.rho_star_right + SOD_RIGHT.rho);
    let w = 0.5 * h_mean;
    let nb = ((window[1] - x0) / w).ceil().max(1.0) as usize;
    let mut sums = vec![(0.0, 0usize); nb];
    for &(x, i) in idx.iter().filter(|(x, _)| *x >= x0) {
        let k = (((x - x0) / w) as usize).min(nb - 1);
        sums[k].0 += gas.rho[i];
        sums[k].1 += 1;
    }
    let mut shock_measured = None;
    let mut prev: Option<(f64, f64)> = None;
    for k in (0..nb).rev() {
        let (s, n) = sums[k];
        if n == 0 {
            continue;
        }
        let (xc, rho) = (x0 + (k as f64 + 0.5) * w, s / n as f64);
        if rho > level {
            shock_measured = prev.map(|(xp, rp)| xc + (level - rho) / (rp - rho) * (xp - xc));
            break;
        }
        prev = Some((xc, rho));
    }
    let h_shock = shock_measured
        .and_then(|xs| finite(mean(in_range(xs - 2.0 * h_mean, xs + 2.0 * h_mean).iter().map(|&i| gas.h[i]))));
    let shock_offset_h = match (shock_measured, h_shock) {
        (Some(xs), Some(h)) => Some((xs - shock_exact) / h),
        _ => None,
    };

    // 40-bin profile over the window
    let nbin = 40;
    let bw = (window[1] - window[0]) / nbin as f64;
    let mut acc = vec![[0.0; 4]; nbin];
    for &(x, i) in &idx {
        let k = (((x - window[0]) / bw) as usize).min(nbin - 1);
        let v = [1.0, gas.rho[i], gas.vel[i].x, pr(i)];
        for c in 0..4 {
            acc[k][c] += v[c];
        }
    }
    let profile = acc
        .iter()
        .enumerate()
        .filter(|(_, a)| a[0] > 0.0)
        .map(|(k, a)| {
            let x = window[0] + (k as f64 + 0.5) * bw;
            let e = ex(x);
            SodBin {
                x,
                n: a[0] as usize,
                rho: a[1] / a[0],
                rho_exact: e.rho,
                vx: a[2] / a[0],
                vx_exact: e.u,
                p: a[3] / a[0],
                p_exact: e.p,
            }
        })
        .collect();
    Ok(SodResult {
        file: String::new(),
        time,
        gamma,
        x0,
        window,
        n_window: idx.len(),
        h_mean,
        l1_rho,
        l1_vx,
        l1_p,
        p_star,
        u_star,
        rho_star_left,
        rho_star_right,
        shock_exact,
        shock_measured,
        h_shock,
        shock_offset_h,
        profile,
    })
}

impl SodResult {
    /// Text table.
    pub fn text(&self) -> String {
        let mut s = format!("sod  {}  t = {}  gamma = {}\n", self.file, self.time, self.gamma);
        s += &format!(
            "  window {:.4} < x < {:.4}: {} particles, mean smoothing length {:.5}\n",
            self.window[0], self.window[1], self.n_window, self.h_mean
        );
        s += &format!(
            "  L1 (mean |q_i - q_exact(x_i)| over the window)  rho {:.5e}  v_x {:.5e}  P {:.5e}\n",
            self.l1_rho, self.l1_vx, self.l1_p
        );
        s += "  plateau      measured      exact         rel. dev.   particles\n";
        for (name, p) in [
            ("p*", &self.p_star),
            ("u*", &self.u_star),
            ("rho*L", &self.rho_star_left),
            ("rho*R", &self.rho_star_right),
        ] {
            s += &format!("  {name:<10} {:>12} {:>12.6} {:>12} {:>8}\n", opt(p.measured), p.exact, opt(p.rel_dev), p.n);
        }
        s += &format!(
            "  shock        measured {}  exact {:.6}  offset {} smoothing lengths\n",
            opt(self.shock_measured),
            self.shock_exact,
            opt(self.shock_offset_h)
        );
        s += "  x           n    rho       rho_exact  v_x       v_x_exact  P         P_exact\n";
        for b in &self.profile {
            s += &format!(
                "  {:<10.5} {:>4} {:<9.5} {:<10.5} {:<9.5} {:<10.5} {:<9.5} {:<9.5}\n",
                b.x, b.n, b.rho, b.rho_exact, b.vx, b.vx_exact, b.p, b.p_exact
            );
        }
        s
    }
}

/// Four panels (density, v_x, pressure, entropy P / rho^gamma) against x: particles in grey,
/// the exact solution in red.
pub fn figure(gas: &GasData, r: &SodResult) -> Figure {
    let Ok(rs) = Riemann::solve(SOD_LEFT, SOD_RIGHT, r.gamma) else {
        return Figure::new(1200, 900, 2, vec![]);
    };
    let lx = 2.0 * r.x0;
    let sel: Vec<usize> = (0..gas.len()).filter(|&i| (gas.pos[i].x.rem_euclid(lx) - r.x0).abs() < 0.25 * lx).collect();
    let xs: Vec<f64> = sel.iter().map(|&i| gas.pos[i].x.rem_euclid(lx)).collect();
    let g = r.gamma;
    let grid: Vec<f64> = (0..=2000).map(|k| r.window[0] + (r.window[1] - r.window[0]) * k as f64 / 2000.0).collect();
    let exact: Vec<Primitive> = grid.iter().map(|&x| exact_at(&rs, x, r.x0, r.time)).collect();
    type Q<'a> = (&'a str, Box<dyn Fn(usize) -> f64 + 'a>, Box<dyn Fn(&Primitive) -> f64>);
    let quantities: [Q; 4] = [
        ("DENSITY", Box::new(|i| gas.rho[i]), Box::new(|e| e.rho)),
        ("V_X", Box::new(|i| gas.vel[i].x), Box::new(|e| e.u)),
        ("PRESSURE", Box::new(|i| gas.pressure(i, g)), Box::new(|e| e.p)),
        ("P/RHO^GAMMA", Box::new(|i| gas.pressure(i, g) / gas.rho[i].powf(g)), Box::new(move |e| e.p / e.rho.powf(g))),
    ];
    let title = format!("SOD T = {:.3}", r.time);
    let panels = quantities
        .iter()
        .map(|(name, part, ex)| {
            let mut p = Panel::new(&title, "x", name)
                .with(Series::points(xs.clone(), sel.iter().map(|&i| part(i)).collect(), GREY, 2, "particles"))
                .with(Series::line(grid.clone(), exact.iter().map(ex).collect(), RED, 2, "exact"));
            p.x_range = Some((r.window[0], r.window[1]));
            p
        })
        .collect();
    Figure::new(1200, 900, 2, panels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    /// Particles at spacing dx along a tube of length 2 with the exact solution at t sampled at
    /// x - `shift` (shift = 0: the exact profile), both interfaces (x0 = 1 and the mirror at 0).
    fn synthetic(t: f64, shift: f64, h: f64) -> GasData {
        let (lx, g) = (2.0, 1.4);
        let rs = Riemann::solve(SOD_LEFT, SOD_RIGHT, g).unwrap();
        let n = 4000;
        let mut gas = GasData::default();
        for k in 0..n {
            let x = (k as f64 + 0.5) * lx / n as f64;
            let e = exact_at(&rs, x - shift, 1.0, t);
            gas.pos.push(Vec3::new(x, 0.01 * (k % 7) as f64, 0.0));
            gas.vel.push(Vec3::new(e.u, 0.0, 0.0));
            gas.mass.push(e.rho * lx / n as f64);
            gas.rho.push(e.rho);
            gas.u.push(e.p / ((g - 1.0) * e.rho));
            gas.h.push(h);
        }
        gas
    }

    /// Particles on the exact profile at t = 0.2: L1 norms vanish, plateaus are exact, and the
    /// shock is found within 0.3 smoothing lengths of x0 + S t (S = 1.752156, Toro test 1).
    #[test]
    fn exact_profile_recovers_plateaus_and_shock() {
        let r = analyze_sod(&synthetic(0.2, 0.0, 0.01), 0.2, 2.0, 1.4).unwrap();
        assert_eq!(r.x0, 1.0);
        assert!(r.l1_rho < 1e-12 && r.l1_vx < 1e-12 && r.l1_p < 1e-12, "{} {} {}", r.l1_rho, r.l1_vx, r.l1_p);
        for p in [&r.p_star, &r.u_star, &r.rho_star_left, &r.rho_star_right] {
            assert!(p.n > 50, "{p:?}");
            assert!(p.rel_dev.unwrap().abs() < 1e-12, "{p:?}");
        }
        assert!((r.p_star.exact - 0.303130).abs() < 2e-6);
        assert!((r.shock_exact - (1.0 + 0.2 * 1.752156)).abs() < 1e-6);
        let off = r.shock_offset_h.unwrap();
        assert!(off.abs() < 0.3, "shock offset {off} h");
        assert!(r.text().contains("rho*R"));
        assert_eq!(r.profile.len(), 40);
    }

    /// The same profile displaced by 0.02 (40 particle spacings, 2 h) raises the density L1 to
    /// about shift x total variation / window length, and moves the shock by 2 h.
    #[test]
    fn shifted_profile_raises_l1_and_moves_shock() {
        let r = analyze_sod(&synthetic(0.2, 0.02, 0.01), 0.2, 2.0, 1.4).unwrap();
        // jumps in density over the window: fan (1 - 0.426) roughly linear (no L1 from the
        // shift beyond slope x shift), contact 0.426 - 0.266, shock 0.266 - 0.125
        let jumps = (0.426319 - 0.265574) + (0.265574 - 0.125) + (1.0 - 0.426319);
        let expect = 0.02 * jumps / 1.0;
        assert!((r.l1_rho - expect).abs() < 0.25 * expect, "L1 {} vs about {expect}", r.l1_rho);
        let off = r.shock_offset_h.unwrap();
        assert!((off - 2.0).abs() < 0.3, "shock offset {off} h");
    }

    /// At t = 0 the exact solution is the step; the shock has not left x0.
    #[test]
    fn initial_step_is_exact() {
        let r = analyze_sod(&synthetic(0.0, 0.0, 0.01), 0.0, 2.0, 1.4).unwrap();
        assert!(r.l1_rho < 1e-12);
        assert!(r.rho_star_left.measured.is_none());
    }

    /// Zero densities and arrays of different lengths are errors, not panics.
    #[test]
    fn rejects_bad_arrays() {
        let mut g = synthetic(0.2, 0.0, 0.01);
        g.rho[3] = 0.0;
        assert!(matches!(analyze_sod(&g, 0.2, 2.0, 1.4), Err(SimError::Usage(_))));
        let mut g = synthetic(0.2, 0.0, 0.01);
        g.h.pop();
        assert!(matches!(analyze_sod(&g, 0.2, 2.0, 1.4), Err(SimError::Usage(_))));
        assert!(analyze_sod(&GasData::default(), 0.2, 2.0, 1.4).is_err());
    }
}
