"""Scene ``pillars_10x16``: 10x16 pillar array coalescing into fourfold clusters (Fig. 7b, Movie 6).

The model, volume path, initial state, archive and stop reasons are those of
:mod:`pipeline.scenes._pillars_dynamics`; conf/exp/pillars_10x16.yaml holds the parameters.
"""

from pipeline.scenes._pillars_dynamics import PillarsDynamicsExp, make_scene

__all__ = ["SCENE", "PillarsDynamicsExp"]

SCENE = make_scene("pillars_10x16", "elastocap: 10x16 pillar array coalescing into fourfold clusters (Fig. 7b, Movie 6)")
