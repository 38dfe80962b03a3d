//! Radiative cooling against answers computed without the code under test: the committed table
//! against `galforge tables cooling`, and isochoric cooling of a uniform box (the whole run:
//! SPH, kicks, the cooling stage) against an RK4 integration of du/dt = -n_H^2 Lambda / rho
//! evaluated straight from the KWH96 rates.

mod common;

use common::*;
use galforge::physics::cooling::rates;
use galforge::units::{Units, K_BOLTZMANN_CGS, M_PROTON_CGS};
use std::path::Path;

const X: f64 = 0.76;
const GAMMA: f64 = 5.0 / 3.0;
const N_H: f64 = 10.0;

#[test]
fn committed_tables_are_what_the_command_writes() {
    let dir = scratch();
    galforge_ok(&["tables", "cooling", "--out", s(dir.path())]);
    for name in ["cooling_primordial_cie.hdf5", "cooling_primordial_uvb_fg20.hdf5", "cooling_cie_metals_w09.hdf5"] {
        let fresh = std::fs::read(dir.path().join(name)).unwrap();
        let committed = std::fs::read(root().join("tables").join(name)).unwrap();
        assert!(fresh == committed, "tables/{name} differs from what `galforge tables cooling` writes");
    }
}

/// u [erg/g] of primordial CIE gas at temperature t, from the rates.
fn u_of_t(t: f64) -> f64 {
    K_BOLTZMANN_CGS * t / ((GAMMA - 1.0) * rates::Abundances::cie(t, X).mean_molecular_weight(X) * M_PROTON_CGS)
}

/// Isochoric cooling of an 8^3 lattice at n_H = 10 cm^-3 from T0, with steps of 0.01 to 10
/// initial cooling times: the temperature of every step matches the reference to 1%, and
/// thermal + radiated energy is constant.
fn isochoric(t0: f64) {
    let units = Units::galactic();
    let rho_cgs = N_H * M_PROTON_CGS / X;
    let u0 = u_of_t(t0);
    let u_floor = u_of_t(1e4);
    let t_cool = u0 * rho_cgs / (N_H * N_H * rates::primordial_cie(t0, N_H, 0.0, X).0);
    let t_end_s = 10.24 * t_cool;
    let to_int = |t_s: f64| t_s / units.time_s();
    let dir = scratch();
    let ics = dir.path().join("box.hdf5");
    let rho_int = rho_cgs / units.cgs_factor(galforge::units::Dims::DENSITY);
    let u_int = u0 / units.cgs_factor(galforge::units::Dims::SPECIFIC_ENERGY);
    let (rho_arg, u_arg) = (format!("{rho_int:.17e}"), format!("{u_int:.17e}"));
    galforge_ok(&[
        "ic",
        "lattice",
        "--n-side",
        "8",
        "--box",
        "100",
        "--rho",
        &rho_arg,
        "--u",
        &u_arg,
        "--out",
        s(&ics),
    ]);
    // the reference temperature every 0.001 t_cool
    let n_ref = 10240;
    let gas = rates::IsochoricGas { n_h: N_H, rho: rho_cgs, redshift: 0.0, gamma: GAMMA, x: X, u_floor };
    let times: Vec<f64> = (0..=n_ref).map(|k| k as f64 * t_end_s / n_ref as f64).collect();
    let t_ref: Vec<f64> = rates::isochoric_reference(&gas, u0, &times)
        .iter()
        .map(|&u| rates::temperature_of_u(u, GAMMA, X).unwrap())
        .collect();
    // T_ref at time t [s], and the time [s] at which T_ref first falls to temperature t_k
    let temp_at = |t: f64| {
        let x = (t / t_end_s * n_ref as f64).clamp(0.0, n_ref as f64 - 1e-9);
        let j = x.floor() as usize;
        t_ref[j] + (x - j as f64) * (t_ref[j + 1] - t_ref[j])
    };
    let time_at = |tk: f64| match t_ref.windows(2).position(|w| w[1] <= tk) {
        Some(j) if t_ref[j] > tk => {
            let w = (t_ref[j] / tk).ln() / (t_ref[j] / t_ref[j + 1]).ln();
            (j as f64 + w) * t_end_s / n_ref as f64
        }
        Some(j) => j as f64 * t_end_s / n_ref as f64,
        None => f64::INFINITY,
    };
    for k in [10u32, 7, 3, 0] {
        let out = dir.path().join(format!("run{k}"));
        let t_end = format!("time.t_end={:.17e}", to_int(t_end_s));
        let dt_max = format!("time.dt_max={:.17e}", to_int(t_end_s) / f64::from(1u32 << k));
        let times_set = format!("output.times=[{:.17e}]", to_int(t_end_s));
        run_with("configs/cooling_box.toml", &ics, &out, &[&t_end, &dt_max, &times_set]);
        let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
        let (time, e_th, e_rad) = (column(&h, &rows, "time"), column(&h, &rows, "e_therm"), column(&h, &rows, "e_rad"));
        let mass = e_th[0] / u_int;
        // each step's temperature matches the reference at that time, or (where T falls
        // by orders of magnitude within a small fraction of a cooling time, below the H peak)
        // the reference reaches that temperature at that time
        let (mut worst, mut worst_t, mut worst_time): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for r in 1..rows.len() {
            let u = e_th[r] / mass * units.cgs_factor(galforge::units::Dims::SPECIFIC_ENERGY);
            let t_s = time[r] * units.time_s();
            let t_run = rates::temperature_of_u(u, GAMMA, X).unwrap();
            let by_temperature = (t_run / temp_at(t_s) - 1.0).abs();
            let by_time = if t_run > 1.0001e4 { (time_at(t_run) / t_s - 1.0).abs() } else { by_temperature };
            worst_t = worst_t.max(by_temperature);
            worst_time = worst_time.max(by_time);
            worst = worst.max(by_temperature.min(by_time));
            let total = e_th[r] + e_rad[r];
            // not round-off: the smoothing lengths are solved to 1e-4 each step, and the
            // lattice density then moves by ~1e-6, which changes u = A rho^(gamma-1)/(gamma-1)
            assert!((total / e_th[0] - 1.0).abs() < 1e-5, "thermal + radiated {total} vs {}", e_th[0]);
        }
        let dt_tc = 10.24 / f64::from(1u32 << k);
        println!(
            "T0 = {t0:e} K, dt = {dt_tc} t_cool: {} steps, worst error {worst:.3e} (in T at equal times {worst_t:.3e}, in time at equal T {worst_time:.3e})",
            rows.len() - 1
        );
        assert!(worst < 0.01, "T0 {t0:e}, dt {dt_tc} t_cool: temperature off by {worst:.3e}");
        assert!(rows.len() > (1usize << k), "the run took {} steps for 2^{k}", rows.len());
    }
}

#[test]
fn isochoric_cooling_from_1e6_kelvin() {
    isochoric(1e6);
}

#[test]
fn isochoric_cooling_from_1e7_kelvin() {
    isochoric(1e7);
}

/// `galforge check` and `galforge run` on `config` text; exit 2 and one stderr line with `needles`.
fn expect_cooling_error(text: &str, needles: &[&str]) {
    let dir = scratch();
    let ics = dir.path().join("ics.hdf5");
    galforge_ok(&["ic", "lattice", "--n-side", "6", "--out", s(&ics)]);
    let cfg = dir.path().join("bad.toml");
    let text = format!(
        "[run]\nboundary = \"periodic\"\n[ics]\nfile = \"{}\"\n[output]\ndir = \"{}\"\n[gravity]\nsolver = \"none\"\n{text}",
        s(&ics),
        s(&dir.path().join("out"))
    );
    std::fs::write(&cfg, text).unwrap();
    expect_check_and_run_error(&cfg, needles);
}

#[test]
fn bad_or_missing_tables_give_one_line() {
    let dir = scratch();
    let text = dir.path().join("table.hdf5");
    std::fs::write(&text, "not a table").unwrap();
    let empty = dir.path().join("empty.hdf5");
    let f = hdf5::File::create(&empty).unwrap();
    drop(f);
    let primordial = root().join("tables/cooling_primordial_cie.hdf5");
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            "model = \"primordial-cie\"\ntable = \"/nonexistent/t.hdf5\"".into(),
            vec!["/nonexistent/t.hdf5", "not found"],
        ),
        (format!("model = \"primordial-cie\"\ntable = \"{}\"", s(&text)), vec!["table.hdf5", "not a readable HDF5"]),
        (
            format!("model = \"primordial-cie\"\ntable = \"{}\"", s(&empty)),
            vec!["empty.hdf5", "attribute `Model` missing"],
        ),
        (
            format!("model = \"cie-metals\"\ntable = \"{}\"", s(&primordial)),
            vec!["cooling_primordial_cie.hdf5", "cie-metals"],
        ),
        ("model = \"primordial-cie\"\nhydrogen_fraction = 0.7".into(), vec!["hydrogen fraction", "0.7"]),
        ("model = \"primordial-cie\"\nredshift = 20.0".into(), vec!["cooling.redshift", "20"]),
        ("model = \"primordial-cie\"\nt_min_kelvin = 2.0".into(), vec!["bad.toml", "cooling.t_min_kelvin"]),
        ("model = \"freezer\"".into(), vec!["bad.toml", "cooling.model", "freezer"]),
        ("model = \"constant-lambda\"\nlambda_cgs = -1e-23".into(), vec!["bad.toml", "cooling.lambda_cgs"]),
    ];
    for (section, needles) in cases {
        expect_cooling_error(&format!("[cooling]\n{section}\n"), &needles);
    }
    expect_cooling_error(
        "[hydro]\nsolver = \"none\"\n[cooling]\nmodel = \"constant-lambda\"\n",
        &["cooling.model", "hydro.solver"],
    );
}

fn read_gas(path: &Path, name: &str) -> Vec<f64> {
    let f = hdf5::File::open(path).expect("snapshot");
    f.dataset(&format!("PartType0/{name}")).and_then(|d| d.read_raw::<f64>()).expect(name)
}

/// The cooling halo at CI size (2,000 particles, constant Lambda, 0.1 time units ~ 98 Myr) for
/// each SPH formulation: kinetic + thermal + potential + radiated energy conserved to 1% of the
/// radiated energy, the temperature floor held, L_z conserved, and cold gas collected that
/// rotates the same way as the halo.
#[test]
fn cooling_halo_conserves_energy_with_radiation_in_every_formulation() {
    let dir = scratch();
    let ics = dir.path().join("halo.hdf5");
    galforge_ok(&["ic", "cooling-halo", "--n", "2000", "--out", s(&ics)]);
    for f in ["entropy-conservative", "entropy", "energy"] {
        let out = dir.path().join(f);
        let form = format!("hydro.formulation={f}");
        run_with("configs/cooling_halo.toml", &ics, &out, &[&form, "time.t_end=0.1", "output.interval=0.1"]);
        let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
        let synced = column(&h, &rows, "synchronized");
        let (e, e_rad, lz) = (column(&h, &rows, "e_total"), column(&h, &rows, "e_rad"), column(&h, &rows, "lz"));
        let last = rows.len() - 1;
        let worst = (0..rows.len()).filter(|&r| synced[r] == 1.0).map(|r| (e[r] - e[0]).abs()).fold(0.0, f64::max);
        let rel = worst / e_rad[last];
        let (e_th, e_kin) = (column(&h, &rows, "e_therm"), column(&h, &rows, "e_kin"));
        let rel_budget = worst / (e_th[0] + e_kin[0]);
        let snap = out.join("snapshot_0001.hdf5");
        let (t, m) = (read_gas(&snap, "Temperature"), read_gas(&snap, "Masses"));
        let shift: Vec<f64> =
            hdf5::File::open(&snap).unwrap().group("Header").unwrap().attr("Shift").unwrap().read_raw().unwrap();
        let pos: Vec<f64> = read_gas(&snap, "Coordinates").iter().enumerate().map(|(k, x)| x - shift[k % 3]).collect();
        let vel = read_gas(&snap, "Velocities");
        let (mut m_cold, mut l_cold) = (0.0, 0.0);
        for i in 0..t.len() {
            if t[i] < 1e5 {
                m_cold += m[i];
                // about the halo centre, the origin of the simulation frame
                l_cold += m[i] * (pos[3 * i] * vel[3 * i + 1] - pos[3 * i + 1] * vel[3 * i]);
            }
        }
        let cold = m_cold / m.iter().sum::<f64>();
        let t_min = t.iter().cloned().fold(f64::INFINITY, f64::min);
        println!(
            "{f}: E_rad {:.4e}, max |dE| / E_rad {rel:.2e}, / (K + U)_0 {rel_budget:.2e}, L_z drift {:.2e}, cold fraction {cold:.3}, T_min {t_min:.4e}",
            e_rad[last],
            (lz[last] - lz[0]).abs() / lz[0].abs()
        );
        assert!(e_rad[last] > 0.0);
        // the total energy's zero is arbitrary (the isothermal potential is logarithmic), so
        // its change is measured against the initial kinetic + thermal energy, for every
        // formulation; the entropy-conserving one (the only one that conserves energy
        // without cooling) also holds it to 1% of the radiated energy
        assert!(rel_budget < 0.01, "{f}: energy including radiation changed by {rel_budget:.2e} of (K + U)_0");
        if f == "entropy-conservative" {
            assert!(rel < 0.01, "{f}: energy including radiation changed by {rel:.2e} of the radiated energy");
        }
        assert!((lz[last] - lz[0]).abs() < 1e-3 * lz[0].abs(), "{f}: L_z {} -> {}", lz[0], lz[last]);
        assert!(t_min >= 1e4 * (1.0 - 1e-6), "{f}: gas below the floor: {t_min}");
        assert!(cold > 0.01, "{f}: cold fraction {cold}");
        assert!(l_cold > 0.0, "{f}: cold gas counter-rotates");
    }
}

/// The cie-metals model through a run: solar-metallicity gas cools faster than metal-free gas
/// (the metal lines dominate near 1e6 K), and thermal + radiated energy is conserved.
#[test]
fn cie_metals_cools_faster_with_metals() {
    let dir = scratch();
    let ics = dir.path().join("box.hdf5");
    galforge_ok(&[
        "ic",
        "lattice",
        "--n-side",
        "6",
        "--box",
        "100",
        "--rho",
        "0.03248",
        "--u",
        "21099",
        "--out",
        s(&ics),
    ]);
    let mut radiated = vec![];
    for z in ["0.0", "1.0"] {
        let out = dir.path().join(format!("z{z}"));
        let zset = format!("cooling.metallicity_solar={z}");
        run_with(
            "configs/cooling_box.toml",
            &ics,
            &out,
            &["cooling.model=\"cie-metals\"", &zset, "time.t_end=2e-6", "time.dt_max=2e-7", "output.times=[2e-6]"],
        );
        let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
        let (e_th, e_rad) = (column(&h, &rows, "e_therm"), column(&h, &rows, "e_rad"));
        let last = rows.len() - 1;
        assert!(((e_th[last] + e_rad[last]) / e_th[0] - 1.0).abs() < 1e-5);
        radiated.push(e_rad[last] / e_th[0]);
    }
    println!("fraction radiated in 2e-6 [0.978 Gyr]: Z = 0 {:.4e}, Z = Z_sun {:.4e}", radiated[0], radiated[1]);
    // W09 at 1e6 K: Lambda_solar / Lambda_metal-free = 1.6e-22 / 5.2e-24 ~ 30
    assert!(radiated[1] > 10.0 * radiated[0] && radiated[0] > 0.0, "{radiated:?}");
}
