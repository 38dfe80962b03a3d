//! A redshift that changes with time (`cooling.redshift_of_time`) for the UV-background model:
//! z(t) from the config's rows [t, z], linear in t of ln(1 + z) between them and held beyond.
//! The cooling function follows z(t) between slices computed at ln(1 + z) = k SLICE_STEP
//! (each the run's own exact-in-z function at that redshift, `NetCooling`), blended in
//! ln(1 + z) by `NetCooling::between`; it is rebuilt whenever z(t) has moved by more than
//! FOLLOW in ln(1 + z). Slices are computed when first needed (0.1 s each) and the two in use
//! are kept.

use super::net::NetCooling;
use super::table::{CoolingTable, UVB_SLICE_ROWS_PER_DEX};
use super::uvb::UvBackground;

/// Spacing of the precomputed slices in ln(1 + z): halfway between them the blend departs from
/// the exact function by at most 0.6% of the gross rate below z = 2.9 and by up to a few
/// percent where the background's rates jump through helium and hydrogen reionisation
/// (tests/uvb.rs gives the figures).
pub const SLICE_STEP: f64 = 0.01;
/// Resolution in ln(1 + z) of the run's function.
const FOLLOW: f64 = 1e-4;

/// The schedule and its slices.
pub struct RedshiftSchedule {
    /// Rows [t, ln(1 + z)].
    rows: Vec<[f64; 2]>,
    background: UvBackground,
    x: f64,
    gamma: f64,
    t_min_kelvin: f64,
    /// The slices in use: (k, function at ln(1 + z) = k SLICE_STEP).
    slices: Vec<(i64, NetCooling)>,
    /// ln(1 + z) of the function last handed out.
    current: f64,
}

impl RedshiftSchedule {
    /// The schedule of rows [t, z] (checked by the config) for the background `background`.
    pub fn new(rows: &[[f64; 2]], background: UvBackground, x: f64, gamma: f64, t_min_kelvin: f64) -> Self {
        Self {
            rows: rows.iter().map(|&[t, z]| [t, (1.0 + z).ln()]).collect(),
            background,
            x,
            gamma,
            t_min_kelvin,
            slices: vec![],
            current: f64::NAN,
        }
    }

    /// z at time `t` [internal].
    pub fn redshift_at(&self, t: f64) -> f64 {
        self.ln1pz_at(t).exp_m1()
    }

    fn ln1pz_at(&self, t: f64) -> f64 {
        let r = &self.rows;
        let k = r.partition_point(|row| row[0] <= t).saturating_sub(1).min(r.len() - 2);
        let w = ((t - r[k][0]) / (r[k + 1][0] - r[k][0])).clamp(0.0, 1.0);
        r[k][1] + w * (r[k + 1][1] - r[k][1])
    }

    /// Keep the function at ln(1 + z) = k SLICE_STEP, computing it now if it is not kept.
    fn keep_slice(&mut self, k: i64) -> Result<(), String> {
        if self.slices.iter().any(|(j, _)| *j == k) {
            return Ok(());
        }
        let z = (k as f64 * SLICE_STEP).exp_m1().max(0.0);
        let (table, _) = CoolingTable::primordial_uvb_at(self.x, &self.background, vec![z], UVB_SLICE_ROWS_PER_DEX);
        self.slices.push((k, NetCooling::from_table(&table, self.gamma, z, self.t_min_kelvin)?));
        Ok(())
    }

    /// The function at ln(1 + z) = `l`: the blend of the slices around it.
    pub fn function_at_ln1pz(&mut self, l: f64) -> Result<NetCooling, String> {
        let k = (l / SLICE_STEP).floor() as i64;
        let w = l / SLICE_STEP - k as f64;
        self.keep_slice(k)?;
        self.keep_slice(k + 1)?;
        self.slices.retain(|(j, _)| *j == k || *j == k + 1);
        self.current = l;
        let of = |j: i64| self.slices.iter().find(|(i, _)| *i == j).map(|(_, f)| f);
        match (of(k), of(k + 1)) {
            (Some(a), Some(b)) => NetCooling::between(a, b, w, self.t_min_kelvin),
            _ => Err("redshift slice missing".into()),
        }
    }

    /// The function for time `t` [internal] when ln(1 + z(t)), rounded to a multiple of
    /// FOLLOW, differs from the last one's (or none was made yet), None otherwise. The rounding
    /// makes the function a function of t alone, so a run restarted from a checkpoint cools as
    /// the uninterrupted one.
    pub fn update(&mut self, t: f64) -> Result<Option<NetCooling>, String> {
        let l = (self.ln1pz_at(t) / FOLLOW).round() * FOLLOW;
        if l == self.current {
            return Ok(None);
        }
        self.function_at_ln1pz(l).map(Some)
    }
}
