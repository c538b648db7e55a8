"""The sampled-data controller as a pure step: angles in, torque out, at the sample period.

This is the computation :mod:`furuta_jax.sim.sampled` runs at every sample of a ``--ts``
simulation, taken out of the loop: the velocity filter
v_k = a v_{k-1} + (1 - a) (theta_k - theta_{k-1}) / Ts (a = exp(-2 pi f_c Ts), at rest at
t = 0), the law's torque from the reading [phi1, v1, phi2, v2], the torque limit, and the
law's state advanced over the sample with the limited torque held (the observer by its exact
zero-order-hold discretisation). The exported C and Python controllers
(:func:`furuta_jax.export.build_program`) do the same operations in the same order.

What stays on the rig's side: the encoders (the readings are what they deliver), the motor
and its voltage limit. The state is advanced with the torque the controller sent (the limited
command), which is the torque applied wherever the drive delivers what it is asked.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, static_field
from furuta_jax.controllers.base import Controller
from furuta_jax.rig.sensors import Sensors, filtered_velocity

__all__ = ["SampledController", "ControllerState"]


class ControllerState(NamedTuple):
    """What the sampled controller keeps between samples.

    Attributes:
        s: the law's sampled state (``Controller.sampled_init``).
        previous: the last angle reading [phi1, phi2] (rad), shape (2,).
        velocity: the filtered velocity estimate [phi1dot, phi2dot] (rad/s), shape (2,).
    """

    s: Any
    previous: jnp.ndarray
    velocity: jnp.ndarray


@pytree_dataclass
class SampledController:
    """A controller run at the sample period ``Ts`` on angle readings (module docstring).

    Attributes:
        controller: the law (:class:`~furuta_jax.controllers.Controller`).
        Ts: sample period (s, > 0), static.
        cutoff_hz: corner frequency of the velocity filter (Hz, > 0; the ``Sensors`` default 50).
        u_max: torque limit (N m, > 0; inf: none).
    """

    controller: Controller
    Ts: float = static_field(default=1e-3)
    cutoff_hz: Any = 50.0
    u_max: Any = math.inf

    def __check_init__(self) -> None:
        if not isinstance(self.controller, Controller):
            raise ValueError(f"controller must be a Controller; got {type(self.controller).__name__}")
        check("Ts", self.Ts, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (s)")
        check("cutoff_hz", self.cutoff_hz, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (Hz)")
        check("u_max", self.u_max, lambda v: v > 0, "> 0 (N m; inf: none)")

    def filter_pole(self):
        """a = exp(-2 pi f_c Ts), the velocity filter's pole (as the sampled loop computes it)."""
        return Sensors(cutoff_hz=self.cutoff_hz).filter_pole(self.Ts)

    def prepare(self):
        """The law's constants of the sample-to-sample update (``Controller.sampled_prepare``)."""
        return self.controller.sampled_prepare(self.Ts)

    def init(self, phi1_0, phi2_0) -> ControllerState:
        """The state from the angles (rad) read at t = 0: velocities zero (the filter starts at rest)."""
        angles = jnp.stack([jnp.asarray(phi1_0, float), jnp.asarray(phi2_0, float)])
        velocity = jnp.zeros(2, angles.dtype)
        z0 = jnp.stack([angles[0], velocity[0], angles[1], velocity[1]])
        return ControllerState(self.controller.sampled_init(z0), angles, velocity)

    def step(self, state: ControllerState, phi1, phi2, aux=None) -> tuple[ControllerState, jnp.ndarray]:
        """(next state, torque (N m) to hold until the next sample) from the angles (rad) read now.

        ``aux``: :meth:`prepare` (computed here when not given; pass it in a loop).
        """
        aux = self.prepare() if aux is None else aux
        a = self.filter_pole()
        angles = jnp.stack([jnp.asarray(phi1, state.previous.dtype), jnp.asarray(phi2, state.previous.dtype)])
        # At the first sample the reading equals the one at init, so the difference is 0 and the
        # estimate stays at rest, as the sampled loop starts it.
        velocity = filtered_velocity(a, state.velocity, angles, state.previous, self.Ts)
        z = jnp.stack([angles[0], velocity[0], angles[1], velocity[1]])
        u = jnp.clip(self.controller.sampled_control(state.s, z, 0.0), -self.u_max, self.u_max)
        s = self.controller.sampled_update(state.s, z, u, aux)
        return ControllerState(s, angles, velocity), u
