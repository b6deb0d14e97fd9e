"""Reading many archives lazily: one number per archive for the stages over sweeps.

:func:`config_value`, :func:`axis_value` (a config key, a scalar variable, or a derived
group of an archive's configuration) and :func:`scalar_values` (one number per archive,
reduced with dask without loading whole archives).
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from pipeline.errors import ConfigError, PipelineError
from pipeline.hashing import config_hash

_MISSING = object()
_RAISE = object()


def config_value(config: dict, key: str, default: Any = _RAISE) -> Any:
    """``config["exp"]["V_over_d"]`` for ``key="exp.V_over_d"``; KeyError if absent."""
    node: Any = config
    for part in key.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        else:
            if default is _RAISE:
                raise KeyError(key)
            return default
    return node


_GROUPS_CACHE: dict[str, dict] = {}


def _derived_rows(config: dict) -> dict:
    """Derived quantities and groups (pipeline.params rows) of an archive's config, by key."""
    from omegaconf import OmegaConf

    from pipeline.config import physical_inputs
    from pipeline.params import derive

    h = config_hash(config)
    if h not in _GROUPS_CACHE:
        _GROUPS_CACHE[h] = {r.key: r.value for r in derive(physical_inputs(OmegaConf.create(config)))}
    return _GROUPS_CACHE[h]


def _as_number(key: str, value: Any) -> tuple[float, str]:
    import pint

    from pipeline.units import Q_

    if isinstance(value, pint.Quantity):
        return float(value.magnitude), (f"{value.units:~C}" or "1")
    if isinstance(value, bool) or value is None:
        raise ConfigError(f"{key}: not a number ({value!r})")
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value), "1"
    try:
        q = Q_(str(value))
    except Exception:  # noqa: BLE001 - pint raises several types
        raise ConfigError(f"{key}: {value!r} is neither a number nor a quantity with units") from None
    if isinstance(q, pint.Quantity):
        return float(q.magnitude), (f"{q.units:~C}" or "1")
    return float(q), "1"


def axis_value(inp: Any, key: str) -> tuple[float, str]:
    """The value of ``key`` for one stage input, as (magnitude, units).

    Looked up, in order, as a key of the archive's provenance config (``exp.V_over_d``,
    ``material.E``: quantity strings are parsed with pint), as a scalar data variable of the
    archive, and as a derived quantity or group of its config (``k_b``, ``tau_m``, ``d``).
    """
    cfg = inp.provenance.config or {}
    raw = config_value(cfg, key, default=_MISSING)
    if raw is not _MISSING:
        return _as_number(key, raw)
    ds = inp.dataset
    if key in ds.variables and ds[key].ndim == 0:
        return float(ds[key].values), str(ds[key].attrs.get("units", "1"))
    try:
        rows = _derived_rows(cfg)
    except (PipelineError, ImportError, KeyError, AttributeError, TypeError, ValueError):
        rows = {}
    if key in rows:
        return _as_number(key, rows[key])
    raise ConfigError(f"{key}: not a config key, scalar variable or derived group of {inp.path}")


def axis_long_name(inp: Any, key: str) -> str:
    """A readable name of ``key`` for an axis label: the ``long_name`` of a scalar variable,
    the description of a derived quantity or group, else the key itself (a config key)."""
    cfg = inp.provenance.config or {}
    if config_value(cfg, key, default=_MISSING) is not _MISSING:
        from pipeline.params import input_description

        desc = input_description(key)
        return f"{desc} ({key})" if desc != key.rsplit(".", 1)[-1] else key
    ds = inp.dataset
    if key in ds.variables and ds[key].ndim == 0:
        return str(ds[key].attrs.get("long_name", key))
    try:
        from omegaconf import OmegaConf

        from pipeline.config import physical_inputs
        from pipeline.params import derive

        desc = {r.key: r.description for r in derive(physical_inputs(OmegaConf.create(cfg)))}
    except Exception:  # noqa: BLE001 - a label only: fall back to the key
        desc = {}
    return f"{desc[key]} ({key})" if desc.get(key) else key


def axis_values(inputs: Sequence[Any], key: str) -> tuple[np.ndarray, str]:
    """:func:`axis_value` for every input, converted to the units of the first."""
    from pipeline.units import Q_

    vals = [axis_value(i, key) for i in inputs]
    unit = vals[0][1]
    out = []
    for (v, u), inp in zip(vals, inputs):
        if u != unit:
            try:
                v = float(Q_(v, u).to(unit).magnitude)
            except Exception:  # noqa: BLE001
                raise ConfigError(f"{key}: {inp.path} has it in {u!r}, not convertible to {unit!r}") from None
        out.append(v)
    return np.asarray(out, dtype=float), unit


REDUCTIONS = ("none", "final", "initial", "max", "min", "mean", "absmax")


def _reduced(da, variable: str, reduce: str, dim: Optional[str], path: Any):
    if reduce not in REDUCTIONS:
        raise ConfigError(f"reduce: expected one of {', '.join(REDUCTIONS)}, got {reduce!r}")
    if reduce == "none":
        if da.size != 1:
            raise ConfigError(f"{variable}: has shape {dict(da.sizes)} in {path}, not a scalar; "
                              f"give reduce=final|max|min|mean|absmax (and dim=...)")
        return da.squeeze()
    if dim is not None and dim not in da.dims:
        raise ConfigError(f"dim: {variable} in {path} has no dimension {dim!r} (it has {list(da.dims)})")
    if reduce in ("final", "initial"):
        d = dim or next((n for n in ("t", "time") if n in da.dims), da.dims[0] if len(da.dims) == 1 else None)
        if d is None:
            raise ConfigError(f"dim: {variable} has dimensions {list(da.dims)}; say along which to take the {reduce} value")
        out = da.isel({d: -1 if reduce == "final" else 0})
    elif reduce == "absmax":
        out = abs(da).max(dim) if dim else abs(da).max()
    else:
        out = getattr(da, reduce)(dim) if dim else getattr(da, reduce)()
    if out.size != 1:
        raise ConfigError(f"{variable}: still has shape {dict(out.sizes)} after reduce={reduce}; give dim=... "
                          "or a further reduction")
    return out.squeeze()


def scalar_values(inputs: Sequence[Any], variable: str, reduce: str = "none", dim: Optional[str] = None
                  ) -> tuple[np.ndarray, str, str]:
    """One number per input: ``variable`` (reduced), computed with dask in one pass.

    Inputs are opened lazily (``Stage.lazy=True``); each variable is wrapped in dask chunks
    so that only the reduction's result, not the archive, is held in memory.

    Returns
    -------
    values : ndarray of float
    units : str
        The variable's ``units`` attribute (of the first input).
    long_name : str
    """
    import dask

    lazy = []
    units, long_name = "1", variable
    for n, inp in enumerate(inputs):
        ds = inp.dataset
        if variable not in ds.variables:
            have = ", ".join(sorted(map(str, ds.data_vars))) or "none"
            raise ConfigError(f"{variable}: no such variable in {inp.path} (it has: {have})")
        da = ds[variable]
        if n == 0:
            units, long_name = str(da.attrs.get("units", "1")), str(da.attrs.get("long_name", variable))
        if da.ndim > 0:
            da = da.chunk("auto")
        lazy.append(_reduced(da, variable, reduce, dim, inp.path).data)
    values = dask.compute(*lazy, scheduler="threads")
    return np.asarray([float(np.asarray(v)) for v in values], dtype=float), units, long_name


def label(key: str, unit: str) -> str:
    """Axis label ``key [unit]``."""
    return key if unit in ("", "1") else f"{key} [{unit}]"
