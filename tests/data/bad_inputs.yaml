# Corpus of bad input, everywhere a user can type (tests/pipeline/test_reliability_bad_input.py).
#
# Every entry must end with exit status 2 (or `status`), a message on stderr that contains
# `message`, no traceback, one line (unless `one_line: false`), and nothing left on disk.
#
#   id        unique name
#   args      python -m pipeline ARGS; placeholders: {tmp} (the case's empty working
#             directory), {good} (a complete archive), {truncated} (its first half),
#             {textfile} (a text file), {plain_nc} (a NetCDF file without provenance),
#             {dir} (a directory)
#   message   fragment of the error message (what is wrong and what is expected)
#   conf      files added to a copy of conf/ for this case (bad config files); in-process only
#   subprocess: true  also run in a real subprocess (proves: no traceback, real exit status)
#
# `run` gets hydra.run.dir={tmp}/out (hydra.sweep.dir={tmp}/sweep with -m) unless given;
# `sweep` gets --root {tmp}/sweeps and dask.n_workers=0 unless given.

# --- physical values: units, dimensions, ranges ------------------------------------------
- id: E_missing_units
  args: [run, +exp=params, material.E=1.5]
  message: "material.E: expected a pressure / elastic modulus (e.g. '1.5 MPa'), got '1.5' with dimension dimensionless"
  subprocess: true
- id: E_wrong_dimension
  args: [run, +exp=params, "material.E=1.5 m"]
  message: "material.E: expected a pressure / elastic modulus (e.g. '1.5 MPa'), got '1.5 m' with dimension [length]"
- id: E_not_a_number
  args: [run, +exp=params, material.E=stiff]
  message: "material.E: expected a pressure / elastic modulus with units (e.g. '1.5 MPa'), got 'stiff', which is not a quantity"
- id: E_negative
  args: [run, +exp=params, "material.E=-1.5 MPa"]
  message: "material.E: must be > 0"
- id: sigma_wrong_dimension
  args: [run, +exp=params, "material.sigma=0.022 N"]
  message: "material.sigma: expected a surface tension (force per length)"
- id: mu_wrong_dimension
  args: [run, +exp=params, "material.mu=2 mPa"]
  message: "material.mu: expected a dynamic viscosity"
- id: rho_negative
  args: [run, +exp=params, "material.rho_liquid=-786 kg/m**3"]
  message: "material.rho_liquid: must be > 0 (densities are positive)"
- id: L_negative
  args: [run, +exp=params, "geometry.L=-3 um"]
  message: "geometry.L: must be > 0 (lengths are positive), got -3 µm"
- id: D_zero
  args: [run, +exp=params, "geometry.D=0 um"]
  message: "geometry.D: must be > 0 (lengths are positive)"
- id: h_wrong_units
  args: [run, +exp=params, "geometry.h=10 s"]
  message: "geometry.h: expected a length (e.g. '10 um'), got '10 s' with dimension [time]"
- id: h_not_thinner_than_L
  args: [run, +exp=params, "geometry.h=50 um"]
  message: "geometry.h: a lamella of thickness 50 µm is not thinner than its height 40 µm"
- id: pillars_overlap
  args: [run, +exp=params, material=epoxy_ethanol, geometry=pillars, "geometry.R=1.5 um"]
  message: "geometry.R: pillars of radius 1.5 µm overlap at spacing 2 µm; need 2 R < D"
- id: nu_above_half
  args: [run, +exp=params, material.nu=0.7]
  message: "material.nu: must be in [0,0.5] (an isotropic, stable elastic solid has 0 <= nu <= 0.5), got 0.7"
- id: nu_negative
  args: [run, +exp=params, material.nu=-0.1]
  message: "material.nu: must be in [0,0.5]"
- id: nu_not_a_number
  args: [run, +exp=params, material.nu=half]
  message: "material.nu: expected a float, got 'half'"
- id: alpha_above_90
  args: [run, +exp=params, "material.alpha=95 deg"]
  message: "material.alpha: must be in [0,90) deg (a wetting liquid recedes at a contact angle in [0, 90) deg; 0 is perfectly wetting), got 95 deg"
- id: alpha_negative
  args: [run, +exp=params, "material.alpha=-5 deg"]
  message: "material.alpha: must be in [0,90) deg"
- id: alpha_wrong_dimension
  args: [run, +exp=params, "material.alpha=30 m"]
  message: "material.alpha: expected an angle or dimensionless number"
- id: tau_e_zero
  args: [run, +exp=params, "material.tau_e=0 s"]
  message: "material.tau_e: must be > 0 (drying takes a positive time)"
- id: geometry_kind_unknown
  args: [run, +exp=params, geometry.kind=hexagons]
  message: "geometry.kind: expected one of 'lamellae', 'pillars' (the two array types of the paper), got 'hexagons'"

# --- scene parameters ------------------------------------------------------------------------
- id: n_plates_one
  args: [run, +exp=controlled, exp.n_plates=1]
  message: "exp.n_plates: must be >= 2 (a periodic array needs at least two plates), got 1"
  subprocess: true
- id: n_plates_zero_drying
  args: [run, +exp=drying, exp.n_plates=0]
  message: "exp.n_plates: must be >= 2 (a periodic array needs at least two plates), got "
- id: n_plates_not_an_integer
  args: [run, +exp=controlled, exp.n_plates=two]
  message: "exp.n_plates"
- id: volume_fraction_negative
  args: [run, +exp=controlled, exp.V_over_d=-0.5]
  message: "exp.V_over_d: must be in (0,1.2] (liquid between the plates), got -0.5"
- id: volume_fraction_negative_random
  args: [run, +exp=drying_random, exp.V_over_d=-0.1]
  message: "exp.V_over_d: must be in (0,1.2] (liquid between the plates)"
- id: unknown_scene_parameter
  args: [run, +exp=params, exp.n_plates=3]
  message: "exp.n_plates: unknown configuration key"
- id: unknown_scene_parameter_appended
  args: [run, +exp=params, +exp.n_plates=3]
  message: "exp.n_plates: "

# --- scene, keys, options, override syntax ---------------------------------------------------
- id: unknown_scene
  args: [run, +exp=nope]
  message: "exp: unknown option 'nope'; available: "
- id: no_scene
  args: [run, seed=1]
  message: "exp: no scene selected; add +exp=NAME with NAME one of: "
- id: unknown_key
  args: [run, +exp=params, "material.E2=3 MPa"]
  message: "material.E2: unknown configuration key"
- id: unknown_top_level_key
  args: [run, +exp=params, temperature=300]
  message: "temperature: unknown configuration key"
- id: unknown_material
  args: [run, +exp=params, material=granite]
  message: "material: unknown option 'granite'; available: epoxy_ethanol, pdms_ipa"
- id: override_without_value
  args: [run, +exp=params, material.E]
  message: "malformed override: Error parsing override 'material.E' missing EQUAL"
- id: override_unquoted_caret
  args: [run, +exp=params, "material.rho_liquid=786 kg/m^3"]
  message: "material.rho_liquid: Hydra cannot read '^' in an unquoted value ('786 kg/m^3'); quote it: \"material.rho_liquid='786 kg/m^3'\""
- id: override_unbalanced_bracket
  args: [run, +exp=params, "material.E=[1,2"]
  message: "malformed override"
- id: seed_not_an_integer
  args: [run, +exp=params, seed=abc]
  message: "seed: expected an integer, got 'abc'"
- id: sweep_syntax_without_multirun
  args: [run, +exp=params, "seed=1,2"]
  message: "To sweep over it, add --multirun"
- id: resume_not_a_boolean
  args: [run, +exp=params, resume=maybe]
  message: "resume: expected"
- id: checkpoint_interval_negative
  args: [run, +exp=params, checkpoint_interval=-1]
  message: "checkpoint_interval: must be in [0,1e9] (seconds of wall time between checkpoints; 0 turns them off), got -1.0"
- id: hydra_unknown_key
  args: [run, +exp=params, hydra.foo=1]
  message: "hydra.foo: unknown configuration key"
- id: hydra_bad_value
  args: [run, +exp=params, hydra.job.chdir=maybe]
  message: "hydra.job.chdir: expected"

# --- multirun (Hydra -m) ---------------------------------------------------------------------
- id: multirun_unknown_scene
  args: [run, -m, +exp=nope]
  message: "exp: unknown option 'nope'; available: "
  subprocess: true
- id: multirun_flag_after_overrides
  args: [run, +exp=nope, -m, "seed=1,2"]
  message: "exp: unknown option 'nope'"
- id: multirun_empty_sweep
  args: [run, -m, +exp=params, "seed=range(0)"]
  message: "seed: empty sweep ('seed=range(0)' gives no values); give at least one value"
- id: multirun_empty_choice
  args: [run, -m, +exp=params, "seed=choice()"]
  message: "empty choice is not legal"
- id: multirun_one_bad_value
  args: [run, -m, +exp=params, "material.nu=0.3,0.7"]
  message: "material.nu: must be in [0,0.5] (an isotropic, stable elastic solid has 0 <= nu <= 0.5), got 0.7 (sweep job 1 of 2: material.nu=0.7)"

# --- sweep command ---------------------------------------------------------------------------
- id: sweep_empty
  args: [sweep, +exp=params, "seed=range(0)"]
  message: "seed: the sweep 'seed=range(0)' expands to no values"
- id: sweep_unknown_scene
  args: [sweep, +exp=nope, "seed=1,2"]
  message: "exp: unknown option 'nope'"
- id: sweep_bad_value_in_every_run
  # (a bad value in any run of a `sweep` is refused before the first runs: docs/sweeps.md)
  args: [sweep, +exp=params, material.nu=0.7, "seed=1,2"]
  message: "material.nu: must be in [0,0.5]"
- id: sweep_root_not_writable
  args: [sweep, +exp=params, "seed=1,2", --root, /proc/elastocap-test]
  message: "/proc/elastocap-test"

# --- Hydra and pipeline command-line flags ----------------------------------------------------
- id: cfg_without_value
  args: [run, +exp=params, --cfg]
  message: "argument --cfg: expected one argument (job, hydra or all)"
  subprocess: true
- id: cfg_bad_value
  args: [run, +exp=params, --cfg, everything]
  message: "argument --cfg/-c: invalid choice: 'everything' (choose from 'job', 'hydra', 'all')"
- id: package_unknown
  args: [run, +exp=params, --cfg, job, --package, materials]
  message: "--package: no package 'materials' in the job config; it has: material, geometry"
- id: unknown_flag
  args: [run, +exp=params, --fast]
  message: "unrecognized arguments: --fast"
- id: config_dir_missing
  args: [run, +exp=params, --config-dir, "{tmp}/nosuch"]
  message: "--config-dir: '{tmp}/nosuch' is not a directory"
- id: unknown_command
  args: [simulate, +exp=params]
  message: "error: unknown command 'simulate'; expected one of: run, params"
- id: params_bad_value
  args: [params, "material.E=1.5 m"]
  message: "material.E: expected a pressure / elastic modulus"
- id: params_unknown_material
  args: [params, material=granite]
  message: "material: unknown option 'granite'"

# --- output directory --------------------------------------------------------------------------
- id: output_dir_not_writable
  args: [run, +exp=params, hydra.run.dir=/proc/elastocap-test/run]
  message: "hydra.run.dir: the output directory '/proc/elastocap-test/run' is not writable"
  subprocess: true
- id: output_dir_under_a_file
  args: [run, +exp=params, "hydra.run.dir={textfile}/run"]
  message: "is a file, not a directory; choose another with hydra.run.dir=PATH"
- id: sweep_dir_not_writable
  args: [run, -m, +exp=params, "seed=1,2", hydra.sweep.dir=/proc/elastocap-test]
  message: "hydra.sweep.dir: the output directory '/proc/elastocap-test' is not writable"

# --- archives passed to verify and to a stage ----------------------------------------------------
- id: verify_no_archive
  args: [verify]
  message: "verify: no archive given; usage: python -m pipeline verify ARCHIVE"
- id: verify_missing_file
  args: [verify, "{tmp}/missing.nc"]
  message: "UNREADABLE {tmp}/missing.nc: no such file"
- id: verify_truncated
  args: [verify, "{truncated}"]
  message: "UNREADABLE {truncated}: not a readable NetCDF4/HDF5 file"
  subprocess: true
- id: verify_text_file
  args: [verify, "{textfile}"]
  message: "not a readable NetCDF4/HDF5 file"
- id: verify_directory
  args: [verify, "{dir}"]
  message: "UNREADABLE {dir}: not a file"
- id: verify_not_an_archive
  args: [verify, "{plain_nc}"]
  message: "a NetCDF file, but not an elastocap archive (no provenance)"
- id: verify_unknown_flag
  args: [verify, "{good}", --deep]
  message: "verify: unrecognized arguments: --deep"
- id: verify_bad_tolerance
  args: [verify, "{good}", --rerun, --rtol, tight]
  message: "argument --rtol: expected a number >= 0, got 'tight'"
- id: stage_truncated_archive
  args: [stage, bundles, "{truncated}"]
  message: "{truncated}: not a readable NetCDF4 archive"
  subprocess: true
- id: stage_text_file
  args: [stage, bundle_statistics, "{textfile}"]
  message: "not a readable NetCDF4 archive"
- id: stage_missing_archive
  args: [stage, bundles, "{tmp}/missing.nc"]
  message: "missing.nc: no such archive"
- id: stage_unknown
  args: [stage, smoothing, "{good}"]
  message: "stage: unknown stage 'smoothing'; available: "

# --- bad configuration files (added to a copy of conf/) --------------------------------------------
- id: file_value_without_units
  args: [run, +exp=params, material=mine]
  conf:
    material/mine.yaml: "name: mine\nE: 1.5\nsigma: 0.022 N/m\nrho_liquid: 786 kg/m^3\nmu: 0.0196 Pa*s\ntau_m: 22 ms\n"
  message: "material.E: expected a pressure / elastic modulus (e.g. '1.5 MPa'), got '1.5' with dimension dimensionless"
- id: file_misspelt_key
  args: [run, +exp=params, material=mine]
  conf:
    material/mine.yaml: "name: mine\nEe: 1.5 MPa\nsigma: 0.022 N/m\nrho_liquid: 786 kg/m^3\nmu: 0.0196 Pa*s\n"
  message: "Key 'Ee' not in 'MaterialConf'"
- id: file_invalid_yaml
  args: [run, +exp=params, material=mine]
  conf:
    material/mine.yaml: "name: mine\nE: [1.5 MPa\n"
  message: "mine.yaml"
- id: file_wrong_dimension
  args: [run, +exp=params, geometry=mine]
  conf:
    geometry/mine.yaml: "kind: lamellae\nh: 10 um\nW: 40 um\nL: 40 um\nD: 10 kg\n"
  message: "geometry.D: expected a length (e.g. '10 um'), got '10 kg' with dimension [mass]"
- id: file_negative_length
  args: [run, +exp=params, geometry=mine]
  conf:
    geometry/mine.yaml: "kind: lamellae\nh: 10 um\nW: 40 um\nL: -40 um\nD: 10 um\n"
  message: "geometry.L: must be > 0 (lengths are positive), got -40 µm"
- id: file_unknown_scene
  args: [run, +exp=mine]
  conf:
    exp/mine.yaml: "# @package _global_\nexp:\n  scene: nosuch\n"
  message: "exp: unknown scene 'nosuch'; available: "
- id: file_scene_too_few_plates
  args: [run, +exp=mine]
  conf:
    exp/mine.yaml: "# @package _global_\nexp:\n  scene: controlled\n  n_plates: 1\n"
  message: "exp.n_plates: must be >= 2 (a periodic array needs at least two plates), got "
- id: file_missing_default
  args: [run, +exp=params, material=mine]
  conf:
    material/mine.yaml: "defaults:\n  - nosuch_base\nname: mine\n"
  message: "Could not load 'material/nosuch_base'"

# --- issue #14: every input checked before anything runs -------------------------------------------
- id: t_end_negative
  args: [run, +exp=drying, exp.t_end=-5]
  message: "exp.t_end: must be > 0 (a positive time limit (tau_m)), got -5.0"
- id: t_end_zero
  args: [run, +exp=controlled, exp.t_end=0]
  message: "exp.t_end: must be > 0"
- id: solver_rtol_negative
  args: [run, +exp=drying, solver.rtol=-1]
  message: "solver.rtol: must be in (0,0.1]"
- id: solver_multirate_rtol_too_loose
  args: [run, +exp=drying, solver.method=multirate, solver.rtol=1e-5]
  message: "solver.rtol: solver.method=multirate needs rtol <= 1e-06, got 1e-05"
- id: solver_output_dt_zero
  args: [run, +exp=drying, solver.output_dt=0]
  message: "solver.output_dt: must be > 0"
- id: solver_max_step_zero
  args: [run, +exp=drying, solver.max_step=0]
  message: "solver.max_step: must be > 0 (a time step is positive)"
- id: seed_negative
  args: [run, +exp=drying_random, seed=-3]
  message: "seed: must be an integer in [0, 2**63)"
- id: multirun_scene_value_bad_in_second_job
  args: [run, -m, +exp=drying, "exp.t_end=5,-5"]
  message: "exp.t_end: must be > 0 (a positive time limit (tau_m)), got -5.0 (sweep job 1 of 2: exp.t_end=-5)"
  subprocess: true
- id: multirun_solver_value_bad_in_second_job
  args: [run, -m, +exp=params, "solver.rtol=1e-6,-1"]
  message: "(sweep job 1 of 2: solver.rtol=-1)"
- id: exp_without_plus
  args: [run, exp=drying]
  message: "exp=drying: the scene group has no default, so it is added with a '+': write +exp=drying"
- id: exp_without_plus_sweep
  args: [sweep, exp=drying, "seed=1,2"]
  message: "write +exp=drying"
- id: sweep_hydra_sweep_dir
  args: [sweep, +exp=params, "seed=1,2", "hydra.sweep.dir={tmp}/elsewhere"]
  message: "hydra.sweep.dir: `sweep` does not use Hydra's launcher; choose where its runs go with --root DIR"
- id: sweep_bad_value_in_one_run
  args: [sweep, +exp=params, "material.nu=0.3,0.7"]
  message: "material.nu: must be in [0,0.5] (an isotropic, stable elastic solid has 0 <= nu <= 0.5), got 0.7 (sweep run 1 of 2: material.nu=0.7)"
- id: sweep_scene_value_bad_in_one_run
  args: [sweep, +exp=controlled, "exp.t_end=5,0"]
  message: "exp.t_end: must be > 0"
- id: sweep_dask_workers_negative
  args: [sweep, +exp=params, "seed=1,2", dask.n_workers=-1]
  message: "dask.n_workers: must be in [0,4096] (LocalCluster size; 0 runs without dask), got -1"
- id: value_split_by_the_shell
  args: [run, +exp=params, material.E=1.5, MPa]
  message: "'MPa': not an override KEY=VALUE; if it is the rest of the value material.E='1.5', the shell split it at a space: write \"material.E='1.5 MPa'\""
- id: override_unquoted_parenthesis
  args: [run, +exp=params, "material.mu=1.96 mPa/(1/s)"]
  message: "material.mu: Hydra cannot read '(' in an unquoted value"
- id: params_unquoted_caret
  args: [params, "material.rho_liquid=786 kg/m^3"]
  message: "quote it: \"material.rho_liquid='786 kg/m^3'\""
- id: accuracy_bad_value
  args: [accuracy, +exp=params, material.nu=0.7, --root, "{tmp}/acc", --docs, "{tmp}/docs"]
  message: "material.nu: must be in [0,0.5]"
- id: figures_not_a_boolean
  args: [run, +exp=params, figures=maybe]
  message: "figures: expected"
- id: model_hinge_shear_unknown
  args: [run, +exp=params, model.hinge_shear=timoshenko]
  message: "model.hinge_shear: expected one of 'cowper', 'paper', 'none'"
- id: solver_method_unknown
  args: [run, +exp=drying, solver.method=RK45]
  message: "solver.method: expected one of 'BDF', 'Radau'"
- id: display_plates_zero
  args: [run, +exp=drying, exp.display_plates=0]
  message: "exp.display_plates: must be >= 1"
- id: defect_cell_outside
  args: [run, +exp=drying, exp.defect_cell=100]
  message: "exp.defect_cell: must be a 0-based cell index in [0, 99], got 100"

# --- issue #15 item 4: parsing that would change a value silently ------------------------------------
- id: E_decimal_comma
  args: [run, +exp=params, "material.E='1,5 MPa'"]
  message: "material.E: '1,5 MPa' has a comma; write the decimal point as '.'"
  subprocess: true
- id: E_bare_unit
  args: [run, +exp=params, material.E=MPa]
  message: "material.E: expected a pressure / elastic modulus with units (e.g. '1.5 MPa'), got 'MPa', which is not a quantity"
- id: add_unknown_material_key
  args: [run, +exp=params, +material.foo=1]
  message: "material.foo: unknown configuration key"
- id: add_unknown_top_level_key
  args: [run, +exp=params, +foo=1]
  message: "foo: unknown configuration key"
- id: group_chosen_twice
  args: [run, +exp=params, material=epoxy_ethanol, material=pdms_ipa]
  message: "material: chosen twice (material=epoxy_ethanol and material=pdms_ipa); give one choice"
- id: scene_chosen_twice
  args: [run, +exp=params, exp=drying]
  message: "exp: chosen twice (+exp=params and exp=drying)"

# --- issue #15 item 5: names that would escape the run directory --------------------------------------
- id: out_name_parent
  args: [run, +exp=params, out_name=../x.nc]
  message: "out_name: expected a plain file name ending in .nc"
- id: out_name_absolute
  args: [run, +exp=params, "out_name={tmp}/x.nc"]
  message: "out_name: expected a plain file name ending in .nc"
- id: out_name_replaces_the_log
  args: [run, +exp=params, out_name=run.log]
  message: "out_name: expected a plain file name ending in .nc"
- id: out_name_hydra_dir
  args: [run, +exp=params, out_name=.hydra]
  message: "out_name: expected a plain file name ending in .nc"
- id: out_name_hidden
  args: [run, +exp=params, out_name=.x.nc]
  message: "out_name: expected a plain file name ending in .nc"

# --- issue #15 item 7: memory estimated before anything is allocated, every scene ----------------------
- id: memory_drying
  args: [run, +exp=drying, exp.n_plates=1000000000]
  message: "exp.n_plates: 1000000000 plates"
- id: memory_drying_1e8
  args: [run, +exp=drying, exp.n_plates=100000000]
  message: "exp.n_plates: 100000000 plates"
- id: memory_drying_random
  args: [run, +exp=drying_random, exp.n_plates=1000000000]
  message: "exp.n_plates: 1000000000 plates"
- id: memory_controlled
  args: [run, +exp=controlled, exp.n_plates=1000000000]
  message: "exp.n_plates: 1000000000 plates"
- id: memory_stability
  args: [run, +exp=stability, exp.n_plates=1000000]
  message: "exp.n_plates: the spectrum of 1000000 plates"
- id: memory_bifurcation
  args: [run, +exp=bifurcation, exp.n_tile=100000000]
  message: "exp.n_tile: the dimer runs on 100000000 plates"
- id: memory_pillars_interface
  args: [run, +exp=pillars_interface, exp.nx=100000, exp.ny=1000]
  message: "exp.nx: 100000000 pillars"
- id: memory_pillars_stability
  args: [run, +exp=pillars_stability, exp.nx=100000, exp.ny=1000]
  message: "exp.nx: 100000000 pillars"

# --- issue #15 item 8: extreme values, a parser that must not hang, interpolations ----------------------
- id: D_tiny
  args: [run, +exp=params, "geometry.D=1e-300 um"]
  message: "geometry.D: 1×10⁻³⁰⁰ µm is outside the magnitudes the derivation can represent"
- id: L_huge
  args: [run, +exp=params, "geometry.L=1e300 um"]
  message: "geometry.L: 1×10³⁰⁰ µm is outside the magnitudes the derivation can represent"
- id: loss_tangent_zero
  args: [run, +exp=params, material.loss_tangent=0, "material.loss_omega=1 1/s", material.tau_m=null]
  message: "material.loss_tangent: must be > 0"
- id: E_exponent_tower
  args: [run, +exp=params, "material.E=9**9**9 Pa"]
  message: "material.E: '9**9**9 Pa' has a tower of exponents"
  subprocess: true
- id: E_interpolation_missing_key
  args: [run, +exp=params, "material.E=${{nosuch.key}}"]
  message: "material.E: cannot resolve the interpolation '${{nosuch.key}}'"
- id: E_interpolation_unset_env
  args: [run, +exp=params, "material.E=${{oc.env:ELASTOCAP_UNSET_VARIABLE}}"]
  message: "material.E: cannot resolve the interpolation '${{oc.env:ELASTOCAP_UNSET_VARIABLE}}'"
- id: exp_interpolation_missing_key
  args: [run, +exp=drying, "exp.t_end=${{nosuch.key}}"]
  message: "exp.t_end: "
- id: sweep_dask_address_malformed
  args: [sweep, +exp=params, "seed=1,2", dask.address=localhost]
  message: "dask.address: expected a scheduler address such as tcp://HOST:PORT, got 'localhost'"
