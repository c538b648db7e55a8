"""The closed loop's right-hand side: plant + controller (+ observer) + disturbances.

The flat closed-loop state is x = [z (4), controller state (n), actuator state (0 or 1),
running integrals (9)]. The integrals are the IAE, ITAE, ISE, ITSE of phi1 and phi2
(reference 0) and the effort of the applied torque, so metrics need no stored trajectory.
The controller and its observer see only the measured state z; the plant uses its own
parameters (so parameter variations live in the plant only), its joint friction
(:mod:`furuta_jax.rig.friction`), the applied torque of the actuator
(:mod:`furuta_jax.rig.actuator`) and the external disturbance.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.linalg import sincos
from furuta_jax.rig.actuator import Actuator
from furuta_jax.disturbances import Disturbance
from furuta_jax.model.dynamics import _dynamics
from furuta_jax.rig.friction import Friction
from furuta_jax.model.params import FurutaParams

__all__ = ["N_INTEGRALS", "initial_state", "closed_loop_rhs", "closed_loop_jacobian"]

N_INTEGRALS = 9  # IAE, ITAE, ISE, ITSE of phi1 then phi2, then the effort integral of u^2


def initial_state(controller, z0, actuator: Actuator | None = None) -> jnp.ndarray:
    """Flat closed-loop state at t = 0: [z0, controller.init(z0), actuator state (u_a = 0 if any), zeros(N_INTEGRALS)]."""
    z0 = jnp.asarray(z0)
    controller = actuator.extend(controller) if actuator is not None else controller
    return jnp.concatenate([z0, controller.init(z0), jnp.zeros(N_INTEGRALS, z0.dtype)])


# The integrator works on the closed-loop state unstacked: a tuple of scalars, one per
# component. Under vmap each component is a contiguous (N,) array (structure of
# arrays), and no slices or concatenates of a flat (N, 17) state reach XLA, so the
# whole step compiles to a handful of loop fusions instead of dozens of small ones.
def unstack(v, n: int) -> tuple:
    return tuple(v[i] for i in range(n))


def stack(parts, dtype) -> jnp.ndarray:
    return jnp.stack(parts) if parts else jnp.zeros((0,), dtype)


def rhs(controller, params, t, d: tuple, xs: tuple, actuator: Actuator | None = None, friction: Friction | None = None):
    """:func:`closed_loop_rhs` on the unstacked state with the disturbances ``d = (d_c1, d_c2)``
    at t given; returns (xdot tuple, applied u, margin). With a slew-limited ``actuator``
    the controller must be ``actuator.extend(controller)``."""
    n = controller.state_size
    m = 0 if actuator is None else actuator.state_size
    z = jnp.stack(xs[:4])
    xc = stack(xs[4 : 4 + n], z.dtype)
    u_cmd = controller.control(xc, z, t)
    u, drive = (u_cmd, ()) if actuator is None else actuator.torque(u_cmd, xs[4 + n - m : 4 + n], xs[1])
    if friction is not None and friction.active:
        f1, f2 = friction.torques(xs[1], xs[3])
        f = unstack(_dynamics(params, z, u - f1, *sincos(xs[2]), -f2), 4)
    else:  # no friction terms at all: the frictionless program is traced unchanged
        f = unstack(_dynamics(params, z, u, *sincos(xs[2])), 4)
    d1, d2 = d
    zdot = (f[0], f[1] + d1, f[2], f[3] + d2)
    u_obs = u_cmd if actuator is not None and actuator.observer_input == "commanded" else u
    xcdot = unstack(controller.state_rhs(xc, z, u_obs, jnp.stack(zdot)), n - m) + drive
    a1, a2 = jnp.abs(xs[0]), jnp.abs(xs[2])
    s1, s2 = xs[0] ** 2, xs[2] ** 2
    integrands = (a1, t * a1, s1, t * s1, a2, t * a2, s2, t * s2, u**2)
    return zdot + xcdot + integrands, u, controller.singularity_margin(z)


def closed_loop_rhs(controller, params: FurutaParams, disturbance: Disturbance, t, x, *,
                    actuator: Actuator | None = None, friction: Friction | None = None):
    """Derivative of the flat closed-loop state x (4 + n + m + 9,) at time t (s); m = 1 with a
    slew-limited ``actuator`` (see :func:`initial_state`), else 0.

    Returns (xdot, applied u (N m), singularity margin).
    """
    x = jnp.asarray(x)
    controller = actuator.extend(controller) if actuator is not None else controller
    d = disturbance(jnp.asarray(t, x.dtype))
    xdot, u, margin = rhs(controller, params, t, (d[0], d[1]), unstack(x, x.shape[0]), actuator, friction)
    return jnp.stack(xdot), u, margin


def _jacobian(controller, params, actuator, friction):
    n = 4 + controller.state_size
    dtype = jnp.result_type(float)

    def f(y):
        xs = unstack(y, n) + tuple(jnp.zeros((), dtype) for _ in range(N_INTEGRALS))
        zero = jnp.zeros((), dtype)
        return jnp.stack(rhs(controller, params, zero, (zero, zero), xs, actuator, friction)[0][:n])

    return jax.jacfwd(f)(jnp.zeros(n, dtype))


_jacobian_jit = jax.jit(_jacobian)


def closed_loop_jacobian(controller, params: FurutaParams, actuator: Actuator | None = None,
                         friction: Friction | None = None) -> np.ndarray:
    """Jacobian (4 + n + m, 4 + n + m) of [z', xc', u_a'] at the upright equilibrium (z = 0,
    xc = 0, t = 0, no disturbance): the rates the solvers' step-size rules are checked
    against. ``controller`` is extended by the ``actuator``'s state (m = 0 or 1) here."""
    controller = actuator.extend(controller) if actuator is not None else controller
    out = _jacobian_jit(controller, params, actuator, friction)  # one compiled program (cold start: ~1 s)
    if isinstance(out, jax.core.Tracer):  # called while tracing (simulate under jit): evaluate op by op
        with jax.ensure_compile_time_eval():
            out = _jacobian_jit(controller, params, actuator, friction)
    return np.asarray(out)
