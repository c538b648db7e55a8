"""The garbage collector of a ``furuta-jax`` process, set for a short-lived command.

Importing JAX, matplotlib and this package creates some hundreds of thousands of long-lived
objects (modules, classes, functions); tracing a program then allocates many small ones, and
each of the collector's full passes walks all of them: about 0.3 s of a fresh map's CPU time on
a 2-core machine. In the command, the collector is off while the modules load
(:func:`pause_gc_for_command`, run by importing :mod:`furuta_jax`) and comes back
(:func:`settle_gc`, run by :func:`furuta_jax.cli.main`) with everything loaded so far moved out
of its sight (``gc.freeze``) and a larger youngest generation. Importing the package as a
library changes nothing.

At its end the command leaves at once (:func:`end_command`): the interpreter's teardown (every
module, JAX's caches of traced and compiled programs, XLA's client and thread pools) took 0.25-0.5
s of a fresh map on the loaded 2-core machine, after every file was written and closed.
"""

from __future__ import annotations

import gc
import os
import sys

from furuta_jax._internal.interrupts import is_command

__all__ = ["pause_gc_for_command", "settle_gc", "end_command", "GC_THRESHOLD"]

GC_THRESHOLD = (10_000, 10, 10)
"""The collector's thresholds in the command (Python's default: 700, 10, 10)."""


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
