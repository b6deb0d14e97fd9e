"""The reproduction report: the claim registry, reference values and tolerances, reuse by
config hash, and the markdown it writes (no number typed by hand)."""

import math
from pathlib import Path

import pytest

from pipeline import report
from pipeline.errors import ConfigError
from pipeline.units import Q_

ROOT = Path(__file__).resolve().parents[2]


def ref(value, tolerance, units=None):
    entry = {"value": value, "source": "test", "tolerance": tolerance}
    if units:
        entry["units"] = units
    return report.parse_reference("test.x", entry)


@pytest.mark.parametrize("tolerance, ours, ok", [
    (0.01, 13.6, True), (0.01, 13.7, False),             # relative
    ("1%", 13.6, True), ("0.5%", 13.6, False),          # percentage
    ("1 decades", 130.0, True), ("1 decade", 136.0, False),  # order of magnitude
    ("factor 3", 40.0, True), ("factor 3", 41.0, False),
    ({"abs": 0.2}, 13.65, True), ({"abs": 0.2}, 13.75, False),
])
def test_tolerances(tolerance, ours, ok):
    r = report.compare(ours, ref(13.5, tolerance))
    assert r["ok"] is ok
    assert r["diff"] == pytest.approx(ours - 13.5) and r["rel"] == pytest.approx((ours - 13.5) / 13.5)


def test_units_are_converted_to_the_reference_units():
    r = report.compare(Q_(0.0225, "s"), ref(22.5, 0.001, units="ms"))
    assert r["ok"] and r["unit"] == "ms" and r["ours"] == pytest.approx(22.5)
    r = report.compare(Q_(2.3, "ms"), ref("2 ms", "0.5 ms"))
    assert r["ok"] and r["tolerance"] == "± 0.5 ms"
    assert not report.compare(Q_(2.6, "ms"), ref("2 ms", "0.5 ms"))["ok"]
    assert report.compare(Q_(3.0, ""), ref(3.0, 1e-9))["ok"]  # dimensionless quantity vs number
    with pytest.raises(ConfigError, match="has no units"):
        report.compare(22.5, ref(22.5, 0.01, units="ms"))
    with pytest.raises(ConfigError, match="tolerance: missing"):
        report.parse_reference("t.x", {"value": 1.0})
    with pytest.raises(ConfigError, match="not a quantity|neither a number"):
        report.parse_reference("t.x", {"value": "abc", "tolerance": 0.1})


def test_every_registered_claim_has_its_scene_and_reference_entry():
    from pipeline import scenes

    claims = report.all_claims()
    assert len(claims) >= 8
    refs = report.load_references()
    for c in claims:
        assert c.scene in scenes.available(), c.ref
        assert c.ref in refs, f"{c.ref}: no entry in data/reference/{c.ref.split('.')[0]}.yaml"
        r = report.parse_reference(c.ref, refs[c.ref])
        assert r.source and r.tolerance


def test_build_runs_once_then_reuses_and_renders_our_values(tmp_path):
    from pipeline.compose import compose
    from pipeline.config import physical_inputs
    from pipeline.params import derive

    (tmp_path / "ref").mkdir()
    (tmp_path / "ref" / "t.yaml").write_text(
        "kb:\n  value: 13.5\n  source: 'Sec. II.C'\n  tolerance: 0.5\n"
        "tau:\n  value: 22.5\n  units: ms\n  source: 'Appendix C'\n  tolerance: 0.001\n"
        "bo:\n  value: 1.0e-5\n  source: 'Sec. II.B'\n  tolerance: '1 decade'\n"
        "far:\n  value: 1.0e+3\n  source: 'made up'\n  tolerance: 0.01\n")
    claims = [report.Claim("t.kb", "k_b", "params", report.variable("k_b")),
              report.Claim("t.tau", "tau_m", "params", report.variable("tau_m")),
              report.Claim("t.bo", "Bond number of the pillars", "params", report.variable("Bo"),
                           ("material=epoxy_ethanol", "geometry=pillars")),
              report.Claim("t.far", "k_b again, against a wrong value", "params", report.variable("k_b")),
              report.Claim("t.missing", "no reference", "params", report.variable("k_b")),
              report.Claim("t.kb", "bad extractor", "params", report.variable("no_such_variable"))]
    rows = report.build(claims, reference_dir=tmp_path / "ref", runs_root=tmp_path / "runs", n_workers=0,
                        progress=False)
    assert [r.status for r in rows[:4]] == ["agrees", "agrees", "agrees", "differs"]
    assert rows[4].status.startswith("no reference entry 'missing' in data/reference/t.yaml")
    assert rows[5].status.startswith("extraction failed") and "no_such_variable" in rows[5].status
    assert not any(r.reused for r in rows)
    # our values are the pipeline's own, from the archives
    lam = {r.key: r.value for r in derive(physical_inputs(compose(["+exp=params"])))}
    pil = {r.key: r.value for r in derive(physical_inputs(compose(["+exp=params", "material=epoxy_ethanol",
                                                                   "geometry=pillars"])))}
    assert rows[0].result["ours"] == pytest.approx(float(lam["k_b"].magnitude), rel=1e-12)
    assert rows[1].result["ours"] == pytest.approx(float(lam["tau_m"].to("ms").magnitude), rel=1e-12)
    assert rows[2].result["ours"] == pytest.approx(float(pil["Bo"].magnitude), rel=1e-12)
    assert rows[0].archive == rows[1].archive != rows[2].archive  # one run per scene + overrides
    assert len(list((tmp_path / "runs" / "params" / "report").iterdir())) == 2
    md = report.render(rows, relative_to=tmp_path)
    line = next(ln for ln in md.splitlines() if ln.startswith("| k_b |"))
    assert f"| {rows[0].result['ours']:.4g} |" in line and "| 13.5 |" in line and "| Sec. II.C |" in line
    assert "`runs/params/report/" in line and rows[0].content_hash[:12] in line
    assert "differs" in md and "1 decade" in md and "Summary: 3 agree, 1 differ, 2 not compared" in md
    # again: nothing runs, the same archives are used
    again = report.build(claims, reference_dir=tmp_path / "ref", runs_root=tmp_path / "runs", n_workers=0,
                        progress=False)
    assert all(r.reused for r in again) and [r.archive for r in again] == [r.archive for r in rows]


def test_cli_report_writes_the_markdown(tmp_path, capsys):
    from pipeline.__main__ import main

    out = tmp_path / "reproduction.md"
    code = main(["report", "--claims", "derived.relaxation_time_lamellae,derived.bond_number_lamellae",
                 "--out", str(out), "--root", str(tmp_path / "runs"), "dask.n_workers=0"])
    text = out.read_text()
    stdout = capsys.readouterr().out
    assert code == 0 and stdout.strip().splitlines()[-1] == str(out)
    assert "report: 2 claims" in stdout
    assert text.startswith("# Reproduction report") and "do not edit by hand" in text
    assert text.count("\n| ") == 3  # header + two claims
    assert main(["report", "--claims", "derived.nope", "--out", str(out)]) == 2
    assert "unknown claim 'derived.nope'" in capsys.readouterr().err
    assert main(["report", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(c.ref in listed for c in report.all_claims())


def test_claim_registration_is_a_few_lines():
    before = dict(report.CLAIMS)
    try:
        c = report.claim("derived.x_test", "a test claim", "params", report.variable("k_b"), ["seed=1"])
        assert report.CLAIMS["derived.x_test"] is c and c.run_overrides == ["+exp=params", "seed=1"]
        with pytest.raises(ValueError, match="expected '<file>.<entry>'"):
            report.claim("nodot", "x", "params", report.variable("k_b"))
    finally:
        report.CLAIMS.clear()
        report.CLAIMS.update(before)
    assert math.isfinite(report.compare(1.0, ref(1.0, 0.1))["rel"])
