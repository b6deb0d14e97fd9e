"""Force error of the dynamics' interface at the onset of the collapse, per preset and mesh.

The case: the scene's own start of an ``n x n`` array with **no random perturbation** (only the
wall rows tilted inwards by ``exp.boundary_tilt``), at a fixed ``V/V_flat``.  The tilted tips
carry a capillary force that is not zero by symmetry, and the state is mirror-symmetric in
both axes and the diagonal, so two error metrics need no reference:

* the force error ``max_k |F_k - F_ref,k| / max_k |F_ref,k|`` against the finest setting of the
  list (``--reference``), and the same for the net tip velocity ``(F_sigma - F_b) / k_b`` that
  the dynamics integrates (the elastic force is exact, so this is the force error seen against
  the small net force of the onset);
* the mirror asymmetry ``max_k |F_k - M F_{m(k)}| / max|F|`` (``M`` the reflection ``x -> nx - x``,
  ``m`` the pillar's mirror image): zero for the exact surface, so it is a pure
  discretisation error.

A wrong onset force decides which tips pair first: with a perfectly symmetric start a run
breaks the symmetry only through it (the scene's random perturbation is 0.005 D).

Each setting is one cold solve (a fresh model, the scene's ``build_model``), its CPU time beside
it.  Settings are ``preset[:key=value,...]`` with solver keys, e.g. ``fast:pillar_dyn_mesh_size=0.15``.

    python benchmarks/bench_pillars_onset.py --doc docs/pillars-dynamics.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

SETTINGS = (
    "fast:pillar_dyn_mesh_size=0.3", "fast:pillar_dyn_mesh_size=0.2", "fast:pillar_dyn_mesh_size=0.15", "fast:pillar_dyn_mesh_size=0.1",
    "fast:pillar_dyn_mesh_size=0.07", "fast:pillar_dyn_mesh_size=0.05",
    "fast:ring_segments=16,pillar_dyn_mesh_size=0.3", "fast:ring_segments=16,pillar_dyn_mesh_size=0.07",
    "default", "default:pillar_dyn_mesh_size=0.2", "default:pillar_dyn_mesh_size=0.15",
    "default:pillar_dyn_mesh_size=0.1", "default:pillar_dyn_mesh_size=0.07", "accurate",
    "default:pillar_dyn_mesh_size=0.05",
)
REFERENCE = "default:pillar_dyn_mesh_size=0.05"
#: the convergence sequence whose observed order is reported (the default preset's tip layers)
ORDER_SEQUENCE = ("default", "default:pillar_dyn_mesh_size=0.2", "default:pillar_dyn_mesh_size=0.15",
                  "default:pillar_dyn_mesh_size=0.1", "default:pillar_dyn_mesh_size=0.07")


def overrides(spec: str, n: int) -> list[str]:
    preset, _, rest = spec.partition(":")
    keys = [f"solver.{kv}" for kv in rest.split(",") if kv]
    return ["+exp=pillars", f"exp.nx={n}", f"exp.ny={n}", "exp.perturbation=0", "figures=false",
            f"solver={preset}", *keys]


def mirrored(array, F: np.ndarray) -> np.ndarray:
    """The tip forces ``F`` (N, 2) mapped by the lattice's mirror ``x -> nx - x``
    (:func:`elastocap.pillars.clusters.lattice_symmetries`): equal to ``F`` for an exact surface
    on a mirror-symmetric state."""
    from elastocap.pillars.clusters import lattice_symmetries

    g = next(s for s in lattice_symmetries(array) if s.name == "mirror x")
    out = np.empty_like(F)
    out[g.perm] = F @ np.asarray(g.R, float).T
    return out


def evaluate(spec: str, n: int, volume: float, run_dir: Path) -> dict:
    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import build_model

    bm = build_model(prepare(compose(overrides(spec, n)), run_dir).ctx)
    model, X0 = bm["model"], np.asarray(bm["X0"], float).reshape(-1, 2)
    model.volume = lambda t: volume
    t0 = time.process_time()
    ev = model(0.0, X0)
    cpu = time.process_time() - t0
    F = np.asarray(ev.F_sigma, float)
    return {"spec": spec, "F": F.tolist(), "rate": np.asarray(ev.rate, float).tolist(), "dofs": int(ev.sol.basis.N),
            "cpu": cpu, "asym": float(np.abs(F - mirrored(model.array, F)).max() / np.abs(F).max()),
            "mesh_size": float(model.interface.mesh_size),
            "ring_segments": int(np.max(getattr(ev.sol.mesh, "ring_segments", model.interface.ring_segments)))}


def order(hs, errs) -> float:
    """Least-squares slope of log(error) on log(h)."""
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def table(rows: list[dict], reference: str, n: int, volume: float, load: str) -> str:
    ref = next(r for r in rows if r["spec"] == reference)
    Fr, Rr = np.asarray(ref["F"]), np.asarray(ref["rate"])
    out = [f"Load average at the start: {load} (2 cores). {n}x{n} pillars, the scene's start without "
           f"random perturbation (wall rows tilted inwards), V/V_flat = {volume}; reference `{reference}` "
           f"({ref['dofs']} dofs); one cold solve per row.", "",
           "| setting | bulk mesh (D) | ring segments (mesh) | dofs | max force (sigma D) | force error | net tip velocity error | "
           "mirror asymmetry | CPU (s) |", "|---|---|---|---|---|---|---|---|---|"]
    err = {}
    for r in rows:
        F, R = np.asarray(r["F"]), np.asarray(r["rate"])
        ef = float(np.abs(F - Fr).max() / np.abs(Fr).max())
        er = float(np.abs(R - Rr).max() / np.abs(Rr).max())
        err[r["spec"]] = ef
        ref_mark = " (reference)" if r["spec"] == reference else ""
        out.append(f"| `{r['spec']}`{ref_mark} | {r['mesh_size']:g} | {r['ring_segments']} | {r['dofs']} | "
                   f"{np.abs(F).max():.4e} | {ef:.1e} | {er:.1e} | {r['asym']:.1e} | {r['cpu']:.1f} |")
    seq = [r for s in ORDER_SEQUENCE for r in rows if r["spec"] == s]
    if len(seq) >= 3:
        hs = [r["mesh_size"] for r in seq]
        p_f = order(hs, [err[r["spec"]] for r in seq])
        p_a = order(hs, [r["asym"] for r in seq])
        out += ["", f"Observed order of the `default` tip layers' sequence (bulk mesh {', '.join(f'{h:g}' for h in hs)} D): "
                f"force error ~ h^{p_f:.2f} (against the reference), mirror asymmetry ~ h^{p_a:.2f}."]
    return "\n".join(out)


def main(argv=None) -> int:
    import os

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=6, help="pillars per side")
    ap.add_argument("--volume", type=float, default=0.95, help="V/V_flat (fixed)")
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS))
    ap.add_argument("--reference", default=REFERENCE)
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "pillars_onset.json"),
                    help="rows are stored here; --from-json regenerates the table from it")
    ap.add_argument("--from-json", action="store_true")
    ap.add_argument("--run-dir", default="/tmp/bench_pillars_onset")
    ap.add_argument("--doc", default=None, help="splice the table into this file's 'bench_pillars_onset' block")
    a = ap.parse_args(argv)
    if a.reference not in a.settings:
        a.settings.append(a.reference)
    path = Path(a.json)
    if a.from_json:
        store = json.loads(path.read_text())
        rows, load = store["rows"], store["load"]
        n, volume, reference = store["n"], store["volume"], store["reference"]
    else:
        from pipeline.scenes._pillars_dynamics import quiet_skfem

        quiet_skfem()
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        rows = []
        for spec in a.settings:
            rows.append(evaluate(spec, a.n, a.volume, Path(a.run_dir)))
            print(f"{spec}: {rows[-1]['dofs']} dofs, {rows[-1]['cpu']:.1f} s", file=sys.stderr, flush=True)
        n, volume, reference = a.n, a.volume, a.reference
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"n": n, "volume": volume, "reference": reference, "load": load, "rows": rows}))
    from _splice import emit

    text = table(rows, reference, n, volume, load)
    emit(text + "\n\n(`python benchmarks/bench_pillars_onset.py --doc docs/pillars-dynamics.md`; the rows are stored in "
         "benchmarks/results/pillars_onset.json, `--from-json` regenerates this block from them)", a.doc, "bench_pillars_onset")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
