"""The closed cell: liquid sealed below two touching tips (docs/errata/lamellae.md section 12).

Independent routes: the moments are formed from the pressure and the geometry (complex step of
the area and the gap), and checked against central differences of the energy at fixed volume;
the constrained rates of an array with closed cells are checked to descend that energy.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elastocap.lamellae import contact as C
from elastocap.lamellae.array_model import ArrayModel

D, ALPHA, W = 0.25, np.deg2rad(10.0), 1.0


def _touching_pair(phi, lean, side):
    """Tilts of two plates whose tips touch (tip of the side's plate on the other's face): a
    symmetric pair tilted by phi, both leaned by ``lean``, then the free plate rotated onto it."""
    from scipy.optimize import brentq

    tA, tB = 0.5 * np.pi - phi + lean, 0.5 * np.pi + phi + lean

    def gap(x):
        g = C.face_gaps(tA if side == 1 else x, x if side == 0 else tB, D)
        return g[0] if side == 0 else g[2]

    if side == 0:  # move plate B until tip A lies on it
        tB = brentq(gap, tA + 1e-3, np.pi - 1e-3) if gap(tA + 1e-3) * gap(np.pi - 1e-3) < 0 else tB
    else:
        tA = brentq(gap, 1e-3, tB - 1e-3) if gap(1e-3) * gap(tB - 1e-3) < 0 else tA
    return tA, tB


@settings(max_examples=20, deadline=None)
@given(phi=st.floats(0.05, 0.2), lean=st.floats(-0.1, 0.1), side=st.sampled_from([0, 1]),
       deficit=st.floats(-0.01, 0.05), off=st.floats(-1e-3, 1e-3))
def test_closed_cell_moments_are_minus_the_energy_gradient_at_fixed_volume(phi, lean, side, deficit, off):
    tA, tB = _touching_pair(phi, lean, side)
    tA, tB = tA + off, tB - off  # on and off the constraint: the extension is smooth
    A = C.closed_geometry(tA, tB, D, side)[0]
    V = A - deficit
    E, ML, MR, p, _, _, _ = C.closed_cell(np.array([tA]), np.array([tB]), np.array([V]), D, ALPHA, W, np.array([side]))
    h = 1e-6

    def e(a, b, v):
        return float(C.closed_cell_energy(a, b, v, D, ALPHA, W, side))

    assert ML[0] == pytest.approx(-(e(tA + h, tB, V) - e(tA - h, tB, V)) / (2 * h), rel=1e-5, abs=1e-7)
    assert MR[0] == pytest.approx(-(e(tA, tB + h, V) - e(tA, tB - h, V)) / (2 * h), rel=1e-5, abs=1e-7)
    assert p[0] == pytest.approx((e(tA, tB, V + h) - e(tA, tB, V - h)) / (2 * h), rel=1e-5, abs=1e-7)


def test_closed_cell_is_finite_where_the_pinned_meniscus_grows_like_one_over_gap():
    from elastocap.lamellae import meniscus

    tA, tB = _touching_pair(0.125, 0.0, 0)
    out = []
    for g in (1e-3, 1e-4, 1e-5):  # open the pair by rotating plate A back: tip gap ~ g
        a = tA + g
        PA, PB = np.array([np.cos(a), np.sin(a)]), np.array([D + np.cos(tB), np.sin(tB)])
        chord_area = 0.5 * (D * PB[1] + PB[0] * PA[1] - PA[0] * PB[1])  # below the chord of the tips
        V = chord_area - 0.05 * np.sum((PB - PA) ** 2)  # a sag of fixed angle: it stays pinned
        _, ML, MR, p, _, _, _ = C.closed_cell(np.array([a]), np.array([tB]), np.array([V]), D, ALPHA, W, np.array([0]))
        stt = meniscus.cell_state(np.array([a]), np.array([tB]), np.array([V]), D, ALPHA, on_touchdown="zero")
        assert meniscus.CASES[int(stt.case[0])] == "pinned_concave_up"
        out.append((ML[0], float(np.abs(stt.M_left[0]))))
    closed = np.array([o[0] for o in out])
    open_ = np.array([o[1] for o in out])
    assert np.all(np.isfinite(closed))
    assert np.ptp(closed) < 0.05 * np.max(np.abs(closed))  # a limit as the gap closes
    # the 2-D pinned meniscus at the same volumes grows as the tips close, far past the closed cell
    assert open_[-1] > 2 * open_[0] and open_[-1] > 10 * np.max(np.abs(closed))


def test_closing_starts_the_closed_cell_at_the_pressure_of_the_meniscus_it_replaces():
    tA, tB = _touching_pair(0.125, 0.02, 1)
    V = C.closed_geometry(tA, tB, D, 1)[0] + 1e-5
    for p2d in (-3.0, -0.5, 0.0, 2.0):
        sh = C.closing_shift(tA, tB, V, p2d, D, ALPHA, W, 1)
        p = C.closed_cell(np.array([tA]), np.array([tB]), np.array([V + sh]), D, ALPHA, W, np.array([1]))[3][0]
        assert p == pytest.approx(min(p2d, 0.0), abs=1e-9)  # a bulging end would spill: at most flat


def test_a_closed_cell_needs_a_finite_depth():
    with pytest.raises(ValueError, match="finite depth"):
        C.closed_cell(np.array([1.4]), np.array([1.7]), np.array([0.1]), D, ALPHA, np.inf, np.array([0]))


@pytest.mark.parametrize("foot", [False, True])
def test_constrained_rates_with_closed_cells_descend_the_energy_at_fixed_volume(foot):
    # foot: the cells closed over a slid meniscus (docs/errata/lamellae.md section 12)
    # 4 plates as two touching dimers (cells 0 and 2 closed), cells 1 and 3 open; eps = 0
    tA, tB = _touching_pair(0.13, 0.01, 0)
    theta = np.array([tA, tB, tA, tB])
    m = ArrayModel(n=4, d=D, alpha=ALPHA, k_b=13.24, depth=W)
    c2 = C.face_gaps(theta[0], theta[1], D)[0]  # both contacts exactly at the contact distance
    V = np.array([C.closed_geometry(theta[0], theta[1], D, 0)[0] - 3e-3, 0.2,
                  C.closed_geometry(theta[2], theta[3], D, 0)[0] - 1e-3, 0.2])
    cs = C.ContactSet(4, D, c2, [0, 2], [0, 0], closed=[True, True], shift=[0.0, 0.0], foot=[foot, foot])
    closed = cs.closed_sides()
    assert np.all((closed.side[[0, 2]] >= C.FOOT) == foot)
    wet = np.ones(4, bool)
    u, _, stt = m.rates(theta, V, wet, cs.mask(), closed)
    assert np.all(np.asarray(stt.case)[[0, 2]] == C.CLOSED_CASE)
    proj, lam = cs.project_rates(theta, u)
    h = 1e-6
    grad = np.array([(m.energy(theta + h * e, V, wet, closed) - m.energy(theta - h * e, V, wet, closed)) / (2 * h)
                     for e in np.eye(4)])
    # gradient flow: u = -grad E / k_b, and the projection does no work on the constraint
    assert u == pytest.approx(-grad / m.k_b, rel=1e-5, abs=1e-7)
    dE = float(grad @ proj)
    assert dE < 0
    G = cs._G(theta)[0].toarray()
    assert G @ proj == pytest.approx(-(cs._G(theta)[1] - cs.g0) / cs.tau_c, abs=1e-9)
    assert dE == pytest.approx(-m.k_b * float(proj @ proj) + m.k_b * float(lam @ (G @ proj)), rel=1e-5)


def test_closed_cells_evaporate_through_their_ends_only_under_the_finite_depth_law():
    tA, tB = _touching_pair(0.13, 0.0, 0)
    theta = np.array([tA, tB])
    A = C.closed_geometry(tA, tB, D, 0)[0]
    closed = C.Closed(np.array([0, -1], np.int8), np.zeros(2))
    V = np.array([A - 1e-3, 0.2])
    for law, rate in (("paper", 0.0), ("diffusive", -0.01 * 2 * A / W)):
        m = ArrayModel(n=2, d=D, alpha=ALPHA, k_b=13.24, eps=0.01, evaporation=law, depth=W)
        _, dV, _ = m.rates(theta, V, np.ones(2, bool), np.array([True, False]), closed)
        assert dV[0] == pytest.approx(rate, rel=1e-12, abs=0.0)
