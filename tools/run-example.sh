#!/usr/bin/env bash
# The default example end to end: set up, make initial conditions, run, summarise.
# Currently the Kepler-orbit problem of the chassis (configs/kepler.toml): six test particles
# on e = 0.5 orbits of three periods for 100 orbits, written to run/kepler/.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh
bin=target/release/galforge
$bin ic orbit --n 6 --a 0.5,1.0,2.0 --e 0.5 --seed 1 --out run/kepler/ics.hdf5
$bin run configs/kepler.toml
$bin info run/kepler/snapshot_0010.hdf5
echo "example done: snapshots, diagnostics.csv and galforge.log are in run/kepler/"
