"""Subcommands of ``python -m pipeline``: one module each, with ``main(argv) -> int``."""

COMMANDS = {
    "run": "run one scene: python -m pipeline run +exp=NAME [key=value ...]",
    "params": "print inputs and derived groups with units: python -m pipeline params [+exp=NAME] [overrides]",
    "verify": "check an archive's integrity: python -m pipeline verify ARCHIVE [--rerun]",
    "sweep": "run many scenes on dask: python -m pipeline sweep +exp=NAME key=v1,v2 ...",
    "accuracy": "measure the speed-accuracy trade of the solver presets: python -m pipeline accuracy +exp=NAME",
    "report": "regenerate docs/reproduction.md from archives: python -m pipeline report",
    "stage": "run an analysis stage on archives: python -m pipeline stage NAME ARCHIVE...",
}


def take_config_dir(argv: list[str], i: int, out: list[str]) -> int:
    """If ``argv[i]`` is ``--config-dir DIR``, ``-cd DIR`` or ``--config-dir=DIR``, append DIR to
    ``out`` and return the index of the last argument consumed; else return -1.  (A user's own
    config directory goes on Hydra's search path, so every composition sees it.)"""
    from pipeline.errors import ConfigError

    a = argv[i]
    if not (a in ("--config-dir", "-cd") or a.startswith("--config-dir=")):
        return -1
    if "=" in a:
        out.append(a.split("=", 1)[1])
        return i
    if i + 1 < len(argv):
        out.append(argv[i + 1])
        return i + 1
    raise ConfigError(f"{a}: needs a directory")

