//! HDF5 snapshots in the GADGET-4 / SWIFT layout, readable by yt, pynbody and h5py.
//!
//! Layout: `/Header` (particle counts, MassTable, Time, BoxSize, flags, and `Shift`, the
//! offset added to internal coordinates to put an isolated system inside [0, BoxSize)),
//! `/PartType0` gas and `/PartType1` dark matter with one dataset per field, `/Units` (SWIFT
//! attribute names) and `/Parameters` (GADGET unit names plus every configuration key).
//! Every dataset carries its cgs conversion (GADGET-4's `*_scaling` and `to_cgs`, SWIFT's
//! exponents and conversion factor) and a `Description`. A file is written under a temporary
//! name and renamed, so a crash never leaves a partial file under the final name.

use crate::config::Config;
use crate::error::{Result, SimError};
use crate::io::fields::{Computed, FieldData, Values};
use crate::io::h5::{self, H5Result};
use crate::math::Vec3;
use crate::particles::{Particles, TYPE_GAS};
use crate::units::{Dims, Units};
use hdf5::{File, Group, Location};
use std::path::{Path, PathBuf};

pub use crate::particles::N_TYPES;

/// Everything a snapshot header needs besides the fields.
pub struct SnapshotMeta<'a> {
    /// Simulation time [internal time].
    pub time: f64,
    /// BoxSize written to the header [internal length].
    pub box_size: Vec3,
    /// Offset added to internal coordinates on output [internal length].
    pub shift: Vec3,
    /// Internal units.
    pub units: Units,
    /// Store floats as 64-bit.
    pub double_precision: bool,
    /// The run configuration (written to /Parameters), if any.
    pub config: Option<&'a Config>,
    /// Header flags set by physics modules, e.g. ("Flag_Cooling", 1).
    pub flags: Vec<(&'static str, i32)>,
    /// For one file of a multi-file set (one per MPI rank): the number of files and the
    /// particles per type of the whole set (NumPart_Total); None for a single file.
    pub file_set: Option<(usize, [u64; N_TYPES])>,
}

/// The fields every snapshot has: Coordinates (shifted into the output frame), Velocities (as
/// stored, or `vel(i)` of particle i computed as the dataset is written),
/// Masses, ParticleIDs, gas InternalEnergy, and those computed so far (Potential and
/// Acceleration when `forces_computed`, Density and SmoothingLength once a stage filled them).
pub fn core_fields<'a>(
    p: &'a Particles,
    vel: Option<&'a (dyn Fn(usize) -> Vec3 + Sync)>,
    shift: Vec3,
    forces_computed: bool,
) -> Vec<FieldData<'a>> {
    let mut out = Vec::new();
    for (t, r) in p.type_ranges().into_iter().enumerate() {
        if r.is_empty() {
            continue;
        }
        let f = |name: &str, dims, desc: &str, values| FieldData {
            name: name.into(),
            ptype: t,
            dims,
            description: desc.into(),
            values,
        };
        out.push(f(
            "Coordinates",
            Dims::LENGTH,
            "Position (internal coordinates plus Header/Shift)",
            Values::Shifted(p.all.pos[r.clone()].into(), shift),
        ));
        out.push(f(
            "Velocities",
            Dims::VELOCITY,
            "Velocity (peculiar; synchronised to the snapshot time)",
            match vel {
                Some(f) => Values::Computed(Computed { start: r.start, len: r.len(), f }),
                None => Values::Vec3(p.all.vel[r.clone()].into()),
            },
        ));
        out.push(f("Masses", Dims::MASS, "Particle mass", Values::F64(p.all.mass[r.clone()].into())));
        out.push(f("ParticleIDs", Dims::NONE, "Unique particle identifier", Values::U64(p.all.id[r.clone()].into())));
        if forces_computed {
            out.push(f(
                "Potential",
                Dims::SPECIFIC_ENERGY,
                "Gravitational potential (self-gravity plus external) at the last force computation",
                Values::F64(p.all.pot[r.clone()].into()),
            ));
            out.push(f(
                "Acceleration",
                Dims::ACCELERATION,
                "Total acceleration at the last force computation",
                Values::Vec3(p.all.acc[r.clone()].into()),
            ));
        }
        if t == TYPE_GAS {
            out.push(f(
                "InternalEnergy",
                Dims::SPECIFIC_ENERGY,
                "Specific internal energy u",
                Values::F64(p.gas.u[..].into()),
            ));
            if !p.gas.density.is_empty() {
                out.push(f("Density", Dims::DENSITY, "SPH density", Values::F64(p.gas.density[..].into())));
            }
            if !p.gas.h.is_empty() {
                out.push(f(
                    "SmoothingLength",
                    Dims::LENGTH,
                    "SPH smoothing length (kernel support radius)",
                    Values::F64(p.gas.h[..].into()),
                ));
            }
        }
    }
    out
}

/// Temporary name a file is written under before it is renamed to `path`.
pub fn temp_name(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Write `fields` for particle counts `n_per_type` to `path` (via a temporary file and rename).
pub fn write_snapshot(
    path: &Path,
    n_per_type: [u64; N_TYPES],
    fields: &[FieldData],
    meta: &SnapshotMeta,
) -> Result<()> {
    let tmp = temp_name(path);
    let written = write_file(&tmp, n_per_type, fields, meta);
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(SimError::output(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| SimError::output(path, e))
}

fn write_file(tmp: &Path, n: [u64; N_TYPES], fields: &[FieldData], meta: &SnapshotMeta) -> H5Result<()> {
    let file = File::with_options().with_fcpl(|p| p.obj_track_times(false)).create(tmp)?;
    write_header(&h5::group(&file, "Header")?, n, meta)?;
    write_units(&h5::group(&file, "Units")?, &meta.units)?;
    write_parameters(&h5::group(&file, "Parameters")?, meta)?;
    for (t, &count) in n.iter().enumerate() {
        if count == 0 {
            continue;
        }
        let g = h5::group(&file, &format!("PartType{t}"))?;
        for f in fields.iter().filter(|f| f.ptype == t) {
            write_field(&g, f, &meta.units, meta.double_precision)?;
        }
    }
    file.close()
}

fn write_header(h: &Group, n: [u64; N_TYPES], meta: &SnapshotMeta) -> H5Result<()> {
    let (files, total) = meta.file_set.unwrap_or((1, n));
    let low: Vec<u32> = total.iter().map(|&x| (x & 0xffff_ffff) as u32).collect();
    let high: Vec<u32> = total.iter().map(|&x| (x >> 32) as u32).collect();
    h5::attr_u64s(h, "NumPart_ThisFile", &n)?;
    h5::attr_u32s(h, "NumPart_Total", &low)?;
    h5::attr_u32s(h, "NumPart_Total_HighWord", &high)?;
    h5::attr_f64s(h, "MassTable", &[0.0; N_TYPES])?;
    h5::attr_f64(h, "Time", meta.time)?;
    h5::attr_f64(h, "Redshift", 0.0)?;
    // a cube as GADGET writes it; other boxes as SWIFT does, one side per axis
    let b = meta.box_size;
    if b.x == b.y && b.x == b.z {
        h5::attr_f64(h, "BoxSize", b.x)?;
    } else {
        h5::attr_f64s(h, "BoxSize", &[b.x, b.y, b.z])?;
    }
    h5::attr_i32(h, "NumFilesPerSnapshot", files as i32)?;
    h5::attr_f64(h, "Omega0", 0.0)?;
    h5::attr_f64(h, "OmegaLambda", 0.0)?;
    h5::attr_f64(h, "HubbleParam", 1.0)?;
    let mut flags: Vec<(&str, i32)> =
        ["Flag_Sfr", "Flag_Cooling", "Flag_Feedback", "Flag_StellarAge", "Flag_Metals", "Flag_Entropy_ICs"]
            .into_iter()
            .map(|f| (f, 0))
            .collect();
    for &(name, v) in &meta.flags {
        match flags.iter_mut().find(|f| f.0 == name) {
            Some(f) => f.1 = v,
            None => flags.push((name, v)),
        }
    }
    flags.push(("Flag_DoublePrecision", meta.double_precision as i32));
    for (name, v) in flags {
        h5::attr_i32(h, name, v)?;
    }
    // no Header/Code attribute: yt's GADGET frontend reads one as SWIFT's fixed-length bytes
    h5::attr_f64s(h, "Shift", meta.shift.as_slice())
}

fn write_units(g: &Group, u: &Units) -> H5Result<()> {
    h5::attr_f64(g, "Unit length in cgs (U_L)", u.length_cm)?;
    h5::attr_f64(g, "Unit mass in cgs (U_M)", u.mass_g)?;
    h5::attr_f64(g, "Unit time in cgs (U_t)", u.time_s())?;
    h5::attr_f64(g, "Unit current in cgs (U_I)", 1.0)?;
    h5::attr_f64(g, "Unit temperature in cgs (U_T)", 1.0)?;
    // GADGET names too: pynbody reads its units from /Units under these keys
    h5::attr_f64(g, "UnitLength_in_cm", u.length_cm)?;
    h5::attr_f64(g, "UnitMass_in_g", u.mass_g)?;
    h5::attr_f64(g, "UnitVelocity_in_cm_per_s", u.velocity_cm_s)?;
    h5::attr_f64(g, "Gravitational constant in internal units", u.g_internal)
}

fn write_parameters(g: &Group, meta: &SnapshotMeta) -> H5Result<()> {
    h5::attr_f64(g, "UnitLength_in_cm", meta.units.length_cm)?;
    h5::attr_f64(g, "UnitMass_in_g", meta.units.mass_g)?;
    h5::attr_f64(g, "UnitVelocity_in_cm_per_s", meta.units.velocity_cm_s)?;
    h5::attr_i32(g, "ComovingIntegrationOn", 0)?;
    h5::attr_str(g, "galforge_version", env!("CARGO_PKG_VERSION"))?;
    let Some(cfg) = meta.config else {
        return Ok(());
    };
    let text = cfg.to_toml();
    h5::attr_str(g, "galforge_config_toml", &text)?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| hdf5::Error::from(e.to_string()))?;
    for (section, v) in &table {
        let Some(t) = v.as_table() else { continue };
        for (key, value) in t {
            let s = match value {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            h5::attr_str(g, &format!("{section}:{key}"), &s)?;
        }
    }
    Ok(())
}

fn write_field(g: &Group, f: &FieldData, u: &Units, double: bool) -> H5Result<()> {
    let ds = match &f.values {
        Values::F64(v) => h5::dataset_f64(g, &f.name, v, double)?,
        Values::Vec3(v) => h5::dataset_vec3(g, &f.name, v, double)?,
        Values::Shifted(v, shift) => h5::dataset_vec3_shifted(g, &f.name, v, *shift, double)?,
        Values::Computed(c) => h5::dataset_vec3_rows(g, &f.name, c.len, double, |k| (c.f)(c.start + k))?,
        Values::U64(v) => h5::dataset_u64(g, &f.name, v)?,
        Values::Tensor(v) => h5::dataset_rows(g, &f.name, v.len(), double, |k| v[k])?,
    };
    write_unit_attrs(&ds, f.dims, u)?;
    h5::attr_str(&ds, "Description", &f.description)
}

/// GADGET-4 and SWIFT unit attributes of a dataset with dimensions `d`.
fn write_unit_attrs(loc: &Location, d: Dims, u: &Units) -> H5Result<()> {
    let cgs = u.cgs_factor(d);
    h5::attr_f64(loc, "a_scaling", 0.0)?;
    h5::attr_f64(loc, "h_scaling", 0.0)?;
    h5::attr_f64(loc, "length_scaling", d.length as f64)?;
    h5::attr_f64(loc, "mass_scaling", d.mass as f64)?;
    h5::attr_f64(loc, "velocity_scaling", d.velocity as f64)?;
    h5::attr_f64(loc, "to_cgs", cgs)?;
    h5::attr_f64(loc, "Conversion factor to CGS (not including cosmological corrections)", cgs)?;
    h5::attr_f64(loc, "U_L exponent", d.length_exponent_lmt() as f64)?;
    h5::attr_f64(loc, "U_M exponent", d.mass as f64)?;
    h5::attr_f64(loc, "U_t exponent", d.time_exponent() as f64)?;
    h5::attr_f64(loc, "U_I exponent", 0.0)?;
    h5::attr_f64(loc, "U_T exponent", 0.0)?;
    h5::attr_f64(loc, "a-scale exponent", 0.0)?;
    h5::attr_f64(loc, "h-scale exponent", 0.0)
}

/// Counts per GADGET type for `p`.
pub fn counts(p: &Particles) -> [u64; N_TYPES] {
    p.n_per_type().map(|n| n as u64)
}
