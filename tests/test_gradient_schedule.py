"""Reverse mode through the time loop as a user calls it: the built-in checkpoint schedule
(chunks of ~sqrt(steps), each re-run in its backward pass) gives the gradient of forward mode
(which stores nothing) and of the other schedules, to rounding."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.sim.config import BLOCK_FACTOR, BLOCK_MIN

LOOSE = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)
Z0 = np.array([[0.1, 0.0, 0.2, 0.0], [-0.4, 0.3, 0.1, -0.2], [0.8, 0.0, -0.3, 0.5]])
CONFIG = fj.SimConfig.fast(t_final=0.3, criteria=LOOSE)  # 300 steps: chunks of 15 (chunk=7 below: a remainder)


def _loss_of(config):
    ctrl, plant = fj.NdoSmc.paper(), fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)

    def loss(theta):
        c = dataclasses.replace(ctrl, c1=theta[0], c2=theta[1], gamma=theta[2])
        r = fj.rollout_batch(c, plant, jnp.asarray(Z0), config)
        return jnp.sum(r.metrics[:, 0, 3] + r.metrics[:, 1, 3])

    return loss, jnp.asarray([float(ctrl.c1), float(ctrl.c2), float(ctrl.gamma)])


@pytest.fixture(scope="module")
def default_gradient():
    loss, theta = _loss_of(CONFIG)
    value, grad = jax.jit(jax.value_and_grad(loss))(theta)
    return loss, theta, float(value), np.asarray(grad)


def test_default_chunk_is_a_divisor_near_the_sqrt_rule():
    assert CONFIG.chunk is None
    for config in (CONFIG, fj.SimConfig.fast(t_final=20.0), fj.SimConfig(t_final=20.0)):
        n, block = config.n_steps, config.block_steps()
        target = max(BLOCK_MIN, BLOCK_FACTOR * np.sqrt(n))
        assert n % block == 0 and target / 2 <= block <= 2 * target, (n, block)
    prime = fj.SimConfig.fast(t_final=1.009)  # 1009 steps: no divisor near the rule, a remainder instead
    assert prime.block_steps() == max(BLOCK_MIN, round(BLOCK_FACTOR * np.sqrt(1009)))
    assert fj.SimConfig.fast(t_final=0.3, chunk=50).block_steps() == 50


@pytest.mark.slow
def test_reverse_mode_equals_forward_mode(default_gradient):
    loss, theta, value, grad = default_gradient
    forward = np.asarray(jax.jit(jax.jacfwd(loss))(theta))
    # Two orders of the same chain rule over 300 steps: rounding, amplified by the stiff observer.
    np.testing.assert_allclose(grad, forward, rtol=1e-9)
    assert np.all(np.abs(grad) > 0)


@pytest.mark.slow
def test_gradient_matches_finite_differences(default_gradient):
    loss, theta, value, grad = default_gradient
    f = jax.jit(loss)
    h = 1e-4 * np.abs(np.asarray(theta))
    for i in range(3):
        e = np.zeros(3)
        e[i] = h[i]
        fd = (float(f(theta + e)) - float(f(theta - e))) / (2 * h[i])
        # central difference: truncation ~ h^2 f''' / 6, far under 1e-5 of the slope here
        assert abs(fd - grad[i]) <= 1e-5 * abs(grad[i]) + 1e-9 * abs(value), (i, fd, grad[i])


@pytest.mark.slow
@pytest.mark.parametrize("kw", [{"checkpoint": True}, {"chunk": 7}])
def test_other_schedules_give_the_same_gradient(default_gradient, kw):
    _, _, value, grad = default_gradient
    loss, theta = _loss_of(fj.SimConfig.fast(t_final=0.3, criteria=LOOSE, **kw))
    v, g = jax.jit(jax.value_and_grad(loss))(theta)
    assert abs(float(v) - value) <= 1e-14 * abs(value)  # the forward pass does not depend on the schedule
    np.testing.assert_allclose(np.asarray(g), grad, rtol=1e-12)
