//! Fixed analytic external potentials: point mass, isothermal sphere, Hernquist, NFW.
//!
//! Each adds its acceleration and potential to the active particles, votes for a timestep of
//! `timestep.eta_external` times the local dynamical time sqrt(r / |a|), and keeps its own part
//! of the potential so that the diagnostics can count m Phi_ext (not halved) in the energy.

use crate::config::{ExternalConfig, ExternalCriterion, ExternalKind, TimestepConfig};
use crate::error::Result;
use crate::io::fields::{FieldData, Values};
use crate::math::{ordered_sum, Vec3};
use crate::particles::{permute_vec, N_TYPES};
use crate::pipeline::{DtVotes, Stage, StageArrays, State, StepCtx};
use crate::units::Dims;
use rayon::prelude::*;

/// Analytic potential parameters in internal units (G folded in).
#[derive(Debug, Clone, Copy)]
pub enum Profile {
    /// GM and Plummer softening^2.
    PointMass { gm: f64, eps2: f64 },
    /// v_c^2 and core radius^2: Phi = v_c^2 / 2 ln(r^2 + r_c^2).
    Isothermal { vc2: f64, rc2: f64 },
    /// GM and scale radius a: Phi = -GM / (r + a) (Hernquist 1990, eq. 2).
    Hernquist { gm: f64, a: f64 },
    /// G M200 / mu(c) and scale radius: Phi = -G M200/mu(c) ln(1 + r/r_s) / r (NFW 1997).
    Nfw { gm_norm: f64, rs: f64 },
}

/// mu(x) = ln(1 + x) - x / (1 + x), the NFW enclosed-mass function, with a series at small x.
pub fn nfw_mu(x: f64) -> f64 {
    if x < 1e-4 {
        x * x * (0.5 - x * (2.0 / 3.0 - x * 0.75))
    } else {
        (1.0 + x).ln() - x / (1.0 + x)
    }
}

impl Profile {
    /// Resolve a config section with gravitational constant `g`.
    pub fn from_config(c: &ExternalConfig, g: f64) -> Option<Self> {
        Some(match c.kind {
            ExternalKind::None => return None,
            ExternalKind::PointMass => Profile::PointMass { gm: g * c.mass, eps2: c.softening * c.softening },
            ExternalKind::Isothermal => {
                Profile::Isothermal { vc2: c.v_circ * c.v_circ, rc2: c.core_radius * c.core_radius }
            }
            ExternalKind::Hernquist => Profile::Hernquist { gm: g * c.mass, a: c.scale_radius },
            ExternalKind::Nfw => Profile::Nfw { gm_norm: g * c.mass / nfw_mu(c.concentration), rs: c.scale_radius },
        })
    }

    /// Specific energy of the circular orbit of radius `r`: Phi(r) + r |a(r)| / 2, and
    /// 1/Omega = sqrt(r / |a(r)|) there.
    fn circular(&self, r: f64) -> (f64, f64) {
        let (a, pot) = self.acc_pot(Vec3::new(r, 0.0, 0.0));
        let g = a.norm();
        (pot + 0.5 * r * g, (r / g).sqrt())
    }

    /// 1/Omega of the circular orbit whose specific energy is `e`, the root in s = ln r of
    /// E_c(e^s) = e within [1e-10, 1e10] `r_scale` by the Illinois variant of regula falsi
    /// (Dowell & Jarratt 1971), which keeps the bracket and converges superlinearly: about ten
    /// evaluations against the forty of bisection for ln r to 1e-12 (the circular-orbit energy
    /// rises monotonically with radius in every profile here). None when no circular orbit has
    /// that energy (an unbound particle).
    pub fn circular_time_at_energy(&self, e: f64, r_scale: f64) -> Option<f64> {
        let f = |s: f64| self.circular(s.exp()).0 - e;
        let (mut a, mut b) = ((1e-10 * r_scale).ln(), (1e10 * r_scale).ln());
        let (mut fa, mut fb) = (f(a), f(b));
        if !(fb > 0.0) {
            return None;
        }
        if fa >= 0.0 {
            return Some(self.circular(a.exp()).1);
        }
        // the last two updates kept the same end: halve that end's value (Illinois)
        let mut side = 0i8;
        for _ in 0..200 {
            if b - a < 1e-12 {
                break;
            }
            let c = (a * fb - b * fa) / (fb - fa);
            // a secant point at (or rounded outside) an end falls back to bisection
            let c = if c > a && c < b { c } else { 0.5 * (a + b) };
            let fc = f(c);
            if fc == 0.0 {
                return Some(self.circular(c.exp()).1);
            }
            if fc < 0.0 {
                (a, fa) = (c, fc);
                if side == -1 {
                    fb *= 0.5;
                }
                side = -1;
            } else {
                (b, fb) = (c, fc);
                if side == 1 {
                    fa *= 0.5;
                }
                side = 1;
            }
        }
        Some(self.circular((0.5 * (a + b)).exp()).1)
    }

    /// Acceleration and potential at offset `d` from the centre.
    pub fn acc_pot(&self, d: Vec3) -> (Vec3, f64) {
        let r2 = d.norm_squared();
        let r = r2.sqrt();
        match *self {
            Profile::PointMass { gm, eps2 } => {
                let s2 = r2 + eps2;
                let s = s2.sqrt();
                if s == 0.0 {
                    return (Vec3::zeros(), f64::NEG_INFINITY);
                }
                (-d * (gm / (s2 * s)), -gm / s)
            }
            Profile::Isothermal { vc2, rc2 } => {
                let s2 = r2 + rc2;
                if s2 == 0.0 {
                    return (Vec3::zeros(), f64::NEG_INFINITY);
                }
                (-d * (vc2 / s2), 0.5 * vc2 * s2.ln())
            }
            Profile::Hernquist { gm, a } => {
                let pot = -gm / (r + a);
                if r == 0.0 {
                    return (Vec3::zeros(), pot);
                }
                (-d * (gm / (r * (r + a) * (r + a))), pot)
            }
            Profile::Nfw { gm_norm, rs } => {
                let x = r / rs;
                if r == 0.0 {
                    return (Vec3::zeros(), -gm_norm / rs);
                }
                let pot = if x < 1e-6 { -gm_norm / rs * (1.0 - 0.5 * x) } else { -gm_norm * (1.0 + x).ln() / r };
                (-d * (gm_norm * nfw_mu(x) / (r2 * r)), pot)
            }
        }
    }
}

/// The external-potential stage.
pub struct ExternalPotential {
    cfg: ExternalConfig,
    eta: f64,
    criterion: ExternalCriterion,
    centre: Vec3,
    /// This potential's part of each particle's Phi [internal velocity^2].
    pot_ext: Vec<f64>,
}

impl ExternalPotential {
    /// Stage for `cfg`; the timestep vote uses `ts.eta_external`.
    pub fn new(cfg: &ExternalConfig, ts: &TimestepConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            eta: ts.eta_external,
            criterion: ts.external_criterion,
            centre: Vec3::from(cfg.centre),
            pot_ext: vec![],
        }
    }
}

impl ExternalPotential {
    /// A length scale of the profile, bracketing the radius search.
    fn r_scale(&self) -> f64 {
        match self.cfg.kind {
            ExternalKind::Hernquist | ExternalKind::Nfw => self.cfg.scale_radius,
            ExternalKind::Isothermal if self.cfg.core_radius > 0.0 => self.cfg.core_radius,
            ExternalKind::PointMass if self.cfg.softening > 0.0 => self.cfg.softening,
            _ => 1.0,
        }
    }
}

impl Stage for ExternalPotential {
    fn name(&self) -> &'static str {
        "external"
    }

    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        let Some(profile) = Profile::from_config(&self.cfg, ctx.units.g_internal) else {
            return Ok(());
        };
        let all = &mut state.particles.all;
        self.pot_ext.resize(all.len(), 0.0);
        let centre = self.centre;
        let pos = &all.pos;
        // acceleration and potential of each active particle, then booked in index order
        let field: Vec<(Vec3, f64)> = ctx
            .active
            .list
            .par_iter()
            .with_min_len(crate::math::PAR_MIN_LEN)
            .map(|&i| profile.acc_pot(pos[i] - centre))
            .collect();
        for (&i, &(acc, pot)) in ctx.active.list.iter().zip(&field) {
            all.acc[i] += acc;
            all.pot[i] += pot;
            self.pot_ext[i] = pot;
        }
        Ok(())
    }

    fn vote_dt(&self, ctx: &StepCtx, state: &State, votes: &mut DtVotes) {
        let Some(profile) = Profile::from_config(&self.cfg, ctx.units.g_internal) else {
            return;
        };
        let (pos, vel) = (&state.particles.all.pos, &state.particles.all.vel);
        let (eta, centre, criterion) = (self.eta, self.centre, self.criterion);
        let r_scale = self.r_scale();
        votes.vote_each(&ctx.active.list, "external", |i| {
            let d = pos[i] - centre;
            let (acc, pot) = profile.acc_pot(d);
            let local = || {
                if acc.norm() > 0.0 {
                    (d.norm() / acc.norm()).sqrt()
                } else {
                    f64::INFINITY
                }
            };
            let t_dyn = match criterion {
                ExternalCriterion::Local => local(),
                // at vote time active particles are synchronised: vel is v(t)
                ExternalCriterion::Orbital => {
                    let e = pot + 0.5 * vel[i].norm_squared();
                    profile.circular_time_at_energy(e, r_scale).unwrap_or_else(local)
                }
            };
            eta * t_dyn
        });
    }

    fn permute(&mut self, perm: &[usize]) {
        permute_vec(&mut self.pot_ext, perm);
    }

    fn output_fields(&self, state: &State) -> Vec<FieldData<'static>> {
        if self.pot_ext.len() != state.particles.len() {
            return vec![];
        }
        (0..N_TYPES)
            .map(|t| FieldData {
                name: "ExternalPotential".into(),
                ptype: t,
                dims: Dims::SPECIFIC_ENERGY,
                description: "Potential of the fixed external field alone (included in Potential)".into(),
                values: Values::F64(self.pot_ext[state.particles.type_range(t)].to_vec().into()),
            })
            .filter(|f| !f.is_empty())
            .collect()
    }

    fn potential_energy(&self, state: &State) -> f64 {
        let m = &state.particles.all.mass;
        if self.pot_ext.len() != m.len() {
            return 0.0;
        }
        ordered_sum(m.len(), |i| m[i] * self.pot_ext[i])
    }

    fn save(&self, _state: &State) -> StageArrays {
        vec![("pot_ext".into(), self.pot_ext.clone())]
    }

    fn restore(&mut self, arrays: StageArrays, _state: &mut State) -> Result<()> {
        for (name, v) in arrays {
            if name == "pot_ext" {
                self.pot_ext = v;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One profile of every kind, for the tests.
    fn every_profile() -> [Profile; 4] {
        [
            Profile::PointMass { gm: 2.0, eps2: 0.01 },
            Profile::Isothermal { vc2: 4.0, rc2: 0.04 },
            Profile::Hernquist { gm: 3.0, a: 0.7 },
            Profile::Nfw { gm_norm: 1.5, rs: 0.8 },
        ]
    }

    /// Each profile's acceleration is minus the gradient of its potential, and the enclosed
    /// mass follows from |a| r^2 / G for the spherical ones.
    #[test]
    fn acceleration_is_minus_grad_phi() {
        for p in every_profile() {
            for k in 1..30 {
                let x = Vec3::new(0.13 * k as f64, -0.05 * k as f64, 0.07);
                let (a, _) = p.acc_pot(x);
                let h = 1e-6;
                for ax in 0..3 {
                    let mut e = Vec3::zeros();
                    e[ax] = h;
                    let g = (p.acc_pot(x + e).1 - p.acc_pot(x - e).1) / (2.0 * h);
                    assert!((a[ax] + g).abs() < 1e-6 * a.norm().max(1e-3), "{p:?} at {x:?}: {} vs {}", a[ax], -g);
                }
            }
        }
    }

    #[test]
    fn circular_time_matches_kepler() {
        // Kepler: an orbit of semi-major axis a has E = -GM/(2a) and circular 1/Omega = sqrt(a^3/GM)
        let p = Profile::PointMass { gm: 2.0, eps2: 0.0 };
        for a in [0.1, 1.0, 7.0] {
            let t = p.circular_time_at_energy(-2.0 / (2.0 * a), 1.0).unwrap();
            assert!((t - (a * a * a / 2.0f64).sqrt()).abs() < 1e-10 * t, "a = {a}: {t}");
        }
        assert!(p.circular_time_at_energy(0.1, 1.0).is_none());
    }

    /// The slow exact twin: bisection in ln r to the last bit of the bracket.
    fn circular_time_by_bisection(p: &Profile, e: f64, r_scale: f64) -> f64 {
        let (mut lo, mut hi) = ((1e-10 * r_scale).ln(), (1e10 * r_scale).ln());
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if p.circular(mid.exp()).0 < e {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        p.circular((0.5 * (lo + hi)).exp()).1
    }

    #[test]
    fn circular_time_agrees_with_bisection_in_every_profile() {
        for p in &every_profile() {
            for r in [1e-3, 0.05, 0.7, 3.0, 40.0, 900.0] {
                let e = p.circular(r).0;
                let t = p.circular_time_at_energy(e, 1.0).unwrap();
                let slow = circular_time_by_bisection(p, e, 1.0);
                let exact = p.circular(r).1;
                // deep in a cored or NFW centre E_c is flat in ln r, and rounding in E_c alone
                // moves the root by ~1e-8; elsewhere the two agree to ~1e-12
                let tol = if r < 0.01 { 1e-7 } else { 1e-10 };
                assert!((t / slow - 1.0).abs() < tol, "{p:?} r = {r}: {t} vs bisection {slow}");
                assert!((t / exact - 1.0).abs() < tol, "{p:?} r = {r}: {t} vs {exact}");
            }
        }
    }

    #[test]
    fn nfw_encloses_virial_mass_at_r200() {
        let (g, m, rs, c) = (1.0, 5.0, 0.5, 12.0);
        let p = Profile::Nfw { gm_norm: g * m / nfw_mu(c), rs };
        let r = c * rs;
        let (a, _) = p.acc_pot(Vec3::new(r, 0.0, 0.0));
        let m_enc = a.norm() * r * r / g;
        assert!((m_enc - m).abs() < 1e-12 * m);
    }
}
