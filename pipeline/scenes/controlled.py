"""Scene ``controlled``: coarsening of a periodic plate array at fixed cell volumes (Fig. 4).

Initial state (Sec. II.D.1): ``n_plates`` vertical plates except plate ``perturbed_plate``
(0-based; the paper's "first plate") tilted to ``pi/2 (1 + perturbation)`` (0.1%), every
cell at ``V/d = V_over_d`` (V_flat = d), no evaporation.

Stops at ``t_end`` or at the first output time that is a *stable steady state*:
``max_n |dtheta_n/dt| < steady_rate`` **and** the Hessian of the total energy at fixed
volumes is positive definite (every eigenvalue of ``d(dtheta/dt)/dtheta`` below
``-steady_margin``), so that a slow plateau on a saddle (a metastable dimer state before the
quadrimers) is not mistaken for the end.  The stop reason is recorded (``stop_reason``).
Multirun over the paper's cases: ``-m +exp=controlled exp.V_over_d=0.95,0.92,0.8,0.7,0.4``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import num
from pipeline.runner import ExpBase
from pipeline.scenes import Scene
from pipeline.scenes.drying import accuracy_metrics, _var, run_dynamics, trajectory_dataset

COMPONENTS = ("meniscus_full", "hinge_elasticity", "viscoelastic_damping")


@dataclass(frozen=True)
class ControlledExp(ExpBase):
    n_plates: int = num(32, ">=2", "a periodic array needs at least two plates")
    V_over_d: float = num(0.92, "(0,1.2]", "liquid between the plates")  #: V_n / V_flat, fixed
    perturbed_plate: int = num(0, ">=0", "a 0-based plate index below exp.n_plates")  #: 0-based index of the tilted plate
    perturbation: float = num(0.001, "(0,0.5]", "a small positive relative tilt; 0 leaves the symmetric state unperturbed")  #: relative tilt perturbation of that plate
    t_end: float = num(600.0, ">0", "a positive time limit (tau_m)")  #: time limit, tau_m
    steady_rate: float = num(1e-7, ">0", "a positive rate threshold (rad/tau_m)")  #: rad / tau_m
    steady_margin: float = num(1e-6, ">=0", "a stability margin (1/tau_m) is not negative")  #: required stability margin of the linearised dynamics (1/tau_m)
    display_plates: int = num(32, ">=1", "at least one plate is shown")


def make_steady(model, rate_tol: float, margin: float):
    """The stable-steady-state test used by this scene (see the module docstring)."""

    def steady(t, theta, V, wet, max_rate):
        if max_rate >= rate_tol:
            return False
        J = model.jacobian(theta, V, wet)[: model.n, : model.n]
        if model.n <= 4000:
            ev = np.linalg.eigvalsh(0.5 * (J + J.T).toarray())
            return bool(ev.max() < -margin)
        from scipy.sparse.linalg import eigsh

        ev = eigsh(0.5 * (J + J.T), k=1, which="LA", return_eigenvectors=False)
        return bool(ev.max() < -margin)

    return steady


def run(ctx):
    from pipeline.errors import ConfigError
    from pipeline.scenes.drying import build_model, check_wet_volume

    e = ctx.exp
    N = int(e.n_plates)
    if N < 2:
        raise ConfigError(f"exp.n_plates: need at least 2 plates for a periodic array, got {N}")
    if not 0 <= int(e.perturbed_plate) < N:
        raise ConfigError(f"exp.perturbed_plate: must be a 0-based plate index in [0, {N - 1}], got {e.perturbed_plate}")
    if not 0 < e.V_over_d <= 1.2:
        raise ConfigError(f"exp.V_over_d: must be in (0, 1.2] (liquid between the plates), got {e.V_over_d}")
    check_wet_volume(ctx, "exp.V_over_d", float(e.V_over_d), e.V_over_d)
    d = float(ctx.groups["d"])
    theta0 = np.full(N, 0.5 * np.pi)
    theta0[int(e.perturbed_plate)] *= 1.0 + float(e.perturbation)
    V0 = np.full(N, float(e.V_over_d) * d)
    steady = make_steady(build_model(ctx, 0.0), float(e.steady_rate), float(e.steady_margin))
    extra = {"perturbed_plate": _var((), np.int32(e.perturbed_plate), "1", "0-based index of the tilted plate"),
             "display_plates": _var((), np.int32(e.display_plates), "1", "plates shown in the figures"),
             "steady_rate": _var((), np.float64(e.steady_rate), "1", "steady criterion on max |dtheta/dt| (rad/tau_m)")}

    def to_dataset(traj):
        ds = trajectory_dataset(ctx, traj, V_nominal=float(e.V_over_d), extra_vars=extra)
        ds["steady"] = _var((), np.int8(traj.status == "steady"), "1", "the run reached a stable steady state (1)")
        return ds

    _, traj = run_dynamics(ctx, theta0, V0, t_end=float(e.t_end), eps=0.0, steady=steady, to_dataset=to_dataset)
    return to_dataset(traj)


def figures(ds, outdir):
    from pipeline.figures import lamellae

    return lamellae.scene_figures(ds, outdir)


def check(ctx) -> None:
    """Inputs before anything runs: the perturbed plate exists, the state and output fit in memory."""
    from pipeline.config import lamella_memory_guard
    from pipeline.errors import ConfigError

    e = ctx.exp
    if not 0 <= int(e.perturbed_plate) < int(e.n_plates):
        raise ConfigError(f"exp.perturbed_plate: must be a 0-based plate index in [0, {int(e.n_plates) - 1}], got {e.perturbed_plate}")
    lamella_memory_guard(ctx, int(e.n_plates), float(e.t_end))


SCENE = Scene(name="controlled", title="elastocap: coarsening of a plate array at controlled liquid volume",
              run=run, exp_schema=ControlledExp, geometry_kind="lamellae", components=COMPONENTS, check=check, figures=figures,
              accuracy_metrics=accuracy_metrics)
