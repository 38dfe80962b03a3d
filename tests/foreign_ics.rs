//! GADGET binary initial conditions (SnapFormat 1 and 2), written here byte by byte from the
//! layout in the User guide for GADGET-2 (Springel 2005, section "Snapshot file format"):
//! galforge reads every field back as written, agrees with its HDF5 reader on the same
//! particles, runs from such a file, and refuses broken files with one line naming the block.

mod common;
use common::*;
use galforge::io::ics::{read_particles, Loaded};
use galforge::math::Vec3;
use galforge::particles::{Common, Gas, Particles};
use std::path::Path;

/// The particles a test file holds, gas first then dark matter (GADGET's type order).
#[derive(Clone)]
struct Ic {
    n_gas: usize,
    n_dm: usize,
    pos: Vec<[f64; 3]>,
    vel: Vec<[f64; 3]>,
    ids: Vec<u64>,
    mass: Vec<f64>,
    u: Vec<f64>,
    rho: Vec<f64>,
    hsml: Vec<f64>,
    time: f64,
    box_size: f64,
}

/// How a test file is written.
#[derive(Clone, Copy)]
struct Style {
    /// SnapFormat 2 (labelled blocks) rather than 1.
    format2: bool,
    big_endian: bool,
    /// float64 values rather than float32.
    double: bool,
    /// 64-bit IDs rather than 32-bit.
    long_ids: bool,
    /// Per-particle masses in a MASS block; otherwise one mass per type in HEAD mass[].
    mass_block: bool,
    with_u: bool,
    with_rho_hsml: bool,
}

/// Deterministic particles with values that float32 does not hold exactly; masses are equal
/// within a type when `uniform_mass` (so they fit HEAD mass[]).
fn sample(n_gas: usize, n_dm: usize, uniform_mass: bool, id_base: u64) -> Ic {
    let n = n_gas + n_dm;
    let f = |i: usize, a: f64| (a * (i as f64 + 1.0)).sin();
    let mass = (0..n)
        .map(|i| match (uniform_mass, i < n_gas) {
            (true, true) => 0.1,
            (true, false) => 0.7,
            (false, _) => 0.3 + 0.01 * i as f64,
        })
        .collect();
    Ic {
        n_gas,
        n_dm,
        pos: (0..n).map(|i| [5.0 + 3.1 * f(i, 0.37), 5.0 + 2.9 * f(i, 0.71), 5.0 + 1.3 * f(i, 1.13)]).collect(),
        vel: (0..n).map(|i| [0.3 * f(i, 0.5), -0.7 * f(i, 0.9), 0.11 * f(i, 1.7)]).collect(),
        ids: (0..n as u64).map(|k| id_base + 3 * k).collect(),
        mass,
        u: (0..n_gas).map(|i| 1.7 + f(i, 0.23)).collect(),
        rho: (0..n_gas).map(|i| 2.3 + f(i, 0.41)).collect(),
        hsml: (0..n_gas).map(|i| 0.4 + 0.1 * f(i, 0.19)).collect(),
        time: 0.3,
        box_size: 10.0,
    }
}

/// Number encoding of one file (byte order).
#[derive(Clone, Copy)]
struct Enc {
    big: bool,
}

impl Enc {
    fn u32(self, v: u32) -> [u8; 4] {
        if self.big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }
    fn i32(self, v: i32) -> [u8; 4] {
        self.u32(v as u32)
    }
    fn u64(self, v: u64) -> [u8; 8] {
        if self.big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }
    fn f64(self, v: f64) -> [u8; 8] {
        self.u64(v.to_bits())
    }
    fn f32(self, v: f32) -> [u8; 4] {
        self.u32(v.to_bits())
    }
    /// Real values as float64 or float32.
    fn reals(self, double: bool, v: impl IntoIterator<Item = f64>) -> Vec<u8> {
        let mut out = Vec::new();
        for x in v {
            if double {
                out.extend(self.f64(x));
            } else {
                out.extend(self.f32(x as f32));
            }
        }
        out
    }
}

/// The 256-byte header: int npart[6], double mass[6], double time, double redshift, int
/// flag_sfr, int flag_feedback, unsigned npartTotal[6], int flag_cooling, int num_files,
/// double BoxSize, Omega0, OmegaLambda, HubbleParam, int flag_stellarage, int flag_metals,
/// unsigned npartTotalHighWord[6], int flag_entropy_instead_u, padding.
/// Types 2 and 3 (disk and bulge stars, as MakeNewDisk and GalIC write them) follow the dark
/// matter in every block: the same bytes with HEAD counting 10 gas, 20 dark-matter, 6 disk and
/// 4 bulge particles read back as those types, in that order, with their masses.
#[test]
fn disk_and_bulge_types_read_from_a_binary_file() {
    let tmp = scratch();
    let path = tmp.path().join("types.gadget");
    let ic = sample(10, 30, false, 1);
    let mut bytes = gadget_bytes(&ic, FORMAT1);
    let counts: [i32; 6] = [10, 20, 6, 4, 0, 0];
    for (t, &n) in counts.iter().enumerate() {
        // HEAD data starts after its 4-byte record length: npart[6] at 0, npartTotal at 96
        bytes[4 + 4 * t..8 + 4 * t].copy_from_slice(&n.to_le_bytes());
        bytes[4 + 96 + 4 * t..8 + 96 + 4 * t].copy_from_slice(&(n as u32).to_le_bytes());
    }
    std::fs::write(&path, &bytes).unwrap();
    let l = read_particles(&path).unwrap_or_else(|e| panic!("{e}"));
    let p = &l.particles;
    assert_eq!(p.n_per_type(), [10, 20, 6, 4, 0, 0]);
    let want = expected(&ic, FORMAT1);
    assert_eq!(p.all.pos, want.all.pos);
    assert_eq!(p.all.mass, want.all.mass);
    assert_eq!((p.part_type(29), p.part_type(30), p.part_type(35), p.part_type(36), p.part_type(39)), (1, 2, 2, 3, 3));
}

fn header(e: Enc, ic: &Ic, mass_table: [f64; 6]) -> Vec<u8> {
    let npart = [ic.n_gas as i32, ic.n_dm as i32, 0, 0, 0, 0];
    let mut h = Vec::new();
    npart.iter().for_each(|&n| h.extend(e.i32(n)));
    mass_table.iter().for_each(|&m| h.extend(e.f64(m)));
    h.extend(e.f64(ic.time));
    h.extend(e.f64(0.0)); // redshift
    h.extend(e.i32(0)); // flag_sfr
    h.extend(e.i32(0)); // flag_feedback
    npart.iter().for_each(|&n| h.extend(e.u32(n as u32)));
    h.extend(e.i32(0)); // flag_cooling
    h.extend(e.i32(1)); // num_files
    for v in [ic.box_size, 0.3, 0.7, 0.7] {
        h.extend(e.f64(v)); // BoxSize, Omega0, OmegaLambda, HubbleParam
    }
    h.extend(e.i32(0)); // flag_stellarage
    h.extend(e.i32(0)); // flag_metals
    (0..6).for_each(|_| h.extend(e.u32(0))); // npartTotalHighWord
    h.extend(e.i32(0)); // flag_entropy_instead_u
    assert_eq!(h.len(), 196);
    h.resize(256, 0);
    h
}

/// Append one block: in SnapFormat 2 first the label record (4 characters, length + 8), then
/// the data record framed by its length before and after.
fn block(out: &mut Vec<u8>, e: Enc, st: Style, label: &str, data: &[u8]) {
    let n = data.len() as u32;
    if st.format2 {
        let mut name = [b' '; 4];
        name[..label.len()].copy_from_slice(label.as_bytes());
        out.extend(e.u32(8));
        out.extend(name);
        out.extend(e.u32(n + 8));
        out.extend(e.u32(8));
    }
    out.extend(e.u32(n));
    out.extend_from_slice(data);
    out.extend(e.u32(n));
}

/// The bytes of a GADGET binary file holding `ic` in style `st`.
fn gadget_bytes(ic: &Ic, st: Style) -> Vec<u8> {
    let e = Enc { big: st.big_endian };
    let mut table = [0.0; 6];
    if !st.mass_block {
        table[0] = if ic.n_gas > 0 { ic.mass[0] } else { 0.0 };
        table[1] = if ic.n_dm > 0 { ic.mass[ic.n_gas] } else { 0.0 };
    }
    let mut out = Vec::new();
    block(&mut out, e, st, "HEAD", &header(e, ic, table));
    block(&mut out, e, st, "POS", &e.reals(st.double, ic.pos.iter().flatten().copied()));
    block(&mut out, e, st, "VEL", &e.reals(st.double, ic.vel.iter().flatten().copied()));
    let mut ids = Vec::new();
    for &id in &ic.ids {
        if st.long_ids {
            ids.extend(e.u64(id));
        } else {
            ids.extend(e.u32(u32::try_from(id).expect("32-bit ID")));
        }
    }
    block(&mut out, e, st, "ID", &ids);
    if st.mass_block {
        block(&mut out, e, st, "MASS", &e.reals(st.double, ic.mass.iter().copied()));
    }
    if st.with_u {
        block(&mut out, e, st, "U", &e.reals(st.double, ic.u.iter().copied()));
    }
    if st.with_rho_hsml {
        block(&mut out, e, st, "RHO", &e.reals(st.double, ic.rho.iter().copied()));
        block(&mut out, e, st, "HSML", &e.reals(st.double, ic.hsml.iter().copied()));
    }
    out
}

fn write_gadget(path: &Path, ic: &Ic, st: Style) -> Vec<u8> {
    let bytes = gadget_bytes(ic, st);
    std::fs::write(path, &bytes).unwrap();
    bytes
}

/// What reading should give: doubles exactly, floats rounded to f32; HEAD masses are doubles.
fn expected(ic: &Ic, st: Style) -> Particles {
    let r = |x: f64| if st.double { x } else { x as f32 as f64 };
    let v3 = |a: &[f64; 3]| Vec3::new(r(a[0]), r(a[1]), r(a[2]));
    let n = ic.n_gas + ic.n_dm;
    let mut all = Common::with_len(n);
    all.pos = ic.pos.iter().map(v3).collect();
    all.vel = ic.vel.iter().map(v3).collect();
    all.id = ic.ids.clone();
    all.mass = ic.mass.iter().map(|&m| if st.mass_block { r(m) } else { m }).collect();
    let mut gas = Gas::with_len(ic.n_gas);
    if st.with_u {
        gas.u = ic.u.iter().map(|&x| r(x)).collect();
    }
    if st.with_rho_hsml {
        gas.density = ic.rho.iter().map(|&x| r(x)).collect();
        gas.h = ic.hsml.iter().map(|&x| r(x)).collect();
    }
    Particles::new(ic.n_gas, all, gas)
}

/// Read `path`, compare every field with `ic` as written in style `st`, and check that the same
/// particles written as galforge HDF5 read back identically.
fn check_file(path: &Path, ic: &Ic, st: Style) -> Loaded {
    let l = read_particles(path).unwrap_or_else(|e| panic!("{e}"));
    let want = expected(ic, st);
    let p = &l.particles;
    assert_eq!((p.n_gas, p.n_dm()), (ic.n_gas, ic.n_dm));
    assert_eq!(p.all.pos, want.all.pos, "POS");
    assert_eq!(p.all.vel, want.all.vel, "VEL");
    assert_eq!(p.all.id, want.all.id, "ID");
    assert_eq!(p.all.mass, want.all.mass, "MASS");
    assert_eq!(p.gas.u, want.gas.u, "U");
    assert_eq!(p.gas.density, want.gas.density, "RHO");
    assert_eq!(p.gas.h, want.gas.h, "HSML");
    assert_eq!(*p, want, "every array");
    let h = &l.header;
    assert_eq!(h.n_per_type, [ic.n_gas as u64, ic.n_dm as u64, 0, 0, 0, 0]);
    assert_eq!((h.time, h.box_size, h.shift), (ic.time, Vec3::repeat(ic.box_size), Vec3::zeros()));
    p.check_lengths().unwrap();
    let u_note = l.notes.iter().any(|n| n.contains("block U") && n.contains("missing"));
    assert_eq!(u_note, !st.with_u && ic.n_gas > 0, "{:?}", l.notes);

    let h5 = path.with_extension("hdf5");
    let units = galforge::units::Units::dimensionless();
    galforge::ic::write_ics(&h5, &want, units, Vec3::repeat(ic.box_size), true).unwrap();
    let back = read_particles(&h5).unwrap();
    assert_eq!(back.particles, l.particles, "the HDF5 and the binary reader disagree");
    assert_eq!(back.header.n_per_type, h.n_per_type);
    assert_eq!((back.header.box_size, back.header.shift), (h.box_size, h.shift));
    l
}

const FORMAT1: Style = Style {
    format2: false,
    big_endian: false,
    double: true,
    long_ids: false,
    mass_block: true,
    with_u: true,
    with_rho_hsml: false,
};

#[test]
fn format1_little_endian_double_with_mass_block_and_u() {
    let tmp = scratch();
    let path = tmp.path().join("f1_le_double.gadget");
    let ic = sample(5, 7, false, 100);
    write_gadget(&path, &ic, FORMAT1);
    let l = check_file(&path, &ic, FORMAT1);
    assert!(l.notes.is_empty(), "{:?}", l.notes);
}

#[test]
fn format2_big_endian_float_with_mass_table_and_without_u() {
    let tmp = scratch();
    let path = tmp.path().join("f2_be_float.gadget");
    let ic = sample(4, 6, true, 1);
    let st = Style { format2: true, big_endian: true, double: false, mass_block: false, with_u: false, ..FORMAT1 };
    write_gadget(&path, &ic, st);
    let l = check_file(&path, &ic, st);
    assert_eq!(l.header.mass_table, [0.1, 0.7, 0.0, 0.0, 0.0, 0.0]);
    assert!(l.particles.gas.u.iter().all(|&u| u == 0.0));
}

#[test]
fn format1_long_ids_with_rho_and_hsml() {
    let tmp = scratch();
    let path = tmp.path().join("f1_longids.gadget");
    // IDs above 2^32 survive only as 64-bit integers
    let ic = sample(6, 3, false, (1u64 << 40) + 5);
    let st = Style { double: false, long_ids: true, with_rho_hsml: true, ..FORMAT1 };
    write_gadget(&path, &ic, st);
    check_file(&path, &ic, st);
    // the same in SnapFormat 2, big-endian, double
    let st2 = Style { format2: true, big_endian: true, double: true, ..st };
    write_gadget(&path, &ic, st2);
    check_file(&path, &ic, st2);
}

/// A small gas sphere (cubic lattice inside r < 1, u = 0.05) in a ring of dark matter.
fn sphere() -> Ic {
    let mut pos = Vec::new();
    let s = 0.25;
    for i in -4..4 {
        for j in -4..4 {
            for k in -4..4 {
                let x = [(i as f64 + 0.5) * s, (j as f64 + 0.5) * s, (k as f64 + 0.5) * s];
                if x.iter().map(|c| c * c).sum::<f64>() < 1.0 {
                    pos.push(x);
                }
            }
        }
    }
    let n_gas = pos.len();
    let n_dm = 24;
    for k in 0..n_dm {
        let phi = 2.0 * std::f64::consts::PI * k as f64 / n_dm as f64;
        pos.push([1.5 * phi.cos(), 1.5 * phi.sin(), 0.1 * (3.0 * phi).sin()]);
    }
    let n = n_gas + n_dm;
    let mut mass = vec![1.0 / n_gas as f64; n_gas];
    mass.resize(n, 0.01);
    Ic {
        n_gas,
        n_dm,
        pos,
        vel: vec![[0.0; 3]; n],
        ids: (1..=n as u64).collect(),
        mass,
        u: vec![0.05; n_gas],
        rho: vec![],
        hsml: vec![],
        time: 0.0,
        box_size: 0.0,
    }
}

#[test]
fn galforge_runs_from_a_binary_file() {
    let tmp = scratch();
    let (ics, out) = (tmp.path().join("sphere.gadget"), tmp.path().join("run"));
    let ic = sphere();
    let st = Style { format2: true, big_endian: true, double: false, mass_block: false, ..FORMAT1 };
    write_gadget(&ics, &ic, st);
    // `galforge info` reads it too (no units or potentials in such a file)
    let info = galforge(&["info", s(&ics)]);
    assert_eq!(info.status.code(), Some(0), "{}", String::from_utf8_lossy(&info.stderr));
    assert!(String::from_utf8_lossy(&info.stdout).contains("GADGET binary"));
    let o = run_with("configs/evrard.toml", &ics, &out, &["time.t_end=0.03", "output.times=[0.0, 0.03]"]);
    println!("{}", String::from_utf8_lossy(&o.stdout));
    let (_, rows) = read_diagnostics(&out.join("diagnostics.csv"));
    assert!(rows.len() >= 2, "{} diagnostics rows", rows.len());
    let last = read_particles(&out.join("snapshot_0001.hdf5")).unwrap().particles;
    assert_eq!((last.n_gas, last.n_dm()), (ic.n_gas, ic.n_dm));
    let mut ids = last.all.id.clone();
    ids.sort_unstable();
    assert_eq!(ids, ic.ids);
    assert!(last.gas.u.iter().all(|u| u.is_finite() && *u > 0.0));
}

/// `galforge info FILE` exits 2 with one stderr line holding every one of `needles`.
fn expect_info_error(path: &Path, needles: &[&str]) {
    let o = galforge(&["info", s(path)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "exit code for {}: {err}", path.display());
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "`{}` should mention `{n}`", err.trim());
    }
    assert!(!err.contains("panicked"));
    println!("{}", err.trim());
}

#[test]
fn broken_binary_files_exit_2_with_one_line_naming_the_block() {
    let tmp = scratch();
    let d = tmp.path();
    let ic = sample(2, 3, false, 1);
    let good = gadget_bytes(&ic, FORMAT1);
    // SnapFormat 1 offsets: HEAD data at 4..260, POS marker at 264, POS data from 268
    let n_pos = 3 * 5 * 8;
    let vel_data = 268 + n_pos + 4 + 4;

    let truncated = d.join("truncated.gadget");
    std::fs::write(&truncated, &good[..vel_data + 40]).unwrap();
    expect_info_error(&truncated, &["truncated.gadget", "block VEL", "truncated"]);
    // a run meets the same line
    let o = galforge(&[
        "run",
        "configs/kepler.toml",
        "--set",
        &format!("ics.file={}", s(&truncated)),
        "--set",
        &format!("output.dir={}", s(&d.join("out"))),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("block VEL"));

    let mut bad = good.clone();
    bad[268 + n_pos..268 + n_pos + 4].copy_from_slice(&((n_pos - 4) as u32).to_le_bytes());
    let marker = d.join("marker.gadget");
    std::fs::write(&marker, &bad).unwrap();
    let msg = format!("record marker {n_pos} before and {} after", n_pos - 4);
    expect_info_error(&marker, &["marker.gadget", "block POS", msg.as_str()]);

    // SnapFormat 2: HEAD label 0..16, HEAD record 16..280, POS label from 280 (length + 8 at 288)
    let mut bad = gadget_bytes(&ic, Style { format2: true, ..FORMAT1 });
    bad[288..292].copy_from_slice(&999u32.to_le_bytes());
    let label = d.join("label.gadget");
    std::fs::write(&label, &bad).unwrap();
    expect_info_error(&label, &["label.gadget", "block POS", "announces 999"]);

    let mut bad = good.clone();
    bad[8..12].copy_from_slice(&4i32.to_le_bytes()); // npart[1] = 4 while POS holds 5 particles
    let size = d.join("size.gadget");
    std::fs::write(&size, &bad).unwrap();
    expect_info_error(&size, &["size.gadget", "block POS", "npart"]);

    let mut bad = good.clone();
    bad[4..8].copy_from_slice(&(-2i32).to_le_bytes());
    let negative = d.join("negative.gadget");
    std::fs::write(&negative, &bad).unwrap();
    expect_info_error(&negative, &["negative.gadget", "block HEAD", "npart[0] = -2"]);

    let mut bad = good.clone();
    bad[4 + 124..4 + 128].copy_from_slice(&3i32.to_le_bytes());
    let multi = d.join("multi.gadget");
    std::fs::write(&multi, &bad).unwrap();
    expect_info_error(&multi, &["multi.gadget", "num_files = 3", "multi-file"]);

    let mut bad = good.clone();
    bad[4 + 8..4 + 12].copy_from_slice(&1i32.to_le_bytes()); // one type-2 particle the blocks lack
    let type2 = d.join("type2.gadget");
    std::fs::write(&type2, &bad).unwrap();
    expect_info_error(&type2, &["type2.gadget", "block POS", "HEAD npart"]);

    let neither = d.join("neither.dat");
    std::fs::write(&neither, b"\x00\x01\x02\x03 not a snapshot").unwrap();
    expect_info_error(&neither, &["neither.dat", "not an HDF5 file", "GADGET binary"]);
}
