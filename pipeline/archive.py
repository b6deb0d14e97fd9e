"""Self-describing NetCDF4 archives with full provenance.

One run writes one archive.  Every variable carries ``units`` and ``long_name`` (CF
style); the global attributes carry the conventions, the command line, the full composed
configuration, the Hydra overrides, the git commit, package versions, platform, times,
seed, solver settings, the model components used, a status, and a SHA-256 content hash of
the data variables and coordinates (independent of attributes and timestamps, so that the
same configuration and seed give the same hash).

Archives are written atomically (temporary file in the same directory, fsync, rename),
compressed, with HDF5 fletcher32 checksums.  :func:`open_archive` returns the dataset and
its provenance as Python objects.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
import yaml

from pipeline.errors import ArchiveError

CONVENTIONS = "CF-1.10"
CORE_PACKAGES = (
    "numpy", "scipy", "skfem", "xarray", "netCDF4", "dask", "pint", "hydra", "omegaconf",
    "matplotlib", "triangle",
)
#: global attributes holding structured provenance, stored as YAML/JSON text
_STRUCTURED_ATTRS = {"config": "yaml", "solver_settings": "yaml", "package_versions": "json",
                     "overrides": "json", "components": "json", "inputs": "json"}


def command_line(scene: str, overrides) -> str:
    """A command that can be pasted into a shell to make this archive again (issue #14).

    A scene run: ``python -m pipeline run`` with its overrides (from any process: a sweep
    worker too).  A stage, sweep index or accuracy table: the command line of this process.
    """
    import shlex

    if scene and ":" not in scene:
        return shlex.join(["python", "-m", "pipeline", "run", *[str(o) for o in overrides]])
    import pipeline

    argv = getattr(pipeline, "COMMAND_ARGV", None)
    return shlex.join(["python", "-m", "pipeline", *argv] if argv is not None
                      else [Path(sys.executable).name, *sys.argv])


def _package_versions() -> dict[str, str]:
    from importlib import metadata

    names = {"skfem": "scikit-fem", "hydra": "hydra-core"}
    out = {"python": sys.version.split()[0]}
    for mod in CORE_PACKAGES:
        try:
            out[mod] = metadata.version(names.get(mod, mod))
        except metadata.PackageNotFoundError:
            out[mod] = "not installed"
    try:
        out["elastocap"] = metadata.version("elastocap")
    except metadata.PackageNotFoundError:
        from elastocap import __version__

        out["elastocap"] = __version__
    return out


def git_state(repo: Path | None = None) -> tuple[str, bool]:
    """Return (commit, dirty) of the source tree, or ("unknown", True) outside git."""
    repo = repo or Path(__file__).resolve().parent.parent
    procs = []
    try:
        # both at once: each costs a few tens of milliseconds of every run's start-up
        for args in (["rev-parse", "HEAD"], ["status", "--porcelain", "--untracked-files=no"]):
            procs.append(subprocess.Popen(["git", *args], cwd=repo, stdout=subprocess.PIPE,
                                          stderr=subprocess.DEVNULL, text=True))
        outs = [p.communicate(timeout=10)[0] for p in procs]
        if any(p.returncode != 0 for p in procs):
            return "unknown", True
        return outs[0].strip(), bool(outs[1].strip())
    except (OSError, subprocess.SubprocessError):
        for p in procs:
            p.kill()
        return "unknown", True


def content_hash(ds: xr.Dataset) -> str:
    """SHA-256 over names, dims, dtypes, shapes and bytes of all data variables and coordinates.

    Attributes (including provenance and timestamps) do not enter, so identical data give
    identical hashes.
    """
    h = hashlib.sha256()
    for name in sorted(map(str, ds.variables)):
        var = ds.variables[name]
        if LABEL_INDEX_ATTR in var.attrs:
            continue  # added on reading by label_indexes(), not stored
        values = np.asarray(var.values)
        if values.dtype.kind in "OU":
            values = np.asarray(values.astype(str), dtype="U")
        h.update(name.encode())
        h.update(repr((tuple(var.dims), str(values.dtype), values.shape)).encode())
        h.update(np.ascontiguousarray(values).tobytes())
    return h.hexdigest()


#: attribute of the index coordinates :func:`label_indexes` adds on reading
LABEL_INDEX_ATTR = "label_index_of"


def label_indexes(ds: xr.Dataset) -> xr.Dataset:
    """Text labels as index coordinates: ``ds.sel(route="model")``, ``ds.sel(component="x")``.

    In the file, a text-labelled dimension ``D`` (``route``, ``component``, ``pattern``) has
    the labels in an auxiliary coordinate ``D_name`` (CF 1.10 wants coordinate variables
    numeric; labels are auxiliary coordinates, section 6.1).  On reading, a dimension without
    a coordinate variable whose ``D_name`` is a 1-D text coordinate gets ``D`` as an index
    coordinate with those labels (``label_index_of`` says from which; :func:`content_hash`
    ignores it).
    """
    new = {}
    for dim in ds.dims:
        aux = f"{dim}_name"
        if dim in ds.variables or aux not in ds.variables:
            continue
        var = ds.variables[aux]
        if var.dims != (dim,) or var.dtype.kind not in "OUS":
            continue
        new[dim] = (dim, np.asarray(var.values).astype(str),
                    {"long_name": var.attrs.get("long_name", dim), "units": "1", LABEL_INDEX_ATTR: aux})
    return ds.assign_coords(new) if new else ds


@dataclass
class Provenance:
    """Everything an archive says about what produced it."""

    scene: str
    config: dict
    overrides: list[str]
    command: str
    seed: int
    solver_settings: dict
    components: list[str]
    start_time: str
    end_time: str = ""
    status: str = "complete"
    failure_reason: str = ""
    git_commit: str = ""
    git_dirty: bool = True
    package_versions: dict = field(default_factory=dict)
    platform: str = ""
    content_hash: str = ""
    inputs: dict = field(default_factory=dict)  #: archives a stage read: path -> content hash
    extra: dict = field(default_factory=dict)

    @classmethod
    def new(cls, scene: str, config: dict, overrides: list[str], seed: int,
            solver_settings: dict, components: list[str], inputs: dict | None = None) -> "Provenance":
        commit, dirty = git_state()
        return cls(scene=scene, config=config, overrides=list(overrides),
                   command=command_line(scene, overrides), seed=seed,
                   solver_settings=solver_settings, components=list(components),
                   start_time=now_iso(), git_commit=commit, git_dirty=dirty,
                   package_versions=_package_versions(),
                   platform=f"{platform.platform()} ({platform.machine()}, {os.cpu_count()} cpus)",
                   inputs=dict(inputs or {}))

    def to_attrs(self) -> dict[str, Any]:
        a = {
            "scene": self.scene,
            "command": self.command,
            "seed": int(self.seed),
            "start_time": self.start_time,
            "end_time": self.end_time,
            "status": self.status,
            "failure_reason": self.failure_reason,
            "git_commit": self.git_commit,
            "git_dirty": int(bool(self.git_dirty)),
            "platform": self.platform,
            "content_hash": self.content_hash,
        }
        for key, kind in _STRUCTURED_ATTRS.items():
            val = getattr(self, key)
            a[key] = yaml.safe_dump(val, sort_keys=True) if kind == "yaml" else json.dumps(val, sort_keys=True)
        for k, v in self.extra.items():
            a[f"extra_{k}"] = json.dumps(v, sort_keys=True)
        return a

    @classmethod
    def from_attrs(cls, attrs: dict[str, Any]) -> "Provenance":
        kw: dict[str, Any] = {}
        for key, kind in _STRUCTURED_ATTRS.items():
            raw = attrs.get(key, "")
            kw[key] = (yaml.safe_load(raw) if kind == "yaml" else json.loads(raw)) if raw else (
                {} if key not in ("overrides", "components") else [])
        extra = {k[6:]: json.loads(v) for k, v in attrs.items() if k.startswith("extra_")}
        return cls(scene=attrs.get("scene", ""), command=attrs.get("command", ""),
                   seed=int(attrs.get("seed", 0)), start_time=attrs.get("start_time", ""),
                   end_time=attrs.get("end_time", ""), status=attrs.get("status", ""),
                   failure_reason=attrs.get("failure_reason", ""),
                   git_commit=attrs.get("git_commit", ""), git_dirty=bool(int(attrs.get("git_dirty", 1))),
                   platform=attrs.get("platform", ""), content_hash=attrs.get("content_hash", ""),
                   extra=extra, **kw)


def now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


#: non-ASCII characters pint and the scenes put into unit strings, and their UDUNITS spelling
_ASCII_UNITS = {"\u00b5": "u", "\u03bc": "u", "\u00b2": "2", "\u00b3": "3", "\u00b7": " ", "\u22c5": " ",
                "\u00b0": "degree", "\u2212": "-", "\u207b\u00b9": "-1", "\u207b\u00b2": "-2", "\u207b": "-",
                "\u00b9": "1", "\u2126": "ohm", "\u03a9": "ohm"}


def ascii_units(text: str) -> str:
    """A unit string in ASCII, as UDUNITS and CF tools expect it (``um``, not ``\u00b5m``)."""
    text = str(text)
    if text.isascii():
        return text
    for k in sorted(_ASCII_UNITS, key=len, reverse=True):
        text = text.replace(k, _ASCII_UNITS[k])
    return text.encode("ascii", "replace").decode()


def check_self_describing(ds: xr.Dataset) -> None:
    """Raise ValueError unless every variable and coordinate has ``units`` and ``long_name``."""
    missing = [str(n) for n, v in ds.variables.items()
               if "units" not in v.attrs or "long_name" not in v.attrs]
    if missing:
        raise ValueError(f"variables without units/long_name attributes: {', '.join(missing)}")


#: a large variable is zlib-compressed only if a sample of it shrinks at least this much.
#: Integer, flag and piecewise-constant fields shrink many times over for almost no time;
#: the float64 mantissas of smooth time series (tilts, volumes, radii) shrink well under 2x
#: at the price of most of an archive's write time (benchmarks/bench_drying.py times the
#: end-to-end run).
MIN_COMPRESSION_RATIO = 2.0
_SAMPLE_BYTES = 1 << 16  #: variables up to this size are always compressed (it costs nothing)


def worth_compressing(values: np.ndarray, complevel: int = 1) -> bool:
    """True if zlib at ``complevel`` after the byte shuffle shrinks ``values`` by
    :data:`MIN_COMPRESSION_RATIO` or more, judged on 16 blocks spread over the array."""
    a = np.ascontiguousarray(values).reshape(-1)
    if a.nbytes <= _SAMPLE_BYTES:
        return True
    per = max(1, _SAMPLE_BYTES // (16 * a.itemsize))
    starts = np.linspace(0, a.size - per, 16).astype(np.int64)
    sample = np.concatenate([a[i:i + per] for i in starts])
    shuffled = sample.view(np.uint8).reshape(-1, a.itemsize).T.tobytes()  # HDF5's shuffle
    import zlib

    return len(shuffled) >= MIN_COMPRESSION_RATIO * len(zlib.compress(shuffled, max(1, complevel)))


# ----------------------------------------------------------------------------------------
# Layout: output times that follow the dynamics, chunks along t, optional float32
# ----------------------------------------------------------------------------------------

#: data variables along ``t`` that are other measures of time: written as coordinates of ``t``
TIME_COORDS = ("time_s",)
#: default of ``archive.time_rtol`` (see :func:`follow_dynamics`)
TIME_RTOL = 1e-3
#: chunk length along ``t`` of the time series (a figure or a stage reading a time window
#: reads only its chunks; a whole chunk is checksummed and decompressed at a time)
T_CHUNK = 256


#: time series the figures draw on a log axis: :func:`follow_dynamics` also bounds the
#: interpolation error of their log10
LOG_SERIES = ("phi_std",)


def follow_dynamics(ds: xr.Dataset, dim: str = "t", rtol: float = TIME_RTOL) -> np.ndarray:
    """The output times (indices along ``dim``) an archive keeps: dense around events, sparse
    while nothing moves.

    Kept are the first and last time, every time at which an integer or flag variable
    (bundle ids and sizes, meniscus case, wet flags, counts) or the finiteness of a float
    changes, together with the time before it (so step plots and event times are exact) and
    the two after it (the snapshot figures show a bundle just after it forms), the
    times of the largest and smallest value of every float variable (so ``reduce=max/min``
    of a stage is exact), and as few other times as needed for **linear interpolation** in
    time between kept times to reproduce every float time series, at every discarded time,
    within ``rtol`` times that variable's range over the run (and, for the series of
    :data:`LOG_SERIES` where they span more than two decades, their log10 within ``rtol`` of
    the log range, so that a log axis shows the same curve).  ``rtol = 0`` keeps every time.

    The selection is greedy refinement: in every interval between kept times where the
    interpolation error is too large, the time of the largest error is added, until none is.
    """
    n = ds.sizes.get(dim, 0)
    if rtol <= 0 or n <= 2 or dim not in ds.coords:
        return np.arange(n)
    t = np.asarray(ds[dim].values, dtype=float)
    keep = np.zeros(n, bool)
    keep[[0, -1]] = True
    cols = []
    for name, var in ds.data_vars.items():
        if dim not in var.dims:
            continue
        a = np.asarray(var.transpose(dim, ...).values).reshape(n, -1)
        if a.dtype.kind in "iub":
            idx = np.flatnonzero(np.any(a[1:] != a[:-1], axis=1))
            for off in range(4):  # the time before a change, the change, and the two after it
                keep[np.minimum(idx + off, n - 1)] = True
        elif a.dtype.kind == "f" and a.size:
            fin = np.isfinite(a)
            idx = np.flatnonzero(np.any(fin[1:] != fin[:-1], axis=1))
            keep[idx] = keep[idx + 1] = True
            if not fin.any():
                continue
            hi_t, lo_t = np.where(fin, a, -np.inf).max(axis=1), np.where(fin, a, np.inf).min(axis=1)
            keep[int(np.argmax(hi_t))] = keep[int(np.argmin(lo_t))] = True
            span = float(hi_t.max() - lo_t.min())
            if span > 0:
                cols.append((np.where(fin, a, 0.0) / (span * rtol)).astype(np.float32))
            lo = float(lo_t.min())
            if name in LOG_SERIES and lo > 0 and hi_t.max() > 100 * lo:
                la = np.log10(np.where(fin, a, lo))
                cols.append((la / ((la.max() - la.min()) * rtol)).astype(np.float32))
    if not cols:
        return np.flatnonzero(keep)
    A = np.concatenate(cols, axis=1)  # float32: the tolerance is 1 in these units
    dirty = ~keep  # times whose interpolation error must be (re)computed
    err = np.zeros(n)
    while True:
        k = np.flatnonzero(keep)
        rows = np.flatnonzero(dirty)
        if rows.size:
            pos = np.searchsorted(k, rows, side="right") - 1
            L, R = k[pos], k[np.minimum(pos + 1, k.size - 1)]
            w = ((t[rows] - t[L]) / (t[R] - t[L]))[:, None]
            aL = A[L]
            d = A[rows]
            d -= aL
            step = A[R]  # (A[R] - aL) * w in place: the same float32 operations, fewer temporaries
            step -= aL
            step *= w.astype(np.float32)
            d -= step
            np.abs(d, out=d)
            err[rows] = d.max(axis=1)
        err[keep] = 0.0
        seg = np.maximum.reduceat(err, k[:-1])  # worst error in each interval [k_j, k_j+1)
        bad = np.flatnonzero(seg > 1.0)
        if not bad.size:
            return k
        dirty[:] = False
        for j in bad:
            lo, hi = k[j], k[j + 1]
            keep[lo + int(np.argmax(err[lo:hi]))] = True
            dirty[lo + 1:hi] = True
        dirty &= ~keep


def archive_layout(config: dict | None) -> dict:
    """``archive.*`` of a run's configuration, with defaults: time_rtol, float32."""
    import math

    from pipeline.errors import ConfigError

    a = (config or {}).get("archive") or {}
    rtol = a.get("time_rtol", TIME_RTOL)
    if isinstance(rtol, bool) or not isinstance(rtol, (int, float)) or not (math.isfinite(rtol) and 0 <= rtol < 1):
        raise ConfigError(f"archive.time_rtol: expected a number in [0, 1) (0 keeps every output time), got {rtol!r}")
    return {"time_rtol": float(rtol), "float32": bool(a.get("float32", False))}


def apply_layout(ds: xr.Dataset, config: dict | None, dim: str = "t") -> xr.Dataset:
    """The dataset as archived under ``archive.*`` of ``config`` (a scene's run; stage and
    index archives have no ``archive`` key and no ``t`` to thin): output times thinned with
    :func:`follow_dynamics`, float64 time series stored as float32 if ``archive.float32``.

    The attributes of ``dim`` record what was done (``output_times``, ``comment``).
    """
    if "archive" not in (config or {}) or dim not in ds.dims:
        return ds
    lay = archive_layout(config)
    n = ds.sizes[dim]
    keep = follow_dynamics(ds, dim, lay["time_rtol"])
    if keep.size < n:
        ds = ds.isel({dim: keep})
    if lay["float32"]:
        for name, var in ds.data_vars.items():
            if dim in var.dims and var.dtype == np.float64:
                ds[name] = var.astype(np.float32)
    if dim in ds.coords:
        note = (f"{keep.size} of the run's {n} output times, chosen so that linear interpolation in {dim} "
                f"reproduces every time series within archive.time_rtol = {lay['time_rtol']:g} of its range "
                "(events, extremes and the ends kept exactly; pipeline.archive.follow_dynamics)"
                if keep.size < n else f"all {n} output times")
        ds[dim].attrs = {**ds[dim].attrs, "output_times": note}
    return ds


def write_archive(ds: xr.Dataset, path: str | os.PathLike, provenance: Provenance,
                  title: str, complevel: int = 1) -> Path:
    """Write ``ds`` with ``provenance`` to ``path`` atomically.  Returns the final path.

    ``complevel`` is zlib's level (after the byte shuffle); level 1 is the default, as
    higher levels cost clearly more write time for files only slightly smaller.  Every
    numeric variable gets HDF5's fletcher32 checksum; it is compressed where that pays
    (:func:`worth_compressing`), and ``complevel=0`` stores everything uncompressed.
    Time series are chunked along ``t`` (:data:`T_CHUNK`); a run's archive keeps the output
    times of :func:`apply_layout` (``archive.time_rtol``, ``archive.float32``).
    """
    path = Path(path)
    check_self_describing(ds)
    ds = apply_layout(ds.copy(), provenance.config)
    ds = ds.drop_vars([n for n, v in ds.variables.items() if LABEL_INDEX_ATTR in v.attrs])
    # time in seconds is a second coordinate of t (ds.swap_dims(t="time_s") plots in seconds)
    ds = ds.set_coords([n for n in TIME_COORDS if n in ds.data_vars and ds[n].dims == ("t",)])
    for var in ds.variables.values():  # CF/UDUNITS tools read ASCII units only
        if not str(var.attrs["units"]).isascii():
            var.attrs = {**var.attrs, "units": ascii_units(var.attrs["units"])}
    provenance.content_hash = content_hash(ds)
    if not provenance.end_time:
        provenance.end_time = now_iso()
    # a UGRID mesh (pipeline/archive_ugrid.py) adds its convention to CF's
    ugrid = any(v.attrs.get("cf_role") == "mesh_topology" for v in ds.variables.values())
    ds.attrs = {
        "Conventions": f"{CONVENTIONS} UGRID-1.0" if ugrid else CONVENTIONS,
        "title": title,
        "institution": "elastocap",
        "source": f"elastocap {provenance.package_versions.get('elastocap', '')}",
        "history": f"{provenance.end_time}: {provenance.command}",
        "references": "Wei et al., Proc. R. Soc. A 471, 20140593 (2015), arXiv:1408.0748",
        **{k: v for k, v in ds.attrs.items() if k not in ("Conventions", "title", "history", "source")},
        **provenance.to_attrs(),
    }
    encoding = {}
    for name, var in ds.variables.items():
        enc: dict[str, Any] = {}
        if var.dtype.kind in "fiub" and var.ndim > 0:
            enc = {"fletcher32": True}
            if complevel > 0 and worth_compressing(var.values, complevel):
                enc.update(zlib=True, complevel=complevel, shuffle=True)
            if "t" in var.dims and var.ndim > 1 and var.sizes["t"] > T_CHUNK:
                enc["chunksizes"] = tuple(T_CHUNK if d == "t" else var.sizes[d] for d in var.dims)
        if var.dtype.kind == "f":
            enc["_FillValue"] = None if name in ds.coords else np.nan
        encoding[name] = enc
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding)
        from pipeline.integrity import stamp_attributes_hash

        stamp_attributes_hash(tmp)  # so that `verify` detects edited provenance too
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except BaseException as err:
        from pipeline.diskspace import disk_full, is_disk_full

        full = is_disk_full(err, tmp)  # before the unlink gives the space back
        tmp.unlink(missing_ok=True)
        if full:  # Reliability: one line, not HDF5's traceback (pipeline/diskspace.py)
            raise disk_full("the archive", path, int(ds.nbytes) + (64 << 10),
                            "nothing partial was kept") from None
        raise
    if "t" in ds.dims:
        import logging

        logging.getLogger("pipeline").info("archive size: %.2f MB (%s)", path.stat().st_size / 1e6,
                                           ds["t"].attrs.get("output_times", f"{ds.sizes['t']} output times"))
    return path


def open_archive(path: str | os.PathLike, load: bool = True) -> tuple[xr.Dataset, Provenance]:
    """Open an archive; return the dataset and its :class:`Provenance`.

    Text-labelled dimensions get index coordinates (:func:`label_indexes`):
    ``ds.sel(route="model")``.

    Parameters
    ----------
    path : path-like
        The ``.nc`` file.
    load : bool
        Load the data into memory and close the file (default).  With ``False`` the data stay
        lazy (dask-backed where chunks are requested by the caller).

    Raises
    ------
    ArchiveError
        If the file does not exist, is not a NetCDF4 archive, or is truncated.
    """
    path = Path(path)
    if not path.exists():
        raise ArchiveError(f"{path}: no such archive")
    ds = None
    try:
        ds = xr.open_dataset(path, engine="netcdf4")
        if load:
            ds = ds.load()
            ds.close()
    except Exception as err:  # netCDF4/HDF5 raise OSError, RuntimeError, ValueError variously
        if ds is not None:  # a handle left open would let HDF5 reuse stale metadata later
            ds.close()
        raise ArchiveError(f"{path}: not a readable NetCDF4 archive ({type(err).__name__}: {err})") from None
    if "scene" not in ds.attrs:
        raise ArchiveError(f"{path}: a NetCDF file, but not an elastocap archive (no provenance)")
    return label_indexes(ds), Provenance.from_attrs(ds.attrs)
