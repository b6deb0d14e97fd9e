"""Sub-command help as plain text: the module docstrings are reST, a terminal is not."""

from __future__ import annotations

import re


def plain(doc: str | None) -> str:
    """``x`` -> x, :func:`pipeline.x` -> pipeline.x, for printing a docstring on a terminal."""
    text = (doc or "").strip()
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text)
    return text.replace("``", "")
