"""Bookkeeping shared by the time loops (continuous and sampled): the carry, the event and
torque statistics after a step, and the result at the end."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from furuta_jax._internal.batching import filled_like
from furuta_jax.sim.closed_loop import unstack
from furuta_jax.sim.result import SimResult
from furuta_jax.status import DIVERGED, NONFINITE, SINGULAR, STABILIZED, UNSETTLED, StatusCriteria


class _Carry(NamedTuple):
    x: tuple  # the unstacked closed-loop state (see closed_loop.rhs)
    alive: jnp.ndarray
    status: jnp.ndarray
    t_event: jnp.ndarray
    max_abs_u: jnp.ndarray
    variation: jnp.ndarray
    u_prev: jnp.ndarray


def _advance(carry: _Carry, x_new: tuple, u, margin, first, t_end, criteria: StatusCriteria) -> _Carry:
    """The carry after a step to ``x_new`` that applied torque ``u`` (ending at ``t_end``):
    events detected and labelled, the state frozen at an event, the torque statistics updated."""
    z = x_new[:4]
    singular = margin < 1.0
    finite = jnp.isfinite(u)
    for a in x_new:
        finite = finite & jnp.isfinite(a)
    nonfinite = ~finite
    diverged = criteria.diverged(z)
    event_code = jnp.where(singular, SINGULAR, jnp.where(nonfinite, NONFINITE, DIVERGED))
    event = carry.alive & (singular | nonfinite | diverged)
    alive = carry.alive & ~event
    u_ok = jnp.where(jnp.isfinite(u), u, carry.u_prev)
    return _Carry(
        x=tuple(jnp.where(alive, a, b) for a, b in zip(x_new, carry.x)),
        alive=alive,
        status=jnp.where(event, event_code, carry.status),
        t_event=jnp.where(event, t_end, carry.t_event),
        max_abs_u=jnp.where(carry.alive, jnp.maximum(carry.max_abs_u, jnp.abs(u_ok)), carry.max_abs_u),
        variation=jnp.where(carry.alive & ~first, carry.variation + jnp.abs(u_ok - carry.u_prev), carry.variation),
        u_prev=jnp.where(carry.alive, u_ok, carry.u_prev),
    )


def _start(x0) -> _Carry:
    """The carry at t = 0 from the flat initial closed-loop state x0."""
    x = unstack(x0, x0.shape[0])
    zero = filled_like(x[0], 0.0, x0.dtype)  # batched from the start under vmap (see furuta_jax._internal.batching)
    return _Carry(x, filled_like(x[0], True), filled_like(x[0], STABILIZED, jnp.int32),
                  filled_like(x[0], jnp.nan, x0.dtype), zero, zero, zero)


def _finish(carry: _Carry, n_state: int, config, trajectory) -> SimResult:
    """The SimResult of a finished loop (``unsettled`` where no event happened and the final
    state is outside the settle box)."""
    z = jnp.stack(carry.x[:4])
    status = jnp.where(carry.alive & ~config.criteria.settled(z), UNSETTLED, carry.status)
    integrals = carry.x[4 + n_state :]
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
