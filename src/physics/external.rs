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
use crate::pipeline::{DtVotes, Per, Stage, StageArrays, State, StepCtx};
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

/// E_c(s) = Phi + r |a| / 2 of the circular orbits at equally spaced s = ln r over the
/// range `circular_time_at_energy` searches, so that a vote starts the root search from the
/// two nodes around its energy instead of the whole range (about half the evaluations).
#[derive(Debug, Clone)]
pub struct CircularTable {
    s0: f64,
    ds: f64,
    energy: Vec<f64>,
}

/// Nodes of a `CircularTable` (0.045 apart in ln r over its 20 decades).
const CIRCULAR_NODES: usize = 1025;

impl CircularTable {
    /// The table of `profile` with the range of `circular_time_at_energy(.., r_scale)`.
    pub fn new(profile: &Profile, r_scale: f64) -> Self {
        let (s0, s1) = ((1e-10 * r_scale).ln(), (1e10 * r_scale).ln());
        let ds = (s1 - s0) / (CIRCULAR_NODES - 1) as f64;
        let energy = (0..CIRCULAR_NODES).map(|k| profile.circular(node(s0, ds, k).exp()).0).collect();
        Self { s0, ds, energy }
    }

    /// `Profile::circular_time_at_energy` of `profile` (the table's) at energy `e`.
    pub fn circular_time(&self, profile: &Profile, e: f64) -> Option<f64> {
        let last = self.energy.len() - 1;
        let s = |k: usize| node(self.s0, self.ds, k);
        // the first node at or above e: the root lies in (k - 1, k]
        let k = self.energy.partition_point(|&ec| ec < e);
        if k == 0 || k > last {
            return profile.circular_time_in(e, (s(0), self.energy[0] - e), (s(last), self.energy[last] - e));
        }
        profile.circular_time_in(e, (s(k - 1), self.energy[k - 1] - e), (s(k), self.energy[k] - e))
    }
}

/// Node k of a table starting at s0 with spacing ds (the last node computed the same way).
#[inline]
fn node(s0: f64, ds: f64, k: usize) -> f64 {
    s0 + ds * k as f64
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
        let (a, b) = ((1e-10 * r_scale).ln(), (1e10 * r_scale).ln());
        self.circular_time_in(e, (a, f(a)), (b, f(b)))
    }

    /// `circular_time_at_energy` from the bracket (a, E_c(e^a) - e), (b, E_c(e^b) - e) in
    /// s = ln r, the whole range's ends or a `CircularTable`'s nodes around the root.
    fn circular_time_in(&self, e: f64, (mut a, mut fa): (f64, f64), (mut b, mut fb): (f64, f64)) -> Option<f64> {
        let f = |s: f64| self.circular(s.exp()).0 - e;
        if fb == 0.0 {
            return Some(self.circular(b.exp()).1);
        }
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
    /// The circular-orbit energies of the orbital vote, made at its first use (it needs the
    /// run's G).
    circular: std::sync::OnceLock<CircularTable>,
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
            circular: std::sync::OnceLock::new(),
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
        let table = (criterion == ExternalCriterion::Orbital)
            .then(|| self.circular.get_or_init(|| CircularTable::new(&profile, r_scale)));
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
                    table.and_then(|t| t.circular_time(&profile, e)).unwrap_or_else(local)
                }
            };
            eta * t_dyn
        });
    }

    fn permute(&mut self, perm: &[usize]) {
        permute_vec(&mut self.pot_ext, perm);
    }

    fn travelling_arrays(&mut self) -> Vec<(&'static str, Per, &mut Vec<f64>)> {
        vec![("pot_ext", Per::Particle, &mut self.pot_ext)]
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

    /// Starting from the table's nodes around the energy gives the root of the search over
    /// the whole range (the slow twin), for bound energies from deep inside to far out and for
    /// energies on the nodes themselves; unbound energies give None either way.
    #[test]
    fn circular_table_gives_the_whole_range_root() {
        for p in &every_profile() {
            let table = CircularTable::new(p, 1.0);
            // from 1e-4 scale radii out (further in, E_c's rounding leaves both searches ~1e-5 off)
            let mut radii: Vec<f64> = (-35..=70).map(|k| 1.3f64.powi(k)).collect();
            radii.extend(
                (0..CIRCULAR_NODES).step_by(97).map(|k| node(table.s0, table.ds, k).exp()).filter(|&r| r > 1e-4),
            );
            for r in radii {
                let e = p.circular(r).0;
                let (fast, slow) = (table.circular_time(p, e), p.circular_time_at_energy(e, 1.0));
                // as against bisection: where E_c is flat in ln r rounding moves the root
                let tol = if r < 0.01 { 1e-7 } else { 1e-10 };
                match (fast, slow) {
                    (Some(a), Some(b)) => assert!((a / b - 1.0).abs() < tol, "{p:?} r = {r}: {a} vs {b}"),
                    (a, b) => assert_eq!(a.is_some(), b.is_some(), "{p:?} r = {r}"),
                }
            }
            assert!(table.circular_time(p, 1e300).is_none());
        }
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
