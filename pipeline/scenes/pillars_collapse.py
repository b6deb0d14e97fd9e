"""Scene ``pillars_collapse``: the volume below which the vertical pillar array collapses,
measured from the dynamics, against the linear-stability critical volume (issue 13, section 4).

For every ``V/V_flat`` of ``exp.volumes`` and every amplitude of ``exp.amplitudes`` the scene
runs the pillar dynamics of :mod:`pipeline.scenes._pillars_dynamics` (the model, the mesh, the
solver knobs and every ``exp`` key of ``pillars_2x2``, whose schema this one extends) at fixed
volume (``volume_path = fixed``, ``V_end`` the grid volume) from the vertical array perturbed
uniformly at random (``perturbation`` the amplitude, the same seeded pattern at every volume
and amplitude, ``boundary_tilt`` 0 by default so that the perturbation is the random one alone)
for ``exp.t_max``, with the error tolerance ``exp.growth_tol`` times the amplitude (D per step;
it replaces ``solver.pillar_dyn_atol``, whose 1e-3 D would be the size of the perturbation
itself) and the largest step ``exp.growth_dt_max`` (replacing ``solver.pillar_dyn_dt_max``).

From each run: the growth rate ``s = d ln ||dX/dt|| / dt`` over ``t >= exp.fit_start`` while
``max |X| <= exp.x_linear`` (:func:`elastocap.pillars.collapse.growth_rate`: independent of the
amplitude and of any evaporation rate, and of the spurious force of a discrete vertical state);
the collapse volume is the zero of ``s(V)``
(:func:`elastocap.pillars.collapse.zero_crossing`), per amplitude.  ``exp.linear``: the linear
prediction on the same interface settings (the lattice-symmetric mesh of
:mod:`elastocap.pillars.stability`): ``lambda_max / k_b`` at every grid volume (``grid``) and
the critical volume by Brent's method between the grid points that bracket it (``brent``).

Errors of the published collapse volume: amplitude (the spread over ``exp.amplitudes``), the
zero fit (linear against quadratic), and the mesh (run the scene with two solver presets;
docs/pillars.md's generated block compares them: ``python -m pipeline.figures.pillars_collapse``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from pipeline.config import choice, items, num
from pipeline.errors import ConfigError
from pipeline.scenes._pillars_dynamics import PillarsDynamicsExp
from pipeline.variable import var

log = logging.getLogger("pipeline")

LINEAR = ("none", "grid", "brent")
MESHES = ("symmetric", "dynamics")


@dataclass(frozen=True)
class PillarsCollapseExp(PillarsDynamicsExp):
    """``pillars_2x2``'s keys (same rules) and the sweep's own."""

    #: fixed V/V_flat of the runs (the grid on which the growth rate changes sign)
    volumes: list = items(list, "(0.5,1.5)", "a pinned surface holds between half and one and a half flat volumes",
                          min_len=2)
    #: perturbation amplitudes (D) of the runs; two or more give the amplitude error
    amplitudes: list = items(list, "(0,0.2]", "a perturbation (units of D), not a new state", min_len=1)
    #: fit the growth rate from this time on (tau_m): the faster modes have decayed
    fit_start: float = num(4.0, ">=0", "a time (tau_m) that is not negative")
    #: the fit stops at the first state with a tip farther than this from its base (D)
    x_linear: float = num(0.02, "(0,0.2]", "the linear regime: a small displacement (units of D)")
    #: error tolerance per step on the tip positions as a fraction of the run's amplitude
    #: (atol = growth_tol * amplitude replaces solver.pillar_dyn_atol: every run is the same
    #: linear problem scaled, so two amplitudes differ by the nonlinearity alone)
    growth_tol: float = num(1e-3, "(0,0.1]", "a tolerance well below the perturbation (fraction of the amplitude)")
    #: largest time step of the runs (tau_m), replacing solver.pillar_dyn_dt_max (sampling of the fit)
    growth_dt_max: float = num(1.0, "(0,50]", "a positive step (tau_m) no longer than solver.pillar_dyn_dt_max allows")
    #: linear prediction: none, lambda_max/k_b at the grid volumes, or also Brent's critical volume
    linear: str = choice("brent", LINEAR, "the linear-stability comparison to compute")
    #: mesh of the runs: the lattice-symmetric mesh of the linear analysis moved with the tips
    #: (``symmetric``), or the dynamics' own mesh built at the perturbed tips (``dynamics``)
    mesh: str = choice("symmetric", MESHES, "the mesh the runs solve the surface on")


def check(ctx) -> None:
    ex = ctx.exp
    if not ex.fit_start < ex.t_max:
        raise ConfigError(f"exp.fit_start: need fit_start < t_max, got {ex.fit_start} >= {ex.t_max}")
    if any(float(a) >= float(ex.x_linear) for a in ex.amplitudes):
        raise ConfigError(f"exp.amplitudes: every amplitude must lie below exp.x_linear = {ex.x_linear} "
                          f"(the fit window is the linear regime), got {list(ex.amplitudes)}")
    if float(ex.growth_tol) * max(float(a) for a in ex.amplitudes) > 0.05:
        raise ConfigError(f"exp.growth_tol: growth_tol * amplitude must be at most 0.05 D "
                          f"(solver.pillar_dyn_atol's range), got {ex.growth_tol}")


def _run_one(ctx, v: float, a: float, seed: int):
    from omegaconf import OmegaConf

    from elastocap.pillars.collapse import SymmetricMeshDynamics, growth_rate, velocity_norm
    from pipeline.scenes._pillars_dynamics import simulate

    ex = OmegaConf.create(OmegaConf.to_container(ctx.exp, resolve=True))
    ex.volume_path, ex.V_start, ex.V_end, ex.perturbation = "fixed", float(v), float(v), float(a)
    sv = OmegaConf.create(OmegaConf.to_container(ctx.solver, resolve=True))
    sv.pillar_dyn_atol = float(ctx.exp.growth_tol) * float(a)
    sv.pillar_dyn_dt_max = float(ctx.exp.growth_dt_max)
    sub = replace(ctx, exp=ex, solver=sv, rng=np.random.default_rng(seed), extra={})
    cpu = time.process_time()
    factory = SymmetricMeshDynamics if ctx.exp.mesh == "symmetric" else None
    res, array, model, setup = simulate(sub, progress=False, model_factory=factory)
    cpu = time.process_time() - cpu
    speed = velocity_norm(res.F_sigma, res.F_b, res.F_rep, setup["pg"]["k_b"])
    g = growth_rate(res.t, speed, res.X, float(ctx.exp.fit_start), float(ctx.exp.x_linear))
    log.info("V/V_flat %.4f, amplitude %.3g D: growth rate %+.4f +- %.1e (window %.1e) per tau_m over "
             "%.1f-%.1f tau_m (%d states), stop %s, %.1f s CPU", v, a, g["rate"], g["stderr"], g["window_error"],
             *g["t_window"], g["points"], res.stop_reason, cpu)
    xmax = np.max(np.abs(res.X.reshape(res.t.size, -1)), axis=1)
    return g, res, speed, xmax, cpu, array, setup


def run(ctx):
    import xarray as xr

    from elastocap.pillars.collapse import zero_crossing
    from elastocap.pillars.interface import flat_volume
    from pipeline.scenes.pillars_interface import quiet_skfem

    quiet_skfem()
    check(ctx)
    ex = ctx.exp
    vols = np.array(sorted(float(v) for v in ex.volumes))
    amps = np.array([float(a) for a in ex.amplitudes])
    seed = int(ctx.rng.integers(2 ** 31))
    nv, na = vols.size, amps.size
    rate = np.full((nv, na), np.nan)
    stderr, werr = np.full_like(rate, np.nan), np.full_like(rate, np.nan)
    npts = np.zeros((nv, na), np.int32)
    t0w, t1w, texit = (np.full_like(rate, np.nan) for _ in range(3))
    cpu = np.zeros((nv, na))
    stops = np.empty((nv, na), dtype=object)
    series = {}
    array = setup = None
    for i, v in enumerate(vols):
        for j, a in enumerate(amps):
            g, res, speed, xmax, c, array, setup = _run_one(ctx, v, a, seed)
            rate[i, j], stderr[i, j], werr[i, j], npts[i, j] = g["rate"], g["stderr"], g["window_error"], g["points"]
            t0w[i, j], t1w[i, j] = g["t_window"]
            texit[i, j], cpu[i, j], stops[i, j] = g["linear_exit"], c, res.stop_reason
            series[i, j] = (res.t, speed, xmax)
    T = max(s[0].size for s in series.values())
    ts, sps, xms = (np.full((nv, na, T), np.nan) for _ in range(3))
    for (i, j), (t, sp, xm) in series.items():
        ts[i, j, :t.size], sps[i, j, :t.size], xms[i, j, :t.size] = t, sp, xm
    zc = [zero_crossing(vols, rate[:, j]) for j in range(na)]
    iface, pg = setup["iface"], setup["pg"]
    k_b = float(pg["k_b"])

    lin_rate = np.full(nv, np.nan)
    lin_vc, lin_evals = math.nan, 0
    lin_cpu = 0.0
    if ex.linear != "none":
        from elastocap.pillars.stability import critical_volume, stability_spectrum

        c0 = time.process_time()
        for i, v in enumerate(vols):
            try:
                sp = stability_spectrum(array, v * flat_volume(array), k_b, iface, float(1e-4))
                lin_rate[i] = float(sp["eigenvalues"][-1]) / k_b
            except Exception as err:  # no pinned surface at this grid volume: NaN, said in the log
                log.warning("linear stability at V/V_flat %.4f: %s", v, err)
        lin_evals = nv
        if ex.linear == "brent":
            ch = np.nonzero((lin_rate[:-1] > 0) & (lin_rate[1:] <= 0))[0]
            if ch.size:
                i = int(ch[-1])
                cv = critical_volume(array, k_b, iface, bracket=(vols[i], vols[i + 1]), xtol=1e-5)
                lin_vc = float(cv["volume_fraction"])
                lin_evals += len(cv["evaluations"])
            else:
                log.warning("linear stability: no sign change of lambda_max on the volume grid")
        lin_cpu = time.process_time() - c0
        log.info("linear: lambda_max/k_b %s, critical V/V_flat %.5f (%.1f s CPU)",
                 np.round(lin_rate, 4).tolist(), lin_vc, lin_cpu)
    lin_zc = zero_crossing(vols, lin_rate) if ex.linear != "none" else {"volume_fraction": math.nan}
    for j, a in enumerate(amps):
        log.info("amplitude %.3g D: collapse V/V_flat %.5f +- %.1e (linear %.5f)", a, zc[j]["volume_fraction"],
                 zc[j]["error"], lin_vc)

    d3 = ("volume", "amplitude")
    dvars = {
        "growth_rate": var(d3, rate, "1", "growth rate d ln||dX/dt||/dt of the perturbation, per tau_m"),
        "growth_rate_stderr": var(d3, stderr, "1", "least-squares standard error of the growth rate, per tau_m"),
        "growth_rate_window_error": var(d3, werr, "1",
                                        "|rate over the first half of the window - over the second half|, per tau_m"),
        "fit_points": var(d3, npts, "1", "states in the fit window"),
        "fit_t0": var(d3, t0w, "1", "start of the fit window / tau_m"),
        "fit_t1": var(d3, t1w, "1", "end of the fit window / tau_m"),
        "linear_exit": var(d3, texit, "1", "time / tau_m at which a tip first left the linear regime (NaN: never)"),
        "run_cpu": var(d3, cpu, "s", "CPU time of the run"),
        "stop_reason": var(d3, stops.astype(str), "1", "stop reason of each run (time_limit expected)"),
        "series_tau": var(d3 + ("step",), ts, "1", "time / tau_m of each accepted state (NaN padded)"),
        "series_speed": var(d3 + ("step",), sps, "1", "||dX/dt|| over all tips, D per tau_m"),
        "series_xmax": var(d3 + ("step",), xms, "1", "largest |X| component / D"),
        "collapse_V_over_Vflat": var(("amplitude",), np.array([z["volume_fraction"] for z in zc]), "1",
                                     "V/V_flat where the growth rate changes sign (below: the vertical array collapses)"),
        "collapse_fit_error": var(("amplitude",), np.array([z["error"] for z in zc]), "1",
                                  "zero-fit error of the collapse volume (linear against quadratic fit)"),
        "collapse_rate_slope": var(("amplitude",), np.array([z["slope"] for z in zc]), "1",
                                   "d(growth rate)/d(V/V_flat) at the zero, per tau_m"),
        "linear_rate": var(("volume",), lin_rate, "1",
                           "linear prediction lambda_max/k_b of the growth rate, per tau_m (symmetric mesh)"),
        "linear_critical_V_over_Vflat": var((), lin_vc, "1",
                                            "critical V/V_flat of elastocap.pillars.stability (Brent; NaN: not computed)"),
        "linear_grid_zero_V_over_Vflat": var((), float(lin_zc["volume_fraction"]), "1",
                                             "zero of the linear rate fitted on the volume grid like the measured one"),
        "linear_cpu": var((), lin_cpu, "s", "CPU time of the linear-stability part"),
        "k_b": var((), k_b, "1", "vertical-pillar stiffness 3 EI/(sigma L^3) (drag over sigma tau_m)"),
        "mesh_size": var((), float(iface.mesh_size), "1", "bulk mesh edge length / D of the dynamics"),
        "element_order": var((), np.int8(iface.element_order), "1", "finite-element order"),
        "growth_tol": var((), float(ex.growth_tol), "1",
                          "error tolerance per step on the tip positions / the run's amplitude"),
        "growth_dt_max": var((), float(ex.growth_dt_max), "1", "largest time step of the runs / tau_m"),
        "perturbation_seed": var((), np.int64(seed), "1", "seed of the perturbation pattern (same in every run)"),
    }
    coords = {"volume": var(("volume",), vols, "1", "V/V_flat of the run"),
              "amplitude": var(("amplitude",), amps, "1", "perturbation amplitude / D")}
    ds = xr.Dataset(dvars, coords=coords)
    ds.attrs.update({"nx": int(array.nx), "ny": int(array.ny), "preset": str(ctx.solver.get("preset", "default")),
                     "mesh": str(ex.mesh)})
    return ds


def figures(ds, outdir):
    from pathlib import Path

    from pipeline.figures import pyplot

    plt = pyplot()
    out = Path(outdir)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    na = ds.sizes["amplitude"]
    for i, v in enumerate(ds.volume.values):
        for j in range(na):
            t = ds.series_tau.values[i, j]
            sp = ds.series_speed.values[i, j]
            a1.semilogy(t, sp, "-" if j == 0 else "--", color=f"C{i % 10}",
                        label=f"{v:.3f}" if j == 0 else None)
    a1.set_xlabel("t / tau_m")
    a1.set_ylabel("||dX/dt|| (D / tau_m)")
    a1.legend(title="V/V_flat", fontsize=7)
    for j, a in enumerate(ds.amplitude.values):
        a2.plot(ds.volume, ds.growth_rate.values[:, j], "o-", label=f"dynamics, amplitude {a:g} D")
    if np.any(np.isfinite(ds.linear_rate.values)):
        a2.plot(ds.volume, ds.linear_rate, "k--", label="linear lambda_max / k_b")
    a2.axhline(0.0, color="0.5", lw=0.5)
    a2.set_xlabel("V / V_flat")
    a2.set_ylabel("growth rate (1 / tau_m)")
    a2.legend(fontsize=7)
    fig.tight_layout()
    p = out / "pillars_collapse.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [p]


def _make():
    from pipeline.scenes import Scene

    return Scene(name="pillars_collapse", title="elastocap: collapse volume of the vertical pillar array from the dynamics",
                 run=run, exp_schema=PillarsCollapseExp, geometry_kind="pillars",
                 components=("pinned_interface", "elastica", "tip_repulsion", "jacobian_stability"),
                 figures=figures, check=check)


SCENE = _make()
