"""Parsing of the map options ``--range``, ``--fixed``, ``--grid`` and ``--ic`` (values in rad and rad/s;
``pi`` multiples allowed). Each parser raises ``ValueError`` naming its option."""

from __future__ import annotations

import math
import re
from typing import Sequence

from furuta_jax.model import paper

__all__ = ["AXIS_NAMES", "MAX_STATE", "parse_number", "parse_ranges", "parse_fixed", "parse_grid", "parse_ic"]

AXIS_NAMES = ("phi1", "phi1dot", "phi2", "phi2dot")
"""The four initial states a map can span (rad, rad/s), in state order."""
MAX_STATE = 1e6
"""Largest magnitude of a map's range ends and fixed states (rad, rad/s): far beyond any basin, and
``hi - lo`` of the grid stays a finite float."""

_PI_RE = re.compile(r"^([+-]?)(\d*\.?\d*(?:e[+-]?\d+)?)\s*\*?\s*pi(?:\s*/\s*(\d*\.?\d+))?$", re.IGNORECASE)


def parse_number(text: str, option: str) -> float:
    """A finite float from ``text``; also accepts multiples of pi: ``pi``, ``-pi/2``, ``0.5pi``, ``2*pi/3``."""
    s = str(text).strip()
    try:
        value = float(s)
    except ValueError:
        m = _PI_RE.match(s)
        if not m:
            raise ValueError(f"{option}: {text!r} is not a number (use e.g. 1.2, -pi/2, 0.5pi)") from None
        sign, factor, div = m.groups()
        try:
            value = (-1.0 if sign == "-" else 1.0) * (float(factor) if factor else 1.0) * math.pi
            divisor = float(div) if div else None
        except ValueError:  # a lone "." before pi
            raise ValueError(f"{option}: {text!r} is not a number (use e.g. 1.2, -pi/2, 0.5pi)") from None
        if divisor is not None:
            if divisor == 0:
                raise ValueError(f"{option}: {text!r} divides by zero")
            value /= divisor
    if not math.isfinite(value):
        raise ValueError(f"{option}: {text!r} is not finite")
    return value


def _split_assignment(item: str, option: str) -> tuple[str, str]:
    if "=" not in item:
        raise ValueError(f"{option}: expected NAME=VALUE with NAME in {list(AXIS_NAMES)}; got {item!r}")
    name, value = (s.strip() for s in item.split("=", 1))
    if name not in AXIS_NAMES:
        raise ValueError(f"{option}: unknown state {name!r}; allowed: {list(AXIS_NAMES)}")
    return name, value


def parse_ranges(items: Sequence[str] | None, option: str = "--range") -> dict[str, tuple[float, float]]:
    """``["phi2=-pi/2:pi/2", "phi2dot=-8:8"]`` -> ``{"phi2": (lo, hi), ...}`` (ValueError naming ``option``)."""
    out: dict[str, tuple[float, float]] = {}
    for item in items or ():
        name, value = _split_assignment(item, option)
        if value.count(":") != 1:
            raise ValueError(f"{option}: expected {name}=LO:HI; got {item!r}")
        lo, hi = (parse_number(v, option) for v in value.split(":"))
        if name in out:
            raise ValueError(f"{option}: {name} is given twice; give each axis's range once")
        out[name] = (lo, hi)
    return out


def parse_fixed(items: Sequence[str] | None, option: str = "--fixed") -> dict[str, float]:
    """``["phi1=1.1"]`` -> ``{"phi1": 1.1}``: values of the states that are not map axes."""
    out = {}
    for item in items or ():
        name, value = _split_assignment(item, option)
        if name in out:
            raise ValueError(f"{option}: {name} is given twice; give each state's value once")
        out[name] = parse_number(value, option)
    return out


def parse_grid(text: str, option: str = "--grid") -> int | tuple[int, int]:
    """``"128"`` -> 128, ``"64,32"`` -> (64, 32) (nx, ny); the range check is in ``MapSpec.validate``."""
    parts = str(text).split(",")
    try:
        values = [int(p.strip()) for p in parts]
    except ValueError:
        raise ValueError(f"{option}: expected N or NX,NY (integers >= 2); got {text!r}") from None
    if len(values) == 1:
        return values[0]
    if len(values) == 2:
        return (values[0], values[1])
    raise ValueError(f"{option}: expected N or NX,NY (integers >= 2); got {text!r}")


def parse_ic(text: str, option: str = "--ic") -> tuple[float, float, float, float]:
    """``"IC1"``, ``"IC2"`` (the paper's) or four comma-separated numbers phi1,phi1dot,phi2,phi2dot."""
    key = str(text).strip().upper().replace("-", "").replace("(", "").replace(")", "")
    if key in paper.INITIAL_CONDITIONS:
        return tuple(float(v) for v in paper.INITIAL_CONDITIONS[key])
    parts = [p for p in str(text).split(",")]
    if len(parts) != 4:
        raise ValueError(f"{option}: expected IC1, IC2 or 4 comma-separated numbers phi1,phi1dot,phi2,phi2dot; got {text!r}")
    return tuple(parse_number(p, option) for p in parts)


# ----------------------------------------------------------------------------- spec
