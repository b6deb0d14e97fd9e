"""Benchmark of the pillar elastica for 196 pillars: the interpolation table vs the exact solution.

Times ``tip_force_and_height`` (table and exact) and ``tip_force_jacobian`` (table) on 196
tip displacements (the paper's 14 x 14 array), best of ``--repeat`` batches, and reports the
wall time beside the table's error against the exact solution on the same inputs.  (It was
a timing assertion in tests/pillars/test_elastica.py; timings are benchmarks, issue #18.)

Usage: ``python benchmarks/bench_elastica.py [--repeat 5] [--calls 500]``.  No assertion is
made on timings.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def best_of(fn, repeat: int, calls: int) -> float:
    """Best wall time per call (s) over ``repeat`` batches of ``calls`` calls."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main(argv=None) -> int:
    from elastocap.pillars import elastica as el

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--calls", type=int, default=500)
    a = ap.parse_args(argv)
    table = el.ElasticaTable()
    Xv = np.random.default_rng(0).uniform(-0.4, 0.4, (196, 2))
    exact = el.tip_force_and_height(Xv)
    tab = el.tip_force_and_height(Xv, table)
    err = max(float(np.max(np.abs(np.asarray(t) - np.asarray(e)))) for t, e in zip(tab, exact))
    t_table = best_of(lambda: el.tip_force_and_height(Xv, table), a.repeat, a.calls)
    t_jac = best_of(lambda: el.tip_force_jacobian(Xv, table), a.repeat, max(1, a.calls // 10))
    t_exact = best_of(lambda: el.tip_force_and_height(Xv), max(1, a.repeat // 2), 1)
    print("| computation, 196 pillars | wall time per call (us) | max abs error vs exact |")
    print("| --- | --- | --- |")
    print(f"| tip_force_and_height, table | {t_table * 1e6:.1f} | {err:.1e} |")
    print(f"| tip_force_jacobian, table | {t_jac * 1e6:.1f} | |")
    print(f"| tip_force_and_height, exact | {t_exact * 1e6:.0f} | 0 (reference) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
