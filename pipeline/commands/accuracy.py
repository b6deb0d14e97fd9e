"""``python -m pipeline accuracy +exp=NAME [overrides] [options]``: error vs wall time of the presets.

Runs the scene with the solver presets fast, default and accurate and with the tight
``reference`` preset (in this process, one after the other, so the timings compare; complete
archives with the same config hash are reused), compares each with the reference on the
scene's ``accuracy_metrics`` and writes an archive, ``docs/accuracy/<scene>.md`` and
``docs/accuracy/<scene>.png`` (see :mod:`pipeline.accuracy`).

``--presets a,b``      presets to measure (default: fast,default,accurate)
``--reference NAME``   the reference preset (default: reference)
``--docs DIR``         where the table and plot go (default: docs/accuracy)
``--root DIR``         where runs are looked for and written (default: runs/accuracy, outside the sweep trees)
``--reuse``            reuse complete archives with the same config hash (their wall times were
                       measured elsewhere, e.g. on a busy sweep worker: each reuse is said on the
                       terminal).  Default: every preset is run and timed here, one after the other
``--force``            the default (kept for old command lines): run and time every preset here
``--readme FILE``      also write the compact table into FILE between the markers
                       ``<!-- BEGIN GENERATED: accuracy_<scene> -->`` and ``<!-- END GENERATED: accuracy_<scene> -->``
"""

from __future__ import annotations

from pathlib import Path

from pipeline.errors import ConfigError


def main(argv: list[str]) -> int:
    from pipeline import accuracy

    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    opts = {"presets": ",".join(accuracy.PRESETS), "reference": accuracy.REFERENCE, "docs": str(accuracy.DOCS_DIR),
            "root": "runs/accuracy", "force": True, "readme": None}
    overrides, i = [], 0
    while i < len(argv):
        a = argv[i]
        key = a[2:].split("=", 1)[0] if a.startswith("--") else None
        if key in ("presets", "reference", "docs", "root", "readme"):
            if "=" in a:
                opts[key] = a.split("=", 1)[1]
            elif i + 1 < len(argv):
                opts[key], i = argv[i + 1], i + 1
            else:
                raise ConfigError(f"{a}: needs a value")
        elif a in ("--force", "-f"):
            opts["force"] = True
        elif a == "--reuse":
            opts["force"] = False
        elif a.startswith("-"):
            raise ConfigError(f"{a}: unknown option; see python -m pipeline accuracy --help")
        else:
            overrides.append(a)
        i += 1
    from pipeline.compose import prepare_overrides

    overrides = prepare_overrides(overrides)
    exp = [o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0].lstrip("+") in ("exp", "exp.scene")]
    if len(exp) != 1:
        from pipeline import scenes

        raise ConfigError(f"exp: select one scene with +exp=NAME; NAME one of: {', '.join(scenes.available())}")
    rest = [o for o in overrides if o.split("=", 1)[0].lstrip("+") not in ("exp", "exp.scene")]
    presets = [p.strip() for p in opts["presets"].split(",") if p.strip()]
    from pipeline.compose import CONF_DIR

    conf_solver = CONF_DIR / "solver"
    for p in [*presets, opts["reference"]]:
        if not (conf_solver / f"{p}.yaml").exists():
            avail = ", ".join(sorted(q.stem for q in conf_solver.glob("*.yaml")))
            raise ConfigError(f"solver: unknown preset {p!r}; available: {avail}")
    # Inputs: every preset's run is checked before any directory is made (issue #14)
    from pipeline.commands.sweep import check_every_run
    from pipeline.sweep import scene_override

    for p in [*presets, opts["reference"]]:
        check_every_run(["figures=false", scene_override(exp[0]), *rest, f"solver={p}"])
    res = accuracy.run_accuracy(exp[0], rest, presets=presets, reference=opts["reference"],
                                runs_root=Path(opts["root"]), docs_dir=Path(opts["docs"]), force=opts["force"])
    if opts["readme"]:
        accuracy.splice_readme(Path(opts["readme"]), res)
    import sys

    for p, reused, path in zip(res.presets, res.reused, res.archives):
        if reused:  # Inputs: a wall time measured elsewhere is never passed off as this run's
            print(f"accuracy: the {p} wall time is reused from {path} (timed where that archive was made, "
                  f"not here; run without --reuse to time it here)", file=sys.stderr)
    for i, p in enumerate(res.presets):
        errs = ", ".join(f"{m}={accuracy._fmt_err(e)}" for m, e in zip(res.metrics, res.errors[i]))
        print(f"{p:10s} {res.wall_time_s[i]:8.3g} s  {errs}")
    print(res.markdown)
    print(res.archive)
    return 0
