//! Radiative cooling: Lambda(u, rho) from tables (or constant) in the first-law term.
//!
//! - `rates`: the KWH96 primordial rates and CIE abundances;
//! - `table`: the HDF5 table layout, the primordial table galforge computes and the
//!   Wiersma et al. (2009) conversion;
//! - `lambda`: the run's cooling function and its exact (Townsend 2009) integration;
//! - this file: the `cooling` stage.
//!
//! The stage works in the kicks, operator-split around the hydrodynamics: each half-kick of a
//! gas particle first applies the hydro rate of the thermal variable (the hydro stage), then
//! cools the particle isochorically at its current density for the same half step, exactly.
//! A full step is thus cool(dt/2) . hydro KDK . cool(dt/2) in the order the kicks meet it,
//! whatever the time bin. The change enters A in the entropy formulations (at fixed density,
//! A = (gamma - 1) u / rho^(gamma - 1)) and u in the energy formulation. The opening half adds
//! its mean cooling rate to the particle's thermal rate, so inactive particles are predicted
//! (and woken by the limiter) with their cooling included; the next force computation resets
//! that rate. Every particle's radiated energy m (u_before - u_after) is summed for the
//! diagnostics.

pub mod lambda;
pub mod net;
pub mod rates;
pub mod schedule;
pub mod table;
pub mod uvb;

use crate::config::{Config, CoolingModel};
use crate::error::{Result, SimError};
use crate::integrate::timeline::Timeline;
use crate::io::fields::{FieldData, Values};
use crate::math::ordered_sum;
use crate::particles::permute_vec;
use crate::physics::eos::Eos;
use crate::pipeline::{ActiveSet, Per, Stage, StageArrays, State, StepCtx};
use crate::units::{Dims, M_PROTON_CGS};
use lambda::{CollapseParams, CoolingFunction};
use net::NetCooling;
use rayon::prelude::*;
use std::path::PathBuf;
use table::CoolingTable;

/// Conversions between internal units and cgs for the cooling rates.
#[derive(Debug, Clone, Copy)]
struct CgsFactors {
    /// erg g^-1 per internal specific energy.
    u: f64,
    /// g cm^-3 per internal density.
    rho: f64,
    /// s per internal time.
    time: f64,
}

/// The radiative cooling stage.
pub struct Cooling {
    function: Function,
    eos: Eos,
    cgs: CgsFactors,
    /// Hydrogen mass fraction X.
    x: f64,
    /// Energy each gas particle has radiated since the start, counting the whole opening
    /// half of its current step [internal energy].
    radiated: Vec<f64>,
    /// The part of `radiated` that belongs to the opening half of the current step, still in
    /// the future at the step's start: the diagnostics count radiated - pending, which at a
    /// sync point is the energy radiated up to that time.
    pending: Vec<f64>,
    /// Mean radiated power of the opening half [internal energy per tick], for the limiter's
    /// wake-up (which shifts the half-kicked thermal variable by its rate times the shift).
    power: Vec<f64>,
    /// The same three books for the energy absorbed from a UV background (photoheating alone:
    /// `radiated` is net of it, and of the floor's lifts).
    absorbed: Vec<f64>,
    pending_absorbed: Vec<f64>,
    power_absorbed: Vec<f64>,
    /// What the model does and does not photoionise, for the log's first diagnostics row
    /// (taken when written).
    description: Option<String>,
    /// A redshift that changes with time (`cooling.redshift_of_time`), which `function`
    /// follows.
    schedule: Option<schedule::RedshiftSchedule>,
}

/// The table file a config names, or the model's default.
pub fn table_path(cfg: &Config) -> PathBuf {
    let c = &cfg.cooling;
    if !c.table.as_os_str().is_empty() {
        return c.table.clone();
    }
    let name = match c.model {
        CoolingModel::CieMetals => table::METALS_FILE,
        CoolingModel::PrimordialUvb => table::UVB_FILE,
        _ => table::PRIMORDIAL_FILE,
    };
    table::default_table_dir().join(name)
}

/// The UV background file of a config: `cooling.uvb_file`, or the Faucher-Giguere (2020) file in
/// tables/sources/.
pub fn uvb_path(cfg: &Config) -> PathBuf {
    let f = &cfg.cooling.uvb_file;
    if f.as_os_str().is_empty() {
        table::default_table_dir().join(uvb::FG20_FILE)
    } else {
        f.clone()
    }
}

/// A run's cooling function: Lambda > 0 in collisional ionisation equilibrium (or constant),
/// or Lambda_net of either sign with a UV background.
#[derive(Debug, Clone)]
pub enum Function {
    Cie(CoolingFunction),
    Net(NetCooling),
}

impl Function {
    /// Specific energy [erg g^-1] after `dt` [s] of isochoric cooling (or heating) from `u`
    /// at hydrogen density `n_h` [cm^-3] and density `rho` [g cm^-3].
    pub fn cool(&self, u: f64, n_h: f64, rho: f64, dt: f64) -> f64 {
        match self {
            Function::Cie(f) => f.cool(u, n_h, rho, dt),
            Function::Net(f) => f.cool(u, n_h, rho, dt),
        }
    }

    /// Lambda_net / n_H^2 [erg cm^3 s^-1] (negative: net heating).
    pub fn lambda(&self, u: f64, n_h: f64) -> f64 {
        match self {
            Function::Cie(f) => f.lambda(u, n_h),
            Function::Net(f) => f.lambda(u, n_h),
        }
    }

    /// Temperature [K] at `u` [erg g^-1] and `n_h` [cm^-3].
    pub fn temperature(&self, u: f64, n_h: f64) -> f64 {
        match self {
            Function::Cie(f) => f.temperature(u),
            Function::Net(f) => f.temperature(u, n_h),
        }
    }

    /// n_e / n_H at `u` [erg g^-1] and `n_h` [cm^-3].
    pub fn electron_abundance(&self, u: f64, n_h: f64) -> f64 {
        match self {
            Function::Cie(f) => f.electron_abundance(u),
            Function::Net(f) => f.electron_abundance(u, n_h),
        }
    }

    /// Specific energy of the temperature floor [erg g^-1].
    pub fn u_floor(&self) -> f64 {
        match self {
            Function::Cie(f) => f.u_floor(),
            Function::Net(f) => f.u_floor(),
        }
    }
}

/// The run's cooling function from its config (reads the table for the tabulated models, or
/// computes the UV-background table from `cooling.uvb_file`).
pub fn cooling_function(cfg: &Config) -> Result<Function> {
    let c = &cfg.cooling;
    let gamma = cfg.hydro.gamma;
    if c.model == CoolingModel::ConstantLambda {
        return Ok(Function::Cie(CoolingFunction::constant(
            c.lambda_cgs,
            c.mu,
            c.hydrogen_fraction,
            gamma,
            c.t_min_kelvin,
        )));
    }
    // primordial-uvb at a fixed redshift: the slice at exactly that redshift, computed from the
    // background (0.1 s), unless a table is named
    let uvb_slice = c.model == CoolingModel::PrimordialUvb && c.table.as_os_str().is_empty();
    let (path, t) = if uvb_slice {
        let file = uvb_path(cfg);
        let background = uvb::UvBackground::read(&file)?;
        (
            file,
            CoolingTable::primordial_uvb_at(
                c.hydrogen_fraction,
                &background,
                vec![c.redshift],
                table::UVB_SLICE_ROWS_PER_DEX,
            )
            .0,
        )
    } else {
        let path = table_path(cfg);
        let t = CoolingTable::read(&path)?;
        (path, t)
    };
    let want = match c.model {
        CoolingModel::PrimordialUvb => "primordial-uvb",
        CoolingModel::CieMetals => "cie-metals",
        _ => "primordial-cie",
    };
    if t.model != want {
        return Err(SimError::input(
            &path,
            format!("table model is `{}` but cooling.model = \"{want}\" needs a `{want}` table", t.model),
        ));
    }
    check_hydrogen_fraction(&path, &t, c.hydrogen_fraction)?;
    if c.model == CoolingModel::PrimordialUvb {
        return NetCooling::from_table(&t, gamma, c.redshift, c.t_min_kelvin)
            .map(Function::Net)
            .map_err(|m| SimError::input(&path, m));
    }
    let p = CollapseParams {
        gamma,
        redshift: c.redshift,
        metallicity_solar: c.metallicity_solar,
        t_min_kelvin: c.t_min_kelvin,
    };
    CoolingFunction::from_table(&t, &p).map(Function::Cie).map_err(|m| SimError::input(&path, m))
}

/// The log's line on what a cooling model does and does not photoionise.
fn describe(cfg: &Config) -> String {
    let c = &cfg.cooling;
    let floor = c.t_min_kelvin;
    match c.model {
        CoolingModel::PrimordialUvb => {
            let bg = if c.uvb_file.as_os_str().is_empty() {
                format!("Faucher-Giguere (2020, tables/{})", uvb::FG20_FILE)
            } else {
                c.uvb_file.display().to_string()
            };
            let how = if c.table.as_os_str().is_empty() {
                "rates computed at start-up for this redshift".to_string()
            } else {
                format!("table {} interpolated in ln(1 + z)", c.table.display())
            };
            let z = if c.redshift_of_time.is_empty() {
                format!("z = {}", c.redshift)
            } else {
                let r = &c.redshift_of_time;
                format!(
                    "z from {} at t = {} to {} at t = {} (cooling.redshift_of_time, slices {} apart in ln(1 + z))",
                    r[0][1],
                    r[0][0],
                    r[r.len() - 1][1],
                    r[r.len() - 1][0],
                    schedule::SLICE_STEP
                )
            };
            format!(
                "cooling: primordial-uvb: H and He in photoionisation equilibrium with the UV background {bg} at {z} \
                 ({how}), photoheating included, Lambda_net of either sign integrated exactly; no metals; floor {floor} K"
            )
        }
        CoolingModel::CieMetals => format!(
            "cooling: cie-metals: H, He and metals in collisional ionisation equilibrium (Wiersma et al. 2009 z_collis): \
             nothing is photoionised, no UV background; floor {floor} K"
        ),
        CoolingModel::PrimordialCie => format!(
            "cooling: primordial-cie: H and He in collisional ionisation equilibrium, no UV background; floor {floor} K"
        ),
        _ => format!("cooling: constant Lambda / n_H^2 = {:e} erg cm^3 s^-1, no UV background; floor {floor} K", c.lambda_cgs),
    }
}

fn check_hydrogen_fraction(path: &std::path::Path, t: &CoolingTable, x: f64) -> Result<()> {
    if (t.hydrogen_fraction - x).abs() > 1e-9 {
        return Err(SimError::input(
            path,
            format!(
                "table was computed for hydrogen fraction {} but cooling.hydrogen_fraction = {x}",
                t.hydrogen_fraction
            ),
        ));
    }
    Ok(())
}

impl Cooling {
    /// The floor on u [internal velocity^2]: the gas's predictions stay at or above it
    /// (`physics::gas_prediction`), since the linear prediction from a step's mean cooling rate
    /// would undershoot where the gas reached the floor early in the step.
    pub fn u_floor(&self) -> f64 {
        self.function.u_floor() / self.cgs.u
    }

    /// The stage for `cfg` (reads and checks the table).
    pub fn new(cfg: &Config) -> Result<Self> {
        let units = cfg.units.units();
        let cgs = CgsFactors {
            u: units.cgs_factor(Dims::SPECIFIC_ENERGY),
            rho: units.cgs_factor(Dims::DENSITY),
            time: units.time_s(),
        };
        let c = &cfg.cooling;
        let mut schedule = None;
        let function = if c.redshift_of_time.is_empty() {
            cooling_function(cfg)?
        } else {
            let file = uvb_path(cfg);
            let background = uvb::UvBackground::read(&file)?;
            let mut s = schedule::RedshiftSchedule::new(
                &c.redshift_of_time,
                background,
                c.hydrogen_fraction,
                cfg.hydro.gamma,
                c.t_min_kelvin,
            );
            let f = s.update(cfg.time.t_begin).map_err(|m| SimError::input(&file, m))?;
            schedule = Some(s);
            Function::Net(f.ok_or_else(|| SimError::input(&file, "no cooling function at the start"))?)
        };
        Ok(Self {
            function,
            eos: Eos::new(&cfg.hydro),
            cgs,
            x: cfg.cooling.hydrogen_fraction,
            radiated: vec![],
            pending: vec![],
            power: vec![],
            absorbed: vec![],
            pending_absorbed: vec![],
            power_absorbed: vec![],
            description: Some(describe(cfg)),
            schedule,
        })
    }

    /// Give the per-particle books `n` entries (new entries zero).
    fn resize(&mut self, n: usize) {
        for v in self.books_mut() {
            v.resize(n, 0.0);
        }
    }

    /// The six per-particle books, in checkpoint order.
    fn books_mut(&mut self) -> [&mut Vec<f64>; 6] {
        [
            &mut self.radiated,
            &mut self.pending,
            &mut self.power,
            &mut self.absorbed,
            &mut self.pending_absorbed,
            &mut self.power_absorbed,
        ]
    }

    /// Names of the books in checkpoints.
    const BOOKS: [&'static str; 6] = ["radiated", "pending", "power", "absorbed", "pending_absorbed", "power_absorbed"];

    /// Hydrogen number density [cm^-3] of internal density `rho`.
    fn n_h(&self, rho: f64) -> f64 {
        self.x * rho * self.cgs.rho / M_PROTON_CGS
    }

    /// Specific energy after cooling for `dt` [internal] from `u` at density `rho` [internal].
    pub fn cool_internal(&self, u: f64, rho: f64, dt: f64) -> f64 {
        let c = &self.cgs;
        self.function.cool(u * c.u, self.n_h(rho), rho * c.rho, dt * c.time) / c.u
    }

    /// du/dt from cooling at u and rho [internal specific energy / internal time].
    fn du_dt(&self, u: f64, rho: f64) -> f64 {
        let c = &self.cgs;
        let n_h = self.n_h(rho);
        let lambda = self.function.lambda(u * c.u, n_h);
        if u * c.u <= self.function.u_floor() && lambda > 0.0 {
            return 0.0;
        }
        -n_h * n_h / (rho * c.rho) * lambda * c.time / c.u
    }
}

impl Stage for Cooling {
    fn name(&self) -> &'static str {
        "cooling"
    }

    /// Follow a time-dependent redshift: the kicks of this step cool with the function at the
    /// step's time.
    fn run(&mut self, ctx: &StepCtx, state: &mut State) -> Result<()> {
        self.resize(state.particles.n_gas);
        if let Some(s) = &mut self.schedule {
            let t = ctx.timeline.time(ctx.ti_current);
            let next = s.update(t).map_err(|msg| SimError::Physics { stage: "cooling", msg })?;
            if let Some(f) = next {
                self.function = Function::Net(f);
            }
        }
        Ok(())
    }

    /// Book the wake-ups the hydro limiter (which runs before this stage) listed in `state.woken`: a woken
    /// particle's half-kicked thermal variable was shifted by its rate, cooling included, times
    /// the move of its step's midpoint, so its booked radiated energy moves by its mean power
    /// times the same shift.
    fn limit_bins(&mut self, _ctx: &StepCtx, state: &mut State) -> Result<()> {
        self.resize(state.particles.n_gas);
        for &(j, shift) in &state.woken {
            self.radiated[j] += self.power[j] * shift;
            self.pending[j] += self.power[j] * shift;
            self.absorbed[j] += self.power_absorbed[j] * shift;
            self.pending_absorbed[j] += self.power_absorbed[j] * shift;
        }
        Ok(())
    }

    fn half_kick(&mut self, state: &mut State, active: &ActiveSet, tl: &Timeline, _ti: u64, opening: bool) {
        let p = &mut state.particles;
        let n_gas = p.n_gas;
        if n_gas == 0 || !p.gas.has_sph() {
            return;
        }
        self.resize(n_gas);
        let (all, g) = (&p.all, &mut p.gas);
        let this = &*self;
        let (eos, entropy) = (&this.eos, this.eos.integrates_entropy);
        let u_floor = this.function.u_floor() / this.cgs.u;
        // the active gas particles: (index, new thermal variable, energy radiated net of what
        // the floor lifted and the background heated, energy absorbed from the background)
        let updates: Vec<(usize, f64, f64, f64)> = active
            .below(n_gas)
            .par_iter()
            .with_min_len(crate::math::PAR_MIN_LEN)
            .map(|&i| {
                let rho = g.density[i];
                let x = g.thermal[i];
                let u = if entropy { eos.u_from_entropy(x, rho) } else { x };
                let half = 0.5 * tl.dt_of_bin(all.time_bin[i]);
                // the floor holds after every kick: gas that the hydro took below it (adiabatic
                // expansion) is raised to it, booked as negative radiated energy
                let u_cooled = this.cool_internal(u, rho, half);
                let u_new = u_cooled.max(u_floor);
                let x_new = if entropy { eos.entropy_from_u(u_new, rho) } else { u_new };
                (i, x_new, all.mass[i] * (u - u_new), all.mass[i] * (u_cooled - u).max(0.0))
            })
            .collect();
        for (i, x_new, e, heat) in updates {
            let half_dt = 0.5 * tl.dt_of_bin(all.time_bin[i]);
            if opening && half_dt > 0.0 {
                g.thermal_rate[i] += (x_new - g.thermal[i]) / half_dt;
            }
            g.thermal[i] = x_new;
            self.radiated[i] += e;
            self.absorbed[i] += heat;
            if opening {
                let half_ticks = 0.5 * Timeline::ticks_of_bin(all.time_bin[i]) as f64;
                self.pending[i] = e;
                self.power[i] = e / half_ticks;
                self.pending_absorbed[i] = heat;
                self.power_absorbed[i] = heat / half_ticks;
            } else {
                self.pending[i] = 0.0;
                self.pending_absorbed[i] = 0.0;
            }
        }
    }

    fn radiated_energy(&self, _state: &State) -> f64 {
        ordered_sum(self.radiated.len(), |i| self.radiated[i] - self.pending[i])
    }

    fn diagnostics_columns(&self) -> Vec<&'static str> {
        if matches!(self.function, Function::Net(_)) {
            vec!["e_absorbed"]
        } else {
            vec![]
        }
    }

    /// e_absorbed: the energy the gas has absorbed from the UV background up to now (e_rad is
    /// net of it: radiated minus absorbed, so e_total stays as it was). The first row also
    /// logs what the model photoionises.
    fn diagnostics(&mut self, _state: &State) -> (Vec<f64>, Vec<String>) {
        let lines: Vec<String> = self.description.take().into_iter().collect();
        if !matches!(self.function, Function::Net(_)) {
            return (vec![], lines);
        }
        let n = self.absorbed.len();
        (vec![ordered_sum(n, |i| self.absorbed[i] - self.pending_absorbed[i])], lines)
    }

    fn output_fields(&self, state: &State) -> Vec<FieldData<'static>> {
        let p = &state.particles;
        let g = &p.gas;
        if p.n_gas == 0 || !g.has_sph() {
            return vec![];
        }
        let c = &self.cgs;
        let n = p.n_gas;
        let at = |i: usize| (g.u[i] * c.u, self.n_h(g.density[i]));
        let t: Vec<f64> = (0..n).into_par_iter().map(|i| self.function.temperature(at(i).0, at(i).1)).collect();
        let ne: Vec<f64> = (0..n).into_par_iter().map(|i| self.function.electron_abundance(at(i).0, at(i).1)).collect();
        let rate: Vec<f64> = (0..n).into_par_iter().map(|i| self.du_dt(g.u[i], g.density[i])).collect();
        let radiated = if self.radiated.len() == n { self.radiated.clone() } else { vec![0.0; n] };
        let f = |name: &str, dims: Dims, desc: &str, v: Vec<f64>| FieldData {
            name: name.into(),
            ptype: 0,
            dims,
            description: desc.into(),
            values: Values::F64(v.into()),
        };
        vec![
            f("Temperature", Dims::NONE, "Gas temperature [K] from u and the ionisation state of the cooling table", t),
            f("ElectronAbundance", Dims::NONE, "n_e / n_H of the cooling table at the particle's u", ne),
            f(
                "CoolingRate",
                Dims::new(-1, 0, 3),
                "Radiative du/dt at the particle's u and density (negative: cooling)",
                rate,
            ),
            f("RadiatedEnergy", Dims::new(0, 1, 2), "Energy the particle has radiated since the start", radiated),
        ]
    }

    fn travelling_arrays(&mut self) -> Vec<(&'static str, Per, &mut Vec<f64>)> {
        Self::BOOKS.into_iter().zip(self.books_mut()).map(|(name, v)| (name, Per::Gas, v)).collect()
    }

    fn permute(&mut self, perm: &[usize]) {
        let n = self.radiated.len();
        if n > 0 {
            let perm = &perm[..n];
            for v in self.books_mut() {
                permute_vec(v, perm);
            }
        }
    }

    fn save(&self, _state: &State) -> StageArrays {
        let books =
            [&self.radiated, &self.pending, &self.power, &self.absorbed, &self.pending_absorbed, &self.power_absorbed];
        Self::BOOKS.into_iter().zip(books).map(|(name, v)| (name.to_string(), v.clone())).collect()
    }

    fn restore(&mut self, arrays: StageArrays, state: &mut State) -> Result<()> {
        let n_gas = state.particles.n_gas;
        if let Some((name, a)) = arrays.iter().find(|(_, a)| !a.is_empty() && a.len() != n_gas) {
            return Err(SimError::Physics {
                stage: "cooling",
                msg: format!("checkpoint array `{name}` has {} entries for {n_gas} gas particles", a.len()),
            });
        }
        let mut slots: Vec<(&str, &mut Vec<f64>)> = Self::BOOKS.into_iter().zip(self.books_mut()).collect();
        crate::pipeline::restore_named(arrays, &mut slots);
        self.resize(n_gas);
        Ok(())
    }
}
