"""Coupled sliding mode controller of the paper's reference [23], as printed in Section 6."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from furuta_jax.model import paper
from furuta_jax._internal.pytree import as_float, check, pytree_dataclass, set_fields
from furuta_jax.controllers.base import Controller
from furuta_jax.model.dynamics import mass_matrix
from furuta_jax.model.params import FurutaParams

__all__ = ["CoupledSmc"]

_GAINS = ("c_p", "c_c", "lam", "k", "singular_tol")


@pytree_dataclass
class CoupledSmc(Controller):
    """Coupled sliding mode controller of the paper's reference [23], as printed in Section 6.

    u = (lam g_p u_p + g_c u_c - k sgn(sigma)) / (lam g_p + g_c) with
    sigma = lam (q1' + c_p q1) + (q2' + c_c q2); g_p, g_c, f_p, f_c from the nominal
    model with only the printed c12 = -m2 l1 l2 sin(phi2) phi2' term of C. The
    products g_p u_p = -f_p - c_p q1' and g_c u_c = -f_c - c_c q2' are formed directly
    (identical to the printed formulas, defined also where g_c = 0).

    Attributes:
        params: nominal parameters used by the law.
        c_p, c_c, lam, k: the law's constants (paper: 0.3, 3.1077, 0.1, 20), > 0.
        singular_tol: the run is labelled ``singular`` once |lam g_p + g_c| falls below
            this (1/(kg m^2); about 76 at the upright state with ``FurutaParams.paper()``).
    """

    auto_dt_cap = 1e-3
    """Largest step (s) :func:`furuta_jax.sim.stepsize.auto_dt` picks for this law: its sgn() switching
    is not resolved at the stability rule's 1e-2 s (labels of a 24 x 24 default map: 84 % equal to
    RK4 at 1e-4 s at dt = 1e-2, 97.7 % at 1e-3, Lawson RK4; ``experiments/coupled_smc_step.py``)."""

    params: FurutaParams
    c_p: jnp.ndarray = paper.COUPLED_SMC["c_p"]
    c_c: jnp.ndarray = paper.COUPLED_SMC["c_c"]
    lam: jnp.ndarray = paper.COUPLED_SMC["lam"]
    k: jnp.ndarray = paper.COUPLED_SMC["k"]
    singular_tol: jnp.ndarray = 1.0

    def __check_init__(self) -> None:
        if not isinstance(self.params, FurutaParams):
            raise ValueError(f"CoupledSmc.params must be a FurutaParams; got {type(self.params).__name__}")
        set_fields(self, **{n: as_float(n, getattr(self, n)) for n in _GAINS})
        self.validate()

    def validate(self) -> "CoupledSmc":
        """Raise ``ValueError`` naming the first parameter or constant out of range."""
        self.params.validate()
        for name in _GAINS:
            check(name, getattr(self, name), lambda v: np.isfinite(v) & (v > 0), "finite and > 0")
        return self

    @classmethod
    def paper(cls, params: FurutaParams | None = None) -> "CoupledSmc":
        """The printed constants on the nominal plant (``FurutaParams.paper()`` by default)."""
        return cls(params=FurutaParams.paper() if params is None else params)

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

    def control(self, xc, z, t):
        g_p, g_c, f_p, f_c = self._terms(z)
        sigma = self.sliding_variable(z)
        num = self.lam * (-f_p - self.c_p * z[1]) + (-f_c - self.c_c * z[3]) - self.k * jnp.sign(sigma)
        return num / (self.lam * g_p + g_c)

    def singularity_margin(self, z):
        g_p, g_c, _, _ = self._terms(z)
        return jnp.abs(self.lam * g_p + g_c) / self.singular_tol

    def sliding_variable(self, z):
        return self.lam * (z[1] + self.c_p * z[0]) + (z[3] + self.c_c * z[2])
