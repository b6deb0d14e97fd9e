r"""The equation of motion of a hinged plate (paper Sec. II.B, Eq. 1storder, sign derived).

The one copy used by the array integrator (:mod:`.dynamics`: right-hand side and output
observables) and the two-plate dimer simulations (:mod:`.dimer`).

Plate ``n`` (tilt ``theta_n`` from the horizontal) has the hinge energy
``k/2 (theta_n - pi/2)^2`` and feels the capillary moment ``sigma L M_n`` with
``M_n = -dE_cells/dtheta_n`` at fixed volumes.  Overdamped, with the damping ``C = tau_m k``
(Appendix C), ``C dtheta_n/dt = -k (theta_n - pi/2) + sigma L M_n``; in units of ``tau_m`` and
with ``k_b = k / (sigma L)``:

    dtheta_n/dt = -(theta_n - pi/2) + M_n / k_b

(the paper prints ``+ sigma L M_n`` on the left-hand side, which climbs the energy:
docs/errata/lamellae-dynamics.md section 1).
"""

from __future__ import annotations

import numpy as np


def plate_rates(theta, M, k_b):
    """dtheta/dt of Eq. 1storder (module docstring); any shape, ``M`` broadcast with ``theta``."""
    return -(np.asarray(theta) - 0.5 * np.pi) + np.asarray(M) / k_b
