"""The garbage collector of a ``furuta-jax`` process, set for a short-lived command.

Importing JAX, matplotlib and this package creates some hundreds of thousands of long-lived
objects (modules, classes, functions); tracing a program then allocates many small ones, and
each of the collector's full passes walks all of them: about 0.3 s of a fresh map's CPU time on
a 2-core machine. In the command, the collector is off while the modules load
(:func:`pause_gc_for_command`, run by importing :mod:`furuta_jax`) and comes back
(:func:`settle_gc`, run by :func:`furuta_jax.cli.main`) with everything loaded so far moved out
of its sight (``gc.freeze``) and a larger youngest generation. Importing the package as a
library changes nothing.
"""

from __future__ import annotations

import gc

from furuta_jax._internal.interrupts import is_command

__all__ = ["pause_gc_for_command", "settle_gc", "GC_THRESHOLD"]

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
