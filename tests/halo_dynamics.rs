//! An isolated Hernquist halo of 1e4 particles (configs/hernquist.toml) run for 5 dynamical
//! times at the half-mass radius with tree gravity and hierarchical time bins: total energy
//! conserved to better than 0.3%, the density profile outside three softening lengths within
//! 10% of the initial one, and the centre of mass moving less than 1e-3 half-mass radii.

mod common;
use common::*;
use galforge::io::ics::read_particles;
use galforge::math::Vec3;

const R_HALF: f64 = 2.414_213_562_373_095; // (1 + sqrt 2) a
const T_DYN: f64 = 5.305; // sqrt(r_h^3 / (G M / 2))
const EPS: f64 = 0.04;

fn com(p: &galforge::particles::Particles) -> Vec3 {
    let m: f64 = p.all.mass.iter().sum();
    p.all.pos.iter().zip(&p.all.mass).map(|(x, &mi)| x * mi).sum::<Vec3>() / m
}

#[test]
fn hernquist_halo_stays_in_equilibrium() {
    let tmp = scratch();
    let ics = tmp.path().join("ics.hdf5");
    galforge_ok(&["ic", "hernquist", "--n", "10000", "--seed", "3", "--out", s(&ics)]);
    let out = tmp.path().join("out");
    run_with(
        "configs/hernquist.toml",
        &ics,
        &out,
        &[
            &format!("time.t_end={}", 5.0 * T_DYN),
            &format!("gravity.softening_dm={EPS}"),
            "output.log_every=100000",
            "output.diagnostics_every=1",
        ],
    );
    // energy at every synchronised step
    let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
    let sync = column(&h, &rows, "synchronized");
    let e: Vec<f64> =
        column(&h, &rows, "e_total").into_iter().zip(&sync).filter(|p| *p.1 == 1.0).map(|p| p.0).collect();
    let de = e.iter().map(|x| ((x - e[0]) / e[0]).abs()).fold(0.0, f64::max);
    let active = column(&h, &rows, "n_active");
    let partial = active.iter().filter(|&&a| a < 10_000.0).count();
    println!(
        "{} synchronised rows, max |dE/E| = {de:.2e}; {partial} of {} steps moved only some particles",
        e.len(),
        rows.len()
    );
    assert!(de < 3e-3, "energy error {de:.2e}");
    assert!(partial > rows.len() / 2, "the time bins should be hierarchical");

    let first = read_particles(&out.join("snapshot_0000.hdf5")).unwrap().particles;
    let last = read_particles(&out.join("snapshot_0005.hdf5")).unwrap().particles;
    let drift = (com(&last) - com(&first)).norm() / R_HALF;
    println!("centre of mass moved {drift:.2e} r_h");
    assert!(drift < 1e-3, "centre of mass moved {drift:.2e} half-mass radii");

    // density in five equal-count shells between 3 epsilon and 20 a, before and after
    let radii = |p: &galforge::particles::Particles| -> Vec<f64> { p.all.pos.iter().map(|x| x.norm()).collect() };
    let (r0, r1) = (radii(&first), radii(&last));
    let mut inside: Vec<f64> = r0.iter().copied().filter(|&r| r > 3.0 * EPS && r < 20.0).collect();
    inside.sort_by(f64::total_cmp);
    let edges: Vec<f64> = (0..=5).map(|k| inside[(k * (inside.len() - 1)) / 5]).collect();
    for w in edges.windows(2) {
        let count = |r: &[f64]| r.iter().filter(|&&x| x >= w[0] && x < w[1]).count() as f64;
        let (n0, n1) = (count(&r0), count(&r1));
        let dev = n1 / n0 - 1.0;
        println!("shell {:.3}..{:.3}: {n0} -> {n1} particles ({dev:+.3})", w[0], w[1]);
        assert!(dev.abs() < 0.10, "density in {:.3}..{:.3} changed by {dev:.3}", w[0], w[1]);
    }
}
