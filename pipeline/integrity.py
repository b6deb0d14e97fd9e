"""Integrity of what goes into a run and of what comes out of it.

Two parts:

* :func:`preflight_run` checks a ``python -m pipeline run`` command line *before* Hydra
  creates any directory: every configuration of a ``-m`` sweep (an empty sweep is an
  error), the ``hydra.*`` overrides, ``--package``, and that the run (or sweep) directory
  can be written.  Bad input raises :class:`~pipeline.errors.ConfigError` (exit status 2)
  and leaves nothing on disk.
* :func:`verify` checks an archive: every variable of every group is read in full (so HDF5
  checks each chunk's fletcher32 checksum), the SHA-256 content hash of all groups
  (:func:`tree_content_hash`) and the hash of all attributes are recomputed and compared
  with the stored ones (an elastocap archive lacking either is CORRUPT), and with
  ``rerun=True`` the embedded configuration is run again and the data compared.
  ``python -m pipeline verify`` (:mod:`pipeline.commands.verify`) is its command line;
  :func:`archive_is_intact` is the same check without the rerun as ``(ok, reason)``, for
  code that reuses archives (sweeps).
"""

from __future__ import annotations

import itertools
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Optional

from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from omegaconf import DictConfig

# ----------------------------------------------------------------------------------------
# preflight of `run`
# ----------------------------------------------------------------------------------------

#: Hydra flags that the pipeline does not support: it composes and validates conf/config.yaml
#: before Hydra runs, so another primary config or config directory would bypass the checks.
UNSUPPORTED_FLAGS = ("config_name", "config_path", "config_dir", "experimental_rerun")


#: ``--info`` topics of Hydra 1.3's command line
HYDRA_INFO_CHOICES = ("all", "config", "defaults", "defaults-tree", "plugins", "searchpath")


def hydra_args_parser():
    """An argparse parser for the command-line flags of an application made with ``hydra.main``
    (Hydra 1.3's documented flags: ``--help``, ``--hydra-help``, ``--version``, ``--cfg``,
    ``--resolve``, ``--package``, ``--run``, ``--multirun``, ``--shell-completion``,
    ``--config-path``, ``--config-name``, ``--config-dir``, ``--experimental-rerun``,
    ``--info``; the same names, short forms, choices and defaults).  Written here because
    Hydra keeps its own parser in a private module; tests/pipeline/test_cli_startup.py
    checks that the two accept the same flags, so an upgrade that adds one fails there."""
    import argparse

    import hydra

    p = argparse.ArgumentParser(add_help=False, description="Hydra")
    p.add_argument("--help", "-h", action="store_true")
    p.add_argument("--hydra-help", action="store_true")
    p.add_argument("--version", action="version", version=f"Hydra {hydra.__version__}")
    p.add_argument("overrides", nargs="*")
    p.add_argument("--cfg", "-c", choices=["job", "hydra", "all"])
    p.add_argument("--resolve", action="store_true")
    p.add_argument("--package", "-p")
    p.add_argument("--run", "-r", action="store_true")
    p.add_argument("--multirun", "-m", action="store_true")
    p.add_argument("--shell-completion", "-sc", action="store_true")
    p.add_argument("--config-path", "-cp")
    p.add_argument("--config-name", "-cn")
    p.add_argument("--config-dir", "-cd")
    p.add_argument("--experimental-rerun")
    p.add_argument("--info", "-i", const="all", nargs="?", action="store", choices=list(HYDRA_INFO_CHOICES))
    return p


def parse_hydra_flags(argv: list[str]):
    """Parse ``argv`` with Hydra's own argument parser; ConfigError (one line) instead of its usage dump."""
    parser = hydra_args_parser()

    def error(message):
        raise ConfigError(f"{message}; see python -m pipeline run --help")

    parser.error = error  # argparse reports every parse error through self.error
    args = parser.parse_args(argv)
    for name in UNSUPPORTED_FLAGS:
        if getattr(args, name, None) is not None:
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag}: not supported by the pipeline, which composes and validates "
                              "conf/config.yaml before Hydra runs; put your own options into "
                              "conf/GROUP/NAME.yaml and select them with GROUP=NAME")
    return args


def expand_sweep(overrides: list[str]) -> list[list[str]]:
    """The override lists of the jobs of a Hydra ``-m`` sweep (as Hydra's basic sweeper makes them).

    Raises
    ------
    ConfigError
        For a malformed override, a sweep with no values, or a sweep kind the basic
        sweeper does not run (``interval(...)``).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ValueType

    from pipeline.compose import CONF_DIR, hydra_error_message

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except Exception as err:  # OverrideParseException and friends
        raise ConfigError(hydra_error_message(err)) from None
    lists: list[list[str]] = []
    for o in parsed:
        if not o.is_sweep_override():
            lists.append([o.input_line])
            continue
        key = o.get_key_element()
        if o.value_type == ValueType.GLOB_CHOICE_SWEEP:
            group = key.lstrip("+~")
            names = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
            values = o.value().filter(names)
        elif o.is_discrete_sweep():
            values = list(o.sweep_string_iterator())
        else:
            raise ConfigError(f"{key.lstrip('+~')}: {o.value_type.name.lower()} sweeps need a "
                              f"sweeper plugin; give the values as a list: {key}=v1,v2,...")
        if not values:
            raise ConfigError(f"{key.lstrip('+~')}: empty sweep ({o.input_line!r} gives no values); "
                              "give at least one value, e.g. key=v1,v2 or key=range(1,4)")
        lists.append([f"{key}={v}" for v in values])
    return [list(combo) for combo in itertools.product(*lists)]


def _check_hydra_overrides(overrides: list[str]):
    """Compose with the ``hydra.*`` overrides; return the (unresolved) hydra config node."""
    from pipeline.compose import compose_with_hydra

    return compose_with_hydra(overrides).hydra


def _dir_pattern(hydra_node, key: str) -> str:
    """``hydra.run.dir`` / ``hydra.sweep.dir`` unresolved (Hydra's own default if the config has none)."""
    from omegaconf import OmegaConf

    group, name = key.split(".")
    try:
        return str(OmegaConf.to_container(hydra_node, resolve=False)[group][name])
    except (KeyError, TypeError):
        return "multirun/${now:%Y-%m-%d}" if group == "sweep" else "outputs/${now:%Y-%m-%d}"


def check_writable(pattern: str, key: str = "hydra.run.dir") -> Path:
    """ConfigError unless the directory ``pattern`` (may hold ``${...}``) can be created and written.

    The nearest existing ancestor of the fixed part of the path is probed by creating and
    removing a temporary directory in it, so nothing is left behind.  Returns that ancestor
    (the exact directory when it exists already).
    """
    fixed = pattern.split("${", 1)[0]
    if "${" in pattern and not fixed.endswith("/"):
        fixed = os.path.dirname(fixed)  # "/data/run_${now:...}" -> "/data"
    target = Path(os.path.abspath(fixed or "."))
    probe = target
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{key}: cannot create the output directory {pattern!r}: {probe} is a file, "
                          f"not a directory; choose another with {key}=PATH")
    try:
        tempfile.TemporaryDirectory(dir=probe, prefix=".elastocap-write-test-").cleanup()
    except OSError as err:
        raise ConfigError(f"{key}: the output directory {pattern!r} is not writable ({probe}: "
                          f"{err.strerror or err}); choose a writable one with {key}=PATH") from None
    return probe


#: what Hydra itself writes into a new run directory before the job starts
_HYDRA_FILES = {"config.yaml", "hydra.yaml", "overrides.yaml"}


def remove_new_run_dir(run_dir: Path, existing: Optional[Path]) -> None:
    """Remove a run directory Hydra created for a job that then stopped on bad input.

    Only when ``run_dir`` lies strictly below ``existing`` (the nearest directory that
    existed before the command, from :func:`preflight_run`) and holds nothing but Hydra's
    ``.hydra/`` files and the job's log; empty parents are removed up to ``existing``.
    """
    run_dir = Path(os.path.abspath(run_dir))
    if existing is None or run_dir == existing or existing not in run_dir.parents or not run_dir.is_dir():
        return
    items = list(run_dir.iterdir())
    hydra_dir = run_dir / ".hydra"
    from pipeline.runlock import LOCK_NAME

    if any(not (p == hydra_dir or (p.is_file() and (p.suffix == ".log" or p.name == LOCK_NAME)))
           for p in items):
        return
    if hydra_dir.exists() and any(q.name not in _HYDRA_FILES or q.is_dir() for q in hydra_dir.iterdir()):
        return
    import logging
    import shutil

    for h in list(logging.root.handlers):  # close the job's log file before removing it
        if isinstance(h, logging.FileHandler) and Path(h.baseFilename).parent == run_dir:
            h.close()
            logging.root.removeHandler(h)
    shutil.rmtree(run_dir, ignore_errors=True)
    d = run_dir.parent
    while d != existing and existing in d.parents:
        try:
            d.rmdir()
        except OSError:
            break
        d = d.parent


def _check_package(args, cfg, hydra_overrides: list[str]) -> None:
    """Hydra exits with status 1 for ``--cfg ... --package P`` when P does not exist: check it here."""
    from omegaconf import OmegaConf

    pkg, kind = args.package, args.cfg or "job"
    if pkg in (None, "_global_"):
        return
    if pkg.split(".")[0] == "hydra":
        ok = kind != "job" and (pkg == "hydra" or OmegaConf.select(
            _check_hydra_overrides(hydra_overrides), pkg[len("hydra."):]) is not None)
    else:
        ok = kind != "hydra" and OmegaConf.select(cfg, pkg) is not None
    if not ok:
        keys = ", ".join(["hydra"] if kind == "hydra" else list(cfg.keys()))
        raise ConfigError(f"--package: no package {pkg!r} in the {kind} config; it has: {keys}")


#: Hydra flags of a plain single run: with only these, hydra.main would call Hydra.run
PLAIN_RUN_FLAGS = ("-r", "--run")


@dataclass
class RunCheck:
    """What :func:`preflight_run` found for a ``run`` command line."""

    #: the nearest directory above the run (or sweep) directory that exists now (for
    #: :func:`remove_new_run_dir`); None when Hydra will write nothing
    existing: Optional[Path]
    #: a plain single run's configuration, composed as ``hydra.main`` composes it (hydra node
    #: included, ``hydra.mode`` not yet added), for running it without composing again;
    #: None when ``hydra.main`` must run the command (-m, --cfg, other flags, ...)
    config: Optional[DictConfig] = None
    #: the overrides as Hydra's argument parser returns them
    overrides: list = field(default_factory=list)


def _compose_first_job(job: list[str], job_name: str):
    """:func:`~pipeline.compose.compose_with_hydra` of ``job``; None if it fails.

    On failure the checks go on as if it had not been tried (the job config first, the
    ``hydra.*`` overrides after), so that bad input reports the same error first as before.
    """
    from pipeline.compose import compose_with_hydra

    try:
        return compose_with_hydra(job, job_name, cache=True)  # Speed: a plain run's is cached
    except ConfigError:
        return None


def preflight_run(flags: list[str], overrides: list[str], job_name: str = "pipeline") -> RunCheck:
    """Check a ``run`` command line completely before Hydra runs; ConfigError on bad input.

    Parameters
    ----------
    flags, overrides
        As split by :func:`pipeline.commands.run.split_args`.
    job_name
        The task name ``hydra.main`` gives the job (``hydra.job.name``, the log file's
        name); the configuration kept for a plain run is composed with it.

    Returns
    -------
    RunCheck
        ``existing``: the nearest directory above the run (or sweep) directory that exists
        now (for :func:`remove_new_run_dir`; None when Hydra will write nothing), and for a
        plain single run its composed configuration.
    """
    from omegaconf import OmegaConf

    from pipeline.compose import CONF_DIR, compose, job_config
    from pipeline.runner import prepare

    for i, f in enumerate(flags):  # run.py passes flags before overrides: a missing value must not eat one
        if f in ("--cfg", "-c", "--package", "-p") and (i + 1 >= len(flags) or flags[i + 1].startswith("-")):
            example = "job, hydra or all" if f in ("--cfg", "-c") else "a config key such as material"
            raise ConfigError(f"argument {f}: expected one argument ({example}); see python -m pipeline run --help")
    args = parse_hydra_flags([*flags, *overrides])
    if args.help or args.hydra_help or args.shell_completion:
        return RunCheck(None)  # Hydra prints help and exits
    multirun = bool(args.multirun)
    overrides = list(args.overrides)
    jobs = expand_sweep(overrides) if multirun else [list(overrides)]
    hydra_overrides = [o for o in jobs[0] if o.lstrip("+~").startswith("hydra.")]
    plain = not multirun and all(f in PLAIN_RUN_FLAGS for f in flags)
    # Speed: the output directory check needs the hydra node, and a plain run needs the whole
    # configuration; one composition of the first job with its hydra.* overrides gives both
    # and its job config (job_config equals compose of the job).  Not with hydra.searchpath,
    # which could make a job config compose that compose() (no hydra.* keys) rejects.
    want_full = (plain or (bool(hydra_overrides) and not (args.cfg or args.info))) and not any(
        o.lstrip("+~").startswith("hydra.searchpath") for o in hydra_overrides)
    full = None
    cfg = None
    with tempfile.TemporaryDirectory() as tmp:
        for i, job in enumerate(jobs):
            try:
                if i == 0 and want_full:
                    full = _compose_first_job(job, job_name)
                cfg = job_config(full) if i == 0 and full is not None else compose(job)
                prepare(cfg, Path(tmp))
            except ConfigError as err:
                if len(jobs) == 1:
                    raise
                changed = [o for o in job if o not in overrides]
                raise ConfigError(f"{err} (sweep job {i} of {len(jobs)}: {' '.join(changed)})") from None
            except Exception as err:
                from elastocap.errors import ElastocapError

                if isinstance(err, ElastocapError):  # the physics rejects these inputs
                    raise ConfigError(f"{type(err).__name__}: {err}") from None
                raise
    if cfg is not None and args.cfg:
        _check_package(args, cfg, hydra_overrides)
    if args.cfg or args.info:
        return RunCheck(None)  # Hydra only prints; nothing will be written
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    if full is not None:
        node = full.hydra
    elif hydra_overrides:
        node = _check_hydra_overrides(hydra_overrides)
    else:
        node = OmegaConf.load(CONF_DIR / "config.yaml").hydra
    existing = check_writable(_dir_pattern(node, key[len("hydra."):]), key)
    from hydra.types import RunMode

    # Speed: a plain run keeps its composition for the job; hydra.main runs everything else
    # (also hydra.mode=MULTIRUN given without -m, with which hydra.main sweeps)
    keep = plain and full is not None and full.hydra.mode in (None, RunMode.RUN)
    return RunCheck(existing, config=full if keep else None, overrides=overrides)


# ----------------------------------------------------------------------------------------
# verification of archives
# ----------------------------------------------------------------------------------------

OK, CORRUPT, UNREADABLE = 0, 1, 2
STATUS_WORD = {OK: "OK", CORRUPT: "CORRUPT", UNREADABLE: "UNREADABLE"}


@dataclass
class Verdict:
    """Result of :func:`verify` for one archive."""

    path: Path
    status: int = OK  #: 0 ok, 1 corrupt or rerun mismatch, 2 unreadable / cannot check
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    word: str = ""  #: overrides STATUS_WORD (e.g. "MISMATCH")

    def fail(self, status: int, msg: str, word: str = "") -> "Verdict":
        if status > self.status or (status == self.status and not self.word):
            self.word = word or self.word
        self.status = max(self.status, status)
        self.problems.append(msg)
        return self

    def line(self) -> str:
        word = self.word or STATUS_WORD[self.status]
        text = "; ".join(self.problems) if self.problems else "; ".join(self.notes)
        return f"{word} {self.path}: {text}"


#: global attribute holding the SHA-256 of all other attributes (see :func:`stamp_attributes_hash`)
ATTRS_HASH = "attributes_hash"


def _canonical_attr(value) -> bytes:
    import numpy as np

    if isinstance(value, str):
        return b"s:" + value.encode("utf-8", "surrogatepass")
    a = np.asarray(value)
    return f"{a.dtype.str}:{a.shape}:".encode() + repr(a.tolist()).encode()


def attributes_hash(nc) -> str:
    """SHA-256 over every attribute (global, of each variable and group) of an open netCDF4 dataset.

    The data are covered by the HDF5 checksums and the content hash; this covers the
    provenance (configuration, overrides, units, ...), which HDF5 does not checksum.
    """
    import hashlib

    h = hashlib.sha256()

    def add(prefix: str, obj) -> None:
        for k in sorted(obj.ncattrs()):
            if not (prefix == "/" and k == ATTRS_HASH):
                h.update(f"{prefix}{k}\0".encode())
                h.update(_canonical_attr(obj.getncattr(k)) + b"\0")

    stack = [("/", nc)]
    while stack:
        prefix, g = stack.pop(0)
        add(prefix, g)
        for name in sorted(g.variables):
            add(f"{prefix}{name}.", g.variables[name])
        stack += [(f"{prefix}{name}/", g.groups[name]) for name in sorted(g.groups)]
    return h.hexdigest()


def stamp_attributes_hash(path: str | os.PathLike) -> str:
    """Store :func:`attributes_hash` in the file (``attributes_hash`` global attribute); return it.

    Meant for :func:`pipeline.archive.write_archive`, on the temporary file before its fsync
    and rename, so that ``verify`` detects edited or corrupted provenance too.
    """
    import netCDF4

    with netCDF4.Dataset(path, "r+") as nc:
        digest = attributes_hash(nc)
        nc.setncattr(ATTRS_HASH, digest)
    return digest


def _hdf5_end_of_file(path: Path) -> Optional[int]:
    """The end-of-file address an HDF5 superblock records (None: not an HDF5 file at offset 0)."""
    import struct

    with open(path, "rb") as fh:
        head = fh.read(48)
    if len(head) < 9 or head[:8] != b"\x89HDF\r\n\x1a\n":
        return None
    offset = {0: 40, 1: 44, 2: 28, 3: 28}.get(head[8])  # superblock format, HDF5 spec section II.A
    if offset is None or len(head) < offset + 8:
        return 0  # damaged superblock: treat as full length, i.e. corrupt
    return struct.unpack("<Q", head[offset:offset + 8])[0]


def _open_failure(path: Path, err: Exception, v: Verdict) -> None:
    """Classify a file netCDF4 cannot open: not HDF5 / truncated (2) or damaged (1)."""
    size, eof = path.stat().st_size, _hdf5_end_of_file(path)
    why = f"{type(err).__name__}: {err}"
    if eof is None:
        v.fail(UNREADABLE, f"not a readable NetCDF4/HDF5 file ({why}); not an archive")
    elif size < eof:
        v.fail(UNREADABLE, f"not a readable NetCDF4/HDF5 file: truncated, {size} of its {eof} bytes ({why})")
    else:
        v.fail(CORRUPT, f"the HDF5 structure is damaged: the file has its full length but cannot be "
                        f"opened ({why})")


def _groups(nc) -> list[tuple[str, object]]:
    """``(path, group)`` of the root and every subgroup of an open netCDF4 dataset, sorted by path."""
    out, stack = [], [("/", nc)]
    while stack:
        prefix, g = stack.pop()
        out.append((prefix, g))
        stack += [(f"{prefix}{name}/", g.groups[name]) for name in g.groups]
    return sorted(out, key=lambda pg: pg[0])


def _name_bad_variables(groups, v: Verdict) -> None:
    """Read every variable raw (HDF5 verifies the fletcher32 checksums); name those that fail."""
    for prefix, g in groups:
        for name, var in g.variables.items():
            try:
                var.set_auto_maskandscale(False)
                var[...]
            except Exception as err:
                where = name if prefix == "/" else f"{prefix}{name}"
                v.fail(CORRUPT, f"variable {where!r} fails its HDF5 checksum or cannot be decoded "
                                f"({type(err).__name__}: {err})")


def tree_content_hash(datasets: dict) -> str:
    """The content hash of an archive's groups: ``{"/": root, "/sub/": dataset, ...}``.

    With the root group alone it is :func:`pipeline.archive.content_hash` of the root (what
    ``write_archive`` stores as ``content_hash``); each subgroup enters with its path, so data
    in any group, however deep, are covered (a group added to a written archive changes
    the hash).
    """
    from pipeline.archive import content_hash

    root = content_hash(datasets["/"])
    subs = sorted(k for k in datasets if k != "/")
    if not subs:
        return root
    import hashlib

    h = hashlib.sha256(b"elastocap-groups\0" + root.encode())
    for k in subs:
        h.update(f"\0{k}\0{content_hash(datasets[k])}".encode())
    return h.hexdigest()


def _is_elastocap_file(attrs: dict) -> bool:
    """A file written by elastocap's ``write_archive`` (even with its provenance removed)."""
    return ("scene" in attrs or str(attrs.get("institution", "")) == "elastocap"
            or str(attrs.get("source", "")).startswith("elastocap") or ATTRS_HASH in attrs
            or "content_hash" in attrs)


def _check(path: Path, v: Verdict):
    """The integrity checks of an archive (no rerun): fill ``v``; return (ds, prov) or (None, None).

    One pass over the file: every variable of every group is read in full through one
    netCDF4 handle (so HDF5 verifies each chunk's fletcher32 checksum) while xarray decodes
    it for the content hash; the attributes hash covers all attributes.  Only when reading
    fails is each variable read again, to name the one that fails.
    """
    import netCDF4
    import xarray as xr

    from pipeline.archive import Provenance

    if not path.exists():
        v.fail(UNREADABLE, "no such file")
        return None, None
    if not path.is_file():
        v.fail(UNREADABLE, "not a file")
        return None, None
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as err:
        v.fail(UNREADABLE, f"cannot be read ({err.strerror or err})")
        return None, None
    try:
        nc = netCDF4.Dataset(path, "r")
    except Exception as err:  # OSError for non-HDF5, truncated, damaged files
        _open_failure(path, err, v)
        return None, None
    # Like open_archive, but through a handle we close even when decoding fails: a handle left
    # in xarray's file cache would make HDF5 reuse stale metadata if the file is replaced.
    try:
        groups = _groups(nc)
        datasets, n = {}, 0
        try:
            for prefix, g in groups:
                datasets[prefix] = xr.open_dataset(xr.backends.NetCDF4DataStore(g)).load()
                n += len(datasets[prefix].variables)
            missing = sum(len(g.variables) for _, g in groups) - n
        except Exception as err:
            _name_bad_variables(groups, v)
            if not v.status:
                v.fail(CORRUPT, f"the data cannot be decoded ({type(err).__name__}: {err})")
            return None, None
        if missing:  # variables xarray did not expose: read them raw, so the checksums are checked
            _name_bad_variables(groups, v)
            if v.status:
                return None, None
        try:
            attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
            stored_attrs_hash = attrs.get(ATTRS_HASH)
            actual_attrs_hash = attributes_hash(nc)
        except Exception as err:  # e.g. a flipped byte made an attribute invalid UTF-8
            v.fail(CORRUPT, f"the attributes (provenance) cannot be decoded ({type(err).__name__}: {err})")
            return None, None
    finally:
        nc.close()
    ds = datasets["/"]
    if not _is_elastocap_file(attrs):
        v.fail(UNREADABLE, "a NetCDF file, but not an elastocap archive (no provenance)")
        return None, None
    # Reliability: an archive written by elastocap always carries both hashes; one without
    # them was edited (a downgrade: delete the hash, then edit what it covered), so it is not OK.
    if stored_attrs_hash is None:
        v.fail(CORRUPT, f"no {ATTRS_HASH} attribute: the hash of the provenance was removed, so edits "
                        "to the configuration, seed or units cannot be ruled out")
    elif stored_attrs_hash != actual_attrs_hash:
        v.fail(CORRUPT, f"attributes hash mismatch: the provenance or metadata were changed after "
                        f"writing (stored {str(stored_attrs_hash)[:16]}..., now {actual_attrs_hash[:16]}...)")
    if not attrs.get("content_hash"):
        v.fail(CORRUPT, "no content_hash attribute: the provenance was removed or edited")
    if "scene" not in attrs:
        v.fail(CORRUPT, "no scene attribute: the provenance was removed or edited")
    if v.status:
        return None, None
    try:
        prov = Provenance.from_attrs(ds.attrs)
    except Exception as err:
        v.fail(CORRUPT, f"the provenance cannot be parsed ({type(err).__name__}: {err})")
        return None, None
    stored = prov.content_hash
    actual = tree_content_hash(datasets)
    if actual != stored:
        extra = [k for k in datasets if k != "/"]
        more = (f"; the file has group(s) {', '.join(extra)} besides the root" if extra else "")
        v.fail(CORRUPT, f"content hash mismatch: the data were changed after writing "
                        f"(stored {stored[:16]}..., data now {actual[:16]}...){more}")
        return None, None
    if v.status:
        return None, None
    status = f", status={prov.status}" + (f" ({prov.failure_reason})" if prov.failure_reason else "")
    groups_txt = f" in {len(datasets)} groups" if len(datasets) > 1 else ""
    v.notes.insert(0, f"{n} variables read{groups_txt}, checksums, content hash {stored[:16]}... and "
                      f"attributes hash match{status}")
    return ds, prov


def archive_is_intact(path: str | os.PathLike) -> tuple[bool, str]:
    """Cheap integrity check of an archive, for reusing it (sweeps, reports): ``(ok, reason)``.

    ``ok`` is True only when the file opens, every variable of every group passes its HDF5
    fletcher32 checksum, the content hash over all groups and the attributes hash both
    match, and the provenance parses: the checks of ``python -m pipeline verify`` without
    ``--rerun`` (one read of the file; no scene is run).  It says nothing about the run's
    ``status`` (a failed run's archive is intact too): check ``status`` separately.

    ``reason`` is one line: what failed (e.g. ``"variable 'theta' fails its HDF5 checksum
    ..."``, ``"content hash mismatch: ..."``, ``"no such file"``), or for an intact archive
    what was checked.  Never raises for a bad file.
    """
    v = Verdict(Path(path))
    try:
        _check(Path(path), v)
    except Exception as err:  # pragma: no cover - defensive: a bad file is a reason, not a crash
        v.fail(UNREADABLE, f"cannot be checked ({type(err).__name__}: {err})")
    text = "; ".join(v.problems) if v.problems else "; ".join(v.notes)
    return v.status == OK, text


def verify(path: str | os.PathLike, rerun: bool = False, rtol: float = 0.0, atol: float = 0.0) -> Verdict:
    """Check the integrity of one archive.

    Parameters
    ----------
    path : path-like
        The archive.
    rerun : bool
        Also run the embedded configuration again (in a temporary directory) and compare
        the data.
    rtol, atol : float
        Tolerances of the rerun comparison; with both 0 (default) the data must be
        identical (same content hash), which a deterministic scene run on the same code
        gives.

    Returns
    -------
    Verdict
        ``status`` 0 (intact), 1 (corrupt: checksum failure, content-hash mismatch, a
        missing hash in an archive written by elastocap, or rerun mismatch), 2 (unreadable,
        not an archive, or the rerun is impossible).
    """
    path = Path(path)
    v = Verdict(path)
    ds, prov = _check(path, v)
    if ds is not None and rerun:
        _rerun(ds, prov, v, rtol, atol)
    return v


def _rerun(ds, prov, v: Verdict, rtol: float, atol: float) -> None:
    """Run the archive's embedded configuration again and compare the data."""
    import numpy as np

    from pipeline.archive import content_hash, open_archive
    from pipeline.errors import PipelineError, SolverFailure

    with tempfile.TemporaryDirectory(prefix="elastocap-verify-") as tmp:
        try:
            if prov.scene.startswith("stage:"):
                new_path = _rerun_stage(prov, Path(tmp))
            else:
                new_path = _rerun_scene(prov, Path(tmp))
        except SolverFailure:
            new_path = Path(tmp) / "rerun.nc"  # the failed run still wrote its archive
        except PipelineError as err:
            v.fail(UNREADABLE, f"cannot rerun: {err}")
            return
        try:
            new, new_prov = open_archive(new_path)
        except PipelineError as err:
            v.fail(UNREADABLE, f"cannot rerun: the rerun wrote no readable archive ({err})")
            return
    h_new = content_hash(new)
    if h_new == prov.content_hash:
        v.notes.append("rerun reproduces the data exactly")
        return
    diffs = []
    names = sorted(set(map(str, ds.variables)) | set(map(str, new.variables)))
    for name in names:
        if name not in ds.variables or name not in new.variables:
            diffs.append(f"{name} only in {'the rerun' if name in new.variables else 'the archive'}")
            continue
        a, b = np.asarray(ds[name].values), np.asarray(new[name].values)
        if a.shape != b.shape:
            diffs.append(f"{name} shape {a.shape} vs {b.shape} in the rerun")
        elif a.dtype.kind in "fc" or b.dtype.kind in "fc":
            if not np.allclose(a, b, rtol=rtol, atol=atol, equal_nan=True):
                with np.errstate(invalid="ignore"):
                    d = np.nanmax(np.abs(a.astype(float) - b.astype(float))) if a.size else 0.0
                diffs.append(f"{name} max |difference| {d:.3g}")
        elif not np.array_equal(a, b):
            diffs.append(f"{name} differs")
    if diffs:
        v.fail(CORRUPT, "rerun mismatch: " + ", ".join(diffs[:8]) + (" ..." if len(diffs) > 8 else "")
               + (f" (archive status={prov.status}, rerun status={new_prov.status})"
                  if prov.status != new_prov.status else ""), word="MISMATCH")
    else:
        v.notes.append(f"rerun matches within rtol={rtol:g}, atol={atol:g} (not bit-identical)")


def _rerun_scene(prov, tmp: Path) -> Path:
    from omegaconf import OmegaConf

    from pipeline.config import Config
    from pipeline.runner import execute, prepare

    config = dict(prov.config or {})
    if not config:
        raise ConfigError("the archive has no embedded configuration")
    config.update(resume=False, figures=False, checkpoint_interval=0, out_name="rerun.nc")
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(Config), config)
    except Exception as err:
        raise ConfigError(f"the embedded configuration no longer fits the schema ({err})") from None
    prep = prepare(cfg, tmp)
    return execute(prep, list(prov.overrides or []))


def _rerun_stage(prov, tmp: Path) -> Path:
    from pipeline.archive import open_archive
    from pipeline.stages import run_stage

    name = str((prov.config or {}).get("stage", ""))
    params = dict((prov.config or {}).get("params") or {})
    paths = []
    for p, h in (prov.inputs or {}).items():
        _, in_prov = open_archive(p)
        if h and in_prov.content_hash != h:
            raise ConfigError(f"input archive {p} changed since the stage ran "
                              f"(content hash {in_prov.content_hash[:16]}..., recorded {h[:16]}...)")
        paths.append(Path(p))
    return run_stage(name, paths, tmp / "rerun.nc", figures=False, **params)
