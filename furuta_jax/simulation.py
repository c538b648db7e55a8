"""Closed-loop simulation: plant + controller (+ observer) + disturbances.

One closed-loop right-hand side (:func:`closed_loop_rhs`) over the flat state
x = [z (4), controller state (n), running integrals (9)] is integrated with fixed-step
RK4 under ``lax.scan``. The integrals are the IAE, ITAE, ISE, ITSE of phi1 and phi2
(reference 0) and the control effort, so metrics need no stored trajectory.

Per-trajectory status (``STATUS_NAMES``):

- ``stabilized``: none of the events below happened and the final state lies in the
  settle box of :class:`StatusCriteria`: pendulum upright (|phi2| <= 0.05 rad) and both
  rates small (<= 0.5 rad/s). The arm angle is not required to return to 0 by default:
  phi1 is cyclic (every phi1 is an equilibrium), and under the paper's disturbance the
  NDO-SMC arm keeps swinging by about 1 rad with a ~21 s period, so a final-|phi1| test
  would flip with the horizon. How well the arm is regulated is what the phi1 indices
  measure; set ``settle_phi1`` to require it;
- ``diverged``: the state left the bounds of :class:`StatusCriteria` (the pendulum
  fell past ``phi2_max``, the arm passed ``phi1_max``, or a rate passed ``rate_max``)
  or it did not settle by the horizon;
- ``singular``: the controller's singularity margin fell below 1 in some RK4 stage
  (coupled SMC: |lam g_p + g_c| < singular_tol);
- ``nonfinite``: the state or the control became NaN or infinite.

At an event the trajectory is frozen at its last good state and ``t_event`` records
the time, so metrics stay finite and cover [0, t_event].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._pytree import cast_floats, check, is_concrete, pytree_dataclass, static_field
from furuta_jax._linalg import matvec, sincos
from furuta_jax.dynamics import _dynamics, dynamics
from furuta_jax.params import FurutaParams

__all__ = [
    "Disturbance", "StatusCriteria", "SimConfig", "SimResult", "Trajectory", "simulate", "simulate_batch", "batch_axes", "rollout", "validate_inputs",
    "closed_loop_rhs", "initial_state", "rk4_stable", "STATUS_NAMES", "STABILIZED", "DIVERGED",
    "SINGULAR", "NONFINITE", "DEFAULT_DT", "N_INTEGRALS",
]

STATUS_NAMES = ("stabilized", "diverged", "singular", "nonfinite")
STABILIZED, DIVERGED, SINGULAR, NONFINITE = range(4)
DEFAULT_DT = 5e-5
"""Default step (s): halving it moves no NDO-SMC Table 1 metric by 0.1 % (see tests)."""
FAST_DT = 1e-3
SOLVERS = ("rk4", "lawson_rk4")
N_INTEGRALS = 9  # IAE, ITAE, ISE, ITSE of phi1 then phi2, then the effort integral of u^2


@pytree_dataclass
class Disturbance:
    """External disturbances added to z2' and z4' (rad/s^2).

    d_c1 = enabled * amplitude[0] sin(omega t + phase[0]) and likewise d_c2; the
    defaults are the paper's d_c1 = sin(0.3 t), d_c2 = 0.5 sin(pi/2 + 0.3 t).
    ``enabled`` is a leaf (0 or 1; any scale works), so switching it does not retrace.
    """

    enabled: Any = 1.0
    amplitude: Any = (1.0, 0.5)
    omega: Any = 0.3
    phase: Any = (0.0, math.pi / 2)

    def __call__(self, t):
        amp = jnp.asarray(self.amplitude)
        d = self.enabled * amp * jnp.sin(self.omega * t + jnp.asarray(self.phase))
        zero = jnp.zeros_like(d[0])
        return jnp.stack([zero, d[0], zero, d[1]])

    def waves(self, t):
        """sin(omega t + phase) of both channels at times t (any shape), shape t.shape + (2,)."""
        t = jnp.asarray(t)
        return jnp.sin(self.omega * t[..., None] + jnp.asarray(self.phase))

    def from_waves(self, waves) -> tuple:
        """(d_c1, d_c2) from :meth:`waves` at one time (the hot loop's form of ``self(t)[[1, 3]]``)."""
        return tuple(self.enabled * self.amplitude[i] * waves[..., i] for i in range(2))


@pytree_dataclass
class StatusCriteria:
    """Bounds (divergence) and settle box (stabilization) of the status labels.

    Attributes:
        phi1_max: |phi1| bound (rad). phi2_max: |phi2| bound (rad; pi/2 = horizontal).
        rate_max: bound on |phi1dot| and |phi2dot| (rad/s).
        settle_phi1, settle_phi2: final |phi1|, |phi2| needed for ``stabilized`` (rad);
            ``settle_phi1`` defaults to ``phi1_max`` (arm anywhere within its bound).
        settle_rate: final |phi1dot|, |phi2dot| needed for ``stabilized`` (rad/s).
    """

    phi1_max: Any = 50.0
    phi2_max: Any = math.pi / 2
    rate_max: Any = 200.0
    settle_phi1: Any = 50.0
    settle_phi2: Any = 0.05
    settle_rate: Any = 0.5


@pytree_dataclass
class SimConfig:
    """Simulation settings.

    Attributes:
        t_final: horizon (s), static. dt: RK4 step (s), static; t_final / dt must be an integer.
        save_every: record the trajectory every this many steps (``None``: no trajectory).
        chunk: steps per inner loop when no trajectory is recorded (unit of checkpointing).
        checkpoint: rematerialise each chunk in reverse mode (bounded memory for gradients).
        solver: ``"rk4"`` (classic RK4, the reference) or ``"lawson_rk4"`` (RK4 in the
            integrating factor of the observer's stiff linear part, which is integrated
            exactly; allows steps set by the plant, ~1e-3 s, with the printed gains).
        early_exit: stop at the end of a chunk once the trajectory (under ``vmap``: every
            trajectory of the batch) has had its event; results are the same, batches whose
            members all diverge early cost less. Forward only: it uses a ``while_loop``,
            which reverse-mode differentiation does not support (ignored with ``save_every``).
        disturbance: external disturbances (:class:`Disturbance`).
        criteria: status criteria (:class:`StatusCriteria`).
    """

    t_final: float = static_field(default=20.0)
    dt: float = static_field(default=DEFAULT_DT)
    save_every: int | None = static_field(default=None)
    chunk: int = static_field(default=2000)
    checkpoint: bool = static_field(default=False)
    solver: str = static_field(default="rk4")
    early_exit: bool = static_field(default=False)
    disturbance: Disturbance = Disturbance()
    criteria: StatusCriteria = StatusCriteria()

    @classmethod
    def fast(cls, **kwargs) -> "SimConfig":
        """Lawson RK4 at dt = 1e-3 s: ~50x fewer steps than the RK4 reference.

        With the default NDO-SMC (printed gains, consistent compensation) Table 1 metrics
        agree with the reference to ~1e-5 relative. Not accurate with
        ``compensation="as_printed"``, whose control feeds the fast observer error back
        through u (use the ``rk4`` reference there).
        """
        return cls(**{"dt": FAST_DT, "solver": "lawson_rk4", **kwargs})

    @property
    def n_steps(self) -> int:
        return int(round(self.t_final / self.dt))

    def validate(self) -> "SimConfig":
        check("t_final", self.t_final, math.isfinite(self.t_final) and self.t_final > 0, "finite and > 0 (s)")
        check("dt", self.dt, math.isfinite(self.dt) and 0 < self.dt <= self.t_final, "in (0, t_final] (s)")
        n = self.t_final / self.dt
        check("dt", self.dt, abs(n - round(n)) < 1e-6 * max(n, 1.0), f"a divisor of t_final = {self.t_final} s")
        if self.save_every is not None:
            check("save_every", self.save_every, int(self.save_every) >= 1, "an integer >= 1 (steps)")
        check("chunk", self.chunk, int(self.chunk) >= 1, "an integer >= 1 (steps)")
        check("solver", self.solver, self.solver in SOLVERS, f"one of {SOLVERS}")
        return self


class Trajectory(NamedTuple):
    """Recorded samples, leading axis time (n_samples,): t (s), z (n, 4), xc (n, state_size), u (N m), sigma."""

    t: jnp.ndarray
    z: jnp.ndarray
    xc: jnp.ndarray
    u: jnp.ndarray
    sigma: jnp.ndarray


class SimResult(NamedTuple):
    """Outcome of one simulation (batched results carry leading batch axes).

    Attributes:
        status: int code into ``STATUS_NAMES``. t_event: time of the event (s), NaN if none.
        metrics: (2, 4) [phi1, phi2] x [IAE, ITAE, ISE, ITSE] up to the horizon or event.
        effort: integral of u^2 (N^2 m^2 s). max_abs_u: max |u| at the steps (N m).
        chattering: total variation of u over the run divided by its duration (N m / s).
        final_z: state at the end (or at the event), (4,).
        trajectory: :class:`Trajectory` when ``save_every`` is set, else ``None``.
    """

    status: jnp.ndarray
    t_event: jnp.ndarray
    metrics: jnp.ndarray
    effort: jnp.ndarray
    max_abs_u: jnp.ndarray
    chattering: jnp.ndarray
    final_z: jnp.ndarray
    trajectory: Trajectory | None


def initial_state(controller, z0) -> jnp.ndarray:
    """Flat closed-loop state at t = 0: [z0, controller.init(z0), zeros(N_INTEGRALS)]."""
    z0 = jnp.asarray(z0)
    return jnp.concatenate([z0, controller.init(z0), jnp.zeros(N_INTEGRALS, z0.dtype)])


# The integrator works on the closed-loop state unstacked: a tuple of scalars, one per
# component. Under vmap each component is a contiguous (N,) array (structure of
# arrays), and no slices or concatenates of a flat (N, 17) state reach XLA, so the
# whole step compiles to a handful of loop fusions instead of dozens of small ones.


def _unstack(v, n: int) -> tuple:
    return tuple(v[i] for i in range(n))


def _stack(parts, dtype) -> jnp.ndarray:
    return jnp.stack(parts) if parts else jnp.zeros((0,), dtype)


def _rhs(controller, params, d: tuple, t, xs: tuple):
    """:func:`closed_loop_rhs` on the unstacked state with the disturbances ``d = (d_c1, d_c2)``
    at t given; returns (xdot tuple, u, margin)."""
    n = controller.state_size
    z = jnp.stack(xs[:4])
    xc = _stack(xs[4 : 4 + n], z.dtype)
    u = controller.control(xc, z, t)
    f = _unstack(_dynamics(params, z, u, *sincos(xs[2])), 4)
    d1, d2 = d
    zdot = (f[0], f[1] + d1, f[2], f[3] + d2)
    xcdot = _unstack(controller.state_rhs(xc, z, u, jnp.stack(zdot)), n)
    a1, a2 = jnp.abs(xs[0]), jnp.abs(xs[2])
    s1, s2 = xs[0] ** 2, xs[2] ** 2
    integrands = (a1, t * a1, s1, t * s1, a2, t * a2, s2, t * s2, u**2)
    return zdot + xcdot + integrands, u, controller.singularity_margin(z)


def closed_loop_rhs(controller, params: FurutaParams, disturbance: Disturbance, t, x):
    """Derivative of the flat closed-loop state; returns (xdot, u, singularity margin).

    The controller and observer see only the measured state z; the plant uses ``params``
    (so parameter variations live in the plant only) plus the external disturbance.
    """
    x = jnp.asarray(x)
    d = disturbance.from_waves(disturbance.waves(t))
    xdot, u, margin = _rhs(controller, params, d, t, _unstack(x, x.shape[0]))
    return jnp.stack(xdot), u, margin


def rk4_stable(rates, dt: float) -> bool:
    """True if RK4 with step dt is stable for every linear rate in ``rates`` (complex, 1/s)."""
    w = np.asarray(rates, dtype=complex) * dt
    amplification = np.abs(1 + w + w**2 / 2 + w**3 / 6 + w**4 / 24)
    return bool(np.all(amplification <= 1.0 + 1e-12))


class _Carry(NamedTuple):
    x: tuple  # the unstacked closed-loop state (see _rhs)
    alive: jnp.ndarray
    status: jnp.ndarray
    t_event: jnp.ndarray
    max_abs_u: jnp.ndarray
    variation: jnp.ndarray
    u_prev: jnp.ndarray


def _axpy(x: tuple, h, k: tuple) -> tuple:
    return tuple(a + h * b for a, b in zip(x, k))


def _stage_times(t, dt):
    """The three distinct RK4 stage times t, t + dt/2, t + dt."""
    return t, t + dt / 2, t + dt


# Both integrators run their four stages as the iterations of a small loop whose body
# evaluates the right-hand side once. XLA on CPU has no multi-output fusion: in a
# straight-line step every stage value feeding several state components is recomputed
# inside each component's kernel, and four inlined right-hand sides take several times
# longer to compile; a loop iteration materialises each stage derivative once.
# The running integrals (the last N_INTEGRALS components) are quadratures: the
# right-hand side does not read them, so they are accumulated but left out of the
# stage inputs.
_RK4_B = (1.0, 2.0, 2.0, 1.0)
_STAGE_TIME = (0, 1, 1, 2)  # index into _stage_times for each stage


def _stage_inputs(t, dt, d):
    ts = jnp.stack([_stage_times(t, dt)[i] for i in _STAGE_TIME])
    ds = jnp.stack([jnp.stack(d[i]) for i in _STAGE_TIME])  # (4 stages, 2 channels)
    return ts, ds


def _stage_loop(rhs, x: tuple, n_dynamic: int, update):
    """Run the 4 stages; ``update(s, k, acc) -> (acc, next stage input)``."""
    zero = jnp.zeros_like(x[0])
    init = (x[:n_dynamic], tuple(zero for _ in x), zero, jnp.full_like(x[0], jnp.inf))

    def body(s, c):
        y, acc, u0, m = c
        k, u, ms = rhs(s, y)
        acc, y = update(s, k, acc)
        return y, acc, jnp.where(s == 0, u, u0), jnp.minimum(m, ms)

    _, acc, u, margin = jax.lax.fori_loop(0, 4, body, init)
    return acc, u, margin


def _rk4_step(controller, params, d, t, x: tuple, dt):
    """Classic RK4; d: the disturbances (d_c1, d_c2) at the three stage times."""
    dtype = x[0].dtype
    nd = 4 + controller.state_size
    ts, ds = _stage_inputs(t, dt, d)
    a = jnp.asarray([dt / 2, dt / 2, dt, 0.0], dtype)  # a[s]: input of stage s + 1 is x + a[s] k_s
    b = jnp.asarray(_RK4_B, dtype)

    def rhs(s, y):
        return _rhs(controller, params, (ds[s, 0], ds[s, 1]), ts[s], y)

    def update(s, k, acc):
        acc = tuple(jnp.where(s == 0, kk, aa + b[s] * kk) for aa, kk in zip(acc, k))
        return acc, _axpy(x[:nd], a[s], k[:nd])

    acc, u, margin = _stage_loop(rhs, x, nd, update)
    return tuple(xx + dt / 6 * aa for xx, aa in zip(x, acc)), u, margin


def _propagators(controller, dt: float):
    """exp(L dt/2) and exp(L dt) of the controller's linear part (Lawson RK4)."""
    L = controller.linear_part()
    half = jax.scipy.linalg.expm(L * (dt / 2))
    return half, half @ half


def _small_matvec(M, v: tuple, blocks=None) -> tuple:
    """M @ v with v unstacked, as unrolled sums in the order of _linalg.dot.

    ``blocks``: (start, stop) ranges of the diagonal blocks of M outside which M is
    zero; those products are skipped (None: M is dense).
    """
    blocks = blocks or ((0, len(v)),)
    out = []
    for lo, hi in blocks:
        for i in range(lo, hi):
            acc = M[..., i, lo] * v[lo]
            for j in range(lo + 1, hi):
                acc = acc + M[..., i, j] * v[j]
            out.append(acc)
    return tuple(out)


def _lawson_step(controller, params, d, t, x: tuple, dt, propagators):
    """RK4 on v = exp(-L t) x (Lawson): the stiff linear observer dynamics are integrated
    exactly, only the remaining (plant-rate) terms are sampled by the RK4 stages.

    With H = exp(L dt/2), F = exp(L dt) acting on the observer part: stage inputs x,
    H x + dt/2 H k1, H x + dt/2 k2, F x + dt H k3 and x_new = F x + dt/6 (F k1 + 2 H k2 +
    2 H k3 + k4).
    """
    n = controller.state_size
    nd = 4 + n
    blocks = getattr(controller, "linear_blocks", None)
    dtype = x[0].dtype
    half, full = propagators
    L = controller.linear_part()
    eye = jnp.eye(n, dtype=dtype)
    P = jnp.stack([half, eye, half, eye])  # applied to k_s in the input of stage s + 1
    Q = jnp.stack([full, half, half, eye])  # applied to k_s in the final combination
    ts, ds = _stage_inputs(t, dt, d)
    a = jnp.asarray([dt / 2, dt / 2, dt, 0.0], dtype)
    b = jnp.asarray(_RK4_B, dtype)

    def apply(M, y):
        return y[:4] + _small_matvec(M, y[4:nd], blocks) + y[nd:]

    hx, fx = apply(half, x[:nd]), apply(full, x)

    def rhs(s, y):
        xdot, u, m = _rhs(controller, params, (ds[s, 0], ds[s, 1]), ts[s], y)
        linear = _small_matvec(L, y[4:nd], blocks)
        return xdot[:4] + tuple(p - q for p, q in zip(xdot[4:nd], linear)) + xdot[nd:], u, m

    def update(s, k, acc):
        qk = apply(Q[s], k)
        acc = tuple(jnp.where(s == 0, q, aa + b[s] * q) for aa, q in zip(acc, qk))
        pk = apply(P[s], k[:nd])
        y = tuple(jnp.where(s == 2, f, h) + a[s] * p for f, h, p in zip(fx, hx, pk))
        return acc, y

    acc, u, margin = _stage_loop(rhs, x, nd, update)
    return tuple(f + dt / 6 * aa for f, aa in zip(fx, acc)), u, margin


def _step(controller, params, config: SimConfig, propagators, carry: _Carry, k, waves) -> _Carry:
    # waves: (3, 2) sinusoids of the disturbance at the stage times (see _stage_times).
    dt = config.dt
    crit = config.criteria
    t = jnp.asarray(k * dt, carry.u_prev.dtype)
    d = tuple(config.disturbance.from_waves(waves[s]) for s in range(3))
    if propagators is None:
        x_new, u, margin = _rk4_step(controller, params, d, t, carry.x, dt)
    else:
        x_new, u, margin = _lawson_step(controller, params, d, t, carry.x, dt, propagators)
    z = x_new[:4]
    singular = margin < 1.0
    finite = jnp.isfinite(u)
    for a in x_new:
        finite = finite & jnp.isfinite(a)
    nonfinite = ~finite
    diverged = (jnp.abs(z[2]) > crit.phi2_max) | (jnp.abs(z[0]) > crit.phi1_max)
    diverged = diverged | (jnp.maximum(jnp.abs(z[1]), jnp.abs(z[3])) > crit.rate_max)
    event_code = jnp.where(singular, SINGULAR, jnp.where(nonfinite, NONFINITE, DIVERGED))
    event = carry.alive & (singular | nonfinite | diverged)
    alive = carry.alive & ~event
    u_ok = jnp.where(jnp.isfinite(u), u, carry.u_prev)
    first = k == 0
    return _Carry(
        x=tuple(jnp.where(alive, a, b) for a, b in zip(x_new, carry.x)),
        alive=alive,
        status=jnp.where(event, event_code, carry.status),
        t_event=jnp.where(event, t + dt, carry.t_event),
        max_abs_u=jnp.where(carry.alive, jnp.maximum(carry.max_abs_u, jnp.abs(u_ok)), carry.max_abs_u),
        variation=jnp.where(carry.alive & ~first, carry.variation + jnp.abs(u_ok - carry.u_prev), carry.variation),
        u_prev=jnp.where(carry.alive, u_ok, carry.u_prev),
    )


def _run(controller, params, z0, config: SimConfig) -> SimResult:
    # The initial state's dtype is the simulation's: float32 runs stay float32 throughout.
    dtype = jnp.result_type(z0)
    controller, params, config = cast_floats((controller, params, config), dtype)
    n_steps = config.n_steps
    n = controller.state_size
    x0 = initial_state(controller, z0)
    x0 = _unstack(x0, x0.shape[0])
    zero = jnp.zeros((), dtype)
    carry = _Carry(x0, jnp.array(True), jnp.array(STABILIZED, jnp.int32), zero + jnp.nan, zero, zero, zero)
    chunk = config.save_every or min(config.chunk, n_steps)
    n_chunks, remainder = divmod(n_steps, chunk)

    lawson = config.solver == "lawson_rk4" and controller.state_size > 0
    propagators = _propagators(controller, config.dt) if lawson else None

    def steps(carry, k0, count):
        # The disturbance depends on t only: its sines for all steps of the chunk are
        # computed up front, outside the loop, so they are not re-evaluated per trajectory.
        t = jnp.asarray((k0 + jnp.arange(count)) * config.dt, dtype)
        waves = config.disturbance.waves(jnp.stack(_stage_times(t, config.dt), axis=-1))  # (count, 3, 2)
        body = lambda i, c: _step(controller, params, config, propagators, c, k0 + i, waves[i])  # noqa: E731
        return jax.lax.fori_loop(0, count, body, carry)

    def sample(carry, k):
        z, xc = jnp.stack(carry.x[:4]), _stack(carry.x[4 : 4 + n], dtype)
        t = jnp.asarray(k * config.dt, dtype)
        return Trajectory(t, z, xc, controller.control(xc, z, t), controller.sliding_variable(z))

    def chunk_body(carry, k0):
        carry = steps(carry, k0, chunk)
        return carry, (sample(carry, k0 + chunk) if config.save_every else None)

    if config.checkpoint:
        chunk_body = jax.checkpoint(chunk_body)
    if config.early_exit and not config.save_every:
        # Under vmap the loop runs while any member is alive; finished members are masked.
        def more(state):
            c, i = state
            return c.alive & (i < n_chunks)

        def advance(state):
            c, i = state
            return steps(c, i * chunk, chunk), i + 1

        carry, _ = jax.lax.while_loop(more, advance, (carry, jnp.asarray(0)))
        samples = None
    else:
        carry, samples = jax.lax.scan(chunk_body, carry, jnp.arange(n_chunks) * chunk)
    if remainder:
        carry = steps(carry, n_chunks * chunk, remainder)

    trajectory = None
    if config.save_every:
        first = sample(_Carry(x0, *carry[1:]), 0)
        trajectory = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), first, samples)

    z = jnp.stack(carry.x[:4])
    crit = config.criteria
    settled = (jnp.abs(z[0]) <= crit.settle_phi1) & (jnp.abs(z[2]) <= crit.settle_phi2)
    settled = settled & (jnp.maximum(jnp.abs(z[1]), jnp.abs(z[3])) <= crit.settle_rate)
    status = jnp.where(carry.alive & ~settled, DIVERGED, carry.status)
    integrals = carry.x[4 + n :]
    duration = jnp.where(carry.alive, config.t_final, carry.t_event)
    return SimResult(
        status=status,
        t_event=carry.t_event,
        metrics=jnp.stack(integrals[:8]).reshape(2, 4),
        effort=integrals[8],
        max_abs_u=carry.max_abs_u,
        chattering=carry.variation / duration,
        final_z=z,
        trajectory=trajectory,
    )


def rollout(controller, params: FurutaParams, z0, config: SimConfig = SimConfig()) -> SimResult:
    """The pure, traceable simulation behind :func:`simulate`: no validation, no jit.

    Use it inside your own ``jit``/``vmap``/``grad``/``shard_map``; call
    ``validate_inputs`` once on concrete values first.
    """
    return _run(controller, params, z0, config)


_run_jit = jax.jit(_run)


def validate_inputs(controller, params: FurutaParams, z0, config: SimConfig) -> None:
    """Raise ``ValueError`` for bad inputs to :func:`simulate` (values only, not tracers)."""
    config.validate()
    params.validate()
    controller.validate()
    check("z0", z0, np.shape(z0)[-1:] == (4,), "of shape (4,): [phi1, phi1dot, phi2, phi2dot]")
    check("z0", z0, np.all(np.isfinite(z0)), "finite")
    if controller.state_size and is_concrete(controller) and config.solver == "rk4":
        L = np.asarray(controller.linear_part())
        rates = np.linalg.eigvals(L) if L.ndim == 2 else np.concatenate([np.linalg.eigvals(m) for m in L.reshape(-1, *L.shape[-2:])])
        if not rk4_stable(rates, config.dt):
            fastest = float(np.max(np.abs(rates)))
            limit = 2.78 / fastest
            raise ValueError(
                f"dt must be below about {limit:.3g} s for RK4 with the observer's stiffest pole "
                f"({fastest:.4g} rad/s); got dt = {config.dt:g} s"
            )


def _run_batch(controller, params, z0, config: SimConfig, enabled, controller_axes):
    def one(c, p, z, e):
        disturbance = dataclasses.replace(config.disturbance, enabled=e)
        return _run(c, p, z, dataclasses.replace(config, disturbance=disturbance))

    return jax.vmap(one, in_axes=(controller_axes, 0, 0, 0))(controller, params, z0, enabled)


_run_batch_jit = jax.jit(_run_batch, static_argnames="controller_axes")


def batch_axes(tree, **batched: int):
    """A vmap ``in_axes`` prefix for a dataclass ``tree``: None except the named fields.

    Example: ``batch_axes(ndo_smc, Omega=0)`` batches only the boundary layer.
    """
    axes = jax.tree_util.tree_map(lambda _: None, tree)
    return dataclasses.replace(axes, **batched)


def simulate_batch(controller, params: FurutaParams, z0, config: SimConfig = SimConfig(), *, disturbance=None,
                   controller_axes=None) -> SimResult:
    """Simulate a batch of N cases in one vmapped, jit-compiled call.

    Args:
        controller: a controller shared by all cases, or batched along axis 0 in the
            fields named by ``controller_axes`` (see :func:`batch_axes`).
        params: plant parameters; each field a scalar or an array of shape (N,).
        z0: initial states, shape (N, 4).
        config: shared settings.
        disturbance: per-case switch of the external disturbance, shape (N,) of 0/1
            (``None``: ``config.disturbance.enabled`` for all).
        controller_axes: ``None`` (shared controller) or an ``in_axes`` prefix for it.

    Returns:
        A ``SimResult`` whose leaves have leading axis N.
    """
    z0 = jnp.asarray(z0, dtype=jnp.result_type(z0, float))
    check("z0", z0, z0.ndim == 2 and z0.shape[-1] == 4, "of shape (N, 4)")
    validate_inputs(controller, params, z0, config)
    n = z0.shape[0]
    params = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a, z0.dtype), (n,)), params)
    enabled = config.disturbance.enabled if disturbance is None else disturbance
    enabled = jnp.broadcast_to(jnp.asarray(enabled, z0.dtype), (n,))
    controller, params, config = cast_floats((controller, params, config), z0.dtype)
    return _run_batch_jit(controller, params, z0, config, enabled, controller_axes=controller_axes)


def simulate(controller, params: FurutaParams, z0, config: SimConfig = SimConfig()) -> SimResult:
    """Simulate the closed loop from z0 and return status and metrics (jit-compiled).

    Args:
        controller: any controller of ``furuta_jax.controllers`` (NdoSmc, CoupledSmc, StateFeedback).
        params: plant parameters (variations go here; the controller keeps its own model).
        z0: initial state [phi1, phi1dot, phi2, phi2dot], shape (4,), rad and rad/s; its dtype
            sets the simulation's (float64 by default).
        config: :class:`SimConfig`.

    Wrap in ``jax.vmap`` to batch over initial conditions, parameters or gains; inputs are
    validated where they are concrete. Compiled once per controller type, static config and shape.
    """
    validate_inputs(controller, params, z0, config)
    z0 = jnp.asarray(z0, dtype=jnp.result_type(z0, float))
    # Strongly typed leaves of the simulation dtype: Python floats or weak-typed arrays
    # would otherwise make new values look like new types and retrace.
    controller, params, config = cast_floats((controller, params, config), z0.dtype)
    return _run_jit(controller, params, z0, config)
