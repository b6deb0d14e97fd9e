# Accurate: tight tolerances and fine meshes, slower.
preset: accurate
meniscus_root_tol: 1e-14
rtol: 1e-9
atol: 1e-12
max_step: 2.0
n_volumes: 4000
mesh_size: 0.08
element_order: 2
newton_tol: 1e-12
elastica_table_n: 8000
ring_segments: 24
layer_growth: 1.4
layer_first: 0.26667
pillar_dyn_mesh_size: 0.2
pillar_dyn_atol: 3.0e-4
