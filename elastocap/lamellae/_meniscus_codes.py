"""Codes shared by the compiled meniscus kernels and their wrapper (no numba import).

:mod:`elastocap.lamellae._meniscus_jit` (the kernels) and :mod:`elastocap.lamellae.meniscus_jit` (the wrapper
that turns their outputs into ``CellState`` and exceptions) both read these; they live apart
from the kernels so that the wrapper can use the ahead-of-time compiled kernels
(:mod:`elastocap.lamellae._meniscus_aot`) without importing numba.
"""

# case codes, as elastocap.lamellae.meniscus.CASES
DRY, UP, FLAT, DOWN, BOTH, LEFT, RIGHT, LINE_L, LINE_R, TOUCH = range(10)

#: per-cell status codes (0: a state was found); the wrapper raises the reference's exception
#: of the first failing stage, in the reference's order of stages
ST_OK = 0
ST_CROSS = 1  # plates interpenetrate (segments_cross)
ST_PIN = 2  # pinned Newton (Eq. pin_V) not converged
ST_SLID_L = 3  # left-slid bracketed Newton (Eq_S:leftdown_V) not converged
ST_SLID_R = 4  # right-slid (mirrored) solve (Eq_S:rightdown_V) not converged
ST_SLID_LR = 5  # both one-side-slid solves not converged
ST_NONE = 6  # no meniscus obeys the contact-line rule (not even the straight line)
ST_TOUCH = 7  # meniscus reaches the substrate and on_touchdown == "raise"

#: rows of the float output array of the drivers (the CellState fields, then the plate moment)
ROW_M_LEFT, ROW_M_RIGHT, ROW_L1, ROW_L2, ROW_RADIUS, ROW_CURV, ROW_BETA, ROW_ARC, ROW_ENERGY, \
    ROW_PSI1, ROW_PSI2, ROW_M = range(12)
N_CELL_ROWS = 11
