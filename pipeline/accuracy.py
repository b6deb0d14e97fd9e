"""The speed-accuracy trade of the solver presets, measured.

``python -m pipeline accuracy +exp=NAME [overrides]`` runs the scene with the presets
``fast``, ``default`` and ``accurate`` (``conf/solver/*.yaml``) and with the tight
``reference`` preset, one after the other in this process (so that the wall times compare),
reusing complete archives by config hash only when asked (the command's ``--reuse``, which says
so on the terminal for each reused wall time; by default the command times its own runs).  Each preset's archive is
compared with the reference's on the quantities the scene declares
(``Scene.accuracy_metrics(ds_run, ds_ref) -> {name: error}``); a scene without the hook
gets :func:`generic_metrics` (the largest relative difference over the variables both
archives share on the same grid).

Writes the errors and wall times as an archive, a markdown table
``docs/accuracy/<scene>.md`` and a plot of error against wall time
``docs/accuracy/<scene>.png``.  The wall time is the scene's run time recorded in each
archive (``extra.wall_time_s``), not counting composition and archive writing.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from pipeline.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
from pipeline.compose import docs_dir as _docs_dir  # noqa: E402 - source tree or working directory

DOCS_DIR = _docs_dir("accuracy")
PRESETS = ("fast", "default", "accurate")
REFERENCE = "reference"
ACCURACY_SWEEP_ID = "accuracy"
#: errors below this are drawn at this value on the log axis (and said to be exact)
PLOT_FLOOR = 1e-17


def _rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    both_nan = np.isnan(a) & np.isnan(b)
    if np.any(np.isnan(a) != np.isnan(b)):
        return math.inf
    a, b = a[~both_nan], b[~both_nan]
    if a.size == 0:
        return 0.0
    scale = float(np.max(np.abs(b))) if b.size else 0.0
    diff = float(np.max(np.abs(a - b)))
    return diff / scale if scale > 0 else diff


def generic_metrics(ds_run, ds_ref) -> dict[str, float]:
    """``max_rel_diff``: max over shared numeric variables on the same grid of max|a-b|/max|b|.

    Variables whose dimensions, shape or coordinates differ between the two archives (a
    different time grid, mesh or volume grid) are left out.  Scenes whose outputs live on
    preset-dependent grids should declare their own ``accuracy_metrics``.
    """
    worst, n = 0.0, 0
    for name, var in ds_ref.data_vars.items():
        if name not in ds_run.data_vars or var.dtype.kind not in "fiu":
            continue
        other = ds_run[name]
        if other.dims != var.dims or other.shape != var.shape:
            continue
        if any(d in ds_ref.coords and d in ds_run.coords and
               not np.array_equal(np.asarray(ds_ref[d].values), np.asarray(ds_run[d].values)) for d in var.dims):
            continue
        worst = max(worst, _rel_diff(other.values, var.values))
        n += 1
    if n == 0:
        raise ConfigError("accuracy: the run and the reference share no variable on the same grid; the scene "
                          "needs an accuracy_metrics hook")
    return {"max_rel_diff": worst}


def metrics_for(scene, ds_run, ds_ref) -> dict[str, float]:
    hook = getattr(scene, "accuracy_metrics", None)
    raw = hook(ds_run, ds_ref) if hook is not None else generic_metrics(ds_run, ds_ref)
    try:
        return {str(k): float(v) for k, v in dict(raw).items()}
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{getattr(scene, 'name', '?')}.accuracy_metrics must return {{name: number}} ({err})") from None


def _warm_up(specs) -> None:
    """One untimed run of the first (fastest) preset in a scratch directory, if anything will run.

    The first run in a process pays the imports and caches of the physics; without this the
    first preset measured would look slower than it is.
    """
    import tempfile
    from dataclasses import replace

    from pipeline.sweep import lookup, run_one

    def missing(spec) -> bool:
        if spec.force:
            return True
        try:
            return lookup(spec)[2] is None
        except ConfigError:
            return False  # the real run reports it

    if not any(missing(s) for s in specs):
        return
    with tempfile.TemporaryDirectory() as tmp:
        run_one(replace(specs[0], sweep_dir=tmp, search_root=tmp, force=True))


@dataclass
class AccuracyResult:
    scene: str
    presets: list
    reference: str
    metrics: list
    errors: np.ndarray  #: (preset, metric)
    wall_time_s: np.ndarray  #: (preset,)
    archives: list
    content_hashes: list
    reused: list
    archive: Path
    markdown: Path
    figure: Path


def run_accuracy(exp: str, overrides: Sequence[str] = (), presets: Sequence[str] = PRESETS,
                 reference: str = REFERENCE, runs_root: Path = Path("runs/accuracy"), docs_dir: Path = DOCS_DIR,
                 force: bool = False, progress: Optional[bool] = None) -> AccuracyResult:
    """Run/reuse ``exp`` at every preset and the reference; compare; write archive, table, plot."""
    from pipeline import scenes
    from pipeline.archive import Provenance, open_archive, write_archive
    from pipeline.sweep import RunSpec, execute_specs, scene_override

    if any(o.split("=", 1)[0].lstrip("+~") == "solver" for o in overrides):
        raise ConfigError("solver: chosen by the accuracy study itself; drop solver=... from the overrides")
    scene = scenes.get(exp)
    runs_root = Path(runs_root).resolve()
    sweep_dir = runs_root / exp / ACCURACY_SWEEP_ID
    all_presets = [*presets, reference]
    # every output time is archived (archive.time_rtol=0): the metrics compare runs time by time
    specs = [RunSpec(i, ("figures=false", "archive.time_rtol=0", scene_override(exp), *overrides, f"solver={p}"),
                     {"solver": p}, str(sweep_dir),
                     str(runs_root), force) for i, p in enumerate(all_presets)]
    _warm_up(specs)
    records = execute_specs(specs, n_workers=0, precheck=True, progress=progress, desc=f"accuracy {exp}")
    bad = [(p, r) for p, r in zip(all_presets, records) if not r.ok]
    if bad:
        p, r = bad[0]
        raise ConfigError(f"accuracy: the {p} run of {exp} did not complete ({r.status}: {r.error})")
    ds_ref, _ = open_archive(records[-1].archive)
    rows, names = [], []
    for r in records:
        ds, _ = open_archive(r.archive)
        m = metrics_for(scene, ds, ds_ref)
        rows.append(m)
        names += [k for k in m if k not in names]
    errors = np.array([[row.get(k, np.nan) for k in names] for row in rows], dtype=float)
    wall = np.array([r.wall_time_s for r in records], dtype=float)
    tag = hashlib.sha256(json.dumps(list(overrides)).encode()).hexdigest()[:8] if overrides else ""
    stem = f"{exp}-{tag}" if tag else exp
    archive = _write_archive(exp, all_presets, reference, names, errors, wall, records, list(overrides),
                             sweep_dir / f"accuracy-{stem}.nc", Provenance, write_archive)
    docs_dir = Path(docs_dir)
    docs_dir.mkdir(parents=True, exist_ok=True)
    res = AccuracyResult(exp, all_presets, reference, names, errors, wall, [r.archive for r in records],
                         [r.content_hash for r in records], [r.status == "skipped" for r in records], archive,
                         docs_dir / f"{stem}.md", docs_dir / f"{stem}.png")
    plot(res)
    res.markdown.write_text(markdown(res, list(overrides), scene))
    return res


def _write_archive(exp, presets, reference, names, errors, wall, records, overrides, path, Provenance, write_archive):
    import xarray as xr

    ds = xr.Dataset(
        {"error": (("preset", "metric"), errors, {"units": "1", "long_name": f"error against the {reference} preset"}),
         "wall_time": ("preset", wall, {"units": "s", "long_name": "the scene's run time (from its archive)"}),
         "content_hash": ("preset", np.array([r.content_hash for r in records]),
                          {"units": "1", "long_name": "content hash of the preset's archive"}),
         "config_hash": ("preset", np.array([r.config_hash for r in records]),
                         {"units": "1", "long_name": "config hash of the preset's run"})},
        coords={"preset": ("preset", np.array(presets), {"units": "1", "long_name": "solver preset"}),
                "metric": ("metric", np.array(names), {"units": "1", "long_name": "quantity compared"})})
    prov = Provenance.new(scene=f"accuracy:{exp}", config={"exp": exp, "overrides": overrides, "presets": presets,
                                                          "reference": reference},
                          overrides=overrides, seed=0, solver_settings={}, components=[],
                          inputs={r.archive: r.content_hash for r in records})
    return write_archive(ds, path, prov, title=f"elastocap: accuracy of the solver presets, {exp}")


def _fmt_err(v: float) -> str:
    if not math.isfinite(v):
        return "—" if math.isnan(v) else "inf"
    return "0 (exact)" if v == 0 else f"{v:.2e}"


def markdown(res: AccuracyResult, overrides: list, scene) -> str:
    from pipeline.archive import open_archive

    _, prov_ref = open_archive(res.archives[-1])
    how = "its own `accuracy_metrics`" if getattr(scene, "accuracy_metrics", None) else (
        "the generic `max_rel_diff` (no `accuracy_metrics` declared)")
    from pipeline.sweep import scene_override

    cmd = " ".join(["python -m pipeline accuracy", scene_override(res.scene), *overrides])
    ref_wall = res.wall_time_s[-1]
    lines = [f"# Accuracy of the solver presets: `{res.scene}`", "",
             f"Generated by `{cmd}`; do not edit by hand. Errors against the `{res.reference}` preset, "
             f"compared by {how}. Wall time: the scene's run time recorded in each archive "
             f"(measured on {prov_ref.platform}).", "",
             "| preset | wall time (s) | speed-up vs reference | " + " | ".join(res.metrics) + " | archive |",
             "|---|---|---|" + "---|" * len(res.metrics) + "---|"]
    for i, p in enumerate(res.presets):
        sp = ref_wall / res.wall_time_s[i] if res.wall_time_s[i] > 0 else math.nan
        errs = " | ".join(_fmt_err(e) for e in res.errors[i])
        lines.append(f"| {p} | {res.wall_time_s[i]:.3g} | {sp:.3g}x | {errs} | `{res.content_hashes[i][:12]}`"
                     f"{' (reused)' if res.reused[i] else ''} |")
    lines += ["", f"Archive: `{res.archive.name}`; plot: `{res.figure.name}`.", ""]
    return "\n".join(lines)


def readme_table(res: AccuracyResult) -> str:
    """The compact table of one scene for the README: preset, wall time, each error."""
    lines = [f"`{res.scene}` (errors against `{res.reference}`; details in "
             f"[docs/accuracy/{res.markdown.name}](docs/accuracy/{res.markdown.name})):", "",
             "| preset | wall time (s) | " + " | ".join(res.metrics) + " |",
             "|---|---|" + "---|" * len(res.metrics)]
    for i, p in enumerate(res.presets):
        lines.append(f"| {p} | {res.wall_time_s[i]:.3g} | " + " | ".join(_fmt_err(e) for e in res.errors[i]) + " |")
    return "\n".join(lines)


def splice_readme(path: Path, res: AccuracyResult) -> None:
    """Write :func:`readme_table` between the README markers ``accuracy_<scene>``."""
    name = f"accuracy_{res.scene}"
    begin, end = f"<!-- BEGIN GENERATED: {name} -->", f"<!-- END GENERATED: {name} -->"
    src = Path(path).read_text()
    if begin not in src or end not in src:
        raise ConfigError(f"--readme: {path} has no markers {begin} ... {end}")
    head, rest = src.split(begin, 1)
    _, tail = rest.split(end, 1)
    Path(path).write_text(f"{head}{begin}\n{readme_table(res)}\n{end}{tail}")


def plot(res: AccuracyResult) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    n = len(res.presets) - 1  # the reference is the origin, not a point
    t = np.maximum(res.wall_time_s[:n], 1e-6)
    any_exact = False
    for j, name in enumerate(res.metrics):
        e = np.where(np.isfinite(res.errors[:n, j]), res.errors[:n, j], np.nan)
        any_exact |= bool(np.any(e == 0))
        shown = np.maximum(e, PLOT_FLOOR)
        ax.loglog(t, shown, "o-", label=name)
        for i in range(n):
            if np.isfinite(shown[i]):
                ax.annotate(res.presets[i], (t[i], shown[i]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    if any_exact:
        ax.axhline(PLOT_FLOOR, color="0.7", lw=0.8, ls=":")
    ax.set_xlabel("wall time of the run (s)")
    ax.set_ylabel(f"error against '{res.reference}'" + (f" (0 drawn at {PLOT_FLOOR:g})" if any_exact else ""))
    ax.set_title(f"{res.scene}: speed-accuracy trade of the presets "
                 f"(reference: {res.wall_time_s[-1]:.3g} s)")
    ax.legend(fontsize=8)
    fig.savefig(res.figure, dpi=120)
    plt.close(fig)
    return res.figure
