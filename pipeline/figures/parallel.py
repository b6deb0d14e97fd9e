"""A second process that draws part of a run's figures on the second core (Speed, issue 17).

Why: the figures of the main job cost a fresh process about as much as its simulation:
importing matplotlib (a second or more on a slow CPU) and drawing four PNGs, then the
movie.  Done one after the other they add to the wall time; on a machine with two cores
they need not.

How: :func:`start` forks the run's process *before* the simulation (``os.fork``; the child
inherits everything imported so far, xarray included).  The child imports :data:`PRELOAD`
(matplotlib, the figure modules) while the parent simulates, then waits for jobs on a pipe.
A job is a module-level function named by module and name, with picklable arguments (the
dataset read from the archive and an output directory, say); the child runs it and sends
back its result or the error's one-line description.  :meth:`Helper.result` returns the result, or raises
:class:`HelperFailed`, after which the caller draws those figures itself, in its own
process, with the usual errors (a full disk, say): the helper can make a run faster, never
change what it writes or how it fails.  The figures are the same bytes either way
(``tests/pipeline/test_figures_parallel.py``).

The parent owns the child: the child ignores Ctrl-C (the parent handles it), leaves when
the parent closes the pipe or dies (end of file on its pipe), and exits with ``os._exit``
(no atexit handlers, no flushing of the parent's buffers); :meth:`Helper.close` reaps it.

Used only where it can help and is safe: ``os.fork`` exists, this process may run on two
CPUs or more, no other thread is running (a fork copies only the calling thread; a lock
another thread held would stay locked in the child), and ``ELASTOCAP_FIGURE_HELPER`` is
not ``0`` (``0`` draws every figure in the run's own process).
"""

from __future__ import annotations

import importlib
import os
import pickle
import signal
import struct
import sys
import threading
from typing import Any, Optional

#: what the child imports while the parent simulates (what the lamella figures need)
PRELOAD = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.collections",
           "matplotlib.colors", "matplotlib.ticker", "pipeline.figures.lamellae")

_HEAD = struct.Struct("!Q")
_current: Optional["Helper"] = None


class HelperFailed(RuntimeError):
    """The helper could not draw what it was given (the caller draws it itself)."""


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def enabled() -> bool:
    """True when a helper may be started here (see the module docstring)."""
    return (os.environ.get("ELASTOCAP_FIGURE_HELPER", "1").strip() != "0" and hasattr(os, "fork")
            and _cpus() >= 2 and threading.active_count() == 1)


def _send(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj)
    view = memoryview(_HEAD.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _recv(fd: int) -> Any:
    """The next message on ``fd``; EOFError when the other end is closed."""
    def exactly(n: int) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            chunk = os.read(fd, n - len(buf))
            if not chunk:
                raise EOFError
            buf += chunk
        return bytes(buf)

    (n,) = _HEAD.unpack(exactly(_HEAD.size))
    return pickle.loads(exactly(n))


def _drop_inherited_locks() -> None:
    """In the child: give up its copies of the run-directory locks (:func:`pipeline.runlock.forget_in_forked_child`)."""
    rl = sys.modules.get("pipeline.runlock")
    if rl is not None:  # not imported: this process holds no run directory
        rl.forget_in_forked_child()


def _serve(r: int, w: int, preload) -> None:
    """The child: import ``preload``, then run jobs until the pipe closes."""
    for name in preload:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - a failed preload shows up (and is reported) in the job
            pass
    while True:
        try:
            module, func, args = _recv(r)
        except EOFError:
            return
        try:
            value = getattr(importlib.import_module(module), func)(*args)
            reply = ("ok", value)
        except BaseException as err:  # noqa: BLE001 - reported to the parent, which redraws
            reply = ("error", f"{type(err).__name__}: {err}")
        try:
            _send(w, reply)
        except OSError:  # the parent is gone
            return


class Helper:
    """A forked child that runs figure jobs (see the module docstring)."""

    def __init__(self, preload=PRELOAD):
        r1, w1 = os.pipe()  # parent -> child
        r2, w2 = os.pipe()  # child -> parent
        pid = os.fork()
        if pid == 0:  # the child
            code = 0
            try:
                os.close(w1)
                os.close(r2)
                _drop_inherited_locks()
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                _serve(r1, w2, preload)
            except BaseException:  # noqa: BLE001 - the child never returns into the parent's code
                code = 1
            finally:
                os._exit(code)
        os.close(r1)
        os.close(w2)
        self.pid, self._w, self._r = pid, w1, r2
        self._pending = 0
        self._writer: Optional[threading.Thread] = None
        self._errors: list = []
        self.cpu_s = 0.0  #: the child's CPU time (user + system), known after close()

    def submit(self, module: str, func: str, *args) -> None:
        """Ask the child to run ``module.func(*args)`` (results come back in order: :meth:`result`).

        The job is written to the pipe by a thread, so that this process goes on at once even
        when the job is large (a dataset) and the child is still importing :data:`PRELOAD`."""
        if self._w < 0:
            raise HelperFailed("the helper is closed")
        data = (module, func, args)
        errors = self._errors

        def write():
            try:
                _send(self._w, data)
            except OSError as err:
                errors.append(f"the helper is gone ({err})")

        self._writer = threading.Thread(target=write, daemon=True)
        self._writer.start()
        self._pending += 1

    def _join_writer(self) -> None:
        if self._writer is not None:
            self._writer.join()
            self._writer = None

    def result(self) -> Any:
        """The value of the oldest submitted job; HelperFailed if it failed or the child died."""
        if self._pending <= 0:
            raise HelperFailed("no job was submitted")
        self._pending -= 1
        self._join_writer()
        if self._errors:
            raise HelperFailed(self._errors.pop(0))
        try:
            status, value = _recv(self._r)
        except (EOFError, OSError) as err:
            raise HelperFailed(f"the helper ended without an answer ({type(err).__name__})") from None
        if status != "ok":
            raise HelperFailed(value)
        return value

    def close(self, kill: bool = False) -> None:
        """End the child (closing its pipe; ``kill``: at once, with SIGKILL, not after its
        current job) and reap it; idempotent."""
        if self._w >= 0:
            if kill:  # a writer blocked on a full pipe gets EPIPE once the child is gone
                try:
                    os.kill(self.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            self._join_writer()
            os.close(self._w)
            self._w = -1
            try:
                _, status, usage = os.wait4(self.pid, 0)
                self.cpu_s = usage.ru_utime + usage.ru_stime
            except ChildProcessError:
                pass
            os.close(self._r)
            self._r = -1


def start(preload=PRELOAD) -> Optional[Helper]:
    """Start the helper of this run (:func:`current` returns it) if :func:`enabled`, else None."""
    global _current
    if not enabled():
        return None
    try:
        _current = Helper(preload)
    except OSError:  # no fork possible (resource limits): draw everything here
        _current = None
    return _current


def current() -> Optional[Helper]:
    """The helper started by :func:`start` and not yet stopped, or None."""
    return _current


def stop(kill: bool = False) -> float:
    """Close the current helper (``kill``: without waiting for its current job); return its
    CPU seconds (0 if there was none)."""
    global _current
    h, _current = _current, None
    if h is None:
        return 0.0
    h.close(kill)
    return h.cpu_s
