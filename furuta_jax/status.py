"""Per-trajectory status labels and the criteria behind them.

Status codes (index into ``STATUS_NAMES``):

- ``stabilized``: none of the events below happened and the final state lies in the
  settle box of :class:`StatusCriteria`: pendulum upright (|phi2| <= 0.05 rad) and both
  rates small (<= 0.5 rad/s). The arm angle is not required to return to 0 by default:
  phi1 is cyclic (every phi1 is an equilibrium), and under the paper's disturbance the
  NDO-SMC arm keeps swinging by about 1 rad with a ~21 s period, so a final-|phi1| test
  would flip with the horizon. Set ``settle_phi1`` to require it;
- ``diverged``: the state left the bounds of :class:`StatusCriteria` (the pendulum fell
  past ``phi2_max``, the arm passed ``phi1_max``, or a rate passed ``rate_max``);
- ``singular``: the controller's singularity margin fell below 1 in some stage
  (coupled SMC: |lam g_p + g_c| < singular_tol);
- ``nonfinite``: the state or the control became NaN or infinite;
- ``unsettled``: no event, but the final state is outside the settle box (the run may
  still be converging: lengthen the horizon).

At an event the trajectory is frozen at its last good state and ``t_event`` records the
time, so metrics stay finite and cover [0, t_event].
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, static_field

__all__ = ["STATUS_NAMES", "STABILIZED", "DIVERGED", "SINGULAR", "NONFINITE", "UNSETTLED",
           "StatusCriteria"]

STATUS_NAMES = ("stabilized", "diverged", "singular", "nonfinite", "unsettled")
"""Status names by code: ``STATUS_NAMES[result.status]`` is the label of a trajectory."""
STABILIZED, DIVERGED, SINGULAR, NONFINITE, UNSETTLED = range(5)

_FIELDS = ("phi1_max", "phi2_max", "rate_max", "settle_phi1", "settle_phi2", "settle_rate")


@pytree_dataclass
class StatusCriteria:
    """Bounds (divergence) and settle box (stabilization) of the status labels.

    Attributes:
        phi1_max: |phi1| bound (rad). phi2_max: |phi2| bound (rad; pi/2 = horizontal).
        rate_max: bound on |phi1dot| and |phi2dot| (rad/s).
        settle_phi1, settle_phi2: final |phi1|, |phi2| needed for ``stabilized`` (rad);
            ``settle_phi1`` defaults to ``phi1_max`` (arm anywhere within its bound).
        settle_rate: final |phi1dot|, |phi2dot| needed for ``stabilized`` (rad/s).
        wrap_phi2: test phi2 wrapped to (-pi, pi] (static; default False): for runs whose
            pendulum may turn over (a swing-up), upright is any multiple of 2 pi.
    """

    phi1_max: Any = 50.0
    phi2_max: Any = math.pi / 2
    rate_max: Any = 200.0
    settle_phi1: Any = 50.0
    settle_phi2: Any = 0.05
    settle_rate: Any = 0.5
    wrap_phi2: bool = static_field(default=False)

    def __check_init__(self) -> None:
        for n in _FIELDS:
            check(f"StatusCriteria.{n}", getattr(self, n), lambda v: np.isfinite(v) & (v > 0), "finite and > 0")

    def _phi2(self, z):
        return jnp.pi - jnp.mod(jnp.pi - z[2], 2.0 * jnp.pi) if self.wrap_phi2 else z[2]

    def diverged(self, z) -> jnp.ndarray:
        """True where the state z (4, ...) left the bounds."""
        out = (jnp.abs(self._phi2(z)) > self.phi2_max) | (jnp.abs(z[0]) > self.phi1_max)
        return out | (jnp.maximum(jnp.abs(z[1]), jnp.abs(z[3])) > self.rate_max)

    def settled(self, z) -> jnp.ndarray:
        """True where the state z (4, ...) lies in the settle box."""
        out = (jnp.abs(z[0]) <= self.settle_phi1) & (jnp.abs(self._phi2(z)) <= self.settle_phi2)
        return out & (jnp.maximum(jnp.abs(z[1]), jnp.abs(z[3])) <= self.settle_rate)
