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
from furuta_jax._internal.remat import STAGE_POLICY, kept
from furuta_jax.model.dynamics import _dynamics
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


def derivative(kappa, z, u, b_emf, g: float = 9.81):
    """dz/dt (4,) of the plant with friction at state z (4,) under the arm torque u (N m); ``b_emf``
    (N m s/rad): a known extra viscous term at the arm (a motor's back-EMF when u came from volts)."""
    params = FurutaParams(**fields(kappa, g))
    friction = Friction(b1=kappa[5], tau_c1=kappa[6], b2=kappa[7], tau_c2=kappa[8], eps=COULOMB_EPS)
    f1, f2 = friction.torques(z[1], z[3])
    # the simulator's vectorised sin and cos (furuta_jax._internal.linalg): XLA:CPU's float64 ones run one
    # element at a time and were half of a segment's simulation; kept by a step's checkpoint
    return _dynamics(params, z, u - f1 - b_emf * z[1], *kept(*sincos(z[2])), -f2)


def simulate_segment(kappa, z0, u, dt, b_emf, g: float = 9.81, substeps: int = 2):
    """The states (L, 4) at the L samples of a segment: RK4, ``substeps`` steps per sample period ``dt``
    (s), the torque u[k] (N m) held over [t_k, t_k + dt) (zero-order hold); row 0 is ``z0``."""
    h = dt / substeps

    # reverse mode re-runs each RK4 step but for its sin and cos (kept, furuta_jax._internal.remat)
    # instead of storing and reading back all its intermediates: the gradient of a cost ~3.9x the
    # forward pass instead of ~12x (a checkpoint per stage instead: ~4.3x); forward mode is unchanged
    @functools.partial(jax.checkpoint, policy=STAGE_POLICY)
    def rk4(z, uk):
        k1 = derivative(kappa, z, uk, b_emf, g)
        k2 = derivative(kappa, z + h / 2 * k1, uk, b_emf, g)
        k3 = derivative(kappa, z + h / 2 * k2, uk, b_emf, g)
        k4 = derivative(kappa, z + h * k3, uk, b_emf, g)
        return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def sample(z, uk):
        z = jax.lax.fori_loop(0, substeps, lambda _, y: rk4(y, uk), z)
        return z, z

    _, zs = jax.lax.scan(sample, z0, u[:-1])
    return jnp.concatenate([z0[None], zs])
