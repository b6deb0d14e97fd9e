"""Numba kernels of one cell's derivatives: the complex step of
``meniscus.cell_state_derivatives`` in complex128 (the derivative half of
:mod:`elastocap.lamellae._meniscus_jit`).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numba import njit

from elastocap.lamellae._meniscus_codes import BOTH, DOWN, DRY, FLAT, LEFT, LINE_L, LINE_R, RIGHT, TOUCH, UP
from elastocap.lamellae._meniscus_jit_cell import _JIT, chord, left_line, left_line_moments, polygon_area


# --- derivatives: the complex step of meniscus.cell_state_derivatives, one cell at a time ------
# The reference (``meniscus._derivatives_flat``) solves the real state, then re-evaluates the
# case's closed forms at theta_left + i h, theta_right + i h and V + i h (h =
# ``tol.complex_step``), the root solves replaced by one Newton "polish" step from the
# converged real root (``_moments_and_arc(..., polish=True)``), and takes Im(output) / h.
# The functions below are complex128 twins of the kernels it calls (``pinned_polish``,
# ``both_slid``, ``left_slid_polish``, ``left_line``, ``cell_observables``,
# ``left_line_moments``), arithmetic in the same order; sin/cos of a complex-step argument
# use the same first-order expansion as ``_meniscus_kernels.sincos``.  The purely algebraic
# kernels (``chord``, ``polygon_area``, ``left_line``, ``left_line_moments``) are generic and
# are called with complex arguments as they are.
@njit(**_JIT)
def _c_sincos(z):
    """(sin z, cos z) of a complex-step argument z = x + i y, |y| <~ 1e-20 (as sincos)."""
    x = z.real
    y = z.imag
    s = math.sin(x)
    c = math.cos(x)
    return complex(s, y * c), complex(c, -(y * s))


@njit(**_JIT)
def _c_poly_b2(coeffs, b2):
    """Horner evaluation of sum_k coeffs[k] * b2**k at a complex b2."""
    n = coeffs.shape[0]
    out = complex(coeffs[n - 1], 0.0)
    for k in range(n - 2, -1, -1):
        out = out * b2 + coeffs[k]
    return out


@njit(**_JIT)
def _c_seg_g_dg(beta, sb, cb, series_cutoff, g_series, dg_series):
    """(g, g') at a complex beta (series where |Re beta| < series_cutoff, as seg_g_dg)."""
    if abs(beta.real) < series_cutoff:
        b2 = beta * beta
        return beta * _c_poly_b2(g_series, b2), _c_poly_b2(dg_series, b2)
    inv_s = 1.0 / sb
    inv_s2 = inv_s * inv_s
    g = (beta - sb * cb) * inv_s2
    dg = 2 * (sb - beta * cb) * inv_s2 * inv_s
    return g, dg


@njit(**_JIT)
def _c_pinned_polish(beta, s1, c1, s2, c2, V, d, series_cutoff, g_series, dg_series):
    """One Newton step on R(beta) = A - a^2 g(beta) - V (Eq. pin_V), complex."""
    cx, cy = chord(s1, c1, s2, c2, 1.0, 1.0, d)
    a2 = 0.25 * (cx * cx + cy * cy)
    sb, cb = _c_sincos(beta)
    g, dg = _c_seg_g_dg(beta, sb, cb, series_cutoff, g_series, dg_series)
    return beta + (polygon_area(s1, c1, s2, c2, 1.0, 1.0, d) - a2 * g - V) / (a2 * dg)


@njit(**_JIT)
def _c_both_slid(th1, th2, s1, c1, s2, c2, V, d, alpha, cos_alpha, sin_alpha, series_cutoff,
                 g_series, dg_series):
    """Closed form of the meniscus slid on both plates (Eqs. bothdown_V/V2), complex.

    Returns ``l1, l2, beta``.
    """
    s12 = s1 * c2 - c1 * s2
    c21 = c1 * c2 + s1 * s2
    s21 = -s12
    ch = cmath.sqrt(0.5 * (1 + c21))
    sh = s21 / (2 * ch)
    cp = c1 * c2 - s1 * s2
    sp_ = s1 * c2 + c1 * s2
    ss = cmath.sqrt(0.5 * (1 - cp))
    cs = sp_ / (2 * ss)
    beta = 0.5 * np.pi - alpha + 0.5 * (th2 - th1)
    sb = cos_alpha * ch + sin_alpha * sh
    cb = sin_alpha * ch - cos_alpha * sh
    G, _ = _c_seg_g_dg(beta, sb, cb, series_cutoff, g_series, dg_series)
    dl = -d * cs / ch
    p = 0.5 * (d * ss - dl * sh)
    q = sh
    qa = -0.5 * s21 - G * q * q
    qb = 0.5 * (d * (s1 + s2) - dl * s21) + 2 * G * p * q
    qc = 0.5 * d * dl * s2 - G * p * p - V
    disc = qb * qb - 4 * qa * qc
    l1 = -2 * qc / (qb + cmath.sqrt(disc))
    return l1, l1 + dl, beta


@njit(**_JIT)
def _c_left_slid_parts(beta, s1, c1, s2, c2, V, d, alpha, series_cutoff, g_series, dg_series):
    """l(beta), R(beta) = V_config - V and dR/dbeta on the left-slid family, complex."""
    x = alpha + beta
    sx, cxx = _c_sincos(x)
    s1x, c1x = s1 * cxx + c1 * sx, c1 * cxx - s1 * sx
    s12 = s1 * c2 - c1 * s2
    c12 = c1 * c2 + s1 * s2
    sx12, cx12 = sx * c12 + cxx * s12, cxx * c12 - sx * s12
    num = d * s1x + sx12
    dnum = d * c1x + cx12
    l = num / sx
    dl = (dnum * sx - num * cxx) / (sx * sx)
    two_a = l * cxx - d * c1x - cx12
    dtwo_a = dl * cxx - l * sx + d * s1x + sx12
    A = polygon_area(s1, c1, s2, c2, l, 1.0, d)
    dA = 0.5 * (d * s1 + s12) * dl
    sb, cb = _c_sincos(beta)
    G, dG = _c_seg_g_dg(beta, sb, cb, series_cutoff, g_series, dg_series)
    seg = 0.25 * two_a * two_a * G
    R = A - seg - V
    dR = dA - 0.5 * two_a * dtwo_a * G - 0.25 * two_a * two_a * dG
    return l, R, dR


@njit(**_JIT)
def _c_left_slid_polish(beta, s1, c1, s2, c2, V, d, alpha, series_cutoff, g_series, dg_series):
    """One Newton step on R(beta) of the left-slid meniscus (Eq_S:leftdown_V), complex.

    Returns ``beta, l``.
    """
    _, R, dR = _c_left_slid_parts(beta, s1, c1, s2, c2, V, d, alpha, series_cutoff, g_series,
                                  dg_series)
    beta = beta - R / dR
    l, _, _ = _c_left_slid_parts(beta, s1, c1, s2, c2, V, d, alpha, series_cutoff, g_series,
                                 dg_series)
    return beta, l


@njit(**_JIT)
def _c_cell_observables(s1, c1, s2, c2, l1, l2, beta, sb, cb, d):
    """``cx, cy, 2a, M_left, M_right, arc_length`` of cell_observables, complex."""
    cx, cy = chord(s1, c1, s2, c2, l1, l2, d)
    two_a = cmath.sqrt(cx * cx + cy * cy)
    curvature = 2 * sb / two_a
    sin_psi1 = ((s1 * cb + c1 * sb) * cx - (c1 * cb - s1 * sb) * cy) / two_a
    sin_psi2 = ((s2 * cb - c2 * sb) * cx - (c2 * cb + s2 * sb) * cy) / two_a
    if beta.real == 0 and beta.imag == 0:
        arc = two_a * 1.0
    else:
        arc = two_a * (beta / sb)
    m_left = -0.5 * l1 * l1 * curvature - l1 * sin_psi1
    m_right = 0.5 * l2 * l2 * curvature + l2 * sin_psi2
    return cx, cy, two_a, m_left, m_right, arc


@njit(**_JIT)
def cell_derivatives(i, dout, case, l1, l2, beta, th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa,
                     h, series_cutoff, g_series, dg_series):
    """Complex-step derivatives of (M_left, M_right, arc_length) of one solved cell.

    ``(case, l1, l2, beta)`` is the cell's real solution (``solve_cell``, status OK); writes
    ``dout[q, i, j]`` = d(quantity q)/d(input j), q = M_left, M_right, arc_length and j =
    theta_left, theta_right, V.  Dry and touchdown cells get zeros.
    """
    if case == DRY or case == TOUCH:
        for q in range(3):
            for j in range(3):
                dout[q, i, j] = 0.0
        return
    for j in range(3):
        e1 = h if j == 0 else 0.0
        e2 = h if j == 1 else 0.0
        e3 = h if j == 2 else 0.0
        # Frame.of(theta + i h): the first-order sin/cos of _meniscus_kernels.sincos
        t1 = complex(th1, e1)
        t2 = complex(th2, e2)
        zs1 = complex(s1, e1 * c1)
        zc1 = complex(c1, -(e1 * s1))
        zs2 = complex(s2, e2 * c2)
        zc2 = complex(c2, -(e2 * s2))
        v = complex(V, e3)
        b = complex(beta, 0.0)
        L1 = complex(l1, 0.0)
        L2 = complex(l2, 0.0)
        # the polish step of _moments_and_arc(polish=True)
        if case == UP or case == FLAT or case == DOWN:
            b = _c_pinned_polish(b, zs1, zc1, zs2, zc2, v, d, series_cutoff, g_series, dg_series)
        elif case == BOTH:
            L1, L2, b = _c_both_slid(t1, t2, zs1, zc1, zs2, zc2, v, d, alpha, ca, sa,
                                     series_cutoff, g_series, dg_series)
        elif case == LEFT:
            b, L1 = _c_left_slid_polish(b, zs1, zc1, zs2, zc2, v, d, alpha, series_cutoff,
                                        g_series, dg_series)
        elif case == RIGHT:  # the left-slid cell of the mirrored frame
            b, L2 = _c_left_slid_polish(b, zs2, -zc2, zs1, -zc1, v, d, alpha, series_cutoff,
                                        g_series, dg_series)
        elif case == LINE_L:
            L1 = left_line(zs1, zc1, zs2, zc2, v, d)
        else:  # LINE_R
            L2 = left_line(zs2, -zc2, zs1, -zc1, v, d)
        zsb, zcb = _c_sincos(b)
        cx, cy, two_a, ml, mr, arc = _c_cell_observables(zs1, zc1, zs2, zc2, L1, L2, b, zsb, zcb,
                                                         d)
        if case == LINE_L:
            ml, mr = left_line_moments(zs1, zc1, zs2, zc2, L1, d, ca, cx, cy, two_a, ml, mr)
        elif case == LINE_R:
            mcx, mcy, mtwo_a, mml, mmr, _ = _c_cell_observables(zs2, -zc2, zs1, -zc1, L2, L1, b,
                                                                zsb, zcb, d)
            pl, pr = left_line_moments(zs2, -zc2, zs1, -zc1, L2, d, ca, mcx, mcy, mtwo_a, mml, mmr)
            ml, mr = -pr, -pl
        dout[0, i, j] = ml.imag / h
        dout[1, i, j] = mr.imag / h
        dout[2, i, j] = arc.imag / h
