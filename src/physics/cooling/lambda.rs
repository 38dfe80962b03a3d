//! The cooling function of one run, Lambda(u, n_H), and its exact integration over a step.
//!
//! A table (`CoolingTable`) is collapsed at load to the run's redshift and metallicity. Its
//! temperature nodes are mapped to specific energies u_k = k T_k / ((gamma - 1) mu_k m_p) with
//! the mean molecular weight of the ionisation state at that node, so the conversion between u
//! and T is the table's own (no fixed mu). Between nodes ln Lambda and ln T are linear in ln u
//! (Lambda a power law of u in each segment) and linear in ln n_H between density rows.
//!
//! Isochoric cooling du/dt = -(n_H^2 / rho) Lambda(u) is integrated exactly for that
//! piecewise power law (Townsend 2009, ApJS 181, 391, sec. 2: the temporal evolution function
//! Y(u) ∝ ∫ du / Lambda advances linearly in time). Instead of tabulating Y from a reference
//! point we walk down the segments from the starting u, subtracting each segment's analytic
//! integral of du / Lambda from the step's budget (n_H^2 / rho) dt, and invert the power law
//! analytically in the segment where the budget runs out. The result is exact for the
//! interpolated Lambda whatever the step, never negative, and stops at the temperature floor.

use super::rates;
use super::table::CoolingTable;
use crate::units::{K_BOLTZMANN_CGS, M_PROTON_CGS};

/// Smallest Lambda / n_H^2 used [erg cm^3 s^-1]: table entries at or below it (net heating,
/// or no coolant at all in the coldest rows) are clipped to it.
pub const LAMBDA_MIN_CGS: f64 = 1e-50;

/// The collapsed cooling function of one run, in cgs.
#[derive(Debug, Clone)]
pub struct CoolingFunction {
    /// ln u [erg g^-1] at the temperature nodes (strictly increasing).
    ln_u: Vec<f64>,
    /// ln T [K] at the nodes.
    ln_t: Vec<f64>,
    /// n_e / n_H at the nodes.
    electron_abundance: Vec<f64>,
    /// ln n_H [cm^-3] of the density rows.
    ln_nh: Vec<f64>,
    /// ln max(Lambda / n_H^2, LAMBDA_MIN) per (density row, node).
    ln_lambda: Vec<f64>,
    /// ln u of the temperature floor.
    ln_u_floor: f64,
}

/// Settings that turn a table into a run's cooling function.
#[derive(Debug, Clone, Copy)]
pub struct CollapseParams {
    pub gamma: f64,
    pub redshift: f64,
    /// Z / Z_sun (cie-metals only).
    pub metallicity_solar: f64,
    pub t_min_kelvin: f64,
}

/// Index k with xs[k] <= x < xs[k + 1], clamped to the first and last segment.
fn segment(xs: &[f64], x: f64) -> usize {
    let k = xs.partition_point(|&v| v <= x);
    k.saturating_sub(1).min(xs.len().saturating_sub(2))
}

/// (1 - exp(-b d)) / b, which tends to d as b -> 0.
pub(super) fn g(b: f64, d: f64) -> f64 {
    if (b * d).abs() < 1e-12 {
        d
    } else {
        -(-b * d).exp_m1() / b
    }
}

/// The d > 0 with g(b, d) = q, when it exists (b q < 1).
pub(super) fn g_inverse(b: f64, q: f64) -> f64 {
    if (b * q).abs() < 1e-12 {
        q
    } else {
        -(-b * q).ln_1p() / b
    }
}

impl CoolingFunction {
    /// Collapse `table` at `p.redshift` (linear in ln(1 + z) between its redshifts) and, for
    /// cie-metals, add Z / Z_sun times the solar metal lines (n_e and mu blended linearly in Z).
    /// Err is a message naming the problem (the caller adds the file).
    pub fn from_table(table: &CoolingTable, p: &CollapseParams) -> Result<Self, String> {
        let (n_t, n_n) = (table.log_t.len(), table.log_nh.len());
        let zs = &table.redshift;
        let (z_lo, z_hi) = (zs[0], zs[zs.len() - 1]);
        if p.redshift < z_lo || p.redshift > z_hi {
            return Err(format!("cooling.redshift = {} lies outside the table's redshifts {z_lo}..{z_hi}", p.redshift));
        }
        let (iz, wz) = if zs.len() == 1 {
            (0, 0.0)
        } else {
            let k = segment(zs, p.redshift);
            let (a, b) = ((1.0 + zs[k]).ln(), (1.0 + zs[k + 1]).ln());
            (k, ((1.0 + p.redshift).ln() - a) / (b - a))
        };
        let z_blend = |v: &[f64], inh: usize, it: usize, log: bool| -> f64 {
            let at = |iz: usize| v[table.index(iz, inh, it)];
            if zs.len() == 1 || wz == 0.0 {
                return at(iz);
            }
            if log {
                let (a, b) = (at(iz).max(LAMBDA_MIN_CGS).ln(), at(iz + 1).max(LAMBDA_MIN_CGS).ln());
                ((1.0 - wz) * a + wz * b).exp()
            } else {
                (1.0 - wz) * at(iz) + wz * at(iz + 1)
            }
        };
        let zm = p.metallicity_solar;
        let field = |inh: usize, it: usize| -> (f64, f64, f64) {
            let b = &table.base;
            let (mut l, mut ne, mut mu) = (
                z_blend(&b.lambda, inh, it, true),
                z_blend(&b.electron_abundance, inh, it, false),
                z_blend(&b.mu, inh, it, false),
            );
            if let Some(m) = &table.solar_metals {
                l += zm * z_blend(&m.lambda, inh, it, false).max(0.0);
                ne += zm * (z_blend(&m.electron_abundance, inh, it, false) - ne);
                mu += zm * (z_blend(&m.mu, inh, it, false) - mu);
            }
            (l, ne, mu)
        };
        let mut ln_lambda = Vec::with_capacity(n_n * n_t);
        let (mut ln_u, mut electron_abundance) = (Vec::with_capacity(n_t), Vec::with_capacity(n_t));
        for inh in 0..n_n {
            for it in 0..n_t {
                let (l, ne, mu) = field(inh, it);
                ln_lambda.push(l.max(LAMBDA_MIN_CGS).ln());
                if inh == 0 {
                    if mu <= 0.0 {
                        return Err(format!(
                            "mean molecular weight {mu} at log T = {} is not positive",
                            table.log_t[it]
                        ));
                    }
                    let t = 10f64.powf(table.log_t[it]);
                    ln_u.push((K_BOLTZMANN_CGS * t / ((p.gamma - 1.0) * mu * M_PROTON_CGS)).ln());
                    electron_abundance.push(ne);
                } else {
                    let mu0 = field(0, it).2;
                    if ((mu - mu0) / mu0).abs() > 1e-9 {
                        return Err(format!(
                            "mean molecular weight depends on density at log T = {} (not a CIE table; not supported)",
                            table.log_t[it]
                        ));
                    }
                }
            }
        }
        if let Some(k) = ln_u.windows(2).position(|w| w[1] <= w[0]) {
            return Err(format!(
                "T / mu does not increase between log T = {} and {}",
                table.log_t[k],
                table.log_t[k + 1]
            ));
        }
        let t_lo = 10f64.powf(table.log_t[0]);
        if p.t_min_kelvin < t_lo {
            return Err(format!(
                "cooling.t_min_kelvin = {} lies below the table's lowest temperature {t_lo} K",
                p.t_min_kelvin
            ));
        }
        let ln_t: Vec<f64> = table.log_t.iter().map(|&l| l * std::f64::consts::LN_10).collect();
        let ln_nh = table.log_nh.iter().map(|&l| l * std::f64::consts::LN_10).collect();
        let mut f = Self { ln_u, ln_t, electron_abundance, ln_nh, ln_lambda, ln_u_floor: 0.0 };
        f.ln_u_floor = f.ln_u_of_ln_t(p.t_min_kelvin.ln());
        Ok(f)
    }

    /// Lambda / n_H^2 = `lambda_cgs` at every temperature, with fixed mean molecular weight
    /// `mu` (the SWIFT-style constant-lambda test model) for hydrogen fraction `x`.
    pub fn constant(lambda_cgs: f64, mu: f64, x: f64, gamma: f64, t_min_kelvin: f64) -> Self {
        let y = rates::helium_per_hydrogen(x);
        let ne = ((1.0 + 4.0 * y) / mu - 1.0 - y).max(0.0);
        let ln_t: Vec<f64> = vec![0.0, 12.0 * std::f64::consts::LN_10];
        let ln_u =
            ln_t.iter().map(|&lt| (K_BOLTZMANN_CGS * lt.exp() / ((gamma - 1.0) * mu * M_PROTON_CGS)).ln()).collect();
        let mut f = Self {
            ln_u,
            ln_t,
            electron_abundance: vec![ne, ne],
            ln_nh: vec![0.0],
            ln_lambda: vec![lambda_cgs.ln(); 2],
            ln_u_floor: 0.0,
        };
        f.ln_u_floor = f.ln_u_of_ln_t(t_min_kelvin.ln());
        f
    }

    /// ln u at ln T, from the node mapping (linear in the logarithms).
    fn ln_u_of_ln_t(&self, ln_t: f64) -> f64 {
        let k = segment(&self.ln_t, ln_t);
        let w = (ln_t - self.ln_t[k]) / (self.ln_t[k + 1] - self.ln_t[k]);
        self.ln_u[k] + w * (self.ln_u[k + 1] - self.ln_u[k])
    }

    /// Specific energy of the temperature floor [erg g^-1].
    pub fn u_floor(&self) -> f64 {
        self.ln_u_floor.exp()
    }

    /// Specific energy [erg g^-1] at temperature `t` [K].
    pub fn u_of_temperature(&self, t: f64) -> f64 {
        self.ln_u_of_ln_t(t.ln()).exp()
    }

    /// Temperature [K] at specific energy `u` [erg g^-1].
    pub fn temperature(&self, u: f64) -> f64 {
        let s = u.ln();
        let k = segment(&self.ln_u, s);
        let w = (s - self.ln_u[k]) / (self.ln_u[k + 1] - self.ln_u[k]);
        (self.ln_t[k] + w * (self.ln_t[k + 1] - self.ln_t[k])).exp()
    }

    /// n_e / n_H at specific energy `u` [erg g^-1] (clamped to the table's ends).
    pub fn electron_abundance(&self, u: f64) -> f64 {
        let s = u.ln();
        let k = segment(&self.ln_u, s);
        let w = ((s - self.ln_u[k]) / (self.ln_u[k + 1] - self.ln_u[k])).clamp(0.0, 1.0);
        self.electron_abundance[k] + w * (self.electron_abundance[k + 1] - self.electron_abundance[k])
    }

    /// Density row j and weight w of ln n_H (linear extrapolation beyond the table's rows:
    /// Compton cooling per n_H^2 scales as 1 / n_H, which is linear in the logarithms).
    fn row(&self, n_h: f64) -> (usize, f64) {
        if self.ln_nh.len() == 1 {
            return (0, 0.0);
        }
        let l = n_h.ln();
        let j = segment(&self.ln_nh, l);
        (j, (l - self.ln_nh[j]) / (self.ln_nh[j + 1] - self.ln_nh[j]))
    }

    /// ln Lambda at node k of the density-interpolated row (j, w).
    fn ln_lambda_node(&self, j: usize, w: f64, k: usize) -> f64 {
        let n_t = self.ln_u.len();
        let a = self.ln_lambda[j * n_t + k];
        if w == 0.0 {
            a
        } else {
            a + w * (self.ln_lambda[(j + 1) * n_t + k] - a)
        }
    }

    /// ln Lambda at ln u = s and its slope d ln Lambda / d ln u in segment k of row (j, w).
    fn power_law(&self, j: usize, w: f64, k: usize, s: f64) -> (f64, f64) {
        let (l0, l1) = (self.ln_lambda_node(j, w, k), self.ln_lambda_node(j, w, k + 1));
        let a = (l1 - l0) / (self.ln_u[k + 1] - self.ln_u[k]);
        (l0 + a * (s - self.ln_u[k]), a)
    }

    /// Lambda / n_H^2 [erg cm^3 s^-1] at specific energy `u` [erg g^-1] and hydrogen density
    /// `n_h` [cm^-3].
    pub fn lambda(&self, u: f64, n_h: f64) -> f64 {
        let s = u.ln();
        let (j, w) = self.row(n_h);
        self.power_law(j, w, segment(&self.ln_u, s), s).0.exp()
    }

    /// Isochoric cooling time u rho / (n_H^2 Lambda) [s] (`rho` in g cm^-3).
    pub fn cooling_time(&self, u: f64, n_h: f64, rho: f64) -> f64 {
        u * rho / (n_h * n_h * self.lambda(u, n_h))
    }

    /// Specific energy [erg g^-1] after cooling isochorically for `dt` [s] from `u0` at
    /// hydrogen density `n_h` [cm^-3] and density `rho` [g cm^-3]: the exact solution of
    /// du/dt = -(n_H^2 / rho) Lambda(u) for the interpolated Lambda, never below the floor.
    /// Gas at or below the floor is returned unchanged.
    pub fn cool(&self, u0: f64, n_h: f64, rho: f64, dt: f64) -> f64 {
        let mut s = u0.ln();
        if !(s > self.ln_u_floor) || dt <= 0.0 {
            return u0;
        }
        // the budget integral of du / Lambda over the step [s g^-1 cm^-3 ... in cgs]
        let mut budget = n_h * n_h / rho * dt;
        let (j, w) = self.row(n_h);
        let mut k = segment(&self.ln_u, s);
        loop {
            let s_low = self.ln_u[k].max(self.ln_u_floor);
            let s_low = if k == 0 { self.ln_u_floor } else { s_low };
            let (ln_l, a) = self.power_law(j, w, k, s);
            let b = 1.0 - a;
            // integral of du / Lambda from s_low to s: (u / Lambda)(s) g(b, s - s_low)
            let scale = (s - ln_l).exp();
            let whole = scale * g(b, s - s_low);
            if whole >= budget {
                let d = g_inverse(b, budget / scale);
                return (s - d).max(self.ln_u_floor).exp();
            }
            budget -= whole;
            s = s_low;
            if s <= self.ln_u_floor || k == 0 {
                return self.ln_u_floor.exp();
            }
            k -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(t_min: f64) -> CollapseParams {
        CollapseParams { gamma: 5.0 / 3.0, redshift: 0.0, metallicity_solar: 1.0, t_min_kelvin: t_min }
    }

    /// du/dt = -(n_H^2/rho) Lambda(u) by classical RK4 with steps of 1e-3 of the local
    /// cooling time, on the same interpolated Lambda (the slow twin of `cool`).
    pub(crate) fn rk4(f: &CoolingFunction, u0: f64, n_h: f64, rho: f64, t_end: f64) -> f64 {
        let floor = f.u_floor();
        let rate = |u: f64| if u <= floor { 0.0 } else { -n_h * n_h / rho * f.lambda(u, n_h) };
        let (mut u, mut t) = (u0, 0.0);
        while t < t_end && u > floor {
            let h = (1e-3 * u / -rate(u)).min(t_end - t);
            let k1 = rate(u);
            let k2 = rate((u + 0.5 * h * k1).max(floor));
            let k3 = rate((u + 0.5 * h * k2).max(floor));
            let k4 = rate((u + h * k3).max(floor));
            u = (u + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)).max(floor);
            t += h;
        }
        u
    }

    #[test]
    fn exact_integration_matches_fine_rk4_for_any_step() {
        let table = CoolingTable::primordial(0.76);
        let f = CoolingFunction::from_table(&table, &params(1e4)).unwrap();
        let (n_h, rho) = (0.1, 0.1 * M_PROTON_CGS / 0.76);
        for t0 in [1e6, 1e7] {
            let u0 = f.u_of_temperature(t0);
            let tc = f.cooling_time(u0, n_h, rho);
            for frac in [0.01, 0.1, 1.0, 3.0] {
                let one = f.cool(u0, n_h, rho, frac * tc);
                // the same interval in 7 pieces
                let mut u = u0;
                for _ in 0..7 {
                    u = f.cool(u, n_h, rho, frac * tc / 7.0);
                }
                let twin = rk4(&f, u0, n_h, rho, frac * tc);
                assert!((one / twin - 1.0).abs() < 1e-6, "T0 {t0} dt {frac} t_cool: {one} vs rk4 {twin}");
                assert!((u / one - 1.0).abs() < 1e-9, "T0 {t0} dt {frac}: 7 steps {u} vs 1 step {one}");
            }
            // long steps end on the floor, never below
            assert_eq!(f.cool(u0, n_h, rho, 1e3 * tc), f.u_floor());
        }
    }

    #[test]
    fn constant_lambda_is_linear_in_time() {
        let f = CoolingFunction::constant(1e-23, 0.59, 0.76, 5.0 / 3.0, 1e4);
        let (n_h, rho) = (1.0, M_PROTON_CGS / 0.76);
        let u0 = f.u_of_temperature(1e6);
        let dt = 1e12;
        let expect = u0 - n_h * n_h / rho * 1e-23 * dt;
        assert!((f.cool(u0, n_h, rho, dt) / expect - 1.0).abs() < 1e-12);
        let t = f.temperature(u0);
        assert!((t / 1e6 - 1.0).abs() < 1e-12, "{t}");
        // T = (gamma - 1) mu m_p u / k
        let t_direct = (2.0 / 3.0) * 0.59 * M_PROTON_CGS * u0 / K_BOLTZMANN_CGS;
        assert!((t_direct / 1e6 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn wiersma_table_reproduces_the_solar_total_of_its_source() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tables");
        let table = CoolingTable::read(&dir.join(super::super::table::METALS_FILE)).unwrap();
        let f1 = CoolingFunction::from_table(&table, &params(100.0)).unwrap();
        let f0 =
            CoolingFunction::from_table(&table, &CollapseParams { metallicity_solar: 0.0, ..params(100.0) }).unwrap();
        let src = hdf5::File::open(dir.join(super::super::table::WIERSMA_SOURCE)).unwrap();
        let read = |n: &str| src.dataset(n).unwrap().read_raw::<f64>().unwrap();
        let (t, solar, metals) =
            (read("Solar/Temperature_bins"), read("Solar/Net_cooling"), read("Total_Metals/Net_cooling"));
        let mut worst: f64 = 0.0;
        for k in 0..t.len() {
            if !(2e5..=1e7).contains(&t[k]) {
                continue;
            }
            // galforge's Z = Z_sun curve is the X = 0.76 metal-free part plus the solar metal lines;
            // the source's solar total has the solar helium fraction, so the two differ by the
            // H + He part's helium dependence only (a few per cent where metals dominate)
            let ours = f1.lambda(f1.u_of_temperature(t[k]), 1.0);
            worst = worst.max((ours / solar[k] - 1.0).abs());
            // and Z = 0 removes exactly the metal lines
            let metal_free = f0.lambda(f0.u_of_temperature(t[k]), 1.0);
            assert!(((ours - metal_free) / metals[k] - 1.0).abs() < 0.02, "T {}: metal part", t[k]);
        }
        eprintln!("cie-metals at Z_sun against the W09 solar total, 2e5-1e7 K: worst {worst:.3e}");
        assert!(worst < 0.05, "{worst}");
    }

    #[test]
    fn table_interpolation_matches_direct_rates_within_one_percent() {
        let table = CoolingTable::primordial(0.76);
        let f = CoolingFunction::from_table(&table, &params(10.0)).unwrap();
        let mut worst: f64 = 0.0;
        // off-grid temperatures and densities, 1e4 to 1e8 K
        for k in 0..=4000 {
            let log_t = 4.0 + 4.0 * (k as f64 + 0.37) / 4001.0;
            let t = 10f64.powf(log_t);
            for n_h in [3.7e-6, 2.3e-3, 0.77, 55.0] {
                let (direct, _, mu) = rates::primordial_cie(t, n_h, 0.0, 0.76);
                let u = K_BOLTZMANN_CGS * t / ((2.0 / 3.0) * mu * M_PROTON_CGS);
                let l = f.lambda(u, n_h);
                let e = (l / direct - 1.0).abs();
                worst = worst.max(e);
                assert!((f.temperature(u) / t - 1.0).abs() < 2e-3, "T at log T {log_t}");
            }
        }
        eprintln!("worst relative error of the interpolated primordial table, 1e4-1e8 K: {worst:.3e}");
        assert!(worst < 0.01, "worst relative error of the interpolated table {worst:.3e}");
    }
}
