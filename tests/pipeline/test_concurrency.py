"""Concurrency: one live run per run directory (issue #15 item 1), with real processes.

A second run into a directory another live run is writing used to delete the writer's
temporary archive; the writer then renamed an empty file into place and reported success.
Now the second run stops with exit status 2 naming the holder, and only temporaries of dead
processes are removed.  Everything here is event-driven: a writer stops itself (SIGSTOP) at
the moment under test and the test waits for that event (``waitpid(WUNTRACED)``), never for
a length of time.  ``ELASTOCAP_RACE_TRIALS`` sets the number of free races (default 1).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.integrity import archive_is_intact
from pipeline.runlock import LOCK_NAME, RunDirBusy, is_locked, read_holder, run_dir_lock

ROOT = Path(__file__).resolve().parents[2]
SCENE_DIR = ROOT / "tests" / "data" / "scenes"
ENV = {**os.environ, "ELASTOCAP_SCENE_PATH": str(SCENE_DIR)}
ENV.pop("HYDRA_FULL_ERROR", None)
ARCHIVE = "reltest_hinge.nc"
RUN = ["run", "+exp.scene=reltest_hinge", "+exp.n_steps=300", "figures=false", "checkpoint_interval=0"]

#: a run that stops itself (SIGSTOP) right after writing its temporary archive, before the rename
_STOP_AFTER_TMP = r"""
import os, signal, sys
import xarray as xr
real = xr.Dataset.to_netcdf
def to_netcdf(self, path, *a, **k):
    out = real(self, path, *a, **k)
    if ".tmp-" in str(path):
        os.kill(os.getpid(), signal.SIGSTOP)  # the test continues us with SIGCONT
    return out
xr.Dataset.to_netcdf = to_netcdf
from pipeline.__main__ import main
sys.exit(main(sys.argv[1:]))
"""


def start(args, script=None):
    cmd = [sys.executable, "-c", script, *args] if script else [sys.executable, "-m", "pipeline", *args]
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_stopped(p: subprocess.Popen) -> None:
    """Block until ``p`` stops itself (or fail if it exits instead)."""
    pid, status = os.waitpid(p.pid, os.WUNTRACED)
    if not os.WIFSTOPPED(status):  # it exited: let Popen see the status, and report it
        p.returncode = os.waitstatus_to_exitcode(status)
        pytest.fail(f"the writer exited ({p.returncode}) instead of stopping: {p.stderr.read()}")


def test_second_run_into_a_directory_in_use_exits_2_naming_the_holder(tmp_path):
    """The reproduction of issue #15 item 1: A has written its temporary archive and is about to
    rename it; B, the identical command, starts in the same directory.  (Before the lock, B
    deleted A's temporary, both exited 0 and the archive had no variables.)"""
    d = tmp_path / "run"
    a = start([*RUN, f"hydra.run.dir={d}"], script=_STOP_AFTER_TMP)
    try:
        wait_stopped(a)
        tmp = d / f".{ARCHIVE}.tmp-{a.pid}"
        assert tmp.exists() and is_locked(d) and read_holder(d)["pid"] == a.pid
        size = tmp.stat().st_size
        b = subprocess.run([sys.executable, "-m", "pipeline", *RUN, f"hydra.run.dir={d}"], cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=300)
        assert b.returncode == 2, b.stderr
        lines = b.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: hydra.run.dir: the run directory {d} is in use "
                                                       f"by process {a.pid} on "), b.stderr
        assert "wait for that run to finish, or choose another directory" in lines[0]
        assert tmp.exists() and tmp.stat().st_size == size  # the live writer's file is untouched
    finally:
        a.send_signal(signal.SIGCONT)
    out, err = a.communicate(timeout=300)
    assert a.returncode == 0, err
    ok, why = archive_is_intact(d / ARCHIVE)
    assert ok and why.startswith("3 variables read"), why
    assert not list(d.glob(".*.tmp-*")) and not (d / LOCK_NAME).exists()


def test_two_runs_started_together(tmp_path):
    """Free races of two identical real runs into one directory: whoever loses exits 2 naming the
    winner, every exit 0 leaves an intact archive, nothing is left half-written."""
    trials = int(os.environ.get("ELASTOCAP_RACE_TRIALS", "1"))
    outcomes = []
    for i in range(trials):
        d = tmp_path / f"race{i}"
        procs = [start([*RUN, "+exp.sleep_s=0.002", f"hydra.run.dir={d}"]) for _ in range(2)]
        res = [(p.pid, *p.communicate(timeout=300), p.returncode) for p in procs]
        codes = sorted(r[3] for r in res)
        assert codes in ([0, 0], [0, 2]), res
        for (pid, out, err, rc), (other, *_) in zip(res, res[::-1]):
            if rc == 2:
                assert err.strip().count("\n") == 0 and f"is in use by process {other} on " in err, err
        ok, why = archive_is_intact(d / ARCHIVE)
        assert ok and why.startswith("3 variables read"), why
        assert not list(d.glob(".*.tmp-*")) and not (d / LOCK_NAME).exists()
        outcomes.append(tuple(codes))
    print(f"{trials} races: {outcomes.count((0, 2))} with one run refused (exit 2), "
          f"{outcomes.count((0, 0))} one after the other; 0 corrupt archives")


def test_only_dead_writers_temporaries_are_removed(tmp_path, monkeypatch):
    """A run removes the temporary archive of a dead writer, never one of a live process."""
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    monkeypatch.setenv("ELASTOCAP_SCENE_PATH", str(SCENE_DIR))
    dead_proc = subprocess.Popen(["true"])
    dead_proc.wait()
    d = tmp_path / "run"
    d.mkdir()
    dead, live = d / f".{ARCHIVE}.tmp-{dead_proc.pid}", d / f".{ARCHIVE}.tmp-{os.getppid()}"
    dead.write_bytes(b"torn")
    live.write_bytes(b"being written")
    path = execute(prepare(compose(RUN[1:]), d), RUN[1:])
    assert not dead.exists() and live.read_bytes() == b"being written"
    assert archive_is_intact(path)[0]


def test_the_lock_in_one_process(tmp_path):
    """Re-entrant in one thread, refused to another thread, released on exit, record removed."""
    import threading

    with run_dir_lock(tmp_path):
        with run_dir_lock(tmp_path):
            assert is_locked(tmp_path) and read_holder(tmp_path)["pid"] == os.getpid()
        assert is_locked(tmp_path)
        errors = []

        def other():
            try:
                with run_dir_lock(tmp_path, what="sweep"):
                    pass
            except RunDirBusy as err:
                errors.append(err)

        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert len(errors) == 1 and errors[0].exit_status == 2 and errors[0].holder["pid"] == os.getpid()
        assert str(errors[0]).startswith(f"sweep: the run directory {tmp_path} is in use by process {os.getpid()}")
    assert not is_locked(tmp_path) and list(tmp_path.iterdir()) == []


def test_a_killed_holder_releases_the_directory(tmp_path):
    """kill -9 of the holder: the kernel releases the lock; its record is replaced by the next run's."""
    code = ("import os, signal, sys\nfrom pipeline.runlock import run_dir_lock\n"
            f"with run_dir_lock({str(tmp_path)!r}):\n    os.kill(os.getpid(), signal.SIGSTOP)\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=ENV)
    wait_stopped(p)
    assert is_locked(tmp_path) and read_holder(tmp_path)["pid"] == p.pid
    with pytest.raises(RunDirBusy, match=f"in use by process {p.pid} "):
        with run_dir_lock(tmp_path):
            pass
    p.kill()
    p.wait()
    assert not is_locked(tmp_path) and read_holder(tmp_path)["pid"] == p.pid  # stale record of the dead
    with run_dir_lock(tmp_path):
        assert read_holder(tmp_path)["pid"] == os.getpid()
    assert list(tmp_path.iterdir()) == []
