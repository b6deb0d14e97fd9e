"""Warm start of the tip dynamics (height lift, transport on a moved mesh) and the cluster
analysis (fourfold shape rule, arrested clusters, front by ring) on synthetic tip sets."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from elastocap.pillars.clusters import (ClusterSettings, arrested_clusters, cluster_ids, first_join_times,
                                        fourfold_shapes, front_by_ring, ring_index)
from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, height_lift, room
from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface
from elastocap.pillars.mesh import pillar_bases

logging.getLogger("skfem").setLevel(logging.WARNING)

B = 0.08925  # paper: EI/(L^2 sigma D)
ELL = 2.25
K_B = 3 * B / ELL


def _towards(array, frac, centre=None):
    """Every tip displaced ``frac`` D towards ``centre`` (default: the array's centre)."""
    b = pillar_bases(array)
    c = np.array([array.nx / 2.0, array.ny / 2.0]) if centre is None else np.asarray(centre, float)
    d = c - b
    return frac * d / np.linalg.norm(d, axis=1, keepdims=True)


# ----------------------------------------------------------------------------------------------
# warm start
# ----------------------------------------------------------------------------------------------
@hsettings(max_examples=10, deadline=None)
@given(st.lists(st.floats(-0.02, 0.02), min_size=4, max_size=4), st.floats(0.0, 0.2))
def test_height_lift_meets_every_tip_and_vanishes_beyond_its_room(dh, frac):
    a = PillarArray(2, 2)
    c = pillar_bases(a) + _towards(a, frac)
    dh = np.asarray(dh)
    R = room(a, c)
    th = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    for i in range(4):
        x = np.vstack([c[i, 0] + a.tip_radius * np.cos(th), c[i, 1] + a.tip_radius * np.sin(th)])
        assert np.allclose(height_lift(a, c, dh, x), dh[i], atol=1e-12)
        # tip i's own lift is zero beyond its room
        one = np.where(np.arange(4) == i, dh, 0.0)
        r = a.tip_radius + 1.0001 * R[i]
        x = np.vstack([c[i, 0] + r * np.cos(th), c[i, 1] + r * np.sin(th)])
        assert np.allclose(height_lift(a, c, one, x), 0.0, atol=1e-15)
        # radial slope at most 1.5 |dh| / room (the C^1 step), and monotone
        r = a.tip_radius + np.linspace(0, R[i], 401)
        x = np.vstack([c[i, 0] + r, np.full_like(r, c[i, 1])])
        f = height_lift(a, c, dh, x)
        slope = np.abs(np.diff(f) / np.diff(r))
        assert slope.max() <= 1.5 * abs(dh[i]) / R[i] * (1 + 1e-3) + 1e-12
        assert np.all(np.diff(f) * np.sign(dh[i]) <= 1e-15)


@pytest.fixture(scope="module")
def moved_pair():
    """A 2x2 solved at tips leaning 0.05 D inwards, and tips moved a further 0.04 D: beyond the
    solver's own mesh-following limit (about 0.01 D), within the dynamics' remesh fraction."""
    a = PillarArray(2, 2)
    iface = replace(PRESETS["fast"], mesh_size=0.5)
    X0 = _towards(a, 0.05) + np.array([[1e-3, 0], [0, 0], [0, -1e-3], [0, 0]])
    X1 = X0 + _towards(a, 0.04)
    return a, iface, X0, X1


def _model(a, iface, **kw):
    return TipDynamics(a, B, K_B, iface, DynamicsSettings(**kw), VolumePath(0.95, 0.95))


def test_predicted_start_meets_the_new_tip_heights(moved_pair):
    a, iface, X0, X1 = moved_pair
    m = _model(a, iface)
    ev = m(0.0, X0)
    h1 = m.elastic_forces(X1)[1]
    start = m.predict(ev.sol, h1)
    x = np.asarray(start.basis.doflocs)
    c = pillar_bases(a) + X0
    d = np.linalg.norm(x.T[:, None, :] - c[None], axis=-1)
    k = np.argmin(d, axis=1)
    edge = np.abs(d[np.arange(len(k)), k] - a.tip_radius) < 1e-9
    assert edge.sum() >= 4 * 8
    assert np.allclose(start.S[edge], h1[k[edge]], atol=1e-12)  # no step left at the contact line
    assert np.allclose(start.tip_heights, h1)


def test_transported_warm_start_solves_without_retry_and_agrees(moved_pair):
    a, iface, X0, X1 = moved_pair
    res = {}
    for name, kw in (("transport", {}), ("plain", {"transport_hops": 0, "height_predictor": False})):
        m = _model(a, iface, **kw)
        m(0.0, X0)
        m.anchor = m.last
        ev = m(0.0, X1)
        res[name] = (ev, m)
    ev_t, m_t = res["transport"]
    ev_p, _ = res["plain"]
    assert m_t.transported == 1 and m_t.retries == 0 and m_t.transport_failures == 0
    # the same surface on a mesh moved with the tips instead of one rebuilt at them: against a
    # fine reference (default preset, mesh 0.15 D) its forces are no less accurate (measured
    # 0.96 % against 1.45 % on this 0.5 D mesh, 0.20 % against 0.99 % on 0.3 D), p agrees
    ref = solve_interface(a, X1, ev_t.h, 0.95 * flat_volume(a), replace(PRESETS["default"], mesh_size=0.15))
    F = np.max(np.abs(ref.forces))
    err_t = np.max(np.abs(ev_t.F_sigma - ref.forces)) / F
    err_p = np.max(np.abs(ev_p.F_sigma - ref.forces)) / F
    assert err_t <= err_p
    # p: no less accurate either (the plain path's new mesh is designed from the warm start's
    # contact sines, so it need not be the cold solve's mesh: on this 0.5 D mesh p's
    # discretisation error is ~2e-3, measured 1.9e-3 transported against 2.5e-3 plain)
    assert abs(ev_t.sol.pressure / ref.pressure - 1.0) <= abs(ev_p.sol.pressure / ref.pressure - 1.0)


def test_sticky_steep_layers_solve_once_and_stay(moved_pair):
    """A tip whose converged contact sine reaches ``steep_layer_sine`` keeps ring layers designed
    for the steepest contact line in every later warm solve: one solve per evaluation on the
    steep design (no failed adapted solve first, no retry), the steep mesh moved with the tips
    (same topology) for the next evaluation, and the same surface as the adapted solve."""
    a, iface, X0, X1 = moved_pair
    m = _model(a, iface, steep_layer_sine=0.05)  # low: every tip of this 2x2 qualifies
    m(0.0, X0)
    assert m.steep.all() and m.steep_solves == 0  # marked by the first (adapted) solve
    m.anchor = m.last
    ev1 = m(0.0, X1)
    assert m.retries == 0 and m.steep_solves == 1
    design = np.broadcast_to(ev1.sol.mesh.layer_sine, (a.n_pillars,))
    assert np.all(design >= 0.999 * iface.max_contact_sine)
    ev2 = m(0.0, X1 + 0.2 * _towards(a, 0.01))
    assert m.retries == 0 and m.steep_solves == 2
    assert np.array_equal(ev2.sol.mesh.t, ev1.sol.mesh.t)  # moved, not rebuilt
    ref = _model(a, iface)  # the adapted path (steep_layer_sine default, not reached here)
    ref(0.0, X0)
    ev_a = ref(0.0, X1)
    assert not ref.steep.any()
    # same surface: p and the forces agree to the 0.5 D mesh's discretisation error
    # (p ~2e-3, forces ~1.5 % of the largest, test_transported_warm_start_... above)
    assert abs(ev1.sol.pressure / ev_a.sol.pressure - 1.0) < 3e-3
    assert np.max(np.abs(ev1.F_sigma - ev_a.F_sigma)) < 0.02 * np.max(np.abs(ev_a.F_sigma))


# ----------------------------------------------------------------------------------------------
# cluster analysis on synthetic tip sets
# ----------------------------------------------------------------------------------------------
def _block(a, i0, j0, frac, shear=0.0):
    """Displacements of the 2x2 block with lower-left pillar (i0, j0) towards its centre by
    ``frac`` D; ``shear`` pulls the two pillars of one diagonal in further (a rhombus)."""
    b = pillar_bases(a)
    X = np.zeros((a.n_pillars, 2))
    centre = np.array([i0 + 1.0, j0 + 1.0])
    mem = []
    for di in (0, 1):
        for dj in (0, 1):
            k = (j0 + dj) * a.nx + (i0 + di)
            d = centre - b[k]
            u = d / np.linalg.norm(d)
            X[k] = (frac + (shear if di == dj else 0.0)) * u
            mem.append(k)
    return X, sorted(mem)


@hsettings(max_examples=15, deadline=None)
@given(st.floats(0.25, 0.40), st.floats(0.0, 0.005), st.integers(0, 10_000))
def test_fourfold_shape_does_not_depend_on_contraction_or_perturbation(frac, amp, seed):
    a = PillarArray(4, 4)
    noise = np.random.default_rng(seed).uniform(-1, 1, (16, 2)) * amp
    X_sq, mem = _block(a, 1, 1, frac)
    X_rh, _ = _block(a, 1, 1, frac, shear=0.12)
    X_sq = np.where(np.isin(np.arange(16), mem)[:, None], X_sq + noise, 0.0)
    X_rh = np.where(np.isin(np.arange(16), mem)[:, None], X_rh + noise, 0.0)
    for X, want in ((X_sq, "square"), (X_rh, "rhombus")):
        ids = cluster_ids(a, X)
        f = fourfold_shapes(a, X, ids)
        assert len(f) == 1 and sorted(f[0]["members"]) == mem and f[0]["shape"] == want
        assert f[0]["ring"] == 1  # the central block of a 4x4: no member next to a wall


def test_fourfold_shape_is_scale_free():
    # the same quadrilateral scaled about its centre (a cluster contracting further) keeps its
    # smallest angle and its verdict
    a = PillarArray(2, 2)
    X0, _ = _block(a, 0, 0, 0.3, shear=0.1)
    c = pillar_bases(a) + X0
    m = c.mean(axis=0)
    r = []
    for k in (1.0, 0.6):
        X = m + k * (c - m) - pillar_bases(a)
        f = fourfold_shapes(a, X, np.zeros(4, int))[0]
        r.append((f["angle"], f["shape"]))
    assert abs(r[0][0] - r[1][0]) < 1e-9 and r[0][1] == r[1][1] == "rhombus"


def test_touching_tips_sheared_into_the_papers_rhombus_are_a_rhombus():
    # the square of touching tips (side s = contact distance) and the square sheared until its
    # short diagonal touches too (60 deg, Sec. III.C): square and rhombus; the former diagonal
    # ratio q_d called both a square (its denominator is the shortening from the lattice)
    a = PillarArray(2, 2)
    s = 2.0 * a.tip_radius * 1.1
    b = pillar_bases(a)
    centre = b.mean(axis=0)
    for theta, want in ((90.0, "square"), (60.0, "rhombus"), (80.0, "square"), (70.0, "rhombus")):
        half1, half2 = s * np.cos(np.radians(theta / 2)), s * np.sin(np.radians(theta / 2))
        # long diagonal along the 0-3 diagonal of the block, short one along 1-2
        u = (b[3] - b[0]) / np.linalg.norm(b[3] - b[0])
        w = (b[2] - b[1]) / np.linalg.norm(b[2] - b[1])
        tips = np.array([centre - half1 * u, centre - half2 * w, centre + half2 * w, centre + half1 * u])
        f = fourfold_shapes(a, tips - b, np.zeros(4, int))[0]
        assert f["shape"] == want and abs(f["angle"] - theta) < 1e-9
        assert f["side_gap"] == pytest.approx(s - 2 * a.tip_radius)
        if theta == 60.0:
            assert f["mismatch"] < ClusterSettings().square_tol  # what the former rule saw
    # a rectangle of two dimers held at contact, 0.085 D apart: irregular (the former side ratio,
    # relative to the sides' shortening from the lattice, called it a square)
    rect = np.array([centre + [-0.118, -s / 2], centre + [0.118, -s / 2], centre + [-0.118, s / 2],
                     centre + [0.118, s / 2]])
    f = fourfold_shapes(a, rect - b, np.zeros(4, int))[0]
    assert f["shape"] == "irregular" and f["side_mismatch"] < ClusterSettings().square_tol


def test_arrested_cluster_gaps_are_the_edge_to_edge_distances():
    a = PillarArray(2, 2)
    frac = 0.3
    X, _ = _block(a, 0, 0, frac)
    ids = cluster_ids(a, X)
    cl = arrested_clusters(a, X, ids)
    side = 1.0 - 2 * frac / np.sqrt(2.0)  # side neighbours after moving frac along the diagonals
    assert len(cl) == 1 and cl[0]["size"] == 4 and cl[0]["ring"] == 0
    assert cl[0]["gap_min"] == pytest.approx(side - 2 * a.tip_radius, abs=1e-12)
    assert cl[0]["gap_mean"] == pytest.approx(side - 2 * a.tip_radius, abs=1e-12)


def test_front_by_ring_boundary_first_and_inside_out():
    a = PillarArray(4, 4)
    ring = ring_index(a)
    t = np.array([0.0, 1.0, 2.0, 3.0])
    ids = np.full((4, 16), -1)
    ids[1:, ring == 0] = 0  # boundary ring joins at t = 1
    ids[3:, ring == 1] = 5  # the centre at t = 3
    fr = front_by_ring(a, t, ids)
    assert fr["boundary_first"] is True
    assert list(fr["earliest"]) == [1.0, 3.0] and list(fr["joined"]) == [12, 4]
    assert np.array_equal(first_join_times(t, ids)[ring == 1], np.full(4, 3.0))
    rev = np.full((4, 16), -1)
    rev[1:, ring == 1] = 5
    rev[3:, ring == 0] = 0
    assert front_by_ring(a, t, rev)["boundary_first"] is False
    only = np.full((4, 16), -1)
    only[2:, ring == 0] = 0
    assert front_by_ring(a, t, only)["boundary_first"] is None
