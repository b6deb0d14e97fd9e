"""Stage ``bundle_statistics``: a bundle-size distribution averaged over random seeds.

``python -m pipeline stage bundle_statistics --sweep INDEX variable=bundle_size_distribution``

Each input is one run of the same configuration with a different seed (checked: the
configs may differ only in ``seed``, unless ``allow_mixed=true`` pools runs of different
configurations; a run may appear once).
``variable`` is, per run, either

* a histogram: one dimension with a numeric coordinate, the bundle size (``counts`` of bundles
  of each size), or
* samples: the sizes of the bundles, one per element (no coordinate; NaN and sizes < 1 are
  padding and ignored),

after an optional reduction (``reduce=final dim=time`` takes the last time of a time series of
histograms).  ``kind=auto|histogram|samples`` forces the reading.

Output, over the common bundle sizes s: the mean, standard deviation and standard error
over seeds of the number of bundles of size s (``count_*``), of the fraction of bundles of
size s (``fraction_*``) and of the fraction of plates in bundles of size s (``plate_fraction_*``),
and per run the mean and largest bundle size, with their mean and spread over seeds.

Over a sweep (``by=KEY[,KEY2]``): the runs are grouped by the values of the keys (config keys
such as ``exp.V_over_d``, scalar variables or derived groups such as ``k_b``, read as in
``phase_diagram``: :func:`pipeline.axes.axis_values`); within a group the configurations may
differ only in the seed (checked as above); across groups the config keys that differ are
listed in the attribute ``varied_keys``.  Per group (dimension ``point``): the distribution
pooled over seeds (``pooled_fraction``, ``pooled_plate_fraction``: all bundles of all seeds
counted together), the per-seed mean, spread and standard error of the fractions, the mean
bundle size per run with its mean, standard deviation and standard error over seeds
(``mean_size_*``), the same of the largest bundle (``largest_size_*``), and, if the runs carry
it, the fraction of runs that reached a stable steady state (``steady_fraction``, from the
scalar ``steady`` of each run).  With one key and ``fit=true`` (default) a power law
``mean size = A x^b`` is fitted by weighted least squares in log-log (weights from the
standard errors, unweighted if a point has none; see :func:`power_law_fit`), over
the points with ``fit_min <= x <= fit_max`` (default: all): ``mean_size_exponent`` and
``mean_size_exponent_se``; the same for the largest bundle (``largest_size_exponent``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.errors import ConfigError
from pipeline.stages import Stage


def _per_input(counts, sizes):
    """Per input (row of ``counts``, bundles of each of ``sizes``): the number of bundles and of
    plates, the fraction of bundles and of plates in each size, the mean and the largest size."""
    n_bundles = counts.sum(axis=1)
    n_plates = (counts * sizes).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = counts / n_bundles[:, None]
        pfrac = counts * sizes / n_plates[:, None]
        mean_size = n_plates / n_bundles
    largest = np.array([sizes[c > 0].max() if np.any(c > 0) else np.nan for c in counts])
    return n_bundles, n_plates, frac, pfrac, mean_size, largest


def _histogram(inp, variable: str, reduce: str, dim: Optional[str], kind: str) -> tuple[np.ndarray, np.ndarray]:
    """(sizes, counts) of one run."""
    ds = inp.dataset
    if variable not in ds.variables:
        have = ", ".join(sorted(map(str, ds.data_vars))) or "none"
        raise ConfigError(f"{variable}: no such variable in {inp.path} (it has: {have})")
    da = ds[variable]
    if reduce != "none":
        da = da.chunk("auto") if da.ndim else da
        if reduce in ("final", "initial"):
            d = dim or next((n for n in ("t", "time") if n in da.dims), None)
            if d is None:
                raise ConfigError(f"dim: say along which dimension of {variable} to take the {reduce} value")
            da = da.isel({d: -1 if reduce == "final" else 0})
        elif reduce in ("max", "min", "mean", "absmax"):
            if dim is None or dim not in da.dims:
                raise ConfigError(f"dim: reduce={reduce} needs dim=one of {list(da.dims)} of {variable}")
            da = abs(da).max(dim) if reduce == "absmax" else getattr(da, reduce)(dim)
        else:
            raise ConfigError(f"reduce: expected none, final, initial, max, min, mean or absmax, got {reduce!r}")
    if da.ndim != 1:
        raise ConfigError(f"{variable}: has dimensions {list(da.dims)} in {inp.path}; a distribution is 1-D "
                          "(give reduce=final dim=time for a time series)")
    d = da.dims[0]
    has_coord = d in da.coords and np.issubdtype(da[d].dtype, np.number)
    if kind == "auto":
        kind = "histogram" if has_coord else "samples"
    values = np.asarray(da.values, dtype=float)
    if kind == "histogram":
        if not has_coord:
            raise ConfigError(f"{variable}: kind=histogram needs a numeric coordinate (the bundle size) on {d!r}")
        sizes = np.asarray(da[d].values, dtype=float)
        counts = np.where(np.isfinite(values), values, 0.0)
        return sizes, counts
    if kind != "samples":
        raise ConfigError(f"kind: expected auto, histogram or samples, got {kind!r}")
    s = values[np.isfinite(values) & (values >= 1)]
    if np.any(s != np.round(s)):
        raise ConfigError(f"{variable}: samples must be whole bundle sizes in {inp.path}")
    sizes, counts = np.unique(s.astype(np.int64), return_counts=True)
    return sizes.astype(float), counts.astype(float)


def _check_same_config(inputs, allow_mixed: bool) -> None:
    from pipeline.hashing import config_hash

    def without_seed(i):
        c = dict(i.provenance.config or {})
        c.pop("seed", None)
        return c

    ref = without_seed(inputs[0])
    href = config_hash(ref)
    seen: dict[str, str] = {}
    for i in inputs:
        c = without_seed(i)
        if not allow_mixed and config_hash(c) != href:
            diff = _differences(ref, c)
            raise ConfigError(f"bundle_statistics: {i.path} differs from {inputs[0].path} in more than the seed "
                              f"({', '.join(diff[:4])}); statistics over seeds need one configuration "
                              "(allow_mixed=true to pool anyway)")
        h = config_hash(i.provenance.config or {})
        if h in seen:
            raise ConfigError(f"bundle_statistics: the run with seed {int(i.provenance.seed)} appears twice "
                              f"({seen[h]} and {i.path}); each run must be counted once")
        seen[h] = str(i.path)


def _differences(a, b, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: {va!r} vs {vb!r}")
    return out


def compute(inputs, variable: str = "bundle_size_distribution", reduce: str = "none", dim: Optional[str] = None,
            kind: str = "auto", allow_mixed: bool = False, by: Optional[str] = None, fit: bool = True,
            fit_min: Optional[float] = None, fit_max: Optional[float] = None):
    if by is not None:
        return compute_grouped(inputs, variable=variable, reduce=reduce, dim=dim, kind=kind, by=by, fit=fit,
                               fit_min=fit_min, fit_max=fit_max)
    import xarray as xr

    _check_same_config(inputs, bool(allow_mixed))
    order = sorted(range(len(inputs)), key=lambda k: (int(inputs[k].provenance.seed), str(inputs[k].provenance.content_hash)))
    inputs = [inputs[k] for k in order]
    hists = [_histogram(i, variable, reduce, dim, kind) for i in inputs]
    sizes = np.unique(np.concatenate([s for s, _ in hists]))
    sizes = sizes[np.isfinite(sizes)]
    if sizes.size == 0:
        raise ConfigError(f"{variable}: no bundles in any input")
    counts = np.zeros((len(inputs), len(sizes)))
    for r, (s, c) in enumerate(hists):
        np.add.at(counts[r], np.searchsorted(sizes, s), c)
    n_bundles, n_plates, frac, pfrac, mean_size, largest = _per_input(counts, sizes)
    n = len(inputs)

    def stats(a):
        m = np.nanmean(a, axis=0)
        sd = np.nanstd(a, axis=0, ddof=1) if n > 1 else np.zeros_like(m)
        return m, sd, sd / np.sqrt(n)

    units = str(inputs[0].dataset[variable].attrs.get("units", "1"))
    data = {}
    for name, arr, what, u in (("count", counts, "number of bundles of size s", units),
                               ("fraction", frac, "fraction of bundles that have size s", "1"),
                               ("plate_fraction", pfrac, "fraction of plates in bundles of size s", "1")):
        m, sd, se = stats(arr)
        data[f"{name}_mean"] = ("size", m, {"units": u, "long_name": f"{what}, mean over seeds"})
        data[f"{name}_std"] = ("size", sd, {"units": u, "long_name": f"{what}, standard deviation over seeds"})
        data[f"{name}_sem"] = ("size", se, {"units": u, "long_name": f"{what}, standard error of the mean"})
        data[f"run_{name}"] = (("run", "size"), arr, {"units": u, "long_name": f"{what}, per run"})
    for name, arr, what in (("mean_size", mean_size, "mean bundle size (plates per bundle)"),
                            ("largest_size", largest, "largest bundle size")):
        m, sd, se = stats(arr[:, None])
        data[f"{name}_mean"] = ((), float(m[0]), {"units": "1", "long_name": f"{what}, mean over seeds"})
        data[f"{name}_std"] = ((), float(sd[0]), {"units": "1", "long_name": f"{what}, standard deviation over seeds"})
        data[f"{name}_sem"] = ((), float(se[0]), {"units": "1", "long_name": f"{what}, standard error of the mean"})
        data[f"run_{name}"] = ("run", arr, {"units": "1", "long_name": f"{what}, per run"})
    data["n_runs"] = ((), np.int64(n), {"units": "1", "long_name": "number of seeds"})
    data["seed"] = ("run", np.array([int(i.provenance.seed) for i in inputs], dtype=np.int64),
                    {"units": "1", "long_name": "random seed of the run"})
    data["run_content_hash"] = ("run", np.array([str(i.provenance.content_hash) for i in inputs]),
                                {"units": "1", "long_name": "content hash of each run's archive"})
    ds = xr.Dataset(data, coords={
        "size": ("size", sizes, {"units": "1", "long_name": "bundle size s (plates per bundle)"}),
        "run": ("run", np.arange(len(inputs)), {"units": "1", "long_name": "run (sorted by seed)"})})
    ds.attrs.update({"stage_variable": variable})
    return ds


def _as_bool(key: str, v) -> bool:
    if isinstance(v, bool):
        return v
    t = str(v).strip().lower()
    if t in ("true", "1", "yes"):
        return True
    if t in ("false", "0", "no"):
        return False
    raise ConfigError(f"{key}: expected true or false, got {v!r}")


def _as_float(key: str, v) -> Optional[float]:
    if v is None or (isinstance(v, str) and v.strip().lower() in ("", "none")):
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"{key}: expected a number, got {v!r}") from None


def power_law_fit(x, y, se) -> tuple[float, float, float, float]:
    """(b, se_b, A, chi2/dof) of ``y = A x^b`` by least squares on log y against log x.

    Weighted (1/sigma^2, sigma = se/y the standard error of log y) when every point has a
    positive finite standard error; the error of ``b`` is then the least-squares one, scaled by
    sqrt(chi^2/dof) when chi^2/dof > 1 (scatter beyond the error bars).  If any point has no
    error (one seed, or every seed alike: a largest size that never varies), the fit is
    unweighted and the error of ``b`` comes from the scatter of the residuals alone (chi2/dof
    is then the residual variance of log y).  NaN errors for fewer than three points (two
    points: b exact)."""
    x, y, se = (np.asarray(a, float) for a in (x, y, se))
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    x, y, se = x[ok], y[ok], se[ok]
    if x.size < 2:
        return float("nan"), float("nan"), float("nan"), float("nan")
    weighted = bool(np.all(np.isfinite(se) & (se > 0)))
    sig = se / y if weighted else np.ones_like(y)
    X = np.column_stack([np.ones_like(x), np.log(x)])
    W = 1.0 / sig**2
    cov = np.linalg.inv(X.T @ (X * W[:, None]))
    coef = cov @ (X.T @ (W * np.log(y)))
    if x.size < 3:
        return float(coef[1]), float("nan"), float(np.exp(coef[0])), float("nan")
    res = np.log(y) - X @ coef
    red = float(np.sum(W * res**2) / (x.size - 2))
    se_b = float(np.sqrt(cov[1, 1] * (max(1.0, red) if weighted else red)))
    return float(coef[1]), se_b, float(np.exp(coef[0])), red


def compute_grouped(inputs, variable: str, reduce: str, dim: Optional[str], kind: str, by: str, fit=True,
                    fit_min=None, fit_max=None):
    """The ``by=`` form of the stage (module docstring)."""
    import xarray as xr

    from pipeline.axes import axis_long_name, axis_values

    keys = [k.strip() for k in str(by).split(",") if k.strip()]
    if not keys or len(set(keys)) != len(keys):
        raise ConfigError(f"by: expected one or two distinct comma-separated keys, got {by!r}")
    fit = _as_bool("fit", fit)
    fit_min, fit_max = _as_float("fit_min", fit_min), _as_float("fit_max", fit_max)
    axes = [axis_values(inputs, k) for k in keys]
    vals = np.column_stack([a for a, _ in axes])
    if not np.all(np.isfinite(vals)):
        raise ConfigError(f"by: {by} is not a finite number in every input")
    points, where = np.unique(vals, axis=0, return_inverse=True)
    where = np.asarray(where).reshape(-1)
    for p in range(len(points)):
        _check_same_config([inputs[i] for i in np.flatnonzero(where == p)], False)
    varied = sorted({d.split(":")[0] for i in inputs[1:] for d in _differences(
        {k: v for k, v in (inputs[0].provenance.config or {}).items() if k != "seed"},
        {k: v for k, v in (i.provenance.config or {}).items() if k != "seed"})})
    order = sorted(range(len(inputs)), key=lambda k: (int(where[k]), int(inputs[k].provenance.seed),
                                                       str(inputs[k].provenance.content_hash)))
    inputs, where = [inputs[k] for k in order], where[order]
    hists = [_histogram(i, variable, reduce, dim, kind) for i in inputs]
    sizes = np.unique(np.concatenate([s for s, _ in hists]))
    sizes = sizes[np.isfinite(sizes) & (sizes >= 1)]
    if sizes.size == 0:
        raise ConfigError(f"{variable}: no bundles in any input")
    counts = np.zeros((len(inputs), len(sizes)))
    for r, (s, c) in enumerate(hists):
        keep = np.isfinite(s) & (s >= 1)
        np.add.at(counts[r], np.searchsorted(sizes, s[keep]), c[keep])
    # histograms over every possible size (1..N) end in zeros: keep sizes up to the largest seen
    seen = np.flatnonzero(counts.sum(axis=0) > 0)
    if seen.size == 0:
        raise ConfigError(f"{variable}: no bundles in any input")
    sizes, counts = sizes[: seen[-1] + 1], counts[:, : seen[-1] + 1]
    n_bundles, n_plates, frac, pfrac, mean_size, largest = _per_input(counts, sizes)
    steady = np.array([float(i.dataset["steady"].values) if "steady" in i.dataset.variables else np.nan
                       for i in inputs])
    P = len(points)

    def group_stats(a):
        m = np.full((P,) + a.shape[1:], np.nan)
        sd, se = m.copy(), m.copy()
        n = np.zeros(P, dtype=np.int64)
        for p in range(P):
            sel = a[where == p]
            n[p] = sel.shape[0]
            m[p] = np.nanmean(sel, axis=0)
            sd[p] = np.nanstd(sel, axis=0, ddof=1) if n[p] > 1 else np.nan
            se[p] = sd[p] / np.sqrt(n[p])
        return m, sd, se, n

    pooled = np.array([counts[where == p].sum(axis=0) for p in range(P)])
    data = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        data["pooled_fraction"] = (("point", "size"), pooled / pooled.sum(axis=1, keepdims=True),
                                   {"units": "1", "long_name": "fraction of bundles that have size s, "
                                                                "pooled over seeds"})
        data["pooled_plate_fraction"] = (("point", "size"), pooled * sizes / (pooled * sizes).sum(axis=1, keepdims=True),
                                         {"units": "1", "long_name": "fraction of plates in bundles of size s, "
                                                                      "pooled over seeds"})
        data["pooled_mean_size"] = ("point", (pooled * sizes).sum(axis=1) / pooled.sum(axis=1),
                                    {"units": "1", "long_name": "mean bundle size, all bundles of all seeds pooled"})
    data["pooled_count"] = (("point", "size"), pooled, {"units": "1", "long_name": "number of bundles of size s, "
                                                                                    "summed over seeds"})
    for name, arr, what in (("fraction", frac, "fraction of bundles that have size s"),
                            ("plate_fraction", pfrac, "fraction of plates in bundles of size s")):
        m, sd, se, n = group_stats(arr)
        data[f"{name}_mean"] = (("point", "size"), m, {"units": "1", "long_name": f"{what}, mean over seeds"})
        data[f"{name}_std"] = (("point", "size"), sd, {"units": "1", "long_name": f"{what}, standard deviation over seeds"})
        data[f"{name}_sem"] = (("point", "size"), se, {"units": "1", "long_name": f"{what}, standard error of the mean"})
    for name, arr, what in (("mean_size", mean_size, "mean bundle size (plates per bundle)"),
                            ("largest_size", largest, "largest bundle size")):
        m, sd, se, n = group_stats(arr)
        data[f"{name}_mean"] = ("point", m, {"units": "1", "long_name": f"{what}, mean over seeds"})
        data[f"{name}_std"] = ("point", sd, {"units": "1", "long_name": f"{what}, standard deviation over seeds"})
        data[f"{name}_sem"] = ("point", se, {"units": "1", "long_name": f"{what}, standard error of the mean"})
        data[f"run_{name}"] = ("run", arr, {"units": "1", "long_name": f"{what}, per run"})
    data["n_runs"] = ("point", n, {"units": "1", "long_name": "number of seeds at the point"})
    data["n_bundles_total"] = ("point", pooled.sum(axis=1), {"units": "1", "long_name": "bundles counted, all seeds"})
    st, _, _, _ = group_stats(steady)
    data["steady_fraction"] = ("point", st, {"units": "1", "long_name": "fraction of the runs that reached a stable "
                                                                        "steady state (NaN: not recorded)"})
    data["run_point"] = ("run", where.astype(np.int64), {"units": "1", "long_name": "point of each run"})
    data["run_steady"] = ("run", steady, {"units": "1", "long_name": "run reached a stable steady state (1), "
                                                                     "stopped at its time limit (0)"})
    data["seed"] = ("run", np.array([int(i.provenance.seed) for i in inputs], dtype=np.int64),
                    {"units": "1", "long_name": "random seed of the run"})
    data["run_content_hash"] = ("run", np.array([str(i.provenance.content_hash) for i in inputs]),
                                {"units": "1", "long_name": "content hash of each run's archive"})
    data["run_count"] = (("run", "size"), counts, {"units": "1", "long_name": "number of bundles of size s, per run"})
    coords = {"size": ("size", sizes, {"units": "1", "long_name": "bundle size s (plates per bundle)"}),
              "run": ("run", np.arange(len(inputs)), {"units": "1", "long_name": "run (sorted by point and seed)"}),
              "point": ("point", np.arange(P), {"units": "1", "long_name": "point (distinct values of the by keys)"})}
    for j, (k, (_, unit)) in enumerate(zip(keys, axes)):
        coords[k] = ("point", points[:, j], {"units": unit, "long_name": axis_long_name(inputs[0], k), "config_key": k})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update({"stage_variable": variable, "by": ",".join(keys), "varied_keys": ", ".join(varied)})
    if fit and len(keys) == 1 and P >= 3:
        x = points[:, 0]
        sel = np.ones(P, bool)
        if fit_min is not None:
            sel &= x >= fit_min
        if fit_max is not None:
            sel &= x <= fit_max
        for name in ("mean_size", "largest_size"):
            b, se_b, A, red = power_law_fit(x[sel], ds[f"{name}_mean"].values[sel], ds[f"{name}_sem"].values[sel])
            ds[f"{name}_exponent"] = ((), b, {"units": "1", "long_name": f"exponent b of {name.replace('_', ' ')} = A {keys[0]}^b"})
            ds[f"{name}_exponent_se"] = ((), se_b, {"units": "1", "long_name": f"standard error of that exponent"})
            ds[f"{name}_prefactor"] = ((), A, {"units": "1", "long_name": f"prefactor A of that power law"})
            ds[f"{name}_fit_chi2_dof"] = ((), red, {"units": "1", "long_name": "chi^2 per degree of freedom of that fit"})
        ds["fit_used"] = ("point", sel.astype(np.int8), {"units": "1", "long_name": "point used in the power-law fits (1)"})
    return ds


def figures(ds, outdir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if "point" in ds.dims:
        from pipeline.figures.bundle_statistics import grouped_figure

        out = Path(outdir) / f"bundle_statistics_{ds.attrs.get('stage_variable', 'bundles')}_by_{ds.attrs['by'].replace(',', '_')}.png"
        return [grouped_figure([ds], out)]
    s = ds["size"].values
    fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
    ax.bar(s, ds["plate_fraction_mean"].values, width=0.8, yerr=ds["plate_fraction_std"].values, capsize=3,
           color="C0", alpha=0.85, label="mean ± std over seeds")
    ax.set_xlabel("bundle size s (plates)")
    ax.set_ylabel("fraction of plates in bundles of size s")
    ax.set_xticks(s)
    ax.set_title(f"{int(ds['n_runs'])} seeds: mean bundle size {float(ds['mean_size_mean']):.3g} "
                 f"± {float(ds['mean_size_std']):.2g}")
    ax.legend(fontsize=8)
    out = Path(outdir) / f"bundle_statistics_{ds.attrs.get('stage_variable', 'bundles')}.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


STAGE = Stage(name="bundle_statistics", title="elastocap: bundle-size distribution over random seeds",
              compute=compute, figures=figures, lazy=True)
