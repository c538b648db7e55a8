"""Reductions of the per-case losses into the tuning objective: mean, CVaR, smooth maximum.

For N per-case losses l_1..l_N (``tuning.objective``: J_i, or the failure penalty):

- ``mean``: (1/N) sum_i l_i (the default);
- ``cvar``: the conditional value at risk over the worst ``alpha`` fraction: with the
  losses sorted in decreasing order l_(1) >= ... >= l_(N) and m = alpha N,
  CVaR_alpha = (1/m) sum_j min(1, max(0, m - j + 1)) l_(j), i.e. the mean of the
  ceil(m) worst cases with the last one weighted by the fractional part (exactly the
  mean of the m worst when m is an integer; alpha = 1 is the mean, alpha <= 1/N the max);
- ``smoothmax``: T (log sum_i exp(l_i / T) - log N) with the temperature T (in loss
  units): between the mean (T -> inf) and the maximum (T -> 0), within T log N of the max.

All three are differentiable almost everywhere (CVaR through the sort, piecewise linear)
and finite for finite losses. ``alpha`` and ``temperature`` are traced (changing them does
not recompile); the kind is a traced code too (:data:`REDUCTIONS` index).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

__all__ = ["REDUCTIONS", "reduce_losses", "mean", "cvar", "smoothmax", "check_reduction"]

REDUCTIONS = ("mean", "cvar", "smoothmax")
"""Names of the reductions, in the order of their codes."""


def mean(loss, alpha=None, temperature=None):
    """(1/N) sum loss; loss (N,)."""
    return jnp.mean(loss)


def cvar(loss, alpha, temperature=None):
    """CVaR over the worst ``alpha`` fraction (0 < alpha <= 1) of loss (N,) (see module docstring)."""
    n = loss.shape[0]
    worst = -jnp.sort(-loss)  # decreasing
    m = jnp.clip(alpha * n, 1.0, n)
    w = jnp.clip(m - jnp.arange(n, dtype=loss.dtype), 0.0, 1.0)
    return jnp.sum(w * worst) / m


def smoothmax(loss, alpha=None, temperature=1.0):
    """T (logsumexp(loss / T) - log N): a smooth maximum of loss (N,) at temperature T > 0 (loss units)."""
    n = loss.shape[0]
    return temperature * (jax.nn.logsumexp(loss / temperature) - math.log(n))


def reduce_losses(loss, code, alpha, temperature):
    """The reduction ``REDUCTIONS[code]`` of loss (N,) (traceable; ``code`` may be a float leaf)."""
    index = jnp.clip(jnp.round(jnp.asarray(code)), 0, len(REDUCTIONS) - 1).astype(jnp.int32)
    return jax.lax.switch(index, [mean, cvar, smoothmax], loss, jnp.asarray(alpha, loss.dtype),
                          jnp.asarray(temperature, loss.dtype))


def check_reduction(objective: str, alpha, temperature) -> None:
    """``ValueError`` naming the setting unless objective is one of :data:`REDUCTIONS`, 0 < alpha <= 1 and
    temperature > 0 (finite)."""
    if objective not in REDUCTIONS:
        raise ValueError(f"objective must be one of {list(REDUCTIONS)}; got {objective!r}")
    for name, v, ok, rng in (("alpha", alpha, lambda x: 0 < x <= 1, "in (0, 1]"),
                             ("temperature", temperature, lambda x: x > 0, "> 0 (loss units)")):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
            raise ValueError(f"{name} must be a finite number {rng}; got {v!r}")
