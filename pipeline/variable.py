"""One helper for the labelled variables every scene and stage writes.

Every variable of an archive carries ``units`` and ``long_name`` (CF); this is the one place
that builds such an ``xarray.Variable``, so the scenes cannot drift apart in how they label
their output.  :func:`spec` is the same variable as the plain ``(dims, data, attrs)`` tuple
``xarray.Dataset`` accepts in its place (Speed: a run's process that hands its dataset to the
figure helper, :mod:`pipeline.archive_spec`, never imports xarray).
"""

from __future__ import annotations


def spec(dims, data, units: str, long_name: str, **attrs) -> tuple:
    """``(dims, data, attrs)`` with ``units``, ``long_name`` and any further attributes: what
    :func:`var` wraps in an ``xarray.Variable`` (``xarray.Dataset`` takes either)."""
    return tuple(dims), data, {"units": units, "long_name": long_name, **attrs}


def var(dims, data, units: str, long_name: str, **attrs):
    """``xarray.Variable(dims, data)`` with ``units``, ``long_name`` and any further attributes."""
    import xarray as xr

    return xr.Variable(*spec(dims, data, units, long_name, **attrs))
