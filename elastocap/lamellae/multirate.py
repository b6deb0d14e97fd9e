"""Multirate ROS2 stepper for the plate array: only the plates whose local error asks for it take
small steps (issue #12 section 3; ``solver.method=multirate``).

Why: in the defect scene the bundling fronts cross the array in a time proportional to N, and
while they move a global step follows the fastest plate on the front, so a global integrator
takes a number of steps proportional to N, each costing O(N) (benchmarks/bench_scaling.py).

Scheme (the recursive refinement of Savcenco, Hundsdorfer & Verwer, BIT 47 (2007) 137, on the
four-stage Rosenbrock W-method ROS34PW2 of Rang & Angermann, BIT 45 (2005) 761: order 3 for any
matrix W, so a Jacobian kept over several steps and one that ignores the coupling to the plates
outside a refined set both keep the order; L-stable; embedded solution of order 2):

1. a macro step H for every component (:func:`ros_step`, the Jacobian of the array as W, sparse LU);
2. the *component* q (interleaved: tilt theta_i -> q = 2i, volume V_i -> q = 2i + 1) is refined
   when its scaled error ``|e| / (atol + rtol max(|y|, |y1|))`` exceeds 1; the refined set is
   widened by ``buffer`` units (2 ``buffer`` components) on either side, and re-integrated over
   the macro step in two half steps, each component of the set with the same ROS step, the
   plates outside the set given at the stage times by the slope-limited cubic Hermite
   interpolant of the enclosing level (values and derivatives at both ends); the components of
   a half step whose error still exceeds 1 are refined again, recursively (``max_level``
   levels, then "step size underflow").  Why components and not units
   (a plate with the cell on its right, session 8): the mirror image of an array about a cell d
   maps plate d - k to plate d + 1 + k and cell d - k to cell d + k, i.e. q to 4d + 2 - q, so sets
   of components grown symmetrically in q are mirror images of each other and a symmetric array
   stays symmetric to round-off; sets of units are not, and broke the symmetry of the defect
   scene by about the tolerance at every refined step, which the scene's pairing instability
   amplifies (session 9, docs/lamellae-dynamics.md: BDF itself loses the pairing near the defect
   when one plate is tilted by 1e-5 rad at t = 0);
3. the exchange error: a refined set's edge components (one within the band outside the set)
   whose refined values differ from the enclosing level's by more than the tolerance show that the enclosing
   level's long step carried the set's error to its neighbours; the set is widened there and
   integrated again (:meth:`MultirateStepper._edges`, at most ``MAX_WIDEN`` times);
4. a refined set costs O(its size), not O(N): its right-hand side is evaluated for its own
   plates and cells and their neighbours only (:class:`SubsetRhs`, vectorised), W is its own Jacobian at
   the start of the set's step, assembled from the exact derivatives of those cells only
   (:meth:`SubsetRhs.band_q`), and ``I - gamma h W`` is factorised as a band (LAPACK ``gbtrf``, the
   components interleaved, :class:`_BandLocal`); the end slope of the coarse interpolant is evaluated
   on the set's halo only;
5. the next macro step is chosen by cost (:meth:`MultirateStepper._next_factor`): from the unit
   errors of this step, for each candidate ratio the refinement each unit would need and the
   work per unit time it implies (macro step, refined unit-steps, a fixed cost per refined half
   step, :data:`COST_MACRO`, :data:`COST_UNIT`, :data:`COST_HALF`); without refinement this is
   the usual controller ``H (0.9 / E)^(1/3)``;
6. the dense output is the coarse Hermite interpolant with the refined pieces laid over it,
   component by component.

A failed right-hand side (no meniscus at a stage state: plates crossing) in the macro step
shrinks H (the linear solve couples every component); in a refined set it refines the set.
A set whose plates touch a contact (or a closed cell), or any set with receding end menisci,
falls back to the full evaluation (correct, O(N)) and W to the block of the macro matrix; the
sets away from every contact keep the subset path.  The drying event of a cell (its meniscus reaches the substrate) is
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
#: turn against the reference (session 6's stepper, benchmarks/bench_scaling.py --ladder), at 1e-6
#: none (session 7's stepper: docs/lamellae-dynamics.md, the multirate table).  Session 8's
#: converging metric (the front error) shows 1e-6 is not enough from N = 200 on: the error at the
#: defect's moving front is far above the tolerance and the fronts pair differently near the
#: defect (at 1e-7 it recovers at N = 200, not at N = 400: the ladder in docs/lamellae-dynamics.md).
#: Kept at 1e-6: tightening it would not make the option accurate on that scene, only slower.
MAX_RTOL = 1e-6
#: the cost model of the macro step choice (:meth:`MultirateStepper._next_factor`), in units of
#: one plate's share of a macro step (a macro step of N plates costs COST_MACRO + N): measured
#: with pyinstrument on the defect scene at N = 200 (docs/lamellae-dynamics.md, multirate section;
#: COST_HALF was 100).  Session 9: COST_HALF = 300 is set for accuracy, not measured cost: at 100
#: (and 200) the model takes long macro steps refined deeply through the pairing transient, each
#: with a local error below the tolerance (measured against a tight solve from the same state),
#: whose sum the transient amplifies at about 4 / tau_m into an error of 5e-2 rad near the defect
#: by t = 3 tau_m and a lost front (N = 200, 400); at 300 the transient takes short macro steps,
#: almost unrefined, and the front error is below BDF's at the same rtol
#: (benchmarks/bench_scaling.py --ladder, ``--cost-half`` to compare)
COST_MACRO, COST_UNIT, COST_HALF = 40.0, 0.35, 300.0
#: candidate ratios of the next macro step to this one
_RATIOS = np.geomspace(0.2, 2.0, 21)
#: a refined set's edge unit whose refined value differs from the enclosing level's by more than
#: this (scaled as the error test) widens the set (exchange error, :meth:`MultirateStepper._edges`)
EDGE_TOL = 1.0
MAX_WIDEN = 4  #: widenings of one set refined in a macro step at most
MAX_WIDEN_INNER = 1  #: ... of a set refined inside a refined set (each widening integrates it again)
#: a macro step whose refinement has cost more than this many macro steps (by the cost model)
#: is abandoned and taken again at a quarter of its size: deep refinement that is dearer than
#: shorter macro steps (a stiff transient over the whole array)
MAX_REFINE_COST = 12.0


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



#: half bandwidths of the array's matrices in the interleaved ordering (theta_i -> 2i, V_i -> 2i+1):
#: dtheta_i depends on theta_i-1, V_i-1, theta_i, V_i, theta_i+1 (offsets -2 ... +2), dV_i on
#: theta_i, V_i, theta_i+1
KL = KU = 2
_OFF = np.arange(-KL, KU + 1)


def _stk(q, n):
    """Stacked index ([theta (n), V (n)]) of the interleaved components q (theta_i -> 2i, V_i -> 2i+1)."""
    q = np.asarray(q)
    return np.where(q % 2 == 0, q // 2, n + q // 2)


def _q_of(c, n):
    """Interleaved index of the stacked components c (the inverse of :func:`_stk`)."""
    c = np.asarray(c)
    return np.where(c < n, 2 * c, 2 * (c - n) + 1)


def _units_q(S):
    """The components (interleaved, sorted) of the units S (sorted plate indices): theta_s and V_s."""
    q = np.empty(2 * S.size, np.intp)
    q[0::2], q[1::2] = 2 * S, 2 * S + 1
    return q


def _to_q(ys):
    """A vector of units S in the stacked ordering [theta_S, V_S] -> the interleaved one."""
    m = ys.size // 2
    out = np.empty(2 * m)
    out[0::2], out[1::2] = ys[:m], ys[m:]
    return out


def _from_q(yq):
    return np.concatenate([yq[0::2], yq[1::2]])


class _Band:
    """The macro matrix W (sparse, the stacked ordering [theta, V]) as a periodic band in the
    interleaved ordering: ``B[o + KL, c] = W[(c + o) mod 2n, c]``.  ``ok`` is False when W has
    entries off the band (contact projections couple the plates of a cluster): the refined sets
    then use sparse LU on the extracted block (:class:`_SparseLocal`)."""

    def __init__(self, W, n):
        coo = W.tocoo()
        r, c, v = coo.row, coo.col, coo.data
        pr = np.where(r < n, 2 * r, 2 * (r - n) + 1)
        pc = np.where(c < n, 2 * c, 2 * (c - n) + 1)
        o = (pr - pc) % (2 * n)
        o = np.where(o > n, o - 2 * n, o)
        keep = v != 0
        self.ok = n >= 3 and bool(np.all(np.abs(o[keep]) <= KL))
        self.W, self.n = W, n
        if self.ok:
            B = np.zeros((KL + KU + 1, 2 * n))
            np.add.at(B, (o[keep] + KL, pc[keep]), v[keep])
            self.B = B

    @classmethod
    def of_columns(cls, n, o, pc, v):
        """A band from entries ``v`` at offsets ``o`` and interleaved columns ``pc`` (rows of a
        refined set only: :meth:`SubsetRhs.band`)."""
        self = cls.__new__(cls)
        self.ok, self.W, self.n = True, None, n
        self.B = np.zeros((KL + KU + 1, 2 * n))
        np.add.at(self.B, (o + KL, pc % (2 * n)), v)
        return self

    def local_q(self, Q, hg):
        """The factorised ``I - hg W_Q`` of the components Q (interleaved, sorted), W_Q the block
        of W on Q; vectors in the order of Q."""
        return _BandLocal(self, Q, hg) if self.ok else _SparseLocal(self.W, self.n, Q, hg)

    def local(self, S, hg):
        """:meth:`local_q` of the units S (sorted plates), vectors in the stacked ordering [theta_S, V_S]."""
        return _StackedLocal(self.local_q(_units_q(S), hg))


class _StackedLocal:
    """A local factor of a unit set with vectors in the stacked ordering [theta_S, V_S]."""

    def __init__(self, lu):
        self.lu = lu

    def solve(self, b):
        return _from_q(self.lu.solve(_to_q(b)))

    def __matmul__(self, x):
        return _from_q(self.lu @ _to_q(x))


class _BandLocal:
    """``I - hg W_Q`` on the components Q (interleaved, sorted; the set rotated to start after its
    largest gap, so that a set wrapping round the periodic array is one band), LU-factorised by
    LAPACK's banded ``gbtrf``: O(|Q|) work instead of a sparse extraction and ``splu``.  The
    couplings between components of Q that are not within the band of each other in the array
    (two clusters of the set, and the wrap-around link of a set that is the whole array) are
    dropped: a W-method keeps its order for any matrix.  ``solve`` and ``@`` take and give vectors
    in the order of Q."""

    def __init__(self, band, Q, hg):
        from scipy.linalg import lapack

        n2, M = 2 * band.n, Q.size
        gaps = (np.roll(Q, -1) - Q) % n2
        start = (int(np.argmax(gaps)) + 1) % M if M < n2 else 0
        pos = np.roll(np.arange(M), -start)
        gcol = Q[pos]
        self.q2s = pos  # rotated local index -> sorted local index
        q = np.arange(M)
        rows = q[None, :] + _OFF[:, None]
        valid = (rows >= 0) & (rows < M)
        valid &= gcol[np.clip(rows, 0, M - 1)] == (gcol[None, :] + _OFF[:, None]) % n2
        L = np.where(valid, band.B[:, gcol], 0.0)
        self.L, self.size = L, M
        ab = np.zeros((2 * KL + KU + 1, M))
        ab[KL:, :] = -hg * L  # ab[KL + KU + i - j, j] = A[i, j], i - j = o
        ab[KL + KU, :] += 1.0
        self._lapack = lapack
        self.lu, self.piv, info = lapack.dgbtrf(ab, KL, KU)
        if info != 0:
            raise RuntimeError("multirate: singular matrix in a refined set")

    def solve(self, b):
        x, info = self._lapack.dgbtrs(self.lu, KL, KU, b[self.q2s], self.piv)
        out = np.empty(self.size)
        out[self.q2s] = x
        return out

    def __matmul__(self, x):
        xi = x[self.q2s]
        y = np.zeros(self.size)
        M = self.size
        for k, o in enumerate(_OFF):  # y[c + o] += W[c + o, c] x[c]
            lo, hi = max(0, -o), min(M, M - o)
            y[lo + o:hi + o] += self.L[k, lo:hi] * xi[lo:hi]
        out = np.empty(M)
        out[self.q2s] = y
        return out


class _SparseLocal:
    """The fallback of :class:`_BandLocal` (W off the band): the block of W on Q, sparse LU."""

    def __init__(self, W, n, Q, hg):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        cS = _stk(Q, n)
        self.J = W[cS][:, cS].tocsc()
        self._lu = splu(sp.csc_matrix(sp.identity(Q.size, format="csc") - hg * self.J))
        self.solve = self._lu.solve

    def __matmul__(self, x):
        return self.J @ x


class _Piece:
    """Hermite pieces of one refined set: breakpoints ``tt`` (k+1,), values ``Y`` and
    derivatives ``F`` (k+1, |idx|) on the (stacked) components ``idx``."""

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
    """Right-hand side of a set of components at a state given by their own values and, for the
    neighbouring plates and cells, by ``outer(t, comps)`` (``comps`` stacked indices).  The set is
    given either as units S (sorted plate indices: ``__call__``, :meth:`band`, :meth:`full`, vectors
    [theta_S, V_S]) or as components Q (interleaved, sorted: :meth:`of_q`, :meth:`band_q`,
    :meth:`full_q`, vectors in the order of Q; what the stepper uses, session 9: the mirror image
    of the defect scene maps component q to 4d + 2 - q, so sets grown in q are mirror-symmetric,
    sets of units are not).  Mirrors :class:`elastocap.lamellae.dynamics._Rhs` (moments of the two
    cells of each plate, the evaporation of its own cell, the last-wet-rate rule of a cell that
    reports touchdown)."""

    def __init__(self, rhs):
        self.rhs = rhs
        self.n = rhs.n
        # receding end menisci (ArrayModel.ends, where the model has it) change every cell's state:
        # the full evaluation everywhere
        self.full_only = bool(getattr(rhs.model, "ends", False))
        #: cells in contact (closed cells are contacts): the projection of the contact forces
        #: couples the plates of a cluster and a closed cell has its own state, so a set that
        #: touches one (one of its plates' cells, or its own cells) takes the full evaluation; a
        #: set away from every contact keeps the subset path (the rates of the unconstrained model)
        self.blocked = None if rhs.contact is None else np.asarray(rhs.contact.mask(), bool)
        self.nunits = 0  #: units evaluated in all (a full evaluation counts n; a component counts 1/2)
        self.nbands = 0  #: subset Jacobians
        self._plans = {}

    def plan(self, Q):
        """Index maps of the components Q (cached for the last few sets: a refined set is
        evaluated about ten times): its plates P and cells Cv (positions iP, iC in Q), the cells
        whose state it needs (Call: its plates' cells and its own), the plates those need (need),
        the halo asked of ``outer`` (``hc``, stacked indices) and the positions of each."""
        key = Q.tobytes()
        plan = self._plans.get(key)
        if plan is None:
            n = self.n
            iP, iC = np.flatnonzero(Q % 2 == 0), np.flatnonzero(Q % 2 == 1)
            P, Cv = Q[iP] // 2, Q[iC] // 2
            Call = np.union1d(np.union1d(P, (P - 1) % n), Cv)
            need = np.union1d(Call, (Call + 1) % n)
            hP = np.setdiff1d(need, P, assume_unique=True)
            hC = np.setdiff1d(Call, Cv, assume_unique=True)
            plan = dict(P=P, Cv=Cv, iP=iP, iC=iC, Call=Call, need=need, nhP=hP.size, hc=np.concatenate([hP, n + hC]),
                        posP=np.searchsorted(need, P), poshP=np.searchsorted(need, hP),
                        posC=np.searchsorted(Call, Cv), poshC=np.searchsorted(Call, hC),
                        pc=np.searchsorted(need, Call), pr=np.searchsorted(need, (Call + 1) % n),
                        iS=np.searchsorted(Call, P), iL=np.searchsorted(Call, (P - 1) % n), idx=_stk(Q, n))
            if len(self._plans) > 64:
                self._plans.clear()
            self._plans[key] = plan
        return plan

    def full_q(self, Q) -> bool:
        """Whether the components Q need the full evaluation (receding ends, the whole array, or a
        contact among the cells of Q's plates and Q's own cells)."""
        if self.full_only or Q.size == 2 * self.n:
            return True
        if self.blocked is None:
            return False
        return bool(self.blocked[self.plan(Q)["Call"]].any())

    def full(self, S) -> bool:
        """:meth:`full_q` of the units S."""
        return self.full_q(_units_q(S))

    def _gather(self, t, Q, yS, outer):
        """The plan of Q and the angles (of the plates ``need``) and wet volumes (of the cells
        ``Call``, 0 where dry): ``yS`` on Q itself, the coarse interpolant ``outer`` on the halo."""
        p = self.plan(Q)
        th = np.empty(p["need"].size)
        V = np.empty(p["Call"].size)
        th[p["posP"]], V[p["posC"]] = yS[p["iP"]], yS[p["iC"]]
        if p["hc"].size:
            hv = outer(t, p["hc"])
            k = p["nhP"]
            th[p["poshP"]], V[p["poshC"]] = hv[:k], hv[k:]
        Ve = np.where(self.rhs.wet[p["Call"]], V, 0.0)
        return p, th, Ve

    def band_q(self, t, Q, yS, outer):
        """The rows of the components Q of the array's Jacobian at the state of :meth:`of_q`
        (the same blocks as :meth:`ArrayModel.jacobian`, with the exact derivatives of the
        backend's ``cell_state_derivatives`` on the cells Q needs only), as a :class:`_Band`;
        None where the subset path does not apply (contacts, closed cells, receding ends, a
        backend without exact derivatives) or the meniscus fails: the caller keeps the macro
        step's matrix."""
        from elastocap.errors import ElastocapError
        from elastocap.lamellae import evaporation as _evap

        rhs, n = self.rhs, self.n
        model, wet = rhs.model, rhs.wet
        if n < 3 or self.full_q(Q) or not hasattr(model.backend, "cell_state_derivatives"):
            return None
        p, th, Ve = self._gather(t, Q, yS, outer)
        wc = wet[p["Call"]]
        try:
            der = model.cell_pairs(th[p["pc"]], th[p["pr"]], Ve, derivatives=True)
        except (ElastocapError, ArithmeticError, ValueError):
            return None
        w = wc.astype(float)[:, None]
        dl, dr, ds = w * np.asarray(der.dM_left), w * np.asarray(der.dM_right), np.asarray(der.darc_length)
        kb = model.k_b
        P, Cv = p["P"], p["Cv"]
        mp, mc = P.size, Cv.size
        wC = wet[Cv].astype(float)
        e_top = -model.eps * wC
        e_end = e_top * _evap.end_term_derivative(model.evaporation, model.depth)
        a, b = dl[p["iS"]], dr[p["iL"]]  # the plate's own cell (it is the left plate) and the cell on its left
        dc = ds[p["posC"]]
        i2, j2 = 2 * P, 2 * Cv
        o = np.concatenate([np.zeros(mp, int), np.full(mp, -2), np.full(mp, 2), np.full(mp, -1), np.full(mp, 1),
                            np.full(mc, 1), np.full(mc, -1), np.zeros(mc, int)])
        pcol = np.concatenate([i2, i2 + 2, i2 - 2, i2 + 1, i2 - 1, j2, j2 + 2, j2 + 1])
        v = np.concatenate([-1.0 + (a[:, 0] + b[:, 1]) / kb, a[:, 1] / kb, b[:, 0] / kb, a[:, 2] / kb, b[:, 2] / kb,
                            e_top * dc[:, 0], e_top * dc[:, 1], e_top * dc[:, 2] + e_end])
        self.nbands += 1
        return _Band.of_columns(n, o, pcol, v)

    def band(self, t, S, yS, outer):
        """:meth:`band_q` of the units S (``yS`` stacked [theta_S, V_S])."""
        return self.band_q(t, _units_q(S), _to_q(yS), outer)

    def __call__(self, t, S, yS, outer):
        """The right-hand side of the units S (sorted plates) at ``yS`` = [theta_S, V_S]."""
        return _from_q(self.of_q(t, _units_q(S), _to_q(yS), outer))

    def of_q(self, t, Q, yS, outer):
        """The right-hand side of the components Q (interleaved, sorted) at ``yS`` (order of Q)."""
        from elastocap.errors import ElastocapError

        rhs, n = self.rhs, self.n
        if self.full_q(Q):
            idx = _stk(Q, n)
            y = np.empty(2 * n)
            rest = np.setdiff1d(np.arange(2 * n), idx)
            y[rest] = outer(t, rest)
            y[idx] = yS
            f = rhs(t, y)
            self.nunits += n
            return f[idx]
        model, wet = rhs.model, rhs.wet
        self.nunits += 0.5 * Q.size
        p, th, Ve = self._gather(t, Q, yS, outer)
        try:
            st = model.cell_pairs(th[p["pc"]], th[p["pr"]], Ve)
        except (ElastocapError, ArithmeticError, ValueError) as err:
            rhs.failed += 1
            rhs.last_error = err
            return np.full(Q.size, np.nan)
        wc = wet[p["Call"]]
        ML = np.where(wc, np.asarray(st.M_left), 0.0)
        MR = np.where(wc, np.asarray(st.M_right), 0.0)
        out = np.empty(Q.size)
        iP, iC, Cv = p["iP"], p["iC"], p["Cv"]
        if iP.size:
            M = ML[p["iS"]] + MR[p["iL"]]
            out[iP] = -(yS[iP] - 0.5 * np.pi) + M / model.k_b
        if iC.size:
            posC = p["posC"]
            sealed = None if rhs.sealed is None else rhs.sealed[Cv]
            arc = np.asarray(st.arc_length)[posC]
            dV = np.asarray(model.volume_rates(arc, Ve[posC], wet[Cv], sealed, None, None), float)
            if model.eps:
                case = np.asarray(st.case)[posC]
                term = wet[Cv] & model.is_terminal(case)
                live = wet[Cv] & ~term
                rhs.last_rate[Cv[live]] = dV[live]
                if term.any():
                    dV = np.where(term, rhs.last_rate[Cv], dV)
            out[iC] = dV
        return out


def _shifted(J, hg):
    """``I - hg J`` (CSC) on J's own structure when J holds its whole diagonal (the array's
    pattern does), without scipy.sparse's generic sum; otherwise the sum."""
    import scipy.sparse as sp

    J = sp.csc_matrix(J)
    m = J.shape[0]
    cols = np.repeat(np.arange(m), np.diff(J.indptr))
    diag = np.flatnonzero(J.indices == cols)
    if diag.size != m or not J.has_canonical_format:
        return sp.csc_matrix(sp.identity(m, format="csc") - hg * J)
    data = -hg * J.data
    data[diag] += 1.0
    return sp.csc_matrix((data, J.indices, J.indptr), shape=J.shape)


class _OverBudget(Exception):
    """A macro step's refinement went over :data:`MAX_REFINE_COST`."""


class MultirateStepper:
    """The stepper interface of :mod:`elastocap.lamellae.stepper` (``step()``, ``t``, ``y``,
    ``status``, ``step_size``, ``dense_output()``) over the scheme of the module docstring.

    ``fun`` must be the integrator's right-hand side object (``dynamics._Rhs``: the model, the
    wet mask, the counters), ``jac`` its Jacobian (sparse)."""

    def __init__(self, fun, jac, t0, y0, t_bound, rtol, atol, max_step, first_step=None, *, buffer=2,
                 max_level=40, max_refined_fraction=0.5):
        self.rhs, self.jac = fun, jac
        self.n = fun.n
        self.sub = SubsetRhs(fun)
        self.rtol, self.atol, self.max_step = float(rtol), float(atol), float(max_step)
        self.t_bound = float(t_bound)
        self.buffer, self.max_level = int(buffer), int(max_level)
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
        self.stats = dict(macro_rejected=0, refined_steps=0, refined_units=0, max_level=0, widened=0,
                          over_budget=0)
        self._dense = None
        self._J, self._J_age, self._band = None, 0, None
        self.jac_every = 1  #: macro steps between Jacobians (sooner after a rejection or an event)
        #: each refined set takes W from its own Jacobian at its start (:meth:`SubsetRhs.band`)
        self.subset_jacobian = True
        self._stk_all = _stk(np.arange(2 * self.n), self.n)  #: interleaved index -> stacked index

    # -- helpers ---------------------------------------------------------------------------
    @property
    def step_size(self):
        return self.t - self.t_old

    def _comp_err(self, y0, y1, e):
        """Scaled error of each component (the order of the vectors)."""
        sc = np.abs(e) / (self.atol + self.rtol * np.maximum(np.abs(y0), np.abs(y1)))
        return np.where(np.isfinite(sc), sc, np.inf)

    def _widen(self, comps, within=None, wide=1):
        """Components (interleaved) within ``wide * buffer`` units (2 components a unit) of
        ``comps``, periodic, inside ``within`` if given: symmetric in q, so a set and its mirror
        image grow alike."""
        n2 = 2 * self.n
        if comps.size == 0:
            return comps
        b = 2 * wide * self.buffer
        w = np.unique((comps[:, None] + np.arange(-b, b + 1)[None, :]) % n2)
        return w if within is None else np.intersect1d(w, within, assume_unique=True)

    def set_dry(self, cells, y):
        """Cells dried at the end of the last step (the driver has set the rhs' wet mask and
        their volumes in ``y`` to 0): take ``y`` and refresh the right-hand side of the units
        it changes (the cells' own and the plates on either side)."""
        n = self.n
        self.y = np.asarray(y, float).copy()
        units = np.unique(np.concatenate([cells, (cells + 1) % n, (cells - 1) % n]))
        Q = _units_q(units)
        c = _stk(Q, n)
        y = self.y
        outer = lambda t, comps: y[comps]  # noqa: E731
        f = self.sub.of_q(self.t, Q, y[c], outer)
        self._J = self._band = None  # the cells' rows changed
        if np.all(np.isfinite(f)):
            self.f[c] = f
        else:
            self.f = np.asarray(self.rhs(self.t, self.y), float)

    # -- the macro step --------------------------------------------------------------------
    def step(self):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        n, t, y, f = self.n, self.t, self.y, self.f
        if self._J is None or self._J_age >= self.jac_every:  # a W-method: any matrix keeps order 3
            self._J, self._J_age, self._band = sp.csc_matrix(self.jac(t, y)), 0, None
        self._J_age += 1
        J = self._J
        fresh = self._J_age == 1
        for _ in range(60):
            H = min(self.h, self.max_step, self.t_bound - t)
            if H < 1e-14 * max(1.0, abs(t)):
                self.status, self.message = "failed", "step size underflow"
                return
            try:
                lu = splu(_shifted(J, GAMMA * H))
                res = ros_step(self.rhs, lu, J, t, y, f, H)
                if res is None:
                    raise ArithmeticError
            except (ArithmeticError, RuntimeError):
                self.h = 0.25 * H
                self.stats["macro_rejected"] += 1
                if not fresh:  # first suspect the old matrix
                    J = self._J = sp.csc_matrix(self.jac(t, y))
                    self._J_age, fresh, self._band = 1, True, None
                continue
            y1, e = res
            err = self._comp_err(y, y1, e)[self._stk_all]  # interleaved
            bad = np.flatnonzero(err > 1.0)
            if bad.size > self.max_refined * 2 * n or not np.all(np.isfinite(err)):
                E = float(np.max(err[np.isfinite(err)], initial=0.0)) if bad.size else np.inf
                self.h = H * max(0.2, min(0.5, 0.9 * (1.0 / E) ** EXP)) if np.isfinite(E) and E > 0 else 0.25 * H
                self.stats["macro_rejected"] += 1
                if not fresh:
                    J = self._J = sp.csc_matrix(self.jac(t, y))
                    self._J_age, fresh, self._band = 1, True, None
                continue
            break
        else:
            self.status, self.message = "failed", "macro step rejected 60 times"
            return
        t1 = t + H
        pieces = []
        ynew = y1.copy()
        if bad.size:
            if self._band is None:
                self._band = _Band(J, n)
            self._spent, self._budget = 0.0, MAX_REFINE_COST * (COST_MACRO + n)
            try:
                res = self._refine_macro(self._widen(bad), t, t1, y, f, y1)
            except _OverBudget:
                self.stats["over_budget"] += 1
                self.stats["macro_rejected"] += 1
                self.h = 0.25 * H
                return self.step()
            if res is None:
                self.status, self.message = "failed", "step size underflow in a refined set"
                return
            S, yS, pieces = res
            ynew[_stk(S, n)] = yS
        fnew = np.asarray(self.rhs(t1, ynew), float)  # full: the next step's slope, the end cases
        if not np.all(np.isfinite(fnew)):
            self.status, self.message = "failed", "the right-hand side fails at the end of a step"
            return
        self._dense = (t, t1, y.copy(), f.copy(), ynew.copy(), fnew.copy(), pieces)
        self.t_old, self.t, self.y, self.f = t, t1, ynew, fnew
        self.h = H * self._next_factor(err)
        if self.t >= self.t_bound:
            self.status = "finished"

    def _next_factor(self, err):
        """The next macro step over this one, chosen by cost (item 5 of the module docstring):
        for each candidate ratio r the component errors (interleaved) are predicted as
        ``err (r / 0.9)^3``, each component's refinement depth as the number of halvings that
        bring it below 1 (widened by the buffer), and the work per unit time as (the macro step +
        the refined unit-steps + a fixed cost per refined half step) / r; the cheapest r wins.
        Without refinement this is the usual controller (the largest r whose errors are all below
        1, up to 2)."""
        n2 = 2 * self.n
        r = _RATIOS
        grow = (r[:, None] / 0.9) ** (ORDER_EMB + 1)
        # only the components that some candidate would refine, and their buffers, cost anything
        hot = np.flatnonzero(err * grow[-1, 0] > 1.0)
        if hot.size == 0:
            return float(r[-1])
        cand = self._widen(hot)
        b = 2 * self.buffer
        offs = np.arange(-b, b + 1)
        e = err[(cand[:, None] + offs[None, :]) % n2][None, :, :] * grow[:, :, None]  # (R, |cand|, 2b+1)
        lev_all = np.ceil(np.log2(np.maximum(e, 1.0)) / (ORDER_EMB + 1))
        L = lev_all.max(axis=2)  # a component is refined as deep as the deepest within the buffer
        lev = lev_all[:, :, b]
        Lmax = L.max(axis=1)
        unit_steps = 0.5 * (2.0 ** (L + 1) - 2.0).sum(axis=1)
        half_steps = 2.0 ** (Lmax + 1) - 2.0
        cost = (COST_MACRO + self.n + COST_UNIT * unit_steps + COST_HALF * half_steps) / r
        allowed = (Lmax <= self.max_level - 2) & ((lev > 0).sum(axis=1) <= 0.5 * self.max_refined * n2)
        allowed[0] = True
        cost = np.where(allowed, cost, np.inf)
        return float(r[int(np.argmin(cost))])

    def _coarse_outer(self, S, t, t1, y, f, y1):
        """The enclosing level of a refined set S (components) over a macro step: the Hermite
        interpolant of the coarse step, its end slope evaluated on the halo of S only (what the
        set's right-hand side asks of it), or everywhere when the set falls back to the full
        evaluation."""
        n = self.n
        hc = self.sub.plan(S)["hc"]
        Hq = np.sort(_q_of(hc, n))
        if self.sub.full_q(S) or (Hq.size and self.sub.full_q(Hq)):
            f1c = np.asarray(self.rhs(t1, y1), float)
        else:
            f1c = f.copy()
            if Hq.size:
                c = _stk(Hq, n)
                f1c[c] = self.sub.of_q(t1, Hq, y1[c], lambda tq, cc: y1[cc])
        if not np.all(np.isfinite(f1c)):
            f1c = f.copy()

        def outer(tq, comps):
            return _hermite(tq, t, t1, y[comps], f[comps], y1[comps], f1c[comps])

        return outer

    def _edges(self, S, yS, y_coarse, within=None):
        """Components at the edges of S (one within the band, 2 components, outside S and inside
        ``within``) whose refined values differ from the enclosing level's by more than
        EDGE_TOL times the tolerance: the enclosing level's values there, and so those it handed
        to the components beyond, carry the error of its long step on the set (the exchange
        error); those edges are widened and the set integrated again."""
        n2 = 2 * self.n
        inS = np.zeros(n2, bool)
        inS[S] = True
        out = ~inS if within is None else (~inS & within)
        edge = out[(S - 1) % n2] | out[(S + 1) % n2] | out[(S - 2) % n2] | out[(S + 2) % n2]
        if not edge.any():
            return S[:0]
        a, b = yS[edge], y_coarse[edge]
        d = np.abs(a - b) / (self.atol + self.rtol * np.maximum(np.abs(a), np.abs(b)))
        return S[edge][d > EDGE_TOL]

    def _clusters(self, S):
        """Labels of the clusters of the sorted components S: runs whose members are within the
        band (2) of each other (periodic).  Two clusters are independent refined problems: the
        components between them come from the enclosing level, and the banded W drops the
        couplings of components that are not within the band."""
        n2, m = 2 * self.n, S.size
        if m == 0:
            return np.zeros(0, np.intp)
        lab = np.concatenate([[0], np.cumsum(np.diff(S) > KL)])
        if m > 1 and lab[-1] > 0 and S[0] + n2 - S[-1] <= KL:  # the last cluster wraps round onto the first
            lab[lab == lab[-1]] = 0
        return lab

    def _regrow(self, S, yS, fS, pieces, grow, within, refine):
        """S widened at its edge components ``grow`` (exchange error), integrated again on the
        clusters of the widened set that changed only (the others keep their values: they are
        independent, :meth:`_clusters`): ``(S', y', f', pieces', R, y_R)`` with R the re-integrated
        components, or None past ``max_level``.  ``refine(R)`` gives ``(y, f, pieces)`` of R; the
        new pieces are laid after the old ones (the dense output lets later pieces win)."""
        add = self._widen(grow, within=within, wide=2)
        Sn = np.union1d(S, add)
        lab = self._clusters(Sn)
        redo = np.isin(lab, np.unique(lab[np.isin(Sn, add)]))
        R = Sn[redo]
        yR, fR, pR = refine(R)
        if yR is None:
            return None
        ir, keep = np.flatnonzero(redo), np.flatnonzero(~redo)
        lk = np.searchsorted(S, Sn[keep])  # kept clusters are clusters of S
        out = []
        for old, new in ((yS, yR), (fS, fR)):
            if old is None:
                out.append(None)
                continue
            v = np.empty(Sn.size)
            v[ir], v[keep] = new, old[lk]
            out.append(v)
        return Sn, out[0], out[1], list(pieces) + list(pR), R, yR

    def _refine_macro(self, S, t, t1, y, f, y1, halvings=1):
        """(set, values at t1, pieces) of the refined set grown from S (components) over the macro
        step (the exchange-error check of :meth:`_edges`, the grown clusters integrated again), or
        None past ``max_level``."""
        n = self.n

        def refine(U):
            c = _stk(U, n)
            return self._refine(U, t, t1, y[c], f[c], self._coarse_outer(U, t, t1, y, f, y1), 1, halvings)

        yS, _, pieces = refine(S)
        if yS is None:
            return None
        R, yR = S, yS
        for _round in range(MAX_WIDEN):
            grow = self._edges(R, yR, y1[_stk(R, n)])
            if not grow.size or S.size == 2 * n:
                break
            self.stats["widened"] += 1
            res = self._regrow(S, yS, None, pieces, grow, None, refine)
            if res is None:
                return None
            S, yS, _, pieces, R, yR = res
        return S, yS, pieces

    def _refine(self, S, ta, tb, ya, fa, outer, level, halvings=1):
        """(values at tb, slopes at tb, pieces) of the components ``S`` over [ta, tb] in
        ``2**halvings`` substeps (recursively refined where their error asks); (None, None, None)
        past ``max_level``."""
        n, m = self.n, S.size
        level = level + halvings - 1
        self.stats["max_level"] = max(self.stats["max_level"], level)
        if level > self.max_level:
            return None, None, None
        nsub = 2 ** halvings
        h = (tb - ta) / nsub
        band = self.sub.band_q(ta, S, ya, outer) if self.subset_jacobian else None
        try:
            lu = (band or self._band).local_q(S, GAMMA * h)
        except RuntimeError:
            lu = None
        tt, Ys, Fs, sub_pieces = [ta], [ya], [fa], []
        yc, fc, tc = ya, fa, ta
        fun = lambda tq, yq: self.sub.of_q(tq, S, yq, outer)  # noqa: E731
        loc = lambda U: np.searchsorted(S, U)  # noqa: E731
        for _k in range(nsub):
            te = tb if _k == nsub - 1 else ta + (_k + 1) * h
            self.stats["refined_steps"] += 1
            self.stats["refined_units"] += 0.5 * m
            self._spent += COST_HALF + 0.5 * COST_UNIT * m
            if self._spent > self._budget:
                raise _OverBudget
            res = None
            if lu is not None:
                res = ros_step(fun, lu, lu, tc, yc, fc, h)
            if res is not None:
                yb, e = res
                err = self._comp_err(yc, yb, e)
                fb = self.sub.of_q(te, S, yb, outer)
                err = np.where(np.isfinite(fb), err, np.inf)
                badl = np.flatnonzero(err > 1.0)
            else:
                yb, fb = yc.copy(), fc.copy()
                badl = np.arange(m)
            if badl.size:
                inner = self._inner(S, outer, tc, te, yc, fc, yb, fb)
                within = np.zeros(2 * n, bool)
                within[S] = True
                F = self._widen(S[badl], within=S)

                def refine(U, tc=tc, te=te, yc=yc, fc=fc, inner=inner):
                    return self._refine(U, tc, te, yc[loc(U)], fc[loc(U)], inner, level + 1)

                yF, fF, pF = refine(F)
                if yF is None:
                    return None, None, None
                R, yR = F, yF
                for _round in range(MAX_WIDEN_INNER):
                    grow = self._edges(R, yR, yb[loc(R)], within)
                    if not grow.size or F.size == m:
                        break
                    self.stats["widened"] += 1
                    res = self._regrow(F, yF, fF, pF, grow, S, refine)
                    if res is None:
                        return None, None, None
                    F, yF, fF, pF, R, yR = res
                cF = loc(F)
                yb = yb.copy()
                yb[cF] = yF
                fb = self.sub.of_q(te, S, yb, outer)
                if not np.all(np.isfinite(fb)):
                    fb = fb.copy()
                    fb[cF] = fF
                sub_pieces.extend(pF)
            tt.append(te)
            Ys.append(yb)
            Fs.append(fb)
            yc, fc, tc = yb, fb, te
        pieces = [_Piece(_stk(S, n), tt, Ys, Fs)] + sub_pieces
        return yc, fc, pieces

    def _inner(self, S, outer, tc, te, yc, fc, yb, fb):
        """The enclosing level of a set refined inside S (components) over [tc, te]: the
        components of S from this half step's interpolant, the rest from S's own enclosing level."""
        n, m = self.n, S.size

        def inner(tq, comps):
            comps = np.asarray(comps)
            q = _q_of(comps, n)
            li = np.searchsorted(S, q)
            inS = (li < m) & (S[np.minimum(li, m - 1)] == q)
            out = np.empty(comps.size)
            if not inS.all():  # only what lies outside S is asked of the enclosing level
                out[~inS] = outer(tq, comps[~inS])
            if inS.any():
                loc = li[inS]
                out[inS] = _hermite(tq, tc, te, yc[loc], fc[loc], yb[loc], fb[loc])
            return out

        return inner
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
