"""A warm solve's mesh, moved with the tips step after step, must discretise them as a fresh mesh
would (issue 13: a 2x2 run's warm forces were off by 5e-4 to 5e-2 sigma D where a fresh mesh is
off by 6e-5; docs/pillars-dynamics.md, "warm-solve force error").  Two ways it did not: the moves
added up without bound (each one was checked against the previous solve only), and tips that
closed in kept the circle segments of their wider gap (:func:`tip_ring_segments`)."""

from dataclasses import replace

import numpy as np

from elastocap.pillars.interface import PRESETS, PillarArray, flat_volume, solve_interface
from elastocap.pillars.mesh import (MOVE_LIMIT, make_mesh, moved_mesh, moved_mesh_fits, pillar_bases,
                                    tip_ring_segments, tip_room)

A22 = PillarArray(2, 2)
VF = flat_volume(A22)
FAST = replace(PRESETS["fast"], mesh_size=0.3)  # the dynamics mesh of the fast preset
#: a clustered 2x2 (x-pairs 0.05 D apart, y-pairs 0.22 D: the last state of a `fast` 2x2 run at
#: V/V_flat 0.90 rounded, perturbed so that no force vanishes by symmetry) and its tip heights
X_END = np.array([[0.398, 0.312], [-0.399, 0.312], [0.398, -0.312], [-0.399, -0.312]]) \
    + np.random.default_rng(5).uniform(-1e-3, 1e-3, (4, 2))
H = np.full(4, 2.18)
OPEN = np.array([[-1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])  # x-pairs apart


def test_moved_mesh_fits_bounds_the_drift_since_the_build_and_the_segments():
    c = pillar_bases(A22) + X_END + 0.006 * OPEN  # x gaps 0.062 D: 8 segments
    m = make_mesh(A22, X_END + 0.006 * OPEN, FAST)
    assert np.array_equal(m.built_centres, c)
    assert moved_mesh_fits(A22, m, c, FAST)
    room = tip_room(A22, c) - A22.tip_radius
    d = np.array([0.0, 1.0])  # along y: the x gaps (and the segments) stay
    for f, fits in ((0.9 * MOVE_LIMIT, True), (1.1 * MOVE_LIMIT, False)):
        c1 = c + f * room.min() * d
        assert moved_mesh_fits(A22, m, c1, FAST) is fits
        # the record moves with the mesh: a moved mesh is judged against where it was built
        mm = moved_mesh(m, A22, c, c1 - c)
        assert np.array_equal(mm.built_centres, c) and moved_mesh_fits(A22, mm, c1, FAST) is fits
    # the x-pairs closed to 0.05 D need 16 segments: a mesh of 8 no longer fits, however close
    c_end = pillar_bases(A22) + X_END
    assert np.all(tip_ring_segments(A22, c_end, FAST) > m.ring_segments)
    assert np.max(np.linalg.norm(c_end - c, axis=1)) < MOVE_LIMIT * room.min()
    assert not moved_mesh_fits(A22, m, c_end, FAST)


def test_warm_chain_of_closing_tips_has_the_fresh_mesh_error():
    # the x-pairs close from 0.062 to 0.050 D in six warm solves, each a move the solver follows
    # with its mesh; before, the chain kept the start's 8 segments and its forces were off the
    # finer preset's by 3.4e-4, five times the fresh mesh's 6.3e-5 (now 2.6e-5; unperturbed tips)
    X0 = X_END + 0.006 * OPEN
    sol = solve_interface(A22, X0, H, 0.9 * VF, FAST)
    for f in np.arange(1, 7) / 6:
        sol = solve_interface(A22, X0 + f * (X_END - X0), H, 0.9 * VF, FAST, initial=sol)
    fresh = solve_interface(A22, X_END, H, 0.9 * VF, FAST)
    ref = solve_interface(A22, X_END, H, 0.9 * VF, PRESETS["default"])
    assert np.abs(fresh.forces).max() > 1e-2  # no force vanishes by symmetry
    e_fresh = np.abs(fresh.forces - ref.forces).max()
    e_warm = np.abs(sol.forces - ref.forces).max()
    assert np.array_equal(sol.mesh.ring_segments, fresh.mesh.ring_segments)
    assert e_warm <= 1.5 * e_fresh, (e_warm, e_fresh)


def test_dynamics_evaluations_stay_within_remesh_fraction_of_their_mesh_build():
    # tips walking towards the centre in moves the solver follows with its mesh (each below its
    # per-move bound): before, one mesh was moved all the way (the 2x2 run's drifted 0.74 of the
    # room); now every evaluation's mesh is within remesh_fraction of the room of where it was built
    from elastocap.pillars.dynamics import DynamicsSettings, TipDynamics, VolumePath, room

    st = DynamicsSettings()
    m = TipDynamics(A22, 0.08925, 0.119, FAST, st, VolumePath(0.95, 0.95),
                    elastic=lambda X: (0.119 * np.asarray(X), np.full(len(X), A22.pillar_length)))
    b = pillar_bases(A22)
    d = np.array([1.0, 1.0]) - b
    d = d / np.linalg.norm(d, axis=1, keepdims=True) + np.random.default_rng(6).uniform(-0.2, 0.2, (4, 2))
    built = set()
    for k in range(12):
        X = 0.01 * k * d
        ev = m(0.0, X)
        m.anchor = ev.sol
        c = b + X
        drift = np.linalg.norm(c - ev.sol.mesh.built_centres, axis=1)
        assert np.all(drift <= st.remesh_fraction * room(A22, c) * (1 + 1e-9)), k
        built.add(ev.sol.mesh.built_centres.tobytes())
    assert len(built) >= 2  # it was rebuilt on the way
    fresh = solve_interface(A22, X, np.full(4, A22.pillar_length), 0.95 * VF, FAST)
    ref = solve_interface(A22, X, np.full(4, A22.pillar_length), 0.95 * VF, PRESETS["default"])
    assert np.abs(ev.F_sigma - ref.forces).max() <= 2.0 * np.abs(fresh.forces - ref.forces).max()
