"""The entry point: parse, run a command, turn errors into one line and Ctrl-C into exit 130."""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from typing import Sequence

from furuta_jax.cli.checks import option_names
from furuta_jax.cli.commands import COMMANDS
from furuta_jax.cli.options import PROG, _subparser, _with_config
from furuta_jax.cli.parsers import build_parser


# ----------------------------------------------------------------------------- Ctrl-C


class _Interrupts:
    """SIGINT bookkeeping of a CLI process: remembers a Ctrl-C and, if the main thread does not
    react within ``grace`` seconds (e.g. inside an XLA compilation), ends the process with 130."""

    def __init__(self):
        self.seen = False
        self.command = None

    def install(self, grace: float = 3.0) -> None:
        """Install the SIGINT handler and the watchdog (main thread of a CLI process only)."""
        import signal
        import socket
        import threading
        import time

        def handler(signum, frame):
            self.seen = True
            raise KeyboardInterrupt

        previous_hook = sys.unraisablehook

        def unraisable(info):
            # A Ctrl-C that lands in a callback whose exceptions Python ignores (e.g. JAX's gc
            # callback) would be printed as "Exception ignored" and lost: end the process instead.
            if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt):
                _hard_exit(130, _interrupted_message(self.command))
            previous_hook(info)

        try:
            signal.signal(signal.SIGINT, handler)
            sys.unraisablehook = unraisable
            r, w = socket.socketpair()
            w.setblocking(False)
            signal.set_wakeup_fd(w.fileno(), warn_on_full_buffer=False)
        except (ValueError, OSError):  # not the main thread, or no sockets: keep the default behaviour
            return
        self._sockets = (r, w)

        def watch():
            while True:
                data = r.recv(64)
                if not data:
                    return
                if signal.SIGINT in data:
                    self.seen = True
                    time.sleep(grace)
                    _hard_exit(130, _interrupted_message(self.command))

        threading.Thread(target=watch, name="furuta-jax-sigint", daemon=True).start()


def _interrupted_message(command: str | None) -> str:
    where = f"{PROG} {command}" if command else PROG
    return f"{where}: interrupted (files already written are complete)"


def _hard_exit(code: int, message: str | None = None) -> None:
    """Flush, print ``message`` and end the process now (no interpreter or XLA teardown)."""
    try:
        if message:
            sys.stderr.write(message + "\n")
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)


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


def _configure_process() -> None:
    """Settings of a ``furuta-jax`` process, made before JAX starts its backend: every CPU core as
    a JAX device (maps shard over them; ``JAX_NUM_CPU_DEVICES`` overrides) and a persistent
    compilation cache, so a second run of the same command skips XLA compilation; simulation
    loops compiled as one function each (:mod:`furuta_jax.cli.xla_setup`, ``FURUTA_JAX_FAST_LOOPS=0``: off)."""
    from furuta_jax.cli.xla_setup import enable_fast_loops

    enable_fast_loops()
    import jax

    if "JAX_NUM_CPU_DEVICES" not in os.environ and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        try:
            jax.config.update("jax_num_cpu_devices", len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))
        except RuntimeError:  # the backend already started (an embedding process): keep its devices
            pass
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


def _run(argv: list[str], interrupts: _Interrupts) -> int:
    _enable_x64()  # before any computation: float64 is the CLI's default precision
    parser = build_parser()
    command = argv[0] if argv and argv[0] in COMMANDS else None
    interrupts.command = command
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
        if interrupts.seen:
            raise KeyboardInterrupt from e
        text = " ".join(option_names(str(e), args.command).split())
        sys.stdout.flush()
        print(f"{sub.prog}: error: {text}", file=sys.stderr, flush=True)
        return 2
    except OSError as e:
        if interrupts.seen:
            raise KeyboardInterrupt from e
        print(f"{sub.prog}: error: {e.filename or '--out'}: {e.strerror or e}", file=sys.stderr, flush=True)
        return 1
    except RecursionError:
        print(f"{sub.prog}: error: input nested too deeply", file=sys.stderr, flush=True)
        return 2
    except Exception as e:  # a Ctrl-C that a library turned into another exception is still an interrupt
        if interrupts.seen:
            raise KeyboardInterrupt from e
        raise
    if interrupts.seen:  # a Ctrl-C that some library swallowed (e.g. inside a gc callback) still ends with 130
        raise KeyboardInterrupt
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``furuta-jax`` with ``argv`` (default ``sys.argv[1:]``) and return the exit status.

    0: success; 1: an output could not be written; 2: bad input (one line on stderr);
    130: interrupted (Ctrl-C). Called without ``argv`` (the installed command), an interrupt
    ends the process at once with status 130, skipping the teardown of XLA's threads.
    """
    process = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    interrupts = _Interrupts()
    if process:
        interrupts.install()
        _configure_process()
    try:
        return _run(argv, interrupts)
    except KeyboardInterrupt:
        message = _interrupted_message(interrupts.command)
        if process:
            _hard_exit(130, message)
        print(message, file=sys.stderr, flush=True)
        return 130
