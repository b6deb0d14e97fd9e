r"""Numba backend of the meniscus model: the API of :mod:`elastocap.lamellae.meniscus`, 10-30x faster.

A drop-in backend for :class:`elastocap.lamellae.dynamics.ArrayModel` (``backend=``): it
provides :func:`plate_moments`, :func:`cell_state`, :func:`cell_state_derivatives`,
:func:`plate_moments_jacobian`, :data:`CASES`, :class:`MeniscusTolerances` (re-exported from
:mod:`elastocap.lamellae.meniscus`) and :class:`CellState`, with the same signatures, the same
validation (``ValueError``), the same exceptions and messages
(:class:`~elastocap.errors.PhysicalLimitError`, :class:`~elastocap.errors.ConvergenceError`,
cells named by ``meniscus._cell_label``) and the same numbers to round-off.

:func:`plate_moments` and :func:`cell_state` run the scalar per-cell kernels of
:mod:`elastocap.lamellae._meniscus_jit`, which reproduce the reference algorithm of
:mod:`elastocap.lamellae.meniscus` (Eqs. pin_V, bothdown_V/V2, Eq_S:leftdown_V / rightdown_V, the
straight-line fallback of Appendix B and the touchdown test) without numpy's per-call
overhead.  The derivatives (:func:`cell_state_derivatives`, :func:`plate_moments_jacobian`)
are the reference's exact complex step (theta_left, theta_right, V bumped by i h, the root
solves replaced by one Newton step from the converged real root), evaluated cell by cell in
complex128 by the same kernels.

Fallback: if numba cannot be imported (a single ``RuntimeWarning`` is issued) or the
environment variable ``ELASTOCAP_NO_JIT`` is set to anything but ``""``/``"0"`` when this
module is imported, every function is the one of :mod:`elastocap.lamellae.meniscus`;
:func:`available` tells which is in use.  Compiled code is cached on disk (numba
``cache=True``), so only the first call on a machine pays the compilation.

Agreement with :mod:`elastocap.lamellae.meniscus` on every CellState field, every case 0-9, the
errors and the fallback is checked by ``tests/lamellae/test_meniscus_jit.py``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import warnings

import numpy as np

from elastocap.lamellae import _meniscus_kernels as _k

from elastocap.lamellae import meniscus as _ref

from elastocap.errors import ConvergenceError, PhysicalLimitError
from elastocap.lamellae.meniscus import (  # noqa: F401  (re-exported API)
    CASE_CODES,
    CASES,
    CELL_STATE_FIELDS,
    CellDerivatives,
    CellState,
    MeniscusTolerances,
)

__all__ = [
    "CASES",
    "CASE_CODES",
    "MeniscusTolerances",
    "CellState",
    "CellDerivatives",
    "available",
    "cell_state",
    "cell_state_derivatives",
    "plate_moments",
    "plate_moments_jacobian",
]

_DISABLED = os.environ.get("ELASTOCAP_NO_JIT", "").strip() not in ("", "0")

_jit = None
_BACKEND = "numpy"
if not _DISABLED:
    try:
        from elastocap.lamellae import _meniscus_aot


        _jit, _BACKEND = _meniscus_aot.kernels()
    except Exception as _err:  # numba missing or broken: fall back to numpy, say so once
        _jit, _BACKEND = None, "numpy"
        warnings.warn(
            f"elastocap.lamellae.meniscus_jit: numba is unavailable ({type(_err).__name__}: {_err}); "
            "falling back to the numpy implementation elastocap.lamellae.meniscus",
            RuntimeWarning,
            stacklevel=2,
        )


def available() -> bool:
    """True when compiled kernels are in use (False: delegating to elastocap.lamellae.meniscus)."""
    return _jit is not None


def backend() -> str:
    """Which kernels are in use: ``"aot"`` (the ahead-of-time compiled module of
    :mod:`elastocap.lamellae._meniscus_aot`, no numba import), ``"jit"`` (numba's JIT,
    :mod:`elastocap.lamellae._meniscus_jit`) or ``"numpy"`` (:mod:`elastocap.lamellae.meniscus`)."""
    return _BACKEND


# ------------------------------------------------------------------------------------------
_EPS = float(np.finfo(float).eps)
_G_SERIES = np.ascontiguousarray(_k._G_SERIES, dtype=float)
_DG_SERIES = np.ascontiguousarray(_k._DG_SERIES, dtype=float)
_GUESS_POLY = np.ascontiguousarray(_k._GUESS_POLY, dtype=float)


#: (the last frozen MeniscusTolerances seen, its kernel arguments), replaced as one tuple so
#: that threads never see the object of one pair with the arguments of another
_LAST_TOL: tuple = (None, None)


def _tol_args(tol):
    """(tolv float64[6], max_iter) of a MeniscusTolerances (or any object with its fields)."""
    global _LAST_TOL
    last = _LAST_TOL
    if tol is last[0]:  # the model passes the same object on every call: no hashing
        return last[1]
    if type(tol) is MeniscusTolerances:  # frozen: safe to cache
        args = _tol_args_cached(tol)
        _LAST_TOL = (tol, args)
        return args
    return _tol_args_of(tol)


def _tol_args_of(tol):
    tolv = np.array([
        float(tol.root_tol),
        float(tol.series_cutoff),
        float(tol.case_tol),
        float(tol.flat_tol),
        _k._ROUNDOFF_STEPS * _EPS,
        _k._ROUNDOFF_FACTOR * _EPS,
    ])
    return tolv, int(tol.max_iter)


_tol_args_cached = functools.lru_cache(maxsize=32)(_tol_args_of)


@functools.lru_cache(maxsize=128)
def _scalar_contact(d: float, alpha: float):
    """Validated (d, alpha, cos alpha, sin alpha) as 1-element arrays (as meniscus._Contact)."""
    ct = _ref._Contact.of(d, alpha, 1)
    # (writable arrays: a read-only one would be a second numba signature; never written)
    return tuple(np.array([float(x)]) for x in (ct.d, ct.alpha, ct.ca, ct.sa))


def _contact_arrays(ct):
    """(d, alpha, cos alpha, sin alpha) of a meniscus._Contact as contiguous float64 arrays."""
    return tuple(np.ascontiguousarray(np.atleast_1d(x), dtype=float).reshape(-1)
                 for x in (ct.d, ct.alpha, ct.ca, ct.sa))


def _contact(d, alpha, size):
    if np.ndim(d) == 0 and np.ndim(alpha) == 0:
        try:
            return _scalar_contact(float(d), float(alpha))
        except TypeError:  # unhashable / odd scalar: the uncached path validates it
            pass
    return _contact_arrays(_ref._Contact.of(d, alpha, size))


def _prepare(theta_left, theta_right, V, d, alpha):
    """(shape, th1, th2, V, (d, alpha, cos alpha, sin alpha)) as meniscus._prepare.

    Fast path for the common call (three float64 1-d arrays of one shape, scalar d and alpha,
    as ArrayModel makes it): the same checks in the same order (finite theta_left,
    theta_right, V, then d and alpha) without the broadcasting machinery; anything else goes
    through meniscus._prepare.
    """
    if (type(theta_left) is np.ndarray and type(theta_right) is np.ndarray and type(V) is np.ndarray
            and theta_left.ndim == 1 and theta_left.shape == theta_right.shape == V.shape
            and theta_left.dtype == theta_right.dtype == V.dtype == np.float64
            and np.ndim(d) == 0 and np.ndim(alpha) == 0):
        for name, x in (("theta_left", theta_left), ("theta_right", theta_right), ("V", V)):
            if not np.isfinite(x).all():
                raise ValueError(f"{name} must be finite")
        return (theta_left.shape, theta_left, theta_right, V,
                _contact(d, alpha, theta_left.size))
    shape, th1, th2, vol, ct = _ref._prepare(theta_left, theta_right, V, d, alpha)
    return shape, th1, th2, vol, _contact_arrays(ct)


def _periodic_args(theta, V, d, alpha, tol, on_touchdown):
    """Checked kernel arguments of a periodic array (the checks and messages of
    ``meniscus._periodic_inputs``): contiguous float theta and V, contact arrays, tolerances."""
    _ref._check_on_touchdown(on_touchdown)
    theta = np.ascontiguousarray(theta, dtype=float)
    V = np.ascontiguousarray(V, dtype=float)
    if theta.ndim != 1 or theta.shape != V.shape or theta.size < 2:
        raise ValueError("theta and V must be 1-d arrays of the same length N >= 2")
    if not (np.isfinite(theta).all() and np.isfinite(V).all()):
        raise ValueError("theta and V must be finite")
    return (theta, V, _contact(d, alpha, theta.size), *_tol_args(tol))


def _raise_for_status(flags: int, status: np.ndarray, shape, tol) -> None:
    """Raise the exception meniscus._solve raises (first failing stage, same message)."""
    J = _jit
    label = _ref._cell_label
    if flags & (1 << J.ST_CROSS):
        raise PhysicalLimitError(
            "plates interpenetrate (no meniscus between crossing plates) at "
            + label(np.flatnonzero(status == J.ST_CROSS), shape)
        )
    if flags & (1 << J.ST_PIN):
        raise ConvergenceError(
            f"pinned-meniscus solve (Eq. pin_V) did not converge in {tol.max_iter} "
            "iterations at " + label(np.flatnonzero(status == J.ST_PIN), shape)
        )
    if flags & ((1 << J.ST_SLID_L) | (1 << J.ST_SLID_R) | (1 << J.ST_SLID_LR)):
        left = np.flatnonzero((status == J.ST_SLID_L) | (status == J.ST_SLID_LR))
        right = np.flatnonzero((status == J.ST_SLID_R) | (status == J.ST_SLID_LR))
        raise ConvergenceError(
            "one-side-slid meniscus solve (Eq_S:leftdown_V / Eq_S:rightdown_V) did "
            f"not converge in {tol.max_iter} iterations at "
            + label(np.concatenate([left, right]), shape)
        )
    if flags & (1 << J.ST_NONE):
        raise PhysicalLimitError(
            "no meniscus satisfies the contact-line rule (not even the straight-line "
            "fallback) at " + label(np.flatnonzero(status == J.ST_NONE), shape)
        )
    if flags & (1 << J.ST_TOUCH):
        raise PhysicalLimitError(
            "meniscus reaches the substrate (the liquid would split into corner drops; "
            "volume below the touchdown volume) at "
            + label(np.flatnonzero(status == J.ST_TOUCH), shape)
        )
    raise AssertionError(f"unknown meniscus status flags {flags}")  # pragma: no cover


def _state_of(out: np.ndarray, icase: np.ndarray, shape) -> CellState:
    """CellState whose fields are rows of the kernel output, reshaped to ``shape``."""
    J = _jit
    rows = out if len(shape) == 1 else out.reshape((out.shape[0],) + tuple(shape))
    return CellState(
        case=icase if len(shape) == 1 else icase.reshape(shape),
        M_left=rows[J.ROW_M_LEFT, ...],
        M_right=rows[J.ROW_M_RIGHT, ...],
        L_wet_left=rows[J.ROW_L1, ...],
        L_wet_right=rows[J.ROW_L2, ...],
        radius=rows[J.ROW_RADIUS, ...],
        curvature=rows[J.ROW_CURV, ...],
        half_angle=rows[J.ROW_BETA, ...],
        arc_length=rows[J.ROW_ARC, ...],
        energy=rows[J.ROW_ENERGY, ...],
        contact_angle_left=rows[J.ROW_PSI1, ...],
        contact_angle_right=rows[J.ROW_PSI2, ...],
    )


# ------------------------------------------------------------------------------------------
#: cells per thread below which a batch is not split (a thread costs tens of microseconds to
#: start, a cell about a microsecond to solve)
MIN_CELLS_PER_THREAD = 2048


def num_threads() -> int:
    """Threads for large batches: ``$ELASTOCAP_NUM_THREADS``, else the CPUs this process may use."""
    env = os.environ.get("ELASTOCAP_NUM_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ValueError(f"ELASTOCAP_NUM_THREADS must be a positive integer, got {env!r}") from None
        if n < 1:
            raise ValueError(f"ELASTOCAP_NUM_THREADS must be a positive integer, got {env!r}")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on every platform
        return max(1, os.cpu_count() or 1)


_LOCAL = threading.local()


@contextlib.contextmanager
def single_threaded():
    """Within this context, this thread's meniscus calls use no extra threads (for callers
    that already run meniscus work beside the main thread)."""
    old = getattr(_LOCAL, "threads", None)
    _LOCAL.threads = 1
    try:
        yield
    finally:
        _LOCAL.threads = old


def releases_gil() -> bool:
    """True when the kernels in use run without holding the GIL: numba's JIT kernels
    (``nogil``).  The AOT module holds it (numba.pycc has no public option to release it)."""
    return _jit is not None and _BACKEND == "jit"


def _chunks(n: int) -> list[tuple[int, int]]:
    if n < 2 * MIN_CELLS_PER_THREAD or not releases_gil():  # small call, or threads would queue on the GIL
        return [(0, n)]
    k = max(1, min(getattr(_LOCAL, "threads", None) or num_threads(), n // MIN_CELLS_PER_THREAD))
    edges = [n * i // k for i in range(k + 1)]
    return list(zip(edges[:-1], edges[1:]))


def _run_cells(kernel, cells, contact, params, derivatives=False):
    """Run a cells driver (``cells_kernel`` or ``cells_derivatives_kernel``) over every cell.

    ``cells``: the seven per-cell vectors (th1, th2, s1, c1, s2, c2, V); ``contact``: (d,
    alpha, cos alpha, sin alpha), each of size 1 or n; ``params``: the scalar and series
    arguments between them and the outputs.  Large batches are cut into contiguous chunks
    solved on threads (the kernels release the GIL); cells are independent, so the result is
    bitwise that of one call.  Returns (flags, out, icase, status, dout or None).
    """
    n = cells[-1].shape[0]

    def one(a, b):
        m = b - a
        out = np.empty((_jit.N_CELL_ROWS, m))
        ints = np.empty((2, m), dtype=np.int64)
        extra = (np.empty((3, m, 3)),) if derivatives else ()
        sub = [x[a:b] for x in cells]
        ct = [x if x.shape[0] == 1 else x[a:b] for x in contact]
        flags = kernel(*sub, *ct, *params, out, ints[0], ints[1], *extra)
        return flags, out, ints, (extra[0] if derivatives else None)

    bounds = _chunks(n)
    if len(bounds) == 1:
        flags, out, ints, dout = one(0, n)
        return flags, out, ints[0], ints[1], dout
    results: list = [None] * len(bounds)
    errors: list = []

    def work(i, a, b):
        try:
            results[i] = one(a, b)
        except BaseException as err:  # re-raised in the calling thread
            errors.append(err)

    threads = [threading.Thread(target=work, args=(i, a, b), daemon=True)
               for i, (a, b) in enumerate(bounds[1:], start=1)]
    for t in threads:
        t.start()
    work(0, *bounds[0])
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    flags = 0
    for r in results:
        flags |= r[0]
    out = np.concatenate([r[1] for r in results], axis=1)
    ints = np.concatenate([r[2] for r in results], axis=1)
    dout = np.concatenate([r[3] for r in results], axis=1) if derivatives else None
    return flags, out, ints[0], ints[1], dout


def _cell_vectors(th1, th2, vol):
    """The seven per-cell vectors of the cells drivers: th1, th2, their sines and cosines, V."""
    th1, th2 = np.ascontiguousarray(th1), np.ascontiguousarray(th2)
    return [th1, th2, np.sin(th1), np.cos(th1), np.sin(th2), np.cos(th2), np.ascontiguousarray(vol)]


def _periodic_cell_vectors(theta, V):
    """The same for the N cells of a periodic array (cell n between plates n and n + 1 mod N),
    with the sines and cosines the periodic drivers use.  (Only for arrays split over threads:
    for small ones the rolls and the separate sum cost more than the periodic drivers.)"""
    s, c = np.sin(theta), np.cos(theta)
    return [theta, np.roll(theta, -1), s, c, np.roll(s, -1), np.roll(c, -1), V]


# ------------------------------------------------------------------------------------------
def _cell_state_jit(
    theta_left,
    theta_right,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> CellState:
    """Meniscus state of every cell (numba); same API and results as meniscus.cell_state."""
    _ref._check_on_touchdown(on_touchdown)
    shape, th1, th2, vol, (dd, aa, ca, sa) = _prepare(theta_left, theta_right, V, d, alpha)
    tolv, max_iter = _tol_args(tol)
    flags, out, icase, status, _ = _run_cells(
        _jit.cells_kernel, _cell_vectors(th1, th2, vol), (dd, aa, ca, sa),
        (tolv, max_iter, on_touchdown == "raise", _G_SERIES, _DG_SERIES, _GUESS_POLY))
    if flags > 1:
        _raise_for_status(flags, status, shape, tol)
    return _state_of(out, icase, shape)


def _plate_moments_jit(
    theta,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> tuple[np.ndarray, CellState]:
    """Total capillary moment on each plate of a periodic array (numba).

    Same API and results as :func:`elastocap.lamellae.meniscus.plate_moments`:
    ``M[n] = cells.M_left[n] + cells.M_right[n - 1]`` and the CellState of the N cells.
    """
    theta, V, (dd, aa, ca, sa), tolv, max_iter = _periodic_args(theta, V, d, alpha, tol, on_touchdown)
    n = theta.size
    if len(_chunks(n)) > 1:  # large array: its cells on threads, then M as the driver sums it
        flags, out, icase, status, _ = _run_cells(
            _jit.cells_kernel, _periodic_cell_vectors(theta, V), (dd, aa, ca, sa),
            (tolv, max_iter, on_touchdown == "raise", _G_SERIES, _DG_SERIES, _GUESS_POLY))
        if flags > 1:
            _raise_for_status(flags, status, V.shape, tol)
        M = out[_jit.ROW_M_LEFT] + np.roll(out[_jit.ROW_M_RIGHT], 1)
        return M, _state_of(out, icase, V.shape)
    out = np.empty((_jit.N_CELL_ROWS + 1, n))
    ints = np.empty((2, n), dtype=np.int64)
    flags = _jit.periodic_kernel(
        theta, np.sin(theta), np.cos(theta), V, dd, aa, ca, sa, tolv,
        max_iter, on_touchdown == "raise", _G_SERIES, _DG_SERIES, _GUESS_POLY, out, ints[0],
        ints[1],
    )
    if flags > 1:
        _raise_for_status(flags, ints[1], V.shape, tol)
    return out[_jit.ROW_M], _state_of(out, ints[0], V.shape)


def _cell_state_derivatives_jit(
    theta_left,
    theta_right,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
) -> CellDerivatives:
    """Cell state and exact partial derivatives (numba); same API and results as
    meniscus.cell_state_derivatives (the same complex step, evaluated cell by cell)."""
    _ref._check_on_touchdown(on_touchdown)
    shape, th1, th2, vol, (dd, aa, ca, sa) = _prepare(theta_left, theta_right, V, d, alpha)
    tolv, max_iter = _tol_args(tol)
    flags, out, icase, status, dout = _run_cells(
        _jit.cells_derivatives_kernel, _cell_vectors(th1, th2, vol), (dd, aa, ca, sa),
        (tolv, max_iter, on_touchdown == "raise", float(tol.complex_step), _G_SERIES, _DG_SERIES,
         _GUESS_POLY), derivatives=True)
    if flags > 1:
        _raise_for_status(flags, status, shape, tol)
    dshape = tuple(shape) + (3,)
    return CellDerivatives(_state_of(out, icase, shape), dout[0].reshape(dshape),
                           dout[1].reshape(dshape), dout[2].reshape(dshape))


def _periodic_derivatives(theta, V, d, alpha, tol, on_touchdown):
    """(dout (3, N, 3), CellState) of the N cells of a periodic array (numba)."""
    theta, V, (dd, aa, ca, sa), tolv, max_iter = _periodic_args(theta, V, d, alpha, tol, on_touchdown)
    n = theta.size
    if len(_chunks(n)) > 1:  # large array: its cells on threads
        flags, out, icase, status, dout = _run_cells(
            _jit.cells_derivatives_kernel, _periodic_cell_vectors(theta, V), (dd, aa, ca, sa),
            (tolv, max_iter, on_touchdown == "raise", float(tol.complex_step), _G_SERIES,
             _DG_SERIES, _GUESS_POLY), derivatives=True)
        if flags > 1:
            _raise_for_status(flags, status, V.shape, tol)
        return dout, _state_of(out, icase, V.shape)
    out = np.empty((_jit.N_CELL_ROWS, n))
    ints = np.empty((2, n), dtype=np.int64)
    dout = np.empty((3, n, 3))
    flags = _jit.periodic_derivatives_kernel(
        theta, np.sin(theta), np.cos(theta), V, dd, aa, ca, sa, tolv,
        max_iter, on_touchdown == "raise", float(tol.complex_step), _G_SERIES, _DG_SERIES,
        _GUESS_POLY, out, ints[0], ints[1], dout,
    )
    if flags > 1:
        _raise_for_status(flags, ints[1], V.shape, tol)
    return dout, _state_of(out, ints[0], V.shape)


def _plate_moments_jacobian_jit(
    theta,
    V,
    d,
    alpha,
    tol: MeniscusTolerances = MeniscusTolerances(),
    *,
    on_touchdown: str = "raise",
):
    """Jacobians dM/dtheta and dM/dV of plate_moments (numba derivatives, same assembly and
    results as meniscus.plate_moments_jacobian)."""
    import scipy.sparse as sp

    dout, _ = _periodic_derivatives(theta, V, d, alpha, tol, on_touchdown)
    N = dout.shape[1]
    dl, dr = dout[0], dout[1]
    n = np.arange(N)
    nm, np1 = np.roll(n, 1), np.roll(n, -1)  # n-1, n+1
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


if _jit is not None:
    cell_state = _cell_state_jit
    plate_moments = _plate_moments_jit
    cell_state_derivatives = _cell_state_derivatives_jit
    plate_moments_jacobian = _plate_moments_jacobian_jit
    for _fn, _doc in ((cell_state, _ref.cell_state.__doc__),
                      (plate_moments, _ref.plate_moments.__doc__),
                      (cell_state_derivatives, _ref.cell_state_derivatives.__doc__),
                      (plate_moments_jacobian, _ref.plate_moments_jacobian.__doc__)):
        _fn.__doc__ = (_fn.__doc__ or "") + "\n" + (_doc or "")
    del _fn, _doc
else:
    cell_state = _ref.cell_state
    plate_moments = _ref.plate_moments
    cell_state_derivatives = _ref.cell_state_derivatives
    plate_moments_jacobian = _ref.plate_moments_jacobian
