"""Final assignments compared as partitions modulo the lattice's symmetries (clusters.py):
label invariance, invariance under the symmetry group, the group itself, and the symmetries of
an initial state within a tolerance."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from elastocap.pillars.clusters import (canonical_partition, lattice_symmetries, map_ids, matching_symmetry,
                                        same_partition, state_symmetries)
from elastocap.pillars.dynamics import initial_tips
from elastocap.pillars.mesh import PillarArray

arrays = st.tuples(st.integers(1, 5), st.integers(1, 5)).map(lambda s: PillarArray(*s))


@st.composite
def assignment(draw):
    a = draw(arrays)
    ids = np.array(draw(st.lists(st.integers(-1, 3), min_size=a.n_pillars, max_size=a.n_pillars)))
    return a, ids


@settings(max_examples=30, deadline=None)
@given(assignment(), st.permutations(range(10, 14)))
def test_a_partition_does_not_depend_on_the_labels(case, labels):
    a, ids = case
    relabelled = np.where(ids >= 0, np.array(labels)[np.maximum(ids, 0)], -1)
    assert np.array_equal(canonical_partition(relabelled), canonical_partition(ids))
    assert same_partition(ids, relabelled) and same_partition(relabelled, ids)


@settings(max_examples=30, deadline=None)
@given(assignment(), st.data())
def test_the_comparison_is_invariant_under_the_lattice_symmetry_group(case, data):
    a, ids = case
    group = lattice_symmetries(a)
    g, h = data.draw(st.sampled_from(group)), data.draw(st.sampled_from(group))
    img = map_ids(ids, g)
    assert same_partition(img, ids, group) and same_partition(ids, img, group)
    # any further image of either side is still the same modulo the group (it is closed)
    assert same_partition(map_ids(img, h), ids, group)
    assert matching_symmetry(ids, img, [g]) is g


@settings(max_examples=20, deadline=None)
@given(arrays)
def test_the_lattice_symmetries_form_its_group(a):
    group = lattice_symmetries(a)
    assert len(group) == (8 if a.nx == a.ny else 4) and group[0].name == "identity"
    if min(a.nx, a.ny) >= 2:  # on a single row or column some maps coincide on the bases
        assert len({tuple(g.perm) for g in group}) == len(group)
    for g in group:
        assert sorted(g.perm) == list(range(a.n_pillars))
        for h in group:  # closed under composition: (h o g) maps pillar k to h.perm[g.perm[k]]
            comp_R = h.R @ g.R
            assert any(np.allclose(f.R, comp_R) and np.array_equal(f.perm, h.perm[g.perm]) for f in group)


def test_different_partitions_differ_under_every_symmetry():
    """A cluster of nine against a fourfold, two dimers and a lone pillar (session 9's 3x3), and
    a mirror image against a pattern that is not one."""
    a = PillarArray(3, 3)
    group = lattice_symmetries(a)
    # k = j nx + i, j = 0 the bottom row: ABB/ABB/.CC read from the top
    ref = np.array([-1, 7, 7, 3, 4, 4, 3, 4, 4])
    assert not same_partition(np.zeros(9, int), ref, group)
    mirror = np.array([1, 1, -1, 4, 4, 5, 4, 4, 5])  # its x-mirror, AAB/AAB/CC. (session 9's k_iface)
    g = matching_symmetry(mirror, ref, group)
    assert g is not None and not same_partition(mirror, ref)
    three_and_one = np.array([-1, 7, 7, 3, 4, 4, 3, 4, 6])  # a threefold and a lone pillar: no image
    assert not same_partition(three_and_one, ref, group)


def test_an_initial_state_keeps_the_symmetries_its_perturbation_does_not_resolve():
    """The scenes' start (boundary rows leaning inwards) is D4-symmetric; a centre tip moved by
    (a, 0) keeps only the maps that fix (a, 0) once a exceeds the tolerance, all of them below."""
    a = PillarArray(3, 3)
    X = initial_tips(a, 0.01, 0.0, np.random.default_rng(0), perturb_boundary=False)
    assert len(state_symmetries(a, X, 1e-12)) == 8
    X[4] = (0.004, 0.0)
    assert len(state_symmetries(a, X, 0.01)) == 8
    assert {g.name for g in state_symmetries(a, X, 0.001)} == {"identity", "mirror y"}
