//! The modular step pipeline: every piece of physics is a `Stage`, chosen at run time from the
//! configuration and run in a fixed order on the active particles.
//!
//! Adding physics means one new file with `impl Stage`, a config section and one line in
//! `crate::stages::from_config`; its timestep limit, output fields, private per-particle state and
//! checkpoint data come through the trait, so nothing else changes.

pub mod context;
pub mod timers;

pub use context::{ActiveSet, BinLists, DtVotes, State, StepCtx};
pub use timers::Timers;

use crate::error::Result;
use crate::integrate::timeline::Timeline;
use crate::io::fields::FieldData;

/// What a stage's travelling array is indexed like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Per {
    /// One value per particle.
    Particle,
    /// One value per gas particle.
    Gas,
}

/// A stage's travelling array: (stage name, array name, what it is indexed like).
pub type TravellingName = (&'static str, &'static str, Per);

/// Named per-particle arrays a stage saves in a checkpoint.
pub type StageArrays = Vec<(String, Vec<f64>)>;

/// Move each of `arrays` into the slot of its name (`Stage::restore`); names without a slot
/// are ignored, slots without an array keep their value.
pub fn restore_named(arrays: StageArrays, slots: &mut [(&str, &mut Vec<f64>)]) {
    for (name, v) in arrays {
        if let Some((_, slot)) = slots.iter_mut().find(|(n, _)| *n == name) {
            **slot = v;
        }
    }
}

/// One piece of physics in the step.
pub trait Stage: Send {
    /// Short name used in the log and timers.
    fn name(&self) -> &'static str;
    /// A line for the end-of-run log on what the stage did (counts a user checks its settings
    /// by), if it has one.
    fn report(&self) -> Option<String> {
        None
    }
    /// Compute this stage's contribution for the active particles (`ctx.active`).
    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()>;
    /// Lower `votes` for active particles where this stage limits the timestep.
    fn vote_dt(&self, _ctx: &StepCtx, _state: &State, _votes: &mut DtVotes) {}
    /// Reorder private per-particle state: new index k holds old `perm[k]`.
    fn permute(&mut self, _perm: &[usize]) {}
    /// The stage's per-particle f64 arrays, by the names `save` gives them, with what they
    /// are indexed like (every particle, or the gas): they travel with their particles when
    /// MPI ranks exchange particles (`parallel::particles`), and the per-particle ones are all
    /// a checkpoint read on another number of ranks keeps of the stage
    /// (`io::restart::read_for_ranks`).
    fn travelling_arrays(&mut self) -> Vec<(&'static str, Per, &mut Vec<f64>)> {
        vec![]
    }
    /// Extra snapshot fields this stage computed.
    fn output_fields(&self, _state: &State) -> Vec<FieldData<'static>> {
        vec![]
    }
    /// This stage's contribution to the potential energy [internal energy].
    fn potential_energy(&self, _state: &State) -> f64 {
        0.0
    }
    /// Energy this stage has removed from the gas since the start (radiative cooling)
    /// [internal energy].
    fn radiated_energy(&self, _state: &State) -> f64 {
        0.0
    }
    /// Energy this stage has booked outside the kinetic, potential, thermal and radiated
    /// energies since the start [internal energy]: the P dV work of the Jeans floor's excess
    /// pressure, which moves the gas but is not taken from its u or A.
    fn booked_energy(&self, _state: &State) -> f64 {
        0.0
    }
    /// Private state (and any shared state it owns, such as the tree) to keep in a checkpoint.
    fn save(&self, _state: &State) -> StageArrays {
        vec![]
    }
    /// Restore what `save` wrote.
    fn restore(&mut self, _arrays: StageArrays, _state: &mut State) -> Result<()> {
        Ok(())
    }
    /// Predict the quantities this stage evolves to tick `ti` for every particle, after every
    /// particle drifted there by `dt` [internal time] (quantities that only some readers need
    /// are better predicted on demand, as the gas's are: `physics::gas_prediction`).
    fn drift(&mut self, _state: &mut State, _tl: &Timeline, _ti: u64, _dt: f64) {}
    /// Bring every particle's quantities that this stage predicts on demand to tick `ti`
    /// (before snapshots and diagnostics read them all).
    fn synchronise(&mut self, _state: &mut State, _tl: &Timeline, _ti: u64) {}
    /// Half-kick the quantities this stage integrates for the `active` particles by half
    /// their bin's step; `opening` is true for the kick that starts a step.
    fn half_kick(&mut self, _state: &mut State, _active: &ActiveSet, _tl: &Timeline, _ti: u64, _opening: bool) {}
    /// Adjust the time bins just assigned to the active particles, before the opening kick
    /// (the timestep limiter; it may also shorten inactive particles' steps).
    fn limit_bins(&mut self, _ctx: &StepCtx, _state: &mut State) -> Result<()> {
        Ok(())
    }
    /// A reason to stop the run at the end of this step (a guard's abort), if the stage has one.
    fn stop_request(&self) -> Option<String> {
        None
    }
    /// Names of the columns this stage adds to diagnostics.csv.
    fn diagnostics_columns(&self) -> Vec<&'static str> {
        vec![]
    }
    /// The values of those columns for the row being written (all particles at the current
    /// tick), and the lines for the log the stage has now.
    fn diagnostics(&mut self, _state: &State) -> (Vec<f64>, Vec<String>) {
        (vec![], vec![])
    }
}

/// The ordered list of stages of one run, with their timers.
pub struct Pipeline {
    stages: Vec<Box<dyn Stage>>,
}

impl Pipeline {
    /// The pipeline of `stages`, run in the given order (`stages::from_config` builds the
    /// list a configuration asks for).
    pub fn new(stages: Vec<Box<dyn Stage>>) -> Self {
        Self { stages }
    }

    /// Names of the stages in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.stages.iter().map(|s| s.name()).collect()
    }

    /// Run every stage on the active particles, timing each.
    pub fn run(&mut self, ctx: &StepCtx, state: &mut State, timers: &mut Timers) -> Result<()> {
        for s in &mut self.stages {
            let t0 = std::time::Instant::now();
            s.run(ctx, state)?;
            timers.add(s.name(), t0.elapsed());
        }
        Ok(())
    }

    /// The stages' end-of-run lines, each prefixed by its stage's name.
    /// The first stage's request to stop, as (stage name, reason).
    pub fn stop_request(&self) -> Option<(&'static str, String)> {
        self.stages.iter().find_map(|s| s.stop_request().map(|r| (s.name(), r)))
    }

    /// Every stage's diagnostics columns, in stage order.
    pub fn diagnostics_columns(&self) -> Vec<&'static str> {
        self.stages.iter().flat_map(|s| s.diagnostics_columns()).collect()
    }

    /// Every stage's diagnostics values for one row, and the log lines they ask for.
    pub fn diagnostics(&mut self, state: &State) -> (Vec<f64>, Vec<String>) {
        let (mut values, mut lines) = (Vec::new(), Vec::new());
        for s in &mut self.stages {
            let (v, more) = s.diagnostics(state);
            values.extend(v);
            lines.extend(more);
        }
        (values, lines)
    }

    pub fn reports(&self) -> Vec<String> {
        self.stages.iter().filter_map(|s| s.report().map(|r| format!("{}: {r}", s.name()))).collect()
    }

    /// Collect every stage's timestep votes.
    pub fn vote_dt(&self, ctx: &StepCtx, state: &State, votes: &mut DtVotes) {
        for s in &self.stages {
            s.vote_dt(ctx, state, votes);
        }
    }

    /// Every stage's prediction to tick `ti` after a drift by `dt`.
    pub fn drift(&mut self, state: &mut State, tl: &Timeline, ti: u64, dt: f64) {
        for s in &mut self.stages {
            s.drift(state, tl, ti, dt);
        }
    }

    /// Every stage's on-demand predictions brought to tick `ti` for every particle.
    pub fn synchronise(&mut self, state: &mut State, tl: &Timeline, ti: u64) {
        for s in &mut self.stages {
            s.synchronise(state, tl, ti);
        }
    }

    /// Every stage's half-kick of its integrated quantities, timed under the stage's name (so
    /// that the cooling stage's timer holds its integration, which happens in the kicks).
    pub fn half_kick(
        &mut self,
        state: &mut State,
        active: &ActiveSet,
        tl: &Timeline,
        ti: u64,
        opening: bool,
        timers: &mut Timers,
    ) {
        for s in &mut self.stages {
            let t0 = std::time::Instant::now();
            s.half_kick(state, active, tl, ti, opening);
            timers.add(s.name(), t0.elapsed());
        }
    }

    /// Every stage's adjustment of the new time bins.
    pub fn limit_bins(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        state.woken.clear();
        for s in &mut self.stages {
            s.limit_bins(ctx, state)?;
        }
        Ok(())
    }

    /// Permute every stage's private state.
    pub fn permute(&mut self, perm: &[usize]) {
        for s in &mut self.stages {
            s.permute(perm);
        }
    }

    /// Every stage's arrays that travel with their particles, in stage order: those with a
    /// value per particle, and those with a value per gas particle.
    pub fn travelling_arrays(&mut self) -> (Vec<&mut Vec<f64>>, Vec<&mut Vec<f64>>) {
        let (mut all, mut gas) = (Vec::new(), Vec::new());
        for (_, per, a) in self.stages.iter_mut().flat_map(|s| s.travelling_arrays()) {
            match per {
                Per::Particle => all.push(a),
                Per::Gas => gas.push(a),
            }
        }
        (all, gas)
    }

    /// Every stage's travelling arrays as (stage name, array name, what it is indexed like),
    /// in stage order.
    pub fn travelling_names(&mut self) -> Vec<TravellingName> {
        let mut out = Vec::new();
        for s in &mut self.stages {
            let stage = s.name();
            out.extend(s.travelling_arrays().into_iter().map(|(n, per, _)| (stage, n, per)));
        }
        out
    }

    /// Put checkpointed per-particle arrays (`data`: by stage name, then array name) into
    /// the stages' travelling arrays of the same names; the stages' other state stays as new.
    pub fn restore_travelling(&mut self, data: Vec<(String, StageArrays)>) {
        for s in &mut self.stages {
            let name = s.name();
            let Some((_, arrays)) = data.iter().find(|(n, _)| n == name) else { continue };
            for (slot_name, _, slot) in s.travelling_arrays() {
                if let Some((_, v)) = arrays.iter().find(|(n, _)| n == slot_name) {
                    slot.clone_from(v);
                }
            }
        }
    }

    /// Extra snapshot fields from every stage.
    pub fn output_fields(&self, state: &State) -> Vec<FieldData<'static>> {
        self.stages.iter().flat_map(|s| s.output_fields(state)).collect()
    }

    /// Total potential energy over the stages.
    pub fn potential_energy(&self, state: &State) -> f64 {
        self.stages.iter().map(|s| s.potential_energy(state)).sum()
    }

    /// Total booked energy over the stages (`Stage::booked_energy`).
    pub fn booked_energy(&self, state: &State) -> f64 {
        self.stages.iter().map(|s| s.booked_energy(state)).sum()
    }

    /// Total radiated energy over the stages.
    pub fn radiated_energy(&self, state: &State) -> f64 {
        self.stages.iter().map(|s| s.radiated_energy(state)).sum()
    }

    /// Checkpoint data of every stage, keyed by stage name.
    pub fn save(&self, state: &State) -> Vec<(&'static str, StageArrays)> {
        self.stages.iter().map(|s| (s.name(), s.save(state))).collect()
    }

    /// Restore checkpoint data by stage name.
    pub fn restore(&mut self, mut data: Vec<(String, StageArrays)>, state: &mut State) -> Result<()> {
        for s in &mut self.stages {
            if let Some(k) = data.iter().position(|(n, _)| n == s.name()) {
                let (_, arrays) = data.swap_remove(k);
                s.restore(arrays, state)?;
            }
        }
        Ok(())
    }
}
