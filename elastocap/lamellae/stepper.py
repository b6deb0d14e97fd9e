"""Step-by-step drivers of the stiff integrators behind :func:`elastocap.lamellae.dynamics.integrate`.

One small interface over two libraries, each used through its public API only:

* ``scipy`` (``scipy.integrate.BDF`` / ``Radau``, the ``OdeSolver`` interface: ``step()``,
  ``t``, ``y``, ``status``, ``step_size``, ``dense_output()``);
* ``multirate``: the multirate Rosenbrock W-method of :mod:`elastocap.lamellae.multirate` (our
  own code; its drying events are applied in place, ``set_dry``, without a new stepper);
* ``cvode``: SUNDIALS CVODE (variable-order BDF) through ``scikit-sundae``
  (``sksundae.cvode.CVODE``: ``init_step``, ``step(t, "onestep", tstop)``; the dense output
  is CVODE's own interpolant, ``step(t_out, "normal")`` with ``t_out`` inside the last step,
  which does not advance the solver), with the sparse direct solver (SuperLU_MT) on the
  cyclic-tridiagonal block pattern of the Jacobian.

A discontinuity (a cell dries, a contact closes or opens, a segment boundary) ends the
stepper; the caller makes a new one at the event state, with ``first_step`` the last accepted
step (scipy and CVODE both restart their multistep history at order 1 there).  No private
state of either library is read or written.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

#: integrator names accepted by ``solver.method`` (case-insensitive)
METHODS = ("BDF", "Radau", "CVODE", "multirate")


class ScipyStepper:
    """scipy's BDF/Radau through the public ``OdeSolver`` interface."""

    def __init__(self, method: str, fun: Callable, jac: Callable, t0, y0, t_bound, rtol, atol, max_step,
                 first_step: Optional[float]):
        from scipy.integrate import BDF, Radau

        cls = {"bdf": BDF, "radau": Radau}[method.lower()]
        kw = dict(rtol=rtol, atol=atol, max_step=max_step, jac=jac)
        if first_step is not None:
            kw["first_step"] = first_step
        self._s = cls(fun, t0, y0, t_bound, **kw)

    t = property(lambda self: self._s.t)
    y = property(lambda self: self._s.y)
    status = property(lambda self: self._s.status)
    step_size = property(lambda self: self._s.step_size)
    #: LU factorisations so far (the documented ``OdeSolver.nlu`` counter)
    nlu = property(lambda self: self._s.nlu)

    def step(self):
        self._s.step()

    def dense_output(self):
        return self._s.dense_output()


class CvodeStepper:
    """SUNDIALS CVODE (BDF, orders 1-5, sparse direct linear solver) through scikit-sundae."""

    def __init__(self, fun: Callable, jac: Callable, t0, y0, t_bound, rtol, atol, max_step,
                 first_step: Optional[float], pattern=None):
        import warnings

        import scipy.sparse as sp

        try:
            from sksundae.cvode import CVODE
        except ImportError as err:  # an optional dependency
            raise ImportError("solver.method=CVODE needs scikit-sundae (pip install 'elastocap[cvode]')") from err

        y0 = np.asarray(y0, float)
        m = y0.size
        self._fun, self._jac = fun, jac
        self.t_bound = float(t_bound)
        J0 = sp.coo_matrix(jac(t0, y0))  # its structure (wider inside contact clusters) joins the base pattern
        rows, cols = J0.row, J0.col
        if pattern is not None:
            rows, cols = np.concatenate([rows, pattern[0]]), np.concatenate([cols, pattern[1]])
        P = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(m, m))
        P.sum_duplicates()
        P.sort_indices()
        self._P = P
        self._prow = P.indices.copy()
        self._pcol = np.repeat(np.arange(m), np.diff(P.indptr))
        self.failed_rhs = 0

        def rhsfn(t, y, yp):
            yp[:] = fun(t, y)

        def jacfn(t, y, yp, JJ):
            JJ[:] = self._values(jac(t, np.array(y)))

        opts = dict(method="BDF", rtol=float(rtol), atol=float(atol), max_step=float(max_step),
                    first_step=float(first_step or 0.0), linsolver="sparse", sparsity=P, jacfn=jacfn,
                    max_num_steps=100000)
        with warnings.catch_warnings():  # "custom sparse Jacobian approximation ignored": ours is given
            warnings.simplefilter("ignore", UserWarning)
            self._cv = CVODE(rhsfn, **opts)
        res = self._cv.init_step(float(t0), y0)
        if not res.success:
            raise RuntimeError(f"CVODE initialisation failed: {res.message}")
        self.t, self.y = float(t0), y0.copy()
        self.t_old = self.t
        self.status = "running" if self.t < self.t_bound else "finished"
        self.message = ""

    def _values(self, J):
        """The entries of sparse J on the fixed pattern (CSC order); entries off it are dropped
        (the matrix only steers the Newton iteration)."""
        import scipy.sparse as sp

        J = sp.csc_matrix(J)
        J.sort_indices()
        if J.nnz == self._P.nnz and np.array_equal(J.indptr, self._P.indptr) and np.array_equal(
                J.indices, self._P.indices):
            return J.data
        return np.asarray(J.tocsr()[self._prow, self._pcol], float).ravel()

    @property
    def step_size(self):
        return self.t - self.t_old

    def step(self):
        res = self._cv.step(self.t_bound, method="onestep", tstop=self.t_bound)
        if not res.success:
            self.status, self.message = "failed", str(res.message)
            return
        self.t_old, self.t = self.t, float(np.asarray(res.t).ravel()[-1])
        self.y = np.asarray(res.y, float).ravel().copy()
        if self.t >= self.t_bound:  # CVODE stops exactly at tstop
            self.status = "finished"

    def dense_output(self):
        t_a, t_b, y_b, cv = self.t_old, self.t, self.y.copy(), self._cv

        def sol(tq):
            tq = np.asarray(tq, float)
            scalar = tq.ndim == 0
            out = np.empty((y_b.size, tq.size))
            for j, tj in enumerate(np.atleast_1d(tq)):
                if tj >= t_b:
                    out[:, j] = y_b
                else:
                    res = cv.step(float(max(tj, t_a)), method="normal")
                    out[:, j] = np.asarray(res.y, float).ravel()
            return out[:, 0] if scalar else out

        return sol


def make(method: str, fun, jac, t0, y0, t_bound, *, rtol, atol, max_step, first_step=None, pattern=None):
    """A stepper from ``t0, y0`` to ``t_bound`` (see the module docstring)."""
    name = str(method).lower()
    if first_step is not None and not (np.isfinite(first_step) and first_step > 0):
        first_step = None
    if first_step is not None:
        first_step = float(min(first_step, t_bound - t0, max_step))
    if name in ("bdf", "radau"):
        return ScipyStepper(name, fun, jac, t0, y0, t_bound, rtol, atol, max_step, first_step)
    if name == "multirate":
        from elastocap.lamellae.multirate import MAX_RTOL, MultirateStepper

        if rtol > MAX_RTOL:
            raise ValueError(f"method=multirate: rtol must be <= {MAX_RTOL:g}, got {rtol:g} (looser, the defect "
                             f"scene dries cells out of turn: docs/lamellae-dynamics.md, the accuracy ladder)")

        return MultirateStepper(fun, jac, t0, y0, t_bound, rtol, atol, max_step, first_step)
    if name == "cvode":
        return CvodeStepper(fun, jac, t0, y0, t_bound, rtol, atol, max_step, first_step, pattern)
    raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
