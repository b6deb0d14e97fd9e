"""The plate array as a dynamical system: moments, rates, energy and Jacobian (no time stepping).

Equations and scaling: :mod:`elastocap.lamellae.dynamics` (module docstring); the equation of
motion itself: :mod:`elastocap.lamellae.eom`; evaporation laws: :mod:`elastocap.lamellae.evaporation`.
Split out of ``dynamics.py`` (#12 item 1); every public name is importable from there too.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from elastocap.errors import ConvergenceError, PhysicalLimitError
from elastocap.lamellae import evaporation as _evap
from elastocap.lamellae.eom import plate_rates

#: FD step (relative) of the Jacobian's forward differences (``ArrayModel.derivatives="fd"``)
_FD_REL = 1.5e-8

#: menisci with an arc shorter than this many spacings get exact Jacobian derivatives
NARROW_ARC = 0.2

#: When a meniscus root solve does not converge at the requested ``root_tol`` (it can stall at
#: round-off for ill-conditioned cells), the call is repeated once with ``root_tol`` times this
#: factor; the number of such retries is counted (``ArrayModel.retries``) and archived.
ROOT_TOL_RELAX = 1e3

#: meniscus case names after which a cell is dry for good (terminal events)
TERMINAL_CASE_NAMES = ("dry", "touchdown")


def tip_gaps(theta, d) -> np.ndarray:
    """Per cell n: the distance between plates n and n+1 near their tips (units L); 0 if they cross.

    The smaller of the distances from each plate's tip to the other plate (a unit segment from
    its hinge); plates that cross each other have gap 0.  Vectorised over the last axis
    (plates of a periodic array).

    Speed (called after every step): the sines and cosines of plates n and n+1 are views of
    one evaluation (the same values), the clip is a maximum and a minimum, and the crossing
    test divides only where the determinant is not zero; the arithmetic of every entry is
    unchanged (``tests/lamellae/test_array_model_speed.py`` compares with the plain form).
    """
    th1 = np.asarray(theta, float)
    ext = np.concatenate((th1, th1[..., :1]), axis=-1)  # plates 0..N-1, then plate 0 again
    c, s = np.cos(ext), np.sin(ext)
    c1, s1, c2, s2 = c[..., :-1], s[..., :-1], c[..., 1:], s[..., 1:]
    mn, mx = np.minimum, np.maximum

    def to_segment(px, py, ax, ux, uy):  # distance from P to the segment (ax, 0) + s (ux, uy), s in [0, 1]
        sp = mn(mx((px - ax) * ux + py * uy, 0.0), 1.0)
        return np.hypot(px - ax - sp * ux, py - sp * uy)

    gap = mn(to_segment(c1, s1, d, c2, s2), to_segment(d + c2, s2, 0.0, c1, s1))
    det = c1 * s2 - s1 * c2  # crossing strictly inside both segments (Cramer, cf. segments_cross)
    nz = det != 0
    if not nz.all():
        det = np.where(nz, det, 1.0)  # (where det = 0 the plates are parallel: no crossing)
    a, b = d * s2 / det, d * s1 / det
    cross = nz & (a > 0) & (a < 1) & (b > 0) & (b < 1)
    return np.where(cross, 0.0, gap)


def _tip_gaps_plain(theta, d) -> np.ndarray:
    """:func:`tip_gaps` written plainly (the reference of its speed test)."""
    th1 = np.asarray(theta, float)
    th2 = np.roll(th1, -1, axis=-1)
    c1, s1, c2, s2 = np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2)

    def to_segment(px, py, ax, ux, uy):
        sp = np.clip((px - ax) * ux + py * uy, 0.0, 1.0)
        return np.hypot(px - ax - sp * ux, py - sp * uy)

    gap = np.minimum(to_segment(c1, s1, d, c2, s2), to_segment(d + c2, s2, 0.0, c1, s1))
    det = c1 * s2 - s1 * c2
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = d * s2 / det, d * s1 / det
    cross = (det != 0) & (a > 0) & (a < 1) & (b > 0) & (b < 1)
    return np.where(cross, 0.0, gap)


# ------------------------------------------------------------------------------------------
# model
# ------------------------------------------------------------------------------------------
def _default_backend():
    """The numba backend (:mod:`elastocap.lamellae.meniscus_jit`; it falls back to numpy by itself)."""
    from elastocap.lamellae import meniscus_jit


    return meniscus_jit


@dataclass(frozen=True)
class ArrayModel:
    """A periodic array of ``n`` hinged plates (``n`` cells) in dimensionless form.

    Parameters
    ----------
    n : int
        Number of plates (= number of cells, periodic).
    d : float
        Spacing D/L.
    alpha : float
        Critical (receding) contact angle, radians.
    k_b : float
        Dimensionless hinge stiffness k/(sigma L).
    eps : float
        Evaporation rate constant (0: fixed volumes).
    tol : object
        Meniscus tolerances (``elastocap.lamellae.meniscus.MeniscusTolerances``); None: its defaults.
    derivatives : {"fd", "exact"}
        How the Jacobian's meniscus derivatives are computed (see ``_cell_derivatives``).
    backend : object
        Provides ``plate_moments``, ``plate_moments_jacobian`` and ``cell_state`` with the
        API of :mod:`elastocap.lamellae.meniscus`; default :mod:`elastocap.lamellae.meniscus_jit` (the same
        numbers to round-off, compiled), :mod:`elastocap.lamellae.meniscus` is the numpy reference.
    """

    n: int
    d: float
    alpha: float
    k_b: float
    eps: float = 0.0
    tol: Any = None
    backend: Any = None
    derivatives: str = "fd"
    evaporation: str = "paper"  #: evaporation law, :mod:`elastocap.lamellae.evaporation`
    #: pull-off force of a contact per unit depth / sigma (adhesion; 0: the paper's model):
    #: a contact opens only when the force pulling the plates apart exceeds it
    pull_off: float = 0.0
    depth: float = float("inf")  #: W/L, the depth of the lamellae (finite-depth law only)
    #: the end menisci of every cell: a column whose suction exceeds the entry pressure recedes
    #: from the cell's open ends (:mod:`elastocap.lamellae.ends`; off: the paper's 2-D cells)
    ends: bool = False

    def __post_init__(self):
        if self.derivatives not in ("fd", "exact"):
            raise ValueError(f"derivatives: expected 'fd' or 'exact', got {self.derivatives!r}")
        _evap.check_law(self.evaporation, self.depth)
        if self.backend is None:
            object.__setattr__(self, "backend", _default_backend())
        if self.tol is None:
            object.__setattr__(self, "tol", self.backend.MeniscusTolerances())
        object.__setattr__(self, "_retries", [0])

    @property
    def retries(self) -> int:
        """How many meniscus calls were repeated with a relaxed root tolerance."""
        return self._retries[0]

    def _menisc(self, name, *args):
        """Call backend function ``name`` (touchdown reported as a case, not raised)."""
        fn = getattr(self.backend, name)
        try:
            return fn(*args, self.d, self.alpha, self.tol, on_touchdown="zero")
        except ConvergenceError:
            import dataclasses

            self._retries[0] += 1
            loose = dataclasses.replace(self.tol, root_tol=self.tol.root_tol * ROOT_TOL_RELAX)
            return fn(*args, self.d, self.alpha, loose, on_touchdown="zero")

    @property
    def terminal_cases(self) -> np.ndarray:
        """Case codes after which a cell is dry for good (dry, touchdown)."""
        return np.array([c for c, name in self.backend.CASES.items() if name in TERMINAL_CASE_NAMES])

    def is_terminal(self, case) -> np.ndarray:
        """Boolean mask of the cells whose case code is terminal (a table lookup, cheaper than isin)."""
        table = getattr(self, "_terminal_table", None)
        if table is None:
            from elastocap.lamellae.contact import CLOSED_CASE

            codes = self.terminal_cases
            table = np.zeros(max(int(max(self.backend.CASES)), int(codes.max(initial=0)), CLOSED_CASE) + 1, bool)
            table[codes] = True
            object.__setattr__(self, "_terminal_table", table)
        return table[np.asarray(case, np.intp)]

    # -- state helpers --------------------------------------------------------------------
    def effective_volume(self, V, wet):
        """Volume handed to the meniscus: 0 for cells that have dried for good."""
        return np.where(wet, V, 0.0)

    def cell_subset(self, theta, V, cells):
        """CellState of the listed cells only (theta, V: full arrays; touchdown reported, not raised)."""
        n = self.n
        return self._menisc("cell_state", theta[cells], theta[(cells + 1) % n], V[cells])

    def cell_pairs(self, theta_left, theta_right, Ve, derivatives=False):
        """CellState of arbitrary cells given each cell's left and right plate angles and its
        effective volume (0: dry), or with ``derivatives`` the backend's CellDerivatives (exact
        partial derivatives of M_left, M_right and the arc length with respect to
        (theta_left, theta_right, V)); touchdown reported as a case, not raised.  The subset
        entry point of local and multirate steppers (:mod:`elastocap.lamellae.multirate`):
        no periodic wrap, no closed cells, no receding ends (the caller decides when these
        apply)."""
        if derivatives and not hasattr(self.backend, "cell_state_derivatives"):
            raise ValueError("cell_pairs(derivatives=True): the backend has no cell_state_derivatives")
        return self._menisc("cell_state_derivatives" if derivatives else "cell_state", theta_left, theta_right, Ve)

    def _cells2d(self, theta, V, wet=None, closed=None):
        """CellState of every cell without the receding ends."""
        theta = np.asarray(theta, float)
        wet = np.ones(theta.shape[-1], bool) if wet is None else wet
        Ve = self.effective_volume(np.asarray(V, float), wet)
        if closed is None or not np.any(closed.mask):
            return self._menisc("cell_state", theta, np.roll(theta, -1, axis=-1), Ve)
        c = closed.mask
        st = self._menisc("cell_state", theta, np.roll(theta, -1, axis=-1), np.where(c, 0.0, Ve))
        return self.closed_state(theta, np.roll(theta, -1, axis=-1), Ve, closed, st)

    def cells(self, theta, V, wet=None, closed=None):
        """CellState of every cell (cell n between plates n and n+1 mod N); ``closed``: per cell
        the closed cells (:class:`elastocap.lamellae.contact.Closed`), or None; with ``ends``, the
        receded columns' fields (:func:`elastocap.lamellae.ends.apply`)."""
        st = self._cells2d(theta, V, wet, closed)
        if self.ends:
            from elastocap.lamellae import ends as _ends

            theta = np.asarray(theta, float)
            wet = np.ones(theta.shape[-1], bool) if wet is None else wet
            st, _ = _ends.apply(self, theta, np.roll(theta, -1, axis=-1),
                                self.effective_volume(np.asarray(V, float), wet), st, closed)
        return st

    def closed_state(self, theta_l, theta_r, Ve, closed, st):
        """``st`` (a CellState from the meniscus, the closed cells given no volume) with the closed
        cells' fields replaced by those of :func:`elastocap.lamellae.contact.closed_cell`: case
        ``closed``, no liquid-air interface above, wetted lengths 1 and the foot position.
        Any shape (cells along the flattened arrays)."""
        import dataclasses

        from elastocap.lamellae.contact import CLOSED_CASE, closed_cell

        side = np.asarray(closed.side)
        c = (side >= 0) & (np.asarray(Ve) > 0)
        if not c.any():
            return st
        E, ML, MR, p, A, s, _ = closed_cell(np.asarray(theta_l)[c], np.asarray(theta_r)[c],
                                            np.asarray(Ve)[c] + np.asarray(closed.shift)[c],
                                            self.d, self.alpha, self.depth, side[c], self.ends)
        f = {}
        for name, val in (("case", CLOSED_CASE), ("M_left", ML), ("M_right", MR), ("energy", E),
                          ("arc_length", 0.0), ("curvature", -p), ("radius", np.inf), ("half_angle", 0.0),
                          ("L_wet_left", np.where(side[c] % 2 == 0, 1.0, s)),
                          ("L_wet_right", np.where(side[c] % 2 == 0, s, 1.0))):
            a = np.array(getattr(st, name), copy=True)
            a[c] = val
            f[name] = a
        return dataclasses.replace(st, **f)

    def rates(self, theta, V, wet, sealed=None, closed=None):
        """(dtheta/dt, dV/dt, CellState) at one state, free of contact constraints.

        ``sealed``: cells whose tips are in contact (their meniscus does not evaporate through
        the closed top; :mod:`elastocap.lamellae.evaporation`); ``closed``: per cell the contact
        the closed cells (liquid sealed below touching tips, :class:`~elastocap.lamellae.contact.Closed`)."""
        Ve = self.effective_volume(V, wet)
        if closed is None or not np.any(closed.mask):
            M, st = self._menisc("plate_moments", theta, Ve)
        else:
            c = closed.mask
            _, st = self._menisc("plate_moments", theta, np.where(c, 0.0, Ve))
            st = self.closed_state(theta, np.roll(theta, -1), Ve, closed, st)
            M = np.where(wet, st.M_left, 0.0) + np.roll(np.where(wet, st.M_right, 0.0), 1)
        face = None
        if self.ends:
            from elastocap.lamellae import ends as _ends

            st0 = st
            st, face = _ends.apply(self, theta, np.roll(theta, -1), Ve, st, closed)
            if st is not st0:
                M = np.where(wet, st.M_left, 0.0) + np.roll(np.where(wet, st.M_right, 0.0), 1)
        dth = plate_rates(theta, M, self.k_b)
        dV = self.volume_rates(st.arc_length, Ve, wet, sealed, closed, theta, face)
        return dth, dV, st

    def volume_rates(self, arc, Ve, wet, sealed=None, closed=None, theta=None, face=None):
        """dV/dt = -eps S (wet cells), S the evaporating length of the model's law; closed cells
        evaporate through their two end faces only (:func:`contact.closed_evaporating_length`).
        ``face``: per cell the area of its end faces (receding ends, :func:`ends.apply`)."""
        if not self.eps:
            return np.zeros(np.shape(Ve))
        open_top = True if sealed is None else ~np.asarray(sealed, bool)
        if face is not None:
            if closed is not None:
                open_top = open_top & ~np.asarray(closed.mask)
            return np.where(wet, -self.eps * _evap.evaporating_length(arc, face, self.evaporation, self.depth,
                                                                     open_top), 0.0)
        S = _evap.evaporating_length(arc, Ve, self.evaporation, self.depth, open_top)
        if closed is not None and np.any(closed.mask):
            from elastocap.lamellae.contact import closed_evaporating_length, closed_geometry

            c = np.flatnonzero(closed.mask)
            A = closed_geometry(theta[c], theta[(c + 1) % self.n], self.d, closed.side[c])[0]
            S = np.array(S, float, copy=True)
            S[c] = closed_evaporating_length(A, self.evaporation, self.depth)
        return np.where(wet, -self.eps * S, 0.0)

    def energy(self, theta, V, wet=None, closed=None):
        """E_total = k_b/2 sum (theta - pi/2)^2 + sum E_cell (units sigma L^2 per depth)."""
        theta = np.asarray(theta, float)
        wet = np.ones(theta.shape[-1], bool) if wet is None else wet
        st = self.cells(theta, V, wet, closed)
        e_cell = np.where(wet, np.asarray(st.energy), 0.0)
        return 0.5 * self.k_b * np.sum((theta - 0.5 * np.pi) ** 2, axis=-1) + np.sum(e_cell, axis=-1)

    def _cell_derivatives(self, theta, Ve):
        """Per-cell derivatives (N, 3) of M_left, M_right, arc w.r.t. (theta_n, theta_n+1, V_n).

        ``derivatives="exact"``: the backend's ``cell_state_derivatives`` (complex step, exact to
        round-off within each cell's case).  ``"fd"``: forward differences of ``cell_state``,
        three extra calls in all (every cell's left angle, right angle and volume are bumped
        at once, the cells being independent), relative error ~1e-8, enough for the Newton
        iterations of the implicit stepper (the residual decides convergence).  Cells where
        differences are unreliable get the exact derivatives: a bump that changes the
        meniscus case or would put a tip through its neighbour, and narrow menisci (arc
        length below ``NARROW_ARC`` d: tips nearly touching, where the derivatives vary on
        the scale of the neck and reach ~1/neck^2; there forward differences stalled BDF).
        """
        b, th_r = self.backend, np.roll(theta, -1)
        has_exact = hasattr(b, "cell_state_derivatives")
        if self.derivatives == "exact" and has_exact:
            der = self._menisc("cell_state_derivatives", theta, th_r, Ve)
            return np.asarray(der.dM_left), np.asarray(der.dM_right), np.asarray(der.darc_length)
        n = theta.shape[0]
        names = ("M_left", "M_right", "arc_length")
        base = self._menisc("cell_state", theta, th_r, Ve)
        base_v = [np.asarray(getattr(base, f)) for f in names]
        base_case = np.asarray(base.case)
        wet = Ve > 0
        h = _FD_REL * np.maximum(1.0, np.abs(theta))
        h_r, hv = np.roll(h, -1), _FD_REL * np.maximum(self.d, np.abs(Ve))
        out = [np.zeros((n, 3)) for _ in names]
        redo = wet & (base_v[2] < NARROW_ARC * self.d)
        for k, step in enumerate((h, h_r, hv)):
            args = [theta, th_r, Ve]
            args[k] = np.where(wet, args[k] + step, args[k])  # dry cells stay dry (zero derivatives)
            try:
                st = self._menisc("cell_state", *args)
            except PhysicalLimitError:
                if not has_exact:
                    raise
                redo[:] = True
                break
            for j, f in enumerate(names):
                out[j][:, k] = (np.asarray(getattr(st, f)) - base_v[j]) / step
            redo |= np.asarray(st.case) != base_case
        if redo.any():
            if not has_exact:
                return out[0], out[1], out[2]
            idx = np.flatnonzero(redo)
            der = self._menisc("cell_state_derivatives", theta[idx], th_r[idx], Ve[idx])
            out[0][idx], out[1][idx], out[2][idx] = der.dM_left, der.dM_right, der.darc_length
        return out[0], out[1], out[2]

    def jacobian(self, theta, V, wet, sealed=None, closed=None):
        """Sparse (2N x 2N) Jacobian of (dtheta/dt, dV/dt) with respect to (theta, V), free of
        contact constraints (:mod:`elastocap.lamellae.contact` projects it).

        Blocks: ``[[-I + dM/dtheta / k_b, dM/dV / k_b], [-eps dS/dtheta, -eps dS/dV]]``, all
        cyclic (tri)diagonal; rows and columns of dry cells vanish.
        """
        import scipy.sparse as sp

        n = self.n
        w = np.asarray(wet, float)
        Ve = self.effective_volume(V, wet)
        cl = None
        if closed is not None and np.any(closed.mask & (Ve > 0)):
            cl = np.flatnonzero(closed.mask & (Ve > 0))
            Ve = Ve.copy()
            V_closed = Ve[cl] + closed.shift[cl]
            Ve[cl] = 0.0  # the meniscus part of a closed cell is empty; its own block is added below
        rc = None
        if self.ends:  # receded columns: their own block (ends.jacobian_block) replaces the 2-D one
            from elastocap.lamellae import ends as _ends

            st = self._menisc("cell_state", theta, np.roll(theta, -1), Ve)
            rc = np.flatnonzero(_ends.receding(st.case, Ve, -np.asarray(st.curvature), st.energy, self.d, self.alpha,
                                               self.is_terminal(st.case)))
            if rc.size:
                V_rc = Ve[rc].copy()
                Ve = Ve.copy()
                Ve[rc] = 0.0
        dl, dr, ds = self._cell_derivatives(theta, Ve)
        nm = np.roll(np.arange(n), 1)
        wm = w[nm]
        e = -self.eps * w
        top = w if sealed is None else w * (~np.asarray(sealed, bool))
        e_top = -self.eps * top
        e_end = e * _evap.end_term_derivative(self.evaporation, self.depth)
        # M[n] = ML_n(theta_n, theta_n+1, V_n) + MR_n-1(theta_n-1, theta_n, V_n-1); the order of
        # the values follows _jacobian_pattern
        vals = np.concatenate([(w * dl[:, 0]) / self.k_b, (w * dl[:, 1]) / self.k_b, (wm * dr[nm, 1]) / self.k_b,
                               (wm * dr[nm, 0]) / self.k_b, np.full(n, -1.0), (w * dl[:, 2]) / self.k_b,
                               (wm * dr[nm, 2]) / self.k_b, e_top * ds[:, 0], e_top * ds[:, 1],
                               e_top * ds[:, 2] + e_end])
        J = _assemble_csc(vals, n)
        if cl is not None:
            J = J + self._closed_jacobian(theta, cl, V_closed, closed.side[cl], e_end[cl])
        if rc is not None and rc.size:
            Vr = np.zeros(n)
            Vr[rc] = V_rc
            r_, c_, v_ = _ends.jacobian_block(self, theta, Vr, rc, wet)
            r_, c_, v_ = np.concatenate([r_, n + rc]), np.concatenate([c_, n + rc]), np.concatenate([v_, -e_end[rc]])
            J = J + sp.coo_matrix((v_, (r_, c_)), shape=(2 * n, 2 * n)).tocsc()
        return J

    def _closed_jacobian(self, theta, cl, Vc, side, e_end):
        """Jacobian entries of the closed cells ``cl`` (central differences of their analytic
        moments and evaporating lengths; a few cells), minus the open cells' end term that
        :meth:`jacobian` put on their volume diagonal."""
        import scipy.sparse as sp

        from elastocap.lamellae.contact import closed_cell, closed_evaporating_length, closed_geometry

        n = self.n
        tl, tr = theta[cl], theta[(cl + 1) % n]
        h = 1e-6
        cols_idx = (cl, (cl + 1) % n, n + cl)
        rows, cols, vals = [], [], []
        for k in range(3):
            args_p, args_m = [tl.copy(), tr.copy(), Vc.copy()], [tl.copy(), tr.copy(), Vc.copy()]
            args_p[k] = args_p[k] + h
            args_m[k] = args_m[k] - h
            rp = closed_cell(*args_p, self.d, self.alpha, self.depth, side, self.ends)
            rm = closed_cell(*args_m, self.d, self.alpha, self.depth, side, self.ends)
            dML, dMR = (rp[1] - rm[1]) / (2 * h), (rp[2] - rm[2]) / (2 * h)
            Sp = closed_evaporating_length(closed_geometry(args_p[0], args_p[1], self.d, side)[0], self.evaporation,
                                           self.depth)
            Sm = closed_evaporating_length(closed_geometry(args_m[0], args_m[1], self.d, side)[0], self.evaporation,
                                           self.depth)
            dS = (Sp - Sm) / (2 * h)
            rows += [cl, (cl + 1) % n, n + cl]
            cols += [cols_idx[k]] * 3
            vals += [dML / self.k_b, dMR / self.k_b, -self.eps * dS]
        rows.append(n + cl)
        cols.append(n + cl)
        vals.append(-e_end)
        return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(2 * n, 2 * n)).tocsc()


def _assemble_csc(vals: np.ndarray, n: int):
    """The (2N x 2N) CSC matrix with ``vals`` on :func:`_jacobian_pattern` (duplicates summed).

    Speed: the structure (indptr, indices, which value goes to which slot) is computed once per
    N (:func:`_csc_layout`); assembling is then a gather and a few adds instead of
    ``coo_matrix(...).tocsc()`` (a millisecond of scipy.sparse overhead per Jacobian).  The
    result is the one ``coo_matrix((vals, pattern)).tocsc()`` gives, bit for bit: the same
    structure, explicit zeros kept, duplicates added in the order they are listed
    (``tests/lamellae/test_array_model_speed.py`` compares the two).
    """
    import scipy.sparse as sp

    indptr, indices, first, extra = _csc_layout(n)
    data = vals[first]
    for slots, src in extra:
        data[slots] += vals[src]
    return sp.csc_matrix((data, indices, indptr), shape=(2 * n, 2 * n))


@functools.lru_cache(maxsize=8)
def _csc_layout(n: int):
    """(indptr, indices, first, extra) of :func:`_assemble_csc`: the CSC structure of the
    pattern, for each slot the position (in the pattern's order) of its first value, and per
    further duplicate level the slots that have one and its position."""
    rows, cols = _jacobian_pattern(n)
    pos = np.arange(rows.size)
    order = np.lexsort((pos, rows, cols))  # by column, then row, then position (stable)
    r, c = rows[order], cols[order]
    new = np.ones(order.size, bool)
    new[1:] = (r[1:] != r[:-1]) | (c[1:] != c[:-1])
    slot = np.cumsum(new) - 1  # slot of each sorted entry
    first = order[new]
    indices = r[new].astype(np.int32)
    indptr = np.zeros(2 * n + 1, np.int32)
    np.add.at(indptr, c[new] + 1, 1)
    indptr = np.cumsum(indptr).astype(np.int32)
    rank = np.arange(order.size) - np.flatnonzero(new)[slot]  # 0 for the first of a slot, 1, 2 ... after
    extra = tuple((slot[rank == k], order[rank == k]) for k in range(1, int(rank.max(initial=0)) + 1))
    for a in (indptr, indices, first, *[x for e in extra for x in e]):
        a.setflags(write=False)
    return indptr, indices, first, extra


@functools.lru_cache(maxsize=8)
def _jacobian_pattern(n: int):
    """(rows, cols) of the Jacobian's entries in the order ArrayModel.jacobian lists the values."""
    idx = np.arange(n)
    nm, np1 = np.roll(idx, 1), np.roll(idx, -1)
    rows = np.concatenate([idx, idx, idx, idx, idx, idx, idx, n + idx, n + idx, n + idx])
    cols = np.concatenate([idx, np1, idx, nm, idx, n + idx, n + nm, idx, np1, n + idx])
    rows.setflags(write=False)
    cols.setflags(write=False)
    return rows, cols
