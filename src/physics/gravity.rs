//! Self-gravity with the spline softening of GADGET-2: by the octree (monopole + quadrupole,
//! relative or geometric opening) or by direct summation over all pairs.
//!
//! Direct summation is the exact twin against which the tree is tested and the solver for
//! small N. Each active particle gathers its own force (it writes only its own acceleration),
//! so the result is the same for any thread count. A pair is softened with the larger of the
//! two softening lengths, which keeps forces symmetric, in both solvers; with adaptive gas
//! softening (`gravity.gas_softening = "adaptive"`) each gas particle's support is its SPH
//! kernel support, a pair takes the mean of its two kernels, and the gas feels the correction
//! force of `physics::adaptive_softening`.

use crate::config::{Config, GasSoftening, GravityConfig, GravitySolver, KernelKind, OpeningCriterion};
use crate::error::{Result, SimError};
use crate::kernel::softening::{spline_support, SPLINE_PER_PLUMMER};
use crate::kernel::with_kernel;
use crate::math::{ordered_sum, Vec3};
use crate::parallel::gravity::import_essential;
use crate::parallel::Comm;
use crate::particles::{permute_vec, N_TYPES};
use crate::physics::adaptive_softening::{corrections, zeta_of, SofteningGas};
use crate::pipeline::{DtVotes, Per, Stage, StageArrays, State, StepCtx};
use crate::tree::essential::{Essential, TargetDomain, COVER_PARTICLES};
use crate::tree::inherited::GroupInputs;
use crate::tree::walk::{pair_kernels, GravityAt, Opening};
use rayon::prelude::*;

/// Softened acceleration, potential and (with `mean`) d pot / d h_i at particle `i` from every
/// other particle, by direct summation (`g` the gravitational constant, `h` the spline
/// supports; pairs as in `tree::walk::pair_kernels`).
pub fn direct_gravity(pos: &[Vec3], mass: &[f64], h: &[f64], g: f64, i: usize, mean: bool) -> GravityAt {
    let xi = pos[i];
    let mut out = GravityAt::default();
    for j in (0..pos.len()).filter(|&j| j != i) {
        let d = xi - pos[j];
        let (gk, phi, dphi) = pair_kernels(mean, d.norm(), h[i], h[j]);
        out.acc -= d * (mass[j] * gk);
        out.pot += mass[j] * phi;
        out.dpot_dh += mass[j] * dphi;
        out.particles += 1;
    }
    out.acc *= g;
    out.pot *= g;
    out.dpot_dh *= g;
    out
}

/// `direct_gravity` with every pair softened by the larger support: (acceleration, potential).
pub fn direct_acc_pot(pos: &[Vec3], mass: &[f64], h: &[f64], g: f64, i: usize) -> (Vec3, f64) {
    let r = direct_gravity(pos, mass, h, g, i, false);
    (r.acc, r.pot)
}

/// One particle's result of a force computation.
#[derive(Debug, Clone, Copy)]
pub struct Force {
    pub index: u32,
    pub acc: Vec3,
    pub pot: f64,
    /// G sum_j m_j d phi(r_ij, h_i) / d h_i (adaptive softening), else 0.
    pub dpot_dh: f64,
    /// Node and particle interactions.
    pub interactions: u32,
}

impl Force {
    fn of(i: usize, r: GravityAt) -> Self {
        Self { index: i as u32, acc: r.acc, pot: r.pot, dpot_dh: r.dpot_dh, interactions: r.nodes + r.particles }
    }
}

/// Forces of one computation for the listed particles, in chunks (one per walk group) so that
/// no second copy is made to join them.
pub type ForceList = Vec<Vec<Force>>;

/// The self-gravity stage.
pub struct Gravity {
    cfg: GravityConfig,
    eta: f64,
    /// Self-gravity part of each particle's potential [internal velocity^2].
    pot_self: Vec<f64>,
    /// |a_grav| of the last computation: the relative criterion's a_old and the timestep vote.
    acc_norm: Vec<f64>,
    /// Interactions (nodes + particles) of the last computation.
    pub last_interactions: u64,
    /// Targets per shared interaction list (0 = one walk per particle).
    group_size: usize,
    /// SPH kernel of the correction force of adaptive gas softening.
    kernel: KernelKind,
    /// This rank's totals over the run, for the end-of-run report.
    totals: RunTotals,
}

impl Gravity {
    /// Stage with solver and softenings from `[gravity]`, walk grouping from `[tree]`, vote
    /// parameter `timestep.eta_gravity` and, for adaptive gas softening, the SPH kernel.
    pub fn new(cfg: &Config) -> Self {
        Self {
            group_size: cfg.tree.group_size,
            cfg: cfg.gravity.clone(),
            eta: cfg.timestep.eta_gravity,
            pot_self: vec![],
            acc_norm: vec![],
            last_interactions: 0,
            kernel: cfg.hydro.kernel,
            totals: RunTotals::default(),
        }
    }

    fn adaptive(&self) -> bool {
        self.cfg.gas_softening == GasSoftening::Adaptive
    }

    /// Opening criterion for a particle whose previous |a| is `a_old` (0 before the first).
    fn opening(&self, a_old: f64) -> Opening {
        match self.cfg.opening {
            OpeningCriterion::Relative if a_old > 0.0 => {
                Opening::Relative { alpha: self.cfg.error_tolerance, theta_max: self.cfg.theta_max }
            }
            _ => Opening::Geometric { theta: self.cfg.theta },
        }
    }

    /// True when the forces come from the grouped tree walk (`grouped_forces`).
    fn grouped(&self) -> bool {
        self.cfg.solver == GravitySolver::Tree && self.group_size > 0
    }

    /// Forces on the particles `list` of `state` with gravitational constant `g`, one walk
    /// per particle or direct summation (the grouped walk goes through `grouped_forces`).
    pub fn forces(&self, state: &State, list: &[usize], g: f64) -> ForceList {
        let p = &state.particles;
        let h = spline_support(p, &self.cfg);
        let (pos, mass) = (&p.all.pos, &p.all.mass);
        match self.cfg.solver {
            GravitySolver::Tree => {
                let tree = &state.tree;
                vec![list
                    .par_iter()
                    .map(|&i| {
                        let a_old = self.acc_norm.get(i).copied().unwrap_or(0.0);
                        Force::of(i, tree.gravity_at(pos[i], i as u32, h[i], a_old, self.opening(a_old), g))
                    })
                    .collect()]
            }
            _ => {
                let mean = self.adaptive();
                vec![list.par_iter().map(|&i| Force::of(i, direct_gravity(pos, mass, &h, g, i, mean))).collect()]
            }
        }
    }
}

impl Gravity {
    /// The active tree slots of `list`, sorted: groups are disjoint subtrees in depth-first
    /// order, so their slot ranges increase and one descent hands each group its targets.
    fn sorted_slots(tree: &crate::tree::Tree, list: &[usize]) -> Vec<u32> {
        let mut slots: Vec<u32> = list.iter().map(|&i| tree.slot[i]).collect();
        slots.par_sort_unstable();
        slots
    }

    /// Tree forces of the groups `work` (group node, its targets' tree slots), each group's
    /// targets sharing one interaction list, with the essential trees `imports` of the other
    /// ranks' particles (none on one rank).
    fn grouped_forces(&self, state: &State, work: &[(u32, &[u32])], g: f64, imports: &[Essential]) -> ForceList {
        let tree = &state.tree;
        let target = |k: u32| {
            let a_old = self.acc_norm.get(tree.order[k as usize] as usize).copied().unwrap_or(0.0);
            (tree.h_soft[k as usize], a_old)
        };
        let inputs: Vec<GroupInputs> =
            work.par_iter().map(|&(_, targets)| GroupInputs::of(targets, target, |a| self.opening(a))).collect();
        let outputs = tree.gravity_groups(imports, work, &inputs, g);
        work.par_iter()
            .zip(outputs)
            .map(|(&(_, targets), out)| {
                targets.iter().zip(out.results).map(|(&k, r)| Force::of(tree.order[k as usize] as usize, r)).collect()
            })
            .collect()
    }

    /// The other ranks' essential trees for this rank's active tree slots `slots` (sorted):
    /// the target domain is one box per cover node holding targets, found along the paths to
    /// them (O(active log N)). Collective: every rank calls it on every force computation.
    fn imports(&mut self, comm: &Comm, tree: &crate::tree::Tree, slots: &[u32], g: f64) -> Result<Vec<Essential>> {
        let a_old = |k: u32| self.acc_norm.get(tree.order[k as usize] as usize).copied().unwrap_or(0.0);
        let cover = COVER_PARTICLES.max(self.group_size);
        let domain = TargetDomain::of_slots(tree, cover, slots, |k| (tree.h_soft[k as usize], a_old(k)));
        let openings = (self.opening(1.0), self.opening(0.0));
        let t0 = std::time::Instant::now();
        let (imports, volume) = import_essential(comm, tree, &domain, openings, g)?;
        self.totals.exchange_seconds += t0.elapsed().as_secs_f64();
        self.totals.bytes_sent += volume.bytes();
        Ok(imports)
    }
}

/// A gravity stage's totals over a run.
#[derive(Debug, Clone, Copy, Default)]
struct RunTotals {
    /// Node and particle interactions summed at this rank's targets.
    interactions: u64,
    /// On several ranks: seconds in the essential-tree exchange (the wait for the other
    /// ranks included) and bytes sent by all ranks.
    exchange_seconds: f64,
    bytes_sent: u64,
}

/// Targets per batch of the grouped walk: the results of a batch (48 bytes each) are applied
/// before the next batch is walked, so their memory does not grow with the active count.
const BATCH_TARGETS: usize = 1 << 16;

/// Consecutive runs of the groups `work` holding at most `max_targets` targets each (a group
/// with more is a batch of its own); groups are never split, so the results do not depend on
/// the batch size.
fn batches<'a, 'b>(work: &'a [(u32, &'b [u32])], max_targets: usize) -> Vec<&'a [(u32, &'b [u32])]> {
    let mut out = Vec::new();
    let (mut start, mut count) = (0, 0);
    for (k, (_, targets)) in work.iter().enumerate() {
        if count > 0 && count + targets.len() > max_targets {
            out.push(&work[start..k]);
            (start, count) = (k, 0);
        }
        count += targets.len();
    }
    if start < work.len() {
        out.push(&work[start..]);
    }
    out
}

impl Gravity {
    /// Add the walk's results to the particles: accelerations, potentials, the criterion's
    /// |a_old|, the interaction count and, with adaptive softening, the gas's zeta and walk
    /// accelerations (`walk_acc` in the order of `gas_targets`, the active gas).
    fn apply(
        &mut self,
        p: &mut crate::particles::Particles,
        results: ForceList,
        gas_targets: &[usize],
        walk_acc: &mut [Vec3],
    ) {
        let adaptive = !walk_acc.is_empty();
        for f in results.into_iter().flatten() {
            let i = f.index as usize;
            p.all.acc[i] += f.acc;
            p.all.pot[i] += f.pot;
            self.pot_self[i] = f.pot;
            self.acc_norm[i] = f.acc.norm();
            self.last_interactions += f.interactions as u64;
            if adaptive && i < p.n_gas {
                p.gas.zeta[i] = zeta_of(f.dpot_dh, p.gas.soft_h[i], p.gas.density[i]);
                walk_acc[gas_targets.partition_point(|&k| k < i)] = f.acc;
            }
        }
    }
}

impl Gravity {
    /// The correction force of adaptive gas softening on the active gas (whose walk
    /// accelerations are `walk_acc`, in the order of the active list), with the zeta of this
    /// computation for the active and of their last one for the others.
    fn add_corrections(&mut self, ctx: &StepCtx, state: &mut State, walk_acc: &[Vec3]) {
        let p = &mut state.particles;
        let n_gas = p.n_gas;
        let targets = ctx.active.below(n_gas);
        let g = &p.gas;
        let gas = SofteningGas {
            pos: &p.all.pos[..n_gas],
            mass: &p.all.mass[..n_gas],
            h: &g.soft_h,
            zeta: &g.zeta,
            f_gradh: &g.f_gradh,
            shapes: g.shapes(),
        };
        let tree = &state.tree;
        let corr = with_kernel!(self.kernel, K => corrections::<K>(&gas, tree, targets));
        for ((&i, c), a) in targets.iter().zip(corr).zip(walk_acc) {
            p.all.acc[i] += c;
            // the criterion's |a_old| and the vote: the whole gravitational acceleration
            self.acc_norm[i] = (a + c).norm();
        }
    }
}

impl Stage for Gravity {
    fn name(&self) -> &'static str {
        "gravity"
    }

    fn report(&self) -> Option<String> {
        let t = &self.totals;
        let interactions = format!("{} node and particle interactions", t.interactions);
        if t.bytes_sent == 0 {
            return Some(interactions);
        }
        Some(format!(
            "{interactions} on rank 0; essential trees: {:.2} s on rank 0 (the wait for the others included), \
             {:.1} MiB sent by all ranks",
            t.exchange_seconds,
            t.bytes_sent as f64 / 1048576.0
        ))
    }

    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        let n = state.particles.len();
        self.pot_self.resize(n, 0.0);
        self.acc_norm.resize(n, 0.0);
        let adaptive = self.adaptive() && state.particles.gas.has_sph();
        if adaptive {
            // the active gas's new kernel supports become their softenings
            let soft = &state.particles.gas.soft_h;
            state.tree.update_h_soft_of(ctx.active.below(state.particles.n_gas), |i| soft[i]);
        }
        let g = ctx.units.g_internal;
        self.last_interactions = 0;
        // the active gas's walk accelerations, in the order of the (increasing) active list
        let gas_targets = ctx.active.below(state.particles.n_gas);
        let mut walk_acc = vec![Vec3::zeros(); if adaptive { gas_targets.len() } else { 0 }];
        let comm = crate::parallel::world();
        if self.grouped() {
            // batch by batch, so that the results in flight stay below BATCH_TARGETS
            let slots = Self::sorted_slots(&state.tree, &ctx.active.list);
            let imports = if comm.size() > 1 { self.imports(comm, &state.tree, &slots, g)? } else { Vec::new() };
            let work = state.tree.groups_holding(self.group_size, &slots);
            for batch in batches(&work, BATCH_TARGETS) {
                let results = self.grouped_forces(state, batch, g, &imports);
                self.apply(&mut state.particles, results, gas_targets, &mut walk_acc);
            }
        } else if comm.size() > 1 {
            // `Simulation` refuses such a configuration before the run starts
            return Err(SimError::Physics {
                stage: "gravity",
                msg: "on several MPI ranks gravity needs the grouped tree walk".into(),
            });
        } else {
            let results = self.forces(state, &ctx.active.list, g);
            self.apply(&mut state.particles, results, gas_targets, &mut walk_acc);
        }
        if adaptive {
            self.add_corrections(ctx, state, &walk_acc);
        }
        self.totals.interactions += self.last_interactions;
        Ok(())
    }

    fn vote_dt(&self, ctx: &StepCtx, state: &State, votes: &mut DtVotes) {
        let p = &state.particles;
        let (eta, acc) = (self.eta, &self.acc_norm);
        let eps_of_type: [f64; N_TYPES] = std::array::from_fn(|t| self.cfg.softening_of_type(t));
        let adaptive = self.adaptive() && p.gas.soft_h.len() == p.n_gas;
        // GADGET-2 (Springel 2005) eq. 34: dt = sqrt(2 eta epsilon / |a|), with the adaptive
        // gas's Plummer-equivalent epsilon = h / 2.8.
        votes.vote_each(&ctx.active.list, "gravity", |i| {
            let eps = if adaptive && i < p.n_gas {
                p.gas.soft_h[i] / SPLINE_PER_PLUMMER
            } else {
                eps_of_type[p.part_type(i)]
            };
            if acc[i] > 0.0 {
                (2.0 * eta * eps / acc[i]).sqrt()
            } else {
                f64::INFINITY
            }
        });
    }

    fn permute(&mut self, perm: &[usize]) {
        permute_vec(&mut self.pot_self, perm);
        permute_vec(&mut self.acc_norm, perm);
    }

    fn travelling_arrays(&mut self) -> Vec<(&'static str, Per, &mut Vec<f64>)> {
        vec![("pot_self", Per::Particle, &mut self.pot_self), ("acc_norm", Per::Particle, &mut self.acc_norm)]
    }

    fn potential_energy(&self, state: &State) -> f64 {
        let m = &state.particles.all.mass;
        if self.pot_self.len() != m.len() {
            return 0.0;
        }
        0.5 * ordered_sum(m.len(), |i| m[i] * self.pot_self[i])
    }

    fn save(&self, _state: &State) -> StageArrays {
        vec![("pot_self".into(), self.pot_self.clone()), ("acc_norm".into(), self.acc_norm.clone())]
    }

    fn restore(&mut self, arrays: StageArrays, _state: &mut State) -> Result<()> {
        crate::pipeline::restore_named(
            arrays,
            &mut [("pot_self", &mut self.pot_self), ("acc_norm", &mut self.acc_norm)],
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Batches cover the groups in order, whole, each within the target budget unless a
    /// single group exceeds it.
    #[test]
    fn batches_keep_groups_whole_and_in_order() {
        let slots: Vec<u32> = (0..100).collect();
        let sizes = [3usize, 5, 9, 1, 12, 2, 2, 30, 4];
        let mut work = Vec::new();
        let mut at = 0;
        for (k, &n) in sizes.iter().enumerate() {
            work.push((k as u32, &slots[at..at + n]));
            at += n;
        }
        for max in [1usize, 4, 10, 16, 100] {
            let b = batches(&work, max);
            let flat: Vec<u32> = b.iter().flat_map(|batch| batch.iter().map(|w| w.0)).collect();
            assert_eq!(flat, (0..sizes.len() as u32).collect::<Vec<_>>(), "max {max}");
            for batch in &b {
                let n: usize = batch.iter().map(|w| w.1.len()).sum();
                assert!(n <= max || batch.len() == 1, "max {max}: batch of {n} targets in {} groups", batch.len());
                assert!(!batch.is_empty());
            }
        }
        assert!(batches(&[], 8).is_empty());
    }

    /// Two particles beyond the softening: Newton's law exactly, forces equal and opposite.
    #[test]
    fn two_body_newton() {
        let pos = vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(3.0, 0.0, 0.0)];
        let mass = vec![2.0, 5.0];
        let h = vec![0.1, 0.2];
        let (a0, p0) = direct_acc_pot(&pos, &mass, &h, 1.5, 0);
        let (a1, _) = direct_acc_pot(&pos, &mass, &h, 1.5, 1);
        assert!((a0.x - 1.5 * 5.0 / 9.0).abs() < 1e-14);
        assert!((p0 + 1.5 * 5.0 / 3.0).abs() < 1e-14);
        assert!((a0 * 2.0 + a1 * 5.0).norm() < 1e-14);
    }
}
