"""Fixed-step integrators of the closed loop, as objects that own their step-size rule.

A solver is an immutable pytree dataclass with a static step ``dt`` (s). The simulator
calls :meth:`Solver.max_dt` once on concrete inputs (the rule) and :meth:`Solver.step`
inside the time loop. Two are provided:

- :class:`RK4`: classic RK4, the reference (default dt = 5e-5 s, set by the observer's
  stiff pole, -28000 rad/s with the printed gains);
- :class:`LawsonRK4`: RK4 in the integrating factor of the controller's stiff linear part
  (the observer), which is integrated exactly; steps are set by the plant (default 1e-3 s).

The rule of both: RK4 must be stable, with a safety factor, for every eigenvalue of the
closed loop's Jacobian at the upright equilibrium that the solver does not integrate
exactly (:func:`furuta_jax.simulation.closed_loop_jacobian`).
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._batching import filled_like
from furuta_jax._linalg import expm_blocks
from furuta_jax._pytree import check, pytree_dataclass, static_field

__all__ = ["Solver", "RK4", "LawsonRK4", "SOLVERS", "solver_named", "rk4_stable", "DEFAULT_DT", "FAST_DT"]

DEFAULT_DT = 5e-5
"""RK4 reference step (s): halving it moves no NDO-SMC Table 1 metric by 0.1 % (see tests)."""
FAST_DT = 1e-3
"""Lawson RK4 step (s): Table 1 metrics agree with the reference to ~1e-5 relative."""

_RK4_B = (1.0, 2.0, 2.0, 1.0)
_STAGE_TIME = (0, 1, 1, 2)  # index into (t, t + dt/2, t + dt) for each stage


def rk4_stable(rates, dt: float) -> bool:
    """True if RK4 with step dt is stable for every linear rate in ``rates`` (complex, 1/s)."""
    w = np.asarray(rates, dtype=complex) * dt
    amplification = np.abs(1 + w + w**2 / 2 + w**3 / 6 + w**4 / 24)
    return bool(np.all(amplification <= 1.0 + 1e-12))


def _largest_stable_dt(rates, safety: float) -> float:
    """Largest dt with RK4 stable for ``safety * rates`` (bisection on the amplification).

    ``inf`` when no rate is left once rounding-level ones are dropped; raises
    ``RuntimeError`` (an internal error) where the rule cannot give a finite limit > 0."""
    rates = np.asarray(rates, dtype=complex)
    if not np.all(np.isfinite(rates)):
        raise RuntimeError(f"step-size rule: non-finite closed-loop rates {rates}")
    scale = np.max(np.abs(rates), initial=0.0)
    # eigvals is backward stable: a zero rate comes out as rounding, ~n eps ||J|| >= eps * scale,
    # and a rate under 1e3 eps scale cannot bind (its own limit is >1e12 times the largest rate's).
    rates = rates[np.abs(rates) > 1e3 * np.finfo(float).eps * scale]
    if rates.size == 0:
        return np.inf
    # A growing mode (Re > 0) grows in the exact solution too: it only has to be resolved,
    # |rate| dt <= 2.78 (RK4's reach on the imaginary axis), not damped.
    growing = rates[rates.real > 0]
    cap = 2.78 / np.max(np.abs(growing)) / safety if growing.size else np.inf
    decaying = rates[rates.real <= 0] * safety
    if decaying.size == 0:
        return cap
    # Along every ray into Re <= 0, RK4's stable set is one segment from 0 to the boundary,
    # at 2.62 <= |z| <= 2.96 (2.785 on the real axis): [0, 3/max|rate|] brackets the limit,
    # which is >= 0.87 of the bracket, so ~45 halvings reach 1e-13 relative.
    lo, hi = 0.0, 3.0 / np.max(np.abs(decaying))
    if rk4_stable(decaying, hi):
        raise RuntimeError(f"step-size rule: RK4 stable at the bracket {hi:g} s for the rates {decaying / safety}")
    for _ in range(200):
        if hi - lo <= 1e-13 * hi:
            break
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if rk4_stable(decaying, mid) else (lo, mid)
    if not (np.isfinite(lo) and lo > 0 and rk4_stable(decaying, lo)):
        raise RuntimeError(f"step-size rule: no stable step found for the rates {decaying / safety} (got {lo:g} s)")
    return min(lo, cap)


def _stage_inputs(t, dt, d):
    times = (t, t + dt / 2, t + dt)
    ts = jnp.stack([times[i] for i in _STAGE_TIME])
    ds = jnp.stack([jnp.stack(d[i]) for i in _STAGE_TIME])  # (4 stages, 2 channels)
    return ts, ds


# Both integrators run their four stages as the iterations of a small loop whose body
# evaluates the right-hand side once. XLA on CPU has no multi-output fusion: in a
# straight-line step every stage value feeding several state components is recomputed
# inside each component's kernel, and four inlined right-hand sides take several times
# longer to compile; a loop iteration materialises each stage derivative once.
# The running integrals (the components past n_dynamic) are quadratures: the
# right-hand side does not read them, so they are accumulated but left out of the
# stage inputs.
def _stage_loop(rhs, x: tuple, n_dynamic: int, update):
    """Run the 4 stages; ``update(s, k, acc) -> (acc, next stage input)``."""
    zero = filled_like(x[0], 0.0, x[0].dtype)
    init = (x[:n_dynamic], tuple(zero for _ in x), zero, filled_like(x[0], jnp.inf, x[0].dtype))

    def body(s, c):
        y, acc, u0, m = c
        k, u, ms = rhs(s, y)
        acc, y = update(s, k, acc)
        return y, acc, jnp.where(s == 0, u, u0), jnp.minimum(m, ms)

    _, acc, u, margin = jax.lax.fori_loop(0, 4, body, init)
    return acc, u, margin


def _small_matvec(M, v: tuple, blocks=None) -> tuple:
    """M @ v with v unstacked, as unrolled sums; ``blocks``: (start, stop) ranges of the
    diagonal blocks of M outside which M is zero (None: dense)."""
    blocks = blocks or ((0, len(v)),)
    out = []
    for lo, hi in blocks:
        for i in range(lo, hi):
            acc = M[..., i, lo] * v[lo]
            for j in range(lo + 1, hi):
                acc = acc + M[..., i, j] * v[j]
            out.append(acc)
    return tuple(out)


class Solver(abc.ABC):
    """Base class of the fixed-step closed-loop integrators.

    Attributes:
        dt: step (s), static (part of the compiled program).
    """

    name: ClassVar[str]
    safety: ClassVar[float] = 1.0

    @abc.abstractmethod
    def exact_part(self, controller) -> np.ndarray:
        """The part of the closed-loop Jacobian this solver integrates exactly ((4+n) square)."""

    def max_dt(self, controller, jacobian) -> float:
        """The step-size rule: the largest dt (s) for which RK4 is stable, ``safety`` times
        over, on the eigenvalues of ``jacobian`` (the closed loop at the upright
        equilibrium, (4+n, 4+n)) less :meth:`exact_part`."""
        J = np.asarray(jacobian, dtype=float) - self.exact_part(controller)
        return _largest_stable_dt(np.linalg.eigvals(J), self.safety)

    def validate(self) -> "Solver":
        """Raise ``ValueError`` unless dt is finite and > 0."""
        check("dt", self.dt, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (s)")
        return self

    def prepare(self, controller) -> Any:
        """Per-run constants computed once, outside the time loop (None by default)."""
        return None

    @abc.abstractmethod
    def step(self, rhs, controller, x: tuple, t, d, aux):
        """One step from the unstacked closed-loop state ``x`` at time ``t``.

        ``rhs(t_s, d_s, y) -> (ydot, u, margin)``; ``d``: the disturbances (d_c1, d_c2)
        at t, t + dt/2, t + dt; ``aux``: :meth:`prepare`'s result. Returns (x_new,
        the torque of the first stage, the smallest singularity margin of the stages).
        """


@pytree_dataclass
class RK4(Solver):
    """Classic fixed-step RK4 (the reference).

    Attributes:
        dt: step (s), static; default 5e-5 s.
    """

    dt: float = static_field(default=DEFAULT_DT)
    name: ClassVar[str] = "rk4"

    def exact_part(self, controller) -> np.ndarray:
        n = 4 + controller.state_size
        return np.zeros((n, n))

    def step(self, rhs, controller, x: tuple, t, d, aux):
        dt = self.dt
        dtype = x[0].dtype
        nd = 4 + controller.state_size
        ts, ds = _stage_inputs(t, dt, d)
        a = jnp.asarray([dt / 2, dt / 2, dt, 0.0], dtype)  # a[s]: input of stage s + 1 is x + a[s] k_s
        b = jnp.asarray(_RK4_B, dtype)

        def stage(s, y):
            return rhs(ts[s], (ds[s, 0], ds[s, 1]), y)

        def update(s, k, acc):
            acc = tuple(jnp.where(s == 0, kk, aa + b[s] * kk) for aa, kk in zip(acc, k))
            return acc, tuple(xx + a[s] * kk for xx, kk in zip(x[:nd], k[:nd]))

        acc, u, margin = _stage_loop(stage, x, nd, update)
        return tuple(xx + dt / 6 * aa for xx, aa in zip(x, acc)), u, margin


@pytree_dataclass
class LawsonRK4(Solver):
    """RK4 on v = exp(-L t) x (Lawson): the controller's stiff linear part L (the observer)
    is integrated exactly, only the remaining (plant-rate) terms are sampled by the stages.

    With H = exp(L dt/2), F = exp(L dt) acting on the controller state: stage inputs x,
    H x + dt/2 H k1, H x + dt/2 k2, F x + dt H k3 and x_new = F x + dt/6 (F k1 + 2 H k2 +
    2 H k3 + k4). For a controller without state it is classic RK4. Its rule keeps a
    safety factor of 2 on the remaining rates (RK4 stays stable at twice the step).

    Attributes:
        dt: step (s), static; default 1e-3 s.
    """

    dt: float = static_field(default=FAST_DT)
    name: ClassVar[str] = "lawson_rk4"
    safety: ClassVar[float] = 2.0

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

    def step(self, rhs, controller, x: tuple, t, d, aux):
        if aux is None:
            return RK4(self.dt).step(rhs, controller, x, t, d, None)
        dt = self.dt
        n = controller.state_size
        nd = 4 + n
        blocks = controller.linear_blocks
        dtype = x[0].dtype
        half, full = aux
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

        def stage(s, y):
            xdot, u, m = rhs(ts[s], (ds[s, 0], ds[s, 1]), y)
            linear = _small_matvec(L, y[4:nd], blocks)
            return xdot[:4] + tuple(p - q for p, q in zip(xdot[4:nd], linear)) + xdot[nd:], u, m

        def update(s, k, acc):
            qk = apply(Q[s], k)
            acc = tuple(jnp.where(s == 0, q, aa + b[s] * q) for aa, q in zip(acc, qk))
            pk = apply(P[s], k[:nd])
            y = tuple(jnp.where(s == 2, f, h) + a[s] * p for f, h, p in zip(fx, hx, pk))
            return acc, y

        acc, u, margin = _stage_loop(stage, x, nd, update)
        return tuple(f + dt / 6 * aa for f, aa in zip(fx, acc)), u, margin


SOLVERS = {"rk4": RK4, "lawson_rk4": LawsonRK4}
"""Solver classes by name (the CLI's ``--solver``)."""


def solver_named(name: str, dt: float | None = None) -> Solver:
    """A solver by name (``"rk4"`` or ``"lawson_rk4"``) with step ``dt`` (None: its default)."""
    if name not in SOLVERS:
        raise ValueError(f"solver must be one of {list(SOLVERS)}; got {name!r}")
    cls = SOLVERS[name]
    return cls() if dt is None else cls(dt=float(dt))
