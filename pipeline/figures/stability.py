"""Figures of the stability and bifurcation scenes (Figs 3a, 3b), drawn from archives."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.figures import pyplot


def stability_figures(ds, outdir: Path) -> list[Path]:
    """Fig. 3a (2k1 + 2k2 against -k_b, inset k1, k2) and the stability diagram."""
    plt = pyplot()
    outdir = Path(outdir)
    V = ds.V_over_d.values
    k_b = float(ds.k_b)
    routes = [str(r) for r in ds.route_name.values]
    ds = ds.set_xindex("route_name")
    fig, ax = plt.subplots(figsize=(7, 4.8))
    styles = {"model": dict(color="k", lw=1.8), "corrected": dict(color="tab:blue", ls="--", lw=1.2),
              "printed": dict(color="tab:red", ls=":", lw=1.4),
              "printed_fixed_volume": dict(color="tab:orange", ls="-.", lw=1.0)}
    for r in routes:
        s = ds.sel(route_name=r)
        ax.plot(V, 2 * s.k1 + 2 * s.k2, label=f"2k1 + 2k2 ({r})", **styles.get(r, {}))
    ax.axhline(-k_b, color="tab:green", lw=1.2, label=f"-k_b = {-k_b:.3g}")
    m = ds.sel(route_name="model") if "model" in routes else ds.isel(route=0)
    if "model" in routes and bool((m.lambda_2pi < 0).any()):
        # soft hinges: the uniform tilt (f = 0) is unstable where 2k2 - 2k1 < -k_b
        ax.plot(V, 2 * m.k2 - 2 * m.k1, color="tab:cyan", lw=1.2, label="2k2 - 2k1 (model, uniform tilt)")
    # unstable to any Bloch mode (archives before lambda_min existed: the dimer mode only)
    lam_min = ds.lambda_min if "lambda_min" in ds else m.lambda_pi
    unstable = (lam_min < 0).values
    ax.fill_between(V, 0, 1, where=unstable, transform=ax.get_xaxis_transform(), color="0.9",
                    label="unstable (model, any Bloch mode)")
    lo, hi = float(m.V_lower_over_d), float(m.V_star_over_d)
    first = ""
    if "V_star_mode" in m:
        meanings = m.V_star_mode.attrs["flag_meanings"].split()
        codes = list(m.V_star_mode.attrs["flag_values"])
        first = f", first to go: {meanings[codes.index(int(m.V_star_mode))].replace('_', ' ')}"
    ax.set_title(f"vertical array unstable for V/d in ({lo:.4f}, {hi:.4f}){first}; d = {float(ds.d):.3g}, "
                 f"alpha = {np.rad2deg(float(ds.alpha)):.3g} deg", fontsize=9)
    ax.set_xlabel("V / d")
    ax.set_ylabel("2 k1 + 2 k2")
    span = 3.0 * k_b  # the pinned branch stiffens steeply above the flat volume; show the crossing
    ax.set_ylim(-span, span)
    ax.legend(fontsize=7, loc="lower left")
    # upper left: above the curves, which all lie below 0 there (the pinned branch rises at V* ~ 0.94 d)
    ins = ax.inset_axes([0.1, 0.56, 0.33, 0.34])
    ins.plot(V, m.k1, color="tab:purple", lw=1, label="k1")
    ins.plot(V, m.k2, color="tab:brown", lw=1, label="k2")
    ins.axhline(0, color="0.5", lw=0.5)
    ins.set_ylim(-2 * k_b, 2 * k_b)
    ins.tick_params(labelsize=6)
    ins.set_xlabel("V / d", fontsize=6, labelpad=1)
    ins.legend(fontsize=6)
    ins.set_title("k_i(V)", fontsize=7)
    p1 = outdir / "stability_fig3a.png"
    fig.tight_layout()
    fig.savefig(p1, dpi=130)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    a_deg = np.rad2deg(ds.alpha_grid.values)
    a1.fill_between(a_deg, ds.diagram_alpha_lower, ds.diagram_alpha_upper, color="tab:red", alpha=0.25,
                    label="collapses")
    a1.plot(a_deg, ds.diagram_alpha_upper, "k.-", label="V*/d")
    a1.plot(a_deg, ds.diagram_alpha_lower, "k.--", label="lower bound")
    a1.set_xlabel("critical contact angle alpha (deg)")
    a1.set_ylabel("V / d")
    a1.set_title(f"k_b = {k_b:.3g}", fontsize=9)
    a1.legend(fontsize=7)
    kb = ds.k_b_grid.values
    a2.fill_between(kb, ds.diagram_k_b_lower, ds.diagram_k_b_upper, color="tab:red", alpha=0.25)
    a2.plot(kb, ds.diagram_k_b_upper, "k.-")
    a2.plot(kb, ds.diagram_k_b_lower, "k.--")
    for a, x, name in ((a1, a_deg, "diagram_alpha"), (a2, kb, "diagram_k_b")):
        # thresholds set by the uniform tilt (f = 0, soft hinges) rather than the dimer mode
        for end in ("upper", "lower"):
            if f"{name}_{end}_mode" in ds:
                flags = ds[f"{name}_{end}_mode"]
                code = list(flags.attrs["flag_values"])[flags.attrs["flag_meanings"].split().index("uniform_tilt")]
                tilt = flags.values == code
                if tilt.any():
                    a.plot(x[tilt], ds[f"{name}_{end}"].values[tilt], "o", mfc="none", mec="tab:blue", ms=7,
                           label="uniform tilt first" if end == "upper" else None)
    if a2.get_legend_handles_labels()[0]:
        a2.legend(fontsize=7)
    a2.set_xscale("log")
    a2.set_xlabel("hinge stiffness k_b")
    a2.set_title(f"alpha = {np.rad2deg(float(ds.alpha)):.3g} deg", fontsize=9)
    fig.suptitle("stability diagram: the vertical array collapses inside the shaded band", fontsize=10)
    fig.tight_layout()
    p2 = outdir / "stability_diagram.png"
    fig.savefig(p2, dpi=130)
    plt.close(fig)
    return [p1, p2]


def bifurcation_figure(ds, outdir: Path) -> list[Path]:
    """Fig. 3b: steady dimer amplitude against V/d, simulations and the asymptote."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    V = ds.V_over_d.values
    phi = np.rad2deg(ds.phi_sim.values)
    stable = ds.dimer_stable.values.astype(bool)
    Vd = ds.V_over_d_dense.values
    Vf = ds.V_over_d_fit.values
    vs = float(ds.V_star_over_d)
    for a, zoom in ((ax, False), (ax.inset_axes([0.55, 0.45, 0.42, 0.5]), True)):
        a.plot(Vd, np.rad2deg(ds.phi_asymptotic_dense), color="tab:blue", lw=1.5,
               label="asymptote sqrt(-lambda(pi)/g(V*))")
        a.plot(V[stable], phi[stable], "o", color="k", ms=4, label="simulation, stable dimer")
        a.plot(V[~stable], phi[~stable], "o", color="tab:red", ms=4,
               label="simulation, coarsens further on %d plates" % 8)
        a.plot(Vf, np.rad2deg(ds.phi_fit), color="tab:orange", ls="--", lw=1,
               label=f"fit: exponent {float(ds.fit_exponent):.4f}, V*/d {float(ds.fit_V_star_over_d):.5f}")
        a.axvline(vs, color="0.5", lw=0.8, ls=":")
        if zoom:
            w = vs - Vf.min()
            a.set_xlim(vs - 1.2 * w, vs + 0.3 * w)
            m = (V > vs - 1.2 * w) & (V < vs + 0.3 * w)
            a.set_ylim(-0.02, 1.15 * max(phi[m].max(), 1e-3))
            a.tick_params(labelsize=6)
            a.set_ylabel("phi (deg)", fontsize=6, labelpad=1)
            a.set_title("near V*", fontsize=7)
    ax.set_xlabel("V / d")
    ax.set_ylabel("dimer amplitude phi (deg)")
    ax.set_title("supercritical dimer bifurcation (2-plate periodic simulations)", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    p = Path(outdir) / "bifurcation_fig3b.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return [p]
