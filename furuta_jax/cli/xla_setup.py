"""XLA settings that make the simulator's time loops fast on CPU, applied before JAX starts.

XLA:CPU runs every fused kernel of a loop body as a separate task (a "thunk"), at a fixed
cost of about 0.1 us each; one closed-loop step has some 180 of them, so a single
trajectory pays about 20 us per step in that overhead alone. XLA compiles a ``while``
loop whose one iteration touches fewer bytes than a threshold into one native function
instead (its "small while loop" hoisting, 1024 bytes by default). Raising the threshold
puts the whole simulation loop into one function: one trajectory of 20 s (Lawson RK4,
dt = 1e-3) took 20 ms instead of 0.32 s in BENCHMARKS.md, with the same results to rounding.

``import furuta_jax`` calls :func:`enable_fast_loops` when JAX's backend has not started yet
(no JAX computation has run in the process), so Python users and the ``furuta-jax`` command get
the same options. Imported after a JAX computation on CPU, the package changes nothing (XLA has
read its flags) and warns once; then set them yourself before the first computation, or import
furuta_jax first::

    XLA_FLAGS="--xla_cpu_prefer_vector_width=512 --xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000,xla_cpu_disable_loop_unrolling=true"

``FURUTA_JAX_FAST_LOOPS=0`` turns it off (for the import, the command and the benchmarks);
options your own ``$XLA_FLAGS`` already name keep your values. GPUs ignore the option (it is an
XLA:CPU one).

Multi-output fusion is set per compiled program, without any flag: the forward-only programs
of large batches (the maps' batches and :func:`furuta_jax.simulate_batch` called outside a ``jit``
or a differentiation, with enough lanes and steps:
:func:`furuta_jax._internal.xla_options.fusion_pays`) compile with it and with the straight-line
stage form; ``FURUTA_JAX_FUSION=0`` turns that off.

``FURUTA_JAX_FUSION=1`` (for the command's subcommands without gradients; from Python
``enable_fast_loops(fusion=True)``) turns multi-output fusion on for every program of the process
instead (forward programs of any size then trace the straight-line stages): XLA:CPU computes a
value used by several kernels once, in a kernel with several outputs, instead of in each of them. A large batch's step then takes about 0.6x the CPU time, with the same
results to rounding, but each program compiles longer, small batches run slower and gradients
about 4x slower (BENCHMARKS.md, scale section): ``tune`` and ``identify`` never turn it on.
"""

from __future__ import annotations

from furuta_jax._internal.xla_options import (  # noqa: F401 - this module's public names, kept where they were
    FLAGS, LOOP_OPTIONS, MULTI_OUTPUT_OPTION, SMALL_LOOP_BYTES, SMALL_LOOP_OPTION, _with_option, enable_fast_loops,
    fast_loops_enabled,
)

__all__ = ["SMALL_LOOP_OPTION", "SMALL_LOOP_BYTES", "LOOP_OPTIONS", "FLAGS", "MULTI_OUTPUT_OPTION", "enable_fast_loops", "fast_loops_enabled"]
