//! Moving particles to the ranks that own their Peano-Hilbert segments.
//!
//! A particle travels as one row of f64 values (its type, position, velocity, mass, ID,
//! acceleration, potential, time bin and step start; the integers as their bit patterns, so
//! that 64-bit IDs and ticks cross unchanged), followed by the stages' per-particle values; a
//! gas particle's row also carries its u, every SPH array the gas of every rank holds, and the
//! stages' per-gas values.

use super::comm::Comm;
use super::domain::{decompose, exchange_rows, global_cube, Decomposition};
use crate::error::{Result, SimError};
use crate::math::Vec3;
use crate::particles::reorder::keys_in_cube;
use crate::particles::{Common, Gas, Particles, N_TYPES};

/// Values per particle row.
const ROW: usize = 15;

/// This rank's particles of the first decomposition, from `mine`, its part of the initial
/// conditions (`io::ics::read_particles_part`): the particles move to the rank of their
/// segment of the curve, with equal counts per rank. Returns the particles in blocks of type,
/// each block in the order received, and the decomposition. Collective.
pub fn distribute(comm: &Comm, mine: &Particles) -> Result<(Particles, Decomposition)> {
    rebalance(comm, mine, &vec![1.0; mine.len()], Luggage::none())
}

/// The stages' arrays that travel with their particles: `all` with one value per particle
/// (indexed like them), `gas` with one per gas particle; they come back indexed like the
/// particles received.
pub struct Luggage<'a, 'b> {
    pub all: &'a mut [&'b mut Vec<f64>],
    pub gas: &'a mut [&'b mut Vec<f64>],
}

impl Luggage<'_, '_> {
    /// No arrays.
    pub fn none() -> Luggage<'static, 'static> {
        Luggage { all: &mut [], gas: &mut [] }
    }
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
/// particle), and this rank's particles under it, with the stages' arrays `luggage`
/// travelling along. Collective.
pub fn rebalance(comm: &Comm, p: &Particles, weights: &[f64], luggage: Luggage) -> Result<(Particles, Decomposition)> {
    let dec = decomposition(comm, &p.all.pos, weights);
    let dest = owners(&dec, &p.all.pos);
    Ok((exchange(comm, p, &dest, luggage), dec))
}

/// Move the particles that have left this rank's segment of `dec` to their owners (with the
/// stages' arrays `luggage`); None, without any exchange, when at most `tolerance` of all
/// particles are outside their segments. Also returns how many particles (of every rank) were
/// outside. Collective.
pub fn migrate(
    comm: &Comm,
    p: &Particles,
    dec: &Decomposition,
    tolerance: f64,
    luggage: Luggage,
) -> Result<(Option<Particles>, u64)> {
    let dest = owners(dec, &p.all.pos);
    let me = comm.rank();
    let mut counts = [dest.iter().filter(|&&r| r != me).count() as u64, dest.len() as u64];
    comm.sum_u64(&mut counts);
    if counts[0] as f64 <= tolerance * counts[1] as f64 {
        return Ok((None, counts[0]));
    }
    Ok((Some(exchange(comm, p, &dest, luggage)), counts[0]))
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

/// Which SPH arrays (of `SPH_ARRAY_NAMES`) travel: those the gas of some rank holds, which
/// every rank with gas must then hold (arrays are all-or-none per run). Collective.
fn travelling_sph_arrays(comm: &Comm, gas: &Gas, n_gas: usize) -> Vec<bool> {
    let mut held: Vec<f64> =
        gas.sph_arrays().iter().map(|a| f64::from(u8::from(n_gas > 0 && a.len() == n_gas))).collect();
    comm.max_f64(&mut held);
    held.iter().map(|&h| h > 0.0).collect()
}

/// Send particle k of `p` to rank `dest[k]`, with the stages' `luggage` along: the gas in one
/// exchange of wider rows, the other particles in another.
fn exchange(comm: &Comm, p: &Particles, dest: &[usize], luggage: Luggage) -> Particles {
    let n_gas = p.n_gas;
    let sph = travelling_sph_arrays(comm, &p.gas, n_gas);
    let (all_arrays, gas_arrays) = (luggage.all, luggage.gas);
    all_arrays.iter_mut().for_each(|a| a.resize(p.len(), 0.0));
    gas_arrays.iter_mut().for_each(|a| a.resize(n_gas, 0.0));
    let sph_arrays = p.gas.sph_arrays();
    let kept: Vec<&Vec<f64>> = sph_arrays.iter().zip(&sph).filter(|(_, &k)| k).map(|(a, _)| *a).collect();
    let base = ROW + all_arrays.len();
    let gas_width = base + 1 + kept.len() + gas_arrays.len();
    let gas_rows = if comm.any(n_gas > 0) {
        exchange_rows(comm, &dest[..n_gas], gas_width, |i, buf| {
            push_row(p, i, all_arrays, buf);
            buf.push(p.gas.u[i]);
            buf.extend(kept.iter().map(|a| a[i]));
            buf.extend(gas_arrays.iter().map(|a| a[i]));
        })
    } else {
        Vec::new()
    };
    let rows = exchange_rows(comm, &dest[n_gas..], base, |k, buf| push_row(p, n_gas + k, all_arrays, buf));
    all_arrays.iter_mut().chain(gas_arrays.iter_mut()).for_each(|a| a.clear());
    let mut gas = from_rows(&gas_rows, gas_width, all_arrays);
    gas.gas = gas_of_rows(&gas_rows, gas_width, base, &sph, gas_arrays);
    gas.concat(from_rows(&rows, base, all_arrays))
}

/// Append particle i's row: its own values, then `arrays[j][i]`.
fn push_row(p: &Particles, i: usize, arrays: &[&mut Vec<f64>], buf: &mut Vec<f64>) {
    let c = &p.all;
    buf.push(p.part_type(i) as f64);
    buf.extend_from_slice(c.pos[i].as_slice());
    buf.extend_from_slice(c.vel[i].as_slice());
    buf.push(c.mass[i]);
    buf.push(f64::from_bits(c.id[i]));
    buf.extend_from_slice(c.acc[i].as_slice());
    buf.push(c.pot[i]);
    buf.push(f64::from(c.time_bin[i]));
    buf.push(f64::from_bits(c.ti_begin[i]));
    buf.extend(arrays.iter().map(|a| a[i]));
}

/// The gas arrays of gas rows of `width` values whose gas part starts at column `at`: u, then
/// the SPH arrays flagged in `sph`, then the stages' per-gas values (appended to `gas_arrays`).
fn gas_of_rows(rows: &[f64], width: usize, at: usize, sph: &[bool], gas_arrays: &mut [&mut Vec<f64>]) -> Gas {
    let column = |k: usize| rows.chunks_exact(width).map(move |r| r[k]);
    let mut g = Gas { u: column(at).collect(), ..Gas::default() };
    let mut k = at + 1;
    for (a, _) in g.sph_arrays_mut().into_iter().zip(sph).filter(|(_, &kept)| kept) {
        *a = column(k).collect();
        k += 1;
    }
    for a in gas_arrays.iter_mut() {
        a.extend(column(k));
        k += 1;
    }
    g
}

/// Particles from received rows of `width` values, in blocks of type; the values past the
/// particle's own are appended to `arrays`, in the particles' new order.
fn from_rows(rows: &[f64], width: usize, arrays: &mut [&mut Vec<f64>]) -> Particles {
    let mut by_type: Vec<&[f64]> = rows.chunks_exact(width).collect();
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
        for (a, &v) in arrays.iter_mut().zip(&r[ROW..]) {
            a.push(v);
        }
    }
    let n_gas = counts[0];
    Particles::with_types(counts, c, Gas::with_len(n_gas))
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
        let (q, dec) = rebalance(&Comm::Serial, &p, &[1.0; 4], Luggage { all: &mut [&mut a], gas: &mut [] }).unwrap();
        assert_eq!(q, p);
        assert_eq!(a, vec![0.5, 1.5, 2.5, 3.5]);
        // one rank owns every key: nobody leaves
        let luggage = Luggage { all: &mut [&mut a], gas: &mut [] };
        assert!(migrate(&Comm::Serial, &q, &dec, 0.0, luggage).unwrap().0.is_none());
    }

    /// Gas travels in its own rows with u, every SPH array it holds (ASPH shapes included)
    /// and the stages' per-gas arrays, the other particles after it, all bit for bit; an
    /// SPH array the gas does not hold stays empty.
    #[test]
    fn gas_travels_with_its_sph_state_and_the_stages_gas_arrays() {
        let (n_gas, n) = (3, 7);
        let mut c = Common::with_len(n);
        c.id = (0..n as u64).map(|k| 1000 + 7 * k).collect();
        for (k, x) in c.pos.iter_mut().enumerate() {
            *x = Vec3::new(0.1 * k as f64, 0.3, -0.2 * k as f64);
        }
        let mut gas = Gas::with_len(n_gas);
        gas.u = vec![1.5, 2.5, 3.5];
        gas.allocate_sph(n_gas);
        for (j, a) in gas.sph_arrays_mut().into_iter().enumerate() {
            a.iter_mut().enumerate().for_each(|(k, x)| *x = (j * 10 + k) as f64 + 0.25);
        }
        gas.shape_ideal.iter_mut().for_each(Vec::clear); // one array the gas does not hold
        let p = Particles::with_types([n_gas, 2, 0, 2, 0, 0], c, gas);
        assert!(p.check_lengths().is_ok());
        let mut all = vec![0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5];
        let mut books = vec![-1.0, -2.0, -3.0];
        let luggage = Luggage { all: &mut [&mut all], gas: &mut [&mut books] };
        let (q, _) = rebalance(&Comm::Serial, &p, &[1.0; 7], luggage).unwrap();
        assert_eq!(q, p);
        assert_eq!(all, vec![0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5]);
        assert_eq!(books, vec![-1.0, -2.0, -3.0]);
        assert!(q.gas.shape_ideal[0].is_empty() && q.gas.has_shapes());
    }
}
