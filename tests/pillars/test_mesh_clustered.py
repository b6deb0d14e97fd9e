"""The dynamics mesh at tips in near-contact (issue 13, 6x6 run: the warm solve on the coarse
dynamics mesh ended its branch 5e-3 in V/V_flat away from the existence limit where tips cluster).

The ring layer of a tip is graded by the room along each of its rays (elastocap.pillars.mesh.
layer_caps), so a narrow gap on one side no longer removes the layer on the open sides where the
surface turns steep.  Measured (benchmarks/bench_interface.py --clustered): on the state below,
the uniform layer capped by the gap left no ring at all on any tip and the dynamics mesh (fast,
bulk 0.3 D, 8 segments per tip) was off by 1.5e-2 in p, 6 % in the forces and 0.13 in the
largest contact sine at V/V_flat = 0.87 (the table: block bench_interface_clustered of
docs/pillars.md).
"""
import sys
from pathlib import Path

import numpy as np
import pytest

from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_interface import CLUSTER_H as H, CLUSTER_X as X, dynamics_mesh_settings  # noqa: E402

A = PillarArray(2, 2)
DYN = dynamics_mesh_settings()  # the fast preset's dynamics mesh (solver.pillar_dyn_mesh_size)


def _branch(settings, volumes):
    sol, out = None, []
    for v in volumes:
        sol = solve_interface(A, X, H, v * flat_volume(A), settings, initial=sol, check_limits=False)
        out.append(sol)
    return out


@pytest.fixture(scope="module")
def branches():
    vols = [1.0, 0.93, 0.89, 0.87]  # the first three of bench_interface.CLUSTER_VOLUMES
    return _branch(DYN, vols), _branch(PRESETS["default"].refined(2.0), vols)


def test_clustered_tips_get_graded_layers_on_their_open_side(branches):
    from elastocap.pillars.mesh import pillar_bases, ray_room
    sol = branches[0][-1]
    rho = A.tip_radius
    c = pillar_bases(A) + X
    for k, loc in enumerate(sol.mesh.ring_radii):
        nt = int(sol.mesh.ring_segments[k])
        gap = ray_room(A, c, nt)[k]
        assert loc.shape == (len(sol.mesh.tip_rings[k]), nt) and loc.shape[0] >= 2  # a layer on every tip
        i_open = np.argmax(gap)
        first = sol.mesh.tip_rings[k][1] - rho  # the steep-layer design's first ring
        assert first > gap.min() / 3.0  # a layer capped by the narrow gap could not hold it
        assert abs(loc[1, i_open] - rho - first) < 1e-12  # the open side has it


def test_tips_in_near_contact_get_the_segments_their_gap_needs():
    from elastocap.pillars.mesh import SAGITTA_FRACTION, pillar_bases, ring_segments, tip_ring_segments, tip_room
    rho = A.tip_radius
    for X_ in (X, np.zeros((4, 2)), 0.5 * X):
        c = pillar_bases(A) + X_
        n = tip_ring_segments(A, c, DYN)
        gap = 2.0 * (tip_room(A, c) - rho)
        sag = rho * (1.0 - np.cos(np.pi / n))
        assert np.all(n % 8 == 0) and np.all(n >= ring_segments(DYN))
        assert np.all(sag <= SAGITTA_FRACTION * gap)  # the edges' bulge stays a tenth of the gap
        fewer = n - 8  # ... and 8 fewer segments would not do, unless at the preset's count
        tight = rho * (1.0 - np.cos(np.pi / np.maximum(fewer, 1))) > SAGITTA_FRACTION * gap
        assert np.all(tight | (n == ring_segments(DYN)))
    assert np.all(tip_ring_segments(A, pillar_bases(A), DYN) == 8)  # the lattice keeps the preset's
    assert np.all(tip_ring_segments(A, pillar_bases(A) + X, DYN) == 16)


def test_dynamics_mesh_at_clustered_tips_matches_a_refined_reference(branches):
    """Measured against default refined 2x: p within 9.6e-4, forces within 5.3e-3 (of the
    largest), the largest contact sine within 4.2e-3 (V/V_flat 0.93 ... 0.87)."""
    dyn, ref = branches
    for s, r in zip(dyn[1:], ref[1:]):
        ep = abs(s.pressure / r.pressure - 1.0)
        eF = np.abs(s.forces - r.forces).max() / np.abs(r.forces).max()
        assert ep < 1.5e-3, (r.volume, ep)
        assert eF < 8e-3, (r.volume, eF)
        assert abs(s.contact_sine - r.contact_sine) < 6e-3


def _order(v, f):
    """Observed order q of three levels v at refinement factors f (mesh size ~ 1/f):
    (v0 - v1)/(v1 - v2) = (h0^q - h1^q)/(h1^q - h2^q), solved by bisection."""
    from scipy.optimize import brentq

    h = 1.0 / np.asarray(f, float)
    r = (v[0] - v[1]) / (v[1] - v[2])
    return brentq(lambda q: (h[0] ** q - h[1] ** q) / (h[1] ** q - h[2] ** q) - r, 0.05, 10.0)


def test_pressure_and_forces_converge_at_clustered_non_symmetric_tips(branches):
    """The default family refined f = 1, 1.5, 2, 3 on the clustered, non-symmetric tips at
    V/V_flat 0.89 (sin phi_max 0.82): p converges at an observed order 3.2-3.7 on both triples
    (measured; P2 with curved layers, as on non-clustered tips, test_interface_convergence);
    the forces, against f = 3, shrink by more than 2^2 from f = 1 to f = 2 (measured 2^3.3;
    their per-triple orders scatter with the unstructured bulk, so none is asserted)."""
    f = (1.0, 1.5, 2.0, 3.0)
    sols = {2.0: branches[1][2]}
    for g in (1.0, 1.5, 3.0):
        s = PRESETS["default"] if g == 1.0 else PRESETS["default"].refined(g)
        sols[g] = _branch(s, [1.0, 0.93, 0.89])[-1]
    p = [sols[g].pressure for g in f]
    for tri in (f[:3], f[1:]):
        q = _order([sols[g].pressure for g in tri], tri)
        assert 2.7 < q < 4.5, (tri, q)
    F3 = sols[3.0].forces
    e = [np.abs(sols[g].forces - F3).max() / np.abs(F3).max() for g in f[:3]]
    assert e[0] > e[1] > e[2] and e[0] / e[2] > 4.0, e
    assert abs(p[2] / p[3] - 1.0) < 1e-4  # the level of the reference above
