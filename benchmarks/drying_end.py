"""How drying ends, by evaporation law: the generated table of docs/lamellae-dynamics.md.

    python benchmarks/drying_end.py --doc docs/lamellae-dynamics.md ARCHIVE...

Each archive is a ``drying`` or ``drying_random`` run (any ``model.evaporation``); the table gives,
from the archive alone, how the run stopped, when the cells dried, whether the bundles
separated and the array ended vertical, and the end time in seconds against the paper's
"about 7 s" (Appendix F, Movies 3-4).  A doc generator beside the benchmarks (the modules of pipeline/scenes are scenes).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

#: the array "ends vertical" when every plate is within this of pi/2 (rad): 1/10 of the Fig. 4
#: bundle threshold 0.001 pi/2 would be below the solver's accuracy after a whole drying; the
#: value is 1e-3 rad, well below any bundled state (tilts > 0.05 rad)
VERTICAL_TOL = 1e-3


def separation_order(t, size) -> tuple[dict, bool]:
    """The order in which bundles separate: ``{size: the last time a bundle of that size was
    seen}`` for every size >= 2 of the bundle sizes ``size`` (frames x plates) at times ``t``,
    and whether they separate in the reverse order of formation (larger bundles last seen no
    later than smaller ones; needs two sizes or more)."""
    last_seen = {}
    for s in range(2, int(np.max(size)) + 1):
        hit = np.flatnonzero((size == s).any(axis=1))
        if hit.size:
            last_seen[s] = float(t[hit[-1]])
    order = sorted(last_seen)
    reverse = bool(len(order) >= 2 and all(last_seen[a] >= last_seen[b] for a, b in zip(order[:-1], order[1:])))
    return last_seen, reverse


def summary(ds) -> dict:
    th = ds["theta"].values
    wet = ds["wet"].values.astype(bool)
    t = ds["t"].values
    tau_m = float(ds["tau_m"].values)
    dt = ds["dry_time"].values
    phi = np.abs(th - 0.5 * np.pi).max(axis=1)
    size = ds["bundle_size"].values if "bundle_size" in ds else None
    largest = size.max(axis=1) if size is not None else np.full(t.size, -1)
    last_seen, reverse = separation_order(t, size) if size is not None else ({}, False)
    return dict(law=str(ds.attrs.get("evaporation_law", "paper")), scene=str(ds.attrs.get("scene", "")),
                stop=str(ds.attrs.get("stop_reason", "")), t_stop=float(ds["t_stop"].values),
                t_stop_s=float(ds["t_stop"].values) * tau_m, n=int(th.shape[1]), wet_end=int(wet[-1].sum()),
                last_dry=float(np.nanmax(dt)) if np.isfinite(dt).any() else float("nan"),
                last_dry_s=float(np.nanmax(dt)) * tau_m if np.isfinite(dt).any() else float("nan"),
                largest=int(largest.max()), largest_end=int(largest[-1]), phi_end=float(phi[-1]),
                vertical=bool(phi[-1] < VERTICAL_TOL and not wet[-1].any()), reverse=reverse,
                last_seen=last_seen, depth=float(ds["evaporation_depth"].values) if "evaporation_depth" in ds
                else float("inf"), contacts=int(ds.attrs.get("n_contact_events", 0)),
                adhesion_mJ=float(ds["adhesion"].values) * 1e3 if "adhesion" in ds else 0.0,
                sizes_end=np.bincount(size[-1][size[-1] > 1]) if size is not None else np.zeros(0, int))


def table(archives) -> str:
    import xarray as xr

    rows = ["| archive | law (W/L) | adhesion (mJ/m^2) | stop | t_stop (tau_m / s) | cells wet at the end | last cell dry (tau_m / s) "
            "| largest bundle (at the end) | last time each size was seen (tau_m) | bundles separate in reverse order "
            "| ends vertical and dry | max abs(phi) at the end (rad) | bundles at the end (size: count) | contacts |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in archives:
        with xr.open_dataset(p) as ds:
            r = summary(ds)
        law = r["law"] + (f" ({r['depth']:.3g})" if np.isfinite(r["depth"]) else "")
        seen = ", ".join(f"{s}: {v:.4g}" for s, v in sorted(r["last_seen"].items())) or "-"
        last = "-" if not np.isfinite(r["last_dry"]) else f"{r['last_dry']:.4g} / {r['last_dry_s']:.3g}"
        ends = ", ".join(f"{k}: {c // k}" for k, c in enumerate(r["sizes_end"]) if c) or "none"
        rows.append(f"| `{p.split('/')[-2]}/{p.split('/')[-1]}` | {law} | {r['adhesion_mJ']:.3g} | {r['stop']} | {r['t_stop']:.4g} / "
                    f"{r['t_stop_s']:.3g} | {r['wet_end']} of {r['n']} | {last} | {r['largest']} ({r['largest_end']}) "
                    f"| {seen} | {'yes' if r['reverse'] else 'no'} | {'yes' if r['vertical'] else 'no'} "
                    f"| {r['phi_end']:.3g} | {ends} | {r['contacts']} |")
    return ("The paper: bundles separate in the reverse order of their formation and the array ends vertical, "
            "the whole process in about 7 s (Appendix F, Movies 3-4).\n\n" + "\n".join(rows))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--doc", help="markdown file with the block markers to fill")
    a = ap.parse_args(argv)
    text = table(a.archives)
    if a.doc:
        sys.path.insert(0, __import__("os").path.dirname(__file__))
        from _splice import splice

        splice(a.doc, "python benchmarks/drying_end.py --doc", text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
