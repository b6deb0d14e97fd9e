"""Cost of contact mechanics and adhesion in the main job (#16 Speed): the `drying` scene side by side.

Three runs of the scene's own integration (its initial state, its stated stops: all dry or
trapped), in this process, the minimum wall time of ``--repeats``:

* ``solver.contact_mechanics=false`` (the model before contact mechanics: the run stops at the
  first contact);
* the default (contact mechanics on, no adhesion);
* contact mechanics with ``material.adhesion`` of PDMS (Chaudhury & Whitesides 1991).

The target of #16: contact and adhesion cost the main job at most 10% more.  The wall time is
reported with the load average beside it; the step and evaluation counts (independent of the
load) and the outcome are reported too.

    python benchmarks/bench_contact.py [--repeats 2] [--doc docs/lamellae-dynamics.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

NAME = "python benchmarks/bench_contact.py --doc"
CASES = (("contact mechanics off", ["solver.contact_mechanics=false"]),
         ("contact mechanics on (default)", []),
         ("contact mechanics on, adhesion 43 mJ/m^2 (PDMS)", ["material.adhesion='0.043 J/m^2'"]))


def run_once(overrides):
    from bench_drying import _ctx

    from elastocap.lamellae.dynamics import integrate
    from pipeline.scenes import drying

    ctx = _ctx("drying", overrides)
    e = ctx.exp
    theta0, V0 = drying.initial_state(ctx)
    t0, c0 = time.perf_counter(), time.process_time()
    er, _ = drying.evaporation(ctx, e.V_over_d * float(ctx.groups["d"]))
    model = drying.build_model(ctx, er.eps)
    tr = integrate(model, theta0, V0, float(e.t_end), drying.settings(ctx), stop_when_dry=float(e.t_after_dry),
                   segment_check=drying.trapped_check(model, er.tau_e_over_tau_m))
    return tr, time.perf_counter() - t0, model, time.process_time() - c0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--doc", type=Path, default=None)
    a = ap.parse_args(argv)
    run_once([])  # warm-up (kernels loaded, caches)
    rows = []
    for label, ov in CASES:
        best, best_cpu, tr, model = float("inf"), float("inf"), None, None
        loads = []
        for _ in range(a.repeats):
            tr, wall, model, cpu = run_once(ov)
            best, best_cpu = min(best, wall), min(best_cpu, cpu)
            loads.append(os.getloadavg()[0])
        st = tr.stats
        rows.append((label, best, st["n_steps"], st["nfev"], st["njev"], tr.status, tr.t_stop,
                     int(tr.wet[-1].sum()), st.get("n_contact_events", 0), model.pull_off, max(loads), best_cpu))
    base, base_cpu = rows[1][1], rows[1][11]
    lines = ["| run | simulation wall (s), min of %d | vs default | CPU (s), min | vs default | steps | f-evals | jacobians | stop | "
             "t_stop (tau_m) | cells wet | contacts | pull-off F/sigma | load avg |" % a.repeats,
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]:.2f} | {r[1] / base - 1:+.0%} | {r[11]:.2f} | {r[11] / base_cpu - 1:+.0%} | {r[2]} | {r[3]} | {r[4]} | {r[5]} | "
                     f"{r[6]:.4g} | {r[7]} | {r[8]} | {r[9]:.3g} | {r[10]:.1f} |")
    text = "\n".join(lines)
    print(text)
    if a.doc:
        from _splice import splice

        splice(a.doc, NAME, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
