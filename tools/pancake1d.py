#!/usr/bin/env python3
"""Independent 1D reference for the plane-wave pancake (configs/pancake.toml, issue 16).

A periodic Lagrangian staggered-mesh code of the von Neumann-Richtmyer type, written for this
check and sharing nothing with galforge: velocities on nodes, density and internal energy in
equal-mass zones, a quadratic plus linear artificial viscosity q = rho (c2 dv^2 + c1 c_s |dv|)
in compressing zones, predictor-corrector steps whose energy update du = -(P + q) dV / dm with
the time-centred node velocities conserves kinetic plus internal energy to round-off.

Problem: rho = 1 on [0, 1), v = -A sin(2 pi (x - 1/2)), A = 1, c_s = A / 100, gamma = 5/3; the
caustic forms at x = 1/2 at t_c = 1 / (2 pi). At t / t_c = 1.5 and 2 it prints the distance of
the shocks from the sheet (outermost zones with u > 1e-2), the mass between them, the largest
u and the kinetic energy (the whole domain has unit mass).

    .venv/bin/python tools/pancake1d.py [ZONES]     # default 10000 (about a minute)

Measured (2026-12-24): the shocks at 0.0309 and 0.0813, mass between them 0.536 and 0.690,
largest u 0.671 and 0.657, kinetic energy 0.1081 and 0.0466, the same to 3 digits at 5,000,
10,000, 20,000 and 40,000 zones; energy conserved to 1e-15. The strong-shock jump holds at both
shocks: u_2 / ((v_1 - v_2)^2 / 2) = 1.000-1.003 from 20,000 zones.
"""
import sys

import numpy as np

class Lagr1D:
    def __init__(self, x, v, dm, e, gamma, L=1.0, c2=1.0, c1=0.1, cfl=0.4):
        self.x = np.array(x, dtype=float)      # node positions (N)
        self.v = np.array(v, dtype=float)      # node velocities (N)
        self.dm = np.array(dm, dtype=float)    # zone masses (N)
        self.e = np.array(e, dtype=float)      # zone specific internal energy (N)
        self.g = gamma
        self.L = L
        self.c2, self.c1, self.cfl = c2, c1, cfl
        self.mn = 0.5 * (self.dm + np.roll(self.dm, 1))   # node masses
        self.t = 0.0
        self.nstep = 0

    # ------------------------------------------------------------------
    def vol(self, x):
        V = np.empty_like(x)
        V[:-1] = x[1:] - x[:-1]
        V[-1] = x[0] + self.L - x[-1]
        return V

    @staticmethod
    def dnode(v):
        d = np.empty_like(v)
        d[:-1] = v[1:] - v[:-1]
        d[-1] = v[0] - v[-1]
        return d

    def pressures(self, x, v, e):
        V = self.vol(x)
        rho = self.dm / V
        P = (self.g - 1.0) * rho * e
        cs = np.sqrt(np.maximum(self.g * P / rho, 0.0))
        dv = self.dnode(v)
        dvn = np.minimum(dv, 0.0)
        q = rho * (self.c2 * dvn * dvn - self.c1 * cs * dvn)
        return V, rho, P, cs, dvn, P + q

    def force(self, p):
        # node i: zone i-1 on its left, zone i on its right
        F = np.empty_like(p)
        F[1:] = p[:-1] - p[1:]
        F[0] = p[-1] - p[0]
        return F

    def step(self, tmax):
        V, rho, P, cs, dvn, p = self.pressures(self.x, self.v, self.e)
        sig = cs * (1.0 + self.c1) + 4.0 * self.c2 * (-dvn)
        dt = self.cfl * np.min(V / sig)
        dt = min(dt, tmax - self.t)
        # predictor (half step)
        F = self.force(p)
        vh = self.v + 0.5 * dt * F / self.mn
        xh = self.x + 0.5 * dt * self.v
        Vh = self.vol(xh)
        eh = self.e - p * (Vh - V) / self.dm
        # corrector (full step) with half-step pressures
        _, _, _, _, _, ph = self.pressures(xh, vh, eh)
        Fh = self.force(ph)
        v1 = self.v + dt * Fh / self.mn
        vb = 0.5 * (self.v + v1)
        self.x += dt * vb
        self.e -= dt * ph * self.dnode(vb) / self.dm
        self.v = v1
        self.t += dt
        self.nstep += 1
        return dt

    def run_to(self, tend):
        while self.t < tend * (1 - 1e-14):
            self.step(tend)
        self.t = tend

    # ------------------------------------------------------------------
    def zone_state(self):
        V = self.vol(self.x)
        rho = self.dm / V
        P = (self.g - 1.0) * rho * self.e
        xc = self.x + 0.5 * V
        vc = 0.5 * (self.v + np.roll(self.v, -1))
        return xc, rho, self.e.copy(), vc, P

    def energies(self):
        ke = 0.5 * np.sum(self.mn * self.v ** 2)
        ie = np.sum(self.dm * self.e)
        return ke, ie


def pancake(n, c2=1.0, c1=0.1, cfl=0.4):
    gamma, a, mach = 5.0 / 3.0, 1.0, 100.0
    x = np.arange(n) / n
    v = -a * np.sin(2 * np.pi * (x - 0.5))
    p = (a / mach) ** 2 / gamma
    e = np.full(n, p / (gamma - 1.0))
    return Lagr1D(x, v, np.full(n, 1.0 / n), e, gamma, L=1.0, c2=c2, c1=c1, cfl=cfl)


if __name__ == "__main__":
    zones = int(sys.argv[1]) if len(sys.argv) > 1 else 10000
    t_c = 1.0 / (2 * np.pi)
    s = pancake(zones)
    e0 = sum(s.energies())
    for ratio in (1.5, 2.0):
        s.run_to(ratio * t_c)
        xc, rho, u, vc, p = s.zone_state()
        # the shocks: the outermost zones heated above 1e-2 (the sheet's core, compressed
        # before the shocks formed, stays at u ~ 5e-3)
        hot = np.where(u > 1e-2)[0]
        lo, hi = xc[hot].min(), xc[hot].max()
        d = 0.5 * ((0.5 - lo) + (hi - 0.5))
        between = np.count_nonzero((xc >= lo) & (xc <= hi)) / zones
        ke, ie = s.energies()
        print(
            f"t = {ratio} t_c: shocks {d:.4f} from the sheet, mass between them {between:.4f}, "
            f"largest u {u.max():.4f}, kinetic energy {ke:.4f}, internal {ie:.4f}, "
            f"energy error {(ke + ie - e0) / e0:.1e}"
        )
