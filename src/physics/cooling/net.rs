//! The net cooling function of gas in a UV background, Lambda_net(u, n_H) = cooling minus
//! photoheating per n_H^2 (it changes sign at the equilibrium temperature, which falls with
//! density), and its exact integration over a step in either direction.
//!
//! The table (model `primordial-uvb`) is collapsed at load to the run's redshift (linear in
//! ln(1 + z) between its redshifts). Photoionisation makes the ionisation state, and so the mean
//! molecular weight, depend on density: each density row maps its temperature nodes to its own
//! specific energies u_jk = k T_k / ((gamma - 1) mu_jk m_p). A particle's row is the blend of
//! the two rows around its ln n_H (weights clamped to the table: beyond its rows the nearest
//! row is used), blended in ln u and in Lambda_net.
//!
//! Between two nodes where Lambda_net has one sign, |Lambda_net| is a power law of u (linear in
//! the logarithms, as the CIE function `lambda::CoolingFunction`); in a segment where it changes
//! sign (or vanishes at a node) it is linear in u. The isochoric equation du/dt = -(n_H^2 /
//! rho) Lambda_net(u) then has a closed-form solution in every segment: Townsend's (2009, ApJS
//! 181, 391) power-law integral in the first kind, u* + (u - u*) exp(-m n_H^2 t / rho) in the
//! second (u* the segment's root, m its slope). The integration walks from the starting u
//! towards the equilibrium (down where the gas cools, up where it is heated), subtracting each
//! segment's crossing time from the step, and ends inside the segment where the step runs out.
//! The root lies in a linear segment, which the exponential approaches and never crosses, so
//! no step overshoots the equilibrium. The temperature floor stops cooling as before.

use super::lambda::{g, g_inverse, LAMBDA_MIN_CGS};
use super::table::CoolingTable;
use crate::units::{K_BOLTZMANN_CGS, M_PROTON_CGS};

/// The collapsed net cooling function of one run, in cgs.
#[derive(Debug, Clone)]
pub struct NetCooling {
    /// ln T [K] of the temperature nodes.
    ln_t: Vec<f64>,
    /// ln n_H [cm^-3] of the density rows.
    ln_nh: Vec<f64>,
    /// ln u [erg g^-1] per (row, node).
    ln_u: Vec<f64>,
    /// Cooling and photoheating per n_H^2 [erg cm^3 s^-1] per (row, node), each blended in its
    /// logarithm; Lambda_net is their difference.
    cooling: Vec<f64>,
    heating: Vec<f64>,
    /// Their logarithms (NaN where a value is not positive), so that a node blends with one
    /// exponential.
    ln_cooling: Vec<f64>,
    ln_heating: Vec<f64>,
    /// n_e / n_H per (row, node).
    electron_abundance: Vec<f64>,
    /// ln u of the temperature floor: the largest over the rows of u at `t_min_kelvin`, so that
    /// gas at the floor is at least that warm at every density.
    ln_u_floor: f64,
}

/// One particle's density-blended row: two table rows and the weight of the second.
#[derive(Debug, Clone, Copy)]
struct Row {
    j: usize,
    w: f64,
}

impl NetCooling {
    /// Collapse a `primordial-uvb` table at `redshift` for adiabatic index `gamma`, with the
    /// floor at `t_min_kelvin`. Err is a message naming the problem (the caller adds the file).
    pub fn from_table(table: &CoolingTable, gamma: f64, redshift: f64, t_min_kelvin: f64) -> Result<Self, String> {
        let (n_t, n_n) = (table.log_t.len(), table.log_nh.len());
        let zs = &table.redshift;
        let (z_lo, z_hi) = (zs[0], zs[zs.len() - 1]);
        if redshift < z_lo || redshift > z_hi {
            return Err(format!("cooling.redshift = {redshift} lies outside the table's redshifts {z_lo}..{z_hi}"));
        }
        let (iz, wz) = if zs.len() == 1 {
            (0, 0.0)
        } else {
            let k = zs.partition_point(|&v| v <= redshift).saturating_sub(1).min(zs.len() - 2);
            let (a, b) = ((1.0 + zs[k]).ln(), (1.0 + zs[k + 1]).ln());
            (k, ((1.0 + redshift).ln() - a) / (b - a))
        };
        let blend_with = |v: &[f64], inh: usize, it: usize, mix: fn(f64, f64, f64) -> f64| -> f64 {
            let a = v[table.index(iz, inh, it)];
            if wz == 0.0 {
                a
            } else {
                mix(a, v[table.index(iz + 1, inh, it)], wz)
            }
        };
        let blend = |v: &[f64], inh: usize, it: usize| blend_with(v, inh, it, linear_mix);
        let b = &table.base;
        let heating = table.photoheating.as_ref().ok_or("the table has no `photoheating` dataset")?;
        let mut f = Self {
            ln_t: table.log_t.iter().map(|&l| l * std::f64::consts::LN_10).collect(),
            ln_nh: table.log_nh.iter().map(|&l| l * std::f64::consts::LN_10).collect(),
            ln_u: Vec::with_capacity(n_n * n_t),
            cooling: Vec::with_capacity(n_n * n_t),
            heating: Vec::with_capacity(n_n * n_t),
            ln_cooling: vec![],
            ln_heating: vec![],
            electron_abundance: Vec::with_capacity(n_n * n_t),
            ln_u_floor: f64::NEG_INFINITY,
        };
        for inh in 0..n_n {
            for it in 0..n_t {
                let mu = blend(&b.mu, inh, it);
                if !(mu > 0.0) {
                    return Err(format!("mean molecular weight {mu} at log T = {} is not positive", table.log_t[it]));
                }
                let t = 10f64.powf(table.log_t[it]);
                f.ln_u.push((K_BOLTZMANN_CGS * t / ((gamma - 1.0) * mu * M_PROTON_CGS)).ln());
                // the table's lambda_net is cooling minus heating: take them apart
                let cooling = |d: usize| {
                    let i = table.index((iz + d).min(zs.len() - 1), inh, it);
                    b.lambda[i] + heating[i]
                };
                f.cooling.push(if wz == 0.0 { cooling(0) } else { log_mix(cooling(0), cooling(1), wz) });
                f.heating.push(blend_with(heating, inh, it, log_mix));
                f.electron_abundance.push(blend(&b.electron_abundance, inh, it));
            }
            let row = &f.ln_u[inh * n_t..];
            if let Some(k) = row[..n_t].windows(2).position(|w| w[1] <= w[0]) {
                return Err(format!(
                    "T / mu does not increase between log T = {} and {} at log n_H = {}",
                    table.log_t[k],
                    table.log_t[k + 1],
                    table.log_nh[inh]
                ));
            }
        }
        let t_lo = 10f64.powf(table.log_t[0]);
        if t_min_kelvin < t_lo {
            return Err(format!(
                "cooling.t_min_kelvin = {t_min_kelvin} lies below the table's lowest temperature {t_lo} K"
            ));
        }
        let floor = (0..n_n).map(|j| f.ln_u_at_ln_t(j, t_min_kelvin.ln())).fold(f64::NEG_INFINITY, f64::max);
        f.ln_u_floor = floor;
        f.set_logarithms();
        Ok(f)
    }

    /// Fill `ln_cooling` and `ln_heating` from the values.
    fn set_logarithms(&mut self) {
        let ln = |v: &[f64]| -> Vec<f64> { v.iter().map(|&x| if x > 0.0 { x.ln() } else { f64::NAN }).collect() };
        self.ln_cooling = ln(&self.cooling);
        self.ln_heating = ln(&self.heating);
    }

    /// The function between two collapsed at redshifts z_a and z_b, at weight `w` in
    /// ln(1 + z) from `a` to `b`: cooling and heating blended in their logarithms, ln u and n_e
    /// linearly (the tables' own z interpolation), the floor recomputed. Err when the two do
    /// not share their axes.
    pub fn between(a: &Self, b: &Self, w: f64, t_min_kelvin: f64) -> Result<Self, String> {
        if a.ln_t != b.ln_t || a.ln_nh != b.ln_nh {
            return Err("redshift slices with different axes".into());
        }
        let mix = |x: &[f64], y: &[f64], f: fn(f64, f64, f64) -> f64| -> Vec<f64> {
            x.iter().zip(y).map(|(&p, &q)| f(p, q, w)).collect()
        };
        let mut f = Self {
            ln_t: a.ln_t.clone(),
            ln_nh: a.ln_nh.clone(),
            ln_u: mix(&a.ln_u, &b.ln_u, linear_mix),
            cooling: mix(&a.cooling, &b.cooling, log_mix),
            heating: mix(&a.heating, &b.heating, log_mix),
            electron_abundance: mix(&a.electron_abundance, &b.electron_abundance, linear_mix),
            ln_cooling: vec![],
            ln_heating: vec![],
            ln_u_floor: 0.0,
        };
        f.ln_u_floor =
            (0..f.ln_nh.len()).map(|j| f.ln_u_at_ln_t(j, t_min_kelvin.ln())).fold(f64::NEG_INFINITY, f64::max);
        f.set_logarithms();
        Ok(f)
    }

    fn n_t(&self) -> usize {
        self.ln_t.len()
    }

    /// ln u of table row j at ln T (linear between the nodes).
    fn ln_u_at_ln_t(&self, j: usize, ln_t: f64) -> f64 {
        let k = segment_of(self.n_t(), |k| self.ln_t[k], ln_t);
        let w = (ln_t - self.ln_t[k]) / (self.ln_t[k + 1] - self.ln_t[k]);
        let u = &self.ln_u[j * self.n_t()..];
        u[k] + w * (u[k + 1] - u[k])
    }

    /// The blended row of hydrogen density `n_h` [cm^-3].
    fn row(&self, n_h: f64) -> Row {
        let n = self.ln_nh.len();
        if n == 1 {
            return Row { j: 0, w: 0.0 };
        }
        let l = n_h.ln();
        let j = segment_of(n, |k| self.ln_nh[k], l);
        Row { j, w: ((l - self.ln_nh[j]) / (self.ln_nh[j + 1] - self.ln_nh[j])).clamp(0.0, 1.0) }
    }

    /// Blend of per-(row, node) values `v` at node k of row `r`.
    #[inline]
    fn at(&self, v: &[f64], r: Row, k: usize) -> f64 {
        let a = v[r.j * self.n_t() + k];
        if r.w == 0.0 {
            a
        } else {
            a + r.w * (v[(r.j + 1) * self.n_t() + k] - a)
        }
    }

    /// Node k of row r: (ln u, Lambda_net), cooling and heating each blended in the logarithm.
    #[inline]
    fn node(&self, r: Row, k: usize) -> (f64, f64) {
        let i = r.j * self.n_t() + k;
        let (c, h) = if r.w == 0.0 {
            (self.cooling[i], self.heating[i])
        } else {
            let next = i + self.n_t();
            let blend = |v: &[f64], ln: &[f64]| {
                let (a, b) = (ln[i], ln[next]);
                if a.is_nan() || b.is_nan() {
                    linear_mix(v[i], v[next], r.w)
                } else {
                    (a + r.w * (b - a)).exp()
                }
            };
            (blend(&self.cooling, &self.ln_cooling), blend(&self.heating, &self.ln_heating))
        };
        (self.at(&self.ln_u, r, k), c - h)
    }

    /// Segment k (between nodes k and k + 1, clamped to the first and last) holding ln u = s.
    fn segment(&self, r: Row, s: f64) -> usize {
        segment_of(self.n_t(), |k| self.at(&self.ln_u, r, k), s)
    }

    /// Specific energy of the temperature floor [erg g^-1].
    pub fn u_floor(&self) -> f64 {
        self.ln_u_floor.exp()
    }

    /// Specific energy [erg g^-1] at temperature `t` [K] and hydrogen density `n_h` [cm^-3].
    pub fn u_of_temperature(&self, t: f64, n_h: f64) -> f64 {
        let (r, l) = (self.row(n_h), t.ln());
        let k = segment_of(self.n_t(), |k| self.ln_t[k], l);
        let (s0, s1) = (self.at(&self.ln_u, r, k), self.at(&self.ln_u, r, k + 1));
        (s0 + (l - self.ln_t[k]) / (self.ln_t[k + 1] - self.ln_t[k]) * (s1 - s0)).exp()
    }

    /// Temperature [K] at specific energy `u` [erg g^-1] and hydrogen density `n_h` [cm^-3].
    pub fn temperature(&self, u: f64, n_h: f64) -> f64 {
        let (r, s) = (self.row(n_h), u.ln());
        let k = self.segment(r, s);
        let (s0, s1) = (self.at(&self.ln_u, r, k), self.at(&self.ln_u, r, k + 1));
        (self.ln_t[k] + (s - s0) / (s1 - s0) * (self.ln_t[k + 1] - self.ln_t[k])).exp()
    }

    /// n_e / n_H at `u` [erg g^-1] and `n_h` [cm^-3] (clamped to the table's ends).
    pub fn electron_abundance(&self, u: f64, n_h: f64) -> f64 {
        let (r, s) = (self.row(n_h), u.ln());
        let k = self.segment(r, s);
        let (s0, s1) = (self.at(&self.ln_u, r, k), self.at(&self.ln_u, r, k + 1));
        let w = ((s - s0) / (s1 - s0)).clamp(0.0, 1.0);
        let (e0, e1) = (self.at(&self.electron_abundance, r, k), self.at(&self.electron_abundance, r, k + 1));
        e0 + w * (e1 - e0)
    }

    /// Lambda_net / n_H^2 [erg cm^3 s^-1] at `u` [erg g^-1] and `n_h` [cm^-3]: positive where
    /// the gas cools, negative where the background heats it.
    pub fn lambda(&self, u: f64, n_h: f64) -> f64 {
        let (r, s) = (self.row(n_h), u.ln());
        Piece::of(self, r, self.segment(r, s)).value(s)
    }

    /// Specific energy [erg g^-1] after `dt` [s] at fixed hydrogen density `n_h` [cm^-3] and
    /// density `rho` [g cm^-3] from `u0`: the exact solution of du/dt = -(n_H^2 / rho)
    /// Lambda_net(u) for the interpolated function, which approaches the equilibrium from
    /// either side without crossing it, and stops cooling at the floor. Gas at or below the
    /// floor that would cool is returned unchanged.
    pub fn cool(&self, u0: f64, n_h: f64, rho: f64, dt: f64) -> f64 {
        if !(dt > 0.0) || !(u0 > 0.0) {
            return u0;
        }
        let r = self.row(n_h);
        let mut s = u0.ln();
        let mut k = self.segment(r, s);
        // the step in units of the integral of du / Lambda [g^-1 ... cgs]: n_H^2 dt / rho
        let mut budget = n_h * n_h / rho * dt;
        let mut piece = Piece::of(self, r, k);
        let heating = piece.value(s) < 0.0;
        if !heating && s <= self.ln_u_floor {
            return u0;
        }
        let last = self.n_t() - 2;
        if heating && k == last && s >= self.at(&self.ln_u, r, last + 1) {
            return u0; // above the table's hottest node nothing heats
        }
        loop {
            // the end of this segment in the direction of motion (the floor below, the table's
            // top above)
            let end = if heating {
                piece.s1
            } else if k == 0 {
                self.ln_u_floor
            } else {
                piece.s0.max(self.ln_u_floor)
            };
            match piece.advance(s, end, budget) {
                Advance::Inside(s_new) => return s_new.max(self.ln_u_floor.min(s)).exp(),
                Advance::Crossed(used) => {
                    budget -= used;
                    s = end;
                }
            }
            if heating {
                if k == last {
                    return s.exp();
                }
                k += 1;
            } else {
                if s <= self.ln_u_floor || k == 0 {
                    return self.ln_u_floor.exp();
                }
                k -= 1;
            }
            piece = Piece::of(self, r, k);
        }
    }
}

/// (1 - w) a + w b.
fn linear_mix(a: f64, b: f64, w: f64) -> f64 {
    a + w * (b - a)
}

/// The blend of two positive rates linear in their logarithms (exact for power laws such as
/// Compton cooling in n_H and 1 + z); linear where one is not positive.
fn log_mix(a: f64, b: f64, w: f64) -> f64 {
    if a > 0.0 && b > 0.0 {
        (a.ln() + w * (b.ln() - a.ln())).exp()
    } else {
        linear_mix(a, b, w)
    }
}

/// Index k in 0..n-1 with x(k) <= v < x(k + 1) for increasing x, clamped to 0 and n - 2.
fn segment_of(n: usize, x: impl Fn(usize) -> f64, v: f64) -> usize {
    let (mut lo, mut hi) = (0usize, n - 1);
    // invariant: x(lo) <= v (or lo = 0) and v < x(hi) (or hi = n - 1)
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if x(mid) <= v {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo.min(n - 2)
}

/// The interpolant of one segment between ln u = s0 and s1.
#[derive(Debug, Clone, Copy)]
struct Piece {
    s0: f64,
    s1: f64,
    l0: f64,
    l1: f64,
    /// True when Lambda_net has one sign at both nodes (power law); false when it changes sign
    /// or vanishes (linear in u).
    power_law: bool,
    /// Power law: ln |Lambda_net| at s0 and d ln |Lambda| / d ln u.
    ln_l0: f64,
    slope: f64,
}

/// How far a step gets in one segment.
enum Advance {
    /// It ends inside, at this ln u.
    Inside(f64),
    /// It reaches the segment's end, using this much of the budget.
    Crossed(f64),
}

impl Piece {
    fn of(f: &NetCooling, r: Row, k: usize) -> Self {
        let ((s0, l0), (s1, l1)) = (f.node(r, k), f.node(r, k + 1));
        let power_law = l0 * l1 > 0.0 && l0.abs() > LAMBDA_MIN_CGS && l1.abs() > LAMBDA_MIN_CGS;
        let (ln_l0, slope) = if power_law {
            let a = l0.abs().ln();
            (a, (l1.abs().ln() - a) / (s1 - s0))
        } else {
            (f64::NAN, f64::NAN)
        };
        Self { s0, s1, l0, l1, power_law, ln_l0, slope }
    }

    /// Root u* and slope m [Lambda per u] of a linear segment.
    fn linear(&self) -> (f64, f64) {
        let (u0, u1) = (self.s0.exp(), self.s1.exp());
        let m = (self.l1 - self.l0) / (u1 - u0);
        (if m != 0.0 { u0 - self.l0 / m } else { f64::NAN }, m)
    }

    /// Lambda_net at ln u = s.
    fn value(&self, s: f64) -> f64 {
        if self.power_law {
            self.l0.signum() * (self.ln_l0 + self.slope * (s - self.s0)).exp()
        } else {
            let (u0, u1) = (self.s0.exp(), self.s1.exp());
            self.l0 + (self.l1 - self.l0) * (s.exp() - u0) / (u1 - u0)
        }
    }

    /// Move from ln u = s towards `end` (the segment's end in the direction Lambda_net drives,
    /// or the floor) with `budget` of n_H^2 t / rho.
    fn advance(&self, s: f64, end: f64, budget: f64) -> Advance {
        if self.power_law {
            // |Lambda| = |Lambda(s)| e^{a (s' - s)}: the integral of du / |Lambda| from s by d
            // is (u / |Lambda|)(s) times g(b, d) going down and h(b, d) going up, b = 1 - a
            let b = 1.0 - self.slope;
            // (u / |Lambda|)(s), with ln |Lambda(s)| from the power law itself
            let scale = (s - (self.ln_l0 + self.slope * (s - self.s0))).exp();
            let (down, d_end) = (end < s, (s - end).abs());
            let whole = scale * if down { g(b, d_end) } else { h(b, d_end) };
            if whole < budget {
                return Advance::Crossed(whole);
            }
            let q = budget / scale;
            return Advance::Inside(if down { s - g_inverse(b, q) } else { s + h_inverse(b, q) });
        }
        let (u_star, m) = self.linear();
        if !(m != 0.0) {
            // Lambda_net vanishes at both nodes: nothing changes
            return Advance::Inside(s);
        }
        // u(t) = u* + (u - u*) exp(-m budget): towards a stable root (m > 0), away from an
        // unstable one (m < 0); the end is reached only if it lies on the path
        let (u, u_end) = (s.exp(), end.exp());
        let ratio = (u_end - u_star) / (u - u_star);
        let on_path = if m > 0.0 { ratio > 0.0 && ratio < 1.0 } else { ratio > 1.0 };
        if on_path {
            let used = -ratio.ln() / m;
            if used <= budget {
                return Advance::Crossed(used);
            }
        }
        let target = u_star + (u - u_star) * (-m * budget).exp();
        Advance::Inside(target.max(f64::MIN_POSITIVE).ln())
    }
}

/// (e^{b d} - 1) / b, which tends to d as b -> 0: the integral of e^{b x} over [0, d].
fn h(b: f64, d: f64) -> f64 {
    if (b * d).abs() < 1e-12 {
        d
    } else {
        (b * d).exp_m1() / b
    }
}

/// The d > 0 with h(b, d) = q (it exists for the q of a step that ends inside the segment).
fn h_inverse(b: f64, q: f64) -> f64 {
    if (b * q).abs() < 1e-12 {
        q
    } else {
        (b * q).ln_1p() / b
    }
}
