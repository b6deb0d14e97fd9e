# @package _global_
# Scene `drying_random` (Fig. 5c-d, Movie 4): 100 plates, uniform random perturbations of at
# most 5% on theta_n = 90 deg and V_n/d = 0.92, seeded by `seed`.
defaults:
  - /exp_schema/drying_random@exp
exp:
  scene: drying_random
  description: drying with random initial perturbations (Sec. II.D.2, Fig. 5c-d)
  components: [meniscus_full, hinge_elasticity, viscoelastic_damping, evaporation]
  n_plates: 100
  V_over_d: 0.92
  amplitude: 0.05
  drying_time: 7 s
  t_end: 4000.0   # safety bound: the run ends when every cell is dry (all_dry) or the liquid is trapped
  t_after_dry: 5.0
  display_plates: 31
