"""What the pillar-dynamics benchmarks that probe an archived run need from it: the run's
overrides and the scene's model rebuilt from them (nothing run)."""

from __future__ import annotations

import json
from pathlib import Path


def archive_overrides(ds, drop=("exp.wall_time_limit", "hydra.")) -> list[str]:
    """The overrides of the run that wrote ``ds`` (its ``overrides`` attribute; archives
    without it: the ``key=value`` words of the command in ``history``), without those that
    start with a prefix in ``drop``."""
    if "overrides" in ds.attrs:
        ov = [str(o) for o in json.loads(ds.attrs["overrides"])]
    else:
        hist = str(ds.attrs.get("history", ""))
        ov = [w for w in hist.split("python -m pipeline run", 1)[-1].split() if "=" in w]
    return [o for o in ov if not o.startswith(tuple(drop))]


def scene_model(overrides: list[str], run_dir: str):
    """The :class:`~elastocap.pillars.dynamics.TipDynamics` the scene of ``overrides`` would
    integrate, built by the scene's own ``build_model`` (nothing run, nothing written)."""
    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import build_model

    return build_model(prepare(compose(overrides), Path(run_dir)).ctx)["model"]
