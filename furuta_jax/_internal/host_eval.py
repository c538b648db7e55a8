"""A small program of concrete values evaluated with NumPy instead of compiled by XLA: :func:`evaluate`.

The step-size rule needs one closed-loop Jacobian (8 x 8 for the NDO-SMC) per run. Compiled by
XLA:CPU it costs about 0.4 s of CPU in a fresh process, more than the Python work of tracing it,
and in a fresh ``furuta-jax map`` it competes for the second core with the map's own compilation.
:func:`evaluate` traces the function (``jax.make_jaxpr``) and runs its jaxpr equation by equation
on NumPy arrays, in float64 like the program, for the elementwise, shape and call primitives such
small programs are made of. Any other primitive raises :class:`Unsupported` (the caller compiles
the function instead), so the NumPy route is never a silent approximation: its values are the
compiled program's up to rounding (tested, relative 1e-12).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Unsupported", "evaluate", "PRIMITIVES"]


class Unsupported(Exception):
    """The program holds a primitive (or a parameter of one) that :func:`evaluate` does not run."""


def _round(x, rounding_method):
    if int(rounding_method) == 0:  # away from zero
        return np.sign(x) * np.floor(np.abs(x) + 0.5)
    return np.round(x)  # to nearest even


def _div(a, b):
    if np.issubdtype(np.result_type(a, b), np.integer):  # XLA rounds toward zero
        return np.sign(a) * np.sign(b) * (np.abs(a) // np.abs(b))
    return np.divide(a, b)


def _bitcast(x, dtype):
    x = np.asarray(x)
    if x.dtype.itemsize != np.dtype(dtype).itemsize:
        raise Unsupported("bitcast_convert_type between types of different sizes")
    return x.view(dtype)


def _integer_pow(x, y):
    return np.power(x, y) if y >= 0 else 1.0 / np.power(x, -y)


def _select_n(which, *cases):
    return np.choose(np.asarray(which, dtype=np.int64), np.broadcast_arrays(*cases)) if len(cases) > 2 else \
        np.where(np.asarray(which, dtype=bool), cases[1], cases[0])


def _broadcast_in_dim(x, shape, broadcast_dimensions, **_):
    x = np.asarray(x)
    expanded = [1] * len(shape)
    for axis, size in zip(broadcast_dimensions, x.shape):
        expanded[axis] = size
    return np.broadcast_to(x.reshape(expanded), shape)


def _iota(dtype, shape, dimension, **_):
    index = np.arange(shape[dimension], dtype=dtype).reshape([-1 if i == dimension else 1 for i in range(len(shape))])
    return np.broadcast_to(index, shape)


def _split(x, sizes, axis):
    return tuple(np.split(x, np.cumsum(sizes)[:-1].astype(int), axis=axis))


def _slice(x, start_indices, limit_indices, strides):
    return x[tuple(slice(s, e, st) for s, e, st in zip(start_indices, limit_indices, strides or (1,) * len(start_indices)))]


def _dot_general(a, b, dimension_numbers, **_):
    (ca, cb), (ba, bb) = dimension_numbers
    if ba or bb:
        raise Unsupported("dot_general with batch dimensions")
    return np.tensordot(a, b, axes=(tuple(ca), tuple(cb)))


_UNARY = {"neg": np.negative, "abs": np.abs, "sin": np.sin, "cos": np.cos, "tan": np.tan, "tanh": np.tanh,
          "exp": np.exp, "log": np.log, "sqrt": np.sqrt, "expm1": np.expm1, "log1p": np.log1p, "sign": np.sign,
          "floor": np.floor, "ceil": np.ceil, "not": np.logical_not, "is_finite": np.isfinite,
          "rsqrt": lambda x: 1.0 / np.sqrt(x), "square": np.square, "atan": np.arctan, "asin": np.arcsin,
          "acos": np.arccos, "sinh": np.sinh, "cosh": np.cosh}
_BINARY = {"add": np.add, "add_any": np.add, "sub": np.subtract, "mul": np.multiply, "div": _div, "max": np.maximum,
           "min": np.minimum, "pow": np.power, "atan2": np.arctan2, "eq": np.equal, "ne": np.not_equal, "lt": np.less,
           "le": np.less_equal, "gt": np.greater, "ge": np.greater_equal, "and": lambda a, b: a & b,
           "or": lambda a, b: a | b, "xor": lambda a, b: a ^ b, "rem": np.fmod,
           "shift_left": np.left_shift, "shift_right_arithmetic": np.right_shift}
_OTHER = {
    "integer_pow": lambda x, y: _integer_pow(x, y),
    "round": _round,
    "select_n": _select_n,
    "clamp": lambda lo, x, hi: np.clip(x, lo, hi),
    "convert_element_type": lambda x, new_dtype, **_: np.asarray(x).astype(new_dtype),
    "bitcast_convert_type": lambda x, new_dtype: _bitcast(x, new_dtype),  # the vectorised log's bits
    "broadcast_in_dim": _broadcast_in_dim,
    "iota": _iota,
    "squeeze": lambda x, dimensions: np.squeeze(x, axis=tuple(dimensions)),
    "reshape": lambda x, new_sizes, dimensions=None, **_: np.reshape(x, new_sizes),
    "expand_dims": lambda x, dimensions: np.expand_dims(x, tuple(dimensions)),
    "transpose": lambda x, permutation: np.transpose(x, permutation),
    "concatenate": lambda *xs, dimension: np.concatenate(xs, axis=dimension),
    "stack": lambda *xs, axis: np.stack(xs, axis=axis),
    "split": _split,
    "slice": _slice,
    "dot_general": _dot_general,
    "reduce_sum": lambda x, axes, **_: np.sum(x, axis=tuple(axes)),
    "reduce_max": lambda x, axes, **_: np.max(x, axis=tuple(axes)),
    "reduce_min": lambda x, axes, **_: np.min(x, axis=tuple(axes)),
    "copy": np.copy,
    "copy_p": np.copy,
    "name": lambda x, **_: x,  # a checkpoint name: the value itself
    "optimization_barrier": lambda *xs: xs,
}
_CALLS = {"jit": "jaxpr", "pjit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
          "custom_jvp_call": "call_jaxpr", "custom_vjp_call": "call_jaxpr", "checkpoint": "jaxpr", "remat": "jaxpr"}
"""Primitives that call a sub-program, and the parameter that holds it."""

PRIMITIVES = frozenset(_UNARY) | frozenset(_BINARY) | frozenset(_OTHER) | frozenset(_CALLS)
"""The primitives :func:`evaluate` runs."""

_MULTIPLE = {"split", "optimization_barrier"}


def _run(jaxpr, consts, args):
    env = {}

    def read(v):
        return v.val if type(v).__name__ == "Literal" else env[v]

    for var, value in zip(jaxpr.constvars, consts):
        env[var] = value
    for var, value in zip(jaxpr.invars, args):
        env[var] = value
    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        ins = [read(v) for v in eqn.invars]
        try:
            outs = _equation(eqn, name, ins)
        except Unsupported:
            raise
        except Exception as e:  # noqa: BLE001 - a parameter or dtype this evaluator does not know
            raise Unsupported(f"{name}: {type(e).__name__}: {e}") from None
        if len(outs) != len(eqn.outvars):
            raise Unsupported(f"{name}: {len(outs)} outputs for {len(eqn.outvars)}")
        for var, value in zip(eqn.outvars, outs):
            aval = var.aval
            value = np.asarray(value, dtype=aval.dtype)
            if value.shape != tuple(aval.shape):
                raise Unsupported(f"{name}: shape {value.shape}, expected {tuple(aval.shape)}")
            env[var] = value
    return [read(v) for v in jaxpr.outvars]


def _equation(eqn, name: str, ins: list) -> list:
    if name in _CALLS:
        sub = eqn.params[_CALLS[name]]
        inner, inner_consts = (sub.jaxpr, sub.consts) if hasattr(sub, "consts") else (sub, ())
        return _run(inner, inner_consts, ins)
    if name in _UNARY:
        return [_UNARY[name](*ins)]
    if name in _BINARY:
        return [_BINARY[name](*ins)]
    if name in _OTHER:
        value = _OTHER[name](*ins, **{k: v for k, v in eqn.params.items() if k not in ("sharding", "accuracy", "out_dtype")})
        return list(value) if name in _MULTIPLE else [value]
    raise Unsupported(name)


def evaluate(jitted, *args):
    """``jitted(*args)`` (a ``jax.jit`` function of concrete ``args``, no static arguments; a
    pytree of arrays), traced by JAX (the trace is kept by ``jitted``, as for a call) and run with
    NumPy. Raises :class:`Unsupported` where the program needs a primitive outside :data:`PRIMITIVES`."""
    import jax

    traced = jitted.trace(*args)
    closed = traced.jaxpr
    leaves = [np.asarray(a) for a in jax.tree_util.tree_leaves(args)]
    if len(leaves) != len(closed.jaxpr.invars):
        raise Unsupported(f"{len(leaves)} arguments for {len(closed.jaxpr.invars)} inputs")
    with np.errstate(all="ignore"):  # inf and NaN propagate as in the compiled program
        outs = _run(closed.jaxpr, closed.consts, leaves)
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(traced.out_info), outs)
