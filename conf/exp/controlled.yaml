# @package _global_
# Scene `controlled` (Fig. 4): 32 plates, plate 0 tilted 0.1% from 90 deg, fixed V/d.
# The paper's cases: python -m pipeline run -m +exp=controlled exp.V_over_d=0.95,0.92,0.8,0.7,0.4
defaults:
  - /exp_schema/controlled@exp
exp:
  scene: controlled
  description: coarsening at controlled liquid volume (Sec. II.D.1, Fig. 4)
  components: [meniscus_full, hinge_elasticity, viscoelastic_damping]
  n_plates: 32
  V_over_d: 0.92
  perturbed_plate: 0
  perturbation: 0.001
  t_end: 600.0
  steady_rate: 1.0e-7
  steady_margin: 1.0e-6
  display_plates: 32
