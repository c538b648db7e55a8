"""Number formatting shared by the report's sections."""

from __future__ import annotations


def num(x, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits; ``-`` for a missing value, strings as they are."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def mmm(d, scale: float = 1.0, digits: int = 3) -> str:
    """A timing summary ``{"median", "min", "max"}`` as ``median (min-max)``, times ``scale``."""
    if not d:
        return "-"
    return f"{num(d['median'] * scale, digits)} ({num(d['min'] * scale, digits)}-{num(d['max'] * scale, digits)})"
