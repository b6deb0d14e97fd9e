"""Numba kernels of one cell's meniscus state, in real scalars (the state half of
:mod:`elastocap.lamellae._meniscus_jit`).

Scalar twins of :mod:`elastocap.lamellae._meniscus_kernels` (same closed forms, root solves,
safeguards, tolerances and case tests, arithmetic in the same order; see the docstring of
:mod:`elastocap.lamellae._meniscus_jit`): the circular-segment function and its inverse, the
geometry of the frame, each case (pinned Eq. pin_V, slid on both plates Eqs. bothdown_V/V2,
slid on one plate Eq_S:leftdown_V, straight-line fallback, touchdown), the case selection
:func:`solve_cell` and :func:`write_state` (the CellState fields of a solved cell).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from elastocap.lamellae._meniscus_codes import (
    BOTH, DOWN, DRY, FLAT, LEFT, LINE_L, LINE_R, RIGHT, ROW_ARC, ROW_BETA, ROW_CURV, ROW_ENERGY,
    ROW_L1, ROW_L2, ROW_M_LEFT, ROW_M_RIGHT, ROW_PSI1, ROW_PSI2, ROW_RADIUS, ST_CROSS, ST_NONE,
    ST_OK, ST_PIN, ST_SLID_L, ST_TOUCH, TOUCH, UP,
)

#: numba options of every kernel (shared by the three kernel modules)
_JIT = dict(cache=True, error_model="numpy", nogil=True)

_HALF_PI = 0.5 * np.pi
_TWO_PI = 2 * np.pi


# --- small helpers with numpy's NaN semantics ------------------------------------------------
@njit(**_JIT)
def _np_maximum(a, b):
    """np.maximum of two floats (NaN propagates)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@njit(**_JIT)
def _np_minimum(a, b):
    """np.minimum of two floats (NaN propagates)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@njit(**_JIT)
def _np_sign(x):
    """np.sign of a float (0 at 0, NaN at NaN)."""
    if x > 0:
        return 1.0
    if x < 0:
        return -1.0
    if x == 0:
        return 0.0
    return np.nan


# --- the circular-segment function g(beta) = beta csc^2 beta - cot beta ----------------------
@njit(**_JIT)
def _poly_b2(coeffs, b2):
    """Horner evaluation of sum_k coeffs[k] * b2**k (as _meniscus_kernels._poly_b2)."""
    n = coeffs.shape[0]
    out = coeffs[n - 1]
    for k in range(n - 2, -1, -1):
        out = out * b2 + coeffs[k]
    return out


@njit(**_JIT)
def seg_g_dg(beta, sb, cb, series_cutoff, g_series, dg_series):
    """(g(beta), g'(beta)) given sin, cos of beta; Taylor series for |beta| < series_cutoff.

    g = (beta - sin beta cos beta) / sin^2 beta (segment area / a^2, used in Eq. pin_V and
    Eq_S:leftdown_V), g' = 2 (sin beta - beta cos beta) / sin^3 beta.
    """
    if abs(beta) < series_cutoff:
        b2 = beta * beta
        return beta * _poly_b2(g_series, b2), _poly_b2(dg_series, b2)
    inv_s = 1.0 / sb
    inv_s2 = inv_s * inv_s
    g = (beta - sb * cb) * inv_s2
    dg = 2 * (sb - beta * cb) * inv_s2 * inv_s
    return g, dg


@njit(**_JIT)
def inverse_seg_g_guess(Ga, guess_poly):
    """Initial guess u ~ tan(beta/2) of the root of g(beta) = Ga >= 0 (see _GUESS_POLY)."""
    p = np.pi / 4
    q = 4.0 / 3.0
    u0 = (-q + math.sqrt(q * q + 4 * p * Ga)) / (2 * p)
    return u0 * _poly_b2(guess_poly, u0 / (1 + u0))


@njit(**_JIT)
def inverse_seg_g(G, root_tol, max_iter, series_cutoff, floor_steps, g_series, dg_series, guess_poly):
    """Solve g(beta) = G for beta in (-pi, pi): Newton in u = tan(|beta|/2).

    Same guess, safeguard (u stays > 0) and convergence test (step below
    ``root_tol (1 + beta)`` plus the round-off floor ``floor_steps (|G| / |g'| + beta)``,
    ``floor_steps = 8 eps``) as the reference, which iterates until every cell of the batch
    has converged; here the iteration stops when this cell has.

    Returns ``beta, sin beta, cos beta, converged``; NaN (and converged) where G is not
    finite (tips in contact: no pinned meniscus).
    """
    Ga = abs(G)
    u = inverse_seg_g_guess(Ga, guess_poly)
    beta = 2 * math.atan(u)
    undefined = not math.isfinite(Ga)
    converged = undefined
    if undefined:
        return np.nan, np.nan, np.nan, True
    for _ in range(max_iter):
        w = 1.0 / (1.0 + u * u)
        g, dg = seg_g_dg(beta, 2 * u * w, (1 - u * u) * w, series_cutoff, g_series, dg_series)
        u = _np_maximum(u - (g - Ga) / (2 * dg * w), 0.5 * u)
        beta_new = 2 * math.atan(u)
        step = abs(beta_new - beta)
        # the reference's test is step <= root_tol (1 + beta) + floor with floor >= 0 (or NaN
        # only when beta_new is NaN, which fails both forms): the floor (a division) is only
        # evaluated when the plain test fails
        converged = step <= root_tol * (1 + beta_new)
        if not converged:
            converged = step <= root_tol * (1 + beta_new) + floor_steps * (Ga / abs(dg) + beta_new)
        beta = beta_new
        if converged:
            break
    w = 1.0 / (1.0 + u * u)
    sign = _np_sign(G)
    return sign * beta, sign * 2 * u * w, (1 - u * u) * w, converged


# --- geometry of the frame (s1, c1, s2, c2) = sin/cos of the two plate angles -------------------
@njit(**_JIT)
def chord(s1, c1, s2, c2, l1, l2, d):
    """Components (cx, cy) of c = P2 - P1."""
    return d + l2 * c2 - l1 * c1, l2 * s2 - l1 * s1


@njit(**_JIT)
def polygon_area(s1, c1, s2, c2, l1, l2, d):
    """Area of the polygon hinge1, hinge2, P2, P1 (shoelace); cf. Eq. pin_V."""
    s12 = s1 * c2 - c1 * s2
    return 0.5 * (d * (l1 * s1 + l2 * s2) + l1 * l2 * s12)


@njit(**_JIT)
def contact_angles(s1, c1, s2, c2, cx, cy, beta):
    """Contact angles (psi1, psi2) inside the liquid, angles taken in (-pi/2, 3pi/2]."""
    ang1 = math.atan2(cx * s1 - cy * c1, -(cx * c1 + cy * s1))
    ang2 = math.atan2(cx * s2 - cy * c2, cx * c2 + cy * s2)
    if ang1 <= -_HALF_PI:
        ang1 = ang1 + _TWO_PI
    if ang2 <= -_HALF_PI:
        ang2 = ang2 + _TWO_PI
    return ang1 - beta, ang2 - beta


@njit(**_JIT)
def segments_cross(s1, c1, s2, c2, d, slack):
    """True where plate n and plate n+1 cross strictly inside both, by more than ``slack``."""
    det = -(s1 * c2 - c1 * s2)
    s = d * s2 / det
    t = d * s1 / det
    return (det != 0) and (s > 0) and (s < 1 - slack) and (t > 0) and (t < 1 - slack)


@njit(**_JIT)
def cell_observables(s1, c1, s2, c2, l1, l2, beta, sb, cb, d, cos_alpha):
    """Explicit outputs of (theta1, theta2, l1, l2, beta): Eqs. pin_M1/M2 and their slid forms.

    Returns ``cx, cy, 2a, curvature, M_left, M_right, arc_length, energy`` with
    M_left = -l1^2 k / 2 - l1 sin psi1, M_right = l2^2 k / 2 + l2 sin psi2 and
    E = arc - cos(alpha) (l1 + l2).
    """
    cx, cy = chord(s1, c1, s2, c2, l1, l2, d)
    two_a = math.sqrt(cx * cx + cy * cy)
    curvature = 2 * sb / two_a
    sin_psi1 = ((s1 * cb + c1 * sb) * cx - (c1 * cb - s1 * sb) * cy) / two_a
    sin_psi2 = ((s2 * cb - c2 * sb) * cx - (c2 * cb + s2 * sb) * cy) / two_a
    if beta == 0:
        arc = two_a * 1.0
    else:
        arc = two_a * (beta / sb)
    m_left = -0.5 * l1 * l1 * curvature - l1 * sin_psi1
    m_right = 0.5 * l2 * l2 * curvature + l2 * sin_psi2
    energy = arc - cos_alpha * (l1 + l2)
    return cx, cy, two_a, curvature, m_left, m_right, arc, energy


# --- slid on both plates (Eqs. bothdown_V, bothdown_V2) ------------------------------------
@njit(**_JIT)
def both_slid(th1, th2, s1, c1, s2, c2, V, d, alpha, cos_alpha, sin_alpha, series_cutoff,
              g_series, dg_series):
    """Contact angle alpha on both plates: closed form (Eqs. bothdown_V, bothdown_V2).

    beta = pi/2 - alpha + (th2 - th1)/2 and V = A(l1, l2) - a^2 g(beta) is a quadratic in l1.
    Returns ``l1, l2, beta, sin beta, cos beta, discriminant``.
    """
    s12 = s1 * c2 - c1 * s2
    c21 = c1 * c2 + s1 * s2
    s21 = -s12
    ch = math.sqrt(0.5 * (1 + c21))
    sh = s21 / (2 * ch)
    cp = c1 * c2 - s1 * s2
    sp_ = s1 * c2 + c1 * s2
    ss = math.sqrt(0.5 * (1 - cp))
    cs = sp_ / (2 * ss)
    beta = 0.5 * np.pi - alpha + 0.5 * (th2 - th1)
    sb = cos_alpha * ch + sin_alpha * sh
    cb = sin_alpha * ch - cos_alpha * sh
    G, _ = seg_g_dg(beta, sb, cb, series_cutoff, g_series, dg_series)
    dl = -d * cs / ch
    p = 0.5 * (d * ss - dl * sh)
    q = sh
    qa = -0.5 * s21 - G * q * q
    qb = 0.5 * (d * (s1 + s2) - dl * s21) + 2 * G * p * q
    qc = 0.5 * d * dl * s2 - G * p * p - V
    disc = qb * qb - 4 * qa * qc
    l1 = -2 * qc / (qb + math.sqrt(disc))
    return l1, l1 + dl, beta, sb, cb, disc


# --- pinned on both tips (Eq. pin_V, Eq. pin_a) ---------------------------------------------
@njit(**_JIT)
def pinned_beta(s1, c1, s2, c2, V, d, root_tol, max_iter, series_cutoff, floor_steps,
                g_series, dg_series, guess_poly):
    """Half-angle of the pinned meniscus, g(beta) = (A - V) / a^2 (Eq. pin_V).

    Returns ``beta, sin beta, cos beta, converged``.
    """
    cx, cy = chord(s1, c1, s2, c2, 1.0, 1.0, d)
    a2 = 0.25 * (cx * cx + cy * cy)
    G = (polygon_area(s1, c1, s2, c2, 1.0, 1.0, d) - V) / a2
    return inverse_seg_g(G, root_tol, max_iter, series_cutoff, floor_steps, g_series, dg_series,
                         guess_poly)


# --- slid on the left plate only (Eq_S:leftdown_V, leftdown_lbeta1/2) -----------------------
@njit(**_JIT)
def _left_slid_parts(beta, s1, c1, s2, c2, V, d, alpha, series_cutoff, g_series, dg_series):
    """l(beta), 2a(beta), R(beta) = V_config - V, dR/dbeta and the size of the terms of R.

    l sin x = d sin(th1 + x) + sin(x + th1 - th2) (Eq. leftdown_lbeta2) and
    2a = l cos x - d cos(th1 + x) - cos(th2 - th1 - x) (Eq. leftdown_lbeta1, sign corrected),
    x = alpha + beta.
    """
    x = alpha + beta
    sx, cxx = math.sin(x), math.cos(x)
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
    G, dG = seg_g_dg(beta, math.sin(beta), math.cos(beta), series_cutoff, g_series, dg_series)
    seg = 0.25 * two_a * two_a * G
    R = A - seg - V
    dR = dA - 0.5 * two_a * dtwo_a * G - 0.25 * two_a * two_a * dG
    return l, two_a, R, dR, abs(A) + abs(seg) + abs(V)


@njit(**_JIT)
def _beta_at_wetted_length(L, s1, c1, s2, c2, d, alpha):
    """beta in (-alpha, pi - alpha) at which l(beta) = L on the left-slid family."""
    s12 = s1 * c2 - c1 * s2
    c12 = c1 * c2 + s1 * s2
    X = d * c1 + c12 - L
    Y = d * s1 + s12
    return math.atan2(-Y, X) % np.pi - alpha


@njit(**_JIT)
def left_slid(s1, c1, s2, c2, V, d, alpha, root_tol, max_iter, series_cutoff, floor_factor,
              g_series, dg_series):
    """Left-slid meniscus (Eq_S:leftdown_V): bracketed, safeguarded Newton on beta.

    Bracket [beta(l = 1), beta(l = 0)], first guess a Newton step from the depinning end;
    converged on a small step, a collapsed bracket, or R at its round-off floor
    (``floor_factor = 16 eps`` times the size of the terms of R), as the reference.  The
    right-slid meniscus (Eq_S:rightdown_V) is this one in the mirrored frame.

    Returns ``beta, l, has_root, converged``.
    """
    b_lo = _beta_at_wetted_length(1.0, s1, c1, s2, c2, d, alpha)
    b_hi = _beta_at_wetted_length(0.0, s1, c1, s2, c2, d, alpha)
    _, _, R_lo, dR_lo, _ = _left_slid_parts(b_lo, s1, c1, s2, c2, V, d, alpha, series_cutoff,
                                            g_series, dg_series)
    _, _, R_hi, _, _ = _left_slid_parts(b_hi, s1, c1, s2, c2, V, d, alpha, series_cutoff,
                                        g_series, dg_series)
    has_root = (R_lo >= 0) and (R_hi < 0) and (b_hi > b_lo)
    lo = b_lo if has_root else 0.0
    hi = b_hi if has_root else 1.0
    beta = b_lo - R_lo / dR_lo
    if not ((beta >= lo) and (beta <= hi)):
        beta = 0.5 * (lo + hi)
    converged = not has_root
    if has_root:  # without a root the reference keeps beta fixed: nothing to iterate
        for _ in range(max_iter):
            _, _, R, dR, size = _left_slid_parts(beta, s1, c1, s2, c2, V, d, alpha,
                                                 series_cutoff, g_series, dg_series)
            if R > 0:
                lo = beta
            else:
                hi = beta
            newton = beta - R / dR
            inside = (newton >= lo) and (newton <= hi) and math.isfinite(newton)
            beta_new = newton if inside else 0.5 * (lo + hi)
            step_tol = root_tol * (1 + abs(beta_new))
            at_floor = abs(R) <= floor_factor * size
            if (abs(beta_new - beta) <= step_tol) or (hi - lo <= step_tol) or at_floor:
                converged = True
            if not at_floor:
                beta = beta_new
            if converged:
                break
    l, _, _, _, _ = _left_slid_parts(beta, s1, c1, s2, c2, V, d, alpha, series_cutoff,
                                     g_series, dg_series)
    return beta, l, has_root, converged


# --- fallback: straight meniscus (paper's Appendix B, Cases 5-6) ----------------------------
@njit(**_JIT)
def left_line(s1, c1, s2, c2, V, d):
    """Wetted length of a straight meniscus from P1 = l e1 to the tip of plate n+1."""
    s12 = s1 * c2 - c1 * s2
    return (V - 0.5 * d * s2) / (0.5 * (d * s1 + s12))


@njit(**_JIT)
def left_line_moments(s1, c1, s2, c2, l, d, cos_alpha, cx, cy, two_a, m_left, m_right):
    """-dE/dtheta at fixed V of the straight meniscus (tension torque + p dA/dtheta)."""
    s12 = s1 * c2 - c1 * s2
    c12 = c1 * c2 + s1 * s2
    cos_psi1 = -(cx * c1 + cy * s1) / two_a
    p = (cos_psi1 - cos_alpha) / (0.5 * (d * s1 + s12))
    dA1 = 0.5 * l * (d * c1 + c12)
    dA2 = 0.5 * (d * c2 - l * c12)
    return m_left + p * dA1, m_right + p * dA2


# --- touchdown ------------------------------------------------------------------------------
@njit(**_JIT)
def arc_lowest_height(s1, c1, s2, c2, l1, l2, beta, sb, cb, d):
    """Height of the lowest point of the meniscus; < 0: it cuts the substrate."""
    cx, cy = chord(s1, c1, s2, c2, l1, l2, d)
    p1y, p2y = l1 * s1, l2 * s2
    ends = _np_minimum(p1y, p2y)
    half = 0.5 * math.sqrt(cx * cx + cy * cy)
    mid_y = 0.5 * (p1y + p2y)
    if (beta > 0) and ((beta > 0.5 * np.pi) or (mid_y < half)):
        phi_c = math.atan2(cy, cx)
        r = half / sb
        bottom = mid_y + r * (cb * math.cos(phi_c) - 1.0)
        if beta > abs(phi_c):
            return _np_minimum(bottom, ends)
    return ends


# --- one cell ---------------------------------------------------------------------------------
@njit(**_JIT)
def solve_cell(th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, root_tol, max_iter, series_cutoff,
               case_tol, flat_tol, floor_steps, floor_factor, raise_touch, g_series, dg_series,
               guess_poly):
    """Case selection of one cell, as ``elastocap.lamellae.meniscus._solve``.

    Order: dry (V <= 0); crossing plates (error); slid on both plates (closed form, Eqs.
    bothdown_V/V2); pinned (Newton, Eq. pin_V); slid on one plate (bracketed Newton,
    Eq_S:leftdown_V, then Eq_S:rightdown_V in the mirrored frame; "left" wins a tie); the
    straight-line fallback (Appendix B, Cases 5-6); then the touchdown test.

    Returns ``status, case, l1, l2, beta, sin beta, cos beta, psi1, psi2``.
    """
    nan = np.nan
    if not (V > 0):
        return ST_OK, DRY, 0.0, 0.0, 0.0, 0.0, 1.0, nan, nan
    if segments_cross(s1, c1, s2, c2, d, case_tol):
        return ST_CROSS, DRY, nan, nan, nan, nan, nan, nan, nan

    # 1) slid on both plates
    l1, l2, beta, sb, cb, disc = both_slid(th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa,
                                           series_cutoff, g_series, dg_series)
    cand = (disc >= 0) and (l1 <= 1 + case_tol) and (l2 <= 1 + case_tol)
    touch = False
    case = BOTH
    psi1 = alpha
    psi2 = alpha
    if cand:
        touch = not ((l1 > 0) and (l2 > 0))
    else:
        # 2) pinned on both tips
        bp, sbp, cbp, conv = pinned_beta(s1, c1, s2, c2, V, d, root_tol, max_iter, series_cutoff,
                                         floor_steps, g_series, dg_series, guess_poly)
        if not conv:
            return ST_PIN, DRY, nan, nan, nan, nan, nan, nan, nan
        cx, cy = chord(s1, c1, s2, c2, 1.0, 1.0, d)
        p1, p2 = contact_angles(s1, c1, s2, c2, cx, cy, bp)
        lim = alpha - case_tol
        if (p1 >= lim) and (p2 >= lim) and math.isfinite(bp):
            l1, l2, beta, sb, cb = 1.0, 1.0, bp, sbp, cbp
            psi1, psi2 = p1, p2
            if bp > flat_tol:
                case = UP
            elif bp < -flat_tol:
                case = DOWN
            else:
                case = FLAT
        else:
            # 3) slid on one plate only; the right-slid cell is the left-slid mirrored cell
            #    (th1' = pi - th2, th2' = pi - th1: s1' = s2, c1' = -c2, s2' = s1, c2' = -c1)
            do_left = p1 < alpha + case_tol
            do_right = p2 < alpha + case_tol
            ok_left = False
            ok_right = False
            fail = 0
            bl, ll, psi_l, br, lr, psi_r = nan, nan, nan, nan, nan, nan
            if do_left:
                bl, ll, has_root, conv = left_slid(s1, c1, s2, c2, V, d, alpha, root_tol, max_iter,
                                                   series_cutoff, floor_factor, g_series, dg_series)
                if not conv:
                    fail += 1
                cxs, cys = chord(s1, c1, s2, c2, ll, 1.0, d)
                _, psi_l = contact_angles(s1, c1, s2, c2, cxs, cys, bl)
                ok_left = has_root and (psi_l >= alpha - case_tol)
            if do_right:
                br, lr, has_root, conv = left_slid(s2, -c2, s1, -c1, V, d, alpha, root_tol,
                                                   max_iter, series_cutoff, floor_factor,
                                                   g_series, dg_series)
                if not conv:
                    fail += 2
                cxs, cys = chord(s2, -c2, s1, -c1, lr, 1.0, d)
                _, psi_r = contact_angles(s2, -c2, s1, -c1, cxs, cys, br)
                ok_right = has_root and (psi_r >= alpha - case_tol)
            if fail:
                return ST_SLID_L - 1 + fail, DRY, nan, nan, nan, nan, nan, nan, nan
            if ok_left:
                case = LEFT
                beta, sb, cb = bl, math.sin(bl), math.cos(bl)
                l1, l2, psi2 = ll, 1.0, psi_l
            elif ok_right:
                case = RIGHT
                beta, sb, cb = br, math.sin(br), math.cos(br)
                l1, l2, psi1 = 1.0, lr, psi_r
            else:
                # 4) straight-line fallback
                if do_left:
                    lw = left_line(s1, c1, s2, c2, V, d)
                else:
                    lw = left_line(s2, -c2, s1, -c1, V, d)
                if not ((lw > 0) and (lw <= 1)) or not math.isfinite(bp):
                    return ST_NONE, DRY, nan, nan, nan, nan, nan, nan, nan
                beta, sb, cb = 0.0, 0.0, 1.0
                if do_left:
                    case = LINE_L
                    l1, l2 = lw, 1.0
                else:
                    case = LINE_R
                    l1, l2 = 1.0, lw
                cxl, cyl = chord(s1, c1, s2, c2, l1, l2, d)
                psi1, psi2 = contact_angles(s1, c1, s2, c2, cxl, cyl, 0.0)

    # a meniscus whose arc dips below the substrate does not exist either
    if not touch:
        touch = arc_lowest_height(s1, c1, s2, c2, l1, l2, beta, sb, cb, d) < 0
    if touch:
        if raise_touch:
            return ST_TOUCH, TOUCH, nan, nan, nan, nan, nan, nan, nan
        return ST_OK, TOUCH, 0.0, 0.0, 0.0, 0.0, 1.0, nan, nan
    return ST_OK, case, l1, l2, beta, sb, cb, psi1, psi2


@njit(**_JIT)
def write_state(i, out, case, l1, l2, beta, sb, cb, psi1, psi2, s1, c1, s2, c2, d, ca):
    """Write the CellState fields of a solved cell (a ``solve_cell`` result with status OK)
    into column i of ``out`` (``_moments_and_arc(polish=False)``, ``_cell_state_flat_from``)."""
    if case == DRY or case == TOUCH:
        m_left = 0.0
        m_right = 0.0
        curvature = 0.0
        radius = np.nan
        half_angle = np.nan
        arc = 0.0
        energy = 0.0
    else:
        cx, cy, two_a, curvature, m_left, m_right, arc, energy = cell_observables(
            s1, c1, s2, c2, l1, l2, beta, sb, cb, d, ca)
        if case == LINE_L:
            m_left, m_right = left_line_moments(s1, c1, s2, c2, l1, d, ca, cx, cy, two_a,
                                                m_left, m_right)
        elif case == LINE_R:
            mcx, mcy, mtwo_a, _, mml, mmr, _, _ = cell_observables(
                s2, -c2, s1, -c1, l2, l1, beta, sb, cb, d, ca)
            ml, mr = left_line_moments(s2, -c2, s1, -c1, l2, d, ca, mcx, mcy, mtwo_a, mml, mmr)
            m_left, m_right = -mr, -ml
        radius = np.inf if curvature == 0.0 else 1.0 / curvature
        half_angle = beta
    out[ROW_M_LEFT, i] = m_left
    out[ROW_M_RIGHT, i] = m_right
    out[ROW_L1, i] = l1
    out[ROW_L2, i] = l2
    out[ROW_RADIUS, i] = radius
    out[ROW_CURV, i] = curvature
    out[ROW_BETA, i] = half_angle
    out[ROW_ARC, i] = arc
    out[ROW_ENERGY, i] = energy
    out[ROW_PSI1, i] = psi1
    out[ROW_PSI2, i] = psi2
