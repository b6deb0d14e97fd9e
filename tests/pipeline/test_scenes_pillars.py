"""Scenes pillars_interface and pillars_stability end to end through ``python -m pipeline run``
(coarse meshes: solver=fast with P2 elements and h = 0.3 D)."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from pipeline.archive import open_archive
from pipeline.errors import ConfigError

pytestmark = pytest.mark.slow

COARSE = ("solver=fast", "solver.element_order=2", "solver.mesh_size=0.3")


def _run(cli, tmp_path, *args, status=0):
    res = cli("run", *args, *COARSE, f"hydra.run.dir={tmp_path}")
    assert res.returncode == status, res.stderr[-3000:]
    path = res.stdout.strip().splitlines()[-1] if status == 0 else next(tmp_path.glob("*.nc"))
    ds, prov = open_archive(path)
    for name, v in ds.variables.items():
        assert "units" in v.attrs and "long_name" in v.attrs, name
    return ds, prov, res


def test_default_vertical_block_volume_adjusted(cli, tmp_path):
    """Fig. 6a-b: 2x2 vertical pillars at the paper's 0.85 -> no pinned surface; the scene
    solves at the nearest admissible volume and says so."""
    ds, prov, res = _run(cli, tmp_path, "+exp=pillars_interface")
    assert prov.status == "complete" and prov.scene == "pillars_interface"
    assert float(ds.requested_V_over_Vflat) == pytest.approx(0.85)
    lo = float(ds.existence_lower_V_over_Vflat)
    used = float(ds.used_V_over_Vflat)
    assert 0.93 < lo < 0.95 and 2 - lo == pytest.approx(float(ds.existence_upper_V_over_Vflat), abs=2e-3)
    assert int(ds.volume_adjusted) == 1 and lo <= used < lo + 0.02
    assert "0.85" in ds.attrs["volume_adjusted_reason"] and "nearest" in ds.attrs["volume_adjusted_reason"]
    assert "WARNING" in res.stdout + res.stderr and "no pinned surface" in res.stdout + res.stderr
    assert float(ds.volume) == pytest.approx(used * float(ds.V_flat), rel=1e-8)
    # vertical tips: zero forces, a sagging surface (p < 0), symmetric S
    assert np.abs(ds.forces.values).max() < 1e-10
    assert float(ds.pressure) < 0 and float(ds.pressure_Pa) == pytest.approx(
        float(ds.pressure) * 0.022 / 2e-6, rel=1e-9)
    np.testing.assert_allclose(ds.forces_N.values, ds.forces.values * 0.022 * 2e-6)
    S = ds.S.values
    assert np.isnan(S).any() and np.nanmin(S) < 2.25 and np.nanmax(S) <= 2.25 + 1e-9
    for T in (S[:, ::-1], S[::-1, :], S.T):
        np.testing.assert_allclose(T, S, atol=1e-9)
    assert ds.x.attrs["units"] == "1" and "D" in ds.x.attrs["long_name"]
    assert int(ds.dofs) > 0 and int(ds.newton_iterations) > 0
    for name in ("surface", "mesh"):
        assert (tmp_path / f"pillars_interface_{name}.png").stat().st_size > 5000


def test_displaced_tips_attract(cli, tmp_path):
    """Two tips moved towards each other along x are pulled further together; the others,
    vertical, feel the asymmetric surface only weakly."""
    X = "[[0.1,0],[-0.1,0],[0,0],[0,0]]"
    ds, prov, _ = _run(cli, tmp_path, "+exp=pillars_interface", f"exp.tip_displacements={X}",
                       "exp.V_over_Vflat=0.97", "exp.compute_existence_limit=false", "figures=false")
    F = ds.forces.values
    assert int(ds.volume_adjusted) == 0 and float(ds.used_V_over_Vflat) == pytest.approx(0.97)
    assert F[0, 0] > 1e-3 and F[1, 0] < -1e-3          # attraction
    assert F[0, 0] == pytest.approx(-F[1, 0], rel=5e-2)  # mirror symmetry x -> 2 - x (coarse mesh)
    assert abs(F[0, 1]) < 0.05 * F[0, 0]
    assert np.hypot(*F[2]) < 0.5 * F[0, 0]
    # elastica heights below ell for the displaced tips, ell for the vertical ones
    h = ds.tip_height.values
    assert h[0] < 2.25 and h[2] == pytest.approx(2.25)
    np.testing.assert_allclose(ds.net_force.values, F - ds.elastic_force.values)
    assert ds.attrs["arrangement"] == "custom" and ds.attrs["tip_height_source"] == "elastica"


def test_explicit_volume_without_surface_fails(cli, tmp_path):
    ds, prov, res = _run(cli, tmp_path, "+exp=pillars_interface", "exp.V_over_Vflat=0.85", "figures=false",
                         status=1)
    assert prov.status == "failed"
    assert "no pinned liquid surface" in prov.failure_reason and "V/V_flat <=" in prov.failure_reason
    assert "exists for 0.9" in res.stderr
    assert float(ds.existence_lower_V_over_Vflat) > 0.9


def test_stability_critical_volume_and_dimer_mode(cli, tmp_path):
    ds, prov, _ = _run(cli, tmp_path, "+exp=pillars_stability", "exp.n_volumes=3", "exp.V_min=0.95",
                       "exp.V_max=0.99", "exp.critical_xtol=1e-3")
    assert prov.status == "complete"
    vc = float(ds.critical_V_over_Vflat)
    assert 0.955 < vc < 0.975  # 0.9654 (docs/errata I5)
    assert float(ds.existence_lower_V_over_Vflat) < vc
    top = ds.top_eigenvalue.values
    assert top[0] > 0 > top[-1] and np.all(np.diff(top) < 0)
    assert float(ds.k_b) == pytest.approx(0.119, rel=1e-3)
    # the primary eigenspace: twofold, spanned by the x- and y-dimers, contains the fourfold pattern
    assert int(ds.primary_multiplicity) == 2
    assert float(ds.dimer_overlap) > 1 - 1e-6 and float(ds.quadrimer_in_eigenspace) > 1 - 1e-6
    dx, dy = ds.dimer_projection.values
    np.testing.assert_allclose(np.abs(dx[:, 0]), 0.5, atol=1e-6)
    np.testing.assert_allclose(dx[:, 1], 0.0, atol=1e-6)
    assert dx[0, 0] == pytest.approx(-dx[1, 0]) and dx[0, 0] == pytest.approx(dx[2, 0])  # pairs along x
    np.testing.assert_allclose(dy[:, 0], 0.0, atol=1e-6)
    assert dy[0, 1] == pytest.approx(-dy[2, 1]) and dy[0, 1] == pytest.approx(dy[1, 1])  # pairs along y
    assert float(ds.primary_eigenvalue) == pytest.approx(top[0])
    assert np.nanmax(ds.jacobian_asymmetry.values) < 1e-6
    for name in ("mode", "eigenvalues"):
        assert (tmp_path / f"pillars_stability_{name}.png").stat().st_size > 5000
    # the doc table renders from the archive
    from pipeline.figures.pillars import doc_table

    md = doc_table([next(tmp_path.glob("*.nc"))])
    assert f"{vc:.5f}" in md and "| 2x2 |" in md


def test_bad_inputs_exit_2(cli, tmp_path):
    res = cli("run", "+exp=pillars_interface", "exp.nx=0", f"hydra.run.dir={tmp_path}")
    assert res.returncode == 2 and "exp.nx" in res.stderr
    res = cli("run", "+exp=pillars_stability", "exp.V_min=0.99", "exp.V_max=0.95", f"hydra.run.dir={tmp_path}")
    assert res.returncode == 2 and "exp.V_min" in res.stderr


def _exp(**kw):
    from pipeline.scenes.pillars_interface import PillarsInterfaceExp

    base = OmegaConf.structured(PillarsInterfaceExp)
    return OmegaConf.merge(base, kw)


@pytest.mark.parametrize("kw, key", [
    (dict(nx=0), "exp.nx"),
    (dict(V_over_Vflat=-0.5), "exp.V_over_Vflat"),
    (dict(V_over_Vflat=0.0), "exp.V_over_Vflat"),
    (dict(limit_margin=0.5), "exp.limit_margin"),
])
def test_interface_validation(kw, key):
    from pipeline.scenes.pillars_interface import _validate

    with pytest.raises(ConfigError, match=key):
        _validate(_exp(**kw))


@pytest.mark.parametrize("raw, msg", [
    ([[0.1, 0.0]] * 3, "need 4"),
    ([[0.1, 0.0, 0.0]] * 4, "need 4"),
    ("tetramer", "unknown arrangement"),
    ([["a", 0]] * 4, "list of 4"),
])
def test_bad_displacements(raw, msg):
    from pipeline.scenes.pillars_interface import tip_displacements

    with pytest.raises(ConfigError, match=msg) as err:
        tip_displacements(_exp(tip_displacements=raw), 2, 2, 0.075)
    assert "\n" not in str(err.value)


def test_named_arrangements():
    from pipeline.scenes.pillars_interface import arrangement

    X = arrangement("fourfold_cluster", 2, 2, 0.075, 0.1, 1.0)
    c = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [1.5, 1.5]]) + X
    # tips 2 rho (1 + gap) apart around the block centre
    assert np.hypot(*(c[1] - c[0])) == pytest.approx(2 * 0.075 * 1.1)
    np.testing.assert_allclose(c.mean(axis=0), [1.0, 1.0])
    Xd = arrangement("dimers_x", 3, 1, 0.075, 0.1, 0.5)
    assert Xd[0, 0] > 0 and Xd[1, 0] == -Xd[0, 0] and np.all(Xd[2] == 0) and np.all(Xd[:, 1] == 0)
    assert np.all(arrangement("fourfold_cluster", 3, 3, 0.075, 0.1, 1.0)[[2, 5, 6, 7, 8]] == 0)
