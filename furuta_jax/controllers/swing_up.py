"""Energy-based swing-up from hanging to upright, handing over to an NDO-SMC.

Swing-up law (Astrom and Furuta's energy control, the paper's references [9-11] family,
with the arm acceleration as the input). The pendulum's own energy, zero upright at rest,

    E = (J2 + m2 l2^2) phi2dot^2 / 2 + m2 g l2 (cos phi2 - 1)    (J; hanging at rest: -2 m2 g l2)

changes along the motion as dE/dt = -m2 l1 l2 cos(phi2) phi2dot a + (centrifugal term in
phi1dot^2), a = phi1'' the arm acceleration. The commanded arm acceleration (rad/s^2)

    a = a_max sat(k_E (E - E_target) / (m2 g l2) sgn(phi2dot cos phi2)) - k_p phi1 - k_d phi1dot

so drives E to E_target (sgn(0) = +1: from rest at the bottom the first push starts the swing),
while the arm-position term keeps phi1 from running away. The torque is the computed torque
of the nominal model (``params``) that gives that arm acceleration, clipped to +-``u_limit``.

Hand-over and release: when the measured state, phi2 wrapped to (-pi, pi], lies in the catch
set, the half of the box |phi2| <= ``catch_angle``, |phi2dot| <= ``catch_rate``,
|phi1dot| <= ``catch_arm_rate`` in which the pendulum moves towards upright (phi2 phi2dot <= 0;
the maps under a torque limit lose the corners moving away first), the law latches to the
NDO-SMC on the wrapped state. It stays latched until the pendulum falls past ``release_angle``
(|phi2| wrapped > release_angle: a failed catch); the swing-up law then takes over again and
pumps for the next catch. The latch is the controller state's last entry m: it rises at
``LATCH_RATE`` (1/s) inside the catch set up to 1 and falls at the same rate past the release
angle down to 0; the law is latched where m > 0 and the pendulum is within the release angle,
or inside the catch set (``jnp.where``: jit, vmap and grad safe). The sampled-data form keeps it
as a 0/1 flag. The NDO is reset at each hand-over (``observer="reset"``, default): while the
swing-up law drives, its state decays at ``LATCH_RATE`` to its start state (e = 0, dhat = 0; it
stays there from t = 0 until the first catch), so it starts as it starts in every map run and
the catch region the maps measure applies; ``"running"`` runs it from t = 0 on the swing (its
estimate then enters the catch with the lag of the swing).

The energy pump saturates: ``a_max sat(k_E (E - E_target) / (m2 g l2))`` commands the full
arm acceleration while the energy is short by more than 1/k_E of m2 g l2, so a large k_E keeps
pumping until the target is reached (the swing-up law runs on the nominal model: on a heavier
pendulum its energy estimate reads high, and a weak pump near the target stalls short of the
catch set). ``e_target`` > 0 aims above the upright energy, which makes up for that bias.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import as_float, check, pytree_dataclass, set_fields, static_field
from furuta_jax.controllers.base import Controller, sat
from furuta_jax.controllers.ndo_smc import NdoSmc
from furuta_jax.model.params import FurutaParams

__all__ = ["SwingUp", "OBSERVER_MODES", "LATCH_RATE", "wrap_angle", "pendulum_energy", "swing_up_criteria", "status_criteria"]

OBSERVER_MODES = ("reset", "running")
_POSITIVE = ("k_energy", "a_max", "catch_angle", "catch_rate", "catch_arm_rate", "release_angle", "u_limit")
LATCH_RATE = 20.0
"""Rate (1/s) of the latch state m and of the NDO's reset while swinging: m goes 0 -> 1 in 50 ms."""


def wrap_angle(phi: jnp.ndarray) -> jnp.ndarray:
    """phi (rad) wrapped to (-pi, pi]."""
    return jnp.pi - jnp.mod(jnp.pi - phi, 2.0 * jnp.pi)


def pendulum_energy(params: FurutaParams, z: jnp.ndarray) -> jnp.ndarray:
    """The pendulum's energy (J) at state z (4,): zero upright at rest, -2 m2 g l2 hanging at rest."""
    c = params.J2 + params.m2 * params.l2**2
    return 0.5 * c * z[3] ** 2 + params.m2 * params.g * params.l2 * (jnp.cos(z[2]) - 1.0)


@pytree_dataclass
class SwingUp(Controller):
    """Energy-based swing-up that latches to an NDO-SMC in the catch set (module docstring).

    Attributes:
        balance: the NDO-SMC used after the hand-over (:class:`NdoSmc`).
        params: nominal plant of the swing-up law (:class:`FurutaParams`).
        k_energy: energy gain k_E (dimensionless, > 0). a_max: arm acceleration of the energy
            pump (rad/s^2, > 0). k_p (1/s^2), k_d (1/s): arm-position term (>= 0).
        e_target: energy target as a fraction of m2 g l2 (0: upright at rest; finite).
        catch_angle (rad), catch_rate (rad/s), catch_arm_rate (rad/s): the catch set (> 0).
        release_angle: |phi2| wrapped (rad, > 0) past which a latched catch is given up and the
            pendulum swung up again (module docstring).
        u_limit: torque limit of the swing-up law (N m, > 0; inf: none).
        observer: ``"reset"`` or ``"running"`` (static).
    """

    balance: NdoSmc
    params: FurutaParams
    k_energy: jnp.ndarray = 20.0
    a_max: jnp.ndarray = 20.0
    k_p: jnp.ndarray = 4.0
    k_d: jnp.ndarray = 2.0
    e_target: jnp.ndarray = 0.0
    catch_angle: jnp.ndarray = 0.3
    catch_rate: jnp.ndarray = 3.0
    catch_arm_rate: jnp.ndarray = 2.0
    release_angle: jnp.ndarray = 0.8
    u_limit: jnp.ndarray = math.inf
    observer: str = static_field(default="reset")

    state_size = 5
    linear_blocks = ((0, 2), (2, 4), (4, 5))

    def __check_init__(self) -> None:
        if not isinstance(self.balance, NdoSmc):
            raise ValueError(f"SwingUp.balance must be an NdoSmc; got {type(self.balance).__name__}")
        if not isinstance(self.params, FurutaParams):
            raise ValueError(f"SwingUp.params must be a FurutaParams; got {type(self.params).__name__}")
        if self.observer not in OBSERVER_MODES:
            raise ValueError(f"SwingUp.observer must be one of {list(OBSERVER_MODES)}; got {self.observer!r}")
        names = _POSITIVE + ("k_p", "k_d", "e_target")
        set_fields(self, **{n: as_float(f"SwingUp.{n}", getattr(self, n)) for n in names})
        self.validate()

    def validate(self) -> "SwingUp":
        """Raise ``ValueError`` naming the first field outside its allowed range."""
        self.balance.validate()
        self.params.validate()
        for n in _POSITIVE:
            finite = "" if n == "u_limit" else " and finite"
            check(f"SwingUp.{n}", getattr(self, n), lambda v: (v > 0) & (np.isfinite(v) | (n == "u_limit")),
                  f"> 0{finite}")
        for n in ("k_p", "k_d"):
            check(f"SwingUp.{n}", getattr(self, n), lambda v: np.isfinite(v) & (v >= 0), "finite and >= 0")
        check("SwingUp.e_target", self.e_target, lambda v: np.isfinite(v), "finite (fraction of m2 g l2)")
        return self

    # -- the parts
    def status_criteria(self, criteria):
        """Runs from hanging: phi2 tested wrapped, no bound on it (:func:`swing_up_criteria`)."""
        return swing_up_criteria(criteria)

    def inside(self, z: jnp.ndarray) -> jnp.ndarray:
        """True where z (4,) lies in the catch set (phi2 wrapped; see the module docstring)."""
        phi2 = wrap_angle(z[2])
        box = (jnp.abs(phi2) <= self.catch_angle) & (jnp.abs(z[3]) <= self.catch_rate) & (jnp.abs(z[1]) <= self.catch_arm_rate)
        return box & (phi2 * z[3] <= 0.0)

    def swing_torque(self, z: jnp.ndarray) -> jnp.ndarray:
        """The swing-up law's torque (N m) at z (4,), clipped to +-u_limit."""
        p = self.params
        mgl = p.m2 * p.g * p.l2
        _, w1, phi2, w2 = z
        sin, cos = jnp.sin(phi2), jnp.cos(phi2)
        direction = jnp.where(w2 * cos >= 0.0, 1.0, -1.0)
        error = pendulum_energy(p, z) / mgl - self.e_target
        a = self.a_max * sat(self.k_energy * error * direction) - self.k_p * z[0] - self.k_d * w1
        # Computed torque: the pendulum row gives phi2'' for the arm acceleration a, the arm row the torque.
        b, c = p.m2 * p.l1 * p.l2, p.J2 + p.m2 * p.l2**2
        h = p.m2 * p.l2**2 * sin * cos
        d11 = p.J1 + p.m2 * (p.l1**2 + p.l2**2 * sin**2)
        phi2dd = (h * w1**2 + mgl * sin - b * cos * a) / c
        u = d11 * a + b * cos * phi2dd + 2.0 * h * w1 * w2 - b * sin * w2**2
        return jnp.clip(u, -self.u_limit, self.u_limit)

    def _wrapped(self, z):
        return jnp.stack([z[0], z[1], wrap_angle(z[2]), z[3]])

    def released(self, z: jnp.ndarray) -> jnp.ndarray:
        """True where the pendulum (z (4,)) lies past the release angle: a latched catch is given up."""
        return jnp.abs(wrap_angle(z[2])) > self.release_angle

    def _latched(self, m, z):
        return self.inside(z) | ((m > 0.0) & ~self.released(z))

    def handed_over(self, xc: jnp.ndarray, z: jnp.ndarray) -> jnp.ndarray:
        """True where the NDO-SMC drives (xc (5,), z (4,)): latched and within the release angle, or in the catch set."""
        return self._latched(xc[4], z)

    # -- Controller interface
    def init(self, z0):
        return jnp.concatenate([self.balance.init(z0), jnp.zeros((1,), jnp.result_type(z0))])

    def control(self, xc, z, t):
        on = self.handed_over(xc, z)
        return jnp.where(on, self.balance.control(xc[:4], self._wrapped(z), t), self.swing_torque(z))

    def state_rhs(self, xc, z, u, zdot):
        on = self.handed_over(xc, z)
        observer = self.balance.state_rhs(xc[:4], self._wrapped(z), u, zdot)
        if self.observer == "reset":
            observer = jnp.where(on, observer, -LATCH_RATE * xc[:4])
        m = xc[4]
        rising = self.inside(z) & (m < 1.0)
        falling = self.released(z) & (m > 0.0)
        mode = LATCH_RATE * (jnp.where(rising, 1.0, 0.0) - jnp.where(falling, 1.0, 0.0))
        return jnp.concatenate([observer, mode[None]])

    def linear_part(self):
        L = jnp.asarray(self.balance.linear_part())
        return jnp.pad(L, [(0, 0)] * (L.ndim - 2) + [(0, 1), (0, 1)])

    def sliding_variable(self, z):
        return self.balance.sliding_variable(self._wrapped(z))

    # Sampled-data form: s = [the NDO's sampled state (4), latch]; while swinging up with
    # observer="reset" the NDO's state is re-initialised from every reading.
    def sampled_init(self, z0):
        return jnp.concatenate([self.balance.sampled_init(self._wrapped(z0)), jnp.zeros((1,), jnp.result_type(z0))])

    def sampled_prepare(self, Ts):
        return self.balance.sampled_prepare(Ts)

    def _sampled_ndo(self, s, z):
        if self.observer == "running":
            return s[:4]
        return jnp.where(s[4] > 0.0, s[:4], self.balance.sampled_init(self._wrapped(z)))

    def sampled_control(self, s, z, t):
        on = self._latched(s[4], z)
        return jnp.where(on, self.balance.sampled_control(self._sampled_ndo(s, z), self._wrapped(z), t),
                         self.swing_torque(z))

    def sampled_update(self, s, z, u, aux):
        on = self._latched(s[4], z)
        ndo = self._sampled_ndo(s, z)
        new = self.balance.sampled_update(ndo, self._wrapped(z), u, aux)
        if self.observer == "reset":
            new = jnp.where(on, new, ndo)
        return jnp.concatenate([new, jnp.where(on, 1.0, 0.0)[None] + 0.0 * s[4]])


def swing_up_criteria(base=None):
    """Status criteria for runs from hanging: phi2 tested wrapped (upright: any multiple of 2 pi)
    and no bound on it (phi2_max = 4 rad > pi); the other bounds and the settle box from
    ``base`` (a :class:`~furuta_jax.status.StatusCriteria`, default: the defaults)."""
    import dataclasses

    from furuta_jax.status import StatusCriteria

    base = StatusCriteria() if base is None else base
    if not isinstance(base, StatusCriteria):
        raise ValueError(f"base must be a StatusCriteria or None; got {type(base).__name__}")
    return dataclasses.replace(base, phi2_max=4.0, wrap_phi2=True)


def status_criteria(controller, base=None):
    """The status criteria runs of ``controller`` are labelled with: its own rules
    (:meth:`~furuta_jax.controllers.Controller.status_criteria`, which every simulation applies)
    of ``base`` (default: the defaults); :func:`swing_up_criteria` for a :class:`SwingUp`."""
    from furuta_jax.status import StatusCriteria

    return controller.status_criteria(StatusCriteria() if base is None else base)
