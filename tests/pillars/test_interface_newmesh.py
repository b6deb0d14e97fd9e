"""Warm starts on a new mesh (the dynamics' stages move the tips beyond the solver's mesh
following): the interpolation reproduces a P2 field exactly in the curved cells of the ring
layers, the start is carried with the tips, the fresh-mesh cell data equal scikit-fem's Basis,
and the vectorised ring fit equals the per-tip one."""

import numpy as np
import pytest
import skfem

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError
from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface
from elastocap.pillars.mesh import ring_offsets_many, ring_radii
from dataclasses import replace

A22 = PillarArray(2, 2)
VF = flat_volume(A22)
FAST = replace(PRESETS["fast"], mesh_size=0.3)  # the dynamics mesh of the fast preset
X_RAND = np.random.default_rng(1).uniform(-0.02, 0.02, (4, 2))


@pytest.fixture(scope="module")
def solved():
    return solve_interface(A22, X_RAND, np.full(4, A22.pillar_length), 0.95 * VF, FAST)


def test_interpolation_is_exact_at_the_mesh_own_dofs_in_curved_cells(solved):
    # a P2 field read back at its own dofs: exact in every cell, curved or not (with the
    # straight-sided cells' coordinates it was off by 0.012 next to the tip edges)
    d = solved._disc
    v, ok = d.evaluate(solved.S, d.doflocs)
    assert ok.all()
    assert np.max(np.abs(v - solved.S)) < 1e-12
    # and at random points of curved cells: the value of the cell's polynomial at the
    # reference point mapped there (not on the straight cell)
    rng = np.random.default_rng(2)
    cur = np.nonzero(d._curved_cells())[0][:200]
    Xr = rng.uniform(0.05, 0.45, (2, len(cur)))
    x = np.zeros_like(Xr)
    phis = np.array([d.elem.lbasis(Xr, i)[0] for i in range(6)])
    for i in range(6):
        x += d.mesh.doflocs[:, d.mesh.dofs.element_dofs[i, cur]] * phis[i]
    want = np.sum(phis * solved.S[d.edofs[:, cur]], axis=0)
    got, ok = d.evaluate(solved.S, x)
    assert ok.all() and np.max(np.abs(got - want)) < 1e-11


def test_fresh_mesh_cell_data_equal_scikit_fem_basis(solved):
    d = solved._disc
    b = skfem.Basis(d.mesh, d.elem, intorder=d.intorder)
    assert d.N == b.N and np.array_equal(d.edofs, b.element_dofs)
    assert np.allclose(d.dphi, np.array([bf[0].grad for bf in b.basis]), rtol=0, atol=1e-9)
    assert np.allclose(d.dx, b.dx, rtol=1e-12, atol=0)
    assert np.allclose(d.phi, np.array([np.asarray(bf[0]) for bf in b.basis]), rtol=0, atol=1e-14)


def test_warm_start_on_a_new_mesh_at_moved_tips_converges_to_the_cold_solution(solved):
    # every tip moved by about 0.03 D: beyond the mesh following, a new mesh; the old surface
    # read with the tips carried back converges in a few Newton steps (read at the dofs
    # themselves, the start had the old steep layer across the new tip edge and the solve
    # failed with sin(phi) = 1)
    X1 = X_RAND + np.array([0.025, -0.015]) + np.random.default_rng(3).uniform(-0.003, 0.003, X_RAND.shape)
    h = np.full(4, A22.pillar_length)
    try:
        warm = solve_interface(A22, X1, h, 0.9499 * VF, FAST, initial=solved)
    except (NoPinnedSurfaceError, ConvergenceError) as exc:  # pragma: no cover - the regression
        pytest.fail(f"warm start on a new mesh failed: {exc}")
    from elastocap.pillars.interface import FOLLOW_FRACTION
    from elastocap.pillars.mesh import cutoff_radii, pillar_bases
    inner, _ = cutoff_radii(A22, pillar_bases(A22) + X_RAND)
    assert np.any(np.linalg.norm(X1 - X_RAND, axis=1) > FOLLOW_FRACTION * (inner - A22.tip_radius))  # remeshed
    assert warm.newton_iterations <= 5
    cold = solve_interface(A22, X1, h, 0.9499 * VF, FAST, mesh=warm.mesh)
    assert abs(warm.pressure / cold.pressure - 1.0) < 1e-7
    assert np.abs(warm.forces - cold.forces).max() < 1e-7 * np.abs(cold.forces).max()


def test_ring_offsets_batched_over_tips_equal_tip_by_tip():
    # the bisections of all tips' squeezed rays run together (rays with different ring counts
    # J side by side, the powers beyond each ray's J masked): the same radii as one tip at a time
    rng = np.random.default_rng(4)
    radii = [ring_radii(0.075, 16, w, 0.4, g, 0.3) for w, g in zip(rng.uniform(2e-4, 0.02, 6),
                                                                     rng.uniform(1.2, 2.0, 6))]
    assert len({len(r) for r in radii}) > 1  # different J
    caps = [rng.uniform(0.0005, 0.4, 16) for _ in radii]
    many = ring_offsets_many(radii, caps)
    for r, c, m in zip(radii, caps, many):
        assert np.array_equal(ring_offsets_many([r], [c])[0], m)
        assert np.all(np.diff(m, axis=0) > 0)
        np.testing.assert_allclose(m[-1] - m[0], np.minimum(c, r[-1] - r[0]), rtol=1e-12)


def test_own_facet_data_equal_scikit_fem_facet_basis(solved):
    # the tip-circle quadrature without FacetBasis: same hole areas, line elements, normals
    # and boundary gradients (compared through what uses them: sums over each facet's points)
    from elastocap.pillars.interface_fe import _IsoMapping

    d = solved._disc
    m = d.mesh
    facets = np.concatenate([np.asarray(m.boundaries[f"tip{k}"]) for k in range(4)])
    fb = skfem.FacetBasis(m, d.elem, facets=facets, intorder=d.intorder + 1,
                          mapping=_IsoMapping(m, m.elem(), m.bndelem))
    x, nrm, dx, dphi, fed, cells = d._facet_data(facets, d.intorder + 1)
    assert np.array_equal(cells, fb.tind) and np.array_equal(fed, fb.element_dofs)
    np.testing.assert_allclose(dx.sum(axis=1), fb.dx.sum(axis=1), rtol=1e-12)
    np.testing.assert_allclose((nrm * dx).sum(axis=2), (fb.normals * fb.dx).sum(axis=2), rtol=0, atol=1e-14)
    g_fb = np.array([bf[0].grad for bf in fb.basis])
    S = solved.S[fed]  # the surface gradient on the contact line, integrated per facet
    np.testing.assert_allclose(np.einsum("ikfq,if,fq->kf", dphi, S, dx),
                               np.einsum("ikfq,if,fq->kf", g_fb, S, fb.dx), rtol=0, atol=1e-11)
    xq = np.asarray(fb.global_coordinates())
    np.testing.assert_allclose((x * dx).sum(axis=2), (xq * fb.dx).sum(axis=2), rtol=0, atol=1e-14)
