"""Stage ``bundles``: bundle statistics of a lamellae dynamics archive (Figs 4b-c, 5b, 5d).

``python -m pipeline stage bundles ARCHIVE`` writes, from one archive of the scenes
``controlled``, ``drying`` or ``drying_random``:

* ``bundle_id(time, plate)``, ``bundle_size(time, plate)``, ``bundle_count(time, size)``
  (rule: :mod:`elastocap.lamellae.bundles`, the same in every scene: tips closer than
  (1 - GAP_FRACTION) D, or in contact; each variable's ``comment`` attribute states it).  The
  contact set is read from the archive's ``contact(t, cell)`` (1/True: the tips of the cell's
  plates touch) when the run has one;
* ``phi_std(time)``: standard deviation over plates of the deflection ``phi = theta - pi/2``
  (Fig. 4b);
* ``front_dimer_{right,left}(time)``, ``front_quadrimer_{right,left}(time)``: distance in
  plates from the defect of the farthest plate in a bundle of >= 2 (>= 4) plates, and the
  front speeds fitted to them (drying with a defect);
* hierarchy data (Fig. 4c): ``max_bundle_size(time)``, ``n_bundles(time)``, the times at
  which the largest bundle first reaches each size, and the summary scalars
  ``final_max_bundle_size``, ``largest_transient_bundle_size``,
  ``bundle_size_histogram_final(size)``, ``bundle_size_histogram_peak(size)``.

:func:`analyse` is also what the scenes call to put the same variables into their archives.
:func:`markdown_tables` turns a set of archives into the tables of docs/lamellae-dynamics.md
(``python -m pipeline.stages.bundles --doc docs/lamellae-dynamics.md ARCHIVE...``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pipeline.stages import Stage

#: "early" bundles: the first output time at or after EARLY_AFTER (tau_m) at which at least
#: EARLY_FRACTION of the plates are in bundles of two or more.  Before ~tau_m/2 the tips of a
#: randomly perturbed array are close where the initial tilts put them (the perturbation, which
#: the hinges relax on tau_m), not where bundles form.
EARLY_AFTER, EARLY_FRACTION = 0.5, 0.25

#: gap fractions of the sensitivity table of the docs (the rule's one parameter)
SENSITIVITY_FRACTIONS = (0.02, 0.05, 0.1, 0.2)
SENSITIVITY_TIMES = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)

#: fronts whose farthest plate is within this many plates of the half ring have met
_FRONT_MEET_MARGIN = 2.0


from pipeline.variable import var as _var  # noqa: E402


def front_speed(t, pos, n_plates: int) -> float:
    """Least-squares speed (plates / tau_m) of a front while it moves (0 < pos < N/2 - margin)."""
    t, pos = np.asarray(t, float), np.asarray(pos, float)
    ok = np.isfinite(pos) & (pos > 0.5) & (pos < n_plates / 2.0 - _FRONT_MEET_MARGIN)
    if ok.sum() < 3 or np.ptp(pos[ok]) < 2:
        return float("nan")
    # keep the first monotone advance: up to the first time the front reaches its maximum
    tt, pp = t[ok], pos[ok]
    k = int(np.argmax(pp))
    if k < 2:
        return float("nan")
    return float(np.polyfit(tt[: k + 1], pp[: k + 1], 1)[0])


#: name of the contact set in a dynamics archive: (t, cell), nonzero where the cell's tips touch
CONTACT_VAR = "in_contact"  # the lamella scenes archive the contact set as in_contact(t, cell)


def analyse(ds, origin: float | None = None, gap_fraction: float | None = None):
    """Bundle analysis of a dynamics dataset (needs ``theta(time, plate)`` and ``d``); returns a Dataset.

    ``gap_fraction`` overrides the rule's parameter (default
    :data:`elastocap.lamellae.bundles.GAP_FRACTION`, what every scene uses).
    """
    import xarray as xr

    from elastocap.lamellae import bundles as bd

    theta = np.asarray(ds["theta"].values, float)
    t = np.asarray(ds["t"].values, float)
    T, N = theta.shape
    d = float(ds["d"].values)
    gap_fraction = bd.GAP_FRACTION if gap_fraction is None else float(gap_fraction)
    contact = np.asarray(ds[CONTACT_VAR].values) != 0 if CONTACT_VAR in ds else None
    b = bd.detect(theta, d, contact, gap_fraction=gap_fraction)
    rule = {"comment": bd.rule_comment(gap_fraction)}
    sizes = np.arange(N + 1)
    phi = theta - 0.5 * np.pi
    max_size = bd.largest_bundle(b.bundle_size)
    hist_final = b.bundle_count[-1]
    hist_peak = bd.size_histogram_peak(b.bundle_count)
    first_reach = np.full(N + 1, np.nan)
    for sz in range(2, int(max_size.max()) + 1):
        hit = np.flatnonzero(max_size >= sz)
        if hit.size:
            first_reach[sz] = t[hit[0]]
    out = {
        "bundle_id": _var(("t", "plate"), b.bundle_id, "1", "bundle index of each plate (periodic runs)", **rule),
        "bundle_size": _var(("t", "plate"), b.bundle_size, "1", "number of plates in the bundle of each plate",
                            **rule),
        "bundle_count": _var(("t", "size"), b.bundle_count, "1", "number of bundles of each size", **rule),
        "n_bundles": _var(("t",), b.n_bundles, "1", "number of bundles (single plates included)"),
        "max_bundle_size": _var(("t",), max_size.astype(np.int32), "1", "size of the largest bundle"),
        "phi_std": _var(("t",), phi.std(axis=1), "rad",
                        "standard deviation over plates of the deflection angle phi = theta - pi/2"),
        "final_max_bundle_size": _var((), np.int32(max_size[-1]), "1", "largest bundle size at the last output time"),
        "largest_transient_bundle_size": _var((), np.int32(max_size.max()), "1",
                                              "largest bundle size at any output time"),
        "bundle_size_histogram_final": _var(("size",), hist_final, "1", "number of bundles of each size at the end"),
        "bundle_size_histogram_peak": _var(("size",), hist_peak, "1",
                                           "largest number of bundles of each size at any time"),
        "first_time_max_size": _var(("size",), first_reach, "1",
                                    "first time (tau_m) at which the largest bundle has at least this size"),
        "bundle_gap_fraction": _var((), np.float64(gap_fraction), "1",
                                    "bundle link rule: tip distance below (1 - bundle_gap_fraction) d", **rule),
    }
    if origin is None and "defect_cell" in ds:
        origin = float(ds["defect_cell"].values) + 0.5
    if origin is not None:
        for name, m in (("dimer", 2), ("quadrimer", 4)):
            r, lft = bd.front_positions(b.bundle_size, origin, m)
            out[f"front_{name}_right"] = _var(("t",), r, "1",
                                              f"distance (plates) from the defect of the farthest plate in a "
                                              f"bundle of >= {m} plates, increasing index")
            out[f"front_{name}_left"] = _var(("t",), lft, "1",
                                             f"distance (plates) from the defect of the farthest plate in a "
                                             f"bundle of >= {m} plates, decreasing index")
            for side, pos in (("right", r), ("left", lft)):
                out[f"front_{name}_speed_{side}"] = _var((), np.float64(front_speed(t, pos, N)), "1",
                                                         f"speed of the {name} front ({side}), plates per tau_m")
        out["front_origin"] = _var((), np.float64(origin), "1", "defect position on the plate axis (cell centre)")
    coords = {
        "t": _var(("t",), t, "1", "time in units of tau_m"),
        "plate": _var(("plate",), np.arange(N), "1", "plate index (0-based)"),
        "size": _var(("size",), sizes, "1", "bundle size (number of plates)"),
    }
    return xr.Dataset(out, coords=coords)


def compute(inputs, origin: float | None = None, gap_fraction: float | None = None):
    from pipeline.errors import ConfigError

    if len(inputs) != 1:
        raise ConfigError(f"stage bundles: expected one dynamics archive, got {len(inputs)}")
    ds = inputs[0].dataset
    if "theta" not in ds:
        raise ConfigError(f"stage bundles: {inputs[0].path} has no theta(time, plate); "
                          "give an archive of the controlled, drying or drying_random scene")
    res = analyse(ds, None if origin is None else float(origin), None if gap_fraction is None else float(gap_fraction))
    if "time_s" in ds:
        res["time_s"] = ds["time_s"]
    res.attrs["source_scene"] = inputs[0].provenance.scene
    return res


def _figures(ds, outdir: Path):
    from pipeline.figures import lamellae

    return lamellae.analysis_figures(ds, outdir)


STAGE = Stage(name="bundles", title="elastocap: bundle statistics of a lamellae dynamics run", compute=compute,
              figures=_figures)


# ------------------------------------------------------------------------------------------
# generated tables of docs/lamellae-dynamics.md
# ------------------------------------------------------------------------------------------
def _fmt(x, nd=3):
    if x is None:
        return "-"
    x = float(x)
    if not np.isfinite(x):
        return "-"
    return f"{x:.{nd}g}"


def _sizes_present(count_row, smin=2):
    return ", ".join(f"{s}:{int(c)}" for s, c in enumerate(count_row) if s >= smin and c > 0) or "none"


def summary_row(ds) -> dict:
    """Numbers of one archive used by the docs (all read from the data)."""
    a = analyse(ds)
    t = np.asarray(ds["t"].values)
    ms = np.asarray(a["max_bundle_size"].values)
    row = {
        "scene": str(ds.attrs.get("scene", "")),
        "N": int(ds.sizes["plate"]),
        "V_over_d": float(ds["V_over_d_nominal"].values),
        "status": str(ds.attrs.get("stop_reason", "")),
        "t_stop": float(t[-1]),
        "final_max": int(ms[-1]),
        "largest": int(ms.max()),
        "t_first_2": float(a["first_time_max_size"].values[2]) if ms.max() >= 2 else float("nan"),
        "t_first_4": float(a["first_time_max_size"].values[4]) if ms.max() >= 4 else float("nan"),
        "hist_final": _sizes_present(a["bundle_size_histogram_final"].values),
        "hist_peak": _sizes_present(a["bundle_size_histogram_peak"].values),
        "phi_std_final": float(a["phi_std"].values[-1]),
        "phi_std_max": float(a["phi_std"].values.max()),
        "gap_fraction": float(a["bundle_gap_fraction"].values),
        #: |phi| below which the array counts as vertical: the tilt that closes a tip gap by the
        #: rule's fraction of d (half of it for each plate of a cell)
        "vertical_tol": float(np.arcsin(0.5 * float(a["bundle_gap_fraction"].values) * float(ds["d"].values))),
    }
    # time intervals during which the largest bundle has a given size
    segs = []
    cur, t0 = int(ms[0]), t[0]
    for k in range(1, ms.size):
        if ms[k] != cur:
            segs.append((cur, t0, t[k]))
            cur, t0 = int(ms[k]), t[k]
    segs.append((cur, t0, t[-1]))
    row["max_size_history"] = " -> ".join(f"{s} [{_fmt(a0, 4)}, {_fmt(b0, 4)})" for s, a0, b0 in segs[:12]) + (
        " ..." if len(segs) > 12 else "")
    if "front_dimer_right" in a:
        for name in ("dimer", "quadrimer"):
            for side in ("right", "left"):
                row[f"v_{name}_{side}"] = float(a[f"front_{name}_speed_{side}"].values)
    if "eps" in ds:
        dt = np.asarray(ds["dry_time"].values, float)
        row["t_first_dry"] = float(np.nanmin(dt)) if np.isfinite(dt).any() else float("nan")
        row["t_all_dry"] = float(np.nanmax(dt)) if np.isfinite(dt).all() else float("nan")
        row["eps"] = float(ds["eps"].values)
        row["tau_e_s"] = float(ds["tau_e"].values)
        row["cells_dry"] = int(np.isfinite(dt).sum())
    row["final_phi_max"] = float(np.max(np.abs(np.asarray(ds["theta"].values[-1]) - 0.5 * np.pi)))
    # bundle sizes when a quarter of the plates are first in bundles, after the initial transient
    # (the random initial tilts themselves pass the threshold at t = 0)
    cnt = np.asarray(a["bundle_count"].values)
    frac = 1.0 - cnt[:, 1] / row["N"]
    early = np.flatnonzero((t >= EARLY_AFTER) & (frac >= EARLY_FRACTION))
    if early.size:
        k = int(early[0])
        row["early_t"] = float(t[k])
        row["early_counts"] = _sizes_present(cnt[k])
        row["early_dominant"] = int(np.argmax(cnt[k, 2:] * np.arange(2, cnt.shape[1])) + 2)
    else:
        row["early_t"], row["early_counts"], row["early_dominant"] = float("nan"), "none", 0
    row["pattern_t"], row["pattern_counts"] = pattern_set(ds, a)
    return row


def pattern_set(ds, a) -> tuple[float, str]:
    """(time, bundle counts) from which the partition into bundles stays the same up to the first
    drying event (or the end of the run): when the bundle pattern is set."""
    t = np.asarray(ds["t"].values, float)
    ids = np.asarray(a["bundle_id"].values)
    size = np.asarray(a["bundle_size"].values)
    last = t.size - 1
    if "dry_time" in ds:
        dt = np.asarray(ds["dry_time"].values, float)
        if np.isfinite(dt).any():
            last = max(0, int(np.searchsorted(t, np.nanmin(dt))) - 1)
    # same partition <=> same bundle starts (a plate starts a bundle when not linked to its left)
    start = np.diff(np.concatenate([ids[:, -1:], ids], axis=1), axis=1) != 0
    start |= (size == 1)
    same = np.all(start[: last + 1] == start[last], axis=1)
    k = last
    while k > 0 and same[k - 1]:
        k -= 1
    cnt = np.asarray(a["bundle_count"].values)[k]
    return float(t[k]), _sizes_present(cnt)


def sensitivity_table(ds) -> list[str]:
    """Bundle counts of one archive under the rule with other gap fractions (markdown lines)."""
    from elastocap.lamellae import bundles as bd

    t = np.asarray(ds["t"].values, float)
    theta = np.asarray(ds["theta"].values, float)
    d = float(ds["d"].values)
    contact = np.asarray(ds[CONTACT_VAR].values) != 0 if CONTACT_VAR in ds else None
    times = [x for x in SENSITIVITY_TIMES if x <= t[-1]] + [float(t[-1])]
    ks = [min(int(np.searchsorted(t, x)), t.size - 1) for x in times]
    out = ["| f (linked: tips closer than (1 - f) D) | " + " | ".join(f"t = {t[k]:g}" for k in ks) + " |",
           "|---|" + "---|" * len(ks)]
    for f in SENSITIVITY_FRACTIONS:
        b = bd.detect(theta[ks], d, None if contact is None else contact[ks], gap_fraction=f)
        mark = " (the rule)" if f == bd.GAP_FRACTION else ""
        out.append(f"| {f:g}{mark} | " + " | ".join(_sizes_present(b.bundle_count[i]) for i in range(len(ks))) + " |")
    return out + [""]


def model_facts(d: float, alpha: float, k_b: float, volumes) -> list[str]:
    """Markdown lines: depinning and touchdown volumes of the vertical array, and the growth rate
    of the fastest mode of the vertical array at each volume (largest eigenvalue of the
    linearised dynamics at fixed volumes, 1/tau_m; > 0 unstable)."""
    from elastocap.lamellae import meniscus

    from elastocap.lamellae.dynamics import ArrayModel, evaporation_rate

    tol = meniscus.MeniscusTolerances(root_tol=1e-12)
    er = evaporation_rate(d, alpha, 0.999 * d, 1.0, tol)
    lines = [f"Model parameters read from the archives: d = D/L = {d:.4g}, alpha = {np.degrees(alpha):.4g} deg, "
             f"k_b = {k_b:.4g}.", "",
             "| vertical array | value |", "|---|---|",
             f"| V/d below which the meniscus depins (slides off the tips) | "
             f"{_fmt(er.switch_volume / d if np.isfinite(er.switch_volume) else float('nan'), 5)} |",
             f"| V/d at which the meniscus touches the substrate (film ruptures, cell dry) | "
             f"{_fmt(er.touchdown_volume / d, 4)} |", "",
             "| V/d | fastest growth rate of the vertical array (1/tau_m) | its mode |", "|---|---|---|"]
    n = 32
    m = ArrayModel(n=n, d=d, alpha=alpha, k_b=k_b, tol=tol)
    for v in sorted(set(float(x) for x in volumes), reverse=True):
        th = np.full(n, 0.5 * np.pi)
        J = m.jacobian(th, np.full(n, v * d), np.ones(n, bool))[:n, :n].toarray()
        w, vec = np.linalg.eigh(0.5 * (J + J.T))
        mode = vec[:, -1]
        alt = abs(np.sum(mode * (-1.0) ** np.arange(n))) / np.sqrt(n)
        kind = "dimer (alternating)" if alt > 0.9 else ("uniform" if abs(mode.sum()) / np.sqrt(n) > 0.9 else "other")
        lines.append(f"| {v:.2f} | {_fmt(w[-1], 4)} | {kind} |")
    return lines + [""]


def _yes(ok) -> str:
    return "reproduced" if ok else "**not reproduced**"


def claims_table(rows) -> list[str]:
    """One line per claim of the paper with the model's numbers and a verdict (criteria in code)."""
    out = ["| paper (Sec. II.D) | model | verdict |", "|---|---|---|"]
    ctl = {round(r["V_over_d"], 2): r for r in rows if r["scene"] == "controlled"}

    def vertical(r):
        return r["largest"] == 1 and r["final_phi_max"] < r["vertical_tol"]

    for v in (0.95, 0.40):
        if v in ctl:
            r = ctl[v]
            out.append(f"| V/d = {v:.2f} stays vertical | largest bundle {r['largest']}, final max abs(phi) "
                       f"{_fmt(r['final_phi_max'])} rad ({r['status']}) | {_yes(vertical(r))} |")
    if 0.92 in ctl:
        r = ctl[0.92]
        ok = np.isfinite(r["t_first_4"]) and r["final_max"] == 4
        out.append(f"| V/d = 0.92: dimers, then quadrimers sweep right after and the array is at rest | "
                   f"dimers at t = {_fmt(r['t_first_2'], 3)}, quadrimers at {_fmt(r['t_first_4'], 3)}; final "
                   f"sizes {r['hist_final']} ({r['status']} at {_fmt(r['t_stop'], 4)}) | {_yes(ok)} |")
    if 0.8 in ctl:
        r = ctl[0.8]
        plateau = r["t_first_4"] - r["t_first_2"]
        ref = ctl[0.92]["t_first_4"] - ctl[0.92]["t_first_2"] if 0.92 in ctl else float("nan")
        ok = np.isfinite(plateau) and r["final_max"] == 4 and (not np.isfinite(ref) or plateau > 5 * ref)
        out.append(f"| V/d = 0.80: dimers persist for a while, then quadrimers | dimer plateau "
                   f"{_fmt(plateau, 4)} tau_m (0.92: {_fmt(ref, 3)}); final sizes {r['hist_final']} | {_yes(ok)} |")
    if 0.7 in ctl:
        r = ctl[0.7]
        ok = r["largest"] == 2 and r["final_max"] == 2 and r["status"] == "steady"
        out.append(f"| V/d = 0.70: dimers stay | largest {r['largest']}, final sizes {r['hist_final']} "
                   f"({r['status']}) | {_yes(ok)} |")
    for r in [r for r in rows if r["scene"] == "drying"]:
        both = all(np.isfinite(r.get(f"v_dimer_{s}", np.nan)) for s in ("right", "left"))
        out.append(f"| drying: a dimer front starts at the defect and runs both ways | speeds "
                   f"{_fmt(r.get('v_dimer_right'))} (right), {_fmt(r.get('v_dimer_left'))} (left) plates/tau_m "
                   f"| {_yes(both)} |")
        q = all(np.isfinite(r.get(f"v_quadrimer_{s}", np.nan)) for s in ("right", "left"))
        q = q and r["t_first_4"] > r["t_first_2"]
        out.append(f"| drying: a quadrimer front follows | speeds {_fmt(r.get('v_quadrimer_right'))}, "
                   f"{_fmt(r.get('v_quadrimer_left'))} plates/tau_m, first quadrimer at {_fmt(r['t_first_4'], 3)} "
                   f"| {_yes(q)} |")
        out.append(f"| drying: the largest transient bundles have 4 plates | {r['largest']} | "
                   f"{_yes(r['largest'] == 4)} |")
        ends = r.get("cells_dry") == r["N"] and r["final_max"] == 1 and r["final_phi_max"] < r["vertical_tol"]
        out.append(f"| drying: bundles separate in reverse order, the array ends vertical and dry | "
                   f"{r.get('cells_dry')} of {r['N']} cells dry at t = {_fmt(r['t_stop'], 4)} ({r['status']}); "
                   f"final largest bundle {r['final_max']}, max abs(phi) {_fmt(r['final_phi_max'])} rad | "
                   f"{_yes(ends)} |")
    for r in [r for r in rows if r["scene"] == "drying_random"]:
        sizes = [int(x.split(":")[0]) for x in r["hist_peak"].split(", ")] if r["hist_peak"] != "none" else []
        odd = any(s in (3, 5) for s in sizes)
        ok = odd and max(sizes or [0]) <= 5 and min(sizes or [0]) == 2
        out.append(f"| random: irregular bundles of 2 to 5 plates, among them 3 and 5 | sizes seen "
                   f"(peak count) {r['hist_peak']} | {_yes(ok)} |")
        out.append(f"| random: the dimer dominates early | at t = {_fmt(r['early_t'], 3)}: {r['early_counts']} "
                   f"| {_yes(r['early_dominant'] == 2)} |")
        ends = r.get("cells_dry") == r["N"] and r["final_max"] == 1
        out.append(f"| random: bundles separate as the liquid evaporates | {r.get('cells_dry')} of {r['N']} "
                   f"cells dry, final largest bundle {r['final_max']} | {_yes(ends)} |")
    return out + [""]


def markdown_tables(paths) -> str:
    """Markdown tables for docs/lamellae-dynamics.md from dynamics archives."""
    from pipeline.archive import open_archive

    rows = []
    params = None
    for p in paths:
        ds, prov = open_archive(p)
        ds.attrs["scene"] = prov.scene
        r = summary_row(ds)
        r["path"] = str(p)
        r["preset"] = str(prov.solver_settings.get("preset", ""))
        if prov.scene == "drying_random":
            r["sensitivity"] = sensitivity_table(ds)
        rows.append(r)
        params = params or (float(ds["d"].values), float(ds["alpha"].values), float(ds["k_b"].values))
    out = ["### Claims of Sec. II.D against the archives", ""] + claims_table(rows)
    out += ["### The model's vertical array", ""]
    out += model_facts(*params, [r["V_over_d"] for r in rows])
    ctl = sorted([r for r in rows if r["scene"] == "controlled"], key=lambda r: -r["V_over_d"])
    if ctl:
        out += ["### Controlled volume (Fig. 4)", "",
                "| V/d | N | stop | t_stop / tau_m | largest bundle | final largest | first dimer t | "
                "first quadrimer t | final sizes | std(phi) final (rad) | max abs(phi) final (rad) | "
                "history of the largest size [from, to) |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in ctl:
            out.append(f"| {r['V_over_d']:.2f} | {r['N']} | {r['status']} | {_fmt(r['t_stop'], 4)} | {r['largest']} | "
                       f"{r['final_max']} | {_fmt(r['t_first_2'], 4)} | {_fmt(r['t_first_4'], 4)} | "
                       f"{r['hist_final']} | {_fmt(r['phi_std_final'])} | {_fmt(r['final_phi_max'])} | "
                       f"{r['max_size_history']} |")
        out.append("")
    for scene, title in (("drying", "Drying with one defect cell (Fig. 5a-b, Movie 3)"),
                         ("drying_random", "Drying with random perturbations (Fig. 5c-d, Movie 4)")):
        for r in [r for r in rows if r["scene"] == scene]:
            out += [f"### {title}", "", "| quantity | value |", "|---|---|"]
            items = [("plates N", r["N"]), ("V/d", f"{r['V_over_d']:.2f}"), ("stop", r["status"]),
                     ("eps (dV/dt = -eps s)", _fmt(r.get("eps"), 4)), ("tau_e (s)", _fmt(r.get("tau_e_s"), 4)),
                     ("first cell dry (tau_m)", _fmt(r.get("t_first_dry"), 5)),
                     ("last cell dry (tau_m)", _fmt(r.get("t_all_dry"), 5)),
                     ("cells dry at the end", f"{r.get('cells_dry')} of {r['N']}"),
                     ("first dimer (tau_m)", _fmt(r["t_first_2"], 4)),
                     ("first quadrimer (tau_m)", _fmt(r["t_first_4"], 4)),
                     ("largest transient bundle", r["largest"]), ("largest bundle at the end", r["final_max"]),
                     ("max abs(phi) at the end (rad)", _fmt(r.get("final_phi_max"), 3)),
                     ("peak number of bundles per size", r["hist_peak"]),
                     (f"first time after {EARLY_AFTER:g} tau_m with >= {EARLY_FRACTION:.0%} of plates bundled",
                      _fmt(r["early_t"], 4)),
                     ("bundles per size then (size:count)", r["early_counts"]),
                     ("size holding most bundled plates then", r["early_dominant"]),
                     ("pattern set (partition unchanged until the first cell dries) at (tau_m)",
                      _fmt(r["pattern_t"], 4)),
                     ("bundles per size then (size:count)", r["pattern_counts"]),
                     ("history of the largest size (tau_m)", r["max_size_history"]),
                     ("bundle rule: tips closer than (1 - f) D, f", _fmt(r["gap_fraction"], 3))]
            for name in ("dimer", "quadrimer"):
                for side in ("right", "left"):
                    if f"v_{name}_{side}" in r:
                        items.append((f"{name} front speed, {side} (plates / tau_m)",
                                      _fmt(r[f"v_{name}_{side}"], 3)))
            out += [f"| {k} | {v} |" for k, v in items]
            out += ["", f"(archive: `{Path(r['path']).name}`, solver preset {r['preset']})", ""]
            if scene == "drying_random":
                out += ["Bundles per size (size:count) under the rule with other gap fractions f "
                        "(the patterns from ~20 tau_m on do not depend on f):", ""]
                out += r["sensitivity"]
    return "\n".join(out)


BEGIN, END = "<!-- BEGIN GENERATED: python -m pipeline.stages.bundles --doc -->", "<!-- END GENERATED -->"


def update_doc(doc: Path, paths) -> None:
    """Replace the generated block of ``doc`` with :func:`markdown_tables` of ``paths``."""
    text = doc.read_text() if doc.exists() else f"{BEGIN}\n{END}\n"
    if BEGIN not in text:
        text += f"\n{BEGIN}\n{END}\n"
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    doc.write_text(f"{head}{BEGIN}\n\n{markdown_tables(paths)}\n{END}{tail}")


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pipeline.stages.bundles",
                                 description="print (or write into a doc) the bundle tables of dynamics archives")
    ap.add_argument("archives", nargs="+", type=Path)
    ap.add_argument("--doc", type=Path, default=None, help="markdown file whose generated block is replaced")
    a = ap.parse_args(argv)
    if a.doc:
        update_doc(a.doc, a.archives)
        print(a.doc)
    else:
        print(markdown_tables(a.archives))
    return 0


if __name__ == "__main__":
    sys.exit(main())
