"""Evaluate a controller configuration on user-given cases (``furuta-jax evaluate``).

GAINS.json: ``"controller"`` (``"ndo_smc"``, the default, ``"coupled_smc"``, ``"lqr"`` or ``"swing_up"``)
and the keys that apply to it (``KEYS_BY_CONTROLLER``): for the NDO-SMC
``{"p1", "p2", "p3", "p4", "c1", "c2", "gamma"}`` (required) and optionally ``"K"``
(4 numbers), ``"Omega"``, ``"assignment"``, ``"compensation"``; for the LQR optionally
``"K"``; the coupled SMC takes none (the paper's design); the swing-up
(:class:`~furuta_jax.controllers.SwingUp`) takes its own options (``SWING_UP_OPTIONS``, e.g.
``"u_limit"``, ``"catch_angle"``) and optionally the NDO-SMC keys of its balancing law
(p1..p4, c1, c2, gamma all or none; default: the paper's or the preset's design). The metadata keys ``history``,
``train``, ``heldout``, ``config``, ``schema_version`` and ``furuta_jax_version`` are
ignored, so a tuning result can be passed as is; any other key, or one that does not
apply to the chosen controller, is an error naming it.

CASES.json: a list of ``{"ic": [4 numbers], "scale": {"m2": 1.5, ...}, "disturbance": bool}``;
scale factors multiply the nominal plant parameters (missing: 1), ``disturbance``
defaults to true. Runs are labelled with :func:`~furuta_jax.controllers.swing_up.status_criteria` (as in
``animate``): a swing-up run with :func:`~furuta_jax.controllers.swing_up.swing_up_criteria` (phi2 wrapped,
so an IC with phi2 = pi is not a divergence and upright is any multiple of 2 pi).
"""

from __future__ import annotations

import dataclasses
import reprlib
from typing import Any, Mapping, Sequence

import jax.numpy as jnp
import numpy as np

from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
from furuta_jax.observer import ASSIGNMENTS
from furuta_jax.registry import SWING_UP_OPTIONS, controller_names, make_controller
from furuta_jax.params import FIELDS, FurutaParams
from furuta_jax.simulation import SimConfig, simulate_batch

__all__ = ["CONTROLLERS", "GAIN_NAMES", "KEYS_BY_CONTROLLER", "MAX_CASES", "RECORD_KEYS", "controller_from_gains",
           "parse_cases", "evaluate_cases", "json_safe"]

CONTROLLERS = ("ndo_smc", "coupled_smc", "lqr", "swing_up")
GAIN_NAMES = ("p1", "p2", "p3", "p4", "c1", "c2", "gamma")
_OPTIONAL = ("K", "Omega", "controller", "assignment", "compensation") + SWING_UP_OPTIONS
_METADATA = ("history", "train", "heldout", "config", "schema_version", "furuta_jax_version")
KEYS_BY_CONTROLLER = {
    "ndo_smc": GAIN_NAMES + ("K", "Omega", "assignment", "compensation"),
    "coupled_smc": (),
    "lqr": ("K",),
    "swing_up": GAIN_NAMES + ("K", "Omega", "assignment", "compensation") + SWING_UP_OPTIONS,
}
"""Gains-file keys (besides ``controller`` and the metadata) that apply to each controller."""
MAX_CASES = 1_000_000
"""Most cases one ``evaluate`` run takes."""


def _show(value: Any) -> str:
    """A short repr of ``value`` for messages (deep or long values are abbreviated)."""
    return reprlib.repr(value)


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number; got {_show(value)}")
    return float(value)


def _vector4(name: str, value: Any) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise ValueError(f"{name} must be a list of 4 numbers; got {_show(value)}")
    out = np.array([_number(f"{name}[{i}]", v) for i, v in enumerate(value)])
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} must be 4 finite numbers; got {_show(value)}")
    return out


def controller_from_gains(gains: Mapping[str, Any], nominal: FurutaParams | None = None, *, preset: str | None = None):
    """Build a controller from a GAINS.json mapping (see module docstring); with ``preset``
    (a :mod:`furuta_jax.presets` name) the gains not given come from its redesign
    (:func:`furuta_jax.presets.design_options`: A, B and K_LQR of its linearization)."""
    from furuta_jax.presets import make_controller as design
    if not isinstance(gains, Mapping):
        raise ValueError("gains must be a JSON object")
    kind = gains.get("controller", "ndo_smc")
    if not isinstance(kind, str) or kind not in controller_names():
        raise ValueError(f"controller must be one of {list(controller_names())}; got {_show(kind)}")
    if kind not in KEYS_BY_CONTROLLER:  # registered by the user: the gains file holds its options
        options = {k: v for k, v in gains.items() if k != "controller" and k not in _METADATA}
        return make_controller(kind, **options)
    allowed = KEYS_BY_CONTROLLER[kind]
    unknown = sorted(str(k) for k in set(gains) - set(GAIN_NAMES) - set(_OPTIONAL) - set(_METADATA))
    if unknown:
        raise ValueError(f"unknown key(s) {unknown}; allowed: {list(GAIN_NAMES + _OPTIONAL)} (+ metadata {list(_METADATA)})")
    foreign = sorted(k for k in gains if k not in allowed and k != "controller" and k not in _METADATA)
    if foreign:
        raise ValueError(f"key(s) {foreign} do not apply to the {kind} controller; it takes "
                         f"{list(allowed) if allowed else 'no gains (the paper design)'}")
    K = _vector4("K", gains["K"]) if "K" in gains else None
    if kind == "coupled_smc":
        return design(kind, preset, params=nominal)
    if kind == "lqr":
        return design(kind, preset, K=K)
    swing = {}
    if kind == "swing_up":
        swing = {k: gains[k] if k == "observer" else _number(k, gains[k]) for k in SWING_UP_OPTIONS if k in gains}
        if not any(k in gains for k in GAIN_NAMES):  # the balancing law: the paper's or the preset's design
            return design(kind, preset, K=K, params=nominal, Omega=_number("Omega", gains.get("Omega", DEFAULT_OMEGA)),
                          assignment=gains.get("assignment"), compensation=gains.get("compensation"), **swing)
    missing = [k for k in GAIN_NAMES if k not in gains]
    if missing:
        raise ValueError(f"missing key(s) {missing} (required for the {kind} controller)")
    values = {k: _number(k, gains[k]) for k in GAIN_NAMES}
    for key, allowed in (("assignment", ASSIGNMENTS), ("compensation", COMPENSATIONS)):
        if key in gains and gains[key] not in allowed:
            raise ValueError(f"{key} must be one of {list(allowed)}; got {_show(gains[key])}")
    return design(
        kind, preset, K=K,
        p=[values["p1"], values["p2"], values["p3"], values["p4"]],
        c1=values["c1"], c2=values["c2"], gamma=values["gamma"],
        Omega=_number("Omega", gains.get("Omega", DEFAULT_OMEGA)),
        assignment=gains.get("assignment", "as_printed"),
        compensation=gains.get("compensation", "consistent"),
        **({"params": nominal, **swing} if kind == "swing_up" else {}),
    )


def parse_cases(cases: Any, nominal: FurutaParams | None = None):
    """(params batch, z0 (N, 4), disturbance (N,)) from a CASES.json list."""
    nominal = FurutaParams.paper() if nominal is None else nominal
    if not isinstance(cases, list) or not cases:
        raise ValueError("cases must be a non-empty JSON list of objects")
    if len(cases) > MAX_CASES:
        raise ValueError(f"at most {MAX_CASES} cases per run; got {len(cases)}")
    z0, scales, dist = [], {f: [] for f in FIELDS}, []
    for i, case in enumerate(cases):
        where = f"cases[{i}]"
        if not isinstance(case, Mapping):
            raise ValueError(f"{where} must be an object with keys ic, scale, disturbance")
        unknown = sorted(str(k) for k in set(case) - {"ic", "scale", "disturbance"})
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: ['ic', 'scale', 'disturbance']")
        if "ic" not in case:
            raise ValueError(f"{where}.ic is required: [phi1, phi1dot, phi2, phi2dot] in rad, rad/s")
        z0.append(_vector4(f"{where}.ic", case["ic"]))
        scale = case.get("scale", {})
        if not isinstance(scale, Mapping):
            raise ValueError(f"{where}.scale must be an object like {{\"m2\": 1.5}}")
        bad = sorted(str(k) for k in set(scale) - set(FIELDS))
        if bad:
            raise ValueError(f"{where}.scale: unknown field(s) {bad}; allowed: {list(FIELDS)}")
        for f in FIELDS:
            v = _number(f"{where}.scale.{f}", scale.get(f, 1.0))
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{where}.scale.{f} must be finite and > 0; got {v}")
            scales[f].append(v)
        d = case.get("disturbance", True)
        if not isinstance(d, bool):
            raise ValueError(f"{where}.disturbance must be true or false; got {_show(d)}")
        dist.append(1.0 if d else 0.0)
    params = FurutaParams(**{f: getattr(nominal, f) * np.array(scales[f]) for f in FIELDS})
    return params, np.array(z0), np.array(dist)


RECORD_KEYS = ("status", "t_event", "phi1", "phi2", "max_abs_u", "effort", "chattering")
"""Keys of one result record (see :func:`furuta_jax.metrics.result_records`)."""


def evaluate_cases(controller, cases: Sequence[Mapping[str, Any]], config: SimConfig = SimConfig(), *, dtype=jnp.float64,
                   nominal: FurutaParams | None = None):
    """Run every case (one vmapped call) and return one record per case, in order.

    Each record: ``status``, ``t_event`` (s or None), ``phi1`` and ``phi2`` (IAE, ITAE, ISE,
    ITSE), ``max_abs_u`` (N m), ``effort`` (N^2 m^2 s) and ``chattering`` (N m / s); values that
    are not finite (a ``nonfinite`` run) are ``None``.
    """
    from furuta_jax.controllers.swing_up import status_criteria

    config = dataclasses.replace(config, criteria=status_criteria(controller, config.criteria))
    params, z0, dist = parse_cases(cases, nominal)
    params = FurutaParams(**{f: np.asarray(getattr(params, f), dtype=dtype) for f in FIELDS})
    result = simulate_batch(controller, params, jnp.asarray(z0, dtype), config, disturbance=jnp.asarray(dist, dtype))
    from furuta_jax.metrics import result_records

    return [json_safe({k: r[k] for k in RECORD_KEYS}) for r in result_records(result)]


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, inf of a non-finite run) replaced by ``None``."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
