"""Several control laws behind one pytree, one of them applied per trajectory.

:class:`Switched` lets trajectories driven by laws of different types share one compiled,
batched run: stack a ``Switched`` per trajectory (same laws, each its own ``index``) and
simulate the stack as one batch. Every law's internal state is integrated (each sees the
same measurements and the applied torque); only the law named by ``index`` drives the
plant, so a trajectory is the one that law alone gives. Each step evaluates every law.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import is_concrete, pytree_dataclass
from furuta_jax.controllers.base import Controller

__all__ = ["Switched"]


def _pick(index, values):
    out = values[0]
    for i, v in enumerate(values[1:], 1):
        out = jnp.where(index == i, v, out)
    return out


@pytree_dataclass
class Switched(Controller):
    """The law ``laws[index]`` applied; the others' states run alongside.

    Attributes:
        laws: tuple of controllers. Continuous state: the laws' states one after the other
            (length the sum of theirs); sampled-data state: a tuple, one per law.
        index: which law's torque is applied (integer-valued leaf, 0 <= index < len(laws);
            under ``vmap`` one per trajectory).
    """

    laws: tuple
    index: Any = 0

    def __check_init__(self) -> None:
        if not isinstance(self.laws, tuple) or not self.laws or not all(isinstance(c, Controller) for c in self.laws):
            raise ValueError(f"Switched.laws must be a non-empty tuple of controllers; got {self.laws!r}")

    def validate(self) -> "Switched":
        """Raise ``ValueError`` for a law outside its ranges or an index outside [0, len(laws))."""
        for law in self.laws:
            law.validate()
        if is_concrete(self.index):
            index = np.asarray(self.index)
            if not (np.all(index == np.round(index)) and np.all((index >= 0) & (index < len(self.laws)))):
                raise ValueError(f"Switched.index must be an integer from 0 to {len(self.laws) - 1}; got {self.index!r}")
        return self

    @property
    def _offsets(self) -> list[int]:
        out = [0]
        for law in self.laws:
            out.append(out[-1] + law.state_size)
        return out

    @property
    def state_size(self) -> int:
        return self._offsets[-1]

    @property
    def linear_blocks(self):
        blocks = []
        for law, start in zip(self.laws, self._offsets):
            if law.state_size:
                own = law.linear_blocks or ((0, law.state_size),)
                blocks += [(start + lo, start + hi) for lo, hi in own]
        return tuple(blocks)

    def law_state(self, xc, i: int):
        """Law ``i``'s part of a state (continuous: the last axis sliced; sampled: the tuple's member)."""
        if isinstance(xc, tuple):
            return xc[i]
        lo, hi = self._offsets[i], self._offsets[i + 1]
        return xc[..., lo:hi]

    def _parts(self, xc):
        return [self.law_state(xc, i) for i in range(len(self.laws))]

    def init(self, z0):
        return jnp.concatenate([law.init(z0) for law in self.laws] + [jnp.zeros((0,), jnp.result_type(z0))])

    def control(self, xc, z, t):
        return _pick(self.index, [law.control(x, z, t) for law, x in zip(self.laws, self._parts(xc))])

    def state_rhs(self, xc, z, u, zdot):
        parts = [law.state_rhs(x, z, u, zdot) for law, x in zip(self.laws, self._parts(xc))]
        return jnp.concatenate(parts + [jnp.zeros((0,), jnp.result_type(xc))])

    def linear_part(self):
        parts = [(lo, jnp.asarray(law.linear_part())) for law, lo in zip(self.laws, self._offsets) if law.state_size]
        n = self.state_size
        out = jnp.zeros((n, n), jnp.result_type(*(L for _, L in parts)) if parts else float)
        for lo, L in parts:
            out = out.at[lo:lo + L.shape[0], lo:lo + L.shape[0]].set(L)
        return out

    def singularity_margin(self, z):
        return _pick(self.index, [law.singularity_margin(z) for law in self.laws])

    def sliding_variable(self, z):
        return _pick(self.index, [law.sliding_variable(z) for law in self.laws])

    def sampled_init(self, z0):
        return tuple(law.sampled_init(z0) for law in self.laws)

    def sampled_prepare(self, Ts: float):
        return tuple(law.sampled_prepare(Ts) for law in self.laws)

    def sampled_control(self, s, z, t):
        return _pick(self.index, [law.sampled_control(x, z, t) for law, x in zip(self.laws, s)])

    def sampled_update(self, s, z, u, aux):
        return tuple(law.sampled_update(x, z, u, a) for law, x, a in zip(self.laws, s, aux))
