"""Markdown tables that render: cells are escaped so that a ``|`` never splits a row.

GitHub-flavoured Markdown splits a table row at every unescaped ``|``, inside inline
code too, so a cell such as ``|phi2|`` must be written ``\\|phi2\\|``.
"""

from __future__ import annotations

import re
from typing import Any, Iterable, Sequence

__all__ = ["EMPTY", "cell", "table"]

EMPTY = "\u2014"
"""What a ``None`` cell renders as (an em dash)."""

_UNESCAPED_PIPE = re.compile(r"(?<!\\)\|")


def cell(value: Any) -> str:
    """One cell's text: ``None`` -> :data:`EMPTY`, ``|`` -> ``\\|``, line breaks -> spaces.

    A ``|`` that is already escaped (``\\|``) is left as it is.
    """
    if value is None:
        return EMPTY
    text = " ".join(str(value).splitlines())
    return _UNESCAPED_PIPE.sub(r"\\|", text)


def table(header: Sequence[Any], rows: Iterable[Sequence[Any]]) -> str:
    """A Markdown table (no trailing newline) from a header and rows of cells.

    Cells go through :func:`cell`; numbers are written with ``str``, so format them
    first for a fixed precision. Every row must have as many cells as the header
    (``ValueError`` otherwise).
    """
    header = list(header)
    if not header:
        raise ValueError("table: the header needs at least one column")
    lines = ["| " + " | ".join(cell(c) for c in header) + " |", "|" + "---|" * len(header)]
    for i, row in enumerate(rows):
        row = list(row)
        if len(row) != len(header):
            raise ValueError(f"table: row {i} has {len(row)} cells, the header {len(header)}")
        lines.append("| " + " | ".join(cell(c) for c in row) + " |")
    return "\n".join(lines)
