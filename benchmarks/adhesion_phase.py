"""The adhesion phase diagram (#16 section 2), generated into docs/adhesion.md from a sweep's archives.

    python -m pipeline sweep +exp=drying_adhesion exp.n_plates=20 exp.defect_cell=18 exp.display_plates=20 \\
        "material.adhesion=0 J/m**2,0.001 J/m**2,0.003 J/m**2,0.01 J/m**2,0.043 J/m**2" \\
        exp.V_over_d=0.85,0.92 dask.n_workers=0 --id adh20
    python benchmarks/adhesion_phase.py --doc docs/adhesion.md --png docs/img/adhesion_phase.png \\
        runs/sweeps/drying_adhesion/adh20/*/drying_adhesion.nc

Per archive (from the archive alone: its provenance config and its variables): the work of
adhesion, V/d, how the run stopped, the pull-off force, and the bundles by contact at the end
(``final_dimers``, ``final_quadrimers``: runs of contacting cells, pipeline/scenes/drying_adhesion.py).
The regime is read from the final contact set of a run that reached the end of drying
(``all_dry``): **all separate** (no contact left), **dimers persist** (bundles of 2 only, the
Fig. 1a outcome), **quadrimers persist** (a bundle of 4 or more); a run that did not reach the
end of drying is shown with its stop reason and given no regime.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

NAME = "python benchmarks/adhesion_phase.py --doc"
REGIMES = ("all separate", "dimers persist", "quadrimers persist")


def _config_value(cfg, key):
    from pipeline.axes import config_value

    return config_value(cfg, key)


def summary(path):
    from pipeline.archive import open_archive
    from pipeline.units import Q_, normalise

    ds, prov = open_archive(path)
    cfg = prov.config or {}
    w = Q_(normalise(str(_config_value(cfg, "material.adhesion")))).to("J/m**2").magnitude
    v = float(_config_value(cfg, "exp.V_over_d"))
    stop = str(ds.attrs.get("stop_reason", ""))
    dim = int(ds["final_dimers"].values) if "final_dimers" in ds else -1
    quad = int(ds["final_quadrimers"].values) if "final_quadrimers" in ds else -1
    big = int(ds["final_contact_bundle_max"].values) if "final_contact_bundle_max" in ds else -1
    t_stop = float(ds["t_stop"].values)
    tau_m = float(ds["tau_m"].values)
    dt = ds["dry_time"].values
    last_dry = float(np.nanmax(dt)) if np.isfinite(dt).any() else float("nan")
    ic = ds["in_contact"].values.astype(bool) if "in_contact" in ds else None
    t = ds["t"].values
    # when the quadrimers split: the last time a bundle of 4 or more was in contact
    from elastocap.lamellae.contact import contact_bundles

    t_quad = float("nan")
    if ic is not None:
        size = contact_bundles(ic)
        hit = np.flatnonzero((size >= 4).any(axis=1))
        t_quad = float(t[hit[-1]]) if hit.size else float("nan")
    regime = None
    if stop == "all_dry":
        regime = REGIMES[2] if quad > 0 else REGIMES[1] if dim > 0 else REGIMES[0]
    F = float(ds["pull_off_force"].values) if "pull_off_force" in ds else float("nan")
    return dict(path=str(path), w=w, v=v, stop=stop, dimers=dim, quads=quad, largest=big, regime=regime,
                t_stop=t_stop, tau_m=tau_m, last_dry=last_dry, t_quad=t_quad, F=F, n=int(ds.sizes["plate"])
                if "plate" in ds.sizes else int(ds["theta"].shape[1]))


def table(rows) -> str:
    rows = sorted(rows, key=lambda r: (r["v"], r["w"]))
    lines = [f"{len(rows)} runs of `+exp=drying_adhesion` at {rows[0]['n']} plates (finite-depth law, end menisci, "
             "contact with the pull-off force of `material.adhesion`). Regime from the contact set at the end of "
             "drying (`all_dry`).", "",
             "| V/d | work of adhesion w (mJ/m^2) | pull-off F_po / sigma | stop | last cell dry (tau_m / s) | "
             "last bundle of >= 4 in contact (tau_m) | dimers / bundles of >= 4 at the end | regime |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        last = "-" if not np.isfinite(r["last_dry"]) else f"{r['last_dry']:.4g} / {r['last_dry'] * r['tau_m']:.3g}"
        tq = "-" if not np.isfinite(r["t_quad"]) else f"{r['t_quad']:.4g}"
        lines.append(f"| {r['v']:g} | {r['w'] * 1e3:g} | {r['F']:.3g} | {r['stop']} | {last} | {tq} | "
                     f"{r['dimers']} / {r['quads']} | {r['regime'] or 'no end of drying'} |")
    return "\n".join(lines)


def figure(rows, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {REGIMES[0]: "tab:green", REGIMES[1]: "tab:orange", REGIMES[2]: "tab:purple", None: "lightgrey"}
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    ws = sorted({r["w"] for r in rows})
    xpos = {w: i for i, w in enumerate(ws)}  # categorical: w = 0 has no place on a log axis
    for r in rows:
        ax.scatter(xpos[r["w"]], r["v"], s=420, marker="s", color=colors[r["regime"]], edgecolor="k")
        ax.annotate(f"{r['dimers']}/{r['quads']}", (xpos[r["w"]], r["v"]), ha="center", va="center", fontsize=8)
    for reg, c in colors.items():
        ax.scatter([], [], s=120, marker="s", color=c, edgecolor="k", label=reg or "no end of drying")
    ax.set_xticks(range(len(ws)), [f"{w * 1e3:g}" for w in ws])
    ax.set_xlabel("work of adhesion w (mJ/m^2)   [PDMS in air: ~43]")
    ax.set_ylabel("V/d")
    vs = sorted({r["v"] for r in rows})
    ax.set_ylim(vs[0] - 0.04, vs[-1] + 0.04)
    ax.set_xlim(-0.6, len(ws) - 0.4)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4, fontsize=8, frameon=False)
    ax.set_title(f"end of drying, {rows[0]['n']} plates (label: dimers / bundles of >= 4 in contact)", fontsize=9)
    Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--doc", type=Path, default=None)
    ap.add_argument("--png", type=Path, default=None)
    a = ap.parse_args(argv)
    rows = [summary(p) for p in a.archives]
    text = table(rows)
    if a.png:
        figure(rows, a.png)
        text += f"\n\n![adhesion phase diagram]({Path('img') / a.png.name})"
    print(text)
    if a.doc:
        from _splice import splice

        splice(a.doc, NAME, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
