//! `galforge bench steps`: the wall time of one step against the number of active particles,
//! on the cooling halo of configs/cooling_halo.toml (gas self-gravity, isothermal external
//! potential, constant-Lambda cooling, the conservative entropy formulation).
//!
//! For each requested count k, a fresh run of the same halo computes its first forces (all
//! particles active), then the k particles nearest the centre are pinned in a small time bin
//! and every other one in the largest (`simulation::BinPin`), so that each following step
//! gives new forces to exactly those k (the timestep limiter is off, see `bench_config`). The
//! all-active step is timed the same way with every particle pinned.

use crate::config::Config;
use crate::error::{Result, SimError};
use crate::ic::cooling_halo::{self, CoolingHaloParams};
use crate::particles::Particles;
use crate::simulation::{BinPin, Simulation};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// The physics of the benchmark: the shipped cooling-halo example.
const CONFIG: &str = include_str!("../../configs/cooling_halo.toml");

/// Bins between the pinned particles' step and the largest one.
const PIN_DEPTH: u8 = 10;

/// Settings of `galforge bench steps` (also its command-line options).
#[derive(Debug, Clone, clap::Args)]
pub struct StepsBenchParams {
    /// Gas particles in the cooling halo.
    #[arg(long, default_value_t = 1_000_000)]
    pub n: usize,
    /// Active particle counts to time, comma separated (the all-active step is always timed).
    #[arg(long, value_delimiter = ',', default_value = "100,1000,10000,100000")]
    pub active: Vec<usize>,
    /// Steps timed per active count (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub steps: usize,
    /// Seed of the halo's random draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// One active count's timing.
#[derive(Debug, Clone, Serialize)]
pub struct StepsRow {
    /// Particles pinned in the small bin.
    pub pinned: usize,
    /// Mean number of particles that got new forces per timed step.
    pub active_mean: f64,
    /// Median wall time of one step [s].
    pub step_seconds: f64,
    /// `step_seconds` over the all-active step's.
    pub fraction_of_all_active: f64,
    /// Mean seconds per step by timer (tree, density, hydro, gravity, ..., drift, kick).
    pub per_stage_seconds: Vec<(String, f64)>,
}

/// What `galforge bench steps` measures.
#[derive(Debug, Clone, Serialize)]
pub struct StepsBench {
    pub n: usize,
    pub threads: usize,
    /// The first force computation of a fresh run (smoothing lengths from the IC guess) [s].
    pub first_forces_seconds: f64,
    /// Its density stage alone [s], against `all_active_density_seconds` of a later step.
    pub first_density_seconds: f64,
    pub all_active_density_seconds: f64,
    pub rows: Vec<StepsRow>,
    pub peak_rss_bytes: u64,
}

impl StepsBench {
    /// Text report.
    pub fn text(&self) -> String {
        let mut out = vec![format!(
            "bench steps: cooling halo (configs/cooling_halo.toml), N = {}, {} threads\n  first forces {:.3} s (density {:.3} s; {:.3} s in an all-active step); peak memory {:.1} MiB",
            self.n,
            self.threads,
            self.first_forces_seconds,
            self.first_density_seconds,
            self.all_active_density_seconds,
            self.peak_rss_bytes as f64 / 1048576.0
        )];
        out.push(format!(
            "  {:>9} {:>11} {:>12} {:>10}  stages [ms per step]",
            "pinned", "active", "step [s]", "of all"
        ));
        for r in &self.rows {
            let stages: Vec<String> = r.per_stage_seconds.iter().map(|(n, s)| format!("{n}={:.2}", s * 1e3)).collect();
            out.push(format!(
                "  {:>9} {:>11.1} {:>12.5} {:>10.4}  {}",
                r.pinned,
                r.active_mean,
                r.step_seconds,
                r.fraction_of_all_active,
                stages.join(" ")
            ));
        }
        out.join("\n")
    }
}

/// Run the step benchmark.
pub fn steps(params: &StepsBenchParams) -> Result<StepsBench> {
    if params.n < 1000 || params.steps == 0 {
        return Err(SimError::Usage("bench steps: --n must be at least 1000 and --steps at least 1".into()));
    }
    if let Some(&k) = params.active.iter().find(|&&k| k == 0 || k > params.n) {
        return Err(SimError::Usage(format!("bench steps: --active {k} must lie in 1..={}", params.n)));
    }
    crate::ic::check_memory("bench steps", params.n as u128, 700)?;
    let cfg = bench_config()?;
    let (particles, _) =
        cooling_halo::make(&CoolingHaloParams { n: params.n, seed: params.seed, ..Default::default() })?;
    let order = by_radius(&particles);
    let all = time_pinned(&cfg, &particles, &order, params.n, params.steps)?;
    let base = all.row.step_seconds;
    let mut rows = Vec::new();
    for &k in &params.active {
        let mut t = time_pinned(&cfg, &particles, &order, k, params.steps)?;
        t.row.fraction_of_all_active = t.row.step_seconds / base;
        rows.push(t.row);
    }
    let mut all_row = all.row;
    all_row.fraction_of_all_active = 1.0;
    let density_of = |r: &StepsRow| r.per_stage_seconds.iter().find(|(n, _)| n == "density").map_or(0.0, |e| e.1);
    let all_active_density_seconds = density_of(&all_row);
    rows.push(all_row);
    Ok(StepsBench {
        n: params.n,
        threads: rayon::current_num_threads(),
        first_forces_seconds: all.first_forces_seconds,
        first_density_seconds: all.first_density_seconds,
        all_active_density_seconds,
        rows,
        peak_rss_bytes: crate::diagnostics::peak_rss_bytes(),
    })
}

/// The cooling-halo config with no output (the benchmark never writes).
fn bench_config() -> Result<Config> {
    // the limiter would wake neighbours of the pinned particles into bins of their own and so
    // add steps with a handful of active particles; it is off so that every timed step gives
    // new forces to the same set
    let overrides = [
        "output.times = [1.0]".to_string(),
        "output.dir = \"/nonexistent\"".to_string(),
        "timestep.limiter = false".to_string(),
    ];
    Config::from_toml_str(CONFIG, Path::new("configs/cooling_halo.toml"), &overrides)
}

/// Particle indices from the centre outwards.
fn by_radius(p: &Particles) -> Vec<usize> {
    let r2: Vec<f64> = p.all.pos.iter().map(|x| x.norm_squared()).collect();
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|&a, &b| r2[a].total_cmp(&r2[b]).then(a.cmp(&b)));
    order
}

struct Timed {
    row: StepsRow,
    first_forces_seconds: f64,
    first_density_seconds: f64,
}

/// A fresh run with the `k` innermost particles pinned: its first forces, then `steps` timed steps.
fn time_pinned(cfg: &Config, particles: &Particles, order: &[usize], k: usize, steps: usize) -> Result<Timed> {
    let mut sim = Simulation::from_particles(cfg.clone(), particles.clone(), crate::math::Vec3::zeros())?;
    let mut pinned = vec![false; particles.len()];
    for &i in &order[..k] {
        pinned[i] = true;
    }
    let large = sim.timeline.max_bin;
    sim.pin_bins(BinPin { pinned, small: large.saturating_sub(PIN_DEPTH), large });
    let t0 = Instant::now();
    sim.start_quietly()?;
    let first_forces_seconds = t0.elapsed().as_secs_f64();
    let first_density_seconds = seconds_of(&sim.timers.totals(), "density");
    let before = sim.timers.totals();
    let (mut walls, mut active) = (Vec::with_capacity(steps), 0usize);
    for _ in 0..steps {
        let t0 = Instant::now();
        sim.step()?;
        walls.push(t0.elapsed().as_secs_f64());
        active += sim.active_count();
    }
    walls.sort_by(f64::total_cmp);
    let after = sim.timers.totals();
    let per_stage_seconds = after
        .iter()
        .map(|&(name, s)| (name.to_string(), (s - seconds_of(&before, name)) / steps as f64))
        .filter(|(_, s)| *s > 0.0)
        .collect();
    let row = StepsRow {
        pinned: k,
        active_mean: active as f64 / steps as f64,
        step_seconds: walls[walls.len() / 2],
        fraction_of_all_active: f64::NAN,
        per_stage_seconds,
    };
    Ok(Timed { row, first_forces_seconds, first_density_seconds })
}

fn seconds_of(totals: &[(&'static str, f64)], name: &str) -> f64 {
    totals.iter().find(|e| e.0 == name).map_or(0.0, |e| e.1)
}
