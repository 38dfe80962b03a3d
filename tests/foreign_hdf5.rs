//! HDF5 files other tools write, made here independently with h5py: SWIFT's plural field names
//! and its `/Units` group (as swiftsimio reads it) with the conversion into the run's units,
//! GADGET multi-file sets (`NAME.K.hdf5`, NumFilesPerSnapshot), and `galforge ic convert`.

mod common;
use common::*;
use galforge::io::ics::read_particles;
use galforge::units::Units;
use std::path::Path;
use std::process::Command;

fn py(script: &str, args: &[&Path]) {
    let mut c = Command::new(python());
    c.args(["-c", script]);
    c.args(args.iter().map(|p| p.to_str().unwrap()));
    let o = c.output().expect("python");
    assert!(o.status.success(), "h5py writer failed: {}", String::from_utf8_lossy(&o.stderr));
}

/// SWIFT's default internal units: Mpc, 1e10 Msun, km/s (U_t = Mpc / (km/s)).
const SWIFT_ICS: &str = r#"
import sys, numpy as np, h5py
rng = np.random.default_rng(11)
n = 300
with h5py.File(sys.argv[1], "w") as f:
    h = f.create_group("Header")
    h.attrs["NumPart_ThisFile"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
    h.attrs["NumPart_Total"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
    h.attrs["MassTable"] = np.zeros(6)
    h.attrs["Time"] = 0.0
    h.attrs["BoxSize"] = np.array([0.1, 0.1, 0.1])
    h.attrs["NumFilesPerSnapshot"] = 1
    u = f.create_group("Units")
    u.attrs["Unit length in cgs (U_L)"] = np.array([3.08567758149e24])
    u.attrs["Unit mass in cgs (U_M)"] = np.array([1.98841e43])
    u.attrs["Unit time in cgs (U_t)"] = np.array([3.08567758149e19])
    u.attrs["Unit current in cgs (U_I)"] = np.array([1.0])
    u.attrs["Unit temperature in cgs (U_T)"] = np.array([1.0])
    g = f.create_group("PartType0")
    g["Coordinates"] = 0.05 + 0.01 * rng.normal(size=(n, 3))
    g["Velocities"] = 10.0 * rng.normal(size=(n, 3))
    g["Masses"] = np.full(n, 1e-4)
    g["ParticleIDs"] = np.arange(1, n + 1, dtype=np.uint64)
    g["InternalEnergies"] = np.full(n, 250.0)
    g["SmoothingLengths"] = np.full(n, 0.004)
    g["Densities"] = np.full(n, 2.0)
"#;

#[test]
fn swift_names_and_units_are_read_and_converted() {
    let tmp = scratch();
    let ics = tmp.path().join("swift_ics.hdf5");
    py(SWIFT_ICS, &[&ics]);
    let mut l = read_particles(&ics).unwrap();
    let f = l.header.units.expect("units from /Units");
    assert!((f.length_cm / 3.08567758149e24 - 1.0).abs() < 1e-12 && (f.velocity_cm_s / 1e5 - 1.0).abs() < 1e-12);
    let p0 = l.particles.clone();
    assert_eq!((p0.gas.u[0], p0.gas.h[0], p0.gas.density[0]), (250.0, 0.004, 2.0), "plural names read");
    let note = l.convert_units(&Units::galactic()).expect("a conversion");
    assert!(note.contains("converted"), "{note}");
    let p = &l.particles;
    // Mpc -> kpc: 1000 (to the ratio of the cgs values given); velocities and u unchanged
    let k = 3.08567758149e24 / Units::galactic().length_cm;
    assert!((k / 1000.0 - 1.0).abs() < 1e-9);
    for i in [0, 7, 299] {
        assert!((p.all.pos[i] - p0.all.pos[i] * k).norm() < 1e-9 * p.all.pos[i].norm());
        assert!((p.all.vel[i] - p0.all.vel[i]).norm() < 1e-12 * p0.all.vel[i].norm(), "km/s both");
    }
    assert!((p.gas.h[0] / 4.0 - 1.0).abs() < 1e-9 && (p.gas.density[0] / 2e-9 - 1.0).abs() < 1e-6);
    assert!((p.all.mass[0] / p0.all.mass[0] - 1.98841e43 / Units::galactic().mass_g).abs() < 1e-12);
    assert!((l.header.box_size.x / 100.0 - 1.0).abs() < 1e-9);
    // a run in galactic units logs the conversion and starts from kpc positions
    let out = tmp.path().join("out");
    run_with(
        "configs/evrard.toml",
        &ics,
        &out,
        &["units.system=galactic", "time.t_end=1e-6", "output.times=[0.0]", "gravity.softening_gas=0.5"],
    );
    let log = std::fs::read_to_string(out.join("galforge.log")).unwrap();
    assert!(log.contains("converted from the file's units"), "{log}");
    let s = read_particles(&out.join("snapshot_0000.hdf5")).unwrap().particles;
    let mean = |q: &galforge::particles::Particles| q.all.pos.iter().map(|x| x.x).sum::<f64>() / q.len() as f64;
    assert!((mean(&s) / (mean(&p0) * k) - 1.0).abs() < 1e-6, "{} vs {}", mean(&s), mean(&p0) * k);
}

/// One set of 40 gas, 60 dark-matter and 25 disk particles, written as one file and as three
/// files (the middle one without gas) in GADGET-4's layout.
const MULTI_FILE: &str = r#"
import sys, numpy as np, h5py
rng = np.random.default_rng(5)
counts = [40, 60, 25, 0, 0, 0]
pos = [rng.normal(size=(n, 3)) for n in counts]
ids = []; nxt = 1
for n in counts:
    ids.append(np.arange(nxt, nxt + n, dtype=np.uint64)); nxt += n
splits = [[15, 0, 25], [20, 30, 10], [5, 0, 10]]   # per type: how many go to files 0, 1, 2
def write(path, per_type, nfiles):
    with h5py.File(path, "w") as f:
        h = f.create_group("Header")
        this = [len(x[0]) for x in per_type] + [0, 0, 0]
        h.attrs["NumPart_ThisFile"] = np.array(this, dtype=np.uint32)
        h.attrs["NumPart_Total"] = np.array(counts, dtype=np.uint32)
        h.attrs["MassTable"] = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
        h.attrs["Time"] = 0.0
        h.attrs["BoxSize"] = 0.0
        h.attrs["NumFilesPerSnapshot"] = nfiles
        for t, (x, i) in enumerate(per_type):
            if len(x) == 0:
                continue
            g = f.create_group("PartType%d" % t)
            g["Coordinates"] = x; g["Velocities"] = 0.1 * x; g["ParticleIDs"] = i
            if t != 2:
                g["Masses"] = np.full(len(x), 0.1 + t)
            if t == 0:
                g["InternalEnergy"] = np.full(len(x), 1.0)
write(sys.argv[1], [(pos[t], ids[t]) for t in range(3)], 1)
base = sys.argv[2]
for k in range(3):
    part = []
    for t in range(3):
        a = [0, splits[0][t], splits[0][t] + splits[1][t], counts[t]]
        part.append((pos[t][a[k]:a[k + 1]], ids[t][a[k]:a[k + 1]]))
    write("%s.%d.hdf5" % (base, k), part, 3)
"#;

#[test]
fn multi_file_sets_read_as_one_and_convert_to_one_file() {
    let tmp = scratch();
    let single = tmp.path().join("single.hdf5");
    let base = tmp.path().join("set");
    py(MULTI_FILE, &[&single, &base]);
    let one = read_particles(&single).unwrap().particles;
    for k in 0..3 {
        let set = read_particles(&tmp.path().join(format!("set.{k}.hdf5"))).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(set.header.n_per_type, [40, 60, 25, 0, 0, 0]);
        assert_eq!(set.particles, one, "the set read from file {k}");
    }
    // ic convert joins it into one galforge file (dimensionless: the set declares no units)
    let joined = tmp.path().join("joined.hdf5");
    let o = galforge(&["ic", "convert", s(&tmp.path().join("set.0.hdf5")), s(&joined)]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.lines().count() == 1 && err.contains("set.0.hdf5") && err.contains("--units"), "{err}");
    galforge_ok(&["ic", "convert", s(&tmp.path().join("set.0.hdf5")), s(&joined), "--units", "dimensionless"]);
    let back = read_particles(&joined).unwrap();
    assert_eq!(back.header.num_files, 1);
    assert_eq!(back.particles.n_per_type(), [40, 60, 25, 0, 0, 0]);
    assert_eq!(back.particles.all.id, one.all.id);
    for (a, b) in back.particles.all.pos.iter().zip(&one.all.pos) {
        assert!((a - b).norm() < 1e-12);
    }
    // a missing member of the set is named
    std::fs::remove_file(tmp.path().join("set.2.hdf5")).unwrap();
    let o = galforge(&["info", s(&tmp.path().join("set.0.hdf5"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.lines().count() == 1 && err.contains("set.2.hdf5") && err.contains("missing"), "{err}");
}
