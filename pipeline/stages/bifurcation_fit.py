"""Stage ``bifurcation_fit``: the amplitude exponent near a supercritical bifurcation.

``python -m pipeline stage bifurcation_fit --sweep INDEX variable=phi x=exp.V_over_d``

Across a sweep of the control parameter ``x`` (the volume V, read from each archive's
config or a scalar variable, see :func:`pipeline.axes.axis_value`) the stage fits the
branch amplitude ``variable`` (its absolute value; scalar, or reduced with ``reduce`` along
``dim``) to

    phi = A (V* - V)^beta      for V < V*     (``side="below"``, Sec. II.C: phi ~ sqrt(V* - V))
    phi = A (V - V*)^beta      for V > V*     (``side="above"``)

by non-linear least squares (:func:`scipy.optimize.curve_fit`), on the points of the branch
(``|phi| > threshold``; default ``1e-6 max|phi|``), optionally only those within ``window`` of
the onset.  V* is bracketed by the last branch point and the first point off the branch.  The
uncertainties are the standard errors from the covariance of the fit (scaled by the residual
variance); with exact data they are zero.

Output: ``beta``, ``V_star``, ``A`` and their ``*_stderr``, the covariance, the data points
with a flag ``used``, and the fitted curve.  Supercritical (pitchfork) normal form predicts
beta = 1/2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from pipeline.errors import ConfigError
from pipeline.stages import Stage

#: fewest branch points that determine (A, V*, beta) with an uncertainty
MIN_POINTS = 4


def _model(side: str):
    sgn = 1.0 if side == "below" else -1.0

    def f(v, A, v_star, beta):
        return A * np.power(np.clip(sgn * (v_star - v), 0.0, None), beta)

    return f


def fit(v: np.ndarray, phi: np.ndarray, side: str = "below", threshold: Optional[float] = None,
        window: Optional[float] = None) -> dict:
    """Fit ``phi = A |V* - V|^beta`` on the branch; return the parameters, errors and mask."""
    from scipy.optimize import curve_fit

    if side not in ("below", "above"):
        raise ConfigError(f"side: expected 'below' or 'above', got {side!r}")
    v, phi = np.asarray(v, float), np.abs(np.asarray(phi, float))
    good = np.isfinite(v) & np.isfinite(phi)
    if not good.any():
        raise ConfigError("bifurcation_fit: no finite data points")
    thr = 1e-6 * float(np.max(phi[good])) if threshold is None else float(threshold)
    branch = good & (phi > thr)
    off = good & ~branch
    sgn = 1.0 if side == "below" else -1.0
    if branch.sum() < MIN_POINTS:
        raise ConfigError(f"bifurcation_fit: {int(branch.sum())} points on the branch (|phi| > {thr:.3g}); "
                          f"need at least {MIN_POINTS}")
    # the onset lies between the branch point nearest to it and the first point off the branch
    edge = float(np.max(sgn * v[branch])) * sgn
    beyond = off & (sgn * v > sgn * edge)
    other = float(np.min(sgn * v[beyond])) * sgn if beyond.any() else None
    used = branch.copy()
    if window is not None:
        used &= np.abs(v - edge) <= float(window)
        if used.sum() < MIN_POINTS:
            raise ConfigError(f"window: only {int(used.sum())} branch points within {window} of the onset; "
                              f"need at least {MIN_POINTS}")
    vu, pu = v[used], phi[used]
    span = float(np.ptp(vu)) or 1.0
    v0 = (edge + other) / 2 if other is not None else edge + sgn * 0.05 * span
    # initial beta, A from a straight line in log-log with the initial V*
    dist = np.clip(sgn * (v0 - vu), 1e-300, None)
    b0, a0 = np.polyfit(np.log(dist), np.log(pu), 1)
    b0 = float(np.clip(b0, 0.05, 4.0))
    lo_v, hi_v = (edge, other if other is not None else edge + 10 * span) if side == "below" else (
        other if other is not None else edge - 10 * span, edge)
    eps = 1e-12 * max(1.0, abs(edge))
    lo_v, hi_v = (lo_v + eps, hi_v) if side == "below" else (lo_v, hi_v - eps)
    if hi_v <= lo_v:
        hi_v = lo_v + eps
    v0 = float(np.clip(v0, lo_v, hi_v))
    p0 = [float(np.exp(a0)), v0, b0]
    bounds = ([0.0, lo_v, 1e-3], [np.inf, hi_v, 10.0])
    f = _model(side)
    try:
        popt, pcov = curve_fit(f, vu, pu, p0=p0, bounds=bounds, maxfev=20000, x_scale="jac",
                               ftol=1e-14, xtol=1e-14, gtol=1e-14)
    except (RuntimeError, ValueError) as err:
        raise ConfigError(f"bifurcation_fit: the least-squares fit did not converge ({err})") from None
    perr = np.sqrt(np.clip(np.diag(pcov), 0.0, None)) if np.all(np.isfinite(pcov)) else np.full(3, np.nan)
    resid = pu - f(vu, *popt)
    return {"A": popt[0], "V_star": popt[1], "beta": popt[2], "A_stderr": perr[0], "V_star_stderr": perr[1],
            "beta_stderr": perr[2], "covariance": pcov, "used": used, "branch": branch, "threshold": thr,
            "bracket": (edge, np.nan if other is None else other), "rms_residual": float(np.sqrt(np.mean(resid**2)))}


def compute(inputs, variable: str = "phi", x: str = "exp.V_over_d", reduce: str = "none",
            dim: Optional[str] = None, side: str = "below", threshold: Optional[float] = None,
            window: Optional[float] = None):
    import xarray as xr

    from pipeline.axes import axis_values, scalar_values

    phi, punits, plong = scalar_values(inputs, variable, reduce=reduce, dim=dim)
    v, vunits = axis_values(inputs, x)
    order = np.lexsort((phi, v))
    v, phi = v[order], phi[order]
    r = fit(v, phi, side=side, threshold=threshold, window=window)
    vu = v[r["used"]]
    lo, hi = (float(vu.min()), float(r["V_star"])) if side == "below" else (float(r["V_star"]), float(vu.max()))
    curve_v = np.linspace(lo, hi, 200)
    curve_phi = _model(side)(curve_v, r["A"], r["V_star"], r["beta"])
    sc = lambda val, units, name: ((), np.float64(val), {"units": units, "long_name": name})  # noqa: E731
    params = ["A", "V_star", "beta"]
    ds = xr.Dataset(
        {
            "beta": sc(r["beta"], "1", "exponent beta of phi = A |V* - V|^beta"),
            "beta_stderr": sc(r["beta_stderr"], "1", "standard error of beta"),
            "V_star": sc(r["V_star"], vunits, f"critical {x} (V*)"),
            "V_star_stderr": sc(r["V_star_stderr"], vunits, "standard error of V*"),
            "A": sc(r["A"], punits, "amplitude prefactor A (units of phi per units of V to the beta)"),
            "A_stderr": sc(r["A_stderr"], punits, "standard error of A"),
            "V_star_bracket_branch": sc(r["bracket"][0], vunits, "last point on the branch"),
            "V_star_bracket_off": sc(r["bracket"][1], vunits, "first point off the branch (NaN if none)"),
            "threshold": sc(r["threshold"], punits, "|phi| above which a point is on the branch"),
            "rms_residual": sc(r["rms_residual"], punits, "root-mean-square residual of the fit"),
            "n_fit": sc(int(r["used"].sum()), "1", "number of points fitted"),
            "covariance": (("param", "param2"), np.asarray(r["covariance"], float),
                           {"units": "1", "long_name": "covariance of (A, V_star, beta), in their units"}),
            "V": ("point", v, {"units": vunits, "long_name": f"{x} of each run"}),
            "phi": ("point", np.abs(phi), {"units": punits, "long_name": f"|{plong}| of each run"}),
            "used": ("point", r["used"].astype(np.int8), {"units": "1", "long_name": "1 if the point was fitted"}),
            "curve_V": ("curve", curve_v, {"units": vunits, "long_name": f"{x} along the fitted curve"}),
            "curve_phi": ("curve", curve_phi, {"units": punits, "long_name": "fitted phi"}),
        },
        coords={"param": ("param", np.array(params), {"units": "1", "long_name": "fit parameter"}),
                "param2": ("param2", np.array(params), {"units": "1", "long_name": "fit parameter"}),
                "point": ("point", np.arange(len(v)), {"units": "1", "long_name": "data point (sorted by V)"}),
                "curve": ("curve", np.arange(len(curve_v)), {"units": "1", "long_name": "curve sample"})},
    )
    ds.attrs.update({"stage_variable": variable, "stage_x": x, "side": side})
    return ds


def figures(ds, outdir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.axes import label

    x = ds.attrs.get("stage_x", "V")
    v, phi, used = ds["V"].values, ds["phi"].values, ds["used"].values.astype(bool)
    vs, beta = float(ds["V_star"]), float(ds["beta"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    a1.plot(v[~used], phi[~used], "o", mfc="none", color="0.5", label="not fitted")
    a1.plot(v[used], phi[used], "o", color="C0", label="fitted")
    a1.plot(ds["curve_V"], ds["curve_phi"], "-", color="C3",
            label=f"beta = {beta:.3f} ± {float(ds['beta_stderr']):.2g}\nV* = {vs:.5g} ± {float(ds['V_star_stderr']):.2g}")
    a1.axvline(vs, color="C3", lw=0.8, ls=":")
    a1.set_xlabel(label(x, ds["V"].attrs.get("units", "1")))
    a1.set_ylabel(label("|phi|", ds["phi"].attrs.get("units", "1")))
    a1.legend(fontsize=8)
    side = ds.attrs.get("side", "below")
    d = (vs - v) if side == "below" else (v - vs)
    ok = used & (d > 0)
    a2.loglog(d[ok], phi[ok], "o", color="C0")
    dd = np.geomspace(d[ok].min(), d[ok].max(), 50) if ok.any() else np.array([1.0])
    a2.loglog(dd, float(ds["A"]) * dd**beta, "-", color="C3")
    a2.set_xlabel("|V* - V|")
    a2.set_ylabel("|phi|")
    a2.set_title("log-log near the onset")
    out = Path(outdir) / f"bifurcation_fit_{ds.attrs.get('stage_variable', 'phi')}.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


STAGE = Stage(name="bifurcation_fit", title="elastocap: amplitude exponent near the bifurcation",
              compute=compute, figures=figures, lazy=True)
