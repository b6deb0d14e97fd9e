"""The volume path V(t) of the pillar dynamics (:class:`elastocap.pillars.dynamics.VolumePath`):
evaporation, fixed volume and evaporation paused at ``v_hold``; the integrator lands on every
kink of the path and stops ``steady`` only after its end.  No interface solves: a stand-in
right-hand side."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from elastocap.pillars.dynamics import DynamicsSettings, VolumePath, _Eval, integrate
from elastocap.pillars.mesh import PillarArray

K_B = 3 * 0.08925 / 2.25


def test_hold_path_pauses_at_v_hold_then_falls_on_at_the_same_rate():
    p = VolumePath(0.97, 0.90, 0.01, v_hold=0.96, t_hold=5.0)
    assert p.t_hold_start == pytest.approx(1.0)
    assert p.t_end == pytest.approx(7.0 + 5.0)
    assert p.kinks == pytest.approx((1.0, 6.0, 12.0))
    assert p(0.0) == pytest.approx(0.97)
    assert p(0.5) == pytest.approx(0.965)
    assert p(1.0) == p(3.0) == p(6.0) == pytest.approx(0.96)
    assert p(7.0) == pytest.approx(0.95)
    assert p(12.0) == p(100.0) == pytest.approx(0.90)
    # without a hold: the former path, one kink at its end; fixed volume: none
    q = VolumePath(0.97, 0.90, 0.01)
    assert q.kinks == pytest.approx((7.0,)) and q(3.0) == pytest.approx(0.94)
    assert VolumePath(0.95, 0.95).kinks == () and VolumePath(0.95, 0.95)(4.0) == 0.95


@hsettings(max_examples=40, deadline=None)
@given(v_end=st.floats(0.6, 0.95), span=st.floats(0.0, 0.3), frac=st.floats(0.0, 1.0),
       rate=st.floats(1e-4, 1.0), t_hold=st.floats(0.0, 500.0))
def test_hold_path_is_the_evaporation_path_with_a_pause_inserted(v_end, span, frac, rate, t_hold):
    """V(t) of the hold path equals the plain path at t before the pause and at t - t_hold
    after it, equals v_hold during it, never rises and never leaves [v_end, v_start]."""
    v_start = v_end + span
    v_hold = v_end + frac * span
    p, q = VolumePath(v_start, v_end, rate, v_hold=v_hold, t_hold=t_hold), VolumePath(v_start, v_end, rate)
    t1 = p.t_hold_start
    ts = np.linspace(0.0, 1.2 * p.t_end + 1.0, 200)
    v = np.array([p(t) for t in ts])
    assert np.all(np.diff(v) <= 1e-15)
    assert np.all((v >= v_end - 1e-15) & (v <= v_start + 1e-15))
    for t, vt in zip(ts, v):
        ref = q(t) if t <= t1 else (v_hold if t <= t1 + t_hold else q(t - t_hold))
        assert vt == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("kw, match", [
    (dict(v_hold=0.98), "on the path"),       # above v_start
    (dict(v_hold=0.85), "on the path"),       # below v_end
    (dict(v_hold=0.95, t_hold=-1.0), "hold time"),
    (dict(v_hold=0.95, t_hold=float("inf")), "hold time"),
])
def test_hold_path_rejects_a_pause_off_the_path(kw, match):
    with pytest.raises(ValueError, match=match):
        VolumePath(0.97, 0.90, 0.01, **kw)
    with pytest.raises(ValueError, match="positive rate"):
        VolumePath(0.97, 0.90, 0.0, v_hold=0.95, t_hold=1.0)


class _Relax:
    """Tips relaxing to rest, x' = -x; records the volume of every evaluation."""

    def __init__(self, settings, volume):
        self.array, self.settings, self.k_b, self.volume = PillarArray(2, 1), settings, K_B, volume
        self.evaluations = self.remeshes = self.newton_iterations = 0
        self.last = None
        self._sol = SimpleNamespace(pressure=0.0, contact_sine=0.0, pull_fraction=0.0, tip_contact_sine=np.zeros(2))

    def __call__(self, t, X):
        self.evaluations += 1
        X = np.asarray(X, float).reshape(-1, 2)
        z = np.zeros_like(X)
        return _Eval(t, X.copy(), -X, -self.k_b * X, z, z, np.full(2, 2.25), self.volume(t), self._sol, 0.0)


def test_integrator_lands_on_every_kink_of_a_hold_path_and_is_steady_only_after_its_end():
    path = VolumePath(0.97, 0.93, 0.01, v_hold=0.96, t_hold=3.0)   # kinks at 1, 4 and 7 tau_m
    st_ = DynamicsSettings(dt_initial=0.05, dt_max=2.0, t_max=50.0, atol=1e-3, steady_speed=1e-3)
    r = integrate(_Relax(st_, path), np.array([[0.01, 0.0], [-0.01, 0.0]]))
    assert r.stop_reason == "steady"
    for k in path.kinks:
        assert np.min(np.abs(r.t - k)) < 1e-9, k
    assert r.t[-1] >= path.t_end
    np.testing.assert_allclose(r.V, [path(t) for t in r.t], atol=1e-12)
    assert np.sum(r.dt_limit == "volume_kink") >= 1
