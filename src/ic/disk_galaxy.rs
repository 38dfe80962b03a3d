//! `galforge ic disk-galaxy`: an isolated disk galaxy in equilibrium, in galactic units (kpc,
//! 1e10 Msun, km/s): a live dark-matter halo, an exponential stellar disk, an optional bulge and
//! an exponential gas disk in vertical hydrostatic equilibrium, following the construction of
//! Springel, Di Matteo & Hernquist (2005, MNRAS 361, 776, section 2.1; "SDH05") and Springel &
//! White (1999, MNRAS 307, 162).
//!
//! **Components.** The halo is Hernquist (1990) with total mass M_200 and the scale length that
//! gives the same inner density as an NFW halo of concentration c, a = r_s [2 (ln(1 + c) -
//! c / (1 + c))]^(1/2) (SDH05 eq. 2), or the truncated NFW halo of `ic nfw`; r_200 and V_200 as
//! in `ic galaxy-halo`. The disk has mass m_d M_200 and surface density Sigma(R) = M_d /
//! (2 pi R_d^2) exp(-R / R_d); a fraction f_gas of it is gas, the rest stars with
//! rho = Sigma / (2 z_0) sech^2(z / z_0). The bulge is Hernquist with mass m_b M_200 and scale
//! length a_b.
//!
//! **Potential.** Halo and bulge are spherical (closed forms of `spherical::Halo`); the stellar
//! and gas disks together go through `disk_potential::AxiPotential`, whose test checks it
//! against Freeman's exponential disk.
//!
//! **Gas in hydrostatic equilibrium.** Isothermal at `--gas-temperature`, with the SPH pressure
//! P = (gamma - 1) rho u: rho_g(R, z) = rho_g(R, 0) exp(-[Phi(R, z) - Phi(R, 0)] / c^2),
//! c^2 = (gamma - 1) u, normalised at every R to Sigma_g(R). The scale height follows from the
//! potential, which includes the gas itself, so the profile and the potential are iterated
//! until the gas's midplane density changes by less than 0.1% (SDH05 section 2.1).
//!
//! **Velocities**:
//! - halo and bulge (`SphericalVelocities::Df`, the default): from each one's isotropic
//!   distribution function f(E), the Eddington inversion (Binney & Tremaine 2008, eq. 4.46b) of
//!   its density in the spherical average of the total potential: the other spherical component
//!   and the disks averaged over spheres (`SphericalTable`) share the potential
//!   (`spherical::Halo::sharing_potential`). Every speed is bound in that potential;
//! - halo and bulge (`SphericalVelocities::Jeans`; Gaussian draws with the moments of the
//!   Jeans equations, Hernquist 1993, ApJS 86, 389; SDH05): isotropic, sigma^2 = (1 / rho)
//!   int_z^inf rho dPhi/dz' dz' in the total potential, no net rotation, <v_phi^2> = sigma^2 +
//!   (R / rho) d(rho sigma^2)/dR + R dPhi/dR (the radial axisymmetric Jeans equation, Binney &
//!   Tremaine 2008, eq. 4.222a), speeds below 0.95 of the local escape speed;
//! - stellar disk: sigma_z^2 from the same vertical integral with the disk's density,
//!   sigma_R^2 = f sigma_z^2 with f set so that Toomre's Q = sigma_R kappa / (3.36 G Sigma_*)
//!   (Toomre 1964) has its minimum over the disk at `--toomre-q`, sigma_phi^2 = sigma_R^2 kappa^2 /
//!   (4 Omega^2) (epicyclic approximation), and the mean streaming from the asymmetric drift,
//!   v_phi^2 = v_c^2 + sigma_R^2 - sigma_phi^2 + (R / rho) d(rho sigma_R^2)/dR (BT08 eq. 4.227);
//! - gas: circular, v_phi^2 = v_c^2 + (R / rho_g) dP/dR.
//!
//! Every component is centred on the origin and the system's centre of mass is put at rest.

use crate::error::{Result, SimError};
use crate::ic::disk_orbits::{MidplanePotential, PlanarState, VerticalOrbits};
use crate::ic::disk_potential::{bilinear, stretched_nodes, AxiGrid, AxiPotential};
use crate::ic::galaxy_halo::r200_of;
use crate::ic::spherical::{Halo, Profile};
use crate::ic::{h_guess, rng};
use crate::math::Vec3;
use crate::particles::{Common, Gas, Particles, N_TYPES, TYPE_BULGE, TYPE_DISK, TYPE_DM, TYPE_GAS};
use crate::physics::cooling::rates::u_of_temperature;
use crate::units::{Units, MSUN_G};
use std::f64::consts::PI;

/// Hydrogen mass fraction of the gas (for its temperature).
const HYDROGEN_FRACTION: f64 = 0.76;
/// Toomre's constant for a stellar disk (Toomre 1964): Q = sigma_R kappa / (3.36 G Sigma).
const TOOMRE_STARS: f64 = 3.36;
/// Outer radius of the midplane potential table for the stars' orbits, in R_d (orbits that
/// reach beyond keep their local draw).
const ORBIT_TABLE_R_MAX: f64 = 100.0;
/// Largest number of redraws of the stellar disk that bring its measured smallest Q to the
/// target, and the relative difference that ends them.
const Q_PASSES: usize = 4;
const Q_TOLERANCE: f64 = 0.01;
/// Largest number of potential solves of the hydrostatic iteration.
const HSE_ITERATIONS: usize = 8;
/// Relative change of the gas's midplane density that ends the iteration.
const HSE_TOLERANCE: f64 = 1e-3;

/// Dark-matter halo profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HaloShape {
    /// Hernquist with the NFW-equivalent scale length (SDH05 eq. 2).
    Hernquist,
    /// Truncated NFW of concentration c (as `ic nfw`).
    Nfw,
}

/// How the stellar disk's radial dispersion is set from `--toomre-q`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RadialDispersion {
    /// sigma_R^2 = f sigma_z^2(R, z) with one f for the whole disk, chosen so that the smallest
    /// Q over 0.2-10 R_d is the target (the anisotropy of MakeNewDisk, SDH05).
    Scaled,
    /// sigma_R = Q 3.36 G Sigma / kappa at every R: Q equals the target everywhere, and the
    /// centre, where kappa is large, stays cool.
    QProfile,
}

/// Where on its radial orbit a disk star is put.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DiskPhases {
    /// At the radius its position was drawn at, with the local Gaussian velocities (SDH05,
    /// MakeNewDisk): not stationary where the disk is warm.
    Local,
    /// Moved along its planar orbit (the integrals of the local draw kept) to a point drawn
    /// uniformly in time, its vertical motion drawn at its guiding radius and carried there at
    /// fixed vertical action: stationary in the plane, and vertically to the adiabatic
    /// approximation (`disk_orbits`).
    Orbit,
}

/// How the halo's and the bulge's velocities are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SphericalVelocities {
    /// From each component's isotropic distribution function f(E), the Eddington inversion of
    /// its density in the spherical average of the total potential (halo, bulge and the
    /// disks' monopole).
    Df,
    /// Gaussian draws with the isotropic moments of the axisymmetric Jeans equations in the
    /// full (flattened) potential, as MakeNewDisk does (SDH05; Hernquist 1993).
    Jeans,
}

/// Parameters of `ic disk-galaxy` (masses in Msun, lengths in kpc).
#[derive(Debug, Clone)]
pub struct DiskGalaxyParams {
    /// M_200 of the dark-matter halo [Msun] (unless `v200_kms`).
    pub m200_msun: f64,
    /// V_200 [km/s]: when set, M_200 = V_200^3 / (10 G H_0) replaces `m200_msun`.
    pub v200_kms: Option<f64>,
    /// Halo spin parameter lambda: when set, R_d follows from it (Mo, Mao & White 1998) and
    /// replaces `disk_scale_length`.
    pub spin: Option<f64>,
    pub concentration: f64,
    /// Hubble constant [km/s/Mpc].
    pub h0: f64,
    pub halo: HaloShape,
    /// Disk mass (stars and gas) over M_200.
    pub disk_fraction: f64,
    /// Bulge mass over M_200 (0: no bulge).
    pub bulge_fraction: f64,
    /// Gas mass over disk mass.
    pub gas_fraction: f64,
    /// Exponential scale length R_d [kpc].
    pub disk_scale_length: f64,
    /// Stellar sech^2 scale height z_0 over R_d.
    pub disk_height: f64,
    /// Bulge Hernquist scale length over R_d.
    pub bulge_scale: f64,
    /// Smallest Toomre Q of the stellar disk.
    pub toomre_q: f64,
    /// How sigma_R follows from Q.
    pub radial_dispersion: RadialDispersion,
    /// Where on its radial orbit a disk star is put.
    pub disk_phases: DiskPhases,
    /// How the halo's and the bulge's velocities are drawn.
    pub spherical_velocities: SphericalVelocities,
    /// Gas temperature [K].
    pub gas_temperature: f64,
    pub n_halo: usize,
    pub n_disk: usize,
    pub n_bulge: usize,
    pub n_gas: usize,
    pub seed: u64,
    pub gamma: f64,
}

impl Default for DiskGalaxyParams {
    /// The Milky-Way-like galaxy of the issue: halo 1e12 Msun, disk 5e10 Msun (a tenth gas),
    /// bulge 1e10 Msun, Q = 1.5.
    fn default() -> Self {
        Self {
            m200_msun: 1e12,
            v200_kms: None,
            spin: None,
            concentration: 10.0,
            h0: 70.0,
            halo: HaloShape::Hernquist,
            disk_fraction: 0.05,
            bulge_fraction: 0.01,
            gas_fraction: 0.1,
            disk_scale_length: 3.5,
            disk_height: 0.1,
            bulge_scale: 0.2,
            toomre_q: 1.5,
            radial_dispersion: RadialDispersion::Scaled,
            disk_phases: DiskPhases::Orbit,
            spherical_velocities: SphericalVelocities::Df,
            gas_temperature: 1e4,
            n_halo: 100_000,
            n_disk: 100_000,
            n_bulge: 20_000,
            n_gas: 20_000,
            seed: 1,
            gamma: 5.0 / 3.0,
        }
    }
}

/// Figures of a made galaxy (internal units unless stated).
#[derive(Debug, Clone, Default)]
pub struct DiskGalaxyStats {
    pub m200: f64,
    pub r200: f64,
    pub v200: f64,
    /// Halo scale length (Hernquist a or NFW r_s).
    pub halo_scale: f64,
    /// Mass of the sampled halo (inside its sampling radius).
    pub m_halo: f64,
    pub m_stars: f64,
    pub m_bulge: f64,
    pub m_gas: f64,
    /// Circular speed in the plane at 2.2 R_d.
    pub v_c_22: f64,
    /// Efstathiou, Lake & Negroponte (1982) epsilon_m = v_max / (G M_d / R_d)^(1/2), with v_max
    /// the largest circular speed within 10 R_d and M_d the disk mass: below about 1.1 the disk
    /// is expected to form a bar.
    pub eln: f64,
    /// sigma_R^2 / sigma_z^2 of the stellar disk.
    pub f_radial: f64,
    /// Smallest stellar Q and the radius where it is reached.
    pub q_min: f64,
    pub r_q_min: f64,
    /// Gas: mass-weighted rms height at R_d and the number of potential solves.
    pub gas_z_rms_rd: f64,
    pub hse_solves: usize,
    /// Stellar-disk particles whose mean streaming v_phi^2 came out negative (set to 0).
    pub negative_streaming: usize,
    /// Disk scale length used [kpc], and with `--spin` MMW98's f_c and f_R (else 0).
    pub rd: f64,
    pub f_c: f64,
    pub f_r: f64,
}

fn usage(flag: &str, v: f64, what: &str) -> SimError {
    SimError::Usage(format!("{flag} {v}: {what}"))
}

fn validate(p: &DiskGalaxyParams) -> Result<()> {
    let positive = [
        ("--m200", p.m200_msun),
        ("--h0", p.h0),
        ("--disk-scale-length", p.disk_scale_length),
        ("--disk-height", p.disk_height),
        ("--bulge-scale", p.bulge_scale),
        ("--gas-temperature", p.gas_temperature),
    ];
    for (flag, v) in positive {
        if !(v > 0.0 && v.is_finite()) {
            return Err(usage(flag, v, "must be positive"));
        }
    }
    if let Some(v) = p.v200_kms {
        if !(v > 0.0 && v.is_finite()) {
            return Err(usage("--v200", v, "must be positive"));
        }
    }
    if let Some(l) = p.spin {
        if !(l > 0.0 && l <= 0.5) {
            return Err(usage("--spin", l, "must lie in (0, 0.5]"));
        }
    }
    if !(p.concentration >= 1.0 && p.concentration.is_finite()) {
        return Err(usage("--concentration", p.concentration, "must be at least 1"));
    }
    if !(p.toomre_q > 0.0 && p.toomre_q.is_finite()) {
        return Err(usage("--toomre-q", p.toomre_q, "must be positive"));
    }
    if !(p.disk_fraction > 0.0 && p.disk_fraction < 1.0) {
        return Err(usage("--disk-fraction", p.disk_fraction, "must lie in (0, 1)"));
    }
    if !(p.bulge_fraction >= 0.0 && p.bulge_fraction < 1.0) {
        return Err(usage("--bulge-fraction", p.bulge_fraction, "must lie in [0, 1)"));
    }
    if !(p.gas_fraction >= 0.0 && p.gas_fraction < 1.0) {
        return Err(usage("--gas-fraction", p.gas_fraction, "must lie in [0, 1) (a disk needs stars)"));
    }
    if !(p.gamma > 1.0 && p.gamma.is_finite()) {
        return Err(usage("--gamma", p.gamma, "must exceed 1"));
    }
    for (flag, n, needed) in [
        // --n-halo 0: the halo stays in the model as a fixed potential (see `static_halo_toml`)
        ("--n-disk", p.n_disk, true),
        ("--n-bulge", p.n_bulge, p.bulge_fraction > 0.0),
        ("--n-gas", p.n_gas, p.gas_fraction > 0.0),
    ] {
        if needed && n == 0 {
            return Err(SimError::Usage(format!("{flag} 0: the component has mass, so it needs particles")));
        }
    }
    Ok(())
}

/// The galaxy: particles of types 0 (gas), 1 (halo), 2 (disk stars), 3 (bulge), IDs numbered
/// in that order from 1.
pub fn make(p: &DiskGalaxyParams) -> Result<(Particles, DiskGalaxyStats)> {
    validate(p)?;
    let units = Units::galactic();
    let g = units.g_internal;
    let m200 = match p.v200_kms {
        // V_200 = 10 H_0 r_200 and M_200 = V_200^2 r_200 / G
        Some(v) => v.powi(3) / (10.0 * g * p.h0 / 1000.0),
        None => p.m200_msun * MSUN_G / units.mass_g,
    };
    let r200 = r200_of(m200, p.h0, g);
    let (rd, f_c, f_r) = match p.spin {
        Some(lambda) => mmw_scale_length(p, lambda, m200, r200, g)?,
        None => (p.disk_scale_length, 0.0, 0.0),
    };
    let resolved = DiskGalaxyParams { disk_scale_length: rd, ..p.clone() };
    let p = &resolved;
    let model = Model::new(p, m200, r200, g)?;
    let mut stats = DiskGalaxyStats {
        m200,
        r200,
        v200: (g * m200 / r200).sqrt(),
        halo_scale: model.halo.scale_radius(),
        m_halo: 0.0,
        m_stars: model.m_stars,
        m_bulge: model.m_bulge,
        m_gas: model.m_gas,
        hse_solves: model.solves,
        gas_z_rms_rd: model.gas.z_rms(rd),
        v_c_22: (model.v_c2(2.2 * rd)).sqrt(),
        rd,
        f_c,
        f_r,
        ..DiskGalaxyStats::default()
    };
    let v_max = (1..=500).map(|k| model.v_c2(0.02 * rd * k as f64)).fold(0.0, f64::max).sqrt();
    stats.eln = v_max / (g * (model.m_stars + model.m_gas) / rd).sqrt();
    let mut r = rng(p.seed)?;
    let disk_jeans = model.disk_dispersions(p, &mut stats);
    let mut parts: Vec<Particles> = Vec::new();
    parts.push(model.gas_particles(p, &mut r));
    let disks = model.disks_spherical_average();
    let bulge_density = |x: f64| model.bulge.as_ref().map_or(0.0, |b| b.density(x));
    let halo_others = |x: f64| bulge_density(x) + disks.density(x);
    if p.n_halo > 0 {
        let halo = model.spherical_particles(p, &model.halo, &halo_others, p.n_halo, TYPE_DM, p.seed, &mut r)?;
        // the halo is sampled inside `Halo::default_r_max` (100 a for Hernquist: 98% of M_200)
        stats.m_halo = halo.all.mass.iter().sum();
        parts.push(halo);
    }
    parts.push(model.stellar_disk(p, &disk_jeans, &mut stats)?);
    if model.m_bulge > 0.0 {
        let bulge = model.bulge.as_ref().ok_or_else(|| SimError::Usage("bulge model missing".into()))?;
        let bulge_others = |x: f64| model.halo.density(x) + disks.density(x);
        parts.push(model.spherical_particles(p, bulge, &bulge_others, p.n_bulge, TYPE_BULGE, p.seed + 1, &mut r)?);
    }
    let mut out = parts.into_iter().fold(Particles::new(0, Common::with_len(0), Gas::with_len(0)), Particles::concat);
    out.all.id = (1..=out.len() as u64).collect();
    remove_mean_velocity(&mut out);
    Ok((out, stats))
}

/// The `[external]` table that stands in for the halo when `--n-halo 0` leaves it unsampled:
/// the model's Hernquist sphere of total mass M_200, or its NFW halo of virial mass M_200 (whose
/// force inside r_200 is the truncated halo's), in galactic units.
pub fn static_halo_toml(p: &DiskGalaxyParams, s: &DiskGalaxyStats) -> String {
    match p.halo {
        HaloShape::Hernquist => {
            format!("[external]\nkind = \"hernquist\"\nmass = {:e}\nscale_radius = {:e}\n", s.m200, s.halo_scale)
        }
        HaloShape::Nfw => format!(
            "[external]\nkind = \"nfw\"\nmass = {:e}\nscale_radius = {:e}\nconcentration = {:e}\n",
            s.m200, s.halo_scale, p.concentration
        ),
    }
}

/// The dark-matter halo of `p`: Hernquist with the NFW-equivalent scale length a = r_s [2 (ln(1 +
/// c) - c / (1 + c))]^(1/2) (SDH05 eq. 2), or the truncated NFW halo.
fn halo_of(p: &DiskGalaxyParams, m200: f64, r200: f64, g: f64) -> Result<Halo> {
    let c = p.concentration;
    let r_s = r200 / c;
    match p.halo {
        HaloShape::Hernquist => {
            Halo::new(Profile::Hernquist, m200, r_s * (2.0 * ((1.0 + c).ln() - c / (1.0 + c))).sqrt(), g)
        }
        HaloShape::Nfw => Halo::new(Profile::nfw(c), m200, r_s, g),
    }
}

/// The concentration factor of a truncated-at-r_200 NFW halo's energy, E = -G M_200^2 f_c /
/// (2 r_200) (Mo, Mao & White 1998, eq. 23).
pub fn mmw_f_c(c: f64) -> f64 {
    let l = c.ln_1p();
    0.5 * c * (1.0 - 1.0 / (1.0 + c).powi(2) - 2.0 * l / (1.0 + c)) / (c / (1.0 + c) - l).powi(2)
}

/// Disk scale length from the halo spin lambda with j_d = m_d (the disk keeps the halo's
/// specific angular momentum; MakeNewDisk's default): R_d = lambda r_200 f_c^(-1/2) f_R / sqrt(2)
/// (Mo, Mao & White 1998, eq. 28) with f_R = 2 V_200 / int_0^inf e^-u u^2 V_c(R_d u) du (their
/// eq. 29), V_c of the thin exponential disk (Freeman 1970: V^2 = 4 pi G Sigma_0 R_d y^2
/// [I_0 K_0 - I_1 K_1](y), y = R / 2 R_d), the halo (no adiabatic contraction) and the bulge,
/// iterated to a fixed point. Returns (R_d, f_c, f_R).
fn mmw_scale_length(p: &DiskGalaxyParams, lambda: f64, m200: f64, r200: f64, g: f64) -> Result<(f64, f64, f64)> {
    use rgsl::bessel::{I0, I1, K0, K1};
    let c = p.concentration;
    let halo = halo_of(p, m200, r200, g)?;
    let (m_d, m_b) = (p.disk_fraction * m200, p.bulge_fraction * m200);
    let v200 = (g * m200 / r200).sqrt();
    let f_c = mmw_f_c(c);
    let rd_of = |f_r: f64| lambda * r200 / (2.0 * f_c).sqrt() * f_r;
    let v_c = |r: f64, rd: f64| {
        let y = 0.5 * r / rd;
        let disk = if y > 0.0 {
            4.0 * PI * g * m_d / (2.0 * PI * rd * rd) * rd * y * y * (I0(y) * K0(y) - I1(y) * K1(y))
        } else {
            0.0
        };
        let a_b = p.bulge_scale * rd;
        let bulge = m_b * r / (r + a_b).powi(2);
        (disk + g * (halo.enclosed_mass(r) / r.max(f64::MIN_POSITIVE) + bulge)).max(0.0).sqrt()
    };
    // int_0^30 e^-u u^2 V_c du by Simpson (the rest is below e^-30 30^2 V_max)
    let j_integral = |rd: f64| crate::math::simpson(|u| (-u).exp() * u * u * v_c(rd * u, rd), 0.0, 30.0, 1200);
    let mut f_r = 1.0;
    for _ in 0..200 {
        let next = 2.0 * v200 / j_integral(rd_of(f_r));
        if (next - f_r).abs() < 1e-10 * f_r {
            return Ok((rd_of(next), f_c, next));
        }
        f_r = next;
    }
    Err(SimError::Usage(format!("--spin {lambda}: the Mo, Mao & White scale length did not converge")))
}

/// Everything the sampling needs: the spherical components, the disks' potential and the
/// gas's hydrostatic profile.
struct Model {
    g: f64,
    rd: f64,
    z0: f64,
    halo: Halo,
    bulge: Option<Halo>,
    m_stars: f64,
    m_bulge: f64,
    m_gas: f64,
    disk: AxiPotential,
    gas: GasDisk,
    solves: usize,
}

impl Model {
    fn new(p: &DiskGalaxyParams, m200: f64, r200: f64, g: f64) -> Result<Self> {
        let (rd, z0) = (p.disk_scale_length, p.disk_height * p.disk_scale_length);
        let halo = halo_of(p, m200, r200, g)?;
        let m_disk = p.disk_fraction * m200;
        let (m_gas, m_stars) = (p.gas_fraction * m_disk, (1.0 - p.gas_fraction) * m_disk);
        let m_bulge = p.bulge_fraction * m200;
        let bulge =
            (m_bulge > 0.0).then(|| Halo::new(Profile::Hernquist, m_bulge, p.bulge_scale * rd, g)).transpose()?;
        let u = u_of_temperature(p.gas_temperature, p.gamma, HYDROGEN_FRACTION) * 1e-10;
        let c2 = (p.gamma - 1.0) * u;
        let grid = || AxiGrid::new(0.5 * rd, 60.0 * rd, 120, 0.1 * z0, 60.0 * rd, 90);
        let stars = move |r: f64, z: f64| {
            m_stars / (2.0 * PI * rd * rd) * (-r / rd).exp() / (2.0 * z0) / (z / z0).cosh().powi(2)
        };
        // start with the gas in the stars' sech^2 layer, then iterate towards equilibrium
        let mut gas = GasDisk::sech2(m_gas, rd, z0, u, c2, &grid());
        let mut model = Model {
            g,
            rd,
            z0,
            halo,
            bulge,
            m_stars,
            m_bulge,
            m_gas,
            disk: AxiPotential::solve(grid(), g, &|r, z| stars(r, z) + gas.density(r, z)),
            gas: gas.clone(),
            solves: 1,
        };
        if m_gas > 0.0 {
            for _ in 1..HSE_ITERATIONS {
                let next = GasDisk::hydrostatic(m_gas, rd, u, c2, &grid(), &|r, z| model.potential(r, z));
                let change = next.midplane_change(&gas);
                gas = next;
                model.disk = AxiPotential::solve(grid(), g, &|r, z| stars(r, z) + gas.density(r, z));
                model.gas = gas.clone();
                model.solves += 1;
                if change < HSE_TOLERANCE {
                    break;
                }
            }
        }
        Ok(model)
    }

    /// Mass of the spherical components inside r.
    fn spherical_mass(&self, r: f64) -> f64 {
        self.halo.enclosed_mass(r) + self.bulge.as_ref().map_or(0.0, |b| b.enclosed_mass(r))
    }

    /// Total potential Phi(R, z).
    fn potential(&self, r: f64, z: f64) -> f64 {
        let s = (r * r + z * z).sqrt();
        -self.halo.psi(s) - self.bulge.as_ref().map_or(0.0, |b| b.psi(s)) + self.disk.potential(r, z)
    }

    /// (dPhi/dR, dPhi/dz) of the total potential.
    fn gradient(&self, r: f64, z: f64) -> (f64, f64) {
        let s2 = r * r + z * z;
        let f = if s2 > 0.0 { self.g * self.spherical_mass(s2.sqrt()) / (s2 * s2.sqrt()) } else { 0.0 };
        let (dr, dz) = self.disk.gradient(r, z);
        (f * r + dr, f * z + dz)
    }

    /// Circular speed squared in the plane, R dPhi/dR.
    fn v_c2(&self, r: f64) -> f64 {
        r * self.gradient(r, 0.0).0
    }

    /// Epicyclic frequency squared kappa^2 = (1 / R^3) d(R^2 v_c^2)/dR, by a centred difference.
    fn kappa2(&self, r: f64) -> f64 {
        let h = 1e-3 * r.max(1e-3 * self.rd);
        let l = |x: f64| x * x * self.v_c2(x);
        (l(r + h) - l(r - h)) / (2.0 * h) / (r * r * r)
    }

    /// Stellar surface density Sigma_*(R).
    fn sigma_stars(&self, r: f64) -> f64 {
        self.m_stars / (2.0 * PI * self.rd * self.rd) * (-r / self.rd).exp()
    }

    fn rho_stars(&self, r: f64, z: f64) -> f64 {
        self.sigma_stars(r) / (2.0 * self.z0) / (z / self.z0).cosh().powi(2)
    }

    /// Vertical Jeans table of the stellar disk, and f = sigma_R^2 / sigma_z^2 set by the
    /// smallest Q (recorded in `stats`).
    fn disk_dispersions(&self, p: &DiskGalaxyParams, stats: &mut DiskGalaxyStats) -> JeansTable {
        let table = JeansTable::new(
            &|r, z| self.rho_stars(r, z),
            &|r, z| self.gradient(r, z).1,
            stretched_nodes(0.5 * self.rd, 30.0 * self.rd, 100),
            stretched_nodes(0.5 * self.z0, 40.0 * self.z0, 80),
        );
        // Q(R) with sigma_R^2 = sigma_z^2(R, 0): its minimum over 0.2..10 R_d sets f
        let (mut q_min, mut r_min) = (f64::INFINITY, 0.0);
        for k in 0..400 {
            let r = self.rd * (0.2 + 9.8 * k as f64 / 399.0);
            let q = table.sigma2(r, 0.0).sqrt() * self.kappa2(r).sqrt() / (TOOMRE_STARS * self.g * self.sigma_stars(r));
            if q < q_min {
                (q_min, r_min) = (q, r);
            }
        }
        let f = (p.toomre_q / q_min).powi(2);
        stats.f_radial = f;
        stats.q_min = p.toomre_q;
        stats.r_q_min = r_min;
        table.scaled(f)
    }

    /// sigma_R^2 = (Q 3.36 G Sigma / kappa)^2 at R and the drift term (R / rho) d(rho
    /// sigma_R^2)/dR = sigma_R^2 d ln(Sigma sigma_R^2) / d ln R (rho / Sigma does not depend on R).
    fn q_profile_sigma2(&self, q: f64, r: f64) -> (f64, f64) {
        let s2 =
            |x: f64| (q * TOOMRE_STARS * self.g * self.sigma_stars(x)).powi(2) / self.kappa2(x).max(f64::MIN_POSITIVE);
        let h = 1e-3 * r.max(1e-2 * self.rd);
        let ln_p = |x: f64| (self.sigma_stars(x) * s2(x)).ln();
        let dlnp_dlnr = (ln_p(r + h) - ln_p(r - h)) / (2.0 * h) * r;
        let v = s2(r);
        (v, v * dlnp_dlnr)
    }

    /// The stellar and gas disks' density averaged over spheres, tabulated.
    fn disks_spherical_average(&self) -> SphericalTable {
        // the z integral resolves the thinner of the two layers
        let thinnest = |r: f64| if self.m_gas > 0.0 { self.z0.min(self.gas.z_rms(r)) } else { self.z0 };
        SphericalTable::average(&|r, z| self.rho_stars(r, z) + self.gas.density(r, z), self.rd, &thinnest)
    }

    /// Spherical component `h` (halo or bulge), with `others` the spherical average of every
    /// other component's density: positions from its own sample; velocities from its
    /// distribution function in the shared spherical potential (`SphericalVelocities::Df`),
    /// or from the isotropic Jeans moments in the total potential.
    #[allow(clippy::too_many_arguments)]
    fn spherical_particles(
        &self,
        p: &DiskGalaxyParams,
        h: &Halo,
        others: &dyn Fn(f64) -> f64,
        n: usize,
        ptype: usize,
        seed: u64,
        r: &mut rgsl::Rng,
    ) -> Result<Particles> {
        let df = p.spherical_velocities == SphericalVelocities::Df;
        let shared = if df { Some(h.sharing_potential(others)?) } else { None };
        let (sample, drawn) = shared.as_ref().unwrap_or(h).sample(n, None, seed)?;
        let mut all = sample.all;
        // the sample's centre of mass, which `Halo::sample` removed, is shot noise of the far
        // particles (kiloparsecs for a halo): put the density centre back on the disk's
        all.pos.iter_mut().for_each(|x| *x += drawn.com_pos);
        if !df {
            self.jeans_velocities(h, &mut all, r);
        }
        let mut per_type = [0; N_TYPES];
        per_type[ptype] = n;
        Ok(Particles::with_types(per_type, all, Gas::with_len(0)))
    }

    /// Gaussian velocities of the spherical component `h` with the isotropic moments of the
    /// axisymmetric Jeans equations in the total potential, below 0.95 v_esc.
    fn jeans_velocities(&self, h: &Halo, all: &mut Common, r: &mut rgsl::Rng) {
        let r_max = h.default_r_max();
        let rho = |rr: f64, z: f64| h.density((rr * rr + z * z).sqrt());
        let table = JeansTable::new(
            &rho,
            &|rr, z| self.gradient(rr, z).1,
            stretched_nodes(0.02 * h.scale_radius(), r_max, 160),
            stretched_nodes(0.02 * h.scale_radius(), r_max, 160),
        );
        for (x, v) in all.pos.iter().zip(all.vel.iter_mut()) {
            let (rr, z) = ((x.x * x.x + x.y * x.y).sqrt(), x.z);
            let s2 = table.sigma2(rr, z);
            let vphi2 = (s2 + table.drift(rr, z) + rr * self.gradient(rr, z.abs()).0).max(0.0);
            let v_max = ESCAPE_FRACTION * (-2.0 * self.potential(rr, z)).sqrt();
            *v = bound_draw(v_max, || (gauss(r, s2.sqrt()), gauss(r, vphi2.sqrt()), gauss(r, s2.sqrt())), x);
        }
    }

    /// The stellar disk. With `DiskPhases::Orbit` the orbits spread the warm inner disk's
    /// dispersion outwards, so the smallest Q of the particles (`measured_q_min`) exceeds the
    /// target: sigma_R^2 of the draw is scaled by (target / measured)^2 and the disk drawn again
    /// from the same seed, up to `Q_PASSES` times or until the two agree within `Q_TOLERANCE`;
    /// `stats` gets the Q measured on the particles.
    fn stellar_disk(&self, p: &DiskGalaxyParams, jeans: &JeansTable, stats: &mut DiskGalaxyStats) -> Result<Particles> {
        let mut scale = 1.0;
        let mut disk = self.disk_particles(p, jeans, scale, &mut rng(p.seed + 2)?, stats);
        if p.disk_phases == DiskPhases::Orbit {
            for _ in 0..Q_PASSES {
                let (q, _) = self.measured_q_min(&disk);
                if !q.is_finite() || (q / p.toomre_q - 1.0).abs() < Q_TOLERANCE {
                    break;
                }
                scale *= (p.toomre_q / q).powi(2);
                stats.negative_streaming = 0;
                disk = self.disk_particles(p, jeans, scale, &mut rng(p.seed + 2)?, stats);
            }
            stats.f_radial *= scale;
            (stats.q_min, stats.r_q_min) = self.measured_q_min(&disk);
        }
        Ok(disk)
    }

    /// Smallest Toomre Q of disk particles in annuli 0.25 R_d wide over 0.5-6 R_d that hold
    /// at least 1000 stars (Q to about 2%), or a thirtieth of the disk for a small one (at
    /// least 100): sigma_R the rms radial velocity, Sigma the annulus's mass over its area, kappa
    /// the model's. Returns (Q, R of that annulus's centre); Q is infinite when no annulus
    /// qualifies.
    fn measured_q_min(&self, disk: &Particles) -> (f64, f64) {
        const WIDTH: f64 = 0.25;
        const FIRST: f64 = 0.5;
        const BINS: usize = 22;
        let min_stars = (disk.len() / 30).clamp(100, 1000);
        let mut count = [0usize; BINS];
        let mut acc = [(0.0, 0.0, 0.0); BINS];
        for ((x, v), m) in disk.all.pos.iter().zip(&disk.all.vel).zip(&disk.all.mass) {
            let rr = (x.x * x.x + x.y * x.y).sqrt();
            let k = ((rr / self.rd - FIRST) / WIDTH).floor();
            if k >= 0.0 && (k as usize) < BINS {
                let v_r = (x.x * v.x + x.y * v.y) / rr;
                count[k as usize] += 1;
                let b = &mut acc[k as usize];
                (b.0, b.1, b.2) = (b.0 + m, b.1 + m * v_r, b.2 + m * v_r * v_r);
            }
        }
        let mut best = (f64::INFINITY, 0.0);
        for (k, &(m, mv, mv2)) in acc.iter().enumerate() {
            let (lo, hi) = ((FIRST + WIDTH * k as f64) * self.rd, (FIRST + WIDTH * (k + 1) as f64) * self.rd);
            let sigma_r = (mv2 / m - (mv / m).powi(2)).max(0.0).sqrt();
            let surface = m / (PI * (hi * hi - lo * lo));
            let rc = 0.5 * (lo + hi);
            let q = sigma_r * self.kappa2(rc).max(0.0).sqrt() / (TOOMRE_STARS * self.g * surface);
            if count[k] >= min_stars && q < best.0 {
                best = (q, rc);
            }
        }
        best
    }

    /// Stellar disk particles (type 2): exponential radii, sech^2 heights, Jeans velocities
    /// with sigma_R^2 times `radial_scale`, then (`DiskPhases::Orbit`) each star moved along its
    /// planar orbit and v_z drawn there.
    fn disk_particles(
        &self,
        p: &DiskGalaxyParams,
        jeans: &JeansTable,
        radial_scale: f64,
        r: &mut rgsl::Rng,
        stats: &mut DiskGalaxyStats,
    ) -> Particles {
        let n = p.n_disk;
        let mut all = Common::with_len(n);
        let m = self.m_stars / n as f64;
        let planar = MidplanePotential::new(|x| self.potential(x, 0.0), 1e-4 * self.rd, ORBIT_TABLE_R_MAX * self.rd);
        let vertical = VerticalOrbits::new(
            |x, z| self.potential(x, z) - self.potential(x, 0.0),
            stretched_nodes(0.05 * self.rd, 50.0 * self.rd, 160),
            stretched_nodes(0.05 * self.z0, 40.0 * self.z0, 160),
        );
        for k in 0..n {
            let rr = exponential_disk_radius(r.uniform(), self.rd);
            let z = self.z0 * (2.0 * r.uniform() - 1.0).clamp(-1.0 + 1e-15, 1.0 - 1e-15).atanh();
            let phi = 2.0 * PI * r.uniform();
            let x = Vec3::new(rr * phi.cos(), rr * phi.sin(), z);
            let v = self.local_star_velocity(p, jeans, radial_scale, &x, r, stats);
            (all.pos[k], all.vel[k], all.mass[k]) = match p.disk_phases {
                DiskPhases::Local => (x, v, m),
                DiskPhases::Orbit => {
                    let (x, v) = self.orbit_phase(&planar, &vertical, jeans, &x, &v, r);
                    (x, v, m)
                }
            };
        }
        let mut per_type = [0; N_TYPES];
        per_type[TYPE_DISK] = n;
        Particles::with_types(per_type, all, Gas::with_len(0))
    }

    /// A disk star's velocity at `x` from the local Gaussians: sigma_z^2 from the vertical Jeans
    /// table, sigma_R^2 as `--radial-dispersion` says times `radial_scale`, sigma_phi^2 from the
    /// epicyclic ratio and the mean streaming from the asymmetric drift; below 0.95 of the
    /// escape speed.
    fn local_star_velocity(
        &self,
        p: &DiskGalaxyParams,
        jeans: &JeansTable,
        radial_scale: f64,
        x: &Vec3,
        r: &mut rgsl::Rng,
        stats: &mut DiskGalaxyStats,
    ) -> Vec3 {
        let (rr, z) = ((x.x * x.x + x.y * x.y).sqrt(), x.z);
        let sz2 = jeans.sigma2(rr, z) / jeans.scale;
        let (sr2, drift) = match p.radial_dispersion {
            RadialDispersion::Scaled => (jeans.sigma2(rr, z), jeans.drift(rr, z)),
            RadialDispersion::QProfile => self.q_profile_sigma2(p.toomre_q, rr),
        };
        let (sr2, drift) = (radial_scale * sr2, radial_scale * drift);
        let kappa2 = self.kappa2(rr).max(0.0);
        let omega2 = self.gradient(rr, z.abs()).0 / rr;
        let sphi2 = sr2 * kappa2 / (4.0 * omega2);
        let mean2 = self.v_c2(rr) + sr2 - sphi2 + drift;
        if mean2 < 0.0 {
            stats.negative_streaming += 1;
        }
        let v_max = ESCAPE_FRACTION * (-2.0 * self.potential(rr, z)).sqrt();
        let mean = mean2.max(0.0).sqrt();
        bound_draw(v_max, || (gauss(r, sr2.sqrt()), mean + gauss(r, sphi2.sqrt()), gauss(r, sz2.sqrt())), x)
    }

    /// The star at (`x`, `v`) moved along its planar orbit in the midplane potential to a
    /// point drawn uniformly in time (same azimuth), and its vertical motion drawn at its
    /// guiding radius R_g (height `x.z` of the sech^2 layer, v_z from the vertical Jeans
    /// dispersion there) and carried to the new radius at fixed vertical action: a star on an
    /// eccentric orbit from the hot inner disk is thicker where it visits the outer disk, as it
    /// would be after phase mixing (`disk_orbits`).
    fn orbit_phase(
        &self,
        planar: &MidplanePotential,
        vertical: &VerticalOrbits,
        jeans: &JeansTable,
        x: &Vec3,
        v: &Vec3,
        r: &mut rgsl::Rng,
    ) -> (Vec3, Vec3) {
        let rr = (x.x * x.x + x.y * x.y).sqrt();
        if !(rr > 0.0) {
            return (*x, *v); // on the axis (a draw of exactly 0): no azimuth to keep
        }
        let (c, s) = (x.x / rr, x.y / rr);
        let drawn = PlanarState { r: rr, v_r: v.x * c + v.y * s, v_phi: v.y * c - v.x * s };
        let moved = planar.phase(drawn, r.uniform(), r.uniform() < 0.5);
        let r_g = planar.guiding_radius(drawn.r * drawn.v_phi);
        let v_z_guiding = gauss(r, (jeans.sigma2(r_g, x.z) / jeans.scale).sqrt());
        let (u, upward) = (r.uniform(), r.uniform() < 0.5);
        let (z, v_z) = vertical
            .transport(r_g, x.z, v_z_guiding, moved.r, u, upward)
            .unwrap_or_else(|| (x.z, gauss(r, (jeans.sigma2(moved.r, x.z) / jeans.scale).sqrt())));
        let x = Vec3::new(moved.r * c, moved.r * s, z);
        (x, cylindrical_to_cartesian(&x, moved.v_r, moved.v_phi, v_z))
    }

    /// Gas particles (type 0): exponential radii, heights from the hydrostatic profile, circular
    /// velocities corrected for the pressure gradient, u of the gas temperature.
    fn gas_particles(&self, p: &DiskGalaxyParams, r: &mut rgsl::Rng) -> Particles {
        let n = if self.m_gas > 0.0 { p.n_gas } else { 0 };
        let mut all = Common::with_len(n);
        let mut gas = Gas::with_len(n);
        gas.h = vec![0.0; n];
        let m = self.m_gas / n.max(1) as f64;
        for k in 0..n {
            let rr = exponential_disk_radius(r.uniform(), self.rd);
            let z = self.gas.height(rr, r.uniform()) * if r.uniform() < 0.5 { -1.0 } else { 1.0 };
            let phi = 2.0 * PI * r.uniform();
            let x = Vec3::new(rr * phi.cos(), rr * phi.sin(), z);
            let v2 = rr * self.gradient(rr, z.abs()).0 + rr * self.gas.c2 * self.gas.dln_rho_dr(rr, z);
            all.pos[k] = x;
            all.vel[k] = cylindrical_to_cartesian(&x, 0.0, v2.max(0.0).sqrt(), 0.0);
            all.mass[k] = m;
            gas.u[k] = self.gas.u;
            gas.h[k] = h_guess(self.gas.density(rr, z), m);
        }
        let mut per_type = [0; N_TYPES];
        per_type[TYPE_GAS] = n;
        Particles::with_types(per_type, all, gas)
    }
}

/// The gas disk's density on (R, z) nodes: Sigma_g(R) times a vertical shape of unit integral
/// over all z, interpolated in ln.
#[derive(Debug, Clone)]
struct GasDisk {
    m_gas: f64,
    rd: f64,
    /// Specific energy and isothermal sound speed squared.
    u: f64,
    c2: f64,
    r: Vec<f64>,
    z: Vec<f64>,
    /// ln of the vertical shape zeta(R_i, z_j) (int zeta dz over all z = 1).
    ln_zeta: Vec<f64>,
}

impl GasDisk {
    fn sigma(&self, r: f64) -> f64 {
        self.m_gas / (2.0 * PI * self.rd * self.rd) * (-r / self.rd).exp()
    }

    fn from_shape(m_gas: f64, rd: f64, u: f64, c2: f64, grid: &AxiGrid, shape: &dyn Fn(f64, f64) -> f64) -> Self {
        let (r, z) = (grid.r.clone(), grid.z.clone());
        let mut ln_zeta = Vec::with_capacity(r.len() * z.len());
        for &rr in &r {
            let col: Vec<f64> = z.iter().map(|&zz| shape(rr, zz)).collect();
            let norm = 2.0 * trapezoid(&z, &col);
            ln_zeta.extend(col.iter().map(|&v| (v / norm).max(1e-300).ln()));
        }
        Self { m_gas, rd, u, c2, r, z, ln_zeta }
    }

    /// The stars' layer sech^2(z / z_0) at every R.
    fn sech2(m_gas: f64, rd: f64, z0: f64, u: f64, c2: f64, grid: &AxiGrid) -> Self {
        Self::from_shape(m_gas, rd, u, c2, grid, &|_, z| 1.0 / (z / z0).cosh().powi(2))
    }

    /// Isothermal hydrostatic equilibrium in the potential `phi`: zeta ∝ exp(-[Phi(R, z) -
    /// Phi(R, 0)] / c^2).
    fn hydrostatic(m_gas: f64, rd: f64, u: f64, c2: f64, grid: &AxiGrid, phi: &dyn Fn(f64, f64) -> f64) -> Self {
        Self::from_shape(m_gas, rd, u, c2, grid, &|r, z| (-(phi(r, z) - phi(r, 0.0)) / c2).exp())
    }

    /// Largest relative change of the midplane density between 0.2 and 5 R_d.
    fn midplane_change(&self, old: &GasDisk) -> f64 {
        let nz = self.z.len();
        (0..self.r.len())
            .filter(|&i| self.r[i] > 0.2 * self.rd && self.r[i] < 5.0 * self.rd)
            .map(|i| ((self.ln_zeta[i * nz] - old.ln_zeta[i * nz]).exp() - 1.0).abs())
            .fold(0.0, f64::max)
    }

    /// ln zeta at (R, |z|), bilinear; very small beyond the grid.
    fn ln_shape(&self, r: f64, z: f64) -> f64 {
        bilinear(&self.r, &self.z, &self.ln_zeta, r, z.abs()).unwrap_or(-690.0)
    }

    fn density(&self, r: f64, z: f64) -> f64 {
        if self.m_gas == 0.0 {
            return 0.0;
        }
        self.sigma(r) * self.ln_shape(r, z).exp()
    }

    /// d ln rho_g / dR at (R, z), by a centred difference.
    fn dln_rho_dr(&self, r: f64, z: f64) -> f64 {
        let h = 1e-3 * r.max(1e-2 * self.rd);
        let ln_rho = |x: f64| -x / self.rd + self.ln_shape(x, z);
        (ln_rho(r + h) - ln_rho((r - h).max(0.0))) / (r + h - (r - h).max(0.0))
    }

    /// The height |z| below which a fraction `q` of the column at R lies.
    fn height(&self, r: f64, q: f64) -> f64 {
        let col: Vec<f64> = self.z.iter().map(|&z| self.ln_shape(r, z).exp()).collect();
        let mut cum = vec![0.0; col.len()];
        for k in 1..col.len() {
            cum[k] = cum[k - 1] + 0.5 * (col[k] + col[k - 1]) * (self.z[k] - self.z[k - 1]);
        }
        let target = q * cum[col.len() - 1];
        let k = cum.partition_point(|&c| c < target).clamp(1, col.len() - 1);
        let f = (target - cum[k - 1]) / (cum[k] - cum[k - 1]).max(f64::MIN_POSITIVE);
        self.z[k - 1] + f * (self.z[k] - self.z[k - 1])
    }

    /// Mass-weighted rms height of the column at R.
    fn z_rms(&self, r: f64) -> f64 {
        let col: Vec<f64> = self.z.iter().map(|&z| self.ln_shape(r, z).exp()).collect();
        let z2: Vec<f64> = self.z.iter().zip(&col).map(|(z, c)| z * z * c).collect();
        (trapezoid(&self.z, &z2) / trapezoid(&self.z, &col)).sqrt()
    }
}

/// A density averaged over spheres, rho_s(r) = (1 / r) int_0^r rho(sqrt(r^2 - z^2), z) dz for
/// a density symmetric in z, on log-spaced radii from 1e-3 R_d to `SPHERICAL_R_MAX` R_d,
/// interpolated linearly in (ln r, ln rho); the central value inside, the last segment's power
/// law (steeper than r^-40 for the default disk) beyond.
struct SphericalTable {
    ln_r: Vec<f64>,
    ln_rho: Vec<f64>,
}

/// Outer radius of `SphericalTable`, in disk scale lengths (e^-50 of the disk is beyond).
const SPHERICAL_R_MAX: f64 = 50.0;

impl SphericalTable {
    /// Average `rho(R, z)` of a disk of scale length `rd` and height `z_s(R)`: the z integral
    /// is taken in z = z_s sinh(w), which resolves the layer at every radius (Simpson, 1024
    /// intervals).
    fn average(rho: &dyn Fn(f64, f64) -> f64, rd: f64, z_s: &dyn Fn(f64) -> f64) -> Self {
        const N_R: usize = 600;
        const N_W: usize = 1024;
        let (lo, hi) = ((1e-3 * rd).ln(), (SPHERICAL_R_MAX * rd).ln());
        let ln_r: Vec<f64> = (0..N_R).map(|i| lo + (hi - lo) * i as f64 / (N_R - 1) as f64).collect();
        let ln_rho = ln_r
            .iter()
            .map(|&lr| {
                let r = lr.exp();
                let z0 = z_s(r);
                let w_max = (r / z0).asinh();
                let f = |w: f64| {
                    let z = (z0 * w.sinh()).min(r);
                    rho((r * r - z * z).max(0.0).sqrt(), z) * z0 * w.cosh()
                };
                (crate::math::simpson(f, 0.0, w_max, N_W) / r).max(f64::MIN_POSITIVE).ln()
            })
            .collect();
        SphericalTable { ln_r, ln_rho }
    }

    fn density(&self, r: f64) -> f64 {
        let n = self.ln_r.len();
        if !(r > 0.0) {
            return self.ln_rho[0].exp();
        }
        let x = r.ln();
        if x <= self.ln_r[0] {
            return self.ln_rho[0].exp();
        }
        // beyond the last node the last segment's power law continues: no cliff for the
        // Eddington inversion's splines to ring on
        let i = self.ln_r.partition_point(|&v| v <= x).clamp(1, n - 1);
        let w = (x - self.ln_r[i - 1]) / (self.ln_r[i] - self.ln_r[i - 1]);
        (self.ln_rho[i - 1] + w * (self.ln_rho[i] - self.ln_rho[i - 1])).exp()
    }
}

/// sigma^2(R, z) = (1 / rho) int_z^inf rho dPhi/dz' dz' of one component on (R, z) nodes, and
/// the drift term (R / rho) d(rho sigma^2)/dR, interpolated bilinearly; `scale` multiplies
/// both (sigma_R^2 = f sigma_z^2 for the disk).
struct JeansTable {
    r: Vec<f64>,
    z: Vec<f64>,
    sigma2: Vec<f64>,
    drift: Vec<f64>,
    scale: f64,
}

impl JeansTable {
    fn new(rho: &dyn Fn(f64, f64) -> f64, dphi_dz: &dyn Fn(f64, f64) -> f64, r: Vec<f64>, z: Vec<f64>) -> Self {
        let (nr, nz) = (r.len(), z.len());
        // pressure-like integral P = rho sigma^2 from the top of the table down (Simpson on
        // four sub-intervals of each interval; nothing above the top)
        let mut p = vec![0.0; nr * nz];
        for (i, &rr) in r.iter().enumerate() {
            let f = |zz: f64| rho(rr, zz) * dphi_dz(rr, zz);
            for j in (0..nz - 1).rev() {
                let (a, b) = (z[j], z[j + 1]);
                let h = (b - a) / 4.0;
                let s = f(a) + 4.0 * f(a + h) + 2.0 * f(a + 2.0 * h) + 4.0 * f(a + 3.0 * h) + f(b);
                p[i * nz + j] = p[i * nz + j + 1] + s * h / 3.0;
            }
        }
        let mut sigma2 = vec![0.0; nr * nz];
        let mut drift = vec![0.0; nr * nz];
        for i in 0..nr {
            for j in 0..nz {
                let d = rho(r[i], z[j]);
                if d <= 0.0 {
                    continue;
                }
                sigma2[i * nz + j] = p[i * nz + j] / d;
                let (lo, hi) = (i.saturating_sub(1), (i + 1).min(nr - 1));
                let dp_dr = (p[hi * nz + j] - p[lo * nz + j]) / (r[hi] - r[lo]);
                drift[i * nz + j] = r[i] * dp_dr / d;
            }
        }
        Self { r, z, sigma2, drift, scale: 1.0 }
    }

    fn scaled(mut self, f: f64) -> Self {
        self.scale = f;
        self
    }

    fn at(&self, v: &[f64], r: f64, z: f64) -> f64 {
        self.scale * bilinear(&self.r, &self.z, v, r, z.abs()).unwrap_or(0.0)
    }

    fn sigma2(&self, r: f64, z: f64) -> f64 {
        self.at(&self.sigma2, r, z).max(0.0)
    }

    fn drift(&self, r: f64, z: f64) -> f64 {
        self.at(&self.drift, r, z)
    }
}

fn trapezoid(x: &[f64], y: &[f64]) -> f64 {
    x.windows(2).zip(y.windows(2)).map(|(x, y)| 0.5 * (y[0] + y[1]) * (x[1] - x[0])).sum()
}

/// Radius of an exponential disk at cumulative mass fraction q: 1 - (1 + x) e^(-x) = q,
/// x = R / R_d, by Newton's method from x = 2 (the function is monotonic and concave beyond 1).
fn exponential_disk_radius(q: f64, rd: f64) -> f64 {
    let q = q.min(1.0 - 1e-12);
    let mut x: f64 = 2.0;
    for _ in 0..100 {
        let f = 1.0 - (1.0 + x) * (-x).exp() - q;
        let df = x * (-x).exp();
        let next = (x - f / df.max(1e-300)).clamp(0.5 * x, 2.0 * x);
        if (next - x).abs() < 1e-14 * x {
            return next * rd;
        }
        x = next;
    }
    x * rd
}

/// Collisionless velocities are redrawn until the speed is below this fraction of the local
/// escape speed sqrt(-2 Phi) (Hernquist 1993, section 2.2.3): the Gaussian's tail would
/// otherwise unbind particles where the dispersion is large (the disk's centre, inside the
/// bulge).
const ESCAPE_FRACTION: f64 = 0.95;

/// The Cartesian velocity at `x` of the first cylindrical draw (v_R, v_phi, v_z) of `draw`
/// with speed below `v_max` (after 100 tries the last draw scaled down to it).
fn bound_draw(v_max: f64, mut draw: impl FnMut() -> (f64, f64, f64), x: &Vec3) -> Vec3 {
    let mut v = Vec3::zeros();
    for _ in 0..100 {
        let (v_r, v_phi, v_z) = draw();
        v = cylindrical_to_cartesian(x, v_r, v_phi, v_z);
        if v.norm() < v_max {
            return v;
        }
    }
    v * (v_max / v.norm())
}

/// A normal deviate of standard deviation `sigma` (0 for sigma = 0).
fn gauss(r: &mut rgsl::Rng, sigma: f64) -> f64 {
    if sigma > 0.0 {
        r.gaussian(sigma)
    } else {
        0.0
    }
}

/// The Cartesian velocity of cylindrical components (v_R, v_phi, v_z) at position x.
fn cylindrical_to_cartesian(x: &Vec3, v_r: f64, v_phi: f64, v_z: f64) -> Vec3 {
    let rr = (x.x * x.x + x.y * x.y).sqrt();
    let (c, s) = if rr > 0.0 { (x.x / rr, x.y / rr) } else { (1.0, 0.0) };
    Vec3::new(v_r * c - v_phi * s, v_r * s + v_phi * c, v_z)
}

/// Put the centre of mass at rest; the components' centres stay at the origin (the centre of
/// mass itself is off it by the halo's shot noise).
fn remove_mean_velocity(p: &mut Particles) {
    let m_tot: f64 = p.all.mass.iter().sum();
    let v = (0..p.len()).fold(Vec3::zeros(), |s, i| s + p.all.vel[i] * p.all.mass[i]) / m_tot;
    p.all.vel.iter_mut().for_each(|q| *q -= v);
}
