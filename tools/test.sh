#!/usr/bin/env bash
# The whole test suite: set up (system libraries, build, .venv with yt/pynbody/h5py), then
# every unit and integration test in release mode, with MPI (tests/mpi.rs runs mpirun -np 2).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh --python
export GALFORGE_PYTHON="$PWD/.venv/bin/python"
cargo test --release --all-targets --features mpi "$@"
