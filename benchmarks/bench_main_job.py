"""Benchmark: the main job end to end with its figures and movie, its archive, and what the
imports of dask cost a single run.

    python benchmarks/bench_main_job.py            # 5 fresh processes of `run +exp=drying`
    python benchmarks/bench_main_job.py --quick    # 2 processes
    python benchmarks/bench_main_job.py --imports  # only the import cost of dask.array + distributed
    python benchmarks/bench_main_job.py --readme README.md   # and write the README block
    python benchmarks/bench_main_job.py --against /work/main   # alternate with another tree's runs

Targets (issue 17): median of 5 fresh processes of ``python -m pipeline run +exp=drying`` (as
the README writes it: figures and movie on) <= 3 s; its archive <= 4 MB.  The figure and movie
times are measured in-process on the archive of the last run (:func:`figure_times`).  Report
the load average beside the times (``uptime``): on a loaded machine take the minimum, and
read the CPU times (user + system of the run and its figure helper), which the load inflates
less.

Where the time goes: every run logs one ``timings:`` line (:class:`pipeline.runner._Phases`:
start-up = interpreter, imports and configuration; imports = the archive's xarray and the
figure helper's fork; simulation, including its own imports (scipy.integrate); archive;
figures), wall and CPU seconds of each; the benchmark prints their medians.  The figure
helper (:mod:`pipeline.figures.parallel`) imports matplotlib during the simulation and draws
the four PNGs while the run's process draws the movie, so on two free cores part of the
figures' CPU time is not wall time; ``--no-helper`` measures the runs without it.

Each timed run follows an untimed warm-up run, which also fills the cache of the composed
configuration (:mod:`pipeline.compose_cache`, keyed by the command line with its run directory
as a placeholder, the working directory and the configuration and source files), so the timed
runs are what a user's repeated runs cost; a run of a new command line composes (about 0.4 s
of CPU more; ``ELASTOCAP_COMPOSE_CACHE=0`` measures that).  The process ends as soon as the run
is done (``pipeline/__main__.py``, :func:`_exit_now`: no interpreter teardown).

``--against TREE`` alternates the runs of this tree with those of another checkout (the
same command with ``PYTHONPATH=TREE``), so that a drifting load affects both alike.

The import cost is what dropping ``pipeline/xarray_lean.py`` (it patched two private xarray
names so that a single run never imported ``dask.array`` and ``distributed``) costs each run:
xarray imports ``dask.array`` when it builds its first variable (public behaviour, no public
switch) and ``distributed`` on every ``to_netcdf``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TARGET_WALL_S = 3.0
TARGET_ARCHIVE_MB = 4.0


def _env(root: Path = ROOT, helper: bool = True) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if not helper:
        env["ELASTOCAP_FIGURE_HELPER"] = "0"
    return env


_PHASE = re.compile(r"([a-z-]+) ([0-9.]+) s \(cpu ([0-9.]+) s\)")


def phases_of(run_log: Path) -> dict:
    """{phase: (wall s, cpu s)} from the ``timings:`` line of a run's log (empty if none)."""
    try:
        line = next(ln for ln in run_log.read_text().splitlines()[::-1] if "timings:" in ln)
    except (OSError, StopIteration):
        return {}
    out = {m.group(1): (float(m.group(2)), float(m.group(3))) for m in _PHASE.finditer(line)}
    h = re.search(r"figure helper cpu ([0-9.]+) s", line)
    if h:
        out["figure helper"] = (float("nan"), float(h.group(1)))
    return out


def one_run(run_dir: Path, cwd: str, root: Path = ROOT, helper: bool = True, extra=()) -> tuple[float, float, dict]:
    """(wall s, CPU s of the process and its children, phases) of one fresh ``run +exp=drying``."""
    t0 = time.perf_counter()
    c0 = os.times()
    res = subprocess.run([sys.executable, "-m", "pipeline", "run", "+exp=drying", *extra,
                          f"hydra.run.dir={run_dir}"], cwd=cwd, capture_output=True, text=True,
                         env=_env(root, helper))
    wall = time.perf_counter() - t0
    c1 = os.times()
    if res.returncode:
        raise SystemExit(f"run failed:\n{res.stderr[-2000:]}")
    cpu = c1.children_user + c1.children_system - c0.children_user - c0.children_system
    return wall, cpu, phases_of(run_dir / "run.log")


def end_to_end(repeats: int, extra=(), helper: bool = True):
    """Wall and CPU times and phases of ``repeats`` fresh ``run +exp=drying`` processes (after
    one untimed warm-up); the last run directory and its TemporaryDirectory."""
    tmp = tempfile.TemporaryDirectory()
    walls, cpus, phases = [], [], []
    for i in range(repeats + 1):
        run_dir = Path(tmp.name) / f"r{i}"
        w, c, ph = one_run(run_dir, tmp.name, helper=helper, extra=extra)
        if i:
            walls.append(w)
            cpus.append(c)
            phases.append(ph)
    return walls, cpus, phases, run_dir, tmp


def phase_table(phases: list[dict]) -> str:
    """Median wall and CPU seconds of each phase over the runs."""
    names = [k for k in phases[0]] if phases and phases[0] else []
    parts = []
    for k in names:
        w = float(np.median([p[k][0] for p in phases if k in p]))
        c = float(np.median([p[k][1] for p in phases if k in p]))
        parts.append(f"{k} cpu {c:.2f} s" if not np.isfinite(w) else f"{k} {w:.2f} s (cpu {c:.2f} s)")
    return ", ".join(parts)


def against(other: Path, repeats: int, helper: bool = True) -> list[str]:
    """Alternate fresh runs of this tree and of ``other``; their median and minimum wall and CPU times."""
    res = {ROOT: ([], [], []), other: ([], [], [])}
    with tempfile.TemporaryDirectory() as tmp:
        for root in (ROOT, other):  # one untimed warm-up each (.pyc files, page cache)
            one_run(Path(tmp) / f"w-{root.name}", tmp, root, helper)
        for i in range(repeats):
            for root in ((ROOT, other) if i % 2 == 0 else (other, ROOT)):
                w, c, ph = one_run(Path(tmp) / f"{root.name}-{i}", tmp, root, helper)
                res[root][0].append(w)
                res[root][1].append(c)
                res[root][2].append(ph)
                print(f"  {root}: {w:.2f} s wall, {c:.2f} s cpu (load {os.getloadavg()[0]:.2f})", flush=True)
    return [f"{root}: wall median {np.median(w):.2f} s (min {min(w):.2f}), cpu median {np.median(c):.2f} s "
            f"(min {min(c):.2f}) over {len(w)} runs; phases (medians): {phase_table(ph)}"
            for root, (w, c, ph) in res.items()]


def figure_times(archive: Path) -> dict:
    """Seconds of each figure and the movie, drawn from ``archive`` in this process."""
    from pipeline.archive import open_archive
    from pipeline.figures import lamellae

    ds, _ = open_archive(archive)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for f in (lamellae.snapshots, lamellae.counts, lamellae.phi_std, lamellae.hierarchy):
            t0 = time.perf_counter()
            f(ds, Path(tmp) / f"{f.__name__}.png")
            out[f.__name__] = time.perf_counter() - t0
        t0 = time.perf_counter()
        movie = lamellae.movie(ds, Path(tmp) / "movie.gif")
        out["movie"] = time.perf_counter() - t0
        out["movie_file"] = movie.suffix
    return out


def import_cost(repeats: int = 5) -> tuple[float, float]:
    """(min seconds of importing numpy+xarray+netCDF4, min extra seconds of dask.array+distributed)."""
    base, extra = [], []
    for _ in range(repeats):
        code = ("import time; t0=time.perf_counter(); import numpy, xarray, netCDF4; t1=time.perf_counter(); "
                "import dask.array, distributed; print(t1-t0, time.perf_counter()-t1)")
        a, b = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.split()
        base.append(float(a))
        extra.append(float(b))
    return min(base), min(extra)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--imports", action="store_true")
    ap.add_argument("--readme", help="write the generated block 'bench_main_job' into this markdown file")
    ap.add_argument("--no-helper", action="store_true", help="runs without the figure helper process")
    ap.add_argument("--against", type=Path, help="alternate the runs with those of this other tree")
    a = ap.parse_args(argv)
    load = os.getloadavg()[0]
    if a.against is not None:
        lines = against(a.against.resolve(), 2 if a.quick else 5, not a.no_helper)
        print("\n".join(lines + [f"load average {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end"]))
        return 0
    base, dask_s = import_cost(3 if a.quick else 5)
    print(f"imports: numpy+xarray+netCDF4 {base:.3f} s; dask.array+distributed on top {dask_s:.3f} s "
          f"(load average {load:.2f})")
    if a.imports:
        return 0
    walls, cpus, phases, run_dir, tmp = end_to_end(2 if a.quick else 5, helper=not a.no_helper)
    try:
        archive = run_dir / "drying.nc"
        mb = archive.stat().st_size / 1e6
        figs = figure_times(archive)
    finally:
        tmp.cleanup()
    med = float(np.median(walls))
    end_load = os.getloadavg()[0]
    lines = [
        f"run +exp=drying end to end (figures and movie on): median {med:.2f} s, min {min(walls):.2f} s, "
        f"max {max(walls):.2f} s over {len(walls)} fresh processes after a warm-up (target <= {TARGET_WALL_S} s); "
        f"process CPU (user+sys, with the figure helper) median {float(np.median(cpus)):.2f} s"
        + ("" if not a.no_helper else " (figure helper off)"),
        "phases (median of the runs' `timings:` lines): " + phase_table(phases),
        f"archive: {mb:.2f} MB (target <= {TARGET_ARCHIVE_MB} MB)",
        "figures and movie drawn in-process from that archive: "
        + ", ".join(f"{k} {v:.2f} s" if isinstance(v, float) else f"{k} {v}" for k, v in figs.items()),
        f"imports: numpy+xarray+netCDF4 {base:.3f} s; dask.array+distributed would add {dask_s:.3f} s "
        "(a single run keeps dask out: pipeline/nodask.py)",
        f"load average (2 CPUs, shared machine) {load:.2f} at the start, {end_load:.2f} at the end",
    ]
    print("\n".join(lines))
    if a.readme:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from _splice import splice

        splice(a.readme, "bench_main_job", "```text\n" + "\n".join(lines) + "\n```\n\nMeasured by "
               "`python benchmarks/bench_main_job.py --readme README.md`; on a loaded machine the minimum "
               "is the better estimate of the unloaded time.")
    return 0 if med <= TARGET_WALL_S and mb <= TARGET_ARCHIVE_MB else 1


if __name__ == "__main__":
    sys.exit(main())
