#!/usr/bin/env python3
"""Plot tools/scaling.sh's CSV: wall time per unit simulated time against N log2 N for each
problem, with a line of slope one through each problem's middle point.

Usage: plot_scaling.py SCALING.csv OUT.png   (needs numpy and matplotlib, in .venv)
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def main():
    path, out = sys.argv[1], sys.argv[2]
    header = open(path).readline().lstrip("# ").strip()
    d = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8", skip_header=1)
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for problem, marker in (("sedov", "o"), ("disk-galaxy", "s")):
        s = d[d["problem"] == problem]
        if len(s) == 0:
            continue
        n = s["n_particles"].astype(float)
        x = n * np.log2(n)
        y = s["wall_s"] / s["t_simulated"]
        ax.loglog(x, y, marker=marker, label=f"{problem}")
        mid = len(x) // 2
        xs = np.array([x.min(), x.max()])
        ax.loglog(xs, y[mid] * xs / x[mid], "k:", lw=0.8)
    ax.set_xlabel("N log2 N")
    ax.set_ylabel("wall time per unit simulated time [s]")
    ax.set_title(header, fontsize=8)
    ax.legend(title="dotted: slope 1 (N log N)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
