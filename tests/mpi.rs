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
    galforge_ok(&["ic", "sedov", "--n-side", "8", "--out", gas.to_str().unwrap()]);
    let gas_run = format!("ics.file={}", gas.display());
    let out = format!("output.dir={}", tmp.path().join("out").display());
    let direct = ["run", "configs/hernquist.toml", "--set", "gravity.solver=\"direct\""];
    for args in [
        vec!["bench", "gravity", "--n", "1"],
        vec!["check", "configs/sedov.toml"],
        vec!["run", "configs/sedov.toml", "--set", &gas_run, "--set", &out],
        direct.to_vec(),
    ] {
        let out = mpirun(2, &args);
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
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
    let run_args = |out: &std::path::Path| -> Vec<String> {
        ["run", "configs/hernquist.toml", "--threads", "1"]
            .iter()
            .map(|s| s.to_string())
            .chain(
                [
                    format!("ics.file={}", ics.display()),
                    format!("output.dir={}", out.display()),
                    "time.t_end=2.6525".into(),
                    "output.interval=1.32625".into(),
                ]
                .into_iter()
                .flat_map(|kv| ["--set".to_string(), kv]),
            )
            .collect()
    };
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    let a1 = run_args(&one);
    galforge_ok(&a1.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let a2 = run_args(&two);
    let out = mpirun(2, &a2.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (r1, r2) = (last_row(&one.join("diagnostics.csv")), last_row(&two.join("diagnostics.csv")));
    assert_eq!((r1[0], r1[1], r1[3]), (r2[0], r2[1], r2[3]), "same last step, time and active count");
    let e = |r: &[f64]| (r[9], r[r.len() - 1]);
    let ((e1, e1_0), (e2, e2_0)) = (e(&r1), e(&r2));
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
