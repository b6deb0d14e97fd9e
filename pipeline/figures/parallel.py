"""A second process that draws part of a run's figures on the second core (Speed, issue 17).

Why: the figures of the main job cost a fresh process about as much as its simulation:
importing matplotlib (a second or more on a slow CPU) and drawing four PNGs, then the
movie.  Done one after the other they add to the wall time; on a machine with two cores
they need not.

How: :func:`start` makes a :class:`concurrent.futures.ProcessPoolExecutor` of one worker
forked (``mp_context`` "fork") from the run's process *before* the simulation, so that the
child inherits everything imported so far (xarray included).  Its initializer imports
:data:`PRELOAD` (matplotlib, the figure modules) while the parent simulates.  A job is a
module-level function named by module and name, with picklable arguments (the dataset read
from the archive and an output directory, say); the worker runs it and returns its result or
the error's one-line description.  :meth:`Helper.result` returns the result, or raises
:class:`HelperFailed` (also when the worker died: the pool is then broken), after which the
caller draws those figures itself, in its own process, with the usual errors (a full disk,
say): the helper can make a run faster, never change what it writes or how it fails.  The
figures are the same bytes either way (``tests/pipeline/test_figures_parallel.py``).

The parent owns the child: the initializer makes the child ignore Ctrl-C (the parent
handles it), gives up its copies of the run-directory locks
(:func:`pipeline.runlock.forget_in_forked_child`) and ends it (``os._exit``) when the parent
dies (a thread waiting on ``multiprocessing.parent_process().sentinel``; a pool worker would
otherwise wait on its queue for ever).  :meth:`Helper.close` asks the child for its CPU time
and shuts the pool down; ``kill=True`` kills the child first (SIGKILL, by the pid
``multiprocessing.active_children()`` reported when the pool started it).

Used only where it can help and is safe: ``os.fork`` exists, this process may run on two
CPUs or more, no other thread is running (a fork copies only the calling thread; a lock
another thread held would stay locked in the child; the pool's own threads start after the
fork), and ``ELASTOCAP_FIGURE_HELPER`` is not ``0`` (``0`` draws every figure in the run's
own process).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
from typing import Any, Optional

#: what the child imports while the parent simulates (what the lamella figures need)
PRELOAD = ("matplotlib.figure", "matplotlib.backends.backend_agg", "matplotlib.collections",
           "matplotlib.colors", "matplotlib.ticker", "pipeline.figures.lamellae")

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


def _init(preload) -> None:
    """The child's initializer: locks, Ctrl-C, the parent's death, then ``preload``."""
    import multiprocessing
    from multiprocessing.connection import wait

    rl = sys.modules.get("pipeline.runlock")
    if rl is not None:  # not imported: this process holds no run directory
        rl.forget_in_forked_child()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    if parent is not None:
        def watch():
            wait([parent.sentinel])  # ready when the parent has ended
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="elastocap-helper-watch").start()
    for name in preload:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - a failed preload shows up (and is reported) in the job
            pass


def _run(module: str, func: str, args: tuple):
    """A job in the child: ("ok", value) or ("error", one line)."""
    try:
        return "ok", getattr(importlib.import_module(module), func)(*args)
    except BaseException as err:  # noqa: BLE001 - reported to the parent, which redraws
        return "error", f"{type(err).__name__}: {err}"


def _cpu_seconds() -> float:
    """The child's CPU time so far (user + system)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


class Helper:
    """A forked worker that runs figure jobs (see the module docstring)."""

    def __init__(self, preload=PRELOAD):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        before = {p.pid for p in multiprocessing.active_children()}
        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("fork"),
                                         initializer=_init, initargs=(tuple(preload),))
        self._jobs: list = []
        self._submit(os.getpid)  # forks the worker now (the pool starts it on the first job)
        self._jobs.clear()
        mine = [p.pid for p in multiprocessing.active_children() if p.pid not in before]
        self.pid = mine[0] if mine else None
        self._open = True
        self.cpu_s = 0.0  #: the child's CPU time (user + system), known after close()

    def _submit(self, fn, *args) -> None:
        try:
            self._jobs.append(self._pool.submit(fn, *args))
        except Exception as err:  # noqa: BLE001 - a broken or shut-down pool
            self._jobs.append(f"the helper is gone ({type(err).__name__}: {err})")

    def submit(self, module: str, func: str, *args) -> None:
        """Ask the child to run ``module.func(*args)`` (results come back in order: :meth:`result`).
        The pool pickles and sends the job from its own thread: this process goes on at once."""
        if not self._open:
            raise HelperFailed("the helper is closed")
        self._submit(_run, module, func, args)

    def result(self) -> Any:
        """The value of the oldest submitted job; HelperFailed if it failed or the child died."""
        if not self._jobs:
            raise HelperFailed("no job was submitted")
        job = self._jobs.pop(0)
        if isinstance(job, str):
            raise HelperFailed(job)
        try:
            status, value = job.result()
        except Exception as err:  # noqa: BLE001 - BrokenProcessPool, an unpicklable job or result
            raise HelperFailed(f"the helper ended without an answer ({type(err).__name__}: {err})") from None
        if status != "ok":
            raise HelperFailed(value)
        return value

    def close(self, kill: bool = False) -> None:
        """End the child (``kill``: at once, with SIGKILL, not after its current job; else after
        asking it for its CPU time) and shut the pool down; idempotent."""
        if not self._open:
            return
        self._open = False
        if kill and self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        elif not kill:
            self._jobs.clear()
            self._submit(_cpu_seconds)
            try:
                self.cpu_s = float(self._jobs.pop().result())
            except Exception:  # noqa: BLE001 - the child is gone: no CPU time to report
                self.cpu_s = 0.0
        self._pool.shutdown(wait=True, cancel_futures=True)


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
