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


D = 0.25


def test_dimers_and_sign_convention():
    b = bd.detect(dimers(8, 0.1), D)
    assert b.bundle_count[0, 2] == 4 and b.bundle_count[0, 1] == 0
    assert np.all(b.bundle_size == 2)
    # the reversed tilts lean *away* from the right neighbour: the dimers pair the other way
    b2 = bd.detect(2 * H - dimers(8, 0.1), D)
    assert b2.bundle_count[0, 2] == 4
    assert b2.linked[0, 1] and not b2.linked[0, 0]


def test_quadrimer_trimer_singles_and_wrap():
    th = np.full(12, H)
    th[[10, 11, 0, 1]] = H + np.array([-0.3, -0.1, 0.1, 0.3])  # quadrimer across the periodic seam
    th[[4, 5, 6]] = H + np.array([-0.2, 0.0, 0.2])  # trimer
    b = bd.detect(th, D)
    assert b.bundle_count[0, 4] == 1 and b.bundle_count[0, 3] == 1 and b.bundle_count[0, 1] == 5
    assert b.bundle_size[0, 10] == b.bundle_size[0, 1] == 4
    assert b.bundle_id[0, 10] == b.bundle_id[0, 0]
    assert int((np.arange(13) * b.bundle_count[0]).sum()) == 12  # every plate in exactly one bundle


def test_rule_is_the_tip_distance_against_the_spacing():
    """Linked iff 2 a_n < (1 - GAP_FRACTION) d: at the boundary, in both directions."""
    c = bd.GAP_FRACTION
    # a dimer whose tips closed by exactly a fraction f of d: 2 a = d - 2 sin(phi) (same height)
    for f, linked in ((0.9 * c, False), (1.1 * c, True)):
        phi = np.arcsin(0.5 * f * D)
        b = bd.detect(dimers(6, phi), D)
        assert bool(b.linked[0, 0]) is linked and b.bundle_count[0, 2] == (3 if linked else 0)
    np.testing.assert_allclose(bd.tip_distance(dimers(6, 0.1), D)[0, 0], D - 2 * np.sin(0.1), rtol=1e-14)
    # a uniformly tilted array keeps its tip distances d: no bundle, however large the tilt
    for tilt in (0.05, 0.5, 1.0):
        b = bd.detect(np.full(7, H - tilt), D)
        assert b.bundle_count[0, 1] == 7
        np.testing.assert_allclose(bd.tip_distance(np.full(7, H - tilt), D), D, rtol=1e-13)
    assert bd.detect(np.full(5, H), D).bundle_count[0, 1] == 5
    for bad in ((dimers(6, 0.1), -1.0), (dimers(6, 0.1), 0.0)):
        with pytest.raises(ValueError):
            bd.detect(*bad)
    with pytest.raises(ValueError):
        bd.detect(dimers(6, 0.1), D, gap_fraction=1.5)


def test_rule_does_not_depend_on_the_perturbation_amplitude():
    """The same geometry is the same bundle pattern, whatever the run's initial amplitude was;
    a small perturbation of a vertical array is no bundle (the old tilt rule's threshold
    amplitude * pi/2 made a 0.1 % run link what a 5 % run did not)."""
    th = dimers(8, 0.02)  # tips 0.04 L = 16 % of d closer
    assert bd.detect(th, D).bundle_count[0, 2] == 4
    rng = np.random.default_rng(0)
    noise = H + 1e-3 * rng.uniform(-1, 1, 64)  # Fig. 4's perturbation size
    assert bd.detect(noise, D).bundle_count[0, 1] == 64


def test_contact_set_links_whatever_the_distance():
    th = np.full(6, H)
    contact = np.zeros(6, bool)
    contact[[1, 2]] = True  # cells 1 and 2: plates 1-2-3 in contact (a trimer)
    b = bd.detect(th, D, contact)
    assert b.bundle_count[0, 3] == 1 and b.bundle_count[0, 1] == 3
    # a contact set over time, and every cell in contact: one bundle of all plates
    c2 = np.stack([contact, np.ones(6, bool)])
    b2 = bd.detect(np.stack([th, th]), D, c2)
    assert b2.bundle_count[1, 6] == 1 and b2.n_bundles[1] == 1 and np.all(b2.bundle_size[1] == 6)
    with pytest.raises(ValueError):
        bd.detect(th, D, np.zeros(5, bool))
    assert "contact set" in bd.rule_comment() and f"{bd.GAP_FRACTION:g}" in bd.rule_comment()


def test_vectorised_over_time_matches_rows():
    rng = np.random.default_rng(3)
    th = H + 0.05 * rng.uniform(-1, 1, (50, 17))
    b = bd.detect(th, D)
    assert 0 < b.linked.mean() < 1
    for k in (0, 7, 49):
        bk = bd.detect(th[k], D)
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


def test_stage_reads_the_contact_set_and_states_the_rule():
    """pipeline.stages.bundles.analyse: links from the archive's contact(t, cell) too, and the
    rule in each bundle variable's comment."""
    import xarray as xr

    from pipeline.stages.bundles import CONTACT_VAR, analyse

    th = np.full((2, 6), H)
    contact = np.zeros((2, 6), np.int8)
    contact[1, [1, 2]] = 1
    ds = xr.Dataset({"theta": (("t", "plate"), th), "d": ((), D), CONTACT_VAR: (("t", "cell"), contact)},
                    coords={"t": [0.0, 1.0]})
    a = analyse(ds)
    np.testing.assert_array_equal(a["bundle_count"].values[:, 3], [0, 1])
    assert a["bundle_size"].attrs["comment"] == bd.rule_comment()
    assert float(a["bundle_gap_fraction"].values) == bd.GAP_FRACTION
    assert analyse(ds.drop_vars(CONTACT_VAR))["bundle_count"].values[1, 1] == 6
