"""Numerical stability of the pillar scenes and of the bifurcation scene at the extremes of
their parameters.

Every case either gives a finite, converged, physically sensible answer or stops with an error
that names the physical limit (NoPinnedSurfaceError / SolverFailure / ConfigError / ValueError
with the reason), never NaN or a silently wrong number in an archive.  Meshes are coarse and the
scenes run in process, so the file stays well under a minute and a half.
"""

import logging

import numpy as np
import pytest

from elastocap.lamellae import stability as ls
from elastocap.lamellae.dimer import DimerSettings, simulate_dimers
from elastocap.errors import ConvergenceError, NoPinnedSurfaceError, PhysicalLimitError
from elastocap.pillars.interface import (InterfaceSolverSettings, PillarArray, _Discretisation,
                                 existence_limit, flat_volume, pressure_bound, solve_interface)
from elastocap.pillars.mesh import max_edge_length
from elastocap.pillars.stability import elastic_forces_and_heights
from pipeline.archive import open_archive
from pipeline.errors import ConfigError, SolverFailure

logging.getLogger("skfem").setLevel(logging.WARNING)

A22 = PillarArray(2, 2)
VF = flat_volume(A22)
ELL = A22.pillar_length
X0 = np.zeros((4, 2))
VOLUME_TOL = 2e-4


def coarse(order: int) -> InterfaceSolverSettings:
    return InterfaceSolverSettings(mesh_size=0.3, min_tip_segments=8, element_order=order)


def _assert_physical(sol, volume):
    assert np.all(np.isfinite(sol.S)) and np.isfinite(sol.pressure) and np.isfinite(sol.area)
    assert np.all(np.isfinite(sol.forces)) and np.all(np.isfinite(sol.forces_contour))
    assert sol.volume == pytest.approx(volume, rel=1e-12, abs=1e-11)  # volume conserved
    assert sol.pull_fraction < 1.0 and sol.contact_sine <= sol.settings.max_contact_sine
    assert abs(sol.pressure) < pressure_bound(sol.array)
    assert sol.S.min() > 0.0


# ------------------------------------------------------------------------------------------
# pinned interface: just inside / just outside the existence range, P1 and P2
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=[1, 2], ids=["P1", "P2"])
def limits(request):
    s = coarse(request.param)
    return s, existence_limit(A22, X0, ELL, s, step=0.005, volume_tol=VOLUME_TOL)


def test_existence_range_is_symmetric_and_finite(limits):
    s, r = limits
    lo, hi = r["range"]
    assert 0.93 < lo < 0.96 and lo + hi == pytest.approx(2.0, abs=1e-3)  # z -> 2 ell - z
    assert r["lower"]["pressure"] < 0 < r["upper"]["pressure"]
    path = r["path"]
    assert np.all(np.diff(path["volume_fraction"]) > 0) and np.all(np.diff(path["pressure"]) > 0)
    assert np.all(np.isfinite(path["area"]))


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_volume_just_inside_the_existence_range_converges(limits, side):
    s, r = limits
    if s.element_order == 1:
        # measured: on P1 a cold solve 2e-4 inside the last volume of the continuation turns
        # vertical (sin phi = 1.0000 at V/V_flat 0.9352): P1 does not resolve the surface
        # near vertical (every preset is P2); the limit itself is still checked above
        pytest.skip("P1 does not resolve the near-vertical surface at the limit")
    v = r[side]["last_admissible"]  # last volume solved, within VOLUME_TOL of the limit
    # the extrapolated limit lies beyond the last volume solved, up to the resolution
    # VOLUME_TOL (P1: its discrete sine near 90 deg is less accurate, measured 7e-5 off)
    assert (v - r[side]["volume_fraction"]) * (1 if side == "lower" else -1) > -VOLUME_TOL
    v += (1 if side == "lower" else -1) * VOLUME_TOL  # a cold solve, one tolerance inwards
    sol = solve_interface(A22, X0, ELL, v * VF, s)
    _assert_physical(sol, v * VF)
    assert np.sign(sol.pressure) == (-1 if side == "lower" else 1)
    assert sol.contact_sine > 0.95  # close to vertical: the limit is where phi reaches 90 deg
    assert np.abs(sol.forces).max() < 1e-2  # vertical tips: zero up to the (coarse) mesh asymmetry


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_volume_just_outside_the_existence_range_raises(limits, side):
    s, r = limits
    v = r[side]["volume_fraction"] + (-2 if side == "lower" else 2) * VOLUME_TOL
    with pytest.raises(NoPinnedSurfaceError) as err:
        solve_interface(A22, X0, ELL, v * VF, s)
    msg = str(err.value)
    assert msg.startswith("no pinned surface") and "V/V_flat" in msg
    assert "depin" in msg or "branch ends" in msg


def test_scene_explicit_volume_outside_the_range_fails_with_the_range(tmp_path):
    with pytest.raises(SolverFailure) as err:
        _execute(tmp_path, "+exp=pillars_interface", "exp.V_over_Vflat=0.93", *COARSE)
    msg = str(err.value)
    assert "no pinned liquid surface at V/V_flat = 0.9300" in msg and "exists for 0.9" in msg
    ds, prov = open_archive(tmp_path / "pillars_interface.nc")
    assert prov.status == "failed" and 0.93 < float(ds.existence_lower_V_over_Vflat) < 0.96


# ------------------------------------------------------------------------------------------
# mesh sizes: coarser than meaningful, very fine with a tight Newton tolerance
# ------------------------------------------------------------------------------------------
def test_meaningless_meshes_are_refused():
    for kw, what in ((dict(min_tip_segments=4), "min_tip_segments"), (dict(min_tip_segments=2), "min_tip_segments"),
                     (dict(min_angle=40.0), "min_angle"), (dict(mesh_size=0.0), "mesh sizes"),
                     (dict(mesh_size=float("nan")), "mesh sizes"), (dict(newton_tol=0.0), "newton_tol")):
        with pytest.raises(ValueError, match=what):
            InterfaceSolverSettings(**kw)


@pytest.mark.parametrize("order, rel", [(1, 0.15), (2, 0.02)])
def test_very_coarse_mesh_size_saturates_at_a_resolved_mesh(order, rel):
    """mesh_size beyond ~0.45 D no longer coarsens the mesh (the size grows from the tip
    circles), so even mesh_size = 10 D gives a resolved answer, not garbage."""
    X = np.zeros((4, 2))
    X[0] = [0.1, 0.05]
    ref = solve_interface(A22, X, ELL, 0.97 * VF, InterfaceSolverSettings(mesh_size=0.08, element_order=2))
    sols = [solve_interface(A22, X, ELL, 0.97 * VF, InterfaceSolverSettings(mesh_size=h, element_order=order))
            for h in (0.5, 10.0)]
    assert sols[0].mesh.t.shape == sols[1].mesh.t.shape and max_edge_length(sols[1].mesh) < 0.5
    for sol in sols:
        _assert_physical(sol, 0.97 * VF)
        assert sol.pressure == pytest.approx(ref.pressure, rel=rel)
        np.testing.assert_allclose(sol.forces[0], ref.forces[0], rtol=2 * rel)


def test_scene_warns_when_the_mesh_size_is_not_honoured(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="pipeline"):
        ds, prov = _execute(tmp_path, "+exp=pillars_interface", "exp.V_over_Vflat=0.97",
                            "exp.compute_existence_limit=false", "solver=fast", "solver.mesh_size=1.0")
    assert prov.status == "complete"
    assert float(ds.mesh_size) == 1.0 and float(ds.mesh_max_edge) < 0.5
    assert any("coarser than the mesh can get" in r.getMessage() for r in caplog.records)
    assert np.all(np.isfinite(ds.forces.values)) and float(ds.pressure) < 0
    msg = _config_error(tmp_path / "bad", "+exp=pillars_interface", "solver.mesh_size=2.0")
    assert msg.startswith("solver.mesh_size:")


FINE = dict(tip_layer=False, mesh_size=0.025, element_order=2, newton_tol=1e-14, newton_max_iter=30)


@pytest.mark.parametrize("v", [1.0, 0.96])
def test_very_fine_mesh_with_tight_tolerance_converges_at_the_roundoff_floor(v):
    """48k-dof class meshes leave a residual of ~eps ell sqrt(N) > 1e-13 however exact the
    state; Newton must accept it (it used to stall in the line search, merit 1.6e-13)."""
    a = PillarArray(1, 1)
    Vf = flat_volume(a)
    sol = solve_interface(a, np.zeros((1, 2)), ELL, v * Vf, InterfaceSolverSettings(**FINE))
    assert sol.dofs > 10_000
    _assert_physical(sol, v * Vf)
    if v == 1.0:  # the flat surface is an exact discrete solution
        assert abs(sol.pressure) < 1e-10 and np.abs(sol.S - ELL).max() < 1e-10
    else:
        assert sol.pressure < 0
    floor = sol._disc.merit_floor(sol.S, sol.pressure, np.full(1, ELL))
    assert 1e-13 < floor < 1e-10


def _p2_dofs(mesh, n_holes):
    """P2 dofs of a triangulation, derived from its cells alone: one per vertex and one per
    edge, the edges counted as the distinct vertex pairs of the cells; checked against
    Euler's formula for the rectangle with ``n_holes`` holes (V - E + F = 1 - n_holes)."""
    t = np.asarray(mesh.t)
    nv = len(np.unique(t))
    pairs = np.sort(np.hstack([t[[0, 1]], t[[1, 2]], t[[0, 2]]]), axis=0)
    ne = len(np.unique(pairs, axis=1).T)
    assert nv - ne + t.shape[1] == 1 - n_holes
    return nv + ne


#: the former ``reference`` preset (ungraded mesh, ~48k dofs): the round-off floor on a large mesh
REFERENCE = dict(tip_layer=False, mesh_size=0.025, element_order=2, newton_tol=1e-13,
                 newton_max_iter=100, continuation_steps=8)


@pytest.mark.parametrize("fixed_threshold", [False, True], ids=["roundoff_floor", "former_1e-13"])
def test_reference_preset_flat_start_of_the_existence_search(monkeypatch, fixed_threshold):
    """The first solve of existence_limit with the reference preset (the flat surface at
    V_flat, checks off).  Its merit is at the round-off floor, 1.6e-13 to 6.5e-13; with the
    former fixed threshold (merit < 1e-13) the line search stalled and the accuracy ladder of
    the pillar scenes failed.  Now it is accepted at once."""
    if fixed_threshold:
        monkeypatch.setattr(_Discretisation, "merit_floor", lambda self, S, p, h: 1e-13)
    s = InterfaceSolverSettings(**REFERENCE)
    if fixed_threshold:
        with pytest.raises(ConvergenceError, match="line search failed"):
            solve_interface(A22, X0, ELL, VF, s, check_limits=False)
        return
    sol = solve_interface(A22, X0, ELL, VF, s, check_limits=False)
    assert sol.dofs == _p2_dofs(sol.mesh, A22.n_pillars) and sol.newton_iterations == 0
    assert abs(sol.pressure) < 1e-11 and np.abs(sol.S - ELL).max() < 1e-11
    assert sol.volume == pytest.approx(VF, rel=1e-14)


# ------------------------------------------------------------------------------------------
# tilt near the largest deflection the elastica allows (|X| < 0.97 L)
# ------------------------------------------------------------------------------------------
SHORT = PillarArray(2, 2, pillar_length=0.2)  # X = 0.97 L fits between the tips


def test_tilt_near_the_elastica_limit():
    X = np.zeros((4, 2))
    X[0, 0] = 0.96 * SHORT.pillar_length
    F_b, h = elastic_forces_and_heights(SHORT, X, 1.0)
    assert np.all(np.isfinite(F_b)) and F_b[0, 0] > 10 * 3 * X[0, 0] / SHORT.pillar_length  # stiffened
    assert 0 < h[0] < 0.15 * SHORT.pillar_length and np.all(h[1:] == SHORT.pillar_length)
    for order in (1, 2):
        sol = solve_interface(SHORT, X, h, 0.97 * flat_volume(SHORT), coarse(order))
        _assert_physical(sol, 0.97 * flat_volume(SHORT))
        assert sol.S.min() == pytest.approx(h[0], rel=1e-9)  # the low tip is the lowest point
    X[0, 0] = 0.975 * SHORT.pillar_length
    with pytest.raises(PhysicalLimitError, match="0.97"):
        elastic_forces_and_heights(SHORT, X, 1.0)


def test_scene_tilt_beyond_the_elastica_limit_is_a_config_error(tmp_path):
    base = ("+exp=pillars_interface", "geometry.L=0.4 um", "exp.V_over_Vflat=0.97",
            "exp.compute_existence_limit=false", *COARSE)
    ds, prov = _execute(tmp_path, *base, "exp.tip_displacements=[[0.192,0],[0,0],[0,0],[0,0]]")
    assert prov.status == "complete" and float(ds.ell) == pytest.approx(0.2)
    for name in ("forces", "elastic_force", "net_force", "tip_height", "pressure", "interface_area"):
        assert np.all(np.isfinite(ds[name].values)), name
    assert float(ds.tip_height[0]) < 0.03 and float(ds.elastic_force[0, 0]) > 0
    msg = _config_error(tmp_path / "beyond", *base, "exp.tip_displacements=[[0.196,0],[0,0],[0,0],[0,0]]")
    assert msg.startswith("exp.tip_displacements:") and "elastica" in msg and "0.97" in msg


# ------------------------------------------------------------------------------------------
# pillars_stability: very stiff and very soft pillars (material.E)
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("E, k_b_range, status", [
    ("200 GPa", (100.0, 200.0), "stable on the whole pinned grid"),
    ("20 kPa", (1e-6, 1e-4), "unstable on the whole grid"),
])
def test_stability_very_stiff_and_very_soft_pillars(tmp_path, E, k_b_range, status):
    ds, prov = _execute(tmp_path, "+exp=pillars_stability", f"material.E={E}", "exp.n_volumes=3",
                        "exp.V_min=0.95", "exp.V_max=0.99", "exp.compute_existence_limit=false", *COARSE)
    assert prov.status == "complete"
    assert k_b_range[0] < float(ds.k_b) < k_b_range[1]
    assert np.all(ds.pinned.values == 1)
    for name in ("eigenvalues", "capillary_eigenvalues", "top_eigenvalue", "jacobian", "pressure"):
        assert np.all(np.isfinite(ds[name].values)), name
    top = ds.top_eigenvalue.values
    # the capillary part does not depend on the stiffness: J = J_sigma - k_b I
    np.testing.assert_allclose(ds.eigenvalues.values, ds.capillary_eigenvalues.values - float(ds.k_b))
    assert (np.all(top < 0) if E == "200 GPa" else np.all(top > 0))
    # no crossing on the grid: NaN critical volume, and the status says why
    assert np.isnan(float(ds.critical_V_over_Vflat))
    assert ds.critical_V_over_Vflat.attrs["status"].startswith(status)
    assert int(ds.primary_multiplicity) == 2 and float(ds.dimer_overlap) > 1 - 1e-6


# ------------------------------------------------------------------------------------------
# bifurcation: V -> V*, small and large contact angles, soft and stiff hinges
# ------------------------------------------------------------------------------------------
D_LAM = 0.25
K_B = 13.2392  # default hinge stiffness (PDMS lamellae)
BIF = ("+exp=bifurcation", "exp.n_below=12", "exp.n_above=2", "solver=fast")


@pytest.mark.parametrize("alpha_deg", [0.5, 10.0])
def test_dimer_branch_1e8_below_the_critical_volume(alpha_deg):
    alpha = np.deg2rad(alpha_deg)
    v_star = float(ls.critical_volumes(D_LAM, alpha, K_B, f=np.pi).upper)
    V = np.array([v_star - 1e-8, v_star - 1e-6])
    eq = ls.dimer_equilibrium_amplitude(V, D_LAM, alpha, K_B)
    asym = ls.dimer_asymptotic_amplitude(V, D_LAM, alpha, K_B, v_star)
    assert np.all(np.isfinite(eq)) and np.all(eq > 0)
    np.testing.assert_allclose(eq, asym, rtol=1e-4)  # sqrt(-lambda(pi)/g) holds down to 1e-8
    assert eq[1] / eq[0] == pytest.approx(10.0, rel=1e-3)  # phi ~ (V* - V)^(1/2)
    # critical slowing down: the simulation does not pretend to be steady
    sim = simulate_dimers(V[:1] * D_LAM, D_LAM, alpha, K_B, DimerSettings(t_end=50.0, steady_tol=1e-11))
    assert np.isnan(sim.t_steady[0]) and sim.residual[0] > 1e-11 and np.isfinite(sim.phi[0])


def test_bifurcation_scene_window_down_to_1e8_fails_on_critical_slowing_down(tmp_path):
    with pytest.raises(SolverFailure, match="critical slowing down") as err:
        _execute(tmp_path, *BIF, "exp.fit_window_over_d=1e-6")
    assert "V* - V = 1e-08 d" in str(err.value) and "exp.t_end" in str(err.value)
    _, prov = open_archive(tmp_path / "bifurcation.nc")
    assert prov.status == "failed"


def test_bifurcation_scene_small_contact_angle(tmp_path):
    ds, prov = _execute(tmp_path, *BIF, "material.alpha=0.5 deg")
    assert prov.status == "complete"
    for name, v in ds.data_vars.items():
        if v.dtype.kind == "f":
            assert np.all(np.isfinite(v.values)), name
    assert float(ds.fit_exponent) == pytest.approx(0.5, abs=1e-3)
    assert np.all(ds.steady.values[ds.fit_used.values == 1] == 1)
    assert float(ds.phi_vs_equilibrium_max_error) < 1e-6


@pytest.mark.parametrize("override, match", [
    ("material.alpha=80 deg", "depinning jump"),        # Bloch threshold at the depinning jump
    ("material.E=10 GPa", "stable at every volume"),     # k_b ~ 9e4: no instability
    ("material.E=10 kPa", "uniform tilt"),               # k_b ~ 0.09: f = 0 unstable at V*
])
def test_bifurcation_scene_regime_changes_are_named(tmp_path, override, match):
    with pytest.raises(SolverFailure, match=match) as err:
        _execute(tmp_path, *BIF, override)
    assert "\n" not in str(err.value)
    ds, prov = open_archive(tmp_path / "bifurcation.nc")
    assert prov.status == "failed" and not ds.data_vars


def test_soft_hinges_uniform_tilt_is_what_the_two_plate_cell_does():
    """The reason for the soft-hinge failure above: lambda(0) < 0 at V*, and the 2-plate
    cell leans over (phi -> 0) although a dimer equilibrium exists."""
    alpha, k_b = np.deg2rad(10.0), 0.0883
    v_star = float(ls.critical_volumes(D_LAM, alpha, k_b, f=np.pi).upper)
    _, lam = ls.bloch_eigenvalues(np.array([v_star]), D_LAM, alpha, k_b, f=np.array([0.0, np.pi]))
    assert lam[0, 0] < 0
    V = np.array([v_star - 2e-5])
    sim = simulate_dimers(V * D_LAM, D_LAM, alpha, k_b, DimerSettings(rtol=1e-7, atol=1e-10))
    eq = ls.dimer_equilibrium_amplitude(V, D_LAM, alpha, k_b)
    assert eq[0] > 1e-4 and sim.phi[0] < 1e-3 * eq[0]


# ------------------------------------------------------------------------------------------
# helpers: scenes in process
# ------------------------------------------------------------------------------------------
COARSE = ("solver=fast", "solver.element_order=2", "solver.mesh_size=0.3")


def _execute(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    ov = list(overrides) + ["figures=false"]
    path = execute(prepare(compose(ov), tmp_path), ov)
    return open_archive(path)


def _config_error(tmp_path, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import execute, prepare

    tmp_path.mkdir(parents=True, exist_ok=True)
    ov = list(overrides) + ["figures=false"]
    with pytest.raises(ConfigError) as err:
        execute(prepare(compose(ov), tmp_path), ov)
    assert not list(tmp_path.glob("*.nc"))
    return str(err.value)
