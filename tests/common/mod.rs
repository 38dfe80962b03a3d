//! Helpers shared by the integration tests: the binary, scratch folders, runs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Path of the galforge binary built for the tests.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_galforge"))
}

/// Repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh scratch folder (removed when dropped).
pub fn scratch() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("galforge-test-").tempdir().expect("temp dir")
}

/// Run galforge with `args`; returns the output.
pub fn galforge(args: &[&str]) -> Output {
    Command::new(bin()).args(args).current_dir(root()).output().expect("run galforge")
}

/// Run galforge and insist on success.
pub fn galforge_ok(args: &[&str]) -> Output {
    let out = galforge(args);
    assert!(
        out.status.success(),
        "galforge {args:?} failed ({:?}):\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `galforge ic disk-galaxy --out OUT` with `n` = (halo, disk, bulge, gas) particles and the
/// further arguments `extra`, insisting on success.
pub fn disk_galaxy_ic(out: &Path, n: [usize; 4], extra: &[&str]) -> Output {
    let counts = n.map(|k| k.to_string());
    let mut args = vec!["ic", "disk-galaxy", "--out", s(out)];
    for (flag, k) in ["--n-halo", "--n-disk", "--n-bulge", "--n-gas"].into_iter().zip(&counts) {
        args.extend([flag, k.as_str()]);
    }
    args.extend_from_slice(extra);
    galforge_ok(&args)
}

/// Path as &str.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Rows of diagnostics.csv as (header, rows of numbers).
pub fn read_diagnostics(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("diagnostics.csv");
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|x| x.parse::<f64>().expect("number")).collect()).collect();
    (header, rows)
}

/// Column `name` of diagnostics rows.
pub fn column(header: &[String], rows: &[Vec<f64>], name: &str) -> Vec<f64> {
    let k = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    rows.iter().map(|r| r[k]).collect()
}

/// Make Kepler-orbit initial conditions with `args` appended to `galforge ic orbit`.
pub fn orbit_ics(out: &Path, extra: &[&str]) {
    let mut args = vec!["ic", "orbit", "--out", s(out)];
    args.extend_from_slice(extra);
    galforge_ok(&args);
}

/// The arguments `run CONFIG --set ics.file=ICS --set output.dir=OUT --set X...`.
pub fn run_args(config: &str, ics: &Path, out: &Path, sets: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec!["run".into(), config.into()];
    for x in [format!("ics.file={}", s(ics)), format!("output.dir={}", s(out))]
        .into_iter()
        .chain(sets.iter().map(|x| x.to_string()))
    {
        args.push("--set".into());
        args.push(x);
    }
    args
}

/// `galforge run CONFIG --set ics.file=ICS --set output.dir=OUT --set X...`, insisting on success.
pub fn run_with(config: &str, ics: &Path, out: &Path, sets: &[&str]) -> Output {
    let args = run_args(config, ics, out, sets);
    galforge_ok(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// `galforge check CFG` and `galforge run CFG` both exit 2 with one stderr line containing
/// every one of `needles`.
pub fn expect_check_and_run_error(cfg: &Path, needles: &[&str]) {
    for cmd in ["check", "run"] {
        let o = galforge(&[cmd, s(cfg)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        for n in needles {
            assert!(err.contains(n), "`{err}` should mention `{n}`");
        }
    }
}

/// The Python with h5py, yt and pynbody: $GALFORGE_PYTHON, else the .venv tools/test.sh makes.
pub fn python() -> String {
    if let Ok(p) = std::env::var("GALFORGE_PYTHON") {
        return p;
    }
    let venv = root().join(".venv/bin/python");
    assert!(
        venv.exists(),
        "no Python with yt and pynbody: run tools/test.sh (it creates .venv) or set GALFORGE_PYTHON"
    );
    venv.to_str().unwrap().to_string()
}

/// The thinnest principal length 1 / (largest eigenvalue of H) of each smoothing tensor in a
/// snapshot's `SmoothingTensor` (six components per particle: xx yy zz xy xz yz).
#[allow(dead_code)]
pub fn thinnest_lengths(tensor: &[f64]) -> Vec<f64> {
    tensor
        .chunks_exact(6)
        .map(|c| {
            let m = nalgebra::Matrix3::new(c[0], c[3], c[4], c[3], c[1], c[5], c[4], c[5], c[2]);
            1.0 / m.symmetric_eigenvalues().max()
        })
        .collect()
}
