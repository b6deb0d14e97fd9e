"""Stage ``phase_diagram``: a scalar summary of many runs over one or two swept config keys.

``python -m pipeline stage phase_diagram --sweep INDEX variable=final_bundle_size
x=exp.V_over_d y=material.alpha [reduce=final dim=time]``

For every input archive the stage reads the axis values (``x``, optionally ``y``) from the
archive's own provenance config (a dotted config key such as ``exp.V_over_d`` or
``material.E``, quantity strings parsed with pint), or a scalar variable of the archive, or
a derived group of its config (``k_b``, ``d``; see :func:`pipeline.axes.axis_value`), and one
number from ``variable`` (a scalar, or reduced with ``reduce=final|initial|max|min|mean|absmax``
along ``dim``).  Archives are opened lazily and reduced with dask.  Runs that share a grid
point (several seeds) are averaged; the spread and the count are kept.

Output: ``<variable>(y, x)`` (mean), ``<variable>_std(y, x)``, ``n_runs(y, x)``, and the
per-run table (``run_x``, ``run_y``, ``run_value``, ``run_content_hash``) sorted so that the
archive does not depend on the order of its inputs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.stages import Stage


def compute(inputs, variable: str, x: str, y: Optional[str] = None, reduce: str = "none",
            dim: Optional[str] = None):
    import xarray as xr

    from pipeline.axes import axis_long_name, axis_values, scalar_values

    values, vunits, vlong = scalar_values(inputs, variable, reduce=reduce, dim=dim)
    xs, xunits = axis_values(inputs, x)
    if y is not None:
        ys, yunits = axis_values(inputs, y)
    else:
        ys, yunits = np.zeros_like(xs), "1"
    hashes = np.array([str(i.provenance.content_hash) for i in inputs], dtype=str)
    order = np.lexsort((hashes, values, xs, ys))
    xs, ys, values, hashes = xs[order], ys[order], values[order], hashes[order]
    ux, uy = np.unique(xs), np.unique(ys)
    shape = (len(uy), len(ux))
    total, sq, count = np.zeros(shape), np.zeros(shape), np.zeros(shape, dtype=np.int64)
    ix, iy = np.searchsorted(ux, xs), np.searchsorted(uy, ys)
    finite = np.isfinite(values)
    np.add.at(total, (iy[finite], ix[finite]), values[finite])
    np.add.at(count, (iy[finite], ix[finite]), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        dev = np.where(finite, values - mean[iy, ix], 0.0)
        np.add.at(sq, (iy, ix), dev**2)
        std = np.where(count > 1, np.sqrt(sq / np.maximum(count - 1, 1)), np.where(count == 1, 0.0, np.nan))
    reduced = "" if reduce == "none" else f", {reduce}" + (f" over {dim}" if dim else "")
    coords = {"x": ("x", ux, {"units": xunits, "long_name": axis_long_name(inputs[0], x), "config_key": x})}
    dims: tuple = ("x",)
    sel = (0,)
    if y is not None:
        coords["y"] = ("y", uy, {"units": yunits, "long_name": axis_long_name(inputs[0], y), "config_key": y})
        dims, sel = ("y", "x"), ()
    pick = (lambda a: a[sel]) if sel else (lambda a: a)
    ds = xr.Dataset(
        {
            variable: (dims, pick(mean), {"units": vunits, "long_name": f"{vlong} (mean over runs{reduced})"}),
            f"{variable}_std": (dims, pick(std), {"units": vunits, "long_name": f"standard deviation of {variable} over runs"}),
            "n_runs": (dims, pick(count), {"units": "1", "long_name": "number of runs at this point"}),
            "run_x": ("run", xs, {"units": xunits, "long_name": f"{x} of each run"}),
            "run_y": ("run", ys, {"units": yunits, "long_name": f"{y} of each run" if y else "unused (1-D diagram)"}),
            "run_value": ("run", values, {"units": vunits, "long_name": f"{variable} of each run{reduced}"}),
            "run_content_hash": ("run", hashes, {"units": "1", "long_name": "content hash of each run's archive"}),
        },
        coords={**coords, "run": ("run", np.arange(len(xs)), {"units": "1", "long_name": "run (sorted by y, x)"})},
    )
    ds.attrs.update({"stage_variable": variable, "stage_x": x, "stage_y": y or ""})
    return ds


def figures(ds, outdir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.axes import label

    var = ds.attrs.get("stage_variable") or next(v for v in ds.data_vars if not v.startswith(("run_", "n_runs")))
    da = ds[var]
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    xl = label(ds["x"].attrs.get("long_name", "x"), ds["x"].attrs.get("units", "1"))
    vl = label(str(da.attrs.get("long_name", var)).replace(" (mean over runs", "\n(mean over runs"),
               da.attrs.get("units", "1"))
    if "y" in da.dims:
        x, y = ds["x"].values, ds["y"].values

        def edges(c):
            if len(c) == 1:
                return np.array([c[0] - 0.5, c[0] + 0.5])
            mid = (c[1:] + c[:-1]) / 2
            return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])

        m = ax.pcolormesh(edges(x), edges(y), np.ma.masked_invalid(da.values), shading="flat", cmap="viridis")
        fig.colorbar(m, ax=ax, label=vl)
        if da.size <= 144:
            for j, yy in enumerate(y):
                for i, xx in enumerate(x):
                    v = da.values[j, i]
                    if np.isfinite(v):
                        ax.text(xx, yy, f"{v:.3g}", ha="center", va="center", fontsize=7, color="w")
        ax.set_ylabel(label(ds["y"].attrs.get("long_name", "y"), ds["y"].attrs.get("units", "1")))
    else:
        ax.errorbar(ds["x"].values, da.values, yerr=ds[f"{var}_std"].values, marker="o", ms=3, capsize=2)
        ax.set_ylabel(vl)
    ax.set_xlabel(xl)
    ax.set_title(f"{var}: {int(ds['n_runs'].sum())} runs", fontsize=10)
    out = Path(outdir) / f"phase_diagram_{var}.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


STAGE = Stage(name="phase_diagram", title="elastocap: phase diagram of a run summary over swept parameters",
              compute=compute, figures=figures, lazy=True)
