"""rollout_batch (time loops over the whole batch, only the step vmapped) against a vmap of rollout."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.sim.simulation import DIVERGED

ICS = np.array([[0.0, 0.0, 0.3, 0.0], [0.2, -0.1, 1.4, 0.5], [-0.5, 0.0, 0.9, 1.0], [0.0, 0.0, 1.3, -3.0]])
"""Two of these stabilize and two diverge within the horizons below (checked in the test)."""

pytestmark = pytest.mark.slow  # each test compiles a batched and a vmapped run


def _lanes(plant):
    return jax.tree_util.tree_map(lambda a: jnp.full((len(ICS),), a, float), plant)


def _compare(controller, plant, config, axes=None):
    params = _lanes(plant)
    lanes = jax.jit(lambda c, p, z: fj.rollout_batch(c, p, z, config, 1.0, axes))(controller, params, ICS)
    vmapped = jax.jit(jax.vmap(lambda c, p, z: fj.rollout(c, p, z, config), in_axes=(axes, 0, 0)))(controller, params, ICS)
    for a, b in zip(jax.tree_util.tree_leaves(lanes), jax.tree_util.tree_leaves(vmapped), strict=True):
        assert np.shape(a) == np.shape(b)
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12, atol=1e-12)
    return lanes


@pytest.fixture(scope="module")
def setup(varied):
    return fj.NdoSmc.paper(), varied


@pytest.mark.parametrize("kind", ["plain", "early_exit", "record"])
def test_lawson_lanes_equal_vmap(setup, kind):
    controller, plant = setup
    config = fj.SimConfig(t_final=1.0, solver="lawson_rk4", dt=1e-3, early_exit=kind == "early_exit",
                          save_every=25 if kind == "record" else None, chunk=100)
    r = _compare(controller, plant, config)
    status = np.asarray(r.status)
    assert set(status) >= {DIVERGED} and (status != DIVERGED).any()  # a batch with both kinds of lane
    if kind == "record":
        assert r.trajectory.z.shape == (len(ICS), 41, 4)


def test_batched_controller_and_drive_state(setup):
    """Gains per lane, and a slew-limited drive whose state joins the controller's."""
    controller, plant = setup
    gains = dataclasses.replace(controller, c1=jnp.linspace(1.0, 3.0, len(ICS)), p=jnp.stack([controller.p] * len(ICS)))
    axes = fj.batch_axes(controller, c1=0, p=0)
    rig = fj.RigSettings(u_max=2.0, slew_rate=200.0)
    config = fj.SimConfig(t_final=0.5, solver="lawson_rk4", dt=1e-3, **rig.sim_kwargs())
    _compare(gains, plant, config, axes)


def test_sampled_lanes(setup):
    controller, plant = setup
    rig = fj.RigSettings(u_max=2.0, ts=1e-3, encoder_counts=4096)
    _compare(controller, plant, fj.SimConfig(t_final=0.5, solver="rk4", dt=1e-3, **rig.sim_kwargs()))


def test_shared_plant_leaves_are_broadcast(setup):
    """A scalar FurutaParams (one plant for every lane) gives the per-lane result."""
    controller, plant = setup
    config = fj.SimConfig(t_final=0.2, solver="lawson_rk4", dt=1e-3)
    shared = fj.rollout_batch(controller, plant, ICS, config)
    lanes = fj.rollout_batch(controller, _lanes(plant), ICS, config)
    np.testing.assert_array_equal(np.asarray(shared.metrics), np.asarray(lanes.metrics))
