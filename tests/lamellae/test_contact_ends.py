"""The end menisci of every cell: columns that recede at the entry pressure (elastocap/lamellae/ends.py,
docs/errata/lamellae.md section 12).

Independent routes: the moments and the pressure of the receded cells are formed from the entry
pressure (implicit function, complex step) and checked against central differences of the
energy at fixed volume; the entry condition is checked as the minimum of the energy over the
column length; the dimensions of the closed-cell entry pressure are checked with pint.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from elastocap.lamellae import contact as C
from elastocap.lamellae import ends
from elastocap.lamellae.array_model import ArrayModel
from test_contact_closed import _touching_pair  # imported here, not inside a @given test (nested-given health check)

D, ALPHA, W = 0.25, np.deg2rad(10.0), 1.0


def _model(ends_on=True):
    return ArrayModel(n=2, d=D, alpha=ALPHA, k_b=13.0, ends=ends_on, depth=W)


def _pair(phi, gap_shift, lean):
    """Two plates leaning by ``lean``, tips nearly touching: a symmetric dimer short of contact."""
    ph = np.arcsin(D / 2) - gap_shift
    return 0.5 * np.pi - ph + lean, 0.5 * np.pi + ph + lean + phi


def _cell_energy(m, th, VV, wet):
    return m.energy(th, VV, wet) - 0.5 * m.k_b * np.sum((th - 0.5 * np.pi) ** 2)


@settings(max_examples=12, deadline=None)
@given(gap_shift=st.floats(1e-3, 2e-2), lean=st.floats(-0.1, 0.1), skew=st.floats(-5e-4, 5e-4),
       frac=st.floats(0.3, 0.99))
def test_receded_moments_and_pressure_are_minus_the_energy_gradient(gap_shift, lean, skew, frac):
    m = _model()
    tl, tr = _pair(skew, gap_shift, lean)
    th, wet = np.array([tl, tr]), np.array([True, False])
    A = ends.chord_area(tl, tr, D)
    VV = np.array([frac * A, 0.0])
    st_ = m.cells(th, VV, wet)
    h = 1e-7
    for i, M in ((0, st_.M_left[0]), (1, st_.M_right[0])):
        e = np.eye(2)[i] * h
        fd = -(_cell_energy(m, th + e, VV, wet) - _cell_energy(m, th - e, VV, wet)) / (2 * h)
        assert M == pytest.approx(fd, rel=1e-5, abs=1e-6)
    dv = np.array([1e-7, 0.0])
    p_fd = (_cell_energy(m, th, VV + dv, wet) - _cell_energy(m, th, VV - dv, wet)) / 2e-7
    assert -st_.curvature[0] == pytest.approx(p_fd, rel=1e-5, abs=1e-6)


def test_receded_energy_is_the_minimum_over_the_column_length():
    """E(V) = min over f of f e(V/f): the receded state is below the full column's energy, and the
    column stands where p v = e (Mayer-Stowe), i.e. E is linear in V below v*."""
    m, m0 = _model(), _model(False)
    tl, tr = _pair(0.0, 2e-3, 0.0)
    th, wet = np.array([tl, tr]), np.array([True, False])
    A = ends.chord_area(tl, tr, D)
    p = float(ends.entry_pressure(np.array([tl]), np.array([tr]), D, ALPHA)[0])
    v, e, _ = ends.pinned_arc(tl, tr, p, D, ALPHA)
    assert p * v == pytest.approx(e, rel=1e-12)
    for frac in (0.5, 0.8, 0.95):
        VV = np.array([frac * A, 0.0])
        E = _cell_energy(m, th, VV, wet)
        E0 = _cell_energy(m0, th, VV, wet)
        assert E < E0  # recession lowers the energy
        fs = np.linspace(frac * A / v, 1.0, 41)  # the column length scanned: f e(V/f) - d cos(alpha) terms
        scan = [f * (_cell_energy(m0, th, np.array([frac * A / f, 0.0]), wet) - D * np.cos(ALPHA)) + D * np.cos(ALPHA)
                for f in fs]
        assert E <= min(scan) + 1e-12
        assert E == pytest.approx(min(scan), abs=1e-6)  # the scan's grid resolves the minimum to ~1e-6
    # linear in V below v*
    Es = [_cell_energy(m, th, np.array([f * A, 0.0]), wet) for f in (0.4, 0.6, 0.8)]
    assert Es[2] - Es[1] == pytest.approx(Es[1] - Es[0], rel=1e-9)


@settings(max_examples=12, deadline=None)
@given(phi=st.floats(0.05, 0.2), lean=st.floats(-0.1, 0.1), side=st.sampled_from([0, 1]),
       deficit=st.floats(0.0, 0.05))
def test_closed_cell_with_entry_moments_are_minus_the_energy_gradient(phi, lean, side, deficit):
    tA, tB = _touching_pair(phi, lean, side)
    A = C.closed_geometry(tA, tB, D, side)[0]
    V = A - deficit
    E, ML, MR, p, _, _, pinned = C.closed_cell(np.array([tA]), np.array([tB]), np.array([V]), D, ALPHA, W,
                                               np.array([side]), True)
    h = 1e-7

    def e(a, b, v):
        return float(C.closed_cell_energy(a, b, v, D, ALPHA, W, side, True))

    assert ML[0] == pytest.approx(-(e(tA + h, tB, V) - e(tA - h, tB, V)) / (2 * h), rel=1e-5, abs=1e-6)
    assert MR[0] == pytest.approx(-(e(tA, tB + h, V) - e(tA, tB - h, V)) / (2 * h), rel=1e-5, abs=1e-6)
    assert p[0] == pytest.approx((e(tA, tB, V + h) - e(tA, tB, V - h)) / (2 * h), rel=1e-5, abs=1e-6)
    # the suction is capped at the entry pressure, continuous at the deficit where it is reached
    _, _, _, _, _, _, k, d_star = C._closed_parts(tA, tB, V, D, ALPHA, W, side, True)
    assert p[0] >= -k * d_star * (1 + 1e-12)
    assert bool(pinned[0]) == (deficit <= d_star)


def test_closed_entry_pressure_has_the_dimension_of_a_pressure_and_its_value():
    """p* = -2C / (A + sqrt(A^2 - 2C/k)), C = sigma (cos(alpha)(2L + D) - g), k = sigma W / (2T),
    T = A D^2 / 24: with pint quantities it is a pressure, and p* L / sigma is the dimensionless one."""
    import pint

    u = pint.UnitRegistry()
    sigma, L, Dq, Wq = 0.022 * u("N/m"), 40 * u("um"), 10 * u("um"), 40 * u("um")
    tA, tB = 0.5 * np.pi - 0.12, 0.5 * np.pi + 0.12
    A_, _, g_ = C.closed_geometry(tA, tB, D, 0)
    A = A_ * L ** 2
    g = g_ * L
    T = A * Dq ** 2 / 24
    k = sigma * Wq / (2 * T)
    Cq = sigma * (np.cos(ALPHA) * (2 * L + Dq) - g)
    p = -2 * Cq / (A + np.sqrt(A ** 2 - 2 * Cq / k))
    p_si = p.to("Pa").magnitude  # raises if not a pressure
    _, _, _, _, _, _, k1, d_star = C._closed_parts(tA, tB, A_ - 0.1, D, ALPHA, W / 1.0, 0, True)
    assert p_si * float(L.to("m").magnitude) / 0.022 == pytest.approx(-k1 * d_star, rel=1e-12)
    # and it is the Mayer-Stowe value -cos(alpha)(2 + d)/A to O(C/(k A^2))
    assert -k1 * d_star == pytest.approx(-(np.cos(ALPHA) * (2 + D) - g_) / A_, rel=0.05)


def test_closing_shift_keeps_a_receded_column_receded():
    """A receded open cell closes with the same fraction of the depth and about the same pressure."""
    m = _model()
    tl, tr = _pair(0.0, 5e-4, 0.0)
    A = ends.chord_area(tl, tr, D)
    V = 0.6 * A
    st_ = m.cells(np.array([tl, tr]), np.array([V, 0.0]), np.array([True, False]))
    p_open = -st_.curvature[0]
    side = int(C.contact_side(tl, tr, D))
    sh = C.closing_shift(tl, tr, V, p_open, D, ALPHA, W, side, True)
    Ec, _, _, pc, Ac, _, pinned = C.closed_cell(np.array([tl]), np.array([tr]), np.array([V + sh]), D, ALPHA, W,
                                                np.array([side]), True)
    assert not pinned[0]
    _, _, _, _, _, _, k, d_star = C._closed_parts(tl, tr, V + sh, D, ALPHA, W, side, True)
    assert (V + sh) / (Ac - d_star) == pytest.approx(V / ends.pinned_arc(tl, tr, p_open, D, ALPHA)[0], rel=1e-9)
    # the pressures differ by the compliance of the closed cell's pinned end menisci:
    # p*_c = -(C/A) 2/(1 + sqrt(1 - 2C/(k A^2))), the open cell's p* -> -C/A as the gap -> 0
    g = C.closed_geometry(tl, tr, D, side)[2]
    Cc = np.cos(ALPHA) * (2 + D) - g
    factor = 2.0 / (1.0 + np.sqrt(1.0 - 2.0 * Cc / (k * Ac[0] ** 2)))
    assert pc[0] / p_open == pytest.approx(factor, rel=1e-2)


def test_receding_ends_end_term_uses_the_column_cross_section():
    m = ArrayModel(n=2, d=D, alpha=ALPHA, k_b=13.0, ends=True, depth=W, eps=1.0, evaporation="diffusive")
    tl, tr = _pair(0.0, 2e-3, 0.0)
    A = ends.chord_area(tl, tr, D)
    th, VV, wet = np.array([tl, tr]), np.array([0.5 * A, 0.0]), np.array([True, False])
    _, dV, st_ = m.rates(th, VV, wet)
    _, _, _, _, f, v, arc = ends.receded(np.array([tl]), np.array([tr]), np.array([0.5 * A]), D, ALPHA)
    assert -dV[0] == pytest.approx(f[0] * arc[0] + 2 * v[0] / W, rel=1e-12)


def test_a_released_cell_that_comes_back_is_captured_again():
    from elastocap.lamellae.dynamics import IntegratorSettings, _returning

    s = IntegratorSettings(contact_gap=1e-6)
    armed = np.array([False, False, False, True])
    g_rel = np.array([1e-4, 1e-4, 1.5e-6, 1e-4])  # largest gaps since the opening
    g = np.array([4e-5, 6e-5, 1e-7, 1e-5])
    # back below half its largest gap: captured; not yet: free; never past 2 g0 (just opened): free;
    # armed cells follow the ordinary rules
    assert _returning(s, armed, g_rel, g).tolist() == [True, False, False, False]
