"""Speed changes of the lamella model that must not change a single bit of its results."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from elastocap.lamellae.array_model import ArrayModel, _assemble_csc, _jacobian_pattern


@pytest.mark.parametrize("n", [2, 3, 4, 7, 100])
def test_jacobian_assembly_is_coo_to_csc_bit_for_bit(n):
    """The precomputed CSC layout gives exactly what coo_matrix(...).tocsc() gives: structure,
    explicit zeros, and the duplicates (the diagonal; everything at N = 2) summed in the same order."""
    rng = np.random.default_rng(n)
    rows, cols = _jacobian_pattern(n)
    for trial in range(5):
        vals = rng.standard_normal(rows.size) * 10.0 ** rng.integers(-8, 8, rows.size)
        vals[rng.random(rows.size) < 0.2] = 0.0  # dry cells: zero rows and columns
        ref = sp.coo_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n)).tocsc()
        got = _assemble_csc(vals, n)
        assert got.format == "csc" and got.shape == ref.shape
        np.testing.assert_array_equal(got.indptr, ref.indptr)
        np.testing.assert_array_equal(got.indices, ref.indices)
        assert got.data.tobytes() == ref.data.tobytes()


def test_model_jacobian_unchanged_on_a_drying_state():
    """ArrayModel.jacobian at a tilted, partly dry state equals the coo route entry for entry."""
    n = 12
    rng = np.random.default_rng(1)
    m = ArrayModel(n=n, d=0.33, alpha=np.deg2rad(20.0), k_b=10.0, eps=2e-3)
    theta = 0.5 * np.pi + 0.02 * rng.standard_normal(n)
    V = np.full(n, 0.9 * 0.33)
    wet = np.ones(n, bool)
    wet[[3, 4]] = False
    J = m.jacobian(theta, V, wet)
    import elastocap.lamellae.array_model as am

    orig = am._assemble_csc
    try:
        am._assemble_csc = lambda vals, n: sp.coo_matrix((vals, _jacobian_pattern(n)), shape=(2 * n, 2 * n)).tocsc()
        J_ref = m.jacobian(theta, V, wet)
    finally:
        am._assemble_csc = orig
    np.testing.assert_array_equal(J.indptr, J_ref.indptr)
    np.testing.assert_array_equal(J.indices, J_ref.indices)
    assert J.data.tobytes() == J_ref.data.tobytes()


@pytest.mark.parametrize("spread", [1e-3, 0.05, 0.5, 2.0])
def test_tip_gaps_is_the_plain_form_bit_for_bit(spread):
    """tip_gaps (one trigonometric evaluation, views for plate n+1, max/min for the clip, a
    guarded division) equals the plain form on near-vertical, tilted, crossing and parallel
    plates, 1-d and 2-d."""
    from elastocap.lamellae.array_model import _tip_gaps_plain, tip_gaps

    rng = np.random.default_rng(int(spread * 1000))
    for k in range(60):
        n = int(rng.integers(2, 120))
        shape = (n,) if k % 3 else (int(rng.integers(1, 4)), n)
        th = 0.5 * np.pi + spread * rng.standard_normal(shape)
        if k % 7 == 0:
            th[..., :2] = th[..., :1]  # parallel neighbours: det = 0
        d = float(rng.choice([0.05, 0.1, 0.33, 0.8]))
        got, ref = tip_gaps(th, d), _tip_gaps_plain(th, d)
        assert got.shape == ref.shape and got.tobytes() == ref.tobytes()


def test_contact_event_shortcut_bound():
    """The early exit of _contact_event: the bound is at least every detection gap it uses (so a
    step with every gap above it has no event), and a gap just below it falls through."""
    from elastocap.lamellae import dynamics as ld

    s = ld.IntegratorSettings()
    g_rel = np.array([0.0, 0.0, 0.01, 0.0])
    bound = ld._max_detect_gap(s, g_rel)
    assert bound >= max(s.contact_gap, ld.CLOSE_GAP, 0.5 * g_rel.max())
    armed = np.array([True, False, False, True])
    assert np.all(ld._detect_gap(s, armed) <= bound)
    assert ld._max_detect_gap(s, None) == max(s.contact_gap, ld.CLOSE_GAP)
