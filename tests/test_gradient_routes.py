"""Reverse mode through the public entry points as a user calls them (``jax.grad`` of a loss of
``rollout`` / ``rollout_batch`` with the default schedule) gives forward mode's gradient and that
of central differences: for a controller with a state of its own (NDO-SMC, the stiff observer
integrated exactly by Lawson RK4) and one without (LQR state feedback, classic RK4 stages), with the
torque limit on (the clip active over part of the horizon)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj

LOOSE = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)
Z0 = np.array([[0.1, 0.0, 0.2, 0.0], [-0.4, 0.3, 0.1, -0.2], [0.8, 0.0, -0.3, 0.5]])
U_MAX = 0.5
"""N m: under the peak commanded torque from these initial states, so the clip binds early on."""
# 251 steps (a prime): the default chunk (16 steps) leaves a remainder of 11, so both loops are differentiated.
CONFIG = fj.SimConfig.fast(t_final=0.251, criteria=LOOSE, actuator=fj.Actuator(u_max=U_MAX))


def _controller(kind):
    if kind == "ndo_smc":
        base = fj.NdoSmc.paper()
        theta = np.array([float(base.c1), float(base.c2), float(base.gamma)])
        return theta, lambda t: dataclasses.replace(base, c1=t[0], c2=t[1], gamma=t[2])
    base = fj.StateFeedback.lqr()
    return np.asarray(base.K, dtype=float), lambda t: fj.StateFeedback(K=t)


def _loss(kind, route):
    theta, build = _controller(kind)
    plant = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)

    def loss(t):
        c = build(t)
        if route == "rollout":  # one trajectory at a time, batched by the user's vmap
            r = jax.vmap(lambda z: fj.rollout(c, plant, z, CONFIG))(jnp.asarray(Z0))
        else:
            r = fj.rollout_batch(c, plant, jnp.asarray(Z0), CONFIG)
        # ITSE of both angles, the effort and the chattering: every running quantity of the carry
        return jnp.sum(r.metrics[:, 0, 3] + r.metrics[:, 1, 3] + 0.1 * r.effort + 1e-3 * r.chattering)

    return loss, theta


# Each controller through one route (the two routes share the step and its schedule; compiling every
# pair would double this file's time).
CASES = [("ndo_smc", "rollout_batch"), ("lqr", "rollout")]


@pytest.fixture(scope="module", params=CASES, ids=["-".join(c) for c in CASES])
def case(request):
    loss, theta = _loss(*request.param)
    value, grad = jax.jit(jax.value_and_grad(loss))(theta)
    return loss, theta, float(value), np.asarray(grad)


def test_config_clips_and_has_a_remainder():
    assert CONFIG.n_steps % CONFIG.block_steps() != 0
    r = fj.rollout_batch(fj.NdoSmc.paper(), fj.FurutaParams.paper(), jnp.asarray(Z0), CONFIG)
    assert np.all(np.asarray(r.max_abs_u) == pytest.approx(U_MAX, rel=1e-12))  # the clip is active


@pytest.mark.slow
def test_reverse_mode_equals_forward_mode(case):
    loss, theta, _, grad = case
    forward = np.asarray(jax.jit(jax.jacfwd(loss))(theta))
    # The same chain rule in two orders over 251 steps: rounding only, amplified by the stiff observer.
    np.testing.assert_allclose(grad, forward, rtol=1e-9, atol=1e-12 * np.max(np.abs(forward)))
    assert np.all(np.abs(grad) > 0)


@pytest.mark.slow
def test_reverse_mode_matches_central_differences(case, check_central_difference):
    loss, theta, _, grad = case
    # The clip makes the discrete loss piecewise smooth (a kink where a step's torque meets u_max):
    # steps of 1e-4 relative keep the differences' truncation estimate, a bound on their error, small.
    check_central_difference(grad, jax.jit(loss), theta, 1e-4 * np.abs(theta), meaningful=1e-5)
