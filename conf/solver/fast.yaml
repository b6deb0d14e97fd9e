# Fast: looser tolerances and coarser meshes; see the measured speed-accuracy table in the README.
preset: fast
meniscus_root_tol: 1e-10
rtol: 1e-4
atol: 1e-7
max_step: 25.0
n_volumes: 400
mesh_size: 0.2
element_order: 2
newton_tol: 1e-8
elastica_table_n: 500
ring_segments: 8
layer_growth: 2.0
layer_first: 0.6
min_angle: 25.0
continuation_steps: 1
# 0.15 D (0.3 D until session 11): with these tip layers 0.3 D gives onset forces far off the
# converged ones (the bench_pillars_onset block of docs/pillars-dynamics.md, and the commit message)
pillar_dyn_mesh_size: 0.15
pillar_dyn_atol: 3.0e-3
