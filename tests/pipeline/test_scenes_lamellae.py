"""Scenes controlled, drying, drying_random end to end through ``python -m pipeline run`` (small N)."""

import numpy as np
import pytest

from pipeline.archive import open_archive

pytestmark = pytest.mark.slow

SUMMARY = ("final_max_bundle_size", "largest_transient_bundle_size", "bundle_size_histogram_final",
           "bundle_size_histogram_peak", "bundle_count", "bundle_id", "phi_std", "time_s")


def _run(cli, tmp_path, *args):
    res = cli("run", *args, f"hydra.run.dir={tmp_path}", "solver.meniscus_root_tol=1e-12")
    assert res.returncode == 0, res.stderr[-3000:]
    path = res.stdout.strip().splitlines()[-1]
    ds, prov = open_archive(path)
    for name, var in ds.variables.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    for name in SUMMARY:
        assert name in ds, name
    c = ds["case"]
    assert len(c.attrs["flag_values"]) == len(c.attrs["flag_meanings"].split())
    np.testing.assert_allclose(ds["time_s"].values, ds["t"].values * float(ds["tau_m"].values))
    return ds, prov, path


def test_controlled_small(cli, tmp_path):
    ds, prov, _ = _run(cli, tmp_path, "+exp=controlled", "exp.n_plates=8", "exp.V_over_d=0.8", "exp.t_end=8",
                       "figures=false")
    assert prov.status == "complete" and prov.scene == "controlled"
    assert "evaporation" not in prov.components
    assert ds.sizes["plate"] == 8 and float(ds["t"].values[-1]) <= 8
    assert ds.attrs["stop_reason"] in ("steady", "t_end")
    assert int(ds["largest_transient_bundle_size"].values) >= 2  # V/d = 0.8 is unstable: dimers form
    # bundle counts add up to the plates at every time
    sizes = ds["size"].values
    np.testing.assert_array_equal((ds["bundle_count"].values * sizes).sum(axis=1), 8)


def test_drying_small_with_figures(cli, tmp_path):
    ds, prov, _ = _run(cli, tmp_path, "+exp=drying", "exp.n_plates=8", "exp.defect_cell=3",
                       "exp.drying_time=0.1 s", "exp.t_end=12", "exp.display_plates=8")
    assert prov.status == "complete"
    assert float(ds["eps"].values) > 0 and float(ds["tau_e"].values) == pytest.approx(0.1)
    assert int(ds["defect_cell"].values) == 3
    v0 = ds["volume"].values[0]
    assert v0[3] == pytest.approx(0.98 * v0[0])
    assert ds.attrs["stop_reason"] in ("all_dry", "t_end", "trapped")
    dry = np.isfinite(ds["dry_time"].values)
    after = ds["t"].values[:, None] >= ds["dry_time"].values[None, :]
    assert np.all(ds["volume"].values[after] == 0)
    if ds.attrs["stop_reason"] == "all_dry":
        assert dry.all() and int(ds["all_dry"].values) == 1
    for name in ("snapshots", "counts", "phi_std", "hierarchy"):
        assert (tmp_path / f"drying_{name}.png").stat().st_size > 1000
    assert (tmp_path / "drying_movie.gif").stat().st_size > 1000
    from PIL import Image, ImageSequence

    with Image.open(tmp_path / "drying_movie.gif") as gif:
        frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
        assert gif.info["duration"] == pytest.approx(1000 / 12, abs=10)  # ms per frame (fps 12)
        assert gif.info["loop"] == 0
    assert len(frames) > 10 and not np.array_equal(frames[0], frames[-1])


def test_write_gif_timing_and_palette(tmp_path):
    from PIL import Image, ImageSequence

    from pipeline.figures.lamellae import write_gif

    colours = np.array([(255, 255, 255), (158, 202, 225), (200, 30, 30)], np.uint8)  # movie-like
    frames = [colours[(np.arange(30)[None, :] // 3 + k + np.arange(20)[:, None] // 5) % 3] for k in range(5)]
    write_gif(tmp_path / "m.gif", frames, fps=4)
    with Image.open(tmp_path / "m.gif") as gif:
        back = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
        assert gif.info["duration"] == 250
    assert len(back) == 5
    for a, b in zip(frames, back):
        np.testing.assert_array_equal(a, b)  # the movie's flat colours survive the palette exactly
    with pytest.raises(ValueError, match="no frames"):
        write_gif(tmp_path / "e.gif", [], fps=4)


def test_drying_random_small_is_seeded(cli, tmp_path):
    a, _, path = _run(cli, tmp_path / "a", "+exp=drying_random", "exp.n_plates=8", "exp.drying_time=0.1 s",
                      "exp.t_end=6", "seed=3", "figures=false")
    u = a["theta_initial_perturbation"].values
    w = a["volume_initial_perturbation"].values
    assert np.all(np.abs(u) <= 1) and np.ptp(u) > 0 and np.all(np.abs(w) <= 1)
    np.testing.assert_allclose(a["theta"].values[0], 0.5 * np.pi * (1 + 0.05 * u))
    np.testing.assert_allclose(a["volume"].values[0], 0.92 * 0.25 * (1 + 0.05 * w))
    # the draws are those of the run's seeded generator
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(u, rng.uniform(-1, 1, 8))
    np.testing.assert_array_equal(w, rng.uniform(-1, 1, 8))
    # the bundle rule is the geometric one of every scene, stated in the archive
    from elastocap.lamellae import bundles as bd

    assert float(a["bundle_gap_fraction"].values) == bd.GAP_FRACTION
    assert a["bundle_size"].attrs["comment"] == bd.rule_comment()
    # the analysis stage on the archive
    from pipeline.stages import run_stage

    out = run_stage("bundles", [path], tmp_path / "bundles.nc", figures=True)
    st, prov = open_archive(out)
    assert prov.scene == "stage:bundles" and "phi_std" in st
    np.testing.assert_array_equal(st["bundle_count"].values, a["bundle_count"].values)
    assert (tmp_path / "drying_random_bundles_hierarchy.png").exists()


@pytest.mark.parametrize("overrides, key", [
    (["+exp=drying", "exp.n_plates=8", "exp.defect_cell=8"], "exp.defect_cell"),
    (["+exp=controlled", "exp.components=[evaporation]"], "components"),
    (["+exp=controlled", "exp.perturbed_plate=-1"], "exp.perturbed_plate"),
])
def test_bad_inputs_are_config_errors(overrides, key, tmp_path):
    from pipeline.compose import compose
    from pipeline.errors import ConfigError
    from pipeline.runner import execute, prepare

    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        execute(prepare(compose(overrides), tmp_path), overrides)


def test_bad_drying_time_exits_2(cli, tmp_path):
    res = cli("run", "+exp=drying", "exp.drying_time=3 m", f"hydra.run.dir={tmp_path}")
    assert res.returncode == 2 and "drying_time" in res.stderr


def test_output_grid_too_large_for_memory_is_a_clear_config_error():
    from pipeline.errors import ConfigError
    from pipeline.scenes.drying import MAX_OUTPUT_BYTES, check_output_size

    assert check_output_size(1000.0, 0.25, 100) < MAX_OUTPUT_BYTES
    with pytest.raises(ConfigError, match=r"solver.output_dt: 4001 output times x 100000 plates .*solver.output_dt=2.8"):
        check_output_size(1000.0, 0.25, 100_000)
