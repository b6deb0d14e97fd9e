"""Benchmark of the pinned CMC interface solve (elastocap.pillars.interface): wall time beside error.

Target (issue 13): on a 2x2 block with one tip displaced by 0.05 D (along the angle 0.5 rad,
not a lattice direction) at V/V_flat = 0.95, ``solver=default`` gives p and the tip forces
within 5e-4 (relative; forces relative to the largest) of a converged reference in under 1 s
of solve time; the 14x14 interface at that accuracy (the same per-tip resolution) in under 2 s.

* ``2x2``: every preset of :data:`elastocap.pillars.interface.PRESETS` (cold solve: mesh,
  layer adaptation, Newton), error of p and of the forces against the ``reference`` preset
  refined 1.5x more (its own error against ``reference`` is printed as the reference's
  uncertainty).
* ``--large 8,14``: the same state on n x n arrays (tip 0 displaced), ``default`` preset: cold
  solve with its error against ``accurate``, and one dynamics-like step (every tip moved by up
  to 0.002 D, warm-started: the mesh moves with the tips and the factorisation is reused) with
  its distance to a cold solve on the same mesh (:func:`bench_large`).

Times: best of ``--repeat`` wall and CPU (process_time) times, with the load average; the
machine is shared, CPU time is the robust number.  ``--readme FILE`` splices the table into
the block ``bench_interface`` of FILE (README.md, docs/pillars.md).

* ``--scaling 2,4,8,14``: cold and warm (dynamics-like) cost against the number of pillars
  (block ``bench_interface_scaling``).
* ``--existence vertical|displaced --levels 1,1.5,2``: the existence limit under refinement
  with a Richardson estimate (blocks ``existence_*`` of docs/errata/pillars-interface.md).

Usage: ``python benchmarks/bench_interface.py [--repeat 2] [--large 8,14] [--readme README.md]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _splice import emit  # noqa: E402  (this folder, put on the path above)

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


def bench_large(n, repeat, steps=4, jacobian=False):
    """The state of :func:`state` on an n x n array, ``default`` preset: a cold solve (mesh,
    layer adaptation, Newton) with its error against a cold ``accurate`` solve of the same
    array (1.5x finer; on the 2x2 its own error is 5x below default's), then one
    dynamics-like step (every tip moved by up to 0.002 D, V lowered by 1e-4 V_flat,
    warm-started: the mesh moves with the tips, chord steps with the previous solve's
    factor) and its distance to a cold solve of the same state on the same (moved) mesh --
    the solver tolerance, not a discretisation difference; then ``steps`` more such steps
    (the factor ageing, as along the dynamics; their median CPU time) and, with
    ``jacobian``, the CPU time of the tip-force Jacobian (:func:`force_jacobian`) at the
    last state."""
    from elastocap.pillars.interface_newton import linear_backend

    a, X, h, V = state(n)
    s = PRESETS["default"]
    ref = solve_interface(a, X, h, V, PRESETS["accurate"])
    t, c, sol = _best(lambda: solve_interface(a, X, h, V, s), repeat)
    ep, eF = errors(sol, ref)
    rng = np.random.default_rng(0)
    X1 = X + rng.uniform(-0.002, 0.002, X.shape)
    V1 = V - 1e-4 * flat_volume(a)
    t1, c1, sol1 = _best(lambda: solve_interface(a, X1, h, V1, s, initial=sol), repeat)
    cold1 = solve_interface(a, X1, h, V1, s, mesh=sol1.mesh)
    wp, wF = errors(sol1, cold1)
    cur, Xk, Vk, seq = sol1, X1, V1, []
    for _ in range(steps):
        Xk = Xk + rng.uniform(-0.002, 0.002, X.shape)
        Vk = Vk - 1e-4 * flat_volume(a)
        c0 = time.process_time()
        cur = solve_interface(a, Xk, h, Vk, s, initial=cur)
        seq.append((time.process_time() - c0, cur.chord_steps, cur.newton_iterations))
    jac = None
    if jacobian:
        from elastocap.pillars.interface import force_jacobian

        c0 = time.process_time()
        force_jacobian(cur)
        jac = time.process_time() - c0
    return {"n": n, "pillars": a.n_pillars, "dofs": sol.dofs, "cold": (t, c), "warm": (t1, c1),
            "err": (ep, eF), "ref_dofs": ref.dofs, "warm_vs_cold": (wp, wF),
            "its": (sol.newton_iterations, sol1.newton_iterations, sol1.chord_steps),
            "backend": linear_backend(s), "seq": seq, "jac": jac}


def bench_scaling(sizes, repeat, steps=3):
    """Cost of a cold solve and of the dynamics' warm re-solves against the number of
    pillars: the state of :func:`state` on an n x n array (``default`` preset), then
    ``steps`` re-solves, each with every tip moved by up to 0.002 D (seeded) and the volume
    lowered by 1e-4 V_flat, warm-started from the previous solution (the mesh moves with the
    tips, chord steps with the previous solve's factor), as
    :class:`elastocap.pillars.dynamics` calls them.  The last warm state is also solved cold
    (a fresh mesh): the difference is the moved mesh's discretisation change."""
    s = PRESETS["default"]
    rows = []
    for n in sizes:
        a, X, h, V = state(n)
        Vf = flat_volume(a)
        t, c, sol = _best(lambda: solve_interface(a, X, h, V, s), repeat)
        rng = np.random.default_rng(0)
        warm_t, warm_c, its = [], [], []
        cur, Xk, Vk = sol, X, V
        for _ in range(steps):
            Xk = Xk + rng.uniform(-0.002, 0.002, X.shape)
            Vk = Vk - 1e-4 * Vf
            t0, c0 = time.perf_counter(), time.process_time()
            cur = solve_interface(a, Xk, h, Vk, s, initial=cur)
            warm_t.append(time.perf_counter() - t0)
            warm_c.append(time.process_time() - c0)
            its.append(f"{cur.newton_iterations} ({cur.chord_steps})")
        cold = solve_interface(a, Xk, h, Vk, s)
        dp, dF = errors(cur, cold)
        same = solve_interface(a, Xk, h, Vk, s, mesh=cur.mesh)
        sp_, sF = errors(cur, same)
        rows.append((n, a.n_pillars, sol.dofs, t, c, min(warm_t), min(warm_c),
                     float(np.median(warm_c)), its, dp, dF, sp_, sF))
    return rows


def scaling_table(rows, load, cmd):
    lines = ["Cost of the interface solve against the number of pillars (`default` preset, tip 0 "
             f"displaced {DISPLACEMENT} D, V/V_flat = {V_FRAC}): a cold solve (mesh, layer adaptation, "
             "Newton), and warm re-solves as the dynamics makes them (every tip moved by up to "
             "0.002 D, V lowered by 1e-4 V_flat, warm-started from the previous solution: the mesh "
             "moves with the tips and chord steps reuse the previous factorisation). The last four "
             "columns: the last warm solution against a cold solve of the same state on the same "
             "moved mesh (the solver tolerance) and on a fresh mesh (the discretisation changes "
             "with the mesh).", "",
             "| array | pillars | dofs | cold wall (s) | cold CPU (s) | warm wall (s, best) | "
             "warm CPU (s, best) | warm CPU (s, median) | Newton it. (chord steps), warm | same mesh: p | "
             "same mesh: forces | fresh mesh: p | fresh mesh: forces |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, N, dofs, t, c, wt, wc, wcm, its, dp, dF, sp_, sF in rows:
        lines.append(f"| {n}x{n} | {N} | {dofs} | {t:.2f} | {c:.2f} | {wt:.2f} | {wc:.2f} | "
                     f"{wcm:.2f} | {', '.join(str(i) for i in its)} | {sp_:.1e} | {sF:.1e} | "
                     f"{dp:.1e} | {dF:.1e} |")
    if len(rows) >= 2:
        fit = rows[1:] if len(rows) > 2 else rows  # the 2x2 is dominated by fixed costs
        N = np.log([r[1] for r in fit])
        kc = np.polyfit(N, np.log([r[4] for r in fit]), 1)[0]
        kw = np.polyfit(N, np.log([r[7] for r in fit]), 1)[0]
        skip = len(rows) > 2
        lines += ["", f"CPU time grows like N^{kc:.2f} (cold) and N^{kw:.2f} (warm, median) in the number "
                  f"of pillars N (least-squares slope on log-log{', without the 2x2' if skip else ''})."]
    lines += ["", f"Load average (1 min) {load[0]:.1f} on {load[1]} cores during the run "
              "(wall times are inflated by the load; CPU time is the robust number).", "",
              f"Measured by `{cmd}`."]
    return "\n".join(lines)


def table(ref, rows, large, load):
    lines = [f"2x2, tip 0 displaced {DISPLACEMENT} D at angle {ANGLE} rad, V/V_flat = {V_FRAC}; reference: "
             f"`reference` preset refined 1.5x ({ref.dofs} dofs, p = {ref.pressure:.7f}; its "
             f"distance to `reference`: see that row). Target: p and forces within {TARGET:g}. "
             "Cold solves (mesh, layer adaptation, Newton).", "",
             "| preset | dofs | wall (s) | CPU (s) | p rel. error | force rel. error | Newton it. |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]:.3f} | {r[4]:.2e} | {r[5]:.2e} | {r[6]} |")
    lines += ["", "Larger arrays, `default` preset, the same state (tip 0 displaced): **cold** solve, with its "
              "error against a cold `accurate` solve of the same array (1.5x finer); **warm**: one "
              "dynamics-like step (every tip moved by up to 0.002 D, V lowered by 1e-4 V_flat, "
              "warm-started: moved mesh, chord steps with the previous solve's factor, Newton with a "
              "fresh factor if they contract too slowly), with its distance to a cold solve of that "
              "state on the same moved mesh (the solver tolerance); **sequence**: "
              f"{len(large[0]['seq']) if large else 0} more such steps (the factor ageing), their median "
              "CPU time and their chord steps / Newton iterations"
              + ("; **Jacobian**: the tip-force Jacobian dF/dX, dF/dh at the last state "
                 "(`force_jacobian`: one factorisation, one solve per tip coordinate)"
                 if large and large[0]["jac"] is not None else "")
              + f". Linear solver: `{large[0]['backend'] if large else '?'}`.", "",
              "| array | dofs | cold wall (s) | cold CPU (s) | p error | force error | warm wall (s) | "
              "warm CPU (s) | warm vs cold: p | warm vs cold: forces | Newton it. cold, warm (chord steps) | "
              "sequence: CPU (s, median) | sequence: chord / Newton |"
              + (" Jacobian CPU (s) |" if large and large[0]["jac"] is not None else ""),
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
              + ("---|" if large and large[0]["jac"] is not None else "")]
    for r in large:
        seq = r["seq"]
        med = float(np.median([q[0] for q in seq])) if seq else float("nan")
        lines.append(f"| {r['n']}x{r['n']} | {r['dofs']} | {r['cold'][0]:.2f} | {r['cold'][1]:.2f} | "
                     f"{r['err'][0]:.2e} | {r['err'][1]:.2e} | {r['warm'][0]:.2f} | {r['warm'][1]:.2f} | "
                     f"{r['warm_vs_cold'][0]:.1e} | {r['warm_vs_cold'][1]:.1e} | {r['its'][0]}, {r['its'][1]} "
                     f"({r['its'][2]}) | {med:.2f} | {', '.join(f'{q[1]}/{q[2]}' for q in seq)} |"
                     + (f" {r['jac']:.1f} |" if r["jac"] is not None else ""))
    lines += ["", f"Load average (1 min) {load[0]:.1f} on {load[1]} cores during the run; best of the "
              "repeats (CPU time counts both threads of CHOLMOD's BLAS).", ""]
    return "\n".join(lines)


def existence_levels(a, X, h, levels, describe=None):
    """:func:`existence_limit` of the tips ``X`` (heights ``h``) of ``a`` on the default preset
    refined by each factor in ``levels``: rows ``(f, lower, upper, CPU s)``, each level printed
    as it is done (``describe(r)``: extra text for the line)."""
    from elastocap.pillars.interface import existence_limit

    rows = []
    for f in levels:
        s = PRESETS["default"] if f == 1 else PRESETS["default"].refined(f)
        c0 = time.process_time()
        r = existence_limit(a, X, h, s)
        rows.append((f, r["lower"], r["upper"], time.process_time() - c0))
        extra = f" {describe(r)}" if describe else ""
        print(f"f = {f:g}: lower {r['lower']['volume_fraction']:.7f} upper "
              f"{r['upper']['volume_fraction']:.7f}{extra} ({rows[-1][3]:.0f} s CPU)", flush=True)
    return rows


def existence_study(levels, arrangement):
    """The existence limits of a 2x2 block (vertical, or tip 0 displaced as above) on the
    default preset refined by each factor in ``levels``: the physical limit (the root of the
    angle gap pi/2 - phi_max on one fixed mesh per level, :func:`existence_limit`), its fit
    error, the last admissible volume, the fixed mesh's dofs and the CPU time; then the limit
    at zero mesh size (:func:`richardson`)."""
    a, X, h, _ = state(2)
    if arrangement == "vertical":
        X = np.zeros_like(X)
    rows = existence_levels(a, X, h, levels)
    lines = [f"Existence range of the pinned surface, 2x2 block, {arrangement} tips "
             f"({'tip 0 displaced %g D at angle %g rad' % (DISPLACEMENT, ANGLE) if arrangement != 'vertical' else 'all at their bases'}), "
             "`default` preset refined by f (bulk size / f, ring segments x f, ring growth 1 + (q-1)/f, first ring / f). "
             "Limit: the volume where the largest contact-line angle reaches 90 deg, the simple root of the "
             "angle gap g = pi/2 - phi_max: V(g) fitted (cubic) through the states with g <= 0.2 solved on one "
             "fixed mesh per level whose tip layers resolve sin phi up to 0.9999 (lattice-symmetric for vertical "
             "tips, that mesh moved with the tips for displaced ones); its error: cubic vs quadratic fit.", "",
             "| f | dofs (fixed mesh) | lower V/V_flat | its error | last solved | tip | upper V/V_flat | its error | CPU (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for f, lo, hi, c in rows:
        lines.append(f"| {f:g} | {lo['fit']['dofs']} | {lo['volume_fraction']:.6f} | {lo['extrapolation_error']:.1e} | "
                     f"{lo['last_admissible']:.6f} | {lo['tip']} | {hi['volume_fraction']:.6f} | "
                     f"{hi['extrapolation_error']:.1e} | {c:.0f} |")
    if len(rows) > 1:
        d = abs(rows[-1][1]["volume_fraction"] - rows[-2][1]["volume_fraction"])
        lines += ["", f"Change of the lower limit between the two finest levels: {d:.1e}."]
    for side in ("lower", "upper"):
        k = 1 if side == "lower" else 2
        ext = richardson([r[0] for r in rows], [r[k]["volume_fraction"] for r in rows],
                         fit_error=rows[-1][k]["extrapolation_error"])
        if ext is not None:
            lines += ["", f"{side.capitalize()} limit {limit_label(ext)}: "
                      f"**{ext['value']:.6f} +- {ext['error']:.1e}** ({ext['how']})."]
    return "\n".join(lines) + "\n"


#: tips in near-contact (issue 13, the 6x6 run's failure): the four tips of a 2x2 drawn towards
#: the block centre, 8-15 % of a diameter apart, not symmetric; heights near the elastica's
CLUSTER_X = np.array([[0.4175, 0.4105], [-0.4125, 0.4175], [0.4095, -0.4150], [-0.4175, -0.4120]])
CLUSTER_H = np.array([2.1547, 2.1550, 2.1545, 2.1549])
CLUSTER_VOLUMES = (0.93, 0.89, 0.87, 0.86)


def dynamics_mesh_settings():
    """The fast preset's dynamics mesh: ``PRESETS['fast']`` with the bulk size of
    ``solver.pillar_dyn_mesh_size`` in conf/solver/fast.yaml (0.3 D)."""
    from dataclasses import replace

    return replace(PRESETS["fast"], mesh_size=0.3)


def branch_end(a, X, h, s, start=0.9, dv=0.005, tol=1e-4):
    """Where the solver's own branch ends: continuation in V/V_flat downwards from ``start``,
    each state warm-started from the previous one on the mesh the solver builds (layers adapted
    to the state, as the dynamics solves), the step halved on failure down to ``tol``.  Returns
    the last volume solved and its largest contact sine."""
    from elastocap.errors import ConvergenceError, NoPinnedSurfaceError

    Vf = flat_volume(a)
    sol = None
    for v in (1.0, 0.95, start):
        sol = solve_interface(a, X, h, v * Vf, s, initial=sol)
    v = start
    while dv > tol:
        try:
            sol, v = solve_interface(a, X, h, (v - dv) * Vf, s, initial=sol), v - dv
        except (NoPinnedSurfaceError, ConvergenceError):
            dv *= 0.5
    return v, float(sol.contact_sine)


def bench_clustered(repeat, ref_factor=2.5):
    """The tips of :data:`CLUSTER_X` on the dynamics mesh, on ``default`` and on ``default``
    refined by ``ref_factor`` (the reference): p, forces and the largest contact sine along the
    branch (:data:`CLUSTER_VOLUMES`, warm-started in turn), the dofs, the CPU time of one warm
    solve as the dynamics makes it (every tip moved by up to 2e-4 D, V lowered by 1e-4 V_flat),
    where the solver's branch ends (:func:`branch_end`) and the existence limit on the same
    settings and on the reference's family refined 2x (:func:`existence_limit`)."""
    from elastocap.pillars.interface import existence_limit

    a = PillarArray(2, 2)
    X, h, Vf = CLUSTER_X, CLUSTER_H, flat_volume(a)

    def chain(s):
        sol, out = None, []
        for v in (1.0,) + CLUSTER_VOLUMES:
            sol = solve_interface(a, X, h, v * Vf, s, initial=sol, check_limits=False)
            out.append(sol)
        return out[1:]

    ref = chain(PRESETS["default"].refined(ref_factor))
    rows = []
    rng = np.random.default_rng(0)
    for name, s in (("dynamics (fast, 0.3 D)", dynamics_mesh_settings()), ("default", PRESETS["default"])):
        sols = chain(s)
        errs = [(abs(q.pressure / r.pressure - 1.0), float(np.abs(q.forces - r.forces).max() / np.abs(r.forces).max()),
                 q.contact_sine - r.contact_sine) for q, r in zip(sols, ref)]
        X1 = X + rng.uniform(-2e-4, 2e-4, X.shape)  # within the mesh-following move (FOLLOW_FRACTION)
        v1 = (CLUSTER_VOLUMES[-1] - 1e-4) * Vf
        _, c, warm = _best(lambda: solve_interface(a, X1, h, v1, s, initial=sols[-1]), repeat)
        end = branch_end(a, X, h, s)
        lim = existence_limit(a, X, h, s, sides=("lower",))["lower"]
        rows.append((name, [q.dofs for q in sols], errs, c, warm.dofs, end, lim))
    lim_ref = existence_limit(a, X, h, PRESETS["default"].refined(2.0), sides=("lower",))["lower"]
    return ref, rows, lim_ref


def clustered_table(ref, rows, lim_ref, cmd) -> str:
    vols = ", ".join(f"{v:g}" for v in CLUSTER_VOLUMES)
    lines = ["Tips in near-contact: a 2x2 whose four tips are drawn towards the block centre, "
             f"{', '.join('(%+.4f, %+.4f)' % tuple(x) for x in CLUSTER_X)} D (8-15 % of a diameter apart, "
             f"not symmetric). Errors against `default` refined 2.5x ({ref[-1].dofs} dofs at the last volume) "
             f"along the branch V/V_flat = {vols} (warm-started in turn); the ring layer of each tip is graded "
             "by the room along each ray and tips in near-contact get the segments their gap needs "
             "(`elastocap.pillars.mesh.layer_caps`, `tip_ring_segments`). Warm solve: every tip moved by up to "
             "2e-4 D (the mesh moves with the tips) and V lowered by 1e-4 V_flat from the last state, as the dynamics steps. Branch end: the "
             "last V/V_flat the solver reaches (steps halved down to 1e-4); existence limit: the root of the "
             "angle gap on the same settings (errata I4).", "",
             "| mesh | dofs | p rel. error | force rel. error | sin phi_max - reference | warm solve CPU (s) | "
             "branch end (sin phi_max there) | existence limit (same settings) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, dofs, errs, c, wdofs, end, lim in rows:
        lines.append(f"| {name} | {', '.join(str(d) for d in dofs)} | {', '.join(f'{e[0]:.1e}' for e in errs)} | "
                     f"{', '.join(f'{e[1]:.1e}' for e in errs)} | {', '.join(f'{e[2]:+.4f}' for e in errs)} | "
                     f"{c:.3f} ({wdofs} dofs) | {end[0]:.5f} ({end[1]:.5f}) | {lim['volume_fraction']:.5f} "
                     f"+- {lim['extrapolation_error']:.1e} |")
    lines += ["", f"Existence limit at these tips on `default` refined 2x: {lim_ref['volume_fraction']:.5f} +- "
              f"{lim_ref['extrapolation_error']:.1e} (fit error). The branch end lies above its own mesh's limit "
              "by the reach of the solver (it stops at sin phi = "
              "`max_contact_sine` or where Newton fails near the fold); the dynamics' existence check accepts "
              "that within `depin_margin`.", "",
              f"Load average (1 min) {os.getloadavg()[0]:.1f}. Measured by `{cmd}`."]
    return "\n".join(lines) + "\n"


#: moves of the dynamics-like warm solves: within the solver's mesh following (the mesh moved
#: with the tips, FOLLOW_FRACTION of the rigid zone) and beyond it (a new mesh, the warm start
#: interpolated), as the dynamics' stages move the tips in mid-collapse (0.2 D/tau_m, dt 0.1)
DYN_MOVES = {"moved mesh": 0.003, "new mesh": 0.02}
DYN_JSON = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "interface_dynamics_warm.json")


def bench_dynamics_warm(n, repeat, seed=0):
    """The dynamics' interface solves on an n x n array on the dynamics mesh
    (:func:`dynamics_mesh_settings`): tips displaced at random by up to 0.02 D (seeded), V/V_flat
    0.95.  **cold**: a solve from nothing (mesh, layer adaptation, Newton; best of ``repeat``);
    then from that state, for each move of :data:`DYN_MOVES`, every tip moved at random by up to
    that much and V lowered by 1e-4 V_flat, warm-started from the previous solution with
    ``mesh=None`` as :class:`elastocap.pillars.dynamics.TipDynamics` calls it (three such solves
    in a row, each from the last; their CPU median and Newton iterations / chord steps), with the
    last one's distance (p, forces) to a cold solve on its own mesh (the solver's tolerance: the
    warm start must not change the answer).  A warm solve that fails is recorded with its error."""
    from elastocap.errors import ConvergenceError, NoPinnedSurfaceError

    a = PillarArray(n, n)
    s = dynamics_mesh_settings()
    rng = np.random.default_rng(seed)
    X = rng.uniform(-0.02, 0.02, (a.n_pillars, 2))
    h = np.full(a.n_pillars, a.pillar_length)
    Vf = flat_volume(a)
    t, c, sol = _best(lambda: solve_interface(a, X, h, V_FRAC * Vf, s), repeat)
    out = {"n": n, "dofs": sol.dofs, "cold": [t, c], "cold_newton": sol.newton_iterations, "warm": {}}
    for name, move in DYN_MOVES.items():
        cur, Vk, cpu, wall, its, err = sol, V_FRAC * Vf, [], [], [], None
        for k in range(3):
            Xk = cur.tip_positions + rng.uniform(-move, move, X.shape)
            Vk = Vk - 1e-4 * Vf
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                cur = solve_interface(a, Xk, h, Vk, s, initial=cur)
            except (NoPinnedSurfaceError, ConvergenceError) as exc:
                err = f"{type(exc).__name__}: {str(exc)[:120]}"
                cpu.append(time.process_time() - c0)
                wall.append(time.perf_counter() - t0)
                break
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - t0)
            its.append(f"{cur.newton_iterations}/{cur.chord_steps}")
        row = {"cpu": cpu, "wall": wall, "its": its, "error": err, "dofs": cur.dofs}
        if err is None:
            ref = solve_interface(a, cur.tip_positions, h, Vk, s, mesh=cur.mesh)
            row["vs_cold"] = list(errors(cur, ref))
        out["warm"][name] = row
    return out


def _plain(o):
    """numpy scalars for json."""
    return o.item() if hasattr(o, "item") else str(o)


def dynamics_warm_table(runs, cmd) -> str:
    """Table of :func:`bench_dynamics_warm` results, one row per (tree label, array)."""
    lines = ["The dynamics' interface solves on the fast dynamics mesh (`PRESETS['fast']`, bulk 0.3 D), tips "
             f"displaced at random by up to 0.02 D (seeded), V/V_flat = {V_FRAC}: a **cold** solve, then three "
             "warm solves in a row (every tip moved at random by up to the move, V lowered by 1e-4 V_flat, "
             "`solve_interface(..., initial=previous)` as `TipDynamics` calls it) with the tips moved within "
             f"the solver's mesh following ({DYN_MOVES['moved mesh']} D: the mesh moved with the tips, the old "
             f"factor reused) and beyond it ({DYN_MOVES['new mesh']} D: a new mesh, the warm start interpolated onto it). "
             "CPU: `time.process_time` of the solve (median of the three warm ones); Newton it. / chord steps of each; "
             "warm vs cold: the last warm solution against a cold solve on its own mesh (p, forces; relative).", "",
             "| tree | array | dofs | load | cold CPU (s) | cold wall (s) | move | warm CPU (s, median) | warm wall (s, median) | "
             "Newton it. / chord steps | warm vs cold: p | warm vs cold: forces |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        for name, w in r["warm"].items():
            if w["error"] is not None:
                res = f"**failed** after {w['cpu'][-1]:.2f} s CPU ({w['error']})"
                lines.append(f"| {r['label']} | {r['n']}x{r['n']} | {r['dofs']} | {r['load']:.1f} | {r['cold'][1]:.2f} | "
                             f"{r['cold'][0]:.2f} | {name} ({DYN_MOVES[name]} D) | {res} | - | "
                             f"{', '.join(w['its']) or '-'} | - | - |")
                continue
            lines.append(f"| {r['label']} | {r['n']}x{r['n']} | {r['dofs']} | {r['load']:.1f} | {r['cold'][1]:.2f} | "
                         f"{r['cold'][0]:.2f} | {name} ({DYN_MOVES[name]} D) | {np.median(w['cpu']):.2f} | "
                         f"{np.median(w['wall']):.2f} | {', '.join(w['its'])} | {w['vs_cold'][0]:.1e} | "
                         f"{w['vs_cold'][1]:.1e} |")
    lines += ["", "Load: the 1-min load average after the array's run, on 2 cores (wall times are inflated by it; "
              "CPU time is the robust number).", "", f"Measured by `{cmd}` (each tree's rows by "
              "`--dynamics-warm SIZES --label LABEL` with `PYTHONPATH` at that tree, appended to "
              "benchmarks/results/interface_dynamics_warm.json; the table is every label's latest rows)."]
    return "\n".join(lines) + "\n"


def bench_dynamics_run(n, t_end, wall_limit=900.0):
    """The dynamics itself: :class:`elastocap.pillars.dynamics.TipDynamics` on an n x n array with the
    fast preset's knobs (dynamics mesh 0.3 D, ``pillar_dyn_atol`` 3e-3, hard contact), along the
    scenes' evaporation path (V/V_flat 0.97 -> 0.90 at 0.001875 per tau_m; boundary rows leaning in
    by 0.01 D, interior tips random within 0.005 D, seed 0) up to ``t_end`` (tau_m): CPU and wall
    time, steps, evaluations, retried warm solves and the final tips (their difference between
    trees is the change of trajectory)."""
    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, initial_tips, integrate
    from elastocap.pillars.elastica import ElasticaTable

    B = 0.08925  # EI/(L^2 sigma D) of the paper's pillars (pipeline/params.py)
    a = PillarArray(n, n)
    X0 = initial_tips(a, 0.01, 0.005, np.random.default_rng(0), perturb_boundary=n <= 2)
    st = DynamicsSettings(atol=3e-3, steady_speed=1e-3, t_max=float(t_end), contact="constraint",
                          wall_limit=wall_limit)
    m = TipDynamics(a, B, 3 * B / a.pillar_length, dynamics_mesh_settings(), st,
                    VolumePath(0.97, 0.90, 0.001875), table=ElasticaTable(n=500))
    c0, w0 = time.process_time(), time.perf_counter()
    r = integrate(m, X0)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    ist = r.interface_stats
    return {"n": n, "t_end": float(r.t[-1]), "stop": r.stop_reason, "steps": len(r.t) - 1,
            "evals": int(r.evaluations), "retries": int(ist.get("retries", 0)),
            "solves": int(ist.get("solves", 0) + ist.get("retry_solves", 0) + ist.get("transport_solves", 0)),
            "cpu": cpu, "wall": wall, "X": np.asarray(r.X[-1]).tolist(), "load": os.getloadavg()[0]}


def dynamics_run_table(runs, cmd) -> str:
    lines = ["The dynamics (`TipDynamics`, fast preset knobs: dynamics mesh 0.3 D, atol 3e-3 D, hard contact) along "
             "the scenes' evaporation path to the same time, on each tree; final tips against the `before` tree's.", "",
             "| tree | array | t_end (tau_m) | stop | accepted steps | evaluations | interface solves | retried warm solves | "
             "CPU (s) | wall (s) | load | final tips vs before (D, max) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    before = {r["n"]: r for r in runs if r["label"] == "before"}
    for r in runs:
        b = before.get(r["n"])
        d = (f"{np.abs(np.asarray(r['X']) - np.asarray(b['X'])).max():.1e}"
             if b is not None and r is not b and abs(b["t_end"] - r["t_end"]) < 1e-9 else "-")
        lines.append(f"| {r['label']} | {r['n']}x{r['n']} | {r['t_end']:.2f} | {r['stop']} | {r['steps']} | {r['evals']} | "
                     f"{r['solves']} | {r['retries']} | {r['cpu']:.1f} | {r['wall']:.1f} | {r['load']:.1f} | {d} |")
    lines += ["", "Each row: `python benchmarks/bench_interface.py --dynamics-run N --t-end T_END --label TREE` with "
              "`PYTHONPATH` at that tree (N and T_END of the row; stored in benchmarks/results/interface_dynamics_run.json); "
              f"the table: `{cmd}`. CPU is the whole run's (`time.process_time`: interface, elastica, integrator)."]
    return "\n".join(lines) + "\n"


# (names built from the folder: a worktree path may itself contain "warm")
SCENE_JSON = os.path.join(os.path.dirname(DYN_JSON), "interface_dynamics_scene.json")
CORNER_JSON = os.path.join(os.path.dirname(DYN_JSON), "interface_dynamics_corner.json")
RUN_JSON = os.path.join(os.path.dirname(DYN_JSON), "interface_dynamics_run.json")
SCENE_OVERRIDES = ["+exp=pillars", "solver=fast", "exp.contact=constraint", "solver.pillar_dyn_method=ros2",
                   "figures=false"]


def scene_solve_log(model):
    """Wrap the interface solve of ``model``'s dynamics (``elastocap.pillars.dynamics.solve_interface``,
    the name the module calls) so that every call is logged: where it came from (the dynamics'
    own solve, its transport, its retries, the finite-difference Jacobian), the largest tip move
    from its warm start, success, CPU, Newton iterations / chord steps and, for a failure,
    whether its verdict was conclusive (``interface_newton._verdict``).  Returns the log (a list
    of dicts, filled as the run goes) and a function that undoes the wrap."""
    import inspect

    import elastocap.pillars.dynamics as dyn
    from elastocap.errors import ConvergenceError, NoPinnedSurfaceError

    orig, log = dyn.solve_interface, []

    def logged(array, X, h, V, settings, initial=None, mesh=None, check_limits=True, layer_sine=None):
        names = [f.function for f in inspect.stack(0)[1:6]]
        rec = {"where": "jacobian" if "fd_jacobian" in names else names[0],
               "move": float(np.max(np.linalg.norm(np.asarray(X) - initial.tip_positions, axis=1)))
               if initial is not None else None}
        c0 = time.process_time()
        try:
            sol = orig(array, X, h, V, settings, initial=initial, mesh=mesh, check_limits=check_limits,
                       layer_sine=layer_sine)
        except (NoPinnedSurfaceError, ConvergenceError) as e:
            rec.update(ok=False, cpu=time.process_time() - c0, conclusive=bool(getattr(e, "conclusive", False)),
                       err=str(e)[:160])
            log.append(rec)
            raise
        rec.update(ok=True, cpu=time.process_time() - c0, its=int(sol.newton_iterations),
                   chord=int(sol.chord_steps), sine=float(sol.contact_sine))
        log.append(rec)
        return sol

    dyn.solve_interface = logged

    def undo():
        dyn.solve_interface = orig
    return log, undo


def scene_row(n, log, r, stats, cpu, wall, cluster_X=None):
    """One row of the scene run table from :func:`scene_solve_log`'s log and the run's result."""
    from elastocap.pillars.clusters import cluster_ids
    from elastocap.pillars.mesh import PillarArray as _PA

    ids = cluster_ids(_PA(n, n), np.asarray(r["X"][-1] if cluster_X is None else cluster_X))
    sizes = np.bincount(np.unique(ids[ids >= 0], return_counts=True)[1]) if np.any(ids >= 0) else np.zeros(1, int)
    counts = {1: int(np.count_nonzero(ids < 0))}
    counts.update({int(k): int(c) for k, c in enumerate(sizes) if k >= 2 and c})
    ok = [q for q in log if q["ok"]]
    bad = [q for q in log if not q["ok"]]
    steps = len(r["t"]) - 1
    # a rejected evaluation: a maximal run of consecutive failed solves (the warm solve, its
    # transport, the retries) -- its CPU is what one trial state without a solve costs
    chains, cur = [], None
    for q in log:
        if not q["ok"]:
            cur = (cur or 0.0) + q["cpu"]
        elif cur is not None:
            chains.append(cur)
            cur = None
    if cur is not None:
        chains.append(cur)
    return {"n": n, "t_end": float(r["t"][-1]), "V_end": float(r["V"][-1]), "stop": str(r["stop"]),
            "steps": steps, "solves": len(log), "failed": len(bad),
            "failed_conclusive": (sum(bool(q["conclusive"]) for q in bad)
                                  if all("conclusive" in q for q in bad) else None),
            "rejected_evals": len(chains), "cpu_per_rejected_median": float(np.median(chains)) if chains else 0.0,
            "cpu_per_rejected": [round(float(c), 1) for c in chains],
            "retries": int(stats.get("retries", 0)), "not_retried": int(stats.get("conclusive_failures", 0)),
            "rescued": int(sum(int(stats.get(k, 0)) for k in ("rescued_continuation", "rescued_cold",
                                                               "rescued_steep_layers"))),
            "its_ok_max": int(max([q.get("its", 0) for q in ok] or [0])),
            "move_failed_max": float(max([q["move"] for q in bad if q.get("move") is not None] or [float("nan")])),
            "cpu": float(cpu), "wall": float(wall), "cpu_per_step": float(cpu) / max(steps, 1),
            "cpu_ok_median": float(np.median([q["cpu"] for q in ok])) if ok else float("nan"),
            "cpu_ok_sum": float(sum(q["cpu"] for q in ok)), "cpu_failed_sum": float(sum(q["cpu"] for q in bad)),
            "clusters": counts, "load": os.getloadavg()[0],
            # the last accepted state (the start of --corner-check)
            "X_last": np.asarray(r["X"][-1]).tolist(), "h_last": np.asarray(r["h"][-1]).tolist()}


def bench_dynamics_scene(n, t_end, wall_limit):
    """The scene ``+exp=pillars`` (14x14: the issue's command, SCENE_OVERRIDES) on an n x n array,
    its model built by the scene's own ``build_model`` (nothing archived), integrated to ``t_end``
    (tau_m) or ``wall_limit`` (s) with every interface solve logged (:func:`scene_solve_log`)."""
    from dataclasses import replace
    from pathlib import Path
    import tempfile

    from elastocap.pillars.dynamics import _interface_stats, integrate
    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import build_model

    ov = SCENE_OVERRIDES + ([] if n == 14 else [f"exp.nx={n}", f"exp.ny={n}"])
    with tempfile.TemporaryDirectory() as tmp:
        b = build_model(prepare(compose(ov), Path(tmp)).ctx)
    model = b["model"]
    model.settings = replace(model.settings, t_max=float(t_end), wall_limit=float(wall_limit))
    log, undo = scene_solve_log(model)
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        res = integrate(model, b["X0"])
    finally:
        undo()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    r = {"t": res.t, "X": res.X, "h": res.h, "V": res.V, "stop": res.stop_reason}
    row = scene_row(n, log, r, _interface_stats(model), cpu, wall)
    row["message"] = str(res.message)[:300]
    return row


def dynamics_scene_table(runs, cmd) -> str:
    lines = ["The scene `+exp=pillars` itself (`" + " ".join(SCENE_OVERRIDES[1:-1]) + "`; its model from the scene's "
             "`build_model`), integrated with every interface solve logged: the dynamics' own solves, its transports, the "
             "finite-difference Jacobian's and the retries. Failed: solves that raised (no pinned surface / no "
             "convergence); conclusive: of those, the verdicts of a converged surface vertical at a tip already on its "
             "steepest layers (`interface_newton._verdict`); not retried: failed warm solves the dynamics did not retry "
             "for that reason. CPU: `time.process_time` (the run's, and summed over the solves).", "",
             "| tree | array | t_end (tau_m) | V/V_flat | stop | accepted steps | solves | Newton steps of a converged "
             "solve (max) | failed (conclusive) | largest tip move of a failed solve from its start (D) | retried | "
             "rescued by a retry | not retried | CPU (s) | CPU per step (s) | CPU per converged solve, median (s) | "
             "CPU in failed solves (s) | rejected evaluations | CPU per rejected evaluation, median (s) | "
             "clusters {size: count} | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        cl = "{" + ", ".join(f"{k}: {v}" for k, v in sorted(r["clusters"].items(), key=lambda kv: int(kv[0]))) + "}"
        lines.append(f"| {r['label']} | {r['n']}x{r['n']} | {r['t_end']:.2f} | {r['V_end']:.4f} | {r['stop']} | "
                     f"{r['steps']} | {r['solves']} | {r['its_ok_max']} | {r['failed']} "
                     f"({'-' if r['failed_conclusive'] is None else r['failed_conclusive']}) | "
                     f"{r['move_failed_max']:.2f} | {r['retries']} | {r['rescued']} | "
                     f"{r['not_retried']} | {r['cpu']:.0f} | {r['cpu_per_step']:.1f} | {r['cpu_ok_median']:.2f} | "
                     f"{r['cpu_failed_sum']:.0f} | {r['rejected_evals']} | {r['cpu_per_rejected_median']:.1f} | {cl} | "
                     f"{r['load']:.1f} |")
    lines += [""] + [f"- {r['label']}: {r['message']} CPU of each rejected evaluation in turn (s): "
                     f"{', '.join(str(c) for c in r['cpu_per_rejected'])}." for r in runs if r.get("message")]
    lines += ["", "Each row: `python benchmarks/bench_interface.py --dynamics-scene 14 --t-end T --wall W --label TREE` "
              "with `PYTHONPATH` at that tree (stored in benchmarks/results/interface_dynamics_scene.json); the table: "
              f"`{cmd}`. The machine is shared (load: 1-min average at the end); CPU time is the robust number."]
    return "\n".join(lines) + "\n"


def corner_check(row, tips=4):
    """The last accepted state of a scene run (``row`` of :func:`bench_dynamics_scene`) solved cold
    on the dynamics mesh (its steepest tip's layer on the steep design, as the dynamics has it)
    and on two refinements of it -- the same bulk with the ``default`` preset's tip layers, and
    every length refined 1.5x -- with p, the steepest tip's contact sine and the forces of the
    ``tips`` steepest tips against the finest; then the existence limit at these tips
    (:func:`existence_limit` on the dynamics' settings, as the dynamics' check calls it)."""
    from dataclasses import replace

    from elastocap.pillars.interface import existence_limit

    n = row["n"]
    a = PillarArray(n, n)
    X, h, v = np.asarray(row["X_last"]), np.asarray(row["h_last"]), float(row["V_end"])
    base = dynamics_mesh_settings()
    meshes = {"dynamics (fast, 0.3 D)": base,
              "0.3 D, default tip layers": replace(base, ring_segments=16, layer_growth=1.6, layer_first=0.4,
                                                   min_angle=30.0),
              "dynamics refined 1.5x": base.refined(1.5)}
    first = solve_interface(a, X, h, v * flat_volume(a), base)  # which tips are steep
    steep = np.argsort(-first.tip_contact_sine)[:tips]
    sols = {}
    for name, st in meshes.items():
        c0 = time.process_time()
        design = np.where(np.isin(np.arange(a.n_pillars), steep), st.max_contact_sine, st.layer_sine)
        sols[name] = (solve_interface(a, X, h, v * flat_volume(a), st, layer_sine=design), time.process_time() - c0)
    ref = sols["dynamics refined 1.5x"][0]
    rows = []
    for name, (sol, cpu) in sols.items():
        rows.append({"mesh": name, "dofs": int(sol.dofs), "p": float(sol.pressure),
                     "p_rel": abs(sol.pressure - ref.pressure) / abs(ref.pressure),
                     "tip": int(np.argmax(sol.tip_contact_sine)), "sine": float(np.max(sol.tip_contact_sine)),
                     "F_rel": float(np.max(np.abs(sol.forces[steep] - ref.forces[steep])) / np.max(np.abs(ref.forces[steep]))),
                     "cpu": cpu})
    c0 = time.process_time()
    res = existence_limit(a, X, h, replace(base, max_step_halvings=1), step=0.01)["lower"]
    ext = {"limit": float(res["volume_fraction"]), "error": float(res.get("extrapolation_error", np.nan)),
           "last": float(res["last_admissible"]), "reason": str(res["reason"]), "tip": res.get("tip"),
           "cpu": time.process_time() - c0}
    return {"label": row["label"], "n": n, "t": row["t_end"], "V": v, "steep": [int(k) for k in steep],
            "rows": rows, "existence": ext, "load": os.getloadavg()[0]}


def corner_table(chk, cmd) -> str:
    e = chk["existence"]
    lines = [f"The last accepted state of the `{chk['label']}` scene run above ({chk['n']}x{chk['n']}, t = {chk['t']:.3f} "
             f"tau_m, V/V_flat = {chk['V']:.5f}) solved cold on the dynamics mesh and on two refinements of it (the "
             f"{len(chk['steep'])} steepest tips, {', '.join(map(str, chk['steep']))}, on the steep layer design as in "
             "the dynamics); errors against the finest (p; the forces of those tips, relative to the largest):", "",
             "| mesh | dofs | p | p rel. error | steepest tip | its contact sine | force rel. error | CPU (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in chk["rows"]:
        lines.append(f"| {r['mesh']} | {r['dofs']} | {r['p']:.6f} | {r['p_rel']:.1e} | {r['tip']} | {r['sine']:.5f} | "
                     f"{r['F_rel']:.1e} | {r['cpu']:.1f} |")
    lines += ["", f"Existence limit at these tips (the dynamics' check: continuation from V_flat on the dynamics "
              f"mesh, extrapolated to a vertical contact line): V/V_flat = {e['limit']:.5f} +- {e['error']:.1e} "
              f"({e['reason']}, tip {e['tip']}); the solver's last admissible state {e['last']:.5f} "
              f"({e['cpu']:.0f} s CPU).", "",
              f"Load average (1 min) {chk['load']:.1f}. Measured by `{cmd}`."]
    return "\n".join(lines) + "\n"


def _order(h, v):
    """Observed order from three levels (mesh sizes ``h``, values ``v``, monotone), or None."""
    from scipy.optimize import brentq

    if np.sign(v[2] - v[1]) != np.sign(v[1] - v[0]) or v[2] == v[1]:
        return None
    ratio = (v[0] - v[1]) / (v[1] - v[2])

    def g(q):
        return (h[0] ** q - h[1] ** q) / (h[1] ** q - h[2] ** q) - ratio

    try:
        return float(brentq(g, 0.05, 12.0))
    except ValueError:
        return None


def limit_label(ext) -> str:
    """How a value of :func:`richardson` was obtained, for the line that quotes it: an
    extrapolation only where the observed orders agreed, else the finest level itself."""
    return "extrapolated to zero mesh size" if ext["how"].startswith("Richardson") else "at the finest level"


def richardson(levels, values, fit_error=0.0):
    """Limit of ``values`` at zero mesh size from refinement factors ``levels`` (mesh size
    ~ 1/f).  Three or more levels: the observed order ``q`` from the three finest (solved
    from the ratio of the successive differences; with four or more levels also from the
    three before, as a check of the asymptotic range), the limit ``v_n + (v_n - v_{n-1}) /
    ((f_n/f_{n-1})^q - 1)`` and as its error the distance to the finest value plus the
    change of that extrapolation when ``q`` is replaced by the nominal 2 plus the finest
    level's own ``fit_error``; with monotone convergence only.  Otherwise (two levels, or
    non-monotone differences) ``None`` if fewer than two levels, else the finest value with
    the last change as its error."""
    f = np.asarray(levels, dtype=float)
    v = np.asarray(values, dtype=float)
    fe = float(fit_error) if np.isfinite(fit_error) else 0.0
    if len(f) < 2:
        return None
    h = 1.0 / f
    q = _order(h[-3:], v[-3:]) if len(f) >= 3 else None
    if q is None:
        # no order (two levels, or the last three not monotone): the finest level, with the
        # largest distance of the (up to) two levels before it as the error
        spread = float(np.max(np.abs(v[-3:-1] - v[-1])))
        why = "two levels only" if len(f) < 3 else (
            f"the levels f = {', '.join(f'{x:g}' for x in f[-3:])} do not converge monotonically, no order")
        return {"value": float(v[-1]), "error": spread + fe, "order": float("nan"),
                "how": f"finest level ({why}); error: the largest distance of the two levels before it "
                       "from it + its fit error"}
    q_prev = _order(h[-4:-1], v[-4:-1]) if len(f) >= 4 else None

    def extrap(qq):
        return v[-1] + (v[-1] - v[-2]) / ((h[-2] / h[-1]) ** qq - 1.0)

    val = float(extrap(q))
    err = float(abs(val - v[-1]) + abs(val - extrap(2.0)) + fe)
    check = (f"; from f = {', '.join(f'{x:g}' for x in f[-4:-1])}: {q_prev:.2f}"
             if q_prev is not None else ("; the three coarser levels are not monotone"
                                         if len(f) >= 4 else ""))
    return {"value": val, "error": err, "order": float(q), "order_previous": q_prev,
            "how": f"Richardson from f = {', '.join(f'{x:g}' for x in f[-3:])}, observed order {q:.2f}"
                   f"{check}; error: distance to the finest level + change with order 2 + the finest "
                   "level's fit error"}


def _load_rows(path) -> list:
    """The stored result rows of ``path`` (a JSON list; empty if the file does not exist)."""
    import json

    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return json.load(fh)


def _store_row(path, runs, r) -> list:
    """``runs`` with the row of ``r``'s label and ``n`` replaced by ``r``, written to ``path``."""
    import json

    runs = [q for q in runs if not (q["label"] == r["label"] and q["n"] == r["n"])] + [r]
    with open(path, "w") as fh:
        json.dump(runs, fh, indent=1, default=_plain)
    return runs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--existence", default=None, choices=("vertical", "displaced"),
                    help="only the existence-limit refinement study of this 2x2 arrangement")
    ap.add_argument("--levels", default="1,1.5", help="refinement factors of --existence")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--large", default="8,14", help="sizes n of the n x n arrays of the main table")
    ap.add_argument("--jacobian", action="store_true",
                    help="also time the tip-force Jacobian (force_jacobian) on the large arrays")
    ap.add_argument("--readme", default=None, help="splice the table into this markdown file's "
                    "'bench_interface' generated block")
    ap.add_argument("--scaling", default=None,
                    help="only the cost-vs-pillars study on these array sizes, e.g. 2,4,8,14 "
                    "(block 'bench_interface_scaling')")
    ap.add_argument("--clustered", action="store_true",
                    help="only the tips-in-near-contact study (block 'bench_interface_clustered')")
    ap.add_argument("--dynamics-warm", default=None,
                    help="only the dynamics' cold and warm solves on these n x n arrays, e.g. 6,14 "
                    "(block 'bench_interface_dynamics')")
    ap.add_argument("--dynamics-run", default=None, help="only the dynamics on an n x n array to --t-end "
                    "(block 'bench_interface_dynamics_run')")
    ap.add_argument("--dynamics-scene", default=None, help="only the scene +exp=pillars (n x n) with every "
                    "interface solve logged, to --t-end or --wall (block 'bench_interface_dynamics_scene')")
    ap.add_argument("--corner-check", default=None, help="only: the last accepted state of the --dynamics-scene "
                    "row of this label on refined meshes, and its existence limit (block 'bench_interface_corner')")
    ap.add_argument("--wall", type=float, default=900.0, help="wall-time limit of --dynamics-scene (s)")
    ap.add_argument("--t-end", type=float, default=14.2, help="end time of --dynamics-run (tau_m)")
    ap.add_argument("--from-json", action="store_true", help="with --dynamics-warm / --dynamics-run: no run, "
                    "only the table of the rows stored in benchmarks/results (and --readme)")
    ap.add_argument("--label", default="this tree", help="tree label of the --dynamics-warm rows")
    args = ap.parse_args()
    # one-time costs out of the timings: imports, the compiled cell loops loaded from numba's
    # cache (compiled on the first run after a change of elastocap/pillars/_interface_kernels.py)
    a0, X0, h0, V0 = state(2)
    solve_interface(a0, X0, h0, V0, PRESETS["fast"])
    if (args.dynamics_run or args.dynamics_warm or args.dynamics_scene) and not args.from_json:
        # the compiled loops of moved meshes and of the interpolation out of the timings too
        w0 = solve_interface(a0, X0, h0, V0, dynamics_mesh_settings())
        from elastocap.errors import ConvergenceError, NoPinnedSurfaceError
        for mv in (1e-3, 0.02):
            try:
                solve_interface(a0, X0 + mv, h0, V0, dynamics_mesh_settings(), initial=w0)
            except (NoPinnedSurfaceError, ConvergenceError):
                pass  # (a tree whose warm start on a new mesh fails: measured below)
    if args.corner_check:
        import json
        runs = json.load(open(SCENE_JSON))
        row = [q for q in runs if q["label"] == args.corner_check][-1]
        path = CORNER_JSON
        if not args.from_json:
            chk = corner_check(row)
            with open(path, "w") as fh:
                json.dump(chk, fh, indent=1, default=_plain)
        chk = json.load(open(path))
        cmd = f"python benchmarks/bench_interface.py --corner-check '{args.corner_check}'" + (
            f" --readme {args.readme}" if args.readme else "")
        emit(corner_table(chk, cmd), args.readme, "bench_interface_corner")
        return
    if args.dynamics_scene:
        import json
        runs = _load_rows(SCENE_JSON)
        n = int(args.dynamics_scene)
        if not args.from_json:
            r = bench_dynamics_scene(n, args.t_end, args.wall)
            r["label"] = args.label
            print(json.dumps(r, default=_plain), flush=True)
            runs = _store_row(SCENE_JSON, runs, r)
        cmd = f"python benchmarks/bench_interface.py --dynamics-scene {n} --from-json" + (
            f" --readme {args.readme}" if args.readme else "")
        emit(dynamics_scene_table(sorted(runs, key=lambda q: (q["n"], q["label"] != "before")), cmd),
             args.readme, "bench_interface_dynamics_scene")
        return
    if args.dynamics_run:
        import json
        runs = _load_rows(RUN_JSON)
        n = int(args.dynamics_run)
        if not args.from_json:
            r = bench_dynamics_run(n, args.t_end)
            r["label"] = args.label
            runs = _store_row(RUN_JSON, runs, r)
        cmd = f"python benchmarks/bench_interface.py --dynamics-run {n} --from-json" + (
            f" --readme {args.readme}" if args.readme else "")
        text = dynamics_run_table(sorted(runs, key=lambda q: (q["n"], q["label"] != "before")), cmd)
        emit(text, args.readme, "bench_interface_dynamics_run")
        return
    if args.dynamics_warm:
        import json
        runs = _load_rows(DYN_JSON)
        for n in (int(x) for x in args.dynamics_warm.split(",")):
            if args.from_json:
                continue
            r = bench_dynamics_warm(n, args.repeat)
            r.update(label=args.label, load=os.getloadavg()[0])
            print(json.dumps(r, default=_plain), flush=True)
            runs = _store_row(DYN_JSON, runs, r)
        cmd = f"python benchmarks/bench_interface.py --dynamics-warm {args.dynamics_warm} --repeat {args.repeat}" + (
            f" --readme {args.readme}" if args.readme else "")
        text = dynamics_warm_table(sorted(runs, key=lambda q: (q["n"], q["label"] != "before")), cmd)
        emit(text, args.readme, "bench_interface_dynamics")
        return
    if args.scaling:
        sizes = [int(x) for x in args.scaling.split(",")]
        rows = bench_scaling(sizes, args.repeat)
        cmd = f"python benchmarks/bench_interface.py --scaling {args.scaling} --repeat {args.repeat}" + (
            f" --readme {args.readme}" if args.readme else "")
        text = scaling_table(rows, (os.getloadavg()[0], os.cpu_count()), cmd)
        emit(text, args.readme, "bench_interface_scaling")
        return
    if args.clustered:
        cmd = f"python benchmarks/bench_interface.py --clustered --repeat {args.repeat}" + (
            f" --readme {args.readme}" if args.readme else "")
        text = clustered_table(*bench_clustered(args.repeat), cmd)
        emit(text, args.readme, "bench_interface_clustered")
        return
    if args.existence:
        text = existence_study([float(x) for x in args.levels.split(",")], args.existence)
        text += (f"\nLoad average (1 min) {os.getloadavg()[0]:.1f}. Measured by `python benchmarks/"
                 f"bench_interface.py --existence {args.existence} --levels {args.levels}"
                 + (f" --readme {args.readme}`." if args.readme else "`."))
        print(text)
        if args.readme:
            sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
            from _splice import splice
            splice(args.readme, f"existence_{args.existence}", text)
        return
    ref, rows = bench_2x2(args.repeat)
    large = [bench_large(int(n), args.repeat, jacobian=args.jacobian) for n in args.large.split(",")]
    load = (os.getloadavg()[0], os.cpu_count())
    text = table(ref, rows, large, load)
    print(text)
    if args.readme:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from _splice import splice
        splice(args.readme, "bench_interface",
               text + f"\nMeasured by `python benchmarks/bench_interface.py --repeat {args.repeat} "
               f"--large {args.large}{' --jacobian' if args.jacobian else ''} --readme {args.readme}`.")


if __name__ == "__main__":
    main()
