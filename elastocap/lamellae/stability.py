r"""Linear stability of the vertical array of lamellae and the dimer bifurcation (Sec. II.C).

Scales and dimensionless groups
-------------------------------
As in :mod:`elastocap.lamellae.meniscus`: lengths / L, volumes per depth / L^2, moments and energies per
depth / (sigma L).  Parameters: ``d = D/L``, ``alpha`` (receding contact angle, rad), the hinge
stiffness ``k_b = k / (sigma L)`` (Eq. k; ~13.5 for the paper's PDMS lamellae) and the cell
volume, always passed here as ``V_over_d = V / (L D)`` (the paper's V/d).

Sign conventions
----------------
Moments are generalized forces M = -dE/dtheta (:mod:`elastocap.lamellae.meniscus`).  The stiffness
matrix of 2N plates at fixed volumes is the Hessian of the total energy
E = sum_n [k_b/2 (theta_n - pi/2)^2 + E_cell,n]:

    K = k_b I - dM/dtheta,

cyclic tridiagonal at the vertical state, K_nn = k_b + 2 k2, K_{n,n+-1} = -k1, with

    k1 = dM_n/dtheta_{n+1} = dM_{n+1}/dtheta_n,     k2 = -dM_n/dtheta_n = -dM_{n+1}/dtheta_{n+1}

(paper's definitions; here M_n, M_{n+1} are one cell's M_left, M_right).  The gradient flow
tau_m dtheta/dt = -(theta - pi/2) + M / k_b linearises to tau_m k_b dtheta/dt = -K dtheta, so
stability <=> K positive definite.  Bloch modes theta_n ~ exp(i n f) have

    lambda(f) = k_b + 2 k2 - 2 k1 cos f                                     (Eq. eigenvalues)

lambda(pi) = k_b + 2 (k1 + k2) (dimer mode [1, -1, 1, ...]) and
lambda(0) = lambda(2 pi) = k_b + 2 (k2 - k1) (uniform tilt) = k_b - 2 sin(beta) when pinned.

Which Bloch mode goes unstable first
------------------------------------
The wavenumber enters lambda(f) only through the coupling term -2 k1 cos f, which is
monotone in cos f on [0, pi]; so for every volume the softest mode is at an end of the band:

* k1 < 0 (a tilt of plate n+1 pushes plate n the other way): minimum at f = pi, the dimer
  mode, lambda_min = lambda(pi) = k_b + 2 (k1 + k2);
* k1 > 0 (neighbours are dragged along): minimum at f = 0, the uniform tilt of all plates,
  lambda_min = lambda(0) = k_b + 2 (k2 - k1);
* k1 = 0: flat band, every f is equally soft.

The band width is lambda(pi) - lambda(0) = 4 k1.  Intermediate wavenumbers are therefore never
the first to go unstable (on a grid that lacks 0 or pi, the grid point nearest to the end that
wins is), and f = 0 precedes f = pi exactly where lambda(0) reaches zero at a volume with
k1 > 0.  That needs a soft hinge: lambda(0) = k_b - 2 sin(beta) >= k_b - 2 cos(alpha) on the
pinned branch (beta <= pi/2 - alpha) and lambda(0) = k_b - 2 H cos(alpha) >=
k_b - 2 cos(alpha) - d sin(alpha) on the slid branch (H = L + (d/2) tan(alpha), L <= 1), so the
uniform tilt is stable at every volume when k_b > 2 cos(alpha) + d sin(alpha) (< 2.02 at
d = 0.25).  For the paper's PDMS lamellae (k_b ~ 13.2-13.5) only the dimer mode matters and
V* = 0.9393 d.  On the pinned branch k1 changes sign at V/d = 0.94132 (d = 0.25), where both
modes have lambda = k_b - 2 sin(beta_0) = k_b - 1.8297; hinges softer than k_b = 1.8297 (and
alpha small enough for the meniscus to be pinned there) therefore lose stability, on drying,
to the uniform tilt first, in the pinned range above that volume where k1 = k2 + sin(beta) > 0
(e.g. k_b = 0.1 at V/d = 0.99792 instead of the dimer's 0.94160; k_b = 1 at 0.97735 instead
of 0.94146).  Near touchdown (slid, k1 > 0 for V/d < ~0.1) the uniform tilt also sets the lower
end of the unstable range for k_b < ~0.39 (alpha = 10 deg).  :func:`critical_volumes`
takes the minimum over all modes (or over a given set of wavenumbers) and reports the mode.

Closed forms (vertical base state; "corrected" = derived here, "printed" = as in the paper)
----------------------------------------------------------------------------------------
pinned (Eq. pin_k1k2 with Eq. pin_V_sym; printed = corrected, verified):
    V/d = 1 - (d/4) g(beta),  g = beta csc^2 beta - cot beta,   k1 = k2 + sin beta,
    k2 = (cos b - d sin b)/d [1 + (1 - d g)/(d^2 csc^2 b (1 - b cot b))] - (sin b + d cos b)/d^2.
slid on both plates, r = d/(2 cos alpha), wetted length L, centre height H = L + r sin alpha:
    corrected  V/d = L + (d/4) tan(alpha) - d (pi - 2 alpha)/(8 cos^2 alpha),
               kbar = (k1 + k2)/2 = -H Q / (2 r^2 cos^2 alpha),  k1 - k2 = H cos(alpha),
               Q = L^2 cos a - L r (pi/2 - a - sin a cos a) + r^2 (cos a - (pi/2 - a) sin a);
    printed    V/d = L + d tan(alpha/4) - d (pi - 2 alpha)/(8 cos^2 alpha)      (Eq. down_V)
               k1 = k2 = -[L sin a / r + L^2/(2 r^2) + sin^2 a] H / (2 cos a)   (Eq. down_k1k2).
See docs/errata/lamellae.md for the derivations and the numbers.

Dimer bifurcation (Eq. critical_dynamics)
-----------------------------------------
For theta = pi/2 + phi (-1)^(n+1) the moment on a plate leaning by +phi is
M(phi) = -2 (k1 + k2) phi - g phi^3 + O(phi^5), so tau_m k_b dphi/dt = -lambda(pi) phi - g phi^3
and near V* the branch is phi = sqrt(-lambda(pi)/g(V*)) (supercritical iff g > 0).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from elastocap.lamellae import _meniscus_kernels as _k

from elastocap.errors import ConvergenceError
from elastocap.lamellae.meniscus import (
    CASE_CODES,
    MeniscusTolerances,
    cell_state,
    cell_state_derivatives,
    plate_moments_jacobian,
)

__all__ = [
    "ROUTES",
    "Stiffness",
    "CriticalVolumes",
    "PrimaryMode",
    "vertical_array_stiffness",
    "closed_form_stiffness",
    "pinned_closed_form_k1k2",
    "slid_closed_form_k1k2",
    "depinning_volume",
    "touchdown_volume",
    "bloch_eigenvalues",
    "array_stiffness_matrix",
    "critical_volumes",
    "SoftestMode",
    "softest_bloch_mode",
    "bloch_mode_name",
    "primary_mode",
    "dimer_moment",
    "dimer_cubic_coefficient",
    "dimer_asymptotic_amplitude",
    "dimer_equilibrium_amplitude",
]

#: how k1, k2 are obtained: from the implemented moments ("model"), from the corrected closed
#: forms, from the closed forms as printed, or printed k1 = k2 with the corrected Eq. down_V.
ROUTES = ("model", "corrected", "printed", "printed_fixed_volume")

_PIN = (CASE_CODES["pinned_concave_up"], CASE_CODES["pinned_flat"], CASE_CODES["pinned_concave_down"])
_BOTH = CASE_CODES["slid_both"]
_TOUCH = CASE_CODES["touchdown"]
#: |beta| below which csc^2(beta) (1 - beta cot beta) uses its Taylor series (coefficients of
#: beta^0..beta^10, sympy); at 0.05 the truncation is ~1e-20 and the closed form's
#: cancellation error ~3 eps / beta^2 ~ 3e-13
_SMALL_BETA = 0.05
_Q_SERIES = np.array([1 / 3, 2 / 15, 2 / 63, 4 / 675, 2 / 2079, 2764 / 19348875])


class Stiffness(NamedTuple):
    """Effective springs of the vertical array: k1, k2 and the meniscus case (arrays)."""

    k1: np.ndarray
    k2: np.ndarray
    case: np.ndarray


class CriticalVolumes(NamedTuple):
    """Boundaries of the unstable volume range {V/d : min_f lambda(f) < 0} (arrays).

    ``upper`` is V*/d, ``lower`` the lower bound (NaN where the array is stable at every
    volume).  ``upper_at_depinning`` / ``lower_at_depinning`` flag boundaries that sit at the
    stiffness jump of depinning instead of at a root of lambda.  ``n_intervals`` counts
    the unstable intervals found on the scan (1 for the paper's parameters).
    ``upper_mode_f`` / ``lower_mode_f`` are the Bloch wavenumbers (rad, in [0, pi]) of the
    mode that is unstable just inside each boundary: pi for the dimer mode, 0 for the uniform
    tilt (:func:`bloch_mode_name`); NaN where the boundary is NaN.
    """

    upper: np.ndarray
    lower: np.ndarray
    upper_at_depinning: np.ndarray
    lower_at_depinning: np.ndarray
    n_intervals: np.ndarray
    upper_mode_f: np.ndarray = None
    lower_mode_f: np.ndarray = None


class SoftestMode(NamedTuple):
    """Softest Bloch mode of the vertical array at each volume (arrays of the problem shape)."""

    f: np.ndarray  #: wavenumber (rad, in [0, pi]) of the lowest lambda(f); NaN below touchdown
    eigenvalue: np.ndarray  #: min_f lambda(f); < 0: the vertical array is unstable
    case: np.ndarray  #: meniscus case of the vertical state


class PrimaryMode(NamedTuple):
    """Lowest eigenpair of the 2N-plate stiffness matrix."""

    f: float  #: Bloch wavenumber (rad per plate) of the mode, in [0, pi]
    eigenvalue: float
    eigenvector: np.ndarray  #: normalised to max |component| = 1, first nonzero component > 0
    bloch_eigenvalue: float  #: lambda(f) from k1, k2 (same number, by Bloch's theorem)


# ------------------------------------------------------------------------------------------
# k1, k2 of the vertical base state
# ------------------------------------------------------------------------------------------
def vertical_array_stiffness(
    V_over_d, d, alpha, tol: MeniscusTolerances = MeniscusTolerances()
) -> Stiffness:
    """k1, k2 of the vertical array from the implemented moments (exact derivatives).

    Vectorised over ``V_over_d`` (and broadcast with ``d``, ``alpha``).  Volumes below the
    touchdown volume give NaN (case ``touchdown``).

    Parameters
    ----------
    V_over_d : array_like
        Cell volume V / (L D).
    d, alpha : array_like
        D/L and the receding contact angle (rad).
    tol : MeniscusTolerances

    Returns
    -------
    Stiffness
        ``k1 = dM_left/dtheta_right``, ``k2 = -dM_left/dtheta_left`` and the case codes.
    """
    V_over_d, d = np.broadcast_arrays(np.asarray(V_over_d, float), np.asarray(d, float))
    der = cell_state_derivatives(
        0.5 * np.pi, 0.5 * np.pi, V_over_d * d, d, alpha, tol, on_touchdown="zero"
    )
    case = der.state.case
    bad = case == _TOUCH
    k1 = np.where(bad, np.nan, der.dM_left[..., 1])
    k2 = np.where(bad, np.nan, -der.dM_left[..., 0])
    return Stiffness(k1, k2, case)


def depinning_volume(d, alpha, tol: MeniscusTolerances = MeniscusTolerances()):
    """V/d at which the vertical pinned meniscus reaches contact angle alpha.

    Pinned, psi = pi/2 - beta, so beta_dep = pi/2 - alpha and V/d = 1 - (d/4) g(beta_dep).
    """
    b = 0.5 * np.pi - np.asarray(alpha, float)
    g, _ = _k.seg_g_dg_of(np.atleast_1d(b), tol.series_cutoff)
    return 1.0 - 0.25 * np.asarray(d, float) * g.reshape(np.shape(b))


def touchdown_volume(d, alpha):
    """V/d at which the vertical slid meniscus touches the substrate.

    The arc (radius r = d/(2 cos alpha), centre at height L + r sin alpha) reaches y = 0 when
    L = r (1 - sin alpha); V/d then follows from the corrected Eq. down_V.
    """
    d = np.asarray(d, float)
    alpha = np.asarray(alpha, float)
    r = d / (2 * np.cos(alpha))
    return _slid_volume(r * (1 - np.sin(alpha)), d, alpha, printed=False)


def _slid_volume(L, d, alpha, printed: bool):
    """V/d of the vertical slid meniscus of wetted length L (corrected or printed Eq. down_V)."""
    tan_term = np.tan(alpha / 4) if printed else 0.25 * np.tan(alpha)
    return L + d * tan_term - d * (np.pi - 2 * alpha) / (8 * np.cos(alpha) ** 2)


def pinned_closed_form_k1k2(beta, d, tol: MeniscusTolerances = MeniscusTolerances()):
    """k1, k2 of the pinned vertical state, Eq. pin_k1k2 (printed form, verified correct)."""
    beta = np.asarray(beta, float)
    d = np.asarray(d, float)
    sb, cb = np.sin(beta), np.cos(beta)
    g, _ = _k.seg_g_dg_of(np.atleast_1d(beta), tol.series_cutoff)
    g = g.reshape(beta.shape)
    # q = csc^2(beta) (1 - beta cot beta) -> 1/3 at beta = 0: series below _SMALL_BETA
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(
            np.abs(beta) < _SMALL_BETA,
            _k._poly_b2(_Q_SERIES, beta * beta),
            (1 - beta * cb / sb) / sb**2,
        )
    bracket = 1 + (1 - d * g) / (d**2 * q)
    k2 = (cb - d * sb) / d * bracket - (sb + d * cb) / d**2
    return k2 + sb, k2


def slid_closed_form_k1k2(L, d, alpha, printed: bool = False):
    """k1, k2 of the vertical array slid on both plates at wetted length L.

    ``printed=False``: derived here (k1 != k2); ``printed=True``: Eq. down_k1k2 (k1 = k2).
    """
    L = np.asarray(L, float)
    d = np.asarray(d, float)
    a = np.asarray(alpha, float)
    sa, ca = np.sin(a), np.cos(a)
    r = d / (2 * ca)
    H = L + r * sa
    if printed:
        k = -(L * sa / r + L**2 / (2 * r**2) + sa**2) * H / (2 * ca)
        return k, k
    Q = L**2 * ca - L * r * (0.5 * np.pi - a - sa * ca) + r**2 * (ca - (0.5 * np.pi - a) * sa)
    kbar = -H * Q / (2 * r**2 * ca**2)
    return kbar + 0.5 * H * ca, kbar - 0.5 * H * ca


def closed_form_stiffness(
    V_over_d, d, alpha, route: str = "corrected", tol: MeniscusTolerances = MeniscusTolerances()
) -> Stiffness:
    """k1, k2 of the vertical array from the closed forms (vectorised).

    Pinned when V/d >= depinning_volume (Eqs. pin_V_sym, pin_k1k2), slid on both plates below
    (Eq. down_V with Eq. down_k1k2 as printed, or the corrected forms); NaN below touchdown.

    Parameters
    ----------
    route : {"corrected", "printed", "printed_fixed_volume"}
        "printed_fixed_volume" uses the printed k1 = k2 with the corrected Eq. down_V.
    """
    if route not in ROUTES[1:]:
        raise ValueError(f"route must be one of {ROUTES[1:]}")
    V_over_d, d, alpha = np.broadcast_arrays(*(np.asarray(x, float) for x in (V_over_d, d, alpha)))
    shape = V_over_d.shape
    v, dd, aa = (x.reshape(-1) for x in (V_over_d, d, alpha))
    pinned = v >= depinning_volume(dd, aa, tol)
    k1 = np.full(v.shape, np.nan)
    k2 = np.full(v.shape, np.nan)
    case = np.full(v.shape, _TOUCH)
    i = np.flatnonzero(pinned)
    if i.size:
        beta, _, _, conv = _k.inverse_seg_g(4 * (1 - v[i]) / dd[i], tol)
        if not conv.all():
            raise ConvergenceError("inverse of Eq. pin_V_sym did not converge")
        k1[i], k2[i] = pinned_closed_form_k1k2(beta, dd[i], tol)
        case[i] = np.where(beta > tol.flat_tol, _PIN[0], np.where(beta < -tol.flat_tol, _PIN[2], _PIN[1]))
    i = np.flatnonzero(~pinned & (v > touchdown_volume(dd, aa)))
    if i.size:
        printed_V = route == "printed"
        L = v[i] - (_slid_volume(0.0, dd[i], aa[i], printed=printed_V))
        k1[i], k2[i] = slid_closed_form_k1k2(L, dd[i], aa[i], printed=route != "corrected")
        case[i] = _BOTH
    return Stiffness(k1.reshape(shape), k2.reshape(shape), case.reshape(shape))


def _stiffness(route, V_over_d, d, alpha, tol) -> Stiffness:
    if route == "model":
        return vertical_array_stiffness(V_over_d, d, alpha, tol)
    return closed_form_stiffness(V_over_d, d, alpha, route, tol)


# ------------------------------------------------------------------------------------------
# Bloch eigenvalues and the 2N-plate matrix
# ------------------------------------------------------------------------------------------
def bloch_eigenvalues(
    V_over_d,
    d,
    alpha,
    k_b,
    f=None,
    n_plates: int = 32,
    route: str = "model",
    tol: MeniscusTolerances = MeniscusTolerances(),
):
    """Bloch eigenvalues lambda(f) = k_b + 2 k2 - 2 k1 cos f of the vertical array.

    Parameters
    ----------
    V_over_d, d, alpha, k_b : array_like
        Broadcast together to the "problem" shape P.
    f : array_like, optional
        Wavenumbers; default the 2N allowed ones f = 2 pi m / n_plates, m = 1..n_plates
        (the paper's f = m pi / N for 2N plates).
    n_plates : int
        Number of plates 2N (only used when f is None).
    route : one of :data:`ROUTES`

    Returns
    -------
    f : ndarray, shape F
    lam : ndarray, shape P + F
    """
    if f is None:
        f = 2 * np.pi * np.arange(1, n_plates + 1) / n_plates
    f = np.asarray(f, float)
    k1, k2, _ = _stiffness(route, V_over_d, d, alpha, tol)
    k_b = np.broadcast_to(np.asarray(k_b, float), np.broadcast_shapes(np.shape(k1), np.shape(k_b)))
    k1, k2 = np.broadcast_to(k1, k_b.shape), np.broadcast_to(k2, k_b.shape)
    ex = (...,) + (None,) * f.ndim
    return f, k_b[ex] + 2 * k2[ex] - 2 * k1[ex] * np.cos(f)


def array_stiffness_matrix(
    n_plates: int, V_over_d: float, d: float, alpha: float, k_b: float,
    tol: MeniscusTolerances = MeniscusTolerances(),
) -> sp.csr_matrix:
    """K = k_b I - dM/dtheta of n_plates vertical plates with equal volumes (periodic, CSR)."""
    theta = np.full(n_plates, 0.5 * np.pi)
    V = np.full(n_plates, float(V_over_d) * d)
    dM_dtheta, _ = plate_moments_jacobian(theta, V, d, alpha, tol)
    return (k_b * sp.identity(n_plates, format="csr") - dM_dtheta).tocsr()


def _fold_wavenumbers(f) -> np.ndarray:
    """Wavenumbers folded into [0, pi] (lambda(f) is even and 2 pi periodic), flattened.

    Values within 1e-9 of 0 or pi snap to them exactly (2 pi m / N is not always exact)."""
    g = np.mod(np.asarray(f, float).reshape(-1), 2 * np.pi)
    g = np.minimum(g, 2 * np.pi - g)
    return np.where(g < 1e-9, 0.0, np.where(np.pi - g < 1e-9, np.pi, g))


def _band_ends(f) -> tuple[float, float]:
    """The two candidates for the softest mode among the wavenumbers ``f`` (None: all).

    lambda(f) is monotone in cos f, so the minimum over any set is at the member nearest
    to 0 (when k1 > 0) or nearest to pi (when k1 < 0).
    """
    if f is None:
        return 0.0, np.pi
    g = _fold_wavenumbers(f)
    if g.size == 0 or not np.all(np.isfinite(g)):
        raise ValueError("f: need at least one finite Bloch wavenumber")
    return float(g.min()), float(g.max())


def _lambda_at(f: float, k1, k2, k_b):
    """lambda(f) for one folded wavenumber; the band ends use the exact two-term forms."""
    if f == 0.0:
        return k_b + 2 * (k2 - k1)
    if f == np.pi:
        return k_b + 2 * (k1 + k2)
    return k_b + 2 * k2 - 2 * k1 * np.cos(f)


def _lambda_min(route, V_over_d, d, alpha, k_b, tol, ends=(0.0, np.pi)):
    """min over the band ends ``ends`` of lambda(f), the minimising f, and the case.

    Where the dimer end is the softer one the value is bit for bit lambda(pi) as computed by
    :func:`_lambda_pi` (np.minimum returns one of its arguments)."""
    k1, k2, case = _stiffness(route, V_over_d, d, alpha, tol)
    f_near0, f_nearpi = ends
    lam_a = _lambda_at(f_near0, k1, k2, k_b)
    if f_nearpi == f_near0:
        return lam_a, np.where(np.isnan(lam_a), np.nan, f_near0), case
    lam_b = _lambda_at(f_nearpi, k1, k2, k_b)
    lam = np.minimum(lam_a, lam_b)
    f_soft = np.where(np.isnan(lam), np.nan, np.where(lam_b < lam_a, f_nearpi, f_near0))
    return lam, f_soft, case


def softest_bloch_mode(
    V_over_d, d, alpha, k_b, f=None, route: str = "model",
    tol: MeniscusTolerances = MeniscusTolerances(),
) -> SoftestMode:
    """The stability verdict of the vertical array at each volume: min_f lambda(f) and its f.

    Parameters
    ----------
    V_over_d, d, alpha, k_b : array_like
        Broadcast together.
    f : array_like, optional
        Wavenumbers to minimise over (e.g. the 2N allowed ones of a 2N-plate array); default
        all f in [0, pi], which gives the same as any set containing 0 and pi.
    route : one of :data:`ROUTES`

    Returns
    -------
    SoftestMode
        ``eigenvalue < 0``: unstable, to the mode of wavenumber ``f`` (folded into [0, pi]).
    """
    if route not in ROUTES:
        raise ValueError(f"route must be one of {ROUTES}")
    V_over_d, d, alpha, k_b = np.broadcast_arrays(*(np.asarray(x, float) for x in (V_over_d, d, alpha, k_b)))
    lam, f_soft, case = _lambda_min(route, V_over_d, d, alpha, k_b, tol, _band_ends(f))
    return SoftestMode(f_soft, lam, case)


def bloch_mode_name(f) -> str:
    """Name of the Bloch mode of wavenumber f (rad): "uniform tilt" (0), "dimer" (pi), ...

    NaN gives "none" (no threshold)."""
    f = float(f)
    if not np.isfinite(f):
        return "none"
    g = float(_fold_wavenumbers(f)[0])
    if g == 0.0:
        return "uniform tilt"
    if g == np.pi:
        return "dimer"
    return f"Bloch wave f = {g / np.pi:.4g} pi (wavelength {2 * np.pi / g:.4g} plates)"


def primary_mode(
    V_over_d: float, d: float, alpha: float, k_b: float, n_plates: int = 32,
    tol: MeniscusTolerances = MeniscusTolerances(),
) -> PrimaryMode:
    """Lowest eigenpair of the 2N-plate stiffness matrix (dense, symmetric) and its f.

    The wavenumber is read off the eigenvector by projecting on the Bloch waves.
    """
    K = array_stiffness_matrix(n_plates, V_over_d, d, alpha, k_b, tol).toarray()
    w, v = np.linalg.eigh(0.5 * (K + K.T))
    vec = v[:, 0]
    vec = vec / vec[np.argmax(np.abs(vec))]
    vec = vec * np.sign(vec[np.flatnonzero(np.abs(vec) > 1e-12)[0]])
    spectrum = np.abs(np.fft.rfft(vec))
    f = 2 * np.pi * int(np.argmax(spectrum)) / n_plates
    _, lam = bloch_eigenvalues(V_over_d, d, alpha, k_b, f=f, tol=tol)
    return PrimaryMode(float(f), float(w[0]), vec, float(lam))


# ------------------------------------------------------------------------------------------
# critical volumes: roots of min_f lambda(f)
# ------------------------------------------------------------------------------------------
def _lambda_pi(route, V_over_d, d, alpha, k_b, tol):
    k1, k2, case = _stiffness(route, V_over_d, d, alpha, tol)
    return k_b + 2 * (k1 + k2), case


def _refine_roots(route, lo, hi, d, alpha, k_b, tol, xtol, max_iter, ends=(np.pi, np.pi)):
    """Vectorised Illinois (regula falsi) on min_f lambda(V/d) in [lo, hi], one branch each.

    ``ends``: the band ends minimised over (:func:`_band_ends`); (pi, pi) is lambda(pi)."""

    def lam(v):
        return _lambda_min(route, v, d, alpha, k_b, tol, ends)[0]

    flo = lam(lo)
    fhi = lam(hi)
    side = np.zeros(lo.shape, dtype=int)
    for _ in range(max_iter):
        x = np.where(fhi != flo, (lo * fhi - hi * flo) / (fhi - flo), 0.5 * (lo + hi))
        x = np.where((x > lo) & (x < hi), x, 0.5 * (lo + hi))
        fx = lam(x)
        left = np.sign(fx) == np.sign(flo)
        lo, flo = np.where(left, x, lo), np.where(left, fx, flo)
        hi, fhi = np.where(left, hi, x), np.where(left, fhi, fx)
        # Illinois: halve the stale end's value when the same end is kept twice
        fhi = np.where(left & (side == 1), 0.5 * fhi, fhi)
        flo = np.where(~left & (side == -1), 0.5 * flo, flo)
        side = np.where(left, 1, -1)
        if np.all(hi - lo <= xtol):
            # the unstable end of each final bracket, where the mode is read off
            neg_end = np.where(flo < 0, lo, hi)
            return 0.5 * (lo + hi), neg_end
    raise ConvergenceError(f"root of the lowest Bloch eigenvalue not bracketed to {xtol} in {max_iter} iterations")


def critical_volumes(
    d,
    alpha,
    k_b,
    tol: MeniscusTolerances = MeniscusTolerances(),
    route: str = "model",
    V_max_over_d=None,
    n_scan: int = 120,
    xtol: float = 1e-12,
    max_iter: int = 100,
    f=None,
) -> CriticalVolumes:
    """Unstable range {V/d : min_f lambda(f) < 0} of the vertical array, vectorised over problems.

    ``d``, ``alpha``, ``k_b`` broadcast to the problem shape P (a stability diagram when they
    are grids).  The stability verdict at each volume is the lowest Bloch eigenvalue over the
    wavenumbers ``f`` (default: all, f in [0, pi]; this equals the minimum over the 2N allowed
    wavenumbers 2 pi m / 2N of an even array, which contain 0 and pi).  Since lambda(f) is
    monotone in cos f, only the band ends compete: the dimer mode f = pi where k1 < 0, the
    uniform tilt f = 0 where k1 > 0 (module docstring).  Pass ``f=np.pi`` for the dimer
    threshold alone (the pitchfork of Eq. critical_dynamics), ``f=0.0`` for the uniform tilt.

    Each meniscus branch (pinned above the depinning volume, slid on both plates
    between touchdown and depinning) is scanned on ``n_scan`` volumes; sign changes of
    the lowest eigenvalue are refined by a vectorised Illinois iteration to ``xtol`` in V/d.
    A sign change across the depinning volume (the stiffness jumps there) puts the boundary at
    the depinning volume itself.  If the array is unstable down to touchdown, ``lower`` is the
    touchdown volume; if it is unstable at ``V_max_over_d``, ``upper`` is NaN.  The mode that
    is unstable just inside each boundary is returned as ``upper_mode_f`` / ``lower_mode_f``.

    ``V_max_over_d`` defaults to 1 + pi d / 8, the volume at which the pinned vertical
    meniscus is a semicircle bulging above the tips (contact angle pi).  Beyond it the liquid
    would spill over the tips (not modelled); for very soft hinges (k_b < ~3 at d = 0.25)
    such overfull states are unstable too, and they are deliberately left out of the scan.

    Returns
    -------
    CriticalVolumes
    """
    if route not in ROUTES:
        raise ValueError(f"route must be one of {ROUTES}")
    ends = _band_ends(f)
    d, alpha, k_b = np.broadcast_arrays(*(np.asarray(x, float) for x in (d, alpha, k_b)))
    shape = d.shape
    d, alpha, k_b = (x.reshape(-1, 1) for x in (d, alpha, k_b))
    v_dep = depinning_volume(d, alpha, tol)
    v_td = touchdown_volume(d, alpha)
    if V_max_over_d is None:
        V_max_over_d = 1 + np.pi * d / 8
    eps = 1e-9
    s = np.linspace(0.0, 1.0, n_scan)
    # two branches, each scanned strictly inside (the end points are the case boundaries)
    v_pin = v_dep + eps + (V_max_over_d - v_dep - eps) * s
    v_sld = v_td + eps + (v_dep - v_td - 2 * eps) * s
    grid = np.concatenate([v_sld, v_pin], axis=1)  # increasing in V
    lam, f_soft, _ = _lambda_min(route, grid, d, alpha, k_b, tol, ends)
    neg = lam < 0
    P = d.shape[0]
    upper = np.full(P, np.nan)
    lower = np.full(P, np.nan)
    up_f = np.full(P, np.nan)
    lo_f = np.full(P, np.nan)
    up_dep = np.zeros(P, bool)
    lo_dep = np.zeros(P, bool)
    # sign changes between neighbours; the pair (n_scan-1, n_scan) straddles depinning
    change = neg[:, 1:] != neg[:, :-1]
    n_int = (np.sum(change, axis=1) + neg[:, 0] + neg[:, -1]) // 2
    any_neg = neg.any(axis=1)
    # upper boundary: last - -> + change; lower: first + -> - change (scan upwards)
    idx = np.arange(grid.shape[1] - 1)
    up_idx = np.where(change & neg[:, :-1], idx, -1).max(axis=1)
    lo_idx = np.where(change & neg[:, 1:], idx, grid.shape[1]).min(axis=1)
    # the unstable neighbour of each bracket: below the upper boundary, above the lower one
    for ids, inside, out, out_f, flag in ((up_idx, 0, upper, up_f, up_dep), (lo_idx, 1, lower, lo_f, lo_dep)):
        ok = any_neg & (ids >= 0) & (ids < grid.shape[1] - 1)
        at_dep = ok & (ids == n_scan - 1)
        out[at_dep] = v_dep[at_dep, 0]
        # the mode is that of the unstable side of the jump
        j = np.flatnonzero(at_dep)
        out_f[j] = f_soft[j, ids[j] + inside]
        flag[at_dep] = True
        root = np.flatnonzero(ok & ~at_dep)
        if root.size:
            lo = grid[root, ids[root]]
            hi = grid[root, ids[root] + 1]
            out[root], neg_end = _refine_roots(
                route, lo, hi, d[root, 0], alpha[root, 0], k_b[root, 0], tol, xtol, max_iter, ends
            )
            _, f_end, _ = _lambda_min(route, neg_end, d[root, 0], alpha[root, 0], k_b[root, 0], tol, ends)
            out_f[root] = f_end
    # unstable down to the touchdown volume: the range ends there
    lower = np.where(neg[:, 0], v_td[:, 0], lower)
    lo_f = np.where(neg[:, 0], f_soft[:, 0], lo_f)
    return CriticalVolumes(
        upper.reshape(shape), lower.reshape(shape), up_dep.reshape(shape),
        lo_dep.reshape(shape), n_int.reshape(shape), up_f.reshape(shape), lo_f.reshape(shape),
    )


# ------------------------------------------------------------------------------------------
# dimer mode: cubic coefficient and amplitude
# ------------------------------------------------------------------------------------------
def dimer_moment(phi, V_over_d, d, alpha, tol: MeniscusTolerances = MeniscusTolerances()):
    """Capillary moment on a plate of the dimer state theta = pi/2 +- phi (alternating).

    The plate at pi/2 + phi has a closing cell (its neighbour leans towards it) on its left
    and an opening cell on its right; the moment is M_right(closing) + M_left(opening).
    Vectorised over phi (broadcast with V_over_d).
    """
    phi, V_over_d = np.broadcast_arrays(np.asarray(phi, float), np.asarray(V_over_d, float))
    V = V_over_d * d
    up, down = 0.5 * np.pi + phi, 0.5 * np.pi - phi
    closing = cell_state(down, up, V, d, alpha, tol)  # plate n leans right, n+1 leans left
    opening = cell_state(up, down, V, d, alpha, tol)
    return closing.M_right + opening.M_left


def _dimer_cases(phi, V_over_d, d, alpha, tol):
    V = V_over_d * d
    up, down = 0.5 * np.pi + phi, 0.5 * np.pi - phi
    closing = cell_state(down, up, V, d, alpha, tol, on_touchdown="zero").case
    opening = cell_state(up, down, V, d, alpha, tol, on_touchdown="zero").case
    # concave up / flat / concave down are one smooth branch
    return (np.where(np.isin(c, _PIN), _PIN[0], c) for c in (closing, opening))


def dimer_cubic_coefficient(
    V_over_d, d, alpha, tol: MeniscusTolerances = MeniscusTolerances(), phi_max: float = 1e-3,
    n_fit: int = 41, max_halvings: int = 30,
):
    """Cubic coefficient g of M(phi) = -2 (k1 + k2) phi - g phi^3 + O(phi^5) (Eq. critical_dynamics).

    Least-squares fit of the odd polynomial (phi, phi^3, phi^5, phi^7) to the implemented
    dimer moment on phi in [-phi_max, phi_max] (Chebyshev points), vectorised over
    ``V_over_d``.  The fit must not straddle a case switch (the moment is only C^1 there):
    phi_max is halved, per volume, until both cells keep the vertical state's case at
    +-phi_max.  At V* (alpha = 10 deg, d = 0.25) the opening cell depins near phi = 0.006, so
    the default 1e-3 is kept; g ~ 6.5e5 there, i.e. the cubic term matters already for
    phi ~ 0.005 (the fit is converged to ~1e-8 in phi_max at 1e-3, to 7e-5 at 5e-3).  The fit's linear coefficient is returned as a check against -2 (k1 + k2).

    Returns
    -------
    g, linear, phi_used : ndarrays of the shape of V_over_d
    """
    V_over_d = np.asarray(V_over_d, float)
    v = V_over_d.reshape(-1)
    c0, o0 = _dimer_cases(np.zeros_like(v), v, d, alpha, tol)
    phi_used = np.full(v.shape, float(phi_max))
    for _ in range(max_halvings):
        c1, o1 = _dimer_cases(phi_used, v, d, alpha, tol)
        bad = (c1 != c0) | (o1 != o0)
        if not bad.any():
            break
        phi_used = np.where(bad, 0.5 * phi_used, phi_used)
    else:
        raise ConvergenceError("dimer fit range: a case switch arbitrarily close to phi = 0")
    x = np.cos(np.pi * (np.arange(n_fit) + 0.5) / n_fit)  # Chebyshev nodes in (-1, 1)
    M = dimer_moment(x[:, None] * phi_used[None, :], v[None, :], d, alpha, tol)
    basis = np.stack([x, x**3, x**5, x**7], axis=1)
    coef, *_ = np.linalg.lstsq(basis, M, rcond=None)
    linear = coef[0] / phi_used
    g = -coef[1] / phi_used**3
    shape = V_over_d.shape
    return g.reshape(shape), linear.reshape(shape), phi_used.reshape(shape)


def dimer_asymptotic_amplitude(
    V_over_d, d, alpha, k_b, V_star_over_d=None, tol: MeniscusTolerances = MeniscusTolerances()
):
    """Asymptotic dimer branch phi = sqrt(-lambda(pi)(V) / g(V*)), 0 where lambda(pi) >= 0.

    ``V_star_over_d`` defaults to the upper critical volume of the model.
    """
    if V_star_over_d is None:
        V_star_over_d = float(critical_volumes(d, alpha, k_b, tol, f=np.pi).upper)
    g, _, _ = dimer_cubic_coefficient(V_star_over_d, d, alpha, tol)
    lam, _ = _lambda_pi("model", np.asarray(V_over_d, float), d, alpha, k_b, tol)
    return np.sqrt(np.maximum(-lam, 0.0) / g)


def dimer_equilibrium_amplitude(
    V_over_d, d, alpha, k_b, tol: MeniscusTolerances = MeniscusTolerances(),
    phi_hi: float = None, max_iter: int = 200, xtol: float = 1e-13,
):
    """Nonlinear dimer equilibrium k_b phi = M(phi) > 0 branch (the 2-plate simulation of Fig. 3b).

    Vectorised bisection on phi in (0, phi_hi] (default: tips 1 % of d apart).  Returns 0
    where the vertical state is stable (lambda(pi) >= 0) and NaN where the moment beats the
    hinge up to phi_hi (the dimer collapses into contact: no equilibrium branch).
    """
    V_over_d = np.asarray(V_over_d, float)
    if phi_hi is None:
        phi_hi = np.arcsin(0.99 * d / 2)
    v = V_over_d.reshape(-1)
    lo = np.full(v.shape, 1e-9)
    hi = np.full(v.shape, float(phi_hi))

    def F(p):
        return dimer_moment(p, v, d, alpha, tol) - k_b * p

    flo, fhi = F(lo), F(hi)
    has = (flo > 0) & (fhi < 0)
    for _ in range(max_iter):
        mid = 0.5 * (lo + hi)
        fm = F(mid)
        pos = fm > 0
        lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        if np.all(hi - lo <= xtol):
            break
    out = np.where(has, 0.5 * (lo + hi), np.where(flo > 0, np.nan, 0.0))
    return out.reshape(V_over_d.shape)

