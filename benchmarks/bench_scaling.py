"""Where the defect scene's cost goes as N grows (issue #12 section 3): steps, rejected steps,
right-hand sides, Jacobians, LU factorisations and discontinuity restarts versus N.

Usage::

    python benchmarks/bench_scaling.py                         # N = 100, 200, 400, 1000
    python benchmarks/bench_scaling.py --sizes 100 1000 --doc docs/lamellae-dynamics.md

Each row is one ``+exp=drying`` run with ``exp.n_plates=N``, ``exp.defect_cell=N-2``,
``solver.output_dt=1`` to ``exp.t_end`` (``--t-end``, default 1000 tau_m as in
bench_drying's table 2) or the scene's own stop, the default preset otherwise.  The stepper
factory :func:`elastocap.lamellae.stepper.make` is wrapped (our own module, no library
internals) to count per stepper: accepted steps, step attempts (an attempt is a distinct time
``t + h`` at which the Newton iteration evaluates the right-hand side during one ``step()``;
attempts - 1 are rejected or Newton-failed tries), LU factorisations (scipy's documented
``nlu``) and the time spent in the right-hand side and the Jacobian.  "After a restart" counts
the accepted steps among the first 10 of a stepper whose start was a discontinuity (a drying
or contact event; the first stepper and segment boundaries excluded).  CPU is process time.
Nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

NAME = "python benchmarks/bench_scaling.py --doc"
K_AFTER = 10  #: steps counted as "after a restart"


class _Counting:
    """Wraps a stepper of :mod:`elastocap.lamellae.stepper`: counts, per stepper, accepted steps,
    attempts and LU factorisations, and times the right-hand side and the Jacobian."""

    log: list = []

    def __init__(self, make, method, fun, jac, t0, y0, t_bound, **kw):
        self.rec = dict(t0=float(t0), steps=0, attempts=0, nlu=0, fun_s=0.0, jac_s=0.0, nfev=0, njev=0,
                        t_bound=float(t_bound))
        self._times = set()

        rec, times = self.rec, self._times

        class Fun:  # the right-hand side object, timed (attributes forwarded: the multirate stepper uses them)
            def __call__(self, t, y):
                c = time.process_time()
                out = fun(t, y)
                rec["fun_s"] += time.process_time() - c
                rec["nfev"] += 1
                times.add(float(t))
                return out

            def __getattr__(self, name):
                return getattr(fun, name)

            def __setattr__(self, name, value):
                setattr(fun, name, value)

        f = Fun()

        def j(t, y):
            c = time.process_time()
            out = jac(t, y)
            self.rec["jac_s"] += time.process_time() - c
            self.rec["njev"] += 1
            return out

        self._s = make(method, f, j, t0, y0, t_bound, **kw)
        _Counting.log.append(self.rec)

    t = property(lambda self: self._s.t)
    y = property(lambda self: self._s.y)
    status = property(lambda self: self._s.status)
    step_size = property(lambda self: self._s.step_size)

    def step(self):
        t_a = self._s.t
        self._times.clear()
        st0 = dict(getattr(self._s, "stats", None) or {})
        c = time.process_time()
        self._s.step()
        st1 = getattr(self._s, "stats", None)
        if st1 is not None:  # per step: start, size, CPU, refined unit-steps, refined half steps, rejections
            self.rec.setdefault("per_step", []).append(
                (t_a, self._s.t - t_a, time.process_time() - c, st1["refined_units"] - st0["refined_units"],
                 st1["refined_steps"] - st0["refined_steps"], st1["macro_rejected"] - st0["macro_rejected"]))
        self.rec["steps"] += 1
        self.rec["attempts"] += max(1, len({t for t in self._times if t != t_a}))
        self.rec["nlu"] = int(getattr(self._s, "nlu", 0))
        st = getattr(self._s, "stats", None)
        if st is not None:  # the multirate stepper: refined work
            self.rec.update(refined_units=int(st["refined_units"]), refined_steps=int(st["refined_steps"]),
                            max_level=int(st["max_level"]), macro_rejected=int(st["macro_rejected"]))

    def dense_output(self):
        return self._s.dense_output()


def simulate(N, t_end=None, settings_over=None, overrides=(), perturb=None):
    """(trajectory, CPU s, wall s) of the drying scene with N plates from its own initial state to
    ``t_end`` or its own stop (the integration alone: composition and set-up not timed)."""
    import dataclasses

    from bench_drying import _ctx
    from elastocap.lamellae.dynamics import integrate
    from pipeline.scenes import drying

    ctx = _ctx("drying", [f"exp.n_plates={N}", f"exp.defect_cell={N - 2}", "solver.output_dt=1.0", *overrides])
    e = ctx.exp
    theta0, V0 = drying.initial_state(ctx)[:2]
    if perturb is not None:  # (plate, amplitude): one plate's initial tilt moved (the metric's robustness)
        theta0 = theta0.copy()
        theta0[perturb[0] % N] += perturb[1]
    er, _ = drying.evaporation(ctx, e.V_over_d * float(ctx.groups["d"]))
    model = drying.build_model(ctx, er.eps)
    s = drying.settings(ctx)
    if settings_over:
        s = dataclasses.replace(s, **settings_over)
    check = drying.trapped_check(model, er.tau_e_over_tau_m)
    c0, w0 = time.process_time(), time.perf_counter()
    tr = integrate(model, theta0, V0, float(t_end if t_end is not None else e.t_end), s,
                   stop_when_dry=float(e.t_after_dry), segment_check=check)
    return tr, time.process_time() - c0, time.perf_counter() - w0


def run(N, t_end, settings_over=None, overrides=()):
    """(row dict, trajectory) of one instrumented drying run with N plates."""
    from elastocap.lamellae import stepper

    make = stepper.make
    _Counting.log = []
    stepper.make = lambda method, fun, jac, t0, y0, t_bound, **kw: _Counting(make, method, fun, jac, t0, y0,
                                                                            t_bound, **kw)
    try:
        tr, cpu, wall = simulate(N, t_end, settings_over, overrides)
    finally:
        stepper.make = make
    log = _Counting.log
    seg = float(50.0)
    # a stepper that starts on a segment boundary (or at t = 0) follows no discontinuity
    disc = [r for r in log if r["t0"] > 0 and abs(r["t0"] / seg - round(r["t0"] / seg)) > 1e-9]
    steps = sum(r["steps"] for r in log)
    after = sum(min(r["steps"], K_AFTER) for r in disc)
    row = dict(N=N, cpu=cpu, wall=wall, load=os.getloadavg()[0], steps=steps,
               rejected=sum(r["attempts"] - r["steps"] for r in log), nfev=sum(r["nfev"] for r in log),
               njev=sum(r["njev"] for r in log), nlu=sum(r["nlu"] for r in log), restarts=len(disc),
               steppers=len(log), after=after, fun_s=sum(r["fun_s"] for r in log),
               jac_s=sum(r["jac_s"] for r in log), dried=int(np.isfinite(tr.dry_time).sum()),
               stop=f"{tr.status} at {tr.t_stop:.4g}",
               steps_per_restart=float(np.mean([r["steps"] for r in disc])) if disc else float("nan"),
               refined_units=sum(r.get("refined_units", 0) for r in log),
               refined_steps=sum(r.get("refined_steps", 0) for r in log),
               max_level=max([r.get("max_level", 0) for r in log] or [0]),
               rejected_macro=sum(r.get("macro_rejected", 0) for r in log))
    per = [x for r in log for x in r.get("per_step", ())]
    row["per_step"] = np.array(per).reshape(-1, 6)
    return row, tr


#: the time windows of the phase table (tau_m): the coarsening transient, the quiet wet array,
#: the drying cascade (the first drying is at about 218 tau_m), what remains
PHASES = ((0.0, 50.0), (50.0, 200.0), (200.0, 300.0), (300.0, np.inf))
PHASE_HEAD = ("| N | phase (tau_m) | macro steps | mean macro step (tau_m) | CPU (s) | CPU per macro step (ms) | "
              "refined unit-steps per macro step | refined half steps per macro step | macro rejections |")


def phases(sizes, t_end, rtol=1e-6) -> list[str]:
    """Rows of the multirate cost by phase: per N and time window, the macro steps, their mean
    size, the CPU spent in them and the refined work (the stepper's own counters)."""
    rows = [PHASE_HEAD, "|" + "---|" * (PHASE_HEAD.count("|") - 1)]
    fits = []
    for N in sizes:
        try:
            r, tr = run(N, t_end, dict(method="multirate", rtol=rtol, atol=1e-3 * rtol))
        except Exception as err:  # noqa: BLE001  (a failed run is a row, not the end of the table)
            rows.append(f"| {N} | failed: {str(err)[:120]} | | | | | | | |")
            continue
        L = r["per_step"]
        for lo, hi in PHASES:
            m = (L[:, 0] >= lo) & (L[:, 0] < hi)
            k = int(m.sum())
            if not k:
                continue
            rows.append(f"| {N} | {lo:g}-{hi:g} | {k} | {L[m, 1].mean():.3g} | {L[m, 2].sum():.2f} | "
                        f"{1e3 * L[m, 2].sum() / k:.1f} | {L[m, 3].sum() / k:.0f} | {L[m, 4].sum() / k:.1f} | "
                        f"{int(L[m, 5].sum())} |")
        rows.append(f"| {N} | all (stop: {r['stop']}; CPU {r['cpu']:.2f} s, load {r['load']:.1f}) | {len(L)} | "
                    f"{L[:, 1].mean():.3g} | {L[:, 2].sum():.2f} | {1e3 * L[:, 2].sum() / max(len(L), 1):.1f} | "
                    f"{L[:, 3].sum() / max(len(L), 1):.0f} | {L[:, 4].sum() / max(len(L), 1):.1f} | "
                    f"{int(L[:, 5].sum())} |")
        fits.append((N, len(L), L[:, 2].sum()))
        print("\n".join(rows[-len(PHASES) - 1:]), flush=True)
    if len(fits) > 1:
        x = np.log([f[0] for f in fits])
        rows += ["", f"Fitted over the rows (log-log least squares): macro steps ~ N^"
                 f"{np.polyfit(x, np.log([f[1] for f in fits]), 1)[0]:.2f}, CPU ~ N^"
                 f"{np.polyfit(x, np.log([f[2] for f in fits]), 1)[0]:.2f}."]
    return rows


HEAD = ("| N | CPU (s) | wall (s) | load | steps | rejected | right-hand sides | Jacobians | LU | "
        "restarts (events) | steps per restart | steps <= 10 after a restart | CPU in RHS / Jacobian (s) | "
        "CPU per step (ms) | cells dried | stop |")


def fmt(r) -> str:
    return (f"| {r['N']} | {r['cpu']:.2f} | {r['wall']:.2f} | {r['load']:.1f} | {r['steps']} | {r['rejected']} | "
            f"{r['nfev']} | {r['njev']} | {r['nlu']} | {r['restarts']} | {r['steps_per_restart']:.1f} | "
            f"{r['after']} ({100 * r['after'] / max(r['steps'], 1):.0f}%) | {r['fun_s']:.2f} / {r['jac_s']:.2f} | "
            f"{1e3 * r['cpu'] / max(r['steps'], 1):.2f} | {r['dried']} | {r['stop']} |")


def exponents(rows) -> str:
    N = np.log([r["N"] for r in rows])
    out = []
    for key, lab in (("cpu", "CPU"), ("steps", "steps"), ("restarts", "restarts"), ("nfev", "right-hand sides")):
        v = np.array([max(r[key], 1e-12) for r in rows], float)
        out.append(f"{lab} ~ N^{np.polyfit(N, np.log(v), 1)[0]:.2f}")
    per = np.array([r["cpu"] / max(r["steps"], 1) for r in rows])
    out.append(f"CPU per step ~ N^{np.polyfit(N, np.log(per), 1)[0]:.2f}")
    return "Fitted over the rows (log-log least squares): " + ", ".join(out) + "."


def final_errors(tr, ref):
    """(max |final tilt - reference| over plates, at the last common output time; cells whose
    dried state differs at the end; max |dry time - reference| over cells dried in both)."""
    k = min(tr.t.size, ref.t.size) - 1
    e_th = float(np.max(np.abs(tr.theta[k] - ref.theta[k])))
    both = np.isfinite(tr.dry_time) & np.isfinite(ref.dry_time)
    e_dry = float(np.max(np.abs(tr.dry_time[both] - ref.dry_time[both]))) if both.any() else float("nan")
    return e_th, int(np.sum(np.isfinite(tr.dry_time) != np.isfinite(ref.dry_time))), e_dry, float(tr.t[k])


def cached(N, method, rtol, cache: Path, t_end=None, max_step=None):
    """(trajectory, CPU s, wall s, load) of one drying run with N plates (``method`` at ``rtol``,
    atol = 1e-3 rtol, ``max_step`` if given), cached as .pkl in ``cache`` (the reference runs of
    :func:`ladder` share the file names)."""
    import pickle

    cache.mkdir(parents=True, exist_ok=True)
    if method == "BDF" and max_step == 0.25:
        f = cache / f"ref_N{N}_rtol{rtol:.0e}_t{t_end}.pkl"
    else:
        f = cache / f"run_N{N}_{method}_rtol{rtol:.0e}_ms{max_step}_t{t_end}.pkl"
    if f.exists():
        return pickle.loads(f.read_bytes())
    over = dict(method=method, rtol=rtol, atol=1e-3 * rtol)
    if max_step is not None:
        over["max_step"] = max_step
    tr, cpu, wall = simulate(N, t_end, over)
    out = (tr, cpu, wall, os.getloadavg()[0])
    f.write_bytes(pickle.dumps(out))
    return out


#: the converging accuracy metric (session 8): the drying times of the cells within FRONT_J
#: cells of the defect (the defect and the first 6 dried cells on each front); farther out the
#: pattern is set by the bundling instability of the uniform array, which amplifies integration
#: errors at about 0.4 / tau_m, so it does not converge under tolerance refinement for N >= 200
#: (``--metric-study``)
FRONT_J = 24


def _dist(N, defect):
    """Distance (cells, periodic) of every cell from the defect cell."""
    c = np.arange(N)
    return np.minimum((c - defect) % N, (defect - c) % N)


def front_error(tr, ref, defect, J=FRONT_J) -> float:
    """max |dry time - reference| over the cells within J cells of the defect (J = 0: the time of
    the first drying, the defect's own); a cell dried in one run only counts as infinite."""
    a, b = tr.dry_time, ref.dry_time
    fa, fb = np.isfinite(a), np.isfinite(b)
    err = np.where(fa & fb, np.abs(np.where(fa, a, 0.0) - np.where(fb, b, 0.0)), np.where(fa == fb, 0.0, np.inf))
    return float(err[_dist(a.size, defect) <= J].max())


def asymmetry(tr, defect, t=5.0, K=60) -> float:
    """max over k < K of |theta_{d-k} + theta_{d+1+k} - pi| at the output time t: the scene is
    mirror-symmetric about the defect cell d (between plates d and d+1), and the pairing of the
    fronts amplifies an antisymmetric error (session 8: BDF keeps the symmetry to round-off)."""
    N = tr.theta.shape[1]
    j = min(int(np.searchsorted(tr.t, t)), tr.t.size - 1)
    k = np.arange(min(K, N // 2))
    return float(np.max(np.abs(tr.theta[j][(defect - k) % N] + tr.theta[j][(defect + 1 + k) % N] - np.pi)))


#: initial tilt perturbations of one plate next to the defect (rad) in the metric study
PERTURB = (1e-8, 1e-6, 1e-5)

METRIC_HEAD = ("| N | BDF rtol | first drying (defect) | cells within 8 | within 24 (the metric) | within 48 | "
               "within 96 | final tilt (rad) | dried-cell mismatch | mirror asymmetry at t = 5 (rad) | CPU (s) | load |")


def metric_study(sizes, rtols, ref_rtol, cache: Path) -> list[str]:
    """Rows of the convergence study of the accuracy metric: BDF at each rtol against BDF at
    ``ref_rtol`` (max_step 0.25), errors of the drying times within 0, 8, 24, 48, 96 cells of the
    defect, the final tilts and the dried cells."""
    rows = [METRIC_HEAD, "|" + "---|" * (METRIC_HEAD.count("|") - 1)]
    for N in sizes:
        ref = cached(N, "BDF", ref_rtol, cache, max_step=0.25)[0]
        rows.append(f"| {N} | {ref_rtol:.0e} (reference, max_step 0.25) | - | - | - | - | - | - | - | "
                    f"{asymmetry(ref, N - 2):.1e} | - | - |")
        for rtol in rtols:
            tr, cpu, _, load = cached(N, "BDF", rtol, cache)
            e_th, mism, _, _ = final_errors(tr, ref)
            cols = [f"{front_error(tr, ref, N - 2, J):.1e}" if J < N // 2 else "-" for J in (0, 8, 24, 48, 96)]
            rows.append(f"| {N} | {rtol:.0e} | " + " | ".join(cols) + f" | {e_th:.2e} | {mism} | {asymmetry(tr, N - 2):.1e} | "
                        f"{cpu:.2f} | {load:.1f} |")
            print(rows[-1], flush=True)
        for amp in PERTURB:  # robustness: an antisymmetric (one-sided) perturbation of the initial state
            c0 = time.process_time()
            tr = simulate(N, None, dict(method="BDF", rtol=1e-7, atol=1e-10), perturb=(N - 2 - 3, amp))[0]
            cpu = time.process_time() - c0
            e_th, mism, _, _ = final_errors(tr, ref)
            cols = [f"{front_error(tr, ref, N - 2, J):.1e}" if J < N // 2 else "-" for J in (0, 8, 24, 48, 96)]
            rows.append(f"| {N} | 1e-07, plate d-3 tilted by {amp:.0e} rad at t = 0 | " + " | ".join(cols)
                        + f" | {e_th:.2e} | {mism} | {asymmetry(tr, N - 2):.1e} | {cpu:.2f} | {os.getloadavg()[0]:.1f} |")
            print(rows[-1], flush=True)
    return rows


LADDER_HEAD = ("| N | stepper | rtol | first-drying error (tau_m) | front error: dry times within 24 cells (tau_m) | "
               "mirror asymmetry at t = 5 (rad) | cells dried | macro / global steps | CPU (s) | wall (s) | load | stop |")


def bundle_mismatch(tr, ref, d) -> int:
    """Bundles of the final histogram (bundles.detect on the last common output time) not matched
    by the reference's: half the L1 distance of the two bundle-size histograms."""
    from elastocap.lamellae import bundles

    k = min(tr.t.size, ref.t.size) - 1
    a = bundles.detect(tr.theta[k], d).bundle_count[0]
    b = bundles.detect(ref.theta[k], d).bundle_count[0]
    return int(np.abs(a - b).sum() // 2)


def ladder(sizes, entries, ref_rtol, cache: Path, t_end=None, records=None, ref_max_n=None) -> list[str]:
    """Rows of the accuracy ladder: each (method, rtol) against a BDF run at ``ref_rtol``
    (atol = 1e-3 rtol, max_step 0.25), errors by the converging metric (:func:`front_error`: the
    first drying, the drying times within FRONT_J cells of the defect); BDF runs and references
    cached as .pkl in ``cache`` (multirate runs are not: its code is what changes); ``records``
    (a list) receives (N, method, rtol, CPU, front error) per run."""
    rows = [LADDER_HEAD, "|" + "---|" * (LADDER_HEAD.count("|") - 1)]
    last_stop = t_end
    for N in sizes:
        ref = None
        if ref_max_n is None or N <= ref_max_n or (cache / f"ref_N{N}_rtol{ref_rtol:.0e}_t{t_end}.pkl").exists():
            ref, cpu_r, wall_r, load_r = cached(N, "BDF", ref_rtol, cache, t_end, max_step=0.25)
            rows.append(f"| {N} | reference: BDF, max_step 0.25 | {ref_rtol:.0e} | - | - | {asymmetry(ref, N - 2):.1e} | "
                        f"{int(np.isfinite(ref.dry_time).sum())} | {ref.stats['n_steps']} | {cpu_r:.2f} | {wall_r:.2f} | "
                        f"{load_r:.1f} | {ref.status} at {ref.t_stop:.4g} |")
        else:
            rows.append(f"| {N} | reference: not run (--ref-max-n {ref_max_n}) | | | | | | | | | | |")
        print(rows[-1], flush=True)
        # every run to the reference's stop (the same horizon: past it a run whose pattern differs
        # in the part that does not converge may go on to a later stop and cost more for that alone)
        # (without a reference: the last reference's stop)
        horizon = float(ref.t_stop) if ref is not None else last_stop
        last_stop = horizon
        for method, rtol in entries:
            try:
                if method == "BDF":
                    tr, cpu, wall, load = cached(N, method, rtol, cache, horizon)
                else:
                    tr, cpu, wall = simulate(N, horizon, dict(method=method, rtol=rtol, atol=1e-3 * rtol))
                    load = os.getloadavg()[0]
            except ValueError as err:  # a combination the stepper refuses (multirate above MAX_RTOL)
                rows.append(f"| {N} | {method} | {rtol:.0e} | refused: {err} | | | | | | | | |")
                print(rows[-1], flush=True)
                continue
            except Exception as err:  # noqa: BLE001  (a failed run is a row: the stepper's verdict)
                rows.append(f"| {N} | {method} | {rtol:.0e} | failed: {str(err)[:100]} | | | | | | | | |")
                print(rows[-1], flush=True)
                continue
            e0 = front_error(tr, ref, N - 2, 0) if ref is not None else float("nan")
            ef = front_error(tr, ref, N - 2) if ref is not None else float("nan")
            c = (lambda x: "-" if not np.isfinite(x) and ref is None else f"{x:.2e}")  # noqa: E731
            rows.append(f"| {N} | {method} | {rtol:.0e} | {c(e0)} | {c(ef)} | {asymmetry(tr, N - 2):.1e} | "
                        f"{int(np.isfinite(tr.dry_time).sum())} | "
                        f"{tr.stats['n_steps']} | {cpu:.2f} | {wall:.2f} | {load:.1f} | {tr.status} at {tr.t_stop:.4g} |")
            if records is not None:
                records.append((N, method, rtol, cpu, ef))
            print(rows[-1], flush=True)
    return rows


LOCAL_HEAD = ("| stepper | macro / global steps to t_end | largest local error per step (/ tol) | median | "
              "global error near the defect at t = 1 / 2 / 3 tau_m (rad) |")


def local_errors(N, rtol, t_end, cost_halves, cache: Path) -> list[str]:
    """Rows of the local-versus-global error probe (session 9): multirate at each COST_HALF, every
    macro step's local error (its end state against scipy BDF at rtol 1e-11 from the same start
    state, scaled by the tolerance), and the global error of the tilts within FRONT_J cells of the
    defect at t = 1, 2, 3 against BDF at rtol 1e-10 from t = 0; BDF at ``rtol`` (cached run) for
    its global error."""
    from scipy.integrate import solve_ivp

    from elastocap.lamellae import multirate, stepper

    rows = [LOCAL_HEAD, "|" + "---|" * (LOCAL_HEAD.count("|") - 1)]
    near = _dist(N, N - 2) <= FRONT_J
    make = stepper.make
    tight = None
    for ch in cost_halves:
        rec = []

        class Rec:
            def __init__(self, *a, **kw):
                self.s, self.fun, self.jac = make(*a, **kw), a[1], a[2]

            t = property(lambda self: self.s.t)
            y = property(lambda self: self.s.y)
            status = property(lambda self: self.s.status)
            step_size = property(lambda self: self.s.step_size)

            def __getattr__(self, k):
                return getattr(self.s, k)

            def step(self):
                t0, y0 = self.s.t, self.s.y.copy()
                self.s.step()
                rec.append((self, t0, y0, self.s.t, self.s.y.copy()))

            def dense_output(self):
                return self.s.dense_output()

        old = multirate.COST_HALF
        multirate.COST_HALF, stepper.make = float(ch), Rec
        try:
            simulate(N, t_end, dict(method="multirate", rtol=rtol, atol=1e-3 * rtol))
        finally:
            multirate.COST_HALF, stepper.make = old, make
        w0 = rec[0][0]
        if tight is None:
            tight = solve_ivp(w0.fun, (0.0, t_end), rec[0][2], method="BDF", rtol=1e-10, atol=1e-13, jac=w0.jac,
                              dense_output=True).sol
        loc = []
        for w, t0, y0, t1, y1 in rec:
            ye = solve_ivp(w.fun, (t0, t1), y0, method="BDF", rtol=1e-11, atol=1e-14, jac=w.jac).y[:, -1]
            loc.append(float(np.max(np.abs(y1 - ye) / (1e-3 * rtol + rtol * np.abs(ye)))))
        ends = np.array([r[3] for r in rec])
        glob = []
        for tq in (1.0, 2.0, 3.0):
            k = int(np.argmin(np.abs(ends - tq)))
            glob.append(f"{np.abs(rec[k][4][:N] - tight(ends[k])[:N])[near].max():.1e}")
        rows.append(f"| multirate, COST_HALF {ch:g} | {len(rec)} | {max(loc):.2f} | {np.median(loc):.2f} | "
                    + " / ".join(glob) + " (at the nearest step end) |")
        print(rows[-1], flush=True)
    tr = cached(N, "BDF", rtol, cache, 650.0)[0]
    glob = [f"{np.abs(tr.theta[int(np.searchsorted(tr.t, tq))] - tight(tq)[:N])[near].max():.1e}"
            for tq in (1.0, 2.0, 3.0)]
    rows.append("| BDF (cached run) | - | - | - | " + " / ".join(glob) + " (output times) |")
    return rows


def emit(doc, name, head, rows):
    """Print a study's table with the machine and the load around it, and splice it into `doc`."""
    text = "\n".join([head, "", *rows, "", f"Load average at the end: {os.getloadavg()[0]:.2f}."])
    print(text)
    if doc:
        from _splice import splice

        splice(doc, name, text)
    return 0


def main(argv=None) -> int:
    import platform

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[100, 200, 400, 1000])
    ap.add_argument("--t-end", type=float, default=1000.0)
    ap.add_argument("--doc", type=Path, default=None)
    ap.add_argument("--method", default=None, help="solver.method (default: the preset's)")
    ap.add_argument("--rtol", type=float, default=None, help="solver.rtol (atol = 1e-3 rtol)")
    ap.add_argument("--ladder", nargs="*", default=None, metavar="METHOD:RTOL",
                    help="accuracy ladder instead of the diagnosis, e.g. BDF:1e-6 multirate:1e-6")
    ap.add_argument("--metric-study", nargs="*", type=float, default=None, metavar="RTOL",
                    help="convergence of the accuracy metric: BDF at these rtols (default 1e-6 1e-7 1e-8) "
                         "against --ref-rtol, at --sizes")
    ap.add_argument("--edge-tol", type=float, default=None,
                    help="multirate.EDGE_TOL for this run (the exchange-error test of the refined sets)")
    ap.add_argument("--cost-half", type=float, default=None,
                    help="multirate.COST_HALF for this run (the cost model's fixed cost of a refined half step)")
    ap.add_argument("--local-errors", action="store_true",
                    help="multirate's local error per macro step against its global error near the defect "
                         "(N = --sizes[0], rtol --rtol or 1e-6, to --t-end), at COST_HALF 100 and 300")
    ap.add_argument("--phases", action="store_true", help="multirate's cost by phase of the run (at --sizes, to --t-end)")
    ap.add_argument("--ref-rtol", type=float, default=1e-9)
    ap.add_argument("--ref-max-n", type=int, default=None,
                    help="--ladder: above this N run no reference (CPU columns only) unless one is cached")
    ap.add_argument("--cache", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp")) / "elastocap_bench_scaling")
    a = ap.parse_args(argv)
    so = {}
    if a.method:
        so["method"] = a.method
    if a.rtol:
        so.update(rtol=a.rtol, atol=1e-3 * a.rtol)
    import elastocap.lamellae.meniscus_jit  # noqa: F401  (kernels loaded before any timing)

    head = (f"Machine: {platform.platform()}, {os.cpu_count()} cpus, Python {platform.python_version()}; "
            f"load average at the start: {os.getloadavg()[0]:.2f}.")
    simulate(100, 5.0)  # warm-up: imports, kernels, caches
    if a.edge_tol is not None:
        from elastocap.lamellae import multirate

        multirate.EDGE_TOL = float(a.edge_tol)
    if a.cost_half is not None:
        from elastocap.lamellae import multirate

        multirate.COST_HALF = float(a.cost_half)
    if a.local_errors:
        return emit(a.doc, NAME + " --local-errors", head,
                    local_errors(a.sizes[0], a.rtol or 1e-6, a.t_end, (100.0, 300.0), a.cache))
    if a.phases:
        return emit(a.doc, NAME + " --phases", head, phases(a.sizes, a.t_end))
    if a.metric_study is not None:
        return emit(a.doc, NAME + " --metric-study", head,
                    metric_study(a.sizes, a.metric_study or [1e-6, 1e-7, 1e-8], a.ref_rtol, a.cache))
    if a.ladder is not None:
        entries = [(e.split(":")[0], float(e.split(":")[1])) for e in (a.ladder or ["BDF:1e-6", "multirate:1e-6"])]
        recs = []
        rows = ladder(a.sizes, entries, a.ref_rtol, a.cache, None if a.t_end == 1000.0 else a.t_end, recs,
                      a.ref_max_n)
        fits = []
        for method, rtol in entries:
            r = [x for x in recs if x[1] == method and x[2] == rtol]
            if len(r) > 1:
                N = np.log([x[0] for x in r])
                fits.append(f"{method} at rtol {rtol:.0e} (N = {r[0][0]}-{r[-1][0]}): CPU ~ N^"
                            f"{np.polyfit(N, np.log([x[3] for x in r]), 1)[0]:.2f}, worst "
                            f"{np.nanmax([x[4] for x in r]):.2e} tau_m (front error)")
        fit = ["Fitted over the rows (log-log least squares): " + "; ".join(fits) + ".", ""] if fits else []
        text = "\n".join([head, "", *rows, "", *fit, f"Load average at the end: {os.getloadavg()[0]:.2f}."])
        print(text)
        if a.doc:
            from _splice import splice

            splice(a.doc, NAME + " --ladder" + (" --scaling" if len(a.sizes) > 1 else "")
                   + (f" --edge-tol {a.edge_tol:g}" if a.edge_tol is not None else "")
                   + (f" --cost-half {a.cost_half:g}" if a.cost_half is not None else ""), text)
        return 0
    rows, lines, notes = [], [HEAD, "|" + "---|" * (HEAD.count("|") - 1)], []
    for N in a.sizes:
        r, _ = run(N, a.t_end, so or None)
        rows.append(r)
        lines.append(fmt(r))
        print(lines[-1], flush=True)
        if r["refined_steps"]:
            notes.append(f"N = {N}, multirate: refined steps {r['refined_steps']}, refined unit-steps "
                         f"{r['refined_units']} ({r['refined_units'] / max(r['steps'] * N, 1):.3f} of N per macro "
                         f"step), deepest level {r['max_level']}, macro rejections {r['rejected_macro']}.")
            print(f"  multirate: refined steps {r['refined_steps']}, refined unit-steps {r['refined_units']} "
                  f"({r['refined_units'] / max(r['steps'] * N, 1):.3f} of N per macro step), deepest level "
                  f"{r['max_level']}, macro rejections {r['rejected_macro']}", flush=True)
    text = "\n".join([head, "", *lines, "", exponents(rows), "", *([" ".join(notes), ""] if notes else []),
                      f"Load average at the end: {os.getloadavg()[0]:.2f}."])
    print(text)
    if a.doc:
        from _splice import splice

        splice(a.doc, NAME + (f" --method {a.method}" if a.method else "")
               + (f" --t-end {a.t_end:g}" if a.t_end != 1000.0 else ""), text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
