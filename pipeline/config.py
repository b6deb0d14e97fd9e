"""Typed configuration schema (Hydra structured configs), one rule per key, and its validation.

The schema is registered with Hydra's ``ConfigStore`` so that a misspelt key in a YAML
file or an override is rejected at composition.  Every key of every group declares, on its
own line, its type (the annotation), its allowed range and the physical or numerical reason
for it (the rule); :func:`check_config` checks a composed configuration against all of them
before anything runs (``run``, ``run -m`` for every job, ``sweep``, ``accuracy``, ``report``,
``params``), and :func:`physical_inputs` turns it into checked pint quantities.

How to declare a key (one line; ``tests/pipeline/test_units_config.py`` walks the schema and
fails for a key without a rule)::

    E: str = qty(MISSING, "[pressure]", ">0", "a solid resists deformation only with a positive modulus")
    nu: float = num(0.5, "[0,0.5]", "an isotropic, stable elastic solid has 0 <= nu <= 0.5")
    n_plates: int = num(100, ">=2", "a periodic array needs at least two plates")
    hinge_shear: str = choice("cowper", ("cowper", "paper", "none"), "the shear terms of Eq. k")
    figures: bool = flag(True, "render the PNG figures")
    name: str = text(MISSING, "a label for the material")
    routes: list = items(lambda: ["model"], "any", "the routes of the stability analysis")
    tip_heights: Any = custom(None, _check_heights, "tip elevations, units of D")

* ``qty(default, dimension, range, reason)``: a string with units (pint), e.g. ``"1.5 MPa"``;
  ``dimension`` as pint writes it (``"[length]"``, ``"[mass]/[length]**3"``).
* ``num(default, range, reason)``: an ``int`` or ``float`` (the annotation says which), finite.
* ranges: ``">0"``, ``">=0"``, ``">=2"``, ``"<1"``, ``"[0,0.5]"``, ``"(0,1.2]"``, ``"[0,90)deg"``
  (quantities in degrees), or ``"any"`` (any finite value; still give the reason).
* ``choice(default, options, reason)``, ``flag(default, reason)``, ``text(default, reason)``,
  ``items(factory, range, reason, min_len=0)`` (a list of numbers), ``custom(default, fn, reason)``
  (``fn(key, value)`` raises :class:`ConfigError` or returns nothing).
* Optional keys: annotate ``Optional[...]`` and default to ``None``; ``None`` is always allowed.
* Relations between keys (``h < L``, ``defect_cell < n_plates``) and memory estimates belong in
  the scene's ``check(ctx)`` hook (:class:`pipeline.scenes.Scene`), which runs right after
  these rules, also before any directory is created.
"""

from __future__ import annotations

import math
from dataclasses import MISSING as _DC_MISSING, dataclass, field, fields, is_dataclass
from typing import Any, Callable, Optional

from omegaconf import MISSING, DictConfig, OmegaConf

from pipeline.errors import ConfigError
from pipeline.units import check_range, parse_quantity


# ----------------------------------------------------------------------------------------
# rules
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Rule:
    """What a key allows and why.  ``kind``: qty, num, choice, flag, text, items, custom."""

    kind: str
    reason: str
    range: str = "any"
    dim: Optional[str] = None
    options: tuple = ()
    fn: Optional[Callable[[str, Any], Any]] = None
    min_len: int = 0

    def check(self, key: str, value: Any) -> Any:
        """Raise ConfigError (one line) unless ``value`` obeys the rule; return the parsed value."""
        if value is None:
            return None
        if self.kind == "qty":
            q = parse_quantity(key, value, self.dim)
            if self.range != "any":
                check_range(key, q, self.range, self.reason)
            return q
        if self.kind == "num":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{key}: expected a plain number ({self.reason}), got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"{key}: expected a finite number ({self.reason}), got {value!r}")
            if self.range != "any":
                check_range(key, value, self.range, self.reason)
            return value
        if self.kind == "choice":
            if value not in self.options:
                opts = ", ".join(repr(o) for o in self.options)
                raise ConfigError(f"{key}: expected one of {opts} ({self.reason}), got {value!r}")
            return value
        if self.kind == "flag":
            if not isinstance(value, bool):
                raise ConfigError(f"{key}: expected true or false ({self.reason}), got {value!r}")
            return value
        if self.kind == "text":
            if not isinstance(value, str):
                raise ConfigError(f"{key}: expected a string ({self.reason}), got {value!r}")
            return value
        if self.kind == "items":
            seq = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "__len__") and not isinstance(value, str) else None
            if seq is None:
                raise ConfigError(f"{key}: expected a list ({self.reason}), got {value!r}")
            if len(seq) < self.min_len:
                raise ConfigError(f"{key}: expected at least {self.min_len} value(s) ({self.reason}), got {len(seq)}")
            for i, v in enumerate(seq):
                Rule("num", self.reason, self.range).check(f"{key}[{i}]", v)
            return seq
        if self.kind == "custom":
            self.fn(key, value)
            return value
        raise ValueError(f"unknown rule kind {self.kind!r}")  # pragma: no cover - programming error


def _field(default, rule: Rule, factory=None):
    if factory is not None:
        return field(default_factory=factory, metadata={"rule": rule})
    return field(default=default, metadata={"rule": rule})


def qty(default, dim: str, range_: str, reason: str):
    """A quantity with units (see the module docstring)."""
    return _field(default, Rule("qty", reason, range_, dim=dim))


def num(default, range_: str, reason: str):
    """A plain int or float in ``range_``."""
    return _field(default, Rule("num", reason, range_))


def choice(default, options: tuple, reason: str):
    return _field(default, Rule("choice", reason, options=tuple(options)))


def flag(default, reason: str):
    return _field(default, Rule("flag", reason))


def text(default, reason: str):
    return _field(default, Rule("text", reason))


def items(factory, range_: str, reason: str, min_len: int = 0):
    return _field(None, Rule("items", reason, range_, min_len=min_len), factory=factory)


def custom(default, fn: Callable[[str, Any], Any], reason: str, factory=None):
    return _field(default, Rule("custom", reason, fn=fn), factory=factory)


def rule_of(schema: type, name: str) -> Optional[Rule]:
    """The rule declared for field ``name`` of dataclass ``schema`` (None: none declared)."""
    for f in fields(schema):
        if f.name == name:
            return f.metadata.get("rule")
    return None


def walk_schema(schema: type, prefix: str = ""):
    """``(dotted key, dataclass field, rule or None)`` of every leaf key of ``schema``."""
    for f in fields(schema):
        key = f"{prefix}{f.name}"
        sub = f.type if isinstance(f.type, type) else None
        if sub is None and f.default_factory is not _DC_MISSING:
            try:
                sub = type(f.default_factory())
            except Exception:  # noqa: BLE001 - a factory that needs arguments is not a group
                sub = None
        if sub is not None and is_dataclass(sub) and "rule" not in f.metadata:
            yield from walk_schema(sub, key + ".")
        else:
            yield key, f, f.metadata.get("rule")


def _check_out_name(key: str, value: Any) -> None:
    """``out_name``: a plain file name ending in .nc, inside the run directory (issue #15 item 5)."""
    import re

    v = str(value)
    if "/" in v or "\\" in v or v in (".", "..") or v.startswith(".") or not v.endswith(".nc") or len(v) <= 3:
        raise ConfigError(f"{key}: expected a plain file name ending in .nc (the archive is written into the "
                          f"run directory; choose the directory with hydra.run.dir=PATH), got {v!r}")
    if not re.fullmatch(r"[A-Za-z0-9_+=,@%-][A-Za-z0-9_.+=,@%-]*", v):
        raise ConfigError(f"{key}: use only letters, digits and . _ - + = , @ % in the archive name, got {v!r}")


def _check_seed(key: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
        raise ConfigError(f"{key}: must be an integer in [0, 2**63) (numpy's random generator takes "
                          f"non-negative seeds), got {value!r}")


# ----------------------------------------------------------------------------------------
# the schema: every key with its type, range and reason
# ----------------------------------------------------------------------------------------
_LEN = "lengths are positive"
_DENS = "densities are positive"


@dataclass
class MaterialConf:
    """Solid and liquid properties.  Optional entries are needed only by some scenes."""

    name: str = text(MISSING, "a label for the material, recorded in the archive")
    E: str = qty(MISSING, "[pressure]", ">0", "a solid resists deformation only with a positive modulus")  #: Young's modulus
    nu: float = num(0.5, "[0,0.5]", "an isotropic, stable elastic solid has 0 <= nu <= 0.5")  #: Poisson ratio
    sigma: str = qty(MISSING, "[force]/[length]", ">0", "surface tension of a liquid-air interface is positive")
    rho_liquid: str = qty(MISSING, "[mass]/[length]**3", ">0", _DENS)  #: liquid density
    mu: str = qty(MISSING, "[pressure]*[time]", ">0", "viscosity dissipates energy, so it is positive")
    g: str = qty("9.8 m/s^2", "[length]/[time]**2", ">=0", "gravity points down or is absent")  #: Bond number only
    #: critical (receding) contact angle of the liquid on the solid; 0 has no pinned meniscus
    alpha: str = qty("10 deg", "[]", "[0,90)deg", "a wetting liquid recedes at a contact angle in [0, 90) deg; 0 is perfectly wetting")
    rho_solid: Optional[str] = qty(None, "[mass]/[length]**3", ">0", _DENS)  #: inertial time scale only
    tau_m: Optional[str] = qty(None, "[time]", ">0", "relaxation times are positive")  #: if measured directly
    #: loss tangent of the solid at loss_omega; tau_m = tan(delta)/omega needs a lossy solid
    loss_tangent: Optional[float] = num(None, ">0", "tau_m = tan(delta)/omega: a solid without loss has no relaxation time")
    loss_omega: Optional[str] = qty(None, "1/[time]", ">0", "a measurement frequency is positive")
    hysteresis_fraction: Optional[float] = num(None, "(0,1]", "hysteresis is a positive fraction of the work done")
    afm_deflection: Optional[str] = qty(None, "[length]", ">0", "the AFM test deflects the fibre")
    afm_rate: Optional[str] = qty(None, "[length]/[time]", ">0", "the AFM test deflects the fibre at a finite rate")
    tau_e: Optional[str] = qty(None, "[time]", ">0", "drying takes a positive time")  #: evaporation time scale
    #: work of adhesion of two contacting plates (0: the paper's model; lamella dynamics)
    adhesion: str = qty("0 J/m^2", "[force]/[length]", ">=0", "a work of adhesion (energy per area) is not negative")


@dataclass
class GeometryConf:
    """Array geometry: lamellae (h, L, D, W) or pillars (R, L, D)."""

    kind: str = choice(MISSING, ("lamellae", "pillars"), "the two array types of the paper")
    L: str = qty(MISSING, "[length]", ">0", _LEN)  #: plate / pillar height
    D: str = qty(MISSING, "[length]", ">0", _LEN)  #: spacing between neighbouring plates / pillar bases
    h: Optional[str] = qty(None, "[length]", ">0", _LEN)  #: plate thickness (lamellae)
    W: Optional[str] = qty(None, "[length]", ">0", _LEN)  #: plate depth (lamellae)
    R: Optional[str] = qty(None, "[length]", ">0", _LEN)  #: pillar radius (pillars)
    system_size: Optional[str] = qty(None, "[length]", ">0", _LEN)  #: lateral size of the pillar patch (Darcy time)


@dataclass
class SolverConf:
    """Accuracy knobs.  Each scene uses the ones it needs; presets live in conf/solver."""

    preset: str = text("default", "the name of the preset (conf/solver/NAME.yaml), recorded in the archive")
    # meniscus root solves (lamellae)
    meniscus_root_tol: float = num(1e-12, "(0,0.01]", "a root tolerance is positive and small against 1")
    meniscus_max_iter: int = num(60, "[1,100000]", "a root solve needs at least one iteration")
    # time integration (lamellae and pillar dynamics)
    #: CVODE (SUNDIALS through scikit-sundae) is optional: pip install elastocap[cvode]; measured
    #: against BDF in benchmarks/bench_stepper.py (docs/lamellae-dynamics.md, "Integrator")
    method: str = choice("BDF", ("BDF", "Radau", "CVODE", "multirate"), "the implicit integrators the stiff plate dynamics run on")
    rtol: float = num(1e-6, "(0,0.1]", "a relative error tolerance is positive; above 0.1 nothing is resolved")
    atol: float = num(1e-9, ">0", "an absolute error tolerance is positive")
    #: largest time step, tau_m.  The error control sets the step during bundling (~0.02 tau_m);
    #: this cap only bounds the slow late phase of drying (10 tau_m = 1/30 of the paper's
    #: drying time), so that dense output and event location see every stage of it.
    max_step: float = num(10.0, ">0", "a time step is positive")
    event_tol: float = num(1e-9, "(0,0.01]", "event times are located to a positive, small tolerance (tau_m)")
    #: contact distance of two lamella tips (units L): closer tips touch (a unilateral constraint)
    contact_gap: float = num(1e-6, "(0,0.1)", "a contact distance is positive and small against the plate height")
    #: true: contacts are unilateral constraints and the run carries on; false: the run stops at
    #: the first contact (stop_reason = contact), the model before contact mechanics
    contact_mechanics: bool = flag(True, "carry runs through contact (true) or stop at the first contact (false)")
    output_dt: float = num(0.25, ">0", "the output interval (tau_m) must be positive")
    # volume grids (stability scenes)
    n_volumes: int = num(1000, "[2,10000000]", "a volume grid needs at least two points")
    # pillar interface (finite elements)
    mesh_size: float = num(0.08, "(0,1]", "target element size in units of the pillar spacing D")
    element_order: int = choice(2, (1, 2), "linear or quadratic finite elements")
    newton_tol: float = num(1e-10, "(0,0.01]", "a Newton tolerance is positive and small")
    newton_max_iter: int = num(50, "[1,100000]", "Newton needs at least one iteration")
    newton_damping: float = num(1.0, "(0,1]", "a damped Newton step is a positive fraction of the full step")
    continuation_steps: int = num(4, "[1,100000]", "at least one continuation step")
    #: graded ring layer at every tip edge (null: the preset's, elastocap.pillars.interface.PRESETS):
    #: segments per tip circle (rounded up to a multiple of 8), thickness growth per ring, first
    #: ring's thickness in units of the steep layer's width rho (1 - sin^2 phi) / 2
    ring_segments: Optional[int] = num(None, "[8,100000]", "a tip circle needs at least 8 segments (fewer crash Triangle or miss the pressure)")
    layer_growth: Optional[float] = num(None, "[1,4]", "ring thicknesses grow outward by a factor of at least 1")
    layer_first: Optional[float] = num(None, "(0,1]", "the first ring is a positive fraction of the steep layer's width")
    #: Triangle's quality bound (smallest angle, degrees) of the mesh outside the tip layers
    #: (null: the preset's, 25 deg for fast, 30 deg for the others)
    min_angle: Optional[float] = num(None, "[0,34]", "Triangle's quality refinement terminates only up to about 34 degrees")
    # pillar dynamics (pillars_2x2, pillars, pillars_10x16): the moving interface is solved
    # at every stage of every step, so it has its own (coarser) mesh knob
    pillar_dyn_mesh_size: float = num(0.3, "(0,1]", "bulk mesh edge of the moving interface, units of D")
    pillar_dyn_atol: float = num(1e-3, "(0,0.1]", "a positive error tolerance per step on the tip positions, units of D")
    pillar_dyn_dt_max: float = num(2.0, ">0", "a positive largest time step, units of tau_m")
    #: time stepping of the tip dynamics: explicit Bogacki-Shampine 3(2) or the linearly
    #: implicit Rosenbrock-W ROS2 with a coloured finite-difference Jacobian
    pillar_dyn_method: str = choice("bs3", ("bs3", "ros2"), "one of the implemented time-stepping methods")
    #: refine the moving interface's mesh (sizes x 0.7) at most this many times when a tiny step
    #: still finds no surface, before the existence check decides (a coarse mesh's own limit)
    pillar_dyn_refinements: int = num(0, "[0,5]", "a small number of mesh refinements (each makes every later solve dearer)")
    #: the tip dynamics' other numerical knobs (null: the default of
    #: elastocap.pillars.dynamics.DynamicsSettings, whose docstring says what each does and why)
    pillar_dyn_remesh_fraction: Optional[float] = num(None, "(0,0.6)", "a moved mesh folds when a tip moves beyond ~0.6 of its room")
    pillar_dyn_transport_hops: Optional[int] = num(None, "[0,100]", "a count of solves on moved meshes (0: no transport)")
    pillar_dyn_stability_factor: Optional[float] = num(None, "(0,2.5]", "bs3's real stability interval ends near 2.5")
    pillar_dyn_stability_memory: Optional[float] = num(None, "[0,1)", "a decaying memory of the stiffest rate (0: none)")
    pillar_dyn_growth_limit: Optional[float] = num(None, "(0,1)", "ros2's W = I - gamma dt J is singular at gamma dt lambda = 1")
    pillar_dyn_stage_room_fraction: Optional[float] = num(None, ">0", "a first ROS2 stage may move a tip by a positive fraction of its room")
    pillar_dyn_steep_layer_sine: Optional[float] = num(None, "(0,1]", "a contact-line sine lies in (0, 1]")
    pillar_dyn_depin_margin: Optional[float] = num(None, "[0,0.05]", "a small distance above the existence limit, in V/V_flat")
    pillar_dyn_jacobian_max_age: Optional[int] = num(None, ">=1", "a Jacobian is reused for at least one accepted step")
    pillar_dyn_jacobian_move: Optional[float] = num(None, ">0", "a positive tip move (D) after which the Jacobian is rebuilt")
    pillar_dyn_jacobian_eps: Optional[float] = num(None, "(0,0.01]", "a small positive finite-difference displacement (D)")
    # elastica table
    elastica_table_n: int = num(2000, "[10,10000000]", "the elastica table needs enough points to interpolate")


@dataclass
class ModelConf:
    """Modelling choices that are not material, geometry or accuracy."""

    #: shear term of the Timoshenko hinge, Eq. k: "cowper" (derived: F L/(kappa G h)),
    #: "paper" (as printed: kappa F L/(G h), reproduces k_b ~ 13.5) or "none"; see docs/paper-errata.md
    hinge_shear: str = choice("cowper", ("cowper", "paper", "none"), "the shear term of the hinge, Eq. k")
    #: evaporation law of the lamella cells: "paper" (Eq. dvdt) or "diffusive" (through the
    #: meniscus and the two open ends of a cell of depth geometry.W; elastocap/lamellae/evaporation.py)
    evaporation: str = choice("paper", ("paper", "diffusive"), "the evaporation law of the lamella cells")


@dataclass
class DaskConf:
    """Sweep-only arguments of ``sweep`` and ``report`` (``dask.KEY=VALUE``; not part of any run)."""

    address: Optional[str] = custom(None, lambda k, v: _check_dask_address(k, v), "a running dask scheduler")
    n_workers: Optional[int] = num(None, "[0,4096]", "LocalCluster size; 0 runs without dask")
    dashboard: bool = flag(False, "start the dask dashboard and print its address")


def _check_dask_address(key: str, value: Any) -> None:
    v = str(value)
    if "://" not in v or v.endswith("://"):
        raise ConfigError(f"{key}: expected a scheduler address such as tcp://HOST:PORT, got {v!r}")


@dataclass
class ArchiveConf:
    """How a run's archive stores its time series (pipeline.archive.apply_layout)."""

    #: keep the output times that linear interpolation in t needs to reproduce every time series
    #: within this fraction of its range (events, extremes and the ends always kept); 0 keeps all
    time_rtol: float = num(1e-3, "[0,0.5]", "a fraction of each time series' range; 0 keeps every output time")
    #: store float64 time series as float32 (half the size; about 7 significant digits)
    float32: bool = flag(False, "store float64 time series as float32")


@dataclass
class Config:
    material: MaterialConf = field(default_factory=MaterialConf)
    geometry: GeometryConf = field(default_factory=GeometryConf)
    solver: SolverConf = field(default_factory=SolverConf)
    model: ModelConf = field(default_factory=ModelConf)
    archive: ArchiveConf = field(default_factory=ArchiveConf)
    #: the scene's own parameters, validated by the scene's schema (``Scene.exp_schema``)
    exp: Any = custom(None, lambda k, v: None, "checked key by key against the scene's own schema")
    seed: int = custom(0, _check_seed, "seeds the run's random generator")
    out_name: Optional[str] = custom(None, _check_out_name, "archive file name (default: <scene>.nc)")
    figures: bool = flag(True, "render the scene's PNG figures next to the archive")
    #: seconds of wall time between checkpoints (0: off)
    checkpoint_interval: float = num(30.0, "[0,1e9]", "seconds of wall time between checkpoints; 0 turns them off")
    resume: bool = flag(False, "continue from the checkpoint in the run directory")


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
        # Inputs: a scene that does not import fails loudly (SceneImportError, or ConfigError for
        # a user's scene file), it is never silently left out (issue #18 item 1)
        schema = scenes.get(name).exp_schema
        node = OmegaConf.structured(schema)
        OmegaConf.set_readonly(node, False)  # frozen dataclasses are read-only in OmegaConf
        cs.store(group="exp_schema", name=name, node=node)
    _REGISTERED.update(store=cs, scenes=key)


def _specs():
    """QUANTITY_SPECS / NUMBER_SPECS: the material and geometry rules, as views of the schema."""
    qs, ns = {}, {}
    for key, _, rule in walk_schema(Config):
        if rule is None or not key.startswith(("material.", "geometry.")):
            continue
        if rule.kind == "qty":
            qs[key] = (rule.dim, None if rule.range == "any" else rule.range, rule.reason)
        elif rule.kind == "num":
            ns[key] = (rule.range, rule.reason)
    return qs, ns


# key -> (dimension, range rule or None, reason), and key -> (range, reason): from the schema
QUANTITY_SPECS, NUMBER_SPECS = _specs()

#: quantities are refused outside this range of magnitudes in SI base units: the derived
#: groups raise lengths to the 4th power and divide by them, which overflows or underflows
#: double precision long before 1e+-300 (issue #15 item 8)
SI_MAGNITUDE_RANGE = (1e-30, 1e30)


def _get(cfg: DictConfig, dotted: str) -> Any:
    try:
        return OmegaConf.select(cfg, dotted, default=None, throw_on_resolution_failure=True)
    except Exception as err:  # noqa: BLE001 - OmegaConf's interpolation errors
        raise ConfigError(interpolation_message(dotted, cfg, err)) from None


def interpolation_message(key: str, cfg: Any, err: BaseException) -> str:
    """One line for a value ``${...}`` that does not resolve."""
    raw = "?"
    try:
        node = OmegaConf.select(cfg, key, default=None, throw_on_resolution_failure=False)
        parent, _, leaf = key.rpartition(".")
        container = OmegaConf.select(cfg, parent) if parent else cfg
        raw = OmegaConf.to_container(container, resolve=False).get(leaf, node) if container is not None else node
    except Exception:  # noqa: BLE001
        pass
    first = " ".join(str(err).split("full_key")[0].split())
    return f"{key}: cannot resolve the interpolation {raw!r} ({first}); give a plain value"


def _unknown_key(key: str) -> ConfigError:
    return ConfigError(f"{key}: unknown configuration key (check the spelling; `python -m pipeline run "
                       f"+exp=NAME --cfg job` lists the keys; `+` adds only a scene, +exp=NAME)")


def check_config(cfg: DictConfig) -> dict[str, Any]:
    """Check every key of ``cfg`` except ``exp`` against its rule; ConfigError on the first bad one.

    Also refuses keys the schema does not have (``+material.foo=1``, ``+foo=1``, which Hydra's
    ``+`` would store) and interpolations that do not resolve.  Returns ``{dotted key: parsed
    value}`` of every key that is set.
    """
    known = {key: rule for key, _, rule in walk_schema(Config)}
    out: dict[str, Any] = {}
    for key, rule in known.items():
        if key == "exp":
            continue
        raw = _get(cfg, key)
        if rule is None:  # pragma: no cover - tests/pipeline/test_units_config.py forbids it
            raise ConfigError(f"{key}: the schema declares no rule for this key")
        out[key] = rule.check(key, raw)
    groups = {k.split(".")[0] for k in known if "." in k}
    for top in cfg.keys():
        top = str(top)
        if top in ("exp", "hydra"):
            continue
        if top in groups:
            node = cfg.get(top)
            if isinstance(node, DictConfig):
                for sub in node.keys():
                    if f"{top}.{sub}" not in known:
                        raise _unknown_key(f"{top}.{sub}")
        elif top not in known:
            raise _unknown_key(top)
    if out.get("solver.method") == "multirate":
        from elastocap.lamellae.multirate import MAX_RTOL

        if out["solver.rtol"] > MAX_RTOL:
            raise ConfigError(f"solver.rtol: solver.method=multirate needs rtol <= {MAX_RTOL:g}, got "
                              f"{out['solver.rtol']:g} (looser, it dries cells out of turn: docs/lamellae-dynamics.md)")
    return out


def physical_inputs(cfg: DictConfig) -> dict[str, Any]:
    """Check every key (:func:`check_config`); return the physical inputs of ``cfg``.

    Returns
    -------
    dict
        ``{"material.E": Quantity, ..., "material.nu": 0.5, ...}`` for every key that is set.

    Raises
    ------
    ConfigError
        On the first bad value, naming the key.
    """
    import pint

    checked = check_config(cfg)
    out: dict[str, Any] = {}
    lo, hi = SI_MAGNITUDE_RANGE
    for key in (*QUANTITY_SPECS, *NUMBER_SPECS):
        v = checked.get(key)
        if v is None:
            continue
        if isinstance(v, pint.Quantity):
            mag = abs(float(v.to_base_units().magnitude))
            if mag != 0 and not lo <= mag <= hi:
                raise ConfigError(f"{key}: {v:~P} is outside the magnitudes the derivation can represent "
                                  f"({lo:g} to {hi:g} in SI base units; the derived groups take powers of it)")
            out[key] = v
        else:
            out[key] = float(v)
    out["model.hinge_shear"] = checked["model.hinge_shear"]
    out["model.evaporation"] = checked["model.evaporation"]
    kind = checked["geometry.kind"]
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
    check_exp(scene_name, schema, merged)
    OmegaConf.set_readonly(merged, True)
    return merged


def check_exp(scene_name: str, schema: type, exp: DictConfig) -> None:
    """Check every ``exp.KEY`` of a scene against the rule its schema declares.

    A scene key without a rule (a user scene that declares none) is checked for its type only
    (by OmegaConf, at the merge).
    """
    for f in fields(schema):
        rule = f.metadata.get("rule")
        key = f"exp.{f.name}"
        try:
            value = OmegaConf.select(exp, f.name, throw_on_resolution_failure=True)
        except Exception as err:  # noqa: BLE001 - interpolation errors
            raise ConfigError(interpolation_message(f.name, exp, err).replace(f.name, key, 1)) from None
        if rule is not None:
            if isinstance(value, DictConfig) or hasattr(value, "_content"):
                value = OmegaConf.to_container(value, resolve=True)
            rule.check(key, value)


# ----------------------------------------------------------------------------------------
# rules shared by scene schemas (custom rules: fn(key, value) raises ConfigError)
# ----------------------------------------------------------------------------------------
def drying_time_rule(key: str, value: Any) -> None:
    """``exp.drying_time``: a positive time with units, or empty (then ``material.tau_e``)."""
    if value in ("", None):
        return
    check_range(key, parse_quantity(key, value, "[time]"), ">0", "drying takes a positive time")


def tips_rule(key: str, value: Any) -> None:
    """``exp.tip_displacements``: an arrangement name or a list of [X, Y] pairs of finite numbers."""
    if isinstance(value, str):
        return  # the scene checks the name against its arrangements
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key}: expected an arrangement name or a list of [X, Y] pairs, got {value!r}")
    for i, pair in enumerate(value):
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2):
            raise ConfigError(f"{key}[{i}]: expected an [X, Y] pair (units of D), got {pair!r}")
        for v in pair:
            Rule("num", "tip displacements are finite numbers (units of D)").check(f"{key}[{i}]", v)


def heights_rule(key: str, value: Any) -> None:
    """``exp.tip_heights``: null, a positive number or a list of positive numbers (units of D)."""
    vals = value if isinstance(value, (list, tuple)) else [value]
    for i, v in enumerate(vals):
        Rule("num", "tip elevations are positive (units of D)", ">0").check(f"{key}[{i}]" if vals is value else key, v)


def routes_rule(key: str, value: Any) -> None:
    """``exp.routes``: a non-empty list of the stability routes."""
    routes = ("model", "corrected", "printed", "printed_fixed_volume")  # elastocap.lamellae.stability.ROUTES
    if not isinstance(value, (list, tuple)) or not value or any(r not in routes for r in value):
        raise ConfigError(f"{key}: expected a non-empty list of {', '.join(routes)}, got {value!r}")


# ----------------------------------------------------------------------------------------
# memory before allocation (issue #15 item 7): scenes' check hooks estimate from the config
# ----------------------------------------------------------------------------------------
def memory_limit() -> float:
    """Bytes a run may plan to hold: ``ELASTOCAP_MAX_MEMORY_GB``, else half of the physical memory."""
    import os

    env = os.environ.get("ELASTOCAP_MAX_MEMORY_GB")
    if env:
        try:
            return float(env) * 1e9
        except ValueError:
            raise ConfigError(f"ELASTOCAP_MAX_MEMORY_GB: expected a number of GB, got {env!r}") from None
    try:
        return 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8e9


def memory_guard(key: str, need_bytes: float, what: str, hint: str) -> None:
    """ConfigError when ``need_bytes`` (an estimate made before allocating) exceeds :func:`memory_limit`."""
    limit = memory_limit()
    if not need_bytes <= limit:
        raise ConfigError(f"{key}: {what} would need about {need_bytes / 1e9:.3g} GB of memory, more than the "
                          f"{limit / 1e9:.3g} GB allowed (half the RAM; ELASTOCAP_MAX_MEMORY_GB sets it); {hint}")


#: bytes per plate of the lamella integrator's state: state, BDF history (6 x 2N), the sparse
#: Jacobian and its LU factors (~10 nonzeros per row of 2N rows, values and indices), meniscus
#: work vectors; an upper estimate of the measured peak (tests/pipeline/test_units_config.py)
LAMELLA_BYTES_PER_PLATE = 4096
#: float64 series the lamella scenes archive per plate and output time (drying._SERIES_PER_PLATE)
LAMELLA_SERIES_PER_PLATE = 14


def lamella_memory_guard(ctx, n_plates: int, t_end: float) -> None:
    """The lamella dynamics' state, Jacobian and output grid for ``n_plates`` fit in memory."""
    dt = float(ctx.solver.output_dt)
    frames = math.floor(t_end / dt + 1e-9) + 1
    state = float(LAMELLA_BYTES_PER_PLATE) * n_plates
    output = 8.0 * LAMELLA_SERIES_PER_PLATE * n_plates * frames
    memory_guard("exp.n_plates", state + output,
                 f"{n_plates} plates ({state / 1e9:.3g} GB of solver state) and {frames} output times "
                 f"({output / 1e9:.3g} GB)",
                 "use fewer plates, a larger solver.output_dt (it only samples the output) or a shorter exp.t_end")


#: bytes per degree of freedom of the pillar finite elements: sparse matrix (~25-50 nonzeros
#: per row for P1/P2, values and indices), its sparse LU with fill-in, and the work vectors
PILLAR_BYTES_PER_DOF = 8192


def pillar_memory_guard(ctx, n_pillars: int) -> None:
    """The pillar interface mesh of ``n_pillars`` cells at ``solver.mesh_size`` fits in memory."""
    h = float(ctx.solver.mesh_size)
    order = int(ctx.solver.element_order)
    # ~2/h^2 triangles per unit cell of side D; P1 ~ 1 node per triangle/2, P2 ~ 4x the P1 nodes
    dofs = n_pillars * (2.0 / (h * h)) * (0.5 if order == 1 else 2.0) + 100.0
    memory_guard("exp.nx", PILLAR_BYTES_PER_DOF * dofs,
                 f"{n_pillars} pillars at solver.mesh_size={h:g} ({dofs:.3g} finite-element unknowns)",
                 "use fewer pillars or a larger solver.mesh_size")
