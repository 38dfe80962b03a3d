//! Distributed runs under `mpirun -np 2` (built with `--features mpi`, as tools/test.sh does;
//! without the feature this file holds no tests). Open MPI refuses to start as root unless
//! told it may, so the launcher gets the two environment variables it documents.
#![cfg(feature = "mpi")]

mod common;

use common::{bin, root};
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
    for args in [vec!["bench", "gravity", "--n", "1"], vec!["check", "configs/sedov.toml"]] {
        let out = mpirun(2, &args);
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
    }
}
