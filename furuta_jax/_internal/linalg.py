"""Elementwise forms of small products.

Inside the integrator's loop XLA on CPU runs each dot or reduction as its own kernel,
and for 4-vectors the per-kernel overhead dominates; written as unrolled sums of
products they fuse with the surrounding elementwise code.
"""


def parts(a, n: int | None = None) -> list:
    """The n components of ``a`` along its last axis. A traced array is read with one split:
    reverse mode transposes that to one concatenate of the components' cotangents, where n
    reads by index became n pads to the array's length and their sums (two kernels per read;
    inside the time loop every read of the state, the gains or the observer's is one)."""
    import jax

    n = a.shape[-1] if n is None else n
    if isinstance(a, jax.core.Tracer):
        return [p[..., 0] for p in jax.lax.split(a, [1] * n, axis=a.ndim - 1)]
    return [a[..., i] for i in range(n)]


def dot(a, b):
    """Inner product over the last axis (static length)."""
    n = a.shape[-1]
    pa, pb = parts(a, n), parts(b, n)
    out = pa[0] * pb[0]
    for i in range(1, n):
        out = out + pa[i] * pb[i]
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
        from furuta_jax._internal.remat import kept

        # Named where the derivative reads them: a stage's re-run in reverse mode keeps them
        # (furuta_jax._internal.remat; names on the outputs alone leave the derivative reading
        # unnamed copies, so the re-run computed them again).
        (x,), (dx,) = primals, tangents
        s, c = kept(*sincos(x))
        return (s, c), (c * dx, -s * dx)

    return sincos


sincos = _make_sincos()
sincos.__doc__ = """(sin x, cos x), vectorisable; float64 by the fdlibm algorithm (see above),
other dtypes by ``jnp.sin``/``jnp.cos``. Derivatives are exact (cos, -sin); under a checkpoint with
:data:`~furuta_jax._internal.remat.STAGE_POLICY` the values are kept, not recomputed."""



# --- log for the integrator's hot loop ----------------------------------------------
# XLA on CPU emits float64 log as a call to libm per element (its exp it vectorises): the
# power-rate term |sigma|^gamma = exp(gamma log|sigma|) of a sliding-mode law made four
# scalar calls a trajectory-step, a large part of a fused batched step. This is musl's
# (fdlibm's) log written with array operations only: x = 2^k (1 + f) with 1 + f in
# [sqrt(2)/2, sqrt(2)) from the bits, log(1 + f) = f - f^2/2 + s (f^2/2 + R(s^2)),
# s = f / (2 + f). Error under 1 ulp (checked against libm in tests); subnormals scaled
# first; log(0) = -inf, log(inf) = inf, negative and NaN give NaN.

_LN2_HI = 6.93147180369123816490e-01  # ln 2, its first 32 bits (k ln2_hi exact)
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_LG = (6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01, 2.222219843214978396e-01,
       1.818357216161805012e-01, 1.531383769920937332e-01, 1.479819860511658591e-01)
_SQRT_HALF_HIGH = 0x3FE6A09E  # high word of sqrt(2)/2
_TINY = 2.2250738585072014e-308  # smallest normal float64


def _log_f64(x):
    import jax
    import jax.numpy as jnp

    sub = x < _TINY
    y = jnp.where(sub, x * 2.0**54, x)
    bits = jax.lax.bitcast_convert_type(y, jnp.int64)
    hx = (bits >> 32) + (0x3FF00000 - _SQRT_HALF_HIGH)  # the exponent of 1 + f, f in [sqrt(2)/2 - 1, sqrt(2) - 1)
    k = (hx >> 20) - 0x3FF - jnp.where(sub, 54, 0)
    m = (((hx & 0x000FFFFF) + _SQRT_HALF_HIGH) << 32) | (bits & 0xFFFFFFFF)
    f = jax.lax.bitcast_convert_type(m, jnp.float64) - 1.0
    hfsq = 0.5 * f * f
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG[1] + w * (_LG[3] + w * _LG[5]))
    t2 = z * (_LG[0] + w * (_LG[2] + w * (_LG[4] + w * _LG[6])))
    dk = k.astype(x.dtype)
    out = s * (hfsq + t1 + t2) + dk * _LN2_LO - hfsq + f + dk * _LN2_HI
    out = jnp.where(x == jnp.inf, jnp.inf, out)
    out = jnp.where(x == 0, -jnp.inf, out)
    return jnp.where(x < 0, jnp.nan, jnp.where(jnp.isnan(x), x, out))


def _make_log():
    import jax
    import jax.numpy as jnp

    @jax.custom_jvp
    def log(x):
        if jnp.result_type(x) != jnp.float64:
            return jnp.log(x)
        return _log_f64(x)

    @log.defjvp
    def _jvp(primals, tangents):
        (x,), (dx,) = primals, tangents
        return log(x), dx / x

    return log


log = _make_log()
log.__doc__ = """The natural log, vectorisable; float64 by musl's algorithm (see above), other dtypes by
``jnp.log``. Derivative 1/x."""

# --- exp and solve of block-diagonal matrices -----------------------------------------
# jax.scipy.linalg.expm (Pade approximants, scaling and squaring, LU solves) costs about
# 0.5 s of compilation and more of tracing under vmap in every program that holds it. The
# observers' linear parts are block-diagonal with 2 x 2 blocks, whose exponential has a
# closed form: with tau = tr/2 and D = tau^2 - det, exp(M) = c I + s (M - tau I), where
# c = e^tau cosh(sqrt D), s = e^tau sinh(sqrt D)/sqrt D (cos, sin for D < 0).

_SERIES_D = 1e-2  # |D| below this: Taylor series of cosh(r), sinh(r)/r in D = r^2 (error < 1e-16)


def _exp_2x2(M):
    import jax.numpy as jnp

    a, b, c, d = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    tau = (a + d) / 2
    D = ((a - d) / 2) ** 2 + b * c
    e = jnp.exp(tau)
    pos, neg = D > _SERIES_D, D < -_SERIES_D
    # Each branch gets a safe argument, so the unused ones give finite derivatives too.
    r_pos = jnp.sqrt(jnp.where(pos, D, 1.0))
    r_neg = jnp.sqrt(jnp.where(neg, -D, 1.0))
    ep, em = jnp.exp(tau + r_pos), jnp.exp(tau - r_pos)  # no overflow of cosh for a wide eigenvalue spread
    Ds = jnp.where(pos | neg, 0.0, D)
    cosh_series = 1 + Ds * (1 / 2 + Ds * (1 / 24 + Ds * (1 / 720 + Ds / 40320)))
    sinhc_series = 1 + Ds * (1 / 6 + Ds * (1 / 120 + Ds * (1 / 5040 + Ds / 362880)))
    cs = jnp.where(pos, (ep + em) / 2, jnp.where(neg, e * jnp.cos(r_neg), e * cosh_series))
    sn = jnp.where(pos, (ep - em) / (2 * r_pos), jnp.where(neg, e * jnp.sin(r_neg) / r_neg, e * sinhc_series))
    row0 = jnp.stack([cs + sn * (a - tau), sn * b], -1)
    row1 = jnp.stack([sn * c, cs + sn * (d - tau)], -1)
    return jnp.stack([row0, row1], -2)


def _inv_2x2(M):
    import jax.numpy as jnp

    a, b, c, d = M[..., 0, 0], M[..., 0, 1], M[..., 1, 0], M[..., 1, 1]
    det = a * d - b * c
    return jnp.stack([jnp.stack([d, -b], -1), jnp.stack([-c, a], -1)], -2) / det[..., None, None]


def _by_blocks(M, blocks, small, general):
    import jax.numpy as jnp

    n = M.shape[-1]
    out = jnp.zeros(M.shape, M.dtype)
    for lo, hi in blocks:
        block = M[..., lo:hi, lo:hi]
        out = out.at[..., lo:hi, lo:hi].set(small[hi - lo](block) if hi - lo in small else general(block))
    return out if n else M


def expm_blocks(M, blocks=None):
    """exp(M) of a square matrix M (..., n, n) that is zero outside the diagonal ``blocks``
    ((start, stop) index ranges; None: dense). 1 x 1 and 2 x 2 blocks in closed form, larger
    ones and a dense M by ``jax.scipy.linalg.expm``. Differentiable."""
    import jax
    import jax.numpy as jnp

    if blocks is None:
        return jax.scipy.linalg.expm(M)
    return _by_blocks(M, blocks, {1: jnp.exp, 2: _exp_2x2}, jax.scipy.linalg.expm)


def inv_blocks(M, blocks=None):
    """M^-1 of a block-diagonal M (..., n, n) (``blocks`` as :func:`expm_blocks`); 1 x 1 and
    2 x 2 blocks in closed form, others by ``jnp.linalg.inv``. A singular block gives inf/NaN."""
    import jax.numpy as jnp

    if blocks is None:
        return jnp.linalg.inv(M)
    return _by_blocks(M, blocks, {1: lambda m: 1.0 / m, 2: _inv_2x2}, jnp.linalg.inv)
