"""Perfectly wetting liquids: the limit alpha -> 0 of the meniscus, stability and dynamics.

The limit is regular (docs/errata/lamellae.md, section 11): every closed form and root solve
of the meniscus is analytic in alpha on a neighbourhood of 0, and at fixed (theta, V) within
one case the envelope theorem gives dE/dalpha = sin(alpha) (l1 + l2), hence

    dM/dalpha = -d^2E/(dtheta dalpha) = -sin(alpha) d(l1 + l2)/dtheta = O(alpha):

the moments (and with them the stiffnesses and the dynamics) move by O(alpha^2) away from
alpha = 0, while the case boundaries (depinning, touchdown volume) move by O(alpha).
The tests below check alpha = 0 itself against closed forms, the observed order 2 of the
approach, and that 1e-6 deg agrees with 0 to round-off.
"""

import numpy as np
import pytest

from elastocap.lamellae import dynamics as ld
from elastocap.lamellae import meniscus as ref
from elastocap.lamellae import meniscus_jit as mj
from elastocap.lamellae import stability as ls

D = 0.25
KB = 13.239187996469552  # Eq. k with the Timoshenko term, the paper's PDMS lamellae
TINY = np.deg2rad(1e-6)
H = 0.5 * np.pi
TOL = ref.MeniscusTolerances()
BACKENDS = [pytest.param(ref, id="numpy"), pytest.param(mj, id="jit")]
FIELDS = ("M_left", "M_right", "L_wet_left", "L_wet_right", "curvature", "half_angle",
          "arc_length", "energy")


def _sample(n=4000, seed=3):
    """Non-crossing cells (tips within 0.1 L of vertical at d = 0.25) over every wet case."""
    rng = np.random.default_rng(seed)
    th1 = H + rng.uniform(-0.1, 0.1, n)
    th2 = H + rng.uniform(-0.1, 0.1, n)
    V = D * np.where(rng.random(n) < 0.5, rng.uniform(0.04, 1.2, n), rng.uniform(0.85, 0.95, n))
    return th1, th2, V


@pytest.mark.parametrize("mod", BACKENDS)
def test_alpha_zero_is_accepted_and_negative_rejected(mod):
    s = mod.cell_state(H, H, 0.5 * D, D, 0.0)
    assert int(s.case) == ref.CASE_CODES["slid_both"]
    with pytest.raises(ValueError, match=r"\[0, pi/2\)"):
        mod.cell_state(H, H, 0.5 * D, D, -1e-3)


@pytest.mark.parametrize("mod", BACKENDS)
def test_alpha_zero_vertical_slid_meniscus_is_the_tangent_semicircle(mod):
    """alpha = 0, vertical plates: r = d/2, beta = pi/2, V = L d - pi d^2/8, M = -L^2/d."""
    L = np.array([0.3, 0.55, 0.8])
    V = L * D - np.pi * D**2 / 8
    s = mod.cell_state(H, H, V, D, 0.0)
    assert np.all(s.case == ref.CASE_CODES["slid_both"])
    np.testing.assert_allclose(s.L_wet_left, L, rtol=1e-13)
    np.testing.assert_allclose(s.L_wet_right, L, rtol=1e-13)
    np.testing.assert_allclose(s.radius, D / 2, rtol=1e-13)
    np.testing.assert_allclose(s.half_angle, H, rtol=1e-13)
    np.testing.assert_allclose(s.contact_angle_left, 0.0, atol=1e-13)
    np.testing.assert_allclose(s.M_left, -L**2 / D, rtol=1e-12)
    np.testing.assert_allclose(s.M_right, L**2 / D, rtol=1e-12)
    np.testing.assert_allclose(s.arc_length, np.pi * D / 2, rtol=1e-13)


def test_case_boundaries_at_alpha_zero_are_the_closed_forms():
    """Depinning at beta = pi/2: V/d = 1 - pi d/8; touchdown at L = r = d/2: V/d = d (4 - pi)/8."""
    assert float(ls.depinning_volume(D, 0.0)) == pytest.approx(1 - np.pi * D / 8, abs=1e-13)
    assert float(ls.touchdown_volume(D, 0.0)) == pytest.approx(D * (4 - np.pi) / 8, abs=1e-15)
    # depinning moves linearly in alpha (d V_dep/d alpha = d/2 at 0), touchdown at second order:
    # 1e-6 deg is within 1e-7 of alpha = 0
    for fn in (ls.depinning_volume, ls.touchdown_volume):
        assert abs(float(fn(D, TINY)) - float(fn(D, 0.0))) < 1e-7


@pytest.mark.parametrize("mod", BACKENDS)
def test_moments_approach_alpha_zero_at_second_order(mod):
    """|M(alpha) - M(0)| = O(alpha^2) at fixed (theta, V) and case (observed order 2)."""
    th1, th2, V = _sample()
    s0 = mod.cell_state(th1, th2, V, D, 0.0, on_touchdown="zero")
    counts = np.bincount(s0.case, minlength=10)
    for name in ("pinned_concave_up", "pinned_concave_down", "slid_both", "slid_left", "slid_right"):
        assert counts[ref.CASE_CODES[name]] > 20, name  # the sample covers every wet case
    alphas = np.array([4e-3, 2e-3, 1e-3])
    errs = []
    keep = np.ones(V.size, bool)
    states = [mod.cell_state(th1, th2, V, D, a, on_touchdown="zero") for a in alphas]
    for s in states:
        keep &= s.case == s0.case  # cells that cross a case boundary move by O(alpha) instead
    slid = keep & np.isin(s0.case, [4, 5, 6])
    for s in states:
        errs.append(np.max(np.abs(np.concatenate([s.M_left - s0.M_left, s.M_right - s0.M_right])[
            np.concatenate([slid, slid])])))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    np.testing.assert_allclose(order, 2.0, atol=0.05)
    # pinned cells do not depend on alpha at all
    pinned = keep & np.isin(s0.case, [1, 2, 3])
    for s in states:
        assert np.array_equal(s.M_left[pinned], s0.M_left[pinned])


@pytest.mark.parametrize("mod", BACKENDS)
def test_one_millionth_degree_agrees_with_alpha_zero(mod):
    th1, th2, V = _sample()
    s0 = mod.cell_state(th1, th2, V, D, 0.0, on_touchdown="zero")
    s1 = mod.cell_state(th1, th2, V, D, TINY, on_touchdown="zero")
    assert np.array_equal(s0.case, s1.case)
    wet = s0.case != ref.CASE_CODES["touchdown"]
    for name in FIELDS:
        a, b = getattr(s0, name)[wet], getattr(s1, name)[wet]
        # moments O(alpha^2 |dl/dtheta|) ~ 1e-15 (round-off); the shape (beta = pi/2 - alpha + h
        # when slid, the wetted lengths, the curvature) and the energy O(alpha) ~ 2e-8
        atol = 1e-11 if name in ("M_left", "M_right") else 1e-7
        np.testing.assert_allclose(b, a, rtol=0, atol=atol, err_msg=name)


def test_compiled_kernels_equal_the_reference_at_alpha_zero():
    th1, th2, V = _sample(seed=5)
    r = ref.cell_state(th1, th2, V, D, 0.0, on_touchdown="zero")
    j = mj.cell_state(th1, th2, V, D, 0.0, on_touchdown="zero")
    assert np.array_equal(r.case, j.case)
    for name in FIELDS:
        np.testing.assert_allclose(getattr(j, name), getattr(r, name), rtol=1e-11, atol=1e-12,
                                   err_msg=name)
    dr = ref.cell_state_derivatives(th1[:500], th2[:500], V[:500], D, 0.0, on_touchdown="zero")
    dj = mj.cell_state_derivatives(th1[:500], th2[:500], V[:500], D, 0.0, on_touchdown="zero")
    for name in ("dM_left", "dM_right", "darc_length"):
        np.testing.assert_allclose(getattr(dj, name), getattr(dr, name), rtol=1e-8, atol=1e-8,
                                   err_msg=name)


def test_envelope_identity_dE_dalpha():
    """dE/dalpha at fixed (theta, V) = sin(alpha) (l1 + l2): 0 at alpha = 0 (why the limit is regular)."""
    th1, th2, V = _sample(n=400, seed=7)
    for a in (0.0, 0.05):
        h = 1e-6
        ep = ref.cell_state(th1, th2, V, D, a + h, on_touchdown="zero")
        em = ref.cell_state(th1, th2, V, D, max(a - h, 0.0), on_touchdown="zero")
        s = ref.cell_state(th1, th2, V, D, a, on_touchdown="zero")
        same = (ep.case == s.case) & (em.case == s.case) & (s.case >= 1) & (s.case <= 6)
        dE = (ep.energy - em.energy) / (a + h - max(a - h, 0.0))
        expected = np.sin(a + 0.5 * (h - (a - max(a - h, 0.0)))) * (s.L_wet_left + s.L_wet_right)
        np.testing.assert_allclose(dE[same], expected[same], rtol=0, atol=2e-6)


# ------------------------------------------------------------------------------------------
# stability
# ------------------------------------------------------------------------------------------
def test_critical_volumes_at_alpha_zero():
    """V* is the pinned threshold (independent of alpha); the lower bound from the model equals
    the corrected closed form (two routes), and 1e-6 deg agrees with 0."""
    model = ls.critical_volumes(D, 0.0, KB, route="model")
    closed = ls.critical_volumes(D, 0.0, KB, route="corrected")
    at10 = ls.critical_volumes(D, np.deg2rad(10.0), KB, route="corrected")
    assert float(model.upper) == pytest.approx(float(at10.upper), abs=1e-9)
    assert float(model.upper) == pytest.approx(float(closed.upper), abs=1e-9)
    assert float(model.lower) == pytest.approx(float(closed.lower), abs=1e-9)
    assert float(model.lower_mode_f) == np.pi and float(model.upper_mode_f) == np.pi
    # the slid branch at alpha = 0 is softer: the unstable range reaches lower volumes
    assert float(model.lower) < float(at10.lower) - 1e-3
    tiny = ls.critical_volumes(D, TINY, KB, route="model")
    assert float(tiny.upper) == pytest.approx(float(model.upper), abs=1e-9)
    assert float(tiny.lower) == pytest.approx(float(model.lower), abs=1e-9)


def test_slid_closed_form_stiffness_at_alpha_zero():
    """alpha = 0: r = d/2, H = L, Q = L^2 - L r pi/2 + r^2, kbar = -2 L Q / d^2, k1 - k2 = L."""
    L = np.array([0.3, 0.6, 0.9])
    k1, k2 = ls.slid_closed_form_k1k2(L, D, 0.0)
    r = D / 2
    Q = L**2 - L * r * np.pi / 2 + r**2
    np.testing.assert_allclose(0.5 * (k1 + k2), -L * Q / (2 * r**2), rtol=1e-12)
    np.testing.assert_allclose(k1 - k2, L, rtol=1e-12)
    V = (L * D - np.pi * D**2 / 8) / D
    st = ls.vertical_array_stiffness(V, D, 0.0)
    np.testing.assert_allclose(st.k1, k1, rtol=1e-8)
    np.testing.assert_allclose(st.k2, k2, rtol=1e-8)


# ------------------------------------------------------------------------------------------
# dynamics
# ------------------------------------------------------------------------------------------
def test_dynamics_at_alpha_zero_relax_to_the_static_dimer():
    """Fig. 3(b)'s 2-plate periodic run at alpha = 0, V/d = 0.8: the energy decreases, the run
    reaches the dimer equilibrium k_b phi = M(phi) found by the static bisection (an
    independent route), and that equilibrium at 1e-6 deg equals the one at 0 to round-off."""
    m = ld.ArrayModel(n=2, d=D, alpha=0.0, k_b=KB)
    th0 = np.array([H * 1.001, H])  # Fig. 4's perturbation of one plate
    tr = ld.integrate(m, th0, np.full(2, 0.8 * D), 60.0,
                      ld.IntegratorSettings(output_dt=0.5, rtol=1e-8, atol=1e-11),
                      steady=lambda t, th, V, w, r: r < 1e-9)
    assert tr.status == "steady"
    assert np.all(np.diff(tr.energy) <= 1e-10 * np.abs(tr.energy).max())
    phi_eq = float(ls.dimer_equilibrium_amplitude(0.8, D, 0.0, KB))
    assert phi_eq > 0.01  # a dimer, well above the perturbation 1.6e-3
    np.testing.assert_allclose(tr.theta[-1] - H, [phi_eq, -phi_eq], rtol=0, atol=1e-7)
    phi_tiny = float(ls.dimer_equilibrium_amplitude(0.8, D, TINY, KB))
    assert phi_tiny == pytest.approx(phi_eq, abs=1e-12)


def test_drying_at_alpha_zero_dries_in_the_stated_time():
    """Evaporation (Eq. dvdt) at alpha = 0 through depinning down to touchdown: a vertical
    array (stiff hinges keep it vertical) dries in the time evaporation_rate was asked for."""
    n = 4
    er = ld.evaporation_rate(D, 0.0, 0.92 * D, 40.0)
    assert er.touchdown_volume == pytest.approx(D * D * (4 - np.pi) / 8, rel=1e-9)
    assert er.switch_volume == pytest.approx(D * (1 - np.pi * D / 8), rel=1e-9)
    m = ld.ArrayModel(n=n, d=D, alpha=0.0, k_b=1e4, eps=er.eps)
    tr = ld.integrate(m, np.full(n, H), np.full(n, 0.92 * D), 200.0,
                      ld.IntegratorSettings(output_dt=0.5, rtol=1e-9, atol=1e-12), stop_when_dry=1.0)
    assert tr.status == "all_dry"
    np.testing.assert_allclose(tr.dry_time, 40.0, rtol=1e-5)
