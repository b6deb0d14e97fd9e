"""Numerical stability of the lamella model and scenes at the extremes of their parameters.

Every case either gives a finite, converged, physically sensible answer or stops with an error
that names the physical limit (PhysicalLimitError / ConfigError, CLI exit 2 with one line),
never NaN or a silently wrong archive.  Sizes are tiny so the file runs in well under a minute.
"""

import numpy as np
import pytest

from elastocap.lamellae import stability as ls
from elastocap.lamellae import meniscus as m

from elastocap.errors import PhysicalLimitError
from pipeline.archive import open_archive

D = 0.25  # D/L of the default lamellae geometry
ALPHA = np.deg2rad(10.0)  # default material.alpha
HALF = 0.5 * np.pi
V_TD = float(ls.touchdown_volume(D, ALPHA))  # V/d at which the vertical meniscus touches down
STATE_FIELDS = ("M_left", "M_right", "L_wet_left", "L_wet_right", "curvature", "half_angle", "arc_length",
                "energy", "contact_angle_left", "contact_angle_right")


def _assert_finite_state(s):
    for name in STATE_FIELDS:
        assert np.all(np.isfinite(getattr(s, name))), name
    # the radius is +-inf only for a flat meniscus (documented), finite otherwise
    flat = np.asarray(s.case) == m.CASE_CODES["pinned_flat"]
    assert np.all(np.isfinite(np.asarray(s.radius)[~flat]))


def _mirror(th1, th2, V, alpha=ALPHA, on_touchdown="raise"):
    """State of a cell and of its mirror image x -> d - x (plates swap, theta -> pi - theta)."""
    a = m.cell_state(th1, th2, V, D, alpha, on_touchdown=on_touchdown)
    b = m.cell_state(np.pi - th2, np.pi - th1, V, D, alpha, on_touchdown=on_touchdown)
    return a, b


# ------------------------------------------------------------------------------------------
# volumes: near zero, at touchdown, around and above the flat volume
# ------------------------------------------------------------------------------------------
def test_volume_near_zero_is_a_named_physical_limit():
    with pytest.raises(PhysicalLimitError, match="substrate"):
        m.cell_state(HALF, HALF, 1e-6 * D, D, ALPHA)
    with pytest.raises(PhysicalLimitError, match="substrate"):
        m.plate_moments(np.full(4, HALF), np.full(4, 1e-6 * D), D, ALPHA)
    # the dynamics' mode: the cell is reported as touched down, with zero (not NaN) moments
    s = m.cell_state(HALF, HALF, 1e-6 * D, D, ALPHA, on_touchdown="zero")
    assert int(s.case) == m.CASE_CODES["touchdown"]
    assert float(s.M_left) == 0.0 and float(s.M_right) == 0.0 and float(s.arc_length) == 0.0


@pytest.mark.parametrize("V_over_d, case, sign", [
    (V_TD, "slid_both", -1), (0.999, "pinned_concave_up", -1), (1.0, "pinned_flat", -1),
    (1.001, "pinned_concave_down", -1), (1.2, "pinned_concave_down", +1),
])
def test_vertical_cell_across_volumes(V_over_d, case, sign):
    s = m.cell_state(HALF, HALF, V_over_d * D, D, ALPHA)
    _assert_finite_state(s)
    assert m.CASES[int(s.case)] == case
    # vertical plates: equal and opposite moments; attraction (M_left < 0) up to just above
    # the flat volume, repulsion once the bulge's pressure wins (V/d = 1.2)
    assert float(s.M_left) == pytest.approx(-float(s.M_right), rel=1e-12, abs=1e-14)
    assert np.sign(float(s.M_left)) == sign
    if case == "pinned_flat":
        assert float(s.M_left) == pytest.approx(-1.0) and float(s.curvature) == 0.0
    # periodic vertical array: the moments on every plate cancel, the Jacobians are finite
    theta, V = np.full(6, HALF), np.full(6, V_over_d * D)
    M, cells = m.plate_moments(theta, V, D, ALPHA)
    assert np.all(np.isfinite(M)) and np.max(np.abs(M)) < 1e-12
    J, JV = m.plate_moments_jacobian(theta, V, D, ALPHA)
    assert np.all(np.isfinite(J.data)) and np.all(np.isfinite(JV.data))
    np.testing.assert_allclose(J.toarray(), J.toarray().T, atol=1e-9)  # -Hessian at fixed V


@pytest.mark.parametrize("V_over_d", [V_TD * 1.0001, 0.5, 0.999, 1.0, 1.001, 1.2])
def test_tilted_cell_moments_are_antisymmetric_in_mirror_states(V_over_d):
    a, b = _mirror(HALF + 0.02, HALF - 0.01, V_over_d * D, on_touchdown="zero")
    for s in (a, b):
        assert np.all(np.isfinite([s.M_left, s.M_right, s.arc_length, s.energy]))
    assert int(a.case) == int(b.case) or {m.CASES[int(a.case)], m.CASES[int(b.case)]} == {"slid_left", "slid_right"}
    assert float(a.M_left) == pytest.approx(-float(b.M_right), rel=1e-9, abs=1e-12)
    assert float(a.M_right) == pytest.approx(-float(b.M_left), rel=1e-9, abs=1e-12)
    assert float(a.energy) == pytest.approx(float(b.energy), rel=1e-9, abs=1e-12)


# ------------------------------------------------------------------------------------------
# plates almost touching
# ------------------------------------------------------------------------------------------
def _closing_pair(gap):
    """Plates n, n+1 leaning towards each other with their tips ``gap`` apart (units L)."""
    phi = np.arcsin((D - gap) / 2)
    return HALF - phi, HALF + phi


@pytest.mark.parametrize("V_over_d", [0.1, 0.5, 0.92])
def test_tips_1e6_apart(V_over_d):
    th1, th2 = _closing_pair(1e-6)
    assert D + np.cos(th2) - np.cos(th1) == pytest.approx(1e-6, rel=1e-6)
    s = m.cell_state(th1, th2, V_over_d * D, D, ALPHA)
    _assert_finite_state(s)
    # the configuration is its own mirror image: equal and opposite moments
    assert float(s.M_left) == pytest.approx(-float(s.M_right), rel=1e-9)
    M, _ = m.plate_moments(np.array([th1, th2, th1, th2]), np.full(4, V_over_d * D), D, ALPHA)
    J, _ = m.plate_moments_jacobian(np.array([th1, th2, th1, th2]), np.full(4, V_over_d * D), D, ALPHA)
    assert np.all(np.isfinite(M)) and np.all(np.isfinite(J.data))


def test_tips_touching_with_tiny_volume_or_crossing_are_physical_limits():
    th1, th2 = _closing_pair(1e-6)
    with pytest.raises(PhysicalLimitError, match="substrate"):
        m.cell_state(th1, th2, 1e-6 * D, D, ALPHA)
    th1, th2 = _closing_pair(-1e-3)  # tips overlap: the plates cross
    with pytest.raises(PhysicalLimitError, match="cross"):
        m.cell_state(th1, th2, 0.5 * D, D, ALPHA)


# ------------------------------------------------------------------------------------------
# contact angles
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("alpha_deg, case_092", [(0.5, "pinned_concave_up"), (80.0, "slid_both")])
def test_tiny_and_large_contact_angles_in_cell_state(alpha_deg, case_092):
    alpha = np.deg2rad(alpha_deg)
    v_td = float(ls.touchdown_volume(D, alpha))
    v_dep = float(ls.depinning_volume(D, alpha))
    assert 0 < v_td < v_dep < 1
    for vod in (v_td * 1.0001, 0.3, 0.92, 1.0, 1.2):
        s = m.cell_state(HALF, HALF, vod * D, D, alpha)
        _assert_finite_state(s)
        assert float(s.M_left) == pytest.approx(-float(s.M_right), rel=1e-12, abs=1e-14)
        a, b = _mirror(HALF + 0.01, HALF, vod * D, alpha, on_touchdown="zero")
        assert float(a.M_left) == pytest.approx(-float(b.M_right), rel=1e-9, abs=1e-12)
        if m.CASES[int(s.case)] in ("slid_both",):
            np.testing.assert_allclose([s.contact_angle_left, s.contact_angle_right], alpha, atol=1e-9)
    assert m.CASES[int(m.cell_state(HALF, HALF, 0.92 * D, D, alpha).case)] == case_092
    with pytest.raises(PhysicalLimitError):
        m.cell_state(HALF, HALF, 1e-6 * D, D, alpha)


# ------------------------------------------------------------------------------------------
# very soft and very stiff hinges, tiny and large contact angles: critical volumes
# ------------------------------------------------------------------------------------------
def test_critical_volumes_from_soft_to_stiff_hinges():
    k_b = np.array([0.1, 1.0, 13.5, 100.0, 1e3, 1e4])
    alpha = np.deg2rad([0.5, 10.0, 80.0])[:, None]
    cv = ls.critical_volumes(D, alpha, k_b[None, :])
    v_td = ls.touchdown_volume(D, alpha)
    v_max = 1 + np.pi * D / 8
    has = cv.n_intervals > 0
    # a threshold is NaN exactly when there is no unstable range (stiff hinges)
    assert np.array_equal(np.isfinite(cv.upper), has) and np.array_equal(np.isfinite(cv.lower), has)
    assert has[:, 0].all() and not has[:, -1].any()  # k_b = 0.1 unstable, k_b = 1e4 stable everywhere
    lo, up = np.where(has, cv.lower, 0.5), np.where(has, cv.upper, 0.6)
    assert np.all((lo >= v_td - 1e-12) & (lo < up) & (up <= v_max))
    # lambda(pi) < 0 inside the range, > 0 just above V*
    for i in range(alpha.shape[0]):
        for j in np.flatnonzero(has[i]):
            a = float(alpha[i, 0])
            lam_in, _ = ls._lambda_pi("model", np.atleast_1d(0.5 * (lo[i, j] + up[i, j])), D, a, k_b[j],
                                      m.MeniscusTolerances())
            lam_up, _ = ls._lambda_pi("model", np.atleast_1d(up[i, j] + 1e-4), D, a, k_b[j], m.MeniscusTolerances())
            assert lam_in[0] < 0 < lam_up[0], (np.rad2deg(a), k_b[j])
        # a stiffer hinge shrinks the unstable range
        u, low = cv.upper[i][has[i]], cv.lower[i][has[i]]
        assert np.all(np.diff(u) <= 1e-12) and np.all(np.diff(low) >= -1e-12)
    # stable everywhere: lambda(pi) > 0 on the whole wet range
    V = np.linspace(float(v_td[1, 0]) + 1e-6, v_max, 200)
    lam, _ = ls._lambda_pi("model", V, D, ALPHA, 1e4, m.MeniscusTolerances())
    assert np.all(np.isfinite(lam)) and np.all(lam > 0)


# ------------------------------------------------------------------------------------------
# a large array, one cheap call
# ------------------------------------------------------------------------------------------
def test_plate_moments_and_jacobian_for_10000_plates():
    N = 10_000
    rng = np.random.default_rng(1)
    theta = HALF + 1e-3 * rng.uniform(-1, 1, N)
    V = 0.92 * D * (1 + 0.01 * rng.uniform(-1, 1, N))
    M, cells = m.plate_moments(theta, V, D, ALPHA)
    J, JV = m.plate_moments_jacobian(theta, V, D, ALPHA)
    assert M.shape == (N,) and np.all(np.isfinite(M))
    assert J.shape == (N, N) and J.nnz == 3 * N and np.all(np.isfinite(J.data))
    assert JV.shape == (N, N) and JV.nnz == 2 * N and np.all(np.isfinite(JV.data))
    assert abs(J - J.T).max() < 1e-8 * abs(J).max()  # dM/dtheta = -Hessian: symmetric
    # mirror image of the whole array: plate n -> N-1-n, cell n -> N-2-n, M -> -M
    M2, _ = m.plate_moments(np.pi - theta[::-1], np.roll(V[::-1], -1), D, ALPHA)
    np.testing.assert_allclose(M2, -M[::-1], rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------------------------------
# scenes, in process (no figures) and a few through the CLI
# ------------------------------------------------------------------------------------------
def _execute(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    ov = list(overrides) + ["figures=false"]
    path = execute(prepare(compose(ov), tmp_path), ov)
    return open_archive(path)


def _config_error(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.errors import ConfigError
    from pipeline.runner import execute, prepare

    ov = list(overrides) + ["figures=false"]
    with pytest.raises(ConfigError) as err:
        execute(prepare(compose(ov), tmp_path), ov)
    assert not list(tmp_path.glob("*.nc"))
    return str(err.value)


STATE_VARS = ("time_s", "theta", "volume", "V_over_d", "L_wet_left", "L_wet_right", "arc_length", "max_rate",
              "energy", "phi_std", "t_stop", "k_b")


def _check_trajectory(ds):
    for name in STATE_VARS:
        assert np.all(np.isfinite(ds[name].values)), name
    wet = ds["wet"].values.astype(bool)
    touch = ds["case"].values == m.CASE_CODES["touchdown"]
    # the meniscus shape is NaN only for cells without a meniscus (dry / touched down)
    for name in ("half_angle", "radius"):
        x = ds[name].values
        assert np.all(np.isfinite(x[wet & ~touch]) | np.isinf(x[wet & ~touch])), name
    assert np.all(np.isnan(ds["half_angle"].values[~wet]))
    # dry_time is NaN exactly for the cells that never dried
    assert np.array_equal(np.isfinite(ds["dry_time"].values), ~wet[-1])
    assert np.all(np.abs(ds["theta"].values - HALF) < HALF)  # no plate through the substrate


@pytest.mark.parametrize("E, alpha", [("10 kPa", "0.5 deg"), ("10 GPa", "80 deg")])
def test_stability_scene_soft_stiff_and_contact_angles(tmp_path, E, alpha):
    ds, prov = _execute(tmp_path, "+exp=stability", f"material.E={E}", f"material.alpha={alpha}",
                        "solver.n_volumes=40", "exp.n_plates=4", "++exp.alpha_deg_grid=[0.5,80.0]",
                        "++exp.k_b_grid=[0.1,10000.0]")
    assert prov.status == "complete"
    k_b = float(ds["k_b"].values)
    assert (k_b < 0.1) if E == "10 kPa" else (k_b > 1e4)
    thresholds = {"V_star_over_d": "n_unstable_intervals", "V_lower_over_d": "n_unstable_intervals",
                  "diagram_alpha_upper": "diagram_alpha_n_intervals", "diagram_alpha_lower": "diagram_alpha_n_intervals",
                  "diagram_k_b_upper": "diagram_k_b_n_intervals", "diagram_k_b_lower": "diagram_k_b_n_intervals"}
    for name, var in ds.data_vars.items():
        if var.dtype.kind == "f" and name not in thresholds:
            assert np.all(np.isfinite(var.values)), name
    # NaN thresholds are the documented "no such threshold": no unstable range, or (upper only)
    # still unstable at the largest volume scanned
    for name, count in thresholds.items():
        x, n = ds[name].values, ds[count].values
        assert "NaN" in ds[name].attrs["comment"]
        assert np.all(np.isnan(x[n == 0])), name
        if "lower" in name:  # an unstable range always has a lower end (touchdown at the latest)
            assert np.all(np.isfinite(x[n > 0])), name
    lam = ds["lambda_pi"].values
    n_model = int(ds["n_unstable_intervals"].values[0])
    if E == "10 GPa":  # very stiff: stable at every volume, no threshold
        assert n_model == 0 and np.all(lam > 0) and np.all(np.isnan(ds["V_star_over_d"].values))
        assert int(ds["diagram_k_b_n_intervals"].values[0]) >= 1  # k_b = 0.1 in the diagram is unstable
    else:  # very soft: unstable range reaches down towards touchdown
        assert n_model == 1 and np.any(lam[0] < 0)
        v_td = float(ls.touchdown_volume(float(ds["d"].values), float(ds["alpha"].values)))
        assert float(ds["V_lower_over_d"].values[0]) == pytest.approx(v_td, abs=1e-3)
    assert int(ds["diagram_k_b_n_intervals"].values[-1]) == 0  # k_b = 1e4: stable


def test_stability_scene_below_touchdown_volume_is_a_config_error(tmp_path):
    msg = _config_error(tmp_path, "+exp=stability", "exp.V_over_d_min=1e-6", "solver.n_volumes=20", "exp.n_plates=4")
    assert msg.startswith("exp.V_over_d_min:") and "touchdown" in msg and "1e-06" in msg


def test_controlled_two_plates_form_a_mirror_dimer(tmp_path):
    ds, prov = _execute(tmp_path, "+exp=controlled", "exp.n_plates=2", "exp.V_over_d=0.8", "exp.t_end=20")
    assert prov.status == "complete" and ds.attrs["stop_reason"] == "steady"
    _check_trajectory(ds)
    phi = ds["theta"].values[-1] - HALF
    assert phi[0] == pytest.approx(-phi[1], rel=1e-4) and abs(phi[0]) > 1e-2  # a dimer, mirror-symmetric
    assert np.all(np.diff(ds["energy"].values) <= 1e-10)  # gradient flow


@pytest.mark.parametrize("E, V_over_d", [("10 kPa", 0.92), ("10 GPa", 0.92), ("1.5 MPa", 1.2)])
def test_controlled_soft_stiff_and_overfull(tmp_path, E, V_over_d):
    ds, prov = _execute(tmp_path, "+exp=controlled", "exp.n_plates=4", f"exp.V_over_d={V_over_d}",
                        "exp.t_end=5", f"material.E={E}")
    assert prov.status == "complete"
    _check_trajectory(ds)
    dev = np.abs(ds["theta"].values[-1] - HALF).max()
    if E == "10 GPa":  # k_b ~ 9e4: the plates barely move
        assert dev < 2e-3
    if E == "10 kPa":  # k_b ~ 0.09: the capillary moments win, plates bundle
        assert dev > 0.1 and int(ds["largest_transient_bundle_size"].values) >= 2
    assert np.all(np.diff(ds["energy"].values) <= 1e-10 * max(1.0, float(ds["k_b"].values)))


def test_controlled_and_drying_below_touchdown_are_config_errors(tmp_path):
    for scene in ("controlled", "drying", "drying_random"):
        msg = _config_error(tmp_path, f"+exp={scene}", "exp.n_plates=4", "exp.V_over_d=1e-6",
                            *(["exp.defect_cell=1"] if scene == "drying" else []))
        assert msg.startswith("exp.V_over_d:") and "touchdown volume" in msg, scene


@pytest.mark.parametrize("drying_time", ["1 ms", "22 ms", "100 s"])
def test_drying_regimes(tmp_path, drying_time):
    """tau_m/tau_e large (drying outruns the plates), ~1, small (quasi-static drying)."""
    ds, prov = _execute(tmp_path, "+exp=drying", "exp.n_plates=4", "exp.defect_cell=1",
                        f"exp.drying_time={drying_time}", "exp.t_end=20")
    assert prov.status == "complete"
    _check_trajectory(ds)
    for name in ("eps", "c_e", "tau_e", "tau_m_over_tau_e"):
        assert np.isfinite(float(ds[name].values)) and float(ds[name].values) > 0, name
    ratio = float(ds["tau_m_over_tau_e"].values)
    vol = ds["volume"].values
    assert np.all(np.diff(vol, axis=0) <= 1e-15)  # evaporation only removes liquid
    if drying_time == "1 ms":
        assert ratio > 10 and int(ds["all_dry"].values) == 1
        assert np.abs(ds["theta"].values - HALF).max() < 1e-2  # dried before the plates could move
    elif drying_time == "22 ms":
        assert 0.5 < ratio < 2 and int(ds["all_dry"].values) == 1
    else:
        assert ratio < 1e-3 and int(ds["all_dry"].values) == 0 and ds.attrs["stop_reason"] == "t_end"
        assert vol[-1].min() > 0.9 * vol[0].min()


# ------------------------------------------------------------------------------------------
# through the CLI: exit statuses and one-line errors
# ------------------------------------------------------------------------------------------
def test_cli_two_plates_and_stiff_hinges(cli, tmp_path):
    res = cli("run", "+exp=controlled", "exp.n_plates=2", "exp.t_end=3", "material.E=10 GPa", "figures=false",
              f"hydra.run.dir={tmp_path}")
    assert res.returncode == 0, res.stderr[-2000:]
    ds, prov = open_archive(res.stdout.strip().splitlines()[-1])
    assert prov.status == "complete" and ds.sizes["plate"] == 2
    _check_trajectory(ds)


@pytest.mark.parametrize("args, key", [
    (["+exp=drying", "exp.V_over_d=0.001", "exp.n_plates=4", "exp.defect_cell=1"], "exp.V_over_d"),
    (["+exp=stability", "exp.V_over_d_min=1e-6"], "exp.V_over_d_min"),
    (["+exp=stability", "material.alpha=90 deg"], "material.alpha"),
])
def test_cli_physical_limits_exit_2_with_one_line(cli, tmp_path, args, key):
    res = cli("run", *args, "figures=false", f"hydra.run.dir={tmp_path}")
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}:"), res.stderr
    assert "Traceback" not in res.stderr
    assert not list(tmp_path.glob("*.nc"))
