"""The collapse-volume rule (elastocap.pillars.collapse) and its use on the 2x2 dynamics
(pipeline/scenes/pillars_collapse.py): issue 13, section 4."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from elastocap.pillars.collapse import growth_rate, velocity_norm, zero_crossing


def _synthetic(s1, s2=-0.5, c2=3.0, T=40.0, n=81, a=1e-3):
    """Two orthogonal modes: ||u||^2 = (a s1 e^{s1 t})^2 + (c2 a s2 e^{s2 t})^2 (a symmetric J)."""
    t = np.linspace(0.0, T, n)
    u1, u2 = a * s1 * np.exp(s1 * t), c2 * a * s2 * np.exp(s2 * t)
    X = np.zeros((n, 2, 2))
    X[:, 0, 0] = a * np.exp(s1 * t)
    X[:, 1, 1] = c2 * a * np.exp(s2 * t)
    return t, np.sqrt(u1 ** 2 + u2 ** 2), X


@settings(max_examples=40, deadline=None)
@given(s1=st.floats(-0.3, 0.3).filter(lambda s: abs(s) > 1e-3), scale=st.floats(1e-3, 1e2))
def test_growth_rate_recovers_the_leading_rate_whatever_the_amplitude(s1, scale):
    s2, c2, t0 = s1 - 0.6, 3.0, 20.0
    t, sp, X = _synthetic(s1, s2=s2, c2=c2)
    r = growth_rate(t, sp, X, t_start=t0, x_linear=1e9)
    # ln||u|| = s1 t + ln|a s1| + ln(1 + w(t)) / 2 with w(t) = (c2 s2 / s1)^2 e^{2 (s2 - s1) t}: the
    # decayed mode bends the line by at most (s1 - s2) w(t0) (a least-squares slope is an average
    # of the local slopes); the bound grows as s1 -> 0 through the weight (c2 s2 / s1)^2
    bias = (s1 - s2) * (c2 * s2 / s1) ** 2 * math.exp(2.0 * (s2 - s1) * t0)
    assert r["rate"] == pytest.approx(s1, abs=bias + 1e-10)
    r2 = growth_rate(t, scale * sp, scale * X, t_start=20.0, x_linear=1e9)
    assert r2["rate"] == pytest.approx(r["rate"], abs=1e-10)  # amplitude enters only as ln(scale)


def test_growth_rate_window_error_sees_an_undecayed_mode_and_the_window_stops_at_the_nonlinear_regime():
    t, sp, X = _synthetic(0.05, s2=-0.05, c2=10.0, T=100.0, n=201)
    early = growth_rate(t, sp, X, t_start=0.0, x_linear=1e9)
    late = growth_rate(t, sp, X, t_start=60.0, x_linear=1e9)
    assert abs(early["rate"] - 0.05) > 10 * abs(late["rate"] - 0.05)
    assert early["window_error"] > 10 * late["window_error"]
    # a tip leaves the linear regime: no state from there on is fitted
    r = growth_rate(t, sp, X, t_start=0.0, x_linear=2e-2)
    assert r["linear_exit"] == pytest.approx(t[np.argmax(np.max(np.abs(X.reshape(t.size, -1)), 1) > 2e-2)])
    assert 50.0 < r["linear_exit"] < 70.0 and r["t_window"][1] < r["linear_exit"]
    few = growth_rate(t, sp, X, t_start=99.0, x_linear=1e9)
    assert math.isnan(few["rate"]) and few["points"] < 4


def test_velocity_norm_is_the_euclidean_norm_of_the_net_force_over_k_b():
    rng = np.random.default_rng(1)
    Fs, Fb, Fr = (rng.normal(size=(3, 4, 2)) for _ in range(3))
    u = (Fs - Fb + Fr) / 0.5
    assert np.allclose(velocity_norm(Fs, Fb, Fr, 0.5), np.linalg.norm(u.reshape(3, -1), axis=1))


def test_zero_crossing_of_a_linear_and_a_curved_rate():
    v = np.array([0.962, 0.964, 0.966, 0.968, 0.970])
    z = zero_crossing(v, -48.0 * (v - 0.9654))
    assert z["volume_fraction"] == pytest.approx(0.9654, abs=1e-12)
    assert z["slope"] == pytest.approx(-48.0)
    curved = -48.0 * (v - 0.9654) + 900.0 * (v - 0.9654) ** 2
    zc = zero_crossing(v, curved)
    true = 0.9654
    assert abs(zc["volume_fraction"] - true) <= zc["error"] + 1e-12 and zc["error"] < 2e-4
    assert math.isnan(zero_crossing(v, np.ones(5))["volume_fraction"])  # no sign change


def test_2x2_fast_growth_rate_changes_sign_at_the_linear_critical_volume():
    """Two fixed-volume runs of the 2x2 (`fast` mesh, lattice-symmetric mesh moved with the tips),
    one on each side of the critical volume: the measured rate has the sign and the value of
    lambda_max / k_b (agreement to 1e-2 per tau_m on runs this short; the scene's 45 tau_m runs
    agree to 3e-3, docs/pillars.md)."""
    from dataclasses import replace

    from elastocap.pillars.dynamics import DynamicsSettings, VolumePath, initial_tips, integrate
    from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume
    from elastocap.pillars.stability import stability_spectrum
    from elastocap.pillars.collapse import SymmetricMeshDynamics

    B, ell = 0.08925, 2.25
    k_b = 3.0 * B / ell
    a = PillarArray(2, 2)
    iface = replace(PRESETS["fast"], mesh_size=0.3)
    model_cls = SymmetricMeshDynamics
    rates = []
    for v in (0.962, 0.970):
        dyn = DynamicsSettings(atol=1e-6, dt_max=1.0, t_max=30.0, steady_speed=1e-12)
        m = model_cls(a, B, k_b, iface, dyn, VolumePath(v, v))
        X0 = initial_tips(a, 0.0, 1e-3, np.random.default_rng(0), True)
        r = integrate(m, X0)
        g = growth_rate(r.t, velocity_norm(r.F_sigma, r.F_b, r.F_rep, k_b), r.X, 15.0, 0.02)
        lin = stability_spectrum(a, v * flat_volume(a), k_b, iface)["eigenvalues"][-1] / k_b
        assert g["rate"] == pytest.approx(lin, abs=1e-2)
        rates.append(g["rate"])
    assert rates[0] > 0.05 and rates[1] < -0.05
