"""The knob-comparison generator of benchmarks/bench_pillars_dynamics.py (``--knobs``): final
assignments compared as partitions of the pillars, and the time the tips of two runs part."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_pillars_dynamics import _assignment_map, _divergence_time, compare_assignments  # noqa: E402


def _run(X0, ids, atol):
    X = np.stack([X0, X0])
    return xr.Dataset({"X": (("tau", "pillar", "component"), X), "cluster_id": (("tau", "pillar"), np.stack([ids, ids])),
                       "atol": atol}, coords={"tau": [0.0, 1.0]})


def test_a_mirror_image_is_the_same_partition_only_while_the_perturbation_is_not_resolved():
    """Session 9's 3x3: ABB/ABB/.CC against its x-mirror AAB/AAB/CC. from the same start, the
    centre tip perturbed along y; the x-mirror keeps that start, so the two match modulo it,
    until a perturbation along x above 10 atol breaks the mirror."""
    from elastocap.pillars.dynamics import initial_tips
    from elastocap.pillars.mesh import PillarArray

    a = PillarArray(3, 3)
    ref_ids = np.array([-1, 7, 7, 3, 4, 4, 3, 4, 4])
    mirror_ids = np.array([1, 1, -1, 4, 4, 5, 4, 4, 5])
    X0 = initial_tips(a, 0.01, 0.0, np.random.default_rng(0), perturb_boundary=False)
    X0[4] = (0.0, 0.02)
    c = compare_assignments(a, _run(X0, mirror_ids, 1e-3), _run(X0, ref_ids, 1e-3))
    assert not c["plain"] and c["via"] == "mirror x" and set(c["group"]) == {"identity", "mirror x"}
    X0[4] = (0.02, 0.02)                     # 0.04 D off the mirror: resolved at 10 x 1e-3
    c = compare_assignments(a, _run(X0, mirror_ids, 1e-3), _run(X0, ref_ids, 1e-3))
    assert c["via"] is None and c["group"] == ["identity", "diagonal"]
    c = compare_assignments(a, _run(X0, np.where(ref_ids < 0, -1, ref_ids + 10), 1e-3), _run(X0, ref_ids, 1e-3))
    assert c["plain"] and c["via"] == "identity"  # relabelled: the same partition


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
