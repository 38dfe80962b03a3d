//! Gas-only arrays (indices 0..n_gas of the common arrays).

use super::permute_vec;

/// Arrays only gas particles have.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Gas {
    /// Specific internal energy u [internal velocity^2].
    pub u: Vec<f64>,
    /// SPH density [internal mass / length^3]; empty until a density stage computes it.
    pub density: Vec<f64>,
    /// Smoothing length (kernel support radius) [internal length]; empty until computed.
    pub h: Vec<f64>,
}

impl Gas {
    /// Gas arrays for `n` particles with zero internal energy and no density or h yet.
    pub fn with_len(n: usize) -> Self {
        Self { u: vec![0.0; n], density: vec![], h: vec![] }
    }

    pub(crate) fn check_lengths(&self, n_gas: usize) -> Result<(), String> {
        if self.u.len() != n_gas {
            return Err(format!("gas array `u` has {} entries, n_gas = {n_gas}", self.u.len()));
        }
        // density and h are either not yet computed (empty) or complete
        for (name, len) in [("density", self.density.len()), ("h", self.h.len())] {
            if len != 0 && len != n_gas {
                return Err(format!("gas array `{name}` has {len} entries, n_gas = {n_gas}"));
            }
        }
        Ok(())
    }

    pub(crate) fn permute(&mut self, perm: &[usize]) {
        permute_vec(&mut self.u, perm);
        permute_vec(&mut self.density, perm);
        permute_vec(&mut self.h, perm);
    }

    pub(crate) fn extend(&mut self, o: &Gas) {
        self.u.extend_from_slice(&o.u);
        let both = |a: &mut Vec<f64>, b: &Vec<f64>| {
            if !a.is_empty() && !b.is_empty() {
                a.extend_from_slice(b);
            } else {
                a.clear();
            }
        };
        both(&mut self.density, &o.density);
        both(&mut self.h, &o.h);
    }
}
