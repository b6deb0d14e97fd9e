"""Benchmark of the lamella stability computation (scene ``stability``, Sec. II.C).

Times the physics of a full stability scene: k1, k2 from the implemented moments on
``--n-volumes`` V/d values, lambda(pi), lambda(2 pi), the Bloch spectrum of 2N plates for all
modes, the critical volumes from the model, and the primary mode; and, separately, the
stability diagram (thresholds on an alpha x k_b grid).  Reports wall time (best of
``--repeat``) beside the accuracy of V*/d against a tightly converged value.

Usage: ``python benchmarks/bench_stability.py [--n-volumes 1000] [--repeat 5] [--markdown FILE]``.
No assertion is made on timings.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def stability_physics(n_volumes: int, d: float, alpha: float, k_b: float, n_plates: int = 32):
    from elastocap.lamellae import stability as ls

    V = np.linspace(0.3, 1.2, n_volumes)
    st = ls.vertical_array_stiffness(V, d, alpha)
    lam_pi = k_b + 2 * (st.k1 + st.k2)
    lam_2pi = k_b + 2 * (st.k2 - st.k1)
    f, lam_f = ls.bloch_eigenvalues(V, d, alpha, k_b, n_plates=n_plates)
    crit = ls.critical_volumes(d, alpha, k_b)
    mode = ls.primary_mode(0.9, d, alpha, k_b, n_plates=n_plates)
    return crit, lam_pi, lam_2pi, lam_f, mode


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None) -> int:
    from elastocap.lamellae import stability as ls
    from elastocap.lamellae.meniscus import MeniscusTolerances

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-volumes", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--markdown", default=None, help="also write the table to this file")
    ap.add_argument("--readme", default=None, help="splice the table into this markdown file's "
                    "'bench_stability' generated block")
    a = ap.parse_args(argv)
    d, alpha, k_b = 0.25, np.deg2rad(10.0), 13.4823
    stability_physics(50, d, alpha, k_b)  # warm up imports and caches
    t_scene, (crit, *_rest) = best_of(lambda: stability_physics(a.n_volumes, d, alpha, k_b), a.repeat)
    ref = float(ls.critical_volumes(d, alpha, k_b, MeniscusTolerances(), xtol=1e-15,
                                    n_scan=4000).upper)
    grid_a = np.deg2rad(np.linspace(1, 60, 12))[:, None]
    grid_k = np.geomspace(1, 100, 10)[None, :]
    t_diag, _ = best_of(lambda: ls.critical_volumes(d, grid_a, grid_k), max(1, a.repeat // 2))
    rows = [
        "| computation | wall time (s) | V*/d | error of V*/d |",
        "| --- | --- | --- | --- |",
        f"| stability scene physics, {a.n_volumes} volumes, 32 Bloch modes, thresholds, mode | "
        f"{t_scene:.3f} | {float(crit.upper):.7f} | {abs(float(crit.upper) - ref):.1e} |",
        f"| stability diagram, 12 alpha x 10 k_b | {t_diag:.3f} | | |",
    ]
    text = "\n".join(rows)
    print(text)
    if a.markdown:
        with open(a.markdown, "w") as fh:
            fh.write(text + "\n")
    if a.readme:
        import platform
        import sys
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _splice import splice

        note = (f"\n\nMeasured by `python benchmarks/bench_stability.py --readme README.md` on "
                f"{platform.machine()} with {__import__('os').cpu_count()} cores (best of {a.repeat}).")
        splice(a.readme, "bench_stability", text + note)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
