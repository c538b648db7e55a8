"""The closed loop's right-hand side: plant + controller (+ observer) + rig parts + disturbances.

The flat closed-loop state is x = [z (4), controller state (n), rig-part states (m),
running integrals (9)]. The integrals are the IAE, ITAE, ISE, ITSE of phi1 and phi2
(reference 0) and the effort of the applied torque, so metrics need no stored trajectory.
The controller and its observer see only the measured state z; the plant uses its own
parameters (so parameter variations live in the plant only), its joint friction
(:mod:`furuta_jax.rig.friction`), the torque of the actuator (:mod:`furuta_jax.rig.actuator`)
through the gear (:mod:`furuta_jax.rig.backlash`, if any) and the external disturbance.

A rig part with a state of its own (:class:`RigState`: the slew-limited drive's u_a, the
gear's play and motor rate) gets a slot of the closed-loop state after the controller's,
in the order of :func:`rig_parts`; the loops integrate it with the plant, the solvers'
exactly integrated part stays the controller's block.
"""

from __future__ import annotations

from typing import Protocol

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal import host_eval
from furuta_jax._internal.linalg import sincos
from furuta_jax._internal.pytree import is_concrete
from furuta_jax.rig.actuator import Actuator
from furuta_jax.rig.backlash import Backlash
from furuta_jax.disturbances import Disturbance
from furuta_jax.model.dynamics import _dynamics
from furuta_jax.rig.friction import Friction
from furuta_jax.model.params import FurutaParams

__all__ = ["N_INTEGRALS", "RigState", "rig_parts", "rig_size", "initial_state", "closed_loop_rhs",
           "closed_loop_jacobian"]

N_INTEGRALS = 9  # IAE, ITAE, ISE, ITSE of phi1 then phi2, then the effort integral of u^2


class RigState(Protocol):
    """What the loop calls for every rig part with a state of its own.

    Attributes:
        state_size: length m_i of the part's state (static; 0: none, the part takes no slot).
    """

    state_size: int

    def init(self, z0) -> jnp.ndarray:
        """The part's state at t = 0, (m_i,), from the plant's initial state z0 (4,)."""

    def check_state(self, dtype) -> jnp.ndarray:
        """The part's state (m_i,) at which the step-size rule samples its rates (the plant upright)."""

    def state_rhs(self, state: tuple, z: tuple, u, params) -> tuple:
        """The part's state derivative (m_i scalars) from its state (m_i scalars), the plant
        state z (4 scalars), the torque entering the part (N m: the command for the
        actuator, the actuator's torque for the gear) and the plant's parameters."""


def rig_parts(actuator: Actuator | None = None, backlash: Backlash | None = None) -> tuple:
    """The rig parts with a state, in the order of their slots: the actuator's drive, then the gear."""
    return tuple(p for p in (actuator, backlash) if p is not None and p.state_size)


def rig_size(actuator: Actuator | None = None, backlash: Backlash | None = None) -> int:
    """m, the length of the rig parts' slot of the closed-loop state."""
    return sum(p.state_size for p in rig_parts(actuator, backlash))


def initial_state(controller, z0, actuator: Actuator | None = None, backlash: Backlash | None = None) -> jnp.ndarray:
    """Flat closed-loop state at t = 0: [z0, controller.init(z0), each rig part's init(z0), zeros(N_INTEGRALS)]."""
    z0 = jnp.asarray(z0)
    rig = [p.init(z0) for p in rig_parts(actuator, backlash)]
    return jnp.concatenate([z0, controller.init(z0), *rig, jnp.zeros(N_INTEGRALS, z0.dtype)])


# The integrator works on the closed-loop state unstacked: a tuple of scalars, one per
# component. Under vmap each component is a contiguous (N,) array (structure of
# arrays), and no slices or concatenates of a flat (N, 17) state reach XLA, so the
# whole step compiles to a handful of loop fusions instead of dozens of small ones.
def unstack(v, n: int) -> tuple:
    # One split, not n reads: reverse mode transposes it to one concatenate, where each read
    # became a pad to the vector's length and a sum (two kernels per component; ~8 % of a gradient).
    return tuple(a[0] for a in jax.lax.split(v, [1] * n)) if n else ()


def stack(parts, dtype) -> jnp.ndarray:
    return jnp.stack(parts) if parts else jnp.zeros((0,), dtype)


def _rig_states(xs: tuple, start: int, actuator, backlash) -> tuple:
    """(drive state, gear state): the rig slot of the unstacked state xs from index ``start``."""
    out = []
    for part in (actuator, backlash):
        m = 0 if part is None else part.state_size
        out.append(tuple(xs[start : start + m]))
        start += m
    return tuple(out)


def torques(controller, xs: tuple, t, actuator: Actuator | None = None, backlash: Backlash | None = None,
            params: FurutaParams | None = None, w_measured=None):
    """(command, applied torque u, arm torque) at the unstacked state xs and t: the
    controller's command, the actuator's torque (what the rig measures) and the torque the
    plant gets (u, or the gear's with backlash, which needs the plant's ``params``).
    ``w_measured``: the arm rate the controller measured (a motor driven in volts uses it; ``None``: the true one)."""
    n = controller.state_size
    z = jnp.stack(xs[:4])
    u_cmd = controller.control(stack(xs[4 : 4 + n], z.dtype), z, t)
    drive, gear = _rig_states(xs, 4 + n, actuator, backlash)
    w_motor = xs[1] if backlash is None else backlash.motor_rate(gear, xs[:4])
    u = u_cmd if actuator is None else actuator.applied(u_cmd, drive, w_motor, w_measured)
    tau = u if backlash is None else backlash.torque(gear, xs[:4], params)
    return u_cmd, u, tau


def rhs(controller, params, t, d: tuple, xs: tuple, actuator: Actuator | None = None, friction: Friction | None = None,
        backlash: Backlash | None = None, w_measured=None):
    """:func:`closed_loop_rhs` on the unstacked state with the disturbances ``d = (d_c1, d_c2)``
    at t given (``w_measured``: :func:`torques`); returns (xdot tuple, applied u, margin)."""
    n = controller.state_size
    z = jnp.stack(xs[:4])
    xc = stack(xs[4 : 4 + n], z.dtype)
    u_cmd, u, tau = torques(controller, xs, t, actuator, backlash, params, w_measured)
    plant = params if backlash is None else backlash.arm_params(params)  # the arm without the gear's motor side
    sc = sincos(xs[2])  # reverse mode keeps them (furuta_jax._internal.linalg.sincos)
    if friction is not None and friction.active:
        f1, f2 = friction.torques(xs[1], xs[3])
        f = unstack(_dynamics(plant, z, tau - f1, *sc, -f2), 4)
    else:  # no friction terms at all: the frictionless program is traced unchanged
        f = unstack(_dynamics(plant, z, tau, *sc), 4)
    d1, d2 = d
    zdot = (f[0], f[1] + d1, f[2], f[3] + d2)
    u_obs = u_cmd if actuator is not None and actuator.observer_input == "commanded" else u
    xcdot = unstack(controller.state_rhs(xc, z, u_obs, jnp.stack(zdot)), n)
    # The rig slot: each part's derivative from the torque entering it.
    drive, gear = _rig_states(xs, 4 + n, actuator, backlash)
    if actuator is not None and actuator.state_size:
        xcdot = xcdot + tuple(actuator.state_rhs(drive, xs[:4], u_cmd, params))
    if backlash is not None:
        xcdot = xcdot + tuple(backlash.state_rhs(gear, xs[:4], u, params))
    a1, a2 = jnp.abs(xs[0]), jnp.abs(xs[2])
    s1, s2 = xs[0] ** 2, xs[2] ** 2
    integrands = (a1, t * a1, s1, t * s1, a2, t * a2, s2, t * s2, u**2)
    return zdot + xcdot + integrands, u, controller.singularity_margin(z)


def closed_loop_rhs(controller, params: FurutaParams, disturbance: Disturbance, t, x, *,
                    actuator: Actuator | None = None, friction: Friction | None = None,
                    backlash: Backlash | None = None):
    """Derivative of the flat closed-loop state x (4 + n + m + 9,) at time t (s); m =
    :func:`rig_size` of the ``actuator`` and ``backlash`` (see :func:`initial_state`).

    Returns (xdot, applied u (N m), singularity margin).
    """
    x = jnp.asarray(x)
    d = disturbance(jnp.asarray(t, x.dtype))
    xdot, u, margin = rhs(controller, params, t, (d[0], d[1]), unstack(x, x.shape[0]), actuator, friction, backlash)
    return jnp.stack(xdot), u, margin


def _jacobian(controller, params, actuator, friction, backlash):
    dtype = jnp.result_type(float)
    y0 = jnp.concatenate([jnp.zeros(4 + controller.state_size, dtype),
                          *(p.check_state(dtype) for p in rig_parts(actuator, backlash))])
    n = y0.shape[0]

    def f(y):
        xs = unstack(y, n) + tuple(jnp.zeros((), dtype) for _ in range(N_INTEGRALS))
        zero = jnp.zeros((), dtype)
        return jnp.stack(rhs(controller, params, zero, (zero, zero), xs, actuator, friction, backlash)[0][:n])

    return jax.jacfwd(f)(y0)


_jacobian_jit = jax.jit(_jacobian)


def _outside_trace() -> bool:
    try:
        from jax._src.core import trace_state_clean
    except ImportError:  # a JAX without it: compile, as under a trace
        return False
    return trace_state_clean()


def closed_loop_jacobian(controller, params: FurutaParams, actuator: Actuator | None = None,
                         friction: Friction | None = None, backlash: Backlash | None = None) -> np.ndarray:
    """Jacobian (4 + n + m, 4 + n + m) of [z', xc', rig slot'] at the upright equilibrium (z = 0,
    xc = 0, t = 0, no disturbance; each rig part at its ``check_state``: the drive at rest,
    the gear just in contact): the rates the solvers' step-size rules are checked against.

    Concrete inputs outside a trace: the traced program run with NumPy
    (:mod:`furuta_jax._internal.host_eval`), no XLA compilation; else (or where the program
    needs a primitive that runs only compiled) one compiled program."""
    args = (controller, params, actuator, friction, backlash)
    if is_concrete(*args) and _outside_trace():
        try:
            return np.asarray(host_eval.evaluate(_jacobian_jit, *args))
        except host_eval.Unsupported:
            pass
    out = _jacobian_jit(controller, params, actuator, friction, backlash)  # one compiled program (cold start: ~0.5 s)
    if isinstance(out, jax.core.Tracer):  # called while tracing (simulate under jit): evaluate op by op
        with jax.ensure_compile_time_eval():
            out = _jacobian_jit(controller, params, actuator, friction, backlash)
    return np.asarray(out)
