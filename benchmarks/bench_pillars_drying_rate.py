"""How the end of a large pillar run depends on how fast the liquid dries (issue 13, section 2).

Reads archived pillar-dynamics runs (nothing is run here: the runs are scenes, started in the
background with ``exp.evaporation_rate`` / ``exp.volume_path`` varied) and tabulates, per run:
the volume path and its rate, where and why the run stopped, the cluster history (when the first
cluster formed, when every pillar was in one, how many fourfold clusters formed and how many came
apart again), the clusters and fourfold shapes at the stop, and for a ``depinned`` stop the tip
where the surface turned vertical (its ring, its cluster and the gaps around it) with the
existence limit the run's own check located there.  Cost: accepted steps, interface solves, CPU.

    python benchmarks/bench_pillars_drying_rate.py ARCHIVE... [--doc docs/pillars-dynamics.md]
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _splice import emit  # noqa: E402

BLOCK = "bench_pillars_drying_rate"

#: the existence verdict in a ``depinned`` stop message (``TipDynamics.existence``'s wording)
_LIMIT = re.compile(r"turns vertical at the edge of tip (\d+) at V/V_flat = ([0-9.]+) \+- ([0-9.eE+-]+)")


def depin_limit(message: str):
    """(tip, limit, error) named by a ``depinned`` stop message, or None."""
    m = _LIMIT.search(message or "")
    return None if m is None else (int(m.group(1)), float(m.group(2)), float(m.group(3)))


def _counts_text(sizes, counts) -> str:
    return ", ".join(f"{s}: {c}" for s, c in zip(sizes, counts) if c)


def _fourfold_history(ds):
    """(largest number of fourfold clusters at once, V/V_flat where first reached, number of
    accepted steps at which the fourfold count fell)."""
    sizes = np.asarray(ds["cluster_size"].values)
    counts = np.asarray(ds["cluster_counts"].values)
    n4 = counts[:, sizes == 4][:, 0] if np.any(sizes == 4) else np.zeros(len(counts), int)
    V = np.asarray(ds["V_over_Vflat"].values)
    k = int(np.argmax(n4))
    falls = int(np.sum(np.diff(n4) < 0))
    return int(n4[k]), float(V[k]), falls


def _tip_context(ds, tip: int) -> str:
    """Ring, cluster at the end (members, size, smallest gap to a fellow member), the gap to its
    nearest tip outside its cluster, and its contact-line sine at the end."""
    ring = int(ds["ring"].values[tip])
    ids = np.asarray(ds["cluster_id"].values[-1])
    cid = int(ids[tip])
    X = np.asarray(ds["X"].values[-1])
    c = np.asarray(ds["base_position"].values) + X
    d = np.linalg.norm(c - c[tip], axis=1)
    d[tip] = np.inf
    rho = float(ds["rho"])
    if cid >= 0:
        members = np.nonzero(ids == cid)[0]
        gap = float(ds["cluster_gap"].values[-1][tip])
        outside = np.setdiff1d(np.arange(len(ids)), members)
        what = f"in a {len(members)}-cluster ({', '.join(str(m) for m in members)}; gap {gap:.3f} D)"
    else:
        outside = np.arange(len(ids))[np.arange(len(ids)) != tip]
        what = "in no cluster"
    out_gap = float(np.min(d[outside])) - 2 * rho if len(outside) else np.nan
    nb = int(outside[np.argmin(d[outside])]) if len(outside) else -1
    nb_id = int(ids[nb]) if nb >= 0 else -1
    nb_size = int(np.sum(ids == nb_id)) if nb_id >= 0 else 1
    sine = float(ds["tip_contact_sine_end"].values[tip]) if "tip_contact_sine_end" in ds else np.nan
    return (f"{tip} (ring {ring}; {what}; nearest tip outside: {nb}, in a {nb_size}-cluster, gap "
            f"{out_gap:.3f} D; |sin phi| {sine:.4f})")


def _path_text(ds, prov) -> str:
    path = str(ds.attrs.get("volume_path", "?"))
    cfg = prov.config.get("exp", {}) if prov is not None and isinstance(prov.config, dict) else {}
    if path == "hold":
        return f"hold at {cfg.get('V_hold')} for {cfg.get('hold_time')}"
    return path


def _equivalent_volume(p_vert, V_vert, p) -> str:
    """The volume at which the run's own nearly vertical array (its records before the first
    cluster) had the pressure ``p`` (linear interpolation; a bound outside their range)."""
    if len(p_vert) < 2:
        return "-"
    order = np.argsort(p_vert)
    pv, vv = np.asarray(p_vert)[order], np.asarray(V_vert)[order]
    if p > pv[-1]:
        return f"> {vv[-1]:.4f}"
    if p < pv[0]:
        return f"< {vv[0]:.4f}"
    return f"{np.interp(p, pv, vv):.4f}"


def states(paths) -> str:
    """Per run, the state at its first cluster, at its most clustered record and at its stop:
    V, pressure, the volume at which the nearly vertical array has that pressure, how many
    pillars are in clusters, the mean tip displacement per ring and the largest."""
    from pipeline.archive import open_archive

    head = ("| archive | record | t (tau_m) | V/V_flat | p (sigma/D) | vertical array at this p: V/V_flat | "
            "pillars in clusters | mean abs(X) per ring, 0 (wall) first (D) | largest abs(X) (D), tip | "
            "largest tip speed (D/tau_m) |")
    out = [head, "|" + "---|" * head.count(" |")]
    for path in paths:
        ds, _ = open_archive(path)
        t, V, P = (np.asarray(ds[k].values) for k in ("tau", "V_over_Vflat", "pressure"))
        ids = np.asarray(ds["cluster_id"].values)
        X = np.linalg.norm(np.asarray(ds["X"].values), axis=2)
        ring = np.asarray(ds["ring"].values)
        n_in = np.sum(ids >= 0, axis=1)
        first = np.nonzero(n_in > 0)[0]
        k0 = int(first[0]) if first.size else len(t) - 1
        pre = np.arange(k0)
        picks = ([("first cluster", k0), ("most pillars in clusters", int(np.argmax(n_in)))] if first.size
                 else [("no cluster formed; start", 0)])
        if "V_hold" in ds and np.isfinite(float(ds["V_hold"])):
            t_resume = (float(ds["V_over_Vflat"].values[0]) - float(ds["V_hold"])) / (
                float(ds["evaporation_rate"]) * float(ds["tau_m"])) + float(ds["hold_time"])
            k = int(np.searchsorted(t, t_resume - 1e-9)) - 1
            if 0 <= k < len(t) - 1:
                picks.append(("end of the hold", k))
        picks.append(("stop", len(t) - 1))
        for what, k in picks:
            per_ring = ", ".join(f"{X[k, ring == r].mean():.3f}" for r in np.unique(ring))
            out.append(f"| `{path}` | {what} | {t[k]:.1f} | {V[k]:.4f} | {P[k]:+.4f} | "
                       f"{_equivalent_volume(P[pre], V[pre], P[k])} | {int(n_in[k])} of {ids.shape[1]} | "
                       f"{per_ring} | {X[k].max():.3f}, {int(np.argmax(X[k]))} | {float(ds['speed'].values[k]):.2g} |")
    return "\n".join(out)


def rows(paths) -> str:
    from pipeline.archive import open_archive
    from pipeline.figures.pillars_dynamics import _history_note

    head = ("| archive | pillars | volume path | rate (1/s) | dV/dt (1/tau_m) | stop | t at the stop (tau_m) | "
            "V/V_flat at the stop | first cluster at V/V_flat | every pillar in a cluster at V/V_flat | "
            "most fourfold clusters at once (at V/V_flat) | steps at which the fourfold count fell | "
            "cluster sizes at the stop (size: count) | fourfold at the stop: rhombus / square / irregular | "
            "tip where the surface turns vertical | existence limit there (V/V_flat) | accepted steps | "
            "interface solves | CPU (s) | wall (s) | load (start, end) |")
    out = [head, "|" + "---|" * head.count(" |")]
    notes = []
    for p in paths:
        ds, prov = open_archive(p)
        nx, ny = int(ds.attrs["nx"]), int(ds.attrs["ny"])
        t = np.asarray(ds["tau"].values)
        V = np.asarray(ds["V_over_Vflat"].values)
        sizes = np.asarray(ds["cluster_size"].values)
        counts = np.asarray(ds["cluster_counts"].values)
        ids = np.asarray(ds["cluster_id"].values)
        rate_si = float(ds["evaporation_rate"]) if "evaporation_rate" in ds else np.nan
        rate_tau = rate_si * float(ds["tau_m"])
        first = np.nonzero(np.any(ids >= 0, axis=1))[0]
        v_first = f"{V[first[0]]:.4f} (t {t[first[0]]:.1f})" if first.size else "-"
        every = np.nonzero(np.all(ids >= 0, axis=1))[0]
        v_every = f"{V[every[0]]:.4f} (t {t[every[0]]:.1f})" if every.size else "never"
        n4, v4, falls = _fourfold_history(ds)
        stop = str(ds.attrs.get("stop_reason", "?"))
        msg = str(ds.attrs.get("stop_message", ""))
        lim = depin_limit(msg)
        tip_txt = _tip_context(ds, lim[0]) if lim else "-"
        lim_txt = f"{lim[1]:.4f} +- {lim[2]:.1e}" if lim else "-"
        shapes = (f"{int(ds['n_rhombus'])} / {int(ds['n_square'])} / {int(ds['n_irregular'])}"
                  if "n_rhombus" in ds else "-")
        solves = int(ds["interface_solves"]) + int(ds["interface_retry_solves"])
        ex = prov.extra if prov is not None else {}
        cpu = ex.get("dynamics_cpu_s")
        wall = ex.get("dynamics_wall_s")
        l0, l1 = ex.get("load_average_start"), ex.get("load_average_end")
        load = f"{l0[0]:.1f}, {l1[0]:.1f}" if l0 and l1 else "-"
        out.append(f"| `{p}` | {nx}x{ny} | {_path_text(ds, prov)} | {rate_si:.3g} | {rate_tau:.3g} | {stop} | "
                   f"{t[-1]:.1f} | {V[-1]:.4f} | {v_first} | {v_every} | {n4} ({v4:.4f}) | {falls} | "
                   f"{_counts_text(sizes, counts[-1])} | {shapes} | {tip_txt} | {lim_txt} | "
                   f"{int(ds['accepted_steps'])} | {solves} | "
                   f"{'-' if cpu is None else f'{float(cpu):.0f}'} | "
                   f"{'-' if wall is None else f'{float(wall):.0f}'} | {load} |")
        notes.append(f"- `{p}`: {stop}: {msg[:400]}")
        notes.append("  " + _history_note(ds)[2:])
    return "\n".join(out) + "\n\n" + "\n".join(notes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--doc", default=None, help=f"splice the table into this file's '{BLOCK}' block")
    ap.add_argument("--block", default=BLOCK)
    a = ap.parse_args(argv)
    cmd = "python benchmarks/bench_pillars_drying_rate.py " + " ".join(a.archives)
    emit(rows(a.archives) + "\n\nThe state at three records of each run:\n\n" + states(a.archives)
         + f"\n\n({cmd})", a.doc, a.block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
