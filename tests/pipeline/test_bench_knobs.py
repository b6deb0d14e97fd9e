"""The knob-comparison generator of benchmarks/bench_pillars_dynamics.py (``--knobs``): final
assignments compared as partitions of the pillars, and the time the tips of two runs part."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_pillars_dynamics import _assignment_map, _divergence_time, _partition  # noqa: E402


def test_partition_ignores_labels_and_keeps_lone_pillars_apart():
    a = _partition([0, 0, 2, 2, -1, -1])
    assert a == _partition([2, 2, 0, 0, -1, -1])
    assert a == _partition([5, 5, 3, 3, -1, -1])
    assert a != _partition([0, 0, 2, 2, 4, 4])      # two lone pillars are not a dimer
    assert a != _partition([0, 0, 0, 2, -1, -1])


def _ds(t, X):
    return xr.Dataset({"X": (("tau", "pillar", "xy"), X)}, coords={"tau": t})


def test_divergence_time_interpolates_the_reference():
    t = np.linspace(0.0, 10.0, 11)
    ref = _ds(t, np.zeros((11, 2, 2)))
    tt = np.linspace(0.0, 12.0, 25)                  # other output times, a longer run
    X = np.zeros((25, 2, 2))
    X[:, 1, 0] = 0.01 * tt                           # pillar 1 drifts at 0.01 D per tau_m
    assert _divergence_time(_ds(tt, X), ref, 0.052) == 5.5  # first output time past 0.052 D
    assert np.isnan(_divergence_time(_ds(tt, X), ref, 0.2))  # 0.1 D at t = 10, the end of the common span
    # the reference interpolated: a run equal to it at other times never parts
    Xr = np.zeros((11, 2, 2))
    Xr[:, 0, 1] = 0.3 * t
    Xs = np.zeros((25, 2, 2))
    Xs[:, 0, 1] = 0.3 * tt
    assert np.isnan(_divergence_time(_ds(tt, Xs), _ds(t, Xr), 1e-9))


def test_assignment_map_reads_rows_from_the_top():
    bases = np.array([[x + 0.5, y + 0.5] for x in range(3) for y in range(3)])  # x-major order
    ids = np.full(9, -1)
    ids[[2, 5]] = 2          # the top row's left two pillars (y = 2.5, x = 0.5, 1.5)
    ids[[0, 3]] = 0          # the bottom row's left two
    assert _assignment_map(bases, ids) == "AA./.../BB."
