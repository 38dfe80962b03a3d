//! Cooling tables on disk: the HDF5 layout galforge reads and writes, the primordial table it
//! computes itself (`galforge tables cooling`), and the conversion of the Wiersma et al. (2009)
//! collisional-ionisation-equilibrium data into the same layout.
//!
//! Layout (every array is float64; tables/README.md is the user-facing description):
//! - `log10_temperature` (n_T) [log10 K], strictly increasing;
//! - `log10_hydrogen_density` (n_n) [log10 cm^-3], strictly increasing;
//! - `redshift` (n_z), strictly increasing;
//! - `lambda_net` (n_z, n_n, n_T): Lambda_net / n_H^2 [erg cm^3 s^-1], cooling minus heating;
//! - `electron_abundance` (n_z, n_n, n_T): n_e / n_H;
//! - `mean_molecular_weight` (n_z, n_n, n_T): mu = rho / (m_p n_particles);
//! - cie-metals only: `lambda_metals_solar`, `electron_abundance_solar` and
//!   `mean_molecular_weight_solar` (same shape), the metal-line cooling and the ionisation state
//!   at solar metallicity;
//! - attributes `Model`, `Source`, `Reference`, `Regenerate` (strings) and
//!   `HydrogenMassFraction`.

use super::rates;
use crate::error::{Result, SimError};
use crate::io::h5::{attr_f64, attr_str, read_attr_str};
use hdf5::File;
use std::path::{Path, PathBuf};

/// File name of the primordial CIE table in tables/.
pub const PRIMORDIAL_FILE: &str = "cooling_primordial_cie.hdf5";
/// File name of the Wiersma et al. (2009) CIE table with metals in tables/.
pub const METALS_FILE: &str = "cooling_cie_metals_w09.hdf5";
/// File name of the primordial table in photoionisation equilibrium with the Faucher-Giguère
/// (2020) UV background in tables/.
pub const UVB_FILE: &str = "cooling_primordial_uvb_fg20.hdf5";
/// The Wiersma et al. (2009) source data shipped in tables/sources/.
pub const WIERSMA_SOURCE: &str = "sources/wiersma09_z_collis.hdf5";

/// The per-entry arrays of a table, each of shape (n_z, n_n, n_T) flattened row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct TableFields {
    pub lambda: Vec<f64>,
    pub electron_abundance: Vec<f64>,
    pub mu: Vec<f64>,
}

/// A cooling table as stored on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct CoolingTable {
    /// "primordial-cie" or "cie-metals".
    pub model: String,
    pub source: String,
    pub reference: String,
    pub hydrogen_fraction: f64,
    pub log_t: Vec<f64>,
    pub log_nh: Vec<f64>,
    pub redshift: Vec<f64>,
    /// H + He (metal-free) part.
    pub base: TableFields,
    /// Metal lines and ionisation state at solar metallicity (cie-metals).
    pub solar_metals: Option<TableFields>,
    /// Photoheating per n_H^2 [erg cm^3 s^-1] (primordial-uvb; `base.lambda` is net of it), so
    /// that cooling and heating can each be interpolated in the logarithm.
    pub photoheating: Option<Vec<f64>>,
}

/// The axes of the primordial table. log T runs from 1 to 9 in 0.02 dex, refined to 0.005 dex
/// over 3.8-4.8 where hydrogen ionises (the mean molecular weight halves there, so ln T is far
/// from linear in ln u). log n_H runs from -6 to 3 in 0.2 dex: Compton cooling per n_H^2 scales
/// as 1/n_H, and where it matches the two-body cooling ln Lambda bends in ln n_H. Seven
/// redshifts 0..10 (interpolated in ln(1 + z), in which the Compton term's (1 + z)^4 is linear).
fn primordial_axes() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut log_t: Vec<f64> = (0..140).map(|k| 1.0 + 0.02 * k as f64).collect();
    log_t.extend((0..200).map(|k| 3.8 + 0.005 * k as f64));
    log_t.extend((0..=210).map(|k| 4.8 + 0.02 * k as f64));
    let log_nh = (0..=45).map(|k| -6.0 + 0.2 * k as f64).collect();
    let z = vec![0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0];
    (log_t, log_nh, z)
}

/// Density rows per dex of the committed UV-background table (7.6 MB): Lambda_net between its
/// rows is within 3% of the rates (tests/uvb.rs).
pub const UVB_TABLE_ROWS_PER_DEX: usize = 5;
/// Density rows per dex of the slice a run computes at its redshift: within 1% of the rates.
pub const UVB_SLICE_ROWS_PER_DEX: usize = 10;

/// The axes of the UV-background table: the primordial table's temperatures, log n_H from -7
/// to 2 with `rows_per_dex` rows per dex (photoionisation makes the abundances depend on
/// density), and 15 redshifts 0..10.
fn uvb_axes(rows_per_dex: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (log_t, _, _) = primordial_axes();
    let log_nh = (0..=9 * rows_per_dex).map(|k| -7.0 + k as f64 / rows_per_dex as f64).collect();
    let z = vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
    (log_t, log_nh, z)
}

impl CoolingTable {
    /// Number of entries n_z n_n n_T.
    pub fn len(&self) -> usize {
        self.log_t.len() * self.log_nh.len() * self.redshift.len()
    }

    /// True when an axis is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Flat index of entry (z, n, t).
    pub fn index(&self, iz: usize, inh: usize, it: usize) -> usize {
        (iz * self.log_nh.len() + inh) * self.log_t.len() + it
    }

    /// The primordial H + He table in collisional ionisation equilibrium from the KWH96 rates
    /// (`rates::primordial_cie`), for hydrogen mass fraction `x`.
    pub fn primordial(x: f64) -> Self {
        let (log_t, log_nh, redshift) = primordial_axes();
        let mut f = TableFields { lambda: vec![], electron_abundance: vec![], mu: vec![] };
        for &z in &redshift {
            for &lnh in &log_nh {
                for &lt in &log_t {
                    let (l, ne, mu) = rates::primordial_cie(10f64.powf(lt), 10f64.powf(lnh), z, x);
                    f.lambda.push(l);
                    f.electron_abundance.push(ne);
                    f.mu.push(mu);
                }
            }
        }
        Self {
            model: "primordial-cie".into(),
            source: "computed by galforge from the Katz, Weinberg & Hernquist (1996) Table 1 and 2 rates (Cen 1992): \
                     collisional excitation, collisional ionisation, recombination (with dielectronic He), \
                     free-free and Compton cooling off the CMB; collisional ionisation equilibrium without UV background"
                .into(),
            reference: "Katz, Weinberg & Hernquist 1996, ApJS 105, 19; Cen 1992, ApJS 78, 341".into(),
            hydrogen_fraction: x,
            log_t,
            log_nh,
            redshift,
            base: f,
            solar_metals: None,
            photoheating: None,
        }
    }

    /// The primordial H + He table in photoionisation equilibrium with the UV background
    /// `background` (`rates::primordial_uvb`: the KWH96 rates with the Gamma_gamma terms and
    /// photoheating), for hydrogen mass fraction `x`. Also returns the largest relative
    /// residual of the electron balance over the table.
    pub fn primordial_uvb(x: f64, background: &super::uvb::UvBackground) -> (Self, f64) {
        let z = uvb_axes(UVB_TABLE_ROWS_PER_DEX).2;
        Self::primordial_uvb_at(x, background, z, UVB_TABLE_ROWS_PER_DEX)
    }

    /// `primordial_uvb` at the redshifts `redshift` (increasing) only, with `rows_per_dex`
    /// density rows per dex: a run at a fixed redshift takes its one slice, exact in z, instead
    /// of interpolating the table between its redshifts (the background changes fast through
    /// reionisation).
    pub fn primordial_uvb_at(
        x: f64,
        background: &super::uvb::UvBackground,
        redshift: Vec<f64>,
        rows_per_dex: usize,
    ) -> (Self, f64) {
        use rayon::prelude::*;
        let (log_t, log_nh, _) = uvb_axes(rows_per_dex);
        let mut nodes = Vec::with_capacity(redshift.len() * log_nh.len());
        for &z in &redshift {
            for &lnh in &log_nh {
                nodes.push((z, lnh));
            }
        }
        let rows: Vec<(Vec<[f64; 4]>, f64)> = nodes
            .par_iter()
            .map(|&(z, lnh)| {
                let photo = background.rates_at(z);
                let mut worst = 0.0f64;
                let row = log_t
                    .iter()
                    .map(|&lt| {
                        let (t, n_h) = (10f64.powf(lt), 10f64.powf(lnh));
                        let (n, residual) = rates::photoionisation_equilibrium(t, n_h, x, &photo);
                        worst = worst.max(residual);
                        let heat = rates::photoheating(&n, n_h, &photo);
                        let net = rates::cooling_terms(t, &n, n_h, z).total() - heat;
                        [net, n.e, n.mean_molecular_weight(x), heat]
                    })
                    .collect();
                (row, worst)
            })
            .collect();
        let mut f = TableFields { lambda: vec![], electron_abundance: vec![], mu: vec![] };
        let (mut worst, mut heating) = (0.0f64, vec![]);
        for (row, w) in rows {
            worst = worst.max(w);
            for [l, ne, mu, heat] in row {
                f.lambda.push(l);
                f.electron_abundance.push(ne);
                f.mu.push(mu);
                heating.push(heat);
            }
        }
        let table = Self {
            model: "primordial-uvb".into(),
            source: format!(
                "computed by galforge from the Katz, Weinberg & Hernquist (1996) Table 1 and 2 rates (Cen 1992) in \
                 photoionisation equilibrium (KWH96 eqs. 33-38 with the Gamma_gamma terms) with photoheating, \
                 UV background {}",
                background.name
            ),
            reference: "Katz, Weinberg & Hernquist 1996, ApJS 105, 19; Faucher-Giguere 2020, MNRAS 493, 1614".into(),
            hydrogen_fraction: x,
            log_t,
            log_nh,
            redshift,
            base: f,
            solar_metals: None,
            photoheating: Some(heating),
        };
        (table, worst)
    }

    /// The cie-metals table from the Wiersma, Schaye & Smith (2009) CLOUDY CIE file
    /// `z_collis.hdf5`: the metal-free H + He cooling interpolated to the helium abundance of
    /// hydrogen fraction `x` (linearly in n_He / n_H between the file's bins), and the total
    /// metal-line cooling at solar metallicity. No density or redshift dependence (axes of length 1).
    pub fn wiersma(source: &Path, x: f64) -> Result<Self> {
        let bad = |m: String| SimError::input(source, m);
        let file = File::open(source).map_err(|e| bad(format!("cannot open Wiersma et al. (2009) data: {e}")))?;
        let read = |name: &str| -> Result<Vec<f64>> {
            file.dataset(name).and_then(|d| d.read_raw::<f64>()).map_err(|e| bad(format!("dataset `{name}`: {e}")))
        };
        let t = read("Metal_free/Temperature_bins")?;
        let y_bins = read("Metal_free/Helium_number_ratio_bins")?;
        let (lam, ne, mu) = (
            read("Metal_free/Net_Cooling")?,
            read("Metal_free/Electron_density_over_n_h")?,
            read("Metal_free/Mean_particle_mass")?,
        );
        let n_t = t.len();
        if y_bins.len() < 2 || lam.len() != y_bins.len() * n_t || ne.len() != lam.len() || mu.len() != lam.len() {
            return Err(bad("Metal_free arrays do not have shape (helium bins, temperature bins)".into()));
        }
        let y = rates::helium_per_hydrogen(x);
        let k = y_bins.windows(2).position(|w| y <= w[1]).unwrap_or(y_bins.len() - 2);
        let w = (y - y_bins[k]) / (y_bins[k + 1] - y_bins[k]);
        let blend = |a: &[f64]| -> Vec<f64> {
            (0..n_t).map(|i| (1.0 - w) * a[k * n_t + i] + w * a[(k + 1) * n_t + i]).collect()
        };
        let metals = read("Total_Metals/Net_cooling")?;
        let (ne_sun, mu_sun) = (read("Solar/Electron_density_over_n_h")?, read("Solar/Mean_particle_mass")?);
        if metals.len() != n_t || ne_sun.len() != n_t || mu_sun.len() != n_t {
            return Err(bad("Total_Metals and Solar arrays must have one entry per temperature bin".into()));
        }
        let reference = file
            .dataset("Header/Reference")
            .and_then(|d| d.read_raw::<hdf5::types::FixedAscii<64>>())
            .ok()
            .and_then(|v| v.first().map(|s| s.as_str().to_string()))
            .unwrap_or_else(|| "Wiersma, Schaye & Smith 2009, MNRAS 393, 99".into());
        Ok(Self {
            model: "cie-metals".into(),
            source: format!(
                "Wiersma, Schaye & Smith (2009) CLOUDY collisional ionisation equilibrium tables (z_collis.hdf5): \
                 Metal_free interpolated to n_He/n_H = {y:.6} (X = {x}), Total_Metals at solar metallicity"
            ),
            reference,
            hydrogen_fraction: x,
            log_t: t.iter().map(|v| v.log10()).collect(),
            log_nh: vec![0.0],
            redshift: vec![0.0],
            base: TableFields { lambda: blend(&lam), electron_abundance: blend(&ne), mu: blend(&mu) },
            solar_metals: Some(TableFields { lambda: metals, electron_abundance: ne_sun, mu: mu_sun }),
            photoheating: None,
        })
    }

    /// Write the table to `path` through a temporary file and a rename. The file has no object
    /// timestamps, so the same table always gives the same bytes.
    pub fn write(&self, path: &Path) -> Result<()> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let out = self.write_file(&tmp);
        if let Err(e) = out {
            let _ = std::fs::remove_file(&tmp);
            return Err(SimError::output(path, e));
        }
        std::fs::rename(&tmp, path).map_err(|e| SimError::output(path, e))
    }

    fn write_file(&self, path: &Path) -> hdf5::Result<()> {
        let f = File::with_options().with_fcpl(|p| p.obj_track_times(false)).create(path)?;
        attr_str(&f, "Model", &self.model)?;
        attr_str(&f, "Source", &self.source)?;
        attr_str(&f, "Reference", &self.reference)?;
        attr_str(&f, "Regenerate", "galforge tables cooling --out tables")?;
        attr_f64(&f, "HydrogenMassFraction", self.hydrogen_fraction)?;
        let axis = |name: &str, v: &[f64], units: &str, what: &str| -> hdf5::Result<()> {
            let d = f.new_dataset_builder().obj_track_times(false).with_data(v).create(name)?;
            attr_str(&d, "Units", units)?;
            attr_str(&d, "Description", what)
        };
        axis("log10_temperature", &self.log_t, "log10 K", "temperature axis")?;
        axis("log10_hydrogen_density", &self.log_nh, "log10 cm^-3", "hydrogen number density axis")?;
        axis("redshift", &self.redshift, "", "redshift axis (CMB temperature for Compton cooling)")?;
        let shape = (self.redshift.len(), self.log_nh.len(), self.log_t.len());
        let grid = |name: &str, v: &[f64], units: &str, what: &str| -> hdf5::Result<()> {
            let a = ndarray::ArrayView3::from_shape(shape, v).map_err(|e| hdf5::Error::from(e.to_string()))?;
            let d = f.new_dataset_builder().obj_track_times(false).shuffle().deflate(6).with_data(a).create(name)?;
            attr_str(&d, "Units", units)?;
            attr_str(&d, "Description", what)
        };
        let lam = "Lambda_net / n_H^2 (cooling minus heating), axes (redshift, log n_H, log T)";
        grid("lambda_net", &self.base.lambda, "erg cm^3 s^-1", lam)?;
        grid("electron_abundance", &self.base.electron_abundance, "", "n_e / n_H")?;
        grid("mean_molecular_weight", &self.base.mu, "", "mu = rho / (m_p n_particles)")?;
        if let Some(m) = &self.solar_metals {
            grid("lambda_metals_solar", &m.lambda, "erg cm^3 s^-1", "metal-line Lambda / n_H^2 at solar metallicity")?;
            grid("electron_abundance_solar", &m.electron_abundance, "", "n_e / n_H at solar metallicity")?;
            grid("mean_molecular_weight_solar", &m.mu, "", "mu at solar metallicity")?;
        }
        if let Some(h) = &self.photoheating {
            let what = "photoheating per n_H^2 by the UV background (lambda_net is cooling minus this)";
            grid("photoheating", h, "erg cm^3 s^-1", what)?;
        }
        Ok(())
    }

    /// Read and check a table; every problem is one error line naming the file and the field.
    pub fn read(path: &Path) -> Result<Self> {
        let bad = |m: String| SimError::input(path, m);
        if !path.exists() {
            return Err(bad(
                "cooling table not found (regenerate with `galforge tables cooling --out DIR`, or set cooling.table)"
                    .into(),
            ));
        }
        let f = File::open(path).map_err(|e| bad(format!("not a readable HDF5 cooling table: {e}")))?;
        let attr = |name: &str| read_attr_str(&f, name).map_err(|_| bad(format!("attribute `{name}` missing")));
        let model = attr("Model")?;
        let source = attr("Source")?;
        let reference = attr("Reference")?;
        let hydrogen_fraction = f
            .attr("HydrogenMassFraction")
            .and_then(|a| a.read_scalar::<f64>())
            .map_err(|_| bad("attribute `HydrogenMassFraction` missing".into()))?;
        let read = |name: &str| -> Result<Vec<f64>> {
            f.dataset(name).and_then(|d| d.read_raw::<f64>()).map_err(|_| bad(format!("dataset `{name}` missing")))
        };
        let axis = |name: &str| -> Result<Vec<f64>> {
            let v = read(name)?;
            if v.is_empty() || v.iter().any(|x| !x.is_finite()) || v.windows(2).any(|w| w[1] <= w[0]) {
                return Err(bad(format!("axis `{name}` must be non-empty, finite and strictly increasing")));
            }
            Ok(v)
        };
        let (log_t, log_nh, redshift) =
            (axis("log10_temperature")?, axis("log10_hydrogen_density")?, axis("redshift")?);
        if log_t.len() < 2 {
            return Err(bad("axis `log10_temperature` needs at least 2 entries".into()));
        }
        let n = log_t.len() * log_nh.len() * redshift.len();
        let grid = |name: &str| -> Result<Vec<f64>> {
            let v = read(name)?;
            if v.len() != n {
                return Err(bad(format!(
                    "dataset `{name}` has {} entries, expected (redshift, log n_H, log T) = {} x {} x {}",
                    v.len(),
                    redshift.len(),
                    log_nh.len(),
                    log_t.len()
                )));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(bad(format!("dataset `{name}` entry {k} is not finite")));
            }
            Ok(v)
        };
        let fields = |l: &str, e: &str, m: &str| -> Result<TableFields> {
            let t = TableFields { lambda: grid(l)?, electron_abundance: grid(e)?, mu: grid(m)? };
            if let Some(k) = t.mu.iter().position(|&x| x <= 0.0) {
                return Err(bad(format!("dataset `{m}` entry {k} is not positive")));
            }
            if let Some(k) = t.electron_abundance.iter().position(|&x| x < 0.0) {
                return Err(bad(format!("dataset `{e}` entry {k} is negative")));
            }
            Ok(t)
        };
        let base = fields("lambda_net", "electron_abundance", "mean_molecular_weight")?;
        let solar_metals = if model == "cie-metals" {
            Some(fields("lambda_metals_solar", "electron_abundance_solar", "mean_molecular_weight_solar")?)
        } else {
            None
        };
        let photoheating = if model == "primordial-uvb" {
            let h = grid("photoheating")?;
            if let Some(k) = h.iter().position(|&x| x < 0.0) {
                return Err(bad(format!("dataset `photoheating` entry {k} is negative")));
            }
            Some(h)
        } else {
            None
        };
        Ok(Self {
            model,
            source,
            reference,
            hydrogen_fraction,
            log_t,
            log_nh,
            redshift,
            base,
            solar_metals,
            photoheating,
        })
    }
}

/// Where galforge looks for its tables: $GALFORGE_TABLES, else the tables/ directory of the
/// source tree galforge was built from.
pub fn default_table_dir() -> PathBuf {
    match std::env::var_os("GALFORGE_TABLES") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("tables"),
    }
}

/// Write the three tables into `dir` (`galforge tables cooling`): the primordial CIE one and the
/// UV-background one (from the TREECOOL file `uvb_source`) computed here, and the cie-metals one
/// converted from `wiersma_source`. Returns the paths written and the UV table's largest
/// electron-balance residual.
pub fn write_all(dir: &Path, wiersma_source: &Path, uvb_source: &Path, x: f64) -> Result<(Vec<PathBuf>, f64)> {
    std::fs::create_dir_all(dir).map_err(|e| SimError::output(dir, e))?;
    let primordial = dir.join(PRIMORDIAL_FILE);
    CoolingTable::primordial(x).write(&primordial)?;
    let uvb = dir.join(UVB_FILE);
    let (table, residual) = CoolingTable::primordial_uvb(x, &super::uvb::UvBackground::read(uvb_source)?);
    table.write(&uvb)?;
    let metals = dir.join(METALS_FILE);
    CoolingTable::wiersma(wiersma_source, x)?.write(&metals)?;
    Ok((vec![primordial, uvb, metals], residual))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_tables() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.hdf5");
        let mut t = CoolingTable::primordial(0.76);
        let n_t_full = t.log_t.len();
        // keep the test small: three temperatures, two densities, one redshift
        t.log_t.truncate(3);
        t.log_nh.truncate(2);
        t.redshift.truncate(1);
        let n = t.len();
        let cut = |v: &mut Vec<f64>| {
            let full: Vec<f64> = v.clone();
            v.clear();
            for inh in 0..2 {
                v.extend_from_slice(&full[inh * n_t_full..inh * n_t_full + 3]);
            }
        };
        cut(&mut t.base.lambda);
        cut(&mut t.base.electron_abundance);
        cut(&mut t.base.mu);
        assert_eq!(t.base.lambda.len(), n);
        t.write(&p).unwrap();
        assert_eq!(CoolingTable::read(&p).unwrap(), t);
        let bytes = std::fs::read(&p).unwrap();
        t.write(&p).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "the same table must give the same bytes");
        // missing file, not HDF5, missing dataset
        let e = CoolingTable::read(&dir.path().join("none.hdf5")).unwrap_err().to_string();
        assert!(e.contains("none.hdf5") && e.contains("not found"), "{e}");
        std::fs::write(dir.path().join("text.hdf5"), "not a table").unwrap();
        let e = CoolingTable::read(&dir.path().join("text.hdf5")).unwrap_err().to_string();
        assert!(e.contains("text.hdf5") && e.contains("not a readable HDF5"), "{e}");
        assert!(!e.contains('\n'));
        let mut broken = t.clone();
        broken.log_t = vec![3.0, 2.0, 1.0];
        broken.write(&p).unwrap();
        let e = CoolingTable::read(&p).unwrap_err().to_string();
        assert!(e.contains("log10_temperature") && e.contains("increasing"), "{e}");
    }
}
