"""Sensors and the sampled-data loop's settings: what the digital controller of a rig reads and how often.

:class:`Sensors` (encoders, noise, the velocity estimate) and :class:`Sampling` (sample period,
delay, sensors) are settings records; the loop that runs them is :mod:`furuta_jax.sim.sampled`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, static_field

__all__ = ["Sensors", "Sampling", "VELOCITY_SOURCES", "filtered_velocity"]

VELOCITY_SOURCES = ("filter", "exact")


@pytree_dataclass
class Sensors:
    """Angle sensors of a sampled loop.

    Attributes:
        encoder_counts: counts per revolution of both encoders (static; None: no quantization).
        noise_std: standard deviation of the Gaussian noise on each angle reading (rad).
        seed: integer seed of the noise (a leaf: vmap over seeds for Monte Carlo).
        velocity: ``"filter"`` (filtered difference of the readings) or ``"exact"`` (static).
        cutoff_hz: corner frequency f_c of the velocity filter (Hz).
    """

    encoder_counts: int | None = static_field(default=None)
    noise_std: Any = 0.0
    seed: Any = 0
    velocity: str = static_field(default="filter")
    cutoff_hz: Any = 50.0

    def __check_init__(self) -> None:
        if self.encoder_counts is not None and not (isinstance(self.encoder_counts, int) and self.encoder_counts >= 4):
            raise ValueError(f"Sensors.encoder_counts must be an integer >= 4 (counts per revolution) or None; "
                             f"got {self.encoder_counts!r}")
        if self.velocity not in VELOCITY_SOURCES:
            raise ValueError(f"Sensors.velocity must be one of {list(VELOCITY_SOURCES)}; got {self.velocity!r}")
        check("Sensors.noise_std", self.noise_std, lambda v: np.isfinite(v) & (v >= 0), "finite and >= 0 (rad)")
        check("Sensors.cutoff_hz", self.cutoff_hz, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (Hz)")

    def filter_pole(self, Ts: float):
        """a = exp(-2 pi f_c Ts), the pole of the velocity filter at the sample period Ts (s)."""
        return jnp.exp(-2.0 * jnp.pi * self.cutoff_hz * Ts)

    def read(self, angles: jnp.ndarray, k) -> jnp.ndarray:
        """The reading (2,) of the true angles (2,) (rad) at sample k."""
        noise = jax.random.normal(jax.random.fold_in(jax.random.PRNGKey(self.seed), k), (2,), angles.dtype)
        measured = angles + self.noise_std * noise
        if self.encoder_counts is None:
            return measured
        q = 2.0 * jnp.pi / self.encoder_counts
        return measured + jax.lax.stop_gradient(jnp.round(measured / q) * q - measured)


def filtered_velocity(a, velocity, reading, previous, Ts: float):
    """The velocity estimate one sample on: v_k = a v_{k-1} + (1 - a) (theta_k - theta_{k-1}) / Ts
    (rad/s), from the last estimate, this and the last reading (rad) and the filter's pole a."""
    return a * velocity + (1 - a) * (reading - previous) / Ts


@pytree_dataclass
class Sampling:
    """Sampled-data settings of a :class:`~furuta_jax.sim.simulation.SimConfig`.

    Attributes:
        Ts: sample period (s), static; a multiple of the solver's dt and a divisor of t_final.
        delay: apply each torque one sample late (static).
        sensors: :class:`Sensors`.
    """

    Ts: float = static_field(default=1e-3)
    delay: bool = static_field(default=False)
    sensors: Sensors = Sensors()

    def __check_init__(self) -> None:
        check("Ts", self.Ts, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (s)")
        if not isinstance(self.sensors, Sensors):
            raise ValueError(f"Sampling.sensors must be a Sensors; got {type(self.sensors).__name__}")

    def validate(self, dt: float, t_final: float) -> "Sampling":
        """Raise ``ValueError`` unless Ts is a multiple of dt and a divisor of t_final."""
        ratio, samples = self.Ts / dt, t_final / self.Ts
        check("Ts", self.Ts, abs(ratio - round(ratio)) < 1e-9 * max(ratio, 1.0) and round(ratio) >= 1,
              f"a multiple of dt = {dt:g} s")
        check("Ts", self.Ts, abs(samples - round(samples)) < 1e-6 * max(samples, 1.0), f"a divisor of t_final = {t_final:g} s")
        return self
