"""End-to-end: the stability and bifurcation scenes through the command line."""

import numpy as np
import pytest

from pipeline.archive import open_archive


@pytest.fixture(scope="module")
def stability(tmp_path_factory):
    from conftest import run_cli

    out = tmp_path_factory.mktemp("stability")
    r = run_cli("run", "+exp=stability", f"hydra.run.dir={out}", "solver.n_volumes=300",
                "material.alpha=10 deg", "model.hinge_shear=paper")
    assert r.returncode == 0, r.stderr
    path = r.stdout.strip().splitlines()[-1]
    ds, prov = open_archive(path)
    return ds.set_xindex("route_name"), prov, out


def test_stability_archive_is_self_describing(stability):
    ds, prov, out = stability
    for name, v in ds.variables.items():
        assert "units" in v.attrs and "long_name" in v.attrs, name
    assert prov.components == ["meniscus_full", "bloch_analysis"]
    assert "integrator" not in prov.components
    assert (out / "stability_fig3a.png").stat().st_size > 10_000
    assert (out / "stability_diagram.png").stat().st_size > 10_000


def test_stability_routes_agree_and_reproduce_v_star(stability):
    ds, _, _ = stability
    up = ds.V_star_over_d
    assert float(up.sel(route_name="model")) == pytest.approx(float(up.sel(route_name="corrected")), abs=1e-9)
    assert float(up.sel(route_name="model")) == pytest.approx(0.9393, abs=5e-5)
    # the printed closed forms change only the slid branch: same V* in the pinned regime
    assert float(up.sel(route_name="printed")) == pytest.approx(float(up.sel(route_name="model")), abs=1e-9)


def test_stability_primary_mode_is_the_dimer(stability):
    ds, _, _ = stability
    assert float(ds.primary_mode_f) == pytest.approx(np.pi)
    v = ds.primary_mode.values
    np.testing.assert_allclose(v, np.where(np.arange(v.size) % 2 == 0, 1.0, -1.0), atol=1e-8)
    lam = ds.lambda_f.sel(V_over_d=0.9, method="nearest")
    assert float(lam.f[int(np.argmin(lam.values))]) == pytest.approx(np.pi)


def test_stability_thresholds_are_sign_changes_of_lambda_pi(stability):
    ds, _, _ = stability
    m = ds.sel(route_name="model")
    lam = m.lambda_pi.values
    V = ds.V_over_d.values
    inside = (V > float(m.V_lower_over_d)) & (V < float(m.V_star_over_d))
    assert np.all(lam[inside] < 0)
    outside = ~inside & np.isfinite(lam)
    assert np.all(lam[outside] >= -1e-8)


def _mode_code(ds, name):
    """{meaning: code} of a flag variable (the threshold modes)."""
    v = ds[name]
    return dict(zip(v.attrs["flag_meanings"].split(), (int(c) for c in v.attrs["flag_values"])))


def test_stability_verdict_is_the_lowest_of_all_bloch_modes(stability):
    ds, _, out = stability
    # the verdict: min over the archived 2N wavenumbers (which contain 0 and pi)
    assert 0.0 in np.mod(ds.f.values, 2 * np.pi) and np.pi in ds.f.values
    np.testing.assert_allclose(ds.lambda_min, ds.lambda_f.min("f"), rtol=0, atol=1e-9)
    assert set(np.unique(ds.softest_mode_f.values)) <= {0.0, np.pi}
    assert ds.softest_mode_f.attrs["units"] == "rad"
    m = ds.sel(route_name="model")
    V = ds.V_over_d.values
    inside = (V > float(m.V_lower_over_d)) & (V < float(m.V_star_over_d))
    assert np.array_equal(ds.lambda_min.values < 0, inside)
    # paper's parameters: the dimer mode goes unstable first at both ends, for every route
    codes = _mode_code(ds, "V_star_mode")
    assert np.all(ds.V_star_mode.values == codes["dimer"]) and np.all(ds.V_lower_mode.values == codes["dimer"])
    assert np.all(ds.diagram_alpha_upper_mode.values == codes["dimer"])
    # the uniform tilt only enters the k_b diagram at k_b = 1 (k_b < 1.83)
    kb = ds.k_b_grid.values
    np.testing.assert_array_equal(ds.diagram_k_b_upper_mode.values,
                                  np.where(kb < 1.83, codes["uniform_tilt"], codes["dimer"]))
    log = (out / "run.log").read_text()
    assert "route model: unstable for V/d in (0.4385456, 0.9393384)" in log
    assert "upper threshold the dimer mode (f = 3.142 rad)" in log


def test_stability_soft_hinges_uniform_tilt_goes_unstable_first(tmp_path, cli):
    from elastocap.lamellae import stability as ls

    r = cli("run", "+exp=stability", f"hydra.run.dir={tmp_path}", "solver.n_volumes=200",
            "material.E=113.3 kPa", "exp.n_plates=8", "++exp.alpha_deg_grid=[10.0,30.0]",
            "++exp.k_b_grid=[0.1,1.0,13.5]")
    assert r.returncode == 0, r.stderr
    ds, _ = open_archive(r.stdout.strip().splitlines()[-1])
    ds = ds.set_xindex("route_name")
    k_b, d, alpha = float(ds.k_b), float(ds.d), float(ds.alpha)
    assert k_b == pytest.approx(1.0, abs=1e-3)
    codes = _mode_code(ds, "V_star_mode")
    m = ds.sel(route_name="model")
    assert int(m.V_star_mode) == codes["uniform_tilt"] and int(m.V_lower_mode) == codes["dimer"]
    assert float(m.V_star_over_d) == pytest.approx(float(ls.critical_volumes(d, alpha, k_b).upper), abs=1e-12)
    dimer_only = float(ls.critical_volumes(d, alpha, k_b, f=np.pi).upper)
    assert float(m.V_star_over_d) > dimer_only + 0.03
    # volumes the f = pi check called stable are unstable, to the uniform tilt
    missed = (ds.lambda_min.values < 0) & (m.lambda_pi.values > 0)
    assert missed.sum() > 5
    assert np.all(ds.softest_mode_f.values[missed] == 0.0)
    np.testing.assert_array_equal(ds.lambda_min.values[missed], m.lambda_2pi.values[missed])
    V = ds.V_over_d.values
    inside = (V > float(m.V_lower_over_d)) & (V < float(m.V_star_over_d))
    assert np.array_equal(ds.lambda_min.values < 0, inside)
    np.testing.assert_array_equal(ds.diagram_k_b_upper_mode.values,
                                  [codes["uniform_tilt"], codes["uniform_tilt"], codes["dimer"]])
    np.testing.assert_array_equal(ds.diagram_alpha_upper_mode.values, codes["uniform_tilt"])
    for name in ("V_star_mode", "V_lower_mode", "lambda_min", "softest_mode_f", "diagram_k_b_upper_mode"):
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs, name
    log = (tmp_path / "run.log").read_text()
    assert "upper threshold the uniform tilt mode (f = 0 rad) goes unstable" in log
    assert "uniform tilt (f = 0) goes unstable before the dimer mode for k_b in [0.1, 1.0]" in log
    assert (tmp_path / "stability_fig3a.png").stat().st_size > 10_000
    assert (tmp_path / "stability_diagram.png").stat().st_size > 10_000


@pytest.mark.slow
def test_bifurcation_is_supercritical_with_exponent_one_half(tmp_path, cli):
    run_cli = cli
    r = run_cli("run", "+exp=bifurcation", f"hydra.run.dir={tmp_path}", "material.alpha=10 deg",
                "model.hinge_shear=paper", "exp.n_below=14", "exp.n_above=3", "figures=false")
    assert r.returncode == 0, r.stderr
    ds, prov = open_archive(r.stdout.strip().splitlines()[-1])
    assert abs(float(ds.fit_exponent) - 0.5) < 0.02
    assert abs(float(ds.fit_V_star_over_d) - float(ds.V_star_over_d)) < 1e-3
    assert float(ds.g_cubic) > 0  # supercritical
    # the simulations converge onto the equilibrium branch k_b phi = M(phi)
    assert float(ds.phi_vs_equilibrium_max_error) < 1e-6
    above = ds.V_over_d > ds.V_star_over_d
    assert float(abs(ds.phi_sim.where(above, 0)).max()) < 1e-8
    assert prov.components == ["meniscus_full", "two_plate_periodic_cell", "integrator"]
