//! Arrays every particle has, gas and dark matter alike.

use super::permute_vec;
use crate::math::Vec3;

/// Arrays of every particle (index i is the same particle in each).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Common {
    /// Position [internal length].
    pub pos: Vec<Vec3>,
    /// Velocity [internal velocity]; between a particle's kicks this is the half-step velocity.
    pub vel: Vec<Vec3>,
    /// Mass [internal mass].
    pub mass: Vec<f64>,
    /// Unique particle ID.
    pub id: Vec<u64>,
    /// Total acceleration from the last force computation [internal acceleration].
    pub acc: Vec<Vec3>,
    /// Total gravitational potential (self-gravity plus external) from the last force
    /// computation [internal velocity^2].
    pub pot: Vec<f64>,
    /// Time bin: the step is 2^bin ticks of the integer timeline.
    pub time_bin: Vec<u8>,
    /// Integer time at which the particle's current step began.
    pub ti_begin: Vec<u64>,
}

impl Common {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Make `n` particles with zero kinematics and unit mass.
    pub fn with_len(n: usize) -> Self {
        Self {
            pos: vec![Vec3::zeros(); n],
            vel: vec![Vec3::zeros(); n],
            mass: vec![1.0; n],
            id: (1..=n as u64).collect(),
            acc: vec![Vec3::zeros(); n],
            pot: vec![0.0; n],
            time_bin: vec![0; n],
            ti_begin: vec![0; n],
        }
    }

    pub(crate) fn check_lengths(&self) -> Result<(), String> {
        let n = self.len();
        let lens = [
            ("vel", self.vel.len()),
            ("mass", self.mass.len()),
            ("id", self.id.len()),
            ("acc", self.acc.len()),
            ("pot", self.pot.len()),
            ("time_bin", self.time_bin.len()),
            ("ti_begin", self.ti_begin.len()),
        ];
        for (name, len) in lens {
            if len != n {
                return Err(format!("common array `{name}` has {len} entries, positions {n}"));
            }
        }
        Ok(())
    }

    pub(crate) fn permute(&mut self, perm: &[usize]) {
        permute_vec(&mut self.pos, perm);
        permute_vec(&mut self.vel, perm);
        permute_vec(&mut self.mass, perm);
        permute_vec(&mut self.id, perm);
        permute_vec(&mut self.acc, perm);
        permute_vec(&mut self.pot, perm);
        permute_vec(&mut self.time_bin, perm);
        permute_vec(&mut self.ti_begin, perm);
    }

    pub(crate) fn extend_from(&mut self, o: &Common, r: std::ops::Range<usize>) {
        self.pos.extend_from_slice(&o.pos[r.clone()]);
        self.vel.extend_from_slice(&o.vel[r.clone()]);
        self.mass.extend_from_slice(&o.mass[r.clone()]);
        self.id.extend_from_slice(&o.id[r.clone()]);
        self.acc.extend_from_slice(&o.acc[r.clone()]);
        self.pot.extend_from_slice(&o.pot[r.clone()]);
        self.time_bin.extend_from_slice(&o.time_bin[r.clone()]);
        self.ti_begin.extend_from_slice(&o.ti_begin[r]);
    }
}
