"""Convergence of the lamella integrator (elastocap.lamellae.dynamics.integrate) under tolerance refinement.

The case is not exact by construction: 8 plates at V/d = 0.8 (inside the unstable range,
Sec. II.C), one plate tilted 1%, integrated for 4 tau_m, past the instability into the
nonlinear dimer state (largest |phi| ~ 0.056 rad, growth rate ~ 4.5 / tau_m, so early
errors are amplified ~ e^18 before saturation).  The "exact" answer is the same problem at
rtol = 1e-10 (Radau); the meniscus root solves are tight (1e-14) for every run so that the
time integration alone is refined.

Measured (load ~8, `PYTHONPATH=. python -m pytest tests/lamellae/test_dynamics_convergence.py`):
max |theta - theta_ref| over the output grid falls by a factor 8-10 per decade of rtol for
BDF (rtol 1e-5 ... 1e-8) and Radau (1e-5 ... 1e-7): the global error is proportional to
rtol^p with p ~ 0.9-1.1, the expected behaviour of an error-per-step controlled stiff
integrator on a problem whose error is amplified by the instability.
"""

from __future__ import annotations

import numpy as np
import pytest

from elastocap.lamellae.dynamics import ArrayModel, IntegratorSettings, integrate
from elastocap.lamellae.meniscus import MeniscusTolerances

D, ALPHA = 0.25, np.deg2rad(10.0)
KB = 3 / 257500 / (0.022 * 40e-6)  # Eq. k with Cowper's shear coefficient (tests/test_derived.py)
N, V_OVER_D, T_END = 8, 0.8, 4.0

_REF: dict = {}


def _model():
    return ArrayModel(n=N, d=D, alpha=ALPHA, k_b=KB, tol=MeniscusTolerances(root_tol=1e-14))


def _initial():
    theta0 = np.full(N, 0.5 * np.pi)
    theta0[0] *= 1.01
    return theta0, np.full(N, V_OVER_D * D)


def _run(method, rtol):
    key = (method, rtol)
    if key not in _REF:
        s = IntegratorSettings(method=method, rtol=rtol, atol=1e-3 * rtol, output_dt=0.25)
        _REF[key] = integrate(_model(), *_initial(), T_END, s)
    return _REF[key]


def _errors(method, rtols):
    ref = _run("Radau", 1e-10)
    assert ref.status == "t_end"
    err = []
    for r in rtols:
        tr = _run(method, r)
        assert tr.t.shape == ref.t.shape and tr.status == "t_end"
        err.append(float(np.max(np.abs(tr.theta - ref.theta))))
    return np.array(err)


def test_the_case_is_past_the_instability_and_not_exact():
    ref = _run("Radau", 1e-10)
    phi = np.abs(ref.theta - 0.5 * np.pi).max(axis=1)
    assert phi[0] == pytest.approx(0.005 * np.pi, rel=1e-12)
    assert phi[-1] > 0.04  # the dimers have formed: nonlinear
    # the dimer pattern of Sec. II.C: the tilts alternate in sign, pairs lean towards each other
    final = ref.theta[-1] - 0.5 * np.pi
    assert np.all(final * np.roll(final, -1) < 0)
    assert _errors("BDF", [1e-5])[0] > 1e-4  # a loose tolerance is visibly wrong


@pytest.mark.parametrize("method, rtols", [("BDF", [1e-5, 1e-6, 1e-7, 1e-8]), ("Radau", [1e-5, 1e-6, 1e-7])])
def test_global_error_converges_with_observed_order_about_one_in_rtol(method, rtols):
    err = _errors(method, rtols)
    assert np.all(np.diff(err) < 0), err
    order = -np.diff(np.log10(err))  # decades of error per decade of rtol
    slope = np.polyfit(np.log10(rtols), np.log10(err), 1)[0]  # err ~ rtol^slope
    assert 0.75 < slope < 1.3, (slope, err)
    assert np.all(order > 0.5), (order, err)
    # the error is a few hundred times rtol at most here (instability amplification), never O(1)
    assert np.all(err < 1e3 * np.asarray(rtols)), err
