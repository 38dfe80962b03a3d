//! Cooling in a UV background (issue 18) against answers computed without the code under test:
//! the photoionisation equilibrium against a separate, short implementation of KWH96 eqs.
//! 33-38 (its own rate fits, a damped fixed-point iteration on n_e); the equilibrium
//! temperature of the table against a root of the rates found directly; isochoric heating and
//! cooling towards it at any step; the table's interpolation error; a malformed background file.

mod common;

use common::*;
use galforge::physics::cooling::net::NetCooling;
use galforge::physics::cooling::rates;
use galforge::physics::cooling::table::{
    default_table_dir, CoolingTable, UVB_FILE, UVB_SLICE_ROWS_PER_DEX, UVB_TABLE_ROWS_PER_DEX,
};
use galforge::physics::cooling::uvb::{PhotoRates, UvBackground, FG20_FILE};
use galforge::units::{K_BOLTZMANN_CGS, M_PROTON_CGS};

const X: f64 = 0.76;
const GAMMA: f64 = 5.0 / 3.0;

fn fg20() -> UvBackground {
    UvBackground::read(&default_table_dir().join(FG20_FILE)).unwrap()
}

/// The independent twin: KWH96 Table 2 rate fits typed again, eqs. 33-38 with Gamma_gamma, and
/// n_e from a damped fixed-point iteration (the map n_e -> n_e(abundances) has slope in (-2, 0],
/// so the half-step iteration contracts). Returns (x_HI, x_HeII, n_e) per n_H.
fn twin_equilibrium(t: f64, n_h: f64, p: &PhotoRates) -> (f64, f64, f64) {
    let big = 1.0 + (t / 1e6).powf(0.7);
    let a_hp = 8.4e-11 / t.sqrt() * (t / 1e3).powf(-0.2) / big;
    let a_hep = 1.5e-10 * t.powf(-0.6353);
    let a_d = 1.9e-3 * t.powf(-1.5) * (-470_000.0 / t).exp() * (1.0 + 0.3 * (-94_000.0 / t).exp());
    let a_hepp = 3.36e-10 / t.sqrt() * (t / 1e3).powf(-0.2) / big;
    let corr = 1.0 + (t / 1e5).sqrt();
    let c_h0 = 5.85e-11 * t.sqrt() * (-157_809.1 / t).exp() / corr;
    let c_he0 = 2.38e-11 * t.sqrt() * (-285_335.4 / t).exp() / corr;
    let c_hep = 5.68e-12 * t.sqrt() * (-631_515.0 / t).exp() / corr;
    let y = (1.0 - X) / (4.0 * X);
    let (mut ne, mut out) = (n_h, (0.0, 0.0, 0.0));
    for _ in 0..100_000 {
        let n_h0 = n_h * a_hp / (a_hp + c_h0 + p.gamma_h0 / ne);
        let n_hp = n_h - n_h0;
        let he0_rate = c_he0 + p.gamma_he0 / ne;
        let hep_rate = c_hep + p.gamma_hep / ne;
        let n_hep = y * n_h / (1.0 + (a_hep + a_d) / he0_rate + hep_rate / a_hepp);
        let n_hepp = n_hep * hep_rate / a_hepp;
        let ne_new = n_hp + n_hep + 2.0 * n_hepp;
        out = (n_h0 / n_h, n_hep / n_h, ne_new / n_h);
        if (ne_new - ne).abs() < 1e-13 * ne {
            break;
        }
        ne = 0.5 * (ne + ne_new);
    }
    out
}

#[test]
fn equilibrium_abundances_agree_with_an_independent_evaluation() {
    let bg = fg20();
    let mut worst: f64 = 0.0;
    let mut points = 0;
    for z in [0.0, 3.0] {
        let photo = bg.rates_at(z);
        assert!(photo.gamma_h0 > 1e-14, "z = {z}: the background must be on");
        for i in 0..10 {
            for j in 0..10 {
                let t = 10f64.powf(3.5 + 3.5 * i as f64 / 9.0);
                let n_h = 10f64.powf(-6.0 + 7.0 * j as f64 / 9.0);
                let (a, residual) = rates::photoionisation_equilibrium(t, n_h, X, &photo);
                let (x_hi, x_heii, ne) = twin_equilibrium(t, n_h, &photo);
                for (name, got, want) in [("x_HI", a.h0, x_hi), ("x_HeII", a.hep, x_heii), ("n_e", a.e, ne)] {
                    let err = (got / want - 1.0).abs();
                    worst = worst.max(err);
                    assert!(err < 1e-2, "z {z}, T {t:.3e}, n_H {n_h:.1e}: {name} {got:.6e} vs {want:.6e}");
                }
                assert!(residual < 1e-10, "residual {residual}");
                points += 1;
            }
        }
    }
    println!("{points} points: worst relative difference {worst:.2e}");
    assert_eq!(points, 200);
}

/// The root of Lambda_net(T) at n_H, from the rates (bisection in ln T on 3e3..1e6 K).
fn t_eq_from_rates(n_h: f64, z: f64, photo: &PhotoRates) -> f64 {
    let net = |t: f64| rates::primordial_uvb(t, n_h, z, X, photo).0[0];
    let (mut lo, mut hi) = (3e3f64.ln(), 1e6f64.ln());
    assert!(net(lo.exp()) < 0.0 && net(hi.exp()) > 0.0, "no root bracketed at n_H {n_h}");
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if net(mid.exp()) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

fn committed_table() -> CoolingTable {
    CoolingTable::read(&default_table_dir().join(UVB_FILE)).unwrap()
}

/// The cooling function a run at redshift z uses: the slice computed at z.
fn function_at(z: f64) -> NetCooling {
    let (slice, _) = CoolingTable::primordial_uvb_at(X, &fg20(), vec![z], UVB_SLICE_ROWS_PER_DEX);
    NetCooling::from_table(&slice, GAMMA, z, 10.0).unwrap()
}

/// u [erg/g] at temperature t in equilibrium, from the rates.
fn u_of(t: f64, n_h: f64, photo: &PhotoRates) -> f64 {
    let mu = rates::primordial_uvb(t, n_h, 0.0, X, photo).0[2];
    K_BOLTZMANN_CGS * t / ((GAMMA - 1.0) * mu * M_PROTON_CGS)
}

#[test]
fn equilibrium_temperature_falls_with_density_and_isochoric_gas_converges_to_it() {
    let bg = fg20();
    for z in [0.0, 3.0] {
        let f = function_at(z);
        let photo = bg.rates_at(z);
        let mut last = f64::INFINITY;
        let mut line = format!("z = {z}: T_eq [K] at n_H = 1e-6..1e-1:");
        for k in 0..=5 {
            let n_h = 10f64.powf(-6.0 + k as f64);
            let rho = n_h * M_PROTON_CGS / X;
            let direct = t_eq_from_rates(n_h, z, &photo);
            // from the table: where its Lambda_net changes sign (bisection in u)
            let (mut lo, mut hi) = (u_of(3e3, n_h, &photo).ln(), u_of(1e6, n_h, &photo).ln());
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if f.lambda(mid.exp(), n_h) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let u_eq = (0.5 * (lo + hi)).exp();
            let tabled = f.temperature(u_eq, n_h);
            line += &format!(" {tabled:.4e} (rates {direct:.4e})");
            assert!((tabled / direct - 1.0).abs() < 0.01, "z {z} n_H {n_h}: T_eq {tabled} vs {direct}");
            assert!((3e3..1e5).contains(&tabled), "T_eq of order 1e4 K: {tabled}");
            assert!(z > 0.0 || tabled < last, "T_eq must fall with density at z = 0");
            last = tabled;
            // isochoric gas from 1e3 K (heated) and 1e6 K (cooled), steps of 0.01 to 100 of
            // the cooling (or heating) time at the start, for 30 relaxation times at the
            // equilibrium (1 / (n_H^2 / rho d Lambda / du)) or 300 starting times, the longer
            let eps = 1e-4;
            let slope = (f.lambda(u_eq * (1.0 + eps), n_h) - f.lambda(u_eq * (1.0 - eps), n_h)) / (2.0 * eps * u_eq);
            let t_relax = rho / (n_h * n_h * slope);
            assert!(t_relax > 0.0, "a stable equilibrium");
            for t0 in [1e3, 1e6] {
                let u0 = f.u_of_temperature(t0, n_h);
                let t_cool = (u0 * rho / (n_h * n_h * f.lambda(u0, n_h))).abs();
                let total = (30.0 * t_relax).max(300.0 * t_cool);
                for frac in [0.01, 0.1, 1.0, 10.0, 100.0] {
                    let dt = frac * t_cool;
                    let steps = (total / dt).ceil() as usize;
                    assert!(steps <= 10_000_000, "{steps} steps");
                    let mut u = u0;
                    for _ in 0..steps {
                        let next = f.cool(u, n_h, rho, dt);
                        // monotone towards the equilibrium: never past it
                        if t0 < tabled {
                            assert!(next >= u && next <= u_eq * (1.0 + 1e-6), "overshoot from below: {next} > {u_eq}");
                        } else {
                            assert!(next <= u && next >= u_eq * (1.0 - 1e-6), "overshoot from above: {next} < {u_eq}");
                        }
                        u = next;
                    }
                    let t_end = f.temperature(u, n_h);
                    assert!(
                        (t_end / tabled - 1.0).abs() < 0.01,
                        "z {z} n_H {n_h} from {t0} K with dt = {frac} t_cool ({steps} steps): {t_end} vs T_eq {tabled}"
                    );
                }
            }
        }
        println!("{line}");
    }
}

/// Worst |Lambda_net(table) - Lambda_net(rates)| / (cooling + heating) of `f` at redshift z over
/// points between the nodes in temperature (1e4-1e8 K) and density (1e-6-10 cm^-3), and where.
fn worst_error(f: &NetCooling, z: f64) -> (f64, f64, f64) {
    let photo = fg20().rates_at(z);
    let mut worst = (0.0, 0.0, 0.0);
    for i in 0..40 {
        for j in 0..12 {
            let t = 10f64.powf(4.0 + 4.0 * (i as f64 + 0.37) / 40.0);
            let n_h = 10f64.powf(-6.0 + 7.0 * (j as f64 + 0.53) / 12.0);
            let (n, _) = rates::photoionisation_equilibrium(t, n_h, X, &photo);
            let cool = rates::cooling_terms(t, &n, n_h, z).total();
            let heat = rates::photoheating(&n, n_h, &photo);
            let u = K_BOLTZMANN_CGS * t / ((GAMMA - 1.0) * n.mean_molecular_weight(X) * M_PROTON_CGS);
            let err = (f.lambda(u, n_h) - (cool - heat)).abs() / (cool.abs() + heat);
            if err > worst.0 {
                worst = (err, t, n_h);
            }
        }
    }
    worst
}

/// A run's cooling function (the slice at its redshift) against a direct evaluation of the
/// rates between the table's nodes in temperature and density: within 1% of the gross rate.
#[test]
fn interpolation_error_between_nodes() {
    for z in [0.0, 0.25, 1.7, 3.3, 6.0, 7.5] {
        let (err, t, n_h) = worst_error(&function_at(z), z);
        println!("z {z}: worst {err:.3e} of the gross rate at T {t:.3e} K, n_H {n_h:.2e}");
        assert!(err < 0.01, "z {z}: {err} at T {t}, n_H {n_h}");
    }
}

/// The committed table holds the slices (the same rows at its redshifts) and, interpolated in
/// ln(1 + z) between them as `cooling.table` does, departs from the rates by the amounts printed
/// (the background changes fast through helium and hydrogen reionisation).
#[test]
fn committed_table_between_its_redshifts() {
    let table = committed_table();
    for z in [0.0, 3.0, 6.0] {
        let (slice, _) = CoolingTable::primordial_uvb_at(X, &fg20(), vec![z], UVB_TABLE_ROWS_PER_DEX);
        let iz = table.redshift.iter().position(|&v| v == z).unwrap();
        let n = table.log_t.len() * table.log_nh.len();
        assert_eq!(&table.base.lambda[iz * n..(iz + 1) * n], &slice.base.lambda[..], "z {z}");
        assert_eq!(&table.photoheating.as_ref().unwrap()[iz * n..(iz + 1) * n], &slice.photoheating.unwrap()[..]);
        let (err, t, n_h) = worst_error(&NetCooling::from_table(&table, GAMMA, z, 10.0).unwrap(), z);
        println!("table at z {z}: worst {err:.3e} of the gross rate at T {t:.3e} K, n_H {n_h:.2e}");
        assert!(err < 0.03, "the committed table at its redshift {z}: {err}");
    }
    for z in [0.25, 1.25, 2.25, 3.25, 4.5, 5.5, 7.5, 9.5] {
        let (err, t, n_h) = worst_error(&NetCooling::from_table(&table, GAMMA, z, 10.0).unwrap(), z);
        println!("table at z {z}: worst {err:.3e} of the gross rate at T {t:.3e} K, n_H {n_h:.2e}");
    }
}

#[test]
fn a_malformed_background_file_is_named_with_its_line() {
    let dir = scratch();
    let bad = dir.path().join("TREECOOL_bad");
    std::fs::write(&bad, "0.0 1e-13 1e-13 1e-15 1e-24 1e-24 1e-26\n0.1 1e-13 oops 1e-15 1e-24 1e-24 1e-26\n").unwrap();
    let ics = dir.path().join("ics.hdf5");
    galforge_ok(&["ic", "cooling-halo", "--n", "500", "--out", s(&ics)]);
    let uvb_set = format!("cooling.uvb_file=\"{}\"", s(&bad));
    let sets = ["cooling.model=\"primordial-uvb\"", &uvb_set, "cooling.t_min_kelvin=100"];
    let args = run_args("configs/cooling_halo.toml", &ics, &dir.path().join("out"), &sets);
    let out = galforge(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("TREECOOL_bad") && err.contains("line 2, column 3"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

/// `cooling.redshift_of_time` follows z(t) by blending slices SLICE_STEP apart in ln(1 + z):
/// against the exact function at redshifts halfway between slices, the worst departure of
/// Lambda_net over the gross rate, printed: within 1% below z = 2.9, within 5% through helium
/// and hydrogen reionisation, where the background's rates jump between its rows.
#[test]
fn redshift_schedule_blends_slices_close_to_the_exact_function() {
    use galforge::physics::cooling::schedule::{RedshiftSchedule, SLICE_STEP};
    let mut s = RedshiftSchedule::new(&[[0.0, 0.0], [1.0, 10.0]], fg20(), X, GAMMA, 10.0);
    for k in [10, 60, 120, 135, 138, 140, 160, 190, 200, 210, 230] {
        let l = (k as f64 + 0.5) * SLICE_STEP;
        let z = l.exp_m1();
        let blend = s.function_at_ln1pz(l).unwrap();
        let (err, t, n_h) = worst_error(&blend, z);
        let (exact, _, _) = worst_error(&function_at(z), z);
        println!("z {z:.4}: blend {err:.3e} (exact slice {exact:.3e}) of the gross rate, worst at T {t:.3e} K, n_H {n_h:.2e}");
        assert!(err < if z < 2.9 { 0.01 } else { 0.05 }, "z {z}: {err}");
    }
    assert!((s.redshift_at(0.5) - (0.5 * 11f64.ln()).exp_m1()).abs() < 1e-12);
}

/// `galforge ic lattice` of uniform gas at n_H [cm^-3] and temperature t0 [K] (galactic units),
/// u from the rates' equilibrium mu; returns the file.
fn uniform_box(dir: &std::path::Path, n_h: f64, t0: f64, z: f64) -> std::path::PathBuf {
    use galforge::units::{Dims, Units};
    let units = Units::galactic();
    let photo = fg20().rates_at(z);
    let rho = n_h * M_PROTON_CGS / X;
    let mu = rates::primordial_uvb(t0, n_h, z, X, &photo).0[2];
    let u = K_BOLTZMANN_CGS * t0 / ((GAMMA - 1.0) * mu * M_PROTON_CGS);
    let ics = dir.join(format!("box_{t0}.hdf5"));
    let (rho_arg, u_arg) = (
        format!("{:.17e}", rho / units.cgs_factor(Dims::DENSITY)),
        format!("{:.17e}", u / units.cgs_factor(Dims::SPECIFIC_ENERGY)),
    );
    galforge_ok(&[
        "ic",
        "lattice",
        "--n-side",
        "6",
        "--box",
        "1000",
        "--rho",
        &rho_arg,
        "--u",
        &u_arg,
        "--out",
        s(&ics),
    ]);
    ics
}

/// The median Temperature field of a run's last snapshot.
fn final_temperature(out: &std::path::Path, k: usize) -> f64 {
    let f = hdf5::File::open(out.join(format!("snapshot_{k:04}.hdf5"))).unwrap();
    let mut t: Vec<f64> = f.group("PartType0").unwrap().dataset("Temperature").unwrap().read_raw().unwrap();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// Whole runs (SPH, kicks, the cooling stage) of a uniform box at n_H = 1e-2 cm^-3 and z = 0:
/// from 1e3 K (heated) and 1e6 K (cooled), with steps of 1/4 to 1/256 of the run, the gas ends
/// within 1% of the T_eq of the rates; the energy taken from the background is in e_absorbed.
/// With z(t) from 3 to 0 over the first half, the gas ends at T_eq(z = 0) too.
#[test]
fn isochoric_runs_reach_the_equilibrium_temperature() {
    use galforge::units::Units;
    let dir = scratch();
    let n_h = 1e-2;
    let t_eq = t_eq_from_rates(n_h, 0.0, &fg20().rates_at(0.0));
    // 40 relaxation times at the equilibrium: the run's own function gives the slope
    let f = function_at(0.0);
    let rho = n_h * M_PROTON_CGS / X;
    let u_eq = f.u_of_temperature(t_eq, n_h);
    let slope = (f.lambda(u_eq * 1.0001, n_h) - f.lambda(u_eq * 0.9999, n_h)) / (2e-4 * u_eq);
    let t_relax = rho / (n_h * n_h * slope);
    let u_hot = f.u_of_temperature(1e6, n_h);
    let t_cool_hot = u_hot * rho / (n_h * n_h * f.lambda(u_hot, n_h));
    let t_end = (40.0 * t_relax).max(5.0 * t_cool_hot) / Units::galactic().time_s();
    for t0 in [1e3, 1e6] {
        let ics = uniform_box(dir.path(), n_h, t0, 0.0);
        for k in [2u32, 8] {
            let out = dir.path().join(format!("run_{t0}_{k}"));
            let sets = [
                format!("time.t_end={t_end:.17e}"),
                format!("time.dt_max={:.17e}", t_end / f64::from(1u32 << k)),
                format!("output.times=[0.0, {t_end:.17e}]"),
                "cooling.model=\"primordial-uvb\"".into(),
                "cooling.t_min_kelvin=100".into(),
            ];
            let sets: Vec<&str> = sets.iter().map(|x| x.as_str()).collect();
            run_with("configs/cooling_box.toml", &ics, &out, &sets);
            let t_end_k = final_temperature(&out, 1);
            let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
            let absorbed = column(&h, &rows, "e_absorbed");
            println!(
                "from {t0:e} K, dt = t_end / {}: {t_end_k:.5e} K against T_eq {t_eq:.5e}; e_absorbed {:.3e}",
                1 << k,
                absorbed.last().unwrap()
            );
            assert!((t_end_k / t_eq - 1.0).abs() < 0.01, "from {t0} K, 2^{k} steps: {t_end_k} vs {t_eq}");
            if t0 < t_eq {
                assert!(*absorbed.last().unwrap() > 0.0, "heating books absorbed energy");
            }
        }
    }
    let ics = uniform_box(dir.path(), n_h, 1e6, 3.0);
    let out = dir.path().join("schedule");
    let sets = [
        format!("time.t_end={t_end:.17e}"),
        format!("time.dt_max={:.17e}", t_end / 64.0),
        format!("output.times=[0.0, {t_end:.17e}]"),
        "cooling.model=\"primordial-uvb\"".into(),
        "cooling.t_min_kelvin=100".into(),
        format!("cooling.redshift_of_time=[[0.0, 3.0], [{:.17e}, 0.0]]", 0.5 * t_end),
    ];
    let sets: Vec<&str> = sets.iter().map(|x| x.as_str()).collect();
    run_with("configs/cooling_box.toml", &ics, &out, &sets);
    let log = std::fs::read_to_string(out.join("galforge.log")).unwrap();
    assert!(log.contains("z from 3 at t = 0"), "the log names the schedule");
    let t_final = final_temperature(&out, 1);
    println!("z(t) from 3 to 0: {t_final:.5e} K against T_eq(z = 0) {t_eq:.5e}");
    assert!((t_final / t_eq - 1.0).abs() < 0.01, "{t_final} vs {t_eq}");
}
