//! SPH density, smoothing lengths and velocity derivatives (Springel & Hernquist 2002,
//! MNRAS 333, 649, sec. 2): rho_i = sum_j m_j W(r_ij, h_i) including i itself, with h_i fixed
//! by the constraint (4 pi / 3) h_i^3 rho_i = M_sph = N_ngb * (mean gas mass) (SH02 eq. 6,
//! in its fixed-mass form), solved by Newton-Raphson with a bisection safeguard. Also
//! d rho / d h, the grad-h factor f_i = [1 + h_i / (3 rho_i) d rho_i / d h_i]^-1 (SH02 eq. 8),
//! and div v, curl v from the standard SPH estimates with the kernel of h_i.
//!
//! The neighbour search uses the shared tree; `density_brute_force` is the exact twin. The
//! `density` stage in `physics::sph` drives it.

use crate::error::{Result, SimError};
use crate::integrate::timeline::Timeline;
use crate::kernel::tensor::{Shape, Shapes};
use crate::kernel::Kernel;
use crate::math::{SymTensor3, Vec3};
use crate::particles::Particles;
use crate::tree::groups::{GroupCandidates, Groups, GROUP_EXTENT};
use crate::tree::neighbours::separation;
use crate::tree::Tree;
use std::f64::consts::PI;

/// Settings of the smoothing-length solve.
#[derive(Debug, Clone, Copy)]
pub struct DensityParams {
    /// Neighbour number N_ngb inside the kernel support.
    pub neighbours: f64,
    /// Relative tolerance on h.
    pub tolerance: f64,
    /// Iteration limit (an error beyond it).
    pub max_iterations: usize,
    /// Period of a periodic box (None: isolated).
    pub period: Option<Vec3>,
}

/// The gas velocities at the current tick, as the density loop reads them.
#[derive(Clone, Copy)]
pub enum Velocities<'a> {
    /// Every gas particle's, in one slice.
    All(&'a [Vec3]),
    /// `predicted[j]` where `known[j]` (the active gas, whose accelerations are zeroed by
    /// now), the others predicted here from their half-step velocities and accelerations.
    Partly { predicted: &'a [Vec3], known: &'a [bool], particles: &'a Particles, ti: u64, tl: &'a Timeline },
}

impl Velocities<'_> {
    /// Velocity of gas particle j.
    #[inline]
    pub fn of(&self, j: usize) -> Vec3 {
        match *self {
            Velocities::All(v) => v[j],
            Velocities::Partly { predicted, known, particles, ti, tl } => {
                if known[j] {
                    predicted[j]
                } else {
                    crate::integrate::kick_drift::predicted_velocity(particles, j, ti, tl)
                }
            }
        }
    }
}

/// Particle arrays the density loop reads (gas first, as in `Particles`).
#[derive(Clone, Copy)]
pub struct DensityInput<'a> {
    pub pos: &'a [Vec3],
    pub vel: Velocities<'a>,
    pub mass: &'a [f64],
    /// Number of gas particles (indices below it are gas).
    pub n_gas: usize,
    /// Starting guesses of h (positive), one per gas particle.
    pub h_guess: &'a [f64],
    /// The neighbours' previous div v, for the Cullen-Dehnen R_i (None: not needed).
    pub div_prev: Option<&'a [f64]>,
    /// ASPH kernel shapes of the gas (None: isotropic kernels). With a shape every distance
    /// below is the stretched one, |shape (x_i - x_j)|, and h the support in those units.
    pub shapes: Option<Shapes<'a>>,
    /// Each target's shape before its last change (by position in the target list), for
    /// `DensityAt::shape_density_ratio` (None: not wanted).
    pub previous_shapes: Option<&'a [Shape]>,
    /// ASPH: also estimate each target's ideal shape (`DensityAt::ideal_shape`; only
    /// `hydro.asph_ideal_weight` > 0 reads it).
    pub ideal_shapes: bool,
    /// The mean gas mass of M_sph = N_ngb m_mean (None: the mean over `mass[..n_gas]`); on
    /// several MPI ranks the mean over every rank's gas, where `mass` holds this rank's gas
    /// and its ghosts.
    pub mean_mass: Option<f64>,
}

/// Results for one gas particle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DensityAt {
    /// Density [mass / length^3].
    pub rho: f64,
    /// Smoothing length (kernel support) [length].
    pub h: f64,
    /// d rho / d h at fixed positions.
    pub drho_dh: f64,
    /// Grad-h factor f = [1 + h / (3 rho) d rho / d h]^-1.
    pub f_gradh: f64,
    /// Velocity divergence [velocity / length].
    pub div_v: f64,
    /// Velocity curl [velocity / length].
    pub curl_v: Vec3,
    /// Squared norm tr(S S^T) of the traceless symmetric shear tensor of the velocity gradient
    /// [velocity^2 / length^2] (for the Cullen & Dehnen 2010 limiter, their eq. 18).
    pub shear2: f64,
    /// R_i = (1 / rho_i) sum_j sign(div v_j) m_j W_ij with the neighbours' previous div v
    /// (Cullen & Dehnen 2010, eq. 17); 0 when not requested.
    pub r_sign: f64,
    /// Neighbours inside h (including the particle itself).
    pub n_ngb: u32,
    /// rho with the previous shape over rho with the current one, both at the solved h (1
    /// without ASPH or without `previous_shapes`): how much of the density's change is the
    /// kernel's re-shaping rather than compression.
    pub shape_density_ratio: f64,
    /// ASPH with `previous_shapes`: the same change to first order from the previous shape at
    /// these positions, (f / rho_old) d rho_old / d shape : (shape - previous shape) (0
    /// otherwise), so that the curvature the linear estimate misses can be read off against
    /// the exact ratio.
    pub shape_density_change_linear: f64,
    /// ASPH: d shape / dt = `kernel::tensor::rate` of the shape in this velocity gradient
    /// (components xx, yy, zz, xy, xz, yz; zero without a shape) [1 / time].
    pub shape_rate: [f64; 6],
    /// ASPH: the relative density change per unit change of the shape at these positions,
    /// (f / rho) d rho / d shape (symmetric part, components as `shape_rate`; f the grad-h
    /// factor, the constraint's answer to the re-shaping): (1 / rho) d rho = this : d shape.
    pub shape_density_gradient: [f64; 6],
    /// ASPH: the ideal shape of these neighbours (`Shape::ideal`, components as
    /// `shape_rate`; all zero without a shape or when the neighbours span fewer than three
    /// directions) [dimensionless].
    pub ideal_shape: [f64; 6],
}

/// Candidate neighbours of one particle with their separations x_i - x_j, distances and
/// masses, gathered once per radius so that the Newton iterations only re-evaluate the kernel
/// over contiguous arrays (`kernel_sums`).
#[derive(Default)]
struct Candidates {
    idx: Vec<u32>,
    d: Vec<Vec3>,
    r: Vec<f64>,
    m: Vec<f64>,
    /// ASPH: the separations stretched by the particle's shape, shape d (filled by `stretch`;
    /// empty for isotropic kernels).
    sd: Vec<Vec3>,
    /// The radius they were gathered within.
    reach: f64,
}

impl Candidates {
    fn clear(&mut self, reach: f64) {
        self.idx.clear();
        self.d.clear();
        self.r.clear();
        self.m.clear();
        self.sd.clear();
        self.reach = reach;
    }

    fn push(&mut self, j: u32, d: Vec3, r: f64, m: f64) {
        self.idx.push(j);
        self.d.push(d);
        self.r.push(r);
        self.m.push(m);
    }

    /// The gas particles within `reach` of particle i, from its own tree walk.
    #[allow(clippy::too_many_arguments)]
    fn gather(
        &mut self,
        tree: &Tree,
        pos: &[Vec3],
        mass: &[f64],
        i: usize,
        reach: f64,
        n_gas: usize,
        period: Option<Vec3>,
    ) {
        self.clear(reach);
        let x = pos[i];
        tree.visit_ball(x, reach, None, n_gas, period, |j, r2| {
            self.push(j, separation(x, pos[j as usize], period), r2.sqrt(), mass[j as usize]);
        });
    }

    /// Keep the candidates within the stretched distance `reach` of `shape`, their distances
    /// replaced by the stretched ones (they were gathered in the ball of radius reach long).
    fn stretch(&mut self, shape: &Shape, reach: f64) {
        let mut kept = 0;
        self.sd.clear();
        for k in 0..self.idx.len() {
            let sd = shape.m * self.d[k];
            let s = sd.norm();
            if s < reach {
                (self.idx[kept], self.d[kept], self.r[kept], self.m[kept]) = (self.idx[k], self.d[k], s, self.m[k]);
                self.sd.push(sd);
                kept += 1;
            }
        }
        for v in [&mut self.r, &mut self.m] {
            v.truncate(kept);
        }
        self.idx.truncate(kept);
        self.d.truncate(kept);
        self.reach = reach;
    }

    /// The particles within `reach` of `x` among a group's candidates (which must hold them all).
    fn filter(&mut self, group: &GroupCandidates, mass: &[f64], x: Vec3, reach: f64) {
        self.clear(reach);
        let r2 = reach * reach;
        group.within(
            group.relative(x),
            |_| r2,
            |m, d, d2| {
                let j = group.index(m);
                self.push(j, d, d2.sqrt(), mass[j as usize]);
            },
        );
    }
}

/// Kernel sums of one particle at support h over its candidates: rho = sum_j m_j W(r_ij, h),
/// d rho / dh = -h^-4 sum_j m_j [3 w(q) + q w'(q)] and the number inside h. Candidates beyond
/// h add nothing (the kernels are zero there), so the sum needs no test on r.
#[derive(Debug, Clone, Copy, PartialEq)]
struct KernelSums {
    rho: f64,
    drho_dh: f64,
    n_ngb: u32,
}

/// Width of the lanes `kernel_sums` adds candidates into.
const LANES: usize = 4;

/// `KernelSums` over distances `r` and masses `m`, four candidates at a time into lanes that
/// are added in a fixed order at the end: the loop vectorises, and the bits are the same for
/// every vector width. Compiled for AVX2 as well and chosen at run time (`simd::dispatch`).
fn kernel_sums<K: Kernel>(r: &[f64], m: &[f64], h: f64) -> KernelSums {
    crate::simd::dispatch!(kernel_sums_lanes::<K>(r, m, h))
}

#[inline(always)]
fn kernel_sums_lanes<K: Kernel>(r: &[f64], m: &[f64], h: f64) -> KernelSums {
    const L: usize = LANES;
    let n = r.len().min(m.len());
    let h_inv = 1.0 / h;
    let mut lanes = [[0.0f64; L]; 3];
    let full = n - n % L;
    let lane = |v: &[f64], c: usize| -> [f64; L] { v[c..c + L].try_into().unwrap_or([0.0; L]) };
    for c in (0..full).step_by(L) {
        add_kernel_lanes::<K>(lane(r, c), lane(m, c), h_inv, &mut lanes);
    }
    if full < n {
        // padding lanes sit at the support (q = 1: nothing added, not counted)
        let (mut rr, mut mm) = ([h; L], [0.0; L]);
        rr[..n - full].copy_from_slice(&r[full..n]);
        mm[..n - full].copy_from_slice(&m[full..n]);
        add_kernel_lanes::<K>(rr, mm, h_inv, &mut lanes);
    }
    let h3_inv = h_inv * h_inv * h_inv;
    KernelSums {
        rho: lane_sum(&lanes[0]) * h3_inv,
        drho_dh: -lane_sum(&lanes[1]) * h3_inv * h_inv,
        n_ngb: lane_sum(&lanes[2]) as u32,
    }
}

/// One chunk of `kernel_sums_lanes`: m w(q), m [3 w(q) + q w'(q)] and the count q < 1 of four
/// candidates into `lanes`.
#[inline(always)]
fn add_kernel_lanes<K: Kernel>(r: [f64; LANES], m: [f64; LANES], h_inv: f64, lanes: &mut [[f64; LANES]; 3]) {
    for l in 0..LANES {
        let q = r[l] * h_inv;
        let w = K::w(q);
        lanes[0][l] += m[l] * w;
        lanes[1][l] += m[l] * (3.0 * w + q * K::dw_dq(q));
        lanes[2][l] += if q < 1.0 { 1.0 } else { 0.0 };
    }
}

/// Fixed-order sum of four lanes.
#[inline(always)]
fn lane_sum(v: &[f64; LANES]) -> f64 {
    (v[0] + v[1]) + (v[2] + v[3])
}

/// The exact twin of `kernel_sums`: one candidate at a time, in order, inside h only.
fn kernel_sums_exact<K: Kernel>(r: &[f64], m: &[f64], h: f64) -> KernelSums {
    let mut s = KernelSums { rho: 0.0, drho_dh: 0.0, n_ngb: 0 };
    for (&r, &m) in r.iter().zip(m) {
        if r < h {
            let (w, dw_dh) = K::value_and_dw_dh(r, h);
            s.rho += m * w;
            s.drho_dh += m * dw_dh;
            s.n_ngb += 1;
        }
    }
    s
}

/// Everything the density loop returns for particle i at its converged support h: rho,
/// d rho / dh, f (from `kernel_sums`, as the solve used them), and in one pass over the
/// candidates the SPH velocity gradient (grad v)_ab = d v_a / d x_b = (1 / rho_i) sum_j m_j
/// (v_j - v_i)_a (grad_i W_ij)_b with div v (its trace), curl v and tr(S S^T) of its traceless
/// symmetric part S; with `div_prev` also R_i = (1 / rho_i) sum_j sign(div v_j) m_j W(r_ij, h_i)
/// (Cullen & Dehnen 2010, eq. 17).
/// With a `shape` the distances in `c` are stretched ones and grad_i W_ij = dw/dr(s, h)
/// shape^2 d / s (`Shape::gradient_direction`).
fn density_at<K: Kernel>(
    vel: &Velocities,
    div_prev: Option<&[f64]>,
    i: usize,
    h: f64,
    c: &Candidates,
    shape: Option<&Shape>,
    ideal: bool,
) -> DensityAt {
    let KernelSums { rho, drho_dh, n_ngb } = kernel_sums::<K>(&c.r, &c.m, h);
    let mut sign_sum = 0.0;
    let mut g = nalgebra::Matrix3::<f64>::zeros();
    let v_i = vel.of(i);
    for (k, (((&j, d), &r), &m)) in c.idx.iter().zip(&c.d).zip(&c.r).zip(&c.m).enumerate() {
        if r >= h {
            continue;
        }
        let j = j as usize;
        if let Some(dp) = div_prev {
            sign_sum += dp[j].signum() * m * K::value(r, h);
        }
        if r > 0.0 {
            let grad = match shape {
                None => d * (K::dw_dr(r, h) / r),
                // `Shape::gradient_direction` with the stored shape d
                Some(s) => s.m * c.sd[k] * (K::dw_dr(r, h) / r),
            };
            g += (vel.of(j) - v_i) * grad.transpose() * m;
        }
    }
    g /= rho;
    let div_v = g.trace();
    let curl_v = Vec3::new(g[(2, 1)] - g[(1, 2)], g[(0, 2)] - g[(2, 0)], g[(1, 0)] - g[(0, 1)]);
    let s = (g + g.transpose()) * 0.5 - nalgebra::Matrix3::identity() * (div_v / 3.0);
    let f_gradh = 1.0 / (1.0 + h / (3.0 * rho) * drho_dh);
    let r_sign = if div_prev.is_some() { sign_sum / rho } else { 0.0 };
    let (shape_rate, shape_density_gradient, ideal_shape) = match shape {
        Some(sh) => reshaping::<K>(sh, &g, h, c, f_gradh / rho, ideal),
        None => ([0.0; 6], [0.0; 6], [0.0; 6]),
    };
    DensityAt {
        rho,
        h,
        drho_dh,
        f_gradh,
        div_v,
        curl_v,
        shear2: s.norm_squared(),
        r_sign,
        n_ngb,
        shape_density_ratio: 1.0,
        shape_density_change_linear: 0.0,
        shape_rate,
        shape_density_gradient,
        ideal_shape,
    }
}

/// The shape's rate R in the velocity gradient `g` (`kernel::tensor::rate`), `scale` d rho /
/// d shape at these positions, and with `ideal` the ideal shape of these neighbours
/// (`Shape::ideal`; zeros without `ideal` or when there is none). The derivative of |shape d| in W(|shape d|, h) is (shape d) (x) d /
/// |shape d|, so d rho / d shape = sum_j m_j dW/dr(s_j, h) (shape d_j) (x) d_j / s_j, of which
/// a symmetric change of the shape sees the symmetric part; `scale` = f / rho.
fn reshaping<K: Kernel>(
    shape: &Shape,
    g: &SymTensor3,
    h: f64,
    c: &Candidates,
    scale: f64,
    ideal: bool,
) -> ([f64; 6], [f64; 6], [f64; 6]) {
    let rate = crate::kernel::tensor::rate(&shape.m, g);
    let mut t = SymTensor3::zeros();
    let mut spacing = SymTensor3::zeros();
    for (((d, sd), &r), &m) in c.d.iter().zip(&c.sd).zip(&c.r).zip(&c.m) {
        if r < h && r > 0.0 {
            t += sd * d.transpose() * (m * K::dw_dr(r, h) / r);
            if ideal {
                spacing += d * d.transpose() * crate::kernel::tensor::spacing_weight(d.norm() / h);
            }
        }
    }
    let sym = (t + t.transpose()) * (0.5 * scale);
    // the aspect is limited where the shape is used (`Density::advance_shapes`)
    use crate::kernel::tensor::components;
    let ideal = if ideal { Shape::ideal(&spacing, f64::INFINITY) } else { None };
    (components(&rate), components(&sym), ideal.map_or([0.0; 6], |s| components(&s.m)))
}

/// d rho / d shape : `change` over the stretched candidates `c` at support `h`: the sum over
/// the neighbours of m_j dW/dr(s_j, h) (shape d_j) . (change d_j) / s_j (the contraction of
/// `reshaping`'s d rho / d shape with a symmetric change).
fn shape_derivative<K: Kernel>(c: &Candidates, h: f64, change: &SymTensor3) -> f64 {
    let mut sum = 0.0;
    for (((d, sd), &r), &m) in c.d.iter().zip(&c.sd).zip(&c.r).zip(&c.m) {
        if r < h && r > 0.0 {
            sum += sd.dot(&(change * d)) * (m * K::dw_dr(r, h) / r);
        }
    }
    sum
}

/// Solve h and compute the density quantities of gas particles `targets` (indices below
/// `n_gas`), starting from `h_guess` (positive). Neighbours are the gas particles in `tree`.
#[allow(clippy::too_many_arguments)]
pub fn solve_density<K: Kernel>(
    pos: &[Vec3],
    vel: &[Vec3],
    mass: &[f64],
    n_gas: usize,
    h_guess: &[f64],
    tree: &Tree,
    targets: &[usize],
    params: &DensityParams,
) -> Result<Vec<DensityAt>> {
    let input = DensityInput {
        pos,
        vel: Velocities::All(vel),
        mass,
        n_gas,
        h_guess,
        div_prev: None,
        shapes: None,
        previous_shapes: None,
        ideal_shapes: false,
        mean_mass: None,
    };
    density_of::<K>(&input, tree, targets, params)
}

/// First radius a particle gathers within, a little wider than its guess of h so that small
/// Newton steps reuse the list.
const GATHER_MARGIN: f64 = 1.1;

/// `solve_density` with every input, including the Cullen-Dehnen R_i when `div_prev` is given.
/// Targets that lie close together share one tree walk (`tree::groups`); a member whose h
/// grows beyond the group's reach walks the tree on its own. With ASPH shapes the search
/// balls are h times each shape's longest principal length, and the candidates are then
/// kept and measured in the shape's stretched coordinates.
pub fn density_of<K: Kernel>(
    input: &DensityInput,
    tree: &Tree,
    targets: &[usize],
    params: &DensityParams,
) -> Result<Vec<DensityAt>> {
    let DensityInput { pos, vel, mass, n_gas, h_guess, div_prev, shapes, previous_shapes, ideal_shapes, mean_mass } =
        *input;
    let m_mean = mean_mass.unwrap_or_else(|| mass[..n_gas].iter().sum::<f64>() / n_gas.max(1) as f64);
    let m_sph = params.neighbours * m_mean;
    let period = params.period;
    let long = |i: usize| shapes.map_or(1.0, |s| s.long[i]);
    let groups = Groups::new(tree, pos, targets, |i| GROUP_EXTENT * h_guess[i] * long(i));
    let init = || (GroupCandidates::default(), Candidates::default());
    let (results, _) = groups.map(init, |(gc, c), g, out: &mut [DensityAt]| {
        let reach = groups.largest(g, |i| GATHER_MARGIN * h_guess[i] * long(i));
        tree.gather_box(groups.bounding_box(g), reach, false, n_gas, period, gc);
        for ((i, o), &k) in groups.particles(g).zip(out).zip(groups.members(g)) {
            let shape = shapes.map(|s| s.of(i));
            let gather_with = |radius: f64, c: &mut Candidates, shape: Option<&Shape>| {
                let ball = radius * shape.map_or(1.0, |s| s.long);
                if ball <= reach {
                    c.filter(gc, mass, pos[i], ball);
                } else {
                    c.gather(tree, pos, mass, i, ball, n_gas, period);
                }
                if let Some(s) = shape {
                    c.stretch(s, radius);
                }
            };
            let gather = |radius: f64, c: &mut Candidates| gather_with(radius, c, shape.as_ref());
            let h = solve_h::<K>(i, h_guess[i], m_sph, params, c, &gather)?;
            if h > c.reach {
                gather(h, c);
            }
            *o = density_at::<K>(&vel, div_prev, i, h, c, shape.as_ref(), ideal_shapes);
            let old = previous_shapes.map(|p| p[k as usize]);
            if let Some(old) = old.filter(|old| Some(old) != shape.as_ref()) {
                // the old shape's density at the same h, and the constraint's answer to the
                // re-shaping (h moving with rho h^3 fixed), which scales the change by the
                // grad-h factor f: rho_old / rho = 1 + f (rho_old(h) / rho(h) - 1) to first
                // order (a second solve to 1e-12 moved a Sedov run's energy by 2e-5 of it)
                gather_with(h, c, Some(&old));
                let rho_old = kernel_sums::<K>(&c.r, &c.m, h).rho;
                o.shape_density_ratio = 1.0 + o.f_gradh * (rho_old / o.rho - 1.0);
                let change = shape.map_or(SymTensor3::zeros(), |s| s.m - old.m);
                o.shape_density_change_linear = o.f_gradh * shape_derivative::<K>(c, h, &change) / rho_old;
            }
        }
        Ok(())
    })?;
    Ok(results)
}

/// Newton-Raphson on g(h) = (4 pi / 3) h^3 rho(h) - M_sph with a bisection safeguard.
fn solve_h<K: Kernel>(
    i: usize,
    h0: f64,
    m_sph: f64,
    params: &DensityParams,
    c: &mut Candidates,
    gather: &dyn Fn(f64, &mut Candidates),
) -> Result<f64> {
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    let mut h = h0;
    // gather a little wider than h so that small Newton steps reuse the list
    c.reach = 0.0;
    for _ in 0..params.max_iterations {
        if h > c.reach || h < 0.6 * c.reach {
            gather(GATHER_MARGIN * h, c);
        }
        let KernelSums { rho, drho_dh: drho, .. } = kernel_sums::<K>(&c.r, &c.m, h);
        let g = 4.0 * PI / 3.0 * h * h * h * rho - m_sph;
        let dg = 4.0 * PI * h * h * rho + 4.0 * PI / 3.0 * h * h * h * drho;
        if g < 0.0 {
            lo = lo.max(h);
        } else {
            hi = hi.min(h);
        }
        // Newton, limited to a factor of two per step
        let newton = (h - g / dg).clamp(0.5 * h, 2.0 * h);
        let next = if dg > 0.0 && newton > lo && newton < hi {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            1.26 * h.max(lo)
        };
        if (next - h).abs() < params.tolerance * h {
            return Ok(next);
        }
        h = next;
    }
    Err(SimError::Physics {
        stage: "density",
        msg: format!(
            "smoothing length of gas particle {i} did not converge in {} iterations (h = {h:.4e})",
            params.max_iterations
        ),
    })
}

/// Exact twin: density and d rho/dh of particle i at support h, summing over every gas particle.
pub fn density_brute_force<K: Kernel>(
    pos: &[Vec3],
    mass: &[f64],
    n_gas: usize,
    i: usize,
    h: f64,
    period: Option<Vec3>,
) -> (f64, f64) {
    let mut c = Candidates::default();
    c.clear(f64::INFINITY);
    for j in 0..n_gas {
        let d = separation(pos[i], pos[j], period);
        c.push(j as u32, d, d.norm(), mass[j]);
    }
    let s = kernel_sums_exact::<K>(&c.r, &c.m, h);
    (s.rho, s.drho_dh)
}

/// Exact twin of the ASPH density: `density_brute_force` with every distance stretched by
/// `shape` (W = h^-3 w(|shape r| / h)).
pub fn density_brute_force_shaped<K: Kernel>(
    pos: &[Vec3],
    mass: &[f64],
    n_gas: usize,
    i: usize,
    h: f64,
    shape: &Shape,
    period: Option<Vec3>,
) -> (f64, f64) {
    let (r, m): (Vec<f64>, Vec<f64>) =
        (0..n_gas).map(|j| (shape.stretched_distance(&separation(pos[i], pos[j], period)), mass[j])).unzip();
    let s = kernel_sums_exact::<K>(&r, &m, h);
    (s.rho, s.drho_dh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{CubicSpline, WendlandC2};

    /// A cubic lattice of side 1 with k^3 particles, slightly perturbed deterministically.
    fn lattice(k: usize, jitter: f64) -> Vec<Vec3> {
        let dx = 1.0 / k as f64;
        let mut out = Vec::new();
        for a in 0..k {
            for b in 0..k {
                for c in 0..k {
                    let n = (a * k + b) * k + c;
                    let f = |s: f64| ((n as f64 + 0.5) * s).fract() - 0.5;
                    let x = Vec3::new(a as f64 + 0.5, b as f64 + 0.5, c as f64 + 0.5) * dx;
                    out.push(x + Vec3::new(f(0.618), f(0.755), f(0.570)) * (jitter * dx));
                }
            }
        }
        out
    }

    fn solve<K: Kernel>(pos: &[Vec3], vel: &[Vec3], neighbours: f64) -> (Vec<DensityAt>, Vec<f64>) {
        let n = pos.len();
        let mass = vec![1.0 / n as f64; n];
        let tree = Tree::build(pos, &mass, &vec![0.0; n], &[], 16);
        let params =
            DensityParams { neighbours, tolerance: 1e-6, max_iterations: 100, period: Some(Vec3::repeat(1.0)) };
        let h0 = vec![0.05; n];
        let targets: Vec<usize> = (0..n).collect();
        (solve_density::<K>(pos, vel, &mass, n, &h0, &tree, &targets, &params).unwrap(), mass)
    }

    /// Uniform periodic lattice: rho = 1 to the kernel's discretisation error, the constraint
    /// holds, and the density equals the brute-force sum.
    #[test]
    fn uniform_density_and_constraint() {
        let pos = lattice(16, 0.1);
        let vel = vec![Vec3::zeros(); pos.len()];
        for (name, res) in
            [("cubic", solve::<CubicSpline>(&pos, &vel, 64.0)), ("wendland-c2", solve::<WendlandC2>(&pos, &vel, 100.0))]
        {
            let (d, mass) = res;
            let worst = d.iter().map(|x| (x.rho - 1.0).abs()).fold(0.0, f64::max);
            let mean = d.iter().map(|x| x.rho).sum::<f64>() / d.len() as f64;
            println!("{name}: mean density {mean:.5}, worst particle off by {worst:.4}");
            // the kernel estimate is biased high by the self term and scatters with the jitter
            assert!(worst < 0.05 && (mean - 1.0).abs() < 0.03, "{name}: density error {worst}, mean {mean}");
            for (i, x) in d.iter().enumerate().step_by(97) {
                let m_sph = 4.0 * PI / 3.0 * x.h.powi(3) * x.rho;
                let want = if name == "cubic" { 64.0 } else { 100.0 } / pos.len() as f64;
                assert!((m_sph / want - 1.0).abs() < 1e-5, "{name}: constraint off at {i}");
                let (rho_b, drho_b) = if name == "cubic" {
                    density_brute_force::<CubicSpline>(&pos, &mass, pos.len(), i, x.h, Some(Vec3::repeat(1.0)))
                } else {
                    density_brute_force::<WendlandC2>(&pos, &mass, pos.len(), i, x.h, Some(Vec3::repeat(1.0)))
                };
                assert!(
                    (rho_b - x.rho).abs() < 1e-12 && (drho_b - x.drho_dh).abs() < 1e-9,
                    "{name}: tree vs brute force at {i}"
                );
                assert!(x.f_gradh > 0.5 && x.f_gradh < 2.0);
            }
        }
    }

    /// ASPH: with anisotropic shapes (aspect up to 4, random orientations) the grouped tree
    /// solve equals the brute-force stretched sum, h meets the same mass constraint, and the
    /// uniform lattice still has unit density to the kernel's discretisation error.
    #[test]
    fn shaped_density_equals_the_brute_force_sum() {
        let pos = lattice(16, 0.2);
        let n = pos.len();
        let mass = vec![1.0 / n as f64; n];
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
        let shapes: Vec<Shape> = (0..n)
            .map(|k| {
                let a = SymTensor3::new(1.5, f(k, 0.3), f(k, 0.7), 0.0, 1.0 + f(k, 0.9), f(k, 0.1), 0.0, 0.0, 0.6);
                Shape::normalised(&(a.transpose() * a), 4.0).unwrap()
            })
            .collect();
        assert!(shapes.iter().any(|s| s.long > 1.8), "the shapes must be anisotropic");
        let period = Some(Vec3::repeat(1.0));
        let d = solve_shaped(&pos, &shapes, period, 0.05, 1e-10, false, None);
        let worst = d.iter().map(|x| (x.rho - 1.0).abs()).fold(0.0, f64::max);
        // kernels whose thinnest axis spans about one lattice spacing sample it coarsely
        println!("shaped density of the uniform lattice: worst particle off by {worst:.4}");
        assert!(worst < 0.2, "shaped density of a uniform lattice off by {worst}");
        for i in (0..n).step_by(53) {
            let (rho, drho) = density_brute_force_shaped::<CubicSpline>(&pos, &mass, n, i, d[i].h, &shapes[i], period);
            assert!((rho - d[i].rho).abs() < 1e-12 && (drho - d[i].drho_dh).abs() < 1e-9, "tree vs brute force at {i}");
            let m_sph = 4.0 * PI / 3.0 * d[i].h.powi(3) * d[i].rho;
            assert!((m_sph * n as f64 / 64.0 - 1.0).abs() < 1e-8, "constraint at {i}");
        }
    }

    /// ASPH re-shaping at fixed positions: `shape_density_change_linear` is f / rho_old times
    /// the derivative of the brute-force stretched density along the change from the previous
    /// shape (central difference), and the exact relative change (`shape_density_ratio`)
    /// departs from it at second order in the change.
    #[test]
    fn the_linear_reshaping_change_is_the_derivative_of_the_density() {
        let pos = lattice(12, 0.2);
        let n = pos.len();
        let mass = vec![1.0 / n as f64; n];
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
        let shape_of = |k: usize, tilt: f64| {
            let a = SymTensor3::new(1.4, tilt * f(k, 0.3), f(k, 0.7), 0.0, 1.0 + f(k, 0.9), f(k, 0.1), 0.0, 0.0, 0.7);
            Shape::normalised(&(a.transpose() * a), 4.0).unwrap()
        };
        let period = Some(Vec3::repeat(1.0));
        let shapes: Vec<Shape> = (0..n).map(|k| shape_of(k, 1.0)).collect();
        let (mut worst, mut curvature) = (0.0f64, [0.0f64; 2]);
        for (step, delta) in [(0, 0.1), (1, 0.05)] {
            let previous: Vec<Shape> = (0..n).map(|k| shape_of(k, 1.0 - delta)).collect();
            let d = solve_shaped(&pos, &shapes, period, 0.07, 1e-10, false, Some(&previous));
            for i in (0..n).step_by(37) {
                let change = shapes[i].m - previous[i].m;
                let rho_along = |e: f64| {
                    let s = Shape { m: previous[i].m + change * e, ..previous[i] };
                    density_brute_force_shaped::<CubicSpline>(&pos, &mass, n, i, d[i].h, &s, period).0
                };
                let e = 1e-5;
                let linear = d[i].f_gradh * (rho_along(e) - rho_along(-e)) / (2.0 * e) / rho_along(0.0);
                let got = d[i].shape_density_change_linear;
                worst = worst.max((got - linear).abs() / linear.abs().max(1e-3));
                let exact = 1.0 / d[i].shape_density_ratio - 1.0;
                curvature[step] = curvature[step].max((exact - got).abs());
            }
        }
        println!("linear re-shaping change against the central difference: {worst:.2e}; exact - linear {curvature:?}");
        assert!(worst < 1e-6, "linear change off by {worst}");
        // halving the change quarters the curvature the linear estimate misses
        let ratio = curvature[0] / curvature[1];
        assert!(curvature[1] > 0.0 && (ratio - 4.0).abs() < 1.0, "second order: {ratio}");
    }

    /// The density solve of equal-mass particles at `pos` (64 neighbours, every one a target,
    /// all at rest) with the given ASPH `shapes`, from the guess `h0` to `tolerance`, with
    /// their ideal shapes when `ideal`.
    fn solve_shaped(
        pos: &[Vec3],
        shapes: &[Shape],
        period: Option<Vec3>,
        h0: f64,
        tolerance: f64,
        ideal: bool,
        previous: Option<&[Shape]>,
    ) -> Vec<DensityAt> {
        let n = pos.len();
        let mass = vec![1.0 / n as f64; n];
        let comps: Vec<[f64; 6]> = shapes.iter().map(|s| crate::kernel::tensor::components(&s.m)).collect();
        let c: [Vec<f64>; 6] = std::array::from_fn(|a| comps.iter().map(|x| x[a]).collect());
        let long: Vec<f64> = shapes.iter().map(|s| s.long).collect();
        let short: Vec<f64> = shapes.iter().map(|s| s.short).collect();
        let [c0, c1, c2, c3, c4, c5] = &c;
        let view = Shapes { c: [c0, c1, c2, c3, c4, c5], long: &long, short: &short };
        let tree = Tree::build(pos, &mass, &vec![0.0; n], &[], 16);
        let params = DensityParams { neighbours: 64.0, tolerance, max_iterations: 100, period };
        let vel = vec![Vec3::zeros(); n];
        let input = DensityInput {
            pos,
            vel: Velocities::All(&vel),
            mass: &mass,
            n_gas: n,
            h_guess: &vec![h0; n],
            div_prev: None,
            shapes: Some(view),
            previous_shapes: previous,
            ideal_shapes: ideal,
            mean_mass: None,
        };
        let targets: Vec<usize> = (0..n).collect();
        density_of::<CubicSpline>(&input, &tree, &targets, &params).unwrap()
    }

    /// Density solves with the given shapes of a periodic lattice `pos` in the box `period`,
    /// their ideal shapes (`DensityAt::ideal_shape`) in return.
    fn ideal_shapes_of(pos: &[Vec3], period: Vec3, shapes: &[Shape]) -> Vec<Shape> {
        let d = solve_shaped(pos, shapes, Some(period), 0.1, 1e-8, true, None);
        let ideal = |x: &DensityAt| crate::kernel::tensor::from_components(x.ideal_shape);
        d.iter().map(|x| Shape::normalised(&ideal(x), 10.0).expect("an ideal shape for every particle")).collect()
    }

    /// A lattice compressed to half its spacing along x: from spheres, ideal updates bring
    /// the kernels to principal lengths along x about half those along y and z (the spacings'
    /// ratio; measured 0.573 on the lattice and 0.587 with a jitter of a tenth of a spacing:
    /// the neighbours off the axes make the estimate rounder than the lattice), and the
    /// uncompressed lattice stays near spheres (mean aspect 1.000 and 1.033).
    #[test]
    fn ideal_shapes_follow_a_compressed_lattice() {
        // principal lengths along the axes (the inverse shape's diagonal) and its largest
        // off-diagonal entry
        let along_axes = |s: &Shape| {
            let inv = s.m.try_inverse().unwrap();
            (
                Vec3::new(inv[(0, 0)], inv[(1, 1)], inv[(2, 2)]),
                inv[(0, 1)].abs().max(inv[(0, 2)].abs()).max(inv[(1, 2)].abs()),
            )
        };
        for jitter in [0.0, 0.1] {
            let period = Vec3::new(0.5, 1.0, 1.0);
            let pos: Vec<Vec3> = lattice(16, jitter).into_iter().map(|x| Vec3::new(0.5 * x.x, x.y, x.z)).collect();
            let mut shapes = vec![Shape::sphere(); pos.len()];
            for _ in 0..4 {
                shapes = ideal_shapes_of(&pos, period, &shapes);
            }
            let ratios: Vec<f64> = shapes
                .iter()
                .map(|s| {
                    let (l, _) = along_axes(s);
                    l.x / (0.5 * (l.y + l.z))
                })
                .collect();
            let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
            let worst = ratios.iter().map(|r| (r - 0.5).abs()).fold(0.0, f64::max);
            let off = shapes.iter().map(|s| along_axes(s).1).fold(0.0, f64::max);
            println!("compressed lattice, jitter {jitter}: x length over y, z {mean:.4} (worst off by {worst:.4}), off-diagonal up to {off:.4}");
            assert!((mean - 0.5).abs() < 0.1, "jitter {jitter}: mean ratio {mean}");
            let uncompressed =
                ideal_shapes_of(&lattice(16, jitter), Vec3::repeat(1.0), &vec![Shape::sphere(); pos.len()]);
            let aspect = uncompressed.iter().map(|s| s.long / s.short).sum::<f64>() / pos.len() as f64;
            println!("uncompressed lattice, jitter {jitter}: mean aspect of the ideal shapes {aspect:.4}");
            assert!(aspect < 1.1, "jitter {jitter}: isotropic lattice gives ideal shapes of mean aspect {aspect}");
        }
    }

    /// A kernel stretched by shear over isotropically spaced particles (a jittered lattice):
    /// its ideal shape is round again (the spacing of the particles, not the kernel's own
    /// shape, sets it): mean aspect 1.03 and 1.05 from kernels of aspect 2 and 5 in one update
    /// (2.26 from aspect 10, whose thin axes miss neighbours). The moment in the kernel's stretched coordinates that this
    /// replaced echoed the kernel: 1.90 from aspect 2.
    #[test]
    fn the_ideal_shape_of_a_stretched_kernel_over_isotropic_spacing_is_round() {
        let pos = lattice(16, 0.1);
        let n = pos.len();
        for aspect in [2.0f64, 5.0, 10.0] {
            // a prolate kernel along (1, 1, 0) / sqrt 2, as a shear flow leaves it
            let rot = nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), PI / 4.0).into_inner();
            let lengths = Vec3::new(aspect.sqrt(), 1.0 / aspect.sqrt(), 1.0);
            let m = rot * SymTensor3::from_diagonal(&lengths.map(|l| 1.0 / l)) * rot.transpose();
            let stretched = Shape::normalised(&m, 10.0).unwrap();
            let mean = |shapes: &[Shape]| shapes.iter().map(|s| s.long / s.short).sum::<f64>() / n as f64;
            let ideal = ideal_shapes_of(&pos, Vec3::repeat(1.0), &vec![stretched; n]);
            println!(
                "kernel of aspect {aspect} over an isotropic lattice: ideal shapes of mean aspect {:.4}",
                mean(&ideal)
            );
            if aspect < 10.0 {
                assert!(mean(&ideal) < 1.1, "aspect {aspect}: ideal shapes of mean aspect {}", mean(&ideal));
            } else {
                // the kernel's thin axes (0.46 h) miss some of the nearest neighbours across
                // it: the estimate is rounder than the kernel, not round (measured 2.26)
                assert!(mean(&ideal) < 0.3 * aspect, "aspect {aspect}: ideal shapes of mean aspect {}", mean(&ideal));
            }
        }
    }

    /// The lane sums (both the baseline and the run-time chosen copy) against the exact twin
    /// that adds one candidate at a time inside h: equal to round-off, the same count, and the
    /// two copies bit for bit.
    #[test]
    fn lane_sums_equal_the_exact_ones() {
        fn check<K: Kernel>() {
            let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract();
            for n in [0usize, 1, 3, 4, 5, 17, 64, 131] {
                let h = 0.37;
                let r: Vec<f64> = (0..n).map(|k| 1.3 * h * f(k, 0.618_034)).collect();
                let m: Vec<f64> = (0..n).map(|k| 0.5 + f(k, 0.414_214)).collect();
                let fast = kernel_sums::<K>(&r, &m, h);
                let exact = kernel_sums_exact::<K>(&r, &m, h);
                assert_eq!(fast, kernel_sums_lanes::<K>(&r, &m, h), "{}: copies differ at n = {n}", K::NAME);
                assert_eq!(fast.n_ngb, exact.n_ngb, "{}: count at n = {n}", K::NAME);
                let scale = m.iter().sum::<f64>() / (h * h * h * h);
                assert!((fast.rho - exact.rho).abs() <= 1e-14 * scale * h, "{}: rho at n = {n}", K::NAME);
                assert!((fast.drho_dh - exact.drho_dh).abs() <= 1e-13 * scale, "{}: drho/dh at n = {n}", K::NAME);
            }
        }
        check::<CubicSpline>();
        check::<WendlandC2>();
        check::<crate::kernel::WendlandC4>();
    }

    /// A linear velocity field v = A x (inside the box, away from the wrap): div v = tr A and
    /// curl v = the axial vector of A's antisymmetric part, to the discretisation error.
    #[test]
    fn velocity_derivatives_of_linear_fields() {
        let pos = lattice(20, 0.05);
        let a = nalgebra::Matrix3::new(0.3, -0.7, 0.1, 0.7, -0.2, 0.05, 0.0, 0.2, 0.4);
        let vel: Vec<Vec3> = pos.iter().map(|x| a * x).collect();
        let (d, _) = solve::<WendlandC2>(&pos, &vel, 100.0);
        let curl_exact = Vec3::new(a[(2, 1)] - a[(1, 2)], a[(0, 2)] - a[(2, 0)], a[(1, 0)] - a[(0, 1)]);
        let mut checked = 0;
        for (x, r) in pos.iter().zip(&d) {
            if x.iter().any(|&c| !(0.25..0.75).contains(&c)) {
                continue; // the field is not periodic: stay away from the wrap
            }
            assert!((r.div_v - a.trace()).abs() < 0.02, "div v = {} vs {}", r.div_v, a.trace());
            let tol = 0.05 * curl_exact.norm();
            assert!((r.curl_v - curl_exact).norm() < tol, "curl v = {:?} vs {:?}", r.curl_v, curl_exact);
            checked += 1;
        }
        assert!(checked > 500);
    }

    /// The velocities predicted inside the loop for the particles not marked known give the
    /// same bits as a loop over velocities all predicted beforehand (`Velocities::All`).
    #[test]
    fn velocities_predicted_in_the_loop_equal_the_precomputed_ones() {
        use crate::integrate::kick_drift::predicted_velocity;
        use crate::particles::{common::Common, gas::Gas};
        let pos = lattice(14, 0.3);
        let n = pos.len();
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract() - 0.5;
        let mut all = Common::with_len(n);
        all.pos = pos.clone();
        all.mass = vec![1.0 / n as f64; n];
        for k in 0..n {
            all.vel[k] = Vec3::new(f(k, 0.31), f(k, 0.47), f(k, 0.83));
            all.acc[k] = Vec3::new(f(k, 0.12), f(k, 0.71), f(k, 0.29)) * 40.0;
            all.time_bin[k] = 3 + (k % 4) as u8;
            all.ti_begin[k] = (k % 2) as u64 * 8;
        }
        let p = Particles::new(n, all, Gas::with_len(n));
        let tl = Timeline::new(0.0, 1.0, 0.01).unwrap();
        let ti = 16;
        let exact: Vec<Vec3> = (0..n).map(|j| predicted_velocity(&p, j, ti, &tl)).collect();
        // a third known (their entries precomputed), the rest stale until predicted in the loop
        let known: Vec<bool> = (0..n).map(|k| k % 3 == 0).collect();
        let partial: Vec<Vec3> = (0..n).map(|k| if known[k] { exact[k] } else { Vec3::repeat(f64::NAN) }).collect();
        let tree = Tree::build(&pos, &p.all.mass, &vec![0.0; n], &[], 16);
        let params =
            DensityParams { neighbours: 50.0, tolerance: 1e-8, max_iterations: 100, period: Some(Vec3::repeat(1.0)) };
        let targets: Vec<usize> = (0..n).step_by(5).collect();
        let h0 = vec![0.1; n];
        let run = |vel: Velocities| {
            let input = DensityInput {
                pos: &pos,
                vel,
                mass: &p.all.mass,
                n_gas: n,
                h_guess: &h0,
                div_prev: None,
                shapes: None,
                previous_shapes: None,
                ideal_shapes: false,
                mean_mass: None,
            };
            density_of::<CubicSpline>(&input, &tree, &targets, &params).unwrap()
        };
        let a = run(Velocities::All(&exact));
        let b = run(Velocities::Partly { predicted: &partial, known: &known, particles: &p, ti, tl: &tl });
        assert_eq!(a, b);
        assert!(a.iter().all(|d| d.div_v.is_finite()) && a.iter().any(|d| d.div_v != 0.0));
    }
}
