#!/usr/bin/env python3
"""Plot a run's diagnostics.csv: energy components and the relative total-energy error.

Usage: plot_diagnostics.py OUTPUT_DIR [--out FILE.png]

Only rows where every particle is synchronised are used for the energy error (the others mix
predicted and stale values). Needs numpy and matplotlib (tools/test.sh puts them in .venv).
"""
import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    d = np.genfromtxt(os.path.join(a.dir, "diagnostics.csv"), delimiter=",", names=True)
    s = d["synchronized"] == 1
    t, e = d["time"][s], d["e_total"][s]
    fig, ax = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for k in ("e_kin", "e_pot", "e_therm", "e_rad", "e_total"):
        ax[0].plot(d["time"][s], d[k][s], label=k)
    ax[0].set_ylabel("energy [internal]")
    ax[0].legend()
    ax[1].plot(t, (e - e[0]) / abs(e[0]))
    ax[1].set_ylabel("(E - E0) / |E0|")
    ax[1].set_xlabel("time [internal]")
    out = a.out or os.path.join(a.dir, "diagnostics.png")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"{out}: {s.sum()} synchronised rows, max |dE/E| = {np.max(np.abs(e - e[0])) / abs(e[0]):.3e}")


if __name__ == "__main__":
    main()
