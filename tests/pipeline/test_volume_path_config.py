"""The pillar scenes' ``exp.volume_path=hold`` (``exp.V_hold``, ``exp.hold_time``): what reaches
the dynamics' VolumePath, and bad input named by its key (nothing is integrated)."""

from __future__ import annotations

import pytest

from pipeline.errors import ConfigError

FAST = ["solver=fast", "figures=false"]


def _build(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import prepare
    from pipeline.scenes._pillars_dynamics import build_model

    return build_model(prepare(compose([*overrides, *FAST]), tmp_path).ctx)


def test_hold_reaches_the_volume_path_in_units_of_tau_m(tmp_path):
    b = _build(tmp_path, "+exp=pillars_2x2", "exp.volume_path=hold", "exp.V_hold=0.96", "exp.hold_time=0.5 s")
    path, setup = b["setup"]["path"], b["setup"]
    tau_m = setup["rate"] / setup["rate_si"]          # s per tau_m, from the scene's own conversion
    assert path.v_hold == pytest.approx(0.96)
    assert path.t_hold == pytest.approx(0.5 / tau_m, rel=1e-12)
    assert path.t_hold_start == pytest.approx((0.98 - 0.96) / setup["rate"], rel=1e-12)
    assert path(path.t_hold_start + 0.5 * path.t_hold) == pytest.approx(0.96)


@pytest.mark.parametrize("overrides, key", [
    (["exp.volume_path=hold"], "exp.V_hold"),                                     # no pause volume
    (["exp.volume_path=hold", "exp.V_hold=0.97"], "exp.hold_time"),               # no pause time
    (["exp.volume_path=hold", "exp.V_hold=0.99", "exp.hold_time=1 s"], "exp.V_hold"),   # above V_start
    (["exp.volume_path=hold", "exp.V_hold=0.85", "exp.hold_time=1 s"], "exp.V_hold"),   # below V_end
    (["exp.volume_path=hold", "exp.V_hold=0.95", "exp.hold_time=-1 s"], "exp.hold_time"),
    (["exp.volume_path=hold", "exp.V_hold=0.95", "exp.hold_time=3 m"], "exp.hold_time"),  # not a time
])
def test_bad_hold_input_names_the_key(tmp_path, overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        _build(tmp_path, "+exp=pillars_2x2", *overrides)
