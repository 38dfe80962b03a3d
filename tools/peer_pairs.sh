#!/usr/bin/env bash
# Alternating side-by-side timings of galforge and SWIFT in one sitting, on the ICs of the
# peer-bench kit (../shared/peer-bench): Sedov 64^3 to t = 0.05, the cooling halo at 5e4 to
# t = 0.02 and at 5e5 to t = 0.004. Never run in CI: it needs SWIFT builds (the kit's README).
#
#   tools/peer_pairs.sh GALFORGE_BIN [GALFORGE_BIN ...]
#
# Environment:
#   PB_DIR        directory holding sedov64/, halo50000/, halo500000/ from the kit's
#                 make_ics.sh (default /tmp/pb)
#   SWIFT_HYDRO   SWIFT build 1 (gadget2 SPH, cubic spline, scalar loops)
#   SWIFT_HALO    SWIFT build 2 (build 1 plus const-lambda cooling and the isothermal potential)
#   KIT           the kit (default ../shared/peer-bench)
#   REPS          rounds (default 2)
# Prints one line per run (wall, user and system seconds, peak memory, steps) and the CPU model.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 1 ]; then echo "usage: tools/peer_pairs.sh GALFORGE_BIN [GALFORGE_BIN ...]" >&2; exit 2; fi
PB_DIR=${PB_DIR:-/tmp/pb}
KIT=${KIT:-../shared/peer-bench}
REPS=${REPS:-2}
: "${SWIFT_HYDRO:?set SWIFT_HYDRO to the swift binary of build 1}"
: "${SWIFT_HALO:?set SWIFT_HALO to the swift binary of build 2}"
export THREADS=2 PYTHON=${PYTHON:-$PWD/.venv/bin/python}
timed() { /usr/bin/time -f 'wall_s %e user_s %U sys_s %S maxrss_kb %M' -o "$@"; }
echo "cpu: $(lscpu | sed -n 's/^Model name: *//p')"
gf_run() { # binary tag outdir config sets...
  local g=$1 tag=$2 out=$3 cfg=$4; shift 4
  rm -rf "$out"
  timed "$out.time" "$g" run "$cfg" --set "output.dir=$out" "$@" --threads 2 > /dev/null 2>&1
  echo "$tag $(basename "$g"): $(cat "$out.time") $(grep -o 'after [0-9]* steps' "$out/galforge.log")"
}
d=$PB_DIR/sedov64
for rep in $(seq "$REPS"); do
  for g in "$@"; do
    gf_run "$g" "sedov rep $rep" "$d/$(basename "$g")-$rep" configs/sedov.toml --set "ics.file=$d/gf_ics.hdf5"
  done
  rm -rf "$d/swift-$rep"
  SWIFT_BIN=$SWIFT_HYDRO "$KIT/run_swift_sedov.sh" "$d/swift_ics.hdf5" "$d/swift-$rep" > /dev/null 2>&1
  echo "sedov rep $rep swift: $(tr '\n' ' ' < "$d/swift-$rep/time.txt")"
done
for spec in "50000 0.02 0.01" "500000 0.004 0.004"; do
  read -r n t dt_max <<< "$spec"
  d=$PB_DIR/halo$n
  for rep in $(seq "$REPS"); do
    for g in "$@"; do
      gf_run "$g" "halo $n rep $rep" "$d/$(basename "$g")-$rep" configs/cooling_halo.toml \
        --set "ics.file=$d/gf_ics.hdf5" --set "time.t_end=$t" --set "output.times=[0.0, $t]"
    done
    rm -rf "$d/swift-$rep"
    SWIFT_BIN=$SWIFT_HALO EXT_TSTEP=off DT_MAX=$dt_max T_END=$t \
      "$KIT/run_swift_coolhalo.sh" "$d/swift_ics.hdf5" "$d/swift-$rep" > /dev/null 2>&1
    echo "halo $n rep $rep swift: $(tr '\n' ' ' < "$d/swift-$rep/time.txt")"
  done
done
