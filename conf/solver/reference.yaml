# Reference: much tighter than `accurate`, used only as the "exact" answer that
# `python -m pipeline accuracy` measures the other presets against (slow; not for production).
# output_dt is left at its default so that time series of every preset share one time grid.
preset: reference
meniscus_root_tol: 1e-15
meniscus_max_iter: 200
rtol: 1e-11
atol: 1e-14
max_step: 0.25
event_tol: 1e-12
n_volumes: 8000
mesh_size: 0.04
element_order: 2
newton_tol: 1e-13
newton_max_iter: 100
continuation_steps: 2
elastica_table_n: 16000
ring_segments: 48
layer_growth: 1.2
layer_first: 0.13333
pillar_dyn_mesh_size: 0.15
pillar_dyn_atol: 1.0e-4
pillar_dyn_dt_max: 1.0
