"""Session 9: the multirate stepper's refined sets are sets of components (interleaved theta_i ->
2i, V_i -> 2i+1), which the mirror image of an array about a cell maps onto each other (q ->
4d + 2 - q), so a mirror-symmetric array stays symmetric under the refinement; the subset
right-hand side and Jacobian on any component set equal the full ones."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from elastocap.lamellae import dynamics as ld
from elastocap.lamellae import meniscus
from elastocap.lamellae import multirate as mr

D, ALPHA, KB = 0.25, np.pi / 6, 13.239187996469552
TOL = meniscus.MeniscusTolerances(root_tol=1e-13)
H = 0.5 * np.pi

# the same random wet array (12 plates, random tilts and volumes, some cells dry) as the
# subset right-hand side tests of test_stepper_multirate.py
from test_stepper_multirate import _N_SUB as N, _random_array as _array  # noqa: E402


_qsets = st.lists(st.integers(0, 2 * N - 1), min_size=1, max_size=2 * N - 1, unique=True).map(
    lambda s: np.array(sorted(s)))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 16), Q=_qsets, dry=st.sets(st.integers(0, N - 1), max_size=3))
def test_component_subset_rhs_and_jacobian_equal_the_full_ones(seed, Q, dry):
    """Any component set (a plate without its cell, a cell without its plate, several clusters,
    wrapping round, next to dry cells): the subset right-hand side and the Jacobian rows equal the
    full evaluation and ArrayModel.jacobian on those components to round-off."""
    m, rhs, y = _array(seed, dry)
    idx = mr._stk(Q, N)
    outer = lambda t, c: y[c]  # noqa: E731
    sub = mr.SubsetRhs(rhs)
    np.testing.assert_allclose(sub.of_q(0.0, Q, y[idx], outer), rhs(0.0, y)[idx], rtol=1e-13, atol=1e-15)
    band = sub.band_q(0.0, Q, y[idx], outer)
    J = m.jacobian(y[:N], y[N:], rhs.wet).toarray()
    got = np.zeros((Q.size, 2 * N))
    rows = {int(q): k for k, q in enumerate(Q)}
    for oi, o in enumerate(mr._OFF):
        for c in range(2 * N):
            r = (c + o) % (2 * N)
            if r in rows:
                got[rows[r], mr._stk(c, N)] += band.B[oi, c]
    want = J[idx]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def _mirror_run(defect_rtol):
    """A wet vertical array of N plates whose cell 4 holds less liquid (mirror-symmetric about
    cell 4: plate 4 - k mirrors plate 5 + k, cell 4 - k mirrors cell 4 + k), integrated by the
    multirate stepper through the transient the defect starts; the largest mirror asymmetry of
    the tilts and volumes at the end, and the stepper's refined work."""
    m = ld.ArrayModel(n=N, d=D, alpha=ALPHA, k_b=KB, tol=TOL, derivatives="exact")
    V = np.full(N, 0.9 * D)
    V[4] *= 0.7
    theta = np.full(N, H)
    rhs = ld._Rhs(m, np.ones(N, bool))
    s = mr.MultirateStepper(rhs, rhs.jac, 0.0, np.concatenate([theta, V]), 3.0, defect_rtol, 1e-3 * defect_rtol,
                            1.0, 0.05)
    while s.status == "running":
        s.step()
    assert s.status == "finished", s.message
    th, Vs = s.y[:N], s.y[N:]
    k = np.arange(N // 2)
    asym_th = np.abs(th[(4 - k) % N] + th[(5 + k) % N] - np.pi).max()
    asym_V = np.abs(Vs[(4 - k) % N] - Vs[(4 + k) % N]).max()
    return max(asym_th, asym_V), s.stats


def test_refinement_keeps_the_mirror_symmetry():
    """The refined sets grow symmetrically in q, so a mirror-symmetric array stays symmetric to
    round-off while refined sets are used (sets of units, plate i with the cell on its right,
    are not mirror images of each other: session 8's stepper broke the symmetry by about the
    tolerance, which the pairing instability of the defect scene amplifies)."""
    asym, stats = _mirror_run(1e-6)
    assert stats["refined_steps"] > 0
    assert asym < 1e-11, asym
