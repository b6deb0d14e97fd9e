"""Is the hard-contact 2x2 bistable at V/V_flat 0.90? Forces at archived end states and along
the symmetric path (issue 13, section 4; session 10, peq).

Two ``+exp=pillars_2x2 solver=fast exp.contact=constraint solver.pillar_dyn_method=ros2`` runs
ended ``steady`` at V/V_flat 0.90 in different states (tips in contact / tips short of contact).
This generator measures, with the scene's own model rebuilt from each archive's overrides:

1. at each archive's last state, on the dynamics mesh and on refined meshes
   (:meth:`TipDynamics.refine`): the net force on each tip ``F_sigma - F_b`` (capillary force of
   a cold solve of the interface at these tips, heights and volume, minus the elastica's restoring
   force) and the reaction the hard contact needs to hold it (least squares over the contacts
   whose gap is within ``CONTACT_TOL`` of the contact range; a contact can only push, so a
   negative reaction means the state is not held), the unbalanced remainder, and the tip speeds
   the archive records at its end against ``steady_speed``;
2. the symmetric path: the four tips moved together along the diagonals towards the cell centre,
   displacement ``s`` (each component, spacings) from 0 to contact (side gap = contact range),
   heights from the elastica, at the archive's final volume: the net force per tip along its
   diagonal (positive inwards); its zeros are the symmetric equilibria (stable where the inward
   force falls with ``s``).

Usage: ``python benchmarks/bench_pillars_equilibria.py OLD.nc NEW.nc [--points 17] [--doc docs/pillars-dynamics.md]``
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pillar_archive import archive_overrides, scene_model  # noqa: E402  (this folder)

#: a pair is in contact when its gap is below (1 + CONTACT_TOL) times the contact range
CONTACT_TOL = 0.1
#: refinement factors applied in turn to the dynamics mesh (0.3 D -> 0.12 D (the default
#: preset's bulk size, default tip layers) -> 0.08 D (1.5x finer))
REFINE = (0.4, 2.0 / 3.0)


def _cold(model):
    import elastocap.pillars.dynamics as D

    s = model.retry_interface
    return replace(s, continuation_steps=max(s.continuation_steps, D.RETRY_COLD_STEPS))


def net_force(model, X, v, initial=None):
    """(F_sigma - F_b, F_sigma, F_b, solution) at tips ``X`` and ``v`` = V/V_flat."""
    from elastocap.pillars.interface import solve_interface

    F_b, h = model.elastic_forces(X)
    sol = None
    if initial is not None:
        try:
            sol = solve_interface(model.array, X, h, v * model.Vflat, model.interface_full, initial=initial)
        except Exception:  # noqa: BLE001 -- fall back to a cold start
            sol = None
    if sol is None:
        sol = solve_interface(model.array, X, h, v * model.Vflat, _cold(model))
    Fs = np.asarray(sol.forces, float)
    return Fs - np.asarray(F_b, float), Fs, np.asarray(F_b, float), sol


def reaction(model, X, F):
    """Contact reactions (>= 0 pushes apart) that balance ``F`` in least squares over the pairs
    within the contact range, and the unbalanced remainder (N, 2)."""
    import elastocap.pillars.dynamics as D

    a = model.array
    c = model.bases + X
    g_c = model.settings.repulsion_range * 2 * a.tip_radius
    i, j = D._pairs(a.n_pillars)
    g = np.linalg.norm(c[i] - c[j], axis=1) - 2 * a.tip_radius
    on = g <= (1 + CONTACT_TOL) * g_c
    pairs = np.stack([i[on], j[on]], axis=1)
    if not len(pairs):
        return pairs, np.zeros(0), g[on], F.copy()
    A, _ = D._contact_rows(a, c, g_c, pairs, np.zeros((0, 2), int))
    lam = np.linalg.lstsq(A.T, -F.reshape(-1), rcond=None)[0]
    return pairs, lam, g[on], (F.reshape(-1) + A.T @ lam).reshape(-1, 2)


def diag(model):
    """Unit vectors from each base towards the cell centre (N, 2)."""
    a = model.array
    u = np.array([a.nx / 2.0, a.ny / 2.0]) - model.bases
    return u / np.linalg.norm(u, axis=1)[:, None]


def end_states(archives, levels):
    import xarray as xr

    out = []
    for p in archives:
        ds = xr.open_dataset(p)
        X = np.asarray(ds.X.values[-1], float)
        v = float(ds.V_over_Vflat.values[-1])
        sp = np.asarray(ds.speed.values[-2:], float)
        ov = archive_overrides(ds)
        with tempfile.TemporaryDirectory() as tmp:
            model = scene_model(ov, tmp)
            u = diag(model)
            g_c = model.settings.repulsion_range * 2 * model.array.tip_radius
            c = model.bases + X
            rows = []
            # the dynamics' own right-hand side at this state, from a fresh model (no warm-start history)
            ev = model(float(ds.tau.values[-1]), X)
            fresh = (ev.F_sigma - ev.F_b).tolist()
            archived = (ds.F_sigma.values[-1] - ds.F_b.values[-1]).tolist()
            for lev in range(levels + 1):
                if lev:
                    model.refine(REFINE[lev - 1])
                c0 = time.process_time()
                F, Fs, Fb, sol = net_force(model, X, v)
                pairs, lam, gp, rest = reaction(model, X, F)
                rows.append(dict(level=lev, mesh=model.interface_full.mesh_size, dofs=int(sol.dofs),
                                 Fs_in=float(np.mean(np.sum(Fs * u, 1))), Fb_in=float(np.mean(np.sum(Fb * u, 1))),
                                 F=F.tolist(), lam=lam.tolist(), rest=float(np.abs(rest).max()),
                                 creep=float(np.abs(rest).max() / model.k_b), cpu=time.process_time() - c0))
                print(json.dumps(rows[-1]), flush=True)
            i, j = (np.array(t) for t in zip(*[(0, 1), (2, 3), (0, 2), (1, 3)]))
            side = np.linalg.norm(c[i] - c[j], axis=1) - 2 * model.array.tip_radius
            out.append(dict(archive=p, stop=str(ds.attrs.get("stop_reason")), t=float(ds.tau.values[-1]), v=v,
                            X=X.tolist(), pairs=pairs.tolist(), gaps=gp.tolist(), side_gaps=side.tolist(), g_c=g_c,
                            speed_last=float(sp[-1].max()), speed_prev=float(sp[0].max()),
                            steady=float(model.settings.steady_speed), rows=rows, overrides=ov,
                            fresh=fresh, archived=archived, k_b=float(model.k_b),
                            n_fourfold=int(ds.n_fourfold.values) if "n_fourfold" in ds else -1,
                            shapes=[str(x) for x in np.atleast_1d(ds.fourfold_shape.values)] if "fourfold_shape" in ds else [],
                            cluster_id=np.atleast_2d(ds.cluster_id.values)[-1].tolist() if "cluster_id" in ds else []))
    return out


def path(archive, points, levels, s_min=0.0, coarse=0):
    """Net inward force per tip along the symmetric path, per mesh level."""
    import xarray as xr

    ds = xr.open_dataset(archive)
    v = float(ds.V_over_Vflat.values[-1])
    with tempfile.TemporaryDirectory() as tmp:
        model = scene_model(archive_overrides(ds), tmp)
        a = model.array
        u = diag(model)
        g_c = model.settings.repulsion_range * 2 * a.tip_radius
        # side neighbours: distance 1 - 2 s (s = each component of the displacement)
        s_c = (1.0 - 2 * a.tip_radius - g_c) / 2.0
        # from contact outwards (warm continuation): ``points`` down to s_min, ``coarse`` more below it
        s_all = np.linspace(s_c, s_min, points)
        if coarse and s_min > 0:
            s_all = np.concatenate([s_all, np.linspace(s_min, 0.0, coarse + 1)[1:]])
        res = {"v": v, "s_contact": s_c, "s": s_all.tolist(), "levels": []}
        for lev in range(levels + 1):
            if lev:
                model.refine(REFINE[lev - 1])
            prev, rows = None, []
            c0 = time.process_time()
            for s in s_all:
                X = s * np.sign(u)
                try:
                    F, Fs, Fb, prev = net_force(model, X, v, prev)
                    rows.append(dict(s=float(s), F=float(np.mean(np.sum(F * u, 1))),
                                     Fs=float(np.mean(np.sum(Fs * u, 1))), Fb=float(np.mean(np.sum(Fb * u, 1))),
                                     spread=float(np.ptp(np.sum(F * u, 1)))))
                except Exception as e:  # noqa: BLE001 -- no surface there is a result
                    prev = None
                    _, h = model.elastic_forces(X)
                    try:
                        ex = model.existence(X, h, v)
                        lim = f"existence limit {ex['limit']:.4f} ({ex['reason']})"
                    except Exception as e2:  # noqa: BLE001
                        lim = str(e2)[:60]
                    rows.append(dict(s=float(s), F=float("nan"), Fs=float("nan"), Fb=float("nan"),
                                     spread=float("nan"), err=lim, first=str(e)[:80]))
                print(json.dumps(rows[-1]), flush=True)
            res["levels"].append(dict(level=lev, mesh=model.interface_full.mesh_size, rows=rows,
                                      cpu=time.process_time() - c0))
        # the pairing mode at the symmetric zero of the finest path mesh: x-pairs closer, y-pairs apart
        z = zeros(res["levels"][-1]["rows"])
        res["pairing"] = []
        if z:
            sz = z[0][0]
            mode = np.stack([np.sign(u[:, 0]), -np.sign(u[:, 1])], axis=1)
            for dl in (-0.02, -0.01, 0.01, 0.02):
                X = sz * np.sign(u) + dl * mode
                try:
                    F, *_ = net_force(model, X, v)
                    res["pairing"].append(dict(delta=dl, G=float(np.sum(F * mode) / 4)))
                except Exception as e:  # noqa: BLE001
                    res["pairing"].append(dict(delta=dl, G=float("nan"), err=str(e)[:60]))
                print(json.dumps(res["pairing"][-1]), flush=True)
            res["pairing_s"] = sz
    return res


def between(archives, points, levels):
    """Generalised force along the straight line between the first two archives' end states,
    X(theta) = (1 - theta) X_1 + theta X_0 (theta = 1: the first archive's state), extended to
    theta < 0: ``sum_i F_i . dX_i/dtheta`` (= -dE/dtheta), positive towards the first state."""
    import xarray as xr

    d0, d1 = (xr.open_dataset(p) for p in archives[:2])
    X0, X1 = (np.asarray(d.X.values[-1], float) for d in (d0, d1))
    v = float(d0.V_over_Vflat.values[-1])
    th = np.linspace(1.0, -0.5, points)
    res = {"v": v, "theta": th.tolist(), "dX": float(np.linalg.norm(X0 - X1)), "levels": []}
    with tempfile.TemporaryDirectory() as tmp:
        model = scene_model(archive_overrides(d0), tmp)
        for lev in range(levels + 1):
            if lev:
                model.refine(REFINE[lev - 1])
            prev, rows = None, []
            for t in th:
                X = (1 - t) * X1 + t * X0
                try:
                    F, Fs, Fb, prev = net_force(model, X, v, prev)
                    pairs, lam, gp, rest = reaction(model, X, F)
                    rows.append(dict(theta=float(t), G=float(np.sum(F * (X0 - X1))),
                                     Gfree=float(np.sum(rest * (X0 - X1))),
                                     lam=[float(x) for x in lam], gap=float(np.min(np.linalg.norm(
                                         (model.bases + X)[[0, 2]] - (model.bases + X)[[1, 3]], axis=1))
                                         - 2 * model.array.tip_radius)))
                except Exception as e:  # noqa: BLE001
                    prev = None
                    rows.append(dict(theta=float(t), G=float("nan"), Gfree=float("nan"), lam=[], gap=float("nan"),
                                     err=str(e)[:80]))
                print(json.dumps(rows[-1]), flush=True)
            res["levels"].append(dict(level=lev, mesh=model.interface_full.mesh_size, rows=rows))
    return res


def between_table(b, names) -> str:
    L = [f"**Between the end states** (X(theta) = (1 - theta) X_{names[1]} + theta X_{names[0]}, |X_{names[0]} - "
         f"X_{names[1]}| = {b['dX']:.4f}; V/V_flat = {b['v']:.4f}; generalised force G = sum_i F_i . (X_{names[0]} - "
         f"X_{names[1]})_i, sigma D^2, positive towards {names[0]}; at theta = 1 the x-pairs touch):", "",
         "| theta | x-pair gap (D) | " + " | ".join(f"G, mesh {lv['mesh']:.3g} | contact reactions" for lv in b["levels"]) + " |",
         "|" + "---|" * (2 + 2 * len(b["levels"]))]
    for k, t in enumerate(b["theta"]):
        r0 = b["levels"][0]["rows"][k]
        cells = []
        for lv in b["levels"]:
            r = lv["rows"][k]
            cells += [f"{r['G']:+.2e}" if np.isfinite(r["G"]) else f"no surface ({r.get('err', '')[:40]})",
                      ", ".join(f"{x:+.4f}" for x in r["lam"]) or "-"]
        L.append(f"| {t:.3f} | {r0['gap']:.4f} | " + " | ".join(cells) + " |")
    return "\n".join(L)


def replay(archive, every=8):
    """The dynamics' right-hand side re-evaluated along the archive's accepted states in order (a
    fresh model, each evaluation warm-started from the previous one, as the integrator's accepted
    chain is but without its stages and rejected trials): the net force ``F_sigma - F_b`` beside
    the archived one at the same tips and volume. A difference shows how much the solve's answer
    depends on its warm-start / mesh history."""
    import xarray as xr

    ds = xr.open_dataset(archive)
    X, t = ds.X.values, ds.tau.values
    arch = ds.F_sigma.values - ds.F_b.values
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        m = scene_model(archive_overrides(ds), tmp)
        for k in range(len(t)):
            try:
                ev = m(float(t[k]), X[k])
            except Exception as e:  # noqa: BLE001
                if k % every == 0 or k > len(t) - 4:
                    rows.append(dict(k=k, t=float(t[k]), err=type(e).__name__))
                continue
            m.anchor = ev.sol
            F = ev.F_sigma - ev.F_b
            if k % every == 0 or k > len(t) - 4:
                rows.append(dict(k=k, t=float(t[k]), v=float(ds.V_over_Vflat.values[k]), replay=float(np.abs(F).max()),
                                 archived=float(np.abs(arch[k]).max()), diff=float(np.abs(F - arch[k]).max())))
        # one hop: a cold solve some records back, then one warm solve at the last state
        from elastocap.pillars.interface import solve_interface

        m2 = scene_model(archive_overrides(ds), tmp)
        Fb, h = m2.elastic_forces(X[-1])
        hops = []
        for back in (2, 5):
            try:
                _, _, _, solk = net_force(m2, X[-back], float(ds.V_over_Vflat.values[-back]))
                sol = solve_interface(m2.array, X[-1], h, float(ds.V_over_Vflat.values[-1]) * m2.Vflat,
                                      m2.interface_full, initial=solk)
                hops.append(dict(back=back, net=float(np.abs(np.asarray(sol.forces) - Fb).max())))
            except Exception as e:  # noqa: BLE001
                hops.append(dict(back=back, net=float("nan"), err=str(e)[:60]))
    return dict(archive=archive, rows=rows, hops=hops)


def replay_table(r) -> str:
    L = [f"**Replay of `{Path(r['archive']).parent.name}`'s accepted states** (a fresh model, each state's solve "
         "warm-started from the previous state's; largest |F_sigma - F_b| over the tips, sigma D):", "",
         "| record | t (tau_m) | V/V_flat | replayed | archived | largest difference |", "|---|---|---|---|---|---|"]
    for x in r["rows"]:
        if "err" in x:
            L.append(f"| {x['k']} | {x['t']:.2f} | | {x['err']} | | |")
        else:
            L.append(f"| {x['k']} | {x['t']:.2f} | {x['v']:.4f} | {x['replay']:.2e} | {x['archived']:.2e} | {x['diff']:.1e} |")
    L += ["", "- one hop (a cold solve n records back, then one warm solve at the last state): " + "; ".join(
        f"n = {h['back']}: {h['net']:.2e}" if np.isfinite(h["net"]) else f"n = {h['back']}: fails ({h.get('err', '')})"
        for h in r.get("hops", []))]
    return "\n".join(L)


def zeros(rows):
    """Sign changes of the inward net force: (s*, slope dF/ds, stable)."""
    s = np.array([r["s"] for r in rows])
    F = np.array([r["F"] for r in rows])
    out = []
    for k in range(len(s) - 1):
        if np.isfinite(F[k]) and np.isfinite(F[k + 1]) and F[k] * F[k + 1] < 0:
            z = s[k] - F[k] * (s[k + 1] - s[k]) / (F[k + 1] - F[k])
            slope = (F[k + 1] - F[k]) / (s[k + 1] - s[k])
            out.append((float(z), float(slope), bool(slope < 0)))
    return out


def tables(ends, pth) -> str:
    L = []
    for e in ends:
        X = np.asarray(e["X"])
        L.append(f"**`{Path(e['archive']).parent.name}/{Path(e['archive']).name}`** (stop `{e['stop']}` at t = "
                 f"{e['t']:.4g} tau_m, V/V_flat = {e['v']:.4f}): tip displacements |x| = "
                 f"{np.abs(X[:, 0]).min():.4f}-{np.abs(X[:, 0]).max():.4f}, |y| = {np.abs(X[:, 1]).min():.4f}-"
                 f"{np.abs(X[:, 1]).max():.4f} (asymmetry |x| - |y| = {np.mean(np.abs(X[:, 0]) - np.abs(X[:, 1])):.4f}); "
                 f"side gaps (0-1, 2-3 along x; 0-2, 1-3 along y) {', '.join(f'{g:.4f}' for g in e['side_gaps'])} "
                 f"against the contact range {e['g_c']:.4f}; contacts within {1 + CONTACT_TOL:g} x range: "
                 f"{e['pairs'] or 'none'}; largest tip speed of the last two records {e['speed_prev']:.2e}, "
                 f"{e['speed_last']:.2e} D/tau_m (steady_speed {e['steady']:g}); the archive's cluster ids {e['cluster_id']}, "
                 f"{e['n_fourfold']} fourfold cluster(s), shape {', '.join(e['shapes']) or '-'}.")
        L += ["", "| mesh (D) | dofs | capillary inwards (sigma D, mean) | elastic inwards (mean) | net force on the tips (F_sigma - F_b, x y per tip) | contact reactions needed (>= 0: held) | unbalanced remainder (max) | remainder / k_b (D/tau_m) |",
              "|---|---|---|---|---|---|---|---|"]
        for r in e["rows"]:
            F = np.asarray(r["F"])
            L.append(f"| {r['mesh']:.3g} | {r['dofs']} | {r['Fs_in']:.4f} | {r['Fb_in']:.4f} | "
                     f"{'; '.join(f'{a:+.4f} {b:+.4f}' for a, b in F)} | "
                     f"{', '.join(f'{x:+.4f}' for x in r['lam']) or '-'} | {r['rest']:.1e} | {r['creep']:.1e} |")
        f2 = lambda F: "; ".join(f"{a:+.5f} {b:+.5f}" for a, b in np.asarray(F))  # noqa: E731
        L += ["", f"- archived F_sigma - F_b at the last step (the dynamics' warm-started solve): {f2(e['archived'])}",
              f"- the dynamics' right-hand side at the same tips from a fresh model (mesh {e['rows'][0]['mesh']:.3g}, "
              f"no warm-start history): {f2(e['fresh'])}; k_b = {e['k_b']:.4f} sigma tau_m/D", ""]
    L += [f"**Symmetric path** (the four tips along the diagonals, displacement s per component from the lattice to "
          f"contact s = {pth['s_contact']:.4f}, V/V_flat = {pth['v']:.4f}; net force along the diagonal, positive "
          "inwards, mean over the tips, sigma D):", ""]
    hdr = "| s (spacings) | " + " | ".join(f"net, mesh {lv['mesh']:.3g} | capillary | elastic" for lv in pth["levels"]) + " |"
    L += [hdr, "|" + "---|" * (1 + 3 * len(pth["levels"]))]
    for k, s in enumerate(pth["s"]):
        cells = []
        for lv in pth["levels"]:
            r = lv["rows"][k]
            cells += [f"{r['F']:+.4f}" if np.isfinite(r["F"]) else f"no surface ({r.get('err', '')})",
                      f"{r['Fs']:.4f}", f"{r['Fb']:.4f}"]
        L.append(f"| {s:.4f} | " + " | ".join(cells) + " |")
    L.append("")
    for lv in pth["levels"]:
        z = zeros(lv["rows"])
        zs = "; ".join(f"s* = {a:.4f} (dF/ds = {b:+.3g}, {'stable' if st else 'unstable'})" for a, b, st in z)
        L.append(f"- mesh {lv['mesh']:.3g} D: zeros of the net force {zs or 'none'} (CPU {lv['cpu']:.0f} s)")
    if pth.get("pairing"):
        L.append(f"- pairing mode at the symmetric zero s* = {pth['pairing_s']:.4f} (mesh {pth['levels'][-1]['mesh']:.3g}; "
                 "x-pairs moved together by delta per component, y-pairs apart; force along the mode per tip, "
                 "positive = along the mode, towards x-pairs in contact; unstable if its sign follows delta): " + "; ".join(
                     f"delta {r['delta']:+.2f}: {r['G']:+.5f}" for r in pth["pairing"]))
    return "\n".join(L)


def figure(pth, ends, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for lv in pth["levels"]:
        s = [r["s"] for r in lv["rows"]]
        ax.plot(s, [r["F"] for r in lv["rows"]], "o-", ms=3, label=f"net, mesh {lv['mesh']:.3g} D")
        ax.plot(s, [r["Fs"] for r in lv["rows"]], ":", label=f"capillary, mesh {lv['mesh']:.3g} D")
    ax.plot(s, [r["Fb"] for r in pth["levels"][0]["rows"]], "k--", label="elastic")
    ax.axhline(0, color="grey", lw=0.5)
    ax.axvline(pth["s_contact"], color="r", lw=0.5, label="contact")
    for e, ls in zip(ends, ("-.", ":")):
        X = np.abs(np.asarray(e["X"]))
        ax.axvline(X.mean(), color="g", lw=0.8, ls=ls, label=f"{Path(e['archive']).parent.name}: mean |X| component")
    ax.set_xlabel("tip displacement s per component (spacings)\n(no pinned surface left of the first point)")
    ax.set_ylabel("inward force per tip (sigma D)")
    ax.set_title(f"2x2, symmetric path, V/V_flat = {pth['v']:.2f}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--points", type=int, default=17, help="points of the symmetric path from contact to --s-min")
    ap.add_argument("--s-min", type=float, default=0.0, help="end of the fine part of the symmetric path (spacings)")
    ap.add_argument("--coarse", type=int, default=0, help="points of the path below --s-min, down to the lattice")
    ap.add_argument("--levels", type=int, default=2, help="refinements of the dynamics mesh at the end states")
    ap.add_argument("--path-levels", type=int, default=1, help="refinements on the symmetric path")
    ap.add_argument("--between-points", type=int, default=11, help="points on the line between the first two end states")
    ap.add_argument("--replay", action="store_true", help="replay the second archive's accepted states")
    ap.add_argument("--doc", default=None)
    ap.add_argument("--png", default=None)
    ap.add_argument("--block", default="bench_pillars_equilibria")
    a = ap.parse_args(argv)
    load0, cpu0 = os.getloadavg(), time.process_time()
    ends = end_states(a.archives, a.levels)
    pth = path(a.archives[0], a.points, a.path_levels, a.s_min, a.coarse)
    btw = between(a.archives, a.between_points, a.path_levels) if len(a.archives) > 1 and a.between_points else None
    cmd = (f"`python benchmarks/bench_pillars_equilibria.py {' '.join(a.archives)} --points {a.points} "
           f"--s-min {a.s_min:g} --coarse {a.coarse} "
           f"--levels {a.levels} --path-levels {a.path_levels} --between-points {a.between_points}"
           f"{' --replay' if a.replay else ''}`")
    text = tables(ends, pth)
    if btw:
        text += "\n\n" + between_table(btw, [Path(p).parent.name for p in a.archives[:2]])
    if a.replay:
        text += "\n\n" + replay_table(replay(a.archives[1] if len(a.archives) > 1 else a.archives[0]))
    text = text + (f"\n\nCPU {time.process_time() - cpu0:.0f} s, load average {load0[0]:.2f} ({cmd}).")
    if a.png:
        figure(pth, ends, a.png)
    from _splice import emit

    emit(text, a.doc, a.block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
