r"""Large-deflection elastica of a pillar with a horizontal tip force (Sec. III.B, Eq. 2Drod).

Model and scales
----------------
A pillar of length :math:`L` and bending stiffness :math:`EI = \pi E R^4/4` (circular section,
:func:`elastocap.derived.pillar_area_moment`) is clamped vertically at its base and loaded at its
free tip by a *horizontal* force of magnitude :math:`F`.  Let :math:`\vartheta(s)` be the angle
of the centreline tangent with the vertical, :math:`s\in[0,L]` the arc length.  Moment balance
on the part :math:`[s,L]` (the horizontal force has lever arm :math:`z(L)-z(s)`, and
:math:`dz = \cos\vartheta\,ds`) gives

.. math::  EI\,\vartheta'' + F\cos\vartheta = 0,\qquad \vartheta(0)=0,\quad \vartheta'(L)=0,

which is Eq. 2Drod with the coefficient corrected from :math:`\tfrac{\pi}{4}R^2E` (a force) to
:math:`EI=\tfrac{\pi}{4}R^4E` (a force times a length squared).  With :math:`\vartheta` measured
from the vertical the tip displacement and the tip elevation are

.. math::  X = \int_0^L \sin\vartheta\,ds, \qquad h = \int_0^L \cos\vartheta\,ds ,

(the paper prints them with :math:`\cos` and :math:`\sin` swapped; see
``docs/errata/derived-and-elastica.md``).

Everything in this module is dimensionless: lengths (``X``, ``h``) in units of :math:`L`, the
force in units of :math:`EI/L^2`.  So ``force = F L**2 / EI`` and ``X = X_dim / L``.  In these
units the small-deflection law is ``force = 3 X`` (i.e. :math:`F = 3EI X/L^3`, the pillar spring
constant :math:`3\pi E R^4/(4L^3)` of Appendix D), and the first correction is
``force = 3 X + (108/35) X**3 + O(X**5)``, ``h = 1 - (3/5) X**2 + O(X**4)``.

Exact solution (elliptic integrals)
-----------------------------------
The first integral is :math:`\vartheta'^2 = 2f(\sin\vartheta_L-\sin\vartheta)` with
:math:`f = FL^2/EI` and :math:`\vartheta_L` the tip angle.  Parametrised by
:math:`\sigma=\sin\vartheta_L` and :math:`k'^2 = \sin^2(\pi/4-\vartheta_L/2) = (1-\sigma)/2`
(the complementary parameter of :math:`m = (1+\sigma)/2`), with Carlson's symmetric integrals
:math:`R_F, R_D`,

.. math::

   \sqrt f &= \sqrt{\tfrac{\sigma}{1+\sigma}}\;R_F\!\left(\tfrac{k'^2}{1+\sigma},\tfrac12,k'^2\right),\\
   X &= \sigma - 2m\,B/\sqrt f,\quad
   B = \tfrac13\left(\tfrac{\sigma}{1+\sigma}\right)^{3/2} k'^2
       R_D\!\left(\tfrac{k'^2}{1+\sigma},\tfrac12,k'^2\right),\\
   h &= \sqrt{2\sigma/f}.

These follow from the Legendre form :math:`\sqrt f = K(m)-F(u_0|m)`,
:math:`X = 1 - 2[E(m)-E(u_0|m)]/\sqrt f`, :math:`\sin u_0 = (1+\sigma)^{-1/2}`
(:func:`elastica_from_tip_angle_legendre`, used as a cross-check) by the substitution
:math:`v = \pi/2-u`; the Carlson form has no cancellation near :math:`X\to0` and keeps
:math:`1-m` exact near :math:`\vartheta_L\to\pi/2`, where the Legendre form loses digits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq
from scipy.optimize.elementwise import find_root
from scipy.special import ellipeinc, ellipkinc, elliprd, elliprf

from elastocap.errors import ConvergenceError, PhysicalLimitError

__all__ = [
    "ElasticaTolerances",
    "DEFAULT_TOLERANCES",
    "SMALL_DEFLECTION_STIFFNESS",
    "CUBIC_STIFFENING_COEFFICIENT",
    "elastica_from_tip_angle",
    "elastica_from_tip_angle_legendre",
    "elastica_exact",
    "elastica_exact_inverse",
    "elastica_shooting",
    "ElasticaTable",
    "tip_force_and_height",
    "tip_force_jacobian",
]

#: Dimensionless small-deflection stiffness: force = 3 X (i.e. F = 3 EI X / L^3).
SMALL_DEFLECTION_STIFFNESS = 3.0
#: Weakly nonlinear correction: force = 3 X + (108/35) X^3 + O(X^5) (derived in the errata).
CUBIC_STIFFENING_COEFFICIENT = 108.0 / 35.0
#: h = 1 - (3/5) X^2 + O(X^4).
_HEIGHT_QUADRATIC_COEFFICIENT = 3.0 / 5.0
# In terms of the force: tip angle = f/2 - (11/240) f^3, X = f/3 - (4/105) f^3, h = 1 - f^2/15
# (all + O(f^5) resp. O(f^4)); used below series_threshold.
_HALF_PI = 0.5 * np.pi
_TIP_ANGLE_MAX = np.nextafter(_HALF_PI, 0.0)


@dataclass(frozen=True)
class ElasticaTolerances:
    """Numerical settings of the elastica solvers, defined once and shared by code and tests.

    Attributes
    ----------
    root_xatol, root_xrtol : float
        Absolute / relative tolerance on the tip angle [rad] in the bracketing root solves
        (Chandrupatla, :func:`scipy.optimize.elementwise.find_root`).
    root_maxiter : int
        Iteration cap of the root solves; exceeding it raises :class:`ConvergenceError`.
    series_threshold : float
        Below this dimensionless force or displacement the weakly nonlinear series
        (``force = 3X + 108/35 X^3``, error ``O(X^5)``, i.e. < 1e-20 relative) replaces the root
        solve, which would otherwise underflow for tiny deflections.
    max_displacement : float
        Largest tip displacement ``|X|`` (units of L) accepted.  ``X -> 1`` needs an infinite
        force (``force ~ (2-sqrt2)^2/(1-X)^2``); beyond ~0.97 the tip angle is within 1e-8 of
        pi/2 and double precision in the tip angle no longer resolves the force to 1e-9.
        Larger requests raise :class:`PhysicalLimitError`.
    max_force : float
        Largest dimensionless force accepted by :func:`elastica_exact` (force 380 gives X = 0.9699).
    shooting_rtol, shooting_atol : float
        ``solve_ivp`` (DOP853) tolerances of the independent shooting solver.
    table_X_max : float
        Default upper end of :class:`ElasticaTable` (covers bundling, |X| ~ D/(2L) ~ 0.25, with
        a wide margin).
    table_size : int
        Default number of table intervals (uniform in ``xi = -ln(1-X)``).
    table_target_error : float
        The table doubles its size until the measured midpoint error is below this.
    table_max_size : int
        Size cap; exceeding it raises :class:`ConvergenceError`.
    table_safety_factor : float
        Stated bound = safety factor x measured maximum midpoint error + ``table_error_floor``.
        For a cubic Hermite interpolant the error in each interval is ``f''''/24 t^2 (D-t)^2``,
        maximal at the midpoint when ``f''''`` is locally constant; the factor covers its
        variation across an interval.
    table_error_floor : float
        Rounding floor added to the stated bound.
    """

    root_xatol: float = 1e-17
    root_xrtol: float = 4.0 * np.finfo(float).eps
    root_maxiter: int = 200
    series_threshold: float = 1e-5
    max_displacement: float = 0.97
    max_force: float = 380.0
    shooting_rtol: float = 1e-13
    shooting_atol: float = 1e-15
    table_X_max: float = 0.95
    table_size: int = 1024
    table_target_error: float = 1e-9
    table_max_size: int = 16384
    table_safety_factor: float = 2.0
    table_error_floor: float = 1e-15


DEFAULT_TOLERANCES = ElasticaTolerances()


# ----------------------------------------------------------------------------------------------
# closed form in the tip angle
# ----------------------------------------------------------------------------------------------
def _tip_state(tip_angle: Any) -> tuple[Any, Any, Any]:
    """Dimensionless (force, X, h) for tip angles in [0, pi/2); complex input allowed (complex step)."""
    th = np.asarray(tip_angle)
    s = np.sin(th)
    kp2 = np.sin(0.25 * np.pi - 0.5 * th) ** 2  # 1 - m, exact near pi/2
    m = 0.5 * (1.0 + s)
    x_arg = kp2 / (1.0 + s)
    w = s / (1.0 + s)
    sqrt_f = np.sqrt(w) * elliprf(x_arg, 0.5, kp2)
    b = w * np.sqrt(w) * kp2 * elliprd(x_arg, 0.5, kp2) / 3.0
    positive = np.real(s) > 0.0
    safe = np.where(positive, sqrt_f, 1.0)
    X = np.where(positive, s - 2.0 * m * b / safe, 0.0)
    h = np.where(positive, np.sqrt(2.0 * s) / safe, 1.0)
    return sqrt_f * sqrt_f, X, h


def _tip_state_derivatives(tip_angle: np.ndarray) -> tuple[np.ndarray, ...]:
    """(force, X, h) and their exact derivatives with respect to the tip angle (complex step)."""
    step = 1e-30
    th = np.asarray(tip_angle, dtype=float)
    f_c, X_c, h_c = _tip_state(th + 1j * step)
    return (
        np.real(f_c), np.real(X_c), np.real(h_c),
        np.imag(f_c) / step, np.imag(X_c) / step, np.imag(h_c) / step,
    )


def elastica_from_tip_angle(tip_angle: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact elastica state for a given tip angle (closed form, Carlson integrals).

    Parameters
    ----------
    tip_angle : array_like
        Angle of the tip tangent with the vertical, :math:`\\vartheta(L)` [rad], in
        ``[0, pi/2)``; negative values give the mirror image.

    Returns
    -------
    force, X, h : ndarray
        Dimensionless tip force ``F L^2/EI``, tip displacement ``X/L`` and tip elevation ``h/L``.
    """
    th = np.asarray(tip_angle, dtype=float)
    if np.any(~np.isfinite(th)) or np.any(np.abs(th) >= _HALF_PI):
        raise PhysicalLimitError("tip angle must be finite with |tip_angle| < pi/2 "
                                 "(a horizontal tip force never turns the tip past horizontal)")
    sign = np.sign(th)
    f, X, h = _tip_state(np.abs(th))
    return sign * f, sign * X, h


def elastica_from_tip_angle_legendre(tip_angle: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Same as :func:`elastica_from_tip_angle`, Legendre form (``ellipkinc``/``ellipeinc``).

    :math:`\\sqrt f = F(u_1|m)`, :math:`X = 1 - 2[E(u_1|m) - m\\sin u_0\\sin u_1]/\\sqrt f`,
    :math:`h = \\sqrt{2\\sin\\vartheta_L/f}` with :math:`m=(1+\\sin\\vartheta_L)/2`,
    :math:`\\tan u_0 = 1/\\sqrt{\\sin\\vartheta_L}` and Legendre's complementary amplitude
    :math:`\\tan u_1 = 1/(k'\\tan u_0)` (so that :math:`F(u_1)=K-F(u_0)`).  An independent
    cross-check of the production (Carlson) form; it loses relative accuracy in ``X`` for
    ``X < 1e-6`` and in all outputs for tip angles within ~1e-6 of pi/2.

    Parameters
    ----------
    tip_angle : array_like
        Tip angle [rad] in ``[0, pi/2)``.

    Returns
    -------
    force, X, h : ndarray
        As in :func:`elastica_from_tip_angle`.
    """
    th = np.asarray(tip_angle, dtype=float)
    s = np.sin(th)
    m = 0.5 * (1.0 + s)
    kp = np.sin(0.25 * np.pi - 0.5 * th)
    u0 = np.arctan2(1.0, np.sqrt(s))
    u1 = np.arctan2(np.sqrt(s), kp)
    sqrt_f = ellipkinc(u1, m)
    e_part = ellipeinc(u1, m) - m * np.sin(u0) * np.sin(u1)
    with np.errstate(invalid="ignore", divide="ignore"):
        X = np.where(s > 0, 1.0 - 2.0 * e_part / sqrt_f, 0.0)
        h = np.where(s > 0, np.sqrt(2.0 * s) / sqrt_f, 1.0)
    return sqrt_f**2, X, h


# ----------------------------------------------------------------------------------------------
# exact solves (root in the tip angle)
# ----------------------------------------------------------------------------------------------
def _solve_tip_angle(residual, target: np.ndarray, tol: ElasticaTolerances, what: str) -> np.ndarray:
    """Vectorised bracketing solve of residual(theta, target) = 0 on [0, pi/2)."""
    lo = np.zeros_like(target)
    hi = np.full_like(target, _TIP_ANGLE_MAX)
    res = find_root(
        residual, (lo, hi), args=(target,),
        tolerances=dict(xatol=tol.root_xatol, xrtol=tol.root_xrtol, fatol=0.0, frtol=0.0),
        maxiter=tol.root_maxiter,
    )
    if not np.all(res.success):
        bad = np.asarray(target)[~np.asarray(res.success)]
        raise ConvergenceError(f"elastica: tip-angle solve for {what} did not converge "
                               f"(first failing value {bad.ravel()[0]!r}, status "
                               f"{np.asarray(res.status)[~np.asarray(res.success)].ravel()[0]})")
    return np.asarray(res.x)


def _check_range(values: np.ndarray, limit: float, what: str) -> None:
    if np.any(~np.isfinite(values)):
        raise ValueError(f"elastica: non-finite {what}")
    if np.any(np.abs(values) >= limit):
        raise PhysicalLimitError(
            f"elastica: |{what}| = {np.max(np.abs(values)):.6g} >= {limit:g}, outside the supported "
            f"range (a horizontal tip force needs force -> infinity as |X| -> 1)")


def elastica_exact(force: Any, tol: ElasticaTolerances = DEFAULT_TOLERANCES
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tip displacement, elevation and angle for a given horizontal tip force (exact, vectorised).

    Parameters
    ----------
    force : array_like
        Dimensionless tip force ``F L^2 / EI`` (signed; the response is odd in the force).
    tol : ElasticaTolerances
        Root-solve settings and range limits.

    Returns
    -------
    X, h, tip_angle : ndarray
        Signed tip displacement ``X/L``, tip elevation ``h/L`` (<= 1) and tip angle [rad].

    Raises
    ------
    PhysicalLimitError
        ``|force| >= tol.max_force``.
    ConvergenceError
        The tip-angle solve failed.
    """
    f_in = np.asarray(force, dtype=float)
    _check_range(f_in, tol.max_force, "force")
    f = np.abs(f_in)
    sign = np.sign(f_in)
    small = f < tol.series_threshold
    th = np.empty_like(f)
    X = np.empty_like(f)
    h = np.empty_like(f)
    fs = f[small]
    th[small] = fs / 2.0 - (11.0 / 240.0) * fs**3
    X[small] = fs / 3.0 - (4.0 / 105.0) * fs**3
    h[small] = 1.0 - fs**2 / 15.0
    if np.any(~small):
        target = np.sqrt(f[~small])
        th_big = _solve_tip_angle(lambda t, q: np.sqrt(_tip_state(t)[0]) - q, target, tol, "force")
        _, X_big, h_big = _tip_state(th_big)
        th[~small], X[~small], h[~small] = th_big, X_big, h_big
    return sign * X, h, sign * th


def elastica_exact_inverse(X: Any, tol: ElasticaTolerances = DEFAULT_TOLERANCES
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tip force, elevation and angle for a given tip displacement (exact, vectorised).

    Parameters
    ----------
    X : array_like
        Signed dimensionless tip displacement ``X/L``, ``|X| < tol.max_displacement``.
    tol : ElasticaTolerances
        Root-solve settings and range limits.

    Returns
    -------
    force, h, tip_angle : ndarray
        Signed dimensionless force ``F L^2/EI``, elevation ``h/L`` and tip angle [rad].
    """
    X_in = np.asarray(X, dtype=float)
    _check_range(X_in, tol.max_displacement, "X")
    r = np.abs(X_in)
    sign = np.sign(X_in)
    small = r < tol.series_threshold
    f = np.empty_like(r)
    h = np.empty_like(r)
    th = np.empty_like(r)
    rs = r[small]
    f[small] = SMALL_DEFLECTION_STIFFNESS * rs + CUBIC_STIFFENING_COEFFICIENT * rs**3
    h[small] = 1.0 - _HEIGHT_QUADRATIC_COEFFICIENT * rs**2
    fs = f[small]
    th[small] = fs / 2.0 - (11.0 / 240.0) * fs**3
    if np.any(~small):
        th_big = _solve_tip_angle(lambda t, x: _tip_state(t)[1] - x, r[~small], tol, "X")
        f_big, _, h_big = _tip_state(th_big)
        f[~small], h[~small], th[~small] = f_big, h_big, th_big
    return sign * f, h, sign * th


def _exact_ratio_and_height(r: np.ndarray, tol: ElasticaTolerances,
                            derivatives: bool = False) -> tuple[np.ndarray, ...]:
    """g = force/X, h (and dforce/dX, dh/dX) at displacements r >= 0 by the exact route."""
    _check_range(r, tol.max_displacement, "X")
    small = r < tol.series_threshold
    g = np.empty_like(r)
    h = np.empty_like(r)
    dF = np.empty_like(r)
    dh = np.empty_like(r)
    rs = r[small]
    g[small] = SMALL_DEFLECTION_STIFFNESS + CUBIC_STIFFENING_COEFFICIENT * rs**2
    h[small] = 1.0 - _HEIGHT_QUADRATIC_COEFFICIENT * rs**2
    dF[small] = SMALL_DEFLECTION_STIFFNESS + 3.0 * CUBIC_STIFFENING_COEFFICIENT * rs**2
    dh[small] = -2.0 * _HEIGHT_QUADRATIC_COEFFICIENT * rs
    if np.any(~small):
        rb = r[~small]
        th = _solve_tip_angle(lambda t, x: _tip_state(t)[1] - x, rb, tol, "X")
        if derivatives:
            f, X, hb, df, dX, dhb = _tip_state_derivatives(th)
            dF[~small] = df / dX
            dh[~small] = dhb / dX
        else:
            f, X, hb = _tip_state(th)
        g[~small] = f / rb
        h[~small] = hb
    if derivatives:
        return g, h, dF, dh
    return g, h


# ----------------------------------------------------------------------------------------------
# independent route: shooting
# ----------------------------------------------------------------------------------------------
def _shoot_from_tip(tip_angle: float, f: float, tol: ElasticaTolerances) -> tuple[np.ndarray, float]:
    """Integrate from the free tip (theta = tip_angle, theta' = 0) towards the base.

    State [theta, theta', x, z] with x, z accumulated from the tip.  Integration stops early
    if theta reaches 0 at some s* > 0.  Returns (state at the stopping point, s*) with s* = 0
    when the base was reached.
    """
    def rhs(s, y):
        return [y[1], -f * np.cos(y[0]), np.sin(y[0]), np.cos(y[0])]

    def reaches_vertical(s, y):
        return y[0]

    reaches_vertical.terminal = True
    sol = solve_ivp(rhs, (1.0, 0.0), [tip_angle, 0.0, 0.0, 0.0], method="DOP853",
                    rtol=tol.shooting_rtol, atol=tol.shooting_atol, events=reaches_vertical)
    if sol.status < 0:
        raise ConvergenceError(f"elastica shooting: integration failed ({sol.message})")
    if sol.status == 1:
        return sol.y_events[0][0], float(sol.t_events[0][0])
    return sol.y[:, -1], 0.0


def _shooting_residual(tip_angle: float, f: float, tol: ElasticaTolerances) -> float:
    """theta(0) if theta > 0 on (0, 1], else -s* (first arc length where theta hits 0).

    Continuous and increasing in the tip angle; it selects the physical branch with
    0 <= theta <= tip angle (loop solutions that swing through theta = 0 are excluded).
    """
    if tip_angle <= 0.0:
        return -1.0
    y, s_star = _shoot_from_tip(tip_angle, f, tol)
    return -s_star if s_star > 0.0 else float(y[0])


def elastica_shooting(force: Any, tol: ElasticaTolerances = DEFAULT_TOLERANCES
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Independent solution of Eq. 2Drod by shooting (for tests; slow, loops over entries).

    The unknown is the tip angle: integrate ``theta'' = -f cos(theta)`` from the free tip
    (``theta'(1) = 0``) to the base and find, by Brent's method on ``[0, pi/2]``, the tip angle
    with ``theta(0) = 0`` (residual :func:`_shooting_residual`: ``-1`` at tip angle 0, ``pi/2``
    at tip angle pi/2, where the straight horizontal rod is an equilibrium).  Shooting from the
    tip is well conditioned for large forces (the backward map expands).  Uses no elliptic
    integral.

    Parameters
    ----------
    force : array_like
        Dimensionless tip force ``F L^2/EI``.
    tol : ElasticaTolerances
        ``shooting_rtol``, ``shooting_atol`` of the DOP853 integration.

    Returns
    -------
    X, h, tip_angle : ndarray
        As in :func:`elastica_exact`.
    """
    f_in = np.asarray(force, dtype=float)
    X = np.zeros_like(f_in)
    h = np.ones_like(f_in)
    th = np.zeros_like(f_in)
    for idx in np.ndindex(f_in.shape):
        f = abs(float(f_in[idx]))
        if f == 0.0:
            continue
        tip = brentq(_shooting_residual, 0.0, _HALF_PI, args=(f, tol),
                     xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=500)
        y0, _ = _shoot_from_tip(tip, f, tol)
        sgn = np.sign(f_in[idx])
        X[idx] = -sgn * y0[2]  # x accumulated from tip to base is -X
        h[idx] = -y0[3]
        th[idx] = sgn * tip
    return X, h, th


# ----------------------------------------------------------------------------------------------
# table
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _TableErrors:
    force: float
    height: float
    dforce: float
    dheight: float


class ElasticaTable:
    """Precomputed, accuracy-controlled force-displacement law of the elastica.

    Interpolated quantities are ``G = ln(force/X)`` and ``H = ln(h)`` as functions of
    ``xi = -ln(1 - X)`` on a uniform ``xi`` grid, by cubic Hermite interpolation with the exact
    node derivatives (complex-step differentiation of the closed form).  Both are smooth and
    slowly varying in ``xi`` (``G ~ ln3 + 36/35 X^2`` near 0 and ``~ 2 xi + const`` near
    ``X -> 1``), so a few hundred nodes give ~1e-11.  The table is built once; evaluation is a
    gather and two Horner polynomials, cheap enough for every time step.

    After construction the error is *measured* against the exact solution at the midpoint of
    every interval (where the Hermite error ``f''''/24 t^2(Delta-t)^2`` peaks; derivative errors
    at ``t = Delta(1/2 -+ sqrt3/6)``, where theirs peak); if it exceeds
    ``tol.table_target_error`` the size is doubled.  Displacements beyond ``X_max``
    (up to ``tol.max_displacement``) fall back to the exact solve.

    Parameters
    ----------
    X_max : float, optional
        Upper end of the table (units of L); default ``tol.table_X_max`` (0.95).
    n : int, optional
        Initial number of intervals; default ``tol.table_size``.
    tol : ElasticaTolerances
        Settings.

    Attributes
    ----------
    interpolation_error : float
        Stated bound on the relative error of ``force`` and ``height`` anywhere in
        ``[0, X_max]``: ``table_safety_factor * max(measured midpoint errors) + table_error_floor``.
    derivative_error : float
        Same for ``dforce_dX`` (relative) and ``dheight_dX`` (absolute).
    measured : _TableErrors
        The raw maximum midpoint errors (force, height relative; dforce relative; dheight absolute).
    n : int
        Final number of intervals.
    """

    def __init__(self, X_max: float | None = None, n: int | None = None,
                 tol: ElasticaTolerances = DEFAULT_TOLERANCES) -> None:
        self.tol = tol
        self.X_max = float(tol.table_X_max if X_max is None else X_max)
        if not 0.0 < self.X_max < tol.max_displacement:
            raise PhysicalLimitError(f"ElasticaTable: X_max must lie in (0, {tol.max_displacement})")
        size = int(tol.table_size if n is None else n)
        while True:
            self._build(size)
            self.measured = self._measure()
            worst = max(self.measured.force, self.measured.height)
            if worst <= tol.table_target_error:
                break
            if 2 * size > tol.table_max_size:
                raise ConvergenceError(
                    f"ElasticaTable: midpoint error {worst:.3g} > target {tol.table_target_error:g} "
                    f"at the maximum size {size}")
            size *= 2
        self.n = size
        self.interpolation_error = (tol.table_safety_factor * max(self.measured.force, self.measured.height)
                                    + tol.table_error_floor)
        self.derivative_error = (tol.table_safety_factor * max(self.measured.dforce, self.measured.dheight)
                                 + tol.table_error_floor)

    # -- construction ---------------------------------------------------------------------------
    @staticmethod
    def _node_values(X: np.ndarray, tol: ElasticaTolerances) -> tuple[np.ndarray, ...]:
        """G, H, dG/dxi, dH/dxi at X (X[0] may be 0), exact."""
        G = np.empty_like(X)
        H = np.empty_like(X)
        dG = np.empty_like(X)
        dH = np.empty_like(X)
        zero = X == 0.0
        G[zero], H[zero], dG[zero], dH[zero] = np.log(SMALL_DEFLECTION_STIFFNESS), 0.0, 0.0, 0.0
        Xp = X[~zero]
        th = _solve_tip_angle(lambda t, x: _tip_state(t)[1] - x, Xp, tol, "X")
        f, Xc, h, df, dX, dh = _tip_state_derivatives(th)
        # use the solved curve point (Xc == Xp to ~1 ulp); chain rule to xi = -ln(1-X)
        G[~zero] = np.log(f / Xc)
        H[~zero] = np.log(h)
        dX_dxi = 1.0 - Xc
        dG[~zero] = (df / f - dX / Xc) / dX * dX_dxi
        dH[~zero] = dh / h / dX * dX_dxi
        return G, H, dG, dH

    def _build(self, size: int) -> None:
        xi_max = -np.log1p(-self.X_max)
        xi = np.linspace(0.0, xi_max, size + 1)
        X = -np.expm1(-xi)
        X[0] = 0.0
        G, H, dG, dH = self._node_values(X, self.tol)
        sG = CubicHermiteSpline(xi, G, dG)
        sH = CubicHermiteSpline(xi, H, dH)
        # PPoly coefficients, shape (4, size): c0 t^3 + c1 t^2 + c2 t + c3; store (size, 8)
        self._coef = np.ascontiguousarray(np.concatenate([sG.c.T, sH.c.T], axis=1))
        self._xi_nodes = xi
        self._dxi = xi[1] - xi[0]
        self._inv_dxi = 1.0 / self._dxi
        self._xi_max = xi_max
        self._size = size

    def _measure(self) -> _TableErrors:
        """Maximum errors against the exact solution where the Hermite error peaks.

        The value error ``f''''/24 t^2 (Delta-t)^2`` peaks at the interval midpoints; its
        derivative ``f''''/12 t (Delta-t)(Delta-2t)`` vanishes there and peaks at
        ``t = Delta (1/2 -+ sqrt(3)/6)``, where the derivative errors are measured.
        """
        left = self._xi_nodes[:-1]
        X_mid = -np.expm1(-(left + 0.5 * self._dxi))
        g_ex, h_ex = _exact_ratio_and_height(X_mid, self.tol)
        g_tab, h_tab = self._interp(X_mid)
        offsets = (0.5 - np.sqrt(3.0) / 6.0, 0.5 + np.sqrt(3.0) / 6.0)
        xi_d = np.concatenate([left + o * self._dxi for o in offsets])
        X_d = np.minimum(-np.expm1(-xi_d), self.X_max)
        _, _, dF_ex, dh_ex = _exact_ratio_and_height(X_d, self.tol, derivatives=True)
        _, _, dF_tab, dh_tab = self._interp(X_d, derivatives=True)
        return _TableErrors(
            force=float(np.max(np.abs(g_tab / g_ex - 1.0))),
            height=float(np.max(np.abs(h_tab / h_ex - 1.0))),
            dforce=float(np.max(np.abs(dF_tab / dF_ex - 1.0))),
            dheight=float(np.max(np.abs(dh_tab - dh_ex))),
        )

    # -- evaluation -----------------------------------------------------------------------------
    def _interp(self, r: np.ndarray, derivatives: bool = False) -> tuple[np.ndarray, ...]:
        """g = force/X and h (and dforce/dX, dh/dX) for 0 <= r <= X_max, from the table."""
        xi = -np.log1p(-r)
        idx = np.minimum((xi * self._inv_dxi).astype(np.intp), self._size - 1)
        t = xi - self._xi_nodes[idx]
        c = self._coef[idx]
        G = ((c[..., 0] * t + c[..., 1]) * t + c[..., 2]) * t + c[..., 3]
        H = ((c[..., 4] * t + c[..., 5]) * t + c[..., 6]) * t + c[..., 7]
        g = np.exp(G)
        h = np.exp(H)
        if not derivatives:
            return g, h
        dG = (3.0 * c[..., 0] * t + 2.0 * c[..., 1]) * t + c[..., 2]
        dH = (3.0 * c[..., 4] * t + 2.0 * c[..., 5]) * t + c[..., 6]
        dxi_dX = 1.0 / (1.0 - r)
        dF = g * (1.0 + r * dG * dxi_dX)  # d(g r)/dr
        dh = h * dH * dxi_dX
        return g, h, dF, dh

    def _ratio_and_height(self, r: np.ndarray, derivatives: bool = False) -> tuple[np.ndarray, ...]:
        """Table inside [0, X_max], exact solve outside (up to tol.max_displacement)."""
        if r.size == 0 or r.max() <= self.X_max:
            return self._interp(r, derivatives)
        inside = r <= self.X_max
        out = [np.empty_like(r) for _ in range(4 if derivatives else 2)]
        for arr, val in zip(out, self._interp(r[inside], derivatives)):
            arr[inside] = val
        for arr, val in zip(out, _exact_ratio_and_height(r[~inside], self.tol, derivatives)):
            arr[~inside] = val
        return tuple(out)

    def force(self, X: Any) -> np.ndarray:
        """Dimensionless tip force ``F L^2/EI`` at signed displacement ``X/L`` (odd in X)."""
        Xa = np.asarray(X, dtype=float)
        g, _ = self._ratio_and_height(np.abs(Xa))
        return g * Xa

    def height(self, X: Any) -> np.ndarray:
        """Dimensionless tip elevation ``h/L`` at displacement ``X/L`` (even in X)."""
        Xa = np.asarray(X, dtype=float)
        return self._ratio_and_height(np.abs(Xa))[1]

    def dforce_dX(self, X: Any) -> np.ndarray:
        """Tangent stiffness ``d force / d X`` (dimensionless, even in X; 3 at X = 0)."""
        Xa = np.asarray(X, dtype=float)
        return self._ratio_and_height(np.abs(Xa), derivatives=True)[2]

    def dheight_dX(self, X: Any) -> np.ndarray:
        """``d h / d X`` (odd in X; ``-6/5 X`` for small X)."""
        Xa = np.asarray(X, dtype=float)
        return np.sign(Xa) * self._ratio_and_height(np.abs(Xa), derivatives=True)[3]

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return (f"ElasticaTable(X_max={self.X_max}, n={self.n}, "
                f"interpolation_error={self.interpolation_error:.2e}, "
                f"derivative_error={self.derivative_error:.2e})")


# ----------------------------------------------------------------------------------------------
# vectorised pillar interface (Eq. 2ddynamics)
# ----------------------------------------------------------------------------------------------
def _displacement_vectors(X_vec: Any) -> tuple[np.ndarray, np.ndarray]:
    Xv = np.asarray(X_vec, dtype=float)
    if Xv.ndim == 0 or Xv.shape[-1] != 2:
        raise ValueError("tip displacement vectors must have shape (..., 2)")
    r = np.hypot(Xv[..., 0], Xv[..., 1])
    return Xv, r


def tip_force_and_height(X_vec: Any, table: ElasticaTable | None = None,
                         tol: ElasticaTolerances = DEFAULT_TOLERANCES
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Elastic tip force vectors and tip elevations of many pillars (Eq. 2Drod, Eq. 2ddynamics).

    Parameters
    ----------
    X_vec : array_like, shape (..., 2)
        Tip displacement vectors relative to the bases, in units of L.
    table : ElasticaTable, optional
        Precomputed table (fast path).  ``None`` uses the exact root solve (slow; reference).
    tol : ElasticaTolerances
        Used by the exact path.

    Returns
    -------
    F_b : ndarray, shape (..., 2)
        Elastic force ``|F_b| X/|X|`` in units of EI/L^2 (the bending resistance term of
        Eq. 2ddynamics; it points along X, zero for a vertical pillar).
    h : ndarray, shape (...)
        Tip elevations in units of L.
    """
    Xv, r = _displacement_vectors(X_vec)
    if table is None:
        g, h = _exact_ratio_and_height(r, tol)
    else:
        g, h = table._ratio_and_height(r)
    return g[..., None] * Xv, h


def tip_force_jacobian(X_vec: Any, table: ElasticaTable | None = None,
                       tol: ElasticaTolerances = DEFAULT_TOLERANCES
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of :func:`tip_force_and_height` with respect to the displacement vectors.

    With ``F_b = g(r) X``, ``g = force/r``:
    ``dF_b_i/dX_j = g delta_ij + (dforce/dr - g) X_i X_j / r^2`` and ``grad h = h'(r) X / r``.

    Parameters
    ----------
    X_vec : array_like, shape (..., 2)
        Tip displacement vectors in units of L.
    table : ElasticaTable, optional
        Fast path; ``None`` uses the exact solve with exact (complex-step) derivatives.
    tol : ElasticaTolerances
        Used by the exact path.

    Returns
    -------
    jac : ndarray, shape (..., 2, 2)
        ``dF_b/dX`` (dimensionless stiffness matrix; ``3 I`` at X = 0).
    grad_h : ndarray, shape (..., 2)
        ``dh/dX``.
    """
    Xv, r = _displacement_vectors(X_vec)
    if table is None:
        g, h, dF, dh = _exact_ratio_and_height(r, tol, derivatives=True)
    else:
        g, h, dF, dh = table._ratio_and_height(r, derivatives=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_r = np.where(r > 0.0, 1.0 / np.where(r > 0.0, r, 1.0), 0.0)
    unit = Xv * inv_r[..., None]
    jac = (g[..., None, None] * np.eye(2)
           + (dF - g)[..., None, None] * unit[..., :, None] * unit[..., None, :])
    grad_h = dh[..., None] * unit
    return jac, grad_h
