"""Controllers of the rotational pendulum behind one interface.

A controller is an immutable pytree dataclass (gains are leaves, so they can be
vmapped and differentiated; modes are static) with

- ``state_size``: length of its internal state (the observer; 0 for static laws);
- ``init(z0) -> xc``: internal state at t = 0, shape (state_size,);
- ``control(xc, z, t) -> u``: arm torque (N m);
- ``state_rhs(xc, z, u, zdot) -> xc'``: internal dynamics (continuous time; ``zdot`` is
  the plant's derivative, for observers kept in error coordinates);
- ``linear_part() -> L``: the stiff linear self-coupling of the internal state,
  (state_size, state_size), used for step-size checks and exact integration;
- optionally ``linear_blocks``: (start, stop) index ranges of the diagonal blocks of L
  (its other entries are zero by construction); the integrator then skips the zeros;
- ``singularity_margin(z)``: a quantity whose magnitude falling below
  ``singular_tol`` makes the law undefined (``inf`` for laws without one);
- ``sliding_variable(z)``: the law's sliding surface value (for plots).

The simulator (``furuta_jax.simulation``) uses only this interface.
"""

from __future__ import annotations

from typing import Literal

import jax.numpy as jnp
import numpy as np

from furuta_jax import paper
from furuta_jax._linalg import dot, matvec
from furuta_jax._pytree import check, pytree_dataclass, static_field
from furuta_jax.dynamics import mass_matrix
from furuta_jax.linear import lqr
from furuta_jax.observer import ASSIGNMENTS, channel_gains, observer_init, observer_matrix, observer_rhs
from furuta_jax.params import FurutaParams

__all__ = ["NdoSmc", "CoupledSmc", "StateFeedback", "COMPENSATIONS", "DEFAULT_OMEGA", "safe_power", "sat"]

COMPENSATIONS = ("consistent", "as_printed")
DEFAULT_OMEGA = 0.05
"""Default boundary layer of sat() (same unit as sigma = K z; the paper gives none)."""



def sat(x: jnp.ndarray) -> jnp.ndarray:
    """Unit saturation: x clipped to [-1, 1]."""
    return jnp.clip(x, -1.0, 1.0)


def safe_power(x: jnp.ndarray, gamma: jnp.ndarray) -> jnp.ndarray:
    """|x|^gamma with finite derivatives in x and gamma at x = 0 (value 0 there)."""
    ax = jnp.abs(x)
    nonzero = ax > 0
    safe = jnp.where(nonzero, ax, 1.0)
    # exp(gamma log|x|) rather than |x|**gamma: XLA on CPU vectorises exp and log but
    # calls libm's pow one element at a time (the largest cost of a batched step).
    return jnp.where(nonzero, jnp.exp(gamma * jnp.log(safe)), 0.0)


def _no_state(z0):
    return jnp.zeros((0,), dtype=jnp.result_type(z0))


@pytree_dataclass
class NdoSmc:
    """NDO-based sliding mode controller of the paper's (13)-(17).

    u = (K B)^-1 (-K A z + comp - c1 |sigma|^gamma sat(sigma / Omega) - c2 sigma),
    sigma = K z, where comp is ``K2 d1hat + K4 d2hat`` (``compensation="consistent"``,
    from the proof of Theorem 1) or ``d1hat' + d2hat'`` (``"as_printed"``, eq. (15)).

    Attributes:
        K: sliding surface (4,) (sigma in rad-weighted units).
        A, B: nominal linear model (4, 4), (4,) used by the observer and u_eq.
        p: observer gains [p1, p2, p3, p4] (> 0); see ``furuta_jax.observer``.
        c1: power-rate gain (> 0). c2: proportional gain (>= 0).
        gamma: power-rate exponent in (0, 1). Omega: boundary layer of sat() (> 0).
        assignment: observer gain assignment, ``"as_printed"`` or ``"swapped"``.
        compensation: ``"consistent"`` or ``"as_printed"``.
    """

    K: jnp.ndarray
    A: jnp.ndarray
    B: jnp.ndarray
    p: jnp.ndarray
    c1: jnp.ndarray
    c2: jnp.ndarray
    gamma: jnp.ndarray
    Omega: jnp.ndarray = DEFAULT_OMEGA
    assignment: str = static_field(default="as_printed")
    compensation: str = static_field(default="consistent")

    state_size = 4
    linear_blocks = ((0, 2), (2, 4))  # one 2 x 2 block per observer channel

    def __post_init__(self) -> None:
        if self.assignment not in ASSIGNMENTS:
            raise ValueError(f"assignment must be one of {ASSIGNMENTS}; got {self.assignment!r}")
        if self.compensation not in COMPENSATIONS:
            raise ValueError(f"compensation must be one of {COMPENSATIONS}; got {self.compensation!r}")

    def validate(self) -> "NdoSmc":
        """Raise ``ValueError`` naming the first gain outside its allowed range."""
        check("K", self.K, np.shape(self.K)[-1:] == (4,) and np.all(np.isfinite(self.K)), "4 finite numbers")
        check("p", self.p, np.all(np.isfinite(self.p)) & np.all(np.asarray(self.p) > 0), "4 finite numbers > 0")
        check("c1", self.c1, np.isfinite(self.c1) & (np.asarray(self.c1) > 0), "finite and > 0")
        check("c2", self.c2, np.isfinite(self.c2) & (np.asarray(self.c2) >= 0), "finite and >= 0")
        check("gamma", self.gamma, (np.asarray(self.gamma) > 0) & (np.asarray(self.gamma) < 1), "in the open interval (0, 1)")
        check("Omega", self.Omega, np.isfinite(self.Omega) & (np.asarray(self.Omega) > 0), "finite and > 0")
        KB = np.asarray(self.K) @ np.asarray(self.B) if np.ndim(self.K) == 1 else np.einsum("...i,...i", self.K, self.B)
        check("K", self.K, np.all(np.abs(KB) > 1e-9), "such that K B != 0 (the law divides by K B)")
        return self

    @classmethod
    def paper(cls, *, K=None, A=None, B=None, Omega: float = DEFAULT_OMEGA, assignment: str = "as_printed",
              compensation: str = "consistent", p=None, c1=None, c2=None, gamma=None) -> "NdoSmc":
        """The paper's design: printed K, (32), p = (600, 28000, 50, 1500), c1 = 15, c2 = 10, gamma = 0.5.

        Any argument given replaces the paper's value.
        """
        pick = lambda v, d: jnp.asarray(d if v is None else v, dtype=float)  # noqa: E731
        return cls(
            K=pick(K, paper.K), A=pick(A, paper.A), B=pick(B, paper.B), p=pick(p, paper.P_GAINS),
            c1=pick(c1, paper.C1), c2=pick(c2, paper.C2), gamma=pick(gamma, paper.GAMMA),
            Omega=jnp.asarray(Omega, dtype=float), assignment=assignment, compensation=compensation,
        ).validate()

    def init(self, z0):
        return observer_init(z0)

    def _rhs(self, xc, z, u, zdot):
        return observer_rhs(xc, z, u, zdot, self.A, self.B, self.p, self.assignment)

    def control(self, xc, z, t):
        KB = dot(self.K, self.B)
        sigma = dot(self.K, z)
        if self.compensation == "consistent":
            comp = self.K[1] * xc[1] + self.K[3] * xc[3]
        else:
            # The printed (15): the time derivatives dhat' = k_d e of the estimates.
            kd, _ = channel_gains(self.p, self.assignment)
            comp = kd[0] * xc[0] + kd[1] * xc[2]
        switching = -self.c1 * safe_power(sigma, self.gamma) * sat(sigma / self.Omega) - self.c2 * sigma
        return (-dot(self.K, matvec(self.A, z)) + comp + switching) / KB

    def state_rhs(self, xc, z, u, zdot):
        return self._rhs(xc, z, u, zdot)

    def linear_part(self):
        return observer_matrix(self.p, self.assignment)

    def singularity_margin(self, z):
        return jnp.inf + 0.0 * z[0]

    def sliding_variable(self, z):
        return dot(self.K, z)


@pytree_dataclass
class CoupledSmc:
    """Coupled sliding mode controller of the paper's reference [23], as printed in Section 6.

    u = (lam g_p u_p + g_c u_c - k sgn(sigma)) / (lam g_p + g_c) with
    sigma = lam (q1' + c_p q1) + (q2' + c_c q2); g_p, g_c, f_p, f_c from the nominal
    model with only the printed c12 = -m2 l1 l2 sin(phi2) phi2' term of C. The
    products g_p u_p = -f_p - c_p q1' and g_c u_c = -f_c - c_c q2' are formed directly
    (identical to the printed formulas, defined also where g_c = 0).

    Attributes:
        params: nominal parameters used by the law.
        c_p, c_c, lam, k: the law's constants (paper: 0.3, 3.1077, 0.1, 20).
        singular_tol: the run is labelled ``singular`` once |lam g_p + g_c| falls below
            this (1/(kg m^2); about 76 at the upright state with ``FurutaParams.paper()``).
    """

    params: FurutaParams
    c_p: jnp.ndarray = paper.COUPLED_SMC["c_p"]
    c_c: jnp.ndarray = paper.COUPLED_SMC["c_c"]
    lam: jnp.ndarray = paper.COUPLED_SMC["lam"]
    k: jnp.ndarray = paper.COUPLED_SMC["k"]
    singular_tol: jnp.ndarray = 1.0

    state_size = 0

    def validate(self) -> "CoupledSmc":
        self.params.validate()
        for name in ("c_p", "c_c", "lam", "k", "singular_tol"):
            check(name, getattr(self, name), np.asarray(getattr(self, name)) > 0, "> 0")
        return self

    @classmethod
    def paper(cls, params: FurutaParams | None = None) -> "CoupledSmc":
        return cls(params=FurutaParams.paper() if params is None else params).validate()

    def _terms(self, z):
        p = self.params
        D = mass_matrix(p, z[2])
        det = D[0, 0] * D[1, 1] - D[0, 1] ** 2
        c12 = -p.m2 * p.l2 * p.l1 * jnp.sin(z[2]) * z[3]
        g2 = -p.m2 * p.g * p.l2 * jnp.sin(z[2])
        g_p, g_c = D[1, 1] / det, -D[0, 1] / det
        f_p = -(c12 * D[1, 1] * z[3] - D[0, 1] * g2) / det
        f_c = (c12 * D[0, 1] * z[3] - D[0, 0] * g2) / det
        return g_p, g_c, f_p, f_c

    def init(self, z0):
        return _no_state(z0)

    def control(self, xc, z, t):
        g_p, g_c, f_p, f_c = self._terms(z)
        sigma = self.sliding_variable(z)
        num = self.lam * (-f_p - self.c_p * z[1]) + (-f_c - self.c_c * z[3]) - self.k * jnp.sign(sigma)
        return num / (self.lam * g_p + g_c)

    def state_rhs(self, xc, z, u, zdot):
        return xc

    def linear_part(self):
        return jnp.zeros((0, 0))

    def singularity_margin(self, z):
        g_p, g_c, _, _ = self._terms(z)
        return jnp.abs(self.lam * g_p + g_c) / self.singular_tol

    def sliding_variable(self, z):
        return self.lam * (z[1] + self.c_p * z[0]) + (z[3] + self.c_c * z[2])


@pytree_dataclass
class StateFeedback:
    """Linear state feedback u = -K z (the LQR baseline).

    Attributes:
        K: gain (4,) in N m per rad (and per rad/s).
    """

    K: jnp.ndarray

    state_size = 0

    def validate(self) -> "StateFeedback":
        check("K", self.K, np.all(np.isfinite(self.K)) and np.shape(self.K)[-1:] == (4,), "4 finite numbers")
        return self

    @classmethod
    def lqr(cls, A=paper.A, B=paper.B, Q=paper.Q, R=paper.R) -> "StateFeedback":
        """u = -K z with K the LQR gain of (A, B, Q, R), the paper's by default."""
        K, _ = lqr(jnp.asarray(A), jnp.asarray(B), jnp.asarray(Q), R)
        return cls(K=K).validate()

    def init(self, z0):
        return _no_state(z0)

    def control(self, xc, z, t):
        return -dot(self.K, z)

    def state_rhs(self, xc, z, u, zdot):
        return xc

    def linear_part(self):
        return jnp.zeros((0, 0))

    def singularity_margin(self, z):
        return jnp.inf + 0.0 * z[0]

    def sliding_variable(self, z):
        return dot(self.K, z)
