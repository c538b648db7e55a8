"""The XLA:CPU options the simulator's programs compile with: per process, and per compiled program.

Per process (:func:`enable_fast_loops`, called by ``import furuta_jax`` when JAX's backend has not
started yet): XLA reads ``$XLA_FLAGS`` once, when its first backend starts. The options set there
compile each simulation loop as one native function (:mod:`furuta_jax.cli.xla_setup` says why
and how much it gives).

Per program (:func:`fusion_options`): XLA:CPU's multi-output fusion (a value used by several
kernels computed once, in a kernel with several outputs) makes a large batch's forward step about
0.6x the CPU time but a gradient about 4x slower, so it is set only for the programs that pay
(:func:`fusion_pays`): a large batch, never differentiated. ``jax.jit(compiler_options=...)``
cannot set it (it is an entry of DebugOptions' ``xla_backend_extra_options`` map, which JAX's
option overrides refuse); :func:`fusion_options` gives a key that a small hook on JAX's
``compiler.get_compile_options`` turns into that map entry for the one program. Where the hook
cannot be installed (another JAX's internals), :func:`fusion_options` is None and every program
compiles without fusion: slower at large N, the same results.
"""

from __future__ import annotations

import os
import sys

__all__ = ["MULTI_OUTPUT_OPTION", "SMALL_LOOP_OPTION", "SMALL_LOOP_BYTES", "LOOP_OPTIONS", "FLAGS", "FUSION_MIN_LANES",
           "FUSION_MIN_WORK", "QUICK_COMPILE_MAX_WORK",
           "multi_output_fusion", "fast_loops_enabled", "enable_fast_loops", "enable_on_import", "fusion_options", "fusion_pays",
           "quick_compile_pays", "quick_compile_options", "probe_emitter_option", "join_probe"]

MULTI_OUTPUT_OPTION = "xla_cpu_use_multi_output_fusion"
"""The XLA:CPU backend option (of ``--xla_backend_extra_options``) that fuses a value's producer
with all of its users into one kernel with several outputs, instead of recomputing it in each."""
SMALL_LOOP_OPTION = "xla_cpu_small_while_loop_byte_threshold"
"""The XLA:CPU backend option (of ``--xla_backend_extra_options``) that :func:`enable_fast_loops` sets."""
SMALL_LOOP_BYTES = 1_000_000_000
"""Threshold (bytes per iteration) below which XLA:CPU compiles a loop as one function."""
LOOP_OPTIONS = ("xla_cpu_disable_loop_unrolling=true",)
"""Backend options set with the small-loop one: LLVM does not unroll the fused kernels' loops over the
lanes (smaller code: a step of 8 lanes about 1.3x faster, a gradient's program compiled in about half
the time; ad-hoc, BENCHMARKS.md scale section)."""
FLAGS = ("--xla_cpu_prefer_vector_width=512",)
"""XLA flags set with the small-loop option: 8 float64 lanes per instruction where the CPU has AVX-512
(about 1.2x faster per trajectory-step at N = 1024, ad-hoc; CPUs without it keep their widest vectors)."""
FUSION_MIN_LANES = 64
"""Fewest lanes (trajectories per device) of a program compiled with multi-output fusion: at N = 8 the
fused step was slower (127 against 93 ns CPU per trajectory-step), at N = 64 twice as fast (51 against
103; BENCHMARKS.md, scale section)."""
FUSION_MIN_WORK = 20_000_000
"""Fewest trajectory-steps (lanes x steps, every run of the program together) that repay a fused
program's longer compilation: about 0.8 s more on one loaded core against some 40 ns saved per
trajectory-step, so even at 2e7 (1024 trajectories of 20 s at dt = 1e-3 s); the default map (128 x 128
points of 1000 steps, 1.6e7) ran 0.6 s slower fused from an empty cache, 256 x 256 1.3 s faster."""
QUICK_COMPILE_MAX_WORK = 2_000_000
"""Most trajectory-steps (lanes x steps, every run of the program together) of a forward-only program
compiled in the form that compiles fastest (:func:`quick_compile_pays`, :func:`quick_compile_options`):
the loop stages in one time loop, multi-output fusion, XLA:CPU's classic kernel emitter. A 32 x 32
map's program (1.0e6) compiled in about two thirds of the plain loop form's CPU time (1.0 s against
1.5 s, minimum of 9 in one process) and ran about 50-100 ns per trajectory-step slower on two
devices, so it pays below some 4e6 trajectory-steps (BENCHMARKS.md, start-up section)."""
QUICK_EMITTER_OPTION = "xla_cpu_use_fusion_emitters"
"""XLA:CPU's debug option for its MLIR fusion emitters; off in the quick form, whose kernels with
several outputs the classic emitter compiles faster and runs about twice as fast (same results)."""
_BACKEND_OPTIONS_KEY = "furuta_jax_backend_extra_options"
"""The ``compiler_options`` key the hook turns into ``xla_backend_extra_options`` entries (``k=v,k=v``)."""


def multi_output_fusion(flags: str | None = None) -> bool:
    """True if ``flags`` (default ``$XLA_FLAGS``) turn on :data:`MULTI_OUTPUT_OPTION` for the whole process."""
    flags = os.environ.get("XLA_FLAGS", "") if flags is None else flags
    return f"{MULTI_OUTPUT_OPTION}=true" in flags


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
    ``fusion``, multi-output fusion too, for every program of the process (for large forward-only
    work: it slows gradients down and compiles longer); ``fusion=None``: as ``FURUTA_JAX_FUSION``
    says (``1``: on; default off). An option the flags already name keeps the flags' value.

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
    if "jax" in sys.modules:  # else no backend can run yet (and importing JAX here would only cost time)
        try:
            from jax._src import xla_bridge

            if xla_bridge.backends_are_initialized():
                return fast_loops_enabled(flags)
        except (ImportError, AttributeError):  # a JAX without the check: set it anyway
            pass
    os.environ["XLA_FLAGS"] = _with_option(flags, fusion)
    return True


def enable_on_import() -> bool:
    """:func:`enable_fast_loops` for ``import furuta_jax``; imported after a JAX computation on CPU
    (too late for the options), one warning saying how to get them."""
    if enable_fast_loops() or os.environ.get("FURUTA_JAX_FAST_LOOPS", "1") == "0":
        return fast_loops_enabled()
    import warnings

    import jax

    if jax.default_backend() == "cpu":
        warnings.warn("furuta_jax was imported after a JAX computation: its simulation loops run without "
                      "XLA:CPU's small-loop options (several times slower for few trajectories). Import "
                      "furuta_jax before any JAX computation, or see furuta_jax.cli.xla_setup for the flags "
                      "(FURUTA_JAX_FAST_LOOPS=0 silences this).", stacklevel=3)
    return False


def _field(number: int, payload: bytes) -> bytes:
    """A length-delimited protobuf field (wire type 2)."""
    def varint(v: int) -> bytes:
        out = bytearray()
        while True:
            out.append((v & 0x7F) | (0x80 if v > 0x7F else 0))
            v >>= 7
            if not v:
                return bytes(out)

    return varint(number << 3 | 2) + varint(len(payload)) + payload


def _backend_options_blob(entries: str) -> bytes:
    """CompileOptionsProto bytes that, appended to a serialised one, add ``entries`` (``k=v,...``) to
    executable_build_options (3) . debug_options (3) . xla_backend_extra_options (500, a map: key 1, value 2)."""
    items = b"".join(_field(500, _field(1, k.encode()) + _field(2, v.encode()))
                     for k, v in (e.split("=", 1) for e in entries.split(",")))
    return _field(3, _field(3, items))


_HOOK: list = []  # [True] once installed, [False] where it cannot be


def _install_hook() -> bool:
    """Wrap JAX's ``compiler.get_compile_options`` so that :data:`_BACKEND_OPTIONS_KEY` adds backend
    options to the one program compiled with it; True if the hook is in place (checked once)."""
    if _HOOK:
        return _HOOK[0]
    try:
        import inspect

        from jax._src import compiler
        from jax._src.lib import xla_client as xc

        original = compiler.get_compile_options
        assert "env_options_overrides" in inspect.signature(original).parameters
        entry = _field(500, _field(1, MULTI_OUTPUT_OPTION.encode()) + _field(2, b"true"))
        merged = xc.CompileOptions.ParseFromString(xc.CompileOptions().SerializeAsString()
                                                   + _backend_options_blob(f"{MULTI_OUTPUT_OPTION}=true"))
        assert entry in merged.SerializeAsString()  # the field numbers above are DebugOptions' own
    except Exception:  # noqa: BLE001 - another JAX: no per-program options, programs compile without them
        _HOOK.append(False)
        return False

    def get_compile_options(*args, env_options_overrides=None, **kwargs):
        extra = None
        if env_options_overrides and _BACKEND_OPTIONS_KEY in dict(env_options_overrides):
            env_options_overrides = dict(env_options_overrides)
            extra = env_options_overrides.pop(_BACKEND_OPTIONS_KEY)
        options = original(*args, env_options_overrides=env_options_overrides or None, **kwargs)
        if extra:
            # Appended fields merge into the embedded messages and add map entries (protobuf's rule).
            options = xc.CompileOptions.ParseFromString(options.SerializeAsString() + _backend_options_blob(extra))
        return options

    compiler.get_compile_options = get_compile_options
    _HOOK.append(True)
    return True


def fusion_options() -> dict | None:
    """``compiler_options`` for a top-level ``jax.jit`` whose program compiles with multi-output
    fusion (XLA:CPU), or None where that cannot be set per program (then compile without)."""
    return {_BACKEND_OPTIONS_KEY: f"{MULTI_OUTPUT_OPTION}=true"} if _install_hook() else None


_EMITTER: list = []  # [whether this XLA knows QUICK_EMITTER_OPTION], once asked
_PROBE: list = []  # the thread of probe_emitter_option, while it runs


def _probe() -> None:
    import jax
    import numpy as np

    try:
        jax.jit(lambda x: x + 1.0, compiler_options={QUICK_EMITTER_OPTION: False}).lower(np.float32(0.0)).compile()
        _EMITTER.append(True)
    except Exception:  # noqa: BLE001 - "No such compile option": the quick form keeps XLA's emitters
        _EMITTER.append(False)


def probe_emitter_option() -> None:
    """Start finding out, in a thread, whether this XLA accepts :data:`QUICK_EMITTER_OPTION` (newer
    XLAs removed it and refuse a program that names it): XLA compiles a one-operation program with
    the option (about 0.05 s) with Python's lock released, so the caller goes on meanwhile."""
    if not _EMITTER and not _PROBE:
        import threading

        thread = threading.Thread(target=_probe, name="furuta-jax-option-probe", daemon=True)
        _PROBE.append(thread)
        thread.start()


def join_probe() -> None:
    """Wait for :func:`probe_emitter_option`'s thread, if one was started (before the interpreter
    leaves: its teardown would race the compiler)."""
    for thread in _PROBE:
        thread.join()


def _emitter_option_known() -> bool:
    """Whether this XLA accepts :data:`QUICK_EMITTER_OPTION` (:func:`probe_emitter_option`'s answer,
    waited for; found here if no probe was started), once per process."""
    join_probe()
    if not _EMITTER:
        _probe()
    return _EMITTER[0]


def quick_compile_options() -> dict | None:
    """``compiler_options`` for a top-level ``jax.jit`` compiled in the quick form (multi-output
    fusion, the classic kernel emitter where this XLA has the option; :data:`QUICK_COMPILE_MAX_WORK`),
    or None where fusion cannot be set per program."""
    fused = fusion_options()
    if fused is None:
        return None
    return {**fused, QUICK_EMITTER_OPTION: False} if _emitter_option_known() else fused


def _fusion_per_program(platform: str | None) -> bool:
    """Whether a program on ``platform`` (default: JAX's default backend) can be compiled with fusion
    set per program: XLA:CPU, ``FURUTA_JAX_FUSION`` not ``0``, and the options hook installed."""
    if os.environ.get("FURUTA_JAX_FUSION", "") == "0":
        return False
    if platform is None:
        import jax

        platform = jax.default_backend()
    return platform == "cpu" and fusion_options() is not None


def fusion_pays(lanes: int, steps: int, platform: str | None = None, lanes_per_device: int | None = None) -> bool:
    """True where a forward-only program of ``lanes`` trajectories of ``steps`` steps runs faster fused
    (XLA:CPU, at least :data:`FUSION_MIN_LANES` lanes on each device, ``lanes_per_device`` (default
    ``lanes``), and :data:`FUSION_MIN_WORK` trajectory-steps in all, ``FURUTA_JAX_FUSION`` not ``0``)
    and fusion can be set per program. ``platform``: the devices' platform (default: JAX's default backend)."""
    per_device = lanes if lanes_per_device is None else lanes_per_device
    return per_device >= FUSION_MIN_LANES and lanes * steps >= FUSION_MIN_WORK and _fusion_per_program(platform)


def quick_compile_pays(lanes: int, steps: int, platform: str | None = None) -> bool:
    """True where a forward-only program of ``lanes`` trajectories of ``steps`` steps (in all its runs)
    is so small that its compilation is most of its cost (:data:`QUICK_COMPILE_MAX_WORK`
    trajectory-steps at most), on XLA:CPU with per-program fusion available and ``FURUTA_JAX_FUSION``
    not ``0``: it then compiles in the form that compiles fastest (the maps' small programs,
    :func:`furuta_jax.maps.compute.program_form`, :func:`quick_compile_options`), not the one that
    runs fastest."""
    return lanes * steps <= QUICK_COMPILE_MAX_WORK and _fusion_per_program(platform)
