"""A disk cache of the configuration a plain ``run`` composes (Speed, issue 17).

Composing ``conf/config.yaml`` with Hydra (and registering every scene's structured schema
first, which imports every scene module) costs a fresh ``python -m pipeline run`` about half
a second, and gives the same :class:`~omegaconf.DictConfig` every time the same command is
run from the same directory on the same files.  :func:`load` / :func:`store` keep that
result, pickled (flags, structured types and unresolved ``${...}`` interpolations included:
what Hydra's compose returned, not a resolved copy, and without OmegaConf's cache of resolved
values, so that ``${now:...}`` is the time of the run that reads it), under a key that is the SHA-256 of
everything the composition reads:

* the overrides (a plain ``hydra.run.dir=PATH``, letters, digits and ``_./-`` only, with
  PATH replaced by a placeholder: :func:`generic_run_dir`, :func:`with_run_dir`), the job name, whether the hydra node is kept, the working directory
  (``hydra.runtime.cwd``);
* the Python, Hydra and OmegaConf versions;
* the path and the bytes of every file under the configuration directory;
* the path and the bytes of every ``.py`` file of the ``pipeline`` and ``elastocap``
  packages (the schemas, their defaults and the scene modules registered from them).

A change to any of these is another key, so a stale entry is never read; the cache is not
used at all (always composed afresh) when ``ELASTOCAP_SCENE_PATH`` adds user scenes or an
override adds configuration directories (``hydra.searchpath``, ``--config-dir``), whose files
are not part of the key.  ``ELASTOCAP_COMPOSE_CACHE=0`` turns it off; another value is the
cache directory (default ``$XDG_CACHE_HOME/elastocap/compose``, else
``~/.cache/elastocap/compose``).  Entries are written atomically (a temporary file renamed),
at most :data:`MAX_ENTRIES` are kept (the oldest go), and an entry that cannot be read is
ignored and composed again.  Errors are never cached (a bad command line composes, and
fails, every time).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import re
import sys
from pathlib import Path
from typing import Optional

#: entries kept (the least recently written go first)
MAX_ENTRIES = 32
#: bump when the format of an entry changes
_FORMAT = 1


#: what a plain ``hydra.run.dir=PATH`` override's PATH is in a key and a stored entry
RUN_DIR_PLACEHOLDER = "/elastocap-compose-cache/run-dir"
_PLAIN_RUN_DIR = re.compile(r"hydra\.run\.dir=([A-Za-z0-9_./-]+)")


def generic_run_dir(overrides: list[str]) -> tuple[list[str], Optional[str]]:
    """``overrides`` with the PATH of a plain ``hydra.run.dir=PATH`` replaced by
    :data:`RUN_DIR_PLACEHOLDER`, and PATH (None if there is no such override)."""
    out, path = [], None
    for o in overrides:
        m = _PLAIN_RUN_DIR.fullmatch(o)
        if m and path is None and RUN_DIR_PLACEHOLDER not in o:
            path = m.group(1)
            o = "hydra.run.dir=" + RUN_DIR_PLACEHOLDER
        out.append(o)
    return out, path


def with_run_dir(cfg, old: Optional[str], new: Optional[str]):
    """``cfg`` (a composition with the hydra node) with the plain run directory ``old`` given
    as ``hydra.run.dir=old`` replaced by ``new``: the value and the recorded override, the two
    places Hydra's composition puts it (``tests/pipeline/test_compose_cache.py`` checks that the
    result is what composing with ``new`` gives); ``cfg`` itself when there is none."""
    if old is None or new is None or old == new:
        return cfg
    from omegaconf import open_dict, read_write

    with read_write(cfg), open_dict(cfg):
        recorded = cfg.hydra.overrides.hydra
        if cfg.hydra.run.dir != old or f"hydra.run.dir={old}" not in recorded:
            raise ValueError(f"with_run_dir: {old!r} is not this composition's run directory")
        cfg.hydra.run.dir = new
        recorded[list(recorded).index(f"hydra.run.dir={old}")] = f"hydra.run.dir={new}"
    return cfg


def cache_dir() -> Optional[Path]:
    """The cache directory, or None when the cache is off (``ELASTOCAP_COMPOSE_CACHE=0``)."""
    env = os.environ.get("ELASTOCAP_COMPOSE_CACHE", "").strip()
    if env == "0":
        return None
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "elastocap" / "compose"


def _tree_digest(h, root: Path, pattern: str) -> None:
    for p in sorted(root.rglob(pattern)):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode() + b"\0")
            h.update(p.read_bytes())
            h.update(b"\0")


def key(overrides: list[str], job_name: str, return_hydra_config: bool, conf_dir: Path) -> Optional[str]:
    """The cache key of a composition (see the module docstring), or None where it is not cached."""
    if os.environ.get("ELASTOCAP_SCENE_PATH", "").strip():
        return None
    if any(o.lstrip("+~").startswith("hydra.searchpath") for o in overrides):
        return None
    import elastocap
    import hydra
    import omegaconf

    import pipeline

    h = hashlib.sha256()
    h.update(repr((_FORMAT, list(overrides), job_name, bool(return_hydra_config), os.getcwd(), sys.version,
                   hydra.__version__, omegaconf.__version__, str(Path(conf_dir).resolve()))).encode())
    _tree_digest(h, Path(conf_dir), "*")
    for pkg in (pipeline, elastocap):
        root = Path(pkg.__file__).resolve().parent
        h.update(str(root).encode())
        _tree_digest(h, root, "*.py")
    return h.hexdigest()


def load(k: Optional[str]):
    """The cached configuration of key ``k``, or None (no key, no entry, unreadable entry)."""
    d = cache_dir()
    if k is None or d is None:
        return None
    try:
        with open(d / f"{k}.pkl", "rb") as fh:
            fmt, cfg = pickle.load(fh)
    except Exception:  # noqa: BLE001 - a missing, partial or foreign entry: compose again
        return None
    if fmt != _FORMAT:
        return None
    from omegaconf import OmegaConf

    OmegaConf.clear_cache(cfg)  # (store cleared it; an entry written otherwise is not trusted with one)
    return cfg


def store(k: Optional[str], cfg) -> None:
    """Keep ``cfg`` under key ``k`` (atomically; silently nothing if the directory is not writable)."""
    d = cache_dir()
    if k is None or d is None:
        return
    from omegaconf import OmegaConf

    # Reliability: never keep resolved values.  OmegaConf caches what ``${now:...}`` returned in
    # the configuration itself; kept, every later run would reuse the first run's time stamp
    # (its run directory, say).  Cleared, they resolve when the run first reads them.
    OmegaConf.clear_cache(cfg)
    try:
        d.mkdir(parents=True, exist_ok=True)
        tmp = d / f".{k}.{os.getpid()}.tmp"
        with open(tmp, "wb") as fh:
            pickle.dump((_FORMAT, cfg), fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, d / f"{k}.pkl")
        entries = sorted(d.glob("*.pkl"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-MAX_ENTRIES]:
            old.unlink(missing_ok=True)
    except (OSError, pickle.PicklingError):
        try:
            tmp.unlink(missing_ok=True)  # type: ignore[possibly-undefined]
        except (OSError, NameError):
            pass
