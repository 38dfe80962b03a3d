#!/usr/bin/env bash
# Scaling curve (issue 17 item 5): wall time per unit simulated time of Sedov 64^3's set-up at
# 32^3, 64^3 and 96^3 (configs/sedov.toml, lattice ICs from `ic sedov`, to t = 0.05) and of the
# disk-galaxy default (configs/disk_galaxy.toml, tools/run-example.sh's ICs, to 1 Gyr) at three
# sizes, each with 2 threads, one run per row. Writes docs/figures/scaling.csv and, with
# tools/plot_scaling.py, docs/figures/scaling.png. Never run in CI (about 10 minutes).
#
#   tools/scaling.sh [GALFORGE_BIN]        (default target/release/galforge)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/galforge}
work=${SCALING_DIR:-/tmp/galforge-scaling}
csv=docs/figures/scaling.csv
mkdir -p "$work" docs/figures
cpu=$(lscpu | sed -n 's/^Model name: *//p')
echo "# cpu: $cpu; threads 2; $(git rev-parse --short HEAD)" > "$csv"
echo "problem,n_particles,steps,t_simulated,wall_s,peak_mib" >> "$csv"
row() { # problem out t_simulated
  local log=$2/galforge.log
  local wall steps n mem
  wall=$(sed -n "s/^timers (total \([0-9.]*\) s):/\1/p" "$log" | tail -1)
  steps=$(sed -n 's/.*after \([0-9]*\) steps.*/\1/p' "$log" | tail -1)
  n=$(sed -n 's/^galforge run [^:]*: \([0-9]*\) gas + \([0-9]*\) dark matter.*/\1 \2/p' "$log" | awk '{print $1 + $2}')
  mem=$(sed -n 's/^memory: peak \([0-9.]*\) MiB.*after the run/\1/p' "$log")
  echo "$1,$n,$steps,$3,$wall,$mem" | tee -a "$csv"
}
for n in 32 64 96; do
  d=$work/sedov$n
  rm -rf "$d" && mkdir -p "$d"
  "$bin" ic sedov --n-side "$n" --out "$d/ics.hdf5" > /dev/null
  "$bin" run configs/sedov.toml --set "ics.file=$d/ics.hdf5" --set "output.dir=$d" --threads 2 > /dev/null
  row sedov "$d" 0.05
done
"$bin" ic glass --n-side 16 --seed 1 --out "$work/glass.hdf5" > /dev/null
for n in 5000 10000 20000; do
  d=$work/disk$n
  rm -rf "$d" && mkdir -p "$d"
  "$bin" ic galaxy-halo --n-dm "$n" --n-gas "$n" --glass "$work/glass.hdf5" --seed 1 --out "$d/ics.hdf5" > /dev/null
  "$bin" run configs/disk_galaxy.toml --set "ics.file=$d/ics.hdf5" --set "output.dir=$d" --threads 2 > /dev/null
  row disk-galaxy "$d" 1.0225
done
"${PYTHON:-.venv/bin/python}" tools/plot_scaling.py "$csv" docs/figures/scaling.png
