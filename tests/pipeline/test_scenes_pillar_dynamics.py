"""Scenes pillars_2x2 / pillars / pillars_10x16 end to end, in process (coarse 2x2 runs)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.archive import open_archive
from pipeline.errors import ConfigError

# the fast preset on the coarse 0.5 D dynamics mesh it had before (0.3 D now): these tests check
# the scene's plumbing and the fixed-volume bundle, which that mesh carries
FAST = ["solver=fast", "solver.pillar_dyn_mesh_size=0.5", "figures=false"]


def _run(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    ov = [*overrides, *FAST]
    path = execute(prepare(compose(ov), tmp_path), ov)
    ds, prov = open_archive(path)
    for name, v in ds.variables.items():
        assert "units" in v.attrs and "long_name" in v.attrs, name
    return ds, prov


def test_2x2_fixed_volume_bundle(tmp_path):
    """Fig. 6c where the model holds from the start: one fourfold bundle, steady, archived with
    the trajectory, the clusters and S snapshots."""
    ds, prov = _run(tmp_path, "+exp=pillars_2x2", "exp.volume_path=fixed", "exp.V_end=0.95", "exp.t_max=40",
                    "exp.boundary_tilt=0.15", "exp.snapshot_interval=20")
    assert prov.status == "complete" and prov.scene == "pillars_2x2"
    assert set(prov.components) == {"pinned_interface", "elastica", "tip_repulsion", "evaporation"}
    assert ds.attrs["stop_reason"] == "steady"
    assert ds.X.dims == ("tau", "pillar", "component") and ds.sizes["pillar"] == 4
    np.testing.assert_allclose(ds.V_over_Vflat.values, 0.95)
    assert np.all(ds.cluster_id.values[-1] == 0) and int(ds.largest_cluster[-1]) == 4
    assert int(ds.n_fourfold) == 1 and int(ds.n_square) + int(ds.n_rhombus) == 1
    assert np.all(np.isfinite(ds.cluster_gap.values[-1]))
    assert ds.S.dims == ("snapshot", "y", "x") and ds.sizes["snapshot"] >= 2
    assert float(ds.snapshot_tau[-1]) == pytest.approx(float(ds.tau[-1]))
    assert float(ds.time_s[-1]) == pytest.approx(float(ds.tau[-1]) * float(ds.tau_m))
    assert np.all(np.diff(ds.tau.values) > 0)
    # steady: the instantaneous tip speed is at the level the error control leaves (a few
    # atol per step; the two-step drift, which decides steady state, is below steady_speed)
    net = ds.F_sigma.values[-1] - ds.F_b.values[-1] + ds.F_rep.values[-1]
    assert np.max(np.abs(net)) / float(ds.k_b) < 4 * float(ds.atol) / float(ds.dt[-1])
    assert float(ds.drift[-1]) < 1e-3


@pytest.mark.parametrize("override, key", [
    ("exp.evaporation_rate=3 m", "exp.evaporation_rate"),
    ("exp.V_end=0.99", "exp.V_end"),
    ("exp.volume_path=boiling", "exp.volume_path"),
    ("exp.repulsion_range=1.5", "exp.repulsion_range"),
    ("solver.pillar_dyn_atol=0", "solver.pillar_dyn_atol"),
    ("solver.pillar_dyn_method=euler", "solver.pillar_dyn_method"),
])
def test_bad_input_names_the_key(tmp_path, override, key):
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    ov = ["+exp=pillars_2x2", override, *FAST]
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        execute(prepare(compose(ov), tmp_path), ov)


def test_large_scenes_are_configured_as_in_the_paper():
    from pipeline.compose import compose

    for scene, nx, ny, v in (("pillars", 14, 14, 0.90), ("pillars_10x16", 10, 16, 0.88)):
        cfg = compose([f"+exp={scene}"])
        assert (cfg.exp.nx, cfg.exp.ny, cfg.exp.V_end) == (nx, ny, v)
        assert cfg.exp.V_start > 0.966  # above the critical volume of pillars_stability


def _dyn_iface(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import dynamics_interface_settings

    ctx = prepare(compose(["+exp=pillars_2x2", *overrides]), tmp_path).ctx
    return dynamics_interface_settings(ctx), ctx


@pytest.mark.parametrize("preset", ["fast", "default"])
def test_the_presets_tip_layers_reach_the_dynamics_unchanged(tmp_path, preset):
    """conf/solver/{fast,default}.yaml give the dynamics PRESETS[preset] (with the dynamics' own
    bulk mesh): their archived runs are what they were before the keys reached the dynamics."""
    from dataclasses import replace

    from elastocap.pillars.interface import PRESETS

    s, ctx = _dyn_iface(tmp_path, f"solver={preset}")
    assert s == replace(PRESETS[preset], mesh_size=float(ctx.solver.pillar_dyn_mesh_size))


@pytest.fixture(scope="module")
def fast_ctx(tmp_path_factory):
    return _dyn_iface(tmp_path_factory.mktemp("fast"), "solver=fast")[1]


def _with(ctx, **keys):
    """``ctx`` with solver keys changed (no new composition: what dynamics_interface_settings reads)."""
    from types import SimpleNamespace

    from omegaconf import OmegaConf

    return SimpleNamespace(solver=OmegaConf.merge(ctx.solver, keys), extra={})


@pytest.mark.parametrize("key, value, field", [
    ("ring_segments", 16, "ring_segments"), ("layer_growth", 1.6, "layer_growth"),
    ("layer_first", 0.4, "layer_first"), ("min_angle", 30.0, "min_angle"), ("newton_tol", 1e-10, "newton_tol"),
])
def test_a_configured_tip_layer_key_changes_the_dynamics_interface(fast_ctx, key, value, field):
    """solver.ring_segments / layer_* / min_angle / newton_tol reach the dynamics (they did not:
    the dynamics took PRESETS[solver.preset] only)."""
    from pipeline.scenes._pillars_dynamics import dynamics_interface_settings

    s0 = dynamics_interface_settings(_with(fast_ctx))
    s1 = dynamics_interface_settings(_with(fast_ctx, **{key: value}))
    assert getattr(s0, field) != value and getattr(s1, field) == value
    assert {k: v for k, v in vars(s1).items() if k != field} == {k: v for k, v in vars(s0).items() if k != field}


def test_a_key_the_dynamics_does_not_read_is_flagged_and_a_bad_angle_rejected(fast_ctx, caplog):
    from pipeline.scenes._pillars_dynamics import dynamics_interface_settings

    ctx = _with(fast_ctx, newton_max_iter=7)
    dynamics_interface_settings(ctx)
    assert ctx.extra["unused_solver_keys"] == {"newton_max_iter": "7"}
    assert "solver.newton_max_iter=7 not used by the dynamics" in caplog.text
    with pytest.raises(ConfigError, match=r"solver\.min_angle"):
        dynamics_interface_settings(_with(fast_ctx, min_angle=40.0))


def test_a_shipped_presets_own_static_keys_are_logged_not_warned(fast_ctx, caplog):
    """reference.yaml sets newton_max_iter / continuation_steps for the static scenes: every
    `solver=reference` dynamics run warned about them; the same values set by hand still warn."""
    import logging

    from pipeline.scenes._pillars_dynamics import _preset_file, dynamics_interface_settings

    ref = _preset_file("reference")
    keys = {k: ref[k] for k in ("newton_max_iter", "continuation_steps")}
    with caplog.at_level(logging.INFO, logger="pipeline"):
        ctx = _with(fast_ctx, preset="reference", **keys)
        dynamics_interface_settings(ctx)
    assert ctx.extra["unused_solver_keys"] == {k: str(v) for k, v in keys.items()}
    recs = [r for r in caplog.records if "not used by the dynamics" in r.getMessage()]
    assert recs and all(r.levelno == logging.INFO for r in recs)
    caplog.clear()
    ctx = _with(fast_ctx, **keys)  # the fast preset, same values: the user's choice
    dynamics_interface_settings(ctx)
    assert any(r.levelno == logging.WARNING and "not used by the dynamics" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("field, value", [
    ("remesh_fraction", 0.1), ("transport_hops", 0), ("stability_factor", 1.5), ("stability_memory", 0.5),
    ("growth_limit", 0.3), ("stage_room_fraction", 0.25), ("steep_layer_sine", 0.95), ("depin_margin", 1e-3),
    ("jacobian_max_age", 4), ("jacobian_move", 0.02), ("jacobian_eps", 1e-5),
])
def test_every_dynamics_knob_reaches_the_settings(fast_ctx, field, value):
    """solver.pillar_dyn_<field> sets DynamicsSettings.<field>; null keeps its default."""
    from types import SimpleNamespace

    from omegaconf import OmegaConf

    from elastocap.pillars.dynamics import DynamicsSettings
    from pipeline.scenes._pillars_dynamics import DYNAMICS_KNOBS, dynamics_settings

    assert set(DYNAMICS_KNOBS) <= {f for f in DynamicsSettings.__dataclass_fields__}
    exp = OmegaConf.create({"t_max": 10.0, "steady_speed": 1e-3, "repulsion_range": 0.1, "repulsion_strength": 0.05,
                            "min_gap_fraction": 0.2, "contact": "constraint", "wall_time_limit": None})
    ctx = SimpleNamespace(exp=exp, solver=fast_ctx.solver)
    s0 = dynamics_settings(ctx)
    assert getattr(s0, field) == getattr(DynamicsSettings(), field) != value
    s1 = dynamics_settings(SimpleNamespace(exp=exp, solver=OmegaConf.merge(fast_ctx.solver, {f"pillar_dyn_{field}": value})))
    assert getattr(s1, field) == value and type(getattr(s1, field)) is type(getattr(s0, field))


def test_a_dynamics_knob_out_of_range_is_refused_by_the_schema():
    from pipeline.compose import compose
    from pipeline.config import check_config

    with pytest.raises(ConfigError, match=r"solver\.pillar_dyn_growth_limit"):
        check_config(compose(["+exp=pillars_2x2", "solver=fast", "solver.pillar_dyn_growth_limit=1.5"]))
    check_config(compose(["+exp=pillars_2x2", "solver=fast", "solver.pillar_dyn_growth_limit=0.4"]))


def test_coarse_tip_rings_on_a_fine_bulk_mesh_give_the_converged_onset_forces(tmp_path):
    """fast's 8 ring segments on a 0.07 D bulk mesh gave onset forces 65 % off default's on the
    same bulk (mirror asymmetry 60 %: Triangle may not split the long outer-ring edges, a hole of
    large cells around every tip); mesh.ring_segments now raises them (RING_EDGE_RATIO)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from bench_pillars_onset import evaluate  # the scene's unperturbed start, one cold solve

    fast = evaluate("fast:pillar_dyn_mesh_size=0.07", 3, 0.95, tmp_path)
    dflt = evaluate("default:pillar_dyn_mesh_size=0.07", 3, 0.95, tmp_path)
    F_fast, F_def = np.asarray(fast["F"]), np.asarray(dflt["F"])
    scale = np.abs(F_def).max()
    assert scale > 1e-4  # tilted wall rows: not zero by symmetry
    assert np.abs(F_fast - F_def).max() < 2e-3 * scale
    assert fast["asym"] * np.abs(F_fast).max() < 2e-3 * scale  # |F - mirror image of F|
