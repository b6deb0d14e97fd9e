"""Shared body of the pillar-dynamics scenes ``pillars_2x2``, ``pillars`` (14x14), ``pillars_10x16``.

Coalescence of a pillar array into clusters (Sec. III.C, Eq. 2ddynamics, Figs 6c-g and 7,
Movies 5-6) with :mod:`elastocap.pillars.dynamics` and :mod:`elastocap.pillars.clusters`.

Volume path (``exp.volume_path``):

* ``evaporation`` (default): ``V/V_flat`` falls from ``exp.V_start`` (where the vertical array
  is stable; it must lie above the critical volume of ``pillars_stability``) at
  ``exp.evaporation_rate`` (a rate of ``V/V_flat`` with units, e.g. ``"0.1 1/s"``: tau_e =
  10 s, converted with tau_m of the material) to ``exp.V_end`` (the paper's volume), then
  stays there until steady state or ``exp.t_max``;
* ``fixed``: ``V/V_flat = exp.V_end`` from the start (only where a pinned surface exists on
  the initial state, i.e. above ~0.934 for nearly vertical pillars, errata I4);
* ``hold``: as ``evaporation``, but the volume stays at ``exp.V_hold`` for ``exp.hold_time``
  (a duration with units, converted with tau_m) before it falls on to ``exp.V_end``: the
  clusters can form and relax just below the critical volume before the surface is asked to
  hold at lower volumes (``elastocap.pillars.dynamics.VolumePath``).

Initial state: bases on the square lattice; the row next to each wall leans inwards by
``exp.boundary_tilt`` (D), the other tips are perturbed uniformly in ``+-exp.perturbation``
(D) with the run's seed (``exp.perturb_boundary``: the boundary tips too).

At every stage of every step the pinned surface is solved; a failed warm-started solve is
retried (continuation from the accepted surface, then cold) before the step is shortened, and
only when the existence check (``existence_limit`` at the trial tips) shows that no pinned
surface exists does the run stop with ``stop_reason = depinned``; the archive holds the
trajectory up to there (the message names the volume, the existence limit and the tips).
Other stop reasons: ``steady``, ``time_limit``, ``wall_limit``, ``interface_failure`` (the
solve kept failing although a surface exists), ``step_underflow``.

Solver knobs (``solver.*``, conf/solver): ``pillar_dyn_mesh_size`` (bulk mesh edge / D of the
moving interface, on top of :data:`elastocap.pillars.interface.PRESETS` ``[solver.preset]``
and the tip-layer keys of :data:`DYNAMICS_INTERFACE_KEYS`),
``pillar_dyn_atol`` (error tolerance per step on the tip positions, D) and
``pillar_dyn_dt_max`` (largest step, tau_m) and ``pillar_dyn_method`` (``bs3`` explicit,
``ros2`` linearly implicit; :class:`elastocap.pillars.dynamics.DynamicsSettings`), plus
``pillar_dyn_<field>`` for every field of :data:`DYNAMICS_KNOBS` (null: the settings' default).
The static scenes' ``solver.mesh_size`` is not used: the dynamics solves the interface hundreds of times.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from pipeline.errors import ConfigError
from pipeline.config import choice, flag, items, num, qty
from pipeline.runner import ExpBase
from pipeline.scenes.pillars_interface import (COMPONENT_NAMES, check_array_size, make_array, pillar_groups,
                                               quiet_skfem, scales, settings_record, var)

log = logging.getLogger("pipeline")

VOLUME_PATHS = ("evaporation", "fixed", "hold")


@dataclass(frozen=True)
class PillarsDynamicsExp(ExpBase):
    nx: int = num(2, ">=1", "at least one pillar along x")  #: pillars along x
    ny: int = num(2, ">=1", "at least one pillar along y")  #: pillars along y
    volume_path: str = choice("evaporation", VOLUME_PATHS, "the liquid evaporates, its volume is held fixed, "
                              "or it evaporates with a pause at V_hold")
    #: V/V_flat at t = 0 (evaporation); the vertical array is stable there
    V_start: float = num(0.98, "(0.5,1.5)", "a pinned surface holds between half and one and a half flat volumes")
    #: V/V_flat reached and then held (the paper's volume)
    V_end: float = num(0.90, "(0.5,1.5)", "a pinned surface holds between half and one and a half flat volumes")
    #: d(V/V_flat)/dt during evaporation, with units
    evaporation_rate: str = qty("0.1 1/s", "1/[time]", ">0", "evaporation lowers the volume at a positive rate")
    #: volume_path=hold: V/V_flat at which the evaporation pauses (between V_end and V_start)
    V_hold: Optional[float] = num(None, "(0.5,1.5)", "a pinned surface holds between half and one and a half flat "
                                  "volumes; the pause lies on the evaporation path")
    #: volume_path=hold: how long the volume stays at V_hold, with units (converted with tau_m)
    hold_time: str = qty("0 s", "[time]", ">=0", "a pause lasts a non-negative time")
    #: inward lean of the row next to each wall, units of D
    boundary_tilt: float = num(0.01, "[0,0.3]", "a lean (units of D) that keeps the tips inside their cells")
    #: amplitude of the uniform random tip perturbation, units of D
    perturbation: float = num(0.005, "[0,0.2]", "a perturbation (units of D), not a new state")
    perturb_boundary: bool = flag(False, "add the random perturbation to the boundary tips as well")
    t_max: float = num(200.0, ">0", "a positive time limit (tau_m)")  #: time limit, units of tau_m
    #: stop (and archive the state) after this many seconds; null: none
    wall_time_limit: Optional[float] = num(None, ">0", "a positive wall-time budget in seconds, or null")
    #: steady state below this tip drift speed, D per tau_m
    steady_speed: float = num(1e-3, ">0", "a positive speed threshold (D per tau_m)")
    #: repulsion acts below this gap, in tip diameters (paper: 10 %)
    repulsion_range: float = num(0.1, "(0,1)", "a short-range repulsion: a positive fraction of a tip diameter")
    #: repulsion force at half the range, units of sigma D
    repulsion_strength: float = num(0.05, ">0", "a repulsion pushes the tips apart (positive, units of sigma D)")
    #: how tips in near-contact are kept apart: the paper's repulsion force, or its hard-contact
    #: limit (gaps held at the range by projected velocities; elastocap.pillars.dynamics.project_contacts)
    contact: str = choice("repulsion", ("repulsion", "constraint"),
                          "tips repel by the paper's short-range force or are held at the range as a hard contact")
    #: steps bringing a gap below this fraction of the range are rejected
    min_gap_fraction: float = num(0.2, "(0,1)", "a fraction of the repulsion range")
    #: S is archived on a grid every this many tau_m (and at the end)
    snapshot_interval: float = num(2.0, ">0", "a positive snapshot interval (tau_m)")
    #: extra snapshot times, tau_m
    snapshot_times: list = items(list, ">=0", "snapshot times (tau_m) are not negative")
    #: resolution of the archived S grid
    grid_points_per_spacing: int = num(16, "[2,200]", "at least two samples per spacing")
    #: bond: neighbouring tips closer than this, units of D
    cluster_contraction: float = num(0.8, "(0,1)", "a bond distance shorter than the lattice spacing D")
    #: fourfold cluster's sides count as equal below this ratio of the unequal to the mean
    #: shortening of the sides (else irregular); equal sides: rhombus below 75 deg (elastocap.pillars.clusters)
    square_tol: float = num(0.1, "(0,1)", "a tolerance on the ratio of the unequal to the mean shortening of the sides")


def _validate(ex):
    nx, ny = check_array_size(ex)
    if ex.volume_path not in VOLUME_PATHS:
        raise ConfigError(f"exp.volume_path: expected one of {', '.join(VOLUME_PATHS)}, got {ex.volume_path!r}")
    for key in ("V_start", "V_end"):
        v = ex[key]
        if not (math.isfinite(v) and 0.5 < v < 1.5):
            raise ConfigError(f"exp.{key}: need 0.5 < V/V_flat < 1.5, got {v}")
    if ex.volume_path == "hold":
        vh = ex.get("V_hold")
        if vh is None or not math.isfinite(float(vh)):
            raise ConfigError("exp.V_hold: volume_path=hold needs the volume of the pause (V/V_flat), got null")
        if not float(ex.V_end) <= float(vh) <= float(ex.V_start):
            raise ConfigError(f"exp.V_hold: the pause lies on the evaporation path; need V_end <= V_hold <= "
                              f"V_start, got {vh} outside [{ex.V_end}, {ex.V_start}]")
    if ex.volume_path in ("evaporation", "hold") and not ex.V_end <= ex.V_start:
        raise ConfigError(f"exp.V_end: evaporation lowers the volume; need V_end <= V_start, got "
                          f"{ex.V_end} > {ex.V_start}")
    for key, lo, hi in (("boundary_tilt", 0.0, 0.3), ("perturbation", 0.0, 0.2)):
        if not lo <= ex[key] <= hi:
            raise ConfigError(f"exp.{key}: need {lo} <= value <= {hi} (units of D), got {ex[key]}")
    if not ex.t_max > 0:
        raise ConfigError(f"exp.t_max: need a positive time limit (tau_m), got {ex.t_max}")
    if ex.wall_time_limit is not None and not ex.wall_time_limit > 0:
        raise ConfigError(f"exp.wall_time_limit: need a positive number of seconds or null, got {ex.wall_time_limit}")
    if not ex.steady_speed > 0:
        raise ConfigError(f"exp.steady_speed: need a positive speed (D/tau_m), got {ex.steady_speed}")
    if not 0.0 < ex.repulsion_range < 1.0:
        raise ConfigError(f"exp.repulsion_range: need 0 < range < 1 (tip diameters), got {ex.repulsion_range}")
    if not ex.repulsion_strength > 0:
        raise ConfigError(f"exp.repulsion_strength: need a positive force (sigma D), got {ex.repulsion_strength}")
    if str(ex.get("contact", "repulsion")) not in ("repulsion", "constraint"):
        raise ConfigError(f"exp.contact: expected repulsion or constraint, got {ex.get('contact')!r}")
    if not 0.0 < ex.min_gap_fraction < 1.0:
        raise ConfigError(f"exp.min_gap_fraction: need 0 < fraction < 1, got {ex.min_gap_fraction}")
    if not ex.snapshot_interval > 0:
        raise ConfigError(f"exp.snapshot_interval: need a positive interval (tau_m), got {ex.snapshot_interval}")
    try:
        snaps = [float(s) for s in ex.snapshot_times]
    except (TypeError, ValueError):
        raise ConfigError(f"exp.snapshot_times: need a list of times (tau_m), got {ex.snapshot_times}") from None
    if any(s < 0 for s in snaps):
        raise ConfigError(f"exp.snapshot_times: times must be >= 0, got {snaps}")
    if not 2 <= ex.grid_points_per_spacing <= 200:
        raise ConfigError(f"exp.grid_points_per_spacing: need 2..200, got {ex.grid_points_per_spacing}")
    if not 0.0 < ex.cluster_contraction < 1.0:
        raise ConfigError(f"exp.cluster_contraction: need 0 < c < 1, got {ex.cluster_contraction}")
    if not 0.0 < ex.square_tol < 1.0:
        raise ConfigError(f"exp.square_tol: need 0 < tol < 1, got {ex.square_tol}")
    return nx, ny, snaps


def evaporation_rate_per_tau(ctx) -> tuple[float, float]:
    """(rate in 1/tau_m, rate in 1/s) from ``exp.evaporation_rate``."""
    from pipeline.units import parse_quantity

    q = parse_quantity("exp.evaporation_rate", ctx.exp.evaporation_rate, "1/[time]")
    r = float(q.to("1/s").magnitude)
    if not r > 0:
        raise ConfigError(f"exp.evaporation_rate: need a positive rate, got {ctx.exp.evaporation_rate}")
    return r * float(ctx.groups["tau_m_s"]), r


def hold_time_per_tau(ctx) -> float:
    """``exp.hold_time`` in units of tau_m (volume_path=hold)."""
    from pipeline.units import parse_quantity

    q = parse_quantity("exp.hold_time", ctx.exp.get("hold_time", "0 s"), "[time]")
    t = float(q.to("s").magnitude)
    if not (math.isfinite(t) and t > 0):
        raise ConfigError(f"exp.hold_time: volume_path=hold needs a positive pause, got {ctx.exp.get('hold_time')}")
    return t / float(ctx.groups["tau_m_s"])


#: solver keys the dynamics' interface takes on top of ``PRESETS[solver.preset]`` (null: the
#: preset's value): the tip layers (ring segments, growth, first ring), Triangle's angle bound
#: and the Newton tolerance.  Their values in conf/solver/{fast,default}.yaml equal the PRESETS
#: ones, so those presets' dynamics are what they were before the keys reached it.
DYNAMICS_INTERFACE_KEYS = ("ring_segments", "layer_growth", "layer_first", "min_angle", "newton_tol")
#: interface keys of the static pillar scenes that the dynamics does not read, with the field of
#: :class:`~elastocap.pillars.interface.InterfaceSolverSettings` they set there: the dynamics
#: has its own bulk mesh (``solver.pillar_dyn_mesh_size``), P2 elements, and Newton iterations,
#: damping and continuation of the preset (a warm solve per stage; retries are the dynamics')
STATIC_ONLY_KEYS = {"mesh_size": "mesh_size", "element_order": "element_order",
                    "newton_max_iter": "newton_max_iter", "newton_damping": "damping",
                    "continuation_steps": "continuation_steps"}


def unused_solver_keys(ctx, settings) -> dict:
    """``{key: (configured, used)}`` of the :data:`STATIC_ONLY_KEYS` set to a value other than
    the schema's default and other than what the dynamics' interface ``settings`` use (the
    dynamics ignores them: :func:`dynamics_interface_settings` warns and archives them)."""
    from pipeline.config import SolverConf

    sv, dflt, out = ctx.solver, SolverConf(), {}
    for key, fld in STATIC_ONLY_KEYS.items():
        v = sv.get(key)
        if key == "mesh_size" or v is None:
            continue  # mesh_size: always replaced by pillar_dyn_mesh_size (documented, not a surprise)
        if v != getattr(dflt, key) and v != getattr(settings, fld):
            out[key] = (v, getattr(settings, fld))
    return out


def _preset_file(preset) -> dict:
    """The keys of the shipped ``conf/solver/<preset>.yaml`` ({} for none or a user preset)."""
    from omegaconf import OmegaConf

    from pipeline.compose import CONF_DIR

    path = CONF_DIR / "solver" / f"{preset}.yaml"
    if not isinstance(preset, str) or not path.is_file():
        return {}
    return dict(OmegaConf.to_container(OmegaConf.load(path)))


def dynamics_interface_settings(ctx):
    """Interface settings of the dynamics: ``PRESETS[solver.preset]`` with the solver keys of
    :data:`DYNAMICS_INTERFACE_KEYS` that are set (validated as in the static scenes,
    :func:`pipeline.scenes.pillars_interface.interface_settings`) and the bulk mesh edge
    ``solver.pillar_dyn_mesh_size``.  Keys of the static scenes that do not reach the dynamics
    (:data:`STATIC_ONLY_KEYS`) are logged as a warning when set to a value the dynamics does
    not use, and archived (``unused_solver_keys``)."""
    from pipeline.scenes.pillars_interface import interface_settings

    sv = ctx.solver
    base = interface_settings(ctx, keys=DYNAMICS_INTERFACE_KEYS)
    h = sv.get("pillar_dyn_mesh_size")
    if h is not None:
        if not 0.0 < float(h) <= 1.0:
            raise ConfigError(f"solver.pillar_dyn_mesh_size: need 0 < size <= 1 (units of D), got {h}")
        base = replace(base, mesh_size=float(h))
    unused = unused_solver_keys(ctx, base)
    if unused:
        # a shipped preset's own static-scene keys (reference.yaml's newton_max_iter, ...) are
        # expected: logged, not warned about; a value the user chose is a warning
        own = _preset_file(sv.get("preset"))
        level = logging.INFO if all(own.get(k) == v[0] for k, v in unused.items()) else logging.WARNING
        log.log(level, "pillar dynamics: %s not used by the dynamics (it solves with %s; see "
                "_pillars_dynamics.STATIC_ONLY_KEYS)",
                ", ".join(f"solver.{k}={v[0]}" for k, v in unused.items()),
                ", ".join(f"{STATIC_ONLY_KEYS[k]}={v[1]}" for k, v in unused.items()))
    if getattr(ctx, "extra", None) is not None:
        ctx.extra["unused_solver_keys"] = {k: str(v[0]) for k, v in unused.items()}
    return base


#: fields of :class:`~elastocap.pillars.dynamics.DynamicsSettings` set by ``solver.pillar_dyn_<field>``
#: when that key is not null (the numerical knobs besides atol, dt_max, method and refinements)
DYNAMICS_KNOBS = ("remesh_fraction", "transport_hops", "stability_factor", "stability_memory", "growth_limit",
                  "stage_room_fraction", "steep_layer_sine", "depin_margin", "jacobian_max_age", "jacobian_move",
                  "jacobian_eps")


def dynamics_settings(ctx):
    from elastocap.pillars.dynamics import METHODS, DynamicsSettings

    ex, sv = ctx.exp, ctx.solver
    atol = float(sv.get("pillar_dyn_atol", 1e-3))
    dt_max = float(sv.get("pillar_dyn_dt_max", 2.0))
    if not 0.0 < atol <= 0.05:
        raise ConfigError(f"solver.pillar_dyn_atol: need 0 < atol <= 0.05 (units of D), got {atol}")
    if not 0.0 < dt_max <= 50.0:
        raise ConfigError(f"solver.pillar_dyn_dt_max: need 0 < dt_max <= 50 (tau_m), got {dt_max}")
    refinements = int(sv.get("pillar_dyn_refinements", 0))
    if not 0 <= refinements <= 5:
        raise ConfigError(f"solver.pillar_dyn_refinements: need 0..5, got {refinements}")
    method = str(sv.get("pillar_dyn_method", "bs3"))
    if method not in METHODS:
        raise ConfigError(f"solver.pillar_dyn_method: expected one of {', '.join(METHODS)}, got {method!r}")
    knobs = {f: sv.get(f"pillar_dyn_{f}") for f in DYNAMICS_KNOBS}
    knobs = {f: (int(v) if isinstance(getattr(DynamicsSettings, f), int) else float(v))
             for f, v in knobs.items() if v is not None}
    try:
        return DynamicsSettings(method=method, atol=atol, dt_max=dt_max, dt_initial=min(0.05, dt_max), t_max=float(ex.t_max),
                                steady_speed=float(ex.steady_speed), repulsion_range=float(ex.repulsion_range),
                                repulsion_strength=float(ex.repulsion_strength),
                                min_gap_fraction=float(ex.min_gap_fraction), contact=str(ex.get("contact", "repulsion")),
                                mesh_refinements=refinements,
                                wall_limit=math.inf if ex.wall_time_limit is None else float(ex.wall_time_limit),
                                **knobs)
    except ValueError as err:  # a relation between knobs the schema's one-key rules cannot see
        keys = ", ".join(f"solver.pillar_dyn_{f}={v}" for f, v in knobs.items()) or "the solver keys"
        raise ConfigError(f"pillar dynamics ({keys}): {err}") from None


def _sample(sol, ppd: int):
    from pipeline.scenes.pillars_interface import _sample as sample

    return sample(sol, ppd)


def build_model(ctx, model_factory=None) -> dict:
    """The dynamics of ``ctx`` before it runs: ``{'array', 'model', 'X0', 't_snap', 'nx', 'ny',
    'setup'}`` (``model`` the :class:`~elastocap.pillars.dynamics.TipDynamics` the scene
    integrates from the tips ``X0``, with its snapshot times ``t_snap``).  :func:`simulate`
    runs it; benchmarks that probe the model at an archived state build it here
    (``ctx = pipeline.runner.prepare(cfg, run_dir).ctx``) instead of running the scene.
    ``model_factory``: a :class:`TipDynamics` subclass (same arguments) to build instead."""
    from elastocap.pillars.dynamics import TipDynamics, VolumePath, initial_tips
    from elastocap.pillars.elastica import ElasticaTable

    quiet_skfem()
    ex = ctx.exp
    nx, ny, snaps = _validate(ex)
    pg = pillar_groups(ctx)
    array = make_array(ctx, nx, ny)
    if ex.volume_path == "evaporation":
        rate, rate_si = evaporation_rate_per_tau(ctx)
        path = VolumePath(float(ex.V_start), float(ex.V_end), rate)
    elif ex.volume_path == "hold":
        rate, rate_si = evaporation_rate_per_tau(ctx)
        path = VolumePath(float(ex.V_start), float(ex.V_end), rate, v_hold=float(ex.V_hold),
                          t_hold=hold_time_per_tau(ctx))
    else:
        rate, rate_si = 0.0, 0.0
        path = VolumePath(float(ex.V_end), float(ex.V_end), 0.0)
    iface = dynamics_interface_settings(ctx)
    dyn = dynamics_settings(ctx)
    ctx.extra["interface_settings"] = settings_record(iface)
    ctx.extra["dynamics_settings"] = settings_record(dyn)
    X0 = initial_tips(array, float(ex.boundary_tilt), float(ex.perturbation), ctx.rng, bool(ex.perturb_boundary))
    table = ElasticaTable(n=int(ctx.solver.get("elastica_table_n", 1024)))
    model = (model_factory or TipDynamics)(array, pg["B"], pg["k_b"], iface, dyn, path, table=table)
    t_snap = sorted(set([float(s) for s in snaps]
                        + list(np.arange(0.0, float(ex.t_max) + 1e-9, float(ex.snapshot_interval)))))
    setup = {"path": path, "rate_si": rate_si, "rate": rate, "X0": X0, "iface": iface, "dyn": dyn, "pg": pg}
    return {"array": array, "model": model, "X0": X0, "t_snap": t_snap, "nx": nx, "ny": ny, "setup": setup}


def simulate(ctx, progress: bool = True, model_factory=None):
    """Run the dynamics of ``ctx``; returns (result, array, model, setup dict).
    ``model_factory``: a :class:`TipDynamics` subclass (same arguments) to run instead
    (pillars_collapse: the lattice-symmetric mesh moved with the tips)."""
    from elastocap.pillars.dynamics import integrate
    from pipeline.progress import Progress

    b = build_model(ctx, model_factory)
    array, model, X0, t_snap, nx, ny, setup = b["array"], b["model"], b["X0"], b["t_snap"], b["nx"], b["ny"], b["setup"]
    ex, path, iface, dyn, rate = ctx.exp, setup["path"], setup["iface"], setup["dyn"], setup["rate"]
    log.info("%dx%d pillars: %s from V/V_flat = %.4f to %.4f (rate %.4g per tau_m), mesh %.3g D P%d, "
             "atol %.2g D", nx, ny, ex.volume_path, path.v_start, path.v_end, rate, iface.mesh_size,
             iface.element_order, dyn.atol)
    import os
    import time

    load0, wall0, cpu0 = os.getloadavg(), time.perf_counter(), time.process_time()
    with Progress(float(ex.t_max), "tau_m", f"pillars {nx}x{ny}", enabled=None if progress else False) as bar:
        res = integrate(model, X0, t_snap, progress=bar.update)
    # the machine is shared: every wall time is quoted with the load average beside it
    ctx.extra["dynamics_wall_s"] = round(time.perf_counter() - wall0, 2)
    ctx.extra["dynamics_cpu_s"] = round(time.process_time() - cpu0, 2)
    ctx.extra["load_average_start"] = [round(x, 2) for x in load0]
    ctx.extra["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    (log.warning if res.stop_reason in ("depinned", "interface_failure", "step_underflow") else log.info)(
        "pillars %dx%d: %s", nx, ny, res.message)
    return res, array, model, setup


#: the interface counters of ``DynamicsResult.interface_stats`` archived as scalars: (archive name, stats key, description)
INTERFACE_COUNTERS = (
    ("interface_solves", "solves", "warm-started interface solves (every force evaluation attempted)"),
    ("interface_retries", "retries", "failed warm solves retried (continuation from the accepted surface, then cold)"),
    ("interface_retry_solves", "retry_solves", "interface solves spent in those retries"),
    ("interface_rescued_steep_layers", "rescued_steep_layers", "of those, found only on tip layers designed for the steepest contact line"),
    ("interface_steep_solves", "steep_solves", "warm solves made on sticky steep tip layers (TipDynamics._mark_steep)"),
    ("interface_steep_tips", "steep_tips", "tips on sticky steep tip layers at the end"),
    ("interface_unrescued", "unrescued", "evaluations that failed after every retry (the step was shortened)"),
    ("existence_checks", "existence_checks", "existence checks (TipDynamics.existence: only when a step of depin_dt failed)"),
    ("interface_transported", "transported", "evaluations whose warm start was carried with the tips on a moved mesh"),
    ("interface_transport_solves", "transport_solves", "extra interface solves of those transports"),
    ("interface_transport_failures", "transport_failures", "transports abandoned (the ordinary warm solve took over)"),
    ("interface_conclusive_failures", "conclusive_failures", "failed warm solves not retried: the surface converged vertical at a tip on its steepest layers"),
)


def run(ctx):
    import xarray as xr

    from elastocap.pillars.clusters import (ClusterSettings, cluster_history, fourfold_shapes, front_by_ring,
                                            join_times, ring_index)
    from elastocap.pillars.interface import flat_volume
    from elastocap.pillars.mesh import pillar_bases

    res, array, model, setup = simulate(ctx)
    ex = ctx.exp
    sc = scales(ctx)
    pg = setup["pg"]
    n = array.n_pillars
    tau_m = float(ctx.groups["tau_m_s"])
    cs = ClusterSettings(float(ex.cluster_contraction), float(ex.square_tol))
    hist = cluster_history(array, res.X, cs)
    shapes = fourfold_shapes(array, res.X[-1], hist["ids"][-1], cs)
    tj = join_times(res.t, hist["ids"])
    fr = front_by_ring(array, res.t, hist["ids"])
    ring = ring_index(array)
    ppd = int(ex.grid_points_per_spacing)
    frames = [_sample(sol, ppd) for _, sol in res.snapshots]
    xg, yg = frames[0][0], frames[0][1]
    S = np.stack([f[2] for f in frames])
    snap_t = np.array([t for t, _ in res.snapshots])
    snap_idx = np.array([int(np.argmin(np.abs(res.t - t))) for t in snap_t])
    bases = pillar_bases(array)
    n_sq = sum(s["shape"] == "square" for s in shapes)
    n_rh = sum(s["shape"] == "rhombus" for s in shapes)
    rings = np.arange(int(ring.max()) + 1)
    ring_join = np.array([np.nanmean(tj[ring == r]) if np.any(np.isfinite(tj[ring == r])) else np.nan
                          for r in rings])
    dvars = {
        "X": var(("tau", "pillar", "component"), res.X, "1", "tip displacement X / D from the base"),
        "tip_height": var(("tau", "pillar"), res.h, "1", "tip elevation h / D (elastica)"),
        "V_over_Vflat": var(("tau",), res.V, "1", "liquid volume V/V_flat"),
        "pressure": var(("tau",), res.p, "1", "liquid (gauge) pressure p / (sigma/D)"),
        "pressure_Pa": var(("tau",), res.p * sc["pressure"], "Pa", "liquid (gauge) pressure p"),
        "F_sigma": var(("tau", "pillar", "component"), res.F_sigma, "1",
                       "capillary pull of the surface on each tip F_sigma / (sigma D)"),
        "F_b": var(("tau", "pillar", "component"), res.F_b, "1",
                   "elastica restoring force F_b / (sigma D) (along X; the tip feels -F_b)"),
        "F_rep": var(("tau", "pillar", "component"), res.F_rep, "1",
                     "short-range tip repulsion F_rep / (sigma D)"),
        "net_force_N": var(("tau", "pillar", "component"), (res.F_sigma - res.F_b + res.F_rep) * sc["force"], "N",
                           "net tip force F_sigma - F_b + F_rep = c dX/dt"),
        "speed": var(("tau",), res.speed, "1", "largest instantaneous tip speed / (D/tau_m)"),
        "drift": var(("tau",), res.drift, "1", "largest tip speed averaged over two steps / (D/tau_m)"),
        "dt": var(("tau",), res.dt, "1", "time step that led to the state / tau_m"),
        "dt_limit": var(("tau",), np.asarray(res.dt_limit, dtype=object), "1",
                        "what set the size of that step: initial, error, stability, repulsion, dt_max, t_max, "
                        "volume_kink, rejected, too_close, no_surface (a retry after a rejected attempt)"),
        "contact_sine_max": var(("tau",), res.contact_sine, "1", "largest contact-line |sin phi|"),
        "pull_fraction": var(("tau",), res.pull_fraction, "1", "|p||A|/(2 pi rho N), < 1 for a pinned surface"),
        "cluster_id": var(("tau", "pillar"), hist["ids"].astype(np.int32), "1",
                          "cluster of the pillar (smallest pillar index in it; -1: in no cluster)"),
        "cluster_gap": var(("tau", "pillar"), hist["gap"], "1",
                           "smallest tip-to-tip gap / D to another member of the pillar's cluster (NaN: none)"),
        "cluster_counts": var(("tau", "cluster_size"), hist["counts"], "1",
                              "number of clusters of each size (size 1: pillars in no cluster)"),
        "largest_cluster": var(("tau",), hist["largest"].astype(np.int32), "1", "largest cluster size"),
        "join_time": var(("pillar",), tj, "1", "time / tau_m from which the pillar stays in a cluster (NaN: never)"),
        "ring": var(("pillar",), ring.astype(np.int32), "1", "rows between the pillar and the nearest wall"),
        "ring_join_time": var(("ring_index",), ring_join, "1",
                              "mean join_time / tau_m of the pillars of each ring (0: boundary row)"),
        "first_join_time": var(("pillar",), fr["first_join_time"], "1",
                               "time / tau_m at which the pillar first belongs to a cluster (NaN: never)"),
        "ring_first_join_earliest": var(("ring_index",), fr["earliest"], "1",
                                        "earliest first_join_time / tau_m of each ring (0: boundary row)"),
        "ring_first_join_median": var(("ring_index",), fr["median"], "1",
                                      "median first_join_time / tau_m of the pillars of each ring that joined"),
        "S": var(("snapshot", "y", "x"), S, "1", "liquid surface height S / D on the grid (NaN inside the tips)"),
        "snapshot_tau": var(("snapshot",), snap_t, "1", "time / tau_m of each S snapshot"),
        "snapshot_step": var(("snapshot",), snap_idx.astype(np.int32), "1", "index on the tau axis of each snapshot"),
        "base_position": var(("pillar", "component"), bases, "1", "pillar base position / D"),
        "tip_contact_sine_end": var(("pillar",), res.tip_sines_at_end, "1",
                                    "largest contact-line |sin phi| on each tip, final state"),
        "n_fourfold": var((), np.int32(len(shapes)), "1", "number of fourfold clusters at the end"),
        "n_square": var((), np.int32(n_sq), "1", "fourfold clusters whose tips form a square"),
        "n_rhombus": var((), np.int32(n_rh), "1", "fourfold clusters whose tips form a rhombus"),
        "n_irregular": var((), np.int32(len(shapes) - n_sq - n_rh), "1",
                           "fourfold clusters with unequal sides (e.g. two dimers side by side)"),
        "stop_reason": var((), np.array(res.stop_reason, dtype=object), "1",
                           "why the run ended: steady, time_limit, wall_limit, depinned, interface_failure, step_underflow", message=res.message),
        "failed_V_over_Vflat": var((), res.failed_volume, "1", "V/V_flat at which no pinned surface was found (NaN)"),
        "rho": var((), pg["rho"], "1", "tip radius R/D"),
        "ell": var((), pg["ell"], "1", "pillar length L/D"),
        "k_b": var((), pg["k_b"], "1", "drag c/(sigma tau_m) = vertical-pillar stiffness 3 EI/(sigma L^3)"),
        "B": var((), pg["B"], "1", "elastocapillary group EI/(L^2 sigma D)"),
        "tau_m": var((), tau_m, "s", "mechanical relaxation time tau_m (Appendix D)"),
        "evaporation_rate": var((), setup["rate_si"], "s-1", "d(V/V_flat)/dt during evaporation"),
        "V_hold": var((), np.nan if setup["path"].v_hold is None else setup["path"].v_hold, "1",
                      "V/V_flat of the pause on the evaporation path (volume_path=hold; NaN: none)"),
        "hold_time": var((), setup["path"].t_hold if setup["path"].v_hold is not None else 0.0, "1",
                         "duration of the pause at V_hold / tau_m (volume_path=hold)"),
        "V_flat": var((), flat_volume(array), "1", "flat-surface volume V_flat / D^3"),
        "mesh_size": var((), setup["iface"].mesh_size, "1", "bulk mesh edge length / D"),
        "element_order": var((), np.int8(setup["iface"].element_order), "1", "finite-element order"),
        "atol": var((), setup["dyn"].atol, "1", "error tolerance per step on the tip positions / D"),
        "evaluations": var((), np.int64(res.evaluations), "1", "interface solves (force evaluations)"),
        "rejected_steps": var((), np.int64(res.rejected), "1", "rejected time steps"),
        **{f"rejected_{k}": var((), np.int64(v), "1", f"rejected attempts caused by {k.replace('_', ' ')}")
           for k, v in (res.rejections or {}).items()},
        "mesh_refinements": var((), np.int64(res.mesh_refinements), "1",
                                "times the interface mesh was refined after a failed tiny step (solver.pillar_dyn_refinements)"),
        "final_mesh_size": var((), float(res.final_mesh_size), "1", "interface mesh size at the end / D"),
        "contacts_max": var((), np.int64(res.contacts_max), "1",
                            "most tip contacts held at once (exp.contact=constraint)"),
        "jacobians": var((), np.int64(res.jacobians), "1",
                         "finite-difference Jacobians built (ros2; their solves are counted in evaluations)"),
        "time_stepping": var((), np.array(res.method, dtype=object), "1", "time-stepping method (bs3 or ros2)"),
        "remeshes": var((), np.int64(res.remeshes), "1", "times the domain was remeshed"),
        "accepted_steps": var((), np.int64(res.t.size - 1), "1", "accepted time steps"),
        "interface_rescued": var((), np.int64(res.interface_stats.get("rescued_continuation", 0)
                                             + res.interface_stats.get("rescued_cold", 0)
                                             + res.interface_stats.get("rescued_steep_layers", 0)), "1",
                                 "retries that found the surface"),
        "solve_seconds": var((), float(res.solve_seconds), "s", "wall time in solve_interface"),
        **{name: var((), np.int64(res.interface_stats.get(key, 0)), "1", desc) for name, key, desc in INTERFACE_COUNTERS},
    }
    if shapes:
        dvars["fourfold_members"] = var(("fourfold", "corner4"), np.array([s["members"] for s in shapes], np.int32),
                                        "1", "pillars of each fourfold cluster at the end")
        dvars["fourfold_mismatch"] = var(("fourfold",), np.array([s["mismatch"] for s in shapes]), "1",
                                         "diagonal ratio (d1 - d2)/(2 sqrt 2 - d1 - d2) of each fourfold cluster")
        dvars["fourfold_angle"] = var(("fourfold",), np.array([s["angle"] for s in shapes]), "deg",
                                      "smallest interior angle of each fourfold cluster's tip quadrilateral "
                                      "(rhombus below elastocap.pillars.clusters.RHOMBUS_ANGLE)")
        dvars["fourfold_is_square"] = var(("fourfold",), np.array([s["shape"] == "square" for s in shapes], np.int8),
                                          "1", "1: square, 0: rhombus or irregular (fourfold_shape)")
        dvars["fourfold_side_mismatch"] = var(("fourfold",), np.array([s["side_mismatch"] for s in shapes]), "1",
                                              "side ratio (s_max - s_min)/(2 - s_max - s_min) of each fourfold cluster")
        dvars["fourfold_ring"] = var(("fourfold",), np.array([s["ring"] for s in shapes], np.int32), "1",
                                     "smallest ring index of the members (0: next to a wall)")
        dvars["fourfold_shape"] = var(("fourfold",), np.array([s["shape"] for s in shapes], dtype=object), "1",
                                      "square, rhombus or irregular (elastocap.pillars.clusters)")
    coords = {
        "tau": var(("tau",), res.t, "1", "time t / tau_m"),
        "time_s": var(("tau",), res.t * tau_m, "s", "time t"),
        "pillar": var(("pillar",), np.arange(n), "1", "pillar index k = j nx + i"),
        "component_name": var(("component",), COMPONENT_NAMES, "1", "horizontal component (x or y)"),
        "cluster_size": var(("cluster_size",), np.arange(1, n + 1), "1", "cluster size (pillars)"),
        "ring_index": var(("ring_index",), rings, "1", "rows from the nearest wall"),
        "snapshot": var(("snapshot",), np.arange(len(snap_t)), "1", "snapshot index"),
        "x": var(("x",), xg, "1", "x / D"),
        "y": var(("y",), yg, "1", "y / D"),
    }
    ds = xr.Dataset(dvars, coords=coords)
    ds.attrs.update({"stop_reason": res.stop_reason, "stop_message": res.message,
                     "volume_path": str(ex.volume_path), "nx": int(array.nx), "ny": int(array.ny)})
    return ds


def figures(ds, outdir):
    from pipeline.figures.pillars_dynamics import dynamics_figures

    return dynamics_figures(ds, outdir)


def accuracy_metrics(ds_run, ds_ref) -> dict:
    """Final tip positions (max |X_run - X_ref| / D), final cluster assignment agreement,
    and the final time."""
    X_run = np.asarray(ds_run["X"].values)[-1]
    X_ref = np.asarray(ds_ref["X"].values)[-1]
    c_run = np.asarray(ds_run["cluster_id"].values)[-1]
    c_ref = np.asarray(ds_ref["cluster_id"].values)[-1]
    return {"final_X_abs": float(np.max(np.abs(X_run - X_ref))),
            "cluster_mismatch": int(np.sum(c_run != c_ref)),
            "final_tau_rel": abs(float(ds_run.tau[-1]) / float(ds_ref.tau[-1]) - 1.0)}


def make_scene(name: str, title: str):
    from pipeline.scenes import Scene

    return Scene(name=name, title=title, run=run, exp_schema=PillarsDynamicsExp, geometry_kind="pillars",
                 components=("pinned_interface", "elastica", "tip_repulsion", "evaporation"),
                 figures=figures, accuracy_metrics=accuracy_metrics)
