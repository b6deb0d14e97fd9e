"""Tests of elastocap.lamellae.stability against the paper (data/reference/lamellae.yaml),
against the dense 2N-plate stiffness matrix, and against finite differences of the energy.

Parameters: d = 0.25, k_b = 13.5 (paper), alpha = 10 deg (our recommended value; the paper
does not give alpha, see docs/errata/lamellae.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from elastocap.lamellae.stability import (
    ROUTES,
    array_stiffness_matrix,
    bloch_eigenvalues,
    bloch_mode_name,
    closed_form_stiffness,
    critical_volumes,
    depinning_volume,
    dimer_asymptotic_amplitude,
    dimer_cubic_coefficient,
    dimer_equilibrium_amplitude,
    dimer_moment,
    pinned_closed_form_k1k2,
    primary_mode,
    slid_closed_form_k1k2,
    softest_bloch_mode,
    touchdown_volume,
    vertical_array_stiffness,
)
from elastocap.lamellae.dynamics import ArrayModel
from elastocap.lamellae.meniscus import CASE_CODES, cell_state, plate_moments

REF = yaml.safe_load((Path(__file__).resolve().parents[2] / "data" / "reference" / "lamellae.yaml").read_text())
D = REF["d"]["value"]
KB = REF["k_b"]["value"]
ALPHA = np.deg2rad(REF["alpha_recommended_deg"]["value"])
KB_BENDING = REF["k_b_bending_only"]["value"]


def test_reference_parameters_are_the_papers():
    assert D == pytest.approx(10 / 40)
    # k_b = (3 sigma L^2/(E h^3) + 6 sigma/(7 G h))^-1 with the Sec. II.A parameters (Eq. k)
    E, nu, h, L, sigma = 1.5e6, 0.5, 10e-6, 40e-6, 0.022
    G = E / (2 * (1 + nu))
    assert 1 / (3 * sigma * L**2 / (E * h**3) + 6 * sigma / (7 * G * h)) == pytest.approx(KB, abs=REF["k_b"]["tolerance"])
    assert E * h**3 / (3 * sigma * L**2) == pytest.approx(KB_BENDING, rel=1e-12)


# ------------------------------------------------------------------------------------------
# k1, k2: implemented moments vs closed forms vs finite differences of the energy
# ------------------------------------------------------------------------------------------
def _energy_hessian(V_over_d, alpha, h=1e-4):
    """(k1, k2) = (-d2E/dth1 dth2, d2E/dth1^2) of one vertical cell by FD of its energy."""
    V = V_over_d * D

    def E(a, b):
        return float(cell_state(np.pi / 2 + a, np.pi / 2 + b, V, D, alpha).energy)

    e11 = (E(h, 0) - 2 * E(0, 0) + E(-h, 0)) / h**2
    e12 = (E(h, h) - E(h, -h) - E(-h, h) + E(-h, -h)) / (4 * h**2)
    return -e12, e11


@pytest.mark.parametrize("V_over_d", [0.3, 0.5, 0.8, 0.93, 0.96, 1.0, 1.05, 1.2])
def test_k1_k2_are_energy_hessian(V_over_d):
    k1, k2, _ = vertical_array_stiffness(V_over_d, D, ALPHA)
    fd1, fd2 = _energy_hessian(V_over_d, ALPHA)
    scale = 1 + abs(k1) + abs(k2)
    assert k1 == pytest.approx(fd1, abs=1e-4 * scale)
    assert k2 == pytest.approx(fd2, abs=1e-4 * scale)


def test_pinned_closed_form_as_printed_is_right():
    V_over_d = np.linspace(depinning_volume(D, ALPHA) + 1e-6, 1.4, 50)
    k1, k2, case = vertical_array_stiffness(V_over_d, D, ALPHA)
    beta = cell_state(np.pi / 2, np.pi / 2, V_over_d * D, D, ALPHA).half_angle
    p1, p2 = pinned_closed_form_k1k2(beta, D)
    np.testing.assert_allclose(k1, p1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(k2, p2, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(k1 - k2, np.sin(beta), rtol=1e-9, atol=1e-11)  # Eq. pin_k1k2


@pytest.mark.parametrize("alpha_deg", [5.0, 10.0, 20.0, 40.0])
def test_slid_closed_form_corrected_matches_model_and_printed_does_not(alpha_deg):
    alpha = np.deg2rad(alpha_deg)
    V_over_d = np.linspace(touchdown_volume(D, alpha) + 0.01, depinning_volume(D, alpha) - 1e-6, 40)
    k1, k2, case = vertical_array_stiffness(V_over_d, D, alpha)
    assert np.all(case == CASE_CODES["slid_both"])
    c1, c2, _ = closed_form_stiffness(V_over_d, D, alpha, "corrected")
    np.testing.assert_allclose(k1, c1, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(k2, c2, rtol=1e-9, atol=1e-10)
    # k1 - k2 = H cos(alpha) with H = L + r sin(alpha) the centre height: k1 != k2
    L = cell_state(np.pi / 2, np.pi / 2, V_over_d * D, D, alpha).L_wet_left
    H = L + D / (2 * np.cos(alpha)) * np.sin(alpha)
    np.testing.assert_allclose(k1 - k2, H * np.cos(alpha), rtol=1e-9)
    # Eq. down_k1k2 as printed (k1 = k2) is wrong by O(1)
    p1, p2, _ = closed_form_stiffness(V_over_d, D, alpha, "printed")
    np.testing.assert_array_equal(p1, p2)
    assert np.max(np.abs(p1 - 0.5 * (k1 + k2)) / (1 + np.abs(k1))) > 0.05


def test_stiffness_jump_at_depinning():
    """k1, k2 jump at the depinning volume (moments themselves are continuous)."""
    v = float(depinning_volume(D, ALPHA))
    above = vertical_array_stiffness(v * (1 + 1e-10), D, ALPHA)
    below = vertical_array_stiffness(v * (1 - 1e-10), D, ALPHA)
    assert int(above.case) == CASE_CODES["pinned_concave_up"] and int(below.case) == CASE_CODES["slid_both"]
    ref = REF["depinning_stiffness_jump_alpha10"]
    np.testing.assert_allclose([above.k1, above.k2, below.k1, below.k2], ref["value"], rtol=ref["tolerance"])
    np.testing.assert_allclose([above.k1, above.k2], pinned_closed_form_k1k2(0.5 * np.pi - ALPHA, D), rtol=1e-6)
    np.testing.assert_allclose([below.k1, below.k2], slid_closed_form_k1k2(1.0, D, ALPHA), rtol=1e-6)


# ------------------------------------------------------------------------------------------
# Bloch analysis vs the dense matrix of 2N plates
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("V_over_d", [0.3, 0.6, 0.85, 0.93, 0.95, 1.1])
def test_bloch_eigenvalues_are_the_spectrum_of_the_2N_matrix(V_over_d):
    n = 16
    K = array_stiffness_matrix(n, V_over_d, D, ALPHA, KB).toarray()
    np.testing.assert_allclose(K, K.T, atol=1e-9)
    dense = np.sort(np.linalg.eigvalsh(0.5 * (K + K.T)))
    _, lam = bloch_eigenvalues(V_over_d, D, ALPHA, KB, n_plates=n)
    np.testing.assert_allclose(np.sort(lam), dense, rtol=1e-9, atol=1e-8)


def test_lambda_2pi_is_kb_minus_2_sin_beta_when_pinned():
    V_over_d = np.linspace(depinning_volume(D, ALPHA) + 1e-6, 1.4, 30)
    beta = cell_state(np.pi / 2, np.pi / 2, V_over_d * D, D, ALPHA).half_angle
    _, lam = bloch_eigenvalues(V_over_d, D, ALPHA, KB, f=2 * np.pi)
    np.testing.assert_allclose(lam, KB - 2 * np.sin(beta), rtol=1e-9)


def test_lambda_0_when_slid_is_kb_minus_2_H_cos_alpha():
    V_over_d = np.linspace(0.1, 0.9, 9)
    L = cell_state(np.pi / 2, np.pi / 2, V_over_d * D, D, ALPHA).L_wet_left
    H = L + D * np.tan(ALPHA) / 2
    _, lam = bloch_eigenvalues(V_over_d, D, ALPHA, KB, f=0.0)
    np.testing.assert_allclose(lam, KB - 2 * H * np.cos(ALPHA), rtol=1e-9)


def test_primary_mode_is_the_dimer():
    ref = REF["primary_mode_f"]
    for V_over_d in (0.5, 0.7, 0.8, 0.92):
        mode = primary_mode(V_over_d, D, ALPHA, KB, n_plates=32)
        assert mode.f == pytest.approx(ref["value"], abs=ref["tolerance"])
        assert mode.eigenvalue < 0
        np.testing.assert_allclose(mode.eigenvector, np.tile([1.0, -1.0], 16), atol=1e-8)
        assert mode.eigenvalue == pytest.approx(mode.bloch_eigenvalue, rel=1e-9)
    # in the stable pinned range above V* the softest mode is the uniform tilt, lambda = k_b - 2 sin(beta)
    mode = primary_mode(1.0, D, ALPHA, KB, n_plates=32)
    assert mode.f == 0.0 and mode.eigenvalue > 0


def test_stability_of_1000_volumes_all_modes():
    """All 32 modes of 1000 volumes in one vectorised call (its wall time is a benchmark:
    benchmarks/bench_stability.py)."""
    V = np.linspace(0.03, 1.3, 1000)
    f, lam = bloch_eigenvalues(V, D, ALPHA, KB, n_plates=32)
    assert lam.shape == (1000, 32)


# ------------------------------------------------------------------------------------------
# critical volumes (the paper's numbers)
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("route", ROUTES)
def test_upper_critical_volume_V_star(route):
    ref = REF["V_star_over_d"]
    cv = critical_volumes(D, ALPHA, KB, route=route)
    assert float(cv.upper) == pytest.approx(ref["value"], abs=ref["tolerance"])
    assert not bool(cv.upper_at_depinning)
    # the same V* for every alpha below alpha_c (the pinned branch does not involve alpha)
    alphas = np.deg2rad([1.0, 5.0, 15.0, 22.0])
    np.testing.assert_allclose(critical_volumes(D, alphas, KB, route=route).upper, float(cv.upper), rtol=1e-12)


def test_alpha_c_above_which_depinning_sets_the_upper_threshold():
    ref = REF["alpha_c_deg"]
    a_c = np.deg2rad(ref["value"])
    V_star = float(critical_volumes(D, ALPHA, KB).upper)
    assert float(depinning_volume(D, a_c)) == pytest.approx(V_star, abs=1e-6)
    below = critical_volumes(D, a_c - 0.01, KB)
    above = critical_volumes(D, a_c + 0.01, KB)
    assert not bool(below.upper_at_depinning) and bool(above.upper_at_depinning)
    assert float(above.upper) == pytest.approx(float(depinning_volume(D, a_c + 0.01)), abs=1e-12)


def test_lower_bound_from_model_and_closed_forms():
    ref = REF["lower_bound_over_d"]
    ours = REF["lower_bound_over_d_model_alpha10"]
    derived = _dimer_threshold_slid(KB)  # closed forms solved here, not critical_volumes
    assert ours["value"] == pytest.approx(derived, abs=ours["tolerance"])  # the number the yaml quotes
    for route in ("model", "corrected"):
        lo = float(critical_volumes(D, ALPHA, KB, route=route).lower)
        assert lo == pytest.approx(derived, abs=1e-9)
        assert abs(lo - ref["value"]) > 0.05  # the paper's 0.5073 is not reproduced
    # no alpha below alpha_c (where V* = 0.9393 holds) gives 0.5073 from any route at k_b = 13.5
    alphas = np.deg2rad(np.linspace(0.5, REF["alpha_c_deg"]["value"], 40))
    for route in ROUTES:
        lo = critical_volumes(D, alphas, KB, route=route).lower
        assert np.all(lo < ref["value"] - 0.009)


def test_alpha_that_gives_0_5073_in_the_model():
    """With the full model 0.5073 needs alpha ~ 56 deg, where V* is set by depinning (0.974)."""
    ref = REF["alpha_for_lower_bound_model_deg"]
    cv = critical_volumes(D, np.deg2rad(ref["value"]), KB)
    assert float(cv.lower) == pytest.approx(REF["lower_bound_over_d"]["value"], abs=1e-4)
    assert bool(cv.upper_at_depinning) and float(cv.upper) > 0.97


def test_paper_lower_bound_is_printed_closed_form_with_bending_only_hinge():
    """0.5073 = printed Eq. down_k1k2 with k_b = E h^3 / (3 sigma L^2) (no shear term)."""
    ref = REF["lower_bound_over_d"]
    for route, a_max in (("printed", 4.5), ("printed_fixed_volume", 12.0)):
        alphas = np.deg2rad(np.linspace(0.5, a_max, 8))
        lo = critical_volumes(D, alphas, KB_BENDING, route=route).lower
        np.testing.assert_allclose(lo, ref["value"], atol=ref["tolerance"])
    # ... but that hinge moves V* off the paper's value in the 4th digit
    V_star = float(critical_volumes(D, ALPHA, KB_BENDING).upper)
    assert abs(V_star - REF["V_star_over_d"]["value"]) > REF["V_star_over_d"]["tolerance"]


def test_fig4_stable_and_unstable_volumes():
    cv = critical_volumes(D, ALPHA, KB)
    for v in REF["fig4_stable_V_over_d"]["value"]:
        assert not (cv.lower < v < cv.upper)
    for v in REF["fig4_unstable_V_over_d"]["value"]:
        assert cv.lower < v < cv.upper


def test_stability_diagram_is_vectorised_and_consistent():
    alphas = np.deg2rad(np.array([5.0, 10.0, 30.0]))[:, None]
    kbs = np.array([8.0, 13.5, 20.0])[None, :]
    cv = critical_volumes(D, alphas, kbs)
    assert cv.upper.shape == (3, 3)
    for i in range(3):
        for j in range(3):
            one = critical_volumes(D, float(alphas[i, 0]), float(kbs[0, j]))
            assert float(one.lower) == pytest.approx(cv.lower[i, j], abs=1e-11)
            assert float(one.upper) == pytest.approx(cv.upper[i, j], abs=1e-11)
    # a stiffer hinge narrows the unstable range
    assert np.all(np.diff(cv.lower, axis=1) > 0) and np.all(np.diff(cv.upper, axis=1) <= 0)
    assert np.all(cv.n_intervals == 1)
    # lambda(pi) vanishes at both ends
    for i, j in ((0, 1), (1, 2)):
        for v in (cv.lower[i, j], cv.upper[i, j]):
            if (i == 2) or cv.upper_at_depinning[i, j]:
                continue
            k1, k2, _ = vertical_array_stiffness(v, D, float(alphas[i, 0]))
            assert kbs[0, j] + 2 * (k1 + k2) == pytest.approx(0.0, abs=1e-7)


# ------------------------------------------------------------------------------------------
# every Bloch mode: which one goes unstable first (soft hinges: the uniform tilt)
# ------------------------------------------------------------------------------------------
F32 = 2 * np.pi * np.arange(1, 33) / 32  # the stability scene's grid for 32 plates


def test_softest_mode_is_a_band_end_set_by_the_sign_of_k1():
    """lambda(f) = k_b + 2 k2 - 2 k1 cos f: minimum at f = pi if k1 < 0, at f = 0 if k1 > 0."""
    V = np.linspace(0.05, 1.09, 300)
    k1, k2, _ = vertical_array_stiffness(V, D, ALPHA)
    assert (k1 > 0).any() and (k1 < 0).any()  # both regimes occur on the wet range
    f_fine = np.linspace(0.0, np.pi, 721)
    for k_b in (0.1, 1.0, KB):
        _, lam = bloch_eigenvalues(V, D, ALPHA, k_b, f=f_fine)
        soft = softest_bloch_mode(V, D, ALPHA, k_b)
        np.testing.assert_allclose(soft.eigenvalue, lam.min(axis=1), rtol=1e-12, atol=1e-11)
        np.testing.assert_array_equal(soft.f, np.where(k1 > 0, 0.0, np.pi))
        np.testing.assert_allclose(lam[:, -1] - lam[:, 0], 4 * k1, rtol=1e-12, atol=1e-10)  # band width
        # the 2N allowed wavenumbers contain 0 and pi: same verdict
        on_grid = softest_bloch_mode(V, D, ALPHA, k_b, f=F32)
        np.testing.assert_array_equal(on_grid.eigenvalue, soft.eigenvalue)
        np.testing.assert_array_equal(on_grid.f, soft.f)
    assert bloch_mode_name(0.0) == bloch_mode_name(2 * np.pi) == "uniform tilt"
    assert bloch_mode_name(np.pi) == bloch_mode_name(-np.pi) == "dimer"
    assert bloch_mode_name(np.nan) == "none" and "wavelength 4 plates" in bloch_mode_name(np.pi / 2)


def test_colleague_numbers_uniform_tilt_at_k_b_0_088():
    """The extreme-value report: lambda(0) = -1.6 at V/d = 0.95 and -0.38 at 0.99 (k_b = 0.088)."""
    soft = softest_bloch_mode([0.95, 0.99], D, ALPHA, 0.088)
    np.testing.assert_allclose(soft.eigenvalue, [-1.626, -0.384], atol=2e-3)
    np.testing.assert_array_equal(soft.f, 0.0)
    # ... where the f = pi check alone says stable
    _, lam_pi = bloch_eigenvalues([0.95, 0.99], D, ALPHA, 0.088, f=np.pi)
    assert np.all(lam_pi > 0)


@pytest.mark.parametrize("alpha_deg", [5.0, 10.0, 20.0, 40.0])
def test_uniform_tilt_stable_at_every_volume_iff_k_b_above_2_cos_alpha_plus_d_sin_alpha(alpha_deg):
    """The bound of the derivation is sharp: the last slid state below depinning (L -> 1)."""
    a = np.deg2rad(alpha_deg)
    bound = 2 * np.cos(a) + D * np.sin(a)
    assert int(critical_volumes(D, a, 1.001 * bound, f=0.0).n_intervals) == 0
    cv = critical_volumes(D, a, 0.999 * bound, f=0.0)
    assert int(cv.n_intervals) == 1 and bool(cv.upper_at_depinning) and float(cv.upper_mode_f) == 0.0
    # its lower end: lambda(0) = k_b - 2 (L cos a + (d/2) sin a) = 0 on the slid branch
    L = (0.999 * bound - D * np.sin(a)) / (2 * np.cos(a))
    V = L + D * np.tan(a) / 4 - D * (np.pi - 2 * a) / (8 * np.cos(a) ** 2)  # corrected Eq. down_V
    assert float(cv.lower) == pytest.approx(V, abs=1e-9)


def _pinned_V_over_d(beta):
    """Eq. pin_V_sym: V/d = 1 - (d/4) (beta csc^2 beta - cot beta)."""
    return 1 - D / 4 * (beta / np.sin(beta) ** 2 - 1 / np.tan(beta))


def _dimer_threshold_pinned(k_b):
    """V*/d of the dimer mode from the printed closed form Eq. pin_k1k2 (not the model's
    moments): lambda(pi) = k_b + 2 (k1 + k2) = 0 on the pinned branch, solved in beta."""
    from scipy.optimize import brentq

    def lam(beta):
        k1, k2 = pinned_closed_form_k1k2(np.array([beta]), D)
        return k_b + 2 * (float(k1[0]) + float(k2[0]))

    beta = brentq(lam, 1e-3, 0.5 * np.pi - ALPHA - 1e-9, xtol=1e-14, rtol=1e-14)
    return float(_pinned_V_over_d(beta))


def _dimer_threshold_slid(k_b):
    """Lower threshold of the dimer mode on the slid branch from our closed forms
    (slid_closed_form_k1k2, corrected Eq. down_V), solved in the wetted length L."""
    from scipy.optimize import brentq

    def lam(L):
        k1, k2 = slid_closed_form_k1k2(L, D, ALPHA)
        return k_b + 2 * (float(k1) + float(k2))

    L = brentq(lam, 1e-6, 1.0, xtol=1e-14, rtol=1e-14)
    return L + D * np.tan(ALPHA) / 4 - D * (np.pi - 2 * ALPHA) / (8 * np.cos(ALPHA) ** 2)


@pytest.mark.parametrize("k_b, lower_is_touchdown, lower_f", [
    (0.1, True, 0.0),            # unstable down to touchdown
    (1.0, False, np.pi),
])
def test_soft_hinges_go_unstable_to_the_uniform_tilt_first(k_b, lower_is_touchdown, lower_f):
    """Thresholds of the model (implemented moments) against closed forms derived here."""
    cv = critical_volumes(D, ALPHA, k_b)
    dimer = critical_volumes(D, ALPHA, k_b, f=np.pi)
    assert float(dimer.upper) == pytest.approx(_dimer_threshold_pinned(k_b), abs=1e-9)
    assert float(dimer.upper_mode_f) == np.pi
    assert float(cv.upper_mode_f) == 0.0 and bloch_mode_name(cv.upper_mode_f) == "uniform tilt"
    assert not bool(cv.upper_at_depinning) and int(cv.n_intervals) == 1
    # closed form: pinned, lambda(0) = k_b - 2 sin(beta) = 0, V/d = 1 - (d/4) g(beta)
    beta = np.arcsin(k_b / 2)
    assert float(cv.upper) == pytest.approx(float(_pinned_V_over_d(beta)), abs=1e-9)
    _, lam = bloch_eigenvalues(float(cv.upper), D, ALPHA, k_b, f=np.array([0.0, np.pi]))
    assert lam[0] == pytest.approx(0.0, abs=1e-8) and lam[1] > 1.0
    # between the two thresholds: unstable to the uniform tilt although lambda(pi) > 0
    V = np.linspace(float(dimer.upper) + 2e-3, float(cv.upper) - 1e-4, 25)
    soft = softest_bloch_mode(V, D, ALPHA, k_b, f=F32)
    assert np.all(soft.eigenvalue < 0) and np.all(soft.f == 0.0)
    _, lam_pi = bloch_eigenvalues(V, D, ALPHA, k_b, f=np.pi)
    assert np.all(lam_pi > 0)
    # just above V*: stable to every mode
    assert float(softest_bloch_mode(float(cv.upper) + 1e-4, D, ALPHA, k_b).eigenvalue) > 0
    # the lower end and its mode (slid, near touchdown k1 > 0: the uniform tilt again for k_b = 0.1)
    expect_lower = float(touchdown_volume(D, ALPHA)) if lower_is_touchdown else _dimer_threshold_slid(k_b)
    assert float(cv.lower) == pytest.approx(expect_lower, abs=1e-9)
    assert float(cv.lower_mode_f) == lower_f
    # the scene's grid of 2N allowed wavenumbers gives the same thresholds and modes
    for a, b in zip(critical_volumes(D, ALPHA, k_b, f=F32), cv):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("k_b", [KB, 13.2392, 13.4823])  # reference, default config, Eq. k as printed
def test_paper_parameters_only_the_dimer_mode_matters(route, k_b):
    """For the paper's stiff hinges the all-mode thresholds are bit for bit the f = pi ones."""
    cv = critical_volumes(D, ALPHA, k_b, route=route)
    dimer = critical_volumes(D, ALPHA, k_b, route=route, f=np.pi)
    for a, b in zip(cv, dimer):
        np.testing.assert_array_equal(a, b)
    assert float(cv.upper_mode_f) == np.pi and float(cv.lower_mode_f) == np.pi
    assert bloch_mode_name(cv.upper_mode_f) == "dimer"
    ref = REF["V_star_over_d"]
    assert float(cv.upper) == pytest.approx(ref["value"], abs=ref["tolerance"] if k_b != 13.2392 else 1e-4)
    # the uniform tilt is stable at every volume (k_b > 2 cos(alpha) + d sin(alpha))
    assert int(critical_volumes(D, ALPHA, k_b, route=route, f=0.0).n_intervals) == 0


def _fd_hessian_total_energy(model, V_over_d, h):
    """Central-difference Hessian of E_total at the vertical state (all perturbations at once)."""
    n = model.n
    eye = np.eye(n)
    signs = ((1, 1), (1, -1), (-1, 1), (-1, -1))
    theta = np.array([0.5 * np.pi + h * (si * eye[i] + sj * eye[j])
                      for i in range(n) for j in range(n) for si, sj in signs])
    E = model.energy(theta, np.full(theta.shape, V_over_d * D)).reshape(n, n, 4)
    H = (E[..., 0] - E[..., 1] - E[..., 2] + E[..., 3]) / (4 * h * h)
    return 0.5 * (H + H.T)


@pytest.mark.parametrize("n", [4, 8])
@pytest.mark.parametrize("k_b", [0.1, 1.0])
def test_bloch_eigenvalues_are_the_fd_hessian_of_the_total_energy(n, k_b):
    """Independent route: E_total of an n-plate periodic array (lamellae_dynamics.ArrayModel),
    differentiated twice numerically (Richardson-extrapolated central differences), has the
    Bloch eigenvalues lambda(2 pi m / n); its lowest eigenvector is the mode named by the verdict."""
    model = ArrayModel(n=n, d=D, alpha=ALPHA, k_b=k_b)
    f = 2 * np.pi * np.arange(n) / n
    cv = critical_volumes(D, ALPHA, k_b)
    for V_over_d in (0.5, 0.95, 0.99):  # slid (dimer unstable), pinned (tilt unstable), near flat
        h = 1e-4
        H = (4 * _fd_hessian_total_energy(model, V_over_d, h / 2) - _fd_hessian_total_energy(model, V_over_d, h)) / 3
        w, vec = np.linalg.eigh(H)
        _, lam = bloch_eigenvalues(V_over_d, D, ALPHA, k_b, f=f)
        np.testing.assert_allclose(w, np.sort(lam), atol=1e-5)
        soft = softest_bloch_mode(V_over_d, D, ALPHA, k_b, f=f)
        assert w[0] == pytest.approx(float(soft.eigenvalue), abs=1e-5)
        v = vec[:, 0] / vec[0, 0]
        shape = np.ones(n) if float(soft.f) == 0.0 else np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
        np.testing.assert_allclose(v, shape, atol=1e-4)
        # the verdict agrees with the critical volumes
        assert (w[0] < 0) == bool(cv.lower < V_over_d < cv.upper)
    # the cases of the verdict that this test is about
    assert float(softest_bloch_mode(0.95, D, ALPHA, k_b).f) == 0.0
    assert float(softest_bloch_mode(0.5, D, ALPHA, k_b).f) == np.pi


# ------------------------------------------------------------------------------------------
# supercritical dimer bifurcation
# ------------------------------------------------------------------------------------------
def test_dimer_cubic_coefficient_is_positive_and_fit_is_converged():
    V_star = float(critical_volumes(D, ALPHA, KB).upper)
    g, linear, phi_used = dimer_cubic_coefficient(V_star, D, ALPHA)
    # independent route: c dphi/dt = -k_b phi + M(phi) = -lambda phi - g phi^3 (Eq. critical_dynamics),
    # so g = -(d3M/dphi3)(0)/6 with M the moment on the plate at pi/2 + phi of the alternating state,
    # here by central differences of the numpy meniscus (plate_moments), Richardson-extrapolated twice
    from elastocap.lamellae.meniscus import MeniscusTolerances

    tight = MeniscusTolerances(root_tol=1e-15)

    def M(phi):
        return plate_moments(np.array([np.pi / 2 - phi, np.pi / 2 + phi]), np.full(2, V_star * D), D, ALPHA,
                             tight)[0][1]

    def third(h):
        return (M(2 * h) - 2 * M(h) + 2 * M(-h) - M(-2 * h)) / (2 * h**3)

    r1 = [(4 * third(h / 2) - third(h)) / 3 for h in (1e-3, 5e-4)]
    g_fd = -(16 * r1[1] - r1[0]) / 15 / 6
    ref = REF["dimer_cubic_coefficient_alpha10"]
    assert float(g) == pytest.approx(g_fd, rel=ref["tolerance"])
    assert ref["value"] == pytest.approx(g_fd, rel=ref["tolerance"])  # the number the yaml quotes
    assert g > 0  # supercritical, as the paper states
    assert float(linear) == pytest.approx(KB, rel=1e-8)  # -2 (k1 + k2) = k_b at V*
    g2, _, _ = dimer_cubic_coefficient(V_star, D, ALPHA, phi_max=float(phi_used) / 2)
    assert float(g2) == pytest.approx(float(g), rel=1e-6)
    # dimer_moment is the plate moment of the alternating periodic state
    phi = 1e-3
    M, _ = plate_moments(np.array([np.pi / 2 - phi, np.pi / 2 + phi]), np.full(2, V_star * D), D, ALPHA)
    assert float(dimer_moment(phi, V_star, D, ALPHA)) == pytest.approx(M[1], rel=1e-13)
    assert M[0] == pytest.approx(-M[1], rel=1e-12)


def test_dimer_branch_is_supercritical_sqrt():
    V_star = float(critical_volumes(D, ALPHA, KB).upper)
    dV = np.array([1e-5, 4e-5, 1.6e-4])
    V = V_star - dV
    asym = dimer_asymptotic_amplitude(V, D, ALPHA, KB, V_star_over_d=V_star)
    exact = dimer_equilibrium_amplitude(V, D, ALPHA, KB)
    # phi ~ sqrt(V* - V): quadrupling the distance doubles the amplitude
    np.testing.assert_allclose(asym[1:] / asym[:-1], 2.0, rtol=2e-3)
    np.testing.assert_allclose(exact, asym, rtol=0.02)
    assert np.all(np.diff(np.abs(exact / asym - 1)) > 0)  # asymptotics better closer to V*
    # no branch above V*
    assert float(dimer_equilibrium_amplitude(V_star + 1e-3, D, ALPHA, KB)) == 0.0
    assert float(dimer_asymptotic_amplitude(V_star + 1e-3, D, ALPHA, KB, V_star_over_d=V_star)) == 0.0


def test_gradient_flow_sign_decreases_energy():
    """tau dtheta/dt = -(theta - pi/2) + M/k_b is the gradient flow of the total energy."""
    rng = np.random.default_rng(1)
    theta = np.pi / 2 + 0.01 * rng.standard_normal(8)
    V = np.full(8, 0.8 * D)

    def total(th):
        cells = cell_state(th, np.roll(th, -1), V, D, ALPHA)
        return 0.5 * KB * np.sum((th - np.pi / 2) ** 2) + np.sum(cells.energy)

    M, _ = plate_moments(theta, V, D, ALPHA)
    rate = -(theta - np.pi / 2) + M / KB
    dt = 1e-7
    dE = total(theta + dt * rate) - total(theta - dt * rate)
    assert dE / (2 * dt) == pytest.approx(-KB * np.sum(rate**2), rel=1e-5)
    assert dE < 0


@pytest.mark.parametrize("f", [2 * np.pi / 3, np.pi / 2])
def test_thresholds_of_an_interior_wavenumber_solve_eq_eigenvalues(f):
    """critical_volumes for a wavenumber inside the band (not a band end): at each threshold
    lambda(f) = k_b + 2 k2 - 2 k1 cos f (Eq. eigenvalues) vanishes, with k1, k2 of the model's
    vertical cell (found by the mutation probe: that branch was untested)."""
    cv = critical_volumes(D, ALPHA, KB, f=f)
    assert int(cv.n_intervals) >= 1
    for v in (float(cv.lower), float(cv.upper)):
        if bool(cv.upper_at_depinning) and v == float(cv.upper):
            continue
        k1, k2, _ = vertical_array_stiffness(v, D, ALPHA)
        assert KB + 2 * float(k2) - 2 * float(k1) * np.cos(f) == pytest.approx(0.0, abs=1e-6)
