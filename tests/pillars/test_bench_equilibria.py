"""Smoke test of benchmarks/bench_pillars_equilibria.py's pure helpers (no interface solve)."""

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_pillars_equilibria as B  # noqa: E402

from elastocap.pillars.mesh import PillarArray, pillar_bases  # noqa: E402


def _model():
    a = PillarArray()
    return SimpleNamespace(array=a, bases=pillar_bases(a), settings=SimpleNamespace(repulsion_range=0.1))


def test_zeros_finds_the_crossing_and_its_stability():
    rows = [dict(s=s, F=f) for s, f in ((0.3, 0.02), (0.35, 0.01), (0.4, -0.01))]
    (z, slope, stable), = B.zeros(rows)
    assert np.isclose(z, 0.375) and np.isclose(slope, -0.4) and stable
    assert B.zeros([dict(s=0.0, F=1.0), dict(s=1.0, F=float("nan"))]) == []


def test_reaction_sign_pushes_apart_only_when_the_pair_is_pressed_together():
    m = _model()
    u = B.diag(m)
    s = (1 - 2 * m.array.tip_radius - 0.015) / 2  # x-pairs at the contact range
    X = np.stack([np.sign(u[:, 0]) * s, np.sign(u[:, 1]) * 0.2], axis=1)
    press = np.stack([np.sign(u[:, 0]) * 0.003, np.zeros(4)], axis=1)  # each x-pair pulled together
    pairs, lam, gaps, rest = B.reaction(m, X, press)
    assert len(pairs) == 2 and np.allclose(gaps, 0.015) and np.all(lam > 0) and np.abs(rest).max() < 1e-12
    _, lam2, _, _ = B.reaction(m, X, -press)  # pulled apart: a contact cannot hold it
    assert np.all(lam2 < 0)
