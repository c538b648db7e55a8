"""What a simulation returns: :class:`SimResult` (status and metrics) and :class:`Trajectory`."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from furuta_jax.status import STATUS_NAMES

__all__ = ["SimResult", "Trajectory"]

_INDEX = {"IAE": 0, "ITAE": 1, "ISE": 2, "ITSE": 3}
_ANGLE = {"phi1": 0, "phi2": 1}


class Trajectory(NamedTuple):
    """Recorded samples, leading axis time (n_samples,): t (s), z (n, 4), xc (n, state_size: the
    controller's), u (applied torque, N m), sigma; rig (n, m): the rig parts' slot (the
    slew-limited drive's torque, the gear's play and motor rate, in that order), ``None`` when
    no rig part has a state."""

    t: jnp.ndarray
    z: jnp.ndarray
    xc: jnp.ndarray
    u: jnp.ndarray
    sigma: jnp.ndarray
    rig: jnp.ndarray | None = None


class SimResult(NamedTuple):
    """Outcome of one simulation (batched results carry leading batch axes).

    Attributes:
        status: int code into ``STATUS_NAMES``. t_event: time of the event (s), NaN if none.
        metrics: (2, 4) [phi1, phi2] x [IAE, ITAE, ISE, ITSE] up to the horizon or event;
            read one by name with :meth:`metric`.
        effort: integral of u^2 (N^2 m^2 s). max_abs_u: max |u| at the steps (N m).
        chattering: total variation of u over the run divided by its duration (N m / s).
            All three of the applied torque u (after ``SimConfig.actuator``).
        final_z: state at the end (or at the event), (4,).
        trajectory: :class:`Trajectory` when ``save_every`` is set, else ``None``.
    """

    status: jnp.ndarray
    t_event: jnp.ndarray
    metrics: jnp.ndarray
    effort: jnp.ndarray
    max_abs_u: jnp.ndarray
    chattering: jnp.ndarray
    final_z: jnp.ndarray
    trajectory: Trajectory | None

    def metric(self, angle: str, index: str) -> jnp.ndarray:
        """One performance index by name, e.g. ``res.metric("phi2", "ITSE")`` (batch shape).

        angle: ``"phi1"`` or ``"phi2"``; index: ``"IAE"``, ``"ITAE"``, ``"ISE"`` or ``"ITSE"``.
        """
        if angle not in _ANGLE:
            raise ValueError(f"angle must be one of {list(_ANGLE)}; got {angle!r}")
        if index not in _INDEX:
            raise ValueError(f"index must be one of {list(_INDEX)}; got {index!r}")
        return self.metrics[..., _ANGLE[angle], _INDEX[index]]

    def status_names(self) -> np.ndarray:
        """The status of each trajectory as a name (array of str, batch shape)."""
        return np.asarray(STATUS_NAMES, dtype=object)[np.asarray(self.status)]
