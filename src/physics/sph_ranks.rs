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
use crate::kernel::tensor::{kernel_reach, Shape};
use crate::kernel::Kernel;
use crate::math::Vec3;
use crate::parallel::ghost_gas::{domain_of, ExtendedGas, Fields, GasRow};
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

/// Bring every gas particle of this rank to the current tick: its density, h, u, A and
/// velocity (another rank's targets may read any of them as ghosts).
pub fn complete_predictions(predictor: &GasPredictor, ctx: &StepCtx, state: &mut State) {
    let (ti, tl) = (ctx.ti_current, ctx.timeline);
    predictor.predict_all(&mut state.particles, &state.tree, ti, tl);
    if !state.vel_pred_complete {
        state.predict_velocities_of(0..state.particles.n_gas, ctx.active, ti, tl);
        state.vel_pred_complete = true;
    }
}

/// What the density solve reads of gas particle i as a neighbour (`vel`: the gas's
/// velocities at the current tick).
pub fn density_row(p: &Particles, vel: &[Vec3], i: usize) -> GasRow {
    let div_v = p.gas.div_v.get(i).copied().unwrap_or(0.0);
    GasRow { pos: p.all.pos[i], vel: vel[i], mass: p.all.mass[i], div_v, ..GasRow::default() }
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
    /// Density targets solved again because their kernel outgrew their ghosts; wake-ups and
    /// bin caps sent to the ghosts' owners (force loop).
    pub redone: u64,
}

impl GhostBooks {
    /// One line for the log, None when no loop ran over ghosts.
    pub fn line(&self, redone: &str) -> Option<String> {
        (self.loops > 0).then(|| {
            format!(
                "{:.1} ghost gas rows per loop over {} loops on several ranks, {} {redone}",
                self.rows as f64 / self.loops as f64,
                self.loops,
                self.redone
            )
        })
    }
}

/// `density_of` for this rank's `targets` with `local` its gas (velocities `All`, at the
/// current tick), every other rank's gas as ghosts (`row` of this rank's gas for the others),
/// the exchanges counted in `books`. Collective.
pub fn density_on_ranks<K: Kernel>(
    comm: &Comm,
    tree: &Tree,
    local: &DensityInput,
    row: impl Fn(usize) -> GasRow,
    (targets, params): (&[usize], &DensityParams),
    books: &mut GhostBooks,
) -> Result<Vec<DensityAt>> {
    let n_local = local.n_gas;
    let long = |i: usize| local.shapes.map_or(1.0, |s| s.long[i]);
    let mean_mass = mean_gas_mass(comm, &local.mass[..n_local]);
    let mut h_guess = local.h_guess.to_vec();
    let mut reach = vec![0.0; n_local];
    for &i in targets {
        reach[i] = GHOST_MARGIN * h_guess[i] * long(i);
    }
    let mut results = vec![DensityAt::default(); targets.len()];
    // positions in `targets` still to solve
    let mut todo: Vec<usize> = (0..targets.len()).collect();
    let fields = Fields { force: false, asph: false };
    loop {
        let these: Vec<usize> = todo.iter().map(|&k| targets[k]).collect();
        let ext = ExtendedGas::exchange(comm, tree, n_local, &domain_of(tree, &these, |i| reach[i]), fields, &row);
        (books.loops, books.rows) = (books.loops + 1, books.rows + ext.owner.len() as u64);
        let previous: Option<Vec<Shape>> = local.previous_shapes.map(|p| todo.iter().map(|&k| p[k]).collect());
        let input = DensityInput {
            pos: &ext.pos,
            vel: Velocities::All(&ext.vel),
            mass: &ext.mass,
            n_gas: ext.len(),
            h_guess: &h_guess,
            div_prev: local.div_prev.map(|_| &ext.div_v[..]),
            previous_shapes: previous.as_deref(),
            mean_mass: Some(mean_mass),
            ..*local
        };
        let solved = density_of::<K>(&input, &ext.tree, &these, params)?;
        let mut outgrown = Vec::new();
        for (&k, d) in todo.iter().zip(solved) {
            let i = targets[k];
            // the solve's last trial support lies within its tolerance of the result
            if d.h * long(i) * (1.0 + params.tolerance) > reach[i] {
                reach[i] = GHOST_MARGIN * d.h * long(i);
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
    let mut r = GasRow {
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
    if let Some(sh) = &s.shapes {
        (r.shape, r.long, r.short) = (sh.c.map(|c| c[i]), sh.long[i], sh.short[i]);
    }
    r
}

/// This rank's gas of `s` and the other ranks' ghosts for the force loop of `targets`.
/// Collective.
pub fn force_ghosts(comm: &Comm, tree: &Tree, s: &GasState, targets: &[usize]) -> ExtendedGas {
    let domain = domain_of(tree, targets, |i| kernel_reach(s.shapes.as_ref(), i, s.h[i]));
    let fields = Fields { force: true, asph: s.shapes.is_some() };
    ExtendedGas::exchange(comm, tree, s.h.len(), &domain, fields, |i| force_row(s, i))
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
