"""Sweeps: many runs of a scene on dask.distributed, one archive each, and a sweep index.

``python -m pipeline sweep +exp=NAME key=v1,v2 key2=range(0,4) group=glob(*)`` expands the
overrides with Hydra's override grammar (:func:`expand`: choice, range and glob sweeps) into
the cartesian product of runs.  Each run composes its configuration, computes its config hash
(:func:`pipeline.hashing.config_hash`), and either reuses a complete archive with that hash
anywhere under the sweep root (status ``skipped``; ``--force`` reruns) or runs the scene with
:func:`pipeline.runner.prepare` / :func:`pipeline.runner.execute` into its own run directory
``ROOT/<exp>/<sweep-id>/<config-hash>/``.  A run that fails is recorded with its error and
does not stop the others.  The runs execute on a :class:`distributed.LocalCluster` sized to the
machine (processes with one thread each), or on an existing cluster (``dask.address=``).

The sweep index ``ROOT/<exp>/<sweep-id>/index.nc`` is an archive (written with
:func:`pipeline.archive.write_archive`) with one row per run: its overrides, the swept values,
config hash, status, wall times, archive path (relative to the index) and error message.
:func:`read_index` reads it back; ``python -m pipeline stage NAME --sweep INDEX`` runs a stage
on its archives.

The second half of the module is the machinery stages use to read many archives lazily:
:func:`config_value`, :func:`axis_value` (a config key, a scalar variable, or a derived group)
and :func:`scalar_values` (one number per archive, reduced with dask without loading whole
archives).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Optional, Sequence

import numpy as np

from pipeline.errors import ArchiveError, ConfigError, PipelineError, SolverFailure
from pipeline.hashing import archive_config_hash, config_hash, short

log = logging.getLogger("pipeline")

DEFAULT_ROOT = Path("runs/sweeps")
INDEX_NAME = "index.nc"
#: statuses of a run in a sweep index; ``complete`` and ``skipped`` have a complete archive
STATUSES = ("complete", "skipped", "failed", "error", "cancelled")
OK_STATUSES = ("complete", "skipped")
#: command-line arguments of the sweep itself (not part of any run's configuration)
SWEEP_ARGS = ("dask.address", "dask.n_workers")

#: Hydra's compose API keeps global state: one composition at a time per process
_COMPOSE_LOCK = threading.Lock()


# ----------------------------------------------------------------------------------------
# Expanding the overrides
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Expansion:
    """The runs of a sweep, before anything is composed."""

    exp: str  #: scene (the +exp choice; several joined by "+")
    axes: dict  #: swept key -> list of values (strings, as passed to Hydra)
    runs: list  #: list of (overrides list, {swept key: value})
    fixed: list  #: overrides common to all runs

    @property
    def swept_keys(self) -> list[str]:
        return list(self.axes)


def _config_loader():
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra._internal.utils import create_config_search_path

    from pipeline.compose import CONF_DIR
    from pipeline.config import register_configs

    register_configs()
    return ConfigLoaderImpl(config_search_path=create_config_search_path(str(CONF_DIR)))


def _readable(parser, key: str, value: str) -> str:
    """``1\\ MPa`` -> ``1 MPa`` when Hydra parses both to the same value."""
    plain = value.replace("\\ ", " ")
    if plain == value:
        return value
    try:
        if parser.parse_override(f"{key}={plain}").value() == parser.parse_override(f"{key}={value}").value():
            return plain
    except Exception:  # noqa: BLE001 - keep Hydra's escaped form if the plain one does not parse
        pass
    return value


def _clean_float(text: str) -> str:
    """``0.6000000000000001`` -> ``0.6``: float ``range()`` steps accumulate rounding errors.

    Hydra's ``range(0.4,1.0,0.05)`` yields ``start + i*step`` in binary floating point; the
    values meant are the decimal ones (12 significant digits), which also keeps the config
    hash equal to that of ``key=0.6`` given by hand.
    """
    try:
        v = float(text)
    except ValueError:
        return text
    if "." not in text and "e" not in text.lower():
        return text  # an integer range
    return repr(float(f"{v:.12g}"))


def _clean_range(rng: Any, values: list[str]) -> list[str]:
    """Decimal values of a float ``range()``, with the stop excluded as for Python's ``range``.

    (``range(0.3,0.45,0.05)`` is 0.3, 0.35, 0.4: Hydra's binary ``0.3 + 3*0.05 < 0.45`` would
    add 0.45.)
    """
    out = [_clean_float(v) for v in values]
    stop, step = getattr(rng, "stop", None), getattr(rng, "step", None)
    if isinstance(stop, float) or isinstance(step, float):
        keep = []
        for v in out:
            try:
                x = float(v)
            except ValueError:
                keep.append(v)
                continue
            if (step > 0 and x < stop) or (step < 0 and x > stop):
                keep.append(v)
        out = keep
    return out


def expand(overrides: Sequence[str]) -> Expansion:
    """Expand Hydra sweep overrides into the cartesian product of runs.

    Parameters
    ----------
    overrides : list of str
        Hydra overrides; ``key=a,b,c``, ``key=choice(a,b)``, ``key=range(start,stop[,step])``
        and ``group=glob(pattern)`` are sweeps, everything else is common to all runs.
        ``figures=false`` is added unless ``figures`` is given.  Float ``range()`` values are
        rounded to 12 significant digits (:func:`_clean_float`).

    Returns
    -------
    Expansion

    Raises
    ------
    ConfigError
        Malformed overrides, interval sweeps (which need an optimiser, not a grid), empty
        sweeps, or no ``+exp=NAME``.
    """
    import itertools

    from hydra.core.override_parser.overrides_parser import OverridesParser

    from pipeline.compose import hydra_error_message

    overrides = [o for o in overrides if o.split("=", 1)[0] not in SWEEP_ARGS]
    parser = OverridesParser.create(config_loader=_config_loader())
    try:
        parsed = parser.parse_overrides(list(overrides))
    except Exception as err:  # noqa: BLE001 - Hydra's parse errors are several types
        raise ConfigError(hydra_error_message(err)) from None
    items: list[tuple[str, Optional[list[str]], str]] = []  # (key, values or None, input line)
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():
                raise ConfigError(f"{key}: {o.input_line!r} is an interval sweep, which needs an optimiser; "
                                  "give a list (a,b,c), range(start,stop,step) or glob(pattern)")
            try:
                values = [_readable(parser, key, v) for v in o.sweep_string_iterator()]
                if o.value_type is not None and o.value_type.name == "RANGE_SWEEP":
                    values = _clean_range(o.value(), values)
            except Exception as err:  # noqa: BLE001
                raise ConfigError(f"{key}: cannot expand {o.input_line!r}: {hydra_error_message(err)}") from None
            if not values:
                raise ConfigError(f"{key}: the sweep {o.input_line!r} expands to no values")
            items.append((key, list(dict.fromkeys(values)), o.input_line))
        else:
            items.append((key, None, o.input_line))
    bare = [k.lstrip("+~") for k, _, _ in items]
    if "figures" not in bare:
        items.insert(0, ("figures", None, "figures=false"))
    exp_values: list[str] = []
    for key, values, line in items:
        if key.lstrip("+") in ("exp", "exp.scene"):  # +exp=NAME, or +exp.scene=NAME (user scenes)
            exp_values += values if values is not None else [line.split("=", 1)[1]]
    if not exp_values:
        from pipeline import scenes

        raise ConfigError(f"exp: no scene selected; add +exp=NAME with NAME one of: {', '.join(scenes.available())}")
    axes = {k: v for k, v, _ in items if v is not None}
    runs = []
    for combo in itertools.product(*[v for _, v, _ in items if v is not None]):
        chosen = dict(zip(axes, combo))
        ovr = [f"{k}={chosen[k]}" if v is not None else line for k, v, line in items]
        runs.append((ovr, chosen))
    fixed = [line for _, v, line in items if v is None]
    return Expansion(exp="+".join(dict.fromkeys(exp_values)), axes=axes, runs=runs, fixed=fixed)


def scene_override(name: str) -> str:
    """``+exp=NAME`` for a scene with ``conf/exp/NAME.yaml``, else ``+exp.scene=NAME`` (user scenes)."""
    from pipeline.compose import CONF_DIR

    return f"+exp={name}" if (CONF_DIR / "exp" / f"{name}.yaml").exists() else f"+exp.scene={name}"


def default_sweep_id(expansion: Expansion) -> str:
    """A deterministic id: the same sweep command gives the same directory (and resumes)."""
    text = json.dumps(sorted(sorted(o for o in ovr if not o.startswith("figures=")) for ovr, _ in expansion.runs))
    return hashlib.sha256(text.encode()).hexdigest()[:10]


# ----------------------------------------------------------------------------------------
# One run (executed on a dask worker, or in-process)
# ----------------------------------------------------------------------------------------

@dataclass
class RunRecord:
    """One row of a sweep index."""

    index: int
    overrides: list
    swept: dict
    config_hash: str = ""
    status: str = "pending"
    wall_time_s: float = math.nan  #: the scene's run time, as recorded in its archive
    job_time_s: float = math.nan  #: time this sweep spent on the run (compose, run, write)
    cpu_time_s: float = math.nan  #: CPU time of the worker process for the run (job_time_s >> it: oversubscribed)
    archive: str = ""  #: absolute path (relative to the index inside the index file)
    error: str = ""
    content_hash: str = ""
    worker: str = ""

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES


@dataclass(frozen=True)
class RunSpec:
    """What a worker needs to do one run."""

    index: int
    overrides: tuple
    swept: dict
    sweep_dir: str  #: absolute; the run directory is sweep_dir/<short config hash>
    search_root: str  #: absolute; complete archives anywhere under it are reused
    force: bool = False


def _archive_info(path: Path) -> tuple[str, str, float, str, str]:
    """(status, config hash, wall time, content hash, failure reason) of an archive, read lazily."""
    from pipeline.archive import open_archive

    ds, prov = open_archive(path, load=False)
    ds.close()
    return (prov.status, archive_config_hash(prov), float(prov.extra.get("wall_time_s", math.nan)),
            prov.content_hash, prov.failure_reason)


def find_complete_archive(chash: str, search_root: Path, prefer: Optional[Path] = None) -> Optional[Path]:
    """A complete archive whose config hash is ``chash``, under ``search_root``, or None.

    Run directories are ``<root>/<exp>/<sweep-id>/<short hash>/``; ``prefer`` (a run
    directory) is looked at first.  An archive counts only if it opens, its status is
    ``complete`` and the config recorded in it has the same hash.
    """
    dirs: list[Path] = []
    if prefer is not None and prefer.is_dir():
        dirs.append(prefer)
    root = Path(search_root)
    if root.is_dir():
        dirs += sorted(d for d in root.glob(f"*/*/{short(chash)}") if d.is_dir() and d != prefer)
    for d in dirs:
        for nc in sorted(d.glob("*.nc")):
            try:
                status, h, *_ = _archive_info(nc)
            except (ArchiveError, OSError, ValueError):
                continue
            if status == "complete" and h == chash:
                return nc
    return None


_BASES: dict[tuple, Any] = {}


def _is_group(key: str) -> bool:
    from pipeline.compose import CONF_DIR

    return bool(key) and (CONF_DIR / key).is_dir()


def fast_compose(overrides: Sequence[str]):
    """:func:`pipeline.compose.compose`, with the config-group part cached per process.

    Hydra composes in two steps: the config-group overrides (``+exp=params``,
    ``solver=fast``) choose the defaults list, then the value overrides (``material.E=2 MPa``)
    are applied to the composed config.  A sweep's runs differ mostly in values, so the first
    step is done once per distinct set of group overrides and the second with Hydra's own
    ``_apply_overrides_to_config`` on a copy; the result equals ``compose(overrides)``
    (tested).  Anything unusual (deletions, ``@package`` overrides, an error) goes through the
    full :func:`pipeline.compose.compose`, which also gives the one-line error messages.
    """
    import copy

    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from pipeline.compose import compose

    with _COMPOSE_LOCK:
        try:
            parsed = OverridesParser.create().parse_overrides(list(overrides))
        except Exception:  # noqa: BLE001 - compose() gives the proper message
            return compose(list(overrides))
        groups, values = [], []
        for o in parsed:
            if o.is_delete() or o.package is not None or o.is_sweep_override() or o.is_hydra_override():
                return compose(list(overrides))
            (groups if _is_group(o.key_or_group) else values).append(o)
        key = tuple(o.input_line for o in groups)
        if key not in _BASES:
            _BASES[key] = compose(list(key))
        cfg = copy.deepcopy(_BASES[key])
        try:
            ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        except Exception:  # noqa: BLE001 - compose() raises the one-line ConfigError
            return compose(list(overrides))
        return cfg


def _compose_checked(overrides: Sequence[str]):
    from pipeline.compose import compose

    with _COMPOSE_LOCK:
        return compose(list(overrides))


def lookup(spec: RunSpec) -> tuple[Any, str, Optional[RunRecord]]:
    """Compose a run; return (cfg, config hash, a ``skipped`` record if a complete archive exists)."""
    cfg = fast_compose(spec.overrides)
    chash = config_hash(cfg)
    if spec.force:
        return cfg, chash, None
    run_dir = Path(spec.sweep_dir) / short(chash)
    found = find_complete_archive(chash, Path(spec.search_root), prefer=run_dir)
    if found is None:
        return cfg, chash, None
    _, _, wall, content, _ = _archive_info(found)
    return cfg, chash, RunRecord(spec.index, list(spec.overrides), dict(spec.swept), config_hash=chash,
                                 status="skipped", wall_time_s=wall, job_time_s=0.0, archive=str(found),
                                 content_hash=content)


@contextlib.contextmanager
def _run_log(run_dir: Path):
    """Send the pipeline logger to ``run_dir/run.log`` for the duration of a run."""
    run_dir.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(run_dir / "run.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    level = log.level
    log.addHandler(handler)
    if log.getEffectiveLevel() > logging.INFO:
        log.setLevel(logging.INFO)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(level)
        handler.close()


def _save_run_config(run_dir: Path, cfg, overrides: Sequence[str]) -> None:
    """``.hydra/config.yaml`` and ``.hydra/overrides.yaml``, as ``python -m pipeline run`` leaves them."""
    import yaml
    from omegaconf import OmegaConf

    d = run_dir / ".hydra"
    d.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, d / "config.yaml", resolve=True)
    (d / "overrides.yaml").write_text(yaml.safe_dump(list(overrides)))


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def run_one(spec: RunSpec) -> RunRecord:
    """Do one run of a sweep: reuse a complete archive with the same config hash, or run it.

    Never raises for a run's own failure: a configuration error, a solver failure or any
    exception of the scene is returned as a record with status ``error`` or ``failed`` and
    the message.

    On a dask worker the run uses dask's synchronous scheduler: the parallelism of a sweep is
    over runs, and otherwise xarray would guard every NetCDF read and write with a
    cluster-wide ``distributed.Lock`` (one scheduler round trip per access, all workers'
    archive writes serialised).
    """
    import dask

    with dask.config.set(scheduler="synchronous"):
        return _run_one(spec)


def _run_one(spec: RunSpec) -> RunRecord:
    from pipeline.runner import execute, prepare

    t0, c0 = time.perf_counter(), time.process_time()
    rec = RunRecord(spec.index, list(spec.overrides), dict(spec.swept), worker=_worker_name())
    try:
        cfg, rec.config_hash, skipped = lookup(spec)
        if skipped is not None:
            skipped.job_time_s = round(time.perf_counter() - t0, 4)
            skipped.cpu_time_s = round(time.process_time() - c0, 4)
            skipped.worker = rec.worker
            return skipped
        run_dir = Path(spec.sweep_dir) / short(rec.config_hash)
        with _run_log(run_dir):
            _save_run_config(run_dir, cfg, spec.overrides)
            with _COMPOSE_LOCK:
                prep = prepare(cfg, run_dir)
            out = run_dir / (cfg.get("out_name") or f"{prep.scene.name}.nc")
            try:
                path = execute(prep, list(spec.overrides))
                rec.status = "complete"
            except SolverFailure as err:
                path, rec.status, rec.error = out, "failed", str(err)
        rec.archive = str(path)
        if Path(path).exists():
            status, _, rec.wall_time_s, rec.content_hash, reason = _archive_info(Path(path))
            if rec.status == "complete" and status != "complete":  # pragma: no cover - defensive
                rec.status, rec.error = "failed", reason
    except PipelineError as err:
        rec.status, rec.error = "error", f"{type(err).__name__}: {err}"
    except Exception as err:  # noqa: BLE001 - one run's bug must not stop the sweep
        where = traceback.extract_tb(err.__traceback__)[-1] if err.__traceback__ else None
        at = f" (at {Path(where.filename).name}:{where.lineno})" if where else ""
        rec.status, rec.error = "error", f"{type(err).__name__}: {err}{at}"
    rec.job_time_s = round(time.perf_counter() - t0, 4)
    rec.cpu_time_s = round(time.process_time() - c0, 4)
    return rec


# ----------------------------------------------------------------------------------------
# Running many
# ----------------------------------------------------------------------------------------

class SweepProgress:
    """A bar of runs (done / running / failed) built on :class:`pipeline.progress.Progress`."""

    def __init__(self, total: int, desc: str, enabled: Optional[bool] = None):
        from pipeline.progress import Progress

        self.total, self.desc = total, desc
        self.counts = {s: 0 for s in STATUSES}
        self.running = 0
        self._p = Progress(total=max(total, 1), unit="runs", desc=desc, enabled=enabled)

    def update(self, record: Optional[RunRecord], running: int) -> None:
        if record is not None:
            self.counts[record.status] = self.counts.get(record.status, 0) + 1
        self.running = running
        done = sum(self.counts.values())
        bad = self.counts["failed"] + self.counts["error"]
        bar = getattr(self._p, "_bar", None)
        if bar is not None:  # Progress's bar format shows desc and n/total: put the counts in desc
            bar.set_description_str(f"{self.desc} ({running} running, {bad} failed)", refresh=False)
        self._p.desc = f"{self.desc}: {done} done, {running} running, {bad} failed"  # its periodic log line
        self._p.update(done)

    def close(self) -> None:
        self._p.close()


@contextlib.contextmanager
def dask_client(address: Optional[str] = None, n_workers: Optional[int] = None) -> Iterator[Any]:
    """A :class:`distributed.Client`: on ``address``, or on a new LocalCluster.

    The LocalCluster has ``n_workers`` processes (default: the number of CPUs) with one thread
    each and ``ELASTOCAP_NUM_THREADS`` set to their share of the CPUs (unless it is set
    already), no dashboard, and is closed on exit.
    """
    from distributed import Client, LocalCluster

    if address:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as err:
            raise ConfigError(f"dask.address: cannot connect to a dask scheduler at {address!r} ({err})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = int(n_workers or os.cpu_count() or 1)
    # each worker process is one run at a time; its meniscus batches get the worker's share
    # of the cores (elastocap.lamellae.meniscus_jit.num_threads), not all of them each
    env = {"ELASTOCAP_NUM_THREADS": os.environ.get("ELASTOCAP_NUM_THREADS")
           or str(max(1, (os.cpu_count() or 1) // n))}
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR, env=env) as cluster, Client(cluster) as client:
        yield client


def execute_specs(specs: Sequence[RunSpec], *, address: Optional[str] = None, n_workers: Optional[int] = None,
                  precheck: bool = False, progress: Optional[bool] = None, desc: str = "sweep",
                  on_record: Optional[Callable[[RunRecord], None]] = None) -> list[RunRecord]:
    """Execute runs; return their records in the order of ``specs``.

    Parameters
    ----------
    specs : list of RunSpec
    address : str, optional
        ``tcp://host:port`` of a running dask scheduler; default: a LocalCluster.
    n_workers : int, optional
        LocalCluster size (default: the CPUs, at most the number of runs).  ``0`` runs
        everything in this process, one after the other, without dask; so does a single
        run when ``n_workers`` is not given.
    precheck : bool
        Compose every run here first and submit only those without a complete archive
        (worth it for a few runs: no cluster is started when nothing is left to do).
    on_record : callable, optional
        Called with each record as it finishes (e.g. to write a partial index).

    On KeyboardInterrupt the runs not yet finished are cancelled and recorded as
    ``cancelled`` (readable via ``on_record``), then the interrupt propagates.
    """
    records: dict[int, RunRecord] = {}
    bar = SweepProgress(len(specs), desc, enabled=progress)

    def done(rec: RunRecord, running: int) -> None:
        records[rec.index] = rec
        bar.update(rec, running)
        if on_record is not None:
            on_record(rec)

    todo = list(specs)
    try:
        if precheck:
            left = []
            for s in todo:
                try:
                    _, _, rec = lookup(s)
                except PipelineError:
                    rec = None  # the run itself reports the error
                if rec is not None:
                    done(rec, 0)
                else:
                    left.append(s)
            todo = left
        if not todo:
            return [records[s.index] for s in specs]
        if not address and (n_workers == 0 or (n_workers is None and len(todo) == 1)):
            for i, s in enumerate(todo):
                bar.update(None, 1)
                done(run_one(s), 1 if i + 1 < len(todo) else 0)
            return [records[s.index] for s in specs]
        n = min(int(n_workers or os.cpu_count() or 1), len(todo))
        with dask_client(address, n) as client:
            from distributed import as_completed

            nthreads = max(1, sum(client.nthreads().values()))
            import uuid

            token = uuid.uuid4().hex[:12]  # unique per submission: two sweeps never share a task
            futures = {client.submit(run_one, s, key=f"elastocap-run-{s.index}-{token}", retries=0): s
                       for s in todo}
            bar.update(None, min(len(futures), nthreads))
            pending = len(futures)
            try:
                for fut in as_completed(futures):
                    s = futures[fut]
                    pending -= 1
                    try:
                        rec = fut.result()
                    except Exception as err:  # noqa: BLE001 - a worker died (KilledWorker) etc.
                        rec = RunRecord(s.index, list(s.overrides), dict(s.swept), status="error",
                                        error=f"the worker running it failed: {type(err).__name__}: {err}")
                    done(rec, min(pending, nthreads))
            except KeyboardInterrupt:
                client.cancel(list(futures))
                raise
    except KeyboardInterrupt:
        for s in specs:
            if s.index not in records:
                done(RunRecord(s.index, list(s.overrides), dict(s.swept), status="cancelled",
                               error="interrupted (Ctrl-C)"), 0)
        raise
    finally:
        bar.close()
    return [records[s.index] for s in specs]


@dataclass
class SweepResult:
    exp: str
    sweep_id: str
    sweep_dir: Path
    index: Path
    records: list
    wall_time_s: float
    n_workers: str = ""

    def counts(self) -> dict[str, int]:
        out = {s: 0 for s in STATUSES}
        for r in self.records:
            out[r.status] = out.get(r.status, 0) + 1
        return out

    def summary(self) -> str:
        c = self.counts()
        parts = [f"{c[s]} {s}" for s in STATUSES if c[s] or s in ("complete", "failed")]
        return (f"sweep {self.exp}/{self.sweep_id}: {len(self.records)} runs: {', '.join(parts)} "
                f"in {self.wall_time_s:.1f} s on {self.n_workers}; index: {self.index}")


def _first_run_check(expansion: Expansion) -> None:
    """Compose and validate the first run here: a typo aborts before anything is written.

    Any composition error (unknown key or option, malformed value) is fatal.  A validation
    error that names a swept key is left to the run (other values of that key may be fine);
    one naming any other key (a bad common value) is fatal.
    """
    import tempfile

    from pipeline.runner import prepare

    overrides, _ = expansion.runs[0]
    cfg = _compose_checked(overrides)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            prepare(cfg, Path(tmp))
    except ConfigError as err:
        key = str(err).split(":", 1)[0].strip()
        if not any(key == k.lstrip("+~") or key.startswith(k.lstrip("+~") + ".") for k in expansion.axes):
            raise


def run_sweep(overrides: Sequence[str], *, root: Path | str = DEFAULT_ROOT, sweep_id: Optional[str] = None,
              force: bool = False, address: Optional[str] = None, n_workers: Optional[int] = None,
              progress: Optional[bool] = None) -> SweepResult:
    """Expand, run and index a sweep.  See the module docstring.

    Raises
    ------
    ConfigError
        Malformed overrides, unknown keys, or bad values common to all runs (nothing is
        written then).  Failures of single runs are recorded in the index instead.
    """
    t0 = time.perf_counter()
    expansion = expand(overrides)
    _first_run_check(expansion)
    root = Path(root).resolve()
    sid = sweep_id or default_sweep_id(expansion)
    sweep_dir = root / expansion.exp / sid
    specs = [RunSpec(i, tuple(ovr), swept, str(sweep_dir), str(root), force)
             for i, (ovr, swept) in enumerate(expansion.runs)]
    index = sweep_dir / INDEX_NAME  # directories are made by the runs and the index writer
    in_process = not address and (n_workers == 0 or (n_workers is None and len(specs) == 1))
    workers = ("this process" if in_process else address or
               f"{min(int(n_workers or os.cpu_count() or 1), len(specs))} local workers")
    meta = {"exp": expansion.exp, "sweep_id": sid, "overrides": list(overrides), "axes": expansion.axes,
            "fixed": expansion.fixed, "root": str(root), "force": bool(force), "workers": workers}
    partial: dict[int, RunRecord] = {}
    try:
        records = execute_specs(specs, address=address, n_workers=n_workers, progress=progress,
                                desc=f"sweep {expansion.exp}", on_record=lambda r: partial.__setitem__(r.index, r))
    except KeyboardInterrupt:
        write_index([partial[s.index] for s in specs if s.index in partial], index, meta,
                    time.perf_counter() - t0)
        raise
    wall = time.perf_counter() - t0
    write_index(records, index, meta, wall)
    return SweepResult(expansion.exp, sid, sweep_dir, index, records, wall, workers)


# ----------------------------------------------------------------------------------------
# The sweep index
# ----------------------------------------------------------------------------------------

def _strvar(values: Iterable[str], long_name: str):
    import xarray as xr

    arr = np.array([str(v) for v in values], dtype=object)
    return xr.Variable(("run",), arr.astype(str) if arr.size else np.array([], dtype="U1"),
                       attrs={"units": "1", "long_name": long_name})


def write_index(records: Sequence[RunRecord], path: Path, meta: dict, wall_time_s: float) -> Path:
    """Write the sweep index archive (one row per run) to ``path``."""
    import xarray as xr

    from pipeline.archive import Provenance, write_archive

    path = Path(path)
    raw_keys = list(meta.get("axes", {}))
    keys = [k.lstrip("+~") for k in raw_keys]  # "+exp.a" was swept: the key is exp.a
    recs = sorted(records, key=lambda r: r.index)

    def rel(p: str) -> str:
        if not p:
            return ""
        try:
            return os.path.relpath(p, path.parent)
        except ValueError:  # other drive (Windows)
            return p

    swept = np.array([[str(r.swept.get(k, "")) for k in raw_keys] for r in recs], dtype=object).reshape(len(recs), len(keys))
    ds = xr.Dataset(
        {
            "overrides": _strvar((json.dumps(r.overrides) for r in recs), "the run's overrides (JSON list)"),
            "config_hash": _strvar((r.config_hash for r in recs), "SHA-256 of the resolved config (pipeline.hashing)"),
            "status": _strvar((r.status for r in recs), "complete | skipped (reused archive) | failed | error | cancelled"),
            "archive": _strvar((rel(r.archive) for r in recs), "the run's archive, relative to this index"),
            "error": _strvar((r.error for r in recs), "error message of a failed run"),
            "content_hash": _strvar((r.content_hash for r in recs), "content hash of the run's archive"),
            "worker": _strvar((r.worker for r in recs), "dask worker that did the run"),
            "wall_time": xr.Variable(("run",), np.array([r.wall_time_s for r in recs], dtype=float),
                                     attrs={"units": "s", "long_name": "the scene's run time, from its archive"}),
            "job_time": xr.Variable(("run",), np.array([r.job_time_s for r in recs], dtype=float),
                                    attrs={"units": "s", "long_name": "time this sweep spent on the run"}),
            "cpu_time": xr.Variable(("run",), np.array([r.cpu_time_s for r in recs], dtype=float),
                                    attrs={"units": "s", "long_name": "CPU time of the worker for the run"}),
            "swept_value": xr.Variable(("run", "key"), swept.astype(str) if swept.size else np.zeros((len(recs), len(keys)), dtype="U1"),
                                       attrs={"units": "1", "long_name": "value of each swept key"}),
        },
        coords={"run": ("run", np.array([r.index for r in recs], dtype=np.int64), {"units": "1", "long_name": "run number"}),
                "key": ("key", np.array(keys, dtype=str) if keys else np.array([], dtype="U1"),
                        {"units": "1", "long_name": "swept configuration key"})},
    )
    prov = Provenance.new(scene=f"sweep:{meta.get('exp', '')}", config=meta, overrides=list(meta.get("overrides", [])),
                          seed=0, solver_settings={}, components=[])
    counts = {s: sum(r.status == s for r in recs) for s in STATUSES}
    prov.extra.update({"wall_time_s": round(wall_time_s, 3), "counts": counts})
    return write_archive(ds, path, prov, title=f"elastocap sweep index: {meta.get('exp', '')}/{meta.get('sweep_id', '')}")


def read_index(path: Path | str) -> list[RunRecord]:
    """The records of a sweep index, with absolute archive paths."""
    from pipeline.archive import open_archive

    path = Path(path)
    if path.is_dir():
        path = path / INDEX_NAME
    ds, prov = open_archive(path)
    if not prov.scene.startswith("sweep:"):
        raise ArchiveError(f"{path}: an archive, but not a sweep index (scene {prov.scene!r})")
    keys = [str(k) for k in ds["key"].values]
    out = []
    for i in range(ds.sizes["run"]):
        a = str(ds["archive"].values[i])
        out.append(RunRecord(
            index=int(ds["run"].values[i]), overrides=json.loads(str(ds["overrides"].values[i])),
            swept={k: str(ds["swept_value"].values[i, j]) for j, k in enumerate(keys)},
            config_hash=str(ds["config_hash"].values[i]), status=str(ds["status"].values[i]),
            wall_time_s=float(ds["wall_time"].values[i]), job_time_s=float(ds["job_time"].values[i]),
            cpu_time_s=float(ds["cpu_time"].values[i]) if "cpu_time" in ds else math.nan,
            archive=str((path.parent / a).resolve()) if a else "", error=str(ds["error"].values[i]),
            content_hash=str(ds["content_hash"].values[i]), worker=str(ds["worker"].values[i])))
    return out


def index_archives(path: Path | str) -> list[Path]:
    """Archives of the runs of a sweep index that have a complete archive."""
    return [Path(r.archive) for r in read_index(path) if r.ok and r.archive]


# ----------------------------------------------------------------------------------------
# Reading many archives lazily (the machinery of the stages over sweeps)
# ----------------------------------------------------------------------------------------

_MISSING = object()
_RAISE = object()


def config_value(config: dict, key: str, default: Any = _RAISE) -> Any:
    """``config["exp"]["V_over_d"]`` for ``key="exp.V_over_d"``; KeyError if absent."""
    node: Any = config
    for part in key.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        else:
            if default is _RAISE:
                raise KeyError(key)
            return default
    return node


_GROUPS_CACHE: dict[str, dict] = {}


def _derived_rows(config: dict) -> dict:
    """Derived quantities and groups (pipeline.params rows) of an archive's config, by key."""
    from omegaconf import OmegaConf

    from pipeline.config import physical_inputs
    from pipeline.params import derive

    h = config_hash(config)
    if h not in _GROUPS_CACHE:
        _GROUPS_CACHE[h] = {r.key: r.value for r in derive(physical_inputs(OmegaConf.create(config)))}
    return _GROUPS_CACHE[h]


def _as_number(key: str, value: Any) -> tuple[float, str]:
    import pint

    from pipeline.units import Q_

    if isinstance(value, pint.Quantity):
        return float(value.magnitude), (f"{value.units:~C}" or "1")
    if isinstance(value, bool) or value is None:
        raise ConfigError(f"{key}: not a number ({value!r})")
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value), "1"
    try:
        q = Q_(str(value))
    except Exception:  # noqa: BLE001 - pint raises several types
        raise ConfigError(f"{key}: {value!r} is neither a number nor a quantity with units") from None
    if isinstance(q, pint.Quantity):
        return float(q.magnitude), (f"{q.units:~C}" or "1")
    return float(q), "1"


def axis_value(inp: Any, key: str) -> tuple[float, str]:
    """The value of ``key`` for one stage input, as (magnitude, units).

    Looked up, in order, as a key of the archive's provenance config (``exp.V_over_d``,
    ``material.E``: quantity strings are parsed with pint), as a scalar data variable of the
    archive, and as a derived quantity or group of its config (``k_b``, ``tau_m``, ``d``).
    """
    cfg = inp.provenance.config or {}
    raw = config_value(cfg, key, default=_MISSING)
    if raw is not _MISSING:
        return _as_number(key, raw)
    ds = inp.dataset
    if key in ds.variables and ds[key].ndim == 0:
        return float(ds[key].values), str(ds[key].attrs.get("units", "1"))
    try:
        rows = _derived_rows(cfg)
    except (PipelineError, ImportError, KeyError, AttributeError, TypeError, ValueError):
        rows = {}
    if key in rows:
        return _as_number(key, rows[key])
    raise ConfigError(f"{key}: not a config key, scalar variable or derived group of {inp.path}")


def axis_values(inputs: Sequence[Any], key: str) -> tuple[np.ndarray, str]:
    """:func:`axis_value` for every input, converted to the units of the first."""
    from pipeline.units import Q_

    vals = [axis_value(i, key) for i in inputs]
    unit = vals[0][1]
    out = []
    for (v, u), inp in zip(vals, inputs):
        if u != unit:
            try:
                v = float(Q_(v, u).to(unit).magnitude)
            except Exception:  # noqa: BLE001
                raise ConfigError(f"{key}: {inp.path} has it in {u!r}, not convertible to {unit!r}") from None
        out.append(v)
    return np.asarray(out, dtype=float), unit


REDUCTIONS = ("none", "final", "initial", "max", "min", "mean", "absmax")


def _reduced(da, variable: str, reduce: str, dim: Optional[str], path: Any):
    if reduce not in REDUCTIONS:
        raise ConfigError(f"reduce: expected one of {', '.join(REDUCTIONS)}, got {reduce!r}")
    if reduce == "none":
        if da.size != 1:
            raise ConfigError(f"{variable}: has shape {dict(da.sizes)} in {path}, not a scalar; "
                              f"give reduce=final|max|min|mean|absmax (and dim=...)")
        return da.squeeze()
    if dim is not None and dim not in da.dims:
        raise ConfigError(f"dim: {variable} in {path} has no dimension {dim!r} (it has {list(da.dims)})")
    if reduce in ("final", "initial"):
        d = dim or next((n for n in ("t", "time") if n in da.dims), da.dims[0] if len(da.dims) == 1 else None)
        if d is None:
            raise ConfigError(f"dim: {variable} has dimensions {list(da.dims)}; say along which to take the {reduce} value")
        out = da.isel({d: -1 if reduce == "final" else 0})
    elif reduce == "absmax":
        out = abs(da).max(dim) if dim else abs(da).max()
    else:
        out = getattr(da, reduce)(dim) if dim else getattr(da, reduce)()
    if out.size != 1:
        raise ConfigError(f"{variable}: still has shape {dict(out.sizes)} after reduce={reduce}; give dim=... "
                          "or a further reduction")
    return out.squeeze()


def scalar_values(inputs: Sequence[Any], variable: str, reduce: str = "none", dim: Optional[str] = None
                  ) -> tuple[np.ndarray, str, str]:
    """One number per input: ``variable`` (reduced), computed with dask in one pass.

    Inputs are opened lazily (``Stage.lazy=True``); each variable is wrapped in dask chunks
    so that only the reduction's result, not the archive, is held in memory.

    Returns
    -------
    values : ndarray of float
    units : str
        The variable's ``units`` attribute (of the first input).
    long_name : str
    """
    import dask

    lazy = []
    units, long_name = "1", variable
    for n, inp in enumerate(inputs):
        ds = inp.dataset
        if variable not in ds.variables:
            have = ", ".join(sorted(map(str, ds.data_vars))) or "none"
            raise ConfigError(f"{variable}: no such variable in {inp.path} (it has: {have})")
        da = ds[variable]
        if n == 0:
            units, long_name = str(da.attrs.get("units", "1")), str(da.attrs.get("long_name", variable))
        if da.ndim > 0:
            da = da.chunk("auto")
        lazy.append(_reduced(da, variable, reduce, dim, inp.path).data)
    values = dask.compute(*lazy, scheduler="threads")
    return np.asarray([float(np.asarray(v)) for v in values], dtype=float), units, long_name


def label(key: str, unit: str) -> str:
    """Axis label ``key [unit]``."""
    return key if unit in ("", "1") else f"{key} [{unit}]"
