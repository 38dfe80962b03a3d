#!/usr/bin/env bash
# Set up a fresh Debian machine for galforge: system libraries (HDF5, GSL, pkg-config, Open MPI
# with libclang for the mpi crate's bindings) when missing, then the release build with MPI
# (`--features mpi`; the binary runs on one rank unless started by mpirun). With --python also
# a local virtual environment (.venv) with h5py, yt and pynbody for the snapshot-reader tests.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
pkg-config --exists hdf5 2>/dev/null || need_apt+=(libhdf5-dev)
pkg-config --exists gsl 2>/dev/null || need_apt+=(libgsl-dev)
command -v pkg-config >/dev/null 2>&1 || need_apt+=(pkg-config)
command -v mpicc >/dev/null 2>&1 || need_apt+=(libopenmpi-dev)
command -v mpirun >/dev/null 2>&1 || need_apt+=(openmpi-bin)
dpkg -s libclang-dev >/dev/null 2>&1 || need_apt+=(libclang-dev)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]} (and pkg-config)"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" pkg-config >/dev/null
fi

if [ "${1:-}" = "--python" ]; then
  if ! .venv/bin/python -c "import h5py, yt, pynbody" >/dev/null 2>&1; then
    echo "setup: creating .venv with h5py, yt, pynbody"
    python3 -m venv .venv
    .venv/bin/pip install -q --disable-pip-version-check h5py yt pynbody
  fi
fi

cargo build --release --features mpi --quiet
