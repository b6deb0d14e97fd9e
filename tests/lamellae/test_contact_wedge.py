"""The closing of a slid meniscus: a wedge of liquid between a pinned tip and the face it nears
(docs/errata/lamellae.md section 12, "The closing of a slid meniscus").

Independent routes: the 2-D meniscus solver (the wedge states as the gap closes) against the
closed form of the closed cell; moments against central differences of the energy at fixed
volume; the closing shift against the closed cell's pressure.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from elastocap.lamellae import contact as C
from elastocap.lamellae import meniscus
from elastocap.lamellae.array_model import ArrayModel

D, ALPHA, W = 0.25, np.deg2rad(10.0), 1.0


def _outer_cell(g, phi_b=0.1272):
    """An outer cell of a quadrimer: plate B leaned by phi_b, plate A rotated until its tip is ``g``
    from B's face (side 0)."""
    tB = 0.5 * np.pi - phi_b
    tA0 = brentq(lambda a: C.face_gaps(a, tB, D)[0], tB - 0.5, tB - 0.01)
    if g == 0:
        return tA0, tB
    return brentq(lambda x: C.face_gaps(x, tB, D)[0] - g, tA0, tA0 + 0.1), tB


def test_the_slid_meniscus_of_a_closing_wedge_tends_to_the_foot_closed_cell_at_order_one():
    """At V = A + g^2 the solver's meniscus is pinned on tip A and slid down B (the wedge); its
    contact line reaches the foot, its arc vanishes and its energy tends to -cos(alpha)(1 + s),
    the closed cell's with no end sag, all linearly in the gap."""
    errs, lw = [], []
    for g in (1e-3, 1e-4, 1e-5):
        a, b = _outer_cell(g)
        A, s, _ = C.closed_geometry(a, b, D, 0)
        V = A + g * g
        stt = meniscus.cell_state(np.array([a]), np.array([b]), np.array([V]), D, ALPHA, on_touchdown="zero")
        assert meniscus.CASES[int(stt.case[0])] == "slid_right"
        E_closed = C.closed_cell_energy(a, b, A, D, ALPHA, W, C.FOOT + 0)  # no deficit: Phi = 0
        errs.append(abs(float(stt.energy[0]) - float(E_closed)))
        lw.append(float(stt.L_wet_right[0]) - float(s))
    order = np.log10(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(order - 1.0) < 0.05), order
    assert np.all(np.array(lw) > 0)  # the contact line stands above the foot: the contact seals it
    assert np.all(np.abs(np.log10(np.array(lw[:-1]) / np.array(lw[1:])) - 1.0) < 0.05)


@settings(max_examples=20, deadline=None)
@given(phi_b=st.floats(0.05, 0.2), side=st.sampled_from([0, 1]), entry=st.booleans(),
       deficit=st.floats(-0.005, 0.03), off=st.floats(-1e-3, 1e-3))
def test_foot_closed_cell_moments_are_minus_the_energy_gradient_at_fixed_volume(phi_b, side, entry, deficit, off):
    a, b = _outer_cell(0.0, phi_b)
    if side == 1:  # the mirror image: tip B on plate A
        a, b = np.pi - b, np.pi - a
    a, b = a + off, b - off
    code = C.FOOT + side
    A = C.closed_geometry(a, b, D, code)[0]
    V = A - deficit
    E, ML, MR, p, _, _, _ = C.closed_cell(np.array([a]), np.array([b]), np.array([V]), D, ALPHA, W,
                                          np.array([code]), entry)
    h = 1e-6

    def e(x, y, v):
        return float(C.closed_cell_energy(x, y, v, D, ALPHA, W, code, entry))

    assert ML[0] == pytest.approx(-(e(a + h, b, V) - e(a - h, b, V)) / (2 * h), rel=1e-5, abs=1e-7)
    assert MR[0] == pytest.approx(-(e(a, b + h, V) - e(a, b - h, V)) / (2 * h), rel=1e-5, abs=1e-7)
    assert p[0] == pytest.approx((e(a, b, V + h) - e(a, b, V - h)) / (2 * h), rel=1e-5, abs=1e-7)


def test_foot_and_pinned_closed_cells_differ_only_by_the_wetting_of_the_face_above_the_foot():
    a, b = _outer_cell(0.0)
    A, s, _ = C.closed_geometry(a, b, D, 0)
    V = A - 0.004
    Ep = C.closed_cell_energy(a, b, V, D, ALPHA, W, 0)
    Ef = C.closed_cell_energy(a, b, V, D, ALPHA, W, C.FOOT)
    assert float(Ef - Ep) == pytest.approx(np.cos(ALPHA) * (1.0 - s), rel=1e-12)


def test_closing_a_wedge_keeps_its_pressure():
    a, b = _outer_cell(1e-3)
    A = C.closed_geometry(a, b, D, C.FOOT)[0]
    V = A + 1e-6
    for p2d in (-12.0, -3.0, 0.0, 2.0):
        sh = C.closing_shift(a, b, V, p2d, D, ALPHA, W, C.FOOT)
        p = C.closed_cell(np.array([a]), np.array([b]), np.array([V + sh]), D, ALPHA, W, np.array([C.FOOT]))[3][0]
        assert p == pytest.approx(min(p2d, 0.0), abs=1e-9)


def test_wedge_rule_needs_the_slid_plate_to_be_the_one_the_pinned_tip_nears():
    from elastocap.lamellae.dynamics import _wedge

    a, b = _outer_cell(1e-3)
    theta = np.array([a, b, np.pi - b, np.pi - a])  # cell 0: tip A nears B (side 0); cell 2: mirror (side 1)
    m = ArrayModel(n=4, d=D, alpha=ALPHA, k_b=13.24, depth=W)
    code = meniscus.CASE_CODES
    case = np.array([code["slid_right"], code["slid_both"], code["slid_left"], code["slid_both"]])
    assert _wedge(m, case, theta).tolist() == [True, False, True, False]
    case = np.array([code["slid_left"], code["slid_both"], code["slid_right"], code["slid_both"]])
    assert _wedge(m, case, theta).tolist() == [False, False, False, False]


def test_contact_set_carries_the_foot_flag_into_the_closed_side_codes():
    theta = np.array([0.5 * np.pi - 0.3, 0.5 * np.pi - 0.1, 0.5 * np.pi + 0.1, 0.5 * np.pi + 0.3])
    cs = C.ContactSet(4, D, 1e-6).add([0, 1, 2], theta, closed=[True, True, False], foot=[True, False, True])
    assert cs.foot.tolist() == [True, False, False]  # only a closed contact is wet to the foot
    cl = cs.closed_sides()
    assert cl.side[0] == C.FOOT + cs.side[0] and cl.side[1] == cs.side[1] and cl.side[2] == -1
    assert cs.remove([1]).foot.tolist() == [True, False]
    assert cs.switch_side([0], theta).foot[cs.switch_side([0], theta).cells == 0].tolist() == [True]


def test_a_contact_switches_side_only_once_the_foot_is_past_the_other_tip_by_the_tolerance():
    from elastocap.lamellae.dynamics import SLIDE_TOL, _slid

    phi = np.arcsin(D / 2) + 0.01  # a symmetric pair a little past tip-to-tip: both feet below 1
    y = np.array([0.5 * np.pi - phi, 0.5 * np.pi + phi, 0.5 * np.pi, 0.5 * np.pi])
    cs = C.ContactSet(4, D, 1e-6, [0], [0])
    assert C.face_gaps(y[0], y[1], D)[3] <= 1.0
    assert not _slid(cs, y, np.array([1.0 + 0.5 * SLIDE_TOL]))[0]  # round-off about the corner: no switch
    assert _slid(cs, y, np.array([1.0 + 2.0 * SLIDE_TOL]))[0]
