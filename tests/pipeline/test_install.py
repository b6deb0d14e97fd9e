"""The package as installed, not as a source tree: conf/ and data/reference inside it, found from any directory.

* ``test_installed_layout_*``: the package laid out as a wheel installs it (``pipeline/`` and
  ``elastocap/`` with ``pipeline/conf`` and ``pipeline/data/reference`` copied by setup.py's
  build hook, no top-level ``conf/``), run as a real process from an unrelated directory.
* ``test_wheel_*`` (CI: ``.ci/run`` builds the wheel, installs it non-editable into a second
  venv and sets ``ELASTOCAP_WHEEL_PYTHON`` to that venv's python): the README commands with the
  installed package, from an unrelated directory.
* A user's own configuration directory (``--config-dir``), in process.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
WHEEL_PYTHON = os.environ.get("ELASTOCAP_WHEEL_PYTHON")


def _shipped() -> dict:
    """setup.py's SHIPPED mapping (source dir -> place in the package), read without running setup()."""
    import ast

    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "SHIPPED":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py defines no SHIPPED")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A site directory holding the packages as the wheel lays them out (no source tree)."""
    d = tmp_path_factory.mktemp("site")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for pkg in ("pipeline", "elastocap"):
        shutil.copytree(ROOT / pkg, d / pkg, ignore=ignore)
    for src, dst in _shipped().items():
        shutil.copytree(ROOT / src, d / dst, ignore=ignore)
    # the compiled meniscus kernels live next to the sources; reuse them if built
    for so in (ROOT / "elastocap").rglob("*.so"):
        target = d / so.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(so, target)
    return d


def _run(python: str, args: list[str], cwd: Path, pythonpath: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HYDRA_FULL_ERROR")}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    return subprocess.run([python, "-m", "pipeline", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_wheel_ships_what_setup_py_copies():
    shipped = _shipped()
    assert shipped == {"conf": "pipeline/conf", "data/reference": "pipeline/data/reference"}
    assert (ROOT / "conf" / "config.yaml").is_file() and any((ROOT / "data" / "reference").glob("*.yaml"))
    manifest = (ROOT / "MANIFEST.in").read_text()
    assert "graft conf" in manifest and "graft data/reference" in manifest  # the sdist has the sources


def test_installed_layout_finds_its_conf_and_data(site, tmp_path):
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = ("import pipeline.compose as c, pipeline.report as r; "
            "print(c.CONF_DIR); print(c.SOURCE_ROOT); print(r.REFERENCE_DIR)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True,
                         timeout=120, check=True).stdout.split("\n")
    assert out[0] == str(site / "pipeline" / "conf")
    assert out[1] == "None"
    assert out[2] == str(site / "pipeline" / "data" / "reference")


def test_installed_layout_runs_a_scene_from_an_unrelated_directory(site, tmp_path):
    work = tmp_path / "elsewhere"
    work.mkdir()
    p = _run(sys.executable, ["run", "+exp=params", "figures=false"], work, str(site))
    assert p.returncode == 0, p.stderr
    archive = Path(p.stdout.strip().splitlines()[-1])
    assert archive.is_file() and work in archive.parents  # runs/ of the working directory
    bad = _run(sys.executable, ["run", "+exp=params", "material.nu=0.7"], work, str(site))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


@pytest.mark.skipif(not WHEEL_PYTHON, reason="ELASTOCAP_WHEEL_PYTHON (set by .ci/run) names no installed wheel")
@pytest.mark.parametrize("args, status", [
    (["--help"], 0),
    (["params"], 0),
    (["params", "geometry.h=8 um"], 0),
    (["run", "+exp=params"], 0),
    (["run", "+exp=drying", "--cfg", "job"], 0),
    (["run", "+exp=params", "material.E=1.5 m"], 2),
    (["report", "--list"], 0),
])
def test_wheel_readme_commands_from_an_unrelated_directory(args, status, tmp_path):
    p = _run(WHEEL_PYTHON, args, tmp_path, None)
    assert p.returncode == status, (args, p.stderr[-2000:])
    where = subprocess.run([WHEEL_PYTHON, "-c", "import pipeline; print(pipeline.__file__)"], cwd=tmp_path,
                           capture_output=True, text=True, check=True).stdout.strip()
    # (the wheel's venv may itself lie inside the checkout, as .ci/run's .venv-wheel does: what
    # must not be imported is the source package ROOT/pipeline)
    assert not Path(where).resolve().is_relative_to((ROOT / "pipeline").resolve()), \
        f"the source tree was imported, not the wheel: {where}"
    assert "site-packages" in Path(where).parts, where


# ------------------------------------------------------------------------------------------
# a user's own configuration directory
# ------------------------------------------------------------------------------------------
USER_MATERIAL = """\
name: glass in water
E: 70 GPa
nu: 0.22
sigma: 0.072 N/m
rho_liquid: 1000 kg/m^3
mu: 1 mPa*s
alpha: 20 deg
tau_m: 1 ms
"""
USER_SCENE = """\
# @package _global_
defaults:
  - /exp_schema/params@exp
  - override /material: glass_water
exp:
  scene: params
  description: my own preset of the params scene
"""


@pytest.fixture
def user_conf(tmp_path):
    d = tmp_path / "myconf"
    (d / "material").mkdir(parents=True)
    (d / "exp").mkdir()
    (d / "material" / "glass_water.yaml").write_text(USER_MATERIAL)
    (d / "exp" / "my_params.yaml").write_text(USER_SCENE)
    return d


def test_user_config_dir_adds_a_material_and_a_scene(user_conf, isolated, capsys):
    from pipeline.__main__ import main
    from pipeline.archive import open_archive

    assert main(["params", "material=glass_water", "--config-dir", str(user_conf)]) == 0
    assert "material: glass in water" in capsys.readouterr().out
    status = main(["run", "+exp=my_params", "--config-dir", str(user_conf), f"hydra.run.dir={isolated}/r"])
    assert status == 0
    _, prov = open_archive(isolated / "r" / "params.nc")
    assert prov.config["material"]["name"] == "glass in water"
    assert prov.config["exp"]["description"] == "my own preset of the params scene"


def test_user_config_dir_files_are_checked_like_ours(user_conf, isolated, capsys):
    from pipeline.__main__ import main

    (user_conf / "material" / "bad.yaml").write_text(USER_MATERIAL.replace("0.22", "0.7"))
    try:
        status = main(["run", "+exp=params", "material=bad", "--config-dir", str(user_conf),
                       f"hydra.run.dir={isolated}/r"])
    except SystemExit as e:
        status = e.code
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("error: material.nu: must be in [0,0.5]") and len(err.splitlines()) == 1
    assert list(isolated.iterdir()) == []
