"""The fast paths of the pillar interface solve: the compiled cell loops equal the einsum
formulas they replace, CHOLMOD and SuperLU give the same solution, the SuperLU fallback works
without cvxopt, a warm re-solve agrees with a cold one on the same mesh to the solver
tolerance, and the lattice nearest-tip search equals a KD-tree's where it matters."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

import elastocap.pillars.interface_newton as newton
from elastocap.pillars.interface import (InterfaceSolverSettings, PillarArray, _Discretisation,
                                         flat_volume, solve_interface)
from elastocap.pillars.mesh import cutoff_radii, make_mesh, moved_mesh, nearest_tip, pillar_bases

A22 = PillarArray(2, 2)
VF = flat_volume(A22)
ELL = A22.pillar_length
S_TEST = InterfaceSolverSettings(mesh_size=0.25, ring_segments=8, layer_growth=2.0, layer_first=0.6)
HAVE_CHOLMOD = newton._cvxopt() is not None


def _displaced():
    X = np.zeros((4, 2))
    X[0] = [0.05 * np.cos(0.5), 0.05 * np.sin(0.5)]
    X[3] = [-0.02, 0.03]
    return X


def _einsum_reference(d, S, p):
    """The residual and the Jacobian as einsum chains over the cells (the formulas of the
    weak form, independent of the compiled loops)."""
    g = np.einsum("ikeq,ie->keq", d.dphi, S[d.edofs])
    W2 = 1.0 + np.sum(g * g, axis=0)
    W = np.sqrt(W2)
    loc = np.einsum("ikeq,keq->ie", d.dphi, g * (d.dx / W)[None])
    r = np.zeros(d.N)
    np.add.at(r, d.edofs, loc)
    r = (r - p * d.bvec)[d.free]
    w1, w3 = d.dx / W, d.dx / (W * W2)
    M = np.array([[w1 - g[0] * g[0] * w3, -g[0] * g[1] * w3],
                  [-g[0] * g[1] * w3, w1 - g[1] * g[1] * w3]])
    Kl = np.einsum("iaeq,abeq,jbeq->ije", d.dphi, M, d.dphi)
    data = np.bincount(d._inv, weights=Kl.ravel()[d._keep], minlength=d._nnz)
    return r, data


def test_compiled_loops_equal_the_einsum_formulas():
    X = _displaced()
    d = _Discretisation(A22, X, S_TEST)
    rng = np.random.default_rng(1)
    S = ELL + 0.2 * rng.standard_normal(d.N)  # steep, non-symmetric surface
    r_ref, K_ref = _einsum_reference(d, S, 0.3)
    r = d.residual(S, 0.3)
    K = d.jacobian(S)
    assert np.abs(r - r_ref).max() <= 1e-13 * np.abs(r_ref).max()
    assert np.abs(K.data - K_ref).max() <= 1e-13 * np.abs(K_ref).max()
    assert abs(K - K.T).max() <= 1e-14 * np.abs(K.data).max()  # symmetric, both triangles
    # the round-off floor: sums over absolute values
    gabs = np.einsum("ikeq,ie->keq", np.abs(d.dphi), np.abs(S[d.edofs]))
    loc = np.einsum("ikeq,keq->ie", np.abs(d.dphi), gabs * d.dx[None])
    ra = np.zeros(d.N)
    np.add.at(ra, d.edofs, loc)
    ra = (ra + 0.3 * np.abs(d.bvec))[d.free]
    va = (np.abs(d.bvec) @ np.abs(S) + np.abs(d.hole_area).sum() * ELL
          + 4 * np.pi * A22.tip_radius ** 2 * ELL)
    floor = 4.0 * np.finfo(float).eps * np.sqrt(ra @ ra + va * va)
    assert d.merit_floor(S, 0.3, np.full(4, ELL)) == pytest.approx(floor, rel=1e-12)


@pytest.mark.skipif(not HAVE_CHOLMOD, reason="cvxopt (extra 'fast') not installed")
def test_cholmod_and_superlu_give_the_same_solution():
    X = _displaced()
    m = make_mesh(A22, X, S_TEST)
    ch = solve_interface(A22, X, ELL, 0.95 * VF, replace(S_TEST, linear_solver="cholmod"), mesh=m)
    lu = solve_interface(A22, X, ELL, 0.95 * VF, replace(S_TEST, linear_solver="superlu"), mesh=m)
    assert newton.linear_backend(ch.settings) == "cholmod"
    assert isinstance(ch._disc.lu, newton._Cholesky)
    assert not isinstance(lu._disc.lu, newton._Cholesky)
    assert ch.pressure == pytest.approx(lu.pressure, rel=1e-9)
    np.testing.assert_allclose(ch.forces, lu.forces, atol=1e-9 * np.abs(lu.forces).max())
    np.testing.assert_allclose(ch.S, lu.S, atol=1e-9)


def test_auto_falls_back_to_superlu_without_cvxopt(monkeypatch):
    monkeypatch.setattr(newton, "_cvxopt", lambda: None)
    assert newton.linear_backend(S_TEST) == "superlu"
    X = _displaced()
    sol = solve_interface(A22, X, ELL, 0.95 * VF, S_TEST)
    assert not isinstance(sol._disc.lu, newton._Cholesky)
    assert sol.pressure < 0
    with pytest.raises(ImportError, match="cvxopt"):
        newton.linear_backend(replace(S_TEST, linear_solver="cholmod"))
    with pytest.raises(ValueError, match="linear_solver"):
        InterfaceSolverSettings(linear_solver="umfpack")


def test_warm_resolve_on_a_moved_mesh_agrees_with_a_cold_solve_to_the_tolerance():
    """A dynamics-like sequence: every tip moved, the volume lowered, warm-started twice
    (moved mesh, the previous factor preconditioning CG with the forcing term); the last
    state solved cold on the same mesh agrees to the Newton tolerance."""
    X = _displaced()
    s = S_TEST
    sol = solve_interface(A22, X, ELL, 0.95 * VF, s)
    rng = np.random.default_rng(0)
    cur, Xk, mesh, V = sol, X, sol.mesh, 0.95 * VF
    for _ in range(2):
        D = rng.uniform(-0.003, 0.003, X.shape)
        mesh = moved_mesh(mesh, A22, pillar_bases(A22) + Xk, D)
        Xk, V = Xk + D, V - 2e-4 * VF
        cur = solve_interface(A22, Xk, ELL, V, s, initial=cur, mesh=mesh)
    if HAVE_CHOLMOD and newton.linear_backend(s) == "cholmod":
        # the symbolic analysis of the first solve serves every moved mesh (same pattern)
        assert cur._disc._chol is sol._disc._chol and sol._disc._chol.F is not None
    cold = solve_interface(A22, Xk, ELL, V, s, mesh=mesh)
    assert cur.pressure == pytest.approx(cold.pressure, abs=1e-9)
    np.testing.assert_allclose(cur.forces, cold.forces, atol=1e-9)
    np.testing.assert_allclose(cur.S, cold.S, atol=1e-9)


def test_lattice_nearest_tip_equals_the_kd_tree_inside_every_support():
    a = PillarArray(5, 4)
    rng = np.random.default_rng(3)
    X = rng.uniform(-0.3, 0.3, (a.n_pillars, 2))
    c = pillar_bases(a) + X
    x = rng.uniform(0.0, 1.0, (2, 20000)) * np.array([[a.nx], [a.ny]])
    d, k = nearest_tip(a, c, x)
    d0, k0 = cKDTree(c).query(x.T)
    _, outer = cutoff_radii(a, c)
    inside = d0 < outer[k0]
    assert inside.sum() > 5000
    assert np.array_equal(k[inside], k0[inside]) and np.array_equal(d[inside], d0[inside])
    assert np.all(d[~inside] >= outer[k[~inside]])  # outside: no support claims the point


def test_numpy_fallback_equals_the_compiled_loops():
    """ELASTOCAP_NO_JIT=1 selects the numpy implementations: the same numbers to rounding."""
    from elastocap.pillars import _interface_kernels as kern

    X = _displaced()
    d = _Discretisation(A22, X, S_TEST)
    d.jacobian(np.full(d.N, ELL))  # builds the slot map
    rng = np.random.default_rng(2)
    S = ELL + 0.2 * rng.standard_normal(d.N)
    c, n = kern.COMPILED, kern.NUMPY
    args = (d.dphi, d.dx, d.edofs, S)
    for name, extra in (("jacobian_data", (d._slot, d._nnz)), ("residual_full", (d.N, False)),
                        ("residual_full", (d.N, True)), ("residual_abs_full", (d.N,))):
        a, b = c[name](*args, *extra), n[name](*args, *extra)
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max(), name
    X_, W, dN = d._ref
    gd = np.ascontiguousarray(d.mesh.dofs.element_dofs, dtype=np.int64)
    (p1, w1, ok1), (p2, w2, ok2) = (f(d.mesh.doflocs, gd, dN, W) for f in
                                    (c["iso_geometry"], n["iso_geometry"]))
    assert ok1 and ok2
    assert np.abs(p1 - p2).max() <= 1e-12 * np.abs(p2).max()
    assert np.abs(w1 - w2).max() <= 1e-14 * np.abs(w2).max()
    # and the basis scikit-fem builds on the same mesh
    np.testing.assert_allclose(p1, d.dphi, rtol=0, atol=1e-12 * np.abs(d.dphi).max())
    # the forces/area pass on a steep non-symmetric surface, against the numpy formulas
    F, area = d.forces_and_area(S, 0.3)
    F0, area0 = d.domain_forces_numpy(S, 0.3), d.interface_area_numpy(S)
    assert np.abs(F - F0).max() <= 1e-13 * np.abs(F0).max() and np.abs(F0).max() > 1e-3
    assert area == pytest.approx(area0, rel=1e-13)
    # the lattice nearest-tip loop against the numpy passes (same candidates and arithmetic)
    x = np.random.default_rng(5).uniform(-0.2, 2.2, (2, 5000))
    cen = pillar_bases(A22) + X
    (d1, k1), (d2, k2) = (f(x, cen, 2, 2) for f in (kern.COMPILED["lattice_nearest"],
                                                  kern.NUMPY["lattice_nearest"]))
    assert np.array_equal(k1, k2) and np.array_equal(d1, d2)


@pytest.mark.parametrize("backend", ["cholmod", "superlu"])
def test_chord_warm_solve_reuses_the_factor_and_equals_newton(backend):
    """A warm solve after a small move takes chord steps with the kept factor (no Jacobian,
    no new factorisation) and ends at the solution Newton finds on the same mesh, to the
    Newton tolerance; a chord phase that gives up at once (no step contracts enough) hands
    over to Newton, which refactorises, with the same result."""
    if backend == "cholmod" and not HAVE_CHOLMOD:
        pytest.skip("cvxopt (extra 'fast') not installed")
    s = replace(S_TEST, linear_solver=backend)
    X0 = _displaced()
    base = solve_interface(A22, X0, ELL, 0.95 * VF, s)
    D = np.random.default_rng(4).uniform(-0.002, 0.002, X0.shape)
    X1, V1 = X0 + D, 0.9495 * VF
    m1 = moved_mesh(base.mesh, A22, pillar_bases(A22) + X0, D)
    chord = solve_interface(A22, X1, ELL, V1, s, initial=base, mesh=m1)
    assert chord.chord_steps >= 2 and chord.newton_iterations == 0
    assert chord._disc.lu is base._disc.lu
    if backend == "cholmod":
        assert chord._disc._chol.generation == base._disc._chol.generation  # no factorisation
    newton_only = solve_interface(A22, X1, ELL, V1, replace(s, chord_max_iter=0), initial=base,
                                  mesh=m1)
    assert newton_only.chord_steps == 0 and newton_only.newton_iterations >= 2
    handed = solve_interface(A22, X1, ELL, V1, replace(s, chord_rate=1e-12), initial=base, mesh=m1)
    assert handed.newton_iterations >= 1 and handed._disc.lu is not base._disc.lu
    cold = solve_interface(A22, X1, ELL, V1, s, mesh=m1)
    for sol in (chord, newton_only, handed):
        assert sol.pressure == pytest.approx(cold.pressure, rel=1e-10)
        np.testing.assert_allclose(sol.forces, cold.forces, rtol=0, atol=1e-10)
        np.testing.assert_allclose(sol.S, cold.S, rtol=0, atol=1e-10)


def test_force_jacobian_equals_finite_differences_of_the_solver_on_a_displaced_2x2():
    """dF/dX and dF/dh from one factorisation and one solve per tip coordinate equal central
    differences of the solver's forces (the mesh moved with the tip, warm-started, the
    volume held) on a non-symmetric 2x2: tip 0 and tip 3 displaced, tip 1 lowered.  The
    difference step 1e-5 gives a truncation error ~1e-10 of the forces' scale; the solver's
    round-off floor adds ~1e-9 (measured 3.5e-9 and 5.7e-9 relative on the default preset)."""
    from elastocap.pillars.interface_jacobian import force_jacobian

    X = _displaced()
    h = np.full(4, ELL)
    h[1] -= 0.01
    V = 0.95 * VF
    sol = solve_interface(A22, X, h, V, S_TEST)
    JX, Jh = force_jacobian(sol)
    assert JX.shape == (4, 2, 4, 2) and Jh.shape == (4, 2, 4)
    eps = 1e-5
    FX, Fh = np.zeros_like(JX), np.zeros_like(Jh)
    for j in range(4):
        for b in range(2):
            D = np.zeros((4, 2))
            D[j, b] = eps
            Fs = [solve_interface(A22, X + sg * D, h, V, S_TEST, initial=sol,
                                  mesh=moved_mesh(sol.mesh, A22, pillar_bases(A22) + X, sg * D)).forces
                  for sg in (1.0, -1.0)]
            FX[:, :, j, b] = (Fs[0] - Fs[1]) / (2 * eps)
        Fs = []
        for sg in (1.0, -1.0):
            hh = h.copy()
            hh[j] += sg * eps
            Fs.append(solve_interface(A22, X, hh, V, S_TEST, initial=sol, mesh=sol.mesh).forces)
        Fh[:, :, j] = (Fs[0] - Fs[1]) / (2 * eps)
    assert np.abs(FX).max() > 0.05 and np.abs(Fh).max() > 0.05
    assert np.abs(JX - FX).max() <= 2e-8 * np.abs(FX).max()
    assert np.abs(Jh - Fh).max() <= 2e-8 * np.abs(Fh).max()
    # the factor at the solution is kept: the next warm solve's chord phase starts from it
    assert sol._disc.lu is not None and not sol._disc.lu_stale
    # the SuperLU fallback gives the same Jacobian
    lu = solve_interface(A22, X, h, V, replace(S_TEST, linear_solver="superlu"), mesh=sol.mesh)
    JX2, Jh2 = force_jacobian(lu)
    assert not isinstance(lu._disc.lu, newton._Cholesky)
    assert np.abs(JX2 - JX).max() <= 1e-9 * np.abs(JX).max()
    assert np.abs(Jh2 - Jh).max() <= 1e-9 * np.abs(Jh).max()


def test_force_jacobian_by_lattice_colours_equals_tip_by_tip(monkeypatch):
    """On a 3x3 the partials of the tips of one lattice colour are taken together (their
    moved cells are disjoint): the same Jacobian as tip by tip, to rounding."""
    import elastocap.pillars.interface_jacobian as ij

    a = PillarArray(3, 3)
    X = np.random.default_rng(6).uniform(-0.05, 0.05, (9, 2))
    sol = solve_interface(a, X, a.pillar_length, 0.96 * flat_volume(a), S_TEST)
    assert sorted(len(g) for g in ij._groups(a, 9)) == [1, 2, 2, 4]
    JX, Jh = ij.force_jacobian(sol)
    monkeypatch.setattr(ij, "_groups", lambda array, n: [np.array([k]) for k in range(n)])
    JX1, Jh1 = ij.force_jacobian(sol)
    assert np.abs(JX).max() > 0.05
    assert np.abs(JX - JX1).max() <= 1e-10 * np.abs(JX).max()
    assert np.abs(Jh - Jh1).max() <= 1e-10 * np.abs(Jh).max()
