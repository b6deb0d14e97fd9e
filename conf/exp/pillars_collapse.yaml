# @package _global_
# Scene `pillars_collapse`: the volume below which the vertical array collapses, measured from the
# dynamics (growth rate of a small random perturbation at fixed V/V_flat, its zero on a volume
# grid) against the linear-stability critical volume of `pillars_stability` (issue 13 section 4).
# The dynamics keys are pillars_2x2's (pipeline/scenes/_pillars_dynamics.py); see
# pipeline/scenes/pillars_collapse.py and docs/pillars.md ("Collapse volume from the dynamics").
defaults:
  - /exp_schema/pillars_collapse@exp
  - override /geometry: pillars
  - override /material: epoxy_ethanol
exp:
  scene: pillars_collapse
  description: collapse volume of the vertical pillar array from the dynamics against linear stability
  components: [pinned_interface, elastica, tip_repulsion, jacobian_stability]
  nx: 2
  ny: 2
  volumes: [0.962, 0.964, 0.966, 0.968, 0.970]
  amplitudes: [0.001, 0.003]   # D; the same seeded pattern, scaled
  fit_start: 22.0            # tau_m: the next mode (slower by the gap of J's top eigenvalues / k_b) has decayed
  x_linear: 0.02             # D
  growth_tol: 1.0e-3         # per-step error tolerance as a fraction of the amplitude
  growth_dt_max: 1.0         # tau_m
  linear: brent              # none | grid | brent
  t_max: 45.0                # tau_m, each run
  boundary_tilt: 0.0         # the random perturbation alone
  perturb_boundary: true     # every tip of a 2x2 is a boundary tip
  steady_speed: 1.0e-9       # runs end at t_max (a decaying perturbation is not "steady" here)
  snapshot_interval: 100.0
  grid_points_per_spacing: 4
  mesh: symmetric            # symmetric (the linear analysis mesh, moved) | dynamics (built at the perturbed tips)
