"""Integers beyond the range of floating-point numbers in a settings file, found before any use.

JSON and TOML allow integers of any size; every number this package reads becomes a float, and
``float(10**400)`` raises ``OverflowError`` (a 5000-digit one already fails in the parser, past
Python's digit limit). :func:`parse_int` (a ``json.loads`` hook) keeps such a token as a
:class:`HugeInt` marker and :func:`check_numbers` names the first one by its place in the file.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["HugeInt", "parse_int", "huge_field", "check_numbers"]

_FLOAT_MAX = sys.float_info.max


class HugeInt(str):
    """The text of an integer too large for a float (it never reaches the settings)."""


def parse_int(token: str):
    """``int(token)``, or a :class:`HugeInt` where the integer is beyond float range."""
    if len(token.lstrip("-")) > 309:  # more digits than any float: do not convert (Python caps 4300)
        return HugeInt(token)
    value = int(token)
    return HugeInt(token) if abs(value) > _FLOAT_MAX else value


def _too_big(value: Any) -> bool:
    if isinstance(value, HugeInt):
        return True
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) > _FLOAT_MAX


def huge_field(data: Any, where: str = "") -> str | None:
    """The place (``cases[3].ic[0]``, ``p1``) of the first integer beyond float range in ``data``, or None."""
    stack = [(where, data)]
    while stack:
        place, value = stack.pop()
        if _too_big(value):
            return place or "the top-level value"
        if isinstance(value, dict):
            stack.extend((f"{place}.{k}" if place else str(k), v) for k, v in reversed(list(value.items())))
        elif isinstance(value, list):
            stack.extend((f"{place}[{i}]", v) for i, v in reversed(list(enumerate(value))))
    return None


def check_numbers(data: Any, what: str, path) -> None:
    """Raise ``ValueError`` naming ``what``, the file and the field of an integer beyond float range."""
    field = huge_field(data)
    if field is not None:
        raise ValueError(f"{what}: {path}: {field} is an integer too large for a floating-point number "
                         f"(at most {_FLOAT_MAX:.3g} in magnitude)")
