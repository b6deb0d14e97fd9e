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

from pipeline import xarray_lean
from pipeline.errors import ArchiveError

xarray_lean.install()  # no dask import for runs that hold no dask object (start-up time)

CONVENTIONS = "CF-1.10"
CORE_PACKAGES = (
    "numpy", "scipy", "skfem", "xarray", "netCDF4", "dask", "pint", "hydra", "omegaconf",
    "matplotlib", "triangle",
)
#: global attributes holding structured provenance, stored as YAML/JSON text
_STRUCTURED_ATTRS = {"config": "yaml", "solver_settings": "yaml", "package_versions": "json",
                     "overrides": "json", "components": "json", "inputs": "json"}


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
        values = np.asarray(var.values)
        if values.dtype.kind in "OU":
            values = np.asarray(values.astype(str), dtype="U")
        h.update(name.encode())
        h.update(repr((tuple(var.dims), str(values.dtype), values.shape)).encode())
        h.update(np.ascontiguousarray(values).tobytes())
    return h.hexdigest()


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
                   command=" ".join([Path(sys.executable).name, *sys.argv]), seed=seed,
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


def write_archive(ds: xr.Dataset, path: str | os.PathLike, provenance: Provenance,
                  title: str, complevel: int = 1) -> Path:
    """Write ``ds`` with ``provenance`` to ``path`` atomically.  Returns the final path.

    ``complevel`` is zlib's level (after the byte shuffle); level 1 is the default, as
    higher levels cost clearly more write time for files only slightly smaller.  Every
    numeric variable gets HDF5's fletcher32 checksum; it is compressed where that pays
    (:func:`worth_compressing`), and ``complevel=0`` stores everything uncompressed.
    """
    path = Path(path)
    check_self_describing(ds)
    ds = ds.copy()
    for var in ds.variables.values():  # CF/UDUNITS tools read ASCII units only
        if not str(var.attrs["units"]).isascii():
            var.attrs = {**var.attrs, "units": ascii_units(var.attrs["units"])}
    provenance.content_hash = content_hash(ds)
    if not provenance.end_time:
        provenance.end_time = now_iso()
    ds.attrs = {
        "Conventions": CONVENTIONS,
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
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def open_archive(path: str | os.PathLike, load: bool = True) -> tuple[xr.Dataset, Provenance]:
    """Open an archive; return the dataset and its :class:`Provenance`.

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
    return ds, Provenance.from_attrs(ds.attrs)
