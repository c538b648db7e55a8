"""LQR and sliding-surface design against scipy and the paper's numbers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import furuta_jax as fj
from furuta_jax.model import paper


def test_lqr_matches_scipy_on_paper_design():
    K, P = fj.lqr(paper.A, paper.B, paper.Q, paper.R)
    P_ref = scipy.linalg.solve_continuous_are(paper.A, paper.B[:, None], paper.Q, np.array([[paper.R]]))
    K_ref = (paper.B[None, :] @ P_ref / paper.R)[0]
    np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(K, K_ref, rtol=1e-8, atol=1e-10)
    # docs/interpretation.md, "Sliding surface K": K_LQR differs from the printed K.
    np.testing.assert_allclose(K, [-0.0913, -0.0825, -2.590, -0.3054], rtol=2e-3)
    assert np.max(np.abs(np.asarray(K) - paper.K)) > 0.1


def test_lqr_matches_scipy_on_random_systems(rng):
    for _ in range(5):
        A = rng.normal(size=(4, 4))
        B = rng.normal(size=(4, 2))
        M = rng.normal(size=(4, 4))
        Q = M @ M.T + 0.1 * np.eye(4)
        R = np.diag(rng.uniform(0.5, 2.0, size=2))
        K, P = fj.lqr(A, B, Q, R)
        P_ref = scipy.linalg.solve_continuous_are(A, B, Q, R)
        np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-9)
        assert np.max(np.abs(fj.care_residual(A, B, Q, R, P))) < 1e-8
        assert np.all(np.linalg.eigvals(A - B @ np.asarray(K)).real < 0)


def test_lqr_gradient_matches_finite_differences(check_central_difference):
    def f(log_q):
        Q = jnp.diag(jnp.exp(log_q))
        K, _ = fj.lqr(paper.A, paper.B, Q, paper.R)
        return jnp.sum(K * jnp.array([1.0, -2.0, 0.5, 3.0]))

    x = jnp.log(jnp.diag(paper.Q))
    g = jax.jit(jax.grad(f))(x)  # eager, the CARE solve's gradient takes 3x longer
    # The CARE solve's rounding is ~1e-12 relative (a plain 1e-6 step turned it into 3.5e-6 on
    # one machine): a log-step of 1e-2 and Richardson keep both error terms near 1e-9.
    check_central_difference(g, jax.jit(f), x, 1e-2)


def test_sliding_poles_are_stable_for_both_surfaces():
    K_lqr, _ = fj.lqr(paper.A, paper.B, paper.Q, paper.R)
    for K in (paper.K, K_lqr):
        poles = np.asarray(fj.sliding_poles(paper.A, paper.B, K))
        assert poles.shape == (3,)
        assert np.all(poles.real < 0)


def test_sliding_poles_match_closed_loop_reduction():
    # On sigma = 0 with u_eq, z' = (I - B K/(K B)) A z; its eigenvalues are {0} + sliding poles.
    Aeq = (np.eye(4) - np.outer(paper.B, paper.K) / (paper.K @ paper.B)) @ paper.A
    eig = np.sort_complex(np.linalg.eigvals(Aeq))
    poles = np.asarray(fj.sliding_poles(paper.A, paper.B, paper.K))
    for p in poles:
        assert np.min(np.abs(eig - p)) < 1e-9
    assert np.min(np.abs(eig)) < 1e-9
