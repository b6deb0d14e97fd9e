"""Scene ``pillars_2x2``: four pillars coalesce into one bundle (Fig. 6c).

The model, volume path, initial state, archive and stop reasons are those of
:mod:`pipeline.scenes._pillars_dynamics`; conf/exp/pillars_2x2.yaml holds the parameters.
"""

from pipeline.scenes._pillars_dynamics import PillarsDynamicsExp, make_scene

__all__ = ["SCENE", "PillarsDynamicsExp"]

SCENE = make_scene("pillars_2x2", "elastocap: four pillars coalesce into one bundle (Fig. 6c)")
