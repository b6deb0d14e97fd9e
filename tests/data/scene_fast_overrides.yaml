# One small, fast run of every scene (a few seconds each), used by the reliability tests
# (tests/pipeline/test_reliability_cf.py: each scene's archive must pass the CF checker).
# A new scene in pipeline/scenes needs a line here; the test says so when one is missing.
# `++key=value` sets a key whether or not the scene's conf/exp YAML lists it.
params: []
controlled: [++exp.n_plates=4, ++exp.t_end=20]
drying: [++exp.n_plates=4, ++exp.defect_cell=2, ++exp.t_end=5]
drying_random: [++exp.n_plates=4, ++exp.t_end=5]
drying_adhesion: [++exp.n_plates=4, ++exp.defect_cell=2, ++exp.t_end=5]
coarsening_random: [++exp.n_plates=4, ++exp.t_end=5]
stability: [++exp.n_plates=4, solver.n_volumes=20, "++exp.alpha_deg_grid=[30.0]", "++exp.k_b_grid=[4.0]"]
bifurcation: [++exp.n_below=8, ++exp.n_above=1, ++exp.t_end=300, ++exp.fit_window_over_d=0.05]
pillars_interface: [++exp.compute_existence_limit=false, solver=fast]
pillars_stability: [++exp.n_volumes=2, ++exp.compute_existence_limit=false, solver=fast]
pillars_2x2: [solver=fast, ++exp.volume_path=fixed, ++exp.V_end=0.95, ++exp.t_max=2, ++exp.snapshot_interval=1]
pillars: [solver=fast, ++exp.nx=2, ++exp.ny=2, ++exp.volume_path=fixed, ++exp.V_end=0.95, ++exp.t_max=2]
pillars_10x16: [solver=fast, ++exp.nx=2, ++exp.ny=3, ++exp.volume_path=fixed, ++exp.V_end=0.95, ++exp.t_max=2]
pillars_collapse: [solver=fast, "++exp.volumes=[0.964,0.968]", "++exp.amplitudes=[0.001]", ++exp.t_max=3, ++exp.fit_start=0, ++exp.linear=none]
