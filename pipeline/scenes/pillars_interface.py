"""Scene ``pillars_interface``: the static liquid surface pinned on a pillar array (Sec. III.B, Fig. 6a-b).

Solves Eqs. (2Dinterface)-(2DliquidVol) once (:func:`elastocap.pillars.interface.solve_interface`)
for an ``exp.nx x exp.ny`` block of pillars between mirror walls at the prescribed liquid
volume ``exp.V_over_Vflat``, with the tips at given horizontal displacements and
elevations, and archives the surface, the pressure, the pull of the surface on every tip
and the range of volumes over which a pinned surface exists for this arrangement.

Units (those of :mod:`elastocap.pillars.interface`): lengths by the spacing ``D``, pressure by
``sigma/D``, forces by ``sigma D``; the archive has the pressure in Pa and the forces in N
as well (``sigma``, ``D`` from the configuration).

Tip displacements ``exp.tip_displacements``: a list of ``nx*ny`` pairs ``[X, Y]`` (units of
``D``, pillar ``k = j*nx + i`` at base ``(i + 1/2, j + 1/2)``), or a named arrangement:

* ``vertical``: all tips over their bases (default, Fig. 6a-b);
* ``fourfold_cluster``: every 2x2 block of pillars leans towards the block centre until
  neighbouring tips are ``exp.arrangement_gap`` tip diameters apart (the paper's contact
  distance, 10 % of a diameter), times ``exp.arrangement_fraction`` (small fractions: a
  slight perturbation of the vertical state, as in Fig. 6c);
* ``dimers_x`` / ``dimers_y``: pairs of neighbouring pillars along x (y) lean together in
  the same way.

A pillar left without a partner (odd ``nx`` or ``ny``) stays vertical.

Tip elevations ``exp.tip_heights``: ``null`` takes them from the elastica
(:func:`elastocap.pillars.elastica.tip_force_and_height`, via
:func:`elastocap.pillars.stability.elastic_forces_and_heights`) at the given displacement;
a number (all tips) or a list of ``nx*ny`` numbers (units of ``D``) overrides that.

Volume: ``exp.V_over_Vflat`` ``null`` is the paper's Fig. 6b value, 0.85.  With the paper's
parameters no pinned surface on vertical pillars exists there (docs/errata/pillars-interface.md,
I4): the scene then solves at the nearest volume that has one (the existence limit moved
inwards by ``exp.limit_margin``), logs a warning and archives ``requested_V_over_Vflat``,
``used_V_over_Vflat`` and the reason.  A volume the user asks for explicitly is solved as
asked (``exp.adjust_volume`` ``null`` means: adjust only the default volume); if no
pinned surface exists there the run fails (SolverFailure, exit status 1, archive with
status ``failed``) with the existence range in the message.

Model components (``exp.components``): ``pinned_interface`` (the surface, always);
``elastica_heights`` (tip heights and bending resistance from the elastica; without it
``h = ell`` and the small-deflection spring ``F_b = k_b X``); ``existence_limit`` (the
existence search; without it, or with ``exp.compute_existence_limit=false``, the range is NaN
in the archive unless a volume adjustment needs it).

The solver knobs ``solver.mesh_size``, ``element_order``, ``newton_tol``,
``newton_max_iter``, ``newton_damping`` and ``continuation_steps`` are applied on top of
:data:`elastocap.pillars.interface.PRESETS` ``[solver.preset]`` (:func:`interface_settings`); the
settings used are recorded in the archive (``extra_interface_settings``).

This module also holds the helpers the pillar scenes share.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Optional

import numpy as np

from pipeline.errors import ConfigError, SolverFailure
from pipeline.config import custom, flag, heights_rule, num, tips_rule
from pipeline.runner import ExpBase
from pipeline.scenes import Scene

log = logging.getLogger("pipeline")

#: V/V_flat of Fig. 6b (2x2 vertical pillars), the scene's default request
PAPER_FIG6B_V_OVER_VFLAT = 0.85
ARRANGEMENTS = ("vertical", "fourfold_cluster", "dimers_x", "dimers_y")
COMPONENT_NAMES = np.array(["x", "y"], dtype=object)


@dataclass(frozen=True)
class PillarsInterfaceExp(ExpBase):
    nx: int = num(2, ">=1", "at least one pillar along x")  #: pillars along x
    ny: int = num(2, ">=1", "at least one pillar along y")  #: pillars along y
    #: liquid volume V/V_flat; null: the paper's Fig. 6b value 0.85 (adjusted if needed)
    V_over_Vflat: Optional[float] = num(None, ">0", "a positive liquid volume fraction")
    #: move a volume without pinned surface to the nearest one that has one; null: only
    #: when V_over_Vflat is null (the paper's default), fail for an explicit request
    adjust_volume: Optional[bool] = flag(None, "move the volume to the nearest one with a pinned surface")
    #: distance (in V/V_flat) kept from the existence limit when the volume is adjusted
    limit_margin: float = num(0.001, "[0,0.05)", "a small distance from the existence limit (V/V_flat)")
    #: list of nx*ny [X, Y] (units of D), or one of ARRANGEMENTS
    tip_displacements: Any = custom("vertical", tips_rule, "an arrangement name or a list of [X, Y] pairs (units of D)")
    arrangement_gap: float = num(0.1, ">=0", "a tip-to-tip gap is not negative (tip diameters)")  #: tip-to-tip gap in clusters, in tip diameters
    arrangement_fraction: float = num(1.0, "[0,1]", "a fraction of the way to the clustered position")  #: fraction of the way to the clustered position
    #: null: elastica heights; a number or a list of nx*ny numbers (units of D)
    tip_heights: Any = custom(None, heights_rule, "null, a number or a list of numbers (units of D)")
    #: lattice-symmetric mesh for vertical tips (exactly symmetric S, zero forces); null: auto
    symmetric_mesh: Optional[bool] = flag(None, "a lattice-symmetric mesh for vertical tips")
    #: archive the existence range of the arrangement (also off without the component
    #: existence_limit; a volume adjustment computes it regardless)
    compute_existence_limit: bool = flag(True, "archive the existence range")
    existence_volume_tol: float = num(2e-4, "(0,0.01]", "a positive resolution of the existence limits (V/V_flat)")  #: resolution of the existence limits in V/V_flat
    existence_step: float = num(0.005, "(0,0.05]", "a positive continuation step (V/V_flat)")  #: continuation step in V/V_flat when locating the limits
    grid_points_per_spacing: int = num(40, "[2,10000]", "at least two samples per spacing")  #: sampling of S on the regular grid
    #: also solve the force probe: tip 0 displaced by probe_displacement (units of D) along
    #: the angle probe_angle (rad, not a lattice direction) at probe_V_over_Vflat, the other
    #: tips as configured; its p and forces are what `python -m pipeline accuracy` compares
    #: (the forces of vertical tips vanish by symmetry and measure nothing)
    force_probe: bool = flag(True, "solve the displaced-tip force probe the accuracy ladder compares")
    probe_displacement: float = num(0.05, "(0,0.4]", "a tip displacement (units of D) that keeps the tip discs apart")
    probe_angle: float = num(0.5, "[-6.283185307179586,6.283185307179586]", "a direction angle in radians")
    probe_V_over_Vflat: float = num(0.95, "(0,2)", "liquid volume of the probe in units of V_flat")
    archive_mesh: bool = flag(True, "archive the triangulation")  #: archive the triangulation (for the Fig. 6a plot)


# ------------------------------------------------------------------------------------------
# helpers shared by the pillar scenes
# ------------------------------------------------------------------------------------------
def interface_settings(ctx, keys=None):
    """:class:`elastocap.pillars.interface.InterfaceSolverSettings` from ``ctx.solver``.

    Starts from ``PRESETS[solver.preset]`` (the plain defaults when the preset has no
    interface entry, e.g. ``reference``) and applies the knobs ``mesh_size``,
    ``element_order``, ``newton_tol``, ``newton_max_iter``, ``newton_damping`` (->
    ``damping``), ``continuation_steps``, the tip layers' ``ring_segments``, ``layer_growth``,
    ``layer_first`` and ``min_angle``; with ``keys`` only those of ``keys`` (the dynamics:
    :data:`pipeline.scenes._pillars_dynamics.DYNAMICS_INTERFACE_KEYS`).  Bad values raise ConfigError.
    """
    from elastocap.pillars.interface import PRESETS, InterfaceSolverSettings

    sv = ctx.solver
    base = PRESETS.get(str(sv.get("preset", "default")), InterfaceSolverSettings())
    knobs = {"mesh_size": ("mesh_size", float), "element_order": ("element_order", int),
             "newton_tol": ("newton_tol", float), "newton_max_iter": ("newton_max_iter", int),
             "newton_damping": ("damping", float), "continuation_steps": ("continuation_steps", int),
             "ring_segments": ("ring_segments", int), "layer_growth": ("layer_growth", float),
             "layer_first": ("layer_first", float), "min_angle": ("min_angle", float)}
    if keys is not None:
        knobs = {k: v for k, v in knobs.items() if k in keys}
    kw = {}
    for key, (field_name, typ) in knobs.items():
        if sv.get(key) is not None:
            kw[field_name] = typ(sv.get(key))
    if "mesh_size" in kw and not 0.0 < kw["mesh_size"] <= 1.0:
        raise ConfigError(f"solver.mesh_size: need 0 < mesh_size <= 1 (units of the spacing D), "
                          f"got {kw['mesh_size']}")
    if "newton_tol" in kw and not kw["newton_tol"] > 0.0:
        raise ConfigError(f"solver.newton_tol: need a positive tolerance, got {kw['newton_tol']}")
    if "ring_segments" in kw and not 8 <= kw["ring_segments"] <= 512:
        raise ConfigError(f"solver.ring_segments: need 8 <= segments <= 512 per tip circle, got "
                          f"{kw['ring_segments']}")
    if "layer_growth" in kw and not 1.0 < kw["layer_growth"] <= 4.0:
        raise ConfigError(f"solver.layer_growth: need 1 < growth <= 4 (thickness ratio of successive "
                          f"rings), got {kw['layer_growth']}")
    if "layer_first" in kw and not 0.0 < kw["layer_first"] <= 2.0:
        raise ConfigError(f"solver.layer_first: need 0 < first <= 2 (first ring / steep-layer width), "
                          f"got {kw['layer_first']}")
    if "min_angle" in kw and not 0.0 <= kw["min_angle"] <= 34.0:
        raise ConfigError(f"solver.min_angle: need 0 <= angle <= 34 degrees (Triangle's refinement does not "
                          f"terminate above), got {kw['min_angle']}")
    for key in ("newton_max_iter", "continuation_steps"):
        if key in kw and kw[key] < 1:
            raise ConfigError(f"solver.{key}: need an integer >= 1, got {kw[key]}")
    try:
        return replace(base, **kw)
    except ValueError as err:
        name = {"element_order": "element_order", "damping": "newton_damping"}
        bad = next((k for k in ("element_order", "damping") if k in str(err)), "")
        raise ConfigError(f"solver.{name.get(bad, 'interface')}: {err} "
                          f"(got {kw.get(bad, '?')})") from None


#: a requested mesh_size this much larger than the longest edge produced is not honoured
MESH_SIZE_SATURATION = 1.5


def warn_saturated_mesh(settings, mesh, scene: str) -> float:
    """Longest edge of ``mesh``; logs a warning when ``solver.mesh_size`` asked for a much
    coarser mesh than the tip circles allow (the size grows from the tips with a fixed
    grading, so beyond ~0.3-0.45 D a larger mesh_size has no effect; the archive records
    both)."""
    from elastocap.pillars.mesh import max_edge_length

    edge = max_edge_length(mesh)
    if settings.mesh_size > MESH_SIZE_SATURATION * edge:
        log.warning("%s: solver.mesh_size = %.3g D is coarser than the mesh can get: the cell size is "
                    "capped by the grading from the tip circles, the longest edge is %.3g D; results "
                    "are those of that mesh (archived as mesh_max_edge)", scene, settings.mesh_size, edge)
    return edge


def settings_record(settings) -> dict:
    """JSON-friendly dict of the interface settings (archived as provenance)."""
    return {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v))
            for k, v in asdict(settings).items()}


def pillar_groups(ctx) -> dict:
    """rho, ell, k_b (= k_p/sigma = 3 EI/(sigma L^3)) and B = EI/(L^2 sigma D) = k_b ell/3."""
    g = ctx.groups
    rho, ell, k_b = float(g["rho_tip"]), float(g["ell"]), float(g["bending_group"])
    return {"rho": rho, "ell": ell, "k_b": k_b, "B": k_b * ell / 3.0}


def scales(ctx) -> dict:
    """SI scales: sigma (N/m), D (m); pressure unit sigma/D (Pa), force unit sigma D (N)."""
    sigma = float(ctx.inputs["material.sigma"].to("N/m").magnitude)
    D = float(ctx.inputs["geometry.D"].to("m").magnitude)
    return {"sigma": sigma, "D": D, "pressure": sigma / D, "force": sigma * D}


def check_array_size(ex) -> tuple[int, int]:
    for key in ("nx", "ny"):
        v = ex.get(key)
        if v is None or int(v) != v or int(v) < 1:
            raise ConfigError(f"exp.{key}: need an integer number of pillars >= 1, got {v}")
    return int(ex.nx), int(ex.ny)


def make_array(ctx, nx: int, ny: int, rho: float | None = None, ell: float | None = None):
    from elastocap.pillars.interface import PillarArray

    pg = pillar_groups(ctx)
    rho = pg["rho"] if rho is None else rho
    ell = pg["ell"] if ell is None else ell
    try:
        return PillarArray(nx, ny, tip_radius=rho, pillar_length=ell)
    except ValueError as err:
        raise ConfigError(f"geometry: {err} (R/D = {rho:.4g}, L/D = {ell:.4g})") from None


def quiet_skfem():
    """scikit-fem logs every basis it builds at INFO; keep the run log readable."""
    logging.getLogger("skfem").setLevel(logging.WARNING)


from pipeline.variable import var  # noqa: E402,F401  (re-exported to the pillar scenes)


def _pair_offsets(n: int) -> np.ndarray:
    """+1 for the first and -1 for the second member of each pair (0, 1), (2, 3), ...;
    0 for an unpaired last index."""
    s = np.zeros(n)
    m = 2 * (n // 2)
    s[:m:2], s[1:m:2] = 1.0, -1.0
    return s


def arrangement(name: str, nx: int, ny: int, rho: float, gap: float, fraction: float) -> np.ndarray:
    """Named tip displacements, shape ``(nx*ny, 2)`` in units of D (see the module docstring)."""
    n = nx * ny
    X = np.zeros((n, 2))
    if name == "vertical":
        return X
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    i, j = i.ravel(), j.ravel()
    d = 0.5 - rho * (1.0 + gap)  # each tip moves this far so that pairs are 2 rho (1+gap) apart
    if name in ("fourfold_cluster", "dimers_x"):
        X[:, 0] = d * _pair_offsets(nx)[i]
    if name in ("fourfold_cluster", "dimers_y"):
        X[:, 1] = d * _pair_offsets(ny)[j]
    if name == "fourfold_cluster":
        # a pillar without a partner in one direction stays vertical altogether
        lone = (_pair_offsets(nx)[i] == 0) | (_pair_offsets(ny)[j] == 0)
        X[lone] = 0.0
    return fraction * X


def tip_displacements(ex, nx: int, ny: int, rho: float) -> tuple[np.ndarray, str]:
    """Tip displacements (N, 2) and a label, validated (ConfigError)."""
    from omegaconf import ListConfig, OmegaConf

    n = nx * ny
    raw = ex.tip_displacements
    if raw is None:
        raw = "vertical"
    if isinstance(raw, str):
        if raw not in ARRANGEMENTS:
            raise ConfigError(f"exp.tip_displacements: unknown arrangement {raw!r}; use one of "
                              f"{', '.join(ARRANGEMENTS)} or a list of {n} [X, Y] pairs")
        gap, frac = float(ex.arrangement_gap), float(ex.arrangement_fraction)
        if not gap >= 0.0:
            raise ConfigError(f"exp.arrangement_gap: need a gap >= 0 (tip diameters), got {gap}")
        if not 0.0 <= frac <= 1.0:
            raise ConfigError(f"exp.arrangement_fraction: need 0 <= fraction <= 1, got {frac}")
        if raw != "vertical" and 2 * rho * (1.0 + gap) >= 1.0:
            raise ConfigError(f"exp.arrangement_gap: tips {2 * rho * (1 + gap):.3g} D apart in a "
                              "cluster would not be closer than their bases; need a smaller gap")
        return arrangement(raw, nx, ny, rho, gap, frac), raw
    if isinstance(raw, ListConfig):
        raw = OmegaConf.to_container(raw)
    try:
        X = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"exp.tip_displacements: expected an arrangement name or a list of {n} "
                          f"[X, Y] pairs of numbers, got {raw!r}") from None
    if X.ndim != 2 or X.shape != (n, 2):
        raise ConfigError(f"exp.tip_displacements: need {n} [X, Y] pairs for {nx}x{ny} pillars, "
                          f"got an array of shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ConfigError("exp.tip_displacements: all displacements must be finite numbers")
    return X, "custom"


def tip_heights(ex, array, X, B: float, elastica: bool = True) -> tuple[np.ndarray, np.ndarray, str]:
    """(h (N,), elastic resistance F_b (N, 2) in sigma D, source label).

    ``elastica=False`` (the component ``elastica_heights`` switched off): the small-deflection
    spring ``F_b = k_b X`` (Appendix D, ``k_b = 3 B / ell``) and ``h = ell`` unless given."""
    from omegaconf import ListConfig, OmegaConf

    from elastocap.errors import ElastocapError
    from elastocap.pillars.stability import elastic_forces_and_heights

    n = array.n_pillars
    if elastica:
        try:
            F_b, h_el = elastic_forces_and_heights(array, X, B)
        except (ElastocapError, ValueError) as err:
            raise ConfigError(f"exp.tip_displacements: the elastica has no state for these "
                              f"displacements ({err}); largest |X| = "
                              f"{np.max(np.hypot(X[:, 0], X[:, 1])):.3g} D, L = "
                              f"{array.pillar_length:.3g} D") from None
        default = "elastica"
    else:
        F_b, h_el = 3.0 * B / array.pillar_length * X, np.full(n, array.pillar_length)
        default = "pillar length (no elastica component)"
    raw = ex.tip_heights
    if raw is None:
        return np.asarray(h_el, float), np.asarray(F_b, float), default
    if isinstance(raw, ListConfig):
        raw = OmegaConf.to_container(raw)
    try:
        h = np.asarray(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"exp.tip_heights: expected null, a number or a list of {n} numbers, "
                          f"got {raw!r}") from None
    if h.size == 1:
        h = np.full(n, float(h[0]))
    if h.size != n:
        raise ConfigError(f"exp.tip_heights: need {n} heights for {array.nx}x{array.ny} pillars, "
                          f"got {h.size}")
    if not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise ConfigError(f"exp.tip_heights: tip elevations must be positive numbers (units of D), "
                          f"got {h.tolist()}")
    return h, np.asarray(F_b, float), "given"


def existence_record(ex_lim: dict) -> dict:
    lo, hi = ex_lim["lower"], ex_lim["upper"]
    return {"lower": float(lo["volume_fraction"]), "upper": float(hi["volume_fraction"]),
            "lower_reason": str(lo["reason"]), "upper_reason": str(hi["reason"]),
            "lower_force_balance": (np.nan if lo.get("force_balance_volume_fraction") is None
                                    else float(lo["force_balance_volume_fraction"])),
            "upper_force_balance": (np.nan if hi.get("force_balance_volume_fraction") is None
                                    else float(hi["force_balance_volume_fraction"])),
            "pressure_bound": float(ex_lim["pressure_bound"]),
            "lower_error": float(lo.get("extrapolation_error", np.nan)),
            "upper_error": float(hi.get("extrapolation_error", np.nan)),
            "lower_last": float(lo.get("last_admissible", lo["volume_fraction"])),
            "upper_last": float(hi.get("last_admissible", hi["volume_fraction"])),
            # admissible states of the continuation (lists of floats: JSON-friendly for
            # the checkpoint of pillars_stability)
            "path": {k: [float(x) for x in v] for k, v in ex_lim.get("path", {}).items()}}


def compute_existence(array, X, h, settings, volume_tol: float, step: float = 0.005) -> dict:
    from elastocap.errors import ElastocapError
    from elastocap.pillars.interface import existence_limit

    try:
        return existence_record(existence_limit(array, X, h, settings, step=step,
                                                volume_tol=volume_tol))
    except ElastocapError as err:
        raise SolverFailure(f"{type(err).__name__} while locating the existence range of the "
                            f"pinned surface: {err}") from None


# ------------------------------------------------------------------------------------------
# the scene
# ------------------------------------------------------------------------------------------
def _validate(ex):
    nx, ny = check_array_size(ex)
    if ex.V_over_Vflat is not None and not (math.isfinite(ex.V_over_Vflat) and ex.V_over_Vflat > 0):
        raise ConfigError(f"exp.V_over_Vflat: need a positive liquid volume fraction, got {ex.V_over_Vflat}")
    if not 0.0 <= ex.limit_margin < 0.05:
        raise ConfigError(f"exp.limit_margin: need 0 <= margin < 0.05 (V/V_flat), got {ex.limit_margin}")
    if not 0.0 < ex.existence_volume_tol <= 0.01:
        raise ConfigError(f"exp.existence_volume_tol: need 0 < tol <= 0.01, got {ex.existence_volume_tol}")
    if not ex.existence_volume_tol < ex.existence_step <= 0.05:
        raise ConfigError(f"exp.existence_step: need existence_volume_tol < step <= 0.05, got "
                          f"{ex.existence_step}")
    if ex.force_probe:
        if not 0.0 < float(ex.probe_displacement) < 0.4:
            raise ConfigError(f"exp.probe_displacement: need 0 < displacement < 0.4 (units of D), got "
                              f"{ex.probe_displacement}")
        if not math.isfinite(float(ex.probe_angle)):
            raise ConfigError(f"exp.probe_angle: need a finite angle (rad), got {ex.probe_angle}")
        if not 0.5 < float(ex.probe_V_over_Vflat) < 1.5:
            raise ConfigError(f"exp.probe_V_over_Vflat: need 0.5 < V/V_flat < 1.5, got "
                              f"{ex.probe_V_over_Vflat}")
    if ex.grid_points_per_spacing < 2:
        raise ConfigError(f"exp.grid_points_per_spacing: need >= 2, got {ex.grid_points_per_spacing}")
    return nx, ny


def _sample(sol, ppd: int):
    """S on a regular grid, NaN inside the tips; the thin slivers between the polygonal
    cells and the tip circles (outside any straight cell) get the tip height."""
    from elastocap.pillars.mesh import pillar_bases

    a = sol.array
    x, y, Z = sol.sample_grid(a.nx * ppd + 1, a.ny * ppd + 1)
    Xg, Yg = np.meshgrid(x, y, indexing="xy")
    c = pillar_bases(a) + sol.tip_positions
    d2 = (Xg[..., None] - c[:, 0]) ** 2 + (Yg[..., None] - c[:, 1]) ** 2
    # points on a tip circle up to round-off count as outside (S = h there), so that the
    # NaN pattern has the symmetry of the tip arrangement
    inside = np.any(d2 < a.tip_radius ** 2 * (1.0 - 1e-9), axis=-1)
    sliver = np.isnan(Z) & ~inside
    if np.any(sliver):
        Z[sliver] = sol.tip_heights[np.argmin(d2[sliver], axis=-1)]
    Z[inside] = np.nan
    return x, y, Z


def run(ctx):
    import xarray as xr

    from elastocap.errors import NoPinnedSurfaceError
    from elastocap.pillars.interface import flat_volume, pressure_bound, solve_interface
    from elastocap.pillars.mesh import check_tip_positions, make_mesh, pillar_bases
    from elastocap.errors import PhysicalLimitError

    quiet_skfem()
    ex = ctx.exp
    nx, ny = _validate(ex)
    pg = pillar_groups(ctx)
    sc = scales(ctx)
    settings = interface_settings(ctx)
    ctx.extra["interface_settings"] = settings_record(settings)
    array = make_array(ctx, nx, ny)
    X, label = tip_displacements(ex, nx, ny, pg["rho"])
    try:
        check_tip_positions(array, X, 0.0)
    except PhysicalLimitError as err:
        raise ConfigError(f"exp.tip_displacements: {err} (tip radius {pg['rho']:.3g} D)") from None
    h, F_b, h_source = tip_heights(ex, array, X, pg["B"], "elastica_heights" in ctx.components)
    Vf = flat_volume(array)
    default_volume = ex.V_over_Vflat is None
    requested = PAPER_FIG6B_V_OVER_VFLAT if default_volume else float(ex.V_over_Vflat)
    adjust = default_volume if ex.adjust_volume is None else bool(ex.adjust_volume)
    vertical = bool(np.all(X == 0.0))
    symmetric = vertical if ex.symmetric_mesh is None else bool(ex.symmetric_mesh)
    if symmetric and not vertical:
        raise ConfigError("exp.symmetric_mesh: the lattice-symmetric mesh needs all tips vertical")

    existence = None
    if ex.compute_existence_limit and "existence_limit" in ctx.components:
        log.info("pillars_interface: locating the existence range of the pinned surface (%dx%d, %s)",
                 nx, ny, label)
        existence = compute_existence(array, X, h, settings, float(ex.existence_volume_tol),
                                          float(ex.existence_step))
        log.info("pillars_interface: pinned surface exists for %.4f < V/V_flat < %.4f",
                 existence["lower"], existence["upper"])

    def range_text(e):
        if e is None:
            return "existence range not computed"
        return (f"a pinned surface exists for {e['lower']:.4f} <= V/V_flat <= {e['upper']:.4f} "
                f"(limits: {e['lower_reason']}, {e['upper_reason']}) on this mesh")

    def nearest(e):
        m = float(ex.limit_margin)
        lo = math.ceil((e["lower"] + m) * 1e4) / 1e4
        hi = math.floor((e["upper"] - m) * 1e4) / 1e4
        return min(max(requested, lo), hi)

    used, reason = requested, ""
    if existence is not None and not existence["lower"] <= requested <= existence["upper"] and adjust:
        used = nearest(existence)
    mesh = make_mesh(array, X, settings, symmetric=True) if symmetric else None

    def attempt(v):
        try:
            return solve_interface(array, X, h, v * Vf, settings, mesh=mesh), None
        except NoPinnedSurfaceError as err:
            return None, err

    sol, err = attempt(used)
    if sol is None:
        if existence is None:
            existence = compute_existence(array, X, h, settings, float(ex.existence_volume_tol),
                                          float(ex.existence_step))
        if not adjust:
            raise SolverFailure(
                f"no pinned liquid surface at V/V_flat = {used:.4f} for {nx}x{ny} pillars "
                f"({label}): {range_text(existence)}; {err}",
                _failure_dataset(existence, requested, used, Vf)) from None
        # the limit depends slightly on the mesh (the scene's mesh may differ from the one
        # existence_limit builds): step inwards, doubling the step, until a surface exists
        tried, used = used, nearest(existence)
        mid = 0.5 * (existence["lower"] + existence["upper"])
        step = max(float(ex.limit_margin), 1e-4)
        for _ in range(8):
            if used != tried:
                sol, err = attempt(used)
                if sol is not None:
                    break
            tried = used
            used = round(used + math.copysign(step, mid - used), 6)
            step *= 2.0
        if sol is None:
            raise SolverFailure(f"no pinned liquid surface found near the existence limit either "
                                f"(last try V/V_flat = {used:.4f}): {range_text(existence)}; {err}",
                                _failure_dataset(existence, requested, used, Vf)) from None
    if used != requested:
        side = "lower" if requested < used else "upper"
        reason = (f"no pinned surface at the requested V/V_flat = {requested:.4f} for {nx}x{ny} "
                  f"pillars ({label}): {range_text(existence)}; solved at the nearest volume "
                  f"where the solve on this scene's mesh succeeds, V/V_flat = {used:.4f} "
                  f"({abs(used - existence[side]):.4f} inside the {side} limit); see "
                  f"docs/errata/pillars-interface.md, I4")
        log.warning("pillars_interface: %s", reason)

    probe = None
    if ex.force_probe:
        Xp = X.copy()
        ang = float(ex.probe_angle)
        Xp[0] = Xp[0] + float(ex.probe_displacement) * np.array([math.cos(ang), math.sin(ang)])
        try:
            check_tip_positions(array, Xp, 0.0)
            probe = solve_interface(array, Xp, h, float(ex.probe_V_over_Vflat) * Vf, settings)
        except (NoPinnedSurfaceError, PhysicalLimitError) as err:
            raise SolverFailure(f"force probe (tip 0 moved by {ex.probe_displacement} D at V/V_flat = "
                                f"{ex.probe_V_over_Vflat}): {err}; exp.force_probe=false skips it") from None

    max_edge = warn_saturated_mesh(settings, sol.mesh, "pillars_interface")
    ppd = int(ex.grid_points_per_spacing)
    xg, yg, Z = _sample(sol, ppd)
    bases = pillar_bases(array)
    n = array.n_pillars
    F = np.asarray(sol.forces, float)
    e = existence or {k: np.nan for k in ("lower", "upper", "lower_force_balance",
                                           "upper_force_balance", "pressure_bound")}
    dvars = {
        "S": var(("y", "x"), Z, "1", "liquid surface height z = S(x, y) / D (NaN inside the tips)"),
        "pressure": var((), sol.pressure, "1", "liquid (gauge) pressure p / (sigma/D)",
                        sign="liquid pressure, negative for a surface sagging below the tips"),
        "pressure_Pa": var((), sol.pressure * sc["pressure"], "Pa", "liquid (gauge) pressure p"),
        "forces": var(("pillar", "component"), F, "1",
                      "horizontal pull of the liquid surface on each tip F_sigma / (sigma D)",
                      method=settings.force_method),
        "forces_N": var(("pillar", "component"), F * sc["force"], "N",
                        "horizontal pull of the liquid surface on each tip F_sigma"),
        "forces_contour": var(("pillar", "component"), np.asarray(sol.forces_contour, float), "1",
                              "F_sigma / (sigma D) from the paper's contour integral (slower convergence)"),
        "elastic_force": var(("pillar", "component"), F_b, "1",
                             "elastica bending resistance F_b / (sigma D) at the tip displacement (along X)"),
        "net_force": var(("pillar", "component"), F - F_b, "1",
                         "net horizontal tip force (F_sigma - F_b) / (sigma D) = c dX/dt / (sigma D)"),
        "net_force_N": var(("pillar", "component"), (F - F_b) * sc["force"], "N",
                           "net horizontal tip force F_sigma - F_b"),
        "tip_displacement": var(("pillar", "component"), X, "1", "tip displacement X / D from the base"),
        "tip_centre": var(("pillar", "component"), bases + X, "1", "tip centre position / D"),
        "base_position": var(("pillar", "component"), bases, "1", "pillar base position / D"),
        "tip_height": var(("pillar",), h, "1", f"tip elevation h / D ({h_source})"),
        "interface_area": var((), sol.area, "1", "liquid-air interface area / D^2 (over the domain A)"),
        "interface_area_m2": var((), sol.area * sc["D"] ** 2, "m2", "liquid-air interface area"),
        "domain_area": var((), array.domain_area, "1", "projected domain area |A| / D^2"),
        "volume": var((), sol.volume, "1", "liquid volume V / D^3, Eq. (2DliquidVol)"),
        "volume_m3": var((), sol.volume * sc["D"] ** 3, "m3", "liquid volume V"),
        "V_flat": var((), Vf, "1", "flat-surface volume V_flat / D^3 = ell (nx ny - N pi rho^2)"),
        "requested_V_over_Vflat": var((), requested, "1", "liquid volume V/V_flat asked for"),
        "used_V_over_Vflat": var((), used, "1", "liquid volume V/V_flat solved at"),
        "volume_adjusted": var((), np.int8(used != requested), "1",
                               "1 if the volume was moved to the nearest one with a pinned surface",
                               reason=reason or "not adjusted"),
        "dofs": var((), np.int64(sol.dofs), "1", "finite-element degrees of freedom"),
        "newton_iterations": var((), np.int64(sol.newton_iterations), "1", "Newton iterations (all continuation steps)"),
        "contact_sine_max": var((), sol.contact_sine, "1", "largest contact-line slope |sin phi| on any tip"),
        "pull_fraction": var((), sol.pull_fraction, "1",
                             "|p| |A| / (2 pi rho N), must stay below 1 for a pinned surface"),
        "pressure_bound": var((), pressure_bound(array), "1", "force-balance bound 2 pi rho N / |A| on |p|"),
        "existence_lower_V_over_Vflat": var((), e["lower"], "1",
                                            "lowest V/V_flat with a pinned surface (this arrangement, this mesh)",
                                            reason=str(e.get("lower_reason", "not computed"))),
        "existence_upper_V_over_Vflat": var((), e["upper"], "1",
                                            "highest V/V_flat with a pinned surface (this arrangement, this mesh)",
                                            reason=str(e.get("upper_reason", "not computed"))),
        "force_balance_lower_V_over_Vflat": var((), e["lower_force_balance"], "1",
                                                "V/V_flat below which the force balance |p||A| < 2 pi rho N fails"),
        "force_balance_upper_V_over_Vflat": var((), e["upper_force_balance"], "1",
                                                "V/V_flat above which the force balance |p||A| < 2 pi rho N fails"),
        "rho": var((), pg["rho"], "1", "tip radius R/D"),
        "ell": var((), pg["ell"], "1", "pillar length L/D"),
        "k_b": var((), pg["k_b"], "1", "vertical-pillar tip stiffness 3 EI/(sigma L^3)"),
        "B": var((), pg["B"], "1", "elastocapillary group EI/(L^2 sigma D)"),
        "sigma": var((), sc["sigma"], "N m-1", "surface tension"),
        "D": var((), sc["D"], "m", "pillar spacing"),
        "mesh_size": var((), settings.mesh_size, "1", "bulk mesh edge length / D"),
        "mesh_max_edge": var((), max_edge, "1",
                             "longest mesh edge / D actually produced (mesh_size is an upper bound)"),
        "element_order": var((), np.int8(settings.element_order), "1", "finite-element order (1: P1, 2: P2)"),
    }
    if probe is not None:
        dvars["probe_pressure"] = var((), probe.pressure, "1",
                                      "force probe: pressure p / (sigma/D) with tip 0 displaced",
                                      V_over_Vflat=float(ex.probe_V_over_Vflat),
                                      displacement=float(ex.probe_displacement), angle=float(ex.probe_angle))
        dvars["probe_forces"] = var(("pillar", "component"), np.asarray(probe.forces, float), "1",
                                    "force probe: pull of the surface on each tip / (sigma D), tip 0 displaced")
        dvars["probe_tip_contact_sine"] = var(("pillar",), np.asarray(probe.tip_contact_sine, float), "1",
                                              "force probe: largest contact-line |sin phi| on each tip")
        dvars["probe_dofs"] = var((), np.int64(probe.dofs), "1", "force probe: finite-element dofs")
    if existence is not None:
        dvars["existence_lower_error"] = var((), e.get("lower_error", np.nan), "1",
                                             "estimated error of the lower limit (extrapolation to phi = 90 deg)")
        dvars["existence_upper_error"] = var((), e.get("upper_error", np.nan), "1",
                                             "estimated error of the upper limit (extrapolation to phi = 90 deg)")
        dvars["existence_lower_last_admissible"] = var((), e.get("lower_last", np.nan), "1",
                                                       "last V/V_flat solved below V_flat before the limit")
        dvars["existence_upper_last_admissible"] = var((), e.get("upper_last", np.nan), "1",
                                                       "last V/V_flat solved above V_flat before the limit")
    coords = {
        "x": var(("x",), xg, "1", "x / D (pillar spacing)"),
        "y": var(("y",), yg, "1", "y / D (pillar spacing)"),
        "pillar": var(("pillar",), np.arange(n), "1", "pillar index k = j nx + i"),
        # string labels as an auxiliary coordinate (CF: coordinate variables are numeric);
        # select with ds.set_xindex("component_name").sel(component_name="x")
        "component_name": var(("component",), COMPONENT_NAMES, "1", "horizontal component (x or y)"),
    }
    path = (existence or {}).get("path")
    if path:
        dvars["existence_path_pressure"] = var(
            ("existence_path_V_over_Vflat",), np.asarray(path["pressure"], float), "1",
            "pressure p / (sigma/D) of the admissible states passed by the existence search "
            "(unstructured mesh)")
        dvars["existence_path_area"] = var(("existence_path_V_over_Vflat",),
                                           np.asarray(path["area"], float), "1",
                                           "interface area / D^2 along the existence search")
        dvars["existence_path_contact_sine"] = var(
            ("existence_path_V_over_Vflat",), np.asarray(path["contact_sine"], float), "1",
            "largest contact-line |sin phi| along the existence search")
        coords["existence_path_V_over_Vflat"] = var(
            ("existence_path_V_over_Vflat",), np.asarray(path["volume_fraction"], float), "1",
            "V/V_flat of the admissible states passed by the existence search (1 +- k existence_step "
            "away from the limits, the same on every mesh)")
    if ex.archive_mesh:
        m = sol.mesh
        nv = int(m.t.max()) + 1
        # the triangulation in the UGRID 1.0 layout (pipeline/archive_ugrid.py): unstructured-mesh
        # tools (xugrid, Panoply) read it; lengths / D
        from pipeline.archive_ugrid import mesh_variables, on_mesh

        dvars.update(mesh_variables("mesh", m.p[0, :nv], m.p[1, :nv], m.t.T, "node", "triangle", "corner",
                                    "liquid surface mesh"))
        dvars["S_node"] = var(("node",), sol.S[sol.basis.nodal_dofs[0, :nv]], "1",
                              "liquid surface height S / D at the mesh vertices", **on_mesh("mesh", "node"))
        coords["node"] = var(("node",), np.arange(nv), "1", "mesh vertex index")
        coords["triangle"] = var(("triangle",), np.arange(m.t.shape[1]), "1", "mesh triangle index")
        coords["corner"] = var(("corner",), np.arange(3), "1", "triangle corner")
    ds = xr.Dataset(dvars, coords=coords)
    ds.attrs.update({"arrangement": label, "tip_height_source": h_source,
                     "volume_adjusted_reason": reason, "symmetric_mesh": int(symmetric),
                     "mesh_kind": type(sol.mesh).__name__})
    return ds


def _failure_dataset(existence, requested, used, Vf):
    import xarray as xr

    e = existence
    return xr.Dataset({
        "requested_V_over_Vflat": var((), requested, "1", "liquid volume V/V_flat asked for"),
        "attempted_V_over_Vflat": var((), used, "1", "liquid volume V/V_flat attempted"),
        "existence_lower_V_over_Vflat": var((), e["lower"], "1", "lowest V/V_flat with a pinned surface",
                                            reason=e["lower_reason"]),
        "existence_upper_V_over_Vflat": var((), e["upper"], "1", "highest V/V_flat with a pinned surface",
                                            reason=e["upper_reason"]),
        "V_flat": var((), Vf, "1", "flat-surface volume V_flat / D^3"),
    })


def figures(ds, outdir):
    from pipeline.figures.pillars import interface_figures

    return interface_figures(ds, outdir)


def _path_errors(ds_run, ds_ref) -> tuple[float, float]:
    """Largest relative pressure and area differences along the existence search, at the
    volumes both archives passed through (NaN when they share none)."""
    if "existence_path_pressure" not in ds_run or "existence_path_pressure" not in ds_ref:
        return math.nan, math.nan
    v_run = np.asarray(ds_run["existence_path_V_over_Vflat"].values, float)
    v_ref = np.asarray(ds_ref["existence_path_V_over_Vflat"].values, float)
    i, j = np.nonzero(np.abs(v_run[:, None] - v_ref[None, :]) < 1e-9)
    if i.size == 0:
        return math.nan, math.nan
    out = []
    for name in ("existence_path_pressure", "existence_path_area"):
        a = np.asarray(ds_run[name].values, float)[i]
        b = np.asarray(ds_ref[name].values, float)[j]
        scale = float(np.max(np.abs(b)))
        out.append(float(np.max(np.abs(a - b))) / scale if scale > 0 else float(np.max(np.abs(a - b))))
    return out[0], out[1]


def accuracy_metrics(ds_run, ds_ref) -> dict:
    """Errors users care about: pressure, forces (relative to the largest reference force,
    absolute when all vanish), interface area and the existence limits.

    Pressure and area are compared at equal volumes.  When the reference solved at the
    requested volume they are those of the solved surface (``pressure_rel``,
    ``area_rel``; NaN if the run's volume was moved and the reference's was not).  When the
    reference's volume was *adjusted* (the default run: the paper's 0.85 moved to just
    inside the existence limit, which every mesh places differently), the solved surfaces
    sit at different volumes and their difference would mostly measure the shift of the
    limit; the pressure and area are then compared along the existence search instead, at
    the volumes ``V/V_flat = 1 +- k existence_step`` both runs passed through
    (``path_pressure_rel``, ``path_area_rel``: largest difference over those volumes,
    relative to the reference's largest value).  The existence limits themselves are the
    ``existence_*_abs`` columns.
    """
    def rel(a, b):
        a, b = float(a), float(b)
        return abs(a - b) / abs(b) if b else abs(a - b)

    Fr = np.asarray(ds_ref["forces"].values)
    scale = float(np.max(np.abs(Fr)))
    dF = float(np.max(np.abs(np.asarray(ds_run["forces"].values) - Fr)))
    same_volume = abs(float(ds_run["used_V_over_Vflat"]) - float(ds_ref["used_V_over_Vflat"])) < 1e-12
    if int(ds_ref["volume_adjusted"]) and "existence_path_pressure" in ds_ref:
        p_err, a_err = _path_errors(ds_run, ds_ref)
        out = {"path_pressure_rel": p_err, "path_area_rel": a_err}
    else:
        out = {"pressure_rel": rel(ds_run["pressure"], ds_ref["pressure"]) if same_volume else math.nan,
               "area_rel": rel(ds_run["interface_area"], ds_ref["interface_area"]) if same_volume else math.nan}
    if scale > 1e-12:  # displaced tips: the run's own forces mean something
        out["forces_rel"] = dF / scale
    if "probe_forces" in ds_run and "probe_forces" in ds_ref:
        # the force probe (tip 0 displaced, a fixed volume on every preset)
        out["probe_pressure_rel"] = rel(ds_run["probe_pressure"], ds_ref["probe_pressure"])
        Pr = np.asarray(ds_ref["probe_forces"].values)
        out["probe_forces_rel"] = float(np.max(np.abs(np.asarray(ds_run["probe_forces"].values) - Pr))
                                        / np.max(np.abs(Pr)))
    for k in ("existence_lower_V_over_Vflat", "existence_upper_V_over_Vflat"):
        if np.isfinite(float(ds_ref[k])):
            out[k + "_abs"] = abs(float(ds_run[k]) - float(ds_ref[k]))
    return out


def check(ctx) -> None:
    """Inputs before anything runs: the parameters, the solver knobs, and the mesh fits in memory."""
    from pipeline.config import pillar_memory_guard

    _validate(ctx.exp)
    pillar_memory_guard(ctx, int(ctx.exp.nx) * int(ctx.exp.ny))


SCENE = Scene(name="pillars_interface",
              title="elastocap: liquid surface pinned on a pillar array (Sec. III.B, Fig. 6a-b)",
              run=run, exp_schema=PillarsInterfaceExp, geometry_kind="pillars",
              components=("pinned_interface", "elastica_heights", "existence_limit"),
              check=check, figures=figures, accuracy_metrics=accuracy_metrics)
