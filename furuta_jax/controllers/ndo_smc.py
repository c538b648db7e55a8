"""NDO-based sliding mode controller of the paper's (13)-(17)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax.model import paper
from furuta_jax._internal.linalg import dot, expm_blocks, inv_blocks, matvec
from furuta_jax._internal.pytree import as_float, check, is_concrete, pytree_dataclass, set_fields, static_field
from furuta_jax.controllers.base import Controller, safe_power, sat
from furuta_jax.controllers.observer import ASSIGNMENTS, channel_gains, observer_init, observer_matrix, observer_rhs

__all__ = ["NdoSmc", "COMPENSATIONS", "DEFAULT_OMEGA", "GAIN_FIELDS"]

COMPENSATIONS = ("consistent", "as_printed", "unweighted")
"""Forms of the disturbance compensation in u_eq (see :class:`NdoSmc`)."""
DEFAULT_OMEGA = 0.05
"""Default boundary layer of sat() (same unit as sigma = K z; the paper gives none)."""
GAIN_FIELDS = ("K", "A", "B", "p", "c1", "c2", "gamma", "Omega")

_SHAPES = {"K": (4,), "A": (4, 4), "B": (4,), "p": (4,)}
_SHAPE_TEXT = {"K": "4 finite numbers [K1, K2, K3, K4]", "A": "a finite (4, 4) matrix", "B": "4 finite numbers",
               "p": "4 finite numbers [p1, p2, p3, p4] > 0"}


def _trailing(shape):
    return lambda v: v.shape[v.ndim - len(shape):] == shape and v.ndim >= len(shape) and np.all(np.isfinite(v))


@pytree_dataclass
class NdoSmc(Controller):
    """NDO-based sliding mode controller of the paper's (13)-(17).

    u = (K B)^-1 (-K A z + comp - c1 |sigma|^gamma sat(sigma / Omega) - c2 sigma),
    sigma = K z, where comp is ``K2 d1hat + K4 d2hat`` (``compensation="consistent"``,
    from the proof of Theorem 1), ``d1hat' + d2hat'`` (``"as_printed"``, eq. (15)) or
    ``d1hat + d2hat`` (``"unweighted"``, the proof's eq. (19)); d1hat, d2hat in rad/s^2.
    Every gain may carry leading batch axes (for ``vmap``).

    Attributes:
        K: sliding surface (4,) (sigma in rad-weighted units).
        A, B: nominal linear model (4, 4), (4,) used by the observer and u_eq.
        p: observer gains [p1, p2, p3, p4] (> 0), shape (4,); see ``furuta_jax.controllers.observer``.
        c1: power-rate gain (> 0). c2: proportional gain (>= 0).
        gamma: power-rate exponent in (0, 1). Omega: boundary layer of sat() (> 0).
        assignment: observer gain assignment, ``"as_printed"`` or ``"swapped"`` (static).
        compensation: ``"consistent"``, ``"as_printed"`` or ``"unweighted"`` (static).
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

    def __check_init__(self) -> None:
        if self.assignment not in ASSIGNMENTS:
            raise ValueError(f"assignment must be one of {list(ASSIGNMENTS)}; got {self.assignment!r}")
        if self.compensation not in COMPENSATIONS:
            raise ValueError(f"compensation must be one of {list(COMPENSATIONS)}; got {self.compensation!r}")
        set_fields(self, **{n: as_float(n, getattr(self, n)) for n in GAIN_FIELDS})
        self.validate()

    def validate(self) -> "NdoSmc":
        """Raise ``ValueError`` naming the first gain outside its allowed range (traced gains are skipped)."""
        for name, shape in _SHAPES.items():
            check(name, getattr(self, name), _trailing(shape), _SHAPE_TEXT[name])
        check("p", self.p, lambda v: np.all(v > 0), _SHAPE_TEXT["p"])
        check("c1", self.c1, lambda v: np.isfinite(v) & (v > 0), "finite and > 0")
        check("c2", self.c2, lambda v: np.isfinite(v) & (v >= 0), "finite and >= 0")
        check("gamma", self.gamma, lambda v: (v > 0) & (v < 1), "in the open interval (0, 1)")
        check("Omega", self.Omega, lambda v: np.isfinite(v) & (v > 0), "finite and > 0")
        if is_concrete(self.B):
            B = np.asarray(self.B)
            check("K", self.K, lambda K: np.all(np.abs(np.einsum("...i,...i", K, B)) > 1e-9),
                  "such that K B != 0 (the law divides by K B)")
        return self

    @classmethod
    def paper(cls, *, K=None, A=None, B=None, Omega=DEFAULT_OMEGA, assignment: str = "as_printed",
              compensation: str = "consistent", p=None, c1=None, c2=None, gamma=None) -> "NdoSmc":
        """The paper's design: printed K, (32), p = (600, 28000, 50, 1500), c1 = 15, c2 = 10, gamma = 0.5.

        Any argument given replaces the paper's value; ``K="lqr"`` takes K_LQR of the
        paper's Q, R (:func:`furuta_jax.model.linear.paper_lqr_gain`).
        """
        if isinstance(K, str):
            from furuta_jax.model.linear import sliding_surface

            K = sliding_surface(K)
        pick = lambda v, d: d if v is None else v  # noqa: E731
        return cls(K=pick(K, paper.K), A=pick(A, paper.A), B=pick(B, paper.B), p=pick(p, paper.P_GAINS),
                   c1=pick(c1, paper.C1), c2=pick(c2, paper.C2), gamma=pick(gamma, paper.GAMMA), Omega=Omega,
                   assignment=assignment, compensation=compensation)

    def init(self, z0):
        return observer_init(z0)

    def compensation_term(self, xc):
        """The disturbance compensation of u_eq (rad/s^2 weighted like sigma'), from the
        observer state xc = [e2, d1hat, e4, d2hat] by ``compensation``."""
        if self.compensation == "consistent":
            return self.K[1] * xc[1] + self.K[3] * xc[3]
        if self.compensation == "unweighted":
            return xc[1] + xc[3]  # (19): d1hat + d2hat, not weighted by K2, K4
        # The printed (15): the time derivatives dhat' = k_d e of the estimates.
        kd, _ = channel_gains(self.p, self.assignment)
        return kd[0] * xc[0] + kd[1] * xc[2]

    def control(self, xc, z, t):
        KB = dot(self.K, self.B)
        sigma = dot(self.K, z)
        comp = self.compensation_term(xc)
        switching = -self.c1 * safe_power(sigma, self.gamma) * sat(sigma / self.Omega) - self.c2 * sigma
        return (-dot(self.K, matvec(self.A, z)) + comp + switching) / KB

    def state_rhs(self, xc, z, u, zdot):
        return observer_rhs(xc, z, u, zdot, self.A, self.B, self.p, self.assignment)

    def linear_part(self):
        return observer_matrix(self.p, self.assignment)

    def sliding_variable(self, z):
        return dot(self.K, z)

    # Sampled-data form: the observer is kept in absolute coordinates s = [z2hat, d1hat,
    # z4hat, d2hat] (the readings are samples, there is no true derivative to subtract).
    # Per channel d/dt [zhat, dhat] = M [zhat, dhat] + w with M = [[-k_z, -1], [k_d, 0]] (the
    # blocks of linear_part) and w = [nominal + k_z z, -k_d z] held over the period, so the
    # exact zero-order-hold update is Phi = exp(M Ts), Gamma = M^-1 (Phi - I).
    def sampled_init(self, z0):
        zero = 0.0 * z0[0]
        return jnp.stack([z0[1], zero, z0[3], zero])

    def sampled_prepare(self, Ts):
        M = self.linear_part()
        Phi = expm_blocks(M * Ts, self.linear_blocks)
        return Phi, inv_blocks(M, self.linear_blocks) @ (Phi - jnp.eye(4, dtype=M.dtype))

    def sampled_control(self, s, z, t):
        return self.control(jnp.stack([s[0] - z[1], s[1], s[2] - z[3], s[3]]), z, t)

    def sampled_update(self, s, z, u, aux):
        Phi, Gamma = aux
        kd, kz = channel_gains(self.p, self.assignment)
        w = []
        for j, row in enumerate((1, 3)):
            nominal = dot(self.A[row], z) + self.B[row] * u
            w += [nominal + kz[j] * z[row], -kd[j] * z[row]]
        return matvec(Phi, s) + matvec(Gamma, jnp.stack(w))
