"""A safe excitation for identification: a multisine arm torque around the hanging pendulum, checked in simulation.

The torque is a sum of ``n_freq`` cosines at harmonics of 1 / t_final between ``f_min`` and
``f_max`` (log-spaced; default a quarter to four times the hanging pendulum's frequency), with
Schroeder phases (a low peak for its power), faded in and out over :data:`FADE` of the record so
that the arm starts and ends near rest. Its peak is ``u_max`` at first; the plan is simulated on
the plant (with its friction, and the motor's voltage limit when there is a motor) from rest,
hanging, and scaled down until the arm stays within ``phi1_max`` of its start, the pendulum within
:data:`SWING_MAX` of hanging and the motor within its voltage. A plan that still breaks a limit at
1/100 of the torque is refused.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import functools

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.identify.data import motor_torque_model
from furuta_jax.identify.model import combinations, simulate_segment

__all__ = ["Plan", "multisine", "plan_excitation", "quantise", "FADE", "SWING_MAX"]

FADE = 0.1
"""Fraction of the record over which the multisine fades in (and out): a half cosine."""
SWING_MAX = 1.5
"""Largest pendulum swing from hanging allowed in the plan's simulation (rad): it never turns over."""


class Plan(NamedTuple):
    """An excitation plan and its simulated response (arrays of shape (N,) or (N, 4)).

    Attributes:
        t: sample times (s). u: arm torque (N m), held over each sample period.
        states: simulated [phi1, phi1dot, phi2, phi2dot] (rad, rad/s) from rest, hanging.
        volts: the motor voltage (V) that gives u at the simulated arm rate, or ``None`` without a motor.
        scale: the peak torque over ``u_max`` (1: not scaled down).
        frequencies: the multisine's frequencies (Hz).
        limits: {"u_max" N m, "phi1_max" rad, "swing_max" rad, "v_max" V or None}.
    """

    t: np.ndarray
    u: np.ndarray
    states: np.ndarray
    volts: np.ndarray | None
    scale: float
    frequencies: np.ndarray
    limits: dict


def multisine(t: np.ndarray, frequencies: np.ndarray) -> np.ndarray:
    """A unit-peak multisine with Schroeder phases at ``frequencies`` (Hz), faded in and out (:data:`FADE`)."""
    n = len(frequencies)
    phases = -np.pi * np.arange(n) * (np.arange(n) + 1) / n
    s = np.sum(np.cos(2 * np.pi * frequencies[:, None] * t[None] + phases[:, None]), axis=0)
    T = t[-1] - t[0]
    x = np.clip(np.minimum(t - t[0], t[-1] - t) / max(FADE * T, 1e-12), 0.0, 1.0)
    s = s * 0.5 * (1 - np.cos(np.pi * x))
    return s / np.max(np.abs(s))


def _frequencies(params, t_final: float, f_min: float | None, f_max: float | None, n_freq: int) -> np.ndarray:
    a, b, c, _, e = (float(v) for v in combinations(params))
    f_hang = math.sqrt(e * a / (a * c - b**2)) / (2 * math.pi)  # the hanging pendulum with the arm free
    lo = f_min if f_min is not None else 0.25 * f_hang
    hi = f_max if f_max is not None else 4.0 * f_hang
    if not 0 < lo < hi:
        raise ValueError(f"--f-min must be > 0 and below --f-max; got {lo:g} and {hi:g} Hz")
    k = np.unique(np.round(np.geomspace(lo, hi, n_freq) * t_final))
    return np.maximum(k, 1) / t_final


def plan_excitation(params, friction=(0.0, 0.0, 0.0, 0.0), *, u_max: float, phi1_max: float, t_final: float = 10.0,
                    ts: float = 1e-3, f_min: float | None = None, f_max: float | None = None, n_freq: int = 12,
                    motor=None, substeps: int = 4) -> Plan:
    """The largest multisine plan (module docstring) within the limits on ``params`` with ``friction``.

    Args:
        params: the plant (:class:`~furuta_jax.model.params.FurutaParams`).
        friction: (b1 N m s/rad, tau_c1 N m, b2 N m s/rad, tau_c2 N m).
        u_max: peak torque (N m, > 0). phi1_max: largest arm excursion from its start (rad, > 0).
        t_final: length (s). ts: sample period (s). f_min, f_max: band (Hz; default from the plant).
        n_freq: number of frequencies. motor: (R, kt, ke, gear, v_max) of a DC motor, or ``None``.
        substeps: RK4 steps per sample period of the check.

    Raises:
        ValueError: naming the option whose limit no scaling can keep.
    """
    for name, v in (("--u-max", u_max), ("--phi1-max", phi1_max), ("--t-final", t_final), ("--ts", ts)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0; got {v!r}")
    n = int(round(t_final / ts)) + 1
    if n < 100:
        raise ValueError(f"--t-final: {t_final:g} s at --ts {ts:g} s is {n} samples; at least 100 are needed")
    t = np.arange(n) * ts
    freqs = _frequencies(params, t_final, f_min, f_max, n_freq)
    if freqs[-1] > 0.25 / ts:
        raise ValueError(f"--f-max: {freqs[-1]:g} Hz is above a quarter of the sample rate ({0.25 / ts:g} Hz)")
    shape = multisine(t, freqs)
    kappa = jnp.concatenate([combinations(params), jnp.asarray(friction, dtype=float)])
    gain, b_emf = (None, 0.0) if motor is None else motor_torque_model(motor)
    v_max = None if motor is None else float(motor[4])
    z0 = jnp.array([0.0, 0.0, math.pi, 0.0])
    scale = 1.0
    for _ in range(40):
        u = scale * u_max * shape
        states = np.asarray(_simulate(kappa, z0, jnp.asarray(u), ts, 0.0, g=float(params.g), substeps=substeps))
        ratios = [np.max(np.abs(states[:, 0])) / phi1_max, np.max(np.abs(states[:, 2] - math.pi)) / SWING_MAX]
        volts = None if motor is None else (u + b_emf * states[:, 1]) / gain
        if volts is not None:
            ratios.append(np.max(np.abs(volts)) / v_max)
        worst = max(ratios) if np.all(np.isfinite(states)) else math.inf
        if worst <= 1.0:
            return Plan(t=t, u=u, states=states, volts=volts, scale=scale, frequencies=freqs,
                        limits={"u_max": u_max, "phi1_max": phi1_max, "swing_max": SWING_MAX, "v_max": v_max})
        scale *= 0.9 / worst if math.isfinite(worst) else 0.5
        if scale < 1e-2:
            break
    which = ["--phi1-max", "the pendulum's swing", "the motor's voltage"][int(np.argmax(ratios))]
    raise ValueError(f"excite: no multisine down to 1/100 of --u-max {u_max:g} N m keeps {which} within its limit; "
                     f"raise --phi1-max, shorten --t-final or raise --f-min")


_simulate = functools.partial(jax.jit, static_argnames=("g", "substeps"))(simulate_segment)


def quantise(angle: np.ndarray, counts: int | None, noise_std: float, rng: np.random.Generator) -> np.ndarray:
    """Encoder readings of an angle (rad): Gaussian noise of ``noise_std`` (rad), then rounded to
    ``counts`` per revolution (``None``: not rounded)."""
    y = angle + (rng.normal(0.0, noise_std, angle.shape) if noise_std > 0 else 0.0)
    if counts:
        q = 2 * math.pi / counts
        y = np.round(y / q) * q
    return y
