"""Joint friction of the plant: viscous plus smooth Coulomb, at the arm and pendulum joints.

Friction is a property of the rig, not of the controller's model: like the plant's
:class:`~furuta_jax.model.params.FurutaParams` (where parameter variations live) it acts only
in the plant, and the controller and its observer see it only through the measured
motion (the observer lumps it into its disturbance estimate). It is kept out of
``FurutaParams`` so that the paper's parameter set, its variations and every map over
it stay as they are; it is the ``friction`` field of
:class:`~furuta_jax.sim.simulation.SimConfig`.

The friction torque of joint j is f_j = b_j w_j + tau_cj tanh(w_j / eps) (N m), w_j the
joint rate (rad/s); it enters the generalized forces of the Euler-Lagrange equations as
[u - f_1, -f_2]. The tanh smoothing keeps the right-hand side differentiable; its slope
tau_cj / eps at rest is a stiff rate for the fixed-step solvers (the step-size rule
includes it), so eps is not taken smaller than needed.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import as_float, check, is_concrete, pytree_dataclass, static_field

__all__ = ["Friction", "COULOMB_EPS", "as_setting"]

COULOMB_EPS = 0.05
"""Default smoothing rate eps of the Coulomb term tanh(w / eps) (rad/s): the full Coulomb
torque is reached within ~2 eps = 0.1 rad/s of rest."""

_VALUES = ("b1", "tau_c1", "b2", "tau_c2", "eps")


def as_setting(name: str, value):
    """A Python number as a float (so a ``SimConfig`` holding it stays hashable, usable as a
    static argument), anything else as :func:`~furuta_jax._internal.pytree.as_float` converts it."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return as_float(name, value)


@pytree_dataclass
class Friction:
    """Viscous and smooth Coulomb friction at both joints (all zero by default: no friction).

    Attributes:
        b1, b2: viscous coefficients of the arm and pendulum joints (N m s/rad, >= 0).
        tau_c1, tau_c2: Coulomb torques of the arm and pendulum joints (N m, >= 0).
        eps: smoothing rate of tanh(w / eps) (rad/s, > 0; default :data:`COULOMB_EPS`).
        active: derived at construction, do not set: ``False`` when every coefficient is a
            concrete zero, so a frictionless run traces exactly the frictionless program.

    All values are leaves (vmap or differentiate them); a traced value counts as active.
    """

    b1: float = 0.0
    tau_c1: float = 0.0
    b2: float = 0.0
    tau_c2: float = 0.0
    eps: float = COULOMB_EPS
    active: bool = static_field(default=True)

    def __check_init__(self) -> None:
        values = {n: as_setting(n, getattr(self, n)) for n in _VALUES}
        for n, v in values.items():
            object.__setattr__(self, n, v)
        self.validate()
        coefficients = [values[n] for n in _VALUES[:4]]
        active = not is_concrete(coefficients) or any(np.any(np.asarray(v) != 0) for v in coefficients)
        object.__setattr__(self, "active", bool(active))

    @classmethod
    def from_values(cls, values) -> "Friction":
        """From the CLI's four numbers (b1, tau_c1, b2, tau_c2)."""
        b1, tau_c1, b2, tau_c2 = (float(v) for v in values)
        return cls(b1=b1, tau_c1=tau_c1, b2=b2, tau_c2=tau_c2)

    def validate(self) -> "Friction":
        """Raise ``ValueError`` naming the first coefficient outside its range."""
        for n in _VALUES[:4]:
            check(n, getattr(self, n), lambda v: np.all(np.isfinite(v) & (v >= 0)), "finite and >= 0 (N m s/rad or N m)")
        check("eps", self.eps, lambda v: np.all(np.isfinite(v) & (v > 0)), "finite and > 0 (rad/s)")
        return self

    def torques(self, w1, w2) -> tuple:
        """(f_1, f_2) (N m) at the joint rates w1, w2 (rad/s): the torques that oppose the motion."""
        f1 = self.b1 * w1 + self.tau_c1 * jnp.tanh(w1 / self.eps)
        f2 = self.b2 * w2 + self.tau_c2 * jnp.tanh(w2 / self.eps)
        return f1, f2

    def power(self, z) -> jnp.ndarray:
        """Power dissipated by friction, w1 f_1 + w2 f_2 (W, >= 0), at the state z (4,)."""
        f1, f2 = self.torques(z[1], z[3])
        return z[1] * f1 + z[3] * f2
