"""Gear backlash between the motor and the arm: a dead band with a stiff contact beyond it.

The actuator's torque u (:mod:`furuta_jax.rig.actuator`: what the rig measures, the motor
current) drives a motor-side inertia J_m (the rotor and gears, reflected to the arm
side), which drives the arm through a dead band of full width b:

- the play is delta = theta_m - phi1 (rad), theta_m the motor side's angle (arm side);
- inside the gap, |delta| < b/2, no torque is transmitted;
- beyond it the teeth are in contact: a spring-damper on the penetration
  e = delta - clip(delta, -b/2, b/2) with stiffness k and damping c, the torque on the
  arm tau = k e + c (omega_m - phi1dot), one-sided (a contact pushes, never pulls: tau
  is 0 where k e + c (omega_m - phi1dot) has the sign opposite to e);
- J_m omega_m' = u - tau, delta' = omega_m - phi1dot; the plant gets tau, the
  observer and the effort the torque u.

The gear's state (delta, omega_m) is a slot of the closed-loop state after the
controller's (:mod:`furuta_jax.sim.closed_loop`); it starts centred in the gap with the
motor moving with the arm (delta = 0, omega_m = phi1dot(0)).

Defaults (the paper's arm, J1 + m2 l1^2 = 0.020 kg m^2):

- J_m = 2e-3 kg m^2 (:data:`MOTOR_INERTIA`), a tenth of the arm's: a small DC motor's
  rotor (~5e-6 kg m^2) through a 20:1 gear;
- k = 1000 N m/rad and c = 0.8 N m s/rad (:data:`CONTACT_STIFFNESS`,
  :data:`CONTACT_DAMPING`): with the reduced inertia J_m J_a / (J_m + J_a) ~ 1.8e-3 kg m^2
  the contact rings at ~740 rad/s (~120 Hz, damping ratio ~0.3), seventy times the
  plant's rates (~10 rad/s) and a small gearhead's torsional stiffness; its rates
  (-220 +- 710j 1/s) keep Lawson RK4 stable at dt = 1e-3 s with the solver's safety
  factor 2 (step-size rule: dt <= ~1.8e-3 s), and RK4 at the reference 5e-5 s.

With b = 0 the gear is a stiff, damped shaft: the arm torque follows u within the
contact's ~10 ms of transient and a static twist u / k. ``RigSettings(backlash=0)`` adds no
gear at all (bit-identical runs).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass
from furuta_jax.rig.friction import as_setting

__all__ = ["Backlash", "MOTOR_INERTIA", "CONTACT_STIFFNESS", "CONTACT_DAMPING"]

MOTOR_INERTIA = 2e-3
"""Default motor-side inertia J_m, reflected to the arm side (kg m^2): a tenth of the paper's arm."""
CONTACT_STIFFNESS = 1000.0
"""Default stiffness k of the tooth contact (N m/rad)."""
CONTACT_DAMPING = 0.8
"""Default damping c of the tooth contact (N m s/rad): damping ratio ~0.3 with the defaults."""

_CHECK_PENETRATION = 1e-6
"""Penetration (rad) at which the step-size rule samples the contact's rates."""


@pytree_dataclass
class Backlash:
    """Gear backlash: a motor-side inertia driving the arm through a dead band (see the module).

    Attributes:
        width: full width b of the dead band (rad, >= 0; 0: no play, a stiff shaft).
        inertia: motor-side inertia J_m, reflected to the arm (kg m^2, > 0).
        stiffness: contact stiffness k (N m/rad, > 0).
        damping: contact damping c (N m s/rad, >= 0).

    All values are leaves. The state (``state_size`` 2) is (delta, omega_m): the play
    theta_m - phi1 (rad) and the motor side's rate (rad/s).
    """

    width: float = 0.0
    inertia: float = MOTOR_INERTIA
    stiffness: float = CONTACT_STIFFNESS
    damping: float = CONTACT_DAMPING

    state_size = 2

    def __check_init__(self) -> None:
        for n in ("width", "inertia", "stiffness", "damping"):
            object.__setattr__(self, n, as_setting(n, getattr(self, n)))
        self.validate()

    def validate(self) -> "Backlash":
        """Raise ``ValueError`` naming the first value outside its range."""
        check("width", self.width, lambda v: np.all(np.isfinite(v) & (v >= 0)), "finite and >= 0 (rad, the full dead-band width)")
        check("inertia", self.inertia, lambda v: np.all(np.isfinite(v) & (v > 0)), "finite and > 0 (kg m^2)")
        check("stiffness", self.stiffness, lambda v: np.all(np.isfinite(v) & (v > 0)), "finite and > 0 (N m/rad)")
        check("damping", self.damping, lambda v: np.all(np.isfinite(v) & (v >= 0)), "finite and >= 0 (N m s/rad)")
        return self

    # -- the rig-state protocol (furuta_jax.sim.closed_loop.RigState)
    def init(self, z0) -> jnp.ndarray:
        """(delta, omega_m) at t = 0: centred in the gap, the motor moving with the arm."""
        z0 = jnp.asarray(z0)
        return jnp.stack([jnp.zeros((), z0.dtype), z0[1]])

    def check_state(self, dtype) -> jnp.ndarray:
        """Where the step-size rule samples the gear's rates: just in contact, at rest."""
        return jnp.stack([jnp.asarray(self.width, dtype) / 2 + _CHECK_PENETRATION, jnp.zeros((), dtype)])

    def state_rhs(self, state: tuple, z: tuple, u) -> tuple:
        """(delta', omega_m') for the gear state (delta, omega_m), the plant state z (4
        scalars) and the motor's torque u (N m)."""
        _, omega_m = state
        return omega_m - z[1], (u - self.torque(state, z)) / self.inertia

    # -- the torques
    def torque(self, state: tuple, z: tuple):
        """The torque (N m) the gear applies to the arm: 0 inside the dead band, the
        one-sided spring-damper contact beyond it."""
        delta, omega_m = state
        half = self.width / 2
        e = delta - jnp.clip(delta, -half, half)
        raw = self.stiffness * e + self.damping * (omega_m - z[1])
        return jnp.where(e > 0, jnp.maximum(raw, 0.0), jnp.where(e < 0, jnp.minimum(raw, 0.0), 0.0))

    def motor_rate(self, state: tuple, z: tuple):
        """The motor side's rate omega_m (rad/s, arm side): what a motor's back-EMF sees."""
        return state[1]

    def energy(self, state, z=None):
        """The gear's stored energy (J): the motor side's kinetic energy and the contact
        spring's, J_m omega_m^2 / 2 + k e^2 / 2 (state: (delta, omega_m), arrays or scalars)."""
        delta, omega_m = state[0], state[1]
        half = self.width / 2
        e = delta - jnp.clip(delta, -half, half)
        return 0.5 * self.inertia * omega_m**2 + 0.5 * self.stiffness * e**2
