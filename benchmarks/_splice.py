"""Write a generated block into a markdown file between BEGIN/END markers (used by benchmarks)."""

from __future__ import annotations

from pathlib import Path


def splice(path: str | Path, name: str, text: str) -> None:
    """Replace the block ``<!-- BEGIN GENERATED: name -->`` ... ``<!-- END GENERATED: name -->``."""
    path = Path(path)
    begin, end = f"<!-- BEGIN GENERATED: {name} -->", f"<!-- END GENERATED: {name} -->"
    src = path.read_text()
    if begin not in src or end not in src:
        raise SystemExit(f"{path}: no markers {begin!r} ... {end!r}")
    head, rest = src.split(begin, 1)
    _, tail = rest.split(end, 1)
    path.write_text(f"{head}{begin}\n{text.rstrip()}\n{end}{tail}")


def emit(text: str, path: str | Path | None, name: str) -> None:
    """Print a generated block, and splice it into ``path`` as block ``name`` when ``path`` is
    given (the ``--readme`` / ``--doc`` option of a benchmark)."""
    print(text)
    if path:
        splice(path, name, text)
