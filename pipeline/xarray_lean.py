"""Keep xarray from importing dask where no dask object can exist (start-up time).

Why: xarray asks for dask's array type every time it builds a ``Variable`` from numpy data
(``as_compatible_data`` checks for a masked dask array), which imports ``dask.array`` and
with it ``scipy.fft``; and every ``to_netcdf`` asks whether a ``distributed`` client is the
active scheduler, which imports ``distributed`` (with tornado).  For a single run, which
has no dask object at all, the two imports are a large part of its start-up
(``benchmarks/bench_drying.py`` measures the end-to-end time).

The answers do not need the imports: an object can only be a ``dask.array.Array`` if
``dask.array`` has been imported, and a ``distributed.Client`` can only be active if
``distributed`` has been imported.  :func:`install` makes xarray answer from
``sys.modules`` until then, and exactly as before afterwards, so nothing changes where dask
is in use (a sweep on a dask cluster, lazily opened archives).

It touches two private names of xarray (``namedarray.pycompat._cached_duck_array_modules``
and ``backends.*.get_dask_scheduler``); if a future xarray renames them, :func:`install`
does nothing and returns False (the imports simply come back), and
``tests/pipeline/test_archive.py`` notices.
"""

from __future__ import annotations

import sys

_INSTALLED = False


def _duck_dask_module():
    from xarray.namedarray import pycompat

    class LazyDaskModule(pycompat.DuckArrayModule):
        """xarray's record of the dask duck-array module, imported only when dask.array is."""

        def __init__(self) -> None:  # noqa: D107  (no import here, see _real)
            self._loaded = None

        def _real(self):
            if self._loaded is None:
                self._loaded = pycompat.DuckArrayModule("dask")
            return self._loaded

        @property
        def type(self):
            if self._loaded is None and "dask.array" not in sys.modules:
                return ()  # no dask array can exist yet
            return self._real().type

        module = property(lambda self: self._real().module)
        version = property(lambda self: self._real().version)
        available = property(lambda self: self._real().available)

    return LazyDaskModule()


def _scheduler_without_distributed(original):
    def get_dask_scheduler(get=None, collection=None):
        if "distributed" in sys.modules or get is not None or collection is not None:
            return original(get, collection)
        try:
            import dask
        except ImportError:
            return None
        if dask.config.get("scheduler", None) or dask.config.get("get", None):
            return original(get, collection)  # a configured scheduler: let xarray and dask decide
        # What xarray computes here: dask.base.get_scheduler() finds no configured scheduler
        # and, without distributed, no client, so it returns None, which xarray reports as
        # "threaded".  Only the import of distributed (to look for a client) is skipped.
        return "threaded"

    get_dask_scheduler.__doc__ = original.__doc__
    get_dask_scheduler.__wrapped__ = original
    return get_dask_scheduler


def install() -> bool:
    """Make xarray's two dask probes lazy (idempotent).  True if both are in place."""
    global _INSTALLED
    if _INSTALLED:
        return True
    try:
        from xarray.backends import locks, writers
        from xarray.namedarray import pycompat

        cache = pycompat._cached_duck_array_modules
        original = locks.get_dask_scheduler
        if not (isinstance(cache, dict) and callable(original) and writers.get_dask_scheduler is original):
            return False
    except (ImportError, AttributeError):
        return False
    if "dask" not in cache:
        cache["dask"] = _duck_dask_module()
    lazy = _scheduler_without_distributed(original)
    locks.get_dask_scheduler = lazy
    writers.get_dask_scheduler = lazy
    _INSTALLED = True
    return True
