"""Linear stability of the vertical pillar array (elastocap.pillars.stability)."""

import numpy as np
import pytest

from elastocap.pillars.interface import InterfaceSolverSettings, PillarArray, flat_volume
from elastocap.pillars.stability import (bending_stiffness, critical_volume,
                                         dimer_patterns, elastic_stiffness_factor,
                                         primary_mode, stability_spectrum,
                                         tip_force_jacobian)

A22 = PillarArray(2, 2)
VF = flat_volume(A22)
S = InterfaceSolverSettings(mesh_size=0.25, min_tip_segments=16, element_order=2)
PAPER = bending_stiffness(E=0.2e9, R=150e-9, L=4.5e-6, D=2e-6, sigma=0.022)


def test_paper_groups():
    assert PAPER["rho"] == pytest.approx(0.075)
    assert PAPER["ell"] == pytest.approx(2.25)
    # EI = E pi R^4 / 4 = 7.952e-20 N m^2 ; B = EI / (L^2 sigma D)
    assert PAPER["EI"] == pytest.approx(0.2e9 * np.pi * (150e-9) ** 4 / 4)
    assert PAPER["B"] == pytest.approx(0.08925, rel=1e-3)
    assert PAPER["k_b"] == pytest.approx(3 * PAPER["B"] / 2.25)
    assert PAPER["k_b"] == pytest.approx(0.1190, rel=1e-3)
    value, _ = elastic_stiffness_factor()
    assert value == pytest.approx(3.0, rel=1e-6)


def test_dimer_patterns_orthonormal():
    P = dimer_patterns(PillarArray(4, 2))
    np.testing.assert_allclose(P @ P.T, np.eye(2), atol=1e-14)


def test_jacobian_flat_state_is_zero():
    jac = tip_force_jacobian(A22, VF, 0.0, S)
    assert np.abs(jac["J_capillary"]).max() < 1e-8


def test_jacobian_symmetry_and_modes():
    v = 0.95
    sp = stability_spectrum(A22, v * VF, PAPER["k_b"], S)
    J = sp["jacobian"]["J_capillary"]
    assert sp["jacobian"]["asymmetry"] < 1e-6 * np.abs(J).max()
    # capillarity destabilises: J_sigma positive semi-definite at V < V_flat
    assert sp["capillary_eigenvalues"].min() > -1e-8
    # translation-like row sums: every tip's force depends on the others (long range)
    assert np.abs(J[0, 2]) > 1e-4
    pm = primary_mode(A22, v * VF, PAPER["k_b"], S, spectrum=sp)
    assert pm["unstable"]
    assert pm["multiplicity"] == 2            # x- and y-dimers, degenerate by symmetry
    assert pm["dimer_overlap"] > 1 - 1e-8     # the eigenspace is spanned by the dimers
    assert pm["quadrimer_in_eigenspace"] > 1 - 1e-8  # so the fourfold mode is in it
    np.testing.assert_allclose(pm["dimer_rayleigh"][0], pm["eigenvalue"], rtol=1e-8)


def test_stable_near_flat_volume():
    sp = stability_spectrum(A22, 0.985 * VF, PAPER["k_b"], S)
    assert sp["eigenvalues"].max() < 0


def test_critical_volume_paper_parameters():
    coarse = InterfaceSolverSettings(mesh_size=0.3, min_tip_segments=8)
    r = critical_volume(A22, PAPER["k_b"], coarse, bracket=(0.96, 0.97), xtol=5e-4)
    # measured 0.9654 (default preset), 0.9655 (accurate); existence limit ~0.94
    assert 0.962 < r["volume_fraction"] < 0.969
    with pytest.raises(ValueError):
        critical_volume(A22, PAPER["k_b"], coarse, bracket=(0.975, 0.985))


def test_reference_yaml_groups():
    from pathlib import Path

    import yaml
    ref = yaml.safe_load((Path(__file__).resolve().parents[2] / "data" / "reference"
                          / "pillars.yaml").read_text())
    for key, ours in (("tip_radius_rho", PAPER["rho"]), ("pillar_length_ell", PAPER["ell"]),
                      ("elastocapillary_group_B", PAPER["B"]),
                      ("vertical_bending_stiffness_k_b", PAPER["k_b"])):
        assert ref[key]["computed"] == pytest.approx(ours, rel=1e-6), key
    for key in ("volume_fraction_fig6b_vertical_2x2", "volume_fraction_fig6dg_14x14",
                "volume_fraction_fig7b_10x16"):
        v = ref[key]["value"]
        assert v < ref["existence_limit_vertical_lower"]["computed"]
        assert ref[key]["reproduced"] is False


def test_paper_volume_has_no_pinned_vertical_surface():
    from elastocap.errors import NoPinnedSurfaceError
    from elastocap.pillars.interface import solve_interface
    with pytest.raises(NoPinnedSurfaceError):
        solve_interface(A22, np.zeros((4, 2)), A22.pillar_length, 0.85 * VF, S)


def test_elastic_forces_and_heights_units():
    from elastocap.pillars.stability import elastic_forces_and_heights
    X = np.zeros((4, 2))
    X[1] = [1e-4, 0.0]
    F, h = elastic_forces_and_heights(A22, X, PAPER["B"])
    # small deflection: F = k_b X (units sigma D), h = ell
    assert F[1, 0] == pytest.approx(PAPER["k_b"] * 1e-4, rel=1e-6)
    assert np.abs(F[[0, 2, 3]]).max() == 0.0
    np.testing.assert_allclose(h, A22.pillar_length, rtol=1e-8)


def test_elastic_stiffness_factor_is_the_cantilever_3_and_a_broken_elastica_fails_loudly(monkeypatch):
    """dF/dX = 3 EI/L^3 at X = 0 (linear cantilever: tip deflection F L^3 / (3 EI)); when the
    elastica fails the error is raised, not replaced by the textbook 3 (issue #18, item 1)."""
    import elastocap.pillars.elastica as el
    from elastocap.errors import ConvergenceError, ElastocapError

    # independent route: Euler-Bernoulli cantilever, w'' = F (1 - s) (units EI, L), w(1) = F/3
    s = np.linspace(0.0, 1.0, 2001)
    curv = 1.0 - s
    slope = np.concatenate([[0.0], np.cumsum(0.5 * (curv[1:] + curv[:-1]) * np.diff(s))])
    tip = np.sum(0.5 * (slope[1:] + slope[:-1]) * np.diff(s))
    value, source = elastic_stiffness_factor()
    assert value == pytest.approx(1.0 / tip, rel=1e-6) and "elastica" in source

    def broken(X, *a, **k):
        raise ConvergenceError("elastica table failed")

    monkeypatch.setattr(el, "tip_force_jacobian", broken)
    with pytest.raises(ElastocapError, match="elastica table failed"):
        elastic_stiffness_factor()
    monkeypatch.setattr(el, "tip_force_jacobian", lambda X, *a, **k: (np.full((1, 2, 2), np.nan), None))
    with pytest.raises(ConvergenceError, match="finite positive"):
        elastic_stiffness_factor()
