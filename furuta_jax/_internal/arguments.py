"""Checks of a public function's arguments: ``ValueError`` naming the argument, never an
AttributeError, IndexError or TypeError from deep inside.

Only concrete values are checked: a tracer (under ``jit``, ``grad`` or ``vmap``) passes unchanged,
its shape checked where it is known.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

__all__ = ["require", "real_array", "integer_seed"]


def require(name: str, value: Any, cls, what: str) -> None:
    """Raise ``ValueError`` unless ``value`` is an instance of ``cls`` (``what``: e.g. "a SimConfig")."""
    if not isinstance(value, cls):
        raise ValueError(f"{name} must be {what}; got {type(value).__name__}")


def real_array(name: str, value: Any, *, shape: tuple | None = None, last: tuple | None = None,
               finite: bool = True) -> Any:
    """``value`` as a real float array (NumPy for values; a tracer or JAX array of a real dtype as it is).

    ``shape``: the exact shape (``None`` entries: any length); ``last``: the trailing shape only.
    Raises ``ValueError`` naming ``name`` for strings, objects, booleans, complex numbers, a wrong
    shape or (``finite``) NaN and infinities."""
    if isinstance(value, jax.core.Tracer):
        arr_shape, dtype = value.shape, value.dtype
    else:
        if isinstance(value, (bool, np.bool_, str, bytes)) or value is None:
            raise ValueError(f"{name} must be a real number or array of them; got {value!r}")
        try:
            arr = np.asarray(value)
        except Exception:  # noqa: BLE001 - ragged lists and other objects
            raise ValueError(f"{name} must be a real number or array of them; got {type(value).__name__}") from None
        arr_shape, dtype = arr.shape, arr.dtype
    if dtype == object or not (np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer)) \
            or np.issubdtype(dtype, np.bool_):
        raise ValueError(f"{name} must be a real number or array of them; got dtype {dtype}")
    if shape is not None and (len(arr_shape) != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr_shape))):
        raise ValueError(f"{name} must have shape {_shape_text(shape)}; got {tuple(arr_shape)}")
    if last is not None and (len(arr_shape) < len(last) or tuple(arr_shape[len(arr_shape) - len(last):]) != tuple(last)):
        raise ValueError(f"{name} must have shape (..., {', '.join(map(str, last))}); got {tuple(arr_shape)}")
    if isinstance(value, jax.core.Tracer):
        return value
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; got {np.array2string(arr, precision=4, threshold=8)}")
    return value if isinstance(value, jax.Array) else arr.astype(float)


def _shape_text(shape) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def integer_seed(name: str, value: Any) -> None:
    """Raise ``ValueError`` unless ``value`` (concrete) is an integer, or array of integers, in [0, 2**32)."""
    if isinstance(value, jax.core.Tracer):
        return
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer in [0, 2**32); got {value!r}")
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001
        arr = np.asarray(None)
    if not np.issubdtype(arr.dtype, np.integer) or np.any(arr < 0) or np.any(arr >= 2**32):
        raise ValueError(f"{name} must be an integer in [0, 2**32); got {value!r}")
