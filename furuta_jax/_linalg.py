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


# --- sin and cos for the integrator's hot loop -------------------------------------
# XLA on CPU evaluates float64 sin and cos one element at a time (~11 ns each on this
# class of machine), which made them the largest single cost of a closed-loop step.
# This is the fdlibm algorithm written with array operations only, so it vectorises:
# Cody-Waite reduction by pi/2 in three parts (n pi/2 exact for |x| < 2**20) and the
# fdlibm kernels on [-pi/4, pi/4]. Error: at most 2 ulp (1 ulp for |x| < 1e3, checked
# against libm in tests); |x| >= 2**30 (no meaningful angle; a diverged run) and inf/NaN
# give NaN.

_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_2T = 2.02226624879595063154e-21  # pi/2 - (_PIO2_1 + _PIO2_2)
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


def _horner(z, coeffs):
    out = coeffs[-1]
    for c in coeffs[-2::-1]:
        out = c + z * out
    return out


def _sincos_f64(x):
    import jax.numpy as jnp

    x = jnp.where(jnp.abs(x) < 2.0**30, x, jnp.nan)
    n = jnp.round(x * _TWO_OVER_PI)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_2T
    z = r * r
    s = r + (z * r) * _horner(z, _S)
    c = 1.0 - (0.5 * z - z * (z * _horner(z, _C)))
    q = jnp.where(jnp.isnan(n), 0.0, n).astype(jnp.int32) & 3
    swap = (q & 1) == 1
    sin = jnp.where(swap, c, s)
    cos = jnp.where(swap, s, c)
    sin = jnp.where((q & 2) == 2, -sin, sin)
    cos = jnp.where(((q + 1) & 2) == 2, -cos, cos)
    return sin, cos


def _make_sincos():
    import jax
    import jax.numpy as jnp

    @jax.custom_jvp
    def sincos(x):
        if jnp.result_type(x) != jnp.float64:
            return jnp.sin(x), jnp.cos(x)
        return _sincos_f64(x)

    @sincos.defjvp
    def _jvp(primals, tangents):
        (x,), (dx,) = primals, tangents
        s, c = sincos(x)
        return (s, c), (c * dx, -s * dx)

    return sincos


sincos = _make_sincos()
sincos.__doc__ = """(sin x, cos x), vectorisable; float64 by the fdlibm algorithm (see above),
other dtypes by ``jnp.sin``/``jnp.cos``. Derivatives are exact (cos, -sin)."""
