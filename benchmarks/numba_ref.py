"""The closed loop of ``numpy_ref`` compiled with numba: one trajectory per ``prange`` task,
by RK4 or by the Lawson RK4 step of ``furuta_jax.solvers.LawsonRK4`` (for a like-for-like
per-step cost next to furuta-jax's fast setting).

Needs the ``bench`` extra (``pip install -e .[bench]``). The right-hand side is
``numpy_ref.rhs`` compiled for scalars; the step is the same RK4 and status logic as
``numpy_ref.simulate`` and ``furuta_jax.sim.simulation``. Each trajectory runs its whole
horizon with its state in registers (tuples of floats), parallel over trajectories on
all cores. With ``early_exit`` a trajectory stops at its event (its result is final
then, as in furuta_jax where it is frozen), which a batched per-lane simulator cannot do.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from benchmarks.numpy_ref import DIVERGED, NONFINITE, UNSETTLED, disturbance_table, propagators, rhs as _rhs_py  # noqa: F401

_rhs = njit(inline="always")(_rhs_py)


@njit(inline="always")
def _deriv(c, tt, y, d):
    r = _rhs(c, y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], d[0], d[1])
    a1, a2 = abs(y[0]), abs(y[2])
    s1, s2 = y[0] * y[0], y[2] * y[2]
    return (r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]), (a1, tt * a1, s1, tt * s1, a2, tt * a2, s2, tt * s2), r[8]


@njit(inline="always")
def _axpy(x, h, k):
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7])


@njit(inline="always")
def _combine(x, h, k1, k2, k3, k4):
    return (x[0] + h * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]), x[1] + h * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
            x[2] + h * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]), x[3] + h * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
            x[4] + h * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]), x[5] + h * (k1[5] + 2 * k2[5] + 2 * k3[5] + k4[5]),
            x[6] + h * (k1[6] + 2 * k2[6] + 2 * k3[6] + k4[6]), x[7] + h * (k1[7] + 2 * k2[7] + 2 * k3[7] + k4[7]))


@njit(inline="always")
def _all_finite(v):
    return (np.isfinite(v[0]) and np.isfinite(v[1]) and np.isfinite(v[2]) and np.isfinite(v[3])
            and np.isfinite(v[4]) and np.isfinite(v[5]) and np.isfinite(v[6]) and np.isfinite(v[7]))


@njit(inline="always")
def _block(M, x):
    """x with its observer part x[4:8] multiplied by the block-diagonal propagator M (8,):
    [[M0, M1], [M2, M3]] on (x4, x5), [[M4, M5], [M6, M7]] on (x6, x7)."""
    return (x[0], x[1], x[2], x[3], M[0] * x[4] + M[1] * x[5], M[2] * x[4] + M[3] * x[5],
            M[4] * x[6] + M[5] * x[7], M[6] * x[6] + M[7] * x[7])


@njit(inline="always")
def _nonlinear(c, tt, y, d):
    """The Lawson stages' derivative: the closed loop less the observer's linear part L y."""
    k, q, u = _deriv(c, tt, y, d)
    # L = [[-kz, -1], [kd, 0]] per observer channel (furuta_jax.controllers.observer.observer_matrix).
    return (k[0], k[1], k[2], k[3], k[4] - (-c[26] * y[4] - y[5]), k[5] - c[25] * y[4],
            k[6] - (-c[28] * y[6] - y[7]), k[7] - c[27] * y[6]), q, u


@njit(inline="always")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5], a[6] + b[6], a[7] + b[7])


@njit(inline="always")
def _scale(h, a):
    return (h * a[0], h * a[1], h * a[2], h * a[3], h * a[4], h * a[5], h * a[6], h * a[7])


@njit(inline="always")
def _rk4_step(c, t, dt, x, q, d0, dh, d1, H, F):
    th, t1 = t + dt / 2, t + dt
    k1, q1, u = _deriv(c, t, x, d0)
    k2, q2, _ = _deriv(c, th, _axpy(x, dt / 2, k1), dh)
    k3, q3, _ = _deriv(c, th, _axpy(x, dt / 2, k2), dh)
    k4, q4, _ = _deriv(c, t1, _axpy(x, dt, k3), d1)
    return _combine(x, dt / 6, k1, k2, k3, k4), _combine(q, dt / 6, q1, q2, q3, q4), u


@njit(inline="always")
def _lawson_step(c, t, dt, x, q, d0, dh, d1, H, F):
    # Lawson RK4 as furuta_jax.solvers.LawsonRK4: H = exp(L dt/2), F = exp(L dt) on the observer.
    th, t1 = t + dt / 2, t + dt
    hx, fx = _block(H, x), _block(F, x)
    k1, q1, u = _nonlinear(c, t, x, d0)
    k2, q2, _ = _nonlinear(c, th, _add(hx, _scale(dt / 2, _block(H, k1))), dh)
    k3, q3, _ = _nonlinear(c, th, _axpy(hx, dt / 2, k2), dh)
    k4, q4, _ = _nonlinear(c, t1, _add(fx, _scale(dt, _block(H, k3))), d1)
    xn = _combine(fx, dt / 6, _block(F, k1), _block(H, k2), _block(H, k3), k4)
    return xn, _combine(q, dt / 6, q1, q2, q3, q4), u


@njit(inline="always")
def _run_steps(c, waves, x, q, a1, a2, dt, n_steps, early_exit, lawson, H, F):
    alive = True
    st = 0
    for k in range(n_steps):
        t = k * dt
        d0 = (a1 * waves[k, 0, 0], a2 * waves[k, 0, 1])
        dh = (a1 * waves[k, 1, 0], a2 * waves[k, 1, 1])
        d1 = (a1 * waves[k, 2, 0], a2 * waves[k, 2, 1])
        if lawson:
            xn, qn, u = _lawson_step(c, t, dt, x, q, d0, dh, d1, H, F)
        else:
            xn, qn, u = _rk4_step(c, t, dt, x, q, d0, dh, d1, H, F)
        finite = np.isfinite(u) and _all_finite(xn) and _all_finite(qn)
        diverged = abs(xn[2]) > c[39] or abs(xn[0]) > c[38] or max(abs(xn[1]), abs(xn[3])) > c[40]
        if not finite or diverged:
            st = DIVERGED if finite else NONFINITE
            alive = False
            if early_exit:
                break
            continue
        if alive:
            x, q = xn, qn
    return x, q, alive, st


@njit
def _trajectory(c, waves, z00, z01, z02, z03, en, dt, n_steps, early_exit, lawson, H, F):
    # waves: disturbance_table(), shared by all trajectories (the sines depend on t only).
    a1, a2 = en * c[33], en * c[34]
    x = (z00, z01, z02, z03, 0.0, 0.0, 0.0, 0.0)
    q = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    x, q, alive, st = _run_steps(c, waves, x, q, a1, a2, dt, n_steps, early_exit, lawson, H, F)
    if alive:
        settled = abs(x[0]) <= c[41] and abs(x[2]) <= c[42] and max(abs(x[1]), abs(x[3])) <= c[43]
        if not settled:
            st = UNSETTLED
    return st, q, x


@njit(parallel=True)
def simulate(c, waves, z0, enabled, dt, n_steps, early_exit, lawson, H, F):
    """RK4 (``lawson``: Lawson RK4 with the observer propagators H = exp(L dt/2), F = exp(L dt),
    each (8,), see :func:`propagators`) over n_steps of dt for the (N, 4) initial states z0
    (enabled: (N,) disturbance switch).

    Returns (status (N,), metrics (N, 8) = IAE, ITAE, ISE, ITSE of phi1 then phi2, final z (N, 4)).
    """
    n = z0.shape[0]
    status = np.zeros(n, np.int64)
    metrics = np.zeros((n, 8))
    final = np.zeros((n, 4))
    for i in prange(n):
        st, q, x = _trajectory(c, waves, z0[i, 0], z0[i, 1], z0[i, 2], z0[i, 3], enabled[i], dt, n_steps, early_exit,
                               lawson, H, F)
        status[i] = st
        for j in range(8):
            metrics[i, j] = q[j]
        for j in range(4):
            final[i, j] = x[j]
    return status, metrics, final


def run(c, z0, enabled, dt, n_steps, early_exit=True, solver="rk4"):
    """:func:`simulate` with metrics shaped (N, 2, 4) like furuta_jax; ``solver``: ``"rk4"`` or
    ``"lawson_rk4"`` (the step of ``furuta_jax.solvers.LawsonRK4``)."""
    if solver not in ("rk4", "lawson_rk4"):
        raise ValueError(f"solver must be 'rk4' or 'lawson_rk4'; got {solver!r}")
    z0 = np.ascontiguousarray(z0, dtype=np.float64)
    enabled = np.ascontiguousarray(np.broadcast_to(np.asarray(enabled, dtype=np.float64), (z0.shape[0],)))
    waves = disturbance_table(c, float(dt), int(n_steps))
    H, F = propagators(c, float(dt)) if solver == "lawson_rk4" else (np.zeros(8), np.zeros(8))
    st, m, fz = simulate(c, waves, z0, enabled, float(dt), int(n_steps), bool(early_exit), solver == "lawson_rk4", H, F)
    return st, m.reshape(-1, 2, 4), fz


def threads() -> int:
    return numba.get_num_threads()
