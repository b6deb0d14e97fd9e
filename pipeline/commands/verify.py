"""``python -m pipeline verify ARCHIVE... [--rerun] [--rtol R] [--atol A]``: check archives.

For each archive: read every variable of every group in full (HDF5 verifies each chunk's
fletcher32 checksum), recompute the SHA-256 content hash of the data of all groups and the
hash of all attributes and compare them with the stored ones (an elastocap archive without
them is not OK); with ``--rerun``, run the embedded configuration again in a temporary
directory and compare the data (identical by default; within ``--rtol``/``--atol`` if given).

One line per archive: ``OK``, ``CORRUPT``, ``MISMATCH`` or ``UNREADABLE``, the path and the
reason.  Exit status: 0 all intact, 1 corruption or a rerun mismatch, 2 an unreadable file,
not an archive, a rerun that cannot be done, or bad usage (the highest over the archives).
"""

from __future__ import annotations

import argparse
import sys

from pipeline.errors import ConfigError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2, no usage dump
        raise ConfigError(f"verify: {message}; usage: python -m pipeline verify ARCHIVE... "
                          "[--rerun] [--rtol R] [--atol A]")


def _tolerance(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not x >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return x


def main(argv: list[str]) -> int:
    from pipeline.integrity import verify

    p = _Parser(prog="python -m pipeline verify", description=__doc__.split("\n\n")[1])
    p.add_argument("archives", nargs="*", metavar="ARCHIVE")
    p.add_argument("--rerun", action="store_true", help="run the embedded configuration again and compare")
    p.add_argument("--rtol", type=_tolerance, default=0.0, help="relative tolerance of --rerun (default: exact)")
    p.add_argument("--atol", type=_tolerance, default=0.0, help="absolute tolerance of --rerun (default: exact)")
    args = p.parse_args(argv)
    if not args.archives:
        raise ConfigError("verify: no archive given; usage: python -m pipeline verify ARCHIVE... [--rerun]")
    worst = 0
    for a in args.archives:
        v = verify(a, rerun=args.rerun, rtol=args.rtol, atol=args.atol)
        print(v.line(), file=sys.stdout if v.status == 0 else sys.stderr)
        worst = max(worst, v.status)
    return worst
