"""The actuator between the controller and the plant: torque limit, slew rate, DC motor.

The controller commands a torque u_cmd (N m); the plant receives the applied torque u,
which is what a rig measures (the motor current). In order:

1. the torque limit clips the command to [-u_max, u_max];
2. a slew-rate limit (only when ``slew_max`` is finite) makes the applied torque a state
   u_a of the closed loop, u_a' = clip((u_cmd - u_a) / tau, -slew_max, slew_max): the
   drive follows the command with the small time constant tau (:data:`SLEW_TAU`) and
   at most at ``slew_max`` N m/s; u_a = 0 at t = 0 (the drive starts at rest);
3. a :class:`DCMotor` (optional) delivers the torque only within its voltage limit,
   taking the back-EMF of the motor's rate into account (the arm's; with gear backlash,
   :mod:`furuta_jax.rig.backlash`, the motor side's); driven in volts (``DCMotor.input``)
   the voltage is computed from the arm rate the controller measured, not the true one;
4. the result is clipped to [-u_max, u_max] again (the drive's current limit), so the
   applied torque never exceeds u_max.

Every step is off by default (u_max = slew_max = inf, no motor): the default actuator
leaves the paper's runs unchanged bit for bit, and without a slew limit it adds no state.
With a slew limit the drive's state u_a has its own slot in the closed-loop state, after
the controller's (the rig-state protocol of :mod:`furuta_jax.sim.closed_loop`).
The observer and hence the NDO-SMC's equivalent control (built from the observer's
estimates) are driven by the applied torque, what a rig measures
(``observer_input="applied"``); ``"commanded"`` feeds them the command instead (an
observer that does not know of the saturation). The results' effort, ``max_abs_u`` and
chattering are those of the applied torque.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, is_concrete, pytree_dataclass, static_field
from furuta_jax.rig.friction import as_setting

__all__ = ["Actuator", "DCMotor", "SLEW_TAU", "OBSERVER_INPUTS", "MOTOR_INPUTS"]

SLEW_TAU = 1e-3
"""Default time constant (s) with which a slew-limited drive follows the command: fast
against the plant (its rates are ~10 rad/s) and still stable for RK4 at dt = 1e-3 s."""
OBSERVER_INPUTS = ("applied", "commanded")
MOTOR_INPUTS = ("torque", "volts")
"""What a :class:`DCMotor`'s drive is given: a torque it delivers by cancelling the back-EMF with the
true motor rate (an idealised current drive), or a voltage, as a real amplifier is."""


def _positive(name: str, value, unit: str, *, infinite: bool = True) -> None:
    allowed = "> 0" + ("" if infinite else " and finite")
    check(name, value, lambda v: np.all((v > 0) & (np.isfinite(v) | infinite) & ~np.isnan(v)), f"{allowed} ({unit})")


@pytree_dataclass
class DCMotor:
    """A geared DC motor with a voltage limit (all values leaves, > 0; ke >= 0).

    The voltage V = u R / (gear kt) + ke gear w is what gives the torque u at the arm rate w,
    clipped to [-v_max, v_max]; the arm torque is gear kt (V - ke gear w1) / R at the true
    rate w1. ``input="torque"`` (default): the drive computes V from the true rate, w = w1, so
    within the voltage limit it delivers u exactly. ``input="volts"``: the controller computes V
    with the rate it measures (in a sampled loop its filtered estimate, held over the sample),
    so the back-EMF is cancelled only as well as that estimate follows the true rate.

    Attributes:
        R: armature resistance (ohm). kt: torque constant (N m/A).
        ke: back-EMF constant (V s/rad). gear: gear ratio (motor turns per arm turn).
        v_max: voltage limit (V; inf: none).
    """

    R: float = 1.0
    kt: float = 0.1
    ke: float = 0.1
    gear: float = 1.0
    v_max: float = 24.0
    input: str = static_field(default="torque")

    def __check_init__(self) -> None:
        if self.input not in MOTOR_INPUTS:
            raise ValueError(f"DCMotor.input must be one of {list(MOTOR_INPUTS)}; got {self.input!r}")
        for n in ("R", "kt", "ke", "gear", "v_max"):
            object.__setattr__(self, n, as_setting(n, getattr(self, n)))
        self.validate()

    def validate(self) -> "DCMotor":
        """Raise ``ValueError`` naming the first value outside its range."""
        _positive("R", self.R, "ohm", infinite=False)
        _positive("kt", self.kt, "N m/A", infinite=False)
        check("ke", self.ke, lambda v: np.all(np.isfinite(v) & (v >= 0)), "finite and >= 0 (V s/rad)")
        _positive("gear", self.gear, "motor turns per arm turn", infinite=False)
        _positive("v_max", self.v_max, "V")
        return self

    def volts(self, u, w):
        """The voltage (V, before the limit) that gives the torque u (N m) at the arm rate w (rad/s)."""
        return u * self.R / (self.gear * self.kt) + self.ke * self.gear * w

    def torque_of_volts(self, v, w1):
        """Arm torque (N m) for the voltage v (V; clipped to the limit) at the true arm rate w1 (rad/s)."""
        return self.gear * self.kt * (jnp.clip(v, -self.v_max, self.v_max) - self.ke * self.gear * w1) / self.R

    def torque(self, u, w1, w_measured=None):
        """Arm torque (N m) the motor delivers for the requested torque u (N m) at the arm rate w1
        (rad/s); with ``input="volts"`` the voltage is computed from ``w_measured`` (rad/s; the
        controller's rate, ``None``: w1)."""
        w = w1 if self.input == "torque" or w_measured is None else w_measured
        return self.torque_of_volts(self.volts(u, w), w1)


@pytree_dataclass
class Actuator:
    """Torque limit, slew-rate limit and motor between the controller and the plant.

    Attributes:
        u_max: torque limit (N m, > 0; default inf: unlimited). A leaf: vmap over budgets
            without retracing, differentiable where the limit is active (``jnp.clip``).
        slew_max: slew-rate limit (N m/s, > 0; default inf: none). A leaf; whether it is
            finite is fixed at construction (``slew``).
        tau: time constant of the slew-limited drive (s, > 0; default :data:`SLEW_TAU`).
        motor: a :class:`DCMotor`, or ``None`` (default: the torque is delivered as asked).
        observer_input: ``"applied"`` (default) or ``"commanded"``: the torque the
            controller's observer (and equivalent control) is driven by (static).
        slew: derived at construction, do not set: ``True`` when ``slew_max`` is not a
            concrete inf; then the applied torque is one closed-loop state of the rig slot (static).
    """

    u_max: float = math.inf
    slew_max: float = math.inf
    tau: float = SLEW_TAU
    motor: DCMotor | None = None
    observer_input: str = static_field(default="applied")
    slew: bool = static_field(default=False)

    def __check_init__(self) -> None:
        if self.observer_input not in OBSERVER_INPUTS:
            raise ValueError(f"observer_input must be one of {list(OBSERVER_INPUTS)}; got {self.observer_input!r}")
        if self.motor is not None and not isinstance(self.motor, DCMotor):
            raise ValueError(f"motor must be a DCMotor or None; got {type(self.motor).__name__}")
        for n in ("u_max", "slew_max", "tau"):
            object.__setattr__(self, n, as_setting(n, getattr(self, n)))
        self.validate()
        slew = not is_concrete(self.slew_max) or bool(np.any(np.isfinite(np.asarray(self.slew_max))))
        object.__setattr__(self, "slew", slew)

    def validate(self) -> "Actuator":
        """Raise ``ValueError`` naming the first setting outside its range."""
        _positive("u_max", self.u_max, "N m")
        _positive("slew_max", self.slew_max, "N m/s")
        _positive("tau", self.tau, "s", infinite=False)
        if self.motor is not None:
            self.motor.validate()
        return self

    # -- the rig-state protocol (furuta_jax.sim.closed_loop.RigState)
    @property
    def state_size(self) -> int:
        """Closed-loop states the actuator adds: 1 (the applied torque u_a) with a slew limit, else 0."""
        return 1 if self.slew else 0

    def init(self, z0) -> jnp.ndarray:
        """The drive's state at t = 0: u_a = 0 (at rest) with a slew limit, else empty."""
        return jnp.zeros((self.state_size,), jnp.result_type(z0))

    def check_state(self, dtype) -> jnp.ndarray:
        """Where the step-size rule samples the drive's rate: at rest."""
        return jnp.zeros((self.state_size,), dtype)

    def state_rhs(self, state: tuple, z, u_cmd, params=None) -> tuple:
        """The drive's state derivative (``()`` or ``(u_a',)``) for the command u_cmd (N m)."""
        if not self.slew:
            return ()
        (u_a,) = state
        u = jnp.clip(u_cmd, -self.u_max, self.u_max)
        return (jnp.clip((u - u_a) / self.tau, -self.slew_max, self.slew_max),)

    # -- the torque
    def applied(self, u_cmd, state: tuple, w, w_measured=None):
        """The applied torque (N m) for the command u_cmd (N m), the drive's state (``()`` or
        ``(u_a,)``) and the motor's rate w (rad/s, arm side: the arm's, or the gear's motor side);
        ``w_measured``: the arm rate the controller measured (rad/s), used by a motor driven in volts."""
        u = jnp.clip(u_cmd, -self.u_max, self.u_max)
        if self.slew:
            (u,) = state
        if self.motor is not None:
            u = self.motor.torque(u, w, w_measured)
        if self.slew or self.motor is not None:
            u = jnp.clip(u, -self.u_max, self.u_max)
        return u

    def torque(self, u_cmd, state: tuple, w1) -> tuple:
        """(applied torque (N m), tuple of the actuator state's derivatives) for the command
        u_cmd (N m), the actuator state (``()`` or ``(u_a,)``) and the motor's rate w1 (rad/s)."""
        return self.applied(u_cmd, state, w1), self.state_rhs(state, None, u_cmd)
