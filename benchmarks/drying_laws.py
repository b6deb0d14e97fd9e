"""How the main job's drying ends under each evaporation law (#16 section 3), generated into the docs.

Runs the `drying` scene's integration (its initial state and stated stops) once per law of
``model.evaporation`` and reports the outcome: the stop (all dry, trapped, the failure and its
message, or the generator's CPU budget), its time against the paper's ~7 s, the cells still wet,
the order in which bundle sizes were last seen (the bundle rule of pipeline/stages/bundles.py:
tips closer than 0.95 D), whether the array ended vertical and dry, the contact events.
``--errata`` also writes the diagnosis numbers of docs/errata/lamellae.md section 12 (the
suction of the open cells with and without the end menisci at the last state, the entry
pressures, the receded columns), from the same runs.

    python benchmarks/drying_laws.py [--n-plates 100] [--cpu-budget 600] [--doc docs/lamellae-dynamics.md]
                                     [--errata docs/errata/lamellae.md]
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

NAME = "python benchmarks/drying_laws.py --doc"
ERRATA = "python benchmarks/drying_laws.py --errata"
ADHESION = "python benchmarks/drying_laws.py --adhesion"
#: works of adhesion (J/m^2) tabulated by --adhesion
WORKS = (0.001, 0.003, 0.01, 0.043)
LAWS = ("paper", "diffusive")
#: the array "ends vertical" when every plate is within this of pi/2 (as benchmarks/drying_end.py)
VERTICAL_TOL = 1e-3


def _budget_error():
    from elastocap.errors import ElastocapError

    class Budget(ElastocapError):
        """The generator's CPU budget ran out (not a failure of the model)."""

    return Budget


def run(law, n_plates, cpu_budget):
    import numpy as np

    from bench_drying import _ctx
    from elastocap.errors import ElastocapError
    from elastocap.lamellae.dynamics import integrate
    from pipeline.scenes import drying

    ov = [f"model.evaporation={law}", f"exp.n_plates={n_plates}", f"exp.defect_cell={n_plates - 2}"]
    ctx = _ctx("drying", ov)
    e = ctx.exp
    theta0, V0 = drying.initial_state(ctx)
    er, _ = drying.evaporation(ctx, e.V_over_d * float(ctx.groups["d"]))
    model = drying.build_model(ctx, er.eps)
    Budget = _budget_error()
    c0, w0 = time.process_time(), time.perf_counter()

    def progress(t):
        if time.process_time() - c0 > cpu_budget:
            raise Budget(f"CPU budget of {cpu_budget:g} s reached at t = {t:.5g} tau_m")

    msg = ""
    try:
        tr = integrate(model, theta0, V0, float(e.t_end), drying.settings(ctx), stop_when_dry=float(e.t_after_dry),
                       segment_check=drying.trapped_check(model, er.tau_e_over_tau_m), progress=progress)
        status = tr.status
    except ElastocapError as err:
        tr = err.trajectory
        status = "budget" if isinstance(err, Budget) else "failed"
        msg = str(err).split(": plates")[0]
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return dict(law=law, tr=tr, model=model, status=status, msg=msg, cpu=cpu, wall=wall, load=os.getloadavg()[0],
                tau_m=float(ctx.groups["tau_m_s"]), d=float(ctx.groups["d"]), n=n_plates, np=np)


def outcome(r):
    np = r["np"]
    from elastocap.lamellae.dynamics import tip_gaps

    tr, d = r["tr"], r["d"]
    t = np.asarray(tr.t)
    g = tip_gaps(tr.theta, d)
    near = g < 0.95 * d
    # bundle size per frame by the gap rule: runs of linked cells (periodic)
    from elastocap.lamellae.contact import contact_bundles

    from drying_end import separation_order

    size = contact_bundles(near)
    last_seen, reverse = separation_order(t, size)
    phi_end = float(np.max(np.abs(tr.theta[-1] - 0.5 * np.pi)))
    wet_end = int(tr.wet[-1].sum())
    first_contact = float(t[np.flatnonzero(tr.in_contact.any(axis=1))[0]]) if tr.in_contact is not None and \
        tr.in_contact.any() else float("nan")
    t_stop = float(tr.t_stop if r["status"] not in ("failed", "budget") else t[-1])
    fc = first_contact
    return dict(fc="-" if fc != fc else f"{fc:.5g}", t_stop=t_stop, t_s=t_stop * r["tau_m"], wet=wet_end, largest_end=int(size[-1].max()),
                last_seen=last_seen, reverse=reverse, vertical=bool(phi_end < VERTICAL_TOL and wet_end == 0),
                phi_end=phi_end, contacts=int(tr.stats.get("n_contact_events", 0)),
                releases=int(tr.stats.get("n_release_events", 0)), closed=int(tr.stats.get("n_closed_cells", 0)),
                first_contact=first_contact, in_contact_end=int(tr.in_contact[-1].sum()) if tr.in_contact is not None
                else 0)


def diagnosis(r, k=-1):
    """Suction of the open wet cells at frame ``k``, with and without the end menisci."""
    import dataclasses

    np = r["np"]
    from elastocap.lamellae import ends

    tr, model = r["tr"], r["model"]
    th, V, wet = tr.theta[k], tr.V[k], tr.wet[k].astype(bool)
    open_ = wet & ~(tr.in_contact[k].astype(bool) if tr.in_contact is not None else np.zeros_like(wet))
    if not open_.any():
        return None
    m2 = dataclasses.replace(model, ends=False)
    Ve = np.where(open_, V, 0.0)
    st2 = m2.cells(th, Ve, open_)
    st = model.cells(th, Ve, open_) if model.ends else st2
    p2, p = -np.asarray(st2.curvature)[open_], -np.asarray(st.curvature)[open_]
    rec = ends.receding(st2.case, Ve, -np.asarray(st2.curvature), st2.energy, model.d, model.alpha,
                        model.is_terminal(st2.case))
    out = dict(min_p2=float(p2.min()), min_p=float(p.min()), n_rec=int(rec.sum()), n_open=int(open_.sum()))
    if rec.any():
        c = np.flatnonzero(rec)
        E, _, _, ps, f, v, _, _, _ = ends.receded_any(model, th[c], th[(c + 1) % model.n], V[c])
        out.update(p_star_min=float(ps.min()), p_star_max=float(ps.max()), f_min=float(f.min()))
    return out


def table(rows, n):
    lines = [f"{n} plates (the `drying` scene, defect cell {n - 2}). The paper: bundles separate in the reverse "
             f"order of their formation and the array ends vertical, in about 7 s (Appendix F, Movies 3-4).", "",
             "| `model.evaporation` | stop | t (tau_m) | t (s; paper: ~7 s) | cells wet | last time each bundle "
             "size was seen (tau_m) | reverse order | ends vertical and dry | max abs(phi) at the end (rad) | first "
             "contact (tau_m) | contacts / releases / closed cells | in contact at the end | CPU / wall (s), load | note |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r, o in rows:
        seen = ", ".join(f"{s}: {v:.4g}" for s, v in sorted(o["last_seen"].items())) or "-"
        lines.append(f"| {r['law']} | {r['status']} | {o['t_stop']:.5g} | {o['t_s']:.3g} | {o['wet']} | {seen} | "
                     f"{'yes' if o['reverse'] else 'no'} | {'yes' if o['vertical'] else 'no'} | {o['phi_end']:.3g} | "
                     f"{o['fc']} | {o['contacts']} / {o['releases']} / {o['closed']} | "
                     f"{o['in_contact_end']} | {r['cpu']:.0f} / {r['wall']:.0f}, {r['load']:.1f} | {r['msg']} |")
    return "\n".join(lines)


def errata_table(rows, n):
    lines = [f"At the last state of each run above ({n} plates): the open wet cells, their largest suction as the "
             "2-D meniscus gives it (no ends) and with the end menisci of the model, the cells whose column "
             "recedes there, their entry pressures and the smallest fraction of the depth a column fills.", "",
             "| `model.evaporation` | t (tau_m) | open wet cells | most negative p, 2-D (sigma/L) | most negative p, "
             "model (sigma/L) | receding columns | entry pressures p* (sigma/L) | smallest f |",
             "|---|---|---|---|---|---|---|---|"]
    np = rows[0][0]["np"]
    for r, o in rows:
        t = np.asarray(r["tr"].t)
        frames = [("last state", len(t) - 1)]
        if np.isfinite(o["first_contact"]):
            k0 = int(np.flatnonzero(t >= o["first_contact"])[0]) - 1
            frames.insert(0, ("last frame before the first contact", max(k0, 0)))
        for label, k in frames:
            dg = diagnosis(r, k)
            if dg is None:
                lines.append(f"| {r['law']} | {t[k]:.5g} ({label}) | 0 | - | - | - | - | - |")
                continue
            ps = (f"{dg['p_star_min']:.4g} .. {dg['p_star_max']:.4g}" if "p_star_min" in dg else "-")
            fm = f"{dg['f_min']:.6f}" if "f_min" in dg else "-"
            applied = "" if r["model"].ends else " (not applied: no ends under this law)"
            lines.append(f"| {r['law']} | {t[k]:.5g} ({label}) | {dg['n_open']} | {dg['min_p2']:.4g} | "
                         f"{dg['min_p']:.4g} | {dg['n_rec']}{applied} | {ps} | {fm} |")
    return "\n".join(lines)


def adhesion_table():
    """Pull-off force per depth / sigma of the tips for a few works of adhesion (the scene's own
    conversion, pipeline/scenes/drying.adhesion), and the tension the contact of a dry symmetric
    dimer must carry (its hinges pull it open; the contact force of the constraint, from
    ContactSet.multipliers with the elastic rates only): a dimer whose liquid has gone stays
    closed where the pull-off force exceeds that tension."""
    import numpy as np

    from bench_drying import _ctx
    from elastocap.lamellae.contact import ContactSet, contact_side
    from pipeline.scenes import drying

    rows = []
    for w in WORKS:
        ctx = _ctx("drying", [f"material.adhesion='{w} J/m^2'"])
        _, F, E_star, R = drying.adhesion(ctx)
        rows.append((w, F, E_star, R))
    g = _ctx("drying", []).groups
    d, k_b = float(g["d"]), float(g["k_b"])
    phi = np.arcsin(d / 2)  # tips touch tip to tip (feet at 1)
    th = np.array([0.5 * np.pi - phi, 0.5 * np.pi + phi, 0.5 * np.pi, 0.5 * np.pi])
    side = contact_side(th[:1], th[1:2], d)
    cs = ContactSet(4, d, 0.0, np.array([0]), side)
    lam, _, _, _ = cs.multipliers(th, -(th - 0.5 * np.pi), stabilised=False)
    F_dimer = float(k_b * lam[0])
    T_out, T_mid, th_q = dry_quadrimer(d, k_b)

    def w_of(F):  # the work of adhesion whose pull-off force is F (F_po ~ w^(2/3), the formula above)
        return rows[0][0] * (F / rows[0][1]) ** 1.5
    lines = [f"k_b = {k_b:.4g}, d = {d:.4g}; pull-off per unit depth (3/4)(4 pi E* w^2 R)^(1/3), R = h/2 = "
             f"{rows[0][3] * 1e6:.3g} um, E* = E/(2(1 - nu^2)) = {rows[0][2] / 1e6:.3g} MPa. Contact force of a dry "
             f"symmetric dimer (tilts -+ asin(d/2)): {F_dimer:.4g} sigma (< 0: tension, the hinges pull it apart). "
             f"A dry quadrimer held by its three contacts (constrained equilibrium of the hinges, tilts "
             f"{', '.join(f'{x:+.3f}' for x in th_q - 0.5 * np.pi)} rad): outer contacts {T_out:.4g} sigma, centre "
             f"contact {T_mid:.4g} sigma. So with no liquid left, a quadrimer stays whole only where F_po exceeds "
             f"the largest of these tensions ({-min(T_out, T_mid):.4g} sigma), and the dimers it leaves stay closed "
             f"where F_po > {-F_dimer:.4g} sigma (a dimer relaxes to the symmetric one). Since F_po ~ w^(2/3), "
             f"that window is {w_of(-F_dimer) * 1e3:.3g} mJ/m^2 < w < {w_of(-min(T_out, T_mid)) * 1e3:.3g} mJ/m^2.", "",
             "| work of adhesion w (J/m^2) | pull-off F_po / sigma | dry dimer held (F_po > its tension) "
             "| dry quadrimer held (F_po > its largest tension) | predicted end state (dry, from rest) |",
             "|---|---|---|---|---|"]
    for w, F, _, _ in rows:
        dim, quad = F > -F_dimer, F > -min(T_out, T_mid)
        end = "quadrimers persist" if quad else "dimers persist" if dim else "all separate"
        lines.append(f"| {w:g} | {F:.4g} | {'yes' if dim else 'no'} | {'yes' if quad else 'no'} | {end} |")
    return "\n".join(lines)


def dry_quadrimer(d, k_b, t_end=20.0, dt=5e-3):
    """(outer contact force, centre contact force, tilts) of a dry quadrimer held by its three
    contacts: the hinge rates projected on the contacts (contact.ContactSet, Baumgarte) from
    the wet quadrimer's tilts of the drying run (about -+0.377, -+0.127 rad) to rest; forces per
    unit depth / sigma (< 0: tension), from the unstabilised multipliers at rest."""
    import numpy as np

    from elastocap.lamellae.contact import ContactSet, contact_side

    phi = np.array([-0.377, -0.127, 0.127, 0.377, 0.0, 0.0])  # two free vertical plates close the ring
    th = 0.5 * np.pi + phi
    cells = np.array([0, 1, 2])
    cs = ContactSet(6, d, 0.0, cells, contact_side(th[cells], th[cells + 1], d))
    for _ in range(int(round(t_end / dt))):
        rate, _ = cs.project_rates(th, -(th - 0.5 * np.pi))
        th = th + dt * rate
    lam, _, _, _ = cs.multipliers(th, -(th - 0.5 * np.pi), stabilised=False)
    F = k_b * lam
    return float(min(F[0], F[2])), float(F[1]), th[:4]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-plates", type=int, default=100)
    ap.add_argument("--cpu-budget", type=float, default=600.0, help="CPU seconds per run before it is stopped")
    ap.add_argument("--doc", type=Path, default=None)
    ap.add_argument("--errata", type=Path, default=None)
    ap.add_argument("--adhesion", type=Path, default=None, help="only the pull-off table, into this doc")
    a = ap.parse_args(argv)
    if a.adhesion:
        from _splice import splice

        text = adhesion_table()
        print(text)
        splice(a.adhesion, ADHESION, text)
        return 0
    rows = []
    for law in LAWS:
        r = run(law, a.n_plates, a.cpu_budget)
        rows.append((r, outcome(r)))
    text = table(rows, a.n_plates)
    print(text)
    etext = errata_table(rows, a.n_plates)
    print(etext)
    from _splice import splice

    if a.doc:
        splice(a.doc, NAME, text)
    if a.errata:
        splice(a.errata, ERRATA, etext)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
