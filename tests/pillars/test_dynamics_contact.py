"""Hard contact of the tips (DynamicsSettings.contact = "constraint"): the projected velocities
of :func:`elastocap.pillars.dynamics.project_contacts` and the integrator that uses them.
No interface solves: stand-in right-hand sides."""

from __future__ import annotations

import math

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from elastocap.pillars.dynamics import (DynamicsSettings, VolumePath, _Eval, free_subspace, gaps, integrate,
                                        project_contacts)
from elastocap.pillars.mesh import PillarArray, pillar_bases

K_B = 3 * 0.08925 / 2.25


def _cluster(a, s, noise, rng):
    """Tips of a 2x2 displaced ``s`` D towards the centre, plus noise."""
    b = pillar_bases(a)
    d = np.array([a.nx / 2.0, a.ny / 2.0]) - b
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return b + s * d + rng.normal(0.0, noise, b.shape), d


@hsettings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), dt=st.floats(1e-3, 5.0), s=st.floats(0.35, 0.43),
       push=st.floats(0.0, 5.0))
def test_projected_step_keeps_every_gap_and_is_a_projection(seed, dt, s, push):
    """Whatever the step: the straight move c + dt v keeps every tip-tip and tip-wall-image gap at
    or above g_c; v is the projection (idempotent, KKT: v - v_free = A^T lambda, lambda >= 0, so
    it never speeds a tip up: |v| <= |v_free|); a free velocity that violates nothing is kept."""
    a = PillarArray(2, 2)
    rng = np.random.default_rng(seed)
    g_c = 0.1 * 2 * a.tip_radius
    c, d = _cluster(a, s, 0.004, rng)
    tg, wg = gaps(a, c)
    if min(tg.min(), wg.min()) < g_c:
        return  # a start inside the contact range is not a state the integrator produces
    vf = rng.normal(0.0, 1.0, c.shape) + push * d
    v, n_act = project_contacts(a, c, vf, dt, g_c)
    tg2, wg2 = gaps(a, c + dt * v)
    # project_contacts accepts a constraint a.v >= b to 1e-12 (1 + |b|), b = (g_c - g)/dt, so a
    # moved gap may fall short of g_c by 1e-12 (dt + |g_c - g|) <= 1e-12 (dt + 1): a 1e-12
    # absolute window failed at dt = 4.5 (seed 287, s 0.35, push 4.75: short by 1.04e-12)
    tol = 2e-12 * (1.0 + dt)
    assert min(tg2.min(), wg2.min()) >= g_c - tol
    # the segment in between too (the gap along a straight relative move is convex in s)
    for f in (0.25, 0.5, 0.75):
        tg3, wg3 = gaps(a, c + f * dt * v)
        assert min(tg3.min(), wg3.min()) >= g_c - tol
    assert np.linalg.norm(v) <= np.linalg.norm(vf) * (1 + 1e-12)
    v2, _ = project_contacts(a, c, v, dt, g_c)
    np.testing.assert_allclose(v2, v, atol=1e-10)
    # the free move violates nothing -> v is v_free, no active constraint
    tgf, wgf = gaps(a, c + dt * vf)
    if min(tgf.min(), wgf.min()) > g_c + 1e-9 and n_act == 0:
        np.testing.assert_array_equal(v, vf)


def test_projection_of_a_head_on_pair_holds_it_and_lets_it_slide():
    """Two tips at contact pushed straight together stop; a tangential push is kept whole
    (frictionless contact), the normal part removed symmetrically."""
    a = PillarArray(2, 1)
    g_c = 0.1 * 2 * a.tip_radius
    b = pillar_bases(a)
    half = a.tip_radius + g_c / 2
    c = np.array([[1.0 - half, 0.5], [1.0 + half, 0.5]])
    vf = np.array([[1.0, 0.3], [-2.0, -0.1]])
    v, n = project_contacts(a, c, vf, 0.1, g_c)
    assert n == 1
    np.testing.assert_allclose(v, [[-0.5, 0.3], [-0.5, -0.1]], atol=1e-12)  # mean normal speed, tangents kept
    assert b.shape == c.shape


class _Attract:
    """``k_b dX/dt = K (T - X)``: every tip pulled towards the centre of the array (a stand-in for a
    capillary attraction strong enough to drive the tips through each other), no interface."""

    def __init__(self, settings, array, K=2.0):
        self.array, self.settings, self.k_b = array, settings, K_B
        self.volume = VolumePath(0.97, 0.97)
        b = pillar_bases(array)
        self.T = np.array([array.nx / 2.0, array.ny / 2.0]) - b
        self.K = K
        self.last = None
        self.evaluations = self.remeshes = self.newton_iterations = 0
        self.stages = []
        self._sol = SimpleNamespace(pressure=0.0, contact_sine=0.0, pull_fraction=0.0,
                                    tip_contact_sine=np.zeros(array.n_pillars))

    def __call__(self, t, X):
        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        self.stages.append(X.copy())
        F = self.K * (self.T - X)
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), F / self.k_b, F, z, z, np.full(len(X), 2.25), 0.97, self._sol, 0.0)


@pytest.mark.parametrize("nx, ny", [(2, 1), (2, 2)])
def test_hard_contact_tips_never_interpenetrate_and_come_to_rest_at_the_range(nx, ny):
    """Large steps (dt_max 2 tau_m against a relaxation time k_b/K ~ 0.06): no stage and no
    accepted state has a gap below g_c, the run ends steady with the tips held at g_c, and the
    archived F_rep is the contact reaction that balances the pull (c dX/dt = F_sigma - F_b + F_rep)."""
    a = PillarArray(nx, ny)
    g_c = 0.1 * 2 * a.tip_radius
    st_ = DynamicsSettings(dt_initial=1.0, dt_max=2.0, t_max=50.0, atol=1e-3, dt_min=1e-9,
                           steady_speed=1e-8, contact="constraint")
    m = _Attract(st_, a)
    r = integrate(m, np.zeros((a.n_pillars, 2)))
    b = pillar_bases(a)
    every = [min(gaps(a, b + X)[0].min(), gaps(a, b + X)[1].min()) for X in m.stages]
    assert min(every) >= g_c * (1 - 1e-9)
    assert r.stop_reason == "steady"
    assert gaps(a, b + r.X[-1])[0].min() == pytest.approx(g_c, rel=1e-9)
    net = r.F_sigma[-1] - r.F_b[-1] + r.F_rep[-1]
    assert np.max(np.abs(net)) < 1e-6 * np.max(np.abs(r.F_sigma[-1]))
    assert np.allclose(r.F_rep[-1].sum(axis=0), 0.0, atol=1e-9)  # internal reactions only
    assert r.rejected < len(r.t)  # the contact does not make the controller thrash


def test_contact_and_stability_memory_are_checked():
    with pytest.raises(ValueError):
        DynamicsSettings(contact="glue")
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError):
            DynamicsSettings(stability_memory=bad)
    assert DynamicsSettings(contact="constraint", method="ros2").method == "ros2"


class _CoarseFails(_Attract):
    """A stand-in whose 'coarse mesh' finds no surface once the tips are within 0.2 D of the
    centre; :meth:`refine` switches to the 'fine mesh', which always finds one."""

    def __init__(self, settings, array):
        super().__init__(settings, array)
        self.refinements = 0
        self.fine = False

    def refine(self, factor):
        assert 0 < factor < 1
        self.refinements += 1
        self.fine = True

    def __call__(self, t, X):
        from elastocap.pillars.dynamics import _Depinned

        X = np.asarray(X, float).reshape(-1, 2)
        if not self.fine and np.max(np.linalg.norm(self.T - X, axis=1)) < 0.2:
            raise _Depinned(0.97, "coarse mesh: no surface", X.copy(), np.full(len(X), 2.25))
        return super().__call__(t, X)


def test_a_failing_mesh_is_refined_before_anyone_calls_it_depinning():
    """With mesh_refinements = 1 the run refines once where the coarse 'mesh' fails and ends
    steady (the stand-in has no existence check: reaching it would raise); with 0 it does not
    refine and stops at the failure."""
    a = PillarArray(2, 2)
    st_ = DynamicsSettings(dt_initial=0.05, dt_max=2.0, t_max=50.0, atol=1e-3, dt_min=1e-9, depin_dt=1e-3,
                           steady_speed=1e-8, contact="constraint", mesh_refinements=1)
    m = _CoarseFails(st_, a)
    r = integrate(m, np.zeros((4, 2)))
    assert r.stop_reason == "steady" and r.mesh_refinements == 1
    assert "refined" in list(r.dt_limit)
    m0 = _CoarseFails(replace(st_, mesh_refinements=0), a)
    with pytest.raises(AttributeError):  # went on to the existence check, which the stand-in lacks
        integrate(m0, np.zeros((4, 2)))
    assert m0.refinements == 0


def test_refine_makes_the_next_solve_finer_and_cold():
    from elastocap.pillars.dynamics import TipDynamics
    from elastocap.pillars.interface import PRESETS

    a = PillarArray(2, 2)
    coarse = replace(PRESETS["fast"], mesh_size=0.5)
    m = TipDynamics(a, 0.08925, K_B, coarse, DynamicsSettings(), VolumePath(0.95, 0.95))
    b = pillar_bases(a)
    d = np.array([1.0, 1.0]) - b
    X = 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True) + np.array([[0.01, 0.0], [0, 0], [0, 0], [0, 0]])
    e1 = m(0.0, X)
    m.refine(0.6)
    assert m.last is None and m.anchor is None and m.interface.mesh_size == pytest.approx(0.3)
    e2 = m(0.0, X)
    assert e2.sol.mesh.t.shape[1] > e1.sol.mesh.t.shape[1]
    # same surface to the coarse mesh's accuracy (forces of order 1e-2 sigma D here)
    assert np.max(np.abs(e2.F_sigma - e1.F_sigma)) < 0.1 * np.max(np.abs(e1.F_sigma))


# ----------------------------------------------------------------------------------------------
# stiff modes of tips held in contact (issue 13: the hard-contact 4x4 crawled at V_end)
# ----------------------------------------------------------------------------------------------
@hsettings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), dt=st.floats(1e-2, 2.0))
def test_projection_is_non_expansive_so_the_secant_is_not_inflated_by_the_contact_set(seed, dt):
    """Two free velocities projected on the same step's contact set (the stages of one step):
    |P(a) - P(b)| <= |a - b| even where the active sets of a and b differ, so the secant stiffness
    estimate of the held velocities never exceeds that of the free ones."""
    a = PillarArray(2, 2)
    rng = np.random.default_rng(seed)
    g_c = 0.1 * 2 * a.tip_radius
    _, d = _cluster(a, 0.4, 0.0, rng)
    # put the four tips exactly at the contact range around the centre
    half = (a.tip_radius + g_c / 2) * math.sqrt(2.0)
    c = np.array([a.nx / 2.0, a.ny / 2.0]) - half * d
    va = 0.5 * d + rng.normal(0.0, 0.3, c.shape)
    vb = va + rng.normal(0.0, 0.3, c.shape)
    pa, _ = project_contacts(a, c, va, dt, g_c)
    pb, _ = project_contacts(a, c, vb, dt, g_c)
    assert np.linalg.norm(pa - pb) <= np.linalg.norm(va - vb) * (1 + 1e-9) + 1e-12


def test_free_subspace_removes_the_closing_normal_only():
    """Projector on the held velocities: symmetric, idempotent, zero on the closing normal of a
    pair at the range, identity on tangents; a pair pulled apart or not at the range is free."""
    a = PillarArray(2, 1)
    g_c = 0.1 * 2 * a.tip_radius
    half = a.tip_radius + g_c / 2
    c = np.array([[1.0 - half, 0.5], [1.0 + half, 0.5]])
    P = free_subspace(a, c, np.array([[1.0, 0.0], [-1.0, 0.0]]), g_c)
    np.testing.assert_allclose(P, P.T, atol=1e-14)
    np.testing.assert_allclose(P @ P, P, atol=1e-14)
    n = np.array([-1.0, 0.0, 1.0, 0.0]) / math.sqrt(2.0)  # rate of the gap
    np.testing.assert_allclose(P @ n, 0.0, atol=1e-14)
    for tang in (np.array([0.0, 1.0, 0.0, 0.0]), np.array([1.0, 0.0, 1.0, 0.0])):
        np.testing.assert_allclose(P @ tang, tang, atol=1e-14)
    np.testing.assert_array_equal(free_subspace(a, c, np.array([[-1.0, 0.0], [1.0, 0.0]]), g_c), np.eye(4))
    c2 = c + np.array([[-0.01, 0.0], [0.01, 0.0]])
    np.testing.assert_array_equal(free_subspace(a, c2, np.array([[1.0, 0.0], [-1.0, 0.0]]), g_c), np.eye(4))


class _StiffSlide:
    """Two tips each pulled by springs towards a target beyond the other (held at the range, on a
    horizontal line of centres): along x at rate 1, along y tip 0 at the stiff rate ``ls`` (as the
    clustered tips next to their existence limit, ~18 / tau_m on the 4x4), tip 1 at the slow rate
    ``lf`` (the slow approach), coupled one way.  One equilibrium: the pair at the range, both at
    y = 0.1."""

    def __init__(self, settings, array, ls=18.0, lf=0.3):
        self.array, self.settings, self.k_b = array, settings, K_B
        self.volume = VolumePath(0.97, 0.97)
        self.evaluations = self.remeshes = self.newton_iterations = 0
        self.ls, self.lf, self.last = ls, lf, None
        self.stages, self.probing = [], False
        self._sol = SimpleNamespace(pressure=0.0, contact_sine=0.0, pull_fraction=0.0,
                                    tip_contact_sine=np.zeros(2))

    def __call__(self, t, X):
        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        if not self.probing:  # the Jacobian's finite-difference probes are not states of the run
            self.stages.append(X.copy())
        r = np.zeros_like(X)
        r[:, 0] = np.array([0.45, -0.45]) - X[:, 0]
        r[0, 1] = -self.ls * (X[0, 1] - 0.1) + 0.2 * self.ls * (X[1, 1] - 0.1)
        r[1, 1] = -self.lf * (X[1, 1] - 0.1)
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), r, self.k_b * r, z, z, np.full(2, 2.25), 0.97, self._sol, 0.0)


def _stiff_run(**kw):
    a = PillarArray(2, 1)
    st_ = DynamicsSettings(dt_initial=0.05, dt_max=2.0, t_max=200.0, atol=3e-3, dt_min=1e-9,
                           steady_speed=1e-3, contact="constraint", **kw)
    m = _StiffSlide(st_, a)
    r = integrate(m, np.array([[0.0, 0.1], [0.0, -0.05]]))
    return a, m, r


def test_tips_held_in_contact_with_a_stiff_slide_reach_steady_in_few_linearly_implicit_steps(monkeypatch):
    """ros2 on the held dynamics (W = I - gamma dt P J P) is not capped by the stiff rate: it
    reaches steady in a fraction of bs3's steps (bs3: dt <~ 2/18 against a slow rate 0.3), with
    every stage and state at or outside the range and the pair held at the range (the Jacobian's
    probes, eps = jacobian_eps, may reach inside it: they are not states of the run)."""
    import elastocap.pillars.dynamics as dyn

    fd = dyn.fd_jacobian

    def probing(model, *args):
        model.probing = True
        try:
            return fd(model, *args)
        finally:
            model.probing = False

    monkeypatch.setattr(dyn, "fd_jacobian", probing)
    a, m, r = _stiff_run(method="ros2")
    _, mb, rb = _stiff_run(method="bs3")
    assert r.stop_reason == "steady" and rb.stop_reason == "steady"
    assert len(r.t) < len(rb.t) / 3
    assert m.evaluations < mb.evaluations / 2  # Jacobians included
    b = pillar_bases(a)
    g_c = 0.1 * 2 * a.tip_radius
    assert min(min(gaps(a, b + X)[0].min(), gaps(a, b + X)[1].min()) for X in m.stages) >= g_c * (1 - 1e-9)
    assert gaps(a, b + r.X[-1])[0].min() == pytest.approx(g_c, abs=1e-3 * g_c)  # free_subspace tol
    np.testing.assert_allclose(r.X[-1][:, 1], 0.1, atol=0.05)  # slid to the targets (speed < 1e-3)


def test_stability_memory_cuts_the_rejections_of_the_secant_cap():
    """The secant estimate falls to the slow rate once the stiff mode has decayed; remembering the
    largest recent one (stability_memory) keeps the step under the stiff bound: fewer rejected
    steps than the bare estimate on the same run."""
    _, _, r0 = _stiff_run(stability_memory=0.0)
    _, _, r1 = _stiff_run(stability_memory=0.85)
    assert r0.stop_reason == r1.stop_reason == "steady"
    assert r1.rejected < r0.rejected


class _Ranged:
    """Two free tips drifting at speed 0.15 towards targets at |X| = 0.2 (``0.15 tanh((0.2 -
    |X|)/0.01)``: flat far away, so the Jacobian at the start is ~0 and ros2 steps as explicitly
    as bs3), in a model that (like the elastica beyond |X| = 0.97 of the length) raises
    PhysicalLimitError for any state with |X| > 0.21: a first trial step of 2 tau_m from 0
    lands at 0.3, outside."""

    def __init__(self, settings, array):
        self.array, self.settings, self.k_b = array, settings, K_B
        self.volume = VolumePath(0.97, 0.97)
        self.evaluations = self.remeshes = self.newton_iterations = 0
        self.last = None
        self._sol = SimpleNamespace(pressure=0.0, contact_sine=0.0, pull_fraction=0.0,
                                    tip_contact_sine=np.zeros(2))

    def __call__(self, t, X):
        from elastocap.errors import PhysicalLimitError

        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        if np.max(np.abs(X)) > 0.21:
            raise PhysicalLimitError(f"stub range: |X| = {np.max(np.abs(X)):.3g} > 0.21")
        r = 0.15 * np.tanh((np.array([[-0.2, 0.0], [0.2, 0.0]]) - X) / 0.01)
        r[:, 1] = 0.0
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), r, self.k_b * r, z, z, np.full(2, 2.25), 0.97, self._sol, 0.0)


@pytest.mark.parametrize("method", ["bs3", "ros2"])
def test_a_trial_step_outside_the_models_range_is_halved_not_fatal(method):
    """A trial state outside the model's range (PhysicalLimitError from the elastica) rejects the
    step and halves it, as a too-close one does; the run goes on to steady at the targets."""
    a = PillarArray(2, 1)
    st_ = DynamicsSettings(dt_initial=2.0, dt_max=2.0, t_max=100.0, atol=3e-3, dt_min=1e-9,
                           steady_speed=1e-3, method=method)
    r = integrate(_Ranged(st_, a), np.zeros((2, 2)))
    assert r.rejections["out_of_range"] >= 1
    assert r.stop_reason == "steady"
    np.testing.assert_allclose(np.abs(r.X[-1][:, 0]), 0.2, atol=2e-3)


class _Stale(_Ranged):
    """As :class:`_Ranged`, but its warm evaluations carry a history error: until ``forget`` is
    called the tips are driven to |X| = 0.15 instead of the true 0.2 (a warm start whose force
    balance is off, as on peq's 2x2: docs/pillars-dynamics.md, bench_pillars_equilibria)."""

    def __init__(self, settings, array):
        super().__init__(settings, array)
        self.target, self.forgotten = 0.15, 0

    def forget(self):
        self.forgotten += 1
        self.target = 0.2

    def __call__(self, t, X):
        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        r = 0.15 * np.tanh((np.array([[-self.target, 0.0], [self.target, 0.0]]) - X) / 0.01)
        r[:, 1] = 0.0
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), r, self.k_b * r, z, z, np.full(2, 2.25), 0.97, self._sol, 0.0)


@pytest.mark.parametrize("method", ["bs3", "ros2"])
def test_a_steady_candidate_is_rechecked_afresh_before_the_run_stops(method):
    """A state steady only under the warm history's force error is not reported steady: the
    fresh evaluation (``forget``) moves the tips on to the true balance, once."""
    a = PillarArray(2, 1)
    st_ = DynamicsSettings(dt_initial=0.5, dt_max=2.0, t_max=100.0, atol=3e-3, dt_min=1e-9,
                           steady_speed=1e-3, method=method)
    m = _Stale(st_, a)
    r = integrate(m, np.zeros((2, 2)))
    assert r.stop_reason == "steady"
    assert r.rejections["false_steady"] == 1
    np.testing.assert_allclose(np.abs(r.X[-1][:, 0]), 0.2, atol=2e-3)


class _Growing:
    """Two free tips on a growing mode, ``dx/dt = lam x (1 - |x|/a)`` away from each other
    (logistic: the exact solution never passes ``|x| = a``), from ``|x0| = 0.02``: the rate's
    Jacobian at the start is ``lam (1 - 2|x0|/a) = 0.8 lam > 0``, the collapse's growth rate.
    Every state the integrator asks for is recorded."""

    def __init__(self, settings, array, lam=1.0, a=0.2):
        self.array, self.settings, self.k_b, self.lam, self.a = array, settings, K_B, lam, a
        self.volume = VolumePath(0.97, 0.97)
        self.evaluations = self.remeshes = self.newton_iterations = 0
        self.last = None
        self.asked = []
        self._sol = SimpleNamespace(pressure=0.0, contact_sine=0.0, pull_fraction=0.0,
                                    tip_contact_sine=np.zeros(2))

    def __call__(self, t, X):
        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        self.asked.append(X.copy())
        r = np.zeros_like(X)
        r[:, 0] = self.lam * X[:, 0] * (1.0 - np.abs(X[:, 0]) / self.a)
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), r, self.k_b * r, z, z, np.full(2, 2.25), 0.97, self._sol, 0.0)


@pytest.mark.parametrize("contact", ["repulsion", "constraint"])
def test_ros2_cuts_a_step_whose_w_matrix_is_nearly_singular_before_any_stage_is_solved(contact):
    """A first step with gamma dt lambda_+ = 0.99 (W = I - gamma dt J nearly singular: the first
    stage is W^-1 f0 ~ 100 f0, 1.3 D) was solved there and then rejected by the error control;
    with growth_limit the step is cut to gamma dt lambda_+ = 1/2 before any stage, so no state
    the model is asked for lies beyond the logistic's limit |x| = a, and the run reaches it."""
    from elastocap.pillars.dynamics import _ROS2_GAMMA

    a = PillarArray(2, 1)
    x0 = np.array([[-0.02, 0.0], [0.02, 0.0]])
    lam0 = 1.0 * (1.0 - 2 * 0.02 / 0.2)
    dt0 = 0.99 / (_ROS2_GAMMA * lam0)
    st_ = DynamicsSettings(dt_initial=dt0, dt_max=2.0, t_max=100.0, atol=3e-3, dt_min=1e-9,
                           steady_speed=1e-3, method="ros2", contact=contact)
    m = _Growing(st_, a)
    r = integrate(m, x0)
    assert r.stop_reason == "steady"
    np.testing.assert_allclose(np.abs(r.X[-1][:, 0]), 0.2, atol=2e-3)
    assert r.rejections["growth"] >= 1
    # old code: asked at |x| = 1.41 then 476 D (repulsion), 0.42 then 1.25 D (constraint); the
    # 1% left is the second stage of later steps near the limit (on an aged Jacobian)
    assert max(np.max(np.abs(X[:, 0])) for X in m.asked) <= 0.2 * 1.02


def test_ros2_rejects_an_amplified_first_stage_that_leaves_the_tips_room_before_its_solve():
    """With the growth bound off (growth_limit just below 1) the same first step's stage is
    amplified ~100x; stage_room_fraction rejects it before its solve (rejections["stage_move"])
    and halves the step, so the model is never asked for a state beyond the tips' room."""
    from elastocap.pillars.dynamics import _ROS2_GAMMA, room

    a = PillarArray(2, 1)
    x0 = np.array([[-0.02, 0.0], [0.02, 0.0]])
    dt0 = 0.99 / (_ROS2_GAMMA * 0.8)
    st_ = DynamicsSettings(dt_initial=dt0, dt_max=2.0, t_max=100.0, atol=3e-3, dt_min=1e-9,
                           steady_speed=1e-3, method="ros2", growth_limit=0.999)
    m = _Growing(st_, a)
    r = integrate(m, x0)
    assert r.stop_reason == "steady"
    assert r.rejections["stage_move"] >= 1 and r.rejections["growth"] == 0
    R0 = room(a, pillar_bases(a) + x0)
    first = [X for X in m.asked if np.max(np.abs(X[:, 0])) > 0.03]  # past the Jacobian's probes
    assert np.max(np.abs(first[0][:, 0]) - 0.02) <= 0.5 * R0.min()  # old code: 1.39 D (room 0.43)
    assert max(np.max(np.abs(X[:, 0])) for X in m.asked) <= 0.2 * 1.02
