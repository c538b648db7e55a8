"""Linear state feedback u = -K z (the LQR baseline)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.linalg import dot
from furuta_jax._internal.pytree import as_float, check, pytree_dataclass, set_fields
from furuta_jax.controllers.base import Controller

__all__ = ["StateFeedback"]


@pytree_dataclass
class StateFeedback(Controller):
    """Linear state feedback u = -K z (the LQR baseline).

    Attributes:
        K: gain (4,) in N m per rad (and per rad/s); leading batch axes allowed.
    """

    K: jnp.ndarray

    def __check_init__(self) -> None:
        set_fields(self, K=as_float("K", self.K))
        self.validate()

    def validate(self) -> "StateFeedback":
        """Raise ``ValueError`` unless K is 4 finite numbers (per batch member)."""
        check("K", self.K, lambda v: v.ndim >= 1 and v.shape[-1] == 4 and np.all(np.isfinite(v)), "4 finite numbers [K1, K2, K3, K4]")
        return self

    @classmethod
    def lqr(cls, A=None, B=None, Q=None, R=None) -> "StateFeedback":
        """u = -K z with K the LQR gain of (A, B, Q, R), the paper's by default."""
        from furuta_jax.model.linear import paper_lqr_gain

        return cls(K=paper_lqr_gain(A, B, Q, R))

    def control(self, xc, z, t):
        return -dot(self.K, z)

    def sliding_variable(self, z):
        return dot(self.K, z)
