"""elastocap.lamellae.dimer: each volume of a batch gets its own time to steady state.

(The batched integrator stops at one event, when the slowest volume is steady; its time used to
be reported for every volume, e.g. t_steady = 782.2 at every V/d of the bifurcation archive.)
"""

import numpy as np

from elastocap.lamellae.dimer import simulate_dimers

D, ALPHA, KB = 0.25, np.deg2rad(10.0), 13.239187996469552


def test_t_steady_is_per_volume_and_matches_a_single_run():
    v = np.array([0.93, 0.85]) * D
    batch = simulate_dimers(v, D, ALPHA, KB)
    assert np.all(np.isfinite(batch.t_steady))
    # critical slowing down: the volume nearer V* = 0.9394 d takes longer
    assert batch.t_steady[0] > 1.5 * batch.t_steady[1]
    alone = simulate_dimers(v[1:], D, ALPHA, KB)
    # the batch resolves a row's crossing on its own (coarser) step times, and a rate of
    # steady_tol = 1e-10 is at the integrator's error level: the same time to within 50 %
    assert abs(batch.t_steady[1] - alone.t_steady[0]) < 0.5 * alone.t_steady[0]
    np.testing.assert_allclose(batch.phi[1], alone.phi[0], rtol=1e-6)
