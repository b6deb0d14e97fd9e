"""Private kernels of :mod:`elastocap.lamellae.meniscus`: geometry of one cell, case by case.

Everything here is dimensionless (lengths / L, areas / L^2, moments / (sigma L)) and
vectorised over cells.  The *explicit* functions use complex-analytic numpy operations only
(no ``abs``, ``arctan2``, ``clip`` on values that carry derivatives), so they can be evaluated
at complex arguments: :func:`elastocap.lamellae.meniscus.cell_state_derivatives` differentiates them by
the complex step.  Branch decisions (series cut-offs, brackets, case tests) look at real parts.

Geometry of cell n: hinges at (0, 0) and (d, 0); unit plate directions
e_i = (cos th_i, sin th_i); contact points P1 = l1 e1 (plate n, right face) and
P2 = (d, 0) + l2 e2 (plate n+1, left face); chord c = P2 - P1 = 2a (cos phi_c, sin phi_c);
the arc from P1 to P2 subtends 2 beta at its centre, beta > 0 sagging below the chord.

Trigonometric functions are the expensive part of a call (numpy's sin costs ~10x a
multiplication), so the plate angles enter through a :class:`Frame` of their sines and
cosines, computed once, and angle sums are expanded by the addition theorems.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# --- the circular-segment function g(beta) = beta csc^2 beta - cot beta -------------------
# Segment area between a chord of half-length a and an arc of half-angle beta: a^2 g(beta).
# Taylor coefficients (exact rationals, from sympy) of g(beta)/beta in powers of beta^2;
# g'(beta) = sum (2k+1) c_k beta^(2k).  Used for |beta| < series_cutoff, where the closed
# form loses digits to cancellation; truncation error < 1e-17 relative at |beta| = 0.3.
_G_SERIES = np.array(
    [
        2 / 3,
        4 / 45,
        4 / 315,
        8 / 4725,
        4 / 18711,
        5528 / 212837625,
        8 / 2606175,
        57872 / 162820783125,
        175468 / 4331032831125,
    ]
)
_DG_SERIES = _G_SERIES * (2 * np.arange(_G_SERIES.size) + 1)

#: a residual within this many ulps of the size of its terms counts as zero (round-off floor)
_ROUNDOFF_FACTOR = 16.0


def _poly_b2(coeffs: np.ndarray, b2):
    """Horner evaluation of sum_k coeffs[k] * b2**k (complex-safe)."""
    out = np.full_like(b2, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * b2 + c
    return out


def seg_g_dg(beta, sb, cb, series_cutoff: float):
    """(g(beta), g'(beta)) given sin(beta), cos(beta); complex-safe.

    g = (beta - sin beta cos beta) / sin^2 beta,  g' = 2 (sin beta - beta cos beta) / sin^3 beta.
    """
    beta = np.asarray(beta)
    shape = beta.shape
    if beta.ndim != 1 or np.shape(sb) != shape or np.shape(cb) != shape:
        beta, sb, cb = (np.broadcast_to(x, shape).reshape(-1) for x in (beta, sb, cb))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_s = 1.0 / sb
        inv_s2 = inv_s * inv_s
        g = (beta - sb * cb) * inv_s2
        dg = 2 * (sb - beta * cb) * inv_s2 * inv_s
    small = np.abs(beta.real) < series_cutoff
    if small.any():
        b = beta[small]
        b2 = b * b
        g[small] = b * _poly_b2(_G_SERIES, b2)
        dg[small] = _poly_b2(_DG_SERIES, b2)
    return g.reshape(shape), dg.reshape(shape)


def sincos(z):
    """(sin z, cos z); for complex z taken as a complex-step argument, |Im z| <~ 1e-20.

    Then sin(x + i y) = sin x + i y cos x + O(y^2) (and likewise cos) is exact in double
    precision, and costs real trigonometric functions only (complex ones are ~4x dearer).
    """
    if np.iscomplexobj(z):
        x, y = z.real, z.imag
        s, c = np.sin(x), np.cos(x)
        return s + 1j * (y * c), c - 1j * (y * s)
    return np.sin(z), np.cos(z)


def seg_g_dg_of(beta, series_cutoff: float):
    """(g, g') from beta alone."""
    sb, cb = sincos(beta)
    return seg_g_dg(beta, sb, cb, series_cutoff)


# Initial guess of inverse_seg_g: u0 solves pi u0^2/4 + 4 u0/3 = |G| (the exact asymptotes of
# g at u -> 0 and u -> inf, u = tan(beta/2)); the true root is u0 * poly(u0 / (1 + u0)).  The
# polynomial is a least-squares fit (degree 10, monomial coefficients, constant first) of
# u_true / u0 on 3000 points of t = u0/(1+u0) in [0, 0.999], u_true from mpmath at 30 digits;
# relative error < 1e-4 (tests/lamellae/test_meniscus.py checks 2e-4), so three Newton steps reach
# round-off.
_GUESS_POLY = np.array(
    [
        1.0000951237, 0.5767944640, 0.7660709891, -4.9825519253, 30.1412578716,
        -113.8121312101, 218.6723021496, -228.6587504719, 129.3379390401, -34.7627885442,
        2.7216960989,
    ]
)


def inverse_seg_g_guess(Ga):
    """Initial guess u ~ tan(beta/2) of the root of g(beta) = Ga >= 0 (see _GUESS_POLY)."""
    p, q = np.pi / 4, 4.0 / 3.0
    u0 = (-q + np.sqrt(q * q + 4 * p * Ga)) / (2 * p)
    return u0 * _poly_b2(_GUESS_POLY, u0 / (1 + u0))


#: Newton steps within this many round-off units of the attainable accuracy count as converged
_ROUNDOFF_STEPS = 8.0


def inverse_seg_g(G, tol):
    """Solve g(beta) = G for beta in (-pi, pi), vectorised (real only).

    Newton in u = tan(|beta|/2), on which g is convex and close to a quadratic, from the
    guess :func:`inverse_seg_g_guess`; sin and cos of beta are rational in u, so an
    iteration costs one arctan.  g is odd: we solve for |G| and restore the sign.

    Returns ``beta, sin(beta), cos(beta), converged``; NaN (and converged) where G is not
    finite.
    """
    Ga = np.abs(G)
    u = inverse_seg_g_guess(Ga)
    beta = 2 * np.arctan(u)
    undefined = ~np.isfinite(Ga)  # e.g. tips in contact (a = 0): no pinned meniscus
    converged = undefined
    for _ in range(tol.max_iter):
        w = 1.0 / (1.0 + u * u)
        g, dg = seg_g_dg(beta, 2 * u * w, (1 - u * u) * w, tol.series_cutoff)
        u = np.maximum(u - (g - Ga) / (2 * dg * w), 0.5 * u)  # safeguard: u stays > 0
        beta_new = 2 * np.arctan(u)
        # attainable accuracy: g is evaluated to ~eps |g|, so beta is known to ~eps |g| / |dg|
        # (large near beta -> pi, where g blows up); a root_tol below that floor cannot be met
        # and must not turn a converged root into a ConvergenceError
        floor = _ROUNDOFF_STEPS * np.finfo(float).eps * (Ga / np.abs(dg) + beta_new)
        converged = (np.abs(beta_new - beta) <= tol.root_tol * (1 + beta_new) + floor) | undefined
        beta = beta_new
        if converged.all():
            break
    w = 1.0 / (1.0 + u * u)
    sign = np.where(undefined, np.nan, np.sign(G))
    return sign * beta, sign * 2 * u * w, (1 - u * u) * w, converged


# --- frame of the two plate angles ------------------------------------------------------
class Frame(NamedTuple):
    """Plate angles and their sines/cosines (arrays of one shape; complex allowed)."""

    th1: np.ndarray
    th2: np.ndarray
    s1: np.ndarray
    c1: np.ndarray
    s2: np.ndarray
    c2: np.ndarray

    @classmethod
    def of(cls, th1, th2) -> "Frame":
        s1, c1 = sincos(th1)
        s2, c2 = sincos(th2)
        return cls(th1, th2, s1, c1, s2, c2)

    def take(self, idx) -> "Frame":
        return Frame(*(x[idx] for x in self))

    def mirror(self) -> "Frame":
        """Frame of the mirrored cell (x -> d - x): th1' = pi - th2, th2' = pi - th1."""
        return Frame(np.pi - self.th2, np.pi - self.th1, self.s2, -self.c2, self.s1, -self.c1)

    @property
    def s12(self):
        """sin(th1 - th2)."""
        return self.s1 * self.c2 - self.c1 * self.s2

    @property
    def c12(self):
        """cos(th1 - th2)."""
        return self.c1 * self.c2 + self.s1 * self.s2


def chord(f: Frame, l1, l2, d):
    """Components (cx, cy) of c = P2 - P1."""
    return d + l2 * f.c2 - l1 * f.c1, l2 * f.s2 - l1 * f.s1


def polygon_area(f: Frame, l1, l2, d):
    """Area of the polygon hinge1, hinge2, P2, P1 (shoelace); cf. Eq. pin_V."""
    return 0.5 * (d * (l1 * f.s1 + l2 * f.s2) + l1 * l2 * f.s12)


def cell_observables(f: Frame, l1, l2, beta, sb, cb, d, cos_alpha):
    """Everything that follows explicitly from (theta1, theta2, l1, l2, beta); complex-safe.

    Moments are the torques about each hinge (counter-clockwise positive) of the line tension
    at the contact point plus the Laplace pressure (-curvature) on the wetted face:
        M_left = -l1^2 k / 2 - l1 sin psi1,   M_right = l2^2 k / 2 + l2 sin psi2,
    with psi1 = pi + phi_c - beta - th1, psi2 = th2 - phi_c - beta.  They equal -dE/dtheta at
    fixed V whenever sliding sides have contact angle alpha (envelope theorem).
    """
    cx, cy = chord(f, l1, l2, d)
    two_a = np.sqrt(cx * cx + cy * cy)
    curvature = 2 * sb / two_a
    sin_psi1 = ((f.s1 * cb + f.c1 * sb) * cx - (f.c1 * cb - f.s1 * sb) * cy) / two_a
    sin_psi2 = ((f.s2 * cb - f.c2 * sb) * cx - (f.c2 * cb + f.s2 * sb) * cy) / two_a
    flat = beta == 0
    arc = two_a * np.where(flat, 1.0, beta / np.where(flat, 1.0, sb))
    return {
        "cx": cx,
        "cy": cy,
        "two_a": two_a,
        "curvature": curvature,
        "M_left": -0.5 * l1 * l1 * curvature - l1 * sin_psi1,
        "M_right": 0.5 * l2 * l2 * curvature + l2 * sin_psi2,
        "arc_length": arc,
        "energy": arc - cos_alpha * (l1 + l2),
    }


def contact_angles(f: Frame, cx, cy, beta):
    """Contact angles (psi1, psi2), measured inside the liquid from the wetted face (real).

    psi1 + beta is the angle from -e1 (down plate n) to the chord c, turning towards the
    cell (psi1 = pi + phi_c - beta - th1); psi2 + beta the angle from -e2 to -c, turning
    towards the cell (psi2 = th2 - phi_c - beta).  Both angles are taken in (-pi/2, 3pi/2],
    so the branch cut lies where the chord would point straight into the plate's outer face
    and the angles are continuous over every physical state (also when the tips are close
    and the chord turns).
    """
    ang1 = np.arctan2(cx * f.s1 - cy * f.c1, -(cx * f.c1 + cy * f.s1))
    ang2 = np.arctan2(cx * f.s2 - cy * f.c2, cx * f.c2 + cy * f.s2)
    ang1 = np.where(ang1 <= -0.5 * np.pi, ang1 + 2 * np.pi, ang1)
    ang2 = np.where(ang2 <= -0.5 * np.pi, ang2 + 2 * np.pi, ang2)
    return ang1 - beta, ang2 - beta


def segments_cross(f: Frame, d, slack: float):
    """True where plate n (0 -> e1) and plate n+1 ((d,0) -> (d,0)+e2) cross (real).

    s e1 = (d, 0) + t e2 by Cramer's rule; crossing strictly inside both plates, by more than
    ``slack`` (in units of the plate length).  Plates that only touch (s = 1 or t = 1, e.g.
    tips in contact) do not count as crossing.
    """
    det = -f.s12
    with np.errstate(divide="ignore", invalid="ignore"):
        s = d * f.s2 / det
        t = d * f.s1 / det
    return (det != 0) & (s > 0) & (s < 1 - slack) & (t > 0) & (t < 1 - slack)


# --- case 1: pinned on both tips (Eq. pin_V, Eq. pin_a) ----------------------------------
def pinned_beta(f: Frame, V, d, tol):
    """Half-angle of the pinned meniscus, g(beta) = (A - V) / a^2 (real).

    Returns ``beta, sin beta, cos beta, converged``.
    """
    cx, cy = chord(f, 1.0, 1.0, d)
    a2 = 0.25 * (cx * cx + cy * cy)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = (polygon_area(f, 1.0, 1.0, d) - V) / a2
    return inverse_seg_g(G, tol)


def pinned_polish(beta, f: Frame, V, d, tol):
    """One Newton step on R(beta) = A - a^2 g(beta) - V (complex-safe)."""
    cx, cy = chord(f, 1.0, 1.0, d)
    a2 = 0.25 * (cx * cx + cy * cy)
    g, dg = seg_g_dg_of(beta, tol.series_cutoff)
    return beta + (polygon_area(f, 1.0, 1.0, d) - a2 * g - V) / (a2 * dg)


# --- slid on both plates (Eqs. bothdown_V, bothdown_V2, derived again) -------------------
def both_slid(f: Frame, V, d, alpha, cos_alpha, sin_alpha, tol):
    """Contact angle alpha on both plates: closed form (complex-safe).

    The arc's centre is at distance r cos(alpha) from both plate lines, hence (h = (th2-th1)/2,
    s = (th1+th2)/2)
      beta = pi/2 - alpha + h,   phi_c = s - pi/2,
      l2 - l1 = -d cos(s) / cos(h),   2a = d sin(s) - (l1 + l2) sin(h),
    and V = A(l1, l2) - a^2 g(beta) is a quadratic in l1 (linear when th1 = th2).  The
    half-angle sines/cosines come from the frame by half-angle formulas (h in (-pi/2, pi/2),
    s in (0, pi)).

    Returns ``l1, l2, beta, sin beta, cos beta, discriminant``.
    """
    c21 = f.c12  # cos(th2 - th1)
    s21 = -f.s12  # sin(th2 - th1)
    ch = np.sqrt(0.5 * (1 + c21))
    sh = s21 / (2 * ch)
    cp = f.c1 * f.c2 - f.s1 * f.s2  # cos(th1 + th2)
    sp_ = f.s1 * f.c2 + f.c1 * f.s2  # sin(th1 + th2)
    ss = np.sqrt(0.5 * (1 - cp))
    cs = sp_ / (2 * ss)
    beta = 0.5 * np.pi - alpha + 0.5 * (f.th2 - f.th1)
    sb = cos_alpha * ch + sin_alpha * sh  # cos(alpha - h)
    cb = sin_alpha * ch - cos_alpha * sh  # sin(alpha - h)
    G, _ = seg_g_dg(beta, sb, cb, tol.series_cutoff)
    dl = -d * cs / ch
    p = 0.5 * (d * ss - dl * sh)  # a = p - q l1
    q = sh
    qa = -0.5 * s21 - G * q * q
    qb = 0.5 * (d * (f.s1 + f.s2) - dl * s21) + 2 * G * p * q
    qc = 0.5 * d * dl * f.s2 - G * p * p - V
    disc = qb * qb - 4 * qa * qc
    # the root continuous with the linear limit qa -> 0 (qb > 0 in every physical state)
    with np.errstate(invalid="ignore"):
        l1 = -2 * qc / (qb + np.sqrt(disc))
    return l1, l1 + dl, beta, sb, cb, disc


# --- slid on the left plate only (Eqs. leftdown_*, derived again) ------------------------
def _left_slid_parts(beta, f: Frame, V, d, alpha, tol):
    """l(beta), 2a(beta), R(beta) = V_config - V, dR/dbeta and the size of the terms of R.

    Complex-safe; the last output (the sum of the magnitudes of the terms of R) sets the
    round-off floor of R.

    With contact angle alpha on plate n the chord direction is phi_c = beta + th1 + alpha - pi;
    writing c = P2 - P1 in the frame rotated by th1 + alpha + beta gives (x = alpha + beta)
      l sin x = d sin(th1 + x) + sin(x + th1 - th2)                    (Eq. leftdown_lbeta2)
      2a = l cos x - d cos(th1 + x) - cos(th2 - th1 - x)   (Eq. leftdown_lbeta1, sign corrected)
    """
    x = alpha + beta
    sx, cxx = sincos(x)
    # sin/cos of th1 + x and of x + th1 - th2 by the addition theorems
    s1x, c1x = f.s1 * cxx + f.c1 * sx, f.c1 * cxx - f.s1 * sx
    s12, c12 = f.s12, f.c12
    sx12, cx12 = sx * c12 + cxx * s12, cxx * c12 - sx * s12
    num = d * s1x + sx12
    dnum = d * c1x + cx12
    l = num / sx
    dl = (dnum * sx - num * cxx) / (sx * sx)
    two_a = l * cxx - d * c1x - cx12
    dtwo_a = dl * cxx - l * sx + d * s1x + sx12
    A = polygon_area(f, l, 1.0, d)
    dA = 0.5 * (d * f.s1 + s12) * dl
    G, dG = seg_g_dg_of(beta, tol.series_cutoff)
    seg = 0.25 * two_a * two_a * G
    R = A - seg - V
    dR = dA - 0.5 * two_a * dtwo_a * G - 0.25 * two_a * two_a * dG
    return l, two_a, R, dR, np.abs(A) + np.abs(seg) + np.abs(V)


def _beta_at_wetted_length(L, f: Frame, d, alpha):
    """beta in (-alpha, pi - alpha) at which l(beta) = L on the left-slid family (real)."""
    X = d * f.c1 + f.c12 - L
    Y = d * f.s1 + f.s12
    # X sin x + Y cos x = 0  ->  x = atan2(-Y, X) mod pi, taken in [0, pi)
    return np.mod(np.arctan2(-Y, X), np.pi) - alpha


def left_slid(f: Frame, V, d, alpha, tol):
    """Left-slid meniscus by a bracketed, safeguarded Newton iteration on beta (real).

    The bracket is [beta(l = 1), beta(l = 0)] on the family of arcs with contact angle alpha
    on plate n and pinned on the tip of plate n+1.  R(beta) = V_config(beta) - V decreases
    along it; R >= 0 at l = 1 whenever the pinned meniscus has psi1 <= alpha, and R < 0 at
    l = 0 unless the contact line would have to pass below the hinge.

    Returns ``beta, l, has_root, converged``.
    """
    b_lo = _beta_at_wetted_length(1.0, f, d, alpha)
    b_hi = _beta_at_wetted_length(0.0, f, d, alpha)
    _, _, R_lo, dR_lo, _ = _left_slid_parts(b_lo, f, V, d, alpha, tol)
    _, _, R_hi, _, _ = _left_slid_parts(b_hi, f, V, d, alpha, tol)
    has_root = (R_lo >= 0) & (R_hi < 0) & (b_hi > b_lo)
    lo = np.where(has_root, b_lo, 0.0)
    hi = np.where(has_root, b_hi, 1.0)
    # first guess: a Newton step from the depinning end (the root is usually close to it)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = b_lo - R_lo / dR_lo
    beta = np.where((beta >= lo) & (beta <= hi), beta, 0.5 * (lo + hi))
    converged = ~has_root
    for _ in range(tol.max_iter):
        _, _, R, dR, size = _left_slid_parts(beta, f, V, d, alpha, tol)
        pos = R > 0
        lo = np.where(pos, beta, lo)
        hi = np.where(pos, hi, beta)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = beta - R / dR
        inside = (newton >= lo) & (newton <= hi) & np.isfinite(newton)
        beta_new = np.where(inside, newton, 0.5 * (lo + hi))
        step_tol = tol.root_tol * (1 + np.abs(beta_new))
        # converged: a small step, a collapsed bracket, or R at its round-off floor (then the
        # step is noise, and beta is kept; this happens where dR/dbeta is small)
        at_floor = np.abs(R) <= _ROUNDOFF_FACTOR * np.finfo(float).eps * size
        converged |= (np.abs(beta_new - beta) <= step_tol) | (hi - lo <= step_tol) | at_floor
        beta = np.where(has_root & ~at_floor, beta_new, beta)
        if converged.all():
            break
    l, _, _, _, _ = _left_slid_parts(beta, f, V, d, alpha, tol)
    return beta, l, has_root, converged


def left_slid_polish(beta, f: Frame, V, d, alpha, tol):
    """One Newton step on R(beta) (complex-safe: yields the implicit derivative)."""
    _, _, R, dR, _ = _left_slid_parts(beta, f, V, d, alpha, tol)
    beta = beta - R / dR
    l = _left_slid_parts(beta, f, V, d, alpha, tol)[0]
    return beta, l


# --- fallback: straight meniscus, slid on the left plate (paper's Case 5) ----------------
def left_line(f: Frame, V, d):
    """Wetted length of a straight meniscus from P1 = l e1 to the tip of plate n+1."""
    return (V - 0.5 * d * f.s2) / (0.5 * (d * f.s1 + f.s12))


def left_line_moments(f: Frame, l, d, cos_alpha, obs):
    """-dE/dtheta at fixed V of the straight meniscus (complex-safe).

    E = |c| - cos(alpha) l with l(theta) fixed by V = A(l, theta), so
    -dE/dtheta = (tension torque) + p dA/dtheta|_l,  p = (cos psi1 - cos alpha) / (dA/dl),
    a Lagrange multiplier in the role of a pressure (the paper's Case 5 keeps the tension
    torque only, which is not a gradient).
    """
    cos_psi1 = -(obs["cx"] * f.c1 + obs["cy"] * f.s1) / obs["two_a"]
    p = (cos_psi1 - cos_alpha) / (0.5 * (d * f.s1 + f.s12))
    dA1 = 0.5 * l * (d * f.c1 + f.c12)
    dA2 = 0.5 * (d * f.c2 - l * f.c12)
    return obs["M_left"] + p * dA1, obs["M_right"] + p * dA2


def arc_lowest_height(f: Frame, l1, l2, beta, sb, cb, d):
    """Height of the lowest point of the meniscus (real); < 0: it cuts the substrate.

    For 0 < beta <= pi/2 the arc lies inside the disc on its chord, so only cells whose
    chord midpoint is lower than a (or with beta > pi/2) need the exact computation.
    """
    cx, cy = chord(f, l1, l2, d)
    p1y, p2y = l1 * f.s1, l2 * f.s2
    ends = np.minimum(p1y, p2y)
    out = ends.copy()
    half = 0.5 * np.sqrt(cx * cx + cy * cy)
    mid_y = 0.5 * (p1y + p2y)
    check = np.flatnonzero((beta > 0) & ((beta > 0.5 * np.pi) | (mid_y < half)))
    if check.size:
        phi_c = np.arctan2(cy[check], cx[check])
        b = beta[check]
        r = half[check] / sb[check]
        bottom = mid_y[check] + r * (cb[check] * np.cos(phi_c) - 1.0)
        out[check] = np.where(b > np.abs(phi_c), np.minimum(bottom, ends[check]), ends[check])
    return out
