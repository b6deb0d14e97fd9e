"""A run's dataset as plain arrays, and the figure helper's archive job (Speed, issue 17).

Why: importing xarray (with pandas) costs a fresh process about half a second, on the
critical path of the main job if the run's process builds its dataset itself.  The figure
helper (:mod:`pipeline.figures.parallel`), forked at the very start of ``python -m pipeline
run``, imports xarray, netCDF4 and matplotlib on the second core while the run's process
composes its configuration and simulates.

How: a scene that supports it (``RunContext.dataset_spec``: the drying scenes) returns a
:class:`DatasetSpec` instead of an ``xarray.Dataset``: its variables as ``(dims, data,
attrs)`` tuples (:func:`pipeline.variable.spec`), coordinates and global attributes, and
whether the bundle analysis (:func:`pipeline.stages.bundles.analyse`) is merged in.
:meth:`DatasetSpec.build` makes the dataset from it with exactly the calls the scene made
before, wherever it runs, so the archive is the same.  :func:`write_in_helper` is the
helper's job: build, :func:`pipeline.archive.write_archive`, read the archive back (the
figures are drawn from the archive), keep that dataset in the helper for the PNGs
(:func:`pipeline.figures.lamellae.static_figures_held`), and return to the run's process
what it needs: the log lines of the job, the provenance as written, and the fields the
movie reads (:class:`ArchivedFields`), so that the run's process draws the movie while the
helper draws the PNGs.  If the job fails, the run's process builds and writes the archive
itself (the same code; a full disk then fails there as it always did).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class DatasetSpec:
    """A dataset as plain data: ``xarray.Dataset(data, coords=coords)``, the bundle analysis
    merged in if ``bundles``, then ``attrs`` set one by one, then the variables of ``after``
    assigned one by one (``ds[name] = value``: what a scene adds to the dataset it built)."""

    data: dict
    coords: dict
    attrs: dict = field(default_factory=dict)
    bundles: bool = True
    after: dict = field(default_factory=dict)

    def build(self):
        """The ``xarray.Dataset``."""
        import xarray as xr

        ds = xr.Dataset(self.data, coords=self.coords)
        if self.bundles:
            from pipeline.stages.bundles import analyse

            an = analyse(ds)
            ds = xr.merge([ds, an], compat="override")
        for k, v in self.attrs.items():
            ds.attrs[k] = v
        for k, v in self.after.items():
            ds[k] = v
        return ds


def as_dataset(ds):
    """``ds`` itself, or the dataset of a :class:`DatasetSpec`."""
    return ds.build() if isinstance(ds, DatasetSpec) else ds


#: the archived variables the movie reads (pipeline.figures.movie.render_frames,
#: pipeline.figures.lamellae.movie_indices)
MOVIE_VARIABLES = ("t", "theta", "L_wet_left", "L_wet_right", "half_angle", "wet", "max_bundle_size",
                   "bundle_size", "d", "V_over_d_nominal", "eps")


class _Values:
    def __init__(self, values):
        self.values = values


class ArchivedFields:
    """Some variables of an archive as numpy arrays, read by the helper from the archive it
    wrote, with the part of ``xarray.Dataset``'s interface the movie uses (``ds[name].values``,
    ``name in ds``, ``ds.sizes``, ``ds.attrs``); ``path`` is the archive, for whoever needs
    the whole dataset."""

    def __init__(self, values: dict, sizes: dict, attrs: dict, path: str):
        self._values, self.sizes, self.attrs, self.path = dict(values), dict(sizes), dict(attrs), str(path)

    @classmethod
    def of(cls, ds, path, names=MOVIE_VARIABLES) -> "ArchivedFields":
        return cls({n: np.asarray(ds[n].values) for n in names if n in ds.variables},
                   {str(k): int(v) for k, v in ds.sizes.items()}, {"scene": ds.attrs.get("scene", "")}, path)

    def __contains__(self, name) -> bool:
        return name in self._values

    def __getitem__(self, name) -> _Values:
        return _Values(self._values[name])


#: the dataset the helper read back from the archive it wrote (for the PNG job that follows)
_HELD: dict = {}


class _Capture(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.lines: list = []

    def emit(self, record):
        self.lines.append((record.name, record.levelno, record.getMessage()))


def write_in_helper(ds, path: str, provenance, title: str, keep: bool = True) -> dict:
    """The helper's job: write the archive of ``ds`` (a :class:`DatasetSpec` or dataset) to
    ``path``; ``{"provenance", "logs", "fields"}`` (see the module docstring).  ``keep``: read
    the archive back and hold it for the figures."""
    from pipeline.archive import open_archive, write_archive

    logger = logging.getLogger("pipeline")
    cap, level, propagate = _Capture(), logger.level, logger.propagate
    logger.addHandler(cap)
    logger.setLevel(logging.DEBUG)
    logger.propagate = False  # (a helper forked after logging was set up would also write run.log)
    try:
        _HELD.clear()
        write_archive(as_dataset(ds), path, provenance, title=title)
        fields = None
        if keep:
            ds_read, _ = open_archive(path)
            _HELD["ds"], _HELD["path"] = ds_read, str(path)
            fields = ArchivedFields.of(ds_read, path)
    finally:
        logger.removeHandler(cap)
        logger.setLevel(level)
        logger.propagate = propagate
    return {"provenance": provenance, "logs": cap.lines, "fields": fields}


def held(path: str):
    """The dataset :func:`write_in_helper` read back from ``path`` in this process; KeyError if none."""
    if _HELD.get("path") != str(path):
        raise KeyError(f"no archive {path} held in this process")
    return _HELD["ds"]


def warm_up() -> None:
    """Speed: pay the first-use costs of building, writing and reading an archive (xarray's and
    pandas' lazy imports and first indexes, HDF5's first file, the bundle analysis) in the
    helper while the run simulates, on a 3-plate dataset in a temporary directory, not after
    the simulation.  Nothing is logged and nothing is kept; a failure is ignored (the real job
    reports its own)."""
    import tempfile

    from pipeline.archive import Provenance
    from pipeline.variable import spec

    t = np.linspace(0.0, 1.0, 5)
    theta = 0.5 * np.pi + np.outer(t, [0.0, 0.1, -0.1])
    dummy = DatasetSpec({"theta": spec(("t", "plate"), theta, "rad", "tilt"),
                         "wet": spec(("t", "cell"), np.ones((5, 3), np.int8), "1", "wet"),
                         "d": spec((), np.float64(0.5), "1", "spacing")},
                        {"t": spec(("t",), t, "1", "time"), "plate": spec(("plate",), np.arange(3, dtype=np.int32), "1", "p"),
                         "cell": spec(("cell",), np.arange(3, dtype=np.int32), "1", "c")}, {"stop_reason": "warm-up"})
    prov = Provenance(scene="warm-up", config={"archive": {}}, overrides=[], command="", seed=0, solver_settings={},
                      components=[], start_time="")
    logger = logging.getLogger("pipeline")
    disabled, logger.disabled = logger.disabled, True
    try:
        with tempfile.TemporaryDirectory(prefix="elastocap-warm-up-") as tmp:
            write_in_helper(dummy, str(Path(tmp) / "warm-up.nc"), prov, "warm-up", keep=True)
    except Exception:  # noqa: BLE001 - only a warm-up
        pass
    finally:
        logger.disabled = disabled
        _HELD.clear()


def relog(lines) -> None:
    """Log here the lines a helper's job logged."""
    for name, level, msg in lines:
        logging.getLogger(name).log(level, "%s", msg)
