"""Every CPU core as a JAX device, set before JAX starts its backend."""

from __future__ import annotations

import os

__all__ = ["use_every_core", "core_count"]


def core_count() -> int:
    """The cores this process may run on (its affinity where the platform says, else ``os.cpu_count()``)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def use_every_core() -> bool:
    """Give JAX one CPU device per core (:func:`core_count`) unless ``JAX_NUM_CPU_DEVICES`` or
    ``--xla_force_host_platform_device_count`` in ``$XLA_FLAGS`` already say how many; a batch split
    over them (``shard_map``) runs on every core. Returns False where the backend has already started
    (its devices are kept) or the count is set elsewhere."""
    if "JAX_NUM_CPU_DEVICES" in os.environ or "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return False
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", core_count())
    except RuntimeError:  # the backend already started (an embedding process): keep its devices
        return False
    return True
