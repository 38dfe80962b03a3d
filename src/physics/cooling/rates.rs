//! Primordial H + He rates in collisional ionisation equilibrium (no UV background), from
//! Katz, Weinberg & Hernquist (1996, ApJS 105, 19; "KWH96"), Tables 1 and 2, which collect the
//! Cen (1992, ApJS 78, 341) fits.
//!
//! Everything is per hydrogen nucleus: abundances are n_X / n_H and the cooling function is
//! Lambda / n_H^2 in erg cm^3 s^-1. Without photo-ionisation every process is a two-body
//! collision, so the equilibrium abundances (KWH96 eqs. 33-38 with Gamma_gamma = 0) depend on T
//! only and are explicit; only Compton cooling off the CMB (one electron and a photon) scales
//! as n_e rather than n_e n_ion and so brings in the density.

/// Temperature of the CMB today [K] (the value behind KWH96's Compton constant is 2.7 K; the
/// 5.65e-36 below is 4 sigma_T a k T_cmb^4 / (m_e c) for 2.73 K).
pub const T_CMB0_K: f64 = 2.73;

/// Two-body rate coefficients at temperature T [cm^3 s^-1] (KWH96 Table 2).
#[derive(Debug, Clone, Copy)]
pub struct RateCoefficients {
    /// Radiative recombination H+ -> H0.
    pub alpha_hp: f64,
    /// Radiative recombination He+ -> He0.
    pub alpha_hep: f64,
    /// Dielectronic recombination He+ -> He0.
    pub alpha_d: f64,
    /// Radiative recombination He++ -> He+.
    pub alpha_hepp: f64,
    /// Collisional ionisation of H0.
    pub gamma_h0: f64,
    /// Collisional ionisation of He0.
    pub gamma_he0: f64,
    /// Collisional ionisation of He+.
    pub gamma_hep: f64,
}

/// The Cen (1992) high-temperature correction 1 + (T / 1e5 K)^(1/2).
fn t5(t: f64) -> f64 {
    1.0 + (t / 1e5).sqrt()
}

impl RateCoefficients {
    /// The KWH96 Table 2 fits at temperature `t` [K].
    pub fn at(t: f64) -> Self {
        let sqrt_t = t.sqrt();
        let alpha_hp = 8.4e-11 / sqrt_t * (t / 1e3).powf(-0.2) / (1.0 + (t / 1e6).powf(0.7));
        Self {
            alpha_hp,
            alpha_hep: 1.5e-10 * t.powf(-0.6353),
            alpha_d: 1.9e-3 * t.powf(-1.5) * (-4.7e5 / t).exp() * (1.0 + 0.3 * (-9.4e4 / t).exp()),
            alpha_hepp: 4.0 * alpha_hp,
            gamma_h0: 5.85e-11 * sqrt_t * (-157_809.1 / t).exp() / t5(t),
            gamma_he0: 2.38e-11 * sqrt_t * (-285_335.4 / t).exp() / t5(t),
            gamma_hep: 5.68e-12 * sqrt_t * (-631_515.0 / t).exp() / t5(t),
        }
    }
}

/// Ion abundances per hydrogen nucleus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Abundances {
    pub h0: f64,
    pub hp: f64,
    pub he0: f64,
    pub hep: f64,
    pub hepp: f64,
    /// Electrons, n_e / n_H.
    pub e: f64,
}

/// Helium nuclei per hydrogen nucleus for hydrogen mass fraction `x`: y = (1 - X) / (4 X).
pub fn helium_per_hydrogen(x: f64) -> f64 {
    (1.0 - x) / (4.0 * x)
}

impl Abundances {
    /// Collisional ionisation equilibrium at temperature `t` [K] for hydrogen mass fraction `x`
    /// (KWH96 eqs. 33-38 without photo-ionisation). Written with the ratios
    /// He+/He0 = Gamma_eHe0 / (alpha_He+ + alpha_d) and He++/He+ = Gamma_eHe+ / alpha_He++,
    /// which stay finite at every temperature.
    pub fn cie(t: f64, x: f64) -> Self {
        let r = RateCoefficients::at(t);
        let y = helium_per_hydrogen(x);
        let h0 = r.alpha_hp / (r.alpha_hp + r.gamma_h0);
        let hp = r.gamma_h0 / (r.alpha_hp + r.gamma_h0);
        let he1_over_he0 = r.gamma_he0 / (r.alpha_hep + r.alpha_d);
        let he2_over_he1 = r.gamma_hep / r.alpha_hepp;
        let he0 = y / (1.0 + he1_over_he0 * (1.0 + he2_over_he1));
        let hep = he0 * he1_over_he0;
        let hepp = hep * he2_over_he1;
        Self { h0, hp, he0, hep, hepp, e: hp + hep + 2.0 * hepp }
    }

    /// Mean molecular weight mu = rho / (m_p n_particles) = (1 + 4 y) / (1 + y + n_e / n_H),
    /// counting nuclei with the mass of the proton (as KWH96 and GADGET do).
    pub fn mean_molecular_weight(&self, x: f64) -> f64 {
        let y = helium_per_hydrogen(x);
        (1.0 + 4.0 * y) / (1.0 + y + self.e)
    }
}

/// The contributions to Lambda / n_H^2 [erg cm^3 s^-1] of KWH96 Table 1 (positive = cooling).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CoolingTerms {
    pub excitation: f64,
    pub ionisation: f64,
    pub recombination: f64,
    pub dielectronic: f64,
    pub free_free: f64,
    /// Compton exchange with the CMB (negative below its temperature).
    pub compton: f64,
}

impl CoolingTerms {
    /// Sum of every term: Lambda_net / n_H^2.
    pub fn total(&self) -> f64 {
        self.excitation + self.ionisation + self.recombination + self.dielectronic + self.free_free + self.compton
    }
}

/// Free-free Gaunt factor 1.1 + 0.34 exp[-(5.5 - log10 T)^2 / 3] (KWH96 Table 1, after
/// Spitzer & Hart 1979).
pub fn gaunt_free_free(t: f64) -> f64 {
    let d = 5.5 - t.log10();
    1.1 + 0.34 * (-d * d / 3.0).exp()
}

/// The KWH96 Table 1 cooling terms per n_H^2 at temperature `t` [K] for abundances `n`, hydrogen
/// density `n_h` [cm^-3] (which enters only Compton cooling) and redshift `z`.
pub fn cooling_terms(t: f64, n: &Abundances, n_h: f64, z: f64) -> CoolingTerms {
    let r = RateCoefficients::at(t);
    let ne = n.e;
    let zp1 = 1.0 + z;
    CoolingTerms {
        // collisional excitation of H0 (Lyman alpha) and of He+ (n = 2)
        excitation: 7.5e-19 * (-118_348.0 / t).exp() / t5(t) * ne * n.h0
            + 5.54e-17 * t.powf(-0.397) * (-473_638.0 / t).exp() / t5(t) * ne * n.hep,
        // collisional ionisation: the ionisation potentials 13.6, 24.6 and 54.4 eV in erg
        ionisation: (2.18e-11 * r.gamma_h0 * n.h0 + 3.94e-11 * r.gamma_he0 * n.he0 + 8.72e-11 * r.gamma_hep * n.hep)
            * ne,
        // radiative recombination: 1.036e-16 T erg = (3/4) k T per recombination
        recombination: 1.036e-16 * t * ne * (r.alpha_hp * n.hp + r.alpha_hep * n.hep + r.alpha_hepp * n.hepp),
        dielectronic: 6.526e-11 * r.alpha_d * ne * n.hep,
        free_free: 1.43e-27 * t.sqrt() * gaunt_free_free(t) * (n.hp + n.hep + 4.0 * n.hepp) * ne,
        compton: 5.65e-36 * ne * (t - T_CMB0_K * zp1) * zp1.powi(4) / n_h,
    }
}

/// Lambda_net / n_H^2 [erg cm^3 s^-1], n_e / n_H and mu of primordial gas in collisional
/// ionisation equilibrium at temperature `t` [K], hydrogen density `n_h` [cm^-3], redshift `z`.
pub fn primordial_cie(t: f64, n_h: f64, z: f64, x: f64) -> (f64, f64, f64) {
    let n = Abundances::cie(t, x);
    (cooling_terms(t, &n, n_h, z).total(), n.e, n.mean_molecular_weight(x))
}

/// Photoionisation equilibrium with a UV background (KWH96 eqs. 33-38 with the Gamma_gamma
/// terms): at temperature `t` [K], hydrogen density `n_h` [cm^-3] and hydrogen fraction `x`,
/// with photoionisation rates `photo`. The abundances depend on n_e through Gamma_gamma / n_e;
/// for a trial x_e = n_e / n_H they are explicit (with the ratios of `Abundances::cie`), and
/// the electrons they imply, X_e(x_e), fall as x_e rises, so ln x_e - ln X_e(x_e) has one root,
/// bracketed by x_e = 1e-30 (fully ionising) and x_e = 1 + 2y (the most electrons there are),
/// found by bisection in ln x_e to 1e-13. Returns the abundances and the relative residual
/// |x_e / X_e(x_e) - 1| at the root. Without a background this is `Abundances::cie`.
pub fn photoionisation_equilibrium(t: f64, n_h: f64, x: f64, photo: &super::uvb::PhotoRates) -> (Abundances, f64) {
    if photo.is_zero() {
        return (Abundances::cie(t, x), 0.0);
    }
    let r = RateCoefficients::at(t);
    let y = helium_per_hydrogen(x);
    let state = |xe: f64| -> Abundances {
        let ne = xe * n_h;
        let g_h0 = r.gamma_h0 + photo.gamma_h0 / ne;
        let g_he0 = r.gamma_he0 + photo.gamma_he0 / ne;
        let g_hep = r.gamma_hep + photo.gamma_hep / ne;
        let h0 = r.alpha_hp / (r.alpha_hp + g_h0);
        let hp = g_h0 / (r.alpha_hp + g_h0);
        let he1_over_he0 = g_he0 / (r.alpha_hep + r.alpha_d);
        let he2_over_he1 = g_hep / r.alpha_hepp;
        let he0 = y / (1.0 + he1_over_he0 * (1.0 + he2_over_he1));
        let hep = y / (1.0 / he1_over_he0.max(f64::MIN_POSITIVE) + 1.0 + he2_over_he1);
        let hepp = hep * he2_over_he1;
        Abundances { h0, hp, he0, hep, hepp, e: hp + hep + 2.0 * hepp }
    };
    let mismatch = |ln_xe: f64| ln_xe - state(ln_xe.exp()).e.max(f64::MIN_POSITIVE).ln();
    let (mut lo, mut hi) = (1e-30f64.ln(), (1.0 + 2.0 * y).ln());
    if mismatch(lo) >= 0.0 {
        hi = lo;
    }
    while hi - lo > 1e-13 {
        let mid = 0.5 * (lo + hi);
        if mismatch(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let xe = (0.5 * (lo + hi)).exp();
    let n = state(xe);
    (Abundances { e: xe, ..n }, (xe / n.e - 1.0).abs())
}

/// Photoheating per n_H^2 [erg cm^3 s^-1]: (n_HI qdot_HI + n_HeI qdot_HeI + n_HeII qdot_HeII)
/// / n_H^2 for abundances `n` (per n_H) at hydrogen density `n_h` [cm^-3].
pub fn photoheating(n: &Abundances, n_h: f64, photo: &super::uvb::PhotoRates) -> f64 {
    (n.h0 * photo.heat_h0 + n.he0 * photo.heat_he0 + n.hep * photo.heat_hep) / n_h
}

/// Lambda_net / n_H^2 = (cooling - photoheating) / n_H^2 [erg cm^3 s^-1], n_e / n_H and mu of
/// primordial gas in photoionisation equilibrium with `photo` at temperature `t` [K], hydrogen
/// density `n_h` [cm^-3], redshift `z` (for Compton exchange with the CMB) and hydrogen
/// fraction `x`; and the equilibrium's residual.
pub fn primordial_uvb(t: f64, n_h: f64, z: f64, x: f64, photo: &super::uvb::PhotoRates) -> ([f64; 3], f64) {
    let (n, residual) = photoionisation_equilibrium(t, n_h, x, photo);
    let net = cooling_terms(t, &n, n_h, z).total() - photoheating(&n, n_h, photo);
    ([net, n.e, n.mean_molecular_weight(x)], residual)
}

/// Specific energy u = k T / ((gamma - 1) mu(T) m_p) [erg g^-1] of primordial CIE gas at
/// temperature `t` [K], with the equilibrium mean molecular weight mu(T).
pub fn u_of_temperature(t: f64, gamma: f64, x: f64) -> f64 {
    use crate::units::{K_BOLTZMANN_CGS, M_PROTON_CGS};
    K_BOLTZMANN_CGS * t / ((gamma - 1.0) * Abundances::cie(t, x).mean_molecular_weight(x) * M_PROTON_CGS)
}

/// Temperature [K] of primordial CIE gas with specific energy `u` [erg g^-1], solving
/// u = k T / ((gamma - 1) mu(T) m_p) with the equilibrium mu(T) by Brent's method (GSL),
/// between 1 K and 1e10 K. The independent twin of the table's T(u) interpolation.
pub fn temperature_of_u(u: f64, gamma: f64, x: f64) -> Option<f64> {
    let f = move |ln_t: f64| (u_of_temperature(ln_t.exp(), gamma, x) / u).ln();
    rgsl::error::set_error_handler_off();
    let mut s = rgsl::RootFSolver::new(rgsl::RootFSolverType::brent())?;
    s.set(f, 0.0, 10.0 * std::f64::consts::LN_10).ok()?;
    for _ in 0..200 {
        s.iterate().ok()?;
        if rgsl::roots::test_interval(s.x_lower(), s.x_upper(), 0.0, 1e-14) == rgsl::Value::Success {
            break;
        }
    }
    Some(s.root().exp())
}

/// A parcel of primordial gas cooling at fixed density, in cgs.
#[derive(Debug, Clone, Copy)]
pub struct IsochoricGas {
    /// Hydrogen number density [cm^-3].
    pub n_h: f64,
    /// Mass density [g cm^-3].
    pub rho: f64,
    pub redshift: f64,
    pub gamma: f64,
    /// Hydrogen mass fraction.
    pub x: f64,
    /// Specific energy of the temperature floor [erg g^-1].
    pub u_floor: f64,
}

/// Isochoric cooling of primordial CIE gas evaluated straight from the rates (no table): u(t)
/// [erg g^-1] at each of `times` [s] (increasing) from `u0`, never below the floor. Classical
/// RK4 with steps of 1e-4 of the local cooling time: the high-accuracy reference for the table
/// and its exact integration.
pub fn isochoric_reference(gas: &IsochoricGas, u0: f64, times: &[f64]) -> Vec<f64> {
    let &IsochoricGas { n_h, rho, redshift, gamma, x, u_floor } = gas;
    let rate = |u: f64| -> f64 {
        if u <= u_floor {
            return 0.0;
        }
        let t = temperature_of_u(u, gamma, x).unwrap_or(f64::NAN);
        -n_h * n_h / rho * primordial_cie(t, n_h, redshift, x).0
    };
    let (mut u, mut t) = (u0, 0.0);
    let mut out = Vec::with_capacity(times.len());
    for &t_out in times {
        while t < t_out && u > u_floor {
            let r = rate(u);
            let h = (1e-4 * u / -r).min(t_out - t);
            let k2 = rate((u + 0.5 * h * r).max(u_floor));
            let k3 = rate((u + 0.5 * h * k2).max(u_floor));
            let k4 = rate((u + h * k3).max(u_floor));
            u = (u + h / 6.0 * (r + 2.0 * k2 + 2.0 * k3 + k4)).max(u_floor);
            t += h;
        }
        t = t.max(t_out);
        out.push(u);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const X: f64 = 0.76;

    /// Reference values of ../shared/reference/PHYSICS-NOTES.md (section 1), from an independent
    /// implementation of the same KWH96 rates: log T, x_HI, n_e / n_H, Lambda / n_H^2.
    const REFERENCE: [(f64, f64, f64, f64); 9] = [
        (4.0, 0.999, 0.001, 5.05e-27),
        (4.2, 0.593, 0.407, 7.54e-23),
        (4.4, 0.022, 0.987, 1.04e-22),
        (4.6, 1.3e-3, 1.072, 4.02e-23),
        (5.0, 4.6e-5, 1.144, 5.44e-23),
        (5.4, 6.6e-6, 1.158, 1.08e-23),
        (6.0, 8.8e-7, 1.158, 5.69e-24),
        (7.0, 4.2e-8, 1.158, 9.84e-24),
        (8.0, 1.8e-9, 1.158, 2.54e-23),
    ];

    #[test]
    fn matches_independent_reference_values() {
        for &(log_t, x_hi, ne, lambda) in &REFERENCE {
            let t = 10f64.powf(log_t);
            let n = Abundances::cie(t, X);
            // n_H = 1e3 and z = 0: Compton below 1e-4 of the total everywhere here
            let l = cooling_terms(t, &n, 1e3, 0.0).total();
            // the reference values have three significant digits
            assert!((l / lambda - 1.0).abs() < 6e-3, "log T {log_t}: Lambda {l:.4e} vs {lambda:.3e}");
            assert!((n.h0 / x_hi - 1.0).abs() < 0.04, "log T {log_t}: x_HI {:.4e} vs {x_hi}", n.h0);
            assert!((n.e - ne).abs() < 6e-4 + 1e-3 * ne, "log T {log_t}: n_e {:.4} vs {ne}", n.e);
        }
    }

    #[test]
    fn ionisation_landmarks_and_conservation() {
        let y = helium_per_hydrogen(X);
        for k in 0..=80 {
            let t = 10f64.powf(1.0 + 0.1 * k as f64);
            let n = Abundances::cie(t, X);
            assert!(((n.h0 + n.hp) - 1.0).abs() < 1e-14);
            assert!(((n.he0 + n.hep + n.hepp) - y).abs() < 1e-14 * y.max(1.0));
            assert!(n.h0 >= 0.0 && n.hep >= 0.0 && n.hepp >= 0.0);
        }
        // x_HI = 1/2 at 1.64e4 K and He++ = He/2 at 8.27e4 K (PHYSICS-NOTES.md, KWH column)
        let half_h = bisect(1e4, 3e4, |t| Abundances::cie(t, X).h0 - 0.5);
        assert!((half_h / 1.64e4 - 1.0).abs() < 5e-3, "{half_h}");
        let half_he = bisect(5e4, 2e5, |t| Abundances::cie(t, X).hepp / y - 0.5);
        assert!((half_he / 8.27e4 - 1.0).abs() < 5e-3, "{half_he}");
        // fully ionised: mu = 4 / (8 - 5 Y) with Y = 1 - X
        let mu = Abundances::cie(1e8, X).mean_molecular_weight(X);
        assert!((mu - 4.0 / (8.0 - 5.0 * (1.0 - X))).abs() < 1e-6, "{mu}");
    }

    #[test]
    fn temperature_of_u_inverts_u_of_t() {
        use crate::units::{K_BOLTZMANN_CGS, M_PROTON_CGS};
        for log_t in [2.0, 4.1, 4.25, 4.7, 6.0, 8.5] {
            let t = 10f64.powf(log_t);
            let mu = Abundances::cie(t, X).mean_molecular_weight(X);
            let u = K_BOLTZMANN_CGS * t / ((2.0 / 3.0) * mu * M_PROTON_CGS);
            let back = temperature_of_u(u, 5.0 / 3.0, X).unwrap();
            assert!((back / t - 1.0).abs() < 1e-10, "log T {log_t}: {back}");
        }
    }

    #[test]
    fn free_free_dominates_at_1e8_kelvin() {
        let t = 1e8;
        let c = cooling_terms(t, &Abundances::cie(t, X), 1.0, 0.0);
        let frac = c.free_free / c.total();
        assert!((frac - 0.98).abs() < 0.01, "{frac}");
    }

    #[test]
    fn compton_scales_with_redshift_and_changes_sign_at_the_cmb() {
        let n = Abundances::cie(1e6, X);
        let c0 = cooling_terms(1e6, &n, 1e-4, 0.0).compton;
        let c3 = cooling_terms(1e6, &n, 1e-4, 3.0).compton;
        assert!((c3 / c0 - 256.0 * (1e6 - 4.0 * T_CMB0_K) / (1e6 - T_CMB0_K)).abs() < 1e-9);
        assert!(cooling_terms(2.0, &n, 1.0, 0.0).compton < 0.0);
    }

    fn bisect(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
        let s = f(lo).signum();
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if f(mid).signum() == s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}
