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


if __name__ == "__main__":
    sys.exit(main())
