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
