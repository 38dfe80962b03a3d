//! The simulation: configuration, particles, pipeline and timeline, and the step loop.
//!
//! One step (KDK leapfrog with individual power-of-two timesteps):
//! snapshots due before the next sync point are written from predicted values → drift every
//! particle's position to the sync point → forces for the active particles (the stages in
//! order; the gas's SPH quantities are predicted on demand where the stages read them,
//! `physics::gas_prediction`) → second half-kick of the active particles → new bins from the
//! votes → first half-kick → diagnostics row, log line, snapshots due now (every on-demand
//! prediction brought to the tick first), re-sort, checkpoint when due.

use crate::config::{Boundary, Config};
use crate::diagnostics::{self, DiagnosticsFile, Logger};
use crate::error::{Result, SimError};
use crate::integrate::clock::Clock;
use crate::integrate::kick_drift::{drift_all, half_kick, predicted_velocity};
use crate::integrate::timeline::Timeline;
use crate::integrate::timestep::{assign_bins, BinReport};
use crate::io::frame::OutputFrame;
use crate::io::ics::read_particles;
use crate::io::restart;
use crate::io::snapshot::{core_fields, counts, write_snapshot, SnapshotMeta};
use crate::math::Vec3;
use crate::parallel::particles::Luggage;
use crate::parallel::Comm;
use crate::particles::reorder::hilbert_permutation;
use crate::pipeline::{ActiveSet, BinLists, DtVotes, Per, Pipeline, State, StepCtx, Timers};
use crate::units::Units;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Reached time.t_end.
    Finished,
    /// Stopped by a signal or `run.stop_after_steps`, after writing a checkpoint.
    Checkpointed,
}

/// A run in progress.
pub struct Simulation {
    pub config: Config,
    pub units: Units,
    pub state: State,
    pub pipeline: Pipeline,
    pub timeline: Timeline,
    pub clock: Clock,
    pub frame: OutputFrame,
    /// Snapshot ticks, increasing.
    output_ticks: Vec<u64>,
    active: ActiveSet,
    /// The particles of each time bin (the active set of a tick in O(active)).
    bins: BinLists,
    votes: DtVotes,
    pub timers: Timers,
    diag: Option<DiagnosticsFile>,
    log: Option<Logger>,
    last_bins: BinReport,
    stop_flag: Arc<AtomicBool>,
    last_checkpoint: Instant,
    bin_pin: Option<BinPin>,
    /// Notes on the initial conditions (defaulted fields, unit conversion) for the log, which
    /// opens when the run starts.
    ic_notes: Vec<String>,
    /// The ranks of the run (`parallel::world`); rank 0 writes the log, the diagnostics and
    /// its file of each snapshot, every rank its own snapshot file.
    comm: &'static Comm,
    /// On several ranks, the decomposition the particles were last moved by.
    decomposition: Option<crate::parallel::domain::Decomposition>,
    /// Force computations (active particles, every rank's) since the last look for particles
    /// that left their segments.
    work_since_migration: usize,
    /// Looks for particles that left their segments, those that moved them, and the particles
    /// moved (every rank's), for the log.
    migrations: [u64; 3],
}

/// A benchmark's control of the time bins (`galforge bench steps`): every particle that gets
/// new forces is put in bin `small` when `pinned` and in bin `large` otherwise, whatever its
/// votes, so that a chosen set of particles is active at every step. The dynamics of such a
/// run are not meaningful; it exists to time steps with a known number of active particles.
#[derive(Debug, Clone)]
pub struct BinPin {
    /// Particles kept in the small bin, by index.
    pub pinned: Vec<bool>,
    /// Bin of the pinned particles.
    pub small: u8,
    /// Bin of every other particle.
    pub large: u8,
}

/// Path of snapshot number `k` in `dir`.
pub fn snapshot_path(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("snapshot_{k:04}.hdf5"))
}

impl Simulation {
    /// Set up a fresh run: read the initial conditions, build the pipeline and timeline.
    pub fn new(config: Config) -> Result<Self> {
        let comm = crate::parallel::world();
        let mut loaded = if comm.size() == 1 {
            read_particles(&config.ics.file)?
        } else {
            read_part_on_ranks(comm, &config.ics.file)?
        };
        let units_note = loaded.convert_units(&config.units.units());
        let mut sim = Self::from_part(config, loaded.particles, loaded.header.box_size)?;
        sim.ic_notes = loaded.notes.into_iter().chain(units_note).collect();
        Ok(sim)
    }

    /// Set up a fresh run of `particles` held in memory, the same on every rank (`ic_box`: the
    /// box sides the initial conditions declare, used when the config gives none).
    pub fn from_particles(config: Config, particles: crate::particles::Particles, ic_box: Vec3) -> Result<Self> {
        let comm = crate::parallel::world();
        let mine = match comm.size() {
            1 => particles,
            n => particles.slice_types(&crate::io::ics::share_of(counts(&particles), comm.rank(), n)),
        };
        Self::from_part(config, mine, ic_box)
    }

    /// A fresh run of `particles`, this rank's part of the initial conditions (all of them on
    /// one rank).
    fn from_part(config: Config, mut particles: crate::particles::Particles, ic_box: Vec3) -> Result<Self> {
        let comm = crate::parallel::world();
        if comm.size() > 1 {
            check_distributable(&config, comm.size())?;
        }
        let (boundary, period) = resolve_box(&config, ic_box)?;
        if boundary == Boundary::Periodic {
            for x in &mut particles.all.pos {
                for k in 0..3 {
                    x[k] = crate::math::wrap_periodic(x[k], period[k]);
                }
            }
        }
        let frame = match boundary {
            Boundary::Periodic => OutputFrame { box_size: period, shift: Vec3::zeros() },
            Boundary::Vacuum => {
                // the corners of every rank's particles (on one rank the extent of its own)
                let corners = crate::parallel::domain::global_bounds(comm, &particles.all.pos);
                OutputFrame::isolated(&corners.map_or_else(Vec::new, |(lo, hi)| vec![lo, hi]), config.run.box_size)
            }
        };
        let mut decomposition = None;
        if comm.size() > 1 {
            let (mine, dec) = crate::parallel::particles::distribute(comm, &particles)?;
            (particles, decomposition) = (mine, Some(dec));
        }
        let state = State::new(particles, boundary, period);
        let mut sim = Self::assemble(config, state, frame)?;
        sim.decomposition = decomposition;
        Ok(sim)
    }

    fn assemble(config: Config, state: State, frame: OutputFrame) -> Result<Self> {
        if state.particles.is_empty() {
            return Err(SimError::input(&config.ics.file, "the initial conditions hold no particles"));
        }
        let units = config.units.units();
        let t = &config.time;
        let timeline = Timeline::new(t.t_begin, t.t_end, t.dt_max)?;
        let output_ticks = output_schedule(&config, &timeline);
        let pipeline = crate::stages::from_config(&config)?;
        let n = state.particles.len();
        Ok(Self {
            units,
            pipeline,
            timeline,
            clock: Clock::default(),
            frame,
            output_ticks,
            active: ActiveSet::all(n),
            bins: BinLists::new(&state.particles.all.time_bin),
            votes: DtVotes::default(),
            timers: Timers::default(),
            diag: None,
            log: None,
            last_bins: BinReport::default(),
            stop_flag: Arc::new(AtomicBool::new(false)),
            last_checkpoint: Instant::now(),
            bin_pin: None,
            ic_notes: Vec::new(),
            comm: crate::parallel::world(),
            decomposition: None,
            work_since_migration: 0,
            migrations: [0; 3],
            config,
            state,
        })
    }

    /// Resume from a checkpoint written by `checkpoint` (any file of a set written on several
    /// ranks), on any number of ranks. On the number that wrote it the run continues bit for
    /// bit; on another the particles are decomposed anew (weighted by their force
    /// computations per unit time, as `maybe_rebalance` does) with the stages' per-particle
    /// arrays, and the trees are rebuilt at the first step.
    pub fn from_checkpoint(config: Config, path: &Path) -> Result<Self> {
        let comm = crate::parallel::world();
        if comm.size() > 1 {
            check_distributable(&config, comm.size())?;
        }
        let per_particle = crate::stages::from_config(&config)?.travelling_names();
        // each rank reads its own files: a bad one ends every rank with its error
        let ck = agreed(
            comm,
            restart::read_for_ranks(path, comm.rank(), comm.size(), &per_particle)
                .and_then(|ck| ck.check_compatible(&config, path).map(|_| ck)),
        )?;
        let (mut particles, mut decomposition) = (ck.particles, ck.decomposition);
        let mut stages = ck.stages;
        if !ck.as_written && comm.size() > 1 {
            let weights = work_weights(&particles);
            stages = held_everywhere(comm, stages, &per_particle, &particles)?;
            let (mut all, mut gas): (Vec<&mut Vec<f64>>, Vec<&mut Vec<f64>>) = (Vec::new(), Vec::new());
            for (stage, arrays) in stages.iter_mut() {
                for (name, v) in arrays.iter_mut() {
                    let per_gas = per_particle.contains(&(stage.as_str(), name.as_str(), Per::Gas));
                    if per_gas { &mut gas } else { &mut all }.push(v);
                }
            }
            let luggage = Luggage { all: &mut all, gas: &mut gas };
            let (q, dec) = crate::parallel::particles::rebalance(comm, &particles, &weights, luggage)?;
            (particles, decomposition) = (q, Some(dec));
        }
        let state = State::new(particles, config.run.boundary, ck.period);
        let mut sim = Self::assemble(config, state, ck.frame)?;
        sim.clock = ck.clock;
        sim.decomposition = decomposition;
        if ck.as_written {
            sim.work_since_migration = ck.work_since_migration as usize;
        }
        if ck.as_written {
            sim.pipeline.restore(stages, &mut sim.state)?;
        } else {
            sim.pipeline.restore_travelling(stages);
        }
        if comm.rank() == 0 {
            let dir = sim.config.output.dir.clone();
            sim.diag = Some(DiagnosticsFile::resume(&dir.join("diagnostics.csv"), ck.diagnostics_len)?);
            sim.open_log(true)?;
        }
        let how = if ck.as_written {
            String::new()
        } else {
            format!(" (written by {} ranks, decomposed anew for {}, trees rebuilt)", ck.set_ranks, comm.size())
        };
        sim.log_info(&format!("restarted from {}{how} at step {} t = {}", path.display(), sim.clock.step, sim.time()));
        Ok(sim)
    }

    /// Pin the time bins for a benchmark (see `BinPin`); applies from the next bin assignment.
    pub fn pin_bins(&mut self, pin: BinPin) {
        self.bin_pin = Some(pin);
    }

    /// Particles that got new forces in the last step.
    pub fn active_count(&self) -> usize {
        self.active.len()
    }

    /// The first force computation, bins and opening kick of a fresh run, without output
    /// (what `run` does before its first step).
    pub fn start_quietly(&mut self) -> Result<()> {
        self.start()
    }

    /// A flag that, once set (e.g. by SIGINT/SIGTERM), makes the run checkpoint and stop.
    pub fn set_stop_flag(&mut self, flag: Arc<AtomicBool>) {
        self.stop_flag = flag;
    }

    /// Current time [internal time].
    pub fn time(&self) -> f64 {
        self.timeline.time(self.clock.ti_current)
    }

    fn open_log(&mut self, append: bool) -> Result<()> {
        let dir = &self.config.output.dir;
        self.log =
            Some(Logger::open(&dir.join("galforge.log"), append, self.config.output.log_every, self.timeline.ti_end)?);
        Ok(())
    }

    /// Log the peak resident memory so far, per particle.
    fn log_memory(&mut self, after: &str) {
        let peak = diagnostics::peak_rss_bytes();
        let per = peak as f64 / self.state.particles.len() as f64;
        self.log_info(&format!(
            "memory: peak {:.1} MiB ({per:.0} bytes per particle) after {after}",
            peak as f64 / 1048576.0
        ));
    }

    fn log_info(&mut self, msg: &str) {
        match &mut self.log {
            Some(l) => l.info(msg),
            None if self.comm.rank() == 0 => println!("{msg}"),
            None => {}
        }
    }

    /// Run to t_end (or until stopped), writing snapshots, diagnostics, log and checkpoints.
    pub fn run(&mut self) -> Result<Outcome> {
        let dir = self.config.output.dir.clone();
        std::fs::create_dir_all(&dir).map_err(|e| SimError::output(&dir, e))?;
        let root = self.comm.rank() == 0;
        if self.log.is_none() && root {
            self.open_log(false)?;
        }
        if !self.clock.forces_computed {
            if root {
                std::fs::write(dir.join("used_config.toml"), self.config.to_toml())
                    .map_err(|e| SimError::output(dir.join("used_config.toml"), e))?;
                self.diag =
                    Some(DiagnosticsFile::create(&dir.join("diagnostics.csv"), &self.pipeline.diagnostics_columns())?);
            }
            let n_per_type = self.global_type_counts().map(|n| n as usize);
            let msg = format!(
                "galforge run '{}': {}, stages [{}], t = {} .. {}, {} snapshots planned",
                self.config.run.name,
                crate::particles::describe_counts(&n_per_type),
                self.pipeline.names().join(", "),
                self.timeline.t_begin,
                self.timeline.t_end,
                self.output_ticks.len()
            );
            self.log_info(&msg);
            for note in std::mem::take(&mut self.ic_notes) {
                self.log_info(&format!("note: {note}"));
            }
            if self.comm.size() > 1 {
                let msg = format!(
                    "{} MPI ranks along the Peano-Hilbert curve; rank 0 holds {} particles; snapshots are multi-file \
                     sets and checkpoints sets of one file per rank",
                    self.comm.size(),
                    self.state.particles.len()
                );
                self.log_info(&msg);
            }
            self.log_memory("initial conditions read");
            self.start()?;
            self.log_memory("first force computation and snapshot");
        }
        let outcome = self.step_loop();
        let summary = self.timers.summary();
        self.log_info(&summary);
        if let Some(line) = self.rank_timers() {
            self.log_info(&line);
        }
        if self.migrations[0] > 0 {
            let [looks, moves, moved] = self.migrations;
            self.log_info(&format!(
                "migration: {looks} looks for particles outside their rank's segment, {moves} of them moved {moved} particles"
            ));
        }
        for line in self.pipeline.reports() {
            self.log_info(&line);
        }
        self.log_memory("the run");
        if let Some(l) = &mut self.log {
            l.finish();
        }
        if let Some(d) = &mut self.diag {
            d.flush_len()?;
        }
        outcome
    }

    fn step_loop(&mut self) -> Result<Outcome> {
        let mut steps_this_run = 0u64;
        while self.clock.ti_current < self.timeline.ti_end {
            self.step()?;
            steps_this_run += 1;
            let every = self.config.output.timers_every;
            if every > 0 && self.clock.step % every == 0 {
                let s = self.timers.summary();
                self.log_info(&s);
            }
            if self.clock.ti_current >= self.timeline.ti_end {
                break;
            }
            if let Some((stage, reason)) = self.agreed_stop_request() {
                return Err(self.stop_for(stage, reason));
            }
            if let Some(reason) = self.stop_reason(steps_this_run) {
                let path = self.checkpoint()?;
                self.log_info(&format!(
                    "{reason}: checkpoint {} written at step {}; continue with --restart",
                    path.display(),
                    self.clock.step
                ));
                return Ok(Outcome::Checkpointed);
            }
            self.periodic_checkpoint()?;
        }
        self.log_info(&format!("finished at t = {} after {} steps", self.time(), self.clock.step));
        Ok(Outcome::Finished)
    }

    /// The first stage's request to stop on the first rank that has one, on every rank (a
    /// guard sees only its rank's particles, and the stop writes collectively).
    fn agreed_stop_request(&self) -> Option<(&'static str, String)> {
        let mine = self.pipeline.stop_request().map(|(stage, reason)| format!("{stage}\t{reason}"));
        let (_, text) = self.comm.first_message(mine.as_deref())?;
        let (stage, reason) = text.split_once('\t')?;
        let stage = self.pipeline.names().into_iter().find(|n| *n == stage)?;
        Some((stage, reason.to_string()))
    }

    fn stop_reason(&self, steps_this_run: u64) -> Option<&'static str> {
        // a signal may reach the ranks at different steps: they stop together at the first
        // step after any of them got it
        if self.comm.any(self.stop_flag.load(Ordering::Relaxed)) {
            return Some("stopped by signal");
        }
        let n = self.config.run.stop_after_steps;
        if n > 0 && steps_this_run >= n {
            return Some("run.stop_after_steps reached");
        }
        None
    }

    fn periodic_checkpoint(&mut self) -> Result<()> {
        let minutes = self.config.output.checkpoint_minutes;
        // rank 0's clock decides, so that every rank writes its file at the same step
        let due = self.comm.rank() == 0 && self.last_checkpoint.elapsed().as_secs_f64() >= 60.0 * minutes;
        if minutes > 0.0 && self.comm.any(due) {
            let p = self.checkpoint()?;
            self.log_info(&format!("checkpoint {} written at step {}", p.display(), self.clock.step));
        }
        Ok(())
    }

    /// First force computation at t_begin, bins and first half-kick for everyone.
    fn start(&mut self) -> Result<()> {
        if self.config.run.reorder_every > 0 {
            // the first, all-active force computation in Peano-Hilbert order too: in the order
            // of a sampled IC file its neighbour and tree loops miss the cache at every pair
            self.reorder();
        }
        self.active = ActiveSet::all(self.state.particles.len());
        self.bins = BinLists::default(); // everyone is filed under a new bin below
        self.compute_forces()?;
        self.clock.forces_computed = true;
        self.new_bins_and_kick()?;
        self.after_step(0.0)
    }

    /// One step to the next sync point.
    pub fn step(&mut self) -> Result<()> {
        let ti_now = self.clock.ti_current;
        let b_min = self.smallest_bin();
        let ti_next = Timeline::next_sync(ti_now, b_min).min(self.timeline.ti_end);
        self.outputs_before(ti_next)?;
        let t0 = Instant::now();
        let from = self.clock.ti_current;
        self.drift_to(ti_next, self.timeline.span(ti_next - from));
        self.select_active(ti_next);
        self.timers.add("drift", t0.elapsed());
        self.compute_forces()?;
        let t0 = Instant::now();
        half_kick(&mut self.state.particles, &self.active, &self.timeline);
        self.timers.add("kick", t0.elapsed());
        let (active, tl) = (&self.active, &self.timeline);
        self.pipeline.half_kick(&mut self.state, active, tl, ti_next, false, &mut self.timers);
        self.new_bins_and_kick()?;
        self.clock.step += 1;
        self.after_step(self.timeline.span(ti_next - ti_now))
    }

    /// The smallest time bin holding a particle, over every rank (0 when none does).
    fn smallest_bin(&mut self) -> u8 {
        let mine = self.bins.smallest_bin(&self.state.particles.all.time_bin);
        if self.comm.size() == 1 {
            return mine.unwrap_or(0);
        }
        let mut b = [mine.map_or(f64::INFINITY, f64::from)];
        self.comm.min_f64(&mut b);
        if b[0].is_finite() {
            b[0] as u8
        } else {
            0
        }
    }

    /// Drift every particle by `dt` to tick `ti` and let the stages predict their quantities.
    fn drift_to(&mut self, ti: u64, dt: f64) {
        drift_all(&mut self.state, dt);
        self.clock.ti_current = ti;
        self.pipeline.drift(&mut self.state, &self.timeline, ti, dt);
    }

    /// The particles whose steps end at tick `ti` (bins up to its number of trailing zero bits).
    fn select_active(&mut self, ti: u64) {
        let bins = &self.state.particles.all.time_bin;
        let list = self.bins.take_active(ti.trailing_zeros(), bins);
        self.active.set(bins.len(), list);
    }

    /// Predict the velocities, zero the active particles' accelerations and potentials, then
    /// run every stage.
    fn compute_forces(&mut self) -> Result<()> {
        // the SPH stages need every velocity at this tick, active ones from their old
        // acceleration, which the zeroing below removes
        let t0 = Instant::now();
        self.state.predict_active_velocities(&self.active, self.clock.ti_current, &self.timeline);
        let all = &mut self.state.particles.all;
        self.active.for_each_mut2(&mut all.acc, &mut all.pot, |_, a, p| {
            *a = Vec3::zeros();
            *p = 0.0;
        });
        self.timers.add("predict", t0.elapsed());
        let ctx = StepCtx {
            time: self.timeline.time(self.clock.ti_current),
            ti_current: self.clock.ti_current,
            units: &self.units,
            config: &self.config,
            active: &self.active,
            timeline: &self.timeline,
        };
        self.pipeline.run(&ctx, &mut self.state, &mut self.timers)
    }

    fn new_bins_and_kick(&mut self) -> Result<()> {
        let t0 = Instant::now();
        self.votes.reset(self.active.len(), self.config.time.dt_max);
        let ctx = StepCtx {
            time: self.timeline.time(self.clock.ti_current),
            ti_current: self.clock.ti_current,
            units: &self.units,
            config: &self.config,
            active: &self.active,
            timeline: &self.timeline,
        };
        self.pipeline.vote_dt(&ctx, &self.state, &mut self.votes);
        let ti = self.clock.ti_current;
        self.last_bins = assign_bins(
            &mut self.state.particles,
            &self.active.list,
            &self.votes,
            &self.timeline,
            ti,
            self.config.time.dt_min,
        )?;
        self.pipeline.limit_bins(&ctx, &mut self.state)?;
        if let Some(pin) = &self.bin_pin {
            let bins = &mut self.state.particles.all.time_bin;
            for &i in &self.active.list {
                let mut b = if pin.pinned[i] { pin.small } else { pin.large };
                while b > 0 && ti % Timeline::ticks_of_bin(b) != 0 {
                    b -= 1; // bins keep nesting: a woken particle joins at the tick's level
                }
                bins[i] = b;
            }
        }
        self.file_new_bins();
        self.timers.add("timestep", t0.elapsed());
        let t0 = Instant::now();
        half_kick(&mut self.state.particles, &self.active, &self.timeline);
        self.timers.add("kick", t0.elapsed());
        let (active, tl) = (&self.active, &self.timeline);
        self.pipeline.half_kick(&mut self.state, active, tl, ti, true, &mut self.timers);
        Ok(())
    }

    /// File the active particles and those the limiter woke under their new bins.
    fn file_new_bins(&mut self) {
        let bins = &self.state.particles.all.time_bin;
        for &i in &self.active.list {
            self.bins.push(i, bins[i]);
        }
        for &(j, _) in &self.state.woken {
            self.bins.push(j, bins[j]);
        }
    }

    /// Diagnostics row, log line, snapshots due at this tick, re-sort.
    fn after_step(&mut self, dt: f64) -> Result<()> {
        let t0 = Instant::now();
        let ti = self.clock.ti_current;
        let [n_active, n] = self.global_counts([self.active.len(), self.state.particles.len()]);
        let synced = n_active == n;
        let (step, time) = (self.clock.step, self.time());
        let every = self.config.output.diagnostics_every;
        // rank 0 writes the row and the line, every rank takes part in their sums
        let row_due = self.comm.any(self.diag.is_some() && (synced || (every > 0 && step % every == 0)));
        let line_due = self.comm.any(self.log.as_ref().is_some_and(|l| l.logs_step(step)));
        // the sums over every particle only on steps that write them, with every on-demand
        // prediction brought to this tick first
        if row_due || line_due {
            self.pipeline.synchronise(&mut self.state, &self.timeline, ti);
        }
        let c = (row_due || line_due).then(|| {
            let (p, tl) = (&self.state.particles, &self.timeline);
            let mut c = diagnostics::measure(p, |i| predicted_velocity(p, i, ti, tl));
            c.e_pot = self.pipeline.potential_energy(&self.state);
            c.e_rad = self.pipeline.radiated_energy(&self.state);
            c.e_booked = self.pipeline.booked_energy(&self.state);
            global_sums(self.comm, c)
        });
        let mut notes = Vec::new();
        if let (Some(d), Some(c)) = (self.diag.as_mut().filter(|_| row_due), &c) {
            let (extra, lines) = self.pipeline.diagnostics(&self.state);
            d.row(step, time, dt, n_active, synced, c, &extra)?;
            notes = lines;
        }
        for line in notes {
            self.log_info(&line);
        }
        self.timers.add("diagnostics", t0.elapsed());
        let bins = &self.last_bins;
        let timers = &mut self.timers;
        let line = || {
            format!(
                "step {step} t={time:.6e} dt={dt:.3e} active={n_active}/{n} E={:.9e} next_dt_min={:.3e} ({}) {}",
                c.as_ref().map_or(f64::NAN, |c| c.e_total()),
                bins.min_dt,
                bins.min_reason,
                timers.take_step_line()
            )
        };
        if let Some(l) = &mut self.log {
            l.step_line(step, ti, line);
        }
        while self.clock.next_output < self.output_ticks.len() && self.output_ticks[self.clock.next_output] == ti {
            self.write_snapshot()?;
        }
        self.maybe_reorder();
        self.work_since_migration += n_active;
        self.maybe_rebalance(n)
    }

    /// On several ranks, after the first force computation and every `run.reorder_every`
    /// steps: decompose again with each particle weighted by its force computations per unit
    /// time (2^-bin); in between, once the force computations since the last look exceed
    /// `MIGRATE_WORK` of the `n` particles: move the particles that have left their rank's
    /// segment to its owner, once more than `MIGRATE_ABOVE` of them have. Particles travel
    /// with the stages' per-particle arrays. Orbits carry particles out of their segments, and
    /// ranks whose particles interpenetrate split the mass of every region between their
    /// trees, which opens more nodes: without the migration a Hernquist run's interactions
    /// grew to 1.26 times one rank's.
    fn maybe_rebalance(&mut self, n: usize) -> Result<()> {
        let (step, every) = (self.clock.step, self.config.run.reorder_every.max(1));
        let full = step % every == 0;
        let look = self.work_since_migration as f64 > MIGRATE_WORK * n as f64;
        if self.comm.size() == 1 || !(full || look) {
            return Ok(());
        }
        self.work_since_migration = 0;
        let t0 = Instant::now();
        let n = self.state.particles.len();
        let n_gas = self.state.particles.n_gas;
        let (all, gas) = self.pipeline.travelling_arrays();
        // the arrays some rank has filled travel (those not filled yet anywhere stay empty)
        let (mut all, mut gas) = (filled_anywhere(self.comm, all, n), filled_anywhere(self.comm, gas, n_gas));
        let p = &self.state.particles;
        let moved = match (&self.decomposition, full) {
            (Some(dec), false) => {
                let luggage = Luggage { all: &mut all, gas: &mut gas };
                let (moved, outside) = crate::parallel::particles::migrate(self.comm, p, dec, MIGRATE_ABOVE, luggage)?;
                let m = &mut self.migrations;
                (m[0], m[1], m[2]) =
                    (m[0] + 1, m[1] + u64::from(moved.is_some()), m[2] + if moved.is_some() { outside } else { 0 });
                moved
            }
            _ => {
                let weights = work_weights(p);
                let mine: f64 = weights.iter().sum();
                let (mut most, mut total) = ([mine], [mine]);
                self.comm.max_f64(&mut most);
                self.comm.sum_f64(&mut total);
                let imbalance = most[0] * self.comm.size() as f64 / total[0];
                let luggage = Luggage { all: &mut all, gas: &mut gas };
                let (q, dec) = crate::parallel::particles::rebalance(self.comm, p, &weights, luggage)?;
                self.decomposition = Some(dec);
                if step == 0 || imbalance > REBALANCE_ABOVE {
                    let msg = format!(
                        "step {step}: the fullest rank had {imbalance:.2} times the mean work per unit time; \
                         re-decomposed by it"
                    );
                    self.log_info(&msg);
                }
                Some(q)
            }
        };
        if let Some(q) = moved {
            let (boundary, period) = (self.state.boundary, self.state.period);
            self.state = State::new(q, boundary, period);
            let bins = &self.state.particles.all.time_bin;
            self.bins.rebuild(bins);
            self.active.set(bins.len(), Vec::new());
        }
        self.timers.add(if full || self.decomposition.is_none() { "rebalance" } else { "migrate" }, t0.elapsed());
        Ok(())
    }

    /// On several ranks, every rank's total per stage (a stage's time includes the wait for
    /// the other ranks in its collectives, so the spread is the load imbalance) and in MPI
    /// calls (waits included: their spread is what the faster ranks waited).
    fn rank_timers(&self) -> Option<String> {
        if self.comm.size() == 1 {
            return None;
        }
        let mut totals = self.timers.totals();
        totals.push(("in MPI calls", crate::parallel::comm::seconds_in_mpi()));
        let mine: Vec<f64> = totals.iter().map(|t| t.1).collect();
        let all = self.comm.all_gather_f64(&mine);
        if all.iter().any(|v| v.len() != mine.len()) {
            return None; // the ranks timed different stages: nothing to line up
        }
        let cols: Vec<String> = totals
            .iter()
            .enumerate()
            .map(|(k, (name, _))| {
                let per: Vec<String> = all.iter().map(|v| format!("{:.2}", v[k])).collect();
                format!("{name} {}", per.join("/"))
            })
            .collect();
        Some(format!("per-rank totals [s] (rank 0/1/...): {}", cols.join(", ")))
    }

    /// `counts` summed over the ranks.
    fn global_counts<const K: usize>(&self, counts: [usize; K]) -> [usize; K] {
        if self.comm.size() == 1 {
            return counts;
        }
        let mut c = counts.map(|x| x as u64);
        self.comm.sum_u64(&mut c);
        c.map(|x| x as usize)
    }

    /// Snapshots whose time lies strictly before `ti_next`: drift everyone there first.
    fn outputs_before(&mut self, ti_next: u64) -> Result<()> {
        while self.clock.next_output < self.output_ticks.len() && self.output_ticks[self.clock.next_output] < ti_next {
            let ti_out = self.output_ticks[self.clock.next_output];
            let from = self.clock.ti_current;
            self.drift_to(ti_out, self.timeline.span(ti_out - from));
            self.write_snapshot()?;
        }
        Ok(())
    }

    /// Write the next snapshot, velocities predicted to the current tick.
    /// A guard's stop: a snapshot `STAGE_abort.hdf5` and a checkpoint, then the error that ends
    /// the run with exit code 3 (the files' failure, if writing them fails).
    fn stop_for(&mut self, stage: &'static str, reason: String) -> SimError {
        let path = self.config.output.dir.join(format!("{stage}_abort.hdf5"));
        let written = self.write_snapshot_to(&path).and_then(|_| self.checkpoint());
        match written {
            Ok(ck) => {
                let msg = format!(
                    "{reason} (step {}; snapshot {}, checkpoint {})",
                    self.clock.step,
                    path.display(),
                    ck.display()
                );
                self.log_info(&format!("{stage}: {msg}"));
                SimError::Stopped { stage, msg }
            }
            Err(e) => e,
        }
    }

    fn write_snapshot(&mut self) -> Result<()> {
        let path = snapshot_path(&self.config.output.dir, self.clock.next_output);
        let path = match self.comm.size() {
            1 => path,
            _ => path.with_extension(format!("{}.hdf5", self.comm.rank())),
        };
        self.write_snapshot_to(&path)?;
        self.clock.next_output += 1;
        Ok(())
    }

    /// Write a snapshot of the current state to `path` (outside the output schedule).
    fn write_snapshot_to(&mut self, path: &Path) -> Result<()> {
        let t0 = Instant::now();
        self.pipeline.synchronise(&mut self.state, &self.timeline, self.clock.ti_current);
        let pos = &self.state.particles.all.pos;
        let grew = match (self.state.boundary, self.comm.size()) {
            (Boundary::Periodic, _) => false,
            (Boundary::Vacuum, 1) => self.frame.fit(pos),
            (Boundary::Vacuum, _) => {
                let corners = crate::parallel::domain::global_bounds(self.comm, pos);
                self.frame.fit(&corners.map_or_else(Vec::new, |(lo, hi)| vec![lo, hi]))
            }
        };
        if grew {
            let msg = format!("note: particles left the output frame; BoxSize grown to {}", self.frame.box_size.x);
            self.log_info(&msg);
        }
        let (p, ti, tl) = (&self.state.particles, self.clock.ti_current, &self.timeline);
        // the velocities synchronised to the snapshot time, computed as they are written
        let vel = move |i: usize| predicted_velocity(p, i, ti, tl);
        let mut fields = core_fields(p, Some(&vel), self.frame.shift, self.clock.forces_computed);
        fields.extend(self.pipeline.output_fields(&self.state));
        let meta = SnapshotMeta {
            time: self.time(),
            box_size: self.frame.box_size,
            shift: self.frame.shift,
            units: self.units,
            double_precision: self.config.output.double_precision,
            config: Some(&self.config),
            flags: vec![],
            file_set: (self.comm.size() > 1).then(|| (self.comm.size(), self.global_type_counts())),
        };
        write_snapshot(path, counts(&self.state.particles), &fields, &meta)?;
        self.timers.add("snapshot", t0.elapsed());
        let msg = format!("snapshot {} written at t = {}", path.display(), self.time());
        self.log_info(&msg);
        Ok(())
    }

    /// Re-sort along the Peano-Hilbert curve every `run.reorder_every` steps (step 0 was
    /// sorted by `start`).
    fn maybe_reorder(&mut self) {
        let every = self.config.run.reorder_every;
        if every > 0 && self.clock.step % every == 0 && self.clock.step > 0 {
            self.reorder();
        }
    }

    /// Re-sort the particles (within each type) along the Peano-Hilbert curve.
    fn reorder(&mut self) {
        let t0 = Instant::now();
        let p = &self.state.particles;
        let perm = hilbert_permutation(&p.all.pos, &p.type_ranges());
        self.state.permute(&perm);
        self.pipeline.permute(&perm);
        self.active.remap(&perm);
        self.bins.rebuild(&self.state.particles.all.time_bin);
        if let Some(pin) = &mut self.bin_pin {
            crate::particles::permute_vec(&mut pin.pinned, &perm);
        }
        self.timers.add("reorder", t0.elapsed());
    }

    /// Particles per type over every rank.
    fn global_type_counts(&self) -> [u64; crate::particles::N_TYPES] {
        let mut c = counts(&self.state.particles);
        self.comm.sum_u64(&mut c);
        c
    }

    /// Write the checkpoint (output.dir/restart.hdf5, or on several ranks each rank its file
    /// of the set restart.R.hdf5) and return the path of this rank's file. Collective: the
    /// files get their names only once every rank has written its own, so a failure on any
    /// rank leaves the previous checkpoint whole.
    pub fn checkpoint(&mut self) -> Result<PathBuf> {
        let t0 = Instant::now();
        let (rank, ranks) = (self.comm.rank(), self.comm.size());
        let flushed = match &mut self.diag {
            Some(d) => d.flush_len().map(|n| [n]),
            None => Ok([0]),
        };
        let mut diagnostics_len = *flushed.as_ref().unwrap_or(&[0]);
        self.comm.sum_u64(&mut diagnostics_len); // rank 0 writes the diagnostics
        let path = restart::path_of_rank(&self.config.output.dir, rank, ranks);
        let ck = restart::CheckpointRef {
            config: &self.config,
            particles: &self.state.particles,
            period: self.state.period,
            frame: self.frame,
            clock: self.clock,
            diagnostics_len: diagnostics_len[0],
            stages: self.pipeline.save(&self.state),
            part: (ranks > 1).then_some(restart::SetPart {
                rank,
                ranks,
                decomposition: self.decomposition.as_ref(),
                work_since_migration: self.work_since_migration as u64,
            }),
        };
        let written = flushed.and_then(|_| restart::write_unpublished(&path, &ck));
        if self.comm.any(written.is_err()) {
            if let Ok(tmp) = &written {
                let _ = std::fs::remove_file(tmp);
            }
            return Err(written.err().unwrap_or_else(|| SimError::Physics {
                stage: "checkpoint",
                msg: "another rank could not write its checkpoint file; the previous checkpoint and the snapshots so far are kept".into(),
            }));
        }
        if let Ok(tmp) = written {
            restart::publish(&tmp, &path)?;
        }
        self.last_checkpoint = Instant::now();
        self.timers.add("checkpoint", t0.elapsed());
        Ok(path)
    }
}

/// Boundary and box sides from the config, falling back on the initial conditions' BoxSize.
fn resolve_box(cfg: &Config, ic_box: Vec3) -> Result<(Boundary, Vec3)> {
    match cfg.run.boundary {
        Boundary::Vacuum => Ok((Boundary::Vacuum, Vec3::zeros())),
        Boundary::Periodic => {
            let l = if cfg.run.box_size > 0.0 { Vec3::repeat(cfg.run.box_size) } else { ic_box };
            if l.min() > 0.0 {
                Ok((Boundary::Periodic, l))
            } else {
                Err(SimError::input(&cfg.ics.file, "run.boundary = \"periodic\" needs run.box_size > 0 or Header/BoxSize > 0 in the initial conditions"))
            }
        }
    }
}

/// Snapshot ticks: `output.times` if given, else every `output.interval` from t_begin, and
/// always t_begin and t_end in interval mode.
fn output_schedule(cfg: &Config, tl: &Timeline) -> Vec<u64> {
    let o = &cfg.output;
    let mut times: Vec<f64> = if !o.times.is_empty() {
        o.times.iter().copied().filter(|&t| t >= tl.t_begin && t <= tl.t_end).collect()
    } else {
        let mut v = vec![tl.t_begin];
        if o.interval > 0.0 {
            let n = ((tl.t_end - tl.t_begin) / o.interval + 1e-9).floor() as u64;
            v.extend((1..=n).map(|k| tl.t_begin + k as f64 * o.interval));
        }
        v.push(tl.t_end);
        v
    };
    times.retain(|t| t.is_finite());
    let mut ticks: Vec<u64> = times.iter().map(|&t| tl.tick_of_time(t)).collect();
    ticks.dedup();
    ticks
}

/// The fullest rank's work over the mean above which a re-decomposition is noted in the log.
const REBALANCE_ABOVE: f64 = 1.1;

/// Force computations, as a fraction of all particles, between looks for particles that left
/// their rank's segment: a look costs every particle's key, so with steps of few active
/// particles it waits for their work to add up (the criterion of GADGET-2's
/// TreeDomainUpdateFrequency for its domain decomposition, Springel 2005, user guide; 0.1 its
/// usual value). Every 4 steps before (a Hernquist run's settings): 2.6 ms a step of a disk
/// galaxy of 4e4 particles on two ranks, a tenth of the step.
const MIGRATE_WORK: f64 = 0.1;

/// Fraction of all particles outside their segments above which they move.
const MIGRATE_ABOVE: f64 = 0.002;

/// What a distributed run (several MPI ranks) does not support yet, as one error naming the key.
fn check_distributable(config: &Config, ranks: usize) -> Result<()> {
    use crate::config::GravitySolver;
    let refuse = |key: &str, what: &str| {
        Err(SimError::Usage(format!("{key}: on {ranks} MPI ranks {what} (issue 19 is in progress); run on one rank")))
    };
    let tree_gravity = config.gravity.solver == GravitySolver::Tree;
    if config.gravity.solver == GravitySolver::Direct || (tree_gravity && config.tree.group_size == 0) {
        return refuse(
            "gravity.solver, tree.group_size",
            "gravity needs the grouped tree walk (solver \"tree\", group_size > 0) or none",
        );
    }
    if config.gravity.gas_softening == crate::config::GasSoftening::Adaptive {
        return refuse(
            "gravity.gas_softening",
            "adaptive gas softening is not run yet (its correction term sums over neighbours on other ranks)",
        );
    }
    Ok(())
}

/// This rank's part of the initial conditions `path` on several ranks, each reading only its
/// rows (`io::ics::read_particles_part`), with the IDs checked over every rank; a file one
/// rank finds bad ends every rank with that rank's error line. Collective.
fn read_part_on_ranks(comm: &Comm, path: &Path) -> Result<crate::io::ics::Loaded> {
    let loaded = agreed(comm, crate::io::ics::read_particles_part(path, comm.rank(), comm.size()))?;
    crate::parallel::particles::check_unique_ids(comm, path, &loaded.particles)?;
    Ok(loaded)
}

/// The `arrays` (each meant to hold `n` values) that some rank has filled, the same list on
/// every rank; where a rank has not filled one (it has no such particles yet), it is given
/// zeros. Collective.
fn filled_anywhere<'a>(comm: &Comm, arrays: Vec<&'a mut Vec<f64>>, n: usize) -> Vec<&'a mut Vec<f64>> {
    let mut filled: Vec<f64> = arrays.iter().map(|a| f64::from(u8::from(n > 0 && a.len() == n))).collect();
    comm.max_f64(&mut filled);
    let mut out = Vec::new();
    for (a, f) in arrays.into_iter().zip(filled) {
        if f > 0.0 {
            a.resize(n, 0.0);
            out.push(a);
        } else {
            a.clear();
        }
    }
    out
}

/// `result` where every rank succeeded; where any failed, an error on every rank: its own on
/// a failing rank, the first failing rank's line on the others (for outcomes that differ
/// between ranks, such as reading each its own files). Collective.
fn agreed<T>(comm: &Comm, result: Result<T>) -> Result<T> {
    match comm.first_message(result.as_ref().err().map(|e| e.to_string()).as_deref()) {
        Some((_, msg)) => Err(result.err().unwrap_or(SimError::Usage(msg))),
        None => result,
    }
}

/// Each particle's work weight for a decomposition: its force computations per unit time
/// (2^-bin).
fn work_weights(p: &crate::particles::Particles) -> Vec<f64> {
    p.all.time_bin.iter().map(|&b| 0.5f64.powi(i32::from(b))).collect()
}

/// The travelling arrays `names` (stage, array, per particle or per gas particle) of a
/// checkpoint read on another number of ranks, the same list in the same order on every rank,
/// so that they can travel with the particles `p`: those that any rank read, empty on ranks
/// without such particles. A rank that holds the particles but not one of the arrays is an
/// error. Collective.
fn held_everywhere(
    comm: &Comm,
    stages: Vec<(String, crate::pipeline::StageArrays)>,
    names: &[crate::pipeline::TravellingName],
    p: &crate::particles::Particles,
) -> Result<Vec<(String, crate::pipeline::StageArrays)>> {
    let find = |stage: &str, name: &str| {
        stages.iter().find(|(s, _)| s == stage).and_then(|(_, a)| a.iter().find(|(k, _)| k == name)).map(|(_, v)| v)
    };
    let mut held: Vec<f64> = names.iter().map(|(s, k, _)| f64::from(u8::from(find(s, k).is_some()))).collect();
    comm.max_f64(&mut held);
    let mut out: Vec<(String, crate::pipeline::StageArrays)> = Vec::new();
    for (&(stage, name, per), _) in names.iter().zip(&held).filter(|(_, &h)| h > 0.0) {
        let n = if per == Per::Gas { p.n_gas } else { p.len() };
        let v = match find(stage, name) {
            Some(v) => v.clone(),
            None if n == 0 => Vec::new(),
            None => {
                return Err(SimError::Physics {
                    stage: "checkpoint",
                    msg: format!("array {stage}/{name} is missing from this rank's files of the checkpoint set"),
                })
            }
        };
        match out.iter_mut().find(|(s, _)| s == stage) {
            Some((_, a)) => a.push((name.to_string(), v)),
            None => out.push((stage.to_string(), vec![(name.to_string(), v)])),
        }
    }
    Ok(out)
}

/// The conserved sums of every rank.
fn global_sums(comm: &Comm, c: diagnostics::Conserved) -> diagnostics::Conserved {
    if comm.size() == 1 {
        return c;
    }
    let mut v = [
        c.mass,
        c.e_kin,
        c.e_pot,
        c.e_therm,
        c.e_rad,
        c.e_booked,
        c.momentum.x,
        c.momentum.y,
        c.momentum.z,
        c.ang_mom.x,
        c.ang_mom.y,
        c.ang_mom.z,
    ];
    comm.sum_f64(&mut v);
    diagnostics::Conserved {
        mass: v[0],
        e_kin: v[1],
        e_pot: v[2],
        e_therm: v[3],
        e_rad: v[4],
        e_booked: v[5],
        momentum: Vec3::new(v[6], v[7], v[8]),
        ang_mom: Vec3::new(v[9], v[10], v[11]),
    }
}
