"""Overdamped dynamics of a periodic array of hinged plates, with evaporating menisci.

Paper: Wei et al., Sec. II.B Eq. (1storder), Sec. II.D Eq. (dvdt), Appendix C (damping).

Scaling (all quantities dimensionless)
--------------------------------------
* lengths by the plate height ``L``: spacing ``d = D/L``; volumes per unit depth by ``L^2``;
* moments per unit depth by ``sigma L``; energies per unit depth by ``sigma L^2``
  (the same number as the moment unit times one radian);
* hinge stiffness ``k_b = k / (sigma L)`` (Eq. k, Sec. II.C);
* time by ``tau_m`` (Appendix C: the damping is ``C = tau_m k``, the solid's internal
  viscosity dominates the fluid's).

Equations
---------
Plate ``n`` (hinge at ``x = n d``, tilt ``theta_n`` from the horizontal, ``pi/2`` vertical)
has the elastic energy ``k_b/2 (theta_n - pi/2)^2``; cell ``n`` (liquid between plates ``n``
and ``n+1 mod N``) has the capillary energy ``E_cell`` of :mod:`elastocap.lamellae.meniscus`.  The
capillary moment on plate ``n`` is the generalised force ``M_n = -dE/dtheta_n`` at fixed
volumes (counter-clockwise positive, :func:`elastocap.lamellae.meniscus.plate_moments`).  The
overdamped balance "damping torque = elastic torque + capillary torque" reads

    C dtheta_n/dt = -k (theta_n - pi/2) + sigma L M_n
    =>  dtheta_n/dt = -(theta_n - pi/2) + M_n / k_b                      (Eq. 1storder)

so that ``dE_total/dt = -k_b |dtheta/dt|^2 <= 0`` at fixed volumes with
``E_total = k_b/2 sum (theta_n - pi/2)^2 + sum E_cell``.  The paper prints ``+ sigma L M_n``
on the left-hand side, which with its own Eq. (pin_M1) (the torque of the line tension and
the Laplace pressure) would drive the array *up* the energy (docs/errata/lamellae-dynamics.md).

Evaporation (Eq. dvdt, sign corrected: the volume decreases)

    dV_n/dt = -eps * s_n   while the cell is wet,      V_n = 0 once dry,

with ``s_n = 2 r_n beta_n`` the length of the liquid-air interface of cell ``n`` and
``eps = c_e tau_m / tau_e``.  A cell dries when its meniscus touches the substrate (the
meniscus model's ``touchdown``; the liquid would split into corner drops) or its volume
reaches zero: a terminal event.  The meniscus returns zero moment and zero interface for
such a cell, so the step that crosses the event integrates the true discontinuous right-hand
side under error control (inside that step the cell's volume keeps its last wet rate, so the
implicit stage equations have a solution); the event time is then located by bisection on the
step's dense output to ``event_tol``, the cell is marked dry for good, its remaining volume is
recorded (``touchdown_volume``) and set to 0, and the stepper is restarted.
:func:`evaporation_rate` gives ``eps`` such that the vertical array of uniform cells dries
in a prescribed time.

Integration
-----------
Stiff implicit integration (scipy's Radau or BDF steppers, or SUNDIALS CVODE, driven step by
step through their public interfaces, :mod:`elastocap.lamellae.stepper`) with the
sparse Jacobian ``[[-I + dM/dtheta / k_b, dM/dV / k_b], [-eps ds/dtheta, -eps ds/dV]]``
(cyclic tridiagonal blocks).  The integration runs in fixed segments (``segment_length``);
the stepper is restarted at every segment boundary from the saved ``(t, y, wet, h)`` (``h``
the last accepted step, the restart's first step) so a run resumed from a checkpoint at a
boundary reproduces the uninterrupted run bit for bit.  Every restart (segment boundary,
drying, contact) is a fresh stepper at order 1: no private state of the library is carried.

Meniscus case switches (pinned <-> slid) are continuous in the moment (the cell energy is a
minimum over the wetted length subject to ``l <= 1``, so ``M = -dE/dtheta`` is continuous by
the envelope theorem; only the stiffness jumps).  By default the error-controlled step
handles the kink; with ``locate_case_switches`` every switch is located by bisection of the
case on the dense output and the step is restarted at it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Callable, Optional

import numpy as np

from elastocap.errors import ConvergenceError, ElastocapError, PhysicalLimitError  # noqa: F401
from elastocap.lamellae.array_model import (  # noqa: F401 (public here too)
    NARROW_ARC, ROOT_TOL_RELAX, TERMINAL_CASE_NAMES, ArrayModel, _default_backend, _jacobian_pattern, tip_gaps)
from elastocap.lamellae.eom import plate_rates  # noqa: F401
from elastocap.lamellae.evaporation import EvaporationRate, evaporation_rate  # noqa: F401 (public here too)
from elastocap.lamellae.observables import _BackgroundObservables, _wet_on_grid, observables  # noqa: F401

# ------------------------------------------------------------------------------------------
# integrator
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IntegratorSettings:
    """Accuracy knobs (names as in ``pipeline.config.SolverConf`` where they exist)."""

    method: str = "Radau"  #: "Radau" or "BDF" (scipy), "CVODE" (SUNDIALS via scikit-sundae, optional)
    rtol: float = 1e-6
    atol: float = 1e-9
    max_step: float = 10.0  #: tau_m (the error control sets the step wherever anything happens)
    event_tol: float = 1e-9  #: time tolerance of located events, tau_m
    output_dt: float = 0.25  #: tau_m
    segment_length: float = 50.0  #: tau_m between stepper restarts / checkpoint boundaries
    locate_case_switches: bool = False  #: restart the step at every meniscus case switch
    #: tips this close (units L) to the neighbouring plate are in contact (the contact distance
    #: g_0 of :mod:`elastocap.lamellae.contact`)
    contact_gap: float = 1e-6
    #: True: contacts are unilateral constraints and the run goes on through contact and release;
    #: False: the run stops at the first contact (status "contact"), the model before contact mechanics
    contact_mechanics: bool = True
    first_step: Optional[float] = None

    @classmethod
    def from_mapping(cls, m, **overrides) -> "IntegratorSettings":
        """Pick the known keys from a mapping (a SolverConf DictConfig) plus overrides."""
        kw = {}
        for f in fields(cls):
            if f.name in overrides:
                kw[f.name] = overrides[f.name]
            else:
                try:
                    v = m.get(f.name) if hasattr(m, "get") else None
                except Exception:  # omegaconf struct access of an unknown key
                    v = None
                if v is not None:
                    kw[f.name] = v
        if "method" in kw:
            kw["method"] = str(kw["method"])
        return cls(**kw)


@dataclass
class Trajectory:
    """Output of :func:`integrate` on the output grid (rows: times)."""

    t: np.ndarray
    theta: np.ndarray
    V: np.ndarray
    wet: np.ndarray
    case: np.ndarray
    L_wet_left: np.ndarray
    L_wet_right: np.ndarray
    arc_length: np.ndarray
    half_angle: np.ndarray  #: meniscus half-angle beta (> 0 sagging), per cell
    radius: np.ndarray  #: meniscus radius, per cell
    max_rate: np.ndarray  #: max_n |dtheta_n/dt| at each output time
    energy: np.ndarray  #: E_total at each output time
    dry_time: np.ndarray  #: per cell, NaN while wet
    touchdown_volume: np.ndarray  #: per cell, volume left when it dried (NaN while wet)
    status: str  #: "t_end", "steady", "all_dry", "contact"
    t_stop: float
    stats: dict = field(default_factory=dict)
    #: cells whose plates touch at the stop, and their gaps (units L)
    contact_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    contact_gaps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (T, N) the contact set on the output grid (cell n's tips touch), and the contact force
    #: per unit depth / sigma (> 0 compressive, < 0 held by adhesion; NaN where no contact)
    in_contact: Optional[np.ndarray] = None
    contact_force: Optional[np.ndarray] = None
    n_contact_events: int = 0
    n_release_events: int = 0


class _Rhs:
    """f(t, y) for the stepper, with counters and a cache of the last cell state."""

    def __init__(self, model: ArrayModel, wet: np.ndarray, contact=None):
        self.model, self.wet, self.n = model, wet, model.n
        self.contact = contact if (contact is not None and len(contact)) else None
        self.sealed = None if self.contact is None else self.contact.mask()
        #: per cell the contact side of a closed cell (liquid sealed below touching tips), -1 else
        self.closed = None if self.contact is None or not self.contact.closed.any() else self.contact.closed_sides()
        self.nfev = self.njev = 0
        self.failed = 0
        self.last_y = None
        self.last_case = None
        self.terminal = model.terminal_cases
        self.last_rate = np.zeros(model.n)

    def __call__(self, t, y):
        n = self.n
        self.nfev += 1
        try:
            dth, dV, st = self.model.rates(y[:n], y[n:], self.wet, self.sealed, self.closed)
            if self.contact is not None:
                dth, _ = self.contact.project_rates(y[:n], dth)
        except (ElastocapError, ArithmeticError, ValueError) as err:  # no meniscus: let the step shrink
            self.failed += 1
            self.last_error = err
            return np.full(2 * n, np.nan)
        case = np.asarray(st.case)
        if self.model.eps:
            # A cell still marked wet whose meniscus reports dry/touchdown (a stage state of the step
            # that crosses the event) keeps evaporating at its last wet rate: the volume equation
            # stays continuous, so the implicit solve has a solution on both sides of the event
            # (with dV/dt jumping to 0 it has none for steps across it and the step size collapses).
            # The step is then ended and the cell marked dry at the located event time.
            term = self.wet & self.model.is_terminal(case)
            live = self.wet & ~term
            self.last_rate[live] = dV[live]
            if term.any():
                dV = dV.copy()
                dV[term] = self.last_rate[term]
        self.last_y, self.last_case = y.copy(), case
        return np.concatenate([dth, dV])

    def case_at(self, y):
        """Cases at state y (from the cache when the stepper's last evaluation was there)."""
        if self.last_y is not None and np.array_equal(self.last_y, y):
            return self.last_case
        n = self.n
        return np.asarray(self.model.cells(y[:n], y[n:], self.wet, self.closed).case)

    def jac(self, t, y):
        """Jacobian at y; where there is no meniscus at y (a predictor state with crossing
        plates, say), the Jacobian at the last state the right-hand side was evaluated at
        (it only steers the Newton iteration; the residual decides convergence)."""
        self.njev += 1
        n = self.n
        at = y
        try:
            J = self.model.jacobian(y[:n], y[n:], self.wet, self.sealed, self.closed)
        except (ElastocapError, ArithmeticError, ValueError):
            if self.last_y is None:
                raise
            at = self.last_y
            try:
                J = self.model.jacobian(at[:n], at[n:], self.wet, self.sealed, self.closed)
            except (ElastocapError, ArithmeticError, ValueError):
                if getattr(self, "last_J", None) is None:  # (its difference bumps leave the states too)
                    raise
                return self.last_J
        if self.contact is not None:
            try:
                u, _, _ = self.model.rates(at[:n], at[n:], self.wet, self.sealed, self.closed)
            except (ElastocapError, ArithmeticError, ValueError):
                u = None
            J = self.contact.project_jacobian(at[:n], J, n, u)
        self.last_J = J
        return J

    def contact_forces(self, y):
        """(contact force per depth / sigma, foot positions) of the active contacts at state y."""
        n = self.n
        dth, _, _ = self.model.rates(y[:n], y[n:], self.wet, self.sealed, self.closed)
        lam, _, _, foot = self.contact.multipliers(y[:n], dth, stabilised=False)
        return self.model.k_b * lam, foot


def _make_stepper(settings: IntegratorSettings, rhs: _Rhs, t0, y0, t_bound, h):
    """A fresh stepper (:mod:`elastocap.lamellae.stepper`, public library APIs only) from
    ``(t0, y0)`` to ``t_bound``, its first step ``h`` (the last accepted step) where known."""
    from elastocap.lamellae import stepper

    return stepper.make(settings.method, rhs, rhs.jac, t0, y0, t_bound, rtol=settings.rtol, atol=settings.atol,
                        max_step=settings.max_step, first_step=h, pattern=_jacobian_pattern(rhs.n))


def _locate_terminal(model, sol, cells, t_a, t_b, tol, closed=None):
    """Per-cell first times in (t_a, t_b] at which the dense output is dry or touching down
    (a closed cell, ``closed[cell] >= 0``: its volume reaches 0)."""
    sealed = np.zeros(cells.size, bool) if closed is None else closed.mask[cells]
    n = model.n
    a = np.full(cells.size, float(t_a))
    b = np.full(cells.size, float(t_b))
    cols = np.arange(cells.size)
    while np.max(b - a) > tol:
        m = 0.5 * (a + b)
        ym = np.asarray(sol(m), float).reshape(2 * n, cells.size)
        th_l, th_r, v = ym[cells, cols], ym[(cells + 1) % n, cols], ym[n + cells, cols]
        c = np.asarray(model._menisc("cell_state", th_l, th_r, np.where(sealed, 0.0, v)).case)
        hit = (model.is_terminal(c) & ~sealed) | (v <= 0)
        b = np.where(hit, m, b)
        a = np.where(hit, a, m)
    return b


def _locate_switch(model, sol, t_a, t_b, c_a, c_b, wet, tol):
    """Earliest meniscus case switch in (t_a, t_b) (bisection on the case); None if none."""
    n = model.n
    sw = np.flatnonzero(c_a != c_b)
    if sw.size == 0:
        return None
    a, b = float(t_a), float(t_b)
    while b - a > tol:
        m = 0.5 * (a + b)
        ym = np.asarray(sol(m), float)
        cm = np.asarray(model.cell_subset(ym[:n], model.effective_volume(ym[n:], wet), sw).case)
        if np.any(cm != c_a[sw]):
            b = m
        else:
            a = m
    if b >= t_b - tol:  # the switch is at the step end: nothing to cut
        return None
    return b


def integrate(model: ArrayModel, theta0, V0, t_end: float, settings: IntegratorSettings | None = None, *,
              wet0=None, steady: Optional[Callable] = None, stop_when_dry: Optional[float] = None,
              progress: Optional[Callable[[float], None]] = None, checkpoint: Any = None,
              resume: bool = False, segment_check: Optional[Callable] = None) -> Trajectory:
    """Integrate the plate array from ``(theta0, V0)`` at t = 0 to ``t_end`` (tau_m).

    Drying is terminal per cell: when a wet cell's meniscus reaches the substrate
    (``touchdown``) or its volume reaches 0, the time is located on the step's dense output
    to ``event_tol`` (recorded in ``dry_time``), the remaining volume is recorded in
    ``touchdown_volume`` and set to 0, and the stepper is restarted with the cell dry for good.
    The meniscus model itself returns zero moments and zero interface length for such a cell
    (``on_touchdown="zero"``), so the step that crosses the event is the error-controlled
    integration of the true, discontinuous right-hand side, not of a smoothed one.

    Parameters
    ----------
    model : ArrayModel
    theta0, V0 : array (N,)
        Initial tilts (rad) and cell volumes (units L^2).
    t_end : float
        Time limit (tau_m).
    settings : IntegratorSettings
    wet0 : bool array, optional
        Initially wet cells (default: ``V0 > 0``).
    steady : callable, optional
        ``steady(t, theta, V, wet, max_rate) -> bool``, evaluated at the output times of each
        finished segment; the run stops at the first output time where it holds ("steady").
    stop_when_dry : float, optional
        Stop this long (tau_m) after the last cell has dried (status "all_dry").
    progress : callable, optional
        Called with the current time after each step.
    segment_check : callable, optional
        ``segment_check(t, theta, V, wet) -> str | None`` at each plain segment boundary (the
        current state only, cheap); a string ends the run with that status (e.g. "trapped").
    checkpoint : object, optional
        Duck-typed checkpointer (``due()``, ``save(state, meta)``, ``load()``); saved at
        segment boundaries when due.
    resume : bool
        Continue from ``checkpoint.load()`` if it returns a state.

    Returns
    -------
    Trajectory

    Raises
    ------
    ConvergenceError
        If the stepper fails (step size underflow); the partial trajectory is attached as
        ``err.trajectory``.
    """
    s = settings or IntegratorSettings()
    n = model.n
    wet = (np.asarray(V0) > 0) if wet0 is None else np.asarray(wet0, bool).copy()
    wet_init = wet.copy()
    y = np.concatenate([np.asarray(theta0, float), np.where(wet, np.asarray(V0, float), 0.0)])
    dt_out = float(s.output_dt)
    t_grid = dt_out * np.arange(int(np.floor(t_end / dt_out + 1e-9)) + 1)
    seg = max(float(s.segment_length), dt_out)
    stats = dict(n_steps=0, n_restarts=0, n_dry_events=0, n_switch_events=0, nfev=0, njev=0, n_segments=0,
                 n_failed_rhs=0, n_contact_events=0, n_release_events=0, n_side_switches=0,
                 n_closed_cells=0)
    from elastocap.lamellae.contact import ContactSet

    cset = ContactSet(n, model.d, s.contact_gap)
    n_closing = np.zeros(n, int)  #: contacts closed per cell (chatter guard, MAX_CLOSINGS)
    armed = np.ones(n, bool)  #: free cells that may close a contact (a just-opened one once its gap grew)
    g_rel = np.zeros(n)  #: per cell not armed: its largest gap since its contact opened (_returning)
    if s.contact_mechanics:  # tips that start in contact
        g0 = tip_gaps(y[:n], model.d)
        if np.any(g0 < _detect_gap(s)):
            cset = cset.add(np.flatnonzero(g0 < _detect_gap(s)), y[:n])
    out_t, out_y = [0.0], [y.copy()]
    out_c = [cset]
    dry_time = np.where(wet, np.nan, 0.0)
    td_volume = np.where(wet, np.nan, 0.0)
    t, h = 0.0, s.first_step
    loaded = checkpoint.load() if (checkpoint is not None and resume) else None
    if loaded is not None:
        st, meta = loaded
        t, y, h = float(st["t"]), np.asarray(st["y"], float).copy(), float(st["h"])
        wet, wet_init = np.asarray(st["wet"], bool).copy(), np.asarray(st["wet_init"], bool).copy()
        dry_time = np.asarray(st["dry_time"], float).copy()
        td_volume = np.asarray(st["touchdown_volume"], float).copy()
        out_t = [float(v) for v in np.asarray(st["out_t"])]
        out_y = [r.copy() for r in np.asarray(st["out_y"], float)]
        if "contact_cells" in st:
            cset = ContactSet(n, model.d, s.contact_gap, np.asarray(st["contact_cells"], np.intp),
                              np.asarray(st["contact_side"], np.int8),
                              closed=np.asarray(st["contact_closed"], bool) if "contact_closed" in st else None,
                              shift=np.asarray(st["contact_shift"], float) if "contact_shift" in st else None,
                              foot=np.asarray(st["contact_foot"], bool) if "contact_foot" in st else None)
        out_c = _contact_sets_from_masks(np.asarray(st["out_contact"], bool), cset) if "out_contact" in st \
            else [cset] * len(out_t)
        stats.update({k: int(v) for k, v in zip(meta.get("stats_keys", []), np.asarray(st["stats"]))})
    n_checked = len(out_t)
    status, t_stop = "t_end", float(t_end)

    def t_limit():
        if stop_when_dry is not None and not wet.any():
            return min(float(t_end), float(np.nanmax(dry_time)) + float(stop_when_dry))
        return float(t_end)

    def emit(sol, t_b):
        j = len(out_t)
        k = j
        while k < t_grid.size and t_grid[k] <= t_b + 1e-12 * max(1.0, t_b):
            k += 1
        if k > j:
            ys = np.asarray(sol(t_grid[j:k]), float).T.reshape(k - j, 2 * n)
            out_t.extend(float(v) for v in t_grid[j:k])
            out_y.extend(r.copy() for r in ys)
            out_c.extend([cset] * (k - j))

    contact, contact_gap = np.zeros(0, int), np.zeros(0)
    background = _BackgroundObservables(model, wet_init) if _BackgroundObservables.wanted(model) else None
    try:
        while t < t_limit() - 1e-12 * max(1.0, t_end):
            seg_end = min(t_limit(), (np.floor(t / seg + 1e-9) + 1) * seg)
            rhs = _Rhs(model, wet, cset)
            stepper = _make_stepper(s, rhs, t, y, seg_end, h)
            stats["n_segments"] += 1
            c_old = rhs.case_at(y) if s.locate_case_switches else None
            cut = False
            while stepper.status == "running":
                if background is not None:
                    background.feed(out_t, out_y, dry_time)
                t_old = stepper.t
                stepper.step()
                if stepper.status == "failed":  # a failed step is a failure, whatever the tip gaps
                    last = getattr(rhs, "last_error", None)
                    g_now = tip_gaps(y[:n], model.d)
                    raise ConvergenceError(f"time stepping failed at t = {t_old:.6g} tau_m (smallest tip gap "
                                           f"{np.min(g_now):.3g} L): "
                                           f"{last if last is not None else 'step size underflow'}")
                stats["n_steps"] += 1
                t_new, y_new, sol = stepper.t, stepper.y, stepper.dense_output()
                g_new = tip_gaps(y_new[:n], model.d)
                if s.contact_mechanics:  # --- contacts close or open: events, the step is cut there
                    armed |= g_new > _arm_gap(model, s)  # (CLOSE_GAP: no re-capture at once)
                    g_rel = np.where(armed, 0.0, np.maximum(g_rel, g_new))
                    t_ev = _contact_event(model, rhs, cset, sol, t_old, t_new, g_new, s, armed, g_rel)
                    if t_ev is not None:
                        y = np.asarray(sol(t_ev), float).copy()
                        c_ev = np.asarray(model.cells(y[:n], y[n:], wet, rhs.closed).case)
                        newly = np.flatnonzero(wet & (model.is_terminal(c_ev) | (y[n:] <= 0)))
                        if newly.size:  # cells that dried before the contact event
                            ts = _locate_terminal(model, sol, newly, t_old, t_ev, s.event_tol, rhs.closed)
                            td_volume[newly] = np.maximum(np.asarray(sol(ts), float).reshape(
                                2 * n, newly.size)[n + newly, np.arange(newly.size)], 0.0)
                            wet = wet.copy()
                            wet[newly] = False
                            y[n + newly] = 0.0
                            dry_time[newly] = ts
                            stats["n_dry_events"] += int(newly.size)
                        emit(sol, t_ev)
                        if len(cset):
                            F, foot = rhs.contact_forces(y)
                            gone = cset.cells[F < -model.pull_off]
                            slid = cset.cells[_slid(cset, y, foot) & ~(F < -model.pull_off)]
                            if gone.size:  # pulled apart: the contact opens
                                cset = cset.remove(gone)
                                armed[gone] = False  # re-armed once the gap exceeds the contact distance
                                g_rel[gone] = 0.0
                                stats["n_release_events"] += int(gone.size)
                            if slid.size:  # the touching tip slid past the other's tip: the other tip
                                cset = cset.switch_side(slid, y[:n])  # now touches (new side)
                                stats["n_side_switches"] = stats.get("n_side_switches", 0) + int(slid.size)
                        g_ev = tip_gaps(y[:n], model.d)
                        new_c = np.flatnonzero(~cset.mask() & (g_ev < _detect_gap(s, armed)))
                        new_c = _captured(model, new_c, cset, g_ev, c_ev, wet, armed, s, g_rel, y[:n])
                        if new_c.size:
                            # a meniscus pinned between the touching tips closes the cell over its
                            # liquid (contact.closed_cell), and so does a wedge (_wedge); any other
                            # slid one stays below the contact
                            closes = wet[new_c] & (np.isin(c_ev[new_c], _pinned_cases(model))
                                                   | _wedge(model, c_ev, y[:n])[new_c])
                            if closes.any() and not np.isfinite(model.depth):
                                raise ConvergenceError(
                                    f"tips touch at t = {t_ev:.6g} tau_m in cell(s) {new_c[closes][:8].tolist()} with "
                                    f"the meniscus pinned between them: the closed cell needs the depth W/L of the "
                                    f"lamellae (ArrayModel.depth, geometry.W), its moment grows like 1/gap without it "
                                    f"(solver.contact_mechanics=false stops there with stop_reason = contact)")
                            cset = _close_contacts(model, cset, new_c, closes, y, wet, rhs.closed)
                            n_closing[new_c] += 1
                            if n_closing.max() > MAX_CLOSINGS:
                                bad = np.flatnonzero(n_closing > MAX_CLOSINGS)
                                raise ConvergenceError(
                                    f"contact chatter at t = {t_ev:.6g} tau_m: cell(s) {bad[:8].tolist()} closed and "
                                    f"opened more than {MAX_CLOSINGS} times (tips nearly touching with a pinned "
                                    f"meniscus between them; docs/errata/lamellae.md section 12)")
                            stats["n_closed_cells"] = stats.get("n_closed_cells", 0) + int(closes.sum())
                            stats["n_contact_events"] += int(new_c.size)
                        stats["n_restarts"] += 1
                        t, cut = float(t_ev), True
                        break
                elif np.min(g_new) < s.contact_gap:  # --- plates touch: the run ends there
                    t_c = _locate_contact(model.d, sol, t_old, t_new, s.contact_gap, s.event_tol)
                    emit(sol, t_c)
                    y = np.asarray(sol(t_c), float).copy()
                    if t_c > out_t[-1] + 1e-12 * max(1.0, t_c):  # the contact state ends the output
                        out_t.append(float(t_c))
                        out_y.append(y.copy())
                        out_c.append(cset)
                    g_c = tip_gaps(y[:n], model.d)
                    contact = np.flatnonzero(g_c <= max(s.contact_gap, np.min(g_c)) * (1 + 1e-9))
                    contact_gap = g_c[contact]
                    status, t_stop, t = "contact", float(t_c), float(t_c)
                    raise _Stop
                if t_new < seg_end:  # a step not truncated by the segment end: the next restart's first step
                    h = float(stepper.step_size)
                # the stepper's last evaluation is at (or within the Newton tolerance of) y_new: its
                # cases flag the cells that dried during the step; the time itself is located below
                c_new = rhs.case_at(y_new) if s.locate_case_switches else rhs.last_case
                if c_new is None:
                    c_new = rhs.case_at(y_new)
                newly = np.flatnonzero(wet & (model.is_terminal(c_new) | (y_new[n:] <= 0)))
                if newly.size:  # --- cells dry out: terminal events
                    ts = _locate_terminal(model, sol, newly, t_old, t_new, s.event_tol, rhs.closed)
                    emit(sol, t_new)
                    y = y_new.copy()
                    td_volume[newly] = np.asarray(sol(ts), float).reshape(2 * n, newly.size)[n + newly,
                                                                                          np.arange(newly.size)]
                    td_volume[newly] = np.maximum(td_volume[newly], 0.0)
                    wet = wet.copy()
                    wet[newly] = False
                    y[n + newly] = 0.0
                    dry_time[newly] = ts
                    stats["n_dry_events"] += int(newly.size)
                    if hasattr(stepper, "set_dry") and stepper.status == "running":  # a one-step method:
                        rhs.wet = wet  # the event is applied in place, no restart (multirate.py)
                        stepper.set_dry(newly, y)
                        t = t_new
                        continue
                    stats["n_restarts"] += 1
                    t, cut = t_new, True
                    break
                if s.locate_case_switches:
                    t_cut = _locate_switch(model, sol, t_old, t_new, c_old, c_new, wet, s.event_tol)
                    if t_cut is not None:
                        emit(sol, t_cut)
                        y = np.asarray(sol(t_cut), float).copy()
                        stats["n_switch_events"] += 1
                        stats["n_restarts"] += 1
                        t, cut = t_cut, True
                        break
                    c_old = c_new
                emit(sol, t_new)
                t, y = t_new, y_new.copy()
                if progress is not None:
                    progress(t)
            stats["nfev"] += rhs.nfev
            stats["njev"] += rhs.njev
            stats["n_failed_rhs"] += rhs.failed
            if cut:
                continue
            if segment_check is not None:
                why = _call_segment_check(segment_check, t, y[:n], y[n:], wet, cset)
                if why:
                    status, t_stop = str(why), float(t)
                    break
            if steady is not None and len(out_t) > n_checked:
                k = _first_steady(model, out_t, out_y, dry_time, wet_init, n_checked, steady, out_c)
                n_checked = len(out_t)
                if k is not None:
                    del out_t[k + 1:], out_y[k + 1:], out_c[k + 1:]
                    status, t_stop = "steady", out_t[k]
                    break
            if checkpoint is not None and t < t_limit() - 1e-12 and checkpoint.due():
                keys = sorted(stats)
                state = {"t": np.array(t), "y": y, "wet": wet, "wet_init": wet_init,
                         "h": np.array(h if h else np.nan), "dry_time": dry_time,
                         "touchdown_volume": td_volume, "out_t": np.array(out_t), "out_y": np.array(out_y),
                         "stats": np.array([float(stats[k]) for k in keys]),
                         "contact_cells": cset.cells, "contact_side": cset.side, "contact_closed": cset.closed,
                         "contact_shift": cset.shift, "contact_foot": cset.foot,
                         "out_contact": np.array([c.mask() for c in out_c])}
                checkpoint.save(state, {"stats_keys": keys, "t": float(t)})
    except _Stop:
        stats["nfev"] += rhs.nfev
        stats["njev"] += rhs.njev
        stats["n_failed_rhs"] += rhs.failed
    except ElastocapError as err:  # no convergence, or plates crossing: keep what was computed
        err.trajectory = _finish(model, out_t, out_y, dry_time, td_volume, wet_init, "failed", t, stats,
                                 background, out_c)
        raise
    except BaseException:
        if background is not None:
            background.close()
        raise
    stats["n_meniscus_retries"] = model.retries
    if status == "t_end":
        if stop_when_dry is not None and not wet.any() and t_limit() < t_end:
            status = "all_dry"
        t_stop = float(t)
    tr = _finish(model, out_t, out_y, dry_time, td_volume, wet_init, status, t_stop, stats, background, out_c)
    if s.contact_mechanics:
        contact = out_c[-1].cells
        contact_gap = tip_gaps(np.asarray(out_y[-1])[:n], model.d)[contact]
    tr.contact_cells, tr.contact_gaps = np.asarray(contact, int), np.asarray(contact_gap, float)
    tr.n_contact_events, tr.n_release_events = stats["n_contact_events"], stats["n_release_events"]
    return tr


def _pinned_cases(model) -> np.ndarray:
    """Meniscus case codes pinned at both tips (names "pinned_..." of the backend's CASES)."""
    return np.array([c for c, nm in model.backend.CASES.items() if str(nm).startswith("pinned")], int)


#: a run fails when one cell's contact has closed more often than this (closing and opening
#: again at once: chatter, which an event-driven integrator cannot carry on through)
MAX_CLOSINGS = 200

#: tip gap (units L) below which a free cell with a pinned meniscus closes over its liquid
#: (:func:`_captured`); the constraint then brings its tips to the contact distance in TAU_C
CLOSE_GAP = 1e-3


def _captured(model, new_c, cset, g_ev, c_ev, wet, armed, s, g_rel=None, theta=None):
    """The cells that close at a contact event: those at the contact distance, and every armed
    free cell with a pinned meniscus and a gap below CLOSE_GAP.  Why: a pinned meniscus pulls
    nearly touching tips together with a moment ~ 1/gap (its stiffness ~ 1/gap^2), so such a cell
    goes from CLOSE_GAP to the contact distance within a time ~ gap^2 that the stepper cannot
    resolve (steps below the time resolution; in a periodic array many cells do so within
    round-off of one another).  Over that last 1e-3 L the 2-D meniscus holds ~gap^2 of liquid,
    less than the sag of the end menisci that take over in the closed cell (section 12).  The same
    for a wedge (:func:`_wedge`), whose liquid the contact seals in the same way."""
    if not np.isfinite(model.depth):  # no closed cells without the depth (their end menisci)
        return new_c
    free = ~cset.mask() & wet & (np.isin(c_ev, _sagging_cases(model))
                                 | (False if theta is None else _wedge(model, c_ev, theta)))
    near = np.flatnonzero(free & ((armed & (g_ev < max(CLOSE_GAP, float(s.contact_gap))))
                                  | _returning(s, armed, g_rel, g_ev)))
    return np.union1d(new_c, near)


def _close_contacts(model, cset, new_c, closes, y, wet, closed_now):
    """``cset`` with contacts at ``new_c``; those with ``closes`` close their cell over its liquid,
    starting at the pressure of the pinned meniscus they replace (contact.closing_shift)."""
    from elastocap.lamellae.contact import FOOT, closing_shift, contact_side

    n = model.n
    shift = np.zeros(new_c.size)
    foot = np.zeros(new_c.size, bool)
    if closes.any():
        c = new_c[closes]
        st = model.cells(y[:n], y[n:], wet, closed_now)
        side = contact_side(y[c], y[(c + 1) % n], model.d)
        wedge = _wedge(model, np.asarray(st.case), y[:n])[c]  # sealed over a slid meniscus: wet to the foot
        frac = np.full(c.size, np.nan)
        if model.ends and wedge.any():
            from elastocap.lamellae.ends import column_fraction

            w_ = c[wedge]
            frac[wedge] = column_fraction(model, y[w_], y[(w_ + 1) % n], y[n + w_])
        shift[closes] = closing_shift(y[c], y[(c + 1) % n], y[n + c], -np.asarray(st.curvature)[c], model.d,
                                      model.alpha, model.depth, side + FOOT * wedge, model.ends, frac)
        foot[closes] = wedge
    return cset.add(new_c, y[:n], closed=closes, shift=shift, foot=foot)


def _arm_gap(model, s) -> float:
    """Gap past which a cell whose contact opened may close again at CLOSE_GAP."""
    return max(float(s.contact_gap), 2.0 * CLOSE_GAP)


def _returning(s, armed, g_rel, g):
    """Cells whose contact opened and that come back before they are re-armed: the gap, having
    grown past twice the contact distance, falls below half its largest value since the opening
    (a released cell whose tips the meniscus pulls together again; without this such a cell
    reaches the stiff wall of its full pinned meniscus, V = A_chord, and no step crosses it)."""
    if g_rel is None:
        return np.zeros(np.shape(armed), bool)
    return ~armed & (g_rel > 2.0 * float(s.contact_gap)) & (g < 0.5 * g_rel)


def _wedge(model, case, theta) -> np.ndarray:
    """Per cell: the meniscus is pinned on one tip and slid down the other plate, and that tip is
    the one that nears the other plate (its foot the lower, contact.contact_side): the liquid runs
    up a wedge between the tip and that face, to a contact line a gap/tan(alpha) above the foot,
    and the contact seals it (the arc ~ gap/sin(alpha) and the wedge's liquid ~ gap^2 vanish
    there, as a pinned sag does; docs/errata/lamellae.md section 12)."""
    from elastocap.lamellae.contact import contact_side

    on_a_codes, on_b_codes = _slid_one_codes(model.backend)
    case = np.asarray(case)
    on_b = np.zeros(case.shape, bool)  # slid on plate n+1, pinned on n
    on_a = np.zeros(case.shape, bool)  # slid on plate n, pinned on n+1
    for k in on_b_codes:  # (two codes each: cheaper than np.isin, which sorts)
        on_b |= case == k
    for k in on_a_codes:
        on_a |= case == k
    out = on_a | on_b
    c = np.flatnonzero(out)
    if c.size:  # the side only where it matters (every step calls this)
        side = contact_side(theta[c], theta[(c + 1) % theta.size], model.d)
        out[c] = (on_b[c] & (side == 0)) | (on_a[c] & (side == 1))
    return out


def _slid_one_codes(backend):
    """(codes slid on plate n only, codes slid on plate n+1 only) of a meniscus backend."""
    names = {str(nm): c for c, nm in backend.CASES.items()}
    return ([names[k] for k in ("slid_left", "line_slid_left") if k in names],
            [names[k] for k in ("slid_right", "line_slid_right") if k in names])


def _sagging_cases(model) -> np.ndarray:
    """The pinned, sagging meniscus case (its suction pulls the tips together)."""
    return np.array([c for c, nm in model.backend.CASES.items() if str(nm) == "pinned_concave_up"], int)


def _detect_gap(s: IntegratorSettings, armed=None):
    """Tip gap below which a new contact closes: just under the contact distance, so that a
    contact just opened at the contact distance does not close again at once; half of it for a
    cell whose contact opened and whose gap has not yet grown past the contact distance."""
    g = float(s.contact_gap) * (1.0 - 1e-3)
    return g if armed is None else np.where(armed, g, 0.5 * float(s.contact_gap))


#: a touching tip's foot must pass the other plate's tip by this much (units L) before the contact
#: switches side (:func:`_slid`): two tips that meet nearly corner on corner (the centre cell of
#: a symmetric bundle) otherwise switch at every step as round-off moves the feet about 1; the
#: rounded edges of the tips (radius h/2 = 0.125 L in the default geometry) make the contact point
#: of two corners uncertain by far more than this
SLIDE_TOL = 1e-3


def _slid(cset, y, foot):
    """Per active contact: the touching tip slid past the other's tip (its foot beyond 1) onto
    a face on which the other tip now rests (that tip's foot within the face).  Two tips that
    meet corner on corner (both feet past 1 by the contact distance) keep their side."""
    from elastocap.lamellae.contact import face_gaps

    n = cset.n
    _, sA, _, sB = face_gaps(y[cset.cells], y[(cset.cells + 1) % n], cset.d)
    other = np.where(cset.side == 0, sB, sA)
    return (foot > 1.0 + SLIDE_TOL) & (other <= 1.0)


def _max_detect_gap(s: IntegratorSettings, g_rel=None) -> float:
    """An upper bound of every detection gap :func:`_contact_event` may use (the contact
    distance, CLOSE_GAP, half the largest gap of a released cell): no free cell closes in a
    step that ends with every tip gap at or above it."""
    bound = max(float(s.contact_gap), CLOSE_GAP)
    return bound if g_rel is None or not np.size(g_rel) else max(bound, 0.5 * float(np.max(g_rel)))


def _contact_event(model, rhs, cset, sol, t_a, t_b, g_b, s, armed, g_rel=None):
    """Earliest time in (t_a, t_b] at which a free cell's tip gap drops below the detection gap
    or an active contact opens (its force below -pull_off, or the touching tip slid past the
    other's tip); None if neither happens in the step.  Bisection on the dense output."""
    n = model.n
    if not len(cset) and float(np.min(g_b)) >= _max_detect_gap(s, g_rel):
        return None  # Speed: no contact to open, every gap above every detection gap (the common step)
    free = ~cset.mask()
    det = np.broadcast_to(_detect_gap(s, armed), (n,))
    if s.contact_mechanics and rhs.last_case is not None and np.isfinite(model.depth):  # close at CLOSE_GAP
        sag = rhs.wet & (np.isin(rhs.last_case, _sagging_cases(model))
                         | _wedge(model, rhs.last_case, np.asarray(sol(t_b), float)[:n]))
        det = np.where(armed & sag, max(CLOSE_GAP, float(s.contact_gap)), det)
        if g_rel is not None:  # released cells coming back (_returning)
            det = np.where(~armed & sag & (g_rel > 2.0 * float(s.contact_gap)), np.maximum(det, 0.5 * g_rel), det)
    det = det[free]
    closes = bool(np.any(g_b[free] < det))
    opens = False
    if len(cset):
        F, foot = rhs.contact_forces(np.asarray(sol(t_b), float))
        opens = bool(np.any((F < -model.pull_off) | _slid(cset, np.asarray(sol(t_b), float), foot)))
    if not (closes or opens):
        return None

    def hit(tm):
        y = np.asarray(sol(tm), float)
        if np.any(tip_gaps(y[:n], model.d)[free] < det):
            return True
        if len(cset):
            F, foot = rhs.contact_forces(y)
            return bool(np.any((F < -model.pull_off) | _slid(cset, y, foot)))
        return False

    a, b = float(t_a), float(t_b)
    while b - a > s.event_tol:
        m = 0.5 * (a + b)
        if hit(m):
            b = m
        else:
            a = m
    return b


def _contact_sets_from_masks(masks, last):
    """ContactSets per output frame from saved masks (a resumed run's output; sides from ``last``
    where they are known, else 0: only the mask is used for finished frames)."""
    from elastocap.lamellae.contact import ContactSet

    out = []
    for m in masks:
        cells = np.flatnonzero(m)
        side = np.array([last.side[np.searchsorted(last.cells, c)] if c in last.cells else 0 for c in cells],
                        np.int8)
        out.append(ContactSet(last.n, last.d, last.g0, cells, side))
    return out


def _constrained(model, theta, rate, cset):
    """(constrained rates, contact forces / sigma per cell, NaN where no contact) of one frame."""
    F = np.full(model.n, np.nan)
    if not len(cset):
        return rate, F
    proj, lam = cset.project_rates(theta, rate)
    F[cset.cells] = model.k_b * lam
    return proj, F


def _closed_grid(out_c):
    """(T, N) contact sides of the closed cells of each frame's ContactSet (-1 elsewhere), or
    None when no frame has a closed cell."""
    if not out_c or not any(c.closed.any() for c in out_c):
        return None
    from elastocap.lamellae.contact import Closed

    cs = [c.closed_sides() for c in out_c]
    return Closed(np.array([c.side for c in cs]), np.array([c.shift for c in cs]))


def _call_segment_check(check, t, theta, V, wet, cset):
    """``check(t, theta, V, wet)``, with ``closed=`` (per cell, the contact side of a closed
    cell, -1 else) when it takes that keyword."""
    import inspect

    try:
        takes = "closed" in inspect.signature(check).parameters
    except (TypeError, ValueError):
        takes = False
    return check(t, theta, V, wet, closed=cset.closed_sides()) if takes else check(t, theta, V, wet)


class _Stop(Exception):
    """Internal: a terminal state of the whole run (contact) was reached."""


def _locate_contact(d, sol, t_a, t_b, gap, tol):
    """First time in (t_a, t_b] at which the smallest tip gap of the dense output is below ``gap``."""
    a, b = float(t_a), float(t_b)
    n2 = np.asarray(sol(b)).size
    while b - a > tol:
        m = 0.5 * (a + b)
        th = np.asarray(sol(m), float)[: n2 // 2]
        if np.min(tip_gaps(th, d)) < gap:
            b = m
        else:
            a = m
    return b


def _first_steady(model, out_t, out_y, dry_time, wet_init, start, steady, out_c=None):
    """Index of the first output time at or after ``start`` where ``steady`` holds.

    With contacts, the rate is the constrained one and ``steady`` gets the frame's ContactSet
    as ``contact=`` if it takes that keyword."""
    import inspect

    n = model.n
    ys = np.asarray(out_y[start:], float)
    W = _wet_on_grid(np.asarray(out_t[start:]), dry_time, wet_init)
    obs = observables(model, ys[:, :n], ys[:, n:], W, _closed_grid(out_c[start:] if out_c is not None else None))
    try:
        takes_contact = "contact" in inspect.signature(steady).parameters
    except (TypeError, ValueError):
        takes_contact = False
    for i in range(ys.shape[0]):
        rate = float(obs["max_rate"][i])
        cs = out_c[start + i] if out_c is not None else None
        if cs is not None and len(cs):
            proj, _ = _constrained(model, ys[i, :n], obs["rate"][i], cs)
            rate = float(np.max(np.abs(proj)))
        kw = {"contact": cs} if takes_contact else {}
        if steady(out_t[start + i], ys[i, :n], obs["V"][i], W[i], rate, **kw):
            return start + i
    return None


def _finish(model, out_t, out_y, dry_time, td_volume, wet_init, status, t_stop, stats,
            background: Optional[_BackgroundObservables] = None, out_c=None) -> Trajectory:
    """Evaluate the cell observables on the whole output grid (the frames ``background`` has
    not done, in one vectorised call)."""
    n = model.n
    t = np.asarray(out_t, float)
    Y = np.asarray(out_y, float).reshape(t.size, 2 * n)
    start, parts = background.collect(t.size) if background is not None else (0, [])
    if start < t.size or not parts:
        parts.append(observables(model, Y[start:, :n], Y[start:, n:], _wet_on_grid(t[start:], dry_time, wet_init),
                                 _closed_grid(out_c[start:t.size] if out_c is not None else None)))
    elif out_c is not None and any(c.closed.any() for c in out_c[:start]):  # frames done without closed cells
        parts = [observables(model, Y[:, :n], Y[:, n:], _wet_on_grid(t, dry_time, wet_init),
                             _closed_grid(out_c[: t.size]))]
    o = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts], axis=0) for k in parts[0]}
    in_contact = np.zeros((t.size, n), bool)
    force = np.full((t.size, n), np.nan)
    max_rate = np.array(o["max_rate"], float)
    for i, cs in enumerate(out_c[: t.size] if out_c is not None else []):  # frames in contact only
        if len(cs):
            proj, force[i] = _constrained(model, Y[i, :n], o["rate"][i], cs)
            in_contact[i, cs.cells] = True
            max_rate[i] = np.max(np.abs(proj))
    o["max_rate"] = max_rate
    return Trajectory(t=t, theta=o["theta"], V=o["V"], wet=o["wet"], case=o["case"], L_wet_left=o["L_wet_left"],
                      L_wet_right=o["L_wet_right"], arc_length=o["arc_length"], half_angle=o["half_angle"],
                      radius=o["radius"], max_rate=o["max_rate"], energy=o["energy"],
                      dry_time=np.asarray(dry_time).copy(), touchdown_volume=np.asarray(td_volume).copy(),
                      status=status, t_stop=float(t_stop), stats=dict(stats), in_contact=in_contact,
                      contact_force=force)
