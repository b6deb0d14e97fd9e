"""Scene ``stability``: Bloch-wave stability of the vertical lamella array (Sec. II.C, Fig. 3a).

Builds only the meniscus model and the Bloch analysis: no integrator runs.  On a fine grid of
V/d (``solver.n_volumes`` points) it archives k1, k2 (from the implemented moments and from the
closed forms, corrected and as printed), lambda(pi), lambda(2 pi), the meniscus case, the
Bloch spectrum lambda(f) of a 2N-plate array, its lowest eigenvalue min_f lambda(f) and the
softest wavenumber at each volume (the stability verdict), the critical volumes (upper V*/d and
the lower bound of the unstable range, where min_f lambda(f) changes sign; f runs over the 2N
allowed wavenumbers, which contain the uniform tilt f = 0 and the dimer mode f = pi) from every
route together with the mode that goes unstable there, the primary mode, and the stability
diagram (both thresholds and their modes versus alpha and versus k_b).  For the paper's stiff
hinges the threshold mode is the dimer (f = pi); for k_b < 1.83 (alpha = 10 deg) the uniform
tilt of all plates (f = 0) goes unstable first (elastocap.lamellae.stability, "Which Bloch
mode goes unstable first").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from pipeline.config import custom, items, num, routes_rule
from pipeline.runner import ExpBase
from pipeline.scenes import Scene

log = logging.getLogger("pipeline")

#: categorical code of the Bloch mode that goes unstable at a threshold (flag variables)
MODE_FLAGS = {0: "none", 1: "uniform_tilt", 2: "dimer", 3: "other_wavenumber"}


def mode_codes(f) -> np.ndarray:
    """Flag codes (:data:`MODE_FLAGS`) of threshold wavenumbers f (rad, folded to [0, pi]; NaN: none)."""
    f = np.asarray(f, float)
    return np.where(np.isnan(f), 0, np.where(f == 0.0, 1, np.where(f == np.pi, 2, 3))).astype(np.int8)


@dataclass(frozen=True)
class StabilityExp(ExpBase):
    n_plates: int = num(32, ">=2", "2N plates of a periodic array (even, checked by the scene)")  #: 2N plates of the periodic array for the spectrum and the mode
    V_over_d_min: float = num(0.3, ">0", "a positive liquid volume V/d")
    V_over_d_max: float = num(1.2, ">0", "a positive liquid volume V/d")
    routes: list = custom(None, routes_rule, "routes of the stability analysis", factory=lambda: ["model", "corrected", "printed"])
    alpha_deg_grid: list = items(lambda: [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0,
                                                          40.0, 45.0, 50.0, 55.0, 60.0], "[0,90)", "contact angles of a wetting liquid, deg (0: perfectly wetting)")
    k_b_grid: list = items(lambda: [1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 13.5, 20.0,
                                                    30.0, 50.0], ">0", "hinge stiffnesses are positive")
    mode_V_over_d: float = num(0.9, ">0", "a positive liquid volume V/d")  #: volume at which the primary mode is reported


def _tol(ctx):
    from elastocap.lamellae.meniscus import MeniscusTolerances

    return MeniscusTolerances(root_tol=float(ctx.solver.meniscus_root_tol),
                              max_iter=int(ctx.solver.meniscus_max_iter))


def run(ctx):
    import xarray as xr

    from elastocap.lamellae import stability as ls
    from elastocap.lamellae.meniscus import CASES
    from pipeline.errors import ConfigError

    ex = ctx.exp
    if ex.n_plates < 2 or ex.n_plates % 2:
        raise ConfigError(f"exp.n_plates: need an even number of plates >= 2 for the Bloch "
                          f"spectrum of 2N plates, got {ex.n_plates}")
    if not 0 < ex.V_over_d_min < ex.V_over_d_max:
        raise ConfigError(f"exp.V_over_d_min, exp.V_over_d_max: need 0 < min < max, got "
                          f"{ex.V_over_d_min}, {ex.V_over_d_max}")
    v_td = float(ls.touchdown_volume(ctx.groups["d"], ctx.groups["alpha"]))
    if not ex.V_over_d_min >= v_td:
        raise ConfigError(f"exp.V_over_d_min: must be >= the touchdown volume V/d = {v_td:.6g} (below it the "
                          f"vertical meniscus reaches the substrate and no liquid bridges the plates, so k1, k2 "
                          f"do not exist), got {ex.V_over_d_min}")
    unknown = set(ex.routes) - set(ls.ROUTES)
    if unknown:
        raise ConfigError(f"exp.routes: unknown route(s) {sorted(unknown)}; available: {list(ls.ROUTES)}")
    g = ctx.groups
    d, alpha, k_b = g["d"], g["alpha"], g["k_b"]
    tol = _tol(ctx)
    routes = list(ex.routes)
    V = np.linspace(ex.V_over_d_min, ex.V_over_d_max, int(ctx.solver.n_volumes))
    f = 2 * np.pi * np.arange(1, ex.n_plates + 1) / ex.n_plates
    k1 = np.empty((len(routes), V.size))
    k2 = np.empty_like(k1)
    case = None
    for i, r in enumerate(routes):
        st = ls._stiffness(r, V, d, alpha, tol)
        k1[i], k2[i] = st.k1, st.k2
        if r == "model":
            case = np.asarray(st.case, np.int8)
    if case is None:
        case = np.asarray(ls.vertical_array_stiffness(V, d, alpha, tol).case, np.int8)
    lam_pi = k_b + 2 * (k1 + k2)
    lam_2pi = k_b + 2 * (k2 - k1)
    _, lam_f = ls.bloch_eigenvalues(V, d, alpha, k_b, f=f, route="model", tol=tol)
    # the stability verdict: the lowest eigenvalue over the 2N allowed wavenumbers f (this grid
    # contains f = 0 and f = pi, so it equals the minimum over the whole band)
    soft = ls.softest_bloch_mode(V, d, alpha, k_b, f=f, route="model", tol=tol)
    crit = {r: ls.critical_volumes(d, alpha, k_b, tol, route=r, f=f) for r in routes}
    upper = np.array([float(crit[r].upper) for r in routes])
    lower = np.array([float(crit[r].lower) for r in routes])
    up_dep = np.array([bool(crit[r].upper_at_depinning) for r in routes], np.int8)
    lo_dep = np.array([bool(crit[r].lower_at_depinning) for r in routes], np.int8)
    n_int = np.array([int(crit[r].n_intervals) for r in routes], np.int32)
    up_f = np.array([float(crit[r].upper_mode_f) for r in routes])
    lo_f = np.array([float(crit[r].lower_mode_f) for r in routes])
    for i, r in enumerate(routes):
        log.info("stability: route %s: unstable for V/d in (%.7g, %.7g), %d interval(s); at the upper "
                 "threshold the %s mode (f = %.4g rad) goes unstable, at the lower one the %s mode (f = %.4g rad)",
                 r, lower[i], upper[i], n_int[i], ls.bloch_mode_name(up_f[i]), up_f[i],
                 ls.bloch_mode_name(lo_f[i]), lo_f[i])
    mode = ls.primary_mode(ex.mode_V_over_d, d, alpha, k_b, n_plates=ex.n_plates, tol=tol)
    a_grid = np.deg2rad(np.asarray(ex.alpha_deg_grid, float))
    kb_grid = np.asarray(ex.k_b_grid, float)
    diag_a = ls.critical_volumes(d, a_grid, k_b, tol, f=f)
    diag_k = ls.critical_volumes(d, alpha, kb_grid, tol, f=f)
    tilt_k = np.asarray(diag_k.upper_mode_f) == 0.0
    if tilt_k.any():
        log.info("stability: diagram: the uniform tilt (f = 0) goes unstable before the dimer mode for "
                 "k_b in %s", [float(x) for x in kb_grid[tilt_k]])
    v_dep = float(ls.depinning_volume(d, alpha, tol))

    from pipeline.variable import var

    # a threshold is NaN when it does not exist (elastocap.lamellae.stability.critical_volumes):
    # no unstable range at all (n_unstable_intervals = 0, e.g. very stiff hinges), or for the
    # upper one, still unstable at the largest volume scanned, V/d = 1 + pi d / 8
    nan_note = {"comment": "NaN: no such threshold (the vertical array is stable at every volume, "
                           "n_unstable_intervals = 0; or, for an upper threshold, it is still unstable "
                           "at V/d = 1 + pi d/8, the largest volume scanned)"}

    codes = sorted(CASES)
    mflags = sorted(MODE_FLAGS)

    def mode_var(dims, fvals, where):
        return var(dims, mode_codes(fvals), "1", f"Bloch mode that goes unstable at the {where}",
                   flag_values=np.array(mflags, np.int8), flag_meanings=" ".join(MODE_FLAGS[c] for c in mflags),
                   comment="the mode unstable just inside the threshold: uniform_tilt = Bloch wavenumber "
                           "f = 0 (all plates lean together), dimer = f = pi (neighbours lean towards each "
                           "other); none: no such threshold (the threshold is NaN)")
    ds = xr.Dataset(
        {
            "k1": var(("route", "V_over_d"), k1, "1", "capillary coupling spring k1 = dM_n/dtheta_{n+1}"),
            "k2": var(("route", "V_over_d"), k2, "1", "capillary spring k2 = -dM_n/dtheta_n"),
            "lambda_pi": var(("route", "V_over_d"), lam_pi, "1", "Bloch eigenvalue lambda(pi), dimer mode"),
            "lambda_2pi": var(("route", "V_over_d"), lam_2pi, "1", "Bloch eigenvalue lambda(2 pi), uniform tilt"),
            "lambda_f": var(("V_over_d", "f"), lam_f, "1", "Bloch spectrum lambda(f) from the implemented moments"),
            "lambda_min": var(("V_over_d",), soft.eigenvalue, "1",
                              "lowest Bloch eigenvalue min_f lambda(f) over the f grid (implemented moments); "
                              "< 0: the vertical array is unstable"),
            "softest_mode_f": var(("V_over_d",), soft.f, "rad",
                                  "Bloch wavenumber of the lowest eigenvalue (0: uniform tilt, pi: dimer)"),
            "case": var(("V_over_d",), case, "1", "meniscus case of the vertical array",
                        flag_values=np.array(codes, np.int8),
                        flag_meanings=" ".join(CASES[c] for c in codes)),
            "V_star_over_d": var(("route",), upper, "1",
                                 "upper critical volume V*/d (lowest Bloch eigenvalue min_f lambda(f) = 0)", **nan_note),
            "V_lower_over_d": var(("route",), lower, "1", "lower bound of the unstable volume range, V/d", **nan_note),
            "V_star_mode": mode_var(("route",), up_f, "upper critical volume V*"),
            "V_lower_mode": mode_var(("route",), lo_f, "lower bound of the unstable range"),
            "upper_at_depinning": var(("route",), up_dep, "1", "upper threshold sits at the depinning jump"),
            "lower_at_depinning": var(("route",), lo_dep, "1", "lower threshold sits at the depinning jump"),
            "n_unstable_intervals": var(("route",), n_int, "1", "number of unstable V/d intervals (min_f lambda(f) < 0)"),
            "diagram_alpha_n_intervals": var(("alpha_grid",), np.asarray(diag_a.n_intervals, np.int32), "1",
                                             "number of unstable V/d intervals versus critical contact angle"),
            "diagram_k_b_n_intervals": var(("k_b_grid",), np.asarray(diag_k.n_intervals, np.int32), "1",
                                           "number of unstable V/d intervals versus hinge stiffness"),
            "V_depinning_over_d": var((), v_dep, "1", "volume at which the vertical meniscus depins, V/d"),
            "primary_mode": var(("plate",), mode.eigenvector, "1",
                                f"primary eigenvector at V/d = {ex.mode_V_over_d}"),
            "primary_mode_f": var((), mode.f, "rad", "Bloch wavenumber of the primary mode"),
            "primary_mode_eigenvalue": var((), mode.eigenvalue, "1", "lowest eigenvalue of the stiffness matrix"),
            "diagram_alpha_upper": var(("alpha_grid",), diag_a.upper, "1", "V*/d versus critical contact angle", **nan_note),
            "diagram_alpha_lower": var(("alpha_grid",), diag_a.lower, "1", "lower unstable V/d versus critical contact angle", **nan_note),
            "diagram_k_b_upper": var(("k_b_grid",), diag_k.upper, "1", "V*/d versus hinge stiffness", **nan_note),
            "diagram_k_b_lower": var(("k_b_grid",), diag_k.lower, "1", "lower unstable V/d versus hinge stiffness", **nan_note),
            "diagram_alpha_upper_mode": mode_var(("alpha_grid",), diag_a.upper_mode_f, "upper threshold versus alpha"),
            "diagram_alpha_lower_mode": mode_var(("alpha_grid",), diag_a.lower_mode_f, "lower threshold versus alpha"),
            "diagram_k_b_upper_mode": mode_var(("k_b_grid",), diag_k.upper_mode_f, "upper threshold versus k_b"),
            "diagram_k_b_lower_mode": mode_var(("k_b_grid",), diag_k.lower_mode_f, "lower threshold versus k_b"),
            "k_b": var((), k_b, "1", "dimensionless hinge stiffness k/(sigma L)"),
            "d": var((), d, "1", "spacing D/L"),
            "alpha": var((), alpha, "rad", "critical (receding) contact angle"),
        },
        coords={
            "V_over_d": var(("V_over_d",), V, "1", "cell volume V/(L D)"),
            # a string-valued auxiliary coordinate (CF labels), not a dimension coordinate;
            # select with ds.set_xindex("route_name").sel(route_name="model")
            "route_name": var(("route",), np.array(routes, dtype=object), "1",
                              "how k1, k2 are obtained (model: implemented moments; corrected/printed: closed forms)"),
            "f": var(("f",), f, "rad", "Bloch wavenumber"),
            "plate": var(("plate",), np.arange(ex.n_plates), "1", "plate index"),
            "alpha_grid": var(("alpha_grid",), a_grid, "rad", "critical contact angle of the diagram"),
            "k_b_grid": var(("k_b_grid",), kb_grid, "1", "hinge stiffness of the diagram"),
        },
    )
    return ds


def figures(ds, outdir):
    from pipeline.figures.stability import stability_figures

    return stability_figures(ds, outdir)


def check(ctx) -> None:
    """Inputs before anything runs: an even plate count, an ordered volume range, memory."""
    from pipeline.config import memory_guard
    from pipeline.errors import ConfigError

    ex = ctx.exp
    if ex.n_plates % 2:
        raise ConfigError(f"exp.n_plates: need an even number of plates >= 2 for the Bloch "
                          f"spectrum of 2N plates, got {ex.n_plates}")
    if not ex.V_over_d_min < ex.V_over_d_max:
        raise ConfigError(f"exp.V_over_d_min, exp.V_over_d_max: need 0 < min < max, got "
                          f"{ex.V_over_d_min}, {ex.V_over_d_max}")
    n, nv = int(ex.n_plates), int(ctx.solver.n_volumes)
    grid = len(ex.alpha_deg_grid) * len(ex.k_b_grid) + len(ex.routes)
    # the dense 2N x 2N spectrum matrices, and ~16 float series per volume and grid point
    memory_guard("exp.n_plates", 8.0 * 8 * n * n + 8.0 * 16 * nv * (grid + n),
                 f"the spectrum of {n} plates over {nv} volumes", "use fewer plates or solver.n_volumes")


SCENE = Scene(name="stability", title="elastocap: Bloch-wave stability of the vertical lamella array",
              run=run, exp_schema=StabilityExp, geometry_kind="lamellae",
              components=("meniscus_full", "bloch_analysis"), check=check, figures=figures)


def _route_value(name: str, route: str):
    def extract(ds):
        names = [str(r) for r in ds.route_name.values]
        return float(ds[name].values[names.index(route)])

    extract.__name__ = f"{name}_{route}"
    return extract


def _claims():
    from pipeline.report import claim

    paper_k = ("model.hinge_shear=paper",)
    return [
        claim("lamellae.V_star_over_d", "upper critical volume V*/d of the vertical array (model, Eq. k as printed)",
              "stability", _route_value("V_star_over_d", "model"), paper_k),
        claim("lamellae.lower_bound_over_d", "lower bound of the unstable range (model, Eq. k as printed)",
              "stability", _route_value("V_lower_over_d", "model"), paper_k),
        claim("lamellae.primary_mode_f", "Bloch wavenumber of the primary (dimer) mode", "stability",
              lambda ds: float(ds.primary_mode_f)),
    ]


CLAIMS = _claims()
