"""Elementwise forms of small products.

Inside the integrator's loop XLA on CPU runs each dot or reduction as its own kernel,
and for 4-vectors the per-kernel overhead dominates; written as unrolled sums of
products they fuse with the surrounding elementwise code.
"""


def dot(a, b):
    """Inner product over the last axis (static length)."""
    n = a.shape[-1]
    out = a[..., 0] * b[..., 0]
    for i in range(1, n):
        out = out + a[..., i] * b[..., i]
    return out


def matvec(M, v):
    """M @ v for a small matrix M (..., m, n) and vector v (..., n)."""
    import jax.numpy as jnp

    return jnp.stack([dot(M[..., i, :], v) for i in range(M.shape[-2])], axis=-1)
