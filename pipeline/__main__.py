"""Command line: ``python -m pipeline COMMAND [args]`` (see ``python -m pipeline --help``)."""

from __future__ import annotations

import importlib
import sys


def _usage() -> str:
    from pipeline.commands import COMMANDS

    lines = ["usage: python -m pipeline COMMAND [args]", "", "commands:"]
    lines += [f"  {name:9s} {text}" for name, text in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from pipeline.commands import COMMANDS
    from pipeline.errors import PipelineError

    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    cmd, rest = argv[0], argv[1:]
    import pipeline

    pipeline.COMMAND_ARGV = list(argv)  # the provenance's pasteable command (pipeline.archive.command_line)
    if cmd not in COMMANDS:
        print(f"error: unknown command {cmd!r}; expected one of: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    try:
        mod = importlib.import_module(f"pipeline.commands.{cmd}")
    except ModuleNotFoundError as err:
        if err.name == f"pipeline.commands.{cmd}":
            print(f"error: command {cmd!r} is not implemented yet", file=sys.stderr)
            return 2
        raise
    try:
        return int(mod.main(rest) or 0)
    except PipelineError as err:
        print(f"error: {err}", file=sys.stderr)
        return err.exit_status
    except KeyboardInterrupt as err:
        # Reliability: a run says what it kept (pipeline.checkpoint.RunInterrupted).
        kept = str(err) or ("archives already written are complete, nothing partial was kept")
        print(f"interrupted: stopped by the user (Ctrl-C); {kept}", file=sys.stderr)
        return 130


def _exit_now(status: int) -> None:
    """Speed (issue 17): end this process without the interpreter's teardown when nothing is
    left that needs it.

    Freeing the modules of a run (numpy, scipy, xarray, pandas, Pillow, Hydra, ...) object by
    object costs a fresh ``run`` about half a second after its work is done and its files
    are closed.  Done only after ``main`` returned (an exception or ``SystemExit`` takes the
    ordinary way), when no other thread and no child process is alive (the figure helper has
    been shut down: nothing is left for the exit handlers of ``concurrent.futures`` and
    ``multiprocessing`` to join); the log handlers are shut down (``logging``'s exit handler)
    and stdout and stderr flushed first.  The other exit handlers skipped free memory
    (Pillow's cache) or close files xarray still holds open (a run's archive is closed once
    written and once read back); our code registers none, and every temporary directory of
    a run is a ``with`` block, removed before this point.
    ``ELASTOCAP_FAST_EXIT=0`` exits the ordinary way, and so does a flush that fails (a
    closed pipe).
    """
    import os

    if os.environ.get("ELASTOCAP_FAST_EXIT", "1").strip() == "0":
        return
    import threading

    mp = sys.modules.get("multiprocessing")
    if threading.active_count() != 1 or (mp is not None and mp.active_children()):
        return
    import logging

    logging.shutdown()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        return
    os._exit(status)


if __name__ == "__main__":
    _status = main()
    _exit_now(int(_status or 0))
    sys.exit(_status)
