//! `galforge bench KIND`: throughput and accuracy benchmarks (never timed tests).

pub mod steps;

use crate::error::{Result, SimError};
use crate::math::Vec3;
use crate::parallel::domain::exchange_rows;
use crate::parallel::gravity::{import_essential, ExchangeVolume};
use crate::parallel::particles::first_owners;
use crate::parallel::Comm;
use crate::physics::gravity::direct_acc_pot;
use crate::tree::essential::{Essential, TargetDomain, COVER_PARTICLES};
use crate::tree::inherited::{GroupInputs, GroupOutput, Inherited};
use crate::tree::walk::Opening;
use crate::tree::Tree;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Settings of `galforge bench gravity` (also its command-line options).
#[derive(Debug, Clone, clap::Args)]
pub struct GravityBenchParams {
    /// Particles in the Hernquist sphere (M = a = G = 1).
    #[arg(long, default_value_t = 100_000)]
    pub n: usize,
    /// Plummer-equivalent softening [a].
    #[arg(long, default_value_t = 0.01)]
    pub softening: f64,
    /// alpha of the relative opening criterion (gravity.error_tolerance's default).
    #[arg(long, default_value_t = 0.005)]
    pub error_tolerance: f64,
    /// theta of the first, geometric force computation.
    #[arg(long, default_value_t = 0.5)]
    pub theta: f64,
    /// Geometric limit applied with the relative criterion (gravity.theta_max's default).
    #[arg(long, default_value_t = 1.0)]
    pub theta_max: f64,
    /// Largest particles per leaf.
    #[arg(long, default_value_t = 16)]
    pub leaf_size: usize,
    /// Targets sharing one interaction list (0 = one walk per particle).
    #[arg(long, default_value_t = 64)]
    pub group_size: usize,
    /// Far nodes go through each group's local expansion when at least this many group radii
    /// away (gravity.far_field_radii's default; 0 = off).
    #[arg(long, default_value_t = crate::config::GravityConfig::default().far_field_radii)]
    pub far_field_radii: f64,
    /// The grouped walk: one walk shared down the tree (as runs use it) or, its slow twin,
    /// every group walked from the root.
    #[arg(long, value_enum, default_value_t = WalkKind::Shared)]
    pub walk: WalkKind,
    /// Particles compared with direct summation.
    #[arg(long = "check", default_value_t = 1000)]
    pub n_check: usize,
    /// Seed of the sphere and of the checked subset.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// How the grouped gravity walk visits the tree (`galforge bench gravity --walk`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WalkKind {
    /// One walk shared down the tree (`Tree::gravity_groups`).
    Shared,
    /// Every group walked from the root (`Tree::gravity_group_with`).
    PerGroup,
}

/// What `galforge bench gravity` measures.
#[derive(Debug, Clone, Serialize)]
pub struct GravityBench {
    pub n: usize,
    /// MPI ranks (1 without mpirun).
    pub ranks: usize,
    /// Threads per rank.
    pub threads: usize,
    pub error_tolerance: f64,
    pub theta_first: f64,
    pub theta_max: f64,
    pub leaf_size: usize,
    pub group_size: usize,
    pub walk: WalkKind,
    pub softening: f64,
    /// The domain decomposition and particle exchange (0 work on one rank).
    pub decompose_seconds: f64,
    /// Particles on the fullest rank.
    pub particles_per_rank_max: usize,
    pub build_seconds: f64,
    pub refresh_seconds: f64,
    /// One force computation for all particles with the relative criterion.
    pub walk_seconds: f64,
    /// The first (geometric) force computation, which provides a_old.
    pub first_walk_seconds: f64,
    /// Of `walk_seconds`: the target domains' all-gather, the essential trees' export and their
    /// exchange (slowest rank).
    pub exchange_seconds: f64,
    /// Nodes, particles and bytes of the essential trees sent in that walk, over all ranks.
    pub essential_nodes_sent: u64,
    pub essential_particles_sent: u64,
    pub essential_bytes_sent: u64,
    /// Coarse target boxes of all ranks' domains in that walk, each gathered by every rank.
    pub domain_boxes: u64,
    /// Full target boxes sent in that walk, each to one rank that asked for them.
    pub fine_boxes: u64,
    /// Imported terminal nodes a group's criterion would have opened, in both walks (0 by
    /// construction; see `tree::essential`).
    pub forced_terminals: u64,
    pub interactions_per_particle: f64,
    pub node_interactions_per_particle: f64,
    /// Group radii beyond which nodes went through local expansions (0: off).
    pub far_field_radii: f64,
    /// Nodes that reached a particle through its group's local expansion, on average.
    pub far_nodes_per_particle: f64,
    pub forces_per_second_per_core: f64,
    pub n_checked: usize,
    pub rel_error_p50: f64,
    pub rel_error_p99: f64,
    pub rel_error_max: f64,
    pub first_walk_rel_error_p99: f64,
    /// |sum m a| / sum m |a| of the relative-criterion forces (0 for exactly symmetric forces).
    pub net_force_fraction: f64,
    pub peak_rss_bytes: u64,
    pub bytes_per_particle: f64,
    pub tree_bytes: usize,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

/// Positions of a Hernquist (1990) sphere with a = 1 truncated at 100 a: radius from the
/// inverse enclosed mass r = sqrt(m) / (1 - sqrt(m)) (eq. 3 inverted), isotropic directions.
/// (Forces need positions only; `galforge ic hernquist` samples velocities too.)
pub fn hernquist_positions(n: usize, seed: u64) -> Result<Vec<Vec3>> {
    let mut rng = crate::ic::rng(seed)?;
    let m_max = (100.0f64 / 101.0).powi(2);
    Ok((0..n)
        .map(|_| {
            let m = m_max * rng.uniform();
            let r = m.sqrt() / (1.0 - m.sqrt());
            crate::ic::random_unit_vector(&mut rng) * r
        })
        .collect())
}

/// One particle's walk result: acceleration, node interactions summed at it, particle pairs,
/// and far nodes that reached it through its group's local expansion.
type Counted = (Vec3, u32, u32, u32);

/// One rank's share of the benchmark sphere: every rank samples the same sphere (so that the
/// direct sums can see every particle) and keeps the slice a parallel read would give it, then
/// the particles move to the ranks of their Peano-Hilbert segments.
struct Share {
    /// Global indices of this rank's particles after the exchange.
    ids: Vec<usize>,
    pos: Vec<Vec3>,
    /// The cube of the decomposition's keys, which the trees are built in.
    cube: (Vec3, f64),
    decompose_seconds: f64,
}

fn share_of(comm: &Comm, all: &[Vec3]) -> Share {
    let t0 = Instant::now();
    let (a, dest, dec) = first_owners(comm, all);
    let ids: Vec<usize> =
        exchange_rows(comm, &dest, 1, |i, buf| buf.push((a + i) as f64)).iter().map(|&x| x as usize).collect();
    let pos = ids.iter().map(|&i| all[i]).collect();
    Share { ids, pos, cube: (dec.lo, dec.side), decompose_seconds: t0.elapsed().as_secs_f64() }
}

/// The largest value over the ranks.
fn max_over(comm: &Comm, x: f64) -> f64 {
    let mut v = [x];
    comm.max_f64(&mut v);
    v[0]
}

/// Build a Hernquist sphere, time the tree build, a refresh, the first (geometric) and a
/// relative-criterion force computation for all particles, and compare a random subset with
/// direct summation. Over several ranks the particles are decomposed along the Peano-Hilbert
/// curve and each walk includes the exchange of essential trees; times are the slowest rank's.
pub fn gravity(p: &GravityBenchParams, comm: &Comm) -> Result<GravityBench> {
    if p.n < 2 {
        return Err(SimError::Usage("--n must be at least 2".into()));
    }
    if p.group_size == 0 && comm.size() > 1 {
        return Err(SimError::Usage("--group-size 0 (one walk per particle) runs on one rank only".into()));
    }
    let all = hernquist_positions(p.n, p.seed)?;
    let share = share_of(comm, &all);
    let (pos, n_local) = (&share.pos, share.pos.len());
    let mass = &vec![1.0 / p.n as f64; n_local];
    let h = vec![crate::kernel::softening::SPLINE_PER_PLUMMER * p.softening; n_local];
    let t0 = Instant::now();
    let mut tree = Tree::build_in_cube(pos, mass, &h, &[], p.leaf_size, false, share.cube);
    tree.far_field = crate::tree::local::FarField::of_radii(p.far_field_radii);
    let build_seconds = max_over(comm, t0.elapsed().as_secs_f64());
    let t0 = Instant::now();
    tree.refresh(pos, mass, &h, &[]);
    let refresh_seconds = max_over(comm, t0.elapsed().as_secs_f64());
    let cover = COVER_PARTICLES.max(p.group_size);
    let all_slots: Vec<u32> = (0..n_local as u32).collect();
    let walk = |a_old: &[f64], opening: Opening| -> Result<Walked> {
        let t0 = Instant::now();
        let domain = TargetDomain::of_slots(&tree, cover, &all_slots, |k| {
            let i = tree.order[k as usize] as usize;
            (h[i], a_old[i])
        });
        let (imports, volume) = import_essential(comm, &tree, &domain, (opening, opening), 1.0)?;
        let exchange_seconds = t0.elapsed().as_secs_f64();
        let (r, forced) = if p.group_size == 0 {
            let r = (0..n_local)
                .into_par_iter()
                .map(|i| {
                    let g = tree.gravity_at(pos[i], i as u32, h[i], a_old[i], opening, 1.0);
                    (g.acc, g.nodes, g.particles, g.far_nodes)
                })
                .collect();
            (r, 0)
        } else {
            grouped_walk(&tree, &imports, &h, a_old, opening, p.group_size, p.walk)
        };
        let seconds = max_over(comm, t0.elapsed().as_secs_f64());
        let mut forced = [forced];
        comm.sum_u64(&mut forced);
        Ok(Walked { r, seconds, exchange_seconds: max_over(comm, exchange_seconds), volume, forced: forced[0] })
    };
    let zeros = vec![0.0; n_local];
    let first = walk(&zeros, Opening::Geometric { theta: p.theta })?;
    let a_old: Vec<f64> = first.r.iter().map(|r| r.0.norm()).collect();
    let second = walk(&a_old, Opening::Relative { alpha: p.error_tolerance, theta_max: p.theta_max })?;
    let check = check_subset(p, comm, &all, &share.ids, &[&first.r, &second.r])?;
    let threads = rayon::current_num_threads();
    let mut sums = [0.0f64; 7];
    for (r, &m) in second.r.iter().zip(mass) {
        let v = [r.1 as f64, r.2 as f64, r.3 as f64, r.0.x * m, r.0.y * m, r.0.z * m, r.0.norm() * m];
        sums.iter_mut().zip(v).for_each(|(s, x)| *s += x);
    }
    comm.sum_f64(&mut sums);
    let [nodes, parts, far, nx, ny, nz, scale] = sums;
    let (nodes, parts, far) = (nodes / p.n as f64, parts / p.n as f64, far / p.n as f64);
    let peak = max_over(comm, crate::diagnostics::peak_rss_bytes() as f64) as u64;
    let n_max = max_over(comm, n_local as f64) as usize;
    Ok(GravityBench {
        n: p.n,
        ranks: comm.size(),
        threads,
        error_tolerance: p.error_tolerance,
        theta_first: p.theta,
        theta_max: p.theta_max,
        leaf_size: p.leaf_size,
        walk: p.walk,
        group_size: p.group_size,
        softening: p.softening,
        decompose_seconds: max_over(comm, share.decompose_seconds),
        particles_per_rank_max: n_max,
        build_seconds,
        refresh_seconds,
        walk_seconds: second.seconds,
        first_walk_seconds: first.seconds,
        exchange_seconds: second.exchange_seconds,
        essential_nodes_sent: second.volume.nodes,
        essential_particles_sent: second.volume.particles,
        essential_bytes_sent: second.volume.bytes(),
        domain_boxes: second.volume.domain_boxes,
        fine_boxes: second.volume.fine_boxes,
        forced_terminals: first.forced + second.forced,
        interactions_per_particle: nodes + parts,
        node_interactions_per_particle: nodes,
        far_field_radii: p.far_field_radii,
        far_nodes_per_particle: far,
        forces_per_second_per_core: p.n as f64 / second.seconds / (threads * comm.size()) as f64,
        n_checked: check[1].len(),
        rel_error_p50: percentile(&check[1], 0.5),
        rel_error_p99: percentile(&check[1], 0.99),
        rel_error_max: check[1].last().copied().unwrap_or(f64::NAN),
        first_walk_rel_error_p99: percentile(&check[0], 0.99),
        net_force_fraction: Vec3::new(nx, ny, nz).norm() / scale,
        peak_rss_bytes: peak,
        bytes_per_particle: peak as f64 / n_max as f64,
        tree_bytes: max_over(comm, tree.bytes() as f64) as usize,
    })
}

/// One timed force computation of the benchmark (on this rank's particles).
struct Walked {
    r: Vec<Counted>,
    /// The slowest rank's time, the exchange included.
    seconds: f64,
    /// The slowest rank's time for the target domains and essential trees.
    exchange_seconds: f64,
    volume: ExchangeVolume,
    /// Terminal nodes forced open, over all ranks.
    forced: u64,
}

/// Forces on every particle by the grouped walk (this tree and the `imports`), indexed by
/// particle, and the imported terminal nodes the groups would have opened.
fn grouped_walk(
    tree: &Tree,
    imports: &[Essential],
    h: &[f64],
    a_old: &[f64],
    opening: Opening,
    group_size: usize,
    kind: WalkKind,
) -> (Vec<Counted>, u64) {
    let groups = tree.groups(group_size);
    let slots: Vec<Vec<u32>> = groups
        .iter()
        .map(|gr| {
            let node = &tree.nodes[gr.node as usize];
            (node.start..node.start + node.count).collect()
        })
        .collect();
    let work: Vec<(u32, &[u32])> = groups.iter().zip(&slots).map(|(gr, s)| (gr.node, s.as_slice())).collect();
    let target = |k: u32| {
        let i = tree.order[k as usize] as usize;
        (h[i], a_old[i])
    };
    let inputs: Vec<GroupInputs> = slots.iter().map(|s| GroupInputs::of(s, target, |_| opening)).collect();
    let per_group: Vec<GroupOutput> = match kind {
        WalkKind::Shared => tree.gravity_groups(imports, &work, &inputs, 1.0),
        WalkKind::PerGroup => work
            .par_iter()
            .zip(&inputs)
            .map_init(crate::tree::walk::InteractionList::default, |list, (&(node, s), inp)| {
                list.forced_terminals = 0;
                let results = tree.gravity_group_with(imports, &Inherited::root(), node, s, inp, 1.0, list);
                GroupOutput { results, forced_terminals: list.forced_terminals }
            })
            .collect(),
    };
    let mut out = vec![(Vec3::zeros(), 0, 0, 0); tree.len()];
    let mut forced = 0;
    for (s, o) in slots.iter().zip(per_group) {
        forced += o.forced_terminals;
        for (&k, r) in s.iter().zip(o.results) {
            out[tree.order[k as usize] as usize] = (r.acc, r.nodes, r.particles, r.far_nodes);
        }
    }
    (out, forced)
}

/// Sorted relative force errors of each result set on a random subset (the same on every
/// rank), against direct summation over all particles (`all`); each rank checks the subset's
/// particles it holds (`ids`: the global index of each local particle), and the errors are
/// gathered.
fn check_subset(
    p: &GravityBenchParams,
    comm: &Comm,
    all: &[Vec3],
    ids: &[usize],
    sets: &[&[Counted]],
) -> Result<Vec<Vec<f64>>> {
    let mut rng = crate::ic::rng(p.seed + 1)?;
    // a random subset without repeats: the first n_check entries of a partial Fisher-Yates shuffle
    let mut pick: Vec<usize> = (0..p.n).collect();
    let k = p.n_check.min(p.n);
    for j in 0..k {
        let r = j + ((rng.uniform() * (p.n - j) as f64) as usize).min(p.n - j - 1);
        pick.swap(j, r);
    }
    let mut chosen = vec![false; p.n];
    pick[..k].iter().for_each(|&i| chosen[i] = true);
    let local: Vec<usize> = (0..ids.len()).filter(|&l| chosen[ids[l]]).collect();
    // every particle has the same mass and softening
    let mass = vec![1.0 / p.n as f64; p.n];
    let h = vec![crate::kernel::softening::SPLINE_PER_PLUMMER * p.softening; p.n];
    let exact: Vec<Vec3> = local.par_iter().map(|&l| direct_acc_pot(all, &mass, &h, 1.0, ids[l]).0).collect();
    Ok(sets
        .iter()
        .map(|set| {
            let mine: Vec<f64> = local.iter().zip(&exact).map(|(&l, a)| (set[l].0 - a).norm() / a.norm()).collect();
            let mut e = comm.all_gather_f64(&mine).concat();
            e.sort_by(f64::total_cmp);
            e
        })
        .collect())
}

impl GravityBench {
    /// Human-readable lines.
    pub fn text(&self) -> String {
        format!(
            "gravity bench: N = {}, {} ranks x {} threads, alpha = {}, theta_max = {}, theta(first) = {}, leaf {}, group {} ({:?} walk), eps = {}\n\
             build {:.3} s, refresh {:.3} s, walk {:.3} s (first, geometric {:.3} s)\n\
             ranks: decomposition {:.3} s, at most {} particles per rank; essential trees {:.3} s of the walk, {} nodes + {} particles = {:.2} MiB sent, {} coarse target boxes gathered by every rank and {} full ones sent to the ranks that asked, {} terminal nodes forced\n\
             interactions per particle {:.1} ({:.1} nodes), {:.3e} forces / s / core; far field beyond {} group radii: {:.1} nodes per particle by local expansion\n\
             relative force error vs direct ({} particles): p50 {:.2e}, p99 {:.2e}, max {:.2e} (first walk p99 {:.2e})\n\
             net force |sum m a| / sum m |a| = {:.2e}\n\
             peak memory {:.1} MiB = {:.0} bytes per particle (tree {:.1} MiB)",
            self.n,
            self.ranks,
            self.threads,
            self.error_tolerance,
            self.theta_max,
            self.theta_first,
            self.leaf_size,
            self.group_size,
            self.walk,
            self.softening,
            self.build_seconds,
            self.refresh_seconds,
            self.walk_seconds,
            self.first_walk_seconds,
            self.decompose_seconds,
            self.particles_per_rank_max,
            self.exchange_seconds,
            self.essential_nodes_sent,
            self.essential_particles_sent,
            self.essential_bytes_sent as f64 / 1048576.0,
            self.domain_boxes,
            self.fine_boxes,
            self.forced_terminals,
            self.interactions_per_particle,
            self.node_interactions_per_particle,
            self.forces_per_second_per_core,
            self.far_field_radii,
            self.far_nodes_per_particle,
            self.n_checked,
            self.rel_error_p50,
            self.rel_error_p99,
            self.rel_error_max,
            self.first_walk_rel_error_p99,
            self.net_force_fraction,
            self.peak_rss_bytes as f64 / (1024.0 * 1024.0),
            self.bytes_per_particle,
            self.tree_bytes as f64 / (1024.0 * 1024.0)
        )
    }
}

/// Settings of `galforge bench hydro` (also its command-line options).
#[derive(Debug, Clone, clap::Args)]
pub struct HydroBenchParams {
    /// Gas particles (a 16^3 glass tiled to the nearest (16 k)^3 in a periodic cube).
    #[arg(long, default_value_t = 262_144)]
    pub n: usize,
    /// Repetitions of each loop (the fastest is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Seed of the glass.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Kernels: isotropic SPH, or ASPH smoothing tensors (hydro.smoothing).
    #[arg(long, value_enum, default_value_t = crate::config::Smoothing::Isotropic)]
    pub smoothing: crate::config::Smoothing,
}

/// What `galforge bench hydro` measures: one density and one force computation for every
/// particle of a uniform glass (default hydro settings).
#[derive(Debug, Clone, Serialize)]
pub struct HydroBench {
    pub n: usize,
    pub threads: usize,
    pub kernel: String,
    /// "Isotropic" or "Asph".
    pub smoothing: String,
    pub neighbours_target: f64,
    /// Mean neighbours inside h_i found by the density loop.
    pub neighbours_mean: f64,
    pub neighbours_min: u32,
    pub neighbours_max: u32,
    pub tree_seconds: f64,
    /// Density loop with h from the previous solve (the usual case in a run).
    pub density_seconds: f64,
    pub force_seconds: f64,
    pub density_updates_per_second: f64,
    pub force_updates_per_second: f64,
    /// Density and force loop together.
    pub step_updates_per_second: f64,
    pub peak_rss_bytes: u64,
    pub bytes_per_particle: f64,
}

impl HydroBench {
    /// Text report.
    pub fn text(&self) -> String {
        format!(
            "bench hydro: N = {} on a glass, {} threads, {} kernel, {} smoothing, {:.0} neighbours (found {:.1}, {}..{})\n  tree {:.3} s, density loop {:.3} s ({:.3e} updates/s), force loop {:.3} s ({:.3e} updates/s)\n  density + force: {:.3e} particle updates/s ({:.3e} per thread); peak memory {:.1} MiB = {:.0} bytes/particle",
            self.n,
            self.threads,
            self.kernel,
            self.smoothing,
            self.neighbours_target,
            self.neighbours_mean,
            self.neighbours_min,
            self.neighbours_max,
            self.tree_seconds,
            self.density_seconds,
            self.density_updates_per_second,
            self.force_seconds,
            self.force_updates_per_second,
            self.step_updates_per_second,
            self.step_updates_per_second / self.threads as f64,
            self.peak_rss_bytes as f64 / 1048576.0,
            self.bytes_per_particle
        )
    }
}

/// Run the hydro benchmark.
pub fn hydro(params: &HydroBenchParams) -> Result<HydroBench> {
    use crate::config::{Boundary, Config};
    use crate::integrate::timeline::Timeline;
    use crate::physics::sph::{Density, HydroForce};
    use crate::pipeline::{ActiveSet, Stage, State, StepCtx};
    if params.n < 4096 || params.repeat == 0 {
        return Err(SimError::Usage("bench hydro: --n must be at least 4096 and --repeat at least 1".into()));
    }
    let (tile, _) = crate::ic::glass::make_glass(&crate::ic::glass::GlassParams {
        n_side: 16,
        iterations: 30,
        seed: params.seed,
        neighbours: 64.0,
    })?;
    // a whole number of 16^3 tiles per side, so that the periodic box has no seam
    let per_side = 16 * ((params.n as f64).cbrt() / 16.0).round().max(1.0) as usize;
    let ic = crate::ic::hydro::uniform_box(&tile, per_side, 1.0, 1.0, 1.0)?;
    let n = ic.particles.len();
    let mut cfg = Config::default();
    cfg.run.boundary = Boundary::Periodic;
    cfg.gravity.solver = crate::config::GravitySolver::None;
    cfg.hydro.smoothing = params.smoothing;
    let mut state = State::new(ic.particles, Boundary::Periodic, ic.box_size);
    let units = cfg.units.units();
    let timeline = Timeline::new(0.0, 1.0, 0.1)?;
    state.predict_velocities(0, &timeline);
    let active = ActiveSet::all(n);
    let ctx = StepCtx { time: 0.0, ti_current: 0, units: &units, config: &cfg, active: &active, timeline: &timeline };
    let mut tree = crate::tree::stage::TreeStage::new(&cfg.tree, &cfg.gravity);
    let mut density = Density::new(&cfg);
    let mut force = HydroForce::new(&cfg);
    let t0 = Instant::now();
    tree.run(&ctx, &mut state)?;
    let tree_seconds = t0.elapsed().as_secs_f64();
    density.run(&ctx, &mut state)?; // first solve from the global guess of h
    let (mut t_density, mut t_force) = (f64::INFINITY, f64::INFINITY);
    for k in 0..params.repeat {
        for a in state.particles.all.acc.iter_mut() {
            *a = Vec3::zeros();
        }
        // one tick later each time, so that ASPH shapes advance (by their round-off rates in
        // the glass at rest) and the re-shaping sum of a real step is timed too
        let ctx = StepCtx { ti_current: k as u64 + 1, ..ctx };
        let t0 = Instant::now();
        density.run(&ctx, &mut state)?;
        t_density = t_density.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        force.run(&ctx, &mut state)?;
        t_force = t_force.min(t0.elapsed().as_secs_f64());
    }
    let peak = crate::diagnostics::peak_rss_bytes();
    let (lo, hi, mean) = density.last_neighbours;
    Ok(HydroBench {
        n,
        threads: rayon::current_num_threads(),
        kernel: format!("{:?}", cfg.hydro.kernel),
        smoothing: format!("{:?}", cfg.hydro.smoothing),
        neighbours_target: cfg.hydro.neighbours_in_use(),
        neighbours_mean: mean,
        neighbours_min: lo,
        neighbours_max: hi,
        tree_seconds,
        density_seconds: t_density,
        force_seconds: t_force,
        density_updates_per_second: n as f64 / t_density,
        force_updates_per_second: n as f64 / t_force,
        step_updates_per_second: n as f64 / (t_density + t_force),
        peak_rss_bytes: peak,
        bytes_per_particle: peak as f64 / n as f64,
    })
}
