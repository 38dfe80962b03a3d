//! The Jeans-resolution diagnosis (issue 15, point 1) on the gas disk of a small
//! `ic disk-galaxy`: the snapshot's JeansMassRatio and JeansLengthRatio equal an independent
//! evaluation of lambda_J = (pi c_s^2 / (G rho))^(1/2) and M_J = (pi^(5/2) / 6) c_s^3
//! G^(-3/2) rho^(-1/2) from the snapshot's Density, InternalEnergy, Masses and
//! SmoothingLength; diagnostics.csv's counts agree with the fields at the same time; "warn"
//! logs the unresolved fraction.

mod common;
use common::*;

/// A small `ic disk-galaxy` whose disk is half gas at 1e4 K: most of its gas is below the
/// Jeans resolution at this N.
fn gas_rich_disk(dir: &std::path::Path) -> std::path::PathBuf {
    let ics = dir.join("ic.hdf5");
    disk_galaxy_ic(&ics, [4000, 4000, 500, 3000], &["--gas-temperature", "1e4", "--gas-fraction", "0.5"]);
    ics
}

#[test]
fn jeans_fields_columns_and_warning_agree_with_an_independent_evaluation() {
    let tmp = scratch();
    let ics = gas_rich_disk(tmp.path());
    // with ASPH the length ratio is over the thinnest principal length 1 / (largest eigenvalue of H)
    for smoothing in ["isotropic", "asph"] {
        let out = tmp.path().join(format!("out_{smoothing}"));
        let smooth = format!("hydro.smoothing=\"{smoothing}\"");
        run_with(
            "configs/disk_equilibrium.toml",
            &ics,
            &out,
            // hydro.neighbours left at 0, the kernel's default (64 for the cubic spline)
            &["time.t_end=0.004", "output.times=[0.004]", "jeans.action=\"warn\"", &smooth],
        );
        check_jeans_fields(&out, smoothing == "asph");
    }
}

/// The Jeans fields, columns and log lines of run `out` against an independent evaluation.
fn check_jeans_fields(out: &std::path::Path, asph: bool) {
    let snap = out.join("snapshot_0000.hdf5");
    let f = hdf5::File::open(&snap).unwrap();
    let g = f.group("PartType0").unwrap();
    let read = |name: &str| -> Vec<f64> { g.dataset(name).unwrap().read_raw().unwrap() };
    let (rho, u, m, h) = (read("Density"), read("InternalEnergy"), read("Masses"), read("SmoothingLength"));
    let kernel_length: Vec<f64> = if asph {
        let tensor = read("SmoothingTensor");
        let thinnest = thinnest_lengths(&tensor);
        let flattest = thinnest.iter().zip(&h).map(|(t, h)| t / h).fold(1.0, f64::min);
        println!("ASPH: thinnest principal length down to {flattest:.4} h");
        assert!(flattest < 0.999, "the disk's kernels have flattened: {flattest}");
        thinnest
    } else {
        h.clone()
    };
    let (mass_ratio, length_ratio) = (read("JeansMassRatio"), read("JeansLengthRatio"));
    let (gamma, g_newton, n_ngb) = (5.0f64 / 3.0, 43007.1f64, 64.0);
    let pi = std::f64::consts::PI;
    let mut unresolved = 0;
    for i in 0..rho.len() {
        let c2 = gamma * (gamma - 1.0) * u[i];
        let lambda = (pi * c2 / (g_newton * rho[i])).sqrt();
        let m_j = pi.powf(2.5) / 6.0 * c2.powf(1.5) / (g_newton.powf(1.5) * rho[i].sqrt());
        assert!((mass_ratio[i] / (m_j / (n_ngb * m[i])) - 1.0).abs() < 1e-4, "particle {i}");
        assert!((length_ratio[i] / (lambda / kernel_length[i]) - 1.0).abs() < 1e-4, "particle {i}");
        unresolved += usize::from(m_j / (n_ngb * m[i]) < 1.5);
    }
    let lo = mass_ratio.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = mass_ratio.iter().copied().fold(0.0, f64::max);
    println!("{unresolved} of {} gas particles unresolved; M_J / (N_ngb m) from {lo:.3e} to {hi:.3e}", rho.len());
    assert!(
        unresolved > 0 && unresolved < rho.len(),
        "the thin 1e4 K layer of a gas-rich disk is partly unresolved at this N"
    );
    let (hd, rows) = read_diagnostics(&out.join("diagnostics.csv"));
    let last = column(&hd, &rows, "jeans_unresolved");
    assert_eq!(*last.last().unwrap() as usize, unresolved);
    let frac = column(&hd, &rows, "jeans_unresolved_mass_fraction");
    assert!((frac.last().unwrap() - unresolved as f64 / rho.len() as f64).abs() < 1e-12, "equal gas masses");
    let log = std::fs::read_to_string(out.join("galforge.log")).unwrap();
    assert!(log.contains("jeans: ") && log.contains("of the gas mass, have M_J <"), "{log}");
    // the softening regime: 2.8 * 0.05 kpc against the dense gas's h (hundreds of pc here)
    let line = log.lines().find(|l| l.contains("gas softening support")).expect("regime line");
    assert!(line.contains("regime eps << h") && line.contains("warning"), "{line}");
}

/// `jeans.action = "abort"` stops at the end of the first step with an unresolved active gas
/// particle: exit 3, one line naming it (ID, density, temperature, ratio), and a snapshot
/// (`jeans_abort.hdf5`) and a checkpoint in the output directory, where the named particle's
/// JeansMassRatio is the one in the message.
#[test]
fn abort_writes_a_snapshot_and_a_checkpoint_and_names_the_particle() {
    let tmp = scratch();
    let ics = gas_rich_disk(tmp.path());
    let out = tmp.path().join("out");
    let (ics_set, out_set) = (format!("ics.file={}", s(&ics)), format!("output.dir={}", s(&out)));
    let o = galforge(&[
        "run",
        "configs/disk_equilibrium.toml",
        "--set",
        &ics_set,
        "--set",
        &out_set,
        "--set",
        "time.t_end=0.05",
        "--set",
        "jeans.action=\"abort\"",
        "--set",
        "hydro.neighbours=48",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for needle in [
        "gas particle ID ",
        "density ",
        "temperature ",
        " K,",
        "M_J / (N_ngb m) = ",
        "jeans_abort.hdf5",
        "restart.hdf5",
    ] {
        assert!(err.contains(needle), "{needle}: {err}");
    }
    assert!(out.join("jeans_abort.hdf5").exists() && out.join("restart.hdf5").exists());
    let id: u64 = err.split("gas particle ID ").nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
    let ratio: f64 =
        err.split("M_J / (N_ngb m) = ").nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
    let f = hdf5::File::open(out.join("jeans_abort.hdf5")).unwrap();
    let g = f.group("PartType0").unwrap();
    let ids: Vec<u64> = g.dataset("ParticleIDs").unwrap().read_raw().unwrap();
    let ratios: Vec<f64> = g.dataset("JeansMassRatio").unwrap().read_raw().unwrap();
    let k = ids.iter().position(|&x| x == id).expect("the named particle is gas");
    assert!(ratio < 1.5 && (ratios[k] / ratio - 1.0).abs() < 1e-3, "field {} vs message {ratio}", ratios[k]);
    // the snapshot reads in galforge info and in yt and pynbody
    galforge_ok(&["info", s(&out.join("jeans_abort.hdf5"))]);
    let check = root().join("tools/check_readers.py");
    let o = std::process::Command::new(python()).args([s(&check), s(&out.join("jeans_abort.hdf5"))]).output().unwrap();
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

/// `jeans.action = "floor"` (mass form, N_J = 10): diagnostics.csv's `jeans_floored` equals
/// an independent count from the snapshot (P = (gamma - 1) rho u below (4 / pi) N_J^(2/3) G
/// rho^2 H^2 / gamma); on this unresolved gas disk the floor holds every particle, and where
/// the run without it collapses its densest gas fourfold in 10 Myr, the floored run's densest
/// gas expands instead; with the floor's work booked in e_total, energy is conserved as well as
/// without the floor.
#[test]
fn pressure_floor_counts_agree_and_the_floor_stops_the_collapse() {
    let tmp = scratch();
    let ics = gas_rich_disk(tmp.path());
    let rho_max = |action: &str| -> (f64, f64, usize, Vec<f64>, f64) {
        let out = tmp.path().join(action);
        let act = format!("jeans.action=\"{action}\"");
        run_with(
            "configs/disk_equilibrium.toml",
            &ics,
            &out,
            &["time.t_end=0.01", "output.times=[0.0, 0.01]", &act, "hydro.neighbours=48"],
        );
        let read = |k: usize, name: &str| -> Vec<f64> {
            let f = hdf5::File::open(out.join(format!("snapshot_000{k}.hdf5"))).unwrap();
            f.group("PartType0").unwrap().dataset(name).unwrap().read_raw().unwrap()
        };
        let max = |v: Vec<f64>| v.into_iter().fold(0.0, f64::max);
        let (rho, u, h) = (read(1, "Density"), read(1, "InternalEnergy"), read(1, "SmoothingLength"));
        let (gamma, g, pi) = (5.0f64 / 3.0, 43007.1f64, std::f64::consts::PI);
        let floored = (0..rho.len())
            .filter(|&i| {
                (gamma - 1.0) * rho[i] * u[i] < 4.0 / pi * 10f64.powf(2.0 / 3.0) * g * (rho[i] * h[i]).powi(2) / gamma
            })
            .count();
        let (hd, rows) = read_diagnostics(&out.join("diagnostics.csv"));
        let column_floored = if action == "floor" { column(&hd, &rows, "jeans_floored") } else { vec![] };
        let e = column(&hd, &rows, "e_total");
        let de = (e[e.len() - 1] - e[0]) / e[0].abs();
        (max(read(0, "Density")), max(rho), floored, column_floored, de)
    };
    let (off_0, off_1, _, _, de_off) = rho_max("off");
    let (fl_0, fl_1, floored, column_floored, de_floor) = rho_max("floor");
    println!(
        "densest gas: off {off_0:.3} -> {off_1:.3}, floor {fl_0:.3} -> {fl_1:.3}; {floored} floored; dE/|E| off {de_off:.2e}, floor {de_floor:.2e}"
    );
    // the floor's work is booked (e_floor, in e_total): the books close as well as without it
    assert!(de_floor.abs() < 2.0 * de_off.abs() + 1e-4, "energy: floor {de_floor:.3e} against {de_off:.3e}");
    assert_eq!(*column_floored.last().unwrap() as usize, floored);
    assert!(floored > 2900, "{floored} of 3000 on the floor");
    assert!(off_1 > 2.0 * off_0, "without the floor the unresolved gas collapses: {off_0} -> {off_1}");
    assert!(fl_1 < fl_0, "the floor holds it up: {fl_0} -> {fl_1}");
}

/// Issue 15 point 4: at deliberately poor resolution (the gas-rich disk above, cooling to its
/// 1e4 K floor so that it stays cold, 48 neighbours; most of its gas starts below Bate &
/// Burkert's resolution mass 1.5 N_ngb m in Jeans mass) the gas fragments without the Jeans
/// floor: in 50 Myr knots collapse to more than ten times the densest gas of the initial
/// conditions, and friends-of-friends on that gas (linking length half the median h of it,
/// groups of at least 32 particles: `analysis::clumps::friends_of_friends`) finds clumps
/// lighter than the resolution mass. With the floor no gas gets that dense, so no such clump
/// forms. The same holds with ASPH kernels, whose floor takes the thinnest principal length as
/// the kernel length.
#[test]
fn without_the_floor_unresolved_gas_fragments_below_the_resolution_mass() {
    use galforge::analysis::clumps::{friends_of_friends, CLUMP_MIN_MEMBERS};
    use galforge::math::Vec3;
    let tmp = scratch();
    let ics = gas_rich_disk(tmp.path());
    let read = |path: &std::path::Path, name: &str| -> Vec<f64> {
        let f = hdf5::File::open(path).unwrap();
        f.group("PartType0").unwrap().dataset(name).unwrap().read_raw().unwrap()
    };
    let m_gas = read(&ics, "Masses")[0];
    let m_res = 1.5 * 48.0 * m_gas;
    // clump masses (descending) of the gas denser than ten times the initial maximum
    let clumps = |action: &str, smoothing: &str| -> (Vec<f64>, f64) {
        let out = tmp.path().join(format!("clumps_{action}_{smoothing}"));
        let act = format!("jeans.action=\"{action}\"");
        let smooth = format!("hydro.smoothing=\"{smoothing}\"");
        // ASPH shapes blended 3% of the way to the ideal shape per update (the disk
        // galaxy's setting in the README): the collapse it tests is the same, and the
        // unfloored run takes 106 s instead of 160 s on one core
        let ideal = if smoothing == "asph" { "hydro.asph_ideal_weight=0.03" } else { "hydro.asph_ideal_weight=0" };
        let sets = [
            "time.t_end=0.05",
            "output.times=[0.0, 0.05]",
            &act,
            &smooth,
            ideal,
            "hydro.neighbours=48",
            "cooling.model=\"primordial-cie\"",
        ];
        run_with("configs/disk_equilibrium.toml", &ics, &out, &sets);
        let (snap0, snap1) = (out.join("snapshot_0000.hdf5"), out.join("snapshot_0001.hdf5"));
        let rho_cut = 10.0 * read(&snap0, "Density").into_iter().fold(0.0, f64::max);
        let (rho, h, m) = (read(&snap1, "Density"), read(&snap1, "SmoothingLength"), read(&snap1, "Masses"));
        let x = read(&snap1, "Coordinates");
        let dense: Vec<usize> = (0..rho.len()).filter(|&i| rho[i] > rho_cut).collect();
        let rho_max = rho.iter().copied().fold(0.0, f64::max) / (rho_cut / 10.0);
        if dense.len() < CLUMP_MIN_MEMBERS {
            return (vec![], rho_max);
        }
        let mut hd: Vec<f64> = dense.iter().map(|&i| h[i]).collect();
        hd.sort_by(f64::total_cmp);
        let pos: Vec<Vec3> = dense.iter().map(|&i| Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2])).collect();
        let labels = friends_of_friends(&pos, 0.5 * hd[hd.len() / 2]);
        let mut groups = std::collections::HashMap::<usize, (usize, f64)>::new();
        for (k, &l) in labels.iter().enumerate() {
            let g = groups.entry(l).or_default();
            g.0 += 1;
            g.1 += m[dense[k]];
        }
        let mut masses: Vec<f64> = groups.values().filter(|g| g.0 >= CLUMP_MIN_MEMBERS).map(|g| g.1).collect();
        masses.sort_by(|a, b| b.total_cmp(a));
        (masses, rho_max)
    };
    let (off, rho_off) = clumps("off", "isotropic");
    let (floor, rho_floor) = clumps("floor", "isotropic");
    let (asph_off, rho_asph_off) = clumps("off", "asph");
    let (asph_floor, rho_asph_floor) = clumps("floor", "asph");
    println!(
        "resolution mass {m_res:.4e}; densest gas over the initial densest: off {rho_off:.1}, floor {rho_floor:.2}, ASPH off {rho_asph_off:.1}, ASPH floor {rho_asph_floor:.2}; clumps off {off:?}, floor {floor:?}, ASPH off {asph_off:?}, ASPH floor {asph_floor:?}"
    );
    let below = |c: &[f64]| c.iter().filter(|&&m| m < m_res).count();
    assert!(off.len() >= 3 && below(&off) >= 1, "without the floor the gas fragments below the resolution mass");
    assert_eq!(below(&floor), 0, "with the floor no clump is below the resolution mass");
    // ASPH (issue 16): the floor's kernel length is the thinnest principal length
    assert!(below(&asph_off) >= 1, "ASPH without the floor fragments below the resolution mass");
    assert_eq!(below(&asph_floor), 0, "ASPH with the floor: no clump below the resolution mass");
}

/// The self-gravitating isothermal sphere of `isothermal_sphere_ics`: sound speed, circular
/// velocity and core radius of the external cored isothermal potential
/// Phi = v_c^2 / 2 ln(r^2 + r_c^2), central density; G = 1.
const SPHERE_C: f64 = 1.0;
const SPHERE_VC2: f64 = 6.0;
const SPHERE_RC: f64 = 1.0;
const SPHERE_RHO_C: f64 = 1.0;
/// rho / rho_c where the sphere is cut: a cut sphere lacks the pressure rho_t c^2 of the gas
/// outside, and settles into the uncut profile of its mass; at 1e-6 that moves its 10-90%
/// Lagrangian radii by 0.12-0.58% (at 1e-4, the cut of earlier versions of this test, by
/// 1.2-5.9%, which was most of their drift).
const SPHERE_CUT: f64 = 1e-6;
/// The sphere's radius for its sound crossings: where rho / rho_c = 1e-4 (98.4% of the mass
/// lies inside).
const SPHERE_RADIUS_DENSITY: f64 = 1e-4;

/// Hydrostatic equilibrium of isothermal gas in its own gravity and the external potential:
/// d ln rho / dr = -[v_c^2 r / (r^2 + r_c^2) + M(r) / r^2] / c^2, dM/dr = 4 pi r^2 rho,
/// integrated by RK4 on a fine grid out to where rho / rho_c = `SPHERE_CUT`. Returns
/// (r, rho / rho_c, M(r)).
fn isothermal_sphere_profile() -> Vec<(f64, f64, f64)> {
    let rhs = |r: f64, y: [f64; 2]| {
        let g = SPHERE_VC2 * r / (r * r + SPHERE_RC * SPHERE_RC) + if r > 0.0 { y[1] / (r * r) } else { 0.0 };
        [-g / (SPHERE_C * SPHERE_C), 4.0 * std::f64::consts::PI * r * r * SPHERE_RHO_C * y[0].exp()]
    };
    let (dr, mut r, mut y) = (1e-4, 0.0, [0.0f64, 0.0f64]);
    let mut out = vec![(0.0, 1.0, 0.0)];
    while y[0] > SPHERE_CUT.ln() {
        let add = |y: [f64; 2], k: [f64; 2], s: f64| [y[0] + s * k[0], y[1] + s * k[1]];
        let k1 = rhs(r, y);
        let k2 = rhs(r + 0.5 * dr, add(y, k1, 0.5 * dr));
        let k3 = rhs(r + 0.5 * dr, add(y, k2, 0.5 * dr));
        let k4 = rhs(r + dr, add(y, k3, dr));
        y = [0, 1].map(|k| y[k] + dr / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]));
        r += dr;
        out.push((r, y[0].exp(), y[1]));
    }
    out
}

/// Linear interpolation of column `to` at value `x` of the increasing column `from`.
fn profile_at(
    p: &[(f64, f64, f64)],
    from: fn(&(f64, f64, f64)) -> f64,
    to: fn(&(f64, f64, f64)) -> f64,
    x: f64,
) -> f64 {
    let j = p.partition_point(|q| from(q) < x).clamp(1, p.len() - 1);
    let (a, b) = (&p[j - 1], &p[j]);
    let w = ((x - from(a)) / (from(b) - from(a))).clamp(0.0, 1.0);
    to(a) + w * (to(b) - to(a))
}

/// A uniformly random rotation (Shoemake's unit quaternion from three uniforms of `rng`).
fn random_rotation(rng: &mut rgsl::Rng) -> nalgebra::Rotation3<f64> {
    let (u1, u2, u3) = (rng.uniform(), rng.uniform(), rng.uniform());
    let tau = 2.0 * std::f64::consts::PI;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    );
    nalgebra::UnitQuaternion::from_quaternion(q).to_rotation_matrix()
}

/// `n` equal-mass particles of the isothermal sphere on concentric shells, each one local
/// particle spacing (m / rho)^(1/3) thick, its share of the mass at its mass-median radius as a
/// Fibonacci sphere of points turned by a random rotation: a locally isotropic arrangement (a
/// radially stretched lattice is not: its radial spacing exceeds the tangential one by
/// rho_mean(< r) / rho(r), 2.3 at the half-mass radius, an error of 1-4% of gravity that more
/// particles do not remove). At rest, u = c^2 / (gamma - 1) for gamma = 5/3.
fn isothermal_sphere_shells(n: usize) -> Vec<galforge::math::Vec3> {
    use galforge::math::Vec3;
    let p = isothermal_sphere_profile();
    let m = p[p.len() - 1].2 / n as f64;
    let (r_of_m, m_of_r, rho_of_r) = (
        |x| profile_at(&p, |q| q.2, |q| q.0, x),
        |x| profile_at(&p, |q| q.0, |q| q.2, x),
        |x| profile_at(&p, |q| q.0, |q| q.1, x),
    );
    let mut rng = galforge::ic::rng(7).unwrap();
    let (mut pos, mut inside) = (vec![Vec3::zeros()], m); // one particle at the centre
    while pos.len() < n {
        let left = n - pos.len();
        let r_a = r_of_m(inside);
        let d = (m / (SPHERE_RHO_C * rho_of_r(r_a))).cbrt();
        let mut k = (((m_of_r(r_a + d) - inside) / m).round() as usize).clamp(1, left);
        if ((left - k) as f64) < 0.3 * k as f64 {
            k = left; // a thin last shell joins this one
        }
        let radius = r_of_m(inside + 0.5 * k as f64 * m);
        let turn = random_rotation(&mut rng);
        for i in 0..k {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / k as f64;
            let phi = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * (i as f64 + 0.5);
            let s = (1.0 - z * z).sqrt();
            pos.push(turn * Vec3::new(s * phi.cos(), s * phi.sin(), z) * radius);
        }
        inside += k as f64 * m;
    }
    pos
}

/// Write the gas at `pos` (equal masses summing to the sphere's) at rest with u = 1.5 c^2.
fn write_sphere(path: &std::path::Path, pos: Vec<galforge::math::Vec3>) {
    use galforge::math::Vec3;
    let m_t = isothermal_sphere_profile().last().unwrap().2;
    let n = pos.len();
    let p = galforge::ic::hydro::gas_particles(
        pos,
        vec![Vec3::zeros(); n],
        vec![m_t / n as f64; n],
        vec![1.5 * SPHERE_C * SPHERE_C; n],
    );
    galforge::ic::write_ics(path, &p, galforge::units::Units::dimensionless(), Vec3::zeros(), false).unwrap();
}

/// The gas positions of a snapshot in the run's own frame (the output shift removed), in ID
/// order, and their SPH densities.
fn sphere_snapshot(snapshot: &std::path::Path) -> (Vec<galforge::math::Vec3>, Vec<f64>) {
    let f = hdf5::File::open(snapshot).unwrap();
    let shift: Vec<f64> = f.group("Header").unwrap().attr("Shift").unwrap().read_raw().unwrap();
    let g = f.group("PartType0").unwrap();
    let read = |name: &str| -> Vec<f64> { g.dataset(name).unwrap().read_raw().unwrap() };
    let ids: Vec<u64> = g.dataset("ParticleIDs").unwrap().read_raw().unwrap();
    let (x, rho) = (read("Coordinates"), read("Density"));
    let mut order: Vec<usize> = (0..ids.len()).collect();
    order.sort_by_key(|&i| ids[i]);
    let pos = order
        .iter()
        .map(|&i| galforge::math::Vec3::new(x[3 * i] - shift[0], x[3 * i + 1] - shift[1], x[3 * i + 2] - shift[2]))
        .collect();
    (pos, order.iter().map(|&i| rho[i]).collect())
}

/// Radii about the centre of mass enclosing the mass fractions `FRACTIONS` of the
/// (equal-mass) gas, each particle's mass spread evenly over its spacing d = (m / rho)^(1/3) in
/// radius so that the radii move smoothly as particles cross each other.
fn lagrangian_radii(pos: &[galforge::math::Vec3], rho: &[f64], m: f64) -> Vec<f64> {
    let n = pos.len() as f64;
    let c = pos.iter().sum::<galforge::math::Vec3>() / n;
    let spans: Vec<(f64, f64)> = pos
        .iter()
        .zip(rho)
        .map(|(x, &r)| {
            let (s, d) = ((x - c).norm(), (m / r).cbrt());
            ((s - 0.5 * d).max(0.0), s + 0.5 * d)
        })
        .collect();
    let enclosed = |r: f64| spans.iter().map(|&(lo, hi)| ((r - lo) / (hi - lo)).clamp(0.0, 1.0)).sum::<f64>() / n;
    let outer = spans.iter().map(|s| s.1).fold(0.0, f64::max);
    FRACTIONS
        .iter()
        .map(|&f| galforge::math::bisect_increasing(enclosed, f, 0.0, outer).expect("all the mass lies inside"))
        .collect()
}

const FRACTIONS: [f64; 5] = [0.1, 0.25, 0.5, 0.75, 0.9];

/// Issue 15, point 4: a Jeans-stable isothermal sphere (self-gravitating, held also by a fixed
/// cored isothermal potential; its hydrostatic profile integrated independently here, cut at
/// rho / rho_c = 1e-6) run for five sound crossings of its radius (where rho / rho_c = 1e-4)
/// with the pressure floor on is not changed by it: no particle is ever floored and the run is
/// bit-identical to one without the floor. Its mass profile holds: 6,000 particles on
/// isotropic shells, relaxed by ten runs of 0.5 time units each restarted at rest, keep their
/// Lagrangian radii at 10, 25, 50 and 75% of the mass within 1% of t = 0 at every crossing
/// (measured 0.46, 0.48, 0.61 and 0.84%); the 90% radius, in the outskirts where the kernel is
/// wider than the density's scale length, moves by 2.13% (held to 4%). The relaxed radii lie
/// 0.5-0.9% (90%: 1.9%) outside the analytic ones (held to 3%).
#[test]
fn a_jeans_stable_isothermal_sphere_is_unchanged_by_the_floor() {
    let tmp = scratch();
    let n = 6000;
    let p = isothermal_sphere_profile();
    let r_sphere = profile_at(&p, |q| -q.1, |q| q.0, -SPHERE_RADIUS_DENSITY);
    let m = p[p.len() - 1].2 / n as f64;
    let (vc, rc) = (format!("external.v_circ={}", SPHERE_VC2.sqrt()), format!("external.core_radius={SPHERE_RC}"));
    let common = [
        "time.dt_max=0.05",
        "timestep.eta_external=0.05",
        "external.kind=\"isothermal\"",
        vc.as_str(),
        rc.as_str(),
        "hydro.eos=\"isothermal\"",
        "gravity.softening_gas=0.05",
    ];
    let run = |ics: &std::path::Path, out: &std::path::Path, extra: &[&str]| {
        let sets: Vec<&str> = common.iter().chain(extra).copied().collect();
        run_with("configs/evrard.toml", ics, out, &sets);
    };
    // relaxation: the shells' small departures from equilibrium damped by restarts at rest
    let mut ics = tmp.path().join("relax_0.hdf5");
    write_sphere(&ics, isothermal_sphere_shells(n));
    for k in 1..=10 {
        let out = tmp.path().join(format!("relax_run_{k}"));
        run(&ics, &out, &["time.t_end=0.5", "output.times=[0.5]", "jeans.action=\"off\""]);
        ics = tmp.path().join(format!("relax_{k}.hdf5"));
        write_sphere(&ics, sphere_snapshot(&out.join("snapshot_0000.hdf5")).0);
    }
    let t_end = 5.0 * r_sphere / SPHERE_C;
    let crossings: Vec<String> = (0..=5).map(|k| format!("{}", k as f64 * r_sphere / SPHERE_C)).collect();
    let (end, times) = (format!("time.t_end={t_end}"), format!("output.times=[{}]", crossings.join(", ")));
    let run_action = |action: &str| {
        let out = tmp.path().join(action);
        run(&ics, &out, &[end.as_str(), times.as_str(), &format!("jeans.action=\"{action}\"")]);
        out
    };
    let (floor, off) = (run_action("floor"), run_action("off"));
    let radii = |k: usize| {
        let (pos, rho) = sphere_snapshot(&floor.join(format!("snapshot_{k:04}.hdf5")));
        lagrangian_radii(&pos, &rho, m)
    };
    let start = radii(0);
    let analytic: Vec<f64> =
        FRACTIONS.iter().map(|&f| profile_at(&p, |q| q.2, |q| q.0, f * p[p.len() - 1].2)).collect();
    let mut worst = [0.0f64; 5];
    for k in 1..=5 {
        let now = radii(k);
        for (w, (a, b)) in worst.iter_mut().zip(start.iter().zip(&now)) {
            *w = w.max((b / a - 1.0).abs());
        }
    }
    println!(
        "{n} particles, radius {r_sphere:.4}, to t = {t_end:.3}: Lagrangian radii {start:.4?} at t = 0 (analytic {analytic:.4?}); largest change over five crossings {:.4?}",
        worst
    );
    let (h, rows) = read_diagnostics(&floor.join("diagnostics.csv"));
    let floored = column(&h, &rows, "jeans_floored");
    assert!(floored.iter().all(|&k| k == 0.0), "the floor acted on a Jeans-resolved sphere: {floored:?}");
    let last = format!("snapshot_{:04}.hdf5", 5);
    let coords = |d: &std::path::Path| sphere_snapshot(&d.join(&last)).0;
    assert_eq!(coords(&floor), coords(&off), "the floor must change nothing here");
    for (k, a) in analytic.iter().enumerate() {
        assert!(
            (start[k] / a - 1.0).abs() < 0.03,
            "the relaxed sphere's radius at {} of the mass: {} against {a}",
            FRACTIONS[k],
            start[k]
        );
    }
    assert!(worst[..4].iter().all(|&w| w < 0.01), "the 10-75% Lagrangian radii moved by {worst:?}");
    assert!(worst[4] < 0.04, "the 90% radius moved by {}", worst[4]);
}

/// Boss & Bodenheimer's isothermal collapse (`ic boss-bodenheimer`, the shipped config with
/// the Jeans floor) at 2e4 particles against the published collapse: Bate & Burkert's (1997)
/// 8e4-particle SPH run, as plotted by Springel (2005, MNRAS 364, 1105, fig. 12), has a peak
/// density of 6-7e-17 g/cm^3 at t_ff and passes 1e-15 at 1.120 and 1e-14 at 1.240 t_ff;
/// GADGET-2's converging sequence passes them 0.02-0.03 t_ff earlier, its 3.4e4 run 0.01 later.
/// The bounds allow this resolution's lag (up to 0.05 t_ff at 1e-14; measured: 1.151 and 1.273).
#[test]
fn boss_bodenheimer_collapses_on_the_published_schedule() {
    let tmp = scratch();
    let ics = tmp.path().join("ic.hdf5");
    galforge_ok(&["ic", "boss-bodenheimer", "--n", "20000", "--out", s(&ics)]);
    let out = tmp.path().join("out");
    // 1.39 time units of 1e12 s = 1.29 t_ff
    run_with(
        "configs/boss_bodenheimer.toml",
        &ics,
        &out,
        &["time.t_end=1.39", "output.times=[1.39]", "output.diagnostics_every=5"],
    );
    let (h, rows) = read_diagnostics(&out.join("diagnostics.csv"));
    let (t, rho) = (column(&h, &rows, "time"), column(&h, &rows, "jeans_max_density"));
    // internal density unit M_sun / (1e16 cm)^3; t_ff = (3 pi / (32 G rho_0))^(1/2) = 1.0774e12 s
    let rho_cgs: Vec<f64> = rho.iter().map(|r| r * 1.988409870698051e33 / 1e48).collect();
    let t_ff: Vec<f64> = t.iter().map(|x| x / 1.0774).collect();
    let crossing = |target: f64| -> f64 {
        let k = rho_cgs.iter().position(|&r| r >= target).unwrap_or_else(|| panic!("peak never reaches {target:e}"));
        assert!(k > 0);
        let (a, b) = (rho_cgs[k - 1].log10(), rho_cgs[k].log10());
        t_ff[k - 1] + (t_ff[k] - t_ff[k - 1]) * (target.log10() - a) / (b - a)
    };
    let at_tff = t_ff.iter().position(|&x| x >= 1.0).unwrap();
    let (c15, c14) = (crossing(1e-15), crossing(1e-14));
    println!(
        "peak {:.3e} g/cm^3 at {:.3} t_ff; 1e-15 at {c15:.4}, 1e-14 at {c14:.4} t_ff",
        rho_cgs[at_tff], t_ff[at_tff]
    );
    assert!((4e-17..9e-17).contains(&rho_cgs[at_tff]), "peak {:.3e} at t_ff", rho_cgs[at_tff]);
    assert!((1.09..1.17).contains(&c15), "1e-15 at {c15} t_ff (Bate & Burkert 1.120)");
    assert!((1.21..1.29).contains(&c14), "1e-14 at {c14} t_ff (Bate & Burkert 1.240)");
}
