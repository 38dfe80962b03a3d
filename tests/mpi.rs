//! Distributed runs under `mpirun -np 2` (built with `--features mpi`, as tools/test.sh does;
//! without the feature this file holds no tests). Open MPI refuses to start as root unless
//! told it may, so the launcher gets the two environment variables it documents.
#![cfg(feature = "mpi")]

mod common;

use common::{bin, galforge_ok, python, root, scratch};
use std::process::{Command, Output};

/// `mpirun --oversubscribe -np N galforge ARGS`.
fn mpirun(np: usize, args: &[&str]) -> Output {
    Command::new("mpirun")
        .args(["--oversubscribe", "-np", &np.to_string()])
        .arg(bin())
        .args(args)
        .current_dir(root())
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .expect("mpirun must be installed (tools/setup.sh installs openmpi-bin)")
}

fn json_of(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "failed ({:?}):\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1, "one JSON object from rank 0 only: {text}");
    serde_json::from_str(lines[0]).expect("JSON")
}

/// Two ranks, each with half of a Hernquist sphere along the Peano-Hilbert curve and the
/// other's essential tree, give forces as accurate against direct summation as one rank does;
/// no imported terminal node is ever opened.
#[test]
fn two_ranks_give_the_forces_of_one() {
    let args = ["bench", "gravity", "--n", "40000", "--check", "600", "--threads", "1", "--json"];
    let one = json_of(&common::galforge(&args));
    let two = json_of(&mpirun(2, &args));
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    assert_eq!((f(&one, "ranks"), f(&two, "ranks")), (1.0, 2.0));
    assert_eq!(f(&one, "essential_particles_sent"), 0.0);
    assert!(f(&two, "essential_particles_sent") > 0.0 && f(&two, "essential_nodes_sent") > 0.0);
    assert_eq!(f(&two, "forced_terminals"), 0.0);
    assert!(f(&two, "particles_per_rank_max") <= 20_001.0, "equal weights, equal halves: {two}");
    assert_eq!(f(&two, "n_checked"), 600.0);
    for k in ["rel_error_p99", "first_walk_rel_error_p99"] {
        let (a, b) = (f(&one, k), f(&two, k));
        assert!(b < 1.3 * a && b < 3e-3, "{k}: two ranks {b:.3e}, one {a:.3e}");
    }
    assert!(f(&two, "net_force_fraction") < 1e-3);
}

/// Bad input under mpirun: exit code 2 and one error line (from rank 0), for the benchmark's
/// own check and for a command that does not run distributed yet.
#[test]
fn bad_input_on_two_ranks_gives_one_error_line() {
    let tmp = scratch();
    let gas = tmp.path().join("gas.hdf5");
    galforge_ok(&["ic", "evrard", "--n", "500", "--out", gas.to_str().unwrap()]);
    let gas_run = format!("ics.file={}", gas.display());
    let out = format!("output.dir={}", tmp.path().join("out").display());
    let evrard = |set: &'static str| vec!["run", "configs/evrard.toml", "--set", &gas_run, "--set", &out, "--set", set];
    for (args, key) in [
        (vec!["bench", "gravity", "--n", "1"], "--n"),
        (vec!["check", "configs/sedov.toml"], "runs on one rank"),
        (evrard("gravity.gas_softening=\"adaptive\""), "gravity.gas_softening"),
        (evrard("gravity.solver=\"direct\""), "gravity.solver"),
    ] {
        let out = mpirun(2, &args);
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains(key), "{args:?}: the line names {key}: {}", lines[0]);
    }
}

/// The last row of a diagnostics.csv as numbers.
fn last_row(csv: &std::path::Path) -> Vec<f64> {
    let text = std::fs::read_to_string(csv).expect("diagnostics.csv");
    let first = text.lines().nth(1).expect("a first row").to_string();
    let last = text.lines().last().expect("a row").to_string();
    let parse = |l: &str| l.split(',').map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect::<Vec<f64>>();
    let (a, mut b) = (parse(&first), parse(&last));
    b.push(a[9]); // the first total energy, last
    b
}

/// A Hernquist sphere run on two ranks against the same run on one: the same steps, the same
/// energy to the tree's accuracy, energy conserved as well; each rank writes its file of every
/// snapshot, and yt and pynbody load the two files as one snapshot of every particle.
#[test]
fn a_run_on_two_ranks_follows_the_run_on_one() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    galforge_ok(&["ic", "hernquist", "--n", "4000", "--seed", "5", "--out", ics.to_str().unwrap()]);
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    let a1 = hernquist_run(&ics, &one, &[]);
    galforge_ok(&a1.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    mpirun_ok(2, &hernquist_run(&ics, &two, &[]));
    let (r1, r2) = (last_row(&one.join("diagnostics.csv")), last_row(&two.join("diagnostics.csv")));
    assert_eq!((r1[0], r1[1], r1[3]), (r2[0], r2[1], r2[3]), "same last step, time and active count");
    let e = |r: &[f64]| (r[9], r[r.len() - 1]);
    let ((e1, e1_0), (e2, e2_0)) = (e(&r1), e(&r2));
    println!("E on two ranks {:.3e} off one rank's", ((e2 - e1) / e1).abs());
    assert!(((e2 - e1) / e1).abs() < 1e-4, "E {e2} on two ranks, {e1} on one");
    let (drift1, drift2) = (((e1 - e1_0) / e1_0).abs(), ((e2 - e2_0) / e2_0).abs());
    assert!(drift2 < 2.0 * drift1 + 1e-5, "energy drift {drift2:.2e} on two ranks, {drift1:.2e} on one");
    for k in 0..3 {
        assert!(
            two.join(format!("snapshot_000{k}.0.hdf5")).exists()
                && two.join(format!("snapshot_000{k}.1.hdf5")).exists()
        );
    }
    assert!(!two.join("snapshot_0002.hdf5").exists());
    let info = |p: std::path::PathBuf| -> serde_json::Value {
        let o = galforge_ok(&["info", "--json", p.to_str().unwrap()]);
        serde_json::from_slice(&o.stdout).expect("JSON")
    };
    let (i1, i2) = (info(one.join("snapshot_0002.hdf5")), info(two.join("snapshot_0002.1.hdf5")));
    assert_eq!(i2["n_dm"], 4000, "the whole set, read from any of its files (IDs checked unique)");
    let ke = |v: &serde_json::Value| v["kinetic_energy"].as_f64().unwrap();
    assert!((ke(&i2) / ke(&i1) - 1.0).abs() < 1e-3);
    let script = format!(
        "import os, tempfile\n\
         os.environ.setdefault('MPLCONFIGDIR', tempfile.mkdtemp())\n\
         import numpy as np, yt, pynbody\n\
         yt.set_log_level(50)\n\
         ad = yt.load('{d}/snapshot_0002.0.hdf5').all_data()\n\
         ids = np.sort(ad['PartType1', 'ParticleIDs'].to_ndarray().astype(np.int64))\n\
         assert (ids == np.arange(1, 4001)).all(), ids[:5]\n\
         s = pynbody.load('{d}/snapshot_0002')\n\
         assert len(s) == 4000, len(s)\n\
         print('ok', len(ids), len(s))\n",
        d = two.display()
    );
    let o = Command::new(python()).args(["-c", &script]).output().expect("python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ok 4000 4000"));
}

/// The arguments of a one-thread `run` of `config` from `ics` into `out` with the settings
/// `sets` (each `--set`) and then `extra`.
fn run_args(
    config: &str,
    (ics, out): (&std::path::Path, &std::path::Path),
    sets: &[&str],
    extra: &[&str],
) -> Vec<String> {
    let mut args: Vec<String> = ["run", config, "--threads", "1"].iter().map(|s| s.to_string()).collect();
    let (ics, out) = (format!("ics.file={}", ics.display()), format!("output.dir={}", out.display()));
    for kv in [ics.as_str(), out.as_str()].into_iter().chain(sets.iter().copied()) {
        args.extend(["--set".to_string(), kv.to_string()]);
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// The arguments of a 4,000-particle Hernquist run to t = 2.6525 from `ics` into `out`.
fn hernquist_run(ics: &std::path::Path, out: &std::path::Path, extra: &[&str]) -> Vec<String> {
    run_args("configs/hernquist.toml", (ics, out), &["time.t_end=2.6525", "output.interval=1.32625"], extra)
}

fn mpirun_ok(np: usize, args: &[String]) {
    let out = mpirun(np, &args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "np {np} {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// Every snapshot file of `a` and its namesake in `b` hold the same particle data bit for bit,
/// and the diagnostics are the same bytes; the number of snapshot files compared.
fn same_snapshots(a: &std::path::Path, b: &std::path::Path) -> usize {
    let mut names: Vec<String> = std::fs::read_dir(a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("snapshot_"))
        .collect();
    names.sort();
    for name in &names {
        let (fa, fb) = (
            galforge::io::ics::open_hdf5(&a.join(name)).unwrap(),
            galforge::io::ics::open_hdf5(&b.join(name)).unwrap(),
        );
        let (ga, gb) = (fa.group("PartType1").unwrap(), fb.group("PartType1").unwrap());
        for ds in ga.member_names().unwrap() {
            let x: Vec<f64> = ga.dataset(&ds).unwrap().read_raw().unwrap();
            let y: Vec<f64> = gb.dataset(&ds).unwrap().read_raw().unwrap();
            assert!(
                x.len() == y.len() && x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()),
                "{name}: {ds} differs"
            );
        }
    }
    assert!(std::fs::read(a.join("diagnostics.csv")).unwrap() == std::fs::read(b.join("diagnostics.csv")).unwrap());
    names.len()
}

/// Checkpoints on two ranks are sets of one file per rank. Restarted on two ranks the run
/// continues bit for bit; restarted on one, and a one-rank checkpoint restarted on two, the
/// particles are decomposed anew and the trees rebuilt, and the run ends on the same step,
/// time and active count with the total energy of the uninterrupted run to 1e-5 (the tree's
/// round-off: the runs on one and two ranks differ by 1e-6). A set mixed from two checkpoints
/// ends every rank with one error line.
#[test]
fn checkpoints_restart_on_any_number_of_ranks() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    galforge_ok(&["ic", "hernquist", "--n", "4000", "--seed", "5", "--out", ics.to_str().unwrap()]);
    let dir = |n: &str| tmp.path().join(n);
    let stop = ["--set", "run.stop_after_steps=50"];
    mpirun_ok(2, &hernquist_run(&ics, &dir("full"), &[]));
    // two ranks -> two ranks: bit for bit
    mpirun_ok(2, &hernquist_run(&ics, &dir("same"), &stop));
    for f in ["restart.0.hdf5", "restart.1.hdf5"] {
        assert!(dir("same").join(f).exists(), "{f}");
    }
    mpirun_ok(2, &hernquist_run(&ics, &dir("same"), &["--restart"]));
    assert_eq!(same_snapshots(&dir("full"), &dir("same")), 6, "three snapshots of two files each");
    // two ranks -> one, one -> two
    mpirun_ok(2, &hernquist_run(&ics, &dir("two_one"), &stop));
    let a = hernquist_run(&ics, &dir("two_one"), &["--restart"]);
    galforge_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let a = hernquist_run(&ics, &dir("one_two"), &stop);
    galforge_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(dir("one_two").join("restart.hdf5").exists());
    mpirun_ok(2, &hernquist_run(&ics, &dir("one_two"), &["--restart"]));
    let full = last_row(&dir("full").join("diagnostics.csv"));
    for d in ["two_one", "one_two"] {
        let r = last_row(&dir(d).join("diagnostics.csv"));
        assert_eq!((r[0], r[1], r[3]), (full[0], full[1], full[3]), "{d}: last step, time and active count");
        println!("{d}: total energy {:.3e} off the uninterrupted run's", ((r[9] - full[9]) / full[9]).abs());
        assert!(((r[9] - full[9]) / full[9]).abs() < 1e-5, "{d}: E {} against {}", r[9], full[9]);
    }
    assert!(std::fs::read_to_string(dir("one_two").join("galforge.log")).unwrap().contains("decomposed anew for 2"));
    let o = galforge_ok(&["info", "--json", dir("two_one").join("snapshot_0002.hdf5").to_str().unwrap()]);
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(info["n_dm"], 4000, "every particle once (IDs checked unique)");
    // a set of files from two checkpoints
    mpirun_ok(2, &hernquist_run(&ics, &dir("mixed"), &["--set", "run.stop_after_steps=30"]));
    std::fs::copy(dir("same").join("restart.1.hdf5"), dir("mixed").join("restart.1.hdf5")).unwrap();
    let out =
        mpirun(2, &hernquist_run(&ics, &dir("mixed"), &["--restart"]).iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("restart.1.hdf5") && lines[0].contains("mixed"), "{err}");
}

/// Each rank reads only its rows of the initial conditions: an ID repeated across the two
/// halves and a bad mass in the rows of rank 1 alone each end every rank with one error line
/// (exit code 2) that names the file and the entry by its index in the file.
#[test]
fn bad_rows_one_rank_reads_end_every_rank_with_one_line() {
    let tmp = scratch();
    let good = tmp.path().join("good.hdf5");
    galforge_ok(&["ic", "hernquist", "--n", "1000", "--seed", "3", "--out", good.to_str().unwrap()]);
    let spoil = |name: &str, edit: &dyn Fn(&hdf5::Group)| -> std::path::PathBuf {
        let path = tmp.path().join(name);
        std::fs::copy(&good, &path).unwrap();
        let f = hdf5::File::open_rw(&path).unwrap();
        edit(&f.group("PartType1").unwrap());
        path
    };
    let repeated = spoil("repeated.hdf5", &|g| {
        let ds = g.dataset("ParticleIDs").unwrap();
        let mut ids: Vec<u64> = ds.read_raw().unwrap();
        ids[999] = ids[0];
        ds.write_raw(&ids).unwrap();
    });
    let negative = spoil("negative.hdf5", &|g| {
        let ds = g.dataset("Masses").unwrap();
        let mut m: Vec<f64> = ds.read_raw().unwrap();
        m[999] = -1.0;
        ds.write_raw(&m).unwrap();
    });
    for (ics, needle) in [(&repeated, "appears more than once"), (&negative, "Masses[999] = -1")] {
        let out = tmp.path().join("out");
        let args = hernquist_run(ics, &out, &[]);
        let o = mpirun(2, &args.iter().map(String::as_str).collect::<Vec<_>>());
        let err = String::from_utf8_lossy(&o.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(lines.len(), 1, "{err}");
        assert!(lines[0].contains(ics.to_str().unwrap()) && lines[0].contains(needle), "{err}");
    }
}

/// The arguments of a run of the 5,000-particle cooling halo `ics` into `out` without
/// self-gravity (the essential trees give two ranks the forces of one only to the opening
/// criterion's accuracy; SPH on ranks is exact to round-off), its smoothing lengths solved to
/// 1e-10, to t = 0.02 (512 steps) with snapshots at 0, 0.01 and 0.02.
fn gas_run(ics: &std::path::Path, out: &std::path::Path, extra: &[&str]) -> Vec<String> {
    let sets =
        ["gravity.solver=\"none\"", "hydro.h_tolerance=1e-10", "time.t_end=0.02", "output.times=[0.0, 0.01, 0.02]"];
    run_args("configs/cooling_halo.toml", (ics, out), &sets, extra)
}

/// Density, u and velocity of every gas particle of snapshot `k` in `dir` (one file or a
/// multi-file set), by ParticleID.
fn gas_by_id(dir: &std::path::Path, k: usize) -> std::collections::BTreeMap<u64, [f64; 5]> {
    let single = dir.join(format!("snapshot_{k:04}.hdf5"));
    let files: Vec<std::path::PathBuf> = if single.exists() {
        vec![single]
    } else {
        (0..).map(|r| dir.join(format!("snapshot_{k:04}.{r}.hdf5"))).take_while(|p| p.exists()).collect()
    };
    assert!(!files.is_empty(), "snapshot {k} in {}", dir.display());
    let mut out = std::collections::BTreeMap::new();
    for f in files {
        let g = hdf5::File::open(&f).unwrap().group("PartType0").unwrap();
        let f64s = |name: &str| -> Vec<f64> { g.dataset(name).unwrap().read_raw().unwrap() };
        let ids: Vec<u64> = g.dataset("ParticleIDs").unwrap().read_raw().unwrap();
        let (rho, u, v) = (f64s("Density"), f64s("InternalEnergy"), f64s("Velocities"));
        for (i, id) in ids.into_iter().enumerate() {
            out.insert(id, [rho[i], u[i], v[3 * i], v[3 * i + 1], v[3 * i + 2]]);
        }
    }
    out
}

/// The largest relative difference of density, u and velocity over the gas of two snapshots
/// (each particle's velocity difference over its speed, floored at 1e-3 of the largest).
fn largest_gas_difference(
    a: &std::collections::BTreeMap<u64, [f64; 5]>,
    b: &std::collections::BTreeMap<u64, [f64; 5]>,
) -> [f64; 3] {
    assert_eq!(a.len(), b.len(), "the same gas particles");
    let speed = |x: &[f64; 5]| (x[2] * x[2] + x[3] * x[3] + x[4] * x[4]).sqrt();
    let v_floor = 1e-3 * a.values().map(speed).fold(0.0, f64::max);
    let mut worst = [0.0f64; 3];
    for (id, x) in a {
        let y = b.get(id).unwrap_or_else(|| panic!("particle {id} missing"));
        let dv = ((x[2] - y[2]).powi(2) + (x[3] - y[3]).powi(2) + (x[4] - y[4]).powi(2)).sqrt();
        let d = [(x[0] - y[0]).abs() / x[0].abs(), (x[1] - y[1]).abs() / x[1].abs(), dv / speed(x).max(v_floor)];
        for k in 0..3 {
            worst[k] = worst[k].max(d[k]);
        }
    }
    worst
}

/// SPH on two ranks against the same run on one: the 5,000-particle cooling halo in its
/// external potential (512 steps over many time bins, radiative cooling, the limiter), with
/// Cullen-Dehnen viscosity and, in a second pair of runs, ASPH kernels. At every snapshot the
/// density, u and velocity of every gas particle agree to 1e-8 (measured 4.0e-10 and 2.1e-9:
/// the h tolerance of 1e-10 and the sums' order), and the two-rank logs count ghosts received,
/// targets solved again with wider ghosts and wake-ups sent to other ranks.
#[test]
fn sph_on_two_ranks_follows_sph_on_one() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    galforge_ok(&["ic", "cooling-halo", "--n", "5000", "--out", ics.to_str().unwrap()]);
    for (name, extra) in
        [("cd", ["--set", "hydro.viscosity=\"cullen-dehnen\""]), ("asph", ["--set", "hydro.smoothing=\"asph\""])]
    {
        let (one, two) = (tmp.path().join(format!("{name}_1")), tmp.path().join(format!("{name}_2")));
        let a = gas_run(&ics, &one, &extra);
        galforge_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
        mpirun_ok(2, &gas_run(&ics, &two, &extra));
        for k in 0..3 {
            let d = largest_gas_difference(&gas_by_id(&one, k), &gas_by_id(&two, k));
            println!("{name}, snapshot {k}: largest relative difference of density, u, velocity {d:?}");
            assert!(d.iter().all(|&x| x < 1e-8), "{name}, snapshot {k}: {d:?}");
        }
        let log = std::fs::read_to_string(two.join("galforge.log")).unwrap();
        let count = |prefix: &str, before: &str| -> f64 {
            let line = log.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("{prefix} in {log}"));
            let at = line.find(before).unwrap_or_else(|| panic!("{before} in {line}"));
            line[..at].rsplit(' ').nth(1).and_then(|w| w.parse().ok()).unwrap_or_else(|| panic!("{line}"))
        };
        let (rows, redone) = (count("density:", "ghost gas rows"), count("density:", "targets solved again"));
        let sent = count("hydro:", "wake-ups and bin caps");
        println!(
            "{name}: {rows} density ghosts per loop, {redone} targets solved again, {sent} wake-ups and caps sent"
        );
        assert!(rows > 10.0 && redone >= 1.0 && sent > 100.0, "{name}: the exchanges must be exercised");
    }
}

/// Gas checkpoints across rank counts: the cooling halo stopped after 200 steps on two ranks
/// and restarted on one, and stopped on one and restarted on two, ends where the uninterrupted
/// two-rank run ends: the same step and time, the radiated energy (the cooling's per-gas
/// books, which travel with their particles) and the total energy to 1e-8, and every gas
/// particle's state to 1e-8.
#[test]
fn gas_checkpoints_restart_on_another_number_of_ranks() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    galforge_ok(&["ic", "cooling-halo", "--n", "5000", "--out", ics.to_str().unwrap()]);
    let dir = |n: &str| tmp.path().join(n);
    let stop = ["--set", "run.stop_after_steps=200"];
    mpirun_ok(2, &gas_run(&ics, &dir("full"), &[]));
    mpirun_ok(2, &gas_run(&ics, &dir("two_one"), &stop));
    let a = gas_run(&ics, &dir("two_one"), &["--restart"]);
    galforge_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let a = gas_run(&ics, &dir("one_two"), &stop);
    galforge_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    mpirun_ok(2, &gas_run(&ics, &dir("one_two"), &["--restart"]));
    let full = last_row(&dir("full").join("diagnostics.csv"));
    assert!(full[8] > 0.0, "the halo radiates");
    for d in ["two_one", "one_two"] {
        let r = last_row(&dir(d).join("diagnostics.csv"));
        assert_eq!((r[0], r[1]), (full[0], full[1]), "{d}: last step and time");
        for (k, what) in [(8, "radiated"), (9, "total")] {
            assert!(((r[k] - full[k]) / full[k]).abs() < 1e-8, "{d}: {what} energy {} against {}", r[k], full[k]);
        }
        let worst = largest_gas_difference(&gas_by_id(&dir("full"), 2), &gas_by_id(&dir(d), 2));
        println!("{d}: largest relative difference of density, u, velocity {worst:?}");
        assert!(worst.iter().all(|&x| x < 1e-8), "{d}: {worst:?}");
    }
}

/// A periodic box on two ranks (no gravity): the Sedov blast of `ic sedov --n-side 16` (4,096
/// particles in the unit cube) to t = 0.02 gives every particle the density, u and velocity of
/// the run on one rank to 1e-8 at t = 0, 0.01 and 0.02. The two ranks' halves of the cube meet
/// across its faces as well as along their cut, so the ghosts must be found at their nearest
/// images.
#[test]
fn a_periodic_blast_on_two_ranks_follows_the_blast_on_one() {
    let tmp = scratch();
    let ics = tmp.path().join("sedov.hdf5");
    galforge_ok(&["ic", "sedov", "--n-side", "16", "--out", ics.to_str().unwrap()]);
    let sets = ["hydro.h_tolerance=1e-10", "time.t_end=0.02", "output.times=[0.0, 0.01, 0.02]"];
    let args = |out: &std::path::Path| run_args("configs/sedov.toml", (&ics, out), &sets, &[]);
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    galforge_ok(&args(&one).iter().map(String::as_str).collect::<Vec<_>>());
    mpirun_ok(2, &args(&two));
    for k in 0..3 {
        let d = largest_gas_difference(&gas_by_id(&one, k), &gas_by_id(&two, k));
        println!("sedov, snapshot {k}: largest relative difference of density, u, velocity {d:?}");
        assert!(d.iter().all(|&x| x < 1e-8), "snapshot {k}: {d:?}");
    }
    let log = std::fs::read_to_string(two.join("galforge.log")).unwrap();
    let line = log.lines().find(|l| l.starts_with("hydro:")).expect("the hydro report");
    println!("{line}");
    assert!(line.contains("ghost gas rows"), "{line}");
}
