//! `galforge ic disk-galaxy` (issue 14): the components, their masses and types, the stellar
//! disk's exponential and sech^2 profiles, the circular speed the velocities were built on
//! against a direct sum over the particles, the gas's vertical hydrostatic equilibrium, the
//! Toomre Q of the sample, bad requests refused; and a short run without cooling.

mod common;
use common::*;
use galforge::io::ics::read_particles;
use galforge::math::Vec3;
use galforge::particles::Particles;
use std::path::Path;

const G: f64 = 43007.1; // galactic units, kpc (km/s)^2 / (1e10 Msun), as Units::galactic()
const RD: f64 = 3.5;
const Z0: f64 = 0.35;

fn make(dir: &Path) -> (Particles, String) {
    let out = dir.join("ic.hdf5");
    let o = disk_galaxy_ic(&out, [20000, 6000, 1000, 2000], &["--seed", "3"]);
    (read_particles(&out).unwrap().particles, String::from_utf8_lossy(&o.stdout).to_string())
}

/// The value after `key` in the generator's report, e.g. "v_c(2.2 R_d) = 212.5".
fn reported(text: &str, key: &str) -> f64 {
    let rest = &text[text.find(key).unwrap_or_else(|| panic!("no {key} in {text}")) + key.len()..];
    rest.trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

/// Circular speed at R = 2.2 R_d in the plane from the radial pull, averaged over 64 points
/// of the ring, of every particle (direct sum, Plummer-softened at 0.05 kpc) plus `external(x)`.
fn ring_circular_speed(p: &Particles, external: impl Fn(Vec3) -> Vec3) -> f64 {
    let r = 2.2 * RD;
    let mut f_r = 0.0;
    for k in 0..64 {
        let phi = 2.0 * std::f64::consts::PI * k as f64 / 64.0;
        let x = Vec3::new(r * phi.cos(), r * phi.sin(), 0.0);
        let e = x / r;
        f_r += external(x).dot(&e);
        for i in 0..p.len() {
            let d = p.all.pos[i] - x;
            f_r += G * p.all.mass[i] * d.dot(&e) / (d.norm_squared() + 0.05f64.powi(2)).powf(1.5);
        }
    }
    (-f_r / 64.0 * r).sqrt()
}

fn centre_of_mass(p: &Particles) -> Vec3 {
    let m: f64 = p.all.mass.iter().sum();
    (0..p.len()).fold(Vec3::zeros(), |s, i| s + p.all.pos[i] * p.all.mass[i]) / m
}

#[test]
fn components_profiles_and_circular_speed() {
    let tmp = scratch();
    let (p, report) = make(tmp.path());
    assert_eq!(p.n_per_type(), [2000, 20000, 6000, 1000, 0, 0]);
    // masses per type [1e10 Msun]: the Hernquist halo of 1e12 inside its sampling radius 100 a,
    // (100 / 101)^2 of it; stellar disk 0.9 * 5e10; the bulge of 1e10 inside 100 a_b; gas 5e9
    let mass = |t: usize| p.type_range(t).map(|i| p.all.mass[i]).sum::<f64>();
    let inside_100a = (100.0f64 / 101.0).powi(2);
    for (t, want) in [(0, 0.5), (1, 100.0 * inside_100a), (2, 4.5), (3, inside_100a)] {
        assert!((mass(t) / want - 1.0).abs() < 1e-9, "type {t}: mass {} vs {want}", mass(t));
    }
    // the centre of mass is at rest; the disk's centre at the origin
    let m_tot: f64 = p.all.mass.iter().sum();
    let p_tot = (0..p.len()).fold(Vec3::zeros(), |s, i| s + p.all.vel[i] * p.all.mass[i]);
    assert!(p_tot.norm() / m_tot < 1e-10);
    let disk_sub = Particles::with_types(
        [0, 0, 6000, 0, 0, 0],
        {
            let mut c = galforge::particles::Common::with_len(6000);
            for (k, i) in p.type_range(2).enumerate() {
                (c.pos[k], c.mass[k]) = (p.all.pos[i], p.all.mass[i]);
            }
            c
        },
        galforge::particles::Gas::with_len(0),
    );
    // shot noise of the centre: R_rms / sqrt(N) = 8.6 kpc / 77 per axis
    assert!(centre_of_mass(&disk_sub).norm() < 0.5, "disk centre {:?}", centre_of_mass(&disk_sub));
    let disk: Vec<usize> = p.type_range(2).collect();
    // exponential surface density: the fraction of the disk inside R is 1 - (1 + x) e^-x
    for x in [0.5f64, 1.0, 2.0, 3.0, 5.0] {
        let inside = disk.iter().filter(|&&i| p.all.pos[i].xy().norm() < x * RD).count() as f64 / disk.len() as f64;
        let want: f64 = 1.0 - (1.0 + x) * (-x).exp();
        let noise = (want * (1.0 - want) / disk.len() as f64).sqrt();
        assert!((inside - want).abs() < 4.0 * noise + 1e-9, "M(<{x} R_d): {inside} vs {want}");
    }
    // sech^2 layer: z_rms = pi z0 / (2 sqrt 3)
    let z_rms = (disk.iter().map(|&i| p.all.pos[i].z.powi(2)).sum::<f64>() / disk.len() as f64).sqrt();
    let want = std::f64::consts::PI * Z0 / (2.0 * 3f64.sqrt());
    assert!((z_rms / want - 1.0).abs() < 0.05, "z_rms {z_rms} vs {want}");
    // the circular speed the velocities were built on, against G M / R from a direct sum of
    // every particle's pull at 64 points of the ring R = 2.2 R_d in the plane
    let v_c = reported(&report, "v_c(2.2 R_d) =");
    // ELN's epsilon_m uses the peak of the rotation curve, at least v_c(2.2 R_d)
    let eln = reported(&report, "(G M_d / R_d)^(1/2) =");
    let floor = v_c / (G * 5.0 / RD).sqrt();
    assert!(eln >= floor - 0.005 && eln < floor * 1.1, "epsilon_m {eln}, v_c(2.2 R_d) gives {floor}");
    let v_direct = ring_circular_speed(&p, |_| Vec3::zeros());
    println!("v_c(2.2 R_d): generator {v_c}, direct sum {v_direct:.1}");
    assert!((v_direct / v_c - 1.0).abs() < 0.03, "v_c {v_c} vs direct sum {v_direct}");
    // the stars stream below v_c (asymmetric drift), the gas nearly at it
    let mean_vphi = |t: usize, lo: f64, hi: f64| {
        let sel: Vec<usize> = p.type_range(t).filter(|&i| (lo..hi).contains(&p.all.pos[i].xy().norm())).collect();
        sel.iter()
            .map(|&i| {
                let x = p.all.pos[i];
                (x.x * p.all.vel[i].y - x.y * p.all.vel[i].x) / x.xy().norm()
            })
            .sum::<f64>()
            / sel.len() as f64
    };
    let (stars, gas) = (mean_vphi(2, 1.8 * RD, 2.6 * RD), mean_vphi(0, 1.8 * RD, 2.6 * RD));
    println!("mean v_phi at 1.8-2.6 R_d: stars {stars:.1}, gas {gas:.1} km/s");
    assert!(stars < gas && stars > 0.75 * v_c && (gas / v_c - 1.0).abs() < 0.05, "stars {stars}, gas {gas}, v_c {v_c}");
    // Toomre Q of the sample (sigma_R of the stars, kappa from the generator's flat-ish
    // rotation curve estimated as sqrt(2) v_c / R) at the reported minimum radius
    let r_q = reported(&report, "at R =");
    let sel: Vec<usize> = disk.iter().copied().filter(|&i| (p.all.pos[i].xy().norm() - r_q).abs() < 0.5).collect();
    let v_r: Vec<f64> = sel
        .iter()
        .map(|&i| {
            let x = p.all.pos[i];
            (x.x * p.all.vel[i].x + x.y * p.all.vel[i].y) / x.xy().norm()
        })
        .collect();
    let sigma_r = (v_r.iter().map(|v| v * v).sum::<f64>() / v_r.len() as f64).sqrt();
    let sigma_surface = 4.5 / (2.0 * std::f64::consts::PI * RD * RD) * (-r_q / RD).exp();
    let q = sigma_r * (2f64.sqrt() * v_c / r_q) / (3.36 * G * sigma_surface);
    println!("Q at R = {r_q}: {q:.2} from {} stars", sel.len());
    assert!((q / 1.5 - 1.0).abs() < 0.2, "Q {q}");
}

/// Isotropic Jeans sigma^2(r) = (1 / rho) int_r^inf rho G M(<r') / r'^2 dr' of a Hernquist
/// tracer of scale `a` in the monopole of the whole sample (M(<r) counted from the particles;
/// the normalisation of rho cancels): Binney & Tremaine (2008), eq. 4.216 with beta = 0.
fn jeans_sigma2_in_sample(p: &Particles, a: f64) -> impl Fn(f64) -> f64 {
    let mut by_r: Vec<(f64, f64)> = (0..p.len()).map(|i| (p.all.pos[i].norm(), p.all.mass[i])).collect();
    by_r.sort_by(|x, y| x.0.total_cmp(&y.0));
    let cum: Vec<f64> = by_r
        .iter()
        .scan(0.0, |m, x| {
            *m += x.1;
            Some(*m)
        })
        .collect();
    let radii: Vec<f64> = by_r.iter().map(|x| x.0).collect();
    let mass_inside = move |r: f64| {
        let k = radii.partition_point(|&x| x <= r);
        if k == 0 {
            0.0
        } else {
            cum[k - 1]
        }
    };
    let rho = move |r: f64| a / (r * (r + a).powi(3));
    move |r: f64| {
        let (lo, hi, n) = (r.ln(), (1000.0 * a).ln(), 4000);
        let h = (hi - lo) / n as f64;
        let f = |k: usize| {
            let x = (lo + h * k as f64).exp();
            rho(x) * G * mass_inside(x) / (x * x) * x
        };
        let sum: f64 = (0..=n).map(|k| if k == 0 || k == n { 0.5 * f(k) } else { f(k) }).sum();
        sum * h / rho(r)
    }
}

/// `--spherical-velocities df` (the default): the halo's and the bulge's mean v^2 in radial
/// shells against 3 sigma^2 of the isotropic Jeans equation in the monopole of the sampled
/// galaxy, which the distribution functions' shared potential stands for.
#[test]
fn halo_and_bulge_speeds_follow_the_jeans_equation_of_the_whole_galaxy() {
    let tmp = scratch();
    let (p, report) = make(tmp.path());
    let a_halo = reported(&report, "halo scale length");
    for (ptype, a, lo, hi, bins) in [(1, a_halo, 0.05, 5.0, 6), (3, 0.2 * RD, 0.1, 5.0, 3)] {
        let sigma2 = jeans_sigma2_in_sample(&p, a);
        for b in 0..bins {
            let edge = |k: usize| a * lo * (hi / lo).powf(k as f64 / bins as f64);
            let sel: Vec<usize> =
                p.type_range(ptype).filter(|&i| (edge(b)..edge(b + 1)).contains(&p.all.pos[i].norm())).collect();
            let n = sel.len() as f64;
            let v2: Vec<f64> = sel.iter().map(|&i| p.all.vel[i].norm_squared()).collect();
            let mean = v2.iter().sum::<f64>() / n;
            let noise = (v2.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt() / n.sqrt();
            let want = sel.iter().map(|&i| 3.0 * sigma2(p.all.pos[i].norm())).sum::<f64>() / n;
            println!(
                "type {ptype}, r = {:.2}-{:.2} kpc, {n} particles: <v^2> {mean:.0} +- {noise:.0}, Jeans 3 sigma^2 {want:.0}",
                edge(b),
                edge(b + 1)
            );
            assert!((mean - want).abs() < 4.0 * noise + 0.02 * want, "type {ptype} bin {b}: {mean} vs {want}");
        }
    }
}

/// `--spin` sets R_d by Mo, Mao & White (1998): the gas disk, which rotates at v_c, carries the
/// halo's specific angular momentum j = lambda sqrt(2) r_200 V_200 / sqrt(f_c) (their eqs.
/// 22-27 with j_d = m_d), measured from the particles; f_c agrees with their fit 2/3 + (c /
/// 21.5)^0.7; the stars' mean radius is 2 R_d.
#[test]
fn spin_sets_the_scale_length_of_mo_mao_white() {
    let tmp = scratch();
    let out = tmp.path().join("ic.hdf5");
    let (lambda, c) = (0.04, 10.0);
    let o = disk_galaxy_ic(&out, [4000, 6000, 500, 6000], &["--spin", "0.04", "--v200", "160"]);
    let report = String::from_utf8_lossy(&o.stdout).to_string();
    let (r200, v200) = (reported(&report, "r_200 ="), reported(&report, "V_200 ="));
    let (rd, f_c) = (reported(&report, "R_d ="), reported(&report, "f_c ="));
    assert!((v200 - 160.0).abs() < 0.05, "V_200 {v200}");
    // V_200 = 10 H_0 r_200 with H_0 = 70 km/s/Mpc
    assert!((r200 / (160.0 / 0.7) - 1.0).abs() < 1e-4, "r_200 {r200}");
    let fit = 2.0 / 3.0 + (c / 21.5f64).powf(0.7);
    assert!((f_c / fit - 1.0).abs() < 0.01, "f_c {f_c} vs MMW's fit {fit}");
    let p = read_particles(&out).unwrap().particles;
    let gas: Vec<usize> = p.type_range(0).collect();
    let m: f64 = gas.iter().map(|&i| p.all.mass[i]).sum();
    let l: f64 = gas.iter().map(|&i| p.all.mass[i] * p.all.pos[i].xy().perp(&p.all.vel[i].xy())).sum();
    let want = lambda * 2f64.sqrt() * r200 * v200 / f_c.sqrt();
    println!("R_d = {rd} kpc; gas j = {:.1} kpc km/s against MMW's {want:.1}", l / m);
    assert!((l / m / want - 1.0).abs() < 0.05, "gas j {} vs {want}", l / m);
    let stars: Vec<usize> = p.type_range(2).collect();
    let mean_r = stars.iter().map(|&i| p.all.pos[i].xy().norm()).sum::<f64>() / stars.len() as f64;
    // exponential disk: <R> = 2 R_d, standard deviation sqrt(2) R_d
    let noise = 2f64.sqrt() * rd / (stars.len() as f64).sqrt();
    assert!((mean_r - 2.0 * rd).abs() < 4.0 * noise, "<R> {mean_r} vs 2 R_d = {}", 2.0 * rd);
}

/// The gas layer is in vertical hydrostatic equilibrium: the thin isothermal layer's rms
/// height sqrt(<z^2>) against c_s / nu with nu^2 = 4 pi G rho_* the stars' midplane density
/// (the stars dominate the vertical pull within the gas layer; the gas's own gravity and the
/// halo add 10-20%).
#[test]
fn gas_layer_is_thin_and_hydrostatic() {
    let tmp = scratch();
    let (p, report) = make(tmp.path());
    let z_rms_rd = reported(&report, "rms height");
    let gas: Vec<usize> = p.type_range(0).filter(|&i| (p.all.pos[i].xy().norm() / RD - 1.0).abs() < 0.25).collect();
    let z_rms = (gas.iter().map(|&i| p.all.pos[i].z.powi(2)).sum::<f64>() / gas.len() as f64).sqrt();
    assert!((z_rms / z_rms_rd - 1.0).abs() < 0.15, "gas z_rms {z_rms} vs reported {z_rms_rd}");
    // u of 1e4 K primordial gas in CIE (mostly neutral): c^2 = (gamma - 1) u
    let u = p.gas.u[0];
    let c = ((2.0 / 3.0) * u).sqrt();
    let rho_star = 4.5 / (2.0 * std::f64::consts::PI * RD * RD) * (-1.0f64).exp() / (2.0 * Z0);
    let nu = (4.0 * std::f64::consts::PI * G * rho_star).sqrt();
    let ratio = z_rms_rd / (c / nu);
    println!("gas rms height at R_d {z_rms_rd} kpc, c / nu = {:.4} kpc, ratio {ratio:.3}", c / nu);
    assert!(ratio > 0.7 && ratio < 1.0, "ratio {ratio}");
}

#[test]
fn bad_requests_exit_2_naming_the_option() {
    let tmp = scratch();
    let out = tmp.path().join("x.hdf5");
    for (args, needle) in [
        (vec!["--toomre-q", "-1"], "--toomre-q -1"),
        (vec!["--concentration", "0.5"], "--concentration 0.5"),
        (vec!["--disk-fraction", "-0.1"], "--disk-fraction -0.1"),
        (vec!["--n-disk", "0"], "--n-disk 0"),
        (vec!["--m200", "-5"], "--m200 -5"),
        (vec!["--spin", "0.7"], "--spin 0.7"),
        (vec!["--v200", "-3"], "--v200 -3"),
        (vec!["--n-halo", "100000000000000"], "--n-halo 100000000000000"),
    ] {
        let mut a = vec!["ic", "disk-galaxy", "--out", s(&out)];
        a.extend(args);
        let o = galforge(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{a:?}: {err}");
        assert!(err.contains(needle), "{a:?}: {err}");
        assert!(!out.exists());
    }
}

/// A small galaxy in its fixed halo (`--n-halo 0`, configs/disk_static.toml) evolved for 25
/// Myr (a third of a vertical oscillation at 2 R_d) without cooling: energy conserved, the
/// stellar surface density within 3 sigma of Poisson noise in every bin from 1 to 4 R_d, no bar
/// (A2 < 0.1) and the median-based scale height within 15%. The halo is fixed because 20,000
/// halo particles (5e7 Msun each) heat the disk five times faster than the default's 1e5
/// (the README's heating experiment): that is the halo's resolution, not the disk's
/// equilibrium. The 1 Gyr figures of the full-size default, live and fixed, are in the README.
#[test]
fn small_galaxy_stays_in_equilibrium_for_25_myr() {
    let tmp = scratch();
    let ics = tmp.path().join("ic.hdf5");
    disk_galaxy_ic(&ics, [0, 20000, 2000, 2000], &[]);
    let out = tmp.path().join("out");
    run_with(
        "configs/disk_static.toml",
        &ics,
        &out,
        &["time.t_end=0.0256", "output.interval=0.0256", "output.diagnostics_every=1"],
    );
    let o = galforge_ok(&[
        "analyze",
        "disk-equilibrium",
        s(&out.join("snapshot_0000.hdf5")),
        s(&out.join("snapshot_0001.hdf5")),
        "--json",
    ]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &j["changes"][0];
    println!("{c}");
    let f = |k: &str| c[k].as_f64().unwrap();
    assert!(f("sigma_change") < 3.0 * f("sigma_noise"), "{c}");
    assert!(f("a2_max") < 0.1, "{c}");
    assert!(f("z0_median_change") < 0.15, "{c}");
    let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
    let e = column(&h, &rows, "e_total");
    let de = (e[e.len() - 1] - e[0]).abs() / e[0].abs();
    assert!(de < 1e-3, "energy drift {de}");
}

/// `--radial-dispersion q-profile` gives the same Q at every radius (here measured from the
/// sample with the analysis' spherical kappa, which reads a few per cent low), `scaled` its
/// minimum near 2 R_d and a rise outwards: the local draws, before orbit phases spread them.
#[test]
fn q_profile_is_flat_and_scaled_rises_outwards() {
    let tmp = scratch();
    let q_of = |mode: &str| -> Vec<f64> {
        let ics = tmp.path().join(format!("{mode}.hdf5"));
        galforge_ok(&[
            "ic",
            "disk-galaxy",
            "--out",
            s(&ics),
            "--n-halo",
            "20000",
            "--n-disk",
            "20000",
            "--n-bulge",
            "2000",
            "--gas-fraction",
            "0",
            "--radial-dispersion",
            mode,
            "--disk-phases",
            "local",
        ]);
        let o = galforge_ok(&["analyze", "disk-equilibrium", s(&ics), s(&ics), "--json"]);
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        j["states"][0]["q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    let flat = q_of("q-profile");
    let scaled = q_of("scaled");
    println!("Q by bin: q-profile {flat:?}, scaled {scaled:?}");
    assert!(flat.iter().all(|q| (q / 1.5 - 1.0).abs() < 0.12), "{flat:?}");
    assert!(scaled[5] > 1.2 * scaled[1] && scaled.iter().all(|&q| q > 1.3), "{scaled:?}");
}

/// The same galaxy written by `ic disk-galaxy` (HDF5) and converted to GADGET binary by `ic
/// convert --format gadget-binary` runs to identical snapshots: every particle's position,
/// velocity and gas energy bit for bit after the same 100-odd steps.
#[test]
fn hdf5_and_gadget_binary_ics_give_identical_runs() {
    let tmp = scratch();
    let (h5, bin) = (tmp.path().join("ic.hdf5"), tmp.path().join("ic.gadget"));
    disk_galaxy_ic(&h5, [3000, 3000, 500, 1000], &[]);
    galforge_ok(&["ic", "convert", s(&h5), s(&bin), "--format", "gadget-binary"]);
    let run = |ics: &Path, name: &str| -> (galforge::particles::Particles, usize) {
        let out = tmp.path().join(name);
        run_with("configs/disk_equilibrium.toml", ics, &out, &["time.t_end=0.02", "output.times=[0.02]"]);
        let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
        let steps = *column(&h, &rows, "step").last().unwrap() as usize;
        (read_particles(&out.join("snapshot_0000.hdf5")).unwrap().particles, steps)
    };
    let (a, steps_a) = run(&h5, "from_hdf5");
    let (b, steps_b) = run(&bin, "from_binary");
    println!("{steps_a} steps");
    assert!(steps_a >= 100 && steps_a == steps_b, "{steps_a} and {steps_b} steps");
    assert_eq!(a.n_per_type(), b.n_per_type());
    assert_eq!(a.all.id, b.all.id);
    assert_eq!(a.all.pos, b.all.pos);
    assert_eq!(a.all.vel, b.all.vel);
    assert_eq!(a.gas.u, b.gas.u);
}

/// `--n-halo 0` leaves the halo unsampled and prints the `[external]` table that replaces it:
/// that fixed Hernquist potential plus a direct sum over the particles gives back the circular
/// speed at 2.2 R_d the velocities were built on.
#[test]
fn static_halo_prints_the_external_potential_the_disk_was_built_in() {
    let tmp = scratch();
    let (cfg, v_c, v_direct) = static_halo_circular_speed(tmp.path(), &[]);
    // SDH05's Hernquist halo of M_200 = 1e12 Msun with a = r_s (2 [ln(1 + c) - c / (1 + c)])^(1/2)
    assert_eq!(cfg.kind, galforge::config::ExternalKind::Hernquist);
    assert!((cfg.mass / 100.0 - 1.0).abs() < 1e-12, "{cfg:?}");
    let r_s = r200_kpc() / 10.0;
    let a = r_s * (2.0 * (11f64.ln() - 10.0 / 11.0)).sqrt();
    assert!((cfg.scale_radius / a - 1.0).abs() < 1e-3, "{cfg:?} against a = {a}");
    println!("static Hernquist halo: v_c(2.2 R_d) generator {v_c}, external + direct sum {v_direct:.1}");
    assert!((v_direct / v_c - 1.0).abs() < 0.03, "v_c {v_c} vs {v_direct}");
}

/// The same with `--halo nfw`: the printed table is the NFW halo of virial mass M_200 and
/// r_s = r_200 / c, whose force inside r_200 is the truncated halo's.
#[test]
fn static_nfw_halo_prints_its_external_potential() {
    let tmp = scratch();
    let (cfg, v_c, v_direct) = static_halo_circular_speed(tmp.path(), &["--halo", "nfw"]);
    assert_eq!(cfg.kind, galforge::config::ExternalKind::Nfw);
    assert!((cfg.mass / 100.0 - 1.0).abs() < 1e-12 && (cfg.concentration - 10.0).abs() < 1e-12, "{cfg:?}");
    // (to the precision of the test's G)
    assert!((cfg.scale_radius / (r200_kpc() / 10.0) - 1.0).abs() < 1e-4, "{cfg:?}");
    println!("static NFW halo: v_c(2.2 R_d) generator {v_c}, external + direct sum {v_direct:.1}");
    assert!((v_direct / v_c - 1.0).abs() < 0.03, "v_c {v_c} vs {v_direct}");
}

/// r_200 of M_200 = 1e12 Msun for H_0 = 70 km/s/Mpc: G M_200 / r_200^3 = 100 H_0^2 [kpc].
fn r200_kpc() -> f64 {
    (G * 100.0 / (100.0 * 0.07f64.powi(2))).cbrt()
}

/// `ic disk-galaxy --n-halo 0` (plus `extra`): no halo particles; the printed `[external]`
/// table, and the circular speed at 2.2 R_d as reported and as that potential plus a direct
/// sum over the particles give it.
fn static_halo_circular_speed(dir: &Path, extra: &[&str]) -> (galforge::config::ExternalConfig, f64, f64) {
    let out = dir.join("ic.hdf5");
    let args: Vec<&str> = ["--seed", "3"].into_iter().chain(extra.iter().copied()).collect();
    let o = disk_galaxy_ic(&out, [0, 6000, 1000, 2000], &args);
    let report = String::from_utf8_lossy(&o.stdout).to_string();
    let p = read_particles(&out).unwrap().particles;
    assert_eq!(p.n_per_type(), [2000, 0, 6000, 1000, 0, 0]);
    let table = &report[report.find("[external]").unwrap_or_else(|| panic!("no [external] in {report}"))..];
    let doc: toml::Table = toml::from_str(table).unwrap();
    let cfg: galforge::config::ExternalConfig = doc["external"].clone().try_into().unwrap();
    let halo = galforge::physics::external::Profile::from_config(&cfg, G).unwrap();
    (cfg, reported(&report, "v_c(2.2 R_d) ="), ring_circular_speed(&p, |x| halo.acc_pot(x).0))
}

/// sigma_phi^2 of the stellar disk (PartType2) in six annuli over 1-4 R_d, about the disk's
/// centre of mass and mean velocity.
fn azimuthal_dispersions(path: &Path) -> Vec<f64> {
    let p = read_particles(path).unwrap().particles;
    let disk: Vec<usize> = p.type_range(2).collect();
    let n = disk.len() as f64;
    let centre = disk.iter().fold(Vec3::zeros(), |s, &i| s + p.all.pos[i]) / n;
    let v_mean = disk.iter().fold(Vec3::zeros(), |s, &i| s + p.all.vel[i]) / n;
    let mut acc = [(0.0, 0.0, 0.0); 6];
    for &i in &disk {
        let (x, v) = (p.all.pos[i] - centre, p.all.vel[i] - v_mean);
        let r = x.xy().norm();
        let k = ((r / RD - 1.0) / 0.5).floor();
        if (0.0..6.0).contains(&k) {
            let v_phi = (x.x * v.y - x.y * v.x) / r;
            let b = &mut acc[k as usize];
            (b.0, b.1, b.2) = (b.0 + 1.0, b.1 + v_phi, b.2 + v_phi * v_phi);
        }
    }
    acc.iter().map(|(n, s, s2)| s2 / n - (s / n).powi(2)).collect()
}

/// Local Gaussian draws (`--disk-phases local`, MakeNewDisk's construction) are not stationary:
/// stars on eccentric orbits from the warm inner disk reach the outer annuli within a quarter
/// epicycle, and sigma_phi^2 there jumps. With orbit phases (the default) the disk starts in
/// that mixed state. A 44,000-star galaxy (no gas) in its fixed halo for 51 Myr: the largest change of
/// sigma_phi^2 over 1-4 R_d exceeds 30% with local draws and stays below 15% with orbit phases
/// (noise about 2-4% per annulus; measured 1.66 and 0.10).
#[test]
fn orbit_phases_keep_the_velocity_ellipsoid_that_local_draws_lose() {
    let tmp = scratch();
    let change = |mode: &str| -> f64 {
        let ics = tmp.path().join(format!("{mode}.hdf5"));
        let out = tmp.path().join(mode);
        disk_galaxy_ic(&ics, [0, 40000, 4000, 0], &["--gas-fraction", "0", "--disk-phases", mode]);
        run_with("configs/disk_static.toml", &ics, &out, &["time.t_end=0.05227", "output.interval=0.05227"]);
        let (a, b) = (
            azimuthal_dispersions(&out.join("snapshot_0000.hdf5")),
            azimuthal_dispersions(&out.join("snapshot_0001.hdf5")),
        );
        println!("{mode}: sigma_phi^2 by annulus {a:.0?} -> {b:.0?}");
        a.iter().zip(&b).map(|(x, y)| (y / x - 1.0).abs()).fold(0.0, f64::max)
    };
    let (local, orbit) = (change("local"), change("orbit"));
    println!("largest change of sigma_phi^2: local {local:.3}, orbit {orbit:.3}");
    assert!(local > 0.3, "local draws should relax: {local}");
    assert!(orbit < 0.15, "orbit phases should start relaxed: {orbit}");
}
