"""Benchmark of the pinned CMC interface solve (elastocap.pillars.interface).

Scenario (the dynamics' inner step): a 14 x 14 pillar array (paper geometry, rho = 0.075,
ell = 2.25) at V/V_flat = 0.97 (inside the pinned-surface existence range, see
docs/errata/pillars-interface.md), tips randomly displaced by up to 0.02 spacings; one
time step moves every tip by up to 0.002 and the surface + forces are re-solved,
warm-started from the previous step.  Two ways of following the tips:

* ``remesh``: a fresh Triangle mesh, previous surface interpolated onto it (the paper's
  "remeshed at every time step");
* ``moved``: the previous mesh moved smoothly with the tips (same topology), previous
  dofs and Jacobian factorisation reused as the CG preconditioner.

For each preset: DOFs, Newton iterations, wall time (best of ``--repeat``), and the error
of p and of the forces against a refined solve (``accurate`` preset refined 1.5x) on a
3 x 3 sub-problem with the same kind of displacements (the 14 x 14 reference would take
minutes).  Also times the mesher alone (Triangle vs the alternatives when installed).

Usage: ``python benchmarks/bench_interface.py [--repeat 3] [--n 14]``.  Timings depend on
the machine load; no assertion is made on them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from elastocap.pillars.interface import (PRESETS, PillarArray, flat_volume, make_mesh,
                                 solve_interface)
from elastocap.pillars.mesh import moved_mesh, pillar_bases


def _best(fn, repeat):
    """Best wall time and best CPU time (process_time: robust to other load) of ``fn``."""
    best = np.inf
    best_cpu = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        c0 = time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    _best.cpu = best_cpu
    return best, out


def bench_solve(n, repeat, frac=0.97):
    a = PillarArray(n, n)
    N = a.n_pillars
    Vf = flat_volume(a)
    h = np.full(N, a.pillar_length)
    rng = np.random.default_rng(0)
    X0 = rng.uniform(-0.02, 0.02, (N, 2))
    dX = rng.uniform(-0.002, 0.002, (N, 2))
    X1 = X0 + dX
    rows = []
    for name, s in PRESETS.items():
        t0 = time.perf_counter()
        base = solve_interface(a, X0, h, frac * Vf, s)
        t_cold = time.perf_counter() - t0
        t_re, sol = _best(lambda: solve_interface(a, X1, h, frac * Vf, s, initial=base), repeat)
        c_re = _best.cpu
        c0 = pillar_bases(a) + X0

        def moved():
            m = moved_mesh(base.mesh, a, c0, dX)
            return solve_interface(a, X1, h, frac * Vf, s, initial=base, mesh=m)
        t_mv, solm = _best(moved, repeat)
        c_mv = _best.cpu
        rows.append((name, sol.dofs, t_cold, base.newton_iterations, t_re, c_re,
                     sol.newton_iterations, t_mv, c_mv, solm.newton_iterations))
    print(f"\n{n}x{n} pillars, V/V_flat={frac}: one warm-started solve + forces "
          f"(best of {repeat})")
    print(f"{'preset':10s} {'dofs':>7s} {'cold[s]':>8s} {'it':>3s} {'remesh[s]':>10s} "
          f"{'cpu[s]':>7s} {'it':>3s} {'moved[s]':>9s} {'cpu[s]':>7s} {'it':>3s}")
    for r in rows:
        print(f"{r[0]:10s} {r[1]:7d} {r[2]:8.3f} {r[3]:3d} {r[4]:10.3f} {r[5]:7.3f} {r[6]:3d} "
              f"{r[7]:9.3f} {r[8]:7.3f} {r[9]:3d}")
    try:
        import os
        print("load average (1 min) during the run: %.2f on %d cores"
              % (os.getloadavg()[0], os.cpu_count()))
    except OSError:
        pass


def bench_accuracy(frac=0.97):
    a = PillarArray(3, 3)
    N = a.n_pillars
    Vf = flat_volume(a)
    rng = np.random.default_rng(1)
    X = rng.uniform(-0.1, 0.1, (N, 2))
    h = a.pillar_length - rng.uniform(0.0, 0.02, N)
    ref_s = PRESETS["accurate"].refined(2.5)
    ref = solve_interface(a, X, h, frac * Vf, ref_s)
    Fs = np.abs(ref.forces).max()
    print(f"\naccuracy on 3x3, random tips (|X|<=0.1), V/V_flat={frac}; reference "
          f"{ref.dofs} dofs, p={ref.pressure:.6f}, max|F|={Fs:.3e}")
    print(f"{'preset':10s} {'dofs/pillar':>11s} {'|dp/p|':>9s} {'|dF|/max|F|':>12s} "
          f"{'contour |dF|/max|F|':>20s}")
    for name, s in PRESETS.items():
        sol = solve_interface(a, X, h, frac * Vf, s)
        print(f"{name:10s} {sol.dofs // N:11d} {abs(sol.pressure / ref.pressure - 1):9.2e} "
              f"{np.abs(sol.forces - ref.forces).max() / Fs:12.2e} "
              f"{np.abs(sol.forces_contour - ref.forces).max() / Fs:20.2e}")


def bench_mesher(n, repeat):
    a = PillarArray(n, n)
    X = np.random.default_rng(0).uniform(-0.02, 0.02, (a.n_pillars, 2))
    print(f"\nmesher, {n}x{n} (best of {repeat})")
    for name, s in PRESETS.items():
        t, m = _best(lambda: make_mesh(a, X, s), repeat)
        print(f"triangle  {name:10s} {m.nelements:7d} cells {t:7.3f} s")
    for mod in ("gmsh", "meshpy"):
        try:
            __import__(mod)
            print(f"{mod} installed: not benchmarked here")
        except ImportError:
            print(f"{mod}: not installed (see docs/errata/pillars-interface.md)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--n", type=int, default=14)
    args = ap.parse_args()
    bench_mesher(args.n, args.repeat)
    bench_solve(args.n, args.repeat)
    bench_accuracy()


if __name__ == "__main__":
    main()
