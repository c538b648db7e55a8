"""External disturbances d_c1, d_c2 added to the arm and pendulum accelerations z2', z4'.

A disturbance is a pytree dataclass deriving from :class:`Disturbance` whose
``__call__(t)`` maps times ``t`` (any shape, s) to an array of shape ``t.shape + (2,)``
in rad/s^2: ``[..., 0]`` enters z2' (arm), ``[..., 1]`` enters z4' (pendulum). It depends
on time only, so the simulator evaluates it for every step of a chunk up front, outside
the per-trajectory loop. Write your own by subclassing::

    @fj.pytree_dataclass
    class Step(fj.Disturbance):
        t0: float = 1.0
        size: float = 0.2

        def __call__(self, t):
            t = jnp.asarray(t)
            on = jnp.where(t >= self.t0, self.size, 0.0)
            return jnp.stack([on, jnp.zeros_like(on)], axis=-1)
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from furuta_jax._pytree import check, pytree_dataclass

__all__ = ["Disturbance", "Sinusoids", "NoDisturbance", "Scaled"]


class Disturbance:
    """Base class of external disturbances (see the module docstring for the contract)."""

    def __call__(self, t) -> jnp.ndarray:  # pragma: no cover - the contract
        raise NotImplementedError

    def validate(self) -> "Disturbance":
        """Raise ``ValueError`` for fields outside their range (none by default)."""
        return self

    def scaled(self, factor) -> "Scaled":
        """This disturbance multiplied by ``factor`` (0 switches it off; a leaf, so a batch
        of cases can switch it per case without retracing)."""
        return Scaled(self, factor)


@pytree_dataclass
class Sinusoids(Disturbance):
    """The paper's form: d_cj = amplitude[j] sin(omega t + phase[j]).

    The defaults are the paper's d_c1 = sin(0.3 t), d_c2 = 0.5 sin(pi/2 + 0.3 t).

    Attributes:
        amplitude: (2,) amplitudes (rad/s^2). omega: angular frequency (rad/s).
        phase: (2,) phases (rad).
    """

    amplitude: Any = (1.0, 0.5)
    omega: Any = 0.3
    phase: Any = (0.0, math.pi / 2)

    def __check_init__(self) -> None:
        # Values are checked, not converted: Python numbers keep the config hashable
        # (``jit(..., static_argnums=...)`` of a SimConfig).
        check("Sinusoids.amplitude", self.amplitude, lambda v: v.shape == (2,) and np.all(np.isfinite(v)), "2 finite numbers (rad/s^2)")
        check("Sinusoids.phase", self.phase, lambda v: v.shape == (2,) and np.all(np.isfinite(v)), "2 finite numbers (rad)")
        check("Sinusoids.omega", self.omega, lambda v: v.shape == () and np.isfinite(v), "a finite number (rad/s)")

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        return jnp.asarray(self.amplitude) * jnp.sin(self.omega * t[..., None] + jnp.asarray(self.phase))


@pytree_dataclass
class NoDisturbance(Disturbance):
    """No external disturbance."""

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        return jnp.zeros(t.shape + (2,), dtype=t.dtype)


@pytree_dataclass
class Scaled(Disturbance):
    """``factor`` times another disturbance (see :meth:`Disturbance.scaled`).

    Attributes:
        disturbance: the disturbance scaled. factor: a scalar multiplier (0 switches it off).
    """

    disturbance: Disturbance
    factor: Any = 1.0

    def __check_init__(self) -> None:
        if not isinstance(self.disturbance, Disturbance):
            raise ValueError(f"Scaled.disturbance must be a Disturbance; got {type(self.disturbance).__name__}")

    def __call__(self, t) -> jnp.ndarray:
        return self.factor * self.disturbance(t)
