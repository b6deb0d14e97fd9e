"""Existence range of the pinned surface on the fourfold cluster of a 2x2 block, under refinement
(issue 13 section 4; docs/errata/pillars-interface.md I4/I7).

The state of issue 13 section 4: every tip displaced (+-0.4175, +-0.4175) D towards the block
centre (the tips 10 % of a diameter apart, ``pipeline.scenes.pillars_interface.arrangement``),
heights from the elastica at the paper's B.  For every refinement factor f of ``--levels`` the
``default`` preset refined by f (:meth:`InterfaceSolverSettings.refined`) locates both limits
with :func:`elastocap.pillars.interface.existence_limit` (the physical criterion: the root of
the angle gap pi/2 - phi_max on one fixed mesh per level); the limit at zero mesh size is the
Richardson extrapolation of ``bench_interface.richardson``.

Usage: ``python benchmarks/existence_cluster.py --levels 1,1.5,2 [--doc docs/errata/pillars-interface.md]``.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

B = 0.08925  # EI/(L^2 sigma D), paper parameters (pipeline/params.py derives it)


def cluster_state():
    from elastocap.pillars.interface import PillarArray
    from elastocap.pillars.stability import elastic_forces_and_heights
    from pipeline.scenes.pillars_interface import arrangement

    a = PillarArray(2, 2)
    X = arrangement("fourfold_cluster", 2, 2, a.tip_radius, 0.1, 1.0)
    _, h = elastic_forces_and_heights(a, X, B)
    return a, X, h


def study(levels):
    import logging

    from bench_interface import existence_levels

    logging.getLogger("skfem").setLevel(logging.WARNING)
    a, X, h = cluster_state()
    rows = existence_levels(a, X, h, levels, describe=lambda r: (
        f"(lower: {r['lower']['reason']}, design {r['lower'].get('design_sine')}; upper: {r['upper']['reason']})"))
    return rows, (a, X, h)


def block(rows, state, levels_arg) -> str:
    from bench_interface import limit_label, richardson

    a, X, h = state
    lines = ["Existence range of the pinned surface, 2x2 block, **fourfold cluster** (every tip displaced "
             f"({abs(X[0, 0]):.4f}, {abs(X[0, 1]):.4f}) D towards the block centre, tips 10 % of a diameter apart; "
             f"heights h/D = {h[0]:.5f} from the elastica at B = {B}), `default` preset refined by f. Limit: the "
             "root of the angle gap g = pi/2 - phi_max, V(g) fitted (cubic) through the fixed-mesh states with "
             "arccos(design) <= g <= 0.2; the fixed mesh is built at the tips with ring layers designed for the "
             "contact sine `design` (the fallback of phase 2 for clustered tips: `FALLBACK_DESIGNS`); its error: "
             "cubic vs quadratic fit.", "",
             "| f | design sine | dofs (fixed mesh) | lower V/V_flat | its error | last solved | tip | pull fraction "
             "there | upper V/V_flat | its error | CPU (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for f, lo, hi, c in rows:
        lines.append(f"| {f:g} | {lo.get('design_sine', float('nan')):g} | {lo['fit']['dofs']} | "
                     f"{lo['volume_fraction']:.6f} | {lo['extrapolation_error']:.1e} | {lo['last_admissible']:.6f} | "
                     f"{lo['tip']} | {lo['pull_fraction']:.3f} | {hi['volume_fraction']:.6f} | "
                     f"{hi['extrapolation_error']:.1e} | {c:.0f} |")
    for side in ("lower", "upper"):
        k = 1 if side == "lower" else 2
        if any(r[k]["reason"] != "vertical" for r in rows):
            lines += ["", f"{side.capitalize()} limit: not located on every level (reasons "
                      f"{', '.join(r[k]['reason'] for r in rows)}); no extrapolation."]
            continue
        ext = richardson([r[0] for r in rows], [r[k]["volume_fraction"] for r in rows],
                         fit_error=rows[-1][k]["extrapolation_error"])
        if ext is None:
            continue
        q, qp = ext.get("order", float("nan")), ext.get("order_previous")
        if np.isfinite(q) and (q < 0.5 or (qp is not None and abs(q - qp) > 0.5 * max(q, qp))):
            lines += ["", f"{side.capitalize()} limit: **no converged value.** Richardson from the three finest "
                      f"levels gives {ext['value']:.5f} +- {ext['error']:.1e} at the observed order {q:.2f}, but the "
                      f"three before give the order {qp if qp is not None else float('nan'):.2f}: the asymptotic "
                      "range is not shown, so this is an estimate, not a converged value."]
        else:
            lines += ["", f"{side.capitalize()} limit {limit_label(ext)}: "
                      f"**{ext['value']:.5f} +- {ext['error']:.1e}** ({ext['how']})."]
    f = np.array([r[0] for r in rows], float)
    lo = np.array([r[1]["volume_fraction"] for r in rows])
    if len(rows) >= 2:
        d = np.diff(lo)
        lines += ["", "Level-to-level changes of the lower limit: " + ", ".join(
            f"f = {f[i]:g} -> {f[i + 1]:g}: {d[i]:+.1e}" for i in range(d.size)) + "."]
    if len(rows) >= 3:
        # a least-squares line in the mesh size h ~ 1/f through the finer levels (first order)
        c = np.polyfit(1.0 / f[1:], lo[1:], 1)
        lines += ["", f"First-order fit V = V0 + c/f through the levels f >= {f[1]:g}: V0 = {c[1]:.5f}, "
                  f"c = {c[0]:+.2e} (the finest level's distance to V0: {abs(lo[-1] - c[1]):.1e}). "
                  "The Richardson estimate counts only where the observed orders from the coarser and finer triples agree."]
    for vp, fig in ((0.85, "Fig. 6b-c"), (0.88, "Fig. 7b"), (0.90, "Figs. 6d-g, 7a")):
        inside = [f"{r[0]:g}" for r in rows if r[1]["volume_fraction"] < vp]
        margin = min(vp - r[1]["volume_fraction"] for r in rows)
        lines += ["", f"The paper's V/V_flat = {vp:g} ({fig}) lies above the lower limit on the levels f = "
                  f"{', '.join(inside) if inside else 'none'} of {len(rows)}; smallest margin {margin:+.1e}."]
    load = os.getloadavg()
    lines += ["", f"Load average (1 min) {load[0]:.1f}. Measured by `python benchmarks/existence_cluster.py "
              f"--levels {levels_arg} --doc docs/errata/pillars-interface.md` (levels stored in "
              "benchmarks/results/existence_cluster.json; `--merge` adds levels)."]
    return "\n".join(lines) + "\n"


RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "existence_cluster.json")


def _save(rows):
    import json

    keep = ("volume_fraction", "extrapolation_error", "last_admissible", "tip", "pull_fraction", "reason",
            "design_sine")
    out = [{"f": f, "cpu": c, "lower": {k: lo.get(k) for k in keep} | {"fit": {"dofs": lo["fit"]["dofs"]}},
            "upper": {k: hi.get(k) for k in keep} | {"fit": {"dofs": hi["fit"]["dofs"]}}} for f, lo, hi, c in rows]
    with open(RESULTS, "w") as fh:
        json.dump(out, fh, indent=1)


def _restore():
    import json

    with open(RESULTS) as fh:
        return [(r["f"], r["lower"], r["upper"], r["cpu"]) for r in json.load(fh)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="1,1.5,2", help="refinement factors of the default preset")
    ap.add_argument("--merge", action="store_true",
                    help=f"add these levels to the stored ones ({RESULTS}) instead of replacing them")
    ap.add_argument("--doc", default=None, help="splice the block existence_fourfold into this markdown file")
    a = ap.parse_args(argv)
    try:
        levels = [float(x) for x in a.levels.split(",")] if a.levels else []
    except ValueError:
        print(f"existence_cluster: --levels: expected comma-separated numbers, got {a.levels!r}", file=sys.stderr)
        return 2
    rows, state = study(levels) if levels else ([], cluster_state())
    if a.merge and os.path.exists(RESULTS):
        old = {r[0]: r for r in _restore()}
        old.update({r[0]: r for r in rows})
        rows = [old[f] for f in sorted(old)]
    _save(rows)
    text = block(rows, state, ",".join(f"{r[0]:g}" for r in rows))
    print(text)
    if a.doc:
        from _splice import splice

        splice(a.doc, "existence_fourfold", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
