#!/usr/bin/env python3
"""Compare cooling-halo runs (e.g. the three SPH formulations) in one figure and one table.

    tools/compare_cooling_halo.py OUT.png LABEL=RUN_DIR [LABEL=RUN_DIR ...]

For each run directory it calls `galforge analyze cooling-halo --json` on the snapshots and
reads diagnostics.csv. The figure has three panels against time: the cold gas fraction
(T < 1e5 K), the specific angular momentum j_z of the cold gas, and the change of the total
energy (kinetic + thermal + potential + radiated) in units of the energy radiated so far.
A markdown table of the same numbers goes to standard output. Needs matplotlib (the .venv of
`tools/setup.sh --python` has it) and a built galforge (target/release/galforge or $GALFORGE).
"""
import csv
import glob
import json
import os
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GALFORGE = os.environ.get("GALFORGE", os.path.join(ROOT, "target", "release", "galforge"))


def analyse(run_dir):
    snaps = sorted(glob.glob(os.path.join(run_dir, "snapshot_*.hdf5")))
    if not snaps:
        sys.exit(f"{run_dir}: no snapshot_*.hdf5")
    out = subprocess.run([GALFORGE, "analyze", "cooling-halo", "--json", *snaps], check=True, capture_output=True)
    rows = json.loads(out.stdout)["rows"]
    with open(os.path.join(run_dir, "diagnostics.csv")) as f:
        diag = [r for r in csv.DictReader(f) if r["synchronized"] == "1"]
    e0 = float(diag[0]["e_total"])
    energy = [(float(r["time"]), float(r["e_total"]) - e0, float(r["e_rad"])) for r in diag]
    return rows, energy


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    png, runs = sys.argv[1], [a.split("=", 1) for a in sys.argv[2:]]
    fig, ax = plt.subplots(3, 1, figsize=(7, 10), sharex=True)
    print("| run | t | cold fraction | j_z cold | j_z all | R_med cold | z_rms cold | max abs(dE) / E_rad |")
    print("|---|---|---|---|---|---|---|---|")
    for label, run_dir in runs:
        rows, energy = analyse(run_dir)
        t = [r["time"] for r in rows]
        ax[0].plot(t, [r["cold_fraction"] for r in rows], "o-", label=label)
        cold = [(r["time"], r["j_z_cold"]) for r in rows if r["n_cold"] > 0]
        ax[1].plot([c[0] for c in cold], [c[1] for c in cold], "o-", label=label)
        late = [(tt, de / er) for tt, de, er in energy if er > 0 and tt >= 0.02]
        ax[2].plot([x[0] for x in late], [x[1] for x in late], "-", label=label)
        for r in rows:
            worst = max([abs(de) for tt, de, er in energy if tt <= r["time"] + 1e-12] + [0.0])
            er = max([er for tt, de, er in energy if tt <= r["time"] + 1e-12] + [0.0])
            rel = f"{worst / er:.2e}" if er > 0 else "-"
            jc = f"{r['j_z_cold']:.1f}" if r["n_cold"] else "-"
            rm = f"{r['cold_median_radius']:.2f}" if r["n_cold"] else "-"
            zr = f"{r['cold_rms_z']:.2f}" if r["n_cold"] else "-"
            print(f"| {label} | {r['time']:.2f} | {r['cold_fraction']:.4f} | {jc} | {r['j_z_all']:.1f} | {rm} | {zr} | {rel} |")
    ax[0].set_ylabel("cold gas fraction (T < 1e5 K)")
    ax[1].set_ylabel("j_z of cold gas [kpc km/s]")
    ax[2].set_ylabel("(E - E_0) / E_radiated")
    ax[2].set_xlabel("t [0.978 Gyr]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"figure: {png}")


if __name__ == "__main__":
    main()
