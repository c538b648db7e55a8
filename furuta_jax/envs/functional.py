"""The pendulum as a step-by-step environment, in pure functions of JAX arrays (vmap for many at once).

One environment step is one sample of a sampled-data loop (:mod:`furuta_jax.sim.sampled`): the
action is held over the sample period Ts (zero-order hold) while the plant, its joint friction and
the motor are integrated with RK4 at ``dt``; then the sensors are read. The observation is what a
rig's controller has: the encoder readings (noise, quantisation) and the filtered-difference
velocity estimates, [phi1, phi1dot, phi2, phi2dot] (rad, rad/s; phi2 wrapped to (-pi, pi],
0 upright). The reward and the termination use the true state.

Reward per step: cos(phi2) - 0.1 phi1^2 - 0.01 (u / u_scale)^2, u the applied torque (N m) and
u_scale the action bound in N m (1 at upright and rest with no torque). The episode terminates when
|phi1| exceeds ``arm_limit`` (rad) or the state is not finite, and is truncated after ``max_steps``.

:func:`reset` and :func:`step` are pure: ``jax.vmap(step, in_axes=(None, 0, 0))`` steps a batch of
environments (:func:`batch_reset`, :func:`batch_step`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, replace_unchecked, static_field
from furuta_jax.controllers.swing_up import wrap_angle
from furuta_jax.model.params import FurutaParams
from furuta_jax.rig.actuator import Actuator, DCMotor
from furuta_jax.rig.friction import Friction
from furuta_jax.rig.sensors import Sensors, filtered_velocity
from furuta_jax.sim.closed_loop import N_INTEGRALS, rhs
from furuta_jax.sim.sampled import _Hold
from furuta_jax.solvers import RK4

__all__ = ["EnvParams", "EnvState", "TASKS", "reset", "step", "observe", "batch_reset", "batch_step"]

TASKS = ("balance", "swing_up")
"""Start states: near upright (|phi1|, |phi2| <= 0.1 rad) or hanging (phi2 = pi +- 0.05 rad), at rest."""


@pytree_dataclass
class EnvParams:
    """An environment's plant and rig (all SI units).

    Attributes:
        plant: :class:`~furuta_jax.model.params.FurutaParams`.
        friction: joint friction (:class:`~furuta_jax.rig.friction.Friction`).
        actuator: torque limit and motor (:class:`~furuta_jax.rig.actuator.Actuator`).
        sensors: encoders, noise and velocity filter (:class:`~furuta_jax.rig.sensors.Sensors`;
            its ``seed`` is replaced per episode by one drawn at reset).
        action_bound: the action's bound (N m, or V with ``volts``) > 0.
        Ts: sample period = step length (s), static. n_sub: RK4 steps per sample (static, >= 1).
        volts: the action is the motor voltage (static; needs a motor).
        task: ``"balance"`` or ``"swing_up"`` (static). max_steps: truncation (static).
        arm_limit: |phi1| that ends the episode (rad, > 0).
    """

    plant: FurutaParams
    friction: Friction = Friction()
    actuator: Actuator = Actuator()
    sensors: Sensors = Sensors()
    action_bound: Any = 2.0
    Ts: float = static_field(default=1e-3)
    n_sub: int = static_field(default=1)
    volts: bool = static_field(default=False)
    task: str = static_field(default="balance")
    max_steps: int = static_field(default=5000)
    arm_limit: Any = 2.0 * math.pi

    def __check_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {list(TASKS)}; got {self.task!r}")
        if self.volts and self.actuator.motor is None:
            raise ValueError("volts: the action is a voltage only for a rig with a motor (preset='qube_servo2')")
        check("Ts", self.Ts, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (s)")
        check("n_sub", self.n_sub, isinstance(self.n_sub, int) and self.n_sub >= 1, "an integer >= 1")
        check("max_steps", self.max_steps, isinstance(self.max_steps, int) and self.max_steps >= 1, "an integer >= 1")
        check("action_bound", self.action_bound, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (N m or V)")
        check("arm_limit", self.arm_limit, lambda v: v > 0, "> 0 (rad)")

    @property
    def torque_scale(self):
        """The torque (N m) the reward's effort term is scaled by."""
        if not self.volts:
            return self.action_bound
        m = self.actuator.motor
        return m.gear * m.kt * self.action_bound / m.R


class EnvState(NamedTuple):
    """An environment between steps.

    Attributes:
        z: true plant state [phi1, phi1dot, phi2, phi2dot] (rad, rad/s), (4,).
        reading: the last angle reading (2,) (rad). velocity: the velocity estimate (2,) (rad/s).
        k: samples taken (int32). seed: the episode's sensor-noise seed (uint32). u: last applied torque (N m).
    """

    z: jnp.ndarray
    reading: jnp.ndarray
    velocity: jnp.ndarray
    k: jnp.ndarray
    seed: jnp.ndarray
    u: jnp.ndarray


def _read(params: EnvParams, seed, z, k):
    return replace_unchecked(params.sensors, seed=seed).read(jnp.stack([z[0], z[2]]), k)


def observe(state: EnvState) -> jnp.ndarray:
    """The observation (4,): [phi1, phi1dot, phi2 wrapped, phi2dot] as the rig's controller sees them."""
    return jnp.stack([state.reading[0], state.velocity[0], wrap_angle(state.reading[1]), state.velocity[1]])


def reset(params: EnvParams, key) -> tuple[EnvState, jnp.ndarray]:
    """(state, observation) of a new episode drawn with the PRNG key ``key``."""
    k_angles, k_seed = jax.random.split(key)
    dtype = jnp.result_type(float)
    draw = jax.random.uniform(k_angles, (2,), dtype, -1.0, 1.0)
    if params.task == "balance":
        phi1, phi2 = 0.1 * draw[0], 0.1 * draw[1]
    else:
        phi1, phi2 = 0.1 * draw[0], jnp.pi + 0.05 * draw[1]
    zero = jnp.zeros((), dtype)
    z = jnp.stack([phi1, zero, phi2, zero])
    seed = jax.random.randint(k_seed, (), 0, 2**31 - 1).astype(jnp.uint32)
    k0 = jnp.zeros((), jnp.int32)
    state = EnvState(z, _read(params, seed, z, k0), jnp.zeros(2, dtype), k0, seed, zero)
    return state, observe(state)


@pytree_dataclass
class _VoltageHold(_Hold):
    """A voltage held over the sample: the motor's torque at the true arm rate (what the amplifier gives)."""

    motor: DCMotor | None = None

    def control(self, xc, z, t):
        return self.motor.torque_of_volts(self.u, z[1])


def _applied_law(params: EnvParams, action):
    """(hold law, actuator) that turn the held action into the applied torque inside the plant's RK4."""
    if params.volts:  # the law gives the motor's torque; the actuator keeps only the current limit
        return _VoltageHold(action, params.actuator.motor), Actuator(u_max=params.actuator.u_max)
    return _Hold(jnp.clip(action, -params.action_bound, params.action_bound)), params.actuator


def step(params: EnvParams, state: EnvState, action) -> tuple[EnvState, jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """(state, observation, reward, terminated, truncated) after holding ``action`` (N m, or V) for one sample."""
    dtype = state.z.dtype
    action = jnp.asarray(action, dtype).reshape(())
    hold, actuator = _applied_law(params, action)
    dt = params.Ts / params.n_sub
    rk4 = RK4(dt)
    zero = jnp.zeros((), dtype)
    d = ((zero, zero),) * 3

    def f(ts, ds, y):
        return rhs(hold, params.plant, ts, ds, y, actuator, params.friction)

    def substep(i, carry):
        x, u = carry
        x, u_i, _ = rk4.step(f, hold, x, state.k * params.Ts + i * dt, d, None, 0)
        return x, jnp.where(i == 0, u_i, u)

    x0 = tuple(state.z[i] for i in range(4)) + tuple(zero for _ in range(N_INTEGRALS))
    x, u = jax.lax.fori_loop(0, params.n_sub, substep, (x0, zero))
    z = jnp.stack(x[:4])
    k = state.k + 1
    reading = _read(params, state.seed, z, k)
    velocity = filtered_velocity(params.sensors.filter_pole(params.Ts), state.velocity, reading, state.reading, params.Ts)
    new = EnvState(z, reading, velocity, k, state.seed, u)
    reward = jnp.cos(z[2]) - 0.1 * z[0] ** 2 - 0.01 * (u / params.torque_scale) ** 2
    terminated = (jnp.abs(z[0]) > params.arm_limit) | ~jnp.all(jnp.isfinite(z))
    truncated = k >= params.max_steps
    return new, observe(new), jnp.where(jnp.isfinite(reward), reward, -10.0), terminated, truncated


def batch_reset(params: EnvParams, keys) -> tuple[EnvState, jnp.ndarray]:
    """:func:`reset` of a batch of environments, one per key (keys (N, 2))."""
    return jax.vmap(reset, in_axes=(None, 0))(params, keys)


def batch_step(params: EnvParams, states: EnvState, actions):
    """:func:`step` of a batch of environments (states batched, actions (N,) or (N, 1))."""
    return jax.vmap(step, in_axes=(None, 0, 0))(params, states, actions)
