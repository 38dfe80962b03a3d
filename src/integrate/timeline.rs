//! The integer timeline: [t_begin, t_end] divided into 2^TIMELINE_BITS ticks.

use crate::error::{Result, SimError};

/// log2 of the number of ticks spanning the run.
pub const TIMELINE_BITS: u32 = 52;

/// Mapping between integer ticks and time, and the range of allowed bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    /// Start of the run [internal time].
    pub t_begin: f64,
    /// End of the run [internal time].
    pub t_end: f64,
    /// Duration of one tick [internal time].
    pub tick: f64,
    /// Tick of t_end.
    pub ti_end: u64,
    /// Largest bin: 2^max_bin ticks is the largest power of two not above dt_max.
    pub max_bin: u8,
}

impl Timeline {
    /// The timeline of a run from `t_begin` to `t_end` with steps at most `dt_max`.
    pub fn new(t_begin: f64, t_end: f64, dt_max: f64) -> Result<Self> {
        let ti_end = 1u64 << TIMELINE_BITS;
        let tick = (t_end - t_begin) / ti_end as f64;
        if !(tick > 0.0) {
            return Err(SimError::Usage(format!("time.t_end = {t_end} must exceed time.t_begin = {t_begin}")));
        }
        let ratio = dt_max / tick;
        let max_bin = if ratio >= ti_end as f64 { TIMELINE_BITS as u8 } else { ratio.log2().floor().max(0.0) as u8 };
        Ok(Self { t_begin, t_end, tick, ti_end, max_bin })
    }

    /// Time of tick `ti` (exactly t_end at the last tick).
    pub fn time(&self, ti: u64) -> f64 {
        if ti == self.ti_end {
            self.t_end
        } else {
            self.t_begin + ti as f64 * self.tick
        }
    }

    /// Duration of `n` ticks [internal time].
    pub fn span(&self, n: u64) -> f64 {
        n as f64 * self.tick
    }

    /// Step of bin `b` in ticks.
    pub fn ticks_of_bin(b: u8) -> u64 {
        1u64 << b
    }

    /// Step of bin `b` [internal time].
    pub fn dt_of_bin(&self, b: u8) -> f64 {
        self.span(Self::ticks_of_bin(b))
    }

    /// Largest bin whose step does not exceed `dt` (capped at `max_bin`), or None if even one
    /// tick is too long.
    pub fn bin_for_dt(&self, dt: f64) -> Option<u8> {
        let ratio = dt / self.tick;
        if !(ratio >= 1.0) {
            return None;
        }
        let b = ratio.log2().floor() as i64;
        let mut b = b.clamp(0, self.max_bin as i64) as u8;
        // guard the floating-point log against off-by-one
        while b > 0 && self.dt_of_bin(b) > dt {
            b -= 1;
        }
        Some(b)
    }

    /// Nearest tick of time `t`, clamped to the run.
    pub fn tick_of_time(&self, t: f64) -> u64 {
        let x = ((t - self.t_begin) / self.tick).round();
        x.clamp(0.0, self.ti_end as f64) as u64
    }

    /// The next tick after `ti` at which a particle in bin `b` ends a step.
    pub fn next_sync(ti: u64, b: u8) -> u64 {
        let s = Self::ticks_of_bin(b);
        (ti / s + 1) * s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_nest_and_end_exactly() {
        let tl = Timeline::new(0.0, 10.0, 0.1).unwrap();
        assert!(tl.dt_of_bin(tl.max_bin) <= 0.1 && tl.dt_of_bin(tl.max_bin + 1) > 0.1);
        assert_eq!(tl.time(tl.ti_end), 10.0);
        let b = tl.bin_for_dt(0.013).unwrap();
        assert!(tl.dt_of_bin(b) <= 0.013 && tl.dt_of_bin(b + 1) > 0.013);
        assert_eq!(Timeline::next_sync(8, 3), 16);
        assert_eq!(Timeline::next_sync(15, 0), 16);
    }
}
