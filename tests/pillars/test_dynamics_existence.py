"""The dynamics' existence check at clustered tips (issue 13: the ros2 6x6 crawled at tip 10
because the check was inconclusive there) and a run that stops where the surface ceases to exist.
Small arrays, coarse meshes (docs/pillars-dynamics.md, "A conclusive existence check")."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, integrate
from elastocap.pillars.interface import PRESETS, PillarArray
from elastocap.pillars.interface_existence import existence_limit
from elastocap.pillars.mesh import pillar_bases
from elastocap.pillars.stability import elastic_forces_and_heights

logging.getLogger("skfem").setLevel(logging.WARNING)

B = 0.08925  # paper: EI/(L^2 sigma D)
K_B = 3 * B / 2.25
COARSE = replace(PRESETS["fast"], mesh_size=0.5)


@pytest.fixture(scope="module")
def clustered():
    """A 2x2 whose tip 0 leans 0.35 D towards the block centre, the others 0.05 D: the surface
    is steep at V_flat already (as at tip 10 of the 6x6), its limit near V/V_flat 0.931."""
    a = PillarArray(2, 2)
    d = np.array([1.0, 1.0]) - pillar_bases(a)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    X = d * np.array([0.35, 0.05, 0.05, 0.05])[:, None]
    _, h = elastic_forces_and_heights(a, X, B)
    return a, X, h


@pytest.fixture(scope="module")
def start_limit(clustered):
    """existence_limit's lower limit at the clustered start, on the dynamics' retry settings."""
    a, X, h = clustered
    m = TipDynamics(a, B, K_B, COARSE, DynamicsSettings(), VolumePath(0.95, 0.95))
    return existence_limit(a, X, h, m.retry_interface, sides=("lower",))["lower"]


def test_existence_is_decided_by_the_limit_not_by_the_last_volume_the_solver_reached(clustered, start_limit):
    """Between the existence limit V* and the volume where the surface meets the solver's
    contact-sine cap (V* + reach) the pinned surface exists, but no solve with the physical
    checks converges there.  The check says so (it located V* below the volume, the root of the
    angle gap, with an error from two mesh levels); the former check compared the volume with
    the last volume solved below the cap and called the surface gone (exists False).  The
    limit agrees with existence_limit's (another mesh family) within the error estimate."""
    a, X, h = clustered
    m = TipDynamics(a, B, K_B, COARSE, DynamicsSettings(), VolumePath(0.95, 0.95))
    ref = start_limit
    assert ref["reason"] == "vertical"
    v = ref["last_admissible"] - 2e-4  # below the last volume solved under the cap
    vd = m.existence(X, h, v)
    assert vd["reason"] == "vertical" and vd["exists"] is True
    assert vd["limit"] < v < vd["limit"] + vd["reach"]
    assert v < vd["last_admissible"]
    lev = vd["levels"]
    assert len(lev) == 2 and lev[1]["dofs"] > 2 * lev[0]["dofs"]
    assert vd["error"] >= abs(lev[1]["limit"] - lev[0]["limit"]) > 0.0
    assert vd["error"] < 1e-3  # the accuracy claimed for existence limits (issue #18)
    assert abs(vd["limit"] - ref["volume_fraction"]) <= vd["error"]


def test_a_run_through_the_limit_of_clustered_tips_stops_depinned_and_names_them(clustered, start_limit):
    """Tips held where they are (drag 1e4 times the paper's) and evaporation through their
    existence limit: the run ends depinned at the volume where the surface ceases to exist --
    within the margin above the limit the check located at the tips reached -- naming the
    tips whose contact line turns vertical (tips 1 and 2, mirror images about the diagonal
    through the displaced tip 0), the volume and the limit."""
    a, X, _ = clustered
    m = TipDynamics(a, B, 1e4 * K_B, COARSE, DynamicsSettings(t_max=10.0, atol=3e-3, depin_dt=0.05, dt_max=0.5),
                    VolumePath(0.934, 0.90, 0.01))
    r = integrate(m, X)
    assert r.stop_reason == "depinned", r.message
    vd = r.existence_verdicts[-1]
    assert vd["reason"] == "vertical" and len(vd["levels"]) == 2
    margin = max(m.settings.depin_margin, vd["error"] + vd["reach"])
    assert vd["limit"] - vd["error"] <= r.failed_volume < vd["limit"] + margin
    # the limit at the start's tips (they hardly move), as existence_limit locates it there
    assert abs(vd["limit"] - start_limit["volume_fraction"]) < 1e-3
    assert set(r.failed_tips.tolist()) == {1, 2}
    assert int(vd["tip"]) in (1, 2)
    for s in (f"V/V_flat = {r.failed_volume:.4f}", f"{vd['limit']:.4f}", "tip(s) 1, 2",
              f"turns vertical at the edge of tip {vd['tip']}"):
        assert s in r.message
