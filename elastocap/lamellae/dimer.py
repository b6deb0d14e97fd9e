r"""Two-plate periodic simulations of the dimer bifurcation (Sec. II.C, Fig. 3b).

Scales as in :mod:`elastocap.lamellae.meniscus` (lengths / L, volumes / L^2, moments / (sigma L)) and
time in units of tau_m.  A periodic cell of two plates, plate 0 and plate 1, holds two cells of
equal volume V: cell 0 between plate 0 and plate 1, cell 1 between plate 1 and plate 0 of the
next period.  With theta_0 = pi/2 + phi_0, theta_1 = pi/2 + phi_1 the equation of motion
(Eq. 1storder with the sign derived in :mod:`elastocap.lamellae.meniscus`) is

    dtheta_i/dt = -(theta_i - pi/2) + M_i(theta) / k_b ,

and the dimer amplitude is phi = (theta_0 - theta_1) / 2 (plate 0 leaning towards plate 1 has
theta_0 < pi/2, so a dimer in cell 0 has phi < 0; we report |phi|).  Everything is vectorised
over a batch of volumes: one integrator advances all of them at once, each row independent
(the Jacobian is block diagonal with 2x2 blocks, passed as a sparsity pattern).

Stability of a dimer against further coarsening (black vs red dots of Fig. 3b) is judged in a
larger periodic domain: the converged 2-plate state is tiled to ``n_tile`` plates and the
Hessian of the total energy at fixed volumes, K = k_b I - dM/dtheta, is checked for positive
definiteness.  A negative eigenvalue means the dimer array coarsens (into quadrimers) under
an infinitesimal perturbation that breaks the 2-plate periodicity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from elastocap.errors import ConvergenceError
from elastocap.lamellae.eom import plate_rates
from elastocap.lamellae.meniscus import MeniscusTolerances, cell_state, plate_moments_jacobian

__all__ = ["DimerSettings", "DimerResult", "simulate_dimers", "dimer_coarsening_eigenvalue"]


@dataclass(frozen=True)
class DimerSettings:
    """Accuracy knobs of the two-plate simulations."""

    rtol: float = 1e-9
    atol: float = 1e-12
    t_end: float = 4000.0  #: longest integration, in tau_m (critical slowing down near V*)
    steady_tol: float = 1e-10  #: |dtheta/dt| below which a state counts as steady
    phi0: float = 1e-3  #: initial antisymmetric perturbation (rad)
    method: str = "BDF"


@dataclass(frozen=True)
class DimerResult:
    phi: np.ndarray  #: steady |phi| per volume (rad)
    t_steady: np.ndarray  #: per volume, first step time from which max |dtheta/dt| < steady_tol (tau_m), NaN if never
    residual: np.ndarray  #: max |dtheta/dt| at the end
    n_rhs: int  #: right-hand-side evaluations of the batched integrator


def _moments(theta, V, d, alpha, tol):
    """Moments on both plates of 2-plate periodic cells; theta shape (m, 2)."""
    t0, t1 = theta[:, 0], theta[:, 1]
    c0 = cell_state(t0, t1, V, d, alpha, tol)  # between plate 0 and plate 1
    c1 = cell_state(t1, t0, V, d, alpha, tol)  # between plate 1 and plate 0 (next period)
    return np.stack([c0.M_left + c1.M_right, c0.M_right + c1.M_left], axis=1)


def simulate_dimers(V, d, alpha, k_b, settings: DimerSettings = DimerSettings(),
                    tol: MeniscusTolerances = MeniscusTolerances()) -> DimerResult:
    """Integrate the 2-plate periodic equation of motion to steady state, for every volume.

    Parameters
    ----------
    V : (m,) array
        Cell volumes (per depth, / L^2), equal in both cells of a period.
    d, alpha, k_b : float
        D/L, receding contact angle (rad), dimensionless hinge stiffness.

    Returns
    -------
    DimerResult
        Steady amplitudes |phi| and when they were reached.

    Raises
    ------
    ConvergenceError
        If the integrator fails.
    """
    V = np.atleast_1d(np.asarray(V, float))
    m = V.size
    y0 = np.empty((m, 2))
    y0[:, 0] = 0.5 * np.pi + settings.phi0
    y0[:, 1] = 0.5 * np.pi - settings.phi0
    count = {"n": 0}

    def rhs(t, y):
        count["n"] += 1
        th = y.reshape(m, 2)
        return plate_rates(th, _moments(th, V, d, alpha, tol), k_b).ravel()

    def steady(t, y):
        return np.max(np.abs(rhs(t, y))) - settings.steady_tol

    steady.terminal = True
    steady.direction = -1
    pattern = sp.block_diag([np.ones((2, 2))] * m, format="csr")
    sol = solve_ivp(rhs, (0.0, settings.t_end), y0.ravel(), method=settings.method,
                    rtol=settings.rtol, atol=settings.atol, jac_sparsity=pattern, events=steady)
    if sol.status < 0:
        raise ConvergenceError(f"two-plate dimer simulation failed: {sol.message}")
    y = sol.y[:, -1].reshape(m, 2)
    res = np.abs(rhs(0.0, y.ravel())).reshape(m, 2).max(axis=1)
    # per volume: the first step time from which its own rate stays below steady_tol (the
    # terminal event above is the slowest volume's; every row used to get that one time)
    nt = sol.t.size
    th = sol.y.T.reshape(nt * m, 2)
    rate = np.abs(-(th - 0.5 * np.pi) + _moments(th, np.tile(V, nt), d, alpha, tol) / k_b)
    above = (rate.max(axis=1) > settings.steady_tol).reshape(nt, m)
    # the terminal event put the largest rate at steady_tol (to its root tolerance): all are steady
    above[-1] = False if sol.status == 1 else res > settings.steady_tol
    last_above = np.where(above.any(axis=0), nt - 1 - np.argmax(above[::-1], axis=0), -1)
    t_steady = np.where(last_above < nt - 1, sol.t[np.minimum(last_above + 1, nt - 1)], np.nan)
    return DimerResult(phi=np.abs(y[:, 0] - y[:, 1]) / 2, t_steady=t_steady, residual=res,
                       n_rhs=count["n"])


def dimer_coarsening_eigenvalue(phi, V, d, alpha, k_b, n_tile: int = 8,
                                tol: MeniscusTolerances = MeniscusTolerances()) -> np.ndarray:
    """Lowest eigenvalue of K = k_b I - dM/dtheta for the dimer state tiled to ``n_tile`` plates.

    Negative: the dimer array is unstable and coarsens further (red dots of Fig. 3b).
    Vectorised over volumes by a loop-free block construction is not needed here: ``n_tile``
    is small and the number of volumes modest, so each state is one sparse Jacobian call.
    """
    phi = np.atleast_1d(np.asarray(phi, float))
    V = np.atleast_1d(np.asarray(V, float))
    out = np.empty(phi.size)
    signs = np.where(np.arange(n_tile) % 2 == 0, 1.0, -1.0)
    for i, (p, v) in enumerate(zip(phi, V)):  # one call per state (not per plate or cell)
        theta = 0.5 * np.pi + p * signs
        dM, _ = plate_moments_jacobian(theta, np.full(n_tile, v), d, alpha, tol)
        K = k_b * np.eye(n_tile) - dM.toarray()
        out[i] = np.linalg.eigvalsh(0.5 * (K + K.T))[0]
    return out
