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


def _energy_route_capillary_stiffness(settings, v, deltas=(2e-3, 1e-3)):
    """Independent route to the dimer eigenvalue of J_sigma: at fixed volume the force is
    minus the derivative of the interface area, so J_sigma = -Hess(area) and, the x-dimer
    pattern p being an eigenvector (square symmetry), its eigenvalue is -d2 A(s p)/ds2 at s = 0.
    Central second differences of the area of the surface with all tips moved along p (mesh
    moved smoothly with them), Richardson-extrapolated over two steps."""
    from elastocap.pillars.mesh import make_mesh, moved_mesh, pillar_bases
    from elastocap.pillars.interface import solve_interface

    X0, h = np.zeros((4, 2)), np.full(4, A22.pillar_length)
    mesh0 = make_mesh(A22, X0, settings, symmetric=True)
    centres = pillar_bases(A22)
    P = dimer_patterns(A22)[0].reshape(4, 2)
    base = solve_interface(A22, X0, h, v * VF, settings, mesh=mesh0)

    def area(s):
        return solve_interface(A22, s * P, h, v * VF, settings, initial=base,
                               mesh=moved_mesh(mesh0, A22, centres, s * P)).area

    est = [-(area(dl) - 2.0 * base.area + area(-dl)) / dl ** 2 for dl in deltas]
    return (4.0 * est[1] - est[0]) / 3.0


def _energy_route_critical_volume(settings, volumes=(0.96, 0.965, 0.97)):
    """V/V_flat where -A''(V) = k_b (quadratic through three volumes), and dlambda/dV there."""
    lam = np.array([_energy_route_capillary_stiffness(settings, v) for v in volumes])
    c = np.polyfit(volumes, lam - PAPER["k_b"], 2)
    roots = [r.real for r in np.roots(c) if abs(r.imag) < 1e-12 and volumes[0] <= r.real <= volumes[-1]]
    assert len(roots) == 1, (lam, roots)
    return float(roots[0]), float(np.polyval(np.polyder(c), roots[0]))


def test_critical_volume_paper_parameters():
    """Critical volume of the vertical 2x2 array (paper parameters) by two routes, to the
    tolerance the reference data state (data/reference/pillars.yaml, 1e-3):

    * energy route (this test): -d2(area)/ds2 along the dimer pattern equals k_b;
    * force route (elastocap.pillars.stability): the largest eigenvalue of the finite-
      difference Jacobian of the tip forces equals k_b, evaluated at the energy-route volume
      and moved by one secant step.

    The energy-route volume on two meshes shows it mesh-converged at that tolerance.  A
    capillary Jacobian off by 10% moves the force-route volume by 2e-3 (issue #18)."""
    import yaml
    from pathlib import Path

    ref = yaml.safe_load((Path(__file__).resolve().parents[2] / "data" / "reference"
                          / "pillars.yaml").read_text())["critical_volume_vertical_array"]
    tol = ref["tolerance"]
    coarse = InterfaceSolverSettings(mesh_size=0.3, min_tip_segments=8)
    v_energy, slope = _energy_route_critical_volume(coarse)
    v_fine, _ = _energy_route_critical_volume(S)
    assert v_fine == pytest.approx(v_energy, abs=tol / 5)  # measured 7e-5 apart
    sp = stability_spectrum(A22, v_energy * VF, PAPER["k_b"], coarse)
    lam_force = float(sp["capillary_eigenvalues"][-1])
    v_force = v_energy - (lam_force - PAPER["k_b"]) / slope
    assert v_force == pytest.approx(v_energy, abs=tol)
    # the two routes give the same stiffness up to the discretisation: the force is the exact
    # derivative of the discrete area along the mesh motion with cutoffs at the *current*
    # tip centres, the energy route differentiates along the fixed motion of the vertical
    # mesh; the two discrete Hessians differ by a mesh error that shrinks under refinement
    # (measured at V/V_flat 0.965 on this mesh refined by f = 1, 1.5, 2, 3: 1.4e-3, 4.0e-4,
    # 1.4e-4, 2.0e-4 relative, both routes converging to 0.1219-0.1220; docs/errata I5)
    assert lam_force == pytest.approx(PAPER["k_b"], rel=3e-3)
    v_energy2, _ = _energy_route_critical_volume(coarse.refined(2.0))
    sp2 = stability_spectrum(A22, v_energy2 * VF, PAPER["k_b"], coarse.refined(2.0))
    lam2 = float(sp2["capillary_eigenvalues"][-1])
    assert lam2 == pytest.approx(PAPER["k_b"], rel=5e-4)  # refined twice: 4x closer
    assert abs(lam2 / PAPER["k_b"] - 1) < abs(lam_force / PAPER["k_b"] - 1)
    # the number the reference data and the docs quote is this one
    assert ref["computed"] == pytest.approx(v_fine, abs=tol)
    coarse_fast = InterfaceSolverSettings(mesh_size=0.3, min_tip_segments=8)
    with pytest.raises(ValueError):
        critical_volume(A22, PAPER["k_b"], coarse_fast, bracket=(0.975, 0.985))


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


def _generated_existence(arrangement="vertical"):
    """The refinement study generated into docs/errata/pillars-interface.md (I4) by
    ``benchmarks/bench_interface.py --existence``: the per-level ``(f, lower, upper)`` and
    the extrapolated limits ``{side: (value, error)}``."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "errata"
            / "pillars-interface.md").read_text()
    block = text.split(f"<!-- BEGIN GENERATED: existence_{arrangement} -->")[1].split(
        "<!-- END GENERATED")[0]
    # | f | dofs | lower | its error | last solved | tip | upper | its error | CPU |
    levels = [(float(m[1]), float(m[2]), float(m[3]))
              for m in re.finditer(r"^\| ([0-9.]+) \| [0-9]+ \| ([0-9.]+) \| [^|]+\| [^|]+\| [^|]+\| "
                                   r"([0-9.]+) \|", block, re.M)]
    ext = {m[1].lower(): (float(m[2]), float(m[3])) for m in re.finditer(
        r"(Lower|Upper) limit (?:extrapolated to zero mesh size|at the finest level): \*\*([0-9.]+) \+- ([0-9.e+-]+)\*\*",
        block)}
    return levels, ext


#: the accuracy the reference data claim for an existence limit (issue #18, item 4)
EXISTENCE_CLAIM = 1e-3


@pytest.mark.parametrize("arrangement", ["vertical", "displaced"])
def test_reference_existence_limit_is_the_converged_generated_value(arrangement):
    """The generated refinement studies (vertical and displaced 2x2) converge: at least three
    levels, the lower limit moving monotonically with shrinking changes, the upper one its
    mirror 2 - lower (z -> 2 ell - z: every tip at height ell), an extrapolated limit beyond
    the finest level with a stated error within the claimed 1e-3; and
    data/reference/pillars.yaml holds the vertical one with that error as its tolerance."""
    import yaml
    from pathlib import Path

    levels, ext = _generated_existence(arrangement)
    assert len(levels) >= 3 and set(ext) == {"lower", "upper"}
    f, lo, hi = np.array(levels).T
    assert np.all(np.diff(f) > 0)
    d = np.diff(lo)
    monotone = bool(np.all(np.sign(d) == np.sign(d[0])) and np.all(np.abs(d[1:]) < np.abs(d[:-1])))
    assert monotone or arrangement == "displaced"  # vertical: lattice-symmetric meshes
    np.testing.assert_allclose(lo + hi, 2.0, atol=2e-6)  # rounding of the 6-digit table
    ref = yaml.safe_load((Path(__file__).resolve().parents[2] / "data" / "reference"
                          / "pillars.yaml").read_text())
    for side in ("lower", "upper"):
        value, err = ext[side]
        vals = lo if side == "lower" else hi
        assert err <= EXISTENCE_CLAIM
        if monotone:
            # the extrapolation lies beyond the finest level, on the side the levels move
            # to, and no farther from it than the stated error
            beyond = (value - vals[-1]) * np.sign(d[0]) * (1 if side == "lower" else -1)
            assert -1e-6 <= beyond <= err
        else:
            # no order: the finest level, and no level of the last three farther from it
            # than the stated error
            assert value == pytest.approx(vals[-1], abs=1e-6)
            assert np.max(np.abs(vals[-3:] - value)) <= err + 1e-6
        if arrangement == "vertical":
            r = ref[f"existence_limit_vertical_{side}"]
            assert r["computed"] == pytest.approx(value, abs=5e-7)  # the 6-digit rounding
            # the relative tolerance is the stated error (rounded up), not wider than the claim
            assert err <= r["tolerance"] * value <= max(1.5 * err, err + 1e-6)
            assert r["tolerance"] * value <= EXISTENCE_CLAIM


def test_existence_limit_single_mesh_reproduces_the_generated_level():
    """A fast independent recomputation of the generated study's coarsest level (vertical
    2x2, ``default`` preset, lower side only, coarser continuation steps): the limit agrees
    with the generated f = 1 row to the spread of the root fit over the continuation steps
    (measured 1.7e-6 between step 0.005 and 0.01), so the converged value it was
    extrapolated from is within the stated error plus the f = 1 row's distance to it; and
    the limit is where the surface turns vertical with the pull fraction still below 1."""
    from elastocap.pillars.interface import PRESETS, existence_limit

    levels, ext = _generated_existence("vertical")
    f, lo, _ = np.array(levels).T
    assert f[0] == 1.0
    value, err = ext["lower"]
    r = existence_limit(A22, np.zeros((4, 2)), A22.pillar_length, PRESETS["default"],
                        step=0.01, sides=("lower",))["lower"]
    assert r["reason"] == "vertical" and r["extrapolation_error"] < 1e-5
    assert r["volume_fraction"] == pytest.approx(lo[0], abs=1e-5)
    assert abs(r["volume_fraction"] - value) <= err + abs(lo[0] - value) + 1e-5
    # the fitted states approach g = pi/2 - phi = 0 linearly in V (a simple root)
    v, g = np.array(r["fit"]["volume_fraction"]), np.array(r["fit"]["angle_gap"])
    w = (g < 0.2) & (g > 0.014)
    slope = np.diff(g[w]) / np.diff(v[w])
    assert np.all(slope > 0) and slope.max() / slope.min() < 1.2
    assert r["pull_fraction"] < 1.0 and r["contact_sine"] > 0.999
