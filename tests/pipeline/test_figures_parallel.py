"""The figure helper (pipeline/figures/parallel.py): a forked process that draws part of a run's
figures; the figures are the same bytes with and without it, and a failing helper only
means the figures are drawn in the run's own process."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from pipeline.figures import parallel

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the helper forks")


def test_jobs_run_in_a_child_in_order_and_failures_are_reported():
    h = parallel.Helper(preload=())
    try:
        h.submit("os", "getpid")
        h.submit("math", "sqrt", 16.0)
        h.submit("math", "sqrt", -1.0)
        assert h.result() not in (os.getpid(), None)
        assert h.result() == 4.0
        with pytest.raises(parallel.HelperFailed, match="ValueError: math domain error"):
            h.result()
        with pytest.raises(parallel.HelperFailed, match="no job"):
            h.result()
        h.submit("math", "sqrt", 2.0)  # the child still serves after a failed job
        assert h.result() == math.sqrt(2.0)
    finally:
        h.close()
    assert h.cpu_s >= 0.0
    with pytest.raises(parallel.HelperFailed, match="closed"):
        h.submit("os", "getpid")
    h.close()  # idempotent


def test_a_dead_helper_is_a_failure_not_a_hang():
    h = parallel.Helper(preload=())
    os.kill(h.pid, 9)  # (not reaped here: the pool reaps its worker; a second waitpid would confuse it)
    with pytest.raises(parallel.HelperFailed):
        h.submit("os", "getpid")  # EPIPE, or else end of file on the answer
        h.result()
    h.close()  # the child is already reaped: no error


def test_the_helper_does_not_keep_the_run_directory_locked(tmp_path):
    """The run directory's flock is shared by the fork: the child closes its copy, so the lock
    ends with the run's process (pipeline/runlock.py), not with the helper."""
    from pipeline.runlock import is_locked, run_dir_lock

    with run_dir_lock(tmp_path):
        h = parallel.Helper(preload=())
        h.submit("os", "getpid")
        assert h.result() != os.getpid()  # the child has started (and dropped its copy)
        assert is_locked(tmp_path)
    try:
        assert not is_locked(tmp_path)
    finally:
        h.close()


def test_disabled_by_the_environment(monkeypatch):
    monkeypatch.setenv("ELASTOCAP_FIGURE_HELPER", "0")
    assert not parallel.enabled() and parallel.start() is None and parallel.current() is None


def test_drying_figures_are_the_same_bytes_with_and_without_the_helper(cli, tmp_path):
    """A small drying run: the four PNGs of its archive drawn in this process and by a helper
    are identical files, in the same order (the movie is drawn by the run's process either way)."""
    from pipeline.archive import open_archive
    from pipeline.figures import lamellae

    res = cli("run", "+exp=drying", "exp.n_plates=6", "exp.defect_cell=2", "exp.drying_time=0.1 s",
              "exp.t_end=3", "exp.display_plates=6", "figures=false", f"hydra.run.dir={tmp_path / 'run'}")
    assert res.returncode == 0, res.stderr[-2000:]
    # the run's log says where its time went (pipeline.runner._Phases; figures off: no figure phase)
    line = next(ln for ln in (tmp_path / "run" / "run.log").read_text().splitlines() if "timings:" in ln)
    for phase in ("start-up", "imports", "simulation", "archive", "total"):
        assert f" {phase} " in line, line
    assert "figures" not in line and "figure helper" not in line
    src = res.stdout.strip().splitlines()[-1]
    ds, _ = open_archive(src)
    here = lamellae.static_figures(ds, tmp_path)
    h = parallel.Helper(preload=())
    try:
        h.submit(lamellae.__name__, "static_figures_of", ds, str(tmp_path / "helper"))  # as scene_figures does
        there = [Path(p) for p in h.result()]
        h.submit(lamellae.__name__, "static_figures_of", src, str(tmp_path / "helper"))  # from the file
        assert [Path(p) for p in h.result()] == there
    finally:
        h.close()
    assert [p.name for p in here] == [p.name for p in there] == [
        "drying_snapshots.png", "drying_counts.png", "drying_phi_std.png", "drying_hierarchy.png"]
    assert [p.parent for p in there] == [tmp_path / "helper"] * 4
    for a, b in zip(here, there):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_figures_are_drawn_here_when_the_helper_dies(tmp_path, monkeypatch):
    """The helper is killed before it answers: scene_figures draws its share itself (stand-in
    figure functions, inherited by the fork, record which process drew what)."""
    import xarray as xr

    from pipeline.figures import lamellae

    def fake_static(ds, outdir):
        p = Path(outdir) / f"static-{os.getpid()}.png"
        p.write_text("x")
        return [p] * 4

    monkeypatch.setattr(lamellae, "static_figures", fake_static)
    monkeypatch.setattr(lamellae, "movie", lambda ds, out: Path(out))
    ds = xr.Dataset(attrs={"scene": "drying"})
    monkeypatch.setattr(lamellae, "static_figures_of", lambda ds, outdir: [str(p) for p in fake_static(ds, outdir)])
    for dead in (False, True):
        monkeypatch.setattr(parallel, "_current", parallel.Helper(preload=()))
        child = parallel._current.pid
        if dead:
            os.kill(child, 9)
        try:
            paths = lamellae.scene_figures(ds, tmp_path / str(dead))
        finally:
            parallel.stop()
        assert paths[0].name == f"static-{os.getpid() if dead else child}.png" and len(paths) == 4


def test_the_helper_ends_with_its_parent(tmp_path):
    """A run's process killed outright (SIGKILL: no clean-up) leaves no helper behind: the
    child's watch on its parent ends it."""
    import subprocess
    import sys
    import time

    out = tmp_path / "child.pid"
    code = ("import os, sys; from pipeline.figures import parallel; h = parallel.Helper(preload=()); "
            f"h.submit('os', 'getpid'); open({str(out)!r}, 'w').write(str(h.result())); os.kill(os.getpid(), 9)")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    subprocess.run([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                   timeout=120)  # (no pipes: a child left behind would hold them open)
    child = int(out.read_text())
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(child, 9)
    pytest.fail(f"the helper {child} outlived its parent")
