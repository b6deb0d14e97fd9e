"""``python -m pipeline report [options]``: regenerate docs/reproduction.md.

Runs (or reuses, by config hash) every scene a registered claim needs, compares our values
with ``data/reference/*.yaml`` and writes the table (see :mod:`pipeline.report`).

``--out PATH``              the markdown file (default: docs/reproduction.md)
``--reference DIR``         the reference values (default: data/reference)
``--root DIR``              where runs are looked for and written (default: runs/report, outside the sweep trees)
``--claims A,B``            only these claims (e.g. params.k_b)
``--force``                 rerun the scenes even if complete archives exist
``--list``                  list the registered claims, run nothing
``--no-figures``            leave out the paper's figures with both hinges (their runs take minutes;
                            also left out with ``--claims``)
``dask.address=...``, ``dask.n_workers=N``  as for ``python -m pipeline sweep``

Exits 0 when every claim was compared (agreeing or not), 1 when some could not be.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.errors import ConfigError


def main(argv: list[str]) -> int:
    from pipeline import report
    from pipeline.commands.sweep import parse as parse_sweep_args

    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    opts = {"out": report.REPORT_PATH, "reference": report.REFERENCE_DIR, "claims": None, "list": False,
            "figures": True}
    rest, i = [], 0
    while i < len(argv):
        a = argv[i]
        key = a[2:].split("=", 1)[0] if a.startswith("--") else None
        if key in ("out", "reference", "claims"):
            if "=" in a:
                val = a.split("=", 1)[1]
            elif i + 1 < len(argv):
                val, i = argv[i + 1], i + 1
            else:
                raise ConfigError(f"{a}: needs a value")
            opts[key] = val
        elif a == "--list":
            opts["list"] = True
        elif a == "--no-figures":
            opts["figures"] = False
        else:
            rest.append(a)
        i += 1
    sw = parse_sweep_args(rest)
    if not any(a == "--root" or a.startswith("--root=") for a in rest):
        sw["root"] = str(report.RUNS_ROOT)  # the report's runs live outside the sweep trees
    if sw["overrides"] or sw["dry_run"] or sw["sweep_id"]:
        raise ConfigError(f"report: unexpected arguments {sw['overrides'] or rest}; see python -m pipeline report --help")
    claims = report.all_claims()
    if opts["claims"]:
        want = [c.strip() for c in str(opts["claims"]).split(",") if c.strip()]
        known = {c.ref: c for c in claims}
        unknown = [w for w in want if w not in known]
        if unknown:
            raise ConfigError(f"--claims: unknown claim {unknown[0]!r}; registered: {', '.join(sorted(known))}")
        claims = [known[w] for w in want]
    if opts["list"]:
        for c in claims:
            print(f"{c.ref:28s} {c.scene:12s} {' '.join(c.overrides):40s} {c.text}")
        return 0
    rows = report.build(claims, reference_dir=Path(opts["reference"]), runs_root=Path(sw["root"]),
                        force=sw["force"], address=sw["address"], n_workers=sw["n_workers"])
    figs = None
    if opts["figures"] and not opts["claims"]:
        figs = report.build_figures(runs_root=Path(sw["root"]), force=sw["force"], address=sw["address"],
                                    n_workers=sw["n_workers"])
    path = report.write_report(rows, Path(opts["out"]), figs)
    bad = [r for r in rows if r.status not in ("agrees", "differs")]
    for r in bad:
        print(f"  {r.claim.ref}: {r.status}", file=sys.stderr)
    n_ok = sum(r.status == "agrees" for r in rows)
    n_diff = sum(r.status == "differs" for r in rows)
    print(f"report: {len(rows)} claims: {n_ok} agree, {n_diff} differ, {len(bad)} not compared; "
          f"{sum(r.reused for r in rows)} archives reused")
    print(path)
    return 1 if bad else 0
