"""The accuracy study: presets against the reference preset, the scene hook, and its outputs."""

from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from pipeline import accuracy
from pipeline.archive import open_archive
from pipeline.compose import compose
from pipeline.errors import ConfigError

def test_reference_preset_is_tighter_than_accurate():
    ref, acc = compose(["+exp=params", "solver=reference"]).solver, compose(["+exp=params", "solver=accurate"]).solver
    assert ref.preset == "reference"
    for knob in ("meniscus_root_tol", "rtol", "atol", "max_step", "newton_tol", "event_tol", "mesh_size"):
        assert ref[knob] < acc[knob], knob
    # (continuation_steps is a path to the solution, not an accuracy knob: the converged surface
    # does not depend on it, and the graded presets need fewer steps, not more)
    for knob in ("n_volumes", "elastica_table_n"):
        assert ref[knob] > acc[knob], knob
    assert ref.output_dt == acc.output_dt  # one output grid for every preset


def test_accuracy_of_a_solver_dependent_scene(tmp_path, toy_scene):
    res = accuracy.run_accuracy("toy", ["+exp.a=3"], runs_root=tmp_path / "runs", docs_dir=tmp_path / "docs",
                                progress=False)
    assert res.presets == ["fast", "default", "accurate", "reference"] and res.metrics == ["max_rel_diff"]
    err = res.errors[:, 0]
    assert err[-1] == 0.0
    assert err[0] > err[1] > err[2] > 0  # looser tolerances, larger errors
    ds_ref, _ = open_archive(res.archives[-1])
    ds_fast, _ = open_archive(res.archives[0])
    by_var = [np.max(np.abs(ds_fast[v].values - ds_ref[v].values)) / np.max(np.abs(ds_ref[v].values))
              for v in ("y", "final", "noise")]
    assert by_var[2] == 0 and err[0] == pytest.approx(max(by_var), rel=1e-12)
    assert np.all(res.wall_time_s > 0)
    ds, prov = open_archive(res.archive)
    assert list(ds["preset"].values) == res.presets and ds["wall_time"].attrs["units"] == "s"
    np.testing.assert_array_equal(ds["error"].values, res.errors)
    assert set(prov.inputs) == set(res.archives)
    md = res.markdown.read_text()
    assert res.markdown.name.startswith("toy-") and "+exp.a=3" in md
    for p in res.presets:
        assert f"| {p} |" in md
    assert f"{err[0]:.2e}" in md and "0 (exact)" in md
    assert res.figure.exists() and res.figure.stat().st_size > 0
    # the README block: between its markers, the rest of the file untouched
    readme = tmp_path / "README.md"
    readme.write_text("head\n<!-- BEGIN GENERATED: accuracy_toy -->\nold\n<!-- END GENERATED: accuracy_toy -->\ntail\n")
    accuracy.splice_readme(readme, res)
    text = readme.read_text()
    assert text.startswith("head\n") and text.endswith("tail\n") and "old" not in text
    assert f"| fast | {res.wall_time_s[0]:.3g} | {err[0]:.2e} |" in text
    with pytest.raises(ConfigError, match="no markers"):
        accuracy.splice_readme(res.markdown, res)
    # again: every archive is reused
    again = accuracy.run_accuracy("toy", ["+exp.a=3"], runs_root=tmp_path / "runs", docs_dir=tmp_path / "docs",
                                  progress=False)
    assert all(again.reused) and np.array_equal(again.errors, res.errors)


def test_accuracy_with_a_scene_that_exists(tmp_path):
    res = accuracy.run_accuracy("params", runs_root=tmp_path / "runs", docs_dir=tmp_path / "docs", progress=False)
    # params computes closed-form quantities: no solver knob enters, every preset is exact
    assert res.errors.shape == (4, 1) and np.all(res.errors == 0)
    assert len(set(res.content_hashes)) == 1 and len({Path(a).parent for a in res.archives}) == 4
    assert (tmp_path / "docs" / "params.md").exists() and (tmp_path / "docs" / "params.png").exists()


def test_scene_hook_is_used_and_generic_metrics_skip_other_grids():
    t = {"units": "1", "long_name": "t"}
    ref = xr.Dataset({"a": ("t", np.array([1.0, 2.0, 4.0]), t), "b": ("u", np.ones(5), t)},
                     coords={"t": ("t", [0.0, 1.0, 2.0], t)})
    run = xr.Dataset({"a": ("t", np.array([1.0, 2.0, 4.2]), t), "b": ("u", np.ones(4), t)},
                     coords={"t": ("t", [0.0, 1.0, 2.0], t)})
    assert accuracy.generic_metrics(run, ref) == {"max_rel_diff": pytest.approx(0.05)}
    shifted = run.assign_coords(t=("t", [0.0, 1.0, 3.0], t))
    with pytest.raises(ConfigError, match="share no variable on the same grid"):
        accuracy.generic_metrics(shifted.drop_vars("b"), ref.drop_vars("b"))

    class Hooked:
        name = "hooked"

        @staticmethod
        def accuracy_metrics(ds_run, ds_ref):
            return {"final a": abs(float(ds_run["a"][-1] - ds_ref["a"][-1]))}

    assert accuracy.metrics_for(Hooked, run, ref) == {"final a": pytest.approx(0.2)}


def test_accuracy_command_rejects_a_solver_override_and_unknown_presets(capsys):
    from pipeline.__main__ import main

    assert main(["accuracy", "+exp=params", "solver=fast"]) == 2
    assert "solver: chosen by the accuracy study itself" in capsys.readouterr().err
    assert main(["accuracy", "+exp=params", "--presets", "fast,turbo"]) == 2
    assert "solver: unknown preset 'turbo'" in capsys.readouterr().err
    assert main(["accuracy"]) == 2
    assert "select one scene with +exp=NAME" in capsys.readouterr().err


def test_lamella_accuracy_metrics_measure_theta_bundles_and_dry_times():
    import xarray as xr

    from pipeline.scenes.drying import accuracy_metrics

    t = np.arange(5) * 0.25
    theta = np.full((5, 4), 0.5 * np.pi)
    counts = np.zeros((5, 5), int)
    counts[:, 1] = 4
    ref = xr.Dataset({"theta": (("t", "plate"), theta), "bundle_count": (("t", "size"), counts),
                      "dry_time": (("cell",), np.array([np.nan, 2.0, np.nan, 3.0]))}, coords={"t": t})
    same = accuracy_metrics(ref, ref)
    assert same == {"theta_max_abs": 0.0, "bundle_timeline_mismatch": 0.0, "final_bundles_mismatch": 0.0,
                    "dry_time_max_abs": 0.0, "dried_cells_mismatch": 0.0}
    run = ref.copy(deep=True).isel(t=slice(0, 4))  # stops one output earlier: compared on common times
    run["theta"][2, 1] += 1e-3
    run["bundle_count"][3, 1], run["bundle_count"][3, 2] = 2, 1  # a dimer at the last common time
    run["dry_time"][:] = [np.nan, 2.5, 1.0, 3.0]
    m = accuracy_metrics(run, ref)
    assert m["theta_max_abs"] == pytest.approx(1e-3)
    assert m["bundle_timeline_mismatch"] == pytest.approx(1 / 4)
    assert m["final_bundles_mismatch"] == pytest.approx(3 / 4)  # |2-4| + |1-0| over 4 plates
    assert m["dry_time_max_abs"] == pytest.approx(0.5)
    assert m["dried_cells_mismatch"] == 1.0


def test_accuracy_ladder_on_a_lamella_scene_past_the_instability(tmp_path):
    """The ladder where the errors are not zero by construction: 4 plates at V/d = 0.8 (unstable,
    Sec. II.C) run 2.5 tau_m from the 0.1% tilt into the nonlinear dimer state, whose growth
    amplifies every numerical difference.  Each rung is more accurate than the one before; the
    theta error follows the integrator's rtol ladder with order ~1 from default (1e-6) to
    accurate (1e-9) (the order measured in tests/lamellae/test_dynamics_convergence.py); the
    README's promise holds: from `default` on, the same bundles as the reference."""
    res = accuracy.run_accuracy("controlled", ["exp.n_plates=4", "exp.t_end=2.5", "exp.V_over_d=0.8"],
                                runs_root=tmp_path / "runs", docs_dir=tmp_path / "docs", progress=False)
    assert res.presets == ["fast", "default", "accurate", "reference"]
    err = dict(zip(res.presets, res.errors[:, res.metrics.index("theta_max_abs")]))
    ds_ref, _ = open_archive(res.archives[-1])
    phi = np.abs(ds_ref["theta"].values[-1] - 0.5 * np.pi)
    assert phi.max() > 0.03  # past the instability: the dimers have formed
    assert err["fast"] > err["default"] > err["accurate"] > 0.0 == err["reference"]
    rtol = {p: float(compose(["+exp=controlled", f"solver={p}"]).solver.rtol) for p in ("default", "accurate")}
    order = np.log(err["default"] / err["accurate"]) / np.log(rtol["default"] / rtol["accurate"])
    assert 0.7 < order < 1.3, (order, err)
    final = res.errors[:, res.metrics.index("final_bundles_mismatch")]
    assert final[1] == final[2] == 0.0
