"""Which XLA compiler options the process runs with, where the shape of a traced program depends on them.

XLA reads ``$XLA_FLAGS`` once, when its first backend starts; the options cannot be set per
compiled program. :mod:`furuta_jax.cli.xla_setup` sets them for the ``furuta-jax`` command; this
module only reads them, so the solvers can trace the form of the step that compiles best.
"""

from __future__ import annotations

import os

__all__ = ["MULTI_OUTPUT_OPTION", "multi_output_fusion"]

MULTI_OUTPUT_OPTION = "xla_cpu_use_multi_output_fusion"
"""The XLA:CPU backend option (of ``--xla_backend_extra_options``) that fuses a value's producer
with all of its users into one kernel with several outputs, instead of recomputing it in each."""


def multi_output_fusion(flags: str | None = None) -> bool:
    """True if ``flags`` (default ``$XLA_FLAGS``) turn on :data:`MULTI_OUTPUT_OPTION`: XLA:CPU then
    computes a value used by several kernels once. (XLA:GPU always fuses with several outputs; the
    solvers keep their loop of stages there, the form measured so far.)"""
    flags = os.environ.get("XLA_FLAGS", "") if flags is None else flags
    return f"{MULTI_OUTPUT_OPTION}=true" in flags
