# @package _global_
# Scene `drying` (Fig. 5a-b, Movie 3): 100 vertical plates, V_n/d = 0.92, the paper's V_99
# (1-based) = cell 98 (0-based) 2% smaller; dries in about 7 s = 311 tau_m.
defaults:
  - /exp_schema/drying@exp
exp:
  scene: drying
  description: drying-induced coalescence with one defect cell (Sec. II.D.2, Fig. 5a-b)
  components: [meniscus_full, hinge_elasticity, viscoelastic_damping, evaporation]
  n_plates: 100
  V_over_d: 0.92
  defect_cell: 98
  defect: 0.02
  drying_time: 7 s
  t_end: 4000.0   # safety bound: the run ends when every cell is dry (all_dry) or the liquid is trapped
  t_after_dry: 5.0
  display_plates: 32
