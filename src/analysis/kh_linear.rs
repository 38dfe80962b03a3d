//! Linear growth rate of the Kelvin-Helmholtz instability of a smoothed shear layer with a
//! density jump, for the profiles of McNally, Lyra & Passy (2012, eqs. 1-3).
//!
//! Incompressible, inviscid, no gravity. With perturbations v_y = v(y) exp(i k (x - c t)), the
//! linearised continuity and momentum equations give the Rayleigh equation for variable
//! density (e.g. Drazin & Reid 2004, sec. 4 with g = 0):
//!   d/dy [rho ((U - c) v' - U' v)] = k^2 rho (U - c) v.
//! With w = rho ((U - c) v' - U' v) this is the first-order system
//!   v' = (w / rho + U' v) / (U - c),   w' = k^2 rho (U - c) v,
//! integrated (RK4, complex c) from the uniform flow below, where the bounded solution is
//! v ~ exp(k y), and from the uniform flow above, where it is v ~ exp(-k y), to the layer
//! centre, where w / v must agree; a secant search on c with continuation in the layer width
//! from a thin layer finds the eigenvalue. The growth rate is k Im(c). For a vanishing layer width it
//! tends to the vortex-sheet rate k |U1 - U2| sqrt(rho1 rho2) / (rho1 + rho2) (tested).

use crate::error::{Result, SimError};
use nalgebra::Complex;

type C = Complex<f64>;

/// One side of a McNally layer centred on y = 0: f1 below, f2 above, f = f1 - fm exp(y / l) for
/// y < 0 and f2 + fm exp(-y / l) above, fm = (f1 - f2) / 2; returns (f, df/dy).
fn layer(y: f64, f1: f64, f2: f64, l: f64) -> (f64, f64) {
    let fm = 0.5 * (f1 - f2);
    if y < 0.0 {
        let e = (y / l).exp();
        (f1 - fm * e, -fm * e / l)
    } else {
        let e = (-y / l).exp();
        (f2 + fm * e, -fm * e / l)
    }
}

/// Integrate (v, w) by RK4 from y0 to y1 in `steps` steps.
#[allow(clippy::too_many_arguments)]
fn shoot(
    c: C,
    k: f64,
    rho: (f64, f64),
    u: (f64, f64),
    l: f64,
    y0: f64,
    y1: f64,
    steps: usize,
    start: (C, C),
) -> (C, C) {
    let rhs = |y: f64, v: C, w: C| -> (C, C) {
        let (r, _) = layer(y, rho.0, rho.1, l);
        let (uu, du) = layer(y, u.0, u.1, l);
        let um = C::new(uu, 0.0) - c;
        ((w / r + v * du) / um, um * v * (k * k * r))
    };
    let dy = (y1 - y0) / steps as f64;
    let (mut y, (mut v, mut w)) = (y0, start);
    for _ in 0..steps {
        let (a1, b1) = rhs(y, v, w);
        let (a2, b2) = rhs(y + 0.5 * dy, v + a1 * (0.5 * dy), w + b1 * (0.5 * dy));
        let (a3, b3) = rhs(y + 0.5 * dy, v + a2 * (0.5 * dy), w + b2 * (0.5 * dy));
        let (a4, b4) = rhs(y + dy, v + a3 * dy, w + b3 * dy);
        v += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dy / 6.0);
        w += (b1 + b2 * 2.0 + b3 * 2.0 + b4) * (dy / 6.0);
        y += dy;
    }
    (v, w)
}

/// The matching condition for phase speed c: the solution decaying below (v ~ exp(k y)) and
/// the one decaying above (v ~ exp(-k y)), shot to y = 0, must have equal w / v there (an
/// analytic function of c that vanishes at an eigenvalue).
fn mismatch(c: C, k: f64, rho: (f64, f64), u: (f64, f64), l: f64, y_max: f64, steps: usize) -> C {
    let start = |y: f64, sign: f64| {
        let (r, _) = layer(y, rho.0, rho.1, l);
        let (uu, _) = layer(y, u.0, u.1, l);
        let v = C::new(1.0, 0.0);
        (v, (C::new(uu, 0.0) - c) * v * (sign * k * r))
    };
    let (va, wa) = shoot(c, k, rho, u, l, -y_max, 0.0, steps / 2, start(-y_max, 1.0));
    let (vb, wb) = shoot(c, k, rho, u, l, y_max, 0.0, steps / 2, start(y_max, -1.0));
    wa / va - wb / vb
}

/// Growth rate k Im(c) of the unstable mode of wavenumber `k` for a layer of width `l`
/// between (rho1, u1) below and (rho2, u2) above.
pub fn growth_rate(k: f64, rho1: f64, rho2: f64, u1: f64, u2: f64, l: f64) -> Result<f64> {
    let bad = |m: &str| SimError::Usage(format!("Kelvin-Helmholtz linear theory: {m}"));
    if !(k > 0.0 && rho1 > 0.0 && rho2 > 0.0 && l > 0.0) || u1 == u2 {
        return Err(bad("needs k, densities and layer width positive and u1 != u2"));
    }
    let sheet = C::new((rho1 * u1 + rho2 * u2) / (rho1 + rho2), (u1 - u2).abs() * (rho1 * rho2).sqrt() / (rho1 + rho2));
    // continuation in the layer width from a thin layer, where the vortex sheet is close
    let mut width = l.min(1e-3 / k);
    let mut c = sheet;
    loop {
        c = phase_speed(c, k, (rho1, rho2), (u1, u2), width).map_err(|m| bad(&m))?;
        if width >= l {
            return Ok(k * c.im);
        }
        width = (width * 1.5).min(l);
    }
}

/// Secant search for the phase speed of the unstable mode of a layer of width `l`, from `guess`.
fn phase_speed(guess: C, k: f64, rho: (f64, f64), u: (f64, f64), l: f64) -> std::result::Result<C, String> {
    // far enough that the layer has decayed (exp(-y/l) < 1e-12) and exp(k y) is still modest
    let y_max = (30.0 * l).max(3.0 / k);
    let steps = ((2.0 * y_max / l) * 200.0).clamp(2000.0, 200_000.0) as usize;
    let f = |c: C| mismatch(c, k, rho, u, l, y_max, steps);
    let (mut c0, mut c1) = (guess, guess * 1.001);
    let (mut f0, mut f1) = (f(c0), f(c1));
    for _ in 0..100 {
        let d = f1 - f0;
        if d.norm() == 0.0 {
            break;
        }
        let c2 = c1 - f1 * (c1 - c0) / d;
        c0 = c1;
        f0 = f1;
        c1 = c2;
        f1 = f(c1);
        if (c1 - c0).norm() < 1e-12 * c1.norm().max(1e-3) {
            break;
        }
    }
    if !(c1.im > 0.0 && c1.im.is_finite()) || f1.norm() > 1e-6 * k {
        return Err(format!("no unstable mode found for layer width {l} (c = {c1}, residual {:.2e})", f1.norm()));
    }
    Ok(c1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A thin layer recovers the vortex sheet; the rate falls as the layer thickens.
    #[test]
    fn thin_layer_tends_to_the_vortex_sheet() {
        let k = 4.0 * PI;
        let sheet = k * 1.0 * 2f64.sqrt() / 3.0;
        let thin = growth_rate(k, 1.0, 2.0, 0.5, -0.5, 1e-4).unwrap();
        // the correction is first order in k l = 1.3e-3
        assert!((thin / sheet - 1.0).abs() < 5e-3, "thin layer {thin} vs sheet {sheet}");
        let mcnally = growth_rate(k, 1.0, 2.0, 0.5, -0.5, 0.025).unwrap();
        let thick = growth_rate(k, 1.0, 2.0, 0.5, -0.5, 0.05).unwrap();
        println!("sheet {sheet:.4}, L = 1e-4 {thin:.4}, L = 0.025 {mcnally:.4}, L = 0.05 {thick:.4}");
        assert!(mcnally < thin && thick < mcnally && thick > 0.0);
        // equal densities: the classical sheet rate k |dU| / 2
        let equal = growth_rate(k, 1.0, 1.0, 0.5, -0.5, 1e-4).unwrap();
        assert!((equal / (0.5 * k) - 1.0).abs() < 5e-3, "equal densities {equal}");
    }
}
