//! Drift on demand for the gas's SPH quantities: density, kernel radius, u and A of a gas
//! particle are brought to the current tick only when something reads them (the active
//! particles, the force loop's neighbours, outputs), not for every particle at every step.
//!
//! Each gas particle records the tick its quantities were last predicted to
//! (`Gas::ti_predicted`). A prediction over dt (SPH continuity at fixed mass, as in
//! Springel 2005, MNRAS 364, 1105, sec. 5, for h and rho) multiplies h by
//! g = exp(x / 3), x = clamp(div v dt, -1, 1), divides rho by g^3, and takes the thermal
//! variable from its half-kicked value and rate (like the velocity in
//! `integrate::kick_drift::predicted_velocity`), u at or above the cooling floor.
//!
//! The tree's gas kernel radii are upper bounds (`kernel_radius_bound`) that hold until each
//! particle's step ends, and a prediction never takes h above its particle's bound, so a
//! gather-scatter search over the tree finds every pair with r < max(h_i, h_j) whatever ticks
//! the neighbours were last predicted to; the pair loops then test the predicted h exactly.

use crate::integrate::timeline::Timeline;
use crate::particles::Particles;
use crate::physics::eos::Eos;
use crate::tree::Tree;
use rayon::prelude::*;

/// Largest growth exponent x = ln(h_bound / h) * 3 a bound allows over one step.
const MAX_GROWTH_EXPONENT: f64 = 1.0;

/// Predicts gas particles to a tick on demand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasPredictor {
    /// The equation of state and thermal variable.
    pub eos: Eos,
    /// The cooling floor on predicted u [internal velocity^2] (0: none).
    pub u_floor: f64,
}

/// What one prediction reads and writes of gas particle i (its entries of the gas arrays).
struct Slot<'a> {
    rho: &'a mut f64,
    h: &'a mut f64,
    u: &'a mut f64,
    a: &'a mut f64,
    ti: &'a mut f64,
}

impl GasPredictor {
    /// Predictor for `eos` with the cooling floor `u_floor` (0 without cooling).
    pub fn new(eos: Eos, u_floor: f64) -> Self {
        Self { eos, u_floor }
    }

    /// Bring the gas particles `list` (indices below n_gas; any order, repeats allowed) to
    /// tick `ti`, their kernel radii capped by `tree`'s bounds.
    pub fn predict_list(
        &self,
        p: &mut Particles,
        tree: &Tree,
        list: impl IntoIterator<Item = usize>,
        ti: u64,
        tl: &Timeline,
    ) {
        if !p.gas.has_sph() {
            return;
        }
        let n_gas = p.n_gas;
        let (all, g) = (&p.all, &mut p.gas);
        let bounds = TreeBounds::new(tree, n_gas, &g.shape_long);
        for i in list {
            let slot = Slot {
                rho: &mut g.density[i],
                h: &mut g.h[i],
                u: &mut g.u[i],
                a: &mut g.entropy[i],
                ti: &mut g.ti_predicted[i],
            };
            let (thermal, rate, div) = (g.thermal[i], g.thermal_rate[i], g.div_v[i]);
            self.predict(slot, (thermal, rate, div), || bounds.of(i), (all.ti_begin[i], all.time_bin[i]), ti, tl);
        }
    }

    /// Bring every gas particle to tick `ti` (in parallel).
    pub fn predict_all(&self, p: &mut Particles, tree: &Tree, ti: u64, tl: &Timeline) {
        if !p.gas.has_sph() {
            return;
        }
        let n_gas = p.n_gas;
        let (all, g) = (&p.all, &mut p.gas);
        let bounds = TreeBounds::new(tree, n_gas, &g.shape_long);
        let (thermal, rate, div) = (&g.thermal, &g.thermal_rate, &g.div_v);
        g.density
            .par_iter_mut()
            .zip(g.h.par_iter_mut())
            .zip(g.u.par_iter_mut())
            .zip(g.entropy.par_iter_mut())
            .zip(g.ti_predicted.par_iter_mut())
            .enumerate()
            .with_min_len(crate::math::PAR_MIN_LEN)
            .for_each(|(i, ((((rho, h), u), a), t))| {
                let slot = Slot { rho, h, u, a, ti: t };
                let step = (all.ti_begin[i], all.time_bin[i]);
                self.predict(slot, (thermal[i], rate[i], div[i]), || bounds.of(i), step, ti, tl);
            });
    }

    /// One particle: (thermal, rate, div v) its integrated state, `h_cap` its bound, `step`
    /// (ti_begin, bin) of its current step.
    #[inline]
    fn predict(
        &self,
        s: Slot,
        state: (f64, f64, f64),
        h_cap: impl Fn() -> f64,
        step: (u64, u8),
        ti: u64,
        tl: &Timeline,
    ) {
        let from = *s.ti;
        if from == ti as f64 {
            return;
        }
        let (thermal, rate, div) = state;
        let dt = (ti as f64 - from) * tl.tick;
        let x = (div * dt).clamp(-1.0, 1.0);
        // growth stops at the bound (which a search relies on); shrinking is never capped
        let mut grow = (x / 3.0).exp();
        if grow > 1.0 {
            grow = grow.min((h_cap() / *s.h).max(1.0));
        }
        *s.rho /= grow * grow * grow;
        *s.h *= grow;
        *s.ti = ti as f64;
        if self.eos.kind == crate::config::EosKind::Isothermal {
            return;
        }
        (*s.u, *s.a) = predicted_u_and_a(&self.eos, (thermal, rate), step, *s.rho, ti, tl);
        if *s.u < self.u_floor {
            *s.u = self.u_floor;
            *s.a = self.eos.entropy_from_u(self.u_floor, *s.rho);
        }
    }
}

/// (u, A) at tick `ti` and density `rho` of a gas particle whose thermal variable was
/// `thermal` after its step's opening half-kick, with rate `rate`, over the step (ti_begin,
/// bin) `step`: like the velocity in `predicted_velocity`, never below half the kicked value.
#[inline]
pub fn predicted_u_and_a(
    eos: &Eos,
    (thermal, rate): (f64, f64),
    step: (u64, u8),
    rho: f64,
    ti: u64,
    tl: &Timeline,
) -> (f64, f64) {
    let half = 0.5 * Timeline::ticks_of_bin(step.1) as f64;
    let elapsed = (ti as f64 - step.0 as f64) - half;
    let x = (thermal + rate * elapsed * tl.tick).max(0.5 * thermal);
    if eos.integrates_entropy {
        (eos.u_from_entropy(x, rho), x)
    } else {
        (x, eos.entropy_from_u(x, rho))
    }
}

/// Gas particle i's kernel-radius bound: the largest h a prediction may give it before its
/// current step ends, h exp(x / 3) with x = min(max(div v, 0) (t_end - t_predicted), 1).
/// Within a step the predicted h stays at or below it (`GasPredictor` caps h there). With
/// ASPH shapes the bound is on the ball that holds the kernel ellipsoid, h long (the shape
/// stays fixed within a step).
pub fn kernel_radius_bound(p: &Particles, i: usize, tl: &Timeline) -> f64 {
    let g = &p.gas;
    if !g.has_sph() {
        return g.h.get(i).copied().unwrap_or(0.0);
    }
    let end = p.all.ti_begin[i] + Timeline::ticks_of_bin(p.all.time_bin[i]);
    let span = (end as f64 - g.ti_predicted[i]).max(0.0) * tl.tick;
    let x = (g.div_v[i].max(0.0) * span).min(MAX_GROWTH_EXPONENT);
    g.kernel_reach(i, g.h[i] * (x / 3.0).exp())
}

/// Every gas particle's `kernel_radius_bound` (for a tree build).
pub fn kernel_radius_bounds(p: &Particles, tl: &Timeline) -> Vec<f64> {
    if !p.gas.has_sph() {
        return p.gas.h.clone();
    }
    (0..p.n_gas).into_par_iter().with_min_len(crate::math::PAR_MIN_LEN).map(|i| kernel_radius_bound(p, i, tl)).collect()
}

/// The tree's bound on each gas particle's kernel radius h (infinite where the tree has
/// none): its ball radius, over the shape's longest principal length with ASPH.
struct TreeBounds<'a> {
    tree: Option<&'a Tree>,
    long: &'a [f64],
}

impl<'a> TreeBounds<'a> {
    fn new(tree: &'a Tree, n_gas: usize, long: &'a [f64]) -> Self {
        let usable = tree.h_gas.len() == tree.len() && tree.slot.len() >= n_gas;
        Self { tree: usable.then_some(tree), long }
    }

    #[inline]
    fn of(&self, i: usize) -> f64 {
        let ball = self.tree.map_or(f64::INFINITY, |t| t.h_gas[t.slot[i] as usize]);
        self.long.get(i).map_or(ball, |&l| ball / l)
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;
    use crate::ic::cooling_halo::{self, CoolingHaloParams};
    use crate::particles::Particles;
    use crate::simulation::Simulation;
    use std::path::Path;

    /// `steps` steps of a small cooling halo (self-gravity, cooling, the limiter, many time
    /// bins); with `eager`, every gas particle is predicted at every step (the slow twin of
    /// predicting on demand). Returns the particles, synchronised at the end, and the largest
    /// number of gas particles left behind the current tick after any step.
    fn run(eager: bool, steps: usize) -> (Particles, usize) {
        let overrides = ["output.times = [1.0]".to_string(), "output.dir = \"/nonexistent\"".to_string()];
        let toml = include_str!("../../configs/cooling_halo.toml");
        let cfg = Config::from_toml_str(toml, Path::new("configs/cooling_halo.toml"), &overrides).unwrap();
        let (particles, _) = cooling_halo::make(&CoolingHaloParams { n: 3000, seed: 3, ..Default::default() }).unwrap();
        let mut sim = Simulation::from_particles(cfg, particles, crate::math::Vec3::zeros()).unwrap();
        sim.start_quietly().unwrap();
        let mut behind = 0;
        for _ in 0..steps {
            sim.step().unwrap();
            let ti = sim.clock.ti_current as f64;
            behind = behind.max(sim.state.particles.gas.ti_predicted.iter().filter(|&&t| t != ti).count());
            if eager {
                sim.pipeline.synchronise(&mut sim.state, &sim.timeline, sim.clock.ti_current);
            }
        }
        sim.pipeline.synchronise(&mut sim.state, &sim.timeline, sim.clock.ti_current);
        (sim.state.particles, behind)
    }

    /// Predicting the gas only where it is read gives the trajectory of predicting all of it
    /// at every step, to round-off (the two multiply the density's growth factors over
    /// different intervals), while most of the gas is left behind on most steps.
    #[test]
    fn on_demand_predictions_follow_the_eager_twin() {
        let steps = 60;
        let ((lazy, behind), (eager, _)) = (run(false, steps), run(true, steps));
        let n_gas = lazy.n_gas;
        assert!(behind > n_gas / 2, "on-demand prediction left only {behind} of {n_gas} gas particles behind");
        let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(1e-300);
        let (mut worst_x, mut worst_gas) = (0.0f64, 0.0f64);
        for i in 0..lazy.len() {
            let scale = lazy.all.pos[i].norm().max(1e-3);
            worst_x = worst_x.max((lazy.all.pos[i] - eager.all.pos[i]).norm() / scale);
        }
        let (a, b) = (&lazy.gas, &eager.gas);
        for i in 0..n_gas {
            for (x, y) in
                [(a.density[i], b.density[i]), (a.h[i], b.h[i]), (a.u[i], b.u[i]), (a.entropy[i], b.entropy[i])]
            {
                worst_gas = worst_gas.max(rel(x, y));
            }
        }
        println!("on demand against eager after {steps} steps: positions {worst_x:.2e}, gas {worst_gas:.2e}; {behind} of {n_gas} behind");
        assert!(worst_x < 1e-9 && worst_gas < 1e-8, "positions {worst_x:.2e}, gas {worst_gas:.2e}");
    }
}
