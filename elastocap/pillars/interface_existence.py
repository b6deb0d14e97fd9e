"""Existence range of a pinned surface: continuation in the volume to where the surface
turns vertical at a tip edge, extrapolated to phi = 90 deg.

Split out of :mod:`elastocap.pillars.interface`.
"""

from __future__ import annotations

import numpy as np

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError




def existence_limit(array, tip_positions, tip_heights,
                    settings=None, step: float = 0.005, volume_tol: float = 2e-4) -> dict:
    """Range of ``V/V_flat`` over which a surface pinned on every tip exists.

    Physical criterion (docs/errata/pillars-interface.md, I4): a pinned graph exists while
    the contact-line slope angle ``phi`` stays below 90 deg on every tip edge.  The force
    balance ``|p||A| = sum_i oint sin(phi_i) ds`` makes the pull fraction
    ``|p||A|/(2 pi rho N)`` the *mean* of ``sin phi`` over all contact lines, so it reaches 1
    only when every contact line is vertical everywhere: the local criterion (the largest
    ``sin phi`` reaching 1, the surface vertical at one point of one tip edge, where a
    wetting liquid depins) always comes first, and the force balance is a necessary bound
    only.

    Continuation in ``V`` from ``V_flat`` downwards and upwards in steps of ``step``
    (``V/V_flat = 1 +- k step``), each state solved by :func:`solve_interface` on a mesh
    whose tip layers follow the steepening surface, the step halved on failure down to
    ``volume_tol``.  The last admissible states approach ``phi = 90 deg``; ``phi_max`` is a
    smooth function along the branch (the surface passes through the vertical smoothly, it
    is ``sin phi`` that has a maximum there), so the limit volume is the extrapolation of
    ``V(phi_max)`` to ``phi_max = 90 deg`` (least-squares quadratic through the states
    with ``sin phi_max >= 0.9``; ``'extrapolation_error'``: its difference from the linear
    fit through the last three).

    Returns ``{'lower': {...}, 'upper': {...}, 'range': (v_lo, v_hi),
    'pressure_bound': 2 pi rho N/|A|, 'flat_volume': V_flat}`` with, per side,
    ``'volume_fraction'`` (the limit: ``V/V_flat`` at ``phi_max = 90 deg``), ``'reason'``
    (``'vertical'``; ``'pull'`` / ``'newton'`` if the branch ended before any state was
    steep enough to extrapolate), ``'tip'`` (where the surface turns vertical),
    ``'last_admissible'`` (the last ``V/V_flat`` solved), ``'extrapolation_error'``,
    ``'pressure'``, ``'contact_sine'``, ``'pull_fraction'`` at the last admissible state,
    and ``'force_balance_volume_fraction'`` (kept for old callers: the same limit; the
    force balance alone bounds nothing tighter); and ``'path'``: the admissible states at
    ``V/V_flat = 1 +- k step`` (the same volumes on every mesh) and those near the limits,
    ascending in ``V``, as lists ``'volume_fraction'``, ``'pressure'``, ``'area'``,
    ``'contact_sine'``.
    """
    from .interface import (InterfaceSolverSettings, flat_volume, layer_fits, pressure_bound,
                            solve_interface)

    settings = InterfaceSolverSettings() if settings is None else settings
    n = array.n_pillars
    h = np.asarray(tip_heights, dtype=float).reshape(-1)
    if h.size == 1:
        h = np.full(n, float(h[0]))
    X = np.asarray(tip_positions, dtype=float).reshape(n, 2)
    Vf = flat_volume(array)
    base = solve_interface(array, X, h, Vf, settings, check_limits=False)
    out = {"pressure_bound": pressure_bound(array), "flat_volume": Vf}
    path = {1.0: (float(base.pressure), float(base.area), float(base.contact_sine))}

    def side(sign):
        sol, v, dv = base, 1.0, step
        reason = None
        states = []  # (v, phi_max, tip) of admissible states
        while dv > volume_tol:
            vt = round(v + sign * dv, 12)
            keep = settings.tip_layer and layer_fits(settings, sol.mesh, sol.tip_contact_sine)
            try:
                new = solve_interface(array, X, h, vt * Vf, settings, initial=sol,
                                      mesh=sol.mesh if keep else None)
            except (NoPinnedSurfaceError, ConvergenceError) as exc:
                reason = "newton" if isinstance(exc, ConvergenceError) else \
                    ("pull" if "whole pull" in str(exc) else "vertical")
                dv *= 0.5
                continue
            sol, v = new, vt
            st = np.asarray(new.tip_contact_sine)
            states.append((v, float(np.arcsin(min(float(st.max()), 1.0))), int(np.argmax(st))))
            path[float(v)] = (float(new.pressure), float(new.area), float(new.contact_sine))
            if abs(v - 1.0) > 1.0 or np.min(new.S) <= 0.0:
                reason = "unbounded"
                break
        res = {"last_admissible": float(v), "pressure": float(sol.pressure),
               "contact_sine": float(sol.contact_sine), "pull_fraction": float(sol.pull_fraction),
               "tip": int(states[-1][2]) if states else None}
        steep = [(vv, ph) for vv, ph, _ in states if np.sin(ph) >= 0.9]
        if reason != "unbounded" and len(steep) >= 3:
            vv, ph = np.array(steep).T
            x = ph - 0.5 * np.pi
            deg = 2 if len(steep) >= 4 else 1
            v_q = float(np.polyval(np.polyfit(x, vv, deg), 0.0))
            v_l = float(np.polyval(np.polyfit(x[-3:], vv[-3:], 1), 0.0))
            res.update(volume_fraction=v_q, reason="vertical", extrapolation_error=abs(v_q - v_l))
        else:
            res.update(volume_fraction=float(v), reason=reason, extrapolation_error=float("nan"))
        res["force_balance_volume_fraction"] = (None if reason == "unbounded"
                                                else res["volume_fraction"])
        res["force_balance_reason"] = res["reason"]
        return res

    out["lower"] = side(-1.0)
    out["upper"] = side(1.0)
    out["range"] = (out["lower"]["volume_fraction"], out["upper"]["volume_fraction"])
    vs = sorted(path)
    out["path"] = {"volume_fraction": vs, "pressure": [path[v][0] for v in vs],
                   "area": [path[v][1] for v in vs], "contact_sine": [path[v][2] for v in vs]}
    return out
