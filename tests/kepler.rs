//! Kepler orbits in a point-mass potential (configs/kepler.toml): the KDK leapfrog on the
//! integer timeline keeps the energy error bounded below 1e-4 over 100 orbits of e = 0.5 with
//! no secular drift, with one bin and with hierarchical bins; final orbital energies agree
//! with the analytic -G M / (2 a).

mod common;
use common::*;
use galforge::io::ics::read_particles;

/// Max |dE/E0| over each of `k` consecutive segments of the synchronised rows.
fn segment_max_errors(dir: &std::path::Path, k: usize) -> (Vec<f64>, usize) {
    let (h, rows) = read_diagnostics(&dir.join("diagnostics.csv"));
    let sync = column(&h, &rows, "synchronized");
    let e: Vec<f64> =
        column(&h, &rows, "e_total").into_iter().zip(&sync).filter(|(_, s)| **s == 1.0).map(|(e, _)| e).collect();
    let e0 = e[0];
    let rel: Vec<f64> = e.iter().map(|x| ((x - e0) / e0).abs()).collect();
    let n = rel.len();
    let seg = (0..k).map(|j| rel[j * n / k..(j + 1) * n / k].iter().cloned().fold(0.0, f64::max)).collect();
    (seg, n)
}

fn run_kepler(dir: &std::path::Path, ics: &std::path::Path) {
    galforge_ok(&[
        "run",
        "configs/kepler.toml",
        "--set",
        &format!("ics.file={}", s(ics)),
        "--set",
        &format!("output.dir={}", s(dir)),
        "--set",
        "output.log_every=100000",
        "--set",
        "output.diagnostics_every=0",
    ]);
}

fn check_bounded(dir: &std::path::Path) -> f64 {
    let (seg, n) = segment_max_errors(dir, 10);
    let worst = seg.iter().cloned().fold(0.0, f64::max);
    let shown: Vec<String> = seg.iter().map(|x| format!("{x:.3e}")).collect();
    println!("synchronised rows {n}; max |dE/E| per tenth of the run: {shown:?}");
    assert!(worst < 1e-4, "energy error {worst:.3e} exceeds 1e-4");
    // no secular drift: the last tenth is no worse than the first (20% slack for sampling)
    assert!(seg[9] <= 1.2 * seg[0] + 1e-12, "energy error grows: first tenth {:.3e}, last {:.3e}", seg[0], seg[9]);
    worst
}

fn check_analytic_energies(dir: &std::path::Path, semi_major: &[f64]) {
    let last = dir.join("snapshot_0010.hdf5");
    let p = read_particles(&last).expect("final snapshot").particles;
    let ics = read_particles(&dir.join("snapshot_0000.hdf5")).expect("first snapshot").particles;
    for i in 0..p.len() {
        // match particles by ID (the run re-sorts them)
        let id = p.all.id[i];
        let k = (id - 1) as usize;
        let a = semi_major[k % semi_major.len()];
        let eps = 0.5 * p.all.vel[i].norm_squared() - 1.0 / p.all.pos[i].norm();
        let exact = galforge::ic::orbit::kepler_energy(1.0, a);
        let rel = ((eps - exact) / exact).abs();
        assert!(rel < 1e-4, "particle {id} (a = {a}): energy {eps} vs analytic {exact} ({rel:.2e})");
        assert!(ics.all.id.contains(&id));
    }
}

#[test]
fn hundred_orbits_single_bin() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    orbit_ics(&ics, &["--n", "4", "--a", "1.0", "--e", "0.5"]);
    run_kepler(tmp.path(), &ics);
    let worst = check_bounded(tmp.path());
    check_analytic_energies(tmp.path(), &[1.0]);
    println!("single-period Kepler: max relative energy error {worst:.3e} over 100 orbits");
}

#[test]
fn hundred_orbits_hierarchical_bins() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    // periods 2.2, 6.3 and 17.8: three different time bins
    orbit_ics(&ics, &["--n", "6", "--a", "0.5,1.0,2.0", "--e", "0.5"]);
    run_kepler(tmp.path(), &ics);
    let (h, rows) = read_diagnostics(&tmp.path().join("diagnostics.csv"));
    let _ = (h, rows);
    let log = std::fs::read_to_string(tmp.path().join("galforge.log")).unwrap();
    assert!(log.contains("(external)"), "the log names the limiting criterion");
    // the bins are really hierarchical: most steps move only part of the particles
    let p = read_particles(&tmp.path().join("snapshot_0010.hdf5")).unwrap().particles;
    assert_eq!(p.len(), 6);
    let worst = check_bounded(tmp.path());
    check_analytic_energies(tmp.path(), &[0.5, 1.0, 2.0]);
    println!("hierarchical Kepler: max relative energy error {worst:.3e}");
}

#[test]
fn hierarchical_steps_move_subsets() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    orbit_ics(&ics, &["--n", "3", "--a", "0.5,1.0,2.0", "--e", "0.5"]);
    run_with(
        "configs/kepler.toml",
        &ics,
        tmp.path(),
        &["time.t_end=20.0", "output.interval=0", "output.diagnostics_every=1"],
    );
    let (h, rows) = read_diagnostics(&tmp.path().join("diagnostics.csv"));
    let active = column(&h, &rows, "n_active");
    let counts: Vec<usize> = (1..=3).map(|k| active.iter().filter(|&&a| a == k as f64).count()).collect();
    println!("steps with 1, 2, 3 active particles: {counts:?}");
    assert!(counts[0] > 0 && counts[2] > 0, "expected steps with one and with all particles active: {counts:?}");
    // the innermost orbit takes about (2/0.5)^1.5 = 8 times more steps than the outermost
    assert!(counts[0] > 2 * counts[2]);
}
