"""Meshing of the multiply connected pillar-array domain (elastocap.pillars.mesh)."""

import numpy as np
import pytest
import skfem
from scipy.spatial import cKDTree

from elastocap.errors import PhysicalLimitError
from elastocap.pillars.interface import InterfaceSolverSettings
from elastocap.pillars.mesh import (PillarArray, locate_points, make_annulus_mesh, make_mesh,
                            moved_mesh, pillar_bases, tip_segments)

ARRAY = PillarArray(2, 2)
COARSE = InterfaceSolverSettings(tip_layer=False, mesh_size=0.25, min_tip_segments=12, element_order=1)


def _area(mesh, order):
    b = skfem.Basis(mesh, skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2(),
                    intorder=4)
    return float(b.dx.sum())


def test_bases_and_numbering():
    b = pillar_bases(PillarArray(3, 2))
    assert b.shape == (6, 2)
    np.testing.assert_allclose(b[0], [0.5, 0.5])
    np.testing.assert_allclose(b[1], [1.5, 0.5])  # k = j * nx + i
    np.testing.assert_allclose(b[3], [0.5, 1.5])


@pytest.mark.parametrize("order", [1, 2])
def test_tags_nodes_on_circles_and_area(order):
    s = InterfaceSolverSettings(tip_layer=False, mesh_size=0.2, min_tip_segments=16, element_order=order)
    X = np.array([[0.05, 0.0], [0.0, -0.1], [0.02, 0.03], [-0.1, 0.1]])
    m = make_mesh(ARRAY, X, s)
    assert isinstance(m, skfem.MeshTri)
    c = pillar_bases(ARRAY) + X
    nt = tip_segments(ARRAY, s)
    b = skfem.Basis(m, skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2())
    for k in range(4):
        f = m.boundaries[f"tip{k}"]
        assert len(f) == nt
        d = b.get_dofs(facets=f).all()
        r = np.linalg.norm(b.doflocs[:, d] - c[k][:, None], axis=0)
        np.testing.assert_allclose(r, ARRAY.tip_radius, atol=1e-14)
    nw = sum(len(m.boundaries[n]) for n in ("left", "right", "bottom", "top"))
    assert nw == len(m.boundaries["walls"])
    assert nw + 4 * nt == len(m.boundary_facets())
    exact = ARRAY.domain_area
    # inscribed polygons: area excess N rho^2 (pi - n sin(2pi/n)/2); P2 curved: tiny
    poly = 4 - 4 * 0.5 * nt * ARRAY.tip_radius ** 2 * np.sin(2 * np.pi / nt)
    if order == 1:
        assert abs(_area(m, 1) - poly) < 1e-12
    else:
        assert abs(_area(m, 2) - exact) < 1e-2 * abs(poly - exact)


def test_overlap_and_wall_crossing_raise():
    X = np.zeros((4, 2))
    X[0] = [0.45, 0.0]
    X[1] = [-0.45, 0.0]
    with pytest.raises(PhysicalLimitError):
        make_mesh(ARRAY, X, COARSE)
    X = np.zeros((4, 2))
    X[0] = [-0.45, 0.0]
    with pytest.raises(PhysicalLimitError):
        make_mesh(ARRAY, X, COARSE)


def test_narrow_gap_meshes():
    # tips 10% of a diameter apart (the paper's repulsion range)
    rho = ARRAY.tip_radius
    g = 0.5 - 1.1 * rho
    X = np.array([[g, g], [-g, g], [g, -g], [-g, -g]])
    m = make_mesh(ARRAY, X, COARSE)
    assert m.nelements > 0
    assert abs(_area(m, 1) - ARRAY.domain_area) < 0.01


def test_symmetric_mesh_is_symmetric():
    s = InterfaceSolverSettings(tip_layer=False, mesh_size=0.2, min_tip_segments=16, element_order=2)
    m = make_mesh(ARRAY, np.zeros((4, 2)), s, symmetric=True)
    p = m.doflocs
    tree = cKDTree(p.T)
    for q in (np.vstack([2 - p[0], p[1]]), np.vstack([p[0], 2 - p[1]]), p[::-1]):
        d, _ = tree.query(q.T)
        assert d.max() < 1e-12
    assert abs(_area(m, 2) - ARRAY.domain_area) < 1e-5
    with pytest.raises(ValueError):
        make_mesh(ARRAY, np.full((4, 2), 0.01), s, symmetric=True)


def test_moved_mesh_translates_tip_rigidly():
    s = InterfaceSolverSettings(tip_layer=False, mesh_size=0.2, min_tip_segments=16, element_order=2)
    m = make_mesh(ARRAY, np.zeros((4, 2)), s)
    c = pillar_bases(ARRAY)
    d = np.array([0.01, -0.02])
    m2 = moved_mesh(m, ARRAY, c, 1, d)
    assert m2.t.shape == m.t.shape and np.all(m2.t == m.t)
    b = skfem.Basis(m, skfem.ElementTriP2())
    tip1 = b.get_dofs("tip1").all()
    shift = m2.doflocs[:, tip1] - m.doflocs[:, tip1]
    np.testing.assert_allclose(shift, np.repeat(d[:, None], len(tip1), axis=1), atol=1e-15)
    for k in (0, 2, 3):
        dk = b.get_dofs(f"tip{k}").all()
        np.testing.assert_array_equal(m2.doflocs[:, dk], m.doflocs[:, dk])
    walls = b.get_dofs("walls").all()
    np.testing.assert_array_equal(m2.doflocs[:, walls], m.doflocs[:, walls])
    # a fresh mesh with the displaced tip has the same tip area
    assert abs(_area(m2, 2) - _area(m, 2)) < 1e-12


def test_locate_points():
    m = make_mesh(ARRAY, np.zeros((4, 2)), COARSE)
    x = np.array([[0.0, 1.0, 0.5, 1.99], [0.0, 1.0, 0.5, 0.3]])
    cells, bary = locate_points(m.p, m.t, x)
    assert cells[2] == -1  # inside tip 0
    assert np.all(cells[[0, 1, 3]] >= 0)
    rec = np.einsum("kj,dkj->dj", bary[:, [0, 1, 3]], m.p[:, m.t[:, cells[[0, 1, 3]]]])
    np.testing.assert_allclose(rec, x[:, [0, 1, 3]], atol=1e-12)


def test_annulus_mesh():
    s = InterfaceSolverSettings(tip_layer=False, mesh_size=0.2, tip_size_ratio=1.0, min_tip_segments=12,
                                element_order=2)
    m = make_annulus_mesh(0.2, 1.0, s)
    assert abs(_area(m, 2) - np.pi * (1 - 0.04)) < 1e-4
    assert set(m.boundaries) == {"tip0", "tip1"}


# -- graded tip layers (the default mesh) -------------------------------------------------
LAYERED = InterfaceSolverSettings(mesh_size=0.2, ring_segments=16)


@pytest.mark.parametrize("order", [1, 2])
def test_layered_mesh_tags_circles_area_and_positive_jacobian(order):
    from dataclasses import replace
    s = replace(LAYERED, element_order=order)
    X = np.array([[0.05, 0.0], [0.0, -0.1], [0.02, 0.03], [-0.1, 0.1]])
    m = make_mesh(ARRAY, X, s, contact_sine=[0.99, 0.9, 0.5, 0.0])
    c = pillar_bases(ARRAY) + X
    b = skfem.Basis(m, skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2(), intorder=5)
    assert np.all(b.dx > 0)  # every (curved) cell has a positive Jacobian
    for k in range(4):
        f = m.boundaries[f"tip{k}"]
        assert len(f) == 16
        d = b.get_dofs(facets=f).all()
        r = np.linalg.norm(b.doflocs[:, d] - c[k][:, None], axis=0)
        np.testing.assert_allclose(r, ARRAY.tip_radius, atol=1e-14)
    # steeper design -> thinner first ring: rho (1 - s^2)/2 * layer_first
    first = [r[1] - r[0] for r in m.tip_rings]
    np.testing.assert_allclose(first[0], 0.4 * 0.5 * 0.075 * (1 - 0.99 ** 2), rtol=1e-12)
    assert first[0] < first[1] < first[2]
    exact = ARRAY.domain_area
    nt = 16
    poly = 4 - 4 * 0.5 * nt * ARRAY.tip_radius ** 2 * np.sin(2 * np.pi / nt)
    if order == 2:  # curved (polar-mapped) cells: the P2 arc, not the chord
        assert abs(float(b.dx.sum()) - exact) < 1e-2 * abs(poly - exact)
    else:
        assert abs(float(b.dx.sum()) - poly) < 1e-12


def test_layered_symmetric_mesh_is_symmetric():
    m = make_mesh(ARRAY, np.zeros((4, 2)), LAYERED, symmetric=True)
    p = m.doflocs
    tree = cKDTree(p.T)
    for q in (np.vstack([2 - p[0], p[1]]), np.vstack([p[0], 2 - p[1]]), p[::-1]):
        d, _ = tree.query(q.T)
        assert d.max() < 1e-12
    b = skfem.Basis(m, skfem.ElementTriP2(), intorder=5)
    assert np.all(b.dx > 0) and abs(float(b.dx.sum()) - ARRAY.domain_area) < 2e-5


def test_layers_of_close_tips_stay_apart():
    rho = ARRAY.tip_radius
    g = 0.5 - 1.1 * rho  # tips 10% of a diameter apart
    X = np.array([[g, g], [-g, g], [g, -g], [-g, -g]])
    m = make_mesh(ARRAY, X, LAYERED, contact_sine=0.999)
    b = skfem.Basis(m, skfem.ElementTriP2(), intorder=5)
    assert np.all(b.dx > 0) and abs(float(b.dx.sum()) - ARRAY.domain_area) < 1e-5
    from elastocap.pillars.mesh import tip_room
    room = tip_room(ARRAY, pillar_bases(ARRAY) + X)
    np.testing.assert_allclose(room, 1.1 * rho)
    from elastocap.pillars.mesh import RAY_GROWTH, ray_room
    for k, (r, loc) in enumerate(zip(m.tip_rings, m.ring_radii)):
        nt = int(m.ring_segments[k])
        ray = ray_room(ARRAY, pillar_bases(ARRAY) + X, nt)[k]
        assert abs(ray.min() - (room[k] - rho)) < 1e-12  # the gap ray
        assert len(r) >= 2 and loc.shape == (len(r), nt) and len(m.boundaries[f"tip{k}"]) == nt
        assert np.all(np.diff(loc, axis=0) > 0)  # radii increase along every ray
        # graded by the local room: within a third of each ray's room (layers never meet) ...
        assert np.all(loc[-1] - rho <= ray / 3 + 1e-12)
        # ... the reach changing by at most RAY_GROWTH per pi/8 from ray to ray ...
        q = (loc[-1] - rho) / np.roll(loc[-1] - rho, 1)
        assert np.all(np.abs(np.log(q)) <= np.log(RAY_GROWTH) * 16 / nt + 1e-12)
        # ... and the open rays are not capped by the narrow gap (the former uniform cap)
        assert loc[-1].max() - rho > 1.5 * (room[k] - rho) / 3
        # the first ring is the steep-layer design's wherever J of them fit
        fits = loc[-1] - rho >= (len(r) - 1) * (r[1] - r[0])
        assert fits.sum() >= nt // 4
        np.testing.assert_allclose(loc[1, fits] - rho, r[1] - rho, rtol=1e-9)


def test_ring_offsets_fit_the_ray_room():
    from elastocap.pillars.mesh import ring_offsets, ring_radii
    r = ring_radii(0.075, 16, 1e-3, 0.4, 1.6, 0.05)
    J = len(r) - 1
    cap = np.array([1.0, r[-1] - 0.075, 0.5 * (r[-1] - 0.075), 0.5 * J * (r[1] - r[0]), 1e-5])
    loc = ring_offsets(r, cap)
    np.testing.assert_allclose(loc[:, 0], r, rtol=0, atol=1e-15)  # room to spare: unchanged
    np.testing.assert_allclose(loc[:, 1], r, rtol=0, atol=1e-15)
    np.testing.assert_allclose(loc[-1, 2:] - 0.075, cap[2:], rtol=1e-12)  # ends at the cap
    np.testing.assert_allclose(loc[1, 2] - loc[0, 2], r[1] - r[0], rtol=1e-9)  # first ring kept
    t = np.diff(loc[:, 2])
    q = t[1:] / t[:-1]
    np.testing.assert_allclose(q, q[0], rtol=1e-9)  # geometric, with a lower ratio
    assert 1.0 < q[0] < (r[2] - r[1]) / (r[1] - r[0])
    np.testing.assert_allclose(np.diff(loc[:, 3:], axis=0), np.broadcast_to(cap[3:] / J, (J, 2)), rtol=1e-9)


def test_cutoff_radii_are_shared_by_the_mesh_motion_and_the_forces():
    from elastocap.pillars.interface_fe import _Discretisation
    from elastocap.pillars.mesh import CUTOFF_INNER, CUTOFF_OUTER, cutoff_radii, tip_cutoff
    X = np.array([[0.05, 0.0], [0.0, -0.1], [0.02, 0.03], [-0.1, 0.1]])
    c = pillar_bases(ARRAY) + X
    inner, outer = cutoff_radii(ARRAY, c)
    assert 0 < CUTOFF_INNER < CUTOFF_OUTER < 1
    x = c[1][:, None] + np.array([[inner[1] * 0.999, outer[1] * 1.001], [0.0, 0.0]])
    np.testing.assert_allclose(tip_cutoff(ARRAY, c, 1, x), [1.0, 0.0])
    d = _Discretisation(ARRAY, X, LAYERED)
    for cells, tip, _ in d._cutoff_data():  # the force's ramp lies where the motion's does
        r = np.linalg.norm(d.basis.doflocs[:, d.edofs[:, cells]] - c[tip].T[:, None, :], axis=0)
        assert np.all(r.max(axis=0) >= inner[tip] - 1e-12) and np.all(r.min(axis=0) <= outer[tip] + 1e-12)


def test_ring_segments_follow_a_fine_bulk_mesh_but_keep_every_presets_own():
    """A bulk mesh finer than the outer ring's edges / RING_EDGE_RATIO gets more segments (in
    multiples of 8); every shipped preset at its own mesh sizes keeps its ring_segments, so
    archived results are unchanged (bench_pillars_onset: 8 segments on a 0.07 D bulk gave wrong forces)."""
    from dataclasses import replace

    from elastocap.pillars.interface import PRESETS
    from elastocap.pillars.mesh import RING_EDGE_RATIO, ring_segments

    rho = 0.075
    for name, s in PRESETS.items():
        for h in (s.mesh_size, 0.3, 0.15):  # static mesh, the dynamics' meshes of fast/default
            if name in ("fast", "default") or h == s.mesh_size:
                assert ring_segments(replace(s, mesh_size=h), rho) == ring_segments(s), (name, h)
    fast = PRESETS["fast"]
    for h in (0.07, 0.05, 0.02):
        n = ring_segments(replace(fast, mesh_size=h), rho)
        r_out = rho + (0.5 - rho) / 3
        assert n % 8 == 0 and 2 * np.pi * r_out / n <= RING_EDGE_RATIO * h < 2 * np.pi * r_out / (n - 8)
    assert ring_segments(replace(fast, mesh_size=0.07)) == 8  # without the radius: the preset's
