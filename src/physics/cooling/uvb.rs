//! A UV background in the TREECOOL layout that GADGET, GIZMO and AREPO read: one row per
//! redshift with log10(1 + z) and, per atom of the species, the photoionisation rates Gamma_HI,
//! Gamma_HeI, Gamma_HeII [s^-1] and the photoheating rates qdot_HI, qdot_HeI, qdot_HeII
//! [erg s^-1]. Lines starting with `#` are comments. Between rows the rates are interpolated
//! linearly in log10(1 + z) of their logarithms (they span decades); beyond the last row (before
//! the background's start, reionisation) and for rates the file gives as zero they are zero.
//!
//! The default background is Faucher-Giguère (2020, MNRAS 493, 1614) as distributed with GIZMO
//! (tables/sources/TREECOOL_FG20.txt; tables/README.md).

use crate::error::{Result, SimError};
use std::path::Path;

/// File name of the default background in tables/sources/.
pub const FG20_FILE: &str = "sources/TREECOOL_FG20.txt";

/// Photoionisation [s^-1] and photoheating [erg s^-1] rates per atom of each species at one
/// redshift.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhotoRates {
    pub gamma_h0: f64,
    pub gamma_he0: f64,
    pub gamma_hep: f64,
    pub heat_h0: f64,
    pub heat_he0: f64,
    pub heat_hep: f64,
}

impl PhotoRates {
    fn from_array(a: [f64; 6]) -> Self {
        Self { gamma_h0: a[0], gamma_he0: a[1], gamma_hep: a[2], heat_h0: a[3], heat_he0: a[4], heat_hep: a[5] }
    }

    fn to_array(self) -> [f64; 6] {
        [self.gamma_h0, self.gamma_he0, self.gamma_hep, self.heat_h0, self.heat_he0, self.heat_hep]
    }

    /// True when every rate is zero (no background: collisional ionisation equilibrium).
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|&r| r == 0.0)
    }
}

/// A UV background: the rows of a TREECOOL file.
#[derive(Debug, Clone, PartialEq)]
pub struct UvBackground {
    /// log10(1 + z) of each row, strictly increasing.
    log1pz: Vec<f64>,
    rates: Vec<PhotoRates>,
    /// Where it came from (file name), for logs and table attributes.
    pub name: String,
}

impl UvBackground {
    /// Read a TREECOOL file; a malformed line is one error naming the file and the line.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::input(path, format!("cannot read the UV background (TREECOOL) file: {e}")))?;
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        Self::parse(&text, name).map_err(|m| SimError::input(path, m))
    }

    /// Parse TREECOOL text; Err names the line and what was expected.
    pub fn parse(text: &str, name: String) -> std::result::Result<Self, String> {
        let (mut log1pz, mut rates) = (Vec::new(), Vec::new());
        for (k, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let n = k + 1;
            let fields: Vec<&str> = line.split_whitespace().collect();
            if fields.len() != 7 {
                return Err(format!(
                    "line {n}: expected 7 columns (log10(1+z), Gamma_HI, Gamma_HeI, Gamma_HeII, qdot_HI, qdot_HeI, qdot_HeII), found {}",
                    fields.len()
                ));
            }
            let mut v = [0.0; 7];
            for (c, (slot, f)) in v.iter_mut().zip(&fields).enumerate() {
                *slot = f.parse::<f64>().map_err(|_| format!("line {n}, column {}: `{f}` is not a number", c + 1))?;
                if !slot.is_finite() || (c > 0 && *slot < 0.0) {
                    return Err(format!(
                        "line {n}, column {}: {f} must be finite and (for a rate) non-negative",
                        c + 1
                    ));
                }
            }
            if let Some(&last) = log1pz.last() {
                if v[0] <= last {
                    return Err(format!("line {n}: log10(1+z) = {} does not increase (previous row {last})", v[0]));
                }
            } else if v[0] < 0.0 {
                return Err(format!("line {n}: log10(1+z) = {} is negative", v[0]));
            }
            log1pz.push(v[0]);
            rates.push(PhotoRates::from_array([v[1], v[2], v[3], v[4], v[5], v[6]]));
        }
        if log1pz.len() < 2 {
            return Err("a TREECOOL file needs at least two rows of rates".into());
        }
        Ok(Self { log1pz, rates, name })
    }

    /// Redshifts of the rows.
    pub fn redshifts(&self) -> Vec<f64> {
        self.log1pz.iter().map(|&l| 10f64.powf(l) - 1.0).collect()
    }

    /// The rates at redshift `z` (>= 0): interpolated between the rows in log10(1 + z) of the
    /// logarithm of each rate (linearly in the rate itself where one end is zero); zero beyond
    /// the last row; the first row's below it.
    pub fn rates_at(&self, z: f64) -> PhotoRates {
        let l = (1.0 + z.max(0.0)).log10();
        let last = self.log1pz.len() - 1;
        if l > self.log1pz[last] {
            return PhotoRates::default();
        }
        let k = self.log1pz.partition_point(|&v| v <= l).saturating_sub(1).min(last - 1);
        let w = ((l - self.log1pz[k]) / (self.log1pz[k + 1] - self.log1pz[k])).clamp(0.0, 1.0);
        if w == 0.0 {
            return self.rates[k]; // a row's own redshift gives its rates exactly
        }
        let (a, b) = (self.rates[k].to_array(), self.rates[k + 1].to_array());
        let mut out = [0.0; 6];
        for (o, (&x, &y)) in out.iter_mut().zip(a.iter().zip(&b)) {
            *o = if x > 0.0 && y > 0.0 { (x.ln() * (1.0 - w) + y.ln() * w).exp() } else { x * (1.0 - w) + y * w };
        }
        PhotoRates::from_array(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_ROWS: &str = "# comment\n0.0 1e-12 2e-13 3e-15 4e-24 5e-25 6e-26\n0.5 1e-13 0 3e-16 4e-25 5e-26 6e-27\n";

    #[test]
    fn rows_interpolate_in_log_rate_and_vanish_beyond_the_last() {
        let b = UvBackground::parse(TWO_ROWS, "test".into()).unwrap();
        assert_eq!(b.rates_at(0.0).gamma_h0, 1e-12);
        // halfway in log10(1 + z): the geometric mean of the two rows
        let z_mid = 10f64.powf(0.25) - 1.0;
        let r = b.rates_at(z_mid);
        assert!((r.gamma_h0 / (1e-12f64 * 1e-13).sqrt() - 1.0).abs() < 1e-12, "{}", r.gamma_h0);
        // a zero end: linear in the rate
        assert!((r.gamma_he0 / 1e-13 - 1.0).abs() < 1e-12, "{}", r.gamma_he0);
        assert!(b.rates_at(10f64.powf(0.6) - 1.0).is_zero());
    }

    #[test]
    fn malformed_lines_are_named() {
        let cases = [
            ("0.0 1 2 3\n0.1 1 2 3 4 5 6\n", "line 1: expected 7 columns"),
            ("0.0 1 2 3 4 5 6\n0.1 1 x 3 4 5 6\n", "line 2, column 3: `x` is not a number"),
            ("0.0 1 2 3 4 5 6\n0.0 1 2 3 4 5 6\n", "line 2: log10(1+z) = 0 does not increase"),
            ("0.0 1 2 3 4 5 6\n0.1 1 -2 3 4 5 6\n", "line 2, column 3"),
            ("0.0 1 2 3 4 5 6\n", "at least two rows"),
        ];
        for (text, want) in cases {
            let e = UvBackground::parse(text, "t".into()).unwrap_err();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
            assert!(!e.contains('\n'));
        }
    }

    /// The shipped Faucher-Giguère (2020) file: its z = 0 row as its README states.
    #[test]
    fn fg20_file_reads() {
        let path = crate::physics::cooling::table::default_table_dir().join(FG20_FILE);
        let b = UvBackground::read(&path).unwrap();
        assert_eq!(b.rates_at(0.0).gamma_h0, 3.62e-14);
        assert!(b.redshifts().len() > 100);
    }
}
