"""Scene ``drying_adhesion``: drying with contact adhesion, the end state of Fig. 1a (#16 section 2).

The ``drying`` scene (vertical plates, one defect cell; pipeline/scenes/drying.py) under the
finite-depth law (``model.evaporation=diffusive``: the liquid leaves through the meniscus and the
two open ends of each cell, whose end menisci recede at the entry pressure,
elastocap/lamellae/ends.py) and with a work of adhesion between contacting tips
(``material.adhesion``, which this scene's yaml sets to 3 mJ/m^2; the pull-off force per unit
depth ``(3/4)(4 pi E* w^2 R)^(1/3)``, R = h/2, :func:`elastocap.lamellae.contact.pull_off_force`).
The paper, Fig. 1a: the quadrimers separate as the liquid evaporates and the dimers persist,
held by adhesion.  The default (3 mJ/m^2) reproduces that end state, at 20 plates (the phase
diagram of docs/adhesion.md, generated from runs to the end of drying; the window it lies in and
how it compares with PDMS are also there) and at the scene's 100 plates (the "How drying ends"
table of docs/lamellae-dynamics.md): every quadrimer splits at its centre into two dimers, which
stay closed once dry.

The archive records ``adhesion``, ``pull_off_force`` and, per frame, the contact set and the
bundles by contact (``contact_bundle_size``); the summary ``final_contact_bundle_max`` (largest
bundle by contact at the end) and ``final_dimers`` / ``final_quadrimers`` (bundles of 2, of 4 or
more, by contact, at the end) feed the phase diagram (``stage phase_diagram``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.scenes import Scene
from pipeline.scenes import drying
from pipeline.scenes.drying import COMPONENTS as _DRY, DryingExp, _var, accuracy_metrics

COMPONENTS = _DRY + ("contact", "adhesion", "end_menisci")


@dataclass(frozen=True)
class DryingAdhesionExp(DryingExp):
    """The ``drying`` scene's keys, with the same rules (the work of adhesion is ``material.adhesion``)."""


def bundle_counts(in_contact_final):
    """(largest bundle, bundles of 2, bundles of 4 or more) by contact, from the final contact set."""
    from elastocap.lamellae.contact import contact_bundles

    size = contact_bundles(np.asarray(in_contact_final, bool))
    n = size.size
    # a bundle of size s is counted once: s plates carry the size s
    counts = {s: int(np.sum(size == s)) // s for s in np.unique(size)}
    return int(size.max()) if n else 0, counts.get(2, 0), sum(c for s, c in counts.items() if s >= 4)


def run(ctx):
    """The ``drying`` scene's run, then the bundles by contact at the end."""
    ds = drying.run(ctx)
    N = int(ctx.exp.n_plates)
    big, dimers, quads = bundle_counts(ds["in_contact"].values[-1] if "in_contact" in ds else np.zeros(N, bool))
    ds["final_contact_bundle_max"] = _var((), np.int32(big), "1", "largest bundle by contact at the end")
    ds["final_dimers"] = _var((), np.int32(dimers), "1", "bundles of 2 plates by contact at the end")
    ds["final_quadrimers"] = _var((), np.int32(quads), "1", "bundles of 4 or more plates by contact at the end")
    return ds


def check(ctx) -> None:
    """The ``drying`` scene's checks, and the finite-depth law this scene needs."""
    from pipeline.errors import ConfigError

    drying.check(ctx)
    if str(ctx.cfg.model.get("evaporation", "paper")) != "diffusive":
        raise ConfigError("model.evaporation: the drying_adhesion scene needs the finite-depth law (diffusive): "
                          "under the paper's law the liquid of the bundles never dries and no contact opens")


SCENE = Scene(name="drying_adhesion", title="elastocap: drying with contact adhesion (towards Fig. 1a's end state)",
              run=run, exp_schema=DryingAdhesionExp, geometry_kind="lamellae", components=COMPONENTS, check=check,
              figures=drying.figures, accuracy_metrics=accuracy_metrics)
