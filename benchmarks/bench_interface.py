"""Benchmark of the pinned CMC interface solve (elastocap.pillars.interface): wall time beside error.

Target (issue 13): on a 2x2 block with one tip displaced by 0.05 D (along the angle 0.5 rad,
not a lattice direction) at V/V_flat = 0.95, ``solver=default`` gives p and the tip forces
within 5e-4 (relative; forces relative to the largest) of a converged reference in under 1 s
of solve time; the 14x14 interface at that accuracy (the same per-tip resolution) in under 2 s.

* ``2x2``: every preset of :data:`elastocap.pillars.interface.PRESETS` (cold solve: mesh,
  layer adaptation, Newton), error of p and of the forces against the ``reference`` preset
  refined 1.5x more (its own error against ``reference`` is printed as the reference's
  uncertainty).
* ``14x14``: the same state on 196 pillars (tip 0 displaced), ``default`` preset: cold solve,
  and one dynamics-like step (every tip moved by up to 0.002 D, warm-started: the mesh moves
  with the tips and the LU is reused).

Times: best of ``--repeat`` wall and CPU (process_time) times, with the load average; the
machine is shared, CPU time is the robust number.  ``--readme FILE`` splices the table into
the block ``bench_interface`` of FILE (README.md, docs/pillars.md).

Usage: ``python benchmarks/bench_interface.py [--repeat 2] [--n 14] [--readme README.md]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface

V_FRAC = 0.95
DISPLACEMENT = 0.05
ANGLE = 0.5
TARGET = 5e-4


def state(n):
    a = PillarArray(n, n)
    X = np.zeros((a.n_pillars, 2))
    X[0] = DISPLACEMENT * np.array([np.cos(ANGLE), np.sin(ANGLE)])
    return a, X, np.full(a.n_pillars, a.pillar_length), V_FRAC * flat_volume(a)


def _best(fn, repeat):
    best, best_cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu, out


def errors(sol, ref):
    ep = abs(sol.pressure / ref.pressure - 1.0)
    eF = float(np.abs(sol.forces - ref.forces).max() / np.abs(ref.forces).max())
    return ep, eF


def bench_2x2(repeat):
    a, X, h, V = state(2)
    ref = solve_interface(a, X, h, V, PRESETS["reference"].refined(1.5))
    rows = []
    for name, s in PRESETS.items():
        t, c, sol = _best(lambda: solve_interface(a, X, h, V, s), repeat)
        rows.append((name, sol.dofs, t, c, *errors(sol, ref), sol.newton_iterations))
    return ref, rows


def bench_large(n, repeat):
    a, X, h, V = state(n)
    s = PRESETS["default"]
    t, c, sol = _best(lambda: solve_interface(a, X, h, V, s), repeat)
    rng = np.random.default_rng(0)
    X1 = X + rng.uniform(-0.002, 0.002, X.shape)
    t1, c1, sol1 = _best(lambda: solve_interface(a, X1, h, V, s, initial=sol), repeat)
    return [(f"{n}x{n} default, cold", sol.dofs, t, c, sol.newton_iterations),
            (f"{n}x{n} default, step (moved mesh, warm)", sol1.dofs, t1, c1, sol1.newton_iterations)]


def table(ref, rows, large, load):
    lines = [f"2x2, tip 0 displaced {DISPLACEMENT} D at angle {ANGLE} rad, V/V_flat = {V_FRAC}; reference: "
             f"`reference` preset refined 1.5x ({ref.dofs} dofs, p = {ref.pressure:.7f}; its "
             f"distance to `reference`: see that row). Target: p and forces within {TARGET:g}.", "",
             "| preset | dofs | wall (s) | CPU (s) | p rel. error | force rel. error | Newton it. |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]:.3f} | {r[4]:.2e} | {r[5]:.2e} | {r[6]} |")
    lines += ["", "| large array | dofs | wall (s) | CPU (s) | Newton it. |", "|---|---|---|---|---|"]
    for r in large:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]:.3f} | {r[4]} |")
    lines += ["", f"Load average (1 min) {load[0]:.1f} on {load[1]} cores during the run; best of the "
              "repeats.", ""]
    return "\n".join(lines)


def existence_study(levels, arrangement):
    """The existence limits of a 2x2 block (vertical, or tip 0 displaced as above) on the
    default preset refined by each factor in ``levels``: the physical limit (phi = 90 deg,
    extrapolated), its extrapolation error, the last admissible volume, and the wall time."""
    from elastocap.pillars.interface import existence_limit

    a, X, h, _ = state(2)
    if arrangement == "vertical":
        X = np.zeros_like(X)
    rows = []
    for f in levels:
        s = PRESETS["default"] if f == 1 else PRESETS["default"].refined(f)
        c0 = time.process_time()
        r = existence_limit(a, X, h, s)
        rows.append((f, r["lower"], r["upper"], time.process_time() - c0))
    lines = [f"Existence range of the pinned surface, 2x2 block, {arrangement} tips "
             f"({'tip 0 displaced %g D at angle %g rad' % (DISPLACEMENT, ANGLE) if arrangement != 'vertical' else 'all at their bases'}), "
             "`default` preset refined by f (bulk size / f, ring segments x f, ring growth 1 + (q-1)/f, first ring / f). "
             "Limit: the volume where the largest contact-line angle reaches 90 deg (extrapolated from the "
             "admissible states with sin phi >= 0.9; error: quadratic vs linear fit).", "",
             "| f | lower V/V_flat | its error | last solved | tip | upper V/V_flat | its error | CPU (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for f, lo, hi, c in rows:
        lines.append(f"| {f:g} | {lo['volume_fraction']:.5f} | {lo['extrapolation_error']:.1e} | "
                     f"{lo['last_admissible']:.5f} | {lo['tip']} | {hi['volume_fraction']:.5f} | "
                     f"{hi['extrapolation_error']:.1e} | {c:.0f} |")
    if len(rows) > 1:
        d = abs(rows[-1][1]["volume_fraction"] - rows[-2][1]["volume_fraction"])
        lines += ["", f"Change of the lower limit between the two finest levels: {d:.1e}."]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--existence", default=None, choices=("vertical", "displaced"),
                    help="only the existence-limit refinement study of this 2x2 arrangement")
    ap.add_argument("--levels", default="1,1.5", help="refinement factors of --existence")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--n", type=int, default=14)
    ap.add_argument("--readme", default=None, help="splice the table into this markdown file's "
                    "'bench_interface' generated block")
    args = ap.parse_args()
    if args.existence:
        text = existence_study([float(x) for x in args.levels.split(",")], args.existence)
        text += (f"\nLoad average (1 min) {os.getloadavg()[0]:.1f}. Measured by `python benchmarks/"
                 f"bench_interface.py --existence {args.existence} --levels {args.levels}"
                 + (f" --readme {args.readme}`." if args.readme else "`."))
        print(text)
        if args.readme:
            import sys
            sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
            from _splice import splice
            splice(args.readme, f"existence_{args.existence}", text)
        return
    ref, rows = bench_2x2(args.repeat)
    large = bench_large(args.n, args.repeat)
    load = (os.getloadavg()[0], os.cpu_count())
    text = table(ref, rows, large, load)
    print(text)
    if args.readme:
        import sys
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from _splice import splice
        splice(args.readme, "bench_interface",
               text + f"\nMeasured by `python benchmarks/bench_interface.py --readme {args.readme}`.")


if __name__ == "__main__":
    main()
