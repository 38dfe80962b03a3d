//! GADGET particle types 2 to 5 (disk stars, bulge stars, stars, boundary / black holes) in
//! HDF5 initial conditions written independently with h5py: galforge runs them as
//! collisionless particles under gravity, each type with its own softening, and writes them
//! back under their own PartTypeN with their IDs and masses.

mod common;
use common::*;
use galforge::io::ics::read_particles;
use std::process::Command;

/// An isolated mix of every type, in galactic-like dimensionless units: 64 gas, 200 dark
/// matter, 120 disk, 40 bulge, 10 star particles and one black hole of mass 5 (type 5 from
/// Header/MassTable, without a Masses dataset). IDs are unique and numbered by type.
const WRITE_ICS: &str = r#"
import sys, numpy as np, h5py
rng = np.random.default_rng(7)
counts = [64, 200, 120, 40, 10, 1]
masses = [0.01, 0.02, 0.005, 0.01, 0.003, 5.0]
with h5py.File(sys.argv[1], "w") as f:
    h = f.create_group("Header")
    h.attrs["NumPart_ThisFile"] = np.array(counts, dtype=np.uint32)
    h.attrs["NumPart_Total"] = np.array(counts, dtype=np.uint32)
    h.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint32)
    h.attrs["MassTable"] = np.array([0, 0, 0, 0, 0, 5.0])
    h.attrs["Time"] = 0.0
    h.attrs["BoxSize"] = 0.0
    h.attrs["NumFilesPerSnapshot"] = 1
    next_id = 1
    for t, n in enumerate(counts):
        g = f.create_group("PartType%d" % t)
        r = rng.normal(size=(n, 3)) * (1.0 if t != 2 else np.array([1.0, 1.0, 0.1]))
        if t == 5:
            r[:] = 0.0
        g["Coordinates"] = r
        g["Velocities"] = rng.normal(size=(n, 3)) * 0.1
        g["ParticleIDs"] = np.arange(next_id, next_id + n, dtype=np.uint64)
        next_id += n
        if t != 5:
            g["Masses"] = np.full(n, masses[t])
        if t == 0:
            g["InternalEnergy"] = np.full(n, 0.05)
"#;

#[test]
fn types_2_to_5_run_as_collisionless_particles_and_keep_their_type() {
    let tmp = scratch();
    let ics = tmp.path().join("mixed.hdf5");
    let o = Command::new(python()).args(["-c", WRITE_ICS, ics.to_str().unwrap()]).output().expect("python");
    assert!(o.status.success(), "h5py writer failed: {}", String::from_utf8_lossy(&o.stderr));
    let out = tmp.path().join("out");
    let o = run_with(
        "configs/evrard.toml",
        &ics,
        &out,
        &[
            "time.t_end=0.05",
            "time.dt_max=0.01",
            "output.times=[0.0,0.05]",
            "gravity.softening_dm=0.05",
            "gravity.softening_disk=0.02",
            "gravity.softening_bulge=0.03",
            "gravity.softening_bndry=0.1",
            "hydro.neighbours=32",
        ],
    );
    assert!(o.status.success(), "run failed: {}", String::from_utf8_lossy(&o.stderr));
    let log = std::fs::read_to_string(out.join("galforge.log")).unwrap();
    assert!(
        log.contains(
            "64 gas + 200 dark matter + 120 disk star + 40 bulge star + 10 star + 1 boundary / black hole particles"
        ),
        "{}",
        log.lines().next().unwrap_or("")
    );
    let first = read_particles(&ics).unwrap().particles;
    let last = read_particles(&out.join("snapshot_0001.hdf5")).unwrap().particles;
    assert_eq!(last.n_per_type(), [64, 200, 120, 40, 10, 1]);
    for (t, (a, b)) in first.type_ranges().into_iter().zip(last.type_ranges()).enumerate() {
        let mut ids_a = first.all.id[a.clone()].to_vec();
        let mut ids_b = last.all.id[b.clone()].to_vec();
        ids_a.sort_unstable();
        ids_b.sort_unstable();
        assert_eq!(ids_a, ids_b, "PartType{t} IDs");
        let m: f64 = last.all.mass[b.clone()].iter().sum();
        let m0: f64 = first.all.mass[a].iter().sum();
        assert!((m - m0).abs() < 1e-12 * m0, "PartType{t} mass {m} vs {m0}");
        // every particle was accelerated by gravity (none frozen): match by ID
        let v0: std::collections::HashMap<u64, galforge::math::Vec3> =
            first.type_range(t).map(|i| (first.all.id[i], first.all.vel[i])).collect();
        let frozen = b.filter(|&i| v0[&last.all.id[i]] == last.all.vel[i]).count();
        assert_eq!(frozen, 0, "PartType{t}: {frozen} particles kept their initial velocity");
    }
    // the black hole's Masses came from MassTable and are written per particle
    let bh = last.type_range(5).start;
    assert_eq!(last.all.mass[bh], 5.0);
    // total momentum of the isolated system is kept by the tree forces
    let p = |q: &galforge::particles::Particles| {
        (0..q.len()).fold(galforge::math::Vec3::zeros(), |s, i| s + q.all.vel[i] * q.all.mass[i])
    };
    let m_tot: f64 = first.all.mass.iter().sum();
    let dp = (p(&last) - p(&first)).norm() / m_tot;
    assert!(dp < 1e-3, "momentum change per unit mass {dp}");
}
