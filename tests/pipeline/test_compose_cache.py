"""The cached composition of a plain run (pipeline/compose_cache.py): what it returns is what
Hydra composes, and any change to what the composition reads is another key."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from pipeline import compose as pc
from pipeline import compose_cache as cc


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("ELASTOCAP_COMPOSE_CACHE", str(d))
    monkeypatch.delenv("ELASTOCAP_SCENE_PATH", raising=False)
    return d


def _nodes(cfg, path=""):
    """(path, node metadata, value of a leaf) of every node: types, flags, optional, interpolations."""
    from omegaconf import DictConfig, ListConfig

    yield path, cfg._metadata, None if isinstance(cfg, (DictConfig, ListConfig)) else cfg._value()
    if isinstance(cfg, DictConfig) and not cfg._is_missing() and not cfg._is_none():
        for k in cfg.keys():
            yield from _nodes(cfg._get_node(k), f"{path}.{k}")
    elif isinstance(cfg, ListConfig) and not cfg._is_missing() and not cfg._is_none():
        for i in range(len(cfg)):
            yield from _nodes(cfg._get_node(i), f"{path}[{i}]")


def _same(a, b) -> bool:
    """The same configuration: YAML (unresolved), and every node's metadata (structured type,
    ref type, flags, optional) and raw value.  (Not pickle bytes: the order in which flags
    were set differs between compositions.)"""
    na, nb = list(_nodes(a)), list(_nodes(b))
    diff = next(((x, y) for x, y in zip(na, nb) if x != y), None)
    assert diff is None and len(na) == len(nb), diff
    return OmegaConf.to_yaml(a) == OmegaConf.to_yaml(b)


def test_cached_composition_is_hydras_with_another_run_dir(cache):
    ov = ["+exp=drying", "exp.n_plates=12"]
    first = pc.compose_with_hydra([*ov, "hydra.run.dir=/tmp/run-a"], "run", cache=True)  # composed, stored
    assert len(list(cache.glob("*.pkl"))) == 1
    hit = pc.compose_with_hydra([*ov, "hydra.run.dir=/tmp/run-b"], "run", cache=True)  # read back
    assert len(list(cache.glob("*.pkl"))) == 1
    fresh = pc.compose_with_hydra([*ov, "hydra.run.dir=/tmp/run-b"], "run")
    assert OmegaConf.get_cache(hit) == {}  # no resolved ${now:...} of the run that stored it
    OmegaConf.clear_cache(fresh)  # (Hydra's composition resolved ${now:...} once, at its time)
    assert _same(hit, fresh)  # flags, structured types, recorded overrides, unresolved ${...}
    assert first.hydra.run.dir == "/tmp/run-a" and hit.hydra.run.dir == "/tmp/run-b"
    assert OmegaConf.get_type(hit.exp).__name__ == "DryingExp"
    hit.exp.n_plates = 3  # a fresh object: the next hit is not changed by it
    again = pc.compose_with_hydra([*ov, "hydra.run.dir=/tmp/run-b"], "run", cache=True)
    assert again.exp.n_plates == 12
    # no run directory override: the default ${now:...} pattern, kept unresolved
    plain = pc.compose_with_hydra(ov, "run", cache=True)
    OmegaConf.clear_cache(plain)
    assert _same(pc.compose_with_hydra(ov, "run", cache=True), plain)
    assert "${now:" in OmegaConf.to_container(plain.hydra.run, resolve=False)["dir"]


def test_a_changed_configuration_file_is_another_key(cache, tmp_path, monkeypatch):
    conf = tmp_path / "conf"
    shutil.copytree(pc.CONF_DIR, conf)
    monkeypatch.setattr(pc, "CONF_DIR", conf)
    ov = ["+exp=drying"]
    assert pc.compose_with_hydra(ov, "run", cache=True).exp.n_plates == 100
    y = conf / "exp" / "drying.yaml"
    y.write_text(y.read_text().replace("n_plates: 100", "n_plates: 40"))
    assert pc.compose_with_hydra(ov, "run", cache=True).exp.n_plates == 40
    assert len(list(cache.glob("*.pkl"))) == 2


def test_key_follows_sources_and_inputs(cache, tmp_path, monkeypatch):
    import elastocap

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "schema.py").write_text("DEFAULT = 1\n")
    monkeypatch.setattr(elastocap, "__file__", str(pkg / "__init__.py"))
    k = cc.key(["+exp=drying"], "run", True, pc.CONF_DIR)
    assert k == cc.key(["+exp=drying"], "run", True, pc.CONF_DIR)
    (pkg / "schema.py").write_text("DEFAULT = 2\n")  # a default in a package source
    k2 = cc.key(["+exp=drying"], "run", True, pc.CONF_DIR)
    assert k2 != k
    assert cc.key(["+exp=drying", "seed=1"], "run", True, pc.CONF_DIR) != k2
    assert cc.key(["+exp=drying"], "pipeline", True, pc.CONF_DIR) != k2
    monkeypatch.chdir(tmp_path)  # hydra.runtime.cwd
    assert cc.key(["+exp=drying"], "run", True, pc.CONF_DIR) != k2


def test_not_cached_where_files_outside_the_key_count(cache, tmp_path, monkeypatch):
    assert cc.key(["+exp=drying", f"hydra.searchpath=[file://{tmp_path}]"], "run", True, pc.CONF_DIR) is None
    monkeypatch.setenv("ELASTOCAP_SCENE_PATH", str(tmp_path))
    assert cc.key(["+exp=drying"], "run", True, pc.CONF_DIR) is None
    monkeypatch.delenv("ELASTOCAP_SCENE_PATH")
    monkeypatch.setenv("ELASTOCAP_COMPOSE_CACHE", "0")
    assert cc.cache_dir() is None
    cc.store("0" * 64, OmegaConf.create({"a": 1}))
    assert cc.load("0" * 64) is None and not cache.exists()


def test_errors_are_not_cached_and_bad_entries_are_ignored(cache):
    from pipeline.errors import ConfigError

    with pytest.raises(ConfigError):
        pc.compose_with_hydra(["+exp=drying", "exp.no_such_key=1"], "run", cache=True)
    assert not list(cache.glob("*.pkl")) if cache.exists() else True
    k = cc.key(["+exp=drying"], "run", True, pc.CONF_DIR)
    cache.mkdir(parents=True, exist_ok=True)
    (cache / f"{k}.pkl").write_bytes(b"not a pickle")
    cfg = pc.compose_with_hydra(["+exp=drying"], "run", cache=True)
    assert cfg.exp.n_plates == 100
    assert cc.load(k) is not None  # rewritten


def test_run_dir_placeholder_round_trip():
    generic, path = cc.generic_run_dir(["+exp=drying", "hydra.run.dir=out/r1"])
    assert path == "out/r1" and generic[1] == f"hydra.run.dir={cc.RUN_DIR_PLACEHOLDER}"
    quoted, none = cc.generic_run_dir(["hydra.run.dir='a b'"])
    assert none is None and quoted == ["hydra.run.dir='a b'"]  # not a plain path: keyed as given
    assert Path(cc.RUN_DIR_PLACEHOLDER).is_absolute()
