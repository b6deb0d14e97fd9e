"""Scene ``pillars``: 14x14 pillar array coalescing into fourfold clusters (Figs 6d-g, 7a, Movie 5).

The model, volume path, initial state, archive and stop reasons are those of
:mod:`pipeline.scenes._pillars_dynamics`; conf/exp/pillars.yaml holds the parameters.
"""

from pipeline.scenes._pillars_dynamics import PillarsDynamicsExp, make_scene

__all__ = ["SCENE", "PillarsDynamicsExp"]

SCENE = make_scene("pillars", "elastocap: 14x14 pillar array coalescing into fourfold clusters (Figs 6d-g, 7a, Movie 5)")
