//! Particle storage: struct of arrays, gas first.
//!
//! Gas particles occupy indices `0..n_gas` of the common arrays and dark matter the rest
//! (GADGET's convention), so hydro loops zip over the first `n_gas` entries and gravity loops
//! cover everything. Arrays are grouped by what writes them: `Common` for every particle,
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

/// All particles of this process.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    /// Number of gas particles; they come first.
    pub n_gas: usize,
    /// Arrays every particle has.
    pub all: Common,
    /// Gas-only arrays, each of length `n_gas`.
    pub gas: Gas,
}

impl Particles {
    /// Total number of particles.
    pub fn len(&self) -> usize {
        self.all.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of dark-matter particles.
    pub fn n_dm(&self) -> usize {
        self.len() - self.n_gas
    }

    /// GADGET particle type of particle `i`.
    pub fn part_type(&self, i: usize) -> usize {
        if i < self.n_gas {
            TYPE_GAS
        } else {
            TYPE_DM
        }
    }

    /// Index range of particles of GADGET type `ptype`.
    pub fn type_range(&self, ptype: usize) -> std::ops::Range<usize> {
        match ptype {
            TYPE_GAS => 0..self.n_gas,
            TYPE_DM => self.n_gas..self.len(),
            _ => 0..0,
        }
    }

    /// Verify that every array has the length it must have.
    pub fn check_lengths(&self) -> Result<(), String> {
        self.all.check_lengths()?;
        self.gas.check_lengths(self.n_gas)?;
        if self.n_gas > self.len() {
            return Err(format!("n_gas = {} exceeds the {} particles", self.n_gas, self.len()));
        }
        Ok(())
    }

    /// Reorder every array so that new index k holds old particle `perm[k]`. `perm` must map
    /// gas onto gas (`perm[k] < n_gas` exactly when `k < n_gas`).
    pub fn permute(&mut self, perm: &[usize]) {
        debug_assert!(reorder::is_type_preserving(perm, self.n_gas));
        self.all.permute(perm);
        self.gas.permute(&perm[..self.n_gas]);
    }

    /// Append particles of `other` (gas merged before dark matter).
    pub fn concat(mut self, other: Particles) -> Particles {
        // no copy when one side is empty (the common dark-matter-only or gas-only input)
        if other.is_empty() {
            return self;
        }
        if self.is_empty() {
            return other;
        }
        let gas_a = self.type_range(TYPE_GAS);
        let gas_b = other.type_range(TYPE_GAS);
        let dm_a = self.type_range(TYPE_DM);
        let dm_b = other.type_range(TYPE_DM);
        let mut out = Common::default();
        out.extend_from(&self.all, gas_a);
        out.extend_from(&other.all, gas_b);
        out.extend_from(&self.all, dm_a);
        out.extend_from(&other.all, dm_b);
        self.gas.extend(&other.gas);
        Particles { n_gas: self.n_gas + other.n_gas, all: out, gas: self.gas }
    }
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
pub fn permute_vec<T: Clone>(v: &mut Vec<T>, perm: &[usize]) {
    if v.is_empty() {
        return;
    }
    let old = std::mem::take(v);
    *v = perm.iter().map(|&p| old[p].clone()).collect();
}
