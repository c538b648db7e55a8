"""Ctrl-C and ``kill`` of a ``furuta-jax`` process: one line, status 130 (SIGINT) or 143 (SIGTERM), whole files only.

The handlers are installed by the first statement of ``furuta_jax/__init__.py`` when the process is
the ``furuta-jax`` command (or ``python -m furuta_jax.cli``), before JAX or anything else is
imported, so an interrupt during start-up, an XLA compilation, a run or the writing of results ends
the same way. A handler never raises: a ``KeyboardInterrupt`` raised inside JAX's callbacks is
swallowed there ("Exception ignored in ...") or turned into a C++ exception (SIGABRT). Instead it
removes the temporary files and folders of the writes in progress (:func:`tracking`), prints one
line on stderr and ends the process at once (``os._exit``: no interpreter or XLA teardown). Files
already renamed into place are complete (see :mod:`furuta_jax._internal.atomic`).

Python runs a signal handler in the main thread between bytecodes; while the main thread is in
native code (an XLA compilation, say) a watcher thread, woken by the signal's wakeup byte, ends the
process instead after ``GRACE`` seconds. Only the standard library is imported here.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from typing import Iterator

__all__ = ["GRACE", "EXIT_STATUS", "install", "install_for_command", "is_command", "set_command", "message",
           "tracking", "untrack", "guarded", "tracked", "child", "terminate"]

PROG = "furuta-jax"
GRACE = 0.25
"""Seconds the watcher thread leaves the main thread to handle a signal before it ends the process itself."""
EXIT_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Exit status per signal (128 + the signal number, as a shell reports a process killed by it)."""
_WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}

# One re-entrant lock guards the pending paths and the exit: a temporary file is created and renamed
# while it is held, and the exiting thread keeps it until the process is gone, so no file can appear
# after the clean-up. Re-entrant because the main thread's handler may run while that thread holds it.
_LOCK = threading.RLock()
_PENDING: dict[str, bool] = {}  # path -> is a folder
_STATE = {"installed": False, "command": None, "exiting": False}


def is_command(argv: list[str] | None = None) -> bool:
    """Whether this process is the ``furuta-jax`` command: ``sys.orig_argv`` (default) names the
    installed script or runs ``-m furuta_jax.cli``."""
    argv = list(getattr(sys, "orig_argv", []) if argv is None else argv)
    i = 1
    while i < len(argv):
        a = argv[i]
        if a == "-m":
            return i + 1 < len(argv) and argv[i + 1] in ("furuta_jax.cli", "furuta_jax.cli.__main__")
        if a.startswith("-m"):
            return a[2:] in ("furuta_jax.cli", "furuta_jax.cli.__main__")
        if a in ("-c", "-") or a.startswith("-c"):
            return False
        if a in ("-X", "-W"):  # options with a separate value
            i += 2
            continue
        if not a.startswith("-"):
            name = os.path.basename(a).lower()
            return name.removesuffix(".exe").removesuffix("-script.py") == PROG
        i += 1
    return False


def set_command(name: str | None) -> None:
    """The sub-command named in the interrupt line (``furuta-jax map: interrupted ...``)."""
    _STATE["command"] = name


def message(signum: int) -> str:
    """The line printed for ``signum``."""
    where = f"{PROG} {_STATE['command']}" if _STATE["command"] else PROG
    return f"{where}: {_WORDS.get(signum, 'stopped')} (files already written are complete)"


@contextlib.contextmanager
def tracking(path: str | os.PathLike, *, folder: bool = False) -> Iterator[None]:
    """Hold the exit lock and mark ``path`` as a temporary file (or ``folder``) to remove on a signal.

    Create the path inside the block: a signal then ends the process either before it exists or
    with it removed. Call :func:`untrack` once it has been renamed or removed."""
    with _LOCK:
        _PENDING[os.path.abspath(path)] = folder
        yield


def untrack(path: str | os.PathLike) -> None:
    """Stop tracking ``path`` (it was renamed or removed)."""
    with _LOCK:
        _PENDING.pop(os.path.abspath(path), None)


@contextlib.contextmanager
def guarded() -> Iterator[None]:
    """Hold the exit lock: a signal in another thread ends the process before or after the block."""
    with _LOCK:
        yield


def tracked() -> dict[str, bool]:
    """The temporary paths this process is writing (path -> is a folder)."""
    with _LOCK:
        return dict(_PENDING)


def child(pid: int | None) -> None:
    """Register a child process (e.g. ffmpeg writing a temporary file) to be killed on a signal before the
    temporary files are removed; ``None`` clears it."""
    with _LOCK:
        _STATE["child"] = pid


def _remove_pending() -> None:
    import shutil

    for path, folder in list(_PENDING.items()):
        try:
            if folder and not os.path.islink(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                os.unlink(path)
        except OSError:
            pass


def terminate(signum: int) -> None:
    """Remove the pending temporary paths, print :func:`message` and end the process with
    :data:`EXIT_STATUS` (never returns, except to a nested call in the thread already exiting)."""
    with _LOCK:  # held until os._exit: no temporary file is created or renamed after this point
        if _STATE["exiting"]:
            return  # a second signal while this thread cleans up: the first one finishes
        _STATE["exiting"] = True
        try:
            if _STATE.get("child"):
                with contextlib.suppress(OSError):
                    os.kill(_STATE["child"], signal.SIGKILL)
            _remove_pending()
            # stdout is not flushed: an interrupted report is incomplete anyway, and a flush into a pipe
            # nobody reads could block the exit; stderr is written directly, past Python's buffers.
            lead = "\n" if _isatty(2) else ""  # after a progress line drawn in place (or "^C")
            os.write(2, (lead + message(signum) + "\n").encode("utf-8", "replace"))
        finally:
            os._exit(EXIT_STATUS.get(signum, 128 + int(signum)))


def _isatty(fd: int) -> bool:
    try:
        return os.isatty(fd)
    except OSError:
        return False


def _handler(signum, frame) -> None:
    terminate(signum)


def _watch(sock) -> None:
    import time

    while True:
        try:
            data = sock.recv(64)
        except OSError:
            return
        if not data:
            return
        for signum in EXIT_STATUS:
            if signum in data:
                time.sleep(GRACE)  # the main thread's handler ends the process if it can run Python
                terminate(signum)


def install() -> bool:
    """Install the SIGINT and SIGTERM handlers and the watcher thread (once; the main thread only).

    Returns whether they are installed."""
    if _STATE["installed"]:
        return True
    try:
        for signum in EXIT_STATUS:
            signal.signal(signum, _handler)
    except (ValueError, OSError):  # not the main thread: leave the process's handlers alone
        return False
    _STATE["installed"] = True
    try:
        import socket

        r, w = socket.socketpair()
        w.setblocking(False)
        signal.set_wakeup_fd(w.fileno(), warn_on_full_buffer=False)
    except (ValueError, OSError, AttributeError):
        return True  # no watcher: the handlers still run once the main thread is back in Python
    _STATE["sockets"] = (r, w)
    threading.Thread(target=_watch, args=(r,), name="furuta-jax-signals", daemon=True).start()
    return True


def install_for_command() -> bool:
    """:func:`install` if this process is the ``furuta-jax`` command (:func:`is_command`)."""
    return install() if is_command() else False
