"""The entry point: parse, run a command, turn errors into one line and Ctrl-C into exit 130."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import warnings
from typing import Sequence

from furuta_jax._internal import devices, interrupts, startup

from furuta_jax.cli.checks import option_names
from furuta_jax.cli.commands import COMMANDS
from furuta_jax.cli.options import PROG, _subparser, _with_config
from furuta_jax.cli.parsers import build_parser


# ----------------------------------------------------------------------------- Ctrl-C


def _interrupted_message(command: str | None) -> str:
    interrupts.set_command(command)
    return interrupts.message(signal.SIGINT)


# ----------------------------------------------------------------------------- entry point


def _enable_x64() -> None:
    import jax

    jax.config.update("jax_enable_x64", True)


def _cache_dir() -> str | None:
    """Where the CLI keeps compiled XLA programs: ``$FURUTA_JAX_CACHE_DIR`` (empty: off), else
    ``$XDG_CACHE_HOME/furuta-jax/xla`` or ``~/.cache/furuta-jax/xla``."""
    chosen = os.environ.get("FURUTA_JAX_CACHE_DIR")
    if chosen is not None:
        return chosen or None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "furuta-jax", "xla")


_GRADIENT_COMMANDS = ("tune", "identify")
"""Subcommands that differentiate through simulations: never with multi-output fusion (it slows gradients)."""


def _configure_process(command: str | None = None) -> None:
    """Settings of a ``furuta-jax`` process, made before JAX starts its backend: every CPU core as
    a JAX device (maps shard over them; ``JAX_NUM_CPU_DEVICES`` overrides) and a persistent
    compilation cache, so a second run of the same command skips XLA compilation; simulation
    loops compiled as one function each (:mod:`furuta_jax.cli.xla_setup`, ``FURUTA_JAX_FAST_LOOPS=0``:
    off), with multi-output fusion where ``FURUTA_JAX_FUSION=1`` and ``command`` takes no gradients."""
    from furuta_jax.cli.xla_setup import enable_fast_loops

    enable_fast_loops(fusion=False if command in _GRADIENT_COMMANDS else None)
    import jax

    devices.use_every_core()
    path = _cache_dir()
    if path:
        try:
            os.makedirs(path, exist_ok=True)
        except OSError:
            return  # no cache rather than a failure
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.05)  # the step checks' small programs too


@contextlib.contextmanager
def _warnings_as_lines():
    """Show the package's warnings (e.g. :class:`furuta_jax.sim.simulation.AccuracyWarning`) as one
    ``warning: ...`` line on stderr each, once per message, never as a traceback-like block."""
    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        if text not in seen:
            seen.add(text)
            print(f"warning: {text}", file=sys.stderr, flush=True)

    with warnings.catch_warnings():
        warnings.simplefilter("always", UserWarning)
        warnings.showwarning = show
        yield


def _run(argv: list[str]) -> int:
    _enable_x64()  # before any computation: float64 is the CLI's default precision
    parser = build_parser()
    command = argv[0] if argv and argv[0] in COMMANDS else None
    interrupts.set_command(command)
    try:
        full, settings, _path = _with_config(parser, argv)
        args, extras = parser.parse_known_args(full)
        if extras:  # reported by the sub-command's parser: "furuta-jax map: error: ..."
            _subparser(parser, args.command).error(f"unrecognized arguments: {' '.join(extras)}")
    except SystemExit as e:  # --help / --version (0) or a usage error (2, message already printed)
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    args.settings = settings
    args.argv = list(argv[1:])

    sub = _subparser(parser, args.command)
    try:
        from furuta_jax.output.io import stamped

        with stamped(), _warnings_as_lines():  # JSON objects carry schema_version and the package version
            COMMANDS[args.command](args)
    except ValueError as e:
        text = " ".join(option_names(str(e), args.command).split())
        sys.stdout.flush()
        print(f"{sub.prog}: error: {text}", file=sys.stderr, flush=True)
        return 2
    except OSError as e:
        print(f"{sub.prog}: error: {e.filename or '--out'}: {e.strerror or e}", file=sys.stderr, flush=True)
        return 1
    except RecursionError:
        print(f"{sub.prog}: error: input nested too deeply", file=sys.stderr, flush=True)
        return 2
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``furuta-jax`` with ``argv`` (default ``sys.argv[1:]``) and return the exit status.

    0: success; 1: an output could not be written; 2: bad input (one line on stderr);
    130: interrupted (Ctrl-C; 143: SIGTERM). Called without ``argv`` (the installed command), a
    signal ends the process at once (:mod:`furuta_jax._internal.interrupts`: temporary files
    removed, no teardown of XLA's threads), and so does the end of the command
    (:func:`furuta_jax._internal.startup.end_command`); called with ``argv``, a
    ``KeyboardInterrupt`` returns 130.
    """
    process = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    if process:
        interrupts.install()  # already done by importing furuta_jax in the command; here for other launchers
        startup.settle_gc()  # the imports are done (furuta_jax._internal.startup)
        _configure_process(argv[0] if argv else None)
    try:
        status = _run(argv)
    except KeyboardInterrupt:
        message = _interrupted_message(argv[0] if argv and argv[0] in COMMANDS else None)
        if process:
            interrupts.terminate(signal.SIGINT)
        print(message, file=sys.stderr, flush=True)
        return 130
    return startup.end_command(status) if process else status
