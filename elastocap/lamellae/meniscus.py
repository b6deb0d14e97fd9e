r"""Capillary meniscus between two hinged rigid plates: shape, energy and moments.

Scales and dimensionless groups
-------------------------------
Lengths are scaled by the plate height L, areas (liquid volume per unit depth) by L^2,
energies (per unit depth) by sigma L and moments (per unit depth) by sigma L, with sigma the
surface tension.  The geometry is then fixed by ``d = D / L`` (paper: D = 10 um, L = 40 um,
d = 0.25) and by the critical (receding) contact angle ``alpha`` (radians), which the paper
does not give (see ``docs/errata/lamellae.md`` for the value we recommend).  Gravity (Bond
number ~1e-5) and viscous pressure (M_mu / M_sigma ~ 1e-3) are neglected (paper Sec. II.B),
so the liquid-air interface is a circular arc.

Geometry and sign conventions
-----------------------------
Cell n lies between plate n (hinge at x = 0) and plate n+1 (hinge at x = d).  Plate i is a
rigid segment of unit length at angle ``theta_i`` with the horizontal (vertical = pi/2; a
plate leaning towards +x has theta < pi/2).  The liquid wets plate n's right face up to the
distance ``L_wet_left = l1`` from its hinge and plate n+1's left face up to
``L_wet_right = l2``; l = 1 means "pinned at the tip".  The arc joining the two contact
points subtends ``2 * half_angle`` (= 2 beta) at its centre:

* beta > 0: concave up (sagging, liquid below the air pressure, plates attract),
* beta = 0: flat, beta < 0: concave down (bulging).

``radius`` r = a / sin(beta) is signed the same way (+inf when flat), with 2a the chord;
``curvature`` = 1/r.  Contact angles ``psi`` are measured inside the liquid, from the wetted
part of the face to the interface.

Energy (per cell, dimensionless)::

    E = arc_length - cos(alpha) * (L_wet_left + L_wet_right)

On a pinned side the wetted length is fixed at 1, so its term is a constant (-cos alpha);
keeping it makes E continuous at depinning and changes no moment.

Moments: ``M_left``, ``M_right`` are the generalized forces ``M = -dE/dtheta`` at fixed V on
the cell's left plate n and right plate n+1; positive M increases theta (counter-clockwise
torque about the hinge).  They equal the torque of the line tension at the contact point plus
the Laplace pressure -curvature on the wetted face,

    M_left  = -l1^2 / (2 r) - l1 sin(psi1),      M_right = l2^2 / (2 r) + l2 sin(psi2),

which is exactly the paper's M_n, M_{n+1} (Eqs. pin_M1/pin_M2, bothdown_M1/M2, leftdown_M1/M2,
rightdown_M1/M2): the paper's M is the same generalized force.  Its Eq. 1storder therefore has
a sign slip; with the hinge energy (k_b / 2) (theta - pi/2)^2 (k_b = k / (sigma L)) the gradient
flow of the total energy is

    tau_m dtheta_n/dt = -(theta_n - pi/2) + M_n / k_b,

(C = tau_m k, Appendix C), not ``... + k(theta - pi/2) + sigma L M_n = 0``.  See
``docs/errata/lamellae.md``.

Contact-line rule and cases
---------------------------
A contact line stays pinned at a plate tip while its contact angle is >= alpha, otherwise it
slides down the face with contact angle exactly alpha (receding only; it never climbs past the
tip).  Equivalently the state minimises E at fixed V subject to l1, l2 <= 1 (KKT: dE/dl =
cos(psi) - cos(alpha)), so it is a function of (theta_n, theta_{n+1}, V_n) alone.  Codes
(``CASES``; the paper's Fig. 2(b) panels where they correspond):

====  =====================  =====================================================================
code  name                   state
====  =====================  =====================================================================
0     dry                    V <= 0: no liquid, zero moments, zero arc length
1     pinned_concave_up      pinned on both tips, beta > 0                (Fig. 2b1, Eq. pin_V)
2     pinned_flat            pinned, |beta| <= flat_tol                   (Fig. 2b2)
3     pinned_concave_down    pinned, beta < 0                             (Fig. 2b3)
4     slid_both              psi = alpha on both plates           (Eqs. bothdown_V, bothdown_V2)
5     slid_left              psi = alpha on plate n, pinned on n+1         (Eq_S:leftdown_V)
6     slid_right             pinned on plate n, psi = alpha on n+1         (Eq_S:rightdown_V)
7     line_slid_left         straight-line fallback, slid on plate n      (Appendix B, Case 5)
8     line_slid_right        straight-line fallback, slid on plate n+1    (Appendix B, Case 6)
9     touchdown              meniscus would reach the substrate; only with ``on_touchdown="zero"``
====  =====================  =====================================================================

Cases 1-3 are one smooth branch (moments continuous through beta = 0); depinning (1-3 -> 4-6)
is continuous in the moments but not in their derivatives (the stiffness jumps).  The arc
families used here cover every configuration with the contact line above the hinge, so the
straight-line fallbacks 7-8 are a last resort that sampling of non-crossing plates never
reaches (tests/lamellae/test_meniscus.py); they are kept, energy-consistent, for robustness.

Perfectly wetting liquids
-------------------------
``alpha = 0`` is allowed and needs no special case: the closed forms and root solves are
analytic in alpha on a neighbourhood of 0 (the slid arc is then tangent to the face, beta =
pi/2 + (th2 - th1)/2 on both-slid cells, r = d/2 between vertical plates), and by the envelope
theorem dE/dalpha = sin(alpha) (l1 + l2) at fixed (theta, V), so within a case the moments
change only by O(alpha^2) as alpha -> 0 (the case boundaries by O(alpha)).  Derivation and
numbers: ``docs/errata/lamellae.md`` section 11; tests: ``tests/lamellae/test_wetting.py``.

A state with no meniscus raises :class:`~elastocap.errors.PhysicalLimitError`: plates that
cross each other, or a meniscus that would cut the substrate (its contact line below a hinge
or its arc below y = 0), unless ``on_touchdown="zero"``.  Non-convergence raises
:class:`~elastocap.errors.ConvergenceError` naming the cells.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import scipy.sparse as sp

from elastocap.lamellae import _meniscus_kernels as _k

from elastocap.errors import ConvergenceError, PhysicalLimitError

__all__ = [
    "CASES",
    "CASE_CODES",
    "MeniscusTolerances",
    "CellState",
    "CellDerivatives",
    "cell_state",
    "cell_state_derivatives",
    "plate_moments",
    "plate_moments_jacobian",
]

CASES: dict[int, str] = {
    0: "dry",
    1: "pinned_concave_up",
    2: "pinned_flat",
    3: "pinned_concave_down",
    4: "slid_both",
    5: "slid_left",
    6: "slid_right",
    7: "line_slid_left",
    8: "line_slid_right",
    9: "touchdown",
}
CASE_CODES: dict[str, int] = {name: code for code, name in CASES.items()}

_DRY, _UP, _FLAT, _DOWN, _BOTH, _LEFT, _RIGHT, _LINE_L, _LINE_R, _TOUCH = range(10)
_PINNED = (_UP, _FLAT, _DOWN)


@dataclass(frozen=True)
class MeniscusTolerances:
    """Numerical settings of the meniscus solver (all have defaults; pass one through).

    Attributes
    ----------
    root_tol
        A root is converged when the Newton step is below ``root_tol * (1 + |x|)`` (or, in the
        bracketed one-side-slid solve, when the bracket is that small or the residual is at
        its round-off floor).
    max_iter
        Maximum number of iterations of any root solve.
    series_cutoff
        |beta| below which the segment function g(beta) = beta csc^2 beta - cot beta and its
        derivative use their Taylor series (the closed form loses digits to cancellation).
    case_tol
        Slack (radians, and in lengths / L) on the tests psi >= alpha and l <= 1 that select
        the case, and on the plate-crossing test, so that states exactly at a boundary (a
        case switch, tips in contact) are not rejected by round-off.
    flat_tol
        A pinned meniscus with |beta| <= flat_tol is reported as ``pinned_flat``.
    complex_step
        Imaginary step of the complex-step derivatives in :func:`cell_state_derivatives`;
        keep it tiny (<= 1e-20): the kernels expand sin/cos to first order in it.
    """

    root_tol: float = 1e-13
    max_iter: int = 60
    series_cutoff: float = 0.3
    case_tol: float = 1e-12
    flat_tol: float = 1e-12
    complex_step: float = 1e-30


@dataclass(frozen=True)
class CellState:
    """State of every cell; each field is an ndarray of the broadcast input shape.

    Attributes
    ----------
    case : int array, codes of :data:`CASES`
    M_left, M_right : moments -dE/dtheta on plate n and plate n+1 (units sigma L)
    L_wet_left, L_wet_right : wetted lengths on plate n's right face, plate n+1's left face
    radius : signed arc radius r = a / sin(beta) (> 0 concave up; inf when flat)
    curvature : 1 / r (0 when flat); the liquid pressure is -curvature (units sigma / L)
    half_angle : beta, half the angle subtended by the arc
    arc_length : length of the liquid-air interface, 2 a beta / sin(beta)
    energy : E = arc_length - cos(alpha) (L_wet_left + L_wet_right)
    contact_angle_left, contact_angle_right : psi on plate n and plate n+1 (radians)
    """

    case: np.ndarray
    M_left: np.ndarray
    M_right: np.ndarray
    L_wet_left: np.ndarray
    L_wet_right: np.ndarray
    radius: np.ndarray
    curvature: np.ndarray
    half_angle: np.ndarray
    arc_length: np.ndarray
    energy: np.ndarray
    contact_angle_left: np.ndarray
    contact_angle_right: np.ndarray


@dataclass(frozen=True)
class CellDerivatives:
    """Partial derivatives of a cell's outputs with respect to (theta_left, theta_right, V).

    ``dM_left[..., j]`` with j = 0, 1, 2 for d/dtheta_left, d/dtheta_right, d/dV; likewise
    ``dM_right``, ``darc_length``.  Derivatives are those of the case the cell is in (at a case
    boundary, the one-sided derivative of the reported case).
    """

    state: CellState
    dM_left: np.ndarray
    dM_right: np.ndarray
    darc_length: np.ndarray


# ------------------------------------------------------------------------------------------
def _cell_label(flat_index: np.ndarray, shape: tuple[int, ...], limit: int = 8) -> str:
    """Human-readable list of the (multi-)indices of offending cells."""
    flat_index = np.asarray(flat_index)
    if shape == ():
        return "the (single) cell"
    cells = [np.unravel_index(int(i), shape) for i in flat_index[:limit]]
    text = ", ".join(str(tuple(int(j) for j in c)) if len(c) != 1 else str(int(c[0])) for c in cells)
    more = f" and {flat_index.size - limit} more" if flat_index.size > limit else ""
    return f"cell(s) {text}{more}"


class _Contact:
    """Per-cell d, alpha, cos(alpha), sin(alpha) (scalars stay scalars: no trig per cell)."""

    __slots__ = ("d", "alpha", "ca", "sa", "scalar")

    def __init__(self, d, alpha, ca, sa):
        self.d, self.alpha, self.ca, self.sa = d, alpha, ca, sa
        self.scalar = np.ndim(d) == 0 and np.ndim(alpha) == 0

    @classmethod
    def of(cls, d, alpha, size: int) -> "_Contact":
        d = np.asarray(d, dtype=float)
        alpha = np.asarray(alpha, dtype=float)
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(alpha))):
            raise ValueError("d and alpha must be finite")
        if np.any(d <= 0):
            raise ValueError("d = D/L must be positive")
        if np.any((alpha < 0) | (alpha >= np.pi / 2)):
            raise ValueError("alpha (receding contact angle, radians) must lie in [0, pi/2)")
        if d.size == 1 and alpha.size == 1:
            d, alpha = float(d.reshape(())), float(alpha.reshape(()))
            return cls(d, alpha, np.cos(alpha), np.sin(alpha))
        d = np.broadcast_to(d.reshape(-1), (size,))
        alpha = np.broadcast_to(alpha.reshape(-1), (size,))
        return cls(d, alpha, np.cos(alpha), np.sin(alpha))

    def take(self, idx) -> "_Contact":
        if self.scalar:
            return self
        return _Contact(self.d[idx], self.alpha[idx], self.ca[idx], self.sa[idx])

    def tile(self, reps: int) -> "_Contact":
        if self.scalar:
            return self
        return _Contact(*(np.tile(x, reps) for x in (self.d, self.alpha, self.ca, self.sa)))


def _prepare(theta_left, theta_right, V, d, alpha):
    """Broadcast the inputs (d and alpha included) and flatten the per-cell arrays."""
    shape = np.broadcast_shapes(*(np.shape(x) for x in (theta_left, theta_right, V, d, alpha)))
    th1, th2, vol = (
        np.broadcast_to(np.asarray(x, dtype=float), shape).reshape(-1)
        for x in (theta_left, theta_right, V)
    )
    for name, x in (("theta_left", th1), ("theta_right", th2), ("V", vol)):
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name} must be finite")
    dd = np.broadcast_to(np.asarray(d, dtype=float), shape) if np.size(d) > 1 else d
    aa = np.broadcast_to(np.asarray(alpha, dtype=float), shape) if np.size(alpha) > 1 else alpha
    return shape, th1, th2, vol, _Contact.of(dd, aa, th1.size)


def _solve(f: _k.Frame, V, ct: _Contact, tol: MeniscusTolerances, shape, on_touchdown: str):
    """Select the case of every (flattened) cell.

    Returns (case, l1, l2, beta, sin beta, cos beta, psi1, psi2).  The candidates are tried
    cheapest first: slid on both plates (closed form), pinned (Newton), slid on one plate
    (bracketed Newton), straight line.  At most one candidate obeys the contact-line rule
    (tests/lamellae/test_meniscus.py::test_contact_line_rule_has_exactly_one_solution), so the order
    only matters for speed and, within case_tol, at case boundaries.
    """
    n = V.size
    case = np.zeros(n, dtype=np.int64)
    l1, l2, beta, sb = (np.zeros(n) for _ in range(4))
    cb = np.ones(n)
    psi1, psi2 = np.full(n, np.nan), np.full(n, np.nan)
    wet = np.flatnonzero(V > 0)
    if wet.size == 0:
        return case, l1, l2, beta, sb, cb, psi1, psi2
    all_wet = wet.size == n
    fw = f if all_wet else f.take(wet)
    v = V if all_wet else V[wet]
    cw = ct if all_wet else ct.take(wet)
    m = wet.size
    alpha_w = np.broadcast_to(cw.alpha, (m,))

    crossing = _k.segments_cross(fw, cw.d, tol.case_tol)
    if crossing.any():
        raise PhysicalLimitError(
            "plates interpenetrate (no meniscus between crossing plates) at "
            + _cell_label(wet[crossing], shape)
        )

    # 1) slid on both plates: closed form (Eqs. bothdown_V, bothdown_V2)
    wl1, wl2, wbeta, wsb, wcb, disc = _k.both_slid(fw, v, cw.d, cw.alpha, cw.ca, cw.sa, tol)
    cand = (disc >= 0) & (wl1 <= 1 + tol.case_tol) & (wl2 <= 1 + tol.case_tol)
    both_ok = cand & (wl1 > 0) & (wl2 > 0)
    touch = cand & ~both_ok  # a contact line would have to pass below a hinge
    wcase = np.full(m, _BOTH)
    wpsi1, wpsi2 = alpha_w.copy(), alpha_w.copy()

    rest = np.flatnonzero(~cand)
    if rest.size:
        if rest.size == m:  # typical when every cell is pinned: no copies
            fr, vr, cr, alpha_r = fw, v, cw, alpha_w
        else:
            fr, vr, cr, alpha_r = fw.take(rest), v[rest], cw.take(rest), alpha_w[rest]
        # 2) pinned on both tips (Eq. pin_V)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            bp, sbp, cbp, conv = _k.pinned_beta(fr, vr, cr.d, tol)
            if not conv.all():
                raise ConvergenceError(
                    f"pinned-meniscus solve (Eq. pin_V) did not converge in {tol.max_iter} "
                    "iterations at " + _cell_label(wet[rest[~conv]], shape)
                )
            cx, cy = _k.chord(fr, 1.0, 1.0, cr.d)
            p1, p2 = _k.contact_angles(fr, cx, cy, bp)
        lim = alpha_r - tol.case_tol
        pin_ok = (p1 >= lim) & (p2 >= lim) & np.isfinite(bp)
        k = rest[pin_ok]
        wl1[k], wl2[k], wbeta[k], wsb[k], wcb[k] = 1.0, 1.0, bp[pin_ok], sbp[pin_ok], cbp[pin_ok]
        wpsi1[k], wpsi2[k] = p1[pin_ok], p2[pin_ok]
        b = bp[pin_ok]
        wcase[k] = np.where(b > tol.flat_tol, _UP, np.where(b < -tol.flat_tol, _DOWN, _FLAT))

        # 3) slid on one plate only (Eq_S:leftdown_V, Eq_S:rightdown_V).  A right-slid cell is
        #    the left-slid cell of the mirrored frame; both kinds are solved in one batch.
        one = ~pin_ok
        jl = np.flatnonzero(one & (p1 < alpha_r + tol.case_tol))
        jr = np.flatnonzero(one & (p2 < alpha_r + tol.case_tol))
        done = np.zeros(rest.size, dtype=bool)
        if jl.size + jr.size:
            j = np.concatenate([jl, jr])
            fs = _k.Frame(
                *(np.concatenate([a, b]) for a, b in zip(fr.take(jl), fr.take(jr).mirror()))
            )
            cs = cr.take(j)
            bs, ls, has_root, conv = _k.left_slid(fs, vr[j], cs.d, cs.alpha, tol)
            if not conv.all():
                raise ConvergenceError(
                    "one-side-slid meniscus solve (Eq_S:leftdown_V / Eq_S:rightdown_V) did "
                    f"not converge in {tol.max_iter} iterations at "
                    + _cell_label(wet[rest[j[~conv]]], shape)
                )
            with np.errstate(invalid="ignore"):
                cxs, cys = _k.chord(fs, ls, 1.0, cs.d)
                _, psi_other = _k.contact_angles(fs, cxs, cys, bs)
            ok = has_root & (psi_other >= alpha_r[j] - tol.case_tol)
            is_left = np.arange(j.size) < jl.size
            for side_mask, code in ((is_left, _LEFT), (~is_left, _RIGHT)):
                sel = np.flatnonzero(ok & side_mask)
                sel = sel[~done[j[sel]]]  # a cell valid on both sides (a boundary) keeps "left"
                done[j[sel]] = True
                k = rest[j[sel]]
                wbeta[k], wsb[k], wcb[k], wcase[k] = bs[sel], np.sin(bs[sel]), np.cos(bs[sel]), code
                if code == _LEFT:
                    wl1[k], wl2[k], wpsi2[k] = ls[sel], 1.0, psi_other[sel]
                else:
                    wl1[k], wl2[k], wpsi1[k] = 1.0, ls[sel], psi_other[sel]

        # 4) straight-line fallback (paper's Cases 5-6): no arc candidate is consistent
        j = np.flatnonzero(one & ~done)
        if j.size:
            left = p1[j] < alpha_r[j] + tol.case_tol
            jl, jr = j[left], j[~left]
            ll = _k.left_line(fr.take(jl), vr[jl], cr.take(jl).d)
            lr = _k.left_line(fr.take(jr).mirror(), vr[jr], cr.take(jr).d)
            bad = np.concatenate([jl[~((ll > 0) & (ll <= 1))], jr[~((lr > 0) & (lr <= 1))]])
            # tips in contact (no pinned meniscus) with more liquid than the enclosed area
            bad = np.union1d(bad, j[~np.isfinite(bp[j])])
            if bad.size:
                raise PhysicalLimitError(
                    "no meniscus satisfies the contact-line rule (not even the straight-line "
                    "fallback) at " + _cell_label(wet[rest[bad]], shape)
                )
            for jj, lw, code in ((jl, ll, _LINE_L), (jr, lr, _LINE_R)):
                k = rest[jj]
                wbeta[k], wsb[k], wcb[k], wcase[k] = 0.0, 0.0, 1.0, code
                wl1[k] = lw if code == _LINE_L else 1.0
                wl2[k] = lw if code == _LINE_R else 1.0
                cxl, cyl = _k.chord(fw.take(k), wl1[k], wl2[k], cw.take(k).d)
                wpsi1[k], wpsi2[k] = _k.contact_angles(fw.take(k), cxl, cyl, 0.0)

    # a meniscus whose arc dips below the substrate does not exist either
    arcs = np.flatnonzero(~touch)
    if arcs.size:
        ymin = _k.arc_lowest_height(
            fw.take(arcs), wl1[arcs], wl2[arcs], wbeta[arcs], wsb[arcs], wcb[arcs],
            cw.take(arcs).d,
        )
        touch[arcs[ymin < 0]] = True
    if touch.any():
        if on_touchdown == "raise":
            raise PhysicalLimitError(
                "meniscus reaches the substrate (the liquid would split into corner drops; "
                "volume below the touchdown volume) at " + _cell_label(wet[touch], shape)
            )
        wcase[touch] = _TOUCH
        wl1[touch] = wl2[touch] = wbeta[touch] = wsb[touch] = 0.0
        wcb[touch] = 1.0
        wpsi1[touch] = wpsi2[touch] = np.nan

    case[wet], l1[wet], l2[wet], beta[wet], sb[wet], cb[wet] = wcase, wl1, wl2, wbeta, wsb, wcb
    psi1[wet], psi2[wet] = wpsi1, wpsi2
    return case, l1, l2, beta, sb, cb, psi1, psi2


def _moments_and_arc(case, l1, l2, beta, sb, cb, f: _k.Frame, V, ct: _Contact, tol, polish: bool):
    """(M_left, M_right, arc_length, energy, obs) of cells in the given cases; complex-safe.

    With ``polish=True`` the unknowns (l1, l2, beta) are re-solved from the given (complex)
    inputs, by one Newton step from the supplied real root or by the closed forms; at
    theta + i h this gives the implicit-function derivatives exactly (complex step).
    """
    if polish:
        l1, l2, beta = (x.astype(complex) for x in (l1, l2, beta))
        m = np.flatnonzero(np.isin(case, _PINNED))
        if m.size:
            beta[m] = _k.pinned_polish(beta[m], f.take(m), V[m], ct.take(m).d, tol)
        m = np.flatnonzero(case == _BOTH)
        if m.size:
            c = ct.take(m)
            l1[m], l2[m], beta[m], *_ = _k.both_slid(f.take(m), V[m], c.d, c.alpha, c.ca, c.sa, tol)
        for code, mirror in ((_LEFT, False), (_RIGHT, True)):
            m = np.flatnonzero(case == code)
            if m.size:
                fm = f.take(m).mirror() if mirror else f.take(m)
                c = ct.take(m)
                b, lm = _k.left_slid_polish(beta[m], fm, V[m], c.d, c.alpha, tol)
                beta[m] = b
                (l2 if mirror else l1)[m] = lm
        for code, mirror in ((_LINE_L, False), (_LINE_R, True)):
            m = np.flatnonzero(case == code)
            if m.size:
                fm = f.take(m).mirror() if mirror else f.take(m)
                (l2 if mirror else l1)[m] = _k.left_line(fm, V[m], ct.take(m).d)
        sb, cb = _k.sincos(beta)

    wet = (case != _DRY) & (case != _TOUCH)
    with np.errstate(divide="ignore", invalid="ignore"):
        obs = _k.cell_observables(f, l1, l2, beta, sb, cb, ct.d, ct.ca)
    m_left = np.where(wet, obs["M_left"], 0.0)
    m_right = np.where(wet, obs["M_right"], 0.0)
    for code, mirror in ((_LINE_L, False), (_LINE_R, True)):
        m = np.flatnonzero(case == code)
        if m.size == 0:
            continue
        c = ct.take(m)
        if not mirror:
            sub = {key: val[m] for key, val in obs.items()}
            m_left[m], m_right[m] = _k.left_line_moments(f.take(m), l1[m], c.d, c.ca, sub)
        else:
            fm = f.take(m).mirror()
            sub = _k.cell_observables(fm, l2[m], l1[m], beta[m], sb[m], cb[m], c.d, c.ca)
            ml, mr = _k.left_line_moments(fm, l2[m], c.d, c.ca, sub)
            m_left[m], m_right[m] = -mr, -ml
    arc = np.where(wet, obs["arc_length"], 0.0)
    energy = np.where(wet, obs["energy"], 0.0)
    return m_left, m_right, arc, energy, obs


def _cell_state_flat(f: _k.Frame, V, ct: _Contact, tol, shape, on_touchdown) -> CellState:
    sol = _solve(f, V, ct, tol, shape, on_touchdown)
    return _cell_state_flat_from(*sol, f, V, ct, tol, shape)


def _cell_state_flat_from(case, l1, l2, beta, sb, cb, psi1, psi2, f, V, ct, tol, shape) -> CellState:
    m_left, m_right, arc, energy, obs = _moments_and_arc(
        case, l1, l2, beta, sb, cb, f, V, ct, tol, polish=False
    )
    wet = (case != _DRY) & (case != _TOUCH)
    with np.errstate(divide="ignore", invalid="ignore"):
        curvature = np.where(wet, obs["curvature"], 0.0)
        radius = np.where(curvature == 0.0, np.inf, 1.0 / curvature)
    out = {
        "case": case,
        "M_left": m_left,
        "M_right": m_right,
        "L_wet_left": l1,
        "L_wet_right": l2,
        "radius": np.where(wet, radius, np.nan),
        "curvature": curvature,
        "half_angle": np.where(wet, beta, np.nan),
        "arc_length": arc,
        "energy": energy,
        "contact_angle_left": psi1,
        "contact_angle_right": psi2,
    }
    return CellState(**{key: val.reshape(shape) for key, val in out.items()})


def cell_state(
    theta_left,
    theta_right,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> CellState:
    """Meniscus state of every cell (vectorised; inputs broadcast together).

    Parameters
    ----------
    theta_left, theta_right : array_like
        Angles (radians, from the horizontal) of the cell's left plate n and right plate n+1.
    V : array_like
        Liquid area per unit depth in the cell, in units of L^2; V <= 0 means dry.
    d : array_like
        Hinge spacing D / L.
    alpha : array_like
        Critical (receding) contact angle, radians, in [0, pi/2); 0 is a perfectly wetting
        liquid (a regular limit, see the module docstring).
    tol : MeniscusTolerances
        Solver settings.
    on_touchdown : {"raise", "zero"}
        What to do with a meniscus that would reach the substrate: raise
        :class:`PhysicalLimitError` (default) or report case ``touchdown`` with zero moments,
        energy and arc length (the corner drops left behind are not modelled).

    Returns
    -------
    CellState

    Raises
    ------
    PhysicalLimitError
        Plates cross each other, or (``on_touchdown="raise"``) the meniscus reaches the
        substrate, or no meniscus obeys the contact-line rule.
    ConvergenceError
        A root solve did not converge in ``tol.max_iter`` iterations.
    """
    _check_on_touchdown(on_touchdown)
    shape, th1, th2, vol, ct = _prepare(theta_left, theta_right, V, d, alpha)
    return _cell_state_flat(_k.Frame.of(th1, th2), vol, ct, tol, shape, on_touchdown)


def cell_state_derivatives(
    theta_left,
    theta_right,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> CellDerivatives:
    """Cell state and the exact partial derivatives of M_left, M_right and arc_length.

    The derivatives with respect to (theta_left, theta_right, V) are computed by the
    complex step on the case's closed forms, the root solves being replaced by one Newton
    step from the converged real root (which gives the implicit-function derivative to
    round-off).  Parameters as in :func:`cell_state`.
    """
    _check_on_touchdown(on_touchdown)
    shape, th1, th2, vol, ct = _prepare(theta_left, theta_right, V, d, alpha)
    return _derivatives_flat(_k.Frame.of(th1, th2), vol, ct, tol, shape, on_touchdown)


def _derivatives_flat(f: _k.Frame, V, ct: _Contact, tol, shape, on_touchdown) -> CellDerivatives:
    sol = _solve(f, V, ct, tol, shape, on_touchdown)
    state = _cell_state_flat_from(*sol, f, V, ct, tol, shape)
    case, l1, l2, beta, sb, cb = sol[:6]
    n = V.size
    h = tol.complex_step
    # the three perturbations (theta_left, theta_right, V) stacked into one pass of 3n cells
    bump = np.repeat(np.eye(3), n, axis=0) * (1j * h)
    th1 = np.tile(f.th1, 3) + bump[:, 0]
    th2 = np.tile(f.th2, 3) + bump[:, 1]
    v3 = np.tile(V, 3) + bump[:, 2]
    tiled = (np.tile(x, 3) for x in (case, l1, l2, beta, sb, cb))
    m_left, m_right, arc, _, _ = _moments_and_arc(
        *tiled, _k.Frame.of(th1, th2), v3, ct.tile(3), tol, polish=True
    )

    def stack(x):
        return (np.imag(x).reshape(3, n).T / h).reshape(shape + (3,))

    return CellDerivatives(state, stack(m_left), stack(m_right), stack(arc))


def _check_on_touchdown(on_touchdown: str) -> None:
    if on_touchdown not in ("raise", "zero"):
        raise ValueError("on_touchdown must be 'raise' or 'zero'")


# ------------------------------------------------------------------------------------------
def _periodic_inputs(theta, V, d, alpha):
    """Frame of the N cells of a periodic array (the trig of each plate computed once)."""
    theta = np.asarray(theta, dtype=float)
    V = np.asarray(V, dtype=float)
    if theta.ndim != 1 or theta.shape != V.shape or theta.size < 2:
        raise ValueError("theta and V must be 1-d arrays of the same length N >= 2")
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(V))):
        raise ValueError("theta and V must be finite")
    s, c = np.sin(theta), np.cos(theta)
    f = _k.Frame(theta, _next(theta), s, c, _next(s), _next(c))
    return f, V, _Contact.of(d, alpha, theta.size)


def _next(x):
    """x[(n + 1) % N] (np.roll(x, -1), cheaper)."""
    return np.concatenate((x[1:], x[:1]))


def _prev(x):
    """x[(n - 1) % N] (np.roll(x, 1), cheaper)."""
    return np.concatenate((x[-1:], x[:-1]))


def plate_moments(
    theta,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> tuple[np.ndarray, CellState]:
    """Total capillary moment on each plate of a periodic array.

    Parameters
    ----------
    theta : (N,) array
        Plate angles; cell n lies between plate n and plate (n + 1) % N.
    V : (N,) array
        Cell volumes; V[n] <= 0 is a dry cell (zero moments, case ``dry``).
    d, alpha, tol, on_touchdown
        As in :func:`cell_state` (d and alpha scalars or (N,) arrays per cell).

    Returns
    -------
    M : (N,) array
        ``M[n] = cells.M_left[n] + cells.M_right[n - 1]`` (-dE_total/dtheta_n at fixed V).
    cells : CellState
        State of the N cells.
    """
    _check_on_touchdown(on_touchdown)
    f, V, ct = _periodic_inputs(theta, V, d, alpha)
    cells = _cell_state_flat(f, V, ct, tol, V.shape, on_touchdown)
    return cells.M_left + _prev(cells.M_right), cells


def plate_moments_jacobian(
    theta,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Jacobians dM/dtheta and dM/dV of :func:`plate_moments` (cyclic tridiagonal, CSR).

    ``dM_dtheta[n, m] = d M[n] / d theta[m]`` (nonzero for m = n-1, n, n+1 mod N) and
    ``dM_dV[n, m] = d M[n] / d V[m]`` (m = n-1, n).  Exact to round-off within each cell's
    case (complex step, see :func:`cell_state_derivatives`).  The stiffness of the array at
    fixed volumes is ``k_b I - dM_dtheta``.
    """
    _check_on_touchdown(on_touchdown)
    f, V, ct = _periodic_inputs(theta, V, d, alpha)
    N = V.size
    der = _derivatives_flat(f, V, ct, tol, V.shape, on_touchdown)
    n = np.arange(N)
    nm, np1 = np.roll(n, 1), np.roll(n, -1)  # n-1, n+1
    dl, dr = der.dM_left, der.dM_right
    # M[n] = ML_n(theta_n, theta_{n+1}, V_n) + MR_{n-1}(theta_{n-1}, theta_n, V_{n-1})
    rows = np.concatenate([n, n, n, n])
    cols = np.concatenate([n, np1, n, nm])
    vals = np.concatenate([dl[:, 0], dl[:, 1], dr[nm, 1], dr[nm, 0]])
    dM_dtheta = sp.coo_matrix((vals, (rows, cols)), shape=(N, N)).tocsr()
    rows = np.concatenate([n, n])
    cols = np.concatenate([n, nm])
    vals = np.concatenate([dl[:, 2], dr[nm, 2]])
    dM_dV = sp.coo_matrix((vals, (rows, cols)), shape=(N, N)).tocsr()
    return dM_dtheta, dM_dV


# keep the field list of CellState in one place for the tests / docs
CELL_STATE_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(CellState))
