//! `galforge ic orbit`: test particles on Kepler orbits around a point mass at the origin.
//!
//! Particle k gets semi-major axis `a[k mod len]` and eccentricity `e[k mod len]`; it starts at
//! apocentre r = a (1 + e) with the speed v = sqrt(G M (1 - e) / (a (1 + e))) (vis-viva),
//! in a randomly oriented orbital plane. Its specific energy is exactly -G M / (2 a).

use crate::error::{Result, SimError};
use crate::ic::{random_unit_vector, rng};
use crate::math::Vec3;
use crate::particles::{Common, Gas, Particles};

/// Parameters of the orbit problem (internal units).
#[derive(Debug, Clone)]
pub struct OrbitParams {
    /// Number of test particles.
    pub n: usize,
    /// Semi-major axes, cycled over the particles.
    pub semi_major: Vec<f64>,
    /// Eccentricities, cycled over the particles.
    pub eccentricity: Vec<f64>,
    /// Central mass.
    pub central_mass: f64,
    /// Mass of each test particle.
    pub particle_mass: f64,
    /// Gravitational constant.
    pub g: f64,
    /// Seed of the orientation draws.
    pub seed: u64,
}

impl OrbitParams {
    fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(SimError::Usage(m));
        if self.n == 0 {
            return bad("--n must be at least 1".into());
        }
        if self.semi_major.is_empty() || self.semi_major.iter().any(|&a| !(a > 0.0 && a.is_finite())) {
            return bad(format!("--a {:?}: semi-major axes must be positive", self.semi_major));
        }
        if self.eccentricity.is_empty() || self.eccentricity.iter().any(|&e| !(0.0..1.0).contains(&e)) {
            return bad(format!("--e {:?}: eccentricities must lie in [0, 1)", self.eccentricity));
        }
        if !(self.central_mass > 0.0) || !(self.particle_mass > 0.0) {
            return bad("--central-mass and --particle-mass must be positive".into());
        }
        Ok(())
    }
}

/// Specific orbital energy of a Kepler orbit of semi-major axis `a` [internal velocity^2].
pub fn kepler_energy(gm: f64, a: f64) -> f64 {
    -gm / (2.0 * a)
}

/// Build the test particles (all dark matter, type 1).
pub fn make(p: &OrbitParams) -> Result<Particles> {
    p.validate()?;
    let mut r = rng(p.seed)?;
    let gm = p.g * p.central_mass;
    let mut all = Common::with_len(p.n);
    for k in 0..p.n {
        let a = p.semi_major[k % p.semi_major.len()];
        let e = p.eccentricity[k % p.eccentricity.len()];
        let normal = random_unit_vector(&mut r);
        // a direction in the orbital plane: project a random vector
        let mut apo = random_unit_vector(&mut r);
        apo -= normal * normal.dot(&apo);
        let apo = if apo.norm() > 1e-8 { apo.normalize() } else { normal.cross(&Vec3::x()).normalize() };
        let r_apo = a * (1.0 + e);
        let v_apo = (gm * (1.0 - e) / (a * (1.0 + e))).sqrt();
        all.pos[k] = apo * r_apo;
        all.vel[k] = normal.cross(&apo) * v_apo;
        all.mass[k] = p.particle_mass;
    }
    Ok(Particles::new(0, all, Gas::with_len(0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energies_and_momenta_are_keplerian() {
        let params = OrbitParams {
            n: 6,
            semi_major: vec![1.0, 0.5],
            eccentricity: vec![0.5, 0.2, 0.0],
            central_mass: 1.0,
            particle_mass: 1e-9,
            g: 1.0,
            seed: 3,
        };
        let p = make(&params).unwrap();
        for k in 0..6 {
            let (x, v) = (p.all.pos[k], p.all.vel[k]);
            let a = params.semi_major[k % 2];
            let e = params.eccentricity[k % 3];
            let eps = 0.5 * v.norm_squared() - 1.0 / x.norm();
            assert!((eps - kepler_energy(1.0, a)).abs() < 1e-14);
            // |L|^2 = G M a (1 - e^2)
            let l2 = x.cross(&v).norm_squared();
            assert!((l2 - a * (1.0 - e * e)).abs() < 1e-13);
        }
    }
}
