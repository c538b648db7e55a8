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

The parameters are relative to the plant, so one default fits every plant (the paper's, a
preset's, a varied one):

- J_m = ``inertia_share`` J1 (default 0.1, :data:`INERTIA_SHARE`): a tenth of the arm's
  inertia J1 sits on the motor side of the gear (for the paper's arm 1.7e-3 kg m^2, a
  small DC motor's rotor of ~4e-6 kg m^2 through a 20:1 gear) and the arm keeps the rest,
  (1 - share) J1: a rigid gear gives back the plant without backlash;
- k = J_r w_c^2 and c = 2 zeta w_c J_r, with J_r = J_m J_a / (J_m + J_a) the reduced
  inertia of the motor side and the arm (J_a the arm's effective inertia with the
  pendulum upright, d11 - d12^2 / d22): the contact rings at w_c = ``frequency`` (default
  700 rad/s, ~110 Hz, :data:`CONTACT_FREQUENCY`) with damping ratio zeta =
  ``damping_ratio`` (default 0.3, :data:`DAMPING_RATIO`). For the paper's plant k = 770
  N m/rad and c = 0.66 N m s/rad, a small gearhead's torsional stiffness. 700 rad/s is
  seventy times the plant's rates (~10 rad/s), and the contact's rates
  (-210 +- 670j 1/s) keep Lawson RK4 stable at dt = 1e-3 s with the solver's safety
  factor 2 (the step-size rule, sampled just in contact, allows dt <= ~2e-3 s), and RK4
  at the reference 5e-5 s.

With b = 0 the gear is a stiff shaft: the arm torque is u - J_m omega_m', which
approaches u as the contact stiffens; ``RigSettings(backlash=0)`` adds no gear at all
(bit-identical runs).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, replace_unchecked
from furuta_jax.rig.friction import as_setting

__all__ = ["Backlash", "INERTIA_SHARE", "CONTACT_FREQUENCY", "DAMPING_RATIO"]

INERTIA_SHARE = 0.1
"""Default share of the arm's inertia J1 on the motor side of the gear (J_m = share J1)."""
CONTACT_FREQUENCY = 700.0
"""Default natural frequency w_c of the tooth contact (rad/s)."""
DAMPING_RATIO = 0.3
"""Default damping ratio of the tooth contact."""

_CHECK_PENETRATION = 1e-6
"""Penetration (rad) at which the step-size rule samples the contact's rates."""


@pytree_dataclass
class Backlash:
    """Gear backlash: a motor-side inertia driving the arm through a dead band (see the module).

    Attributes:
        width: full width b of the dead band (rad, >= 0; 0: no play, a stiff shaft).
        inertia_share: J_m / J1, the share of the arm's inertia on the motor side (> 0 and < 1).
        frequency: natural frequency w_c of the contact (rad/s, > 0).
        damping_ratio: damping ratio zeta of the contact (>= 0).

    All values are leaves. The state (``state_size`` 2) is (delta, omega_m): the play
    theta_m - phi1 (rad) and the motor side's rate (rad/s).
    """

    width: float = 0.0
    inertia_share: float = INERTIA_SHARE
    frequency: float = CONTACT_FREQUENCY
    damping_ratio: float = DAMPING_RATIO

    state_size = 2

    def __check_init__(self) -> None:
        for n in ("width", "inertia_share", "frequency", "damping_ratio"):
            object.__setattr__(self, n, as_setting(n, getattr(self, n)))
        self.validate()

    def validate(self) -> "Backlash":
        """Raise ``ValueError`` naming the first value outside its range."""
        check("width", self.width, lambda v: np.all(np.isfinite(v) & (v >= 0)),
              "finite and >= 0 (rad, the full dead-band width)")
        check("inertia_share", self.inertia_share, lambda v: np.all((v > 0) & (v < 1)), "> 0 and < 1 (J_m / J1)")
        check("frequency", self.frequency, lambda v: np.all(np.isfinite(v) & (v > 0)), "finite and > 0 (rad/s)")
        check("damping_ratio", self.damping_ratio, lambda v: np.all(np.isfinite(v) & (v >= 0)), "finite and >= 0")
        return self

    # -- the gear on a plant
    def arm_params(self, params):
        """The plant with the arm's own inertia, (1 - share) J1 (the rest is the motor side's)."""
        return replace_unchecked(params, J1=params.J1 * (1.0 - self.inertia_share))

    def constants(self, params) -> tuple:
        """(J_m kg m^2, k N m/rad, c N m s/rad) of the gear on the plant ``params`` (the full plant's)."""
        p = params
        J_m = self.inertia_share * p.J1
        d12, d22 = p.m2 * p.l1 * p.l2, p.J2 + p.m2 * p.l2**2
        J_a = (1.0 - self.inertia_share) * p.J1 + p.m2 * p.l1**2 - d12**2 / d22
        J_r = J_m * J_a / (J_m + J_a)
        return J_m, J_r * self.frequency**2, 2.0 * self.damping_ratio * self.frequency * J_r

    # -- the rig-state protocol (furuta_jax.sim.closed_loop.RigState)
    def init(self, z0) -> jnp.ndarray:
        """(delta, omega_m) at t = 0: centred in the gap, the motor moving with the arm."""
        z0 = jnp.asarray(z0)
        return jnp.stack([jnp.zeros((), z0.dtype), z0[1]])

    def check_state(self, dtype) -> jnp.ndarray:
        """Where the step-size rule samples the gear's rates: just in contact, at rest."""
        return jnp.stack([jnp.asarray(self.width, dtype) / 2 + _CHECK_PENETRATION, jnp.zeros((), dtype)])

    def state_rhs(self, state: tuple, z: tuple, u, params) -> tuple:
        """(delta', omega_m') for the gear state (delta, omega_m), the plant state z (4
        scalars), the motor's torque u (N m) and the plant ``params``."""
        _, omega_m = state
        J_m = self.inertia_share * params.J1
        return omega_m - z[1], (u - self.torque(state, z, params)) / J_m

    # -- the torques
    def torque(self, state: tuple, z: tuple, params):
        """The torque (N m) the gear applies to the arm: 0 inside the dead band, the
        one-sided spring-damper contact beyond it."""
        delta, omega_m = state
        _, k, c = self.constants(params)
        e = self.penetration(delta)
        raw = k * e + c * (omega_m - z[1])
        return jnp.where(e > 0, jnp.maximum(raw, 0.0), jnp.where(e < 0, jnp.minimum(raw, 0.0), 0.0))

    def penetration(self, delta):
        """e = delta - clip(delta, -b/2, b/2): how far the teeth are pressed into each other (rad)."""
        half = self.width / 2
        return delta - jnp.clip(delta, -half, half)

    def motor_rate(self, state: tuple, z: tuple):
        """The motor side's rate omega_m (rad/s, arm side): what a motor's back-EMF sees."""
        return state[1]

    def energy(self, state, params):
        """The gear's stored energy (J): the motor side's kinetic energy and the contact
        spring's, J_m omega_m^2 / 2 + k e^2 / 2 (state: (delta, omega_m), arrays or scalars)."""
        J_m, k, _ = self.constants(params)
        e = self.penetration(state[0])
        return 0.5 * J_m * state[1] ** 2 + 0.5 * k * e**2
