"""One live run per run directory: an advisory lock, and clean-up of dead writers' temporaries.

A run (``python -m pipeline run``, one run of a sweep, ``verify --rerun``) holds
:func:`run_dir_lock` on its run directory for as long as it writes there (Hydra's
``.hydra/`` files and log for a plain run, the checkpoint, the archive, the figures).  The
lock is ``flock(2)`` on the directory itself: the kernel releases it when the holder exits
in any way (also ``kill -9``), so a lock is never stale.  While it holds the lock, the run
records itself (pid, host, start time, command line) in :data:`LOCK_NAME` in the directory
(removed again when the run ends), so that a second run can say who holds the directory:
it stops with :class:`RunDirBusy` (a ConfigError, exit status 2) before it touches
anything.  Within one thread the lock is re-entrant; another thread of the same process is
refused like another process.

:func:`remove_dead_temporaries` removes the temporary files (``.NAME.tmp-PID``) of writers
that are no longer alive, and never those of a live process (issue #15 item 1: a second run
used to delete the live writer's temporary archive, which then renamed an empty file into
place and reported success).

Limits: ``flock`` locks are local to one machine (on NFS they may not be shared between
hosts); the pid test treats a pid reused by an unrelated live process as alive (the stale
temporary is then kept, never a live one removed).
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

from pipeline.errors import ConfigError

#: the holder's record inside a run directory (present while a run holds it, or after a kill -9)
LOCK_NAME = ".elastocap-run.lock"

#: run directories this process holds: realpath -> [fd, depth, thread ident]
_HELD: dict[str, list] = {}
_HELD_LOCK = threading.Lock()


def forget_in_forked_child() -> None:
    """In a child made by ``os.fork``: close the child's copies of the run-directory lock
    descriptors and forget them.  A ``flock`` lock belongs to the open file, which the fork
    shares; closing the child's descriptor (not unlocking it) leaves the parent's lock as it is,
    so the lock ends with the parent's run, as this module promises, not with the child
    (used by :mod:`pipeline.figures.parallel`)."""
    for entry in list(_HELD.values()):
        try:
            os.close(entry[0])
        except OSError:
            pass
    _HELD.clear()


class RunDirBusy(ConfigError):
    """The run directory is in use by another live run (exit status 2)."""

    def __init__(self, message: str, holder: Optional[dict] = None):
        super().__init__(message)
        self.holder = holder or {}


def read_holder(run_dir: str | os.PathLike) -> Optional[dict]:
    """The record of the run holding ``run_dir`` (None: none, or not written yet).

    The record may be left over by a holder killed with ``kill -9``: :func:`is_locked` says
    whether a live process holds the directory.
    """
    try:
        text = (Path(run_dir) / LOCK_NAME).read_text()
    except OSError:
        return None
    try:
        info = json.loads(text)
    except ValueError:
        return None
    return info if isinstance(info, dict) else None


def _describe(info: Optional[dict]) -> str:
    if not info or "pid" not in info:
        return "another process (it has not recorded itself yet)"
    cmd = str(info.get("command", ""))
    if len(cmd) > 160:
        cmd = cmd[:157] + "..."
    return (f"process {info['pid']} on {info.get('host', '?')}, started {info.get('started', '?')}"
            + (f", command: {cmd}" if cmd else ""))


def _try_flock(fd: int) -> bool:
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError as err:
        if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        raise


def _acquire(fd: int, key: str) -> bool:
    """flock ``fd`` unless another thread of this process holds ``key`` (flock would not stop it)."""
    with _HELD_LOCK:
        if key in _HELD:
            return False
        return _try_flock(fd)


def _open_dir(run_dir: Path) -> int:
    return os.open(run_dir, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))


def is_locked(run_dir: str | os.PathLike) -> bool:
    """True if a live process (this one included) holds the lock of ``run_dir`` now."""
    key = os.path.realpath(run_dir)
    if key in _HELD:
        return True
    try:
        fd = _open_dir(Path(run_dir))
    except OSError:
        return False
    try:
        if _try_flock(fd):
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_UN)
            return False
        return True
    finally:
        os.close(fd)


@contextmanager
def run_dir_lock(run_dir: str | os.PathLike, wait_s: float = 0.0,
                 what: str = "hydra.run.dir") -> Iterator[Path]:
    """Hold the run directory ``run_dir`` (created if missing) for the duration of the block.

    Parameters
    ----------
    run_dir : path-like
        The run directory.
    wait_s : float
        How long to wait for another run to release it (0: do not wait).
    what : str
        The configuration key the message names (``hydra.run.dir``, ``sweep``).

    Raises
    ------
    RunDirBusy
        When another live process holds the directory (after ``wait_s``), naming it.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    key = os.path.realpath(run_dir)
    me = threading.get_ident()
    with _HELD_LOCK:
        held = _HELD.get(key)
        if held is not None and held[2] == me:  # re-entrant: a plain run locks before Hydra, again in execute()
            held[1] += 1
    if held is not None and held[2] == me:
        try:
            yield run_dir
        finally:
            held[1] -= 1
        return
    fd = _open_dir(run_dir)
    record_path = run_dir / LOCK_NAME
    try:
        deadline = time.monotonic() + max(0.0, float(wait_s))
        while not _acquire(fd, key):
            if time.monotonic() >= deadline:
                info = None
                for _ in range(50):  # the holder writes its record right after locking (a record
                    info = read_holder(run_dir)  # of a killed run may still be there until then)
                    if info and isinstance(info.get("pid"), int) and pid_alive(info["pid"]):
                        break
                    info = None
                    time.sleep(0.01)
                raise RunDirBusy(f"{what}: the run directory {run_dir} is in use by {_describe(info)}; "
                                 f"wait for that run to finish, or choose another directory with "
                                 f"{what}=PATH", info)
            time.sleep(0.05)
        record = {"pid": os.getpid(), "host": socket.gethostname(),
                  "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                  "command": " ".join([Path(sys.executable).name, *sys.argv])}
        tmp = run_dir / f"{LOCK_NAME}.tmp-{os.getpid()}"
        try:
            tmp.write_text(json.dumps(record))
            os.replace(tmp, record_path)  # a reader sees the old record or the new one, never half
        except OSError:  # e.g. a full disk: the lock holds all the same, only unnamed
            tmp.unlink(missing_ok=True)
        with _HELD_LOCK:
            _HELD[key] = [fd, 1, me]
        try:
            yield run_dir
        finally:
            with _HELD_LOCK:
                del _HELD[key]
            try:  # before unlocking: the next holder writes its own record after locking
                record_path.unlink()
            except OSError:
                pass
    finally:
        os.close(fd)  # unlocks


def pid_alive(pid: int) -> bool:
    """True if a process with this pid exists (on this machine)."""
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_dead_temporaries(directory: str | os.PathLike, pattern: str, own: bool = True) -> list[Path]:
    """Remove the files matching ``pattern`` (a glob ending in ``.tmp-*``) of dead writers.

    The writer's pid is the suffix after ``.tmp-``; a file whose writer is alive is kept (with
    ``own=True`` this process's own leftovers, e.g. of an interrupted save, are removed).
    Returns the removed paths.
    """
    d = Path(directory)
    removed = []
    if not d.is_dir():
        return removed
    for p in d.glob(pattern):
        suffix = p.name.rsplit(".tmp-", 1)[-1]
        try:
            pid = int(suffix)
        except ValueError:
            continue  # not ours: leave it
        if (pid == os.getpid() and own) or not pid_alive(pid):
            try:
                p.unlink()
                removed.append(p)
            except FileNotFoundError:
                pass
    return removed


__all__ = ["LOCK_NAME", "RunDirBusy", "run_dir_lock", "read_holder", "is_locked", "pid_alive",
           "remove_dead_temporaries"]
