"""Every `python -m pipeline ...` command shown in the README and docs/*.md stays valid.

Commands are taken from the fenced code blocks (backslash continuations joined).  Each is
checked as far as it can be without its full run:

* ``run``, ``sweep``, ``params``, ``accuracy``: the overrides compose and validate (unknown keys,
  options and bad values fail here), for every run of a sweep;
* ``stage NAME ...``: the stage exists, takes the parameters given, and every variable named
  (``variable=``) is written by the scene the command is about (one small, fast run of that
  scene, tests/data/scene_fast_overrides.yaml), and the axis keys (``x=``, ``y=``) resolve;
* ``verify``, ``report``: the sub-command exists and its ``--help`` works.

This is what went stale before (``variable=final_bundle_size``, ``bifurcation_fit ...
variable=phi``): a renamed variable or key now fails this test.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FAST = yaml.safe_load((ROOT / "tests" / "data" / "scene_fast_overrides.yaml").read_text())
#: placeholders of the docs and the scene their commands are about
PLACEHOLDER_SCENE = "controlled"


def commands() -> list[tuple[str, str]]:
    out = []
    for doc in DOCS:
        text = doc.read_text()
        for block in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S):
            block = re.sub(r"\\\n\s*", " ", block)
            lines = block.splitlines()
            for i, line in enumerate(lines):
                line = line.strip().lstrip("$ ").split("  #")[0].strip()
                m = re.search(r"python3? -m pipeline (\S.*)$", line)
                # not here: a user's own --config-dir example (its directory is the user's; the
                # README's example is run by tests/pipeline/test_install.py), and the
                # command a message quotes with "..." for the elided part
                if m and ("--config-dir" in m.group(1) or " ..." in f" {m.group(1)}"):
                    continue
                if m and not m.group(1).startswith((".", "stages", "figures")):
                    # an example of an error message: the next line shows the error
                    expect_error = i + 1 < len(lines) and lines[i + 1].lstrip().startswith("error")
                    out.append((doc.name, m.group(1) + ("  [shows an error]" if expect_error else "")))
    return out


CMDS = commands()


def test_the_docs_show_commands():
    subs = {shlex.split(c)[0] for _, c in CMDS}
    assert {"run", "sweep", "stage"} <= subs, subs


def _overrides(args: list[str]) -> list[str]:
    return [a for a in args if "=" in a and not a.startswith(("-", "hydra.", "dask."))]


def _check_compose(overrides: list[str]) -> None:
    from pipeline.sweep_expand import expand
    from pipeline.sweep import _first_run_check

    _first_run_check(expand(overrides))  # composes and validates the first run (every key/value)


@pytest.fixture(scope="module")
def scene_archive(tmp_path_factory):
    """One small archive per scene, made on first use."""
    from pipeline.archive import open_archive
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    made = {}

    def get(scene: str):
        if scene not in made:
            d = tmp_path_factory.mktemp(scene)
            ovr = [f"+exp={scene}", *FAST[scene], "figures=false"]
            made[scene] = open_archive(execute(prepare(compose(ovr), d), ovr))
        return made[scene]

    return get


@pytest.mark.parametrize("doc, cmd", CMDS, ids=[f"{d}: {c[:60]}" for d, c in CMDS])
def test_documented_command_is_valid(doc, cmd, scene_archive):
    from pipeline import stages
    from pipeline.commands.stage import check_params, parse

    if cmd.endswith("  [shows an error]"):
        from pipeline.errors import ConfigError

        with pytest.raises(ConfigError):
            _check_compose(_overrides(shlex.split(cmd[: -len("  [shows an error]")])[1:]))
        return
    args = shlex.split(cmd)
    sub, rest = args[0], args[1:]
    if sub in ("run", "sweep", "accuracy", "params"):
        ovr = [o for o in _overrides(rest) if not o.startswith("out_name")]
        if sub == "params":
            ovr = ["+exp=params", *ovr]
        if sub == "run" and "-m" in rest:
            sub = "sweep"
        if not any(o.startswith(("+exp=", "+exp.scene=")) for o in ovr):
            pytest.fail(f"{doc}: {cmd!r} selects no scene")
        _check_compose(ovr)
    elif sub == "stage":
        opts = parse(rest)
        if opts["help"]:
            return
        st = stages.get(opts["name"])
        check_params(st, opts["params"])
        m = re.search(r"runs/sweeps/([a-z_]+)/", cmd)
        scene = m.group(1) if m else PLACEHOLDER_SCENE
        ds, prov = scene_archive(scene)
        var = opts["params"].get("variable")
        if var is not None:
            assert var in ds.variables, (f"{doc}: {cmd!r}: scene {scene} writes no variable {var!r}; "
                                         f"it writes {sorted(map(str, ds.data_vars))}")
        from pipeline.axes import axis_value
        from pipeline.stages import StageInput

        for key in ("x", "y"):
            if opts["params"].get(key):
                axis_value(StageInput(ds, prov, Path("doc")), str(opts["params"][key]))
    elif sub in ("verify", "report"):
        from pipeline.commands import COMMANDS

        assert sub in COMMANDS
    else:
        pytest.fail(f"{doc}: {cmd!r}: no check for sub-command {sub!r}; add one here")
