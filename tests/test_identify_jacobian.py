"""The identifier's derivatives: the segments' Jacobian against central differences and against jax.jacfwd,
the normal equations' blocks against the Jacobian's products, the gradient of the cost by reverse mode
against the Jacobian's, and a second fit of the same shapes compiling nothing."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from furuta_jax.identify import combinations, fit
from furuta_jax.identify import shooting as F
from furuta_jax.identify.data import Run
from furuta_jax.identify.excite import multisine
from furuta_jax.identify.model import simulate_segment
from furuta_jax.model.params import FurutaParams

HIDDEN = FurutaParams(m2=0.027, l1=0.09, l2=0.07, J1=2.6e-4, J2=4.0e-5)
KAPPA = np.concatenate([np.asarray(combinations(HIDDEN)), [8e-4, 1.5e-3, 4e-5, 2e-5]])
TS, L, G = 1e-3, 100, 9.81
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def problem():
    """Two 0.3 s runs (3 segments of 100 samples each), angles with encoder-sized noise; a point away from
    the data's own fit: kappa off by a few percent, segment states moved."""
    rng = np.random.default_rng(3)
    t = np.arange(3 * L) * TS
    runs = []
    for i, (f, z0) in enumerate((([0.7, 2.1, 5.0], [0, 0, math.pi - 0.4, 0]), ([1.1, 2.9, 4.3], [0.2, 0, math.pi + 0.3, 1.0]))):
        u = 0.04 * multisine(t, np.array(f))
        z = np.asarray(simulate_segment(jnp.asarray(KAPPA), jnp.asarray(z0, float), jnp.asarray(u), TS, 0.0, G, 1))
        noisy = [z[:, j] + rng.normal(0.0, 2 * math.pi / 4096, len(t)) for j in (0, 2)]
        runs.append(Run(f"run{i}.csv", t, u, noisy[0], noisy[1], None, 0.0))
    data, _, _ = F._segments(runs, L)
    kappa = jnp.asarray(KAPPA * (1.0 + 0.03 * rng.standard_normal(9)))
    delta = jnp.asarray(rng.normal(0.0, 1.0, (data[0].shape[0], 4)))
    return runs, data, kappa, delta


@pytest.fixture(scope="module")
def linearised(problem):
    _, data, kappa, delta = problem
    r, J = jax.jit(lambda k, d: F._segment_jacobians(k, d, data, G, 1))(kappa, delta)
    return np.asarray(r), np.asarray(J)


def _residuals(x, data):
    """(S, 2L) residuals at x = (kappa (9,), delta (4,)), the same delta for every segment's states."""
    delta = jnp.broadcast_to(x[9:], (data[0].shape[0], 4))
    return F._data_residuals(x[:9], delta, data, G, 1).reshape(data[0].shape[0], -1)


def test_the_segments_jacobian_matches_central_differences(problem, linearised):
    _, data, kappa, delta = problem
    r, J = linearised
    # every segment at the same state offset, so that one perturbation gives each segment its own column
    delta = jnp.broadcast_to(delta[0], delta.shape)
    _, J = (np.asarray(a) for a in jax.jit(lambda k, d: F._segment_jacobians(k, d, data, G, 1))(kappa, delta))
    x = np.concatenate([np.asarray(kappa), np.asarray(delta[0])])
    f = jax.jit(lambda x: _residuals(x, data))
    size = float(np.max(np.abs(np.asarray(data[2]) * np.asarray(data[5])[:, None, :])))  # an angle in residual units
    for j in range(13):
        # the step that balances the central difference's truncation (h^2) against its rounding (eps / h)
        h = EPS ** (1 / 3) * (abs(x[j]) if j < 9 else 1.0)
        diff = lambda h: (np.asarray(f(x + h * np.eye(13)[j])) - np.asarray(f(x - h * np.eye(13)[j]))) / (2 * h)  # noqa: E731
        d1, d2 = diff(h), diff(2 * h)
        # d1's truncation c h^2 from Richardson's d2 - d1 = 3 c h^2 (taken whole: a margin of 3), and its
        # rounding: residuals of size ``size`` to a few eps (100 RK4 steps), over h (a margin of ~3)
        bound = np.max(np.abs(d2 - d1)) + 10 * EPS * size / h
        assert np.max(np.abs(J[..., j] - d1)) <= bound, j
        assert np.max(np.abs(J[..., j])) > 10 * bound  # the column is well above what is compared to


def test_the_jacobian_and_residuals_are_those_of_jax_jacfwd(problem, linearised):
    _, data, kappa, delta = problem
    r, J = linearised
    z0, u, meas, dt, b_emf, weight = data

    def one(z, dz, uu, m, hh, b, w):
        def res(k, dl):
            zs = simulate_segment(k, z + dl * F._DELTA, uu, hh, b, G, 1)
            return ((zs[:, (0, 2)] - m) * w).ravel()

        return jnp.concatenate(jax.jacfwd(res, argnums=(0, 1))(kappa, dz), axis=-1)

    ref = np.asarray(jax.jit(jax.vmap(one))(z0, delta, u, meas, dt, b_emf, weight))
    # the same derivative arithmetic in another compiled program: equal but for rounding in each column
    scale = np.max(np.abs(ref), axis=(0, 1))
    assert np.all(np.max(np.abs(J - ref), axis=(0, 1)) <= 1e-12 * scale)
    assert r.ravel() == pytest.approx(np.asarray(F._data_residuals(kappa, delta, data, G, 1)), rel=0, abs=1e-12 * np.max(np.abs(r)))


def test_the_normal_equations_blocks_are_the_jacobians_products(problem, linearised):
    _, data, kappa, delta = problem
    r, J = linearised
    JtJ, Jtr, r2 = (np.asarray(a) for a in F._normal_blocks(kappa, delta, data, g=G, substeps=1))
    n = J.shape[1]
    # float64 sums of n products: each off by at most n eps of the sum of the products' magnitudes
    assert np.all(np.abs(JtJ - np.einsum("sni,snj->sij", J, J)) <= n * EPS * np.einsum("sni,snj->sij", abs(J), abs(J)))
    assert np.all(np.abs(Jtr - np.einsum("sni,sn->si", J, r)) <= n * EPS * np.einsum("sni,sn->si", abs(J), abs(r)))
    assert r2 == pytest.approx(np.sum(r**2), rel=r.size * EPS)
    # and in theta, with the prior: main's formulas (the Jacobian in theta formed first)
    ref, sc = (jnp.asarray(a) for a in F.initial_kappa(problem[0]))
    theta = jnp.asarray(F._theta_of(np.asarray(kappa), np.asarray(ref), np.asarray(sc)))
    H0, g0, AtB, BtB, Btr = F._gauss_newton(theta, delta, ref, sc, data, g=G, substeps=1)
    k, dk = (np.asarray(a) for a in F._kappa_jac(theta, ref, sc))
    p, dp = (np.asarray(a) for a in F._prior_grad(jnp.asarray(k)))
    A, P = J[..., :9] @ dk, dp @ dk
    assert H0 == pytest.approx(np.einsum("sni,snj->ij", A, A) + np.outer(P, P), rel=1e-10)
    assert g0 == pytest.approx(np.einsum("sni,sn->i", A, r) + P * p, rel=1e-10, abs=1e-10 * np.max(np.abs(g0)))
    assert AtB == pytest.approx(np.einsum("sni,snj->sij", A, J[..., 9:]), rel=1e-10, abs=1e-10 * np.max(np.abs(AtB)))
    assert BtB == pytest.approx(JtJ[:, 9:, 9:]) and Btr == pytest.approx(Jtr[:, 9:])


def test_the_cost_and_its_reverse_mode_gradient(problem, linearised):
    _, data, kappa, delta = problem
    r, J = linearised
    ref, sc = (jnp.asarray(a) for a in F.initial_kappa(problem[0]))
    theta = jnp.asarray(F._theta_of(np.asarray(kappa), np.asarray(ref), np.asarray(sc)))
    prior = float(F._prior(F._kappa_of(theta, ref, sc)))
    cost = float(F._cost(theta, delta, ref, sc, data, g=G, substeps=1))
    assert cost == pytest.approx(0.5 * (np.sum(r**2) + prior**2), rel=r.size * EPS)
    # the gradient of 0.5 |r|^2 through the checkpointed stages equals J^T r of forward mode
    loss = lambda k, d: 0.5 * jnp.sum(F._data_residuals(k, d, data, G, 1) ** 2)  # noqa: E731
    gk, gd = (np.asarray(a) for a in jax.jit(jax.grad(loss, argnums=(0, 1)))(kappa, delta))
    Jtr = np.einsum("sni,sn->si", J, r)
    assert gk == pytest.approx(Jtr[:, :9].sum(0), rel=1e-9)
    assert gd == pytest.approx(Jtr[:, 9:], rel=1e-9, abs=1e-12 * np.max(np.abs(gd)))


def test_a_second_fit_of_the_same_shapes_compiles_nothing(problem):
    runs = problem[0]
    compiles = []

    def listener(name, secs, **kw):
        if name.endswith("backend_compile_duration"):
            compiles.append(name)

    first = fit(runs, segment=L * TS, starts=1, max_steps=3)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        second = fit(runs, segment=L * TS, starts=1, max_steps=3)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert compiles == []
    assert second.kappa == first.kappa
