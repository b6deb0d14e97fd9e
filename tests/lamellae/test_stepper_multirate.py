"""The multirate ROS34PW2 stepper (elastocap/lamellae/multirate.py, ``solver.method=multirate``):
its W-method order, the subset right-hand side against the full one, the locality of the
refinement, drying events applied without a restart, and agreement with BDF on a small drying
array within what the tolerances claim."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from elastocap.lamellae import dynamics as ld
from elastocap.lamellae import meniscus
from elastocap.lamellae import multirate as mr

D, ALPHA, KB = 0.25, np.pi / 6, 13.239187996469552
TOL = meniscus.MeniscusTolerances(root_tol=1e-13)
H = 0.5 * np.pi


def _model(n, eps=0.0):
    return ld.ArrayModel(n=n, d=D, alpha=ALPHA, k_b=KB, eps=eps, tol=TOL)


@pytest.mark.parametrize("w_scale", [1.0, 0.5, 0.0])
def test_ros34pw2_is_third_order_for_any_matrix(w_scale):
    """A W-method: order 3 whether W is the Jacobian, half of it or zero (a nonlinear, mildly
    stiff test problem; fixed steps; the observed order of the global error at t = 1)."""
    lam = -5.0

    def f(t, y):
        return np.array([lam * (y[0] - np.cos(t)) - np.sin(t), -y[1] ** 2 + y[0]])

    def jac(y):
        return np.array([[lam, 0.0], [1.0, -2.0 * y[1]]])

    def solve(nsteps):
        y, t, h = np.array([1.0, 0.5]), 0.0, 1.0 / nsteps
        for _ in range(nsteps):
            W = sp.csc_matrix(w_scale * jac(y))
            lu = splu(sp.csc_matrix(sp.identity(2) - mr.GAMMA * h * W))
            y, _ = mr.ros_step(f, lu, W, t, y, f(t, y), h)
            t += h
        return y

    y = [solve(k) for k in (10, 20, 40, 80)]
    e = [np.max(np.abs(a - b)) for a, b in zip(y[:-1], y[1:])]  # successive differences ~ h^3
    orders = np.log2(np.array(e[:-1]) / np.array(e[1:]))
    assert np.all((orders > 2.7) & (orders < 3.4)), orders


def test_embedded_error_is_second_order():
    """The error estimate h sum (b - b_hat) k shrinks like h^3 (local error of the order-2
    embedded solution)."""
    f = lambda t, y: -y ** 2  # noqa: E731
    errs = []
    for h in (0.1, 0.05):
        W = sp.csc_matrix(np.array([[-2.0]]))
        lu = splu(sp.csc_matrix(sp.identity(1) - mr.GAMMA * h * W))
        _, e = mr.ros_step(f, lu, W, 0.0, np.array([1.0]), f(0.0, np.array([1.0])), h)
        errs.append(abs(e[0]))
    assert 2.7 < np.log2(errs[0] / errs[1]) < 3.3


def test_subset_rhs_matches_the_full_one():
    """The right-hand side of a set of units (wrapping round the periodic array, next to a dry
    cell) equals the full evaluation at those components."""
    n = 10
    er = ld.evaporation_rate(D, ALPHA, 0.92 * D, 20.0, tol=TOL)
    m = _model(n, er.eps)
    rng = np.random.default_rng(3)
    theta = H + 0.02 * rng.standard_normal(n)
    V = 0.9 * D * (1 + 0.02 * rng.standard_normal(n))
    wet = np.ones(n, bool)
    wet[4] = False
    V[4] = 0.0
    rhs = ld._Rhs(m, wet)
    y = np.concatenate([theta, V])
    full = rhs(0.0, y)
    sub = mr.SubsetRhs(rhs)
    for S in (np.array([0, 1, 9]), np.array([3, 4, 5]), np.array([7])):
        got = sub(0.0, S, np.concatenate([y[S], y[n + S]]), lambda t, comps: y[comps])
        np.testing.assert_allclose(got, np.concatenate([full[S], full[n + S]]), rtol=1e-12, atol=1e-14)


def test_refinement_stays_near_the_disturbance():
    """A vertical array at rest with one plate tilted: the refined sets hold a few units around
    it, not the array."""
    n = 60
    m = _model(n)
    theta = np.full(n, H)
    theta[30] += 0.05
    s = ld.IntegratorSettings(method="multirate", rtol=1e-6, atol=1e-9, max_step=1.0, segment_length=50.0,
                              contact_mechanics=False)
    rhs = ld._Rhs(m, np.ones(n, bool))
    st = mr.MultirateStepper(rhs, rhs.jac, 0.0, np.concatenate([theta, np.full(n, 0.9 * D)]), 2.0, s.rtol,
                             s.atol, s.max_step, 0.05)
    while st.status == "running":
        st.step()
    assert st.status == "finished"
    assert st.stats["refined_steps"] > 0
    assert st.stats["refined_units"] / st.stats["refined_steps"] < n / 4


def _drying(method, rtol):
    n = 6
    er = ld.evaporation_rate(D, ALPHA, 0.92 * D, 20.0, tol=TOL)
    m = _model(n, er.eps)
    V0 = np.full(n, 0.92 * D)
    V0[2] *= 0.98
    s = ld.IntegratorSettings(method=method, rtol=rtol, atol=1e-3 * rtol, segment_length=5.0, max_step=1.0)
    return ld.integrate(m, np.full(n, H), V0, 24.0, s, stop_when_dry=2.0)


@pytest.fixture(scope="module")
def reference():
    return _drying("BDF", 1e-10)


@pytest.fixture(scope="module")
def multirate6():
    return _drying("multirate", 1e-6)


def test_multirate_reproduces_bdf_on_a_small_drying_array(reference, multirate6):
    """The new path and the old (BDF at the default rtol) both within their tolerance of a tight
    BDF reference: tilts on the output grid, the dried cells and their drying times.
    Measured: multirate at rtol 1e-6 3.0e-5 rad and 4.9e-5 tau_m; BDF at 1e-6 2.4e-4 and 5.5e-4."""
    ref = reference
    for tr, tol_th, tol_dry in ((multirate6, 1e-4, 2e-4), (_drying("BDF", 1e-6), 1e-3, 2e-3)):
        assert tr.status == ref.status
        k = min(tr.t.size, ref.t.size)
        assert np.max(np.abs(tr.theta[:k] - ref.theta[:k])) < tol_th
        np.testing.assert_array_equal(np.isfinite(tr.dry_time), np.isfinite(ref.dry_time))
        np.testing.assert_allclose(tr.dry_time, ref.dry_time, atol=tol_dry)


def test_multirate_error_shrinks_with_the_tolerance(reference, multirate6):
    """An order-3 method: error ~ tolerance."""
    e = []
    for tr in (multirate6, _drying("multirate", 1e-7)):
        k = min(tr.t.size, reference.t.size)
        e.append(np.max(np.abs(tr.theta[:k] - reference.theta[:k])))
    assert e[1] < 0.3 * e[0], e


def test_drying_events_are_applied_without_a_restart(multirate6):
    assert multirate6.stats["n_dry_events"] > 0
    assert multirate6.stats["n_restarts"] == 0  # BDF restarts at each (tests above: the same answer)


def test_multirate_refuses_a_loose_tolerance():
    with pytest.raises(ValueError, match="method=multirate: rtol must be <= 1e-06"):
        _drying("multirate", 1e-5)


# -- the subset evaluation of the refined levels (right-hand side, Jacobian, banded LU) --------
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_N_SUB = 12


def _random_array(seed, dry):
    """A wet evaporating array of _N_SUB plates near vertical (random tilts and volumes), the cells
    ``dry`` dry, with its right-hand side object."""
    er = ld.evaporation_rate(D, ALPHA, 0.92 * D, 20.0, tol=TOL)
    m = ld.ArrayModel(n=_N_SUB, d=D, alpha=ALPHA, k_b=KB, eps=er.eps, tol=TOL, derivatives="exact")
    rng = np.random.default_rng(seed)
    theta = H + 0.03 * rng.standard_normal(_N_SUB)
    V = 0.9 * D * (1 + 0.05 * rng.standard_normal(_N_SUB))
    wet = np.ones(_N_SUB, bool)
    wet[list(dry)] = False
    V[~wet] = 0.0
    return m, ld._Rhs(m, wet), np.concatenate([theta, V])


_sets = st.lists(st.integers(0, _N_SUB - 1), min_size=1, max_size=_N_SUB - 1, unique=True).map(
    lambda s: np.array(sorted(s)))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 16), S=_sets, dry=st.sets(st.integers(0, _N_SUB - 1), max_size=3))
def test_subset_rhs_equals_the_full_evaluation(seed, S, dry):
    """Any set of units (several clusters, wrapping round, next to dry cells): the subset
    right-hand side equals the full one on its components to round-off."""
    _, rhs, y = _random_array(seed, dry)
    n = _N_SUB
    full = rhs(0.0, y)
    got = mr.SubsetRhs(rhs)(0.0, S, np.concatenate([y[S], y[n + S]]), lambda t, comps: y[comps])
    np.testing.assert_allclose(got, np.concatenate([full[S], full[n + S]]), rtol=1e-13, atol=1e-15)


def _band_rows_dense(band, S, n):
    """Rows of S (stacked ordering) of the periodic band, as a dense (2|S|, 2n) matrix."""
    out = np.zeros((2 * S.size, 2 * n))
    inter = lambda p: p // 2 + n * (p % 2)  # noqa: E731  interleaved -> stacked
    rows = {int(2 * u + k): j + k * S.size for j, u in enumerate(S) for k in (0, 1)}
    for oi, o in enumerate(mr._OFF):
        for c in range(2 * n):
            r = (c + o) % (2 * n)
            if r in rows and band.B[oi, c] != 0:
                out[rows[r], inter(c)] += band.B[oi, c]
    return out


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 16), S=_sets, dry=st.sets(st.integers(0, _N_SUB - 1), max_size=3))
def test_subset_jacobian_equals_the_full_one(seed, S, dry):
    """The refined set's Jacobian rows (exact derivatives on its cells only) equal the rows of
    ArrayModel.jacobian (exact derivatives) to round-off, couplings to the plates outside included."""
    m, rhs, y = _random_array(seed, dry)
    n = _N_SUB
    J = m.jacobian(y[:n], y[n:], rhs.wet).toarray()
    band = mr.SubsetRhs(rhs).band(0.0, S, np.concatenate([y[S], y[n + S]]), lambda t, comps: y[comps])
    want = J[np.concatenate([S, n + S])]
    np.testing.assert_allclose(_band_rows_dense(band, S, n), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    # and the macro Jacobian's band (from the sparse matrix) holds the same rows
    macro = mr._Band(m.jacobian(y[:n], y[n:], rhs.wet), n)
    assert macro.ok
    np.testing.assert_allclose(_band_rows_dense(macro, S, n), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 16), S=_sets, hg=st.floats(1e-3, 10.0))
def test_banded_lu_of_a_set_equals_the_dense_block(seed, S, hg):
    """The banded LU of ``I - hg W_S`` (the set rotated, clusters decoupled) solves and multiplies
    like the dense block of W on S with the couplings between non-neighbouring units removed."""
    m, rhs, y = _random_array(seed, ())
    n = _N_SUB
    W = m.jacobian(y[:n], y[n:], rhs.wet)
    cS = np.concatenate([S, n + S])
    Wd = W.toarray()[np.ix_(cS, cS)]
    u = np.concatenate([S, S])
    adjacent = ((u[:, None] - u[None, :]) % n == 0) | ((u[:, None] - u[None, :]) % n == 1) | (
        (u[None, :] - u[:, None]) % n == 1)
    Wd = np.where(adjacent, Wd, 0.0)
    lu = mr._Band(W, n).local(S, hg)
    x = np.random.default_rng(seed).standard_normal(2 * S.size)
    np.testing.assert_allclose(lu @ x, Wd @ x, rtol=1e-12, atol=1e-12 * np.abs(Wd).max())
    np.testing.assert_allclose(lu.solve(x), np.linalg.solve(np.eye(2 * S.size) - hg * Wd, x), rtol=1e-9, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 16), S=_sets, dry=st.sets(st.integers(0, _N_SUB - 1), max_size=3))
def test_cell_pairs_is_the_subset_of_the_full_cells(seed, S, dry):
    """ArrayModel.cell_pairs (the public subset entry point the multirate stepper uses) on any set
    of cells equals those cells of ArrayModel.cells, and its derivatives those of the backend on
    the whole array, bit for bit (the same kernel on the same numbers)."""
    m, rhs, y = _random_array(seed, dry)
    n = _N_SUB
    th, Ve = y[:n], np.where(rhs.wet, y[n:], 0.0)
    full = m.cells(th, y[n:], rhs.wet)
    sub = m.cell_pairs(th[S], th[(S + 1) % n], Ve[S])
    for f in ("M_left", "M_right", "arc_length", "case"):
        np.testing.assert_array_equal(np.asarray(getattr(sub, f)), np.asarray(getattr(full, f))[S])
    der = m.cell_pairs(th[S], th[(S + 1) % n], Ve[S], derivatives=True)
    ref = m.backend.cell_state_derivatives(th, np.roll(th, -1), Ve, m.d, m.alpha, m.tol, on_touchdown="zero")
    for f in ("dM_left", "dM_right", "darc_length"):
        np.testing.assert_array_equal(np.asarray(getattr(der, f)), np.asarray(getattr(ref, f))[S])


def test_multirate_uses_no_private_model_method():
    """The stepper reaches the model through its public subset entry point, not ``_menisc``."""
    import inspect

    assert "._menisc" not in inspect.getsource(mr)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 16), S=_sets, c=st.integers(0, _N_SUB - 1))
def test_subset_rhs_with_a_contact_equals_the_full_evaluation(seed, S, c):
    """With a contact in the array, any set, touching it (the full fallback) or away from it (the
    subset path), gives the full right-hand side on its components; only the sets touching it
    take the fallback.  (A closed cell is a contact: the same mask decides; its state needs
    touching tips, which a random array does not have.)"""
    from elastocap.lamellae.contact import ContactSet

    m, _, y = _random_array(seed, ())
    n = _N_SUB
    cs = ContactSet(n, D, 1e-3).add(np.array([c]), y[:n])
    rhs = ld._Rhs(m, np.ones(n, bool), cs)
    full = rhs(0.0, y)
    sub = mr.SubsetRhs(rhs)
    got = sub(0.0, S, np.concatenate([y[S], y[n + S]]), lambda t, comps: y[comps])
    np.testing.assert_allclose(got, np.concatenate([full[S], full[n + S]]), rtol=1e-12, atol=1e-14)
    touches = bool(np.isin(c, np.union1d(S, (S - 1) % n)))
    assert sub.full(S) == touches
