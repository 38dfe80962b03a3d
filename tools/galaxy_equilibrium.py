#!/usr/bin/env python3
"""Equilibrium of a galaxy halo without cooling (issue: disk galaxy in a live halo, point 2).

    tools/galaxy_equilibrium.py RUN_DIR [--eps KPC] [--r200 KPC] [--first N] [--last N]

Compares the first and last snapshot of RUN_DIR: gas and dark-matter density in 20
logarithmic shells between 2 softenings and r_200 (mass in the shell over its volume), the
gas's mass-weighted temperature (from InternalEnergy, T proportional to u at fixed mu, so the
ratio needs no mu), and from diagnostics.csv the total energy and angular momentum drift.
Each shell's density change is also given in units of its shot noise, sqrt(1/n0 + 1/n1) for
n0 and n1 particles in the shell (`*_max_dev_over_noise`, `*_chi2_per_shell`): with 2e4
particles per component the inner shells hold a few hundred, whose noise exceeds 5%.
Prints one JSON object. Centre: the centre of mass of the dark matter inside r_200 / 4,
iterated (shrinking sphere), in each snapshot.
"""
import argparse, glob, json, os, sys
import numpy as np
import h5py


def load(path):
    with h5py.File(path, "r") as f:
        shift = f["Header"].attrs.get("Shift", np.zeros(3))
        t = float(f["Header"].attrs["Time"])
        out = {"time": t}
        for k, name in ((0, "gas"), (1, "dm")):
            g = f[f"PartType{k}"]
            out[name] = {
                "pos": g["Coordinates"][...] - shift,
                "m": g["Masses"][...],
            }
            if k == 0:
                out[name]["u"] = g["InternalEnergy"][...]
    return out


def centre(pos, m, r0):
    c = np.average(pos, axis=0, weights=m)
    r = r0
    for _ in range(30):
        sel = np.linalg.norm(pos - c, axis=1) < r
        if sel.sum() < 100:
            break
        c = np.average(pos[sel], axis=0, weights=m[sel])
        r *= 0.9
    return c


def profiles(s, edges, r200):
    c = centre(s["dm"]["pos"], s["dm"]["m"], r200 / 4)
    vol = 4 / 3 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    res = {}
    for name in ("gas", "dm"):
        r = np.linalg.norm(s[name]["pos"] - c, axis=1)
        mass, _ = np.histogram(r, edges, weights=s[name]["m"])
        res[name] = mass / vol
        if name == "gas":
            mu, _ = np.histogram(r, edges, weights=s[name]["m"] * s[name]["u"])
            res["T"] = mu / np.maximum(mass, 1e-300)
            res["n_gas"] = np.histogram(r, edges)[0]
        else:
            res["n_dm"] = np.histogram(r, edges)[0]
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--eps", type=float, default=1.5, help="largest softening [kpc]")
    ap.add_argument("--r200", type=float, default=206.28)
    ap.add_argument("--bins", type=int, default=20)
    a = ap.parse_args()
    snaps = sorted(glob.glob(os.path.join(a.run, "snapshot_*.hdf5")))
    if len(snaps) < 2:
        sys.exit(f"{a.run}: needs at least two snapshots")
    s0, s1 = load(snaps[0]), load(snaps[-1])
    edges = np.geomspace(2 * a.eps, a.r200, a.bins + 1)
    p0, p1 = profiles(s0, edges, a.r200), profiles(s1, edges, a.r200)
    out = {"first": snaps[0], "last": snaps[-1], "t0": s0["time"], "t1": s1["time"],
           "r_edges": edges.tolist()}
    for k in ("gas", "dm", "T"):
        dev = p1[k] / p0[k] - 1
        out[f"{k}_max_dev"] = float(np.max(np.abs(dev)))
        out[f"{k}_rms_dev"] = float(np.sqrt(np.mean(dev ** 2)))
        out[f"{k}_dev"] = dev.tolist()
        if k != "T":
            # shot noise of the ratio of two Poisson counts of n0 and n1 particles (an upper
            # bound: the two snapshots share their particles, so they are correlated)
            sigma = np.sqrt(1.0 / p0[f"n_{k}"] + 1.0 / np.maximum(p1[f"n_{k}"], 1))
            z = dev / sigma
            out[f"{k}_max_dev_over_noise"] = float(np.max(np.abs(z)))
            out[f"{k}_chi2_per_shell"] = float(np.mean(z ** 2))
    out["n_gas_per_bin"] = p0["n_gas"].tolist()
    out["n_dm_per_bin"] = p0["n_dm"].tolist()
    d = np.genfromtxt(os.path.join(a.run, "diagnostics.csv"), delimiter=",", names=True)
    e = d["e_total"]
    out["energy_rel_change"] = float((e[-1] - e[0]) / abs(e[0]))
    L0 = np.array([d["lx"][0], d["ly"][0], d["lz"][0]])
    L1 = np.array([d["lx"][-1], d["ly"][-1], d["lz"][-1]])
    out["angular_momentum_rel_change"] = float(np.linalg.norm(L1 - L0) / np.linalg.norm(L0))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
