//! Gas-only arrays (indices 0..n_gas of the common arrays).
//!
//! `u` is always present (read from the initial conditions). The SPH arrays are empty until the
//! density stage first fills them, then complete; `Gas::sph_arrays` lists them so that permuting,
//! checking, appending and checkpointing cover every one without naming each again.

use super::permute_vec;
use crate::math::Vec3;

/// Arrays only gas particles have.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Gas {
    /// Specific internal energy u at the current time [internal velocity^2].
    pub u: Vec<f64>,
    /// SPH density [internal mass / length^3].
    pub density: Vec<f64>,
    /// Smoothing length (kernel support radius) [internal length].
    pub h: Vec<f64>,
    /// Entropic function A = P / rho^gamma at the current time [internal pressure / density^gamma].
    pub entropy: Vec<f64>,
    /// The integrated thermal variable (A in the entropy formulations, u in the energy one) after
    /// the particle's last half-kick, like the velocity.
    pub thermal: Vec<f64>,
    /// Its rate of change d(thermal)/dt from the last force computation.
    pub thermal_rate: Vec<f64>,
    /// Grad-h factor f = [1 + h / (3 rho) d rho / d h]^-1 (Springel & Hernquist 2002, eq. 8).
    pub f_gradh: Vec<f64>,
    /// Velocity divergence [internal velocity / length].
    pub div_v: Vec<f64>,
    /// Magnitude of the velocity curl [internal velocity / length].
    pub curl_v: Vec<f64>,
    /// Largest signal velocity with a neighbour at the last force computation [internal velocity].
    pub v_sig: Vec<f64>,
    /// Artificial-viscosity coefficient alpha (before the Balsara factor).
    pub alpha: Vec<f64>,
    /// Components x, y, z of the part of the last hydro acceleration whose work the thermal
    /// equation books (viscosity; pressure too in the energy formulation), for the kicks'
    /// energy-consistent heating (`physics::sph`).
    pub work_acc_x: Vec<f64>,
    pub work_acc_y: Vec<f64>,
    pub work_acc_z: Vec<f64>,
    /// Tick that `density`, `h`, `u` and `entropy` were last predicted to
    /// (`physics::gas_prediction`) [ticks; an integer below 2^52, exact in f64].
    pub ti_predicted: Vec<f64>,
    /// Kernel support h of the particle's last density solve [internal length]: the spline
    /// support of its gravitational softening when `gravity.gas_softening = "adaptive"` (empty
    /// otherwise, like `zeta`).
    pub soft_h: Vec<f64>,
    /// zeta = G (d h / d rho) sum_j m_j d phi(r_ij, h) / d h at the last gravity computation
    /// with adaptive softening (Price & Monaghan 2007), 0 otherwise [internal velocity^2
    /// length^3 / mass].
    pub zeta: Vec<f64>,
    /// ASPH kernel shape (`kernel::tensor::Shape`): components xx, yy, zz, xy, xz, yz of the
    /// unit-determinant tensor with H = shape / h (`hydro.smoothing = "asph"`; empty
    /// otherwise, like all the shape arrays) [dimensionless].
    pub shape: [Vec<f64>; 6],
    /// d shape / dt from the velocity gradient of the last density solve, components as
    /// `shape` [1 / internal time].
    pub shape_rate: [Vec<f64>; 6],
    /// The shape's longest and shortest principal lengths (long >= 1 >= short) [dimensionless].
    pub shape_long: Vec<f64>,
    pub shape_short: Vec<f64>,
    /// Tick the shape was last advanced to [ticks, exact in f64].
    pub ti_shape: Vec<f64>,
    /// (f / rho) d rho / d shape at the positions of the last density solve
    /// (`DensityAt::shape_density_gradient`), components as `shape` [dimensionless].
    pub shape_density_gradient: [Vec<f64>; 6],
    /// The ideal shape of the last density solve's neighbours (`DensityAt::ideal_shape`; all
    /// zero when there was none), components as `shape` [dimensionless].
    pub shape_ideal: [Vec<f64>; 6],
}

/// Names of the SPH arrays, in the order of `Gas::sph_arrays`.
pub const SPH_ARRAY_NAMES: [&str; 43] = [
    "density",
    "h",
    "entropy",
    "thermal",
    "thermal_rate",
    "f_gradh",
    "div_v",
    "curl_v",
    "v_sig",
    "alpha",
    "work_acc_x",
    "work_acc_y",
    "work_acc_z",
    "ti_predicted",
    "soft_h",
    "zeta",
    "shape_xx",
    "shape_yy",
    "shape_zz",
    "shape_xy",
    "shape_xz",
    "shape_yz",
    "shape_rate_xx",
    "shape_rate_yy",
    "shape_rate_zz",
    "shape_rate_xy",
    "shape_rate_xz",
    "shape_rate_yz",
    "shape_long",
    "shape_short",
    "ti_shape",
    "shape_drho_xx",
    "shape_drho_yy",
    "shape_drho_zz",
    "shape_drho_xy",
    "shape_drho_xz",
    "shape_drho_yz",
    "shape_ideal_xx",
    "shape_ideal_yy",
    "shape_ideal_zz",
    "shape_ideal_xy",
    "shape_ideal_xz",
    "shape_ideal_yz",
];

/// Index in `SPH_ARRAY_NAMES` of the first ASPH array (`shape_xx`); all after it are ASPH ones.
const FIRST_SHAPE_ARRAY: usize = 16;

/// The SPH arrays of gas `$g` in the order of `SPH_ARRAY_NAMES`, each borrowed with `$r` (`&`
/// or `&mut`): one list for `Gas::sph_arrays` and `Gas::sph_arrays_mut`.
macro_rules! sph_array_list {
    ($g:ident, $($r:tt)+) => {{
        let [a, b, c, d, e, f] = $($r)+ $g.shape;
        let [ra, rb, rc, rd, re, rf] = $($r)+ $g.shape_rate;
        let [ga, gb, gc, gd, ge, gf] = $($r)+ $g.shape_density_gradient;
        let [ia, ib, ic, id, ie, if_] = $($r)+ $g.shape_ideal;
        [
            $($r)+ $g.density,
            $($r)+ $g.h,
            $($r)+ $g.entropy,
            $($r)+ $g.thermal,
            $($r)+ $g.thermal_rate,
            $($r)+ $g.f_gradh,
            $($r)+ $g.div_v,
            $($r)+ $g.curl_v,
            $($r)+ $g.v_sig,
            $($r)+ $g.alpha,
            $($r)+ $g.work_acc_x,
            $($r)+ $g.work_acc_y,
            $($r)+ $g.work_acc_z,
            $($r)+ $g.ti_predicted,
            $($r)+ $g.soft_h,
            $($r)+ $g.zeta,
            a, b, c, d, e, f,
            ra, rb, rc, rd, re, rf,
            $($r)+ $g.shape_long,
            $($r)+ $g.shape_short,
            $($r)+ $g.ti_shape,
            ga, gb, gc, gd, ge, gf,
            ia, ib, ic, id, ie, if_,
        ]
    }};
}

impl Gas {
    /// Gas arrays for `n` particles with zero internal energy and no SPH quantities yet.
    pub fn with_len(n: usize) -> Self {
        Self { u: vec![0.0; n], ..Self::default() }
    }

    /// The SPH arrays, named as in `SPH_ARRAY_NAMES`.
    pub fn sph_arrays(&self) -> [&Vec<f64>; 43] {
        sph_array_list!(self, &)
    }

    /// Mutable access to the SPH arrays, named as in `SPH_ARRAY_NAMES`.
    pub fn sph_arrays_mut(&mut self) -> [&mut Vec<f64>; 43] {
        sph_array_list!(self, &mut)
    }

    /// Empty every ASPH array (the entries of `SPH_ARRAY_NAMES` from `FIRST_SHAPE_ARRAY` on),
    /// for isotropic kernels.
    pub fn drop_shapes(&mut self) {
        for a in self.sph_arrays_mut().into_iter().skip(FIRST_SHAPE_ARRAY) {
            *a = vec![];
        }
    }

    /// The acceleration whose work the thermal equation books (see `work_acc_x`).
    #[inline]
    pub fn work_acc(&self, i: usize) -> Vec3 {
        Vec3::new(self.work_acc_x[i], self.work_acc_y[i], self.work_acc_z[i])
    }

    /// Record particle i's work acceleration.
    pub fn set_work_acc(&mut self, i: usize, acc: Vec3) {
        (self.work_acc_x[i], self.work_acc_y[i], self.work_acc_z[i]) = (acc.x, acc.y, acc.z);
    }

    /// True when the gas carries ASPH shapes.
    pub fn has_shapes(&self) -> bool {
        !self.shape_long.is_empty()
    }

    /// The ASPH shapes, when the gas carries them.
    pub fn shapes(&self) -> Option<crate::kernel::tensor::Shapes<'_>> {
        let [a, b, c, d, e, f] = &self.shape;
        self.has_shapes().then(|| crate::kernel::tensor::Shapes {
            c: [a, b, c, d, e, f],
            long: &self.shape_long,
            short: &self.shape_short,
        })
    }

    /// Record particle i's shape.
    pub fn set_shape(&mut self, i: usize, s: &crate::kernel::tensor::Shape) {
        let c = crate::kernel::tensor::components(&s.m);
        for (a, v) in self.shape.iter_mut().zip(c) {
            a[i] = v;
        }
        (self.shape_long[i], self.shape_short[i]) = (s.long, s.short);
    }

    /// The radius of the ball that holds particle i's kernel at support `h`: h, or h times
    /// its shape's longest principal length.
    #[inline]
    pub fn kernel_reach(&self, i: usize, h: f64) -> f64 {
        match self.shape_long.get(i) {
            Some(&long) => h * long,
            None => h,
        }
    }

    /// Particle i's thinnest kernel extent at support `h` (the Courant condition's length).
    #[inline]
    pub fn kernel_thinnest(&self, i: usize, h: f64) -> f64 {
        match self.shape_short.get(i) {
            Some(&short) => h * short,
            None => h,
        }
    }

    /// True once the SPH arrays are filled.
    pub fn has_sph(&self) -> bool {
        !self.thermal.is_empty()
    }

    /// Give every SPH array `n` zero entries (before the first density computation); `density`
    /// and `h` keep values read from the initial conditions.
    pub fn allocate_sph(&mut self, n: usize) {
        for a in self.sph_arrays_mut() {
            if a.len() != n {
                a.clear();
                a.resize(n, 0.0);
            }
        }
    }

    pub(crate) fn check_lengths(&self, n_gas: usize) -> Result<(), String> {
        if self.u.len() != n_gas {
            return Err(format!("gas array `u` has {} entries, n_gas = {n_gas}", self.u.len()));
        }
        // SPH arrays are either not yet computed (empty) or complete
        for (name, a) in SPH_ARRAY_NAMES.iter().zip(self.sph_arrays()) {
            if !a.is_empty() && a.len() != n_gas {
                return Err(format!("gas array `{name}` has {} entries, n_gas = {n_gas}", a.len()));
            }
        }
        Ok(())
    }

    pub(crate) fn permute(&mut self, perm: &[usize]) {
        permute_vec(&mut self.u, perm);
        for a in self.sph_arrays_mut() {
            permute_vec(a, perm);
        }
    }

    /// The gas particles `r`; an SPH array that holds every particle is sliced, any other
    /// stays empty.
    pub(crate) fn slice(&self, r: std::ops::Range<usize>) -> Gas {
        let n = self.u.len();
        let mut out = Gas { u: self.u[r.clone()].to_vec(), ..Gas::default() };
        for (a, b) in out.sph_arrays_mut().into_iter().zip(self.sph_arrays()) {
            if b.len() == n {
                *a = b[r.clone()].to_vec();
            }
        }
        out
    }

    /// Append `o`'s gas. An SPH array survives when each side has it for all its particles
    /// or has no gas at all (so gas read with its SmoothingLength keeps it when dark matter is
    /// appended); otherwise it is cleared.
    pub(crate) fn extend(&mut self, o: &Gas) {
        let (n_self, n_other) = (self.u.len(), o.u.len());
        self.u.extend_from_slice(&o.u);
        for (a, b) in self.sph_arrays_mut().into_iter().zip(o.sph_arrays()) {
            if a.len() == n_self && b.len() == n_other {
                a.extend_from_slice(b);
            } else {
                a.clear();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `drop_shapes` empties exactly the ASPH arrays: they are the names from
    /// `FIRST_SHAPE_ARRAY` on, and the lists of names and arrays have one order.
    #[test]
    fn drop_shapes_empties_the_asph_arrays_only() {
        assert_eq!(SPH_ARRAY_NAMES[FIRST_SHAPE_ARRAY], "shape_xx");
        assert!(SPH_ARRAY_NAMES[..FIRST_SHAPE_ARRAY].iter().all(|n| !n.contains("shape")));
        let mut g = Gas::with_len(3);
        g.allocate_sph(3);
        g.drop_shapes();
        assert!(g.sph_arrays().iter().take(FIRST_SHAPE_ARRAY).all(|a| a.len() == 3));
        assert!(g.sph_arrays().iter().skip(FIRST_SHAPE_ARRAY).all(|a| a.is_empty()));
        assert!(!g.has_shapes() && g.shape_density_gradient.iter().all(Vec::is_empty));
    }
}
