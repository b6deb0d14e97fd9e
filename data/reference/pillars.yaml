# Paper statements about the pillar array's liquid interface and its stability (Sec. III,
# Figs. 6-7), and our values (elastocap/pillars/interface.py, elastocap/pillars/stability.py).
# Checked by tests/pillars/test_pillars_stability.py (geometry groups) and explained in
# docs/errata/pillars-interface.md.  Same fields as derived.yaml:
#   value, units, source, tolerance (float = relative), computed (optional, our value),
#   reproduced (optional), ratio (optional), note (optional).
# Units: lengths by the spacing D, pressure by sigma/D, stiffness by sigma.
# Paper parameters: E = 0.2 GPa, R = 150 nm, L = 4.5 um, D = 2 um, sigma = 0.022 N/m.

tip_radius_rho:
  value: 0.075
  units: dimensionless
  source: "Sec. III.A (R = 150 nm, D = 2 um): rho = R/D"
  tolerance: 1.0e-12
  computed: 0.075
  reproduced: true

pillar_length_ell:
  value: 2.25
  units: dimensionless
  source: "Sec. III.A (L = 4.5 um, D = 2 um): ell = L/D"
  tolerance: 1.0e-12
  computed: 2.25
  reproduced: true

elastocapillary_group_B:
  value: null
  units: dimensionless
  source: "derived: B = EI/(L^2 sigma D), EI = pi E R^4/4 (the paper gives no number)"
  tolerance: 1.0e-6
  computed: 0.08924979
  note: "Converts elastica forces (unit EI/L^2) to our unit sigma D."

vertical_bending_stiffness_k_b:
  value: null
  units: dimensionless
  source: "derived: k_b = 3 EI/(sigma L^3) = 3 B D/L (Appendix D spring 3 pi E R^4/4 L^3)"
  tolerance: 1.0e-6
  computed: 0.1189997

volume_fraction_fig6b_vertical_2x2:
  value: 0.85
  units: dimensionless
  source: "Fig. 6b caption: interface on 2x2 vertical pillars at V/V_flat = 0.85"
  tolerance: 0.0
  reproduced: false
  note: >-
    Outside the existence range of a pinned surface on vertical pillars (lower limit:
    existence_limit_vertical_lower below; the generated refinement study is in errata I4).
    solve_interface raises NoPinnedSurfaceError.

volume_fraction_fig6dg_14x14:
  value: 0.90
  units: dimensionless
  source: "Fig. 6d-g caption and Sec. III.C: 14x14 pillars evolve to fourfold clusters"
  tolerance: 0.0
  reproduced: false
  note: >-
    The near-vertical initial state has no pinned surface at 0.90 (limit:
    existence_limit_vertical_lower).  Fourfold
    clusters do admit pinned surfaces there (errata I4), so the final state is possible, the
    starting state is not.

volume_fraction_fig7a_14x14:
  value: 0.90
  units: dimensionless
  source: "Fig. 7a caption: 14x14 pillars, random initial perturbations"
  tolerance: 0.0
  reproduced: false
  note: "As fig6dg."

volume_fraction_fig7b_10x16:
  value: 0.88
  units: dimensionless
  source: "Fig. 7b caption: 10x16 pillars"
  tolerance: 0.0
  reproduced: false
  note: "As fig6dg: below the vertical-state existence limit (existence_limit_vertical_lower)."

existence_limit_vertical_lower:
  value: null
  units: dimensionless
  source: "ours (the paper gives none; Sec. III.B: 'for very small V the pinned assumption breaks down')"
  tolerance: 8.5e-6
  computed: 0.934305
  note: >-
    V/V_flat on the 2x2 block with mirror walls (= the infinite lattice) where the surface
    turns vertical at the tip edges (phi = 90 deg): the simple root of the angle gap
    pi/2 - phi_max, fitted on one fixed lattice-symmetric mesh per level resolving
    sin phi up to 0.9999 (the pull fraction stays below 1 there), extrapolated to zero mesh
    size from the default preset refined by f = 1, 1.5, 2, 3 (Richardson at the observed
    order, about 3).  The tolerance (relative) is the stated error of that extrapolation,
    rounded up; the claim for an existence limit is 1e-3 (issue #18).  Generated into
    docs/errata/pillars-interface.md (I4) by `python benchmarks/bench_interface.py
    --existence vertical --levels 1,1.5,2,3 --readme docs/errata/pillars-interface.md`;
    tests/pillars/test_pillars_stability.py checks this entry against that block (value,
    error, monotone convergence) and recomputes the f = 1 level.  The former 0.9344 +- 1.1e-3
    came from per-state adapted meshes (order 0.68), 0.9409 (and ~0.940 in the docs) from
    ungraded meshes that overestimated |p|.  Axisymmetric-cell model: 0.9347.

existence_limit_vertical_upper:
  value: null
  units: dimensionless
  source: "ours"
  tolerance: 7.5e-6
  computed: 1.065695
  note: "2 - lower by the z -> 2 ell - z symmetry of vertical arrays (located separately); the same generated study."

existence_limit_fourfold_cluster_lower:
  value: null
  units: dimensionless
  source: "ours: 2x2 block, tips 10% of a diameter apart at the block centre, h from the elastica"
  tolerance: 1.0e-2
  computed: null
  note: >-
    Not converged, so no value: located by the physical criterion (phi = 90 deg, the
    root of the angle gap on a fixed mesh built at the clustered tips, the fallback of
    existence_limit's phase 2) on the default preset refined by f = 1 ... 4, it moves down
    under refinement without a steady order; the per-level values, their fit errors, a
    first-order trend and the margins of the paper's volumes are generated into
    docs/errata/pillars-interface.md (I4, block existence_fourfold) by `python
    benchmarks/existence_cluster.py --levels 1,1.5,2,3,4 --doc docs/errata/pillars-interface.md`.
    The value withdrawn in session 6 (the volume where the largest contact sine reached 0.95
    on ungraded meshes) was threshold-dependent by construction.

critical_volume_vertical_array:
  value: null
  units: dimensionless
  source: "Sec. III.C: 'a critical liquid volume above which uniform vertical pillars are stable' (no number)"
  tolerance: 1.0e-3
  computed: 0.9654
  note: >-
    Largest eigenvalue of J = J_sigma - k_b I crosses zero; 2x2 and 4x4 blocks with mirror
    walls agree (0.96536 default symmetric mesh; 0.96551 accurate unstructured).
    tests/pillars/test_pillars_stability.py recomputes it by two routes to this tolerance:
    -d2(area)/ds2 along the dimer pattern = k_b (energy, two meshes) and the force Jacobian's
    largest eigenvalue = k_b (elastocap.pillars.stability), and checks `computed` against them.  Unstable
    from the existence limit (existence_limit_vertical_lower) up to 0.9654, and by the
    z -> 2 ell - z symmetry also above 1.0346 up to 2 - that limit.

primary_mode_vertical_array:
  value: "fourfold (quadrimer)"
  units: dimensionless
  source: "Sec. III.C: 'the primary eigenmode of instability has a fourfold symmetry'"
  tolerance: 0.0
  computed: "degenerate pair: dimers along x and dimers along y"
  reproduced: true
  note: >-
    The most unstable eigenspace is exactly two-dimensional, spanned by the x- and y-dimer
    patterns (overlap 1 to 1e-6); the quadrimer is their sum and lies in it.  Linear theory
    alone does not prefer the quadrimer to a single dimer direction (errata I5).

lamellae_critical_volume_for_comparison:
  value: 0.9393
  units: dimensionless
  source: "Sec. II.C, Fig. 3b: V* = 0.9393 d for lamellae (different geometry, not comparable)"
  tolerance: 0.0
