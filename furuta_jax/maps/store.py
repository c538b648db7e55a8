"""Map files: resumable chunk files (on :class:`furuta_jax.output.rundir.RunDir`), ``map.npz`` and its loader.

A chunk ``chunk_NNNNN.npz`` holds the arrays of points [start, stop) for every draw:
``status`` (n, M) int8, ``itse`` (n, M, 2) (rad^2 s^2), ``final_z`` (n, M, 4),
``t_event`` (n, M) (s, NaN without event), plus ``start``, ``stop`` and the fingerprint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np

from furuta_jax.maps.spec import DRAW_FIELDS
from furuta_jax.output.rundir import RunDir, save_npz
from furuta_jax.sim.simulation import STATUS_NAMES

if TYPE_CHECKING:
    from furuta_jax.maps.compute import MapResult

__all__ = ["CHUNK_ARRAYS", "chunk_shapes", "chunk_problem", "ChunkStore", "write_map_npz", "load_map"]

CHUNK_ARRAYS = ("status", "itse", "final_z", "t_event")
"""The per-chunk arrays, in the order the evaluator returns them."""


def chunk_shapes(n: int, m: int) -> dict[str, tuple[int, ...]]:
    """Shapes of the arrays of a chunk of ``n`` points and ``m`` draws."""
    return {"status": (n, m), "itse": (n, m, 2), "final_z": (n, m, 4), "t_event": (n, m)}


class ChunkStore:
    """The chunk folder of one controller's map (``DIR/<controller>/chunks``).

    Args:
        folder: the folder. fingerprint: ``MapSpec.fingerprint(controller)``.
        n_draws: M, the draws per point. log: receives the line about a damaged chunk.
    """

    META = "meta.json"
    PATTERN = "chunk_*.npz"

    def __init__(self, folder: str | os.PathLike, fingerprint: str, n_draws: int, *,
                 log: Callable[[str], None] | None = None):
        self.run = RunDir(folder, fingerprint, log=log)
        self.n_draws = int(n_draws)

    @staticmethod
    def name(i: int) -> str:
        """File name of chunk ``i``."""
        return f"chunk_{i:05d}.npz"

    def claim(self, resume: bool, info: Mapping[str, Any]) -> None:
        """Start (delete old chunks) or continue (``resume``; refuse another configuration's folder)."""
        self.run.claim(self.META, resume, info, chunks=self.PATTERN)

    def save(self, i: int, arrays: Mapping[str, np.ndarray], start: int, stop: int) -> None:
        """Write chunk ``i`` (points [start, stop)) atomically."""
        self.run.save_chunk(self.name(i), **arrays, start=start, stop=stop)

    def load(self, i: int, start: int, stop: int) -> tuple[np.ndarray, ...] | None:
        """Chunk ``i`` of points [start, stop) as ``CHUNK_ARRAYS``, or ``None`` if it must be computed
        (missing, another run's, or damaged: see :func:`chunk_problem`; a damaged one is logged)."""
        shapes = {**chunk_shapes(stop - start, self.n_draws), "start": (), "stop": ()}
        arrays = self.run.load_chunk(self.name(i), shapes, lambda a: chunk_problem(a, start, stop))
        return None if arrays is None else tuple(arrays[k] for k in CHUNK_ARRAYS)

    def load_all(self, bounds: Sequence[tuple[int, int]]) -> dict[int, tuple[np.ndarray, ...]]:
        """``{i: arrays}`` for the chunks (``bounds[i] = (start, stop)``) that can be reused."""
        out = {}
        for i, (a, b) in enumerate(bounds):
            loaded = self.load(i, a, b)
            if loaded is not None:
                out[i] = loaded
        return out


_EVENTS = np.array([s in ("diverged", "singular", "nonfinite") for s in STATUS_NAMES])
"""Per status code: whether the trajectory ended at an event (its t_event is finite, otherwise NaN)."""


def chunk_problem(arrays: Mapping[str, np.ndarray], start: int, stop: int) -> str | None:
    """What is wrong with a chunk's arrays claimed for points [start, stop), or ``None``.

    The chunk must name those points, hold integer status codes of ``STATUS_NAMES``, float arrays with
    finite ITSE >= 0 and finite final states (except for ``nonfinite`` runs), and a t_event that is a
    time >= 0 exactly where the status is an event (diverged, singular, nonfinite), NaN elsewhere."""
    a, b = arrays["start"], arrays["stop"]
    if a.dtype.kind not in "iu" or b.dtype.kind not in "iu" or (int(a), int(b)) != (start, stop):
        return f"it holds points {a}:{b}, not {start}:{stop}"
    status = arrays["status"]
    if status.dtype.kind not in "iu" or status.size and not (status.min() >= 0 and status.max() < len(STATUS_NAMES)):
        return f"status codes outside 0..{len(STATUS_NAMES) - 1}"
    if any(arrays[k].dtype.kind != "f" for k in ("itse", "final_z", "t_event")):
        return "a result array is not floating point"
    good = status != STATUS_NAMES.index("nonfinite")
    itse, final_z = arrays["itse"][good], arrays["final_z"][good]
    if not (np.all(np.isfinite(itse)) and np.all(itse >= 0) and np.all(np.isfinite(final_z))):
        return "non-finite or negative values where the run was finite"
    event, t = _EVENTS[status], arrays["t_event"]
    if np.any(np.isfinite(t) != event) or np.any(t[event] < 0):
        return "t_event does not match the status codes"
    return None


def write_map_npz(result: "MapResult", path: Path) -> Path:
    """Write ``map.npz`` (layout in ``furuta_jax.maps``) for a grid map."""
    spec = result.spec
    arrays: dict[str, Any] = {
        "ics": result.ics, "status": result.grid(result.status), "status_names": np.array(STATUS_NAMES),
        "itse_phi1": result.grid(result.itse[..., 0]), "itse_phi2": result.grid(result.itse[..., 1]),
        "final_z": result.grid(result.final_z), "t_event": result.grid(result.t_event),
        "stabilized_fraction": result.fraction, "draw_factors": result.draw_factors,
        "draw_fields": np.array(DRAW_FIELDS), "controller": np.array(result.controller),
        "config": np.array(json.dumps({**spec.to_json(), "controller": result.controller})),
    }
    if spec.ics is None:
        x, y = spec.axis_values()
        arrays.update(x=x, y=y, axes=np.array(spec.axes))
    return save_npz(path, **arrays)


def load_map(path: str | os.PathLike) -> dict[str, Any]:
    """The arrays of a ``map.npz`` as a dict (``config`` parsed from JSON)."""
    with np.load(path, allow_pickle=False) as f:
        out = {k: f[k] for k in f.files}
    out["config"] = json.loads(str(out["config"]))
    return out
