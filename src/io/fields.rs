//! Snapshot fields: a name, a particle type, dimensions (for the cgs conversion attributes),
//! a description and the values.

use crate::math::Vec3;
use crate::units::Dims;
use std::borrow::Cow;

/// Values of one field for the particles of one type, borrowed from the particle arrays where
/// they are written as stored (so a snapshot does not copy the whole state) or owned where
/// they are computed for output.
#[derive(Debug, Clone, PartialEq)]
pub enum Values<'a> {
    /// One float per particle.
    F64(Cow<'a, [f64]>),
    /// Three floats per particle (written as an (N, 3) dataset).
    Vec3(Cow<'a, [Vec3]>),
    /// Vectors plus a constant offset, added chunk by chunk as the dataset is written (the
    /// positions shifted into the output frame, without a shifted copy of every position).
    Shifted(Cow<'a, [Vec3]>, Vec3),
    /// Vectors computed particle by particle as the dataset is written (the velocities
    /// predicted to the snapshot time, without an array of them).
    Computed(Computed<'a>),
    /// One unsigned integer per particle.
    U64(Cow<'a, [u64]>),
    /// A symmetric tensor per particle, components (xx, yy, zz, xy, xz, yz) (written as an
    /// (N, 6) dataset).
    Tensor(Cow<'a, [[f64; 6]]>),
}

impl Values<'_> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::Vec3(v) | Values::Shifted(v, _) => v.len(),
            Values::Computed(c) => c.len,
            Values::U64(v) => v.len(),
            Values::Tensor(v) => v.len(),
        }
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// `len` vectors, the k-th of them `f(start + k)`.
#[derive(Clone, Copy)]
pub struct Computed<'a> {
    pub start: usize,
    pub len: usize,
    pub f: &'a (dyn Fn(usize) -> Vec3 + Sync),
}

impl std::fmt::Debug for Computed<'_> {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(out, "Computed {{ start: {}, len: {} }}", self.start, self.len)
    }
}

impl PartialEq for Computed<'_> {
    /// The same function over the same range.
    fn eq(&self, o: &Self) -> bool {
        self.start == o.start && self.len == o.len && std::ptr::addr_eq(self.f, o.f)
    }
}

/// One dataset of a snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldData<'a> {
    /// Dataset name inside /PartTypeN (GADGET names where they exist).
    pub name: String,
    /// GADGET particle type (0 gas, 1 dark matter).
    pub ptype: usize,
    /// Dimensions in the (length, mass, velocity) basis.
    pub dims: Dims,
    /// What the field is, written as the dataset's Description attribute.
    pub description: String,
    /// The values.
    pub values: Values<'a>,
}

impl FieldData<'_> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}
