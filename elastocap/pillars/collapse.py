r"""Collapse of the vertical pillar array measured from the dynamics (issue 13, section 4).

Rule
----
At fixed ``V`` the tips obey ``k_b dX/dt = F(X)`` (:mod:`.dynamics`).  Near the vertical state
``F(X) = F_h + J X + O(X^2)``, where ``J`` is the tip-force Jacobian of :mod:`.stability` and
``F_h`` the small spurious force of a discrete vertical state on a mesh without the lattice
symmetry (zero on the symmetric mesh).  The velocity ``u = dX/dt`` then obeys ``du/dt =
(J/k_b) u`` *whatever* ``F_h``: it grows or decays like ``exp(s t)`` once the leading mode has
taken over, with ``s = lambda_max / k_b`` (``lambda_max`` the largest eigenvalue of ``J``).
Hence the measured growth rate

    s = d ln ||u|| / dt,

fitted (least squares) to the states of a run that lie (i) after ``t_start`` (the other modes
have decayed) and (ii) in the linear regime, ``max |X| <= x_linear`` (units of D).  Neither the
amplitude of the perturbation nor an evaporation rate enters ``s``: that is the point of the
rule (a collapse "seen" as a tip crossing some distance at some time would depend on both).
The collapse volume is the zero of ``s(V)``, located on a volume grid by the least-squares line
through the points nearest the sign change, its error estimated by the quadratic fit.

``window_error``: the difference between the slopes fitted over the first and second halves of
the window, a measure of what the other modes (and the nonlinearity) still contribute.
Pure functions and one dynamics class (the symmetric mesh of the linear analysis), no I/O.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .dynamics import TipDynamics
from .mesh import make_mesh, moved_mesh

__all__ = ["growth_rate", "zero_crossing", "velocity_norm", "SymmetricMeshDynamics"]


def velocity_norm(F_sigma, F_b, F_rep, k_b: float) -> np.ndarray:
    """``||dX/dt||`` (Euclidean over all tip coordinates, D per tau_m) of every archived state:
    ``(F_sigma - F_b + F_rep) / k_b`` with arrays ``(T, N, 2)`` (:mod:`.dynamics`)."""
    u = (np.asarray(F_sigma, float) - np.asarray(F_b, float) + np.asarray(F_rep, float)) / float(k_b)
    return np.sqrt(np.sum(u.reshape(u.shape[0], -1) ** 2, axis=1))


def growth_rate(t, speed, X, t_start: float, x_linear: float, min_points: int = 4) -> dict:
    """Growth rate ``s = d ln speed / dt`` (1/tau_m) over the linear window (module docstring).

    ``t`` ``(T,)``, ``speed`` ``(T,)`` (:func:`velocity_norm`), ``X`` ``(T, N, 2)``.  The window
    is ``t >= t_start`` up to the first state with ``max |X| > x_linear``.  Returns ``rate``,
    ``stderr`` (least-squares standard error), ``window_error`` (|first half - second half|
    slopes; NaN with fewer than ``2 min_points - 1`` points), ``t_window`` ``(t0, t1)``,
    ``points`` and ``linear_exit`` (the time the run left the linear regime, NaN: never).
    ``rate`` is NaN when fewer than ``min_points`` states lie in the window."""
    t = np.asarray(t, float)
    sp = np.asarray(speed, float)
    xmax = np.max(np.abs(np.asarray(X, float).reshape(t.size, -1)), axis=1)
    out_lin = np.nonzero(xmax > x_linear)[0]
    t_exit = float(t[out_lin[0]]) if out_lin.size else math.nan
    stop = out_lin[0] if out_lin.size else t.size
    sel = np.arange(t.size) < stop
    sel &= (t >= t_start) & (sp > 0) & np.isfinite(sp)
    idx = np.nonzero(sel)[0]
    res = {"rate": math.nan, "stderr": math.nan, "window_error": math.nan, "points": int(idx.size),
           "t_window": (math.nan, math.nan), "linear_exit": t_exit}
    if idx.size < min_points:
        return res
    tt, y = t[idx], np.log(sp[idx])

    def slope(a, b):
        A = np.vstack([a - a.mean(), np.ones_like(a)]).T
        c, r, *_ = np.linalg.lstsq(A, b, rcond=None)
        se = math.nan
        if a.size > 2:
            resid = b - A @ c
            se = float(np.sqrt(np.sum(resid ** 2) / (a.size - 2) / np.sum((a - a.mean()) ** 2)))
        return float(c[0]), se

    s, se = slope(tt, y)
    res.update(rate=s, stderr=se, t_window=(float(tt[0]), float(tt[-1])))
    if idx.size >= 2 * min_points - 1:
        mid = 0.5 * (tt[0] + tt[-1])
        a, b = tt <= mid, tt >= mid
        if a.sum() >= 2 and b.sum() >= 2:
            res["window_error"] = abs(slope(tt[a], y[a])[0] - slope(tt[b], y[b])[0])
    return res


def zero_crossing(volumes, rates, points: int = 2) -> dict:
    """Zero of ``s(V)`` from rates on a volume grid.

    The grid is sorted; the last sign change (from unstable, ``s > 0``, below, to stable above)
    is bracketed, and the line through the ``points`` nearest grid values on each side is
    fitted by least squares.  ``error``: the difference from the quadratic fit through the same
    points (NaN with fewer than three points), or from the straight interpolation between the
    bracket when only two.  Returns ``volume_fraction`` (NaN: no sign change), ``error``,
    ``slope`` (ds/dV at the zero) and ``bracket``."""
    v = np.asarray(volumes, float)
    s = np.asarray(rates, float)
    ok = np.isfinite(v) & np.isfinite(s)
    v, s = v[ok], s[ok]
    o = np.argsort(v)
    v, s = v[o], s[o]
    out = {"volume_fraction": math.nan, "error": math.nan, "slope": math.nan, "bracket": (math.nan, math.nan)}
    ch = np.nonzero((s[:-1] > 0) & (s[1:] <= 0))[0]
    if not ch.size:
        return out
    i = int(ch[-1])
    lo, hi = max(0, i - points + 1), min(v.size, i + 1 + points)
    vv, ss = v[lo:hi], s[lo:hi]
    c1 = np.polyfit(vv, ss, 1)
    root = -c1[1] / c1[0]
    lin = v[i] - s[i] * (v[i + 1] - v[i]) / (s[i + 1] - s[i])
    err = abs(root - lin)
    if vv.size >= 3:
        c2 = np.polyfit(vv, ss, 2)
        r2 = np.roots(c2)
        r2 = r2[np.isreal(r2)].real
        if r2.size:
            err = max(err, float(np.min(np.abs(r2 - root))))
    out.update(volume_fraction=float(root), error=float(err), slope=float(c1[0]),
               bracket=(float(v[i]), float(v[i + 1])))
    return out


class SymmetricMeshDynamics(TipDynamics):
    """:class:`.dynamics.TipDynamics` on the lattice-symmetric mesh of
    :mod:`elastocap.pillars.stability` (built once at the vertical state, graded tip layers as
    there) moved with the tips by :func:`elastocap.pillars.mesh.moved_mesh`, never rebuilt.

    Why: the dynamics' own mesh, built by Triangle at the perturbed tips, carries a spurious
    force ``F_h`` at the vertical state (on the ``fast`` 2x2 larger than the pull of a 1e-3 D
    perturbation: exp.mesh=dynamics shows it), so the discrete equilibrium sits at ``X* ~ F_h / lambda``,
    which grows without bound at the critical volume and takes the runs out of the linear
    regime.  On the symmetric mesh ``F_h = 0`` at ``X = 0`` and the forces are smooth in ``X``
    (the same discrete problem as the linear analysis, so the comparison isolates the dynamics
    and the rule; the mesh error is the difference between solver presets)."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.sym_mesh = make_mesh(self.array, np.zeros((self.array.n_pillars, 2)), self.interface,
                                  symmetric=True)
        # the mesh is supplied at every solve (TipDynamics only supplies it to unlayered settings;
        # the layer design is a meshing choice only, the surface solve does not read it)
        self.interface = replace(self.interface, tip_layer=False)

    def build_mesh(self, X):
        """The symmetric mesh moved to the tips ``X`` (the public hook of :class:`TipDynamics`)."""
        if not np.any(X):
            return self.sym_mesh
        return moved_mesh(self.sym_mesh, self.array, self.bases, X)
