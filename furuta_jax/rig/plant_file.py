"""A plant file (``--plant FILE.json``): the plant's parameters and, optionally, its joint friction.

JSON object with the :class:`~furuta_jax.model.params.FurutaParams` fields m2 (kg), l1 (m),
l2 (m), J1 (kg m^2), J2 (kg m^2) and optionally g (m/s^2), at the top level or under
``"params"``; friction optionally under ``"friction"`` as {"b1" (N m s/rad), "tau_c1" (N m),
"b2", "tau_c2"} (missing coefficients: 0). Other keys (standard errors, a fit's report) are
ignored, so a fitted plant's file can be passed as it is.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from furuta_jax.model.params import FurutaParams
from furuta_jax.rig.friction import Friction

__all__ = ["plant_from_mapping", "read_plant"]

_FIELDS = ("m2", "l1", "l2", "J1", "J2")
_FRICTION = ("b1", "tau_c1", "b2", "tau_c2")


def _value(where: str, key: str, v: Any) -> float:
    if isinstance(v, Mapping) and "value" in v:  # {"value": x, "std_error": s}
        v = v["value"]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise ValueError(f"{where}: {key} must be a finite number; got {v!r}")
    return float(v)


def plant_from_mapping(data: Any, where: str = "--plant") -> tuple[FurutaParams, Friction | None]:
    """(plant, friction or ``None``) of a plant file's contents; ``ValueError`` names ``where`` and the key."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: must hold a JSON object with {list(_FIELDS)}")
    params = data.get("params", data)
    if not isinstance(params, Mapping):
        raise ValueError(f"{where}: params must be an object with {list(_FIELDS)}")
    missing = [k for k in _FIELDS if k not in params]
    if missing:
        raise ValueError(f"{where}: missing plant field(s) {missing}; a plant file holds {list(_FIELDS)} (SI units)")
    values = {k: _value(where, k, params[k]) for k in _FIELDS + ("g",) if k in params}
    try:
        plant = FurutaParams(**values)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    friction = data.get("friction")
    if friction is None:
        return plant, None
    if not isinstance(friction, Mapping):
        raise ValueError(f"{where}: friction must be an object with {list(_FRICTION)}")
    unknown = sorted(set(friction) - set(_FRICTION) - {"eps"})
    if unknown:
        raise ValueError(f"{where}: unknown friction key(s) {unknown}; allowed: {list(_FRICTION)}")
    try:
        return plant, Friction(**{k: _value(where, k, friction[k]) for k in friction})
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def read_plant(path, where: str = "--plant") -> tuple[FurutaParams, Friction | None]:
    """:func:`plant_from_mapping` of the JSON file ``path``."""
    import json

    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except OSError as e:
        raise ValueError(f"{where}: {path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{where}: {path}: not valid JSON ({e})") from None
    return plant_from_mapping(data, f"{where} {path}")
