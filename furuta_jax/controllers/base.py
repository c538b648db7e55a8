"""The controller interface every law implements, and the shared switching functions.

A controller is an immutable pytree dataclass (gains are leaves, so they can be vmapped
and differentiated; modes are static fields) deriving from :class:`Controller`. The
simulator uses only the methods below. A stateless law implements ``control`` (and
``sliding_variable`` if it has a surface); a law with an internal state (an observer)
also sets ``state_size`` and implements ``init``, ``state_rhs`` and ``linear_part``.

Example, a PD law on the pendulum written outside the package::

    @fj.pytree_dataclass
    class PendulumPD(fj.Controller):
        kp: float = 2.0
        kd: float = 0.2

        def control(self, xc, z, t):
            return self.kp * z[2] + self.kd * z[3]
"""

from __future__ import annotations

import abc

import jax
import jax.numpy as jnp

from furuta_jax._internal import linalg
from furuta_jax._internal.remat import kept



__all__ = ["Controller", "sat", "safe_power"]


def sat(x: jnp.ndarray) -> jnp.ndarray:
    """Unit saturation: x clipped to [-1, 1]."""
    return jnp.clip(x, -1.0, 1.0)


@jax.custom_jvp
def _power(x, gamma):
    """x^gamma for x > 0 as exp(gamma log x): XLA on CPU vectorises exp but calls libm's pow and
    float64 log one element at a time (the largest costs of a batched step); the log is
    linalg.log, written to vectorise."""
    return jnp.exp(gamma * linalg.log(x))


@_power.defjvp
def _power_jvp(primals, tangents):
    # The derivative is written from the value y and the log, both named kept
    # (furuta_jax._internal.remat): a stage's re-run in reverse mode reads them. Differentiated
    # through, exp's derivative reads exp's own output, not the named copy, so the re-run
    # computed the exp again.
    (x, gamma), (dx, dgamma) = primals, tangents
    log = kept(linalg.log(x))
    y = kept(jnp.exp(gamma * log))
    return y, y * (dgamma * log + gamma * (dx / x))


def safe_power(x: jnp.ndarray, gamma: jnp.ndarray) -> jnp.ndarray:
    """|x|^gamma with finite derivatives in x and gamma at x = 0 (value 0 there)."""
    ax = jnp.abs(x)
    nonzero = ax > 0
    return jnp.where(nonzero, _power(jnp.where(nonzero, ax, 1.0), gamma), 0.0)


class Controller(abc.ABC):
    """Base class of closed-loop control laws u(xc, z, t) for the arm torque (N m).

    Class attributes:
        state_size: length n of the internal state xc (0 for static laws).
        linear_blocks: optional (start, stop) index ranges of the diagonal blocks of
            ``linear_part()`` (its other entries are zero); the Lawson solver skips the zeros.
    """

    state_size: int = 0
    linear_blocks: tuple[tuple[int, int], ...] | None = None

    @abc.abstractmethod
    def control(self, xc: jnp.ndarray, z: jnp.ndarray, t) -> jnp.ndarray:
        """Arm torque (N m) from the internal state xc (n,), the measured state z (4,) and t (s)."""

    def init(self, z0: jnp.ndarray) -> jnp.ndarray:
        """Internal state at t = 0, shape (n,) (zeros by default)."""
        return jnp.zeros((self.state_size,), dtype=jnp.result_type(z0))

    def state_rhs(self, xc: jnp.ndarray, z: jnp.ndarray, u, zdot: jnp.ndarray) -> jnp.ndarray:
        """Time derivative of xc (n,) given z, the applied torque u and the plant's z' (4,).

        The default (no internal state) returns xc unchanged, which is empty.
        """
        if self.state_size:
            raise NotImplementedError(f"{type(self).__name__} has state_size {self.state_size} but no state_rhs")
        return xc

    def linear_part(self) -> jnp.ndarray:
        """The stiff linear self-coupling L (n, n) of xc' (= L xc + the rest).

        Used by the solvers' step-size rules and integrated exactly by the Lawson solver;
        zeros (nothing stiff) by default.
        """
        return jnp.zeros((self.state_size, self.state_size))

    def singularity_margin(self, z: jnp.ndarray) -> jnp.ndarray:
        """A quantity that falls below 1 where the law is undefined (``inf``: never)."""
        return jnp.inf + 0.0 * z[0]

    def sliding_variable(self, z: jnp.ndarray) -> jnp.ndarray:
        """The law's sliding variable sigma(z) for plots (NaN if it has none)."""
        return jnp.nan + 0.0 * z[0]

    # Sampled-data control (furuta_jax.sim.sampled): the law runs at the samples on readings,
    # its state advances one sample period at a time with the applied torque held.
    def sampled_init(self, z0: jnp.ndarray):
        """The sampled-loop state at t = 0 from the first reading z0 (4,) (``init`` by default)."""
        return self.init(z0)

    def sampled_prepare(self, Ts: float):
        """Constants of the sample-to-sample update for period Ts (s), computed once (None)."""
        return None

    def sampled_control(self, s, z: jnp.ndarray, t) -> jnp.ndarray:
        """Torque (N m) at a sample from the sampled state and the reading z (``control``)."""
        return self.control(s, z, t)

    def sampled_update(self, s, z: jnp.ndarray, u, aux):
        """The sampled state one period later, the torque u held; ``aux``: :meth:`sampled_prepare`.

        Stateless laws keep their (empty) state; a law with a state must implement it.
        """
        if self.state_size:
            raise NotImplementedError(f"{type(self).__name__} has a state but no sampled_update (sampled-data control)")
        return s

    def status_criteria(self, criteria):
        """The status rules runs of this law are labelled by, given the configured ``criteria``
        (a :class:`~furuta_jax.status.StatusCriteria`); every simulation applies it, so a law's
        rules travel with it into every command. Default: ``criteria`` unchanged."""
        return criteria

    def validate(self) -> "Controller":
        """Raise ``ValueError`` naming the first field outside its range (nothing by default)."""
        return self


