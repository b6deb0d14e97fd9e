"""Newton solver of the pinned-surface problem: the small-slope start, the bordered
Newton iteration with LU / LU-preconditioned CG, warm starts, the continuation in the
volume and the physical checks.

Split out of :mod:`elastocap.pillars.interface`; pure numpy/scipy.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError, PhysicalLimitError
from .interface_fe import _Discretisation, _dot

#: orderings of a symmetric pattern: with them SuperLU runs in symmetric mode (no pivoting,
#: the diagonal pivots of the SPD Jacobian), the ordering computed on ``A + A^T``
_SYMMETRIC_ORDERINGS = ("MMD_AT_PLUS_A",)

#: after a Newton update larger than this (spacings) the next step factorises the Jacobian
#: afresh instead of preconditioning CG with the previous factor: measured on the cold 8x8
#: and 14x14 solves, the step after a 1e-2 update needed 13 + 8 CG iterations (each one
#: solve with the factor, about a tenth of a factorisation's cost with CHOLMOD)
_REFACTOR_UPDATE = 1e-2

#: the chord phase stops when its remaining error (``rate / (1 - rate)`` times the last
#: update) is below this fraction of ``newton_tol`` (or at the merit's round-off floor):
#: Newton's last step, quadratically convergent, ends far below ``newton_tol``, and users
#: rely on it -- with 0.1 the stability scene's finite-difference force Jacobian (step 1e-4)
#: lost the lattice symmetry at 7e-8 (tests/pillars/test_pillars_stability.py)
_CHORD_ERROR_FRACTION = 1e-3

#: values of ``InterfaceSolverSettings.linear_solver``
LINEAR_SOLVERS = ("auto", "cholmod", "superlu")


def _cvxopt():
    """cvxopt (its CHOLMOD interface ``cvxopt.cholmod``) or ``None`` when not installed (the
    optional extra ``elastocap[fast]``)."""
    try:
        import cvxopt
        import cvxopt.cholmod  # noqa: F401
    except ImportError:
        return None
    return cvxopt


def linear_backend(settings) -> str:
    """The sparse factorisation actually used: ``'cholmod'`` (supernodal Cholesky of
    SuiteSparse, through cvxopt's public ``cvxopt.cholmod``: symbolic analysis once per
    sparsity pattern, BLAS-3 numeric factorisation) or ``'superlu'`` (scipy's SuperLU in
    symmetric mode).  ``settings.linear_solver='auto'`` picks CHOLMOD when cvxopt is
    installed; ``'cholmod'`` without cvxopt is an error."""
    name = getattr(settings, "linear_solver", "auto")
    if name == "superlu":
        return "superlu"
    if _cvxopt() is None:
        if name == "cholmod":
            raise ImportError("linear_solver='cholmod' needs cvxopt (pip install 'elastocap[fast]'); "
                              "use 'auto' or 'superlu' without it")
        return "superlu"
    return "cholmod"


class _CholmodPattern:
    """CHOLMOD's symbolic factorisation of one sparsity pattern of the reduced Jacobian.

    Built from the CSR structure ``(indices, indptr)`` of the symmetric matrix: its upper
    triangle in row-major order is the lower triangle in column-major order, the order of
    the values of a cvxopt ``spmatrix`` (``A.V``), so a new matrix on the same pattern is one
    gather of its CSR data (``upper``) and an assignment to ``A.V`` (public, documented as
    the way to change values without changing the pattern).  The symbolic analysis
    (fill-reducing ordering, elimination tree, supernodes) is done once and every later
    ``numeric`` call reuses it: across Newton iterations, the small-slope start, and warm
    solves on a moved mesh (same topology).  Measured on the 14x14 default mesh (177k free
    dofs): symbolic 0.6-0.7 s, numeric 0.6-0.7 s, one solve 0.06 s, against 5.5 s for a
    SuperLU factorisation (benchmarks/bench_interface.py)."""

    def __init__(self, indices, indptr):
        cvx = _cvxopt()
        n = len(indptr) - 1
        row = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        self.upper = indices >= row
        self.n, self.indices, self.indptr = n, np.asarray(indices), np.asarray(indptr)
        self._cvx = cvx
        self.A = cvx.spmatrix(np.ones(int(self.upper.sum())), indices[self.upper].astype(np.int64),
                              row[self.upper], (n, n))
        self.F = None
        self.generation = 0  # numeric factorisations done on F

    def matches(self, K) -> bool:
        return (K.shape[0] == self.n and K.nnz == len(self.indices)
                and np.array_equal(K.indptr, self.indptr) and np.array_equal(K.indices, self.indices))

    def factor(self, K):
        cm = self._cvx.cholmod
        self.A.V = self._cvx.matrix(np.ascontiguousarray(K.data[self.upper], dtype=float))
        if self.F is None:
            self.F = cm.symbolic(self.A, uplo="L")
        try:
            cm.numeric(self.A, self.F)
        except ArithmeticError as exc:
            self.F = None  # CHOLMOD leaves a failed factor unusable: analyse afresh next time
            raise RuntimeError(f"Cholesky factorisation failed at column {exc.args[0] if exc.args else '?'}"
                               " (Jacobian not positive definite)") from exc
        self.generation += 1
        return _Cholesky(self, self.generation)


class _Cholesky:
    """Solve with the latest CHOLMOD factor of a :class:`_CholmodPattern` (``.solve`` like
    SuperLU's: a vector or an (n, k) array).  The numeric factor lives in the pattern and is
    overwritten by the next factorisation on that pattern (a warm solve on a moved mesh
    shares it): an older ``_Cholesky`` then solves with that newer factor, which only serves
    as a preconditioner of a nearby Jacobian (CG still solves to its tolerance)."""

    def __init__(self, pattern, generation):
        self.pattern, self.generation = pattern, generation

    @property
    def usable(self) -> bool:
        """False once a later factorisation on the shared pattern failed (``factor`` drops F)."""
        return self.pattern.F is not None

    def solve(self, rhs):
        cvx = self.pattern._cvx
        if not self.usable:
            raise ConvergenceError("Cholesky factor lost: a later factorisation on the same pattern failed")
        B = cvx.matrix(np.ascontiguousarray(rhs, dtype=float))
        cvx.cholmod.solve(self.pattern.F, B)
        return np.asarray(B).reshape(np.shape(rhs))


def _factor(K, ordering, disc=None):
    """Factorisation of the SPD reduced Jacobian ``K`` with ``.solve``.

    With CHOLMOD (:func:`linear_backend`; ``disc`` given) the symbolic analysis is kept on
    ``disc`` (shared by the discretisations of one topology) and only the numeric
    factorisation is redone.  SuperLU: ``'MMD_AT_PLUS_A'`` (default) is minimum degree on
    the symmetric pattern, diagonal pivots (``SymmetricMode``, ``diag_pivot_thresh=0``:
    exact for SPD); measured on the 14x14 default mesh (170k free dofs) 12.2 M factor
    entries and 3.9 s against COLAMD's column ordering with partial pivoting, 30-50 s
    (benchmarks/bench_interface.py --scaling)."""
    if disc is not None and linear_backend(disc.settings) == "cholmod":
        pat = getattr(disc, "_chol", None)
        if pat is None or not pat.matches(K):
            pat = disc._chol = _CholmodPattern(K.indices, K.indptr)
        return pat.factor(K)
    if ordering in _SYMMETRIC_ORDERINGS:
        return spla.splu(K.tocsc(), permc_spec=ordering, diag_pivot_thresh=0.0,
                         options=dict(SymmetricMode=True))
    return spla.splu(K.tocsc(), permc_spec=ordering)


def _initial_linear(disc: _Discretisation, heights, volume):
    """Small-slope start: solve -Lap S = p, S = h_i on tips, int S = V (one linear solve)."""
    S = np.zeros(disc.N)
    S[disc.dirichlet] = heights[disc.dof_tip[disc.dirichlet]]
    K = disc.jacobian(np.zeros(disc.N))
    r0 = disc.residual(S, 0.0, linear=True)  # = K_ID S_D
    lu = _factor(K, disc.settings.ordering, disc)
    # the Laplacian's LU preconditions the nonlinear Jacobian badly once the surface is
    # steep at the tip edges (CG would run to cg_max_iter and refactorise at every step):
    # it is not kept for the Newton solves
    b = disc.bvec[disc.free]
    x1 = lu.solve(r0)
    x2 = lu.solve(b)
    Sf0 = -x1  # harmonic (p = 0) extension
    S0 = S.copy()
    S0[disc.free] = Sf0
    g = disc.volume(S0, heights) - volume
    p = -g / _dot(b, x2)
    S0[disc.free] = Sf0 + p * x2
    return S0, p, disc.volume(S0, heights)


def _pcg(K, rhs, lu, x0, rtol, maxiter):
    """Conjugate gradients for the SPD Jacobian, preconditioned by a (nearby) factorisation.

    Without ``x0`` the start is ``x = 0``: the first iterate is then the energy-optimal
    multiple of ``lu.solve(rhs)``, one preconditioner solve cheaper than starting from
    ``lu.solve(rhs)`` itself (each solve is most of the cost of an iteration)."""
    nb = np.sqrt(_dot(rhs, rhs))
    if nb == 0.0:
        return np.zeros_like(rhs), 0, True
    if x0 is None:
        x = np.zeros_like(rhs)
        r = rhs.copy()
    else:
        x = x0.copy()
        r = rhs - K @ x
    z = lu.solve(r)
    d = z.copy()
    rz = _dot(r, z)
    for i in range(maxiter + 1):
        if np.sqrt(_dot(r, r)) <= rtol * nb:
            return x, i, True
        if i == maxiter:
            break
        Kd = K @ d
        dKd = _dot(d, Kd)
        if not dKd > 0.0:
            break
        alpha = rz / dKd
        x += alpha * d
        r -= alpha * Kd
        z = lu.solve(r)
        rz_new = _dot(r, z)
        d = z + (rz_new / rz) * d
        rz = rz_new
    return x, maxiter, False


def _chord(disc, S, p, heights, volume, settings, tol):
    """Chord (modified Newton) phase of a warm solve: Newton steps with the kept factor
    ``disc.lu`` of an earlier Jacobian instead of the current one (no assembly, one solve
    per step; the bordered system with that factor is solved exactly, so every step keeps
    the volume).  It converges linearly at the rate ``|I - F^-1 J|`` (a few 1e-2 after small
    tip moves) to the same solution as Newton: it stops with the merit at its round-off
    floor, or the remaining error (``rate / (1 - rate)`` times the last update, ``rate`` the
    observed contraction) below ``_CHORD_ERROR_FRACTION * tol``.

    Returns ``(S, p, steps, converged)``; the steps are also counted in ``disc.chord_steps``.
    It gives up (``converged=False``, the last accepted state, the factor marked stale so
    that Newton refactorises) as soon as a step contracts the merit by less than
    ``settings.chord_rate``: beyond it a new factorisation (about ten solves' cost) is
    cheaper than the extra chord steps.  Measured on the 14x14 default mesh (183k dofs,
    every tip moved by up to 0.002 D per solve): rates 0.01 growing to 0.07 over three
    solves with one factor, 5-6 steps per solve (one residual and one solve each, 0.14 s
    CPU) against 3 Newton steps with 21-25 preconditioned CG iterations and 3 Jacobian
    assemblies (2.3 s CPU)."""
    lu = disc.lu
    free = disc.free
    b = disc.bvec[free]
    r = disc.residual(S, p)
    g = disc.volume(S, heights) - volume
    m0 = np.sqrt(_dot(r, r) + g * g)
    # the merit's round-off floor: the last one computed on this topology (it changes
    # little along the iterates and with the mesh motion), refreshed near it (as in _newton)
    floor = getattr(disc, "floor_hint", None)
    x2 = lu.solve(b)
    bx2 = _dot(b, x2)
    prev_upd = None
    its = 0
    for it in range(1, int(settings.chord_max_iter) + 1):
        if not np.isfinite(m0):
            break
        if floor is None or m0 <= 10.0 * floor:
            floor = disc.merit_floor(S, p, heights)
        if m0 <= floor:
            disc.chord_steps += its
            return S, p, its, True
        x1 = lu.solve(r)
        dp = (_dot(b, x1) - g) / bx2
        dS = -x1 + x2 * dp
        St = S.copy()
        St[free] += dS
        pt = p + dp
        rt = disc.residual(St, pt)
        gt = disc.volume(St, heights) - volume
        mt = np.sqrt(_dot(rt, rt) + gt * gt)
        if not (np.isfinite(mt) and (mt <= settings.chord_rate * m0 or mt <= floor)):
            if np.isfinite(mt) and mt < m0:  # still a better state: keep it
                S, p, its = St, pt, it
            break
        rate = max(mt / m0, 1e-3)
        S, p, r, g, m0, its = St, pt, rt, gt, mt, it
        upd = max(float(np.max(np.abs(dS))), abs(dp))
        if prev_upd is not None:
            rate = max(rate, upd / prev_upd)
        if upd * rate / (1.0 - rate) < _CHORD_ERROR_FRACTION * tol or mt <= floor:
            disc.chord_steps += its
            return S, p, its, True
        prev_upd = upd
    disc.lu_stale = True
    disc.chord_steps += its
    return S, p, its, False


def _newton(disc, S, p, heights, volume, settings, tol):
    """Damped Newton on (S, p) at fixed volume.  Returns (S, p, iterations) or raises
    ConvergenceError.

    Each step solves the bordered system [[K, -b], [-b^T, 0]] by two solves with the
    Jacobian K (SPD).  With ``reuse_factorization`` the LU of the first Jacobian (kept on
    ``disc`` and reused across solves on the same mesh topology) preconditions CG for the
    later ones; a fresh LU is taken whenever CG needs more than ``cg_max_iter``.
    """
    b = disc.bvec[disc.free]
    x2 = None
    if disc.lu is not None and not getattr(disc.lu, "usable", True):
        disc.lu = None  # its factor was dropped by a failed factorisation on the shared pattern
    if (disc.lu is not None and settings.reuse_factorization and int(settings.chord_max_iter) > 0
            and not getattr(disc, "lu_stale", False)):
        S, p, _, done = _chord(disc, S, p, heights, volume, settings, tol)
        if done:
            return S, p, 0

    def state(Sx, px):
        r = disc.residual(Sx, px)
        g = disc.volume(Sx, heights) - volume
        return r, g, np.sqrt(_dot(r, r) + g * g)

    r, g, m0 = state(S, p)
    prev_upd = prev2_upd = None
    rtol1 = 0.0  # CG tolerance of the last step (0: a direct solve)
    floor = None
    cg_failed = False
    for it in range(1, settings.newton_max_iter + 1):
        if not np.isfinite(m0):
            raise ConvergenceError("non-finite residual in the interface Newton solve")
        # attainable accuracy: a merit at its round-off floor cannot be reduced further, so
        # the line search below would fail (or Newton wander by round-off updates) although
        # the state already is a solution to working precision -- accept it.  A fixed
        # absolute threshold cannot do this: the floor grows like eps ell sqrt(N)
        # (1.6e-13 .. 6.5e-13 with the reference preset's 48k dofs).
        # the floor (one pass over the cells) changes little along the iterates (|S| ~ ell
        # everywhere): computed at the first iterate and again only when the merit comes
        # within a factor 10 of it, so every decision below is the one the exact floor gives
        if floor is None or m0 <= 10.0 * floor:
            floor = disc.merit_floor(S, p, heights)
        if m0 <= floor:
            return S, p, it - 1
        K = disc.jacobian(S)
        solved = False
        lu = disc.lu
        if lu is not None and not getattr(lu, "usable", True):
            lu = disc.lu = None  # its factor was dropped by a failed factorisation: factorise afresh
        # a Newton update of more than _REFACTOR_UPDATE (the first steps from the
        # small-slope start) changes the Jacobian so much that the factor of its start
        # needs more CG iterations than a new factorisation costs
        big_step = prev_upd is not None and prev_upd > _REFACTOR_UPDATE
        if lu is not None and settings.reuse_factorization and not cg_failed \
                and not getattr(disc, "lu_stale", False) and not big_step:
            # inexact Newton: the volume constraint holds exactly after the step for
            # any x2 (b.dS = -g by construction), so x2 only needs a loose solve
            # forcing term of the inexact Newton step: the step's error is about the CG
            # tolerance times |dS|; with |dS| predicted from the last two updates
            # (quadratic convergence) a looser solve still leaves an error of 1 % of
            # newton_tol; never looser than 1e-3, never tighter than cg_tol.  The stopping
            # tests below check the attained error (rtol1 * update) again.
            rtol1 = settings.cg_tol
            if prev_upd is not None and prev2_upd is not None and prev_upd < prev2_upd:
                predicted = prev_upd * prev_upd / prev2_upd
                rtol1 = min(1e-3, max(settings.cg_tol, 0.01 * tol / predicted))
            x1, n1, ok1 = _pcg(K, r, lu, None, rtol1, settings.cg_max_iter)
            x2, n2, ok2 = _pcg(K, b, lu, x2, max(settings.cg_tol, 1e-4),
                              settings.cg_max_iter)
            solved = ok1 and ok2
            cg_failed = not solved  # a fresh LU from here on in this solve
            # a preconditioner that needs many CG iterations (one LU solve each) costs more
            # over the following solves than a new factorisation: refactorise at the next
            # Newton iteration, or at the start of the next (warm) solve on this topology
            disc.lu_stale = solved and max(n1, n2) > settings.cg_refactor_iter
        if not solved:
            try:
                lu = _factor(K, settings.ordering, disc)
            except RuntimeError as exc:  # singular factor
                raise ConvergenceError(f"singular interface Jacobian: {exc}") from exc
            disc.lu = lu
            disc.lu_stale = False
            rtol1 = 0.0
            x1 = lu.solve(r)
            x2 = lu.solve(b)
        # K dS - b dp = -r ; -b.dS = g   (dS on free dofs)
        dp = (_dot(b, x1) - g) / _dot(b, x2)
        dS = -x1 + x2 * dp
        step = settings.damping
        while True:
            St = S.copy()
            St[disc.free] += step * dS
            pt = p + step * dp
            rt, gt, mt = state(St, pt)
            if np.isfinite(mt) and (mt <= (1.0 - 1e-4 * step) * m0 or mt <= floor):
                break
            step *= 0.5
            if step < settings.min_step:
                raise ConvergenceError("interface Newton line search failed "
                                       f"(iteration {it}, merit {m0:.3e}, round-off floor "
                                       f"{floor:.1e})")
        S, p, r, g, m0 = St, pt, rt, gt, mt
        upd = max(step * np.max(np.abs(dS)), step * abs(dp))
        if upd < tol:
            return S, p, it
        # quadratic convergence: the next update would be ~ upd^2 / prev_upd (plus the
        # inexact solve's error ~ rtol1 * upd)
        if step == 1.0 and prev_upd is not None and upd < 0.1 * prev_upd \
                and upd * upd / prev_upd < 0.1 * tol and rtol1 * upd < 0.1 * tol:
            return S, p, it
        prev2_upd, prev_upd = prev_upd, upd
    raise ConvergenceError(f"interface Newton did not converge in "
                           f"{settings.newton_max_iter} iterations (merit {m0:.3e})")


def _same_topology(disc, old) -> bool:
    return (old is not None and old.mesh.t.shape == disc.mesh.t.shape
            and type(old.mesh) is type(disc.mesh) and np.array_equal(old.mesh.t, disc.mesh.t)
            and old.N == disc.N and np.array_equal(old.free, disc.free))


def _pulled_back(disc, old):
    """Where the warm start is read for each dof of ``disc``: the dof positions carried back
    with the tips, ``y = x - sum_k dX_k chi_k(x)`` (``dX_k`` the move of tip ``k`` from
    ``old`` to ``disc``, ``chi_k`` the cutoff of :func:`elastocap.pillars.mesh.tip_cutoff` at
    the new tips: 1 in the rigid zone of each tip, a smooth ramp to 0 inside its Voronoi
    cell) -- the inverse, to first order in ``dX``, of the node motion of
    :func:`elastocap.pillars.mesh.moved_mesh`.

    Read at the dofs themselves (no pull-back), a start on a new mesh at moved tips takes
    its values next to each tip edge from the *old* tip's steep layer, displaced by the
    move: the start is then near vertical at the new contact line (measured on the 14x14
    dynamics mesh, every tip moved by up to 0.02 D at V/V_flat 0.95: Newton's line search
    fails and the solve ends with ``sin(phi) = 1.000``).  Pulled back, the layer moves with
    its tip (exactly in the rigid zone) and the start's contact-line slopes are the old
    state's."""
    x = disc.doflocs
    c_new = np.asarray(disc.centres, dtype=float)
    c_old = np.asarray(getattr(old, "centres", c_new), dtype=float)
    if c_old.shape != c_new.shape or not np.any(c_new != c_old):
        return x
    from .mesh import cutoff_radii, nearest_tip

    inner, outer = cutoff_radii(disc.array, c_new)
    r, k = nearest_tip(disc.array, c_new, x)
    s = np.clip((outer[k] - r) / (outer[k] - inner[k]), 0.0, 1.0)
    chi = s * s * (3.0 - 2.0 * s)
    return x - (c_new - c_old)[k].T * chi[None, :]


def _warm_start(disc: _Discretisation, initial, heights):
    old = initial._disc
    if _same_topology(disc, old):
        # moved mesh (same nodes, transported): keep the dofs and the factorisation
        S = initial.S.copy()
        S[disc.dirichlet] = heights[disc.dof_tip[disc.dirichlet]]
        disc.lu = old.lu
        disc._chol = getattr(old, "_chol", None)
        disc.lu_stale = getattr(old, "lu_stale", False)
        return S, float(initial.pressure)
    x = _pulled_back(disc, old)
    vals, ok = old.evaluate(initial.S, x, fill=np.nan)
    if not np.all(ok):
        from scipy.spatial import cKDTree
        _, j = cKDTree(old.doflocs.T).query(x[:, ~ok].T)
        vals[~ok] = initial.S[j]
    S = vals
    S[disc.dirichlet] = heights[disc.dof_tip[disc.dirichlet]]
    return S, float(initial.pressure)


def _tip_sines(disc, S):
    """Largest contact-line ``|sin phi|`` on each tip, shape ``(n,)``."""
    sines = np.abs(disc.contact_sine(S)).max(axis=1) if disc.fdx.size else np.zeros(0)
    out = np.zeros(disc.array.n_pillars)
    np.maximum.at(out, disc.tip_of_facet, sines)
    return out


def _state_checks(disc, S, p, settings):
    a = disc.array
    sines = disc.contact_sine(S)
    smax = float(np.max(np.abs(sines))) if sines.size else 0.0
    pull = abs(p) * disc.area / (2.0 * np.pi * a.tip_radius * a.n_pillars)
    return smax, pull


def _verdict(err, disc, settings, tip, sine, pull, volume_fraction):
    """``err`` (a :class:`NoPinnedSurfaceError` raised on a *converged* surface) with what it
    found as attributes: ``converged = True``, ``tip`` (the steepest tip), ``contact_sine``,
    ``pull_fraction``, ``volume_fraction``, ``design_sine`` (the contact sine the tip's ring
    layer was designed for; NaN without layers) and ``conclusive``: the surface turned
    vertical (sine at ``max_contact_sine``) at a tip whose layer is already designed for the
    steepest resolvable surface (its design width :func:`elastocap.pillars.mesh.layer_width`
    within :func:`elastocap.pillars.interface.layer_fits`' factor 1.3 of the width at
    ``max_contact_sine``: a design sine of 0.9998 is twice as wide as 0.9999 and is not), or the tips carry
    the whole pull with every tip on its steepest design (the bound holds for any pinned graph,
    but the discrete |p| is overestimated on gentler layers).  A conclusive
    verdict is not a Newton failure from a poor start: a retry from another start or on
    another layer design of this mesh family reaches the same converged state (measured on the
    14x14 dynamics mesh at the corner tip's existence limit, issue 13: continuation from the
    accepted state, a cold start and a cold start on steep layers all ended at the same tip,
    15-19 s of CPU per rejected step).  A Newton failure (``ConvergenceError``, or the
    ``NoPinnedSurfaceError`` of a branch that ends on a failure) has ``converged = False``."""
    design = getattr(disc.mesh, "layer_sine", None)
    n = disc.array.n_pillars
    ds = float(np.broadcast_to(np.asarray(design, dtype=float), (n,))[tip]) if design is not None else float("nan")
    cap = float(settings.max_contact_sine)
    err.converged = True
    err.tip, err.contact_sine, err.pull_fraction = int(tip), float(sine), float(pull)
    err.volume_fraction, err.design_sine = float(volume_fraction), ds
    from .mesh import layer_width

    def steepest(d):
        d = np.asarray(d, dtype=float)
        return np.isfinite(d) & (layer_width(1.0, d) <= 1.3 * layer_width(1.0, cap))

    # the pull bound is exact for the surface, but |p| is overestimated on under-resolved
    # layers (issue 13 section 1), so a pull >= 1 is conclusive only with every tip on its
    # steepest design (a volume just inside the existence range fails the bound on the
    # first, gentle design and passes on steeper ones: test_extremes_pillars)
    all_steep = design is not None and bool(np.all(steepest(np.broadcast_to(np.asarray(design, float), (n,)))))
    err.conclusive = bool((pull >= 1.0 and all_steep) or (sine >= cap and bool(steepest(ds))))
    return err


def _solve_core(disc, S, p, h, volume, settings, check_limits=True):
    """Continuation in V from the start state (S, p) to ``volume``, Newton at each step,
    physical checks.  Returns (S, p, total Newton iterations)."""
    array = disc.array
    Vflat = array.pillar_length * (getattr(array, "domain_area", 0.0) or 1.0)
    tol = settings.newton_tol
    V0 = disc.volume(S, h)
    total_it = 0
    nsteps = max(int(settings.continuation_steps), 1)
    s_done = 0.0
    ds = 1.0 / nsteps
    halvings = 0
    last = (S, p)
    while s_done < 1.0 - 1e-14:
        s_try = min(1.0, s_done + ds)
        Vt = V0 + s_try * (volume - V0)
        try:
            S1, p1, it = _newton(disc, last[0], last[1], h, Vt, settings,
                                 tol if s_try >= 1.0 else max(tol, 1e-6))
            total_it += it
            last = (S1, p1)
            s_done = s_try
            if check_limits:
                smax, pull = _state_checks(disc, S1, p1, settings)
                if pull >= 1.0 or smax >= settings.max_contact_sine:
                    k = int(np.argmax(_tip_sines(disc, S1)))
                    what = (f"the surface turns vertical at the edge of tip {k} (contact-line "
                            f"sin(phi)={smax:.5f}, resolved up to {settings.max_contact_sine})"
                            if smax >= settings.max_contact_sine else
                            f"the tips would carry more than the whole pull (|p||A|/(2 pi rho N)"
                            f"={pull:.4f}, must be < 1; largest sin(phi)={smax:.5f} at tip {k})")
                    raise _verdict(NoPinnedSurfaceError(
                        f"no pinned surface at V/V_flat={Vt / Vflat:.4f}: {what}; a wetting "
                        "meniscus depins there"), disc, settings, k, smax, pull, Vt / Vflat)
        except ConvergenceError as exc:
            halvings += 1
            if halvings > settings.max_step_halvings:
                smax, pull = _state_checks(disc, *last, settings)
                if check_limits and (smax > settings.near_limit_sine
                                     or pull > settings.near_limit_pull):
                    raise NoPinnedSurfaceError(
                        f"no pinned surface found for V/V_flat="
                        f"{volume / Vflat:.4f}: the solution branch ends near "
                        f"V/V_flat={(V0 + s_done * (volume - V0)) / Vflat:.4f}"
                        f" with contact-line sin(phi)={smax:.3f}, pull fraction "
                        f"{pull:.3f}") from exc
                raise ConvergenceError(f"interface solve failed: {exc}") from exc
            ds *= 0.5
    S, p = last
    if check_limits and np.min(S) <= 0.0:
        raise PhysicalLimitError("the liquid surface touches the substrate (S <= 0)")
    return S, p, total_it


