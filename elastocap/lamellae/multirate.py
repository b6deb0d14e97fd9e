"""Multirate ROS2 stepper for the plate array: only the plates whose local error asks for it take
small steps (issue #12 section 3; ``solver.method=multirate``).

Why: in the defect scene the bundling fronts cross the array in a time proportional to N, and
while they move a global step follows the fastest plate on the front, so a global integrator
takes a number of steps proportional to N, each costing O(N) (benchmarks/bench_scaling.py).

Scheme (the recursive refinement of Savcenco, Hundsdorfer & Verwer, BIT 47 (2007) 137, on the
four-stage Rosenbrock W-method ROS34PW2 of Rang & Angermann, BIT 45 (2005) 761: order 3 for any
matrix W, so a Jacobian kept over several steps and one that ignores the coupling to the plates
outside a refined set both keep the order; L-stable; embedded solution of order 2):

1. a macro step H for every component (:func:`ros_step`, the Jacobian of the array as W);
2. the *unit* n (tilt theta_n and volume V_n) is refined when its scaled error
   ``|e| / (atol + rtol max(|y|, |y1|))`` exceeds 1; the refined set is widened by ``buffer``
   units on either side, and re-integrated over the macro step in two half steps, each unit of
   the set with the same ROS2 step, the plates outside the set given at the stage times by the
   cubic Hermite interpolant of the enclosing level (values and derivatives at both ends);
   the units of a half step whose error still exceeds 1 are refined again, recursively
   (``max_level`` levels, then "step size underflow");
3. the right-hand side of a refined set is evaluated for its units only (the meniscus of its
   cells and of the cells left of it, O(set size)), so the cost of a macro step is O(N) plus
   O(refined units x levels);
4. the macro step size follows the usual controller ``H (0.9 / E)^(1/3)`` with E the
   ``(1 - refine_fraction)`` quantile of the unit errors: most of the array is accurate at H,
   the rest is refined;
5. the dense output is the coarse Hermite interpolant with the refined pieces laid over it,
   unit by unit.

A failed right-hand side (no meniscus at a stage state: plates crossing) in the macro step
shrinks H (the linear solve couples every component); in a refined set it refines the set.
With contacts, closed cells or receding end menisci the set's right-hand side falls back to
the full evaluation (correct, O(N)).  The drying event of a cell (its meniscus reaches the substrate) is
integrated by the refinement (the step that crosses it resolves the jump of the moment under
error control) and then applied in place (:meth:`MultirateStepper.set_dry`) without a new
stepper: a one-step method carries no history, and the only right-hand sides that change are
those of the two plates of the cell.
"""

from __future__ import annotations

import numpy as np

#: ROS34PW2 (Rang & Angermann, BIT 45 (2005) 761): a Rosenbrock W-method of order 3 for any
#: matrix W (stage form ``(I - gamma h W) k_i = f(y + h sum_j a_ij k_j) + h W sum_j g_ij k_j``),
#: L-stable and stiffly accurate, with an embedded solution of order 2
GAMMA = 4.3586652150845900e-01
A = np.array([[0.0, 0.0, 0.0], [8.7173304301691801e-01, 0.0, 0.0],
              [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0], [0.0, 0.0, 1.0]])
G = np.array([[0.0, 0.0, 0.0], [-8.7173304301691801e-01, 0.0, 0.0],
              [-9.0338057013044082e-01, 5.4180672388095326e-02, 0.0],
              [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01]])
B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, 4.3586652150845900e-01])
B_HAT = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 5.0e-01, 2.1793326075422950e-01])
C = A.sum(axis=1)  #: stage times (fractions of h)
ORDER_EMB = 2  #: order of the embedded solution: the controller's exponent is 1 / (ORDER_EMB + 1)
EXP = 1.0 / (ORDER_EMB + 1)
#: loosest rtol accepted (stepper.make): at 1e-5 the defect scene (N = 100) dried 35 cells out of
#: turn against the reference (benchmarks/bench_scaling.py --ladder), at 1e-6 none
MAX_RTOL = 1e-6


def ros_step(fun, lu, W, t, y, f0, h):
    """One ROS34PW2 step of size h from (t, y) with f0 = f(t, y): ``(y1, error)`` or None when a
    stage's right-hand side is not finite.  ``lu`` factorises ``I - GAMMA h W``; ``W`` (sparse)
    multiplies the stage coupling terms."""
    k = []
    for i in range(4):
        if i == 0:
            fi = f0
        else:
            fi = fun(t + C[i] * h, y + h * sum(A[i, j] * k[j] for j in range(i) if A[i, j]))
            if not np.all(np.isfinite(fi)):
                return None
            fi = fi + h * (W @ sum(G[i, j] * k[j] for j in range(i)))
        k.append(lu.solve(fi))
    y1 = y + h * sum(B[i] * k[i] for i in range(4))
    err = h * sum((B[i] - B_HAT[i]) * k[i] for i in range(4))
    return y1, err


def _hermite(t, ta, tb, ya, fa, yb, fb):
    """Cubic Hermite interpolant on [ta, tb] at t (scalar or broadcastable arrays), its end slopes
    limited as in monotone piecewise-cubic interpolation (Fritsch & Carlson, SIAM J. Numer. Anal.
    17 (1980) 238): a slope against the secant is 0, one above 3 secants is 3 secants.  Why: at a
    stiff transient inside a step the slope at its start is many times the secant and the plain
    cubic overshoots (plates drawn through their neighbours); where the solution is smooth at
    the step's scale the slopes are near the secant and the cubic is unchanged."""
    h = tb - ta
    sec = (yb - ya) / h
    lim = 3.0 * np.abs(sec)
    fa = np.where(fa * sec > 0, np.clip(fa, -lim, lim), 0.0)
    fb = np.where(fb * sec > 0, np.clip(fb, -lim, lim), 0.0)
    s = (t - ta) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * ya + (s3 - 2 * s2 + s) * h * fa + (-2 * s3 + 3 * s2) * yb
            + (s3 - s2) * h * fb)


class _Piece:
    """Hermite pieces of one refined unit set: breakpoints ``tt`` (k+1,), values ``Y`` and
    derivatives ``F`` (k+1, 2|S|) on components ``idx``."""

    __slots__ = ("idx", "tt", "Y", "F")

    def __init__(self, idx, tt, Y, F):
        self.idx, self.tt, self.Y, self.F = idx, np.asarray(tt, float), np.asarray(Y), np.asarray(F)

    def at(self, t):
        """Values (|idx|,) at scalar t (clipped to the pieces)."""
        j = int(np.clip(np.searchsorted(self.tt, t, side="right") - 1, 0, self.tt.size - 2))
        return _hermite(t, self.tt[j], self.tt[j + 1], self.Y[j], self.F[j], self.Y[j + 1], self.F[j + 1])

    def many(self, ts):
        """Values (|idx|, len(ts)) at the times ts (clipped to the pieces)."""
        j = np.clip(np.searchsorted(self.tt, ts, side="right") - 1, 0, self.tt.size - 2)
        return _hermite(ts[None, :], self.tt[j][None, :], self.tt[j + 1][None, :], self.Y[j].T, self.F[j].T,
                        self.Y[j + 1].T, self.F[j + 1].T)


class SubsetRhs:
    """Right-hand side of the units ``S`` (sorted plate indices) at a state given by their own
    values and, for the neighbouring plates and cells, by ``outer(t, comps)``.  Mirrors
    :class:`elastocap.lamellae.dynamics._Rhs` (moments of the two cells of each plate, the
    evaporation of its own cell, the last-wet-rate rule of a cell that reports touchdown)."""

    def __init__(self, rhs):
        self.rhs = rhs
        self.n = rhs.n
        # contacts, closed cells and receding end menisci (ArrayModel.ends, where the model has
        # it) couple cells beyond the set's neighbours or change the cell state: the full evaluation
        self.full_only = rhs.contact is not None or rhs.closed is not None or bool(getattr(rhs.model, "ends", False))
        self.nunits = 0  #: units evaluated in all (a full evaluation counts n)
        self._plans = {}

    def _plan(self, S):
        """Index maps of the set S (cached for the last few sets: a refined set is evaluated
        about ten times): the plates it needs, its halo, its cells and their neighbours."""
        key = (S.size, S.tobytes())
        plan = self._plans.get(key)
        if plan is None:
            n = self.n
            need = np.union1d(np.union1d(S, (S - 1) % n), (S + 1) % n)
            halo = np.setdiff1d(need, S, assume_unique=True)
            C = np.union1d(S, (S - 1) % n)  # the cells touching the set's plates
            plan = (need, halo, np.concatenate([halo, n + halo]), np.searchsorted(need, S), np.searchsorted(need, halo),
                    C, np.searchsorted(need, C), np.searchsorted(need, (C + 1) % n), np.searchsorted(C, S),
                    np.searchsorted(C, (S - 1) % n))
            if len(self._plans) > 64:
                self._plans.clear()
            self._plans[key] = plan
        return plan

    def __call__(self, t, S, yS, outer):
        from elastocap.errors import ElastocapError

        rhs, n = self.rhs, self.n
        m = S.size
        if self.full_only or m == n:
            y = np.empty(2 * n)
            rest = np.setdiff1d(np.arange(n), S)
            y[rest], y[n + rest] = outer(t, rest), outer(t, n + rest)
            y[S], y[n + S] = yS[:m], yS[m:]
            f = rhs(t, y)
            self.nunits += n
            return np.concatenate([f[S], f[n + S]])
        model, wet = rhs.model, rhs.wet
        self.nunits += m
        need, halo, hc, pos_S, pos_h, C, pc, pr, iS, iL = self._plan(S)
        th = np.empty(need.size)
        V = np.empty(need.size)
        th[pos_S], V[pos_S] = yS[:m], yS[m:]
        hv = outer(t, hc)
        th[pos_h], V[pos_h] = hv[:halo.size], hv[halo.size:]
        Ve = np.where(wet[C], V[pc], 0.0)
        try:
            st = model._menisc("cell_state", th[pc], th[pr], Ve)
        except (ElastocapError, ArithmeticError, ValueError) as err:
            rhs.failed += 1
            rhs.last_error = err
            return np.full(2 * m, np.nan)
        wc = wet[C]
        ML = np.where(wc, np.asarray(st.M_left), 0.0)
        MR = np.where(wc, np.asarray(st.M_right), 0.0)
        M = ML[iS] + MR[iL]
        dth = -(yS[:m] - 0.5 * np.pi) + M / model.k_b
        sealed = None if rhs.sealed is None else rhs.sealed[S]
        arc = np.asarray(st.arc_length)[iS]
        dV = np.asarray(model.volume_rates(arc, Ve[iS], wet[S], sealed, None, None), float)
        if model.eps:
            case = np.asarray(st.case)[iS]
            term = wet[S] & model.is_terminal(case)
            live = wet[S] & ~term
            rhs.last_rate[S[live]] = dV[live]
            if term.any():
                dV = np.where(term, rhs.last_rate[S], dV)
        return np.concatenate([dth, dV])


class MultirateStepper:
    """The stepper interface of :mod:`elastocap.lamellae.stepper` (``step()``, ``t``, ``y``,
    ``status``, ``step_size``, ``dense_output()``) over the scheme of the module docstring.

    ``fun`` must be the integrator's right-hand side object (``dynamics._Rhs``: the model, the
    wet mask, the counters), ``jac`` its Jacobian (sparse)."""

    def __init__(self, fun, jac, t0, y0, t_bound, rtol, atol, max_step, first_step=None, *, buffer=2,
                 refine_fraction=0.05, max_level=40, max_refined_fraction=0.5):
        self.rhs, self.jac = fun, jac
        self.n = fun.n
        self.sub = SubsetRhs(fun)
        self.rtol, self.atol, self.max_step = float(rtol), float(atol), float(max_step)
        self.t_bound = float(t_bound)
        self.buffer, self.q, self.max_level = int(buffer), float(refine_fraction), int(max_level)
        self.max_refined = float(max_refined_fraction)
        self.t = float(t0)
        self.y = np.asarray(y0, float).copy()
        self.f = np.asarray(fun(self.t, self.y), float)
        if not np.all(np.isfinite(self.f)):
            raise RuntimeError("multirate: the right-hand side fails at the initial state")
        self.h = float(first_step) if first_step else 1e-3
        self.t_old = self.t
        self.status = "running" if self.t < self.t_bound else "finished"
        self.message = ""
        self.stats = dict(macro_rejected=0, refined_steps=0, refined_units=0, max_level=0)
        self._dense = None
        self._J, self._J_age = None, 0
        self.jac_every = 1  #: macro steps between Jacobians (sooner after a rejection or an event)

    # -- helpers ---------------------------------------------------------------------------
    @property
    def step_size(self):
        return self.t - self.t_old

    def _unit_err(self, y0, y1, e):
        sc = np.abs(e) / (self.atol + self.rtol * np.maximum(np.abs(y0), np.abs(y1)))
        sc = np.where(np.isfinite(sc), sc, np.inf)
        m = sc.size // 2
        return np.maximum(sc[:m], sc[m:])

    def _widen(self, units, within=None):
        n = self.n
        if units.size == 0:
            return units
        w = np.unique((units[:, None] + np.arange(-self.buffer, self.buffer + 1)[None, :]) % n)
        return w if within is None else np.intersect1d(w, within, assume_unique=True)

    def set_dry(self, cells, y):
        """Cells dried at the end of the last step (the driver has set the rhs' wet mask and
        their volumes in ``y`` to 0): take ``y`` and refresh the right-hand side of the units
        it changes (the cells' own and the plates on either side)."""
        n = self.n
        self.y = np.asarray(y, float).copy()
        units = np.unique(np.concatenate([cells, (cells + 1) % n, (cells - 1) % n]))
        y = self.y
        outer = lambda t, comps: y[comps]  # noqa: E731
        f = self.sub(self.t, units, np.concatenate([y[units], y[n + units]]), outer)
        self._J = None  # the cells' rows changed
        if np.all(np.isfinite(f)):
            self.f[units], self.f[n + units] = f[:units.size], f[units.size:]
        else:
            self.f = np.asarray(self.rhs(self.t, self.y), float)

    # -- the macro step --------------------------------------------------------------------
    def step(self):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        n, t, y, f = self.n, self.t, self.y, self.f
        if self._J is None or self._J_age >= self.jac_every:  # a W-method: any matrix keeps order 2
            self._J, self._J_age = sp.csc_matrix(self.jac(t, y)), 0
        self._J_age += 1
        J = self._J
        I = sp.identity(2 * n, format="csc")
        fresh = self._J_age == 1
        for _ in range(60):
            H = min(self.h, self.max_step, self.t_bound - t)
            if H < 1e-14 * max(1.0, abs(t)):
                self.status, self.message = "failed", "step size underflow"
                return
            try:
                lu = splu(sp.csc_matrix(I - GAMMA * H * J))
                res = ros_step(self.rhs, lu, J, t, y, f, H)
                if res is None:
                    raise ArithmeticError
            except (ArithmeticError, RuntimeError):
                self.h = 0.25 * H
                self.stats["macro_rejected"] += 1
                if not fresh:  # first suspect the old matrix
                    J = self._J = sp.csc_matrix(self.jac(t, y))
                    self._J_age, fresh = 1, True
                continue
            y1, e = res
            err = self._unit_err(y, y1, e)
            k = max(1, int(np.ceil(self.q * n)))
            E = float(np.partition(err, n - k)[n - k]) if k < n else float(np.max(err))
            bad = np.flatnonzero(err > 1.0)
            if bad.size > self.max_refined * n or not np.isfinite(E):
                self.h = H * max(0.2, min(0.5, 0.9 * (1.0 / max(E, 1e-300)) ** EXP)) if np.isfinite(E) else 0.25 * H
                self.stats["macro_rejected"] += 1
                if not fresh:
                    J = self._J = sp.csc_matrix(self.jac(t, y))
                    self._J_age, fresh = 1, True
                continue
            break
        else:
            self.status, self.message = "failed", "macro step rejected 60 times"
            return
        t1 = t + H
        pieces = []
        ynew = y1.copy()
        if bad.size:
            S = self._widen(bad)
            f1c = np.asarray(self.rhs(t1, y1), float)  # the coarse end slope, for the interface
            if not np.all(np.isfinite(f1c)):
                f1c = f.copy()

            def outer(tq, comps, y=y, f=f, y1=y1, f1c=f1c):
                return _hermite(tq, t, t1, y[comps], f[comps], y1[comps], f1c[comps])

            cS = np.concatenate([S, n + S])
            J_S = J[cS][:, cS].tocsc()
            yS, _, pieces = self._refine(S, J_S, t, t1, y[cS], f[cS], outer, 1)
            if yS is None:
                self.status, self.message = "failed", "step size underflow in a refined set"
                return
            ynew[cS] = yS
        fnew = np.asarray(self.rhs(t1, ynew), float)  # full: the next step's slope, the end cases
        if not np.all(np.isfinite(fnew)):
            self.status, self.message = "failed", "the right-hand side fails at the end of a step"
            return
        self._dense = (t, t1, y.copy(), f.copy(), ynew.copy(), fnew.copy(), pieces)
        self.t_old, self.t, self.y, self.f = t, t1, ynew, fnew
        fac = 0.9 * (1.0 / max(E, 1e-10)) ** EXP
        self.h = H * min(2.0, max(0.2, fac))
        if self.t >= self.t_bound:
            self.status = "finished"

    def _refine(self, S, J_S, ta, tb, ya, fa, outer, level):
        """(values at tb, slopes at tb, pieces) of units ``S`` over [ta, tb] in two half steps
        (recursively refined where their error asks); (None, None, None) past ``max_level``."""
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        n, m = self.n, S.size
        self.stats["max_level"] = max(self.stats["max_level"], level)
        if level > self.max_level:
            return None, None, None
        h = 0.5 * (tb - ta)
        cS = np.concatenate([S, n + S])
        try:
            lu = splu(sp.csc_matrix(sp.identity(2 * m, format="csc") - GAMMA * h * J_S))
        except RuntimeError:
            lu = None
        tt, Ys, Fs, sub_pieces = [ta], [ya], [fa], []
        yc, fc, tc = ya, fa, ta
        for _half in range(2):
            te = tc + h
            self.stats["refined_steps"] += 1
            self.stats["refined_units"] += m
            res = None
            if lu is not None:
                res = ros_step(lambda tq, yq: self.sub(tq, S, yq, outer), lu, J_S, tc, yc, fc, h)
            if res is not None:
                yb, e = res
                err = self._unit_err(yc, yb, e)
                fb = self.sub(te, S, yb, outer)
                err = np.where(np.isfinite(fb[:m]) & np.isfinite(fb[m:]), err, np.inf)
                badl = np.flatnonzero(err > 1.0)
            else:
                yb, fb = yc.copy(), fc.copy()
                badl = np.arange(m)
            if badl.size:
                F = self._widen(S[badl], within=S)
                lF = np.searchsorted(S, F)
                cF = np.concatenate([lF, m + lF])

                def inner(tq, comps, yc=yc, fc=fc, yb=yb, fb=fb, tc=tc, te=te):
                    # components of S from this half step's interpolant, the rest from outside
                    comps = np.asarray(comps)
                    u = comps % n
                    li = np.searchsorted(S, u)
                    inS = (li < m) & (S[np.minimum(li, m - 1)] == u)
                    out = np.empty(comps.size)
                    if not inS.all():  # only what lies outside S is asked of the enclosing level
                        out[~inS] = outer(tq, comps[~inS])
                    if inS.any():
                        loc = li[inS] + np.where(comps[inS] >= n, m, 0)
                        out[inS] = _hermite(tq, tc, te, yc[loc], fc[loc], yb[loc], fb[loc])
                    return out

                yF, fF, pF = self._refine(F, J_S[cF][:, cF].tocsc(), tc, te, yc[cF], fc[cF], inner, level + 1)
                if yF is None:
                    return None, None, None
                yb = yb.copy()
                yb[cF] = yF
                fb = self.sub(te, S, yb, outer)
                if not np.all(np.isfinite(fb)):
                    fb = fb.copy()
                    fb[cF] = fF
                sub_pieces.extend(pF)
            tt.append(te)
            Ys.append(yb)
            Fs.append(fb)
            yc, fc, tc = yb, fb, te
        pieces = [_Piece(cS, tt, Ys, Fs)] + sub_pieces
        return yc, fc, pieces

    def dense_output(self):
        t, t1, y, f, y1, f1, pieces = self._dense

        def sol(tq):
            tq = np.asarray(tq, float)
            scalar = tq.ndim == 0
            ts = np.atleast_1d(tq)
            out = _hermite(ts[None, :], t, t1, y[:, None], f[:, None], y1[:, None], f1[:, None])
            for p in pieces:  # parents before their children; a piece covers its own interval only
                inside = np.flatnonzero((ts >= p.tt[0]) & (ts <= p.tt[-1]))
                if inside.size:
                    out[np.ix_(p.idx, inside)] = p.many(ts[inside])
            return out[:, 0] if scalar else out

        return sol
