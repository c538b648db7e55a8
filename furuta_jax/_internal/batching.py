"""Loop carries that are batched under ``vmap`` from the first iteration.

JAX batches a ``while_loop`` / ``scan`` / ``fori_loop`` by tracing its body with the carry's
batched-ness of the initial values, and traces it again whenever an output turns out
batched where the input was not. A carry that starts as a constant (``jnp.zeros(())``, a
flag) and becomes per-trajectory after one step therefore costs a second trace of the body,
and with the time loops nested three deep (chunks, steps, Runge-Kutta stages) that
multiplied into most of the time it took to trace a map or a batch. Starting such a carry
from :func:`filled_like` of a batched value makes every body trace once.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["filled_like"]


def filled_like(x, value, dtype=None):
    """``value`` broadcast to the shape of ``x``, data-dependent on ``x`` (batched where ``x`` is).

    Both branches of the select are ``value``, so the result never depends on the numbers
    in ``x`` (not even NaN) and XLA folds the select away.
    """
    dtype = jnp.result_type(value) if dtype is None else dtype
    return jnp.where(jnp.isnan(x), jnp.asarray(value, dtype), jnp.asarray(value, dtype))
