"""The force error of the pillar dynamics' warm-started interface solves against a converged force.

For archived runs of the pillar scenes: at every ``--every``-th accepted record (and the last
three), the net tip force ``F_sigma - F_b`` the run used (its warm solve, archived) and that of a
fresh solve (a new mesh of the run's own settings, cold start), each against a reference (cold
solves on the run's mesh settings refined ``--ref`` times, e.g. 2.5: bulk 0.3 -> 0.12 D); at the
last record also a second reference level (``--ref2``) to show that the reference has converged.

With ``--replay ARCHIVE`` the accepted states of that archive are re-evaluated in order by the
scene's own model (each evaluation warm-started from the previous, as the run's accepted chain is,
without its stages and rejected trials), once per variant of the warm-start machinery, each
ingredient switched off in turn, and compared with the same references:

* ``before``: the moved-mesh bounds of :func:`elastocap.pillars.mesh.moved_mesh_fits` off (the
  code before it: a mesh moved with the tips step after step, checked against the previous solve
  only);
* ``before, no transport``: and ``transport_hops = 0`` (:meth:`TipDynamics._transport` off);
* ``before, no sticky steep``: and no sticky steep tip layers (:meth:`TipDynamics._mark_steep`);
* ``before, newton_tol 1e-12``: and the warm solves' Newton tolerance tightened;
* ``drift bound only`` / ``segments only``: one of the two tests of ``moved_mesh_fits``;
* ``after``: this tree.

Everything is read from the archives; nothing is written except the ``--doc`` block / ``--json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _pillar_archive import archive_overrides, scene_model  # noqa: E402

VARIANTS = ("before", "before, no transport", "before, no sticky steep", "before, newton_tol 1e-12",
            "drift bound only", "segments only", "after")


def _cold(s):
    import elastocap.pillars.dynamics as D

    return replace(s, continuation_steps=max(s.continuation_steps, D.RETRY_COLD_STEPS))


def _net(model, X, v, settings):
    from elastocap.pillars.interface import solve_interface

    F_b, h = model.elastic_forces(X)
    sol = solve_interface(model.array, X, h, v * model.Vflat, _cold(settings))
    return np.asarray(sol.forces, float) - np.asarray(F_b, float), sol.dofs


def _records(n, every):
    return sorted(set(range(0, n, every)) | set(range(max(0, n - 3), n)))


class References:
    """Cold solves on refined meshes at an archive's records, cached."""

    def __init__(self, model, ds, factor):
        self.model, self.ds, self.factor, self.cache = model, ds, factor, {}
        self.fresh = {}  #: record -> the fresh mesh's error (set by along_run)
        self.settings = model.retry_interface.refined(factor)

    def __call__(self, k):
        if k not in self.cache:
            X, v = self.ds.X.values[k], float(self.ds.V_over_Vflat.values[k])
            try:
                self.cache[k] = _net(self.model, X, v, self.settings)[0]
            except Exception:  # noqa: BLE001 -- no surface on the reference mesh: no row
                self.cache[k] = None
        return self.cache[k]


def along_run(archive, every, ref, ref2):
    """Rows (record, t, V, |F|, warm error, fresh error) of one archive, and the last record's
    reference convergence."""
    import xarray as xr

    ds = xr.open_dataset(archive)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        m = scene_model(archive_overrides(ds), tmp)
        refs = References(m, ds, ref)
        warm = ds.F_sigma.values - ds.F_b.values
        n = ds.sizes["tau"] if "tau" in ds.sizes else len(ds.tau)
        for k in _records(n, every):
            R = refs(k)
            if R is None:
                continue
            X, v = ds.X.values[k], float(ds.V_over_Vflat.values[k])
            try:
                fresh, dofs = _net(m, X, v, m.retry_interface)
            except Exception:  # noqa: BLE001 -- no surface on a fresh mesh of the run's settings: no row
                continue
            refs.fresh[k] = float(np.abs(fresh - R).max())
            rows.append(dict(k=k, t=float(ds.tau.values[k]), v=v, F=float(np.abs(R).max()),
                             warm=float(np.abs(warm[k] - R).max()), fresh=float(np.abs(fresh - R).max())))
        # the reference's convergence at the last record that has a row
        k = rows[-1]["k"] if rows else n - 1
        R1 = refs(k)
        try:
            R2 = _net(m, ds.X.values[k], float(ds.V_over_Vflat.values[k]), m.retry_interface.refined(ref2))[0]
        except Exception:  # noqa: BLE001
            R2 = None
        conv = dict(ref=ref, ref2=ref2, k=k,
                    diff=float(np.abs(R2 - R1).max()) if R1 is not None and R2 is not None else float("nan"),
                    size=m.retry_interface.mesh_size / ref, size2=m.retry_interface.mesh_size / ref2)
        head = dict(archive=str(archive), stop=str(ds.stop_reason.values), t=float(ds.tau.values[-1]), n=n,
                    v=float(ds.V_over_Vflat.values[-1]),
                    false_steady=int(ds["rejected_false_steady"]) if "rejected_false_steady" in ds else None)
    return dict(head=head, rows=rows, conv=conv), refs


@contextlib.contextmanager
def variant(name, model):
    """Switch ingredients of the warm-start machinery off in ``model`` (and the mesh check)."""
    import elastocap.pillars.interface as I
    import elastocap.pillars.mesh as M

    orig = M.moved_mesh_fits
    saved = (model.settings, model.interface, model._mark_steep)
    def fits(*a, **k):
        if name.startswith("before"):
            return True
        if name == "drift bound only":
            return orig(*a, **{**k, "segments": False})
        if name == "segments only":
            return orig(*a, **{**k, "limit": np.inf})
        return orig(*a, **k)
    M.moved_mesh_fits = I.moved_mesh_fits = fits
    if name == "before, no transport":
        model.settings = replace(model.settings, transport_hops=0)
    if name == "before, no sticky steep":
        model._mark_steep = lambda *a, **k: None
    if name == "before, newton_tol 1e-12":
        model.interface = replace(model.interface, newton_tol=1e-12)
    try:
        yield
    finally:
        M.moved_mesh_fits = I.moved_mesh_fits = orig
        model.settings, model.interface, model._mark_steep = saved


def replay(archive, every, refs, names=VARIANTS):
    """Per variant: the warm error (against ``refs``) at the records of :func:`_records`, and
    the counters of the replay."""
    import xarray as xr

    ds = xr.open_dataset(archive)
    X, t = ds.X.values, ds.tau.values
    keep = set(_records(len(t), every))
    out = []
    import elastocap.pillars.interface as I

    make = I.make_mesh
    built = [0]

    def counting(*a, **k):
        built[0] += 1
        return make(*a, **k)
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            m = scene_model(archive_overrides(ds), tmp)
            cpu0 = time.process_time()
            errs, fails = {}, 0
            built[0] = 0
            I.make_mesh = counting
            with variant(name, m):
                for k in range(len(t)):
                    try:
                        ev = m(float(t[k]), X[k])
                    except Exception:  # noqa: BLE001 -- a failed replayed evaluation: counted
                        fails += 1
                        continue
                    m.anchor = ev.sol
                    if k in keep and refs(k) is not None:
                        errs[k] = float(np.abs(ev.F_sigma - ev.F_b - refs(k)).max())
            I.make_mesh = make
            last = max(errs) if errs else None
            over = sum(e > 2.0 * refs.fresh[k] for k, e in errs.items() if k in refs.fresh)
            out.append(dict(name=name, max=max(errs.values()) if errs else float("nan"),
                            median=float(np.median(list(errs.values()))) if errs else float("nan"),
                            last=errs.get(last, float("nan")), over=int(over), n=len(errs), worst=max(errs, key=errs.get) if errs else None,
                            fails=fails, meshes=built[0], transported=m.transported, retries=m.retries,
                            steep_solves=m.steep_solves, cpu=time.process_time() - cpu0))
    return out


def tables(runs, rep, rep_archive) -> str:
    L = []
    for r in runs:
        h, c = r["head"], r["conv"]
        rows = r["rows"]
        fs = "" if h["false_steady"] is None else f", steady candidates rejected by the fresh recheck: {h['false_steady']}"
        L += [f"**`{Path(h['archive']).parent.name}/{Path(h['archive']).name}`** (stop `{h['stop']}` at t = "
              f"{h['t']:.2f} tau_m, V/V_flat = {h['v']:.4f}{fs}). Largest error over the tips of the net force "
              f"F_sigma - F_b, sigma D, against cold solves on a mesh {c['ref']:g}x finer (bulk {c['size']:.3g} D); "
              f"{'at the last record' if c.get('k') == h['n'] - 1 else 'at record ' + str(c.get('k')) + ' (the last with a row)'} "
              f"that reference differs from one {c['ref2']:g}x finer ({c['size2']:.3g} D) by "
              f"{c['diff']:.1e}:", "",
              "| record | t (tau_m) | V/V_flat | largest net force | the run's warm solve | a fresh mesh, cold |",
              "|---|---|---|---|---|---|"]
        for x in rows:
            L.append(f"| {x['k']} | {x['t']:.2f} | {x['v']:.4f} | {x['F']:.2e} | {x['warm']:.1e} | {x['fresh']:.1e} |")
        w = np.array([x["warm"] for x in rows])
        f = np.array([x["fresh"] for x in rows])
        L += ["", f"- warm: largest {w.max():.1e}, median {np.median(w):.1e}; fresh: largest {f.max():.1e}, "
              f"median {np.median(f):.1e}; records where the warm error exceeds twice the fresh one: "
              f"{int(np.sum(w > 2 * f))} of {len(w)}", ""]
    if rep:
        L += [f"**Replay of `{Path(rep_archive).parent.name}`'s accepted states**, one variant of the warm-start "
              "machinery each (same records and reference as above; a fresh model each):", "",
              "| variant | largest error | median | at the last record | worst record | records above twice the fresh "
              "error | failed | meshes built | transported | retries | steep solves | CPU (s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in rep:
            L.append(f"| {x['name']} | {x['max']:.1e} | {x['median']:.1e} | {x['last']:.1e} | {x['worst']} | "
                     f"{x['over']} of {x['n']} | {x['fails']} | {x['meshes']} | {x['transported']} | {x['retries']} | {x['steep_solves']} | "
                     f"{x['cpu']:.1f} |")
    return "\n".join(L)


def moved(spec, ref, fracs=(0.05, 0.1, 0.12, 0.14, 0.15, 0.2, 0.3, 0.5, 0.7)):
    """``ARCHIVE:RECORD``: at that record's tips X, a mesh of the run's settings built at
    ``X - f room u`` (``u`` the tips' direction of motion over the 4 records before, largest tip
    move 1) and moved to X (:func:`moved_mesh`), solved cold there, against the reference at X;
    beside it the same mesh solved at its own tips against the reference there, and its circle
    segments.  Separates the mesh's motion from the mesh itself."""
    import xarray as xr
    from elastocap.pillars.dynamics import room
    from elastocap.pillars.interface import solve_interface
    from elastocap.pillars.mesh import make_mesh, moved_mesh, tip_ring_segments

    path, rec = spec.rsplit(":", 1)
    ds = xr.open_dataset(path)
    k = int(rec) % len(ds.tau)
    X, v = ds.X.values[k], float(ds.V_over_Vflat.values[k])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        m = scene_model(archive_overrides(ds), tmp)
        s_ref = m.retry_interface.refined(ref)
        R = _net(m, X, v, s_ref)[0]
        fresh = float(np.abs(_net(m, X, v, m.retry_interface)[0] - R).max())
        rm = float(room(m.array, m.bases + X).min())
        u = X - ds.X.values[max(k - 4, 0)]
        u = u / max(float(np.max(np.linalg.norm(u, axis=1))), 1e-300)
        need = tip_ring_segments(m.array, m.bases + X, m.interface)
        for f in fracs:
            Xb = X - f * rm * u
            mb = make_mesh(m.array, Xb, m.interface, contact_sine=m.interface.layer_sine)
            mm = moved_mesh(mb, m.array, m.bases + Xb, X - Xb)
            F_b, h = m.elastic_forces(X)
            try:
                sol = solve_interface(m.array, X, h, v * m.Vflat, _cold(m.retry_interface), mesh=mm)
                e_moved = float(np.abs(np.asarray(sol.forces) - F_b - R).max())
            except Exception:  # noqa: BLE001
                e_moved = float("nan")
            F_b0, h0 = m.elastic_forces(Xb)
            sol0 = solve_interface(m.array, Xb, h0, v * m.Vflat, _cold(m.retry_interface), mesh=mb)
            e_own = float(np.abs(np.asarray(sol0.forces) - F_b0 - _net(m, Xb, v, s_ref)[0]).max())
            rows.append(dict(f=f, d=f * rm, moved=e_moved, own=e_own, segs=int(np.min(mb.ring_segments))))
    L = [f"**A mesh built elsewhere and moved to the tips** (`{Path(path).parent.name}` record {k}, t = "
         f"{float(ds.tau.values[k]):.2f} tau_m, V/V_flat = {v:.4f}; smallest room {rm:.4f} D; circle segments a fresh "
         f"mesh has there: {int(np.min(need))}; a fresh mesh's error {fresh:.1e}; errors of F_sigma - F_b, sigma D, "
         f"against the reference {ref:g}x finer):", "",
         "| built at (fraction of the room away) | distance (D) | circle segments of that mesh | moved to the tips | "
         "the same mesh at its own tips |", "|---|---|---|---|---|"]
    for x in rows:
        L.append(f"| {x['f']:.2f} | {x['d']:.4f} | {x['segs']} | {x['moved']:.1e} | {x['own']:.1e} |")
    return "\n".join(L)


def cost_table(paths) -> str:
    """Per archive (a run directory's ``*.nc`` beside its ``run.log``): stop, steps, solves, the
    simulation's CPU from the log's ``timings:`` line, CPU per accepted step and per solve."""
    import xarray as xr
    from bench_main_job import phases_of

    L = ["| run | stop | t_end (tau_m) | accepted steps | rejected steps | steady candidates rejected | interface "
         "solves | simulation CPU (s) | CPU per accepted step (s) | CPU per solve (s) | final clusters (size: count) |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in paths:
        p = Path(p)
        ds = xr.open_dataset(p)
        cpu = phases_of(p.parent / "run.log").get("simulation", (float("nan"), float("nan")))[1]
        steps, solves = int(ds["accepted_steps"]), int(ds["interface_solves"])
        ids = np.asarray(ds["cluster_id"].values[-1])
        sizes = np.bincount(np.unique(ids, return_inverse=True)[1].ravel())
        csz = ", ".join(f"{k}: {v}" for k, v in sorted(zip(*np.unique(sizes, return_counts=True))))
        fs = int(ds["rejected_false_steady"]) if "rejected_false_steady" in ds else 0
        L.append(f"| {p.parent.name} | {ds.stop_reason.values} | {float(ds.tau.values[-1]):.1f} | {steps} | "
                 f"{int(ds['rejected_steps'])} | {fs} | {solves} | {cpu:.1f} | {cpu / max(steps, 1):.3f} | "
                 f"{cpu / max(solves, 1):.4f} | {csz} |")
    return "\n".join(L)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archives", nargs="*")
    ap.add_argument("--every", type=int, default=6, help="every n-th accepted record (and the last three)")
    ap.add_argument("--ref", type=float, default=2.5, help="refinement of the reference mesh")
    ap.add_argument("--ref2", type=float, default=3.75, help="second reference level (last record)")
    ap.add_argument("--replay", default=None, help="archive whose accepted states are replayed per variant")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS, metavar="VARIANT",
                    help="replay variants (default all)")
    ap.add_argument("--doc", default=None)
    ap.add_argument("--block", default="bench_pillars_warm_error")
    ap.add_argument("--json", default=None)
    ap.add_argument("--cost", nargs="+", default=None, help="archives whose run cost is tabulated (run.log beside)")
    ap.add_argument("--no-error", action="store_true", help="only the --cost / --moved tables")
    ap.add_argument("--moved", action="append", default=[], help="ARCHIVE:RECORD, the moved-mesh probe (repeatable)")
    a = ap.parse_args(argv)
    load0, cpu0 = os.getloadavg(), time.process_time()
    runs, rep, refs_of = [], None, {}
    for p in ([] if a.no_error else a.archives):
        r, refs = along_run(p, a.every, a.ref, a.ref2)
        runs.append(r)
        refs_of[p] = refs
    if a.replay:
        if a.replay not in refs_of:
            r, refs_of[a.replay] = along_run(a.replay, a.every, a.ref, a.ref2)
        rep = replay(a.replay, a.every, refs_of[a.replay], a.variants)
    err_opts = "" if a.no_error or not a.archives else f" --every {a.every} --ref {a.ref:g} --ref2 {a.ref2:g}"
    cmd = (f"`python benchmarks/bench_pillars_warm_error.py{' ' + ' '.join(a.archives) if a.archives else ''}{err_opts}"
           f"{' --replay ' + a.replay if a.replay else ''}"
           f"{' --variants ' + ' '.join(repr(v) if ' ' in v else v for v in a.variants) if a.replay and tuple(a.variants) != VARIANTS else ''}"
           f"{' --cost ' + ' '.join(a.cost) if a.cost else ''}{''.join(' --moved ' + x for x in a.moved)}"
           f"{' --no-error' if a.no_error else ''}`")
    text = tables(runs, rep, a.replay)
    for spec in a.moved:
        text = (text + "\n\n" if text else "") + moved(spec, a.ref)
    if a.cost:
        text = (text + "\n\n" if text else "") + cost_table(a.cost)
    text += f"\n\nCPU {time.process_time() - cpu0:.0f} s, load average {load0[0]:.2f} ({cmd})."
    if a.json:
        Path(a.json).write_text(json.dumps(dict(runs=runs, replay=rep), indent=1))
    from _splice import emit

    emit(text, a.doc, a.block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
