//! The Sedov-Taylor point explosion in a uniform medium (Sedov 1959; Taylor 1950) for any
//! gamma, from the self-similar ODEs integrated inward from the shock.
//!
//! With R(t) = xi0 (E t^2 / rho0)^(1/5), eta = r / R and the shock speed D = dR/dt = 2R/(5t),
//! write v = D F(eta), rho = rho0 G(eta), p = rho0 D^2 H(eta). The Euler equations become
//! (continuity)  -eta G' + (G F)' + 2 G F / eta = 0,
//! (momentum)    -3/2 F - eta F' + F F' + H' / G = 0,
//! (adiabatic)   (ln H / G^gamma)' = 3 / (F - eta),
//! solved for F', G', H' and integrated by fourth-order Runge-Kutta from the strong-shock
//! jump conditions G(1) = (gamma+1)/(gamma-1), F(1) = H(1) = 2/(gamma+1). The energy integral
//! E = 4 pi rho0 D^2 R^3 int_0^1 (G F^2 / 2 + H / (gamma - 1)) eta^2 d eta fixes
//! xi0 = (25 / (16 pi J))^(1/5). Used by `galforge analyze sedov`.

use std::f64::consts::PI;

/// The tabulated similarity solution for one gamma.
#[derive(Debug, Clone)]
pub struct Sedov {
    pub gamma: f64,
    /// xi0 of R = xi0 (E t^2 / rho0)^(1/5).
    pub xi0: f64,
    /// eta grid, decreasing from 1.
    eta: Vec<f64>,
    /// F, G, H on the grid.
    f: Vec<f64>,
    g: Vec<f64>,
    h: Vec<f64>,
}

/// Derivatives (F', G', H') of the similarity system at eta.
fn rhs(gamma: f64, eta: f64, y: [f64; 3]) -> [f64; 3] {
    let [f, g, h] = y;
    let w = f - eta;
    let c2 = gamma * h / g;
    let df = (1.5 * f * w + h / g * (2.0 * gamma * f / eta - 3.0)) / (w * w - c2);
    let dg = -g * (df + 2.0 * f / eta) / w;
    let dh = h * (gamma * dg / g + 3.0 / w);
    [df, dg, dh]
}

impl Sedov {
    /// Integrate the solution for adiabatic index `gamma` down to eta = 1e-3.
    pub fn new(gamma: f64) -> Self {
        let n = 200_000;
        let eta_min = 1e-3;
        let step = -(1.0 - eta_min) / n as f64;
        let mut y = [2.0 / (gamma + 1.0), (gamma + 1.0) / (gamma - 1.0), 2.0 / (gamma + 1.0)];
        let mut eta = 1.0;
        let (mut etas, mut fs, mut gs, mut hs) = (vec![eta], vec![y[0]], vec![y[1]], vec![y[2]]);
        for _ in 0..n {
            let add = |a: [f64; 3], b: [f64; 3], s: f64| [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]];
            let k1 = rhs(gamma, eta, y);
            let k2 = rhs(gamma, eta + 0.5 * step, add(y, k1, 0.5 * step));
            let k3 = rhs(gamma, eta + 0.5 * step, add(y, k2, 0.5 * step));
            let k4 = rhs(gamma, eta + step, add(y, k3, step));
            for k in 0..3 {
                y[k] += step / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
            }
            eta += step;
            etas.push(eta);
            fs.push(y[0]);
            gs.push(y[1].max(0.0));
            hs.push(y[2]);
        }
        let mut s = Self { gamma, xi0: 0.0, eta: etas, f: fs, g: gs, h: hs };
        let j = s.integral(|f, g, h| 0.5 * g * f * f + h / (gamma - 1.0));
        s.xi0 = (25.0 / (16.0 * PI * j)).powf(0.2);
        s
    }

    /// int_0^1 q(F, G, H) eta^2 d eta by the trapezoidal rule on the grid (the missing core
    /// below eta = 1e-3 holds a negligible share).
    fn integral(&self, q: impl Fn(f64, f64, f64) -> f64) -> f64 {
        let mut s = 0.0;
        for k in 1..self.eta.len() {
            let a = q(self.f[k - 1], self.g[k - 1], self.h[k - 1]) * self.eta[k - 1].powi(2);
            let b = q(self.f[k], self.g[k], self.h[k]) * self.eta[k].powi(2);
            s += 0.5 * (a + b) * (self.eta[k - 1] - self.eta[k]);
        }
        s
    }

    /// 3 int_0^1 G eta^2 d eta: the swept mass over (4 pi / 3) R^3 rho0, 1 for an exact solution.
    pub fn mass_integral(&self) -> f64 {
        3.0 * self.integral(|_, g, _| g)
    }

    /// Shock radius at time t for energy e in density rho0.
    pub fn shock_radius(&self, e: f64, t: f64, rho0: f64) -> f64 {
        self.xi0 * (e * t * t / rho0).powf(0.2)
    }

    /// (F, G, H) at eta in [0, 1], linear interpolation (the innermost value below 1e-3).
    pub fn similarity(&self, eta: f64) -> (f64, f64, f64) {
        if eta >= 1.0 {
            return (self.f[0], self.g[0], self.h[0]);
        }
        let n = self.eta.len() - 1;
        let x = (1.0 - eta) / (1.0 - self.eta[n]) * n as f64;
        if x >= n as f64 {
            return (self.f[n], self.g[n], self.h[n]);
        }
        let k = x.floor() as usize;
        let t = x - k as f64;
        let lerp = |v: &[f64]| v[k] + (v[k + 1] - v[k]) * t;
        (lerp(&self.f), lerp(&self.g), lerp(&self.h))
    }

    /// Density, radial velocity and pressure at radius r and time t (upstream: rho0, 0, 0).
    pub fn profile(&self, r: f64, e: f64, t: f64, rho0: f64) -> (f64, f64, f64) {
        let big_r = self.shock_radius(e, t, rho0);
        if r > big_r {
            return (rho0, 0.0, 0.0);
        }
        let d = 0.4 * big_r / t;
        let (f, g, h) = self.similarity(r / big_r);
        (rho0 * g, d * f, rho0 * d * d * h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xi0, the post-shock density and the central pressure ratio against the values in
    /// ../shared/reference/PHYSICS-NOTES.md (Kamm & Timmes 2007): xi0 = 1.151666 (5/3) and
    /// 1.032777 (1.4), P_c/P_2 = 0.306 and 0.365; mass conserved.
    #[test]
    fn matches_published_constants() {
        for (gamma, xi0, pc) in [(5.0 / 3.0, 1.151666, 0.306), (1.4, 1.032777, 0.365)] {
            let s = Sedov::new(gamma);
            assert!((s.xi0 - xi0).abs() < 2e-5, "gamma {gamma}: xi0 = {}", s.xi0);
            let m = s.mass_integral();
            assert!((m - 1.0).abs() < 1e-4, "gamma {gamma}: mass integral {m}");
            let (_, g1, h1) = s.similarity(1.0);
            assert!((g1 - (gamma + 1.0) / (gamma - 1.0)).abs() < 1e-12);
            let (_, _, h0) = s.similarity(0.0);
            println!("gamma {gamma}: xi0 {:.6}, mass integral {m:.6}, P_c/P_2 {:.4}", s.xi0, h0 / h1);
            assert!((h0 / h1 - pc).abs() < 2e-3, "gamma {gamma}: P_c/P_2 = {}", h0 / h1);
        }
        // gamma = 1.4 with E = 0.851072 puts the shock at R = 1 at t = 1 (Kamm & Timmes)
        let s = Sedov::new(1.4);
        assert!((s.shock_radius(0.851072, 1.0, 1.0) - 1.0).abs() < 2e-5);
    }
}
