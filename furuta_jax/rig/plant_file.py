"""Plant files (``--plant FILE.json``): a plant and its joint friction, e.g. identified from a rig's data.

A plant file is a JSON object; ``furuta-jax identify`` writes one (``DIR/plant.json``) and every
command reads it with ``--plant FILE``. Only two keys are needed::

    {"params": {"m2": 0.024, "l1": 0.085, "l2": 0.0645, "J1": 2.29e-4, "J2": 3.33e-5, "g": 9.81},
     "friction": {"b1": 1e-3, "tau_c1": 0.0, "b2": 5e-5, "tau_c2": 0.0},
     "preset": "qube_servo2"}

- ``params`` (required): the fields of :class:`~furuta_jax.model.params.FurutaParams` in SI
  units (kg, m, m, kg m^2, kg m^2, m/s^2; ``g`` optional, default 9.81).
- ``friction`` (optional, default none): viscous ``b1``, ``b2`` (N m s/rad) and Coulomb
  ``tau_c1``, ``tau_c2`` (N m) of :class:`~furuta_jax.rig.friction.Friction`, each >= 0 (missing
  keys: 0); the Coulomb smoothing ``eps`` (rad/s), if given, must be the simulator's
  :data:`~furuta_jax.rig.friction.COULOMB_EPS`.
- ``preset`` (optional): the rig the plant belongs to; its motor, encoder and sample period are
  used (as with ``--preset``), the plant and friction are the file's.

Other keys (standard errors, the fit's report) are kept for people and ignored here. A plant
file acts like a preset whose plant and friction are the file's: the controllers are
redesigned for it (:func:`~furuta_jax.rig.presets.design_options`).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Mapping

from furuta_jax.rig.friction import COULOMB_EPS

__all__ = ["PLANT_KIND", "FRICTION_KEYS", "read_plant_file", "read_plant", "plant_file_object", "is_plant_file"]

PLANT_KIND = "furuta-jax plant"
"""The ``kind`` written into plant files (not required when reading)."""
FRICTION_KEYS = ("b1", "tau_c1", "b2", "tau_c2")
"""The friction coefficients of a plant file, in the order of ``--friction B1,TC1,B2,TC2``."""
_PARAM_KEYS = ("m2", "l1", "l2", "J1", "J2", "g")


def is_plant_file(name: str) -> bool:
    """Whether a ``--preset``-style name is a plant file's path (it ends in ``.json``)."""
    return isinstance(name, str) and name.lower().endswith(".json")


def _number(where: str, key: str, value: Any, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (value <= 0 if positive else value < 0):
        raise ValueError(f"{where}: {key} must be a finite number {'> 0' if positive else '>= 0'}; got {value!r}")
    return float(value)


def read_plant_file(path: str) -> dict[str, Any]:
    """The checked contents of a plant file: ``{"params": {m2, l1, l2, J1, J2, g}, "friction": (b1, tau_c1, b2,
    tau_c2), "preset": name or None}``. ``ValueError`` starting with ``--plant: PATH:`` names the problem."""
    where = f"--plant: {path}"
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f, parse_constant=lambda token: _refuse(where, token))
    except FileNotFoundError:
        raise ValueError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"{where}: is a folder; expected a plant file such as DIR/plant.json") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{where}: not valid JSON ({' '.join(str(e).split())})") from None
    except RecursionError:
        raise ValueError(f"{where}: nested too deeply") from None
    except OSError as e:
        raise ValueError(f"{where}: cannot be read ({e.strerror or e})") from None
    if not isinstance(data, Mapping) or not isinstance(data.get("params"), Mapping):
        raise ValueError(f'{where}: must be an object with "params": {{"m2", "l1", "l2", "J1", "J2"}} (SI units)')
    params = data["params"]
    unknown = sorted(set(params) - set(_PARAM_KEYS))
    missing = [k for k in _PARAM_KEYS[:5] if k not in params]
    if unknown or missing:
        raise ValueError(f"{where}: params needs the keys {list(_PARAM_KEYS[:5])} (and optionally g); "
                         f"{'missing ' + str(missing) if missing else 'unknown ' + str(unknown)}")
    out_params = {k: _number(where, f"params.{k}", params.get(k, 9.81), positive=True) for k in _PARAM_KEYS}
    friction = data.get("friction") or {}
    if not isinstance(friction, Mapping):
        raise ValueError(f'{where}: friction must be an object with the keys {list(FRICTION_KEYS)} (and optionally eps)')
    unknown = sorted(set(friction) - set(FRICTION_KEYS) - {"eps"})
    if unknown:
        raise ValueError(f"{where}: friction has unknown key(s) {unknown}; allowed: {list(FRICTION_KEYS)}, eps")
    if "eps" in friction and not (isinstance(friction["eps"], (int, float)) and math.isclose(friction["eps"], COULOMB_EPS)):
        raise ValueError(f"{where}: friction.eps must be the simulator's Coulomb smoothing {COULOMB_EPS} rad/s; "
                         f"got {friction['eps']!r}")
    coefficients = tuple(_number(where, f"friction.{k}", friction.get(k, 0.0), positive=False) for k in FRICTION_KEYS)
    base = data.get("preset")
    if base is not None and (not isinstance(base, str) or is_plant_file(base)):
        raise ValueError(f'{where}: preset must be the name of a rig preset or null; got {base!r}')
    return {"params": out_params, "friction": coefficients, "preset": base}


def _refuse(where: str, token: str):
    raise ValueError(f"{where}: {token} is not a number JSON allows")


def plant_file_object(params: Mapping[str, float], friction: Mapping[str, float], *, preset: str | None = None,
                      **extra: Any) -> dict[str, Any]:
    """The JSON object of a plant file (``params``: FurutaParams fields, ``friction``: the four
    coefficients; ``extra``: further keys for people, e.g. standard errors)."""
    return {"kind": PLANT_KIND, "preset": preset,
            "params": {k: float(params[k]) for k in _PARAM_KEYS if k in params},
            "friction": {**{k: float(friction.get(k, 0.0)) for k in FRICTION_KEYS}, "eps": COULOMB_EPS}, **extra}


def file_stamp(path: str) -> tuple:
    """(real path, modification time, size) of a file, so caches see a rewritten plant file."""
    try:
        st = os.stat(path)
        return os.path.realpath(path), st.st_mtime_ns, st.st_size
    except OSError:
        return os.path.realpath(path), None, None


def read_plant(path: str, where: str = "--plant"):
    """(:class:`~furuta_jax.model.params.FurutaParams`, :class:`~furuta_jax.rig.friction.Friction` or ``None``
    when the file has no friction) of the plant file ``path`` (:func:`read_plant_file`); ``ValueError`` names
    ``where``."""
    from furuta_jax.model.params import FurutaParams
    from furuta_jax.rig.friction import Friction

    try:
        data = read_plant_file(path)
    except ValueError as e:
        raise ValueError(str(e).replace("--plant", where, 1)) from None
    try:
        plant = FurutaParams(**data["params"])
    except ValueError as e:
        raise ValueError(f"{where}: {path}: {e}") from None
    friction = data["friction"]
    return plant, (Friction(**dict(zip(FRICTION_KEYS, friction))) if any(friction) else None)
