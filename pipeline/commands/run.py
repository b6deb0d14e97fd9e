"""``python -m pipeline run +exp=NAME [overrides] [hydra flags]``: run one scene.

The configuration is composed and fully validated (units, ranges, the scene's schema)
before Hydra creates a run directory, so bad input exits with status 2 and leaves nothing
on disk.  Then Hydra runs the job (logging, ``.hydra/`` config copy, ``--cfg job``); the
archive is written into the run directory (``hydra.run.dir=PATH`` chooses it) and its path
is the last line printed.  A plain run (no ``-m``, ``--cfg`` or other Hydra flag) is run on
the configuration the checks composed, through Hydra's own job runner (:func:`_run_composed`);
everything else goes through ``hydra.main``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.commands import take_config_dir
from pipeline.errors import ConfigError, PipelineError, SolverFailure

#: Hydra flags that take a value
_FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                     "--config-dir", "-cd", "--info", "-i"}


def split_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Separate Hydra flags from overrides."""
    flags, overrides, config_dirs, i = [], [], [], 0
    while i < len(argv):
        a = argv[i]
        if (j := take_config_dir(argv, i, config_dirs)) >= 0:
            i = j
        elif a.startswith("-"):
            flags.append(a)
            if a in _FLAGS_WITH_VALUE and i + 1 < len(argv) and not argv[i + 1].startswith("-"):
                flags.append(argv[i + 1])
                i += 1
        else:
            overrides.append(a)
        i += 1
    from pipeline.compose import prepare_overrides

    # Inputs: unit symbols quoted for Hydra, unreadable values and repeated choices refused
    from pipeline.compose import config_dir_override

    return flags, prepare_overrides(config_dir_override(config_dirs, overrides))


#: Reliability: the nearest directory above the run directory that existed before Hydra ran
_EXISTING_BEFORE: dict = {}


def _job(cfg) -> None:
    from hydra.core.hydra_config import HydraConfig

    from pipeline.runner import execute, prepare

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    try:
        prep = prepare(cfg, run_dir)
        path = execute(prep, list(hc.overrides.task))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        # Reliability: a check inside the scene found bad input after Hydra created the run
        # directory; remove it again if it holds only Hydra's files (nothing left on disk).
        from pipeline.integrity import remove_new_run_dir

        remove_new_run_dir(run_dir, _EXISTING_BEFORE.get("dir"))
        sys.exit(2)
    except SolverFailure as err:
        print(f"error: the run failed: {err}; the archive records it with status=failed", file=sys.stderr)
        print(run_dir / (cfg.get("out_name") or f"{cfg.exp.scene}.nc"))
        sys.exit(1)
    except PipelineError as err:  # Reliability: e.g. DiskFull: one line, not Hydra's traceback
        print(f"error: {err}", file=sys.stderr)
        sys.exit(err.exit_status)
    print(path)


def _task_name() -> str:
    """The task name ``hydra.main`` gives ``_job`` (``hydra.job.name``, hence ``run.log``): the
    last part of the task function's module name, as Hydra's docs define ``hydra.job.name``
    for an application run as a module (tests/pipeline/test_cli_startup.py checks it)."""
    return _job.__module__.rsplit(".", 1)[-1]


def add_run_mode(cfg, overrides: list[str]) -> list[str]:
    """Set ``hydra.mode=RUN`` in ``cfg`` as ``hydra.main`` does; return the overrides Hydra.run gets.

    When no config sets ``hydra.mode``, ``hydra.main`` adds ``hydra.mode=RUN`` to the
    overrides before it composes; here that override is applied to the composed ``cfg`` (with
    OmegaConf's public ``update``, as a value override of an existing key is applied) and
    recorded at the end of ``hydra.overrides.hydra``, where the composition records it.
    """
    from omegaconf import OmegaConf

    overrides = list(overrides)
    if cfg.hydra.mode is None:
        overrides.append("hydra.mode=RUN")
        OmegaConf.update(cfg, "hydra.mode", "RUN", merge=True)
        cfg.hydra.overrides.hydra.append(overrides[-1])
    return overrides


def _report_job_error(ex: BaseException) -> None:
    """Hydra's report of a failed job (``hydra.main`` prints the same): the traceback from the
    task function down (not the runner's frames), the hint about ``HYDRA_FULL_ERROR``; exit 1."""
    import os
    import traceback

    tb = ex.__traceback__
    while tb is not None and tb.tb_frame.f_code is not _job.__code__:
        tb = tb.tb_next
    traceback.print_exception(type(ex), ex, tb if tb is not None else ex.__traceback__)
    sys.stderr.write(f"{os.linesep}Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.{os.linesep}")
    sys.exit(1)


def _run_composed(cfg, task_name: str, overrides: list[str]) -> None:
    """Run ``_job`` on the configuration preflight composed, as ``hydra.main`` would.

    Speed: ``hydra.main`` composes the configuration twice more (to find the mode, then to
    run).  This runs the composed ``cfg`` through Hydra's public job runner
    (``hydra.core.utils.run_job``: run directory, ``.hydra/`` files, job logging, HydraConfig
    in the job, ``hydra.job.env_set``) with Hydra initialised by ``initialize_config_dir`` on
    the same config directory and task name, Hydra's own logging configured first as
    ``hydra.main`` does.  Callbacks: a configuration with ``hydra.callbacks`` goes through
    ``hydra.main`` (see :func:`main`); otherwise the context's callbacks are the no-op
    ``hydra.experimental.callback.Callback``.  Only public Hydra names are used
    (tests/pipeline/test_cli_startup.py compares the run directory, the job's HydraConfig,
    the error report and the exit status with ``hydra.main``'s).
    """
    import os

    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.utils import configure_log, run_job
    from hydra.experimental.callback import Callback
    from hydra.types import HydraContext

    from pipeline.compose import CONF_DIR

    overrides = add_run_mode(cfg, overrides)
    # Reliability: hold the run directory before Hydra writes .hydra/ and the log into it
    # (a second run into a directory in use stops here: RunDirBusy, exit status 2)
    from pipeline.runlock import run_dir_lock

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=task_name), \
                run_dir_lock(_run_dir_of(cfg)):
            configure_log(cfg.hydra.hydra_logging, cfg.hydra.verbose)
            context = HydraContext(config_loader=GlobalHydra.instance().config_loader(), callbacks=Callback())
            ret = run_job(hydra_context=context, task_function=_job, config=cfg, job_dir_key="hydra.run.dir",
                          job_subdir_key=None, configure_logging=True)
            try:
                _ = ret.return_value  # raises the job's exception (logged by Hydra with the overrides)
            except Exception as ex:  # noqa: BLE001 - every job error is reported as hydra.main reports it
                if os.environ.get("HYDRA_FULL_ERROR") == "1":
                    raise
                _report_job_error(ex)
    finally:
        GlobalHydra.instance().clear()


def _run_dir_of(cfg) -> Path:
    """``hydra.run.dir`` resolved as ``run_job`` resolves it (``${now:...}`` is cached per config)."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    HydraConfig.instance().set_config(cfg)
    return Path(str(OmegaConf.select(cfg, "hydra.run.dir")))


def run_help(overrides: list[str]) -> str:
    """``run --help``: the user-facing config groups (not the internal ``exp_schema`` group of
    typed scene schemas that Hydra's own help lists) and the composed configuration."""
    from omegaconf import OmegaConf

    from pipeline.commands._help import plain
    from pipeline.compose import CONF_DIR, compose

    lines = [plain(__doc__), "", "== Configuration groups (group=option) ==", ""]
    for d in sorted(p for p in CONF_DIR.iterdir() if p.is_dir()):
        opts = sorted(f.stem for f in d.glob("*.yaml"))
        lines.append(f"{'+' if d.name == 'exp' else ''}{d.name}: {', '.join(opts)}")
    lines += ["", "python -m pipeline params [+exp=NAME ...] describes every input and derived group.", "",
              "== Config (override anything: key=value) ==", ""]
    lines.append(OmegaConf.to_yaml(compose([o for o in overrides if not o.startswith("hydra.")])).rstrip())
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    from pipeline.nodask import keep_dask_out

    keep_dask_out()  # Speed: a single run has no dask arrays (pipeline/nodask.py)
    import hydra

    from pipeline.compose import CONF_DIR
    from pipeline.config import register_configs
    from pipeline.integrity import preflight_run

    flags, overrides = split_args(argv)
    if any(f in ("--help", "-h") for f in flags):
        print(run_help(overrides))
        return 0
    task_name = _task_name()
    # Reliability: check everything Hydra would trip over (every job of a -m sweep, hydra.*
    # overrides, --package, a writable output directory) before Hydra creates anything, so
    # bad input exits with status 2, one line, nothing on disk.  See pipeline/integrity.py.
    check = preflight_run(flags, overrides, job_name=task_name)
    _EXISTING_BEFORE["dir"] = check.existing
    old = sys.argv
    # Reliability: flags before overrides, so that `run +exp=X -m a=1,2` works like
    # `run -m +exp=X a=1,2` (argparse takes the positional overrides only once).  The
    # archive records this command line too.
    sys.argv = ["pipeline", *flags, *overrides]
    try:
        if check.config is not None and hydra.__version__.startswith("1.3.") and not check.config.hydra.callbacks:
            # Speed: a plain run reuses preflight's composition instead of Hydra composing twice
            # more (the steps of Hydra 1.3's runner; another Hydra goes through hydra.main)
            _run_composed(check.config, task_name, check.overrides)
        else:
            register_configs()
            app = hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")(_job)
            app()
    finally:
        sys.argv = old
    return 0
