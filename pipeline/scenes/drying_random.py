"""Scene ``drying_random``: drying with uniform random perturbations of tilts and volumes (Fig. 5c-d, Movie 4).

Initial state: ``theta_n = pi/2 (1 + amplitude u_n)`` and ``V_n = V_over_d d (1 + amplitude w_n)``
with ``u_n, w_n`` independent and uniform on [-1, 1], drawn from the run's seeded generator
(``seed=...``), so "at most 5%" relative perturbations for the paper's ``amplitude = 0.05``.
Evaporation and stopping as in the scene ``drying`` (pipeline/scenes/drying.py).

Bundles: the geometric rule of :mod:`elastocap.lamellae.bundles`, the same in every scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import custom, drying_time_rule, num
from pipeline.runner import ExpBase
from pipeline.scenes import Scene
from pipeline.scenes.drying import accuracy_metrics, COMPONENTS, _var, run_drying_scene


@dataclass(frozen=True)
class DryingRandomExp(ExpBase):
    n_plates: int = num(100, ">=2", "a periodic array needs at least two plates")
    V_over_d: float = num(0.92, "(0,1.2]", "liquid between the plates")  #: mean initial V_n / V_flat
    amplitude: float = num(0.05, "[0,0.5)", "a perturbation, not a new state")  #: maximum relative perturbation of theta_n and V_n
    drying_time: str = custom("7 s", drying_time_rule, "tau_e: a positive time, or empty for material.tau_e")  #: tau_e: time in which the unperturbed vertical array dries
    t_end: float = num(4000.0, ">0", "a positive time limit (tau_m)")  #: safety bound, tau_m (about 13 drying times); runs end all_dry or trapped
    t_after_dry: float = num(5.0, ">=0", "a time after the last cell dried (tau_m) is not negative")  #: keep integrating this long after the last cell is dry, tau_m
    display_plates: int = num(31, ">=1", "at least one plate is shown")  #: plates shown in snapshots and movies (paper's Movie 4: 31)


def initial_state(ctx):
    """(theta0, V0, u, w) from the run's seeded generator (the module docstring's formulas)."""
    e = ctx.exp
    N, d = int(e.n_plates), float(ctx.groups["d"])
    u = ctx.rng.uniform(-1.0, 1.0, N)
    w = ctx.rng.uniform(-1.0, 1.0, N)
    theta0 = 0.5 * np.pi * (1.0 + e.amplitude * u)
    V0 = e.V_over_d * d * (1.0 + e.amplitude * w)
    return theta0, V0, u, w


def run(ctx):
    from pipeline.errors import ConfigError

    e = ctx.exp
    N = int(e.n_plates)
    if N < 2:
        raise ConfigError(f"exp.n_plates: need at least 2 plates for a periodic array, got {N}")
    if not 0 < e.V_over_d <= 1.2:
        raise ConfigError(f"exp.V_over_d: must be in (0, 1.2] (liquid between the plates), got {e.V_over_d}")
    if not 0 <= e.amplitude < 0.5:
        raise ConfigError(f"exp.amplitude: must be in [0, 0.5) (a perturbation, not a new state), got {e.amplitude}")
    from pipeline.scenes.drying import check_wet_volume

    check_wet_volume(ctx, "exp.V_over_d", float(e.V_over_d) * (1.0 - float(e.amplitude)), e.V_over_d)
    theta0, V0, u, w = initial_state(ctx)
    extra = {"theta_initial_perturbation": _var(("plate",), u, "1", "u_n: theta_n(0) = pi/2 (1 + amplitude u_n)"),
             "volume_initial_perturbation": _var(("cell",), w, "1", "w_n: V_n(0) = V_over_d d (1 + amplitude w_n)"),
             "amplitude": _var((), np.float64(e.amplitude), "1", "maximum relative initial perturbation"),
             "display_plates": _var((), np.int32(e.display_plates), "1", "plates shown in the figures")}
    return run_drying_scene(ctx, theta0, V0, float(e.V_over_d), extra_vars=extra)


def figures(ds, outdir):
    from pipeline.figures import lamellae

    return lamellae.scene_figures(ds, outdir)


def check(ctx) -> None:
    """Inputs before anything runs: the state and output fit in memory."""
    from pipeline.config import lamella_memory_guard

    lamella_memory_guard(ctx, int(ctx.exp.n_plates), float(ctx.exp.t_end))


SCENE = Scene(name="drying_random", title="elastocap: drying of a plate array with random initial perturbations",
              run=run, exp_schema=DryingRandomExp, geometry_kind="lamellae", components=COMPONENTS, check=check, figures=figures,
              accuracy_metrics=accuracy_metrics)
