"""Nonlinear disturbance observer (NDO) of the paper's (5)-(6).

The observer runs on the linear nominal model: for channel j (j = 1: arm velocity z2,
j = 2: pendulum velocity z4) the true motion is written z' = a_j + b_j u - d_j with
a_j + b_j u the row of A z + B u, so the lumped disturbance d_j holds the nonlinearity,
the parameter error and the external disturbance (docs/interpretation.md, "Observer model"). With
e = zhat - z the observer is

    dhat'  = k_d e
    zhat'  = a_j + b_j u - k_z e - dhat

and its error dynamics have characteristic polynomial s^2 + k_z s + k_d.

Gain assignment (docs/interpretation.md, "Observer gain assignment"): ``"as_printed"`` reads (5)-(6) literally,
(k_d, k_z) = (p1, p2) and (p3, p4); ``"swapped"`` exchanges the roles,
(k_d, k_z) = (p2, p1) and (p4, p3).

Observer state, shape (4,): ``[e2, d1hat, e4, d2hat]`` with e2 = z2hat - z2 and
e4 = z4hat - z4 (rad/s; dhat in rad/s^2). The estimate is zhat = z + e. Storing the
error instead of zhat is a change of variables, not of the observer: it makes the
stiff observer modes (pole -28000 rad/s with the printed gains) driven by the lumped
disturbance, a plant-rate signal, instead of by p2 z2, which is what lets
``solver="lawson_rk4"`` take steps set by the plant.
"""

from __future__ import annotations

import functools
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.arguments import real_array
from furuta_jax.model import paper
from furuta_jax._internal.linalg import dot, matvec, parts

__all__ = ["ASSIGNMENTS", "channel_gains", "observer_matrix", "observer_poles", "observer_init", "observer_estimates", "observer_rhs", "lumped_disturbance",
           "observer_gains_for_poles"]

ASSIGNMENTS = ("as_printed", "swapped")
Assignment = Literal["as_printed", "swapped"]
_VELOCITY_ROWS = (1, 3)


def channel_gains(p: jnp.ndarray, assignment: Assignment = "as_printed") -> tuple[jnp.ndarray, jnp.ndarray]:
    """(k_d, k_z), each shape (..., 2), for the two channels from p = [p1, p2, p3, p4] (..., 4)."""
    if assignment not in ASSIGNMENTS:
        raise ValueError(f"assignment must be one of {ASSIGNMENTS}; got {assignment!r}")
    xp = np if isinstance(p, np.ndarray) else jnp
    p = xp.asarray(p)
    printed = (xp.stack([p[..., 0], p[..., 2]], -1), xp.stack([p[..., 1], p[..., 3]], -1))
    return printed if assignment == "as_printed" else printed[::-1]


def observer_matrix(p: jnp.ndarray, assignment: Assignment = "as_printed") -> jnp.ndarray:
    """The observer's linear self-coupling L (..., 4, 4): xhat' = L xhat + (terms in z, u, z').

    Block diagonal, [[-k_z, -1], [k_d, 0]] per channel; its eigenvalues are the observer
    error poles, and it is the stiff part of the closed loop. ``p``: (..., 4) gains; a NumPy
    ``p`` gives a NumPy L (the step-size rules on the host: no compiled program), else a JAX array.
    """
    real_array("p", p, last=(4,), finite=False)
    if assignment not in ASSIGNMENTS:
        raise ValueError(f"assignment must be one of {ASSIGNMENTS}; got {assignment!r}")
    if isinstance(p, np.ndarray):
        return _blocks(*channel_gains(p, assignment), np)
    return _observer_matrix(p, assignment)


def _blocks(kd, kz, xp):
    """L of :func:`observer_matrix` from the channel gains (..., 2), in the array module ``xp``."""
    zero = xp.zeros_like(kd[..., 0])
    rows = []
    for j in range(2):
        top, low = [zero] * 4, [zero] * 4
        top[2 * j], top[2 * j + 1], low[2 * j] = -kz[..., j], zero - 1.0, kd[..., j]
        rows += [xp.stack(top, -1), xp.stack(low, -1)]
    return xp.stack(rows, -2)


@functools.partial(jax.jit, static_argnames="assignment")
def _observer_matrix(p: jnp.ndarray, assignment: Assignment = "as_printed") -> jnp.ndarray:
    return _blocks(*channel_gains(p, assignment), jnp)


def observer_poles(p, assignment: Assignment = "as_printed") -> np.ndarray:
    """Observer error poles (rad/s) of a gain set: roots of s^2 + k_z s + k_d per channel.

    Returns a complex array of shape (4,): channel 1 (arm) poles, then channel 2 (pendulum).
    """
    p = real_array("p", p, shape=(4,))
    kd, kz = (np.asarray(g, dtype=float) for g in channel_gains(np.asarray(p, dtype=float), assignment))
    return np.concatenate([np.roots([1.0, kz[j], kd[j]]).astype(complex) for j in range(2)])


def observer_init(z0: jnp.ndarray) -> jnp.ndarray:
    """Observer state at t = 0: velocity estimates equal to the measured ones (e = 0), dhat = 0."""
    return jnp.zeros(4, dtype=jnp.result_type(z0))


def observer_estimates(xhat: jnp.ndarray, z: jnp.ndarray) -> jnp.ndarray:
    """[z2hat, d1hat, z4hat, d2hat] from the observer state and the measured state."""
    xp = np if isinstance(xhat, np.ndarray) and isinstance(z, np.ndarray) else jnp  # NumPy in, NumPy out (figures)
    return xp.stack([z[..., 1] + xhat[..., 0], xhat[..., 1], z[..., 3] + xhat[..., 2], xhat[..., 3]], axis=-1)


def observer_rhs(xhat, z, u, zdot, A, B, p, assignment: Assignment = "as_printed") -> jnp.ndarray:
    """Time derivative of the observer state [e2, d1hat, e4, d2hat], shape (4,).

    Args:
        xhat: observer state. z: measured plant state (4,). u: applied torque (N m).
        zdot: the plant's true state derivative (4,) (only to move zhat' into error form).
        A, B: nominal linear model (4, 4), (4,). p: gains [p1, p2, p3, p4] (> 0).
    """
    kd, kz = (parts(g, 2) for g in channel_gains(p, assignment))
    xhat, zdot = parts(xhat, 4), parts(zdot, 4)
    out = []
    for j, row in enumerate(_VELOCITY_ROWS):
        e, dhat = xhat[2 * j], xhat[2 * j + 1]
        nominal = dot(A[row], z) + B[row] * u
        # zhat' = nominal - kz e - dhat, so e' = zhat' - z' with z' the true derivative.
        out += [nominal - zdot[row] - kz[j] * e - dhat, kd[j] * e]
    return jnp.stack(out)


def lumped_disturbance(zdot: jnp.ndarray, z: jnp.ndarray, u, A, B) -> jnp.ndarray:
    """True lumped disturbances [d1, d2] = rows 2, 4 of (A z + B u - zdot), shape (2,)."""
    residual = matvec(A, z) + B * u - zdot
    return jnp.stack([residual[1], residual[3]])


def observer_gains_for_poles(assignment: str, kd=(paper.P_GAINS[1], paper.P_GAINS[3]),
                             kz=(paper.P_GAINS[0], paper.P_GAINS[2])) -> tuple[float, float, float, float]:
    """p (4,) whose channel gains under ``assignment`` are (k_d, k_z) per channel (1/s^2, 1/s).

    The defaults are the paper's gains read with the ``"swapped"`` assignment:
    k_d = (28000, 1500), k_z = (600, 50), i.e. error poles at the roots of
    s^2 + 600 s + 28000 (arm) and s^2 + 50 s + 1500 (pendulum), rad/s.
    """
    if assignment not in ASSIGNMENTS:
        raise ValueError(f"--assignment must be one of {list(ASSIGNMENTS)}; got {assignment!r}")
    if assignment == "as_printed":  # (k_d, k_z) = (p1, p2), (p3, p4)
        return (float(kd[0]), float(kz[0]), float(kd[1]), float(kz[1]))
    return (float(kz[0]), float(kd[0]), float(kz[1]), float(kd[1]))  # swapped: (p2, p1), (p4, p3)
