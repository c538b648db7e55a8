"""Immutable pytree dataclasses with construction-time validation.

A class decorated with :func:`pytree_dataclass` is a frozen dataclass whose fields are
JAX leaves (traced, batched and differentiated) unless declared with ``static_field()``,
in which case they are part of the tree structure (a change retraces a jitted function).

Checks run only when a user constructs an object (``__check_init__``, equinox's
convention): JAX rebuilds trees from cotangents, tracers, ``vmap`` axis specs and
``ShapeDtypeStruct``s, none of which are valid parameter values, so unflattening
bypasses ``__init__`` entirely.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import numpy as np

__all__ = ["pytree_dataclass", "static_field", "is_concrete", "check", "cast_floats", "replace_unchecked", "as_float", "set_fields"]


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is static (tree structure, hashable) instead of a leaf."""
    metadata = dict(kwargs.pop("metadata", {}))
    metadata["static"] = True
    return dataclasses.field(metadata=metadata, **kwargs)


def _split_fields(cls) -> tuple[tuple[str, ...], tuple[str, ...]]:
    fields = [f for f in dataclasses.fields(cls) if f.init or not f.metadata.get("static")]
    data = tuple(f.name for f in fields if not f.metadata.get("static"))
    meta = tuple(f.name for f in fields if f.metadata.get("static"))
    return data, meta


def _build(cls, values: dict[str, Any]):
    obj = object.__new__(cls)
    for name, value in values.items():
        object.__setattr__(obj, name, value)
    return obj


def pytree_dataclass(cls: type) -> type:
    """Make ``cls`` a frozen dataclass registered as a JAX pytree.

    If the class defines ``__check_init__(self)``, it runs after ``__init__`` (so on user
    construction and ``dataclasses.replace``) but never when JAX unflattens a tree.
    Subclasses of a decorated class must be decorated too.
    """
    if "__post_init__" not in cls.__dict__:
        cls.__post_init__ = _post_init
    cls = dataclasses.dataclass(frozen=True)(cls)
    data, meta = _split_fields(cls)

    def flatten_with_keys(obj):
        children = tuple((jax.tree_util.GetAttrKey(n), getattr(obj, n)) for n in data)
        return children, tuple(getattr(obj, n) for n in meta)

    def flatten(obj):
        return tuple(getattr(obj, n) for n in data), tuple(getattr(obj, n) for n in meta)

    def unflatten(aux, children):
        return _build(cls, {**dict(zip(data, children)), **dict(zip(meta, aux))})

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls


def _post_init(self) -> None:
    check_init = getattr(type(self), "__check_init__", None)
    if check_init is not None:
        check_init(self)


def replace_unchecked(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` without ``__init__`` or checks (for axis specs and other
    placeholder trees, e.g. ``vmap`` ``in_axes``)."""
    names = [f.name for f in dataclasses.fields(obj)]
    unknown = sorted(set(changes) - set(names))
    if unknown:
        raise ValueError(f"{type(obj).__name__} has no field(s) {unknown}; fields: {names}")
    return _build(type(obj), {n: changes.get(n, getattr(obj, n)) for n in names})


def is_concrete(*values: Any) -> bool:
    """True when no leaf of ``values`` is a tracer (so it can be checked in Python)."""
    leaves = jax.tree_util.tree_leaves(values)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def _shown(value: Any) -> str:
    try:
        shown = np.asarray(value)
    except Exception:  # noqa: BLE001 - anything unprintable is shown by repr
        return repr(value)
    if not np.issubdtype(shown.dtype, np.number):
        return repr(value)
    if shown.ndim:
        return np.array2string(shown, precision=6, threshold=8)
    return f"{shown:.6g}"


def check(name: str, value: Any, ok: bool | Callable[[Any], Any], allowed: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the ``allowed`` range unless ``ok`` holds.

    ``ok`` is a boolean, or a predicate called with ``value`` (a NumPy array of it) and
    returning a boolean or array of booleans. A predicate is not called while ``value``
    is traced: validation happens where values are concrete.
    """
    if callable(ok):
        if not is_concrete(value):
            return
        try:
            ok = ok(np.asarray(value))
        except (TypeError, ValueError):
            ok = False
    elif not is_concrete(ok):
        return
    if not bool(np.all(np.asarray(ok))):
        raise ValueError(f"{name} must be {allowed}; got {_shown(value)}")


def as_float(name: str, value: Any) -> Any:
    """``value`` as a float array: Python numbers, lists and NumPy arrays are converted,
    JAX arrays and tracers pass through; strings, booleans and other objects raise a
    ``ValueError`` naming ``name``."""
    if isinstance(value, jax.Array) or isinstance(value, jax.core.Tracer):
        concrete = not isinstance(value, jax.core.Tracer)
        if concrete and (value.dtype == bool or not (np.issubdtype(value.dtype, np.floating) or
                                                   np.issubdtype(value.dtype, np.integer))):
            raise ValueError(f"{name} must be a real number or an array of them; got dtype {value.dtype}")
        if not np.issubdtype(value.dtype, np.floating):
            return value.astype(float)
        return value
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a number; got {value!r}")
    try:
        out = np.asarray(value)
    except Exception:  # noqa: BLE001
        raise ValueError(f"{name} must be a number or an array of numbers; got {value!r}") from None
    if out.dtype == object or not (np.issubdtype(out.dtype, np.integer) or np.issubdtype(out.dtype, np.floating)):
        raise ValueError(f"{name} must be a number or an array of numbers; got {value!r}")
    return out.astype(np.float64) if not np.issubdtype(out.dtype, np.floating) else out


def set_fields(obj: Any, **values: Any) -> None:
    """Assign fields of a frozen dataclass inside ``__check_init__`` (conversions)."""
    for name, value in values.items():
        object.__setattr__(obj, name, value)


def cast_floats(tree: Any, dtype: Any) -> Any:
    """``tree`` with every floating leaf (arrays and Python floats) cast to ``dtype``."""
    import jax.numpy as jnp

    dtype = jnp.dtype(dtype)

    def cast(leaf):
        if isinstance(leaf, jax.Array) and leaf.dtype == dtype and not leaf.weak_type:
            return leaf  # already strongly typed in dtype: no conversion dispatched (per-call cost)
        if isinstance(leaf, float) or (hasattr(leaf, "dtype") and jnp.issubdtype(leaf.dtype, jnp.floating)):
            return jnp.asarray(leaf, dtype)
        return leaf

    return jax.tree_util.tree_map(cast, tree)
