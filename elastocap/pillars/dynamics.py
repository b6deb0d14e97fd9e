r"""Overdamped dynamics of the pillar tips (Sec. III.B-C, Eq. 2ddynamics, Appendices D-E).

Equation and sign
-----------------
The paper prints :math:`c\,\dot{\vec X} + \vec F_b + \vec F_\sigma = 0` with
:math:`\vec F_\sigma = \oint_c \sigma\,\vec n\cos\varphi\,ds` and :math:`\vec n` the outward
normal of the tip circle.  That outward normal points *into the liquid surface*, so the
integral is the pull of the surface on the tip (:attr:`InterfaceSolution.forces`, which is
``-dA/dX`` at fixed volume: the surface pulls the tip where that lowers its area).  A pull
must drive the tip, so the balance is

.. math::  c\,\frac{d\vec X}{dt} = \vec F_\sigma(\vec X, V) - \vec F_b(\vec X)
           + \vec F_{\rm rep}(\vec X),

with :math:`\vec F_b = |F_b|\,\vec X/|\vec X|` the elastica's restoring force (it opposes
the displacement) and :math:`\vec F_{\rm rep}` the paper's short-range repulsion.  The
paper's ``+F_sigma`` is a sign slip (docs/errata/pillars-dynamics.md, D1): with it a
symmetric pair below ``V_flat`` would repel.  Energy route (independent check, tested):
at fixed ``V`` the gradient flow of ``E = sigma A + sum_i E_el(X_i)`` is
``c dX/dt = -dE/dX = F_sigma - F_b``.

Scales (all dimensionless): lengths by the spacing ``D``; forces by ``sigma D``; time by
``tau_m`` (Appendix D: ``c = tau_m k_p``, ``k_p = 3 EI/L^3`` the small-deflection pillar
spring).  Dividing by ``sigma D`` and writing ``t = tau_m tau``:

.. math::  k_b\,\frac{dx}{d\tau} = f_\sigma - f_b + f_{\rm rep},
           \qquad k_b = \frac{k_p}{\sigma} = \frac{3B}{\ell},

so a vertical pillar relaxes elastically at rate 1 per ``tau_m`` and the growth rate of an
instability is ``lambda/k_b`` with ``lambda`` the eigenvalue of the tip-force Jacobian of
:mod:`.stability`.

Repulsion: tips ``i``, ``j`` with gap ``g = |c_i - c_j| - 2 rho`` below the range
``g0 = repulsion_range * 2 rho`` (paper: 10 % of the diameter) push each other apart along
the line of centres with ``f = repulsion_strength * ((g0 - g)/g)^2`` (C^1 at ``g0``, diverges
at contact); the mirror image across each wall counts as a tip (symmetry walls).  In
addition the integrator rejects any step whose stages or result bring a gap below
``min_gap_fraction * g0`` -- tips never interpenetrate, whatever the step.

Volume path (Appendix E: ``tau_f << tau_m << tau_e``, so ``V`` is a slow parameter):
``V/V_flat = max(v_end, v_start - rate tau)`` (evaporation, ``rate`` in ``1/tau_m``) or
constant (``rate = 0``).  The kink is a step boundary.

Time stepping: Bogacki-Shampine 3(2), FSAL, error per step ``max_i |err_i| / (atol + rtol
|x_i|)`` over every tip coordinate, standard step-size controller; the interface at every
stage is warm-started from the latest solution and solved on the reference mesh moved with
the tips (:func:`elastocap.pillars.mesh.moved_mesh`) while every tip stays within
``remesh_fraction`` of its room (half the distance to the nearest tip or wall, minus the
radius) of where the mesh was built; beyond that the domain is remeshed at the current tips.

The step is also capped at ``stability_factor / lambda``, ``lambda`` the secant estimate
of the stiffest rate along the step, so that stiff modes decay instead of oscillating.
That estimate ``|k(X + d) - k(X)| / |d|`` (``d = dt k0 / 2``) is, for the linearised rate
``J d``, at most the spectral radius and equal to it only while ``d`` lies along the stiff
mode; once that mode has decayed ``d`` lies along the slow ones, the estimate falls to their
rates, the step grows past ``~2.5 / lambda_max`` and the stiff mode grows back (measured on
the hard-contact 4x4 at V_end: free-subspace rates from -18.2 to -0.04 per tau_m; the
estimate fell from 16 to ~8 before the step-size rejections).  The cap therefore uses the
largest recent estimate, ``lambda_mem = max(lambda, stability_memory * lambda_mem)`` per
accepted step.  Near contact the estimate is *not* inflated by the projection: within a step
every stage is projected on the same convex set (the contact set of the step's start), and
a projection on a convex set is non-expansive, so ``|k1 - k0| <= |f1 - f0|`` -- the
estimate is at most the free secant, and equals the free-subspace one ``|P J d|/|d|`` on an
unchanged active set.  The stiff mode is physical: the clustered tips next to their
existence limit (contact sine 0.995).  ``method = "ros2"`` (linearly implicit) removes the
cap, also with the hard contact.

A failed interface solve is not depinning.  A warm-started Newton solve that fails (from a
start that may be far: a stage of a rejected step, a capped iteration count) is retried by
continuation from the accepted state's converged surface in tips, heights and volume, then
from a cold start (:meth:`TipDynamics._retry`); only if both fail is the step shortened.  Tips
whose surface is near vertical stay on tip layers designed for the steepest contact line
(``steep_layer_sine``, :meth:`TipDynamics._mark_steep`).  A
step of ``depin_dt`` that still finds no surface triggers the existence check
(:meth:`TipDynamics.existence`, the physical criterion of
:func:`elastocap.pillars.interface_existence.existence_at`: continuation in the volume from
``V_flat`` at the trial tips to where the surface turns vertical at a tip edge, on two mesh
levels near the limit).

Stop reasons: ``steady`` (volume at its end value and every tip speed, instantaneous and
averaged over two steps, below ``steady_speed``, and the speeds of a fresh evaluation at
that state too: :meth:`TipDynamics.forget`), ``time_limit``, ``wall_limit``,
``depinned`` (the existence check shows that no pinned surface exists at the trial state:
its branch from ``V_flat`` ends above the trial volume with the surface vertical at a tip
edge, or ends below it by less than ``max(depin_margin, error + reach)``; the message names the
volume, the limit and the tips), ``interface_failure`` (the
solve kept failing down to ``dt_min`` although the existence check found a surface, or
could not decide), ``step_underflow``.
Nothing here does I/O.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np
import scipy.linalg

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError, PhysicalLimitError

from .interface import InterfaceSolution, InterfaceSolverSettings, flat_volume, solve_interface
from .mesh import PillarArray, make_mesh, moved_mesh, pillar_bases

__all__ = [
    "DynamicsSettings",
    "VolumePath",
    "TipDynamics",
    "DynamicsResult",
    "initial_tips",
    "repulsion_forces",
    "room",
    "tip_contact_sines",
    "height_lift",
    "integrate",
    "fd_jacobian",
    "jacobian_colours",
    "METHODS",
    "CONTACTS",
    "project_contacts",
    "free_subspace",
]

# Bogacki-Shampine 3(2) tableau (FSAL)
_BS_C = (0.0, 0.5, 0.75, 1.0)
_BS_B3 = np.array([2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0, 0.0])
_BS_B2 = np.array([7.0 / 24.0, 0.25, 1.0 / 3.0, 0.125])
#: ROS2 (Verwer, Spee, Blom, Hundsdorfer 1999): gamma = 1 + 1/sqrt(2)
_ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
METHODS = ("bs3", "ros2")
#: how tips in near-contact are kept apart (DynamicsSettings.contact)
CONTACTS = ("repulsion", "constraint")


@dataclass(frozen=True)
class DynamicsSettings:
    """Numerical and model settings of the tip dynamics (dimensionless).

    Attributes
    ----------
    atol, rtol : float
        Error tolerance per step on every tip coordinate: absolute (units of D) and relative.
    dt_initial, dt_max, dt_min : float
        First, largest and smallest step (units of tau_m).
    safety, grow_max, shrink_min : float
        Step controller: ``dt_new = dt * clip(safety * err^(-1/3), shrink_min, grow_max)``.
    steady_speed : float
        Steady state when every tip speed is below this (D per tau_m) and ``V`` has reached
        its end value.
    t_max : float
        Time limit (tau_m).
    repulsion_range : float
        Gap below which two tip discs repel, as a fraction of the tip diameter (paper 0.1).
    repulsion_strength : float
        Scale of the repulsion force (sigma D); the force is this at half the range.
    min_gap_fraction : float
        A step bringing any gap below this fraction of the repulsion range is rejected.
    remesh_fraction : float
        Largest tip move, as a fraction of the tip's room, before the domain is remeshed.
    depin_dt : float
        A step still failing for want of a pinned surface at this size (tau_m) ends the run
        with ``stop_reason = depinned``.
    depin_margin : float
        When the existence check finds a surface at the failing trial state but less than
        ``max(depin_margin, the limit's error + the solver's reach)`` (in ``V/V_flat``; reach: how far
        above the limit the surface meets the solver's contact-sine cap) above the existence limit
        at those tips, the run ends ``depinned`` too: it has reached the limit within the
        limit's own accuracy (errata I4: ~1e-3), and creeping towards it in ever smaller
        steps would only resolve the solver's reach, not physics.
    max_steps : int
        Cap on the number of attempted steps (accepted + rejected).
    stability_memory : float
        ``bs3``: the stability cap uses ``max(lambda, stability_memory * lambda_prev)``
        (module docstring: the secant estimate falls to the slow rates once the stiff mode has
        decayed); 0 gives the bare secant estimate.
    stability_factor : float
        The step is kept below ``stability_factor / lambda`` with ``lambda`` the secant
        estimate of the stiffest rate (1/tau_m) along the step (BS3's real stability limit
        is ~2.5); without it the step controller lets the stiff intra-cluster modes oscillate
        at the tolerance instead of decaying.
    wall_limit : float
        Stop with ``stop_reason = wall_limit`` after this many seconds of wall time (the state
        reached is returned like any other; infinite by default).
    solve_halvings, solve_newton_iter : int
        Caps on the interface solver's continuation-step halvings and Newton iterations per
        solve (a warm start converges in a few; a state without a surface must fail fast,
        the integrator shortens the step instead).
    method : str
        ``"bs3"``: explicit Bogacki-Shampine 3(2), three interface solves per step, the step
        capped by the stiffest rate.  ``"ros2"``: the linearly implicit two-stage Rosenbrock-W
        method ROS2 (Verwer et al. 1999; order 2 for *any* Jacobian approximation, L-stable
        with the exact one), two solves per step plus a finite-difference Jacobian refreshed
        now and then (:func:`fd_jacobian`); no stability cap, so the slow approach to the
        clusters takes steps set by accuracy alone.  With ``contact = "constraint"`` the W
        matrix is built on the held dynamics (:func:`free_subspace`).
    jacobian_max_age : int
        ``ros2``: accepted steps after which the Jacobian is recomputed.
    jacobian_move : float
        ``ros2``: recompute the Jacobian once a tip has moved this far (D) since it was built.
    jacobian_eps : float
        ``ros2``: finite-difference displacement of the Jacobian (D).
    height_predictor : bool
        Warm-start every solve from the latest surface lifted smoothly near each tip by that
        tip's height change (:meth:`TipDynamics.predict`); off: the latest surface as it is
        (the solver then puts the height change across the first tip-layer cell).
    contact : str
        ``"repulsion"``: the paper's short-range repulsion force below the range (stiff: the
        explicit step follows it, trial stages that cross the floor are rejected).
        ``"constraint"``: its hard-contact limit -- no repulsion force; every gap is kept at or
        above the range ``g0`` by projecting each stage's velocities
        (:func:`project_contacts`), so tips at ``g0`` moving inwards are held on the constraint
        and the step no longer follows the repulsion's stiffness (``bs3``, or ``ros2`` on the
        held dynamics of :func:`free_subspace`).  The archived
        ``F_rep`` is then the contact reaction ``k_b (v - v_free)``.
    mesh_refinements, refine_factor : int, float
        When a step of ``depin_dt`` still finds no surface, before the existence check is
        asked, the interface mesh is refined (every mesh size times ``refine_factor``,
        :meth:`TipDynamics.refine`), the accepted state re-solved on it and the step retried;
        at most ``mesh_refinements`` times per run (0: off).  Why: a coarse mesh has its own
        existence limit, above the converged one where tips cluster tightly (issue 13: the
        6x6's dynamics mesh lost its surface 5e-3 above the limit the existence check found),
        so a failure there is the mesh's, not depinning; the finer mesh then stays (each
        solve dearer).
    transport_hops : int
        Largest number of solves on moved meshes that carry the warm start along with the tips
        when the solver would otherwise interpolate it onto a new mesh
        (:meth:`TipDynamics._transport`); 0: off.
    steep_layer_sine : float
        A tip whose converged contact-line ``|sin phi|`` reaches this value (or the steepest tip
        of a solve rescued only on steep tip layers) keeps ring layers designed for the steepest
        contact line (``max_contact_sine``) in every later solve (sticky,
        :meth:`TipDynamics._mark_steep`), so that a warm solve next to the existence limit does
        not first fail on layers adapted to its start.  A rule on the surface's own slope,
        independent of the perturbation amplitude.  Why: the ros2 6x6 of issue 13 failed every
        stage solve on the adapted layers next to a tip at sine 0.9999 and was rescued on steep
        layers, several solves per stage (docs/pillars-dynamics.md).
    growth_limit : float
        ``ros2``: every step keeps ``gamma dt lambda_+ <= growth_limit``, ``lambda_+`` the largest
        positive real part of the eigenvalues of the step's W Jacobian (``J``, or ``J_held`` with
        the hard contact), before any stage is solved; a proposed step cut by it is counted in
        ``rejections["growth"]`` (no evaluation spent, not in ``rejected``).  Why: on a growing
        mode ROS2's stability function ``R(z) = (1 + (1 - 2 gamma) z) / (1 - gamma z)^2``
        (its ``z^2`` coefficient ``gamma^2 - 2 gamma + 1/2`` vanishes) falls to 0 at ``gamma z =
        1/sqrt 2``, has its pole at ``gamma z = 1`` and flips sign beyond: the collapse mode is
        then damped, amplified without bound or reversed.  At ``gamma z = 0.5`` it is
        ``R = 1.17`` against ``exp(z) = 1.34``.  The 14x14 of issue 13 spent its dearest rejected
        evaluations (~100 s CPU) on stages at ``gamma dt lambda_max = 1.02`` (stage move 0.28 D
        against ``dt |f0|`` = 0.011 D) and 10.7 (0.82 D) (docs/pillars.md, pwarm).
    stage_room_fraction : float
        ``ros2``: a step whose first stage ``dt k1`` moves a tip by more than this fraction of its
        room (:func:`room`) *and* is longer than the explicit move (``|k1| > |f0|``, which
        ``W^-1`` allows only through growing modes) is rejected before the stage's interface
        solve and halved (``rejections["stage_move"]``).  A backstop of ``growth_limit`` for an
        aged Jacobian whose ``lambda_+`` is out of date.
    """

    atol: float = 1e-3
    rtol: float = 0.0
    dt_initial: float = 0.05
    dt_max: float = 2.0
    dt_min: float = 1e-7
    safety: float = 0.9
    grow_max: float = 4.0
    shrink_min: float = 0.2
    steady_speed: float = 1e-4
    t_max: float = 200.0
    repulsion_range: float = 0.1
    repulsion_strength: float = 0.05
    min_gap_fraction: float = 0.2
    remesh_fraction: float = 0.15
    depin_dt: float = 1e-3
    depin_margin: float = 2e-3
    max_steps: int = 20000
    stability_factor: float = 2.0
    stability_memory: float = 0.85
    wall_limit: float = math.inf
    solve_halvings: int = 2
    solve_newton_iter: int = 15
    method: str = "bs3"
    jacobian_max_age: int = 10
    jacobian_move: float = 0.05
    jacobian_eps: float = 1e-4
    height_predictor: bool = True
    transport_hops: int = 3
    steep_layer_sine: float = 0.99
    contact: str = "repulsion"
    mesh_refinements: int = 0
    refine_factor: float = 0.7
    growth_limit: float = 0.5
    stage_room_fraction: float = 0.5

    def __post_init__(self):
        if not (0.0 < self.growth_limit < 1.0 and self.stage_room_fraction > 0):
            raise ValueError("growth_limit must lie in (0, 1) (W = I - gamma dt J is singular at 1) "
                             "and stage_room_fraction must be positive")
        if not 0.0 < self.steep_layer_sine <= 1.0:
            raise ValueError("steep_layer_sine must lie in (0, 1] (1: only after a rescue on steep layers)")
        if not (self.mesh_refinements >= 0 and 0.0 < self.refine_factor < 1.0):
            raise ValueError("mesh_refinements >= 0 and 0 < refine_factor < 1 required")
        if self.contact not in CONTACTS:
            raise ValueError(f"contact must be one of {', '.join(CONTACTS)}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}")
        if not (self.jacobian_max_age >= 1 and self.jacobian_move > 0 and self.jacobian_eps > 0):
            raise ValueError("jacobian_max_age >= 1, jacobian_move > 0 and jacobian_eps > 0 required")
        if not (self.atol > 0 and self.rtol >= 0):
            raise ValueError("atol must be positive and rtol >= 0")
        if not 0 < self.dt_min <= self.dt_initial <= self.dt_max:
            raise ValueError("need 0 < dt_min <= dt_initial <= dt_max")
        if not 0 < self.repulsion_range < 1:
            raise ValueError("repulsion_range must lie in (0, 1) tip diameters")
        if not self.repulsion_strength > 0:
            raise ValueError("repulsion_strength must be positive")
        if not 0 < self.min_gap_fraction < 1:
            raise ValueError("min_gap_fraction must lie in (0, 1)")
        if not 0 < self.remesh_fraction < 0.6:
            raise ValueError("remesh_fraction must lie in (0, 0.6) (the moved mesh folds beyond ~0.6)")
        if not (self.steady_speed > 0 and self.t_max > 0):
            raise ValueError("steady_speed and t_max must be positive")
        if not 0.0 <= self.stability_memory < 1.0:
            raise ValueError("stability_memory must lie in [0, 1)")


@dataclass(frozen=True)
class VolumePath:
    """``V/V_flat`` against time: from ``v_start`` down at ``rate`` (1/tau_m) to ``v_end``,
    then constant; ``rate = 0`` (or ``v_start == v_end``) is a fixed-volume run at ``v_end``.

    With ``v_hold`` (``v_end <= v_hold <= v_start``, needs ``rate > 0``) the evaporation stops
    at ``v_hold`` for ``t_hold`` (tau_m) and then goes on at the same rate down to ``v_end``:
    a pause just below the critical volume lets the clusters form and relax before the
    volume falls further.  ``kinks``: the times at which dV/dt jumps (the integrator lands on
    each)."""

    v_start: float
    v_end: float
    rate: float = 0.0
    v_hold: Optional[float] = None
    t_hold: float = 0.0

    def __post_init__(self):
        if not (self.v_start > 0 and self.v_end > 0 and self.rate >= 0):
            raise ValueError("volumes must be positive and the evaporation rate >= 0")
        if self.rate > 0 and self.v_end > self.v_start:
            raise ValueError("evaporation lowers the volume: need v_end <= v_start")
        if self.v_hold is not None:
            if not self.rate > 0:
                raise ValueError("a hold on the evaporation path needs a positive rate")
            if not self.v_end <= self.v_hold <= self.v_start:
                raise ValueError("the hold volume must lie on the path: need v_end <= v_hold <= v_start")
            if not (np.isfinite(self.t_hold) and self.t_hold >= 0):
                raise ValueError("the hold time must be finite and >= 0")

    @property
    def t_hold_start(self) -> float:
        """Time at which the volume reaches ``v_hold`` (``t_end`` without a hold)."""
        if self.v_hold is None:
            return self.t_end
        return (self.v_start - self.v_hold) / self.rate

    @property
    def t_end(self) -> float:
        """Time at which ``v_end`` is reached (0 for fixed volume)."""
        if self.rate == 0.0 or self.v_start == self.v_end:
            return 0.0
        held = self.t_hold if self.v_hold is not None else 0.0
        return (self.v_start - self.v_end) / self.rate + held

    @property
    def kinks(self) -> tuple:
        """Times at which dV/dt jumps, in order (none for fixed volume)."""
        if self.t_end == 0.0:
            return ()
        if self.v_hold is None:
            return (self.t_end,)
        return tuple(sorted({self.t_hold_start, self.t_hold_start + self.t_hold, self.t_end}))

    def __call__(self, t: float) -> float:
        if self.t_end == 0.0:
            return float(self.v_end)
        if self.v_hold is not None:
            t1 = self.t_hold_start
            if t <= t1:
                return float(self.v_start - self.rate * t)
            if t <= t1 + self.t_hold:
                return float(self.v_hold)
            return float(max(self.v_end, self.v_hold - self.rate * (t - t1 - self.t_hold)))
        return float(max(self.v_end, self.v_start - self.rate * t))


# ----------------------------------------------------------------------------------------------
# geometry helpers (vectorised over pillars)
# ----------------------------------------------------------------------------------------------
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(n, 1)
    return i, j


def _wall_distances(array: PillarArray, c: np.ndarray) -> np.ndarray:
    """Distance of every tip centre to each wall, (N, 4): x = 0, x = nx, y = 0, y = ny."""
    return np.column_stack([c[:, 0], array.nx - c[:, 0], c[:, 1], array.ny - c[:, 1]])


def room(array: PillarArray, centres: np.ndarray) -> np.ndarray:
    """Room of every tip: min(half the distance to the nearest tip, distance to a wall) minus
    the radius (units of D); the support of :func:`elastocap.pillars.mesh.tip_cutoff`."""
    c = np.asarray(centres, float)
    d_wall = np.min(_wall_distances(array, c), axis=1)
    if len(c) > 1:
        d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
        np.fill_diagonal(d, np.inf)
        d_tip = 0.5 * d.min(axis=1)
    else:
        d_tip = np.full(len(c), np.inf)
    return np.minimum(d_tip, d_wall) - array.tip_radius


def gaps(array: PillarArray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(smallest tip-tip gap of every tip, smallest tip-wall-image gap of every tip) in D."""
    c = np.asarray(centres, float)
    rho = array.tip_radius
    d_wall = np.min(_wall_distances(array, c), axis=1)
    wall_gap = 2.0 * (d_wall - rho)
    if len(c) > 1:
        d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
        np.fill_diagonal(d, np.inf)
        tip_gap = d.min(axis=1) - 2 * rho
    else:
        tip_gap = np.full(len(c), np.inf)
    return tip_gap, wall_gap


def repulsion_forces(array: PillarArray, centres: np.ndarray, g0: float, strength: float
                     ) -> tuple[np.ndarray, float]:
    """Short-range repulsion on every tip, shape (N, 2) in sigma D, and its largest stiffness
    ``|df/dg|`` (sigma; for the explicit stability bound).

    ``f(g) = strength ((g0 - g)/g)^2`` for ``0 < g < g0`` along the line of centres, tip-tip
    and tip-mirror image across each wall (gap ``2 (d_wall - rho)``)."""
    c = np.asarray(centres, float)
    n = len(c)
    rho = array.tip_radius
    F = np.zeros((n, 2))
    kmax = 0.0

    def mag(g):
        g = np.maximum(g, 1e-300)
        r = np.clip((g0 - g) / g, 0.0, None)
        return strength * r * r, strength * 2.0 * r * g0 / (g * g)

    if n > 1:
        i, j = _pairs(n)
        dv = c[i] - c[j]
        d = np.linalg.norm(dv, axis=1)
        g = d - 2 * rho
        near = g < g0
        if np.any(near):
            f, k = mag(g[near])
            u = dv[near] / d[near, None]
            np.add.at(F, i[near], f[:, None] * u)
            np.add.at(F, j[near], -f[:, None] * u)
            kmax = max(kmax, float(np.max(k)))
    # walls: image at distance 2 d_wall, the tip pushed away from the wall
    for axis, lo, hi in ((0, 0.0, float(array.nx)), (1, 0.0, float(array.ny))):
        for wall, sgn in ((lo, 1.0), (hi, -1.0)):
            g = 2.0 * (sgn * (c[:, axis] - wall) - rho)
            near = g < g0
            if np.any(near):
                f, k = mag(g[near])
                F[near, axis] += sgn * f
                kmax = max(kmax, float(np.max(k)))
    return F, kmax


def _contact_rows(array: PillarArray, centres: np.ndarray, g_c: float, pairs: np.ndarray, walls: np.ndarray):
    """Rows of the contact constraints ``A v >= -(g - g_c)^+ / dt`` (see :func:`project_contacts`).

    ``pairs`` (m, 2) tip indices: row ``n_ij . (v_i - v_j)`` (the rate of their gap, ``n_ij``
    the unit vector from ``j`` to ``i``); ``walls`` (k, 2) rows (tip, wall) with wall 0..3 =
    x = 0, x = nx, y = 0, y = ny: row ``+-2 v_i . e`` (the gap to the mirror image closes at twice
    the normal speed).  Returns (A (m + k, 2N), gap excess ``g - g_c`` (m + k,))."""
    c = np.asarray(centres, float)
    n = len(c)
    rho = array.tip_radius
    m, k = len(pairs), len(walls)
    A = np.zeros((m + k, 2 * n))
    exc = np.zeros(m + k)
    if m:
        i, j = pairs[:, 0], pairs[:, 1]
        dv = c[i] - c[j]
        d = np.linalg.norm(dv, axis=1)
        u = dv / d[:, None]
        r = np.arange(m)
        A[r, 2 * i], A[r, 2 * i + 1] = u[:, 0], u[:, 1]
        A[r, 2 * j], A[r, 2 * j + 1] = -u[:, 0], -u[:, 1]
        exc[:m] = d - 2 * rho - g_c
    if k:
        i, w = walls[:, 0], walls[:, 1]
        axis = np.where(w < 2, 0, 1)
        sgn = np.where(w % 2 == 0, 1.0, -1.0)
        pos = np.where(w % 2 == 0, 0.0, np.where(axis == 0, float(array.nx), float(array.ny)))
        A[m + np.arange(k), 2 * i + axis] = 2.0 * sgn
        exc[m:] = 2.0 * (sgn * (c[i, axis] - pos) - rho) - g_c
    return A, exc


def _wall_gaps(array: PillarArray, c: np.ndarray) -> np.ndarray:
    """Gap of every tip to its mirror image across each wall, (N, 4): x = 0, x = nx, y = 0, y = ny."""
    rho = array.tip_radius
    return 2.0 * (_wall_distances(array, c) - rho)


def project_contacts(array: PillarArray, centres: np.ndarray, v_free: np.ndarray, dt: float, g_c: float
                     ) -> tuple[np.ndarray, int]:
    r"""Tip velocities of a step of length ``dt`` from ``centres`` that keep every gap at or above
    ``g_c`` (tip-tip and tip-mirror image across each wall): the Euclidean projection of the
    free velocities ``v_free`` (N, 2) on

    .. math::  \{v :\; n_{ij}\cdot(v_i - v_j) \ge -(g_{ij} - g_c)^+/\Delta t \ \forall i<j,
               \;\; \pm 2\,v_i\cdot e \ge -(g_{iw} - g_c)^+/\Delta t\ \forall i, w\}.

    Why this set: a straight move ``c_i -> c_i + dt v_i`` changes the centre distance to
    ``|d + dt w| >= n.(d + dt w) = |d| + dt n.w`` (``d = c_i - c_j``, ``n = d/|d|``, ``w = v_i -
    v_j``), so ``n.w >= -(g - g_c)/dt`` guarantees a gap ``>= g_c`` at the end of the move, whatever
    ``dt``; a combination ``sum_s b_s v_s`` of velocities each in the set, ``b_s >= 0``,
    ``sum b_s <= 1`` (every stage and the solution of Bogacki-Shampine), stays in it (the set is
    convex and contains 0).  Tips at contact (``g = g_c``) moving towards each other are held on
    the constraint and slide along it; tips apart are slowed just enough to arrive at ``g_c`` at
    the end of the step.  With equal drag on every tip, the projection is the overdamped motion
    under the contact reactions ``k_b (v - v_free) = A^T lambda``, ``lambda >= 0``, complementary
    to the constraints (the hard-contact limit of the repulsion, as the lamellae's contact set).

    Computed as a least-distance program (Lawson & Hanson 1974, Ch. 23: ``min |x|`` s.t.
    ``G x >= h`` by one NNLS) on the candidate constraints only: pairs / walls whose gap excess
    is below ``2 dt max|v|`` (a projection on a convex set containing 0 shortens the velocity
    vector, so no other constraint can be reached); the set is grown until no candidate is
    violated.  Returns (v (N, 2), number of active constraints)."""
    import scipy.optimize
    from scipy.spatial import cKDTree

    c = np.asarray(centres, float)
    vf = np.asarray(v_free, float).reshape(-1, 2)
    n = len(c)
    rho = array.tip_radius
    dt = float(dt)
    vmax = float(np.linalg.norm(vf))  # |v| <= |v_free| for every projection below
    reach = 2.0 * dt * vmax
    if n > 1:
        pairs = np.asarray(sorted(cKDTree(c).query_pairs(2 * rho + g_c + reach)), int).reshape(-1, 2)
    else:
        pairs = np.zeros((0, 2), int)
    wg = _wall_gaps(array, c) - g_c
    walls = np.argwhere(wg < reach).astype(int).reshape(-1, 2)
    if not len(pairs) and not len(walls):
        return vf.copy(), 0
    A, exc = _contact_rows(array, c, g_c, pairs, walls)
    b = -np.maximum(exc, 0.0) / dt
    x = vf.reshape(-1)
    viol = A @ x < b
    if not np.any(viol):
        return vf.copy(), 0
    act = viol.copy()
    for _ in range(len(b) + 1):
        G, h = A[act], b[act] - A[act] @ x
        # LDP: min |y| s.t. G y >= h  <=>  NNLS  min |E u - f|, E = [G^T; h^T], f = e_{n+1}
        E = np.vstack([G.T, h[None, :]])
        f = np.zeros(E.shape[0])
        f[-1] = 1.0
        u, _ = scipy.optimize.nnls(E, f, maxiter=50 * E.shape[1] + 100)
        r = E @ u - f
        if not r[-1] < -1e-14:
            raise ValueError("project_contacts: infeasible contact constraints")  # 0 is feasible: cannot happen
        y = -r[:-1] / r[-1]
        v = x + y
        more = (A @ v < b - 1e-12 * (1.0 + np.abs(b))) & ~act
        if not np.any(more):
            return v.reshape(-1, 2), int(np.count_nonzero(u > 0))
        act |= more
    raise ValueError("project_contacts: active set did not settle")


def free_subspace(array: PillarArray, centres: np.ndarray, v_free: np.ndarray, g_c: float,
                  J: Optional[np.ndarray] = None, tol: float = 1e-3):
    r"""Orthogonal projector ``P`` (2N x 2N) on the velocities that keep every contact *at* the
    range: the null space of the rows ``a`` of :func:`_contact_rows` whose gap excess is below
    ``tol g_c`` and that the free velocity closes (``a . v_free < 0``): the tips held in contact.

    Why (method ``ros2`` with ``contact = "constraint"``): on a fixed active set the held
    dynamics is ``dX/dt = P f(X)`` (the contact reactions remove the normal components, the
    tips slide along the contacts), whose Jacobian is ``P J P`` on ``range(P)``; a Rosenbrock-W
    step with ``W = I - gamma dt P J P`` maps ``range(P)`` into itself (``W x = y``, ``y`` in
    ``range(P)`` gives ``(I-P) x = (I-P) y = 0``), so it is the method applied to the held
    dynamics, and its stability is that of ``P J P`` -- the stiff modes of clustered tips near
    their existence limit (rates ~18 / tau_m on the 4x4) -- not the explicit bound
    ``dt <~ 2.5 / lambda``.  The active set is frozen within a step (taken at its start); a
    contact that forms within the step is caught by the projection of the stage velocities
    (:func:`project_contacts`).

    With ``J`` (the Jacobian of the free rate, 2N x 2N) returns ``(P, J_held)``, the Jacobian of
    the held rate ``v(X) = f(X) + A(X)^T mu(X)``, ``mu = -(A A^T)^{-1} A f >= 0`` the reactions
    (per unit drag) of the contacts: ``dv = P J dX + P (dA^T) mu`` on ``range(P)`` (the term
    ``A^T dmu`` lies in ``range(A^T)``, which ``P`` removes).  A pair row ``a = (n, -n)``,
    ``n = (c_i - c_j)/r``, turns with the pair: ``dn = Q (dc_i - dc_j) / r``, ``Q = I - n n^T``,
    so ``(dA^T) mu`` adds ``(mu_a / r) [[Q, -Q], [-Q, Q]]`` on tips (i, j) (wall rows are constant).
    Why it matters: a central pull ``f_i = F (c_j - c_i)/r`` has ``J = (F/r) [[-Q, Q], [Q, -Q]]``,
    an apparent stiffness (or instability) of the pair rotating in contact, cancelled exactly by
    the curvature term (``mu = F``): held in contact, a central pull does not turn the pair.
    Without it ``W`` is wrong by ``gamma dt F/r`` and the linearly implicit step turns the pair."""
    c = np.asarray(centres, float)
    n = len(c)
    from scipy.spatial import cKDTree

    rho = array.tip_radius
    lim = tol * g_c
    pairs = (np.asarray(sorted(cKDTree(c).query_pairs(2 * rho + g_c + lim)), int).reshape(-1, 2)
             if n > 1 else np.zeros((0, 2), int))
    walls = np.argwhere(_wall_gaps(array, c) - g_c < lim).astype(int).reshape(-1, 2)
    P = np.eye(2 * n)
    if not len(pairs) and not len(walls):
        return P if J is None else (P, np.asarray(J, float))
    A, exc = _contact_rows(array, c, g_c, pairs, walls)
    on = (exc < lim) & (A @ np.asarray(v_free, float).reshape(-1) < 0)
    if J is None:
        if not np.any(on):
            return P
        Aa = A[on]
        return P - Aa.T @ np.linalg.pinv(Aa @ Aa.T) @ Aa
    if not np.any(on):
        return P, np.asarray(J, float)
    Aa = A[on]
    G = np.linalg.pinv(Aa @ Aa.T)
    P = P - Aa.T @ G @ Aa
    mu = np.maximum(-(G @ (Aa @ np.asarray(v_free, float).reshape(-1))), 0.0)
    C = np.zeros((2 * n, 2 * n))
    npairs = int(np.count_nonzero(on[:len(pairs)]))
    for (i, j), m_ in zip(pairs[on[:len(pairs)]], mu[:npairs]):
        d = c[i] - c[j]
        r = np.linalg.norm(d)
        u = d / r
        Q = (m_ / r) * (np.eye(2) - np.outer(u, u))
        for p_, q_, sg in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
            C[2 * p_:2 * p_ + 2, 2 * q_:2 * q_ + 2] += sg * Q
    return P, P @ (np.asarray(J, float) + C) @ P


def height_lift(array: PillarArray, centres: np.ndarray, dh: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Smooth field equal to ``dh[i]`` on the edge of tip ``i`` and decaying to 0 at the edge of
    that tip's room (:func:`room`: half the distance to the nearest tip or wall), shape
    ``(M,)`` at points ``x`` (2, M): ``sum_i dh_i w((r_i - rho)/room_i)`` with the C^1 step
    ``w(s) = 1 - 3 s^2 + 2 s^3`` on ``[0, 1]`` (0 beyond).  The supports do not overlap (each
    lies within half the distance to the nearest tip), so the field is ``dh_i`` exactly on tip
    ``i``'s edge; its slope is at most ``1.5 |dh_i| / room_i``."""
    c = np.asarray(centres, float)
    x = np.asarray(x, float)
    rho = array.tip_radius
    R = np.maximum(room(array, c), 1e-12)
    # a point inside tip i's support is nearer to tip i than to any other tip
    from scipy.spatial import cKDTree

    r, i = cKDTree(c).query(x.T)
    s = np.clip((r - rho) / R[i], 0.0, 1.0)
    return np.asarray(dh, float)[i] * (1.0 - 3.0 * s * s + 2.0 * s ** 3)


def initial_tips(array: PillarArray, boundary_tilt: float, amplitude: float,
                 rng: np.random.Generator, perturb_boundary: bool = False) -> np.ndarray:
    """Initial tip displacements (N, 2) in D (Sec. III.C).

    Pillars of the row/column next to a wall lean inwards (away from that wall) by
    ``boundary_tilt`` (corner pillars along both axes); the other tips are displaced by
    independent uniform random numbers in ``[-amplitude, amplitude]`` per component (drawn
    for every pillar in a fixed order, so the same seed gives the same interior whatever the
    tilt); with ``perturb_boundary`` the boundary tips get their random part too."""
    b = pillar_bases(array)
    i = np.floor(b[:, 0]).astype(int)
    j = np.floor(b[:, 1]).astype(int)
    X = np.zeros((array.n_pillars, 2))
    rnd = rng.uniform(-1.0, 1.0, size=(array.n_pillars, 2)) * amplitude
    bx = np.where(i == 0, 1.0, 0.0) - np.where(i == array.nx - 1, 1.0, 0.0)
    by = np.where(j == 0, 1.0, 0.0) - np.where(j == array.ny - 1, 1.0, 0.0)
    boundary = (i == 0) | (i == array.nx - 1) | (j == 0) | (j == array.ny - 1)
    X[:, 0] = boundary_tilt * bx
    X[:, 1] = boundary_tilt * by
    add = ~boundary | bool(perturb_boundary)
    X[add] += rnd[add]
    return X


def tip_contact_sines(sol: InterfaceSolution) -> np.ndarray:
    """Largest contact-line slope ``|sin phi| = |grad S|/W`` on every tip circle, shape (N,).

    The interface solver reports it per tip (``InterfaceSolution.tip_contact_sine``, evaluated
    on its own, possibly curved, discretisation); older solutions without it are evaluated here
    with scikit-fem's public FacetBasis (one call per tip)."""
    import skfem

    if getattr(sol, "tip_contact_sine", None) is not None:
        return np.asarray(sol.tip_contact_sine, float)
    n = sol.array.n_pillars
    out = np.zeros(n)
    elem = sol.basis.elem
    for k in range(n):
        facets = np.asarray(sol.mesh.boundaries[f"tip{k}"])
        fb = skfem.FacetBasis(sol.mesh, elem, facets=facets, intorder=4)
        g = np.asarray(fb.interpolate(sol.S).grad)
        s2 = g[0] ** 2 + g[1] ** 2
        out[k] = float(np.max(np.sqrt(s2 / (1.0 + s2))))
    return out


# ----------------------------------------------------------------------------------------------
# right-hand side
# ----------------------------------------------------------------------------------------------
class _Depinned(Exception):
    """No surface found at a trial state (warm start, continuation and cold start all failed).

    Not yet a verdict: the integrator shortens the step, and only the existence check
    (:meth:`TipDynamics.existence`) turns it into ``stop_reason = depinned``."""

    def __init__(self, volume_fraction, err, X=None, h=None):
        super().__init__(str(err))
        self.volume_fraction = volume_fraction
        self.err = err
        self.X = X
        self.h = h


class _TooClose(Exception):
    pass


#: continuation retry of a failed warm solve: tips, heights and volume moved from the accepted
#: state to the trial state in this many equal steps
RETRY_SUBSTEPS = 2
#: continuation-step halvings allowed to each retry solve (the static default, 8, costs minutes
#: on a state without a surface; the existence check is the arbiter, not the retries)
RETRY_HALVINGS = 4
#: cold retry: continuation steps in the volume from the small-slope start
RETRY_COLD_STEPS = 4
#: volume step (V/V_flat) of the existence check's continuation from V_flat
EXISTENCE_STEP = 0.01
#: the existence check repeats its decision on a refined mesh (error estimate) when the limit it
#: found lies within this of the trial volume (V/V_flat)
EXISTENCE_REFINE_WITHIN = 0.01


@dataclass
class _Eval:
    t: float
    X: np.ndarray
    rate: np.ndarray  # dX/dtau, (N, 2)
    F_sigma: np.ndarray
    F_b: np.ndarray
    F_rep: np.ndarray
    h: np.ndarray
    v: float
    sol: InterfaceSolution
    k_rep: float
    #: contact="constraint", accepted states: the free rate (F_sigma - F_b)/k_b; ``rate`` is
    #: then the held (projected) velocity and ``F_rep`` the contact reaction
    free: Optional[np.ndarray] = None


class TipDynamics:
    """The right-hand side of the tip dynamics and its mesh / warm-start state.

    Parameters
    ----------
    array : PillarArray
    B : float
        ``EI/(L^2 sigma D)``: converts the elastica's forces (``EI/L^2``) to ``sigma D``.
    k_b : float
        Drag over ``sigma`` in units ``tau_m``: ``c/(sigma tau_m) = k_p/sigma = 3 B/ell``.
    interface : InterfaceSolverSettings
    settings : DynamicsSettings
    volume : VolumePath
    table : elastica table or None
    elastic : callable or None
        ``X -> (F_b, h)`` override (tests); default the elastica via
        :func:`elastocap.pillars.stability.elastic_forces_and_heights`.
    """

    def __init__(self, array: PillarArray, B: float, k_b: float, interface: InterfaceSolverSettings,
                 settings: DynamicsSettings, volume: VolumePath, table=None,
                 elastic: Optional[Callable] = None, retry_interface: Optional[InterfaceSolverSettings] = None):
        self.array, self.B, self.k_b = array, float(B), float(k_b)
        self.interface_full = interface
        # a warm-started solve from the neighbouring state converges in 2-3 Newton steps; a
        # state without a pinned surface must fail fast (the static defaults halve the
        # continuation step 8 times, minutes on 14x14) -- the integrator halves dt instead
        interface = replace(interface, max_step_halvings=min(interface.max_step_halvings, settings.solve_halvings),
                            newton_max_iter=min(interface.newton_max_iter, settings.solve_newton_iter))
        self.interface, self.settings, self.volume = interface, settings, volume
        self.table = table
        self.elastic = elastic
        self.bases = pillar_bases(array)
        self.Vflat = flat_volume(array)
        self.g0 = settings.repulsion_range * 2.0 * array.tip_radius
        self.ref_X: Optional[np.ndarray] = None
        self.ref_mesh = None
        self.ref_room: Optional[np.ndarray] = None
        self.last: Optional[InterfaceSolution] = None
        self.evaluations = 0
        self.remeshes = 0
        self.newton_iterations = 0
        self.mesh_failures = 0  #: solves that failed in the mesh mapping (remeshed or step rejected)
        self.solve_seconds = 0.0  #: wall time spent in solve_interface (the profile's share)
        #: the interface settings of the retries and of the existence check: the static
        #: solver's own caps (a retry must not fail for want of Newton iterations)
        self.retry_interface = retry_interface if retry_interface is not None else replace(
            self.interface_full, max_step_halvings=min(self.interface_full.max_step_halvings, RETRY_HALVINGS))
        #: the accepted state's solution (set by :func:`integrate`): the anchor of the
        #: continuation retry (``last`` may be a stage of a rejected step far away)
        self.anchor: Optional[InterfaceSolution] = None
        self.rescue = True  #: retry failed warm solves (off inside the finite-difference Jacobian)
        self.solves = 0  #: every solve_interface call, retries and existence checks excluded
        self.retry_solves = 0  #: solve_interface calls of the retries
        self.retries = 0  #: evaluations whose warm solve failed and were retried
        self.rescued = {"continuation": 0, "cold": 0, "steep_layers": 0}  #: retries that found the surface, by kind
        self.unrescued = 0  #: evaluations that failed after every retry
        self.conclusive_failures = 0  #: failed warm solves not retried: a conclusive verdict (pwarm)
        self.existence_checks = 0  #: existence checks (each a continuation from V_flat, :meth:`existence`)
        self.mesh_origin: Optional[np.ndarray] = None  #: tips at which the current mesh was built
        self.transported = 0  #: evaluations whose warm start was carried with the tips (:meth:`_transport`)
        self.transport_solves = 0  #: extra solves of those transports
        self.transport_failures = 0  #: transports abandoned (the ordinary path took over)
        self.existence_seconds = 0.0
        self.refinements = 0  #: times the mesh was refined (:meth:`refine`)
        #: tips whose ring layers are designed for the steepest contact line in every later
        #: solve (:meth:`_mark_steep`); sticky: set once a converged contact sine reached
        #: ``settings.steep_layer_sine`` or a rescue on steep layers succeeded
        self.steep = np.zeros(array.n_pillars, bool)
        self.steep_solves = 0  #: warm solves made on the sticky steep design

    def refine(self, factor: float) -> None:
        """Make every later solve's mesh finer: ``mesh_size`` of the dynamics', the retries' and
        the existence check's settings times ``factor`` (< 1), and the graded tip layers at
        least as fine as :class:`InterfaceSolverSettings`' defaults (ring segments, first ring,
        growth, smallest angle: measured on the 4x4 of issue 13, the ``fast`` preset's coarse
        tip layers lost the surface at V/V_flat 0.9087 for every mesh size 0.3-0.147 D, while the
        default layers find it down to 0.8978 at the same tips); the cached mesh and warm starts
        are dropped (a surface interpolated from the coarse mesh onto the fine one starts near
        vertical at the tip edges), so the next solve starts cold."""
        f = float(factor)
        if not 0.0 < f < 1.0:
            raise ValueError("refine factor must lie in (0, 1)")
        base = InterfaceSolverSettings()

        def finer(s):
            return replace(s, mesh_size=s.mesh_size * f, ring_segments=max(s.ring_segments, base.ring_segments),
                           layer_first=min(s.layer_first, base.layer_first),
                           layer_growth=min(s.layer_growth, base.layer_growth),
                           min_angle=max(s.min_angle, base.min_angle))

        self.interface = finer(self.interface)
        self.interface_full = finer(self.interface_full)
        self.retry_interface = finer(self.retry_interface)
        self.forget()
        self.refinements += 1

    def forget(self) -> None:
        """Drop the warm-start history: the next evaluation meshes the tips afresh and solves
        the surface cold.  A run's history (stages, transported and rescued evaluations) can
        carry a force error of its own: on a 2x2 at V/V_flat 0.90 a run's warm solve gave a
        net tip force of 1.5e-5 sigma D where a fresh model and cold solves on finer meshes give
        7e-4, and the run stopped 'steady' 0.05 D short of contact (docs/pillars-dynamics.md,
        bench_pillars_equilibria); :func:`integrate` therefore re-evaluates a steady candidate
        afresh before it stops.  The cause of that error was the mesh moved with the tips (it
        drifted from where it was built and kept the circle segments of a wider gap), bounded
        since by :func:`elastocap.pillars.mesh.moved_mesh_fits`; a warm and a fresh evaluation
        still differ by the discretisation error (bench_pillars_warm_error)."""
        self.ref_mesh = self.ref_X = self.ref_room = None
        self.mesh_origin = None
        self.last = self.anchor = None

    def elastic_forces(self, X):
        if self.elastic is not None:
            return self.elastic(X)
        from .stability import elastic_forces_and_heights

        return elastic_forces_and_heights(self.array, X, self.B, table=self.table)

    def build_mesh(self, X: np.ndarray):
        """The mesh of a solve at tip displacements ``X`` (N, 2) when the interface settings have
        no graded tip layers (with layers the solver moves or remeshes its own mesh).

        Public hook: a subclass overrides it to impose another discretisation, e.g.
        :class:`elastocap.pillars.collapse.SymmetricMeshDynamics` (the lattice-symmetric mesh
        moved with the tips).  Contract: return a mesh of :func:`elastocap.pillars.mesh.make_mesh`'s
        kind whose tip boundaries sit at ``bases + X``; it may be cached (this default keeps the
        reference mesh while every tip stays within ``remesh_fraction`` of its room, moves it
        with :func:`.mesh.moved_mesh`, and rebuilds it beyond that).  ``__call__`` calls it again
        after clearing ``ref_mesh`` when a moved mesh fails to map."""
        c = self.bases + X
        if self.ref_mesh is not None:
            move = np.linalg.norm(X - self.ref_X, axis=1)
            if np.all(move <= self.settings.remesh_fraction * self.ref_room):
                if not np.any(move):
                    return self.ref_mesh
                return moved_mesh(self.ref_mesh, self.array, self.bases + self.ref_X, X - self.ref_X)
        self.ref_mesh = make_mesh(self.array, X, self.interface)
        self.ref_X = X.copy()
        self.ref_room = room(self.array, c)
        self.remeshes += 1
        return self.ref_mesh

    def __call__(self, t: float, X: np.ndarray) -> _Eval:
        X = np.asarray(X, float).reshape(-1, 2)
        c = self.bases + X
        tip_gap, wall_gap = gaps(self.array, c)
        floor = self.settings.min_gap_fraction * self.g0
        if np.min(tip_gap) <= floor or np.min(wall_gap) <= floor:
            raise _TooClose()
        F_b, h = self.elastic_forces(X)
        v = self.volume(t)
        # With graded tip layers the interface moves or remeshes its own mesh so that the layer
        # follows the surface's steepness (solve_interface with mesh=None and a previous
        # solution); a mesh given from outside keeps its layer, which a steepening surface outgrows.
        layered = bool(getattr(self.interface, "tip_layer", False))
        mesh = None if layered else self.build_mesh(X)
        t_solve = time.perf_counter()
        start = self.predict(self.last, h) if self.settings.height_predictor else self.last
        steep = layered and bool(np.any(self.steep))
        try:
            try:
                sol = self._transport(start, X, h, v) if (layered and self.settings.transport_hops > 0) else None
                if sol is None:
                    sol = solve_interface(self.array, X, h, v * self.Vflat, self.interface, initial=start, mesh=mesh,
                                          layer_sine=self._design(start) if steep else None)
                if steep:
                    self.steep_solves += 1
                self._note_mesh(start, sol)
            except (NoPinnedSurfaceError, ConvergenceError):
                raise
            except Exception:
                # a moved mesh whose curved cells no longer map invertibly (skfem's
                # isoparametric inverse fails): remesh at these tips and solve again
                self.mesh_failures += 1
                if mesh is not self.ref_mesh or self.ref_X is None or np.any(self.ref_X != X):
                    self.ref_mesh = None
                    mesh = self.build_mesh(X)
                    try:
                        sol = solve_interface(self.array, X, h, v * self.Vflat, self.interface,
                                              initial=start, mesh=mesh)
                    except (NoPinnedSurfaceError, ConvergenceError):
                        raise
                    except Exception:
                        # a fresh mesh whose curved cells overlap in a gap narrower than the
                        # tip-edge cells: this mesh cannot represent the state; reject the step
                        raise _TooClose() from None
                else:
                    raise _TooClose() from None
        except (NoPinnedSurfaceError, ConvergenceError) as err:
            sol = None
            first_err = err
        finally:
            self.solve_seconds += time.perf_counter() - t_solve
        self.solves += 1
        if sol is None:
            # a conclusive verdict (a converged surface vertical at a tip already on its steepest
            # layers, or the tips carrying the whole pull: interface_newton._verdict) is not
            # retried -- every retry reaches the same state (issue 13, 14x14 corner tip: 15-19 s
            # per rejected step); the existence check at depin_dt stays the arbiter
            if getattr(first_err, "conclusive", False) and self.rescue:
                self.conclusive_failures += 1
            if not self.rescue or getattr(first_err, "conclusive", False):
                raise _Depinned(v, first_err, X.copy(), np.asarray(h, float)) from None
            sol = self._retry(X, np.asarray(h, float), v, first_err)
        if self.rescue and layered:
            self._mark_steep(sol)
        self.last = sol
        self.evaluations += 1
        self.newton_iterations += sol.newton_iterations
        if self.settings.contact == "constraint":
            F_rep, k_rep = np.zeros_like(c), 0.0  # the hard contact acts in the integrator
        else:
            F_rep, k_rep = repulsion_forces(self.array, c, self.g0, self.settings.repulsion_strength)
        Fs = np.asarray(sol.forces, float)
        rate = (Fs - F_b + F_rep) / self.k_b
        return _Eval(t, X.copy(), rate, Fs, np.asarray(F_b, float), F_rep, np.asarray(h, float), v, sol, k_rep)

    def _note_mesh(self, start, sol):
        """Track the tips at which the current mesh was built (``mesh_origin``): a solution on a
        mesh of another topology than its warm start's is on a fresh mesh."""
        if sol is None:
            return
        if start is None or self.mesh_origin is None or sol.mesh.t.shape != start.mesh.t.shape \
                or not np.array_equal(sol.mesh.t, start.mesh.t):
            self.mesh_origin = np.asarray(sol.tip_positions, float).copy()

    def _transport(self, start, X, h, v) -> Optional[InterfaceSolution]:
        """Solve at ``(X, h, v)`` with the warm start carried along with the tips on a moved
        mesh, where the solver itself would build a new mesh and interpolate ``start`` onto it.

        The solver moves its mesh with the tips only while every tip moves less than
        ``interface.FOLLOW_FRACTION`` of its rigid zone (about 0.01 D); beyond that it builds
        a new mesh at the new tips and interpolates the old surface there.  Near a tip edge
        the interpolated values then come from the old, displaced tip layer: the start is
        near vertical at the contact line (measured: |sin phi| = 1.000 at the start of every
        failed warm solve of the 2x2 run, 0.89 at most on moved meshes), Newton fails and the
        solve is retried.  Here instead:

        1. if the mesh's tips have moved (since it was built) more than ``remesh_fraction`` of
           their room, a fresh mesh is built at the *start's* tips (designed for its contact
           sines) and the start solved there: same tips, so the interpolation has no kink;
        2. the surface is then carried to ``(X, h, v)`` in ``ceil(move / (remesh_fraction
           room))`` solves (at most ``transport_hops``) on the mesh moved with the tips,
           each warm-started from the previous one (same dofs, height changes lifted by
           :meth:`predict`);
        3. if the ring layers still fit the surface's steepness the last solve is the answer,
           else it is the warm start of one more solve on a mesh the solver builds at ``X``.

        Returns None when the solver's own mesh following applies (or a hop fails: the
        caller then takes the ordinary path, with its retries)."""
        from .interface import FOLLOW_FRACTION, layer_fits
        from .mesh import cutoff_radii, moved_mesh_fits

        steep = bool(np.any(self.steep))
        if start is None or len(start.tip_positions) != len(X) or \
                (start.settings != self.interface and not steep):
            return None
        X0 = np.asarray(start.tip_positions, float)
        dX = X - X0
        move = np.linalg.norm(dX, axis=1)
        c0 = self.bases + X0
        rho = self.array.tip_radius
        inner, _ = cutoff_radii(self.array, c0)
        st = self.settings
        # the mesh's drift since it was built and its circle segments at X (moved_mesh_fits,
        # bound remesh_fraction): small moves add up, and tips that close in need more segments
        # (issue 13, 2x2 at V/V_flat 0.90: without this the solver's own mesh following drifted
        # 0.74 of the room and the run's force was off by up to 5e-2 sigma D; a mesh built 0.15 of
        # the room away kept 8 segments where 16 were due, 5.5e-4 where a fresh mesh is off 6e-5)
        drifted = not moved_mesh_fits(self.array, start.mesh, self.bases + X, self.interface,
                                      limit=st.remesh_fraction)
        if np.all(move <= FOLLOW_FRACTION * (inner - rho)) and not steep and not drifted:
            return None  # the solver moves its own mesh
        lim = st.remesh_fraction * room(self.array, c0)
        n_sub = max(1, int(math.ceil(float(np.max(move / lim)))))
        if n_sub > st.transport_hops:
            return None
        ifc = self.interface
        h0 = np.asarray(start.tip_heights, float)
        v0 = float(start.volume) / self.Vflat
        origin = self.mesh_origin if self.mesh_origin is not None else X0
        prev = start
        try:
            if drifted or np.any(np.linalg.norm(X - origin, axis=1) > lim) or (steep and not self._fits(start)):
                design = self._design(start) if steep else np.clip(np.maximum(
                    np.asarray(start.tip_contact_sine, float), ifc.layer_sine), 0.0, ifc.max_contact_sine)
                prev = solve_interface(self.array, X0, h0, v0 * self.Vflat, ifc, initial=start, layer_sine=design)
                self.transport_solves += 1
                self.mesh_origin = X0.copy()
            for f in np.arange(1, n_sub + 1) / n_sub:
                Xs, hs, vs = X0 + f * dX, h0 + f * (h - h0), v0 + f * (v - v0)
                Xp = np.asarray(prev.tip_positions, float)
                m = moved_mesh(prev.mesh, self.array, self.bases + Xp, Xs - Xp)
                prev = solve_interface(self.array, Xs, hs, vs * self.Vflat, ifc, initial=self.predict(prev, hs), mesh=m)
                self.transport_solves += 1
        except (NoPinnedSurfaceError, ConvergenceError, PhysicalLimitError):
            self.transport_failures += 1
            return None
        except Exception:  # a moved mesh that no longer maps invertibly
            self.transport_failures += 1
            return None
        self.transported += 1
        if (self._fits(prev) if steep else layer_fits(ifc, prev.mesh, prev.tip_contact_sine)) \
                and moved_mesh_fits(self.array, prev.mesh, self.bases + X, ifc, limit=st.remesh_fraction):
            self.transport_solves -= 1  # the last hop is the evaluation's own solve
            return prev
        return solve_interface(self.array, X, h, v * self.Vflat, ifc, initial=prev,
                               layer_sine=self._design(prev) if steep else None)

    # -- sticky steep tip layers ---------------------------------------------------------------
    def _design(self, sol: Optional[InterfaceSolution]) -> np.ndarray:
        """Per-tip design sine of the ring layers: ``max_contact_sine`` on the sticky steep tips,
        the solver's own adaptation elsewhere (``sol``'s contact sines, at least ``layer_sine``)."""
        ifc = self.interface
        n = len(self.steep)
        s = np.full(n, ifc.layer_sine) if sol is None or getattr(sol, "tip_contact_sine", None) is None \
            or len(sol.tip_contact_sine) != n else np.abs(np.asarray(sol.tip_contact_sine, float))
        s = np.clip(np.maximum(s, ifc.layer_sine), 0.0, ifc.max_contact_sine)
        return np.where(self.steep, float(ifc.max_contact_sine), s)

    def _fits(self, sol: InterfaceSolution) -> bool:
        """Whether ``sol``'s mesh has steep layers on the sticky steep tips and layers fitting
        its own contact sines (:func:`.interface.layer_fits`'s factors) on the others."""
        from .interface import layer_fits

        have = getattr(sol.mesh, "layer_sine", None)
        n = len(self.steep)
        if have is None or getattr(sol, "tip_contact_sine", None) is None or len(sol.tip_contact_sine) != n:
            return False
        have = np.broadcast_to(np.asarray(have, float), (n,))
        if np.any(have[self.steep] < 0.999 * float(self.interface.max_contact_sine)):
            return False
        free = ~self.steep
        if not np.any(free):
            return True
        m = type("_M", (), {"layer_sine": have[free]})()
        return layer_fits(self.interface, m, np.asarray(sol.tip_contact_sine, float)[free])

    def _mark_steep(self, sol: InterfaceSolution, rescued: bool = False) -> None:
        """Make tips sticky-steep: those whose converged contact sine reached
        ``settings.steep_layer_sine`` and, after a rescue on steep layers, also the steepest
        tip not yet steep (the adapted layers lost the surface there).  A rule on the surface's
        own slope, independent of the perturbation amplitude; never undone (a tip held in a
        cluster stays steep)."""
        s = getattr(sol, "tip_contact_sine", None)
        if s is None or len(s) != len(self.steep):
            return
        s = np.abs(np.asarray(s, float))
        self.steep |= s >= float(self.settings.steep_layer_sine)
        if rescued and not np.all(self.steep):
            self.steep[np.flatnonzero(~self.steep)[np.argmax(s[~self.steep])]] = True

    def predict(self, sol: Optional[InterfaceSolution], h: np.ndarray) -> Optional[InterfaceSolution]:
        """Warm start of a solve at tip heights ``h`` from the solution ``sol``: ``sol`` with
        its surface lifted near each tip by that tip's height change, smoothly
        (:func:`height_lift`), so that the start meets the new pinning heights without a step.

        Without it the solver copies ``sol.S`` and overwrites the tip-edge values with the new
        heights: a height change ``dh`` then sits across the first cell of the graded tip
        layer, a slope ``dh / (first-layer width)`` that is near vertical once the surface is
        steep, and Newton from there fails (measured: most warm-solve failures of the 2x2 and
        3x3 runs reported ``sin(phi) = 1.000`` at the start, issue 13 / docs/pillars-dynamics.md)."""
        if sol is None or len(sol.tip_heights) != len(h):
            return sol
        dh = np.asarray(h, float) - np.asarray(sol.tip_heights, float)
        if not np.any(dh):
            return sol
        x = np.asarray(sol.doflocs, float)  # (sol.basis would build scikit-fem's basis: 1.3 s of 18 s on a 6x6 run)
        centres = self.bases + np.asarray(sol.tip_positions, float)
        S = np.asarray(sol.S, float) + height_lift(self.array, centres, dh, x)
        return replace(sol, S=S, tip_heights=np.asarray(h, float).copy())

    def _solve_retry(self, X, h, v, initial):
        t0 = time.perf_counter()
        self.retry_solves += 1
        steep = bool(np.any(self.steep)) and bool(getattr(self.retry_interface, "tip_layer", False))
        try:
            return solve_interface(self.array, X, h, v * self.Vflat, self.retry_interface, initial=initial,
                                   layer_sine=self._design(initial) if steep else None)
        finally:
            self.solve_seconds += time.perf_counter() - t0

    def _retry(self, X, h, v, err) -> InterfaceSolution:
        """A warm-started solve failed at ``(X, v)``.  A Newton failure from a (possibly far)
        start says nothing about the existence of the surface, so first

        1. continue from the accepted state's converged surface (``anchor``) to ``(X, h, v)``
           in ``RETRY_SUBSTEPS`` equal steps of tips, heights and volume together, each
           warm-started from the previous one (the mesh follows, or is rebuilt for, the tips);
        2. then a cold start (small-slope linear surface at the target, the volume ramped in
           ``RETRY_COLD_STEPS`` continuation steps) on the solver's adapted tip layers,
        3. then the same cold start on tip layers designed for the steepest contact line
           (``layer_sine = max_contact_sine``, as the existence check's fixed mesh),

        with the static solver's caps (``retry_interface``).  If all fail, :class:`_Depinned`
        goes to the integrator, which shortens the step; only the existence check turns that
        into ``depinned``."""
        self.retries += 1
        anchor = self.anchor if self.anchor is not None else self.last
        errs = [f"warm start: {err}"]
        if anchor is not None and len(anchor.tip_positions) == len(X):
            X0 = np.asarray(anchor.tip_positions, float)
            h0 = np.asarray(anchor.tip_heights, float)
            v0 = float(anchor.volume) / self.Vflat
            prev = anchor
            try:
                for s in np.arange(1, RETRY_SUBSTEPS + 1) / RETRY_SUBSTEPS:
                    prev = self._solve_retry(X0 + s * (X - X0), h0 + s * (h - h0), v0 + s * (v - v0), prev)
                self.rescued["continuation"] += 1
                return prev
            except (NoPinnedSurfaceError, ConvergenceError) as e:
                errs.append(f"continuation from the accepted state: {e}")
            except PhysicalLimitError as e:
                errs.append(f"continuation from the accepted state: {e}")
        cold = replace(self.retry_interface, continuation_steps=max(self.retry_interface.continuation_steps,
                                                                     RETRY_COLD_STEPS))
        # 2. cold start on the solver's adapted tip layers (first, so that every rescue that
        # succeeded before is unchanged: test_transported_warm_start_solves_without_retry_and_agrees);
        # 3. the same on tip layers designed for the steepest contact line (layer_sine =
        # max_contact_sine, the existence check's phase-2 mesh).  Why 3: measured on the 6x6 of
        # issue 13 at its interface_failure (V/V_flat 0.9363, existence limit 0.9337 at those
        # tips; docs/pillars-dynamics.md), the adapted layers lose the
        # surface (sin phi -> 1) on every start (a failed cold solve: 7 s of CPU), the steep design
        # solves it (largest sine 0.997, 1.5 s) on the same bulk mesh
        # (benchmarks/bench_pillars_contact_stiffness.py --failure)
        # With sticky steep tips (:meth:`_mark_steep`) the cold start of 2. is on their design.
        first = self._design(anchor) if (np.any(self.steep) and getattr(cold, "tip_layer", False)) else None
        for kind, design in (("cold", first), ("steep_layers", float(self.retry_interface.max_contact_sine))):
            t0 = time.perf_counter()
            self.retry_solves += 1
            try:
                sol = solve_interface(self.array, X, h, v * self.Vflat, cold, layer_sine=design)
                self.rescued[kind] += 1
                if kind == "steep_layers" and self.rescue:
                    self._mark_steep(sol, rescued=True)
                return sol
            except (NoPinnedSurfaceError, ConvergenceError, PhysicalLimitError) as e:
                errs.append(f"{'cold start' if design is None else 'cold start on steep tip layers'}: {e}")
            finally:
                self.solve_seconds += time.perf_counter() - t0
        self.unrescued += 1
        raise _Depinned(v, "; ".join(errs), X.copy(), h.copy())

    def existence(self, X, h, v) -> dict:
        """Whether a pinned surface exists at tips ``X`` (heights ``h``) and ``V/V_flat = v``, by
        the physical criterion (the surface turning vertical at a tip edge): the decision of
        :func:`elastocap.pillars.interface_existence.existence_at` at these tips, on the
        retries' mesh settings, repeated on a mesh refined by ``LEVEL_FACTOR`` when the limit
        lies within ``EXISTENCE_REFINE_WITHIN`` of ``v`` (the error estimate under refinement).

        Returns ``{'exists': bool | None, 'limit', 'error', 'reach', 'last_admissible',
        'reason', 'tip', 'levels'}``: ``exists`` True when ``v`` lies at or above the limit
        located at these tips, False below it, None when no level was conclusive (no verdict).
        Why not :func:`existence_limit` (as before): on the clustered tips of the ros2 6x6 of
        issue 13 its continuation failed at V/V_flat 0.94, the check was inconclusive and the
        run crawled at tip 10 instead of stopping (docs/pillars-dynamics.md)."""
        from .interface_existence import existence_at

        t0 = time.perf_counter()
        self.existence_checks += 1
        try:
            return existence_at(self.array, X, h, v, self.retry_interface, levels=2,
                                refine_within=EXISTENCE_REFINE_WITHIN, step=EXISTENCE_STEP)
        except (NoPinnedSurfaceError, ConvergenceError, PhysicalLimitError) as e:
            return {"exists": None, "limit": math.nan, "error": math.nan, "reach": math.nan,
                    "last_admissible": math.nan, "reason": f"existence check failed: {e}", "tip": None,
                    "levels": []}
        finally:
            self.existence_seconds += time.perf_counter() - t0


# ----------------------------------------------------------------------------------------------
# Jacobian of the rates (for the linearly implicit step)
# ----------------------------------------------------------------------------------------------
def jacobian_colours(array: PillarArray) -> tuple[np.ndarray, np.ndarray]:
    """(colour of every pillar, neighbour matrix) for a coloured finite-difference Jacobian.

    Pillars whose lattice indices agree modulo 3 share a colour (at most 9 colours), so two
    pillars of one colour are at least 3 spacings apart and each pillar has at most one
    same-coloured pillar among its lattice neighbours (side, diagonal or itself: the
    ``neighbour`` matrix, Chebyshev distance <= 1).  Moving all tips of a colour at once
    and attributing the change of a tip's rate to the neighbour that moved assumes the
    coupling beyond the first neighbours is negligible -- an approximation, which a
    Rosenbrock-W method tolerates (its order holds for any Jacobian)."""
    b = pillar_bases(array)
    ij = np.floor(b).astype(int)
    colour = (ij[:, 0] % 3) + 3 * (ij[:, 1] % 3)
    cheb = np.max(np.abs(ij[:, None, :] - ij[None, :, :]), axis=-1)
    return colour, cheb <= 1


def _growth_rate(J: np.ndarray) -> float:
    """Largest positive real part of the eigenvalues of ``J`` (0 if none): the fastest
    growing mode of the linearised rate (DynamicsSettings.growth_limit)."""
    J = np.asarray(J, float)
    if J.size == 0 or not np.all(np.isfinite(J)):
        return 0.0
    return max(0.0, float(np.max(np.linalg.eigvals(J).real)))


def fd_jacobian(model: "TipDynamics", t: float, X: np.ndarray, cur: "_Eval", eps: float) -> np.ndarray:
    """Jacobian ``d rate / d X`` (2N x 2N, rows and columns ordered (pillar, component)) by
    one-sided finite differences of the full right-hand side (interface, elastica,
    repulsion), coloured (:func:`jacobian_colours`): ``2 min(N, 9)`` interface solves,
    each warm-started from ``cur``.  A displacement that would bring tips below the repulsion
    floor is taken the other way.  The model's warm-start state is restored afterwards."""
    n = model.array.n_pillars
    colour, near = jacobian_colours(model.array)
    J = np.zeros((2 * n, 2 * n))
    last, rescue = model.last, getattr(model, "rescue", None)
    if rescue is not None:
        model.rescue = False  # a perturbed state without a quick solution: the Jacobian is given up
    try:
        for c in np.unique(colour):
            members = np.nonzero(colour == c)[0]
            rows, cols = np.nonzero(near[:, members])  # tip rows[k] is a neighbour of members[cols[k]]
            for comp in (0, 1):
                for sgn in (1.0, -1.0):
                    Xp = X.copy()
                    Xp[members, comp] += sgn * eps
                    model.last = cur.sol
                    try:
                        ev = model(t, Xp)
                        break
                    except _TooClose:
                        if sgn < 0:
                            raise
                base = cur.free if cur.free is not None else cur.rate  # the free rate (constraint mode)
                df = (ev.rate - base) / (sgn * eps)  # (n, 2)
                for a in (0, 1):
                    J[2 * rows + a, 2 * members[cols] + comp] = df[rows, a]
    finally:
        model.last = last
        if rescue is not None:
            model.rescue = rescue
    return J


# ----------------------------------------------------------------------------------------------
# integration
# ----------------------------------------------------------------------------------------------
@dataclass
class DynamicsResult:
    """Trajectory at the accepted steps (index 0 = initial state) and how the run ended."""

    t: np.ndarray  #: (T,) tau_m
    X: np.ndarray  #: (T, N, 2) tip displacements / D
    h: np.ndarray  #: (T, N) tip elevations / D
    V: np.ndarray  #: (T,) V/V_flat
    p: np.ndarray  #: (T,) pressure / (sigma/D)
    F_sigma: np.ndarray  #: (T, N, 2)
    F_b: np.ndarray  #: (T, N, 2)
    F_rep: np.ndarray  #: (T, N, 2)
    speed: np.ndarray  #: (T,) largest instantaneous tip speed D/tau_m
    drift: np.ndarray  #: (T,) largest tip speed averaged over two steps (NaN for the first two)
    contact_sine: np.ndarray  #: (T,) largest contact-line |sin phi|
    pull_fraction: np.ndarray  #: (T,)
    dt: np.ndarray  #: (T,) step that led to the state (0 for the first)
    #: (T,) what set that step's size: initial, error, stability, repulsion, dt_max, t_max,
    #: volume_kink, rejected / too_close / no_surface (the retry after a rejected attempt)
    dt_limit: np.ndarray
    stop_reason: str
    message: str
    rejected: int
    evaluations: int
    remeshes: int
    newton_iterations: int
    snapshots: list = field(default_factory=list)  #: [(t, InterfaceSolution)]
    failed_tips: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    failed_volume: float = math.nan
    tip_sines_at_end: np.ndarray = field(default_factory=lambda: np.zeros(0))
    jacobians: int = 0  #: finite-difference Jacobians built (ros2; their solves are in ``evaluations``)
    #: interface bookkeeping: ``solves`` (warm solves), ``retries`` (failed warm solves retried),
    #: ``retry_solves``, ``rescued_continuation``, ``rescued_cold``, ``unrescued``,
    #: ``existence_checks`` (with their verdicts in ``existence_verdicts``), ``existence_seconds``
    interface_stats: dict = field(default_factory=dict)
    existence_verdicts: list = field(default_factory=list)
    jacobian_failures: int = 0  #: Jacobians abandoned (a perturbed state had no solution; the last one kept)
    wall: float = 0.0  #: wall time of the integration (s)
    solve_seconds: float = 0.0  #: of which in solve_interface (s)
    method: str = "bs3"
    #: rejected attempts by cause: ``error`` (error control), ``too_close`` (a stage below the
    #: repulsion floor or a gap the mesh cannot represent), ``no_surface`` (no interface solution)
    rejections: dict = field(default_factory=dict)
    contacts_max: int = 0  #: contact="constraint": most contact constraints active in one projection
    mesh_refinements: int = 0  #: times the interface mesh was refined (DynamicsSettings.mesh_refinements)
    final_mesh_size: float = math.nan  #: the interface's mesh size at the end (D)


def _interface_stats(model) -> dict:
    keys = ("solves", "retries", "retry_solves", "unrescued", "existence_checks", "existence_seconds",
            "transported", "transport_solves", "transport_failures", "conclusive_failures")
    out = {k: getattr(model, k, 0) for k in keys}
    res = getattr(model, "rescued", {}) or {}
    out["rescued_continuation"] = int(res.get("continuation", 0))
    out["rescued_cold"] = int(res.get("cold", 0))
    out["rescued_steep_layers"] = int(res.get("steep_layers", 0))
    out["steep_solves"] = int(getattr(model, "steep_solves", 0))
    out["steep_tips"] = int(np.count_nonzero(getattr(model, "steep", ())))
    return out


def _drift(rec) -> float:
    """Largest tip speed averaged over the last two accepted steps, ``|X_n - X_{n-2}| /
    (t_n - t_{n-2})`` (D/tau_m).  An explicit step at its stability limit makes the stiff
    (intra-cluster) modes alternate from step to step at the error tolerance; the
    instantaneous speed then stays finite while the state does not move, so steady state is
    judged on this two-step average.  Infinite before three states exist."""
    if len(rec["t"]) < 3:
        return math.inf
    dX = rec["X"][-1] - rec["X"][-3]
    return float(np.max(np.linalg.norm(dX, axis=1)) / (rec["t"][-1] - rec["t"][-3]))


def integrate(model: TipDynamics, X0: np.ndarray, snapshot_times=(), progress=None) -> DynamicsResult:
    """Integrate the tip dynamics from ``X0`` (N, 2) until steady state, the time limit or
    depinning (module docstring).  ``progress(t)`` is called after every accepted step."""
    st = model.settings
    snaps_due = sorted(float(s) for s in snapshot_times)
    X = np.asarray(X0, float).reshape(-1, 2).copy()
    rec = {k: [] for k in ("t", "X", "h", "V", "p", "Fs", "Fb", "Fr", "speed", "sine", "pull", "dt", "drift", "limit")}
    snapshots = []

    def record(ev: _Eval, dt):
        rec["t"].append(ev.t)
        rec["X"].append(ev.X)
        rec["h"].append(ev.h)
        rec["V"].append(ev.v)
        rec["p"].append(ev.sol.pressure)
        rec["Fs"].append(ev.F_sigma)
        rec["Fb"].append(ev.F_b)
        rec["Fr"].append(ev.F_rep)
        rec["speed"].append(float(np.max(np.linalg.norm(ev.rate, axis=1))))
        rec["sine"].append(ev.sol.contact_sine)
        rec["pull"].append(ev.sol.pull_fraction)
        rec["dt"].append(dt)
        rec["limit"].append(limit)
        rec["drift"].append(_drift(rec) if len(rec["t"]) >= 3 else math.nan)
        while snaps_due and ev.t >= snaps_due[0] - 1e-12:
            snaps_due.pop(0)
            snapshots.append((ev.t, ev.sol))

    def finish(reason, message, failed_tips=(), failed_volume=math.nan):
        last_sol = cur.sol if cur is not None else None
        if last_sol is not None and (not snapshots or snapshots[-1][1] is not last_sol):
            snapshots.append((cur.t, last_sol))  # the final state is always a snapshot
        sines = tip_contact_sines(last_sol) if last_sol is not None else np.zeros(0)
        arr = {k: np.asarray(v) for k, v in rec.items()}
        return DynamicsResult(
            t=arr["t"], X=arr["X"], h=arr["h"], V=arr["V"], p=arr["p"], F_sigma=arr["Fs"], F_b=arr["Fb"],
            F_rep=arr["Fr"], speed=arr["speed"], drift=arr["drift"], contact_sine=arr["sine"], pull_fraction=arr["pull"],
            dt=arr["dt"], dt_limit=np.asarray(rec["limit"], dtype=object), stop_reason=reason, message=message, rejected=rejected,
            evaluations=model.evaluations, remeshes=model.remeshes,
            newton_iterations=model.newton_iterations, snapshots=snapshots,
            failed_tips=np.asarray(failed_tips, int), failed_volume=float(failed_volume),
            tip_sines_at_end=sines, jacobians=jacobians, jacobian_failures=jacobian_failures, method=st.method,
            interface_stats=_interface_stats(model), existence_verdicts=list(verdicts),
            wall=time.perf_counter() - wall0, solve_seconds=float(getattr(model, "solve_seconds", 0.0)),
            rejections=dict(rejections), contacts_max=int(contacts_active[0]),
            mesh_refinements=int(getattr(model, "refinements", 0)),
            final_mesh_size=float(getattr(getattr(model, "interface", None), "mesh_size", math.nan)))

    cur = None
    rejected = 0
    # rejected attempts by cause; "out_of_range": a trial state outside the model's range (the
    # elastica's |X| limit), i.e. a trial step too long -- halved like a too-close one
    # "stage_move" (ros2: a first stage moving a tip beyond stage_room_fraction of its room,
    # rejected before its solve); "growth" (ros2: proposed steps cut to growth_limit before any
    # work, not counted in `rejected`)
    rejections = {"error": 0, "too_close": 0, "no_surface": 0, "out_of_range": 0, "stage_move": 0, "growth": 0,
                  "false_steady": 0}
    verdicts = []
    wall0 = time.perf_counter()
    hard = getattr(st, "contact", "repulsion") == "constraint"
    bases = pillar_bases(model.array) if hard else None
    g_c = st.repulsion_range * 2.0 * model.array.tip_radius
    contacts_active = [0]

    def free_rate(ev):
        return ev.free if ev.free is not None else ev.rate

    def held(rate, X_at, dt_):
        """The stage velocity of a step of ``dt_`` from ``X_at`` (contact constraints)."""
        if not hard:
            return rate
        v, na = project_contacts(model.array, bases + X_at, rate, dt_, g_c)
        contacts_active[0] = max(contacts_active[0], na)
        return v

    def settle(ev, dt_):
        """An accepted state with its held velocity and the contact reaction (constraint mode)."""
        if not hard:
            return ev
        v = held(ev.rate, ev.X, dt_)
        return replace(ev, rate=v, F_rep=model.k_b * (v - ev.rate), free=ev.rate)
    try:
        cur = model(0.0, X)
    except _Depinned as dp:
        raise NoPinnedSurfaceError(f"no pinned surface at the initial state, V/V_flat = "
                                   f"{dp.volume_fraction:.4f}: {dp.err}") from None
    except _TooClose:
        raise PhysicalLimitError("initial tips closer than the repulsion floor") from None
    limit = "initial"
    model.anchor = cur.sol
    cur = settle(cur, st.dt_initial)
    record(cur, 0.0)
    t = 0.0
    dt = st.dt_initial
    kinks = tuple(getattr(model.volume, "kinks", (model.volume.t_end,)))
    steps = 0
    ros2 = st.method == "ros2"
    n_tips = X.shape[0]
    J = None
    X_jac = X.copy()
    jac_age, jac_stale, jacobians, jacobian_failures = 0, False, 0, 0
    lu, lu_dt = None, None
    lam_plus, lam_key = 0.0, None  # ros2: largest growth rate of the W Jacobian (growth_limit), its (J, P)
    lam_mem = 0.0  # stiffest rate seen over the recent accepted steps (stability_memory)

    def margin_of(vd):
        """How close above the existence limit a failing trial state counts as having reached
        it: ``depin_margin`` or, if larger, the limit's error estimate plus the solver's reach
        (how far above the limit the surface meets the contact-sine cap: no solve with the
        physical checks converges closer, and the limit itself is known only to its error)."""
        extra = sum(float(vd.get(k, math.nan)) for k in ("error", "reach")
                    if math.isfinite(float(vd.get(k, math.nan))))
        return max(st.depin_margin, extra)

    def depinned(dp, vd):
        # the surface exists at (t, X) but, by the existence check at the trial state a
        # depin_dt later, not there (or only within margin_of(vd) of its limit): it ceases to exist here
        sines = tip_contact_sines(cur.sol)
        # the tips whose angle gap arccos|sin phi| is within 1.5x of the smallest (a rule on
        # the angle to vertical, not on the sine: 0.98 and 0.9999 are 11 and 0.8 degrees)
        gap = np.arccos(np.clip(np.abs(sines), 0.0, 1.0))
        worst = np.nonzero(gap <= 1.5 * gap.min() + 1e-12)[0]
        if vd.get("tip") is not None and int(vd["tip"]) not in worst:
            worst = np.append(worst, int(vd["tip"]))
        where = ("turns vertical at the edge of tip " + str(vd["tip"]) if vd["reason"] == "vertical"
                 else "makes the tips carry the whole pull")
        if vd["exists"] is False:
            head = (f"depinned: no pinned liquid surface at V/V_flat = {dp.volume_fraction:.4f} beyond t = "
                    f"{t:.4g} tau_m: at the tips reached, continued from V_flat, the surface {where}")
        else:
            head = (f"depinned: at V/V_flat = {dp.volume_fraction:.4f} beyond t = {t:.4g} tau_m the pinned "
                    f"surface is {dp.volume_fraction - vd['limit']:.1e} above its existence limit at the tips "
                    f"reached, closer than {margin_of(vd):.1e} (depin_margin, or the limit's error plus the "
                    f"solver's reach {vd.get('reach', math.nan):.1e} at its contact-sine cap if larger): "
                    f"continued from V_flat, the surface {where}")
        lev = vd.get("levels") or []
        msg = (f"{head} at V/V_flat = {vd['limit']:.4f} +- {vd['error']:.1e} (last solved "
               f"{vd['last_admissible']:.4f}; {len(lev)} mesh level(s)); last pinned state at V/V_flat = "
               f"{cur.v:.4f}, pull fraction {cur.sol.pull_fraction:.3f}, steepest contact line on tip(s) "
               f"{', '.join(str(int(w)) for w in worst)} (|sin phi| = {sines.max():.4f})")
        return finish("depinned", msg, worst, dp.volume_fraction)

    checked_at = None  # (accepted-step count, verdict) of the last existence check
    fresh_at = None  # (t, largest tip speed) of the last steady candidate re-evaluated afresh
    while True:
        if progress is not None:
            progress(t)
        drift = _drift(rec)
        speed = rec["speed"][-1]
        if fresh_at is not None and fresh_at[0] == t:
            speed = fresh_at[1]  # this state was re-evaluated afresh (below): its speed is that one
        if t >= model.volume.t_end - 1e-12 and max(speed, drift) < st.steady_speed \
                and callable(getattr(model, "forget", None)):
            # a steady candidate is re-evaluated afresh (new mesh, cold surface: TipDynamics.forget);
            # if the fresh tip speeds are not below steady_speed the history's force error faked
            # it: go on from the fresh evaluation (counted as a rejected 'false_steady' stop)
            model.forget()
            try:
                fresh = settle(model(t, cur.X), dt)
            except (_Depinned, _TooClose, PhysicalLimitError, ConvergenceError):
                fresh = None
            if fresh is not None:
                model.anchor = fresh.sol
                speed = float(np.max(np.linalg.norm(fresh.rate, axis=1)))
                fresh_at = (t, speed)
                if speed >= st.steady_speed:
                    rejections["false_steady"] += 1
                    cur = fresh
        if t >= model.volume.t_end - 1e-12 and max(speed, drift) < st.steady_speed:
            return finish("steady", f"steady state at t = {t:.4g} tau_m: every tip slower than "
                          f"{st.steady_speed:g} D/tau_m (largest {speed:.3g}) at V/V_flat = {cur.v:.4f}")
        if t >= st.t_max - 1e-12:
            return finish("time_limit", f"time limit t = {st.t_max:g} tau_m reached; largest tip drift "
                          f"{drift:.3g} D/tau_m (steady_speed {st.steady_speed:g})")
        if time.perf_counter() - wall0 > st.wall_limit:
            return finish("wall_limit", f"wall-time limit {st.wall_limit:g} s reached at t = {t:.4g} tau_m, "
                          f"V/V_flat = {cur.v:.4f}; largest tip speed {speed:.3g} D/tau_m")
        if steps >= st.max_steps:
            return finish("time_limit", f"step limit {st.max_steps} reached at t = {t:.4g} tau_m")
        steps += 1
        if dt >= st.dt_max:
            dt, limit = st.dt_max, "dt_max"
        if dt > st.t_max - t:
            dt, limit = st.t_max - t, "t_max"
        if cur.k_rep > 0 and not ros2 and dt > 2.0 * model.k_b / cur.k_rep:
            # explicit stability bound of the repulsion (BS3: ~2.5 / stiffness)
            dt, limit = 2.0 * model.k_b / cur.k_rep, "repulsion"
        t_kink = next((k for k in kinks if k > t + 1e-12), None)
        if t_kink is not None and t + dt > t_kink:
            dt, limit = t_kink - t, "volume_kink"  # land on a kink of the volume path (end of evaporation, a hold)
        try:
            if ros2:
                if J is None or jac_stale or jac_age >= st.jacobian_max_age or \
                        np.max(np.linalg.norm(X - X_jac, axis=1)) > st.jacobian_move:
                    try:
                        J = fd_jacobian(model, t, X, cur, st.jacobian_eps)
                    except (_TooClose, _Depinned):
                        # a perturbed state the interface cannot solve: the Jacobian is only a
                        # preconditioner of the W-method, keep the last one (or the elastic
                        # relaxation alone, rate 1/tau_m) rather than stopping the run
                        jacobian_failures += 1
                        if J is None:
                            J = -np.eye(2 * n_tips)
                    jacobians += 1
                    X_jac, jac_age, jac_stale = X.copy(), 0, False
                    lu_dt = None
                    lam_plus = _growth_rate(J)
                if hard:
                    Pm, Jh = free_subspace(model.array, bases + X, free_rate(cur), g_c, J)
                    if lam_key is None or lam_key[0] is not J or lam_key[1].shape != Pm.shape or \
                            not np.allclose(lam_key[1], Pm, rtol=0.0, atol=1e-2):
                        # a dense eigenvalue solve (~0.2 s CPU single-threaded at 2N = 392): only for
                        # a new Jacobian or a contact set that has changed (its normals by > 1e-2)
                        lam_plus, lam_key = _growth_rate(Jh), (J, Pm)
                if lam_plus > 0 and _ROS2_GAMMA * dt * lam_plus > st.growth_limit:
                    # ROS2 misrepresents a growing mode beyond gamma z ~ 1/2 (growth_limit): cut
                    # the step before any stage is solved
                    dt_g = max(st.growth_limit / (_ROS2_GAMMA * lam_plus), st.dt_min)
                    if dt_g < dt:
                        dt, limit = dt_g, "growth"
                        rejections["growth"] += 1
                if hard:
                    # ROS2 on the held dynamics dX/dt = P f(X) (free_subspace): the active set
                    # frozen within the step, W = I - gamma dt J_held; every stage velocity
                    # and the solution's are then projected on the step's contact set (held),
                    # so no gap falls below g_c whatever the step
                    lu = scipy.linalg.lu_factor(np.eye(2 * n_tips) - _ROS2_GAMMA * dt * Jh)
                    lu_dt = None
                    f0 = Pm @ free_rate(cur).reshape(-1)
                elif lu_dt != dt:
                    lu = scipy.linalg.lu_factor(np.eye(2 * n_tips) - _ROS2_GAMMA * dt * J)
                    lu_dt = dt
                if not hard:
                    f0 = cur.rate.reshape(-1)
                k1 = held(scipy.linalg.lu_solve(lu, f0).reshape(-1, 2), X, dt)
                move = dt * np.linalg.norm(k1, axis=1)
                if np.linalg.norm(k1) > np.linalg.norm(f0) and \
                        np.any(move > st.stage_room_fraction * room(model.array, pillar_bases(model.array) + X)):
                    # an amplified first stage (W^-1 f0 longer than f0: a growing mode near
                    # gamma dt lambda = 1) that moves a tip beyond a fraction of its room: the
                    # step is rejected before its interface solve (stage_room_fraction)
                    rejected += 1
                    rejections["stage_move"] += 1
                    jac_stale = jac_age > 0
                    dt *= 0.5
                    limit = "stage_move"
                    if dt < st.dt_min:
                        return finish("step_underflow", f"step below {st.dt_min:g} tau_m at t = {t:.4g}: "
                                      f"every first stage amplified beyond the tips' room")
                    continue
                ev2 = model(t + dt, X + dt * k1)
                f1 = (Pm @ ev2.rate.reshape(-1)).reshape(-1, 2) if hard else ev2.rate
                k2 = scipy.linalg.lu_solve(lu, (f1 - 2.0 * k1).reshape(-1)).reshape(-1, 2)
                v2 = held(1.5 * k1 + 0.5 * k2, X, dt)
                Xn = X + dt * v2
                evn = model(t + dt, Xn)
            else:
                # contact="constraint": every stage velocity is projected on the contact set of
                # the step from X (project_contacts), so every stage and the solution keep the gaps
                k = [held(free_rate(cur), X, dt)]
                evs = [cur]
                for s in (1, 2):
                    a = (0.5, 0.75)[s - 1]
                    Xs = X + dt * (a * k[-1])
                    ev = model(t + _BS_C[s] * dt, Xs)
                    k.append(held(ev.rate, X, dt))
                    evs.append(ev)
                Xn = X + dt * (_BS_B3[0] * k[0] + _BS_B3[1] * k[1] + _BS_B3[2] * k[2])
                evn = model(t + dt, Xn)
                k.append(held(evn.rate, X, dt))
        except (_TooClose, PhysicalLimitError) as e:
            # too close: the step would cross the repulsion floor; out of range: a stage or the
            # step's end outside the model's range (issue 13: a 3x3 at solver=default stopped
            # with "elastica |X| = 1.31 >= 0.97" on its first trial step, from an accepted state
            # well inside it).  Either way the trial step was too long: halve it.
            if isinstance(e, NoPinnedSurfaceError):
                raise  # not a range: the interface's own verdict (model() turns it into _Depinned)
            cause = "too_close" if isinstance(e, _TooClose) else "out_of_range"
            rejected += 1
            rejections[cause] += 1
            dt *= 0.5
            limit = cause
            if dt < st.dt_min:
                why = ("tips cannot approach further without crossing the repulsion floor (or a gap "
                       "narrower than the mesh's tip-edge cells)") if cause == "too_close" else \
                    f"every trial step leaves the model's range ({e})"
                return finish("step_underflow", f"step below {st.dt_min:g} tau_m at t = {t:.4g}: {why}")
            continue
        except _Depinned as dp:
            rejected += 1
            rejections["no_surface"] += 1
            if dt <= st.depin_dt and getattr(model, "refinements", st.mesh_refinements) < st.mesh_refinements:
                # before asking whether a surface exists: the mesh's own existence limit may be
                # the obstacle (DynamicsSettings.mesh_refinements) -- refine, re-solve the
                # accepted state cold on the finer mesh, and take the step again
                model.refine(st.refine_factor)
                try:
                    ev0 = model(t, X)
                except (_Depinned, _TooClose):
                    pass  # not even the accepted state on the finer mesh: fall through
                else:
                    cur = settle(ev0, max(dt, st.dt_min))
                    model.anchor = cur.sol
                    dt, limit = st.dt_initial, "refined"
                    continue
            if dt <= st.depin_dt:
                # a step of depin_dt still finds no surface after every retry: ask whether one
                # exists there (once per accepted state: the check is a continuation from V_flat)
                n_acc = len(rec["t"])
                if checked_at is None or checked_at[0] != n_acc:
                    h_try = dp.h if dp.h is not None else model.elastic_forces(dp.X)[1]
                    vd = model.existence(dp.X if dp.X is not None else X, h_try, dp.volume_fraction)
                    vd.update(t=t, v=dp.volume_fraction)
                    verdicts.append(vd)
                    checked_at = (n_acc, vd)
                vd = checked_at[1]
                near = vd["exists"] is True and math.isfinite(vd["limit"]) and \
                    dp.volume_fraction < vd["limit"] + margin_of(vd)
                if vd["exists"] is False or near:
                    return depinned(dp, vd)
                # the surface exists (or the check is inconclusive): a numerical failure, not
                # physics -- shorten the step further, down to dt_min
                dt *= 0.25
                limit = "no_surface"
                if dt < st.dt_min:
                    what = ("a pinned surface exists there" if vd["exists"] else
                            "the existence check was inconclusive") + (
                        f" (existence limit at these tips V/V_flat = {vd['limit']:.4f}, {vd['reason']})")
                    return finish("interface_failure", f"interface_failure: the interface solve failed at "
                                  f"V/V_flat = {dp.volume_fraction:.4f}, t = {t:.4g} tau_m, for every step down to "
                                  f"{st.dt_min:g} tau_m, but {what}; interface: {dp.err}")
                continue
            dt = max(0.25 * dt, st.depin_dt)
            limit = "no_surface"
            continue
        if ros2:
            # embedded first-order solution X + dt k1 (linearly implicit Euler)
            err_vec = dt * (v2 - k1)  # = dt (k1 + k2)/2 unless the contact projection acted
            lam = 0.0
            order = 2.0
        else:
            err_vec = dt * (k[0] * (_BS_B3[0] - _BS_B2[0]) + k[1] * (_BS_B3[1] - _BS_B2[1])
                            + k[2] * (_BS_B3[2] - _BS_B2[2]) + k[3] * (0.0 - _BS_B2[3]))
            # secant estimate of the stiffest rate along the step direction (as in RKC codes):
            # |k(X + dt/2 k0) - k0| / |dt/2 k0|; BS3 is stable for dt * lambda < ~2.5 on the real axis
            dx = 0.5 * dt * np.linalg.norm(k[0])
            lam = float(np.linalg.norm(k[1] - k[0]) / dx) if dx > 0 else 0.0
            order = 3.0
        err = float(np.max(np.abs(err_vec) / (st.atol + st.rtol * np.maximum(np.abs(X), np.abs(Xn)))))
        if err <= 1.0:
            t = t + dt
            X = Xn
            cur = settle(evn, dt)
            model.anchor = cur.sol
            record(cur, dt)
            fac = st.grow_max if err == 0 else min(st.grow_max, max(st.shrink_min, st.safety * err ** (-1 / order)))
            dt = dt * fac
            limit = "error"
            jac_age += 1
            # the secant estimate is a lower bound of the stiffest rate (|J d| <= rho |d|) that
            # falls to the slow rates once the stiff mode has decayed (d then lies along the
            # slow modes): keep the largest recent estimate, forgotten geometrically
            lam_mem = max(lam, st.stability_memory * lam_mem)
            if lam_mem > 0 and dt > st.stability_factor / lam_mem:
                dt, limit = st.stability_factor / lam_mem, "stability"
        else:
            rejected += 1
            rejections["error"] += 1
            jac_stale = jac_age > 0  # a rejected step on an aged Jacobian: rebuild it first
            dt = dt * max(st.shrink_min, st.safety * err ** (-1 / order))
            limit = "rejected"
            if dt < st.dt_min:
                return finish("step_underflow", f"step below {st.dt_min:g} tau_m at t = {t:.4g} (error control)")
