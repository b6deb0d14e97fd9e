r"""Evaporation of the liquid of each cell (paper Sec. II.D.2, Eq. dvdt, and a finite-depth law).

Units as in :mod:`elastocap.lamellae.dynamics`: volumes per unit depth in ``L^2``, lengths in
``L``, time in ``tau_m``.

Two laws (``law``), both ``dV_n/dt = -eps * S_n`` with an *evaporating length* ``S_n``:

``"paper"`` (Eq. dvdt, sign corrected, docs/errata/lamellae-dynamics.md section 2)
    ``S_n = s_n`` (the liquid-air interface length ``2 r_n beta_n`` of the meniscus): a uniform
    evaporative flux ``j`` per unit area of interface, and ``eps = j tau_m / (rho_l L)``.

``"diffusive"`` (derived here; the paper's law is its limit ``W -> infinity``)
    ``S_n = open_n s_n + 2 V_n / w`` with ``w = W/L`` the dimensionless depth of the lamellae.

Derivation of the finite-depth law.  Vapour diffuses quasi-steadily (the diffusion time over a
cell, ``L^2/D_v ~ (40 um)^2 / 1e-5 m^2/s ~ 0.2 ms``, is short against ``tau_m = 22.5 ms``), so
``div(D_v grad c) = 0`` in the air, ``c = c_sat`` on every liquid-air surface and ``c = c_inf``
at the edge of the boundary layer of thickness ``delta`` over the sample.  The paper's law is
the statement that the diffusive resistance is local and the same everywhere on a liquid-air
surface (``delta`` uniform over it): flux ``j = D_v (c_sat - c_inf) / delta`` per unit area.
A cell of finite depth ``W`` has three liquid-air surfaces: the meniscus (area ``s_n L W``) and
the two end faces where the cell opens at the ends of the lamellae (each of area equal to the
liquid's cross-section ``V_n L^2``, flat end menisci pinned at the ends, the liquid
redistributing along the depth much faster than it evaporates).  Applying the same local flux
``j`` to all three,

    rho_l W L^2 dV_n/dt = -j (s_n L W + 2 V_n L^2)   =>   dV_n/dt = -eps (s_n + 2 V_n / w),

with the paper's ``eps``.  When the two tips of a cell are in contact (``open_n = 0``,
:mod:`elastocap.lamellae.contact`), the air above its meniscus is closed at the top: vapour from
the meniscus saturates the pocket and leaves only through the open ends, so the meniscus term
is switched off and only the end term remains.  This removes the paper law's trap: between
nearly touching tips ``s_n -> 0`` (the arc spans the gap), so under Eq. dvdt the liquid inside a
bundle evaporates ever more slowly and the bundle never opens; through its ends it evaporates
at the rate ``2 eps / w`` per unit volume whatever the gap.

``eps`` is calibrated for either law by :func:`evaporation_rate`: the vertical array of uniform
cells dries in the prescribed time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the evaporation laws (``model.evaporation``)
LAWS = ("paper", "diffusive")


def check_law(law: str, depth: float) -> None:
    """ValueError for an unknown law or a depth that is not positive."""
    if law not in LAWS:
        raise ValueError(f"evaporation law: expected one of {LAWS}, got {law!r}")
    if not depth > 0:
        raise ValueError(f"evaporation depth W/L: must be > 0, got {depth!r}")


def evaporating_length(arc, V, law: str = "paper", depth: float = np.inf, open_top=True):
    """``S_n`` of the module docstring (``dV/dt = -eps S``): the meniscus term where the top is
    open, plus the two end faces of the finite-depth law."""
    arc = np.asarray(arc, float)
    top = np.where(open_top, arc, 0.0)
    if law == "paper" or not np.isfinite(depth):
        return top
    return top + 2.0 * np.asarray(V, float) / depth


def end_term_derivative(law: str = "paper", depth: float = np.inf) -> float:
    """dS/dV of the end faces (0 for the paper's law)."""
    return 0.0 if (law == "paper" or not np.isfinite(depth)) else 2.0 / depth


@dataclass(frozen=True)
class EvaporationRate:
    eps: float  #: dV/dt = -eps * S, time in tau_m
    c_e: float  #: int_{V_td}^{V0} dV / S(V) for the vertical array (units L)
    tau_e_over_tau_m: float  #: drying time of the vertical array / tau_m
    switch_volume: float  #: volume at which the vertical meniscus depins (NaN if none)
    touchdown_volume: float  #: volume at which the vertical meniscus reaches the substrate (0 if never)
    law: str = "paper"  #: the evaporation law the calibration used
    depth: float = float("inf")  #: W/L of the finite-depth law


def evaporation_rate(d, alpha, V0, drying_time, tol=None, backend=None, n_quad: int = 48, *,
                     law: str = "paper", depth: float = np.inf) -> EvaporationRate:
    """``eps`` such that a vertical array of uniform cells of volume ``V0`` dries in ``drying_time``.

    For vertical plates every cell is the same, so ``dV/dt = -eps S(V)`` integrates to the
    drying time ``T = (1/eps) int_{V_td}^{V0} dV / S(V)``, where ``V_td`` is the volume at which
    the meniscus reaches the substrate (the film ruptures and the cell is dry; 0 if it never
    does):  ``eps = c_e / T`` with ``c_e = int_{V_td}^{V0} dV / S(V)``, by Gauss-Legendre
    quadrature on the pinned and the slid branch separately (``S(V)`` has a kink at the
    depinning volume).  In the paper's notation ``eps = c_e tau_m / tau_e`` with ``tau_e`` the
    drying time.

    Parameters
    ----------
    d, alpha : float
        Spacing D/L and critical contact angle (rad).
    V0 : float
        Initial cell volume (units L^2).
    drying_time : float
        Drying time in units of tau_m.
    law, depth : str, float
        Evaporation law and W/L (module docstring).
    """
    from elastocap.errors import PhysicalLimitError
    from elastocap.lamellae.array_model import ArrayModel

    check_law(law, depth)
    model = ArrayModel(n=1, d=d, alpha=alpha, k_b=1.0, tol=tol, backend=backend)
    term = model.terminal_cases

    def case(V):
        th = np.full(1, 0.5 * np.pi)
        return int(np.asarray(model.cell_subset(th, np.atleast_1d(float(V)), np.array([0])).case)[0])

    def boundary(lo, hi, pred):
        for _ in range(100):
            m = 0.5 * (lo + hi)
            if pred(m):
                hi = m
            else:
                lo = m
        return 0.5 * (lo + hi)

    V0 = float(V0)
    if case(V0) in term:
        raise PhysicalLimitError(f"V0 = {V0!r}: the vertical cell is already dry or touching down (at or below "
                                 f"the touchdown volume the meniscus reaches the substrate), so it cannot dry")
    v_td = boundary(0.0, V0, lambda v: case(v) not in term)  # smallest volume that is still wet
    c_top = case(V0)
    c_bot = case(v_td * (1 + 1e-9) + 1e-15)
    v_sw = float("nan")
    pieces = [(v_td, V0)]
    if c_top != c_bot:
        v_sw = boundary(v_td, V0, lambda v: case(v) == c_top)
        pieces = [(v_td, v_sw), (v_sw, V0)]
    x, w = np.polynomial.legendre.leggauss(n_quad)
    c_e = 0.0
    for a, b in pieces:
        V = 0.5 * (b - a) * x + 0.5 * (a + b)
        th = np.full(V.size, 0.5 * np.pi)
        st = model._menisc("cell_state", th, th, V)
        c_e += 0.5 * (b - a) * np.sum(w / evaporating_length(st.arc_length, V, law, depth))
    return EvaporationRate(eps=c_e / float(drying_time), c_e=float(c_e), tau_e_over_tau_m=float(drying_time),
                           switch_volume=v_sw, touchdown_volume=float(v_td), law=law, depth=float(depth))
