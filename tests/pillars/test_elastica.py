"""Tests of elastocap.pillars.elastica: the pillar elastica with a horizontal tip force (Eq. 2Drod).

Reference values of the paper live in data/reference/elastica.yaml.  Independent routes:
closed form (Carlson) vs Legendre form vs solve_ivp shooting vs the weakly nonlinear series
(derived by hand in docs/errata/derived-and-elastica.md) vs the energy (Castigliano) identity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pint
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from elastocap import derived as d
from elastocap.pillars import elastica as el

from elastocap.errors import PhysicalLimitError

ureg = pint.UnitRegistry()
Q = ureg.Quantity

REFERENCE = yaml.safe_load(
    (Path(__file__).resolve().parents[2] / "data" / "reference" / "elastica.yaml").read_text())

TOL = el.DEFAULT_TOLERANCES
# paper pillars (Sec. III.A)
R, L_PILLAR, D_PILLAR, E_PILLAR = Q(150, "nm"), Q(4.5, "um"), Q(2, "um"), Q(0.2, "GPa")


@pytest.fixture(scope="module")
def table() -> el.ElasticaTable:
    return el.ElasticaTable()


# ----------------------------------------------------------------------------------------------
# Eq. 2Drod as printed
# ----------------------------------------------------------------------------------------------
def test_printed_eq_2Drod_coefficient_is_not_a_bending_stiffness():
    printed = np.pi / 4 * R**2 * E_PILLAR
    correct = np.pi * E_PILLAR * R**4 / 4
    assert printed.check("[force]")
    assert not printed.check("[force]*[length]**2")
    assert correct.check("[force]*[length]**2")
    assert (d.pillar_area_moment(R) * E_PILLAR).check("[force]*[length]**2")
    ref = REFERENCE["eq_2Drod_bending_coefficient_nanopillar"]
    assert printed.to(ref["units"]).magnitude == pytest.approx(ref["value"], rel=ref["tolerance"])
    assert correct.to("N*m**2").magnitude == pytest.approx(7.952156e-20, rel=1e-6)


def test_printed_geometry_of_vertical_pillar():
    """|X| = int cos and h = int sin (as printed) fail for the straight pillar (vartheta = 0)."""
    vartheta = lambda s: 0.0
    printed_X = quad(lambda s: np.cos(vartheta(s)), 0, 1)[0]
    printed_h = quad(lambda s: np.sin(vartheta(s)), 0, 1)[0]
    refX, refh = REFERENCE["tip_displacement_of_vertical_pillar"], REFERENCE["tip_height_of_vertical_pillar"]
    assert printed_X == pytest.approx(refX["value"], abs=refX["tolerance"])
    assert printed_h == pytest.approx(refh["value"], abs=refh["tolerance"])
    X, h, th = el.elastica_exact(0.0)
    assert float(X) == refX["computed"] and float(h) == refh["computed"] and float(th) == 0.0
    assert not refX["reproduced"] and not refh["reproduced"]


def test_moment_balance_sign_small_deflection():
    """EI theta'' + F cos(theta) = 0 gives the classical cantilever X = F L^3/(3EI)."""
    f = 1e-3
    X_s, h_s, th_s = el.elastica_shooting(f)
    assert float(X_s) == pytest.approx(f / 3, rel=1e-6)
    assert float(th_s) == pytest.approx(f / 2, rel=1e-6)  # tip slope F L^2 / (2 EI)


# ----------------------------------------------------------------------------------------------
# limits and series
# ----------------------------------------------------------------------------------------------
def test_small_deflection_limit_and_dimensional_stiffness():
    X = np.array([1e-8, 1e-6, 1e-5])
    f, h, th = el.elastica_exact_inverse(X)
    ref = REFERENCE["small_deflection_stiffness"]
    assert np.allclose(f / X, ref["computed"], rtol=ref["tolerance"], atol=0)
    assert ref["computed"] == el.SMALL_DEFLECTION_STIFFNESS == ref["value"]
    # dimensional: 3 EI/L^3 is Appendix D's 3 pi E R^4 / (4 L^3)
    EI = E_PILLAR * d.pillar_area_moment(R)
    X_dim = Q(1e-6, "") * L_PILLAR
    F_dim = float(el.elastica_exact_inverse(1e-6)[0]) * EI / L_PILLAR**2
    assert F_dim.check("[force]")
    k = d.pillar_bending_stiffness(E_PILLAR, R, L_PILLAR)
    assert (F_dim / X_dim).to("N/m").magnitude == pytest.approx(k.to("N/m").magnitude, rel=1e-11)


@pytest.mark.parametrize("X", [1e-3, 1e-2, 3e-2])
def test_weakly_nonlinear_series(X):
    """force = 3X + 108/35 X^3 + O(X^5), h = 1 - 3/5 X^2 + O(X^4) (perturbation, errata §E2)."""
    f, h, th = el.elastica_exact_inverse(X)
    assert abs(float(f) - (3 * X + 108 / 35 * X**3)) <= 4.0 * X**5
    assert abs(float(h) - (1 - 0.6 * X**2)) <= 0.25 * X**4
    fx = float(f)
    assert abs(float(th) - (fx / 2 - 11 / 240 * fx**3)) <= 0.5 * fx**5


def test_large_force_asymptote():
    """X -> 1 - (2 - sqrt2)/sqrt(force) as force -> infinity (pendulum separatrix)."""
    f = np.array([100.0, 300.0])
    X, h, th = el.elastica_exact(f)
    assert np.allclose((1 - X) * np.sqrt(f), 2 - np.sqrt(2), rtol=1e-4)
    assert np.allclose(h, np.sqrt(2 * np.sin(th) / f), rtol=1e-13)


# ----------------------------------------------------------------------------------------------
# independent routes
# ----------------------------------------------------------------------------------------------
FORCES = np.array([1e-4, 1e-2, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 150.0])


def test_exact_vs_shooting():
    X, h, th = el.elastica_exact(FORCES)
    Xs, hs, ths = el.elastica_shooting(FORCES)
    assert np.allclose(Xs, X, rtol=1e-8, atol=0)
    assert np.allclose(hs, h, rtol=1e-8, atol=0)
    assert np.allclose(ths, th, rtol=1e-8, atol=0)
    assert X.max() > 0.95  # covers the table range and the fallback
    # negative force: mirror image
    Xn, hn, thn = el.elastica_shooting(-FORCES[:3])
    assert np.allclose(Xn, -X[:3], rtol=1e-8) and np.allclose(hn, h[:3], rtol=1e-8)


def test_carlson_vs_legendre():
    th = np.linspace(1e-3, np.pi / 2 - 1e-3, 200)
    a = el.elastica_from_tip_angle(th)
    b = el.elastica_from_tip_angle_legendre(th)
    for x, y in zip(a, b):
        assert np.allclose(x, y, rtol=2e-11, atol=0)


def test_castigliano_force_is_energy_derivative():
    """Castigliano: U = (1/2) int theta'^2 ds = force (sin(theta_L) - X) and force = dU/dX
    (the tip is free vertically, so the horizontal force is the conjugate of X alone)."""
    th = np.linspace(0.05, 1.5, 30)
    eps = 1e-6
    fp, Xp, _ = el.elastica_from_tip_angle(th + eps)
    fm, Xm, _ = el.elastica_from_tip_angle(th - eps)
    f, X, _ = el.elastica_from_tip_angle(th)
    U = lambda f_, X_, t_: f_ * (np.sin(t_) - X_)
    dU_dX = (U(fp, Xp, th + eps) - U(fm, Xm, th - eps)) / (Xp - Xm)
    assert np.allclose(dU_dX, f, rtol=1e-7)


def test_energy_by_quadrature_of_shooting_shape():
    """U from the closed form equals (1/2) int theta'^2 of the integrated shape."""
    from scipy.integrate import solve_ivp

    f = 5.0
    X, h, th = el.elastica_exact(f)
    sol = solve_ivp(lambda s, y: [y[1], -f * np.cos(y[0]), 0.5 * y[1] ** 2], (1.0, 0.0),
                    [float(th), 0.0, 0.0], rtol=1e-12, atol=1e-14, method="DOP853")
    U = -sol.y[2, -1]
    assert U == pytest.approx(f * (np.sin(float(th)) - float(X)), rel=1e-9)
    assert sol.y[0, -1] == pytest.approx(0.0, abs=1e-9)  # clamped base recovered


# ----------------------------------------------------------------------------------------------
# properties
# ----------------------------------------------------------------------------------------------
def test_monotone_and_bounded():
    f = np.linspace(0.0, 300.0, 3001)
    X, h, th = el.elastica_exact(f)
    assert np.all(np.diff(X) > 0) and np.all(np.diff(h) < 0) and np.all(np.diff(th) > 0)
    assert np.all(h <= 1.0) and np.all(h > 0) and np.all(X < 1.0)
    assert np.all(X**2 + h**2 <= 1.0 + 1e-15)  # chord <= arc length
    assert np.all(th < np.pi / 2)


@settings(max_examples=60, deadline=None)
@given(X=st.floats(0.0, 0.965))
def test_inverse_round_trip(X):
    f, h, th = el.elastica_exact_inverse(X)
    X2, h2, th2 = el.elastica_exact(f)
    assert float(X2) == pytest.approx(X, rel=1e-11, abs=1e-300)
    # h = 1 - X^2-ish is ill-conditioned near the range limit X -> 0.97 (the tip angle runs out
    # of double precision there): 1.5e-11 was observed at X = 0.961
    assert float(h2) == pytest.approx(float(h), rel=1e-10)
    assert float(th2) == pytest.approx(float(th), rel=1e-11, abs=1e-300)


@settings(max_examples=40, deadline=None)
@given(f=st.floats(-350.0, 350.0))
def test_symmetry(f):
    X, h, th = el.elastica_exact(f)
    Xm, hm, thm = el.elastica_exact(-f)
    assert float(Xm) == -float(X) and float(hm) == float(h) and float(thm) == -float(th)


def test_range_limits():
    with pytest.raises(PhysicalLimitError):
        el.elastica_exact_inverse(0.975)
    with pytest.raises(PhysicalLimitError):
        el.elastica_exact(400.0)
    with pytest.raises(PhysicalLimitError):
        el.elastica_from_tip_angle(np.pi / 2)
    with pytest.raises(ValueError):
        el.elastica_exact_inverse(np.nan)


# ----------------------------------------------------------------------------------------------
# table
# ----------------------------------------------------------------------------------------------
def test_table_error_below_stated_bound(table):
    assert table.interpolation_error < 1e-10
    assert table.derivative_error < 2e-8
    rng = np.random.default_rng(12345)
    X = np.concatenate([rng.uniform(0.0, table.X_max, 4000), rng.uniform(0.0, 0.05, 500),
                        rng.uniform(table.X_max - 0.02, table.X_max, 500), [0.0, table.X_max]])
    g, h, dF, dh = el._exact_ratio_and_height(X, TOL, derivatives=True)
    F_tab, h_tab = table.force(X), table.height(X)
    nz = X > 0
    assert np.max(np.abs(F_tab[nz] / (g[nz] * X[nz]) - 1)) <= table.interpolation_error
    assert np.max(np.abs(h_tab / h - 1)) <= table.interpolation_error
    assert np.max(np.abs(table.dforce_dX(X) / dF - 1)) <= table.derivative_error
    assert np.max(np.abs(table.dheight_dX(X) - dh)) <= table.derivative_error


def test_table_fourth_order_convergence():
    sizes = np.array([32, 64, 128])
    tol = el.ElasticaTolerances(table_target_error=1.0)  # no automatic refinement
    errs = [el.ElasticaTable(n=int(n), tol=tol).measured.force for n in sizes]
    rate = np.polyfit(np.log(1.0 / sizes), np.log(errs), 1)[0]
    assert 3.6 < rate < 4.4


def test_table_refines_to_target():
    tol = el.ElasticaTolerances(table_target_error=1e-10)
    t = el.ElasticaTable(n=64, tol=tol)
    assert t.n > 64 and max(t.measured.force, t.measured.height) <= 1e-10


def test_table_symmetry_and_small_X(table):
    X = np.array([0.0, 1e-9, 1e-3, 0.2])
    assert np.allclose(table.force(-X), -table.force(X), rtol=0, atol=0)
    assert np.array_equal(table.height(-X), table.height(X))
    assert table.force(0.0) == 0.0 and table.height(0.0) == 1.0
    assert table.dforce_dX(0.0) == pytest.approx(3.0, rel=1e-12)
    assert table.dheight_dX(0.0) == 0.0


def test_table_fallback_beyond_X_max(table):
    X = np.array([0.5, 0.955, 0.965])
    f_exact = el.elastica_exact_inverse(X)[0]
    assert np.allclose(table.force(X), f_exact, rtol=1e-12)
    with pytest.raises(PhysicalLimitError):
        table.force(0.98)


# ----------------------------------------------------------------------------------------------
# pillar interface
# ----------------------------------------------------------------------------------------------
def test_tip_force_and_height_vectorised(table):
    rng = np.random.default_rng(7)
    Xv = rng.uniform(-0.6, 0.6, (14, 14, 2))
    Xv[0, 0] = 0.0
    F_t, h_t = el.tip_force_and_height(Xv, table)
    F_e, h_e = el.tip_force_and_height(Xv)
    assert F_t.shape == (14, 14, 2) and h_t.shape == (14, 14)
    r = np.linalg.norm(Xv, axis=-1)
    # parallel to X with magnitude force(|X|)
    cross = F_e[..., 0] * Xv[..., 1] - F_e[..., 1] * Xv[..., 0]
    assert np.allclose(cross, 0.0, atol=1e-14)
    assert np.allclose(np.linalg.norm(F_e, axis=-1), el.elastica_exact_inverse(r)[0], rtol=1e-13)
    assert np.all(np.sum(F_e * Xv, axis=-1) >= 0)
    assert np.allclose(F_t, F_e, rtol=table.interpolation_error, atol=0)
    assert np.allclose(h_t, h_e, rtol=table.interpolation_error, atol=0)
    assert np.array_equal(F_t[0, 0], [0.0, 0.0]) and h_t[0, 0] == 1.0
    with pytest.raises(ValueError):
        el.tip_force_and_height(np.zeros((3, 3)), table)


def test_tip_force_jacobian(table):
    rng = np.random.default_rng(3)
    Xv = rng.uniform(-0.5, 0.5, (20, 2))
    J, gh = el.tip_force_jacobian(Xv, table)
    J_e, gh_e = el.tip_force_jacobian(Xv)
    eps = 1e-6
    for j in range(2):
        dX = np.zeros(2)
        dX[j] = eps
        Fp, hp = el.tip_force_and_height(Xv + dX)
        Fm, hm = el.tip_force_and_height(Xv - dX)
        assert np.allclose(J_e[..., :, j], (Fp - Fm) / (2 * eps), rtol=1e-7, atol=1e-8)
        assert np.allclose(gh_e[..., j], (hp - hm) / (2 * eps), rtol=1e-7, atol=1e-8)
    # entries: g (value error) and (dforce/dr - g) u u (derivative error); bound by the matrix scale
    scale = np.max(np.abs(J_e), axis=(-2, -1), keepdims=True)
    assert np.all(np.abs(J - J_e) <= 2 * table.derivative_error * scale)
    J0, g0 = el.tip_force_jacobian(np.zeros((1, 2)), table)
    assert np.allclose(J0, 3.0 * np.eye(2), rtol=1e-12) and np.all(g0 == 0.0)


def test_bundling_range_covered(table):
    """Neighbouring tips meet at |X| ~ D/(2L) = 0.22 for the paper's pillars: well inside."""
    X_bundle = (D_PILLAR / (2 * L_PILLAR)).to("").magnitude
    assert X_bundle == pytest.approx(2 / 9)
    assert table.X_max > 4 * X_bundle
    f = float(table.force(X_bundle))
    assert 3 * X_bundle < f < 3 * X_bundle * 1.2  # ~5 % stiffening at bundling


# (the wall time of tip_force_and_height / tip_force_jacobian for 196 pillars is a benchmark:
# benchmarks/bench_elastica.py, with the table's error beside it)
