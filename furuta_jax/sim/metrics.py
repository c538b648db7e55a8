"""Performance indices and batch statistics that respect per-trajectory status.

``SimResult.metrics`` has shape (..., 2, 4): angle (phi1, phi2) x index
(IAE = int |phi| dt, ITAE = int t |phi| dt, ISE = int phi^2 dt, ITSE = int t phi^2 dt;
rad s, rad s^2, rad^2 s, rad^2 s^2; reference 0, over [0, horizon] or up to the event).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from furuta_jax.sim.simulation import STABILIZED, STATUS_NAMES

__all__ = ["INDEX_NAMES", "ANGLE_NAMES", "metrics_dict", "result_records", "RecordList", "batch_summary"]

INDEX_NAMES = ("IAE", "ITAE", "ISE", "ITSE")
ANGLE_NAMES = ("phi1", "phi2")


def metrics_dict(metrics) -> dict[str, dict[str, float]]:
    """{"phi1": {"IAE": ..., ...}, "phi2": {...}} from one (2, 4) metrics array."""
    from furuta_jax._internal.arguments import real_array

    m = real_array("metrics", metrics, shape=(2, 4), finite=False)
    return {a: {n: float(m[i, j]) for j, n in enumerate(INDEX_NAMES)} for i, a in enumerate(ANGLE_NAMES)}


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


class RecordList(Sequence):
    """The records of :func:`result_records` as a lazy sequence: each built when it is read
    (a million records as dicts take gigabytes; the arrays behind them take megabytes)."""

    def __init__(self, result):
        from furuta_jax.sim.result import SimResult

        if not isinstance(result, SimResult):
            raise ValueError(f"result must be a SimResult (of simulate or simulate_batch); got {type(result).__name__}")
        status = np.atleast_1d(np.asarray(result.status))
        n = status.size
        self._status = status.reshape(n)
        self._metrics = np.asarray(result.metrics).reshape(n, 2, 4)
        self._t_event = np.asarray(result.t_event).reshape(n)
        self._fields = {k: np.asarray(getattr(result, k)).reshape(n) for k in ("max_abs_u", "effort", "chattering")}

    def __len__(self) -> int:
        return self._status.size

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        rec = {"status": STATUS_NAMES[int(self._status[i])], "t_event": _finite_or_none(self._t_event[i])}
        rec.update(metrics_dict(self._metrics[i]))
        rec.update({k: float(v[i]) for k, v in self._fields.items()})
        return rec

    def status_counts(self) -> dict[str, int]:
        """{status name: count} of the records (only the names that occur)."""
        codes, counts = np.unique(self._status, return_counts=True)
        return {STATUS_NAMES[int(c)]: int(k) for c, k in zip(codes, counts)}


def result_records(result) -> list[dict[str, Any]]:
    """One JSON-ready dict per trajectory of a (possibly batched) ``SimResult``.

    Each has ``status`` (name), ``t_event`` (s or None), ``phi1``/``phi2`` indices,
    ``max_abs_u`` (N m), ``effort`` (N^2 m^2 s) and ``chattering`` (N m / s).
    """
    return list(RecordList(result))


def batch_summary(result) -> dict[str, Any]:
    """Counts per status and mean/max of each index over the stabilized trajectories only.

    A diverged or non-finite member never leaks into the statistics: they are taken over
    ``status == stabilized`` and are None when no trajectory stabilized.
    """
    from furuta_jax.sim.result import SimResult

    if not isinstance(result, SimResult):
        raise ValueError(f"result must be a SimResult (of simulate or simulate_batch); got {type(result).__name__}")
    status = np.asarray(result.status).reshape(-1)
    metrics = np.asarray(result.metrics).reshape(-1, 2, 4)
    ok = status == STABILIZED
    summary: dict[str, Any] = {
        "n": int(status.size),
        "counts": {name: int(np.sum(status == code)) for code, name in enumerate(STATUS_NAMES)},
        "stabilized_fraction": float(np.mean(ok)) if status.size else 0.0,
    }
    for stat, fn in (("mean", np.mean), ("max", np.max)):
        if ok.any():
            summary[stat] = {a: {n: float(fn(metrics[ok, i, j])) for j, n in enumerate(INDEX_NAMES)} for i, a in enumerate(ANGLE_NAMES)}
        else:
            summary[stat] = None
    return summary
