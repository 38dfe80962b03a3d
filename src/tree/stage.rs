//! The tree stage (first in the pipeline): rebuild the octree when enough particles have had
//! forces computed since the last build, otherwise refresh its moments after the drift.

use super::Tree;
use crate::config::{GasSoftening, GravityConfig, GravitySolver, TreeConfig};
use crate::error::{Result, SimError};
use crate::kernel::softening::spline_support;
use crate::parallel::domain::global_cube;
use crate::physics::gas_prediction::kernel_radius_bounds;
use crate::pipeline::{Per, Stage, StageArrays, State, StepCtx};

/// Builds or refreshes `State::tree`.
pub struct TreeStage {
    cfg: TreeConfig,
    gravity: GravityConfig,
    /// Force computations (active particles) since the last rebuild.
    active_since_build: u64,
    /// Rebuilds and refreshes in this run (for the end-of-run log).
    rebuilds: u64,
    refreshes: u64,
    /// Softening supports of every particle, kept between steps (with fixed gas softening they
    /// depend only on the particle type) with the gas count they were made for.
    h_soft: Vec<f64>,
    h_soft_n_gas: usize,
}

impl TreeStage {
    /// Stage with leaf size and rebuild policy from `cfg`, softenings from `gravity`.
    pub fn new(cfg: &TreeConfig, gravity: &GravityConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            gravity: gravity.clone(),
            active_since_build: 0,
            rebuilds: 0,
            refreshes: 0,
            h_soft: vec![],
            h_soft_n_gas: 0,
        }
    }
}

impl TreeStage {
    fn adaptive(&self) -> bool {
        self.gravity.gas_softening == GasSoftening::Adaptive
    }

    /// The far-field rule of `gravity.far_field_radii` (None when 0).
    fn far_field(&self) -> Option<crate::tree::local::FarField> {
        crate::tree::local::FarField::of_radii(self.gravity.far_field_radii)
    }
}

impl Stage for TreeStage {
    fn name(&self) -> &'static str {
        "tree"
    }

    fn report(&self) -> Option<String> {
        Some(format!(
            "{} rebuilds, {} refreshes (tree.rebuild_fraction = {})",
            self.rebuilds, self.refreshes, self.cfg.rebuild_fraction
        ))
    }

    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        let p = &state.particles;
        let n = p.len();
        let softenings_changed = self.h_soft.len() != n || self.h_soft_n_gas != p.n_gas;
        if softenings_changed {
            self.h_soft = spline_support(p, &self.gravity);
            self.h_soft_n_gas = p.n_gas;
        }
        // Rebuild once enough force computations have accumulated, but prefer a step that moves
        // many particles (at least 5%): a rebuild costs several refreshes, and on a step with a
        // handful of active particles it would dominate the step. Past four times the
        // threshold the tree is rebuilt regardless.
        let due = self.active_since_build as f64 > self.cfg.rebuild_fraction * n as f64;
        let overdue = self.active_since_build as f64 > 4.0 * self.cfg.rebuild_fraction * n as f64;
        let busy_step = 20 * ctx.active.len() >= n;
        let stale = state.tree.len() != n || softenings_changed || (due && (busy_step || overdue));
        // on several ranks every tree is built in the cube of all ranks' particles, so that
        // the cells a rank holds whole are those of one tree over all (`tree::essential`);
        // the ranks rebuild together, since the cube is a collective
        let comm = crate::parallel::world();
        let stale = comm.any(stale);
        if stale {
            if self.adaptive() {
                // the gas's supports are those of their last density solves
                self.h_soft = spline_support(p, &self.gravity);
            }
            let h_soft = &self.h_soft;
            state.tree = Tree::default(); // free the old tree before building the new one
            let geometry_only = self.gravity.solver == GravitySolver::None;
            // gas kernel radii as the bounds their predictions stay under until their steps end
            let h_gas = kernel_radius_bounds(p, ctx.timeline);
            // on one rank the cube of `particles::reorder::bounding_cube`
            let cube = global_cube(comm, &p.all.pos);
            let leaf = self.cfg.leaf_size;
            state.tree = Tree::build_in_cube(&p.all.pos, &p.all.mass, h_soft, &h_gas, leaf, geometry_only, cube);
            state.tree.mean_softening = self.adaptive();
            state.tree.far_field = self.far_field();
            // the forces of this step are computed at the positions the tree was built from
            self.active_since_build = 0;
            self.rebuilds += 1;
        } else {
            // masses and softenings are those of the build (a change rebuilds, above)
            // the gas kernel radii stay the bounds the SPH stages keep (`gas_prediction`)
            state.tree.refresh_moved(&p.all.pos);
            self.active_since_build += ctx.active.len() as u64;
            self.refreshes += 1;
        }
        Ok(())
    }

    fn travelling_arrays(&mut self) -> Vec<(&'static str, Per, &mut Vec<f64>)> {
        vec![("h_soft", Per::Particle, &mut self.h_soft)]
    }

    fn save(&self, state: &State) -> StageArrays {
        let t = &state.tree;
        let f = |v: &mut Vec<f64>, x: u32| v.push(x as f64);
        let mut nodes = Vec::with_capacity(4 * t.nodes.len());
        for n in &t.nodes {
            f(&mut nodes, n.start);
            f(&mut nodes, n.count);
            f(&mut nodes, n.skip);
            f(&mut nodes, n.leaf as u32);
        }
        vec![
            ("order".into(), t.order.iter().map(|&i| i as f64).collect()),
            ("nodes".into(), nodes),
            ("meta".into(), vec![self.active_since_build as f64, t.leaf_size as f64]),
            ("h_gas".into(), t.h_gas.clone()),
        ]
    }

    fn restore(&mut self, arrays: StageArrays, state: &mut State) -> Result<()> {
        let bad = || SimError::Physics { stage: "tree", msg: "checkpoint tree data is inconsistent".into() };
        let get = |name: &str| arrays.iter().find(|(n, _)| n == name).map(|(_, v)| v).ok_or_else(bad);
        let order = get("order")?;
        let nodes = get("nodes")?;
        let meta = get("meta")?;
        if nodes.len() % 4 != 0 || meta.len() != 2 {
            return Err(bad());
        }
        let p = &state.particles;
        self.active_since_build = meta[0] as u64;
        self.h_soft = spline_support(p, &self.gravity);
        self.h_soft_n_gas = p.n_gas;
        if order.is_empty() && !p.is_empty() {
            // written right after particles moved between ranks: no tree yet, and the next
            // step builds one, as it did in the run that wrote the checkpoint
            state.tree = Tree::default();
            return Ok(());
        }
        let mut t = Tree {
            order: order.iter().map(|&x| x as u32).collect(),
            leaf_size: meta[1] as usize,
            geometry_only: self.gravity.solver == GravitySolver::None,
            mean_softening: self.adaptive(),
            far_field: self.far_field(),
            ..Tree::default()
        };
        t.nodes = nodes
            .chunks_exact(4)
            .map(|c| super::Node {
                start: c[0] as u32,
                count: c[1] as u32,
                skip: c[2] as u32,
                leaf: c[3] != 0.0,
                ..super::Node::default()
            })
            .collect();
        t.set_slots();
        if t.order.len() != p.len() {
            return Err(bad());
        }
        // the kernel-radius bounds as they were (in tree order), so that the searches find
        // the same candidates as in the run that wrote the checkpoint
        let h_gas = get("h_gas")?;
        if h_gas.len() != t.order.len() {
            return Err(bad());
        }
        let mut by_particle = vec![0.0; p.n_gas];
        for (&i, &h) in t.order.iter().zip(h_gas) {
            if (i as usize) < p.n_gas {
                by_particle[i as usize] = h;
            }
        }
        t.refresh(&p.all.pos, &p.all.mass, &self.h_soft, &by_particle);
        state.tree = t;
        Ok(())
    }
}
