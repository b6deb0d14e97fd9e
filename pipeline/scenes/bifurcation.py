"""Scene ``bifurcation``: the supercritical dimer bifurcation (Sec. II.C, Eq. critical_dynamics, Fig. 3b).

Builds the meniscus model on the 2-plate periodic cell only.  It computes the cubic
coefficient g(V*) of Eq. critical_dynamics from the implemented moments (not typed in), the
asymptotic branch phi = sqrt(-lambda(pi)/g), and integrates the 2-plate equation of motion to
steady state over a sweep of V below and above V*; a fit phi = A (V* - V)^beta near V* gives
the exponent and the critical volume.  Each steady dimer is marked stable or unstable against
further coarsening in a larger periodic domain (black vs red dots of Fig. 3b).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import num
from pipeline.runner import ExpBase
from pipeline.scenes import Scene


@dataclass(frozen=True)
class BifurcationExp(ExpBase):
    n_below: int = num(24, ">=6", "the fit of the bifurcation needs at least 6 volumes below V*")  #: volumes below V* in the sweep
    n_above: int = num(4, ">=0", "volumes above V* (0: none)")  #: volumes above V* in the sweep
    V_span_over_d: float = num(0.25, "(0,1]", "a span of V/d below V*, positive and below the flat volume")  #: sweep V/d from V* - span to V*
    fit_window_over_d: float = num(0.002, "(0,1]", "a window of V/d below V*, positive")  #: fit on V* - window <= V < V* (both cells stay pinned there)
    n_tile: int = num(8, ">=2", "a periodic domain of at least two plates")  #: periodic domain in which dimer stability is judged
    phi0: float = num(1e-3, "(0,0.5]", "a small, positive antisymmetric tilt (rad)")  #: initial antisymmetric tilt (rad)
    t_end: float = num(4000.0, ">0", "a positive simulation time (tau_m)")  #: longest simulation (tau_m)
    steady_tol: float = num(1e-11, ">0", "a positive rate threshold (1/tau_m)")  #: |dtheta/dt| counted as steady (1/tau_m)


def run(ctx):
    import xarray as xr
    from scipy.optimize import curve_fit

    from elastocap.lamellae import stability as ls
    from elastocap.lamellae.dimer import DimerSettings, dimer_coarsening_eigenvalue, simulate_dimers
    from elastocap.lamellae.meniscus import MeniscusTolerances
    from pipeline.errors import ConfigError, SolverFailure

    ex = ctx.exp
    if ex.n_below < 6:
        raise ConfigError(f"exp.n_below: need at least 6 volumes below V* for the fit, got {ex.n_below}")
    g = ctx.groups
    d, alpha, k_b = g["d"], g["alpha"], g["k_b"]
    tol = MeniscusTolerances(root_tol=float(ctx.solver.meniscus_root_tol),
                             max_iter=int(ctx.solver.meniscus_max_iter))
    crit = ls.critical_volumes(d, alpha, k_b, tol, f=np.pi)  # the dimer pitchfork
    v_star = float(crit.upper)
    if not np.isfinite(v_star):
        raise SolverFailure("the vertical array is stable at every volume for these parameters: "
                            "there is no bifurcation to follow")
    if bool(crit.upper_at_depinning):
        raise SolverFailure(
            f"with alpha = {np.rad2deg(alpha):.3g} deg the vertical array loses stability at the "
            f"depinning jump (V/d = {v_star:.5f}), not at a root of lambda(pi): there is no smooth "
            "pitchfork to expand; use a smaller material.alpha (see docs/lamellae.md)")
    # the 2-plate cell also holds the uniform tilt (Bloch f = 0): for soft hinges,
    # k_b < 2 (k1 - k2) at V*, it is unstable already at V* and the plates lean over
    # together instead of forming dimers (the simulations would report phi = 0)
    _, lam0 = ls.bloch_eigenvalues(np.array([v_star]), d, alpha, k_b, f=np.array([0.0]), tol=tol)
    lam0 = float(np.ravel(lam0)[0])
    if not lam0 > 0:
        raise SolverFailure(
            f"k_b = {k_b:.3g}: at V*/d = {v_star:.5f} the vertical array is already unstable to the "
            f"uniform tilt of all plates (Bloch eigenvalue lambda(0) = {lam0:.3g} < 0), so the 2-plate "
            "cell leans over instead of forming dimers: there is no dimer pitchfork at V* for hinges "
            "this soft (stiffer hinges, e.g. a larger material.E, restore it)")
    g3, lin, _ = ls.dimer_cubic_coefficient(v_star, d, alpha, tol)
    w = ex.fit_window_over_d
    near = v_star - w * np.geomspace(1.0, 1e-2, ex.n_below // 2)
    far = np.linspace(v_star - ex.V_span_over_d, v_star - w, ex.n_below - ex.n_below // 2, endpoint=False)
    above = v_star + np.linspace(0.002, 0.03, ex.n_above)
    V = np.sort(np.concatenate([far, near, above]))
    settings = DimerSettings(rtol=float(ctx.solver.rtol) * 1e-3, atol=float(ctx.solver.atol) * 1e-3,
                             t_end=ex.t_end, steady_tol=ex.steady_tol, phi0=ex.phi0,
                             method=str(ctx.solver.method))
    try:
        sim = simulate_dimers(V * d, d, alpha, k_b, settings, tol)
    except ValueError as err:  # scipy's event location on a non-smooth residual
        raise SolverFailure(f"two-plate dimer simulation failed (k_b = {k_b:.3g}): {err}") from None
    phi_eq = ls.dimer_equilibrium_amplitude(V, d, alpha, k_b, tol)
    _check_dimers(sim, V, k_b, phi_eq)
    phi_asym = ls.dimer_asymptotic_amplitude(V, d, alpha, k_b, v_star, tol)
    # the asymptote on a dense grid, restricted to volumes where the vertical meniscus is
    # pinned (below the depinning volume lambda(pi) belongs to another branch)
    v_dep = float(ls.depinning_volume(d, alpha, tol))
    Vd = np.linspace(max(v_dep, v_star - ex.V_span_over_d), v_star + 0.03, 400)
    phi_asym_dense = ls.dimer_asymptotic_amplitude(Vd, d, alpha, k_b, v_star, tol)
    lam_min = dimer_coarsening_eigenvalue(sim.phi, V * d, d, alpha, k_b, ex.n_tile, tol)
    stable = (lam_min > 0) & (sim.phi > 1e-6)
    # Critical slowing down: the relaxation rate vanishes like V* - V, so volumes very close
    # to V* may not reach the steady criterion by t_end (the batch's terminal event then
    # never fires and t_steady is NaN for all).  Such amplitudes are transients, not the
    # bifurcation branch, and must not enter the fit.
    steady = np.isfinite(sim.t_steady) | (sim.residual <= ex.steady_tol)
    sel = (V < v_star) & (V >= v_star - w) & (sim.phi > 0) & steady
    if int(sel.sum()) < 4:
        far_off = V[(V < v_star) & (V >= v_star - w) & ~steady]
        raise SolverFailure(
            f"critical slowing down: {far_off.size} of the {int(((V < v_star) & (V >= v_star - w)).sum())} "
            f"2-plate simulations in the fit window V* - V <= {w:g} d did not reach steady state "
            f"(|dtheta/dt| <= {ex.steady_tol:g}) by t_end = {ex.t_end:g} tau_m (closest to V*: "
            f"V* - V = {v_star - far_off.max() if far_off.size else float('nan'):.3g} d); the "
            "relaxation rate vanishes at V*, so widen exp.fit_window_over_d or raise exp.t_end")

    def model(v, A, vs, beta, c):
        # leading power law times the first correction of the asymptotic expansion
        x = np.clip(vs - v, 1e-300, None)
        return A * x**beta * (1 + c * x)

    p0 = (float(sim.phi[sel].max() / np.sqrt(w)), v_star, 0.5, 0.0)
    popt, pcov = curve_fit(model, V[sel], sim.phi[sel], p0=p0, maxfev=20000)
    perr = np.sqrt(np.diag(pcov))
    Vfit = np.linspace(v_star - w, popt[1], 50)

    from pipeline.variable import var

    ctx.extra["n_rhs"] = int(sim.n_rhs)
    return xr.Dataset(
        {
            "phi_sim": var(("V_over_d",), sim.phi, "rad", "steady dimer amplitude, 2-plate simulation"),
            "t_steady": var(("V_over_d",), sim.t_steady, "1", "time to reach the steady criterion, in tau_m"),
            "steady": var(("V_over_d",), steady.astype(np.int8), "1",
                          "1 if the simulation reached |dtheta/dt| <= steady_tol (only those enter the fit)"),
            "residual": var(("V_over_d",), sim.residual, "1", "max |dtheta/dt| at the end, in 1/tau_m"),
            "phi_equilibrium": var(("V_over_d",), phi_eq, "rad", "dimer equilibrium from k_b phi = M(phi)"),
            "phi_asymptotic": var(("V_over_d",), phi_asym, "rad", "asymptotic branch sqrt(-lambda(pi)/g(V*))"),
            "coarsening_eigenvalue": var(("V_over_d",), lam_min, "1",
                                         f"lowest stiffness eigenvalue of the dimer state on {ex.n_tile} plates"),
            "dimer_stable": var(("V_over_d",), stable.astype(np.int8), "1",
                                "dimer does not coarsen further (1) or does (0)"),
            "fit_used": var(("V_over_d",), sel.astype(np.int8), "1", "point used in the power-law fit"),
            "V_star_over_d": var((), v_star, "1", "upper critical volume V*/d from lambda(pi) = 0"),
            "g_cubic": var((), float(g3), "1", "cubic coefficient g(V*) of Eq. critical_dynamics"),
            "linear_coefficient_check": var((), float(lin), "1",
                                            "linear coefficient of the same fit, equals -2(k1+k2) at V*"),
            "fit_exponent": var((), popt[2], "1", "fitted exponent beta of phi = A (V* - V)^beta"),
            "fit_exponent_err": var((), perr[2], "1", "one-sigma uncertainty of beta"),
            "fit_V_star_over_d": var((), popt[1], "1", "fitted critical volume V*/d"),
            "fit_V_star_err": var((), perr[1], "1", "one-sigma uncertainty of the fitted V*/d"),
            "fit_amplitude": var((), popt[0], "rad", "fitted prefactor A"),
            "fit_correction": var((), popt[3], "1", "fitted first correction c of A x^beta (1 + c x)"),
            "phi_vs_equilibrium_max_error": var((), float(np.nanmax(np.abs(sim.phi - np.nan_to_num(phi_eq)))),
                                                "rad", "max |simulated - equilibrium amplitude|"),
            "phi_fit": var(("V_over_d_fit",), model(Vfit, *popt), "rad", "fitted power law"),
            "phi_asymptotic_dense": var(("V_over_d_dense",), phi_asym_dense, "rad",
                                        "asymptotic branch on a dense grid (pinned vertical meniscus)"),
            "V_depinning_over_d": var((), v_dep, "1", "volume at which the vertical meniscus depins, V/d"),
            "k_b": var((), k_b, "1", "dimensionless hinge stiffness"),
            "d": var((), d, "1", "spacing D/L"),
            "alpha": var((), alpha, "rad", "critical contact angle"),
        },
        coords={"V_over_d": var(("V_over_d",), V, "1", "cell volume V/(L D)"),
                "V_over_d_fit": var(("V_over_d_fit",), Vfit, "1", "cell volume of the fitted curve"),
                "V_over_d_dense": var(("V_over_d_dense",), Vd, "1", "cell volume of the dense asymptote grid")},
    )


def _check_dimers(sim, V, k_b, phi_eq):
    """The 2-plate steady states must lie on the dimer branch where one exists.

    The 2-plate periodic cell holds the dimer mode (f = pi) and the uniform tilt (f = 0).
    When the dimer state is unstable to the uniform tilt, round-off seeds it and the two
    plates lean over together (phi -> 0 at a large common tilt, with a vanishing residual):
    archiving that as "dimer amplitude 0" would be silently wrong.  Volumes whose simulated
    amplitude lies far below an existing equilibrium branch (``phi_eq``, the independent
    bisection of k_b phi = M(phi)) end the run instead.
    """
    from pipeline.errors import SolverFailure

    eq = np.nan_to_num(np.asarray(phi_eq, float), nan=0.0)
    bad = np.flatnonzero((eq > 1e-6) & (sim.phi < 1e-3 * eq))
    if bad.size:
        raise SolverFailure(
            f"the 2-plate simulation left the dimer branch at {bad.size} volume(s), V/d = "
            f"{', '.join(f'{v:.5f}' for v in V[bad][:4])} (simulated phi = {sim.phi[bad[0]]:.2g} rad, "
            f"dimer equilibrium {eq[bad[0]]:.3g} rad, k_b = {k_b:.3g}): the dimer state is unstable "
            "to the uniform tilt of all plates there, so there is no steady dimer to follow")


def figures(ds, outdir):
    from pipeline.figures.stability import bifurcation_figure

    return bifurcation_figure(ds, outdir)


def check(ctx) -> None:
    """Inputs before anything runs: the dimer simulation fits in memory."""
    from pipeline.config import memory_guard

    ex = ctx.exp
    n = int(ex.n_tile)
    memory_guard("exp.n_tile", 2048.0 * n + 8.0 * 64 * n * n * (int(ex.n_below) + int(ex.n_above)),
                 f"the dimer runs on {n} plates", "use a smaller exp.n_tile or fewer volumes")


SCENE = Scene(name="bifurcation", title="elastocap: supercritical dimer bifurcation of lamellae",
              run=run, exp_schema=BifurcationExp, geometry_kind="lamellae",
              components=("meniscus_full", "two_plate_periodic_cell", "integrator"), check=check, figures=figures)


def _claims():
    from pipeline.report import claim

    return [claim("lamellae.bifurcation_exponent", "exponent of the dimer amplitude phi ~ (V* - V)^beta",
                  "bifurcation", lambda ds: float(ds.fit_exponent), ("model.hinge_shear=paper",))]


CLAIMS = _claims()
