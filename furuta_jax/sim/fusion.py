"""The forward-only programs of large batches, compiled with XLA:CPU's multi-output fusion.

With it, XLA:CPU computes a value that several kernels use once, in a kernel with several
outputs, and the solvers' four stages traced as straight-line code fuse into about 100 kernels
a step: a large batch's step takes about 0.6x the CPU time, with the same results to rounding.
Gradients through such a program are about 4x slower and small batches slower too, so only the
programs that never differentiate and run many lanes take it: :func:`furuta_jax.simulate_batch`
called with concrete inputs (outside a ``jit`` or a differentiation) and the maps' batches.
The option is set per program (:func:`furuta_jax._internal.xla_options.fusion_options`).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import jax

from furuta_jax._internal import xla_options
from furuta_jax._internal.pytree import is_concrete

__all__ = ["pays", "straight", "fused_jit"]


def pays(lanes: int, steps: int, *trees, lanes_per_device: int | None = None, platform: str | None = None) -> bool:
    """True where a program of ``lanes`` trajectories x ``steps`` steps (in all its runs; sharded: of
    ``lanes_per_device`` lanes on each device) on ``platform`` runs faster fused, or the whole process
    compiles with fusion (``FURUTA_JAX_FUSION=1``: the straight stages are then the form that fuses,
    at any size), and ``trees`` (its inputs) are concrete: a traced input may be differentiated."""
    if not is_concrete(*trees):
        return False
    return xla_options.multi_output_fusion() or xla_options.fusion_pays(lanes, steps, platform, lanes_per_device)


def straight(config):
    """``config`` with its solver's stages as straight-line code (the form that fuses)."""
    return dataclasses.replace(config, solver=dataclasses.replace(config.solver, stages="straight"))


@lru_cache(maxsize=None)
def fused_jit(fn, static_argnames=()):
    """``jax.jit(fn)`` whose programs compile with multi-output fusion (one per function)."""
    return jax.jit(fn, static_argnames=static_argnames, compiler_options=xla_options.fusion_options())
