#!/usr/bin/env python3
"""Check that galforge snapshots load in yt (GADGET HDF5 frontend), pynbody and h5py.

Usage: check_readers.py SNAPSHOT [SNAPSHOT ...]

For every file: yt.load must pick the Gadget HDF5 frontend, see every particle, and every
particle must lie inside yt's domain [domain_left_edge, domain_right_edge); pynbody.load must
give a GADGET HDF5 snapshot with the same particle count and positions equal to h5py's.
Prints one line per file and exits non-zero on the first failure.
"""
import os
import sys
import tempfile

# private caches, so concurrent or first runs do not race on ~/.config and ~/.cache
os.environ.setdefault("MPLCONFIGDIR", tempfile.mkdtemp(prefix="galforge-mpl-"))

import h5py
import numpy as np


TYPES = [f"PartType{t}" for t in range(6)]


def h5_positions(path):
    with h5py.File(path, "r") as f:
        groups = [g for g in TYPES if g in f]
        return np.concatenate([f[g]["Coordinates"][...] for g in groups]), groups


def check_yt(path, n_expected):
    import yt

    yt.set_log_level(50)
    ds = yt.load(path)
    kind = type(ds).__name__
    assert "Gadget" in kind and "HDF5" in kind, f"yt chose {kind}, not the Gadget HDF5 frontend"
    ad = ds.all_data()
    pos = ad["all", "Coordinates"].to_ndarray() if ("all", "Coordinates") in ds.field_list else None
    if pos is None:
        pos = np.concatenate([ad[pt, "Coordinates"].to_ndarray() for pt in ds.particle_types_raw])
    assert len(pos) == n_expected, f"yt sees {len(pos)} particles, expected {n_expected}"
    lo = ds.domain_left_edge.to_ndarray()
    hi = ds.domain_right_edge.to_ndarray()
    inside = np.all((pos >= lo) & (pos < hi), axis=1)
    assert inside.all(), f"{(~inside).sum()} particles outside yt's domain {lo}..{hi}"
    return kind


def check_pynbody(path, pos_h5):
    import pynbody

    s = pynbody.load(path)
    kind = type(s).__name__
    assert "GadgetHDF" in kind, f"pynbody chose {kind}, not GadgetHDFSnap"
    assert len(s) == len(pos_h5), f"pynbody sees {len(s)} particles, expected {len(pos_h5)}"
    pos = np.asarray(s["pos"])
    # pynbody orders families (gas, dm, stars) its own way; compare as sorted sets of rows
    a = np.sort(pos.view(np.float64).reshape(-1, 3), axis=0)
    b = np.sort(pos_h5, axis=0)
    assert np.allclose(a, b, rtol=1e-6, atol=0), "pynbody positions differ from the file's"
    return kind


def main(paths):
    for p in paths:
        pos, groups = h5_positions(p)
        yk = check_yt(p, len(pos))
        pk = check_pynbody(p, pos)
        print(f"ok {p}: {len(pos)} particles in {groups}; yt {yk}, all inside the domain; pynbody {pk}")


if __name__ == "__main__":
    main(sys.argv[1:])
