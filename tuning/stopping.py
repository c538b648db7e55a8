"""The step guard's trust region and the stopping rule of every search (:mod:`tuning.loop`, :mod:`tuning.search`).

Trust region (:func:`trust_update`): a step the guard takes back halves the trust (the
scale of the retried step); an accepted step doubles it back, up to 1. The trust never
falls below :data:`TRUST_MIN`: a step rejected at the floor restarts the run from its best
point with a fresh optimiser state and full trust, so the search cannot freeze at a zero
step (the alternation accept / reject, x1.5 then x0.5, used to shrink it by 0.75 a pair).

Stopping rule (:func:`stop_reason`), checked after each step on the best loss so far:

- ``"stalled"``: no new best in the last ``patience`` steps (0: off);
- ``"converged"``: the best loss fell by less than ``tol`` (relative) over the last
  ``window`` steps (``tol`` 0: off);
- ``"budget"``: the steps, rollouts (simulated trajectories, ``max_rollouts``; 0: none) or
  wall seconds (``max_seconds``; 0: none) are spent.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["TRUST_MIN", "STOP_REASONS", "trust_update", "stop_reason"]

TRUST_MIN = 1.0 / 64.0
"""Least trust (step scale); a rejection there restarts from the best point."""
STOP_REASONS = ("converged", "stalled", "budget")


def trust_update(trust, rejected):
    """(new trust, restart) after a step (scalars or arrays of the same shape, one per start).

    ``restart`` is true where a rejected step was already at :data:`TRUST_MIN`: the caller
    goes back to the best point with a fresh optimiser state and trust 1."""
    trust, rejected = np.asarray(trust, dtype=float), np.asarray(rejected, dtype=bool)
    restart = rejected & (trust <= TRUST_MIN * (1 + 1e-12))
    new = np.where(rejected, np.maximum(0.5 * trust, TRUST_MIN), np.minimum(1.0, 2.0 * trust))
    new = np.where(restart, 1.0, new)
    if new.ndim == 0:
        return float(new), bool(restart)
    return new, restart


def stop_reason(best: Sequence[float], *, steps_done: int, max_steps: int, rollouts: int = 0, seconds: float = 0.0,
                tol: float = 0.0, window: int = 20, patience: int = 0, max_rollouts: int = 0,
                max_seconds: float = 0.0) -> str | None:
    """Why the search stops after ``steps_done`` steps, or ``None`` to go on.

    Args:
        best: the best loss so far after each step (non-increasing; ``None``/inf before a finite one).
        steps_done: steps taken.
        max_steps: steps allowed.
        rollouts: rollouts spent so far.
        seconds: wall seconds spent so far.
        tol: relative improvement over ``window`` steps below which the search has converged (0: off).
        window: steps over which ``tol`` is measured.
        patience: steps without a new best after which the search has stalled (0: off).
        max_rollouts: rollout budget (0: none).
        max_seconds: wall-time budget in seconds (0: none).
    """
    b = np.array([np.inf if v is None else v for v in best], dtype=float)
    if patience and len(b) > patience and np.isfinite(b[-1]) and not b[-1] < b[-1 - patience]:
        return "stalled"
    if tol and len(b) > window and np.isfinite(b[-1 - window]):
        ref = b[-1 - window]
        if (ref - b[-1]) <= tol * abs(ref):
            return "converged"
    if steps_done >= max_steps or (max_rollouts and rollouts >= max_rollouts) or (max_seconds and seconds >= max_seconds):
        return "budget"
    return None
