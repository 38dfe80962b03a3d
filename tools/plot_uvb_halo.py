#!/usr/bin/env python3
"""Temperature against hydrogen density of two cooling-halo snapshots, without and with the UV
background (cooling.model = "primordial-cie" and "primordial-uvb"): every gas particle, red where
its CoolingRate field is positive (net heating by the background), blue where the gas cools;
the boundary between them is the equilibrium temperature T_eq(n_H).

Usage: plot_uvb_halo.py CIE_SNAPSHOT UVB_SNAPSHOT OUT.png   (needs h5py and matplotlib)
"""
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

X = 0.76
M_P = 1.67262192e-24


def phase(path):
    with h5py.File(path, "r") as f:
        g = f["PartType0"]
        t = g["Temperature"][:]
        rho = g["Density"][:] * g["Density"].attrs["to_cgs"]
        rate = g["CoolingRate"][:]
    return X * rho / M_P, t, rate


def main():
    cie, uvb, out = sys.argv[1:4]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, path, title in ((axes[0], cie, "primordial-cie"), (axes[1], uvb, "primordial-uvb (FG20, z = 0)")):
        n_h, t, rate = phase(path)
        heated = rate > 0
        ax.scatter(np.log10(n_h[~heated]), np.log10(t[~heated]), s=1, c="tab:blue", label="cooling", rasterized=True)
        ax.scatter(np.log10(n_h[heated]), np.log10(t[heated]), s=1, c="tab:red", label="heated", rasterized=True)
        ax.legend(loc="upper right", fontsize=8, markerscale=6)
        ax.set_xlabel("log10 n_H [cm^-3]")
        ax.set_title(title, fontsize=10)
    axes[0].set_ylabel("log10 T [K]")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
