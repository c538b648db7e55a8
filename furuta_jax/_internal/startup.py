"""The garbage collector of a ``furuta-jax`` process, set for a short-lived command.

Importing JAX, matplotlib and this package creates some hundreds of thousands of long-lived
objects (modules, classes, functions); tracing a program then allocates many small ones, and
each of the collector's full passes walks all of them: about 0.3 s of a fresh map's CPU time on
a 2-core machine. In the command, the collector is off while the modules load
(:func:`pause_gc_for_command`, run by importing :mod:`furuta_jax`) and comes back
(:func:`settle_gc`, run by :func:`furuta_jax.cli.main`) with everything loaded so far moved out
of its sight (``gc.freeze``) and a larger youngest generation. Importing the package as a
library changes nothing.

JAX imports ``etils.epath`` where it is installed (it comes with flax and orbax, not with this
package) to reach remote file systems: about 75 modules and 0.06-0.09 s of a fresh command's CPU
time. The command keeps its compilation cache in a local folder, so it hides that module from JAX
(:func:`skip_remote_paths`, run by importing :mod:`furuta_jax`); JAX then uses ``pathlib``.

At its end the command leaves at once (:func:`end_command`): the interpreter's teardown (every
module, JAX's caches of traced and compiled programs, XLA's client and thread pools) took 0.25-0.5
s of a fresh map on the loaded 2-core machine, after every file was written and closed.
"""

from __future__ import annotations

import gc
import os
import sys

from furuta_jax._internal.interrupts import is_command

__all__ = ["pause_gc_for_command", "settle_gc", "end_command", "skip_remote_paths", "GC_THRESHOLD", "REMOTE_PATHS"]

GC_THRESHOLD = (10_000, 10, 10)
"""The collector's thresholds in the command (Python's default: 700, 10, 10)."""


REMOTE_PATHS = "etils.epath"
"""The module JAX imports, where installed, for paths on remote file systems (``gs://...``)."""


def skip_remote_paths(modules: dict | None = None) -> bool:
    """In the ``furuta-jax`` command, before JAX is imported: mark :data:`REMOTE_PATHS` as absent in
    ``modules`` (default ``sys.modules``), so that JAX falls back to ``pathlib`` instead of importing it.
    Not when JAX or the module is already imported, nor when ``$FURUTA_JAX_CACHE_DIR`` names a URL.
    Returns whether it did."""
    modules = sys.modules if modules is None else modules
    if not is_command() or "jax" in modules or REMOTE_PATHS in modules:
        return False
    if "://" in os.environ.get("FURUTA_JAX_CACHE_DIR", ""):
        return False
    modules[REMOTE_PATHS] = None  # an import of it raises ImportError, which JAX expects where it is missing
    return True


def pause_gc_for_command() -> bool:
    """Turn the collector off if this process is the ``furuta-jax`` command (until :func:`settle_gc`)."""
    if not is_command():
        return False
    gc.disable()
    return True


def settle_gc() -> None:
    """After the command's imports: freeze the objects made so far, raise the thresholds to
    :data:`GC_THRESHOLD` and turn the collector on."""
    gc.freeze()
    gc.set_threshold(*GC_THRESHOLD)
    gc.enable()


def end_command(status: int) -> int:
    """End the ``furuta-jax`` command's process with exit ``status`` now, without the interpreter's
    teardown (``os._exit`` once stdout and stderr are flushed); returns ``status`` instead (the
    normal exit) in any other process, in a multi-process run (``jax.distributed`` shuts down at
    exit) or when a stream cannot be flushed (Python reports it as usual)."""
    if not is_command():
        return status
    distributed = sys.modules.get("jax._src.distributed")
    state = getattr(distributed, "global_state", None)
    if state is not None and (getattr(state, "client", None) is not None or getattr(state, "service", None) is not None):
        return status
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):  # a closed pipe or stream: the normal exit reports it
        return status
    os._exit(status)
