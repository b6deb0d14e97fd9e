"""Restart a pillar-dynamics archive from its last accepted state and count what the steps cost,
with the sticky steep tip layers of :meth:`elastocap.pillars.dynamics.TipDynamics._mark_steep`
(``new``) or without them (``old``: the steep design only inside the rescue retry).

Usage: ``python benchmarks/bench_pillars_steep_restart.py ARCHIVE.nc --mode new --wall 600``

``--existence``: instead of restarting, the existence check at the archive's last state (its tips,
heights and volume) made the former way (``existence_limit`` with ``max_step_halvings=1``, as
``TipDynamics.existence`` called it up to session 9) and the new way
(:func:`elastocap.pillars.interface_existence.existence_at`, two mesh levels), with the number
of interface solves and the CPU of each; one JSON line (``--existence-from-json`` builds the table).

The model is the archive's own (its overrides, built by the scene's ``build_model``), refined as
often as the archive's run refined it (``mesh_refinements``); the volume path is the archive's,
shifted so that the restart's t = 0 is the archive's last t.  Prints one JSON line: accepted
steps, rejected, interface solves, retries, rescues by kind, warm solves on the sticky steep
design, CPU (``time.process_time``) and wall, t reached (archive time), V/V_flat, stop reason.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pillar_archive import archive_overrides, scene_model  # noqa: E402  (this folder)


def restart(archive: str, mode: str, wall: float, cap: float | None = None, depin_margin: float | None = None) -> dict:
    import xarray as xr

    import elastocap.pillars.dynamics as D

    ds = xr.open_dataset(archive)
    X_last = np.asarray(ds.X.values[-1], float)
    t0 = float(ds.tau.values[-1])
    n_ref = int(ds["mesh_refinements"].values) if "mesh_refinements" in ds else 0
    ov = archive_overrides(ds, drop=("exp.wall_time_limit", "hydra.", "figures="))
    out = {"archive": archive, "mode": mode, "t0": t0, "overrides": ov, "refinements": n_ref}
    if cap is not None:
        out["mode"] += f", cap {cap:g}"
    if depin_margin is not None:
        out["mode"] += f", depin_margin {depin_margin:g}"
    def probe(model):
        vp = model.volume
        if getattr(vp, "v_hold", None) is not None:
            raise SystemExit("restart: a volume path with a hold (exp.volume_path=hold) is not shifted here")
        model.volume = D.VolumePath(v_start=vp(t0), v_end=vp.v_end, rate=vp.rate if vp(t0) > vp.v_end else 0.0)
        for _ in range(n_ref):
            model.refine(model.settings.refine_factor)
        model.settings = replace(model.settings, wall_limit=float(wall), mesh_refinements=0)
        if cap is not None:  # the solver's contact-sine cap of every solve (warm, retries, existence)
            model.interface = replace(model.interface, max_contact_sine=float(cap))
            model.interface_full = replace(model.interface_full, max_contact_sine=float(cap))
            model.retry_interface = replace(model.retry_interface, max_contact_sine=float(cap))
        if depin_margin is not None:
            model.settings = replace(model.settings, depin_margin=float(depin_margin))
        if mode == "old":
            model._mark_steep = lambda *a, **k: None
        c0, w0 = time.process_time(), time.perf_counter()
        retry = model._retry

        def logged_retry(X, h, v, err):  # each retry's outcome on stderr (the diagnosis)
            try:
                sol = retry(X, h, v, err)
                print(f"retry rescued at V/V_flat {v:.5f} (sine {sol.contact_sine:.5f}); warm: {str(err)[:200]}",
                      file=sys.stderr, flush=True)
                return sol
            except Exception as e:
                print(f"retry failed at V/V_flat {v:.5f}: {str(e)[:600]}", file=sys.stderr, flush=True)
                raise

        model._retry = logged_retry

        def progress(t):
            print(f"step t = {t0 + t:.6f} cpu {time.process_time() - c0:.0f} s solves {model.solves} retries "
                  f"{model.retries} rescued {model.rescued} steep tips {int(model.steep.sum())} "
                  f"steep solves {model.steep_solves}", file=sys.stderr, flush=True)

        res = D.integrate(model, X_last, progress=progress)
        st = res.interface_stats
        out.update(stop=res.stop_reason, t_end=t0 + float(res.t[-1]), V_end=float(model.volume(float(res.t[-1]))),
                   accepted=int(res.t.size - 1), rejected=int(res.rejected), no_surface=int(sum(1 for x in res.dt_limit if str(x) == "no_surface")),
                   cpu=time.process_time() - c0, wall=time.perf_counter() - w0, solves=int(st["solves"]),
                   retries=int(st["retries"]), retry_solves=int(st["retry_solves"]),
                   rescued_cont=int(st["rescued_continuation"]), rescued_cold=int(st["rescued_cold"]),
                   rescued_steep=int(st["rescued_steep_layers"]), unrescued=int(st["unrescued"]),
                   existence_checks=int(st["existence_checks"]), steep_solves=int(st.get("steep_solves", 0)),
                   steep_tips=int(st.get("steep_tips", 0)),
                   sine_max_end=float(np.max(res.tip_sines_at_end)) if len(res.tip_sines_at_end) else float("nan"),
                   message=str(getattr(res, "message", ""))[:300],
                   verdicts=[{k: (v if isinstance(v, (str, bool, type(None))) else float(v) if np.ndim(v) == 0
                                  else np.asarray(v).tolist()) for k, v in vd.items()}
                             for vd in getattr(res, "existence_verdicts", [])])

    with tempfile.TemporaryDirectory() as tmp:
        probe(scene_model(ov, tmp))
    return out


def existence_rows(archive: str, levels: int = 2, former: bool = True, step: int = -1,
                   volume: float | None = None) -> dict:
    """The former and the new existence check at the last state of ``archive`` (module docstring),
    or at its accepted state ``step`` (an index on the ``tau`` axis); ``volume``: decide at this
    V/V_flat instead of the state's own (below the limit, so that the check locates it: at a
    volume far above the limit ``existence_at`` stops at 'solved' without one)."""
    import xarray as xr

    import elastocap.pillars.interface as I
    from elastocap.pillars.interface_existence import existence_at, existence_limit

    ds = xr.open_dataset(archive)
    X = np.asarray(ds.X.values[step], float)
    t0 = float(ds.tau.values[step])
    n_ref = int(ds["mesh_refinements"].values) if "mesh_refinements" in ds else 0
    ov = archive_overrides(ds, drop=("exp.wall_time_limit", "hydra.", "figures="))
    stop = str(ds.attrs.get("stop_reason", ""))
    out = {"archive": archive, "t0": t0, "overrides": ov, "refinements": n_ref, "step": int(step),
           "stop": stop if step in (-1, ds.sizes["tau"] - 1) else f"state {step} of a run ending {stop}",
           "rows": []}
    count = [0]
    orig = I.solve_interface

    def counted(*a, **k):
        count[0] += 1
        return orig(*a, **k)

    I.solve_interface = counted
    try:
        with tempfile.TemporaryDirectory() as tmp:
            model = scene_model(ov, tmp)
            for _ in range(n_ref):
                model.refine(model.settings.refine_factor)
            v = float(model.volume(t0)) if volume is None else float(volume)
            _, h = model.elastic_forces(X)
            out["V"] = v
            out["V_record"] = float(model.volume(t0))
            s = model.retry_interface
            count[0], c0 = 0, time.process_time()
            lo = None if not former else existence_limit(model.array, X, h, replace(s, max_step_halvings=1), step=0.01)["lower"]
            last = float(lo["last_admissible"]) if lo else float("nan")
            exists = True if last <= v + 1e-12 else (False if lo and lo["reason"] in ("vertical", "pull") else None)
            if lo is not None:
                out["rows"].append({"check": "former: existence_limit (max_step_halvings=1, both sides)",
                                    "exists": exists, "limit": float(lo["volume_fraction"]),
                                    "error": float(lo.get("extrapolation_error", float("nan"))),
                                    "reach": float("nan"), "reason": str(lo["reason"]), "tip": lo.get("tip"),
                                    "last_admissible": last, "solves": count[0], "cpu": time.process_time() - c0})
            count[0], c0 = 0, time.process_time()
            vd = existence_at(model.array, X, h, v, s, levels=levels, step=0.01)
            out["rows"].append({"check": f"new: existence_at ({levels} mesh levels)", "exists": vd["exists"],
                                "limit": vd["limit"], "error": vd["error"], "reach": vd["reach"],
                                "reason": vd["reason"], "tip": vd["tip"], "last_admissible": vd["last_admissible"],
                                "solves": count[0], "cpu": time.process_time() - c0, "levels": vd["levels"]})
    finally:
        I.solve_interface = orig
    return out


def existence_table(res: list[dict], load: str = "") -> str:
    """Markdown table of :func:`existence_rows` results (one per archive)."""
    cols = ("| archive state | check | verdict at the state's volume | existence limit (V/V_flat) | error | "
            "solver's reach above it | reason | tip | last solved under the cap | per level: limit (extrapolation "
            "error; design; dofs; solves) | interface solves | CPU (s) |")
    out = [cols, "|" + "---|" * (cols.count("|") - 1)]
    for r in res:
        state = f"`{r['archive']}` t = {r['t0']:.2f}, V/V_flat = {r.get('V_record', r['V']):.5f} ({r['stop']})"
        if abs(r.get("V_record", r["V"]) - r["V"]) > 1e-12:
            state += f"; decided at V/V_flat = {r['V']:.4f}"
        for row in r["rows"]:
            lev = "; ".join(f"{x['limit']:.5f} ({x['extrapolation_error']:.1e}; {x['design_sine']}; {x['dofs']}; "
                            f"{x['solves']})" for x in row.get("levels", []) if x.get("limit") is not None
                            and x.get("reason") == "vertical") or "-"
            word = {True: "exists", False: "no surface", None: "inconclusive"}[row["exists"]]
            out.append(f"| {state} | {row['check']} | {word} | {row['limit']:.5f} | {row['error']:.1e} | "
                       f"{row['reach']:.1e} | {row['reason']} | {row['tip']} | {row['last_admissible']:.5f} | {lev} | "
                       f"{row['solves']} | {row['cpu']:.0f} |")
    return ("CPU = `time.process_time`" + (f"; load average {load}" if load else "") + ".\n\n"
            + "\n".join(out) + "\n\n(`python benchmarks/bench_pillars_steep_restart.py ARCHIVE --existence`, "
            "nice -n 10; table spliced with `--existence-from-json`)\n")


def table(rows: list[dict], load: str = "") -> str:
    """The markdown table of restart rows (one per JSON line)."""
    r0 = rows[0]
    head = (f"Restart of `{r0['archive']}` from its last accepted state (t = {r0['t0']:.2f} tau_m, "
            f"mesh refined {r0['refinements']}x as in its run; overrides {' '.join(r0['overrides'])}); "
            f"`old`: steep tip layers only inside the rescue retry, `new`: sticky steep layers "
            f"(`TipDynamics._mark_steep`). CPU = `time.process_time` of the integration"
            + (f"; load average {load}" if load else "") + ".\n\n")
    cols = ("| mode | stop | t reached (tau_m) | V/V_flat | accepted steps | rejected steps | "
            "interface solves | solves per step | retried warm solves | retry solves | rescued: continuation / cold / steep | "
            "warm solves on sticky steep layers | steep tips at the end | existence checks | CPU (s) | CPU per step (s) | wall (s) of its limit |")
    out = [cols, "|" + "---|" * (cols.count("|") - 1)]
    for r in rows:
        n = r["accepted"]
        per_solve = f"{r['solves'] / n:.1f}" if n else "-"
        per_cpu = f"{r['cpu'] / n:.1f}" if n else "-"
        out.append(f"| {r['mode']} | {r['stop']} | {r['t_end']:.3f} | {r['V_end']:.4f} | {n} | "
                   f"{r['rejected']} | {r['solves']} | {per_solve} | {r['retries']} | "
                   f"{r['retry_solves']} | {r['rescued_cont']} / {r['rescued_cold']} / {r['rescued_steep']} | "
                   f"{r['steep_solves']} | {r['steep_tips']} | {r['existence_checks']} | {r['cpu']:.0f} | "
                   f"{per_cpu} | {r['wall']:.0f} of {r.get('wall_limit', '?')} |")
    notes = []
    for r in rows:  # the existence verdicts of the rows that have them (rows of session 10 on)
        vds = [v for v in r.get("verdicts", []) if v.get("limit") is not None and "reach" in v]
        if vds:
            notes.append(f"- {r['mode']}: stop message `{r['message']}...`; existence verdicts (V/V_flat of the trial "
                         f"state: exists, limit +- error, reach): " + "; ".join(
                             f"{v['v']:.5f}: {v['exists']}, {v['limit']:.5f} +- {v['error']:.1e}, {v['reach']:.1e}"
                             for v in vds))
    return head + "\n".join(out) + "\n" + ("\n" + "\n".join(notes) + "\n" if notes else "")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("archive", nargs="?")
    ap.add_argument("--mode", choices=("old", "new"), default="new")
    ap.add_argument("--wall", type=float, default=600.0, help="wall-time limit of the restart (s)")
    ap.add_argument("--cap", type=float, default=None, help="the solver's contact-sine cap (max_contact_sine) "
                    "of every solve of the restart (default: the archive's, 0.9999)")
    ap.add_argument("--depin-margin", type=float, default=None, help="DynamicsSettings.depin_margin of the restart")
    ap.add_argument("--from-json", nargs="+", help="build the table from these files of printed JSON lines (every line) instead")
    ap.add_argument("--block", default="bench_pillars_steep_restart", help="generated block of --doc for --from-json")
    ap.add_argument("--load", default="", help="load average to quote beside the times")
    ap.add_argument("--doc", help="splice the table into this markdown file (block bench_pillars_steep_restart)")
    ap.add_argument("--existence", action="store_true", help="the former and the new existence check at the "
                    "archive's last state instead of a restart (one JSON line)")
    ap.add_argument("--levels", type=int, default=2, help="--existence: mesh levels of existence_at (factor 1.5 each)")
    ap.add_argument("--skip-former", action="store_true", help="--existence: only the new check")
    ap.add_argument("--at-step", type=int, default=-1, help="--existence: the archive's accepted state of this "
                    "index on its tau axis instead of the last (the mesh refined as often as the run's end)")
    ap.add_argument("--volume", type=float, default=None, help="--existence: decide at this V/V_flat instead of "
                    "the state's own (below the limit, to locate it)")
    ap.add_argument("--existence-block", default="bench_pillars_existence_at",
                    help="generated block of --doc for --existence-from-json")
    ap.add_argument("--existence-from-json", nargs="+", help="build the existence table (block "
                    "bench_pillars_existence_at of --doc) from these files of printed JSON lines (every line)")
    a = ap.parse_args(argv)
    if a.existence_from_json:
        res = [json.loads(line) for f in a.existence_from_json for line in Path(f).read_text().strip().splitlines()]
        text = existence_table(res, a.load)
        if a.doc:
            from _splice import splice

            splice(a.doc, a.existence_block, text)
        print(text)
        return
    if a.existence:
        if not a.archive:
            raise SystemExit("give an archive")
        print(json.dumps(existence_rows(a.archive, a.levels, not a.skip_former, a.at_step, a.volume), default=str), flush=True)
        return
    if a.from_json:
        rows = [json.loads(line) for f in a.from_json for line in Path(f).read_text().strip().splitlines()]
        text = table(rows, a.load) + ("\n(`python benchmarks/bench_pillars_steep_restart.py ARCHIVE --mode old|new "
                                      "--wall W`, nice -n 19, the limit checked between steps; rows spliced with `--from-json`)\n")
        if a.doc:
            import sys
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from _splice import splice

            splice(a.doc, a.block, text)
        print(text)
        return
    if not a.archive:
        raise SystemExit("give an archive (or --from-json)")
    row = restart(a.archive, a.mode, a.wall, a.cap, a.depin_margin)
    row["wall_limit"] = a.wall
    print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
