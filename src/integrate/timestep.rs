//! From votes to time bins.

use super::timeline::Timeline;
use crate::error::{Result, SimError};
use crate::particles::Particles;
use crate::pipeline::DtVotes;

/// Summary of the bins chosen this step, for the log.
#[derive(Debug, Clone, Default)]
pub struct BinReport {
    /// Smallest requested dt among the active particles and its reason.
    pub min_dt: f64,
    pub min_reason: &'static str,
    /// Counts of active particles per limiting reason.
    pub by_reason: Vec<(&'static str, usize)>,
}

/// Put each active particle in the bin of its smallest vote. A particle may move to a smaller
/// bin at any sync point, but to a larger bin only where the current tick is divisible by the
/// new step, so that bins keep nesting (GADGET-2, Springel 2005, sec. 4).
pub fn assign_bins(
    p: &mut Particles,
    active: &[usize],
    votes: &DtVotes,
    tl: &Timeline,
    ti: u64,
    dt_min: f64,
) -> Result<BinReport> {
    let mut rep = BinReport { min_dt: f64::INFINITY, min_reason: "dt_max", by_reason: vec![] };
    for (k, &i) in active.iter().enumerate() {
        let (dt, reason) = (votes.dt[k], votes.reason_of(k));
        if dt < rep.min_dt {
            rep.min_dt = dt;
            rep.min_reason = reason;
        }
        match rep.by_reason.iter_mut().find(|e| e.0 == reason) {
            Some(e) => e.1 += 1,
            None => rep.by_reason.push((reason, 1)),
        }
        let too_small = || {
            SimError::Physics {
            stage: "timestep",
            msg: format!(
                "particle ID {} needs dt = {dt:.3e} (limited by {reason}), below time.dt_min = {dt_min:.3e} or one tick ({:.3e})",
                p.all.id[i], tl.tick
            ),
        }
        };
        if !(dt >= dt_min) {
            return Err(too_small());
        }
        let mut b = tl.bin_for_dt(dt).ok_or_else(too_small)?;
        let old = p.all.time_bin[i];
        while b > old && ti % Timeline::ticks_of_bin(b) != 0 {
            b -= 1;
        }
        p.all.time_bin[i] = b;
        p.all.ti_begin[i] = ti;
    }
    Ok(rep)
}
