"""Evaluate a controller configuration on user-given cases (``furuta-jax evaluate``).

The controller comes from a gains file (:mod:`furuta_jax.sim.gains`: a GAINS.json, a tuning
result or an earlier evaluate output).

CASES.json: a list of ``{"ic": [4 numbers], "scale": {"m2": 1.5, ...}, "disturbance_scale": 1}``;
scale factors multiply the nominal plant parameters (missing: 1); ``disturbance_scale``
multiplies the configured disturbance (true/false or a number >= 0; default 1; the old key
``disturbance`` is accepted). A swing-up run is labelled with :func:`~furuta_jax.controllers.swing_up.swing_up_criteria`
(phi2 wrapped, so an IC with phi2 = pi is not a divergence and upright is any multiple of 2 pi).
"""

from __future__ import annotations

import dataclasses
import reprlib
from typing import Any, Mapping, Sequence

import jax.numpy as jnp
import numpy as np

from furuta_jax.model.params import FIELDS, FurutaParams
from furuta_jax.sim.gains import GAIN_NAMES, KEYS_BY_CONTROLLER, controller_from_gains  # noqa: F401 (re-exported)
from furuta_jax.sim.simulation import SimConfig, simulate_batch

__all__ = ["CONTROLLERS", "GAIN_NAMES", "KEYS_BY_CONTROLLER", "MAX_CASES", "RECORD_KEYS", "controller_from_gains",
           "parse_cases", "evaluate_cases", "json_safe"]

CONTROLLERS = tuple(KEYS_BY_CONTROLLER)
"""The built-in controllers a gains file can name (any registered name works too)."""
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


CASE_KEYS = ("ic", "scale", "disturbance_scale", "disturbance")
"""Keys of one case: ``disturbance`` is the old name of ``disturbance_scale`` (true/false)."""


def _disturbance_scale(where: str, case: Mapping) -> float:
    if "disturbance_scale" in case and "disturbance" in case:
        raise ValueError(f"{where}: give disturbance_scale only (disturbance is its old name)")
    value = case.get("disturbance_scale", case.get("disturbance", True))
    name = f"{where}.{'disturbance' if 'disturbance' in case else 'disturbance_scale'}"
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    if not isinstance(value, (int, float)) or not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be true, false or a finite number >= 0 (the disturbance's multiplier); got {value!r}")
    return value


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
        unknown = sorted(str(k) for k in set(case) - set(CASE_KEYS))
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {list(CASE_KEYS[:3])}")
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
        dist.append(_disturbance_scale(where, case))
    params = FurutaParams(**{f: getattr(nominal, f) * np.array(scales[f]) for f in FIELDS})
    return params, np.array(z0), np.array(dist)


RECORD_KEYS = ("status", "t_event", "phi1", "phi2", "max_abs_u", "effort", "chattering")
"""Keys of one result record (see :func:`furuta_jax.sim.metrics.result_records`)."""


class _SafeRecords(Sequence):
    """The records of a result, each made JSON-safe when it is read (see ``evaluate_cases(lazy=True)``)."""

    def __init__(self, records):
        self._records = records

    def __len__(self) -> int:
        return len(self._records)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        r = self._records[i]
        return json_safe({k: r[k] for k in RECORD_KEYS})

    def status_counts(self) -> dict[str, int]:
        """{status name: count} of the records."""
        return self._records.status_counts()


def evaluate_cases(controller, cases: Sequence[Mapping[str, Any]], config: SimConfig = SimConfig(), *, dtype=jnp.float64,
                   nominal: FurutaParams | None = None, lazy: bool = False):
    """Run every case (one vmapped call) and return one record per case, in order.

    Each record: ``status``, ``t_event`` (s or None), ``phi1`` and ``phi2`` (IAE, ITAE, ISE,
    ITSE), ``max_abs_u`` (N m), ``effort`` (N^2 m^2 s) and ``chattering`` (N m / s); values that
    are not finite (a ``nonfinite`` run) are ``None``. ``lazy``: a sequence that builds each
    record when it is read (with ``status_counts()``), for batches too large for a list of dicts.
    """
    params, z0, dist = parse_cases(cases, nominal)
    params = FurutaParams(**{f: np.asarray(getattr(params, f), dtype=dtype) for f in FIELDS})
    result = simulate_batch(controller, params, jnp.asarray(z0, dtype), config, disturbance_scale=jnp.asarray(dist, dtype))
    from furuta_jax.sim.metrics import RecordList

    records = _SafeRecords(RecordList(result))
    return records if lazy else list(records)


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, inf of a non-finite run) replaced by ``None``."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
