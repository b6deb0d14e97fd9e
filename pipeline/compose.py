"""Compose configurations with Hydra's compose API and turn Hydra's errors into one line."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from pipeline.errors import ConfigError

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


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
    overrides = [o for o in overrides if not o.lstrip("+~").startswith("hydra.")]
    return _compose(overrides, job_name="pipeline", return_hydra_config=False)


def compose_with_hydra(overrides: list[str], job_name: str = "pipeline") -> DictConfig:
    """Compose ``conf/config.yaml`` with all ``overrides``, ``hydra.*`` ones included; keep the hydra node.

    This is the configuration ``hydra.main`` composes for a run (before it adds
    ``hydra.mode=RUN``) when ``job_name`` is the task name Hydra derives from the task
    function: same search path (``hydra.conf``, ``CONF_DIR``, structured configs), same
    version base, RunMode.RUN.  :func:`job_config` of it is :func:`compose` of the same
    overrides, so one composition serves both the checks and the run.

    Raises
    ------
    ConfigError
        As :func:`compose`, and for bad ``hydra.*`` overrides.
    """
    return _compose(list(overrides), job_name=job_name, return_hydra_config=True)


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
