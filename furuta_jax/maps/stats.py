"""Statistics of a map: :func:`map_summary` (summary.json), :func:`edge_profile`, per-point records.

ITSE values are in rad^2 s^2; axis values in rad or rad/s. Every result is JSON-ready
and never NaN (non-finite values are left out).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from furuta_jax.sim.simulation import STABILIZED, STATUS_NAMES

if TYPE_CHECKING:
    from furuta_jax.maps.compute import MapResult

__all__ = ["edge_profile", "map_summary", "points_records"]


def _finite_stat(values: np.ndarray, fn) -> float | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(fn(v)) if v.size else None


def edge_profile(result: "MapResult", which: str = "stabilized") -> dict[str, Any] | None:
    """Where the stabilized region around y = 0 ends, for every x column of a grid map.

    ``which="balanced"`` uses :attr:`MapResult.balanced` (pendulum caught, arm anywhere)
    instead of the ``stabilized`` status.
    For each column the stabilized interval containing the y value nearest 0 (a point
    counts as stabilized when at least half of its draws are) is followed up and down; its
    last stabilized y values are the column's edges. Returns min/median/max of the upper
    and lower edge over the columns (``None`` for columns where y ~ 0 is not stabilized),
    the number of columns whose stabilized set differs from the column nearest x = 0, and
    the grid spacing dy (the edges are exact to within dy). ``None`` for IC lists or when 0
    is outside the y range.
    """
    if result.spec.ics is not None:
        return None
    x, y = result.spec.axis_values()
    if not (y[0] <= 0 <= y[-1]) or not (x.size and y.size):
        return None
    if which not in ("stabilized", "balanced"):
        raise ValueError(f"which must be 'stabilized' or 'balanced'; got {which!r}")
    hits = result.status == STABILIZED if which == "stabilized" else result.balanced
    ok = np.mean(hits, axis=0).reshape(result.shape) >= 0.5  # (ny, nx)
    i0 = int(np.argmin(np.abs(y)))
    upper, lower = np.full(x.size, np.nan), np.full(x.size, np.nan)
    for j in range(x.size):
        col = ok[:, j]
        if not col[i0]:
            continue
        hi = i0
        while hi + 1 < y.size and col[hi + 1]:
            hi += 1
        lo = i0
        while lo - 1 >= 0 and col[lo - 1]:
            lo -= 1
        upper[j], lower[j] = y[hi], y[lo]
    j0 = int(np.argmin(np.abs(x)))
    differ = int(np.sum(np.any(ok != ok[:, [j0]], axis=0)))

    def stats(v):
        return {"min": _finite_stat(v, np.min), "median": _finite_stat(v, np.median), "max": _finite_stat(v, np.max)}

    return {"x_axis": result.spec.axes[0], "y_axis": result.spec.axes[1], "upper": stats(upper), "lower": stats(lower),
            "columns_without_region": int(np.sum(~np.isfinite(upper))),
            "columns_differing_from_x0": differ, "x0": float(x[j0]), "n_columns": int(x.size),
            "dy": float(y[1] - y[0]) if y.size > 1 else None}


def map_summary(result: "MapResult") -> dict[str, Any]:
    """JSON-ready statistics of one map; never NaN (non-finite values are left out)."""
    status = result.status
    ok = status == STABILIZED
    itse = result.itse
    out: dict[str, Any] = {
        "stabilized_fraction": float(np.mean(ok)) if status.size else 0.0,
        "counts": {name: int(np.sum(status == code)) for code, name in enumerate(STATUS_NAMES)},
        "n_points": int(result.ics.shape[0]), "n_draws": int(status.shape[0]),
        "pendulum_balanced_fraction": float(np.mean(result.balanced)) if status.size else 0.0,
        "itse_median_stabilized": {a: _finite_stat(itse[..., k][ok], np.median) for k, a in enumerate(("phi1", "phi2"))},
        "wall_s": round(result.wall_s, 3), "computed_points": int(result.computed_points),
        "points_per_s": None if result.points_per_s is None else round(result.points_per_s, 3),
        "devices": int(result.n_devices),
    }
    if result.spec.param_samples:
        frac = result.fraction
        out["fraction_of_points_stabilized_by_all_draws"] = float(np.mean(frac == 1.0))
        out["fraction_of_points_stabilized_by_no_draw"] = float(np.mean(frac == 0.0))
    edge = edge_profile(result)
    if edge is not None:
        out["edge"] = edge
        out["edge_balanced"] = edge_profile(result, "balanced")
    return out


def points_records(result: "MapResult") -> list[dict[str, Any]]:
    """One JSON record per initial condition of an IC-list map (points.json)."""
    recs = []
    for i, ic in enumerate(result.ics):
        s = result.status[:, i]
        ok = s == STABILIZED
        recs.append({"ic": [float(v) for v in ic], "stabilized_fraction": float(np.mean(ok)),
                     "counts": {name: int(np.sum(s == c)) for c, name in enumerate(STATUS_NAMES)},
                     "itse_median_stabilized": {a: _finite_stat(result.itse[ok, i, k], np.median) for k, a in enumerate(("phi1", "phi2"))}})
    return recs

