//! Exact solution of the Riemann problem of the Euler equations for an ideal gas (Toro 2009,
//! "Riemann Solvers and Numerical Methods for Fluid Dynamics", 3rd ed., chapter 4): the star
//! pressure from the root of f_L(p) + f_R(p) + (u_R - u_L) = 0 (eqs. 4.5-4.8) by Newton's
//! method with the two-rarefaction starting guess, the star velocity (eq. 4.9), and the
//! self-similar solution sampled at x / t (section 4.5). Used by `galforge analyze sod`.

use crate::error::{Result, SimError};

/// A uniform state: density, velocity, pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    pub rho: f64,
    pub u: f64,
    pub p: f64,
}

/// The solved problem: initial states, gamma, and the star region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Riemann {
    pub left: Primitive,
    pub right: Primitive,
    pub gamma: f64,
    /// Pressure and velocity between the waves.
    pub p_star: f64,
    pub u_star: f64,
    /// Densities left and right of the contact.
    pub rho_star_left: f64,
    pub rho_star_right: f64,
}

fn sound_speed(s: &Primitive, g: f64) -> f64 {
    (g * s.p / s.rho).sqrt()
}

/// Toro eqs. 4.6-4.7 and their derivative (4.37): the velocity jump across a wave from state
/// `s` to pressure `p` (shock for p > p_s, rarefaction otherwise).
fn wave_function(p: f64, s: &Primitive, g: f64) -> (f64, f64) {
    let c = sound_speed(s, g);
    if p > s.p {
        let a = 2.0 / ((g + 1.0) * s.rho);
        let b = (g - 1.0) / (g + 1.0) * s.p;
        let q = (a / (p + b)).sqrt();
        ((p - s.p) * q, q * (1.0 - 0.5 * (p - s.p) / (b + p)))
    } else {
        let e = (g - 1.0) / (2.0 * g);
        let r = (p / s.p).powf(e);
        (2.0 * c / (g - 1.0) * (r - 1.0), 1.0 / (s.rho * c) * (p / s.p).powf(-(g + 1.0) / (2.0 * g)))
    }
}

impl Riemann {
    /// Solve the problem with states `left`, `right` and adiabatic index `gamma`.
    pub fn solve(left: Primitive, right: Primitive, gamma: f64) -> Result<Self> {
        let (cl, cr) = (sound_speed(&left, gamma), sound_speed(&right, gamma));
        let du = right.u - left.u;
        // pressure positivity condition (Toro eq. 4.40): no vacuum is generated
        if 2.0 / (gamma - 1.0) * (cl + cr) <= du {
            return Err(SimError::Usage("the Riemann problem generates vacuum".into()));
        }
        // two-rarefaction guess (Toro eq. 4.46)
        let e = (gamma - 1.0) / (2.0 * gamma);
        let mut p = ((cl + cr - 0.5 * (gamma - 1.0) * du) / (cl / left.p.powf(e) + cr / right.p.powf(e))).powf(1.0 / e);
        for _ in 0..100 {
            let (fl, dfl) = wave_function(p, &left, gamma);
            let (fr, dfr) = wave_function(p, &right, gamma);
            let next = (p - (fl + fr + du) / (dfl + dfr)).max(1e-14 * p);
            let change = 2.0 * (next - p).abs() / (next + p);
            p = next;
            if change < 1e-14 {
                break;
            }
        }
        let (fl, _) = wave_function(p, &left, gamma);
        let (fr, _) = wave_function(p, &right, gamma);
        let u_star = 0.5 * (left.u + right.u) + 0.5 * (fr - fl);
        let rho_star = |s: &Primitive| {
            let gm = (gamma - 1.0) / (gamma + 1.0);
            if p > s.p {
                s.rho * (p / s.p + gm) / (gm * p / s.p + 1.0) // shock, Toro eq. 4.50
            } else {
                s.rho * (p / s.p).powf(1.0 / gamma) // rarefaction, eq. 4.53
            }
        };
        Ok(Self {
            left,
            right,
            gamma,
            p_star: p,
            u_star,
            rho_star_left: rho_star(&left),
            rho_star_right: rho_star(&right),
        })
    }

    /// Speed of the left shock or of the left rarefaction's head and tail (head, tail).
    pub fn left_wave_speeds(&self) -> (f64, f64) {
        let (g, s) = (self.gamma, &self.left);
        let c = sound_speed(s, g);
        if self.p_star > s.p {
            let v = s.u - c * ((g + 1.0) / (2.0 * g) * self.p_star / s.p + (g - 1.0) / (2.0 * g)).sqrt();
            (v, v)
        } else {
            let c_star = c * (self.p_star / s.p).powf((g - 1.0) / (2.0 * g));
            (s.u - c, self.u_star - c_star)
        }
    }

    /// Speed of the right shock or of the right rarefaction's tail and head (tail, head).
    pub fn right_wave_speeds(&self) -> (f64, f64) {
        let (g, s) = (self.gamma, &self.right);
        let c = sound_speed(s, g);
        if self.p_star > s.p {
            let v = s.u + c * ((g + 1.0) / (2.0 * g) * self.p_star / s.p + (g - 1.0) / (2.0 * g)).sqrt();
            (v, v)
        } else {
            let c_star = c * (self.p_star / s.p).powf((g - 1.0) / (2.0 * g));
            (self.u_star + c_star, s.u + c)
        }
    }

    /// The solution at similarity coordinate xi = (x - x0) / t (Toro section 4.5).
    pub fn sample(&self, xi: f64) -> Primitive {
        let g = self.gamma;
        if xi <= self.u_star {
            let s = &self.left;
            let (head, tail) = self.left_wave_speeds();
            if xi <= head {
                *s
            } else if xi >= tail {
                Primitive { rho: self.rho_star_left, u: self.u_star, p: self.p_star }
            } else {
                // inside the left fan, Toro eq. 4.56
                let c = sound_speed(s, g);
                let f = 2.0 / (g + 1.0) + (g - 1.0) / ((g + 1.0) * c) * (s.u - xi);
                Primitive {
                    rho: s.rho * f.powf(2.0 / (g - 1.0)),
                    u: 2.0 / (g + 1.0) * (c + 0.5 * (g - 1.0) * s.u + xi),
                    p: s.p * f.powf(2.0 * g / (g - 1.0)),
                }
            }
        } else {
            let s = &self.right;
            let (tail, head) = self.right_wave_speeds();
            if xi >= head {
                *s
            } else if xi <= tail {
                Primitive { rho: self.rho_star_right, u: self.u_star, p: self.p_star }
            } else {
                // inside the right fan, Toro eq. 4.63
                let c = sound_speed(s, g);
                let f = 2.0 / (g + 1.0) - (g - 1.0) / ((g + 1.0) * c) * (s.u - xi);
                Primitive {
                    rho: s.rho * f.powf(2.0 / (g - 1.0)),
                    u: 2.0 / (g + 1.0) * (-c + 0.5 * (g - 1.0) * s.u + xi),
                    p: s.p * f.powf(2.0 * g / (g - 1.0)),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sod (1978) at t = 0.2, x0 = 0.5, against the table of ../shared/reference/PHYSICS-NOTES.md
    /// (independent implementations; the gamma = 1.4 row is Toro's test 1).
    #[test]
    fn sod_matches_reference_values() {
        let (l, r) = (Primitive { rho: 1.0, u: 0.0, p: 1.0 }, Primitive { rho: 0.125, u: 0.0, p: 0.1 });
        let rows = [
            (1.4, [0.303130, 0.927453, 0.426319, 0.265574, 1.752156], [0.26336, 0.48595, 0.68549, 0.85043]),
            (5.0 / 3.0, [0.293945, 0.841195, 0.479689, 0.229806, 1.844473], [0.24180, 0.46612, 0.66824, 0.86889]),
        ];
        for (g, star, pos) in rows {
            let s = Riemann::solve(l, r, g).unwrap();
            let shock = s.right_wave_speeds().1;
            let got = [s.p_star, s.u_star, s.rho_star_left, s.rho_star_right, shock];
            for (a, b) in got.iter().zip(star) {
                assert!((a - b).abs() < 2e-6, "gamma {g}: {got:?} vs {star:?}");
            }
            let (head, tail) = s.left_wave_speeds();
            let x = |v: f64| 0.5 + v * 0.2;
            let got_pos = [x(head), x(tail), x(s.u_star), x(shock)];
            for (a, b) in got_pos.iter().zip(pos) {
                assert!((a - b).abs() < 2e-5, "gamma {g}: positions {got_pos:?} vs {pos:?}");
            }
            // the sampled solution is continuous through the fan and has the right plateaus
            let mid = s.sample(0.5 * (s.u_star + shock));
            assert!((mid.rho - s.rho_star_right).abs() < 1e-12 && (mid.p - s.p_star).abs() < 1e-12);
            let fan_edge = s.sample(tail - 1e-9);
            assert!((fan_edge.rho - s.rho_star_left).abs() < 1e-6);
        }
    }

    /// Toro's tests 2-5 cover two rarefactions and strong shocks: the solution must satisfy
    /// the Rankine-Hugoniot mass flux balance across each shock.
    #[test]
    fn strong_shocks_satisfy_jump_conditions() {
        let cases = [
            (Primitive { rho: 1.0, u: -2.0, p: 0.4 }, Primitive { rho: 1.0, u: 2.0, p: 0.4 }),
            (Primitive { rho: 1.0, u: 0.0, p: 1000.0 }, Primitive { rho: 1.0, u: 0.0, p: 0.01 }),
            (Primitive { rho: 5.99924, u: 19.5975, p: 460.894 }, Primitive { rho: 5.99242, u: -6.19633, p: 46.0950 }),
        ];
        for (l, r) in cases {
            let s = Riemann::solve(l, r, 1.4).unwrap();
            if s.p_star > r.p {
                let v = s.right_wave_speeds().1;
                let flux_out = r.rho * (r.u - v);
                let flux_in = s.rho_star_right * (s.u_star - v);
                assert!((flux_out - flux_in).abs() < 1e-9 * flux_out.abs().max(1.0));
            }
            if s.p_star > l.p {
                let v = s.left_wave_speeds().0;
                assert!(
                    (l.rho * (l.u - v) - s.rho_star_left * (s.u_star - v)).abs()
                        < 1e-9 * (l.rho * (l.u - v)).abs().max(1.0)
                );
            }
        }
        // Toro test 2: p* = 0.00189 (table 4.3)
        let s = Riemann::solve(cases[0].0, cases[0].1, 1.4).unwrap();
        assert!((s.p_star - 0.00189).abs() < 1e-5, "{}", s.p_star);
    }
}
