"""Existence range of a pinned surface: continuation in the volume to where the surface
turns vertical at a tip edge, located as the simple root of the contact-line angle gap.

Split out of :mod:`elastocap.pillars.interface`.  Derivation: docs/errata/pillars-interface.md, I4.

Why the angle gap, and not ``sin phi`` or the graph slope
---------------------------------------------------------
Along the branch of pinned surfaces (parametrised surfaces, not graphs) the steepest
contact-line angle ``phi*(V)`` is a smooth function of the volume that passes through
``pi/2`` with a non-zero derivative at the limit ``V*``: nothing happens to the surface
there, it only stops being a graph ``z = S(x, y)``.  Hence, with ``g = pi/2 - phi*``
(the *angle gap*, ``g = arccos(max sin phi)``),

    g(V) = c1 (V - V*) + c2 (V - V*)^2 + ...,   c1 != 0,

while ``1 - sin phi* = g^2/2 + ...`` touches zero quadratically (``V - V*`` ~
``sqrt(1 - sin phi*)``: a root of ``sin phi* = 1`` has a square-root sensitivity to any
error in the sine) and the graph slope ``|grad S| = cot g`` has a pole.  The limit is
therefore located as the simple root of ``g``: ``V(g)`` is fitted by a polynomial through
states with ``g <= window`` and evaluated at ``g = 0``.

Why one fixed mesh near the limit
---------------------------------
The discrete ``g_h(V)`` is a smooth function of ``V`` only on a fixed mesh; rebuilding
the graded tip layer for every state (as :func:`solve_interface` does) makes the
discretisation error jump between states and the per-mesh limit meaningless at the
1e-4 level.  The near-limit states are therefore solved on one mesh whose ring layers
are designed for the steepest resolvable surface (``settings.max_contact_sine``), so
that every state of the fit is resolved, and a refinement of ``settings`` refines every
state of the fit consistently.  For tips at their bases the mesh has the lattice
symmetry (``make_mesh(symmetric=True)``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError

#: phase 1 (adaptive meshes, steps of ``step``) ends at the first state this steep
SWITCH_SINE = 0.95
#: the states of the fit: angle gap ``g = pi/2 - phi_max`` at most this (rad, 11.5 deg)
FIT_WINDOW = 0.2
#: fallback of phase 2 (see :func:`existence_limit`): it restarts from the last phase-1 state
#: with a contact sine at most this (well outside the fit window) ...
RESTART_SINE = 0.8
#: ... on a mesh built at the tips whose layers are designed for the first of these sines that
#: the solver converges on (clustered tips: the ring layer is squeezed into the gap between
#: neighbouring tips, and the 0.9999 design's first ring, ~3e-6 D, stalls Newton's line search)
FALLBACK_DESIGNS = (0.9995, 0.999, 0.998)


def angle_gap(sol) -> tuple[float, int]:
    """Smallest angle gap ``g = pi/2 - phi`` over all contact lines of ``sol`` and its tip.

    ``g = arccos |sin phi|`` at the facet quadrature points of each tip circle, ordered
    by their polar angle; the minimum is refined by the quartic through the smallest value
    and its two neighbours on each side along the circle (``g`` is smooth along the contact
    line, so this removes the offset of the quadrature points from the steepest point to
    fifth order in their spacing; a parabola through three points leaves a cubic term that
    does not vanish by symmetry on displaced tips and scatters the per-level limits)."""
    d = sol._disc
    g = np.arccos(np.clip(np.abs(d.contact_sine(sol.S)), 0.0, 1.0))  # (nf, nq)
    th = np.arctan2(-d.fnormals[1], -d.fnormals[0])  # polar angle (normal points into the tip)
    best, tip = np.inf, -1
    for k in range(sol.array.n_pillars):
        sel = d.tip_of_facet == k
        gg, tt = g[sel].ravel(), th[sel].ravel()
        if gg.size < 3:
            continue
        o = np.argsort(tt)
        gg, tt = gg[o], tt[o]
        i, n = int(np.argmin(gg)), len(gg)
        j = [(i + o) % n for o in range(-2, 3)]
        t5 = np.unwrap(tt[j]) - np.unwrap(tt[j])[2]
        span = t5[4] - t5[0]
        if gg.size < 5 or not span > 0 or np.any(np.diff(t5) <= 1e-12 * span):
            gm = float(gg[i])  # too few distinct points on this circle (P1, coarse)
        else:
            u = t5 / span  # scaled abscissa: a well-conditioned quartic
            c = np.polyfit(u, gg[j], 4)
            gm = float(min(max(np.polyval(c, np.linspace(u[1], u[3], 201)).min(), 0.0), gg[i]))
        if gm < best:
            best, tip = gm, k
    return best, tip


def _tips(array, tip_positions, tip_heights):
    """The tips as an (n, 2) array and their heights as an (n,) array (one height for all)."""
    n = array.n_pillars
    h = np.asarray(tip_heights, dtype=float).reshape(-1)
    if h.size == 1:
        h = np.full(n, float(h[0]))
    return np.asarray(tip_positions, dtype=float).reshape(n, 2), h


def existence_limit(array, tip_positions, tip_heights,
                    settings=None, step: float = 0.005, volume_tol: float = 2e-4,
                    sides=("lower", "upper"), fit_step: float | None = None) -> dict:
    """Range of ``V/V_flat`` over which a surface pinned on every tip exists.

    Physical criterion (docs/errata/pillars-interface.md, I4): a pinned graph exists while
    the contact-line slope angle ``phi`` stays below 90 deg on every tip edge.  The force
    balance ``|p||A| = sum_i oint sin(phi_i) ds`` makes the pull fraction
    ``|p||A|/(2 pi rho N)`` the *mean* of ``sin phi`` over all contact lines, so it reaches 1
    only when every contact line is vertical everywhere: the local criterion (the largest
    ``sin phi`` reaching 1) always comes first; the force balance is a necessary bound only.

    Phase 1: continuation in ``V`` from ``V_flat`` in steps of ``step`` (``V/V_flat = 1 +-
    k step``, the same volumes on every mesh), each state solved by :func:`solve_interface`
    (tip layers adapted to the state), the step halved on failure down to ``volume_tol``,
    until the largest contact sine reaches :data:`SWITCH_SINE`.  Phase 2: from there, on
    one fixed mesh designed for ``settings.max_contact_sine`` (module docstring), a step
    into the fit window, then steps of ``fit_step`` (``None``: ``step / 5``), at most 35 %
    of the way to the root predicted by the last two states, until the angle gap ``g`` is below
    0.85 ``arccos(max_contact_sine)``; the limit is the value at ``g = 0`` of the cubic
    (quadratic with fewer than five states) least-squares fit of ``V(g)`` through the
    phase-2 states with ``g <= FIT_WINDOW``; ``'extrapolation_error'``: its difference
    from the fit one degree lower.

    ``sides``: which limits to locate (``'lower'``, ``'upper'``).

    Returns ``{'lower': {...}, 'upper': {...}, 'range': (v_lo, v_hi),
    'pressure_bound': 2 pi rho N/|A|, 'flat_volume': V_flat}`` with, per side,
    ``'volume_fraction'`` (the limit: ``V/V_flat`` at ``phi_max = 90 deg``), ``'reason'``
    (``'vertical'``; ``'pull'`` / ``'newton'`` if the branch ended before any state was
    steep enough to extrapolate), ``'tip'`` (where the surface turns vertical),
    ``'last_admissible'`` (the last ``V/V_flat`` solved with a contact sine below
    ``max_contact_sine``), ``'extrapolation_error'``, ``'pressure'``, ``'contact_sine'``,
    ``'pull_fraction'`` at that state, ``'fit'`` (the phase-2 states: lists
    ``'volume_fraction'``, ``'angle_gap'``; ``'dofs'`` of the fixed mesh), and
    ``'force_balance_volume_fraction'`` (kept for old callers: the same limit); and
    ``'path'``: the admissible states, ascending in ``V``, as lists ``'volume_fraction'``,
    ``'pressure'``, ``'area'``, ``'contact_sine'``.
    """
    from .interface import InterfaceSolverSettings, flat_volume, layer_fits, pressure_bound, solve_interface
    from .mesh import make_mesh

    settings = InterfaceSolverSettings() if settings is None else settings
    X, h = _tips(array, tip_positions, tip_heights)
    Vf = flat_volume(array)
    base = solve_interface(array, X, h, Vf, settings, check_limits=False)
    out = {"pressure_bound": pressure_bound(array), "flat_volume": Vf}
    path = {1.0: (float(base.pressure), float(base.area), float(base.contact_sine))}
    fixed = replace(settings, max_step_halvings=min(int(settings.max_step_halvings), 2))

    def record(v, sol):
        path[float(v)] = (float(sol.pressure), float(sol.area), float(sol.contact_sine))

    def n_fit(states, design):
        g_min = float(np.arccos(design))
        return sum(1 for _, g, _ in states if g_min <= g <= FIT_WINDOW)

    def fixed_phase(sign, mesh, v, sol, design, inits):
        """Phase 2 on ``mesh`` from ``(v, sol)``, the starts ``inits`` tried in turn: the states
        ``(v, g, tip)`` up to the angle gap ``0.85 arccos(design)``, the last admissible state
        and its volume, the last state."""
        g_stop = 0.85 * float(np.arccos(design))
        cur = None
        for init in inits:  # cold (small-slope start) first: the surface interpolated
            try:            # from the adaptive mesh is a poor start in the thin rings
                cur = solve_interface(array, X, h, v * Vf, fixed, initial=init, mesh=mesh,
                                      check_limits=False)
                break
            except ConvergenceError:
                continue
        states, last, last_v = [], sol, v
        dstep = 0.2 * step if fit_step is None else float(fit_step)
        dv = dstep
        while cur is not None and dv > 1e-3 * volume_tol:
            g, tip = angle_gap(cur)
            states.append((v, g, tip))
            if cur.contact_sine < settings.max_contact_sine:
                last, last_v = cur, v
                record(v, cur)
            if g < g_stop:
                break
            if len(states) >= 2 and states[-1][1] < states[-2][1]:
                # g is close to linear in V: the next volume from the last two states,
                # 80 % of the way into the fit window while outside it, then at most
                # ``dstep`` and at most 35 % of the way to the predicted root
                (v1, g1, _), (v2, g2, _) = states[-2], states[-1]
                slope = (g1 - g2) / abs(v2 - v1)
                if g2 > FIT_WINDOW:
                    dv = max(dstep, 0.8 * (g2 - FIT_WINDOW) / slope)
                else:
                    dv = min(dstep, max(0.35 * g2 / slope, 1e-3 * volume_tol))
            while dv > 1e-3 * volume_tol:
                vt = round(v + sign * dv, 12)
                try:
                    new = solve_interface(array, X, h, vt * Vf, fixed, initial=cur, mesh=mesh,
                                          check_limits=False)
                except (NoPinnedSurfaceError, ConvergenceError):
                    dv *= 0.5
                    continue
                if angle_gap(new)[0] < g_stop / 3.0 and new.pull_fraction > 1.0 - 1e-3:
                    # past the limit: the discrete graph turns into a cliff at a tip edge
                    # (sin phi = 1 all round, the tips carrying the whole pull)
                    dv *= 0.5
                    continue
                cur, v = new, vt
                break
            else:
                break
        return states, last, last_v, cur

    def side(sign):
        # phase 1: adaptive meshes up to SWITCH_SINE
        sol, v, dv = base, 1.0, step
        reason = None
        early = (v, sol)
        while dv > volume_tol and sol.contact_sine < SWITCH_SINE:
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
            record(v, sol)
            if sol.contact_sine <= RESTART_SINE:
                early = (v, sol)
            if abs(v - 1.0) > 1.0 or np.min(new.S) <= 0.0:
                return _unbounded(v, sol)
        # phase 2: one mesh resolving every state up to max_contact_sine
        mesh = _fixed_mesh(array, X, settings) if settings.tip_layer else sol.mesh
        design = float(settings.max_contact_sine)
        if getattr(mesh, "structured", True):
            states, last, last_v, cur = fixed_phase(sign, mesh, v, sol, design, (None, sol))
        else:
            # clustered tips (the symmetric mesh cannot be moved to them): phase 1 never refines
            # their squeezed layers, and the 0.9999 design stalls Newton; restart from a state
            # well outside the fit window on meshes built at the tips for the steepest design
            # of FALLBACK_DESIGNS the solver converges on (the same ladder on every level;
            # warm start first: a cold, small-slope start may land on a spurious cliff of
            # the thin layers).  Docs: errata I4, the fourfold cluster.
            states, last, last_v, cur = [], sol, v, None
            for d in FALLBACK_DESIGNS:
                m = make_mesh(array, X, settings, contact_sine=np.full(array.n_pillars, d))
                st2, l2, lv2, c2 = fixed_phase(sign, m, early[0], early[1], d, (early[1], None))
                if n_fit(st2, d) >= 3:
                    states, last, last_v, cur, design = st2, l2, lv2, c2, d
                    break
        res = {"last_admissible": float(last_v),
               "pressure": float(last.pressure), "contact_sine": float(last.contact_sine),
               "pull_fraction": float(last.pull_fraction),
               "tip": int(states[-1][2]) if states else None,
               "fit": {"volume_fraction": [float(s[0]) for s in states],
                       "angle_gap": [float(s[1]) for s in states],
                       "dofs": int(cur.dofs) if cur is not None else None},
               "design_sine": float(design)}
        g_min = float(np.arccos(design))  # steeper than the layer design
        fit = np.array([(vv, gg) for vv, gg, _ in states if g_min <= gg <= FIT_WINDOW])
        if len(fit) >= 3:
            deg = 3 if len(fit) >= 5 else 2
            v_hi = float(np.polyval(np.polyfit(fit[:, 1], fit[:, 0], deg), 0.0))
            v_lo = float(np.polyval(np.polyfit(fit[:, 1], fit[:, 0], deg - 1), 0.0))
            res.update(volume_fraction=v_hi, reason="vertical", extrapolation_error=abs(v_hi - v_lo))
        else:
            res.update(volume_fraction=float(v), reason=reason or "newton",
                       extrapolation_error=float("nan"))
        res["force_balance_volume_fraction"] = res["volume_fraction"]
        res["force_balance_reason"] = res["reason"]
        return res

    for name, sign in (("lower", -1.0), ("upper", 1.0)):
        if name in sides:
            out[name] = side(sign)
    out["range"] = tuple(out[k]["volume_fraction"] if k in out else float("nan")
                         for k in ("lower", "upper"))
    vs = sorted(path)
    out["path"] = {"volume_fraction": vs, "pressure": [path[v][0] for v in vs],
                   "area": [path[v][1] for v in vs], "contact_sine": [path[v][2] for v in vs]}
    return out


def _fixed_mesh(array, X, settings):
    """The phase-2 mesh: ring layers designed for ``settings.max_contact_sine`` on every tip.
    Tips at their bases: the lattice-symmetric mesh.  Displaced tips: that mesh moved with
    the tips (:func:`elastocap.pillars.mesh.moved_mesh`: the tip layers translate rigidly,
    the bulk follows a smooth cutoff), so that refining ``settings`` refines one structured
    family and the per-level limits converge smoothly (an unstructured Triangle bulk adds a
    mesh-to-mesh scatter of a few 1e-5 to the displaced limit); the unstructured mesh when
    the moved mesh would have an inverted or badly distorted cell (large displacements)."""
    from .mesh import make_mesh, moved_mesh, pillar_bases

    n = array.n_pillars
    design = np.full(n, float(settings.max_contact_sine))
    if np.all(X == 0.0):
        return make_mesh(array, X, settings, symmetric=True, contact_sine=design)
    m0 = make_mesh(array, np.zeros_like(X), settings, symmetric=True, contact_sine=design)
    m = moved_mesh(m0, array, pillar_bases(array), X)

    def areas(mm):
        p, t = mm.p, mm.t
        a, b, c = p[:, t[0]], p[:, t[1]], p[:, t[2]]
        return 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    ratio = areas(m) / areas(m0)
    if np.all(ratio > 0.5) and np.all(ratio < 2.0):
        return m
    m = make_mesh(array, X, settings, contact_sine=design)
    m.structured = False  # not the moved symmetric family: existence_limit takes its fallback
    return m


def _unbounded(v, sol):
    res = {"last_admissible": float(v), "pressure": float(sol.pressure),
           "contact_sine": float(sol.contact_sine), "pull_fraction": float(sol.pull_fraction),
           "tip": None, "volume_fraction": float(v), "reason": "unbounded",
           "extrapolation_error": float("nan"), "fit": {"volume_fraction": [], "angle_gap": [],
                                                       "dofs": None},
           "force_balance_volume_fraction": None, "force_balance_reason": "unbounded"}
    return res


# ----------------------------------------------------------------------------------------------
# a decision at given tips and volume (the dynamics' existence check)
# ----------------------------------------------------------------------------------------------
#: :func:`existence_at`'s march on the fixed mesh: a trial state is accepted only if its angle
#: gap is at least this fraction of the previous state's (inside the fit window) ...
MARCH_KEEP = 0.4
#: ... and, entering the window from outside, at least this fraction of FIT_WINDOW (so that
#: the fit window holds several states even where ``g(V)`` is far from linear outside it)
MARCH_ENTRY = 0.6
#: a step at most this factor longer than the last accepted one
MARCH_GROWTH = 2.0
#: :func:`existence_at`'s second level: every mesh length divided by this factor
LEVEL_FACTOR = 1.5


def _limit_on_level(array, X, h, v_target, settings, step, volume_tol, designs, max_solves):
    """One mesh level of :func:`existence_at` (its docstring): returns a dict with
    ``conclusive``, ``limit``, ``extrapolation_error``, ``reach``, ``tip``, ``reason``,
    ``last_admissible``, ``design_sine``, ``dofs``, ``solves``, ``fit``, and, when phase 1
    already solved ``v_target`` far from the limit, ``solved_far``."""
    from .interface import flat_volume, layer_fits, solve_interface
    from .mesh import make_mesh

    n = array.n_pillars
    Vf = flat_volume(array)
    count = [0]
    cap = float(settings.max_contact_sine)
    fixed = replace(settings, max_step_halvings=min(int(settings.max_step_halvings), 2))
    last_adm = [math.inf]

    def solve(v, s, **kw):
        count[0] += 1
        sol = solve_interface(array, X, h, v * Vf, s, **kw)
        if sol.contact_sine < cap:
            last_adm[0] = min(last_adm[0], float(v))
        return sol

    out = {"conclusive": False, "limit": math.nan, "extrapolation_error": math.nan, "reach": math.nan,
           "tip": None, "reason": "newton", "design_sine": None, "dofs": None, "fit": None}

    def done(**kw):
        out.update(kw)
        out["solves"] = count[0]
        out["last_admissible"] = float(last_adm[0]) if math.isfinite(last_adm[0]) else math.nan
        return out

    # phase 1: adaptive meshes from V_flat down to the fit window (or to the target, if the
    # surface is still far from vertical there)
    try:
        sol = solve(1.0, settings)
    except (NoPinnedSurfaceError, ConvergenceError) as e:
        return done(reason=f"no surface at V_flat: {e}")
    v, dv = 1.0, float(step)
    outside = (v, sol)
    while True:
        g, tip = angle_gap(sol)
        if g > FIT_WINDOW:
            outside = (v, sol)
        if g <= FIT_WINDOW or sol.contact_sine >= SWITCH_SINE:
            break
        if v <= v_target + 1e-12:
            return done(conclusive=True, reason="solved", tip=int(tip), solved_far=float(g))
        if dv <= volume_tol:
            break  # phase 2 takes over from the last state outside the window
        vt = round(max(v - dv, v_target) if v - dv < v_target < v else v - dv, 12)
        keep = settings.tip_layer and layer_fits(settings, sol.mesh, sol.tip_contact_sine)
        try:
            new = solve(vt, settings, initial=sol, mesh=sol.mesh if keep else None)
        except (NoPinnedSurfaceError, ConvergenceError):
            dv *= 0.5
            continue
        sol, v = new, vt
    # phase 2: one fixed mesh per design of the ladder, marching down from the last state
    # outside the fit window with steps set by the angle gap's own rate
    v0, s0 = outside
    reason = "newton"
    for d in designs:
        if count[0] >= max_solves:
            reason = f"solve budget {max_solves} exhausted"
            break
        g_min = float(np.arccos(d))
        g_stop = 0.85 * g_min
        m = make_mesh(array, X, settings, contact_sine=np.full(n, float(d)))
        cur = None
        for init in (s0, None):  # warm first: a cold start may land on a spurious cliff
            try:
                cur = solve(v0, fixed, initial=init, mesh=m, check_limits=False)
                break
            except (NoPinnedSurfaceError, ConvergenceError):
                continue
        if cur is None:
            continue
        states, v, dv_last = [], v0, None
        while count[0] < max_solves:
            g, tip = angle_gap(cur)
            states.append((v, g, tip))
            if g < g_stop:
                break
            dv = 0.2 * float(step)
            if len(states) >= 2 and states[-1][1] < states[-2][1]:
                (v1, g1, _), (v2, g2, _) = states[-2], states[-1]
                dv = 0.35 * g2 / ((g1 - g2) / abs(v2 - v1))
            if dv_last is not None:
                dv = min(dv, MARCH_GROWTH * dv_last)
            floor = MARCH_ENTRY * FIT_WINDOW if g > FIT_WINDOW else MARCH_KEEP * g
            while dv > 1e-3 * volume_tol and count[0] < max_solves:
                vt = round(v - dv, 12)
                try:
                    new = solve(vt, fixed, initial=cur, mesh=m, check_limits=False)
                except (NoPinnedSurfaceError, ConvergenceError):
                    dv *= 0.5
                    continue
                if angle_gap(new)[0] < floor:
                    dv *= 0.5  # a dive through the window (or onto a cliff past the limit)
                    continue
                cur, v, dv_last = new, vt, dv
                break
            else:
                break
        fit = np.array([(vv, gg) for vv, gg, _ in states if g_min <= gg <= FIT_WINDOW])
        if len(fit) < 3:
            reason = f"fewer than 3 states in the fit window on the {d} design"
            continue
        deg = 3 if len(fit) >= 5 else 2
        c_hi = np.polyfit(fit[:, 1], fit[:, 0], deg)
        v_hi = float(np.polyval(c_hi, 0.0))
        v_lo = float(np.polyval(np.polyfit(fit[:, 1], fit[:, 0], deg - 1), 0.0))
        reach = float(np.polyval(c_hi, float(np.arccos(cap)))) - v_hi
        return done(conclusive=True, limit=v_hi, extrapolation_error=abs(v_hi - v_lo), reach=reach,
                    tip=int(states[-1][2]), reason="vertical", design_sine=float(d), dofs=int(cur.dofs),
                    fit={"volume_fraction": [float(s[0]) for s in states],
                         "angle_gap": [float(s[1]) for s in states]})
    return done(reason=reason)


def existence_at(array, tip_positions, tip_heights, volume_fraction: float, settings=None, *,
                 levels: int = 1, refine_within: float = math.inf, step: float = 0.01,
                 volume_tol: float = 2e-4, designs=FALLBACK_DESIGNS, max_solves: int = 60) -> dict:
    """Whether a surface pinned on every tip exists at these tips at ``V/V_flat =
    volume_fraction``: a decision by the physical criterion of :func:`existence_limit` (the
    surface turning vertical at a tip edge, the simple root of the angle gap ``g(V)``), made
    for tips in any arrangement (clustered tips included) and at a volume next to the limit.

    Phase 1: continuation from ``V_flat`` on the solver's adaptive meshes in steps of ``step``
    (halved on failure), until the angle gap enters the fit window (``g <= FIT_WINDOW``) or the
    target volume is solved first (then: exists, far from the limit, ``reason='solved'``).
    Phase 2: on one fixed mesh built at the tips with ring layers designed for the first sine of
    ``designs`` the solver converges on (the fallback ladder of :func:`existence_limit`), a
    march down in ``V`` from the last phase-1 state outside the window, each state warm-started
    from the previous one, the next step 35 % of the way to the root predicted by the last two
    states, at most ``MARCH_GROWTH`` times the last accepted step, and a trial state accepted
    only if it does not dive through the window (``g`` at least ``MARCH_ENTRY FIT_WINDOW`` when
    entering it, at least ``MARCH_KEEP`` of the previous ``g`` inside); until ``g`` is below
    0.85 ``arccos(design)``.  The limit ``V*`` is the value at ``g = 0`` of the least-squares
    fit of ``V(g)`` through the states with ``arccos(design) <= g <= FIT_WINDOW`` (cubic from 5
    states, else quadratic), its extrapolation error the difference from the fit one degree
    lower.  Why not :func:`existence_limit` itself: on clustered tips whose surface is steep
    already at ``V_flat`` (the 6x6 of issue 13: ``sin phi = 0.94`` at tip 10), ``g(V)`` is flat
    and then drops sharply, so its linear predictor proposes volume steps of 0.3, each failing
    and halved, and its entry step lands past the window: inconclusive after ~100 solves.

    ``levels=2``: the decision repeated with every mesh length divided by ``LEVEL_FACTOR``
    (only if the first level's limit lies within ``refine_within`` of ``volume_fraction``);
    ``error`` is then the largest of the two extrapolation errors and the difference of the
    two limits, and ``limit`` the finer level's.

    Returns ``{'exists': True | False | None, 'limit', 'error', 'reach', 'last_admissible',
    'reason', 'tip', 'levels'}``: ``exists`` True when ``volume_fraction >= limit`` (or phase 1
    solved it far from vertical), False below, None when no level was conclusive; ``reach``:
    how far above the limit the surface's contact sine reaches ``settings.max_contact_sine``
    (the solver's cap: closer to the limit than this no solve with the physical checks on
    converges); ``tip``: where the surface turns vertical; ``levels``: per level the limit,
    its extrapolation error, the design, the dofs and the solves."""
    from .interface import InterfaceSolverSettings

    settings = InterfaceSolverSettings() if settings is None else settings
    X, h = _tips(array, tip_positions, tip_heights)
    v = float(volume_fraction)
    rows = []
    for lev in range(int(levels)):
        s = settings if lev == 0 else settings.refined(LEVEL_FACTOR ** lev)
        if lev > 0 and not (rows[0]["conclusive"] and rows[0]["reason"] == "vertical"
                            and abs(v - rows[0]["limit"]) < refine_within):
            break
        rows.append(_limit_on_level(array, X, h, v, s, step, volume_tol, designs, max_solves))
    good = [r for r in rows if r["conclusive"]]
    summary = [{k: r.get(k) for k in ("limit", "extrapolation_error", "design_sine", "dofs", "solves",
                                       "reason")} for r in rows]
    if not good:
        r = rows[-1]
        return {"exists": None, "limit": math.nan, "error": math.nan, "reach": math.nan,
                "last_admissible": r["last_admissible"], "reason": r["reason"], "tip": r["tip"],
                "levels": summary}
    r = good[-1]
    if r["reason"] == "solved":
        return {"exists": True, "limit": math.nan, "error": math.nan, "reach": math.nan,
                "last_admissible": r["last_admissible"], "reason": "solved", "tip": r["tip"],
                "levels": summary}
    err = max(x["extrapolation_error"] for x in good if x["reason"] == "vertical")
    lims = [x["limit"] for x in good if x["reason"] == "vertical"]
    if len(lims) >= 2:
        err = max(err, abs(lims[-1] - lims[-2]))
    return {"exists": bool(v >= r["limit"]), "limit": float(r["limit"]), "error": float(err),
            "reach": float(r["reach"]), "last_admissible": r["last_admissible"], "reason": "vertical",
            "tip": r["tip"], "levels": summary}
