//! `galforge info SNAPSHOT`: header, counts, time, units, mass, energies and bounding box.

use crate::error::{Result, SimError};
use crate::io::ics::{is_hdf5, open_hdf5, read_particles};
use crate::math::{ordered_sum, Vec3};
use serde::Serialize;
use std::path::Path;

/// Summary of one snapshot (printed as text or as one JSON object).
#[derive(Debug, Clone, Serialize)]
pub struct SnapshotInfo {
    pub file: String,
    pub time: f64,
    pub box_size: [f64; 3],
    pub shift: [f64; 3],
    pub num_part: [u64; 6],
    pub n_gas: usize,
    pub n_dm: usize,
    pub total_mass: f64,
    pub gas_mass: f64,
    pub dm_mass: f64,
    /// Mass of each GADGET type.
    pub mass_per_type: [f64; 6],
    /// cgs value of the internal length, mass and velocity units (1 where the file has none).
    pub unit_length_cm: f64,
    pub unit_mass_g: f64,
    pub unit_velocity_cm_per_s: f64,
    pub kinetic_energy: f64,
    pub thermal_energy: f64,
    /// Potential energy from the Potential datasets: 1/2 sum m (Phi - Phi_ext) + sum m Phi_ext;
    /// null when the file has no Potential.
    pub potential_energy: Option<f64>,
    /// Bounding box of Coordinates as stored in the file.
    pub bbox_min: [f64; 3],
    pub bbox_max: [f64; 3],
    pub header: Vec<(String, String)>,
}

/// Read `path` and summarise it.
pub fn snapshot_info(path: &Path) -> Result<SnapshotInfo> {
    let loaded = read_particles(path)?;
    // a GADGET binary file has no groups: no potentials, units or attributes to show
    let file = if is_hdf5(path)? { Some(open_hdf5(path)?) } else { None };
    let p = &loaded.particles;
    let h = &loaded.header;
    let m = &p.all.mass;
    let ke = ordered_sum(p.len(), |i| 0.5 * m[i] * p.all.vel[i].norm_squared());
    let te = ordered_sum(p.n_gas, |i| m[i] * p.gas.u[i]);
    let potential_energy = match &file {
        Some(_) => potential_energy(&crate::io::ics::snapshot_files(path)?, m, &p.n_per_type())?,
        None => None,
    };
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for x in &p.all.pos {
        let y = x + h.shift;
        lo = lo.inf(&y);
        hi = hi.sup(&y);
    }
    let unit = |names: &[&str]| -> f64 {
        for n in names {
            let (g, a) = n.split_once('/').unwrap_or(("Units", n));
            let Some(file) = &file else { break };
            if let Ok(v) = file.group(g).and_then(|g| g.attr(a)).and_then(|a| a.read_scalar::<f64>()) {
                return v;
            }
        }
        1.0
    };
    let ul = unit(&["Units/Unit length in cgs (U_L)", "Parameters/UnitLength_in_cm"]);
    let um = unit(&["Units/Unit mass in cgs (U_M)", "Parameters/UnitMass_in_g"]);
    let uv = unit(&["Parameters/UnitVelocity_in_cm_per_s", "Units/UnitVelocity_in_cm_per_s"]);
    Ok(SnapshotInfo {
        file: path.display().to_string(),
        time: h.time,
        box_size: [h.box_size.x, h.box_size.y, h.box_size.z],
        shift: [h.shift.x, h.shift.y, h.shift.z],
        num_part: h.n_per_type,
        n_gas: p.n_gas,
        n_dm: p.n_dm(),
        total_mass: ordered_sum(p.len(), |i| m[i]),
        gas_mass: ordered_sum(p.n_gas, |i| m[i]),
        dm_mass: ordered_sum(p.n_dm(), |i| m[p.n_gas + i]),
        mass_per_type: p.type_ranges().map(|r| ordered_sum(r.len(), |k| m[r.start + k])),
        unit_length_cm: ul,
        unit_mass_g: um,
        unit_velocity_cm_per_s: uv,
        kinetic_energy: ke,
        thermal_energy: te,
        potential_energy,
        bbox_min: [lo.x, lo.y, lo.z],
        bbox_max: [hi.x, hi.y, hi.z],
        header: file.as_ref().map_or_else(|| vec![("format".into(), "GADGET binary".into())], header_attrs),
    })
}

/// The potential energy from the Potential (and ExternalPotential) fields of the snapshot's
/// `files` (one, or a multi-file set: each type's particles in file order, as they are read).
fn potential_energy(files: &[std::path::PathBuf], m: &[f64], n_per_type: &[usize; 6]) -> Result<Option<f64>> {
    let opened: Vec<hdf5::File> = files.iter().map(|f| open_hdf5(f)).collect::<Result<_>>()?;
    let read = |name: &str| -> Result<Option<Vec<f64>>> {
        let mut out = Vec::new();
        for (t, &n) in n_per_type.iter().enumerate() {
            let before = out.len();
            for (file, path) in opened.iter().zip(files) {
                let Ok(group) = file.group(&format!("PartType{t}")) else {
                    continue; // no particles of this type in this file
                };
                let Ok(ds) = group.dataset(name) else {
                    return Ok(None);
                };
                let v: Vec<f64> =
                    ds.read_raw().map_err(|e| SimError::input(path, format!("/PartType{t}/{name}: {e}")))?;
                out.extend(v);
            }
            if out.len() - before != n {
                return Err(SimError::input(
                    &files[0],
                    format!("/PartType{t}/{name}: expected {n} values, found {}", out.len() - before),
                ));
            }
        }
        Ok(Some(out))
    };
    let Some(phi) = read("Potential")? else {
        return Ok(None);
    };
    let ext = read("ExternalPotential")?.unwrap_or_else(|| vec![0.0; m.len()]);
    Ok(Some(ordered_sum(m.len(), |i| 0.5 * m[i] * (phi[i] - ext[i]) + m[i] * ext[i])))
}

fn header_attrs(file: &hdf5::File) -> Vec<(String, String)> {
    let Ok(h) = file.group("Header") else {
        return vec![];
    };
    let mut out = Vec::new();
    for name in h.attr_names().unwrap_or_default() {
        let Ok(a) = h.attr(&name) else { continue };
        let is_int =
            a.dtype().map(|d| d.is::<i32>() || d.is::<i64>() || d.is::<u32>() || d.is::<u64>()).unwrap_or(false);
        let text = if let Some(v) = a.read_raw::<i64>().ok().filter(|_| is_int) {
            if v.len() == 1 {
                format!("{}", v[0])
            } else {
                format!("{v:?}")
            }
        } else if let Ok(v) = a.read_raw::<f64>() {
            if v.len() == 1 {
                format!("{}", v[0])
            } else {
                format!("{v:?}")
            }
        } else if let Ok(s) = crate::io::h5::read_attr_str(&h, &name) {
            s
        } else {
            "?".into()
        };
        out.push((name, text));
    }
    out
}

impl SnapshotInfo {
    /// Human-readable multi-line text.
    pub fn text(&self) -> String {
        let mut s = format!("{}\n", self.file);
        s += &format!("  time            {}\n", self.time);
        s += &format!(
            "  particles       gas {}  dark matter {}  (NumPart {:?})\n",
            self.n_gas, self.n_dm, self.num_part
        );
        s += &format!(
            "  mass            total {:.9e}  gas {:.9e}  dark matter {:.9e}\n",
            self.total_mass, self.gas_mass, self.dm_mass
        );
        for t in 2..6 {
            if self.num_part[t] > 0 {
                let name = crate::particles::TYPE_NAMES[t];
                s += &format!(
                    "  PartType{t}       {} {name} particles, mass {:.9e}\n",
                    self.num_part[t], self.mass_per_type[t]
                );
            }
        }
        s += &format!(
            "  units (cgs)     length {:.6e} cm  mass {:.6e} g  velocity {:.6e} cm/s\n",
            self.unit_length_cm, self.unit_mass_g, self.unit_velocity_cm_per_s
        );
        s += &format!(
            "  energy          kinetic {:.9e}  thermal {:.9e}  potential {}\n",
            self.kinetic_energy,
            self.thermal_energy,
            self.potential_energy.map_or("n/a".to_string(), |v| format!("{v:.9e}"))
        );
        s += &format!("  box             BoxSize {:?}  Shift {:?}\n", self.box_size, self.shift);
        s += &format!("  bounding box    {:?} .. {:?}\n", self.bbox_min, self.bbox_max);
        s += "  header\n";
        for (k, v) in &self.header {
            s += &format!("    {k} = {v}\n");
        }
        s
    }
}
