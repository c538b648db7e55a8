"""Reverse mode in the observer's gains: each stage's checkpoint keeps the named values
(sin, cos, the law's power; ``furuta_jax._internal.remat``) and re-runs the rest, and the state,
the gains and the observer's state are read with one split each (``furuta_jax._internal.linalg.parts``).
The gradient in p (which reaches the step through the Lawson propagators and the observer) and in
gamma (through the kept power) is forward mode's and that of central differences, through
``rollout`` and ``rollout_batch``, with the torque limit active; the reads give the indexed values."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax._internal.linalg import parts
from furuta_jax._internal.remat import KEPT, STAGE_POLICY, kept
from furuta_jax.controllers import safe_power

LOOSE = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)
Z0 = np.array([[0.1, 0.0, 0.2, 0.0], [-0.4, 0.3, 0.1, -0.2], [0.8, 0.0, -0.3, 0.5]])
CONFIG = fj.SimConfig.fast(t_final=0.2, criteria=LOOSE, actuator=fj.Actuator(u_max=0.5))
PLANT = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
BASE = fj.NdoSmc.paper()
THETA = np.concatenate([np.asarray(BASE.p, dtype=float), [float(BASE.gamma)]])


def _loss(route):
    def loss(t):
        c = dataclasses.replace(BASE, p=t[:4], gamma=t[4])
        if route == "rollout":
            r = jax.vmap(lambda z: fj.rollout(c, PLANT, z, CONFIG))(jnp.asarray(Z0))
        else:
            r = fj.rollout_batch(c, PLANT, jnp.asarray(Z0), CONFIG)
        return jnp.sum(r.metrics[:, 0, 3] + r.metrics[:, 1, 3] + 0.1 * r.effort)

    return loss


@pytest.fixture(scope="module", params=["rollout_batch", "rollout"])
def case(request):
    loss = _loss(request.param)
    value, grad = jax.jit(jax.value_and_grad(loss))(jnp.asarray(THETA))
    return loss, float(value), np.asarray(grad)


def test_parts_are_the_indexed_components():
    a = np.arange(12.0).reshape(3, 4) - 5.5
    traced = jax.jit(lambda v: jnp.stack(parts(v)))(a)  # a tracer: the split
    np.testing.assert_array_equal(np.asarray(traced), a.T)
    np.testing.assert_array_equal(np.stack(parts(a)), a.T)  # a value: indexed, NumPy stays NumPy
    assert isinstance(parts(a)[0], np.ndarray)


def test_kept_values_are_unchanged_and_named():
    x = jnp.linspace(-1.0, 1.0, 5)
    s, c = kept(jnp.sin(x), jnp.cos(x))
    np.testing.assert_array_equal(np.asarray(s), np.sin(np.asarray(x)))
    np.testing.assert_array_equal(np.asarray(c), np.cos(np.asarray(x)))
    assert KEPT in str(jax.make_jaxpr(lambda v: kept(jnp.sin(v)))(x))
    # Under the stage policy, a named value is a residual of the checkpoint and the rest is recomputed.
    f = jax.checkpoint(lambda v: jnp.sum(kept(jnp.sin(v)) * v**2), policy=STAGE_POLICY)
    np.testing.assert_allclose(np.asarray(jax.grad(f)(x)), np.asarray(jnp.cos(x) * x**2 + 2 * x * jnp.sin(x)),
                               rtol=1e-15, atol=1e-16)


def _count(jaxpr, name: str) -> int:
    """Equations of primitive ``name`` in a jaxpr and the jaxprs nested in it."""
    total = 0
    for eqn in jaxpr.eqns:
        total += eqn.primitive.name == name
        for param in eqn.params.values():
            for sub in param if isinstance(param, (tuple, list)) else (param,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    total += _count(inner, name)
    return total


@pytest.mark.parametrize("name, primitive", [("power", "exp"), ("sincos", "round")])
def test_the_stage_re_run_reads_the_kept_values(name, primitive):
    # The gradient of a checkpointed stage computes the kept values once (forward), not again in
    # the re-run: their derivatives read the named values themselves.
    from furuta_jax._internal.linalg import sincos

    x = jnp.linspace(-1.0, 1.0, 5)
    fn = {"power": lambda v: safe_power(v, 0.7), "sincos": lambda v: jnp.prod(jnp.stack(sincos(v)), 0)}[name]
    stage = jax.checkpoint(lambda v: jnp.sum(fn(v) * v), policy=STAGE_POLICY)
    assert _count(jax.make_jaxpr(stage)(x).jaxpr, primitive) == 1
    assert _count(jax.make_jaxpr(jax.grad(stage))(x).jaxpr, primitive) == 1


def test_power_derivatives_are_the_analytic_ones():
    x = jnp.asarray([-2.0, -0.3, 0.0, 0.5, 3.0])
    g = 0.7
    dx = jax.vmap(jax.grad(safe_power), in_axes=(0, None))(x, g)
    dg = jax.vmap(jax.grad(safe_power, argnums=1), in_axes=(0, None))(x, g)
    ax = np.abs(np.asarray(x))
    with np.errstate(divide="ignore", invalid="ignore"):
        want_dx = np.where(ax > 0, g * np.sign(x) * ax ** (g - 1), 0.0)
        want_dg = np.where(ax > 0, ax**g * np.log(np.where(ax > 0, ax, 1.0)), 0.0)
    np.testing.assert_allclose(np.asarray(dx), want_dx, rtol=4e-16 * 8, atol=0)
    np.testing.assert_allclose(np.asarray(dg), want_dg, rtol=4e-16 * 8, atol=1e-300)


@pytest.mark.slow
def test_reverse_mode_equals_forward_mode_in_the_observer_gains(case):
    loss, _, grad = case
    forward = np.asarray(jax.jit(jax.jacfwd(loss))(jnp.asarray(THETA)))
    # The same chain rule in two orders over 200 steps: rounding, amplified by the stiff observer.
    np.testing.assert_allclose(grad, forward, rtol=1e-9, atol=1e-12 * np.max(np.abs(forward)))
    assert np.all(np.abs(grad) > 0)


@pytest.mark.slow
def test_reverse_mode_matches_central_differences_in_the_observer_gains(case, check_central_difference):
    loss, _, grad = case
    check_central_difference(grad, jax.jit(loss), THETA, 1e-4 * np.abs(THETA), meaningful=1e-5)
