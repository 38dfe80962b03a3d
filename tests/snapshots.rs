//! Snapshots: galforge reads back what it writes; it reads GADGET-layout initial conditions
//! written by other tools (MassTable masses, 32-bit IDs, floats, missing optional fields);
//! yt and pynbody load its snapshots with every particle inside yt's domain, for isolated and
//! periodic runs; `info --json` prints one JSON object.

mod common;
use common::*;
use galforge::io::ics::read_particles;
use galforge::math::Vec3;
use galforge::particles::{Common, Gas, Particles};
use std::path::Path;

fn sample_particles(n_gas: usize, n_dm: usize) -> Particles {
    let n = n_gas + n_dm;
    let mut all = Common::with_len(n);
    for i in 0..n {
        let x = i as f64;
        all.pos[i] = Vec3::new((0.37 * x).sin(), (0.11 * x).cos() * 2.0, 0.01 * x - 0.3);
        all.vel[i] = Vec3::new(0.5 - 0.01 * x, 0.2, -0.1 * (x * 0.3).sin());
        all.mass[i] = 1.0 + 0.001 * x;
        all.id[i] = 1000 + 7 * i as u64;
    }
    let mut gas = Gas::with_len(n_gas);
    for (k, u) in gas.u.iter_mut().enumerate() {
        *u = 0.1 + k as f64;
    }
    Particles::new(n_gas, all, gas)
}

#[test]
fn write_read_round_trip_is_exact_up_to_shift() {
    let tmp = scratch();
    let path = tmp.path().join("ics.hdf5");
    let p = sample_particles(5, 7);
    galforge::ic::write_ics(&path, &p, galforge::units::Units::galactic(), galforge::math::Vec3::zeros(), false)
        .unwrap();
    let back = read_particles(&path).unwrap();
    let q = back.particles;
    assert_eq!(q.n_gas, 5);
    assert_eq!(q.all.id, p.all.id);
    assert_eq!(q.all.mass, p.all.mass);
    assert_eq!(q.all.vel, p.all.vel);
    assert_eq!(q.gas.u, p.gas.u);
    for i in 0..p.len() {
        // Coordinates are stored with Header/Shift added; subtracting it costs at most an ulp
        assert!((q.all.pos[i] - p.all.pos[i]).norm() < 1e-14 * back.header.box_size.max());
    }
    assert!(back.notes.is_empty(), "{:?}", back.notes);
    q.check_lengths().unwrap();
}

/// A file as another tool would write it: no Masses (MassTable), float32 values, 32-bit
/// signed IDs, no Velocities for dark matter, no IDs for gas, no Shift.
fn foreign_file(path: &Path) {
    let f = hdf5::File::create(path).unwrap();
    let h = f.create_group("Header").unwrap();
    h.new_attr::<i32>().shape(6).create("NumPart_ThisFile").unwrap().write(&[2i32, 3, 0, 0, 0, 0]).unwrap();
    h.new_attr::<f64>().shape(6).create("MassTable").unwrap().write(&[0.0, 2.5, 0.0, 0.0, 0.0, 0.0]).unwrap();
    h.new_attr::<f64>().create("Time").unwrap().write_scalar(&0.25).unwrap();
    h.new_attr::<f64>().create("BoxSize").unwrap().write_scalar(&100.0).unwrap();
    let g0 = f.create_group("PartType0").unwrap();
    let pos0 = ndarray::Array2::from_shape_vec((2, 3), vec![1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
    g0.new_dataset_builder().with_data(&pos0).create("Coordinates").unwrap();
    g0.new_dataset_builder().with_data(&ndarray::Array2::<f32>::zeros((2, 3))).create("Velocities").unwrap();
    g0.new_dataset_builder().with_data(&[0.5f32, 0.25]).create("Masses").unwrap();
    g0.new_dataset_builder().with_data(&[10.0f32, 20.0]).create("InternalEnergy").unwrap();
    let g1 = f.create_group("PartType1").unwrap();
    let pos1 = ndarray::Array2::from_shape_vec((3, 3), vec![-1.0f32, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 7.5]).unwrap();
    g1.new_dataset_builder().with_data(&pos1).create("Coordinates").unwrap();
    g1.new_dataset_builder().with_data(&[7i32, 8, 9]).create("ParticleIDs").unwrap();
}

#[test]
fn reads_initial_conditions_of_other_tools() {
    let tmp = scratch();
    let path = tmp.path().join("foreign.hdf5");
    foreign_file(&path);
    let l = read_particles(&path).unwrap();
    let p = &l.particles;
    assert_eq!((p.n_gas, p.n_dm()), (2, 3));
    assert_eq!(p.all.mass, vec![0.5, 0.25, 2.5, 2.5, 2.5], "gas masses from the dataset, dark matter from MassTable");
    assert_eq!(&p.all.id[2..], &[7, 8, 9]);
    assert_eq!(&p.all.id[..2], &[1, 2], "missing gas IDs are numbered");
    assert_eq!(p.all.pos[4], Vec3::new(0.0, 0.0, 7.5));
    assert_eq!(p.gas.u, vec![10.0, 20.0]);
    assert_eq!(l.header.time, 0.25);
    assert!(l.notes.iter().any(|n| n.contains("/PartType1/Velocities missing")), "{:?}", l.notes);
    assert!(l.notes.iter().any(|n| n.contains("/PartType0/ParticleIDs missing")), "{:?}", l.notes);
    // and a run starts from it, printing the notes in its log
    let out = tmp.path().join("out");
    let o = run_with("configs/kepler.toml", &path, &out, &["time.t_end=0.5", "external.kind=none"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("Velocities missing; set to zero"));
    assert!(out.join("snapshot_0001.hdf5").exists());
}

#[test]
fn info_json_is_one_object_with_the_summary() {
    let tmp = scratch();
    let path = tmp.path().join("foreign.hdf5");
    foreign_file(&path);
    let o = galforge_ok(&["info", "--json", s(&path)]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["n_gas"], 2);
    assert_eq!(v["n_dm"], 3);
    assert_eq!(v["total_mass"], 8.25);
    assert_eq!(v["time"], 0.25);
    assert_eq!(v["thermal_energy"], 0.5 * 10.0 + 0.25 * 20.0);
    assert_eq!(v["bbox_min"][1], -2.0);
    assert_eq!(v["bbox_max"][2], 7.5);
    assert!(v["potential_energy"].is_null(), "no Potential dataset, no potential energy");
    let o = galforge_ok(&["info", s(&path)]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("dark matter 3"));
}

#[test]
fn fields_are_written_only_once_computed() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    orbit_ics(&ics, &["--n", "3"]);
    let f = galforge::io::ics::open_hdf5(&ics).unwrap();
    let g = f.group("PartType1").unwrap();
    assert!(g.dataset("Potential").is_err() && g.dataset("Acceleration").is_err(), "ICs have no forces yet");
    let out = tmp.path().join("out");
    run_with("configs/kepler.toml", &ics, &out, &["time.t_end=0.2"]);
    let f = galforge::io::ics::open_hdf5(&out.join("snapshot_0001.hdf5")).unwrap();
    let g = f.group("PartType1").unwrap();
    let phi: Vec<f64> = g.dataset("Potential").unwrap().read_raw().unwrap();
    let pos: Vec<f64> = g.dataset("Coordinates").unwrap().read_raw().unwrap();
    let shift: Vec<f64> = f.group("Header").unwrap().attr("Shift").unwrap().read_raw().unwrap();
    for k in 0..3 {
        let r = ((pos[3 * k] - shift[0]).powi(2)
            + (pos[3 * k + 1] - shift[1]).powi(2)
            + (pos[3 * k + 2] - shift[2]).powi(2))
        .sqrt();
        assert!((phi[k] + 1.0 / r).abs() < 1e-12, "Potential is -GM/r of the point mass");
    }
    let ds = g.dataset("Coordinates").unwrap();
    let desc = galforge::io::h5::read_attr_str(&ds, "Description").unwrap();
    assert!(!desc.is_empty());
    let to_cgs: f64 = ds.attr("to_cgs").unwrap().read_scalar().unwrap();
    assert_eq!(to_cgs, 1.0, "dimensionless units");
    let params = f.group("Parameters").unwrap();
    let t_end = galforge::io::h5::read_attr_str(&params, "time:t_end").unwrap();
    assert_eq!(t_end, "0.2");
    assert!(out.join("used_config.toml").exists());
}

fn check_readers(files: &[&Path]) {
    let mut args = vec![root().join("tools/check_readers.py").to_str().unwrap().to_string()];
    args.extend(files.iter().map(|f| f.to_str().unwrap().to_string()));
    let o = std::process::Command::new(python()).args(&args).output().expect("python");
    let out = String::from_utf8_lossy(&o.stdout);
    println!("{out}");
    assert!(o.status.success(), "reader check failed:\n{out}\n{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(out.lines().filter(|l| l.starts_with("ok ")).count(), files.len());
}

/// Both layouts in one test, so only one Python process runs at a time (yt and matplotlib
/// create their caches on first use).
#[test]
fn yt_and_pynbody_load_isolated_and_periodic_snapshots() {
    let (tmp_a, mut files) = isolated_snapshots();
    let (tmp_b, more) = periodic_snapshots();
    files.extend(more);
    let refs: Vec<&Path> = files.iter().map(|p| p.as_path()).collect();
    check_readers(&refs);
    drop((tmp_a, tmp_b));
}

fn isolated_snapshots() -> (tempfile::TempDir, Vec<std::path::PathBuf>) {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    orbit_ics(&ics, &["--n", "50", "--a", "0.5,1.0,2.0", "--e", "0.9", "--units", "galactic", "--central-mass", "100"]);
    let out = tmp.path().join("out");
    // galactic units, a point mass of 1e12 Msun; eccentric orbits swing far from the centre
    run_with(
        "configs/kepler.toml",
        &ics,
        &out,
        &[
            "units.system=galactic",
            "external.mass=100",
            "time.t_end=0.01",
            "time.dt_max=0.001",
            "output.interval=0.005",
            "output.log_every=1000",
        ],
    );
    let files = vec![ics, out.join("snapshot_0000.hdf5"), out.join("snapshot_0002.hdf5")];
    (tmp, files)
}

fn periodic_snapshots() -> (tempfile::TempDir, Vec<std::path::PathBuf>) {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    // gas and dark matter streaming through a periodic box of side 4
    let mut p = sample_particles(20, 30);
    for x in &mut p.all.pos {
        *x = x.map(|c| (c + 2.0).rem_euclid(4.0));
    }
    galforge::ic::write_ics(&ics, &p, galforge::units::Units::dimensionless(), galforge::math::Vec3::repeat(4.0), true)
        .unwrap();
    let out = tmp.path().join("out");
    run_with(
        "configs/kepler.toml",
        &ics,
        &out,
        &["run.boundary=periodic", "external.kind=none", "time.t_end=8.0", "output.interval=4.0"],
    );
    let last = read_particles(&out.join("snapshot_0002.hdf5")).unwrap();
    assert_eq!(last.header.box_size, galforge::math::Vec3::repeat(4.0));
    assert!(
        last.particles.all.pos.iter().all(|x| x.iter().all(|&c| (0.0..4.0).contains(&c))),
        "positions wrapped into the box"
    );
    // free streaming: x(t) = x0 + v t wrapped, exact up to rounding
    for i in 0..p.len() {
        let j = last.particles.all.id.iter().position(|&id| id == p.all.id[i]).unwrap();
        let expect = (p.all.pos[i] + p.all.vel[i] * 8.0).map(|c| c.rem_euclid(4.0));
        let d = (last.particles.all.pos[j] - expect).map(|c| c - 4.0 * (c / 4.0).round());
        assert!(d.norm() < 1e-9, "particle {} at {:?}, expected {:?}", p.all.id[i], last.particles.all.pos[j], expect);
    }
    let files = vec![ics, out.join("snapshot_0001.hdf5"), out.join("snapshot_0002.hdf5")];
    (tmp, files)
}
