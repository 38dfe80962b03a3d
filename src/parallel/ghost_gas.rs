//! SPH across MPI ranks (issue 19, point 4): the gas of the other ranks that this rank's SPH
//! targets read, as ghost rows after its own gas.
//!
//! On several ranks each SPH loop (the density solve, the force loop, the limiter's search)
//! runs over an *extended* gas set: the part of this rank's gas its targets can reach (the
//! targets included) followed by ghosts, copies of other ranks' gas particles. Every rank
//! publishes where its targets are (`tree::ghosts::GasDomain`: one box per cover node of its
//! tree that holds targets, with their largest search radius); every rank, itself included,
//! finds its gas within reach of those boxes (for the force loop also the gas whose own kernel
//! reaches them), which alone needs predicting to the current tick (`GhostPlan::needed`), and
//! sends one row per ghost with what a loop reads of a neighbour. A step's cost so follows its
//! targets, not the rank's gas. The
//! loops are the serial ones over a tree of the extended set, so a target finds every
//! neighbour it would find on one rank (the GADGET-2 scheme of exporting particles near the
//! domain boundaries, Springel 2005, MNRAS 364, 1105, sec. 4, in its gather form: the ghosts
//! come to the targets and every rank writes only its own particles). What a loop finds out
//! about a ghost (the limiter's wake-ups) goes back to its owner (`to_owners`).

use super::Comm;
use crate::math::Vec3;
use crate::tree::ghosts::GasDomain;
use crate::tree::Tree;

/// What a ghost row carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fields {
    /// The force loop's inputs (density, h, pressures, grad-h factor, u, sound speed,
    /// viscosity coefficient, time bin, active flag) besides the density solve's (position,
    /// velocity, mass, previous div v).
    pub force: bool,
    /// ASPH shapes (the density solve reads its targets' kernels, the force loop every
    /// neighbour's).
    pub asph: bool,
}

impl Fields {
    /// Values per row.
    pub fn width(self) -> usize {
        8 + if self.force { 10 } else { 0 } + if self.asph { 8 } else { 0 }
    }
}

/// What an SPH loop reads of one gas particle as a neighbour, at the current tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GasRow {
    pub pos: Vec3,
    pub vel: Vec3,
    pub mass: f64,
    /// div v of the last density solve (the Cullen-Dehnen R_i reads its sign).
    pub div_v: f64,
    pub rho: f64,
    pub h: f64,
    pub pressure: f64,
    pub gas_pressure: f64,
    pub f_gradh: f64,
    pub u: f64,
    pub sound_speed: f64,
    pub visc_alpha: f64,
    pub time_bin: u8,
    pub active: bool,
    /// ASPH shape components (xx, yy, zz, xy, xz, yz) and principal lengths.
    pub shape: [f64; 6],
    pub long: f64,
    pub short: f64,
}

impl GasRow {
    /// This row with particle i's ASPH shape of `shapes` (unchanged without shapes).
    pub fn with_shape(mut self, shapes: Option<&crate::kernel::tensor::Shapes>, i: usize) -> Self {
        if let Some(sh) = shapes {
            (self.shape, self.long, self.short) = (sh.c.map(|c| c[i]), sh.long[i], sh.short[i]);
        }
        self
    }

    fn pack(&self, fields: Fields, buf: &mut Vec<f64>) {
        buf.extend_from_slice(self.pos.as_slice());
        buf.extend_from_slice(self.vel.as_slice());
        buf.extend([self.mass, self.div_v]);
        if fields.force {
            buf.extend([self.rho, self.h, self.pressure, self.gas_pressure, self.f_gradh, self.u]);
            buf.extend([self.sound_speed, self.visc_alpha, f64::from(self.time_bin), f64::from(u8::from(self.active))]);
        }
        if fields.asph {
            buf.extend_from_slice(&self.shape);
            buf.extend([self.long, self.short]);
        }
    }

    fn unpack(fields: Fields, v: &[f64]) -> Self {
        let mut r = GasRow {
            pos: Vec3::new(v[0], v[1], v[2]),
            vel: Vec3::new(v[3], v[4], v[5]),
            mass: v[6],
            div_v: v[7],
            ..GasRow::default()
        };
        if fields.force {
            (r.rho, r.h, r.pressure, r.gas_pressure, r.f_gradh, r.u) = (v[8], v[9], v[10], v[11], v[12], v[13]);
            (r.sound_speed, r.visc_alpha, r.time_bin, r.active) = (v[14], v[15], v[16] as u8, v[17] != 0.0);
        }
        if fields.asph {
            let at = if fields.force { 18 } else { 8 };
            r.shape.copy_from_slice(&v[at..at + 6]);
            (r.long, r.short) = (v[at + 6], v[at + 7]);
        }
        r
    }
}

/// The part of this rank's gas a loop reads followed by its ghosts, column by column (the
/// columns `fields` leaves out are empty), with a tree over them all.
///
/// Indices: extended index k < `local.len()` is this rank's gas particle `local[k]`; ghost g
/// (extended index `local.len() + g`) has the *particle index* `n_gas + g`, the form in which
/// the loops' findings about particles (wake-ups, bin caps) are kept until `to_owners`.
#[derive(Debug, Default)]
pub struct ExtendedGas {
    /// Number of this rank's gas particles.
    pub n_gas: usize,
    /// This rank's gas particles in the set, increasing.
    pub local: Vec<u32>,
    /// Owner rank and index there of each ghost.
    pub owner: Vec<(u32, u32)>,
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub mass: Vec<f64>,
    pub div_v: Vec<f64>,
    pub rho: Vec<f64>,
    pub h: Vec<f64>,
    pub pressure: Vec<f64>,
    pub gas_pressure: Vec<f64>,
    pub f_gradh: Vec<f64>,
    pub u: Vec<f64>,
    pub sound_speed: Vec<f64>,
    pub visc_alpha: Vec<f64>,
    pub time_bin: Vec<u8>,
    pub active: Vec<bool>,
    pub shape: [Vec<f64>; 6],
    pub long: Vec<f64>,
    pub short: Vec<f64>,
    /// Tree over every extended particle, its gas kernel radii h long (with `Fields::force`,
    /// for the scatter half of the force loop's search; zero otherwise).
    pub tree: Tree,
}

impl ExtendedGas {
    /// Number of particles, local and ghosts.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    fn push(&mut self, r: &GasRow, fields: Fields) {
        self.pos.push(r.pos);
        self.vel.push(r.vel);
        self.mass.push(r.mass);
        self.div_v.push(r.div_v);
        if fields.force {
            for (col, x) in [
                (&mut self.rho, r.rho),
                (&mut self.h, r.h),
                (&mut self.pressure, r.pressure),
                (&mut self.gas_pressure, r.gas_pressure),
                (&mut self.f_gradh, r.f_gradh),
                (&mut self.u, r.u),
                (&mut self.sound_speed, r.sound_speed),
                (&mut self.visc_alpha, r.visc_alpha),
            ] {
                col.push(x);
            }
            self.time_bin.push(r.time_bin);
            self.active.push(r.active);
        }
        if fields.asph {
            for (col, &x) in self.shape.iter_mut().zip(&r.shape) {
                col.push(x);
            }
            self.long.push(r.long);
            self.short.push(r.short);
        }
    }

    /// Extended index of this rank's gas particle i, if the set holds it.
    pub fn ext_index(&self, i: usize) -> Option<usize> {
        u32::try_from(i).ok().and_then(|i| self.local.binary_search(&i).ok())
    }

    /// The particle index of extended index k (see the type's notes).
    pub fn particle_index(&self, k: usize) -> usize {
        match k.checked_sub(self.local.len()) {
            Some(g) => self.n_gas + g,
            None => self.local[k] as usize,
        }
    }

    /// The extended indices of this rank's gas particles `targets` (which the set holds:
    /// `GhostPlan::new` puts its targets in).
    pub fn ext_indices(&self, targets: &[usize]) -> Vec<usize> {
        targets.iter().map(|&i| self.ext_index(i).expect("a plan's targets are in its set")).collect()
    }
}

/// Which of this rank's gas particles an SPH loop over the targets of every rank reads: those
/// of its own targets' domain and those it sends to each other rank as ghosts.
#[derive(Debug)]
pub struct GhostPlan {
    /// This rank's gas in its own loop, increasing (its targets included).
    own: Vec<u32>,
    /// This rank's gas sent to each rank (empty for itself).
    out: Vec<Vec<u32>>,
    n_gas: usize,
}

impl GhostPlan {
    /// The gas each rank's `domain` reaches in this rank's tree (`Tree::ghosts_for`, with
    /// `scatter` the gas whose kernel reaches it too; the tree's gas kernel radii must then be
    /// current; nearest images in a periodic box of sides `period`); `targets` (this rank's,
    /// inside its `domain`) are in its own set whatever the search finds. Collective: every rank calls it with its own domain (an empty one when it
    /// has no targets), in the same order.
    pub fn new(
        comm: &Comm,
        tree: &Tree,
        (n_gas, period): (usize, Option<Vec3>),
        (targets, domain): (&[usize], &GasDomain),
        scatter: bool,
    ) -> Self {
        let domains = comm.all_gather_f64(&domain.to_f64s());
        let me = comm.rank();
        let out = (0..comm.size())
            .map(|r| match GasDomain::from_f64s(&domains[r]).filter(|_| r != me) {
                Some(other) => tree.ghosts_for(&other, scatter, n_gas, period),
                None => Vec::new(),
            })
            .collect();
        let mut own = tree.ghosts_for(domain, scatter, n_gas, period);
        own.extend(targets.iter().map(|&i| i as u32));
        own.sort_unstable();
        own.dedup();
        GhostPlan { own, out, n_gas }
    }

    /// Every gas particle of this rank the loop reads (its own set and what it sends),
    /// increasing: these must be at the current tick before `exchange`.
    pub fn needed(&self) -> Vec<u32> {
        let mut all: Vec<u32> = self.out.iter().flatten().copied().chain(self.own.iter().copied()).collect();
        all.sort_unstable();
        all.dedup();
        all
    }

    /// The extended set: this rank's own set (`row(i)`) followed by the ghosts every other
    /// rank sends for this rank's domain (their `row(j)`). Collective.
    pub fn exchange(self, comm: &Comm, leaf_size: usize, fields: Fields, row: impl Fn(usize) -> GasRow) -> ExtendedGas {
        let width = fields.width();
        let (mut send, mut counts) = (Vec::new(), vec![0usize; comm.size()]);
        for (r, list) in self.out.iter().enumerate() {
            let start = send.len();
            for &j in list {
                send.push(f64::from(j));
                row(j as usize).pack(fields, &mut send);
            }
            counts[r] = send.len() - start;
        }
        let (received, from) = comm.all_to_all_flat(send, &counts);
        let mut ext = ExtendedGas { n_gas: self.n_gas, ..ExtendedGas::default() };
        for &i in &self.own {
            ext.push(&row(i as usize), fields);
        }
        ext.local = self.own;
        let mut at = 0;
        for (r, &count) in from.iter().enumerate() {
            for v in received[at..at + count].chunks_exact(width + 1) {
                ext.owner.push((r as u32, v[0] as u32));
                ext.push(&GasRow::unpack(fields, &v[1..]), fields);
            }
            at += count;
        }
        ext.tree = ext.build_tree(fields, leaf_size);
        ext
    }
}

impl ExtendedGas {
    fn build_tree(&self, fields: Fields, leaf_size: usize) -> Tree {
        let n = self.len();
        let reach: Vec<f64> = if !fields.force {
            vec![0.0; n]
        } else if fields.asph {
            self.h.iter().zip(&self.long).map(|(h, l)| h * l).collect()
        } else {
            self.h.clone()
        };
        let cube = crate::particles::reorder::bounding_cube(&self.pos);
        Tree::build_in_cube(&self.pos, &self.mass, &vec![0.0; n], &reach, leaf_size, true, cube)
    }

    /// The ASPH shapes of the extended set (with `Fields::asph`).
    pub fn shapes(&self) -> Option<crate::kernel::tensor::Shapes<'_>> {
        let [a, b, c, d, e, f] = &self.shape;
        (self.long.len() == self.len() && !self.is_empty()).then_some(crate::kernel::tensor::Shapes {
            c: [a, b, c, d, e, f],
            long: &self.long,
            short: &self.short,
        })
    }

    /// Send each (particle index, bin) pair of a ghost to the ghost's owner, and return the
    /// pairs every rank sent here as (local gas index, bin), in rank order. Pairs of this
    /// rank's particles are left out. Collective.
    pub fn to_owners(&self, comm: &Comm, pairs: &[(u32, u8)]) -> Vec<(u32, u8)> {
        let mut by_rank: Vec<Vec<f64>> = vec![Vec::new(); comm.size()];
        for &(k, b) in pairs {
            let Some(&(rank, j)) = (k as usize).checked_sub(self.n_gas).and_then(|g| self.owner.get(g)) else {
                continue;
            };
            by_rank[rank as usize].extend([f64::from(j), f64::from(b)]);
        }
        let received = comm.all_to_all_f64(by_rank);
        received.concat().chunks_exact(2).map(|c| (c[0] as u32, c[1] as u8)).collect()
    }
}

/// The cover size of a gas domain's boxes: the tree nodes of at most this many particles
/// (each box searches with its largest member radius, so smaller boxes send fewer ghosts;
/// `tree::ghosts` measured 543 ghosts for 257 needed with 16, 1,300 with 64).
pub const DOMAIN_COVER: usize = 16;

/// The domain of this rank's SPH `targets` (local gas indices) in `tree`, each searching
/// within `reach(i)`.
pub fn domain_of(tree: &Tree, targets: &[usize], reach: impl Fn(usize) -> f64) -> GasDomain {
    let mut slots: Vec<u32> = targets.iter().map(|&i| tree.slot[i]).collect();
    slots.sort_unstable();
    GasDomain::of_slots(tree, DOMAIN_COVER, &slots, |s| reach(tree.order[s as usize] as usize))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row through `pack` and `unpack` is the row, for every choice of fields (the fields
    /// left out come back as their defaults).
    #[test]
    fn rows_survive_packing() {
        let r = GasRow {
            pos: Vec3::new(1.0, -2.0, 3.5),
            vel: Vec3::new(0.1, 0.2, -0.3),
            mass: 2.5,
            div_v: -0.7,
            rho: 11.0,
            h: 0.3,
            pressure: 4.0,
            gas_pressure: 3.0,
            f_gradh: 0.98,
            u: 7.0,
            sound_speed: 1.4,
            visc_alpha: 0.6,
            time_bin: 17,
            active: true,
            shape: [1.2, 0.9, 0.95, 0.1, -0.05, 0.02],
            long: 1.3,
            short: 0.8,
        };
        for (force, asph) in [(false, false), (false, true), (true, false), (true, true)] {
            let fields = Fields { force, asph };
            let mut buf = Vec::new();
            r.pack(fields, &mut buf);
            assert_eq!(buf.len(), fields.width());
            let back = GasRow::unpack(fields, &buf);
            let density = GasRow { pos: r.pos, vel: r.vel, mass: r.mass, div_v: r.div_v, ..GasRow::default() };
            let want = match (force, asph) {
                (false, false) => density,
                (false, true) => GasRow { shape: r.shape, long: r.long, short: r.short, ..density },
                (true, false) => GasRow { shape: [0.0; 6], long: 0.0, short: 0.0, ..r },
                (true, true) => r,
            };
            assert_eq!(back, want, "force {force} asph {asph}");
        }
    }
}
