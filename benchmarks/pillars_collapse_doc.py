"""Generated block of docs/pillars.md: the collapse volume of the vertical pillar array measured
from the dynamics against the linear-stability critical volume (issue 13, section 4).

Reads ``pillars_collapse`` archives (``python -m pipeline run +exp=pillars_collapse ...``, one per
array size, solver preset and mesh kind) and writes the block ``pillars_collapse``:

1. per archive: the collapse volume (zero of the measured growth rate) per perturbation
   amplitude with its zero-fit error, the linear critical volume (Brent) and the zero of the
   linear rate fitted on the same grid, their difference, and the largest |measured - linear|
   growth rate on the grid;
2. per archive and volume: the measured growth rates beside ``lambda_max / k_b``;
3. the published value: the collapse volume of the finest lattice-symmetric 2x2 archive, its
   error the sum of the amplitude spread, the zero-fit error and the change from the coarser
   preset (mesh).

Usage: ``python benchmarks/pillars_collapse_doc.py ARCHIVE... [--doc docs/pillars.md]``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _load(path):
    import xarray as xr

    ds = xr.open_dataset(path)
    ds.load()
    return ds


def _label(ds):
    return (f"{ds.attrs['nx']}x{ds.attrs['ny']}", str(ds.attrs.get("preset", "?")),
            f"h = {float(ds.mesh_size):g} D, P{int(ds.element_order)}", str(ds.attrs.get("mesh", "?")))


def _cmd(ds):
    p = ds.attrs.get("provenance_overrides") or ds.attrs.get("overrides")
    return str(p) if p else ""


def block(paths, stability=None) -> str:
    rows = [(p, _load(p)) for p in paths]
    lines = ["Collapse volume of the vertical array from the dynamics (`+exp=pillars_collapse`): fixed V/V_flat, "
             "the same seeded random perturbation of every tip at each amplitude, growth rate s = d ln||dX/dt||/dt "
             "fitted over t >= `exp.fit_start` while every |X| <= `exp.x_linear` "
             "(`elastocap.pillars.collapse`); collapse volume = zero of s(V) (line through two grid points on "
             "each side; its error: against the quadratic fit and the bracket's chord). Linear: the largest "
             "eigenvalue of the tip-force Jacobian of `elastocap.pillars.stability` over k_b on the same interface "
             "settings (lattice-symmetric mesh), its zero by Brent's method and fitted on the grid like the "
             "measured one. Mesh `symmetric`: the runs solve on that mesh moved with the tips; `dynamics`: on the "
             "dynamics scenes' own mesh, built at the perturbed tips.", "",
             "| pillars | preset | mesh | mesh kind | amplitude (D) | collapse V/V_flat (dynamics) | zero-fit error "
             "| linear critical V/V_flat (Brent) | linear, zero fitted on the grid | dynamics - linear (grid) "
             "| max \\|s - s_linear\\| on the grid (1/tau_m) | CPU of the runs (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    best = None
    for p, ds in rows:
        n, pre, mesh, kind = _label(ds)
        lin = float(ds.linear_critical_V_over_Vflat)
        lin_g = float(ds.linear_grid_zero_V_over_Vflat)
        for j, a in enumerate(ds.amplitude.values):
            vc = float(ds.collapse_V_over_Vflat.values[j])
            dev = ds.growth_rate.values[:, j] - ds.linear_rate.values
            dmax = float(np.nanmax(np.abs(dev))) if np.any(np.isfinite(dev)) else math.nan
            lines.append(f"| {n} | {pre} | {mesh} | {kind} | {a:g} | {vc:.5f} | "
                         f"{float(ds.collapse_fit_error.values[j]):.1e} | "
                         f"{'n/a' if not math.isfinite(lin) else f'{lin:.5f}'} | {lin_g:.5f} | {vc - lin_g:+.1e} | "
                         f"{dmax:.1e} | {float(ds.run_cpu.values[:, j].sum()):.0f} |")
    lines += ["", "Growth rates (1/tau_m) on the volume grid; `linear` = lambda_max / k_b:", "",
              "| pillars | preset | mesh kind | V/V_flat | " + " | ".join(
                  f"s, amplitude {a:g} D" for a in rows[0][1].amplitude.values) + " | linear | fit window (tau_m) |",
              "|---|---|---|---|" + "---|" * rows[0][1].sizes["amplitude"] + "---|---|"]
    for p, ds in rows:
        n, pre, mesh, kind = _label(ds)
        for i, v in enumerate(ds.volume.values):
            rs = " | ".join(f"{x:+.4f}" if math.isfinite(x) else "n/a" for x in ds.growth_rate.values[i])
            lines.append(f"| {n} | {pre} | {kind} | {v:.3f} | {rs} | {float(ds.linear_rate.values[i]):+.4f} | "
                         f"{float(ds.fit_t0.values[i, 0]):.1f}-{float(ds.fit_t1.values[i, 0]):.1f} |")
    # the published value: the 2x2 symmetric archives, finest mesh first
    sym = [ds for _, ds in rows if ds.attrs.get("mesh") == "symmetric" and ds.attrs["nx"] == 2]
    rank = {"reference": 0, "accurate": 1, "default": 2, "fast": 3}  # finest preset first
    sym.sort(key=lambda d: (rank.get(str(d.attrs.get("preset")), 9), float(d.mesh_size)))
    if sym:
        fine = sym[0]
        vcs = fine.collapse_V_over_Vflat.values
        vc = float(np.mean(vcs))
        amp_err = float(np.ptp(vcs)) if vcs.size > 1 else 0.0
        fit_err = float(np.max(fine.collapse_fit_error.values))
        mesh_err = math.nan
        if len(sym) > 1:
            mesh_err = abs(vc - float(np.mean(sym[1].collapse_V_over_Vflat.values)))
        err = amp_err + fit_err + (0.0 if math.isnan(mesh_err) else mesh_err)
        lin = float(fine.linear_critical_V_over_Vflat)
        best = (vc, err)
        lines += ["", f"**Collapse volume from the dynamics (2x2, `{fine.attrs.get('preset')}` preset, "
                  f"h = {float(fine.mesh_size):g} D): V/V_flat = {vc:.5f} +- {err:.1e}** (amplitude spread "
                  f"{amp_err:.1e} + zero fit {fit_err:.1e} + change from the "
                  f"{'coarser preset %.1e' % mesh_err if not math.isnan(mesh_err) else 'coarser preset: not run'}); "
                  f"linear-stability critical volume on the same mesh: {lin:.5f} (difference {vc - lin:+.1e})."]
        if stability is not None:
            st = _load(stability)
            vs = float(st.critical_V_over_Vflat)
            lines += ["", f"`+exp=pillars_stability` (its own static mesh, h = {float(st.mesh_size):g} D, "
                      f"P{int(st.element_order)}): critical V/V_flat = {vs:.5f}; the dynamics' value minus it: "
                      f"{vc - vs:+.1e}."]
    load = os.getloadavg()
    lines += ["", f"Generated by `python benchmarks/pillars_collapse_doc.py {' '.join(paths)}"
              f"{' --stability ' + stability if stability else ''} --doc docs/pillars.md` "
              f"(load average {load[0]:.1f}); archives made by the commands in the section above."]
    return "\n".join(lines) + "\n", best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("archives", nargs="+")
    ap.add_argument("--stability", default=None, help="a +exp=pillars_stability archive to compare with")
    ap.add_argument("--doc", default=None, help="splice the block pillars_collapse into this markdown file")
    a = ap.parse_args(argv)
    for p in a.archives + ([a.stability] if a.stability else []):
        if not os.path.exists(p):
            print(f"pillars_collapse_doc: no archive {p}", file=sys.stderr)
            return 2
    text, _ = block(a.archives, a.stability)
    print(text)
    if a.doc:
        from _splice import splice

        splice(a.doc, "pillars_collapse", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
