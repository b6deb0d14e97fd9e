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


# ------------------------------------------------------------------------------------------
# pipeline.xarray_lean: no dask import where no dask object can exist, same answers otherwise
# ------------------------------------------------------------------------------------------
def test_writing_an_archive_imports_no_dask_array_nor_distributed(tmp_path):
    import json
    import subprocess
    import sys
    import textwrap
    from pathlib import Path

    code = textwrap.dedent(f"""
        import json, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_archive import provenance, sample_dataset
        from pipeline import xarray_lean
        from pipeline.archive import open_archive, write_archive
        path = write_archive(sample_dataset(), {str(tmp_path / 'a.nc')!r}, provenance(), title="t")
        open_archive(path)
        print(json.dumps({{"installed": xarray_lean.install(),
                          "dask.array": "dask.array" in sys.modules,
                          "distributed": "distributed" in sys.modules}}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[2])
    assert out.returncode == 0, out.stderr
    # If xarray renamed the private names, install() says False: the probes are then eager again
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {
        "installed": True, "dask.array": False, "distributed": False}


def test_lazy_dask_probes_answer_as_xarray_does():
    import dask
    import dask.array as da
    from xarray.backends import locks, writers
    from xarray.namedarray import pycompat

    from pipeline import xarray_lean

    assert xarray_lean.install()
    lazy, original = locks.get_dask_scheduler, locks.get_dask_scheduler.__wrapped__
    assert writers.get_dask_scheduler is lazy
    assert lazy() == original() == "threaded"
    for scheduler, name in (("processes", "multiprocessing"), ("threads", "threaded"), ("sync", "threaded")):
        with dask.config.set(scheduler=scheduler):
            assert lazy() == original() == name
    # once dask.array is imported, dask arrays are recognised as before
    assert da.Array in pycompat.array_type("dask")
    v = xr.Variable(("x",), da.ones(4, chunks=2))
    assert isinstance(v._data, da.Array) and v.chunks == ((2, 2),)
    assert pycompat.mod_version("dask") == pycompat.DuckArrayModule("dask").version


def test_lazy_scheduler_probe_sees_a_distributed_client():
    distributed = pytest.importorskip("distributed")
    from xarray.backends import locks

    from pipeline import xarray_lean

    assert xarray_lean.install()
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1,
                            dashboard_address=None):
        assert locks.get_dask_scheduler() == locks.get_dask_scheduler.__wrapped__() == "distributed"
    assert locks.get_dask_scheduler() == "threaded"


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
