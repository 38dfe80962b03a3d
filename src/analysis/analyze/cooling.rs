//! `galforge analyze cooling`: our primordial collisional-ionisation-equilibrium cooling curve
//! (the KWH96 rates of `physics::cooling::rates`, as tabulated in the primordial table) against
//! two independent calculations of metal-free gas:
//!
//! - Wiersma, Schaye & Smith (2009, MNRAS 393, 99; "W09"), CLOUDY 07.02, the `Metal_free`
//!   group of their `z_collis.hdf5`, interpolated linearly in n_He / n_H between the two
//!   nearest of its helium bins to the helium abundance of our table (0.0789 for X = 0.76);
//! - Sutherland & Dopita (1993, ApJS 88, 253; "SD93"), zero metallicity (`mzero.cie`), whose
//!   log Lambda_net is the volume rate at n_H = 1 cm^-3, i.e. Lambda / n_H^2, quoted to 0.01 dex.
//!   SD93 has n_He / n_H = 0.064 (n_t = 1.064 n_H), less helium than X = 0.76. The
//!   `sd93_he_scaled` curve multiplies SD93 at every temperature by our own
//!   Lambda(n_He / n_H = ours) / Lambda(n_He / n_H = 0.064) from the KWH96 rates, which carries
//!   both the helium lines and the extra electrons; ours / sd93_he_scaled is therefore the
//!   KWH96 curve computed at SD93's composition over SD93.
//!
//! Our curve is the table's z row 0 and the n_H row nearest 1 cm^-3 (Compton cooling off the
//! CMB, the only density-dependent term, is negligible there above 10^4 K), at the table's
//! temperature nodes. The peaks are the largest tabulated value of each curve in
//! 1e4-3e4 K (hydrogen) and 5e4-2e5 K (He+); between nodes curves are interpolated linearly in
//! log Lambda - log T.

use crate::analysis::plot::{Figure, Panel, Series, BLACK, BLUE, GREEN, GREY, ORANGE, RED};
use crate::error::{Result, SimError};
use crate::io::ics::open_hdf5;
use crate::physics::cooling::rates;
use crate::physics::cooling::table::{CoolingTable, WIERSMA_SOURCE};
use serde::Serialize;
use std::path::Path;

/// The Sutherland & Dopita (1993) zero-metallicity CIE curve in tables/.
pub const SD93_SOURCE: &str = "sources/sd93_mzero_cols1-6.txt";
/// Helium nuclei per hydrogen nucleus of the SD93 zero-metal mixture.
pub const SD93_HELIUM_PER_HYDROGEN: f64 = 0.064;
/// Temperature window of the hydrogen peak [K].
pub const H_PEAK_WINDOW: (f64, f64) = (1e4, 3e4);
/// Temperature window of the He+ peak [K].
pub const HE_PEAK_WINDOW: (f64, f64) = (5e4, 2e5);
/// log10 T range [K] of the largest |ratio - 1|.
pub const DEVIATION_RANGE: (f64, f64) = (4.3, 8.0);

/// A cooling curve Lambda / n_H^2 [erg cm^3 s^-1] at increasing log10 T [K].
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub log_t: Vec<f64>,
    pub lambda: Vec<f64>,
}

/// One peak of a curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Peak {
    /// Temperature [K].
    pub t: f64,
    pub log_t: f64,
    /// Lambda / n_H^2 [erg cm^3 s^-1].
    pub lambda: f64,
}

/// The hydrogen and He+ peaks of one curve (null when the curve has no node in the window).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CurvePeaks {
    pub h: Option<Peak>,
    pub he_plus: Option<Peak>,
}

/// Peaks of every curve.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Peaks {
    pub ours: CurvePeaks,
    pub w09: CurvePeaks,
    pub sd93: CurvePeaks,
    pub sd93_he_scaled: CurvePeaks,
}

/// Peak heights of ours over the references.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PeakRatios {
    pub h_w09: Option<f64>,
    pub he_plus_w09: Option<f64>,
    pub h_sd93: Option<f64>,
    pub he_plus_sd93: Option<f64>,
    pub h_sd93_he_scaled: Option<f64>,
    pub he_plus_sd93_he_scaled: Option<f64>,
}

/// The curves and their ratios at one temperature.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RatioRow {
    pub log_t: f64,
    pub ours: Option<f64>,
    pub w09: Option<f64>,
    pub sd93: Option<f64>,
    pub sd93_he_scaled: Option<f64>,
    pub ours_over_w09: Option<f64>,
    pub ours_over_sd93: Option<f64>,
    pub ours_over_sd93_he_scaled: Option<f64>,
}

/// The largest |ours / reference - 1| over the reference's nodes in `DEVIATION_RANGE`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Deviation {
    pub max: f64,
    /// Where it occurs.
    pub log_t: f64,
    pub ratio: f64,
}

/// Largest deviations from each reference.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Deviations {
    pub log_t_min: f64,
    pub log_t_max: f64,
    pub w09: Option<Deviation>,
    pub sd93: Option<Deviation>,
    pub sd93_he_scaled: Option<Deviation>,
}

/// Everything `galforge analyze cooling` reports.
#[derive(Debug, Clone, Serialize)]
pub struct CoolingResult {
    pub table: String,
    pub w09_file: String,
    pub sd93_file: String,
    /// Redshift and log10 n_H [cm^-3] of the table row used.
    pub redshift: f64,
    pub log_nh: f64,
    pub hydrogen_fraction: f64,
    pub helium_per_hydrogen: f64,
    /// The W09 helium bins interpolated between and the weight of the upper one.
    pub w09_helium_bins: [f64; 2],
    pub w09_helium_weight: f64,
    pub sd93_helium_per_hydrogen: f64,
    pub peaks: Peaks,
    pub peak_ratios: PeakRatios,
    /// At log10 T = 4.0, 4.2, ..., 8.0.
    pub ratios: Vec<RatioRow>,
    pub max_deviation: Deviations,
    pub note: String,
}

/// The curves compared.
#[derive(Debug, Clone)]
pub struct CoolingCurves {
    pub ours: Curve,
    pub w09: Curve,
    pub sd93: Curve,
    pub sd93_he_scaled: Curve,
}

impl Curve {
    /// Check the curve: equal lengths, at least two nodes, increasing finite log T.
    fn check(self, what: &str) -> std::result::Result<Self, String> {
        if self.log_t.len() != self.lambda.len() || self.log_t.len() < 2 {
            return Err(format!("{what}: need at least two temperatures with one Lambda each"));
        }
        if self.log_t.iter().chain(&self.lambda).any(|v| !v.is_finite()) || self.log_t.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(format!("{what}: temperatures must increase and every value must be finite"));
        }
        Ok(self)
    }

    /// Lambda at log10 T `lt`, linear in log Lambda - log T between nodes (linear in Lambda
    /// where a node is not positive); None outside the curve.
    pub fn at(&self, lt: f64) -> Option<f64> {
        let (xs, ys) = (&self.log_t, &self.lambda);
        let tol = 1e-9;
        if xs.is_empty() || lt < xs[0] - tol || lt > xs[xs.len() - 1] + tol {
            return None;
        }
        if xs.len() == 1 {
            return Some(ys[0]);
        }
        let k = xs.partition_point(|&v| v <= lt).saturating_sub(1).min(xs.len() - 2);
        let w = ((lt - xs[k]) / (xs[k + 1] - xs[k])).clamp(0.0, 1.0);
        let (a, b) = (ys[k], ys[k + 1]);
        Some(if a > 0.0 && b > 0.0 { (a.ln() + w * (b.ln() - a.ln())).exp() } else { a + w * (b - a) })
    }

    /// The largest node in `t_lo <= T <= t_hi` [K].
    pub fn peak(&self, (t_lo, t_hi): (f64, f64)) -> Option<Peak> {
        let (lo, hi) = (t_lo.log10() - 1e-9, t_hi.log10() + 1e-9);
        (0..self.log_t.len())
            .filter(|&i| self.log_t[i] >= lo && self.log_t[i] <= hi)
            .max_by(|&i, &j| self.lambda[i].total_cmp(&self.lambda[j]))
            .map(|i| Peak { t: 10f64.powf(self.log_t[i]), log_t: self.log_t[i], lambda: self.lambda[i] })
    }

    fn peaks(&self) -> CurvePeaks {
        CurvePeaks { h: self.peak(H_PEAK_WINDOW), he_plus: self.peak(HE_PEAK_WINDOW) }
    }
}

/// ours / reference interpolated to every node of `reference` in `DEVIATION_RANGE`, and the
/// largest |ratio - 1| among them.
pub fn max_deviation(ours: &Curve, reference: &Curve) -> Option<Deviation> {
    let (lo, hi) = DEVIATION_RANGE;
    let mut best: Option<Deviation> = None;
    for (&lt, &r) in reference.log_t.iter().zip(&reference.lambda) {
        if lt < lo - 1e-9 || lt > hi + 1e-9 || r == 0.0 {
            continue;
        }
        let Some(o) = ours.at(lt) else { continue };
        let ratio = o / r;
        let d = (ratio - 1.0).abs();
        if best.is_none_or(|b| d > b.max) {
            best = Some(Deviation { max: d, log_t: lt, ratio });
        }
    }
    best
}

/// Our curve: z row 0 and the n_H row nearest 1 cm^-3 of a primordial table, at its
/// temperature nodes. Returns the curve, the redshift and the log10 n_H of the row.
pub fn ours_curve(t: &CoolingTable) -> std::result::Result<(Curve, f64, f64), String> {
    if t.model != "primordial-cie" {
        return Err(format!("table model is `{}`: analyze cooling compares a `primordial-cie` table", t.model));
    }
    let inh = (0..t.log_nh.len()).min_by(|&a, &b| t.log_nh[a].abs().total_cmp(&t.log_nh[b].abs())).unwrap_or(0);
    let lambda = (0..t.log_t.len()).map(|it| t.base.lambda[t.index(0, inh, it)]).collect();
    let c = Curve { log_t: t.log_t.clone(), lambda }.check("lambda_net")?;
    Ok((c, t.redshift[0], t.log_nh[inh]))
}

/// The W09 metal-free curve interpolated linearly in n_He / n_H to `y` between the two nearest
/// helium bins (extrapolated from the end pair outside them). Returns the curve, the two bins
/// and the weight of the upper one.
pub fn read_w09(path: &Path, y: f64) -> Result<(Curve, [f64; 2], f64)> {
    let bad = |m: String| SimError::input(path, m);
    let file = open_hdf5(path)?;
    let read = |name: &str| -> Result<Vec<f64>> {
        file.dataset(name).and_then(|d| d.read_raw::<f64>()).map_err(|e| bad(format!("dataset `{name}`: {e}")))
    };
    let t = read("Metal_free/Temperature_bins")?;
    let y_bins = read("Metal_free/Helium_number_ratio_bins")?;
    let lam = read("Metal_free/Net_Cooling")?;
    let n_t = t.len();
    if y_bins.len() < 2 || lam.len() != y_bins.len() * n_t || y_bins.windows(2).any(|w| w[1] <= w[0]) {
        return Err(bad(format!(
            "Metal_free/Net_Cooling has {} entries: expected (helium bins {}) x (temperature bins {n_t}), \
             helium bins increasing",
            lam.len(),
            y_bins.len()
        )));
    }
    if let Some(k) = t.iter().position(|&v| !(v > 0.0)) {
        return Err(bad(format!("Metal_free/Temperature_bins[{k}] = {}: must be positive", t[k])));
    }
    let k = y_bins.windows(2).position(|w| y <= w[1]).unwrap_or(y_bins.len() - 2);
    let w = (y - y_bins[k]) / (y_bins[k + 1] - y_bins[k]);
    let lambda = (0..n_t).map(|i| (1.0 - w) * lam[k * n_t + i] + w * lam[(k + 1) * n_t + i]).collect();
    let c =
        Curve { log_t: t.iter().map(|v| v.log10()).collect(), lambda }.check("Metal_free/Net_Cooling").map_err(bad)?;
    Ok((c, [y_bins[k], y_bins[k + 1]], w))
}

/// The SD93 table: `#` comments, then rows of log T, n_e, n_H, n_t, log Lambda_net, ...;
/// Lambda_net is the volume rate at n_H = 1, returned as Lambda / n_H^2 = 10^(log Lambda_net) / n_H^2.
pub fn read_sd93(path: &Path) -> Result<Curve> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::input(path, format!("cannot read: {e}")))?;
    let (mut log_t, mut lambda) = (vec![], vec![]);
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<f64> = line.split_whitespace().map_while(|s| s.parse().ok()).collect();
        if f.len() < 5 || !(f[2] > 0.0) {
            return Err(SimError::input(
                path,
                format!("line {}: expected numbers log T, n_e, n_H > 0, n_t, log Lambda_net", n + 1),
            ));
        }
        log_t.push(f[0]);
        lambda.push(10f64.powf(f[4]) / (f[2] * f[2]));
    }
    Curve { log_t, lambda }.check("log T, log Lambda_net").map_err(|m| SimError::input(path, m))
}

/// SD93 scaled at every node by the KWH96 Lambda(y) / Lambda(0.064) at n_H = 1, z = 0.
pub fn he_scaled(sd93: &Curve, y: f64) -> Curve {
    let x_of = |y: f64| 1.0 / (1.0 + 4.0 * y);
    let lambda = sd93
        .log_t
        .iter()
        .zip(&sd93.lambda)
        .map(|(&lt, &l)| {
            let t = 10f64.powf(lt);
            let ours = rates::primordial_cie(t, 1.0, 0.0, x_of(y)).0;
            let theirs = rates::primordial_cie(t, 1.0, 0.0, x_of(SD93_HELIUM_PER_HYDROGEN)).0;
            l * ours / theirs
        })
        .collect();
    Curve { log_t: sd93.log_t.clone(), lambda }
}

/// Read the three curves: the table at `table`, W09 and SD93 from `sources_dir` (tables/).
pub fn load_curves(table: &Path, tables_dir: &Path) -> Result<(CoolingCurves, CoolingResult)> {
    let t = CoolingTable::read(table)?;
    let (ours, redshift, log_nh) = ours_curve(&t).map_err(|m| SimError::input(table, m))?;
    let y = rates::helium_per_hydrogen(t.hydrogen_fraction);
    let w09_file = tables_dir.join(WIERSMA_SOURCE);
    let (w09, bins, weight) = read_w09(&w09_file, y)?;
    let sd93_file = tables_dir.join(SD93_SOURCE);
    let sd93 = read_sd93(&sd93_file)?;
    let sd93_he_scaled = he_scaled(&sd93, y);
    let curves = CoolingCurves { ours, w09, sd93, sd93_he_scaled };
    let mut r = compare(&curves);
    r.table = table.display().to_string();
    r.w09_file = w09_file.display().to_string();
    r.sd93_file = sd93_file.display().to_string();
    r.redshift = redshift;
    r.log_nh = log_nh;
    r.hydrogen_fraction = t.hydrogen_fraction;
    r.helium_per_hydrogen = y;
    r.w09_helium_bins = bins;
    r.w09_helium_weight = weight;
    r.note = format!(
        "ours: KWH96 rates (Cen 1992) at z = {redshift}, log n_H = {log_nh}; \
         W09: CLOUDY 07.02 metal-free CIE at n_He/n_H = {y:.4}; \
         SD93: zero metallicity at n_He/n_H = {SD93_HELIUM_PER_HYDROGEN} (log Lambda quoted to 0.01 dex); \
         sd93_he_scaled: SD93 times KWH96 Lambda(n_He/n_H = {y:.4}) / Lambda({SD93_HELIUM_PER_HYDROGEN}); \
         peaks are the largest nodes in 1e4-3e4 K and 5e4-2e5 K"
    );
    Ok((curves, r))
}

/// Peaks, ratios at log T = 4.0, 4.2, ..., 8.0 and the largest deviations (file names and
/// table metadata left empty).
pub fn compare(c: &CoolingCurves) -> CoolingResult {
    let div = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b != 0.0 => Some(a / b),
        _ => None,
    };
    let peaks = Peaks {
        ours: c.ours.peaks(),
        w09: c.w09.peaks(),
        sd93: c.sd93.peaks(),
        sd93_he_scaled: c.sd93_he_scaled.peaks(),
    };
    let l = |p: Option<Peak>| p.map(|p| p.lambda);
    let peak_ratios = PeakRatios {
        h_w09: div(l(peaks.ours.h), l(peaks.w09.h)),
        he_plus_w09: div(l(peaks.ours.he_plus), l(peaks.w09.he_plus)),
        h_sd93: div(l(peaks.ours.h), l(peaks.sd93.h)),
        he_plus_sd93: div(l(peaks.ours.he_plus), l(peaks.sd93.he_plus)),
        h_sd93_he_scaled: div(l(peaks.ours.h), l(peaks.sd93_he_scaled.h)),
        he_plus_sd93_he_scaled: div(l(peaks.ours.he_plus), l(peaks.sd93_he_scaled.he_plus)),
    };
    let ratios = (0..=20)
        .map(|k| {
            let lt = (40 + 2 * k) as f64 / 10.0;
            let (o, w, s, sh) = (c.ours.at(lt), c.w09.at(lt), c.sd93.at(lt), c.sd93_he_scaled.at(lt));
            RatioRow {
                log_t: lt,
                ours: o,
                w09: w,
                sd93: s,
                sd93_he_scaled: sh,
                ours_over_w09: div(o, w),
                ours_over_sd93: div(o, s),
                ours_over_sd93_he_scaled: div(o, sh),
            }
        })
        .collect();
    let max_deviation = Deviations {
        log_t_min: DEVIATION_RANGE.0,
        log_t_max: DEVIATION_RANGE.1,
        w09: max_deviation(&c.ours, &c.w09),
        sd93: max_deviation(&c.ours, &c.sd93),
        sd93_he_scaled: max_deviation(&c.ours, &c.sd93_he_scaled),
    };
    CoolingResult {
        table: String::new(),
        w09_file: String::new(),
        sd93_file: String::new(),
        redshift: 0.0,
        log_nh: 0.0,
        hydrogen_fraction: 0.0,
        helium_per_hydrogen: 0.0,
        w09_helium_bins: [0.0; 2],
        w09_helium_weight: 0.0,
        sd93_helium_per_hydrogen: SD93_HELIUM_PER_HYDROGEN,
        peaks,
        peak_ratios,
        ratios,
        max_deviation,
        note: String::new(),
    }
}

fn e(x: Option<f64>) -> String {
    x.map_or("n/a".into(), |v| format!("{v:.3e}"))
}

fn f(x: Option<f64>) -> String {
    x.map_or("n/a".into(), |v| format!("{v:.3}"))
}

impl CoolingResult {
    /// Text table.
    pub fn text(&self) -> String {
        let mut s = format!(
            "cooling  {}  (z = {}, log n_H = {}, X = {}, n_He/n_H = {:.4})\n  \
             W09 {} (He bins {:.5}, {:.5}, weight {:.3})\n  SD93 {} (n_He/n_H = {})\n",
            self.table,
            self.redshift,
            self.log_nh,
            self.hydrogen_fraction,
            self.helium_per_hydrogen,
            self.w09_file,
            self.w09_helium_bins[0],
            self.w09_helium_bins[1],
            self.w09_helium_weight,
            self.sd93_file,
            self.sd93_helium_per_hydrogen
        );
        s += "  peaks [erg cm^3 s^-1 @ K]    H (1e4-3e4 K)                 He+ (5e4-2e5 K)\n";
        let p = |x: Option<Peak>| {
            x.map_or("n/a".to_string(), |p| format!("{:.3e} @ {:.3e} (10^{:.3})", p.lambda, p.t, p.log_t))
        };
        let pk = &self.peaks;
        for (name, c) in
            [("ours (KWH96)", pk.ours), ("W09", pk.w09), ("SD93", pk.sd93), ("SD93 He-scaled", pk.sd93_he_scaled)]
        {
            s += &format!("  {:<28} {:<29} {}\n", name, p(c.h), p(c.he_plus));
        }
        let r = &self.peak_ratios;
        s += &format!(
            "  peak ratios H, He+: ours/W09 {}, {}  ours/SD93 {}, {}  ours/SD93 He-scaled {}, {}\n",
            f(r.h_w09),
            f(r.he_plus_w09),
            f(r.h_sd93),
            f(r.he_plus_sd93),
            f(r.h_sd93_he_scaled),
            f(r.he_plus_sd93_he_scaled)
        );
        s += "  log T  ours       W09        SD93       SD93 He-sc  ours/W09  ours/SD93  ours/SD93 He-sc\n";
        for row in &self.ratios {
            s += &format!(
                "  {:<6.1} {:<10} {:<10} {:<10} {:<11} {:<9} {:<10} {}\n",
                row.log_t,
                e(row.ours),
                e(row.w09),
                e(row.sd93),
                e(row.sd93_he_scaled),
                f(row.ours_over_w09),
                f(row.ours_over_sd93),
                f(row.ours_over_sd93_he_scaled)
            );
        }
        let d = &self.max_deviation;
        let dev = |x: Option<Deviation>| {
            x.map_or("n/a".to_string(), |d| format!("{:.3} at log T {:.2} (ratio {:.3})", d.max, d.log_t, d.ratio))
        };
        s += &format!(
            "  max |ratio - 1| over log T {}-{}: W09 {}; SD93 {}; SD93 He-scaled {}\n  {}\n",
            d.log_t_min,
            d.log_t_max,
            dev(d.w09),
            dev(d.sd93),
            dev(d.sd93_he_scaled),
            self.note
        );
        s
    }
}

/// Top: log10 Lambda against log10 T over 1e4-1e8 K for the three curves (and SD93 scaled to
/// our helium); bottom: ours / W09 and ours / SD93 at the references' nodes with lines at 1
/// and 1 +- 0.25. The plot axes are linear, so the top panel shows log10 values.
pub fn figure(c: &CoolingCurves) -> Figure {
    let (lo, hi) = (4.0 - 1e-9, 8.0 + 1e-9);
    let log_curve = |cv: &Curve| -> (Vec<f64>, Vec<f64>) {
        (0..cv.log_t.len())
            .filter(|&i| cv.log_t[i] >= lo && cv.log_t[i] <= hi)
            .map(|i| (cv.log_t[i], if cv.lambda[i] > 0.0 { cv.lambda[i].log10() } else { f64::NAN }))
            .unzip()
    };
    let ratio = |r: &Curve| -> (Vec<f64>, Vec<f64>) {
        (0..r.log_t.len())
            .filter(|&i| r.log_t[i] >= lo && r.log_t[i] <= hi)
            .map(|i| (r.log_t[i], c.ours.at(r.log_t[i]).map_or(f64::NAN, |o| o / r.lambda[i])))
            .unzip()
    };
    let mut top =
        Panel::new("PRIMORDIAL CIE COOLING, Z = 0, N_H = 1 CM^-3", "LOG10 T (K)", "LOG10 LAMBDA/N_H^2 (ERG CM^3/S)");
    for (cv, col, w, name) in [
        (&c.sd93_he_scaled, ORANGE, 1, "SD93 HE-SCALED"),
        (&c.sd93, GREEN, 2, "SD93"),
        (&c.w09, BLUE, 2, "W09 (CLOUDY)"),
        (&c.ours, RED, 2, "OURS (KWH96)"),
    ] {
        let (x, y) = log_curve(cv);
        top = top.with(Series::line(x, y, col, w, name));
    }
    top.x_range = Some((4.0, 8.0));
    let mut bottom = Panel::new("RATIOS, LINES AT 1 +- 0.25", "LOG10 T (K)", "OURS / REFERENCE");
    for (y, col) in [(0.75, GREY), (1.25, GREY), (1.0, BLACK)] {
        bottom = bottom.with(Series::line(vec![4.0, 8.0], vec![y, y], col, 1, ""));
    }
    for (cv, col, w, name) in [
        (&c.sd93_he_scaled, ORANGE, 1, "OURS/SD93 HE-SCALED"),
        (&c.sd93, GREEN, 2, "OURS/SD93"),
        (&c.w09, BLUE, 2, "OURS/W09"),
    ] {
        let (x, y) = ratio(cv);
        bottom = bottom.with(Series::line(x, y, col, w, name));
    }
    bottom.x_range = Some((4.0, 8.0));
    bottom.y_range = Some((0.0, 2.0));
    Figure::new(1000, 1100, 1, vec![top, bottom])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::cooling::table::{default_table_dir, PRIMORDIAL_FILE};

    /// Interpolation is exact for a power law, peaks are the largest nodes in the window, and
    /// the deviation is found at the worst reference node inside the range.
    #[test]
    fn curve_helpers() {
        let log_t: Vec<f64> = (0..=50).map(|k| 3.5 + 0.1 * k as f64).collect();
        let c =
            Curve { lambda: log_t.iter().map(|lt| 10f64.powf(-20.0 - 0.5 * lt)).collect(), log_t }.check("t").unwrap();
        let want = 10f64.powf(-20.0 - 0.5 * 4.437);
        assert!((c.at(4.437).unwrap() / want - 1.0).abs() < 1e-12);
        assert!(c.at(3.0).is_none() && c.at(9.0).is_none());
        let p = c.peak(H_PEAK_WINDOW).unwrap();
        assert!((p.log_t - 4.0).abs() < 1e-12, "falling curve peaks at the window's lowest node: {p:?}");
        let mut r = c.clone();
        r.lambda.iter_mut().zip(&r.log_t).for_each(|(l, &lt)| {
            if (lt - 5.0).abs() < 1e-9 {
                *l *= 0.5;
            } else if (lt - 4.0).abs() < 1e-9 {
                *l *= 0.1; // outside the deviation range
            }
        });
        let d = max_deviation(&c, &r).unwrap();
        assert!((d.log_t - 5.0).abs() < 1e-9 && (d.ratio - 2.0).abs() < 1e-12 && (d.max - 1.0).abs() < 1e-12, "{d:?}");
        assert!(Curve { log_t: vec![1.0, 1.0], lambda: vec![1.0, 2.0] }.check("x").is_err());
    }

    /// The committed primordial table peaks within 3% (T and height) of the KWH96 numbers of
    /// an independent implementation (1.62e-22 at 1.92e4 K, 6.28e-23 at 8.56e4 K), and its
    /// peaks lie within 0.7-1.4 of the W09 CLOUDY ones (KWH96 is known to overestimate the H
    /// peak and underestimate the He+ peak by ~25%).
    #[test]
    fn committed_table_against_kwh_numbers_and_w09() {
        let dir = default_table_dir();
        let (c, r) = load_curves(&dir.join(PRIMORDIAL_FILE), &dir).unwrap();
        assert_eq!(r.redshift, 0.0);
        assert!(r.log_nh.abs() < 1e-9);
        let (h, he) = (r.peaks.ours.h.unwrap(), r.peaks.ours.he_plus.unwrap());
        let near = |a: f64, b: f64| (a / b - 1.0).abs() < 0.03;
        assert!(near(h.t, 1.92e4) && near(h.lambda, 1.62e-22), "{h:?}");
        assert!(near(he.t, 8.56e4) && near(he.lambda, 6.28e-23), "{he:?}");
        for ratio in [r.peak_ratios.h_w09.unwrap(), r.peak_ratios.he_plus_w09.unwrap()] {
            assert!((0.7..=1.4).contains(&ratio), "{:?}", r.peak_ratios);
        }
        assert!(r.peak_ratios.h_w09.unwrap() > 1.0 && r.peak_ratios.he_plus_w09.unwrap() < 1.0);
        // W09 at our helium lies between its two bins; SD93 peaks as quoted (10^-21.98 at 10^4.25)
        assert!(r.w09_helium_bins[0] <= r.helium_per_hydrogen && r.helium_per_hydrogen <= r.w09_helium_bins[1]);
        let s = r.peaks.sd93.h.unwrap();
        assert!((s.log_t - 4.25).abs() < 1e-9 && near(s.lambda, 1.05e-22), "{s:?}");
        assert_eq!(r.ratios.len(), 21);
        assert!(r.ratios.iter().all(|x| x.ours_over_w09.is_some() && x.ours_over_sd93.is_some()));
        // more helium means more cooling where He+ dominates
        assert!(r.peaks.sd93_he_scaled.he_plus.unwrap().lambda > r.peaks.sd93.he_plus.unwrap().lambda);
        let fig = figure(&c);
        assert_eq!(fig.panels.len(), 2);
        assert!(r.text().contains("He+"));
    }

    /// Unreadable references are input errors naming the file.
    #[test]
    fn bad_sources() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sd.txt");
        std::fs::write(&p, "# header\n4.0 0.1 1.0 1.06 -26.0 -23\n4.05 x\n").unwrap();
        let e = read_sd93(&p).unwrap_err();
        assert!(matches!(e, SimError::Input { .. }) && e.to_string().contains("line 3"), "{e}");
        let e = read_w09(&dir.path().join("none.hdf5"), 0.08).unwrap_err();
        assert!(e.to_string().contains("none.hdf5"), "{e}");
    }
}
