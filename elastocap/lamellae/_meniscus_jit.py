r"""Numba kernels of :mod:`elastocap.lamellae.meniscus_jit`: the meniscus solve of one cell, in scalars.

Three modules, one idea each: :mod:`elastocap.lamellae._meniscus_jit_cell` (the real state of
one cell: cases, root solves, case selection), :mod:`elastocap.lamellae._meniscus_jit_deriv`
(its complex-step derivatives) and this one (the drivers that loop over cells and fill the
output arrays: what :mod:`elastocap.lamellae.meniscus_jit` and the AOT module call).

This module re-implements, for real inputs and one cell at a time, exactly the algorithm of
the vectorised reference :mod:`elastocap.lamellae.meniscus` (``_solve`` followed by
``_moments_and_arc(..., polish=False)`` and ``_cell_state_flat_from``) and of its kernels
:mod:`elastocap.lamellae._meniscus_kernels`: the same case order, the same closed forms and root
solves (same initial guesses, safeguards, tolerances and round-off-floor convergence tests),
the same case-selection tests with the same slack (``MeniscusTolerances.case_tol``,
``flat_tol``), the same touchdown test (``arc_lowest_height``) and crossing test
(``segments_cross``).  Each function here is the scalar twin of the kernel of the same name
(without the leading underscore) in :mod:`elastocap.lamellae._meniscus_kernels`; its docstring names
the equation of the paper that it solves, as in the reference.  Arithmetic is written in the
same order as there, so that the results agree to a few ulps (the remaining differences come
from libm vs numpy's trigonometric functions and from the iteration counts: the vectorised
solves keep iterating converged cells until the whole batch has converged, the scalar ones
stop as soon as the cell has).

Everything is ``@njit(cache=True)``, serial, without ``fastmath`` (no re-association, no
contraction into FMAs) and with ``error_model="numpy"`` (division by zero gives inf/NaN as in
numpy under ``np.errstate(divide="ignore", invalid="ignore")``, instead of raising).  The
drivers :func:`cells_kernel` and :func:`periodic_kernel` loop over cells and fill
preallocated float64 / int64 arrays; nothing touches Python objects per cell.  Errors are
reported per cell as an int status (``ST_*``), turned into the reference's exceptions by
:mod:`elastocap.lamellae.meniscus_jit`.

The numerical constants (Taylor coefficients of g, the initial-guess polynomial of its
inverse, the round-off-floor factors) are passed in as arguments, taken from
:mod:`elastocap.lamellae._meniscus_kernels` at call time, so that the on-disk cache of compiled code
can never hold stale copies of them.

The derivatives of ``meniscus.cell_state_derivatives`` (complex step through one Newton
"polish" step from the real root) are computed cell by cell in complex128 by
:func:`cell_derivatives` (drivers :func:`cells_derivatives_kernel`,
:func:`periodic_derivatives_kernel`).

Checked against :mod:`elastocap.lamellae.meniscus` field by field (all cases 0-9, errors, periodic
arrays, derivatives) by ``tests/lamellae/test_meniscus_jit.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# case, status and output-row codes (shared with the wrapper, which may run without numba)
from elastocap.lamellae._meniscus_codes import (  # noqa: E402,F401
    BOTH, DOWN, DRY, FLAT, LEFT, LINE_L, LINE_R, N_CELL_ROWS, RIGHT, ROW_ARC, ROW_BETA,
    ROW_CURV, ROW_ENERGY, ROW_L1, ROW_L2, ROW_M, ROW_M_LEFT, ROW_M_RIGHT, ROW_PSI1, ROW_PSI2,
    ROW_RADIUS, ST_CROSS, ST_NONE, ST_OK, ST_PIN, ST_SLID_L, ST_SLID_LR, ST_SLID_R, ST_TOUCH,
    TOUCH, UP,
)

from elastocap.lamellae._meniscus_jit_cell import _JIT, solve_cell, write_state  # noqa: E402
from elastocap.lamellae._meniscus_jit_deriv import cell_derivatives  # noqa: E402



@njit(**_JIT)
def fill_cell(i, out, icase, status, th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, root_tol,
              max_iter, series_cutoff, case_tol, flat_tol, floor_steps, floor_factor, raise_touch,
              g_series, dg_series, guess_poly):
    """Solve cell i and write its CellState fields (``_moments_and_arc(polish=False)`` and
    ``_cell_state_flat_from``) into column i of ``out`` / ``icase``; returns the status."""
    st, case, l1, l2, beta, sb, cb, psi1, psi2 = solve_cell(
        th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, root_tol, max_iter, series_cutoff,
        case_tol, flat_tol, floor_steps, floor_factor, raise_touch, g_series, dg_series,
        guess_poly)
    status[i] = st
    icase[i] = case
    if st != ST_OK:
        for k in range(N_CELL_ROWS):
            out[k, i] = np.nan
        return st
    write_state(i, out, case, l1, l2, beta, sb, cb, psi1, psi2, s1, c1, s2, c2, d, ca)
    return st


@njit(**_JIT)
def cells_kernel(th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, tolv, max_iter, raise_touch,
                 g_series, dg_series, guess_poly, out, icase, status):
    """Every cell of flattened inputs (d, alpha, ca, sa of size 1 or n); fills ``out``
    (rows ROW_*), ``icase`` and ``status``; returns the OR of ``1 << status`` over cells.

    ``tolv = (root_tol, series_cutoff, case_tol, flat_tol, 8 eps, 16 eps)``.
    """
    root_tol, series_cutoff, case_tol, flat_tol, floor_steps, floor_factor = (
        tolv[0], tolv[1], tolv[2], tolv[3], tolv[4], tolv[5])
    n = V.shape[0]
    per_d = d.shape[0] > 1
    per_a = alpha.shape[0] > 1
    flags = 0
    for i in range(n):
        jd = i if per_d else 0
        ja = i if per_a else 0
        st = fill_cell(i, out, icase, status, th1[i], th2[i], s1[i], c1[i], s2[i], c2[i], V[i],
                       d[jd], alpha[ja], ca[ja], sa[ja], root_tol, max_iter, series_cutoff,
                       case_tol, flat_tol, floor_steps, floor_factor, raise_touch, g_series,
                       dg_series, guess_poly)
        flags |= 1 << st
    return flags


@njit(**_JIT)
def periodic_kernel(theta, s, c, V, d, alpha, ca, sa, tolv, max_iter, raise_touch, g_series,
                    dg_series, guess_poly, out, icase, status):
    """The N cells of a periodic array (cell n between plates n and (n + 1) % N), and in row
    ROW_M the plate moments M[n] = M_left[n] + M_right[n - 1]; returns the status flags."""
    root_tol, series_cutoff, case_tol, flat_tol, floor_steps, floor_factor = (
        tolv[0], tolv[1], tolv[2], tolv[3], tolv[4], tolv[5])
    n = V.shape[0]
    per_d = d.shape[0] > 1
    per_a = alpha.shape[0] > 1
    flags = 0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        jd = i if per_d else 0
        ja = i if per_a else 0
        st = fill_cell(i, out, icase, status, theta[i], theta[j], s[i], c[i], s[j], c[j], V[i],
                       d[jd], alpha[ja], ca[ja], sa[ja], root_tol, max_iter, series_cutoff,
                       case_tol, flat_tol, floor_steps, floor_factor, raise_touch, g_series,
                       dg_series, guess_poly)
        flags |= 1 << st
    if flags == 1:
        for i in range(n):
            out[ROW_M, i] = out[ROW_M_LEFT, i] + out[ROW_M_RIGHT, i - 1 if i > 0 else n - 1]
    return flags


@njit(**_JIT)
def _derivative_cell(i, out, icase, status, dout, th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa,
                     root_tol, max_iter, series_cutoff, case_tol, flat_tol, floor_steps,
                     floor_factor, raise_touch, h, g_series, dg_series, guess_poly):
    """Solve cell i, write its CellState fields and its derivatives; returns the status."""
    st, case, l1, l2, beta, sb, cb, psi1, psi2 = solve_cell(
        th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, root_tol, max_iter, series_cutoff,
        case_tol, flat_tol, floor_steps, floor_factor, raise_touch, g_series, dg_series,
        guess_poly)
    status[i] = st
    icase[i] = case
    if st != ST_OK:
        for k in range(N_CELL_ROWS):
            out[k, i] = np.nan
        for q in range(3):
            for j in range(3):
                dout[q, i, j] = np.nan
        return st
    write_state(i, out, case, l1, l2, beta, sb, cb, psi1, psi2, s1, c1, s2, c2, d, ca)
    cell_derivatives(i, dout, case, l1, l2, beta, th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa,
                     h, series_cutoff, g_series, dg_series)
    return st


@njit(**_JIT)
def cells_derivatives_kernel(th1, th2, s1, c1, s2, c2, V, d, alpha, ca, sa, tolv, max_iter,
                             raise_touch, h, g_series, dg_series, guess_poly, out, icase, status,
                             dout):
    """As :func:`cells_kernel`, plus the derivatives in ``dout`` (3, n, 3) (see
    :func:`cell_derivatives`; h = ``tol.complex_step``); returns the status flags."""
    root_tol, series_cutoff, case_tol, flat_tol, floor_steps, floor_factor = (
        tolv[0], tolv[1], tolv[2], tolv[3], tolv[4], tolv[5])
    n = V.shape[0]
    per_d = d.shape[0] > 1
    per_a = alpha.shape[0] > 1
    flags = 0
    for i in range(n):
        jd = i if per_d else 0
        ja = i if per_a else 0
        st = _derivative_cell(i, out, icase, status, dout, th1[i], th2[i], s1[i], c1[i], s2[i],
                              c2[i], V[i], d[jd], alpha[ja], ca[ja], sa[ja], root_tol, max_iter,
                              series_cutoff, case_tol, flat_tol, floor_steps, floor_factor,
                              raise_touch, h, g_series, dg_series, guess_poly)
        flags |= 1 << st
    return flags


@njit(**_JIT)
def periodic_derivatives_kernel(theta, s, c, V, d, alpha, ca, sa, tolv, max_iter, raise_touch, h,
                                g_series, dg_series, guess_poly, out, icase, status, dout):
    """The N cells of a periodic array (cell n between plates n and (n + 1) % N) with their
    derivatives, as :func:`cells_derivatives_kernel`; returns the status flags."""
    root_tol, series_cutoff, case_tol, flat_tol, floor_steps, floor_factor = (
        tolv[0], tolv[1], tolv[2], tolv[3], tolv[4], tolv[5])
    n = V.shape[0]
    per_d = d.shape[0] > 1
    per_a = alpha.shape[0] > 1
    flags = 0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        jd = i if per_d else 0
        ja = i if per_a else 0
        st = _derivative_cell(i, out, icase, status, dout, theta[i], theta[j], s[i], c[i], s[j],
                              c[j], V[i], d[jd], alpha[ja], ca[ja], sa[ja], root_tol, max_iter,
                              series_cutoff, case_tol, flat_tol, floor_steps, floor_factor,
                              raise_touch, h, g_series, dg_series, guess_poly)
        flags |= 1 << st
    return flags
