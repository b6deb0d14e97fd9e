"""Warm solves at clustered tips, and the verdict of a solve that finds no pinned surface.

Issue 13 (14x14 scene, fast preset, hard contact, ros2): once the tips cluster the warm solves
converge at the first attempt; the solves that fail are at states without a pinned surface (the
corner tip's contact line turning vertical at its existence limit, a Rosenbrock stage that moved a
tip by 0.8 D).  There every retry of the dynamics (continuation from the accepted state, cold start,
cold start on steep layers) reached the same converged vertical surface, 15-19 s of CPU per rejected
step.  A converged surface vertical at a tip already on its steepest layers is now a *conclusive*
verdict (``interface_newton._verdict``), which the dynamics does not retry.
"""

from dataclasses import replace

import numpy as np
import pytest

import elastocap.pillars.dynamics as dyn
from elastocap.errors import NoPinnedSurfaceError
from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath
from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface

A22 = PillarArray(2, 2)
VF = flat_volume(A22)
FAST = replace(PRESETS["fast"], mesh_size=0.3)  # the dynamics mesh of the fast preset
#: four tips in near-contact around the cell centre, 8-15 % of a diameter apart, not symmetric
#: (benchmarks/bench_interface.py CLUSTER_X / CLUSTER_H)
CLUSTER_X = np.array([[0.4175, 0.4105], [-0.4125, 0.4175], [0.4095, -0.4150], [-0.4175, -0.4120]])
CLUSTER_H = np.array([2.1547, 2.1550, 2.1545, 2.1549])
CAP = FAST.max_contact_sine


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def test_warm_solve_at_clustered_tips_on_a_new_mesh_reaches_the_cold_solution():
    # the tips of a fourfold cluster moved beyond the solver's mesh following (their rigid zone is
    # ~1e-3 D wide at these gaps, so every dynamics move is a new mesh) and V lowered as a step does
    cold0 = solve_interface(A22, CLUSTER_X, CLUSTER_H, 0.87 * VF, FAST)
    rng = np.random.default_rng(3)
    X1 = CLUSTER_X + rng.uniform(-0.004, 0.004, CLUSTER_X.shape)
    warm = solve_interface(A22, X1, CLUSTER_H, 0.8699 * VF, FAST, initial=cold0)
    assert warm.mesh.t.shape != cold0.mesh.t.shape or not np.array_equal(warm.mesh.t, cold0.mesh.t)
    cold = solve_interface(A22, X1, CLUSTER_H, 0.8699 * VF, FAST, mesh=warm.mesh)
    # the warm start changes nothing but the cost: the cold solution on the same mesh, to the
    # Newton tolerance (1e-8 on S and p)
    assert abs(warm.pressure - cold.pressure) < 1e-7 * abs(cold.pressure)
    assert _rel(warm.forces, cold.forces) < 1e-6


def _vertical_error(layer_sine):
    with pytest.raises(NoPinnedSurfaceError) as ei:
        solve_interface(A22, CLUSTER_X, CLUSTER_H, V_BEYOND * VF, FAST, layer_sine=layer_sine)
    return ei.value


#: just below the volume where the cluster's surface, on the dynamics mesh with the steepest tip
#: layers, reaches the solver's resolvable slope (max_contact_sine) at a tip edge: the converged
#: surface there is steeper than the cap (docs/pillars.md, bench_interface_clustered: the branch
#: ends at 0.8487 on this mesh)
V_BEYOND = 0.8484


def test_a_converged_vertical_surface_on_the_steepest_layers_is_a_conclusive_verdict():
    e = _vertical_error(CAP)
    assert e.converged and e.conclusive
    assert e.contact_sine >= CAP and e.design_sine >= 0.999 * CAP
    assert 0 <= e.tip < 4 and e.pull_fraction < 1.0
    assert e.volume_fraction == pytest.approx(V_BEYOND, abs=1e-9)
    # ... and on a layer designed for a gentler slope at that tip (twice the steepest design's
    # width) it is not: the steepest design may still pin it
    design = np.full(4, CAP)
    design[e.tip] = 0.9998
    e2 = _vertical_error(design)
    assert e2.converged and e2.tip == e.tip and e2.contact_sine >= CAP
    assert not e2.conclusive


class _Raise:
    """Stand-in for the interface solve that fails with ``err`` and counts its calls."""

    def __init__(self, err):
        self.err, self.calls = err, 0

    def __call__(self, *a, **k):
        self.calls += 1
        raise self.err


@pytest.mark.parametrize("conclusive", [True, False])
def test_the_dynamics_retries_a_failed_warm_solve_only_without_a_conclusive_verdict(monkeypatch, conclusive):
    err = NoPinnedSurfaceError("no pinned surface: the surface turns vertical at the edge of tip 0")
    err.conclusive = conclusive
    stub = _Raise(err)
    monkeypatch.setattr(dyn, "solve_interface", stub)
    h = np.full(4, A22.pillar_length)
    m = TipDynamics(A22, 0.08925, 3 * 0.08925 / A22.pillar_length, FAST, DynamicsSettings(),
                    VolumePath(0.95, 0.95), elastic=lambda X: (np.zeros_like(X), h))
    with pytest.raises(dyn._Depinned):
        m(0.0, np.zeros((4, 2)))
    assert m.conclusive_failures == int(conclusive)
    assert m.retries == int(not conclusive)
    # without a verdict: the warm solve, then the cold start and the cold start on steep layers
    assert stub.calls == (1 if conclusive else 3)
