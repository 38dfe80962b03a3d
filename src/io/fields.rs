//! Snapshot fields: a name, a particle type, dimensions (for the cgs conversion attributes),
//! a description and the values.

use crate::math::Vec3;
use crate::units::Dims;

/// Values of one field for the particles of one type.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// One float per particle.
    F64(Vec<f64>),
    /// Three floats per particle (written as an (N, 3) dataset).
    Vec3(Vec<Vec3>),
    /// One unsigned integer per particle.
    U64(Vec<u64>),
}

impl Values {
    /// Number of particles.
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::Vec3(v) => v.len(),
            Values::U64(v) => v.len(),
        }
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One dataset of a snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldData {
    /// Dataset name inside /PartTypeN (GADGET names where they exist).
    pub name: String,
    /// GADGET particle type (0 gas, 1 dark matter).
    pub ptype: usize,
    /// Dimensions in the (length, mass, velocity) basis.
    pub dims: Dims,
    /// What the field is, written as the dataset's Description attribute.
    pub description: String,
    /// The values.
    pub values: Values,
}

impl FieldData {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}
