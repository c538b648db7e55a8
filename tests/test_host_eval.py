"""Small programs of concrete values run with NumPy (furuta_jax._internal.host_eval): the values of the
compiled program, for the step-size rule's Jacobian of every controller and rig part, and the
compiled program where a primitive is not covered."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax._internal import host_eval
from furuta_jax.rig.backlash import Backlash
from furuta_jax.sim import closed_loop
from furuta_jax.sim.sampled import _Hold

RIGS = {
    "none": (None, None, None),
    "slew-limited drive": (fj.Actuator(u_max=3.0, slew_max=200.0), None, None),
    "motor in volts": (fj.Actuator(motor=fj.DCMotor(input="volts")), None, None),
    "friction": (None, fj.Friction(b1=1e-3, tau_c1=5e-3, b2=1e-4, tau_c2=1e-3), None),
    "backlash": (None, None, Backlash(width=2e-3)),
}


def _close(a, b):
    """Equal to rounding: the two evaluate the same operations, XLA possibly fusing a multiply and an add."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(b)))))


CASES = [(name, "none") for name in fj.controller_names()] + [("ndo_smc", rig) for rig in RIGS if rig != "none"]


@pytest.mark.parametrize("name, rig", CASES)
def test_jacobian_in_numpy_is_the_compiled_one(name, rig, varied):
    controller = fj.make_controller(name)
    args = (controller, varied, *RIGS[rig])
    host = host_eval.evaluate(closed_loop._jacobian_jit, *args)  # raises Unsupported if not covered
    compiled = np.asarray(closed_loop._jacobian_jit(*args))
    assert np.all(np.isfinite(compiled))
    _close(host, compiled)
    _close(closed_loop.closed_loop_jacobian(*args), compiled)


def test_sampled_runs_hold_the_torque(varied):
    args = (_Hold(), varied, None, None, None)
    _close(host_eval.evaluate(closed_loop._jacobian_jit, *args), closed_loop._jacobian_jit(*args))


def test_the_rule_runs_no_compiled_program(monkeypatch, varied):
    class Spy:  # the jitted Jacobian, counting the calls that run it compiled
        calls = 0

        def trace(self, *args):
            return jitted.trace(*args)

        def __call__(self, *args):
            Spy.calls += 1
            return jitted(*args)

    jitted = closed_loop._jacobian_jit
    monkeypatch.setattr(closed_loop, "_jacobian_jit", Spy())
    fj.check_step(fj.NdoSmc.paper(), varied.scaled({"J1": 1.01}), fj.SimConfig.fast(t_final=1.0))  # not checked before
    assert Spy.calls == 0


def _primitives(x, n):
    i = jax.lax.iota(jnp.int32, 5)
    a, b = jnp.split(x, [2])
    y = jnp.concatenate([jnp.sin(a) * jnp.cos(b[:2]), jnp.tanh(b) / (1.0 + x[:3] ** 2)])
    z = jnp.where(x > 0.1, jnp.exp(-x), jnp.log1p(jnp.abs(x))) + jnp.clip(x, -0.3, 0.3) + jnp.sqrt(jnp.abs(x))
    m = jnp.outer(x, x) @ x + jnp.sum(jnp.broadcast_to(x, (3, 5)), axis=0) + jnp.max(x) - jnp.min(x)
    r = jax.lax.round(3.5 * x, jax.lax.RoundingMethod.AWAY_FROM_ZERO) + jax.lax.round(2.5 * x) + x ** -2
    k = (i * n - 7) // 3 + (i - 3) % 4  # integer division and remainder as XLA rounds them
    return jnp.concatenate([y, z, m, r, k.astype(x.dtype), jnp.sign(x) * jnp.arctan2(x, 0.5 + x ** 2)])


def test_primitives_match_the_compiled_program():
    x = np.array([-0.7, -0.05, 0.2, 0.9, 1.3])
    fn = jax.jit(_primitives)
    _close(host_eval.evaluate(fn, x, np.int32(3)), fn(x, np.int32(3)))


def test_an_uncovered_primitive_is_refused_and_the_jacobian_compiled(monkeypatch, varied):
    with pytest.raises(host_eval.Unsupported, match="while|scan"):
        host_eval.evaluate(jax.jit(lambda x: jax.lax.fori_loop(0, 3, lambda i, v: v * 2.0, x)), np.float64(1.0))

    def refuse(*args):
        raise host_eval.Unsupported("test")

    monkeypatch.setattr(host_eval, "evaluate", refuse)
    args = (fj.CoupledSmc.paper(), varied, None, None, None)
    np.testing.assert_array_equal(closed_loop.closed_loop_jacobian(*args), np.asarray(closed_loop._jacobian_jit(*args)))


def test_the_vectorised_log_runs_in_numpy():
    # Its bit operations (bitcast, shifts) are covered, with the compiled program's values.
    from furuta_jax._internal.linalg import log

    x = np.concatenate([np.exp(np.linspace(-700.0, 700.0, 301)), [0.5, 1.0, np.sqrt(2.0), np.inf, 0.0]])
    jitted = jax.jit(lambda v: log(v))
    host, compiled = host_eval.evaluate(jitted, x), np.asarray(jitted(x))
    np.testing.assert_array_equal(host, compiled)
