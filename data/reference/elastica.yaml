# Paper statements about the pillar elastica (Sec. III.B, Eq. 2Drod; Appendix D), checked by
# tests/pillars/test_elastica.py (elastocap/pillars/elastica.py).  Same fields as derived.yaml:
#   value, units, source, tolerance (float = relative; "N decades" = order of magnitude),
#   computed (optional, our value), reproduced (optional), ratio (optional), note (optional).
# Dimensionless quantities: lengths in units of L, forces in units of EI/L^2, EI = pi E R^4/4.

small_deflection_stiffness:
  value: 3.0
  units: dimensionless
  source: "Appendix D (k = 3 pi E R^4 / 4 L^3); Sec. III.B (c ~ 3 t_m pi E R^4 / 4 L^3)"
  tolerance: 1.0e-9
  computed: 3.0
  reproduced: true
  note: "lim force/X as X -> 0 of the exact elastica, in units of EI/L^3."

eq_2Drod_bending_coefficient_nanopillar:
  value: 3.534292e-6
  units: N
  source: "Eq. 2Drod, coefficient (pi/4) R^2 E with R = 150 nm, E = 0.2 GPa"
  tolerance: 1.0e-6
  note: >-
    Printed coefficient has the dimension of a force, not of a bending stiffness
    (force x length^2). The correct coefficient is EI = (pi/4) R^4 E = 7.952156e-20 N m^2 for
    the nanopillars. No `computed`: the two are not commensurable (tested dimensionally).

tip_displacement_of_vertical_pillar:
  value: 1.0
  units: dimensionless
  source: "Sec. III.B after Eq. 2Drod (|X| = int_0^L cos(vartheta) ds) and Sec. III.C"
  tolerance: 1.0e-12
  computed: 0.0
  reproduced: false
  note: >-
    For a straight vertical pillar (vartheta = 0) the printed |X| = int cos(vartheta) ds gives
    L instead of 0: with vartheta measured from the vertical, |X| = int sin(vartheta) ds.

tip_height_of_vertical_pillar:
  value: 0.0
  units: dimensionless
  source: "Sec. III.B (h = int_0^L sin(vartheta) ds)"
  tolerance: 1.0e-12
  computed: 1.0
  reproduced: false
  note: "Printed h = int sin(vartheta) ds gives 0 for a vertical pillar; h = int cos(vartheta) ds = L."
