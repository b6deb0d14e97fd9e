"""Fourfold clusters: the shape verdict does not depend on the cluster's orientation or its
members' order, and the contact state (touching ring / two touching dimers / loose) is read
from the gaps alone (issue 13 section 4; elastocap.pillars.clusters)."""

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from elastocap.pillars.clusters import RHOMBUS_ANGLE, fourfold_contact, fourfold_shapes
from elastocap.pillars.mesh import PillarArray, pillar_bases

A = PillarArray(2, 2)
B = pillar_bases(A)
RHO = A.tip_radius
G0 = 0.1 * 2 * RHO  # the contact gap of the hard-contact model (repulsion_range 0.1)
TOUCH = 2 * G0


def _rhombus(side, theta, phi, centre):
    """Corners of a rhombus of side ``side`` and smallest angle ``theta`` (deg), long diagonal at
    angle ``phi`` (rad), in order around it."""
    h1, h2 = side * np.cos(np.radians(theta / 2)), side * np.sin(np.radians(theta / 2))
    u = np.array([np.cos(phi), np.sin(phi)])
    w = np.array([-u[1], u[0]])
    return np.array([centre - h1 * u, centre - h2 * w, centre + h1 * u, centre + h2 * w])


def _shape(tips, members_order):
    # tips[k] is given to pillar members_order[k]; all four are one cluster
    X = np.empty((4, 2))
    X[members_order] = tips - B[members_order]
    return fourfold_shapes(A, X, np.zeros(4, int))[0]


@hsettings(max_examples=40, deadline=None)
@given(st.floats(60.0, 90.0), st.floats(0.0, 2 * np.pi), st.permutations(range(4)),
       st.floats(0.0, 0.3))
def test_touching_rhombi_and_squares_in_any_orientation(theta, phi, perm, open_frac):
    # four touching tips (every side at the contact gap), any orientation, any assignment of
    # the corners to the pillars: the verdict is the angle's, the contact state 'touching'
    if abs(theta - RHOMBUS_ANGLE) < 0.5:
        theta += 1.0
    s = 2 * RHO + G0
    f = _shape(_rhombus(s, theta, phi, B.mean(axis=0)), np.array(perm))
    assert f["angle"] == pytest.approx(theta, abs=1e-6)
    assert f["shape"] == ("rhombus" if theta < RHOMBUS_ANGLE else "square")
    assert np.allclose(f["side_gaps"], G0)
    members = np.full(4, G0)
    assert fourfold_contact(f["side_gaps"], members, TOUCH) == "touching"
    # the same four tips scaled up about their centre: no side touches any more
    k = 1.0 + (TOUCH + 0.01 + open_frac) / s
    c = B.mean(axis=0)
    f2 = _shape(c + k * (_rhombus(s, theta, phi, c) - c), np.array(perm))
    assert f2["shape"] == f["shape"] and f2["angle"] == pytest.approx(theta, abs=1e-6)
    assert fourfold_contact(f2["side_gaps"], np.full(4, min(f2["side_gaps"])), TOUCH) == "loose"


@hsettings(max_examples=25, deadline=None)
@given(st.floats(0.035, 0.4), st.floats(0.0, 2 * np.pi))
def test_two_touching_dimers_side_by_side_are_dimers_not_a_touching_ring(apart, phi):
    # two dimers at the contact gap, held ``apart`` (edge to edge, beyond the touching range)
    s = 2 * RHO + G0
    t = 2 * RHO + apart
    u = np.array([np.cos(phi), np.sin(phi)])
    w = np.array([-u[1], u[0]])
    c = B.mean(axis=0)
    tips = np.array([c - s / 2 * u - t / 2 * w, c + s / 2 * u - t / 2 * w,
                     c + s / 2 * u + t / 2 * w, c - s / 2 * u + t / 2 * w])
    f = _shape(tips, np.arange(4))
    # each member's nearest fellow member is its dimer partner (the archive's cluster_gap)
    d = np.linalg.norm(tips[:, None] - tips[None], axis=-1) - 2 * RHO
    np.fill_diagonal(d, np.inf)
    assert np.allclose(d.min(axis=1), G0)
    assert fourfold_contact(f["side_gaps"], d.min(axis=1), TOUCH) == "dimers"
    assert f["shape"] == "irregular"  # a rectangle: unequal sides
    assert f["angle"] == pytest.approx(90.0, abs=1e-6)


def test_a_member_without_fellow_gap_is_not_touching_and_shapes_are_checked():
    assert fourfold_contact([G0] * 2 + [1.0] * 2, [G0, G0, G0, np.nan], TOUCH) == "loose"
    with pytest.raises(ValueError):
        fourfold_contact([G0] * 3, [G0] * 4, TOUCH)
