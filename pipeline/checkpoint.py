"""Checkpoints of long runs, so that a killed run can be resumed.

The runner gives every scene a :class:`Checkpointer` as ``ctx.checkpoint`` (see
:mod:`pipeline.runner`).  A scene that runs for more than a few seconds uses it like this::

    def run(ctx):
        ck = ctx.checkpoint
        resumed = ck.load() if (ck and ctx.cfg.resume) else None
        if resumed is None:
            t, y, ts, ys = 0.0, y0, [0.0], [y0]          # start from the beginning
        else:
            state, meta = resumed                       # arrays and JSON metadata
            t, y = float(meta["t"]), state["y"]
            ts, ys = list(state["ts"]), list(state["ys"])
        while t < t_end:
            t, y = step(t, y)
            ts.append(t); ys.append(y)
            if ck and ck.due():
                ck.save({"y": y, "ts": np.asarray(ts), "ys": np.asarray(ys)}, {"t": t})
        return dataset_from(ts, ys)

Rules that make a resumed run give the same data as an uninterrupted one:

* save *everything* the rest of the run depends on: the state, the trajectory so far,
  step-size controller state, event bookkeeping and, for random scenes, the generator
  state (``meta["rng"] = ctx.rng.bit_generator.state`` and restore it with
  ``ctx.rng.bit_generator.state = meta["rng"]``);
* save only at points where an uninterrupted run would pass through the same state
  (e.g. at output times, after restarting the integrator there in both cases), so that
  the continuation is the same computation.

What the Checkpointer guarantees:

* :meth:`Checkpointer.save` is atomic (temporary file in the run directory, fsync,
  rename, fsync of the directory): a run killed at any moment (even ``kill -9``) leaves
  either the previous checkpoint or the new one, never a torn file.
* every checkpoint records the hash of the run's configuration
  (:func:`pipeline.hashing.config_hash`, which ignores ``resume``, ``checkpoint_interval``,
  ``figures`` and ``out_name``);
  :meth:`Checkpointer.load` refuses a checkpoint written under another configuration
  with a :class:`~pipeline.errors.ConfigError` (exit status 2) that says what to do.
* ``state`` holds numpy arrays only (no pickles); ``meta`` must be JSON-serialisable.
* the runner calls :meth:`Checkpointer.clear` after the archive is written, and keeps the
  checkpoint when the run is interrupted (Ctrl-C, kill), so that
  ``python -m pipeline run ... hydra.run.dir=SAME resume=true`` continues from it.

``checkpoint_interval`` (seconds of wall time, default 30) sets how often :meth:`due` is
true; ``checkpoint_interval=0`` turns checkpointing off (``due`` is never true and
``save`` does nothing; ``load`` still reads an existing checkpoint).
"""

from __future__ import annotations

import json
import os
import time
import zipfile
from pathlib import Path
from typing import Any, Optional

import numpy as np

from pipeline.errors import ConfigError

#: file name of the checkpoint inside the run directory
FILE_NAME = "checkpoint.npz"
_META_KEY = "__checkpoint_meta__"
FORMAT_VERSION = 1


def config_hash(config: dict) -> str:
    """The project's one configuration hash (:func:`pipeline.hashing.config_hash`).

    It ignores ``resume``, ``checkpoint_interval``, ``figures`` and ``out_name``, which do
    not change a run's data, so a run may be resumed with another interval.
    """
    from pipeline.hashing import config_hash as _hash

    return _hash(config)


def check_interval(value: Any) -> float:
    """Validate ``checkpoint_interval``; ConfigError unless it is a number >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
        raise ConfigError(f"checkpoint_interval: must be a number of seconds >= 0 "
                          f"(0 turns checkpointing off), got {value!r}")
    return float(value)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``str()`` says what was kept on disk (see pipeline.runner)."""


class Checkpointer:
    """Atomic, config-checked checkpoints in a run directory.

    Parameters
    ----------
    run_dir : path-like
        The run directory (the checkpoint is ``run_dir/checkpoint.npz``).
    interval_s : float
        Seconds of wall time between checkpoints (:meth:`due`); 0 disables saving.
    enabled : bool
        False disables saving as well (:meth:`due` is never true).
    config : dict, optional
        The run's resolved configuration; its :func:`config_hash` is stored in every
        checkpoint and checked by :meth:`load`.
    clock : callable, optional
        Seconds as a float, for :meth:`due` (default ``time.monotonic``; tests pass their own
        so that they need not sleep).
    """

    def __init__(self, run_dir: str | os.PathLike, interval_s: float, enabled: bool = True,
                 config: Optional[dict] = None, clock=time.monotonic):
        self.run_dir = Path(run_dir)
        self.interval_s = check_interval(interval_s)
        self.enabled = bool(enabled) and self.interval_s > 0
        self.config_hash = config_hash(config) if config is not None else ""
        self.path = self.run_dir / FILE_NAME
        self.clock = clock
        self._last = clock()
        self.n_saved = 0
        self.last_meta: Optional[dict] = None  #: meta of the last checkpoint saved or loaded

    # -- timing -----------------------------------------------------------------------
    def due(self) -> bool:
        """True when saving is enabled and ``interval_s`` seconds passed since the last save."""
        return self.enabled and self.clock() - self._last >= self.interval_s

    # -- writing ----------------------------------------------------------------------
    def save(self, state: dict[str, np.ndarray], meta: Optional[dict] = None) -> Optional[Path]:
        """Write ``state`` (arrays) and ``meta`` (JSON) atomically; return the path (None if disabled)."""
        if not self.enabled:
            return None
        meta = dict(meta or {})
        arrays: dict[str, np.ndarray] = {}
        for k, v in state.items():
            if k == _META_KEY:
                raise ValueError(f"checkpoint state key {k!r} is reserved")
            a = np.asarray(v)
            if a.dtype.kind == "O":
                raise TypeError(f"checkpoint state {k!r}: object arrays cannot be checkpointed "
                                "(use numeric arrays, or put small values in meta)")
            arrays[k] = a
        header = {"format": FORMAT_VERSION, "config_hash": self.config_hash, "saved_at": time.time(),
                  "meta": meta}
        try:
            blob = json.dumps(header, sort_keys=True)
        except TypeError as err:
            raise TypeError(f"checkpoint meta must be JSON-serialisable: {err}") from None
        arrays[_META_KEY] = np.frombuffer(blob.encode(), dtype=np.uint8)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
            _fsync_dir(self.run_dir)
        except BaseException as err:
            from pipeline.diskspace import disk_full, is_disk_full

            full = is_disk_full(err, tmp)  # before the unlink gives the space back
            tmp.unlink(missing_ok=True)
            if full:  # Reliability: one line (pipeline/diskspace.py); the run stops, exit status 1
                kept = ("the previous checkpoint was kept (resume=true continues from it)"
                        if self.path.exists() else "no checkpoint was kept")
                raise disk_full("the checkpoint", self.path,
                                sum(a.nbytes for a in arrays.values()) + 1024, kept) from None
            raise
        self._last = self.clock()
        self.n_saved += 1
        self.last_meta = meta
        return self.path

    # -- reading ----------------------------------------------------------------------
    def exists(self) -> bool:
        return self.path.is_file()

    def load(self) -> Optional[tuple[dict[str, np.ndarray], dict]]:
        """Return ``(state, meta)`` of the checkpoint in the run directory, or None if there is none.

        Raises
        ------
        ConfigError
            If the checkpoint is unreadable or was written under a different configuration.
        """
        got = self._read(header_only=False)
        if got is None:
            return None
        arrays, header = got
        self.last_meta = header.get("meta", {})
        self._last = self.clock()
        return arrays, header.get("meta", {})

    def check(self) -> None:
        """Raise ConfigError now if an existing checkpoint cannot be resumed (reads only its header)."""
        self._read(header_only=True)

    def _read(self, header_only: bool):
        self._remove_stale_tmp()
        if not self.path.is_file():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as z:
                header = json.loads(z[_META_KEY].tobytes().decode())
                arrays = {} if header_only else {k: np.array(z[k]) for k in z.files if k != _META_KEY}
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, UnicodeDecodeError) as err:
            raise ConfigError(f"resume: the checkpoint {self.path} is unreadable ({type(err).__name__}: "
                              f"{err}); delete it to start again, or run without resume=true") from None
        if header.get("format") != FORMAT_VERSION:
            raise ConfigError(f"resume: the checkpoint {self.path} has format {header.get('format')!r}, "
                              f"expected {FORMAT_VERSION}; delete it to start again")
        saved_hash = header.get("config_hash", "")
        if self.config_hash and saved_hash != self.config_hash:
            raise ConfigError(
                f"resume: the checkpoint {self.path} was written under a different configuration "
                f"(config hash {saved_hash[:12]}, this run {self.config_hash[:12]}); resume with the "
                "same overrides as the interrupted run, or delete the checkpoint to start again")
        return arrays, header

    def age_s(self) -> Optional[float]:
        """Seconds since the checkpoint file was written, or None without one."""
        try:
            return max(0.0, time.time() - self.path.stat().st_mtime)
        except OSError:
            return None

    # -- cleaning ---------------------------------------------------------------------
    def clear(self) -> None:
        """Delete the checkpoint (after the run's archive is written)."""
        self.path.unlink(missing_ok=True)
        self._remove_stale_tmp()

    def _remove_stale_tmp(self) -> None:
        """Temporary files of killed writers (this one's too, if a save was interrupted); never
        those of a live process (pipeline.runlock)."""
        from pipeline.runlock import remove_dead_temporaries

        remove_dead_temporaries(self.run_dir, f".{FILE_NAME}.tmp-*")

    def __repr__(self) -> str:
        return f"Checkpointer({str(self.run_dir)!r}, interval_s={self.interval_s}, enabled={self.enabled})"


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def read_meta(path: str | os.PathLike) -> dict:
    """The JSON header of a checkpoint file (for tools and tests), without checking the config."""
    with np.load(Path(path), allow_pickle=False) as z:
        return json.loads(z[_META_KEY].tobytes().decode())


__all__ = ["Checkpointer", "RunInterrupted", "config_hash", "check_interval", "read_meta",
           "FILE_NAME"]
