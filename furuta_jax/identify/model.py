"""The plant in the combinations the data determine, and its open-loop simulation over short segments.

The equations of motion (:func:`furuta_jax.model.dynamics.dynamics`) depend on the five fields
(m2, l1, l2, J1, J2) only through five combinations, with g known:

| name | combination | unit | where it acts |
|---|---|---|---|
| a | J1 + m2 l1^2 | kg m^2 | the arm's inertia with the pendulum upright or hanging (D11 at phi2 = 0) |
| b | m2 l1 l2 | kg m^2 | the coupling of arm and pendulum (D12 = b cos phi2) |
| c | J2 + m2 l2^2 | kg m^2 | the pendulum's inertia about its joint (D22) |
| d | m2 l2^2 | kg m^2 | the arm's extra inertia as the pendulum swings out (D11 - a = d sin^2 phi2) |
| e | m2 l2 g | N m | the pendulum's gravity torque amplitude |

The fields follow from them (g known): m2 l2 = e / g, l2 = d / (m2 l2), m2 = (m2 l2) / l2,
l1 = b / (m2 l2), J1 = a - b^2 / d, J2 = c - d. a, b, c, e are set by any motion; d only by
swings far from upright or hanging (sin^2 phi2 not small). The fit therefore holds d in
(b^2 / a, c) (so that J1, J2 > 0) and adds a weak prior at the uniform-rod convention
J2 = m2 l2^2 / 3, i.e. d = 3 c / 4 (:data:`ROD_J2_RATIO`, as
:meth:`~furuta_jax.model.params.FurutaParams.from_linearization`): where the data fix d the prior
does not matter, where they do not it picks the fields among those with the same a, b, c, e.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from furuta_jax._internal.linalg import sincos
from furuta_jax.model.params import FurutaParams
from furuta_jax.rig.friction import COULOMB_EPS, Friction

__all__ = ["COMBINATIONS", "FRICTION", "KAPPA", "LABELS", "UNITS", "ROD_J2_RATIO", "combinations", "fields",
           "derivative", "simulate_segment"]

COMBINATIONS = ("a", "b", "c", "d", "e")
"""Names of the plant's combinations (module docstring)."""
FRICTION = ("b1", "tau_c1", "b2", "tau_c2")
"""Joint friction: viscous b1, b2 (N m s/rad) and Coulomb tau_c1, tau_c2 (N m, smoothed by tanh(w / eps))."""
KAPPA = COMBINATIONS + FRICTION
"""The fitted physical quantities, in order (the vector kappa, shape (9,))."""
LABELS = {"a": "J1 + m2 l1^2", "b": "m2 l1 l2", "c": "J2 + m2 l2^2", "d": "m2 l2^2", "e": "m2 l2 g",
          "b1": "b1 (arm viscous)", "tau_c1": "tau_c1 (arm Coulomb)", "b2": "b2 (pendulum viscous)",
          "tau_c2": "tau_c2 (pendulum Coulomb)"}
UNITS = {"a": "kg m^2", "b": "kg m^2", "c": "kg m^2", "d": "kg m^2", "e": "N m", "b1": "N m s/rad", "tau_c1": "N m",
         "b2": "N m s/rad", "tau_c2": "N m", "m2": "kg", "l1": "m", "l2": "m", "J1": "kg m^2", "J2": "kg m^2"}
ROD_J2_RATIO = 1.0 / 3.0
"""The convention J2 / (m2 l2^2) of a uniform rod about its centre of gravity (the prior on d)."""


def combinations(params: FurutaParams) -> jnp.ndarray:
    """(a, b, c, d, e) of a plant, shape (5,) (units in the module docstring)."""
    p = params
    return jnp.stack([p.J1 + p.m2 * p.l1**2, p.m2 * p.l1 * p.l2, p.J2 + p.m2 * p.l2**2, p.m2 * p.l2**2, p.m2 * p.l2 * p.g])


def fields(kappa, g: float = 9.81) -> dict:
    """The fields m2, l1, l2, J1, J2, g of the combinations ``kappa[:5]`` (module docstring); jnp scalars."""
    a, b, c, d, e = (kappa[i] for i in range(5))
    m2l2 = e / g
    l2 = d / m2l2
    return {"m2": m2l2 / l2, "l1": b / m2l2, "l2": l2, "J1": a - b**2 / d, "J2": c - d, "g": g}


def _rates(kappa, z, u, b_emf):
    """dz/dt as 4 values from the 9 values ``kappa`` and the 4 of ``z`` (scalars or arrays of one
    shape): the equations of motion of :func:`furuta_jax.model.dynamics.dynamics` written in the
    combinations, D11 = a + d sin^2 phi2, D12 = b cos phi2, D22 = c, with the friction torques and
    the back-EMF term at the arm. Through the fields instead the same values to rounding, at more
    operations: every use of a combination there is a product of fields (m2 l1 l2 from m2, l1, l2),
    and in reverse mode each of those is a cotangent more."""
    a, b, c, d, e, *coulomb = kappa
    _, w1, phi2, w2 = z
    f1, f2 = Friction(b1=coulomb[0], tau_c1=coulomb[1], b2=coulomb[2], tau_c2=coulomb[3], eps=COULOMB_EPS).torques(w1, w2)
    # the simulator's vectorised sin and cos (furuta_jax._internal.linalg): XLA:CPU's float64 ones run
    # one element at a time and were half of a segment's simulation
    sin, cos = sincos(phi2)
    h = d * sin * cos
    d11 = a + d * sin**2
    d12 = b * cos
    r1 = u - f1 - b_emf * w1 - 2.0 * h * w1 * w2 + b * sin * w2**2
    r2 = h * w1**2 + e * sin - f2
    det = d11 * c - d12**2
    return w1, (c * r1 - d12 * r2) / det, w2, (d11 * r2 - d12 * r1) / det


def derivative(kappa, z, u, b_emf, g: float = 9.81):
    """dz/dt (4,) of the plant with friction at state z (4,) under the arm torque u (N m); ``b_emf``
    (N m s/rad): a known extra viscous term at the arm (a motor's back-EMF when u came from volts).
    ``g`` (m/s^2) does not enter: the combination e = m2 l2 g carries it."""
    return jnp.stack(_rates(tuple(kappa[i] for i in range(9)), tuple(z[i] for i in range(4)), u, b_emf))


def simulate_segment(kappa, z0, u, dt, b_emf, g: float = 9.81, substeps: int = 2):
    """The states (L, 4) at the L samples of a segment: RK4, ``substeps`` steps per sample period ``dt``
    (s), the torque u[k] (N m) held over [t_k, t_k + dt) (zero-order hold); row 0 is ``z0``. ``g``
    does not enter (:func:`derivative`)."""
    h = dt / substeps
    k = tuple(kappa[i] for i in range(9))

    def axpy(z, a, dz):
        return tuple(zi + a * di for zi, di in zip(z, dz))

    # The state is 4 values (each a lane-wide array once the segments are vmapped), not a (4,) vector:
    # the stacking and indexing of a vector made the forward pass about 2x slower (strided lanes).
    # Reverse mode re-runs each RK4 step from its input and keeps nothing of it: storing any of the
    # step's values (its sines and cosines, or all) costs more here than recomputing them (the
    # gradient of a cost ~3.3x the forward pass, against ~4x keeping sin and cos and ~11x no
    # checkpoint). prevent_cse=False: inside a loop the re-run cannot be merged with the forward.
    @functools.partial(jax.checkpoint, policy=jax.checkpoint_policies.nothing_saveable, prevent_cse=False)
    def rk4(z, uk):
        k1 = _rates(k, z, uk, b_emf)
        k2 = _rates(k, axpy(z, h / 2, k1), uk, b_emf)
        k3 = _rates(k, axpy(z, h / 2, k2), uk, b_emf)
        k4 = _rates(k, axpy(z, h, k3), uk, b_emf)
        return tuple(zi + h / 6 * (a + 2 * b + 2 * c + d) for zi, a, b, c, d in zip(z, k1, k2, k3, k4))

    def sample(z, uk):
        z = jax.lax.fori_loop(0, substeps, lambda _, y: rk4(y, uk), z)
        return z, z

    _, zs = jax.lax.scan(sample, tuple(z0[i] for i in range(4)), u[:-1])
    return jnp.concatenate([z0[None], jnp.stack(zs, -1)])
