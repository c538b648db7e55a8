"""Gains files: one JSON object that names a controller and its gains, read alike by every command.

A gains file (``--gains FILE`` on evaluate, map and animate) is any of

- a GAINS.json: ``{"controller": NAME, ...}`` with the keys that apply to NAME
  (:data:`KEYS_BY_CONTROLLER`; a user-registered law takes its registry options); every gain
  not given takes the design's value: the paper's, or with ``--preset`` the preset's redesign;
- a tuning result (``tuned.json``, or a copy under ``experiments/results/``): its gains at the
  top level, its Omega, assignment, compensation and sliding surface from its ``config``; every
  other key is the tuner's record and is ignored;
- an ``evaluate`` output (OUT.json): the resolved gains it wrote (``resolved.gains``).

:func:`resolved_gains` turns a controller back into a GAINS.json object, so what a command ran
can be passed to the next one.
"""

from __future__ import annotations

import reprlib
from typing import Any, Mapping

import numpy as np

from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
from furuta_jax.controllers.observer import ASSIGNMENTS
from furuta_jax.controllers.registry import SWING_UP_OPTIONS, controller_entry, controller_names, make_controller
from furuta_jax.model import paper
from furuta_jax.model.params import FurutaParams

__all__ = ["GAIN_NAMES", "KEYS_BY_CONTROLLER", "METADATA_KEYS", "gains_from_file", "controller_from_gains",
           "resolved_gains", "gains_controller_name"]

GAIN_NAMES = ("p1", "p2", "p3", "p4", "c1", "c2", "gamma")
"""The NDO-SMC's gains: observer gains p1..p4, switching gains c1, c2, exponent gamma."""
_NDO_KEYS = GAIN_NAMES + ("K", "Omega", "assignment", "compensation")
KEYS_BY_CONTROLLER = {
    "ndo_smc": _NDO_KEYS,
    "coupled_smc": (),
    "lqr": ("K",),
    "swing_up": _NDO_KEYS + SWING_UP_OPTIONS,
}
"""Gains-file keys (besides ``controller``) of each built-in controller."""
METADATA_KEYS = ("history", "train", "heldout", "config", "schema_version", "furuta_jax_version", "resolved")
"""Keys of a GAINS.json that describe where it came from; ignored."""
_FROM_TUNING_CONFIG = ("Omega", "assignment", "compensation", "K")


def _show(value: Any) -> str:
    return reprlib.repr(value)


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number; got {_show(value)}")
    out = float(value)
    if not np.isfinite(out):
        raise ValueError(f"{name} must be finite; got {_show(value)}")
    return out


def _surface(value: Any):
    if isinstance(value, str):
        if value not in ("printed", "lqr"):
            raise ValueError(f"K must be 4 numbers, 'printed' or 'lqr'; got {_show(value)}")
        return value
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise ValueError(f"K must be a list of 4 numbers, 'printed' or 'lqr'; got {_show(value)}")
    return np.array([_number(f"K[{i}]", v) for i, v in enumerate(value)])


def _is_tuning_result(data: Mapping) -> bool:
    return "history" in data or (isinstance(data.get("config"), Mapping) and "tune" in data["config"])


def gains_from_file(data: Any) -> dict[str, Any]:
    """The GAINS.json object of a gains file's contents (see the module docstring)."""
    if not isinstance(data, Mapping):
        raise ValueError("a gains file must hold a JSON object")
    if isinstance(data.get("resolved"), Mapping) and "results" in data:  # an evaluate output
        data = data["resolved"].get("gains")
        if not isinstance(data, Mapping):
            raise ValueError("this evaluate output holds no resolved gains (a user-registered controller)")
        return dict(data)
    if _is_tuning_result(data):
        config = data.get("config") if isinstance(data.get("config"), Mapping) else {}
        out = {k: data[k] for k in ("controller",) + _NDO_KEYS + SWING_UP_OPTIONS if k in data}
        out.update({k: config[k] for k in _FROM_TUNING_CONFIG if k in config and k not in out})
        return out
    return {k: v for k, v in data.items() if k not in METADATA_KEYS}


def gains_controller_name(data: Any) -> str:
    """The controller a gains file names (``"ndo_smc"`` when it names none)."""
    name = gains_from_file(data).get("controller", "ndo_smc")
    if not isinstance(name, str) or name not in controller_names():
        raise ValueError(f"controller must be one of {list(controller_names())}; got {_show(name)}")
    return name


def controller_from_gains(gains: Mapping[str, Any], nominal: FurutaParams | None = None, *, preset: str | None = None):
    """The controller of a gains file (see the module docstring); ``nominal``: the plant the coupled
    SMC and the swing-up law are built on, and the preset's redesign is made on; ``preset``: its
    redesign fills the gains not given.

    Raises ``ValueError`` naming the first key that is unknown, does not apply or is out of range.
    """
    from furuta_jax.rig.presets import design_options, make_controller as design

    data = gains_from_file(gains)
    kind = gains_controller_name(data)
    if kind not in KEYS_BY_CONTROLLER:  # registered by the user: the file holds its factory's options
        options = {k: v for k, v in data.items() if k != "controller"}
        return make_controller(kind, **options)
    allowed = KEYS_BY_CONTROLLER[kind]
    known = set(_NDO_KEYS) | set(SWING_UP_OPTIONS)
    unknown = sorted(str(k) for k in set(data) - known - {"controller"})
    if unknown:
        raise ValueError(f"unknown key(s) {unknown}; allowed: {['controller', *sorted(known)]} "
                         f"(+ the metadata keys {list(METADATA_KEYS)})")
    foreign = sorted(k for k in data if k not in allowed and k != "controller")
    if foreign:
        raise ValueError(f"key(s) {foreign} do not apply to the {kind} controller; it takes "
                         f"{list(allowed) if allowed else 'no gains (the paper design)'}")
    K = _surface(data["K"]) if "K" in data else None
    if kind == "coupled_smc":
        return design(kind, preset, nominal, params=nominal)
    if kind == "lqr":
        if isinstance(K, str):
            raise ValueError("K of the lqr controller must be 4 numbers (default: K_LQR)")
        return design(kind, preset, nominal, K=K)
    for key, choices in (("assignment", ASSIGNMENTS), ("compensation", COMPENSATIONS)):
        if key in data and data[key] not in choices:
            raise ValueError(f"{key} must be one of {list(choices)}; got {_show(data[key])}")
    assignment = data.get("assignment", "as_printed")
    defaults = design_options("ndo_smc", preset, assignment, nominal)
    p_default = defaults.get("p", paper.P_GAINS)
    p = [_number(f"p{i + 1}", data[f"p{i + 1}"]) if f"p{i + 1}" in data else float(p_default[i]) for i in range(4)]
    options = {"K": K, "p": p, "Omega": _number("Omega", data.get("Omega", DEFAULT_OMEGA)), "assignment": assignment,
               "compensation": data.get("compensation", "consistent"),
               **{k: _number(k, data[k]) for k in ("c1", "c2", "gamma") if k in data}}
    if kind == "swing_up":
        options.update({k: data[k] if k == "observer" else _number(k, data[k]) for k in SWING_UP_OPTIONS if k in data})
        options["params"] = nominal
    return design(kind, preset, nominal, **options)


def _floats(value) -> Any:
    array = np.asarray(value, dtype=float)
    return float(array) if array.ndim == 0 else array.tolist()


def resolved_gains(name: str, controller) -> dict[str, Any] | None:
    """A GAINS.json object that builds ``controller`` again (``name``: its registry name);
    ``None`` for a user-registered law (its options are its own)."""
    from furuta_jax.controllers import NdoSmc, StateFeedback, SwingUp

    entry = controller_entry(name)
    if name == "coupled_smc":
        return {"controller": name}
    if isinstance(controller, StateFeedback) and name == "lqr":
        return {"controller": name, "K": _floats(controller.K)}
    balance = controller.balance if isinstance(controller, SwingUp) else controller
    if not isinstance(balance, NdoSmc) or entry.name not in KEYS_BY_CONTROLLER:
        return None
    p = _floats(balance.p)
    out = {"controller": name, **{f"p{i + 1}": p[i] for i in range(4)}, "c1": _floats(balance.c1),
           "c2": _floats(balance.c2), "gamma": _floats(balance.gamma), "K": _floats(balance.K),
           "Omega": _floats(balance.Omega), "assignment": balance.assignment, "compensation": balance.compensation}
    if isinstance(controller, SwingUp):
        swing = {k: (controller.observer if k == "observer" else _floats(getattr(controller, k))) for k in SWING_UP_OPTIONS}
        # an infinite option (u_limit: no limit) is its default: left out, JSON has no infinity
        out.update({k: v for k, v in swing.items() if not (isinstance(v, float) and not np.isfinite(v))})
    return out
