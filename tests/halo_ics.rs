//! Equilibrium halo initial conditions (`galforge ic plummer|hernquist|nfw`), checked against
//! analytic answers at N = 1e5: the half-mass radius within 1% of the analytic one, the virial
//! ratio 2T/|W| within 2% of 1 (W from the tree at tight accuracy), and the radial velocity
//! dispersion in radial shells against the isotropic Jeans-equation solution.

mod common;
use common::*;
use galforge::ic::spherical::{Halo, Profile};
use galforge::io::ics::read_particles;
use galforge::math::Vec3;
use galforge::tree::walk::Opening;
use galforge::tree::Tree;
use rayon::prelude::*;

struct Sample {
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    mass: Vec<f64>,
}

fn make(kind: &str, extra: &[&str]) -> (Sample, tempfile::TempDir) {
    let tmp = scratch();
    let out = tmp.path().join(format!("{kind}.hdf5"));
    let mut args = vec!["ic", kind, "--n", "100000", "--seed", "7", "--out", s(&out)];
    args.extend_from_slice(extra);
    galforge_ok(&args);
    let p = read_particles(&out).unwrap().particles;
    assert_eq!(p.len(), 100_000);
    assert_eq!(p.n_gas, 0);
    (Sample { pos: p.all.pos.clone(), vel: p.all.vel.clone(), mass: p.all.mass.clone() }, tmp)
}

/// Radius enclosing mass `m_half` (particles sorted by radius).
fn radius_enclosing(s: &Sample, m_target: f64) -> f64 {
    let mut rm: Vec<(f64, f64)> = s.pos.iter().zip(&s.mass).map(|(x, &m)| (x.norm(), m)).collect();
    rm.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut acc = 0.0;
    for (r, m) in rm {
        acc += m;
        if acc >= m_target {
            return r;
        }
    }
    f64::NAN
}

/// 2T / |W| with W = 1/2 sum m Phi from the tree (alpha = 1e-4 after a geometric first pass).
fn virial_ratio(s: &Sample, eps: f64) -> f64 {
    let n = s.pos.len();
    let h = vec![2.8 * eps; n];
    let tree = Tree::build(&s.pos, &s.mass, &h, &[], 8);
    let first: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| tree.gravity_at(s.pos[i], i as u32, h[i], 0.0, Opening::Geometric { theta: 0.5 }, 1.0).acc.norm())
        .collect();
    let pot: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            tree.gravity_at(s.pos[i], i as u32, h[i], first[i], Opening::Relative { alpha: 1e-4, theta_max: 10.0 }, 1.0)
                .pot
        })
        .collect();
    let w: f64 = 0.5 * (0..n).map(|i| s.mass[i] * pot[i]).sum::<f64>();
    let t: f64 = 0.5 * (0..n).map(|i| s.mass[i] * s.vel[i].norm_squared()).sum::<f64>();
    2.0 * t / w.abs()
}

/// Largest relative difference, over shells of 10000 particles inside r_cut, between the
/// shell's <v_r^2> and the mean of the isotropic Jeans-equation sigma_r^2 at its particles'
/// radii (averaging the solution over the same particles removes the binning bias where
/// sigma_r changes quickly, as at the centre of an NFW cusp).
fn jeans_deviation(s: &Sample, halo: &Halo, r_cut: f64) -> f64 {
    // sigma_r^2 on a log grid, interpolated linearly in log r
    let (lo, hi, k) = (1e-3f64.ln(), r_cut.ln(), 400);
    let grid: Vec<f64> = (0..=k)
        .map(|j| {
            let r = (lo + (hi - lo) * j as f64 / k as f64).exp();
            halo.sigma_r_jeans(r).unwrap().powi(2)
        })
        .collect();
    let sigma2 = |r: f64| {
        let x = ((r.max(1e-3).ln() - lo) / (hi - lo) * k as f64).clamp(0.0, k as f64 - 1e-9);
        let j = x.floor() as usize;
        grid[j] + (grid[(j + 1).min(k)] - grid[j]) * (x - j as f64)
    };
    let mut rv: Vec<(f64, f64)> = s
        .pos
        .iter()
        .zip(&s.vel)
        .map(|(x, v)| (x.norm(), (v.dot(x) / x.norm()).powi(2)))
        .filter(|p| p.0 < r_cut)
        .collect();
    rv.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut worst: f64 = 0.0;
    for shell in rv.chunks_exact(10_000) {
        let len = shell.len() as f64;
        let r_mean = shell.iter().map(|p| p.0).sum::<f64>() / len;
        let vr2 = shell.iter().map(|p| p.1).sum::<f64>() / len;
        let jeans = shell.iter().map(|p| sigma2(p.0)).sum::<f64>() / len;
        let dev = (vr2 / jeans - 1.0).abs();
        println!("  r = {r_mean:8.4}: <v_r^2> = {vr2:.5e}, Jeans sigma_r^2 = {jeans:.5e} ({dev:.3})");
        worst = worst.max(dev);
    }
    worst
}

fn check(kind: &str, profile: Profile, extra: &[&str], eps: f64) {
    let (sample, _tmp) = make(kind, extra);
    let halo = Halo::new(profile, 1.0, 1.0, 1.0).unwrap();
    let r_half = radius_enclosing(&sample, 0.5 * halo.total_mass());
    let exact = halo.half_mass_radius();
    let err = (r_half / exact - 1.0).abs();
    println!("{kind}: half-mass radius {r_half:.4} vs {exact:.4} ({err:.2e})");
    assert!(err < 0.01, "{kind}: half-mass radius off by {err:.3}");
    let q = virial_ratio(&sample, eps);
    println!("{kind}: 2T/|W| = {q:.4}");
    assert!((q - 1.0).abs() < 0.02, "{kind}: virial ratio {q}");
    let dev = jeans_deviation(&sample, &halo, 30.0);
    println!("{kind}: worst shell deviation from the Jeans sigma_r^2: {dev:.3}");
    assert!(dev < 0.05, "{kind}: sigma_r^2 off the Jeans solution by {dev:.3}");
}

#[test]
fn hernquist_sphere_matches_analytic_answers() {
    check("hernquist", Profile::Hernquist, &[], 0.002);
}

#[test]
fn plummer_sphere_matches_analytic_answers() {
    check("plummer", Profile::Plummer, &[], 0.002);
}

#[test]
fn nfw_halo_matches_analytic_answers() {
    check("nfw", Profile::nfw(10.0), &["--concentration", "10"], 0.002);
}

/// `galforge ic cooling-halo` writes the gas halo in galactic units, centred on the origin.
#[test]
fn cooling_halo_ic_writes_the_gas_halo() {
    let tmp = scratch();
    let out = tmp.path().join("cooling_halo.hdf5");
    let o = galforge_ok(&["ic", "cooling-halo", "--n", "2000", "--seed", "5", "--out", s(&out)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("r_vir = 285.7143 kpc"), "{text}");
    let p = read_particles(&out).unwrap().particles;
    assert_eq!((p.len(), p.n_gas), (2000, 2000));
    let g = galforge::units::Units::galactic().g_internal;
    let m_gas = 0.2 * 200.0 * 200.0 * (2000.0 / 7.0) / g;
    assert!((p.all.mass.iter().sum::<f64>() / m_gas - 1.0).abs() < 1e-12);
    assert!(p.gas.u.iter().all(|&u| (u / 30_000.0 - 1.0).abs() < 1e-14));
    assert!(p.all.pos.iter().all(|x| x.norm() < 2000.0 / 7.0 + 1e-9));
}
