"""Bridges to other tools: python-control and plain dicts / CSV files.

- :func:`to_statespace`: the linearization at the upright state as a ``control.StateSpace``
  (needs the optional extra ``control``: ``pip install 'furuta-jax[control]'``).
- :func:`result_to_dict` / :func:`result_to_csv`: a (possibly batched) :class:`~furuta_jax.sim.result.SimResult`
  as columns, one row per trajectory.
- :func:`trajectory_to_dict` / :func:`trajectory_to_csv`: the recorded samples of one trajectory
  (``SimConfig(save_every=...)``) as columns, one row per time.

The dicts hold plain Python values (``str``, ``float``, ``None``), so ``json.dump`` and
``pandas.DataFrame(d)`` take them as they are.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.output.io import write_csv
from furuta_jax.model.linear import UPRIGHT, linearize
from furuta_jax.sim.metrics import ANGLE_NAMES, INDEX_NAMES
from furuta_jax.model.params import FIELDS, FurutaParams
from furuta_jax.status import STATUS_NAMES

__all__ = ["STATE_NAMES", "to_statespace", "result_to_dict", "result_to_csv", "trajectory_to_dict", "trajectory_to_csv"]

STATE_NAMES = ("phi1", "phi1dot", "phi2", "phi2dot")
"""Names of the four states (rad, rad/s, rad, rad/s), the columns of ``z``."""


_linearize = jax.jit(linearize)  # one compilation instead of op-by-op autodiff (~10x faster)


def _control():
    try:
        import control
    except ImportError:
        raise ImportError("furuta_jax.output.interop.to_statespace needs python-control: "
                          "pip install 'furuta-jax[control]' (or pip install control)") from None
    return control


def to_statespace(params: FurutaParams, z0=None, u0: float = 0.0):
    """The linearization of the plant at (z0, u0) as a python-control ``StateSpace``.

    Args:
        params: physical parameters of the plant.
        z0: (4,) state to linearize at (rad, rad/s); default the upright equilibrium.
        u0: arm torque at the operating point (N m).

    Returns:
        ``control.StateSpace`` with A (4, 4) and B (4, 1) from :func:`~furuta_jax.model.linear.linearize`,
        C = I (4, 4) (every state measured), D = 0 (4, 1); input ``u`` (N m), states and
        outputs named as in :data:`STATE_NAMES`.

    Raises:
        ImportError: python-control is not installed (the message says how to install it).
        ValueError: ``params`` is not one plant, or ``z0`` is not 4 finite numbers, or ``u0`` not finite.
    """
    control = _control()
    if not isinstance(params, FurutaParams):
        raise ValueError(f"params must be a FurutaParams; got {type(params).__name__}")
    if any(np.ndim(getattr(params, f)) for f in FIELDS):
        raise ValueError("params: one plant expected (scalar fields); got a batch")
    z0 = jnp.asarray(UPRIGHT if z0 is None else z0)
    if z0.shape != (4,) or not bool(jnp.all(jnp.isfinite(z0))):
        raise ValueError(f"z0 must be 4 finite numbers [phi1, phi1dot, phi2, phi2dot] (rad, rad/s); got shape {z0.shape}")
    if not np.isfinite(float(u0)):
        raise ValueError(f"u0 must be a finite torque (N m); got {u0}")
    A, B = _linearize(params, z0, jnp.asarray(u0, z0.dtype))
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(4, 1)
    return control.ss(A, B, np.eye(4), np.zeros((4, 1)), inputs=["u"], outputs=list(STATE_NAMES),
                      states=list(STATE_NAMES))


def _batch(result) -> tuple[np.ndarray, tuple[int, ...]]:
    status = np.asarray(result.status)
    return status.reshape(-1), status.shape


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def result_to_dict(result) -> dict[str, list[Any]]:
    """Status and metrics of every trajectory of a ``SimResult`` as columns (one row per trajectory).

    A batched result's batch axes are flattened in C order (``index`` gives each row's position in
    the batch shape as a tuple); an unbatched result gives one row.

    Returns:
        Columns of equal length: ``index``, ``status`` (name, see ``STATUS_NAMES``), ``t_event`` (s,
        None if no event), ``phi1_IAE`` ... ``phi2_ITSE`` (rad s, rad s^2, rad^2 s, rad^2 s^2),
        ``max_abs_u`` (N m), ``effort`` (N^2 m^2 s), ``chattering`` (N m / s) and the final state
        ``final_phi1`` ... ``final_phi2dot`` (rad, rad/s). A non-finite trajectory keeps its NaN
        values and is labelled ``nonfinite`` in ``status``.
    """
    status, shape = _batch(result)
    n = status.size
    metrics = np.asarray(result.metrics, dtype=float).reshape(n, 2, 4)
    final_z = np.asarray(result.final_z, dtype=float).reshape(n, 4)
    out: dict[str, list[Any]] = {
        "index": [tuple(int(i) for i in ix) for ix in np.ndindex(*shape)] if shape else [()],
        "status": [STATUS_NAMES[int(s)] for s in status],
        "t_event": [_finite_or_none(v) for v in np.asarray(result.t_event, dtype=float).reshape(n)],
    }
    for i, angle in enumerate(ANGLE_NAMES):
        for j, index in enumerate(INDEX_NAMES):
            out[f"{angle}_{index}"] = [float(v) for v in metrics[:, i, j]]
    for key in ("max_abs_u", "effort", "chattering"):
        out[key] = [float(v) for v in np.asarray(getattr(result, key), dtype=float).reshape(n)]
    for k, name in enumerate(STATE_NAMES):
        out[f"final_{name}"] = [float(v) for v in final_z[:, k]]
    return out


def _pick(result, index) -> Any:
    traj = getattr(result, "trajectory", result)
    if traj is None:
        raise ValueError("result has no trajectory: simulate with SimConfig(save_every=N) to record one")
    t = np.asarray(traj.t)
    if t.ndim > 1:
        if index is None:
            raise ValueError(f"index: the result is batched (batch shape {t.shape[:-1]}); "
                             "name one trajectory, e.g. index=0")
        index = (index,) if np.ndim(index) == 0 else tuple(index)
        if len(index) != t.ndim - 1 or any(not 0 <= i < s for i, s in zip(index, t.shape[:-1])):
            raise ValueError(f"index must address one trajectory of batch shape {t.shape[:-1]}; got {index}")
        traj = type(traj)(*(None if a is None else np.asarray(a)[index] for a in traj))
    return traj


def trajectory_to_dict(result, index=None) -> dict[str, list[float]]:
    """The recorded samples of one trajectory as columns (one row per recorded time).

    Args:
        result: a ``SimResult`` simulated with ``SimConfig(save_every=N)``, or its ``Trajectory``.
        index: which trajectory of a batched result (an int or a tuple over the batch axes);
            must be None for an unbatched one.

    Returns:
        Columns ``t`` (s), ``phi1``, ``phi1dot``, ``phi2``, ``phi2dot`` (rad, rad/s), ``u`` (applied
        torque, N m), ``sigma`` (sliding variable), ``xc_0`` ... (the controller's internal state,
        e.g. the observer's, in its own units) and, where rig parts have a state, ``rig_0`` ... (the
        slew-limited drive's torque, the gear's play and motor rate), each of length n_samples.

    Raises:
        ValueError: no trajectory was recorded, or ``index`` does not name one trajectory.
    """
    traj = _pick(result, index)
    z = np.asarray(traj.z, dtype=float)
    xc = np.asarray(traj.xc, dtype=float).reshape(z.shape[0], -1)
    out = {"t": [float(v) for v in np.asarray(traj.t, dtype=float)]}
    for k, name in enumerate(STATE_NAMES):
        out[name] = [float(v) for v in z[:, k]]
    out["u"] = [float(v) for v in np.asarray(traj.u, dtype=float).reshape(-1)]
    out["sigma"] = [float(v) for v in np.asarray(traj.sigma, dtype=float).reshape(-1)]
    for k in range(xc.shape[1]):
        out[f"xc_{k}"] = [float(v) for v in xc[:, k]]
    rig = getattr(traj, "rig", None)
    if rig is not None:
        rig = np.asarray(rig, dtype=float).reshape(z.shape[0], -1)
        for k in range(rig.shape[1]):
            out[f"rig_{k}"] = [float(v) for v in rig[:, k]]
    return out


def _write_columns(path, columns: dict[str, list[Any]]) -> Path:
    def cell(v):
        if v is None:
            return ""
        if isinstance(v, tuple):
            return " ".join(str(i) for i in v)
        return repr(v) if isinstance(v, float) else v

    header = list(columns)
    rows = [[cell(v) for v in row] for row in zip(*columns.values())]
    return write_csv(path, header, rows)


def result_to_csv(result, path: str | os.PathLike) -> Path:
    """Write :func:`result_to_dict` to a CSV file (one row per trajectory), atomically.

    ``index`` is written as space-separated integers (empty for an unbatched result), a missing
    ``t_event`` as an empty cell, floats with full precision (``repr``). Returns the path.
    """
    return _write_columns(path, result_to_dict(result))


def trajectory_to_csv(result, path: str | os.PathLike, index=None) -> Path:
    """Write :func:`trajectory_to_dict` to a CSV file (one row per recorded time), atomically.

    Floats are written with full precision (``repr``). Returns the path.
    """
    return _write_columns(path, trajectory_to_dict(result, index))
