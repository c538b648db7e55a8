"""Classic fixed-step RK4, the reference integrator."""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import pytree_dataclass, static_field
from furuta_jax.solvers.base import _RK4_B, DEFAULT_DT, Solver, _stage_inputs, _stage_loop

__all__ = ["RK4"]


@pytree_dataclass
class RK4(Solver):
    """Classic fixed-step RK4 (the reference).

    Attributes:
        dt: step (s), static; default 5e-5 s.
    """

    dt: float = static_field(default=DEFAULT_DT)
    stages: str = static_field(default="loop")
    name: ClassVar[str] = "rk4"

    def exact_part(self, controller) -> np.ndarray:
        n = 4 + controller.state_size
        return np.zeros((n, n))

    def step(self, rhs, controller, x: tuple, t, d, aux, rig_size: int = 0):
        dt = self.dt
        dtype = x[0].dtype
        nd = 4 + controller.state_size + rig_size
        ts, ds = _stage_inputs(t, dt, d)
        a = jnp.asarray([dt / 2, dt / 2, dt, 0.0], dtype)  # a[s]: input of stage s + 1 is x + a[s] k_s
        b = jnp.asarray(_RK4_B, dtype)

        def stage(s, y):
            return rhs(ts[s], (ds[s, 0], ds[s, 1]), y)

        def update(s, k, acc):
            acc = tuple(jnp.where(s == 0, kk, aa + b[s] * kk) for aa, kk in zip(acc, k))
            return acc, tuple(xx + a[s] * kk for xx, kk in zip(x[:nd], k[:nd]))

        acc, u, margin, _ = _stage_loop(stage, x, nd, update, self.stages == "straight")
        return tuple(xx + dt / 6 * aa for xx, aa in zip(x, acc)), u, margin
