"""A full disk as one line: what could not be written, the space it needs, the space free.

The writers of a run (:func:`pipeline.archive.write_archive`, :meth:`Checkpointer.save
<pipeline.checkpoint.Checkpointer.save>`, the figures in :func:`pipeline.runner.execute`)
turn a write that failed for lack of space into :class:`DiskFull` (exit status 1) after
removing their temporary file, so that nothing partial is left and the user reads one line
instead of a traceback of the HDF5 library.

HDF5 reports a full disk as ``RuntimeError: NetCDF: HDF error`` without an errno, so
:func:`is_disk_full` also looks at the free space of the device: a write error with less
than :data:`LOW_SPACE` bytes free counts as a full disk.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Optional

from pipeline.errors import PipelineError

#: a write error with less than this free on the device is taken for a full disk
LOW_SPACE = 1 << 20


class DiskFull(PipelineError):
    """A write failed for lack of space (exit status 1); the message is one line."""

    exit_status = 1


def free_bytes(path: str | os.PathLike) -> Optional[int]:
    """Bytes available to this user on the device holding ``path`` (its nearest existing ancestor)."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        st = os.statvfs(p)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _errnos(err: BaseException):
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        if isinstance(err, OSError) and err.errno is not None:
            yield err.errno
        err = err.__cause__ or err.__context__


def is_disk_full(err: BaseException, path: str | os.PathLike) -> bool:
    """True if ``err`` (raised while writing ``path``) means the device is full (or over quota)."""
    if not isinstance(err, Exception):  # KeyboardInterrupt, SystemExit: not a write error
        return False
    codes = set(_errnos(err))
    if codes & {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)}:
        return True
    if isinstance(err, (OSError, RuntimeError)):  # HDF5: "NetCDF: HDF error", no errno
        free = free_bytes(Path(path).parent)
        return free is not None and free < LOW_SPACE
    return False


def human(n: Optional[float]) -> str:
    """``1536`` -> ``"1.5 KiB"``."""
    if n is None:
        return "an unknown amount"
    n = float(n)
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # pragma: no cover


def disk_full(what: str, path: str | os.PathLike, needed: Optional[int], kept: str,
              hint: str = "free some space or choose another directory (hydra.run.dir=PATH)") -> DiskFull:
    """The one-line :class:`DiskFull` for ``what`` (e.g. ``"the archive"``) at ``path``.

    ``needed`` is the size the file needs (an estimate is fine), ``kept`` what is on disk now.
    """
    free = free_bytes(Path(path).parent)
    need = f"about {human(needed)} needed" if needed is not None else "the space needed is unknown"
    return DiskFull(f"no space left on device: cannot write {what} {path} ({need}, {human(free)} free "
                    f"on its device); {kept}; {hint}")


__all__ = ["DiskFull", "LOW_SPACE", "disk_full", "free_bytes", "human", "is_disk_full"]
