"""Configuration objects are pytrees JAX can rebuild: grad, jacfwd, vmap, optax, tracing.

Unflattening never validates (cotangents, tracers and axis specs are not parameter
values); construction by a user checks every field, exact shapes included.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import furuta_jax as fj
from furuta_jax.model import paper

CFG = fj.SimConfig.fast(t_final=1.0)
PHYSICAL = ("m2", "l1", "l2", "J1", "J2")


def _objects(nominal):
    return {
        "params": nominal,
        "ndo_smc": fj.NdoSmc.paper(),
        "coupled_smc": fj.CoupledSmc.paper(),
        "state_feedback": fj.StateFeedback.lqr(),
    }


@pytest.mark.parametrize("name", ["params", "ndo_smc", "coupled_smc", "state_feedback"])
def test_tree_rebuilds_without_validation(nominal, name):
    obj = _objects(nominal)[name]
    zeros = jax.tree_util.tree_map(jnp.zeros_like, obj)  # m2 = 0 etc. would fail validation
    assert type(zeros) is type(obj)
    state = optax.adam(1e-3).init(obj)
    assert jax.tree_util.tree_structure(state[0].mu) == jax.tree_util.tree_structure(obj)
    axes = jax.tree_util.tree_map(lambda _: None, obj)
    assert type(axes) is type(obj)


@pytest.fixture(scope="module")
def itse_of_plant():
    ctrl = fj.NdoSmc.paper()

    def itse(p):
        return fj.rollout(ctrl, p, jnp.asarray(paper.IC1), CFG).metric("phi2", "ITSE")

    return jax.jit(itse), jax.jit(jax.grad(itse))


@pytest.mark.slow
def test_grad_wrt_plant_matches_finite_differences(nominal, itse_of_plant):
    itse, grad = itse_of_plant
    g = grad(nominal)
    assert isinstance(g, fj.FurutaParams)
    for name in PHYSICAL:
        x = float(getattr(nominal, name))
        h = 1e-5 * x
        up = itse(dataclasses.replace(nominal, **{name: x + h}))
        down = itse(dataclasses.replace(nominal, **{name: x - h}))
        fd = float(up - down) / (2 * h)
        np.testing.assert_allclose(float(getattr(g, name)), fd, rtol=2e-4, err_msg=name)


@pytest.mark.slow
def test_jacfwd_wrt_plant_agrees_with_grad(nominal, itse_of_plant):
    itse, grad = itse_of_plant
    jac = jax.jacfwd(lambda p: fj.rollout(fj.NdoSmc.paper(), p, jnp.asarray(paper.IC1), CFG).metric("phi2", "ITSE"))(nominal)
    for name in PHYSICAL:
        np.testing.assert_allclose(float(getattr(jac, name)), float(getattr(grad(nominal), name)), rtol=1e-8)


@pytest.mark.slow
def test_vmap_over_params_and_each_controller(nominal):
    m2 = nominal.m2 * jnp.array([1.0, 1.2])
    plants = dataclasses.replace(nominal, m2=m2)
    axes = fj.batch_axes(plants, m2=0)
    z0 = jnp.asarray(paper.IC1)
    short = fj.SimConfig.fast(t_final=0.2)
    for ctrl in (fj.NdoSmc.paper(), fj.CoupledSmc.paper(), fj.StateFeedback.lqr()):
        res = jax.jit(jax.vmap(lambda p, c=ctrl: fj.rollout(c, p, z0, short), in_axes=(axes,)))(plants)
        assert res.metrics.shape == (2, 2, 4)
        assert not np.allclose(res.metrics[0], res.metrics[1])
    gains = dataclasses.replace(fj.StateFeedback.lqr(), K=jnp.stack([fj.paper_lqr_gain(), 1.1 * fj.paper_lqr_gain()]))
    res = jax.jit(jax.vmap(lambda c: fj.rollout(c, nominal, z0, short)))(gains)
    assert res.metrics.shape == (2, 2, 4)


@pytest.mark.slow
def test_constructors_trace():
    c1 = jax.jit(lambda c: fj.NdoSmc.paper(c1=c).c1)(3.0)
    assert float(c1) == 3.0
    P = fj.FurutaParams.paper()
    m2 = jax.vmap(lambda s: P.scaled(m2=s).m2)(jnp.array([1.0, 2.0]))
    np.testing.assert_allclose(np.asarray(m2), float(P.m2) * np.array([1.0, 2.0]))
    res = jax.jit(lambda z: fj.simulate(fj.StateFeedback.lqr(), P, z, fj.SimConfig.fast(t_final=0.1)).status)(jnp.asarray(paper.IC1))
    assert fj.STATUS_NAMES[int(res)] in fj.STATUS_NAMES


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: fj.NdoSmc.paper(p=[600.0, 28000.0, 50.0]), "p"),
        (lambda: fj.NdoSmc.paper(p=[600.0, 28000.0, 50.0, 1500.0, 1.0]), "p"),
        (lambda: fj.NdoSmc.paper(K=[-0.078, -0.075, -3.102]), "K"),
        (lambda: fj.NdoSmc.paper(A=np.eye(3)), "A"),
        (lambda: fj.NdoSmc.paper(c1="fast"), "c1"),
        (lambda: fj.NdoSmc.paper(gamma=True), "gamma"),
        (lambda: fj.StateFeedback(K=[1.0, 2.0, 3.0, 4.0, 5.0]), "K"),
        (lambda: fj.StateFeedback(K=3.0), "K"),
        (lambda: fj.FurutaParams(m2="heavy", l1=0.2, l2=0.1, J1=0.01, J2=1e-4), "FurutaParams.m2"),
        (lambda: fj.FurutaParams(m2=0.05, l1=-0.2, l2=0.1, J1=0.01, J2=1e-4), "FurutaParams.l1"),
        (lambda: fj.CoupledSmc(params="paper"), "CoupledSmc.params"),
        (lambda: fj.CoupledSmc.paper().__class__(params=fj.FurutaParams.paper(), k=-5.0), "k"),
        (lambda: fj.Sinusoids(amplitude=(1.0, 0.5, 0.2)), "Sinusoids.amplitude"),
        (lambda: fj.StatusCriteria(settle_phi2=0.0), "StatusCriteria.settle_phi2"),
    ],
)
def test_bad_fields_raise_naming_the_field(build, field):
    with pytest.raises(ValueError, match=rf"^{field} must be"):
        build()


def test_python_ints_are_floats():
    p = fj.FurutaParams(m2=1, l1=1, l2=1, J1=1, J2=1)
    assert np.asarray(p.m2).dtype == np.float64
    ctrl = fj.NdoSmc.paper(p=[600, 28000, 50, 1500], c1=15)
    assert np.asarray(ctrl.p).dtype == np.float64


def test_lists_work_as_initial_state(nominal):
    a = fj.simulate(fj.StateFeedback.lqr(), nominal, [0.0, 0.0, 0.1, 0.0], fj.SimConfig.fast(t_final=0.1))
    b = fj.simulate(fj.StateFeedback.lqr(), nominal, np.array([0.0, 0.0, 0.1, 0.0]), fj.SimConfig.fast(t_final=0.1))
    np.testing.assert_array_equal(np.asarray(a.metrics), np.asarray(b.metrics))
