"""Benchmark of the pillar-array dynamics (scenes pillars_2x2, pillars, pillars_10x16; Sec. III.C).

Three tables, wall time beside error:

1. cost of one force evaluation (one warm-started interface solve on a moved mesh, plus the
   elastica and the repulsion) against the number of pillars, for the fast and default
   meshes (a time step costs three);
2. a 2x2 run to steady state at fixed V/V_flat (``--volume``, default 0.95, where the model
   holds from the start) with each preset against a tight reference (``pillar_dyn_atol``
   1e-4, mesh 0.15 D): wall time, steps, evaluations, final tip-position error, cluster
   assignment;
3. with ``--archives FAST DEFAULT [REF]``: the +exp=pillars archives of a fast and a default
   (and optionally a tighter) run: wall time (provenance), final clusters and their match,
   final tip error.

Usage: ``python benchmarks/bench_pillars_dynamics.py [--sizes 2 4 8 14] [--doc docs/pillars-dynamics.md]``.
Timings are minima over ``--repeat``; quote them with the load average (printed).
No assertion is made on timings.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from dataclasses import replace

import numpy as np

B = 0.08925  # EI/(L^2 sigma D), paper parameters (pipeline/params.py derives it)
ELL = 2.25
K_B = 3 * B / ELL
PRESET_KNOBS = {  # conf/solver/*.yaml pillar_dyn_mesh_size, pillar_dyn_atol
    "fast": (0.15, 3e-3), "default": (0.3, 1e-3), "accurate": (0.2, 3e-4), "reference": (0.15, 1e-4)}


def _iface(preset):
    """The dynamics' interface settings of ``solver=preset`` as the scenes build them
    (conf/solver/PRESET.yaml through ``dynamics_interface_settings``: PRESETS[preset] with the
    yaml's tip layers, Newton tolerance and pillar_dyn_mesh_size)."""
    import tempfile

    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import dynamics_interface_settings

    with tempfile.TemporaryDirectory() as td:
        s = dynamics_interface_settings(prepare(compose(["+exp=pillars_2x2", f"solver={preset}"]), td).ctx)
    assert s.mesh_size == PRESET_KNOBS[preset][0], (preset, s.mesh_size)  # PRESET_KNOBS mirrors conf/solver
    return s


def eval_cost(n: int, preset: str, repeat: int) -> dict:
    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, initial_tips
    from elastocap.pillars.interface import PillarArray

    a = PillarArray(n, n)
    m = TipDynamics(a, B, K_B, _iface(preset), DynamicsSettings(), VolumePath(0.96, 0.96))
    X = initial_tips(a, 0.01, 0.005, np.random.default_rng(0), perturb_boundary=True)
    t0, c0 = time.perf_counter(), time.process_time()
    ev = m(0.0, X)
    cold, cold_cpu = time.perf_counter() - t0, time.process_time() - c0
    times, cpus = [], []
    rng = np.random.default_rng(1)
    for _ in range(repeat):
        Xs = X + 1e-3 * rng.uniform(-1, 1, X.shape)
        t0, c0 = time.perf_counter(), time.process_time()
        m(0.1, Xs)
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return {"n": n * n, "preset": preset, "dofs": ev.sol.dofs, "cold": cold, "warm": min(times),
            "cold_cpu": cold_cpu, "warm_cpu": min(cpus)}


def run_2x2(preset: str, volume: float, steady: float = 1e-3, t_max: float = 60.0) -> dict:
    from elastocap.pillars.clusters import cluster_ids
    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, integrate
    from elastocap.pillars.interface import PillarArray
    from elastocap.pillars.mesh import pillar_bases

    a = PillarArray(2, 2)
    b = pillar_bases(a)
    d = np.array([1.0, 1.0]) - b
    X0 = 0.02 * d / np.linalg.norm(d, axis=1, keepdims=True) + np.array([[1e-3, 0], [0, 0], [0, -1e-3], [0, 0]])
    atol = PRESET_KNOBS[preset][1]
    m = TipDynamics(a, B, K_B, _iface(preset), DynamicsSettings(atol=atol, steady_speed=steady, t_max=t_max),
                    VolumePath(volume, volume))
    t0, c0 = time.perf_counter(), time.process_time()
    r = integrate(m, X0)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"preset": preset, "wall": wall, "cpu": cpu, "steps": len(r.t) - 1, "rejected": r.rejected,
            "evals": r.evaluations, "X": r.X[-1], "t": r.t[-1], "stop": r.stop_reason,
            "ids": cluster_ids(a, r.X[-1])}


#: the scenes' volume path: V/V_flat from 0.97 to 0.90 at 0.1 1/s = 0.001875 per tau_m (epoxy)
SCENE_PATH = (0.97, 0.90, 0.001875)


def run_evaporation(n: int, preset: str, method: str, atol: float | None = None, seed: int = 0,
                    t_max: float = 200.0, dt_max: float = 2.0, volume: float | None = None) -> dict:
    """An n x n array along the scenes' evaporation path (boundary rows leaning inwards by
    0.01 D, interior tips random in +-0.005 D, seeded) to steady state (drift < 1e-3 D/tau_m):
    wall time, steps, interface solves, Jacobians, final tips and clusters."""
    from elastocap.pillars.clusters import cluster_ids
    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, initial_tips, integrate
    from elastocap.pillars.interface import PillarArray

    a = PillarArray(n, n)
    X0 = initial_tips(a, 0.01, 0.005, np.random.default_rng(seed), perturb_boundary=n <= 2)
    atol = PRESET_KNOBS[preset][1] if atol is None else atol
    path = VolumePath(*SCENE_PATH) if volume is None else VolumePath(volume, volume)
    m = TipDynamics(a, B, K_B, _iface(preset), DynamicsSettings(method=method, atol=atol, steady_speed=1e-3,
                                                                t_max=t_max, dt_max=dt_max),
                    path)
    t0 = time.perf_counter()
    r = integrate(m, X0)
    wall = time.perf_counter() - t0
    return {"n": n, "preset": preset, "method": method, "atol": atol, "wall": wall, "steps": len(r.t) - 1,
            "rejected": r.rejected, "evals": r.evaluations, "jac": r.jacobians, "X": r.X[-1], "t": r.t[-1],
            "stop": r.stop_reason, "ids": cluster_ids(a, r.X[-1]), "dt_max_taken": float(np.max(r.dt)),
            "solve_share": r.solve_seconds / r.wall if r.wall > 0 else float("nan"),
            "limits": {k: int(np.sum(r.dt_limit[1:] == k)) for k in np.unique(r.dt_limit[1:])}}


def warm_start_run(n: int, mode: str, preset: str = "fast", profile: bool = False) -> dict:
    """An n x n along the scenes' evaporation path (as :func:`run_evaporation`, bs3) with the
    warm start of this tree (``mode='new'``: height lift and transport on a moved mesh) or
    without it (``'old'``: the latest surface as it is, interpolated by the solver onto a new
    mesh when the tips moved): CPU time, steps, solves, retries, trajectory; with ``profile``
    the share of CPU in the interface solves, the elastica and the rest (cProfile)."""
    import cProfile
    import pstats

    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, initial_tips, integrate
    from elastocap.pillars.elastica import ElasticaTable
    from elastocap.pillars.interface import PillarArray

    a = PillarArray(n, n)
    X0 = initial_tips(a, 0.01, 0.005, np.random.default_rng(0), perturb_boundary=n <= 2)
    kw = {} if mode == "new" else {"height_predictor": False, "transport_hops": 0}
    st = DynamicsSettings(atol=PRESET_KNOBS[preset][1], steady_speed=1e-3, t_max=200.0, **kw)
    m = TipDynamics(a, B, K_B, _iface(preset), st, VolumePath(*SCENE_PATH), table=ElasticaTable(n=500))
    pr = cProfile.Profile() if profile else None
    c0, w0 = time.process_time(), time.perf_counter()
    if pr:
        pr.enable()
    r = integrate(m, X0)
    if pr:
        pr.disable()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    share = {}
    if pr:
        stats = pstats.Stats(pr).stats
        def cum(name):
            return sum(v[3] for k, v in stats.items() if k[2] == name and "pillars" in k[0])
        tot = cum("integrate")
        share = {"solve": cum("solve_interface") / tot, "elastica": cum("elastic_forces") / tot}
    ist = r.interface_stats
    return {"n": n, "mode": mode, "cpu": cpu, "wall": wall, "steps": len(r.t) - 1, "rejected": r.rejected,
            "solves": ist.get("solves", 0) + ist.get("retry_solves", 0) + ist.get("transport_solves", 0),
            "retries": ist.get("retries", 0), "transported": ist.get("transported", 0), "t": r.t, "X": r.X,
            "stop": r.stop_reason, "newton": r.newton_iterations, "share": share}


def warm_start_table(sizes, preset="fast") -> list[str]:
    """Before/after of the warm start on the scenes' evaporation path (same tree, same seed)."""
    out = ["| pillars | warm start | stop | t_end (tau_m) | accepted steps | rejected | interface solves | retried warm "
           "solves | transported | Newton iterations | CPU (s) | CPU per accepted step (s) | CPU per solve (s) | share of CPU in "
           "solve_interface / elastica | largest tip difference to the old warm start along the run / at the end (D) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in sizes:
        rows = [warm_start_run(n, m, preset, profile=True) for m in ("old", "new")]
        old = rows[0]
        for r in rows:
            tt = np.linspace(0.0, min(old["t"][-1], r["t"][-1]), 400)
            Xo = np.stack([np.interp(tt, old["t"], old["X"][:, k, c]) for k in range(n * n) for c in (0, 1)])
            Xr = np.stack([np.interp(tt, r["t"], r["X"][:, k, c]) for k in range(n * n) for c in (0, 1)])
            diff = f"{np.max(np.abs(Xr - Xo)):.1e} / {np.max(np.abs(r['X'][-1] - old['X'][-1])):.1e}"
            sh = r["share"]
            out.append(f"| {n}x{n} | {r['mode']} | {r['stop']} | {r['t'][-1]:.1f} | {r['steps']} | {r['rejected']} | "
                       f"{r['solves']} | {r['retries']} | {r['transported']} | {r['newton']} | {r['cpu']:.1f} | "
                       f"{r['cpu'] / max(r['steps'], 1):.2f} | {r['cpu'] / max(r['solves'], 1):.3f} | "
                       f"{100 * sh.get('solve', float('nan')):.0f} % / {100 * sh.get('elastica', float('nan')):.0f} % | "
                       f"{'-' if r is old else diff} |")
            print(out[-1], flush=True)
    return out


def method_table(n: int, preset: str, methods=("bs3", "ros2"), ref_atol: float = 1e-5,
                 dt_max: float = 10.0, volume: float | None = None) -> list[str]:
    """Each method at the preset's atol and the tight reference (the first method at
    ``ref_atol`` on the same mesh): time-integration error alone."""
    rows = [run_evaporation(n, preset, m, dt_max=dt_max, volume=volume) for m in methods]
    for r in rows:
        print(r["method"], r["wall"], r["steps"], r["evals"], r["stop"], flush=True)
    ref = run_evaporation(n, preset, "bs3", atol=ref_atol, dt_max=dt_max, volume=volume)
    where = ("along the scenes' evaporation path (0.97 -> 0.90 at 0.001875 per tau_m, then held)" if volume is None
             else f"at fixed V/V_flat = {volume:g}")
    out = ["", f"{n}x{n} {where} (boundary tilt 0.01 D, random 0.005 D) to "
           f"steady state, `{preset}` mesh; error against bs3 at atol {ref_atol:g} on the same mesh "
           f"(time-integration error alone), dt_max {dt_max:g} tau_m:", "",
           "| method | atol (D) | wall (s) | steps | rejected | interface solves | Jacobians | solves per tau_m | "
           "largest step (tau_m) | t_end (tau_m) | stop | max final tip error (D) | clusters as reference | "
           "share of wall in interface solves | accepted steps limited by |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows + [ref]:
        out.append(f"| {r['method']}{' (reference)' if r is ref else ''} | {r['atol']:g} | {r['wall']:.1f} | "
                   f"{r['steps']} | {r['rejected']} | {r['evals']} | {r['jac']} | {r['evals'] / r['t']:.2f} | "
                   f"{r['dt_max_taken']:.2f} | {r['t']:.1f} | {r['stop']} | {np.max(np.abs(r['X'] - ref['X'])):.2e} | "
                   f"{'yes' if np.array_equal(r['ids'], ref['ids']) else 'no'} | {100 * r['solve_share']:.1f} % | "
                   + ", ".join(f"{k} {v}" for k, v in sorted(r["limits"].items(), key=lambda kv: -kv[1])) + " |")
        print(out[-1], flush=True)
    return out


def growth_rate(n: int, volume: float, preset: str, t_end: float = 12.0, amplitude: float = 1e-3) -> float:
    """Growth rate (1/tau_m) of a small random perturbation of the vertical n x n array at fixed
    V/V_flat: slope of ln max|dX/dt| over the second half of the run (the dominant mode has
    taken over by then); positive: the vertical array collapses at this volume.  The speed,
    not |X|, is fitted: on a mesh without the lattice symmetry the discrete vertical state
    carries small spurious forces, which shift the equilibrium but not the rate at which the
    velocity grows or decays (dv/dt = J v for dX/dt = J (X - X*))."""
    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, integrate

    from elastocap.pillars.interface import PillarArray

    a = PillarArray(n, n)
    X0 = amplitude * np.random.default_rng(0).uniform(-1, 1, (a.n_pillars, 2))
    m = TipDynamics(a, B, K_B, _iface(preset), DynamicsSettings(atol=1e-5, rtol=1e-3, t_max=t_end,
                                                                steady_speed=1e-12), VolumePath(volume, volume))
    r = integrate(m, X0)
    amp = np.log(r.speed)
    late = r.t >= 0.5 * r.t[-1]
    return float(np.polyfit(r.t[late], amp[late], 1)[0])


def collapse_sweep(sizes, volumes, preset):
    """Growth rates on a volume grid and the interpolated collapse volume (rate = 0), with the
    linear-stability critical volume of elastocap.pillars.stability on the same mesh settings."""
    from elastocap.pillars.interface import PillarArray
    from elastocap.pillars.stability import critical_volume

    rows = []
    lin = critical_volume(PillarArray(2, 2), K_B, _iface(preset), bracket=(0.95, 0.99), xtol=1e-4)
    for n in sizes:
        rates = np.array([growth_rate(n, v, preset) for v in volumes])
        v = np.asarray(volumes, float)
        order = np.argsort(v)
        v, rt = v[order], rates[order]
        cross = np.nonzero(np.diff(np.sign(rt)))[0]
        vc = float("nan")
        if cross.size:
            i = cross[-1]
            vc = float(v[i] - rt[i] * (v[i + 1] - v[i]) / (rt[i + 1] - rt[i]))
        rows.append({"n": n, "volumes": v, "rates": rt, "collapse": vc})
        print(n, list(zip(v.round(4), rt.round(4))), vc, flush=True)
    return rows, float(lin["volume_fraction"])


def compare_archives(paths):
    from pipeline.archive import open_archive

    out = []
    ref = None
    for p in paths:
        ds, prov = open_archive(p)
        row = {"path": os.path.basename(os.path.dirname(p)) or p,
               "wall": float(getattr(prov, "extra", {}).get("wall_time_s", float("nan"))) if prov else float("nan"),
               "X": np.asarray(ds["X"].values)[-1], "ids": np.asarray(ds["cluster_id"].values)[-1],
               "fourfold": int(ds["n_fourfold"]), "rhombi": int(ds["n_rhombus"]), "squares": int(ds["n_square"]),
               "stop": str(ds.attrs.get("stop_reason")), "t": float(ds["tau"].values[-1]),
               "largest": int(np.asarray(ds["largest_cluster"].values)[-1]),
               "mesh": float(ds["mesh_size"]), "atol": float(ds["atol"]), "evals": int(ds["evaluations"])}
        out.append(row)
    ref = out[-1]
    for r in out:
        r["dX"] = float(np.max(np.abs(r["X"] - ref["X"])))
        r["mismatch"] = int(np.sum(r["ids"] != ref["ids"]))
    return out


#: a perturbation (D) below this many times the larger step tolerance of two runs is not resolved
#: by them: the lattice symmetries it breaks by less count as symmetries of the initial state
#: when their final assignments are compared (session 9's proposal: each component of the
#: perturbation at least ~10 pillar_dyn_atol)
RESOLVE_FACTOR = 10.0


def compare_assignments(arr, ds, ref, factor: float = RESOLVE_FACTOR) -> dict:
    """The final assignments of two archives of one array as partitions
    (:func:`elastocap.pillars.clusters.matching_symmetry`): ``plain`` (labels aside),
    ``group`` (names of the lattice symmetries that keep both initial states within ``tol =
    factor * max(atol)``), ``via`` (the symmetry of ``group`` that maps the run's partition onto
    the reference's, None if none does)."""
    from elastocap.pillars.clusters import matching_symmetry, same_partition, state_symmetries

    ids, rids = np.asarray(ds["cluster_id"].values)[-1], np.asarray(ref["cluster_id"].values)[-1]
    tol = factor * max(float(ds["atol"]), float(ref["atol"]))
    mine = state_symmetries(arr, np.asarray(ds["X"].values)[0], tol)
    theirs = {g.name for g in state_symmetries(arr, np.asarray(ref["X"].values)[0], tol)}
    group = [g for g in mine if g.name in theirs]
    g = matching_symmetry(ids, rids, group)
    return {"plain": same_partition(ids, rids), "tol": tol, "group": [h.name for h in group],
            "via": None if g is None else g.name}


def _assignment_map(bases, ids) -> str:
    """The final assignment drawn as rows of letters (top row = largest y), one letter per
    cluster in reading order, '.' for a lone pillar: e.g. ``.AA/BCC/BCC`` (mirror images of
    one pattern read differently)."""
    ids = np.asarray(ids)
    order = np.lexsort((np.round(bases[:, 0], 6), -np.round(bases[:, 1], 6)))
    letters, out, prev = {}, [], None
    for k in order:
        if prev is not None and round(float(bases[k, 1]), 6) != prev:
            out.append("/")
        prev = round(float(bases[k, 1]), 6)
        c = int(ids[k])
        out.append("." if c < 0 else letters.setdefault(c, chr(ord("A") + len(letters))))
    return "".join(out)


def _divergence_time(ds, ref, threshold: float) -> float:
    """First output time (tau_m) at which some tip of ``ds`` is farther than ``threshold`` (D)
    from the same tip of ``ref`` (``ref`` linearly interpolated in time); nan: never, over the
    common time span."""
    t, X = np.asarray(ds["tau"].values, float), np.asarray(ds["X"].values, float)
    tr, Xr = np.asarray(ref["tau"].values, float), np.asarray(ref["X"].values, float)
    sel = t <= min(t[-1], tr[-1])
    t, X = t[sel], X[sel]
    flat = Xr.reshape(len(tr), -1)
    Xi = np.stack([np.interp(t, tr, flat[:, j]) for j in range(flat.shape[1])], axis=1).reshape(X.shape)
    d = np.max(np.linalg.norm(X - Xi, axis=-1), axis=-1)
    hit = np.nonzero(d > threshold)[0]
    return float(t[hit[0]]) if len(hit) else float("nan")


def _layers(prov) -> str:
    """The archived tip layers of the dynamics' interface (extra_interface_settings)."""
    import json

    raw = (getattr(prov, "extra", None) or {}).get("interface_settings") if prov is not None else None
    if isinstance(raw, str):
        raw = json.loads(raw)
    if not raw:
        return "?"
    return (f"{raw['ring_segments']}, {raw['layer_growth']:g}, {raw['layer_first']:.3g}, {raw['min_angle']:g}, "
            f"{raw['newton_tol']:g}")


def _run_label(p, paths) -> str:
    """A run's name in the tables: its directory's name, followed by the directory above its
    ``runs`` folder when another of ``paths`` has the same name (e.g. a rerun of an older
    archive: ``d_s6p06 (pfast10)``)."""
    name = os.path.basename(os.path.dirname(p)) or p
    same = [q for q in paths if (os.path.basename(os.path.dirname(q)) or q) == name]
    if len({os.path.abspath(q) for q in same}) < 2:
        return name
    parts = os.path.abspath(p).split(os.sep)
    top = parts[-4] if len(parts) >= 4 and parts[-3] == "runs" else os.path.dirname(os.path.dirname(os.path.abspath(p)))
    return f"{name} ({top})"


def _load(prov) -> str:
    """The archived load averages (1 min) at the start and the end of the run."""
    ex = (getattr(prov, "extra", None) or {}) if prov is not None else {}
    l0, l1 = ex.get("load_average_start"), ex.get("load_average_end")
    return f"{l0[0]:.1f}, {l1[0]:.1f}" if l0 and l1 else "not recorded"


def _min_gap(ds) -> str:
    """Smallest edge-to-edge tip gap (D) of any pillar to a fellow member of its cluster at the
    end (the archive's ``cluster_gap``): the contact range when some cluster is held in contact."""
    g = np.asarray(ds["cluster_gap"].values)[-1] if "cluster_gap" in ds else np.array([np.nan])
    return "no cluster" if not np.any(np.isfinite(g)) else f"{np.nanmin(g):.4f}"


def _false_steady(ds) -> str:
    """The archive's count of steady candidates that the fresh re-evaluation rejected
    (``rejected_false_steady``, session 10's steady recheck); archives made before the
    recheck existed do not have it."""
    return str(int(ds["rejected_false_steady"])) if "rejected_false_steady" in ds else "(before the recheck)"


def knob_rows(paths, ref_path, thresholds=(0.01, 0.05)) -> str:
    """One row per run of one array and seed that differ in solver knobs / the perturbation
    amplitude (issue 13: which knob sets the fast preset's final clusters apart from the
    default's): the overrides that are not common to every run, stop, CPU, final clusters,
    whether the final assignment (as a partition of the pillars) is the reference run's, as it is
    and modulo the lattice symmetries that both initial states keep within ``RESOLVE_FACTOR``
    times the larger step tolerance (:func:`compare_assignments`), the
    largest final tip distance to the reference and the first time the tips part from the
    reference's by more than each of ``thresholds`` (D)."""
    from pipeline.archive import open_archive
    import sys

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from pipeline.figures.pillars_dynamics import _step_stats

    runs = []
    for p in paths:
        ds, prov = open_archive(p)
        runs.append((p, ds, prov))
    over = [set(str(w) for w in (prov.overrides if prov is not None else [])) for _, _, prov in runs]
    common = set.intersection(*over) if over else set()
    rds, _ = open_archive(ref_path)
    rX = np.asarray(rds["X"].values)[-1]
    head = ["| run | overrides besides the common ones | atol (D) | mesh (D) | tip layers: ring segments, growth, "
            "first ring, min angle (deg), Newton tol | stop | t_end (tau_m) | V/V_flat at the end | "
            "steady candidates rejected by the fresh recheck | accepted steps | interface solves | "
            "CPU (s) | load average (start, end) | interior tips at t = 0 (x, y; D) | final clusters (size: count) | "
            "smallest tip gap within a cluster at the end (D) | final assignment (rows from the top, '.' lone) | "
            "same partition as the reference | lattice symmetries both initial states keep within "
            f"{RESOLVE_FACTOR:g} atol | same partition modulo those (via) | "
            "largest final tip distance to the reference (D) | "
            + " | ".join(f"tips part from the reference's by > {th:g} D at t (tau_m)" for th in thresholds) + " |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|" + "---|" * len(thresholds)]
    rows = []
    for (p, ds, prov), ov in zip(runs, over):
        name = _run_label(p, list(paths) + [ref_path])
        extra = " ".join(sorted(w for w in ov if w not in common and not w.startswith("exp.wall_time_limit")))
        if "tau" not in ds.sizes:  # a failed run's archive holds no trajectory
            err = str(ds.attrs.get("failure_reason", "no trajectory stored"))[:160].replace("|", "\\|")
            rows.append(f"| {name} | {extra or '(none)'} | | | {ds.attrs.get('status', 'failed')}: {err} |"
                        + " |" * (16 + len(thresholds)))
            continue
        st = _step_stats(ds, prov)
        counts = np.asarray(ds["cluster_counts"].values)[-1]
        sizes = np.asarray(ds["cluster_size"].values)
        csz = ", ".join(f"{sz}: {c}" for sz, c in zip(sizes, counts) if c)
        from pipeline.figures.pillars_dynamics import _array_of
        from elastocap.pillars.mesh import pillar_bases

        arr = _array_of(ds)
        bases = pillar_bases(arr)
        amap = _assignment_map(bases, np.asarray(ds["cluster_id"].values)[-1])
        inner = ((bases[:, 0] > 1) & (bases[:, 0] < arr.nx - 1) & (bases[:, 1] > 1) & (bases[:, 1] < arr.ny - 1))
        X0 = np.asarray(ds["X"].values)[0][inner]
        x0 = "; ".join(f"{x:+.4f}, {y:+.4f}" for x, y in X0) if len(X0) <= 2 else f"{len(X0)} tips"
        dX = float(np.max(np.linalg.norm(np.asarray(ds["X"].values)[-1] - rX, axis=-1)))
        isref = os.path.abspath(p) == os.path.abspath(ref_path)
        cmp = compare_assignments(arr, ds, rds)
        group = ", ".join(n for n in cmp["group"] if n != "identity") or "identity only"
        if isref:
            same, modulo = "(reference)", "(reference)"
        else:
            same = "yes" if cmp["plain"] else "no"
            modulo = "no" if cmp["via"] is None else ("yes" if cmp["via"] == "identity" else f"yes ({cmp['via']})")
        lay = _layers(prov)
        tdiv = " | ".join("(reference)" if isref else
                          (lambda v: "never" if np.isnan(v) else f"{v:.1f}")(_divergence_time(ds, rds, th))
                          for th in thresholds)
        rows.append(f"| {name} | {extra or '(none)'} | {float(ds['atol']):g} | {float(ds['mesh_size']):g} | {lay} | "
                    f"{ds.attrs.get('stop_reason') or ds.attrs.get('status')} | {float(ds['tau'].values[-1]):.1f} | "
                    f"{float(np.asarray(ds['V_over_Vflat'].values)[-1]):.4f} | {_false_steady(ds)} | {st['steps']} | "
                    f"{int(ds['interface_solves']) if 'interface_solves' in ds else int(ds['evaluations'])} | {st['cpu_txt']} | {_load(prov)} | {x0} | {csz} | {_min_gap(ds)} | `{amap}` | {same} | {group} | {modulo} | "
                    f"{dX:.3g} | {tdiv} |")
    note = (f"Common overrides: `{' '.join(sorted(w for w in common if not w.startswith('exp.wall_time_limit')))}`; "
            f"reference: `{_run_label(ref_path, list(paths) + [ref_path])}`.")
    return "\n".join([note, ""] + head + rows)


#: fourfold tips count as touching when their edge-to-edge gap is at most this many times the
#: contact model's gap (``repulsion_range * 2 rho``: hard contact holds touching tips there)
TOUCH_FACTOR = 2.0


def _contact_gap(ds, prov, arr) -> float:
    """The gap (D) at which the run's contact model holds touching tips: ``repulsion_range``
    (archived dynamics settings; the paper's 10 % when not archived) times the tip diameter."""
    import json

    raw = (getattr(prov, "extra", None) or {}).get("dynamics_settings") if prov is not None else None
    if isinstance(raw, str):
        raw = json.loads(raw)
    return float((raw or {}).get("repulsion_range", 0.1)) * 2.0 * arr.tip_radius


def fourfold_rows(paths, touch_factor: float = TOUCH_FACTOR) -> str:
    """Every fourfold cluster at the end of each archive (issue 13 section 4: rhombus / square
    counts), classified by shape (:func:`elastocap.pillars.clusters.fourfold_shapes`: rhombus,
    square, irregular) and by contact (:func:`~elastocap.pillars.clusters.fourfold_contact`
    from the four side gaps and the archived ``cluster_gap``: touching, two touching dimers,
    loose), one row per run, then the counts over all runs, and the irregular clusters whose
    smallest angle is below the rhombus angle (near-rhombi that the side rule would reject)."""
    from pipeline.archive import open_archive
    from pipeline.figures.pillars_dynamics import _array_of, _contact_mode, _override, _step_stats
    from elastocap.pillars.clusters import (FOURFOLD_CONTACTS, RHOMBUS_ANGLE, ClusterSettings, fourfold_contact,
                                            fourfold_shapes)

    cs = ClusterSettings()
    shapes_ = ("rhombus", "square", "irregular")
    tot = {(a, b): 0 for a in shapes_ for b in FOURFOLD_CONTACTS}
    near, angles, touches, rel = [], [], set(), []
    head = ["| run | pillars | seed | preset | method, contact | perturbation (D) | stop | t_end (tau_m) | V/V_flat at the end | "
            "steady candidates rejected by the fresh recheck | CPU (s) | final clusters (size: count) | "
            "fourfold clusters: shape, contact (smallest angle deg, side spread r_s, largest side gap D) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for p in paths:
        ds, prov = open_archive(p)
        name = _run_label(p, paths)
        arr = _array_of(ds)
        X = np.asarray(ds["X"].values)[-1]
        ids = np.asarray(ds["cluster_id"].values)[-1]
        gap = np.asarray(ds["cluster_gap"].values)[-1]
        touch = touch_factor * _contact_gap(ds, prov, arr)
        touches.add(round(touch, 6))
        cells = []
        for f in fourfold_shapes(arr, X, ids, cs):
            c = fourfold_contact(f["side_gaps"], gap[f["members"]], touch)
            rel += [float(g) / (touch / touch_factor) for g in (*f["side_gaps"], *gap[f["members"]]) if np.isfinite(g)]
            tot[(f["shape"], c)] += 1
            angles.append((f["angle"], f["side_spread"], f["shape"]))
            if f["shape"] == "irregular" and f["angle"] < RHOMBUS_ANGLE:
                near.append(f"{name}: {f['angle']:.1f} deg, r_s {f['side_spread']:.2f}, {c}")
            cells.append(f"{f['shape']}, {c} ({f['angle']:.1f}, {f['side_spread']:.2f}, {f['side_gap']:.3f})")
        counts = np.asarray(ds["cluster_counts"].values)[-1]
        sizes = np.asarray(ds["cluster_size"].values)
        csz = ", ".join(f"{sz}: {c}" for sz, c in zip(sizes, counts) if c)
        st = _step_stats(ds, prov)
        rows.append(f"| {name} | {arr.nx}x{arr.ny} | {_override(prov, 'seed', '0')} | {_override(prov, 'solver', 'default')} | "
                    f"{str(ds['time_stepping'].values) if 'time_stepping' in ds else 'bs3'}, {_contact_mode(prov)} | "
                    f"{_override(prov, 'exp.perturbation', '(scene)')} | {ds.attrs.get('stop_reason')} | "
                    f"{float(ds['tau'].values[-1]):.1f} | {float(np.asarray(ds['V_over_Vflat'].values)[-1]):.4f} | "
                    f"{_false_steady(ds)} | {st['cpu_txt']} | {csz} | {'; '.join(cells) or 'none'} |")
    n = sum(tot.values())
    tab = ["| shape \\ contact | " + " | ".join(FOURFOLD_CONTACTS) + " | all |", "|---|" + "---|" * (len(FOURFOLD_CONTACTS) + 1)]
    for a in shapes_:
        tab.append(f"| {a} | " + " | ".join(str(tot[(a, b)]) for b in FOURFOLD_CONTACTS)
                   + f" | {sum(tot[(a, b)] for b in FOURFOLD_CONTACTS)} |")
    tab.append("| all | " + " | ".join(str(sum(tot[(a, b)] for a in shapes_)) for b in FOURFOLD_CONTACTS) + f" | {n} |")
    tt = ", ".join(f"{t:g}" for t in sorted(touches))
    rule = (f"Shape (`elastocap/pillars/clusters.py`): the four sides equal (spread over their mean below "
            f"`square_tol` = {cs.square_tol:g}, else irregular), then a rhombus when the smallest interior angle is "
            f"below {RHOMBUS_ANGLE:g} deg, else a square.  Contact (`fourfold_contact`): touching when all four "
            f"sides' edge-to-edge gaps are at most {touch_factor:g} x the contact gap (= {tt} D), two touching dimers "
            f"when every member's archived `cluster_gap` is (the ring open), loose otherwise.")
    equal = [a for a, r, sh in angles if sh != "irregular"]
    r_eq = [r for a, r, sh in angles if sh != "irregular"]
    r_ir = [r for a, r, sh in angles if sh == "irregular"]
    fmt = lambda v, f, u="": "(none)" if not v else format(f(v), ".3g") + u  # noqa: E731
    summary = (f"{n} fourfold clusters at the end of {len(paths)} runs; smallest interior angle over all: "
               f"{fmt([a for a, _, _ in angles], min, ' deg')}, over the equal-sided ones (rhombi and squares): "
               f"{fmt(equal, min, ' deg')} (a rhombus angle anywhere below it gives the same counts); side spread "
               f"r_s of the equal-sided ones up to {fmt(r_eq, max)}, of the irregular ones from {fmt(r_ir, min)} "
               f"(a `square_tol` in between gives the same counts); irregular ones with a smallest angle below "
               f"{RHOMBUS_ANGLE:g} deg (near-rhombi the side rule rejects): " + ("; ".join(near) if near else "none") + "; "
               f"gaps (sides and members' `cluster_gap`) over the contact gap: the largest counted as touching "
               f"{fmt([r for r in rel if r <= touch_factor], max)}, the smallest not {fmt([r for r in rel if r > touch_factor], min)} "
               f"(a `--touch-factor` in between gives the same counts).")
    return "\n".join(head + rows + ["", rule, "", "Counts over the runs above (shape against contact):", ""] + tab
                      + ["", summary])


def settings_check(paths) -> list[str]:
    """For each pillar-dynamics archive: the dynamics' interface settings rebuilt from its
    archived overrides with this tree, against the archived ones (``extra_interface_settings``):
    'same' or the differing fields (archived, now).  Same settings: the run is reproduced."""
    import tempfile

    from pipeline.archive import open_archive
    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import dynamics_interface_settings
    from pipeline.scenes.pillars_interface import settings_record

    logging.getLogger("pipeline").setLevel(logging.ERROR)
    out = []
    for p in paths:
        _, prov = open_archive(p)
        old = (prov.extra or {}).get("interface_settings") if prov is not None else None
        name = os.path.basename(os.path.dirname(p)) or p
        if not old:
            out.append(f"{name}: no interface settings archived")
            continue
        with tempfile.TemporaryDirectory() as td:
            new = settings_record(dynamics_interface_settings(prepare(compose(list(prov.overrides)), td).ctx))
        diff = {k: (old[k], new[k]) for k in old if k in new and old[k] != new[k]}
        out.append(f"{name}: " + ("same" if not diff else f"differs {diff}") + " (" + " ".join(prov.overrides) + ")")
    return out


EXISTENCE_MESHES = ("fast", "default", "default_x1.5")


def _existence_settings(name):
    from elastocap.pillars.interface import PRESETS

    if name == "fast":
        return replace(PRESETS["fast"], mesh_size=PRESET_KNOBS["fast"][0])  # the dynamics' fast mesh
    if name == "default_x1.5":
        return PRESETS["default"].refined(1.5)
    if name == "fast_x1.5":
        return replace(PRESETS["fast"], mesh_size=PRESET_KNOBS["fast"][0]).refined(1.5)
    return PRESETS[name]


def existence_at(archive, meshes=EXISTENCE_MESHES, log=None):
    """Existence limit (interface_existence.existence_limit: continuation from V_flat to where the
    surface turns vertical at a tip edge) at the tips of the archive's last state, on meshes refined
    in turn; one JSON line per mesh to ``log`` (append) and stdout."""
    import json

    from elastocap.pillars.interface import PillarArray, existence_limit
    from pipeline.archive import open_archive

    ds, _ = open_archive(archive)
    X = np.asarray(ds["X"].values)[-1]
    h = np.asarray(ds["tip_height"].values)[-1]
    arr = PillarArray(int(ds.attrs["nx"]), int(ds.attrs["ny"]), float(ds["rho"]), float(ds["ell"]))
    rows = []
    for name in meshes:
        t0 = time.process_time()
        try:
            r = existence_limit(arr, X, h, _existence_settings(name), step=0.01)
        except Exception as e:  # a continuation that fails on this mesh is a row too (no verdict)
            row = dict(mesh=name, limit=float("nan"), err=float("nan"), reason=f"failed ({type(e).__name__}: "
                       f"{str(e).split(';')[0][:90]})", last=float("nan"), tip=None,
                       cpu=round(time.process_time() - t0, 1), load=os.getloadavg()[0])
        else:
            lo = r["lower"]
            row = dict(mesh=name, limit=lo["volume_fraction"], err=lo.get("extrapolation_error"), reason=lo["reason"],
                       last=lo["last_admissible"], tip=lo["tip"], cpu=round(time.process_time() - t0, 1),
                       load=os.getloadavg()[0])
        print(json.dumps(row), flush=True)
        if log:
            with open(log, "a") as f:
                f.write(json.dumps(row) + "\n")
        rows.append(row)
    return rows


def existence_block(archive, rows) -> str:
    from pipeline.archive import open_archive

    ds, prov = open_archive(archive)
    X = np.asarray(ds["X"].values)[-1]
    b = np.asarray(ds["base_position"].values)
    c = b + X
    d = np.linalg.norm(c[:, None] - c[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    gap = float(d.min() - 2 * float(ds["rho"]))
    lines = [f"Last pinned state of `{archive}` ({prov.scene if prov else ''}, overrides {prov.overrides if prov else []}, "
             f"git {prov.git_commit[:8] if prov else '?'}): stop `{ds.attrs.get('stop_reason')}` at "
             f"V/V_flat = {float(ds['V_over_Vflat'].values[-1]):.4f}, t = {float(ds['tau'].values[-1]):.2f} tau_m, "
             f"smallest tip gap {gap:.3f} D, largest |X| {np.max(np.linalg.norm(X, axis=1)):.3f} D.", "",
             "Existence limit of a pinned surface at exactly these tips (continuation from V_flat, "
             "`existence_limit`, step 0.01):", "",
             "| mesh | lower existence limit V/V_flat | extrapolation error | criterion | last solved | tip | CPU (s) | load |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['limit']:.4f} | {r['err']:.1e} | {r['reason']} | {r['last']:.4f} | "
                     f"{r['tip']} | {r['cpu']:.0f} | {r['load']:.1f} |" if r.get("load") is not None else
                     f"| {r['mesh']} | {r['limit']:.4f} | {r['err']:.1e} | {r['reason']} | {r['last']:.4f} | "
                     f"{r['tip']} | {r['cpu']:.0f} | n/a |")
    return "\n".join(lines)


def _with_command(text: str, argv) -> str:
    """``text`` with the command line that made it (for a generated block)."""
    import sys

    cmd = "python benchmarks/bench_pillars_dynamics.py " + " ".join(sys.argv[1:] if argv is None else argv)
    return f"{text}\n\n(`{cmd}`)"


def main(argv=None) -> int:
    logging.getLogger("skfem").setLevel(logging.WARNING)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 8, 14])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--volume", type=float, default=0.95)
    ap.add_argument("--skip-2x2", action="store_true")
    ap.add_argument("--steady", type=float, default=1e-3, help="steady-state tip drift of the 2x2 preset runs")
    ap.add_argument("--t-max", type=float, default=60.0, help="time limit (tau_m) of the 2x2 preset runs")
    ap.add_argument("--sweep", type=int, nargs="*", default=None,
                    help="array sizes n (n x n) of the collapse-volume sweep, e.g. --sweep 2 4")
    ap.add_argument("--sweep-volumes", type=float, nargs="+", default=[0.955, 0.96, 0.965, 0.97, 0.975])
    ap.add_argument("--sweep-preset", default="default")
    ap.add_argument("--skip-cost", action="store_true")
    ap.add_argument("--methods", type=int, default=None,
                    help="n: compare bs3 and ros2 on an n x n along the scenes' evaporation path")
    ap.add_argument("--methods-preset", default="fast")
    ap.add_argument("--methods-volume", type=float, default=None,
                    help="fixed V/V_flat of the method comparison (default: the scenes' evaporation path)")
    ap.add_argument("--warm-start", type=int, nargs="*", default=None,
                    help="array sizes n: the warm start of this tree against the old one on an n x n along the "
                    "scenes' evaporation path (block 'bench_pillars_warm_start')")
    ap.add_argument("--archives", nargs="+", default=None,
                    help="+exp=pillars archives (fast first, the tightest last) to compare")
    ap.add_argument("--doc", default=None, help="splice the tables into this markdown file's "
                    "'bench_pillars_dynamics' generated block")
    ap.add_argument("--readme", default=None, help="splice the tables into this file's block as well")
    ap.add_argument("--existence-at", default=None, help="archive: existence limit at its last state's tips on "
                    "refined meshes, into the 'pillars_2x2_final_existence' block of --errata")
    ap.add_argument("--existence-log", default=None, help="JSON lines: append the rows computed here; with "
                    "--existence-from-log render that log instead of computing")
    ap.add_argument("--existence-from-log", action="store_true")
    ap.add_argument("--existence-meshes", nargs="+", default=list(EXISTENCE_MESHES),
                    help="meshes of the existence table: fast, fast_x1.5, default, default_x1.5")
    ap.add_argument("--knobs", nargs="+", default=None, help="archives of one array and seed that differ in "
                    "solver knobs or the perturbation: final clusters against --knobs-ref (knob_rows)")
    ap.add_argument("--knobs-ref", default=None, help="reference archive of --knobs (default: the first)")
    ap.add_argument("--knobs-block", default="bench_pillars_knobs", help="generated block of --doc for --knobs")
    ap.add_argument("--fourfolds", nargs="+", default=None, help="pillar-dynamics archives: every fourfold "
                    "cluster at the end by shape and contact, and the counts (issue 13 section 4)")
    ap.add_argument("--fourfolds-block", default="bench_pillars_fourfolds", help="generated block of --doc for --fourfolds")
    ap.add_argument("--touch-factor", type=float, default=TOUCH_FACTOR, help="tips touch within this many "
                    "contact gaps (repulsion_range x tip diameter)")
    ap.add_argument("--check-settings", nargs="+", default=None, help="pillar-dynamics archives: are their archived "
                    "interface settings what this tree builds from their overrides (settings_check)")
    ap.add_argument("--cost-block", default=None, help="generated block of --doc that receives the cost table alone "
                    "(with the fitted growth with N)")
    ap.add_argument("--presets-block", default=None, help="generated block of --doc that receives the 2x2 preset "
                    "table alone (default: it joins the 'bench_pillars_dynamics' block)")
    ap.add_argument("--errata", default=None, help="errata markdown file of the existence block")
    ap.add_argument("--existence-block", default="pillars_2x2_final_existence",
                    help="name of the generated block of --errata that receives the existence table")
    a = ap.parse_args(argv)
    if a.fourfolds:
        from _splice import emit

        emit(_with_command(fourfold_rows(a.fourfolds, a.touch_factor), argv), a.doc, a.fourfolds_block)
        return 0
    if a.check_settings:
        lines = settings_check(a.check_settings)
        print("\n".join(lines))
        print(f"{sum(x.split(': ', 1)[1].startswith('same') for x in lines)} of {len(lines)} archives: same settings")
        return 0
    if a.knobs:
        from _splice import emit

        emit(_with_command(knob_rows(a.knobs, a.knobs_ref or a.knobs[0]), argv), a.doc, a.knobs_block)
        return 0
    if a.existence_at:
        import json

        if a.existence_from_log:
            rows = [json.loads(x) for x in open(a.existence_log) if x.strip()]
        else:
            rows = existence_at(a.existence_at, meshes=a.existence_meshes, log=a.existence_log)
            if a.existence_log:  # every mesh computed so far (this call appended its rows)
                rows = [json.loads(x) for x in open(a.existence_log) if x.strip()]
        text = existence_block(a.existence_at, rows)
        print(text)
        if a.errata:
            from _splice import splice

            splice(a.errata, a.existence_block, text)
        return 0
    load = os.getloadavg()
    lines = [f"Load average at the start: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (2 cores; "
             "`python benchmarks/bench_pillars_dynamics.py`).", "",
             "Cost of one force evaluation (warm interface solve on a moved mesh; a step costs three):", "",
             "| pillars | preset | dofs | cold solve CPU (s) | warm evaluation CPU (s) | warm evaluation wall (s) | "
             "CPU per pillar (ms) | bs3 step (3 evaluations, CPU s) |",
             "|---|---|---|---|---|---|---|---|"]
    costs = []
    for n in ([] if a.skip_cost else a.sizes):
        for preset in ("fast", "default"):
            r = eval_cost(n, preset, a.repeat)
            costs.append(r)
            lines.append(f"| {r['n']} | {preset} | {r['dofs']} | {r['cold_cpu']:.3f} | {r['warm_cpu']:.3f} | "
                         f"{r['warm']:.3f} | {1e3 * r['warm_cpu'] / r['n']:.1f} | {3 * r['warm_cpu']:.2f} |")
            print(lines[-1], flush=True)
    for preset in ("fast", "default"):
        rs = [r for r in costs if r["preset"] == preset]
        if len({r["n"] for r in rs}) >= 2:
            ns, w = np.array([r["n"] for r in rs], float), np.array([r["warm_cpu"] for r in rs])
            k = np.polyfit(np.log(ns), np.log(w), 1)[0]
            k_hi = np.polyfit(np.log(ns[-2:]), np.log(w[-2:]), 1)[0]
            lines += ["", f"`{preset}`: warm evaluation CPU ~ N^{k:.2f} over N = {int(ns.min())}..{int(ns.max())} "
                      f"(least squares in log-log), N^{k_hi:.2f} between the two largest arrays."]
    n_cost = len(lines)
    if not a.skip_2x2:
        rows = []
        for p in ("fast", "default", "accurate", "reference"):
            rows.append(run_2x2(p, a.volume, a.steady, a.t_max))
            print(p, rows[-1]["wall"], rows[-1]["evals"], rows[-1]["stop"], flush=True)
        ref = rows[-1]
        from elastocap.pillars.clusters import same_partition

        load1 = os.getloadavg()
        preset_lines = ["", f"2x2 at fixed V/V_flat = {a.volume} to steady state (tip drift < {a.steady:g} D/tau_m; the scenes use 1e-3, "
                        f"at most {a.t_max:g} tau_m), each preset's dynamics settings (conf/solver), "
                        "against the reference preset (load average "
                        f"{load[0]:.2f} at the start, {load1[0]:.2f} at the end; CPU is the robust number):", "",
                        "| preset | CPU (s) | wall (s) | steps | rejected | evaluations | t_end (tau_m) | stop | "
                        "largest final tip distance to the reference (D) | same final partition as the reference |",
                        "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            preset_lines.append(f"| {r['preset']} | {r['cpu']:.1f} | {r['wall']:.1f} | {r['steps']} | {r['rejected']} | {r['evals']} | "
                                f"{r['t']:.1f} | {r['stop']} | {np.max(np.linalg.norm(r['X'] - ref['X'], axis=-1)):.2e} | "
                                f"{'yes' if same_partition(r['ids'], ref['ids']) else 'no'} |")
            print(preset_lines[-1], flush=True)
        names = [r["preset"] for r in rows]
        pair = lambda u, v: float(np.max(np.linalg.norm(u["X"] - v["X"], axis=-1)))  # noqa: E731
        preset_lines += ["", "Largest final tip distance between the presets (D; a converging sequence shrinks "
                         "along each row and column towards the reference):", "",
                         "| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        preset_lines += [f"| {u['preset']} | " + " | ".join(f"{pair(u, v):.2e}" for v in rows) + " |" for u in rows]
        if not a.presets_block:
            lines += preset_lines
    warm_lines = []
    if a.warm_start:
        warm_lines = [f"Load average at the start: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (2 cores; CPU time is "
                      "the robust number). Scenes' evaporation path (V/V_flat 0.97 -> 0.90 at 0.001875 per tau_m, "
                      "then held; 2x2 all tips perturbed), `fast` preset, bs3, seed 0; old: the latest surface as "
                      "warm start, new: lifted by the tip-height changes and carried with the tips on a moved mesh:",
                      ""] + warm_start_table(a.warm_start)
    method_lines = []
    if a.methods:
        method_lines = [f"Load average at the start: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (2 cores)."] + \
            method_table(a.methods, a.methods_preset, volume=a.methods_volume)
    if a.archives:
        rows = compare_archives(a.archives)
        lines += ["", "`+exp=pillars` (14x14) archives, the last one as reference:", "",
                  "| run | mesh (D) | atol (D) | wall (s) | evaluations | t_end (tau_m) | stop | fourfold | rhombi | "
                  "squares | largest cluster | max final tip error (D) | pillars in another cluster |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['path']} | {r['mesh']:g} | {r['atol']:g} | {r['wall']:.0f} | {r['evals']} | "
                         f"{r['t']:.1f} | {r['stop']} | {r['fourfold']} | {r['rhombi']} | {r['squares']} | "
                         f"{r['largest']} | {r['dX']:.2e} | {r['mismatch']} |")
            print(lines[-1], flush=True)
    sweep_lines = []
    if a.sweep:
        rows, lin = collapse_sweep(a.sweep, a.sweep_volumes, a.sweep_preset)
        sweep_lines = [f"Load average at the start: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (2 cores).", "", f"Collapse volume from the dynamics (fixed V, random 1e-3 D perturbation of the vertical array, "
                  f"growth rate of the largest tip speed over 6-12 tau_m; `{a.sweep_preset}` mesh) against the linear-stability "
                  f"critical volume of `elastocap.pillars.stability` on the same mesh (2x2, lattice-symmetric): "
                  f"**{lin:.4f}**", "",
                  "| pillars | " + " | ".join(f"rate at {v:g}" for v in rows[0]["volumes"]) +
                  " | collapse V/V_flat (rate = 0) | minus linear |",
                  "|---|" + "---|" * (len(rows[0]["volumes"]) + 2)]
        for r in rows:
            sweep_lines.append(f"| {r['n']}x{r['n']} | " + " | ".join(f"{x:+.4f}" for x in r["rates"]) +
                         f" | {r['collapse']:.4f} | {r['collapse'] - lin:+.4f} |")
    import sys

    cmd = "python benchmarks/bench_pillars_dynamics.py " + " ".join(sys.argv[1:] if argv is None else argv)
    lines += ["", f"(`{cmd}`; the machine was shared: wall times are inflated by the load shown, "
              "solve counts are not.)"]
    if sweep_lines:
        sweep_lines += ["", f"(`{cmd}`)"]
    if method_lines:
        method_lines += ["", f"(`{cmd}`)"]
        print("\n".join(method_lines))
    if warm_lines:
        warm_lines += ["", f"(`{cmd}`)"]
        print("\n".join(warm_lines))
    text = "\n".join(lines)
    print(text)
    if sweep_lines:
        print("\n".join(sweep_lines))
    if a.doc and a.cost_block and not a.skip_cost:
        from _splice import splice

        load2 = os.getloadavg()
        splice(a.doc, a.cost_block, "\n".join(lines[:n_cost] + ["", f"(`{cmd}`; load average {load2[0]:.2f} at the end)"]))
    if a.doc and a.presets_block and not a.skip_2x2:
        from _splice import splice

        splice(a.doc, a.presets_block, "\n".join(preset_lines[1:] + ["", f"(`{cmd}`)"]))
    if a.doc:
        from _splice import splice

        if not ((a.skip_cost or a.cost_block) and (a.skip_2x2 or a.presets_block) and not a.archives):
            splice(a.doc, "bench_pillars_dynamics", text)
        if method_lines:
            splice(a.doc, "bench_pillars_methods", "\n".join(method_lines))
        if sweep_lines:
            splice(a.doc, "bench_pillars_collapse", "\n".join(sweep_lines))
        if warm_lines:
            splice(a.doc, "bench_pillars_warm_start", "\n".join(warm_lines))
    if a.readme and not (a.skip_cost and a.skip_2x2 and not a.archives):
        from _splice import splice

        splice(a.readme, "bench_pillars_dynamics", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
