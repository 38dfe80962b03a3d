//! `galforge analyze galaxy`: a synthetic exponential disk of cold gas (R_d = 3 kpc, Gaussian
//! height 0.3 kpc, v_phi = 200 km/s plus an isotropic 20 km/s dispersion, T = 1e4 K), tilted
//! and offset, with hot gas in a dark-matter Hernquist sphere: the analysis recovers R_d, the
//! axis, v_rot/sigma = 10 and the cold mass; j_cold / j_initial = 1 against itself; through the
//! binary on a snapshot written with `write_ics`, and bad input gives exit code 2 and one line.

use galforge::analysis::analyze::galaxy::{
    analyze_galaxy, cold_gas_history, temperature_from_u, DarkMatter, GalaxyGas, GalaxyOptions, GalaxySnapshot,
};
use galforge::math::Vec3;
use galforge::particles::{Common, Gas, Particles};
use galforge::units::Units;
use std::f64::consts::PI;
use std::path::Path;
use std::process::Command;

const R_D: f64 = 3.0;
const Z0: f64 = 0.3;
const V_C: f64 = 200.0;
const SIGMA: f64 = 20.0;
const N_DISK: usize = 20_000;
const N_HOT: usize = 4_000;
const N_DM: usize = 10_000;
const M_DISK: f64 = 5.0;
const M_HOT: f64 = 4.0;

fn gauss(r: &mut rgsl::Rng) -> f64 {
    // Box-Muller
    let (u, v) = (1.0 - r.uniform(), r.uniform());
    (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
}

/// R / R_d with M(<R) = 1 - (1 + x) e^-x = u (u < 1), by bisection on [0, 60].
fn invert_exponential_disk(u: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 60.0f64);
    for _ in 0..100 {
        let x = 0.5 * (lo + hi);
        if 1.0 - (1.0 + x) * (-x).exp() < u {
            lo = x;
        } else {
            hi = x;
        }
    }
    0.5 * (lo + hi)
}

struct Galaxy {
    snap: GalaxySnapshot,
    axis: Vec3,
    centre: Vec3,
}

/// The synthetic galaxy: disk particles first (ids 1..), then hot gas; DM separate.
fn synthetic_galaxy(seed: u64) -> Galaxy {
    let mut r = galforge::ic::rng(seed).unwrap();
    let axis = Vec3::new(0.3, -0.5, 0.8).normalize();
    let e1 = axis.cross(&Vec3::new(1.0, 0.0, 0.0)).normalize();
    let e2 = axis.cross(&e1);
    let centre = Vec3::new(12.0, -7.0, 4.0);
    let bulk = Vec3::new(30.0, -10.0, 5.0);
    let mut gas = GalaxyGas::default();
    for _ in 0..N_DISK {
        let big_r = loop {
            let x = invert_exponential_disk(r.uniform()) * R_D;
            if x < 25.0 {
                break x;
            }
        };
        let phi = 2.0 * PI * r.uniform();
        let z = Z0 * gauss(&mut r);
        let (s, c) = phi.sin_cos();
        let e_r = e1 * c + e2 * s;
        let e_phi = -e1 * s + e2 * c;
        gas.pos.push(centre + e_r * big_r + axis * z);
        let dv = Vec3::new(gauss(&mut r), gauss(&mut r), gauss(&mut r)) * SIGMA;
        gas.vel.push(bulk + e_phi * V_C + dv);
        gas.mass.push(M_DISK / N_DISK as f64);
        gas.temperature.push(1e4);
        gas.h.push(0.3);
    }
    for _ in 0..N_HOT {
        let u = galforge::ic::random_unit_vector(&mut r);
        gas.pos.push(centre + u * 40.0 * r.uniform().cbrt());
        gas.vel.push(bulk + Vec3::new(gauss(&mut r), gauss(&mut r), gauss(&mut r)) * 100.0);
        gas.mass.push(M_HOT / N_HOT as f64);
        gas.temperature.push(1e6);
        gas.h.push(3.0);
    }
    gas.id = (1..=gas.pos.len() as u64).collect();
    // Hernquist sphere, a = 5 kpc, M = 100, truncated at 150 kpc
    let mut dm = DarkMatter::default();
    let a = 5.0;
    while dm.pos.len() < N_DM {
        let s = r.uniform().sqrt();
        let rr = a * s / (1.0 - s);
        if rr > 150.0 {
            continue;
        }
        dm.pos.push(centre + galforge::ic::random_unit_vector(&mut r) * rr);
        dm.vel.push(bulk + Vec3::new(gauss(&mut r), gauss(&mut r), gauss(&mut r)) * 50.0);
        dm.mass.push(100.0 / N_DM as f64);
    }
    let snap = GalaxySnapshot { file: String::new(), time: 0.5, gas, dm, temperature_source: "synthetic".into() };
    Galaxy { snap, axis, centre }
}

/// The analysis recovers the input disk: R_d within 5 %, v_rot/sigma = 10 within 5 % (by the
/// binned definition sigma = 20 for an isotropic 20 km/s dispersion about a flat curve), the
/// axis, the centre, and the cold mass exactly; j_cold/j_initial = 1 against itself.
#[test]
fn synthetic_disk_is_recovered() {
    let g = synthetic_galaxy(42);
    let o = GalaxyOptions::default();
    let r = analyze_galaxy(&[g.snap.clone(), g.snap.clone()], &o).unwrap();
    let row = &r.rows[1];
    let fit = row.scale_length.as_ref().expect("a scale length");
    let rot = row.rotation.expect("rotation support");
    let axis = Vec3::from(row.axis);
    let centre = Vec3::from(row.centre);
    eprintln!(
        "recovered: R_d = {:.4} kpc (input {R_D}, fit {:.2}..{:.2} kpc, {} annuli), v_rot = {:.3}, sigma = {:.3}, \
         v/sigma = {:.4} (input {}), axis error {:.3e} rad, centre error {:.4} kpc, rms z {:.4}, median |z| {:.4}",
        fit.r_d,
        fit.r_min,
        fit.r_max,
        fit.bins,
        rot.v_rot,
        rot.sigma,
        rot.v_over_sigma,
        V_C / SIGMA,
        axis.dot(&g.axis).clamp(-1.0, 1.0).acos(),
        (centre - g.centre).norm(),
        row.rms_z.unwrap(),
        row.median_z.unwrap()
    );
    assert!((fit.r_d / R_D - 1.0).abs() < 0.05, "R_d = {}", fit.r_d);
    assert!((rot.v_over_sigma / (V_C / SIGMA) - 1.0).abs() < 0.05, "v/sigma = {}", rot.v_over_sigma);
    assert!(axis.dot(&g.axis) > (1f64.to_radians()).cos(), "axis {axis}");
    assert!((centre - g.centre).norm() < 0.3, "centre {centre}");
    assert_eq!(row.axis_source, "cold gas angular momentum");
    assert_eq!((row.n_cold, row.n_disk), (N_DISK, N_DISK));
    assert!((row.cold_mass - M_DISK).abs() < 1e-12 * M_DISK, "cold mass {}", row.cold_mass);
    assert!((row.hot_mass - M_HOT).abs() < 1e-12 * M_HOT, "hot mass {}", row.hot_mass);
    assert!((row.cold_fraction - M_DISK / (M_DISK + M_HOT)).abs() < 1e-12);
    assert!((row.disk_mass - M_DISK).abs() < 1e-12 * M_DISK);
    assert!((row.rms_z.unwrap() / Z0 - 1.0).abs() < 0.05);
    for row in &r.rows {
        assert_eq!(row.n_matched, N_DISK);
        assert!((row.j_ratio.unwrap() - 1.0).abs() < 1e-12, "j ratio {:?}", row.j_ratio);
    }
    // j of an exponential disk with a flat curve: <R> v_c = 2 R_d v_c (truncation aside)
    let j = row.j_cold.unwrap();
    assert!((j / (2.0 * R_D * V_C) - 1.0).abs() < 0.05, "j_cold = {j}");
    // the rotation curve sees all the mass far out
    let last = row.rotation_curve.last().unwrap();
    let g_int = Units::galactic().g_internal;
    assert!(last.v_gas > 0.0 && last.v_total > last.v_dm && last.v_total.powi(2) * last.r / g_int > M_DISK + M_HOT);
    // cold gas is counted only within r_cold of the centre: with r_cold inside the disk the
    // cold mass is the disk mass inside that sphere
    let o_near = GalaxyOptions { r_cold: 2.0, ..o };
    let near = &analyze_galaxy(std::slice::from_ref(&g.snap), &o_near).unwrap().rows[0];
    let inside: f64 =
        (0..N_DISK).filter(|&i| (g.snap.gas.pos[i] - near_centre(near)).norm() < 2.0).map(|i| g.snap.gas.mass[i]).sum();
    assert!(near.n_cold < N_DISK && (near.cold_mass - inside).abs() < 1e-12 * M_DISK, "{} vs {inside}", near.cold_mass);
    // nothing cold: the axis falls back to z and the cold figures are null
    let o_cold = GalaxyOptions { t_cold: 10.0, ..o };
    let none = analyze_galaxy(std::slice::from_ref(&g.snap), &o_cold).unwrap();
    let nr = &none.rows[0];
    assert_eq!((nr.n_cold, nr.cold_fraction, nr.axis), (0, 0.0, [0.0, 0.0, 1.0]));
    assert!(nr.j_cold.is_none() && nr.scale_length.is_none() && nr.rotation.is_none());
}

/// The centre a row was analysed about.
fn near_centre(row: &galforge::analysis::analyze::galaxy::GalaxyRow) -> Vec3 {
    Vec3::new(row.centre[0], row.centre[1], row.centre[2])
}

fn write_snapshot(path: &Path, g: &GalaxySnapshot, with_h: bool) {
    let (ng, nd) = (g.gas.pos.len(), g.dm.pos.len());
    let mut all = Common::with_len(ng + nd);
    all.pos = g.gas.pos.iter().chain(&g.dm.pos).copied().collect();
    all.vel = g.gas.vel.iter().chain(&g.dm.vel).copied().collect();
    all.mass = g.gas.mass.iter().chain(&g.dm.mass).copied().collect();
    all.id = (1..=(ng + nd) as u64).collect();
    let mut gas = Gas::with_len(ng);
    let per_kelvin = temperature_from_u(1.0, Units::galactic().velocity_cm_s);
    gas.u = g.gas.temperature.iter().map(|t| t / per_kelvin).collect();
    if with_h {
        gas.h = g.gas.h.clone();
    }
    let p = Particles::new(ng, all, gas);
    galforge::ic::write_ics(path, &p, Units::galactic(), Vec3::zeros(), false).unwrap();
}

fn galforge(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_galforge")).args(args).output().expect("run galforge")
}

/// Through the binary: a snapshot written by `write_ics` (no Temperature field, so T from u)
/// gives one JSON object with the disk recovered; --plot writes the PNGs; a missing file, a
/// wrong option and a snapshot without SmoothingLength under --plot give exit code 2 and one line.
#[test]
fn cli_json_plots_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = synthetic_galaxy(7).snap;
    // a smaller galaxy keeps the test fast
    g.gas.pos.truncate(8000);
    g.gas.vel.truncate(8000);
    g.gas.mass.truncate(8000);
    g.gas.h.truncate(8000);
    g.gas.temperature.truncate(8000);
    g.dm.pos.truncate(4000);
    g.dm.vel.truncate(4000);
    g.dm.mass.truncate(4000);
    let snap = dir.path().join("snapshot_0000.hdf5");
    write_snapshot(&snap, &g, true);
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let out = galforge(&["analyze", "galaxy", &s(&snap), &s(&snap), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1, "one JSON object");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["kind"], "galaxy");
    assert!(v["temperature_source"].as_str().unwrap().contains("InternalEnergy"), "{}", v["temperature_source"]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let r0 = &rows[0];
    assert_eq!(r0["n_cold"], 8000);
    assert!((r0["cold_mass"].as_f64().unwrap() - 8000.0 * M_DISK / N_DISK as f64).abs() < 1e-9);
    let rd = r0["scale_length"]["r_d"].as_f64().unwrap();
    assert!((rd / R_D - 1.0).abs() < 0.1, "R_d = {rd}");
    assert!((rows[1]["j_ratio"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert_eq!(r0["rotation_curve"].as_array().unwrap().len(), 24);
    // figures
    let plots = dir.path().join("plots");
    let out = galforge(&["analyze", "galaxy", &s(&snap), &s(&snap), "--plot", &s(&plots), "--t-cold", "2e4"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["snapshot_0000_maps.png", "snapshot_0000_profiles.png", "galaxy_evolution.png"] {
        let bytes = std::fs::read(plots.join(f)).unwrap_or_else(|_| panic!("{f} written"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("galaxy  t_cold = 2e4 K") && stdout.contains("figure:"), "{stdout}");
    // the Rust entry point for studies over many runs
    let h = cold_gas_history(std::slice::from_ref(&snap), 3e4).unwrap();
    assert_eq!(h.len(), 1);
    assert!((h[0].j_ratio.unwrap() - 1.0).abs() < 1e-12);
    // bad input: one line, exit code 2
    let one_line_2 = |args: &[&str], needle: &str| {
        let out = galforge(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && err.trim().lines().count() == 1, "{args:?}: {err}");
    };
    let missing = dir.path().join("missing.hdf5");
    one_line_2(&["analyze", "galaxy", &s(&missing), "--json"], "missing.hdf5");
    one_line_2(&["analyze", "galaxy", &s(&snap), "--r-disk", "0"], "--r-disk");
    one_line_2(&["analyze", "sod", &s(&snap), "--z-disk", "2"], "z-disk");
    let no_h = dir.path().join("no_h.hdf5");
    write_snapshot(&no_h, &g, false);
    one_line_2(&["analyze", "galaxy", &s(&no_h), "--plot", &s(&plots)], "SmoothingLength");
    // ... which the analysis without maps does not need
    assert!(galforge(&["analyze", "galaxy", &s(&no_h)]).status.success());
}
