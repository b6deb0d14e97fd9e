"""The sweep index (one row per run) and :func:`open_sweep`, a sweep as one xarray Dataset.

The index ``ROOT/<exp>/<sweep-id>/index.nc`` is an archive (written with
:func:`pipeline.archive.write_archive`) with one row per run: its overrides, the swept values
(as text, and as numbers where they are numbers), config hash, status, wall times, archive
path (relative to the index) and error message.  :func:`read_index` reads it back as
:class:`RunRecord` rows; :func:`open_sweep` opens the runs' archives as one Dataset.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from pipeline.errors import ArchiveError

INDEX_NAME = "index.nc"
#: statuses of a run in a sweep index; ``complete`` and ``skipped`` have a complete archive
STATUSES = ("complete", "skipped", "failed", "error", "cancelled")
OK_STATUSES = ("complete", "skipped")


@dataclass
class RunRecord:
    """One row of a sweep index."""

    index: int
    overrides: list
    swept: dict
    config_hash: str = ""
    status: str = "pending"
    wall_time_s: float = math.nan  #: the scene's run time, as recorded in its archive
    job_time_s: float = math.nan  #: time this sweep spent on the run (compose, run, write)
    cpu_time_s: float = math.nan  #: CPU time of the worker process for the run (job_time_s >> it: oversubscribed)
    archive: str = ""  #: absolute path (relative to the index inside the index file)
    error: str = ""
    content_hash: str = ""
    worker: str = ""
    note: str = ""  #: e.g. that a damaged archive was not reused and the run was done again

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES



def _strvar(values: Iterable[str], long_name: str):
    import xarray as xr

    arr = np.array([str(v) for v in values], dtype=object)
    return xr.Variable(("run",), arr.astype(str) if arr.size else np.array([], dtype="U1"),
                       attrs={"units": "1", "long_name": long_name})


def write_index(records: Sequence[RunRecord], path: Path, meta: dict, wall_time_s: float) -> Path:
    """Write the sweep index archive (one row per run) to ``path``."""
    import xarray as xr

    from pipeline.archive import Provenance, write_archive

    path = Path(path)
    raw_keys = list(meta.get("axes", {}))
    keys = [k.lstrip("+~") for k in raw_keys]  # "+exp.a" was swept: the key is exp.a
    recs = sorted(records, key=lambda r: r.index)

    def rel(p: str) -> str:
        if not p:
            return ""
        try:
            return os.path.relpath(p, path.parent)
        except ValueError:  # other drive (Windows)
            return p

    swept = np.array([[str(r.swept.get(k, r.swept.get(k.lstrip("+~"), ""))) for k in raw_keys] for r in recs], dtype=object).reshape(len(recs), len(keys))
    ds = xr.Dataset(
        {
            "overrides": _strvar((json.dumps(r.overrides) for r in recs), "the run's overrides (JSON list)"),
            "config_hash": _strvar((r.config_hash for r in recs), "SHA-256 of the resolved config (pipeline.hashing)"),
            "status": _strvar((r.status for r in recs), "complete | skipped (reused archive) | failed | error | cancelled"),
            "archive": _strvar((rel(r.archive) for r in recs), "the run's archive, relative to this index"),
            "error": _strvar((r.error for r in recs), "error message of a failed run"),
            "content_hash": _strvar((r.content_hash for r in recs), "content hash of the run's archive"),
            "worker": _strvar((r.worker for r in recs), "dask worker that did the run"),
            "note": _strvar((r.note for r in recs), "what the sweep noticed about the run (a damaged archive run again)"),
            "wall_time": xr.Variable(("run",), np.array([r.wall_time_s for r in recs], dtype=float),
                                     attrs={"units": "s", "long_name": "the scene's run time, from its archive"}),
            "job_time": xr.Variable(("run",), np.array([r.job_time_s for r in recs], dtype=float),
                                    attrs={"units": "s", "long_name": "time this sweep spent on the run"}),
            "cpu_time": xr.Variable(("run",), np.array([r.cpu_time_s for r in recs], dtype=float),
                                    attrs={"units": "s", "long_name": "CPU time of the worker for the run"}),
            "swept_value": xr.Variable(("run", "key"), swept.astype(str) if swept.size else np.zeros((len(recs), len(keys)), dtype="U1"),
                                       attrs={"units": "1", "long_name": "value of each swept key"}),
        },
        coords={"run": ("run", np.array([r.index for r in recs], dtype=np.int64), {"units": "1", "long_name": "run number"}),
                "key": ("key", np.array(keys, dtype=str) if keys else np.array([], dtype="U1"),
                        {"units": "1", "long_name": "swept configuration key"})},
    )
    prov = Provenance.new(scene=f"sweep:{meta.get('exp', '')}", config=meta, overrides=list(meta.get("overrides", [])),
                          seed=0, solver_settings={}, components=[])
    counts = {s: sum(r.status == s for r in recs) for s in STATUSES}
    prov.extra.update({"wall_time_s": round(wall_time_s, 3), "counts": counts})
    return write_archive(ds, path, prov, title=f"elastocap sweep index: {meta.get('exp', '')}/{meta.get('sweep_id', '')}")


def read_index(path: Path | str) -> list[RunRecord]:
    """The records of a sweep index, with absolute archive paths."""
    from pipeline.archive import open_archive

    path = Path(path)
    if path.is_dir():
        path = path / INDEX_NAME
    ds, prov = open_archive(path)
    if not prov.scene.startswith("sweep:"):
        raise ArchiveError(f"{path}: an archive, but not a sweep index (scene {prov.scene!r})")
    keys = [str(k) for k in ds["key"].values]
    out = []
    for i in range(ds.sizes["run"]):
        a = str(ds["archive"].values[i])
        out.append(RunRecord(
            index=int(ds["run"].values[i]), overrides=json.loads(str(ds["overrides"].values[i])),
            swept={k: str(ds["swept_value"].values[i, j]) for j, k in enumerate(keys)},
            config_hash=str(ds["config_hash"].values[i]), status=str(ds["status"].values[i]),
            wall_time_s=float(ds["wall_time"].values[i]), job_time_s=float(ds["job_time"].values[i]),
            cpu_time_s=float(ds["cpu_time"].values[i]) if "cpu_time" in ds else math.nan,
            archive=str((path.parent / a).resolve()) if a else "", error=str(ds["error"].values[i]),
            content_hash=str(ds["content_hash"].values[i]), worker=str(ds["worker"].values[i]),
            note=str(ds["note"].values[i]) if "note" in ds else ""))
    return out


def index_archives(path: Path | str) -> list[Path]:
    """Archives of the runs of a sweep index that have a complete archive."""
    return [Path(r.archive) for r in read_index(path) if r.ok and r.archive]



# ----------------------------------------------------------------------------------------
# A sweep as one Dataset
# ----------------------------------------------------------------------------------------

#: coordinates :func:`open_sweep` adds from the index (one value per run)
RUN_COORDS = {
    "run_status": "status of the run in the sweep index (complete | skipped | failed | error | cancelled)",
    "run_archive": "absolute path of the run's archive (pipeline.archive.open_archive reads its provenance)",
    "run_config_hash": "SHA-256 of the run's resolved configuration",
    "run_content_hash": "content hash of the run's archive",
    "run_overrides": "the run's overrides (JSON list)",
}


def _index_path(path: Path | str) -> Path:
    path = Path(path)
    return path / INDEX_NAME if path.is_dir() else path


def swept_coordinate(key: str, values: Sequence[str]) -> tuple[np.ndarray, dict]:
    """The values of a swept key as a coordinate: numbers where every value is a number or a
    quantity (converted to the units of the first, units in the attributes), else text."""
    from pipeline.axes import _as_number
    from pipeline.errors import ConfigError
    from pipeline.archive import ascii_units

    attrs = {"long_name": f"swept configuration key {key}", "units": "1"}
    texts = [str(v) for v in values]
    try:
        if all(t.lstrip("+-").isdigit() for t in texts):
            return np.array([int(t) for t in texts], dtype=np.int64), attrs
        nums = [_as_number(key, t) for t in texts]
    except ConfigError:
        return np.array(texts, dtype=str), attrs
    unit = nums[0][1]
    out = []
    for (v, u), text in zip(nums, texts):
        if u != unit:
            from pipeline.units import Q_

            try:
                v = float(Q_(v, u).to(unit).magnitude)
            except Exception:  # noqa: BLE001 - not convertible: keep the text
                return np.array(texts, dtype=str), attrs
        out.append(v)
    attrs["units"] = ascii_units(unit)
    return np.asarray(out, dtype=float), attrs


def _is_full_product(records: Sequence[RunRecord], keys: list[str]) -> bool:
    combos = [tuple(r.swept.get(k, "") for k in keys) for r in records]
    size = 1
    for j in range(len(keys)):
        size *= len({c[j] for c in combos})
    return bool(keys) and len(set(combos)) == len(combos) == size


def sweep_archives(index: Path | str) -> tuple[list[RunRecord], list[RunRecord]]:
    """(all records, records with a complete archive) of a sweep index.

    Used by :func:`open_sweep` and ``python -m pipeline stage --sweep``, so that both read the
    same runs.
    """
    recs = read_index(_index_path(index))
    return recs, [r for r in recs if r.ok and r.archive]


def open_sweep(index: Path | str, chunks: dict | str | None = None):
    """Open the archives of a sweep as one lazily loaded :class:`xarray.Dataset`.

    Parameters
    ----------
    index : path-like
        The sweep's ``index.nc`` (or the directory holding it).
    chunks : dict or "auto", optional
        Dask chunks of each archive (default ``{}``: the archive's own chunks, i.e. chunks
        along ``t`` for the time series).

    Returns
    -------
    xarray.Dataset
        Every data variable of the runs' archives, backed by dask (nothing is read until it is
        computed or plotted).

        * Each swept key is a **dimension** with the swept values as a numeric coordinate
          (``material.E`` in the units of its first value, in the ``units`` attribute; integer
          keys such as ``seed`` as integers; text values such as ``solver`` as text) when the
          sweep is the full cartesian product of its keys, as ``python -m pipeline sweep``
          makes it: ``ds.sel({"exp.V_over_d": 0.8, "seed": 1})``.  Otherwise the runs lie along
          a ``run`` dimension with the swept keys as coordinates on it
          (``ds.where(ds["seed"] == 1, drop=True)``, or ``ds.set_index(run=[...])``).
        * **Common times**: runs whose archives keep different output times (they follow
          each run's dynamics) are put on the union of those times within each run's span:
          float series interpolated linearly, integer and flag series carried forward, which
          is what the archive's ``archive.time_rtol`` guarantees to within that tolerance.
        * **Padding**: the runs are aligned on their coordinates (outer join).  A run that
          stopped earlier than the others (a shorter ``t``), a run with fewer plates, or a
          run without a complete archive (failed, cancelled: its ``run_status`` says so) is
          padded with NaN (integer and boolean variables become float so that NaN can mark
          the padding).  Dimensions without a coordinate in the archives are aligned by
          position (an integer coordinate 0, 1, ... is added).  ``ds[var].notnull()`` is
          the mask of real values; ``run_t_end`` is each run's last output time.
        * **Provenance**: the coordinates ``run_archive``, ``run_config_hash``,
          ``run_content_hash``, ``run_status`` and ``run_overrides`` hold each run's record;
          ``pipeline.archive.open_archive(ds.run_archive.sel(...).item())[1]`` is the run's
          full :class:`~pipeline.archive.Provenance`.  Global attributes that all runs share
          are kept; ``sweep_index`` is the index's absolute path.

    Raises
    ------
    ArchiveError
        The index is not a sweep index, no run has a complete archive, or an archive does
        not open.
    """
    import xarray as xr

    path = _index_path(index).resolve()
    if not path.exists():
        raise ArchiveError(f"{path}: no such sweep index")
    records, ok = sweep_archives(path)
    if not ok:
        raise ArchiveError(f"{path}: no run of this sweep has a complete archive")
    ids, raw = xr.open_dataset(path, engine="netcdf4"), None
    try:
        keys = [str(k) for k in ids["key"].values]
        raw = ids.attrs.get("config", "")
    finally:
        ids.close()
    parts = []
    for r in ok:
        try:
            ds = xr.open_dataset(r.archive, engine="netcdf4", chunks={} if chunks is None else chunks)
        except Exception as err:  # noqa: BLE001 - netCDF4/HDF5 raise several types
            raise ArchiveError(f"{r.archive}: not a readable NetCDF4 archive ({type(err).__name__}: {err})") from None
        from pipeline.archive import label_indexes

        ds = label_indexes(ds)
        free = {d: np.arange(n) for d, n in ds.sizes.items() if d not in ds.coords}
        ds = ds.assign_coords({d: (d, v, {"long_name": f"position along {d}", "units": "1"}) for d, v in free.items()})
        if "t" in ds.dims and "t" in ds.coords:
            ds = ds.assign_coords(run_t_end=((), float(ds["t"].values[-1]) if ds.sizes["t"] else np.nan,
                                             {"long_name": "last output time of the run",
                                              "units": ds["t"].attrs.get("units", "1")}))
        parts.append(ds)
    parts = [p.expand_dims(run=[r.index]) for p, r in zip(_on_common_times(parts), ok)]
    ds = xr.concat(parts, dim="run", data_vars="all", coords="different", compat="equals", join="outer",
                   combine_attrs="drop_conflicts", fill_value=np.nan)
    meta = _run_table(records, keys)
    full = _is_full_product(records, keys)
    ds = ds.reindex(run=meta["run"].values)  # failed runs: NaN rows
    ds = xr.merge([ds, meta], compat="override", join="left", combine_attrs="override")
    if full:
        ds = ds.set_index(run=keys).unstack("run")
        ds = ds.transpose(*keys, ...)
        for k in keys:
            ds[k].attrs.update(meta[k].attrs)
    ds.attrs.update({"sweep_index": str(path), "swept_keys": json.dumps(keys),
                     "sweep_layout": "full product: one dimension per swept key" if full
                     else "one run dimension, swept keys as coordinates on it"})
    if raw:
        ds.attrs["sweep_config"] = raw
    return ds


def _on_common_times(parts: list, dim: str = "t") -> list:
    """Each run on the union of the runs' output times, within its own time span.

    A run's archive keeps the output times its dynamics need (``archive.time_rtol``,
    :func:`pipeline.archive.follow_dynamics`): between them a float series is linear in time
    within that tolerance, and an integer or flag series is constant (its changes are kept
    with the time before them).  So on the union grid, floats are interpolated linearly and
    integers carried forward; after the run's last time everything is NaN (padding).
    """
    import xarray as xr

    grids = [np.asarray(p[dim].values, float) for p in parts if dim in p.dims]
    if len(grids) < 2 or all(g.size == grids[0].size and np.array_equal(g, grids[0]) for g in grids):
        return parts
    union = np.unique(np.concatenate(grids))
    out = []
    for p in parts:
        if dim not in p.dims or np.array_equal(np.asarray(p[dim].values, float), union):
            out.append(p)
            continue
        t = np.asarray(p[dim].values, float)
        inside = union[(union >= t[0]) & (union <= t[-1])]
        along = [n for n, v in p.variables.items() if dim in v.dims and n != dim]
        floats = [n for n in along if p[n].dtype.kind == "f"]
        others = [n for n in along if n not in floats]
        pieces = []
        if floats:
            pieces.append(p[floats].chunk({dim: -1}).interp({dim: inside}, assume_sorted=True))
        if others:
            pieces.append(p[others].reindex({dim: inside}, method="ffill"))
        rest = p.drop_vars(along)
        q = xr.merge([rest.drop_dims(dim, errors="ignore"), *pieces], compat="override", join="outer",
                     combine_attrs="override")
        q[dim].attrs = p[dim].attrs
        out.append(q)
    return out


def _run_table(records: Sequence[RunRecord], keys: list[str]):
    import xarray as xr

    run = np.array([r.index for r in records], dtype=np.int64)
    coords: dict = {"run": ("run", run, {"long_name": "run number in the sweep index", "units": "1"})}
    for k in keys:
        values, attrs = swept_coordinate(k, [r.swept.get(k, "") for r in records])
        coords[k] = ("run", values, attrs)
    cols = {"run_status": [r.status for r in records], "run_archive": [r.archive for r in records],
            "run_config_hash": [r.config_hash for r in records],
            "run_content_hash": [r.content_hash for r in records],
            "run_overrides": [json.dumps(r.overrides) for r in records]}
    for name, values in cols.items():
        coords[name] = ("run", np.array(values, dtype=str), {"long_name": RUN_COORDS[name], "units": "1"})
    return xr.Dataset(coords=coords)
