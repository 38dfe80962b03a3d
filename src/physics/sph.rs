//! The SPH pipeline stages: `Density` (smoothing lengths, density, grad-h factors, velocity
//! derivatives, the Cullen-Dehnen viscosity switch) and `HydroForce` (pressure, viscosity and
//! conduction forces, the thermal rate, the Courant vote, the Saitoh-Makino limiter, and the
//! integration of the thermal variable A or u in the kicks).
//!
//! Inactive gas particles are predicted to the current time as in GADGET-2 (Springel 2005,
//! sec. 4): rho <- rho exp(-div v dt), h <- h exp(div v dt / 3), the thermal variable and the
//! velocity from their last kick and rate, so active particles see every neighbour at the same
//! time.

use crate::config::{
    Config, EosKind, Formulation, GasSoftening, HydroConfig, Smoothing, Symmetrization, ViscosityKind,
};
use crate::error::{Result, SimError};
use crate::integrate::timeline::Timeline;
use crate::io::fields::{FieldData, Values};
use crate::kernel::tensor::{components, contract, from_components, Shape};
use crate::kernel::with_kernel;
use crate::math::Vec3;
use crate::parallel::ghost_gas::{ExtendedGas, Fields};
use crate::particles::Particles;
use crate::physics::density::{density_of, DensityAt, DensityInput, DensityParams, Velocities};
use crate::physics::eos::Eos;
use crate::physics::gas_prediction::{kernel_radius_bound, predicted_u_and_a, GasPredictor};
use crate::physics::hydro_force::{
    balsara, force_loop_candidates, hydro_rates_and_wake, GasState, HydroRates, PressureForm,
};
use crate::physics::jeans::PressureFloor;
use crate::physics::sph_ranks::{
    density_on_ranks, extended_state, force_plan, force_row, gas_on_all_ranks, predict_rows, GhostBooks, RankDensity,
};
use crate::pipeline::{ActiveSet, DtVotes, Per, Stage, State, StepCtx};
use crate::tree::groups::{GroupCandidates, Groups, GROUP_EXTENT};
use crate::tree::Tree;
use crate::units::Dims;
use rayon::prelude::*;

/// The active gas particles: the prefix of the (increasing) active list below `n_gas`.
fn active_gas<'a>(ctx: &'a StepCtx, n_gas: usize) -> &'a [usize] {
    ctx.active.below(n_gas)
}

/// Velocities of the gas particles predicted to the current tick (`State::vel_pred`, taken
/// before the active particles' accelerations were zeroed for this force computation: with
/// them zeroed an active particle would be seen at its half-step velocity, an error of
/// a dt / 2 in every v_ij).
fn gas_velocities(vel_pred: &[Vec3], n_gas: usize) -> Result<&[Vec3]> {
    vel_pred.get(..n_gas).ok_or_else(|| SimError::Physics {
        stage: "hydro",
        msg: "internal: the SPH stages ran before State::predict_velocities".into(),
    })
}

/// A first smoothing length for gas without one: the kernel radius holding `neighbours` mean
/// masses at the mean density of the gas's bounding box (the solve corrects it).
fn first_guess_h(p: &Particles, neighbours: f64) -> f64 {
    let pos = &p.all.pos[..p.n_gas];
    let (lo, hi) = pos.iter().fold((pos[0], pos[0]), |(lo, hi), x| (lo.inf(x), hi.sup(x)));
    let side = hi - lo;
    let scale = side.max().max(f64::MIN_POSITIVE);
    let volume = side.map(|s| s.max(1e-3 * scale)).product();
    let per_particle = volume / p.n_gas as f64;
    (3.0 * neighbours * per_particle / (4.0 * std::f64::consts::PI)).cbrt()
}

/// First smoothing lengths from the local gas density of the tree's nodes: for each of the
/// largest nodes holding at most `scale x neighbours` particles, its gas mass over the volume
/// of its particles' bounding box gives rho, and h = (3 N m / (4 pi rho))^(1/3) for its gas.
/// Two scales (2 and 16 neighbour counts) are tried, the finer where its node holds at least
/// half a neighbour count of gas; gas in no such node keeps `fallback`. In a halo whose
/// density spans decades this starts every particle within a small factor of its solution,
/// where one global guess sends the dense centre's first walks over far too many candidates.
fn first_guess_h_from_tree(tree: &Tree, p: &Particles, neighbours: f64, fallback: f64) -> Vec<f64> {
    let n_gas = p.n_gas;
    let mut h = vec![fallback; n_gas];
    let mut set = vec![false; n_gas];
    for scale in [2.0, 16.0] {
        let max_size = (scale * neighbours).ceil() as usize;
        for g in tree.groups(max_size) {
            let (node, box_) = (&tree.nodes[g.node as usize], &tree.search[g.node as usize]);
            let slots = node.start as usize..(node.start + node.count) as usize;
            let gas: Vec<usize> =
                tree.order[slots].iter().map(|&i| i as usize).filter(|&i| i < n_gas && !set[i]).collect();
            if (gas.len() as f64) < 0.5 * neighbours {
                continue;
            }
            let mass: f64 = gas.iter().map(|&i| p.all.mass[i]).sum();
            let side = box_.half.map(|x| 2.0 * x);
            let largest = side.iter().copied().fold(0.0, f64::max);
            // a flat or degenerate box counts as a cube slab no thinner than 1/10 of its side
            let volume: f64 = side.iter().map(|&x| x.max(0.1 * largest)).product();
            if !(volume > 0.0 && mass > 0.0) {
                continue;
            }
            let per_particle = volume / gas.len() as f64;
            let h_node = (3.0 * neighbours * per_particle / (4.0 * std::f64::consts::PI)).cbrt();
            for i in gas {
                h[i] = h_node;
                set[i] = true;
            }
        }
    }
    h
}

/// Largest relative density change of an ASPH re-shaping that the entropy rescaling takes as
/// the mean of its start- and end-position estimates (`Density::run`).
const LINEAR_RESHAPING: f64 = 0.25;

/// The density and smoothing-length stage.
pub struct Density {
    hydro: HydroConfig,
    /// The equation of state (its `eos`) and the on-demand predictions.
    predictor: GasPredictor,
    params: DensityParams,
    /// Neighbours found inside h over the last computation: (min, max, mean) for the log.
    pub last_neighbours: (u32, u32, f64),
    /// True with adaptive gas softening, which reads each particle's h of its last solve
    /// (`Gas::soft_h`, kept only then).
    keeps_soft_h: bool,
    /// The ghost exchanges of the solves on several ranks.
    ghost_books: GhostBooks,
}

impl Density {
    /// Stage with the settings of `cfg.hydro`.
    pub fn new(cfg: &Config) -> Self {
        let params = DensityParams {
            neighbours: cfg.hydro.neighbours_in_use(),
            tolerance: cfg.hydro.h_tolerance,
            max_iterations: cfg.hydro.h_max_iterations,
            period: None,
        };
        let predictor = GasPredictor::new(Eos::new(&cfg.hydro), 0.0);
        let keeps_soft_h = cfg.gravity.gas_softening == GasSoftening::Adaptive;
        let ghost_books = GhostBooks::default();
        Self { hydro: cfg.hydro.clone(), predictor, params, last_neighbours: (0, 0, 0.0), keeps_soft_h, ghost_books }
    }

    /// The stage with predicted u kept at or above the cooling floor `u_floor` [internal
    /// velocity^2].
    pub fn with_u_floor(mut self, u_floor: f64) -> Self {
        self.predictor.u_floor = u_floor;
        self
    }

    /// First call: give every SPH array its length and h a starting value (the ICs' own, else
    /// a local estimate from the tree); with ASPH every kernel starts as a sphere at tick `ti`.
    fn initialise(&self, p: &mut Particles, tree: &Tree, ti: u64) {
        let n = p.n_gas;
        let from_ics = p.gas.h.len() == n && p.gas.h.iter().all(|&h| h > 0.0 && h.is_finite());
        let guess = (!from_ics).then(|| {
            let fallback = first_guess_h(p, self.params.neighbours);
            if tree.len() == p.len() {
                first_guess_h_from_tree(tree, p, self.params.neighbours, fallback)
            } else {
                vec![fallback; n]
            }
        });
        p.gas.allocate_sph(n);
        if !self.keeps_soft_h {
            // only adaptive softening reads them (16 bytes per gas particle)
            p.gas.soft_h = vec![];
            p.gas.zeta = vec![];
        }
        if let Some(h) = guess {
            p.gas.h = h;
        }
        let g = &mut p.gas;
        if self.hydro.smoothing == Smoothing::Asph {
            for k in 0..3 {
                g.shape[k].iter_mut().for_each(|x| *x = 1.0);
            }
            g.shape_long.iter_mut().chain(g.shape_short.iter_mut()).for_each(|x| *x = 1.0);
            g.ti_shape.iter_mut().for_each(|t| *t = ti as f64);
        } else {
            g.drop_shapes();
        }
        let alpha0 = self.hydro.viscosity_alpha;
        p.gas.alpha.iter_mut().for_each(|a| *a = alpha0);
    }

    /// ASPH: bring the shapes of `targets` from their last tick to `ti` at the rates of their
    /// last density solve (explicit Euler over the step just ended), renormalised to unit
    /// determinant, limited to `hydro.asph_max_aspect`, moved the fraction
    /// `hydro.asph_ideal_weight` of the way to the ideal shape of the last solve's neighbours
    /// (`Shape::blended`), and with the principal lengths h l kept within
    /// `hydro.asph_min_length` and `asph_max_length` at the particle's current h
    /// (`Shape::bounded`). Returns the shapes before (by
    /// position in `targets`) and the relative density change the re-shaping gives at the
    /// positions of the step's start, the stored (f / rho) d rho / d shape : (new - old
    /// shape); None without ASPH.
    fn advance_shapes(
        &self,
        g: &mut crate::particles::gas::Gas,
        targets: &[usize],
        ti: u64,
        tl: &Timeline,
    ) -> Option<(Vec<Shape>, Vec<f64>)> {
        let before: Vec<Shape> = targets.iter().map(|&i| g.shapes().map(|s| s.of(i))).collect::<Option<_>>()?;
        let mut at_start = Vec::with_capacity(targets.len());
        for (&i, shape) in targets.iter().zip(&before) {
            let dt = (ti as f64 - g.ti_shape[i]) * tl.tick;
            let rate = from_components(g.shape_rate.each_ref().map(|v| v[i]));
            let (shortest, longest) = self.hydro.asph_length_bounds();
            let max_aspect = self.hydro.asph_max_aspect;
            let mut next = shape.advanced(&rate, dt, max_aspect);
            let w = self.hydro.asph_ideal_weight;
            if w > 0.0 {
                // zeros: no ideal shape yet (before the first solve) or none from those neighbours
                let ideal = from_components(g.shape_ideal.each_ref().map(|v| v[i]));
                if let Some(ideal) = Shape::normalised(&ideal, max_aspect) {
                    next = next.blended(&ideal, w, max_aspect);
                }
            }
            let next = next.bounded(shortest / g.h[i], longest / g.h[i]);
            let change = components(&(next.m - shape.m));
            at_start.push(contract(&g.shape_density_gradient.each_ref().map(|v| v[i]), &change));
            g.set_shape(i, &next);
            g.ti_shape[i] = ti as f64;
        }
        Some((before, at_start))
    }

    /// Cullen & Dehnen (2010) update of alpha for particle i, from its new density results,
    /// its previous div v, the time since its last update and its last signal velocity
    /// (CD10 eqs. 13, 14, 17, 18).
    fn cullen_dehnen(&self, d: &DensityAt, div_prev: f64, alpha: f64, v_sig: f64, dt: f64) -> f64 {
        let (a_max, a_min) = (self.hydro.viscosity_alpha, self.hydro.viscosity_alpha_min);
        if dt <= 0.0 {
            return alpha.clamp(a_min, a_max);
        }
        let ddiv_dt = (d.div_v - div_prev) / dt;
        let xi_num = (2.0 * (1.0 - d.r_sign).powi(4) * d.div_v).powi(2);
        let xi = if xi_num + d.shear2 > 0.0 { xi_num / (xi_num + d.shear2) } else { 0.0 };
        let a_src = xi * (-ddiv_dt).max(0.0);
        let h2a = d.h * d.h * a_src;
        let alpha_loc = a_max * h2a / (v_sig * v_sig + h2a);
        let next = if alpha < alpha_loc {
            alpha_loc
        } else {
            let tau = d.h / (2.0 * self.hydro.viscosity_decay * v_sig);
            alpha_loc + (alpha - alpha_loc) * (-dt / tau).exp()
        };
        next.clamp(a_min, a_max)
    }
}

impl Stage for Density {
    fn name(&self) -> &'static str {
        "density"
    }

    fn report(&self) -> Option<String> {
        let (lo, hi, mean) = self.last_neighbours;
        let ngb = (hi > 0).then(|| format!("neighbours inside h at the last step: {mean:.1} on average, {lo}..{hi}"));
        let ghosts = self.ghost_books.line("targets solved again with wider ghosts");
        match (ngb, ghosts) {
            (Some(a), Some(b)) => Some(format!("{a}; {b}")),
            (a, b) => a.or(b),
        }
    }

    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        let comm = crate::parallel::world();
        let n_gas = state.particles.n_gas;
        let n_gas_all = gas_on_all_ranks(comm, n_gas);
        if n_gas_all == 0 {
            return Ok(());
        }
        let first = !state.particles.gas.has_sph();
        if first {
            if (n_gas_all as f64) < 2.0 * self.params.neighbours {
                return Err(SimError::Usage(format!(
                    "hydro: {n_gas_all} gas particles cannot give every particle hydro.neighbours = {} neighbours; use at least {} gas particles, fewer neighbours, or hydro.solver = \"none\"",
                    self.params.neighbours,
                    (2.0 * self.params.neighbours).ceil()
                )));
            }
            if n_gas > 0 {
                self.initialise(&mut state.particles, &state.tree, ctx.ti_current);
            }
        }
        let targets = active_gas(ctx, n_gas);
        let on_ranks = comm.size() > 1;
        if !first {
            // their h as a starting guess and their A or u at this tick, on demand; with many
            // active every gas particle in parallel (the force loop predicts them all then)
            let (ti, tl) = (ctx.ti_current, ctx.timeline);
            if ctx.active.is_few_of(n_gas) {
                self.predictor.predict_list(&mut state.particles, &state.tree, targets.iter().copied(), ti, tl);
            } else {
                self.predictor.predict_all(&mut state.particles, &state.tree, ti, tl);
            }
        }
        let (previous_shapes, start_changes) = if first {
            (None, None)
        } else {
            self.advance_shapes(&mut state.particles.gas, targets, ctx.ti_current, ctx.timeline).unzip()
        };
        let mut params = self.params;
        params.period = state.periodic();
        gas_velocities(&state.vel_pred, state.particles.n_gas)?;
        let cd = self.hydro.viscosity == ViscosityKind::CullenDehnen;
        let ideal_shapes = self.hydro.asph_ideal_weight > 0.0;
        let results = if on_ranks {
            let previous_shapes = previous_shapes.as_deref();
            let opts = RankDensity {
                predictor: &self.predictor,
                previous_shapes,
                cullen_dehnen: cd,
                ideal_shapes,
                params: &params,
            };
            let books = &mut self.ghost_books;
            with_kernel!(self.hydro.kernel, K => density_on_ranks::<K>(comm, ctx, state, targets, &opts, books))?
        } else {
            let (p, predicted) = (&state.particles, &state.vel_pred[..n_gas]);
            let vel = if state.vel_pred_complete {
                Velocities::All(predicted)
            } else {
                let (ti, tl) = (ctx.ti_current, ctx.timeline);
                Velocities::Partly { predicted, known: &ctx.active.mask, particles: p, ti, tl }
            };
            let input = DensityInput {
                pos: &p.all.pos,
                vel,
                mass: &p.all.mass,
                n_gas,
                h_guess: &p.gas.h,
                div_prev: cd.then_some(&p.gas.div_v[..]),
                shapes: p.gas.shapes(),
                previous_shapes: previous_shapes.as_deref(),
                ideal_shapes,
                mean_mass: None,
            };
            with_kernel!(self.hydro.kernel, K => density_of::<K>(&input, &state.tree, targets, &params))?
        };
        let tl = ctx.timeline;
        let elapsed: Vec<f64> =
            targets.iter().map(|&i| tl.span(ctx.ti_current - state.particles.all.ti_begin[i])).collect();
        let g = &mut state.particles.gas;
        let mut stats = (u32::MAX, 0u32, 0.0f64);
        for (k, (&i, d)) in targets.iter().zip(&results).enumerate() {
            if cd {
                let v_sig =
                    if g.v_sig[i] > 0.0 { g.v_sig[i] } else { 2.0 * self.predictor.eos.sound_speed(d.rho, 1.0) };
                g.alpha[i] = self.cullen_dehnen(d, g.div_v[i], g.alpha[i], v_sig, elapsed[k]);
            }
            g.density[i] = d.rho;
            g.h[i] = d.h;
            if self.keeps_soft_h {
                g.soft_h[i] = d.h;
            }
            g.f_gradh[i] = d.f_gradh;
            g.div_v[i] = d.div_v;
            g.curl_v[i] = d.curl_v.norm();
            if g.has_shapes() {
                for (a, r) in g.shape_rate.iter_mut().zip(d.shape_rate) {
                    a[i] = r;
                }
                for (a, x) in g.shape_density_gradient.iter_mut().zip(d.shape_density_gradient) {
                    a[i] = x;
                }
                for (a, x) in g.shape_ideal.iter_mut().zip(d.ideal_shape) {
                    a[i] = x;
                }
            }
            stats = (stats.0.min(d.n_ngb), stats.1.max(d.n_ngb), stats.2 + d.n_ngb as f64);
        }
        self.last_neighbours = (stats.0, stats.1, stats.2 / results.len().max(1) as f64);
        if first {
            // the thermal variable from the initial u and the first density
            for i in 0..n_gas {
                g.thermal[i] = self.predictor.eos.thermal_of_u(g.u[i], g.density[i]);
            }
        }
        // ASPH: the part of the density's change that is the kernel's re-shaping is no
        // compression; A is rescaled so that u does not change with it (u = A rho^(gamma-1) /
        // (gamma - 1)), which keeps the total energy of the entropy formulations unchanged by
        // the shapes' evolution. The re-shaping's density change is taken as the mean of its
        // effect at the step's end positions (`shape_density_ratio`) and at its start ones
        // (the stored rate): the kicks' work is the trapezoid of the forces of the old and the
        // new shapes, and only the mean matches it to second order in the step. A change of
        // more than `LINEAR_RESHAPING` of the density (a jump toward the ideal shape) lies
        // beyond the start-position estimate's linear range and is taken at the current
        // positions alone; a ratio that is not positive (the first-order ratio broken down)
        // leaves A unchanged.
        if let (Some(start), true) =
            (&start_changes, self.predictor.eos.integrates_entropy && self.predictor.eos.kind == EosKind::Ideal)
        {
            let gm1 = self.predictor.eos.gamma - 1.0;
            for ((&i, d), &at_start) in targets.iter().zip(&results).zip(start) {
                if (d.shape_density_ratio != 1.0 || at_start != 0.0) && d.shape_density_ratio > 0.0 {
                    let at_end = 1.0 / d.shape_density_ratio - 1.0;
                    // the start estimate is linear: add the curvature it misses, read at the
                    // end positions as the exact change less its linear estimate there
                    let start = at_start + (at_end - d.shape_density_change_linear);
                    let mean = if at_start.abs() <= LINEAR_RESHAPING { 0.5 * (at_end + start) } else { at_end };
                    // A at this tick scales; the half-kicked value moves by the same amount,
                    // so that the closing kick (its rate unchanged) lands on the scaled A
                    let change = ((1.0 + mean).powf(-gm1) - 1.0) * g.entropy[i];
                    g.entropy[i] += change;
                    g.thermal[i] += change;
                }
            }
        }
        // the thermal state of the active particles at their new density, at this tick
        for &i in targets {
            g.ti_predicted[i] = ctx.ti_current as f64;
            if self.predictor.eos.integrates_entropy {
                let a = if first { g.thermal[i] } else { g.entropy[i] };
                g.u[i] = self.predictor.eos.u_from_entropy(a, g.density[i]);
                g.entropy[i] = a;
            } else {
                g.entropy[i] = self.predictor.eos.entropy_from_u(g.u[i], g.density[i]);
            }
        }
        // exact at this tick; raised to the step's bound at the opening kick (`HydroForce`)
        let g = &state.particles.gas;
        state.tree.update_h_gas_of(targets, |i| g.kernel_reach(i, g.h[i]));
        Ok(())
    }

    fn output_fields(&self, state: &State) -> Vec<FieldData<'static>> {
        let g = &state.particles.gas;
        if !g.has_sph() {
            return vec![];
        }
        let f = |name: &str, dims: Dims, desc: &str, v: &[f64]| FieldData {
            name: name.into(),
            ptype: 0,
            dims,
            description: desc.into(),
            values: Values::F64(v.to_vec().into()),
        };
        let pressure: Vec<f64> = (0..g.u.len()).map(|i| self.predictor.eos.pressure(g.density[i], g.u[i])).collect();
        let inv_time = Dims::new(-1, 0, 1);
        let mut out = vec![
            f("Pressure", Dims::PRESSURE, "Gas pressure P = (gamma - 1) rho u", &pressure),
            // A has fractional dimensions (pressure / density^gamma): no cgs factor applies
            f("Entropy", Dims::NONE, "Entropic function A = P / rho^gamma in internal units", &g.entropy),
            f("VelocityDivergence", inv_time, "SPH velocity divergence", &g.div_v),
            f("ViscosityParameter", Dims::NONE, "Artificial viscosity alpha (before the Balsara factor)", &g.alpha),
            f("GradHFactor", Dims::NONE, "Grad-h factor f = [1 + h/(3 rho) d rho/dh]^-1", &g.f_gradh),
        ];
        if let Some(shapes) = g.shapes() {
            let tensor: Vec<[f64; 6]> = (0..g.h.len()).map(|i| components(&(shapes.of(i).m / g.h[i]))).collect();
            out.push(FieldData {
                name: "SmoothingTensor".into(),
                ptype: 0,
                dims: Dims::new(-1, 0, 0),
                description: "ASPH smoothing tensor H (kernel support |H r| < 1), components xx, yy, zz, xy, xz, yz"
                    .into(),
                values: Values::Tensor(tensor.into()),
            });
        }
        out
    }
}

/// The rate of the thermal variable that makes a kick's heating match the work of the kick:
/// the heating was summed with the velocity v_f the force loop saw, but the kick changes the
/// kinetic energy at the kick's mean velocity v_mean, m (v_mean . a) tau. Booking the work
/// acceleration a_w's share at v_mean instead, du/dt += -(v_mean - v_f) . a_w, closes the
/// energy balance of the viscous (and, for u, pressure) work in every kick; the remainder is
/// first order in dt (it is why the plain kicks' energy error falls only linearly with the
/// Courant factor). Summed over pairs the correction equals that of the pairwise-symmetric
/// form, (1/2) sum_j m_j Pi_ij (dv_i - dv_j) . grad W_ij, because the heating is linear in the
/// velocities.
fn kick_heating_correction(eos: &Eos, work_acc: Vec3, rho: f64, v_mean: Vec3, v_force: Vec3) -> f64 {
    eos.thermal_rate_of_heating(-(v_mean - v_force).dot(&work_acc), rho)
}

/// The hydrodynamic force stage.
pub struct HydroForce {
    hydro: HydroConfig,
    /// The equation of state (its `eos`) and the on-demand predictions.
    predictor: GasPredictor,
    cfl: f64,
    eta_thermal: f64,
    eta_shape: f64,
    limiter: Option<u8>,
    /// Smallest neighbour bin of each gas particle at its last force computation.
    min_ngb_bin: Vec<u8>,
    /// Largest inactive-neighbour bin of each gas particle at its last force computation.
    max_ngb_bin: Vec<u8>,
    /// Courant steps (j, dt) that inactive gas particles j need because of an active neighbour
    /// this step (applied in `limit_bins`).
    wake_requests: Vec<(u32, f64)>,
    /// Per-step pair inputs of every gas particle, refilled in place: pressure (with the
    /// Jeans floor, if any), sound speed (of that pressure), and alpha times the Balsara factor.
    pressure: Vec<f64>,
    sound_speed: Vec<f64>,
    visc_alpha: Vec<f64>,
    /// The Jeans pressure floor (`jeans.action = "floor"`), and then the gas's own pressure for
    /// the thermal equations (empty without a floor: `pressure` serves both).
    floor: Option<PressureFloor>,
    gas_pressure: Vec<f64>,
    /// With a floor, per gas particle: the floor's du/dt at its last force computation, and
    /// the energy m int du/dt dt booked at its kicks (`Stage::booked_energy`).
    floor_rate: Vec<f64>,
    floor_energy: Vec<f64>,
    /// On several MPI ranks: this rank's gas and the other ranks' ghosts of the last force
    /// loop, for the limiter's search and its messages to the ghosts' owners.
    ghosts: Option<ExtendedGas>,
    /// The ghost exchanges of the force loops on several ranks.
    ghost_books: GhostBooks,
}

impl HydroForce {
    /// Stage with the settings of `cfg.hydro` and `cfg.timestep`.
    pub fn new(cfg: &Config) -> Self {
        let t = &cfg.timestep;
        Self {
            hydro: cfg.hydro.clone(),
            predictor: GasPredictor::new(Eos::new(&cfg.hydro), 0.0),
            cfl: t.cfl,
            eta_thermal: t.eta_thermal,
            eta_shape: t.eta_shape,
            limiter: t.limiter.then_some(t.limiter_bins),
            min_ngb_bin: vec![],
            max_ngb_bin: vec![],
            wake_requests: vec![],
            pressure: vec![],
            sound_speed: vec![],
            visc_alpha: vec![],
            floor: PressureFloor::of_config(cfg),
            gas_pressure: vec![],
            floor_rate: vec![],
            floor_energy: vec![],
            ghosts: None,
            ghost_books: GhostBooks::default(),
        }
    }

    /// The stage with predicted u kept at or above the cooling floor `u_floor` [internal
    /// velocity^2].
    pub fn with_u_floor(mut self, u_floor: f64) -> Self {
        self.predictor.u_floor = u_floor;
        self
    }

    /// Pressure, sound speed and viscosity coefficient (alpha times the Balsara factor) at the
    /// current tick of every gas particle in `only` (all gas when None), which the pair sums
    /// read for every neighbour; the other entries keep older values that the step never reads.
    fn fill_pair_inputs(&mut self, p: &Particles, only: Option<&[u32]>) {
        let (g, n_gas, eos, floor) = (&p.gas, p.n_gas, &self.predictor.eos, self.floor);
        let balsara_on = self.hydro.balsara;
        for v in [&mut self.pressure, &mut self.sound_speed, &mut self.visc_alpha] {
            v.resize(n_gas, 0.0);
        }
        if floor.is_some() {
            self.gas_pressure.resize(n_gas, 0.0);
        }
        let inputs = |i: usize| {
            let gas = eos.pressure(g.density[i], g.u[i]);
            let pr = floor.map_or(gas, |f| gas.max(f.pressure(g.density[i], g.kernel_thinnest(i, g.h[i]))));
            let c = eos.sound_speed(g.density[i], pr);
            let f = if balsara_on { balsara(g.div_v[i], g.curl_v[i], c, g.h[i]) } else { 1.0 };
            (pr, c, g.alpha[i] * f, gas)
        };
        let with_gas = floor.is_some();
        match only {
            Some(list) => {
                for &i in list {
                    let i = i as usize;
                    let gas;
                    (self.pressure[i], self.sound_speed[i], self.visc_alpha[i], gas) = inputs(i);
                    if with_gas {
                        self.gas_pressure[i] = gas;
                    }
                }
            }
            None if with_gas => self
                .pressure
                .par_iter_mut()
                .zip(self.sound_speed.par_iter_mut())
                .zip(self.visc_alpha.par_iter_mut())
                .zip(self.gas_pressure.par_iter_mut())
                .enumerate()
                .with_min_len(crate::math::PAR_MIN_LEN)
                .for_each(|(i, (((pr, c), visc), gas))| (*pr, *c, *visc, *gas) = inputs(i)),
            None => self
                .pressure
                .par_iter_mut()
                .zip(self.sound_speed.par_iter_mut())
                .zip(self.visc_alpha.par_iter_mut())
                .enumerate()
                .with_min_len(crate::math::PAR_MIN_LEN)
                .for_each(|(i, ((pr, c), visc))| (*pr, *c, *visc, _) = inputs(i)),
        }
    }

    /// Book the Jeans floor's work of the active gas over a half-kick: m du_floor tau.
    fn book_floor_work(&mut self, p: &Particles, active: &ActiveSet, tl: &Timeline) {
        if self.floor.is_none() || self.floor_rate.len() != p.n_gas {
            return;
        }
        self.floor_energy.resize(p.n_gas, 0.0);
        let (rate, all) = (&self.floor_rate, &p.all);
        let energy = &mut self.floor_energy;
        for &i in active.list.iter().filter(|&&i| i < p.n_gas) {
            energy[i] += all.mass[i] * rate[i] * 0.5 * tl.dt_of_bin(all.time_bin[i]);
        }
    }

    fn form(&self) -> PressureForm {
        match (self.hydro.formulation, self.hydro.symmetrization) {
            (Formulation::EntropyConservative, _) => PressureForm::GradH,
            (Formulation::Entropy, _) | (Formulation::Energy, Symmetrization::Arithmetic) => PressureForm::Arithmetic,
            (Formulation::Energy, Symmetrization::Geometric) => PressureForm::Geometric,
        }
    }

    /// The thermal variable's rate from the pair sums of particle i.
    fn thermal_rate(&self, r: &HydroRates, rho: f64) -> f64 {
        if self.predictor.eos.kind == EosKind::Isothermal {
            return 0.0;
        }
        let heating = r.du_visc + r.du_cond;
        if self.predictor.eos.integrates_entropy {
            self.predictor.eos.thermal_rate_of_heating(heating, rho)
        } else {
            r.du_adiabatic + heating
        }
    }

    /// u and A of the `active` gas particles at tick `ti` from their thermal variable
    /// (`gas_prediction::predicted_u_and_a`).
    fn set_predicted_thermal(eos: &Eos, p: &mut Particles, active: &ActiveSet, ti: u64, tl: &Timeline) {
        let all = &p.all;
        let g = &mut p.gas;
        let (thermal, rate, rho) = (&g.thermal, &g.thermal_rate, &g.density);
        active.for_each_mut2(&mut g.u, &mut g.entropy, |i, u, a| {
            let step = (all.ti_begin[i], all.time_bin[i]);
            (*u, *a) = predicted_u_and_a(eos, (thermal[i], rate[i]), step, rho[i], ti, tl);
        });
    }

    /// Shorten the step of inactive gas particle j so that it ends at the first tick after
    /// `ti` that bin `b` reaches, keeping its predicted velocity and thermal variable unchanged
    /// until then (Saitoh & Makino 2009 wake-up; the half-kicked values are shifted to the new
    /// step's midpoint).
    /// Returns the move of the step's midpoint [ticks] when the step changed.
    fn wake(eos: &Eos, p: &mut Particles, j: usize, b: u8, ti: u64, tl: &Timeline) -> Option<f64> {
        let (t_new, t_old) = (Timeline::ticks_of_bin(b), Timeline::ticks_of_bin(p.all.time_bin[j]));
        let ti_wake = (ti / t_new + 1) * t_new;
        let begin_old = p.all.ti_begin[j];
        if ti_wake >= begin_old + t_old {
            return None; // it ends by then anyway
        }
        let begin_new = ti_wake - t_new;
        let shift_ticks = (begin_new as f64 + 0.5 * t_new as f64) - (begin_old as f64 + 0.5 * t_old as f64);
        let shift = shift_ticks * tl.tick;
        let a = p.all.acc[j];
        p.all.vel[j] += a * shift;
        // The opening kick's work correction (already in the rate) was for a half step tau; the
        // step now opens with tau' = tau + shift, whose correction differs by -a . a_w shift / 2
        // (`kick_heating_correction` with v_mean moved by a shift / 2).
        let tau_old = 0.5 * t_old as f64 * tl.tick;
        let g = &mut p.gas;
        let d_rate = eos.thermal_rate_of_heating(-0.5 * a.dot(&g.work_acc(j)) * shift, g.density[j]);
        let rate = g.thermal_rate[j];
        // never below half its value, as in the kicks
        g.thermal[j] = (g.thermal[j] + rate * shift + d_rate * (tau_old + shift)).max(0.5 * g.thermal[j]);
        g.thermal_rate[j] = rate + d_rate;
        p.all.time_bin[j] = b;
        p.all.ti_begin[j] = begin_new;
        Some(shift_ticks)
    }
}

impl HydroForce {
    /// The Saitoh & Makino (2009) bin cap: every gas particle within h_i of an active particle
    /// i may sit at most `limit` bins above i's new bin; `lower(j, b)` records the caps.
    /// `(limit, b_active_max)`: the cap and the largest new bin of the active gas (of every
    /// rank). With `ghosts` (several ranks) the search runs over this rank's gas and the
    /// ghosts, and every ghost within h_i is capped (its owner knows whether it needs it).
    fn bin_caps(
        &self,
        ctx: &StepCtx,
        state: &State,
        (limit, b_active_max): (u8, u8),
        ghosts: Option<&ExtendedGas>,
        lower: &mut dyn FnMut(usize, u8),
    ) {
        let n_gas = state.particles.n_gas;
        let active = active_gas(ctx, n_gas);
        let p = &state.particles;
        // Only two kinds of active particle i can have a neighbour j within h_i too far above
        // its new bin b_i: one with an inactive neighbour (seen by the force loop) above
        // b_i + limit, and one with b_i + limit below the largest new bin of the active gas
        // (which an active neighbour may have). The others need no search.
        let targets: Vec<usize> = active
            .iter()
            .copied()
            .filter(|&i| {
                let cap = p.all.time_bin[i].saturating_add(limit);
                cap < b_active_max || self.max_ngb_bin.get(i).is_some_and(|&b| b > cap)
            })
            .collect();
        let period = state.periodic();
        // the search runs over the extended set's indices k (this rank's particle `of(k)`, a
        // ghost from n_gas on) on several ranks, over this rank's gas otherwise
        let (tree, pos, n_searched) = match ghosts {
            Some(ext) => (&ext.tree, &ext.pos[..], ext.len()),
            None => (&state.tree, &p.all.pos[..], n_gas),
        };
        let of = |k: usize| ghosts.map_or(k, |e| e.particle_index(k));
        let searching = match ghosts {
            Some(ext) => ext.ext_indices(&targets),
            None => targets,
        };
        // the ball around each kernel (with ASPH a superset of the ellipsoid: more caps, never fewer)
        let reach = |k: usize| p.gas.kernel_reach(of(k), p.gas.h[of(k)]);
        // every (neighbour within h_i, largest bin it may have) pair of the searching particles,
        // from one walk per group of them
        let groups = Groups::new(tree, pos, &searching, |k| GROUP_EXTENT * reach(k));
        let found = groups.map(GroupCandidates::default, |gc, g, _: &mut [()]| {
            tree.gather_box(groups.bounding_box(g), groups.largest(g, reach), false, n_searched, period, gc);
            let mut pairs = Vec::new();
            for k in groups.particles(g) {
                let (cap, h2) = (p.all.time_bin[of(k)].saturating_add(limit), reach(k) * reach(k));
                gc.within(
                    gc.relative(pos[k]),
                    |_| h2,
                    |m, _, _| {
                        let j = of(gc.index(m) as usize);
                        // a ghost's bin is its owner's to compare
                        if j >= n_gas || p.all.time_bin[j] > cap {
                            pairs.push((j as u32, cap));
                        }
                    },
                );
            }
            Ok::<_, std::convert::Infallible>(pairs)
        });
        let Ok((_, pairs)) = found;
        for &(j, b) in pairs.iter().flatten() {
            lower(j as usize, b);
        }
    }
}

impl Stage for HydroForce {
    fn name(&self) -> &'static str {
        "hydro"
    }

    fn report(&self) -> Option<String> {
        self.ghost_books.line("wake-ups and bin caps sent to the ghosts' owners")
    }

    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        let comm = crate::parallel::world();
        let n_gas = state.particles.n_gas;
        self.ghosts = None;
        if gas_on_all_ranks(comm, n_gas) == 0 {
            return Ok(());
        }
        let on_ranks = comm.size() > 1;
        let targets = active_gas(ctx, n_gas);
        // with few active particles only the force loop's candidates are read: they alone are
        // predicted to this tick and get their pair inputs; on several ranks the candidates
        // are those of every rank's targets (this rank's gas they reach)
        let sparse = !on_ranks && ctx.active.is_few_of(n_gas);
        let period = state.periodic();
        let (ti, tl) = (ctx.ti_current, ctx.timeline);
        let p = &state.particles;
        let reach = |i: usize| p.gas.kernel_reach(i, p.gas.h[i]);
        let plan = on_ranks.then(|| force_plan(comm, &state.tree, p, targets, period));
        let candidates = match &plan {
            Some(plan) => Some(plan.needed()),
            None => sparse.then(|| force_loop_candidates(&state.tree, &p.all.pos, n_gas, reach, targets, period)),
        };
        match &candidates {
            Some(list) => predict_rows(&self.predictor, ctx, state, list),
            // the same test made `State::predict_active_velocities` predict every velocity
            None => self.predictor.predict_all(&mut state.particles, &state.tree, ti, tl),
        }
        let vel = gas_velocities(&state.vel_pred, state.particles.n_gas)?;
        let p = &state.particles;
        let g = &p.gas;
        self.fill_pair_inputs(p, candidates.as_deref());
        let (pressure, c, visc) = (&self.pressure, &self.sound_speed, &self.visc_alpha);
        let gas_pressure = if self.floor.is_some() { &self.gas_pressure } else { &self.pressure };
        // the limiter looks at inactive neighbours only (active ones get new bins now): their
        // smallest bin bounds the new one (`vote_dt`), their largest says who caps (`bin_caps`)
        let (bins, active): (&[u8], &[bool]) =
            if self.limiter.is_some() { (&p.all.time_bin[..n_gas], &ctx.active.mask[..n_gas]) } else { (&[], &[]) };
        let cfl = if self.limiter.is_some() { self.cfl } else { 0.0 };
        let tl = ctx.timeline;
        let bin_dt: Vec<f64> = (0..=tl.max_bin).map(|b| tl.dt_of_bin(b)).collect();
        let s = GasState {
            pos: &p.all.pos,
            vel,
            mass: &p.all.mass,
            rho: &g.density,
            h: &g.h,
            pressure,
            gas_pressure,
            f_gradh: &g.f_gradh,
            u: &g.u,
            sound_speed: c,
            visc_alpha: visc,
            time_bin: bins,
            active,
            bin_dt: &bin_dt,
            conduction_alpha: self.hydro.conduction_alpha,
            form: self.form(),
            viscosity: self.hydro.viscosity_form_in_use(),
            period: state.periodic(),
            shapes: g.shapes(),
        };
        let (rates, wake) = if let Some(plan) = plan {
            let ext =
                plan.exchange(comm, state.tree.leaf_size, Fields { force: true, asph: s.shapes.is_some() }, |i| {
                    force_row(&s, i)
                });
            let on_ext = extended_state(&ext, &s);
            let at = ext.ext_indices(targets);
            let (rates, wake) =
                with_kernel!(self.hydro.kernel, K => hydro_rates_and_wake::<K>(&on_ext, &ext.tree, &at, cfl));
            self.ghost_books.add_loop(&ext);
            let wake = wake.into_iter().map(|(k, dt)| (ext.particle_index(k as usize) as u32, dt)).collect();
            self.ghosts = Some(ext);
            (rates, wake)
        } else {
            with_kernel!(self.hydro.kernel, K => hydro_rates_and_wake::<K>(&s, &state.tree, targets, cfl))
        };
        // the wake-ups of ghosts (indices from n_gas on) go to their owners in `limit_bins`
        self.wake_requests = wake;
        self.min_ngb_bin.resize(n_gas, u8::MAX);
        self.max_ngb_bin.resize(n_gas, 0);
        if self.floor.is_some() {
            self.floor_rate.resize(n_gas, 0.0);
        }
        let p = &mut state.particles;
        for (&i, r) in targets.iter().zip(&rates) {
            p.all.acc[i] += r.acc;
            p.gas.set_work_acc(i, if self.predictor.eos.integrates_entropy { r.acc_visc } else { r.acc });
            p.gas.thermal_rate[i] = self.thermal_rate(r, p.gas.density[i]);
            p.gas.v_sig[i] = r.v_sig;
            if self.floor.is_some() {
                self.floor_rate[i] = r.du_floor;
            }
            self.min_ngb_bin[i] = r.min_ngb_bin;
            self.max_ngb_bin[i] = r.max_ngb_bin;
        }
        Ok(())
    }

    fn vote_dt(&self, ctx: &StepCtx, state: &State, votes: &mut DtVotes) {
        let g = &state.particles.gas;
        let n_gas = state.particles.n_gas;
        if n_gas == 0 || !g.has_sph() {
            return;
        }
        let active = &ctx.active.list;
        let cfl = self.cfl;
        // the Courant length: h, or with ASPH the kernel's thinnest extent
        let courant = |i: usize| cfl * g.kernel_thinnest(i, g.h[i]) / g.v_sig[i];
        votes.vote_each(active, "cfl", |i| if i < n_gas { courant(i) } else { f64::INFINITY });
        // a falling thermal variable may not lose more than a fraction eta_thermal per step;
        // the vote never goes below a tenth of the Courant step, where the kick's floor (half
        // the value) takes over (cold gas next to hot gas in the symmetrised energy equation)
        let eta = self.eta_thermal;
        let thermal = |i: usize| match (g.thermal.get(i), g.thermal_rate.get(i)) {
            (Some(&x), Some(&r)) if r < 0.0 => (eta * x / -r).max(0.1 * courant(i)),
            _ => f64::INFINITY,
        };
        votes.vote_each(active, "thermal", thermal);
        if g.has_shapes() {
            // the re-shaping's energy correction is exact to first order in the shape's change
            let shape = |i: usize| {
                let rate = g.shape_rate.each_ref().map(|v| v.get(i).copied().unwrap_or(0.0));
                let norm = from_components(rate).norm();
                if norm > 0.0 {
                    self.eta_shape / norm
                } else {
                    f64::INFINITY
                }
            };
            votes.vote_each(active, "shape", |i| if i < n_gas { shape(i) } else { f64::INFINITY });
        }
        if let Some(bins) = self.limiter {
            let tl = ctx.timeline;
            let limit = |i: usize| match self.min_ngb_bin.get(i) {
                Some(&b) if i < n_gas && b != u8::MAX => tl.dt_of_bin(b.saturating_add(bins).min(tl.max_bin)),
                _ => f64::INFINITY,
            };
            votes.vote_each(active, "limiter", limit);
        }
    }

    fn limit_bins(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        let Some(limit) = self.limiter else { return Ok(()) };
        let n_gas = state.particles.n_gas;
        // on several ranks every rank goes on when any has gas (the force loop kept its ghosts)
        let ghosts = self.ghosts.take();
        let comm = crate::parallel::world();
        if (comm.size() == 1 && n_gas == 0) || (comm.size() > 1 && ghosts.is_none()) {
            return Ok(());
        }
        let targets = active_gas(ctx, n_gas);
        let p = &state.particles;
        let bins = &p.all.time_bin[..n_gas];
        // the largest bin of all gas and of the active gas (every rank's on several)
        let mut b_max =
            [bins.par_iter().copied().max().unwrap_or(0), targets.iter().map(|&i| bins[i]).max().unwrap_or(0)]
                .map(f64::from);
        if comm.size() > 1 {
            comm.max_f64(&mut b_max);
        }
        let [b_max, b_active_max] = b_max.map(|b| b as u8);
        let b_min_active = targets.iter().map(|&i| bins[i]).min().unwrap_or(u8::MAX);
        let tl = ctx.timeline;
        // (gas particle, largest bin it may have) from the wake-ups and the bin caps; those of
        // ghosts (extended indices from n_gas on) for their owners
        let mut caps: Vec<(u32, u8)> = Vec::new();
        let mut ghost_caps: Vec<(u32, u8)> = Vec::new();
        // signal-velocity wake-up: an approaching active neighbour shortens j's Courant step
        for &(j, dt) in &self.wake_requests {
            let b = tl.bin_for_dt(dt).unwrap_or(0);
            if (j as usize) >= n_gas {
                ghost_caps.push((j, b));
            } else if b < bins[j as usize] {
                caps.push((j, b));
            }
        }
        if b_max > b_min_active.saturating_add(limit) {
            let (known, unknown) = (&mut caps, &mut ghost_caps);
            let mut lower =
                |j: usize, b: u8| if j < n_gas { known.push((j as u32, b)) } else { unknown.push((j as u32, b)) };
            self.bin_caps(ctx, state, (limit, b_active_max), ghosts.as_ref(), &mut lower);
        }
        if let Some(ext) = &ghosts {
            self.ghost_books.redone += ghost_caps.len() as u64;
            caps.extend(ext.to_owners(comm, &ghost_caps));
        }
        // each particle's smallest cap, in index order
        caps.par_sort_unstable();
        caps.dedup_by_key(|c| c.0);
        let ti = ctx.ti_current;
        let (p, woken) = (&mut state.particles, &mut state.woken);
        for &(j, b) in &caps {
            let j = j as usize;
            if b >= p.all.time_bin[j] {
                continue;
            }
            if ctx.active.mask[j] {
                p.all.time_bin[j] = b; // a smaller bin always divides the current tick
            } else if let Some(shift) = Self::wake(&self.predictor.eos, p, j, b, ti, ctx.timeline) {
                woken.push((j, shift));
            }
        }
        Ok(())
    }

    fn half_kick(&mut self, state: &mut State, active: &ActiveSet, tl: &Timeline, ti: u64, opening: bool) {
        let n_gas = state.particles.n_gas;
        self.book_floor_work(&state.particles, active, tl);
        if opening && state.particles.gas.has_sph() {
            // the tree's kernel radii of the active gas: their bounds over the new steps
            let p = &state.particles;
            state.tree.update_h_gas_of(active.below(n_gas), |i| kernel_radius_bound(p, i, tl));
        }
        let p = &mut state.particles;
        if n_gas == 0 || !p.gas.has_sph() || self.predictor.eos.kind == EosKind::Isothermal {
            return;
        }
        let (all, g, eos) = (&p.all, &mut p.gas, &self.predictor.eos);
        // the force loop's velocities, still those of this tick (kicks follow the forces);
        // without them (no force computed yet) the kick books the plain rate
        let v_force = state.vel_pred.get(..n_gas);
        let (wx, wy, wz, rho) = (&g.work_acc_x, &g.work_acc_y, &g.work_acc_z, &g.density);
        active.for_each_mut2(&mut g.thermal, &mut g.thermal_rate, |i, x, r| {
            // the kick just moved v by a tau: its mean velocity over the kick is v - a tau / 2
            let tau = 0.5 * tl.dt_of_bin(all.time_bin[i]);
            let v_mean = all.vel[i] - all.acc[i] * (0.5 * tau);
            let w = Vec3::new(wx[i], wy[i], wz[i]);
            let rate = *r + v_force.map_or(0.0, |v| kick_heating_correction(eos, w, rho[i], v_mean, v[i]));
            // never below half its value in one kick: conduction or the P dV term of a
            // violent compression cannot make A or u negative
            *x = (*x + rate * tau).max(0.5 * *x);
            if opening {
                // the step's rate includes the opening kick's share, so that the prediction
                // from the half-kicked value returns the value at the step's start
                *r = rate;
            }
        });
        if opening {
            Self::set_predicted_thermal(&self.predictor.eos, p, active, ti, tl);
        }
    }

    fn synchronise(&mut self, state: &mut State, tl: &Timeline, ti: u64) {
        self.predictor.predict_all(&mut state.particles, &state.tree, ti, tl);
    }

    fn output_fields(&self, state: &State) -> Vec<FieldData<'static>> {
        let p = &state.particles;
        let bins: Vec<u64> = p.all.time_bin[..p.n_gas].iter().map(|&b| b as u64).collect();
        vec![FieldData {
            name: "TimeBin".into(),
            ptype: 0,
            dims: Dims::NONE,
            description: "Time bin: the step is 2^bin ticks of the integer timeline".into(),
            values: Values::U64(bins.into()),
        }]
    }

    fn booked_energy(&self, _state: &State) -> f64 {
        crate::math::ordered_sum(self.floor_energy.len(), |i| self.floor_energy[i])
    }

    fn diagnostics_columns(&self) -> Vec<&'static str> {
        if self.floor.is_some() {
            vec!["e_floor"]
        } else {
            vec![]
        }
    }

    fn diagnostics(&mut self, state: &State) -> (Vec<f64>, Vec<String>) {
        if self.floor.is_some() {
            (vec![self.booked_energy(state)], vec![])
        } else {
            (vec![], vec![])
        }
    }

    fn save(&self, _state: &State) -> crate::pipeline::StageArrays {
        if self.floor.is_none() {
            return vec![];
        }
        vec![("floor_rate".into(), self.floor_rate.clone()), ("floor_energy".into(), self.floor_energy.clone())]
    }

    fn restore(&mut self, arrays: crate::pipeline::StageArrays, _state: &mut State) -> Result<()> {
        let slots = &mut [("floor_rate", &mut self.floor_rate), ("floor_energy", &mut self.floor_energy)];
        crate::pipeline::restore_named(arrays, slots);
        Ok(())
    }

    fn travelling_arrays(&mut self) -> Vec<(&'static str, Per, &mut Vec<f64>)> {
        // min/max_ngb_bin are read only for the particles whose force computation set them
        vec![("floor_rate", Per::Gas, &mut self.floor_rate), ("floor_energy", Per::Gas, &mut self.floor_energy)]
    }

    fn permute(&mut self, perm: &[usize]) {
        // gas-only arrays: the gas keeps the first indices, so its permutation is perm's start
        for v in [&mut self.floor_rate, &mut self.floor_energy] {
            crate::particles::permute_vec(v, &perm[..v.len()]);
        }
        for bins in [&mut self.min_ngb_bin, &mut self.max_ngb_bin] {
            crate::particles::permute_vec(bins, &perm[..bins.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Boundary, GravitySolver};
    use crate::kernel::CubicSpline;
    use crate::pipeline::ActiveSet;

    /// Kinetic energy plus the integrated thermal variable (u in the energy formulation) of the
    /// gas, both as the kicks leave them.
    fn kinetic_plus_thermal(p: &Particles) -> f64 {
        (0..p.n_gas).map(|i| p.all.mass[i] * (0.5 * p.all.vel[i].norm_squared() + p.gas.thermal[i])).sum()
    }

    /// A periodic unit lattice of `n_side`^3 gas particles with pseudo-random velocities (so
    /// viscosity acts everywhere), and its box.
    fn stirred_lattice(n_side: usize) -> (Particles, Vec3) {
        let ic = crate::ic::hydro::uniform_box(&crate::ic::hydro::Tile::lattice(1), n_side, 1.0, 1.0, 1.0).unwrap();
        let mut p = ic.particles;
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
        for k in 0..p.len() {
            p.all.vel[k] = Vec3::new(f(k, 0.31), f(k, 0.47), f(k, 0.83));
        }
        (p, ic.box_size)
    }

    /// One closing and one opening half-kick of a periodic lattice with random velocities
    /// (so viscosity acts everywhere), at rates from one force computation and with no drift
    /// between: in the energy formulation the kicks book as heat exactly the kinetic energy the
    /// hydro forces add or remove, so K + U is unchanged to round-off, although the kicks change
    /// K by a few per cent. Heating at the force loop's velocity alone misses by O(a tau)^2.
    #[test]
    fn kicks_book_the_work_of_the_hydro_forces_as_heat() {
        use crate::integrate::kick_drift::half_kick;
        let (p, box_size) = stirred_lattice(8);
        let n = p.len();
        let mut cfg = Config::default();
        cfg.run.boundary = Boundary::Periodic;
        cfg.gravity.solver = GravitySolver::None;
        cfg.hydro.formulation = Formulation::Energy;
        let mut state = State::new(p, Boundary::Periodic, box_size);
        let units = cfg.units.units();
        let timeline = Timeline::new(0.0, 1.0, 0.05).unwrap();
        state.predict_velocities(0, &timeline);
        let active = ActiveSet::all(n);
        let ctx =
            StepCtx { time: 0.0, ti_current: 0, units: &units, config: &cfg, active: &active, timeline: &timeline };
        let mut tree = crate::tree::stage::TreeStage::new(&cfg.tree, &cfg.gravity);
        let (mut density, mut force) = (Density::new(&cfg), HydroForce::new(&cfg));
        tree.run(&ctx, &mut state).unwrap();
        density.run(&ctx, &mut state).unwrap();
        state.tree.update_h_gas(&state.particles.gas.h);
        force.run(&ctx, &mut state).unwrap();
        let bin = timeline.max_bin;
        state.particles.all.time_bin.iter_mut().for_each(|b| *b = bin);
        let e0 = kinetic_plus_thermal(&state.particles);
        let k0: f64 =
            (0..n).map(|i| 0.5 * state.particles.all.mass[i] * state.particles.all.vel[i].norm_squared()).sum();
        for opening in [false, true] {
            half_kick(&mut state.particles, &active, &timeline);
            force.half_kick(&mut state, &active, &timeline, 0, opening);
        }
        let e1 = kinetic_plus_thermal(&state.particles);
        let k1: f64 =
            (0..n).map(|i| 0.5 * state.particles.all.mass[i] * state.particles.all.vel[i].norm_squared()).sum();
        println!("K {k0:.6e} -> {k1:.6e}, K + U {e0:.12e} -> {e1:.12e}");
        assert!((k1 - k0).abs() > 0.01 * k0, "the kicks must do work: K {k0} -> {k1}");
        assert!((e1 - e0).abs() < 1e-12 * e0, "K + U changed by {:.3e}", e1 - e0);
    }

    /// With few active particles the force stage fills the pair inputs of the force loop's
    /// candidates only; every other entry is NaN here, so a read of one would show. The rates
    /// equal those from inputs filled for every particle, bit for bit.
    #[test]
    fn pair_inputs_of_the_candidates_alone_give_the_same_forces() {
        let (mut p, box_size) = stirred_lattice(12);
        for k in 0..p.len() {
            p.gas.u[k] *= 1.0 + 0.5 * (((k as f64 + 0.5) * 0.61).fract() - 0.5);
        }
        let n = p.len();
        let mut cfg = Config::default();
        cfg.run.boundary = Boundary::Periodic;
        cfg.gravity.solver = GravitySolver::None;
        let mut state = State::new(p, Boundary::Periodic, box_size);
        let units = cfg.units.units();
        let timeline = Timeline::new(0.0, 1.0, 0.05).unwrap();
        state.predict_velocities(0, &timeline);
        let all = ActiveSet::all(n);
        let ctx = |a| StepCtx { time: 0.0, ti_current: 0, units: &units, config: &cfg, active: a, timeline: &timeline };
        let mut tree = crate::tree::stage::TreeStage::new(&cfg.tree, &cfg.gravity);
        let (mut density, mut force) = (Density::new(&cfg), HydroForce::new(&cfg));
        tree.run(&ctx(&all), &mut state).unwrap();
        density.run(&ctx(&all), &mut state).unwrap();
        let mut few = ActiveSet::default();
        few.set(n, (0..n).step_by(53).collect());
        assert!(8 * few.len() < n, "the sparse path needs fewer than n / 8 active");
        // the reference: every particle's inputs, then the loop for the few
        force.fill_pair_inputs(&state.particles, None);
        let g = &state.particles.gas;
        let bin_dt: Vec<f64> = (0..=timeline.max_bin).map(|b| timeline.dt_of_bin(b)).collect();
        let s = GasState {
            pos: &state.particles.all.pos,
            vel: &state.vel_pred,
            mass: &state.particles.all.mass,
            rho: &g.density,
            h: &g.h,
            pressure: &force.pressure,
            gas_pressure: &force.pressure,
            f_gradh: &g.f_gradh,
            u: &g.u,
            sound_speed: &force.sound_speed,
            visc_alpha: &force.visc_alpha,
            time_bin: &state.particles.all.time_bin[..n],
            active: &few.mask[..n],
            bin_dt: &bin_dt,
            conduction_alpha: cfg.hydro.conduction_alpha,
            form: force.form(),
            viscosity: cfg.hydro.viscosity_form_in_use(),
            period: state.periodic(),
            shapes: None,
        };
        let (reference, _) = hydro_rates_and_wake::<CubicSpline>(&s, &state.tree, &few.list, force.cfl);
        // the stage's own sparse path, with every input poisoned first
        for v in [&mut force.pressure, &mut force.sound_speed, &mut force.visc_alpha] {
            v.iter_mut().for_each(|x| *x = f64::NAN);
        }
        for &i in &few.list {
            state.particles.all.acc[i] = Vec3::zeros();
        }
        force.run(&ctx(&few), &mut state).unwrap();
        for (&i, r) in few.list.iter().zip(&reference) {
            assert_eq!(state.particles.all.acc[i], r.acc, "particle {i}");
            assert_eq!(state.particles.gas.thermal_rate[i], force.thermal_rate(r, state.particles.gas.density[i]));
        }
    }

    /// In a halo whose density spans decades, the tree's local estimate starts over 90% of the
    /// gas within a factor 2 of its converged smoothing length and all of it within 15, where
    /// the global guess is off by more than ten times as much in the centre.
    #[test]
    fn tree_first_guess_is_close_to_the_solution() {
        let (mut p, _) = crate::ic::cooling_halo::make(&crate::ic::cooling_halo::CoolingHaloParams {
            n: 20_000,
            ..Default::default()
        })
        .unwrap();
        let n = p.len();
        p.gas.h.clear(); // as from a file without SmoothingLength
        let cfg = Config::default();
        let mut state = State::new(p, Boundary::Vacuum, Vec3::zeros());
        let units = cfg.units.units();
        let timeline = Timeline::new(0.0, 1.0, 0.05).unwrap();
        state.predict_velocities(0, &timeline);
        let all = ActiveSet::all(n);
        let ctx = StepCtx { time: 0.0, ti_current: 0, units: &units, config: &cfg, active: &all, timeline: &timeline };
        crate::tree::stage::TreeStage::new(&cfg.tree, &cfg.gravity).run(&ctx, &mut state).unwrap();
        let nb = cfg.hydro.neighbours_in_use();
        let global = first_guess_h(&state.particles, nb);
        let guess = first_guess_h_from_tree(&state.tree, &state.particles, nb, global);
        Density::new(&cfg).run(&ctx, &mut state).unwrap();
        let h = &state.particles.gas.h;
        let off = |x: f64, i: usize| (x / h[i]).max(h[i] / x);
        let within = |f: &dyn Fn(usize) -> f64, k: f64| (0..n).filter(|&i| off(f(i), i) < k).count() as f64 / n as f64;
        let worst = |f: &dyn Fn(usize) -> f64| (0..n).map(|i| off(f(i), i)).fold(0.0, f64::max);
        let (tree2, global2) = (within(&|i| guess[i], 2.0), within(&|_| global, 2.0));
        let (tree_worst, global_worst) = (worst(&|i| guess[i]), worst(&|_| global));
        println!("within 2x: tree {tree2:.3}, global {global2:.3}; worst factor: tree {tree_worst:.2}, global {global_worst:.2}");
        // measured: within 2x 0.936 (global 0.690), worst 9.5 (global 229)
        assert!(tree2 > 0.9, "tree guess within 2x for {tree2:.3}");
        assert!(tree_worst < 15.0, "tree guess off by {tree_worst:.2} somewhere");
        assert!(global_worst > 10.0 * tree_worst, "the global guess is not far anywhere: the test shows nothing");
    }

    fn cd_stage() -> Density {
        let mut cfg = Config::default();
        cfg.hydro.viscosity = ViscosityKind::CullenDehnen;
        cfg.hydro.viscosity_alpha = 2.0;
        cfg.hydro.viscosity_alpha_min = 0.05;
        Density::new(&cfg)
    }

    /// Cullen & Dehnen (2010): a strengthening compression (d(div v)/dt < 0, no shear, R = -1)
    /// raises alpha at once to alpha_max h^2 A / (v_sig^2 + h^2 A) (eq. 14); without a source
    /// alpha decays exponentially on tau = h / (2 l v_sig) (eq. 13) to alpha_min.
    #[test]
    fn cullen_dehnen_rises_in_shocks_and_decays_elsewhere() {
        let s = cd_stage();
        let d = DensityAt { h: 0.1, div_v: -20.0, r_sign: -1.0, shear2: 0.0, ..DensityAt::default() };
        // div v went from -10 to -20 in 0.01: A = xi * 1000 with xi = 1
        let a = s.cullen_dehnen(&d, -10.0, 0.05, 1.0, 0.01);
        let h2a = 0.01 * 1000.0;
        assert!((a - 2.0 * h2a / (1.0 + h2a)).abs() < 1e-12, "alpha = {a}");
        // pure shear: xi -> 0, no source; decay from 1.5 over one tau
        let d = DensityAt { h: 0.1, div_v: 0.0, r_sign: 1.0, shear2: 100.0, ..DensityAt::default() };
        let tau = 0.1 / (2.0 * 0.05 * 1.0);
        let a = s.cullen_dehnen(&d, 0.0, 1.5, 1.0, tau);
        assert!((a - 1.5 * (-1f64).exp()).abs() < 1e-12, "alpha = {a}");
        // never below alpha_min
        let a = s.cullen_dehnen(&d, 0.0, 0.06, 1.0, 100.0 * tau);
        assert_eq!(a, 0.05);
    }

    /// A compressive but weakening flow (d(div v)/dt > 0) gives no source either.
    #[test]
    fn cullen_dehnen_ignores_relaxing_compression() {
        let s = cd_stage();
        let d = DensityAt { h: 0.1, div_v: -5.0, r_sign: -1.0, shear2: 0.0, ..DensityAt::default() };
        let a = s.cullen_dehnen(&d, -10.0, 1.0, 1.0, 1e-6);
        assert!(a < 1.0 && a > 0.99, "alpha = {a}");
    }
}
