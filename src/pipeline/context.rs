//! What a stage sees: the step context (time, units, active set) and the mutable state.

use crate::config::{Boundary, Config};
use crate::integrate::timeline::Timeline;
use crate::math::Vec3;
use crate::particles::Particles;
use crate::tree::Tree;
use crate::units::Units;
use rayon::prelude::*;

/// The evolving physical state.
#[derive(Debug, Clone)]
pub struct State {
    /// All local particles.
    pub particles: Particles,
    /// Boundary conditions.
    pub boundary: Boundary,
    /// Sides of a periodic box [internal length] (zero when isolated).
    pub period: Vec3,
    /// The octree over all particles, built or refreshed by the tree stage (empty without one).
    pub tree: Tree,
    /// Inactive particles whose step the timestep limiter shortened at this step, with the
    /// move of their step's midpoint [ticks] (negative); filled during `limit_bins`, so later
    /// stages can shift their own half-kicked quantities the same way.
    pub woken: Vec<(usize, f64)>,
    /// Velocities of the gas particles predicted to the current tick from the accelerations of
    /// their last force computation, taken before the active particles' accelerations are
    /// zeroed for the new one (`predict_velocities`); the SPH stages and kicks of this step
    /// read them.
    pub vel_pred: Vec<Vec3>,
}

impl State {
    /// State of `particles` with no tree yet.
    pub fn new(particles: Particles, boundary: Boundary, period: Vec3) -> Self {
        Self { particles, boundary, period, tree: Tree::default(), woken: vec![], vel_pred: vec![] }
    }

    /// Fill `vel_pred` for tick `ti`: v_half + a (t - t_mid) with each gas particle's last
    /// acceleration. Call it before zeroing the accelerations of the active particles.
    pub fn predict_velocities(&mut self, ti: u64, tl: &crate::integrate::timeline::Timeline) {
        use rayon::prelude::*;
        let p = &self.particles;
        self.vel_pred.resize(p.n_gas, Vec3::zeros());
        self.vel_pred
            .par_iter_mut()
            .enumerate()
            .with_min_len(crate::math::PAR_MIN_LEN)
            .for_each(|(i, v)| *v = crate::integrate::kick_drift::predicted_velocity(p, i, ti, tl));
    }

    /// Re-sort the particles (new index k holds old particle `perm[k]`), keeping the tree's
    /// references valid.
    pub fn permute(&mut self, perm: &[usize]) {
        self.particles.permute(perm);
        self.tree.remap(perm);
        // a per-step value, predicted again before the next force computation
        self.vel_pred.clear();
    }

    /// Nearest-image separation `a - b` under the boundary conditions.
    pub fn separation(&self, a: &Vec3, b: &Vec3) -> Vec3 {
        crate::tree::neighbours::separation(*a, *b, self.periodic())
    }

    /// The box sides when periodic, for the neighbour search.
    pub fn periodic(&self) -> Option<Vec3> {
        (self.boundary == Boundary::Periodic).then_some(self.period)
    }
}

/// The particles that get new forces this step.
#[derive(Debug, Clone, Default)]
pub struct ActiveSet {
    /// Indices of active particles, increasing.
    pub list: Vec<usize>,
    /// `mask[i]` is true when particle i is active.
    pub mask: Vec<bool>,
}

impl ActiveSet {
    /// Every one of `n` particles active.
    pub fn all(n: usize) -> Self {
        Self { list: (0..n).collect(), mask: vec![true; n] }
    }

    /// Number of active particles.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// True when nothing is active.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }
}

/// Read-only context of one force computation.
pub struct StepCtx<'a> {
    /// Current time [internal time].
    pub time: f64,
    /// Current integer time.
    pub ti_current: u64,
    /// Internal units.
    pub units: &'a Units,
    /// The run configuration.
    pub config: &'a Config,
    /// Which particles are active.
    pub active: &'a ActiveSet,
    /// The integer timeline (bin lengths).
    pub timeline: &'a Timeline,
}

/// Timestep votes: each active particle's smallest requested step and who asked for it,
/// indexed by position in the active list (so that a step with few active particles costs
/// little, however many particles there are).
#[derive(Debug, Clone, Default)]
pub struct DtVotes {
    /// Smallest requested timestep of the k-th active particle [internal time].
    pub dt: Vec<f64>,
    /// Index into `names` of the criterion that set `dt` (one byte per active particle).
    pub reason: Vec<u8>,
    /// Names of the criteria that voted; entry 0 is "dt_max".
    pub names: Vec<&'static str>,
}

impl DtVotes {
    /// Votes for `n_active` particles, all starting at `dt_max` with reason "dt_max".
    pub fn reset(&mut self, n_active: usize, dt_max: f64) {
        self.dt.clear();
        self.dt.resize(n_active, dt_max);
        self.reason.clear();
        self.reason.resize(n_active, 0);
        self.names.clear();
        self.names.push("dt_max");
    }

    /// Name of the criterion that set the k-th active particle's vote.
    pub fn reason_of(&self, k: usize) -> &'static str {
        self.names[self.reason[k] as usize]
    }

    /// Lower the vote of every active particle i (the entries of `active`, the list the votes
    /// were reset for) to `f(i)` where that is smaller.
    pub fn vote_each(&mut self, active: &[usize], reason: &'static str, f: impl Fn(usize) -> f64 + Sync) {
        let code = match self.names.iter().position(|&n| n == reason) {
            Some(k) => k as u8,
            None => {
                self.names.push(reason);
                (self.names.len() - 1) as u8
            }
        };
        self.dt
            .par_iter_mut()
            .zip(self.reason.par_iter_mut())
            .zip(active.par_iter())
            .with_min_len(crate::math::PAR_MIN_LEN)
            .for_each(|((dt, r), &i)| {
                let v = f(i);
                if v < *dt {
                    *dt = v;
                    *r = code;
                }
            });
    }
}
