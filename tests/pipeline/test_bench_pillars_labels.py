"""Small helpers of the knob/fourfold tables of benchmarks/bench_pillars_dynamics.py: a rerun's
row is told from the older archive of the same name, the steady-recheck count of archives made
before the recheck is said to be missing (not 0), the smallest gap within a cluster."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_pillars_dynamics import _false_steady, _min_gap, _run_label  # noqa: E402


def test_rerun_rows_are_told_apart_by_the_folder_above_runs():
    new, old = "/tmp/psteady/runs/d_s6p06/pillars.nc", "/tmp/pfast10/runs/d_s6p06/pillars.nc"
    other = "/tmp/pfast10/runs/f_s6p06/pillars.nc"
    paths = [new, old, other]
    assert _run_label(new, paths) == "d_s6p06 (psteady)"
    assert _run_label(old, paths) == "d_s6p06 (pfast10)"
    assert _run_label(other, paths) == "f_s6p06"
    assert _run_label(new, [new, new]) == "d_s6p06"  # the same archive twice (the reference among the rows)


def test_recheck_count_and_smallest_cluster_gap():
    gap = np.array([[np.nan, np.nan, np.nan], [0.2, 0.015, np.nan]])
    ds = xr.Dataset({"cluster_gap": (("tau", "pillar"), gap)})
    assert _false_steady(ds) == "(before the recheck)"
    assert _min_gap(ds) == "0.0150"
    ds["rejected_false_steady"] = ((), np.int64(0))
    assert _false_steady(ds) == "0"
    assert _min_gap(ds.isel(tau=[0])) == "no cluster"
