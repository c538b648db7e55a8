"""What a Runge-Kutta stage keeps for reverse mode when its checkpoint re-runs it.

The solvers checkpoint each stage (:func:`furuta_jax.solvers.base._stage_loop`): its backward
pass re-runs the stage from its input instead of reading every intermediate back. A few of the
stage's values are costly to recompute and cheap to keep (one lane-wide array each): the sine
and cosine of the pendulum angle (a polynomial kernel each), the log and the power of the
sliding-mode law's |sigma|^gamma. They are named here and kept by :data:`STAGE_POLICY`; the
rest of the stage (plain arithmetic) is recomputed inside the kernels of its backward pass.
A name keeps a value only where the derivative reads that named value: ``kept(jnp.exp(a))``
names a copy while exp's own derivative reads exp's output, which the re-run then computes
again. So the names sit inside the custom derivatives of sin/cos
(:data:`furuta_jax._internal.linalg.sincos`) and of the power
(:func:`furuta_jax.controllers.base.safe_power`), which are written from the named values.
The names do nothing outside a checkpoint: the forward pass is the same program.
"""

from __future__ import annotations

import jax
from jax.ad_checkpoint import checkpoint_name

__all__ = ["KEPT", "kept", "STAGE_POLICY"]

KEPT = "furuta_jax_stage_kept"
"""The name of the values a stage's checkpoint keeps."""

STAGE_POLICY = jax.checkpoint_policies.save_only_these_names(KEPT)
"""``jax.checkpoint`` policy of a stage: keep the values named :data:`KEPT`, recompute the rest."""


def kept(*values):
    """``values`` named :data:`KEPT` (the same values; one value: that value, several: a tuple)."""
    out = tuple(checkpoint_name(v, KEPT) for v in values)
    return out[0] if len(out) == 1 else out
