"""The paper's dynamics claims (Sec. II.D) under test, through the scenes that reproduce them.

Fig. 4 (controlled volume) at the paper's own size, 32 plates; Fig. 5(a)-(b) (drying with one
defect cell) at 32 instead of 100 plates.  The expected outcomes are the paper's sentences,
stored with their place in ``data/reference/lamellae.yaml`` (``fig4_claims``,
``fig4_onset_linear_theory``, ``fig5_claims``).

Bundles are read off the geometry, independently of ``elastocap.lamellae.bundles`` and of
the perturbation amplitude: the tips of plate n are at ``P_n = (n d + cos theta_n,
sin theta_n)``; cell n has closed by ``c_n = d - |P_{n+1} - P_n|`` (to first order the tilt
gradient of the Fig. 4 caption); its two plates are linked when ``c_n`` exceeds a fraction
of the largest closure of the array at that time, and a state is bundled once that largest
closure is a visible fraction of ``d``.

Times are checked against linear theory (Sec. II.C, Eq. eigenvalues with Eq. 1storder): the
first time a tip gap has closed by 2% of ``d`` is predicted from ``exp(-K t / k_b)`` applied
to the 0.1% tilt of one plate, with ``K`` the stiffness matrix of the vertical array built
here from ``k1, k2`` (no dynamics code involved).  A hinge stiffness that differs between the
scene's model and the configuration (issue #18: ``k_b x 1.3`` in ``pipeline/scenes/drying.py``)
shifts that onset by ~30% and turns the V/d = 0.80 path into stable dimers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import expm
from scipy.optimize import brentq

REF = yaml.safe_load((Path(__file__).resolve().parents[2] / "data" / "reference" / "lamellae.yaml").read_text())
RULE = REF["claims_bundle_rule"]["value"]
FIG4 = REF["fig4_claims"]["value"]
ONSET = REF["fig4_onset_linear_theory"]
FIG5 = REF["fig5_claims"]["value"]
OUTPUT_DT = 0.05  # tau_m: resolves the onset (growth rates ~ 5/tau_m)


# ------------------------------------------------------------------------------------------
# geometry of the tips
# ------------------------------------------------------------------------------------------
def closure(theta, d):
    """(..., N) per cell n: d minus the distance between the tips of plates n and n+1 (periodic)."""
    th = np.asarray(theta, float)
    n = th.shape[-1]
    x = d * np.arange(n) + np.cos(th)
    y = np.sin(th)
    dx = np.roll(x, -1, axis=-1) - x
    dx[..., -1] += n * d  # plate N is plate 0 one period on
    return d - np.hypot(dx, np.roll(y, -1, axis=-1) - y)


def bundle_sizes(theta, d) -> list[int]:
    """Sizes of the bundles of one state (ascending); [1] * N if the array is not bundled."""
    c = closure(theta, d)
    n = c.size
    top = c.max()
    if top < RULE["formed_closure"] * d:
        return [1] * n
    link = c > RULE["link_fraction"] * top
    if link.all():  # impossible for a periodic array (closures sum to ~0); guard anyway
        return [n]
    start = int(np.flatnonzero(~link)[0]) + 1  # first plate after an unlinked cell
    sizes, cur = [], 1
    for k in range(n):
        if link[(start + k) % n]:
            cur += 1
        else:
            sizes.append(cur)
            cur = 1
    assert sum(sizes) == n
    return sorted(sizes)


def largest_history(ds):
    """(t, largest bundle size) at every output time, and the sequence of distinct sizes > 1."""
    d = float(ds["d"].values)
    th = np.asarray(ds["theta"].values)
    largest = np.array([max(bundle_sizes(row, d)) for row in th])
    seq = [int(s) for k, s in enumerate(largest) if s > 1 and (k == 0 or s != largest[k - 1])]
    return np.asarray(ds["t"].values), largest, seq


# ------------------------------------------------------------------------------------------
# the scenes, run in-process (pipeline.runner.prepare + the scene's run: the scene builds its model)
# ------------------------------------------------------------------------------------------
_CACHE: dict = {}


def _scene(tmp_path_factory, *overrides):
    from pipeline.compose import compose
    from pipeline.runner import prepare

    key = tuple(overrides)
    if key not in _CACHE:
        prep = prepare(compose(list(overrides) + ["figures=false", f"solver.output_dt={OUTPUT_DT}"]),
                       tmp_path_factory.mktemp("claims"))
        _CACHE[key] = (prep.scene.run(prep.ctx), dict(prep.ctx.groups))
    return _CACHE[key]


def controlled(tmp_path_factory, V_over_d):
    return _scene(tmp_path_factory, "+exp=controlled", f"exp.n_plates={FIG4['n_plates']}",
                  f"exp.perturbation={FIG4['perturbation']}", f"exp.V_over_d={V_over_d}")


# ------------------------------------------------------------------------------------------
# Fig. 4: controlled volume, 32 plates
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("V_over_d", FIG4["vertical"])
def test_fig4_outside_the_unstable_range_the_array_stays_vertical(tmp_path_factory, V_over_d):
    ds, _ = controlled(tmp_path_factory, V_over_d)
    phi = np.abs(np.asarray(ds["theta"].values) - 0.5 * np.pi)
    assert ds.attrs["stop_reason"] == "steady"
    _, largest, _ = largest_history(ds)
    assert largest.max() == 1
    # the 0.1% tilt decays: the final state is vertical to a hundredth of the perturbation
    assert phi[-1].max() < 1e-2 * phi[0].max()


def _sequence(tmp_path_factory, V_over_d):
    ds, _ = controlled(tmp_path_factory, V_over_d)
    t, largest, seq = largest_history(ds)
    first = {s: float(t[np.argmax(largest >= s)]) for s in set(seq)}
    return ds, t, largest, seq, first


@pytest.mark.parametrize("V_over_d", sorted(FIG4["sequences"], reverse=True))
def test_fig4_hierarchy_which_bundles_in_which_order(tmp_path_factory, V_over_d):
    """0.92 and 0.80: dimers, then quadrimers, then rest; 0.70: dimers, and they stay."""
    ds, t, largest, seq, _ = _sequence(tmp_path_factory, V_over_d)
    assert seq == FIG4["sequences"][V_over_d], f"largest bundle sizes in order: {seq}"
    assert ds.attrs["stop_reason"] == "steady"  # 'the system reaches the stable equilibrium'
    final = bundle_sizes(ds["theta"].values[-1], float(ds["d"].values))
    top = seq[-1]
    assert max(final) == top
    assert sum(s for s in final if s == top) >= FIG4["final_fraction_in_largest_min"] * len(final), final


def test_fig4_dimers_persist_at_0_80_and_not_at_0_92(tmp_path_factory):
    """'quadrimers sweep through the domain right after the dimers form' (0.92) versus 'the
    dimers persist for a while before they eventually collapse to quadrimers' (0.80)."""
    plateau = {}
    for v in (0.92, 0.80):
        _, _, _, seq, first = _sequence(tmp_path_factory, v)
        assert seq[:2] == [2, 4]
        plateau[v] = first[4] - first[2]
    assert plateau[0.80] > FIG4["plateau_ratio_min"] * plateau[0.92], plateau


def _linear_onset(V_over_d, n, eps, groups, c):
    """First time the linearised array (Sec. II.C) closes a tip gap by ``c`` (units L)."""
    from elastocap.lamellae.stability import vertical_array_stiffness

    d, alpha, k_b = float(groups["d"]), float(groups["alpha"]), float(groups["k_b"])
    k1, k2, _ = vertical_array_stiffness(V_over_d, d, alpha)
    shift = np.roll(np.eye(n), 1, axis=1)
    K = (k_b + 2 * float(k2)) * np.eye(n) - float(k1) * (shift + shift.T)  # Eq. dM, periodic
    phi0 = np.zeros(n)
    phi0[0] = eps * 0.5 * np.pi

    def gap_closed(t):  # linear closure phi_{n+1} - phi_n, largest over cells
        phi = expm(-K * t / k_b) @ phi0
        return float(np.max(np.roll(phi, -1) - phi)) - c

    rate = -float(np.linalg.eigvalsh(K).min()) / k_b
    assert rate > 0
    t_hi = 1.0 / rate
    while gap_closed(t_hi) < 0:
        t_hi *= 2
    return brentq(gap_closed, 0.0, t_hi, xtol=1e-10), rate


@pytest.mark.parametrize("V_over_d", ONSET["value"]["volumes"])
def test_fig4_onset_time_follows_linear_theory(tmp_path_factory, V_over_d):
    ds, groups = controlled(tmp_path_factory, V_over_d)
    d = float(ds["d"].values)
    c = ONSET["value"]["closure"] * d
    t_lin, rate = _linear_onset(V_over_d, FIG4["n_plates"], FIG4["perturbation"], groups, c)
    t = np.asarray(ds["t"].values)
    top = closure(ds["theta"].values, d).max(axis=1)
    k = int(np.argmax(top >= c))
    assert k > 1 and top[k - 1] > 0, "the onset must be resolved by the output grid"
    # log-linear interpolation between the two output times around the crossing (exponential growth)
    a, b = np.log(top[k - 1]), np.log(top[k])
    t_obs = t[k - 1] + (np.log(c) - a) / (b - a) * (t[k] - t[k - 1])
    assert t_obs == pytest.approx(t_lin, rel=ONSET["tolerance"]), (t_obs, t_lin, rate)


# ------------------------------------------------------------------------------------------
# Fig. 5(a)-(b): drying with one defect cell
# ------------------------------------------------------------------------------------------
def drying(tmp_path_factory):
    return _scene(tmp_path_factory, "+exp=drying", f"exp.n_plates={FIG5['n_plates']}",
                  f"exp.defect_cell={FIG5['defect_cell']}", f"exp.defect={FIG5['defect']}",
                  f"exp.V_over_d={FIG5['V_over_d']}", f"exp.t_end={FIG5['t_end']}")


def test_fig5_the_defect_cell_pushes_its_plates_the_way_its_meniscus_says(tmp_path_factory):
    """The first motion is set by statics: on plate n0 (left plate of the defect cell) the
    vertical menisci exert M = M_left(V_defect) - M_left(V) (the cell on its left is the mirror
    image of an ordinary cell), on plate n0 + 1 the opposite; Eq. 1storder moves the plates along."""
    from elastocap.lamellae.meniscus import cell_state

    ds, groups = drying(tmp_path_factory)
    d, alpha = float(groups["d"]), float(groups["alpha"])
    V = FIG5["V_over_d"] * d
    m = cell_state(0.5 * np.pi, 0.5 * np.pi, np.array([V * (1 - FIG5["defect"]), V]), d, alpha).M_left
    M0 = float(m[0] - m[1])
    assert abs(M0) > 1e-6
    n0 = FIG5["defect_cell"]
    phi1 = np.asarray(ds["theta"].values[1]) - 0.5 * np.pi  # first output time
    assert np.sign(phi1[n0]) == np.sign(M0) and np.sign(phi1[n0 + 1]) == -np.sign(M0)
    assert abs(phi1[n0]) == pytest.approx(np.abs(phi1).max(), rel=1e-9)


def test_fig5_evaporation_removes_liquid_at_the_rate_of_eq_dvdt(tmp_path_factory):
    from scipy.integrate import quad

    from elastocap.lamellae.meniscus import cell_state
    from elastocap.lamellae.stability import depinning_volume, touchdown_volume

    ds, groups = drying(tmp_path_factory)
    d, alpha = float(groups["d"]), float(groups["alpha"])
    V = np.asarray(ds["volume"].values)
    assert np.all(V[-1] < V[0])  # the liquid evaporates (Eq. dvdt with the corrected sign)
    eps = float(ds["eps"].values)
    s0 = np.asarray(ds["arc_length"].values[0])
    rate = (V[1] - V[0]) / (ds["t"].values[1] - ds["t"].values[0])
    np.testing.assert_allclose(rate, -eps * s0, rtol=2e-2)

    # c_e = int_{V_td}^{V0} dV / s(V) of the vertical cell: the uniform array dries in tau_e
    def inv_s(v):
        return 1.0 / float(cell_state(0.5 * np.pi, 0.5 * np.pi, v, d, alpha).arc_length)

    v_td, v_dep = float(touchdown_volume(d, alpha)) * d, float(depinning_volume(d, alpha)) * d
    V0 = FIG5["V_over_d"] * d
    c_e = quad(inv_s, v_td * (1 + 1e-9), V0, points=[v_dep] if v_td < v_dep < V0 else None, epsrel=1e-9,
               limit=200)[0]
    tau_e_over_tau_m = float(ds["tau_e"].values) / float(ds["tau_m"].values)
    assert eps * tau_e_over_tau_m == pytest.approx(c_e, rel=1e-5)


def test_fig5_fronts_start_at_the_defect_dimers_then_quadrimers(tmp_path_factory):
    n, cell = FIG5["n_plates"], FIG5["defect_cell"]
    ds, _ = drying(tmp_path_factory)
    d = float(ds["d"].values)
    th = np.asarray(ds["theta"].values)
    t = np.asarray(ds["t"].values)
    assert not np.isfinite(ds["dry_time"].values).any()  # the fronts run long before any cell dries
    c = closure(th, d)
    # the first cells to close are at the defect: 'a front ... propagates from the imperfection site'
    # (in the model the smaller cell opens and its two neighbours close, symmetrically)
    k0 = int(np.argmax(c.max(axis=1) >= RULE["formed_closure"] * d))
    first = int(np.argmax(c[k0]))
    assert min((first - cell) % n, (cell - first) % n) <= 1, (first, cell)
    assert c[k0, (cell - 1) % n] == pytest.approx(c[k0, (cell + 1) % n], rel=1e-6)
    # ... and sweeps through the entire domain, both ways at the same pace (mirror symmetry about the cell)
    sizes = [bundle_sizes(row, d) for row in th]
    largest = np.array([max(s) for s in sizes])
    seq = [int(s) for k, s in enumerate(largest) if s > 1 and s != largest[k - 1]]
    assert seq == FIG5["sequence"], seq
    assert largest.max() == FIG5["largest_transient"]
    all_dimers = [k for k, s in enumerate(sizes) if min(s) >= 2]
    assert all_dimers, "the dimer front never covers the whole ring"
    first_quad = int(np.argmax(largest >= 4))
    assert first_quad > k0
    # every plate of the ring is in a bundle of >= 2 before the quadrimers have covered it
    full_quad = [k for k, s in enumerate(sizes) if min(s) >= 4]
    assert not full_quad or all_dimers[0] < full_quad[0]
    mirror = (2 * (cell + 1) - 1 - np.arange(n)) % n  # plate n <-> its image about the defect cell's centre
    phi = th - 0.5 * np.pi
    np.testing.assert_allclose(phi[:, mirror], -phi, atol=1e-6 + 1e-6 * np.abs(phi).max())
    assert t[all_dimers[0]] < FIG5["t_end"]
