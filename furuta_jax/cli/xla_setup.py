"""XLA settings that make the simulator's time loops fast on CPU, applied before JAX starts.

XLA:CPU runs every fused kernel of a loop body as a separate task (a "thunk"), at a fixed
cost of about 0.1 us each; one closed-loop step has some 180 of them, so a single
trajectory pays about 20 us per step in that overhead alone. XLA compiles a ``while``
loop whose one iteration touches fewer bytes than a threshold into one native function
instead (its "small while loop" hoisting, 1024 bytes by default). Raising the threshold
puts the whole simulation loop into one function: one trajectory of 20 s (Lawson RK4,
dt = 1e-3) took 20 ms instead of 0.32 s in BENCHMARKS.md, with the same results to rounding.

Importing :mod:`furuta_jax` changes nothing; the ``furuta-jax`` command and the benchmarks
call :func:`enable_fast_loops` before JAX starts. From Python, call it first thing (before
any JAX computation), or set the flags yourself (with them, :data:`LOOP_OPTIONS` and :data:`FLAGS`)::

    XLA_FLAGS="--xla_cpu_prefer_vector_width=512 --xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000,xla_cpu_disable_loop_unrolling=true"

``FURUTA_JAX_FAST_LOOPS=0`` turns it off for the command and the benchmarks. GPUs ignore the
option (it is an XLA:CPU one).

``FURUTA_JAX_FUSION=1`` (for the command's subcommands without gradients; from Python
``enable_fast_loops(fusion=True)``) also turns on XLA:CPU's multi-output fusion: a value used
by several kernels is computed once, in a kernel with several outputs, instead of in each of
them, and the solvers then trace the four Runge-Kutta stages as straight-line code
(:func:`furuta_jax._internal.xla_options.multi_output_fusion`): a large batch's step takes
about 0.6x the CPU time, with the same results to rounding, but each program compiles longer
and small batches run slower, so it pays for large maps and long batches only (BENCHMARKS.md,
scale section). Gradients through such a program run about 4x slower: ``tune`` and
``identify`` never turn it on. From Python, add ``xla_cpu_use_multi_output_fusion=true`` to
the backend options above, in a process that does not differentiate.
"""

from __future__ import annotations

import os

from furuta_jax._internal.xla_options import MULTI_OUTPUT_OPTION

__all__ = ["SMALL_LOOP_OPTION", "SMALL_LOOP_BYTES", "LOOP_OPTIONS", "FLAGS", "MULTI_OUTPUT_OPTION", "enable_fast_loops", "fast_loops_enabled"]

SMALL_LOOP_OPTION = "xla_cpu_small_while_loop_byte_threshold"
"""The XLA:CPU backend option (of ``--xla_backend_extra_options``) that this module sets."""
SMALL_LOOP_BYTES = 1_000_000_000
"""Threshold (bytes per iteration) below which XLA:CPU compiles a loop as one function."""
LOOP_OPTIONS = ("xla_cpu_disable_loop_unrolling=true",)
"""Backend options set with the small-loop one: LLVM does not unroll the fused kernels' loops over the
lanes (smaller code: a step of 8 lanes about 1.3x faster, a gradient's program compiled in about half
the time; ad-hoc, BENCHMARKS.md scale section)."""
FLAGS = ("--xla_cpu_prefer_vector_width=512",)
"""XLA flags set with the small-loop option: 8 float64 lanes per instruction where the CPU has AVX-512
(about 1.2x faster per trajectory-step at N = 1024, ad-hoc; CPUs without it keep their widest vectors)."""


def fast_loops_enabled(flags: str | None = None) -> bool:
    """True if ``flags`` (default: ``$XLA_FLAGS``) already set the small-loop threshold."""
    return SMALL_LOOP_OPTION in (os.environ.get("XLA_FLAGS", "") if flags is None else flags)


def _with_option(flags: str, fusion: bool = False) -> str:
    """``flags`` with the small-loop option, :data:`LOOP_OPTIONS` (and with ``fusion`` the multi-output
    fusion option) added where missing, to an existing --xla_backend_extra_options if any."""
    wanted = [f"{SMALL_LOOP_OPTION}={SMALL_LOOP_BYTES}", *LOOP_OPTIONS] + ([f"{MULTI_OUTPUT_OPTION}=true"] if fusion else [])
    option = ",".join(o for o in wanted if o.split("=")[0] not in flags)
    parts = flags.split() + [f for f in FLAGS if f.split("=")[0] not in flags]
    if not option:
        return " ".join(parts)
    for i, part in enumerate(parts):
        if part.startswith("--xla_backend_extra_options="):
            parts[i] = f"{part},{option}" if part.split("=", 1)[1] else f"{part}{option}"
            return " ".join(parts)
    return " ".join(parts + [f"--xla_backend_extra_options={option}"])


def enable_fast_loops(fusion: bool | None = False) -> bool:
    """Add the small-loop option to ``$XLA_FLAGS`` unless JAX's backend already started; with
    ``fusion``, multi-output fusion too (for large forward-only work: it slows gradients down and
    compiles longer); ``fusion=None``: as ``FURUTA_JAX_FUSION`` says (``1``: on; default off).

    Returns True if the option is in effect for the backends JAX starts from now on (or it
    was already set), False if it is switched off by ``FURUTA_JAX_FAST_LOOPS=0`` or came too
    late (a backend already runs: the setting is then left unchanged).
    """
    if os.environ.get("FURUTA_JAX_FAST_LOOPS", "1") == "0":
        return False
    if fusion is None:
        fusion = os.environ.get("FURUTA_JAX_FUSION", "0") == "1"
    flags = os.environ.get("XLA_FLAGS", "")
    if _with_option(flags, fusion) == flags:
        return True
    try:
        from jax._src import xla_bridge

        if xla_bridge.backends_are_initialized():
            return fast_loops_enabled(flags)
    except (ImportError, AttributeError):  # a JAX without the check: set it anyway
        pass
    os.environ["XLA_FLAGS"] = _with_option(flags, fusion)
    return True
