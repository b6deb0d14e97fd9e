"""Convergence of the interface on displaced, non-symmetric tips (graded tip layers).

2x2 block, tip 0 displaced by 0.05 D along a non-diagonal direction (angle 0.5 rad), all
tips at h = ell, V/V_flat = 0.95 (contact-line sin(phi) ~ 0.936: the steep layer at the
tip edges is ~4e-3 D wide).  The family: the default preset refined by f = 1, 1.5, 2
(bulk size / f, ring segments x f, ring growth 1 + (q - 1)/f, first ring / f) with a fixed
layer design (no adaptation, so that the meshes form one family); reference: f = 3.
Observed orders from ``np.polyfit`` of log error on log h.
"""

import numpy as np
import pytest

from elastocap.pillars.interface import (InterfaceSolverSettings, PillarArray, flat_volume,
                                         solve_interface)

A22 = PillarArray(2, 2)
X = np.zeros((4, 2))
X[0] = 0.05 * np.array([np.cos(0.5), np.sin(0.5)])
H = np.full(4, A22.pillar_length)
V = 0.95 * flat_volume(A22)
DESIGN = 0.936  # the layer's design contact sine (the solution's is 0.9360)


@pytest.fixture(scope="module")
def family():
    out = {}
    for f in (1.0, 1.5, 2.0, 3.0):
        s = InterfaceSolverSettings().refined(f)
        sol = solve_interface(A22, X, H, V, s, layer_sine=DESIGN)
        out[f] = sol
    return out


def _order(fs, err):
    return float(np.polyfit(np.log(1.0 / np.asarray(fs)), np.log(err), 1)[0])


def test_pressure_converges_at_third_order(family):
    fs = (1.0, 1.5, 2.0)
    ref = family[3.0].pressure
    err = np.array([abs(family[f].pressure - ref) for f in fs])
    order = _order(fs, err)
    assert 2.5 < order < 4.5, (order, err)
    # and the default mesh is within the benchmark's 5e-4 already
    assert err[0] / abs(ref) < 5e-4


def test_forces_converge(family):
    fs = (1.0, 1.5, 2.0)
    ref = family[3.0].forces
    scale = np.abs(ref).max()
    err = np.array([np.abs(family[f].forces - ref).max() for f in fs]) / scale
    order = _order(fs, err)
    assert 2.0 < order < 7.0, (order, err)
    assert err[0] < 5e-4
    # tip 0 displaced along (cos 0.5, sin 0.5): the pull on it is not along a lattice axis,
    # and both of its components converge (no x/y mix-up of the mesh)
    F0 = ref[0]
    assert F0[0] > 0 and F0[1] > 0


def test_contact_sine_converges(family):
    fs = (1.0, 1.5, 2.0)
    ref = family[3.0].contact_sine
    err = np.array([abs(family[f].contact_sine - ref) for f in fs])
    assert err[-1] < err[0]
    assert err[0] < 1e-3, err
