"""Bad input everywhere a user can type: exit status 2, one clear message, no traceback, nothing on disk.

The corpus is tests/data/bad_inputs.yaml.  Every entry runs in-process through
``pipeline.__main__.main(argv)`` (fast); the entries marked ``subprocess: true`` also run as
real ``python -m pipeline`` processes, which proves the real exit status and that no
traceback reaches the user.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
CORPUS = yaml.safe_load((ROOT / "tests" / "data" / "bad_inputs.yaml").read_text())
BY_ID = {c["id"]: c for c in CORPUS}


def test_corpus_is_well_formed():
    ids = [c["id"] for c in CORPUS]
    assert len(ids) == len(set(ids)), "duplicate ids"
    assert len(CORPUS) >= 30
    for c in CORPUS:
        assert set(c) <= {"id", "args", "message", "conf", "subprocess", "status", "one_line"}, c["id"]
        assert c["args"] and c["message"], c["id"]
        assert not (c.get("conf") and c.get("subprocess")), f"{c['id']}: conf cases run in-process only"
    assert 6 <= sum(bool(c.get("subprocess")) for c in CORPUS) <= 12


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Archives and files the corpus refers to (outside every case's working directory)."""
    import xarray as xr

    from pipeline.archive import Provenance, write_archive

    d = tmp_path_factory.mktemp("fixtures")
    ds = xr.Dataset({"theta": (("t",), np.linspace(0, 1, 200), {"units": "rad", "long_name": "tilt"})},
                    coords={"t": ("t", np.arange(200.0), {"units": "1", "long_name": "time / tau_m"})})
    prov = Provenance.new(scene="params", config={}, overrides=[], seed=0, solver_settings={}, components=[])
    good = write_archive(ds, d / "good.nc", prov, title="fixture")
    data = good.read_bytes()
    (d / "truncated.nc").write_bytes(data[: len(data) // 2])
    (d / "notes.txt").write_text("this is not an archive\n")
    ds.to_netcdf(d / "plain.nc", engine="netcdf4")
    (d / "adir").mkdir()
    return {"good": str(good), "truncated": str(d / "truncated.nc"), "textfile": str(d / "notes.txt"),
            "plain_nc": str(d / "plain.nc"), "dir": str(d / "adir"), "_root": d}


def _listing(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def expand(case: dict, tmp: Path, files: dict) -> list[str]:
    subs = {**{k: v for k, v in files.items() if not k.startswith("_")}, "tmp": str(tmp)}
    args = [a.format(**subs) for a in case["args"]]
    if args[0] == "run" and "--cfg" not in args:
        multirun = "-m" in args or "--multirun" in args
        key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
        if not any(a.startswith(key + "=") for a in args):
            args.append(f"{key}={tmp}/{'sweep' if multirun else 'out'}")
    if args[0] == "sweep":
        if "--root" not in args:
            args += ["--root", f"{tmp}/sweeps"]
        if not any(a.startswith("dask.n_workers=") for a in args):
            args.append("dask.n_workers=0")
    return args


def check(case: dict, status, err: str, tmp: Path, files: dict, fixtures_before: list[str]) -> None:
    subs = {**{k: v for k, v in files.items() if not k.startswith("_")}, "tmp": str(tmp)}
    want = case["message"].format(**subs)
    assert status == case.get("status", 2), f"{case['id']}: exit status {status}, stderr:\n{err}"
    assert "Traceback" not in err, f"{case['id']}: traceback on stderr:\n{err}"
    assert want in err, f"{case['id']}: expected {want!r} in stderr:\n{err}"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if case.get("one_line", True):
        assert len(lines) == 1, f"{case['id']}: expected one line on stderr, got:\n{err}"
    assert _listing(tmp) == [], f"{case['id']}: left on disk: {_listing(tmp)}"
    assert _listing(files["_root"]) == fixtures_before, f"{case['id']}: changed the fixture files"


@pytest.mark.parametrize("case", CORPUS, ids=[c["id"] for c in CORPUS])
def test_bad_input_in_process(case, files, isolated, capsys, monkeypatch, tmp_path):
    from pipeline.__main__ import main

    if case.get("conf"):
        import pipeline.compose

        conf = tmp_path / "conf"
        shutil.copytree(pipeline.compose.CONF_DIR, conf)
        for rel, text in case["conf"].items():
            (conf / rel).write_text(text)
        monkeypatch.setattr(pipeline.compose, "CONF_DIR", conf)
    before = _listing(files["_root"])
    capsys.readouterr()
    try:
        status = main(expand(case, isolated, files))
    except SystemExit as e:
        status = e.code
    err = capsys.readouterr().err
    check(case, status, err, isolated, files, before)


SUBPROCESS = [c for c in CORPUS if c.get("subprocess")]


@pytest.mark.parametrize("case", SUBPROCESS, ids=[c["id"] for c in SUBPROCESS])
def test_bad_input_in_a_real_process(case, files, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    before = _listing(files["_root"])
    p = subprocess.run([sys.executable, "-m", "pipeline", *expand(case, work, files)], cwd=work, env=env,
                       capture_output=True, text=True, timeout=120)
    check(case, p.returncode, p.stderr, work, files, before)


def test_every_scene_rejects_an_unknown_parameter(isolated, capsys):
    """Each scene's typed schema rejects a misspelt parameter, set (``exp.K=``) or appended (``+exp.K=``)."""
    from pipeline import scenes
    from pipeline.__main__ import main

    for name in scenes.available():
        if not (ROOT / "conf" / "exp" / f"{name}.yaml").exists():
            continue
        for key in ("exp.no_such_parameter", "+exp.no_such_parameter"):
            try:
                status = main(["run", f"+exp={name}", f"{key}=1", f"hydra.run.dir={isolated}/out"])
            except SystemExit as e:
                status = e.code
            err = capsys.readouterr().err
            assert status == 2, (name, key, err)
            assert err.startswith("error: exp.no_such_parameter: ") and len(err.splitlines()) == 1, err
    assert _listing(isolated) == []
