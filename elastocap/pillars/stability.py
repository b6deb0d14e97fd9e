"""Linear stability of the vertical square pillar array (Sec. III.C).

Units as in :mod:`elastocap.pillars.interface`: lengths by the spacing ``D``, forces by
``sigma D``, tip stiffnesses by ``sigma``.

Total horizontal force on tip ``i`` (dynamics ``c dX/dt = F``)::

    F_i = F_sigma,i(X, V) - F_b(X_i),

``F_sigma`` the pull of the liquid surface (:func:`elastocap.pillars.interface.solve_interface`),
``F_b`` the elastica's restoring force.  At the vertical state ``F = 0`` by symmetry and the
Jacobian is ``J = dF/dX = J_sigma - k_b I`` with the elastic stiffness

    k_b = 3 EI / (sigma L^3) = 3 B / ell,   B = EI / (L^2 sigma D),   I = pi R^4 / 4.

``k_b`` is exact at the vertical state: the elastica force is ``3X + O(X^3)`` (units of
``EI/L^2`` and ``L``) and the tip elevation ``h = ell (1 - (3/5)(X/L)^2 + ...)`` changes
only at second order, so it does not enter ``J``.  The elastica's ``tip_force_jacobian``
at ``X = 0`` (which returns ``3 I``) supplies it; its failure is raised, never replaced.

``J_sigma`` is computed by central finite differences of the capillary forces with
respect to each tip coordinate, moving the mesh smoothly (same topology) with the tip
(:func:`elastocap.pillars.mesh.moved_mesh`), warm-started from the vertical solution.  Because the
domain-integral force is the exact derivative of the discrete area under that motion,
``J_sigma`` is (up to the FD error ``O(delta^2)``) minus the Hessian of the discrete area:
symmetric, which the result reports as a check.

The vertical array is unstable when ``J`` has a positive eigenvalue, i.e. when the
largest eigenvalue of ``J_sigma`` exceeds ``k_b``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from .interface import (InterfaceSolverSettings, PillarArray, flat_volume,
                        solve_interface)
from .mesh import make_mesh, moved_mesh, pillar_bases

__all__ = [
    "bending_stiffness",
    "elastic_stiffness_factor",
    "tip_force_jacobian",
    "stability_spectrum",
    "critical_volume",
    "primary_mode",
    "dimer_patterns",
    "elastic_forces_and_heights",
]


def bending_stiffness(E: float, R: float, L: float, D: float, sigma: float) -> dict:
    """Dimensionless groups from SI parameters (circular section ``I = pi R^4/4``).

    Returns ``B = EI/(L^2 sigma D)`` (elastica force unit over ours), ``k_b = 3 B D/L``
    (vertical-state stiffness in units of ``sigma``), ``rho = R/D`` and ``ell = L/D``.
    Paper (E = 0.2 GPa, R = 150 nm, L = 4.5 um, D = 2 um, sigma = 0.022 N/m):
    ``B = 0.08925``, ``k_b = 0.1190``, ``rho = 0.075``, ``ell = 2.25``.
    """
    EI = E * np.pi * R ** 4 / 4.0
    B = EI / (L ** 2 * sigma * D)
    return {"B": B, "k_b": 3.0 * B * D / L, "rho": R / D, "ell": L / D,
            "EI": EI, "spring_constant_N_per_m": 3.0 * EI / L ** 3}


def elastic_stiffness_factor() -> tuple[float, str]:
    """``dF_b/dX`` at the vertical state in elastica units (``EI/L^3``): 3.

    Returns ``(value, source)`` from :func:`elastocap.pillars.elastica.tip_force_jacobian` at
    ``X = 0`` (the small-deflection value is 3, exact to first order).  A failure of the
    elastica is raised, not replaced by that constant: a broken elastica must not pass
    silently as the textbook stiffness (issue #18)."""
    from .elastica import tip_force_jacobian as _elastica_jac

    jac, _ = _elastica_jac(np.zeros((1, 2)))
    value = float(jac[0, 0, 0])
    if not (np.isfinite(value) and value > 0.0):
        from elastocap.errors import ConvergenceError

        raise ConvergenceError(f"elastica tip stiffness at the vertical state is {value!r}, expected a finite "
                               "positive number (small-deflection value 3 EI/L^3)")
    return value, "elastocap.pillars.elastica.tip_force_jacobian"


def elastic_forces_and_heights(array: PillarArray, tip_positions, B: float, table=None):
    """Elastica restoring forces and tip elevations in *our* units.

    ``tip_positions`` ``(N, 2)`` in spacings; ``B = EI/(L^2 sigma D)``
    (:func:`bending_stiffness`).  Returns ``(F_b, h)``: ``F_b`` ``(N, 2)`` in units of
    ``sigma D`` pointing along ``X`` (the resistance; the tip feels ``-F_b``), ``h`` ``(N,)``
    in spacings, from :func:`elastocap.pillars.elastica.tip_force_and_height` (lengths by ``L``,
    force by ``EI/L^2``) rescaled by ``ell = L/D`` and ``B``.
    """
    from .elastica import tip_force_and_height
    ell = array.pillar_length
    X = np.asarray(tip_positions, dtype=float).reshape(-1, 2)
    F, h = tip_force_and_height(X / ell, table=table)
    return B * np.asarray(F), ell * np.asarray(h)


def dimer_patterns(array: PillarArray) -> np.ndarray:
    """Unit displacement patterns ``(2, N*2)``: dimers along x (``u_x = (-1)^i``) and
    along y (``u_y = (-1)^j``); their sum is the fourfold (quadrimer) mode."""
    b = pillar_bases(array)
    i = np.floor(b[:, 0]).astype(int)
    j = np.floor(b[:, 1]).astype(int)
    dx = np.zeros((array.n_pillars, 2))
    dy = np.zeros((array.n_pillars, 2))
    dx[:, 0] = (-1.0) ** i
    dy[:, 1] = (-1.0) ** j
    out = np.vstack([dx.ravel(), dy.ravel()])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def tip_force_jacobian(array: PillarArray, volume: float, bending_stiffness: float,
                       settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                       delta: float = 1e-4, tip_heights=None,
                       symmetric_mesh: bool = True) -> dict:
    """Jacobian of all tip forces at the vertical state, shape ``(2N, 2N)``.

    Coordinates ordered ``(x_0, y_0, x_1, y_1, ...)``.  Returns a dict with ``'J'``
    (total, capillary minus ``bending_stiffness * I``), ``'J_capillary'``, ``'asymmetry'``
    (max ``|J - J^T|``), ``'pressure'``, ``'base'`` (the vertical solution) and
    ``'bending_stiffness'``.  ``bending_stiffness`` is ``k_b`` in units of ``sigma``
    (:func:`bending_stiffness`).  ``symmetric_mesh``: use the lattice-symmetric mesh of
    :func:`elastocap.pillars.mesh.make_mesh`, so the discrete Jacobian has the exact symmetry of
    the square array (degenerate x/y modes stay exactly degenerate).
    """
    n = array.n_pillars
    X0 = np.zeros((n, 2))
    h = (np.full(n, array.pillar_length) if tip_heights is None
         else np.asarray(tip_heights, dtype=float))
    mesh0 = make_mesh(array, X0, settings, symmetric=symmetric_mesh)
    centres = pillar_bases(array)
    base = solve_interface(array, X0, h, volume, settings, mesh=mesh0)
    Jc = np.zeros((2 * n, 2 * n))
    for k in range(n):
        for c in range(2):
            F = []
            for sgn in (1.0, -1.0):
                d = np.zeros(2)
                d[c] = sgn * delta
                X = X0.copy()
                X[k] = d
                m = moved_mesh(mesh0, array, centres, k, d)
                sol = solve_interface(array, X, h, volume, settings, initial=base, mesh=m)
                F.append(sol.forces.ravel())
            Jc[:, 2 * k + c] = (F[0] - F[1]) / (2.0 * delta)
    kb = float(bending_stiffness)
    return {"J": Jc - kb * np.eye(2 * n), "J_capillary": Jc,
            "asymmetry": float(np.max(np.abs(Jc - Jc.T))), "pressure": base.pressure,
            "base": base, "bending_stiffness": kb, "volume": volume,
            "volume_fraction": volume / flat_volume(array)}


def stability_spectrum(array: PillarArray, volume: float, bending_stiffness: float,
                       settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                       delta: float = 1e-4) -> dict:
    """Eigen-decomposition of the symmetrised Jacobian (ascending eigenvalues).

    ``'eigenvalues'`` of ``J`` (positive = unstable), ``'capillary_eigenvalues'`` of
    ``J_sigma``, ``'eigenvectors'`` (columns), and the Jacobian dict under ``'jacobian'``.
    """
    jac = tip_force_jacobian(array, volume, bending_stiffness, settings, delta)
    Jc = 0.5 * (jac["J_capillary"] + jac["J_capillary"].T)
    w, v = np.linalg.eigh(Jc)
    return {"eigenvalues": w - jac["bending_stiffness"], "capillary_eigenvalues": w,
            "eigenvectors": v, "jacobian": jac}


def primary_mode(array: PillarArray, volume: float, bending_stiffness: float,
                 settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                 degeneracy_tol: float = 2e-2, spectrum: dict | None = None) -> dict:
    """The most unstable eigenspace at the vertical state and its structure.

    Eigenvalues within ``degeneracy_tol`` (relative to the largest capillary eigenvalue
    magnitude, ``max |eig(J) + k_b|``, so that the answer does not depend on the shift by
    ``k_b``) of the largest are taken as one eigenspace (the x- and y-dimer modes are
    degenerate by the square symmetry).
    Returns ``'eigenvalue'`` (of ``J``), ``'multiplicity'``, ``'modes'`` (``(m, N, 2)``),
    ``'dimer_overlap'``: the fraction of the eigenspace lying in the span of the x-/y-dimer
    patterns of :func:`dimer_patterns` (1 = exactly the dimers-along-both-directions
    structure), and ``'quadrimer'``: the eigenspace projection of the fourfold pattern
    (sum of the two dimer patterns), shape ``(N, 2)``.
    """
    sp_ = spectrum if spectrum is not None else stability_spectrum(
        array, volume, bending_stiffness, settings)
    w = sp_["eigenvalues"]
    v = sp_["eigenvectors"]
    top = w[-1]
    # relative to the capillary eigenvalues (those of J + k_b I): the shift by -k_b moves no
    # eigenvector, and with stiff pillars (k_b >> |J_sigma|) a scale that includes it would
    # lump every mode into the "primary eigenspace"
    scale = max(float(np.max(np.abs(w + float(bending_stiffness)))), 1e-30)
    sel = np.nonzero(w >= top - degeneracy_tol * scale)[0]
    Vs = v[:, sel]
    P = dimer_patterns(array)  # (2, 2N) orthonormal
    # eigenspace inside span(P): || P Vs ||_F^2 / m
    overlap = float(np.sum((P @ Vs) ** 2) / Vs.shape[1])
    quad = P.sum(axis=0)
    quad /= np.linalg.norm(quad)
    q_proj = Vs @ (Vs.T @ quad)
    # each pattern's Rayleigh quotient of J (which dimer has which stiffness)
    Jsym = 0.5 * (sp_["jacobian"]["J"] + sp_["jacobian"]["J"].T)
    rq = [float(p @ Jsym @ p) for p in P]
    return {"eigenvalue": float(top), "multiplicity": int(len(sel)),
            "modes": Vs.T.reshape(len(sel), array.n_pillars, 2),
            "dimer_overlap": overlap, "dimer_rayleigh": rq,
            "quadrimer": q_proj.reshape(array.n_pillars, 2),
            "quadrimer_in_eigenspace": float(np.linalg.norm(q_proj)),
            "unstable": bool(top > 0.0)}


def critical_volume(array: PillarArray, bending_stiffness: float,
                    settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                    bracket: tuple[float, float] = (0.95, 0.99), xtol: float = 1e-4,
                    delta: float = 1e-4) -> dict:
    """``V/V_flat`` at which the largest eigenvalue of ``J`` crosses zero.

    Below it (down to the existence limit of the pinned surface) the vertical array is
    unstable; above it, stable.  ``bracket`` must enclose the crossing and lie inside the
    existence range (see :func:`elastocap.pillars.interface.existence_limit`).  Returns
    ``{'volume_fraction', 'eigenvalue_at_bracket', 'evaluations'}``.
    """
    Vf = flat_volume(array)
    calls = []

    def f(v):
        s = stability_spectrum(array, v * Vf, bending_stiffness, settings, delta)
        calls.append((v, float(s["eigenvalues"][-1])))
        return s["eigenvalues"][-1]

    fa, fb = f(bracket[0]), f(bracket[1])
    if fa * fb > 0:
        raise ValueError(f"bracket {bracket} does not enclose the critical volume "
                         f"(max eigenvalues {fa:.4g}, {fb:.4g})")
    vc = brentq(f, bracket[0], bracket[1], xtol=xtol)
    return {"volume_fraction": float(vc), "eigenvalue_at_bracket": (float(fa), float(fb)),
            "evaluations": calls}
