"""Lawson RK4: RK4 in the integrating factor of the controller's stiff linear part (the observer)."""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.linalg import expm_blocks
from furuta_jax._internal.pytree import pytree_dataclass, static_field
from furuta_jax.solvers.base import _RK4_B, FAST_DT, Solver, _small_matvec, _stage_inputs, _stage_loop
from furuta_jax.solvers.rk4 import RK4

__all__ = ["LawsonRK4", "ACCURACY_REACH"]

ACCURACY_REACH = 1.0
"""Largest ``|rate| dt`` Lawson RK4 accepts on its fastest sampled closed-loop rate (see :class:`LawsonRK4`)."""


@pytree_dataclass
class LawsonRK4(Solver):
    """RK4 on v = exp(-L t) x (Lawson): the controller's stiff linear part L (the observer)
    is integrated exactly, only the remaining (plant-rate) terms are sampled by the stages.

    With H = exp(L dt/2), F = exp(L dt) acting on the controller state: stage inputs x,
    H x + dt/2 H k1, H x + dt/2 k2, F x + dt H k3 and x_new = F x + dt/6 (F k1 + 2 H k2 +
    2 H k3 + k4). For a controller without state it is classic RK4. Its rule keeps a
    safety factor of 2 on the remaining rates (RK4 stays stable at twice the step) and an
    accuracy bound: ``|rate| dt <= ACCURACY_REACH`` (1.0) on the fastest of them. RK4's
    local error on a linear mode is ``|z|^5 / 120`` per step (z = rate dt), about
    ``|z|^4 / 120`` over one time constant of the mode (1 / |z| steps): at most 0.8 % of the
    mode's amplitude at the bound, 3 % at the stability limit (|z| = 1.39). Measured on a
    32 x 32 map of the paper's setup (fastest rate 25.7 1/s): every label equal to dt = 1e-3 s
    up to dt = 0.025 s (z = 0.64), 32 % at dt = 0.05 s (z = 1.28; docs/guide/input-checks.md).

    Attributes:
        dt: step (s), static; default 1e-3 s.
    """

    dt: float = static_field(default=FAST_DT)
    stages: str = static_field(default="loop")
    name: ClassVar[str] = "lawson_rk4"
    safety: ClassVar[float] = 2.0
    accuracy_reach: ClassVar[float | None] = ACCURACY_REACH
    sized_by_rule: ClassVar[bool] = True

    def accuracy_warning(self, controller) -> str | None:
        """The NDO-SMC's ``compensation="as_printed"`` feeds the fast observer error back through u,
        which the plant's step does not resolve (Table 1 metrics 6 % and 32 % off the RK4 reference
        at dt = 1e-3 s)."""
        if getattr(controller, "compensation", None) == "as_printed":
            return (f"compensation=as_printed is not accurate with the {self.name} solver (dt = {self.dt:g} s; "
                    f"Table 1 metrics up to 32 % off the RK4 reference); use --solver rk4 --dt 5e-5 "
                    f"(SimConfig(solver='rk4', dt=5e-5))")
        return None

    def exact_part(self, controller) -> np.ndarray:
        n = controller.state_size
        out = np.zeros((4 + n, 4 + n))
        if n:
            out[4:, 4:] = np.asarray(controller.linear_part(), dtype=float)
        return out

    def prepare(self, controller):
        if not controller.state_size:
            return None
        L = controller.linear_part()
        half = expm_blocks(L * (self.dt / 2), controller.linear_blocks)
        return half, half @ half

    def step(self, rhs, controller, x: tuple, t, d, aux, rig_size: int = 0):
        if aux is None:
            return RK4(self.dt, self.stages).step(rhs, controller, x, t, d, None, rig_size)
        dt = self.dt
        n = controller.state_size
        nc = 4 + n  # the exactly integrated controller block is x[4:nc]; the rig slot x[nc:nd] is not
        nd = nc + rig_size
        blocks = controller.linear_blocks
        dtype = x[0].dtype
        half, full = aux
        L = controller.linear_part()
        eye = jnp.eye(n, dtype=dtype)
        P = jnp.stack([half, eye, half, eye])  # applied to k_s in the input of stage s + 1
        ts, ds = _stage_inputs(t, dt, d)
        a = jnp.asarray([dt / 2, dt / 2, dt, 0.0], dtype)
        b = jnp.asarray(_RK4_B, dtype)

        def apply(M, y):
            return y[:4] + _small_matvec(M, y[4:nc], blocks) + y[nc:]

        hx, fx = apply(half, x[:nd]), apply(full, x)

        def stage(s, y):
            xdot, u, m = rhs(ts[s], (ds[s, 0], ds[s, 1]), y)
            linear = _small_matvec(L, y[4:nc], blocks)
            return xdot[:4] + tuple(p - q for p, q in zip(xdot[4:nc], linear)) + xdot[nc:], u, m

        # The final combination F k1 + 2 H k2 + 2 H k3 + k4 of the controller block is formed as
        # H (H k1 + 2 k2 + 2 k3) + k4 (F = H H): H k1 is the product the next stage's input takes
        # anyway, and one product by H after the loop replaces one per stage. Reverse mode sums
        # each propagator entry's cotangent over the lanes at every product (a reduction kernel
        # each): 7 products by a propagator a step instead of 10. The last update hands k4 out as its
        # "next input" (the loop's last input is not used).
        def update(s, k, acc):
            pk = apply(P[s], k[:nd])
            acc = tuple(jnp.where(s == 0, p, jnp.where(s == 3, aa, aa + b[s] * kk)) if 4 <= i < nc
                        else jnp.where(s == 0, kk, aa + b[s] * kk)
                        for i, (aa, kk, p) in enumerate(zip(acc, k, pk + k[nd:])))
            y = tuple(jnp.where(s == 3, kk, jnp.where(s == 2, f, h) + a[s] * p) for f, h, p, kk in zip(fx, hx, pk, k))
            return acc, y

        acc, u, margin, k4 = _stage_loop(stage, x, nd, update, self.stages == "straight")
        combined = _small_matvec(half, acc[4:nc], blocks)
        acc = acc[:4] + tuple(h + kk for h, kk in zip(combined, k4[4:nc])) + acc[nc:]
        return tuple(f + dt / 6 * aa for f, aa in zip(fx, acc)), u, margin
