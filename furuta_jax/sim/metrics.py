"""Performance indices and batch statistics that respect per-trajectory status.

``SimResult.metrics`` has shape (..., 2, 4): angle (phi1, phi2) x index
(IAE = int |phi| dt, ITAE = int t |phi| dt, ISE = int phi^2 dt, ITSE = int t phi^2 dt;
rad s, rad s^2, rad^2 s, rad^2 s^2; reference 0, over [0, horizon] or up to the event).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from furuta_jax.sim.simulation import STABILIZED, STATUS_NAMES

__all__ = ["INDEX_NAMES", "ANGLE_NAMES", "metrics_dict", "result_records", "batch_summary"]

INDEX_NAMES = ("IAE", "ITAE", "ISE", "ITSE")
ANGLE_NAMES = ("phi1", "phi2")


def metrics_dict(metrics) -> dict[str, dict[str, float]]:
    """{"phi1": {"IAE": ..., ...}, "phi2": {...}} from one (2, 4) metrics array."""
    m = np.asarray(metrics, dtype=float)
    return {a: {n: float(m[i, j]) for j, n in enumerate(INDEX_NAMES)} for i, a in enumerate(ANGLE_NAMES)}


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def result_records(result) -> list[dict[str, Any]]:
    """One JSON-ready dict per trajectory of a (possibly batched) ``SimResult``.

    Each has ``status`` (name), ``t_event`` (s or None), ``phi1``/``phi2`` indices,
    ``max_abs_u`` (N m), ``effort`` (N^2 m^2 s) and ``chattering`` (N m / s).
    """
    status = np.atleast_1d(np.asarray(result.status))
    batch = status.shape
    metrics = np.asarray(result.metrics).reshape(*batch, 2, 4)
    t_event = np.asarray(result.t_event).reshape(batch)
    fields = {k: np.asarray(getattr(result, k)).reshape(batch) for k in ("max_abs_u", "effort", "chattering")}
    out = []
    for i in np.ndindex(*batch):
        rec = {"status": STATUS_NAMES[int(status[i])], "t_event": _finite_or_none(t_event[i])}
        rec.update(metrics_dict(metrics[i]))
        rec.update({k: float(v[i]) for k, v in fields.items()})
        out.append(rec)
    return out


def batch_summary(result) -> dict[str, Any]:
    """Counts per status and mean/max of each index over the stabilized trajectories only.

    A diverged or non-finite member never leaks into the statistics: they are taken over
    ``status == stabilized`` and are None when no trajectory stabilized.
    """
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
