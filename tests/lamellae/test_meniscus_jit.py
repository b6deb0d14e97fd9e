"""Tests of elastocap.lamellae.meniscus_jit (numba) against the numpy reference elastocap.lamellae.meniscus.

Every CellState field must agree to ~1e-12 (relative + absolute) and the case codes must be
identical.  The one allowed exception is a state *on* a case boundary, where the two
implementations may legitimately round to different sides (libm vs numpy trigonometric
functions differ by an ulp, and the vectorised reference keeps iterating converged cells
until its whole batch has converged).  That allowance is checked, not assumed: a case
mismatch (or a different error) is accepted only if the *reference itself* produces both
outcomes within ``BOUNDARY_DELTA`` (1e-9) of the input, i.e. the point lies on a boundary to
1e-9.  Random states are essentially never that close to a boundary, so there the
implementations must agree exactly on the cases; the explicit boundary states
(flat, depinning, touchdown volumes) exercise the allowance.

The derivatives (``cell_state_derivatives``, ``plate_moments_jacobian``) are compared on the
same states to 1e-10 relative plus 1e-11 times the cell's largest derivative (see DATOL).

Reference states per case come from tests/lamellae/test_meniscus.py (``draw_state``: an independent
geometric construction) plus explicit states for the cases it does not construct (dry,
flat, the straight-line fallbacks reached with a negative ``case_tol``, touchdown).
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from elastocap.lamellae import _meniscus_kernels as K

from elastocap.lamellae import meniscus as ref

from elastocap.lamellae import meniscus_jit as mj

from elastocap.errors import ConvergenceError, ElastocapError, PhysicalLimitError
from elastocap.lamellae.stability import depinning_volume, touchdown_volume
from test_meniscus import ALPHA, ARC_CASES, D, draw_state, expected_code, params, tilts

ROOT = Path(__file__).resolve().parents[2]
C = ref.CASE_CODES
TOL = ref.MeniscusTolerances()
RTOL = 1e-12
ATOL = 1e-12
BOUNDARY_DELTA = 1e-9
#: tolerances under which the straight-line fallbacks (cases 7, 8) are reached: with a
#: negative case_tol a cell can fail every arc candidate's test (never with case_tol >= 0)
LINE_TOL = ref.MeniscusTolerances(case_tol=-0.01)

#: the numpy fallback was asked for explicitly (numba is a core dependency: without this
#: variable the jit must be in use, see test_numba_backend_is_in_use)
NO_JIT_REQUESTED = os.environ.get("ELASTOCAP_NO_JIT", "") not in ("", "0")
needs_jit = pytest.mark.skipif(NO_JIT_REQUESTED, reason="ELASTOCAP_NO_JIT set: the numpy fallback is in use")


def test_numba_backend_is_in_use():
    # numba is a core dependency: a broken install must fail here, not skip the jit tests
    assert mj.available() != NO_JIT_REQUESTED
    aot_off = os.environ.get("ELASTOCAP_AOT", "").strip().lower() in ("0", "false", "no", "off")
    expected = "numpy" if NO_JIT_REQUESTED else ("jit" if aot_off else "aot")
    # the AOT build must succeed on the machines we test on (CI has a C compiler)
    assert mj.backend() == expected
HYP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


# ------------------------------------------------------------------------------------------
# comparison helpers
# ------------------------------------------------------------------------------------------
def _outcome(fn, *args, **kw):
    """(result, None) or (None, exception) of a call."""
    try:
        return fn(*args, **kw), None
    except (ElastocapError, ValueError) as err:
        return None, err


def _label(result_or_error) -> str:
    """Outcome of a single-cell reference call: its case code, or the error class."""
    res, err = result_or_error
    return type(err).__name__ if err is not None else int(res.case)


def reference_outcomes_near(th1, th2, V, d, alpha, tol, on_touchdown, delta=BOUNDARY_DELTA):
    """Outcomes (case codes / error names) of the reference at the 27 points within delta."""
    found = set()
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            for c in (-1, 0, 1):
                found.add(_label(_outcome(ref.cell_state, th1 + a * delta, th2 + b * delta,
                                          V + c * delta, d, alpha, tol, on_touchdown=on_touchdown)))
    return found


def assert_fields_close(r, j, mask=None, what=""):
    """Every field of CellState j equals that of r (same shape and dtype; to RTOL, ATOL)."""
    for name in ref.CELL_STATE_FIELDS:
        assert isinstance(getattr(j, name), np.ndarray), name
        a, b = np.asarray(getattr(r, name)), np.asarray(getattr(j, name))
        assert a.shape == b.shape, (name, a.shape, b.shape)
        assert a.dtype == b.dtype, (name, a.dtype, b.dtype)
        if mask is not None:
            a, b = a[mask], b[mask]
        if name == "case":
            np.testing.assert_array_equal(b, a, err_msg=what)
        elif name == "radius":
            # r = 1 / curvature: near-flat menisci amplify the curvature's absolute round-off
            # (|dr| = |dk| r^2), so r gets the curvature's absolute tolerance, propagated
            np.testing.assert_array_equal(np.isfinite(b), np.isfinite(a), err_msg=what)
            fin = np.isfinite(a)
            assert np.all(np.abs(b[fin] - a[fin]) <= RTOL * np.abs(a[fin]) + ATOL * (1 + a[fin] ** 2)), what
            np.testing.assert_array_equal(b[~fin], a[~fin], err_msg=what)
        else:
            np.testing.assert_allclose(b, a, rtol=RTOL, atol=ATOL, equal_nan=True,
                                       err_msg=f"{name} {what}")


def compare_cells(th1, th2, V, d, alpha, tol=TOL, on_touchdown="raise", boundary_ok=True):
    """Call both implementations; assert agreement (see the module docstring).

    Returns the number of cells whose case differs (each verified to lie on a boundary).
    """
    r, er = _outcome(ref.cell_state, th1, th2, V, d, alpha, tol, on_touchdown=on_touchdown)
    j, ej = _outcome(mj.cell_state, th1, th2, V, d, alpha, tol, on_touchdown=on_touchdown)
    if er is not None or ej is not None:
        if er is not None and ej is not None and type(er) is type(ej) and str(er) == str(ej):
            return 0
        # different outcomes: only a single cell on a boundary may do that
        assert boundary_ok and np.size(V) == 1 and np.ndim(th1) == 0, (er, ej)
        near = reference_outcomes_near(th1, th2, V, d, alpha, tol, on_touchdown)
        assert {_label((r, er)), _label((j, ej))} <= near, (er, ej, near)
        return 1
    rc, jc = np.asarray(r.case), np.asarray(j.case)
    assert rc.shape == jc.shape
    differ = rc != jc
    if differ.any():
        assert boundary_ok, (rc[differ], jc[differ])
        shape = rc.shape
        bc = [np.broadcast_to(np.asarray(x, float), shape) for x in (th1, th2, V, d, alpha)]
        for idx in zip(*np.nonzero(differ)):
            near = reference_outcomes_near(*(float(x[idx]) for x in bc), tol, on_touchdown)
            assert {int(rc[idx]), int(jc[idx])} <= near, (idx, rc[idx], jc[idx], near)
    assert_fields_close(r, j, ~differ)
    return int(differ.sum())


# ------------------------------------------------------------------------------------------
# explicit states, one per case (each asserted to be in that case by the reference)
# ------------------------------------------------------------------------------------------
def _explicit_states():
    """code -> (theta_left, theta_right, V, d, alpha, tol), all with on_touchdown="zero"."""
    v_td = float(touchdown_volume(D, ALPHA)) * D
    def area(th1, th2):
        return float(K.polygon_area(K.Frame.of(np.array([th1]), np.array([th2])), 1.0, 1.0, D)[0])

    return {
        C["dry"]: (1.5, 1.6, 0.0, D, ALPHA, TOL),
        C["pinned_concave_up"]: (1.5, 1.55, 0.97 * area(1.5, 1.55), D, ALPHA, TOL),
        C["pinned_flat"]: (1.45, 1.62, area(1.45, 1.62), D, ALPHA, TOL),
        C["pinned_concave_down"]: (1.55, 1.6, 1.05 * area(1.55, 1.6), D, ALPHA, TOL),
        C["slid_both"]: (1.48, 1.66, 0.12, D, np.deg2rad(20.0), TOL),
        C["slid_left"]: (1.58, 1.7, 0.18220338983050846, D, ALPHA, TOL),
        C["slid_right"]: (np.pi - 1.7, np.pi - 1.58, 0.18220338983050846, D, ALPHA, TOL),
        C["line_slid_left"]: (1.5039115980455526, 1.2017860723070464, 0.29860562717723166, D, ALPHA,
                              LINE_TOL),
        C["line_slid_right"]: (1.8085149379174574, 1.4370576639128976, 0.3332880386786456, D, ALPHA,
                               LINE_TOL),
        C["touchdown"]: (np.pi / 2, np.pi / 2, 0.999 * v_td, D, ALPHA, TOL),
    }


EXPLICIT = _explicit_states()


#: straight-line fallbacks reached with the default tolerances (wide plates / large alpha; the
#: reference's own sampling, tests/lamellae/test_meniscus.py, covers a narrower range and never meets one)
NATURAL_LINES = {
    C["line_slid_left"]: (2.7773739731050435, 2.02530023272588, 1.647492431192055, 2.928901347911365,
                          1.2551034131938998),
    C["line_slid_right"]: (0.9004829832084633, 2.857212140390715, 0.318392234431378, 1.3290422745462578,
                           0.31679882685176486),
}


@pytest.mark.parametrize("code", sorted(NATURAL_LINES))
def test_line_fallback_with_default_tolerances(code):
    args = NATURAL_LINES[code]
    assert int(ref.cell_state(*args, on_touchdown="zero").case) == code
    assert int(mj.cell_state(*args, on_touchdown="zero").case) == code
    assert compare_cells(*args, TOL, "zero", boundary_ok=False) == 0


def test_explicit_states_cover_every_case():
    assert sorted(EXPLICIT) == sorted(ref.CASES) == list(range(10))
    for code, (th1, th2, V, d, alpha, tol) in EXPLICIT.items():
        assert int(ref.cell_state(th1, th2, V, d, alpha, tol, on_touchdown="zero").case) == code


@needs_jit
@pytest.mark.parametrize("code", sorted(EXPLICIT))
def test_explicit_state_of_each_case_matches(code):
    th1, th2, V, d, alpha, tol = EXPLICIT[code]
    j = mj.cell_state(th1, th2, V, d, alpha, tol, on_touchdown="zero")
    assert int(j.case) == code
    assert compare_cells(th1, th2, V, d, alpha, tol, "zero", boundary_ok=False) == 0


@needs_jit
def test_explicit_states_as_one_batch_with_per_cell_parameters():
    for tol in (TOL, LINE_TOL):
        rows = [v for v in EXPLICIT.values() if v[5] is tol]
        th1, th2, V, d, alpha = (np.array([r[k] for r in rows], float) for k in range(5))
        d = d * np.linspace(1.0, 1.0 + 1e-3, d.size)  # per-cell d (still in the same cases)
        assert compare_cells(th1, th2, V, d, alpha, tol, "zero", boundary_ok=False) == 0


@needs_jit
def test_boundary_states_agree_or_are_on_the_boundary():
    """States exactly at a case switch: flat (V = A), depinning, touchdown, tips in contact."""
    v_dep = float(depinning_volume(D, ALPHA)) * D
    v_td = float(touchdown_volume(D, ALPHA)) * D
    cases = [(np.pi / 2, np.pi / 2, D), (np.pi / 2, np.pi / 2, v_dep), (np.pi / 2, np.pi / 2, v_td)]
    for th1, th2 in ((1.45, 1.62), (1.6, 1.5)):
        f = K.Frame.of(np.array([th1]), np.array([th2]))
        cases.append((th1, th2, float(K.polygon_area(f, 1.0, 1.0, D)[0])))
    for th1, th2, V in cases:
        for eps in (-1e-15, 0.0, 1e-15):
            compare_cells(th1, th2, V * (1 + eps), D, ALPHA, TOL, "zero")


# ------------------------------------------------------------------------------------------
# hypothesis: constructed states of every arc case, and random states of anything
# ------------------------------------------------------------------------------------------
@needs_jit
@pytest.mark.parametrize("case", ARC_CASES)
@HYP
@given(t1=tilts, t2=tilts, p=params)
def test_constructed_states_match(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    code = expected_code(case, beta)
    # the construction keeps a margin of 1e-3 from every boundary: no case may differ
    assert int(mj.cell_state(th1, th2, V, D, ALPHA).case) == code
    assert compare_cells(th1, th2, V, D, ALPHA, boundary_ok=False) == 0


@needs_jit
@HYP
@given(
    th1=st.floats(0.2, np.pi - 0.2),
    th2=st.floats(0.2, np.pi - 0.2),
    vfrac=st.floats(-0.2, 1.5),
    log_d=st.floats(np.log(0.03), np.log(3.0)),
    alpha=st.floats(0.02, 1.55),
    on_touchdown=st.sampled_from(["zero", "raise"]),
)
def test_random_states_match(th1, th2, vfrac, log_d, alpha, on_touchdown):
    """Anything: every case, crossing plates, touchdown, no meniscus; same outcome."""
    d = float(np.exp(log_d))
    A = float(K.polygon_area(K.Frame.of(np.array([th1]), np.array([th2])), 1.0, 1.0, d)[0])
    V = vfrac * max(abs(A), 1e-3)
    compare_cells(th1, th2, V, d, alpha, TOL, on_touchdown)


@needs_jit
@pytest.mark.parametrize("alpha_deg", [5.0, 10.0, 30.0, 60.0])
def test_random_batch_reaches_cases_and_matches(alpha_deg):
    """A fixed random batch (one vectorised reference call): its cases and every field."""
    rng = np.random.default_rng(int(alpha_deg))
    n = 3000
    th1 = rng.uniform(0.8, np.pi - 0.8, n)
    th2 = rng.uniform(0.8, np.pi - 0.8, n)
    f = K.Frame.of(th1, th2)
    keep = ~K.segments_cross(f, D, 0.0) & (K.polygon_area(f, 1.0, 1.0, D) > 0)
    th1, th2 = th1[keep], th2[keep]
    A = K.polygon_area(K.Frame.of(th1, th2), 1.0, 1.0, D)
    V = rng.uniform(-0.1, 1.3, th1.size) * A
    alpha = np.deg2rad(alpha_deg) * rng.uniform(0.9, 1.1, th1.size)  # per-cell alpha
    assert compare_cells(th1, th2, V, D, alpha, TOL, "zero") == 0
    cases = set(np.unique(ref.cell_state(th1, th2, V, D, alpha, on_touchdown="zero").case))
    assert cases >= {C[k] for k in ("dry", "pinned_concave_up", "pinned_concave_down",
                                    "slid_both", "slid_left", "slid_right", "touchdown")}


@needs_jit
def test_line_fallback_batch_matches():
    rng = np.random.default_rng(11)
    n = 3000
    th1 = rng.uniform(1.2, np.pi - 1.2, n)
    th2 = rng.uniform(1.2, np.pi - 1.2, n)
    f = K.Frame.of(th1, th2)
    keep = ~K.segments_cross(f, D, LINE_TOL.case_tol) & (K.polygon_area(f, 1.0, 1.0, D) > 0)
    th1, th2 = th1[keep], th2[keep]
    V = rng.uniform(0.5, 1.2, th1.size) * K.polygon_area(K.Frame.of(th1, th2), 1.0, 1.0, D)
    r = ref.cell_state(th1, th2, V, D, ALPHA, LINE_TOL, on_touchdown="zero")
    assert {C["line_slid_left"], C["line_slid_right"]} <= set(np.unique(r.case))
    assert compare_cells(th1, th2, V, D, ALPHA, LINE_TOL, "zero") == 0


@needs_jit
def test_broadcasting_shapes_and_scalars():
    V = np.linspace(0.1, 0.3, 5)[:, None]
    alpha = np.deg2rad([5.0, 10.0, 20.0])[None, :]
    assert compare_cells(np.pi / 2, 1.55, V, D, alpha, boundary_ok=False) == 0
    s = mj.cell_state(np.pi / 2, 1.55, V, D, alpha)
    assert s.M_left.shape == (5, 3) and s.case.dtype == np.int64
    s = mj.cell_state(np.pi / 2, np.pi / 2, 0.2, D, ALPHA)
    assert s.case.shape == () and isinstance(s.M_left, np.ndarray)
    theta = 0.5 * np.pi + 0.01 * np.arange(12).reshape(3, 4)
    assert compare_cells(theta, np.roll(theta, -1, axis=-1), np.full((3, 4), 0.9 * D), D, ALPHA) == 0


# ------------------------------------------------------------------------------------------
# periodic arrays
# ------------------------------------------------------------------------------------------
def _periodic_case(seed, N, per_cell=False):
    rng = np.random.default_rng(seed)
    theta = 0.5 * np.pi + 0.03 * rng.standard_normal(N)
    V = D * rng.uniform(0.2, 1.15, N)
    k = max(1, N // 8)
    V[rng.choice(N, k, replace=False)] = 0.0  # dry
    V[rng.choice(N, k, replace=False)] = -0.01  # "dry" by a negative volume
    V[rng.choice(N, k, replace=False)] = 0.02 * D  # touchdown
    d = D * rng.uniform(0.95, 1.05, N) if per_cell else D
    alpha = ALPHA * rng.uniform(0.8, 1.2, N) if per_cell else ALPHA
    return theta, V, d, alpha


def compare_plate_moments(theta, V, d, alpha, tol=TOL, on_touchdown="zero"):
    r, er = _outcome(ref.plate_moments, theta, V, d, alpha, tol, on_touchdown=on_touchdown)
    j, ej = _outcome(mj.plate_moments, theta, V, d, alpha, tol, on_touchdown=on_touchdown)
    if er is not None or ej is not None:
        assert type(er) is type(ej) and str(er) == str(ej), (er, ej)
        return None
    (M0, c0), (M1, c1) = r, j
    assert M1.shape == M0.shape and M1.dtype == M0.dtype
    np.testing.assert_array_equal(c1.case, c0.case)
    np.testing.assert_allclose(M1, M0, rtol=RTOL, atol=ATOL)
    assert_fields_close(c0, c1)
    return c0


@needs_jit
@pytest.mark.parametrize("N", [2, 3, 7, 100, 1000])
@pytest.mark.parametrize("per_cell", [False, True])
def test_plate_moments_periodic_with_dry_and_touchdown(N, per_cell):
    theta, V, d, alpha = _periodic_case(N, N, per_cell)
    cells = compare_plate_moments(theta, V, d, alpha)
    assert C["dry"] in cells.case and C["touchdown"] in cells.case
    if N >= 100:
        assert {C["pinned_concave_up"], C["slid_both"]} <= set(cells.case)


@needs_jit
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(2, 40), spread=st.floats(0.0, 0.15))
def test_plate_moments_hypothesis(seed, N, spread):
    rng = np.random.default_rng(seed)
    theta = 0.5 * np.pi + spread * rng.standard_normal(N)
    V = D * rng.uniform(-0.1, 1.2, N)
    compare_plate_moments(theta, V, D, ALPHA)  # errors (crossing plates...) must match too


@needs_jit
def test_array_model_backend():
    from elastocap.lamellae.dynamics import ArrayModel

    theta, V, _, _ = _periodic_case(5, 16)
    wet = V > 0.03 * D
    m_np = ArrayModel(16, D, ALPHA, k_b=3.0, eps=0.1)
    m_jit = ArrayModel(16, D, ALPHA, k_b=3.0, eps=0.1, backend=mj)
    (a0, b0, _), (a1, b1, _) = m_np.rates(theta, V, wet), m_jit.rates(theta, V, wet)
    np.testing.assert_allclose(a1, a0, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(b1, b0, rtol=RTOL, atol=ATOL)
    J0, J1 = m_np.jacobian(theta, V, wet), m_jit.jacobian(theta, V, wet)
    np.testing.assert_allclose(J1.toarray(), J0.toarray(), rtol=1e-10, atol=1e-10)
    assert m_jit.energy(theta, V, wet) == pytest.approx(m_np.energy(theta, V, wet), rel=1e-13)


def test_api_objects_are_shared_and_derivatives_jitted():
    assert mj.CASES is ref.CASES and mj.MeniscusTolerances is ref.MeniscusTolerances
    assert mj.CellState is ref.CellState and mj.CellDerivatives is ref.CellDerivatives
    if mj.available():
        assert mj.cell_state_derivatives is not ref.cell_state_derivatives
        assert mj.plate_moments_jacobian is not ref.plate_moments_jacobian
    else:
        assert mj.cell_state_derivatives is ref.cell_state_derivatives
        assert mj.plate_moments_jacobian is ref.plate_moments_jacobian


# ------------------------------------------------------------------------------------------
# derivatives (complex step) against meniscus.cell_state_derivatives
# ------------------------------------------------------------------------------------------
#: derivatives agree to DRTOL relative plus DATOL times (1 + the largest of the cell's nine
#: derivatives): a small derivative can be the difference of terms of the size of the others.
#: DATOL is 1e-11, not 1e-12, because the reference does not reproduce itself better: at a
#: nearly flat pinned cell (beta ~ 4e-4, alpha = 5 deg, in the random batch below) its d arc/dV
#: (-6.1e-4; Im(beta / sin beta) loses ~1/beta^2 to cancellation) differs by 2.3e-12 between
#: the cell alone and the cell in its batch (the batch iterates the root further).
DRTOL = 1e-10
DATOL = 1e-11
DER_FIELDS = ("dM_left", "dM_right", "darc_length")


def assert_derivatives_close(r, j, mask=None, what=""):
    """CellDerivatives j equals r: state as assert_fields_close, derivatives to DRTOL/DATOL."""
    assert isinstance(j, ref.CellDerivatives)
    assert_fields_close(r.state, j.state, mask, what)
    shape = np.shape(r.state.case) + (3,)
    for name in DER_FIELDS:
        a, b = getattr(r, name), getattr(j, name)
        assert isinstance(b, np.ndarray) and b.dtype == a.dtype == np.float64, name
        assert a.shape == b.shape == shape, (name, a.shape, b.shape)
    a = np.stack([getattr(r, name) for name in DER_FIELDS], axis=-2)  # shape + (3, 3)
    b = np.stack([getattr(j, name) for name in DER_FIELDS], axis=-2)
    if mask is not None:
        a, b = a[mask], b[mask]
    assert np.all(np.isfinite(b)), what
    scale = 1.0 + np.max(np.abs(a), axis=(-2, -1), keepdims=True)
    bad = np.abs(b - a) > DRTOL * np.abs(a) + DATOL * scale
    assert not bad.any(), (what, a[bad], b[bad])


def compare_derivatives(th1, th2, V, d, alpha, tol=TOL, on_touchdown="raise", boundary_ok=True):
    """Both cell_state_derivatives; same errors, same cases (or on a boundary, as
    compare_cells), same state and derivatives on the cells of equal case.  Returns the
    reference result (None on an error)."""
    r, er = _outcome(ref.cell_state_derivatives, th1, th2, V, d, alpha, tol, on_touchdown=on_touchdown)
    j, ej = _outcome(mj.cell_state_derivatives, th1, th2, V, d, alpha, tol, on_touchdown=on_touchdown)
    if er is not None or ej is not None:
        if er is not None and ej is not None and type(er) is type(ej) and str(er) == str(ej):
            return None
        # only a single cell on a boundary may differ (see compare_cells)
        assert boundary_ok and np.size(V) == 1 and np.ndim(th1) == 0, (er, ej)
        rs = None if r is None else r.state
        js = None if j is None else j.state
        near = reference_outcomes_near(th1, th2, V, d, alpha, tol, on_touchdown)
        assert {_label((rs, er)), _label((js, ej))} <= near, (er, ej, near)
        return None
    differ = np.asarray(r.state.case) != np.asarray(j.state.case)
    if differ.any():
        assert boundary_ok, (r.state.case[differ], j.state.case[differ])
        shape = differ.shape
        bc = [np.broadcast_to(np.asarray(x, float), shape) for x in (th1, th2, V, d, alpha)]
        for idx in zip(*np.nonzero(differ)):
            near = reference_outcomes_near(*(float(x[idx]) for x in bc), tol, on_touchdown)
            rc, jc = int(r.state.case[idx]), int(j.state.case[idx])
            assert {rc, jc} <= near, (idx, rc, jc, near)
    assert_derivatives_close(r, j, ~differ)
    return r


@needs_jit
@pytest.mark.parametrize("code", sorted(EXPLICIT))
def test_explicit_state_derivatives_match(code):
    th1, th2, V, d, alpha, tol = EXPLICIT[code]
    r = compare_derivatives(th1, th2, V, d, alpha, tol, "zero", boundary_ok=False)
    assert int(r.state.case) == code
    if code in (C["dry"], C["touchdown"]):
        j = mj.cell_state_derivatives(th1, th2, V, d, alpha, tol, on_touchdown="zero")
        for name in DER_FIELDS:
            np.testing.assert_array_equal(getattr(j, name), np.zeros(3))
    else:  # the derivatives are not trivially zero
        assert np.abs(r.dM_left).max() > 0.1 and np.abs(r.darc_length).max() > 0.1


@needs_jit
@pytest.mark.parametrize("code", sorted(NATURAL_LINES))
def test_line_fallback_derivatives_with_default_tolerances(code):
    r = compare_derivatives(*NATURAL_LINES[code], TOL, "zero", boundary_ok=False)
    assert int(r.state.case) == code


@needs_jit
def test_explicit_state_derivatives_as_one_batch():
    for tol in (TOL, LINE_TOL):
        rows = [v for v in EXPLICIT.values() if v[5] is tol]
        th1, th2, V, d, alpha = (np.array([r[k] for r in rows], float) for k in range(5))
        d = d * np.linspace(1.0, 1.0 + 1e-3, d.size)  # per-cell d
        compare_derivatives(th1, th2, V, d, alpha, tol, "zero", boundary_ok=False)
    # broadcast shapes: shape + (3,)
    V = np.linspace(0.1, 0.3, 5)[:, None]
    alpha = np.deg2rad([5.0, 10.0, 20.0])[None, :]
    r = compare_derivatives(np.pi / 2, 1.55, V, D, alpha, boundary_ok=False)
    assert r.dM_left.shape == (5, 3, 3)
    j = mj.cell_state_derivatives(np.pi / 2, np.pi / 2, 0.2, D, ALPHA)
    assert j.state.case.shape == () and j.dM_right.shape == (3,)


@needs_jit
@pytest.mark.parametrize("case", ARC_CASES)
@HYP
@given(t1=tilts, t2=tilts, p=params)
def test_constructed_state_derivatives_match(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    r = compare_derivatives(th1, th2, V, D, ALPHA, boundary_ok=False)
    assert int(r.state.case) == expected_code(case, beta)


@needs_jit
@HYP
@given(
    th1=st.floats(0.2, np.pi - 0.2),
    th2=st.floats(0.2, np.pi - 0.2),
    vfrac=st.floats(-0.2, 1.5),
    log_d=st.floats(np.log(0.03), np.log(3.0)),
    alpha=st.floats(0.02, 1.55),
    on_touchdown=st.sampled_from(["zero", "raise"]),
)
def test_random_state_derivatives_match(th1, th2, vfrac, log_d, alpha, on_touchdown):
    d = float(np.exp(log_d))
    A = float(K.polygon_area(K.Frame.of(np.array([th1]), np.array([th2])), 1.0, 1.0, d)[0])
    compare_derivatives(th1, th2, vfrac * max(abs(A), 1e-3), d, alpha, TOL, on_touchdown)


@needs_jit
@pytest.mark.parametrize("alpha_deg", [5.0, 10.0, 30.0, 60.0])
def test_random_batch_derivatives_match(alpha_deg):
    rng = np.random.default_rng(int(alpha_deg))
    n = 3000
    th1 = rng.uniform(0.8, np.pi - 0.8, n)
    th2 = rng.uniform(0.8, np.pi - 0.8, n)
    f = K.Frame.of(th1, th2)
    keep = ~K.segments_cross(f, D, 0.0) & (K.polygon_area(f, 1.0, 1.0, D) > 0)
    th1, th2 = th1[keep], th2[keep]
    A = K.polygon_area(K.Frame.of(th1, th2), 1.0, 1.0, D)
    V = rng.uniform(-0.1, 1.3, th1.size) * A
    alpha = np.deg2rad(alpha_deg) * rng.uniform(0.9, 1.1, th1.size)
    r = compare_derivatives(th1, th2, V, D, alpha, TOL, "zero")
    assert set(np.unique(r.state.case)) >= {C[k] for k in (
        "dry", "pinned_concave_up", "pinned_concave_down", "slid_both", "slid_left", "slid_right",
        "touchdown")}


@needs_jit
def test_line_fallback_batch_derivatives_match():
    rng = np.random.default_rng(11)
    n = 3000
    th1 = rng.uniform(1.2, np.pi - 1.2, n)
    th2 = rng.uniform(1.2, np.pi - 1.2, n)
    f = K.Frame.of(th1, th2)
    keep = ~K.segments_cross(f, D, LINE_TOL.case_tol) & (K.polygon_area(f, 1.0, 1.0, D) > 0)
    th1, th2 = th1[keep], th2[keep]
    V = rng.uniform(0.5, 1.2, th1.size) * K.polygon_area(K.Frame.of(th1, th2), 1.0, 1.0, D)
    r = compare_derivatives(th1, th2, V, D, ALPHA, LINE_TOL, "zero")
    assert {C["line_slid_left"], C["line_slid_right"]} <= set(np.unique(r.state.case))


@needs_jit
def test_derivatives_with_another_complex_step_and_tolerances():
    th1, th2, V, d, alpha, _ = EXPLICIT[C["slid_left"]]
    for tol in (ref.MeniscusTolerances(complex_step=1e-25), ref.MeniscusTolerances(series_cutoff=0.1)):
        compare_derivatives(th1, th2, V, d, alpha, tol, boundary_ok=False)


def compare_jacobians(theta, V, d, alpha, tol=TOL, on_touchdown="zero"):
    r, er = _outcome(ref.plate_moments_jacobian, theta, V, d, alpha, tol, on_touchdown=on_touchdown)
    j, ej = _outcome(mj.plate_moments_jacobian, theta, V, d, alpha, tol, on_touchdown=on_touchdown)
    if er is not None or ej is not None:
        assert type(er) is type(ej) and str(er) == str(ej), (er, ej)
        return False
    for A0, A1 in zip(r, j):
        assert A1.format == A0.format == "csr" and A1.shape == A0.shape
        a0, a1 = A0.toarray(), A1.toarray()
        scale = 1.0 + np.abs(a0).max()
        assert np.all(np.abs(a1 - a0) <= DRTOL * np.abs(a0) + DATOL * scale)
    return True


@needs_jit
@pytest.mark.parametrize("N", [2, 3, 7, 100, 1000])
@pytest.mark.parametrize("per_cell", [False, True])
def test_derivatives_periodic_with_dry_and_touchdown(N, per_cell):
    theta, V, d, alpha = _periodic_case(N, N, per_cell)
    r = compare_derivatives(theta, np.roll(theta, -1), V, d, alpha, TOL, "zero", boundary_ok=False)
    assert C["dry"] in r.state.case and C["touchdown"] in r.state.case
    assert compare_jacobians(theta, V, d, alpha)


@needs_jit
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(2, 40), spread=st.floats(0.0, 0.15))
def test_jacobian_hypothesis(seed, N, spread):
    rng = np.random.default_rng(seed)
    theta = 0.5 * np.pi + spread * rng.standard_normal(N)
    V = D * rng.uniform(-0.1, 1.2, N)
    compare_jacobians(theta, V, D, ALPHA)  # errors (crossing plates...) must match too


@needs_jit
def test_derivative_errors():
    """cell_state_derivatives / plate_moments_jacobian raise what the reference raises."""
    v_td = float(touchdown_volume(D, ALPHA)) * D
    for fn in ("cell_state_derivatives",):
        msg = assert_same_error(fn, np.array([1.4, np.pi / 2]), np.array([1.75, np.pi / 2]), 0.2,
                                D, ALPHA, expected=PhysicalLimitError)
        assert "interpenetrate" in msg
        msg = assert_same_error(fn, np.pi / 2, np.pi / 2, np.array([0.2, v_td * 0.999]), D, ALPHA,
                                expected=PhysicalLimitError)
        assert "substrate" in msg and "cell(s) 1" in msg
        assert_same_error(fn, 2.6563713602380243, 2.772263137172496, 0.007526601070109182, 3.0,
                          ALPHA, on_touchdown="zero", expected=PhysicalLimitError)
        assert_same_error(fn, np.pi / 2, np.pi / 2, np.array([0.5 * D, 1.05 * D]), D, ALPHA,
                          ref.MeniscusTolerances(max_iter=1), expected=ConvergenceError)
        msg = assert_same_error(fn, np.array([1.58, np.pi / 2, np.pi - 1.7]),
                                np.array([1.7, np.pi / 2, np.pi - 1.58]),
                                np.array([0.18220338983050846, 0.5 * D, 0.18220338983050846]), D,
                                ALPHA, ref.MeniscusTolerances(max_iter=3), expected=ConvergenceError)
        assert "one-side-slid" in msg and "cell(s) 0, 2" in msg
        assert_same_error(fn, np.nan, np.pi / 2, 0.2, D, ALPHA, expected=ValueError)
        assert_same_error(fn, np.pi / 2, np.pi / 2, 0.2, D, -1e-9, expected=ValueError)
        assert_same_error(fn, np.pi / 2, np.pi / 2, 0.2, D, ALPHA, on_touchdown="x", expected=ValueError)
    theta = np.where(np.arange(40) % 2 == 0, 1.3, 1.85)
    msg = assert_same_error("plate_moments_jacobian", theta, np.full(40, 0.2), D, ALPHA,
                            expected=PhysicalLimitError)
    assert "more" in msg
    theta, V, _, _ = _periodic_case(3, 20)
    assert_same_error("plate_moments_jacobian", theta, V, D, ALPHA, on_touchdown="raise",
                      expected=PhysicalLimitError)
    for args, kw in (((np.full(3, 1.5), np.full(4, 0.2), D, ALPHA), {}),
                     ((np.full(1, 1.5), np.full(1, 0.2), D, ALPHA), {}),
                     ((np.array([1.5, np.nan, 1.6]), np.full(3, 0.2), D, ALPHA), {}),
                     ((np.full(3, 1.5), np.full(3, 0.2), D, np.pi / 2), {}),
                     ((np.full(3, 1.5), np.full(3, 0.2), D, ALPHA), {"on_touchdown": "warn"})):
        assert_same_error("plate_moments_jacobian", *args, expected=ValueError, **kw)


# ------------------------------------------------------------------------------------------
# errors: same class, same message
# ------------------------------------------------------------------------------------------
def assert_same_error(fn_name, *args, expected=None, **kw):
    _, er = _outcome(getattr(ref, fn_name), *args, **kw)
    _, ej = _outcome(getattr(mj, fn_name), *args, **kw)
    assert er is not None and ej is not None, (er, ej)
    assert type(ej) is type(er), (er, ej)
    assert str(ej) == str(er)
    if expected is not None:
        assert isinstance(er, expected)
    return str(er)


@needs_jit
def test_crossing_plates_error():
    msg = assert_same_error("cell_state", np.array([1.4, np.pi / 2]), np.array([1.75, np.pi / 2]), 0.2,
                            D, ALPHA, expected=PhysicalLimitError)
    assert "interpenetrate" in msg and "cell(s) 0" in msg
    # many crossing cells: the "and N more" tail; plate_moments labels
    theta = np.where(np.arange(40) % 2 == 0, 1.3, 1.85)
    msg = assert_same_error("plate_moments", theta, np.full(40, 0.2), D, ALPHA, expected=PhysicalLimitError)
    assert "more" in msg
    # crossing takes precedence over every other error of other cells
    assert_same_error("cell_state", np.array([1.4, np.pi / 2]), np.array([1.75, np.pi / 2]),
                      np.array([0.2, 1.05 * D]), D, ALPHA, ref.MeniscusTolerances(max_iter=1),
                      expected=PhysicalLimitError)


@needs_jit
def test_touchdown_error_with_raise_and_case_with_zero():
    v_td = float(touchdown_volume(D, ALPHA)) * D
    msg = assert_same_error("cell_state", np.pi / 2, np.pi / 2, np.array([0.2, v_td * 0.999]), D, ALPHA,
                            expected=PhysicalLimitError)
    assert "substrate" in msg and "cell(s) 1" in msg
    theta, V, _, _ = _periodic_case(3, 20)
    assert_same_error("plate_moments", theta, V, D, ALPHA, on_touchdown="raise", expected=PhysicalLimitError)
    compare_plate_moments(theta, V, D, ALPHA, on_touchdown="zero")


@needs_jit
def test_no_meniscus_error():
    args = (2.6563713602380243, 2.772263137172496, 0.007526601070109182, 3.0, ALPHA)
    msg = assert_same_error("cell_state", *args, on_touchdown="zero", expected=PhysicalLimitError)
    assert "contact-line rule" in msg


@needs_jit
def test_non_convergence_errors():
    tol1 = ref.MeniscusTolerances(max_iter=1)
    msg = assert_same_error("cell_state", np.pi / 2, np.pi / 2, np.array([0.5 * D, 1.05 * D]), D, ALPHA, tol1,
                            expected=ConvergenceError)
    assert "pinned" in msg and "cell(s) 1" in msg
    # the one-side-slid solve (left and mirrored right cells) with too few iterations
    tol3 = ref.MeniscusTolerances(max_iter=3)
    th1 = np.array([1.58, np.pi / 2, np.pi - 1.7])
    th2 = np.array([1.7, np.pi / 2, np.pi - 1.58])
    V = np.array([0.18220338983050846, 0.5 * D, 0.18220338983050846])
    msg = assert_same_error("cell_state", th1, th2, V, D, ALPHA, tol3, expected=ConvergenceError)
    assert "one-side-slid" in msg and "cell(s) 0, 2" in msg


@pytest.mark.parametrize("args, kw", [
    ((np.nan, np.pi / 2, 0.2, D, ALPHA), {}),
    ((np.pi / 2, np.inf, 0.2, D, ALPHA), {}),
    ((np.pi / 2, np.pi / 2, np.nan, D, ALPHA), {}),
    ((np.pi / 2, np.pi / 2, 0.2, np.nan, ALPHA), {}),
    ((np.pi / 2, np.pi / 2, 0.2, -D, ALPHA), {}),
    ((np.pi / 2, np.pi / 2, 0.2, D, -1e-9), {}),
    ((np.pi / 2, np.pi / 2, 0.2, D, np.array([ALPHA, 2.0])), {}),
    ((np.pi / 2, np.pi / 2, 0.2, D, ALPHA), {"on_touchdown": "ignore"}),
])
def test_bad_input_cell_state(args, kw):
    assert_same_error("cell_state", *args, expected=ValueError, **kw)


@pytest.mark.parametrize("theta, V, d, alpha, kw", [
    (np.array([1.5, np.nan, 1.6]), np.full(3, 0.2), D, ALPHA, {}),
    (np.full(3, 1.5), np.array([0.2, np.inf, 0.2]), D, ALPHA, {}),
    (np.full(3, 1.5), np.full(4, 0.2), D, ALPHA, {}),
    (np.full(1, 1.5), np.full(1, 0.2), D, ALPHA, {}),
    (np.full((2, 3), 1.5), np.full((2, 3), 0.2), D, ALPHA, {}),
    (np.full(3, 1.5), np.full(3, 0.2), 0.0, ALPHA, {}),
    (np.full(3, 1.5), np.full(3, 0.2), np.array([D, np.nan, D]), ALPHA, {}),
    (np.full(3, 1.5), np.full(3, 0.2), D, np.pi / 2, {}),
    (np.full(3, 1.5), np.full(3, 0.2), D, ALPHA, {"on_touchdown": "warn"}),
])
def test_bad_input_plate_moments(theta, V, d, alpha, kw):
    assert_same_error("plate_moments", theta, V, d, alpha, expected=ValueError, **kw)


# ------------------------------------------------------------------------------------------
# fallback to numpy
# ------------------------------------------------------------------------------------------
@pytest.fixture
def reload_meniscus_jit(monkeypatch):
    """Reload elastocap.lamellae.meniscus_jit under a patched environment; restore it afterwards."""
    original = os.environ.get("ELASTOCAP_NO_JIT")
    yield lambda: importlib.reload(mj)
    if original is None:
        monkeypatch.delenv("ELASTOCAP_NO_JIT", raising=False)
    else:
        monkeypatch.setenv("ELASTOCAP_NO_JIT", original)
    importlib.reload(mj)


def test_env_var_disables_jit(monkeypatch, reload_meniscus_jit):
    monkeypatch.setenv("ELASTOCAP_NO_JIT", "1")
    mod = reload_meniscus_jit()
    assert not mod.available()
    for name in ("plate_moments", "cell_state", "cell_state_derivatives", "plate_moments_jacobian"):
        assert getattr(mod, name) is getattr(ref, name)
    theta, V, _, _ = _periodic_case(1, 8)
    M0, _ = ref.plate_moments(theta, V, D, ALPHA, on_touchdown="zero")
    M1, _ = mod.plate_moments(theta, V, D, ALPHA, on_touchdown="zero")
    np.testing.assert_array_equal(M1, M0)


def test_env_var_zero_keeps_jit(monkeypatch, reload_meniscus_jit):
    monkeypatch.setenv("ELASTOCAP_NO_JIT", "0")
    mod = reload_meniscus_jit()
    assert mod.available()
    assert mod.plate_moments is not ref.plate_moments


def _run_python(code, **env):
    e = dict(os.environ)
    e.pop("ELASTOCAP_NO_JIT", None)
    e.update(env)
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, env=e,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


_PROBE = """
    import json, sys, warnings
    {prelude}
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        import elastocap.lamellae.meniscus_jit as mj
        import elastocap.lamellae.meniscus as ref
        import numpy as np
        M, cells = mj.plate_moments(np.full(4, np.pi / 2), np.full(4, 0.2), 0.25, 0.17)
        M0, _ = ref.plate_moments(np.full(4, np.pi / 2), np.full(4, 0.2), 0.25, 0.17)
    mine = [str(x.message) for x in w if "meniscus_jit" in str(x.message)]
    print(json.dumps({{"available": mj.available(), "warnings": mine,
                      "same": bool(np.array_equal(M, M0)), "is_ref": mj.plate_moments is ref.plate_moments}}))
"""


def test_missing_numba_falls_back_with_one_warning():
    # without the AOT module (ELASTOCAP_AOT=0) the kernels need numba
    res = _run_python(_PROBE.format(prelude="sys.modules['numba'] = None  # import numba -> ImportError"),
                      ELASTOCAP_AOT="0")
    assert res["available"] is False and res["is_ref"] is True and res["same"] is True
    assert len(res["warnings"]) == 1 and "numba" in res["warnings"][0]


@needs_jit
def test_aot_module_runs_without_numba():
    # the point of the AOT module: a run loads the compiled kernels without importing numba
    assert mj.backend() == "aot" or os.environ.get("ELASTOCAP_AOT") is not None
    prelude = "sys.modules['numba'] = None  # import numba -> ImportError"
    res = _run_python(_PROBE.format(prelude=prelude).replace(
        '"is_ref": mj.plate_moments is ref.plate_moments',
        '"is_ref": mj.plate_moments is ref.plate_moments, "backend": mj.backend()'))
    assert res == {"available": True, "warnings": [], "same": True, "is_ref": False, "backend": "aot"}


_FALLBACK_PROBE = """
import json, sys, warnings
{prelude}
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    import elastocap.lamellae.meniscus_jit as mj
    import elastocap.lamellae.meniscus as ref
    import numpy as np
    th = np.pi / 2 + 0.01 * np.sin(np.arange(8.0))
    M, _ = mj.plate_moments(th, np.full(8, 0.2), 0.25, 0.17)
    M0, _ = ref.plate_moments(th, np.full(8, 0.2), 0.25, 0.17)
print(json.dumps({{"backend": mj.backend(), "gil_free": mj.releases_gil(),
                  "warnings": [str(x.message) for x in w if "ahead-of-time" in str(x.message)],
                  "close": bool(np.allclose(M, M0, rtol=1e-12, atol=1e-13)),
                  "failed": sorted(p.name for p in __import__("pathlib").Path({cache!r}).glob("*.failed"))}}))
"""

_BROKEN_BUILD = """
from elastocap.lamellae import _meniscus_aot
def _broken(directory=None):
    raise RuntimeError("simulated: no C compiler")
_meniscus_aot.build = _broken
"""


@needs_jit
def test_fallback_paths_in_fresh_processes(tmp_path):
    """The CI job of issue 12: the JIT fallback as a user meets it, in fresh processes.

    ELASTOCAP_AOT=0 uses numba's JIT kernels; a failed AOT build (simulated) warns once, records
    the failure, falls back to the JIT kernels, and the next process neither retries nor warns."""
    cache = str(tmp_path / "cache")
    off = _run_python(_FALLBACK_PROBE.format(prelude="", cache=cache), ELASTOCAP_AOT="0",
                      ELASTOCAP_CACHE_DIR=cache)
    assert off == {"backend": "jit", "gil_free": True, "warnings": [], "close": True, "failed": []}
    first = _run_python(_FALLBACK_PROBE.format(prelude=_BROKEN_BUILD, cache=cache), ELASTOCAP_CACHE_DIR=cache)
    assert first["backend"] == "jit" and first["close"] and len(first["failed"]) == 1
    assert len(first["warnings"]) == 1 and "simulated: no C compiler" in first["warnings"][0]
    again = _run_python(_FALLBACK_PROBE.format(prelude=_BROKEN_BUILD, cache=cache), ELASTOCAP_CACHE_DIR=cache)
    assert again["backend"] == "jit" and again["warnings"] == [] and again["failed"] == first["failed"]


def test_env_var_in_a_fresh_process():
    res = _run_python(_PROBE.format(prelude=""), ELASTOCAP_NO_JIT="1")
    assert res == {"available": False, "warnings": [], "same": True, "is_ref": True}


# ------------------------------------------------------------------------------------------
# the ahead-of-time compiled kernels (elastocap.lamellae._meniscus_aot)
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def kernel_backends():
    """{"aot": namespace, "jit": module}: both compiled forms of the same kernels."""
    from elastocap.lamellae import _meniscus_aot, _meniscus_jit


    mod = _meniscus_aot.load()
    if mod is None:
        mod = _meniscus_aot._import(_meniscus_aot.build())
    return {"aot": _meniscus_aot._namespace(mod), "jit": _meniscus_jit}


def _run_all_kernels(monkeypatch, kernels, theta, V, d, alpha):
    monkeypatch.setattr(mj, "_jit", kernels)
    out = {}
    M, cells = mj.plate_moments(theta, V, d, alpha, TOL, on_touchdown="zero")
    out["M"], out["cells"] = M, cells
    th2 = np.roll(theta, -1)
    out["cell_state"] = mj.cell_state(theta, th2, V, d, alpha, TOL, on_touchdown="zero")
    out["derivs"] = mj.cell_state_derivatives(theta, th2, V, d, alpha, TOL, on_touchdown="zero")
    dth, dV = mj.plate_moments_jacobian(theta, V, d, alpha, TOL, on_touchdown="zero")
    out["jac"] = (dth.toarray(), dV.toarray())
    return out


def _fields(obj):
    import dataclasses

    if dataclasses.is_dataclass(obj):
        return [x for f in dataclasses.fields(obj) for x in _fields(getattr(obj, f.name))]
    if isinstance(obj, tuple):
        return [x for o in obj for x in _fields(o)]
    return [np.asarray(obj)]


@needs_jit
@pytest.mark.parametrize("seed, N, per_cell", [(0, 8, False), (1, 64, False), (2, 64, True), (3, 500, False)])
def test_aot_kernels_are_bitwise_the_jit_kernels(monkeypatch, kernel_backends, seed, N, per_cell):
    theta, V, d, alpha = _periodic_case(seed, N, per_cell)
    a = _run_all_kernels(monkeypatch, kernel_backends["aot"], theta, V, d, alpha)
    j = _run_all_kernels(monkeypatch, kernel_backends["jit"], theta, V, d, alpha)
    cases = set(np.unique(a["cells"].case).tolist())
    assert len(cases) >= (3 if N <= 8 else 5)  # the batch exercises several meniscus cases
    for key in a:
        for x, y in zip(_fields(a[key]), _fields(j[key]), strict=True):
            np.testing.assert_array_equal(x, y, err_msg=key)


@needs_jit
@HYP
@pytest.mark.parametrize("case", ARC_CASES)
@given(t1=tilts, t2=tilts, p=params)
def test_aot_kernels_equal_jit_on_constructed_states(kernel_backends, case, t1, t2, p):
    # single cells in the cases the independent construction of test_meniscus draws
    th1, th2, _, _, _, V = draw_state(case, t1, t2, p)
    args = (np.atleast_1d(th1).astype(float), np.atleast_1d(th2).astype(float),
            np.atleast_1d(V).astype(float), D, ALPHA, TOL)
    res = {}
    for name, kern in kernel_backends.items():
        saved = mj._jit
        mj._jit = kern
        try:
            res[name] = (_outcome(mj.cell_state, *args, on_touchdown="zero"),
                         _outcome(mj.cell_state_derivatives, *args, on_touchdown="zero"))
        finally:
            mj._jit = saved
    for (ra, ea), (rj, ej) in zip(res["aot"], res["jit"]):
        assert (ea is None) == (ej is None) and str(ea) == str(ej)
        if ra is not None:
            for x, y in zip(_fields(ra), _fields(rj), strict=True):
                np.testing.assert_array_equal(x, y)


def test_aot_key_tracks_the_kernel_sources(monkeypatch, tmp_path):
    from elastocap.lamellae import _meniscus_aot as aot


    k0 = aot.key()
    assert k0 == aot.key() and len(k0) == 16
    fake = tmp_path / "_meniscus_jit.py"
    fake.write_text((aot._HERE / "_meniscus_jit.py").read_text() + "\n# edited\n")
    for name in aot._SOURCES[1:]:
        (tmp_path / name).write_bytes((aot._HERE / name).read_bytes())
    monkeypatch.setattr(aot, "_HERE", tmp_path)
    assert aot.key() != k0  # an edited kernel never loads a stale compiled module
    monkeypatch.setenv("ELASTOCAP_CACHE_DIR", str(tmp_path / "cache"))
    assert aot.cache_dir() == tmp_path / "cache" and aot.load() is None


def test_aot_build_failure_falls_back_to_jit_once(monkeypatch, tmp_path):
    from elastocap.lamellae import _meniscus_aot as aot

    from elastocap.lamellae import _meniscus_jit


    monkeypatch.setenv("ELASTOCAP_CACHE_DIR", str(tmp_path))
    calls = []

    def broken(directory=None):
        calls.append(directory)
        raise RuntimeError("no C compiler")

    monkeypatch.setattr(aot, "build", broken)
    with pytest.warns(RuntimeWarning, match="ahead-of-time build .* failed .*no C compiler"):
        kern, name = aot.kernels()
    assert (kern, name) == (_meniscus_jit, "jit") and len(calls) == 1
    marker = tmp_path / (aot.module_name() + ".failed")
    assert "no C compiler" in marker.read_text()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # recorded: neither retried nor warned again
        assert aot.kernels() == (_meniscus_jit, "jit") and len(calls) == 1
    monkeypatch.setenv("ELASTOCAP_AOT", "0")
    marker.unlink()
    assert aot.kernels() == (_meniscus_jit, "jit") and len(calls) == 1  # disabled: not tried


@needs_jit
def test_aot_build_into_a_fresh_directory(tmp_path):
    # the real compiler path, as on a user's first run: a loadable module, stale ones removed
    from elastocap.lamellae import _meniscus_aot as aot


    stale = tmp_path / ("_meniscus_aot_0123456789abcdef" + aot.module_path(tmp_path).name.split(".", 1)[1])
    stale.write_bytes(b"old")
    path = aot.build(tmp_path)
    assert path == aot.module_path(tmp_path) and not stale.exists()
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no build debris left
    mod = aot.load(tmp_path)
    assert set(aot.KERNELS) <= set(dir(mod))


# ------------------------------------------------------------------------------------------
# large batches on several threads
# ------------------------------------------------------------------------------------------
@needs_jit
@pytest.mark.parametrize("threads", ["2", "3"])
def test_threaded_batches_are_bitwise_one_thread(monkeypatch, threads):
    from elastocap.lamellae import _meniscus_jit

    monkeypatch.setattr(mj, "MIN_CELLS_PER_THREAD", 16)  # split even a small array
    # threads only with kernels that release the GIL: numba's JIT (the AOT module holds it)
    monkeypatch.setattr(mj, "_jit", _meniscus_jit)
    monkeypatch.setattr(mj, "_BACKEND", "jit")
    theta, V, d, alpha = _periodic_case(7, 200, per_cell=True)
    monkeypatch.setenv("ELASTOCAP_NUM_THREADS", "1")
    assert len(mj._chunks(theta.size)) == 1
    one = _run_all_kernels(monkeypatch, mj._jit, theta, V, d, alpha)
    monkeypatch.setenv("ELASTOCAP_NUM_THREADS", threads)
    assert len(mj._chunks(theta.size)) == int(threads)
    many = _run_all_kernels(monkeypatch, mj._jit, theta, V, d, alpha)
    for key in one:
        for x, y in zip(_fields(one[key]), _fields(many[key]), strict=True):
            np.testing.assert_array_equal(x, y, err_msg=key)
    monkeypatch.setattr(mj, "_BACKEND", "aot")  # kernels holding the GIL: one chunk
    assert not mj.releases_gil() and len(mj._chunks(theta.size)) == 1


@needs_jit
def test_threaded_batch_raises_what_one_thread_raises(monkeypatch):
    monkeypatch.setattr(mj, "MIN_CELLS_PER_THREAD", 4)
    theta = np.full(32, 0.5 * np.pi)
    theta[20], theta[21] = 0.5 * np.pi + 0.9, 0.5 * np.pi - 0.9  # tilted towards each other
    theta[9] = 0.5 * np.pi + 0.9  # and a crossing in another chunk
    V = np.full(32, 0.5 * D)
    messages = []
    for threads in ("1", "4"):
        monkeypatch.setenv("ELASTOCAP_NUM_THREADS", threads)
        with pytest.raises(PhysicalLimitError, match="interpenetrate") as err:
            mj.plate_moments(theta, V, D, ALPHA)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "cell(s) 8, 19, 21" in messages[0]


@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_num_threads_rejects_bad_values(monkeypatch, value):
    monkeypatch.setenv("ELASTOCAP_NUM_THREADS", value)
    with pytest.raises(ValueError, match="ELASTOCAP_NUM_THREADS must be a positive integer"):
        mj.num_threads()
