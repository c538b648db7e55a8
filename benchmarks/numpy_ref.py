"""The closed loop of furuta-jax written again in NumPy, vectorised over trajectories.

The same equations as ``furuta_jax`` (``dynamics``, ``observer_rhs``, ``NdoSmc.control``,
``Disturbance``, the RK4 step and the status rules of ``furuta_jax.sim.simulation``), written
from them by hand: the physically consistent Furuta plant (possibly varied), the NDO-SMC
with consistent compensation and its observer in error coordinates, the paper's external
disturbances, IAE/ITAE/ISE/ITSE accumulated as extra states, events freezing a trajectory.

:func:`rhs` is plain arithmetic, so the same function serves scalars (``numba_ref``
compiles it) and arrays (here). ``constants`` turns furuta_jax objects into the flat
float64 vector ``c`` both references read, so the references cannot drift from the
library's parameter values; the equations themselves are not shared.
"""

from __future__ import annotations

import numpy as np

STABILIZED, DIVERGED, SINGULAR, NONFINITE, UNSETTLED = range(5)

# Layout of the constants vector c.
_NAMES = (
    "m2", "l1", "l2", "J1", "J2", "g",  # plant
    "K0", "K1", "K2", "K3", "KA0", "KA1", "KA2", "KA3", "KB",  # sliding surface, K A, K B
    "A10", "A11", "A12", "A13", "A30", "A31", "A32", "A33", "B1", "B3",  # observer model rows
    "kd1", "kz1", "kd2", "kz2", "c1", "c2", "gamma", "Omega",  # observer and switching gains
    "amp1", "amp2", "omega", "phase1", "phase2",  # disturbance (times the per-run switch)
    "phi1_max", "phi2_max", "rate_max", "settle_phi1", "settle_phi2", "settle_rate",
)
IDX = {name: i for i, name in enumerate(_NAMES)}
N_CONSTANTS = len(_NAMES)


def constants(controller, params, config) -> np.ndarray:
    """The float64 constants vector of an ``NdoSmc`` (consistent compensation), a plant
    ``FurutaParams`` and a ``SimConfig`` (disturbance amplitudes and status criteria)."""
    from furuta_jax.controllers.observer import channel_gains

    if type(controller).__name__ != "NdoSmc" or controller.compensation != "consistent":
        raise ValueError("the references implement the NDO-SMC with consistent compensation only")
    K, A, B = (np.asarray(v, dtype=float) for v in (controller.K, controller.A, controller.B))
    kd, kz = (np.asarray(v, dtype=float) for v in channel_gains(controller.p, controller.assignment))
    d, cr = config.disturbance, config.criteria
    amp, phase = np.asarray(d.amplitude, dtype=float), np.asarray(d.phase, dtype=float)
    values = dict(
        m2=params.m2, l1=params.l1, l2=params.l2, J1=params.J1, J2=params.J2, g=params.g,
        K0=K[0], K1=K[1], K2=K[2], K3=K[3], KA0=(K @ A)[0], KA1=(K @ A)[1], KA2=(K @ A)[2], KA3=(K @ A)[3], KB=K @ B,
        A10=A[1, 0], A11=A[1, 1], A12=A[1, 2], A13=A[1, 3], A30=A[3, 0], A31=A[3, 1], A32=A[3, 2], A33=A[3, 3],
        B1=B[1], B3=B[3], kd1=kd[0], kz1=kz[0], kd2=kd[1], kz2=kz[1],
        c1=controller.c1, c2=controller.c2, gamma=controller.gamma, Omega=controller.Omega,
        amp1=amp[0], amp2=amp[1], omega=d.omega, phase1=phase[0], phase2=phase[1],
        phi1_max=cr.phi1_max, phi2_max=cr.phi2_max, rate_max=cr.rate_max,
        settle_phi1=cr.settle_phi1, settle_phi2=cr.settle_phi2, settle_rate=cr.settle_rate,
    )
    return np.array([float(values[n]) for n in _NAMES])


def rhs(c, z0, z1, z2, z3, e2, d1, e4, d2, dc1, dc2):
    """Closed-loop derivative; works on floats and on arrays.

    State: plant z = (z0..z3) = (phi1, phi1dot, phi2, phi2dot), observer (e2, d1hat, e4,
    d2hat) with e = zhat - z; dc1, dc2: external disturbances at this time. Returns the 8
    derivatives and the control u.
    """
    # NDO-SMC: u = (K B)^-1 (-K A z + K2 d1hat + K4 d2hat - c1 |s|^gamma sat(s/Omega) - c2 s)
    s = c[6] * z0 + c[7] * z1 + c[8] * z2 + c[9] * z3
    sat = np.minimum(np.maximum(s / c[32], -1.0), 1.0)
    # |s|^gamma as exp(gamma log|s|), the form furuta_jax uses (log 0 = -inf gives 0).
    switching = -c[29] * np.exp(c[31] * np.log(np.abs(s))) * sat - c[30] * s
    kaz = c[10] * z0 + c[11] * z1 + c[12] * z2 + c[13] * z3
    u = (-kaz + c[7] * d1 + c[9] * d2 + switching) / c[14]
    # Plant: D(q) qdd = [u, 0] - C(q, qd) qd - G(q), written out.
    m2, l1, l2, J1, J2, g = c[0], c[1], c[2], c[3], c[4], c[5]
    sn, cs = np.sin(z2), np.cos(z2)
    b = m2 * l1 * l2
    h = m2 * l2 * l2 * sn * cs
    d11 = J1 + m2 * (l1 * l1 + l2 * l2 * sn * sn)
    d12 = b * cs
    d22 = J2 + m2 * l2 * l2
    r1 = u - 2.0 * h * z1 * z3 + b * sn * z3 * z3
    r2 = h * z1 * z1 + m2 * g * l2 * sn
    det = d11 * d22 - d12 * d12
    a1 = (d22 * r1 - d12 * r2) / det + dc1
    a3 = (d11 * r2 - d12 * r1) / det + dc2
    # Observer on the linear nominal model, error coordinates: e' = nominal - z' - kz e - dhat.
    nom1 = c[15] * z0 + c[16] * z1 + c[17] * z2 + c[18] * z3 + c[23] * u
    nom3 = c[19] * z0 + c[20] * z1 + c[21] * z2 + c[22] * z3 + c[24] * u
    return (z1, a1, z3, a3, nom1 - a1 - c[26] * e2 - d1, c[25] * e2, nom3 - a3 - c[28] * e4 - d2, c[27] * e4, u)


def disturbance(c, enabled, t):
    return enabled * c[33] * np.sin(c[35] * t + c[36]), enabled * c[34] * np.sin(c[35] * t + c[37])


def disturbance_table(c, dt: float, n_steps: int) -> np.ndarray:
    """sin(omega t + phase) at the stage times t, t + dt/2, t + dt of every step: (n_steps, 3, 2)."""
    t = np.arange(n_steps) * dt
    times = np.stack([t, t + dt / 2, t + dt], axis=-1)
    return np.sin(c[35] * times[..., None] + np.array([c[36], c[37]]))


def propagators(c, dt):
    """(H, F) = (exp(L dt/2), exp(L dt)) of the observer's linear part, each as (8,): the two
    2 x 2 channel blocks row-major, from the same constants as :func:`rhs` (the Lawson RK4 step of
    ``numba_ref`` and ``c_ref``; needs scipy)."""
    from scipy.linalg import expm

    out = []
    for h in (dt / 2, dt):
        blocks = [expm(np.array([[-c[kz], -1.0], [c[kd], 0.0]]) * h).ravel() for kd, kz in ((25, 26), (27, 28))]
        out.append(np.ascontiguousarray(np.concatenate(blocks)))
    return tuple(out)


def _integrands(t, z0, z2, u):
    a1, a2 = np.abs(z0), np.abs(z2)
    s1, s2 = z0 * z0, z2 * z2
    return (a1, t * a1, s1, t * s1, a2, t * a2, s2, t * s2)


def simulate(c: np.ndarray, z0: np.ndarray, enabled, dt: float, n_steps: int):
    """RK4 over n_steps of dt for the (N, 4) initial states z0, vectorised over N.

    Returns (status (N,) int, metrics (N, 2, 4): [phi1, phi2] x [IAE, ITAE, ISE, ITSE],
    final z (N, 4)). Events (divergence, non-finite state) freeze a trajectory at its
    last good state, as in furuta_jax.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _simulate(c, z0, enabled, dt, n_steps)


def _simulate(c, z0, enabled, dt, n_steps):
    z0 = np.asarray(z0, dtype=float)
    n = z0.shape[0]
    enabled = np.broadcast_to(np.asarray(enabled, dtype=float), (n,))
    x = [z0[:, i].copy() for i in range(4)] + [np.zeros(n) for _ in range(4 + 8)]
    alive = np.ones(n, dtype=bool)
    status = np.zeros(n, dtype=np.int64)
    for k in range(n_steps):
        t = k * dt
        d_0, d_h, d_1 = disturbance(c, enabled, t), disturbance(c, enabled, t + dt / 2), disturbance(c, enabled, t + dt)

        def f(tt, y, d):
            out = rhs(c, *y[:8], *d)
            return list(out[:8]) + list(_integrands(tt, y[0], y[2], out[8])), out[8]

        k1, u = f(t, x, d_0)
        k2, _ = f(t + dt / 2, [a + dt / 2 * b for a, b in zip(x, k1)], d_h)
        k3, _ = f(t + dt / 2, [a + dt / 2 * b for a, b in zip(x, k2)], d_h)
        k4, _ = f(t + dt, [a + dt * b for a, b in zip(x, k3)], d_1)
        x_new = [a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        finite = np.isfinite(u)
        for a in x_new:
            finite &= np.isfinite(a)
        diverged = (np.abs(x_new[2]) > c[39]) | (np.abs(x_new[0]) > c[38]) | (np.maximum(np.abs(x_new[1]), np.abs(x_new[3])) > c[40])
        event = alive & (~finite | diverged)
        status = np.where(event, np.where(finite, DIVERGED, NONFINITE), status)
        alive &= ~event
        x = [np.where(alive, a, b) for a, b in zip(x_new, x)]
    settled = (np.abs(x[0]) <= c[41]) & (np.abs(x[2]) <= c[42]) & (np.maximum(np.abs(x[1]), np.abs(x[3])) <= c[43])
    status = np.where(alive & ~settled, UNSETTLED, status)
    metrics = np.stack(x[8:16], axis=-1).reshape(n, 2, 4)
    return status, metrics, np.stack(x[:4], axis=-1)
