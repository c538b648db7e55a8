"""Design coordinates of the NDO-SMC: every point is a valid design (``TuneConfig(space="design")``).

Two blocks of four numbers replace the raw gains when all four of them are tuned:

- **observer poles** (p1..p4): per channel the error dynamics are s^2 + k_z s + k_d
  (:func:`furuta_jax.controllers.observer.observer_poles`); the coordinates are
  (log omega_n, log zeta) of each channel, k_d = omega_n^2, k_z = 2 zeta omega_n. Any
  real numbers give a stable observer (omega_n, zeta > 0): complex pairs (zeta < 1) and
  real pairs (zeta >= 1) alike, so a step never crosses into an unstable observer.
- **sliding poles** (K1..K4): the surface sigma = K z with sliding motion poles
  -a and the roots of s^2 + 2 zeta omega s + omega^2, by Ackermann's formula for sliding
  surfaces (Ackermann and Utkin, IEEE TAC 1998): k = e^T P(A), e^T the last row of the
  inverse controllability matrix, P(s) = (s + a)(s^2 + 2 zeta omega s + omega^2), so
  k B = 1, and K = sign(K_start B) |K B| k. The coordinates are
  (log |K B|, log a, log omega, log zeta). Every point is a surface with stable sliding
  motion; any stable surface of the nominal (A, B) is a point (the K3 / K1 ratio is free:
  the printed K has 39.8, the QUBE-Servo 2 result 6.8).

c1, c2 stay in log space and gamma in log-odds, as in the raw gains' coordinates.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["observer_from_design", "observer_design", "surface_from_design", "surface_design", "sliding_poles"]


def _channel_index(assignment: str):
    """Positions of (k_d, k_z) of channel 1 and 2 in p (``observer.channel_gains``)."""
    if assignment == "as_printed":
        return ((0, 1), (2, 3))
    if assignment == "swapped":
        return ((1, 0), (3, 2))
    raise ValueError(f"assignment must be 'as_printed' or 'swapped'; got {assignment!r}")


def observer_from_design(t, assignment: str = "as_printed"):
    """p (4,) from (log omega_1, log zeta_1, log omega_2, log zeta_2) (traceable; omega in rad/s)."""
    out = [None] * 4
    for ch, (i_kd, i_kz) in enumerate(_channel_index(assignment)):
        omega, zeta = jnp.exp(t[2 * ch]), jnp.exp(t[2 * ch + 1])
        out[i_kd], out[i_kz] = omega ** 2, 2.0 * zeta * omega
    return jnp.stack(out)


def observer_design(p, assignment: str = "as_printed") -> np.ndarray:
    """The inverse of :func:`observer_from_design`: (log omega_n, log zeta) per channel from p (4,) > 0."""
    p = np.asarray(p, dtype=float)
    if p.shape != (4,) or not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise ValueError(f"p must be 4 finite numbers > 0; got {p.tolist()}")
    t = []
    for i_kd, i_kz in _channel_index(assignment):
        omega = np.sqrt(p[i_kd])
        t += [np.log(omega), np.log(p[i_kz] / (2.0 * omega))]
    return np.array(t)


def _ackermann_row(A, B):
    """e^T (4,): the last row of the inverse controllability matrix [B, AB, A^2 B, A^3 B]."""
    xp = jnp if isinstance(A, jnp.ndarray) or isinstance(B, jnp.ndarray) else np
    cols = [B]
    for _ in range(3):
        cols.append(A @ cols[-1])
    C = xp.stack(cols, axis=1)
    return xp.linalg.solve(C.T, xp.eye(4)[:, 3])


def surface_from_design(t, A, B, sign: float = -1.0):
    """K (4,) from (log |K B|, log a, log omega, log zeta) on the nominal (A (4, 4), B (4,)) (traceable).

    ``sign``: the sign of K B (the paper's printed K has K B > 0, ``sign`` is that of the starting K)."""
    A, B = jnp.asarray(A), jnp.asarray(B)
    a, omega, zeta = jnp.exp(t[1]), jnp.exp(t[2]), jnp.exp(t[3])
    c2, c1, c0 = a + 2.0 * zeta * omega, 2.0 * a * zeta * omega + omega ** 2, a * omega ** 2
    e = _ackermann_row(A, B)
    eA = e @ A
    eAA = eA @ A
    k = eAA @ A + c2 * eAA + c1 * eA + c0 * e
    return sign * jnp.exp(t[0]) * k


def sliding_poles(K, A, B) -> np.ndarray:
    """The three poles (rad/s, complex (3,)) of the sliding motion on sigma = K z = 0 of (A, B)."""
    K, A, B = (np.asarray(x, dtype=float) for x in (K, A, B))
    KB = float(K @ B)
    if KB == 0 or not np.isfinite(KB):
        raise ValueError(f"K B must be nonzero (the law divides by it); got K = {K.tolist()}")
    e = _ackermann_row(A, B)
    k = K / KB
    M = np.stack([e @ A @ A, e @ A, e], axis=1)
    c, *_ = np.linalg.lstsq(M, k - e @ np.linalg.matrix_power(A, 3), rcond=None)
    return np.roots([1.0, *c])


def surface_design(K, A, B) -> tuple[np.ndarray, float]:
    """((log |K B|, log a, log omega, log zeta), sign of K B) of K (4,): the inverse of :func:`surface_from_design`.

    ``ValueError`` when the sliding motion is not asymptotically stable (a pole with real part >= 0)."""
    K, A, B = (np.asarray(x, dtype=float) for x in (K, A, B))
    poles = sliding_poles(K, A, B)
    if np.any(poles.real >= 0):
        raise ValueError(f"K = {K.tolist()} has an unstable sliding motion (poles {np.round(poles, 4).tolist()}); "
                         "the design coordinates hold only stable surfaces")
    real = poles[np.abs(poles.imag) <= 1e-9 * np.abs(poles)]
    a = -float(np.min(real.real))  # a cubic with real coefficients has a real root; the fastest one if three
    rest = np.delete(poles, int(np.argmin(np.abs(poles + a))))
    omega = float(np.sqrt(np.real(rest[0] * rest[1])))
    zeta = float(-np.real(rest[0] + rest[1]) / (2.0 * omega))
    KB = float(K @ B)
    return np.array([np.log(abs(KB)), np.log(a), np.log(omega), np.log(zeta)]), float(np.sign(KB))
