"""Benchmark of plate_moments and cell_state_derivatives: numpy (elastocap.lamellae.meniscus) vs numba (meniscus_jit).

Scenario (the dynamics' right-hand side): a periodic array of N plates, paper geometry
(d = 0.25, alpha = 10 deg), plate tilts ~ N(0, spread) about the vertical and volumes
uniform in [v_lo, v_hi] * d, with ``on_touchdown="zero"`` as ArrayModel calls it.  Two
mixes:

* ``pinned``: small tilts (spread 0.003), V/d in [0.95, 1.05]: nearly every cell pinned;
* ``mixed``: spread 0.05, V/d in [0.05, 1.15] plus 5 % dry cells: pinned, slid on both
  plates, slid on one plate and touchdown cells together;
* ``depinning``: spread 0.02, V/d in [0.88, 0.92]: around the depinning volume, a few cells
  slid on one plate (the numpy code's most expensive path: ~1.2 ms per call at N = 100).

For each N (100, 1000, 10000) and implementation: the median wall time of one call over
``--repeat`` calls (scaled down for large N) after a warm-up call, the speed-up, and the
largest |M_jit - M_numpy| over the array.  The time of the first jit call of the process
(loading the on-disk cache, or compiling on a fresh machine) is printed separately.

A second table times ``cell_state_derivatives`` (state plus the complex-step derivatives of
M_left, M_right, arc_length; what ArrayModel's Jacobian calls) on the N cells of the same
arrays, with the largest derivative difference relative to (1 + the largest derivative).

With ``--startup`` it measures instead what a fresh process pays before its first meniscus
solve, for each backend of :mod:`elastocap.lamellae.meniscus_jit` (``aot``: the ahead-of-time
compiled module; ``jit``: numba's JIT kernels from numba's on-disk cache,
``ELASTOCAP_AOT=0``; ``numpy``: the reference, ``ELASTOCAP_NO_JIT=1``): the wall time of
``import elastocap.lamellae.meniscus_jit`` and of the first ``plate_moments`` call at N = 100, the
best of ``--repeat`` fresh processes after one warm-up process (which fills the caches).
``--doc FILE`` writes that table into FILE between the markers
``<!-- BEGIN GENERATED: bench_meniscus --startup -->`` and its END.

Usage: ``python benchmarks/bench_meniscus.py [--repeat 200] [--sizes 100 1000 10000]``,
``python benchmarks/bench_meniscus.py --startup [--repeat 5] [--doc README.md]``.
Timings depend on the machine load; no assertion is made on them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

D = 0.25
ALPHA = np.deg2rad(10.0)
MIXES = {
    "pinned": dict(spread=0.003, v_lo=0.95, v_hi=1.05, dry=0.0),
    "mixed": dict(spread=0.05, v_lo=0.05, v_hi=1.15, dry=0.05),
    "depinning": dict(spread=0.02, v_lo=0.88, v_hi=0.92, dry=0.0),
}


def make_state(N, spread, v_lo, v_hi, dry, seed=0):
    rng = np.random.default_rng(seed)
    theta = 0.5 * np.pi + spread * rng.standard_normal(N)
    V = D * rng.uniform(v_lo, v_hi, N)
    V[rng.random(N) < dry] = 0.0
    return theta, V


def median_time(fn, repeat):
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


_STARTUP_PROBE = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
t1 = time.perf_counter()
import elastocap.lamellae.meniscus_jit as mj
t2 = time.perf_counter()
theta = 0.5 * np.pi + 0.003 * np.random.default_rng(0).standard_normal(100)
mj.plate_moments(theta, np.full(100, 0.95 * {d}), {d}, {alpha}, on_touchdown="zero")
t3 = time.perf_counter()
print(json.dumps(dict(backend=mj.backend(), numba="numba" in sys.modules, numpy=t1 - t0,
                      imp=t2 - t1, first=t3 - t2)))
"""
BACKENDS = {"aot": {}, "jit": {"ELASTOCAP_AOT": "0"}, "numpy": {"ELASTOCAP_NO_JIT": "1"}}


def startup_table(repeat: int) -> str:
    """Markdown table: import and first-call wall time of each backend in fresh processes."""
    root = Path(__file__).resolve().parent.parent
    code = _STARTUP_PROBE.format(d=D, alpha=ALPHA)
    rows = ["| backend | numba imported | import elastocap.lamellae.meniscus_jit (s) | first plate_moments, N = 100 (s) "
            "| total (s) |", "|---|---|---:|---:|---:|"]
    for name, extra in BACKENDS.items():
        env = {k: v for k, v in os.environ.items() if k not in ("ELASTOCAP_AOT", "ELASTOCAP_NO_JIT")}
        env.update(extra)
        best = None
        for i in range(repeat + 1):  # the first process fills the caches (AOT build, numba cache)
            out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True,
                                 text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            if i and (best is None or r["imp"] + r["first"] < best["imp"] + best["first"]):
                best = r
        if best["backend"] != name:
            raise SystemExit(f"asked for backend {name}, got {best['backend']}")
        rows.append(f"| {name} | {'yes' if best['numba'] else 'no'} | {best['imp']:.3f} | {best['first']:.3f} "
                    f"| {best['imp'] + best['first']:.3f} |")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows.append("")
    rows.append(f"Best of {repeat} fresh processes after a warm-up process (caches filled); load average "
                f"{load:.2f}; numpy's own import excluded.  `python benchmarks/bench_meniscus.py --startup`.")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=None,
                    help="calls timed at N = 100 (fewer for larger N; default 200); with --startup: "
                         "fresh processes per backend (default 5)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--startup", action="store_true", help="time import + first call per backend instead")
    ap.add_argument("--doc", help="with --startup: markdown file to write the table into (between markers)")
    args = ap.parse_args(argv)
    if args.startup:
        table = startup_table(args.repeat or 5)
        print(table)
        if args.doc:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from _splice import splice

            splice(args.doc, "bench_meniscus --startup", table)
        return
    args.repeat = args.repeat or 200

    from elastocap.lamellae import meniscus, meniscus_jit


    if not meniscus_jit.available():
        print("numba backend unavailable (ELASTOCAP_NO_JIT set or numba missing): both columns are numpy")
    theta, V = make_state(8, **MIXES["mixed"])
    t0 = time.perf_counter()
    meniscus_jit.plate_moments(theta, V, D, ALPHA, on_touchdown="zero")
    print(f"first jit call in this process (cache load or compile): {time.perf_counter() - t0:.3f} s\n")

    print("| mix | N | numpy [us/call] | jit [us/call] | speed-up | max abs dM | cases (counts 0-9) |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for mix, spec in MIXES.items():
        for N in args.sizes:
            theta, V = make_state(N, **spec)
            repeat = max(5, args.repeat * 100 // N)
            kw = dict(on_touchdown="zero")
            t_np = median_time(lambda: meniscus.plate_moments(theta, V, D, ALPHA, **kw), repeat)
            t_jit = median_time(lambda: meniscus_jit.plate_moments(theta, V, D, ALPHA, **kw), repeat)
            M0, c0 = meniscus.plate_moments(theta, V, D, ALPHA, **kw)
            M1, c1 = meniscus_jit.plate_moments(theta, V, D, ALPHA, **kw)
            dM = float(np.max(np.abs(M1 - M0)))
            same = "" if np.array_equal(c0.case, c1.case) else " (cases differ!)"
            counts = ",".join(str(int(k)) for k in np.bincount(c0.case, minlength=10))
            print(f"| {mix} | {N} | {t_np * 1e6:.1f} | {t_jit * 1e6:.1f} | {t_np / t_jit:.1f}x | "
                  f"{dM:.1e}{same} | {counts} |")

    print("\ncell_state_derivatives (cells n, n+1 of the same arrays):\n")
    print("| mix | N | numpy [us/call] | jit [us/call] | speed-up | max rel d(derivative) |")
    print("|---|---:|---:|---:|---:|---:|")
    fields = ("dM_left", "dM_right", "darc_length")
    for mix, spec in MIXES.items():
        for N in args.sizes:
            theta, V = make_state(N, **spec)
            th_r = np.roll(theta, -1)
            repeat = max(5, args.repeat * 100 // N)
            kw = dict(on_touchdown="zero")
            t_np = median_time(lambda: meniscus.cell_state_derivatives(theta, th_r, V, D, ALPHA, **kw),
                               repeat)
            t_jit = median_time(
                lambda: meniscus_jit.cell_state_derivatives(theta, th_r, V, D, ALPHA, **kw), repeat)
            r = meniscus.cell_state_derivatives(theta, th_r, V, D, ALPHA, **kw)
            j = meniscus_jit.cell_state_derivatives(theta, th_r, V, D, ALPHA, **kw)
            a = np.stack([getattr(r, f) for f in fields])
            b = np.stack([getattr(j, f) for f in fields])
            err = float(np.max(np.abs(b - a)) / (1 + np.max(np.abs(a))))
            same = "" if np.array_equal(r.state.case, j.state.case) else " (cases differ!)"
            print(f"| {mix} | {N} | {t_np * 1e6:.1f} | {t_jit * 1e6:.1f} | {t_np / t_jit:.1f}x | "
                  f"{err:.1e}{same} |")


if __name__ == "__main__":
    main()
