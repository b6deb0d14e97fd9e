"""One helper for the labelled variables every scene and stage writes.

Every variable of an archive carries ``units`` and ``long_name`` (CF); this is the one place
that builds such an ``xarray.Variable``, so the scenes cannot drift apart in how they label
their output.
"""

from __future__ import annotations


def var(dims, data, units: str, long_name: str, **attrs):
    """``xarray.Variable(dims, data)`` with ``units``, ``long_name`` and any further attributes."""
    import xarray as xr

    return xr.Variable(dims, data, attrs={"units": units, "long_name": long_name, **attrs})
