//! Reading initial conditions (and galforge's own snapshots) in the GADGET/SWIFT HDF5 layout,
//! and dispatching GADGET binary files (SnapFormat 1 and 2) to `gadget_binary`.
//!
//! Accepted: float or double values, 32- or 64-bit (signed or unsigned) IDs, masses from the
//! `Masses` dataset or from `Header/MassTable` when the dataset is missing; missing optional
//! fields (Velocities, ParticleIDs, InternalEnergy) are defaulted and reported as notes for the
//! log. Every problem is reported as one line naming the file and the dataset or attribute.

use crate::error::{Result, SimError};
use crate::io::gadget_binary;
use crate::io::snapshot::N_TYPES;
use crate::math::Vec3;
use crate::particles::{Common, Gas, Particles, TYPE_GAS};
use hdf5::{File, Group};
use std::ops::Range;
use std::path::Path;

/// What the header of an input file says.
#[derive(Debug, Clone, PartialEq)]
pub struct InputHeader {
    /// Particle counts per type.
    pub n_per_type: [u64; N_TYPES],
    /// Header/MassTable (0 where Masses are per particle).
    pub mass_table: [f64; N_TYPES],
    /// Header/Time (0 when absent).
    pub time: f64,
    /// Header/BoxSize (0 when absent).
    pub box_size: Vec3,
    /// Header/Shift, subtracted from Coordinates on reading (0 when absent).
    pub shift: Vec3,
    /// The file's unit system from SWIFT's `/Units` (as swiftsimio reads it: U_L, U_M, U_t) or
    /// GADGET's `/Parameters` (UnitLength_in_cm, UnitMass_in_g, UnitVelocity_in_cm_per_s);
    /// None when the file has neither.
    pub units: Option<FileUnits>,
    /// Header/NumFilesPerSnapshot (1 when absent).
    pub num_files: usize,
}

/// The cgs values of a file's length, mass and velocity units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FileUnits {
    pub length_cm: f64,
    pub mass_g: f64,
    pub velocity_cm_s: f64,
}

impl FileUnits {
    /// The same units as an internal `Units` (G derived).
    pub fn to_units(self) -> crate::units::Units {
        crate::units::Units::from_cgs(self.length_cm, self.mass_g, self.velocity_cm_s)
    }
}

impl Loaded {
    /// Express every quantity in `run` units when the file declares other units (positions,
    /// smoothing lengths and the box by the length ratio, velocities by the velocity ratio,
    /// masses by the mass ratio, u by the velocity ratio squared, densities by mass / length^3);
    /// returns the note for the log, or None when nothing was converted.
    pub fn convert_units(&mut self, run: &crate::units::Units) -> Option<String> {
        let Some(f) = self.header.units else {
            return Some("the file declares no units: its values are taken in the run's units".into());
        };
        let (l, m, v) = (f.length_cm / run.length_cm, f.mass_g / run.mass_g, f.velocity_cm_s / run.velocity_cm_s);
        let same = |x: f64| (x - 1.0).abs() < 1e-12;
        if same(l) && same(m) && same(v) {
            return None;
        }
        // dimensionless units (every cgs factor 1) have no physical scale to convert through
        let dimensionless = |a: f64, b: f64, c: f64| a == 1.0 && b == 1.0 && c == 1.0;
        if dimensionless(f.length_cm, f.mass_g, f.velocity_cm_s)
            || dimensionless(run.length_cm, run.mass_g, run.velocity_cm_s)
        {
            return Some(
                "the file's units and the run's differ but one side is dimensionless: values taken as they are".into(),
            );
        }
        let p = &mut self.particles;
        p.all.pos.iter_mut().for_each(|x| *x *= l);
        p.all.vel.iter_mut().for_each(|x| *x *= v);
        p.all.mass.iter_mut().for_each(|x| *x *= m);
        p.gas.u.iter_mut().for_each(|x| *x *= v * v);
        p.gas.h.iter_mut().for_each(|x| *x *= l);
        p.gas.density.iter_mut().for_each(|x| *x *= m / (l * l * l));
        self.header.box_size *= l;
        self.header.shift *= l;
        self.header.mass_table.iter_mut().for_each(|x| *x *= m);
        self.header.time *= l / v;
        self.header.units =
            Some(FileUnits { length_cm: run.length_cm, mass_g: run.mass_g, velocity_cm_s: run.velocity_cm_s });
        Some(format!(
            "converted from the file's units (length {:.6e} cm, mass {:.6e} g, velocity {:.6e} cm/s) to the run's",
            f.length_cm, f.mass_g, f.velocity_cm_s
        ))
    }
}

/// Particles read from a file, its header, and notes on defaulted fields.
pub struct Loaded {
    pub particles: Particles,
    pub header: InputHeader,
    pub notes: Vec<String>,
}

const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

/// Offsets at which an HDF5 file may hold its signature (after a user block of 0, 512, ... bytes).
const HDF5_SIGNATURE_OFFSETS: [usize; 5] = [0, 512, 1024, 2048, 4096];

/// The first bytes of `path`: enough to see an HDF5 signature or a GADGET binary record marker.
fn file_head(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let cannot = |e: std::io::Error| SimError::input(path, format!("cannot read file: {e}"));
    let mut head = Vec::new();
    std::fs::File::open(path).and_then(|f| f.take(4096 + 8).read_to_end(&mut head)).map_err(cannot)?;
    Ok(head)
}

fn has_hdf5_signature(head: &[u8]) -> bool {
    HDF5_SIGNATURE_OFFSETS.iter().any(|&o| head.len() >= o + 8 && &head[o..o + 8] == HDF5_SIGNATURE)
}

/// True when `path` is an HDF5 file (by its signature), false for any other file.
pub fn is_hdf5(path: &Path) -> Result<bool> {
    Ok(has_hdf5_signature(&file_head(path)?))
}

/// Open `path` as HDF5, with clear errors for a missing file or a file of another kind.
pub fn open_hdf5(path: &Path) -> Result<File> {
    if !has_hdf5_signature(&file_head(path)?) {
        return Err(SimError::input(path, "not an HDF5 file (no HDF5 signature)"));
    }
    // No file locking when reading: HDF5 opens files without close-on-exec, so a child process
    // started meanwhile (a test harness, a pipeline script) can inherit a writer's lock and make
    // a later read fail although the writer has long closed the file.
    File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open(path)
        .map_err(|e| SimError::input(path, format!("cannot open as HDF5: {e}")))
}

/// Read particles from initial conditions or a snapshot, the format told by the file's first
/// bytes: GADGET/SWIFT-layout HDF5 (the HDF5 signature) or GADGET binary, SnapFormat 1 or 2
/// (its first record marker; `gadget_binary`).
pub fn read_particles(path: &Path) -> Result<Loaded> {
    let loaded = read_particles_part(path, 0, 1)?;
    check_unique_ids(path, &loaded.particles)?;
    Ok(loaded)
}

/// The share of `ranks` ranks reading `n` particles of each type together that falls to
/// `rank`: rows [n rank / ranks, n (rank + 1) / ranks) of each type.
pub fn share_of(n: [u64; N_TYPES], rank: usize, ranks: usize) -> [Range<usize>; N_TYPES] {
    let at = |n: u64, r: usize| (n as u128 * r as u128 / ranks as u128) as usize;
    n.map(|n| at(n, rank)..at(n, rank + 1))
}

/// `read_particles` for rank `rank` of `ranks` that read the file together: of each type the
/// particles `share_of` the file's (or multi-file set's) total, in file order, each HDF5 file
/// read only in those rows (a GADGET binary file is read whole and then sliced). The header's
/// counts are the whole set's. IDs are not checked here: a check needs every rank's
/// (`parallel::particles::check_unique_ids`).
pub fn read_particles_part(path: &Path, rank: usize, ranks: usize) -> Result<Loaded> {
    let head = file_head(path)?;
    if has_hdf5_signature(&head) {
        return read_hdf5_part(path, rank, ranks);
    }
    if gadget_binary::detect(&head).is_some() {
        let mut loaded = gadget_binary::read_particles(path)?;
        let mine = share_of(loaded.header.n_per_type, rank, ranks);
        loaded.particles = loaded.particles.slice_types(&mine);
        return Ok(loaded);
    }
    Err(SimError::input(
        path,
        "not an HDF5 file (no HDF5 signature) nor a GADGET binary file (SnapFormat 1 or 2: first record marker 256, or 8 followed by HEAD)",
    ))
}

/// Rank `rank`'s share (`share_of`) of a GADGET/SWIFT-layout HDF5 file, or of every file of a
/// multi-file set (`NAME.0.hdf5` ... `NAME.N-1.hdf5`, Header/NumFilesPerSnapshot = N) when
/// given any of them: each type's particles in file order, the header (counts summed) from the
/// first file. A file none of whose rows fall to the rank is not opened past its header.
fn read_hdf5_part(path: &Path, rank: usize, ranks: usize) -> Result<Loaded> {
    let header = read_header(&open_hdf5(path)?, path)?;
    let parts = match header.num_files {
        1 => vec![path.to_path_buf()],
        n => multi_file_parts(path, n)?,
    };
    let mut headers = Vec::with_capacity(parts.len());
    for part in &parts {
        let h = if *part == path { header.clone() } else { read_header(&open_hdf5(part)?, part)? };
        if h.num_files != header.num_files {
            return Err(SimError::input(
                part,
                format!("Header/NumFilesPerSnapshot = {}: the set's first file says {}", h.num_files, header.num_files),
            ));
        }
        headers.push(h);
    }
    let mut totals = [0u64; N_TYPES];
    headers.iter().for_each(|h| (0..N_TYPES).for_each(|t| totals[t] += h.n_per_type[t]));
    let mine = share_of(totals, rank, ranks);
    let mut out = Loaded { particles: Particles::default(), header: headers[0].clone(), notes: Vec::new() };
    let mut offset = [0usize; N_TYPES];
    for (part, h) in parts.iter().zip(headers) {
        let rows: [Range<usize>; N_TYPES] = std::array::from_fn(|t| {
            let (a, n) = (offset[t], h.n_per_type[t] as usize);
            let (lo, hi) = (mine[t].start.clamp(a, a + n), mine[t].end.clamp(a, a + n));
            lo - a..hi - a
        });
        (0..N_TYPES).for_each(|t| offset[t] += h.n_per_type[t] as usize);
        if rows.iter().all(|r| r.is_empty()) {
            continue;
        }
        let next = read_hdf5_rows(&open_hdf5(part)?, part, h, rows)?;
        out.notes.extend(next.notes);
        out.particles = out.particles.concat(next.particles);
    }
    out.header.n_per_type = totals;
    Ok(out)
}

/// The files of the snapshot `path`: itself, or every file of the multi-file set it belongs to.
pub fn snapshot_files(path: &Path) -> Result<Vec<std::path::PathBuf>> {
    let header = read_header(&open_hdf5(path)?, path)?;
    match header.num_files {
        1 => Ok(vec![path.to_path_buf()]),
        n => multi_file_parts(path, n),
    }
}

/// The files `BASE.0.hdf5` ... `BASE.{n-1}.hdf5` of the set `path` belongs to.
pub(crate) fn multi_file_parts(path: &Path, n: usize) -> Result<Vec<std::path::PathBuf>> {
    let name = path.file_name().and_then(|s| s.to_str()).unwrap_or_default();
    let base = name
        .strip_suffix(".hdf5")
        .and_then(|b| b.rsplit_once('.'))
        .filter(|(_, k)| k.parse::<usize>().is_ok())
        .map(|(b, _)| b)
        .ok_or_else(|| {
            SimError::input(
                path,
                format!(
                    "Header/NumFilesPerSnapshot = {n}: a multi-file set must be named NAME.K.hdf5 (K = 0 .. {})",
                    n - 1
                ),
            )
        })?;
    let parts: Vec<_> = (0..n).map(|k| path.with_file_name(format!("{base}.{k}.hdf5"))).collect();
    if let Some(missing) = parts.iter().find(|p| !p.exists()) {
        return Err(SimError::input(missing, format!("file {} of the {n}-file set is missing", missing.display())));
    }
    Ok(parts)
}

/// The particles in rows `rows[t]` of each type t of one HDF5 file with header `header`.
fn read_hdf5_rows(file: &File, path: &Path, header: InputHeader, rows: [Range<usize>; N_TYPES]) -> Result<Loaded> {
    let mut notes = Vec::new();
    let mut particles = Particles::default();
    for (t, r) in rows.into_iter().enumerate() {
        particles = particles.concat(read_type(file, path, &header, t, r, &mut notes)?);
    }
    for p in &mut particles.all.pos {
        *p -= header.shift;
    }
    Ok(Loaded { particles, header, notes })
}

/// Read and check `/Header`.
pub fn read_header(file: &File, path: &Path) -> Result<InputHeader> {
    let h = file
        .group("Header")
        .map_err(|_| SimError::input(path, "no /Header group: not a GADGET/SWIFT-layout snapshot"))?;
    let counts = if h.attr("NumPart_ThisFile").is_ok() { "NumPart_ThisFile" } else { "NumPart_Total" };
    let n: Vec<u64> = read_attr_vec::<u64>(&h, path, counts)?;
    if n.len() < 2 {
        return Err(SimError::input(path, format!("Header/{counts}: expected 6 entries, found {}", n.len())));
    }
    let mut n_per_type = [0u64; N_TYPES];
    for (k, v) in n.iter().take(N_TYPES).enumerate() {
        n_per_type[k] = *v;
    }
    let num_files = match h.attr("NumFilesPerSnapshot") {
        Ok(a) => {
            let files: i64 = a.read_raw::<i64>().ok().and_then(|v| v.first().copied()).unwrap_or(1);
            if !(1..=100_000).contains(&files) {
                return Err(SimError::input(
                    path,
                    format!("Header/NumFilesPerSnapshot = {files}: expected 1 to 100000"),
                ));
            }
            files as usize
        }
        Err(_) => 1,
    };
    let mut mass_table = [0.0; N_TYPES];
    if h.attr("MassTable").is_ok() {
        for (k, v) in read_attr_vec::<f64>(&h, path, "MassTable")?.iter().take(N_TYPES).enumerate() {
            mass_table[k] = *v;
        }
    }
    let time = read_attr_scalar(&h, path, "Time")?.unwrap_or(0.0);
    let box_size = read_box_size(&h, path)?;
    let mut shift = Vec3::zeros();
    if h.attr("Shift").is_ok() {
        let s = read_attr_vec::<f64>(&h, path, "Shift")?;
        if s.len() != 3 || s.iter().any(|x| !x.is_finite()) {
            return Err(SimError::input(path, "Header/Shift: expected 3 finite numbers"));
        }
        shift = Vec3::new(s[0], s[1], s[2]);
    }
    for (name, v) in [("Time", time), ("BoxSize", box_size.max()), ("BoxSize", box_size.min())] {
        if !v.is_finite() {
            return Err(SimError::input(path, format!("Header/{name} = {v}: must be finite")));
        }
    }
    let units = read_units(file, path)?;
    Ok(InputHeader { n_per_type, mass_table, time, box_size, shift, units, num_files })
}

/// `/Units` in SWIFT's names (U_L, U_M, U_t; velocity U_L / U_t), else `/Parameters` or `/Units`
/// in GADGET's; all three values must be there and positive.
fn read_units(file: &File, path: &Path) -> Result<Option<FileUnits>> {
    let read = |group: &str, name: &str| -> Result<Option<f64>> {
        let Ok(g) = file.group(group) else { return Ok(None) };
        if g.attr(name).is_err() {
            return Ok(None);
        }
        let v = read_attr_scalar(&g, path, name)?;
        match v {
            Some(x) if x > 0.0 && x.is_finite() => Ok(Some(x)),
            other => Err(SimError::input(
                path,
                format!("/{group} attribute `{name}` = {other:?}: must be a positive number"),
            )),
        }
    };
    let swift = (
        read("Units", "Unit length in cgs (U_L)")?,
        read("Units", "Unit mass in cgs (U_M)")?,
        read("Units", "Unit time in cgs (U_t)")?,
    );
    if let (Some(l), Some(m), Some(t)) = swift {
        return Ok(Some(FileUnits { length_cm: l, mass_g: m, velocity_cm_s: l / t }));
    }
    for group in ["Parameters", "Units"] {
        let g =
            (read(group, "UnitLength_in_cm")?, read(group, "UnitMass_in_g")?, read(group, "UnitVelocity_in_cm_per_s")?);
        if let (Some(l), Some(m), Some(v)) = g {
            return Ok(Some(FileUnits { length_cm: l, mass_g: m, velocity_cm_s: v }));
        }
    }
    Ok(None)
}

fn read_attr_vec<T: hdf5::H5Type>(h: &Group, path: &Path, name: &str) -> Result<Vec<T>> {
    h.attr(name)
        .and_then(|a| a.read_raw::<T>())
        .map_err(|e| SimError::input(path, format!("Header/{name}: cannot read: {e}")))
}

/// Header/BoxSize: a scalar (a cube, GADGET) or one side per axis (SWIFT); 0 when absent.
fn read_box_size(h: &Group, path: &Path) -> Result<Vec3> {
    if h.attr("BoxSize").is_err() {
        return Ok(Vec3::zeros());
    }
    let v = read_attr_vec::<f64>(h, path, "BoxSize")?;
    match v.len() {
        1 => Ok(Vec3::repeat(v[0])),
        3 => Ok(Vec3::new(v[0], v[1], v[2])),
        n => Err(SimError::input(path, format!("Header/BoxSize has {n} values: expected 1 or 3"))),
    }
}

fn read_attr_scalar(h: &Group, path: &Path, name: &str) -> Result<Option<f64>> {
    let Ok(a) = h.attr(name) else { return Ok(None) };
    let v = a
        .read_raw::<f64>()
        .map_err(|e| SimError::input(path, format!("Header/{name}: cannot read as a number: {e}")))?;
    Ok(v.first().copied())
}

/// The particles of type `t` in rows `rows` of the file's `n_per_type[t]` (all of them for
/// `0..n`); errors name the entry by its index in the file.
fn read_type(
    file: &File,
    path: &Path,
    hdr: &InputHeader,
    t: usize,
    rows: Range<usize>,
    notes: &mut Vec<String>,
) -> Result<Particles> {
    let total = hdr.n_per_type[t] as usize;
    let is_gas = t == TYPE_GAS;
    let empty = Particles::new(0, Common::with_len(0), Gas::with_len(0));
    let rows = Rows { total, read: rows };
    let n = rows.read.len();
    if n == 0 {
        return Ok(empty);
    }
    let gname = format!("PartType{t}");
    let g = file
        .group(&gname)
        .map_err(|_| SimError::input(path, format!("/{gname}: group missing although Header says {n} particles")))?;
    let mut all = Common::with_len(n);
    let n = &rows;
    all.pos = read_vec3(&g, path, &gname, "Coordinates", n)?
        .ok_or_else(|| SimError::input(path, format!("/{gname}/Coordinates: dataset missing")))?;
    match read_vec3(&g, path, &gname, "Velocities", n)? {
        Some(v) => all.vel = v,
        None => notes.push(format!("{}: /{gname}/Velocities missing; set to zero", path.display())),
    }
    match read_ids(&g, path, &gname, n)? {
        Some(ids) => all.id = ids,
        None => {
            let offset: u64 = hdr.n_per_type[..t].iter().sum::<u64>() + n.read.start as u64;
            all.id = (1..=n.read.len() as u64).map(|k| k + offset).collect();
            notes.push(format!("{}: /{gname}/ParticleIDs missing; numbered from {}", path.display(), offset + 1));
        }
    }
    all.mass = match read_scalar_field(&g, path, &gname, "Masses", n)? {
        Some(m) => m,
        None if hdr.mass_table[t] > 0.0 => vec![hdr.mass_table[t]; n.read.len()],
        None => {
            return Err(SimError::input(
                path,
                format!("/{gname}/Masses: dataset missing and Header/MassTable[{t}] is 0"),
            ));
        }
    };
    if let Some((k, m)) = all.mass.iter().enumerate().find(|(_, m)| **m <= 0.0) {
        let k = k + n.read.start;
        return Err(SimError::input(path, format!("/{gname}/Masses[{k}] = {m}: masses must be positive")));
    }
    let mut gas = Gas::with_len(if is_gas { n.read.len() } else { 0 });
    if is_gas {
        read_gas_fields(&g, path, &gname, n, &mut gas, notes)?;
    }
    let mut per_type = [0; N_TYPES];
    per_type[t] = n.read.len();
    Ok(Particles::with_types(per_type, all, gas))
}

fn read_gas_fields(
    g: &Group,
    path: &Path,
    gname: &str,
    n: &Rows,
    gas: &mut Gas,
    notes: &mut Vec<String>,
) -> Result<()> {
    match read_scalar_field_named(g, path, gname, &["InternalEnergy", "InternalEnergies"], n)? {
        Some(u) => {
            if let Some((k, v)) = u.iter().enumerate().find(|(_, v)| **v < 0.0) {
                let k = k + n.read.start;
                return Err(SimError::input(path, format!("/{gname}/InternalEnergy[{k}] = {v}: must not be negative")));
            }
            gas.u = u;
        }
        None => notes.push(format!("{}: /{gname}/InternalEnergy missing; set to zero", path.display())),
    }
    if let Some(d) = read_scalar_field_named(g, path, gname, &["Density", "Densities"], n)? {
        gas.density = d;
    }
    if let Some(h) = read_scalar_field_named(g, path, gname, &["SmoothingLength", "SmoothingLengths"], n)? {
        gas.h = h;
    }
    Ok(())
}

/// Which rows of a dataset of `total` rows to read.
struct Rows {
    total: usize,
    read: Range<usize>,
}

impl Rows {
    fn all(&self) -> bool {
        self.read == (0..self.total)
    }
}

fn check_finite(path: &Path, gname: &str, name: &str, v: &[f64], first: usize) -> Result<()> {
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        let (x, k) = (v[k], k + first);
        return Err(SimError::input(path, format!("/{gname}/{name}: entry {k} is {x} (values must be finite)")));
    }
    Ok(())
}

/// Rows `rows` of the 1- or 2-dimensional dataset `ds` (every row through one read when all
/// are asked for), flattened in row order.
fn read_rows<T: hdf5::H5Type + Copy>(ds: &hdf5::Dataset, rows: &Rows, two_d: bool) -> hdf5::Result<Vec<T>> {
    if rows.all() {
        return ds.read_raw();
    }
    let r = rows.read.clone();
    Ok(if two_d {
        ds.read_slice_2d::<T, _>((r, ..))?.iter().copied().collect()
    } else {
        ds.read_slice_1d::<T, _>(r)?.to_vec()
    })
}

fn read_vec3(g: &Group, path: &Path, gname: &str, name: &str, rows: &Rows) -> Result<Option<Vec<Vec3>>> {
    let Ok(ds) = g.dataset(name) else {
        return Ok(None);
    };
    let n = rows.total;
    let shape = ds.shape();
    if shape != [n, 3] {
        return Err(SimError::input(
            path,
            format!("/{gname}/{name}: expected shape ({n}, 3) from the header's particle count, found {shape:?}"),
        ));
    }
    let flat: Vec<f64> = read_rows(&ds, rows, true)
        .map_err(|e| SimError::input(path, format!("/{gname}/{name}: cannot read as floating point: {e}")))?;
    check_finite(path, gname, name, &flat, 3 * rows.read.start)?;
    Ok(Some(flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect()))
}

/// The first of `names` that `g` holds (GADGET's singular names, SWIFT snapshots' plural ones).
fn read_scalar_field_named(g: &Group, path: &Path, gname: &str, names: &[&str], n: &Rows) -> Result<Option<Vec<f64>>> {
    for name in names {
        if g.link_exists(name) {
            return read_scalar_field(g, path, gname, name, n);
        }
    }
    Ok(None)
}

fn read_scalar_field(g: &Group, path: &Path, gname: &str, name: &str, rows: &Rows) -> Result<Option<Vec<f64>>> {
    let Ok(ds) = g.dataset(name) else {
        return Ok(None);
    };
    let n = rows.total;
    let shape = ds.shape();
    if shape != [n] {
        return Err(SimError::input(
            path,
            format!("/{gname}/{name}: expected shape ({n},) from the header's particle count, found {shape:?}"),
        ));
    }
    let v: Vec<f64> = read_rows(&ds, rows, false)
        .map_err(|e| SimError::input(path, format!("/{gname}/{name}: cannot read as floating point: {e}")))?;
    check_finite(path, gname, name, &v, rows.read.start)?;
    Ok(Some(v))
}

fn read_ids(g: &Group, path: &Path, gname: &str, rows: &Rows) -> Result<Option<Vec<u64>>> {
    let Ok(ds) = g.dataset("ParticleIDs") else {
        return Ok(None);
    };
    let n = rows.total;
    let shape = ds.shape();
    if shape != [n] {
        return Err(SimError::input(path, format!("/{gname}/ParticleIDs: expected shape ({n},), found {shape:?}")));
    }
    let bad = |e: hdf5::Error| SimError::input(path, format!("/{gname}/ParticleIDs: cannot read as integers: {e}"));
    let dt = ds.dtype().map_err(bad)?;
    if dt.is::<f32>() || dt.is::<f64>() {
        return Err(SimError::input(
            path,
            format!("/{gname}/ParticleIDs: stored as floating point; expected 32- or 64-bit integers"),
        ));
    }
    if dt.is::<i32>() || dt.is::<i64>() {
        let v: Vec<i64> = read_rows(&ds, rows, false).map_err(bad)?;
        if let Some(k) = v.iter().position(|&x| x < 0) {
            let (x, k) = (v[k], k + rows.read.start);
            return Err(SimError::input(path, format!("/{gname}/ParticleIDs[{k}] = {x}: IDs must not be negative")));
        }
        return Ok(Some(v.into_iter().map(|x| x as u64).collect()));
    }
    Ok(Some(read_rows::<u64>(&ds, rows, false).map_err(bad)?))
}

fn check_unique_ids(path: &Path, p: &Particles) -> Result<()> {
    let mut ids = p.all.id.clone();
    ids.sort_unstable();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        return Err(SimError::input(path, format!("ParticleIDs: ID {} appears more than once", w[0])));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gas, dark matter and disk stars with distinct IDs starting at `first_id`.
    fn particles(n: [usize; N_TYPES], first_id: u64) -> Particles {
        let total: usize = n.iter().sum();
        let mut all = Common::with_len(total);
        for (k, (x, id)) in all.pos.iter_mut().zip(&mut all.id).enumerate() {
            *x = Vec3::new(k as f64, 0.5 * k as f64, -(k as f64));
            *id = first_id + k as u64;
        }
        let mut gas = Gas::with_len(n[TYPE_GAS]);
        gas.u = (0..n[TYPE_GAS]).map(|k| 1.0 + k as f64).collect();
        gas.h = (0..n[TYPE_GAS]).map(|k| 0.1 + k as f64).collect();
        Particles::with_types(n, all, gas)
    }

    fn write(path: &Path, p: &Particles, files: i32) {
        crate::ic::write_ics(path, p, crate::units::Units::dimensionless(), Vec3::zeros(), false).unwrap();
        let f = File::open_rw(path).unwrap();
        f.group("Header").unwrap().attr("NumFilesPerSnapshot").unwrap().write_scalar(&files).unwrap();
    }

    /// Every rank's part, joined type by type in rank order, is the whole file or set as one
    /// rank reads it, field by field (gas u and h included), for more ranks than some types
    /// have particles too.
    #[test]
    fn the_parts_of_every_rank_make_the_whole() {
        let dir = tempfile::tempdir().unwrap();
        let one = dir.path().join("one.hdf5");
        write(&one, &particles([5, 7, 3, 0, 0, 0], 1), 1);
        let set = [dir.path().join("set.0.hdf5"), dir.path().join("set.1.hdf5")];
        write(&set[0], &particles([2, 4, 0, 0, 0, 0], 1), 2);
        write(&set[1], &particles([3, 1, 3, 0, 0, 0], 100), 2);
        for path in [&one, &set[1]] {
            let whole = read_particles(path).unwrap().particles;
            for ranks in [1, 2, 3, 5] {
                let parts: Vec<Particles> =
                    (0..ranks).map(|r| read_particles_part(path, r, ranks).unwrap().particles).collect();
                let joined = parts.into_iter().fold(Particles::default(), Particles::concat);
                assert_eq!(joined.n_per_type(), whole.n_per_type(), "{ranks} ranks");
                assert_eq!(joined.all.id, whole.all.id, "{ranks} ranks");
                assert_eq!(joined.all.pos, whole.all.pos, "{ranks} ranks");
                assert_eq!(joined.all.mass, whole.all.mass, "{ranks} ranks");
                assert_eq!((&joined.gas.u, &joined.gas.h), (&whole.gas.u, &whole.gas.h), "{ranks} ranks");
            }
        }
        let mine = read_particles_part(&set[0], 1, 2).unwrap();
        assert_eq!(mine.header.n_per_type, [5, 5, 3, 0, 0, 0], "the header counts the whole set");
        assert_eq!(mine.particles.n_per_type(), [3, 3, 2, 0, 0, 0]);
    }
}
