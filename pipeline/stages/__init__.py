"""Analysis stages: functions from archives to an ``xr.Dataset``, written as archives.

A stage module ``pipeline/stages/NAME.py`` defines ``STAGE = Stage(...)`` whose
``compute(inputs, **params) -> xr.Dataset`` receives a list of :class:`StageInput`
(dataset, provenance, path).  :func:`run_stage` opens the inputs, computes, and writes an
archive whose provenance lists every input by path and content hash.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

from pipeline.errors import ConfigError

_HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class StageInput:
    dataset: Any  #: xr.Dataset
    provenance: Any  #: pipeline.archive.Provenance
    path: Path


@dataclass(frozen=True)
class Stage:
    name: str
    title: str
    compute: Callable[..., Any]
    figures: Optional[Callable[[Any, Path], list]] = None
    lazy: bool = False  #: open inputs lazily (dask) instead of loading them


def available() -> list[str]:
    return sorted(p.stem for p in _HERE.glob("*.py") if not p.stem.startswith("_"))


def get(name: str) -> Stage:
    if name not in available():
        raise ConfigError(f"stage: unknown stage {name!r}; available: {', '.join(available())}")
    return importlib.import_module(f"pipeline.stages.{name}").STAGE


def run_stage(name: str, archives: list[Path], out_path: Path, figures: bool = True, **params) -> Path:
    """Run stage ``name`` on ``archives`` and write its archive to ``out_path``."""
    return run_stage_figures(name, archives, out_path, figures, **params)[0]


def run_stage_figures(name: str, archives: list[Path], out_path: Path, figures: bool = True,
                      **params) -> tuple[Path, list]:
    """:func:`run_stage`, returning (archive path, the figures' paths)."""
    from pipeline.archive import Provenance, open_archive, write_archive

    stage = get(name)
    if not archives:
        raise ConfigError(f"stage {name}: no input archives given")
    inputs = []
    for p in archives:
        ds, prov = open_archive(p, load=not stage.lazy)
        inputs.append(StageInput(ds, prov, Path(p)))
    result = stage.compute(inputs, **params)
    prov = Provenance.new(scene=f"stage:{name}", config={"stage": name, "params": params}, overrides=[],
                          seed=0, solver_settings={}, components=[],
                          inputs={str(i.path): i.provenance.content_hash for i in inputs})
    path = write_archive(result, out_path, prov, title=stage.title)
    pngs: list = []
    if figures and stage.figures is not None:
        ds, _ = open_archive(path)
        pngs = list(stage.figures(ds, path.parent) or [])
    return path, pngs
