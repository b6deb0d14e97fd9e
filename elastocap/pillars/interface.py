"""Constant-mean-curvature liquid surface pinned on the tips of a pillar array.

Paper: Wei et al., Sec. III.B, Eqs. (2Dinterface) and (2DliquidVol).

Scaling (all quantities dimensionless)
--------------------------------------
* lengths by the pillar spacing ``D``: tip radius ``rho = R/D`` (paper 0.075), pillar
  length ``ell = L/D`` (paper 2.25), tip displacement ``X``, tip elevation ``h``;
* areas by ``D^2``, volumes by ``D^3``;
* liquid pressure (gauge, ambient = 0) by ``sigma / D``;
* forces by ``sigma * D``; tip stiffnesses (force per displacement) by ``sigma``;
* energies by ``sigma D^2`` (the surface energy is the interface area).

The bending stiffness of a pillar at the vertical state is ``3 EI / L^3``; in these units
``k_b = 3 EI / (sigma L^3) = 3 B / ell`` with the single elastocapillary group
``B = EI / (L^2 sigma D)`` that converts the elastica's forces (unit ``EI/L^2``) to ours.
For the paper (E = 0.2 GPa, R = 150 nm, L = 4.5 um, D = 2 um, sigma = 0.022 N/m, I =
pi R^4 / 4): ``B = 0.0892`` and ``k_b = 0.119`` (see :mod:`elastocap.pillars.stability`).

Equations solved
----------------
The surface ``z = S(x, y)`` over ``A`` = rectangle minus tip discs minimises the area
``int_A W dA``, ``W = sqrt(1 + |grad S|^2)``, at fixed liquid volume

    V = int_A S dA + pi rho^2 sum_i (h_i - ell)                   (2DliquidVol)

with ``S = h_i`` on tip circle ``i`` and ``dS/dn = 0`` on the walls.  The Euler-Lagrange
equation is

    div( grad S / W ) = - p                                      (2Dinterface)

where ``p`` is the *liquid* pressure (the Lagrange multiplier; ``p < 0`` for a surface
sagging below the tips, ``V < V_flat``).  The paper writes ``2 sigma H = +p`` with the same
left-hand side; with the liquid below the surface this is the liquid pressure with the
opposite sign (docs/errata/pillars-interface.md).

Weak form, unknowns ``(S, p)``:  ``int grad S . grad v / W - p int v = 0`` for all ``v``
vanishing on the tips, and the volume constraint.  The Jacobian
``grad u . grad v / W - (grad S . grad u)(grad S . grad v) / W^3`` is symmetric positive
definite; each Newton step solves the bordered system with one sparse LU (two right-hand
sides).

Discrete volume: the tip discs are replaced by inscribed polygons (P1) or curved
isoparametric cells (P2), of area ``a_i`` (computed from the discrete boundary).  The
thin slivers between the discrete and the true circle lie where ``S ~ h_i``, so

    V_h = int_{A_h} S dA + sum_i a_i h_i - N pi rho^2 ell

which is consistent to the geometric order and makes the flat surface at ``V_flat`` an
exact discrete solution (``p = 0``, zero forces) on any mesh.

Forces
------
``forces[i]`` is the horizontal force exerted *by the liquid surface on tip i* (the pull
of the contact line), ``F_i = oint nu cos(phi) ds`` with ``nu`` the unit normal of the tip
circle pointing into the liquid domain and ``cos(phi) = 1/W`` (on the contact line
``S = h_i`` is constant, so ``grad S`` is normal to the circle and ``1/W`` is the cosine of
the angle of the surface tangent with the horizontal).  It equals ``-dA/dX_i`` at fixed
volume and tip elevations (shape derivative; verified by finite differences in the
tests).  Two evaluations are offered (``InterfaceSolverSettings.force_method``):

* ``'contour'``: the contour integral above, with the finite-element gradient on the
  boundary cells (the paper's definition);
* ``'domain'``: the equivalent domain integral (Hadamard/Eshelby form) with a smooth
  cutoff ``chi_i`` around tip ``i``:
  ``F_i = - int [ (W - p S) grad chi_i - (grad S . grad chi_i) grad S / W ] dA``,
  which is the exact derivative of the *discrete* area under the mesh motion
  ``x -> x + dX chi_i(x)`` and converges faster.

Dynamics sign convention: with ``F_b`` the elastica's restoring force along ``X``,
``c dX/dt = F_sigma - F_b`` with ``F_sigma = forces``.

The module is pure: numpy, scipy, skfem and triangle only; no I/O.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import skfem

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError, PhysicalLimitError
from .interface_fe import _Discretisation
from .interface_newton import LINEAR_SOLVERS, _initial_linear, _solve_core, _state_checks, _tip_sines, _warm_start
from .mesh import (PillarArray, check_tip_positions, cutoff_radii, layer_width, make_mesh,
                   moved_mesh, moved_mesh_fits, pillar_bases)

__all__ = [
    "InterfaceSolverSettings",
    "PRESETS",
    "PillarArray",
    "InterfaceSolution",
    "make_mesh",
    "flat_volume",
    "solve_interface",
    "existence_limit",
    "pressure_bound",
    "layer_fits",
    "force_jacobian",
]


@dataclass(frozen=True)
class InterfaceSolverSettings:
    """Every numerical choice of the interface solver (all dimensionless).

    Mesh: ``mesh_size`` is the bulk edge length (spacings); edges on the tip circles have
    length ``mesh_size * tip_size_ratio`` (at least ``min_tip_segments`` per circle, at
    least 8);
    ``min_angle`` is Triangle's quality bound (degrees, at most 34).  ``mesh_size`` is an
    upper bound: the size grows from the tip circles with the distance to them (slope
    ``elastocap.pillars.mesh._GRADING``), so beyond about 0.3-0.45 spacings (depending on the
    preset and the mesh kind) a larger ``mesh_size`` no longer coarsens the mesh
    (:func:`elastocap.pillars.mesh.max_edge_length` gives the size actually reached).  ``element_order`` 1 (P1, straight
    cells) or 2 (P2, isoparametric curved tip edges).  ``quadrature_order`` ``None`` ->
    ``2 * element_order`` (+1 for the curved P2 map).

    Newton: stop when ``max|dS| < newton_tol`` and ``|dp| < newton_tol`` -- or when,
    after a full step, quadratic convergence predicts the next update below
    ``0.1 * newton_tol`` -- or when the merit ``sqrt(|residual|^2 + volume error^2)`` is at
    its round-off floor (a few ``eps`` times the residual's sum of absolute values, about
    ``eps ell sqrt(dofs)``; :meth:`_Discretisation.merit_floor`), below which no step can
    reduce it: then the state is a solution to working precision however small
    ``newton_tol`` is -- at most ``newton_max_iter`` iterations per continuation step.
    The step is scaled by ``damping`` and halved by a backtracking line search on the
    residual norm down to ``min_step``.  Linear algebra: a sparse factorisation of the SPD
    Jacobian, ``linear_solver``: ``'cholmod'`` (supernodal Cholesky, SuiteSparse through
    cvxopt, the optional extra ``elastocap[fast]``; the symbolic analysis is kept per mesh
    topology), ``'superlu'`` (scipy's SuperLU, column ordering ``ordering``;
    ``'MMD_AT_PLUS_A'``: symmetric mode, diagonal pivots) or ``'auto'`` (CHOLMOD when cvxopt
    is installed, else SuperLU; both solve the same equations to the same tolerances); with ``reuse_factorization`` the latest LU
    (kept across solves on the same mesh topology, e.g. a mesh moved with
    :func:`elastocap.pillars.mesh.moved_mesh`) preconditions conjugate gradients to relative
    tolerance ``cg_tol`` (inexact Newton), refactorising when CG needs more than
    ``cg_max_iter`` iterations, and at the next Newton iteration (or the next warm solve on
    the same topology) when it needed more than ``cg_refactor_iter``: each CG iteration
    costs one solve with the factor, and a new factorisation costs about 10 of them with
    CHOLMOD (30-50 with SuperLU) on 8x8-14x14 arrays, so an aged preconditioner is replaced
    once it costs more than a few solves per Newton step; after a Newton update above 1e-2
    (the first steps of a cold solve) the next step factorises afresh.  The CG tolerance of
    a step is loosened from ``cg_tol`` (up to 1e-3) when the update predicted by quadratic
    convergence times it stays below 1 % of ``newton_tol`` (inexact Newton).

    Chord phase (warm solves): when a factorisation is kept from an earlier solve on the
    same topology (a moved mesh), up to ``chord_max_iter`` chord steps come first -- the
    bordered Newton step with that factor in place of the current Jacobian, one residual and
    one solve each, no assembly (:func:`elastocap.pillars.interface_newton._chord`).  They
    converge linearly to the same solution and stop at the round-off floor, or when the
    remaining error ``rate / (1 - rate)`` times the update is below ``1e-3 newton_tol``; a
    step that contracts the merit by less than ``chord_rate`` hands over to Newton with a
    fresh factorisation.  ``chord_max_iter=0`` switches the phase off.

    Continuation: the volume is ramped from the start state (the small-slope linear
    solution at the target volume, or the warm start) to the target in
    ``continuation_steps`` equal steps; a failed step is halved up to
    ``max_step_halvings`` times.

    Graded tip layers (``tip_layer``, default): around every tip circle a structured
    layer of rings, ``ring_segments`` segments per circle (a multiple of 8), the first ring
    ``layer_first`` times the width ``rho (1 - s^2) / 2`` of the steep layer of a surface
    with contact sine ``s`` (:func:`elastocap.pillars.mesh.layer_width`), each next ring
    ``layer_growth`` times thicker, until the cells are isotropic; Triangle meshes the rest
    (bulk size ``mesh_size``).  P2 cells of the layer follow the polar map (curved
    edges).  The design sine is the solution's own: :func:`solve_interface` solves on a
    layer designed for ``layer_sine`` (or the warm start's per-tip sines), and rebuilds
    the mesh (at most ``layer_adapt`` times) until the layer matches.  ``mesh_size``,
    ``tip_size_ratio`` and ``min_tip_segments`` alone define the mesh with
    ``tip_layer=False`` (the former unstructured mesh).

    Physical checks (docs/errata/pillars-interface.md, I4): a pinned graph exists while the
    contact-line slope stays below vertical on every tip edge.  A solution whose largest
    contact-line ``|sin phi|`` reaches ``max_contact_sine`` (0.9999, phi = 89.2 deg: the
    steepest surface the tip layers are built to resolve; the design sine is capped
    there) raises :class:`NoPinnedSurfaceError`, naming the tip; so does a pressure beyond
    the force-balance bound ``|p| |A| < 2 pi rho N`` (necessary for any pinned graph).  The
    limit volume itself, extrapolated to phi = 90 deg with an error estimate, is
    :func:`existence_limit`'s.  A Newton failure whose last converged state is beyond
    ``near_limit_sine`` or ``near_limit_pull`` is also reported as
    :class:`NoPinnedSurfaceError` (the branch ends there), otherwise as
    :class:`ConvergenceError`.

    Forces: ``force_method`` ``'domain'`` (default; converges ~h^2.7 with P2) or
    ``'contour'`` (the paper's contour integral; ~h^1).  Both are always returned.
    """

    mesh_size: float = 0.12
    tip_size_ratio: float = 0.2
    min_tip_segments: int = 12
    min_angle: float = 25.0
    element_order: int = 2
    quadrature_order: int | None = None
    newton_tol: float = 1e-10
    newton_max_iter: int = 25
    damping: float = 1.0
    min_step: float = 1.0 / 64.0
    reuse_factorization: bool = True
    ordering: str = "MMD_AT_PLUS_A"
    linear_solver: str = "auto"
    cg_tol: float = 1e-7
    cg_max_iter: int = 40
    cg_refactor_iter: int = 8
    chord_max_iter: int = 20
    chord_rate: float = 0.2
    continuation_steps: int = 1
    max_step_halvings: int = 8
    max_contact_sine: float = 0.9999
    near_limit_sine: float = 0.9
    near_limit_pull: float = 0.9
    force_method: str = "domain"
    tip_layer: bool = True
    ring_segments: int = 16
    layer_growth: float = 1.6
    layer_first: float = 0.4
    layer_sine: float = 0.9
    layer_adapt: int = 3

    @property
    def layer_max_sine(self) -> float:
        """The steepest contact-line slope the ring layer is designed for (the mesh caps
        the design sine here): ``max_contact_sine``."""
        return float(self.max_contact_sine)

    def __post_init__(self):
        if self.element_order not in (1, 2):
            raise ValueError("element_order must be 1 or 2")
        if self.force_method not in ("contour", "domain"):
            raise ValueError("force_method must be 'contour' or 'domain'")
        if not 0.0 < self.damping <= 1.0:
            raise ValueError("damping must lie in (0, 1]")
        if not (self.mesh_size > 0 and self.tip_size_ratio > 0):
            raise ValueError("mesh sizes must be positive")
        if int(self.min_tip_segments) < 8:
            # a "circle" of 4 segments is a square with 64 % of the disc's area (P1), and
            # Triangle fails outright below 3: the tips would not be tips any more
            raise ValueError(f"min_tip_segments must be >= 8 (got {self.min_tip_segments}): with "
                             "fewer segments the tip circle is not resolved (P1 hole area off by "
                             "more than 10 %)")
        if not 0.0 <= self.min_angle <= 34.0:
            # Triangle's quality refinement usually does not terminate above ~34 deg
            raise ValueError(f"min_angle must lie in [0, 34] degrees (got {self.min_angle}): "
                             "Triangle's refinement does not terminate for larger bounds")
        if self.linear_solver not in LINEAR_SOLVERS:
            raise ValueError(f"linear_solver must be one of {', '.join(LINEAR_SOLVERS)} "
                             f"(got {self.linear_solver!r})")
        if not self.newton_tol > 0 or int(self.newton_max_iter) < 1:
            raise ValueError("newton_tol must be positive and newton_max_iter >= 1")

    def refined(self, factor: float) -> "InterfaceSolverSettings":
        """Same settings with all mesh lengths divided by ``factor``."""
        return replace(self, mesh_size=self.mesh_size / factor,
                       min_tip_segments=int(np.ceil(self.min_tip_segments * factor)),
                       ring_segments=8 * int(np.ceil(self.ring_segments * factor / 8)),
                       layer_growth=1.0 + (self.layer_growth - 1.0) / factor,
                       layer_first=self.layer_first / factor)


#: Triangle's quality bound of the ``default`` preset's bulk mesh (and of ``accurate`` and
#: ``reference``, refined from it): 30 deg instead of the class default 25 deg.  On the
#: displaced 2x2 probe of benchmarks/bench_interface.py (V/V_flat 0.95, one tip moved 0.05 D)
#: and three other displacements (tips 0 and 3, angles 0.2, 1.1, 2.5 rad) the tip-force error
#: against ``reference`` refined 1.5x is 2.3-3.9e-4 with 30 deg (3830 dofs) against 5.6-6.3e-4
#: with 25 deg (3625 dofs); ``mesh_size=0.1`` at 25 deg gives 2.4-3.9e-4 with 4500 dofs.
_DEFAULT_MIN_ANGLE = 30.0

#: Accuracy presets (errors measured in benchmarks/bench_interface.py).
PRESETS: dict[str, InterfaceSolverSettings] = {
    "fast": InterfaceSolverSettings(mesh_size=0.2, ring_segments=8, layer_growth=2.0,
                                    layer_first=0.6, min_angle=25.0, element_order=2,
                                    newton_tol=1e-8),
    "default": InterfaceSolverSettings(min_angle=_DEFAULT_MIN_ANGLE),
    "accurate": InterfaceSolverSettings(min_angle=_DEFAULT_MIN_ANGLE).refined(1.5),
    "reference": InterfaceSolverSettings(newton_tol=1e-12,
                                         min_angle=_DEFAULT_MIN_ANGLE).refined(3.0),
}


def flat_volume(array: PillarArray) -> float:
    """Liquid volume with all pillars vertical and a flat surface at ``z = ell``:
    ``V_flat = ell * (nx ny - N pi rho^2)`` (spacing^3)."""
    return float(array.pillar_length * array.domain_area)


def pressure_bound(array: PillarArray, domain_area: float | None = None) -> float:
    """Force-balance bound on the pressure: integrating (2Dinterface) over ``A`` gives
    ``p |A| = sum_i oint sin(phi_i) ds`` (walls carry no flux), so a graph pinned on the
    tips needs ``|p| < 2 pi rho N / |A|``."""
    area = array.domain_area if domain_area is None else domain_area
    return 2.0 * np.pi * array.tip_radius * array.n_pillars / area


# ----------------------------------------------------------------------------------------
# solution object


@dataclass
class InterfaceSolution:
    """Converged liquid surface (dimensionless, see module docstring).

    ``S`` holds the finite-element dofs on ``basis`` (a property: scikit-fem's basis is
    built on first use after a moved-mesh re-solve); ``forces[i]`` is the horizontal
    force of the surface on tip ``i``; ``forces_contour`` / ``forces_domain`` are the two
    evaluations; ``contact_sine`` the largest ``|sin phi|`` on any contact line;
    ``pull_fraction = |p| |A| / (2 pi rho N)`` (must stay < 1).
    """

    mesh: skfem.Mesh
    S: np.ndarray
    pressure: float
    area: float
    volume: float
    forces: np.ndarray
    forces_contour: np.ndarray
    forces_domain: np.ndarray
    newton_iterations: int
    dofs: int
    contact_sine: float
    pull_fraction: float
    array: PillarArray
    tip_positions: np.ndarray
    tip_heights: np.ndarray
    settings: InterfaceSolverSettings
    _disc: _Discretisation = field(repr=False, default=None)
    #: largest contact-line |sin phi| on each tip, shape (n,) (None on old pickles)
    tip_contact_sine: np.ndarray | None = None
    #: chord steps of a warm solve (Newton steps with the kept factor of an earlier
    #: Jacobian: no assembly, one solve each; not counted in ``newton_iterations``)
    chord_steps: int = 0

    @property
    def doflocs(self) -> np.ndarray:
        """Positions of the dofs of ``S``, shape (2, dofs) (without building :attr:`basis`,
        which costs more than a warm solve's chord steps on a moved mesh)."""
        return self._disc.doflocs

    @property
    def basis(self) -> skfem.CellBasis:
        """scikit-fem's basis of ``S`` (built on first use when the mesh was moved)."""
        return self._disc.basis

    def evaluate(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Surface height at points (NaN inside the tips / outside the mesh)."""
        pts = np.vstack([np.ravel(x), np.ravel(y)])
        v, _ = self._disc.evaluate(self.S, pts)
        return v.reshape(np.shape(x))

    def sample_grid(self, nx_pts: int, ny_pts: int):
        """Regular-grid samples for plotting: returns ``(x, y, S)`` with ``x`` of length
        ``nx_pts`` over ``[0, nx]``, ``y`` of length ``ny_pts``, ``S`` of shape
        ``(ny_pts, nx_pts)``, NaN inside the tip discs."""
        a = self.array
        x = np.linspace(0.0, a.nx, nx_pts)
        y = np.linspace(0.0, a.ny, ny_pts)
        Xg, Yg = np.meshgrid(x, y, indexing="xy")
        Z = self.evaluate(Xg, Yg)
        c = pillar_bases(a) + self.tip_positions
        for k in range(len(c)):
            Z[(Xg - c[k, 0]) ** 2 + (Yg - c[k, 1]) ** 2 < a.tip_radius ** 2] = np.nan
        return x, y, Z


def solve_interface(array: PillarArray, tip_positions, tip_heights, volume: float,
                    settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                    initial: InterfaceSolution | None = None,
                    mesh: skfem.Mesh | None = None,
                    check_limits: bool = True,
                    layer_sine=None) -> InterfaceSolution:
    """Solve the pinned constant-mean-curvature surface at prescribed liquid volume.

    Parameters
    ----------
    array:
        Geometry (:class:`PillarArray`).
    tip_positions:
        Tip displacements ``X_i`` from the bases, shape ``(N, 2)`` (spacings).
    tip_heights:
        Tip elevations ``h_i``, shape ``(N,)`` (spacings); vertical pillars: ``ell``.
    volume:
        Liquid volume ``V`` of Eq. (2DliquidVol) (spacing^3); see :func:`flat_volume`.
    settings:
        :class:`InterfaceSolverSettings` (or an entry of :data:`PRESETS`).
    initial:
        A previous solution to warm start from.  With ``mesh=None`` its mesh is moved with the
        tips when they moved little (at most :data:`FOLLOW_FRACTION` of their rigid zone), the
        mesh is still near where it was built with the circle segments the gaps need
        (:func:`elastocap.pillars.mesh.moved_mesh_fits`) and
        its tip layers still fit: dofs and the Jacobian's LU are then reused; otherwise a
        new mesh is built and the previous surface interpolated onto it.
    mesh:
        Optional pre-built mesh (e.g. from :func:`elastocap.pillars.mesh.moved_mesh`); its tips
        must match ``tip_positions``.
    check_limits:
        Apply the physical checks of :class:`InterfaceSolverSettings` (raise
        :class:`NoPinnedSurfaceError`).  Disable only to explore the limit itself.
    layer_sine:
        Design contact sine of the graded ring layer at each tip (a number or one per tip),
        when the mesh is built here (``mesh=None``, ``settings.tip_layer``).  ``None``:
        the per-tip contact sines of ``initial`` if given, else ``settings.layer_sine``;
        the mesh is then rebuilt (up to ``settings.layer_adapt`` times, warm-started) until
        its layer matches the steepness of the solution (design width within a factor
        1.3 finer .. 2 coarser than the solution's).  An explicit ``layer_sine`` fixes the
        mesh (no adaptation).
    """
    n = array.n_pillars
    X = np.asarray(tip_positions, dtype=float).reshape(n, 2)
    h = np.asarray(tip_heights, dtype=float).reshape(-1)
    if h.size == 1:
        h = np.full(n, float(h[0]))
    if h.size != n:
        raise ValueError(f"expected {n} tip heights")
    if np.any(h <= 0):
        raise PhysicalLimitError("tip elevations must be positive")
    layered = bool(getattr(settings, "tip_layer", False))
    adapt = mesh is None and layered and layer_sine is None
    followed = _follow_tips(array, X, settings, initial) if adapt and initial is not None else None
    design = layer_sine
    if adapt and initial is not None and getattr(initial, "tip_contact_sine", None) is not None \
            and len(initial.tip_contact_sine) == n:
        design = _layer_design(settings, initial.tip_contact_sine, n)
    passes = int(settings.layer_adapt) if adapt else 0
    total_it = total_chord = 0
    for pass_ in range(passes + 1):
        if mesh is not None:
            m = mesh
        elif pass_ == 0 and followed is not None:
            m = followed
        elif layered:
            m = make_mesh(array, X, settings, contact_sine=design if layer_sine is not None
                          else _layer_design(settings, design, n))
        else:
            m = None
        try:
            disc, S, p, it = _solve_on(array, X, h, volume, settings, initial, m, check_limits)
        except (NoPinnedSurfaceError, ConvergenceError) as err:
            # near a limit the first layer may be far too coarse for the surface (a cold
            # start designed for layer_sine): retry on steeper designs before giving up --
            # unless the verdict is conclusive (the failing tip is on its steepest design
            # already: steeper layers elsewhere cannot pin it; interface_newton._verdict)
            cur = _layer_design(settings, design, n)
            if not adapt or pass_ == passes or np.all(cur >= 0.999 * settings.max_contact_sine) \
                    or getattr(err, "conclusive", False):
                raise
            design = np.maximum(cur, 1.0 - 0.1 * (1.0 - cur))  # 1 - sin shrinks tenfold
            followed = None
            continue
        total_it += it
        total_chord += disc.chord_steps
        if pass_ == passes or layer_fits(settings, disc.mesh, _tip_sines(disc, S)):
            break
        design = _tip_sines(disc, S)
        initial = _solution(disc, S, p, h, X, array, settings, total_it, total_chord)
    return _solution(disc, S, p, h, X, array, settings, total_it, total_chord)


#: a warm start's mesh is moved with the tips (same topology: dofs and LU reused) while
#: no tip moves farther than this fraction of its rigid zone (the cutoff's inner radius
#: minus the tip radius); beyond, the mesh is rebuilt
FOLLOW_FRACTION = 0.5


def _follow_tips(array, X, settings, initial):
    """The warm start's mesh moved with the tips (:func:`elastocap.pillars.mesh.moved_mesh`)
    when the move is small, the mesh is still close to where it was built and has the circle
    segments the tips' gaps need (:func:`elastocap.pillars.mesh.moved_mesh_fits`), and its tip
    layers still fit the surface, else ``None``."""
    if not getattr(settings, "tip_layer", False) or initial.settings != settings \
            or getattr(initial, "tip_contact_sine", None) is None \
            or len(initial.tip_positions) != len(X):
        return None
    if not layer_fits(settings, initial.mesh, initial.tip_contact_sine):
        return None
    # the moves add up: a mesh moved step after step drifts from where it was built (and keeps
    # the circle segments of a wider gap); past moved_mesh_fits' bounds it is rebuilt
    if not moved_mesh_fits(array, initial.mesh, pillar_bases(array) + X, settings):
        return None
    c0 = pillar_bases(array) + initial.tip_positions
    dX = X - initial.tip_positions
    if not np.any(dX):
        return initial.mesh
    inner, _ = cutoff_radii(array, c0)
    if np.any(np.linalg.norm(dX, axis=1) > FOLLOW_FRACTION * (inner - array.tip_radius)):
        return None
    try:
        check_tip_positions(array, X, 0.0)
    except PhysicalLimitError:
        return None
    return moved_mesh(initial.mesh, array, c0, dX)


def _layer_design(settings, sines, n):
    """Design contact sine per tip: the given sines, at least ``settings.layer_sine``
    (so that the mesh does not change with the volume far from the limits), at most
    ``settings.max_contact_sine``."""
    s = settings.layer_sine if sines is None else np.asarray(sines, dtype=float)
    s = np.broadcast_to(np.abs(s), (n,))
    return np.clip(np.maximum(s, settings.layer_sine), 0.0, settings.max_contact_sine)


def layer_fits(settings, mesh, tip_sines) -> bool:
    """Whether the ring layers of ``mesh`` (built by :func:`make_mesh` with design sines
    ``mesh.layer_sine``) suit a surface with these per-tip contact sines: each tip's design
    width within a factor 1.3 finer .. 2 coarser than the width the sines call for
    (:func:`elastocap.pillars.mesh.layer_width`).  Meshes without ring layers fit always."""
    have_s = getattr(mesh, "layer_sine", None)
    if have_s is None:
        return True
    n = len(np.atleast_1d(tip_sines))
    want = layer_width(1.0, _layer_design(settings, tip_sines, n))
    have = layer_width(1.0, np.broadcast_to(have_s, (n,)))
    return bool(np.all((have * 1.3 >= want) & (have <= 2.0 * want)))


def _solve_on(array, X, h, volume, settings, initial, mesh, check_limits):
    """One solve on one mesh (``None``: built by :func:`make_mesh` from the settings)."""
    old = initial._disc if initial is not None else None
    reuse = None
    if (mesh is not None and old is not None and type(old.mesh) is type(mesh)
            and old.mesh.t.shape == mesh.t.shape and np.array_equal(old.mesh.t, mesh.t)
            and old.settings.element_order == settings.element_order
            and old.settings.quadrature_order == settings.quadrature_order):
        reuse = old  # moved mesh: same dofs, same sparsity
    disc = _Discretisation(array, X, settings, mesh=mesh, reuse=reuse)
    if initial is not None:
        S, p = _warm_start(disc, initial, h)
    else:
        S, p, _ = _initial_linear(disc, h, volume)
    S, p, total_it = _solve_core(disc, S, p, h, volume, settings, check_limits)
    return disc, S, p, total_it


def _solution(disc, S, p, h, X, array, settings, total_it, chord_steps=0) -> "InterfaceSolution":
    Fc = disc.contour_forces(S)
    Fd, area = disc.forces_and_area(S, p)
    smax, pull = _state_checks(disc, S, p, settings)
    return InterfaceSolution(
        mesh=disc.mesh, S=S, pressure=float(p),
        area=area, volume=disc.volume(S, h),
        forces=Fd if settings.force_method == "domain" else Fc,
        forces_contour=Fc, forces_domain=Fd, newton_iterations=total_it, dofs=disc.N,
        contact_sine=smax, pull_fraction=pull, array=array, tip_positions=X,
        tip_heights=h, settings=settings, _disc=disc, tip_contact_sine=_tip_sines(disc, S),
        chord_steps=int(chord_steps))



from .interface_existence import existence_limit  # noqa: E402  (uses solve_interface)
from .interface_jacobian import force_jacobian  # noqa: E402
