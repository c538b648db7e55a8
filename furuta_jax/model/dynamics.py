"""Equations of motion of the rotational (Furuta) pendulum.

State z = [phi1, phi1dot, phi2, phi2dot] (rad, rad/s), phi2 = 0 upright; input u is
the arm torque (N m). The model is the Euler-Lagrange system of the paper's (1) with
the inertia matrix and gravity of (3) and the Coriolis matrix derived from them (the
printed C has two misprints, docs/interpretation.md "Coriolis matrix"). Two independent constructions are
given: the closed form :func:`dynamics` and :func:`dynamics_lagrangian`, which obtains
the same equations from L = T - P by automatic differentiation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from furuta_jax.model.params import FurutaParams
from furuta_jax._internal.arguments import real_array, require
from furuta_jax._internal.linalg import parts

__all__ = [
    "mass_matrix",
    "coriolis_matrix",
    "gravity_vector",
    "dynamics",
    "dynamics_matrix_form",
    "lagrangian",
    "dynamics_lagrangian",
    "energy",
]


def _args(params, **arrays) -> None:
    require("params", params, FurutaParams, "a FurutaParams")
    for name, (value, shape) in arrays.items():
        real_array(name, value, shape=shape, finite=False)


def mass_matrix(params: FurutaParams, phi2: jnp.ndarray) -> jnp.ndarray:
    """D(q) of (3), shape (2, 2), kg m^2."""
    _args(params, phi2=(phi2, None))
    phi2 = jnp.asarray(phi2)
    p = params
    d11 = p.J1 + p.m2 * (p.l1**2 + p.l2**2 * jnp.sin(phi2) ** 2)
    d12 = p.m2 * p.l1 * p.l2 * jnp.cos(phi2)
    d22 = p.J2 + p.m2 * p.l2**2
    return jnp.array([[d11, d12], [d12, d22]])


def coriolis_matrix(params: FurutaParams, z: jnp.ndarray) -> jnp.ndarray:
    """C(q, qdot) from the Christoffel symbols of D, shape (2, 2), kg m^2/s.

    c11 = h phi2dot, c12 = h phi1dot - m2 l1 l2 sin(phi2) phi2dot, c21 = -h phi1dot,
    c22 = 0 with h = m2 l2^2 sin(2 phi2) / 2; D' - 2C is skew-symmetric.
    """
    _args(params, z=(z, (4,)))
    p = params
    _, w1, phi2, w2 = z
    h = 0.5 * p.m2 * p.l2**2 * jnp.sin(2.0 * phi2)
    b = p.m2 * p.l1 * p.l2
    return jnp.array([[h * w2, h * w1 - b * jnp.sin(phi2) * w2], [-h * w1, 0.0]])


def gravity_vector(params: FurutaParams, phi2: jnp.ndarray) -> jnp.ndarray:
    """G(q) of (3), shape (2,), N m."""
    _args(params, phi2=(phi2, None))
    phi2 = jnp.asarray(phi2)
    return jnp.array([0.0, -params.m2 * params.g * params.l2 * jnp.sin(phi2)])


def dynamics(params: FurutaParams, z: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Time derivative of the state, shape (4,).

    Args:
        params: physical parameters.
        z: state [phi1, phi1dot, phi2, phi2dot], shape (4,), rad and rad/s.
        u: arm torque, scalar, N m.
    """
    _args(params, z=(z, (4,)), u=(u, None))
    return _dynamics(params, z, u, jnp.sin(z[2]), jnp.cos(z[2]))


def _dynamics(params: FurutaParams, z, u, sin, cos, u2=None):
    # dynamics() with sin(phi2), cos(phi2) given (the integrator passes vectorised ones);
    # u2: a generalized force at the pendulum joint (friction), None: none, not even a + 0.
    p = params
    _, w1, phi2, w2 = parts(z, 4)
    b = p.m2 * p.l1 * p.l2
    h = p.m2 * p.l2**2 * sin * cos
    d11 = p.J1 + p.m2 * (p.l1**2 + p.l2**2 * sin**2)
    d12 = b * cos
    d22 = p.J2 + p.m2 * p.l2**2
    # Written out (not D^-1 (tau - C qdot - G) with matrices) to keep the hot loop fused;
    # tests check it against the matrix form and the Lagrangian.
    r1 = u - 2.0 * h * w1 * w2 + b * sin * w2**2
    r2 = h * w1**2 + p.m2 * p.g * p.l2 * sin
    if u2 is not None:
        r2 = r2 + u2
    det = d11 * d22 - d12**2
    return jnp.stack([w1, (d22 * r1 - d12 * r2) / det, w2, (d11 * r2 - d12 * r1) / det])


def dynamics_matrix_form(params: FurutaParams, z: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """:func:`dynamics` as D^-1 ([u, 0] - C qdot - G) from :func:`mass_matrix` etc."""
    _args(params, z=(z, (4,)), u=(u, None))
    qdot = jnp.array([z[1], z[3]])
    D = mass_matrix(params, z[2])
    rhs = jnp.array([u, 0.0]) - coriolis_matrix(params, z) @ qdot - gravity_vector(params, z[2])
    qdd = jnp.linalg.solve(D, rhs)
    return jnp.array([z[1], qdd[0], z[3], qdd[1]])


def lagrangian(params: FurutaParams, q: jnp.ndarray, qdot: jnp.ndarray) -> jnp.ndarray:
    """L = T - P (J) with T = qdot^T D(q) qdot / 2 and P = m2 g l2 cos(phi2); q, qdot (2,)."""
    _args(params, q=(q, (2,)), qdot=(qdot, (2,)))
    p = params
    w1, w2 = qdot
    T = 0.5 * (p.J1 + p.m2 * (p.l1**2 + p.l2**2 * jnp.sin(q[1]) ** 2)) * w1**2
    T += p.m2 * p.l1 * p.l2 * jnp.cos(q[1]) * w1 * w2 + 0.5 * (p.J2 + p.m2 * p.l2**2) * w2**2
    return T - p.m2 * p.g * p.l2 * jnp.cos(q[1])


def dynamics_lagrangian(params: FurutaParams, z: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """:func:`dynamics` derived from :func:`lagrangian` by autodiff, shape (4,).

    Solves d/dt dL/dqdot - dL/dq = [u, 0] for qddot.
    """
    _args(params, z=(z, (4,)), u=(u, None))
    q, qdot = jnp.array([z[0], z[2]]), jnp.array([z[1], z[3]])
    M = jax.hessian(lagrangian, argnums=2)(params, q, qdot)
    mixed = jax.jacfwd(jax.grad(lagrangian, argnums=2), argnums=1)(params, q, qdot)
    dL_dq = jax.grad(lagrangian, argnums=1)(params, q, qdot)
    qdd = jnp.linalg.solve(M, jnp.array([u, 0.0]) + dL_dq - mixed @ qdot)
    return jnp.array([z[1], qdd[0], z[3], qdd[1]])


def energy(params: FurutaParams, z: jnp.ndarray) -> jnp.ndarray:
    """Total mechanical energy T + P (J); constant along unforced (u = 0) motion; z (4,)."""
    _args(params, z=(z, (4,)))
    q, qdot = jnp.array([z[0], z[2]]), jnp.array([z[1], z[3]])
    return qdot @ mass_matrix(params, z[2]) @ qdot / 2.0 + params.m2 * params.g * params.l2 * jnp.cos(z[2])
