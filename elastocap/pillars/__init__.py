r"""Pillars: a square array of elastic pillars whose tips pin a liquid surface (paper Sec. III).

Dimensionless statement (as in :mod:`.interface`).  Lengths are in units of the pillar
spacing ``D`` (tip radius ``rho = R/D``, pillar length ``ell = L/D``, tip displacements
``X`` and elevations ``h``), volumes in ``D^3`` (usually quoted as ``V/Vflat``), the
liquid pressure in ``sigma / D``, forces in ``sigma D``, energies in ``sigma D^2``; the
pillar's bending enters through the single group ``B = EI / (L^2 sigma D)``.

Modules, with the paper's equations they hold:

- :mod:`.elastica`: the large-deflection elastica of one pillar, tip force and tip height
  (Eq. 2Drod and its errata).
- :mod:`.mesh`: the multiply connected domain between the tips, triangulated, with graded
  ring layers at the tip edges; the tip cutoffs shared by the mesh motion and the forces.
- :mod:`.interface`: the constant-mean-curvature surface pinned on the tip edges, by
  finite elements (Eq. 3Dinterface, the volume constraint), pressure and tip forces:
  settings, presets, :func:`solve_interface` and its solution; the discretisation is in
  :mod:`.interface_fe`, the Newton solver in :mod:`.interface_newton`, the existence search
  in :mod:`.interface_existence`.
- :mod:`.stability`: the Jacobian of the tip forces of the vertical array, critical volume
  and primary mode.

Public names are importable from this package; the submodules are loaded on first use.
Nothing here imports :mod:`elastocap.lamellae`.
"""

from __future__ import annotations

from elastocap._lazy import lazy_names

_PUBLIC = {
    "elastica": ("ElasticaTolerances", "ElasticaTable", "tip_force_and_height",
                 "tip_force_jacobian", "elastica_exact", "elastica_shooting"),
    "mesh": ("PillarArray", "pillar_bases", "make_mesh", "moved_mesh", "check_tip_positions",
             "tip_cutoff", "cutoff_radii", "tip_room", "layer_width", "tip_rings"),
    "interface": ("InterfaceSolverSettings", "InterfaceSolution", "solve_interface",
                  "existence_limit", "flat_volume", "pressure_bound", "layer_fits"),
    "stability": ("stability_spectrum", "critical_volume", "primary_mode", "elastic_forces_and_heights"),
}
# tip_force_jacobian exists in both elastica and stability; the package name means the
# elastica's (one pillar); the array's is elastocap.pillars.stability.tip_force_jacobian.
__getattr__, __dir__, __all__ = lazy_names(__name__, _PUBLIC)
