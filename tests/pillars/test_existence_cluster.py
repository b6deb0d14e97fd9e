"""The fourfold cluster's existence limit (issue 13 section 4; errata I4, generated block
``existence_fourfold`` of docs/errata/pillars-interface.md by benchmarks/existence_cluster.py)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _block():
    text = (ROOT / "docs" / "errata" / "pillars-interface.md").read_text()
    block = text.split("<!-- BEGIN GENERATED: existence_fourfold -->")[1].split("<!-- END GENERATED")[0]
    # | f | design | dofs | lower | its error | last solved | tip | pull | upper | its error | CPU |
    rows = [(float(m[1]), float(m[2]), float(m[3]), float(m[4]), float(m[5]))
            for m in re.finditer(r"^\| ([0-9.]+) \| ([0-9.]+) \| [0-9]+ \| ([0-9.]+) \| ([0-9.e+-]+) \| "
                                 r"[^|]+\| [^|]+\| [^|]+\| ([0-9.]+) \|", block, re.M)]
    ext = {m[1].lower(): (float(m[2]), float(m[3])) for m in re.finditer(
        r"(Lower|Upper) limit (?:extrapolated to zero mesh size|at the finest level): \*\*([0-9.]+) \+- ([0-9.e+-]+)\*\*", block)}
    return rows, ext


def test_generated_fourfold_levels_are_one_family_located_by_the_physical_criterion():
    """The generated study: at least three levels, all on the same design of the fallback
    ladder, and the cluster holds a pinned surface far below the vertical array's limit.  With
    the tip layers graded by the local room (elastocap.pillars.mesh.layer_caps) the levels
    agree: every level within 2e-4 of the finest and the levels f >= 1.5 within 1e-4 of it
    (measured 1.0e-4 and 5e-5; with the former uniform layer capped by the narrow gap the
    limit drifted by 3e-3 from f = 1 to f = 4 and had not settled).  A bold value, if the
    block claims one, must lie within its error of the finest level and within the 1e-3
    claimed for existence limits."""
    rows, ext = _block()
    assert len(rows) >= 3 and rows[0][0] == 1.0
    f, design, lo, lo_err, hi = np.array(rows).T
    from elastocap.pillars.interface_existence import FALLBACK_DESIGNS

    assert design[0] in FALLBACK_DESIGNS and np.all(design == design[0])
    assert np.all(np.abs(lo - lo[-1]) <= 2e-4)
    assert np.all(np.abs(lo[1:] - lo[-1]) <= 1e-4)
    assert lo[-1] < 0.93  # vertical array: 0.9343 (errata I4)
    if "lower" in ext:
        value, err = ext["lower"]
        assert abs(value - lo[-1]) <= err and err < 1e-3


def test_fourfold_cluster_lower_limit_reproduces_the_generated_coarsest_level():
    """The f = 1 lower limit recomputed: the physical criterion (the angle gap's root on the
    fallback's fixed mesh), not the last volume solved; the pull fraction stays below 1."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from existence_cluster import cluster_state

    from elastocap.pillars.interface import PRESETS, existence_limit

    rows, _ = _block()
    a, X, h = cluster_state()
    r = existence_limit(a, X, h, PRESETS["default"], sides=("lower",))["lower"]
    assert r["reason"] == "vertical"
    assert r["design_sine"] == rows[0][1]
    assert r["volume_fraction"] == pytest.approx(rows[0][2], abs=1e-5)
    assert r["volume_fraction"] < r["last_admissible"]
    assert r["pull_fraction"] < 0.6  # the tips carry half the pull: the local criterion binds
    v, g = np.array(r["fit"]["volume_fraction"]), np.array(r["fit"]["angle_gap"])
    w = (g <= 0.2) & (g >= np.arccos(r["design_sine"]))
    slope = np.diff(g[w]) / np.diff(v[w])
    assert w.sum() >= 5 and np.all(slope > 0) and slope.max() / slope.min() < 1.4


def test_generated_fourfold_limits_obey_the_mirror_symmetry_on_every_level():
    """Every tip at the same height h: S -> 2h - S maps a pinned surface onto a pinned surface
    (p -> -p), so with V = int S dA + pi rho^2 sum (h_i - ell) (2DliquidVol) the two limits,
    located separately, add up to 2 V_h / V_flat, V_h = h nx ny - N pi rho^2 ell (the flat
    surface at the tips).  An independent check of both searches on each level."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from existence_cluster import cluster_state

    from elastocap.pillars.interface import flat_volume

    a, X, h = cluster_state()
    assert np.ptp(h) == 0.0
    n = a.n_pillars
    v_h = h[0] * a.nx * a.ny - n * np.pi * a.tip_radius ** 2 * a.pillar_length
    target = 2.0 * v_h / flat_volume(a)
    rows, _ = _block()
    for f, _, lo, lo_err, hi in rows:
        # measured to 5e-6: the two fits mirror each other, their errors cancel in the sum
        assert lo + hi == pytest.approx(target, abs=2e-5)
