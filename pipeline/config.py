"""Typed configuration schema (Hydra structured configs) and its validation.

The schema is registered with Hydra's ``ConfigStore`` so that a misspelt key in a YAML
file or an override is rejected at composition.  Physical values are strings with units;
each key declares its dimension and its allowed range with a physical reason
(:data:`QUANTITY_SPECS`).  :func:`physical_inputs` turns a composed config into pint
quantities, checked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING, DictConfig, OmegaConf

from pipeline.errors import ConfigError
from pipeline.units import check_range, parse_quantity


@dataclass
class MaterialConf:
    """Solid and liquid properties.  Optional entries are needed only by some scenes."""

    name: str = MISSING
    E: str = MISSING  #: Young's modulus of the solid
    nu: float = 0.5  #: Poisson ratio of the solid
    sigma: str = MISSING  #: liquid-air surface tension
    rho_liquid: str = MISSING  #: liquid density
    mu: str = MISSING  #: liquid dynamic viscosity
    g: str = "9.8 m/s^2"  #: gravity (for the Bond number only)
    alpha: str = "10 deg"  #: critical (receding) contact angle of the liquid on the solid
    rho_solid: Optional[str] = None  #: solid density (inertial time scale only)
    tau_m: Optional[str] = None  #: mechanical relaxation time, if measured directly
    loss_tangent: Optional[float] = None  #: loss tangent of the solid at loss_omega
    loss_omega: Optional[str] = None  #: angular frequency of the loss-tangent measurement
    hysteresis_fraction: Optional[float] = None  #: AFM hysteresis / work at max deflection
    afm_deflection: Optional[str] = None  #: AFM maximum deflection
    afm_rate: Optional[str] = None  #: AFM deflection rate
    tau_e: Optional[str] = None  #: evaporation time scale (drying scenes)
    adhesion: str = "0 J/m^2"  #: work of adhesion of two contacting plates (0: the paper's model; lamella dynamics)


@dataclass
class GeometryConf:
    """Array geometry: lamellae (h, L, D, W) or pillars (R, L, D)."""

    kind: str = MISSING  #: "lamellae" or "pillars"
    L: str = MISSING  #: plate / pillar height
    D: str = MISSING  #: spacing between neighbouring plates / pillar bases
    h: Optional[str] = None  #: plate thickness (lamellae)
    W: Optional[str] = None  #: plate depth (lamellae)
    R: Optional[str] = None  #: pillar radius (pillars)
    system_size: Optional[str] = None  #: lateral size of the pillar patch (Darcy time)


@dataclass
class SolverConf:
    """Accuracy knobs.  Each scene uses the ones it needs; presets live in conf/solver."""

    preset: str = "default"
    # meniscus root solves (lamellae)
    meniscus_root_tol: float = 1e-12
    meniscus_max_iter: int = 60
    # time integration (lamellae and pillar dynamics)
    method: str = "BDF"
    rtol: float = 1e-6
    atol: float = 1e-9
    #: largest time step, tau_m.  The error control sets the step during bundling (~0.02 tau_m);
    #: this cap only bounds the slow late phase of drying (10 tau_m = 1/30 of the paper's
    #: drying time), so that dense output and event location see every stage of it.
    max_step: float = 10.0
    event_tol: float = 1e-9
    #: restart the BDF stepper at every drying event (order 1) instead of continuing it with the
    #: dried volumes frozen; False saves the restarts of long arrays (see benchmarks/bench_drying.py)
    restart_at_drying: bool = True
    #: contact distance of two lamella tips (units L): closer tips touch (a unilateral constraint)
    contact_gap: float = 1e-6
    #: true: contacts are unilateral constraints and the run carries on; false: the run stops at
    #: the first contact (stop_reason = contact), the model before contact mechanics
    contact_mechanics: bool = True
    output_dt: float = 0.25  #: output interval in units of tau_m
    # volume grids (stability scenes)
    n_volumes: int = 1000
    # pillar interface (finite elements)
    mesh_size: float = 0.08  #: target element size in units of the pillar spacing
    element_order: int = 2
    newton_tol: float = 1e-10
    newton_max_iter: int = 50
    newton_damping: float = 1.0
    continuation_steps: int = 4
    # elastica table
    elastica_table_n: int = 2000


@dataclass
class ModelConf:
    """Modelling choices that are not material, geometry or accuracy."""

    #: shear term of the Timoshenko hinge, Eq. k: "cowper" (derived: F L/(kappa G h)) or
    #: "paper" (as printed: kappa F L/(G h), reproduces k_b ~ 13.5); see docs/paper-errata.md
    hinge_shear: str = "cowper"
    #: evaporation law of the lamella cells: "paper" (Eq. dvdt) or "diffusive" (through the
    #: meniscus and the two open ends of a cell of depth geometry.W; elastocap/lamellae/evaporation.py)
    evaporation: str = "paper"


@dataclass
class Config:
    material: MaterialConf = field(default_factory=MaterialConf)
    geometry: GeometryConf = field(default_factory=GeometryConf)
    solver: SolverConf = field(default_factory=SolverConf)
    model: ModelConf = field(default_factory=ModelConf)
    exp: Any = None  #: the scene's own parameters, validated by the scene's schema
    seed: int = 0
    out_name: Optional[str] = None  #: archive file name (default: "<scene>.nc")
    figures: bool = True  #: render the scene's PNG figures next to the archive
    checkpoint_interval: float = 30.0  #: seconds of wall time between checkpoints
    resume: bool = False  #: continue from the checkpoint in the run directory


#: What :func:`register_configs` last stored: the ConfigStore and the scenes it registered
_REGISTERED: dict = {}


def register_configs() -> None:
    """Register the schema with Hydra's ConfigStore (idempotent; the work is done once).

    Every composition calls this, and registering imports every scene and builds its
    structured config (~0.1 s), so it is skipped while the ConfigStore (a process-wide
    singleton that ``GlobalHydra.clear()`` keeps) already holds the same scenes: it is
    redone only for another ConfigStore instance or another set of scenes (scene names and
    the files of ``ELASTOCAP_SCENE_PATH`` scenes, which tests change within one process).
    """
    from hydra.core.config_store import ConfigStore

    from pipeline import scenes

    cs = ConfigStore.instance()
    key = (tuple(scenes.available()), tuple(sorted((n, str(p)) for n, p in scenes._user_scenes().items())))
    if _REGISTERED.get("store") is cs and _REGISTERED.get("scenes") == key:
        return
    cs.store(name="base_config", node=Config)
    # Each scene's typed ``exp`` schema, so that ``exp.KEY=value`` overrides every field of it
    # (typed, misspelt keys rejected).  A scene YAML lists ``- /exp_schema/NAME@exp`` first.
    for name in key[0]:
        try:
            schema = scenes.get(name).exp_schema
        except Exception:  # a scene that does not import must not break every other command
            continue
        node = OmegaConf.structured(schema)
        OmegaConf.set_readonly(node, False)  # frozen dataclasses are read-only in OmegaConf
        cs.store(group="exp_schema", name=name, node=node)
    _REGISTERED.update(store=cs, scenes=key)


# key -> (dimension, range rule or None, reason)
QUANTITY_SPECS: dict[str, tuple[str, Optional[str], str]] = {
    "material.E": ("[pressure]", ">0", "a solid resists deformation only with a positive modulus"),
    "material.sigma": ("[force]/[length]", ">0", "surface tension of a liquid-air interface is positive"),
    "material.rho_liquid": ("[mass]/[length]**3", ">0", "densities are positive"),
    "material.mu": ("[pressure]*[time]", ">0", "viscosity dissipates energy, so it is positive"),
    "material.g": ("[length]/[time]**2", ">=0", "gravity points down or is absent"),
    "material.alpha": ("[]", "[0,90)deg", "a wetting liquid recedes at a contact angle below 90 deg"),
    "material.rho_solid": ("[mass]/[length]**3", ">0", "densities are positive"),
    "material.tau_m": ("[time]", ">0", "relaxation times are positive"),
    "material.loss_omega": ("1/[time]", ">0", "a measurement frequency is positive"),
    "material.afm_deflection": ("[length]", ">0", "the AFM test deflects the fibre"),
    "material.afm_rate": ("[length]/[time]", ">0", "the AFM test deflects the fibre at a finite rate"),
    "material.tau_e": ("[time]", ">0", "drying takes a positive time"),
    "material.adhesion": ("[mass]/[time]**2", ">=0", "a work of adhesion (energy per area) is not negative"),
    "geometry.L": ("[length]", ">0", "lengths are positive"),
    "geometry.D": ("[length]", ">0", "lengths are positive"),
    "geometry.h": ("[length]", ">0", "lengths are positive"),
    "geometry.W": ("[length]", ">0", "lengths are positive"),
    "geometry.R": ("[length]", ">0", "lengths are positive"),
    "geometry.system_size": ("[length]", ">0", "lengths are positive"),
}

NUMBER_SPECS: dict[str, tuple[str, str]] = {
    "material.nu": ("[0,0.5]", "an isotropic, stable elastic solid has 0 <= nu <= 0.5"),
    "material.loss_tangent": (">=0", "a passive material dissipates energy"),
    "material.hysteresis_fraction": ("[0,1]", "hysteresis is a fraction of the work done"),
}


def _get(cfg: DictConfig, dotted: str) -> Any:
    return OmegaConf.select(cfg, dotted, default=None)


def physical_inputs(cfg: DictConfig) -> dict[str, Any]:
    """Parse and check every physical input of ``cfg``.

    Returns
    -------
    dict
        ``{"material.E": Quantity, ..., "material.nu": 0.5, ...}`` for every key that is set.

    Raises
    ------
    ConfigError
        On the first bad value, naming the key.
    """
    out: dict[str, Any] = {}
    for key, (dim, rule, reason) in QUANTITY_SPECS.items():
        raw = _get(cfg, key)
        if raw is None:
            continue
        q = parse_quantity(key, raw, dim)
        if rule:
            check_range(key, q, rule, reason)
        out[key] = q
    for key, (rule, reason) in NUMBER_SPECS.items():
        raw = _get(cfg, key)
        if raw is None:
            continue
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ConfigError(f"{key}: expected a plain number, got {raw!r}")
        check_range(key, float(raw), rule, reason)
        out[key] = float(raw)
    shear = _get(cfg, "model.hinge_shear")
    if shear not in ("cowper", "paper", "none"):
        raise ConfigError(f"model.hinge_shear: expected 'cowper', 'paper' or 'none', got {shear!r}")
    out["model.hinge_shear"] = shear
    evap = _get(cfg, "model.evaporation")
    if evap not in ("paper", "diffusive"):
        raise ConfigError(f"model.evaporation: expected 'paper' or 'diffusive', got {evap!r}")
    out["model.evaporation"] = evap
    kind = _get(cfg, "geometry.kind")
    if kind not in ("lamellae", "pillars"):
        raise ConfigError(f"geometry.kind: expected 'lamellae' or 'pillars', got {kind!r}")
    need = ("h",) if kind == "lamellae" else ("R",)
    for k in need:
        if f"geometry.{k}" not in out:
            raise ConfigError(f"geometry.{k}: required for {kind} geometry, but not set")
    if kind == "pillars" and out["geometry.R"] * 2 >= out["geometry.D"]:
        raise ConfigError(
            f"geometry.R: pillars of radius {out['geometry.R']:~P} overlap at spacing "
            f"{out['geometry.D']:~P}; need 2 R < D"
        )
    if kind == "lamellae" and out["geometry.h"] >= out["geometry.L"]:
        raise ConfigError(
            f"geometry.h: a lamella of thickness {out['geometry.h']:~P} is not thinner than its "
            f"height {out['geometry.L']:~P}; the hinge model needs h < L"
        )
    return out


def validate_exp(scene_name: str, schema: type, exp: Any) -> Any:
    """Merge the scene's ``exp`` node onto its typed schema; reject unknown keys.

    Returns
    -------
    omegaconf.DictConfig
        Typed, read-only view of the scene parameters.
    """
    from omegaconf.errors import OmegaConfBaseException

    base = OmegaConf.structured(schema)
    unknown = sorted(set(exp.keys() if exp is not None else ()) - set(base.keys()))
    if unknown:
        allowed = ", ".join(sorted(base.keys()))
        raise ConfigError(f"exp.{unknown[0]}: not a parameter of scene '{scene_name}'; allowed: {allowed}")
    try:
        merged = OmegaConf.merge(base, exp if exp is not None else {})
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or getattr(err, "key", None)
        allowed = ", ".join(sorted(k for k in base.keys()))
        msg = str(err).splitlines()[0]
        raise ConfigError(
            f"exp.{key}: not a valid parameter of scene '{scene_name}' ({msg}); allowed: {allowed}"
        ) from None
    OmegaConf.set_readonly(merged, True)
    return merged
