//! `galforge study overcooling`: the cooling-overestimate study of Springel & Hernquist (2002,
//! MNRAS 333, 649, section 4.3). The same rotating gas halo in a live NFW halo
//! (`ic galaxy-halo`, the defaults of configs/disk_galaxy.toml) is run with the three SPH
//! formulations at several resolutions, one run after the other; then the cold-gas mass and the
//! cold gas's specific angular momentum are measured in every snapshot (`analyze galaxy`), and
//! the cold mass at the end of the energy and entropy runs is divided by that of the
//! entropy-conserving run, per resolution.
//!
//! SH02 found that the thermal-energy equation overcools haloes resolved by up to a few
//! thousand particles, and that the formulations converge as N grows. This module measures; it
//! compares with nothing and tunes nothing.
//!
//! Output in DIR: `n<N>/ics.hdf5` and `n<N>/<formulation>/` (each run's snapshots, log and
//! diagnostics), `overcooling.csv` (every snapshot), `overcooling.md` (the end-of-run table),
//! `overcooling.png` (cold fraction and cold-gas j against time, one panel pair per
//! resolution).

use crate::analysis::analyze::galaxy::{cold_gas_history, ColdGasPoint};
use crate::analysis::plot::{Figure, Panel, Series, BLACK, BLUE, RED};
use crate::config::Config;
use crate::error::{Result, SimError};
use crate::ic::galaxy_halo::{make, GalaxyHaloParams};
use crate::ic::glass::{make_glass, GlassParams};
use crate::simulation::Simulation;
use crate::units::Units;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The configuration every run starts from (configs/disk_galaxy.toml, embedded).
const BASE_CONFIG: &str = include_str!("../configs/disk_galaxy.toml");
/// The formulations compared, by their configuration names.
pub const FORMULATIONS: [&str; 3] = ["entropy-conservative", "entropy", "energy"];
/// Cold-gas j is drawn only where the cold gas is at least this fraction of the gas (at t = 0
/// the few coldest particles are the outermost, with the largest j).
const MIN_COLD_FRACTION_FOR_J: f64 = 0.005;
/// Points per side of the glass the gas is mapped from.
const GLASS_SIDE: usize = 16;

/// What to run.
#[derive(Debug, Clone)]
pub struct OvercoolingParams {
    pub out: PathBuf,
    /// Gas particle counts; each run has as many dark-matter particles.
    pub n_gas: Vec<usize>,
    /// End time [internal time, 0.978 Gyr].
    pub t_end: f64,
    /// Snapshots after t = 0.
    pub snapshots: usize,
    /// Cold below this temperature [K].
    pub t_cold: f64,
    pub seed: u64,
    /// Keep runs already complete in `out` (all their snapshots present) instead of rerunning.
    pub reuse: bool,
}

/// One run's history.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunHistory {
    pub n_gas: usize,
    pub formulation: String,
    pub wall_seconds: f64,
    pub points: Vec<ColdGasPoint>,
}

fn validate(p: &OvercoolingParams) -> Result<()> {
    if p.n_gas.is_empty() || p.n_gas.iter().any(|&n| n < 100) {
        return Err(SimError::Usage(format!("--n-gas {:?}: give one or more counts of at least 100", p.n_gas)));
    }
    if !(p.t_end > 0.0 && p.t_end.is_finite()) {
        return Err(SimError::Usage(format!("--t-end {}: must be positive", p.t_end)));
    }
    if p.snapshots == 0 {
        return Err(SimError::Usage("--snapshots 0: at least one snapshot after t = 0 is needed".into()));
    }
    Ok(())
}

/// Run the study and write its table and figure; returns every run's history.
pub fn overcooling(p: &OvercoolingParams) -> Result<Vec<RunHistory>> {
    validate(p)?;
    std::fs::create_dir_all(&p.out).map_err(|e| SimError::output(&p.out, e))?;
    let base = p.out.join("disk_galaxy.toml");
    std::fs::write(&base, BASE_CONFIG).map_err(|e| SimError::output(&base, e))?;
    // the glass only when some resolution needs new initial conditions (not for --reuse of
    // complete runs)
    let mut glass = None;
    let total = p.n_gas.len() * FORMULATIONS.len();
    let mut done = 0;
    let mut histories = Vec::new();
    for &n in &p.n_gas {
        let dir = p.out.join(format!("n{n}"));
        let ics = dir.join("ics.hdf5");
        let complete = |f: &str| p.reuse && snapshots_in(&dir.join(f)).is_ok_and(|v| v.len() == p.snapshots + 1);
        if !FORMULATIONS.iter().all(|f| complete(f)) {
            if glass.is_none() {
                let gp = GlassParams { n_side: GLASS_SIDE, iterations: 100, seed: p.seed, neighbours: 64.0 };
                glass = Some(make_glass(&gp)?.0);
            }
            let params =
                GalaxyHaloParams { n_dm: n, n_gas: n, seed: p.seed, glass: glass.clone(), ..Default::default() };
            let (particles, _) = make(&params)?;
            crate::ic::write_ics(&ics, &particles, Units::galactic(), crate::math::Vec3::zeros(), false)?;
        }
        for f in FORMULATIONS {
            done += 1;
            let run_dir = dir.join(f);
            let start = std::time::Instant::now();
            if complete(f) {
                println!("[{done}/{total}] N_gas = N_dm = {n}, {f}: complete in {}, reused", run_dir.display());
            } else {
                println!(
                    "[{done}/{total}] N_gas = N_dm = {n}, {f}: running to t = {} in {}",
                    p.t_end,
                    run_dir.display()
                );
                run_one(&base, &ics, &run_dir, f, p)?;
            }
            let wall_seconds = wall_time(&run_dir).unwrap_or_else(|| start.elapsed().as_secs_f64());
            let points = cold_gas_history(&snapshots_in(&run_dir)?, p.t_cold)?;
            if let Some(last) = points.last() {
                println!(
                    "[{done}/{total}] done in {wall_seconds:.1} s: cold fraction {:.4} at t = {:.3}",
                    last.cold_fraction, last.time
                );
            }
            histories.push(RunHistory { n_gas: n, formulation: f.to_string(), wall_seconds, points });
        }
    }
    write_csv(&p.out.join("overcooling.csv"), &histories)?;
    let table = markdown_table(&histories, &p.n_gas);
    let md = p.out.join("overcooling.md");
    std::fs::write(&md, &table).map_err(|e| SimError::output(&md, e))?;
    print!("{table}");
    figure(&histories, &p.n_gas).save_png(&p.out.join("overcooling.png"))?;
    Ok(histories)
}

/// One run of configs/disk_galaxy.toml with `formulation`, to `p.t_end`, into `dir`.
fn run_one(base: &Path, ics: &Path, dir: &Path, formulation: &str, p: &OvercoolingParams) -> Result<()> {
    let sets = vec![
        format!("ics.file={}", ics.display()),
        format!("output.dir={}", dir.display()),
        format!("hydro.formulation=\"{formulation}\""),
        format!("time.t_end={}", p.t_end),
        format!("output.interval={}", p.t_end / p.snapshots as f64),
        format!("run.name=\"overcooling-{formulation}\""),
        // Springel & Hernquist's comparison has no Jeans floor: keep the formulations alone
        "jeans.action=\"off\"".to_string(),
    ];
    let cfg = Config::load(base, &sets)?;
    let mut sim = Simulation::new(cfg)?;
    sim.run()?;
    Ok(())
}

/// The run's wall time from the "timers (total X s)" line its log ends with.
fn wall_time(dir: &Path) -> Option<f64> {
    let log = std::fs::read_to_string(dir.join("galforge.log")).ok()?;
    let line = log.lines().rev().find(|l| l.starts_with("timers (total "))?;
    line.trim_start_matches("timers (total ").split(' ').next()?.parse().ok()
}

/// The snapshot files of a run folder, in order.
fn snapshots_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| SimError::input(dir, e.to_string()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("snapshot_") && n.ends_with(".hdf5"))
        })
        .collect();
    v.sort();
    Ok(v)
}

fn write_csv(path: &Path, h: &[RunHistory]) -> Result<()> {
    let mut s = String::from("n_gas,formulation,time,cold_mass,cold_fraction,j_cold,j_ratio\n");
    for r in h {
        for q in &r.points {
            let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.6e}"));
            let _ = writeln!(
                s,
                "{},{},{:.6},{:.6e},{:.6e},{},{}",
                r.n_gas,
                r.formulation,
                q.time,
                q.cold_mass,
                q.cold_fraction,
                opt(q.j_cold),
                opt(q.j_ratio)
            );
        }
    }
    std::fs::write(path, s).map_err(|e| SimError::output(path, e))
}

/// Cold mass at the end of the run of `n` with formulation `f`.
fn final_cold<'a>(h: &'a [RunHistory], n: usize, f: &str) -> Option<&'a ColdGasPoint> {
    h.iter().find(|r| r.n_gas == n && r.formulation == f).and_then(|r| r.points.last())
}

/// The end-of-run table: cold mass and fraction per formulation, the ratios to the
/// entropy-conserving run, cold-gas j / initial j, and wall times.
pub fn markdown_table(h: &[RunHistory], n_gas: &[usize]) -> String {
    let mut s = String::from(
        "| N_gas | t_end | cold fraction: entropy-conservative | entropy | energy | cold mass energy / e.-c. | entropy / e.-c. | j_cold/j_init (e.-c., entropy, energy) | wall s (e.-c., entropy, energy) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for &n in n_gas {
        let pts: Vec<Option<&ColdGasPoint>> = FORMULATIONS.iter().map(|f| final_cold(h, n, f)).collect();
        let frac = |k: usize| pts[k].map_or("-".to_string(), |q| format!("{:.4}", q.cold_fraction));
        let ratio = |k: usize| match (pts[k], pts[0]) {
            (Some(a), Some(b)) if b.cold_mass > 0.0 => format!("{:.3}", a.cold_mass / b.cold_mass),
            _ => "-".into(),
        };
        let jr: Vec<String> =
            pts.iter().map(|q| q.and_then(|q| q.j_ratio).map_or("-".into(), |v| format!("{v:.3}"))).collect();
        let wall: Vec<String> = FORMULATIONS
            .iter()
            .map(|f| {
                h.iter()
                    .find(|r| r.n_gas == n && r.formulation == *f)
                    .map_or("-".into(), |r| format!("{:.0}", r.wall_seconds))
            })
            .collect();
        let t = pts[0].map_or(0.0, |q| q.time);
        let _ = writeln!(
            s,
            "| {n} | {t:.3} | {} | {} | {} | {} | {} | {} | {} |",
            frac(0),
            frac(1),
            frac(2),
            ratio(2),
            ratio(1),
            jr.join(", "),
            wall.join(", ")
        );
    }
    s
}

/// Cold fraction and cold-gas j against time: one pair of panels per resolution, one line per
/// formulation.
fn figure(h: &[RunHistory], n_gas: &[usize]) -> Figure {
    let colours = [BLACK, BLUE, RED];
    let mut panels = Vec::new();
    for &n in n_gas {
        let mut frac = Panel::new(&format!("N_gas = {n}: cold fraction"), "t [0.978 Gyr]", "M_cold / M_gas");
        let mut jp = Panel::new(&format!("N_gas = {n}: cold-gas j"), "t [0.978 Gyr]", "j_cold [kpc km/s]");
        for (f, c) in FORMULATIONS.iter().zip(colours) {
            if let Some(r) = h.iter().find(|r| r.n_gas == n && r.formulation == *f) {
                let t: Vec<f64> = r.points.iter().map(|q| q.time).collect();
                let y: Vec<f64> = r.points.iter().map(|q| q.cold_fraction).collect();
                frac = frac.with(Series::line(t, y, c, 2, f));
                let (tj, j): (Vec<f64>, Vec<f64>) = r
                    .points
                    .iter()
                    .filter(|q| q.cold_fraction >= MIN_COLD_FRACTION_FOR_J)
                    .filter_map(|q| q.j_cold.map(|j| (q.time, j)))
                    .unzip();
                jp = jp.with(Series::line(tj, j, c, 2, f));
            }
        }
        panels.push(frac);
        panels.push(jp);
    }
    Figure::new(1200, 420 * n_gas.len() as u32, 2, panels)
}
