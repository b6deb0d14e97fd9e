"""Archives: round trip, provenance, content hash, atomic write, compression and checksums."""

import numpy as np
import pytest
import xarray as xr

from pipeline.archive import Provenance, content_hash, open_archive, write_archive
from pipeline.errors import ArchiveError


def sample_dataset():
    t = np.linspace(0, 1, 5)
    return xr.Dataset(
        {"theta": (("time", "plate"), np.arange(15.0).reshape(5, 3),
                   {"units": "rad", "long_name": "plate tilt"})},
        coords={"time": ("time", t, {"units": "1", "long_name": "time / tau_m"}),
                "plate": ("plate", np.arange(3), {"units": "1", "long_name": "plate index"})})


def provenance():
    return Provenance.new(scene="test", config={"a": {"b": 1}}, overrides=["x=1"], seed=3,
                          solver_settings={"rtol": 1e-6}, components=["pinned"])


def test_round_trip(tmp_path):
    ds = sample_dataset()
    path = write_archive(ds, tmp_path / "a.nc", provenance(), title="t")
    back, prov = open_archive(path)
    xr.testing.assert_allclose(back, ds)
    assert prov.config == {"a": {"b": 1}}
    assert prov.overrides == ["x=1"]
    assert prov.seed == 3
    assert prov.components == ["pinned"]
    assert prov.solver_settings == {"rtol": 1e-6}
    assert prov.content_hash == content_hash(back) == content_hash(ds)
    assert back.attrs["Conventions"] == "CF-1.10"
    for key in ("title", "history", "source", "git_commit", "platform", "start_time", "end_time"):
        assert back.attrs[key] != "" or key == "git_commit"
    assert set(prov.package_versions) >= {"numpy", "xarray", "pint", "hydra", "elastocap"}


def test_encoding_compressed_with_checksums(tmp_path):
    import netCDF4

    path = write_archive(sample_dataset(), tmp_path / "a.nc", provenance(), title="t")
    with netCDF4.Dataset(path) as nc:
        filt = nc["theta"].filters()
        assert filt["zlib"] and filt["fletcher32"]


def test_hash_ignores_attributes_but_not_data():
    a, b = sample_dataset(), sample_dataset()
    b.attrs["x"] = "y"
    assert content_hash(a) == content_hash(b)
    b["theta"][0, 0] = 1e-300
    assert content_hash(a) != content_hash(b)


def test_missing_units_rejected(tmp_path):
    ds = sample_dataset()
    ds["bad"] = ("plate", np.ones(3))
    with pytest.raises(ValueError, match="bad"):
        write_archive(ds, tmp_path / "a.nc", provenance(), title="t")
    assert list(tmp_path.iterdir()) == []


def test_atomic_no_partial_file_on_failure(tmp_path, monkeypatch):
    ds = sample_dataset()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", boom)
    with pytest.raises(RuntimeError):
        write_archive(ds, tmp_path / "a.nc", provenance(), title="t")
    assert list(tmp_path.iterdir()) == []


def test_open_errors(tmp_path):
    with pytest.raises(ArchiveError, match="no such archive"):
        open_archive(tmp_path / "none.nc")
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"not netcdf at all")
    with pytest.raises(ArchiveError, match="not a readable NetCDF4 archive"):
        open_archive(bad)
    good = write_archive(sample_dataset(), tmp_path / "g.nc", provenance(), title="t")
    trunc = tmp_path / "trunc.nc"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ArchiveError):
        open_archive(trunc)


def test_compression_where_it_pays(tmp_path):
    import netCDF4

    from pipeline.archive import worth_compressing

    rng = np.random.default_rng(0)
    T, N = 2000, 50
    noisy = 0.5 * np.pi + 1e-3 * np.cumsum(rng.standard_normal((T, N)), axis=0)  # smooth-ish floats
    flags = (rng.random((T, N)) < 0.01).astype(np.int16)
    steps = np.repeat(rng.uniform(0, 1, (T // 100, N)), 100, axis=0)  # piecewise constant floats
    assert not worth_compressing(noisy) and worth_compressing(flags) and worth_compressing(steps)
    assert worth_compressing(noisy[:10])  # small variables: always (costs nothing)
    ds = xr.Dataset({name: (("time", "plate"), x, {"units": "1", "long_name": name})
                     for name, x in (("noisy", noisy), ("flags", flags), ("steps", steps))})
    for complevel, expect in ((1, {"noisy": False, "flags": True, "steps": True}),
                              (0, {"noisy": False, "flags": False, "steps": False})):
        path = write_archive(ds, tmp_path / f"c{complevel}.nc", provenance(), title="t", complevel=complevel)
        with netCDF4.Dataset(path) as nc:
            for name, zipped in expect.items():
                filt = nc[name].filters()
                assert filt["fletcher32"] and bool(filt["zlib"]) == zipped, (complevel, name)
        back, _ = open_archive(path)
        for name in expect:
            np.testing.assert_array_equal(back[name].values, ds[name].values)  # lossless either way


# --- layout: output times that follow the dynamics, chunks along t, ASCII units ---------------

def _series(seed: int, n: int = 400):
    """Smooth series with fast and slow phases, a flag that switches, a per-plate field."""
    rng = np.random.default_rng(seed)
    t = np.sort(np.concatenate([[0.0, 50.0], rng.uniform(0, 50, n - 2)]))
    rate = rng.uniform(0.2, 3.0)
    x = np.exp(-rate * t)[:, None] * rng.normal(size=3) + 0.01 * t[:, None] * rng.normal(size=3)
    flag = (t > rng.uniform(5, 45)).astype(np.int8)
    return xr.Dataset({"x": (("t", "plate"), x, {"units": "1", "long_name": "x"}),
                       "s": ("t", np.sin(0.3 * t) + 2.0, {"units": "1", "long_name": "s"}),
                       "flag": ("t", flag, {"units": "1", "long_name": "flag"})},
                      coords={"t": ("t", t, {"units": "1", "long_name": "time"})})


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rtol", [1e-2, 1e-3])
def test_follow_dynamics_bounds_the_interpolation_error(seed, rtol):
    from pipeline.archive import follow_dynamics

    ds = _series(seed)
    k = follow_dynamics(ds, rtol=rtol)
    assert k[0] == 0 and k[-1] == ds.sizes["t"] - 1 and np.all(np.diff(k) > 0)
    assert k.size < ds.sizes["t"]
    sub = ds.isel(t=k)
    for name in ("x", "s"):
        a = ds[name].values.reshape(ds.sizes["t"], -1)
        back = np.stack([np.interp(ds.t.values, sub.t.values, sub[name].values.reshape(k.size, -1)[:, j])
                         for j in range(a.shape[1])], axis=1)
        assert np.max(np.abs(back - a)) <= rtol * (a.max() - a.min()) * (1 + 1e-5)
        # extremes and the last value exact: a stage's reduce=max/min/final gives the same
        assert sub[name].max() == ds[name].max() and sub[name].min() == ds[name].min()
        np.testing.assert_array_equal(sub[name].isel(t=-1), ds[name].isel(t=-1))
    # a flag change is kept with the time before it: a step plot is the same
    i = int(np.argmax(ds.flag.values))
    assert {i - 1, i} <= set(k.tolist())
    # a finer tolerance keeps more times; 0 keeps all
    assert follow_dynamics(ds, rtol=rtol / 10).size > k.size
    assert follow_dynamics(ds, rtol=0).size == ds.sizes["t"]


def test_run_archives_follow_the_dynamics_with_chunks_along_t(tmp_path):
    import netCDF4

    ds = _series(0, n=2000)
    prov = provenance()
    prov.config = {"archive": {"time_rtol": 1e-3, "float32": False}}
    back, p = open_archive(write_archive(ds, tmp_path / "a.nc", prov, title="t"))
    assert back.sizes["t"] < 2000 and "output times" in back["t"].attrs["output_times"]
    assert p.content_hash == content_hash(back)
    prov.config = {"archive": {"time_rtol": 0.0, "float32": True}}
    full, _ = open_archive(write_archive(ds, tmp_path / "b.nc", prov, title="t"))
    with netCDF4.Dataset(tmp_path / "b.nc") as nc:
        assert nc["x"].chunking() == [256, 3]
    assert full.sizes["t"] == 2000 and full["x"].dtype == np.float32
    np.testing.assert_allclose(full["x"].values, ds["x"].values, rtol=1e-6, atol=1e-7)
    # without an archive section (stage and index archives) nothing is thinned
    same, _ = open_archive(write_archive(ds, tmp_path / "c.nc", provenance(), title="t"))
    assert same.sizes["t"] == 2000


def test_units_are_written_in_ascii(tmp_path):
    ds = sample_dataset()
    ds["theta"].attrs["units"] = "\u00b5m"
    ds["time"].attrs["units"] = "\u00b0"
    back, _ = open_archive(write_archive(ds, tmp_path / "a.nc", provenance(), title="t"))
    assert back["theta"].attrs["units"] == "um" and back["time"].attrs["units"] == "degree"


def test_text_labels_become_index_coordinates_on_reading(tmp_path):
    ds = sample_dataset()
    ds = ds.assign_coords(plate_name=("plate", np.array(["a", "b", "c"], dtype=object),
                                      {"units": "1", "long_name": "plate label"}))
    ds = ds.drop_vars("plate")
    path = write_archive(ds, tmp_path / "a.nc", provenance(), title="t")
    back, prov = open_archive(path)
    np.testing.assert_array_equal(back["theta"].sel(plate="b").values, ds["theta"].values[:, 1])
    assert prov.content_hash == content_hash(back) == content_hash(ds)
    # written again, the label index is not stored: the file keeps the CF auxiliary coordinate
    again, _ = open_archive(write_archive(back, tmp_path / "b.nc", provenance(), title="t"))
    assert content_hash(again) == prov.content_hash
