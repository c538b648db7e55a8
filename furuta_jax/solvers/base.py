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
exactly (:func:`furuta_jax.sim.simulation.closed_loop_jacobian`).
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.batching import filled_like
from furuta_jax._internal.linalg import expm_blocks
from furuta_jax._internal.pytree import check, pytree_dataclass, static_field
from furuta_jax._internal.remat import STAGE_POLICY

__all__ = ["Solver", "rk4_stable", "DEFAULT_DT", "FAST_DT"]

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


# Both integrators evaluate the right-hand side once per stage, in one of two forms traced
# from the same code (results equal to rounding, tests/test_stage_forms.py), chosen by the
# solver's static ``stages`` field:
# - straight-line code (``"straight"``) for programs XLA:CPU compiles with multi-output fusion
#   (a value used by several kernels computed once, in a kernel with several outputs; the
#   forward programs of large batches, furuta_jax._internal.xla_options.fusion_pays): the step
#   of a large batch takes about 0.6x the CPU time of the loop, with longer compilation
#   (BENCHMARKS.md, scale section);
# - else the iterations of a small loop: without that option XLA:CPU recomputes every stage
#   value inside each state component's kernel in straight-line code (about 3x the
#   arithmetic, and four inlined right-hand sides compile several times slower), while a loop
#   iteration materialises each stage derivative once.
# The running integrals (the components past n_dynamic) are quadratures: the right-hand side
# does not read them, so they are accumulated but left out of the stage inputs.
def _stage_loop(rhs, x: tuple, n_dynamic: int, update, straight: bool = False):
    """Run the 4 stages; ``update(s, k, acc) -> (acc, next stage input)`` (``s``: a Python int in
    the straight-line form, ``straight``, a traced one in the loop). Returns (acc, the first stage's
    u, the least margin, what the last stage's update gave as the next input)."""
    zero = filled_like(x[0], 0.0, x[0].dtype)
    init = (x[:n_dynamic], tuple(zero for _ in x), zero, filled_like(x[0], jnp.inf, x[0].dtype))

    def body(s, c):
        y, acc, u0, m = c
        k, u, ms = rhs(s, y)
        acc, y = update(s, k, acc)
        return y, acc, jnp.where(s == 0, u, u0), jnp.minimum(m, ms)

    # Reverse mode: a stage keeps only its input carry and the few values named by
    # furuta_jax._internal.remat (sin, cos, the law's power) and is re-run inside its own backward
    # pass. Stored, its right-hand side's intermediates are written out one kernel each (without
    # multi-output fusion, XLA:CPU's default) and read back by as many: a 64 x 2 s gradient took 6.6x
    # the forward pass that way, 5.4x re-run (at 20 s: BENCHMARKS.md); keeping the named values saves
    # their recomputation (about 5 % of a gradient). A no-op for the forward pass; both stage forms get it.
    if straight:
        carry = init
        stage = jax.checkpoint(body, static_argnums=(0,), policy=STAGE_POLICY)  # s stays a Python int
        for s in range(4):
            carry = stage(s, carry)
        y, acc, u, margin = carry
    else:
        y, acc, u, margin = jax.lax.fori_loop(0, 4, jax.checkpoint(body, policy=STAGE_POLICY), init)
    return acc, u, margin, y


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
        stages: ``"loop"`` (default) or ``"straight"``: the four stages as a loop or as straight-line
            code, static (the same results to rounding; ``"straight"`` pays only where XLA:CPU
            compiles the program with multi-output fusion, which the simulator sets for the forward
            programs of large batches itself).
    """

    STAGE_FORMS: ClassVar[tuple] = ("loop", "straight")

    name: ClassVar[str]
    safety: ClassVar[float] = 1.0
    accuracy_reach: ClassVar[float | None] = None
    """Largest ``|rate| dt`` the rule accepts on the fastest sampled rate (an accuracy bound; None: none)."""
    sized_by_rule: ClassVar[bool] = False
    """Long batched runs (maps) without a given dt take the step-size rule's step (else the default dt)."""

    def accuracy_warning(self, controller) -> str | None:
        """Why this solver is known to be inaccurate for ``controller`` (continuous-time runs), or None."""
        return None

    @abc.abstractmethod
    def exact_part(self, controller) -> np.ndarray:
        """The part of the closed-loop Jacobian this solver integrates exactly ((4+n) square)."""

    def max_dt(self, controller, jacobian) -> float:
        """The step-size rule: the largest dt (s) for which RK4 is stable, ``safety`` times
        over, on the eigenvalues of ``jacobian`` (the closed loop at the upright
        equilibrium, (4+n+m, 4+n+m) with the rig parts' slot of m states last) less
        :meth:`exact_part` (which leaves the rig slot out: it is never integrated exactly), and
        with an ``accuracy_reach`` at most that reach over the fastest of those rates."""
        J = np.asarray(jacobian, dtype=float)
        exact = self.exact_part(controller)
        m = J.shape[0] - exact.shape[0]
        return self.rule_limit(np.linalg.eigvals(J - np.pad(exact, [(0, m), (0, m)])))

    def rule_limit(self, rates) -> float:
        """The step-size rule on the sampled rates (complex, 1/s; of one plant or of several:
        the limit over several is the limit of their union): :meth:`stability_limit`, and at
        most ``accuracy_reach / max |rate|``."""
        return min(self.stability_limit(rates), self.accuracy_limit(rates))

    def stability_limit(self, rates) -> float:
        """Largest dt (s) with RK4 stable, ``safety`` times over, on ``rates``."""
        return _largest_stable_dt(rates, self.safety)

    def accuracy_limit(self, rates) -> float:
        """``accuracy_reach / max |rate|`` (s), ``inf`` without a reach or a rate."""
        top = np.max(np.abs(np.asarray(rates, dtype=complex)), initial=0.0)
        return self.accuracy_reach / top if self.accuracy_reach and top > 0 else np.inf

    def validate(self) -> "Solver":
        """Raise ``ValueError`` unless dt is finite and > 0 and ``stages`` one of :attr:`STAGE_FORMS`."""
        check("dt", self.dt, lambda v: np.isfinite(v) & (v > 0), "finite and > 0 (s)")
        if self.stages not in self.STAGE_FORMS:
            raise ValueError(f"stages must be one of {list(self.STAGE_FORMS)}; got {self.stages!r}")
        return self

    def prepare(self, controller) -> Any:
        """Per-run constants computed once, outside the time loop (None by default)."""
        return None

    @abc.abstractmethod
    def step(self, rhs, controller, x: tuple, t, d, aux, rig_size: int = 0):
        """One step from the unstacked closed-loop state ``x`` at time ``t``.

        ``rhs(t_s, d_s, y) -> (ydot, u, margin)``; ``d``: the disturbances (d_c1, d_c2)
        at t, t + dt/2, t + dt; ``aux``: :meth:`prepare`'s result; ``rig_size``: the
        length m of the rig parts' slot after the controller's state (integrated like the
        plant). Returns (x_new,
        the torque of the first stage, the smallest singularity margin of the stages).
        """
