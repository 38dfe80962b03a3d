//! Jeans-resolution diagnosis of self-gravitating gas (issue 15, point 1). SPH resolves
//! gravitational collapse only while the Jeans mass exceeds the mass of a kernel's worth of
//! particles; below it, gas fragments for numerical reasons alone (Bate & Burkert 1997, MNRAS
//! 288, 1060; Truelove et al. 1997, ApJ 489, L179). For every gas particle, with the adiabatic
//! sound speed c_s of its EOS:
//! - Jeans length lambda_J = (pi c_s^2 / (G rho))^(1/2),
//! - Jeans mass M_J = (pi^(5/2) / 6) c_s^3 G^(-3/2) rho^(-1/2) (the mass of a sphere of diameter
//!   lambda_J),
//! - the ratios M_J / (N_ngb m) and lambda_J / h (h the kernel support; with ASPH kernels the
//!   thinnest principal length h short, as is the floor's H below), each unresolved below
//!   `jeans.factor` (1.5 by default: Bate & Burkert's minimum resolvable mass 1.5 N_ngb m).
//!
//! The stage computes nothing per step: the census runs when a diagnostics row or a snapshot
//! is written (one pass over the gas), so the step cost is unchanged.
//!
//! **Softening against h** (issue 15, point 2): at the first diagnostics row and in the
//! end-of-run report, the gas softening's spline support 2.8 eps over the median kernel
//! support h (ASPH: thinnest principal length) of the densest 1% of the gas, and the regime it puts the run in: eps >> h (ratio
//! above 2: gravity softer than the pressure scale, collapse below eps suppressed), eps ~ h
//! (0.5 to 2, Bate & Burkert's recommendation eps = h), eps << h (below 0.5: self-gravity
//! resolved below the kernel, where SPH pressure cannot resist it, the regime of artificial
//! fragmentation; logged as a warning).

use crate::config::{Config, GasSoftening, JeansAction, JeansFloorForm};
use crate::io::fields::{FieldData, Values};
use crate::math::ordered_sum;
use crate::physics::eos::Eos;
use crate::pipeline::{Stage, State, StepCtx};
use crate::units::Dims;
use rayon::prelude::*;
use std::f64::consts::PI;

/// The Jeans pressure floor of `jeans.action = "floor"` (issue 15, point 3): P_J = k G rho^2
/// H^2 / gamma with H the kernel support, k = (4 / pi) N_J^(2/3) (mass form, the GEAR floor) or
/// N_L^2 / pi (length form: then lambda_J = (pi gamma P_J / (G rho^2))^(1/2) = N_L H). It
/// replaces a smaller pressure in the momentum equation and the signal speed (Hopkins 2013,
/// MNRAS 428, 2840, eq. 12 with P_i, P_j floored), never in the thermal equations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureFloor {
    /// k G / gamma [internal pressure / (density^2 length^2)].
    k_g_over_gamma: f64,
}

impl PressureFloor {
    /// The floor of `cfg`, or None unless `jeans.action = "floor"` with self-gravity.
    pub fn of_config(cfg: &Config) -> Option<PressureFloor> {
        if cfg.jeans.action != JeansAction::Floor || cfg.gravity.solver == crate::config::GravitySolver::None {
            return None;
        }
        let k = match cfg.jeans.floor {
            JeansFloorForm::Mass => 4.0 / PI * cfg.jeans.floor_mass_number.powf(2.0 / 3.0),
            JeansFloorForm::Length => cfg.jeans.floor_length_number.powi(2) / PI,
        };
        Some(PressureFloor { k_g_over_gamma: k * cfg.units.units().g_internal / cfg.hydro.gamma })
    }

    /// P_J at density `rho` and kernel support `h`.
    #[inline]
    pub fn pressure(&self, rho: f64, h: f64) -> f64 {
        self.k_g_over_gamma * rho * rho * h * h
    }
}

/// The diagnosis stage.
pub struct JeansGuard {
    eos: Eos,
    /// Gravitational constant [internal units].
    g: f64,
    n_ngb: f64,
    factor: f64,
    action: JeansAction,
    warn_step: f64,
    /// Unresolved mass fraction at the last warning (or the first census).
    reported: Option<f64>,
    /// The last census, for the end-of-run report.
    last: Option<Census>,
    /// Spline support of the gas softening [internal length]; None when it is adaptive.
    softening_support: Option<f64>,
    /// The softening regime line, once measured.
    regime: Option<String>,
    /// cm^2/s^2 per internal specific energy (0 for dimensionless units: no temperatures).
    u_to_cgs: f64,
    /// With `abort`: the first unresolved active particle found, described.
    stop: Option<String>,
    /// With `floor`: the floor, for the count of gas on it.
    floor: Option<PressureFloor>,
}

/// The Jeans ratios of one gas particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JeansRatios {
    /// M_J / (N_ngb m).
    pub mass: f64,
    /// lambda_J / h.
    pub length: f64,
}

/// Jeans length and mass of gas of density `rho` and sound speed `c` with gravitational
/// constant `g`: (lambda_J, M_J).
pub fn jeans_length_and_mass(rho: f64, c: f64, g: f64) -> (f64, f64) {
    let lambda = (PI * c * c / (g * rho)).sqrt();
    let mass = PI.powf(2.5) / 6.0 * c * c * c / (g.powf(1.5) * rho.sqrt());
    (lambda, mass)
}

/// Unresolved gas at one moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Census {
    /// Gas particles below the factor in M_J / (N_ngb m), and their mass over the gas mass.
    pub n_unresolved: usize,
    pub mass_fraction: f64,
    /// Gas particles below the factor in lambda_J / h.
    pub n_unresolved_length: usize,
    /// Smallest M_J / (N_ngb m).
    pub min_mass_ratio: f64,
}

impl JeansGuard {
    pub fn new(cfg: &Config) -> Self {
        Self {
            eos: Eos::new(&cfg.hydro),
            g: cfg.units.units().g_internal,
            n_ngb: cfg.hydro.neighbours_in_use(),
            factor: cfg.jeans.factor,
            action: cfg.jeans.action,
            warn_step: cfg.jeans.warn_step,
            reported: None,
            last: None,
            softening_support: match cfg.gravity.gas_softening {
                GasSoftening::Fixed => Some(crate::kernel::softening::SPLINE_PER_PLUMMER * cfg.gravity.softening_gas),
                GasSoftening::Adaptive => None,
            },
            regime: None,
            u_to_cgs: {
                let u = cfg.units.units();
                if u.is_dimensionless() {
                    0.0
                } else {
                    u.velocity_cm_s * u.velocity_cm_s
                }
            },
            stop: None,
            floor: PressureFloor::of_config(cfg),
        }
    }

    /// Gas particles whose own pressure is below the floor, and their mass over the gas mass.
    fn on_floor(&self, state: &State) -> (usize, f64) {
        let (p, Some(floor)) = (&state.particles, self.floor) else {
            return (0, 0.0);
        };
        let g = &p.gas;
        if g.density.len() != p.n_gas || g.h.len() != p.n_gas {
            return (0, 0.0);
        }
        let below: Vec<bool> = (0..p.n_gas)
            .map(|i| {
                self.eos.pressure(g.density[i], g.u[i]) < floor.pressure(g.density[i], g.kernel_thinnest(i, g.h[i]))
            })
            .collect();
        let m = &p.all.mass;
        let m_gas = ordered_sum(p.n_gas, |i| m[i]);
        let m_below = ordered_sum(p.n_gas, |i| if below[i] { m[i] } else { 0.0 });
        (below.iter().filter(|&&b| b).count(), if m_gas > 0.0 { m_below / m_gas } else { 0.0 })
    }

    /// M_J / (N_ngb m) of gas particle i of `state`.
    fn mass_ratio(&self, state: &State, i: usize) -> f64 {
        let (g, m) = (&state.particles.gas, state.particles.all.mass[i]);
        let rho = g.density[i];
        let c = self.eos.sound_speed(rho, self.eos.pressure(rho, g.u[i]));
        jeans_length_and_mass(rho, c, self.g).1 / (self.n_ngb * m)
    }

    /// With `abort`, the active gas particle of smallest ID below the factor, described in one
    /// line: ID, density, temperature (primordial CIE mean molecular weight) and ratio.
    fn first_unresolved(&self, ctx: &StepCtx, state: &State) -> Option<String> {
        let p = &state.particles;
        let n_gas = p.n_gas;
        let i = ctx
            .active
            .list
            .iter()
            .copied()
            .filter(|&i| i < n_gas && self.mass_ratio(state, i) < self.factor)
            .min_by_key(|&i| p.all.id[i])?;
        let u = p.gas.u[i];
        let t = (self.u_to_cgs > 0.0)
            .then(|| crate::physics::cooling::rates::temperature_of_u(u * self.u_to_cgs, self.eos.gamma, 0.76))
            .flatten()
            .map_or("n/a".to_string(), |t| format!("{t:.4e} K"));
        Some(format!(
            "gas particle ID {} is Jeans-unresolved: density {:.4e}, temperature {t}, M_J / (N_ngb m) = {:.4e} < {} (jeans.action = \"abort\")",
            p.all.id[i],
            p.gas.density[i],
            self.mass_ratio(state, i),
            self.factor
        ))
    }

    /// The regime line: 2.8 eps against the median h of the densest 1% of the gas.
    fn softening_regime(&self, state: &State) -> Option<String> {
        let g = &state.particles.gas;
        if g.density.is_empty() || g.h.len() != g.density.len() {
            return None;
        }
        let mut by_density: Vec<(f64, f64)> =
            (0..g.density.len()).map(|i| (g.density[i], g.kernel_thinnest(i, g.h[i]))).collect();
        by_density.sort_by(|a, b| b.0.total_cmp(&a.0));
        let n = (by_density.len() / 100).max(1);
        let mut h: Vec<f64> = by_density[..n].iter().map(|x| x.1).collect();
        h.sort_by(|a, b| a.total_cmp(b));
        let h_dense = h[h.len() / 2];
        let Some(support) = self.softening_support else {
            // measured: a 3,000-particle cooling disk without the floor collapsed into 5-particle
            // knots with dt < 1e-9 within 8 Myr; with fixed softening its knots stop at eps
            let unguarded = if self.action == JeansAction::Floor {
                ""
            } else {
                "; warning: adaptive softening does not stop Jeans-unresolved gas from collapsing (the softening shrinks with it): without jeans.action = \"floor\" such gas collapses until its time steps vanish"
            };
            return Some(format!(
                "jeans: adaptive gas softening: every gas particle's softening support is its kernel support (median h = {h_dense:.4e} in the densest 1% of the gas, {n} particles), regime eps ~ h, as Bate & Burkert (1997) recommend{unguarded}"
            ));
        };
        let ratio = support / h_dense;
        let (regime, advice) = if ratio > 2.0 {
            ("eps >> h", "gravity is softer than the kernel: collapse below the softening is suppressed")
        } else if ratio >= 0.5 {
            ("eps ~ h", "as Bate & Burkert (1997) recommend")
        } else {
            ("eps << h", "warning: self-gravity is resolved below the kernel, where pressure cannot resist it (artificial fragmentation; Bate & Burkert 1997)")
        };
        Some(format!(
            "jeans: gas softening support 2.8 eps = {support:.4e} against the median h = {h_dense:.4e} of the densest 1% of the gas ({n} particles): ratio {ratio:.3}, regime {regime}; {advice}"
        ))
    }

    /// The ratios of every gas particle (empty before the first density computation).
    pub fn ratios(&self, state: &State) -> Vec<JeansRatios> {
        let p = &state.particles;
        let g = &p.gas;
        if g.density.len() != p.n_gas || g.h.len() != p.n_gas {
            return vec![];
        }
        (0..p.n_gas)
            .into_par_iter()
            .map(|i| {
                let rho = g.density[i];
                let c = self.eos.sound_speed(rho, self.eos.pressure(rho, g.u[i]));
                let (lambda, m_j) = jeans_length_and_mass(rho, c, self.g);
                JeansRatios { mass: m_j / (self.n_ngb * p.all.mass[i]), length: lambda / g.kernel_thinnest(i, g.h[i]) }
            })
            .collect()
    }

    /// The census of `ratios` (mass-weighted with the gas masses of `state`).
    fn census(&self, state: &State, ratios: &[JeansRatios]) -> Census {
        let m = &state.particles.all.mass;
        let unresolved = |r: &JeansRatios| r.mass < self.factor;
        let m_gas = ordered_sum(ratios.len(), |i| m[i]);
        let m_bad = ordered_sum(ratios.len(), |i| if unresolved(&ratios[i]) { m[i] } else { 0.0 });
        Census {
            n_unresolved: ratios.iter().filter(|r| unresolved(r)).count(),
            mass_fraction: if m_gas > 0.0 { m_bad / m_gas } else { 0.0 },
            n_unresolved_length: ratios.iter().filter(|r| r.length < self.factor).count(),
            min_mass_ratio: ratios.iter().map(|r| r.mass).fold(f64::INFINITY, f64::min),
        }
    }
}

impl Stage for JeansGuard {
    fn name(&self) -> &'static str {
        "jeans"
    }

    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> crate::error::Result<()> {
        if self.action == JeansAction::Abort && self.stop.is_none() {
            self.stop = self.first_unresolved(ctx, state);
        }
        Ok(())
    }

    fn stop_request(&self) -> Option<String> {
        self.stop.clone()
    }

    fn report(&self) -> Option<String> {
        let c = self.last?;
        let regime = self.regime.as_deref().map_or(String::new(), |r| format!("; {}", r.trim_start_matches("jeans: ")));
        Some(format!(
            "{} gas particles ({:.4} of the gas mass) below {} N_ngb m in Jeans mass, {} below {} h in Jeans length, at the last diagnostics row; smallest M_J / (N_ngb m) {:.3e}{regime}",
            c.n_unresolved, c.mass_fraction, self.factor, c.n_unresolved_length, self.factor, c.min_mass_ratio
        ))
    }

    fn diagnostics_columns(&self) -> Vec<&'static str> {
        let mut c = vec![
            "jeans_unresolved",
            "jeans_unresolved_mass_fraction",
            "jeans_unresolved_length",
            "jeans_min_mass_ratio",
            "jeans_max_density",
        ];
        if self.floor.is_some() {
            c.extend(["jeans_floored", "jeans_floored_mass_fraction"]);
        }
        c
    }

    fn diagnostics(&mut self, state: &State) -> (Vec<f64>, Vec<String>) {
        let ratios = self.ratios(state);
        let floored = self.floor.map(|_| self.on_floor(state));
        let with_floor = |mut v: Vec<f64>| {
            if let Some((n, f)) = floored {
                v.extend([n as f64, f]);
            }
            v
        };
        if ratios.is_empty() {
            return (with_floor(vec![0.0, 0.0, 0.0, f64::NAN, f64::NAN]), vec![]);
        }
        let c = self.census(state, &ratios);
        self.last = Some(c);
        // the softening regime once, at the first row (the end-of-run report repeats it)
        let first_regime = if self.regime.is_none() {
            self.regime = self.softening_regime(state);
            self.regime.clone()
        } else {
            None
        };
        let moved = self.reported.is_none_or(|f| (c.mass_fraction - f).abs() > self.warn_step);
        let note = (self.action == JeansAction::Warn && moved).then(|| {
            format!(
                "jeans: {} gas particles, {:.4} of the gas mass, have M_J < {} N_ngb m (smallest ratio {:.3e})",
                c.n_unresolved, c.mass_fraction, self.factor, c.min_mass_ratio
            )
        });
        if moved {
            self.reported = Some(c.mass_fraction);
        }
        // the densest gas (as of the particles' last density solves), for the collapse tests'
        // density peaks
        let rho_max = state.particles.gas.density.iter().copied().fold(0.0, f64::max);
        let values = with_floor(vec![
            c.n_unresolved as f64,
            c.mass_fraction,
            c.n_unresolved_length as f64,
            c.min_mass_ratio,
            rho_max,
        ]);
        (values, first_regime.into_iter().chain(note).collect())
    }

    fn output_fields(&self, state: &State) -> Vec<FieldData<'static>> {
        let ratios = self.ratios(state);
        if ratios.is_empty() {
            return vec![];
        }
        let field = |name: &str, desc: &str, v: Vec<f64>| FieldData {
            name: name.into(),
            ptype: 0,
            dims: Dims::NONE,
            description: desc.into(),
            values: Values::F64(v.into()),
        };
        vec![
            field(
                "JeansMassRatio",
                "Jeans mass (pi^(5/2) / 6) c_s^3 G^(-3/2) rho^(-1/2) over N_ngb times the particle mass",
                ratios.iter().map(|r| r.mass).collect(),
            ),
            field(
                "JeansLengthRatio",
                "Jeans length (pi c_s^2 / (G rho))^(1/2) over the kernel support h (ASPH: its thinnest principal length)",
                ratios.iter().map(|r| r.length).collect(),
            ),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Jeans mass is the mass of a sphere of diameter lambda_J, and lambda_J^2 = pi c^2 /
    /// (G rho), in three unit systems.
    #[test]
    fn jeans_mass_is_the_sphere_of_diameter_lambda() {
        for (rho, c, g) in [(1.0, 1.0, 1.0), (3.7e-2, 0.21, 4.3e4), (2.0e5, 13.0, 6.674e-8)] {
            let (lambda, m) = jeans_length_and_mass(rho, c, g);
            let sphere = 4.0 * PI / 3.0 * (0.5 * lambda).powi(3) * rho;
            assert!((m / sphere - 1.0).abs() < 1e-12, "{m} vs {sphere}");
            assert!((lambda * lambda * g * rho / (PI * c * c) - 1.0).abs() < 1e-12);
        }
    }

    /// Gas exactly on the floor has lambda_J = N_L H in the length form and 2 N_J^(1/3) H in the
    /// mass form (c^2 = gamma P_J / rho), in galactic units; no floor without the action or
    /// without gravity.
    #[test]
    fn gas_on_the_floor_has_the_jeans_length_of_its_form() {
        let mut cfg = Config::default();
        cfg.units.system = crate::units::UnitSystemKind::Galactic;
        cfg.gravity.solver = crate::config::GravitySolver::Tree;
        assert_eq!(PressureFloor::of_config(&cfg), None);
        cfg.jeans.action = JeansAction::Floor;
        let g = cfg.units.units().g_internal;
        let gamma = cfg.hydro.gamma;
        for (form, want_per_h) in [
            (JeansFloorForm::Length, cfg.jeans.floor_length_number),
            (JeansFloorForm::Mass, 2.0 * cfg.jeans.floor_mass_number.cbrt()),
        ] {
            cfg.jeans.floor = form;
            let floor = PressureFloor::of_config(&cfg).unwrap();
            for (rho, h) in [(1e-3, 2.0), (0.31, 0.39), (40.0, 0.02)] {
                let c = (gamma * floor.pressure(rho, h) / rho).sqrt();
                let (lambda, _) = jeans_length_and_mass(rho, c, g);
                assert!((lambda / (want_per_h * h) - 1.0).abs() < 1e-12, "{form:?}: lambda_J {lambda} at H = {h}");
            }
        }
        cfg.gravity.solver = crate::config::GravitySolver::None;
        assert_eq!(PressureFloor::of_config(&cfg), None);
    }
}
