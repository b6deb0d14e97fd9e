"""The reproduction report: every claim of the paper a scene covers, the paper's value and ours.

``python -m pipeline report`` regenerates ``docs/reproduction.md``.  No number in it is typed
by hand: the paper's values come from ``data/reference/*.yaml``, ours from archives, and the
archives from running (or reusing, by config hash) the scenes the claims name.

A claim is registered in a few lines::

    claim("derived.hinge_stiffness_dimensionless", "dimensionless hinge stiffness k_b",
          scene="params", extract=variable("k_b"))

``"derived.hinge_stiffness_dimensionless"`` is entry ``hinge_stiffness_dimensionless`` of
``data/reference/derived.yaml``; ``extract`` takes the archive's dataset (and, if it takes a
second argument, its provenance) and returns our value (a float, or a pint quantity, compared
in the reference's units); ``overrides`` (optional) are the Hydra overrides of the run.
Claims are collected from :data:`CLAIMS` here and from a ``CLAIMS`` list in any scene module.

A reference entry (``data/reference/<file>.yaml``; other fields are ignored here)::

    hinge_stiffness_dimensionless:
      value: 13.5               # a number, or a quantity string "22.5 ms"
      units: dimensionless      # optional: pint units of a numeric value
      source: "Sec. II.C (k_b ~ 13.5)"
      tolerance: 0.004          # see below

``tolerance`` is relative when a number (``0.004``) or a percentage (``"1%"``); absolute when a
quantity (``"0.5 ms"``, or ``{abs: 0.5}``); order of magnitude when ``"N decades"`` (our value
within N decades: |log10(ours/paper)| <= N) or ``"factor F"``.  ``{rel: x}``, ``{decades: n}``
and ``{factor: x}`` are accepted too.
"""

from __future__ import annotations

import importlib
import inspect
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from pipeline.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
from pipeline.compose import data_dir as _data_dir, docs_dir as _docs_dir  # noqa: E402 - source tree or wheel

REFERENCE_DIR = _data_dir("reference")
REPORT_PATH = _docs_dir("reproduction.md")
RUNS_ROOT = Path("runs/report")  # outside the sweep trees: globbing runs/sweeps finds sweeps only
#: sweep id under which the report's own runs live: runs/report/<scene>/report/<hash>/
REPORT_SWEEP_ID = "report"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and how we check it."""

    ref: str  #: "<file>.<entry>" in data/reference
    text: str  #: what is claimed, in words
    scene: str
    extract: Callable[..., Any]  #: (dataset) -> float or pint.Quantity
    overrides: tuple = ()  #: Hydra overrides of the run (besides +exp=scene)

    @property
    def run_overrides(self) -> list[str]:
        from pipeline.sweep import scene_override

        return [scene_override(self.scene), *self.overrides]


CLAIMS: dict[str, Claim] = {}


def claim(ref: str, text: str, scene: str, extract: Callable[..., Any], overrides: Sequence[str] = ()) -> Claim:
    """Register a claim (see the module docstring); returns it."""
    if "." not in ref:
        raise ValueError(f"claim reference {ref!r}: expected '<file>.<entry>'")
    c = Claim(ref, text, scene, extract, tuple(overrides))
    CLAIMS[ref] = c
    return c


def variable(name: str) -> Callable[[Any], Any]:
    """Extractor: the scalar variable ``name`` with its ``units`` attribute, as a pint quantity."""

    def extract(ds):
        from pipeline.units import Q_

        if name not in ds.variables:
            raise KeyError(f"the archive has no variable {name!r}")
        da = ds[name]
        if da.size != 1:
            raise ValueError(f"{name} is not a scalar (shape {dict(da.sizes)})")
        units = str(da.attrs.get("units", "1"))
        return Q_(float(da.values), "" if units in ("1", "") else units)

    extract.__name__ = f"variable_{name}"
    return extract


# ----------------------------------------------------------------------------------------
# The claims whose scenes exist.  Others: add claim(...) here or a CLAIMS list in your scene.
# ----------------------------------------------------------------------------------------

_PILLARS = ("material=epoxy_ethanol", "geometry=pillars")
# Appendix D's AFM fibre (R = 1.5 um, L = 9 um, E = 1 GPa); D = 10 um only keeps 2R < D valid
# and enters none of k_p, c1/c2.
_AFM_FIBRE = (*_PILLARS, "geometry.R=1.5 um", "geometry.L=9 um", "geometry.D=10 um", "material.E=1 GPa")

claim("derived.hinge_stiffness_dimensionless", "dimensionless hinge stiffness k_b of the PDMS lamellae",
      "params", variable("k_b"))
claim("derived.hinge_constant", "hinge constant k per unit depth of the PDMS lamellae", "params", variable("k"))
claim("derived.relaxation_time_lamellae", "mechanical relaxation time tau_m of PDMS (loss tangent)", "params",
      variable("tau_m"))
claim("derived.bond_number_lamellae", "Bond number of the lamellae, rho g D^2 / sigma", "params", variable("Bo"))
claim("derived.viscous_to_capillary_moment_ratio", "viscous over capillary moment M_mu/M_sigma at 1 rad/s",
      "params", variable("M_mu_over_M_sigma"))
claim("derived.critical_buckling_length", "critical buckling length of a PDMS lamella", "params",
      variable("L_crit"))
claim("derived.bond_number_pillars", "Bond number of the pillar array", "params", variable("Bo"), _PILLARS)
claim("derived.pillar_relaxation_time", "relaxation time tau_m = c1/k of epoxy (AFM hysteresis)", "params",
      variable("tau_m"), _PILLARS)
claim("derived.darcy_time", "Darcy time for the liquid in a 100 um pillar patch", "params", variable("tau_f"),
      _PILLARS)
claim("derived.pillar_bending_stiffness_afm_fibre", "bending stiffness 3 EI/L^3 of the AFM fibre", "params",
      variable("k_p"), _AFM_FIBRE)
claim("derived.damping_ratio_internal_to_external", "viscoelastic over viscous (Lamb) drag c1/c2, AFM fibre",
      "params", variable("c1_over_c2"), _AFM_FIBRE)


def all_claims() -> list[Claim]:
    """The claims registered here and in scene modules (``CLAIMS = [claim(...), ...]``)."""
    from pipeline import scenes

    out = dict(CLAIMS)
    for name in scenes.available():
        try:
            mod = importlib.import_module(f"pipeline.scenes.{name}")
        except ImportError as err:
            print(f"warning: scene {name} cannot be imported ({err}); its claims are left out", file=sys.stderr)
            continue
        for c in getattr(mod, "CLAIMS", ()) or ():
            out[c.ref] = c
    return list(out.values())


# ----------------------------------------------------------------------------------------
# Reference values and their comparison
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Reference:
    value: Any  #: float or pint.Quantity
    source: str
    tolerance: dict  #: {"rel": x} | {"abs": Quantity or float} | {"decades": n}
    shown: str  #: the value as written in the YAML, with its units


def _quantity(text: Any, where: str, units: Optional[str] = None):
    from pipeline.units import Q_

    if isinstance(text, bool) or text is None:
        raise ConfigError(f"{where}: expected a number or a quantity, got {text!r}")
    try:
        if isinstance(text, (int, float)):
            q = Q_(float(text), "" if units in (None, "", "1", "dimensionless") else units)
        else:
            q = Q_(str(text))
            if units not in (None, "", "1", "dimensionless"):
                q = q * Q_(1.0, units)
    except Exception:  # noqa: BLE001 - pint raises several types
        raise ConfigError(f"{where}: {text!r} {units or ''} is neither a number nor a quantity with units") from None
    return float(q.to("").magnitude) if q.dimensionless else q


def _tolerance(raw: Any, where: str) -> dict:
    """Parse a tolerance (module docstring); ``"N decades"`` and ``"factor F"`` are order-of-magnitude."""
    import re

    if raw is None:
        raise ConfigError(f"{where}.tolerance: missing (a relative number, '5%', a quantity, 'N decades' or 'factor F')")
    if isinstance(raw, dict):
        if len(raw) != 1 or next(iter(raw)) not in ("rel", "abs", "factor", "decades"):
            raise ConfigError(f"{where}.tolerance: expected one of {{rel: x}}, {{abs: x}}, {{decades: n}}, "
                              f"{{factor: x}}, got {raw!r}")
        k, v = next(iter(raw.items()))
        if k == "abs":
            return {"abs": _quantity(v, f"{where}.tolerance.abs")}
        v = float(v)
        return {"decades": math.log10(v)} if k == "factor" else {k: v}
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return {"rel": float(raw)}
    text = str(raw).strip()
    if text.endswith("%"):
        return {"rel": float(text[:-1]) / 100}
    m = re.fullmatch(r"([0-9.eE+-]+)\s*decades?", text)
    if m:
        return {"decades": float(m.group(1))}
    m = re.fullmatch(r"(?:factor|x|×)\s*([0-9.eE+-]+)", text.lower())
    if m:
        return {"decades": math.log10(float(m.group(1)))}
    return {"abs": _quantity(text, f"{where}.tolerance")}


def load_references(reference_dir: Path = REFERENCE_DIR) -> dict[str, dict]:
    """The raw entries of ``reference_dir/*.yaml``, as ``{"<file>.<entry>": {...}}``.

    Entries are parsed per claim (:func:`parse_reference`), so that one malformed entry in a
    file costs only the claims that use it.
    """
    import yaml

    out: dict[str, dict] = {}
    for path in sorted(Path(reference_dir).glob("*.yaml")):
        data = yaml.safe_load(path.read_text()) or {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping of entries, got {type(data).__name__}")
        for key, entry in data.items():
            out[f"{path.stem}.{key}"] = entry if isinstance(entry, dict) else {"_malformed": entry}
    return out


def parse_reference(ref: str, entry: dict) -> Reference:
    """One reference entry: ``value`` (number or quantity), optional ``units``, ``source``, ``tolerance``."""
    where = f"data/reference/{ref.split('.', 1)[0]}.yaml: {ref.split('.', 1)[1]}"
    if "value" not in entry:
        raise ConfigError(f"{where}: expected a mapping with value, source and tolerance")
    units = entry.get("units")
    value = _quantity(entry["value"], f"{where}.value", units)
    raw = entry["value"]
    shown = (f"{raw:.4g}" if isinstance(raw, (int, float)) and not isinstance(raw, bool) else str(raw)) + (
        f" {units}" if units not in (None, "", "1", "dimensionless") else "")
    return Reference(value=value, source=str(entry.get("source", "")), tolerance=_tolerance(entry.get("tolerance"), where),
                     shown=shown)


def _magnitudes(ours: Any, ref: Reference) -> tuple[float, float, str]:
    """(ours, paper, units) in the reference's units."""
    import pint

    if isinstance(ref.value, pint.Quantity):
        unit = ref.value.units
        if not isinstance(ours, pint.Quantity):
            raise ConfigError(f"our value {ours!r} has no units; the reference is {ref.shown!r}")
        return float(ours.to(unit).magnitude), float(ref.value.magnitude), f"{unit:~P}"
    if isinstance(ours, pint.Quantity):
        return float(ours.to("").magnitude), float(ref.value), ""
    return float(ours), float(ref.value), ""


def compare(ours: Any, ref: Reference) -> dict:
    """Difference of our value from the reference, and whether it is within tolerance."""
    import pint

    o, p, unit = _magnitudes(ours, ref)
    diff = o - p
    rel = diff / abs(p) if p != 0 else math.inf if diff else 0.0
    (kind, tol), = ref.tolerance.items()
    if kind == "rel":
        ok, shown = abs(rel) <= tol, f"{tol * 100:.3g}%"
    elif kind == "abs":
        t = float(tol.to(unit).magnitude) if isinstance(tol, pint.Quantity) and unit else float(
            tol.magnitude if isinstance(tol, pint.Quantity) else tol)
        ok, shown = abs(diff) <= t, f"± {t:.3g} {unit}".strip()
    else:
        ratio = o / p if p != 0 else math.inf
        ok = ratio > 0 and abs(math.log10(ratio)) <= tol + 1e-12
        shown = f"{tol:g} decade{'s' if tol != 1 else ''}"
    return {"ours": o, "paper": p, "unit": unit, "diff": diff, "rel": rel, "ok": bool(ok), "tolerance": shown,
            "ratio": o / p if p else math.nan}


# ----------------------------------------------------------------------------------------
# Building the report
# ----------------------------------------------------------------------------------------

@dataclass
class Row:
    claim: Claim
    reference: Optional[Reference] = None
    result: Optional[dict] = None
    archive: str = ""
    content_hash: str = ""
    status: str = ""  #: "agrees", "differs", or why there is no comparison
    reused: bool = False
    extra: dict = field(default_factory=dict)


def _call_extract(c: Claim, ds, prov):
    n = len(inspect.signature(c.extract).parameters)
    return c.extract(ds, prov) if n >= 2 else c.extract(ds)


def build(claims: Optional[Sequence[Claim]] = None, reference_dir: Path = REFERENCE_DIR,
          runs_root: Path = RUNS_ROOT, force: bool = False, address: Optional[str] = None,
          n_workers: Optional[int] = None, progress: Optional[bool] = None) -> list[Row]:
    """Run or reuse the scenes of ``claims`` and compare each with its reference value."""
    from pipeline.archive import open_archive
    from pipeline.sweep import RunSpec, execute_specs, scene_override

    claims = list(all_claims() if claims is None else claims)
    raw_refs = load_references(reference_dir) if Path(reference_dir).is_dir() else {}
    runs_root = Path(runs_root).resolve()
    keys = list(dict.fromkeys((c.scene, c.overrides) for c in claims))
    specs = [RunSpec(i, ("figures=false", scene_override(scene), *ovr), {}, str(runs_root / scene / REPORT_SWEEP_ID),
                     str(runs_root), force) for i, (scene, ovr) in enumerate(keys)]
    records = execute_specs(specs, address=address, n_workers=n_workers, precheck=True, progress=progress,
                            desc="report runs") if specs else []
    by_key = dict(zip(keys, records))
    rows = []
    for c in claims:
        row = Row(c)
        ref_error = ""
        if c.ref in raw_refs:
            try:
                row.reference = parse_reference(c.ref, raw_refs[c.ref])
            except ConfigError as err:
                ref_error = f"bad reference entry: {err}"
        rec = by_key[(c.scene, c.overrides)]
        row.archive, row.content_hash, row.reused = rec.archive, rec.content_hash, rec.status == "skipped"
        if not rec.ok:
            row.status = f"run {rec.status}: {rec.error}"
        else:
            try:
                ds, prov = open_archive(rec.archive)
                ours = _call_extract(c, ds, prov)
            except Exception as err:  # noqa: BLE001 - one bad extractor must not hide the others
                row.status = f"extraction failed: {type(err).__name__}: {err}"
            else:
                row.extra["ours_raw"] = ours
                if ref_error:
                    row.status = ref_error
                elif row.reference is None:
                    row.status = f"no reference entry {c.ref.split('.', 1)[1]!r} in data/reference/{c.ref.split('.', 1)[0]}.yaml"
                else:
                    try:
                        row.result = compare(ours, row.reference)
                        row.status = "agrees" if row.result["ok"] else "differs"
                    except (ConfigError, ValueError, TypeError) as err:
                        row.status = f"not comparable: {err}"
                    except Exception as err:  # noqa: BLE001 - pint DimensionalityError etc.
                        row.status = f"not comparable: {type(err).__name__}: {err}"
        rows.append(row)
    return rows


def _fmt(v: float) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.4g}"


def _ours_shown(row: Row) -> str:
    import pint

    if row.result is not None:
        return f"{_fmt(row.result['ours'])} {row.result['unit']}".strip()
    raw = row.extra.get("ours_raw")
    if isinstance(raw, pint.Quantity):
        return f"{raw.magnitude:.4g} {raw.units:~P}".strip()
    return _fmt(float(raw)) if raw is not None else "—"


def render(rows: Sequence[Row], relative_to: Optional[Path] = None) -> str:
    """The markdown of docs/reproduction.md (archive paths relative to ``relative_to``, default: cwd)."""
    from pipeline.archive import git_state

    relative_to = Path.cwd() if relative_to is None else relative_to
    commit, dirty = git_state()
    lines = [
        "# Reproduction report",
        "",
        "Generated by `python -m pipeline report`; do not edit by hand. Paper values and sources come from",
        "`data/reference/*.yaml`, our values from the archives listed (re-created with the scene and",
        "overrides given, or reused by config hash). Difference = ours - paper, relative to the paper's value.",
        "",
        f"Code: commit `{commit[:12]}`{' (with uncommitted changes)' if dirty else ''}.",
        "",
        "| claim | paper | source | ours | difference | tolerance | verdict | archive (content hash) | scene, overrides |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    counts: dict[str, int] = {}
    for r in rows:
        ref = r.reference
        paper = ref.shown if ref else "—"
        src = (ref.source if ref else "").replace("|", "\\|")
        if r.result:
            diff = f"{_fmt(r.result['diff'])} {r.result['unit']} ({r.result['rel'] * 100:+.3g}%)".replace("  ", " ")
            if "decade" in r.result["tolerance"]:
                diff += f"; ratio {_fmt(r.result['ratio'])}"
            tol = r.result["tolerance"]
        else:
            diff, tol = "—", "—"
        verdict = r.status if r.status in ("agrees", "differs") else f"not compared: {r.status}"
        counts[r.status if r.status in ("agrees", "differs") else "not compared"] = counts.get(
            r.status if r.status in ("agrees", "differs") else "not compared", 0) + 1
        arch = "—"
        if r.archive:
            try:
                shown = Path(r.archive).resolve().relative_to(Path(relative_to).resolve())
            except ValueError:
                shown = Path(r.archive)
            arch = f"`{shown}` (`{r.content_hash[:12]}`)"
        ovr = " ".join(r.claim.overrides)
        scene = f"`{r.claim.scene}`" + (f", `{ovr}`" if ovr else "")
        lines.append(f"| {r.claim.text.replace('|', '/')} | {paper} | {src} | {_ours_shown(r)} | {diff} | {tol} | "
                     f"{verdict.replace('|', '/')} | {arch} | {scene} |")
    words = {"agrees": "agree", "differs": "differ", "not compared": "not compared"}
    lines += ["", "Summary: " + ", ".join(f"{counts[k]} {words[k]}" for k in words if k in counts)
              + f" (of {len(rows)} claims).", ""]
    return "\n".join(lines)


def write_report(rows: Sequence[Row], path: Path = REPORT_PATH, figures: Optional[Sequence[dict]] = None) -> Path:
    """Write :func:`render` of ``rows`` (and :func:`render_figures` of ``figures`` when given)."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    text = render(rows)
    if figures:
        text += "\n" + render_figures(figures)
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


# ----------------------------------------------------------------------------------------
# The paper's figures, with the paper's hinge and with the corrected one, side by side
# ----------------------------------------------------------------------------------------

#: the two hinges compared: Eq. k as printed (shear coefficient multiplying, k_b = 13.48, what
#: reproduces the paper exactly) and the corrected one (the default, k_b = 13.24; docs/errata E1)
HINGES: tuple = (("paper (model.hinge_shear=paper)", ("model.hinge_shear=paper",)),
                 ("corrected (default)", ()))


@dataclass(frozen=True)
class FigureItem:
    """One panel of a paper figure: what the paper shows and how to read ours off an archive."""

    figure: str  #: "Fig. 4(a-c), V/d = 0.80"
    paper: str  #: what the paper shows, in words
    scene: str
    extract: Callable[[Any], str]  #: (dataset) -> short text of our outcome
    overrides: tuple = ()


def _stability_text(ds) -> str:
    names = [str(r) for r in ds.route_name.values]
    i = names.index("model")
    return (f"k_b = {float(ds['k_b'].values):.4g}: unstable for V/d in ({float(ds['V_lower_over_d'].values[i]):.4f}, "
            f"{float(ds['V_star_over_d'].values[i]):.4f})")


def _bifurcation_text(ds) -> str:
    return (f"V*/d = {float(ds['V_star_over_d'].values):.5f}, phi ~ (V* - V)^{float(ds['fit_exponent'].values):.4f}")


def _dynamics_text(ds, prov) -> str:
    from pipeline.stages.bundles import summary_row

    import numpy as np

    ds.attrs["scene"] = prov.scene
    r = summary_row(ds)
    text = (f"largest transient bundle {r['largest']}; final sizes {r['hist_final']} "
            f"({r['status']} at {r['t_stop']:.4g} tau_m)")
    if prov.scene == "controlled" and np.isfinite(r["t_first_4"]):
        text += f"; first quadrimer at {r['t_first_4']:.4g}"
    if prov.scene == "drying_random":
        text += f"; peak counts {r['hist_peak']}; pattern set at {r['pattern_t']:.4g}"
    if "eps" in ds:
        text += f"; {r.get('cells_dry')} of {r['N']} cells dry"
    return text


FIGURES: list[FigureItem] = [
    FigureItem("Fig. 3(a)", "unstable for V/d in (0.507, 0.939)", "stability", _stability_text),
    FigureItem("Fig. 3(b)", "supercritical, phi ~ sqrt(V* - V), V* = 0.9393 d", "bifurcation", _bifurcation_text),
    *[FigureItem(f"Fig. 4, V/d = {v:.2f}", what, "controlled", _dynamics_text, (f"exp.V_over_d={v}",))
      for v, what in ((0.95, "stays vertical"), (0.92, "dimers, then quadrimers right after; at rest"),
                      (0.80, "dimers persist for a while, then quadrimers"), (0.70, "dimers stay"),
                      (0.40, "stays vertical"))],
    FigureItem("Fig. 5(a-b)", "dimer then quadrimer fronts from the defect; largest bundle 4; bundles separate, "
               "array ends vertical", "drying", _dynamics_text),
    FigureItem("Fig. 5(c-d)", "irregular bundles of 2-5 (3 and 5 among them), dimers dominate early; they "
               "separate as the liquid evaporates", "drying_random", _dynamics_text),
]


def build_figures(items: Optional[Sequence[FigureItem]] = None, runs_root: Path = RUNS_ROOT, force: bool = False,
                  address: Optional[str] = None, n_workers: Optional[int] = None,
                  progress: Optional[bool] = None) -> list[dict]:
    """Run or reuse every item of :data:`FIGURES` with each hinge of :data:`HINGES`.

    Returns one dict per item: ``{"item", "cells": [(text, archive, content hash), ...]}`` in the
    order of HINGES (text is the failure when a run failed).
    """
    from pipeline.archive import open_archive
    from pipeline.sweep import RunSpec, execute_specs, scene_override

    items = list(FIGURES if items is None else items)
    runs_root = Path(runs_root).resolve()
    keys = list(dict.fromkeys((it.scene, it.overrides + h) for it in items for _, h in HINGES))
    specs = [RunSpec(i, ("figures=false", scene_override(scene), *ovr), {}, str(runs_root / scene / REPORT_SWEEP_ID),
                     str(runs_root), force) for i, (scene, ovr) in enumerate(keys)]
    records = execute_specs(specs, address=address, n_workers=n_workers, precheck=True, progress=progress,
                            desc="report figure runs") if specs else []
    by_key = dict(zip(keys, records))
    out = []
    for it in items:
        cells = []
        for _, h in HINGES:
            rec = by_key[(it.scene, it.overrides + h)]
            if not rec.ok:
                cells.append((f"run {rec.status}: {rec.error}", rec.archive, rec.content_hash))
                continue
            try:
                ds, prov = open_archive(rec.archive)
                n = len(inspect.signature(it.extract).parameters)
                text = it.extract(ds, prov) if n >= 2 else it.extract(ds)
            except Exception as err:  # noqa: BLE001 - one bad extractor must not hide the others
                text = f"extraction failed: {type(err).__name__}: {err}"
            cells.append((text, rec.archive, rec.content_hash))
        out.append({"item": it, "cells": cells})
    return out


def render_figures(fig_rows: Sequence[dict], relative_to: Optional[Path] = None) -> str:
    """Markdown section: each paper figure with the paper's hinge and the corrected one."""
    relative_to = Path.cwd() if relative_to is None else relative_to
    lines = ["## The paper's figures: the paper's hinge and the corrected one", "",
             "Every lamella figure of the paper run twice: with Eq. (k) as printed (`model.hinge_shear=paper`, "
             "which reproduces the paper exactly; add it to any run) and with the corrected hinge (the default; "
             "the shear coefficient divides, docs/errata/derived-and-elastica.md E1).  Bundles by the geometric "
             "rule of `elastocap/lamellae/bundles.py`; the last column says whether the outcome changes.", "",
             "| figure | paper | " + " | ".join(name for name, _ in HINGES) + " | changes | archives |",
             "|---|---|" + "---|" * len(HINGES) + "---|---|"]

    def shown(path):
        try:
            return str(Path(path).resolve().relative_to(Path(relative_to).resolve()))
        except ValueError:
            return str(path)

    for r in fig_rows:
        it, cells = r["item"], r["cells"]
        texts = [c[0].replace("|", "/") for c in cells]
        same = "no" if len(set(texts)) == 1 else "**yes**"
        arch = "; ".join(f"`{shown(c[1])}` (`{c[2][:12]}`)" for c in cells if c[1])
        ovr = " ".join(it.overrides)
        lines.append(f"| {it.figure} (`{it.scene}`{', `' + ovr + '`' if ovr else ''}) | {it.paper} | "
                     + " | ".join(texts) + f" | {same} | {arch} |")
    return "\n".join(lines + [""])
