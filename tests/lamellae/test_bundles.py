"""Bundle detection (elastocap.lamellae.bundles) on synthetic tilt arrays."""

import numpy as np
import pytest

from elastocap.lamellae import bundles as bd


H = 0.5 * np.pi


def dimers(N, phi):
    th = np.full(N, H)
    th[0::2] -= phi  # even plates lean right (+x), towards their right neighbour
    th[1::2] += phi
    return th


def test_dimers_and_sign_convention():
    b = bd.detect(dimers(8, 0.1), 0.01)
    assert b.bundle_count[0, 2] == 4 and b.bundle_count[0, 1] == 0
    assert np.all(b.bundle_size == 2)
    # the reversed tilts lean *away* from the right neighbour: the dimers pair the other way
    b2 = bd.detect(2 * H - dimers(8, 0.1), 0.01)
    assert b2.bundle_count[0, 2] == 4
    assert b2.linked[0, 1] and not b2.linked[0, 0]


def test_quadrimer_trimer_singles_and_wrap():
    th = np.full(12, H)
    th[[10, 11, 0, 1]] = H + np.array([-0.3, -0.1, 0.1, 0.3])  # quadrimer across the periodic seam
    th[[4, 5, 6]] = H + np.array([-0.2, 0.0, 0.2])  # trimer
    b = bd.detect(th, 0.05)
    assert b.bundle_count[0, 4] == 1 and b.bundle_count[0, 3] == 1 and b.bundle_count[0, 1] == 5
    assert b.bundle_size[0, 10] == b.bundle_size[0, 1] == 4
    assert b.bundle_id[0, 10] == b.bundle_id[0, 0]
    assert int((np.arange(13) * b.bundle_count[0]).sum()) == 12  # every plate in exactly one bundle


def test_threshold_and_vertical():
    th = dimers(6, 0.01)
    assert bd.detect(th, 0.05).bundle_count[0, 1] == 6  # gradient 0.02 < threshold
    assert bd.detect(th, 0.015).bundle_count[0, 2] == 3
    assert bd.detect(np.full(5, H), 0.0).bundle_count[0, 1] == 5
    with pytest.raises(ValueError):
        bd.detect(th, -1.0)


def test_vectorised_over_time_matches_rows():
    rng = np.random.default_rng(3)
    th = H + 0.2 * rng.uniform(-1, 1, (50, 17))
    b = bd.detect(th, 0.05)
    for k in (0, 7, 49):
        bk = bd.detect(th[k], 0.05)
        np.testing.assert_array_equal(bk.bundle_size[0], b.bundle_size[k])
        np.testing.assert_array_equal(bk.bundle_count[0], b.bundle_count[k])
    np.testing.assert_array_equal((np.arange(18) * b.bundle_count).sum(axis=1), 17)
    assert np.all(bd.largest_bundle(b.bundle_size) == b.bundle_size.max(axis=1))


def test_front_positions():
    N = 20
    sizes = np.ones((3, N), int)
    sizes[1, 8:12] = 2  # around cell 9 (origin 9.5): plates 8..11
    sizes[2, 4:16] = 2
    sizes[2, 8:12] = 4
    r, lft = bd.front_positions(sizes, 9.5, 2)
    assert np.isnan(r[0]) and np.isnan(lft[0])
    assert r[1] == pytest.approx(1.5) and lft[1] == pytest.approx(1.5)
    assert r[2] == pytest.approx(5.5) and lft[2] == pytest.approx(5.5)
    r4, _ = bd.front_positions(sizes, 9.5, 4)
    assert r4[2] == pytest.approx(1.5)
