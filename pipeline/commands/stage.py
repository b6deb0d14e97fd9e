"""``python -m pipeline stage NAME [ARCHIVE ...] [--sweep INDEX] [key=value ...]``: run a stage.

Inputs are the archives given, plus (``--sweep INDEX``, repeatable) every run of a sweep
index that has a complete archive.  ``key=value`` are the stage's parameters (values read as
YAML: ``window=0.05`` is a number, ``y=material.alpha`` a string); the stage's docstring lists
them (``python -m pipeline stage NAME --help``).

``--out PATH`` chooses the output archive; by default it is
``<sweep dir>/stages/<NAME>-<hash>/<NAME>.nc`` with ``--sweep``, else
``runs/stages/<NAME>-<hash>/<NAME>.nc``, the hash being that of the inputs' content hashes
and the parameters.  ``--no-figures`` skips the PNG.  The figures' paths are printed, and
the output archive's absolute path is the last line printed.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from pathlib import Path

from pipeline.errors import ConfigError

USAGE = "usage: python -m pipeline stage NAME [ARCHIVE ...] [--sweep INDEX] [key=value ...] [--out PATH] [--no-figures]"


def parse(argv: list[str]) -> dict:
    import yaml

    if not argv or argv[0].startswith("-"):
        if argv and argv[0] in ("-h", "--help"):
            return {"help": True, "name": None}
        raise ConfigError(f"no stage name given; {USAGE}")
    opts = {"name": argv[0], "archives": [], "sweeps": [], "params": {}, "out": None, "figures": True, "help": False}
    i = 1
    while i < len(argv):
        a = argv[i]
        if a in ("--sweep", "--out"):
            if i + 1 >= len(argv):
                raise ConfigError(f"{a}: needs a path")
            (opts["sweeps"].append(argv[i + 1]) if a == "--sweep" else opts.__setitem__("out", argv[i + 1]))
            i += 1
        elif a.startswith("--sweep="):
            opts["sweeps"].append(a.split("=", 1)[1])
        elif a.startswith("--out="):
            opts["out"] = a.split("=", 1)[1]
        elif a == "--no-figures":
            opts["figures"] = False
        elif a in ("-h", "--help"):
            opts["help"] = True
        elif a.startswith("-"):
            raise ConfigError(f"{a}: unknown option; {USAGE}")
        elif "=" in a and not Path(a).exists():
            k, v = a.split("=", 1)
            try:
                opts["params"][k] = yaml.safe_load(v) if v != "" else None
            except yaml.YAMLError:
                opts["params"][k] = v
        else:
            opts["archives"].append(a)
        i += 1
    return opts


def check_params(stage, params: dict) -> None:
    """Reject parameters the stage's ``compute`` does not take, naming the ones it does."""
    sig = inspect.signature(stage.compute)
    names = [p for p in list(sig.parameters)[1:]]
    if any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    unknown = [k for k in params if k not in names]
    if unknown:
        raise ConfigError(f"{unknown[0]}: not a parameter of stage {stage.name!r}; it takes: {', '.join(names)}")
    missing = [n for n in names if sig.parameters[n].default is inspect.Parameter.empty and n not in params]
    if missing:
        raise ConfigError(f"{missing[0]}: stage {stage.name!r} needs {missing[0]}=...; it takes: {', '.join(names)}")


def default_out(name: str, archives: list[Path], params: dict, base: Path) -> Path:
    from pipeline.archive import open_archive

    hashes = []
    for a in archives:
        ds, prov = open_archive(a, load=False)
        ds.close()
        hashes.append(prov.content_hash)
    text = json.dumps({"inputs": sorted(hashes), "params": params}, sort_keys=True, default=str)
    h = hashlib.sha256(text.encode()).hexdigest()[:10]
    return base / f"{name}-{h}" / f"{name}.nc"


def main(argv: list[str]) -> int:
    from pipeline import stages
    from pipeline.stages import run_stage_figures
    from pipeline.sweep_index import sweep_archives

    opts = parse(argv)
    if opts["help"]:
        if opts["name"]:
            st = stages.get(opts["name"])
            from pipeline.commands._help import plain

            print(plain(inspect.getmodule(st.compute).__doc__ or st.title))
            print(f"parameters: {inspect.signature(st.compute)}")
        else:
            from pipeline.commands._help import plain

            print(plain(__doc__))
            print(f"stages: {', '.join(stages.available())}")
        return 0
    stage = stages.get(opts["name"])
    check_params(stage, opts["params"])
    archives = [Path(a) for a in opts["archives"]]
    for a in archives:
        if not a.exists():
            raise ConfigError(f"{a}: no such archive")
    base = Path("runs/stages")
    for idx in opts["sweeps"]:
        p = Path(idx)
        if not p.exists():
            raise ConfigError(f"--sweep: {p}: no such sweep index")
        recs, ok = sweep_archives(p)  # the runs pipeline.open_sweep(INDEX) reads
        got = [Path(r.archive) for r in ok]
        bad = len(recs) - len(got)
        if bad:
            import sys

            print(f"note: {bad} of the {len(recs)} runs of {p} have no complete archive and are left out",
                  file=sys.stderr)
        archives += got
        base = (p if p.is_dir() else p.parent) / "stages"
    if not archives:
        raise ConfigError(f"stage {stage.name}: no input archives; {USAGE}")
    out = Path(opts["out"]) if opts["out"] else default_out(stage.name, archives, opts["params"], base)
    path, pngs = run_stage_figures(stage.name, archives, out, figures=opts["figures"], **opts["params"])
    for png in pngs:
        print(f"figure: {Path(png).resolve()}")
    print(Path(path).resolve())
    return 0
