"""Configuration: pint parsing, dimension and range checks, typed schema, composition errors."""

import pytest
from hypothesis import given, strategies as st

from pipeline.compose import compose
from pipeline.config import QUANTITY_SPECS, physical_inputs
from pipeline.errors import ConfigError
from pipeline.units import parse_quantity, ureg


def inputs(*overrides):
    return physical_inputs(compose(["+exp=params", *overrides]))


def test_default_config_parses_with_declared_dimensions():
    p = inputs()
    for key, (dim, _, _) in QUANTITY_SPECS.items():
        if key in p:
            assert p[key].check(dim), key
    assert p["material.E"].to("MPa").magnitude == pytest.approx(1.5)
    assert p["geometry.D"].to("um").magnitude == pytest.approx(10)


def test_pillar_geometry_and_material_compose():
    p = inputs("material=epoxy_ethanol", "geometry=pillars")
    assert p["geometry.R"].to("nm").magnitude == pytest.approx(150)
    assert p["material.E"].to("GPa").magnitude == pytest.approx(0.2)


@pytest.mark.parametrize("override, fragment", [
    ("material.E=1.5 m", "material.E: expected a pressure"),
    ("material.E=1.5", "material.E: expected a pressure"),
    ("material.E=abc", "not a quantity"),
    ("material.sigma=0.022 N", "surface tension"),
    ("material.nu=0.7", "material.nu: must be in [0,0.5]"),
    ("material.nu=-0.1", "material.nu"),
    ("material.alpha=95 deg", "material.alpha: must be in [0,90) deg"),
    ("material.alpha=-5 deg", "material.alpha"),
    ("geometry.L=-3 um", "geometry.L: must be > 0"),
    ("geometry.D=0 um", "geometry.D: must be > 0"),
    ("geometry.h=50 um", "geometry.h"),
    ("material.mu=-1 Pa*s", "material.mu"),
    ("material.E2=3 MPa", "material.E2: unknown configuration key"),
    ("geometry.kind=foo", "geometry.kind"),
    ("material.nu=x", "material.nu: expected a float"),
    ("seed=abc", "seed: expected an integer"),
    ("material=granite", "material: unknown option 'granite'"),
])
def test_bad_input_is_one_clear_config_error(override, fragment):
    with pytest.raises(ConfigError) as info:
        inputs(override)
    msg = str(info.value)
    assert fragment in msg
    assert "\n" not in msg


def test_unknown_scene():
    with pytest.raises(ConfigError, match="exp: unknown option 'nope'; available:"):
        compose(["+exp=nope"])


def test_pillars_must_not_overlap():
    with pytest.raises(ConfigError, match="overlap"):
        inputs("material=epoxy_ethanol", "geometry=pillars", "geometry.R=1.5 um")


@given(st.floats(min_value=1e-3, max_value=1e3), st.sampled_from(["kPa", "MPa", "GPa", "Pa"]))
def test_parse_quantity_roundtrip(mag, unit):
    q = parse_quantity("material.E", f"{mag!r} {unit}", "[pressure]")
    assert q.to(unit).magnitude == pytest.approx(mag, rel=1e-12)


@given(st.sampled_from(["m", "s", "kg", "N/m", "Pa*s", "m/s"]))
def test_parse_quantity_rejects_every_wrong_dimension(unit):
    with pytest.raises(ConfigError, match="expected a pressure"):
        parse_quantity("material.E", f"1 {unit}", "[pressure]")


def test_registry_is_shared():
    from pipeline import units

    assert units.ureg is ureg
    assert units.Q_("1 um").to("m").magnitude == pytest.approx(1e-6)


# ------------------------------------------------------------------------------------------
# every key has a rule (issue #14), and the rule is enforced end to end
# ------------------------------------------------------------------------------------------
def _all_keys():
    """(scene to run it with, dotted key, rule) for every key of the schema and of every scene."""
    from pipeline import scenes
    from pipeline.config import Config, DaskConf, walk_schema

    out = [("params", key, rule) for key, _, rule in walk_schema(Config) if key != "exp"]
    out += [("params", f"dask.{k}", r) for k, _, r in walk_schema(DaskConf)]
    for name in scenes.available():
        for key, _, rule in walk_schema(scenes.get(name).exp_schema):
            out.append((name, f"exp.{key}", rule))
    return out


def test_every_key_of_every_group_declares_a_rule():
    missing = [key for _, key, rule in _all_keys() if rule is None]
    assert not missing, f"keys without a rule (declare one: pipeline/config.py docstring): {missing}"
    for _, key, rule in _all_keys():
        assert rule.reason and len(rule.reason) > 8, f"{key}: give the physical or numerical reason"


def _violation(rule):
    """A value the rule must refuse, or None (flags/text/custom rules are tested in the corpus)."""
    import re

    if rule.kind == "choice":
        return "no_such_option" if isinstance(rule.options[0], str) else 999
    if rule.kind in ("num", "items", "qty") and rule.range != "any":
        r = rule.range.replace("deg", "")
        m = re.match(r"^(>=|>)\s*([-+0-9.eE]+)$", r)
        if m:
            bad = float(m.group(2)) - (0 if m.group(1) == ">" else 1)
        else:
            lo = float(r[1:-1].split(",")[0])
            bad = lo if r[0] == "(" else lo - 1
        if rule.kind == "items":
            return [bad]
        if rule.kind == "qty":
            unit = {"[length]": "um", "[time]": "s", "1/[time]": "1/s", "[]": "deg",
                    "[pressure]": "Pa", "[length]/[time]": "um/s"}.get(rule.dim, "")
            return f"'{bad:g} {unit}'" if unit else None
        return int(bad) if bad == int(bad) else bad
    return None


CASES = [(scene, key, _violation(rule)) for scene, key, rule in _all_keys()
         if not key.startswith("dask.") and _violation(rule) is not None]


def test_the_per_key_cases_cover_most_keys():
    assert len(CASES) >= 90, len(CASES)


def test_every_declared_range_refuses_its_violation():
    """Every key's rule refuses a value just outside its range, naming the key, in one line."""
    rules = {(s, k): r for s, k, r in _all_keys()}
    for scene, key, bad in CASES:
        with pytest.raises(ConfigError) as info:
            rules[(scene, key)].check(key, bad.strip("'") if isinstance(bad, str) else bad)
        assert str(info.value).startswith(key) and "\n" not in str(info.value), (key, bad)


def _sample(cases):
    """One key per group and per scene (end to end through the command line: ~0.3 s of CPU each)."""
    seen, out = set(), []
    for scene, key, bad in cases:
        group = (scene, key.split(".")[0]) if key.startswith("exp.") else key.split(".")[0]
        if group not in seen:
            seen.add(group)
            out.append((scene, key, bad))
    return out


E2E = _sample(CASES)


@pytest.mark.parametrize("scene, key, bad", E2E, ids=[f"{s}:{k}" for s, k, _ in E2E])
def test_ranges_are_enforced_before_anything_runs(scene, key, bad, isolated, capsys):
    """A value outside its declared range is exit 2, one line naming the key, nothing on disk."""
    from pipeline.__main__ import main

    value = str(bad).replace(" ", "") if isinstance(bad, list) else bad
    geometry = ["material=epoxy_ethanol", "geometry=pillars"] if key.startswith("geometry.") and key[9:] in ("R", "system_size") else []
    try:
        status = main(["run", f"+exp={scene}", *geometry, f"{key}={value}", f"hydra.run.dir={isolated}/out"])
    except SystemExit as e:
        status = e.code
    err = capsys.readouterr().err
    assert status == 2, (key, bad, err)
    assert err.startswith(f"error: {key}") and len(err.strip().splitlines()) == 1, err
    assert list(isolated.iterdir()) == []


@pytest.mark.parametrize("override, key, unit, value", [
    ("material.E=1.5 MPa", "material.E", "MPa", 1.5),
    ("material.E=1.5MPa", "material.E", "MPa", 1.5),
    ("material.E=1.5e6 Pa", "material.E", "MPa", 1.5),
    ("material.E=1.5 megapascal", "material.E", "MPa", 1.5),
    ("geometry.L=40 µm", "geometry.L", "um", 40),   # micro sign U+00B5
    ("geometry.L=40 μm", "geometry.L", "um", 40),   # Greek mu U+03BC
    ("material.alpha=10°", "material.alpha", "deg", 10),
    ("material.alpha=10 °", "material.alpha", "deg", 10),
    ("material.rho_liquid='786 kg/m^3'", "material.rho_liquid", "kg/m^3", 786),
    ("material.rho_liquid=786 kg/m**3", "material.rho_liquid", "kg/m^3", 786),
])
def test_valid_spellings_keep_working(override, key, unit, value):
    """As typed on the command line (unquoted symbols included): through the argv pre-processing."""
    from pipeline.compose import prepare_overrides

    p = physical_inputs(compose(prepare_overrides(["+exp=params", override])))
    assert p[key].to(unit).magnitude == pytest.approx(value, rel=1e-12)


def test_non_ascii_symbols_in_a_multirun_list():
    from pipeline.compose import prepare_overrides

    assert prepare_overrides(["material.alpha=10°,20°"]) == ["material.alpha=10 deg,20 deg"]


def test_a_scene_that_does_not_import_fails_loudly(tmp_path, monkeypatch):
    """A scene module that raises on import is an error naming it, never silently left out (#18 item 1)."""
    from pipeline import scenes
    from pipeline.config import register_configs

    (tmp_path / "broken_scene.py").write_text("raise RuntimeError('boom')\n")
    monkeypatch.setenv("ELASTOCAP_SCENE_PATH", str(tmp_path))
    with pytest.raises(ConfigError, match=r"exp: the scene file .*broken_scene.py .* does not import: RuntimeError: boom"):
        register_configs()
    monkeypatch.setattr(scenes, "_builtin", lambda: ["drying", "no_such_module_xyz"])
    monkeypatch.delenv("ELASTOCAP_SCENE_PATH")
    from pipeline.errors import SceneImportError

    with pytest.raises(SceneImportError, match="scene 'no_such_module_xyz'"):
        scenes.get("no_such_module_xyz")
