//! SPH momentum and thermal equations in three formulations, with artificial viscosity and
//! conduction. Each particle gathers the pairs within max(h_i, h_j) and writes only its own
//! rates, so the sums are thread-independent.
//!
//! Pressure forces (W_ij(h) = W(|r_i - r_j|, h), Wbar_ij = [W_ij(h_i) + W_ij(h_j)] / 2):
//! - `GradH` (Springel & Hernquist 2002, MNRAS 333, 649, eq. 7):
//!   dv_i/dt = -sum_j m_j [f_i P_i / rho_i^2 grad_i W_ij(h_i) + f_j P_j / rho_j^2 grad_i W_ij(h_j)],
//!   f_i = [1 + h_i / (3 rho_i) d rho_i / d h_i]^-1, with the entropy A constant in adiabatic
//!   flow; the matching continuity equation d rho_i / dt = f_i sum_j m_j v_ij . grad_i W_ij(h_i)
//!   makes the total energy sum m (v^2/2 + u) exactly conserved in continuous time.
//! - `Arithmetic`: dv_i/dt = -sum_j m_j (P_i / rho_i^2 + P_j / rho_j^2) grad_i Wbar_ij and
//!   du_i/dt = 1/2 sum_j m_j (P_i / rho_i^2 + P_j / rho_j^2) v_ij . grad_i Wbar_ij (lecture
//!   notes, "Symmetrization of the pressure term", arithmetic mean; SH02 eq. 3 and 5).
//! - `Geometric`: the same with 2 sqrt(P_i P_j) / (rho_i rho_j) in place of the bracket
//!   (lecture notes, geometric mean).
//!
//! The "entropy" formulation uses `Arithmetic` forces with A integrated (no du/dt); the
//! "energy" formulation uses `Arithmetic` or `Geometric` forces and integrates u.
//!
//! Viscosity in the signal-velocity form of Monaghan (1997) as in the lecture notes:
//! Pi_ij = -(alpha / 2) (c_i + c_j - 3 w_ij) w_ij / rho_ij for approaching pairs
//! (w_ij = v_ij . r_ij / |r_ij| < 0, rho_ij = (rho_i + rho_j) / 2), with alpha the mean of the
//! pair's alphas, each already times its Balsara (1995) factor; the viscous acceleration
//! -sum_j m_j Pi_ij grad_i Wbar_ij and heating du_i/dt = 1/2 sum_j m_j Pi_ij v_ij . grad_i Wbar_ij
//! conserve energy together.
//!
//! With `ViscosityForm::Mu` the pair term is Monaghan & Gingold's (Monaghan 1992, ARA&A 30,
//! 543, eq. 4.2, alpha and beta = 2 alpha), taken per particle as in Owen et al. (1998, ApJS
//! 116, 155) so that an ASPH kernel enters through its own tensor: for approaching pairs
//! Pi_i = (-alpha c_i mu_i + 2 alpha mu_i^2) / rho_i with mu_i = min(0, v_ij . eta_i /
//! (|eta_i|^2 + 0.01)), eta_i = 2 H_i r_ij (H_i = shape_i / h_i; the 2 makes eta the separation
//! in units of half the support, Monaghan's h for the cubic spline), and the pair force
//! -m_j (Pi_i grad_i W_ij(H_i) + Pi_j grad_i W_ij(H_j)) / 2 with heating
//! du_i/dt = 1/2 m_j v_ij . (Pi_i grad W_i + Pi_j grad W_j) / 2. Isotropic, mu_i = h_i/2 w r /
//! (r^2 + 0.01 h_i^2 / 4).
//!
//! Conduction of thermal energy (Price 2008, J. Comput. Phys. 227, 10040, eqs. 28 and 34):
//! du_i/dt = sum_j (m_j / rho_ij) alpha_u v_sig^u (u_i - u_j) e_ij . grad_i Wbar_ij with
//! v_sig^u = sqrt(|P_i - P_j| / rho_ij); antisymmetric in i and j, so it conserves energy.

pub use crate::config::ViscosityForm;
use crate::kernel::tensor::Shapes;
use crate::kernel::Kernel;
use crate::math::Vec3;
use crate::tree::groups::{GroupCandidates, Groups, GROUP_EXTENT};
use crate::tree::neighbours::separation;
use crate::tree::Tree;
use rayon::prelude::*;

/// How the pressure force is symmetrised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PressureForm {
    /// Springel & Hernquist (2002) with grad-h factors.
    GradH,
    /// P_i / rho_i^2 + P_j / rho_j^2 with the kernel-averaged gradient.
    Arithmetic,
    /// 2 sqrt(P_i P_j) / (rho_i rho_j) with the kernel-averaged gradient.
    Geometric,
}

/// Per-particle inputs of the force computation (gas particles 0..n).
pub struct GasState<'a> {
    pub pos: &'a [Vec3],
    pub vel: &'a [Vec3],
    pub mass: &'a [f64],
    pub rho: &'a [f64],
    pub h: &'a [f64],
    /// Pressure in the momentum equation (with the Jeans floor, if any).
    pub pressure: &'a [f64],
    /// The gas's own pressure, for the thermal equations (the same slice without a floor).
    pub gas_pressure: &'a [f64],
    pub f_gradh: &'a [f64],
    /// Specific internal energy (for conduction).
    pub u: &'a [f64],
    /// Sound speed.
    pub sound_speed: &'a [f64],
    /// Viscosity coefficient alpha times the Balsara factor of each particle.
    pub visc_alpha: &'a [f64],
    /// Time bins of the gas particles for the inactive neighbours' smallest and largest bins, or
    /// empty.
    pub time_bin: &'a [u8],
    /// Which gas particles are active (empty: none): active neighbours get new bins now, so
    /// only inactive ones count for the bins and are woken.
    pub active: &'a [bool],
    /// Step length of each time bin (empty: unknown): a wake-up request is kept only when it
    /// asks for less than the neighbour's current step.
    pub bin_dt: &'a [f64],
    /// Conduction coefficient alpha_u (0: off).
    pub conduction_alpha: f64,
    /// Pressure-force form.
    pub form: PressureForm,
    /// Viscosity pair term (`Auto` is read as `SignalVelocity`: resolve it with
    /// `HydroConfig::viscosity_form_in_use`).
    pub viscosity: ViscosityForm,
    pub period: Option<Vec3>,
    /// ASPH kernel shapes (None: isotropic). With shapes a pair interacts where
    /// |shape_i d| < h_i or |shape_j d| < h_j, and each kernel's gradient is the tensor one
    /// (`kernel::tensor::Shape::gradient_direction`), applied pairwise antisymmetrically.
    pub shapes: Option<Shapes<'a>>,
}

/// Balsara (1995) shear limiter F = |div v| / (|div v| + |curl v| + 1e-4 c / h); 0 for cold gas
/// at rest, where every term vanishes.
pub fn balsara(div_v: f64, curl_v: f64, c: f64, h: f64) -> f64 {
    let d = div_v.abs() + curl_v + 1e-4 * c / h;
    if d > 0.0 {
        div_v.abs() / d
    } else {
        0.0
    }
}

/// Rates of one particle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HydroRates {
    /// Acceleration (pressure and viscosity).
    pub acc: Vec3,
    /// Its viscous part.
    pub acc_visc: Vec3,
    /// d rho / dt from the grad-h continuity equation.
    pub drho_dt: f64,
    /// Adiabatic du/dt of the `Arithmetic` and `Geometric` forms (the P dV work).
    pub du_adiabatic: f64,
    /// Viscous heating du/dt (>= 0).
    pub du_visc: f64,
    /// Conductive du/dt.
    pub du_cond: f64,
    /// The du/dt the Jeans floor's excess pressure would give (its P dV work, which the gas's
    /// u and A do not receive; 0 without a floor).
    pub du_floor: f64,
    /// Largest signal velocity with a neighbour, max_j (c_i + c_j - 3 min(w_ij, 0)).
    pub v_sig: f64,
    /// Smallest time bin among the inactive neighbours (255 when none or bins not given).
    pub min_ngb_bin: u8,
    /// Largest time bin among the inactive neighbours (0 when none or bins not given).
    pub max_ngb_bin: u8,
}

impl GasState<'_> {
    /// The radius of the ball that holds gas particle i's kernel.
    #[inline]
    fn reach(&self, i: usize) -> f64 {
        crate::kernel::tensor::kernel_reach(self.shapes.as_ref(), i, self.h[i])
    }

    /// The time bin of gas particle j when bins are given and j is inactive.
    #[inline]
    fn inactive_bin(&self, j: usize) -> Option<u8> {
        self.time_bin.get(j).copied().filter(|_| !self.active.get(j).copied().unwrap_or(false))
    }
}

/// Pressure-force accelerations and thermal rates of `targets`, with neighbours from the tree
/// over the gas particles (kernel radii in its `h_gas_max`).
pub fn hydro_rates<K: Kernel>(s: &GasState, tree: &Tree, targets: &[usize]) -> Vec<HydroRates> {
    hydro_rates_and_wake::<K>(s, tree, targets, 0.0).0
}

/// `hydro_rates`, and with `cfl` > 0 also the wake-up requests (j, dt): inactive neighbours j
/// (those with a bin in `time_bin`) whose Courant step cfl h_j / v_sig_ij with an active
/// particle is dt (Saitoh & Makino 2009, sec. 3; the signal-velocity condition of Durier &
/// Dalla Vecchia 2012).
pub fn hydro_rates_and_wake<K: Kernel>(
    s: &GasState,
    tree: &Tree,
    targets: &[usize],
    cfl: f64,
) -> (Vec<HydroRates>, Vec<(u32, f64)>) {
    let n_gas = s.h.len();
    // members share one walk over their group's box with the largest member h as the gather
    // radius, then keep the candidates within max(h_i, h_j) of themselves
    let groups = Groups::new(tree, s.pos, targets, |i| GROUP_EXTENT * s.reach(i));
    let init = || (GroupCandidates::default(), Vec::new());
    let found = groups.map(init, |(gc, ngb), g, out: &mut [HydroRates]| {
        let reach = groups.largest(g, |i| s.reach(i));
        tree.gather_box(groups.bounding_box(g), reach, true, n_gas, s.period, gc);
        let mut wake = Vec::new();
        for (i, o) in groups.particles(g).zip(out) {
            pairs_within_kernels(s, i, gc, ngb);
            *o = pair_sums_and_wake::<K>(s, i, ngb, cfl, &mut wake);
        }
        Ok::<_, std::convert::Infallible>(wake)
    });
    let Ok((rates, wake)) = found;
    (rates, wake.into_iter().flatten().collect())
}

/// Every gas particle `hydro_rates_and_wake` may read for `targets`: the candidates of the
/// same group walks (the same groups, boxes and reach), increasing, without repeats. A step
/// with few active particles needs the per-particle pair inputs (pressure, sound speed,
/// viscosity) of these alone.
/// `reach(i)` is the radius of the ball that holds target i's kernel (`GasState::reach`).
pub fn force_loop_candidates(
    tree: &Tree,
    pos: &[Vec3],
    n_gas: usize,
    reach: impl Fn(usize) -> f64 + Sync,
    targets: &[usize],
    period: Option<Vec3>,
) -> Vec<u32> {
    let groups = Groups::new(tree, pos, targets, |i| GROUP_EXTENT * reach(i));
    let found = groups.map(GroupCandidates::default, |gc, g, _: &mut [()]| {
        let reach = groups.largest(g, &reach);
        tree.gather_box(groups.bounding_box(g), reach, true, n_gas, period, gc);
        Ok::<_, std::convert::Infallible>(gc.indices().to_vec())
    });
    let Ok((_, lists)) = found;
    let mut all: Vec<u32> = lists.into_iter().flatten().chain(targets.iter().map(|&i| i as u32)).collect();
    all.par_sort_unstable();
    all.dedup();
    all
}

/// A neighbour j of particle i with the separation d = x_i - x_j (nearest image) and
/// r^2 = |d|^2.
#[derive(Debug, Clone, Copy)]
struct Pair {
    j: u32,
    d: Vec3,
    r2: f64,
}

/// The candidates j of a group with r_ij < max(h_i, h_j), with the separations the scan
/// computed, into `out`.
fn pairs_within_kernels(s: &GasState, i: usize, group: &GroupCandidates, out: &mut Vec<Pair>) {
    out.clear();
    let h2 = s.reach(i) * s.reach(i);
    group.within(
        group.relative(s.pos[i]),
        |m| h2.max(group.h2(m)),
        |m, d, r2| out.push(Pair { j: group.index(m), d, r2 }),
    );
}

/// The sums over the pairs of particle i with the neighbours `ngb` (which must hold every j
/// with r_ij < max(h_i, h_j); others contribute nothing), separations computed here: the
/// entry point of the all-pairs twin.
pub fn pair_sums<K: Kernel>(s: &GasState, i: usize, ngb: &[u32]) -> HydroRates {
    let pairs: Vec<Pair> = ngb
        .iter()
        .map(|&j| {
            let d = separation(s.pos[i], s.pos[j as usize], s.period);
            Pair { j, d, r2: d.norm_squared() }
        })
        .collect();
    pair_sums_and_wake::<K>(s, i, &pairs, 0.0, &mut Vec::new())
}

/// `pair_sums`, and with `cfl` > 0 the Courant steps cfl h_j / v_sig_ij that inactive
/// neighbours j need because of i, pushed to `wake` where they are shorter than j's step.
fn pair_sums_and_wake<K: Kernel>(
    s: &GasState,
    i: usize,
    ngb: &[Pair],
    cfl: f64,
    wake: &mut Vec<(u32, f64)>,
) -> HydroRates {
    match s.shapes {
        None => pair_sums_of::<K, false>(s, i, ngb, cfl, wake),
        Some(_) => pair_sums_of::<K, true>(s, i, ngb, cfl, wake),
    }
}

/// `pair_sums_and_wake` with isotropic kernels (`ASPH` false: the scalar gradients
/// dW/dr e_ij) or tensor ones (`ASPH` true: the distances stretched by each particle's own
/// shape and the gradients dW/ds shape^2 d / s; the same sums with vectors in place of
/// e_ij times scalars, and the Courant lengths h short).
fn pair_sums_of<K: Kernel, const ASPH: bool>(
    s: &GasState,
    i: usize,
    ngb: &[Pair],
    cfl: f64,
    wake: &mut Vec<(u32, f64)>,
) -> HydroRates {
    let hi = s.h[i];
    let shape_i = s.shapes.map(|sh| sh.of(i));
    let pi_rho2 = s.pressure[i] / (s.rho[i] * s.rho[i]);
    let floored = !std::ptr::eq(s.pressure, s.gas_pressure);
    let mut out = HydroRates { v_sig: 2.0 * s.sound_speed[i], min_ngb_bin: u8::MAX, ..HydroRates::default() };
    for &Pair { j, d, r2 } in ngb {
        let j = j as usize;
        if j == i {
            continue;
        }
        let r = r2.sqrt();
        let shape_j = if ASPH { s.shapes.map(|sh| sh.of(j)) } else { None };
        // the separation in each kernel's stretched coordinates, shape d (d itself isotropic)
        let (sd_i, sd_j) = match (&shape_i, &shape_j) {
            (Some(a), Some(b)) if ASPH => (a.m * d, b.m * d),
            _ => (d, d),
        };
        let (r_i, r_j) = if ASPH { (sd_i.norm(), sd_j.norm()) } else { (r, r) };
        if r == 0.0 || (r_i >= hi && r_j >= s.h[j]) {
            continue;
        }
        let inactive_bin = s.inactive_bin(j);
        if let Some(b) = inactive_bin {
            out.min_ngb_bin = out.min_ngb_bin.min(b);
            out.max_ngb_bin = out.max_ngb_bin.max(b);
        }
        let e = d / r;
        let (dw_i, dw_j) = (K::dw_dr(r_i, hi), K::dw_dr(r_j, s.h[j]));
        // the two kernels' gradients dW/ds shape^2 d / s (tensor kernels only;
        // `Shape::gradient_direction` with shape d computed once)
        let (g_i, g_j) = match (&shape_i, &shape_j) {
            (Some(a), Some(b)) if ASPH => (a.m * sd_i * (dw_i / r_i), b.m * sd_j * (dw_j / r_j)),
            _ => (Vec3::zeros(), Vec3::zeros()),
        };
        let grad_bar = if ASPH { (g_i + g_j) * 0.5 } else { e * (0.5 * (dw_i + dw_j)) };
        let v_ij = s.vel[i] - s.vel[j];
        let pj_rho2 = s.pressure[j] / (s.rho[j] * s.rho[j]);
        let m = s.mass[j];
        match s.form {
            PressureForm::GradH if ASPH => {
                out.acc -= (g_i * (s.f_gradh[i] * pi_rho2) + g_j * (s.f_gradh[j] * pj_rho2)) * m;
            }
            PressureForm::GradH => {
                out.acc -= e * (m * (s.f_gradh[i] * pi_rho2 * dw_i + s.f_gradh[j] * pj_rho2 * dw_j));
            }
            PressureForm::Arithmetic | PressureForm::Geometric => {
                let bracket = |p: &[f64]| {
                    if s.form == PressureForm::Arithmetic {
                        p[i] / (s.rho[i] * s.rho[i]) + p[j] / (s.rho[j] * s.rho[j])
                    } else {
                        2.0 * (p[i] * p[j]).sqrt() / (s.rho[i] * s.rho[j])
                    }
                };
                let b = bracket(s.pressure);
                out.acc -= grad_bar * (m * b);
                // the thermal equation sees the gas's own pressure, never the Jeans floor
                let b_gas = if floored { bracket(s.gas_pressure) } else { b };
                out.du_adiabatic += 0.5 * m * b_gas * v_ij.dot(&grad_bar);
                out.du_floor += 0.5 * m * (b - b_gas) * v_ij.dot(&grad_bar);
            }
        }
        out.drho_dt += if ASPH { m * v_ij.dot(&g_i) } else { m * v_ij.dot(&e) * dw_i };
        let w = v_ij.dot(&e);
        let v_sig = s.sound_speed[i] + s.sound_speed[j] - 3.0 * w.min(0.0);
        out.v_sig = out.v_sig.max(v_sig);
        if let Some(b) = inactive_bin.filter(|_| cfl > 0.0) {
            let thinnest = if ASPH { s.h[j] * shape_j.map_or(1.0, |sh| sh.short) } else { s.h[j] };
            let dt = cfl * thinnest / v_sig;
            // a request for no less than j's current step changes nothing: drop it here
            if s.bin_dt.get(b as usize).is_none_or(|&step| dt < step) {
                wake.push((j as u32, dt));
            }
        }
        let rho_ij = 0.5 * (s.rho[i] + s.rho[j]);
        if w < 0.0 {
            let alpha = 0.5 * (s.visc_alpha[i] + s.visc_alpha[j]);
            // with tensor kernels the viscosity acts along e_ij with the radial part of each
            // gradient, e_ij . grad W < 0 (as shape^2 is positive definite): the force stays
            // central and the heating m Pi w (e . grad W) / 2 >= 0 for approaching pairs,
            // which the full non-radial gradients would not guarantee
            match s.viscosity {
                ViscosityForm::SignalVelocity | ViscosityForm::Auto => {
                    let pi_ij = -0.5 * alpha * v_sig * w / rho_ij;
                    let visc_grad = if ASPH { e * e.dot(&grad_bar) } else { grad_bar };
                    out.acc_visc -= visc_grad * (m * pi_ij);
                    out.du_visc += 0.5 * m * pi_ij * v_ij.dot(&visc_grad);
                }
                ViscosityForm::Mu => {
                    let radial = |g: Vec3, dw: f64| if ASPH { e * e.dot(&g) } else { e * dw };
                    let pi_i = mu_viscosity(alpha, s.sound_speed[i], s.rho[i], &v_ij, &sd_i, r_i, hi);
                    let pi_j = mu_viscosity(alpha, s.sound_speed[j], s.rho[j], &v_ij, &sd_j, r_j, s.h[j]);
                    let pi_grad = (radial(g_i, dw_i) * pi_i + radial(g_j, dw_j) * pi_j) * 0.5;
                    out.acc_visc -= pi_grad * m;
                    out.du_visc += 0.5 * m * v_ij.dot(&pi_grad);
                }
            }
        }
        if s.conduction_alpha > 0.0 {
            let v_sig_u = ((s.gas_pressure[i] - s.gas_pressure[j]).abs() / rho_ij).sqrt();
            let e_grad = if ASPH { e.dot(&grad_bar) } else { 0.5 * (dw_i + dw_j) };
            out.du_cond += m / rho_ij * s.conduction_alpha * v_sig_u * (s.u[i] - s.u[j]) * e_grad;
        }
    }
    out.drho_dt *= s.f_gradh[i];
    if floored && s.form == PressureForm::GradH {
        out.du_floor = (s.pressure[i] - s.gas_pressure[i]) / (s.rho[i] * s.rho[i]) * out.drho_dt;
    }
    out.acc += out.acc_visc;
    out
}

/// Monaghan & Gingold's viscous term Pi_i of particle i in a pair (Monaghan 1992, ARA&A 30,
/// 543, eq. 4.2, beta = 2 alpha; per particle as in Owen et al. 1998): with the pair's
/// velocity difference `v_ij`, its separation stretched by i's shape `sd` = shape_i r_ij
/// (r_ij itself for isotropic kernels), `s` = |sd| and i's support `h`, eta_i = 2 sd / h and
/// mu_i = min(0, v_ij . eta_i / (|eta_i|^2 + 0.01)); Pi_i = (-alpha c mu_i + 2 alpha mu_i^2) / rho.
#[inline]
fn mu_viscosity(alpha: f64, c: f64, rho: f64, v_ij: &Vec3, sd: &Vec3, s: f64, h: f64) -> f64 {
    const EPS2: f64 = 0.01;
    let eta2 = 4.0 * s * s / (h * h);
    let mu = (2.0 * v_ij.dot(sd) / h / (eta2 + EPS2)).min(0.0);
    alpha * mu * (2.0 * mu - c) / rho
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{CubicSpline, WendlandC2};
    use crate::physics::density::{solve_density, DensityParams};

    /// A lumpy gas cloud with random velocities and entropies.
    fn cloud(n: usize) -> (Vec<Vec3>, Vec<Vec3>, Vec<f64>, Vec<f64>) {
        let f = |k: usize, s: f64| ((k as f64 + 0.5) * s).fract();
        let pos: Vec<Vec3> = (0..n)
            .map(|k| Vec3::new(f(k, 0.618), f(k, 0.7549), f(k, 0.5698)).map(|c| 0.5 + (c - 0.5) * (0.5 + c)))
            .collect();
        let vel: Vec<Vec3> = (0..n).map(|k| Vec3::new(f(k, 0.31) - 0.5, f(k, 0.47) - 0.5, f(k, 0.83) - 0.5)).collect();
        let mass: Vec<f64> = (0..n).map(|k| (1.0 + 0.5 * f(k, 0.91)) / n as f64).collect();
        let entropy: Vec<f64> = (0..n).map(|k| 0.5 + f(k, 0.13)).collect();
        (pos, vel, mass, entropy)
    }

    /// `cloud(n)` with its smoothing lengths solved (tolerance 1e-13) for `neighbours`.
    struct SolvedCloud {
        pos: Vec<Vec3>,
        vel: Vec<Vec3>,
        mass: Vec<f64>,
        entropy: Vec<f64>,
        d: Vec<crate::physics::density::DensityAt>,
        rho: Vec<f64>,
        h: Vec<f64>,
        f: Vec<f64>,
        all: Vec<usize>,
        params: DensityParams,
    }

    fn solved_cloud<K: Kernel>(n: usize, neighbours: f64) -> SolvedCloud {
        let (pos, vel, mass, entropy) = cloud(n);
        let tree0 = Tree::build(&pos, &mass, &vec![0.0; n], &[], 16);
        let params = DensityParams { neighbours, tolerance: 1e-13, max_iterations: 200, period: None };
        let all: Vec<usize> = (0..n).collect();
        let d = solve_density::<K>(&pos, &vel, &mass, n, &vec![0.1; n], &tree0, &all, &params).unwrap();
        let rho = d.iter().map(|x| x.rho).collect();
        let h = d.iter().map(|x| x.h).collect();
        let f = d.iter().map(|x| x.f_gradh).collect();
        SolvedCloud { pos, vel, mass, entropy, d, rho, h, f, all, params }
    }

    /// A Jeans pressure floor (`pressure` above `gas_pressure` for a third of the particles)
    /// enters the momentum equation exactly as if the gas had that pressure, and the thermal
    /// rates exactly as if it had none; momentum is still conserved to round-off.
    #[test]
    fn pressure_floor_enters_the_forces_only() {
        let n = 2000;
        let SolvedCloud { pos, vel, mass, entropy, rho, h, f, all, .. } = solved_cloud::<CubicSpline>(n, 50.0);
        let gamma: f64 = 5.0 / 3.0;
        let gas: Vec<f64> = (0..n).map(|i| entropy[i] * rho[i].powf(gamma)).collect();
        let floored: Vec<f64> = (0..n).map(|i| if i % 3 == 0 { 2.5 * gas[i] } else { gas[i] }).collect();
        let u: Vec<f64> = (0..n).map(|i| gas[i] / ((gamma - 1.0) * rho[i])).collect();
        let c: Vec<f64> = (0..n).map(|i| (gamma * floored[i] / rho[i]).sqrt()).collect();
        let visc = vec![1.0; n];
        let tree = Tree::build(&pos, &mass, &vec![0.0; n], &h, 16);
        for form in [PressureForm::GradH, PressureForm::Arithmetic, PressureForm::Geometric] {
            let state = |pressure: &'_ [f64], gas_pressure: &'_ [f64]| -> Vec<HydroRates> {
                let s = GasState {
                    pos: &pos,
                    vel: &vel,
                    mass: &mass,
                    rho: &rho,
                    h: &h,
                    pressure,
                    gas_pressure,
                    f_gradh: &f,
                    u: &u,
                    sound_speed: &c,
                    visc_alpha: &visc,
                    time_bin: &[],
                    active: &[],
                    bin_dt: &[],
                    conduction_alpha: 0.5,
                    form,
                    viscosity: ViscosityForm::SignalVelocity,
                    period: None,
                    shapes: None,
                };
                hydro_rates::<CubicSpline>(&s, &tree, &all)
            };
            let with_floor = state(&floored, &gas);
            let as_if_gas = state(&floored, &floored.clone());
            let without = state(&gas, &gas);
            for i in 0..n {
                let (a, b, o) = (&with_floor[i], &as_if_gas[i], &without[i]);
                assert_eq!(a.acc, b.acc, "{form:?}: force at {i}");
                assert_eq!(a.v_sig, b.v_sig, "{form:?}: signal speed at {i}");
                assert_eq!(
                    (a.du_adiabatic, a.du_visc, a.du_cond, a.drho_dt),
                    (o.du_adiabatic, o.du_visc, o.du_cond, o.drho_dt),
                    "{form:?}: thermal rates at {i}"
                );
            }
            let changed = (0..n).filter(|&i| with_floor[i].acc != without[i].acc).count();
            assert!(changed > n / 2, "{form:?}: the floor must change the forces ({changed} of {n})");
            let p_total: Vec3 = (0..n).map(|i| with_floor[i].acc * mass[i]).sum();
            let p_scale: f64 = (0..n).map(|i| with_floor[i].acc.norm() * mass[i]).sum();
            assert!(p_total.norm() < 1e-12 * p_scale, "{form:?}: momentum rate {:.3e}", p_total.norm());
        }
    }

    /// Total momentum rate vanishes to round-off in every form; the time-continuous total
    /// energy dK/dt + dU/dt vanishes to round-off where the formulation conserves it: with
    /// dU/dt = sum m (P / rho^2 d rho/dt + du_visc + du_cond) for `GradH` (A constant in
    /// adiabatic flow), sum m (du_adiabatic + du_visc + du_cond) for the energy forms.
    fn check_conservation<K: Kernel>(neighbours: f64, alpha: f64, form: PressureForm, conduction: f64) {
        for viscosity in [ViscosityForm::SignalVelocity, ViscosityForm::Mu] {
            check_conservation_shaped::<K>(neighbours, alpha, form, conduction, false, viscosity);
        }
    }

    /// `check_conservation`, with `shaped` on random ASPH shapes (the densities, smoothing
    /// lengths and grad-h factors solved with them); angular momentum is then not exact and is
    /// only reported.
    fn check_conservation_shaped<K: Kernel>(
        neighbours: f64,
        alpha: f64,
        form: PressureForm,
        conduction: f64,
        shaped: bool,
        viscosity: ViscosityForm,
    ) {
        use crate::kernel::tensor::Shapes;
        use crate::physics::density::{density_of, DensityInput, Velocities};
        let n = 3000;
        let SolvedCloud { pos, vel, mass, entropy, mut d, mut rho, mut h, mut f, all, params } =
            solved_cloud::<K>(n, neighbours);
        let (comps, long, short) = crate::kernel::tensor::random_shapes(n);
        let [c0, c1, c2, c3, c4, c5] = &comps;
        let shapes = shaped.then(|| Shapes { c: [c0, c1, c2, c3, c4, c5], long: &long, short: &short });
        // the shaped density solve at positions `at`, from the guesses `h0`
        let shaped_density = |at: &[Vec3], h0: &[f64]| {
            let tree = Tree::build(at, &mass, &vec![0.0; n], &[], 16);
            let vel = Velocities::All(&vel);
            let input = DensityInput {
                pos: at,
                vel,
                mass: &mass,
                n_gas: n,
                h_guess: h0,
                div_prev: None,
                shapes,
                previous_shapes: None,
                ideal_shapes: false,
                mean_mass: None,
            };
            density_of::<K>(&input, &tree, &all, &params).unwrap()
        };
        if shaped {
            d = shaped_density(&pos, &h);
            rho = d.iter().map(|x| x.rho).collect();
            h = d.iter().map(|x| x.h).collect();
            f = d.iter().map(|x| x.f_gradh).collect();
        }
        let gamma: f64 = 5.0 / 3.0;
        let pressure: Vec<f64> = (0..n).map(|i| entropy[i] * rho[i].powf(gamma)).collect();
        let u: Vec<f64> = (0..n).map(|i| pressure[i] / ((gamma - 1.0) * rho[i])).collect();
        let reach: Vec<f64> = (0..n).map(|i| h[i] * shapes.map_or(1.0, |s| s.long[i])).collect();
        let tree = Tree::build(&pos, &mass, &vec![0.0; n], &reach, 16);
        let c: Vec<f64> = (0..n).map(|i| (gamma * pressure[i] / rho[i]).sqrt()).collect();
        let visc: Vec<f64> = (0..n).map(|i| alpha * balsara(d[i].div_v, d[i].curl_v.norm(), c[i], h[i])).collect();
        let s = GasState {
            pos: &pos,
            vel: &vel,
            mass: &mass,
            rho: &rho,
            h: &h,
            pressure: &pressure,
            gas_pressure: &pressure,
            f_gradh: &f,
            u: &u,
            sound_speed: &c,
            visc_alpha: &visc,
            time_bin: &[],
            active: &[],
            bin_dt: &[],
            conduction_alpha: conduction,
            form,
            viscosity,
            period: None,
            shapes,
        };
        let rates = hydro_rates::<K>(&s, &tree, &all);
        let label = format!("{} {form:?} {viscosity:?} alpha {alpha} alpha_u {conduction} shaped {shaped}", K::NAME);
        // the exact twin: the same pair sums over every particle instead of the tree's list
        let everyone: Vec<u32> = (0..n as u32).collect();
        for i in (0..n).step_by(37) {
            let slow = pair_sums::<K>(&s, i, &everyone);
            let fast = &rates[i];
            let scale = fast.acc.norm().max(1.0);
            assert!((slow.acc - fast.acc).norm() < 1e-10 * scale, "{label}: tree vs all pairs at {i}");
            for (a, b) in [
                (slow.du_adiabatic, fast.du_adiabatic),
                (slow.du_visc, fast.du_visc),
                (slow.du_cond, fast.du_cond),
                (slow.drho_dt, fast.drho_dt),
            ] {
                assert!((a - b).abs() < 1e-10 * a.abs().max(1.0), "{label}: rate at {i}: {a} vs {b}");
            }
            assert_eq!(slow.v_sig, fast.v_sig);
        }
        let p_total: Vec3 = (0..n).map(|i| rates[i].acc * mass[i]).sum();
        let p_scale: f64 = (0..n).map(|i| rates[i].acc.norm() * mass[i]).sum();
        assert!(p_total.norm() < 1e-12 * p_scale, "{label}: momentum rate {:.3e} of {p_scale:.3e}", p_total.norm());
        let l_total: Vec3 = (0..n).map(|i| pos[i].cross(&rates[i].acc) * mass[i]).sum();
        let l_scale: f64 = (0..n).map(|i| pos[i].cross(&rates[i].acc).norm() * mass[i]).sum();
        println!("{label}: torque {:.3e} of {l_scale:.3e}", l_total.norm());
        if !shaped {
            assert!(l_total.norm() < 1e-12 * p_scale, "{label}: torque {:.3e}", l_total.norm());
        }
        let dk: f64 = (0..n).map(|i| mass[i] * vel[i].dot(&rates[i].acc)).sum();
        let du: f64 = (0..n)
            .map(|i| {
                let r = &rates[i];
                let adiabatic = match form {
                    PressureForm::GradH => pressure[i] / (rho[i] * rho[i]) * r.drho_dt,
                    _ => r.du_adiabatic,
                };
                mass[i] * (adiabatic + r.du_visc + r.du_cond)
            })
            .sum();
        assert!(rates.iter().all(|r| r.du_visc >= 0.0 && r.v_sig > 0.0), "viscosity only heats");
        if alpha > 0.0 {
            assert!(rates.iter().any(|r| r.du_visc > 0.0), "the random velocities must trigger viscosity");
        }
        let cond: f64 = (0..n).map(|i| mass[i] * rates[i].du_cond).sum();
        let cond_scale: f64 = (0..n).map(|i| (mass[i] * rates[i].du_cond).abs()).sum();
        assert!(cond.abs() <= 1e-12 * cond_scale.max(1e-300), "{label}: conduction changes the energy by {cond:.3e}");
        if conduction > 0.0 {
            assert!(cond_scale > 0.0, "{label}: the entropy contrasts must drive conduction");
        }
        let scale: f64 = (0..n).map(|i| (mass[i] * vel[i].dot(&rates[i].acc)).abs()).sum();
        assert!((dk + du).abs() < 1e-10 * scale, "{label}: dK/dt {dk:.6e} + dU/dt {du:.6e} != 0");
        if form != PressureForm::GradH {
            return;
        }
        // the density rate equals the centred finite-difference rate of the h-solved density
        let dt = 1e-4;
        let rho_at = |t: f64| {
            let moved: Vec<Vec3> = (0..n).map(|i| pos[i] + vel[i] * t).collect();
            shaped_density(&moved, &h)
        };
        let (ahead, behind) = (rho_at(dt), rho_at(-dt));
        for i in (0..n).step_by(101) {
            let fd = (ahead[i].rho - behind[i].rho) / (2.0 * dt);
            assert!(
                (fd - rates[i].drho_dt).abs() < 1e-3 * rates[i].drho_dt.abs().max(1.0),
                "{label}: d rho/dt {} vs {fd}",
                rates[i].drho_dt
            );
        }
    }

    /// The mu form against Monaghan's pair formula (1992, ARA&A 30, 543, eq. 4.2) written out:
    /// two particles of equal support h, density and sound speed approaching along x feel
    /// a_i = -m Pi_ij grad_i W with Pi_ij = (-alpha c mu + 2 alpha mu^2) / rho and
    /// mu = h' v_ij . r_ij / (r^2 + 0.01 h'^2), h' = h / 2. With ASPH shapes diag(1/s, s^1/2,
    /// s^1/2) the pair lies along the short axis, so h' = h s / 2 and grad W = -dW/dr(r / s) / s.
    #[test]
    fn mu_viscosity_is_monaghans_pair_formula() {
        let (r, speed, h, m, rho, c, alpha) = (0.3, 2.0, 1.0, 0.7, 1.3, 0.9, 1.2);
        let pos = [Vec3::zeros(), Vec3::new(r, 0.0, 0.0)];
        let vel = [Vec3::zeros(), Vec3::new(-speed, 0.0, 0.0)];
        let two = |x: f64| [x, x];
        let (mass, dens, hs, zero, one, cs, al) = (two(m), two(rho), two(h), two(0.0), two(1.0), two(c), two(alpha));
        for s_short in [1.0f64, 0.4] {
            // principal lengths s, s^-1/2, s^-1/2: the shape's components are their inverses
            let axis = s_short.sqrt();
            let comps = [two(1.0 / s_short), two(axis), two(axis), two(0.0), two(0.0), two(0.0)];
            let long = two(1.0 / axis);
            let short = two(s_short);
            let shapes = (s_short < 1.0).then(|| Shapes {
                c: [&comps[0], &comps[1], &comps[2], &comps[3], &comps[4], &comps[5]],
                long: &long,
                short: &short,
            });
            let st = GasState {
                pos: &pos,
                vel: &vel,
                mass: &mass,
                rho: &dens,
                h: &hs,
                pressure: &zero,
                gas_pressure: &zero,
                f_gradh: &one,
                u: &one,
                sound_speed: &cs,
                visc_alpha: &al,
                time_bin: &[],
                active: &[],
                bin_dt: &[],
                conduction_alpha: 0.0,
                form: PressureForm::GradH,
                viscosity: ViscosityForm::Mu,
                period: None,
                shapes,
            };
            let got = pair_sums::<CubicSpline>(&st, 0, &[0, 1]);
            let h_m = 0.5 * h * s_short;
            let v_dot_r = speed * -r; // v_ij = (speed, 0, 0), r_ij = (-r, 0, 0)
            let mu = h_m * v_dot_r / (r * r + 0.01 * h_m * h_m);
            let pi = (-alpha * c * mu + 2.0 * alpha * mu * mu) / rho;
            let grad_x = -CubicSpline::dw_dr(r / s_short, h) / s_short;
            let expected = -m * pi * grad_x;
            assert!((got.acc.x - expected).abs() < 1e-12 * expected.abs(), "s {s_short}: {} vs {expected}", got.acc.x);
            assert!(got.acc.y.abs() + got.acc.z.abs() < 1e-15 * expected.abs());
            // the heating is half the pair's dissipation m Pi v_ij . grad W
            let heat = 0.5 * m * pi * speed * grad_x;
            assert!((got.du_visc - heat).abs() < 1e-12 * heat.abs() && heat > 0.0, "s {s_short}");
        }
    }

    #[test]
    fn cubic_spline_conserves_momentum_and_energy() {
        check_conservation::<CubicSpline>(64.0, 0.0, PressureForm::GradH, 0.0);
        check_conservation::<CubicSpline>(64.0, 1.0, PressureForm::GradH, 1.0);
    }

    #[test]
    fn wendland_conserves_momentum_and_energy() {
        check_conservation::<WendlandC2>(100.0, 0.0, PressureForm::GradH, 0.0);
        check_conservation::<WendlandC2>(100.0, 1.0, PressureForm::GradH, 0.0);
    }

    /// ASPH: with random anisotropic shapes the tree's pair sums equal the all-pairs twin,
    /// momentum is conserved to round-off and the continuous-time energy too, in all forms,
    /// and d rho / dt is the rate of the shaped density.
    #[test]
    fn asph_conserves_momentum_and_energy() {
        for viscosity in [ViscosityForm::SignalVelocity, ViscosityForm::Mu] {
            check_conservation_shaped::<CubicSpline>(64.0, 1.0, PressureForm::GradH, 1.0, true, viscosity);
            check_conservation_shaped::<WendlandC2>(100.0, 1.0, PressureForm::GradH, 0.0, true, viscosity);
            for form in [PressureForm::Arithmetic, PressureForm::Geometric] {
                check_conservation_shaped::<CubicSpline>(64.0, 1.0, form, 1.0, true, viscosity);
            }
        }
    }

    #[test]
    fn energy_forms_conserve_momentum_and_energy() {
        for form in [PressureForm::Arithmetic, PressureForm::Geometric] {
            check_conservation::<CubicSpline>(64.0, 1.0, form, 1.0);
        }
    }
}

#[cfg(test)]
mod accuracy {
    use super::*;
    use crate::kernel::CubicSpline;
    use crate::physics::density::{solve_density, DensityParams};

    /// A periodic lattice of unit density with pressure P = 1 + 0.1 sin(2 pi x): every form's
    /// acceleration matches -dP/dx / rho to the discretisation error.
    #[test]
    fn pressure_gradient_gives_the_right_acceleration() {
        let k = 24;
        let n = k * k * k;
        let dx = 1.0 / k as f64;
        let mut pos = Vec::with_capacity(n);
        for a in 0..k {
            for b in 0..k {
                for c in 0..k {
                    pos.push(Vec3::new(a as f64 + 0.5, b as f64 + 0.5, c as f64 + 0.5) * dx);
                }
            }
        }
        let mass = vec![1.0 / n as f64; n];
        let period = Some(Vec3::repeat(1.0));
        let params = DensityParams { neighbours: 64.0, tolerance: 1e-10, max_iterations: 100, period };
        let all: Vec<usize> = (0..n).collect();
        let zeros = vec![Vec3::zeros(); n];
        let tree0 = Tree::build(&pos, &mass, &vec![0.0; n], &[], 16);
        let d = solve_density::<CubicSpline>(&pos, &zeros, &mass, n, &vec![0.1; n], &tree0, &all, &params).unwrap();
        let rho: Vec<f64> = d.iter().map(|x| x.rho).collect();
        let h: Vec<f64> = d.iter().map(|x| x.h).collect();
        let f: Vec<f64> = d.iter().map(|x| x.f_gradh).collect();
        let tau = 2.0 * std::f64::consts::PI;
        let pressure: Vec<f64> = pos.iter().map(|x| 1.0 + 0.1 * (tau * x.x).sin()).collect();
        let tree = Tree::build(&pos, &mass, &vec![0.0; n], &h, 16);
        let ones = vec![1.0; n];
        for form in [PressureForm::GradH, PressureForm::Arithmetic, PressureForm::Geometric] {
            let s = GasState {
                pos: &pos,
                vel: &zeros,
                mass: &mass,
                rho: &rho,
                h: &h,
                pressure: &pressure,
                gas_pressure: &pressure,
                f_gradh: &f,
                u: &ones,
                sound_speed: &ones,
                visc_alpha: &vec![0.0; n],
                time_bin: &[],
                active: &[],
                bin_dt: &[],
                conduction_alpha: 0.0,
                form,
                viscosity: ViscosityForm::SignalVelocity,
                period,
                shapes: None,
            };
            let rates = hydro_rates::<CubicSpline>(&s, &tree, &all);
            let mut worst: f64 = 0.0;
            for i in 0..n {
                let exact = -0.1 * tau * (tau * pos[i].x).cos() / rho[i];
                worst = worst.max((rates[i].acc.x - exact).abs());
                assert!(rates[i].acc.y.abs() < 1e-8 && rates[i].acc.z.abs() < 1e-8);
            }
            println!("{form:?}: worst |a_x - exact| = {worst:.3e} of amplitude {:.3}", 0.1 * tau);
            assert!(worst < 0.05 * 0.1 * tau, "{form:?}: acceleration off by {worst}");
        }
    }
}
