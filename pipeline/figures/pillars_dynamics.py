"""Figures of the pillar-dynamics scenes (pillars_2x2, pillars, pillars_10x16): Figs 6c-g, 7, Movies 5-6.

* ``<scene>_frames.png``: snapshots like Fig. 6d-g: grey scale S/D, tips as white discs, bases
  as open black circles, dashed base-to-tip projections;
* ``<scene>_clusters.png``: V/V_flat, cluster-size counts and largest cluster against time,
  and the mean time at which each ring (rows from the wall) joins clusters (the front);
* ``<scene>_final.png``: the final state (Fig. 7) with cluster members coloured, rhombus/square;
* ``<scene>_movie.gif``: every archived step, S from the latest snapshot (Movies 5-6).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.figures import pyplot


def _name(ds) -> str:
    return str(ds.attrs.get("scene", "")) or f"pillars_{int(ds.attrs.get('nx', 0))}x{int(ds.attrs.get('ny', 0))}"


def _draw(ax, ds, k: int, snap: int | None, vmin, vmax, colour_clusters=False):
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle

    x = np.asarray(ds["x"].values)
    y = np.asarray(ds["y"].values)
    rho = float(ds["rho"])
    b = np.asarray(ds["base_position"].values)
    X = np.asarray(ds["X"].values)[k]
    c = b + X
    im = None
    if snap is not None:
        S = np.asarray(ds["S"].values)[snap]
        # grid points inside a tip (NaN) take the tip height, the highest value (white), so
        # that the coarse grid shows no square halo around the tip discs drawn on top
        S = np.where(np.isnan(S), np.nanmax(S), S)
        im = ax.imshow(S, origin="lower", extent=(x[0], x[-1], y[0], y[-1]), cmap="gray", vmin=vmin, vmax=vmax,
                       interpolation="bilinear")
    ax.add_collection(LineCollection(np.stack([b, c], axis=1), colors="k", linestyles="dashed", linewidths=0.6))
    if colour_clusters:
        ids = np.asarray(ds["cluster_id"].values)[k]
        cmap = pyplot().get_cmap("tab20")
        fc = [cmap((int(i) * 7) % 20) if i >= 0 else (1, 1, 1, 1) for i in ids]
    else:
        fc = "white"
    ax.add_collection(PatchCollection([Circle(p, rho) for p in c], facecolor=fc, edgecolor="k", linewidth=0.4))
    ax.add_collection(PatchCollection([Circle(p, rho) for p in b], facecolor="none", edgecolor="k", linewidth=0.6))
    ax.set_xlim(0, float(ds.attrs.get("nx", x[-1])))
    ax.set_ylim(0, float(ds.attrs.get("ny", y[-1])))
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return im


def _range(ds):
    S = np.asarray(ds["S"].values)
    return float(np.nanmin(S)), float(np.nanmax(S))


def frames(ds, out: Path, n: int = 4) -> Path:
    plt = pyplot()
    ns = ds.sizes["snapshot"]
    pick = np.unique(np.round(np.linspace(0, ns - 1, min(n, ns))).astype(int))
    steps = np.asarray(ds["snapshot_step"].values)
    st = np.asarray(ds["snapshot_tau"].values)
    V = np.asarray(ds["V_over_Vflat"].values)
    vmin, vmax = _range(ds)
    nx, ny = float(ds.attrs.get("nx", 1)), float(ds.attrs.get("ny", 1))
    w = 3.2
    fig, axs = plt.subplots(1, len(pick), figsize=(w * len(pick), w * ny / nx + 0.6), dpi=110, squeeze=False)
    im = None
    for ax, s in zip(axs[0], pick):
        im = _draw(ax, ds, int(steps[s]), int(s), vmin, vmax)
        ax.set_title(f"tau = {st[s]:.1f}, V/Vflat = {V[steps[s]]:.3f}", fontsize=8)
    fig.colorbar(im, ax=axs[0].tolist(), shrink=0.8, label="S / D")
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def clusters(ds, out: Path) -> Path:
    plt = pyplot()
    t = np.asarray(ds["tau"].values)
    counts = np.asarray(ds["cluster_counts"].values)
    sizes = np.asarray(ds["cluster_size"].values)
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.4), dpi=110)
    ax = axs[0]
    ax.plot(t, ds["V_over_Vflat"].values, "k-")
    ax.set_xlabel("t / tau_m")
    ax.set_ylabel("V / V_flat")
    ax2 = ax.twinx()
    ax2.plot(t, ds["largest_cluster"].values, "r-")
    ax2.set_ylabel("largest cluster", color="r")
    ax = axs[1]
    for j in range(counts.shape[1]):
        if counts[:, j].any():
            ax.step(t, counts[:, j], where="post", label=f"size {sizes[j]}" if j else "single")
    ax.set_xlabel("t / tau_m")
    ax.set_ylabel("number of clusters")
    ax.legend(fontsize=7)
    ax = axs[2]
    rj = np.asarray(ds["ring_join_time"].values)
    ax.plot(np.asarray(ds["ring_index"].values), rj, "o-")
    ax.set_xlabel("ring (rows from the nearest wall)")
    ax.set_ylabel("mean join time / tau_m")
    fig.suptitle(f"{_name(ds)}: stop {ds.attrs.get('stop_reason', '')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def wall_distance(ds) -> np.ndarray:
    """Distance of every base from the nearest wall, in rows (0: the row next to a wall)."""
    b = np.asarray(ds["base_position"].values)
    nx, ny = float(ds.attrs.get("nx", 1)), float(ds.attrs.get("ny", 1))
    return np.min(np.column_stack([b[:, 0], nx - b[:, 0], b[:, 1], ny - b[:, 1]]), axis=1) - 0.5


def front(ds, out: Path) -> Path:
    """The coalescence front: the time each pillar joins a cluster for good against its
    distance from the nearest wall (every pillar a dot, the ring means a line), and the
    number of clustered pillars of each ring against time."""
    plt = pyplot()
    tj = np.asarray(ds["join_time"].values)
    d = wall_distance(ds)
    t = np.asarray(ds["tau"].values)
    ids = np.asarray(ds["cluster_id"].values)
    rings = np.unique(np.round(d).astype(int))
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.4), dpi=110)
    ax = axs[0]
    rng = np.random.default_rng(0)
    ok = np.isfinite(tj)
    ax.plot(d[ok] + 0.08 * rng.uniform(-1, 1, ok.sum()), tj[ok], "k.", ms=3, alpha=0.6, label="pillar")
    mean = [np.nanmean(tj[np.round(d) == r]) if np.any(ok & (np.round(d) == r)) else np.nan for r in rings]
    ax.plot(rings, mean, "ro-", label="ring mean")
    ax.set_xlabel("distance of the base from the nearest wall (rows)")
    ax.set_ylabel("join time / tau_m")
    ax.legend(fontsize=7)
    ax = axs[1]
    for r in rings:
        sel = np.round(d) == r
        ax.plot(t, (ids[:, sel] >= 0).mean(axis=1), label=f"ring {r} ({sel.sum()} pillars)")
    ax.set_xlabel("t / tau_m")
    ax.set_ylabel("fraction of the ring in clusters")
    ax.legend(fontsize=7)
    fig.suptitle(f"{_name(ds)} {int(ds.attrs.get('nx', 0))}x{int(ds.attrs.get('ny', 0))}: coalescence front", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def final(ds, out: Path) -> Path:
    plt = pyplot()
    nx, ny = float(ds.attrs.get("nx", 1)), float(ds.attrs.get("ny", 1))
    fig, ax = plt.subplots(figsize=(5, 5 * ny / nx + 0.5), dpi=110)
    vmin, vmax = _range(ds)
    _draw(ax, ds, ds.sizes["tau"] - 1, ds.sizes["snapshot"] - 1, vmin, vmax, colour_clusters=True)
    ax.set_title(f"{_name(ds)} final: {int(ds['n_fourfold'])} fourfold ({int(ds['n_rhombus'])} rhombi, "
                 f"{int(ds['n_square'])} squares), V/Vflat = {float(ds['V_over_Vflat'][-1]):.3f}", fontsize=8)
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def movie(ds, out: Path, max_frames: int = 150, fps: float = 10.0) -> Path:
    from pipeline.figures.lamellae import write_gif

    plt = pyplot()
    T = ds.sizes["tau"]
    ks = np.unique(np.round(np.linspace(0, T - 1, min(T, max_frames))).astype(int))
    steps = np.asarray(ds["snapshot_step"].values)
    t = np.asarray(ds["tau"].values)
    V = np.asarray(ds["V_over_Vflat"].values)
    vmin, vmax = _range(ds)
    nx, ny = float(ds.attrs.get("nx", 1)), float(ds.attrs.get("ny", 1))
    fig, ax = plt.subplots(figsize=(4.5, 4.5 * ny / nx + 0.4), dpi=80)
    out_frames = []
    for k in ks:
        ax.clear()
        snap = int(np.searchsorted(steps, k, side="right") - 1)
        _draw(ax, ds, int(k), max(snap, 0), vmin, vmax)
        ax.set_title(f"t = {t[k]:6.2f} tau_m  V/Vflat = {V[k]:.3f}", fontsize=8)
        fig.canvas.draw()
        out_frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    return write_gif(out, out_frames, fps)


def dynamics_figures(ds, outdir) -> list[Path]:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    name = _name(ds)
    return [frames(ds, outdir / f"{name}_frames.png"), clusters(ds, outdir / f"{name}_clusters.png"),
            front(ds, outdir / f"{name}_front.png"), final(ds, outdir / f"{name}_final.png"),
            movie(ds, outdir / f"{name}_movie.gif")]


# ----------------------------------------------------------------------------------------------
# generated report table (docs/pillars-dynamics.md)
# ----------------------------------------------------------------------------------------------
def _history_note(ds) -> str:
    """Cluster-size counts against time (only where they change) and where coalescence starts."""
    t = np.asarray(ds["tau"].values)
    V = np.asarray(ds["V_over_Vflat"].values)
    counts = np.asarray(ds["cluster_counts"].values)
    sizes = np.asarray(ds["cluster_size"].values)
    ids = np.asarray(ds["cluster_id"].values)
    ring = np.asarray(ds["ring"].values)
    parts, prev = [], None
    for k in range(len(t)):
        key = tuple(counts[k])
        if key != prev:
            cs = ", ".join(f"{sz}: {c}" for sz, c in zip(sizes, counts[k]) if c)
            parts.append(f"t {t[k]:.1f} (V {V[k]:.3f}) {{{cs}}}")
            prev = key
    if len(parts) > 14:
        parts = parts[:7] + ["..."] + parts[-6:]
    first = np.nonzero(np.any(ids >= 0, axis=1))[0]
    if first.size:
        k = first[0]
        rings = sorted(set(int(r) for r in ring[ids[k] >= 0]))
        start = f"first cluster at t {t[k]:.1f}, members in ring(s) {rings} (0: next to a wall)"
    else:
        start = "no cluster formed"
    return f"- cluster-size counts (size: count) vs time: {'; '.join(parts)}; {start}"


def _step_stats(ds, prov) -> dict:
    """Accepted steps, interface solves per accepted step (with the retries' solves), CPU."""
    steps = int(ds["accepted_steps"]) if "accepted_steps" in ds else int(ds.sizes["tau"]) - 1
    ex = prov.extra if prov is not None else {}
    cpu = ex.get("dynamics_cpu_s")
    if "interface_solves" in ds:
        solves = int(ds["interface_solves"]) + int(ds["interface_retry_solves"]) + (
            int(ds["interface_transport_solves"]) if "interface_transport_solves" in ds else 0)
        steep = (f"; {int(ds['interface_rescued_steep_layers'])} rescued on steep tip layers"
                 if "interface_rescued_steep_layers" in ds else "")
        spp = (f"{solves / max(steps, 1):.2f} ({int(ds['interface_retries'])} retries, "
               f"{int(ds['interface_retry_solves'])} solves{steep})")
    else:
        solves = int(ds["evaluations"])
        spp = f"{solves / max(steps, 1):.2f} (not recorded)"
    return {"steps": steps, "solves": solves, "spp": spp, "cpu": cpu,
            "cpu_txt": "not recorded" if cpu is None else f"{float(cpu):.0f}"}


def cost_rows(paths, targets=((14, 14), (10, 16)), steps_target=None) -> str:
    """Cost per accepted step against the number of pillars (CPU time: robust under load),
    a power law fitted through the runs, and its extrapolation to the paper's arrays."""
    from pipeline.archive import open_archive

    rows = []
    for p in paths:
        ds, prov = open_archive(p)
        st = _step_stats(ds, prov)
        if st["cpu"] is None or st["steps"] < 1:
            continue
        ex = prov.extra if prov is not None else {}
        n = int(ds.attrs["nx"]) * int(ds.attrs["ny"])
        rows.append(dict(n=n, shape=f"{int(ds.attrs['nx'])}x{int(ds.attrs['ny'])}", steps=st["steps"],
                         cpu=float(st["cpu"]), wall=float(ex.get("dynamics_wall_s", float("nan"))),
                         solves=st["solves"], t_end=float(ds["tau"].values[-1]), stop=str(ds.attrs.get("stop_reason")),
                         load=ex.get("load_average_start"), mesh=float(ds["mesh_size"])))
    if not rows:
        return "(no archive with recorded CPU time)"
    rows.sort(key=lambda r: r["n"])
    head = ("| pillars | N | mesh (D) | stop | t_end (tau_m) | accepted steps | interface solves | CPU per step (s) | "
            "CPU per solve (s) | CPU per solve per pillar (ms) | wall (s) | load at start |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(f"| {r['shape']} | {r['n']} | {r['mesh']:g} | {r['stop']} | {r['t_end']:.1f} | {r['steps']} | "
                     f"{r['solves']} | {r['cpu'] / r['steps']:.2f} | {r['cpu'] / r['solves']:.3f} | "
                     f"{1e3 * r['cpu'] / r['solves'] / r['n']:.1f} | {r['wall']:.0f} | "
                     + (f"{r['load'][0]:.1f} |" if r["load"] else "n/a |"))
    ns = np.array([r["n"] for r in rows], float)
    per_solve = np.array([r["cpu"] / r["solves"] for r in rows])
    out = lines + [""]
    if np.unique(ns).size >= 2:
        a, b = np.polyfit(np.log(ns), np.log(per_solve), 1)
        steps_big = max(r["steps"] for r in rows)
        solves_per_step = float(np.median([r["solves"] / r["steps"] for r in rows]))
        out.append(f"CPU per interface solve ~ N^{a:.2f} over N = {int(ns.min())}..{int(ns.max())} (least squares in log-log); "
                   f"median {solves_per_step:.2f} solves per accepted step.")
        for nx, ny in targets:
            N = nx * ny
            c_solve = float(np.exp(b) * N ** a)
            c_step = c_solve * solves_per_step
            run = c_step * steps_big
            out.append(f"- {nx}x{ny} (N = {N}): extrapolated {c_solve:.1f} s CPU per solve, {c_step:.1f} s per step; "
                       f"with {steps_big} accepted steps (the most any run above took) {run / 60:.0f} min CPU on one core (an "
                       f"extrapolation; measured runs of that size, if any, are the rows above); "
                       + "; ".join(f"the {lab} target " + (f"needs {run / lim:.1f}x less" if run > lim else
                                                             f"holds with {lim / run:.1f}x to spare")
                                   for lab, lim in (("10-minute", 600.0), ("2-minute", 120.0))) + ".")
    return "\n".join(out)


def _contact_mode(prov) -> str:
    """How near-contact was treated (exp.contact; archives before it: the repulsion)."""
    ex = prov.extra if prov is not None else {}
    return str((ex.get("dynamics_settings") or {}).get("contact", "repulsion"))


def _rejections(ds) -> str:
    """Rejected attempts by cause (archives before the split: the total only)."""
    keys = ("rejected_error", "rejected_too_close", "rejected_no_surface")
    if all(k in ds for k in keys):
        return " / ".join(str(int(ds[k])) for k in keys)
    return f"{int(ds['rejected_steps'])} (not split)" if "rejected_steps" in ds else "n/a"


def doc_rows(paths) -> str:
    """Markdown table of the pillar-dynamics archives ``paths`` (one row each), and the front."""
    from pipeline.archive import open_archive

    head = ("| scene | pillars | volume path | V/V_flat at the end | stop | t_end (tau_m) | fourfold | rhombi | "
            "squares (irregular) | cluster sizes at the end (size: count) | tip gap in clusters (D): min / mean | "
            "first cluster forms at V/V_flat | ring join times (tau_m, boundary first) | stepping | evaluations | "
            "accepted steps | rejected: error / too close / no surface | interface solves per step (retries) | wall (s) | "
            "CPU (s) | load average (start, end) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    notes = []
    tot = {"fourfold": 0, "rhombus": 0, "square": 0, "irregular": 0}
    for p in paths:
        ds, prov = open_archive(p)
        counts = np.asarray(ds["cluster_counts"].values)[-1]
        sizes = np.asarray(ds["cluster_size"].values)
        cs = ", ".join(f"{s}: {c}" for s, c in zip(sizes, counts) if c)
        gap = np.asarray(ds["cluster_gap"].values)[-1]
        gtxt = f"{np.nanmin(gap):.4f} / {np.nanmean(gap):.4f}" if np.any(np.isfinite(gap)) else "n/a"
        largest = np.asarray(ds["largest_cluster"].values)
        first = np.nonzero(largest >= 2)[0]
        vfirst = f"{float(ds['V_over_Vflat'].values[first[0]]):.4f}" if first.size else "none"
        rj = np.asarray(ds["ring_join_time"].values)
        rjt = ", ".join("-" if not np.isfinite(x) else f"{x:.1f}" for x in rj)
        ex = prov.extra if prov is not None else {}
        wall = ex.get("dynamics_wall_s") or ex.get("wall_time_s") or float("nan")
        l0, l1 = ex.get("load_average_start"), ex.get("load_average_end")
        ltxt = f"{l0[0]:.1f}, {l1[0]:.1f}" if l0 and l1 else "not recorded"
        method = str(ds["time_stepping"].values) if "time_stepping" in ds else "bs3"
        method += ", " + _contact_mode(prov)
        if "mesh_refinements" in ds and int(ds["mesh_refinements"]) > 0:
            method += f", mesh refined {int(ds['mesh_refinements'])}x (to {float(ds['final_mesh_size']):.3g} D)"
        st = _step_stats(ds, prov)
        # shapes recomputed from the final state with the current classifier
        from elastocap.pillars.clusters import fourfold_shapes
        from elastocap.pillars.mesh import PillarArray

        arr = PillarArray(int(ds.attrs["nx"]), int(ds.attrs["ny"]), float(ds["rho"]), float(ds["ell"]))
        shapes = fourfold_shapes(arr, np.asarray(ds["X"].values)[-1], np.asarray(ds["cluster_id"].values)[-1])
        n_rh = sum(x["shape"] == "rhombus" for x in shapes)
        n_sq = sum(x["shape"] == "square" for x in shapes)
        n_ir = sum(x["shape"] == "irregular" for x in shapes)
        for k, v in (("fourfold", len(shapes)), ("rhombus", n_rh), ("square", n_sq), ("irregular", n_ir)):
            tot[k] += v
        lines.append(
            f"| {prov.scene if prov else ''} | {int(ds.attrs.get('nx'))}x{int(ds.attrs.get('ny'))} | "
            f"{ds.attrs.get('volume_path')} | {float(ds['V_over_Vflat'].values[-1]):.4f} | {ds.attrs.get('stop_reason')} | "
            f"{float(ds['tau'].values[-1]):.1f} | {len(shapes)} | {n_rh} | {n_sq} ({n_ir} irregular) | "
            f"{cs} | {gtxt} | {vfirst} | {rjt} | {method} | {int(ds['evaluations'])} | {st['steps']} | "
            f"{_rejections(ds)} | {st['spp']} | "
            f"{float(wall):.0f} | {st['cpu_txt']} | {ltxt} |")
        notes.append(_history_note(ds))
        notes.append(f"- `{prov.scene if prov else p}`: {ds.attrs.get('stop_message')} "
                     f"(mesh {float(ds['mesh_size']):g} D, atol {float(ds['atol']):g} D; git {prov.git_commit if prov else '?'}"
                     f", {prov.start_time if prov else ''}, overrides {prov.overrides if prov else []})")
    summary = (f"Over these {len(paths)} runs: {tot['fourfold']} fourfold clusters at the end, {tot['rhombus']} rhombi, "
               f"{tot['square']} squares, {tot['irregular']} irregular (classified from the archived final tips).")
    return "\n".join(lines + ["", summary, ""] + notes)


def _array_of(ds):
    from elastocap.pillars.mesh import PillarArray

    return PillarArray(int(ds.attrs["nx"]), int(ds.attrs["ny"]), float(ds["rho"]), float(ds["ell"]))


def analysis_rows(paths, square_tol=None) -> str:
    """Cluster analysis of pillar-dynamics archives, recomputed from the archived tips and
    cluster ids with the current rules of :mod:`elastocap.pillars.clusters`: every fourfold
    cluster at the end (members' ring, diagonals, diagonal and side ratios, shape), the arrested
    clusters (size, smallest ring, tip gaps), and the front (per ring the earliest and median
    time at which its pillars first join a cluster; boundary first or not)."""
    from elastocap.pillars.clusters import ClusterSettings, arrested_clusters, fourfold_shapes, front_by_ring
    from pipeline.archive import open_archive

    cs = ClusterSettings() if square_tol is None else ClusterSettings(square_tol=float(square_tol))
    four = ["| run | pillars | stop | members | smallest ring (0: wall) | d1, d2 (D) | smallest angle (deg) | "
            "side spread r_s | sides (D): min, max | former ratios q_d, q_s | shape |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    arrested = ["| run | pillars | stop | t_end (tau_m) | cluster size | clusters | of them away from the walls "
                "(ring >= 1) | tip gap to nearest member (D): min / mean | lone pillars |",
                "|---|---|---|---|---|---|---|---|---|"]
    fronts = ["| run | pillars | ring (0: wall) | pillars in ring | ever in a cluster | earliest first join (tau_m) | "
              "median first join (tau_m) | boundary first |", "|---|---|---|---|---|---|---|---|"]
    tot = {"square": 0, "rhombus": 0, "irregular": 0, "interior": 0}
    for run_k, p in enumerate(paths, 1):
        ds, prov = open_archive(p)
        arr = _array_of(ds)
        shape = f"{arr.nx}x{arr.ny}"
        stop = str(ds.attrs.get("stop_reason"))
        t = np.asarray(ds["tau"].values)
        X = np.asarray(ds["X"].values)
        ids = np.asarray(ds["cluster_id"].values)
        for f in fourfold_shapes(arr, X[-1], ids[-1], cs):
            tot[f["shape"]] += 1
            tot["interior"] += int(f["ring"] >= 1)
            four.append(f"| {run_k} | {shape} | {stop} | {', '.join(str(m) for m in f['members'])} | {f['ring']} | "
                        f"{f['diagonals'][0]:.3f}, {f['diagonals'][1]:.3f} | {f['angle']:.1f} | {f['side_spread']:.3f} | "
                        f"{f['sides'][0]:.3f}, {f['sides'][1]:.3f} | {f['mismatch']:.3f}, {f['side_mismatch']:.3f} | "
                        f"{f['shape']} |")
        cl = arrested_clusters(arr, X[-1], ids[-1])
        lone = int(np.sum(ids[-1] < 0))
        for size in sorted(set(c["size"] for c in cl)):
            sel = [c for c in cl if c["size"] == size]
            gmin = np.nanmin([c["gap_min"] for c in sel])
            gmean = np.nanmean([c["gap_mean"] for c in sel])
            arrested.append(f"| {run_k} | {shape} | {stop} | {t[-1]:.1f} | {size} | {len(sel)} | "
                            f"{sum(c['ring'] >= 1 for c in sel)} | {gmin:.4f} / {gmean:.4f} | {lone} |")
        if not cl:
            arrested.append(f"| {run_k} | {shape} | {stop} | {t[-1]:.1f} | - | 0 | 0 | n/a | {lone} |")
        fr = front_by_ring(arr, t, ids)
        bf = {True: "yes", False: "no", None: "undecided (fewer than two rings joined)"}[fr["boundary_first"]]
        for r in fr["ring"]:
            e, m = fr["earliest"][r], fr["median"][r]
            fronts.append(f"| {run_k} | {shape} | {r} | {fr['pillars'][r]} | {fr['joined'][r]} | "
                          f"{'-' if not np.isfinite(e) else f'{e:.1f}'} | {'-' if not np.isfinite(m) else f'{m:.1f}'} | "
                          f"{bf if r == 0 else ''} |")
    runs = [f"{k}: `{p}`" for k, p in enumerate(paths, 1)]
    total = (f"Fourfold clusters at the end over these {len(paths)} runs: {tot['rhombus']} rhombi, {tot['square']} "
             f"squares, {tot['irregular']} irregular; {tot['interior']} of them with no member next to a wall "
             f"(square_tol {cs.square_tol:g}).")
    return "\n".join(["Runs: " + "; ".join(runs) + ".", "", "Fourfold clusters at the end:", ""]
                     + (four if len(four) > 2 else ["(none)"]) + ["", total, "",
                     "Arrested clusters (final state) and how far short of contact their tips stopped:", ""]
                     + arrested + ["", "Where coalescence starts (first time each pillar belongs to a cluster, by ring):", ""]
                     + fronts)


def _override(prov, key: str, default: str) -> str:
    """The value of ``key=...`` among the run's overrides (``default`` when not overridden)."""
    for w in (prov.overrides if prov is not None else []):
        if str(w).split("=", 1)[0].lstrip("+") == key:
            return str(w).split("=", 1)[1]
    return default


def seeds_rows(paths) -> str:
    """Seeds and settings compared (issue 13: rhombus/square statistics, ros2 vs bs3, fast vs
    default): one row per archive (array, seed, preset, method, stop, CPU, the fourfold
    clusters' smallest angles and shapes), then the shape counts per array over all runs, then
    for every pair of runs of one array and seed that differ only in the method or the preset,
    whether their final cluster assignments (``cluster_id`` of every pillar) are the same."""
    from pipeline.archive import open_archive
    from elastocap.pillars.clusters import RHOMBUS_ANGLE, ClusterSettings, fourfold_shapes

    cs = ClusterSettings()
    rows, runs = [], []
    head = ["| run | pillars | seed | preset | method, contact | stop | t_end (tau_m) | accepted steps | CPU (s) | "
            "load (start, end) | fourfold: smallest angle (deg), side spread r_s, shape, (held at contact) | final clusters (size: count) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, p in enumerate(paths, 1):
        ds, prov = open_archive(p)
        arr = _array_of(ds)
        seed = _override(prov, "seed", "0")
        preset = _override(prov, "solver", "default")
        method = str(ds["time_stepping"].values) if "time_stepping" in ds else "bs3"
        contact = _contact_mode(prov)
        ids = np.asarray(ds["cluster_id"].values)[-1]
        X = np.asarray(ds["X"].values)[-1]
        g_c = 2.0 * arr.tip_radius * float(_override(prov, "exp.repulsion_range", "0.1"))
        shapes = fourfold_shapes(arr, X, ids, cs)
        st = _step_stats(ds, prov)
        ex = prov.extra if prov is not None else {}
        l0, l1 = ex.get("load_average_start"), ex.get("load_average_end")
        ltxt = f"{l0[0]:.1f}, {l1[0]:.1f}" if l0 and l1 else "not recorded"
        ff = "; ".join(f"{f['angle']:.1f}, {f['side_spread']:.2f}, {f['shape']}{' (contact)' if f['side_gap'] < 2 * g_c else ''}"
                       for f in shapes) or "none"
        counts = np.asarray(ds["cluster_counts"].values)[-1]
        sizes = np.asarray(ds["cluster_size"].values)
        csz = ", ".join(f"{sz}: {c}" for sz, c in zip(sizes, counts) if c)
        runs.append(dict(k=k, shape=f"{arr.nx}x{arr.ny}", seed=seed, preset=preset, method=method, contact=contact,
                         ids=ids, X=X, shapes=shapes, stop=str(ds.attrs.get("stop_reason")), cpu=st["cpu"],
                         g_c=g_c))
        rows.append(f"| {k} | {arr.nx}x{arr.ny} | {seed} | {preset} | {method}, {contact} | {ds.attrs.get('stop_reason')} | "
                    f"{float(ds['tau'].values[-1]):.1f} | {st['steps']} | {st['cpu_txt']} | {ltxt} | {ff} | {csz} |")
    # shape counts per array size
    tab = ["| pillars | runs (seeds) | fourfold clusters | rhombi | squares | irregular | held at contact: rhombi / squares / irregular | smallest angle over all (deg) |",
           "|---|---|---|---|---|---|---|---|"]
    for shape in sorted(set(r["shape"] for r in runs), key=lambda s: [int(x) for x in s.split("x")]):
        sel = [r for r in runs if r["shape"] == shape]
        fs = [(f, r["g_c"]) for r in sel for f in r["shapes"]]
        n = {c: sum(f["shape"] == c for f, _ in fs) for c in ("rhombus", "square", "irregular")}
        nc = {c: sum(f["shape"] == c and f["side_gap"] < 2 * g for f, g in fs) for c in ("rhombus", "square", "irregular")}
        amin = min((f["angle"] for f, _ in fs), default=float("nan"))
        tab.append(f"| {shape} | {len(sel)} ({len(set(r['seed'] for r in sel))}) | {len(fs)} | {n['rhombus']} | "
                   f"{n['square']} | {n['irregular']} | {nc['rhombus']} / {nc['square']} / {nc['irregular']} | {amin:.1f} |")
    # same array and seed, one setting changed
    cmp_ = ["| pillars | seed | runs compared | differ in | both steady | same final cluster assignment | "
            "largest final tip difference (D) | CPU (s) |", "|---|---|---|---|---|---|---|---|"]
    for i, a in enumerate(runs):
        for b in runs[i + 1:]:
            if a["shape"] != b["shape"] or a["seed"] != b["seed"] or a["contact"] != b["contact"]:
                continue
            diff = [k for k in ("method", "preset") if a[k] != b[k]]
            if len(diff) != 1:
                continue
            what = f"{diff[0]}: {a[diff[0]]} / {b[diff[0]]}"
            same = "yes" if np.array_equal(a["ids"], b["ids"]) else "no"
            dx = float(np.max(np.linalg.norm(a["X"] - b["X"], axis=1)))
            cpu = " / ".join("n/a" if r["cpu"] is None else f"{float(r['cpu']):.0f}" for r in (a, b))
            cmp_.append(f"| {a['shape']} | {a['seed']} | {a['k']}, {b['k']} | {what} | "
                        f"{'yes' if a['stop'] == b['stop'] == 'steady' else 'no'} | {same} | {dx:.3g} | {cpu} |")
    rule = (f"Shape rule (`elastocap/pillars/clusters.py`): four sides equal (their spread over their mean "
            f"below `square_tol` = {cs.square_tol:g}, else irregular), then a rhombus when the smallest interior "
            f"angle of the tip quadrilateral is below {RHOMBUS_ANGLE:g} deg, a square otherwise; "
            f"'held at contact': every side's edge-to-edge gap below twice the contact range.")
    return "\n".join(head + rows + ["", rule, "", "Shape counts over the runs above:", ""] + tab
                     + ["", "Runs of one array and seed that differ in one setting:", ""]
                     + (cmp_ if len(cmp_) > 2 else ["(none)"]))


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="tables of pillar-dynamics archives for docs/pillars-dynamics.md")
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--doc", default=None, help="splice into this file's 'pillars_dynamics_runs' block")
    ap.add_argument("--block", default="pillars_dynamics_runs", help="name of the generated block")
    ap.add_argument("--cost-block", default=None, help="also splice the cost-per-step table (cost_rows) of the "
                    "same archives into this block")
    ap.add_argument("--figures", default=None, help="render the first archive's figures into this directory "
                    "(frames.png, clusters.png, front.png, final.png, movie.gif; small, for the docs)")
    ap.add_argument("--analysis-block", default=None, help="also splice the cluster analysis (analysis_rows: "
                    "fourfold shapes, arrested clusters, front by ring) of the same archives into this block")
    ap.add_argument("--seeds-block", default=None, help="splice only the seeds / settings comparison "
                    "(seeds_rows) of these archives into this block")
    a = ap.parse_args(argv)
    if a.seeds_block:
        import sys

        text = seeds_rows(a.archives)
        print(text)
        if a.doc:
            sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
            from _splice import splice

            splice(a.doc, a.seeds_block, text)
        return 0
    if a.figures:
        from pipeline.archive import open_archive

        ds, _ = open_archive(a.archives[0])
        out = Path(a.figures)
        out.mkdir(parents=True, exist_ok=True)
        for f in (frames(ds, out / "frames.png"), clusters(ds, out / "clusters.png"), front(ds, out / "front.png"),
                  final(ds, out / "final.png"), movie(ds, out / "movie.gif", max_frames=60, fps=8.0)):
            print(f, f.stat().st_size)
    text = doc_rows(a.archives)
    print(text)
    if a.doc:
        import sys

        sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
        from _splice import splice

        splice(a.doc, a.block, text)
        if a.cost_block:
            cost = cost_rows(a.archives)
            print(cost)
            splice(a.doc, a.cost_block, cost)
        if a.analysis_block:
            ana = analysis_rows(a.archives)
            print(ana)
            splice(a.doc, a.analysis_block, ana)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
