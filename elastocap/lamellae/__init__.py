r"""Lamellae: rigid plates on elastic hinges joined by 2D menisci (paper Sec. II).

Dimensionless statement (as in :mod:`.dynamics`).  Lengths are in units of the plate
height ``L`` (spacing ``d = D/L``), volumes per unit depth in ``L^2``, moments per unit
depth in ``sigma L``, energies per unit depth in ``sigma L^2``; the hinge enters as
``k_b = k / (sigma L)`` (Eq. k, :mod:`elastocap.derived`) and time is in units of the
damping time ``tau_m`` (Appendix C).

Modules, with the paper's equations they hold:

- :mod:`.meniscus`: one cell's meniscus, pinned or sliding at the critical angle
  (Eqs. pin_V, slide_V, the capillary moments); numpy reference.
- :mod:`.meniscus_jit`: the same, compiled (numba kernels, ahead of time where possible).
- :mod:`.stability`: Bloch-wave stability of the vertical array, k1, k2, V*, the dimer
  cubic coefficient (Sec. II.C, Fig. 3).
- :mod:`.dynamics`: the equation of motion of the array with evaporation (Eqs. 2Ddynamics,
  dvdt; Sec. II.D).
- :mod:`.eom`: the equation of motion of a plate (Eq. 1storder, sign derived), one copy.
- :mod:`.array_model`: the array's rates, energy, Jacobian; :mod:`.observables`: output fields.
- :mod:`.evaporation`: Eq. dvdt and the finite-depth law (cell ends), calibration of eps.
- :mod:`.contact`: tips in contact as a unilateral constraint; JKR pull-off (adhesion).
- :mod:`.dimer`: two-plate periodic simulations (Fig. 3b).
- :mod:`.bundles`: bundle detection on tilt arrays.

Public names are importable from this package; the submodules are loaded on first use
so that ``import elastocap.lamellae`` stays cheap.  Nothing here imports
:mod:`elastocap.pillars`.
"""

from __future__ import annotations

from elastocap._lazy import lazy_names

_PUBLIC = {
    "meniscus": ("MeniscusTolerances", "CellState", "CellDerivatives", "cell_state",
                 "cell_state_derivatives", "plate_moments", "plate_moments_jacobian"),
    "stability": ("Stiffness", "CriticalVolumes", "PrimaryMode", "vertical_array_stiffness",
                  "closed_form_stiffness", "bloch_eigenvalues", "critical_volumes",
                  "primary_mode", "depinning_volume", "touchdown_volume",
                  "dimer_cubic_coefficient", "dimer_asymptotic_amplitude"),
    "dynamics": ("ArrayModel", "IntegratorSettings", "Trajectory", "integrate",
                 "evaporation_rate", "tip_gaps"),
    "dimer": ("DimerSettings", "DimerResult", "simulate_dimers", "dimer_coarsening_eigenvalue"),
    "contact": ("ContactSet", "face_gaps", "contact_bundles", "pull_off_force"),
    "evaporation": ("EvaporationRate", "evaporating_length"),
    "eom": ("plate_rates",),
    "bundles": ("Bundles", "detect", "largest_bundle", "front_positions"),
}
__getattr__, __dir__, __all__ = lazy_names(__name__, _PUBLIC)
