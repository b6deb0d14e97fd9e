import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# the suite composes afresh (tests change schemas and scenes in-process, which the disk cache of
# compositions, pipeline/compose_cache.py, does not key on); test_compose_cache.py turns it on
os.environ.setdefault("ELASTOCAP_COMPOSE_CACHE", "0")

# --- running in parallel (pytest-xdist, `python -m pytest -n auto --dist loadgroup`) -----------
#: a test module whose tests share state computed once per process (a fixture of module, class,
#: package or session scope; a module-level cache such as test_claims' _CACHE): its tests go to
#: one worker together, so the shared computation is done once, as in a serial run
_SHARES_STATE = re.compile(r"""scope\s*=\s*["'](?:module|class|package|session)["']|^_CACHE\b|lru_cache|functools\.cache\b""",
                           re.MULTILINE)
_shares_state: dict = {}


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = Path(item.path)
        if path not in _shares_state:
            try:
                _shares_state[path] = bool(_SHARES_STATE.search(path.read_text()))
            except OSError:
                _shares_state[path] = False
        if _shares_state[path]:
            item.add_marker(pytest.mark.xdist_group(path.stem))


def pytest_configure(config):
    # the xdist controller compiles the AOT meniscus kernels once before the workers start (on a
    # fresh checkout each worker would otherwise build the same module at the same time; the
    # build is atomic, so that would only cost time)
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        from elastocap.lamellae import _meniscus_aot

        _meniscus_aot.kernels()


def run_cli(*args, cwd=None, timeout=300, env=None):
    """Run ``python -m pipeline ARGS`` in a subprocess; return CompletedProcess."""
    e = dict(os.environ)
    e.pop("HYDRA_FULL_ERROR", None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=timeout, env=e)


@pytest.fixture
def cli():
    return run_cli


#: A small solver-dependent scene loaded through the ELASTOCAP_SCENE_PATH plugin hook;
#: shared by the sweep and accuracy tests.
TOY_SCENE = '''
from dataclasses import dataclass
import numpy as np
import xarray as xr
from pipeline.errors import SolverFailure
from pipeline.runner import ExpBase
from pipeline.scenes import Scene


@dataclass(frozen=True)
class ToyExp(ExpBase):
    a: float = 1.0
    fail_above: float = 100.0


def run(ctx):
    from scipy.integrate import solve_ivp
    a = float(ctx.exp.a)
    if a > ctx.exp.fail_above:
        raise SolverFailure(f"rate a={a} above {ctx.exp.fail_above}")
    t = np.linspace(0.0, 2.0, 9)
    sol = solve_ivp(lambda t, y: -a * y, (0.0, 2.0), [1.0], t_eval=t, rtol=float(ctx.solver.rtol),
                    atol=float(ctx.solver.atol))
    return xr.Dataset({"y": ("time", sol.y[0], {"units": "1", "long_name": "solution"}),
                       "noise": ("k", ctx.rng.normal(size=8), {"units": "1", "long_name": "seeded noise"}),
                       "final": ((), sol.y[0, -1], {"units": "1", "long_name": "y at t = 2"})},
                      coords={"time": ("time", t, {"units": "1", "long_name": "time"})})


SCENE = Scene(name="toy", title="toy scene for tests", run=run, exp_schema=ToyExp, geometry_kind="any")
'''


def write_user_scene(tmp_path, monkeypatch, name: str, source: str):
    """Put scene ``name`` (module text ``source``) on ELASTOCAP_SCENE_PATH; return its directory."""
    d = tmp_path / "user_scenes"
    d.mkdir(exist_ok=True)
    (d / f"{name}.py").write_text(source)
    monkeypatch.setenv("ELASTOCAP_SCENE_PATH", str(d))
    return d


@pytest.fixture
def toy_scene(tmp_path, monkeypatch):
    return write_user_scene(tmp_path, monkeypatch, "toy", TOY_SCENE)


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    """An empty working directory, and the logging configuration restored afterwards (Hydra sets it)."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    root = logging.getLogger()
    saved = (list(root.handlers), root.level)
    yield work
    for h in list(root.handlers):
        if h not in saved[0]:
            root.removeHandler(h)
            h.close()
    root.setLevel(saved[1])
