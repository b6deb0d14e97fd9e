"""Scene registry.

A scene is a module ``pipeline/scenes/NAME.py`` defining ``SCENE = Scene(...)`` and a YAML
``conf/exp/NAME.yaml`` whose ``exp.scene`` is NAME.  Scenes are discovered from the file
names and imported lazily, so that a run imports only the physics it needs.

Users' own scenes (plugin hook): ``ELASTOCAP_SCENE_PATH`` is a list of directories
(separated like ``PATH``); every ``NAME.py`` there that defines ``SCENE`` is a scene too,
selected with ``+exp.scene=NAME`` (plus ``+exp.KEY=VALUE`` for its parameters) when it has
no ``conf/exp/NAME.yaml``.  A scene of this package wins over a user scene of the same name.

Contract of ``Scene.run(ctx) -> xr.Dataset``: compute from ``ctx`` (dimensionless groups,
solver knobs, typed scene parameters, seeded RNG, progress callback) and return a dataset
whose every variable and coordinate has ``units`` and ``long_name``; the pipeline adds the
provenance and writes the archive.  ``Scene.figures(ds, outdir) -> list[Path]`` renders
PNGs from the archived dataset.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

from pipeline.errors import ConfigError, SceneImportError


@dataclass(frozen=True)
class Scene:
    name: str
    title: str
    run: Callable[[Any], Any]
    exp_schema: type
    geometry_kind: str  #: "lamellae", "pillars" or "any"
    components: tuple[str, ...] = ()  #: model components this scene builds
    figures: Optional[Callable[[Any, Path], list]] = None
    #: (ds_run, ds_ref) -> {quantity name: error}: the errors users care about, of a run
    #: against a tight reference run (``python -m pipeline accuracy``); None: a generic
    #: max relative difference over the variables both archives share
    accuracy_metrics: Optional[Callable[[Any, Any], dict]] = None
    #: ctx -> None: checks of the scene's inputs that the per-key rules of its schema cannot
    #: express (relations between keys, a memory estimate before anything is allocated);
    #: raises ConfigError.  Runs in ``prepare``, i.e. before Hydra creates any directory, for
    #: every job of ``run -m``, ``sweep``, ``accuracy`` and ``report``.  Must be cheap (no solve).
    check: Optional[Callable[[Any], None]] = None


_HERE = Path(__file__).resolve().parent


def _builtin() -> list[str]:
    return sorted(p.stem for p in _HERE.glob("*.py") if not p.stem.startswith("_"))


def _user_scenes() -> dict[str, Path]:
    """``{name: file}`` of the scenes on ``ELASTOCAP_SCENE_PATH`` (first directory wins)."""
    out: dict[str, Path] = {}
    for d in os.environ.get("ELASTOCAP_SCENE_PATH", "").split(os.pathsep):
        if d:
            for p in sorted(Path(d).glob("*.py")):
                if not p.stem.startswith("_"):
                    out.setdefault(p.stem, p)
    return out


def available() -> list[str]:
    """Names of all scenes (modules in this package, and on ``ELASTOCAP_SCENE_PATH``)."""
    return sorted(set(_builtin()) | set(_user_scenes()))


def get(name: str) -> Scene:
    """Import and return scene ``name``; ConfigError if it does not exist."""
    if name not in available():
        raise ConfigError(f"exp: unknown scene {name!r}; available: {', '.join(available())}")
    if name in _builtin():
        try:
            return importlib.import_module(f"pipeline.scenes.{name}").SCENE
        except Exception as err:  # noqa: BLE001 - fail loudly, naming the scene (issue #18 item 1)
            raise SceneImportError(f"scene {name!r} (pipeline/scenes/{name}.py) does not import: "
                                   f"{type(err).__name__}: {err}") from err
    path = _user_scenes()[name]
    modname = f"elastocap_user_scenes.{name}"
    mod = sys.modules.get(modname)
    if mod is None or getattr(mod, "__file__", None) != str(path):
        spec = importlib.util.spec_from_file_location(modname, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[modname] = mod
        try:
            spec.loader.exec_module(mod)
        except Exception as err:  # noqa: BLE001 - a user's scene file is input: exit status 2
            sys.modules.pop(modname, None)
            msg = " ".join(f"{type(err).__name__}: {err}".split())
            raise ConfigError(f"exp: the scene file {path} (on ELASTOCAP_SCENE_PATH) does not import: {msg}") from None
    if not isinstance(getattr(mod, "SCENE", None), Scene):
        raise ConfigError(f"exp: {path} (on ELASTOCAP_SCENE_PATH) defines no SCENE = Scene(...)")
    return mod.SCENE
