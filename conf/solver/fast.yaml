# Fast: looser tolerances and coarser meshes; see the measured speed-accuracy table in the README.
preset: fast
meniscus_root_tol: 1e-10
rtol: 1e-4
atol: 1e-7
max_step: 25.0
n_volumes: 400
mesh_size: 0.14
element_order: 1
newton_tol: 1e-8
elastica_table_n: 500
pillar_dyn_mesh_size: 0.5
pillar_dyn_atol: 3.0e-3
