//! Thin binary: parse the command line, dispatch, map errors to exit codes.

use clap::Parser;
use galforge::cli::{BenchKind, Cli, Command, GasIcArgs, HaloArgs, IcProblem, IcUnits, TablesKind};
use galforge::config::Config;
use galforge::error::{Result, SimError};
use galforge::ic::hydro::{HydroIc, Tile};
use galforge::simulation::Simulation;
use galforge::units::Units;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn main() {
    return_large_blocks_to_the_system();
    // `galforge analyze ... | head` ends quietly, as command-line tools do, instead of
    // panicking on the closed pipe
    // SAFETY: setting a signal disposition before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let (comm, guard) = match galforge::parallel::Comm::from_environment() {
        Ok(c) => c,
        Err(msg) => {
            eprintln!("error: {msg}");
            std::process::exit(2);
        }
    };
    if galforge::parallel::set_world(comm).is_err() {
        unreachable!("the world is set once, here");
    }
    let comm = galforge::parallel::world();
    let result = dispatch(cli, comm);
    let Err(e) = result else {
        guard.finalize();
        return;
    };
    match e {
        // every rank reads the same command line, configuration and initial conditions, so
        // every rank meets the same bad input: rank 0 says so, once
        SimError::Usage(_) | SimError::Config { .. } | SimError::Input { .. } => {
            if comm.rank() == 0 {
                eprintln!("error: {e}");
            }
            guard.finalize(); // before the exit, which runs no destructors
            std::process::exit(e.exit_code());
        }
        // a failure during a run may be one rank's: it says so and ends every rank
        _ if comm.size() > 1 => {
            eprintln!("error: rank {}: {e}", comm.rank());
            comm.abort(e.exit_code());
        }
        _ => {
            eprintln!("error: {e}");
            guard.finalize();
            std::process::exit(e.exit_code());
        }
    }
}

/// Large per-step buffers (force lists, tree builds, snapshot fields) are allocated on worker
/// threads and freed on others; glibc keeps such memory in per-thread arenas, which added about
/// 120 bytes per particle to the peak of a 1e6-particle run. Serving blocks above 64 KiB with
/// mmap returns them to the system when freed.
fn return_large_blocks_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator tuning; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 16);
    }
}

fn dispatch(cli: Cli, comm: &galforge::parallel::Comm) -> Result<()> {
    let distributed = matches!(cli.command, Command::Run { .. } | Command::Bench { kind: BenchKind::Gravity { .. } });
    if comm.size() > 1 && !distributed {
        return Err(SimError::Usage(format!(
            "this command runs on one rank: on {} MPI ranks galforge runs `run CONFIG` (with --restart) \
             and `bench gravity` (issue 19 is in progress); start it without mpirun",
            comm.size()
        )));
    }
    match cli.command {
        Command::Run { config, set, restart, threads } => run(&config, &set, restart, threads),
        Command::Check { config, set } => {
            let cfg = Config::load(&config, &set)?;
            let stages = galforge::stages::from_config(&cfg)?.names();
            println!("{}: valid ({} stages: {})", config.display(), stages.len(), stages.join(", "));
            Ok(())
        }
        Command::Info { snapshot, json } => {
            let info = galforge::analysis::info::snapshot_info(&snapshot)?;
            if json {
                println!("{}", serde_json::to_string(&info).map_err(|e| SimError::Usage(e.to_string()))?);
            } else {
                print!("{}", info.text());
            }
            Ok(())
        }
        Command::Analyze(args) => galforge::analysis::analyze::run(&args),
        Command::Ic { problem } => ic(problem),
        Command::Study { kind } => study(kind),
        Command::Tables { kind: TablesKind::Cooling { out, wiersma, uvb, hydrogen_fraction } } => {
            tables_cooling(&out, wiersma, uvb, hydrogen_fraction)
        }
        Command::Bench { kind } => bench(kind, comm),
    }
}

/// A pool of `n` worker threads (0 = one per core). The run executes inside it, so parallel
/// loops start from a worker and small ones stay on that thread.
fn thread_pool(n: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| SimError::Usage(format!("--threads {n}: {e}")))
}

fn run(config: &Path, set: &[String], restart: Option<Option<PathBuf>>, threads: Option<usize>) -> Result<()> {
    let cfg = Config::load(config, set)?;
    let pool = thread_pool(threads.unwrap_or(cfg.run.threads))?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| SimError::Usage(format!("cannot install signal handler: {e}")))?;
    }
    let mut sim = match restart {
        Some(p) => {
            let path = p.unwrap_or_else(|| galforge::io::restart::newest_in(&cfg.output.dir));
            Simulation::from_checkpoint(cfg, &path)?
        }
        None => Simulation::new(cfg)?,
    };
    sim.set_stop_flag(stop);
    pool.install(|| sim.run())?;
    Ok(())
}

fn tables_cooling(
    out: &std::path::Path,
    wiersma: Option<std::path::PathBuf>,
    uvb: Option<std::path::PathBuf>,
    x: f64,
) -> Result<()> {
    use galforge::physics::cooling::{table, uvb::FG20_FILE};
    if !(x > 0.0 && x <= 1.0) {
        return Err(SimError::Usage(format!("--hydrogen-fraction {x}: must lie in (0, 1]")));
    }
    let tables = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tables");
    let source = wiersma.unwrap_or_else(|| tables.join(table::WIERSMA_SOURCE));
    let uvb = uvb.unwrap_or_else(|| tables.join(FG20_FILE));
    let (paths, residual) = table::write_all(out, &source, &uvb, x)?;
    for p in paths {
        println!("wrote {}", p.display());
    }
    println!("photoionisation equilibrium: largest relative residual of the electron balance {residual:.1e}");
    Ok(())
}

fn units_of(u: IcUnits) -> Units {
    match u {
        IcUnits::Dimensionless => Units::dimensionless(),
        IcUnits::Galactic => Units::galactic(),
    }
}

fn halo_ic(args: HaloArgs, profile: galforge::ic::spherical::Profile, name: &str) -> Result<()> {
    let units = units_of(args.units);
    let params = galforge::ic::spherical::SphericalParams {
        profile,
        n: args.n,
        mass: args.mass,
        scale_radius: args.scale_radius,
        g: units.g_internal,
        r_max: args.r_max,
        seed: args.seed,
    };
    let (p, stats) = galforge::ic::spherical::sample_with_stats(&params)?;
    galforge::ic::write_ics(&args.out, &p, units, galforge::math::Vec3::zeros(), false)?;
    println!(
        "{}: {name} sphere of {} particles, mass {:.6e} inside r_max = {:.4e}, particle mass {:.4e}; centre-of-mass offset {:.2e} removed",
        args.out.display(),
        p.len(),
        stats.sampled_mass,
        stats.r_max,
        stats.particle_mass,
        stats.com_pos.norm()
    );
    Ok(())
}

/// The tile of a gas problem: the glass of `--glass` (positions over its box side) or a lattice.
fn tile_of(args: &GasIcArgs) -> Result<Tile> {
    match &args.glass {
        Some(path) => glass_tile(path),
        None => Ok(Tile::lattice(1)),
    }
}

fn study(kind: galforge::cli::StudyKind) -> Result<()> {
    let galforge::cli::StudyKind::Overcooling { out, n_gas, t_end, snapshots, t_cold, seed, threads, reuse } = kind;
    let params = galforge::study::OvercoolingParams { out, n_gas, t_end, snapshots, t_cold, seed, reuse };
    thread_pool(threads)?.install(|| galforge::study::overcooling(&params))?;
    Ok(())
}

fn convert_ic(
    input: &Path,
    out: &Path,
    units: Option<galforge::cli::IcUnits>,
    periodic: bool,
    format: galforge::cli::ConvertFormat,
) -> Result<()> {
    let loaded = galforge::io::ics::read_particles(input)?;
    if format == galforge::cli::ConvertFormat::GadgetBinary {
        let h = &loaded.header;
        galforge::io::gadget_binary::write_gadget_binary(out, &loaded.particles, h.time, h.box_size.max())?;
        println!(
            "{} -> {}: {} (GADGET binary, SnapFormat 1)",
            input.display(),
            out.display(),
            galforge::particles::describe_counts(&loaded.particles.n_per_type())
        );
        return Ok(());
    }
    let units = match (loaded.header.units, units) {
        (Some(f), _) => f.to_units(),
        (None, Some(u)) => units_of(u),
        (None, None) => {
            return Err(SimError::input(input, "the file declares no units: give them with --units"));
        }
    };
    let b = loaded.header.box_size;
    if periodic && b.min() <= 0.0 {
        return Err(SimError::input(input, format!("Header/BoxSize = {b:?}: --periodic needs a positive box")));
    }
    galforge::ic::write_ics(out, &loaded.particles, units, b, periodic)?;
    println!(
        "{} -> {}: {} ({})",
        input.display(),
        out.display(),
        galforge::particles::describe_counts(&loaded.particles.n_per_type()),
        if periodic { "periodic" } else { "isolated" }
    );
    for note in &loaded.notes {
        println!("note: {note}");
    }
    Ok(())
}

fn disk_galaxy_ic(a: &galforge::cli::DiskGalaxyArgs) -> Result<()> {
    use galforge::ic::disk_galaxy::{make, DiskGalaxyParams, HaloShape};
    let defaults = DiskGalaxyParams::default();
    let params = DiskGalaxyParams {
        m200_msun: a.m200.unwrap_or(defaults.m200_msun),
        v200_kms: a.v200,
        spin: a.spin,
        concentration: a.concentration,
        h0: a.h0,
        halo: match a.halo {
            galforge::cli::DiskHaloArg::Hernquist => HaloShape::Hernquist,
            galforge::cli::DiskHaloArg::Nfw => HaloShape::Nfw,
        },
        disk_fraction: a.disk_fraction,
        bulge_fraction: a.bulge_fraction,
        gas_fraction: a.gas_fraction,
        disk_scale_length: a.disk_scale_length.unwrap_or(defaults.disk_scale_length),
        disk_height: a.disk_height,
        bulge_scale: a.bulge_scale,
        toomre_q: a.toomre_q,
        radial_dispersion: match a.radial_dispersion {
            galforge::cli::RadialDispersionArg::QProfile => galforge::ic::disk_galaxy::RadialDispersion::QProfile,
            galforge::cli::RadialDispersionArg::Scaled => galforge::ic::disk_galaxy::RadialDispersion::Scaled,
        },
        disk_phases: match a.disk_phases {
            galforge::cli::DiskPhasesArg::Local => galforge::ic::disk_galaxy::DiskPhases::Local,
            galforge::cli::DiskPhasesArg::Orbit => galforge::ic::disk_galaxy::DiskPhases::Orbit,
        },
        spherical_velocities: match a.spherical_velocities {
            galforge::cli::SphericalVelocitiesArg::Df => galforge::ic::disk_galaxy::SphericalVelocities::Df,
            galforge::cli::SphericalVelocitiesArg::Jeans => galforge::ic::disk_galaxy::SphericalVelocities::Jeans,
        },
        gas_temperature: a.gas_temperature,
        n_halo: a.n_halo,
        n_disk: a.n_disk,
        n_bulge: a.n_bulge,
        n_gas: a.n_gas,
        seed: a.seed,
        gamma: a.gamma,
    };
    let (p, s) = make(&params)?;
    galforge::ic::write_ics(&a.out, &p, Units::galactic(), galforge::math::Vec3::zeros(), false)?;
    let msun = Units::galactic().mass_g / galforge::units::MSUN_G;
    println!(
        "{}: disk galaxy, {} (galactic units)",
        a.out.display(),
        galforge::particles::describe_counts(&p.n_per_type())
    );
    println!("  r_200 = {:.2} kpc, V_200 = {:.1} km/s, halo scale length {:.2} kpc", s.r200, s.v200, s.halo_scale);
    if let Some(l) = a.spin {
        println!(
            "  disk scale length R_d = {:.4} kpc from spin lambda = {l} (Mo, Mao & White 1998: f_c = {:.4}, f_R = {:.4})",
            s.rd, s.f_c, s.f_r
        );
    }
    println!(
        "  masses [Msun]: halo {:.4e}, stellar disk {:.4e}, bulge {:.4e}, gas {:.4e}",
        s.m_halo * msun,
        s.m_stars * msun,
        s.m_bulge * msun,
        s.m_gas * msun
    );
    println!(
        "  v_c(2.2 R_d) = {:.1} km/s; stellar Q minimum {:.2} at R = {:.2} kpc (sigma_R^2 / sigma_z^2 = {:.2})",
        s.v_c_22, s.q_min, s.r_q_min, s.f_radial
    );
    println!("  gas: rms height {:.3} kpc at R_d after {} potential solves", s.gas_z_rms_rd, s.hse_solves);
    println!(
        "  Efstathiou, Lake & Negroponte (1982) epsilon_m = v_max / (G M_d / R_d)^(1/2) = {:.2}{}",
        s.eln,
        if s.eln < 1.1 { " (below 1.1: a bar is expected to form)" } else { "" }
    );
    if params.n_halo == 0 {
        println!(
            "  halo not sampled (--n-halo 0): run with this fixed potential in the config\n{}",
            galforge::ic::disk_galaxy::static_halo_toml(&params, &s)
        );
    }
    if s.negative_streaming > 0 {
        eprintln!("warning: {} disk particles had a negative mean streaming v_phi^2 (set to 0)", s.negative_streaming);
    }
    Ok(())
}

fn galaxy_halo_ic(a: &galforge::cli::GalaxyHaloArgs) -> Result<()> {
    use galforge::cli::{GasProfileArg, JProfileArg, UFromArg};
    use galforge::ic::galaxy_halo::{make, GalaxyHaloParams, JProfile, UFrom};
    let glass = match &a.glass {
        Some(path) => Some(glass_tile(path)?),
        None => None,
    };
    let params = GalaxyHaloParams {
        m200_msun: a.m200,
        concentration: a.concentration,
        h0: a.h0,
        baryon_fraction: a.baryon_fraction,
        core_radius_kpc: matches!(a.gas_profile, GasProfileArg::Cored).then_some(a.core_radius),
        spin: a.spin,
        j_profile: match a.j_profile {
            JProfileArg::Cylindrical => JProfile::Cylindrical,
            JProfileArg::Bullock => JProfile::Bullock { mu: a.bullock_mu },
        },
        dm_spin: a.dm_spin,
        n_dm: a.n_dm,
        n_gas: a.n_gas,
        seed: a.seed,
        gamma: a.gamma,
        glass,
        u_from: match a.u_from {
            UFromArg::SphDensity => UFrom::SphDensity,
            UFromArg::AnalyticDensity => UFrom::AnalyticDensity,
        },
    };
    let (p, s) = make(&params)?;
    galforge::ic::write_ics(&a.out, &p, Units::galactic(), galforge::math::Vec3::zeros(), false)?;
    let msun = Units::galactic().mass_g / galforge::units::MSUN_G;
    println!("{}: galaxy halo, {} gas + {} dark-matter particles (galactic units)", a.out.display(), a.n_gas, a.n_dm);
    println!("  r_200 = {:.2} kpc, V_200 = {:.1} km/s, r_s = {:.2} kpc", s.r200, s.v200, s.r_s);
    println!("  dark matter {:.4e} Msun, gas {:.4e} Msun (tails beyond r_200 included)", s.m_dm * msun, s.m_gas * msun);
    println!(
        "  particle masses: dark matter {:.4e} Msun, gas {:.4e} Msun, ratio {:.3}",
        s.m_dm_particle * msun,
        s.m_gas_particle * msun,
        s.mass_ratio
    );
    println!("  inside r_200: {} gas, {} dark-matter particles", s.n_gas_r200, s.n_dm_r200);
    println!(
        "  gas T = {:.3e} K at r_s, {:.3e} K at r_half = {:.1} kpc, {:.3e} K at r_200",
        s.t_rs_k, s.t_half_k, s.r_half_gas, s.t_r200_k
    );
    println!("  spin lambda': gas {:.4}, dark matter {:.4}", s.lambda_gas, s.lambda_dm);
    println!(
        "  suggested softening [kpc] (spacing inside r_200 / 50): dark matter {:.3}, gas {:.3}; Power et al. (2003) 4 r_200 / sqrt(N_200): {:.3}",
        s.eps_dm_spacing, s.eps_gas_spacing, s.eps_dm_power
    );
    println!(
        "  Steinmetz & White (1997) critical dark-matter particle mass at r_half: {:.3e} Msun",
        s.m_crit_two_body_msun
    );
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// A periodic glass cube read from `path`, as points in [0, 1)^3.
fn glass_tile(path: &Path) -> Result<Tile> {
    let loaded = galforge::io::ics::read_particles(path)?;
    let b = loaded.header.box_size;
    if !(b.x > 0.0 && b.x == b.y && b.x == b.z) {
        return Err(SimError::input(path, "a glass must be a periodic cube with Header/BoxSize > 0"));
    }
    let points = loaded.particles.all.pos.iter().map(|x| (x / b.x).map(|c| c.rem_euclid(1.0))).collect();
    Ok(Tile { points })
}

fn write_gas_ic(args: &GasIcArgs, ic: &HydroIc, what: &str) -> Result<()> {
    let periodic = ic.box_size.min() > 0.0;
    galforge::ic::write_ics(&args.out, &ic.particles, Units::dimensionless(), ic.box_size, periodic)?;
    let b = ic.box_size;
    println!("{}: {what}, {} gas particles, box {} x {} x {}", args.out.display(), ic.particles.len(), b.x, b.y, b.z);
    Ok(())
}

fn gas_ic(problem: IcProblem) -> Result<()> {
    use galforge::ic::hydro as h;
    let gamma = match &problem {
        IcProblem::Lattice { gas, .. }
        | IcProblem::Sod { gas }
        | IcProblem::Sedov { gas, .. }
        | IcProblem::Evrard { gas, .. }
        | IcProblem::Gresho { gas }
        | IcProblem::Kh { gas, .. }
        | IcProblem::Pancake { gas, .. }
        | IcProblem::WarpedPancake { gas, .. }
        | IcProblem::BossBodenheimer { gas, .. } => gas.gamma,
        _ => None,
    };
    if let Some(g) = gamma.filter(|g| g.is_nan() || *g <= 1.0) {
        return Err(SimError::Usage(format!("--gamma = {g}: must be greater than 1")));
    }
    let (args, ic, what) = match problem {
        IcProblem::Lattice { gas, side, rho, u } => {
            let ic = h::uniform_box(&tile_of(&gas)?, gas.n_side, side, rho, u)?;
            (gas, ic, "uniform periodic box")
        }
        IcProblem::Sod { gas } => {
            let ic = h::sod(&tile_of(&gas)?, gas.n_side, gas.gamma.unwrap_or(1.4))?;
            (gas, ic, "Sod shock tube (gamma 1.4 unless --gamma)")
        }
        IcProblem::Sedov { gas, energy, rho, p0, side, n_hot } => {
            let g = gas.gamma.unwrap_or(5.0 / 3.0);
            let blast = h::SedovParams { per_side: gas.n_side, side, rho, energy, p0, n_hot, gamma: g };
            let ic = h::sedov(&tile_of(&gas)?, &blast)?;
            (gas, ic, "Sedov-Taylor blast")
        }
        IcProblem::Evrard { gas, n } => {
            let ic = h::evrard(&tile_of(&gas)?, n, 1.0, 1.0)?;
            (gas, ic, "Evrard collapse (M = R = G = 1, u = 0.05)")
        }
        IcProblem::Gresho { gas } => {
            let ic = h::gresho(&tile_of(&gas)?, gas.n_side, gas.gamma.unwrap_or(5.0 / 3.0))?;
            (gas, ic, "Gresho-Chan vortex")
        }
        IcProblem::Kh { gas, amplitude, wavelengths, seed } => {
            let kh = h::KhParams { amplitude, wavelengths, seed, ..h::KhParams::default() };
            let ic = h::kelvin_helmholtz(&tile_of(&gas)?, gas.n_side, gas.gamma.unwrap_or(5.0 / 3.0), &kh)?;
            (gas, ic, "Kelvin-Helmholtz (McNally et al. 2012)")
        }
        IcProblem::BossBodenheimer { gas, n } => {
            let ic =
                galforge::ic::boss_bodenheimer::boss_bodenheimer(&tile_of(&gas)?, n, gas.gamma.unwrap_or(5.0 / 3.0))?;
            galforge::ic::write_ics(
                &gas.out,
                &ic.particles,
                galforge::ic::boss_bodenheimer::units(),
                ic.box_size,
                false,
            )?;
            println!(
                "{}: Boss-Bodenheimer isothermal collapse, {} gas particles (units 1e16 cm, M_sun, 1e4 cm/s)",
                gas.out.display(),
                ic.particles.len()
            );
            return Ok(());
        }
        IcProblem::Pancake { gas, amplitude, mach, width } => {
            let gamma = gas.gamma.unwrap_or(5.0 / 3.0);
            let p = galforge::ic::pancake::PancakeParams { per_side: gas.n_side, width, amplitude, mach, gamma };
            let ic = galforge::ic::pancake::pancake(&tile_of(&gas)?, &p)?;
            (gas, ic, "plane-wave pancake collapse")
        }
        IcProblem::WarpedPancake { gas, amplitude, warp, shear, mach, width } => {
            use galforge::ic::warped_pancake as wp;
            let gamma = gas.gamma.unwrap_or(5.0 / 3.0);
            let flow = wp::WarpedFlow { amplitude, warp, shear };
            let p = wp::WarpedPancakeParams { per_side: gas.n_side, width, flow, mach, gamma };
            let ic = wp::warped_pancake(&tile_of(&gas)?, &p)?;
            let (t_c, _) = flow.caustic();
            println!("warped pancake: the first caustic forms at t_c = {t_c:.7}");
            (gas, ic, "warped planar collapse with vorticity")
        }
        other => return Err(SimError::Usage(format!("not a gas problem: {other:?}"))),
    };
    write_gas_ic(&args, &ic, what)
}

/// `galforge ic cooling-halo`: write the halo in galactic units and print its figures.
fn cooling_halo_ic(out: &Path, params: &galforge::ic::cooling_halo::CoolingHaloParams) -> Result<()> {
    use galforge::ic::cooling_halo as ch;
    let (p, s) = ch::make(params)?;
    let units = Units::galactic();
    galforge::ic::write_ics(out, &p, units, galforge::math::Vec3::zeros(), false)?;
    let mu = 0.59;
    println!(
        "{}: rotating isothermal gas halo, {} gas particles of mass {:.4e} [1e10 Msun], for v_c = {} km/s\n  r_vir = {:.4} kpc, M_gas = {:.4e} [1e10 Msun] (halo {:.4e}), u = {:.4e} (km/s)^2, T = {:.4e} K (mu = {mu})\n  J_z = {:.4e} [1e10 Msun kpc km/s] (target {:.4e}), lambda = {:.5} (target {})",
        out.display(),
        p.len(),
        s.particle_mass,
        params.v_circ,
        s.r_vir,
        s.m_gas,
        s.m_halo,
        s.u,
        ch::temperature(s.u, params.gamma, mu, units),
        s.j_measured.z,
        s.j_target,
        s.lambda_measured,
        params.spin
    );
    Ok(())
}

fn glass_ic(out: &Path, n_side: usize, iterations: usize, seed: u64) -> Result<()> {
    if !(4..=256).contains(&n_side) {
        return Err(SimError::Usage(format!("--n-side = {n_side}: must be between 4 and 256")));
    }
    let params = galforge::ic::glass::GlassParams { n_side, iterations, seed, neighbours: 64.0 };
    let (tile, stats) = galforge::ic::glass::make_glass(&params)?;
    let n = tile.points.len();
    let m = 1.0 / n as f64;
    let p = galforge::ic::hydro::gas_particles(
        tile.points,
        vec![galforge::math::Vec3::zeros(); n],
        vec![m; n],
        vec![1.0; n],
    );
    galforge::ic::write_ics(out, &p, Units::dimensionless(), galforge::math::Vec3::repeat(1.0), true)?;
    println!(
        "{}: glass of {n} points in the periodic unit cube; density scatter {:.4} -> {:.4} after {} iterations",
        out.display(),
        stats.scatter_initial,
        stats.scatter_final,
        stats.iterations
    );
    Ok(())
}

/// The particle count an IC request will make (lattice and Sedov: --n-side per box side; an
/// upper bound for Sod, Gresho and KH, whose boxes hold at most two unit volumes at --n-side per
/// unit length), the option that sets it, and the peak bytes per particle.
fn ic_size(problem: &IcProblem) -> (u128, String, u64) {
    use galforge::ic::{IC_BYTES_PER_DM, IC_BYTES_PER_GAS, IC_BYTES_PER_GLASS_POINT};
    let cube = |k: usize| (k as u128).pow(3);
    match problem {
        IcProblem::Glass { n_side, .. } => (cube(*n_side), format!("--n-side {n_side}"), IC_BYTES_PER_GLASS_POINT),
        // --n-side particles along each side of the box, whatever its length
        IcProblem::Lattice { gas, .. } | IcProblem::Sedov { gas, .. } => {
            (cube(gas.n_side), format!("--n-side {}", gas.n_side), IC_BYTES_PER_GAS)
        }
        IcProblem::Sod { gas }
        | IcProblem::Gresho { gas }
        | IcProblem::Kh { gas, .. }
        | IcProblem::Pancake { gas, .. }
        | IcProblem::WarpedPancake { gas, .. } => {
            (2 * cube(gas.n_side), format!("--n-side {}", gas.n_side), IC_BYTES_PER_GAS)
        }
        IcProblem::Evrard { n, .. } | IcProblem::CoolingHalo { n, .. } | IcProblem::BossBodenheimer { n, .. } => {
            (*n as u128, format!("--n {n}"), IC_BYTES_PER_GAS)
        }
        IcProblem::GalaxyHalo(a) => {
            (a.n_gas as u128 + a.n_dm as u128, format!("--n-gas {} --n-dm {}", a.n_gas, a.n_dm), IC_BYTES_PER_GAS)
        }
        IcProblem::DiskGalaxy(a) => {
            let n = [a.n_gas, a.n_halo, a.n_disk, a.n_bulge].iter().map(|&n| n as u128).sum();
            (
                n,
                format!("--n-gas {} --n-halo {} --n-disk {} --n-bulge {}", a.n_gas, a.n_halo, a.n_disk, a.n_bulge),
                IC_BYTES_PER_GAS,
            )
        }
        IcProblem::Plummer { halo } | IcProblem::Hernquist { halo } | IcProblem::Nfw { halo, .. } => {
            (halo.n as u128, format!("--n {}", halo.n), IC_BYTES_PER_DM)
        }
        IcProblem::Orbit { n, .. } => (*n as u128, format!("--n {n}"), IC_BYTES_PER_DM),
        // the input file's particles are counted when it is read
        IcProblem::Convert { input, .. } => (0, input.display().to_string(), IC_BYTES_PER_GAS),
    }
}

fn ic(problem: IcProblem) -> Result<()> {
    use galforge::ic::spherical::Profile;
    let (particles, what, bytes) = ic_size(&problem);
    galforge::ic::check_memory(&what, particles, bytes)?;
    match problem {
        IcProblem::Glass { out, n_side, iterations, seed } => glass_ic(&out, n_side, iterations, seed),
        p @ (IcProblem::Lattice { .. }
        | IcProblem::Sod { .. }
        | IcProblem::Sedov { .. }
        | IcProblem::Evrard { .. }
        | IcProblem::Gresho { .. }
        | IcProblem::Kh { .. }
        | IcProblem::Pancake { .. }
        | IcProblem::WarpedPancake { .. }
        | IcProblem::BossBodenheimer { .. }) => gas_ic(p),
        IcProblem::CoolingHalo { out, n, seed, v_circ, h0, omega_m, baryon_fraction, spin, gamma } => {
            let g = Units::galactic().g_internal;
            let params = galforge::ic::cooling_halo::CoolingHaloParams {
                n,
                seed,
                v_circ,
                h0,
                omega_m,
                baryon_fraction,
                spin,
                gamma,
                g,
            };
            cooling_halo_ic(&out, &params)
        }
        IcProblem::GalaxyHalo(args) => galaxy_halo_ic(&args),
        IcProblem::DiskGalaxy(args) => disk_galaxy_ic(&args),
        IcProblem::Convert { input, out, units, periodic, format } => convert_ic(&input, &out, units, periodic, format),
        IcProblem::Plummer { halo } => halo_ic(halo, Profile::Plummer, "Plummer"),
        IcProblem::Hernquist { halo } => halo_ic(halo, Profile::Hernquist, "Hernquist"),
        IcProblem::Nfw { halo, concentration, r_decay } => {
            let profile = match r_decay {
                Some(d) => Profile::Nfw { concentration, r_decay_over_rs: d },
                None => Profile::nfw(concentration),
            };
            halo_ic(halo, profile, "NFW")
        }
        IcProblem::Orbit { out, n, a, e, central_mass, particle_mass, seed, units } => {
            let units = units_of(units);
            let params = galforge::ic::orbit::OrbitParams {
                n,
                semi_major: a,
                eccentricity: e,
                central_mass,
                particle_mass,
                g: units.g_internal,
                seed,
            };
            let p = galforge::ic::orbit::make(&params)?;
            galforge::ic::write_ics(&out, &p, units, galforge::math::Vec3::zeros(), false)?;
            println!("{}: {} test particles on Kepler orbits", out.display(), p.len());
            Ok(())
        }
    }
}

/// Print a benchmark result as one JSON object or as its text report.
fn report<T: serde::Serialize>(r: &T, json: bool, text: impl FnOnce(&T) -> String) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(r).map_err(|e| SimError::Usage(e.to_string()))?);
    } else {
        println!("{}", text(r));
    }
    Ok(())
}

fn bench(kind: BenchKind, comm: &galforge::parallel::Comm) -> Result<()> {
    match kind {
        BenchKind::Gravity { params, threads, json } => {
            let r = thread_pool(threads)?.install(|| galforge::bench::gravity(&params, comm))?;
            if comm.rank() == 0 {
                report(&r, json, |r| r.text())?;
            }
            Ok(())
        }
        BenchKind::Hydro { params, threads, json } => {
            let r = thread_pool(threads)?.install(|| galforge::bench::hydro(&params))?;
            report(&r, json, |r| r.text())
        }
        BenchKind::Steps { params, threads, json } => {
            let r = thread_pool(threads)?.install(|| galforge::bench::steps::steps(&params))?;
            report(&r, json, |r| r.text())
        }
    }
}
