r"""Derived material, geometric and time-scale parameters (Sec. II.A-B, III.A-B, Appendices A-E).

Each function is one formula, written as plain arithmetic with numpy ufuncs (``np.sqrt``,
``np.log``, ``np.pi``), so it accepts floats, numpy arrays or ``pint`` quantities alike and
returns the same kind.  Units given in the docstrings are SI for the float case; with pint any
consistent units work and the result carries its dimension.

Every formula was re-derived (see ``docs/errata/derived-and-elastica.md`` for the derivations
where they differ from the printed text).  Conventions:

* Lamellae (Sec. II) are treated per unit depth: forces per unit depth [N/m], moments and hinge
  constants per unit depth [N m/m = N], damping coefficients [N s].
* "Moment per unit angle" constants are per radian.
* Frequencies passed as ``omega`` are *angular* frequencies [rad/s]; a frequency f in Hz must
  be passed as ``2 pi f`` (pint's ``Hz`` is ``1/s`` and does not add the 2 pi).
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import numpy as np

from elastocap.errors import PhysicalLimitError

__all__ = [
    "shear_modulus",
    "shear_coefficient",
    "hinge_constant",
    "hinge_stiffness_dimensionless",
    "solid_viscosity_from_loss_tangent",
    "relaxation_time_from_loss_tangent",
    "inertial_time_plate",
    "viscous_damping_lamella",
    "viscoelastic_damping_lamella",
    "bond_number",
    "reynolds_number",
    "viscous_to_capillary_moment_ratio",
    "elastocapillary_length",
    "critical_buckling_length",
    "pillar_area_moment",
    "pillar_bending_stiffness",
    "pillar_damping_viscoelastic",
    "pillar_damping_lamb",
    "solid_fraction",
    "sangani_acrivos_permeability",
    "darcy_time",
    "TimescaleOrdering",
    "timescale_ordering",
]

#: float, numpy array or pint Quantity
Real = Any
ShearModel = Literal["cowper", "paper", "none"]
PermeabilityExpansion = Literal["square", "paper"]

#: Lamb (1911): drag per unit length 4 pi mu U / ln(C/Re) with Re = 2 R rho U / mu,
#: C = 4 exp(1/2 - gamma_Euler) * 2 = 7.406...
LAMB_CONSTANT = 8.0 * np.exp(0.5 - np.euler_gamma)


# ----------------------------------------------------------------------------------------------
# lamellae: hinge (Sec. II.B, Eq. k)
# ----------------------------------------------------------------------------------------------
def shear_modulus(E: Real, nu: Real) -> Real:
    """Shear modulus of an isotropic solid, :math:`G = E/[2(1+\\nu)]`.

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].

    Returns
    -------
    G : float or Quantity
        Shear modulus [Pa].
    """
    return E / (2.0 * (1.0 + nu))


def shear_coefficient(nu: Real) -> Real:
    """Timoshenko shear coefficient of a rectangular section (Cowper 1966), Sec. II.B.

    :math:`\\kappa = 10(1+\\nu)/(12+11\\nu)`, defined by :math:`V = \\kappa G A \\gamma`
    (average shear strain = average shear stress / (kappa G)).  It is 5/6 at nu = 0 and
    6/7 at nu = 1/2.  The shear part of the tip deflection of a cantilever is therefore
    :math:`F L/(\\kappa G A)`: the printed :math:`\\alpha_s F L/(G h)` with
    :math:`\\alpha_s = \\kappa` uses the *reciprocal* (see errata).

    Parameters
    ----------
    nu : float
        Poisson's ratio [-].

    Returns
    -------
    kappa : float
        Shear coefficient [-].
    """
    return 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)


def hinge_constant(E: Real, nu: Real, h: Real, L: Real, *, shear: ShearModel = "cowper") -> Real:
    """Elastic hinge constant of a short lamella, per unit depth (Sec. II.B, Eq. k).

    The rigid-plate hinge must reproduce the tip position and the base moment of the
    Timoshenko cantilever under a tip force F (per unit depth): tilt :math:`\\theta = \\delta/L`,
    moment :math:`M = F L`, so :math:`k = dM/d\\theta = F L^2/\\delta` (equivalently
    :math:`k = d^2U/d\\theta^2` with :math:`U = F\\delta/2`; the printed
    :math:`k = d(F\\delta)/d\\theta = 2k\\theta` is not a constant).  With

    .. math:: \\delta = \\frac{4FL^3(1-\\nu^2)}{Eh^3} + \\frac{F L}{\\kappa G h},

    (plate bending stiffness :math:`Eh^3/[12(1-\\nu^2)]`, Timoshenko shear),

    .. math:: k = \\left[\\frac{4L(1-\\nu^2)}{Eh^3} + \\frac{1}{\\kappa G h L}\\right]^{-1}.

    At nu = 1/2 the bending term is the paper's :math:`3L/(Eh^3)`.

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    h : float or Quantity
        Lamella thickness [m].
    L : float or Quantity
        Lamella height [m].
    shear : {"cowper", "paper", "none"}
        ``"cowper"`` (default): shear compliance :math:`1/(\\kappa G h L)`.  ``"paper"``: the
        printed :math:`\\kappa/(G h L)` (= :math:`6/(7 G h L)` at nu = 1/2), which reproduces
        the paper's k_b ~ 13.5.  ``"none"``: Euler-Bernoulli plate.

    Returns
    -------
    k : float or Quantity
        Hinge constant per unit depth [N m / (m rad)] = [N].
    """
    bending = 4.0 * L * (1.0 - nu**2) / (E * h**3)
    if shear == "none":
        return 1.0 / bending
    G = shear_modulus(E, nu)
    kappa = shear_coefficient(nu)
    if shear == "cowper":
        shear_term = 1.0 / (kappa * G * h * L)
    elif shear == "paper":
        shear_term = kappa / (G * h * L)
    else:
        raise ValueError(f"hinge_constant: unknown shear model {shear!r}")
    return 1.0 / (bending + shear_term)


def hinge_stiffness_dimensionless(E: Real, nu: Real, h: Real, L: Real, sigma: Real, *,
                                  shear: ShearModel = "cowper") -> Real:
    """Dimensionless hinge constant :math:`k_b = k/(\\sigma L)` (Sec. II.C, matrix K_1).

    Moments are scaled by :math:`\\sigma L` (Sec. II.B), so the hinge enters Eq. 1storder as
    :math:`k_b(\\theta_n-\\pi/2)`.  The paper quotes :math:`k_b \\approx 13.5`.

    Parameters
    ----------
    E, nu, h, L : see :func:`hinge_constant`.
    sigma : float or Quantity
        Surface tension [N/m].
    shear : {"cowper", "paper", "none"}
        Passed to :func:`hinge_constant`.

    Returns
    -------
    k_b : float or Quantity
        [-].
    """
    return hinge_constant(E, nu, h, L, shear=shear) / (sigma * L)


# ----------------------------------------------------------------------------------------------
# time scales and damping of lamellae (Appendix C)
# ----------------------------------------------------------------------------------------------
def solid_viscosity_from_loss_tangent(E: Real, nu: Real, loss_tangent: Real, omega: Real) -> Real:
    """Kelvin-Voigt viscosity from a loss tangent, :math:`\\eta = \\tan\\delta\\,E/[(1-\\nu^2)\\omega]`.

    Appendix C: :math:`\\tan\\delta = \\eta(1-\\nu^2)\\omega/E` (plate modulus
    :math:`E/(1-\\nu^2)` in the Kelvin-Voigt law).

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    loss_tangent : float
        :math:`\\tan\\delta` [-].
    omega : float or Quantity
        Angular frequency of the measurement [rad/s] (``2 pi f`` for f in Hz).

    Returns
    -------
    eta : float or Quantity
        [Pa s].
    """
    return loss_tangent * E / ((1.0 - nu**2) * omega)


def relaxation_time_from_loss_tangent(E: Real, nu: Real, loss_tangent: Real, omega: Real) -> Real:
    """Mechanical relaxation time :math:`\\tau_m = \\eta(1-\\nu^2)/E = \\tan\\delta/\\omega` (Appendix C).

    Balancing the elastic and viscous terms of the Kelvin-Voigt beam equation (Eq. vibration).
    E and nu cancel; they are kept to mirror the paper's two-step route via eta.

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    loss_tangent : float
        [-].
    omega : float or Quantity
        *Angular* frequency [rad/s].  The paper's 22.5 ms is ``0.09/4`` with omega = 4 rad/s,
        while its source measured at 4 Hz, i.e. omega = 8 pi rad/s -> 3.58 ms (see errata).

    Returns
    -------
    tau_m : float or Quantity
        [s].
    """
    eta = solid_viscosity_from_loss_tangent(E, nu, loss_tangent, omega)
    return eta * (1.0 - nu**2) / E


def inertial_time_plate(rho_s: Real, E: Real, nu: Real, h: Real, L: Real) -> Real:
    """Inertial time of a cantilevered plate, :math:`\\tau_{m1} = \\sqrt{12\\rho_s(1-\\nu^2)L^4/(Eh^2)}`.

    Appendix C: balance of the bending and inertia terms of Eq. vibration with
    :math:`EI \\to Eh^3/[12(1-\\nu^2)]`, :math:`\\rho_s \\to \\rho_s h`.  Paper: ~10 us.

    Parameters
    ----------
    rho_s : float or Quantity
        Solid density [kg/m^3].
    E : float or Quantity
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    h, L : float or Quantity
        Thickness and height [m].

    Returns
    -------
    tau_m1 : float or Quantity
        [s].
    """
    return np.sqrt(12.0 * rho_s * (1.0 - nu**2) * L**4 / (E * h**2))


def viscous_damping_lamella(mu: Real, L: Real, D: Real) -> Real:
    """Lubrication damping of a hinged plate between two vertical neighbours, :math:`C_1 = 6\\mu L^5/(5D^3)`.

    Appendix C: squeeze flow with gap :math:`H = D - \\dot\\theta t x`, flux
    :math:`Q = \\dot\\theta x^2/2`, :math:`p^+ = 2\\mu\\dot\\theta (L^3-x^3)/D^3`, pressure
    difference :math:`2p^+` across the plate, moment :math:`\\int_0^L 2p^+ x\\,dx =
    (4\\mu L^5\\dot\\theta/D^3)(1/2-1/5)`.  Per unit depth.

    Parameters
    ----------
    mu : float or Quantity
        Liquid viscosity [Pa s].
    L : float or Quantity
        Plate height [m].
    D : float or Quantity
        Plate spacing [m].

    Returns
    -------
    C1 : float or Quantity
        [N m s/(m rad)] = [N s].
    """
    return 6.0 * mu * L**5 / (5.0 * D**3)


def viscoelastic_damping_lamella(tau_m: Real, k: Real) -> Real:
    """Kelvin-Voigt hinge damping :math:`C_2 = \\tau_m k` (Appendix C).

    A Kelvin-Voigt hinge gives the moment :math:`k(\\theta + \\tau_m\\dot\\theta)`, so
    :math:`C_2 = \\tau_m k` (it assumes the bending and the shear compliance relax alike).

    Parameters
    ----------
    tau_m : float or Quantity
        Relaxation time [s].
    k : float or Quantity
        Hinge constant per unit depth [N].

    Returns
    -------
    C2 : float or Quantity
        [N s].
    """
    return tau_m * k


# ----------------------------------------------------------------------------------------------
# dimensionless groups (Sec. II.B, III.B, Appendices C-D)
# ----------------------------------------------------------------------------------------------
def bond_number(delta_rho: Real, g: Real, D: Real, sigma: Real) -> Real:
    """Bond number :math:`Bo = \\Delta\\rho\\,g D^2/\\sigma` (Sec. II.B; III.B for pillars).

    Parameters
    ----------
    delta_rho : float or Quantity
        Liquid-gas density difference [kg/m^3].
    g : float or Quantity
        Gravity [m/s^2].
    D : float or Quantity
        Spacing (meniscus size) [m].
    sigma : float or Quantity
        Surface tension [N/m].

    Returns
    -------
    Bo : float or Quantity
        [-].
    """
    return delta_rho * g * D**2 / sigma


def reynolds_number(rho: Real, U: Real, length: Real, mu: Real) -> Real:
    """Reynolds number :math:`Re = \\rho U \\ell/\\mu` (Appendices C, D).

    Parameters
    ----------
    rho : float or Quantity
        Liquid density [kg/m^3].
    U : float or Quantity
        Velocity [m/s].
    length : float or Quantity
        Length scale [m] (for Lamb's cylinder: the diameter 2R).
    mu : float or Quantity
        Viscosity [Pa s].

    Returns
    -------
    Re : float or Quantity
        [-].
    """
    return rho * U * length / mu


def viscous_to_capillary_moment_ratio(mu: Real, L: Real, D: Real, sigma: Real, theta_dot: Real, *,
                                      prefactor: Real = 1.0) -> Real:
    """Ratio of the viscous to the capillary moment on a lamella (Sec. II.B).

    :math:`M_\\mu/M_\\sigma = (\\mu L^5\\dot\\theta/D^3)/(\\sigma L^2/D) = \\mu L^3\\dot\\theta/(\\sigma D^2)`
    (paper: ~1e-3 for :math:`\\dot\\theta \\sim 1` rad/s).  The lubrication result of Appendix C
    has ``prefactor = 6/5``.

    Parameters
    ----------
    mu : float or Quantity
        Viscosity [Pa s].
    L, D : float or Quantity
        Plate height and spacing [m].
    sigma : float or Quantity
        Surface tension [N/m].
    theta_dot : float or Quantity
        Angular velocity [rad/s].
    prefactor : float
        Numerical prefactor of :math:`M_\\mu` (1 for the scaling estimate).

    Returns
    -------
    ratio : float or Quantity
        [-].
    """
    return prefactor * mu * L**3 * theta_dot / (sigma * D**2)


# ----------------------------------------------------------------------------------------------
# buckling (Appendix A)
# ----------------------------------------------------------------------------------------------
def elastocapillary_length(E: Real, h: Real, sigma: Real) -> Real:
    """Elastocapillary length of a plate, :math:`L_{ec} = \\sqrt{Eh^3/\\sigma}` (Appendix A).

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    h : float or Quantity
        Thickness [m].
    sigma : float or Quantity
        Surface tension [N/m].

    Returns
    -------
    L_ec : float or Quantity
        [m].
    """
    return np.sqrt(E * h**3 / sigma)


def critical_buckling_length(E: Real, nu: Real, h: Real, sigma: Real, *,
                             load_factor: Real = 1.0) -> Real:
    """Euler buckling height of a clamped-free plate under a capillary tip load (Appendix A).

    Tip line load :math:`P = \\lambda\\sigma` per unit depth (``load_factor`` lambda = 1 as in
    the paper; 2 if both faces pull with a zero contact angle), plate stiffness
    :math:`B = Eh^3/[12(1-\\nu^2)]`, clamped-free Euler load :math:`P_c = \\pi^2 B/(4L^2)`:

    .. math:: L_{crit} = \\frac{\\pi}{2}\\sqrt{\\frac{B}{\\lambda\\sigma}}
              = \\pi[48(1-\\nu^2)\\lambda]^{-1/2} L_{ec}.

    The formula agrees with the paper; the number does not (137 um, not ~1 mm; see errata).

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    h : float or Quantity
        Thickness [m].
    sigma : float or Quantity
        Surface tension [N/m].
    load_factor : float
        Axial load per unit depth in units of sigma.

    Returns
    -------
    L_crit : float or Quantity
        [m].
    """
    return 0.5 * np.pi * np.sqrt(E * h**3 / (12.0 * (1.0 - nu**2) * load_factor * sigma))


# ----------------------------------------------------------------------------------------------
# pillars (Sec. III.B, Appendix D)
# ----------------------------------------------------------------------------------------------
def pillar_area_moment(R: Real) -> Real:
    """Second moment of area of a circular section, :math:`I = \\pi R^4/4`.

    Parameters
    ----------
    R : float or Quantity
        Pillar radius [m].

    Returns
    -------
    I : float or Quantity
        [m^4].
    """
    return np.pi * R**4 / 4.0


def pillar_bending_stiffness(E: Real, R: Real, L: Real) -> Real:
    """Small-deflection tip spring constant of a clamped pillar, :math:`k = 3EI/L^3 = 3\\pi ER^4/(4L^3)`.

    Appendix D (printed 17.22 N/m for R = 1.5 um, L = 9 um, E = 1 GPa; the formula gives
    16.36 N/m, see errata).  Same as the dimensionless elastica slope 3 of
    :mod:`elastocap.pillars.elastica`.

    Parameters
    ----------
    E : float or Quantity
        Young's modulus [Pa].
    R : float or Quantity
        Radius [m].
    L : float or Quantity
        Length [m].

    Returns
    -------
    k : float or Quantity
        [N/m].
    """
    return 3.0 * E * pillar_area_moment(R) / L**3


def pillar_damping_viscoelastic(k: Real, hysteresis_fraction: Real, deflection: Real,
                                rate: Real) -> Real:
    """Kelvin-Voigt damping of a fibre from an AFM hysteresis loop (Appendix D).

    Loading and unloading at constant speed v to a maximum deflection x dissipates
    :math:`\\oint c v\\,dx = 2 c v x`.  Setting this to a fraction :math:`\\chi` of the elastic
    work :math:`k x^2/2` (the paper's convention, :math:`2c_1 v x = 0.3\\times0.5\\,k x^2`):

    .. math:: c_1 = \\chi k x / (4 v), \\qquad \\tau_m = c_1/k = \\chi x/(4v).

    The text says 32 % but the equation uses 0.3; pass the value explicitly.

    Parameters
    ----------
    k : float or Quantity
        Fibre spring constant [N/m].
    hysteresis_fraction : float
        Dissipated / elastic work [-].
    deflection : float or Quantity
        Maximum deflection x [m].
    rate : float or Quantity
        Deflection speed v [m/s].

    Returns
    -------
    c1 : float or Quantity
        [N s/m].
    """
    return hysteresis_fraction * k * deflection / (4.0 * rate)


def pillar_damping_lamb(mu: Real, L: Real, R: Real, U: Real, rho: Real, *,
                        shape_factor: Real = 0.5) -> Real:
    """External viscous damping of a pillar from Lamb's cylinder drag (Appendix D).

    Lamb (1911): drag per unit length :math:`4\\pi\\mu U/\\ln(7.4/Re)`, :math:`Re = 2R\\rho U/\\mu`
    (7.4 is :math:`8e^{1/2-\\gamma} = 7.406`, :data:`LAMB_CONSTANT`).  Referred to the tip
    speed, :math:`c_2 = 4\\pi\\mu L\\,w/\\ln(7.4/Re)` with a shape factor w.  The paper takes
    the pillar centre to move at half the tip speed, w = 1/2, i.e. :math:`c_2 = 2\\pi\\mu L/\\ln(7.4/Re)`;
    the dissipation-consistent weight of the cantilever shape :math:`(3s^2-s^3)/2` is
    :math:`\\int_0^1 [(3s^2-s^3)/2]^2 ds = 33/140`.

    Parameters
    ----------
    mu : float or Quantity
        Viscosity [Pa s].
    L : float or Quantity
        Pillar length [m].
    R : float or Quantity
        Radius [m].
    U : float or Quantity
        Velocity used in Re [m/s].
    rho : float or Quantity
        Liquid density [kg/m^3].
    shape_factor : float
        w above (default 1/2, the paper's choice).

    Returns
    -------
    c2 : float or Quantity
        [N s/m].

    Raises
    ------
    PhysicalLimitError
        ``ln(7.4/Re) <= 1`` (Re >~ 2.7): Lamb's low-Re asymptote is meaningless there.
    """
    Re = reynolds_number(rho, U, 2.0 * R, mu)
    log_term = np.log(LAMB_CONSTANT / Re)
    if np.any(log_term <= 1.0):
        raise PhysicalLimitError("pillar_damping_lamb: Reynolds number too large for Lamb's formula")
    return 4.0 * np.pi * shape_factor * mu * L / log_term


# ----------------------------------------------------------------------------------------------
# Darcy flow in the pillar array (Appendix E)
# ----------------------------------------------------------------------------------------------
def solid_fraction(R: Real, D: Real) -> Real:
    """Solid area fraction of a square array, :math:`\\phi = \\pi R^2/D^2` (Eq. kappa; the paper calls it porosity).

    Parameters
    ----------
    R : float or Quantity
        Radius [m].
    D : float or Quantity
        Lattice spacing [m].

    Returns
    -------
    phi : float or Quantity
        [-].
    """
    return np.pi * R**2 / D**2


def sangani_acrivos_permeability(R: Real, D: Real, *,
                                 expansion: PermeabilityExpansion = "square") -> Real:
    """Transverse permeability of a periodic array of cylinders, dilute limit (Eq. kappa).

    Darcy drag per unit length :math:`F = 4\\pi\\mu U/S(\\phi)` balances :math:`\\nabla P\\,D^2`,
    so :math:`\\kappa = D^2 S/(4\\pi) = R^2 S(\\phi)/(4\\phi)`.

    * ``"square"`` (default; the pillar lattice is square): Sangani & Acrivos (1982) square
      array, :math:`S = -\\tfrac12\\ln\\phi - 0.738 + \\phi - 0.887\\phi^2 + 2.038\\phi^3`.
    * ``"paper"``: the printed :math:`S = -\\tfrac12\\ln\\phi - 0.745 + \\phi - \\tfrac14\\phi^2`,
      which is the *hexagonal*-array expansion (kappa 0.5 % smaller than the square-array
      value at the paper's phi = 0.0177).

    Parameters
    ----------
    R : float or Quantity
        Pillar radius [m].
    D : float or Quantity
        Lattice spacing [m].
    expansion : {"square", "paper"}
        Coefficients of S.

    Returns
    -------
    kappa : float or Quantity
        [m^2].

    Raises
    ------
    PhysicalLimitError
        ``phi >= pi/4`` (touching cylinders).
    """
    phi = solid_fraction(R, D)
    if np.any(phi >= 0.25 * np.pi):
        raise PhysicalLimitError("sangani_acrivos_permeability: cylinders touch (phi >= pi/4)")
    if expansion == "square":
        S = -0.5 * np.log(phi) - 0.738 + phi - 0.887 * phi**2 + 2.038 * phi**3
    elif expansion == "paper":
        S = -0.5 * np.log(phi) - 0.745 + phi - 0.25 * phi**2
    else:
        raise ValueError(f"sangani_acrivos_permeability: unknown expansion {expansion!r}")
    return R**2 * S / (4.0 * phi)


def darcy_time(R: Real, D: Real, mu: Real, sigma: Real, system_size: Real, *,
               expansion: PermeabilityExpansion = "square") -> Real:
    """Pressure-equilibration time of the liquid in the pillar array (Appendix E).

    Darcy flux :math:`q = (\\kappa/\\mu)\\,\\sigma/(D\\ell)`, time :math:`\\tau_f = \\ell/q =
    \\mu D \\ell^2/(\\kappa\\sigma)`.  Paper: ~1e-3 s for l ~ 100 um.

    Parameters
    ----------
    R, D : float or Quantity
        Pillar radius and spacing [m].
    mu : float or Quantity
        Viscosity [Pa s].
    sigma : float or Quantity
        Surface tension [N/m].
    system_size : float or Quantity
        Size l of the patch [m].
    expansion : {"square", "paper"}
        Passed to :func:`sangani_acrivos_permeability`.

    Returns
    -------
    tau_f : float or Quantity
        [s].
    """
    kappa = sangani_acrivos_permeability(R, D, expansion=expansion)
    q = kappa / mu * sigma / (D * system_size)
    return system_size / q


class TimescaleOrdering(NamedTuple):
    """Result of :func:`timescale_ordering`.

    Attributes
    ----------
    ordered : bool
        ``tau_f << tau_m << tau_e``, each step by at least ``min_separation``.
    fluid_to_mechanical : float
        ``tau_f / tau_m``.
    mechanical_to_evaporation : float
        ``tau_m / tau_e``.
    """

    ordered: bool
    fluid_to_mechanical: float
    mechanical_to_evaporation: float


def timescale_ordering(tau_f: Real, tau_m: Real, tau_e: Real, *,
                       min_separation: float = 10.0) -> TimescaleOrdering:
    """Check the separation of time scales :math:`\\tau_f \\ll \\tau_m \\ll \\tau_e` (Sec. III.B, Appendix E).

    It justifies a uniform liquid pressure (Eq. 2Dinterface) and a quasi-static volume.

    Parameters
    ----------
    tau_f : float or Quantity
        Fluid (Darcy) equilibration time [s].
    tau_m : float or Quantity
        Mechanical relaxation time [s].
    tau_e : float or Quantity
        Evaporation time [s].
    min_separation : float
        Factor that "<<" requires (default one decade).

    Returns
    -------
    TimescaleOrdering
    """
    r_fm = float(tau_f / tau_m)
    r_me = float(tau_m / tau_e)
    ordered = bool(r_fm * min_separation <= 1.0 and r_me * min_separation <= 1.0)
    return TimescaleOrdering(ordered, r_fm, r_me)
