//! Equation of state of the gas and the conversions between the thermal variables.
//!
//! Ideal gas: P = (gamma - 1) rho u = A rho^gamma, with the entropic function
//! A = (gamma - 1) u / rho^(gamma - 1) (Springel & Hernquist 2002, sec. 2; lecture notes,
//! "SPH entropy formulation"), and sound speed c = sqrt(gamma P / rho).
//! Isothermal: every particle keeps its initial u, P = (gamma - 1) rho u and c = sqrt(P / rho).

use crate::config::{EosKind, Formulation, HydroConfig};

/// The equation of state and the formulation's thermal variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eos {
    /// Adiabatic index.
    pub gamma: f64,
    /// Ideal or isothermal.
    pub kind: EosKind,
    /// Whether the integrated variable is A (entropy formulations) or u (energy formulation).
    pub integrates_entropy: bool,
}

impl Eos {
    /// The equation of state of `cfg`.
    pub fn new(cfg: &HydroConfig) -> Self {
        let integrates_entropy = cfg.formulation != Formulation::Energy && cfg.eos == EosKind::Ideal;
        Self { gamma: cfg.gamma, kind: cfg.eos, integrates_entropy }
    }

    /// Pressure from density and specific internal energy.
    #[inline]
    pub fn pressure(&self, rho: f64, u: f64) -> f64 {
        (self.gamma - 1.0) * rho * u
    }

    /// Sound speed from density and pressure (adiabatic, or isothermal).
    #[inline]
    pub fn sound_speed(&self, rho: f64, p: f64) -> f64 {
        match self.kind {
            EosKind::Ideal => (self.gamma * p / rho).sqrt(),
            EosKind::Isothermal => (p / rho).sqrt(),
        }
    }

    /// rho^(gamma - 1); for gamma = 5/3 as the square of `math::cube_root`, about four times
    /// as fast as the general power (the drift evaluates it for every gas particle each step).
    #[inline]
    pub fn rho_pow(&self, rho: f64) -> f64 {
        if self.gamma == 5.0 / 3.0 {
            let c = crate::math::cube_root(rho);
            c * c
        } else {
            rho.powf(self.gamma - 1.0)
        }
    }

    /// A = (gamma - 1) u / rho^(gamma - 1).
    #[inline]
    pub fn entropy_from_u(&self, u: f64, rho: f64) -> f64 {
        (self.gamma - 1.0) * u / self.rho_pow(rho)
    }

    /// u = A rho^(gamma - 1) / (gamma - 1).
    #[inline]
    pub fn u_from_entropy(&self, a: f64, rho: f64) -> f64 {
        a * self.rho_pow(rho) / (self.gamma - 1.0)
    }

    /// Specific internal energy of a particle whose integrated variable is `thermal`.
    #[inline]
    pub fn u_of_thermal(&self, thermal: f64, rho: f64) -> f64 {
        if self.integrates_entropy {
            self.u_from_entropy(thermal, rho)
        } else {
            thermal
        }
    }

    /// The integrated variable of a particle with internal energy `u`.
    #[inline]
    pub fn thermal_of_u(&self, u: f64, rho: f64) -> f64 {
        if self.integrates_entropy {
            self.entropy_from_u(u, rho)
        } else {
            u
        }
    }

    /// d(thermal)/dt from a heating rate du/dt at fixed density: dA/dt = (gamma - 1) / rho^(gamma-1)
    /// du/dt (lecture notes, entropy formulation with viscosity), or du/dt itself.
    #[inline]
    pub fn thermal_rate_of_heating(&self, du_dt: f64, rho: f64) -> f64 {
        if self.integrates_entropy {
            (self.gamma - 1.0) / self.rho_pow(rho) * du_dt
        } else {
            du_dt
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_thirds_fast_power_matches_the_general_one() {
        let cfg = HydroConfig { gamma: 5.0 / 3.0, ..HydroConfig::default() };
        let e = Eos::new(&cfg);
        for k in 0..2000 {
            let rho = 10f64.powf(-8.0 + 16.0 * k as f64 / 2000.0);
            let (fast, slow) = (e.rho_pow(rho), rho.powf(e.gamma - 1.0));
            assert!((fast - slow).abs() <= 1e-14 * slow, "rho {rho}: {fast} vs {slow}");
        }
    }

    #[test]
    fn conversions_invert_and_match_the_ideal_gas() {
        let cfg = HydroConfig { gamma: 1.4, ..HydroConfig::default() };
        let e = Eos::new(&cfg);
        let (rho, u) = (0.7, 2.5);
        let a = e.entropy_from_u(u, rho);
        assert!((e.u_from_entropy(a, rho) - u).abs() < 1e-14);
        // P = A rho^gamma = (gamma - 1) rho u
        assert!((a * rho.powf(1.4) - e.pressure(rho, u)).abs() < 1e-14);
        // c^2 = gamma P / rho = gamma (gamma - 1) u
        let c = e.sound_speed(rho, e.pressure(rho, u));
        assert!((c * c - 1.4 * 0.4 * u).abs() < 1e-13);
        // a heating rate at fixed density changes A by (gamma-1)/rho^(gamma-1) du
        let du = 1e-3;
        let da = e.thermal_rate_of_heating(du, rho);
        assert!((e.u_from_entropy(a + da, rho) - (u + du)).abs() < 1e-14);
    }
}
