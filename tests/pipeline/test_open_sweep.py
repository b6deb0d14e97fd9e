"""open_sweep: a sweep as one lazily loaded Dataset, swept keys as numeric dimensions."""

import json

import numpy as np
import pytest

from conftest import write_user_scene

RAMP_SCENE = '''
from dataclasses import dataclass
import numpy as np
import xarray as xr
from pipeline.errors import SolverFailure
from pipeline.runner import ExpBase
from pipeline.scenes import Scene


@dataclass(frozen=True)
class RampExp(ExpBase):
    rate: float = 1.0
    n_out: int = 4


def run(ctx):
    if ctx.exp.rate > 50:
        raise SolverFailure("rate too large")
    t = np.arange(int(ctx.exp.n_out) + 1, dtype=float)
    return xr.Dataset({"y": ("t", float(ctx.exp.rate) * t**2, {"units": "1", "long_name": "rate times t squared"}),
                       "z": ("t", float(ctx.exp.rate) * t, {"units": "1", "long_name": "rate times t"}),
                       "plate_id": ("plate", np.arange(3), {"units": "1", "long_name": "plate number"})},
                      coords={"t": ("t", t, {"units": "1", "long_name": "time"})})


SCENE = Scene(name="ramp", title="ramp scene for tests", run=run, exp_schema=RampExp, geometry_kind="any")
'''


@pytest.fixture
def ramp(tmp_path, monkeypatch):
    return write_user_scene(tmp_path, monkeypatch, "ramp", RAMP_SCENE)


def _sweep(root, *axes):
    from pipeline.sweep import run_sweep

    return run_sweep(["+exp.scene=ramp", *axes], root=root, n_workers=0, progress=False)


def test_two_key_sweep_is_one_dataset_selectable_by_value(ramp, tmp_path):
    from pipeline.archive import open_archive
    from pipeline import open_sweep

    res = _sweep(tmp_path / "s", "+exp.rate=0.5,2,100", "+exp.n_out=3,5")
    ds = open_sweep(res.index)
    # each swept key a numeric dimension, sorted, in the order of the command line
    assert list(ds["y"].dims) == ["exp.rate", "exp.n_out", "t"]
    assert ds["exp.rate"].dtype.kind == "f" and list(ds["exp.rate"].values) == [0.5, 2.0, 100.0]
    assert ds["exp.n_out"].dtype.kind == "i" and list(ds["exp.n_out"].values) == [3, 5]
    # lazily loaded: dask-backed until computed
    assert ds["y"].chunks is not None
    # select by value; t is the outer join of the runs' times, the shorter run padded with NaN
    y = ds["y"].sel({"exp.rate": 2.0, "exp.n_out": 3}).values
    np.testing.assert_array_equal(y[:4], 2.0 * np.arange(4) ** 2)
    assert np.isnan(y[4:]).all() and ds.sizes["t"] == 6
    assert float(ds["run_t_end"].sel({"exp.rate": 2.0, "exp.n_out": 3})) == 3.0
    np.testing.assert_array_equal(ds["y"].sel({"exp.rate": 0.5, "exp.n_out": 5}).values, 0.5 * np.arange(6) ** 2)
    # z is linear in t: its archive keeps only its ends (archive.time_rtol), and on the common
    # times of the sweep it is interpolated back exactly
    from pipeline.archive import open_archive as _open

    assert _open(str(ds["run_archive"].sel({"exp.rate": 2.0, "exp.n_out": 5}).values))[0].sizes["t"] == 6
    np.testing.assert_allclose(ds["z"].sel({"exp.rate": 2.0, "exp.n_out": 5}).values, 2.0 * np.arange(6))
    # a failed run is a NaN slot, with its status
    bad = ds.sel({"exp.rate": 100.0, "exp.n_out": 3})
    assert str(bad["run_status"].values) == "failed" and np.isnan(bad["y"].values).all()
    # per-run provenance is reachable
    one = ds.sel({"exp.rate": 0.5, "exp.n_out": 5})
    _, prov = open_archive(str(one["run_archive"].values))
    assert prov.config["exp"]["rate"] == 0.5 and prov.content_hash == str(one["run_content_hash"].values)
    assert "+exp.rate=0.5" in json.loads(str(one["run_overrides"].values))
    assert ds.attrs["sweep_index"] == str(res.index.resolve())


def test_not_a_full_product_gives_a_run_dimension(ramp, tmp_path):
    from pipeline.sweep_index import open_sweep, read_index, write_index

    res = _sweep(tmp_path / "s", "+exp.rate=1.5,3.0", "+exp.n_out=2,4")
    recs = [r for r in read_index(res.index) if r.swept != {"exp.rate": "3.0", "exp.n_out": "4"}]
    assert len(recs) == 3
    idx = write_index(recs, tmp_path / "part" / "index.nc",
                      {"exp": "ramp", "axes": {"+exp.rate": ["1.5", "3.0"], "+exp.n_out": ["2", "4"]}}, 0.0)
    ds = open_sweep(idx)
    assert ds["y"].dims == ("run", "t") and ds.sizes["run"] == 3
    assert ds["exp.rate"].dims == ("run",) and ds["exp.rate"].dtype.kind == "f"
    one = ds.where((ds["exp.rate"] == 3.0) & (ds["exp.n_out"] == 2), drop=True)
    np.testing.assert_array_equal(one["y"].values[0, :3], 3.0 * np.arange(3) ** 2)


def test_swept_coordinate_converts_quantities_to_the_first_unit():
    from pipeline.sweep_index import swept_coordinate

    v, attrs = swept_coordinate("material.E", ["1 MPa", "500 kPa"])
    np.testing.assert_allclose(v, [1.0, 0.5])
    assert attrs["units"] == "MPa"
    v, attrs = swept_coordinate("geometry.D", ["10 µm", "20 um"])
    assert attrs["units"] == "um" and list(v) == [10.0, 20.0]
    v, _ = swept_coordinate("solver", ["fast", "default"])
    assert v.dtype.kind == "U"
