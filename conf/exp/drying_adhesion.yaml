# @package _global_
# Scene `drying_adhesion` (Fig. 1a, Movie 1): the `drying` scene under the finite-depth law with a
# work of adhesion between contacting tips (material.adhesion, set here). Its default (3 mJ/m^2)
# gives Fig. 1a's end state (the quadrimers separate, the dimers persist): docs/adhesion.md.
defaults:
  - /exp_schema/drying_adhesion@exp
model:
  evaporation: diffusive
material:
  adhesion: 0.003 J/m^2
exp:
  scene: drying_adhesion
  description: drying with contact adhesion (Fig. 1a)
  components: [meniscus_full, hinge_elasticity, viscoelastic_damping, evaporation, contact, adhesion, end_menisci]
  n_plates: 100
  V_over_d: 0.92
  defect_cell: 98
  defect: 0.02
  drying_time: 7 s
  t_end: 4000.0
  t_after_dry: 5.0
  display_plates: 32
