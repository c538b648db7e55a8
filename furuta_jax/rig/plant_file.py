"""A plant file (``--plant FILE.json``): the plant's parameters and, optionally, its joint friction and rig.

JSON object with the :class:`~furuta_jax.model.params.FurutaParams` fields m2 (kg), l1 (m),
l2 (m), J1 (kg m^2), J2 (kg m^2) and optionally g (m/s^2), at the top level or under
``"params"``; friction optionally under ``"friction"`` as {"b1" (N m s/rad), "tau_c1" (N m),
"b2", "tau_c2"} (missing coefficients: 0; the Coulomb smoothing ``eps``, if given, must be the
simulator's :data:`~furuta_jax.rig.friction.COULOMB_EPS` where a command simulates the file);
optionally ``"preset"``: the rig the plant belongs to, whose motor, encoder and sample period are
used (as with ``--preset``; the plant and friction are the file's). Other keys (standard errors,
a fit's report) are ignored, so a fitted plant's file (``furuta-jax identify`` writes
``DIR/plant.json``) can be passed as it is::

    {"params": {"m2": 0.024, "l1": 0.085, "l2": 0.0645, "J1": 2.29e-4, "J2": 3.33e-5, "g": 9.81},
     "friction": {"b1": 1e-3, "tau_c1": 0.0, "b2": 5e-5, "tau_c2": 0.0},
     "preset": "qube_servo2"}

In the simulating commands a plant file acts like a preset whose plant and friction are the
file's: the controllers are redesigned for it (:func:`~furuta_jax.rig.presets.design_options`).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from furuta_jax.model.params import FurutaParams
from furuta_jax.rig.friction import COULOMB_EPS, Friction

__all__ = ["plant_from_mapping", "read_plant", "read_plant_file", "plant_file_object", "is_plant_file", "PLANT_KIND",
           "FRICTION_KEYS"]

_FIELDS = ("m2", "l1", "l2", "J1", "J2")
_FRICTION = ("b1", "tau_c1", "b2", "tau_c2")
PLANT_KIND = "furuta-jax plant"
"""The ``kind`` written into plant files (not required when reading)."""
FRICTION_KEYS = _FRICTION
"""The friction coefficients of a plant file, in the order of ``--friction B1,TC1,B2,TC2``."""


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


def is_plant_file(name: str) -> bool:
    """Whether a ``--preset``-style name is a plant file's path (it ends in ``.json``)."""
    return isinstance(name, str) and name.lower().endswith(".json")


def read_plant_file(path: str) -> dict[str, Any]:
    """A plant file as a simulating command uses it: ``{"params": {m2, l1, l2, J1, J2, g}, "friction": (b1, tau_c1,
    b2, tau_c2), "preset": name or None}`` (:func:`read_plant`'s rules, and the simulator's Coulomb smoothing);
    ``ValueError`` starting with ``--plant PATH:`` names the problem."""
    import json

    where = f"--plant {path}"
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except IsADirectoryError:
        raise ValueError(f"{where}: is a folder; expected a plant file such as DIR/plant.json") from None
    except OSError as e:
        raise ValueError(f"{where}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{where}: not valid JSON ({' '.join(str(e).split())})") from None
    except RecursionError:
        raise ValueError(f"{where}: nested too deeply") from None
    plant, friction = plant_from_mapping(data, where)
    friction = Friction() if friction is None else friction
    if not np.isclose(float(friction.eps), COULOMB_EPS):
        raise ValueError(f"{where}: friction.eps must be the simulator's Coulomb smoothing {COULOMB_EPS} rad/s; "
                         f"got {friction.eps!r}")
    base = data.get("preset")
    if base is not None and (not isinstance(base, str) or is_plant_file(base)):
        raise ValueError(f"{where}: preset must be the name of a rig preset or null; got {base!r}")
    return {"params": plant.as_dict(), "friction": tuple(float(getattr(friction, k)) for k in _FRICTION), "preset": base}


def plant_file_object(params: Mapping[str, float], friction: Mapping[str, float], *, preset: str | None = None,
                      **extra: Any) -> dict[str, Any]:
    """The JSON object of a plant file (``params``: FurutaParams fields, ``friction``: the four
    coefficients; ``extra``: further keys for people, e.g. standard errors)."""
    return {"kind": PLANT_KIND, "preset": preset,
            "params": {k: float(params[k]) for k in _FIELDS + ("g",) if k in params},
            "friction": {**{k: float(friction.get(k, 0.0)) for k in _FRICTION}, "eps": COULOMB_EPS}, **extra}


def file_stamp(path: str) -> tuple:
    """(real path, modification time, size) of a file, so caches see a rewritten plant file."""
    import os

    try:
        st = os.stat(path)
        return os.path.realpath(path), st.st_mtime_ns, st.st_size
    except OSError:
        return os.path.realpath(path), None, None
