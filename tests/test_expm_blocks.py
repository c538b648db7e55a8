"""Closed-form exponential and inverse of block-diagonal matrices against scipy and finite differences."""

from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from furuta_jax._internal.linalg import expm_blocks, inv_blocks

_exp = jax.jit(expm_blocks, static_argnums=1)


def _exact_expm_2x2(M, k=12, terms=24):
    """exp(M) by scaling and squaring of a Taylor series in exact rational arithmetic."""
    A = [[Fraction(float(x)) / 2**k for x in row] for row in M]

    def mul(X, Y):
        return [[X[i][0] * Y[0][j] + X[i][1] * Y[1][j] for j in range(2)] for i in range(2)]

    S = [[Fraction(1), Fraction(0)], [Fraction(0), Fraction(1)]]
    T = [row[:] for row in S]
    for n in range(1, terms + 1):
        T = [[x / n for x in row] for row in mul(T, A)]
        S = [[S[i][j] + T[i][j] for j in range(2)] for i in range(2)]
    for _ in range(k):
        S = [[x.limit_denominator(10**40) for x in row] for row in mul(S, S)]
    return np.array([[float(x) for x in row] for row in S])


@pytest.mark.parametrize("scale", [1e-3, 0.3, 3.0])
def test_2x2_blocks_match_exact_exponential(rng, scale):
    # real and complex eigenvalues, both signs of D = tau^2 - det
    for _ in range(10):
        M = rng.normal(size=(2, 2)) * scale
        got = np.asarray(_exp(jnp.asarray(M), ((0, 2),)))
        np.testing.assert_allclose(got, _exact_expm_2x2(M), rtol=0, atol=4e-15 * np.max(np.abs(got)))


@pytest.mark.parametrize("M", [
    [[0.0, 1.0], [0.0, 0.0]],  # nilpotent: D = 0 exactly (series branch)
    [[-1.0, 1.0], [-0.25, 0.0]],  # double eigenvalue -1/2
    [[-1.0, 1.0], [-0.2525, 0.0]],  # D = -0.0025 (series branch, complex side)
    [[-14.0, 1.0], [-49.0, 0.0]],  # observer channel, critically damped
    [[-28.0, 1.0], [-0.3, 0.0]],  # a stiff channel (as_printed: -28000 rad/s times 1 ms)
    [[-1500.0, 1.0], [-30.0, 0.0]],  # eigenvalue spread 1500: cosh(r) alone would overflow e^tau
])
def test_observer_like_blocks_match_scipy(M):
    M = np.asarray(M)
    ref = scipy.linalg.expm(M)
    np.testing.assert_allclose(np.asarray(_exp(jnp.asarray(M), ((0, 2),))), ref, rtol=1e-12, atol=1e-14 * np.max(np.abs(ref)))


def test_block_diagonal_matches_dense_expm(rng):
    M = np.zeros((5, 5))
    M[0:2, 0:2] = rng.normal(size=(2, 2))
    M[2:4, 2:4] = [[-30.0, 1.0], [-200.0, 0.0]]  # complex pair
    M[4, 4] = -3.0
    blocks = ((0, 2), (2, 4), (4, 5))
    np.testing.assert_allclose(np.asarray(_exp(jnp.asarray(M), blocks)), scipy.linalg.expm(M), rtol=1e-12, atol=1e-15)
    # a 3 x 3 block takes the general expm; None: the dense matrix
    M3 = np.zeros((4, 4))
    M3[:3, :3] = rng.normal(size=(3, 3))
    M3[3, 3] = 0.5
    np.testing.assert_allclose(np.asarray(_exp(jnp.asarray(M3), ((0, 3), (3, 4)))), scipy.linalg.expm(M3), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(_exp(jnp.asarray(M3), None)), scipy.linalg.expm(M3), rtol=1e-12)


def test_inverse_of_blocks(rng):
    M = np.zeros((4, 4))
    M[:2, :2] = rng.normal(size=(2, 2))
    M[2:, 2:] = [[-1e4, 1.0], [-2.0, 0.0]]
    got = np.asarray(jax.jit(inv_blocks, static_argnums=1)(jnp.asarray(M), ((0, 2), (2, 4))))
    np.testing.assert_allclose(got, np.linalg.inv(M), rtol=1e-12)


_W = np.array([[1.0, -2.0], [0.5, 3.0]])
_SCALAR_OF_EXP = jax.jit(lambda m: jnp.sum(_W * expm_blocks(m, ((0, 2),))))
_GRADS = jax.jit(lambda m: (jax.grad(lambda a: jnp.sum(_W * expm_blocks(a, ((0, 2),))))(m),
                            jax.grad(lambda a: jnp.sum(_W * jax.scipy.linalg.expm(a)))(m)))
"""A scalar of exp(M) and its gradient by the closed form and by jax.scipy's expm: compiled
once for the four matrices below (each op compiled eagerly took twice as long)."""


@pytest.mark.parametrize("M", [[[-14.0, 1.0], [-49.0, 0.0]], [[-14.0, 1.0], [-49.005, 0.0]], [[-3.0, 1.0], [-1.0, 0.0]],
                               [[-1.0, 1.0], [-8.0, 0.0]]])
def test_gradient_matches_central_differences(M, check_central_difference):
    # D = 0, |D| < 1e-2 (series), D > 0 and D < 0: the derivative of a scalar of exp(M) in every entry of M
    M = jnp.asarray(M)
    grad, dense = (np.asarray(g) for g in _GRADS(M))
    assert np.all(np.isfinite(grad))
    # step 1e-4: the series case's D moves by 7e-4, staying in its branch (|D| < 1e-2)
    check_central_difference(grad, _SCALAR_OF_EXP, M, 1e-4)
    np.testing.assert_allclose(grad, dense, rtol=1e-9, atol=1e-12)
