"""Integrity: ``verify`` (checksums, content hash, --rerun), reproducibility, failed runs.

Archives come from the test-only scene ``reltest_hinge`` (tests/data/scenes, through the
``ELASTOCAP_SCENE_PATH`` plugin hook) and from the ``params`` scene.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from pipeline.archive import content_hash, open_archive
from pipeline.integrity import verify

ROOT = Path(__file__).resolve().parents[2]
SCENE_DIR = ROOT / "tests" / "data" / "scenes"
HINGE = ["+exp.scene=reltest_hinge", "+exp.n_steps=300", "figures=false"]


@pytest.fixture(autouse=True, scope="module")
def scene_path():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ELASTOCAP_SCENE_PATH", str(SCENE_DIR))
        yield


def produce(overrides: list[str], run_dir: Path) -> Path:
    """Compose, prepare and execute a run in-process (what the job does inside Hydra)."""
    from pipeline.compose import compose
    from pipeline.errors import SolverFailure
    from pipeline.runner import execute, prepare

    prep = prepare(compose(overrides), run_dir)
    try:
        return execute(prep, overrides)
    except SolverFailure:
        return run_dir / "reltest_hinge.nc"


@pytest.fixture(scope="module")
def hinge(tmp_path_factory) -> Path:
    return produce(HINGE, tmp_path_factory.mktemp("hinge"))


@pytest.fixture
def copy(hinge, tmp_path):
    def make(name="a.nc"):
        return Path(shutil.copy(hinge, tmp_path / name))
    return make


def read_all(path: Path) -> dict:
    with netCDF4.Dataset(path) as nc:
        nc.set_auto_maskandscale(False)
        return {k: np.array(v[...]) for k, v in nc.variables.items()}


# ----------------------------------------------------------------------------------------
# verify
# ----------------------------------------------------------------------------------------

def test_good_archive_verifies(hinge):
    v = verify(hinge)
    assert v.status == 0, v.line()
    assert v.line().startswith(f"OK {hinge}: 3 variables read, checksums, content hash ")
    assert "and attributes hash match" in v.line()
    assert "status=complete" in v.line()


def test_edited_value_is_corruption(copy):
    a = copy()
    with netCDF4.Dataset(a, "r+") as nc:  # a legitimate write: the HDF5 checksums are updated
        nc["theta"][5] = nc["theta"][5] + 1e-9
    v = verify(a)
    assert v.status == 1
    assert v.line().startswith(f"CORRUPT {a}: content hash mismatch: the data were changed after writing")


def test_edited_value_with_a_forged_hash_is_caught_by_rerun(copy):
    a = copy()
    with netCDF4.Dataset(a, "r+") as nc:
        nc["omega"][10] = 0.5
    ds, prov = open_archive(a)
    with netCDF4.Dataset(a, "r+") as nc:
        nc.setncattr("content_hash", content_hash(ds))
    from pipeline.integrity import stamp_attributes_hash

    stamp_attributes_hash(a)  # a thorough forger re-stamps the attributes hash too
    assert verify(a).status == 0  # consistent in itself ...
    v = verify(a, rerun=True)  # ... but not what the configuration produces
    assert v.status == 1
    assert v.line().startswith(f"MISMATCH {a}: rerun mismatch: omega max |difference| ")


def test_rerun_reproduces_the_data(hinge):
    v = verify(hinge, rerun=True)
    assert v.status == 0, v.line()
    assert v.line().endswith("rerun reproduces the data exactly")


def test_rerun_tolerance(copy):
    a = copy()
    with netCDF4.Dataset(a, "r+") as nc:
        nc["theta"][3] = nc["theta"][3] * (1 + 1e-12)
    ds, _ = open_archive(a)
    with netCDF4.Dataset(a, "r+") as nc:
        nc.setncattr("content_hash", content_hash(ds))
    from pipeline.integrity import stamp_attributes_hash

    stamp_attributes_hash(a)
    assert verify(a, rerun=True).status == 1
    v = verify(a, rerun=True, rtol=1e-9)
    assert v.status == 0 and "rerun matches within rtol=1e-09" in v.line()


def test_truncated_archive_is_unreadable(hinge, tmp_path):
    data = hinge.read_bytes()
    for n in (len(data) // 2, len(data) - 1, 512, 5):
        a = tmp_path / f"trunc{n}.nc"
        a.write_bytes(data[:n])
        v = verify(a)
        assert v.status == 2, (n, v.line())
        what = f"truncated, {n} of its {len(data)} bytes" if n > 48 else "not an archive"
        assert v.line().startswith(f"UNREADABLE {a}: not a readable NetCDF4/HDF5 file") and what in v.line()


def test_removed_provenance_is_corruption(copy):
    a = copy()
    with netCDF4.Dataset(a, "r+") as nc:
        nc.delncattr("content_hash")
    v = verify(a)
    assert v.status == 1 and ("no content_hash attribute" in v.line() or "attributes hash mismatch" in v.line())


def attrs_hash(path: Path) -> str:
    from pipeline.integrity import attributes_hash

    with netCDF4.Dataset(path) as nc:
        return attributes_hash(nc)


def test_flipped_bytes(hinge, tmp_path):
    """Flip one byte at a time: the superblock, then all over the file.

    ``verify`` must never crash and never call a file intact whose data or attributes
    changed; flips in the data chunks are checksum failures (1), flips in HDF5 metadata
    corruption (1), and only a damaged signature or end-of-file address reads as not an
    HDF5 file / truncated (2).  (Each variant is a new file: HDF5 may reuse the metadata of
    a file a failed open left behind when a path is overwritten in place.)
    """
    original, original_attrs = read_all(hinge), attrs_hash(hinge)
    data = bytes(hinge.read_bytes())
    outcomes = {0: 0, 1: 0, 2: 0}
    checksum_failures, unreadable = 0, []
    positions = list(range(48)) + list(range(48, len(data), max(1, len(data) // 150)))
    for pos in positions:
        flipped = bytearray(data)
        flipped[pos] ^= 0x5A
        a = tmp_path / f"flip{pos}.nc"
        a.write_bytes(bytes(flipped))
        v = verify(a)
        outcomes[v.status] += 1
        checksum_failures += "fails its HDF5 checksum" in v.line()
        if v.status == 2:
            unreadable.append(pos)
        if v.status == 0:
            now = read_all(a)
            assert now.keys() == original.keys(), pos
            for k in now:
                np.testing.assert_array_equal(now[k], original[k], err_msg=f"byte {pos}: {k} changed, verify said OK")
            assert attrs_hash(a) == original_attrs, f"byte {pos}: attributes changed, verify said OK"
        a.unlink()
    assert checksum_failures >= 10, outcomes
    assert outcomes[1] > outcomes[2] and outcomes[1] >= 40, outcomes
    assert set(range(8)) <= set(unreadable) and all(p < 48 for p in unreadable), unreadable


def test_attributes_hash_detects_edited_provenance(copy):
    from pipeline.integrity import stamp_attributes_hash

    a = copy()
    v = verify(a)  # write_archive stamps the attributes hash
    assert "attributes not covered" not in v.line()
    assert v.status == 0 and "checksums, content hash " in v.line() and "... and attributes hash match" in v.line()
    with netCDF4.Dataset(a, "r+") as nc:  # what ncatted would do
        nc.setncattr("seed", 12345)
    v = verify(a)
    assert v.status == 1
    assert v.line().startswith(f"CORRUPT {a}: attributes hash mismatch: the provenance or metadata were changed")


def test_failed_run_archive_verifies_and_reruns(tmp_path):
    p = produce([*HINGE, "+exp.fail_at=120", "+exp.fail_kind=solver"], tmp_path)
    v = verify(p, rerun=True)
    assert v.status == 0, v.line()
    assert "status=failed (step-size underflow at step 120" in v.line()
    assert v.line().endswith("rerun reproduces the data exactly")


def test_verify_command_line(hinge, copy, tmp_path):
    """One real process: several archives, the highest status wins, one line each, no traceback."""
    bad = copy("bad.nc")
    with netCDF4.Dataset(bad, "r+") as nc:
        nc["theta"][0] = 3.0
    env = {**os.environ, "ELASTOCAP_SCENE_PATH": str(SCENE_DIR)}
    p = subprocess.run([sys.executable, "-m", "pipeline", "verify", "--rerun", str(hinge), str(bad)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert p.stdout.strip().splitlines() == [verify(hinge, rerun=True).line()]
    assert p.stderr.strip().splitlines() == [verify(bad).line()]
    assert p.stderr.startswith(f"CORRUPT {bad}: content hash mismatch")


# ----------------------------------------------------------------------------------------
# reproducibility
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("overrides", [HINGE, ["+exp=params"]], ids=["reltest_hinge", "params"])
def test_same_config_and_seed_give_identical_data(overrides, tmp_path):
    runs = [open_archive(produce([*overrides, f"seed={s}"], tmp_path / f"r{i}"))[1].content_hash
            for i, s in enumerate((7, 7, 8))]
    assert runs[0] == runs[1]
    if overrides is HINGE:  # random forcing: another seed, other data
        assert runs[2] != runs[0]


# ----------------------------------------------------------------------------------------
# failed runs: a failed archive, the reason, the trajectory so far, exit status 1
# ----------------------------------------------------------------------------------------

def test_elastocap_error_becomes_a_failed_archive(tmp_path):
    """A real process: the physics raises ConvergenceError; no traceback, exit 1, failed archive."""
    env = {**os.environ, "ELASTOCAP_SCENE_PATH": str(SCENE_DIR)}
    env.pop("HYDRA_FULL_ERROR", None)
    p = subprocess.run([sys.executable, "-m", "pipeline", "run", *HINGE, "+exp.fail_at=50",
                        f"hydra.run.dir={tmp_path}"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert p.stderr.strip() == ("error: the run failed: ConvergenceError: Newton did not converge at step 50; "
                                "the archive records it with status=failed")
    path = Path(p.stdout.strip().splitlines()[-1])
    assert path == tmp_path / "reltest_hinge.nc"
    ds, prov = open_archive(path)
    assert prov.status == "failed"
    assert prov.failure_reason == "ConvergenceError: Newton did not converge at step 50"
    assert verify(path).status == 0


def test_solver_failure_keeps_the_trajectory_up_to_the_failure(tmp_path, monkeypatch, capsys):
    from pipeline.__main__ import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", *HINGE, "archive.time_rtol=0", "+exp.fail_at=80", "+exp.fail_kind=solver",
              f"hydra.run.dir={tmp_path}/run"])
    assert info.value.code == 1
    out, err = capsys.readouterr()
    assert "error: the run failed: step-size underflow at step 80" in err
    ds, prov = open_archive(tmp_path / "run" / "reltest_hinge.nc")
    assert prov.status == "failed" and prov.failure_reason.startswith("step-size underflow at step 80")
    assert ds.sizes["t"] == 81 and ds["t"].values[-1] == pytest.approx(0.8)
    full, _ = open_archive(produce([*HINGE, "archive.time_rtol=0"], tmp_path / "full"))  # every output time kept
    np.testing.assert_array_equal(ds["theta"].values, full["theta"].values[:81])


# ----------------------------------------------------------------------------------------
# no downgrade (issue #15 item 3): a missing hash is not OK, every group is covered
# ----------------------------------------------------------------------------------------

def test_deleting_the_attributes_hash_then_editing_is_not_ok(copy):
    """The downgrade of issue #15: edit ``seed``, delete ``attributes_hash``: was OK, now CORRUPT."""
    from pipeline.commands.verify import main as verify_main

    a = copy()
    with netCDF4.Dataset(a, "r+") as nc:
        nc.setncattr("seed", 12345)
        nc.delncattr("attributes_hash")
    v = verify(a)
    assert v.status == 1
    assert v.line().startswith(f"CORRUPT {a}: no attributes_hash attribute: the hash of the provenance was removed")
    assert verify_main([str(a)]) == 1


@pytest.mark.parametrize("deleted", [("attributes_hash",), ("content_hash",), ("attributes_hash", "content_hash"),
                                     ("attributes_hash", "content_hash", "scene")])
def test_an_elastocap_archive_without_its_hashes_is_not_ok(copy, deleted):
    a = copy()
    with netCDF4.Dataset(a, "r+") as nc:
        for k in deleted:
            nc.delncattr(k)
    v = verify(a)
    assert v.status == 1, v.line()
    for k in set(deleted) & {"attributes_hash", "content_hash"}:
        assert f"no {k} attribute" in v.line()


def _add_group(path: Path, where: str = "extra", restamp: bool = False) -> None:
    with netCDF4.Dataset(path, "r+") as nc:
        g = nc
        for name in where.split("/"):
            g = g.createGroup(name)
        g.createDimension("k", 3)
        g.createVariable("x", "f8", ("k",))[:] = [1.0, 2.0, 3.0]
    if restamp:
        from pipeline.integrity import stamp_attributes_hash

        stamp_attributes_hash(path)


@pytest.mark.parametrize("where", ["extra", "a/b/c"])
@pytest.mark.parametrize("restamp", [False, True], ids=["as-is", "attributes-hash-restamped"])
def test_a_subgroup_added_with_data_is_covered(copy, where, restamp):
    a = copy()
    assert attrs_hash(a) == attrs_hash(copy("b.nc"))
    _add_group(a, where, restamp)
    v = verify(a)
    assert v.status == 1, v.line()
    assert v.line().startswith(f"CORRUPT {a}: content hash mismatch: the data were changed after writing")
    assert "group(s) " in v.line() and v.line().endswith(f"/{where}/ besides the root")


def test_tree_content_hash_of_the_root_alone_is_the_stored_hash(hinge):
    from pipeline.integrity import tree_content_hash

    ds, prov = open_archive(hinge)
    assert tree_content_hash({"/": ds}) == prov.content_hash == content_hash(ds)
    sub = ds[["theta"]]
    assert tree_content_hash({"/": ds, "/g/": sub}) != prov.content_hash
    assert tree_content_hash({"/": ds, "/g/": sub}) != tree_content_hash({"/": ds, "/h/": sub})


def test_a_netcdf_file_not_from_elastocap_is_unreadable_not_ok(tmp_path):
    p = tmp_path / "other.nc"
    with netCDF4.Dataset(p, "w") as nc:
        nc.createDimension("k", 2)
        nc.createVariable("x", "f8", ("k",))[:] = [1.0, 2.0]
    v = verify(p)
    assert v.status == 2 and "not an elastocap archive" in v.line()


# ----------------------------------------------------------------------------------------
# archive_is_intact: the cheap check sweeps call before reusing an archive
# ----------------------------------------------------------------------------------------

def test_archive_is_intact_agrees_with_verify(hinge, copy, tmp_path):
    from pipeline.integrity import archive_is_intact

    ok, why = archive_is_intact(hinge)
    assert ok and why == verify(hinge).line().split(": ", 1)[1]
    cases = {}
    edited = copy("edited.nc")
    with netCDF4.Dataset(edited, "r+") as nc:
        nc["theta"][5] = nc["theta"][5] + 1e-9
    cases[edited] = "content hash mismatch"
    seed = copy("seed.nc")
    with netCDF4.Dataset(seed, "r+") as nc:
        nc.setncattr("seed", 3)
    cases[seed] = "attributes hash mismatch"
    grp = copy("group.nc")
    _add_group(grp)
    cases[grp] = "content hash mismatch"
    data = hinge.read_bytes()
    trunc = tmp_path / "trunc.nc"
    trunc.write_bytes(data[: len(data) // 2])
    cases[trunc] = "truncated"
    cases[tmp_path / "missing.nc"] = "no such file"
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"not an archive at all")
    cases[junk] = "not an archive"
    for p, what in cases.items():
        ok, why = archive_is_intact(p)
        assert not ok and what in why, (p, why)
        assert why == verify(p).line().split(": ", 1)[1]


def test_archive_is_intact_never_passes_a_changed_file(hinge, tmp_path):
    """Flip one byte at 30 places: intact only where the data and attributes read back unchanged."""
    from pipeline.integrity import archive_is_intact

    original, original_attrs = read_all(hinge), attrs_hash(hinge)
    data = bytes(hinge.read_bytes())
    failed = 0
    for pos in range(48, len(data), max(1, len(data) // 30)):
        flipped = bytearray(data)
        flipped[pos] ^= 0xA5
        a = tmp_path / f"flip{pos}.nc"
        a.write_bytes(bytes(flipped))
        ok, why = archive_is_intact(a)
        if ok:
            now = read_all(a)
            assert now.keys() == original.keys() and attrs_hash(a) == original_attrs, pos
            for k in now:
                np.testing.assert_array_equal(now[k], original[k], err_msg=f"byte {pos}: intact, but {k} changed")
        else:
            failed += 1
            assert "\n" not in why and why, pos
        a.unlink()
    assert failed >= 10
