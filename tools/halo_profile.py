#!/usr/bin/env python3
"""Spherical density profiles of halo snapshots against the Hernquist (1990) profile.

Usage: halo_profile.py SNAPSHOT [SNAPSHOT ...] [--a 1] [--mass 1] [--eps 0.02] [--out FILE.png]

Coordinates have Header/Shift subtracted and are centred on the centre of mass. Prints, for
each snapshot, the largest deviation from the first snapshot's profile outside three
softening lengths, and draws all profiles with the analytic one.
"""
import argparse

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def load(path):
    with h5py.File(path, "r") as f:
        shift = f["Header"].attrs.get("Shift", np.zeros(3))
        t = f["Header"].attrs["Time"]
        x = np.concatenate([f[g]["Coordinates"][...] for g in ("PartType0", "PartType1") if g in f]) - shift
        m = np.concatenate([f[g]["Masses"][...] for g in ("PartType0", "PartType1") if g in f])
    com = (x * m[:, None]).sum(0) / m.sum()
    return t, np.linalg.norm(x - com, axis=1), m, com


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("snapshots", nargs="+")
    ap.add_argument("--a", type=float, default=1.0)
    ap.add_argument("--mass", type=float, default=1.0)
    ap.add_argument("--eps", type=float, default=0.02)
    ap.add_argument("--out", default="halo_profile.png")
    a = ap.parse_args()
    edges = np.logspace(np.log10(3 * a.eps), np.log10(30 * a.a), 25)
    mid = np.sqrt(edges[1:] * edges[:-1])
    vol = 4 / 3 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    rho_exact = a.mass * a.a / (2 * np.pi * mid * (mid + a.a) ** 3)
    first = None
    plt.figure(figsize=(6, 5))
    for p in a.snapshots:
        t, r, m, com = load(p)
        rho = np.histogram(r, edges, weights=m)[0] / vol
        if first is None:
            first = rho
        dev = np.max(np.abs(rho / first - 1))
        print(f"{p}: t = {t:.3f}, centre of mass {np.linalg.norm(com):.3e}, max profile deviation from the first {dev:.3f}")
        plt.loglog(mid, rho, label=f"t = {t:.1f}")
    plt.loglog(mid, rho_exact, "k--", label="Hernquist")
    plt.xlabel("r")
    plt.ylabel("density")
    plt.legend(fontsize=7)
    plt.tight_layout()
    plt.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
