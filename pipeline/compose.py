"""Compose configurations with Hydra's compose API and turn Hydra's errors into one line."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from pipeline.errors import ConfigError

def _find_conf_dir() -> Path:
    """The configuration directory: ``pipeline/conf`` inside an installed wheel (the build copies
    the top-level ``conf/`` there, see pyproject.toml), else the source tree's ``conf/``."""
    here = Path(__file__).resolve().parent
    packaged = here / "conf"
    return packaged if (packaged / "config.yaml").is_file() else here.parent / "conf"


CONF_DIR = _find_conf_dir()
#: the source tree (repository root) when running from one, else None (an installed wheel)
SOURCE_ROOT = None if CONF_DIR.parent == Path(__file__).resolve().parent else CONF_DIR.parent


def data_dir(*parts: str) -> Path:
    """``data/...`` of the source tree, or the copy shipped in the wheel (``pipeline/data/...``)."""
    packaged = Path(__file__).resolve().parent.joinpath("data", *parts)
    return packaged if packaged.exists() or SOURCE_ROOT is None else SOURCE_ROOT.joinpath("data", *parts)


def docs_dir(*parts: str) -> Path:
    """Where generated docs go: the source tree's ``docs/``, else ``docs/`` of the working directory."""
    return (SOURCE_ROOT / "docs" if SOURCE_ROOT is not None else Path("docs")).joinpath(*parts)

#: groups whose choice a command line may make once (``material=A material=B`` is refused)
def _groups() -> set[str]:
    return {p.name for p in CONF_DIR.iterdir() if p.is_dir()} | {"exp"}


#: characters Hydra's override grammar cannot read in an unquoted value, and why they appear
_NEEDS_QUOTES = {"^": "kg/m^3", "(": "kg/(m*s)", ")": "kg/(m*s)", "'": "", '"': "", "{": "", "}": "",
                 "$": "", "=": "", "\\": "", "#": "", "|": "", "&": "", ";": "", "<": "", ">": "",
                 "!": "", "?": "", "`": "", "%": ""}


def _split_kv(o: str) -> tuple[str, str] | None:
    if "=" not in o:
        return None
    k, v = o.split("=", 1)
    return k, v


def _quote_hint(key: str, value: str) -> str:
    inner = value.replace("'", "\\'")
    return f"\"{key}='{inner}'\" (the double quotes for the shell, the single ones for Hydra)"


def prepare_overrides(overrides: list[str]) -> list[str]:
    """Check and normalise command-line overrides before Hydra's override parser sees them.

    * A value with a non-ASCII character (``40 µm``, ``40 μm``, ``10°``), which Hydra's grammar
      cannot read unquoted, is quoted for it (``material.alpha='10°'``; pint reads the symbols,
      :func:`pipeline.units.normalise`); inside a sweep list the symbols are spelt in ASCII.
    * An unquoted value Hydra cannot read (``^``, ``(``...) is one line saying how to quote it.
    * A word without ``=`` right after ``KEY=VALUE`` is the rest of a value the shell split at
      a space: one line saying how to quote it.
    * ``exp=NAME`` without a ``+exp=`` says to write ``+exp=NAME``.
    * A group chosen twice (``material=A material=B``) is refused (Hydra keeps the last silently).

    Returns the overrides to give Hydra; raises ConfigError (one line).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from pipeline.units import _SYMBOLS

    parser = OverridesParser.create()
    out: list[str] = []
    chosen: dict[str, str] = {}
    groups = _groups()
    has_plus_exp = any(o.startswith("+exp=") for o in overrides)
    for i, o in enumerate(overrides):
        kv = _split_kv(o)
        if kv is None:
            prev = _split_kv(overrides[i - 1]) if i else None
            import re

            looks_like_key = re.fullmatch(r"[+~]?[A-Za-z_]\w*(\.\w+)+", o) is not None
            if prev is not None and o and not looks_like_key and re.match(r"^[+-]?(\d|\.\d)", prev[1]):
                raise ConfigError(f"{o!r}: not an override KEY=VALUE; if it is the rest of the value "
                                  f"{prev[0]}={prev[1]!r}, the shell split it at a space: write "
                                  f"{_quote_hint(prev[0], prev[1] + ' ' + o)}")
            out.append(o)  # Hydra's parser reports it ("missing EQUAL")
            continue
        key, value = kv
        bare = key.lstrip("+~")
        if key == "exp" and not has_plus_exp:
            raise ConfigError(f"exp={value}: the scene group has no default, so it is added with a '+': "
                              f"write +exp={value}")
        if bare in groups and not key.startswith("~"):
            if bare in chosen and chosen[bare] != o:
                raise ConfigError(f"{bare}: chosen twice ({chosen[bare]} and {o}); give one choice")
            chosen[bare] = o
        if any(ord(c) > 127 for c in value) and value[:1] not in ("'", '"'):
            if any(c in value for c in ",[]'\""):
                for sym, rep in _SYMBOLS.items():
                    value = value.replace(sym, rep)
            if any(ord(c) > 127 for c in value) or not any(c in value for c in ",[]"):
                if "'" in value:
                    raise ConfigError(f"{bare}: the value {value!r} has a non-ASCII character and a quote; "
                                      f"quote it for Hydra: {_quote_hint(key, value)}")
                value = f"'{value}'"
            o = f"{key}={value}"
        try:
            parser.parse_override(o)
        except Exception as err:  # noqa: BLE001 - Hydra's grammar errors
            evaluating = "while evaluating" in str(err)  # a sweep function: Hydra's own message is clear
            bad = (next((c for c in value if c in _NEEDS_QUOTES), None)
                   if value[:1] not in ("'", '"') and not evaluating else None)
            if bad is not None:
                alt = " (or write powers as **, e.g. kg/m**3)" if bad == "^" else ""
                raise ConfigError(f"{bare}: Hydra cannot read {bad!r} in an unquoted value ({value!r}); "
                                  f"quote it: {_quote_hint(key, value)}{alt}") from None
            msg = hydra_error_message(err)
            if not msg.startswith("malformed override"):
                msg = f"malformed override {o!r}: " + msg.split(": ", 1)[-1]
            raise ConfigError(msg) from None
        out.append(o)
    return out


def config_dir_override(dirs: list[str], overrides: list[str]) -> list[str]:
    """``--config-dir DIR`` (Hydra's flag; repeatable) as the override ``hydra.searchpath=[file://DIR]``.

    A user's own configuration directory (``DIR/material/NAME.yaml``, ``DIR/geometry/...``,
    ``DIR/exp/NAME.yaml``) is searched after the package's ``conf/``, so its files add options
    to the groups (a package file of the same name wins).  ConfigError if a directory does not exist.
    """
    if not dirs:
        return overrides
    urls = []
    for d in dirs:
        path = Path(d).expanduser()
        if not path.is_dir():
            raise ConfigError(f"--config-dir: {d!r} is not a directory; expected a directory holding "
                              f"GROUP/NAME.yaml files (material/, geometry/, exp/, solver/)")
        urls.append("file://" + str(path.resolve()))
    if any(is_searchpath(o) for o in overrides):
        raise ConfigError("--config-dir: give either --config-dir DIR or hydra.searchpath=[...], not both")
    return [*overrides, "hydra.searchpath=[" + ",".join(urls) + "]"]


def is_searchpath(override: str) -> bool:
    """``hydra.searchpath=[...]``: extra configuration directories (a user's own configs)."""
    return override.lstrip("+~").startswith("hydra.searchpath")


def hydra_error_message(err: BaseException) -> str:
    """One clear line from a Hydra/OmegaConf composition error."""
    text = " ".join(str(err).split())
    name = type(err).__name__
    if name == "MissingConfigException" or "Could not find" in text:
        import re

        m = re.search(r"Could not find '([^']+)'", text)
        group, _, opt = (m.group(1) if m else "").partition("/")
        if group and opt:
            avail = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
            return f"{group}: unknown option {opt!r}; available: {', '.join(avail)}"
    if "not in struct" in text or "Could not override" in text or "Could not append" in text:
        import re

        m = re.search(r"Could not (?:override|append to) '([^']+)'", text) or re.search(r"full_key: (\S+)", text)
        key = m.group(1) if m else "?"
        return f"{key}: unknown configuration key (check the spelling; `--cfg job` lists the keys)"
    if name in ("OverrideParseException", "LexerNoViableAltException") or "Error parsing override" in text:
        return f"malformed override: {text}"
    cause = err.__cause__ or err.__context__
    if "Error merging override" in text and cause is not None:
        import re

        m = re.search(r"Error merging override (\S+?)=(.*)", text)
        key = m.group(1).lstrip("+~") if m else "?"
        given = m.group(2) if m else "?"
        ctext = " ".join(str(cause).split("full_key")[0].split())
        m2 = re.search(r"could not be converted to (\w+)", ctext)
        want = ("an " if m2.group(1)[0].lower() in "aeiou" else "a ") + m2.group(1).lower() if m2 else ctext
        return f"{key}: expected {want}, got {given!r}"
    if "ValidationError" in name or "Value '" in text:
        return f"invalid value: {text}"
    return f"{name}: {text}"


def compose(overrides: list[str]) -> DictConfig:
    """Compose ``conf/config.yaml`` with ``overrides`` (no ``hydra.*`` keys).

    Raises
    ------
    ConfigError
        With a one-line message for unknown keys, unknown options, malformed overrides.
    """
    overrides = [o for o in overrides if not o.lstrip("+~").startswith("hydra.") or is_searchpath(o)]
    return _compose(overrides, job_name="pipeline", return_hydra_config=False)


def compose_with_hydra(overrides: list[str], job_name: str = "pipeline", cache: bool = False) -> DictConfig:
    """Compose ``conf/config.yaml`` with all ``overrides``, ``hydra.*`` ones included; keep the hydra node.

    This is the configuration ``hydra.main`` composes for a run (before it adds
    ``hydra.mode=RUN``) when ``job_name`` is the task name Hydra derives from the task
    function: same search path (``hydra.conf``, ``CONF_DIR``, structured configs), same
    version base, RunMode.RUN.  :func:`job_config` of it is :func:`compose` of the same
    overrides, so one composition serves both the checks and the run.

    ``cache``: reuse the result of an earlier identical composition kept on disk
    (:mod:`pipeline.compose_cache`: keyed by the hashes of the configuration files and the
    package sources; a plain ``run`` uses it).

    Raises
    ------
    ConfigError
        As :func:`compose`, and for bad ``hydra.*`` overrides.
    """
    if not cache:
        return _compose(list(overrides), job_name=job_name, return_hydra_config=True)
    import copy

    from pipeline import compose_cache

    generic, run_dir = compose_cache.generic_run_dir(list(overrides))
    key = compose_cache.key(generic, job_name, True, CONF_DIR)
    cfg = compose_cache.load(key)
    if cfg is not None:
        return compose_cache.with_run_dir(cfg, compose_cache.RUN_DIR_PLACEHOLDER, run_dir)
    cfg = _compose(list(overrides), job_name=job_name, return_hydra_config=True)
    if key is not None:
        compose_cache.store(key, compose_cache.with_run_dir(copy.deepcopy(cfg), run_dir, compose_cache.RUN_DIR_PLACEHOLDER))
    return cfg


def job_config(full: DictConfig) -> DictConfig:
    """The job part of a :func:`compose_with_hydra` config: what :func:`compose` returns.

    A copy, with the hydra node removed the way Hydra's compose API removes it, so that
    resolving it (``prepare`` does) leaves ``full`` untouched for the run.
    """
    import copy

    from omegaconf import open_dict

    cfg = copy.deepcopy(full)
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg


def _compose(overrides: list[str], job_name: str, return_hydra_config: bool) -> DictConfig:
    from hydra import compose as hcompose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from pipeline.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=job_name):
            return hcompose(config_name="config", overrides=overrides, return_hydra_config=return_hydra_config)
    except Exception as err:  # hydra raises many exception types; all are input errors here
        raise ConfigError(hydra_error_message(err)) from None
    finally:
        GlobalHydra.instance().clear()
