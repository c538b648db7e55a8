"""Switched: laws of different types in one batched run give each law's own trajectory."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.controllers import Switched

Z0 = np.array([[0.2, 0.0, 0.4, 0.0], [0.0, 0.3, 0.3, -0.5], [-0.1, 0.0, 0.2, 0.2]])


@pytest.fixture(scope="module")
def laws():
    return fj.NdoSmc.paper(), fj.CoupledSmc.paper(), fj.StateFeedback.lqr()


def _stacked(laws):
    switched = [Switched(laws, index=float(i)) for i in range(len(laws))]
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *switched)




@pytest.mark.slow
@pytest.mark.parametrize("kind", ["lawson", "sampled"])
def test_each_lane_runs_its_own_law(laws, varied, kind):
    if kind == "lawson":
        config = fj.SimConfig(t_final=0.5, solver="lawson_rk4", dt=1e-3, save_every=50)
    else:
        rig = fj.RigSettings(u_max=2.0, ts=1e-3, encoder_counts=4096, noise_std=1e-3)
        config = fj.SimConfig(t_final=0.5, solver="rk4", dt=5e-4, save_every=50, **rig.sim_kwargs())
    stacked = _stacked(laws)
    axes = jax.tree_util.tree_map(lambda _: 0, stacked)
    params = jax.tree_util.tree_map(lambda a: jnp.full((len(laws),), a), varied)
    batch = jax.jit(lambda c, p, z: fj.rollout_batch(c, p, z, config, 1.0, axes))(stacked, params, jnp.asarray(Z0))
    one = jax.jit(lambda c, z: fj.rollout(c, varied, z, config))
    for i, law in enumerate(laws):
        own = one(law, jnp.asarray(Z0[i]))
        np.testing.assert_allclose(np.asarray(batch.metrics[i]), np.asarray(own.metrics), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(np.asarray(batch.trajectory.z[i]), np.asarray(own.trajectory.z), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(np.asarray(batch.trajectory.u[i]), np.asarray(own.trajectory.u), rtol=1e-12, atol=1e-14)
        state = Switched(laws, index=i).law_state(jax.tree_util.tree_map(lambda a: a[i], batch.trajectory.xc), i)
        np.testing.assert_allclose(np.asarray(state), np.asarray(own.trajectory.xc), rtol=1e-12, atol=1e-14)
        assert int(batch.status[i]) == int(own.status)


def test_state_and_linear_part_are_the_laws_side_by_side(laws):
    s = Switched(laws[:2] + (laws[0],))
    assert s.state_size == 8  # NDO-SMC, coupled SMC (no state), NDO-SMC
    assert s.linear_blocks == ((0, 2), (2, 4), (4, 6), (6, 8))
    L = np.asarray(s.linear_part())
    np.testing.assert_array_equal(L[:4, :4], np.asarray(laws[0].linear_part()))
    np.testing.assert_array_equal(L[4:, 4:], np.asarray(laws[0].linear_part()))
    assert not L[:4, 4:].any() and not L[4:, :4].any()


@pytest.mark.parametrize("index", [-1, 3, 0.5])
def test_index_outside_range_is_rejected(laws, index):
    with pytest.raises(ValueError, match="Switched.index must be an integer from 0 to 2"):
        Switched(laws, index=index).validate()


def test_laws_must_be_controllers():
    with pytest.raises(ValueError, match="Switched.laws"):
        Switched((1.0, 2.0))
