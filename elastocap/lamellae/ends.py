r"""The end menisci of every cell: the liquid column recedes from the open ends at the entry pressure.

Units as in :mod:`elastocap.lamellae.dynamics` (lengths ``L``, pressures ``sigma/L``, energies
``sigma L^2`` per unit depth).  Derivation and checks: docs/errata/lamellae.md section 12.

A cell of the 2-D model is a channel of depth ``W`` (``w = W/L``) open at its two ends.  Its liquid
is a column of cross-section ``v`` (per unit length of the channel) over a length ``f W``
(``0 < f <= 1``); the volume per unit depth the model tracks is ``V = f v``.  With ``e(theta, v)``
the interface energy per unit length of a full column *including the wetted substrate*
(``E_cell - d cos(alpha)``: the convention of :mod:`elastocap.lamellae.meniscus` leaves out the
substrate, which is wet whatever the column's length), the energy per unit depth is
``f e(theta, V/f)``, and the column takes the length that minimises it (the end menisci move
freely once they leave the edges of the channel's ends):

    d/df [f e(V/f)] = e(v) - v e_v(v) = e - v p,      p = e_v = dE/dV (the liquid pressure).

The column recedes (``f < 1``) where ``p V < e``; it then stands at the cross-section ``v*``
where ``p(v*) v* = e(v*)``: the Mayer-Stowe/Princen condition, a receding end meniscus of zero
net surface work, at the *entry pressure* ``p* = e(v*)/v*`` (about ``-cos(alpha)(2 + d)/A``;
:func:`entry_pressure` computes it for any cell).  Then

    E_cell = f e(v*) + d cos(alpha) = V p*(theta) + d cos(alpha),
    M_i = -dE/dtheta_i |_V = -V dp*/dtheta_i = f M_i^(2-D)(theta, v*)   (envelope: e_v = p).

The suction of a cell is capped at ``-p*``: its moments stay finite whatever the gap.

For the pinned, sagging meniscus (the only one whose suction can exceed the entry pressure: a
meniscus slid down its plates has ``p V > e``) the arc through the two tips at pressure ``p < 0``
is explicit: chord ``c``, radius ``R = -1/p``, ``sin(beta) = c/(2R)``,

    v(p) = A_chord - R^2 (beta - sin(beta) cos(beta)),   e(p) = 2 R beta - cos(alpha) (2 + d),

so ``h(p) = p v(p) - e(p)`` has ``h_p = v > 0`` (with ``de = p dv``) and ``h_pp = v_p > 0``:
Newton's iteration from ``p = 0`` (where ``h = -e > 0``) converges monotonically to ``p*``, and
``dp*/dtheta = -h_theta / v*`` (implicit function; ``h_theta`` by complex step).  Solving for the
pressure, not the volume, keeps this well conditioned between nearly touching tips, where
``dp/dv ~ 1/gap^3``.

The closed cell (:func:`elastocap.lamellae.contact.closed_cell` with ``entry=True``) recedes by the
same rule, with its own ``e(v)`` (pinned end menisci of stiffness ``k``), in closed form.

Evaporation (finite-depth law, :mod:`elastocap.lamellae.evaporation`): the receded column
evaporates through its top meniscus over its length (exposed length ``f s(v*)``) and through its
two end faces, of area ``v*`` each: ``S = f s(v*) + 2 v*/w``.
"""

from __future__ import annotations

import numpy as np

#: Newton iterations for the entry pressure (quadratic convergence from p = 0; 6-8 suffice)
MAX_ITER = 40


def chord_area(theta_l, theta_r, d):
    """Area below the chord between the two tips (hinges (0, 0), (d, 0); complex-safe)."""
    return 0.5 * (d * np.sin(theta_r) + (d + np.cos(theta_r)) * np.sin(theta_l) - np.cos(theta_l) * np.sin(theta_r))


def chord(theta_l, theta_r, d):
    cx = d + np.cos(theta_r) - np.cos(theta_l)
    cy = np.sin(theta_r) - np.sin(theta_l)
    return np.sqrt(cx * cx + cy * cy)


def pinned_arc(theta_l, theta_r, p, d, alpha):
    """(v, e, arc) of the pinned arc through the tips at pressure ``p < 0`` (sagging); complex-safe.
    ``e`` includes the wetted substrate (``-d cos(alpha)``)."""
    c = chord(theta_l, theta_r, d)
    A = chord_area(theta_l, theta_r, d)
    R = -1.0 / p
    s = 0.5 * c / R
    b = np.arcsin(s)
    seg = R * R * (b - s * np.sqrt(1.0 - s * s))
    arc = 2.0 * R * b
    return A - seg, arc - np.cos(alpha) * (2.0 + d), arc


def _h(theta_l, theta_r, p, d, alpha):
    v, e, _ = pinned_arc(theta_l, theta_r, p, d, alpha)
    return p * v - e, v


def entry_pressure(theta_l, theta_r, d, alpha):
    """``p*`` (< 0) of pinned sagging menisci: the root of ``p v(p) = e(p)`` (module docstring)."""
    tl, tr = np.asarray(theta_l, float), np.asarray(theta_r, float)
    A = chord_area(tl, tr, d)
    e0 = chord(tl, tr, d) - np.cos(alpha) * (2.0 + d)  # e of the flat meniscus
    p = e0 / A  # one Newton step from p = 0: right of the root (h convex, increasing)
    for _ in range(MAX_ITER):
        h, v = _h(tl, tr, p, d, alpha)
        dp = h / v
        p = p - dp
        if np.all(np.abs(dp) <= 1e-14 * np.abs(p)):
            break
    return p


def entry_gradient(theta_l, theta_r, p, d, alpha):
    """(dp*/dtheta_l, dp*/dtheta_r, v*, arc*) at the entry pressure ``p`` (implicit function)."""
    tl, tr = np.asarray(theta_l, float), np.asarray(theta_r, float)
    hc = 1e-30
    hl = np.imag(_h(tl + 1j * hc, tr, p, d, alpha)[0]) / hc
    hr = np.imag(_h(tl, tr + 1j * hc, p, d, alpha)[0]) / hc
    v, _, arc = pinned_arc(tl, tr, p, d, alpha)
    return -hl / v, -hr / v, v, arc


def receding(case, V, pressure, energy, d, alpha, terminal, closed_mask=None):
    """Mask of the open cells whose column recedes: wet, not terminal, ``p V < e``."""
    e = np.asarray(energy, float) - d * np.cos(alpha)
    m = ~np.asarray(terminal, bool) & (np.asarray(V) > 0) & (np.asarray(pressure) * V < e)
    if closed_mask is not None:
        m &= ~np.asarray(closed_mask, bool)
    return m


def receded(theta_l, theta_r, V, d, alpha):
    """(E_cell, M_left, M_right, p*, f, v*, arc*) of receded cells whose column stands pinned at
    the tips (closed form, module docstring)."""
    p = entry_pressure(theta_l, theta_r, d, alpha)
    gl, gr, v, arc = entry_gradient(theta_l, theta_r, p, d, alpha)
    V = np.asarray(V, float)
    return V * p + d * np.cos(alpha), -V * gl, -V * gr, p, V / v, v, arc


#: root tolerance (relative, on v) of the column of a receded cell whose meniscus is slid
V_TOL = 1e-14


def receded_any(model, theta_l, theta_r, V):
    """Receded cells, pinned or slid: ``(E, M_left, M_right, p*, f, v*, arc*, state at v*, pinned)``.

    The column stands where ``g(v) = p(v) v - e(v) = 0`` (``g' = v p' > 0``).  If the meniscus at
    the pinned root (closed form) is the backend's pinned sagging state, that is the root
    (well conditioned: solved for the pressure); otherwise the root lies on the slid branch,
    found by the Illinois method on ``[V, A_chord]`` (``g(A_chord) = -e > 0``) with the
    backend's states, and ``M = f M^(2-D)(v*)`` (envelope), ``E = V e(v*)/v* + d cos(alpha)``."""
    d, alpha = model.d, model.alpha
    tl, tr, V = (np.asarray(x, float) for x in (theta_l, theta_r, V))
    out = [np.zeros(V.size) for _ in range(7)]
    p = entry_pressure(tl, tr, d, alpha)
    gl, gr, v, arc = entry_gradient(tl, tr, p, d, alpha)
    code = sagging_code(model.backend)
    ok = np.isfinite(v) & (v > V)
    st = model._menisc("cell_state", tl, tr, np.where(ok, v, V))
    pin = ok & (np.asarray(st.case) == code)
    out[:7] = [V * p + d * np.cos(alpha), -V * gl, -V * gr, p, V / v, v, arc]
    sl = np.flatnonzero(~pin)
    if sl.size:
        ca = np.cos(alpha)

        def g(vv):
            s_ = model._menisc("cell_state", tl[sl], tr[sl], vv)
            return -np.asarray(s_.curvature) * vv - (np.asarray(s_.energy) - d * ca), s_

        a, b = V[sl].copy(), chord_area(tl[sl], tr[sl], d)
        ga, gb = g(a)[0], g(b)[0]
        side = np.zeros(sl.size, int)
        for _ in range(200):
            m = (a * gb - b * ga) / (gb - ga)
            m = np.where((m > a) & (m < b), m, 0.5 * (a + b))
            gm, _ = g(m)
            left = gm < 0
            a, ga = np.where(left, m, a), np.where(left, gm, ga)
            b, gb = np.where(left, b, m), np.where(left, gb, gm)
            # Illinois: halve the stale end's value when the same end is kept twice
            gb = np.where(left & (side == -1), 0.5 * gb, gb)
            ga = np.where(~left & (side == 1), 0.5 * ga, ga)
            side = np.where(left, -1, 1)
            if np.all(b - a <= V_TOL * b):
                break
        vs = np.where(np.abs(ga) < np.abs(gb), a, b)
        _, s_ = g(vs)
        e = np.asarray(s_.energy) - d * ca
        f = V[sl] / vs
        vals = [V[sl] * e / vs + d * ca, f * np.asarray(s_.M_left), f * np.asarray(s_.M_right), e / vs, f, vs,
                np.asarray(s_.arc_length)]
        for k in range(7):
            out[k][sl] = vals[k]
        st = _merge(st, s_, sl)
    return (*out, st, pin)


def column_fraction(model, theta_l, theta_r, V):
    """Per cell, the fraction ``f`` of the depth its column fills (1 where it does not recede):
    from the backend's 2-D state, :func:`receding` and :func:`receded_any`."""
    tl, tr, V = (np.asarray(x, float) for x in (theta_l, theta_r, V))
    st = model._menisc("cell_state", tl, tr, V)
    f = np.ones(V.shape)
    r = np.flatnonzero(receding(st.case, V, -np.asarray(st.curvature), st.energy, model.d, model.alpha,
                                model.is_terminal(st.case)))
    if r.size:
        f[r] = receded_any(model, tl[r], tr[r], V[r])[4]
    return f


def _merge(st, s_, idx):
    import dataclasses

    f = {}
    for fl in dataclasses.fields(st):
        a = np.array(getattr(st, fl.name), copy=True)
        a[idx] = np.asarray(getattr(s_, fl.name))
        f[fl.name] = a
    return dataclasses.replace(st, **f)


def sagging_code(backend) -> int:
    return int([c for c, nm in backend.CASES.items() if str(nm) == "pinned_concave_up"][0])


def apply(model, theta_l, theta_r, Ve, st, closed=None):
    """(CellState, face) with the receding open cells' fields replaced (moments, energy, pressure,
    exposed top length: those of the column at v*, scaled by f) and, per cell, the area of its
    end faces for the finite-depth law (``Ve`` for a full column, ``v*`` for a receded one,
    :func:`contact.closed_face` for a closed cell).  Per cell (any shape, cells along the
    flattened arrays): the tilts of its two plates, its volume; ``st`` from the meniscus
    (closed cells already replaced)."""
    import dataclasses

    tl, tr = np.ravel(np.asarray(theta_l, float)), np.ravel(np.asarray(theta_r, float))
    Ve = np.ravel(np.asarray(Ve, float))
    face = Ve.copy()
    cm = None if closed is None else np.ravel(np.asarray(closed.mask))
    if cm is not None and cm.any():
        from elastocap.lamellae.contact import closed_face

        c = np.flatnonzero(cm & (Ve > 0))
        if c.size:
            face[c] = closed_face(tl[c], tr[c], Ve[c] + np.ravel(closed.shift)[c], model.d, model.alpha, model.depth,
                                  np.ravel(closed.side)[c])
    case = np.ravel(st.case)
    r = np.flatnonzero(receding(case, Ve, -np.ravel(st.curvature), np.ravel(st.energy), model.d, model.alpha,
                                model.is_terminal(case), cm))
    if not r.size:
        return st, face
    E, ML, MR, p, f, v, arc, sv, pin = receded_any(model, tl[r], tr[r], Ve[r])
    fld = {}
    code = sagging_code(model.backend)
    half = np.arcsin(np.clip(-0.5 * chord(tl[r], tr[r], model.d) * p, -1.0, 1.0))
    for name, val in (("M_left", ML), ("M_right", MR), ("energy", E), ("curvature", -p), ("arc_length", f * arc),
                      ("case", np.where(pin, code, np.asarray(sv.case))),
                      ("L_wet_left", np.where(pin, 1.0, np.asarray(sv.L_wet_left))),
                      ("L_wet_right", np.where(pin, 1.0, np.asarray(sv.L_wet_right))),
                      ("radius", np.where(pin, -1.0 / p, np.asarray(sv.radius))),
                      ("half_angle", np.where(pin, half, np.asarray(sv.half_angle)))):
        a = np.array(getattr(st, name), copy=True)
        a.reshape(-1)[r] = val
        fld[name] = a
    face[r] = v
    return dataclasses.replace(st, **fld), face


def jacobian_block(model, theta, Ve, cells, wet):
    """COO triplets (rows, cols, vals) of the receded cells' entries of the rate Jacobian
    (central differences of their closed-form moments and evaporating lengths; a few cells)."""
    n = model.n
    tl, tr, V = theta[cells], theta[(cells + 1) % n], Ve[cells]
    law, w = model.evaporation, model.depth
    end = 0.0 if (law == "paper" or not np.isfinite(w)) else 2.0 / w

    def F(a, b, vv):
        _, ML, MR, _, f, v, arc, _, _ = receded_any(model, a, b, vv)
        return ML, MR, f * arc + end * v

    h = 1e-6
    rows, cols, vals = [], [], []
    for k, col in enumerate((cells, (cells + 1) % n, n + cells)):
        ap, am = [tl.copy(), tr.copy(), V.copy()], [tl.copy(), tr.copy(), V.copy()]
        ap[k] = ap[k] + h
        am[k] = am[k] - h
        fp, fm = F(*ap), F(*am)
        dML, dMR, dS = ((x - y) / (2 * h) for x, y in zip(fp, fm))
        rows += [cells, (cells + 1) % n, n + cells]
        cols += [col] * 3
        vals += [dML / model.k_b, dMR / model.k_b, -model.eps * dS]
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
