"""Fit the plant and its joint friction to recorded runs: multiple shooting, Levenberg-Marquardt, several starts.

Each run is cut into segments of ``segment`` seconds. A segment is simulated from its own initial
state, a free parameter started from the data (Savitzky-Golay smoothed angles and rates, or the
run's rate columns), so no error carries from one segment into the next and a swing that is
chaotic over the whole record still fits. The residuals are the simulated minus the measured
angles of every sample, each angle divided by its run's noise level (from third differences).
The unknowns: the combinations a, b, c, d, e and the friction of :mod:`furuta_jax.identify.model`
(started from a linear inverse-dynamics regression on the smoothed data), and 4 states per segment.
A Levenberg-Marquardt of its own solves the problem from several starts and keeps the best: each
segment depends on the plant and on its own 4 states only, so its Jacobian is computed with 13
tangents (forward mode, :func:`value_and_jacfwd`, all segments at once: the residuals come with
it), reduced to the normal equations' blocks inside the same compiled program, and the states are
eliminated per segment (Schur complement) before the 9 x 9 step; the dense formulation that a
general solver (optimistix's) takes carries 9 + 4 S tangents through every segment, ~10 times the
work at 8 segments (the tests check this solver against optimistix's on a small problem). One
compiled program per number and length of segments.

Standard errors come from the Gauss-Newton covariance s^2 (J^T J)^-1 at the solution, with s^2 the
weighted residual sum of squares over its degrees of freedom, marginalised over the segment
states; those of the fields from it by the delta method. Directions of (log a, ..., log e,
friction) that the data alone (no prior) fix to worse than :data:`SEPARATION` relative standard
error are reported as not separated.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.identify.data import Run, savgol
from furuta_jax.identify.model import KAPPA, ROD_J2_RATIO, fields, simulate_segment
from furuta_jax.rig.friction import COULOMB_EPS

__all__ = ["Fit", "fit", "predict", "SEPARATION", "noise_level", "initial_kappa", "value_and_jacfwd"]

SEPARATION = 0.1
"""A direction of the parameters whose relative standard error (data only) exceeds this is 'not separated'."""
_PRIOR_STD = 1.0  # of the bounded coordinate of d: weak, a factor of ~e on (d - b^2/a) / (c - d)
_DELTA = np.array([1e-3, 1e-1, 1e-3, 1e-1])  # scale of the segment-state unknowns (rad, rad/s, rad, rad/s)


class Fit(NamedTuple):
    """The result of :func:`fit` (units: :data:`furuta_jax.identify.model.UNITS`).

    Attributes:
        kappa: dict of the fitted combinations and friction. se: their standard errors.
        params: dict of the fields m2, l1, l2, J1, J2, g. params_se: their standard errors.
        separation: list of (relative standard error, {name: weight}) of the directions of
            (log a, ..., log e, friction / scale) the data alone fix worst, worst first, those above
            :data:`SEPARATION` only.
        d_from_data: whether the data alone fix d = m2 l2^2 to within :data:`SEPARATION`.
        segments: per run, (starts (S,), fitted states (S, L, 4)) of its segments (sample indices).
        nrms: per run, the normalised RMS error (phi1, phi2) of the segment fit.
        sigma: per run, the noise level (phi1, phi2) (rad) used as weights.
        costs: the final cost of each start; steps: optimiser steps of the best start.
        n_residuals: residuals of the data; segment_samples: samples per segment; g: m/s^2.
    """

    kappa: dict
    se: dict
    params: dict
    params_se: dict
    separation: list
    d_from_data: bool
    segments: list
    nrms: list
    sigma: list
    costs: list
    steps: int
    n_residuals: int
    segment_samples: int
    g: float


def noise_level(y: np.ndarray) -> float:
    """Noise standard deviation of a smooth signal's samples from their third differences (rad); >= 1e-6."""
    return max(float(np.std(np.diff(y, 3)) / np.sqrt(20.0)), 1e-6)


def _smoothed(run: Run):
    half = max(3, int(round(0.025 / run.dt)))
    return savgol(run.phi1, run.dt, half_width=half), savgol(run.phi2, run.dt, half_width=half)


def initial_kappa(runs: Sequence[Run]) -> tuple[np.ndarray, np.ndarray]:
    """(kappa (9,), friction scales (4,)): the inverse-dynamics regression on smoothed data, each value
    moved into its allowed range (a, b, c, e > 0, b^2/a < d < c, friction >= 1 % of its scale)."""
    rows, rhs, scales = [], [], []
    for run in runs:
        (q1, w1, a1), (q2, w2, a2) = _smoothed(run)
        keep = slice(len(q1) // 20, len(q1) - len(q1) // 20)
        s, c = np.sin(q2), np.cos(q2)
        z = np.zeros_like(q1)
        arm = [a1, c * a2 - s * w2**2, z, s**2 * a1 + 2 * s * c * w1 * w2, z, w1, np.tanh(w1 / COULOMB_EPS), z, z]
        pend = [z, c * a1, a2, -s * c * w1**2, -s, z, z, w2, np.tanh(w2 / COULOMB_EPS)]
        rows += [np.stack(arm, 1)[keep], np.stack(pend, 1)[keep]]
        rhs += [(run.u - run.b_emf * w1)[keep], z[keep]]
        scales.append([np.std(run.u), np.std(w1), np.std(w2), np.std(a2)])
    Phi, y = np.concatenate(rows), np.concatenate(rhs)
    norm = np.linalg.norm(Phi, axis=0)
    norm[norm == 0] = 1.0
    kappa = np.linalg.lstsq(Phi / norm, y, rcond=None)[0] / norm
    u_rms, w1_rms, w2_rms, a2_rms = (max(float(v), 1e-12) for v in np.mean(scales, 0))
    a, b, c, d, e = kappa[:5]
    a, b, c, e = (abs(v) if abs(v) > 0 else 1e-6 for v in (a, b, c, e))
    c = max(c, 1.01 * b**2 / a)  # det = a c - b^2 > 0
    lo = b**2 / a
    if not lo < d < c:
        d = lo + (c - lo) * _rod_fraction(a, b, c)
    scale = np.array([u_rms / w1_rms, u_rms, c * a2_rms / w2_rms, c * a2_rms])
    friction = np.maximum(kappa[5:], 0.01 * scale)
    return np.concatenate([[a, b, c, d, e], friction]), scale


def _rod_fraction(a, b, c):
    """Where the convention d = c / (1 + ROD_J2_RATIO) lies in (b^2/a, c), as a fraction in (0.01, 0.99)."""
    lo = b**2 / a
    return jnp.clip((c / (1.0 + ROD_J2_RATIO) - lo) / (c - lo), 0.01, 0.99)


# ----------------------------------------------------------------------------- the least-squares problem


def _kappa_of(theta, ref, scale):
    """kappa (9,) of the unconstrained theta (9,) around the reference kappa ``ref``."""
    a, b, c, e = (ref[i] * jnp.exp(theta[i]) for i in (0, 1, 2, 4))
    lo = b**2 / a
    d = lo + (c - lo) * jax.nn.sigmoid(theta[3])
    return jnp.concatenate([jnp.stack([a, b, c, d, e]), scale * jax.nn.softplus(theta[5:])])


def _theta_of(kappa, ref, scale):
    a, b, c, d, e = kappa[:5]
    lo = b**2 / a
    x = (d - lo) / (c - lo)
    return np.concatenate([np.log(np.array([a, b, c]) / ref[:3]), [np.log(x / (1 - x)), np.log(e / ref[4])],
                           np.log(np.expm1(kappa[5:] / scale))])


def _prior(kappa):
    a, b, c, d = kappa[:4]
    lo = b**2 / a
    x = (d - lo) / (c - lo)
    x0 = _rod_fraction(a, b, c)
    return (jnp.log(x / (1 - x)) - jnp.log(x0 / (1 - x0))) / _PRIOR_STD


def _states(kappa, delta, data, g, substeps):
    z0, u, _, dt, b_emf, _ = data
    # the plant copied to every segment (one lane each): reverse mode then accumulates its cotangent
    # per lane through the time loop and sums over the segments once, after it, where a shared plant
    # has a sum over the segments at every use in every step (the gradient ~1.2x slower)
    plant = jnp.broadcast_to(kappa, (z0.shape[0],) + kappa.shape)
    return jax.vmap(lambda k, z, uu, h, b: simulate_segment(k, z, uu, h, b, g, substeps))(plant, z0 + delta * _DELTA, u, dt, b_emf)


# (S, L, 4) states of every segment, compiled once per shape (run op by op, its loop compiled at each call)
_segment_states = functools.partial(jax.jit, static_argnames=("g", "substeps"))(_states)


def _data_residuals(kappa, delta, data, g, substeps):
    _, _, meas, _, _, weight = data
    zs = _states(kappa, delta, data, g, substeps)
    return ((zs[:, :, (0, 2)] - meas) * weight[:, None, :]).ravel()


def _residuals(kappa, delta, data, g, substeps):
    return jnp.concatenate([_data_residuals(kappa, delta, data, g, substeps), _prior(kappa)[None]])


@functools.partial(jax.jit, static_argnames=("g", "substeps"))
def _cost(theta, delta, ref, scale, data, *, g, substeps):
    """The least-squares cost 0.5 (|r|^2 + prior^2) at (theta, delta), one compiled program (the
    parametrisation and the prior, run op by op, cost more than the segments' simulation did)."""
    kappa = _kappa_of(theta, ref, scale)
    r = _data_residuals(kappa, delta, data, g, substeps)
    return 0.5 * (jnp.sum(r**2) + _prior(kappa) ** 2)


def value_and_jacfwd(f, x):
    """(f(x), its Jacobian (m, n)) of f: (n,) -> (m,) by forward mode, one tangent per column of the
    identity, vmapped. The primal is not batched, so it runs once (``jax.jacfwd`` runs the same program
    but drops the value: the residuals would cost another forward pass)."""
    y, J = jax.vmap(lambda t: jax.jvp(f, (x,), (t,)), out_axes=(None, -1))(jnp.eye(x.shape[0], dtype=x.dtype))
    return y, J


def _segment_jacobians(kappa, delta, data, g, substeps):
    """Per segment: residuals r (S, 2L) and their Jacobian (S, 2L, 13) w.r.t. (kappa, the segment's own
    state unknowns). Each segment depends on its own 4 states only, so a tangent that moves state i of
    every segment at once gives each segment its own column: 13 tangents rather than 9 + 4 S, each
    carried through all segments together (about 1.25x faster than a Jacobian per segment vmapped)."""
    n = delta.shape[0]
    r, J = value_and_jacfwd(lambda x: _data_residuals(x[:9], delta + x[9:], data, g, substeps),
                            jnp.concatenate([kappa, jnp.zeros(4, delta.dtype)]))
    return r.reshape(n, -1), J.reshape(n, -1, 13)


@functools.partial(jax.jit, static_argnames=("g", "substeps"))
def _normal_blocks(kappa, delta, data, *, g, substeps):
    """What the normal equations need of the segments, formed where the Jacobian is (it never leaves
    the program): per segment J^T J (S, 13, 13) and J^T r (S, 13), with J the Jacobian w.r.t. (kappa,
    the segment's states), and |r|^2 over all segments."""
    r, J = _segment_jacobians(kappa, delta, data, g, substeps)
    return jnp.einsum("sni,snj->sij", J, J), jnp.einsum("sni,sn->si", J, r), jnp.sum(r**2)


_prior_grad = jax.jit(jax.value_and_grad(_prior))
_kappa_jac = jax.jit(lambda th, ref, scale: (_kappa_of(th, ref, scale), jax.jacfwd(_kappa_of)(th, ref, scale)))


def _gauss_newton(theta, delta, ref, scale, data, *, g, substeps):
    """The block-arrow normal equations at (theta, delta) in theta: (H0 (9, 9) = A^T A + P P^T summed
    over the segments, g0 (9,), A^T B (S, 9, 4), B^T B (S, 4, 4), B^T r (S, 4)), A the residuals'
    Jacobian w.r.t. theta, B w.r.t. the segment states, P the prior's gradient in theta."""
    kappa, dk = _kappa_jac(theta, ref, scale)
    G, Gr, _ = (np.asarray(x) for x in _normal_blocks(kappa, delta, data, g=g, substeps=substeps))
    p, dp = _prior_grad(kappa)
    dk = np.asarray(dk)
    P = np.asarray(dp) @ dk
    H0 = dk.T @ G[:, :9, :9].sum(0) @ dk + np.outer(P, P)
    g0 = dk.T @ Gr[:, :9].sum(0) + P * float(p)
    AtB = np.einsum("ai,sab->sib", dk, G[:, :9, 9:])
    return H0, g0, AtB, G[:, 9:, 9:], Gr[:, 9:]


def _levenberg_marquardt(theta, delta, ref, scale, data, *, g, substeps, max_steps, rtol=1e-10, fixed=False):
    """Levenberg-Marquardt (Marquardt's diagonal scaling) on the block-arrow normal equations: the segment
    states are eliminated per segment (Schur complement), leaving a 9 x 9 system per step; ``fixed``:
    the plant (theta) stays, only the segment states move. Returns (theta, delta, cost, steps)."""
    ref, scale = jnp.asarray(ref), jnp.asarray(scale)

    def cost_at(th, dl):
        return float(_cost(jnp.asarray(th), jnp.asarray(dl), ref, scale, data, g=g, substeps=substeps))

    lam, cost, steps, small = 1e-3, cost_at(theta, delta), 0, 0
    for steps in range(1, max_steps + 1):
        H0, g0, AtB, BtB, Btr = _gauss_newton(theta, delta, ref, scale, data, g=g, substeps=substeps)
        Dt, Ds = np.maximum(np.diag(H0), 1e-12), np.maximum(np.einsum("sii->si", BtB), 1e-12)
        while True:
            M = BtB + lam * np.einsum("si,ij->sij", Ds, np.eye(4))
            Minv = np.linalg.inv(M)
            H = H0 + lam * np.diag(Dt) - np.einsum("sij,sjk,slk->il", AtB, Minv, AtB)
            gr = g0 - np.einsum("sij,sjk,sk->i", AtB, Minv, Btr)
            dtheta = np.zeros_like(gr) if fixed else -np.linalg.solve(H, gr)
            ddelta = -np.einsum("sij,sj->si", Minv, Btr + np.einsum("sji,j->si", AtB, dtheta))
            trial = cost_at(theta + dtheta, delta + ddelta)
            if np.isfinite(trial) and trial <= cost:
                break
            lam *= 4.0
            if lam > 1e12:
                return theta, delta, cost, steps
        # converged: a negligible decrease from a nearly undamped (Gauss-Newton) step, or five in a row (a
        # heavily damped step's small decrease only says the step was short)
        small = small + 1 if cost - trial <= rtol * cost else 0
        theta, delta, cost = theta + dtheta, delta + ddelta, trial
        if small and (lam < 1e-2 or small >= 5):
            break
        lam = max(lam / 3.0, 1e-9)
    return theta, delta, cost, steps


def _segments(runs: Sequence[Run], samples: int):
    z0, u, meas, dt, b_emf, weight, starts, sigma = [], [], [], [], [], [], [], []
    for run in runs:
        n = len(run.t)
        if n < samples:
            raise ValueError(f"--data: {run.name}: {n} samples, fewer than one segment ({samples}); "
                             f"shorten --segment or record longer")
        (q1, w1, _), (q2, w2, _) = _smoothed(run)
        rates = np.stack([w1, w2], 1) if run.rates is None else run.rates
        s = np.arange(0, n - samples + 1, samples)
        sig = np.array([noise_level(run.phi1), noise_level(run.phi2)])
        for k in s:
            z0.append([q1[k], rates[k, 0], q2[k], rates[k, 1]])
            u.append(run.u[k:k + samples])
            meas.append(np.stack([run.phi1[k:k + samples], run.phi2[k:k + samples]], 1))
            dt.append(run.dt)
            b_emf.append(run.b_emf)
            weight.append(1.0 / sig)
        starts.append(s)
        sigma.append(sig)
    data = tuple(jnp.asarray(np.asarray(x, dtype=float)) for x in (z0, u, meas, dt, b_emf, weight))
    return data, starts, sigma


def fit(runs: Sequence[Run], *, segment: float = 0.5, starts: int = 4, max_steps: int = 200, seed: int = 0,
        g: float = 9.81, substeps: int = 1, initial: np.ndarray | None = None) -> Fit:
    """Fit the plant's combinations and friction to ``runs`` (:class:`~furuta_jax.identify.data.Run`).

    Args:
        runs: one or more runs.
        segment: length of the multiple-shooting segments (s, > 0).
        starts: optimiser starts (>= 1): the regression's estimate (or ``initial``) and ``starts - 1``
            random perturbations of it (seeded by ``seed``).
        max_steps: most Levenberg-Marquardt steps per start.
        g: gravitational acceleration (m/s^2). substeps: RK4 steps per sample period.
        initial: a kappa (9,) to start from instead of the regression's (e.g. a preset's plant).
    """
    if not runs:
        raise ValueError("--data: give at least one run")
    if not (np.isfinite(segment) and segment > 0):
        raise ValueError(f"--segment must be > 0 s; got {segment}")
    if not (isinstance(starts, int) and starts >= 1):
        raise ValueError(f"--starts must be an integer >= 1; got {starts}")
    samples = max(int(round(segment / min(r.dt for r in runs))) , 10)
    data, seg_starts, sigma = _segments(runs, samples)
    ref, scale = initial_kappa(runs)
    if initial is not None:
        ref = np.asarray(initial, dtype=float)
    theta_ref = _theta_of(ref, ref, scale)
    rng = np.random.default_rng(seed)
    theta0s = np.stack([theta_ref] + [theta_ref + rng.normal(0.0, [0.3, 0.3, 0.3, 1.0, 0.3, 1, 1, 1, 1])
                                      for _ in range(starts - 1)])
    runs_of = [_levenberg_marquardt(jnp.asarray(th), jnp.zeros((data[0].shape[0], 4)), ref, scale, data, g=float(g),
                                    substeps=int(substeps), max_steps=int(max_steps)) for th in theta0s]
    costs = np.array([c for _, _, c, _ in runs_of])
    best = int(np.nanargmin(np.where(np.isfinite(costs), costs, np.inf)))
    theta, delta, _, steps = runs_of[best]
    kappa = _kappa_of(theta, jnp.asarray(ref), jnp.asarray(scale))
    return _summarise(runs, kappa, delta, data, seg_starts, sigma, scale, costs, int(steps), samples, g, substeps)


def _summarise(runs, kappa, delta, data, seg_starts, sigma, scale, costs, steps, samples, g, substeps) -> Fit:
    JtJ, _, r2 = (np.asarray(x) for x in _normal_blocks(kappa, delta, data, g=float(g), substeps=int(substeps)))
    p, dp = _prior_grad(kappa)
    kappa = np.asarray(kappa)
    rel = np.concatenate([kappa[:5], scale])  # log units for the combinations, friction per its scale
    P = np.asarray(dp) * rel
    n_data = int(np.prod(data[2].shape))
    dof = max(n_data - 9 - JtJ.shape[0] * 4, 1)
    s2 = float(r2 / dof)
    # the segment states eliminated: the Schur complement of their (block-diagonal) information
    AtB = rel[None, :, None] * JtJ[:, :9, 9:]
    BtB_inv = np.linalg.pinv(JtJ[:, 9:, 9:], hermitian=True)
    marginal = (np.outer(rel, rel) * JtJ[:, :9, :9].sum(0)
                - np.einsum("sij,sjk,slk->il", AtB, BtB_inv, AtB))  # data only
    cov = s2 * np.linalg.pinv(marginal + np.outer(P, P), rcond=1e-14, hermitian=True) * np.outer(rel, rel)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    lam, vec = np.linalg.eigh(marginal / s2)
    separation = []
    for k in range(len(lam)):
        err = float(1.0 / np.sqrt(lam[k])) if lam[k] > 0 else float("inf")
        if err > SEPARATION:
            v = vec[:, k] / np.max(np.abs(vec[:, k]))
            separation.append((err, {KAPPA[i]: round(float(v[i]), 2) for i in np.argsort(-np.abs(v)) if abs(v[i]) >= 0.2}))
    separation.sort(key=lambda x: -x[0])
    d_only = np.linalg.pinv(marginal / s2, rcond=1e-14, hermitian=True)[3, 3]
    names = ("m2", "l1", "l2", "J1", "J2")
    G = np.asarray(jax.jacfwd(lambda k: jnp.stack([fields(k, g)[n] for n in names]))(jnp.asarray(kappa)))
    params_cov = G @ cov @ G.T
    zs = np.asarray(_segment_states(jnp.asarray(kappa), delta, data, g=float(g), substeps=int(substeps)))
    meas = np.asarray(data[2])
    segments, nrms, i = [], [], 0
    for run, s in zip(runs, seg_starts):
        states, err = zs[i:i + len(s)], zs[i:i + len(s)][:, :, (0, 2)] - meas[i:i + len(s)]
        i += len(s)
        segments.append((s, states))
        nrms.append(tuple(_nrms(err[..., j].ravel(), y) for j, y in enumerate((run.phi1, run.phi2))))
    return Fit(kappa={n: float(v) for n, v in zip(KAPPA, kappa)}, se={n: float(v) for n, v in zip(KAPPA, se)},
               params={n: float(v) for n, v in fields(kappa, g).items()},
               params_se={n: float(np.sqrt(max(params_cov[j, j], 0.0))) for j, n in enumerate(names)},
               separation=separation, d_from_data=bool(np.sqrt(max(d_only, 0.0)) <= SEPARATION),
               segments=segments, nrms=nrms, sigma=[tuple(map(float, s)) for s in sigma], costs=[float(c) for c in costs],
               steps=steps, n_residuals=n_data, segment_samples=samples, g=float(g))


def _nrms(err: np.ndarray, y: np.ndarray) -> float:
    """RMS of the error over the RMS of the measured signal about its mean."""
    return float(np.sqrt(np.mean(err**2)) / max(np.std(y), 1e-12))


@functools.partial(jax.jit, static_argnames=("g", "substeps"))
def _free_run(kappa, z0, u, dt, b_emf, *, g, substeps):
    return simulate_segment(kappa, z0, u, dt, b_emf, g, substeps)


def predict(result: Fit, run: Run, *, substeps: int = 1) -> tuple[np.ndarray, tuple[float, float]]:
    """Predict a whole run with the fitted plant: its initial state fitted on the first segment
    (plant fixed), then one open-loop simulation over the record. Returns (states (N, 4), normalised
    RMS error of (phi1, phi2))."""
    kappa = np.array([result.kappa[n] for n in KAPPA])
    scale = np.ones(4)
    first = Run(run.name, run.t[:result.segment_samples], run.u[:result.segment_samples], run.phi1[:result.segment_samples],
                run.phi2[:result.segment_samples], None if run.rates is None else run.rates[:result.segment_samples], run.b_emf)
    data, _, _ = _segments([first], min(result.segment_samples, len(first.t)))
    theta = jnp.asarray(_theta_of(kappa, kappa, scale))
    _, delta, _, _ = _levenberg_marquardt(theta, jnp.zeros((1, 4)), kappa, scale, data, g=result.g, substeps=substeps,
                                          max_steps=50, fixed=True)
    states = np.asarray(_free_run(jnp.asarray(kappa), data[0][0] + delta[0] * _DELTA, jnp.asarray(run.u), run.dt, run.b_emf,
                                  g=result.g, substeps=substeps))
    return states, (_nrms(states[:, 0] - run.phi1, run.phi1), _nrms(states[:, 2] - run.phi2, run.phi2))
