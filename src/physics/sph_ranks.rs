//! The SPH stages on several MPI ranks: their loops over this rank's gas and the other ranks'
//! ghosts (`parallel::ghost_gas`), with the serial loops' code (issue 19, point 4).
//!
//! - The density solve: each target's ghosts are the other ranks' gas within
//!   `GHOST_MARGIN` times its search radius at the starting guess. A target whose solved
//!   kernel reaches beyond that radius may have missed neighbours; it is solved again with
//!   ghosts out to `GHOST_MARGIN` times its new kernel radius, until no rank has such a target
//!   (the redo that GADGET-2 makes when h leaves the exported region, Springel 2005, sec. 4).
//! - The force loop: the ghosts are the gas within a target's kernel radius or whose own
//!   kernel radius reaches the target (the trees' kernel-radius bounds), with every input of a
//!   neighbour's pair terms.

use crate::error::Result;
use crate::kernel::tensor::Shape;
use crate::kernel::Kernel;
use crate::math::Vec3;
use crate::parallel::ghost_gas::{domain_of, ExtendedGas, Fields, GasRow, GhostPlan};
use crate::parallel::Comm;
use crate::particles::Particles;
use crate::physics::density::{density_of, DensityAt, DensityInput, DensityParams, Velocities};
use crate::physics::gas_prediction::GasPredictor;
use crate::physics::hydro_force::GasState;
use crate::pipeline::{State, StepCtx};
use crate::tree::Tree;

/// The ghosts of a density target reach this many times its search radius: h from its guess
/// may grow this much in the solve before the target must be solved again.
pub const GHOST_MARGIN: f64 = 1.25;

/// The number of gas particles on every rank together (this rank's alone without MPI).
/// Collective on several ranks.
pub fn gas_on_all_ranks(comm: &Comm, n_gas: usize) -> u64 {
    let mut n = [n_gas as u64];
    if comm.size() > 1 {
        comm.sum_u64(&mut n);
    }
    n[0]
}

/// Bring this rank's gas particles `list` to the current tick: density, h, u, A and velocity
/// (what a loop reads of them as neighbours or ghosts).
pub fn predict_rows(predictor: &GasPredictor, ctx: &StepCtx, state: &mut State, list: &[u32]) {
    let (ti, tl) = (ctx.ti_current, ctx.timeline);
    let list = list.iter().map(|&j| j as usize);
    predictor.predict_list(&mut state.particles, &state.tree, list.clone(), ti, tl);
    if !state.vel_pred_complete {
        state.predict_velocities_of(list, ctx.active, ti, tl);
    }
}

/// What the density solve reads of gas particle i as a neighbour or target (`vel`: the gas's
/// velocities at the current tick).
pub fn density_row(p: &Particles, vel: &[Vec3], i: usize) -> GasRow {
    let div_v = p.gas.div_v.get(i).copied().unwrap_or(0.0);
    GasRow { pos: p.all.pos[i], vel: vel[i], mass: p.all.mass[i], div_v, ..GasRow::default() }
        .with_shape(p.gas.shapes().as_ref(), i)
}

/// The mean mass of every rank's gas, `mass` this rank's. Collective.
fn mean_gas_mass(comm: &Comm, mass: &[f64]) -> f64 {
    let mut sums = [crate::math::ordered_sum(mass.len(), |i| mass[i]), mass.len() as f64];
    comm.sum_f64(&mut sums);
    sums[0] / sums[1].max(1.0)
}

/// What the ghost exchanges of a stage received, for its report in the log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GhostBooks {
    /// Loops run over local and ghost gas (a density solve and each of its redos count one).
    pub loops: u64,
    /// Ghost rows received over them.
    pub rows: u64,
    /// This rank's gas in the loops' sets (the targets and what they reach) over them.
    pub local_rows: u64,
    /// Density targets solved again because their kernel outgrew their ghosts; wake-ups and
    /// bin caps sent to the ghosts' owners (force loop).
    pub redone: u64,
}

impl GhostBooks {
    /// Book one loop over `ext`.
    pub fn add_loop(&mut self, ext: &ExtendedGas) {
        self.loops += 1;
        self.rows += ext.owner.len() as u64;
        self.local_rows += ext.local.len() as u64;
    }

    /// One line for the log, None when no loop ran over ghosts.
    pub fn line(&self, redone: &str) -> Option<String> {
        (self.loops > 0).then(|| {
            let per_loop = |x: u64| x as f64 / self.loops as f64;
            format!(
                "{:.1} ghost gas rows (and {:.1} of this rank's gas) per loop over {} loops on several ranks, {} {redone}",
                per_loop(self.rows),
                per_loop(self.local_rows),
                self.loops,
                self.redone
            )
        })
    }
}

/// What a density solve on several ranks needs besides the particles.
pub struct RankDensity<'a> {
    pub predictor: &'a GasPredictor,
    /// Each target's shape before its last change, by position in the target list.
    pub previous_shapes: Option<&'a [Shape]>,
    /// The Cullen-Dehnen R_i (reads the neighbours' previous div v).
    pub cullen_dehnen: bool,
    pub ideal_shapes: bool,
    pub params: &'a DensityParams,
}

/// `density_of` for this rank's `targets` (their h predicted) over the part of this rank's
/// gas they reach and the other ranks' ghosts, those rows predicted to the current tick
/// first; the exchanges counted in `books`. Collective.
pub fn density_on_ranks<K: Kernel>(
    comm: &Comm,
    ctx: &StepCtx,
    state: &mut State,
    targets: &[usize],
    opts: &RankDensity,
    books: &mut GhostBooks,
) -> Result<Vec<DensityAt>> {
    let n_gas = state.particles.n_gas;
    let tolerance = opts.params.tolerance;
    let mean_mass = mean_gas_mass(comm, &state.particles.all.mass[..n_gas]);
    let g = &state.particles.gas;
    let long = |i: usize| g.shape_long.get(i).copied().unwrap_or(1.0);
    // by particle index (read at the targets alone)
    let mut h_guess = g.h.clone();
    let mut reach = vec![0.0; n_gas];
    for &i in targets {
        reach[i] = GHOST_MARGIN * h_guess[i] * long(i);
    }
    let long: Vec<f64> = targets.iter().map(|&i| long(i)).collect();
    let mut results = vec![DensityAt::default(); targets.len()];
    // positions in `targets` still to solve
    let mut todo: Vec<usize> = (0..targets.len()).collect();
    let fields = Fields { force: false, asph: state.particles.gas.has_shapes() };
    loop {
        let these: Vec<usize> = todo.iter().map(|&k| targets[k]).collect();
        let domain = domain_of(&state.tree, &these, |i| reach[i]);
        let plan = GhostPlan::new(comm, &state.tree, (n_gas, opts.params.period), (&these, &domain), false);
        predict_rows(opts.predictor, ctx, state, &plan.needed());
        let (p, vel) = (&state.particles, &state.vel_pred);
        let ext = plan.exchange(comm, state.tree.leaf_size, fields, |i| density_row(p, vel, i));
        books.add_loop(&ext);
        let at = ext.ext_indices(&these);
        let mut h_ext = vec![0.0; ext.len()];
        for (&k, &i) in at.iter().zip(&these) {
            h_ext[k] = h_guess[i];
        }
        let previous: Option<Vec<Shape>> = opts.previous_shapes.map(|p| todo.iter().map(|&k| p[k]).collect());
        let input = DensityInput {
            pos: &ext.pos,
            vel: Velocities::All(&ext.vel),
            mass: &ext.mass,
            n_gas: ext.len(),
            h_guess: &h_ext,
            div_prev: opts.cullen_dehnen.then_some(&ext.div_v[..]),
            shapes: ext.shapes(),
            previous_shapes: previous.as_deref(),
            ideal_shapes: opts.ideal_shapes,
            mean_mass: Some(mean_mass),
        };
        let solved = density_of::<K>(&input, &ext.tree, &at, opts.params)?;
        let mut outgrown = Vec::new();
        for (&k, d) in todo.iter().zip(solved) {
            // the solve's last trial support lies within its tolerance of the result
            let i = targets[k];
            if d.h * long[k] * (1.0 + tolerance) > reach[i] {
                reach[i] = GHOST_MARGIN * d.h * long[k];
                h_guess[i] = d.h;
                outgrown.push(k);
            }
            results[k] = d;
        }
        if !comm.any(!outgrown.is_empty()) {
            return Ok(results);
        }
        books.redone += outgrown.len() as u64;
        todo = outgrown;
    }
}

/// What the force loop reads of gas particle i of `s` as a neighbour.
pub fn force_row(s: &GasState, i: usize) -> GasRow {
    let r = GasRow {
        pos: s.pos[i],
        vel: s.vel[i],
        mass: s.mass[i],
        rho: s.rho[i],
        h: s.h[i],
        pressure: s.pressure[i],
        gas_pressure: s.gas_pressure[i],
        f_gradh: s.f_gradh[i],
        u: s.u[i],
        sound_speed: s.sound_speed[i],
        visc_alpha: s.visc_alpha[i],
        time_bin: s.time_bin.get(i).copied().unwrap_or(0),
        active: s.active.get(i).copied().unwrap_or(false),
        ..GasRow::default()
    };
    r.with_shape(s.shapes.as_ref(), i)
}

/// The plan of the force loop of this rank's `targets` on every rank: each target's ghosts are
/// the gas within its kernel reach or whose own kernel reaches it (`p.gas`'s h current, the
/// tree's kernel radii too; nearest images in a periodic box of sides `period`). Collective.
pub fn force_plan(comm: &Comm, tree: &Tree, p: &Particles, targets: &[usize], period: Option<Vec3>) -> GhostPlan {
    let domain = domain_of(tree, targets, |i| p.gas.kernel_reach(i, p.gas.h[i]));
    GhostPlan::new(comm, tree, (p.n_gas, period), (targets, &domain), true)
}

/// The force loop's inputs over the extended set `ext`, with the settings of `s` (this rank's).
pub fn extended_state<'a>(ext: &'a ExtendedGas, s: &GasState<'a>) -> GasState<'a> {
    let (bins, active): (&[u8], &[bool]) =
        if s.time_bin.is_empty() { (&[], &[]) } else { (&ext.time_bin, &ext.active) };
    GasState {
        pos: &ext.pos,
        vel: &ext.vel,
        mass: &ext.mass,
        rho: &ext.rho,
        h: &ext.h,
        pressure: &ext.pressure,
        gas_pressure: &ext.gas_pressure,
        f_gradh: &ext.f_gradh,
        u: &ext.u,
        sound_speed: &ext.sound_speed,
        visc_alpha: &ext.visc_alpha,
        time_bin: bins,
        active,
        shapes: ext.shapes(),
        ..*s
    }
}
