"""Scene ``drying``: a periodic array of plates dries; one cell starts 2% short (Fig. 5a-b, Movie 3).

Initial state (Sec. II.D.2): ``n_plates`` vertical plates, every cell at ``V/d = V_over_d``
except cell ``defect_cell`` whose volume is ``(1 - defect)`` times that.  Indices are
0-based: cell ``n`` lies between plates ``n`` and ``n+1 mod N``; the paper's ``V_99``
(1-based, MATLAB-style, of 100 cells) is ``defect_cell = 98``.

Evaporation ``dV_n/dt = -eps s_n`` (Eq. dvdt, sign corrected) with
``eps = c_e tau_m / tau_e``: ``tau_e`` is the drying time ``exp.drying_time`` (paper: about
7 s) and ``c_e = int_0^V0 dV / s(V)`` the vertical-array integral that makes the uniform
vertical array dry in exactly ``tau_e`` (:func:`elastocap.lamellae.dynamics.evaporation_rate`).
The run ends ``t_after_dry`` after the last cell is dry, or at ``t_end`` (recorded as
``stop_reason``).

This module also holds the helpers the three lamellae dynamics scenes share.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from pipeline.config import custom, drying_time_rule, num
from pipeline.runner import ExpBase
from pipeline.scenes import Scene

log = logging.getLogger("pipeline")

COMPONENTS = ("meniscus_full", "hinge_elasticity", "viscoelastic_damping", "evaporation")


@dataclass(frozen=True)
class DryingExp(ExpBase):
    n_plates: int = num(100, ">=2", "a periodic array needs at least two plates")
    V_over_d: float = num(0.92, "(0,1.2]", "liquid between the plates")  #: initial V_n / V_flat with V_flat = d (vertical plates, flat meniscus)
    defect_cell: int = num(98, ">=0", "a 0-based cell index below exp.n_plates")  #: 0-based cell index (the paper's 1-based V_99)
    defect: float = num(0.02, "[0,1)", "a relative volume deficit; 1 would empty the cell")  #: relative volume deficit of the defect cell
    drying_time: str = custom("7 s", drying_time_rule, "tau_e: a positive time, or empty for material.tau_e")  #: tau_e: time in which the uniform vertical array dries
    t_end: float = num(4000.0, ">0", "a positive time limit (tau_m)")  #: safety bound, tau_m (about 13 drying times); runs end all_dry or trapped
    t_after_dry: float = num(5.0, ">=0", "a time after the last cell dried (tau_m) is not negative")  #: keep integrating this long after the last cell is dry, tau_m
    display_plates: int = num(32, ">=1", "at least one plate is shown")  #: plates shown in snapshots and movies (paper: 32)


# ------------------------------------------------------------------------------------------
# shared helpers
# ------------------------------------------------------------------------------------------
def evaporation_law(ctx):
    """(law, W/L): ``model.evaporation`` and the plates' depth (``geometry.W``, infinite if unset)."""
    law = str(ctx.cfg.model.get("evaporation", "paper")) if "model" in ctx.cfg else "paper"
    W = ctx.inputs.get("geometry.W")
    depth = float((W / ctx.inputs["geometry.L"]).to("").magnitude) if W is not None else float("inf")
    if law == "diffusive" and not np.isfinite(depth):
        from pipeline.errors import ConfigError

        raise ConfigError("model.evaporation=diffusive: needs geometry.W (the depth of the lamellae)")
    return law, depth


def adhesion(ctx):
    """(work of adhesion in J/m^2, pull-off force per depth / sigma, E* in Pa, tip radius in m).

    The tip of a plate of thickness h is taken as a rounded edge of radius h/2 on the flat face
    of its neighbour, two identical elastic solids: 1/E* = 2 (1 - nu^2)/E; the JKR line-contact
    pull-off force of :func:`elastocap.lamellae.contact.pull_off_force`."""
    from elastocap.lamellae.contact import pull_off_force

    w = float(ctx.inputs.get("material.adhesion").to("J/m^2").magnitude) if "material.adhesion" in ctx.inputs else 0.0
    E = float(ctx.inputs["material.E"].to("Pa").magnitude)
    nu = float(ctx.inputs.get("material.nu", 0.5))
    E_star = E / (2.0 * (1.0 - nu ** 2))
    R = 0.5 * float(ctx.inputs["geometry.h"].to("m").magnitude) if "geometry.h" in ctx.inputs else float("nan")
    sigma = float(ctx.inputs["material.sigma"].to("N/m").magnitude)
    F = float(pull_off_force(w, E_star, R)) / sigma if w > 0 else 0.0
    return w, F, E_star, R


def build_model(ctx, eps: float):
    from elastocap.lamellae import meniscus

    from elastocap.lamellae.dynamics import ArrayModel

    g = ctx.groups
    tol = meniscus.MeniscusTolerances(root_tol=float(ctx.solver.meniscus_root_tol),
                                      max_iter=int(ctx.solver.meniscus_max_iter))
    law, depth = evaporation_law(ctx)
    _, pull_off, _, _ = adhesion(ctx)
    # the depth enters the paper's law nowhere; it sets the mechanics of a closed cell (its end menisci).
    # The finite-depth law comes with the end menisci of every cell (a column whose suction passes
    # the entry pressure recedes from the open ends, elastocap/lamellae/ends.py); the paper's law
    # keeps the paper's 2-D cells
    return ArrayModel(n=int(ctx.exp.n_plates), d=float(g["d"]), alpha=float(g["alpha"]), k_b=float(g["k_b"]),
                      eps=float(eps), tol=tol, evaporation=law, depth=depth, pull_off=pull_off,
                      ends=(law == "diffusive"))


def check_wet_volume(ctx, key: str, V_over_d: float, given) -> None:
    """ConfigError unless an initial cell volume ``V_over_d`` lies above the touchdown volume.

    Below the touchdown volume of the vertical cell the meniscus would reach the substrate (the
    liquid splits into corner drops, :func:`elastocap.lamellae.stability.touchdown_volume`), so
    there is no meniscus between the plates to start from.
    """
    from elastocap.lamellae.stability import touchdown_volume
    from pipeline.errors import ConfigError

    d, alpha = float(ctx.groups["d"]), float(ctx.groups["alpha"])
    v_td = float(touchdown_volume(d, alpha))
    if not V_over_d > v_td:
        raise ConfigError(f"{key}: every initial cell volume must exceed the touchdown volume V/d = {v_td:.6g} "
                          f"(d = {d:.4g}, alpha = {np.rad2deg(alpha):.4g} deg; below it the meniscus reaches the "
                          f"substrate and no liquid bridges the plates), got {given} (smallest cell V/d = {V_over_d:.6g})")


def settings(ctx):
    from elastocap.lamellae.dynamics import IntegratorSettings

    return IntegratorSettings.from_mapping(ctx.solver)


def evaporation(ctx, V0: float):
    """(EvaporationRate | None, tau_e in s) from exp.drying_time, or None without evaporation."""
    from elastocap.lamellae import meniscus

    from elastocap.lamellae.dynamics import evaporation_rate
    from pipeline.errors import ConfigError
    from pipeline.units import parse_quantity

    if "evaporation" not in ctx.components:
        return None, float("inf")
    raw = ctx.exp.drying_time
    if not raw and "material.tau_e" in ctx.inputs:
        q = ctx.inputs["material.tau_e"]
    else:
        q = parse_quantity("exp.drying_time", raw, "[time]")
    tau_e = float(q.to("s").magnitude)
    if not tau_e > 0:
        raise ConfigError(f"exp.drying_time: must be > 0 (drying takes a positive time), got {raw!r}")
    tol = meniscus.MeniscusTolerances(root_tol=float(ctx.solver.meniscus_root_tol),
                                      max_iter=int(ctx.solver.meniscus_max_iter))
    law, depth = evaporation_law(ctx)
    er = evaporation_rate(float(ctx.groups["d"]), float(ctx.groups["alpha"]), V0, tau_e / ctx.groups["tau_m_s"], tol,
                          law=law, depth=depth)
    return er, tau_e


from pipeline.variable import var as _var  # noqa: E402


def trajectory_dataset(ctx, traj, *, V_nominal: float, evap=None, tau_e: float = float("inf"),
                       extra_vars: dict | None = None):
    """The archive dataset of one dynamics run (trajectory, bundles, summaries)."""
    import xarray as xr

    from elastocap.lamellae import meniscus

    from elastocap.lamellae.dynamics import tip_gaps
    from pipeline.stages.bundles import analyse

    g = ctx.groups
    N = traj.theta.shape[1]
    tau_m = float(g["tau_m_s"])
    cases = dict(sorted(meniscus.CASES.items()))
    flag_values = np.array(list(cases), dtype=np.int16)
    flag_meanings = " ".join(str(v).strip().replace(" ", "_").replace("-", "_") for v in cases.values())
    data = {
        "time_s": _var(("t",), traj.t * tau_m, "s", "time in seconds (t * tau_m)"),
        "theta": _var(("t", "plate"), traj.theta, "rad", "plate tilt from the horizontal"),
        "volume": _var(("t", "cell"), traj.V, "1", "cell liquid volume per unit depth / L^2"),
        "V_over_d": _var(("t", "cell"), traj.V / g["d"], "1", "cell volume / V_flat (V_flat = d L^2)"),
        "case": _var(("t", "cell"), traj.case, "1", "meniscus case", flag_values=flag_values,
                     flag_meanings=flag_meanings),
        "wet": _var(("t", "cell"), traj.wet.astype(np.int8), "1", "cell holds liquid",
                    flag_values=np.array([0, 1], np.int8), flag_meanings="dry wet"),
        "L_wet_left": _var(("t", "cell"), traj.L_wet_left, "1",
                           "wetted length / L on the left plate of the cell (right face of plate n)"),
        "L_wet_right": _var(("t", "cell"), traj.L_wet_right, "1",
                            "wetted length / L on the right plate of the cell (left face of plate n+1)"),
        "arc_length": _var(("t", "cell"), traj.arc_length, "1", "liquid-air interface length / L"),
        "half_angle": _var(("t", "cell"), traj.half_angle, "rad",
                           "meniscus half-angle beta (> 0 sagging below the chord)"),
        "radius": _var(("t", "cell"), traj.radius, "1", "meniscus radius / L"),
        "max_rate": _var(("t",), traj.max_rate, "1", "max over plates of |dtheta/dt| (rad per tau_m)"),
        "energy": _var(("t",), traj.energy, "1",
                       "total energy k_b/2 sum (theta-pi/2)^2 + sum E_cell / (sigma L^2 per depth)"),
        "dry_time": _var(("cell",), traj.dry_time, "1", "time (tau_m) at which the cell dried (NaN: wet)"),
        "touchdown_volume": _var(("cell",), traj.touchdown_volume, "1",
                                 "volume / L^2 left when the meniscus touched the substrate and the cell "
                                 "was declared dry (NaN: wet)"),
        "t_stop": _var((), np.float64(traj.t_stop), "1", "time (tau_m) at which the run stopped"),
        "tip_gap_final": _var(("cell",), tip_gaps(traj.theta[-1], float(g["d"])), "1",
                              "distance / L between the plates of the cell near their tips at the stop "
                              "(0: crossing)"),
        "in_contact_final": _var(("cell",), np.isin(np.arange(N), traj.contact_cells).astype(np.int8), "1",
                                 "1 if the cell's tips touch at the stop"),
        "V_over_d_nominal": _var((), np.float64(V_nominal), "1", "nominal initial V/V_flat"),
        "k_b": _var((), np.float64(g["k_b"]), "1", "dimensionless hinge stiffness k/(sigma L)"),
        "d": _var((), np.float64(g["d"]), "1", "spacing D/L"),
        "alpha": _var((), np.float64(g["alpha"]), "rad", "critical contact angle"),
        "tau_m": _var((), np.float64(tau_m), "s", "mechanical relaxation time"),
    }
    if traj.in_contact is not None:
        from elastocap.lamellae.contact import contact_bundles

        data["in_contact"] = _var(("t", "cell"), traj.in_contact.astype(np.int8), "1",
                                  "1 where the cell's tips touch (active unilateral contact constraint)",
                                  flag_values=np.array([0, 1], np.int8), flag_meanings="open contact")
        data["contact_force"] = _var(("t", "cell"), traj.contact_force, "1",
                                     "contact force per unit depth / sigma (> 0 compressive, < 0 held by "
                                     "adhesion; NaN: no contact)")
        data["contact_bundle_size"] = _var(("t", "plate"), contact_bundles(traj.in_contact), "1",
                                           "size of the plate's bundle by contact (runs of contacting cells)")
    law, depth = evaporation_law(ctx)
    w_adh, pull_off, E_star, R_tip = adhesion(ctx)
    data.update({
        "adhesion": _var((), np.float64(w_adh), "J/m^2", "work of adhesion of contacting plates (material.adhesion)"),
        "pull_off_force": _var((), np.float64(pull_off), "1",
                               "pull-off force per unit depth / sigma: (3/4)(4 pi E* w^2 R)^(1/3) / sigma, R = h/2 "
                               "(JKR line contact)"),
        "contact_gap": _var((), np.float64(float(ctx.solver.contact_gap)), "1", "contact distance g0 / L"),
    })
    if evap is not None:
        data.update({
            "evaporation_depth": _var((), np.float64(depth if law == "diffusive" else np.inf), "1",
                                      "W/L of the finite-depth evaporation law (inf: the paper's law)"),
            "eps": _var((), np.float64(evap.eps), "1", "evaporation constant: dV/dt = -eps s (time in tau_m)"),
            "c_e": _var((), np.float64(evap.c_e), "1",
                        "int_0^V0 dV / s(V) of the vertical array (eps = c_e tau_m / tau_e)"),
            "tau_e": _var((), np.float64(tau_e), "s", "evaporation time scale = drying time of the vertical array"),
            "tau_m_over_tau_e": _var((), np.float64(tau_m / tau_e), "1", "tau_m / tau_e"),
            "all_dry": _var((), np.int8(bool(np.isfinite(traj.dry_time).all())), "1", "every cell dried (1) or not (0)"),
        })
    for k, v in (extra_vars or {}).items():
        data[k] = v
    coords = {
        "t": _var(("t",), traj.t, "1", "time in units of tau_m"),
        "plate": _var(("plate",), np.arange(N, dtype=np.int32), "1", "plate index (0-based)"),
        "cell": _var(("cell",), np.arange(N, dtype=np.int32), "1", "cell index n (between plates n, n+1 mod N)"),
    }
    ds = xr.Dataset(data, coords=coords)
    an = analyse(ds)
    ds = xr.merge([ds, an], compat="override")
    ds.attrs["stop_reason"] = traj.status
    ds.attrs["evaporation_law"] = law
    ds.attrs["n_contact_events"] = int(traj.n_contact_events)
    ds.attrs["n_release_events"] = int(traj.n_release_events)
    for k, v in traj.stats.items():
        ds.attrs[f"solver_{k}"] = float(v) if isinstance(v, float) else int(v)
    return ds


#: time series archived per plate/cell (theta, volume, V/d, case, wet, two wetted lengths, arc
#: length, half-angle, radius, bundle id and size), at 8 bytes each at most, with the
#: integrator's own copy of the state on the output grid
_SERIES_PER_PLATE = 14
#: largest output grid held in memory, bytes (runs above it would swap or be killed)
MAX_OUTPUT_BYTES = 4e9


def check_output_size(t_end: float, output_dt: float, n: int) -> float:
    """ConfigError if the output grid of ``n`` plates would not fit in memory; returns its size in bytes."""
    from pipeline.errors import ConfigError

    frames = int(np.floor(t_end / output_dt + 1e-9)) + 1
    size = float(frames) * n * 8 * _SERIES_PER_PLATE
    if size > MAX_OUTPUT_BYTES:
        need = t_end * n * 8 * _SERIES_PER_PLATE / MAX_OUTPUT_BYTES
        raise ConfigError(f"solver.output_dt: {frames} output times x {n} plates would need {size / 1e9:.1f} GB "
                          f"of memory (limit {MAX_OUTPUT_BYTES / 1e9:.0f} GB); use solver.output_dt={need:.3g} or "
                          f"more, fewer plates, or a shorter exp.t_end (output_dt only samples the output, "
                          f"it does not change the accuracy)")
    return size


def run_dynamics(ctx, theta0, V0, *, t_end: float, eps: float, steady=None, stop_when_dry=None, to_dataset=None,
                 segment_check=None):
    """Integrate with progress and checkpointing; a failure becomes SolverFailure with the partial data."""
    from elastocap.errors import ElastocapError
    from elastocap.lamellae.dynamics import integrate
    from pipeline.errors import SolverFailure
    from pipeline.progress import Progress

    model = build_model(ctx, eps)
    s = settings(ctx)
    check_output_size(t_end, float(s.output_dt), int(np.size(theta0)))
    resume = bool(ctx.cfg.get("resume", False))
    with Progress(total=t_end, unit="tau_m", desc=str(ctx.exp.scene)) as bar:
        try:
            check = segment_check(model) if segment_check is not None else None
            traj = integrate(model, theta0, V0, t_end, s, steady=steady, stop_when_dry=stop_when_dry,
                             progress=bar.update, checkpoint=ctx.checkpoint, resume=resume, segment_check=check)
        except ElastocapError as err:
            part = getattr(err, "trajectory", None)
            ds = to_dataset(part) if (part is not None and to_dataset is not None and part.t.size) else None
            raise SolverFailure(str(err), dataset=ds) from err
    st = traj.stats
    if traj.status == "contact":
        log.warning("%s: the plates of cell(s) %s touch at t = %.4g tau_m (gap(s) %s L): contact mechanics is "
                    "off (solver.contact_mechanics=false), the run ends there (stop_reason = contact)", ctx.exp.scene,
                    ", ".join(str(int(c)) for c in traj.contact_cells[:8]), traj.t_stop,
                    ", ".join(f"{g:.2g}" for g in traj.contact_gaps[:8]))
    if traj.status == "trapped":
        log.warning("%s: drying stalled at t = %.4g tau_m: %d cells still wet, each would need more than %g "
                    "drying times at its current rate (stop_reason = trapped)", ctx.exp.scene, traj.t_stop,
                    int(traj.wet[-1].sum()), TRAPPED_FACTOR)
    log.info("%s: %s at t = %.4g tau_m; %d steps, %d restarts (%d drying events), %d f-evals, %d jacobians",
             ctx.exp.scene, traj.status, traj.t_stop, st["n_steps"], st["n_restarts"], st["n_dry_events"],
             st["nfev"], st["njev"])
    ctx.extra.update({"stop_reason": traj.status, "t_stop_tau_m": float(traj.t_stop),
                      "integrator": {k: (float(v) if isinstance(v, float) else int(v)) for k, v in st.items()},
                      "integrator_settings": {k: getattr(s, k) for k in s.__dataclass_fields__}})
    return model, traj


def run_drying_scene(ctx, theta0, V0, V_nominal: float, extra_vars=None):
    er, tau_e = evaporation(ctx, float(np.mean(V0)) if V_nominal is None else V_nominal * ctx.groups["d"])
    eps = er.eps if er is not None else 0.0
    if er is not None:
        log.info("evaporation: eps = %.6g (c_e = %.6g, tau_e = %.4g s = %.5g tau_m)", er.eps, er.c_e, tau_e,
                 er.tau_e_over_tau_m)
        ctx.extra.update({"eps": er.eps, "c_e": er.c_e, "tau_e_s": tau_e})

    def to_dataset(traj):
        return trajectory_dataset(ctx, traj, V_nominal=V_nominal, evap=er, tau_e=tau_e,
                                  extra_vars=extra_vars)

    def check(model):
        return trapped_check(model, er.tau_e_over_tau_m) if er is not None else None

    _, traj = run_dynamics(ctx, theta0, V0, t_end=float(ctx.exp.t_end), eps=eps,
                           stop_when_dry=float(ctx.exp.t_after_dry), to_dataset=to_dataset, segment_check=check)
    return to_dataset(traj)


#: a drying run stops as "trapped" when every wet cell would need more than this many drying
#: times (tau_e) to lose its liquid at its current rate (which only falls as the tips close)
TRAPPED_FACTOR = 10.0


def trapped_check(model, tau_e_over_tau_m: float):
    """The drying scenes' stated stop: ``"trapped"`` when the liquid left no longer dries (every
    wet cell's V / |dV/dt| above TRAPPED_FACTOR drying times), else None; or when it dries: the
    run ends ``t_after_dry`` after the last cell is dry ("all_dry")."""

    def check(t, theta, V, wet, closed=None):
        if not wet.any():
            return None
        st = model.cells(theta, V, wet, closed)
        sealed = None if closed is None else closed.mask
        rate = -model.volume_rates(st.arc_length, model.effective_volume(V, wet), wet, sealed, closed, theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.where(wet, V / rate, np.inf)
        return "trapped" if np.min(left[wet]) > TRAPPED_FACTOR * tau_e_over_tau_m else None

    return check


# ------------------------------------------------------------------------------------------
# this scene
# ------------------------------------------------------------------------------------------
def initial_state(ctx):
    """(theta0, V0): vertical plates, V_n = V_over_d d, the defect cell ``defect`` smaller."""
    e = ctx.exp
    N, d = int(e.n_plates), float(ctx.groups["d"])
    V0 = np.full(N, e.V_over_d * d)
    V0[int(e.defect_cell)] *= 1.0 - float(e.defect)
    return np.full(N, 0.5 * np.pi), V0


def run(ctx):
    from pipeline.errors import ConfigError

    e = ctx.exp
    N = int(e.n_plates)
    if N < 2:
        raise ConfigError(f"exp.n_plates: need at least 2 plates for a periodic array, got {N}")
    if not 0 <= int(e.defect_cell) < N:
        raise ConfigError(f"exp.defect_cell: must be a 0-based cell index in [0, {N - 1}], got {e.defect_cell}")
    if not 0 < e.V_over_d <= 1.2:
        raise ConfigError(f"exp.V_over_d: must be in (0, 1.2] (liquid between the plates), got {e.V_over_d}")
    check_wet_volume(ctx, "exp.V_over_d", float(e.V_over_d) * (1.0 - max(float(e.defect), 0.0)), e.V_over_d)
    theta0, V0 = initial_state(ctx)
    extra = {"defect_cell": _var((), np.int32(e.defect_cell), "1", "0-based index of the defect cell"),
             "display_plates": _var((), np.int32(e.display_plates), "1", "plates shown in the figures")}
    return run_drying_scene(ctx, theta0, V0, float(e.V_over_d), extra_vars=extra)


def figures(ds, outdir):
    from pipeline.figures import lamellae

    return lamellae.scene_figures(ds, outdir)


def accuracy_metrics(ds_run, ds_ref) -> dict:
    """Errors of a lamella run against the reference run, on what users read off it.

    Both archives share the output grid (``output_dt`` is not a preset knob); runs that stop
    at different times (steady, all dry) are compared on their common times.

    * ``theta_max_abs`` (rad): max |theta - theta_ref| over plates and common times;
    * ``bundle_timeline_mismatch``: fraction of common output times at which the bundle-count
      vector bundle_count(size) differs from the reference's in any size;
    * ``final_bundles_mismatch``: sum over sizes of |count - count_ref| at the last common time,
      divided by the number of plates;
    * ``dry_time_max_abs`` (tau_m; drying scenes): max |t_dry - t_dry_ref| over the cells that
      dried in both runs, plus ``dried_cells_mismatch``: cells dry in one run and not in the other.
    """
    t_run, t_ref = np.asarray(ds_run["t"].values), np.asarray(ds_ref["t"].values)
    k = min(t_run.size, t_ref.size)
    if k == 0 or not np.allclose(t_run[:k], t_ref[:k], rtol=0, atol=1e-9 * max(1.0, float(t_ref[k - 1]))):
        from pipeline.errors import ConfigError

        raise ConfigError("accuracy: the run and the reference have different output grids (same output_dt needed)")
    th, th_ref = ds_run["theta"].values[:k], ds_ref["theta"].values[:k]
    out = {"theta_max_abs": float(np.max(np.abs(th - th_ref)))}
    bc, bc_ref = ds_run["bundle_count"].values[:k], ds_ref["bundle_count"].values[:k]
    m = min(bc.shape[1], bc_ref.shape[1])
    differs = np.any(bc[:, :m] != bc_ref[:, :m], axis=1)
    out["bundle_timeline_mismatch"] = float(np.mean(differs))
    n_plates = th.shape[1]
    out["final_bundles_mismatch"] = float(np.sum(np.abs(bc[k - 1, :m] - bc_ref[k - 1, :m])) / n_plates)
    if "dry_time" in ds_run and "dry_time" in ds_ref:
        a, b = np.asarray(ds_run["dry_time"].values, float), np.asarray(ds_ref["dry_time"].values, float)
        both = np.isfinite(a) & np.isfinite(b)
        if not (np.isfinite(a).any() or np.isfinite(b).any()):
            return out  # nothing dries (controlled volume)
        out["dry_time_max_abs"] = float(np.max(np.abs(a[both] - b[both]))) if both.any() else 0.0
        out["dried_cells_mismatch"] = float(np.sum(np.isfinite(a) != np.isfinite(b)))
    return out


def check(ctx) -> None:
    """Inputs before anything runs: the defect cell exists, the state and output fit in memory."""
    from pipeline.config import lamella_memory_guard
    from pipeline.errors import ConfigError

    e = ctx.exp
    if not 0 <= int(e.defect_cell) < int(e.n_plates):
        raise ConfigError(f"exp.defect_cell: must be a 0-based cell index in [0, {int(e.n_plates) - 1}], got {e.defect_cell}")
    lamella_memory_guard(ctx, int(e.n_plates), float(e.t_end))


SCENE = Scene(name="drying", title="elastocap: drying-induced coalescence of a plate array with one defect cell",
              run=run, exp_schema=DryingExp, geometry_kind="lamellae", components=COMPONENTS, check=check, figures=figures,
              accuracy_metrics=accuracy_metrics)
