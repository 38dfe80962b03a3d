//! Reading GADGET binary initial conditions and snapshots, SnapFormat 1 and 2, as MakeNewDisk,
//! GalIC and GADGET-2 write them.
//!
//! Layout from the User guide for GADGET-2 (V. Springel, 2005; section "Snapshot file format",
//! the structure of the default format with its table of header fields and block order, and
//! "A variant of the default file format" for SnapFormat = 2;
//! <https://wwwmpa.mpa-garching.mpg.de/gadget/users-guide.pdf>):
//! - every block is a Fortran unformatted record: a 4-byte length, the data, the same length;
//! - blocks in order HEAD (256 bytes), POS, VEL (3 values per particle, every type in type
//!   order), ID, MASS (only types with particles whose header mass is 0), then for gas U
//!   (internal energy), RHO and HSML (smoothing length), each optional here;
//! - SnapFormat 2 puts before each block an 8-byte record holding a 4-character label and the
//!   block's length plus 8, so blocks are found by label and unknown ones are skipped.
//!
//! Either byte order is read (told by the first record marker: 256 for HEAD in format 1, 8 in
//! format 2), as are float or double values and 32- or 64-bit IDs (told per block by its length
//! and the header's particle counts). The file carries no units: values are taken in the run's
//! internal units, as for an HDF5 file. Missing optional blocks are defaulted as the HDF5 reader
//! defaults missing datasets, with a note; every problem is one line naming the file and block.
//! In SnapFormat 1 blocks are told apart by position only, so an optional block is recognised
//! when the ones before it are present (HSML after RHO after U), and data after HSML is ignored.
//!
//! Not read: multi-file sets (num_files > 1), a U block holding entropy
//! (flag_entropy_instead_u), 8-byte record markers. Every particle type is read, in type order.
//!
//! `write_gadget_binary` writes SnapFormat 1, little-endian, double-precision values, 64-bit IDs
//! and a MASS block for every particle (header masses 0), then U and, when the gas has them,
//! HSML: the layout this reader reads back bit for bit.

use crate::error::{Result, SimError};
use crate::io::ics::{InputHeader, Loaded};
use crate::io::snapshot::N_TYPES;
use crate::math::Vec3;
use crate::particles::{Common, Gas, Particles, TYPE_GAS};
use std::collections::BTreeMap;
use std::io::{BufReader, Read, Seek};
use std::path::Path;

/// Length of the HEAD block in bytes.
const HEADER_BYTES: usize = 256;
/// Length of a SnapFormat 2 label record in bytes.
const LABEL_BYTES: u32 = 8;
/// Blocks galforge reads, in the order of SnapFormat 1.
const KNOWN_BLOCKS: [&str; 7] = ["POS", "VEL", "ID", "MASS", "U", "RHO", "HSML"];

/// Byte order of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

/// Which GADGET binary variant a file is, as told by its first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Flavour {
    /// SnapFormat 2 (labelled blocks) rather than 1.
    pub labelled: bool,
    /// Byte order of every number in the file.
    pub endian: Endian,
}

impl Endian {
    fn u32(self, b: [u8; 4]) -> u32 {
        match self {
            Endian::Little => u32::from_le_bytes(b),
            Endian::Big => u32::from_be_bytes(b),
        }
    }

    fn u64(self, b: [u8; 8]) -> u64 {
        match self {
            Endian::Little => u64::from_le_bytes(b),
            Endian::Big => u64::from_be_bytes(b),
        }
    }

    fn i32(self, b: [u8; 4]) -> i32 {
        self.u32(b) as i32
    }

    fn f32(self, b: [u8; 4]) -> f32 {
        f32::from_bits(self.u32(b))
    }

    fn f64(self, b: [u8; 8]) -> f64 {
        f64::from_bits(self.u64(b))
    }
}

fn arr4(b: &[u8]) -> [u8; 4] {
    let mut a = [0; 4];
    a.copy_from_slice(&b[..4]);
    a
}

fn arr8(b: &[u8]) -> [u8; 8] {
    let mut a = [0; 8];
    a.copy_from_slice(&b[..8]);
    a
}

/// The GADGET binary variant of a file that starts with `head`, or None when it is not one:
/// format 1 starts with the HEAD record marker 256, format 2 with the label record marker 8
/// followed by "HEAD"; a byte-swapped marker means the other byte order.
pub fn detect(head: &[u8]) -> Option<Flavour> {
    if head.len() < 4 {
        return None;
    }
    let first = arr4(head);
    let is_head_label = head.len() >= 8 && &head[4..8] == b"HEAD";
    for endian in [Endian::Little, Endian::Big] {
        match endian.u32(first) {
            256 => return Some(Flavour { labelled: false, endian }),
            8 if is_head_label => return Some(Flavour { labelled: true, endian }),
            _ => {}
        }
    }
    None
}

/// Sequential reader of the records of one file, with the position kept for truncation checks.
struct Records<'a, R> {
    inner: R,
    path: &'a Path,
    endian: Endian,
    offset: u64,
    len: u64,
}

impl<R: Read> Records<'_, R> {
    fn at_end(&self) -> bool {
        self.offset >= self.len
    }

    fn err(&self, block: &str, msg: impl std::fmt::Display) -> SimError {
        SimError::input(self.path, format!("GADGET binary block {block}: {msg}"))
    }

    fn bytes(&mut self, buf: &mut [u8], block: &str, what: &str) -> Result<()> {
        let left = self.len.saturating_sub(self.offset);
        if (buf.len() as u64) > left {
            return Err(self.err(
                block,
                format!("the file ends {left} bytes into the {} bytes of its {what} (truncated file)", buf.len()),
            ));
        }
        self.inner.read_exact(buf).map_err(|e| self.err(block, format!("cannot read its {what}: {e}")))?;
        self.offset += buf.len() as u64;
        Ok(())
    }

    fn marker(&mut self, block: &str, what: &str) -> Result<u32> {
        let mut b = [0; 4];
        self.bytes(&mut b, block, what)?;
        Ok(self.endian.u32(b))
    }

    /// One Fortran record: leading marker, data, trailing marker equal to the leading one.
    fn record(&mut self, block: &str) -> Result<Vec<u8>> {
        let n = self.marker(block, "record marker")?;
        let left = self.len.saturating_sub(self.offset);
        if u64::from(n) + 4 > left {
            return Err(self.err(
                block,
                format!("record marker says {n} bytes but only {left} bytes are left in the file (truncated file or corrupted marker)"),
            ));
        }
        let mut data = vec![0; n as usize];
        self.bytes(&mut data, block, "data")?;
        let after = self.marker(block, "closing record marker")?;
        if after != n {
            return Err(self.err(block, format!("record marker {n} before and {after} after")));
        }
        Ok(data)
    }

    /// A SnapFormat 2 label record (called `what` in messages): the label and the length it
    /// announces for the next record.
    fn label(&mut self, what: &str) -> Result<(String, u32)> {
        let n = self.marker(what, "record marker")?;
        if n != LABEL_BYTES {
            return Err(
                self.err(what, format!("record marker {n}, expected {LABEL_BYTES} (a SnapFormat 2 label record)"))
            );
        }
        let mut data = [0u8; LABEL_BYTES as usize];
        self.bytes(&mut data, what, "data")?;
        let after = self.marker(what, "closing record marker")?;
        if after != n {
            return Err(self.err(what, format!("record marker {n} before and {after} after")));
        }
        let name = String::from_utf8_lossy(&data[..4]).trim_end_matches([' ', '\0']).to_string();
        Ok((name, self.endian.u32(arr4(&data[4..]))))
    }

    /// A SnapFormat 2 data record whose label record announced `announced` = length + 8.
    fn labelled_record(&mut self, block: &str, announced: u32) -> Result<Vec<u8>> {
        let data = self.record(block)?;
        if u64::from(announced) != data.len() as u64 + u64::from(LABEL_BYTES) {
            return Err(self.err(
                block,
                format!(
                    "its label record announces {announced} bytes (length + 8) but the record holds {}",
                    data.len()
                ),
            ));
        }
        Ok(data)
    }
}

/// The fields of HEAD galforge uses.
#[derive(Debug, Clone, PartialEq)]
struct Head {
    npart: [u64; N_TYPES],
    mass: [f64; N_TYPES],
    time: f64,
    num_files: i32,
    box_size: f64,
    entropy_instead_u: i32,
}

/// Decode the 256-byte HEAD block (field offsets from the documented header layout).
fn parse_head(path: &Path, b: &[u8], e: Endian) -> Result<Head> {
    let bad = |msg: String| SimError::input(path, format!("GADGET binary block HEAD: {msg}"));
    if b.len() != HEADER_BYTES {
        return Err(bad(format!("{} bytes, expected {HEADER_BYTES}", b.len())));
    }
    let mut npart = [0u64; N_TYPES];
    let mut mass = [0.0; N_TYPES];
    for t in 0..N_TYPES {
        let n = e.i32(arr4(&b[4 * t..]));
        if n < 0 {
            return Err(bad(format!("npart[{t}] = {n}: particle counts must not be negative")));
        }
        npart[t] = n as u64;
        mass[t] = e.f64(arr8(&b[24 + 8 * t..]));
        if !(mass[t].is_finite() && mass[t] >= 0.0) {
            return Err(bad(format!("mass[{t}] = {}: must be finite and not negative", mass[t])));
        }
    }
    let head = Head {
        npart,
        mass,
        time: e.f64(arr8(&b[72..])),
        num_files: e.i32(arr4(&b[124..])),
        box_size: e.f64(arr8(&b[128..])),
        entropy_instead_u: e.i32(arr4(&b[192..])),
    };
    for (name, v) in [("time", head.time), ("BoxSize", head.box_size)] {
        if !v.is_finite() {
            return Err(bad(format!("{name} = {v}: must be finite")));
        }
    }
    if head.num_files > 1 {
        return Err(bad(format!(
            "num_files = {}: multi-file binary sets are not supported yet; join the files into one first",
            head.num_files
        )));
    }
    Ok(head)
}

/// Read particles from a GADGET binary file (SnapFormat 1 or 2, either byte order).
pub fn read_particles(path: &Path) -> Result<Loaded> {
    let cannot = |e: std::io::Error| SimError::input(path, format!("cannot read file: {e}"));
    let file = std::fs::File::open(path).map_err(cannot)?;
    let len = file.metadata().map_err(cannot)?.len();
    let mut inner = BufReader::with_capacity(1 << 20, file);
    let mut first = Vec::new();
    inner.by_ref().take(8).read_to_end(&mut first).map_err(cannot)?;
    inner.rewind().map_err(cannot)?;
    let flavour = detect(&first).ok_or_else(|| {
        SimError::input(path, "not a GADGET binary file (first record marker is neither 256 nor 8 followed by HEAD)")
    })?;
    let mut rec = Records { inner, path, endian: flavour.endian, offset: 0, len };
    let mut notes = Vec::new();
    let (head, blocks) =
        if flavour.labelled { read_labelled(&mut rec, &mut notes)? } else { read_positional(&mut rec, &mut notes)? };
    let particles = assemble(path, flavour.endian, &head, &blocks, &mut notes)?;
    let header = InputHeader {
        n_per_type: head.npart,
        mass_table: head.mass,
        time: head.time,
        box_size: Vec3::repeat(head.box_size),
        shift: Vec3::zeros(),
        units: None,
        num_files: 1,
    };
    Ok(Loaded { particles, header, notes })
}

/// Write `p` as a GADGET binary file (SnapFormat 1; see the module notes) with header time
/// `time` and BoxSize `box_size`, via a temporary file renamed to `path`.
pub fn write_gadget_binary(path: &Path, p: &Particles, time: f64, box_size: f64) -> Result<()> {
    let n = p.n_per_type();
    let mut head = vec![0u8; HEADER_BYTES];
    let put = |b: &mut [u8], at: usize, v: &[u8]| b[at..at + v.len()].copy_from_slice(v);
    for (t, &k) in n.iter().enumerate() {
        let k = i32::try_from(k).map_err(|_| {
            SimError::output(path, format!("{k} particles of type {t}: more than a GADGET binary header holds"))
        })?;
        put(&mut head, 4 * t, &k.to_le_bytes());
        put(&mut head, 96 + 4 * t, &(k as u32).to_le_bytes());
    }
    put(&mut head, 72, &time.to_le_bytes());
    put(&mut head, 124, &1i32.to_le_bytes()); // num_files
    put(&mut head, 128, &box_size.to_le_bytes());
    let mut out = Vec::new();
    let mut record = |data: &[u8]| {
        let len = (data.len() as u32).to_le_bytes();
        out.extend_from_slice(&len);
        out.extend_from_slice(data);
        out.extend_from_slice(&len);
    };
    let reals = |v: &mut dyn Iterator<Item = f64>| v.flat_map(f64::to_le_bytes).collect::<Vec<u8>>();
    record(&head);
    record(&reals(&mut p.all.pos.iter().flat_map(|x| [x.x, x.y, x.z])));
    record(&reals(&mut p.all.vel.iter().flat_map(|x| [x.x, x.y, x.z])));
    record(&p.all.id.iter().flat_map(|i| i.to_le_bytes()).collect::<Vec<u8>>());
    record(&reals(&mut p.all.mass.iter().copied()));
    if p.n_gas > 0 {
        record(&reals(&mut p.gas.u.iter().copied()));
        if p.gas.h.len() == p.n_gas {
            // RHO comes before HSML in the block order; an absent density is written as 0
            let rho = if p.gas.density.len() == p.n_gas { p.gas.density.clone() } else { vec![0.0; p.n_gas] };
            record(&reals(&mut rho.into_iter()));
            record(&reals(&mut p.gas.h.iter().copied()));
        }
    }
    let tmp = crate::io::snapshot::temp_name(path);
    std::fs::write(&tmp, &out).map_err(|e| SimError::output(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| SimError::output(path, e))
}

/// Raw data records of the blocks galforge reads, by name.
type Blocks = BTreeMap<&'static str, Vec<u8>>;

/// Check HEAD, the particle types and the file count.
fn checked_head<R: Read>(rec: &Records<'_, R>, data: &[u8]) -> Result<Head> {
    let head = parse_head(rec.path, data, rec.endian)?;
    Ok(head)
}

/// SnapFormat 1: blocks in their documented order; each optional block may be absent only
/// when the file ends before it.
fn read_positional<R: Read>(rec: &mut Records<'_, R>, notes: &mut Vec<String>) -> Result<(Head, Blocks)> {
    let data = rec.record("HEAD")?;
    let head = checked_head(rec, &data)?;
    let needs_mass = (0..N_TYPES).any(|t| head.npart[t] > 0 && head.mass[t] == 0.0);
    let has_gas = head.npart[TYPE_GAS] > 0;
    let order = KNOWN_BLOCKS.iter().filter(|b| match **b {
        "MASS" => needs_mass,
        "U" | "RHO" | "HSML" => has_gas,
        _ => true,
    });
    let mut blocks = Blocks::new();
    let mut last = "HEAD";
    for &name in order {
        if rec.at_end() {
            break;
        }
        blocks.insert(name, rec.record(name)?);
        last = name;
    }
    if !rec.at_end() {
        let left = rec.len - rec.offset;
        notes.push(format!("{}: {left} bytes after GADGET binary block {last} not read", rec.path.display()));
    }
    Ok((head, blocks))
}

/// SnapFormat 2: HEAD first, then blocks found by label; unknown labels are skipped.
fn read_labelled<R: Read>(rec: &mut Records<'_, R>, notes: &mut Vec<String>) -> Result<(Head, Blocks)> {
    let (label, announced) = rec.label("label of HEAD")?;
    if label != "HEAD" {
        return Err(rec.err("HEAD", format!("the first label is {label:?}, expected \"HEAD\"")));
    }
    let data = rec.labelled_record("HEAD", announced)?;
    let head = checked_head(rec, &data)?;
    let mut blocks = Blocks::new();
    let mut skipped = Vec::new();
    let mut last = "HEAD".to_string();
    while !rec.at_end() {
        let (label, announced) = rec.label(&format!("label after {last}"))?;
        let data = rec.labelled_record(&label, announced)?;
        match KNOWN_BLOCKS.iter().find(|k| **k == label) {
            Some(&name) if blocks.contains_key(name) => return Err(rec.err(name, "appears twice")),
            Some(&name) => {
                blocks.insert(name, data);
            }
            None => skipped.push(label.clone()),
        }
        last = label;
    }
    if !skipped.is_empty() {
        notes.push(format!("{}: GADGET binary blocks {} not read", rec.path.display(), skipped.join(", ")));
    }
    Ok((head, blocks))
}

/// Bytes per value of `block` holding `count` values: 4 or 8 (float/double, 32/64-bit IDs).
fn value_size(path: &Path, block: &str, len: usize, count: usize, what: &str) -> Result<usize> {
    if count == 0 && len == 0 {
        return Ok(4);
    }
    match (len, count) {
        (l, c) if c > 0 && l == 4 * c => Ok(4),
        (l, c) if c > 0 && l == 8 * c => Ok(8),
        _ => Err(SimError::input(
            path,
            format!(
                "GADGET binary block {block}: {len} bytes do not match {count} {what} from HEAD npart (expected {} or {} bytes)",
                4 * count,
                8 * count
            ),
        )),
    }
}

/// The `count` floating-point values of `block`, checked finite.
fn floats(path: &Path, e: Endian, block: &str, b: &[u8], count: usize) -> Result<Vec<f64>> {
    let size = value_size(path, block, b.len(), count, "float32 or float64 values")?;
    let v: Vec<f64> = if size == 4 {
        b.chunks_exact(4).map(|c| f64::from(e.f32(arr4(c)))).collect()
    } else {
        b.chunks_exact(8).map(|c| e.f64(arr8(c))).collect()
    };
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(SimError::input(
            path,
            format!("GADGET binary block {block}: entry {k} is {} (values must be finite)", v[k]),
        ));
    }
    Ok(v)
}

fn vec3s(v: &[f64]) -> Vec<Vec3> {
    v.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect()
}

/// The `count` unsigned IDs of block ID, 32- or 64-bit.
fn ids(path: &Path, e: Endian, b: &[u8], count: usize) -> Result<Vec<u64>> {
    let size = value_size(path, "ID", b.len(), count, "32- or 64-bit IDs")?;
    Ok(if size == 4 {
        b.chunks_exact(4).map(|c| u64::from(e.u32(arr4(c)))).collect()
    } else {
        b.chunks_exact(8).map(|c| e.u64(arr8(c))).collect()
    })
}

/// Build galforge's particles (in GADGET's type order, as the blocks hold them) from the blocks.
fn assemble(path: &Path, e: Endian, head: &Head, blocks: &Blocks, notes: &mut Vec<String>) -> Result<Particles> {
    let per_type = head.npart.map(|k| k as usize);
    let (n_gas, n) = (per_type[TYPE_GAS], per_type.iter().sum::<usize>());
    let mut all = Common::with_len(n);
    let pos = blocks.get("POS").ok_or_else(|| SimError::input(path, "GADGET binary block POS: missing"))?;
    all.pos = vec3s(&floats(path, e, "POS", pos, 3 * n)?);
    match blocks.get("VEL") {
        Some(b) => all.vel = vec3s(&floats(path, e, "VEL", b, 3 * n)?),
        None => notes.push(notes_line(path, "VEL", "set to zero")),
    }
    match blocks.get("ID") {
        Some(b) => all.id = ids(path, e, b, n)?,
        None => notes.push(notes_line(path, "ID", "numbered from 1")),
    }
    all.mass = masses(path, e, head, blocks.get("MASS"))?;
    let mut gas = Gas::with_len(n_gas);
    if n_gas > 0 {
        read_gas(path, e, head, blocks, &mut gas, notes)?;
    }
    Ok(Particles::with_types(per_type, all, gas))
}

fn notes_line(path: &Path, block: &str, what: &str) -> String {
    format!("{}: GADGET binary block {block} missing; {what}", path.display())
}

/// Masses from HEAD mass[t] where it is positive, else from block MASS (those types only, in
/// type order).
fn masses(path: &Path, e: Endian, head: &Head, block: Option<&Vec<u8>>) -> Result<Vec<f64>> {
    let per_particle: Vec<usize> = (0..N_TYPES).filter(|&t| head.npart[t] > 0 && head.mass[t] == 0.0).collect();
    let count: usize = per_particle.iter().map(|&t| head.npart[t] as usize).sum();
    let from_block = match block {
        Some(b) => floats(path, e, "MASS", b, count)?,
        None if count == 0 => Vec::new(),
        None => {
            let t = per_particle[0];
            return Err(SimError::input(
                path,
                format!(
                    "GADGET binary block MASS: missing although HEAD mass[{t}] is 0 for {} particles",
                    head.npart[t]
                ),
            ));
        }
    };
    let mut out = Vec::new();
    let mut next = from_block.iter();
    for t in 0..N_TYPES {
        let k = head.npart[t] as usize;
        if head.mass[t] > 0.0 {
            out.extend(std::iter::repeat_n(head.mass[t], k));
        } else {
            out.extend(next.by_ref().take(k));
        }
    }
    if let Some((k, m)) = from_block.iter().enumerate().find(|(_, m)| **m <= 0.0) {
        return Err(SimError::input(
            path,
            format!("GADGET binary block MASS: entry {k} = {m}: masses must be positive"),
        ));
    }
    Ok(out)
}

/// Gas blocks: U (internal energy; zero with a note when absent), RHO and HSML when present.
fn read_gas(
    path: &Path,
    e: Endian,
    head: &Head,
    blocks: &Blocks,
    gas: &mut Gas,
    notes: &mut Vec<String>,
) -> Result<()> {
    let n_gas = head.npart[TYPE_GAS] as usize;
    match blocks.get("U") {
        Some(_) if head.entropy_instead_u != 0 => {
            return Err(SimError::input(
                path,
                format!(
                    "GADGET binary block U: HEAD flag_entropy_instead_u = {} says it holds entropy; galforge reads internal energy",
                    head.entropy_instead_u
                ),
            ));
        }
        Some(b) => {
            let u = floats(path, e, "U", b, n_gas)?;
            if let Some((k, v)) = u.iter().enumerate().find(|(_, v)| **v < 0.0) {
                return Err(SimError::input(
                    path,
                    format!("GADGET binary block U: entry {k} = {v}: must not be negative"),
                ));
            }
            gas.u = u;
        }
        None => notes.push(notes_line(path, "U", "gas internal energy set to zero")),
    }
    if let Some(b) = blocks.get("RHO") {
        let rho = floats(path, e, "RHO", b, n_gas)?;
        // a block of zeros (ICs written before any density, as write_gadget_binary does) is
        // no density: the first density solve computes it
        if rho.iter().any(|&x| x != 0.0) {
            gas.density = rho;
        }
    }
    if let Some(b) = blocks.get("HSML") {
        gas.h = floats(path, e, "HSML", b, n_gas)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_format_and_byte_order_from_the_first_marker() {
        let le1 = 256u32.to_le_bytes();
        let be1 = 256u32.to_be_bytes();
        assert_eq!(detect(&le1), Some(Flavour { labelled: false, endian: Endian::Little }));
        assert_eq!(detect(&be1), Some(Flavour { labelled: false, endian: Endian::Big }));
        let mut le2 = 8u32.to_le_bytes().to_vec();
        le2.extend_from_slice(b"HEAD");
        let mut be2 = 8u32.to_be_bytes().to_vec();
        be2.extend_from_slice(b"HEAD");
        assert_eq!(detect(&le2), Some(Flavour { labelled: true, endian: Endian::Little }));
        assert_eq!(detect(&be2), Some(Flavour { labelled: true, endian: Endian::Big }));
        assert_eq!(detect(&8u32.to_le_bytes()), None, "8 without HEAD");
        assert_eq!(detect(b"this is not HDF5\n"), None);
        assert_eq!(detect(b"ab"), None);
    }

    #[test]
    fn header_fields_at_their_documented_offsets() {
        let mut b = vec![0u8; HEADER_BYTES];
        b[4..8].copy_from_slice(&7i32.to_be_bytes());
        b[32..40].copy_from_slice(&2.5f64.to_be_bytes());
        b[72..80].copy_from_slice(&0.125f64.to_be_bytes());
        b[124..128].copy_from_slice(&1i32.to_be_bytes());
        b[128..136].copy_from_slice(&50.0f64.to_be_bytes());
        let h = parse_head(Path::new("x"), &b, Endian::Big).unwrap();
        assert_eq!(h.npart, [0, 7, 0, 0, 0, 0]);
        assert_eq!(h.mass[1], 2.5);
        assert_eq!((h.time, h.num_files, h.box_size, h.entropy_instead_u), (0.125, 1, 50.0, 0));
        b[124..128].copy_from_slice(&3i32.to_be_bytes());
        let err = parse_head(Path::new("x"), &b, Endian::Big).unwrap_err().to_string();
        assert!(err.contains("HEAD") && err.contains("multi-file"), "{err}");
        b[124..128].copy_from_slice(&1i32.to_be_bytes());
        b[0..4].copy_from_slice(&(-3i32).to_be_bytes());
        let err = parse_head(Path::new("x"), &b, Endian::Big).unwrap_err().to_string();
        assert!(err.contains("npart[0] = -3"), "{err}");
    }

    #[test]
    fn value_size_follows_block_length() {
        let p = Path::new("x");
        assert_eq!(value_size(p, "POS", 120, 30, "v").unwrap(), 4);
        assert_eq!(value_size(p, "POS", 240, 30, "v").unwrap(), 8);
        assert_eq!(value_size(p, "POS", 0, 0, "v").unwrap(), 4);
        let err = value_size(p, "POS", 118, 30, "v").unwrap_err().to_string();
        assert!(err.contains("block POS") && err.contains("120 or 240"), "{err}");
    }
}
