//! `galforge ic plummer|hernquist|nfw`: equilibrium spherical halos with an isotropic velocity
//! distribution, sampled from the ergodic distribution function f(E) obtained by Eddington
//! inversion of the density profile.
//!
//! ## Method
//! 1. Profile: density rho(r), enclosed mass M(r) and relative potential Psi(r) = -Phi(r)
//!    (positive, Psi -> 0 at infinity). Plummer and Hernquist have closed forms; the truncated
//!    NFW profile is tabulated by GSL quadrature on a log-radius grid and splined.
//! 2. Eddington inversion (Binney & Tremaine 2008, eq. 4.46b) with Psi = E - u^2, tabulated on
//!    a grid of relative energy E and splined in log f.
//! 3. Radii from the inverse of M(r) / M_total, cut at r_max; speeds from
//!    p(v) ∝ v^2 f(Psi(r) - v^2 / 2) by rejection; isotropic directions; centre-of-mass
//!    position and velocity removed.
//!
//! Internally every quantity is dimensionless, in units with G = 1, M = 1 and a = 1 (for NFW
//! M is the virial mass and a = r_s); the public methods convert to internal units with
//! velocity unit v_g = sqrt(G M / a) and potential unit G M / a.
//!
//! GSL's default error handler aborts the process; the first `Halo::new` turns it off
//! (`gsl_set_error_handler_off`, as GSL recommends for production programs) so that a failed
//! quadrature comes back as an error instead.

use crate::error::{Result, SimError};
use crate::ic::{random_unit_vector, rng};
use crate::math::Vec3;
use crate::particles::{Common, Gas, Particles};
use rgsl::{GaussKronrodRule, IntegrationWorkspace, InterpAccel, InterpType, Spline};
use std::f64::consts::PI;

/// Stage name of physics errors raised here.
const STAGE: &str = "ic spherical";
/// Relative tolerance asked of every GSL quadrature (relaxed 100-fold, twice, if GSL cannot
/// reach it).
const EPS_QUAD: f64 = 1e-10;
/// Maximum number of subintervals of a GSL adaptive quadrature.
const QUAD_LIMIT: usize = 2000;
/// Number of nodes of the distribution-function table.
const N_ENERGY: usize = 500;
/// Radius (units of a) whose Psi sets the top of the energy grid.
const DF_X_INNER: f64 = 1e-5;
/// Radius (units of a) whose Psi sets the bottom of the energy grid (Plummer, Hernquist).
const DF_X_FAR: f64 = 1e6;
/// Inner radius (units of r_s) of the NFW mass and potential tables.
const TABLE_X_MIN: f64 = 1e-6;
/// Target spacing in ln r of the NFW tables.
const TABLE_STEP: f64 = 0.02;
/// The NFW tables end where 4 pi r^3 rho has fallen below exp(-TAIL_LN_CUT) of its value at
/// r_vir: the mass beyond is negligible in double precision.
const TAIL_LN_CUT: f64 = 46.0;
/// Outer node (units of a) of the shared-potential tables of Plummer and Hernquist tracers:
/// beyond it the source's mass enters through its total, Keplerian.
const SHARED_X_OUT: f64 = 1e4;
/// Default r_max of Plummer and Hernquist halos, in units of a.
const DEFAULT_R_MAX_OVER_A: f64 = 100.0;
/// Safety factor on the scanned maximum of the speed distribution.
const BOUND_MARGIN: f64 = 1.05;
/// Golden-section steps refining the scanned maximum of the speed distribution.
const GOLDEN_STEPS: usize = 12;
/// Rejection trials allowed for one particle before giving up.
const MAX_TRIALS: u64 = 10_000_000;

fn physics(msg: String) -> SimError {
    SimError::Physics { stage: STAGE, msg }
}

/// A spherical density profile. Each has a total (or, for NFW, virial) mass M and a scale
/// radius a given with the `Halo`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Profile {
    /// Plummer (1911, MNRAS 71, 460): rho = 3 M / (4 pi a^3) (1 + r^2/a^2)^(-5/2).
    Plummer,
    /// Hernquist (1990, ApJ 356, 359, eq. 2): rho = M a / (2 pi r (r + a)^3).
    Hernquist,
    /// Navarro, Frenk & White (1997, ApJ 490, 493) with r_s = a, r_vir = c r_s and M the mass
    /// inside r_vir, truncated beyond r_vir as in Kazantzidis, Magorrian & Moore (2004, ApJ
    /// 601, 37, eq. 2): rho = rho_NFW(r_vir) (r / r_vir)^eps exp(-(r - r_vir) / r_decay) with
    /// eps = -(1 + 3c)/(1 + c) + r_vir / r_decay (continuous logarithmic slope at r_vir).
    Nfw {
        /// Concentration c = r_vir / r_s.
        concentration: f64,
        /// Decay length of the exponential cut-off in units of r_s.
        r_decay_over_rs: f64,
    },
}

impl Profile {
    /// NFW with the usual decay length r_decay = 0.1 r_vir (Kazantzidis et al. 2004).
    pub fn nfw(concentration: f64) -> Profile {
        Profile::Nfw { concentration, r_decay_over_rs: 0.1 * concentration }
    }

    fn validate(&self) -> Result<()> {
        if let Profile::Nfw { concentration: c, r_decay_over_rs: d } = *self {
            if !(0.01..=1e4).contains(&c) {
                return Err(SimError::Usage(format!("--concentration {c}: must lie in [0.01, 1e4]")));
            }
            if !(d > 0.0 && d.is_finite()) {
                return Err(SimError::Usage(format!(
                    "--r-decay {d}: the decay length (in units of r_s) must be positive"
                )));
            }
        }
        Ok(())
    }
}

/// Parameters of a sampled halo (internal units).
#[derive(Debug, Clone)]
pub struct SphericalParams {
    /// Density profile.
    pub profile: Profile,
    /// Number of particles.
    pub n: usize,
    /// Total mass M (Plummer, Hernquist) or mass inside r_vir (NFW).
    pub mass: f64,
    /// Scale radius a (r_s for NFW).
    pub scale_radius: f64,
    /// Gravitational constant.
    pub g: f64,
    /// Particles are drawn inside r_max; `None` takes `Halo::default_r_max`.
    pub r_max: Option<f64>,
    /// Seed of the GSL generator.
    pub seed: u64,
}

impl SphericalParams {
    fn validate(&self) -> Result<()> {
        if self.n == 0 {
            return Err(SimError::Usage("--n must be at least 1".into()));
        }
        Ok(())
    }
}

/// What a sampling run did besides producing the particles.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleStats {
    /// Radius inside which particles were drawn.
    pub r_max: f64,
    /// Mass of the profile inside r_max, shared equally by the particles.
    pub sampled_mass: f64,
    /// Mass of each particle.
    pub particle_mass: f64,
    /// Nodes of the distribution-function table where the quadrature gave f < 0 (set to 0).
    pub df_negative: usize,
    /// Rejection trials of the speed draws, all particles together.
    pub speed_trials: u64,
    /// Trials whose density exceeded the scanned bound (the bound was then raised).
    pub bound_raises: u64,
    /// Centre-of-mass position subtracted from the positions.
    pub com_pos: Vec3,
    /// Centre-of-mass velocity subtracted from the velocities.
    pub com_vel: Vec3,
}

/// Sample an equilibrium halo: `params.n` dark-matter particles of equal mass with IDs 1..=n,
/// centre of mass at rest at the origin. Deterministic for a given seed.
pub fn sample(params: &SphericalParams) -> Result<Particles> {
    Ok(sample_with_stats(params)?.0)
}

/// As `sample`, also returning what the run did (negative DF nodes, rejection statistics).
pub fn sample_with_stats(params: &SphericalParams) -> Result<(Particles, SampleStats)> {
    params.validate()?;
    let halo = Halo::new(params.profile, params.mass, params.scale_radius, params.g)?;
    halo.sample(params.n, params.r_max, params.seed)
}

// ------------------------------------------------------------------------------------------
// GSL helpers

/// A GSL adaptive-quadrature workspace.
struct Quad {
    ws: IntegrationWorkspace,
}

type GslResult = std::result::Result<(f64, f64), rgsl::Value>;

impl Quad {
    fn new() -> Result<Self> {
        rgsl::error::set_error_handler_off();
        IntegrationWorkspace::new(QUAD_LIMIT)
            .map(|ws| Quad { ws })
            .ok_or_else(|| physics("cannot allocate a GSL integration workspace".into()))
    }

    fn retry(
        &mut self,
        what: &str,
        a: f64,
        b: f64,
        mut call: impl FnMut(&mut IntegrationWorkspace, f64) -> GslResult,
    ) -> Result<f64> {
        let mut tol = EPS_QUAD;
        let mut last = rgsl::Value::Failure;
        for _ in 0..3 {
            match call(&mut self.ws, tol) {
                Ok((v, _)) if v.is_finite() => return Ok(v),
                Ok(_) => last = rgsl::Value::Domain,
                Err(e) => last = e,
            }
            tol *= 100.0;
        }
        Err(physics(format!("GSL {what} over [{a:e}, {b:e}] did not converge ({last:?})")))
    }

    /// int_a^b f(x) dx by GSL QAG: 21-point Gauss-Kronrod, then at the same tolerance the
    /// 61-point rule, whose error estimate still converges where a spline-built integrand
    /// (the shared potential's) is only piecewise smooth and the 21-point one reports roundoff.
    fn qag(&mut self, f: impl Fn(f64) -> f64, a: f64, b: f64) -> Result<f64> {
        self.retry("QAG", a, b, |ws, tol| {
            ws.qag(&f, a, b, 0.0, tol, QUAD_LIMIT, GaussKronrodRule::Gauss21)
                .or_else(|_| ws.qag(&f, a, b, 0.0, tol, QUAD_LIMIT, GaussKronrodRule::Gauss61))
        })
    }

    /// int_a^b f(x) dx by GSL QAGS (integrable end-point singularities allowed).
    fn qags(&mut self, f: impl Fn(f64) -> f64, a: f64, b: f64) -> Result<f64> {
        self.retry("QAGS", a, b, |ws, tol| ws.qags(&f, a, b, 0.0, tol, QUAD_LIMIT))
    }

    /// int_a^inf f(x) dx by GSL QAGIU.
    fn qagiu(&mut self, f: impl Fn(f64) -> f64, a: f64) -> Result<f64> {
        self.retry("QAGIU", a, f64::INFINITY, |ws, tol| ws.qagiu(&f, a, 0.0, tol, QUAD_LIMIT))
    }
}

/// Ghost nodes added at each end of a `Table`.
const GHOSTS: usize = 4;

/// Cubic through the four points (x_k, y_k), evaluated at `x` (Lagrange form).
fn cubic_through(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let mut sum = 0.0;
    for k in 0..4 {
        let mut w = ys[k];
        for j in 0..4 {
            if j != k {
                w *= (x - xs[j]) / (xs[k] - xs[j]);
            }
        }
        sum += w;
    }
    sum
}

/// A GSL cubic spline y(x), extended linearly (with the end slopes) outside its nodes.
/// GSL's `cspline` is natural (y'' = 0 at the ends), which is wrong by O(h^2 y'') next to an
/// end where y is curved; `GHOSTS` extra nodes continue the data at each end along the cubic
/// through the four end nodes, so the natural condition applies away from the real range.
struct Table {
    spline: Spline,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    d0: f64,
    d1: f64,
}

impl Table {
    fn new(x: &[f64], y: &[f64], what: &str) -> Result<Self> {
        let n = x.len();
        if n < 4 || n != y.len() {
            return Err(physics(format!("{what}: too few table nodes")));
        }
        if x.windows(2).any(|w| !(w[1] > w[0])) || y.iter().any(|v| !v.is_finite()) {
            return Err(physics(format!("{what}: table abscissae not strictly increasing or values not finite")));
        }
        let (h0, h1) = (x[1] - x[0], x[n - 1] - x[n - 2]);
        let mut xa = Vec::with_capacity(n + 2 * GHOSTS);
        let mut ya = Vec::with_capacity(n + 2 * GHOSTS);
        for k in (1..=GHOSTS).rev() {
            let xg = x[0] - h0 * k as f64;
            xa.push(xg);
            ya.push(cubic_through(&x[..4], &y[..4], xg));
        }
        xa.extend_from_slice(x);
        ya.extend_from_slice(y);
        for k in 1..=GHOSTS {
            let xg = x[n - 1] + h1 * k as f64;
            xa.push(xg);
            ya.push(cubic_through(&x[n - 4..], &y[n - 4..], xg));
        }
        let mut spline = Spline::new(InterpType::cspline(), xa.len())
            .ok_or_else(|| physics(format!("{what}: cannot allocate a GSL spline")))?;
        spline.init(&xa, &ya).map_err(|e| physics(format!("{what}: GSL spline init failed ({e:?})")))?;
        let mut acc = InterpAccel::new();
        let (x0, x1) = (x[0], x[n - 1]);
        let d0 = spline.eval_deriv(x0, &mut acc);
        let d1 = spline.eval_deriv(x1, &mut acc);
        Ok(Table { spline, x0, x1, y0: y[0], y1: y[n - 1], d0, d1 })
    }

    fn eval(&self, x: f64) -> f64 {
        if x <= self.x0 {
            self.y0 + self.d0 * (x - self.x0)
        } else if x >= self.x1 {
            self.y1 + self.d1 * (x - self.x1)
        } else {
            self.spline.eval(x, &mut InterpAccel::new())
        }
    }
}

// ------------------------------------------------------------------------------------------
// Dimensionless profiles (G = M = a = 1)

/// Parameters of the truncated NFW density in units r_s = 1, M_vir = 1.
#[derive(Debug, Clone, Copy)]
struct NfwDensity {
    c: f64,
    xd: f64,
    eps: f64,
    rho_s: f64,
    rho_c: f64,
}

impl NfwDensity {
    fn new(c: f64, xd: f64) -> Self {
        // M(r_vir) = 4 pi rho_s r_s^3 [ln(1 + c) - c / (1 + c)] = 1 (NFW 1997)
        let m_c = c.ln_1p() - c / (1.0 + c);
        let rho_s = 1.0 / (4.0 * PI * m_c);
        NfwDensity {
            c,
            xd,
            // Kazantzidis, Magorrian & Moore (2004): slope of the NFW profile at r_vir
            eps: -(1.0 + 3.0 * c) / (1.0 + c) + c / xd,
            rho_s,
            rho_c: rho_s / (c * (1.0 + c).powi(2)),
        }
    }

    /// rho_NFW = rho_s / (x (1 + x)^2) inside r_vir; KMM04 eq. 2 tail beyond.
    fn rho(&self, x: f64) -> f64 {
        if x <= self.c {
            self.rho_s / (x * (1.0 + x).powi(2))
        } else {
            self.rho_c * (self.eps * (x / self.c).ln() - (x - self.c) / self.xd).exp()
        }
    }

    /// d rho / dx: -rho_s (1 + 3x) / (x^2 (1 + x)^3); tail rho (eps / x - 1 / x_d).
    fn drho(&self, x: f64) -> f64 {
        if x <= self.c {
            -self.rho_s * (1.0 + 3.0 * x) / (x * x * (1.0 + x).powi(3))
        } else {
            self.rho(x) * (self.eps / x - 1.0 / self.xd)
        }
    }

    /// d^2 rho / dx^2: rho_s (2 + 8x + 12x^2) / (x^3 (1 + x)^4); tail
    /// rho [(eps / x - 1 / x_d)^2 - eps / x^2].
    fn d2rho(&self, x: f64) -> f64 {
        if x <= self.c {
            self.rho_s * (2.0 + 8.0 * x + 12.0 * x * x) / (x.powi(3) * (1.0 + x).powi(4))
        } else {
            let k = self.eps / x - 1.0 / self.xd;
            self.rho(x) * (k * k - self.eps / (x * x))
        }
    }
}

/// Tabulated mass and potential of the truncated NFW halo, in s = ln x:
/// y = ln(M / (M_tot - M)) and t = ln((Psi_0 - Psi) / Psi), both increasing in s and well
/// conditioned at both ends (y ≈ 2 s + const and t ≈ s + const at small radii; y grows like
/// the exponential tail and t ≈ s + const at large radii), with their inverses.
struct NfwTables {
    x_out: f64,
    y_of_s: Table,
    s_of_y: Table,
    pot: PotentialTable,
}

/// The relative potential of a tabulated spherical source: t = ln((Psi_0 - Psi) / Psi)
/// against s = ln x on the source's nodes, continued as the Keplerian potential of its whole
/// mass to 1000 times the last node (so that the natural-spline end condition t'' = 0 holds
/// where t is indeed straight), and its inverse. Psi = M / x + Q and Psi_0 - Psi = P - M / x
/// (no cancellation at small radii), Psi_0 = P + Q (Binney & Tremaine 2008, §2.2.1).
struct PotentialTable {
    psi0: f64,
    t_of_s: Table,
    s_of_t: Table,
}

impl PotentialTable {
    fn new(s: &[f64], src: &Cumulative, what: &str) -> Result<PotentialTable> {
        let n = s.len();
        let psi0 = src.p[0] + src.q[0];
        let m_pot = src.mass[n - 1] + src.m_out[n - 1];
        let mut t: Vec<f64> = (0..n)
            .map(|i| {
                let x = s[i].exp();
                ((src.p[i] - src.mass[i] / x) / (src.mass[i] / x + src.q[i])).ln()
            })
            .collect();
        let mut s_ext = s.to_vec();
        let k_ext = (1000f64.ln() / TABLE_STEP).ceil() as usize;
        for i in 1..=k_ext {
            let sx = s[n - 1] + 1000f64.ln() * i as f64 / k_ext as f64;
            let psi = m_pot / sx.exp();
            s_ext.push(sx);
            t.push(((psi0 - psi) / psi).ln());
        }
        Ok(PotentialTable { psi0, t_of_s: Table::new(&s_ext, &t, what)?, s_of_t: Table::new(&t, &s_ext, what)? })
    }

    /// (Psi, Psi_0 - Psi) at x.
    fn psi_depth(&self, x: f64) -> (f64, f64) {
        let e = self.t_of_s.eval(x.ln()).exp();
        (self.psi0 / (1.0 + e), self.psi0 * e / (1.0 + e))
    }

    /// Radius where the relative potential is `psi` (`depth` = Psi_0 - psi).
    fn x_of_psi(&self, psi: f64, depth: f64) -> f64 {
        self.s_of_t.eval((depth / psi).ln()).exp()
    }
}

/// Nodes in s = ln x from `breaks[0]` to the last break, at most `TABLE_STEP` apart, with every
/// break a node (at least 8 intervals between two breaks).
fn log_nodes(breaks: &[f64]) -> Vec<f64> {
    let mut s = Vec::new();
    let last = breaks.len() - 2;
    for (j, w) in breaks.windows(2).enumerate() {
        let k = (((w[1] - w[0]) / TABLE_STEP).ceil() as usize).max(8);
        let end = if j == last { k + 1 } else { k };
        s.extend((0..end).map(|i| w[0] + (w[1] - w[0]) * i as f64 / k as f64));
    }
    s
}

/// Matter besides the profile's own (and its gas) inside the same potential, e.g. a disk and
/// a bulge around a halo: the mass table and potential of everything together, and the other
/// matter's density (ln, splined), so that a tracer's Eddington inversion sees the whole
/// potential.
struct OtherMatter {
    x_out: f64,
    pot: PotentialTable,
    mass: MassTable,
    ln_rho: Table,
}

enum Shape {
    Plummer,
    Hernquist,
    Nfw(NfwDensity, Box<NfwTables>),
}

/// A dimensionless profile with its total mass and central relative potential. With `gas`,
/// the profile (`rho`, `mass`) is the dark matter alone and the potential (`psi_depth`,
/// `mass_pot`, `rho_pot`) is that of dark matter and gas together.
struct Model {
    shape: Shape,
    m_tot: f64,
    psi0: f64,
    gas: Option<Box<GasPart>>,
    other: Option<Box<OtherMatter>>,
}

/// Gas sharing the potential of a truncated NFW halo (units r_s = 1, M_200 = 1): its density,
/// the dark matter's share `dm_frac` of the NFW shape, and the mass tables of the gas and of
/// the potential's source (dark matter + gas).
struct GasPart {
    density: GasDensity,
    dm_frac: f64,
    gas_mass: MassTable,
    pot_mass: MassTable,
}

/// The gas density of a `GasProfile` in units r_s = 1, M_200 = 1.
#[derive(Clone, Copy)]
struct GasDensity {
    profile: GasProfile,
    /// f_b M_200: the gas mass inside r_200.
    f_b: f64,
    /// Normalisation of the cored profile (1 for gas that follows the dark matter).
    norm: f64,
}

/// A cumulative mass M(x) tabulated as y = ln(M / (M_tot - M)) against s = ln x, with its
/// inverse.
struct MassTable {
    total: f64,
    y_of_s: Table,
    s_of_y: Table,
}

impl MassTable {
    fn new(s: &[f64], mass: &[f64], m_out: &[f64], what: &str) -> Result<MassTable> {
        let y: Vec<f64> = mass.iter().zip(m_out).map(|(m, o)| (m / o).ln()).collect();
        let total = mass[mass.len() - 1] + m_out[m_out.len() - 1];
        Ok(MassTable { total, y_of_s: Table::new(s, &y, what)?, s_of_y: Table::new(&y, s, what)? })
    }

    fn mass(&self, x: f64) -> f64 {
        self.total / (1.0 + (-self.y_of_s.eval(x.ln())).exp())
    }

    fn x_of_mass(&self, m: f64) -> f64 {
        self.s_of_y.eval((m / (self.total - m)).ln()).exp()
    }
}

/// Radial profile of a gas halo inside a truncated NFW dark-matter halo (`galforge ic
/// galaxy-halo --gas-profile`); both carry the dark matter's smooth truncation beyond r_200.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GasProfile {
    /// rho_gas = f_b rho_NFW, rho_dm = (1 - f_b) rho_NFW: the gas traces the dark matter.
    FollowsDm,
    /// rho_gas = A rho_NFW(r) r / (r + r_c): an NFW shape with a core of radius r_c, A fixed by
    /// M_gas(< r_200) = f_b M_200; rho_dm = (1 - f_b) rho_NFW.
    Cored {
        /// Core radius r_c in units of r_s.
        core_over_rs: f64,
    },
}

impl GasDensity {
    /// The gas density over f_b norm rho_NFW.
    fn shape(&self, x: f64) -> f64 {
        match self.profile {
            GasProfile::FollowsDm => 1.0,
            GasProfile::Cored { core_over_rs } => x / (x + core_over_rs),
        }
    }

    fn rho(&self, d: &NfwDensity, x: f64) -> f64 {
        self.f_b * self.norm * self.shape(x) * d.rho(x)
    }
}

/// Cumulative integrals of a density on the table nodes s_i = ln x_i: M(<x), M(>x),
/// int_0^x 4 pi x rho and int_x^inf 4 pi x rho.
struct Cumulative {
    mass: Vec<f64>,
    m_out: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

impl Cumulative {
    fn new(rho: &dyn Fn(f64) -> f64, s: &[f64], x_out: f64, quad: &mut Quad) -> Result<Cumulative> {
        let n = s.len();
        let dm = |s: f64| 4.0 * PI * (3.0 * s).exp() * rho(s.exp());
        let dp = |s: f64| 4.0 * PI * (2.0 * s).exp() * rho(s.exp());
        let (mut mass, mut m_out, mut p, mut q) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let x0 = s[0].exp();
        mass[0] = quad.qags(|x| 4.0 * PI * x * x * rho(x), 0.0, x0)?;
        p[0] = quad.qags(|x| 4.0 * PI * x * rho(x), 0.0, x0)?;
        m_out[n - 1] = quad.qagiu(|x| 4.0 * PI * x * x * rho(x), x_out)?;
        q[n - 1] = quad.qagiu(|x| 4.0 * PI * x * rho(x), x_out)?;
        let mut inc_m = vec![0.0; n];
        let mut inc_p = vec![0.0; n];
        for i in 1..n {
            inc_m[i] = quad.qag(dm, s[i - 1], s[i])?;
            inc_p[i] = quad.qag(dp, s[i - 1], s[i])?;
            mass[i] = mass[i - 1] + inc_m[i];
            p[i] = p[i - 1] + inc_p[i];
        }
        for i in (0..n - 1).rev() {
            m_out[i] = m_out[i + 1] + inc_m[i + 1];
            q[i] = q[i + 1] + inc_p[i + 1];
        }
        Ok(Cumulative { mass, m_out, p, q })
    }
}

impl Model {
    fn new(profile: Profile, quad: &mut Quad) -> Result<Model> {
        Ok(match profile {
            Profile::Plummer => Model { shape: Shape::Plummer, m_tot: 1.0, psi0: 1.0, gas: None, other: None },
            Profile::Hernquist => Model { shape: Shape::Hernquist, m_tot: 1.0, psi0: 1.0, gas: None, other: None },
            Profile::Nfw { concentration, r_decay_over_rs } => {
                Self::nfw(NfwDensity::new(concentration, r_decay_over_rs), None, quad)?
            }
        })
    }

    /// Tabulate the truncated NFW halo: on nodes s_i = ln x_i (r_vir is a node) the
    /// cumulative integrals M = int_0^r 4 pi r^2 rho, M_out = int_r^inf 4 pi r^2 rho,
    /// P = int_0^r 4 pi r rho and Q = int_r^inf 4 pi r rho by GSL quadrature of each interval;
    /// then Psi = M / r + Q, Psi_0 - Psi = P - M / r (no cancellation at small r) and
    /// Psi_0 = P + Q (potential of a spherical system, Binney & Tremaine 2008, §2.2.1).
    /// With `gas` = (profile, f_b), the dark matter is (1 - f_b) of the NFW shape, the gas has
    /// f_b M_200 inside r_200, and Psi is the potential of both.
    fn nfw(d: NfwDensity, gas: Option<(GasProfile, f64)>, quad: &mut Quad) -> Result<Model> {
        let c = d.c;
        // end of the tables: ln(x^3 rho / (c^3 rho(c))) < -TAIL_LN_CUT
        let mut x_out = c;
        while (d.eps + 3.0) * (x_out / c).ln() - (x_out - c) / d.xd > -TAIL_LN_CUT {
            x_out *= 1.01;
            if !(x_out < 1e8 * c) {
                return Err(SimError::Usage(format!(
                    "--r-decay {}: the exponential cut-off is too long (r_decay / r_vir = {:.1e})",
                    d.xd,
                    d.xd / c
                )));
            }
        }
        let s = log_nodes(&[TABLE_X_MIN.ln(), c.ln(), x_out.ln()]);
        let n = s.len();
        let gas_density = match gas {
            None => None,
            Some((profile, f_b)) => {
                let mut g = GasDensity { profile, f_b, norm: 1.0 };
                if let GasProfile::Cored { .. } = profile {
                    g.norm = 1.0 / quad.qags(|x| 4.0 * PI * x * x * g.shape(x) * d.rho(x), 0.0, c)?;
                }
                Some(g)
            }
        };
        let dm_frac = gas_density.map_or(1.0, |g| 1.0 - g.f_b);
        let rho_dm = |x: f64| dm_frac * d.rho(x);
        let dm = Cumulative::new(&rho_dm, &s, x_out, quad)?;
        let (pot, gas_part) = match gas_density {
            None => (None, None),
            Some(g) => {
                let gc = Cumulative::new(&|x| g.rho(&d, x), &s, x_out, quad)?;
                let pot = Cumulative::new(&|x| rho_dm(x) + g.rho(&d, x), &s, x_out, quad)?;
                let part = GasPart {
                    density: g,
                    dm_frac,
                    gas_mass: MassTable::new(&s, &gc.mass, &gc.m_out, "gas mass table")?,
                    pot_mass: MassTable::new(&s, &pot.mass, &pot.m_out, "total mass table")?,
                };
                (Some(pot), Some(Box::new(part)))
            }
        };
        let src = pot.as_ref().unwrap_or(&dm);
        let m_tot = dm.mass[n - 1] + dm.m_out[n - 1];
        let y: Vec<f64> = (0..n).map(|i| (dm.mass[i] / dm.m_out[i]).ln()).collect();
        let pot = PotentialTable::new(&s, src, "NFW potential table")?;
        let psi0 = pot.psi0;
        let tables = NfwTables {
            x_out,
            y_of_s: Table::new(&s, &y, "NFW mass table")?,
            s_of_y: Table::new(&y, &s, "NFW inverse mass table")?,
            pot,
        };
        Ok(Model { shape: Shape::Nfw(d, Box::new(tables)), m_tot, psi0, gas: gas_part, other: None })
    }

    /// This profile as a tracer of the potential of itself (and its gas) together with other
    /// matter of density `rho_other(x)` (same units), which must fall faster than x^-3: the
    /// source is tabulated on nodes from `TABLE_X_MIN` to `SHARED_X_OUT` (NFW: to the end of its
    /// tables, r_vir a node) and the potential built as for NFW. The profile's own mass and radii are
    /// unchanged; everything that reads the potential reads the shared one.
    fn with_other_matter(mut self, rho_other: &dyn Fn(f64) -> f64, quad: &mut Quad) -> Result<Model> {
        let x_out = match self.shape {
            Shape::Nfw(_, ref t) => t.x_out,
            _ => SHARED_X_OUT,
        };
        let s = match self.x_break() {
            Some(xb) => log_nodes(&[TABLE_X_MIN.ln(), xb.ln(), x_out.ln()]),
            None => log_nodes(&[TABLE_X_MIN.ln(), x_out.ln()]),
        };
        let src = |x: f64| self.rho(x) + self.rho_gas(x) + rho_other(x);
        let cum = Cumulative::new(&src, &s, x_out, quad)?;
        let pot = PotentialTable::new(&s, &cum, "shared potential table")?;
        let mass = MassTable::new(&s, &cum.mass, &cum.m_out, "shared mass table")?;
        // f64::MIN_POSITIVE floors the logarithm where the other matter has ended
        let ln_rho: Vec<f64> = s.iter().map(|&si| rho_other(si.exp()).max(f64::MIN_POSITIVE).ln()).collect();
        let ln_rho = Table::new(&s, &ln_rho, "density table of the other matter")?;
        self.psi0 = pot.psi0;
        self.other = Some(Box::new(OtherMatter { x_out, pot, mass, ln_rho }));
        Ok(self)
    }

    /// The dark matter's share of the NFW shape (1 without gas).
    fn dm_frac(&self) -> f64 {
        self.gas.as_ref().map_or(1.0, |g| g.dm_frac)
    }

    /// Mass inside x of the potential's source (dark matter, gas and other matter).
    fn mass_pot(&self, x: f64) -> f64 {
        if let Some(o) = &self.other {
            return o.mass.mass(x);
        }
        match &self.gas {
            Some(g) => g.pot_mass.mass(x),
            None => self.mass(x),
        }
    }

    /// Density of the potential's source.
    fn rho_pot(&self, x: f64) -> f64 {
        self.rho(x) + self.rho_gas(x) + self.other.as_ref().map_or(0.0, |o| o.ln_rho.eval(x.ln()).exp())
    }

    /// Gas density (0 without gas).
    fn rho_gas(&self, x: f64) -> f64 {
        match (&self.gas, &self.shape) {
            (Some(g), Shape::Nfw(d, _)) => g.density.rho(d, x),
            _ => 0.0,
        }
    }

    /// Gas pressure of hydrostatic equilibrium in the total potential,
    /// P(r) = int_r^inf rho_gas G M(<r') / r'^2 dr' (P -> 0 at infinity).
    fn gas_pressure(&self, quad: &mut Quad, x: f64) -> Result<f64> {
        let f = |xp: f64| self.rho_gas(xp) * self.mass_pot(xp) / (xp * xp);
        self.integrate_outwards(quad, &f, x)
    }

    /// int_x^inf f, split at r_vir and at the end of the NFW tables.
    fn integrate_outwards(&self, quad: &mut Quad, f: &dyn Fn(f64) -> f64, x: f64) -> Result<f64> {
        let mut lo = x;
        let mut sum = 0.0;
        if let Shape::Nfw(d, t) = &self.shape {
            for b in [d.c, t.x_out] {
                if lo < b {
                    sum += quad.qag(f, lo, b)?;
                    lo = b;
                }
            }
        }
        Ok(sum + quad.qagiu(f, lo)?)
    }

    fn rho(&self, x: f64) -> f64 {
        match &self.shape {
            // Plummer (1911): 3 / (4 pi) (1 + x^2)^(-5/2)
            Shape::Plummer => 3.0 / (4.0 * PI) * (1.0 + x * x).powf(-2.5),
            // Hernquist (1990, eq. 2): 1 / (2 pi x (1 + x)^3)
            Shape::Hernquist => 1.0 / (2.0 * PI * x * (1.0 + x).powi(3)),
            Shape::Nfw(d, _) => self.dm_frac() * d.rho(x),
        }
    }

    fn drho(&self, x: f64) -> f64 {
        match &self.shape {
            // d/dx of Plummer: -15 x / (4 pi) (1 + x^2)^(-7/2)
            Shape::Plummer => -15.0 * x / (4.0 * PI) * (1.0 + x * x).powf(-3.5),
            // d/dx of Hernquist: -(1 + 4x) / (2 pi x^2 (1 + x)^4)
            Shape::Hernquist => -(1.0 + 4.0 * x) / (2.0 * PI * x * x * (1.0 + x).powi(4)),
            Shape::Nfw(d, _) => self.dm_frac() * d.drho(x),
        }
    }

    fn d2rho(&self, x: f64) -> f64 {
        match &self.shape {
            // -15 / (4 pi) (1 - 6 x^2) (1 + x^2)^(-9/2)
            Shape::Plummer => -15.0 / (4.0 * PI) * (1.0 - 6.0 * x * x) * (1.0 + x * x).powf(-4.5),
            // (1 + 5x + 10x^2) / (pi x^3 (1 + x)^5)
            Shape::Hernquist => (1.0 + 5.0 * x + 10.0 * x * x) / (PI * x.powi(3) * (1.0 + x).powi(5)),
            Shape::Nfw(d, _) => self.dm_frac() * d.d2rho(x),
        }
    }

    fn mass(&self, x: f64) -> f64 {
        match &self.shape {
            // Plummer: M(r) = M r^3 / (r^2 + a^2)^(3/2)
            Shape::Plummer => x.powi(3) * (1.0 + x * x).powf(-1.5),
            // Hernquist (1990): M(r) = M r^2 / (r + a)^2
            Shape::Hernquist => (x / (1.0 + x)).powi(2),
            Shape::Nfw(_, t) => self.m_tot / (1.0 + (-t.y_of_s.eval(x.ln())).exp()),
        }
    }

    /// (Psi, Psi_0 - Psi) at x, the second accurate at small radii.
    fn psi_depth(&self, x: f64) -> (f64, f64) {
        if let Some(o) = &self.other {
            return o.pot.psi_depth(x);
        }
        match &self.shape {
            // Plummer: Psi = G M / sqrt(r^2 + a^2)
            Shape::Plummer => {
                let q = (1.0 + x * x).sqrt();
                (1.0 / q, x * x / (q * (1.0 + q)))
            }
            // Hernquist (1990): Psi = G M / (r + a)
            Shape::Hernquist => (1.0 / (1.0 + x), x / (1.0 + x)),
            Shape::Nfw(_, t) => t.pot.psi_depth(x),
        }
    }

    /// d^2 Psi / dx^2 = -4 pi G rho + 2 G M / r^3 (from d Psi / dr = -G M / r^2).
    fn d2psi(&self, x: f64) -> f64 {
        match &self.shape {
            _ if self.other.is_some() => -4.0 * PI * self.rho_pot(x) + 2.0 * self.mass_pot(x) / x.powi(3),
            Shape::Plummer => (2.0 * x * x - 1.0) * (1.0 + x * x).powf(-2.5),
            Shape::Hernquist => 2.0 / (1.0 + x).powi(3),
            Shape::Nfw(..) => -4.0 * PI * self.rho_pot(x) + 2.0 * self.mass_pot(x) / x.powi(3),
        }
    }

    /// Radius where the relative potential is `psi`, given also `depth` = Psi_0 - psi.
    fn x_of_psi(&self, psi: f64, depth: f64) -> f64 {
        if let Some(o) = &self.other {
            return o.pot.x_of_psi(psi, depth);
        }
        match &self.shape {
            // r^2 = (1 / Psi^2 - 1) = depth (1 + Psi) / Psi^2
            Shape::Plummer => (depth * (1.0 + psi)).sqrt() / psi,
            Shape::Hernquist => depth / psi,
            Shape::Nfw(_, t) => t.pot.x_of_psi(psi, depth),
        }
    }

    /// Radius enclosing mass `m` (0 < m < m_tot).
    fn x_of_mass(&self, m: f64) -> f64 {
        match &self.shape {
            // Plummer: r = a (m^(-2/3) - 1)^(-1/2)
            Shape::Plummer => 1.0 / (m.powf(-2.0 / 3.0) - 1.0).sqrt(),
            // Hernquist: r = a sqrt(m) / (1 - sqrt(m))
            Shape::Hernquist => m.sqrt() / (1.0 - m.sqrt()),
            Shape::Nfw(_, t) => t.s_of_y.eval((m / (self.m_tot - m)).ln()).exp(),
        }
    }

    /// Radius where rho'' jumps (r_vir of the truncated NFW halo).
    fn x_break(&self) -> Option<f64> {
        match &self.shape {
            Shape::Nfw(d, _) => Some(d.c),
            _ => None,
        }
    }

    /// Radius whose potential sets the bottom of the energy grid.
    fn x_far(&self) -> f64 {
        if let Some(o) = &self.other {
            return o.x_out;
        }
        match &self.shape {
            Shape::Nfw(_, t) => t.x_out,
            _ => DF_X_FAR,
        }
    }

    /// d^2 rho / d Psi^2 at x by the chain rule with Psi' = -G M / r^2:
    /// (rho'' - rho' Psi'' / Psi') / Psi'^2.
    fn d2rho_dpsi2(&self, x: f64) -> f64 {
        let dpsi = -self.mass_pot(x) / (x * x);
        let v = (self.d2rho(x) - self.drho(x) * self.d2psi(x) / dpsi) / (dpsi * dpsi);
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }

    /// Eddington's formula (Binney & Tremaine 2008, eq. 4.46b) at relative energy `e`
    /// (`depth` = Psi_0 - e):
    /// f(E) = 1 / (sqrt(8) pi^2) [int_0^E d^2rho/dPsi^2 dPsi / sqrt(E - Psi)
    ///        + (1 / sqrt(E)) (drho/dPsi)_{Psi=0}],
    /// with Psi = E - u^2, so the integral is int_0^sqrt(E) 2 d^2rho/dPsi^2 du. The boundary
    /// term vanishes for all three profiles: drho/dPsi -> 0 as Psi -> 0 whenever rho falls
    /// faster than 1/r, which any finite-mass profile does.
    fn eddington(&self, quad: &mut Quad, e: f64, depth: f64) -> Result<f64> {
        let integrand = |u: f64| {
            let psi = e - u * u;
            if !(psi > 0.0) {
                return 0.0;
            }
            2.0 * self.d2rho_dpsi2(self.x_of_psi(psi, depth + u * u))
        };
        let u_max = e.sqrt();
        let mut pts = vec![0.0];
        if let Some(xb) = self.x_break() {
            let psi_b = self.psi_depth(xb).0;
            if e > psi_b {
                pts.push((e - psi_b).sqrt());
            }
        }
        pts.push(u_max);
        let mut sum = 0.0;
        for w in pts.windows(2) {
            sum += quad.qag(integrand, w[0], w[1])?;
        }
        Ok(sum / (8f64.sqrt() * PI * PI))
    }

    /// sigma_r^2 = (1 / rho) int_r^inf rho G M / r'^2 dr' (isotropic Jeans equation, Binney &
    /// Tremaine 2008, eq. 4.216 with beta = 0).
    fn sigma2_jeans(&self, quad: &mut Quad, x: f64) -> Result<f64> {
        let rho = self.rho(x);
        if !(rho > 0.0) {
            return Ok(0.0);
        }
        let f = |xp: f64| self.rho(xp) * self.mass_pot(xp) / (xp * xp);
        Ok(self.integrate_outwards(quad, &f, x)? / rho)
    }

    /// W = -G int_0^inf M(r) rho(r) 4 pi r dr.
    fn potential_energy(&self, quad: &mut Quad) -> Result<f64> {
        Ok(match &self.shape {
            // Plummer: W = -3 pi G M^2 / (32 a)
            Shape::Plummer => -3.0 * PI / 32.0,
            // Hernquist (1990): W = -G M^2 / (6 a)
            Shape::Hernquist => -1.0 / 6.0,
            Shape::Nfw(d, t) => {
                let f = |x: f64| 4.0 * PI * x * self.mass(x) * self.rho(x);
                -(quad.qags(f, 0.0, d.c)? + quad.qag(f, d.c, t.x_out)? + quad.qagiu(f, t.x_out)?)
            }
        })
    }
}

// ------------------------------------------------------------------------------------------
// Distribution function table

/// f on the nodes z of one energy segment: ln f splined over the run of positive nodes at the
/// top (if it has at least four), f interpolated linearly below it.
struct Segment {
    z: Vec<f64>,
    f: Vec<f64>,
    first_positive: usize,
    ln_f: Option<Table>,
}

impl Segment {
    fn new(z: Vec<f64>, f: Vec<f64>) -> Result<Segment> {
        let first_positive = f.iter().rposition(|&v| !(v > 0.0)).map_or(0, |i| i + 1);
        let ln_f = if z.len() - first_positive >= 4 {
            let ln: Vec<f64> = f[first_positive..].iter().map(|v| v.ln()).collect();
            Some(Table::new(&z[first_positive..], &ln, "distribution function table")?)
        } else {
            None
        };
        Ok(Segment { z, f, first_positive, ln_f })
    }

    fn eval(&self, z: f64) -> f64 {
        let k = self.first_positive;
        if let Some(t) = &self.ln_f {
            if k == 0 || z >= self.z[k] {
                return t.eval(z).exp();
            }
        }
        let last = self.z.len() - 1;
        if z <= self.z[0] {
            return self.f[0];
        }
        if z >= self.z[last] {
            return self.f[last];
        }
        let i = self.z.partition_point(|&v| v <= z).clamp(1, last);
        let w = (z - self.z[i - 1]) / (self.z[i] - self.z[i - 1]);
        self.f[i - 1] + w * (self.f[i] - self.f[i - 1])
    }
}

/// Largest negative f tolerated as quadrature noise, relative to the largest f of its
/// segment; anything more negative means the profile has no isotropic equilibrium.
const DF_NEGATIVE_TOL: f64 = 1e-6;

/// Clamp negative values of `f` to 0, counting them into `negative`; fail if one is more
/// negative than `DF_NEGATIVE_TOL` times the largest value.
fn clamp_df(f: &mut [f64], z: &[f64], negative: &mut usize) -> Result<()> {
    let f_max = f.iter().copied().fold(0.0, f64::max);
    let (i_min, f_min) =
        f.iter().copied().enumerate().fold((0, f64::MAX), |b, (i, v)| if v < b.1 { (i, v) } else { b });
    if f_min < -DF_NEGATIVE_TOL * f_max {
        return Err(SimError::Usage(format!(
            "the isotropic distribution function of this profile is negative (f / f_max = \
             {:.2e} at ln(E / (Psi_0 - E)) = {:.3}): it has no isotropic equilibrium; \
             for NFW, use a larger --r-decay (0.1 r_vir is the usual choice)",
            f_min / f_max,
            z[i_min]
        )));
    }
    for v in f.iter_mut() {
        if *v < 0.0 {
            *negative += 1;
            *v = 0.0;
        }
    }
    Ok(())
}

/// f(E) tabulated against X = ln(E / (Psi_0 - E)): logarithmic in E at low energy and in
/// Psi_0 - E near the centre, where cuspy profiles have f ∝ (Psi_0 - E)^(-5/2), so that ln f
/// is nearly linear in X at both ends; splined in ln f, extended linearly in X beyond the
/// nodes. Where d^2rho/dPsi^2 jumps (at X_b = X(Psi(r_vir)) for truncated NFW), f has a
/// sqrt(E - E_b) term just above E_b: there a second segment takes nodes uniform in
/// sqrt(X - X_b), in which f is smooth.
struct DfTable {
    lower: Segment,
    upper: Option<(f64, Segment)>,
    x_hi: f64,
    ln_f_hi: f64,
    slope_hi: f64,
    negative: usize,
}

impl DfTable {
    fn new(model: &Model, quad: &mut Quad) -> Result<DfTable> {
        let logit = |(psi, depth): (f64, f64)| (psi / depth).ln();
        let x_lo = logit(model.psi_depth(model.x_far()));
        let x_hi = logit(model.psi_depth(DF_X_INNER));
        let dx = (x_hi - x_lo) / (N_ENERGY - 1) as f64;
        let x_b = model
            .x_break()
            .map(|xb| logit(model.psi_depth(xb)))
            .filter(|&xb| xb > x_lo + 4.0 * dx && xb < x_hi - 4.0 * dx);
        let mut negative = 0;
        let mut f_at = |x: f64| -> Result<f64> {
            let e = model.psi0 / (1.0 + (-x).exp());
            let depth = model.psi0 / (1.0 + x.exp());
            model.eddington(quad, e, depth)
        };
        // below a break, f is smooth but strongly curved (d^2rho/dPsi^2 changes sign near
        // r_vir): four times finer nodes there
        let (x_top, dx_lo) = x_b.map_or((x_hi, dx), |xb| (xb, 0.25 * dx));
        let n_lo = (((x_top - x_lo) / dx_lo).round() as usize).max(4);
        let mut z = Vec::with_capacity(n_lo + 1);
        let mut f = Vec::with_capacity(n_lo + 1);
        for j in 0..=n_lo {
            let x = x_lo + (x_top - x_lo) * j as f64 / n_lo as f64;
            z.push(x);
            f.push(f_at(x)?);
        }
        clamp_df(&mut f, &z, &mut negative)?;
        let lower = Segment::new(z, f)?;
        let mut upper = None;
        if let Some(xb) = x_b {
            let xi_max = (x_hi - xb).sqrt();
            let mut z = Vec::with_capacity(N_ENERGY);
            let mut f = Vec::with_capacity(N_ENERGY);
            for j in 0..N_ENERGY {
                let xi = xi_max * j as f64 / (N_ENERGY - 1) as f64;
                z.push(xi);
                f.push(f_at(xb + xi * xi)?);
            }
            let xs: Vec<f64> = z.iter().map(|xi| xb + xi * xi).collect();
            clamp_df(&mut f, &xs, &mut negative)?;
            upper = Some((xb, Segment::new(z, f)?));
        }
        // d ln f / dX at the top node (d/dX = d/dxi / (2 xi) on the upper segment)
        let (ln_f_hi, slope_hi) = match &upper {
            Some((_, Segment { ln_f: Some(t), .. })) => (t.y1, t.d1 / (2.0 * t.x1)),
            None => match &lower.ln_f {
                Some(t) => (t.y1, t.d1),
                None => (f64::NEG_INFINITY, 0.0),
            },
            _ => (f64::NEG_INFINITY, 0.0),
        };
        if !(ln_f_hi > f64::NEG_INFINITY) {
            return Err(physics("the Eddington distribution function vanishes at the centre".into()));
        }
        Ok(DfTable { lower, upper, x_hi, ln_f_hi, slope_hi, negative })
    }

    /// f at relative energy `e` with `depth` = Psi_0 - e (dimensionless); 0 outside
    /// 0 < e < Psi_0, where there are no bound orbits.
    fn eval(&self, e: f64, depth: f64) -> f64 {
        if !(e > 0.0) {
            return 0.0;
        }
        if !(depth > 0.0) {
            return 0.0;
        }
        let x = (e / depth).ln();
        if x > self.x_hi {
            return (self.ln_f_hi + self.slope_hi * (x - self.x_hi)).exp();
        }
        match &self.upper {
            Some((xb, seg)) if x > *xb => seg.eval((x - xb).sqrt()),
            _ => self.lower.eval(x),
        }
    }
}

// ------------------------------------------------------------------------------------------
// The halo

/// An equilibrium spherical halo: profile, potential and tabulated isotropic distribution
/// function, in internal units.
pub struct Halo {
    profile: Profile,
    mass: f64,
    a: f64,
    g: f64,
    model: Model,
    df: DfTable,
}

impl std::fmt::Debug for Halo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Halo")
            .field("profile", &self.profile)
            .field("mass", &self.mass)
            .field("scale_radius", &self.a)
            .field("g", &self.g)
            .field("total_mass", &self.total_mass())
            .finish_non_exhaustive()
    }
}

impl Halo {
    /// Build the halo of `profile` with mass `mass` (the virial mass for NFW), scale radius
    /// `scale_radius` and gravitational constant `g`: tabulates f(E) (and the NFW profile).
    pub fn new(profile: Profile, mass: f64, scale_radius: f64, g: f64) -> Result<Halo> {
        check_scales(mass, scale_radius, g)?;
        profile.validate()?;
        let mut quad = Quad::new()?;
        let model = Model::new(profile, &mut quad)?;
        let df = DfTable::new(&model, &mut quad)?;
        Ok(Halo { profile, mass, a: scale_radius, g, model, df })
    }

    /// A truncated NFW halo of M_200 = `m200` (dark matter and gas together), r_s =
    /// `scale_radius`, with a gas halo of `f_b` M_200 inside r_200 in the same potential: the
    /// dark matter is (1 - f_b) of the NFW shape and its distribution function is the Eddington
    /// inversion of its density in the potential of dark matter and gas (Binney & Tremaine
    /// 2008, eq. 4.46b, which holds for any tracer of a given potential). `Halo::sample` then
    /// draws the dark matter alone.
    pub fn nfw_with_gas(
        profile: Profile,
        gas: GasProfile,
        f_b: f64,
        m200: f64,
        scale_radius: f64,
        g: f64,
    ) -> Result<Halo> {
        let Profile::Nfw { concentration, r_decay_over_rs } = profile else {
            return Err(SimError::Usage("a gas halo needs the NFW profile".into()));
        };
        if !(f_b > 0.0 && f_b < 1.0) {
            return Err(SimError::Usage(format!("--baryon-fraction {f_b}: must lie in (0, 1)")));
        }
        if let GasProfile::Cored { core_over_rs } = gas {
            if !(core_over_rs > 0.0 && core_over_rs.is_finite()) {
                return Err(SimError::Usage(format!("--core-radius: must be positive (got {core_over_rs} r_s)")));
            }
        }
        check_scales(m200, scale_radius, g)?;
        profile.validate()?;
        let mut quad = Quad::new()?;
        let d = NfwDensity::new(concentration, r_decay_over_rs);
        let model = Model::nfw(d, Some((gas, f_b)), &mut quad)?;
        let df = DfTable::new(&model, &mut quad)?;
        Ok(Halo { profile, mass: m200, a: scale_radius, g, model, df })
    }

    /// The same profile as a tracer of the potential of itself together with other matter of
    /// spherical density `rho_other(r)` [internal mass / length^3, r in internal lengths]:
    /// its isotropic distribution function is the Eddington inversion of its density in the
    /// shared potential (Binney & Tremaine 2008, eq. 4.46b, which holds for any tracer of a
    /// given potential). Mass, radii and `sample`'s positions are the profile's own; `psi`,
    /// `df`, `total_enclosed_mass` and `sample`'s speeds are those of the shared potential.
    pub fn sharing_potential(&self, rho_other: &dyn Fn(f64) -> f64) -> Result<Halo> {
        if self.model.gas.is_some() {
            return Err(physics("a halo with gas cannot share its potential with other matter".into()));
        }
        let mut quad = Quad::new()?;
        let unit = self.a.powi(3) / self.mass;
        let model =
            Model::new(self.profile, &mut quad)?.with_other_matter(&|x| rho_other(x * self.a) * unit, &mut quad)?;
        let df = DfTable::new(&model, &mut quad)?;
        Ok(Halo { profile: self.profile, mass: self.mass, a: self.a, g: self.g, model, df })
    }

    /// Gas density rho_gas(r) [internal mass / length^3] (0 for a halo without gas).
    pub fn gas_density(&self, r: f64) -> f64 {
        self.model.rho_gas(r / self.a) * self.mass / self.a.powi(3)
    }

    /// Gas mass inside r (0 without gas).
    pub fn gas_enclosed_mass(&self, r: f64) -> f64 {
        match &self.model.gas {
            Some(g) if r > 0.0 => g.gas_mass.mass(r / self.a) * self.mass,
            _ => 0.0,
        }
    }

    /// Total gas mass, the tail beyond r_200 included (0 without gas).
    pub fn gas_total_mass(&self) -> f64 {
        self.model.gas.as_ref().map_or(0.0, |g| g.gas_mass.total * self.mass)
    }

    /// Radius enclosing gas mass `m` (0 < m < `gas_total_mass`).
    pub fn gas_radius_of_mass(&self, m: f64) -> Result<f64> {
        let Some(g) = &self.model.gas else {
            return Err(physics("this halo has no gas".into()));
        };
        Ok(g.gas_mass.x_of_mass(m / self.mass) * self.a)
    }

    /// Mass of dark matter and gas inside r.
    pub fn total_enclosed_mass(&self, r: f64) -> f64 {
        if !(r > 0.0) {
            return 0.0;
        }
        self.model.mass_pot(r / self.a) * self.mass
    }

    /// Gas pressure of hydrostatic equilibrium in the total potential,
    /// P(r) = int_r^inf rho_gas(r') G M(<r') / r'^2 dr' [internal mass / (length velocity^-2)],
    /// by GSL quadrature.
    pub fn gas_pressure(&self, r: f64) -> Result<f64> {
        let mut quad = Quad::new()?;
        let p = self.model.gas_pressure(&mut quad, r / self.a)?;
        Ok(p * self.g * self.mass * self.mass / self.a.powi(4))
    }

    /// Scale radius a (r_s for NFW).
    pub fn scale_radius(&self) -> f64 {
        self.a
    }

    /// The profile.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    /// Potential unit G M / a [internal velocity^2].
    fn psi_unit(&self) -> f64 {
        self.g * self.mass / self.a
    }

    /// Density rho(r) [internal mass / length^3] (formulas at `Profile`).
    pub fn density(&self, r: f64) -> f64 {
        self.model.rho(r / self.a) * self.mass / self.a.powi(3)
    }

    /// Enclosed mass M(r): Plummer M r^3 / (r^2 + a^2)^(3/2); Hernquist (1990) M r^2 /
    /// (r + a)^2; truncated NFW by quadrature, splined in ln r.
    pub fn enclosed_mass(&self, r: f64) -> f64 {
        if !(r > 0.0) {
            return 0.0;
        }
        self.model.mass(r / self.a) * self.mass
    }

    /// Total mass: M for Plummer and Hernquist; for truncated NFW the virial mass plus the
    /// tail beyond r_vir (by quadrature).
    pub fn total_mass(&self) -> f64 {
        self.model.m_tot * self.mass
    }

    /// Relative potential Psi(r) = -Phi(r) > 0 [internal velocity^2]: Plummer
    /// G M / sqrt(r^2 + a^2); Hernquist (1990) G M / (r + a); truncated NFW
    /// Psi = G M(r) / r + G int_r^inf 4 pi r' rho dr' by quadrature, splined.
    pub fn psi(&self, r: f64) -> f64 {
        self.model.psi_depth(r.abs() / self.a).0 * self.psi_unit()
    }

    /// Central relative potential Psi(0).
    pub fn psi_centre(&self) -> f64 {
        self.model.psi0 * self.psi_unit()
    }

    /// Radius enclosing half of `total_mass`: Plummer a / sqrt(2^(2/3) - 1); Hernquist (1990)
    /// (1 + sqrt 2) a; NFW from the inverse of the tabulated M(r).
    pub fn half_mass_radius(&self) -> f64 {
        let x = match self.model.shape {
            Shape::Plummer => 1.0 / (2f64.powf(2.0 / 3.0) - 1.0).sqrt(),
            Shape::Hernquist => 1.0 + 2f64.sqrt(),
            Shape::Nfw(..) => self.model.x_of_mass(0.5 * self.model.m_tot),
        };
        x * self.a
    }

    /// Tabulated isotropic distribution function f(E) [internal mass / (length^3
    /// velocity^3)] at relative energy E = Psi - v^2 / 2, from Eddington's formula (Binney &
    /// Tremaine 2008, eq. 4.46b); 0 unless 0 < E < Psi(0).
    pub fn df(&self, e: f64) -> f64 {
        let eu = e / self.psi_unit();
        let vg3 = self.psi_unit().powf(1.5);
        self.df.eval(eu, self.model.psi0 - eu) * self.mass / (self.a.powi(3) * vg3)
    }

    /// Number of energy nodes where the Eddington quadrature gave f < 0 (clamped to 0).
    pub fn df_negative_count(&self) -> usize {
        self.df.negative
    }

    /// Radial velocity dispersion sigma_r(r) (not squared) of the isotropic Jeans equation:
    /// sigma_r^2 = (1 / rho) int_r^inf rho G M / r'^2 dr' (Binney & Tremaine 2008, eq. 4.216
    /// with beta = 0), by GSL quadrature.
    pub fn sigma_r_jeans(&self, r: f64) -> Result<f64> {
        let mut quad = Quad::new()?;
        let s2 = self.model.sigma2_jeans(&mut quad, r / self.a)?;
        Ok((s2 * self.psi_unit()).sqrt())
    }

    /// Potential energy W = -G int_0^inf M(r) rho(r) 4 pi r dr of the whole profile:
    /// Plummer -3 pi G M^2 / (32 a); Hernquist (1990) -G M^2 / (6 a); NFW by quadrature.
    pub fn potential_energy_analytic(&self) -> Result<f64> {
        let mut quad = Quad::new()?;
        Ok(self.model.potential_energy(&mut quad)? * self.g * self.mass * self.mass / self.a)
    }

    /// Default sampling radius: 100 a for Plummer and Hernquist; for NFW the end of the tables,
    /// beyond which the tail holds a negligible mass (all of `total_mass` is sampled).
    pub fn default_r_max(&self) -> f64 {
        match &self.model.shape {
            Shape::Nfw(_, t) => t.x_out * self.a,
            _ => DEFAULT_R_MAX_OVER_A * self.a,
        }
    }

    /// Sample `n` particles inside `r_max` (`None`: `default_r_max`; NFW values beyond the
    /// default are reduced to it). Each particle has mass M(r_max) / n, so the sample follows
    /// rho(r) for r < r_max; velocities come from the untruncated f(E). Radii invert
    /// M(r) / M(r_max) at a uniform deviate; speeds v = w sqrt(2 Psi) with
    /// p(w) ∝ w^2 f(Psi (1 - w^2)) by rejection under a bound from a grid scan refined by
    /// golden section, times 1.05, raised whenever a trial exceeds it.
    pub fn sample(&self, n: usize, r_max: Option<f64>, seed: u64) -> Result<(Particles, SampleStats)> {
        if n == 0 {
            return Err(SimError::Usage("--n must be at least 1".into()));
        }
        let r_max = r_max.unwrap_or_else(|| self.default_r_max());
        if !(r_max > 0.0 && r_max.is_finite()) {
            return Err(SimError::Usage(format!("--r-max {r_max}: must be positive")));
        }
        let r_max = match self.model.shape {
            Shape::Nfw(..) => r_max.min(self.default_r_max()),
            _ => r_max,
        };
        let m_max = self.model.mass(r_max / self.a);
        let mut rg = rng(seed)?;
        let grid = bound_grid();
        let v_g = self.psi_unit().sqrt();
        let mut all = Common::with_len(n);
        let mut tally = Tally::default();
        for k in 0..n {
            let m = m_max * rg.uniform_pos();
            let x = self.model.x_of_mass(m).min(r_max / self.a);
            all.pos[k] = random_unit_vector(&mut rg) * (x * self.a);
            let w = self.draw_w(&mut rg, x, &grid, &mut tally)?;
            let psi = self.model.psi_depth(x).0;
            all.vel[k] = random_unit_vector(&mut rg) * (w * (2.0 * psi).sqrt() * v_g);
        }
        let particle_mass = m_max * self.mass / n as f64;
        all.mass.iter_mut().for_each(|m| *m = particle_mass);
        let (mut cp, mut cv) = (Vec3::zeros(), Vec3::zeros());
        for k in 0..n {
            cp += all.pos[k];
            cv += all.vel[k];
        }
        cp /= n as f64;
        cv /= n as f64;
        for k in 0..n {
            all.pos[k] -= cp;
            all.vel[k] -= cv;
        }
        let stats = SampleStats {
            r_max,
            sampled_mass: m_max * self.mass,
            particle_mass,
            df_negative: self.df.negative,
            speed_trials: tally.trials,
            bound_raises: tally.raises,
            com_pos: cp,
            com_vel: cv,
        };
        let p = Particles::new(0, all, Gas::with_len(0));
        Ok((p, stats))
    }

    /// Draw w = v / v_esc in (0, 1) at radius x (units of a) from p(w) ∝ w^2 f(Psi (1 - w^2))
    /// by rejection.
    fn draw_w(&self, rg: &mut rgsl::Rng, x: f64, grid: &[f64], tally: &mut Tally) -> Result<f64> {
        let (psi, depth) = self.model.psi_depth(x);
        let p = |w: f64| {
            let w2 = w * w;
            w2 * self.df.eval(psi - psi * w2, depth + psi * w2)
        };
        let mut bound = speed_bound(&p, grid);
        if !(bound > 0.0 && bound.is_finite()) {
            return Err(physics(format!("the distribution function vanishes at r = {} a: no speed can be drawn", x)));
        }
        for _ in 0..MAX_TRIALS {
            tally.trials += 1;
            let w = rg.uniform_pos();
            let y = rg.uniform() * bound;
            let pw = p(w);
            if pw > bound {
                tally.raises += 1;
                bound = pw * BOUND_MARGIN;
                continue;
            }
            if y < pw {
                return Ok(w);
            }
        }
        Err(physics(format!("speed rejection sampling at r = {x} a did not accept in {MAX_TRIALS} trials")))
    }
}

/// Mass, scale radius and G must be positive and finite.
fn check_scales(mass: f64, scale_radius: f64, g: f64) -> Result<()> {
    if !(mass > 0.0 && mass.is_finite()) {
        return Err(SimError::Usage(format!("--mass {mass}: must be positive")));
    }
    if !(scale_radius > 0.0 && scale_radius.is_finite()) {
        return Err(SimError::Usage(format!("--scale-radius {scale_radius}: the scale radius must be positive")));
    }
    if !(g > 0.0 && g.is_finite()) {
        return Err(SimError::Usage(format!("gravitational constant {g}: must be positive")));
    }
    Ok(())
}

/// Rejection-sampling counters.
#[derive(Default)]
struct Tally {
    trials: u64,
    raises: u64,
}

/// Abscissae scanned for the maximum of the speed distribution: w = 2^-30 .. 2^-5
/// geometrically (the peak sits at small w near a cusp) and k / 16 uniformly.
fn bound_grid() -> Vec<f64> {
    let mut g: Vec<f64> = (5..=30).rev().map(|k| 0.5f64.powi(k)).collect();
    g.extend((1..16).map(|k| k as f64 / 16.0));
    g
}

/// An upper bound of p on (0, 1): its maximum over `grid`, refined by golden-section search
/// between the neighbours of the best node, times `BOUND_MARGIN`.
fn speed_bound(p: &impl Fn(f64) -> f64, grid: &[f64]) -> f64 {
    let mut best_i = 0;
    let mut best = f64::MIN;
    for (i, &w) in grid.iter().enumerate() {
        let v = p(w);
        if v > best {
            best = v;
            best_i = i;
        }
    }
    let mut lo = if best_i == 0 { 0.0 } else { grid[best_i - 1] };
    let mut hi = grid.get(best_i + 1).copied().unwrap_or(1.0);
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (hi - r * (hi - lo), lo + r * (hi - lo));
    let (mut fc, mut fd) = (p(c), p(d));
    for _ in 0..GOLDEN_STEPS {
        if fc > fd {
            hi = d;
            d = c;
            fd = fc;
            c = hi - r * (hi - lo);
            fc = p(c);
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + r * (hi - lo);
            fd = p(d);
        }
        best = best.max(fc).max(fd);
    }
    best * BOUND_MARGIN
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::SQRT_2;

    /// int_a^b f by GSL QAG, for the checks.
    fn integrate(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
        let mut ws = IntegrationWorkspace::new(2000).unwrap();
        ws.qag(f, a, b, 0.0, 1e-9, 2000, GaussKronrodRule::Gauss41).unwrap().0
    }

    /// rho(r) = 4 pi int_0^sqrt(2 Psi) f(Psi - v^2 / 2) v^2 dv.
    fn density_from_df(psi: f64, f: impl Fn(f64) -> f64) -> f64 {
        let v_esc = (2.0 * psi).sqrt();
        4.0 * PI * integrate(|v| f(psi - 0.5 * v * v) * v * v, 0.0, v_esc)
    }

    /// Hernquist (1990) eq. 17.
    fn hernquist_df(e: f64, g: f64, m: f64, a: f64) -> f64 {
        let vg = (g * m / a).sqrt();
        let q2 = a * e / (g * m);
        let q = q2.sqrt();
        m / (8.0 * SQRT_2 * PI.powi(3) * a.powi(3) * vg.powi(3))
            * (1.0 - q2).powf(-2.5)
            * (3.0 * q.asin() + q * (1.0 - q2).sqrt() * (1.0 - 2.0 * q2) * (8.0 * q2 * q2 - 8.0 * q2 - 3.0))
    }

    /// Plummer f(E) = 24 sqrt(2) / (7 pi^3) a^2 / (G^5 M^4) E^(7/2) (Binney & Tremaine 2008,
    /// eq. 4.83 form).
    fn plummer_df(e: f64, g: f64, m: f64, a: f64) -> f64 {
        24.0 * SQRT_2 / (7.0 * PI.powi(3)) * a * a / (g.powi(5) * m.powi(4)) * e.powf(3.5)
    }

    /// Hernquist (1990) eq. 10, isotropic sigma_r^2.
    fn hernquist_sigma2(r: f64, g: f64, m: f64, a: f64) -> f64 {
        let x = r / a;
        g * m / (12.0 * a)
            * (12.0 * x * (1.0 + x).powi(3) * ((1.0 + x) / x).ln()
                - x / (1.0 + x) * (25.0 + 52.0 * x + 42.0 * x * x + 12.0 * x.powi(3)))
    }

    fn hernquist_rho(r: f64, m: f64, a: f64) -> f64 {
        m * a / (2.0 * PI * r * (r + a).powi(3))
    }

    fn plummer_rho(r: f64, m: f64, a: f64) -> f64 {
        3.0 * m / (4.0 * PI * a.powi(3)) * (1.0 + r * r / (a * a)).powf(-2.5)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a / b - 1.0).abs()
    }

    #[test]
    fn hernquist_df_matches_closed_form() {
        // non-unit units, to check the scalings too
        let (g, m, a) = (43007.1, 0.37, 2.5);
        let h = Halo::new(Profile::Hernquist, m, a, g).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..=400 {
            let q2 = 10f64.powf(-3.0 + (0.99f64.log10() + 3.0) * k as f64 / 400.0);
            let e = q2 * g * m / a;
            worst = worst.max(rel(h.df(e), hernquist_df(e, g, m, a)));
        }
        eprintln!("Hernquist: max relative DF error {worst:.3e}");
        assert!(worst < 1e-3, "{worst}");
        assert_eq!(h.df_negative_count(), 0);
        assert_eq!(h.df(-1.0), 0.0);
    }

    /// A Hernquist tracer in the potential of itself and k times its own profile: Psi is
    /// (1 + k) times its own, so Eddington's formula gives f_k(E) = (1 + k)^(-3/2) f_H(E / (1 +
    /// k)) with f_H the closed form (Hernquist 1990, eq. 17), which the shared-potential
    /// tables must reproduce; the shared potential and mass too.
    #[test]
    fn tracer_in_a_deeper_potential_matches_scaled_closed_form() {
        let (g, m, a, k) = (43007.1, 0.37, 2.5, 1.7);
        let own = Halo::new(Profile::Hernquist, m, a, g).unwrap();
        let h = own.sharing_potential(&|r| k * own.density(r)).unwrap();
        let c = 1.0 + k;
        let mut worst: f64 = 0.0;
        for j in 0..=400 {
            let q2 = 10f64.powf(-3.0 + (0.99f64.log10() + 3.0) * j as f64 / 400.0);
            let e = c * q2 * g * m / a;
            worst = worst.max(rel(h.df(e), c.powf(-1.5) * hernquist_df(e / c, g, m, a)));
        }
        eprintln!("Hernquist tracer in (1 + {k}) x its potential: max relative DF error {worst:.3e}");
        assert!(worst < 1e-3, "{worst}");
        assert_eq!(h.df_negative_count(), 0);
        for r in [0.01, 0.5, 2.5, 30.0, 400.0] {
            assert!(rel(h.psi(r), c * g * m / (r + a)) < 1e-6, "Psi at r = {r}");
            assert!(rel(h.total_enclosed_mass(r), c * own.enclosed_mass(r)) < 1e-6, "M at r = {r}");
            assert_eq!(h.enclosed_mass(r), own.enclosed_mass(r));
        }
    }

    #[test]
    fn plummer_df_matches_closed_form() {
        let (g, m, a) = (1.0, 1.0, 1.0);
        let h = Halo::new(Profile::Plummer, m, a, g).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..=300 {
            let e = 10f64.powf(-3.0 + (0.999f64.log10() + 3.0) * k as f64 / 300.0);
            worst = worst.max(rel(h.df(e), plummer_df(e, g, m, a)));
        }
        eprintln!("Plummer: max relative DF error {worst:.3e}");
        assert!(worst < 1e-3, "{worst}");
        // the closed form's normalisation: it gives back the Plummer density
        for r in [0.01, 0.3, 1.0, 3.0, 20.0] {
            let psi = g * m / (r * r + a * a).sqrt();
            let rho = density_from_df(psi, |e| plummer_df(e, g, m, a));
            assert!(rel(rho, plummer_rho(r, m, a)) < 1e-8, "r = {r}");
        }
    }

    /// The key test: integrating the tabulated f over velocities gives back the profile.
    #[test]
    fn density_recovered_from_df_for_every_profile() {
        let (g, m, a) = (1.0, 1.0, 1.0);
        let radii = [0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0];
        for (name, profile) in [("Plummer", Profile::Plummer), ("Hernquist", Profile::Hernquist)] {
            let h = Halo::new(profile, m, a, g).unwrap();
            let mut worst: f64 = 0.0;
            for r in radii {
                let rho_ref = match profile {
                    Profile::Plummer => plummer_rho(r, m, a),
                    _ => hernquist_rho(r, m, a),
                };
                worst = worst.max(rel(density_from_df(h.psi(r), |e| h.df(e)), rho_ref));
            }
            eprintln!("{name}: max density-recovery error {worst:.3e}");
            assert!(worst < 1e-3, "{name}: {worst}");
        }
        let c = 10.0;
        let h = Halo::new(Profile::nfw(c), m, a, g).unwrap();
        let m_c = c.ln_1p() - c / (1.0 + c);
        let rho_nfw = |r: f64| m / (4.0 * PI * m_c * a.powi(3)) / (r / a * (1.0 + r / a).powi(2));
        let mut worst: f64 = 0.0;
        for r in [0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 9.0, 10.0] {
            let e = rel(density_from_df(h.psi(r), |e| h.df(e)), rho_nfw(r));
            worst = worst.max(e);
        }
        eprintln!(
            "NFW c = 10: max density-recovery error {worst:.3e} (r <= r_vir), {} negative DF nodes",
            h.df_negative_count()
        );
        assert!(worst < 1e-3, "NFW: {worst}");
        // in the tail too
        let mut worst_tail: f64 = 0.0;
        for r in [11.0, 13.0, 16.0, 20.0] {
            let e = rel(density_from_df(h.psi(r), |e| h.df(e)), h.density(r));
            worst_tail = worst_tail.max(e);
        }
        eprintln!("NFW c = 10: max density-recovery error {worst_tail:.3e} (tail)");
        assert!(worst_tail < 1e-2, "NFW tail: {worst_tail}");
    }

    #[test]
    fn nfw_mass_and_potential_match_closed_forms_inside_r_vir() {
        let (g, m, a, c) = (2.0, 3.0, 0.5, 12.0);
        let h = Halo::new(Profile::nfw(c), m, a, g).unwrap();
        let m_c = c.ln_1p() - c / (1.0 + c);
        let mut worst: f64 = 0.0;
        for x in [1e-4f64, 1e-2, 0.3, 1.0, 4.0, 12.0] {
            let m_ref = m * (x.ln_1p() - x / (1.0 + x)) / m_c;
            worst = worst.max(rel(h.enclosed_mass(x * a), m_ref));
            // Psi(r) - Psi(r_vir) = G M / (a m(c)) [ln(1 + x) / x - ln(1 + c) / c]
            let dpsi = g * m / (a * m_c) * (x.ln_1p() / x - c.ln_1p() / c);
            if x < c {
                worst = worst.max(rel(h.psi(x * a) - h.psi(c * a), dpsi));
            }
        }
        eprintln!("NFW: max relative error of M(r), Psi(r) - Psi(r_vir): {worst:.3e}");
        assert!(worst < 1e-7, "{worst}");
        assert!(h.total_mass() > m && h.total_mass() < 1.2 * m);
        let r_half = h.half_mass_radius();
        assert!(rel(h.enclosed_mass(r_half), 0.5 * h.total_mass()) < 1e-7);
        // far outside, the potential is Keplerian
        let r_far = 0.99 * h.default_r_max();
        assert!(rel(h.psi(r_far), g * h.total_mass() / r_far) < 1e-7);
    }

    #[test]
    fn hernquist_jeans_dispersion_matches_closed_form() {
        let (g, m, a) = (1.0, 2.0, 1.5);
        let h = Halo::new(Profile::Hernquist, m, a, g).unwrap();
        let mut worst: f64 = 0.0;
        for x in [0.01, 0.1, 0.3, 1.0, 2.0, 5.0, 10.0] {
            let s = h.sigma_r_jeans(x * a).unwrap();
            worst = worst.max(rel(s * s, hernquist_sigma2(x * a, g, m, a)));
        }
        eprintln!("Hernquist: max relative sigma_r^2 error {worst:.3e}");
        assert!(worst < 1e-4, "{worst}");
        let w = h.potential_energy_analytic().unwrap();
        assert!(rel(w, -g * m * m / (6.0 * a)) < 1e-14);
    }

    #[test]
    fn potential_energy_by_quadrature_agrees() {
        // W = -G int M rho 4 pi r dr evaluated here for Plummer against its closed form
        let (g, m, a) = (1.0, 1.0, 1.0);
        let p = Halo::new(Profile::Plummer, m, a, g).unwrap();
        let w = integrate(|r| -g * p.enclosed_mass(r) * plummer_rho(r, m, a) * 4.0 * PI * r, 0.0, 1e4);
        assert!(rel(p.potential_energy_analytic().unwrap(), w) < 1e-6);
        assert!(rel(p.half_mass_radius(), 1.0 / (2f64.powf(2.0 / 3.0) - 1.0).sqrt()) < 1e-15);
        // NFW: W = -(1/2) int rho Psi dV for an isolated system
        let h = Halo::new(Profile::nfw(8.0), m, a, g).unwrap();
        let r_out = h.default_r_max();
        let half = integrate(
            |s: f64| {
                let r = s.exp();
                -0.5 * h.density(r) * h.psi(r) * 4.0 * PI * r.powi(3)
            },
            (1e-8f64).ln(),
            r_out.ln(),
        );
        let w = h.potential_energy_analytic().unwrap();
        eprintln!("NFW c = 8: W = {w:.10}, -1/2 int rho Psi dV = {half:.10}");
        assert!(rel(w, half) < 1e-6);
    }

    #[test]
    fn sampled_hernquist_sphere_is_in_equilibrium() {
        let (g, m, a) = (1.0, 1.0, 1.0);
        let n = 20_000;
        let h = Halo::new(Profile::Hernquist, m, a, g).unwrap();
        let (p, stats) = h.sample(n, None, 12345).unwrap();
        assert_eq!(p.len(), n);
        assert_eq!(p.n_gas, 0);
        assert_eq!(p.all.id, (1..=n as u64).collect::<Vec<_>>());
        assert!(p.all.mass.iter().all(|&x| x == stats.particle_mass));
        assert!(rel(stats.sampled_mass, m * (100.0f64 / 101.0).powi(2)) < 1e-14);
        let (mut cp, mut cv) = (Vec3::zeros(), Vec3::zeros());
        for k in 0..n {
            cp += p.all.pos[k];
            cv += p.all.vel[k];
        }
        assert!(cp.norm() / (n as f64) < 1e-12 && cv.norm() / (n as f64) < 1e-12);
        let mut order: Vec<usize> = (0..n).collect();
        let radius = |k: usize| p.all.pos[k].norm();
        order.sort_by(|&i, &j| radius(i).total_cmp(&radius(j)));
        // radius enclosing half of the profile's mass M (each particle carries M(r_max) / n)
        let k_half = (0.5 * m / stats.particle_mass).round() as usize;
        let r_half = radius(order[k_half]);
        let err_half = rel(r_half, (1.0 + SQRT_2) * a);
        eprintln!(
            "N = {n}: half-mass radius {r_half:.4} (error {err_half:.3e}); {} speed trials, {} bound raises, |com| = {:.3e}",
            stats.speed_trials,
            stats.bound_raises,
            stats.com_pos.norm()
        );
        assert!(err_half < 0.02, "{err_half}");
        let mut worst: f64 = 0.0;
        for shell in order.chunks(2000) {
            let v2 = shell.iter().map(|&k| p.all.vel[k].norm_squared()).sum::<f64>();
            let s2 = shell.iter().map(|&k| 3.0 * h.sigma_r_jeans(radius(k)).unwrap().powi(2)).sum::<f64>();
            worst = worst.max(rel(v2, s2));
        }
        eprintln!("N = {n}: worst shell <v^2> / 3 sigma_r^2 - 1 = {worst:.3e}");
        assert!(worst < 0.05, "{worst}");
    }

    #[test]
    fn sampling_is_deterministic() {
        let params = SphericalParams {
            profile: Profile::nfw(10.0),
            n: 3000,
            mass: 1.0,
            scale_radius: 1.0,
            g: 1.0,
            r_max: None,
            seed: 7,
        };
        let a = sample(&params).unwrap();
        let b = sample(&params).unwrap();
        assert_eq!(a, b);
        let c = sample(&SphericalParams { seed: 8, ..params }).unwrap();
        assert_ne!(a.all.pos, c.all.pos);
        let total: f64 = a.all.mass.iter().sum();
        let h = Halo::new(Profile::nfw(10.0), 1.0, 1.0, 1.0).unwrap();
        assert!(rel(total, h.total_mass()) < 1e-12);
    }

    #[test]
    fn bad_parameters_are_usage_errors() {
        let bad = [
            Halo::new(Profile::Plummer, -1.0, 1.0, 1.0).err(),
            Halo::new(Profile::Hernquist, 1.0, 0.0, 1.0).err(),
            Halo::new(Profile::nfw(-3.0), 1.0, 1.0, 1.0).err(),
            Halo::new(Profile::Nfw { concentration: 10.0, r_decay_over_rs: f64::NAN }, 1.0, 1.0, 1.0).err(),
        ];
        for e in bad {
            assert!(matches!(e, Some(SimError::Usage(_))), "{e:?}");
        }
        // a too sharp cut-off (r_decay = 0.02 r_vir) has a truly negative f just below the
        // energy of r_vir: refused rather than clamped
        let sharp = Profile::Nfw { concentration: 10.0, r_decay_over_rs: 0.2 };
        let e = Halo::new(sharp, 1.0, 1.0, 1.0).err();
        assert!(matches!(e, Some(SimError::Usage(_))), "{e:?}");
        let h = Halo::new(Profile::Plummer, 1.0, 1.0, 1.0).unwrap();
        assert!(matches!(h.sample(0, None, 1), Err(SimError::Usage(_))));
        assert!(matches!(h.sample(10, Some(-1.0), 1), Err(SimError::Usage(_))));
    }

    /// Gas that follows the dark matter leaves the potential that of the NFW halo of M_200,
    /// so the dark matter's DF is (1 - f_b) times the pure halo's and the gas pressure is
    /// f_b rho_NFW sigma_r^2 (the isotropic Jeans equation has the same integral).
    #[test]
    fn gas_that_follows_the_dark_matter_scales_the_pure_halo() {
        let (g, m, a, fb) = (43009.1, 100.0, 20.0, 0.1);
        let pure = Halo::new(Profile::nfw(10.0), m, a, g).unwrap();
        let mixed = Halo::nfw_with_gas(Profile::nfw(10.0), GasProfile::FollowsDm, fb, m, a, g).unwrap();
        let mut worst: f64 = 0.0;
        for k in 1..40 {
            let e = pure.psi_centre() * k as f64 / 40.0;
            worst = worst.max(rel(mixed.df(e), (1.0 - fb) * pure.df(e)));
        }
        assert!(worst < 1e-6, "DF: {worst}");
        for r in [0.1, 1.0, 10.0, 50.0, 200.0, 250.0] {
            assert!(rel(mixed.psi(r), pure.psi(r)) < 1e-8, "psi at {r}");
            assert!(rel(mixed.gas_density(r), fb * pure.density(r)) < 1e-12);
            assert!(rel(mixed.density(r), (1.0 - fb) * pure.density(r)) < 1e-12);
            let p_ref = fb * pure.density(r) * pure.sigma_r_jeans(r).unwrap().powi(2);
            assert!(rel(mixed.gas_pressure(r).unwrap(), p_ref) < 1e-7, "P at {r}");
        }
        assert!(rel(mixed.gas_enclosed_mass(200.0), fb * m) < 1e-8);
    }

    /// A cored gas halo: the dark matter's DF, integrated over velocities in the total
    /// potential, gives back its density; the gas pressure satisfies dP/dr = -rho G M / r^2.
    #[test]
    fn cored_gas_halo_is_in_equilibrium_with_its_dark_matter() {
        let (g, m, a, fb) = (43009.1, 100.0, 20.0, 0.15);
        let gas = GasProfile::Cored { core_over_rs: 0.5 };
        let h = Halo::nfw_with_gas(Profile::nfw(10.0), gas, fb, m, a, g).unwrap();
        assert!(rel(h.gas_enclosed_mass(200.0), fb * m) < 1e-8);
        assert!(rel(h.enclosed_mass(200.0), (1.0 - fb) * m) < 1e-8);
        let mut worst: f64 = 0.0;
        for r in [0.2, 2.0, 10.0, 20.0, 60.0, 150.0, 195.0] {
            worst = worst.max(rel(density_from_df(h.psi(r), |e| h.df(e)), h.density(r)));
        }
        eprintln!("cored gas: DM density recovered from its DF to {worst:.2e}");
        assert!(worst < 2e-3, "{worst}");
        for r in [0.5, 5.0, 30.0, 120.0, 180.0] {
            let dr = 1e-4 * r;
            let dp = (h.gas_pressure(r + dr).unwrap() - h.gas_pressure(r - dr).unwrap()) / (2.0 * dr);
            let rhs = -h.gas_density(r) * g * h.total_enclosed_mass(r) / (r * r);
            assert!(rel(dp, rhs) < 1e-5, "r = {r}: {dp} vs {rhs}");
        }
        // the core: rho_gas ∝ 1 / ((x + x_c) (1 + x)^2), flat inside r_c where the dark
        // matter's rises as 1/r
        let shape = |x: f64| 1.0 / ((x + 0.5) * (1.0 + x).powi(2));
        let ratio = h.gas_density(0.01 * a) / h.gas_density(0.001 * a);
        assert!(rel(ratio, shape(0.01) / shape(0.001)) < 1e-12, "{ratio}");
    }
}
