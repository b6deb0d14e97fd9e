"""docs/errata/lamellae.md sections 7-10 quote their numbers from a generated table; it must stay the
generator's output (benchmarks/lamellae_thresholds.py), so that a change of the physics core that moves a
threshold cannot leave a stale number in the errata."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_lamellae_thresholds_block_is_the_generated_one():
    spec = importlib.util.spec_from_file_location(
        "lamellae_thresholds", ROOT / "benchmarks" / "lamellae_thresholds.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    doc = (ROOT / "docs" / "errata" / "lamellae.md").read_text()
    block = doc.split("<!-- BEGIN GENERATED: lamellae_thresholds -->\n", 1)[1].split(
        "\n<!-- END GENERATED", 1)[0]
    assert block == mod.table()
    # the prose cites rows by tag: every cited tag exists in the table
    import re
    tags = {t for t, *_ in mod.rows()}
    cited = set(re.findall(r"\bT\d+\b", doc))
    assert cited <= tags, sorted(cited - tags)
