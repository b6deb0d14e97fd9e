"""``python -m pipeline sweep +exp=NAME key=v1,v2 key2=range(a,b) [options]``: many runs on dask.

Overrides use Hydra's grammar; ``a,b,c``, ``choice(...)``, ``range(...)`` and ``glob(...)`` are
swept, the cartesian product is run.  Sweep-only arguments (not part of any run's config):

``dask.address=tcp://HOST:PORT``  run on an existing dask cluster (default: a LocalCluster)
``dask.n_workers=N``              LocalCluster size (default: the number of CPUs; 0: no dask)
``dask.dashboard=true``           start the dask dashboard and print its address (default false;
                              needs bokeh)
``--force``                       rerun runs that already have a complete archive (without it,
                              only archives that pass the integrity check, HDF5 checksums
                              and content hash, are reused; the others are run again and
                              the summary says so)
``--id NAME``                     sweep directory name (default: a hash of the runs)
``--root DIR``                    sweep root (default: runs/sweeps)
``--dry-run``                     list the runs, run nothing

Prints a progress bar on a terminal, then the summary line and the index path (last line).
Exits 0 when every run is complete or reused, 1 when any failed, 2 on bad input.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from pipeline.commands import take_config_dir
from pipeline.errors import ConfigError

USAGE = ("usage: python -m pipeline sweep +exp=NAME key=v1,v2 ... [dask.address=tcp://HOST:PORT] "
         "[dask.n_workers=N] [dask.dashboard=true] [--force] [--id NAME] [--root DIR] [--dry-run]")


def parse(argv: list[str]) -> dict:
    opts = {"overrides": [], "force": False, "sweep_id": None, "root": "runs/sweeps", "address": None,
            "n_workers": None, "dry_run": False, "dashboard": False}
    config_dirs: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in ("--force", "-f"):
            opts["force"] = True
        elif a == "--dry-run":
            opts["dry_run"] = True
        elif a in ("--id", "--root"):
            if i + 1 >= len(argv):
                raise ConfigError(f"{a}: needs a value")
            opts["sweep_id" if a == "--id" else "root"] = argv[i + 1]
            i += 1
        elif a.startswith(("--id=", "--root=")):
            k, v = a[2:].split("=", 1)
            opts["sweep_id" if k == "id" else "root"] = v
        elif (j := take_config_dir(argv, i, config_dirs)) >= 0:
            i = j
        elif a.startswith("-"):
            raise ConfigError(f"{a}: unknown option; {USAGE}")
        elif a.startswith("dask.address="):
            from pipeline.config import DaskConf, rule_of

            opts["address"] = a.split("=", 1)[1] or None
            rule_of(DaskConf, "address").check("dask.address", opts["address"])
        elif a.startswith("dask.n_workers="):
            from pipeline.config import DaskConf, rule_of

            v = a.split("=", 1)[1]
            try:
                opts["n_workers"] = int(v)
            except ValueError:
                raise ConfigError(f"dask.n_workers: expected an integer, got {v!r}") from None
            rule_of(DaskConf, "n_workers").check("dask.n_workers", opts["n_workers"])
        elif a.lstrip("+~").startswith("hydra.") and not a.lstrip("+~").startswith("hydra.searchpath"):
            # Inputs: `sweep` runs on dask, not on Hydra's launcher, so Hydra's output keys would
            # be ignored; refuse them with the option that does it (issue #14)
            key = a.split("=", 1)[0].lstrip("+~")
            raise ConfigError(f"{key}: `sweep` does not use Hydra's launcher; choose where its runs go with "
                              f"--root DIR (runs in DIR/EXP/ID/NNN/) and --id ID, or use "
                              f"`python -m pipeline run -m ...` for Hydra's multirun and hydra.sweep.dir")
        elif a.startswith("dask.dashboard="):
            v = a.split("=", 1)[1].strip().lower()
            if v not in ("true", "false"):
                raise ConfigError(f"dask.dashboard: expected true or false, got {v!r}")
            opts["dashboard"] = v == "true"
        elif a.startswith("dask."):
            raise ConfigError(f"{a.split('=', 1)[0]}: unknown sweep argument; use dask.address=tcp://HOST:PORT, "
                              "dask.n_workers=N or dask.dashboard=true")
        else:
            opts["overrides"].append(a)
        i += 1
    from pipeline.compose import config_dir_override, prepare_overrides

    opts["overrides"] = prepare_overrides(config_dir_override(config_dirs, opts["overrides"]))
    if opts["sweep_id"] is not None and (not opts["sweep_id"] or "/" in opts["sweep_id"]):
        raise ConfigError(f"--id: expected a directory name without '/', got {opts['sweep_id']!r}")
    return opts


def check_every_run(overrides: list[str]) -> int:
    """Check every run of the sweep (rules of every key, the scene's check) before any runs.

    As for ``run -m``: a bad value in any run is one line, exit status 2, nothing on disk
    (issue #14).  Returns the number of runs checked.
    """
    import tempfile

    from pipeline.runner import prepare
    from pipeline.sweep import expand, fast_compose

    e = expand(overrides)
    with tempfile.TemporaryDirectory() as tmp:
        for i, (ovr, swept) in enumerate(e.runs):
            try:
                prepare(fast_compose(ovr), Path(tmp))
            except ConfigError as err:
                if len(e.runs) == 1:
                    raise
                which = " ".join(f"{k}={v}" for k, v in swept.items())
                raise ConfigError(f"{err} (sweep run {i} of {len(e.runs)}: {which})") from None
    return len(e.runs)


def main(argv: list[str]) -> int:
    from pipeline.sweep import default_sweep_id, expand, run_sweep

    if any(a in ("-h", "--help") for a in argv):
        from pipeline.commands._help import plain

        print(plain(__doc__))
        return 0
    opts = parse(argv)
    if not opts["overrides"]:
        raise ConfigError(f"no overrides given; {USAGE}")
    if opts["dry_run"]:
        e = expand(opts["overrides"])
        sid = opts["sweep_id"] or default_sweep_id(e)
        print(f"sweep {e.exp}/{sid}: {len(e.runs)} runs over {', '.join(e.axes) or 'no swept key'}")
        for ovr, _ in e.runs:
            print("  " + " ".join(ovr))
        return 0
    root = Path(opts["root"])
    parent = root
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:  # probe the nearest existing ancestor without leaving anything behind
        probe = parent / f".write-probe-{os.getpid()}"
        probe.mkdir()
        probe.rmdir()
    except OSError as err:
        raise ConfigError(f"--root: the sweep directory {root} cannot be created or written "
                          f"({err.strerror}); expected a writable directory") from None
    check_every_run(opts["overrides"])
    res = run_sweep(opts["overrides"], root=root, sweep_id=opts["sweep_id"], force=opts["force"],
                    address=opts["address"], n_workers=opts["n_workers"], dashboard=opts["dashboard"])
    bad = [r for r in res.records if not r.ok]
    for r in bad[:20]:
        print(f"  run {r.index} ({' '.join(f'{k}={v}' for k, v in r.swept.items())}): {r.status}: {r.error}",
              file=sys.stderr)
    if len(bad) > 20:
        print(f"  ... and {len(bad) - 20} more (see the index)", file=sys.stderr)
    print(res.summary())
    print(res.index)
    return 1 if bad else 0
