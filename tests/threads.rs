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
    let sets = ["time.t_end=0.3", "output.interval=0.1", &solver, "gravity.softening_dm=0.02", "run.reorder_every=8"];
    let dirs = on_one_and_two_threads(tmp.path(), "configs/kepler.toml", &ics, &sets);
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
    let sets = ["time.t_end=0.02", "output.times=[0.0, 0.02]"];
    let dirs = on_one_and_two_threads(tmp.path(), "configs/sedov.toml", &ics, &sets);
    for name in ["snapshot_0001.hdf5", "diagnostics.csv"] {
        let a = std::fs::read(dirs[0].join(name)).unwrap();
        let b = std::fs::read(dirs[1].join(name)).unwrap();
        assert!(a == b, "{name} differs between 1 and 2 threads");
    }
}

/// Run `config` on `ics` with `sets` on 1 and then 2 threads into the same output.dir (so the
/// recorded configurations agree too), keeping the results as tmp/t1 and tmp/t2.
fn on_one_and_two_threads(
    tmp: &std::path::Path,
    config: &str,
    ics: &std::path::Path,
    sets: &[&str],
) -> Vec<std::path::PathBuf> {
    let dir = tmp.join("out");
    let own = [format!("ics.file={}", s(ics)), format!("output.dir={}", s(&dir))];
    let mut dirs = vec![];
    for threads in ["1", "2"] {
        let mut args = vec!["run", config, "--threads", threads];
        for x in own.iter().map(String::as_str).chain(sets.iter().copied()) {
            args.extend(["--set", x]);
        }
        galforge_ok(&args);
        let kept = tmp.join(format!("t{threads}"));
        std::fs::rename(&dir, &kept).unwrap();
        dirs.push(kept);
    }
    dirs
}
