"""Sampled-data control: the controller and its observer run at a sample period Ts on
sensor readings, the torque is held between samples (zero-order hold), and the plant is
integrated with RK4 at ``dt`` in between.

Per sample k (t_k = k Ts):

1. the sensors read the angles: Gaussian noise (``noise_std``, rad, seeded) is added and the
   result quantized to the encoder resolution 2 pi / ``encoder_counts``; the velocities
   come from a first-order filtered difference of the readings
   (v_k = a v_{k-1} + (1 - a) (theta_k - theta_{k-1}) / Ts, a = exp(-2 pi f_c Ts)),
   starting at rest, or are the exact ones (``velocity="exact"``, full-state measurement);
2. the controller computes u_k from the reading (``Controller.sampled_control``);
3. the command held over [t_k, t_k+1) is u_k, or u_{k-1} with a one-sample delay
   (``delay=True``; 0 over the first sample); the actuator (``SimConfig.actuator``: limits,
   motor, slew rate) turns it into the applied torque, friction and the gear's backlash
   (``SimConfig.backlash``) act in the plant;
4. the controller's state advances one sample with the applied torque held
   (``Controller.sampled_update``; the NDO's linear part is discretised exactly).

The plant alone is integrated between samples, with classic RK4 at the solver's dt (the
observer, the stiff part, is advanced exactly per sample). Quantization uses a straight-through derivative (value quantized, derivative 1), so
gradients with respect to gains keep the feedback path. Status events are checked at the
samples (``t_event`` has the resolution Ts).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from furuta_jax._internal.pytree import pytree_dataclass
from furuta_jax.sim.loops import _advance, _finish, _start
from furuta_jax.sim.closed_loop import N_INTEGRALS, rhs, rig_parts
from furuta_jax.controllers.base import Controller
from furuta_jax.rig.sensors import VELOCITY_SOURCES, Sampling, Sensors, filtered_velocity  # noqa: F401 (re-exported)
from furuta_jax.sim.result import Trajectory
from furuta_jax.solvers import RK4

__all__ = ["run_sampled", "Sensors", "Sampling", "VELOCITY_SOURCES"]

@pytree_dataclass
class _Hold(Controller):
    """The torque held between samples, as a stateless law for the plant-only RK4 steps."""

    u: Any = 0.0

    def control(self, xc, z, t):
        return self.u + 0.0 * z[0]


class _SampleCarry(NamedTuple):
    loop: Any  # simulation._Carry over (z, integrals)
    s: Any  # the controller's sampled state
    previous: jnp.ndarray  # last angle reading (2,)
    velocity: jnp.ndarray  # filtered velocity estimate (2,)
    pending: jnp.ndarray  # the torque computed at the last sample (for the delay)


def _largest_divisor(n: int, limit: int) -> int:
    """The largest divisor of n that is at most limit (>= 1)."""
    return next(d for d in range(min(limit, n), 0, -1) if n % d == 0)


def run_sampled(controller, params, z0, config, scale):
    """:func:`furuta_jax.sim.simulation.rollout` for ``config.sampling`` set (see the module docstring)."""

    sampling, sensors, dt = config.sampling, config.sampling.sensors, config.dt
    dtype = z0.dtype
    n_sub = int(round(sampling.Ts / dt))
    n_samples = config.n_steps // n_sub
    Ts = n_sub * dt
    rk4 = RK4(dt)
    aux = controller.sampled_prepare(Ts)
    actuator, friction, backlash = config.actuator, config.friction, config.backlash
    m = config.rig_size  # the rig parts' slot (drive, gear) rides with the plant between samples
    a = sensors.filter_pole(Ts)
    angles0 = sensors.read(z0[jnp.array([0, 2])], 0)
    # The velocity filter starts at rest: a rig's first difference needs two readings.
    velocity0 = z0[jnp.array([1, 3])] if sensors.velocity == "exact" else jnp.zeros(2, dtype)
    z_meas0 = jnp.stack([angles0[0], velocity0[0], angles0[1], velocity0[1]])
    rig0 = [p.init(z0) for p in rig_parts(actuator, backlash)]
    start = _SampleCarry(_start(jnp.concatenate([z0, *rig0, jnp.zeros(N_INTEGRALS, dtype)])), controller.sampled_init(z_meas0),
                         angles0, velocity0, jnp.zeros((), dtype))

    def measure(c: _SampleCarry, k):
        z = jnp.stack(c.loop.x[:4])
        angles = jnp.where(k == 0, c.previous, sensors.read(z[jnp.array([0, 2])], k))
        if sensors.velocity == "exact":
            velocity = z[jnp.array([1, 3])]
        else:
            velocity = jnp.where(k == 0, c.velocity, filtered_velocity(a, c.velocity, angles, c.previous, Ts))
        return jnp.stack([angles[0], velocity[0], angles[1], velocity[1]]), angles, velocity

    def sample(state, k):
        c, _ = state
        t = jnp.asarray(k * Ts, dtype)
        z_meas, angles, velocity = measure(c, k)
        u_cmd = controller.sampled_control(c.s, z_meas, t)
        u_held = jnp.where(k == 0, 0.0, c.pending) if sampling.delay else u_cmd
        hold = _Hold(u_held)

        # A motor driven in volts gets the voltage the controller computed from its own rate estimate, held.
        def f(ts, ds, y):
            return rhs(hold, params, ts, ds, y, actuator, friction, backlash, w_measured=z_meas[1])

        def substep(i, state):
            x, u_first = state
            ti = t + i * dt
            table = scale * config.disturbance(jnp.stack([ti, ti + dt / 2, ti + dt]))
            d = tuple((table[j, 0], table[j, 1]) for j in range(3))
            x, u, _ = rk4.step(f, hold, x, ti, d, None, m)
            return x, jnp.where(i == 0, u, u_first)

        # u: the torque the actuator applies at the sample (limits, motor and slew acting on the hold)
        x_new, u = jax.lax.fori_loop(0, n_sub, substep, (c.loop.x, u_held))
        loop = _advance(c.loop, x_new, u, controller.singularity_margin(z_meas), k == 0, t + Ts, config.criteria)
        s = controller.sampled_update(c.s, z_meas, u_held if actuator.observer_input == "commanded" else u, aux)
        keep = loop.alive
        s = jax.tree_util.tree_map(lambda new, old: jnp.where(keep, new, old), s, c.s)
        rig = jnp.stack(loop.x[4 : 4 + m]) if m else None
        return _SampleCarry(loop, s, angles, velocity, u_cmd), Trajectory(t + Ts, jnp.stack(loop.x[:4]), s, u,
                                                                          controller.sliding_variable(z_meas), rig)

    # The state carries the last sample's record, so one loop over the samples of a chunk
    # holds the only copy of the per-sample program (a chunk's last sample is not traced apart).
    def chunk(state, k0, count):
        return jax.lax.fori_loop(0, count, lambda i, st: sample(st, k0 + i), state)

    first = Trajectory(jnp.zeros((), dtype), z0, start.s, jnp.zeros((), dtype), controller.sliding_variable(z0),
                       jnp.stack(start.loop.x[4 : 4 + m]) if m else None)
    every = max(1, (config.save_every or 0) // n_sub) if config.save_every else None
    # Without recording the chunk only sets the checkpoint granularity: a divisor of the samples leaves no remainder loop.
    per_chunk = every or _largest_divisor(n_samples, max(1, min(config.block_steps() // n_sub, n_samples)))
    n_chunks, remainder = divmod(n_samples, per_chunk)

    def body(state, k0):
        state = chunk(state, k0, per_chunk)
        return state, (state[1] if every else None)

    body = jax.checkpoint(body)  # reverse mode keeps a carry per chunk (forward: no change)
    state, records = jax.lax.scan(body, (start, first), jnp.arange(n_chunks) * per_chunk)
    if remainder:
        state = chunk(state, n_chunks * per_chunk, remainder)
    carry = state[0]
    trajectory = None
    if every:
        trajectory = jax.tree_util.tree_map(lambda x, y: jnp.concatenate([x[None], y]), first, records)
    return _finish(carry.loop, m, config, trajectory)
