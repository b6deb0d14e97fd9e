"""Run one scene from a composed configuration and write its archive.

:func:`run_job` is what ``python -m pipeline run`` executes inside Hydra's job: validate the
configuration (pint units, ranges, the scene's own schema), derive the dimensionless
groups, run the scene, write exactly one archive atomically into the run directory, render
the scene's figures from the archive, and print the archive path as the last line.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np
from omegaconf import DictConfig, OmegaConf

from elastocap.errors import ElastocapError
from pipeline.config import custom, text
from pipeline.errors import ConfigError, SolverFailure

log = logging.getLogger("pipeline")


@dataclass(frozen=True)
class ExpBase:
    """Fields every scene's ``exp`` schema has (scene schemas subclass this)."""

    scene: str = text("", "the scene's name (pipeline/scenes/NAME.py)")
    #: model components the scene uses (checked against Scene.components in prepare)
    components: list = custom(None, lambda k, v: None, "a subset of the scene's components", factory=list)
    description: str = text("", "what the scene reproduces, recorded in the archive")


@dataclass
class RunContext:
    """What a scene's ``run`` receives."""

    cfg: DictConfig  #: the full composed config (read-only)
    inputs: dict  #: checked pint quantities, by dotted key
    rows: list  #: derived-quantity table (pipeline.params.Row)
    groups: dict  #: dimensionless groups (plain floats), tau_m_s in seconds
    solver: DictConfig  #: accuracy knobs
    exp: DictConfig  #: the scene's typed parameters
    rng: np.random.Generator
    run_dir: Path
    components: tuple = ()
    extra: dict = field(default_factory=dict)  #: scenes may record extra provenance here
    checkpoint: Any = None  #: pipeline.checkpoint.Checkpointer for long runs (None: disabled)


@dataclass
class Prepared:
    scene: Any
    ctx: RunContext
    config: dict


def prepare(cfg: DictConfig, run_dir: Path) -> Prepared:
    """Validate ``cfg`` and build the scene's run context.  Raises ConfigError."""
    from pipeline import params, scenes
    from pipeline.config import physical_inputs, validate_exp

    exp = cfg.get("exp")
    if exp is None or not isinstance(exp, DictConfig) or not exp.get("scene"):
        raise ConfigError(f"exp: no scene selected; add +exp=NAME with NAME one of: {', '.join(scenes.available())}")
    scene = scenes.get(str(exp.scene))
    exp_typed = validate_exp(scene.name, scene.exp_schema, exp)
    comps = tuple(exp_typed.components) if exp_typed.components else scene.components
    unknown = set(comps) - set(scene.components)
    if unknown:
        raise ConfigError(f"exp.components: scene '{scene.name}' has no component(s) {sorted(unknown)}; "
                          f"it offers {list(scene.components)}")
    inputs = physical_inputs(cfg)
    kind = str(cfg.geometry.kind)
    if scene.geometry_kind not in ("any", kind):
        raise ConfigError(f"geometry.kind: scene '{scene.name}' needs {scene.geometry_kind} geometry, "
                          f"got {kind} (use +geometry=... or the scene's defaults)")
    rows = params.derive(inputs)
    grp = params.groups(rows)
    config = OmegaConf.to_container(cfg, resolve=True)
    ctx = RunContext(cfg=cfg, inputs=inputs, rows=rows, groups=grp, solver=cfg.solver, exp=exp_typed,
                     rng=np.random.default_rng(int(cfg.seed)), run_dir=run_dir, components=comps)
    # Reliability: every run gets a Checkpointer (pipeline/checkpoint.py documents how scenes
    # use it).  Constructing it validates checkpoint_interval (ConfigError) and writes nothing.
    from pipeline.checkpoint import Checkpointer

    ctx.checkpoint = Checkpointer(run_dir, cfg.get("checkpoint_interval", 30.0), config=config)
    # Inputs: the scene's own checks (relations between keys, memory estimates) run here too,
    # before Hydra creates a directory (preflight calls prepare for every job)
    if scene.check is not None:
        scene.check(ctx)
    return Prepared(scene=scene, ctx=ctx, config=config)


def execute(prep: Prepared, overrides: list[str]) -> Path:
    """Run a prepared scene, write its archive and figures; return the archive path.

    Reliability: the run holds its run directory (:func:`pipeline.runlock.run_dir_lock`)
    from the first write to the last figure; a run directory another live run holds is
    refused with :class:`~pipeline.runlock.RunDirBusy` (exit status 2, naming the holder),
    before anything is touched.
    """
    from pipeline.runlock import run_dir_lock

    with run_dir_lock(prep.ctx.run_dir):
        return _execute_locked(prep, overrides)


class _Phases:
    """Wall and CPU seconds of the phases of a run (Speed, issue 17), logged as one line.

    ``start-up`` is everything before the run's own work (interpreter, imports, composing
    and checking the configuration), measured from the process's start where the platform
    tells it (Linux ``/proc``), else from the first mark; ``cpu`` is this process's CPU time
    (user + system), plus the figure helper's where it has one.
    """

    def __init__(self):
        self.marks = [("start-up", _process_age(), time.process_time())]
        self.t0 = time.perf_counter() - self.marks[0][1]
        self.helper_cpu = 0.0

    def mark(self, name: str) -> None:
        """End phase ``name`` now."""
        self.marks.append((name, time.perf_counter() - self.t0, time.process_time()))

    def line(self) -> str:
        parts, (w0, c0) = [], (0.0, 0.0)
        for name, w, c in self.marks:
            parts.append(f"{name} {w - w0:.2f} s (cpu {c - c0:.2f} s)")
            w0, c0 = w, c
        tail = f"; figure helper cpu {self.helper_cpu:.2f} s" if self.helper_cpu else ""
        return (f"timings: {', '.join(parts)}; total {w0:.2f} s, process cpu {c0:.2f} s" + tail)


def _process_age() -> float:
    """Seconds since this process started (Linux: from /proc; elsewhere 0)."""
    try:
        with open("/proc/self/stat") as fh:
            start_ticks = float(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            up = float(fh.read().split()[0])
        import os

        return max(0.0, up - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError, AttributeError):
        return 0.0


def _figure_helper(scene, ctx):
    """Speed: the figure helper (:mod:`pipeline.figures.parallel`) for scenes whose figures
    use it, when figures are on; None otherwise."""
    if not (ctx.cfg.get("figures", True) and scene.figures is not None):
        return None
    from pipeline.figures import lamellae

    if scene.name not in lamellae.HELPED_SCENES:
        return None
    from pipeline.figures import parallel

    return parallel.start()


def _execute_locked(prep: Prepared, overrides: list[str]) -> Path:
    phases = _Phases()
    from pipeline.figures import parallel

    try:
        path = _execute_phases(prep, overrides, phases)
    except BaseException:
        parallel.stop(kill=True)
        raise
    phases.helper_cpu = parallel.stop()
    log.info(phases.line())
    return path


def _execute_phases(prep: Prepared, overrides: list[str], phases: _Phases) -> Path:
    scene, ctx = prep.scene, prep.ctx
    from pipeline.archive import Provenance, write_archive
    from pipeline.diskspace import DiskFull

    # after xarray's import (the helper inherits it), before the simulation (while it runs,
    # the helper imports matplotlib on the other core)
    _figure_helper(scene, ctx)

    solver = OmegaConf.to_container(ctx.solver, resolve=True)
    prov = Provenance.new(scene=scene.name, config=prep.config, overrides=overrides,
                          seed=int(ctx.cfg.seed), solver_settings=solver, components=list(ctx.components))
    from pipeline.hashing import config_hash

    prov.extra["config_hash"] = config_hash(prep.config)
    out_name = ctx.cfg.get("out_name") or f"{scene.name}.nc"
    path = ctx.run_dir / out_name
    t0 = time.perf_counter()
    failure: Optional[SolverFailure] = None
    # Reliability: temporary archives left by killed runs go (only those of dead processes:
    # a live writer's is never touched); a checkpoint written under another configuration
    # is refused (ConfigError, exit 2) before any work is done.
    from pipeline.runlock import remove_dead_temporaries

    remove_dead_temporaries(path.parent, f".{path.name}.tmp-*")
    ckpt = ctx.checkpoint
    if ckpt is not None and ctx.cfg.get("resume", False):
        ckpt.check()
    phases.mark("imports")
    try:
        try:
            ds = scene.run(ctx)
        except SolverFailure as err:
            failure = err
        except ElastocapError as err:
            # Reliability: an error of the physics core ends the run like a SolverFailure: a
            # failed archive with the reason and whatever the error carries as ``dataset``
            # (scenes that want the trajectory up to the failure raise SolverFailure(reason,
            # dataset) themselves), exit status 1.
            failure = SolverFailure(f"{type(err).__name__}: {err}", getattr(err, "dataset", None))
        if failure is not None:
            ds = failure.dataset
            if ds is None:
                import xarray as xr

                ds = xr.Dataset()
            prov.status, prov.failure_reason = "failed", str(failure)
        prov.extra.update(ctx.extra)
        prov.extra["wall_time_s"] = round(time.perf_counter() - t0, 4)
        phases.mark("simulation")
        try:
            write_archive(ds, path, prov, title=scene.title)
        except DiskFull as err:  # Reliability: say that a checkpoint was kept
            if ckpt is not None and ckpt.exists():
                err.args = (f"{err}; the checkpoint {ckpt.path} was kept (resume=true continues from it "
                            "once there is room)",)
            raise
    except KeyboardInterrupt:
        # Reliability: Ctrl-C before the archive is complete: say what was kept.
        from pipeline.checkpoint import RunInterrupted

        raise RunInterrupted(_kept_after_interrupt(ctx, path)) from None
    phases.mark("archive")
    log.info("archive written: %s (%s, %.2f s)", path, prov.status, prov.extra["wall_time_s"])
    if ckpt is not None:
        ckpt.clear()  # the archive supersedes the checkpoint
    if failure is not None:
        raise failure
    if ctx.cfg.get("figures", True) and scene.figures is not None:
        from pipeline.archive import open_archive

        before = set(ctx.run_dir.iterdir())
        try:
            ds_read, _ = open_archive(path)
            for png in scene.figures(ds_read, ctx.run_dir) or []:
                log.info("figure: %s", png)
        except OSError as err:
            from pipeline.diskspace import is_disk_full

            if not is_disk_full(err, path):
                raise
            raise _figure_disk_full(err, ctx.run_dir, before, path) from None
        except KeyboardInterrupt:
            from pipeline.checkpoint import RunInterrupted

            raise RunInterrupted(f"the archive {path} is complete and was kept; some figures were "
                                 "not rendered (run again with the same overrides to render them)") from None
        phases.mark("figures")
    return path


def _kept_after_interrupt(ctx: RunContext, path: Path) -> str:
    """What a Ctrl-C during a run leaves on disk, and how to continue (Reliability)."""
    ck = ctx.checkpoint
    if ck is not None and ck.exists():
        age = ck.age_s()
        when = f"written {age:.0f} s ago" if age is not None else "from an earlier save"
        return (f"no archive was written; the checkpoint {ck.path} ({when}) was kept: continue with "
                f"the same command and hydra.run.dir={ctx.run_dir} resume=true")
    return (f"no archive was written and no checkpoint had been saved yet, so nothing of the "
            f"computation was kept (only the logs in {ctx.run_dir})")


_FIGURE_SUFFIXES = (".png", ".gif", ".svg", ".pdf")


def _figure_disk_full(err: OSError, run_dir: Path, before: set, archive: Path):
    """Reliability: a figure write that ran out of space -> one line; no partial figure is left.

    The figure being written is the innermost path with a figure suffix among the frames of
    the traceback (the figure functions hold it as a local); its size is estimated by
    rendering the figure being saved into memory at its own resolution.
    """
    import io
    import traceback

    from pipeline.diskspace import disk_full

    target, needed = None, None
    for frame, _ in traceback.walk_tb(err.__traceback__):
        for value in list(frame.f_locals.values()):
            if isinstance(value, (str, Path)) and str(value).endswith(_FIGURE_SUFFIXES):
                target = Path(value)
            elif needed is None and type(value).__name__ == "Figure" and hasattr(value, "savefig"):
                try:
                    buf = io.BytesIO()
                    value.savefig(buf, format="png")
                    needed = buf.tell()
                except Exception:  # noqa: BLE001 - only an estimate
                    needed = None
    if target is None and getattr(err, "filename", None):
        target = Path(err.filename)
    for p in set(run_dir.iterdir()) - before:  # a figure left half-written by a failed save
        if target is not None and p == target and p.exists():
            p.unlink(missing_ok=True)
    what = ("the figure", target) if target is not None else ("the figures into", run_dir)
    return disk_full(*what, needed, f"the archive {archive} is complete and was kept; the figures were "
                     f"not all rendered (free some space and run again with the same overrides to render them)",
                     hint="figures=false skips them")
