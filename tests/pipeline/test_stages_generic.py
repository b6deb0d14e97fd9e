"""Stages over many archives: phase_diagram, bifurcation_fit, bundle_statistics (lazy inputs,
axis values from each archive's provenance config, order independence, errors)."""

from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline.archive import Provenance, content_hash, open_archive, write_archive
from pipeline.errors import ConfigError
from pipeline.stages import StageInput, get, run_stage


def make_archive(path, data, *, V=0.9, alpha="30 deg", seed=0, scene="fake", **exp):
    """An archive as a scene would write it, with the config the axes are read from."""
    config = {"exp": {"scene": scene, "V_over_d": V, **exp}, "material": {"alpha": alpha, "E": "1.5 MPa"},
              "seed": seed, "solver": {"preset": "default"}}
    prov = Provenance.new(scene=scene, config=config, overrides=[], seed=seed, solver_settings={}, components=[])
    ds = xr.Dataset(data, coords={"time": ("time", np.arange(4.0), {"units": "1", "long_name": "time / tau_m"})})
    return write_archive(ds, path, prov, title="fake")


def scalar(v, units="1", name="summary"):
    return ((), np.float64(v), {"units": units, "long_name": name})


# --- phase_diagram ---------------------------------------------------------------------------

def test_phase_diagram_grid_from_provenance_config(tmp_path):
    paths = []
    Vs, alphas = [0.5, 0.7, 0.9], ["20 deg", "40 deg"]
    for i, V in enumerate(Vs):
        for j, a in enumerate(alphas):
            val = 10 * i + j
            paths.append(make_archive(tmp_path / f"r{i}{j}.nc", {
                "final_bundle_size": scalar(val),
                "bundle_size_t": (("time",), np.array([1.0, 2.0, 5.0, val]), {"units": "1", "long_name": "size"})},
                V=V, alpha=a))
    # a second seed at one point: averaged, spread and count kept
    paths.append(make_archive(tmp_path / "dup.nc", {"final_bundle_size": scalar(13.0),
                                                    "bundle_size_t": (("time",), np.array([1.0, 2, 3, 4]),
                                                                      {"units": "1", "long_name": "size"})},
                              V=0.9, alpha="20 deg", seed=1))
    out = run_stage("phase_diagram", paths, tmp_path / "pd" / "pd.nc", variable="final_bundle_size",
                    x="exp.V_over_d", y="material.alpha")
    ds, prov = open_archive(out)
    assert list(ds["x"].values) == Vs and list(ds["y"].values) == [20.0, 40.0]
    assert ds["y"].attrs["units"] == "deg" and ds["x"].attrs["config_key"] == "exp.V_over_d"
    expect = np.array([[0.0, 10.0, (20.0 + 13.0) / 2], [1.0, 11.0, 21.0]])
    np.testing.assert_allclose(ds["final_bundle_size"].values, expect)
    assert ds["n_runs"].values.tolist() == [[1, 1, 2], [1, 1, 1]]
    assert ds["final_bundle_size_std"].values[0, 2] == pytest.approx(np.std([20.0, 13.0], ddof=1))
    assert ds["final_bundle_size_std"].values[1, 1] == 0.0
    assert prov.inputs == {str(p): open_archive(p)[1].content_hash for p in paths}
    assert (out.parent / "phase_diagram_final_bundle_size.png").stat().st_size > 0
    # a reduction of a time series gives the same diagram (final value = the scalar)
    out2 = run_stage("phase_diagram", paths[:-1], tmp_path / "pd2.nc", figures=False, variable="bundle_size_t",
                     x="exp.V_over_d", y="material.alpha", reduce="final", dim="time")
    np.testing.assert_allclose(open_archive(out2)[0]["bundle_size_t"].values[0, :2], [0.0, 10.0])
    out3 = run_stage("phase_diagram", paths[:-1], tmp_path / "pd3.nc", figures=False, variable="bundle_size_t",
                     x="exp.V_over_d", reduce="max")
    d3, _ = open_archive(out3)
    assert d3["bundle_size_t"].dims == ("x",)  # one axis: a curve
    np.testing.assert_allclose(d3["bundle_size_t"].values, [5.0, 10.5, 20.5])


def test_phase_diagram_is_independent_of_input_order_and_reads_lazily(tmp_path):
    paths = [make_archive(tmp_path / f"r{k}.nc", {"s": scalar(k * k)}, V=0.1 * k) for k in range(6)]
    stage = get("phase_diagram")
    assert stage.lazy
    a = run_stage("phase_diagram", paths, tmp_path / "a.nc", figures=False, variable="s", x="exp.V_over_d")
    b = run_stage("phase_diagram", paths[::-1], tmp_path / "b.nc", figures=False, variable="s", x="exp.V_over_d")
    assert open_archive(a)[1].content_hash == open_archive(b)[1].content_hash
    # the inputs stay on disk: computing reads the one variable, nothing else is loaded
    big = make_archive(tmp_path / "big.nc", {"s": scalar(1.0), "theta": (("time", "plate"), np.ones((4, 1000)),
                                                                           {"units": "rad", "long_name": "tilt"})})
    ds, prov = open_archive(big, load=False)
    inp = StageInput(ds, prov, big)
    stage.compute([inp], variable="s", x="exp.V_over_d")
    assert not ds["theta"].variable._in_memory


@pytest.mark.parametrize("params, fragment", [
    ({"variable": "nope", "x": "exp.V_over_d"}, "nope: no such variable"),
    ({"variable": "series", "x": "exp.V_over_d"}, "not a scalar"),
    ({"variable": "s", "x": "exp.nothing"}, "exp.nothing: not a config key"),
    ({"variable": "series", "x": "exp.V_over_d", "reduce": "median"}, "reduce: expected one of"),
])
def test_phase_diagram_errors_are_one_line(tmp_path, params, fragment):
    p = make_archive(tmp_path / "r.nc", {"s": scalar(1.0), "series": (("time",), np.ones(4),
                                                                        {"units": "1", "long_name": "x"})})
    with pytest.raises(ConfigError, match=fragment) as info:
        run_stage("phase_diagram", [p], tmp_path / "o.nc", figures=False, **params)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "o.nc").exists()


# --- bifurcation_fit -------------------------------------------------------------------------

def branch(V, V_star=0.9393, A=1.7, beta=0.5):
    return A * np.clip(V_star - V, 0, None) ** beta


def test_bifurcation_fit_recovers_exponent_onset_and_prefactor(tmp_path):
    rng = np.random.default_rng(1)
    Vs = np.linspace(0.85, 0.99, 15)
    phi = branch(Vs) * (1 + 0.01 * rng.standard_normal(Vs.size))
    paths = [make_archive(tmp_path / f"b{k}.nc", {"phi": scalar(p, "rad", "dimer amplitude")}, V=float(v))
             for k, (v, p) in enumerate(zip(Vs, phi))]
    out = run_stage("bifurcation_fit", paths, tmp_path / "fit" / "fit.nc", variable="phi", x="exp.V_over_d")
    ds, prov = open_archive(out)
    beta, db = float(ds["beta"]), float(ds["beta_stderr"])
    Vs_fit, dV = float(ds["V_star"]), float(ds["V_star_stderr"])
    assert 0 < db < 0.1 and 0 < dV < 0.01
    assert abs(beta - 0.5) < 4 * db and abs(Vs_fit - 0.9393) < 4 * dV
    assert abs(float(ds["A"]) - 1.7) < 4 * float(ds["A_stderr"])
    # V* is bracketed by the data: last point on the branch, first point off it
    assert float(ds["V_star_bracket_branch"]) < Vs_fit <= float(ds["V_star_bracket_off"])
    assert int(ds["n_fit"]) == int(np.sum(Vs < 0.9393))
    assert ds["V_star"].attrs["units"] == "1" and ds["A"].attrs["units"] == "rad"
    assert len(prov.inputs) == len(paths)
    assert (out.parent / "bifurcation_fit_phi.png").exists()


def test_bifurcation_fit_exact_data_and_other_exponents():
    from pipeline.stages.bifurcation_fit import fit

    V = np.linspace(0.5, 1.0, 26)
    for beta in (0.5, 1.0, 1.5):
        r = fit(V, branch(V, V_star=0.8, A=2.0, beta=beta))
        assert r["beta"] == pytest.approx(beta, abs=1e-6)
        assert r["V_star"] == pytest.approx(0.8, abs=1e-6)
        assert r["A"] == pytest.approx(2.0, rel=1e-5)
    # the mirror image: the branch above the onset
    r = fit(V, 3.0 * np.clip(V - 0.7, 0, None) ** 0.5, side="above")
    assert r["beta"] == pytest.approx(0.5, abs=1e-6) and r["V_star"] == pytest.approx(0.7, abs=1e-6)
    # a window keeps only the points near the onset
    r = fit(V, branch(V, V_star=0.8, A=2.0), window=0.1)
    assert r["used"].sum() == np.sum((V < 0.8) & (V >= 0.8 - 0.1 - 1e-9))
    with pytest.raises(ConfigError, match="need at least 4"):
        fit(V, np.where(V < 0.56, 1.0, 0.0))


# --- bundle_statistics -----------------------------------------------------------------------

def hist(counts, sizes=None):
    sizes = np.arange(1, len(counts) + 1) if sizes is None else np.asarray(sizes)
    return {"hist": (("size",), np.asarray(counts, float), {"units": "1", "long_name": "bundles of each size"})}, sizes


def make_hist_archive(path, counts, seed, sizes=None, **kw):
    data, s = hist(counts, sizes)
    config = {"exp": {"scene": "fake", "V_over_d": 0.92, **kw}, "seed": seed}
    prov = Provenance.new(scene="fake", config=config, overrides=[], seed=seed, solver_settings={}, components=[])
    ds = xr.Dataset(data, coords={"size": ("size", s, {"units": "1", "long_name": "bundle size"})})
    return write_archive(ds, path, prov, title="fake")


def test_bundle_statistics_over_seeds(tmp_path):
    # seed 0: 4 dimers; seed 1: 2 dimers + 1 quadrimer (sizes 1..4); seed 2 on a shorter size axis
    paths = [make_hist_archive(tmp_path / "s0.nc", [0, 4, 0, 0], 0),
             make_hist_archive(tmp_path / "s1.nc", [0, 2, 0, 1], 1),
             make_hist_archive(tmp_path / "s2.nc", [2, 3], 2)]
    out = run_stage("bundle_statistics", paths, tmp_path / "bs" / "bs.nc", variable="hist")
    ds, prov = open_archive(out)
    assert ds["size"].values.tolist() == [1, 2, 3, 4] and ds["seed"].values.tolist() == [0, 1, 2]
    counts = np.array([[0, 4, 0, 0], [0, 2, 0, 1], [2, 3, 0, 0]], float)
    np.testing.assert_allclose(ds["count_mean"].values, counts.mean(0))
    np.testing.assert_allclose(ds["count_std"].values, counts.std(0, ddof=1))
    np.testing.assert_allclose(ds["count_sem"].values, counts.std(0, ddof=1) / np.sqrt(3))
    frac = counts / counts.sum(1, keepdims=True)
    np.testing.assert_allclose(ds["fraction_mean"].values, frac.mean(0))
    mean_size = (counts * [1, 2, 3, 4]).sum(1) / counts.sum(1)
    assert float(ds["mean_size_mean"]) == pytest.approx(mean_size.mean())
    assert float(ds["mean_size_std"]) == pytest.approx(mean_size.std(ddof=1))
    assert ds["run_largest_size"].values.tolist() == [2, 4, 2]
    np.testing.assert_allclose(ds["plate_fraction_mean"].sum(), 1.0)
    assert int(ds["n_runs"]) == 3 and len(prov.inputs) == 3
    assert (out.parent / "bundle_statistics_hist.png").exists()


def test_bundle_statistics_from_samples_equals_from_histogram(tmp_path):
    def samples_archive(path, sizes, seed):
        arr = np.full(6, np.nan)
        arr[: len(sizes)] = sizes
        config = {"exp": {"scene": "fake"}, "seed": seed}
        prov = Provenance.new(scene="fake", config=config, overrides=[], seed=seed, solver_settings={}, components=[])
        return write_archive(xr.Dataset({"bundles": (("bundle",), arr, {"units": "1", "long_name": "sizes"})}),
                             path, prov, title="fake")

    a = run_stage("bundle_statistics", [samples_archive(tmp_path / "a.nc", [2, 2, 2, 2], 0),
                                        samples_archive(tmp_path / "b.nc", [2, 4, 2], 1)],
                  tmp_path / "sa.nc", figures=False, variable="bundles")
    b = run_stage("bundle_statistics", [make_hist_archive(tmp_path / "h0.nc", [0, 4, 0, 0], 0),
                                        make_hist_archive(tmp_path / "h1.nc", [0, 2, 0, 1], 1)],
                  tmp_path / "sb.nc", figures=False, variable="hist")
    da, db = open_archive(a)[0], open_archive(b)[0]
    # the sample form only sees sizes that occur (2, 4); compare on those
    np.testing.assert_allclose(da["count_mean"].values, db["count_mean"].sel(size=[2, 4]).values)
    assert float(da["mean_size_mean"]) == pytest.approx(float(db["mean_size_mean"]))


def test_bundle_statistics_refuses_mixed_configs_and_repeated_seeds(tmp_path):
    a = make_hist_archive(tmp_path / "a.nc", [0, 4], 0)
    b = make_hist_archive(tmp_path / "b.nc", [0, 4], 1, V_over_d=0.5)
    with pytest.raises(ConfigError, match=r"more than the seed \(exp.V_over_d: 0.92 vs 0.5\)"):
        run_stage("bundle_statistics", [a, b], tmp_path / "o.nc", figures=False, variable="hist")
    run_stage("bundle_statistics", [a, b], tmp_path / "o.nc", figures=False, variable="hist", allow_mixed=True)
    c = make_hist_archive(tmp_path / "c.nc", [0, 3], 0)
    with pytest.raises(ConfigError, match="the run with seed 0 appears twice"):
        run_stage("bundle_statistics", [a, c], tmp_path / "o2.nc", figures=False, variable="hist")
    # pooled configurations may share a seed
    d = make_hist_archive(tmp_path / "d.nc", [0, 2], 0, V_over_d=0.5)
    pooled = run_stage("bundle_statistics", [a, d], tmp_path / "o3.nc", figures=False, variable="hist",
                       allow_mixed=True)
    assert open_archive(pooled)[0]["seed"].values.tolist() == [0, 0]


# --- command line ----------------------------------------------------------------------------

def test_cli_stage_parameters_checked(tmp_path, capsys):
    from pipeline.__main__ import main

    p = make_archive(tmp_path / "r.nc", {"s": scalar(1.0)})
    assert main(["stage", "phase_diagram", str(p), "variable=s", "x=exp.V_over_d", "colour=red"]) == 2
    assert "colour: not a parameter of stage 'phase_diagram'; it takes: variable, x, y" in capsys.readouterr().err
    assert main(["stage", "phase_diagram", str(p), "x=exp.V_over_d"]) == 2
    assert "variable: stage 'phase_diagram' needs variable=" in capsys.readouterr().err
    assert main(["stage", "nosuch", str(p)]) == 2
    assert "unknown stage 'nosuch'" in capsys.readouterr().err
    out = tmp_path / "o" / "pd.nc"
    assert main(["stage", "phase_diagram", str(p), "variable=s", "x=exp.V_over_d", "--out", str(out),
                 "--no-figures"]) == 0
    assert Path(capsys.readouterr().out.strip().splitlines()[-1]) == out
    assert not list(out.parent.glob("*.png"))
    assert content_hash(open_archive(out)[0]) == open_archive(out)[1].content_hash
