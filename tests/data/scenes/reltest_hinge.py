"""Test-only scene ``reltest_hinge`` (loaded through ELASTOCAP_SCENE_PATH by the reliability tests).

A rigid lamella on an elastic hinge, randomly forced: ``theta'' = -k_b sin(theta) - c theta'
+ f xi(t)`` with ``xi`` drawn from the run's seeded generator, integrated with fixed-step RK4
(dimensionless time).  It is deliberately simple, deterministic and checkpointed exactly as
pipeline/checkpoint.py documents, so that the tests can kill it (SIGKILL, Ctrl-C) at any
moment, resume it, and make it fail on purpose.

Parameters: ``n_steps``, ``dt``, ``damping``, ``forcing``, ``sleep_s`` (wall time per step,
to make the run long enough to interrupt), ``fail_at`` (step at which to fail; -1 never) and
``fail_kind`` (``"convergence"``: raise elastocap's ConvergenceError; ``"solver"``: raise
SolverFailure with the trajectory so far).  Its one figure (``figures=true``) is the angle
over time above ``figure_noise_px`` x ``figure_noise_px`` pixels of seeded noise (0: none), so
that the tests can make a PNG of a known, incompressible size (full-disk tests).

Event hooks for the process tests (environment variables, so that they do not enter the
configuration and its hash): the run stops itself with SIGSTOP, once, at a defined moment,
and the test (waiting for that with ``waitpid(WUNTRACED)``) kills, interrupts or continues
it, instead of sleeping and hoping the run is where it should be:

* ``RELTEST_HINGE_STOP_AT=K``: after step K (and its checkpoint, if one was due);
* ``RELTEST_HINGE_STOP_AFTER_SAVE_FROM=K``: after the first checkpoint saved at a step >= K;
* ``RELTEST_HINGE_STOP_SEED=S``: only in the run with ``seed=S`` (sweeps).
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.runner import ExpBase
from pipeline.scenes import Scene


@dataclass(frozen=True)
class HingeExp(ExpBase):
    n_steps: int = 400
    dt: float = 0.01
    damping: float = 0.3
    forcing: float = 0.5
    sleep_s: float = 0.0
    fail_at: int = -1
    fail_kind: str = "convergence"
    figure_noise_px: int = 0


def _rhs(y, k_b, c, f):
    return np.array([y[1], -k_b * np.sin(y[0]) - c * y[1] + f])


def _dataset(ts, ys):
    import xarray as xr

    ys = np.asarray(ys, dtype=float).reshape(-1, 2)
    return xr.Dataset(
        {"theta": ("t", ys[:, 0], {"units": "rad", "long_name": "hinge angle"}),
         "omega": ("t", ys[:, 1], {"units": "1", "long_name": "angular velocity times tau_m"})},
        coords={"t": ("t", np.asarray(ts, dtype=float), {"units": "1", "long_name": "time / tau_m"})})


def run(ctx):
    from elastocap.errors import ConvergenceError
    from pipeline.errors import SolverFailure

    import logging

    e = ctx.exp
    logging.getLogger("pipeline").info("reltest_hinge: computing %d steps", e.n_steps)  # tests wait for it
    k_b = float(ctx.groups.get("k_b", 1.0))
    ck = ctx.checkpoint
    resumed = ck.load() if (ck is not None and ctx.cfg.resume) else None
    if resumed is None:
        step, y = 0, np.array([0.2, 0.0])
        ts, ys = [0.0], [y.copy()]
    else:
        state, meta = resumed
        step, y = int(meta["step"]), state["y"]
        ts, ys = list(state["ts"]), list(state["ys"])
        ctx.rng.bit_generator.state = meta["rng"]
        ctx.extra["resumed_from_step"] = step
    stop_at = int(os.environ.get("RELTEST_HINGE_STOP_AT", "-1"))
    stop_save = int(os.environ.get("RELTEST_HINGE_STOP_AFTER_SAVE_FROM", "-1"))
    armed = os.environ.get("RELTEST_HINGE_STOP_SEED", str(ctx.cfg.seed)) == str(ctx.cfg.seed)
    if e.figure_noise_px:
        ctx.extra["figure_noise_px"] = int(e.figure_noise_px)
    while step < e.n_steps:
        if step == e.fail_at:
            if e.fail_kind == "solver":
                raise SolverFailure(f"step-size underflow at step {step} (t={ts[-1]:.3g})", _dataset(ts, ys))
            raise ConvergenceError(f"Newton did not converge at step {step}")
        f = e.forcing * float(ctx.rng.standard_normal())
        h = e.dt
        k1 = _rhs(y, k_b, e.damping, f)
        k2 = _rhs(y + h / 2 * k1, k_b, e.damping, f)
        k3 = _rhs(y + h / 2 * k2, k_b, e.damping, f)
        k4 = _rhs(y + h * k3, k_b, e.damping, f)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step += 1
        ts.append(step * h)
        ys.append(y.copy())
        if e.sleep_s:
            time.sleep(e.sleep_s)
        saved = False
        if ck is not None and ck.due():
            saved = ck.save({"y": y, "ts": np.asarray(ts), "ys": np.asarray(ys)},
                            {"step": step, "rng": ctx.rng.bit_generator.state}) is not None
        if armed and (step == stop_at or (saved and 0 <= stop_save <= step)):
            armed = False
            os.kill(os.getpid(), signal.SIGSTOP)  # the test kills, interrupts or continues us
    return _dataset(ts, ys)


def figures(ds, outdir):
    from pipeline.figures import pyplot

    plt = pyplot()
    n = int(ds.attrs.get("extra_figure_noise_px", "0"))
    fig, axes = plt.subplots(1, 2 if n else 1, figsize=(8 if n else 4, 4), squeeze=False)
    axes[0, 0].plot(ds["t"].values, ds["theta"].values)
    axes[0, 0].set_xlabel("t / tau_m")
    axes[0, 0].set_ylabel("theta / rad")
    if n:
        axes[0, 1].imshow(np.random.default_rng(0).random((n, n)), interpolation="nearest")
    out = Path(outdir) / "reltest_hinge_theta.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return [out]


SCENE = Scene(name="reltest_hinge", title="reliability test scene: randomly forced elastic hinge",
              run=run, exp_schema=HingeExp, geometry_kind="lamellae", components=(), figures=figures)
