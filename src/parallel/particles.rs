//! Moving collisionless particles to the ranks that own their Peano-Hilbert segments.
//!
//! A particle travels as one row of f64 values (its type, position, velocity, mass, ID,
//! acceleration, potential, time bin and step start; the integers as their bit patterns, so
//! that 64-bit IDs and ticks cross unchanged). Gas does not travel yet: its SPH state would
//! need ghosts on the other ranks (issue 19, point 4).

use super::comm::Comm;
use super::domain::{decompose, exchange_rows, global_cube};
use crate::error::{Result, SimError};
use crate::math::Vec3;
use crate::particles::reorder::keys_in_cube;
use crate::particles::{Common, Particles, N_TYPES};

/// Values per particle row.
const ROW: usize = 15;

/// This rank's particles of a decomposition of `all` (the same particles on every rank, as
/// read from the initial conditions): each rank takes its slice of the file order, then the
/// particles move to the rank of their segment of the curve, with equal counts per rank.
/// Returns the particles in blocks of type, each block in the order received.
pub fn distribute(comm: &Comm, all: &Particles) -> Result<Particles> {
    if all.n_gas > 0 {
        return Err(SimError::Usage(format!(
            "{} gas particles: gas does not run on several MPI ranks yet (issue 19); run on one rank",
            all.n_gas
        )));
    }
    let (r, size, n) = (comm.rank(), comm.size(), all.len());
    let (a, b) = (n * r / size, n * (r + 1) / size);
    let pos = &all.all.pos[a..b];
    let (lo, side) = global_cube(comm, pos);
    let keys = keys_in_cube(pos, lo, side);
    let dec = decompose(comm, lo, side, &keys, &vec![1.0; pos.len()]);
    let dest: Vec<usize> = keys.iter().map(|&k| dec.rank_of(k)).collect();
    let c = &all.all;
    let rows = exchange_rows(comm, &dest, ROW, |k, buf| {
        let i = a + k;
        buf.push(all.part_type(i) as f64);
        buf.extend_from_slice(c.pos[i].as_slice());
        buf.extend_from_slice(c.vel[i].as_slice());
        buf.push(c.mass[i]);
        buf.push(f64::from_bits(c.id[i]));
        buf.extend_from_slice(c.acc[i].as_slice());
        buf.push(c.pot[i]);
        buf.push(f64::from(c.time_bin[i]));
        buf.push(f64::from_bits(c.ti_begin[i]));
    });
    Ok(from_rows(&rows))
}

/// Particles from received rows, in blocks of type.
fn from_rows(rows: &[f64]) -> Particles {
    let mut by_type: Vec<&[f64]> = rows.chunks_exact(ROW).collect();
    by_type.sort_by_key(|r| r[0] as usize); // stable: the received order within a type
    let mut counts = [0usize; N_TYPES];
    let mut c = Common::default();
    let v3 = |r: &[f64], k: usize| Vec3::new(r[k], r[k + 1], r[k + 2]);
    for r in by_type {
        counts[(r[0] as usize).min(N_TYPES - 1)] += 1;
        c.pos.push(v3(r, 1));
        c.vel.push(v3(r, 4));
        c.mass.push(r[7]);
        c.id.push(r[8].to_bits());
        c.acc.push(v3(r, 9));
        c.pot.push(r[12]);
        c.time_bin.push(r[13] as u8);
        c.ti_begin.push(r[14].to_bits());
    }
    Particles::with_types(counts, c, Default::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_rank_keeps_every_particle_bit_for_bit() {
        let mut c = Common::with_len(5);
        c.id = vec![u64::MAX, 7, 3, 1 << 60, 2];
        c.ti_begin = vec![u64::MAX - 1, 0, 5, 1 << 62, 9];
        c.time_bin = vec![0, 3, 7, 1, 2];
        for (k, x) in c.pos.iter_mut().enumerate() {
            *x = Vec3::new(k as f64, -(k as f64), 0.5);
        }
        let p = Particles::with_types([0, 2, 0, 3, 0, 0], c, Default::default());
        let q = distribute(&Comm::Serial, &p).unwrap();
        assert_eq!(q, p);
    }

    #[test]
    fn gas_is_refused_with_a_clear_message() {
        let p = Particles::new(2, Common::with_len(3), Default::default());
        let e = distribute(&Comm::Serial, &p).unwrap_err().to_string();
        assert!(e.contains("2 gas particles") && e.contains("one rank"), "{e}");
    }
}
