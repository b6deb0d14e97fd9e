"""A full disk (issue #15 item 6, single runs): one line naming the path and the space needed,
exit status 1, nothing partial, for the archive, the checkpoint and the PNG writes.

Real processes on a small tmpfs when the tests may mount one (root); the same three writes
with ENOSPC injected through public seams (``xarray.Dataset.to_netcdf``, ``numpy.savez``,
``matplotlib.figure.Figure.savefig``) everywhere.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.diskspace import DiskFull

ROOT = Path(__file__).resolve().parents[2]
SCENE_DIR = ROOT / "tests" / "data" / "scenes"
ENV = {**os.environ, "ELASTOCAP_SCENE_PATH": str(SCENE_DIR)}
ENV.pop("HYDRA_FULL_ERROR", None)
ARCHIVE = "reltest_hinge.nc"
RUN = ["run", "+exp.scene=reltest_hinge", "+exp.n_steps=3000", "checkpoint_interval=0"]


# ----------------------------------------------------------------------------------------
# real processes on a 1 MiB tmpfs
# ----------------------------------------------------------------------------------------

@pytest.fixture
def small_fs(tmp_path):
    """A 1 MiB tmpfs; ``fill(free)`` leaves ``free`` bytes available.  Skipped where mounting is not allowed."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (the ENOSPC-injection tests below cover the code)")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")
    filler = mnt / "filler"

    def fill(free: int) -> None:
        filler.unlink(missing_ok=True)
        st = os.statvfs(mnt)
        filler.write_bytes(b"\0" * max(0, st.f_bavail * st.f_frsize - free))

    try:
        yield mnt, fill
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def run(args):
    p = subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def contents(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name != ".hydra")


def one_error_line(err: str, start: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if "[pipeline][INFO]" not in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(start), lines[0]
    return lines[0]


def test_full_disk_real_processes(small_fs):
    from pipeline.archive import open_archive
    from pipeline.checkpoint import Checkpointer
    from pipeline.integrity import archive_is_intact

    mnt, fill = small_fs
    # 1. the archive (about 50 KiB of data) does not fit into 20 KiB
    d = mnt / "archive"
    fill(20 << 10)
    rc, out, err = run([*RUN, "figures=false", f"hydra.run.dir={d}"])
    assert rc == 1, err
    line = one_error_line(err, f"error: no space left on device: cannot write the archive {d / ARCHIVE} (about ")
    assert " KiB needed, " in line and "nothing partial was kept" in line
    assert contents(d) == ["run.log"]  # no archive, no temporary

    # 2. a checkpoint at every step: the one that no longer fits next to the previous one
    d = mnt / "checkpoint"
    fill(40 << 10)
    rc, out, err = run([*RUN, "figures=false", "checkpoint_interval=1e-9", f"hydra.run.dir={d}"])
    assert rc == 1, err
    line = one_error_line(err, f"error: no space left on device: cannot write the checkpoint {d / 'checkpoint.npz'} "
                               "(about ")
    assert "the previous checkpoint was kept (resume=true continues from it)" in line
    assert contents(d) == ["checkpoint.npz", "run.log"]
    step = Checkpointer(d, 1).load()[1]["step"]  # the kept one loads
    assert 0 < step < 3000
    fill(600 << 10)  # room again: resume
    rc, out, err = run([*RUN, "figures=false", f"hydra.run.dir={d}", "resume=true"])
    assert rc == 0, err
    _, prov = open_archive(d / ARCHIVE)
    assert prov.status == "complete" and prov.extra["resumed_from_step"] == step

    # 3. the figure (about 500 KiB of noise) after a complete archive
    d = mnt / "png"
    fill(250 << 10)
    rc, out, err = run([*RUN, "+exp.figure_noise_px=800", f"hydra.run.dir={d}"])
    assert rc == 1, err
    png = d / "reltest_hinge_theta.png"
    line = one_error_line(err, f"error: no space left on device: cannot write the figure {png} (about ")
    assert f"the archive {d / ARCHIVE} is complete and was kept" in line
    assert contents(d) == [ARCHIVE, "run.log"]  # no partial PNG
    assert archive_is_intact(d / ARCHIVE)[0]


# ----------------------------------------------------------------------------------------
# ENOSPC injected (runs everywhere, in-process)
# ----------------------------------------------------------------------------------------

def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _dataset(n=1000):
    import xarray as xr

    return xr.Dataset({"x": ("t", np.arange(n, dtype=float), {"units": "1", "long_name": "x"})},
                      coords={"t": ("t", np.arange(n, dtype=float), {"units": "1", "long_name": "t"})})


def test_archive_write_enospc_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    import xarray as xr

    from pipeline.archive import Provenance, write_archive

    real = xr.Dataset.to_netcdf

    def half_then_full(self, path, *a, **k):  # a torn temporary, then the error
        real(self, path, *a, **k)
        with open(path, "r+b") as fh:
            fh.truncate(os.path.getsize(path) // 2)
        _enospc()

    monkeypatch.setattr(xr.Dataset, "to_netcdf", half_then_full)
    prov = Provenance.new(scene="t", config={}, overrides=[], seed=0, solver_settings={}, components=[])
    with pytest.raises(DiskFull) as info:
        write_archive(_dataset(), tmp_path / "a.nc", prov, title="t")
    msg = str(info.value)
    assert "\n" not in msg and info.value.exit_status == 1
    assert msg.startswith(f"no space left on device: cannot write the archive {tmp_path / 'a.nc'} (about 79.6 KiB needed, ")
    assert list(tmp_path.iterdir()) == []


def test_other_write_errors_are_not_called_a_full_disk(tmp_path, monkeypatch):
    import xarray as xr

    from pipeline.archive import Provenance, write_archive

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", denied)
    prov = Provenance.new(scene="t", config={}, overrides=[], seed=0, solver_settings={}, components=[])
    with pytest.raises(PermissionError):
        write_archive(_dataset(), tmp_path / "a.nc", prov, title="t")


def test_checkpoint_write_enospc_keeps_the_previous_one(tmp_path, monkeypatch):
    from pipeline.checkpoint import Checkpointer

    ck = Checkpointer(tmp_path, 1e-9)
    ck.save({"a": np.ones(10)}, {"step": 1})
    real = np.savez

    def half_then_full(fh, **arrays):
        real(fh, **arrays)
        fh.truncate(fh.tell() // 2)
        _enospc()

    monkeypatch.setattr(np, "savez", half_then_full)
    with pytest.raises(DiskFull) as info:
        ck.save({"a": np.zeros(1000)}, {"step": 2})
    msg = str(info.value)
    assert msg.startswith(f"no space left on device: cannot write the checkpoint {tmp_path / 'checkpoint.npz'} "
                          "(about 8.") and " KiB needed, " in msg  # 8000 bytes of data and the header
    assert "the previous checkpoint was kept (resume=true continues from it)" in msg and "\n" not in msg
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.npz"]
    assert ck.load()[1] == {"step": 1}


def test_figure_write_enospc_names_the_png_and_keeps_the_archive(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from pipeline.compose import compose
    from pipeline.integrity import archive_is_intact
    from pipeline.runner import execute, prepare

    monkeypatch.setenv("ELASTOCAP_SCENE_PATH", str(SCENE_DIR))

    def half_then_full(self, fname, *a, **k):
        if not isinstance(fname, (str, Path)):
            return real(self, fname, *a, **k)  # into memory (the size estimate)
        Path(fname).write_bytes(b"\x89PNG half")
        _enospc()

    real = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", half_then_full)
    overrides = ["+exp.scene=reltest_hinge", "+exp.n_steps=50"]
    with pytest.raises(DiskFull) as info:
        execute(prepare(compose(overrides), tmp_path), overrides)
    msg = str(info.value)
    png = tmp_path / "reltest_hinge_theta.png"
    assert msg.startswith(f"no space left on device: cannot write the figure {png} (about ") and "\n" not in msg
    assert " KiB needed" in msg and f"the archive {tmp_path / ARCHIVE} is complete and was kept" in msg
    assert sorted(p.name for p in tmp_path.iterdir()) == [ARCHIVE]  # the torn PNG is gone
    assert archive_is_intact(tmp_path / ARCHIVE)[0]


def test_disk_full_in_a_real_run_is_one_line_exit_1(tmp_path):
    """A real process with the archive write failing for lack of space (ENOSPC injected)."""
    code = ("import errno, os, sys\nimport xarray as xr\n"
            "def full(*a, **k):\n    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))\n"
            "xr.Dataset.to_netcdf = full\nfrom pipeline.__main__ import main\nsys.exit(main(sys.argv[1:]))\n")
    p = subprocess.run([sys.executable, "-c", code, *RUN, "figures=false", f"hydra.run.dir={tmp_path}"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    one_error_line(p.stderr, f"error: no space left on device: cannot write the archive {tmp_path / ARCHIVE} (about ")
    assert contents(tmp_path) == ["run.log"]


def test_archive_enospc_after_checkpoints_keeps_the_checkpoint(tmp_path, monkeypatch):
    import xarray as xr

    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    monkeypatch.setenv("ELASTOCAP_SCENE_PATH", str(SCENE_DIR))
    monkeypatch.setattr(xr.Dataset, "to_netcdf", _enospc)
    overrides = ["+exp.scene=reltest_hinge", "+exp.n_steps=50", "checkpoint_interval=1e-9", "figures=false"]
    with pytest.raises(DiskFull) as info:
        execute(prepare(compose(overrides), tmp_path), overrides)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"no space left on device: cannot write the archive {tmp_path / ARCHIVE}")
    assert msg.endswith(f"; the checkpoint {tmp_path / 'checkpoint.npz'} was kept (resume=true continues from it "
                        "once there is room)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.npz"]
