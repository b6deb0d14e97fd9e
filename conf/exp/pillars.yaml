# @package _global_
# Scene `pillars`: 14x14 pillar array coalescing into fourfold clusters (Figs 6d-g, 7a, Movie 5).
# Evaporation from a volume where the vertical array is stable (V_start, above the critical
# V/V_flat ~0.966 of pillars_stability) down to the paper's volume V_end, then held until steady
# state; see pipeline/scenes/_pillars_dynamics.py and docs/pillars-dynamics.md.
defaults:
  - /exp_schema/pillars@exp
  - override /geometry: pillars
  - override /material: epoxy_ethanol
exp:
  scene: pillars
  description: 14x14 pillar array coalescing into fourfold clusters (Figs 6d-g, 7a, Movie 5)
  components: [pinned_interface, elastica, tip_repulsion, evaporation]
  nx: 14
  ny: 14
  volume_path: evaporation   # evaporation | fixed (fixed: V/V_flat = V_end from the start)
  V_start: 0.97
  V_end: 0.90
  evaporation_rate: 0.1 1/s  # d(V/V_flat)/dt, with units (converted with the material tau_m)
  boundary_tilt: 0.01         # D, inwards
  perturbation: 0.005        # D, uniform random on the interior tips
  perturb_boundary: false
  t_max: 200.0               # tau_m
  wall_time_limit: null      # s; stop and archive the state reached (null: no limit)
  steady_speed: 1.0e-3       # D per tau_m (two-step average)
  repulsion_range: 0.1       # tip diameters (paper: 10 %)
  repulsion_strength: 0.05   # sigma D at half the range
  contact: repulsion          # repulsion (paper's force) | constraint (its hard-contact limit: gaps held at the range)
  min_gap_fraction: 0.2
  snapshot_interval: 2.0     # tau_m
  snapshot_times: []
  grid_points_per_spacing: 16
  cluster_contraction: 0.8
  square_tol: 0.1              # fourfold shape: unequal / mean shortening of the sides (else irregular); equal sides: rhombus below 75 deg (clusters.py)
