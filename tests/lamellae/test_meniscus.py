"""Tests of elastocap.lamellae.meniscus: every case against an independent construction.

The reference states are built here from the geometry alone (contact points, tangent
directions, circle through them), with the volume from the shoelace formula and the
circular segment, then handed to ``cell_state`` as (theta_left, theta_right, V); the solver
must find the same meniscus.  Energies are differentiated by central finite differences
(Richardson-extrapolated) at fixed V; volumes are recomputed by the shoelace formula of the
densely sampled boundary; contact angles from the sampled arc's end tangents.
"""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from elastocap.lamellae import _meniscus_kernels as K

from elastocap.errors import ConvergenceError, PhysicalLimitError
from elastocap.lamellae.meniscus import (
    CASE_CODES,
    CASES,
    CELL_STATE_FIELDS,
    MeniscusTolerances,
    cell_state,
    cell_state_derivatives,
    plate_moments,
    plate_moments_jacobian,
)

D = 0.25  # paper: D/L = 10 um / 40 um
ALPHA = np.deg2rad(10.0)
TOL = MeniscusTolerances()
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
C = CASE_CODES


# ------------------------------------------------------------------------------------------
# independent construction of reference menisci
# ------------------------------------------------------------------------------------------
def _unit(t):
    return np.array([np.cos(t), np.sin(t)])


def _rot90(v):
    return np.array([-v[1], v[0]])


def _angle_from_to(u, v):
    """Counter-clockwise angle from direction u to direction v, in (-pi, pi]."""
    return np.arctan2(u[0] * v[1] - u[1] * v[0], u @ v)


def _segment_area(a, beta):
    """Area between a chord of half-length a and an arc of half-angle beta (sign of beta)."""
    if beta == 0:
        return 0.0
    r = a / np.sin(beta)
    return r * r * (beta - np.sin(beta) * np.cos(beta))


def _volume(th1, th2, l1, l2, beta, d=D):
    P1 = l1 * _unit(th1)
    P2 = np.array([d, 0.0]) + l2 * _unit(th2)
    quad = 0.5 * abs(
        sum(p[0] * q[1] - q[0] * p[1] for p, q in zip([(0, 0), (d, 0), P2, P1], [(d, 0), P2, P1, (0, 0)]))
    )
    return quad - _segment_area(0.5 * np.linalg.norm(P2 - P1), beta)


def _arc_points(th1, th2, l1, l2, beta, d=D, n=4001):
    """Points of the meniscus from P1 to P2 (circle through both, half-angle beta)."""
    P1 = l1 * _unit(th1)
    P2 = np.array([d, 0.0]) + l2 * _unit(th2)
    if beta == 0:
        t = np.linspace(0, 1, n)[:, None]
        return P1 + t * (P2 - P1)
    c = P2 - P1
    a = 0.5 * np.linalg.norm(c)
    r = a / np.sin(beta)
    centre = 0.5 * (P1 + P2) + r * np.cos(beta) * _rot90(c / (2 * a))
    rel = P1 - centre
    ang = 2 * beta * np.linspace(0, 1, n)
    return centre + np.stack(
        [np.cos(ang) * rel[0] - np.sin(ang) * rel[1], np.sin(ang) * rel[0] + np.cos(ang) * rel[1]], axis=1
    )


def _contact_angles_of(th1, th2, l1, l2, beta, d=D):
    """Signed contact angles from the end tangents of the constructed circle, in (-pi, pi].

    Angle from the downward plate direction -e to the interface leaving the contact point,
    positive when the interface leaves into the cell (towards the other plate).
    """
    e1, e2 = _unit(th1), _unit(th2)
    P1, P2 = l1 * e1, np.array([d, 0.0]) + l2 * e2
    if beta == 0:
        t1 = P2 - P1
        t2 = -t1
    else:
        c = P2 - P1
        a = 0.5 * np.linalg.norm(c)
        centre = 0.5 * (P1 + P2) + a / np.tan(beta) * _rot90(c / (2 * a))
        sense = np.sign(beta)  # the arc turns by +2 beta about the centre from P1 to P2
        t1 = sense * _rot90(P1 - centre)
        t2 = -sense * _rot90(P2 - centre)
    n1, n2 = -_rot90(e1), _rot90(e2)  # faces' normals pointing into the cell
    psi1 = np.arctan2(t1 @ n1, -(t1 @ e1))
    psi2 = np.arctan2(t2 @ n2, -(t2 @ e2))
    return psi1, psi2


def _boundary_area(th1, th2, l1, l2, beta, d=D, n=20001):
    """Shoelace area of hinge1 -> hinge2 -> P2 -> arc -> P1 (densely sampled arc)."""
    arc = _arc_points(th1, th2, l1, l2, beta, d, n)
    poly = np.vstack([[0.0, 0.0], [d, 0.0], arc[::-1]])
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _gap(th1, th2, d=D):
    return np.linalg.norm(np.array([d, 0.0]) + _unit(th2) - _unit(th1))


def construct(case, th1, th2, p, alpha=ALPHA, d=D):
    """(l1, l2, beta) of a meniscus of the given case, from one shape parameter p in (0, 1).

    pinned: beta = -1.2 + 2.6 p; slid_both: l1 = p; slid_left: l1 = 1 - 0.08 p; slid_right:
    l2 = 1 - 0.08 p (one-side-slid states exist only close to depinning).  Returns None if the
    construction is not a valid state of that case.
    """
    e1, e2 = _unit(th1), _unit(th2)
    n1, n2 = -_rot90(e1), _rot90(e2)  # faces' normals pointing into the cell
    if case == "pinned":
        l1 = l2 = 1.0
        beta = -1.2 + 2.6 * p
    elif case == "slid_both":
        l1 = p
        beta = 0.5 * (np.pi - 2 * alpha + th2 - th1)
        u = _unit(0.5 * (th1 + th2) - 0.5 * np.pi)  # chord direction
        # P2 - P1 parallel to u, solved for l2
        l2 = -((d - l1 * e1[0]) * u[1] - (0 - l1 * e1[1]) * u[0]) / (e2[0] * u[1] - e2[1] * u[0])
    elif case in ("slid_left", "slid_right"):
        if case == "slid_left":
            l1, l2 = 1 - 0.08 * p, 1.0
        else:
            l1, l2 = 1.0, 1 - 0.08 * p
        P1, P2 = l1 * e1, np.array([d, 0.0]) + l2 * e2
        u = (P2 - P1) / np.linalg.norm(P2 - P1)
        if case == "slid_left":  # tangent leaving P1 makes alpha with -e1 (towards the cell)
            t1 = -np.cos(alpha) * e1 + np.sin(alpha) * n1
            beta = _angle_from_to(t1, u)
        else:  # tangent arriving at P2 is minus the one leaving it
            t2 = -np.cos(alpha) * e2 + np.sin(alpha) * n2
            beta = _angle_from_to(u, -t2)
    else:
        raise ValueError(case)
    if not (0.05 < l1 <= 1 and 0.05 < l2 <= 1):
        return None
    psi1, psi2 = _contact_angles_of(th1, th2, l1, l2, beta, d)
    margin = 1e-3
    if max(psi1, psi2) > np.pi - margin:  # interface leaving out of the cell
        return None
    ok = {
        "pinned": psi1 > alpha + margin and psi2 > alpha + margin,
        "slid_both": l1 < 1 - margin and l2 < 1 - margin,
        "slid_left": l1 < 1 - margin and psi2 > alpha + margin,
        "slid_right": l2 < 1 - margin and psi1 > alpha + margin,
    }[case]
    lowest = _arc_points(th1, th2, l1, l2, beta, d, n=401)[:, 1].min()
    if not ok or lowest < 0.02 or not (np.isfinite(beta) and abs(beta) < 2.5):
        return None
    return l1, l2, beta


def expected_code(case, beta):
    if case == "pinned":
        return C["pinned_concave_up"] if beta > 0 else C["pinned_concave_down"]
    return C[case]


ARC_CASES = ("pinned", "slid_both", "slid_left", "slid_right")
tilts = st.floats(-0.25, 0.25)
params = st.floats(0.0, 1.0)


def draw_state(case, t1, t2, p):
    th1, th2 = 0.5 * np.pi + t1, 0.5 * np.pi + t2
    assume(_gap(th1, th2) > 0.08)
    assume(not K.segments_cross(K.Frame.of(np.array([th1]), np.array([th2])), D, 0.0)[0])
    sol = construct(case, th1, th2, p)
    assume(sol is not None)
    l1, l2, beta = sol
    return th1, th2, l1, l2, beta, _volume(th1, th2, l1, l2, beta)


def richardson_gradient(th1, th2, V, h=2e-5, alpha=ALPHA):
    """-dE/dtheta at fixed V by Richardson-extrapolated central differences."""
    def E(a, b):
        return float(cell_state(a, b, V, D, alpha).energy)

    def central(k, step):
        e = np.zeros(2)
        e[k] = step
        return (E(th1 + e[0], th2 + e[1]) - E(th1 - e[0], th2 - e[1])) / (2 * step)

    return np.array([-(4 * central(k, h / 2) - central(k, h)) / 3 for k in (0, 1)])


def same_case_nearby(th1, th2, V, h, code):
    steps = [(a, b) for a in (-h, 0, h) for b in (-h, 0, h)]
    return all(int(cell_state(th1 + a, th2 + b, V, D, ALPHA).case) == code for a, b in steps)


# ------------------------------------------------------------------------------------------
# closed-form reference states
# ------------------------------------------------------------------------------------------
def test_case_table_and_fields():
    assert sorted(CASES) == list(range(10))
    assert set(CASES.values()) >= {"dry", "pinned_concave_up", "pinned_flat", "pinned_concave_down",
                                    "slid_both", "slid_left", "slid_right", "line_slid_left",
                                    "line_slid_right"}
    s = cell_state(np.pi / 2, np.pi / 2, 0.2, D, ALPHA)
    for name in ("case", "M_left", "M_right", "L_wet_left", "L_wet_right", "radius", "half_angle",
                 "arc_length", "energy", "contact_angle_left", "contact_angle_right"):
        assert name in CELL_STATE_FIELDS
        assert isinstance(getattr(s, name), np.ndarray)


def test_vertical_flat_meniscus():
    """V = d between vertical plates: flat meniscus, only the line tension acts (M = -+1)."""
    s = cell_state(np.pi / 2, np.pi / 2, D, D, ALPHA)
    assert int(s.case) == C["pinned_flat"]
    np.testing.assert_allclose([s.M_left, s.M_right, s.arc_length], [-1.0, 1.0, D], atol=1e-14)
    np.testing.assert_allclose([s.contact_angle_left, s.contact_angle_right], np.pi / 2, atol=1e-14)
    assert np.isinf(s.radius)


def test_vertical_pinned_matches_eq_pin_V_sym_and_pin_M():
    beta = np.linspace(-1.0, 1.3, 7)
    beta = beta[beta != 0]
    a = D / 2
    V = D - a**2 * (beta / np.sin(beta) ** 2 - 1 / np.tan(beta))  # Eq. pin_V_sym
    s = cell_state(np.pi / 2, np.pi / 2, V, D, ALPHA)
    np.testing.assert_allclose(s.half_angle, beta, rtol=1e-13, atol=1e-15)
    # Eq. pin_M1 / pin_M2 at theta = pi/2
    np.testing.assert_allclose(s.M_left, -(np.sin(beta) + D * np.cos(beta)) / D, rtol=1e-12)
    np.testing.assert_allclose(s.M_right, (np.sin(beta) + D * np.cos(beta)) / D, rtol=1e-12)
    np.testing.assert_allclose(s.arc_length, 2 * a * beta / np.sin(beta), rtol=1e-13)


def test_vertical_slid_matches_corrected_eq_down_V():
    """Slid on both plates: r = d / (2 cos alpha), V = L d + d^2 tan(alpha)/4 - d^2 (pi-2a)/(8 cos^2 a)."""
    for alpha in np.deg2rad([5.0, 10.0, 20.0, 30.0]):
        L = np.array([0.3, 0.6, 0.9])
        V = L * D + D**2 * np.tan(alpha) / 4 - D**2 * (np.pi - 2 * alpha) / (8 * np.cos(alpha) ** 2)
        s = cell_state(np.pi / 2, np.pi / 2, V, D, alpha)
        assert np.all(s.case == C["slid_both"])
        np.testing.assert_allclose(s.L_wet_left, L, rtol=1e-13)
        np.testing.assert_allclose(s.L_wet_right, L, rtol=1e-13)
        np.testing.assert_allclose(s.radius, D / (2 * np.cos(alpha)), rtol=1e-13)
        # Eq. bothdown_M1 / M2
        r = D / (2 * np.cos(alpha))
        np.testing.assert_allclose(s.M_left, -(L**2) / (2 * r) - L * np.sin(alpha), rtol=1e-12)
        # the printed Eq. down_V (tan(alpha/4)) shifts the wetted length by d (tan(a)/4 -
        # tan(a/4)) = d a^3 / 16 + O(a^5): a small error for small alpha
        L_printed = (V - D**2 * np.tan(alpha / 4) + D**2 * (np.pi - 2 * alpha) / (8 * np.cos(alpha) ** 2)) / D
        np.testing.assert_allclose(L_printed - L, D * (np.tan(alpha) / 4 - np.tan(alpha / 4)), rtol=1e-9)
        assert np.all(L_printed - L > 0)


def test_general_both_slid_matches_appendix_B_case_2():
    """Eqs. Eq_S:bothdown_V, bothdown_Lwr/Lwl, bothdown_M1/M2 for theta_n != theta_{n+1}."""
    th1, th2, V = np.array([1.45, 1.5, 1.3, 1.62]), np.array([1.65, 1.7, 1.5, 1.52]), np.array([0.1, 0.08, 0.12, 0.1])
    a = np.deg2rad(20.0)
    s = cell_state(th1, th2, V, D, a)
    assert np.all(s.case == C["slid_both"])
    r, dt = s.radius, th2 - th1
    V_p = D**2 / 2 * np.sin(th1) * np.sin(th2) / np.sin(dt) - r**2 * (
        np.cos(a) ** 2 / np.tan(dt / 2) + np.sin(a) * np.cos(a) + (np.pi + dt - 2 * a) / 2
    )
    Lwr = D * np.sin(th2) / np.sin(dt) - r * (np.sin(a) + np.cos(a) / np.tan(dt / 2))
    Lwl = D * np.sin(th1) / np.sin(dt) - r * (np.sin(a) + np.cos(a) / np.tan(dt / 2))
    np.testing.assert_allclose(V_p, V, rtol=1e-12)
    np.testing.assert_allclose(s.L_wet_left, Lwr, rtol=1e-12)
    np.testing.assert_allclose(s.L_wet_right, Lwl, rtol=1e-12)
    np.testing.assert_allclose(s.M_left, -(Lwr**2) / (2 * r) - Lwr * np.sin(a), rtol=1e-11)
    np.testing.assert_allclose(s.M_right, Lwl**2 / (2 * r) + Lwl * np.sin(a), rtol=1e-11)


def test_pinned_general_matches_eq_pin_M():
    th1, th2 = np.array([1.48, 1.6, 1.5]), np.array([1.62, 1.45, 1.6])
    V = K.polygon_area(K.Frame.of(th1, th2), 1.0, 1.0, D) * np.array([0.998, 1.05, 1.2])
    s = cell_state(th1, th2, V, D, ALPHA)
    assert np.all(np.isin(s.case, [C["pinned_concave_up"], C["pinned_concave_down"]]))
    b = s.half_angle
    two_a = np.sqrt(2 - 2 * np.cos(th2 - th1) + 2 * D * (np.cos(th2) - np.cos(th1)) + D**2)  # Eq. pin_a
    np.testing.assert_allclose(s.M_left, -(np.sin(b + th1 - th2) + D * np.sin(b + th1)) / two_a, rtol=1e-12)
    np.testing.assert_allclose(s.M_right, (np.sin(b + th1 - th2) - D * np.sin(b - th2)) / two_a, rtol=1e-12)


def test_left_slid_relations_and_printed_sign_slip():
    """Eq_S:leftdown_lbeta2 holds; Eq_S:leftdown_lbeta1 holds only with -2a cos(beta)."""
    th1, th2 = np.array([1.5, 1.58, 1.45]), np.array([1.52, 1.7, 1.5])
    found = 0
    for V in np.linspace(0.15, 0.245, 60):
        s = cell_state(th1, th2, V, D, ALPHA)
        for i in np.flatnonzero(s.case == C["slid_left"]):
            found += 1
            a1, a2, l, b = th1[i], th2[i], s.L_wet_left[i], s.half_angle[i]
            two_a = np.sqrt(1 + l**2 - 2 * l * np.cos(a1 - a2) + 2 * D * (np.cos(a2) - l * np.cos(a1)) + D**2)
            al = ALPHA
            lhs1 = np.cos(al + a1 - a2) + D * np.cos(al + a1) - l * np.cos(al)
            assert lhs1 == pytest.approx(-two_a * np.cos(b), abs=1e-12)  # corrected sign
            assert abs(lhs1 - two_a * np.cos(b)) > 1e-3  # printed sign fails
            lhs2 = np.sin(al + b + a1 - a2) + D * np.sin(al + b + a1)
            assert lhs2 == pytest.approx(l * np.sin(al + b), abs=1e-12)
            # Eq_S:leftdown_M1 / M2 as printed
            assert float(s.M_left[i]) == pytest.approx(-np.sin(b) / two_a * l**2 - l * np.sin(al), rel=1e-11)
            assert float(s.M_right[i]) == pytest.approx(np.sin(b) / two_a - np.sin(a2 - a1 - al - 2 * b), rel=1e-11)
    assert found > 0


def test_equal_angle_special_form_of_lbeta2_is_wrong():
    """Printed 'theta_n = theta_{n+1}' forms of Eqs. leftdown/rightdown_lbeta2 do not hold.

    Parallel plates leaning left (theta > pi/2) depin first on the left plate, leaning right
    on the right plate; the general forms (lbeta2 at theta_n = theta_{n+1}) hold.
    """
    found = set()
    printed_residuals = []
    for th, code in ((1.7, C["slid_left"]), (1.45, C["slid_right"])):
        for V in np.linspace(0.2245, 0.231, 40):
            s = cell_state(th, th, V, D, ALPHA)
            if int(s.case) != code:
                continue
            found.add(code)
            b = float(s.half_angle)
            x = ALPHA + b
            if code == C["slid_left"]:
                l = float(s.L_wet_left)
                correct = (l - 1) * np.sin(x) - D * np.sin(th + x)
                printed = D * np.cos(th) + 1 - l - np.cos(x)
            else:
                l = float(s.L_wet_right)
                correct = (l - 1) * np.sin(x) + D * np.sin(x - th)
                printed = D * np.cos(th) + l - 1 - np.cos(x)
            assert abs(correct) < 1e-12
            printed_residuals.append(abs(printed))
    assert found == {C["slid_left"], C["slid_right"]}
    assert max(printed_residuals) > 1e-2


# ------------------------------------------------------------------------------------------
# property tests over every case
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ARC_CASES)
@SETTINGS
@given(t1=tilts, t2=tilts, p=params)
def test_solver_recovers_constructed_meniscus(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    s = cell_state(th1, th2, V, D, ALPHA)
    assert int(s.case) == expected_code(case, beta)
    np.testing.assert_allclose([s.L_wet_left, s.L_wet_right, s.half_angle], [l1, l2, beta], rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("case", ARC_CASES)
@SETTINGS
@given(t1=tilts, t2=tilts, p=params)
def test_moments_are_minus_energy_gradient(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    s = cell_state(th1, th2, V, D, ALPHA)
    h = 2e-5  # Richardson error ~ h^4 E^(5): below 1e-9 even for the strongly curved states
    assume(same_case_nearby(th1, th2, V, h, int(s.case)))
    grad = richardson_gradient(th1, th2, V, h)
    scale = 1.0 + abs(float(s.M_left)) + abs(float(s.M_right))
    np.testing.assert_allclose(grad, [s.M_left, s.M_right], rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("case", ARC_CASES)
@SETTINGS
@given(t1=tilts, t2=tilts, p=params)
def test_volume_by_boundary_quadrature(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    s = cell_state(th1, th2, V, D, ALPHA)
    area = _boundary_area(th1, th2, float(s.L_wet_left), float(s.L_wet_right), float(s.half_angle))
    # polygon inscribed in the arc: error ~ r^2 (2 beta)^3 / (12 n^2) < 1e-8 relative here
    assert area == pytest.approx(V, rel=1e-7)


@pytest.mark.parametrize("case", ARC_CASES)
@SETTINGS
@given(t1=tilts, t2=tilts, p=params)
def test_contact_angle_rule(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    s = cell_state(th1, th2, V, D, ALPHA)
    psi1, psi2 = _contact_angles_of(th1, th2, float(s.L_wet_left), float(s.L_wet_right), float(s.half_angle))
    np.testing.assert_allclose([s.contact_angle_left, s.contact_angle_right], [psi1, psi2], atol=2e-5)
    for psi, wet in ((s.contact_angle_left, s.L_wet_left), (s.contact_angle_right, s.L_wet_right)):
        if wet == 1.0:
            assert psi >= ALPHA - TOL.case_tol  # pinned
        else:
            assert psi == pytest.approx(ALPHA, abs=1e-12)  # sliding


@pytest.mark.parametrize("case", ARC_CASES)
@SETTINGS
@given(t1=tilts, t2=tilts, p=params)
def test_mirror_symmetry(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    s = cell_state(th1, th2, V, D, ALPHA)
    m = cell_state(np.pi - th2, np.pi - th1, V, D, ALPHA)
    swap = {C["slid_left"]: C["slid_right"], C["slid_right"]: C["slid_left"]}
    assert int(m.case) == swap.get(int(s.case), int(s.case))
    np.testing.assert_allclose([m.M_left, m.M_right], [-s.M_right, -s.M_left], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose([m.L_wet_left, m.L_wet_right], [s.L_wet_right, s.L_wet_left], rtol=1e-11)
    np.testing.assert_allclose([m.arc_length, m.energy, m.half_angle], [s.arc_length, s.energy, s.half_angle],
                               rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("case", ARC_CASES)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(t1=tilts, t2=tilts, p=params)
def test_cell_derivatives_against_finite_differences(case, t1, t2, p):
    th1, th2, l1, l2, beta, V = draw_state(case, t1, t2, p)
    der = cell_state_derivatives(th1, th2, V, D, ALPHA)
    h = 2e-5
    assume(same_case_nearby(th1, th2, V, h, int(der.state.case)))
    fields = ("M_left", "M_right", "arc_length")

    def central(j, step):
        bump = np.zeros(3)
        bump[j] = step * (D if j == 2 else 1.0)
        sp = cell_state(th1 + bump[0], th2 + bump[1], V + bump[2], D, ALPHA)
        sm = cell_state(th1 - bump[0], th2 - bump[1], V - bump[2], D, ALPHA)
        return np.array([float(getattr(sp, f)) - float(getattr(sm, f)) for f in fields]) / (2 * bump[j])

    for j in range(3):
        fd = (4 * central(j, h / 2) - central(j, h)) / 3  # Richardson: error O(h^4)
        exact = np.array([der.dM_left[j], der.dM_right[j], der.darc_length[j]])
        np.testing.assert_allclose(fd, exact, rtol=1e-7, atol=1e-7 * (1 + np.abs(exact).max()))


# ------------------------------------------------------------------------------------------
# case boundaries
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("th1, th2", [(np.pi / 2, np.pi / 2), (1.45, 1.62), (1.6, 1.5)])
def test_continuity_through_flat_meniscus(th1, th2):
    """concave up -> flat -> concave down is one smooth branch: M and dM/dV continuous."""
    A = K.polygon_area(K.Frame.of(np.array(th1), np.array(th2)), 1.0, 1.0, D)
    eps = 1e-7
    V = np.array([A - eps, A, A + eps])
    der = cell_state_derivatives(th1, th2, V, D, ALPHA)
    assert list(der.state.case) == [C["pinned_concave_up"], C["pinned_flat"], C["pinned_concave_down"]]
    for f, df in ((der.state.M_left, der.dM_left), (der.state.M_right, der.dM_right)):
        # the change across the flat state is the first-order Taylor term: no jump
        assert f[2] - f[0] == pytest.approx(2 * eps * df[1, 2], rel=1e-5)
        assert f[1] - f[0] == pytest.approx(eps * df[1, 2], rel=1e-5)
    for dM in (der.dM_left, der.dM_right):
        # derivatives at A -+ eps are symmetric about the flat value (smooth, no jump)
        np.testing.assert_allclose(0.5 * (dM[0] + dM[2]), dM[1], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(dM[0], dM[1], rtol=1e-4)


def test_depinning_continuous_moment_with_stiffness_jump():
    """Moments continuous across depinning; the stiffness jumps (reported, not smoothed)."""
    from elastocap.lamellae.stability import depinning_volume, pinned_closed_form_k1k2, slid_closed_form_k1k2

    v_dep = float(depinning_volume(D, ALPHA)) * D
    eps = 1e-9
    der = cell_state_derivatives(np.pi / 2, np.pi / 2, np.array([v_dep * (1 - eps), v_dep * (1 + eps)]), D, ALPHA)
    assert list(der.state.case) == [C["slid_both"], C["pinned_concave_up"]]
    np.testing.assert_allclose(der.state.M_left[0], der.state.M_left[1], rtol=1e-6)
    np.testing.assert_allclose(der.state.arc_length[0], der.state.arc_length[1], rtol=1e-8)
    k2 = -der.dM_left[:, 0]
    k1 = der.dM_left[:, 1]
    # the jump is that between the two closed forms at the switch (beta = pi/2 - alpha, L = 1)
    k1_pin, k2_pin = pinned_closed_form_k1k2(0.5 * np.pi - ALPHA, D)
    k1_sld, k2_sld = slid_closed_form_k1k2(1.0, D, ALPHA)
    np.testing.assert_allclose([k1[1], k2[1]], [k1_pin, k2_pin], rtol=1e-6)
    np.testing.assert_allclose([k1[0], k2[0]], [k1_sld, k2_sld], rtol=1e-6)
    assert abs(k1[1] - k1[0]) > 1 and abs(k2[1] - k2[0]) > 1  # a real jump (7.2 and 7.0 here)


def test_tilted_depinning_is_continuous():
    """Sweep V through the pinned -> slid_left switch of a tilted cell: M continuous."""
    th1, th2 = 1.45, 1.47
    V = np.linspace(0.225, 0.245, 4001)
    s = cell_state(th1, th2, V, D, ALPHA)
    switch = np.flatnonzero(np.diff(s.case) != 0)
    assert switch.size >= 1
    dV = V[1] - V[0]
    slope = np.max(np.abs(np.diff(s.M_left))) / dV
    for i in switch:
        assert abs(s.M_left[i + 1] - s.M_left[i]) < 3 * slope * dV


def test_straight_line_fallback_not_reached_for_non_crossing_plates():
    rng = np.random.default_rng(3)
    n = 40000
    th1 = rng.uniform(0.6, np.pi - 0.6, n)
    th2 = rng.uniform(0.6, np.pi - 0.6, n)
    f = K.Frame.of(th1, th2)
    ok = ~K.segments_cross(f, D, 0.0) & (K.polygon_area(f, 1.0, 1.0, D) > 0)
    th1, th2 = th1[ok], th2[ok]
    A = K.polygon_area(K.Frame.of(th1, th2), 1.0, 1.0, D)
    V = rng.uniform(0.0, 1.3, th1.size) * A
    for alpha in np.deg2rad([5.0, 30.0, 60.0]):
        s = cell_state(th1, th2, V, D, alpha, on_touchdown="zero")
        assert not np.any(np.isin(s.case, [C["line_slid_left"], C["line_slid_right"]]))
        assert set(np.unique(s.case)) <= {C[k] for k in ("pinned_concave_up", "pinned_concave_down",
                                                        "slid_both", "slid_left", "slid_right", "touchdown")}


def test_contact_line_rule_has_exactly_one_solution():
    """Every candidate (pinned, slid both, slid left, slid right) solved for every cell:
    at most one obeys the contact-line rule, and one does unless the meniscus touches down."""
    rng = np.random.default_rng(7)
    n = 30000
    th1 = rng.uniform(0.8, np.pi - 0.8, n)
    th2 = rng.uniform(0.8, np.pi - 0.8, n)
    f = K.Frame.of(th1, th2)
    keep = ~K.segments_cross(f, D, 0.0) & (K.polygon_area(f, 1.0, 1.0, D) > 0)
    f = f.take(np.flatnonzero(keep))
    V = rng.uniform(0.0, 1.3, f.th1.size) * K.polygon_area(f, 1.0, 1.0, D)
    for alpha in np.deg2rad([10.0, 30.0]):
        with np.errstate(all="ignore"):
            bp, _, _, _ = K.pinned_beta(f, V, D, TOL)
            cx, cy = K.chord(f, 1.0, 1.0, D)
            p1, p2 = K.contact_angles(f, cx, cy, bp)
            pinned = (p1 >= alpha) & (p2 >= alpha)
            l1, l2, _, _, _, disc = K.both_slid(f, V, D, alpha, np.cos(alpha), np.sin(alpha), TOL)
            both = (disc >= 0) & (l1 < 1) & (l2 < 1) & (l1 > 0) & (l2 > 0)
            touch = (disc >= 0) & (l1 < 1) & (l2 < 1) & ~both
            one_sided = []
            for frame in (f, f.mirror()):
                b, l, has_root, conv = K.left_slid(frame, V, D, alpha, TOL)
                cxs, cys = K.chord(frame, l, 1.0, D)
                _, other = K.contact_angles(frame, cxs, cys, b)
                one_sided.append(has_root & (other >= alpha) & (l < 1))
        count = pinned.astype(int) + both + one_sided[0] + one_sided[1]
        assert count.max() == 1
        assert np.all((count == 1) ^ touch)  # exactly one state, or none (touchdown)


def test_line_fallback_kernel_is_energy_consistent():
    """Cases 7-8 (straight meniscus): moments = -dE/dtheta with E = |c| - cos(alpha) l."""
    th1, th2, V = np.array([1.45, 1.6]), np.array([1.62, 1.5]), np.array([0.12, 0.15])
    ca = np.cos(ALPHA)

    def energy(a, b):
        f = K.Frame.of(a, b)
        l = K.left_line(f, V, D)
        cx, cy = K.chord(f, l, 1.0, D)
        return np.hypot(cx, cy) - ca * l

    f = K.Frame.of(th1, th2)
    l = K.left_line(f, V, D)
    obs = K.cell_observables(f, l, 1.0, np.zeros(2), np.zeros(2), np.ones(2), D, ca)
    m1, m2 = K.left_line_moments(f, l, D, ca, obs)
    def grad(k, h):
        e = np.zeros(2)
        e[k] = h
        return -(energy(th1 + e[0], th2 + e[1]) - energy(th1 - e[0], th2 - e[1])) / (2 * h)

    h = 1e-4
    for k, m in ((0, m1), (1, m2)):
        np.testing.assert_allclose(m, (4 * grad(k, h / 2) - grad(k, h)) / 3, rtol=1e-9)
    # the volume is right
    np.testing.assert_allclose(K.polygon_area(f, l, 1.0, D), V, rtol=1e-14)


# ------------------------------------------------------------------------------------------
# periodic array, Jacobian
# ------------------------------------------------------------------------------------------
def test_plate_moments_sums_neighbouring_cells_and_dry_cells():
    rng = np.random.default_rng(0)
    theta = 0.5 * np.pi + 0.02 * rng.standard_normal(9)
    V = D * rng.uniform(0.3, 1.1, 9)
    V[4] = 0.0
    M, cells = plate_moments(theta, V, D, ALPHA)
    ref = cell_state(theta, np.roll(theta, -1), V, D, ALPHA)
    np.testing.assert_allclose(M, ref.M_left + np.roll(ref.M_right, 1), rtol=1e-15)
    assert int(cells.case[4]) == C["dry"]
    assert cells.M_left[4] == cells.M_right[4] == cells.arc_length[4] == 0.0


@pytest.mark.parametrize("N, Vd", [(2, 0.95), (7, 0.5), (7, 1.05), (16, 0.93)])
def test_jacobian_against_finite_differences(N, Vd):
    rng = np.random.default_rng(N)
    theta = 0.5 * np.pi + 0.03 * rng.standard_normal(N)
    V = D * Vd * (1 + 0.02 * rng.standard_normal(N))
    J, JV = plate_moments_jacobian(theta, V, D, ALPHA)
    assert J.format == "csr" and JV.format == "csr" and J.shape == (N, N)
    _, base = plate_moments(theta, V, D, ALPHA)
    h = 1e-6
    for which, mat, x in (("theta", J, theta), ("V", JV, V)):
        for m in range(N):
            e = np.zeros(N)
            e[m] = h * (1 if which == "theta" else D)
            args_p = (theta + e, V) if which == "theta" else (theta, V + e)
            args_m = (theta - e, V) if which == "theta" else (theta, V - e)
            Mp, cp = plate_moments(*args_p, D, ALPHA)
            Mm, cm = plate_moments(*args_m, D, ALPHA)
            if not (np.array_equal(cp.case, base.case) and np.array_equal(cm.case, base.case)):
                continue
            fd = (Mp - Mm) / (2 * e[m])
            col = mat[:, [m]].toarray().ravel()
            np.testing.assert_allclose(col, fd, rtol=1e-6, atol=1e-6 * (1 + np.abs(fd).max()))
    # cyclic tridiagonal pattern
    if N > 3:
        dense = J.toarray()
        band = np.zeros((N, N), bool)
        for k in (-1, 0, 1):
            band |= np.roll(np.eye(N, dtype=bool), k, axis=1)
        assert np.all(dense[~band] == 0)


def test_stiffness_matrix_is_symmetric():
    """dM/dtheta = -Hessian of the energy: symmetric (M is a gradient)."""
    rng = np.random.default_rng(5)
    theta = 0.5 * np.pi + 0.04 * rng.standard_normal(12)
    V = D * rng.uniform(0.4, 1.05, 12)
    J, _ = plate_moments_jacobian(theta, V, D, ALPHA)
    np.testing.assert_allclose(J.toarray(), J.toarray().T, rtol=1e-10, atol=1e-9)


# ------------------------------------------------------------------------------------------
# limits and errors
# ------------------------------------------------------------------------------------------
def test_interpenetration_raises():
    with pytest.raises(PhysicalLimitError, match="interpenetrate"):
        cell_state(np.array([1.4, np.pi / 2]), np.array([1.75, np.pi / 2]), 0.2, D, ALPHA)


def test_touchdown_raises_or_is_reported():
    from elastocap.lamellae.stability import touchdown_volume

    v_td = float(touchdown_volume(D, ALPHA)) * D
    s = cell_state(np.pi / 2, np.pi / 2, v_td * 1.001, D, ALPHA)
    assert int(s.case) == C["slid_both"]
    with pytest.raises(PhysicalLimitError, match="substrate"):
        cell_state(np.pi / 2, np.pi / 2, np.array([0.2, v_td * 0.999]), D, ALPHA)
    s = cell_state(np.pi / 2, np.pi / 2, v_td * 0.999, D, ALPHA, on_touchdown="zero")
    assert int(s.case) == C["touchdown"] and s.M_left == 0 and s.arc_length == 0


def test_dry_cells():
    s = cell_state(np.pi / 2, 1.5, np.array([0.0, -1.0]), D, ALPHA)
    assert np.all(s.case == C["dry"])
    assert np.all(s.M_left == 0) and np.all(s.M_right == 0) and np.all(s.arc_length == 0)


def test_non_convergence_names_cells():
    with pytest.raises(ConvergenceError, match=r"cell\(s\) 1"):
        cell_state(np.pi / 2, np.pi / 2, np.array([0.5 * D, 1.05 * D]), D, ALPHA, MeniscusTolerances(max_iter=1))


def test_bad_parameters():
    with pytest.raises(ValueError):  # alpha = 0 is allowed (tests/lamellae/test_wetting.py)
        cell_state(np.pi / 2, np.pi / 2, 0.2, D, -1e-9)
    with pytest.raises(ValueError):
        cell_state(np.pi / 2, np.pi / 2, 0.2, -D, ALPHA)
    with pytest.raises(ValueError):
        cell_state(np.nan, np.pi / 2, 0.2, D, ALPHA)
    with pytest.raises(ValueError):
        cell_state(np.pi / 2, np.pi / 2, 0.2, D, ALPHA, on_touchdown="ignore")


def test_broadcasting_and_per_cell_parameters():
    V = np.linspace(0.1, 0.3, 5)[:, None]
    alpha = np.deg2rad([5.0, 10.0, 20.0])[None, :]
    s = cell_state(np.pi / 2, np.pi / 2, V, D, alpha)
    assert s.M_left.shape == (5, 3)
    for j in range(3):
        sj = cell_state(np.pi / 2, np.pi / 2, V[:, 0], D, float(alpha[0, j]))
        np.testing.assert_array_equal(s.M_left[:, j], sj.M_left)


# ------------------------------------------------------------------------------------------
# numerics of the kernels
# ------------------------------------------------------------------------------------------
def test_segment_function_series_and_inverse():
    b = np.concatenate([np.linspace(-3.1, 3.1, 2001), [0.3 - 1e-12, 0.3 + 1e-12]])
    g, dg = K.seg_g_dg_of(b, TOL.series_cutoff)
    # closed form in extended precision as the reference
    bl = b.astype(np.longdouble)
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = (bl - np.sin(bl) * np.cos(bl)) / np.sin(bl) ** 2
    big = np.abs(b) > 0.05
    np.testing.assert_allclose(g[big], ref[big].astype(float), rtol=2e-14)
    beta, sb, cb, conv = K.inverse_seg_g(g, TOL)
    assert conv.all()
    np.testing.assert_allclose(beta, b, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose([sb, cb], [np.sin(b), np.cos(b)], atol=1e-15)
    # the documented accuracy of the initial guess (three Newton steps then suffice)
    G = np.logspace(-10, 8, 3001)
    u_true = np.tan(0.5 * K.inverse_seg_g(G, TOL)[0])
    assert np.max(np.abs(K.inverse_seg_g_guess(G) / u_true - 1)) < 2e-4


# (the speed of plate_moments is a benchmark, not a test: benchmarks/bench_meniscus.py times
# N = 100, 1000, 10000 with its error beside it)
