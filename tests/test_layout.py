"""The layout rules of the physics core (README, "Where the code lives").

* ``elastocap.lamellae`` and ``elastocap.pillars`` never import each other;
* ``elastocap`` imports no I/O, configuration or plotting library (those live in ``pipeline``);
* every public name a subpackage's ``__init__`` lists resolves to an object of that name.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "elastocap"
FORBIDDEN_IN_CORE = ("pipeline", "hydra", "omegaconf", "pint", "xarray", "netCDF4", "matplotlib",
                     "dask", "distributed", "tqdm", "yaml")


def imported_modules(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{alias.name}" for alias in node.names)
    return out


def core_files(sub: str | None = None):
    return sorted((CORE / sub if sub else CORE).rglob("*.py"))


@pytest.mark.parametrize("sub, other", [("lamellae", "pillars"), ("pillars", "lamellae")])
def test_the_two_models_never_import_each_other(sub, other):
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in imported_modules(p)
                                                  if m.startswith(f"elastocap.{other}"))
                 for p in core_files(sub)}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_the_core_imports_no_io_configuration_or_plotting():
    bad = {}
    for p in core_files():
        mods = {m.split(".")[0] for m in imported_modules(p)}
        hit = sorted(mods & set(FORBIDDEN_IN_CORE))
        if hit:
            bad[str(p.relative_to(ROOT))] = hit
    assert bad == {}


@pytest.mark.parametrize("sub", ["lamellae", "pillars"])
def test_public_names_resolve(sub):
    pkg = importlib.import_module(f"elastocap.{sub}")
    assert pkg.__all__, "the subpackage lists its public names"
    for name in pkg.__all__:
        assert getattr(pkg, name).__name__ == name


@pytest.mark.parametrize("sub, other", [("lamellae", "pillars"), ("pillars", "lamellae")])
def test_importing_one_model_loads_nothing_of_the_other(sub, other):
    code = (f"import sys, elastocap.{sub} as p\n"
            f"[getattr(p, n) for n in p.__all__]\n"
            f"print(sorted(m for m in sys.modules if m.startswith('elastocap.{other}')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
