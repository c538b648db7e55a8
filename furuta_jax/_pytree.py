"""Immutable pytree dataclasses and construction-time validation.

A class decorated with :func:`pytree_dataclass` is a frozen dataclass whose fields are
JAX leaves (traced, batched and differentiated) unless declared with ``static_field()``,
in which case they are part of the tree structure (a change retraces a jitted function).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

__all__ = ["pytree_dataclass", "static_field", "is_concrete", "check", "cast_floats"]


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is static (tree structure, hashable) instead of a leaf."""
    metadata = dict(kwargs.pop("metadata", {}))
    metadata["static"] = True
    return dataclasses.field(metadata=metadata, **kwargs)


def pytree_dataclass(cls: type) -> type:
    """Make ``cls`` a frozen dataclass registered as a JAX pytree."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    return jax.tree_util.register_dataclass(cls)


def is_concrete(*values: Any) -> bool:
    """True when no leaf of ``values`` is a tracer (so it can be checked in Python)."""
    leaves = jax.tree_util.tree_leaves(values)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def check(name: str, value: Any, ok: Any, allowed: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the ``allowed`` range unless ``ok`` holds.

    ``ok`` is a boolean or array of booleans computed from ``value``; nothing is checked
    while ``value`` is traced (validation happens where values are concrete).
    """
    if not is_concrete(value, ok):
        return
    if not bool(np.all(np.asarray(ok))):
        shown = np.asarray(value)
        if not np.issubdtype(shown.dtype, np.number):
            text = repr(value)
        elif shown.ndim:
            text = np.array2string(shown, precision=6, threshold=8)
        else:
            text = f"{shown:.6g}"
        raise ValueError(f"{name} must be {allowed}; got {text}")


def cast_floats(tree: Any, dtype: Any) -> Any:
    """``tree`` with every floating leaf (arrays and Python floats) cast to ``dtype``."""
    import jax.numpy as jnp

    def cast(leaf):
        if isinstance(leaf, float) or (hasattr(leaf, "dtype") and jnp.issubdtype(leaf.dtype, jnp.floating)):
            return jnp.asarray(leaf, dtype)
        return leaf

    return jax.tree_util.tree_map(cast, tree)
