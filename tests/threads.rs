//! Results do not depend on the thread count: 1 and 2 threads give byte-identical snapshots
//! and diagnostics (parallel loops write only their own particle; sums run in a fixed order).

mod common;
use common::*;

#[test]
fn one_and_two_threads_agree_bit_for_bit_direct() {
    agree("direct", "1500");
}

#[test]
fn one_and_two_threads_agree_bit_for_bit_tree() {
    agree("tree", "6000");
}

fn agree(solver: &str, n: &str) {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    // enough particles that the parallel loops really split (PAR_MIN_LEN = 1024)
    orbit_ics(&ics, &["--n", n, "--a", "0.5,1.0,2.0", "--e", "0.5,0.2", "--particle-mass", "1e-4"]);
    let solver = format!("gravity.solver={solver}");
    let mut dirs = vec![];
    let dir = tmp.path().join("out");
    for threads in ["1", "2"] {
        galforge_ok(&[
            "run",
            "configs/kepler.toml",
            "--threads",
            threads,
            "--set",
            &format!("ics.file={}", s(&ics)),
            "--set",
            &format!("output.dir={}", s(&dir)),
            "--set",
            "time.t_end=0.3",
            "--set",
            "output.interval=0.1",
            "--set",
            &solver,
            "--set",
            "gravity.softening_dm=0.02",
            "--set",
            "run.reorder_every=8",
        ]);
        // same output.dir for both runs, so the recorded configuration agrees too
        let kept = tmp.path().join(format!("t{threads}"));
        std::fs::rename(&dir, &kept).unwrap();
        dirs.push(kept);
    }
    for name in ["snapshot_0000.hdf5", "snapshot_0003.hdf5", "diagnostics.csv"] {
        let a = std::fs::read(dirs[0].join(name)).unwrap();
        let b = std::fs::read(dirs[1].join(name)).unwrap();
        assert!(a == b, "{name} differs between 1 and 2 threads");
    }
}

/// The SPH stages too: a Sedov blast (density, forces, limiter, wake-ups) on 1 and 2 threads.
#[test]
fn one_and_two_threads_agree_bit_for_bit_sph() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    galforge_ok(&["ic", "sedov", "--n-side", "16", "--out", s(&ics)]);
    let dir = tmp.path().join("out");
    let mut dirs = vec![];
    for threads in ["1", "2"] {
        galforge_ok(&[
            "run",
            "configs/sedov.toml",
            "--threads",
            threads,
            "--set",
            &format!("ics.file={}", s(&ics)),
            "--set",
            &format!("output.dir={}", s(&dir)),
            "--set",
            "time.t_end=0.02",
            "--set",
            "output.times=[0.0, 0.02]",
        ]);
        let kept = tmp.path().join(format!("t{threads}"));
        std::fs::rename(&dir, &kept).unwrap();
        dirs.push(kept);
    }
    for name in ["snapshot_0001.hdf5", "diagnostics.csv"] {
        let a = std::fs::read(dirs[0].join(name)).unwrap();
        let b = std::fs::read(dirs[1].join(name)).unwrap();
        assert!(a == b, "{name} differs between 1 and 2 threads");
    }
}
