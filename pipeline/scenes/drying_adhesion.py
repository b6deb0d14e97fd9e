"""Scene ``drying_adhesion``: drying with contact adhesion, the end state of Fig. 1a (#16 section 2).

The ``drying`` scene (vertical plates, one defect cell; pipeline/scenes/drying.py) under the
finite-depth law (``model.evaporation=diffusive``: the liquid leaves through the meniscus and the
two open ends of each cell, whose end menisci recede at the entry pressure,
elastocap/lamellae/ends.py) and with a work of adhesion between contacting tips
(``material.adhesion``, which this scene's yaml sets to 3 mJ/m^2; the pull-off force per unit
depth ``(3/4)(4 pi E* w^2 R)^(1/3)``, R = h/2, :func:`elastocap.lamellae.contact.pull_off_force`).
The paper, Fig. 1a: the quadrimers separate as the liquid evaporates and the dimers persist,
held by adhesion.  That end state is NOT reproduced yet: under the finite-depth law the run
fails when the quadrimers' outer cells close (docs/adhesion.md, docs/errata/lamellae.md
section 12); the window of adhesion values and how it compares with PDMS: docs/adhesion.md.

The archive records ``adhesion``, ``pull_off_force`` and, per frame, the contact set and the
bundles by contact (``contact_bundle_size``); the summary ``final_contact_bundle_max`` (largest
bundle by contact at the end) and ``final_dimers`` / ``final_quadrimers`` (bundles of 2, of 4 or
more, by contact, at the end) feed the phase diagram (``stage phase_diagram``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import custom, drying_time_rule, num
from pipeline.runner import ExpBase
from pipeline.scenes import Scene
from pipeline.scenes.drying import COMPONENTS as _DRY, _var, accuracy_metrics, check_wet_volume, run_drying_scene

COMPONENTS = _DRY + ("contact", "adhesion", "end_menisci")


@dataclass(frozen=True)
class DryingAdhesionExp(ExpBase):
    n_plates: int = num(100, ">=2", "a periodic array needs at least two plates")
    V_over_d: float = num(0.92, "(0,1.2]", "liquid between the plates")  #: initial V_n / V_flat
    defect_cell: int = num(98, ">=0", "a 0-based cell index below exp.n_plates")  #: 0-based cell index
    defect: float = num(0.02, "[0,1)", "a relative volume deficit; 1 would empty the cell")  #: relative deficit
    drying_time: str = custom("7 s", drying_time_rule, "tau_e: a positive time, or empty for material.tau_e")
    t_end: float = num(4000.0, ">0", "a positive time limit (tau_m)")  #: safety bound, tau_m
    t_after_dry: float = num(5.0, ">=0", "a time after the last cell dried (tau_m) is not negative")
    display_plates: int = num(32, ">=1", "at least one plate is shown")


def bundle_counts(in_contact_final):
    """(largest bundle, bundles of 2, bundles of 4 or more) by contact, from the final contact set."""
    from elastocap.lamellae.contact import contact_bundles

    size = contact_bundles(np.asarray(in_contact_final, bool))
    n = size.size
    # a bundle of size s is counted once: s plates carry the size s
    counts = {s: int(np.sum(size == s)) // s for s in np.unique(size)}
    return int(size.max()) if n else 0, counts.get(2, 0), sum(c for s, c in counts.items() if s >= 4)


def run(ctx):
    from pipeline.errors import ConfigError

    e = ctx.exp
    N = int(e.n_plates)
    if not 0 <= int(e.defect_cell) < N:
        raise ConfigError(f"exp.defect_cell: must be a 0-based cell index in [0, {N - 1}], got {e.defect_cell}")
    check_wet_volume(ctx, "exp.V_over_d", float(e.V_over_d) * (1.0 - max(float(e.defect), 0.0)), e.V_over_d)
    d = float(ctx.groups["d"])
    V0 = np.full(N, e.V_over_d * d)
    V0[int(e.defect_cell)] *= 1.0 - float(e.defect)
    theta0 = np.full(N, 0.5 * np.pi)
    extra = {"defect_cell": _var((), np.int32(e.defect_cell), "1", "0-based index of the defect cell"),
             "display_plates": _var((), np.int32(e.display_plates), "1", "plates shown in the figures")}
    ds = run_drying_scene(ctx, theta0, V0, float(e.V_over_d), extra_vars=extra)
    big, dimers, quads = bundle_counts(ds["in_contact"].values[-1] if "in_contact" in ds else np.zeros(N, bool))
    ds["final_contact_bundle_max"] = _var((), np.int32(big), "1", "largest bundle by contact at the end")
    ds["final_dimers"] = _var((), np.int32(dimers), "1", "bundles of 2 plates by contact at the end")
    ds["final_quadrimers"] = _var((), np.int32(quads), "1", "bundles of 4 or more plates by contact at the end")
    return ds


def figures(ds, outdir):
    from pipeline.figures import lamellae

    return lamellae.scene_figures(ds, outdir)


def check(ctx) -> None:
    from pipeline.config import lamella_memory_guard
    from pipeline.errors import ConfigError

    e = ctx.exp
    if not 0 <= int(e.defect_cell) < int(e.n_plates):
        raise ConfigError(f"exp.defect_cell: must be a 0-based cell index in [0, {int(e.n_plates) - 1}], got {e.defect_cell}")
    if str(ctx.cfg.model.get("evaporation", "paper")) != "diffusive":
        raise ConfigError("model.evaporation: the drying_adhesion scene needs the finite-depth law (diffusive): "
                          "under the paper's law the liquid of the bundles never dries and no contact opens")
    lamella_memory_guard(ctx, int(e.n_plates), float(e.t_end))


SCENE = Scene(name="drying_adhesion", title="elastocap: drying with contact adhesion (towards Fig. 1a's end state)",
              run=run, exp_schema=DryingAdhesionExp, geometry_kind="lamellae", components=COMPONENTS, check=check,
              figures=figures, accuracy_metrics=accuracy_metrics)
