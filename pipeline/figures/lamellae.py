"""Figures of the lamellae dynamics scenes (Figs 4a-c, 5a-d, Movies 3-4), from archives.

Everything is drawn to scale in units of the plate height L: plate ``n`` is the segment
from its hinge ``(n d, 0)`` to its tip ``(n d + cos theta_n, sin theta_n)``; the meniscus
of cell ``n`` is the circular arc (half-angle ``beta``, positive sagging below the chord)
between the contact points ``P1 = l1 e_n`` on plate ``n`` and ``P2 = (d, 0) + l2 e_{n+1}``
on plate ``n+1`` (``l1, l2`` the archived wetting lengths), a straight line when
``beta = 0``; the liquid below it is shaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.figures import PNG, lean, margins, plain_ticks

_LIQUID = "#9ecae1"
_PLATE = "#333333"
_MENISCUS = "#d62728"
_N_ARC = 24


# ------------------------------------------------------------------------------------------
# geometry
# ------------------------------------------------------------------------------------------
def window(ds, centre: float | None = None) -> np.ndarray:
    """Unwrapped indices of the displayed plates (``display_plates`` around ``centre``)."""
    N = int(ds.sizes["plate"])
    P = int(ds["display_plates"].values) if "display_plates" in ds else min(N, 32)
    P = min(P, N)
    if centre is None:
        if "defect_cell" in ds:
            centre = float(ds["defect_cell"].values) + 0.5
        else:
            centre = P / 2.0 - 0.5 if P == N else float(ds["perturbed_plate"].values) if "perturbed_plate" in ds else 0
    start = int(np.floor(centre - P / 2.0 + 0.5)) if P < N else 0
    return start + np.arange(P)


def meniscus_arcs(theta, l1, l2, beta, d, idx, n_arc: int = _N_ARC):
    """Arc points (K, n_arc, 2) of cells ``idx[:-1]`` (unwrapped plate indices) and the hinges
    (K, 2) of their left and right plates."""
    N = theta.size
    n = np.asarray(idx[:-1])
    c, cr = n % N, (n + 1) % N
    x0 = n * d
    e1 = np.stack([np.cos(theta[c]), np.sin(theta[c])], -1)
    e2 = np.stack([np.cos(theta[cr]), np.sin(theta[cr])], -1)
    h1 = np.stack([x0, np.zeros_like(x0)], -1)
    h2 = np.stack([x0 + d, np.zeros_like(x0)], -1)
    P1 = h1 + l1[c, None] * e1
    P2 = h2 + l2[c, None] * e2
    b = beta[c]
    chord = P2 - P1
    a = 0.5 * np.linalg.norm(chord, axis=-1)
    tvec = chord / np.maximum(2 * a, 1e-300)[:, None]
    nvec = np.stack([-tvec[:, 1], tvec[:, 0]], -1)
    mid = 0.5 * (P1 + P2)
    u = np.linspace(0.0, 1.0, n_arc)
    small = np.abs(b) < 1e-9
    bs = np.where(small, 1.0, b)
    centre = mid + nvec * (a / np.tan(bs))[:, None]
    R = a / np.abs(np.sin(bs))
    v1 = P1 - centre
    phi1 = np.arctan2(v1[:, 1], v1[:, 0])
    ang = phi1[:, None] + 2 * bs[:, None] * u[None, :]
    arc = centre[:, None, :] + R[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    line = P1[:, None, :] + u[None, :, None] * chord[:, None, :]
    return np.where(small[:, None, None], line, arc), h1, h2


def meniscus_polygons(theta, l1, l2, beta, wet, d, idx):
    """Arc points (K, _N_ARC, 2) and liquid polygons of cells ``idx[:-1]`` (unwrapped plate indices)."""
    arc, h1, h2 = meniscus_arcs(theta, l1, l2, beta, d, idx)
    polys = list(np.concatenate([h1[:, None], arc, h2[:, None]], 1))
    return arc, polys, wet[np.asarray(idx[:-1]) % theta.size]


def draw_array(ax, ds, k: int, idx, show_liquid: bool = True):
    """Draw plates and menisci of output time ``k`` for the unwrapped plate indices ``idx``."""
    from matplotlib.collections import LineCollection, PolyCollection

    d = float(ds["d"].values)
    th = np.asarray(ds["theta"].values[k], float)
    N = th.size
    wet = np.asarray(ds["wet"].values[k]).astype(bool)
    l1 = np.asarray(ds["L_wet_left"].values[k], float)
    l2 = np.asarray(ds["L_wet_right"].values[k], float)
    beta = np.asarray(ds["half_angle"].values[k], float)
    arcs, polys, w = meniscus_polygons(th, np.nan_to_num(l1), np.nan_to_num(l2), np.nan_to_num(beta), wet, d, idx)
    arts = []
    if show_liquid:
        pc = PolyCollection([p for p, ok in zip(polys, w) if ok], facecolors=_LIQUID, edgecolors="none", zorder=1)
        ax.add_collection(pc)
        arts.append(pc)
    lc = LineCollection([a for a, ok in zip(arcs, w) if ok], colors=_MENISCUS, linewidths=1.0, zorder=3)
    ax.add_collection(lc)
    c = np.asarray(idx) % N
    x0 = np.asarray(idx) * d
    segs = np.stack([np.stack([x0, np.zeros_like(x0)], -1),
                     np.stack([x0 + np.cos(th[c]), np.sin(th[c])], -1)], 1)
    pl = LineCollection(segs, colors=_PLATE, linewidths=1.6, zorder=4)
    ax.add_collection(pl)
    ax.plot([x0[0] - 0.5 * d, x0[-1] + 0.5 * d], [0, 0], color="k", lw=0.8)
    ax.set_xlim(x0[0] - 0.6 * d, x0[-1] + 0.6 * d)
    ax.set_ylim(-0.05, 1.22)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)
    return arts + [lc, pl]


# ------------------------------------------------------------------------------------------
# time selection
# ------------------------------------------------------------------------------------------
def milestone_indices(ds, k_max: int = 6) -> list[int]:
    """Output indices worth a snapshot: start, first appearance of each largest size, first cell
    dry, end; the rest filled in at geometric means of the widest gaps in time."""
    ms = np.asarray(ds["max_bundle_size"].values)
    t = np.asarray(ds["t"].values)
    T = ms.size
    ks = {0, T - 1}
    for s in range(2, int(ms.max()) + 1):
        hit = np.flatnonzero(ms >= s)
        if hit.size:
            ks.add(int(min(T - 1, hit[0] + 2)))  # just after it forms
    if "dry_time" in ds and np.isfinite(ds["dry_time"].values).any():
        ks.add(int(min(T - 1, np.searchsorted(t, np.nanmin(ds["dry_time"].values)))))
    ks = sorted(ks)[: k_max]
    if T - 1 not in ks:
        ks[-1] = T - 1
    while len(ks) < min(k_max, T):
        lt = np.log(t[ks] + 1.0)
        j = int(np.argmax(np.diff(lt)))
        mid = int(np.searchsorted(t, np.expm1(0.5 * (lt[j] + lt[j + 1]))))
        if mid in ks:
            break
        ks = sorted(set(ks) | {mid})
    return ks


def movie_indices(ds, n_frames: int = 120) -> np.ndarray:
    """Non-uniform frame times: uniform in a measure that grows with the plates' motion."""
    th = np.asarray(ds["theta"].values, float)
    if th.shape[0] <= n_frames:
        return np.arange(th.shape[0])
    # the measure is an integral over time (max |dtheta/dt| plus a floor), so it does not
    # depend on how densely the archive samples quiet periods (pipeline.archive.follow_dynamics)
    t = np.asarray(ds["t"].values, float)
    dt = np.maximum(np.diff(t), 1e-300)
    rate = np.max(np.abs(np.diff(th, axis=0)), axis=1) / dt
    floor = 0.25 * max(float(np.sum(rate * dt) / max(t[-1] - t[0], 1e-300)), 1e-12)  # quiet periods still advance
    s = np.concatenate([[0.0], np.cumsum((rate + floor) * dt)])
    targets = np.linspace(0, s[-1], n_frames)
    ks = np.unique(np.clip(np.searchsorted(s, targets), 0, th.shape[0] - 1))
    return ks


# ------------------------------------------------------------------------------------------
# figures
# ------------------------------------------------------------------------------------------
def _name(ds) -> str:
    return str(ds.attrs.get("scene", "lamellae")) or "lamellae"


#: the paper's figure panel each scene's figure corresponds to (Fig. 4: controlled volume,
#: 32 plates; Fig. 5: drying, 100 plates, (a-b) one defect cell, (c-d) random perturbations)
PAPER_PANELS = {
    "controlled": {"snapshots": "Fig. 4a", "phi_std": "Fig. 4b", "hierarchy": "Fig. 4c"},
    "drying": {"snapshots": "Fig. 5a", "counts": "Fig. 5b", "phi_std": "cf. Fig. 5a", "hierarchy": "cf. Fig. 5a-b"},
    "drying_random": {"snapshots": "Fig. 5c", "counts": "Fig. 5d", "phi_std": "cf. Fig. 5c",
                      "hierarchy": "cf. Fig. 5c-d"},
}


#: scenes whose figures are :func:`scene_figures` (the runner starts the figure helper of
#: :mod:`pipeline.figures.parallel` for them)
HELPED_SCENES = ("controlled", "drying", "drying_random")


def _paper(ds, figure: str) -> str:
    """`` (Fig. 5b)`` for the scene's figure, or nothing."""
    ref = PAPER_PANELS.get(_name(ds), {}).get(figure)
    return f" ({ref})" if ref else ""


def _log_time(ax, ds, axis: str = "x") -> None:
    """A log time axis (linear up to the onset window, log after) where the run is much longer
    than its onset: a linear axis would put all of the action in its first few percent."""
    t = np.asarray(ds["t"].values)
    lin = _early_window(ds)
    if t[-1] > 3 * lin:
        (ax.set_xscale if axis == "x" else ax.set_yscale)("symlog", linthresh=lin, linscale=1.0)
        plain_ticks(ax, axis)


def _label(ds) -> str:
    sc = _name(ds)
    vd = float(ds["V_over_d_nominal"].values) if "V_over_d_nominal" in ds else float("nan")
    return f"{sc}, V/d = {vd:.2f}, N = {int(ds.sizes['plate'])}"


def snapshots(ds, out: Path) -> Path:
    plt = lean()
    ks = milestone_indices(ds)
    idx = window(ds)
    t = np.asarray(ds["t"].values)
    ms = np.asarray(ds["max_bundle_size"].values)
    d = float(ds["d"].values)
    width = max(6.0, 0.28 * idx.size)
    aspect = 1.13 / (idx.size * d + 0.2 * d)  # height / width of one to-scale panel
    row = width * aspect + 0.3
    fig, axes = plt.subplots(len(ks), 1, figsize=(width, row * len(ks) + 0.5), squeeze=False)
    for ax, k in zip(axes[:, 0], ks):
        draw_array(ax, ds, k, idx)
        ax.set_title(f"t = {t[k]:.2f} tau_m   (largest bundle {ms[k]})", fontsize=8, loc="left", pad=2)
    N = int(ds.sizes["plate"])
    fig.suptitle(f"{_label(ds)}: plates {idx[0] % N}..{idx[-1] % N} drawn to scale (lengths / L)"
                 f"{_paper(ds, 'snapshots')}", fontsize=9)
    margins(fig, left=0.05, right=0.05, bottom=0.05, top=0.5, hspace=0.3)
    fig.savefig(out, dpi=110, **PNG)
    plt.close(fig)
    return out


def _early_window(ds) -> float:
    """End of the 'onset' panel: a few times the moment the largest bundle first peaks."""
    t = np.asarray(ds["t"].values)
    ms = np.asarray(ds["max_bundle_size"].values)
    k = int(np.argmax(ms >= ms.max()))
    return float(min(t[-1], max(10.0, 3.0 * t[k])))


def counts(ds, out: Path) -> Path:
    plt = lean()
    t = np.asarray(ds["t"].values)
    cnt = np.asarray(ds["bundle_count"].values)
    smax = int(np.max(ds["max_bundle_size"].values))
    t_early = _early_window(ds)
    panels = [(0.0, t_early, "onset"), (0.0, float(t[-1]), "whole run")] if t_early < 0.5 * t[-1] else \
        [(0.0, float(t[-1]), "whole run")]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.6), squeeze=False)
    cmap = plt.get_cmap("viridis")
    dt = np.asarray(ds["dry_time"].values, float) if "dry_time" in ds else np.array([np.nan])
    for ax, (a0, a1, label) in zip(axes[0], panels):
        for s in range(2, max(smax, 2) + 1):
            ax.step(t, cnt[:, s], where="post", color=cmap((s - 2) / max(1, smax - 2)) if smax > 2 else "C0",
                    label=f"{s} plates")
        if "eps" in ds and np.isfinite(dt).any():
            ax.axvspan(np.nanmin(dt), np.nanmax(dt), color="0.88", zorder=0, label="cells drying out")
        ax.set_xlim(a0, a1)
        if label == "whole run":
            _log_time(ax, ds)
            if ax.get_xscale() == "symlog":
                label = "whole run (time axis linear to the onset, log after)"
        ax.set_xlabel("t / tau_m")
        ax.set_ylabel("number of bundles")
        ax.set_title(label, fontsize=8)
    axes[0, -1].legend(fontsize=7, ncol=2, loc="center right")
    fig.suptitle(f"{_label(ds)}: bundle counts (tips closer than "
                 f"{1 - float(ds['bundle_gap_fraction'].values):.3g} D, or in contact)"
                 f"{_paper(ds, 'counts')}", fontsize=9)
    margins(fig, left=0.65, right=0.15, bottom=0.55, top=0.55, wspace=0.65)
    fig.savefig(out, dpi=110, **PNG)
    plt.close(fig)
    return out


def phi_std(ds, out: Path) -> Path:
    plt = lean()
    t = np.asarray(ds["t"].values)
    sd = np.asarray(ds["phi_std"].values)
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    ax.semilogy(t, np.maximum(sd, 1e-12))
    _log_time(ax, ds)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t / tau_m" + (" (linear to the onset, log after)" if ax.get_xscale() == "symlog" else ""))
    ax.set_ylabel("std of phi = theta - pi/2 (rad)")
    ax.set_title(f"{_label(ds)}: spread of the deflection angle{_paper(ds, 'phi_std')}", fontsize=9)
    ax.grid(alpha=0.3)
    plain_ticks(ax, "y")
    margins(fig, left=1.0, right=0.2, bottom=0.55, top=0.35)
    fig.savefig(out, dpi=110, **PNG)
    plt.close(fig)
    return out


def hierarchy(ds, out: Path) -> Path:
    plt = lean()
    from matplotlib.colors import BoundaryNorm, ListedColormap

    t = np.asarray(ds["t"].values)
    bs = np.asarray(ds["bundle_size"].values)
    smax = max(int(bs.max()), 2)
    colors = ["#f0f0f0"] + [plt.get_cmap("tab10")(i % 10) for i in range(smax - 1)]
    cmap = ListedColormap(colors[:smax])
    norm = BoundaryNorm(np.arange(0.5, smax + 1.5), cmap.N)
    N = bs.shape[1]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    margins(fig, left=0.7, right=0.1, bottom=0.55, top=0.35)
    te = np.concatenate([t, [t[-1] + (t[-1] - t[-2] if t.size > 1 else 1.0)]])
    im = ax.pcolormesh(np.arange(N + 1) - 0.5, te, bs, cmap=cmap, norm=norm, shading="flat")
    lin = _early_window(ds)
    if t[-1] > 3 * lin:  # onset and long tail both visible: linear up to the onset window, log after
        ax.set_yscale("symlog", linthresh=lin, linscale=1.0)
        plain_ticks(ax, "y")
    ax.set_ylim(t[0], te[-1])
    cb = fig.colorbar(im, ax=ax, ticks=np.arange(1, smax + 1))
    cb.set_label("size of the plate's bundle")
    ax.set_xlabel("plate index")
    ax.set_ylabel("t / tau_m")
    ax.set_title(f"{_label(ds)}: hierarchy of bundles{_paper(ds, 'hierarchy')}", fontsize=9)
    fig.savefig(out, dpi=110, **PNG)
    plt.close(fig)
    return out


def movie(ds, out: Path, n_frames: int = 120, fps: float = 12.0, per_row: int = 25) -> Path:
    """The movie of a drying run: every plate, in rows of ``per_row``, non-uniform in time
    (:func:`movie_indices`), dimensionless time on screen; an MP4 where ffmpeg is installed,
    else a GIF (``out``'s suffix is replaced).  See :mod:`pipeline.figures.movie`."""
    from pipeline.figures import movie as mv

    frames = mv.render_frames(ds, movie_indices(ds, n_frames), per_row=per_row)
    return mv.write_movie(Path(out).with_suffix(""), frames, fps)


def write_gif(out: Path, frames, fps: float, colors: int = 64) -> Path:
    """Looping GIF of RGB ``frames`` (:func:`pipeline.figures.movie.write_gif`)."""
    from pipeline.figures.movie import write_gif as _write

    return _write(out, frames, fps, colors)


def static_figures(ds, outdir) -> list[Path]:
    """The four PNGs of :func:`scene_figures` (snapshots, counts, phi_std, hierarchy)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    name = _name(ds)
    return [snapshots(ds, outdir / f"{name}_snapshots.png"), counts(ds, outdir / f"{name}_counts.png"),
            phi_std(ds, outdir / f"{name}_phi_std.png"), hierarchy(ds, outdir / f"{name}_hierarchy.png")]


def static_figures_of(ds, outdir: str) -> list[str]:
    """:func:`static_figures` as the figure helper's job: ``ds`` (pickled to it: the dataset
    this process read from the archive) or the path of an archive, which it then reads."""
    if isinstance(ds, (str, Path)):
        from pipeline.archive import open_archive

        ds, _ = open_archive(ds)
    return [str(p) for p in static_figures(ds, outdir)]


def scene_figures(ds, outdir) -> list[Path]:
    """Scene.figures for controlled, drying and drying_random.

    Speed: when the run has a figure helper (:mod:`pipeline.figures.parallel`, a second
    process that imported matplotlib while this one simulated), the helper draws the four
    PNGs of ``ds`` (pickled to it: the dataset the runner read from the archive) while this
    process draws the movie; if the helper fails, they are drawn here.  The files are the
    same either way.
    """
    import logging

    from pipeline.figures import parallel

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    name = _name(ds)
    helper = parallel.current()
    offloaded = False
    if helper is not None:
        try:
            helper.submit(__name__, "static_figures_of", ds, str(outdir))
            offloaded = True
        except parallel.HelperFailed:
            pass
    moviepath = movie(ds, outdir / f"{name}_movie.gif") if "eps" in ds else None
    paths = None
    if offloaded:
        try:
            paths = [Path(p) for p in helper.result()]
        except parallel.HelperFailed as err:
            logging.getLogger("pipeline").warning("figures: the helper process failed (%s); drawing them here", err)
    if paths is None:
        paths = static_figures(ds, outdir)
    return paths + ([moviepath] if moviepath is not None else [])


def analysis_figures(ds, outdir) -> list[Path]:
    """Figures of the bundles stage archive (no meniscus geometry there)."""
    outdir = Path(outdir)
    name = str(ds.attrs.get("source_scene", "bundles"))
    ds = ds.copy()
    ds.attrs["scene"] = name
    paths = [counts(ds, outdir / f"{name}_bundles_counts.png"), phi_std(ds, outdir / f"{name}_bundles_phi_std.png"),
             hierarchy(ds, outdir / f"{name}_bundles_hierarchy.png")]
    if "front_dimer_right" in ds:
        plt = lean()
        t = np.asarray(ds["t"].values)
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for nm, c in (("dimer", "C0"), ("quadrimer", "C3")):
            for side, ls in (("right", "-"), ("left", "--")):
                v = float(ds[f"front_{nm}_speed_{side}"].values)
                ax.plot(t, ds[f"front_{nm}_{side}"].values, color=c, ls=ls,
                        label=f"{nm} front, {side} ({v:.3g} plates/tau_m)")
        reach = [t[int(np.nanargmax(ds[f"front_{nm}_{sd}"].values))] for nm in ("dimer", "quadrimer")
                 for sd in ("right", "left") if np.isfinite(ds[f"front_{nm}_{sd}"].values).any()]
        if reach:
            ax.set_xlim(0, min(t[-1], 1.5 * max(reach) + 1))
        ax.set_xlabel("t / tau_m")
        ax.set_ylabel("distance from the defect (plates)")
        ax.legend(fontsize=7)
        ax.set_title(f"{name}: coalescence fronts", fontsize=9)
        margins(fig)
        p = outdir / f"{name}_bundles_fronts.png"
        fig.savefig(p, dpi=110, **PNG)
        plt.close(fig)
        paths.append(p)
    return paths
