"""Stiffness of the held (hard-contact) tip dynamics at an archived state (issue 13).

Question: near contact, is the secant stiffness estimate of the ``bs3`` step cap
(``|k(X + d) - k(X)| / |d|``, ``d = dt k0/2``, ``k`` the velocities projected on the step's
contact set) inflated by the projection, so that the cap ``2/lambda`` is spurious?  Measured at
the last state of a ``exp.contact=constraint`` archive: the Jacobian ``J`` of the free rate (finite
differences, :func:`elastocap.pillars.dynamics.fd_jacobian`), the held Jacobian ``P (J + C) P`` of
:func:`elastocap.pillars.dynamics.free_subspace` (its spectrum: the rates of the held dynamics),
and the secant estimate along the step for three step sizes beside the linearised ones
``|P J d|/|d|`` and ``|J d|/|d|`` and a repeated solve (the interface's own noise).

Usage: ``python benchmarks/bench_pillars_contact_stiffness.py ARCHIVE.nc [--doc docs/pillars-dynamics.md]``
(the scene is rebuilt from the archive's overrides; about 20 interface solves).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pillar_archive import archive_overrides, scene_model  # noqa: E402  (this folder)


def measure(archive: str) -> dict:
    import xarray as xr

    import elastocap.pillars.dynamics as D
    from elastocap.pillars.mesh import pillar_bases

    ds = xr.open_dataset(archive)
    X = np.asarray(ds.X.values[-1], float)
    t = float(ds.tau.values[-1])
    ov = archive_overrides(ds)
    out = {"archive": archive, "t": t, "overrides": ov}

    def probe(model):
        a, st = model.array, model.settings
        g_c = st.repulsion_range * 2 * a.tip_radius
        b = pillar_bases(a)
        c0 = time.process_time()
        cur = model(t, X)
        model.last = cur.sol
        again = model(t, X)
        model.last = cur.sol
        f0 = cur.rate
        out.update(V=float(cur.v), sine=float(cur.sol.contact_sine), cold_cpu=time.process_time() - c0,
                   noise=float(np.linalg.norm(again.rate - f0)), f0=float(np.linalg.norm(f0)))
        J = D.fd_jacobian(model, t, X, cur, 1e-3)
        P, Jh = D.free_subspace(a, b + X, f0, g_c, J)
        ev = np.sort(np.linalg.eigvals(Jh).real)
        out.update(active=int(round(2 * len(X) - np.trace(P))), J_min=float(np.linalg.eigvals(J).real.min()),
                   J_max=float(np.linalg.eigvals(J).real.max()), held=[float(e) for e in ev])
        rows = []
        for dt in (0.05, 0.15, 0.4):
            k0, _ = D.project_contacts(a, b + X, f0, dt, g_c)
            d = 0.5 * dt * k0
            model.last = cur.sol
            e1 = model(t + 0.5 * dt, X + d)
            k1, _ = D.project_contacts(a, b + X, e1.rate, dt, g_c)
            nd = float(np.linalg.norm(d))
            rows.append(dict(dt=dt, d=nd, secant=float(np.linalg.norm(k1 - k0)) / nd,
                             free=float(np.linalg.norm(e1.rate - f0)) / nd,
                             PJd=float(np.linalg.norm(P @ (J @ d.reshape(-1)))) / nd,
                             Jd=float(np.linalg.norm(J @ d.reshape(-1)) / nd)))
        out["rows"] = rows

    with tempfile.TemporaryDirectory() as tmp:
        probe(scene_model(ov, tmp))
    return out


def failure(archive: str, levels: int = 2) -> dict:
    """Why a run ended ``interface_failure``: at its last accepted state (tips ``X``, heights from
    the elastica), for the run's mesh and ``levels`` refinements of it
    (:meth:`TipDynamics.refine`, the step ``solver.pillar_dyn_refinements`` takes), the existence
    limit at these tips (:meth:`TipDynamics.existence`) and the solve at the failing volume the
    way the dynamics makes it: a cold start at the last accepted volume, then a warm solve at the
    failing one on the solver's adapted tip layers, and the same on layers designed for the
    steepest contact line (``layer_sine = max_contact_sine``)."""
    import xarray as xr

    import elastocap.pillars.dynamics as D
    from elastocap.pillars.interface import flat_volume, solve_interface

    ds = xr.open_dataset(archive)
    X = np.asarray(ds.X.values[-1], float)
    t = float(ds.tau.values[-1])
    v_fail = float(ds["failed_V_over_Vflat"].values)
    if not np.isfinite(v_fail):  # interface_failure: the trial volume is the last one (dt -> dt_min)
        v_fail = float(ds["V_over_Vflat"].values[-1]) if "V_over_Vflat" in ds else float("nan")
    ov = archive_overrides(ds)
    out = {"archive": archive, "t": t, "overrides": ov, "v_fail": v_fail, "stop": str(ds.attrs.get("stop_reason"))}

    def attempt(fn):
        c0 = time.process_time()
        try:
            sol = fn()
            return {"ok": True, "sine": float(sol.contact_sine), "dofs": int(sol.dofs),
                    "cpu": time.process_time() - c0, "sol": sol}
        except Exception as e:  # noqa: BLE001 -- the failure is the measurement
            return {"ok": False, "err": str(e).split(";")[0][:160], "cpu": time.process_time() - c0}

    def probe(model):
        a = model.array
        Vf = flat_volume(a)
        v_last = float(model.volume(t))
        out["v_last"] = v_last
        F_b, h = model.elastic_forces(X)
        rows = []
        for lev in range(levels + 1):
            if lev:
                model.refine(model.settings.refine_factor)
            ifc = model.interface
            c0 = time.process_time()
            ex = model.existence(X, h, v_fail)
            ex_cpu = time.process_time() - c0
            cold = replace(model.retry_interface, continuation_steps=max(model.retry_interface.continuation_steps,
                                                                           D.RETRY_COLD_STEPS))
            last = attempt(lambda: solve_interface(a, X, h, v_last * Vf, cold))
            warm = {"ok": False, "err": "no start"}
            if last["ok"]:
                warm = attempt(lambda: solve_interface(a, X, h, v_fail * Vf, ifc, initial=last["sol"]))
            # the same cold start on tip layers designed for the steepest contact line (the
            # existence check's phase-2 mesh)
            design = attempt(lambda: solve_interface(a, X, h, v_fail * Vf, cold, layer_sine=ifc.max_contact_sine))
            for r in (last, warm, design):
                r.pop("sol", None)
            rows.append({"level": lev, "mesh": ifc.mesh_size, "ring_segments": ifc.ring_segments,
                         "layer_first": ifc.layer_first, "limit": ex["limit"], "error": ex["error"],
                         "reason": ex["reason"], "tip": ex["tip"], "last_admissible": ex["last_admissible"],
                         "exists": ex["exists"], "ex_cpu": ex_cpu, "last": last, "warm": warm, "design": design})
            print(json.dumps(rows[-1], default=str), flush=True)
        out["rows"] = rows

    with tempfile.TemporaryDirectory() as tmp:
        probe(scene_model(ov, tmp))
    return out


def failure_table(m: dict) -> str:
    def res(r):
        if r.get("ok"):
            return f"solved, largest contact sine {r['sine']:.4f} ({r['dofs']} dofs, {r['cpu']:.1f} s)"
        return f"fails ({r.get('err', '')})"

    lines = [f"State: the last accepted state of `{Path(m['archive']).parent.name}/{Path(m['archive']).name}` "
             f"(stop `{m['stop']}`, t = {m['t']:.4g} tau_m, V/V_flat = {m['v_last']:.4f}; the failing volume "
             f"{m['v_fail']:.4f}; overrides {' '.join(m['overrides'])}).", "",
             "| mesh level (refinements) | bulk mesh (D) | ring segments, first ring | existence limit at these tips (V/V_flat) | last solved | tip | cold solve at the last accepted volume, adapted layers | warm solve from it at the failing volume | cold solve, layers designed for the steepest line |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in m["rows"]:
        lim = f"{r['limit']:.4f} +- {r['error']:.1e} ({r['reason']})" if np.isfinite(r["limit"]) else r["reason"]
        lines.append(f"| {r['level']} | {r['mesh']:.3g} | {r['ring_segments']}, {r['layer_first']:g} | {lim} | "
                     f"{r['last_admissible']:.4f} | {r['tip']} | {res(r['last'])} | {res(r['warm'])} | {res(r['design'])} |")
    return "\n".join(lines)


def table(m: dict) -> str:
    held = np.asarray(m["held"])
    free = held[np.abs(held) > 1e-9]
    lines = [f"State: the last accepted state of `{Path(m['archive']).parent.name}/{Path(m['archive']).name}` "
             f"(t = {m['t']:.4g} tau_m, V/V_flat = {m['V']:.4f}, largest contact sine {m['sine']:.4f}; "
             f"overrides {' '.join(m['overrides'])}); {m['active']} contacts held.", "",
             f"- free-rate Jacobian J: eigenvalues' real parts from {m['J_min']:.3g} to {m['J_max']:.3g} per tau_m",
             f"- held Jacobian P (J + C) P on its {len(free)} free directions: rates from {free.min():.3g} to "
             f"{free.max():.3g} per tau_m (stiffness ratio {abs(free.min() / free.max()):.0f})" if len(free) else "",
             f"- a repeated warm solve changes the free rate by {m['noise']:.2g} D/tau_m (|f| = {m['f0']:.3g})", "",
             "| dt (tau_m) | abs(d) (D) | secant of the held velocities (1/tau_m) | secant of the free ones | abs(P J d)/abs(d) | abs(J d)/abs(d) | cap 2/secant (tau_m) |",
             "|---|---|---|---|---|---|---|"]
    for r in m["rows"]:
        lines.append(f"| {r['dt']:g} | {r['d']:.3g} | {r['secant']:.3g} | {r['free']:.3g} | {r['PJd']:.3g} | "
                     f"{r['Jd']:.3g} | {2 / r['secant']:.3g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archive")
    ap.add_argument("--doc", default=None)
    ap.add_argument("--block", default=None)
    ap.add_argument("--failure", action="store_true",
                    help="diagnose an interface_failure archive instead (existence limit and solves per mesh level)")
    ap.add_argument("--levels", type=int, default=2, help="--failure: refinements of the run's mesh")
    ap.add_argument("--from-log", default=None, help="--failure: rebuild the table from the JSON rows a (stopped) "
                    "--failure run printed to this log, instead of measuring")
    a = ap.parse_args(argv)
    load0, cpu0 = os.getloadavg(), time.process_time()
    if a.failure:
        cmd = f"`python benchmarks/bench_pillars_contact_stiffness.py {a.archive} --failure --levels {a.levels}`"
        if a.from_log:
            import xarray as xr

            rows = [json.loads(ln) for ln in Path(a.from_log).read_text().splitlines() if ln.startswith('{"level"')]
            ds = xr.open_dataset(a.archive)
            m = {"archive": a.archive, "t": float(ds.tau.values[-1]), "stop": str(ds.attrs.get("stop_reason")),
                 "v_last": float(ds["V_over_Vflat"].values[-1]), "v_fail": float(ds["V_over_Vflat"].values[-1]),
                 "overrides": archive_overrides(ds), "rows": rows}
            cpu = sum(r["ex_cpu"] + sum(r[k].get("cpu", 0.0) for k in ("last", "warm", "design")) for r in rows)
            text = failure_table(m) + (f"\n\nCPU of the rows {cpu:.0f} s ({cmd}, stopped after {len(rows)} "
                                       f"level(s); table rebuilt with `--from-log`).")
        else:
            m = failure(a.archive, a.levels)
            text = failure_table(m) + (f"\n\nCPU {time.process_time() - cpu0:.1f} s, load average {load0[0]:.2f} "
                                       f"({cmd}).")
        print(text)
        if a.doc:
            from _splice import splice

            splice(a.doc, a.block or "bench_pillars_failure", text)
        return 0
    m = measure(a.archive)
    text = table(m) + (f"\n\nCPU {time.process_time() - cpu0:.1f} s, load average {load0[0]:.2f} "
                       f"(`python benchmarks/bench_pillars_contact_stiffness.py {a.archive}`).")
    print(text)
    print(json.dumps({k: v for k, v in m.items() if k != "held"}, default=float))
    if a.doc:
        from _splice import splice

        splice(a.doc, a.block or "bench_pillars_contact_stiffness", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
