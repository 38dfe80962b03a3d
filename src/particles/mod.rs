//! Particle storage: struct of arrays, gas first.
//!
//! Gas particles occupy indices `0..n_gas` of the common arrays and the collisionless types
//! follow in GADGET's type order (1 dark matter, 2 disk stars, 3 bulge stars, 4 stars,
//! 5 boundary / black holes), each type one contiguous block, so hydro loops zip over the first
//! `n_gas` entries and gravity loops cover everything. Arrays are grouped by what writes them: `Common` for every particle,
//! `Gas` for gas only. Every operation keeps all lengths equal (`check_lengths`).

pub mod common;
pub mod gas;
pub mod reorder;

pub use common::Common;
pub use gas::Gas;

/// GADGET particle type of gas.
pub const TYPE_GAS: usize = 0;
/// GADGET particle type of (high-resolution) dark matter.
pub const TYPE_DM: usize = 1;
/// GADGET particle type of disk stars (MakeNewDisk, GalIC, DICE).
pub const TYPE_DISK: usize = 2;
/// GADGET particle type of bulge stars.
pub const TYPE_BULGE: usize = 3;
/// Number of GADGET particle types.
pub const N_TYPES: usize = 6;

/// All particles of this process.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    /// Number of gas particles; they come first.
    pub n_gas: usize,
    /// Arrays every particle has.
    pub all: Common,
    /// Gas-only arrays, each of length `n_gas`.
    pub gas: Gas,
    /// Number of particles of the collisionless types 1 to 5, whose blocks follow the gas in
    /// this order.
    pub n_collisionless: [usize; N_TYPES - 1],
}

impl Particles {
    /// `n_gas` gas particles first and every other particle dark matter.
    pub fn new(n_gas: usize, all: Common, gas: Gas) -> Self {
        let n_dm = all.len().saturating_sub(n_gas);
        Self { n_gas, all, gas, n_collisionless: [n_dm, 0, 0, 0, 0] }
    }

    /// Particles with `n_per_type[t]` of each GADGET type t, in blocks of increasing type.
    pub fn with_types(n_per_type: [usize; N_TYPES], all: Common, gas: Gas) -> Self {
        let mut n_collisionless = [0; N_TYPES - 1];
        n_collisionless.copy_from_slice(&n_per_type[1..]);
        Self { n_gas: n_per_type[TYPE_GAS], all, gas, n_collisionless }
    }

    /// Number of particles of each GADGET type.
    pub fn n_per_type(&self) -> [usize; N_TYPES] {
        let mut n = [0; N_TYPES];
        n[TYPE_GAS] = self.n_gas;
        n[1..].copy_from_slice(&self.n_collisionless);
        n
    }

    /// The index ranges of the six types' blocks.
    pub fn type_ranges(&self) -> [std::ops::Range<usize>; N_TYPES] {
        let n = self.n_per_type();
        let mut start = 0;
        std::array::from_fn(|t| {
            let r = start..start + n[t];
            start = r.end;
            r
        })
    }

    /// Total number of particles.
    pub fn len(&self) -> usize {
        self.all.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of dark-matter particles (type 1).
    pub fn n_dm(&self) -> usize {
        self.n_collisionless[0]
    }

    /// GADGET particle type of particle `i`.
    pub fn part_type(&self, i: usize) -> usize {
        let mut end = self.n_gas;
        for (k, &n) in std::iter::once(&0).chain(&self.n_collisionless).enumerate() {
            end += n;
            if i < end {
                return k;
            }
        }
        N_TYPES - 1
    }

    /// The GADGET type of every particle, in index order.
    pub fn part_types(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.len());
        for (t, r) in self.type_ranges().into_iter().enumerate() {
            out.extend(std::iter::repeat_n(t as u8, r.len()));
        }
        out
    }

    /// Index range of particles of GADGET type `ptype` (empty beyond type 5).
    pub fn type_range(&self, ptype: usize) -> std::ops::Range<usize> {
        self.type_ranges().get(ptype).cloned().unwrap_or(0..0)
    }

    /// Verify that every array has the length it must have.
    pub fn check_lengths(&self) -> Result<(), String> {
        self.all.check_lengths()?;
        self.gas.check_lengths(self.n_gas)?;
        let typed: usize = self.n_per_type().iter().sum();
        if typed != self.len() {
            return Err(format!(
                "the particle counts per type {:?} add up to {typed}, not the {} particles",
                self.n_per_type(),
                self.len()
            ));
        }
        Ok(())
    }

    /// Reorder every array so that new index k holds old particle `perm[k]`. `perm` must map
    /// each type's block onto itself.
    pub fn permute(&mut self, perm: &[usize]) {
        debug_assert!(reorder::is_type_preserving(perm, &self.type_ranges()));
        self.all.permute(perm);
        self.gas.permute(&perm[..self.n_gas]);
    }

    /// The particles in `ranges[t]` of each type t's block (indices within the block).
    pub fn slice_types(&self, ranges: &[std::ops::Range<usize>; N_TYPES]) -> Particles {
        let mut all = Common::default();
        for (block, r) in self.type_ranges().into_iter().zip(ranges) {
            all.extend_from(&self.all, block.start + r.start..block.start + r.end);
        }
        let gas = self.gas.slice(ranges[TYPE_GAS].clone());
        Particles::with_types(std::array::from_fn(|t| ranges[t].len()), all, gas)
    }

    /// Append particles of `other`, type by type (gas first).
    pub fn concat(mut self, other: Particles) -> Particles {
        // no copy when one side is empty (the common dark-matter-only or gas-only input)
        if other.is_empty() {
            return self;
        }
        if self.is_empty() {
            return other;
        }
        let (ranges_a, ranges_b) = (self.type_ranges(), other.type_ranges());
        let mut out = Common::default();
        for (a, b) in ranges_a.into_iter().zip(ranges_b) {
            out.extend_from(&self.all, a);
            out.extend_from(&other.all, b);
        }
        let (na, nb) = (self.n_per_type(), other.n_per_type());
        self.gas.extend(&other.gas);
        Particles::with_types(std::array::from_fn(|t| na[t] + nb[t]), out, self.gas)
    }
}

/// Names of the GADGET particle types in log lines.
pub const TYPE_NAMES: [&str; N_TYPES] =
    ["gas", "dark matter", "disk star", "bulge star", "star", "boundary / black hole"];

/// "N gas + M dark matter particles" and the other types present, for log lines.
pub fn describe_counts(n_per_type: &[usize; N_TYPES]) -> String {
    let mut parts: Vec<String> = (0..N_TYPES)
        .filter(|&t| t < 2 || n_per_type[t] > 0)
        .map(|t| format!("{} {}", n_per_type[t], TYPE_NAMES[t]))
        .collect();
    if let Some(last) = parts.last_mut() {
        last.push_str(" particles");
    }
    parts.join(" + ")
}

/// The inverse of a re-sort `perm` (new index k holds old particle `perm[k]`): entry `old`
/// holds the new index of old particle `old`.
pub fn new_indices(perm: &[usize]) -> Vec<usize> {
    let mut new_index = vec![0usize; perm.len()];
    for (k, &old) in perm.iter().enumerate() {
        new_index[old] = k;
    }
    new_index
}

/// Apply permutation `perm` to `v`: new `v[k]` = old `v[perm[k]]`.
pub fn permute_vec<T: Clone + Send + Sync>(v: &mut Vec<T>, perm: &[usize]) {
    use rayon::prelude::*;
    if v.is_empty() {
        return;
    }
    let old = std::mem::take(v);
    *v = perm.par_iter().with_min_len(crate::math::PAR_MIN_LEN).map(|&p| old[p].clone()).collect();
}
