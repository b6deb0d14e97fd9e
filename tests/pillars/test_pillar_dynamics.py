"""Tip dynamics (Eq. 2ddynamics) and cluster detection of pillar arrays: small arrays, coarse meshes."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from elastocap.errors import NoPinnedSurfaceError
from elastocap.pillars.clusters import (cluster_history, cluster_ids, fourfold_shapes,
                                        join_times, ring_index)
from elastocap.pillars.dynamics import (DynamicsSettings, TipDynamics, VolumePath, gaps, initial_tips,
                                        integrate, repulsion_forces)
from elastocap.pillars.interface import PRESETS, PillarArray, solve_interface
from elastocap.pillars.mesh import pillar_bases

logging.getLogger("skfem").setLevel(logging.WARNING)

B = 0.08925  # paper: EI/(L^2 sigma D)
ELL = 2.25
K_B = 3 * B / ELL
COARSE = replace(PRESETS["fast"], mesh_size=0.5)


def _model(array, path, **kw):
    return TipDynamics(array, B, K_B, COARSE, DynamicsSettings(**kw), path)


def _towards_centre(array, frac):
    """Every tip of a 2x2 block displaced ``frac`` D towards the block centre."""
    b = pillar_bases(array)
    d = np.array([array.nx / 2.0, array.ny / 2.0]) - b
    return frac * d / np.linalg.norm(d, axis=1, keepdims=True)


def test_symmetric_pair_attracts():
    """Derived sign c dX/dt = F_sigma - F_b: below V_flat two tips leaning together are pulled
    further together (the paper's printed '+F_sigma' would push them apart)."""
    a = PillarArray(2, 1)
    X = np.array([[0.05, 0.0], [-0.05, 0.0]])
    ev = _model(a, VolumePath(0.96, 0.96))(0.0, X)
    assert ev.rate[0, 0] > 0 and ev.rate[1, 0] < 0  # towards each other
    assert abs(ev.rate[0, 0] + ev.rate[1, 0]) < 1e-6 * abs(ev.rate[0, 0])  # mirror symmetric
    # the capillary pull exceeds the elastic resistance here (unstable below the critical volume)
    assert ev.F_sigma[0, 0] > ev.F_b[0, 0] > 0


def test_capillary_force_is_minus_area_gradient():
    """Energy route: at fixed V the pull equals -dA/dX (so the flow is a gradient flow)."""
    a = PillarArray(2, 1)
    X = np.array([[0.05, 0.02], [-0.03, 0.0]])
    h = np.full(2, ELL)
    V = 0.96 * a.pillar_length * a.domain_area
    s = replace(PRESETS["default"], mesh_size=0.3)
    from elastocap.pillars.mesh import make_mesh, moved_mesh

    m0 = make_mesh(a, X, s)
    base = solve_interface(a, X, h, V, s, mesh=m0)
    d = 1e-4
    A = []
    for sgn in (1, -1):
        D = np.zeros((2, 2))
        D[0, 0] = sgn * d
        sol = solve_interface(a, X + D, h, V, s, mesh=moved_mesh(m0, a, pillar_bases(a) + X, D), initial=base)
        A.append(sol.area)
    dA = (A[0] - A[1]) / (2 * d)
    assert base.forces[0, 0] == pytest.approx(-dA, rel=1e-4)


def test_elastic_resistance_and_drag_scale():
    """Small deflections: F_b = k_b X (Appendix D spring), so a vertical pillar relaxes at rate 1/tau_m."""
    a = PillarArray(1, 1)
    m = _model(a, VolumePath(1.0, 1.0))
    X = np.array([[1e-3, -2e-3]])
    F_b, h = m.elastic_forces(X)
    assert F_b == pytest.approx(K_B * X, rel=1e-5)
    assert h[0] == pytest.approx(ELL * (1 - 0.6 * np.sum((X / ELL) ** 2)), rel=1e-12)


@hsettings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-0.45, 0.45), min_size=8, max_size=8))
def test_repulsion_is_pairwise_and_short_ranged(v):
    a = PillarArray(2, 2)
    X = np.asarray(v).reshape(4, 2)
    c = pillar_bases(a) + X
    tip_gap, wall_gap = gaps(a, c)
    if np.min(tip_gap) <= 1e-3 or np.min(wall_gap) <= 1e-3:
        return
    g0 = 0.1 * 2 * a.tip_radius
    F, k = repulsion_forces(a, c, g0, 0.05)
    far = (tip_gap >= g0) & (wall_gap >= g0)
    assert np.all(F[far] == 0.0)
    if np.all(wall_gap >= g0):
        assert np.allclose(F.sum(axis=0), 0.0, atol=1e-12)  # action = reaction


def test_repulsion_pushes_apart_and_diverges():
    a = PillarArray(2, 1)
    rho = a.tip_radius
    g0 = 0.2 * rho
    f = []
    for g in (0.9 * g0, 0.5 * g0, 0.01 * g0):
        x = 0.5 - rho - g / 2
        c = pillar_bases(a) + np.array([[x, 0.0], [-x, 0.0]])
        F, _ = repulsion_forces(a, c, g0, 0.05)
        assert F[0, 0] < 0 < F[1, 0]
        f.append(-F[0, 0])
    assert f[1] == pytest.approx(0.05)  # the strength is the force at half the range
    assert f[0] < f[1] < f[2] and f[2] > 1e3 * f[1]


def test_tips_never_interpenetrate_whatever_the_step():
    """A huge artificial attraction (negative elastic stiffness) drives two tips together; the
    integrator must never accept a state with a gap below the repulsion floor."""
    a = PillarArray(2, 1)
    huge = 50.0

    def attract(X):
        return -huge * X, np.full(len(X), ELL)

    m = TipDynamics(a, B, K_B, COARSE, DynamicsSettings(dt_initial=1.0, dt_max=2.0, t_max=0.5, atol=5e-2, dt_min=1e-3),
                    VolumePath(0.97, 0.97), elastic=attract)
    r = integrate(m, np.array([[0.05, 0.0], [-0.05, 0.0]]))
    floor = 0.2 * 0.1 * 2 * a.tip_radius
    min_gap = min(gaps(a, pillar_bases(a) + X)[0].min() for X in r.X)
    assert min_gap > floor
    assert r.rejected > 0  # the floor was actually hit by trial steps


def test_initial_tips_lean_inwards_and_are_seeded():
    a = PillarArray(4, 3)
    X1 = initial_tips(a, 0.02, 0.01, np.random.default_rng(3))
    X2 = initial_tips(a, 0.02, 0.01, np.random.default_rng(3))
    assert np.array_equal(X1, X2)
    b = pillar_bases(a)
    centre = np.array([2.0, 1.5])
    ring = ring_index(a)
    assert np.all(np.einsum("ij,ij->i", X1[ring == 0], centre - b[ring == 0]) > 0)  # boundary leans inwards
    assert np.all(np.abs(X1[ring > 0]) <= 0.01)
    assert np.any(X1[ring > 0] != 0)


def test_no_pinned_surface_at_the_start_is_an_error():
    a = PillarArray(2, 2)
    with pytest.raises(NoPinnedSurfaceError, match="initial state"):
        integrate(_model(a, VolumePath(0.85, 0.85)), np.zeros((4, 2)))


def test_fast_evaporation_depins_and_names_the_volume():
    """Evaporating fast (tau_e ~ 100 tau_m) from a nearly vertical 2x2: the array has no time to
    collapse before the vertical surface ceases to exist, and the run says where."""
    a = PillarArray(2, 2)
    r = integrate(_model(a, VolumePath(0.945, 0.90, 0.02), t_max=50.0, atol=3e-3, depin_dt=0.05),
                  _towards_centre(a, 1e-3))
    assert r.stop_reason == "depinned"
    assert 0.92 < r.failed_volume < 0.945
    assert f"{r.failed_volume:.4f}" in r.message and "tip(s)" in r.message
    assert r.failed_tips.size >= 1
    # the verdict is the existence check's (physical criterion), not a failed Newton solve
    vd = r.existence_verdicts[-1]
    assert vd["reason"] == "vertical" and "turns vertical" in r.message and f"{vd['limit']:.4f}" in r.message
    assert vd["limit"] < r.failed_volume < vd["limit"] + 2e-3 or vd["exists"] is False
    # the vertical 2x2's limit on this coarse dynamics mesh is the converged one (errata I4) to the
    # 1e-3 the reference data claim for an existence limit (issue #18); measured: 5.9e-4 off
    import yaml
    from pathlib import Path
    ref = yaml.safe_load((Path(__file__).resolve().parents[2] / "data" / "reference" / "pillars.yaml")
                         .read_text())["existence_limit_vertical_lower"]["computed"]
    assert abs(vd["limit"] - ref) < 1e-3


def test_warm_start_failure_is_not_depinning():
    """A warm-started Newton solve capped at one iteration (a warm start needs 2-3) fails at every
    evaluation, at a volume where a pinned surface exists: each failure is retried (continuation
    from the accepted surface, then a cold start) and the run carries on -- it used to end
    ``depinned``.  The tips move as in the uncapped run (the retries solve on rebuilt meshes,
    the warm path on moved ones: on this 0.5-D test mesh the forces differ by up to ~20 %)."""
    a = PillarArray(2, 2)
    X0 = _towards_centre(a, 0.02)
    kw = dict(t_max=0.25, atol=3e-3, dt_initial=0.05)
    r = integrate(_model(a, VolumePath(0.95, 0.95), solve_newton_iter=1, solve_halvings=0, **kw), X0)
    assert r.stop_reason == "time_limit", r.message
    st = r.interface_stats
    assert st["retries"] >= r.evaluations - 1 >= 3  # every warm solve but the first failed
    assert st["unrescued"] == 0 and st["existence_checks"] == 0 and r.rejected == 0
    assert st["rescued_continuation"] + st["rescued_cold"] + st["rescued_steep_layers"] == st["retries"]
    ref = integrate(_model(a, VolumePath(0.95, 0.95), **kw), X0)
    assert ref.interface_stats["retries"] == 0
    move, move_ref = r.X[-1] - X0, ref.X[-1] - X0
    inward = -(pillar_bases(a) - np.array([1.0, 1.0]))
    assert np.all(np.einsum("ij,ij->i", move, inward) > 0)  # pulled towards the centre, as in the reference
    np.testing.assert_allclose(np.linalg.norm(move, axis=1), np.linalg.norm(move_ref, axis=1), rtol=0.3)


def test_2x2_forms_one_fourfold_bundle_that_stops_short_of_contact():
    """Fig. 6c at a volume where the model holds: fixed V/V_flat = 0.95 (below the critical 0.966);
    the four tips form one cluster and reach a steady state; with the paper's parameters the
    elastic force wins before contact, so the tips stop outside the repulsion range."""
    a = PillarArray(2, 2)
    X0 = _towards_centre(a, 0.02) + np.array([[1e-3, 0], [0, 0], [0, -1e-3], [0, 0]])
    r = integrate(_model(a, VolumePath(0.95, 0.95), t_max=150.0, steady_speed=1e-3, atol=3e-3), X0)
    assert r.stop_reason == "steady", r.message
    h = cluster_history(a, r.X)
    assert np.all(h["ids"][-1] == 0) and h["largest"][-1] == 4
    assert np.all(h["ids"][0] == -1)  # not a cluster at the start: detection follows the motion
    g0 = 0.1 * 2 * a.tip_radius
    assert np.nanmin(h["gap"][-1]) > g0
    assert np.all(r.F_rep[-1] == 0)
    assert np.all(np.abs(r.X[-1]) > 0.1)  # far beyond the perturbation


def test_clusters_do_not_need_contact_nor_depend_on_the_perturbation():
    a = PillarArray(4, 4)
    from pipeline.scenes.pillars_interface import arrangement

    full = arrangement("fourfold_cluster", 4, 4, a.tip_radius, 0.1, 1.0)
    for frac in (0.5, 0.8, 1.0):  # 0.5: tips far from contact
        ids = cluster_ids(a, frac * full)
        assert np.unique(ids).size == 4 and np.all(ids >= 0)
    assert np.all(cluster_ids(a, 0.1 * full) == -1)
    # tiny random noise on top changes nothing
    rng = np.random.default_rng(0)
    assert np.array_equal(cluster_ids(a, 0.8 * full), cluster_ids(a, 0.8 * full + 1e-3 * rng.uniform(-1, 1, full.shape)))
    # dimers are clusters of two
    dim = arrangement("dimers_x", 4, 4, a.tip_radius, 0.1, 1.0)
    h = cluster_history(a, dim[None])
    assert h["counts"][0, 1] == 8 and h["largest"][0] == 2


def test_rhombus_and_square():
    a = PillarArray(2, 2)
    from pipeline.scenes.pillars_interface import arrangement

    sq = arrangement("fourfold_cluster", 2, 2, a.tip_radius, 0.1, 1.0)
    ids = cluster_ids(a, sq)
    assert fourfold_shapes(a, sq, ids)[0]["shape"] == "square"
    rh = sq.copy()
    rh[[0, 3], :] *= 1.0  # the 0-3 diagonal keeps its length
    rh[[1, 2], :] *= 0.75  # the other diagonal gets longer
    s = fourfold_shapes(a, rh, cluster_ids(a, rh))[0]
    assert s["shape"] == "rhombus" and s["angle"] < 75.0


def test_join_times():
    ids = np.array([[-1, -1], [0, -1], [-1, -1], [0, 0]])
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert np.array_equal(join_times(t, ids), [3.0, 3.0])
    assert np.isnan(join_times(t, np.array([[0, 0], [-1, 0]]))[0])


def test_wall_limit_returns_the_state_reached():
    a = PillarArray(2, 1)
    r = integrate(_model(a, VolumePath(0.97, 0.97), wall_limit=0.0), np.array([[0.01, 0.0], [-0.01, 0.0]]))
    assert r.stop_reason == "wall_limit" and r.t.size == 1 and "wall-time" in r.message


def test_two_dimers_side_by_side_are_not_a_square():
    a = PillarArray(2, 2)
    from pipeline.scenes.pillars_interface import arrangement

    X = arrangement("dimers_x", 2, 2, a.tip_radius, 0.1, 1.0)
    X[:, 1] = 0.15 * np.array([1, 1, -1, -1])  # the two dimers lean together a little
    ids = cluster_ids(a, X)
    assert np.all(ids == 0)
    assert fourfold_shapes(a, X, ids)[0]["shape"] == "irregular"


# ----------------------------------------------------------------------------------------------
# time stepping on a linear stand-in for the right-hand side (no interface solves)
# ----------------------------------------------------------------------------------------------
class _LinearModel:
    """``dX/dt = A (X - X*)`` with a stiff symmetric negative definite A coupling two tips: the
    integrator's interface (``model(t, X)`` returning an evaluation) without the interface."""

    def __init__(self, settings):
        from types import SimpleNamespace

        self.array = PillarArray(2, 1)
        self.settings = settings
        self.volume = VolumePath(0.97, 0.97)
        self.k_b = K_B
        rng = np.random.default_rng(4)
        Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        self.A = Q @ np.diag([-0.3, -1.0, -8.0, -40.0]) @ Q.T
        self.Xs = np.array([[0.1, -0.05], [-0.08, 0.02]])
        self.last = None
        self.evaluations = self.remeshes = self.newton_iterations = 0
        self._sol = SimpleNamespace(pressure=0.0, contact_sine=0.0, pull_fraction=0.0,
                                    tip_contact_sine=np.zeros(2))

    def exact(self, t, X0):
        from scipy.linalg import expm

        return self.Xs + (expm(self.A * t) @ (X0 - self.Xs).reshape(-1)).reshape(-1, 2)

    def __call__(self, t, X):
        from elastocap.pillars.dynamics import _Eval

        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        rate = (self.A @ (X - self.Xs).reshape(-1)).reshape(-1, 2)
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), rate, z, z, z, np.full(2, ELL), 0.97, self._sol, 0.0)


@pytest.mark.parametrize("method, order", [("bs3", 3.0), ("ros2", 2.0)])
def test_time_stepping_converges_at_its_order(method, order):
    """Fixed steps (tolerance out of the way): the error at t = 1 falls as dt^order."""
    X0 = np.zeros((2, 2))
    errs = []
    for h in (0.02, 0.01, 0.005):
        st = DynamicsSettings(method=method, dt_initial=h, dt_max=h, dt_min=1e-9, atol=1e9, t_max=1.0,
                              steady_speed=1e-300, stability_factor=1e9)
        m = _LinearModel(st)
        r = integrate(m, X0)
        assert r.t[-1] == pytest.approx(1.0)
        errs.append(np.max(np.abs(r.X[-1] - m.exact(1.0, X0))))
    p = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((p > order - 0.3) & (p < order + 0.4)), (errs, p)


def test_ros2_takes_steps_beyond_the_explicit_stability_limit():
    """Stiff decay to a steady state: ROS2 (L-stable) reaches it with far fewer right-hand side
    evaluations than BS3, whose step is capped near 2/lambda_max = 0.05; both land on X*."""
    res = {}
    for method in ("bs3", "ros2"):
        st = DynamicsSettings(method=method, atol=1e-4, dt_max=50.0, t_max=200.0, steady_speed=1e-6)
        m = _LinearModel(st)
        r = integrate(m, np.zeros((2, 2)))
        assert r.stop_reason == "steady", r.message
        assert np.max(np.abs(r.X[-1] - m.Xs)) < 1e-4
        res[method] = r.evaluations
    assert res["ros2"] < 0.25 * res["bs3"], res


@given(st.integers(1, 12), st.integers(1, 12))
@hsettings(max_examples=25, deadline=None)
def test_jacobian_colours_separate_neighbourhoods(nx, ny):
    """Two tips of one colour are never both neighbours of a third: each coloured column of the
    finite-difference Jacobian is attributed unambiguously."""
    from elastocap.pillars.dynamics import jacobian_colours

    colour, near = jacobian_colours(PillarArray(nx, ny))
    assert colour.max() < 9
    for c in np.unique(colour):
        assert np.all(near[:, colour == c].sum(axis=1) <= 1)
