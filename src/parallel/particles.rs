//! Moving collisionless particles to the ranks that own their Peano-Hilbert segments.
//!
//! A particle travels as one row of f64 values (its type, position, velocity, mass, ID,
//! acceleration, potential, time bin and step start; the integers as their bit patterns, so
//! that 64-bit IDs and ticks cross unchanged). Gas does not travel yet: its SPH state would
//! need ghosts on the other ranks (issue 19, point 4).

use super::comm::Comm;
use super::domain::{decompose, exchange_rows, global_cube, Decomposition};
use crate::error::{Result, SimError};
use crate::math::Vec3;
use crate::particles::reorder::keys_in_cube;
use crate::particles::{Common, Particles, N_TYPES};

/// Values per particle row.
const ROW: usize = 15;

/// This rank's particles of the first decomposition, from `mine`, its part of the initial
/// conditions (`io::ics::read_particles_part`): the particles move to the rank of their
/// segment of the curve, with equal counts per rank. Returns the particles in blocks of type,
/// each block in the order received, and the decomposition. Collective.
pub fn distribute(comm: &Comm, mine: &Particles) -> Result<(Particles, Decomposition)> {
    rebalance(comm, mine, &vec![1.0; mine.len()], &mut [])
}

/// An error on every rank, naming `file`, when an ID occurs twice among every rank's
/// particles `p`: each ID is sent to the rank its hash picks, which looks for repeats among
/// those it gets. Collective.
pub fn check_unique_ids(comm: &Comm, file: &std::path::Path, p: &Particles) -> Result<()> {
    let ranks = comm.size() as u64;
    let mut send = vec![Vec::new(); comm.size()];
    for &id in &p.all.id {
        // Fibonacci hashing spreads consecutive IDs over the ranks
        let r = (id.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32) % ranks;
        send[r as usize].push(f64::from_bits(id));
    }
    let mut ids: Vec<u64> = comm.all_to_all_f64(send).concat().into_iter().map(f64::to_bits).collect();
    ids.sort_unstable();
    let repeat =
        ids.windows(2).find(|w| w[0] == w[1]).map(|w| format!("ParticleIDs: ID {} appears more than once", w[0]));
    match comm.first_message(repeat.as_deref()) {
        Some((_, msg)) => Err(SimError::input(file, msg)),
        None => Ok(()),
    }
}

/// The first decomposition of positions `all_pos` that every rank holds (as `bench gravity`
/// generates them):
/// this rank's slice of them (its first index), the rank each particle of the slice goes to
/// under a decomposition with equal counts, and the decomposition. Collective.
pub fn first_owners(comm: &Comm, all_pos: &[Vec3]) -> (usize, Vec<usize>, Decomposition) {
    let (r, size, n) = (comm.rank(), comm.size(), all_pos.len());
    let (a, b) = (n * r / size, n * (r + 1) / size);
    let dec = decomposition(comm, &all_pos[a..b], &vec![1.0; b - a]);
    (a, owners(&dec, &all_pos[a..b]), dec)
}

/// A new decomposition of every rank's particles `p` weighted by `weights` (the work per
/// particle), and this rank's particles under it, with the per-particle `arrays` of the
/// stages travelling along (each indexed like `p`; they come back indexed like the result).
pub fn rebalance(
    comm: &Comm,
    p: &Particles,
    weights: &[f64],
    arrays: &mut [&mut Vec<f64>],
) -> Result<(Particles, Decomposition)> {
    refuse_gas(comm, p)?;
    let dec = decomposition(comm, &p.all.pos, weights);
    let dest = owners(&dec, &p.all.pos);
    Ok((exchange(comm, p, 0, &dest, arrays), dec))
}

/// Move the particles that have left this rank's segment of `dec` to their owners (with the
/// stages' `arrays`); None, without any exchange, when at most `tolerance` of all particles
/// are outside their segments. Collective.
pub fn migrate(
    comm: &Comm,
    p: &Particles,
    dec: &Decomposition,
    tolerance: f64,
    arrays: &mut [&mut Vec<f64>],
) -> Result<Option<Particles>> {
    refuse_gas(comm, p)?;
    let dest = owners(dec, &p.all.pos);
    let me = comm.rank();
    let mut counts = [dest.iter().filter(|&&r| r != me).count() as u64, dest.len() as u64];
    comm.sum_u64(&mut counts);
    if counts[0] as f64 <= tolerance * counts[1] as f64 {
        return Ok(None);
    }
    Ok(Some(exchange(comm, p, 0, &dest, arrays)))
}

/// The decomposition of every rank's `pos` weighted by `weights`, in the cube around them.
fn decomposition(comm: &Comm, pos: &[Vec3], weights: &[f64]) -> Decomposition {
    let (lo, side) = global_cube(comm, pos);
    let keys = keys_in_cube(pos, lo, side);
    decompose(comm, lo, side, &keys, weights)
}

/// The owner of each position under `dec` (positions outside its cube take the key of the
/// nearest cell on its boundary).
fn owners(dec: &Decomposition, pos: &[Vec3]) -> Vec<usize> {
    keys_in_cube(pos, dec.lo, dec.side).iter().map(|&k| dec.rank_of(k)).collect()
}

/// An error on every rank when any rank holds gas (collective: the ranks may hold different
/// particles, as after a checkpoint read on another number of ranks).
fn refuse_gas(comm: &Comm, p: &Particles) -> Result<()> {
    let mut n_gas = [p.n_gas as u64];
    comm.sum_u64(&mut n_gas);
    if n_gas[0] > 0 {
        return Err(SimError::Usage(format!(
            "{} gas particles: gas does not run on several MPI ranks yet (issue 19); run on one rank",
            n_gas[0]
        )));
    }
    Ok(())
}

/// Send particle `first + k` of `all` to rank `dest[k]`, with `arrays[j][k]` along.
fn exchange(comm: &Comm, all: &Particles, first: usize, dest: &[usize], arrays: &mut [&mut Vec<f64>]) -> Particles {
    let c = &all.all;
    let width = ROW + arrays.len();
    let rows = exchange_rows(comm, dest, width, |k, buf| {
        let i = first + k;
        buf.push(all.part_type(i) as f64);
        buf.extend_from_slice(c.pos[i].as_slice());
        buf.extend_from_slice(c.vel[i].as_slice());
        buf.push(c.mass[i]);
        buf.push(f64::from_bits(c.id[i]));
        buf.extend_from_slice(c.acc[i].as_slice());
        buf.push(c.pot[i]);
        buf.push(f64::from(c.time_bin[i]));
        buf.push(f64::from_bits(c.ti_begin[i]));
        buf.extend(arrays.iter().map(|a| a[k]));
    });
    from_rows(&rows, width, arrays)
}

/// Particles from received rows of `width` values, in blocks of type; the values past the
/// particle's own go to `arrays`, in the particles' new order.
fn from_rows(rows: &[f64], width: usize, arrays: &mut [&mut Vec<f64>]) -> Particles {
    let mut by_type: Vec<&[f64]> = rows.chunks_exact(width).collect();
    by_type.sort_by_key(|r| r[0] as usize); // stable: the received order within a type
    let mut counts = [0usize; N_TYPES];
    let mut c = Common::default();
    let v3 = |r: &[f64], k: usize| Vec3::new(r[k], r[k + 1], r[k + 2]);
    arrays.iter_mut().for_each(|a| a.clear());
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
        for (a, &v) in arrays.iter_mut().zip(&r[ROW..]) {
            a.push(v);
        }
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
        let q = distribute(&Comm::Serial, &p).unwrap().0;
        assert_eq!(q, p);
    }

    #[test]
    fn stage_arrays_travel_with_their_particles() {
        let mut c = Common::with_len(4);
        c.id = vec![10, 11, 12, 13];
        // types 3, 1, 3, 1 in file order would not be blocks: give them as blocks 1, 1, 3, 3
        let p = Particles::with_types([0, 2, 0, 2, 0, 0], c, Default::default());
        let mut a = vec![0.5, 1.5, 2.5, 3.5];
        let (q, dec) = rebalance(&Comm::Serial, &p, &[1.0; 4], &mut [&mut a]).unwrap();
        assert_eq!(q, p);
        assert_eq!(a, vec![0.5, 1.5, 2.5, 3.5]);
        // one rank owns every key: nobody leaves
        assert!(migrate(&Comm::Serial, &q, &dec, 0.0, &mut [&mut a]).unwrap().is_none());
    }

    #[test]
    fn gas_is_refused_with_a_clear_message() {
        let p = Particles::new(2, Common::with_len(3), Default::default());
        let e = distribute(&Comm::Serial, &p).unwrap_err().to_string();
        assert!(e.contains("2 gas particles") && e.contains("one rank"), "{e}");
    }
}
