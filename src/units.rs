//! Internal unit system, physical constants and cgs conversion factors.
//!
//! The default internal system ("galactic") has length in kpc, mass in 1e10 solar masses and
//! velocity in km/s, so time is kpc/(km/s) ≈ 0.978 Gyr and G ≈ 43009. The "dimensionless"
//! system has G = 1 and unit conversion factors of one (for test problems).

use serde::{Deserialize, Serialize};

/// Gravitational constant in cgs [cm^3 g^-1 s^-2] (CODATA 2018).
pub const G_CGS: f64 = 6.674_30e-8;
/// Kiloparsec in cm (IAU 2015: 1 pc = 648000/pi au, au = 1.495978707e13 cm).
pub const KPC_CM: f64 = 3.085_677_581_491_367e21;
/// Solar mass in g (IAU 2015 nominal GM_sun / G).
pub const MSUN_G: f64 = 1.988_409_870_698_051e33;
/// Boltzmann constant [erg/K].
pub const K_BOLTZMANN_CGS: f64 = 1.380_649e-16;
/// Proton mass [g].
pub const M_PROTON_CGS: f64 = 1.672_621_923_69e-24;
/// One year in s (Julian).
pub const YEAR_S: f64 = 3.155_76e7;

/// The unit system chosen in `[units] system`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum UnitSystemKind {
    /// kpc, 1e10 Msun, km/s; G derived (≈ 43009).
    #[default]
    Galactic,
    /// G = 1, every cgs factor 1 (test problems).
    Dimensionless,
    /// Length, mass and velocity units in cgs given by `units.length_cm`, `units.mass_g`,
    /// `units.velocity_cm_per_s`; G derived.
    Custom,
}

/// Resolved internal units: cgs value of one internal unit of each base quantity, and G.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// cm per internal length unit.
    pub length_cm: f64,
    /// g per internal mass unit.
    pub mass_g: f64,
    /// cm/s per internal velocity unit.
    pub velocity_cm_s: f64,
    /// Gravitational constant in internal units.
    pub g_internal: f64,
}

impl Units {
    /// True for a system without a physical scale (every cgs factor exactly 1).
    pub fn is_dimensionless(&self) -> bool {
        self.length_cm == 1.0 && self.mass_g == 1.0 && self.velocity_cm_s == 1.0
    }

    /// The galactic system: kpc, 1e10 Msun, km/s.
    pub fn galactic() -> Self {
        Self::from_cgs(KPC_CM, 1e10 * MSUN_G, 1e5)
    }

    /// The dimensionless system: G = 1, all cgs factors 1.
    pub fn dimensionless() -> Self {
        Self { length_cm: 1.0, mass_g: 1.0, velocity_cm_s: 1.0, g_internal: 1.0 }
    }

    /// A system from its cgs base units; G is derived from `G_CGS`.
    pub fn from_cgs(length_cm: f64, mass_g: f64, velocity_cm_s: f64) -> Self {
        let time_s = length_cm / velocity_cm_s;
        let g_internal = G_CGS * mass_g * time_s * time_s / (length_cm * length_cm * length_cm);
        Self { length_cm, mass_g, velocity_cm_s, g_internal }
    }

    /// s per internal time unit.
    pub fn time_s(&self) -> f64 {
        self.length_cm / self.velocity_cm_s
    }

    /// erg per internal energy unit.
    pub fn energy_erg(&self) -> f64 {
        self.mass_g * self.velocity_cm_s * self.velocity_cm_s
    }

    /// cgs factor of a quantity with dimensions length^l mass^m velocity^v.
    pub fn cgs_factor(&self, dims: Dims) -> f64 {
        self.length_cm.powi(dims.length) * self.mass_g.powi(dims.mass) * self.velocity_cm_s.powi(dims.velocity)
    }
}

/// Dimensions of a quantity as exponents of (length, mass, velocity) (GADGET-4's scaling
/// attributes use the same basis).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    pub length: i32,
    pub mass: i32,
    pub velocity: i32,
}

impl Dims {
    pub const NONE: Dims = Dims::new(0, 0, 0);
    pub const LENGTH: Dims = Dims::new(1, 0, 0);
    pub const MASS: Dims = Dims::new(0, 1, 0);
    pub const VELOCITY: Dims = Dims::new(0, 0, 1);
    /// velocity^2 / length
    pub const ACCELERATION: Dims = Dims::new(-1, 0, 2);
    /// velocity^2 (potential, specific energy)
    pub const SPECIFIC_ENERGY: Dims = Dims::new(0, 0, 2);
    /// mass / length^3
    pub const DENSITY: Dims = Dims::new(-3, 1, 0);
    /// Pressure.
    pub const PRESSURE: Dims = Dims::new(-3, 1, 2);
    /// length / velocity
    pub const TIME: Dims = Dims::new(1, 0, -1);

    pub const fn new(length: i32, mass: i32, velocity: i32) -> Self {
        Self { length, mass, velocity }
    }

    /// Exponent of time for the (length, mass, time) basis used by SWIFT's attributes.
    pub fn time_exponent(&self) -> i32 {
        -self.velocity
    }

    /// Exponent of length for the (length, mass, time) basis.
    pub fn length_exponent_lmt(&self) -> i32 {
        self.length + self.velocity
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn galactic_g_is_43009() {
        let u = Units::galactic();
        assert!((u.g_internal - 43009.17).abs() < 0.2, "G = {}", u.g_internal);
        // kpc / (km/s) = 0.9778 Gyr
        let gyr = u.time_s() / (1e9 * YEAR_S);
        assert!((gyr - 0.9778).abs() < 1e-3, "{gyr}");
    }
}
